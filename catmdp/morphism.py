"""Morphisms of MDPs (the paper's "Category of MDPs", section 3).

A morphism m = (f, g): M1 -> M2 is a state map f: S1 -> S2 and an action map
g: A1 -> A2 such that
  1. psi2 . g = f . psi1                       (condition "psi"),
  2. T2 . g = f_* . T1   (pushforward)         (condition "T"),
  3. R1 = R2 . g                               (condition "R").
On exact MDPs the checks are exact; on float MDPs ``atol`` (absolute, per
probability and per reward; default ``catmdp.ATOL``) is the documented tolerance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .errors import CompositionError, MorphismError, Violation
from .mdp import ATOL, MDP, _row_ids, empty_mdp, point_mdp, pushforward

MAX_REPORTED = 20
"""How many violations an error message spells out (all are counted)."""


def _map_array(x, n_source: int, n_target: int, what: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 1 or len(arr) != n_source:
        raise MorphismError(f"{what} must have one entry per source element ({n_source}), "
                            f"got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.dtype.kind not in "iu":
        raise MorphismError(f"{what} must hold integer indices, got dtype {arr.dtype}")
    arr = arr.astype(np.int64, copy=False)
    bad = np.flatnonzero((arr < 0) | (arr >= n_target))
    if len(bad):
        raise MorphismError(f"{what}[{bad[0]}] = {arr[bad[0]]} is out of range for a target "
                            f"with {n_target} elements")
    return arr


def _row_dict(T: sp.csr_array, row: int, num=None, den=None) -> dict:
    lo, hi = T.indptr[row], T.indptr[row + 1]
    cols = T.indices[lo:hi].tolist()
    if num is not None:
        from fractions import Fraction
        return {c: Fraction(int(n), int(den[row])) for c, n in zip(cols, num[lo:hi])}
    return dict(zip(cols, T.data[lo:hi].tolist()))


@dataclass(frozen=True, eq=False)
class Morphism:
    """A pair (f, g): source -> target; ``f`` maps states, ``g`` maps actions (int arrays).

    Construction checks only shapes and ranges; call ``check()`` for the three
    conditions.  ``m2 @ m1`` is the composite m2 . m1 (m1 first), as is ``m1.then(m2)``.
    """

    source: MDP
    target: MDP
    f: np.ndarray
    g: np.ndarray

    def __post_init__(self):
        object.__setattr__(self, "f", _map_array(self.f, self.source.n_states,
                                                 self.target.n_states, "f"))
        object.__setattr__(self, "g", _map_array(self.g, self.source.n_actions,
                                                 self.target.n_actions, "g"))

    def __repr__(self) -> str:
        return f"Morphism({self.source!r} -> {self.target!r})"

    # -------------------------------------------------------------- checks
    def violation_masks(self, atol: float = ATOL) -> dict[str, np.ndarray]:
        """Boolean masks over source actions: where each of psi, T, R fails (vectorized)."""
        M1, M2, f, g = self.source, self.target, self.f, self.g
        psi_bad = f[M1.psi] != M2.psi[g]
        exact = M1.is_exact and M2.is_exact
        T_bad = _transition_mismatch(M1, M2, f, g, atol, exact)
        if exact:
            R_bad = np.asarray(M1.R_exact != M2.R_exact[g], dtype=bool)
        else:
            R_bad = np.abs(M1.R - M2.R[g]) > atol
        return {"psi": psi_bad, "T": T_bad, "R": R_bad}

    def violations(self, atol: float = ATOL, limit: int | None = None) -> list[Violation]:
        """Every violated condition, one ``Violation`` per (condition, source action),
        with the two sides of the failed equation; at most ``limit`` if given."""
        M1, M2, f, g = self.source, self.target, self.f, self.g
        out: list[Violation] = []
        exact = M1.is_exact and M2.is_exact
        for cond, mask in self.violation_masks(atol).items():
            for a in np.flatnonzero(mask)[: None if limit is None else max(0, limit - len(out))]:
                a = int(a)
                lhs: object
                rhs: object
                if cond == "psi":
                    lhs, rhs = int(f[M1.psi[a]]), int(M2.psi[g[a]])
                elif cond == "T":
                    P = pushforward(M1 if exact else M1.to_float(), f, M2.n_states, np.array([a]))
                    lhs = _row_dict(P[0], 0, P[0].data, P[1]) if exact else _row_dict(P, 0)
                    rhs = (_row_dict(M2.T, int(g[a]), M2.T_num, M2.T_den) if exact
                           else _row_dict(M2.T, int(g[a])))
                else:
                    lhs = M1.R_exact[a] if exact else float(M1.R[a])
                    rhs = M2.R_exact[g[a]] if exact else float(M2.R[g[a]])
                out.append(Violation(cond, a, M1.action_name(a), lhs, rhs))
        return out

    def is_morphism(self, atol: float = ATOL) -> bool:
        return not any(m.any() for m in self.violation_masks(atol).values())

    def check(self, atol: float = ATOL) -> Morphism:
        """Raise ``MorphismError`` listing the violations; return self if there are none."""
        masks = self.violation_masks(atol)
        total = int(sum(m.sum() for m in masks.values()))
        if total:
            vs = self.violations(atol, limit=MAX_REPORTED)
            counts = ", ".join(f"{k}: {int(m.sum())}" for k, m in masks.items() if m.any())
            lines = "\n  ".join(str(v) for v in vs)
            raise MorphismError(f"not a morphism: {total} violations ({counts}); first {len(vs)}:\n  "
                                f"{lines}", tuple(vs))
        return self

    def is_injective(self) -> bool:
        return _injective(self.f) and _injective(self.g)

    def is_surjective(self) -> bool:
        return (_covers(self.f, self.target.n_states) and _covers(self.g, self.target.n_actions))

    def is_subprocess(self, atol: float = ATOL) -> bool:
        """Definition "Subprocess": an injective morphism."""
        return self.is_injective() and self.is_morphism(atol)

    def is_full(self) -> bool:
        """The psi square is cartesian: A1 = A2 x_{S2} S1 via a -> (g(a), psi1(a)).

        For a subprocess: every target action at a state f(s1) comes from A1.
        """
        M1, M2 = self.source, self.target
        if np.any(self.f[M1.psi] != M2.psi[self.g]):
            return False
        n_pairs = int(M2.action_counts[self.f].sum())
        if n_pairs != M1.n_actions:
            return False
        pairs = self.g * max(1, M1.n_states) + M1.psi
        return len(np.unique(pairs)) == M1.n_actions

    def kind(self) -> str:
        """'full' (full subprocess), 'subprocess' (injective) or 'morphism'."""
        if self.is_injective():
            return "full" if self.is_full() else "subprocess"
        return "morphism"

    def is_homomorphism(self) -> bool:
        """Surjective on states and, at every source state s, onto the target actions at f(s)
        (an MDP homomorphism in the sense of Ravindran and Barto; these preserve v*)."""
        M1, M2 = self.source, self.target
        if not _covers(self.f, M2.n_states) or np.any(self.f[M1.psi] != M2.psi[self.g]):
            return False
        pairs = np.unique(M1.psi.astype(np.int64) * max(1, M2.n_actions) + self.g)
        per_state = np.bincount(pairs // max(1, M2.n_actions), minlength=M1.n_states)
        return bool(np.all(per_state == M2.action_counts[self.f]))

    # ---------------------------------------------------------- composition
    def then(self, other: Morphism) -> Morphism:
        """The composite other . self (self first)."""
        if not _same_object(self.target, other.source):
            raise CompositionError(f"cannot compose: the target {self.target!r} of the first morphism "
                                   f"is not the source {other.source!r} of the second")
        return Morphism(self.source, other.target, other.f[self.f], other.g[self.g])

    def __matmul__(self, other: Morphism) -> Morphism:
        """``m2 @ m1`` is m2 . m1: first m1, then m2."""
        return other.then(self)

    def same_maps(self, other: Morphism) -> bool:
        """Equal as morphisms: same source, target and maps."""
        return (_same_object(self.source, other.source) and _same_object(self.target, other.target)
                and np.array_equal(self.f, other.f) and np.array_equal(self.g, other.g))


def _same_object(a: MDP, b: MDP) -> bool:
    return a is b or a.same_as(b, atol=0.0)


def _injective(x: np.ndarray) -> bool:
    return len(np.unique(x)) == len(x)


def _covers(x: np.ndarray, n: int) -> bool:
    return len(np.unique(x)) == n


def _transition_mismatch(M1: MDP, M2: MDP, f, g, atol: float, exact: bool) -> np.ndarray:
    """Actions a where f_* T1(a) != T2(g(a)) (exactly, or beyond atol per entry)."""
    n_actions = M1.n_actions
    if n_actions == 0:
        return np.zeros(0, dtype=bool)
    if exact:
        P, den = pushforward(M1, f, M2.n_states)
        Q = M2.T_num_csr[g]
        bad = den != M2.T_den[g]
        D = (P - Q).tocsr()
        D.eliminate_zeros()
        return bad | (np.diff(D.indptr) > 0)
    P = pushforward(M1.to_float(), f, M2.n_states)
    D = abs(P - M2.T[g]).tocsr()
    bad = np.zeros(n_actions, dtype=bool)
    rows = _row_ids(D.indptr)
    bad[rows[D.data > atol]] = True
    return bad


def identity(M: MDP) -> Morphism:
    """The identity morphism id_M."""
    return Morphism(M, M, np.arange(M.n_states), np.arange(M.n_actions))


def initial(M: MDP) -> Morphism:
    """The unique morphism from the empty MDP (the initial object) to M."""
    return Morphism(empty_mdp(), M, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))


def terminal(M: MDP, rewards=None) -> Morphism:
    """The unique morphism M -> pt_V, V the distinct rewards of M (or the given values).

    The paper's one-action pt is terminal only without rewards: reward preservation
    forces g(a) to be an action of reward R(a), so the terminal object of MDP is the
    one-state MDP with one self-loop action per real number, and pt_V = point_mdp(V)
    is terminal in the full subcategory of MDPs with rewards in V (docs/paper_errata.md).
    """
    R = M.rewards()
    if rewards is None:
        values, g = np.unique(R, return_inverse=True)
    else:
        values = np.unique(np.asarray(list(rewards), dtype=R.dtype))
        g = np.minimum(np.searchsorted(values, R), max(len(values) - 1, 0))
        missing = np.flatnonzero(values[g] != R) if len(values) else np.arange(len(R))
        if len(missing):
            a = int(missing[0])
            raise MorphismError(f"no morphism to pt_V: {M.action_name(a)} has reward {R[a]!r} not in V")
    P = point_mdp(values.tolist())
    return Morphism(M, P, np.zeros(M.n_states, dtype=np.int64), np.asarray(g, dtype=np.int64).ravel())
