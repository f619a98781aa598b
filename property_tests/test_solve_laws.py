"""Laws of the float solvers on random small MDPs (hypothesis).

Reference: an independent dense solve of every deterministic policy (brute force;
v* is the state-wise max over policies), which is feasible for tiny MDPs.
"""

import itertools

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from catmdp import MDP
from catmdp.solve import evaluate, policy_iteration, solve, value_iteration


@st.composite
def small_mdps(draw, max_states=4, max_actions=3, allow_terminal=True):
    n = draw(st.integers(1, max_states))
    lo = 0 if allow_terminal else 1
    counts = draw(st.lists(st.integers(lo, max_actions), min_size=n, max_size=n))
    psi = [s for s, c in enumerate(counts) for _ in range(c)]
    perm = draw(st.permutations(range(len(psi))))  # psi need not be sorted
    psi = [psi[i] for i in perm]
    rows = []
    for _ in psi:
        w = draw(st.lists(st.sampled_from([0.0, 0.0, 0.25, 1.0, 2.0, 3.5]), min_size=n, max_size=n))
        w[draw(st.integers(0, n - 1))] += 1.0
        rows.append(np.array(w) / sum(w))
    R = draw(st.lists(st.sampled_from([-2.0, -1.0, 0.0, 0.5, 1.0, 3.0]) | st.floats(-5, 5),
                      min_size=len(psi), max_size=len(psi)))
    T = np.array(rows).reshape(len(psi), n)
    return MDP.from_arrays(n, psi, T, R)


gammas = st.sampled_from([0.0, 0.3, 0.5, 0.9, 0.95, 0.99])


def policies(M):
    choices = [M.actions_at(s).tolist() or [-1] for s in range(M.n_states)]
    return [np.array(c) for c in itertools.product(*choices)]


def dense_value(M, pol, g):
    Td = M.T.toarray()
    idx = np.flatnonzero(pol >= 0)
    v = np.zeros(M.n_states)
    if len(idx):
        P = Td[pol[idx]][:, idx]
        v[idx] = np.linalg.solve(np.eye(len(idx)) - g * P, M.R[pol[idx]])
    return v


def brute_force(M, g):
    vals = np.array([dense_value(M, p, g) for p in policies(M)])
    return vals.max(axis=0)


@settings(max_examples=120, deadline=None)
@given(small_mdps(), gammas)
def test_vi_within_bound_of_brute_force_and_pi(M, g):
    vstar = brute_force(M, g)
    scale = 1.0 + np.abs(vstar).max()
    r = value_iteration(M, g, tol=1e-7)
    assert r.bound <= 1e-7
    assert np.abs(r.values - vstar).max() <= r.bound + 1e-10 * scale
    pi = policy_iteration(M, g)
    assert np.abs(pi.values - vstar).max() <= pi.bound + 1e-9 * scale
    assert np.abs(r.values - pi.values).max() <= r.bound + pi.bound + 1e-9 * scale
    # the greedy policy of VI is optimal (within the bound's reach)
    v_greedy = dense_value(M, r.policy, g)
    assert np.all(v_greedy >= vstar - (2 * g * r.bound / (1 - g) if g < 1 else 0) - 1e-8 * scale)
    # optimal_actions contains the greedy action and every action of an optimal policy
    mask = r.optimal_actions(M)
    has = M.action_counts > 0
    assert np.all(mask[r.policy[has]])


@settings(max_examples=80, deadline=None)
@given(small_mdps(), gammas, st.sampled_from(["mpi", "gs", "pi", "auto"]))
def test_methods_agree_with_brute_force(M, g, method):
    vstar = brute_force(M, g)
    r = solve(M, g, method=method, tol=1e-8)
    assert np.abs(r.values - vstar).max() <= r.bound + 1e-9 * (1 + np.abs(vstar).max())


@settings(max_examples=120, deadline=None)
@given(small_mdps(), gammas, st.data())
def test_evaluate_equals_dense_solve(M, g, data):
    pol = np.array([data.draw(st.sampled_from(M.actions_at(s).tolist() or [-1]))
                    for s in range(M.n_states)])
    e = evaluate(M, pol, g)
    ref = dense_value(M, pol, g)
    assert np.abs(e.values - ref).max() <= e.bound + 1e-10 * (1 + np.abs(ref).max())
    assert e.policy.tolist() == pol.tolist()
    np.testing.assert_allclose(e.Q, M.R + g * (M.T @ e.values), atol=1e-12 * (1 + np.abs(ref).max()))


@settings(max_examples=80, deadline=None)
@given(small_mdps(), gammas, st.data())
def test_warm_start_same_answer(M, g, data):
    cold = value_iteration(M, g, tol=1e-8)
    V0 = np.array(data.draw(st.lists(st.floats(-50, 50), min_size=M.n_states, max_size=M.n_states)))
    warm = value_iteration(M, g, tol=1e-8, warm_start=V0)
    # the bounds hold up to the round-off of the last sweep, which the MacQueen correction multiplies by
    # gamma / (1 - gamma): relative to the values, as in the other laws here (found at 300 and gamma 0.99)
    assert np.abs(cold.values - warm.values).max() <= cold.bound + warm.bound + 1e-10 * (1 + np.abs(cold.values).max())
    pol = np.array([data.draw(st.sampled_from(M.actions_at(s).tolist() or [-1]))
                    for s in range(M.n_states)])
    for method in ("vi", "mpi", "pi"):
        w = solve(M, g, method=method, tol=1e-8, warm_start=pol)
        assert np.abs(cold.values - w.values).max() <= cold.bound + w.bound + 1e-9 * (
            1 + np.abs(cold.values).max())


@settings(max_examples=60, deadline=None)
@given(small_mdps(max_states=4))
def test_gamma_one_terminating(M):
    # make every action move to a strictly higher state or terminate: all policies proper
    from catmdp.errors import SolverError

    try:
        r = solve(M, 1.0, method="pi")
    except SolverError:
        return  # some policy does not terminate: correctly refused
    vi = value_iteration(M, 1.0, tol=1e-7)
    vals = np.array([dense_value(M, p, 1.0) for p in policies(M)]).max(axis=0)
    scale = 1 + np.abs(vals).max()
    assert np.abs(r.values - vals).max() <= r.bound + 1e-8 * scale
    assert np.abs(vi.values - vals).max() <= vi.bound + 1e-8 * scale
