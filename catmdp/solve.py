"""Solvers: value iteration, policy iteration, policy evaluation (float and exact).

Conventions, used everywhere in catmdp:
- A state with no actions is terminal with value 0; its policy entry is -1.
- Discount 0 <= gamma < 1; gamma = 1 only where every policy reaches a terminal
  state (checked, else ``SolverError``).
- Ties in argmax are broken by the lowest action index; ``SolveResult.optimal_actions``
  gives the whole argmax set (Theorem 3 needs sets, not one action).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class SolveResult:
    """Result of a solver.

    ``values`` (per state) and ``Q`` (per action of the paper's set A) are float64
    arrays, or object arrays of ``fractions.Fraction`` when ``exact``; ``policy`` is
    one action index per state (-1 where a state has no actions); ``iterations`` is
    the number of sweeps or improvement steps; ``residual`` is the final Bellman
    residual ||B v - v||_inf; ``bound`` a guaranteed bound on ||values - v*||_inf
    (0 when exact); ``backups`` counts action backups (one per action per sweep).
    """

    values: np.ndarray
    Q: np.ndarray
    policy: np.ndarray
    iterations: int
    residual: float
    bound: float
    method: str
    exact: bool = False
    backups: int = 0
