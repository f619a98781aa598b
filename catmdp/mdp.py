"""MDPs in the paper's own form (Definition "MDP", section 3).

An MDP is M = (S, A, psi, T, R): a finite state set S = {0..n_states-1}, a
state-action set A = {0..n_actions-1}, psi: A -> S (the state each action is
taken at), T: A -> P_S (one CSR row per action, a probability distribution
over S) and R: A -> R.  A state with no actions is allowed (it is terminal).

Float MDPs hold float64 data; exact MDPs additionally hold canonical integer
rows (see ``catmdp.exact``) and ``Fraction`` rewards, and every check on them is
exact.  Tolerances on float MDPs are explicit arguments, default
``ATOL = 1e-9`` (absolute, per entry), documented wherever they are used.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from fractions import Fraction
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from . import exact as ex
from .errors import MDPValidationError

ATOL = 1e-9
"""Default absolute tolerance for float comparisons of probabilities and rewards."""


def _int_array(x, what: str) -> np.ndarray:
    arr = np.asarray(x)
    if arr.ndim != 1:
        raise MDPValidationError(f"{what} must be one-dimensional, got shape {arr.shape}")
    if arr.size == 0:
        return np.zeros(0, dtype=np.int64)
    if arr.dtype.kind not in "iu":
        if arr.dtype.kind == "f" and np.all(np.isfinite(arr)) and np.all(arr == np.round(arr)):
            arr = arr.astype(np.int64)
        else:
            raise MDPValidationError(f"{what} must hold integers, got dtype {arr.dtype}")
    return arr.astype(np.int64, copy=False)


def _row_ids(indptr: np.ndarray) -> np.ndarray:
    return np.repeat(np.arange(len(indptr) - 1, dtype=np.int64), np.diff(indptr))


@dataclass(frozen=True, eq=False)
class MDP:
    """A finite MDP (S, A, psi, T, R); construct with the ``from_*`` factories.

    Attributes: ``n_states``; ``psi`` (int64, one entry per action); ``T``
    (``scipy.sparse.csr_array`` of shape (n_actions, n_states), sorted indices, no
    stored zeros); ``R`` (float64 per action); optional ``state_labels`` and
    ``action_labels``; for exact MDPs ``T_num`` (int64, aligned with ``T.data``),
    ``T_den`` (int64 per action) and ``R_exact`` (object array of Fraction).
    """

    n_states: int
    psi: np.ndarray
    T: sp.csr_array
    R: np.ndarray
    state_labels: tuple | None = None
    action_labels: tuple | None = None
    # exact data: None on float MDPs (test ``is_exact`` first)
    T_num: np.ndarray = None  # type: ignore[assignment]
    T_den: np.ndarray = None  # type: ignore[assignment]
    R_exact: np.ndarray = None  # type: ignore[assignment]

    def __post_init__(self):
        _validate(self)

    @classmethod
    def trusted(cls, *fields) -> MDP:
        """Construct without validation, for data that catmdp built from valid MDPs (the
        apex of a colimit, a restriction): saves an O(nnz) pass on large models."""
        obj = object.__new__(cls)
        for name, value in zip(cls.__dataclass_fields__, fields):
            object.__setattr__(obj, name, value)
        for name in list(cls.__dataclass_fields__)[len(fields):]:
            object.__setattr__(obj, name, None)
        return obj

    # ----------------------------------------------------------------- basics
    @property
    def n_actions(self) -> int:
        return len(self.psi)

    @property
    def is_exact(self) -> bool:
        return self.T_num is not None

    @cached_property
    def action_order(self) -> np.ndarray:
        """Actions sorted by their state (stable), for segmented reductions."""
        return np.argsort(self.psi, kind="stable")

    @cached_property
    def action_counts(self) -> np.ndarray:
        """Number of actions at each state, |psi^-1(s)|."""
        return np.bincount(self.psi, minlength=self.n_states)

    @cached_property
    def action_starts(self) -> np.ndarray:
        """Offsets into ``action_order``: actions at s are order[starts[s]:starts[s+1]]."""
        out = np.zeros(self.n_states + 1, dtype=np.int64)
        np.cumsum(self.action_counts, out=out[1:])
        return out

    @cached_property
    def T_num_csr(self) -> sp.csr_array:
        """Exact numerators as an int64 csr_array (same structure as ``T``)."""
        return sp.csr_array((self.T_num, self.T.indices, self.T.indptr), shape=self.T.shape)

    def actions_at(self, s: int) -> np.ndarray:
        """The pre-image psi^-1(s), in increasing index order."""
        o, st = self.action_order, self.action_starts
        return o[st[s] : st[s + 1]]

    def state_name(self, s: int) -> str:
        if self.state_labels is not None:
            return f"state {s} ({self.state_labels[s]!r})"
        return f"state {s}"

    def action_name(self, a: int) -> str:
        lab = f" ({self.action_labels[a]!r})" if self.action_labels is not None else ""
        return f"action {a}{lab} at {self.state_name(int(self.psi[a]))}"

    def rewards(self) -> np.ndarray:
        """Rewards as exact Fractions (exact MDP) or floats."""
        return self.R_exact if self.is_exact else self.R

    def __repr__(self) -> str:
        kind = "exact" if self.is_exact else "float"
        return f"MDP({self.n_states} states, {self.n_actions} actions, {self.T.nnz} transitions, {kind})"

    # ------------------------------------------------------------- factories
    @classmethod
    def from_arrays(cls, n_states, psi, T, R, *, state_labels=None, action_labels=None):
        """Float MDP from psi (ints), T (dense or sparse, n_actions x n_states) and R.

        Rows of T must be distributions: non-negative, summing to 1 within ``ATOL``.
        """
        psi = _int_array(psi, "psi")
        T = _as_csr(T, (len(psi), int(n_states)))
        R = np.asarray(R, dtype=np.float64)
        return cls(int(n_states), psi, T, R, _tuple(state_labels), _tuple(action_labels))

    @classmethod
    def from_exact(cls, n_states, psi, T_num, T_den, R, *, state_labels=None, action_labels=None):
        """Exact MDP: ``T_num`` a sparse integer matrix (n_actions x n_states), row ``a``
        divided by ``T_den[a]``; ``R`` exact rationals (int, Fraction, 'p/q')."""
        psi = _int_array(psi, "psi")
        n_actions = len(psi)
        num = _as_csr(T_num, (n_actions, int(n_states)), dtype=np.int64)
        den = _int_array(np.broadcast_to(np.asarray(T_den), (n_actions,)), "T_den")
        if np.any(den <= 0):
            a = int(np.flatnonzero(den <= 0)[0])
            raise MDPValidationError(f"action {a}: denominator {den[a]} is not positive")
        n, d = ex.canonical_rows(num.indptr, num.data, den)
        R_exact = _exact_rewards(R, n_actions)
        return _exact_mdp(int(n_states), psi, num.indptr, num.indices, n, d, R_exact,
                          _tuple(state_labels), _tuple(action_labels))

    @classmethod
    def from_counts(cls, n_states, psi, counts, R, **labels):
        """Exact MDP with T(a)(s') = counts[a, s'] / sum_s' counts[a, s'] (estimated models)."""
        num = _as_csr(counts, (len(np.asarray(psi)), int(n_states)), dtype=np.int64)
        return cls.from_exact(n_states, psi, num, np.asarray(num.sum(axis=1)).ravel(), R, **labels)

    @classmethod
    def from_dict(cls, d: Mapping):
        """Build from a readable dict.

        ``{"states": ["s0", "s1"] or 2, "actions": {"go": {"state": "s0", "T": {"s1": "1/2",
        "s0": "1/2"}, "R": 1}, ...}}``; ``"actions"`` may also be a list of such dicts
        (each with an optional ``"name"``).  Exact when every probability and reward is
        an int, Fraction or 'p/q' string; float when any is a float.
        """
        if "states" not in d or "actions" not in d:
            raise MDPValidationError("MDP dict needs 'states' and 'actions'")
        states = d["states"]
        state_labels = tuple(range(states)) if isinstance(states, int) else tuple(states)
        index = {lab: i for i, lab in enumerate(state_labels)}
        if len(index) != len(state_labels):
            raise MDPValidationError("state labels must be unique")
        acts = d["actions"]
        items = list(acts.items()) if isinstance(acts, Mapping) else [
            (a.get("name", i), a) for i, a in enumerate(acts)]
        psi, rows, rewards, names = [], [], [], []

        def lookup(lab, where):
            if lab not in index:
                raise MDPValidationError(f"{where}: unknown state {lab!r}")
            return index[lab]

        for name, a in items:
            where = f"action {name!r}"
            if not isinstance(a, Mapping) or "state" not in a or "T" not in a:
                raise MDPValidationError(f"{where}: needs 'state' and 'T'")
            psi.append(lookup(a["state"], where))
            rows.append({lookup(s, where): p for s, p in a["T"].items()})
            rewards.append(a.get("R", 0))
            names.append(name)
        values = [p for r in rows for p in r.values()] + rewards
        kw = dict(state_labels=state_labels, action_labels=tuple(names))
        if all(ex.is_exact_scalar(v) for v in values):
            frows = [{c: ex.to_fraction(p, f"action {names[i]!r}") for c, p in r.items()}
                     for i, r in enumerate(rows)]
            for i, r in enumerate(frows):
                if any(p < 0 for p in r.values()):
                    raise MDPValidationError(f"action {names[i]!r}: negative probability")
            indptr, indices, num, den = ex.rows_from_fractions(frows)
            T = sp.csr_array((num, indices, indptr), shape=(len(rows), len(state_labels)))
            return cls.from_exact(len(state_labels), psi, T, den, rewards, **kw)
        T = sp.lil_array((len(rows), len(state_labels)))
        for i, r in enumerate(rows):
            for c, p in r.items():
                T[i, c] = float(p)
        return cls.from_arrays(len(state_labels), psi, T, [float(r) for r in rewards], **kw)

    def to_dict(self) -> dict:
        """The readable dict form (exact values as 'p/q' strings); inverse of ``from_dict``."""
        sl = self.state_labels or tuple(range(self.n_states))
        al = self.action_labels or tuple(range(self.n_actions))
        acts = []
        T = self.T
        for a in range(self.n_actions):
            lo, hi = T.indptr[a], T.indptr[a + 1]
            row: dict
            r: object
            if self.is_exact:
                row = {sl[c]: str(Fraction(int(n), int(self.T_den[a])))
                       for c, n in zip(T.indices[lo:hi], self.T_num[lo:hi])}
                r = str(self.R_exact[a])
            else:
                row = {sl[c]: float(p) for c, p in zip(T.indices[lo:hi], T.data[lo:hi])}
                r = float(self.R[a])
            acts.append({"name": al[a], "state": sl[self.psi[a]], "T": row, "R": r})
        return {"states": list(sl), "actions": acts}

    # ----------------------------------------------------------- conversions
    def to_float(self) -> MDP:
        """The same MDP with float64 data only."""
        if not self.is_exact:
            return self
        return MDP(self.n_states, self.psi, self.T, self.R, self.state_labels, self.action_labels)

    def to_exact(self, max_denominator: int | None = None) -> MDP:
        """Exact MDP from float data: each value's exact binary rational, or its best
        approximation with denominator <= ``max_denominator``.  Rows must then sum to 1
        exactly, else the offending action is named."""
        if self.is_exact:
            return self
        fr = ex.floats_to_fractions(self.T.data, max_denominator)
        rows = []
        ptr = self.T.indptr
        for a in range(self.n_actions):
            rows.append(dict(zip(self.T.indices[ptr[a]:ptr[a + 1]].tolist(), fr[ptr[a]:ptr[a + 1]])))
        indptr, indices, num, den = ex.rows_from_fractions(rows)
        T = sp.csr_array((num, indices, indptr), shape=self.T.shape)
        R = ex.floats_to_fractions(self.R, max_denominator)
        return MDP.from_exact(self.n_states, self.psi, T, den, R,
                              state_labels=self.state_labels, action_labels=self.action_labels)

    # ------------------------------------------------------------ sub-MDPs
    def restrict(self, states: np.ndarray, actions: np.ndarray) -> MDP:
        """The sub-MDP on ``states`` (increasing indices) and ``actions`` whose rows are
        supported in ``states``; states and actions are renumbered in the given order."""
        states = np.asarray(states, dtype=np.int64)
        actions = np.asarray(actions, dtype=np.int64)
        new_index = np.full(self.n_states, -1, dtype=np.int64)
        new_index[states] = np.arange(len(states))
        sub = self.T[actions]
        cols = new_index[sub.indices]
        if np.any(cols < 0):
            bad = int(actions[_row_ids(sub.indptr)[np.flatnonzero(cols < 0)[0]]])
            raise MDPValidationError(f"{self.action_name(bad)} leaves the chosen states")
        psi = new_index[self.psi[actions]]
        if np.any(psi < 0):
            bad = int(actions[np.flatnonzero(psi < 0)[0]])
            raise MDPValidationError(f"{self.action_name(bad)} is not at a chosen state")
        sl = None if self.state_labels is None else tuple(self.state_labels[i] for i in states)
        al = None if self.action_labels is None else tuple(self.action_labels[i] for i in actions)
        if self.is_exact:
            num = self.T_num[_take_rows_data(self.T.indptr, actions)]
            return _exact_mdp(len(states), psi, sub.indptr, cols, num, self.T_den[actions],
                              self.R_exact[actions], sl, al)
        T = sp.csr_array((sub.data, cols, sub.indptr), shape=(len(actions), len(states)))
        return MDP(len(states), psi, T, self.R[actions], sl, al)

    def same_as(self, other: MDP, atol: float = ATOL) -> bool:
        """Structural equality: same psi, same T and R (exactly on exact MDPs, else within atol)."""
        if self is other:
            return True
        if (self.n_states, self.n_actions) != (other.n_states, other.n_actions):
            return False
        if not np.array_equal(self.psi, other.psi):
            return False
        if self.is_exact and other.is_exact:
            return (np.array_equal(self.T.indptr, other.T.indptr)
                    and np.array_equal(self.T.indices, other.T.indices)
                    and np.array_equal(self.T_num, other.T_num)
                    and np.array_equal(self.T_den, other.T_den)
                    and bool(np.all(self.R_exact == other.R_exact)))
        dT = abs(self.T - other.T)
        return (dT.nnz == 0 or dT.max() <= atol) and bool(np.all(np.abs(self.R - other.R) <= atol))


# ---------------------------------------------------------------- helpers


def _tuple(x):
    return None if x is None else tuple(x)


def _as_csr(T, shape, dtype=np.float64) -> sp.csr_array:
    try:
        M = sp.csr_array(T) if sp.issparse(T) else sp.csr_array(np.asarray(T, dtype=dtype).reshape(shape))
    except (TypeError, ValueError) as exc:
        raise MDPValidationError(f"T must be a (n_actions x n_states) = {shape} matrix: {exc}") from exc
    if M.shape != shape:
        raise MDPValidationError(f"T has shape {M.shape}, expected (n_actions, n_states) = {shape}")
    if dtype == np.int64 and M.dtype.kind not in "iu":
        if M.dtype.kind == "f" and np.all(M.data == np.round(M.data)):
            pass
        else:
            raise MDPValidationError(f"exact numerators must be integers, got dtype {M.dtype}")
    M = M.astype(dtype)
    M.sum_duplicates()
    M.eliminate_zeros()
    M.sort_indices()
    return M


def _take_rows_data(indptr: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Selector (boolean mask or index array) of the data of the given rows, in order."""
    lens = np.diff(indptr)
    if len(rows) > 1 and np.all(rows[1:] > rows[:-1]):
        mask = np.zeros(len(lens), dtype=bool)
        mask[rows] = True
        return np.repeat(mask, lens)
    starts, lens = indptr[rows], lens[rows]
    if lens.sum() == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(starts - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens)
    return np.arange(lens.sum(), dtype=np.int64) + offs


def _exact_rewards(R, n_actions) -> np.ndarray:
    R_list = list(R) if not isinstance(R, np.ndarray) else R.tolist()
    if len(R_list) != n_actions:
        raise MDPValidationError(f"R has {len(R_list)} entries, expected one per action ({n_actions})")
    out = np.empty(n_actions, dtype=object)
    for a, r in enumerate(R_list):
        out[a] = ex.to_fraction(r, f"reward of action {a}")
    return out


def _exact_mdp(n_states, psi, indptr, indices, num, den, R_exact, sl, al, trusted=False) -> MDP:
    n_actions = len(psi)
    if np.any(den >= ex.INT_LIMIT):
        raise MDPValidationError("row denominators must be < 2^62")
    T = sp.csr_array((num / np.repeat(den, np.diff(indptr)), indices, indptr),
                     shape=(n_actions, n_states))
    R = ex.fractions_to_float(R_exact)
    make = MDP.trusted if trusted else MDP
    return make(n_states, psi, T, R, sl, al, np.asarray(num, dtype=np.int64),
                np.asarray(den, dtype=np.int64), R_exact)


def _validate(m: MDP) -> None:
    if not isinstance(m.n_states, (int, np.integer)) or m.n_states < 0:
        raise MDPValidationError(f"n_states must be a non-negative integer, got {m.n_states!r}")
    psi = m.psi
    if psi.ndim != 1 or psi.dtype.kind not in "iu":
        raise MDPValidationError("psi must be a one-dimensional integer array")
    bad = np.flatnonzero((psi < 0) | (psi >= m.n_states))
    if len(bad):
        raise MDPValidationError(f"action {bad[0]}: psi = {psi[bad[0]]} is not a state "
                                 f"(n_states = {m.n_states})")
    n_actions = len(psi)
    if not isinstance(m.T, sp.csr_array) or m.T.shape != (n_actions, m.n_states):
        raise MDPValidationError(f"T must be a csr_array of shape {(n_actions, m.n_states)}")
    R = m.R
    if R.ndim != 1 or len(R) != n_actions:
        raise MDPValidationError(f"R has shape {R.shape}, expected one entry per action ({n_actions})")
    if not np.all(np.isfinite(R)):
        a = int(np.flatnonzero(~np.isfinite(R))[0])
        raise MDPValidationError(f"{m_action(m, a)}: reward {R[a]} is not finite")
    data = m.T.data
    indptr = m.T.indptr

    def row_of(k: int) -> int:
        return int(np.searchsorted(indptr, k, side="right")) - 1

    if not np.all(np.isfinite(data)):
        k = int(np.flatnonzero(~np.isfinite(data))[0])
        raise MDPValidationError(f"{m_action(m, row_of(k))}: probability {data[k]} of reaching "
                                 f"state {m.T.indices[k]} is not finite")
    if np.any(data < 0):
        k = int(np.flatnonzero(data < 0)[0])
        raise MDPValidationError(f"{m_action(m, row_of(k))}: negative probability {data[k]} of "
                                 f"reaching state {m.T.indices[k]}")
    if m.T_num is not None:
        if m.T_den is None or m.R_exact is None or len(m.T_num) != len(data) or len(m.T_den) != n_actions:
            raise MDPValidationError("exact MDP needs T_num aligned with T.data, T_den and R_exact")
        sums = row_sums_int(m.T.indptr, m.T_num)
        bad = np.flatnonzero(sums != m.T_den)
        if len(bad):
            a = int(bad[0])
            raise MDPValidationError(f"{m_action(m, a)}: probabilities sum to "
                                     f"{Fraction(int(sums[a]), int(m.T_den[a]))}, not 1")
    else:
        sums = np.zeros(n_actions)
        nonempty = np.flatnonzero(np.diff(indptr) > 0)
        if len(nonempty):
            sums[nonempty] = np.add.reduceat(data, indptr[nonempty])
        bad = np.flatnonzero(np.abs(sums - 1.0) > ATOL)
        if len(bad):
            a = int(bad[0])
            raise MDPValidationError(f"{m_action(m, a)}: probabilities sum to {float(sums[a])!r}, not 1 "
                                     f"(tolerance {ATOL})")
    for lab, n, what in ((m.state_labels, m.n_states, "state"), (m.action_labels, n_actions, "action")):
        if lab is not None and len(lab) != n:
            raise MDPValidationError(f"{len(lab)} {what} labels for {n} {what}s")


def row_sums_int(indptr: np.ndarray, num: np.ndarray) -> np.ndarray:
    """Exact per-row sums of int64 data (empty rows sum to 0), vectorized."""
    out = np.zeros(len(indptr) - 1, dtype=np.int64)
    nonempty = np.flatnonzero(np.diff(indptr) > 0)
    if len(nonempty):
        out[nonempty] = np.add.reduceat(num, indptr[nonempty])
    return out


def m_action(m: MDP, a: int) -> str:
    """Name of action a, safe to call during validation."""
    lab = f" ({m.action_labels[a]!r})" if m.action_labels is not None and a < len(m.action_labels) else ""
    return f"action {a}{lab}"


def _rows_strictly_increasing(cols: np.ndarray, indptr: np.ndarray) -> bool:
    """True when the columns of every CSR row are strictly increasing (canonical)."""
    if len(cols) < 2:
        return True
    inc = cols[1:] > cols[:-1]
    starts = indptr[1:-1]
    inc[starts[(starts > 0) & (starts < len(cols))] - 1] = True
    return bool(inc.all())


def pushforward(m: MDP, f: np.ndarray, n_target: int, actions: np.ndarray | None = None):
    """f_* T(a) for the given actions (all by default), as a canonical CSR.

    Float MDPs: a float csr_array.  Exact MDPs: (csr_array of int64 numerators, int64
    row denominators), canonical, so equal distributions have equal representations.
    Cost O(nnz): rows on which f is increasing are relabelled in place; otherwise each
    row is sorted and its duplicates summed (scipy's C kernels, no Python loop).  The
    result may share its data array with ``m``: treat it as read-only.
    """
    T = m.T
    data = m.T_num if m.is_exact else T.data
    den = m.T_den
    indptr, indices = T.indptr, T.indices
    if actions is not None:
        actions = np.asarray(actions, dtype=np.int64)
        sel = _take_rows_data(T.indptr, actions)
        indptr = np.zeros(len(actions) + 1, dtype=np.int64)
        np.cumsum(np.diff(T.indptr)[actions], out=indptr[1:])
        indices, data = indices[sel], data[sel]
        den = None if den is None else den[actions]
    # int32 column indices where they fit, as scipy itself uses: 12 instead of 16 bytes per entry
    idx_type = np.int32 if n_target < 2**31 - 1 and len(indices) < 2**31 - 1 else np.int64
    cols = np.asarray(f).astype(idx_type, copy=False)[indices]
    shape = (len(indptr) - 1, n_target)
    if not _rows_strictly_increasing(cols, indptr):
        # copies: sum_duplicates sorts in place, and must never touch the MDP's own arrays
        P = sp.csr_array((data.copy() if actions is None else data, cols, indptr.copy()), shape=shape)
        P.sum_duplicates()  # sorts each row and merges equal columns
        indptr, cols, data = P.indptr, P.indices, P.data
        if m.is_exact:
            data, den = ex.canonical_rows(indptr, data, den)
    P = sp.csr_array((data, cols, indptr), shape=shape)
    return (P, den) if m.is_exact else P


def empty_mdp() -> MDP:
    """The empty MDP, the initial object of the category."""
    return MDP.from_exact(0, np.zeros(0, dtype=np.int64), sp.csr_array((0, 0), dtype=np.int64),
                          np.zeros(0, dtype=np.int64), [])


def point_mdp(rewards: Sequence = (0,)) -> MDP:
    """One state, one self-loop action per given reward value (the paper's pt is rewards=(0,)).

    ``point_mdp(V)`` is terminal among MDPs whose rewards lie in V; see ``docs/paper_errata.md``.
    """
    vals = list(rewards)
    n = len(vals)
    exact_vals = all(ex.is_exact_scalar(v) for v in vals)
    T = sp.csr_array((np.ones(n, dtype=np.int64), np.zeros(n, dtype=np.int64),
                      np.arange(n + 1, dtype=np.int64)), shape=(n, 1))
    if exact_vals:
        return MDP.from_exact(1, np.zeros(n, dtype=np.int64), T, np.ones(n, dtype=np.int64), vals)
    return MDP.from_arrays(1, np.zeros(n, dtype=np.int64), T.astype(np.float64), vals)
