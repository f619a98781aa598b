"""Solvers on small hand-computed MDPs: values, terminal states, ties, errors."""

from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from catmdp import MDP
from catmdp.errors import ConvergenceError, SolverError
from catmdp.solve import (
    SolveResult,
    check_terminating,
    evaluate,
    gauss_seidel,
    greedy,
    modified_policy_iteration,
    optimal_actions,
    policy_iteration,
    q_values,
    solve,
    value_iteration,
)

METHODS = ["vi", "mpi", "gs", "pi", "auto"]


def mdp(n, acts):
    """acts: list of (state, {succ: prob}, reward)."""
    psi = [a[0] for a in acts]
    T = np.zeros((len(acts), n))
    for i, (_, row, _) in enumerate(acts):
        for s, p in row.items():
            T[i, s] = p
    return MDP.from_arrays(n, psi, T, [a[2] for a in acts])


@pytest.fixture
def escape():
    # s0: stay (R=1) or go to terminal s1 (R=5).  gamma=1/2: staying is worth 1/(1-1/2)=2 < 5.
    return mdp(2, [(0, {0: 1.0}, 1.0), (0, {1: 1.0}, 5.0)])


@pytest.fixture
def chain():
    # s0 -> s1 (R=0), s1 -> s2 (R=10), s2 self-loop (R=0).  gamma=0.9: v = (9, 10, 0).
    return mdp(3, [(0, {1: 1.0}, 0.0), (1, {2: 1.0}, 10.0), (2, {2: 1.0}, 0.0)])


@pytest.mark.parametrize("method", METHODS)
def test_escape_values(escape, method):
    r = solve(escape, 0.5, method=method, tol=1e-10)
    assert isinstance(r, SolveResult)
    np.testing.assert_allclose(r.values, [5.0, 0.0], atol=1e-9)
    assert r.values[1] == 0.0  # terminal: exactly 0
    assert r.policy.tolist() == [1, -1]
    np.testing.assert_allclose(r.Q, [1 + 0.5 * 5, 5.0], atol=1e-9)
    assert r.bound <= 1e-10 or method == "pi"
    assert np.abs(r.values - [5, 0]).max() <= r.bound + 1e-12


@pytest.mark.parametrize("method", METHODS)
def test_chain_values(chain, method):
    r = solve(chain, 0.9, method=method)
    np.testing.assert_allclose(r.values, [9.0, 10.0, 0.0], atol=1e-8)
    assert r.policy.tolist() == [0, 1, 2]


def test_stochastic_self_loop():
    # s0: 1/2 stay, 1/2 to terminal s1, R = 1: v0 = 1 / (1 - gamma/2)
    M = mdp(2, [(0, {0: 0.5, 1: 0.5}, 1.0)])
    for g in (0.0, 0.3, 0.9, 0.999):
        r = value_iteration(M, g, tol=1e-9)
        assert abs(r.values[0] - 1 / (1 - g / 2)) <= r.bound + 1e-12
        assert r.bound <= 1e-9
        e = evaluate(M, [0, -1], g)
        assert abs(e.values[0] - 1 / (1 - g / 2)) < 1e-12
    # gamma = 1 is allowed: every policy terminates; v0 = 2
    assert check_terminating(M) is None
    for method in ("vi", "pi", "auto"):
        r = solve(M, 1, method=method, tol=1e-10)
        assert abs(r.values[0] - 2.0) <= max(r.bound, 1e-12) + 1e-12


def test_two_state_hand_computed():
    # s0: a0 -> s1 with R=1; a1 stays with R=0.  s1: b0 -> s0 with R=2; b1 -> s1 with R=1.5.
    # gamma = 0.5.  Optimal: alternate (a0, b0): v0 = 1 + v1/2, v1 = 2 + v0/2 -> v0 = 8/3, v1 = 10/3.
    M = mdp(2, [(0, {1: 1.0}, 1.0), (0, {0: 1.0}, 0.0), (1, {0: 1.0}, 2.0), (1, {1: 1.0}, 1.5)])
    for method in METHODS:
        r = solve(M, 0.5, method=method, tol=1e-11)
        np.testing.assert_allclose(r.values, [8 / 3, 10 / 3], atol=1e-10)
        assert r.policy.tolist() == [0, 2]
    np.testing.assert_allclose(q_values(M, [8 / 3, 10 / 3], 0.5), [1 + 5 / 3, 4 / 3, 2 + 4 / 3, 1.5 + 5 / 3])
    assert greedy(M, [8 / 3, 10 / 3], 0.5).tolist() == [0, 2]


def test_tie_breaking_lowest_index_and_argmax_set():
    # actions listed with psi unsorted: actions 0, 2 at s1; actions 1, 3 at s0; 1 and 3 identical.
    M = mdp(2, [(1, {0: 1.0}, 1.0), (0, {1: 1.0}, 2.0), (1, {1: 1.0}, 0.0), (0, {1: 1.0}, 2.0)])
    for method in METHODS:
        r = solve(M, 0.9, method=method)
        assert r.policy.tolist() == [1, 0]
        mask = r.optimal_actions(M)
        assert mask.tolist() == [True, True, False, True]
    assert greedy(M, np.array([0.0, 2.0, 0.0, 2.0])).tolist() == [1, 0]
    assert optimal_actions(M, np.array([1.0, 2.0, 0.0, 2.0 - 1e-12])).tolist() == [True, True, False, True]
    assert optimal_actions(M, np.array([1.0, 2.0, 0.0, 1.9]), atol=0.05).tolist() == [True, True, False, False]
    assert optimal_actions(M, np.array([1.0, 2.0, 0.0, 1.9]), atol=0.2).tolist() == [True, True, False, True]


def test_exact_q_optimal_actions():
    M = mdp(2, [(0, {0: 1.0}, 0.0), (0, {1: 1.0}, 0.0), (1, {1: 1.0}, 0.0)])
    Q = np.array([Fraction(1, 3), Fraction(1, 3), Fraction(0)], dtype=object)
    assert optimal_actions(M, Q, 0).tolist() == [True, True, True]


def test_terminal_only_and_empty():
    M = MDP.from_arrays(3, np.zeros(0, dtype=int), sp.csr_array((0, 3)), np.zeros(0))
    for method in METHODS:
        r = solve(M, 0.9, method=method)
        assert r.values.tolist() == [0.0, 0.0, 0.0]
        assert r.policy.tolist() == [-1, -1, -1]
    E = MDP.from_arrays(0, np.zeros(0, dtype=int), sp.csr_array((0, 0)), np.zeros(0))
    r = value_iteration(E, 0.5)
    assert len(r.values) == 0 and len(r.policy) == 0


def test_backups_and_iterations(chain):
    r = value_iteration(chain, 0.9)
    assert r.backups == r.iterations * chain.n_actions
    assert r.method == "value_iteration"
    assert r.residual >= 0


def test_warm_start_values_and_policy(chain):
    ref = value_iteration(chain, 0.9, tol=1e-10)
    r = value_iteration(chain, 0.9, tol=1e-10, warm_start=ref.values)
    assert r.iterations <= 2
    np.testing.assert_allclose(r.values, ref.values, atol=1e-9)
    r2 = value_iteration(chain, 0.9, tol=1e-10, warm_start=np.array([0, 1, 2]))
    np.testing.assert_allclose(r2.values, ref.values, atol=1e-9)
    r3 = policy_iteration(chain, 0.9, warm_start=np.array([0, 1, 2]))
    assert r3.iterations == 1
    r4 = policy_iteration(chain, 0.9, warm_start=ref.values)
    np.testing.assert_allclose(r4.values, ref.values, atol=1e-9)


def test_long_horizon_grid_methods_agree():
    # 30 x 30 deterministic grid, goal (terminal) at 0, step reward -1: v = -(1 - g^d)/(1 - g)
    w = 30
    n = w * w
    acts = []
    for s in range(1, n):
        x, y = s % w, s // w
        for dx, dy in ((0, -1), (1, 0), (0, 1), (-1, 0)):
            nx, ny = min(max(x + dx, 0), w - 1), min(max(y + dy, 0), w - 1)
            acts.append((s, {ny * w + nx: 1.0}, -1.0))
    M = mdp(n, acts)
    g = 0.999
    d = np.array([s % w + s // w for s in range(n)])
    exact = -(1 - g**d) / (1 - g)
    for method in ("gs", "mpi", "pi", "auto"):
        r = solve(M, g, method=method, tol=1e-7)
        assert np.abs(r.values - exact).max() <= max(r.bound, 1e-9) + 1e-9, method
    r = solve(M, g, method="auto")
    assert r.method == "gauss_seidel"
    assert r.iterations <= 5  # one layered sweep is exact here, one check sweep


# ------------------------------------------------------------------ errors


@pytest.mark.parametrize("gamma", [-0.1, 1.5, float("nan"), float("inf"), "abc", None])
def test_bad_gamma(chain, gamma):
    with pytest.raises(SolverError, match="gamma"):
        value_iteration(chain, gamma)
    with pytest.raises(SolverError):
        policy_iteration(chain, gamma)


def test_gamma_one_needs_termination(chain, escape):
    with pytest.raises(SolverError, match="state 2"):
        value_iteration(chain, 1.0)
    with pytest.raises(SolverError, match="terminate"):
        policy_iteration(escape, 1.0)  # s0 may stay forever
    with pytest.raises(SolverError, match="never terminates from state 0"):
        evaluate(escape, [0, -1], 1.0)
    r = evaluate(escape, [1, -1], 1.0)  # this policy terminates
    np.testing.assert_allclose(r.values, [5.0, 0.0])
    with pytest.raises(SolverError):
        modified_policy_iteration(mdp(2, [(0, {1: 1.0}, 1.0)]), 1.0)


def test_bad_policy(escape):
    with pytest.raises(SolverError, match="shape"):
        evaluate(escape, [0], 0.5)
    with pytest.raises(SolverError, match="state 1.*-1"):
        evaluate(escape, [0, 0], 0.5)
    with pytest.raises(SolverError, match="state 0.*not an action index"):
        evaluate(escape, [7, -1], 0.5)
    with pytest.raises(SolverError, match="state 0"):
        evaluate(escape, [-1, -1], 0.5)
    with pytest.raises(SolverError, match="integer"):
        evaluate(escape, [0.5, -1], 0.5)
    M = mdp(2, [(0, {1: 1.0}, 1.0), (1, {0: 1.0}, 0.0)])
    with pytest.raises(SolverError, match="action 1 at state 1 is not an action of state 0"):
        evaluate(M, [1, 0], 0.5)


def test_bad_warm_start(chain):
    with pytest.raises(SolverError, match="shape"):
        value_iteration(chain, 0.9, warm_start=np.zeros(2))
    with pytest.raises(SolverError, match="state 1"):
        value_iteration(chain, 0.9, warm_start=np.array([0.0, np.nan, 0.0]))
    with pytest.raises(SolverError, match="state 0"):
        value_iteration(chain, 0.9, warm_start=np.array([2, 1, 2]))
    with pytest.raises(SolverError):
        gauss_seidel(chain, 0.9, warm_start=np.array([np.inf, 0.0, 0.0]))


def test_convergence_error():
    M = mdp(1, [(0, {0: 1.0}, 1.0), (0, {0: 1.0}, 0.5)])
    with pytest.raises(ConvergenceError):
        value_iteration(mdp(2, [(0, {0: 0.5, 1: 0.5}, 1.0), (1, {1: 1.0}, 0.0)]), 0.99, max_iter=2)
    r = value_iteration(M, 0.99)  # span bound: exact after one sweep with one state
    assert r.iterations == 1 and abs(r.values[0] - 100) < 1e-9


def test_unknown_method(chain):
    with pytest.raises(SolverError, match="unknown method"):
        solve(chain, 0.9, method="magic")
    with pytest.raises(SolverError, match="tol"):
        value_iteration(chain, 0.9, tol=0)


def test_exact_delegation():
    M = MDP.from_dict({"states": ["a", "b"], "actions": {
        "stay": {"state": "a", "T": {"a": "1/2", "b": "1/2"}, "R": 1},
        "end": {"state": "b", "T": {"b": 1}, "R": 0}}})
    r = policy_iteration(M, Fraction(1, 2), exact=True)
    assert r.exact
    assert r.values[0] == Fraction(4, 3)
    r2 = policy_iteration(M, "1/2", exact=True)
    assert r2.values[0] == Fraction(4, 3)
    with pytest.raises(SolverError, match="rational"):
        policy_iteration(M, 0.5, exact=True)
    with pytest.raises(SolverError, match="exact MDP"):
        policy_iteration(M.to_float(), Fraction(1, 2), exact=True)
    # the float solvers accept exact MDPs (they use the float data)
    assert abs(value_iteration(M, Fraction(1, 2)).values[0] - 4 / 3) < 1e-7


def test_evaluate_direct_and_iterative_agree():
    rng = np.random.default_rng(3)
    n, k = 300, 3
    T = rng.random((n * k, n)) * (rng.random((n * k, n)) < 0.05)
    T[np.arange(n * k), rng.integers(0, n, n * k)] += 0.1
    T /= T.sum(1, keepdims=True)
    M = MDP.from_arrays(n, np.repeat(np.arange(n), k), T, rng.normal(size=n * k))
    pol = np.arange(n) * k + rng.integers(0, k, n)
    a = evaluate(M, pol, 0.95, method="direct")
    b = evaluate(M, pol, 0.95, method="iterative")
    np.testing.assert_allclose(a.values, b.values, atol=1e-8)
    assert a.bound < 1e-9 and b.bound < 1e-8
    with pytest.raises(SolverError, match="unknown evaluation method"):
        evaluate(M, pol, 0.95, method="nope")
