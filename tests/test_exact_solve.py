"""Hand-computed exact solutions on tiny MDPs (catmdp.exact_solve)."""

from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from catmdp import MDP
from catmdp.errors import SolverError
from catmdp.exact_solve import certify_optimal, evaluate_exact, exact_optimal_actions, policy_iteration_exact
from catmdp.solve import optimal_actions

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


# ------------------------------------------------ large-system paths (issue 8)


def _random_exact(n, seed, k=3, succ=5, terminal=0):
    rng = np.random.default_rng(seed)
    psi = np.repeat(np.arange(n), k)
    nA = n * k
    counts = np.zeros((nA, n), dtype=np.int64)
    for a in range(nA):
        counts[a, rng.choice(n, size=succ, replace=False)] = rng.integers(1, 2**10, succ)
    R = [F(int(x), 16) for x in rng.integers(0, 160, nA)]
    M = MDP.from_counts(n, psi, sp.csr_array(counts), R)
    if terminal:  # a few states without actions (their mass leaves the policy system)
        keep = np.flatnonzero(~np.isin(psi, np.arange(terminal)))
        M = MDP.from_counts(n, psi[keep], sp.csr_array(counts[keep]), [R[a] for a in keep])
    return M


def _glued(n=60, glue=6):
    """Two random components glued along `glue` states (a near-decomposable composite)."""
    from catmdp import ZigZag
    from catmdp.morphism import Morphism
    from catmdp.subprocess import subprocess as sub

    M0, M1 = _random_exact(n, 1), _random_exact(n, 2)
    left = sub(M0, np.arange(n - glue, n))
    assert left.source.n_actions == 0
    return ZigZag([M0, M1], [(left, Morphism(left.source, M1, np.arange(glue), []))])


@pytest.mark.parametrize("case", ["random", "terminal", "glued"])
def test_deflated_neumann_path_matches_direct(monkeypatch, case):
    """The large-system float solver (SCC blocks, deflated Neumann) gives the same exact
    result as the SuperLU path; the float side is only a candidate either way."""
    from catmdp import exact_solve as es

    if case == "glued":
        M = _glued().composite().apex
    else:
        M = _random_exact(80, 7, terminal=5 if case == "terminal" else 0)
    g = F(19, 20)
    ref = policy_iteration_exact(M, g)
    monkeypatch.setattr(es, "_SPLU_MAX", 4)
    monkeypatch.setattr(es, "_SMALL_CANDIDATE", 4)
    pol = es._float_candidate(M, g)
    sysm = es._System(M, pol, g)
    fs = es._FloatSolver(sysm.A, sysm.scale, float(g))
    assert fs.lu is None and fs.blocks is not None
    stats = {}
    n_sys, D = es._solve_system(sysm, stats)
    assert stats.get("neumann_iterations", 0) > 0 and "fallback" not in stats
    assert stats["neumann_fallbacks"] == 0
    r = policy_iteration_exact(M, g)
    assert list(r.values) == list(ref.values) and list(r.policy) == list(ref.policy)
    assert list(r.Q) == list(ref.Q)
    assert certify_optimal(M, r.values, g)[0]


def test_incremental_ratrecon_matches_plain():
    import random

    from catmdp.exact_solve import _ratrecon

    rnd = random.Random(5)
    for _ in range(150):
        B = rnd.randint(2, 200)
        c = rnd.getrandbits(B) | 1
        a = rnd.getrandbits(B + 3)
        state = {}
        for M in range(8, 4 * B + 80, rnd.randint(3, 40)):
            X = (a << M) // c + rnd.randint(-3, 3)
            plain = _ratrecon(X, M, 4)
            assert _ratrecon(X, M, 4, state) == plain
            if plain and 16 * c * c <= 2**M:
                assert F(*plain) == F(a, c)
                break
        # with a margin, a spurious early hit needs a partial quotient >= 2^margin
        r = _ratrecon((a << 64) // c, 64, 2, None, margin=64)
        assert r is None or F(*r) == F(a, c)


def test_exact_q_and_gap_helpers():
    from catmdp.exact_solve import _exact_q, _max_gap

    M = _random_exact(12, 3)
    v = np.empty(M.n_states, dtype=object)
    v[:] = [F(i * 7 + 1, 3 + i) for i in range(M.n_states)]
    Q = _exact_q(M, v, F(2, 3))
    for a in range(M.n_actions):
        lo, hi = M.T.indptr[a], M.T.indptr[a + 1]
        ref = M.R_exact[a] + F(2, 3) * sum(F(int(c), int(M.T_den[a])) * v[j]
                                           for j, c in zip(M.T.indices[lo:hi], M.T_num[lo:hi]))
        assert Q[a] == ref
    b = v.copy()
    b[4] -= F(1, 10**30)
    b[7] -= F(5, 3)
    assert _max_gap(v, b) == (F(5, 3), 7)
    assert _max_gap(v, v) == (F(0), 0)
    assert _max_gap(v[:0], v[:0]) == (F(0), -1)


def test_theorem3_argmax_fast_path_matches_reduceat():

    M = _random_exact(10, 4)
    rng = np.random.default_rng(0)
    Q = np.empty(M.n_actions, dtype=object)
    eps = F(1, 2**90)  # ties and near-ties below float resolution
    Q[:] = [F(int(x), 4) + (eps if y == 1 else 0) for x, y in zip(rng.integers(0, 3, M.n_actions),
                                                                  rng.integers(0, 3, M.n_actions))]
    fast = optimal_actions(M, Q, 0)
    order, starts = M.action_order, M.action_starts
    best = np.empty(M.n_states, dtype=object)
    best[:] = np.maximum.reduceat(Q[order], starts[:-1])
    assert list(fast) == list(np.asarray(Q >= best[M.psi], dtype=bool))


def test_exact_q_argmax_matches_fraction_argmax():
    from catmdp.exact_solve import _exact_q, _exact_q_argmax

    M = _random_exact(15, 6, k=4)
    for v in ([F(0)] * 15, [F(i % 3, 7) for i in range(15)], [F(10**40 + i, 3**50) for i in range(15)]):
        vv = np.empty(15, dtype=object)
        vv[:] = v
        ref = optimal_actions(M, _exact_q(M, vv, F(19, 20)), 0)
        assert list(_exact_q_argmax(M, vv, F(19, 20))) == list(ref)


def test_max_gap_first_exact_maximizer_below_float_resolution():
    from catmdp.exact_solve import _max_gap

    eps = F(1, 2**100)
    a = np.empty(5, dtype=object)
    b = np.empty(5, dtype=object)
    a[:] = [F(1), F(2) + eps, F(3), F(2) + 2 * eps, F(2) + 2 * eps]
    b[:] = [F(0), F(1), F(2), F(1), F(1)]
    assert _max_gap(a, b) == (1 + 2 * eps, 3)
