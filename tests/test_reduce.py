"""Unit tests of catmdp.reduce: minimize, quotient, quotient_factor, lift_policy."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from catmdp import MDP, Morphism, terminal
from catmdp.colimit import disjoint_union
from catmdp.errors import FactorizationError, MorphismError
from catmdp.reduce import lift_policy, minimize, quotient, quotient_factor
from catmdp.solve import policy_iteration

GAMMA = Fraction(1, 2)


def two_loops() -> MDP:
    """The smallest example of the trivial-quotient pitfall: two states, one self-loop each,
    rewards 0 and 1."""
    return MDP.from_dict({"states": ["s0", "s1"], "actions": {
        "stay0": {"state": "s0", "T": {"s0": 1}, "R": 0},
        "stay1": {"state": "s1", "T": {"s1": 1}, "R": 1}}})


def grid(n: int, exact: bool = True) -> MDP:
    """n x n deterministic grid, goal (terminal, no actions) at the centre, reward -1 per move:
    D4 mirror symmetry."""
    idx = lambda r, c: r * n + c  # noqa: E731
    goal = idx(n // 2, n // 2)
    psi, cols, R = [], [], []
    for r in range(n):
        for c in range(n):
            if idx(r, c) == goal:
                continue
            for dr, dc in ((-1, 0), (0, 1), (1, 0), (0, -1)):
                rr, cc = min(max(r + dr, 0), n - 1), min(max(c + dc, 0), n - 1)
                psi.append(idx(r, c))
                cols.append(idx(rr, cc))
                R.append(-1)
    T = sp.csr_array((np.ones(len(psi), dtype=np.int64), (np.arange(len(psi)), cols)), shape=(len(psi), n * n))
    M = MDP.from_exact(n * n, psi, T, np.ones(len(psi), dtype=np.int64), R)
    return M if exact else M.to_float()


def test_trivial_quotient_pitfall():
    M = two_loops()
    t = terminal(M)  # all states to one point, actions identified by reward
    t.check()
    assert t.is_surjective() and not t.is_homomorphism()
    v_M = policy_iteration(M, GAMMA, exact=True).values
    v_pt = policy_iteration(t.target, GAMMA, exact=True).values
    assert list(v_M) == [0, 2] and list(v_pt[t.f]) == [2, 2]  # v*_M != v*_pt . f
    q = minimize(M)  # the coarsest *homomorphic* quotient keeps both states
    assert q.target.n_states == 2 and q.is_homomorphism()


def test_terminal_is_coarsest_surjective():
    # any surjective morphism e: M -> Q composes with terminal(Q) to terminal(M)
    M = two_loops()
    q = minimize(M)
    tq = terminal(q.target)
    assert np.array_equal(tq.f[q.f], terminal(M).f) and np.array_equal(tq.g[q.g], terminal(M).g)


def test_merges_copies_and_duplicate_actions():
    M = MDP.from_dict({"states": ["a", "b", "c", "d"], "actions": {
        "a1": {"state": "a", "T": {"b": "1/2", "c": "1/2"}, "R": 0},
        "b1": {"state": "b", "T": {"d": 1}, "R": 1},
        "c1": {"state": "c", "T": {"d": 1}, "R": 1},
        "c2": {"state": "c", "T": {"d": 1}, "R": 1},
        "d1": {"state": "d", "T": {"d": 1}, "R": 0}}})
    q = minimize(M).check()
    assert q.f.tolist() == [0, 1, 1, 2] and q.g.tolist() == [0, 1, 1, 1, 2]
    U, _, _ = disjoint_union([M, M])
    qu = minimize(U).check()
    assert qu.target.n_states == 3 and qu.is_homomorphism()


@pytest.mark.parametrize("exact", [True, False])
def test_grid_mirror_symmetry(exact):
    M = grid(7, exact)
    q = minimize(M)
    q.check()
    assert q.is_homomorphism()
    # D4 orbits of the 7x7 grid: the centre plus 9 orbits (3 on the axes, 3 diagonal, 3 generic)
    assert q.target.n_states == 10
    v = policy_iteration(M, Fraction(9, 10), exact=True).values if exact else None
    if exact:
        vm = policy_iteration(q.target, Fraction(9, 10), exact=True).values
        assert all(v == vm[q.f])


def test_float_quotient_is_independent_of_summation_order():
    # u and v reach three bisimilar sinks with 0.1, 0.2, 0.3 in opposite index order:
    # (0.1 + 0.2) + 0.3 != 0.3 + 0.2 + 0.1 in floats, but the quotient must merge u and v
    assert (0.1 + 0.2) + 0.3 != (0.3 + 0.2) + 0.1
    states = ["u", "v", "x1", "x2", "x3", "y1", "y2", "y3", "z"]
    acts = {"u": {"state": "u", "T": {"x1": 0.1, "x2": 0.2, "x3": 0.3, "z": 0.4}, "R": 0.0},
            "v": {"state": "v", "T": {"y1": 0.3, "y2": 0.2, "y3": 0.1, "z": 0.4}, "R": 0.0},
            "z": {"state": "z", "T": {"z": 1.0}, "R": 1.0}}
    for s in states[2:8]:
        acts[s] = {"state": s, "T": {s: 1.0}, "R": 0.0}
    M = MDP.from_dict({"states": states, "actions": acts})
    q = minimize(M)
    q.check()
    assert q.f[0] == q.f[1] and q.target.n_states == 3


def test_float_tolerance_is_explicit():
    M = MDP.from_dict({"states": ["a", "b"], "actions": {
        "a": {"state": "a", "T": {"a": 1.0}, "R": 1.0},
        "b": {"state": "b", "T": {"b": 1.0}, "R": 1.0 + 1e-12}}})
    assert minimize(M).target.n_states == 1  # within atol = 1e-9
    assert minimize(M, atol=1e-14).target.n_states == 2


def test_wrong_partition_names_states():
    M = two_loops()
    with pytest.raises(MorphismError, match="not bisimilar"):
        quotient(M, [0, 0])
    assert quotient(M, [5, 7]).target.n_states == 2


def test_quotient_factor_and_error():
    M = MDP.from_dict({"states": ["a", "b", "c"], "actions": {
        "a": {"state": "a", "T": {"c": 1}, "R": 0},
        "b": {"state": "b", "T": {"c": 1}, "R": 0},
        "c": {"state": "c", "T": {"c": 1}, "R": 1}}})
    q = minimize(M)
    assert q.target.n_states == 2
    e = quotient(M, [0, 1, 2])  # the identity partition
    h = quotient_factor(q, e)
    assert np.array_equal(h.f[e.f], q.f) and np.array_equal(h.g[e.g], q.g)
    # a morphism that identifies states q separates cannot factor
    bad = terminal(M)
    with pytest.raises(FactorizationError, match="not bisimilar"):
        quotient_factor(q, bad)


def test_lift_policy():
    M = MDP.from_dict({"states": ["a", "b", "c"], "actions": {
        "a-go": {"state": "a", "T": {"c": 1}, "R": 0},
        "a-stay": {"state": "a", "T": {"a": 1}, "R": 0},
        "b-go": {"state": "b", "T": {"c": 1}, "R": 0},
        "b-stay": {"state": "b", "T": {"b": 1}, "R": 0},
        "c": {"state": "c", "T": {"c": 1}, "R": 1}}})
    q = minimize(M)
    sol = policy_iteration(q.target, GAMMA, exact=True)
    pi = lift_policy(q, sol.policy)
    assert [M.action_labels[a] for a in pi] == ["a-go", "b-go", "c"]
    # not a homomorphism: the policy's action has no preimage at some state
    m = Morphism(M, q.target, q.f, q.g)
    with pytest.raises(MorphismError):
        lift_policy(m, np.array([-1, -1]) if q.target.n_states == 2 else np.zeros(0))


def test_empty_and_terminal_states():
    from catmdp import empty_mdp
    assert minimize(empty_mdp()).target.n_states == 0
    M = MDP.from_dict({"states": ["a", "b", "c"], "actions": {
        "a": {"state": "a", "T": {"b": 1}, "R": 0}}})
    q = minimize(M).check()
    assert q.f.tolist() == [0, 1, 1]  # b and c have no actions: bisimilar


def test_info_and_idempotence():
    M = grid(5)
    q, info = minimize(M, return_info=True)
    assert info["tries"] == 1 and info["rounds"] >= 2
    r = minimize(q.target)
    assert r.is_injective() and r.is_surjective()
