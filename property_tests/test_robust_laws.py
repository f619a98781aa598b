"""Laws of ``catmdp.robust`` on random small MDPs (hypothesis).

The inner problem min { q . v : q in U(a) } is checked against an independent linear
program (``scipy.optimize.linprog``); the outer fixed point against ``value_iteration``
on the worst-case MDP it defines.
"""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from catmdp import MDP, value_iteration
from catmdp.robust import robust_value_iteration, worst_case
from catmdp.strategies import mdps

gammas = st.sampled_from([0.0, 0.5, 0.9, 0.95])
radii = st.sampled_from([0.0, 0.05, 0.3, 1.0, 1.7, 2.0, 3.0]) | st.floats(0, 2.5)


@st.composite
def problems(draw, min_actions=1):
    """(M with its actions in a random order, values V, one radius per action)."""
    M = draw(mdps(max_states=5, max_actions=7, exact=False, min_actions=min_actions))
    perm = np.array(draw(st.permutations(range(M.n_actions))), dtype=np.int64)
    M = MDP.from_arrays(M.n_states, M.psi[perm], M.T[perm], M.R[perm])
    V = np.array(draw(st.lists(st.floats(-5, 5), min_size=M.n_states, max_size=M.n_states)))
    r = np.array(draw(st.lists(radii, min_size=M.n_actions, max_size=M.n_actions)))
    return M, V, r


def lp_min(p, allowed, V, r):
    """min q . V over distributions q on ``allowed`` with ||q - p||_1 <= r (variables q, t)."""
    k = len(allowed)
    c = np.r_[V[allowed], np.zeros(k)]
    eye = np.eye(k)
    A_ub = np.block([[eye, -eye], [-eye, -eye], [np.zeros((1, k)), np.ones((1, k))]])
    b_ub = np.r_[p[allowed], -p[allowed], r]
    A_eq = np.r_[np.ones(k), np.zeros(k)][None, :]
    res = linprog(c, A_ub=A_ub, b_ub=b_ub, A_eq=A_eq, b_eq=[1.0], bounds=[(0, None)] * (2 * k), method="highs")
    assert res.status == 0
    return res.fun


@settings(max_examples=150, deadline=None)
@given(problems())
def test_worst_case_solves_the_inner_linear_program(prob):
    M, V, r = prob
    W = worst_case(M, V, r)
    T, Q = M.T.toarray(), W.T.toarray()
    for a in range(M.n_actions):
        p, q = T[a], Q[a]
        allowed = np.union1d(np.flatnonzero(p), [M.psi[a]])
        assert np.all(q >= -1e-12) and abs(q.sum() - 1) <= 1e-9
        assert np.all(q[np.setdiff1d(np.arange(M.n_states), allowed)] == 0)
        assert np.abs(q - p).sum() <= r[a] + 1e-9
        assert abs(q @ V - lp_min(p, allowed, V, r[a])) <= 1e-6  # HiGHS: feasibility to ~1e-7
    assert np.array_equal(W.psi, M.psi) and np.array_equal(W.R, M.R)


@settings(max_examples=150, deadline=None)
@given(problems(min_actions=0), gammas)
def test_radius_zero_is_value_iteration(prob, g):
    M, _, _ = prob
    rob, vi = robust_value_iteration(M, g, 0.0), value_iteration(M, g)
    assert np.allclose(rob.values, vi.values, atol=rob.bound + vi.bound + 1e-9)


@settings(max_examples=150, deadline=None)
@given(problems(), gammas, st.floats(0, 1))
def test_values_fall_as_the_radius_grows(prob, g, shrink):
    M, _, r = prob
    big, small = robust_value_iteration(M, g, r), robust_value_iteration(M, g, r * shrink)
    assert np.all(big.values <= small.values + big.bound + small.bound + 1e-9)
    vi = value_iteration(M, g)
    assert np.all(big.values <= vi.values + big.bound + vi.bound + 1e-9)


@settings(max_examples=150, deadline=None)
@given(problems(), gammas)
def test_robust_values_are_optimal_on_their_worst_case_mdp(prob, g):
    M, _, r = prob
    rob = robust_value_iteration(M, g, r)
    vi = value_iteration(worst_case(M, rob.values, r), g)
    slack = (1 + g / (1 - g)) * rob.bound + vi.bound + 1e-8
    assert np.allclose(rob.values, vi.values, atol=slack)
    assert np.allclose(rob.Q, vi.Q, atol=slack)


@settings(max_examples=150, deadline=None)
@given(problems(), gammas)
def test_radius_two_takes_the_worst_outcome_seen(prob, g):
    M, _, _ = prob
    rob = robust_value_iteration(M, g, 2.0)
    T = M.T.toarray()
    worst = np.array([rob.values[np.union1d(np.flatnonzero(T[a]), [M.psi[a]])].min() for a in range(M.n_actions)])
    assert np.allclose(rob.Q, M.R + g * worst, atol=g * rob.bound + 1e-9)
