"""Exact rational data for MDPs.

An exact MDP stores each transition row ``T(a)`` as 63-bit integer numerators
over one positive common denominator per row, kept *canonical*: the row's gcd
of (denominator, numerators) is 1.  Two distributions are then equal exactly
when their canonical (denominator, support, numerators) coincide, so exact
comparisons are plain vectorized integer comparisons.  Pushforwards sum
numerators of one row, and since numerators are non-negative and sum to the
denominator, no intermediate ever exceeds the denominator: the integer
arithmetic cannot overflow.  Rewards are exact ``fractions.Fraction`` objects
(one per action; comparisons are O(|A|)).

Measured choice (``python benchmarks/bench_exact.py --repr``, 10^5 states, 8x10^5
transitions): against an object array of ``Fraction``, a pushforward is 4x faster
and comparing two pushforwards (the morphism check) 590x faster.
"""

from __future__ import annotations

import math
from fractions import Fraction
from numbers import Rational

import numpy as np

from .errors import ExactOverflowError, MDPValidationError

INT_LIMIT = 2**62


def to_fraction(x, what: str = "value") -> Fraction:
    """Parse an exact rational: int, Fraction, numbers.Rational, fmpq, or a string like '3/4'.

    Floats are refused (they are rarely the rational the user meant); use
    ``Fraction(x)`` explicitly to take a float's exact binary value.
    """
    if isinstance(x, bool):
        raise MDPValidationError(f"{what}: boolean {x!r} is not a number")
    if isinstance(x, (int, Fraction, np.integer)):
        return Fraction(int(x)) if isinstance(x, np.integer) else Fraction(x)
    if isinstance(x, Rational):
        return Fraction(int(x.numerator), int(x.denominator))
    if isinstance(x, str):
        try:
            return Fraction(x.strip())
        except (ValueError, ZeroDivisionError) as exc:
            raise MDPValidationError(f"{what}: cannot parse {x!r} as a rational") from exc
    if type(x).__name__ == "fmpq":  # python-flint
        return Fraction(int(x.p), int(x.q))
    raise MDPValidationError(f"{what}: {x!r} of type {type(x).__name__} is not an exact rational")


def is_exact_scalar(x) -> bool:
    """True for values that ``to_fraction`` accepts without loss."""
    if isinstance(x, (bool, float, np.floating)):
        return False
    return isinstance(x, (int, Fraction, Rational, str, np.integer)) or type(x).__name__ == "fmpq"


def canonical_rows(indptr: np.ndarray, num: np.ndarray, den: np.ndarray):
    """Divide each row's numerators and denominator by their common gcd (vectorized)."""
    num = np.asarray(num, dtype=np.int64)
    den = np.asarray(den, dtype=np.int64)
    n_rows = len(indptr) - 1
    if n_rows == 0:
        return num, den
    g = den.copy()
    if len(num):
        starts = indptr[:-1]
        nonempty = np.diff(indptr) > 0
        row_g = np.zeros(n_rows, dtype=np.int64)
        row_g[nonempty] = np.gcd.reduceat(num, starts[nonempty])
        g = np.gcd(g, row_g)
    g[g == 0] = 1
    return num // np.repeat(g, np.diff(indptr)), den // g


def rows_from_fractions(rows: list[dict[int, Fraction]]):
    """Canonical (indptr, indices, num, den) from a list of {column: Fraction} rows."""
    indptr = np.zeros(len(rows) + 1, dtype=np.int64)
    indices: list[int] = []
    nums: list[int] = []
    dens = np.ones(len(rows), dtype=np.int64)
    for i, row in enumerate(rows):
        cols = sorted(c for c, p in row.items() if p != 0)
        d = math.lcm(1, *(row[c].denominator for c in cols))
        if d >= INT_LIMIT:
            raise ExactOverflowError(f"action {i}: common denominator {d} exceeds 2^62")
        dens[i] = d
        for c in cols:
            indices.append(c)
            nums.append(int(row[c] * d))
        indptr[i + 1] = len(indices)
    return indptr, np.asarray(indices, dtype=np.int64), np.asarray(nums, dtype=np.int64), dens


def fractions_to_float(values: np.ndarray) -> np.ndarray:
    """Nearest float64 of each Fraction in an object array."""
    return np.array([float(v) for v in values], dtype=np.float64)


def floats_to_fractions(values: np.ndarray, max_denominator: int | None) -> np.ndarray:
    """Object array of Fractions: the float's exact value, or its best approximation."""
    out = np.empty(len(values), dtype=object)
    for i, v in enumerate(np.asarray(values, dtype=np.float64).tolist()):
        fr = Fraction(v)
        out[i] = fr.limit_denominator(max_denominator) if max_denominator else fr
    return out


def exact_matvec(M, v: np.ndarray) -> np.ndarray:
    """T(a) . v for every action a of an exact MDP, as an object array of Fraction.

    ``v`` is an object array of Fractions over the states (ints are promoted).
    """
    if M.n_actions == 0:
        return np.zeros(0, dtype=object)
    v = np.array([Fraction(x) for x in v], dtype=object) if len(v) and not isinstance(v[0], Fraction) else v
    prod = M.T_num.astype(object) * v[M.T.indices]
    sums = np.add.reduceat(prod, M.T.indptr[:-1])
    return sums / M.T_den.astype(object)
