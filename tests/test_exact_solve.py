"""Hand-computed exact solutions on tiny MDPs (catmdp.exact_solve)."""

from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from catmdp import MDP
from catmdp.errors import SolverError
from catmdp.exact_solve import certify_optimal, evaluate_exact, exact_optimal_actions, policy_iteration_exact

F = Fraction


def chain():
    # s0 --a(R=1)--> s1, s1 --b(R=2)--> s1
    return MDP.from_dict({"states": ["s0", "s1"], "actions": [
        {"name": "a", "state": "s0", "T": {"s1": 1}, "R": 1},
        {"name": "b", "state": "s1", "T": {"s1": 1}, "R": 2}]})


def test_two_state_chain_gamma_half():
    r = policy_iteration_exact(chain(), "1/2")
    # v(s1) = 2 / (1 - 1/2) = 4, v(s0) = 1 + 4/2 = 3
    assert list(r.values) == [F(3), F(4)]
    assert all(type(v) is Fraction for v in r.values)
    assert list(r.Q) == [F(3), F(4)]
    assert list(r.policy) == [0, 1]
    assert r.exact and r.bound == 0 and r.residual == 0


def test_random_step_non_integer_values():
    # s0: 'stay' R=1 self loop; 'go' R=0 to s1 w.p. 1/3 else stay; s1: R=3 self loop, gamma = 2/3
    M = MDP.from_dict({"states": 2, "actions": [
        {"name": "stay", "state": 0, "T": {0: 1}, "R": 1},
        {"name": "go", "state": 0, "T": {0: "2/3", 1: "1/3"}, "R": 0},
        {"name": "loop", "state": 1, "T": {1: 1}, "R": 3}]})
    r = policy_iteration_exact(M, F(2, 3))
    # v1 = 3 / (1/3) = 9; stay: 1 / (1/3) = 3; go: v0 = (2/3)(2/3 v0 + 1/3 * 9) => v0 (5/9) = 2 => 18/5
    assert r.values[1] == 9
    assert r.values[0] == F(18, 5)
    assert list(r.policy) == [1, 2]
    assert r.Q[0] == 1 + F(2, 3) * F(18, 5)  # 17/5 < 18/5
    ok, off = certify_optimal(M, r.values, "2/3")
    assert ok and len(off) == 0
    ev = evaluate_exact(M, [0, 2], "2/3")
    assert list(ev.values) == [F(3), F(9)]
    assert ev.Q[1] == F(2, 3) * (F(2, 3) * 3 + F(1, 3) * 9)


def test_exact_ties_lowest_index_and_mask():
    # two actions with identical effect: tie broken by lowest index; both in the argmax set
    M = MDP.from_dict({"states": 1, "actions": [
        {"state": 0, "T": {0: 1}, "R": "1/3"},
        {"state": 0, "T": {0: 1}, "R": "1/3"},
        {"state": 0, "T": {0: 1}, "R": "1/4"}]})
    r = policy_iteration_exact(M, "1/2")
    assert r.values[0] == F(2, 3)
    assert r.policy[0] == 0
    assert list(exact_optimal_actions(M, r.Q)) == [True, True, False]
    # warm start at the other tied action still reports the lowest index
    r2 = policy_iteration_exact(M, "1/2", warm_start=[1])
    assert r2.policy[0] == 0 and r2.values[0] == F(2, 3)


def test_tie_below_float_resolution():
    # Q values differ by 2^-80: floats cannot separate them, the exact solver must
    eps = F(1, 2**80)
    M = MDP.from_dict({"states": 1, "actions": [
        {"state": 0, "T": {0: 1}, "R": 1},
        {"state": 0, "T": {0: 1}, "R": 1 + eps}]})
    r = policy_iteration_exact(M, "1/2", warm_start=[0])
    assert r.policy[0] == 1 and r.values[0] == 2 * (1 + eps)
    assert list(exact_optimal_actions(M, r.Q)) == [False, True]


def test_terminal_states():
    M = MDP.from_dict({"states": ["a", "end"], "actions": [
        {"state": "a", "T": {"end": "1/2", "a": "1/2"}, "R": 5}]})
    r = policy_iteration_exact(M, 0)
    assert list(r.values) == [F(5), F(0)] and list(r.policy) == [0, -1]
    r = policy_iteration_exact(M, "1/2")
    # v = 5 + 1/4 v => v = 20/3
    assert r.values[0] == F(20, 3) and r.values[1] == 0
    ok, off = certify_optimal(M, [F(20, 3), F(1)], "1/2")  # terminal value must be 0
    assert not ok and 1 in off


def test_certify_rejects_perturbed_values():
    r = policy_iteration_exact(chain(), "1/2")
    ok, _ = certify_optimal(chain(), r.values, "1/2")
    assert ok
    bad = r.values.copy()
    bad[1] += F(1, 10**30)
    ok, off = certify_optimal(chain(), bad, "1/2")
    assert not ok and 1 in off


def test_all_terminal_and_empty():
    M = MDP.from_exact(3, np.zeros(0, dtype=np.int64), sp.csr_array((0, 3), dtype=np.int64),
                       np.zeros(0, dtype=np.int64), [])
    r = policy_iteration_exact(M, "9/10")
    assert list(r.values) == [0, 0, 0] and list(r.policy) == [-1, -1, -1]


def test_large_denominators_use_fallback():
    # probabilities with denominators near 2^40 and gamma with a large denominator:
    # the int64 fast path refuses, the FLINT path must give the same exact answer
    d = 2**40 + 15
    M = MDP.from_dict({"states": 2, "actions": [
        {"state": 0, "T": {0: F(1, d), 1: 1 - F(1, d)}, "R": F(1, 3)},
        {"state": 1, "T": {0: F(2, d), 1: 1 - F(2, d)}, "R": F(2, 7)}]})
    g = F(10**12 - 1, 10**12)
    r = policy_iteration_exact(M, g)
    ok, _ = certify_optimal(M, r.values, g)
    assert ok
    # check against the closed form 2x2 solve
    p00, p01, p10, p11 = F(1, d), 1 - F(1, d), F(2, d), 1 - F(2, d)
    a, b, c, e = 1 - g * p00, -g * p01, -g * p10, 1 - g * p11
    det = a * e - b * c
    v0 = (F(1, 3) * e - b * F(2, 7)) / det
    v1 = (a * F(2, 7) - c * F(1, 3)) / det
    assert list(r.values) == [v0, v1]


@pytest.mark.parametrize("g", [1, F(3, 2), -1, "1", 0.5, "x"])
def test_bad_gamma(g):
    with pytest.raises(SolverError):
        policy_iteration_exact(chain(), g)


def test_errors():
    with pytest.raises(SolverError, match="exact MDP"):
        policy_iteration_exact(chain().to_float(), "1/2")
    with pytest.raises(SolverError, match="not at this state"):
        evaluate_exact(chain(), [1, 1], "1/2")
    with pytest.raises(SolverError):
        evaluate_exact(chain(), [0], "1/2")
    with pytest.raises(SolverError, match="not an action"):
        evaluate_exact(chain(), [0, 7], "1/2")
    with pytest.raises(SolverError):
        certify_optimal(chain(), [1, 2, 3], "1/2")
    with pytest.raises(SolverError):
        exact_optimal_actions(chain(), [1])


def test_gamma_zero_is_myopic():
    M = MDP.from_dict({"states": 1, "actions": [
        {"state": 0, "T": {0: 1}, "R": "1/7"}, {"state": 0, "T": {0: 1}, "R": "2/7"}]})
    r = policy_iteration_exact(M, 0)
    assert r.values[0] == F(2, 7) and r.policy[0] == 1


def test_random_mdp_matches_flint_dense():
    flint = pytest.importorskip("flint")
    rng = np.random.default_rng(3)
    n, k = 30, 3
    psi = np.repeat(np.arange(n), k)
    counts = rng.integers(0, 4, size=(n * k, n)) * (rng.random((n * k, n)) < 0.2)
    counts[np.arange(n * k), rng.integers(0, n, n * k)] += 1
    R = [F(int(x), 8) for x in rng.integers(-20, 20, n * k)]
    M = MDP.from_counts(n, psi, counts, R)
    g = F(19, 20)
    r = policy_iteration_exact(M, g)
    assert certify_optimal(M, r.values, g)[0]
    # the same policy evaluated by FLINT's dense solver
    P = [[F(0)] * n for _ in range(n)]
    for s in range(n):
        a = int(r.policy[s])
        row = counts[a]
        for c in np.flatnonzero(row):
            P[s][c] = F(int(row[c]), int(row.sum()))
    def q(x):
        return flint.fmpq(x.numerator, x.denominator)
    A = flint.fmpq_mat([[q((1 if i == j else 0) - g * P[i][j]) for j in range(n)] for i in range(n)])
    b = flint.fmpq_mat([[q(M.R_exact[int(r.policy[s])])] for s in range(n)])
    X = A.solve(b)
    assert [F(int(X[i, 0].p), int(X[i, 0].q)) for i in range(n)] == list(r.values)
