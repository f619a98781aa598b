"""From samples to the paper's zig-zag reach <- reached -> lift, solved compositionally.

- ``build_models``: the exact catmdp MDPs M_reach, M_lift (``MDP.from_counts``), the
  interface N_0 = reached (the reach goal cell; it has no actions, since the reach task
  ends there: the reach MDP has no actions at its goal), its subprocess inclusion
  N_0 -> M_reach (``catmdp.subprocess``) and the morphism N_0 -> M_lift sending the
  goal to the lift MDP's initial cell (cube on the table, hand at cube height, gripper
  open).  With no actions in N_0 both morphisms are genuine (psi, T and R conditions
  are vacuous; only the state map matters) and ``Morphism.check()`` passes.
- ``solve``: the composite ``catmdp.ZigZag(...).composite()`` is solved by value
  iteration (``catmdp.value_iteration``); ``PolicyTable`` pulls the apex policy back
  along the legs to one discrete action per cell for each phase (-1 where the model
  has no action).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from catmdp import MDP, Morphism
from catmdp.errors import ConfigurationError

from .discretize import LiftDiscretizer, ReachDiscretizer
from .samples import EpisodeSamples, Estimate, estimate

__all__ = ["Models", "PolicyTable", "build_models", "estimates", "solve"]


def cell_potential(cells, phi, n_cells: int, default: np.ndarray) -> np.ndarray:
    """Mean of ``phi`` over the sample points in each cell (``default`` where none)."""
    cells = np.asarray(cells, dtype=np.int64)
    k = np.bincount(cells, minlength=n_cells)
    s = np.bincount(cells, weights=np.asarray(phi, dtype=np.float64), minlength=n_cells)
    out = np.asarray(default, dtype=np.float64).copy()
    out[k > 0] = s[k > 0] / k[k > 0]
    return out


def _reach_phi(reach: ReachDiscretizer, F) -> np.ndarray:
    return -np.linalg.norm(reach.offset(F), axis=1)


def _lift_phi(F) -> np.ndarray:
    F = np.atleast_2d(F)
    return F[:, 2] - np.abs(F[:, 2] - F[:, 5])  # z_r - |z_r - z_o|: the paper's r = phi' - phi


def estimates(data: EpisodeSamples, reach: ReachDiscretizer, lift: LiftDiscretizer,
              max_denominator: int = 10**6, reward_mode: str = "sample",
              pessimism: float = 0.0) -> tuple[Estimate, Estimate]:
    """Count estimates of both phases from stored samples (no simulator).

    Both dense rewards of the paper are potential differences, r = phi(s') - phi(s)
    (reach: phi = -||p_r - p_o||; lift: phi = z_r - |z_r - z_o|).  ``reward_mode``:
    - ``"sample"``: R = mean of the observed r (plus task rewards);
    - ``"potential"``: R = mean of Phi(c') - Phi(c) with Phi(c) the mean phi over the
      sample points in cell c: the same reward measured at cell resolution, so every
      cycle of cells has return exactly 0 (no reward from going round in circles,
      which the "sample" rewards of a coarse cell can suggest; see docs).
    """
    if reward_mode not in ("sample", "potential"):
        raise ConfigurationError(f"reward_mode must be 'sample' or 'potential', got {reward_mode!r}")
    r = data.phase == 0
    l_ = data.phase == 1
    Fr, F2r, Fl, F2l = data.F[r], data.F2[r], data.F[l_], data.F2[l_]
    cr, cr2 = reach.cells(Fr), reach.cells(F2r)
    cl, cl2 = lift.cells(Fl), lift.cells(F2l)
    if reward_mode == "sample":
        rew_r = reach.reward(Fr, F2r)
        rew_l = lift.reward(Fl, F2l, data.success[l_])
    else:
        g = reach.grid
        default_r = -np.linalg.norm(g.center(np.arange(g.n_cells))[:, :3], axis=1)
        Phi = cell_potential(np.r_[cr, cr2], np.r_[_reach_phi(reach, Fr), _reach_phi(reach, F2r)],
                             g.n_cells, default_r)
        rew_r = Phi[cr2] - Phi[cr] + reach.task_reward * (cr2 == reach.goal_cell)
        gl = lift.grid
        ctr = gl.center(np.arange(gl.n_cells))
        default_l = ctr[:, 0] + ctr[:, 1] - np.abs(ctr[:, 1])
        Fl_all = np.r_[Fl, F2l]
        phi_l = _lift_phi(Fl_all) - Fl_all[:, 8]  # relative to the table, like default_l
        Phl = cell_potential(np.r_[cl, cl2], phi_l, gl.n_cells, default_l)
        rew_l = Phl[cl2] - Phl[cl] + lift.task_reward * np.asarray(data.success[l_], dtype=np.float64)
    er = estimate(cr, data.action[r], cr2, rew_r, reach.n_cells, reach.n_actions,
                  max_denominator, exclude_cells=(reach.goal_cell,), pessimism=pessimism)
    el = estimate(cl, data.action[l_], cl2, rew_l, lift.n_cells, lift.n_actions, max_denominator,
                  exclude_cells=lift.success_cells(), pessimism=pessimism)
    return er, el


@dataclass
class Models:
    reach: MDP          # M_reach
    lift: MDP           # M_lift
    reached: MDP        # N_0
    to_reach: Morphism  # N_0 -> M_reach
    to_lift: Morphism   # N_0 -> M_lift
    est_reach: Estimate
    est_lift: Estimate

    def check(self) -> None:
        """Every morphism of the diagram satisfies the paper's three conditions."""
        self.to_reach.check()
        self.to_lift.check()


def build_models(data: EpisodeSamples, reach: ReachDiscretizer, lift: LiftDiscretizer,
                 max_denominator: int = 10**6, labels: bool = False, reward_mode: str = "sample",
                 pessimism: float = 0.0) -> Models:
    import catmdp

    er, el = estimates(data, reach, lift, max_denominator, reward_mode, pessimism)
    sl_r = (lambda c: reach.grid.label(c)) if labels else None
    al_r = (lambda c, a: f"{reach.grid.label(c)} {reach.action_name(a)}") if labels else None
    sl_l = (lambda c: lift.grid.label(c)) if labels else None
    al_l = (lambda c, a: f"{lift.grid.label(c)} {lift.action_name(a)}") if labels else None
    M_r = er.to_mdp(sl_r, al_r)
    M_l = el.to_mdp(sl_l, al_l)
    to_reach = catmdp.subprocess(M_r, [reach.goal_cell])
    N0 = to_reach.source
    if N0.n_actions:
        raise AssertionError("the reach goal must be terminal in M_reach")
    to_lift = catmdp.Morphism(N0, M_l, np.array([lift.interface_cell()]), np.zeros(0, dtype=np.int64))
    return Models(M_r, M_l, N0, to_reach, to_lift, er, el)


@dataclass
class PolicyTable:
    """Per phase: discrete action per cell (-1: no modelled action), and the apex values."""

    reach: np.ndarray
    lift: np.ndarray
    values_reach: np.ndarray
    values_lift: np.ndarray
    solver: str


def _pullback(leg, est: Estimate, apex_policy: np.ndarray, apex_values: np.ndarray, n_cells: int):
    inv = np.full(len(leg.target.psi), -1, dtype=np.int64)
    inv[np.asarray(leg.g)] = np.arange(len(leg.g))
    apex_state = np.asarray(leg.f)
    alpha = apex_policy[apex_state]
    comp = np.where(alpha >= 0, inv[np.maximum(alpha, 0)], -1)
    table = np.where(comp >= 0, est.pairs[np.maximum(comp, 0), 1], -1) if len(est.pairs) else \
        np.full(n_cells, -1, dtype=np.int64)
    return table.astype(np.int64), apex_values[apex_state]


def _vi(M, gamma, tol):
    """(values, policy, solver name) of ``catmdp.value_iteration`` on M."""
    from catmdp import value_iteration as vi

    res = vi(M.to_float(), gamma, tol=tol)
    return (np.asarray(res.values, dtype=np.float64), np.asarray(res.policy, dtype=np.int64),
            f"{vi.__module__}.{vi.__name__}")


def solve(models: Models, gamma: float = 0.95, tol: float = 1e-8, mode: str = "composite") -> PolicyTable:
    """Compose with ``catmdp.ZigZag`` and get one policy on the apex:

    - ``mode="composite"``: value iteration on the composite MDP C_1 = M_r cup_{N_0} M_l;
    - ``mode="stitched"``: value iteration on each component alone, policies stitched on
      C_1 (Theorem 3: follow pi_reach until ``reached``, then pi_lift).
    Returns the policy pulled back to reach and lift cells."""
    import catmdp

    zz = catmdp.ZigZag(components=[models.reach, models.lift],
                       interfaces=[(models.to_reach, models.to_lift)])
    comp = zz.composite()
    apex = comp.apex
    if mode == "composite":
        V, policy, solver = _vi(apex, gamma, tol)
    elif mode == "stitched":
        Vr, pr, solver = _vi(models.reach, gamma, tol)
        Vl, pl, _ = _vi(models.lift, gamma, tol)
        policy = np.asarray(catmdp.stitched_policy(zz, [pr, pl])[0], dtype=np.int64)
        V = np.zeros(apex.n_states)
        leg_r, leg_l = comp.legs
        V[np.asarray(leg_r.f)] = Vr
        V[np.asarray(leg_l.f)] = Vl  # the glued state takes lift's value (its owner)
        solver = f"stitched({solver})"
    else:
        raise ConfigurationError(f"mode must be 'composite' or 'stitched', got {mode!r}")
    leg_r, leg_l = comp.legs
    tr, vr = _pullback(leg_r, models.est_reach, policy, V, models.reach.n_states)
    tl, vl = _pullback(leg_l, models.est_lift, policy, V, models.lift.n_states)
    return PolicyTable(tr, tl, vr, vl, solver)
