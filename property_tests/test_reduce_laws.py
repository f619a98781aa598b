"""Laws of Reduce (catmdp.reduce): minimize is the terminal homomorphic quotient.

Own strategies: random exact MDPs, MDPs with planted symmetry (disjoint unions of two
copies, relabelled), and planted *covers* M -> B (each base state and action copied,
probabilities split among the copies), which are homomorphic quotients by construction.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from catmdp import MDP, Morphism, terminal
from catmdp.colimit import disjoint_union
from catmdp.errors import MorphismError
from catmdp.exact_solve import evaluate_exact
from catmdp.reduce import lift_policy, minimize, quotient, quotient_factor
from catmdp.solve import policy_iteration

SETTINGS = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
GAMMA = Fraction(3, 4)
REWARDS = (0, 1, Fraction(1, 2))


def _exact_mdp(n, psi, rows, rewards) -> MDP:
    """Exact MDP from {state: Fraction} rows, actions sorted by state."""
    order = np.argsort(np.asarray(psi, dtype=np.int64), kind="stable")
    psi = [psi[i] for i in order]
    rows = [rows[i] for i in order]
    rewards = [rewards[i] for i in order]
    dens = [int(np.lcm.reduce([r.denominator for r in row.values()])) for row in rows]
    data, ri, ci = [], [], []
    for a, row in enumerate(rows):
        for c, p in sorted(row.items()):
            ri.append(a)
            ci.append(c)
            data.append(int(p * dens[a]))
    num = sp.csr_array((np.array(data, dtype=np.int64), (np.array(ri, dtype=np.int64), np.array(ci, dtype=np.int64))),
                       shape=(len(psi), n))
    return MDP.from_exact(n, np.asarray(psi, dtype=np.int64), num, np.asarray(dens, dtype=np.int64), rewards)


@st.composite
def base_mdps(draw, max_states=5, max_actions=3):
    """Random exact MDP; every state has 1..max_actions actions (weights 1..3)."""
    n = draw(st.integers(1, max_states))
    psi, rows, rs = [], [], []
    for s in range(n):
        for _ in range(draw(st.integers(1, max_actions))):
            k = draw(st.integers(1, min(3, n)))
            supp = draw(st.lists(st.integers(0, n - 1), min_size=k, max_size=k, unique=True))
            w = draw(st.lists(st.integers(1, 3), min_size=k, max_size=k))
            rows.append({c: Fraction(x, sum(w)) for c, x in zip(supp, w)})
            psi.append(s)
            rs.append(draw(st.sampled_from(REWARDS)))
    return _exact_mdp(n, psi, rows, rs)


@st.composite
def covers(draw, B=None):
    """A planted homomorphism e: M -> B: states and actions of B copied 1-2 times each,
    every probability split among the copies of its successor."""
    if B is None:
        B = draw(base_mdps())
    copies = draw(st.lists(st.integers(1, 2), min_size=B.n_states, max_size=B.n_states))
    f = np.repeat(np.arange(B.n_states), copies)
    perm = np.array(draw(st.permutations(list(range(len(f))))), dtype=np.int64)
    f = f[perm]  # shuffle the states of M
    pre = [np.flatnonzero(f == t).tolist() for t in range(B.n_states)]
    psi, rows, rs, g = [], [], [], []
    for s in range(len(f)):
        for b in B.actions_at(int(f[s])):
            for _ in range(draw(st.integers(1, 2))):
                lo, hi = B.T.indptr[b], B.T.indptr[b + 1]
                row = {}
                for t, x in zip(B.T.indices[lo:hi], B.T_num[lo:hi]):
                    p = Fraction(int(x), int(B.T_den[b]))
                    ks = pre[int(t)]
                    w = draw(st.lists(st.integers(1, 2), min_size=len(ks), max_size=len(ks)))
                    for c, wk in zip(ks, w):
                        row[c] = row.get(c, 0) + p * Fraction(wk, sum(w))
                psi.append(s)
                rows.append(row)
                rs.append(B.R_exact[b])
                g.append(int(b))
    order = np.argsort(np.asarray(psi), kind="stable")
    M = _exact_mdp(len(f), psi, rows, rs)
    e = Morphism(M, B, f, np.asarray(g, dtype=np.int64)[order])
    return e


@st.composite
def symmetric_mdps(draw):
    """Disjoint union of two copies of a random MDP (planted symmetry), states shuffled."""
    K = draw(base_mdps())
    U, _, _ = disjoint_union([K, K])
    perm = np.array(draw(st.permutations(list(range(U.n_states)))), dtype=np.int64)
    T = sp.csr_array((U.T_num, U.T.indices, U.T.indptr), shape=U.T.shape)
    P = sp.csr_array((np.ones(U.n_states, dtype=np.int64), (np.arange(U.n_states), perm)))
    T2 = (T @ P).tocsr()  # relabel successor s -> perm[s]
    return MDP.from_exact(U.n_states, perm[U.psi], T2, U.T_den, U.R_exact)


any_mdp = st.one_of(base_mdps(), symmetric_mdps(), covers().map(lambda e: e.source))


@SETTINGS
@given(any_mdp)
def test_minimize_is_a_surjective_homomorphism(M):
    q = minimize(M)
    q.check()
    assert q.is_surjective() and q.is_homomorphism()


@SETTINGS
@given(any_mdp)
def test_values_preserved_and_policies_lift(M):
    q = minimize(M)
    v_M = policy_iteration(M, GAMMA, exact=True).values
    sol_min = policy_iteration(q.target, GAMMA, exact=True)
    assert all(v_M == sol_min.values[q.f])  # v*_M = v*_{M_min} . f, exactly
    pi = lift_policy(q, sol_min.policy)
    assert all(evaluate_exact(M, pi, GAMMA).values == v_M)  # the lifted policy is optimal


@SETTINGS
@given(any_mdp)
def test_minimize_is_idempotent(M):
    m = minimize(minimize(M).target)
    assert m.is_injective() and m.is_surjective()  # an isomorphism


@SETTINGS
@given(any_mdp)
def test_wrong_partition_is_rejected(M):
    q = minimize(M)
    assert quotient(M, q.f).same_maps(q) or np.array_equal(quotient(M, q.f).f, q.f)
    if q.target.n_states >= 2:
        wrong = np.where(q.f == 1, 0, q.f)  # merge two non-bisimilar blocks
        try:
            quotient(M, wrong)
        except MorphismError:
            pass
        else:
            raise AssertionError("a partition coarser than the coarsest bisimulation was accepted")


@SETTINGS
@given(covers())
def test_homomorphic_quotients_factor_through_minimize(e):
    assert e.is_homomorphism()
    e.check()
    q = minimize(e.source)
    h = quotient_factor(q, e)
    assert np.array_equal(h.f[e.f], q.f) and np.array_equal(h.g[e.g], q.g)
    assert h.is_homomorphism()
    # and the quotient by e's kernel is accepted by ``quotient``
    quotient(e.source, e.f).check()


@SETTINGS
@given(symmetric_mdps())
def test_planted_symmetry_is_found(M):
    q = minimize(M)
    assert q.target.n_states <= M.n_states // 2


@SETTINGS
@given(any_mdp)
def test_float_and_exact_give_the_same_partition(M):
    qe, qf = minimize(M), minimize(M.to_float())
    assert np.array_equal(qe.f, qf.f) and np.array_equal(qe.g, qf.g)
    qf.check()


@SETTINGS
@given(covers())
def test_terminal_is_the_coarsest_surjective_morphism(e):
    # every surjective morphism e: M -> Q is followed by terminal(Q), and terminal(M) = terminal(Q) . e
    M = e.source
    t = terminal(M)
    tq = terminal(e.target)
    assert np.array_equal(tq.f[e.f], t.f)
    assert np.array_equal(tq.g[e.g], t.g) and tq.target.same_as(t.target, atol=0)
