"""catmdp: the category of Markov decision processes, computable.

After Bakirtzis et al., "Reduce, Reuse, Recycle: Categories for Compositional
Reinforcement Learning".  See ``docs/`` for the tutorial and the errata.
"""

from . import errors, exact
from .mdp import ATOL, MDP, empty_mdp, point_mdp

__all__ = ["ATOL", "MDP", "empty_mdp", "errors", "exact", "point_mdp"]
