"""Robust value iteration: each action's T trusted only up to an L1 radius.

An estimated MDP (``MDP.from_counts``) knows T(a) from n(a) samples; a transition seen
once is as likely luck as law.  The (s, a)-rectangular L1 robust MDP (Iyengar 2005;
Nilim & El Ghaoui 2005; the inner problem of UCRL2's extended value iteration, with min
for max) values each action at the worst distribution q near T(a):

    v(s) = max_{a in psi^-1(s)} R(a) + gamma min { q . v : q in U(a) },
    U(a) = { q a distribution on supp T(a) u {psi(a)} : ||q - T(a)||_1 <= r(a) }.

The support is the outcomes seen plus "no effect" (staying at psi(a)), so the adversary
can only re-weight what the samples showed, never invent an outcome.  The inner minimum
(a linear program) has a closed form: move delta = min(r/2, 1 - q_m) of mass from the
highest-valued successors, in order of value, to the lowest-valued one m.  The robust
Bellman operator is monotone, a gamma-contraction and shifts with constants
(B(v + c) = Bv + gamma c), so the span-seminorm (MacQueen) bounds of ``solve`` hold for it
unchanged: ``bound`` is a guaranteed bound on ||values - v_robust||_inf.

Cost per sweep: O(nnz) gathers and segmented sums over the support entries (nnz: the
entries of T plus one per action), and an O(nnz log nnz) sort only in the sweeps where the
states' ranking changed (no Python loop over states or actions; ``benchmarks/bench_robust.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .errors import ConvergenceError, SolverError
from .mdp import MDP
from .solve import DEFAULT_TOL, SolveResult, _check_gamma, _check_values, _corrected, _prep, _segmax, greedy

__all__ = ["robust_value_iteration", "worst_case"]


@dataclass(frozen=True)
class _Support:
    """supp T(a) u {psi(a)} per action, as one CSR (rows: actions in M's order)."""

    indptr: np.ndarray
    cols: np.ndarray
    p: np.ndarray
    rows: np.ndarray
    last: np.ndarray   # per row: the position of its last entry (rows are never empty)
    half: np.ndarray   # r(a) / 2 per row
    brk: np.ndarray    # per adjacent pair of entries: do they lie in different rows?


def _radius(M: MDP, radius) -> np.ndarray:
    r = np.asarray(radius, dtype=np.float64)
    if r.ndim == 0:
        r = np.full(M.n_actions, float(r))
    if r.shape != (M.n_actions,):
        raise SolverError(f"radius has shape {r.shape}, expected a number or one L1 radius per action "
                          f"({M.n_actions},)")
    bad = np.flatnonzero(~(np.isfinite(r) & (r >= 0)))
    if len(bad):
        k = int(bad[0])
        raise SolverError(f"radius of {M.action_name(k)} is {r[k]}: an L1 radius must be a finite number >= 0")
    return r


def _support(M: MDP, radius) -> _Support:
    r = _radius(M, radius)
    T = M.T.tocoo()
    nA = M.n_actions
    own = np.arange(nA)
    S = sp.csr_array(sp.coo_array((np.r_[T.data.astype(np.float64), np.zeros(nA)],
                                   (np.r_[T.row, own], np.r_[T.col, M.psi])), shape=(nA, M.n_states)))
    S.sum_duplicates()  # keeps the explicit zero of a "no effect" not seen in T
    indptr = S.indptr.astype(np.int64)
    rows = np.repeat(own, np.diff(indptr))
    return _Support(indptr, S.indices.astype(np.int64), S.data.astype(np.float64), rows, indptr[1:] - 1, r / 2.0,
                    rows[1:] != rows[:-1])


def _worst(sup: _Support, V: np.ndarray, order: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(order, q): the support entries sorted by row, then by value, highest first, and the
    worst distribution's weights in that order.  A previous ``order`` still sorted under V
    is kept (one O(nnz) check instead of the O(nnz log nnz) sort: value iteration's ranking
    of the states settles long before its values do)."""
    if order is None or not np.all((V[sup.cols[order[:-1]]] >= V[sup.cols[order[1:]]]) | sup.brk):
        order = np.lexsort((-V[sup.cols], sup.rows))
    ps = sup.p[order]
    csum = np.cumsum(ps)
    before = csum - ps - np.repeat(np.r_[0.0, csum[sup.last[:-1]]], np.diff(sup.indptr))
    delta = np.minimum(sup.half, np.maximum(1.0 - ps[sup.last], 0.0))
    take = np.clip(np.repeat(delta, np.diff(sup.indptr)) - before, 0.0, ps)
    take[sup.last] = 0.0  # the lowest-valued entry, last of its row, receives (and gives nothing, round-off aside)
    q = ps - take
    q[sup.last] += delta
    return order, q


def _robust_ev(sup: _Support, V: np.ndarray, order: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(min over U(a) of q . V per action, the entries' order it used)."""
    order, q = _worst(sup, V, order)
    return np.bincount(sup.rows, weights=q * V[sup.cols[order]], minlength=len(sup.last)), order


def worst_case(M: MDP, V, radius) -> MDP:
    """M with each T(a) replaced by its worst distribution in U(a) against the values V
    (float MDP, same states, actions and rewards).  At the robust fixed point v, ``v`` is the
    optimal value of ``worst_case(M, v, radius)``: the robust MDP is this MDP there."""
    V = _check_values(M, V, "values")
    sup = _support(M, radius)
    order, q = _worst(sup, V)
    T = sp.csr_array((q, (sup.rows[order], sup.cols[order])), shape=(M.n_actions, M.n_states))
    T.eliminate_zeros()
    return MDP.from_arrays(M.n_states, M.psi, T, M.R, state_labels=M.state_labels, action_labels=M.action_labels)


def robust_value_iteration(M: MDP, gamma, radius, tol: float = DEFAULT_TOL, max_iter: int = 100_000,
                           warm_start=None) -> SolveResult:
    """Value iteration with the robust Bellman operator above (``radius``: one L1 radius per
    action of M, or one for all; 0 is ``value_iteration``, >= 2 the worst observed outcome).
    0 <= gamma < 1.  Stops when the guaranteed bound is <= ``tol``; ``Q`` holds the robust
    action values R + gamma min_U q . values, ``policy`` their greedy policy."""
    g = _check_gamma(gamma, allow_one=False)
    if tol <= 0 or not np.isfinite(tol):
        raise SolverError(f"tol = {tol!r} must be positive")
    M = M.to_float()
    sup = _support(M, radius)
    p = _prep(M)
    n = M.n_states
    V = np.zeros(n) if warm_start is None else _check_values(M, warm_start).copy()
    V[p.terminal] = 0.0
    if M.n_actions == 0:
        return SolveResult(np.zeros(n), np.zeros(0), greedy(M, np.zeros(0)), 0, 0.0, 0.0,
                           "robust_value_iteration", False, 0, g)
    BV = np.empty(n)
    it = 0
    order = None
    while True:
        ev, order = _robust_ev(sup, V, order)
        Q = M.R + g * ev
        _segmax(p, Q if p.order is None else Q[p.order], BV)
        it += 1
        values, width, dmin, dmax = _corrected(V, BV, g, None)
        if width <= tol or it >= max_iter:
            values[p.terminal] = 0.0
            break
        V, BV = BV, V
    if width > tol:
        raise ConvergenceError(f"robust value iteration: bound {width:.3g} > tol {tol:.3g} after {it} sweeps "
                               f"(largest residual at {M.state_name(int(np.argmax(np.abs(BV - V))))})")
    Q = M.R + g * _robust_ev(sup, values, order)[0]
    return SolveResult(values, Q, greedy(M, Q), it, max(abs(dmin), abs(dmax)), width,
                       "robust_value_iteration", False, it * M.n_actions, g)
