"""``catmdp.robust``: a worked example and its errors."""

import numpy as np
import pytest

from catmdp import MDP
from catmdp.errors import ConvergenceError, SolverError
from catmdp.robust import robust_value_iteration, worst_case


def chain():
    """0 --try--> 1 --win (R 1)--> 2 (terminal); 0 --wait (R 0.1)--> 0."""
    T = np.array([[0, 1, 0], [1, 0, 0], [0, 0, 1]], dtype=float)
    return MDP.from_arrays(3, [0, 0, 1], T, [0.0, 0.1, 1.0], action_labels=["try", "wait", "win"])


def test_worked_example():
    """r(try) = 1: the adversary keeps try at 0 with 1/2, so V(0) = g (1/2) / (1 - g / 2) = 1/3
    at g = 1/2 (nominal 1/2); r = 2: try never leaves, and wait (0.2) wins."""
    M = chain()
    nominal = robust_value_iteration(M, 0.5, 0.0, tol=1e-12)
    assert np.allclose(nominal.values, [0.5, 1, 0], atol=1e-11) and nominal.policy[0] == 0
    one = robust_value_iteration(M, 0.5, [1.0, 0, 0], tol=1e-12)
    assert np.allclose(one.values, [1 / 3, 1, 0], atol=1e-11) and one.policy[0] == 0
    W = worst_case(M, one.values, [1.0, 0, 0])
    assert np.allclose(W.T.toarray()[0], [0.5, 0.5, 0])
    two = robust_value_iteration(M, 0.5, [2.0, 0, 0], tol=1e-12)
    assert np.allclose(two.values, [0.2, 1, 0], atol=1e-11) and two.policy[0] == 1


def test_errors_name_the_action():
    M = chain()
    with pytest.raises(SolverError, match="radius of .*wait.* is -0.1"):
        robust_value_iteration(M, 0.5, [0.0, -0.1, 0.0])
    with pytest.raises(SolverError, match="radius of .*win.* is nan"):
        worst_case(M, np.zeros(3), [0.0, 0.0, np.nan])
    with pytest.raises(SolverError, match=r"radius has shape \(2,\)"):
        robust_value_iteration(M, 0.5, [0.0, 0.0])
    with pytest.raises(SolverError, match="gamma"):
        robust_value_iteration(M, 1.0, 0.5)
    with pytest.raises(SolverError, match="values at"):
        worst_case(M, [0.0, np.inf, 0.0], 0.5)
    with pytest.raises(ConvergenceError, match="robust value iteration"):
        robust_value_iteration(M, 0.99, 0.5, tol=1e-12, max_iter=3)


def test_exact_input_and_no_actions():
    M = chain().to_exact()
    assert np.allclose(robust_value_iteration(M, 0.5, 1.0).values[1:], [1, 0])
    E = MDP.from_arrays(2, [], np.zeros((0, 2)), [])
    res = robust_value_iteration(E, 0.9, 0.3)
    assert res.values.tolist() == [0, 0] and res.policy.tolist() == [-1, -1]
