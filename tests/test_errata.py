"""The smallest counterexamples to statements of the paper (docs/paper_errata.md)."""

from fractions import Fraction

import numpy as np
import pytest

import catmdp
from catmdp import MDP, Morphism
from catmdp.theorem3 import THEOREM3_LAWS, check_theorem3
from catmdp.theorem3 import counterexample as theorem3_counterexample


def two_rewards():
    return MDP.from_dict({"states": ["s"], "actions": {
        "a": {"state": "s", "T": {"s": 1}, "R": 0},
        "b": {"state": "s", "T": {"s": 1}, "R": 1}}})


def test_pt_is_not_terminal():
    """Erratum 1: no morphism M -> pt once M has two rewards; pt_V is terminal instead."""
    M = two_rewards()
    pt = catmdp.point_mdp([0])
    only = Morphism(M, pt, [0], [0, 0])   # the only pair of maps there is
    with pytest.raises(catmdp.errors.MorphismError, match="R"):
        only.check()
    t = catmdp.terminal(M).check()
    assert t.target.n_actions == 2 and t.g.tolist() == [0, 1]


def test_no_finite_mdp_is_terminal():
    """Erratum 1b: pt_V receives no morphism from an MDP with a reward outside V."""
    M = MDP.from_dict({"states": ["s"], "actions": {"c": {"state": "s", "T": {"s": 1}, "R": 2}}})
    with pytest.raises(catmdp.errors.MorphismError, match="not in V"):
        catmdp.terminal(M, rewards=[0, 1])


def test_theorem3_as_stated_is_false():
    """Erratum 2: forward-moving and (literally) monotone, yet the stitched policy loses 8."""
    r = check_theorem3(theorem3_counterexample(), Fraction(1, 2))
    assert r.forward_moving and r.monotone_literal
    assert not r.optimal and r.gap == 8 and r.gap_state == 0
    assert r.v_star.tolist() == [10, 20] and r.v_stitched.tolist() == [2, 20]
    assert not r.greedy_direct and not r.monotone_local
    for law in THEOREM3_LAWS:
        if law.expected_false:
            with pytest.raises(AssertionError):
                law.check(theorem3_counterexample())
        else:
            law.check(theorem3_counterexample())


def test_theorem3_holds_when_local_optima_are_global():
    """With 'go' worth more than 'stay' in M0 alone, pi_0 is greedy for v*_C and the gap is 0."""
    Z = theorem3_counterexample()
    M0 = MDP.from_dict({"states": ["s", "g"], "actions": {
        "stay": {"state": "s", "T": {"s": 1}, "R": 1},
        "go": {"state": "s", "T": {"g": 1}, "R": 3}}})
    n0 = catmdp.subprocess(M0, ["g"])
    Z = catmdp.ZigZag([M0, Z.components[1]], [(n0, Morphism(n0.source, Z.components[1], [0], []))])
    r = check_theorem3(Z, Fraction(1, 2))
    assert r.optimal and r.gap == 0 and r.monotone_local and r.greedy_direct


def test_paper_non_example_two_equidistant_goals():
    """The paper's non-example: a walker on a line must come near one of two locations at equal
    distance; M0 is indifferent (ties), M1 rewards only one of them."""
    line = MDP.from_dict({"states": ["L", "c", "R"], "actions": {
        "left": {"state": "c", "T": {"L": 1}, "R": 1},
        "right": {"state": "c", "T": {"R": 1}, "R": 1}}})
    goal = catmdp.subprocess(line, ["L", "R"])          # full: no actions at L, R
    after = MDP.from_dict({"states": ["L", "R"], "actions": {
        "bonus": {"state": "R", "T": {"R": 1}, "R": 5}}})
    Z = catmdp.ZigZag([line, after], [(goal, Morphism(goal.source, after, [0, 1], []))])
    r = check_theorem3(Z, Fraction(9, 10))
    assert r.forward_moving and r.monotone_literal and not r.optimal
    assert r.gap == Fraction(9, 10) * 50  # pi_0 picks 'left' (lowest index among ties)
    # with pi_0 = 'right' the same stitching is optimal: the verdict depends on tie-breaking
    pol = [np.array([-1, 1, -1]), np.array([-1, 0])]
    assert check_theorem3(Z, Fraction(9, 10), policies=pol).optimal


def test_report_prints_huge_exact_gaps():
    from catmdp.theorem3 import _fmt_value
    big = Fraction(3**9000, 2**14000 + 1)
    assert "exact rational, 14001-bit denominator" in _fmt_value(big)
    assert _fmt_value(Fraction(8)) == "8"
