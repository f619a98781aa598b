"""Laws of the exact solvers on random small exact MDPs (hypothesis)."""

import itertools
from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from catmdp import MDP
from catmdp.exact_solve import certify_optimal, evaluate_exact, exact_optimal_actions, policy_iteration_exact

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def exact_mdps(draw, max_states=4, max_actions=3):
    """Small exact MDPs: some states may be terminal, counts-based rows, rational rewards."""
    n = draw(st.integers(1, max_states))
    per_state = draw(st.lists(st.integers(0, max_actions), min_size=n, max_size=n))
    if sum(per_state) == 0:
        per_state[0] = 1
    psi = np.repeat(np.arange(n), per_state)
    nA = len(psi)
    counts = np.array(draw(st.lists(st.lists(st.integers(0, 3), min_size=n, max_size=n),
                                    min_size=nA, max_size=nA)), dtype=np.int64).reshape(nA, n)
    empty = counts.sum(axis=1) == 0
    counts[empty, 0] = 1
    R = draw(st.lists(st.fractions(min_value=-3, max_value=3, max_denominator=7),
                      min_size=nA, max_size=nA))
    return MDP.from_counts(n, psi, sp.csr_array(counts), R)


gammas = st.sampled_from([Fraction(0), Fraction(1, 2), Fraction(2, 3), Fraction(9, 10), Fraction(19, 20)])


def all_policies(M):
    choices = [M.actions_at(s).tolist() or [-1] for s in range(M.n_states)]
    for combo in itertools.product(*choices):
        yield np.array(combo, dtype=np.int64)


def bellman_rhs(M, v, g):
    """Exact max_a R(a) + g T(a) v per state, by plain Fraction arithmetic (reference)."""
    out = []
    for s in range(M.n_states):
        best = None
        for a in M.actions_at(s).tolist():
            lo, hi = M.T.indptr[a], M.T.indptr[a + 1]
            q = M.R_exact[a] + g * sum(Fraction(int(c), int(M.T_den[a])) * v[j]
                                        for j, c in zip(M.T.indices[lo:hi], M.T_num[lo:hi]))
            best = q if best is None else max(best, q)
        out.append(Fraction(0) if best is None else best)
    return out


@SETTINGS
@given(exact_mdps(), gammas)
def test_values_satisfy_exact_bellman_optimality(M, g):
    r = policy_iteration_exact(M, g)
    assert all(type(v) is Fraction for v in r.values)
    assert list(r.values) == bellman_rhs(M, list(r.values), g)
    ok, off = certify_optimal(M, r.values, g)
    assert ok and len(off) == 0
    # the policy attains the values and is the lowest index among exact ties
    mask = exact_optimal_actions(M, r.Q)
    for s in range(M.n_states):
        acts = M.actions_at(s).tolist()
        if not acts:
            assert r.policy[s] == -1 and r.values[s] == 0
            continue
        best = [a for a in acts if mask[a]]
        assert r.policy[s] == min(best)
        assert r.Q[r.policy[s]] == r.values[s]


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(exact_mdps(max_states=3, max_actions=3), gammas)
def test_values_equal_brute_force_maximum(M, g):
    r = policy_iteration_exact(M, g)
    best = None
    for pol in all_policies(M):
        v = evaluate_exact(M, pol, g).values
        best = list(v) if best is None else [max(a, b) for a, b in zip(best, v)]
    assert list(r.values) == best


@SETTINGS
@given(exact_mdps(), gammas, st.data())
def test_perturbed_values_are_rejected(M, g, data):
    r = policy_iteration_exact(M, g)
    s = data.draw(st.integers(0, M.n_states - 1))
    eps = data.draw(st.sampled_from([Fraction(1, 10**12), -Fraction(1, 2**70), Fraction(1, 3**40)]))
    bad = r.values.copy()
    bad[s] = bad[s] + eps
    ok, off = certify_optimal(M, bad, g)
    assert not ok
    assert len(off) >= 1


@SETTINGS
@given(exact_mdps(), gammas, st.data())
def test_evaluate_solves_the_policy_system(M, g, data):
    pol = np.array([data.draw(st.sampled_from(M.actions_at(s).tolist())) if M.action_counts[s] else -1
                    for s in range(M.n_states)], dtype=np.int64)
    r = evaluate_exact(M, pol, g)
    v = list(r.values)
    for s in range(M.n_states):
        a = int(pol[s])
        if a < 0:
            assert v[s] == 0
            continue
        lo, hi = M.T.indptr[a], M.T.indptr[a + 1]
        rhs = M.R_exact[a] + g * sum(Fraction(int(c), int(M.T_den[a])) * v[j]
                                      for j, c in zip(M.T.indices[lo:hi], M.T_num[lo:hi]))
        assert v[s] == rhs
        assert r.Q[a] == rhs


@SETTINGS
@given(exact_mdps(max_states=7, max_actions=3), gammas)
def test_result_does_not_depend_on_the_float_solver(M, g):
    """SuperLU, SCC blocks + deflated Neumann, GMRES: the float solve is only a candidate,
    so the exact values, Q and policy are the same whichever is used."""
    from catmdp import exact_solve as es

    ref = policy_iteration_exact(M, g)
    saved = es._SPLU_MAX, es._SMALL_CANDIDATE
    es._SPLU_MAX, es._SMALL_CANDIDATE = 0, 0
    try:
        r = policy_iteration_exact(M, g)
    finally:
        es._SPLU_MAX, es._SMALL_CANDIDATE = saved
    assert list(r.values) == list(ref.values)
    assert list(r.Q) == list(ref.Q)
    assert list(r.policy) == list(ref.policy)
