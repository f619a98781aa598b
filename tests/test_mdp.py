"""MDP construction and validation: every bad input is a typed error naming the culprit."""

from fractions import Fraction

import numpy as np
import pytest
import scipy.sparse as sp

from catmdp import MDP, empty_mdp, point_mdp
from catmdp.errors import MDPValidationError

CHAIN = {"states": ["s", "g"], "actions": {
    "stay": {"state": "s", "T": {"s": 1}, "R": 1},
    "go": {"state": "s", "T": {"g": "1/3", "s": "2/3"}, "R": 0},
}}


def test_from_dict_exact_round_trip():
    M = MDP.from_dict(CHAIN)
    assert M.is_exact and M.n_states == 2 and M.n_actions == 2
    assert M.actions_at(0).tolist() == [0, 1] and M.actions_at(1).tolist() == []
    assert M.T_den.tolist() == [1, 3] and M.R_exact[0] == 1
    back = MDP.from_dict(M.to_dict())
    assert back.same_as(M)
    assert np.allclose(M.T.toarray(), [[1, 0], [2 / 3, 1 / 3]])


def test_float_dict_and_conversion():
    d = {"states": 2, "actions": [{"state": 0, "T": {0: 0.25, 1: 0.75}, "R": 0.5}]}
    M = MDP.from_dict(d)
    assert not M.is_exact
    E = M.to_exact()
    assert E.is_exact and E.T_den.tolist() == [4] and E.R_exact[0] == Fraction(1, 2)
    assert E.to_float().same_as(M)


@pytest.mark.parametrize("bad, message", [
    ({"states": ["s"], "actions": {"x": {"state": "s", "T": {"s": "1/3"}}}}, r"action 0 \('x'\): probabilities sum to 1/3"),
    ({"states": ["s"], "actions": {"x": {"state": "t", "T": {"s": 1}}}}, "unknown state 't'"),
    ({"states": ["s"], "actions": {"x": {"state": "s", "T": {"s": "2", "t": 1}}}}, "unknown state"),
    ({"states": ["s"], "actions": {"x": {"state": "s", "T": {"s": "a/b"}}}}, "cannot parse"),
    ({"states": ["s"]}, "needs 'states' and 'actions'"),
])
def test_from_dict_errors(bad, message):
    with pytest.raises(MDPValidationError, match=message):
        MDP.from_dict(bad)


@pytest.mark.parametrize("psi, T, R, message", [
    ([0, 2], [[1, 0], [0, 1]], [0, 0], "action 1: psi = 2"),
    ([0, 1], [[0.5, 0.5], [1, 0.1]], [0, 0], "action 1: probabilities sum to 1.1"),
    ([0, 1], [[1.5, -0.5], [1, 0]], [0, 0], "action 0: negative probability"),
    ([0, 1], [[np.nan, 1], [1, 0]], [0, 0], "action 0: probability nan"),
    ([0, 1], [[1, 0], [1, 0]], [0, np.inf], "action 1: reward inf"),
    ([0, 1], [[1, 0], [1, 0]], [0], "one entry per action"),
    ([0, 1], [[1, 0, 0], [1, 0, 0]], [0, 0], "shape"),
    ([0.5, 1], [[1, 0], [1, 0]], [0, 0], "integers"),
])
def test_from_arrays_errors(psi, T, R, message):
    with pytest.raises(MDPValidationError, match=message):
        MDP.from_arrays(2, psi, T, R)


def test_exact_errors_name_the_action():
    with pytest.raises(MDPValidationError, match="action 1.*sum to 1/2"):
        MDP.from_exact(2, [0, 1], sp.csr_array([[1, 0], [1, 0]]), [1, 2], [0, 0])
    with pytest.raises(MDPValidationError, match="denominator 0"):
        MDP.from_exact(2, [0, 1], sp.csr_array([[1, 0], [1, 0]]), [1, 0], [0, 0])
    with pytest.raises(MDPValidationError, match="reward of action 0"):
        MDP.from_exact(1, [0], sp.csr_array([[1]]), [1], [0.5])


def test_from_counts_gives_exact_frequencies():
    M = MDP.from_counts(3, [0, 0], sp.csr_array([[2, 2, 0], [0, 3, 6]]), [0, "1/2"])
    assert M.T_den.tolist() == [2, 3] and M.T_num.tolist() == [1, 1, 1, 2]


def test_states_without_actions_and_special_objects():
    M = MDP.from_dict(CHAIN)
    assert M.action_counts.tolist() == [2, 0]
    E = empty_mdp()
    assert E.n_states == 0 and E.n_actions == 0
    P = point_mdp([0, 1])
    assert P.n_states == 1 and P.n_actions == 2 and P.is_exact


def test_restrict_names_an_action_that_leaves():
    M = MDP.from_dict(CHAIN)
    with pytest.raises(MDPValidationError, match="leaves the chosen states"):
        M.restrict(np.array([0]), np.array([1]))
