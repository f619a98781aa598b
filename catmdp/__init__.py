"""catmdp: the category of Markov decision processes, computable.

After Bakirtzis et al., "Reduce, Reuse, Recycle: Categories for Compositional
Reinforcement Learning".  See ``docs/`` for the tutorial and the errata.
"""

from . import errors, exact, solve
from .colimit import Colimit, coequalizer, colimit, coproduct, disjoint_union, pushout
from .mdp import ATOL, MDP, empty_mdp, point_mdp
from .morphism import Morphism, identity, initial, terminal
from .reduce import lift_policy, minimize, quotient, quotient_factor
from .reuse import ReuseResult, recycle, reuse, transport_policy
from .robust import robust_value_iteration, worst_case
from .solve import (
    SolveResult,
    check_terminating,
    evaluate,
    gauss_seidel,
    greedy,
    modified_policy_iteration,
    optimal_actions,
    policy_iteration,
    q_values,
    value_iteration,
)
from .subprocess import closed_actions, factor, inclusion, puncture, subprocess
from .theorem3 import Theorem3Report, check_theorem3, stitched_policy
from .zigzag import ZigZag, zigzag

__all__ = [
    "ATOL", "MDP", "Colimit", "Morphism", "ZigZag", "closed_actions", "coequalizer", "colimit",
    "coproduct", "disjoint_union", "empty_mdp", "errors", "exact", "factor", "identity", "inclusion",
    "initial", "point_mdp", "puncture", "pushout", "subprocess", "terminal", "zigzag",
    "SolveResult", "evaluate", "policy_iteration", "solve", "value_iteration", "check_terminating",
    "gauss_seidel", "greedy", "modified_policy_iteration", "optimal_actions", "q_values",
    "Theorem3Report", "check_theorem3", "stitched_policy",
    "lift_policy", "minimize", "quotient", "quotient_factor",
    "ReuseResult", "recycle", "reuse", "transport_policy",
    "robust_value_iteration", "worst_case",
]
