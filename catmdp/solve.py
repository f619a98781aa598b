"""Solvers: value iteration, policy iteration, policy evaluation (float and exact).

Conventions, used everywhere in catmdp:

- Objective: maximise the expected discounted sum of rewards,
  v*(s) = max_{a in psi^-1(s)} R(a) + gamma * sum_s' T(a)(s') v*(s').
- A state with no actions is terminal with value 0; its policy entry is -1.
- Discount 0 <= gamma < 1; gamma = 1 only where every policy reaches a terminal
  state with probability 1 (checked: the sub-MDP of the non-terminal states must
  have no end component, else ``SolverError`` naming a state of one).
- Ties in argmax are broken by the lowest action index; ``SolveResult.optimal_actions``
  gives the whole argmax set (Theorem 3 needs sets, not one action).
- Policies are int64 arrays with one action index per state (-1 at terminal
  states); an action must be taken at its own state (``psi[policy[s]] == s``).
- Bad input raises ``catmdp.errors.SolverError`` (naming the offending state);
  an iterative solver that runs out of iterations raises ``ConvergenceError``.
- Every float result carries a *guaranteed* bound ``bound >= ||values - v*||_inf``
  (up to float64 round-off in the last sweep, which the correction below multiplies by
  gamma/(1-gamma): ~1e-14 of ||values|| at gamma 0.99), derived
  from the MacQueen / span-seminorm bounds: for any vector V with D = BV - V
  (D = 0 at terminal states),

      BV + gamma/(1-gamma) min D  <=  v*  <=  BV + gamma/(1-gamma) max D,

  so the returned midpoint BV + gamma/(1-gamma) (min D + max D)/2 is within
  gamma/(1-gamma) (max D - min D)/2 of v*.  For gamma = 1 (all policies proper)
  the analogous bound V + c_- m <= v* <= V + c_+ m is used, with c_-/c_+ the
  min/max of D (and 0) and m the maximal expected number of steps to termination.

Methods (``solve(M, gamma, method=...)``):

- ``"vi"``: Jacobi value iteration; one sweep is one sparse product over all
  actions followed by a segmented max (no Python loop over states or actions).
- ``"mpi"``: modified policy iteration -- a full Bellman sweep chooses the greedy
  policy, then several cheap sweeps over only that policy's rows (1/k of the
  work with k actions per state); stops with the same guaranteed full-sweep bound.
- ``"gs"``: layered Gauss-Seidel for long horizons.  States are ordered by their
  BFS distance to the terminal states (``scipy.sparse.csgraph``), and a sweep
  updates one distance layer at a time with the values of the layers already
  updated, so value information travels from the goal across the whole state
  space in one sweep instead of one step per sweep.  Stops with a Jacobi
  check sweep and the guaranteed bound.
- ``"pi"``: Howard policy iteration with ``evaluate`` (linear solves).
- ``"auto"``: ``"pi"`` for gamma = 1; ``"gs"`` when terminal states exist and
  the BFS layering is deep (>= 32 layers; the long-horizon case, e.g. grids
  with a goal); otherwise ``"mpi"`` (fast-mixing MDPs such as random ones).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph as csgraph
import scipy.sparse.linalg as spla

from .errors import ConvergenceError, SolverError

try:  # the C++ kernel behind ``csr_array @ vector``, without the Python overhead
    from scipy.sparse._sparsetools import csr_matvec as _csr_matvec
except ImportError:  # pragma: no cover
    _csr_matvec = None

DEFAULT_TOL = 1e-8
"""Default target for the guaranteed bound on ||values - v*||_inf."""

OPTIMAL_ATOL = 1e-9
"""Default absolute tolerance of ``optimal_actions``."""

DIRECT_MAX_STATES = 20_000
"""``evaluate`` uses a sparse direct solve (SuperLU) up to this many states."""


@dataclass(frozen=True, eq=False)
class SolveResult:
    """Result of a solver.

    ``values`` (per state) and ``Q`` (per action of the paper's set A) are float64
    arrays, or object arrays of ``fractions.Fraction`` when ``exact``; ``policy`` is
    one action index per state (-1 where a state has no actions); ``iterations`` is
    the number of sweeps or improvement steps; ``residual`` is the final Bellman
    residual ||B v - v||_inf; ``bound`` a guaranteed bound on ||values - v*||_inf
    (0 when exact); ``backups`` counts action backups (one per action per sweep).
    ``Q`` is R + gamma T values, so |Q - q*| <= gamma * bound.
    """

    values: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    iterations: int
    residual: float
    bound: float
    method: str
    exact: bool = False
    backups: int = 0
    gamma: float | Fraction | None = None

    def optimal_actions(self, M, atol: float = OPTIMAL_ATOL) -> np.ndarray:
        """Boolean mask over actions: the argmax set at each state (see ``optimal_actions``).

        For a float result the tolerance used is ``atol + 2 * gamma * bound``, so
        that every truly optimal action is in the set."""
        if self.exact:
            return optimal_actions(M, self.Q, 0)
        g = 1.0 if self.gamma is None else float(self.gamma)
        return optimal_actions(M, self.Q, atol + 2.0 * g * float(self.bound))


# ------------------------------------------------------------------ preparation


class _Prep:
    """Per-MDP arrays for vectorised sweeps (cached weakly per MDP object)."""

    def __init__(self, M):
        self.n = n = M.n_states
        self.nA = M.n_actions
        psi = M.psi
        counts = M.action_counts
        self.counts = counts
        self.has = counts > 0
        self.terminal = ~self.has
        self.any_terminal = bool(self.terminal.any())
        self.sorted = bool(np.all(psi[1:] >= psi[:-1])) if len(psi) > 1 else True
        if self.sorted:
            self.order = None
            self.T = M.T
            self.R = M.R
        else:
            self.order = M.action_order
            self.T = M.T[self.order]
            self.R = M.R[self.order]
        starts = M.action_starts[:-1]
        self.ne_starts = starts[self.has]
        self.ne_counts = counts[self.has]
        k = int(counts[0]) if n else 0
        # equal number of actions everywhere: strided max is fastest
        self.uniform = n > 0 and k > 0 and bool(np.all(counts == k))
        self.k = k
        self.orig_index = (np.arange(self.nA, dtype=np.int64) if self.order is None
                           else self.order.astype(np.int64))


_PREP_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _prep(M) -> _Prep:
    try:
        return _PREP_CACHE[M]
    except (KeyError, TypeError):
        p = _Prep(M)
        try:
            _PREP_CACHE[M] = p
        except TypeError:  # pragma: no cover
            pass
        return p


def _matvec(T: sp.csr_array, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """y = T @ x for a float64 CSR, via the C++ kernel (into ``out`` if given)."""
    if out is None:
        out = np.zeros(T.shape[0], dtype=np.float64)
    else:
        out.fill(0.0)
    if _csr_matvec is not None and T.dtype == np.float64 and x.dtype == np.float64:
        _csr_matvec(T.shape[0], T.shape[1], T.indptr, T.indices, T.data, x, out)
        return out
    out[:] = T @ x  # pragma: no cover
    return out


def _segmax(p: _Prep, Qs: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Per-state max of Q (in sorted order) into ``out`` (0 at terminal states)."""
    if p.uniform:
        k = p.k
        if k == 1:
            out[:] = Qs
        else:
            np.maximum(Qs[0::k], Qs[1::k], out=out)
            for j in range(2, k):
                np.maximum(out, Qs[j::k], out=out)
        return out
    out.fill(0.0)
    if len(p.ne_starts):
        out[p.has] = np.maximum.reduceat(Qs, p.ne_starts)
    return out


def _segargmax(p: _Prep, Qs: np.ndarray, vmax: np.ndarray) -> np.ndarray:
    """Greedy policy: lowest action index attaining the (exact) max; -1 at terminals."""
    pol = np.full(p.n, -1, dtype=np.int64)
    if not len(p.ne_starts):
        return pol
    vb = np.repeat(vmax[p.has], p.ne_counts)
    cand = np.where(Qs >= vb, p.orig_index, np.iinfo(np.int64).max)
    pol[p.has] = np.minimum.reduceat(cand, p.ne_starts)
    return pol


# ------------------------------------------------------------------ validation


def _check_gamma(gamma, allow_one=True) -> float:
    try:
        g = float(Fraction(gamma)) if isinstance(gamma, str) else float(gamma)
    except (TypeError, ValueError) as exc:
        raise SolverError(f"discount gamma = {gamma!r} is not a number") from exc
    if not np.isfinite(g) or g < 0 or g > 1 or (g == 1 and not allow_one):
        raise SolverError(f"discount gamma = {gamma!r} must satisfy 0 <= gamma < 1 "
                          "(gamma = 1 only when every policy terminates)")
    return g


def _check_policy(M, policy) -> np.ndarray:
    pol = np.asarray(policy)
    if pol.ndim != 1 or len(pol) != M.n_states:
        raise SolverError(f"policy has shape {pol.shape}, expected one action per state "
                          f"({M.n_states},)")
    if pol.dtype.kind not in "iu":
        if pol.dtype.kind == "f" and np.all(np.isfinite(pol)) and np.all(pol == np.round(pol)):
            pol = pol.astype(np.int64)
        else:
            raise SolverError(f"policy must hold integer action indices, got dtype {pol.dtype}")
    pol = pol.astype(np.int64, copy=False)
    has = M.action_counts > 0
    bad = np.flatnonzero(~has & (pol != -1))
    if len(bad):
        s = int(bad[0])
        raise SolverError(f"policy at {M.state_name(s)}: the state has no actions (terminal), "
                          f"its entry must be -1, got {pol[s]}")
    inrange = (pol >= 0) & (pol < M.n_actions)
    bad = np.flatnonzero(has & ~inrange)
    if len(bad):
        s = int(bad[0])
        raise SolverError(f"policy at {M.state_name(s)}: {pol[s]} is not an action index "
                          f"(n_actions = {M.n_actions})")
    idx = np.flatnonzero(has)
    wrong = idx[M.psi[pol[idx]] != idx]
    if len(wrong):
        s = int(wrong[0])
        raise SolverError(f"policy at {M.state_name(s)}: {M.action_name(int(pol[s]))} is not "
                          f"an action of {M.state_name(s)}")
    return pol


def _check_values(M, V, what="warm start") -> np.ndarray:
    V = np.asarray(V)
    if V.ndim != 1 or len(V) != M.n_states:
        raise SolverError(f"{what} has shape {V.shape}, expected one value per state ({M.n_states},)")
    try:
        V = V.astype(np.float64)
    except (TypeError, ValueError) as exc:
        raise SolverError(f"{what} is not numeric: {exc}") from exc
    bad = np.flatnonzero(~np.isfinite(V))
    if len(bad):
        s = int(bad[0])
        raise SolverError(f"{what} at {M.state_name(s)} is {V[s]}, not a finite number")
    return V


def _initial_values(M, gamma, warm_start) -> np.ndarray:
    """Starting vector: zeros, given values, or the value of a given policy."""
    if warm_start is None:
        return np.zeros(M.n_states)
    arr = np.asarray(warm_start)
    if arr.dtype.kind in "iu":
        return evaluate(M, arr, gamma).values.copy()
    V = _check_values(M, arr).copy()
    V[M.action_counts == 0] = 0.0
    return V


def check_terminating(M) -> None:
    """Raise ``SolverError`` unless every policy reaches a terminal state w.p. 1.

    Equivalently the sub-MDP of non-terminal states has no end component: the
    greatest set C of states, each with an action supported in C and all of C
    strongly connected by such actions, is empty.  Computed by alternately
    dropping actions that leave their strongly connected component (csgraph) and
    states left without actions, until stable (vectorised, O(nnz) per round).
    """
    n = M.n_states
    T = M.T
    rows = np.repeat(np.arange(M.n_actions), np.diff(T.indptr))
    alive_a = np.ones(M.n_actions, dtype=bool)
    alive_s = M.action_counts > 0
    while True:
        # actions reaching a dead state leave every candidate end component
        leaves = np.bincount(rows, weights=(~alive_s[T.indices]).astype(np.float64),
                             minlength=M.n_actions) > 0
        alive_a &= ~leaves
        keep = alive_a[rows]
        G = sp.csr_array((np.ones(int(keep.sum())), (M.psi[rows[keep]], T.indices[keep])),
                         shape=(n, n))
        _, lab = csgraph.connected_components(G, directed=True, connection="strong")
        out_scc = np.bincount(rows, weights=(lab[T.indices] != lab[M.psi[rows]]).astype(np.float64),
                              minlength=M.n_actions) > 0
        new_a = alive_a & ~out_scc
        new_s = alive_s & (np.bincount(M.psi[new_a], minlength=n) > 0)
        if np.array_equal(new_a, alive_a) and np.array_equal(new_s, alive_s):
            break
        alive_a, alive_s = new_a, new_s
    if alive_s.any():
        s = int(np.flatnonzero(alive_s)[0])
        raise SolverError(f"gamma = 1 needs every policy to terminate, but a policy can stay "
                          f"forever in a set of non-terminal states containing {M.state_name(s)}")


def _max_steps(M) -> np.ndarray:
    """m(s) = max over policies of the expected number of steps to termination (gamma = 1)."""
    from .mdp import MDP

    ones = MDP(M.n_states, M.psi, M.T, np.ones(M.n_actions))
    res = _howard(ones, 1.0, None, 10_000, need_bound=False)
    return res.values


# ------------------------------------------------------------------ helpers


def q_values(M, V, gamma) -> np.ndarray:
    """Q = R + gamma * T @ V over all actions (float64)."""
    g = _check_gamma(gamma)
    V = _check_values(M, V, "values")
    return M.R + g * _matvec(M.T, V)


def greedy(M, V, gamma=None) -> np.ndarray:
    """Greedy policy: ``greedy(M, Q)`` for action values Q (one per action), or
    ``greedy(M, V, gamma)`` for state values V.  Lowest action index among exact
    ties; -1 at states with no actions."""
    p = _prep(M)
    if gamma is None:
        Q = np.asarray(V, dtype=np.float64)
        if Q.shape != (M.n_actions,):
            raise SolverError(f"greedy(M, Q): Q has shape {Q.shape}, expected ({M.n_actions},); "
                              "pass gamma to give state values")
    else:
        Q = q_values(M, V, gamma)
    Qs = Q if p.order is None else Q[p.order]
    vmax = _segmax(p, Qs, np.empty(M.n_states))
    return _segargmax(p, Qs, vmax)


def optimal_actions(M, Q, atol: float = OPTIMAL_ATOL) -> np.ndarray:
    """Boolean mask over actions: a is in the argmax set at psi(a), i.e.
    |Q[a] - max_{b in psi^-1(psi(a))} Q[b]| <= atol.

    ``atol`` is absolute, in units of value.  Exact (Fraction) Q with atol = 0
    compares exactly.  With a float Q carrying error bound e (e.g. ``gamma *
    result.bound``) use atol >= 2e so that no optimal action is missed.
    """
    Q = np.asarray(Q)
    if Q.shape != (M.n_actions,):
        raise SolverError(f"Q has shape {Q.shape}, expected one value per action ({M.n_actions},)")
    if Q.dtype == object and atol == 0:
        from .exact_solve import exact_optimal_actions
        return exact_optimal_actions(M, Q)
    if Q.dtype == object:  # rationals with a tolerance: the same segmented max, over Fractions
        if M.n_actions == 0:
            return np.zeros(0, dtype=bool)
        has = M.action_counts > 0
        best = np.empty(M.n_states, dtype=object)
        best[has] = np.maximum.reduceat(Q[M.action_order], M.action_starts[:-1][has])
        return np.asarray(abs(Q - best[M.psi]) <= atol, dtype=bool)
    p = _prep(M)
    Qf = Q.astype(np.float64)
    Qs = Qf if p.order is None else Qf[p.order]
    vmax = _segmax(p, Qs, np.empty(M.n_states))
    return np.abs(Qf - vmax[M.psi]) <= atol


def _bellman(p: _Prep, V: np.ndarray, g: float, Qs: np.ndarray, BV: np.ndarray) -> None:
    """One Bellman sweep in place: Qs = R + g T V (actions in sorted order), BV = segmented max."""
    _matvec(p.T, V, Qs)
    Qs *= g
    Qs += p.R
    _segmax(p, Qs, BV)


def _corrected(v: np.ndarray, Bv: np.ndarray, g: float, steps) -> tuple[np.ndarray, float, float, float]:
    """MacQueen correction of one backup Bv of v: (values, guaranteed bound, min D, max D)
    with D = Bv - v.  For gamma < 1, v* lies in Bv + gamma/(1-gamma) [min D, max D]; for
    gamma = 1, in v + [min D, max D] * m with m = ``steps()`` the expected steps to the end."""
    D = Bv - v
    dmin, dmax = min(float(D.min(initial=0.0)), 0.0), max(float(D.max(initial=0.0)), 0.0)
    if g < 1.0:
        c = g / (1.0 - g)
        return Bv + c * (dmin + dmax) / 2.0, c * (dmax - dmin) / 2.0, dmin, dmax
    if dmax - dmin <= 0:
        return v.copy(), 0.0, dmin, dmax
    m = steps()
    return v + (dmin + dmax) / 2.0 * m, (dmax - dmin) / 2.0 * float(m.max(initial=0.0)), dmin, dmax


def _result(M, p, values, gamma, iterations, residual, bound, method, backups) -> SolveResult:
    Q = M.R + gamma * _matvec(M.T, values)
    pol = greedy(M, Q)
    return SolveResult(values, Q, pol, int(iterations), float(residual), float(bound), method,
                       False, int(backups), gamma)


# ------------------------------------------------------------------ value iteration


def value_iteration(M, gamma, tol: float = DEFAULT_TOL, max_iter: int = 100_000,
                    warm_start=None) -> SolveResult:
    """Jacobi value iteration with span-seminorm (MacQueen) stopping.

    One sweep: Q = R + gamma * (T @ V) over all actions (one sparse product), then
    a segmented max over the actions of each state.  With D = BV - V (0 at terminal
    states) and gamma < 1, v* lies in [BV + gamma/(1-gamma) min D, BV + gamma/(1-gamma)
    max D]; iteration stops when half that width, gamma/(1-gamma) (max D - min D)/2,
    is <= ``tol``, and returns the midpoint.  So ``result.bound`` (<= tol) is a
    guaranteed bound on ||values - v*||_inf.  For gamma = 1 (checked: all policies
    terminate) the width is (max(D,0) - min(D,0)) * max_s m(s) with m the maximal
    expected steps to termination, and the midpoint BV + (c_- + c_+)/2 m is returned.

    ``warm_start``: state values (float array, terminal entries ignored) or a policy
    (int array, evaluated exactly to give the start vector).
    Raises ``ConvergenceError`` after ``max_iter`` sweeps.
    """
    g = _check_gamma(gamma)
    if tol <= 0 or not np.isfinite(tol):
        raise SolverError(f"tol = {tol!r} must be positive")
    p = _prep(M)
    n = M.n_states
    m = None
    if g == 1.0:
        check_terminating(M)
        m = _max_steps(M)
    V = _initial_values(M, g, warm_start)
    if p.nA == 0:
        return _result(M, p, np.zeros(n), g, 0, 0.0, 0.0, "value_iteration", 0)
    Qs = np.empty(p.nA)
    BV = np.empty(n)
    it = 0
    while True:
        _bellman(p, V, g, Qs, BV)
        it += 1
        D = BV - V
        dmin, dmax = float(D.min()), float(D.max())
        if p.any_terminal:  # D = 0 at terminal states
            dmin, dmax = min(dmin, 0.0), max(dmax, 0.0)
        resid = max(abs(dmin), abs(dmax))
        if m is None:
            c = g / (1.0 - g)
            width = c * (dmax - dmin) / 2.0
            if width <= tol or it >= max_iter:
                values = BV + c * (dmin + dmax) / 2.0
                values[p.terminal] = 0.0
                break
        else:
            mm = float(m.max()) if len(m) else 0.0
            width = (dmax - dmin) / 2.0 * mm
            if width <= tol or it >= max_iter:
                values = V + (dmin + dmax) / 2.0 * m
                values[p.terminal] = 0.0
                break
        V, BV = BV, V
    if width > tol:
        raise ConvergenceError(f"value iteration: bound {width:.3g} > tol {tol:.3g} after "
                               f"{it} sweeps (largest residual at "
                               f"{M.state_name(int(np.argmax(np.abs(D))))})")
    return _result(M, p, values, g, it, resid, width, "value_iteration", it * p.nA)


# ------------------------------------------------------------------ modified PI


try:
    from scipy.sparse._sparsetools import csr_row_index as _csr_row_index
except ImportError:  # pragma: no cover
    _csr_row_index = None


def _policy_rows(p: _Prep, pos: np.ndarray):
    """CSR of the rows at the given positions (in sorted action order) and their rewards."""
    T = p.T
    it = T.indptr.dtype
    pos = pos.astype(it, copy=False)
    lens = np.diff(T.indptr)[pos]
    new_ptr = np.zeros(len(pos) + 1, dtype=it)
    np.cumsum(lens, out=new_ptr[1:])
    nnz = int(new_ptr[-1])
    if _csr_row_index is not None and T.indices.dtype == it:
        Bj = np.empty(nnz, dtype=T.indices.dtype)
        Bx = np.empty(nnz, dtype=T.data.dtype)
        _csr_row_index(len(pos), pos, T.indptr, T.indices, T.data, Bj, Bx)
        P = sp.csr_array((Bx, Bj, new_ptr), shape=(len(pos), T.shape[1]))
    else:  # pragma: no cover
        P = T[pos]
    return P, p.R[pos]


def _patch_rows(p: _Prep, P: sp.csr_array, r: np.ndarray, rows: np.ndarray, pos: np.ndarray) -> bool:
    """Overwrite rows ``rows`` of P (and r) in place with T's rows ``pos`` when their
    lengths agree (returns False, changing nothing, otherwise)."""
    T = p.T
    old = P.indptr[rows + 1] - P.indptr[rows]
    new = T.indptr[pos + 1] - T.indptr[pos]
    if not np.array_equal(old, new):
        return False
    tot = int(new.sum())
    off = np.arange(tot) - np.repeat(np.cumsum(new) - new, new)
    dst = np.repeat(P.indptr[rows], new) + off
    src = np.repeat(T.indptr[pos], new) + off
    P.data[dst] = T.data[src]
    P.indices[dst] = T.indices[src]
    r[rows] = p.R[pos]
    return True


def _greedy_pos(p: _Prep, Qs: np.ndarray, BV: np.ndarray, inv_cache: list) -> np.ndarray:
    """Positions (in sorted action order) of the greedy action of each non-terminal state."""
    if p.uniform:
        pos = np.argmax(Qs.reshape(p.n, p.k), axis=1)
        pos += np.arange(0, p.n * p.k, p.k)
        return pos
    pol = _segargmax(p, Qs, BV)
    if not inv_cache:
        inv = np.empty(p.nA, dtype=np.int64)
        inv[p.orig_index] = np.arange(p.nA)
        inv_cache.append(inv)
    return inv_cache[0][pol[p.has]]


def modified_policy_iteration(M, gamma, tol: float = DEFAULT_TOL, max_iter: int = 100_000,
                              warm_start=None, inner: int | None = None,
                              inner_ratio: float = 0.01, max_inner: int = 100,
                              switch_frac: float = 0.01) -> SolveResult:
    """Modified policy iteration with the guaranteed MacQueen bound of ``value_iteration``.

    Each round: one full Bellman sweep (all actions) gives the greedy policy and the
    bound.  While the greedy policy still changes at more than ``switch_frac`` of the
    states, rounds are plain value iteration sweeps.  Afterwards, if the bound is not
    yet <= tol, sweeps V <- r_pi + gamma P_pi V over only the
    greedy policy's rows follow (cost 1/k of a full sweep with k actions per state;
    the policy's rows are extracted once and patched in place where it changes):
    ``inner`` of them if given, else adaptively until the policy's own span bound is
    below ``inner_ratio`` times the last full-sweep bound (or tol/2), at most
    ``max_inner``.  The bound is valid for any iterate, so the stopping rule and the
    guarantee are those of value iteration.  ``iterations`` counts full sweeps;
    ``backups`` all action backups (full and policy sweeps).
    """
    g = _check_gamma(gamma, allow_one=False)
    p = _prep(M)
    n = M.n_states
    V = _initial_values(M, g, warm_start)
    if p.nA == 0:
        return _result(M, p, np.zeros(n), g, 0, 0.0, 0.0, "modified_policy_iteration", 0)
    c = g / (1.0 - g)
    Qs = np.empty(p.nA)
    BV = np.empty(n)
    it = backups = 0
    has = p.has
    nh = int(has.sum())
    tmp = np.empty(nh)
    prev_pol = None
    inv_cache: list = []
    P: sp.csr_array | None = None
    r: np.ndarray = np.zeros(0)  # the policy's rewards, set with P
    while True:
        _bellman(p, V, g, Qs, BV)
        it += 1
        backups += p.nA
        D = BV - V
        dmin, dmax = float(D.min()), float(D.max())
        if p.any_terminal:
            dmin, dmax = min(dmin, 0.0), max(dmax, 0.0)
        width = c * (dmax - dmin) / 2.0
        if width <= tol or it >= max_iter:
            values = BV + c * (dmin + dmax) / 2.0
            values[p.terminal] = 0.0
            break
        # greedy policy (positions in sorted action order)
        pos = _greedy_pos(p, Qs, BV, inv_cache)
        changed: np.ndarray | None
        if prev_pol is not None:
            changed = np.flatnonzero(pos != prev_pol)
            frac = len(changed) / max(nh, 1)
        else:
            changed, frac = None, 1.0
        prev_pol = pos
        V, BV = BV, V
        if P is None and frac > switch_frac:
            continue  # policy still changing a lot: plain value iteration sweep
        if P is None:
            P, r = _policy_rows(p, pos)
        elif changed is not None and len(changed) and not _patch_rows(p, P, r, changed, pos[changed]):
            P, r = _policy_rows(p, pos)
        # policy sweeps (terminal entries of V stay 0)
        goal = max(tol / 2.0, inner_ratio * width)
        n_inner = max_inner if inner is None else inner
        for _ in range(n_inner):
            _matvec(P, V, tmp)
            tmp *= g
            tmp += r
            backups += nh
            if inner is None:
                d = tmp - V[has] if p.any_terminal else tmp - V
                lo, hi = float(d.min()), float(d.max())
                if p.any_terminal:
                    lo, hi = min(lo, 0.0), max(hi, 0.0)
            if p.any_terminal:
                V[has] = tmp
            else:
                V, tmp = tmp, V
            if inner is None and c * (hi - lo) / 2.0 <= goal:
                break
    if width > tol:
        raise ConvergenceError(f"modified policy iteration: bound {width:.3g} > tol {tol:.3g} "
                               f"after {it} rounds")
    return _result(M, p, values, g, it, max(abs(dmin), abs(dmax)), width,
                   "modified_policy_iteration", backups)


# ------------------------------------------------------------------ layered Gauss-Seidel


class _Layers:
    """States grouped by BFS distance to the terminal states, actions regrouped to match."""

    def __init__(self, M, p: _Prep):
        n = M.n_states
        T = M.T
        rows = np.repeat(np.arange(M.n_actions), np.diff(T.indptr))
        # reverse graph: s' -> psi(a)
        G = sp.csr_array((np.ones(T.nnz), (T.indices, M.psi[rows])), shape=(n, n))
        sources = np.flatnonzero(p.terminal)
        if len(sources):
            dist = csgraph.dijkstra(G, directed=True, indices=sources, unweighted=True,
                                    min_only=True)
        else:
            dist = np.zeros(n)
        finite = np.isfinite(dist)
        top = int(dist[finite].max()) if finite.any() else 0
        dist = np.where(finite, dist, top + 1).astype(np.int64)
        self.depth = top
        order_s = np.argsort(dist, kind="stable")
        order_s = order_s[p.has[order_s]]  # terminal states never updated
        lay_s = dist[order_s]
        # actions grouped by the layer of their state, then by state
        act_key = np.argsort(dist[M.psi] * (n + 1) + M.psi, kind="stable")
        T2 = T[act_key]
        R2 = M.R[act_key]
        lay_a = dist[M.psi[act_key]]
        self.blocks = []
        cuts_s = np.flatnonzero(np.diff(lay_s)) + 1
        s_bounds = np.concatenate([[0], cuts_s, [len(order_s)]])
        cuts_a = np.flatnonzero(np.diff(lay_a)) + 1
        a_bounds = np.concatenate([[0], cuts_a, [len(lay_a)]])
        counts = M.action_counts
        for b in range(len(s_bounds) - 1):
            st = order_s[s_bounds[b]:s_bounds[b + 1]]
            a0, a1 = a_bounds[b], a_bounds[b + 1]
            Tb = T2[a0:a1]
            seg = np.zeros(len(st), dtype=np.int64)
            np.cumsum(counts[st][:-1], out=seg[1:])
            self.blocks.append((st, Tb, R2[a0:a1], seg, np.empty(a1 - a0)))


def _gs_sweep(L: _Layers, V: np.ndarray, g: float):
    for st, Tb, Rb, seg, buf in L.blocks:
        _matvec(Tb, V, buf)
        buf *= g
        buf += Rb
        V[st] = np.maximum.reduceat(buf, seg)


def gauss_seidel(M, gamma, tol: float = DEFAULT_TOL, max_iter: int = 100_000,
                 warm_start=None) -> SolveResult:
    """Layered Gauss-Seidel value iteration (long horizons; see the module docstring).

    Sweeps update the BFS layers around the terminal states in increasing distance,
    each with the freshest values, starting (without warm start) from the sub-solution
    V0 = min(min R, 0)/(1-gamma) at non-terminal states, so that the iterates increase
    monotonically and the goal's value spreads outwards in a single sweep.  When a
    sweep changes V by less than tol (1-gamma)/gamma, one Jacobi sweep computes the
    guaranteed MacQueen bound of ``value_iteration``; it stops when that bound is
    <= tol.  ``iterations`` counts Gauss-Seidel plus Jacobi check sweeps.
    """
    g = _check_gamma(gamma, allow_one=False)
    p = _prep(M)
    n = M.n_states
    V = _initial_values(M, g, warm_start)
    if p.nA == 0:
        return _result(M, p, np.zeros(n), g, 0, 0.0, 0.0, "gauss_seidel", 0)
    if warm_start is None:
        # a sub-solution (B V0 >= V0): Gauss-Seidel then increases monotonically to v*
        V[p.has] = min(float(M.R.min()), 0.0) / (1.0 - g)
    L = _layers(M, p)
    c = g / (1.0 - g)
    Qs = np.empty(p.nA)
    BV = np.empty(n)
    it = 0
    target = tol / c if c > 0 else np.inf
    while True:
        old = V.copy()
        _gs_sweep(L, V, g)
        it += 1
        change = float(np.max(np.abs(V - old))) if n else 0.0
        if change <= target or it >= max_iter:
            _matvec(p.T, V, Qs)
            Qs *= g
            Qs += p.R
            _segmax(p, Qs, BV)
            it += 1
            D = BV - V
            dmin, dmax = min(float(D.min()), 0.0), max(float(D.max()), 0.0)
            width = c * (dmax - dmin) / 2.0
            if width <= tol or it >= max_iter:
                values = BV + c * (dmin + dmax) / 2.0
                values[p.terminal] = 0.0
                break
            target = min(target, change) / 4.0
    if width > tol:
        raise ConvergenceError(f"Gauss-Seidel: bound {width:.3g} > tol {tol:.3g} after {it} sweeps")
    return _result(M, p, values, g, it, max(abs(dmin), abs(dmax)), width, "gauss_seidel",
                   it * p.nA)


_LAYER_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _layers(M, p) -> _Layers:
    try:
        return _LAYER_CACHE[M]
    except KeyError:
        L = _Layers(M, p)
        _LAYER_CACHE[M] = L
        return L


# ------------------------------------------------------------------ evaluation


def _policy_system(M, pol, g):
    """(P_pi restricted to non-terminal states, r_pi, non-terminal index)."""
    has = M.action_counts > 0
    idx = np.flatnonzero(has)
    acts = pol[idx]
    P = M.T[acts]
    # columns of terminal states drop out (their value is 0)
    newcol = np.full(M.n_states, -1, dtype=np.int64)
    newcol[idx] = np.arange(len(idx))
    cols = newcol[P.indices]
    keep = cols >= 0
    rows = np.repeat(np.arange(len(idx)), np.diff(P.indptr))
    Pn = sp.csr_array((P.data[keep], (rows[keep], cols[keep])), shape=(len(idx), len(idx)))
    return Pn, M.R[acts], idx


def evaluate(M, policy, gamma, tol: float = 1e-10, method: str = "auto",
             x0: np.ndarray | None = None) -> SolveResult:
    """Value of a deterministic policy: the solution of (I - gamma P_pi) v = r_pi.

    ``method``: ``"direct"`` (scipy SuperLU, ``spsolve``), ``"iterative"`` (BiCGSTAB
    from ``x0``), or ``"auto"``: direct up to ``DIRECT_MAX_STATES`` states, iterative
    above.  The answer is then corrected with one policy backup and the MacQueen
    bound of the single-policy Bellman operator (gamma < 1) or the expected-steps bound
    (gamma = 1; the policy must terminate), so ``bound`` is guaranteed; an iterative
    solve that does not reach ``tol`` falls back to a direct solve (or raises
    ``ConvergenceError`` when too large).  Returns a ``SolveResult`` with Q = R + gamma T v
    and ``policy`` the given policy.
    """
    g = _check_gamma(gamma)
    pol = _check_policy(M, policy)
    n = M.n_states
    Pn, r, idx = _policy_system(M, pol, g)
    k = len(idx)
    A = sp.csr_array(sp.identity(k, format="csr") - g * Pn)
    if g == 1.0 and k:
        # the policy must terminate: no closed class among non-terminal states
        ncomp, lab = csgraph.connected_components(Pn, directed=True, connection="strong")
        # a sink component (no edge to another component) with no way to a terminal
        # state is a closed class: the policy never terminates from it
        leak = np.diff(M.T[pol[idx]].indptr) > np.diff(Pn.indptr)  # reaches a terminal
        comp_leak = np.bincount(lab, weights=leak.astype(np.float64), minlength=ncomp)
        src = lab[np.repeat(np.arange(k), np.diff(Pn.indptr))]
        cross = src != lab[Pn.indices]
        comp_out = np.bincount(src[cross], minlength=ncomp)
        closed = (comp_out == 0) & (comp_leak == 0)
        if closed.any():
            s = int(idx[np.flatnonzero(closed[lab])[0]])
            raise SolverError(f"gamma = 1: the policy never terminates from {M.state_name(s)}")
    use_direct = method == "direct" or (method == "auto" and k <= DIRECT_MAX_STATES)
    if method not in ("auto", "direct", "iterative"):
        raise SolverError(f"unknown evaluation method {method!r}")
    v = None
    if k and not use_direct:
        start = None if x0 is None else np.asarray(x0, dtype=np.float64)[idx]
        scale = max(1.0, float(np.abs(r).max()))
        try:
            v, info = spla.bicgstab(A, r, x0=start, rtol=tol * (1 - g if g < 1 else 1e-3) / scale,
                                    atol=0.0, maxiter=20_000)
        except TypeError:  # scipy < 1.12 spells rtol as tol
            v, info = spla.bicgstab(A, r, x0=start, tol=tol * (1 - g if g < 1 else 1e-3) / scale,
                                    atol=0.0, maxiter=20_000)
        if info != 0 or not np.all(np.isfinite(v)):
            if k > 20 * DIRECT_MAX_STATES:
                raise ConvergenceError(f"evaluate: BiCGSTAB did not converge (info={info}) "
                                       f"on {k} states")
            v = None
    if k and v is None:
        v = spla.spsolve(A.tocsc(), r) if k > 1 else np.array([r[0] / A.toarray()[0, 0]])
    vals = np.zeros(n)
    if k:
        vals[idx] = v
    # one policy backup + guaranteed bound
    Bv = np.zeros(n)
    if k:
        Bv[idx] = r + g * _matvec(Pn, vals[idx])

    def steps() -> np.ndarray:  # expected steps to termination under the policy (gamma = 1)
        m = np.zeros(n)
        m[idx] = spla.spsolve(A.tocsc(), np.ones(k)) if k > 1 else 1.0 / A.toarray()[0, 0]
        return m

    values, bound, dmin, dmax = _corrected(vals, Bv, g, steps)
    values[~(M.action_counts > 0)] = 0.0
    Q = M.R + g * _matvec(M.T, values)
    return SolveResult(values, Q, pol, 1, max(-dmin, dmax), float(bound), "evaluate",
                       False, M.n_actions, g)


# ------------------------------------------------------------------ policy iteration


def _howard(M, g, warm_start, max_iter, need_bound=True, eval_method="auto") -> SolveResult:
    p = _prep(M)
    n = M.n_states
    if warm_start is None:
        pol = greedy(M, M.R)
    else:
        arr = np.asarray(warm_start)
        pol = (_check_policy(M, arr) if arr.dtype.kind in "iu"
               else greedy(M, _check_values(M, arr), g))
    if p.nA == 0:
        return _result(M, p, np.zeros(n), g, 0, 0.0, 0.0, "policy_iteration", 0)
    it = 0
    x0 = None
    while True:
        ev = evaluate(M, pol, g, method=eval_method, x0=x0)
        it += 1
        v, Q = ev.values, ev.Q
        x0 = v
        # improve only where strictly (beyond round-off) better, to avoid cycling
        Qs = Q if p.order is None else Q[p.order]
        vmax = _segmax(p, Qs, np.empty(n))
        cur = np.zeros(n)
        has = p.has
        cur[has] = Q[pol[has]]
        eps = 1e-12 * max(1.0, float(np.abs(v).max(initial=0.0)))
        improve = vmax > cur + eps
        if not improve.any() or it >= max_iter:
            break
        newpol = _segargmax(p, Qs, vmax)
        pol = np.where(improve, newpol, pol)
    if improve.any():
        raise ConvergenceError(f"policy iteration: policy still changing after {it} steps "
                               f"(at {M.state_name(int(np.flatnonzero(improve)[0]))})")
    backups = it * p.nA
    if not need_bound:
        return SolveResult(v, Q, pol, it, 0.0, 0.0, "policy_iteration", False, backups, g)
    # guaranteed bound from one full Bellman backup of v
    values, bound, dmin, dmax = _corrected(v, vmax, g, lambda: _max_steps(M))
    values[p.terminal] = 0.0
    Q = M.R + g * _matvec(M.T, values)
    return SolveResult(values, Q, greedy(M, Q), it, max(-dmin, dmax), float(bound),
                       "policy_iteration", False, backups + p.nA, g)


def policy_iteration(M, gamma, exact: bool = False, warm_start=None,
                     max_iter: int = 10_000) -> SolveResult:
    """Howard policy iteration: evaluate the policy exactly (``evaluate``), switch to
    the greedy action wherever it is better by more than 1e-12 (relative), repeat
    until no state improves.  ``bound`` is the guaranteed MacQueen bound of the final
    values (typically ~1e-12).  ``warm_start``: a policy (ints) or state values
    (floats, their greedy policy is the start); default the myopic greedy policy.

    ``exact=True`` (requires ``M.is_exact`` and a rational gamma: int, Fraction or
    'p/q' string) delegates to ``catmdp.exact_solve.policy_iteration_exact``,
    which returns Fraction arrays with ``exact=True``.
    """
    if exact:
        if not M.is_exact:
            raise SolverError("policy_iteration(exact=True) needs an exact MDP (MDP.from_exact)")
        if isinstance(gamma, (float, np.floating)):
            raise SolverError(f"exact policy iteration needs a rational gamma (int, Fraction or "
                              f"'p/q' string), got float {gamma!r}")
        try:
            gq = Fraction(gamma)
        except (TypeError, ValueError) as exc:
            raise SolverError(f"gamma = {gamma!r} is not a rational") from exc
        _check_gamma(gq)
        from .exact_solve import policy_iteration_exact

        return policy_iteration_exact(M, gq, warm_start=warm_start)
    g = _check_gamma(gamma)
    if g == 1.0:
        check_terminating(M)
    return _howard(M, g, warm_start, max_iter)


# ------------------------------------------------------------------ dispatcher


def solve(M, gamma, method: str = "auto", tol: float = DEFAULT_TOL, warm_start=None,
          **kw) -> SolveResult:
    """Solve M with the named method (``"auto"``, ``"vi"``, ``"mpi"``, ``"gs"``, ``"pi"``,
    ``"exact"``); see the module docstring for what ``"auto"`` picks and why."""
    g = _check_gamma(gamma)
    if method == "auto":
        p = _prep(M)
        if g == 1.0:
            method = "pi"
        elif p.any_terminal and _layers(M, p).depth >= 32:
            method = "gs"
        else:
            method = "mpi"
    if method == "vi":
        return value_iteration(M, gamma, tol=tol, warm_start=warm_start, **kw)
    if method == "mpi":
        return modified_policy_iteration(M, gamma, tol=tol, warm_start=warm_start, **kw)
    if method == "gs":
        return gauss_seidel(M, gamma, tol=tol, warm_start=warm_start, **kw)
    if method == "pi":
        return policy_iteration(M, gamma, warm_start=warm_start, **kw)
    if method == "exact":
        return policy_iteration(M, gamma, exact=True, warm_start=warm_start, **kw)
    raise SolverError(f"unknown method {method!r} (auto, vi, mpi, gs, pi, exact)")


__all__ = ["SolveResult", "value_iteration", "modified_policy_iteration", "gauss_seidel",
           "policy_iteration", "evaluate", "greedy", "q_values", "optimal_actions", "solve",
           "check_terminating", "DEFAULT_TOL", "OPTIMAL_ATOL"]
