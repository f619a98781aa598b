"""Thin, headless robosuite Lift wrapper: make, observe, act, exact save/restore.

Only this module imports robosuite (lazily, inside functions), so the rest of
``robosuite_bridge`` works without it.  Facts this module relies on (robosuite
1.5.2, mujoco 3.9.0; see docs/robosuite.md):

- The arm runs an OSC_POSITION part controller wrapped into a composite config by
  ``refactor_composite_controller_config(part, "Panda", ["right"])``; the action is
  4-D: xyz delta in [-1, 1] (scaled to +-5 cm of target displacement per control
  step by the controller's ``output_max``) and the gripper command (-1 open, +1 close).
- robosuite prints macro and missing-model warnings at import; they are silenced
  through its own mechanism: a ``robosuite.macros_private`` module (only if the
  user has no real one) that sets ``CONSOLE_LOGGING_LEVEL = "ERROR"``.
- ``hard_reset=False``: the model is built once (so cube size and mass, sampled at
  build time from the ``seed``, stay fixed) and every reset re-places the cube
  with the environment's ``rng``, which we re-seed per episode for reproducibility.
"""

from __future__ import annotations

import importlib.util
import os
import sys
import types
from dataclasses import dataclass, field

import numpy as np

__all__ = ["EnvConfig", "LiftEnv", "SimSnapshot", "robosuite_available", "silence_robosuite_macros"]


def seed_samplers(sampler, rng) -> None:
    """Give a placement sampler and, for robosuite's ``SequentialCompositeSampler``
    (PickPlace, NutAssembly), every sampler inside it the rng: the composite's own ``rng``
    is never read, so seeding only it leaves those tasks' placements unseeded."""
    if sampler is None:
        return
    sampler.rng = rng
    for sub in getattr(sampler, "samplers", {}).values():
        seed_samplers(sub, rng)


def robosuite_available() -> bool:
    return importlib.util.find_spec("robosuite") is not None


def silence_robosuite_macros(level: str = "ERROR") -> None:
    """Provide ``robosuite.macros_private`` (robosuite's documented override file)
    with ``CONSOLE_LOGGING_LEVEL = level`` unless the user installed a real one.
    Must run before the first ``import robosuite``; a no-op afterwards."""
    name = "robosuite.macros_private"
    if name in sys.modules or "robosuite" in sys.modules:
        return
    spec = importlib.util.find_spec("robosuite")  # top-level: does not import the package
    if spec is None:
        return
    for loc in spec.submodule_search_locations or ():
        if os.path.exists(os.path.join(loc, "macros_private.py")):
            return  # the user's own macro file wins
    mod = types.ModuleType(name)
    setattr(mod, "CONSOLE_LOGGING_LEVEL", level)  # noqa: B010 - a module built at run time
    setattr(mod, "FILE_LOGGING_LEVEL", None)  # noqa: B010
    sys.modules[name] = mod


@dataclass(frozen=True)
class EnvConfig:
    """robosuite Lift settings.  ``control_freq`` 10 Hz as in the paper's runs;
    ``horizon`` is robosuite's own episode limit (we stop episodes ourselves)."""

    robot: str = "Panda"
    control_freq: int = 10
    horizon: int = 1000
    env_seed: int = 0
    hard_reset: bool = False
    reward_shaping: bool = False


@dataclass
class SimSnapshot:
    """Everything needed to restore the simulator exactly: flattened MuJoCo state
    plus the hidden controller state (gripper accumulated command, controller update
    cache, OSC nullspace posture target), MuJoCo's constraint-solver warm start
    (``qacc_warmstart``; without it next states differ in the last bits, ~1e-18) and
    robosuite's step counter."""

    qstate: np.ndarray
    warmstart: np.ndarray | None = None
    gripper_action: dict = field(default_factory=dict)
    new_update: dict = field(default_factory=dict)
    initial_joint: dict = field(default_factory=dict)
    timestep: int = 0


class LiftEnv:
    """A robosuite Lift environment plus the few features the bridge needs.

    ``steps`` counts control steps taken through :meth:`step` (every one costs
    simulator time), ``resets`` counts resets; both are the sample accounting."""

    def __init__(self, config: EnvConfig = EnvConfig()):
        silence_robosuite_macros()
        import robosuite
        from robosuite.controllers import load_part_controller_config
        from robosuite.controllers.composite.composite_controller_factory import (
            refactor_composite_controller_config,
        )

        self.config = config
        part = load_part_controller_config(default_controller="OSC_POSITION")
        ctrl = refactor_composite_controller_config(part, config.robot, ["right"])
        self.env = robosuite.make(
            "Lift",
            robots=config.robot,
            controller_configs=ctrl,
            has_renderer=False,
            has_offscreen_renderer=False,
            use_camera_obs=False,
            control_freq=config.control_freq,
            horizon=config.horizon,
            hard_reset=config.hard_reset,
            reward_shaping=config.reward_shaping,
            ignore_done=True,
            seed=config.env_seed,
        )
        self.robot = self.env.robots[0]
        self.table_z = float(self.env.model.mujoco_arena.table_offset[2])
        self.steps = 0
        self.resets = 0
        self.obs: dict | None = None

    # ------------------------------------------------------------------ basics
    @property
    def action_dim(self) -> int:
        return int(self.env.action_dim)

    def reset(self, episode_seed=None) -> dict | None:
        """Reset with robosuite's random cube placement; ``episode_seed`` (int or
        sequence of ints) re-seeds the environment's rng first (reproducible)."""
        if episode_seed is not None:
            rng = np.random.default_rng(episode_seed)
            self.env.rng = rng
            seed_samplers(self.env.placement_initializer, rng)
        self.obs = self.env.reset()
        self.resets += 1
        return self.obs

    def step(self, action) -> dict | None:
        self.obs, _, _, _ = self.env.step(np.asarray(action, dtype=np.float64))
        self.steps += 1
        return self.obs

    def success(self) -> bool:
        """robosuite's own Lift success check."""
        return bool(self.env._check_success())

    # ---------------------------------------------------------------- features
    def _ids(self):
        if not hasattr(self, "_cached_ids"):
            sim, r = self.env.sim, self.robot
            g = r.gripper["right"] if isinstance(r.gripper, dict) else r.gripper
            site = r.eef_site_id["right"] if isinstance(r.eef_site_id, dict) else r.eef_site_id
            q = r._ref_gripper_joint_pos_indexes
            q = q["right"] if isinstance(q, dict) else q
            qv = r._ref_gripper_joint_vel_indexes
            qv = qv["right"] if isinstance(qv, dict) else qv
            self._cached_ids = (g, int(site), np.asarray(q, dtype=np.int64), int(self.env.cube_body_id),
                                np.asarray(qv, dtype=np.int64))
            del sim
        return self._cached_ids

    def feature_vector(self) -> np.ndarray:
        """The continuous features (``discretize.FEATURES``), read from the simulator state
        itself (not from robosuite's observables, whose sampling timers are not part of the
        restorable state): grip-site xyz, cube centre xyz, finger separation (m), gripper
        accumulated command in [-1, 1] (+1 closed), table height, grip-site linear
        velocity (world frame, m/s)."""
        g, site, q, cube, _ = self._ids()
        d = self.env.sim.data
        qp = d.qpos[q]
        ca = np.asarray(getattr(g, "current_action", np.zeros(2)), dtype=np.float64)
        cmd = float((ca[-1] - ca[0]) / 2.0) if ca.size >= 2 else float(ca.ravel()[0]) if ca.size else 0.0
        import mujoco

        vel = np.zeros(6)
        mujoco.mj_objectVelocity(self.env.sim.model._model, d._data, mujoco.mjtObj.mjOBJ_SITE, site, vel, 0)
        return np.concatenate([d.site_xpos[site], d.body_xpos[cube],
                               [qp[0] - qp[1], cmd, self.table_z], vel[3:]]).astype(np.float64)

    def finger_rate(self) -> float:
        """d(finger separation)/dt (m/s; < 0 closing) from the finger joints' velocities, which
        are part of the simulator's restorable state."""
        qv = self._ids()[4]
        v = self.env.sim.data.qvel[qv]
        return float(v[0] - v[1])

    # --------------------------------------------------------- save / restore
    def _parts(self):
        r = self.robot
        grippers = r.gripper if isinstance(r.gripper, dict) else {"right": r.gripper}
        ctrls = dict(getattr(r.composite_controller, "part_controllers", {}))
        return grippers, ctrls

    def snapshot(self) -> SimSnapshot:
        grippers, ctrls = self._parts()
        snap = SimSnapshot(qstate=np.array(self.env.sim.get_state().flatten(), dtype=np.float64),
                           warmstart=np.array(self.env.sim.data.qacc_warmstart, dtype=np.float64),
                           timestep=int(self.env.timestep))
        for k, g in grippers.items():
            ca = getattr(g, "current_action", None)
            snap.gripper_action[k] = None if ca is None else np.array(ca, dtype=np.float64)
        for k, c in ctrls.items():
            snap.new_update[k] = bool(getattr(c, "new_update", True))
            ij = getattr(c, "initial_joint", None)
            snap.initial_joint[k] = None if ij is None else np.array(ij, dtype=np.float64)
        return snap

    def restore(self, snap: SimSnapshot) -> dict | None:
        """Restore a snapshot exactly (next states were measured bit-identical)."""
        self.env.sim.set_state_from_flattened(snap.qstate)
        self.env.sim.forward()
        if snap.warmstart is not None:
            self.env.sim.data.qacc_warmstart[:] = snap.warmstart
        grippers, ctrls = self._parts()
        for k, g in grippers.items():
            if snap.gripper_action.get(k) is not None:
                g.current_action = np.array(snap.gripper_action[k])
        for k, c in ctrls.items():
            if k in snap.new_update:
                c.new_update = snap.new_update[k]
            if snap.initial_joint.get(k) is not None:
                c.initial_joint = np.array(snap.initial_joint[k])
        self.env.timestep = snap.timestep
        self.obs = self.env._get_observations(force_update=True)
        return self.obs

    def close(self) -> None:
        try:
            self.env.close()
        except Exception:  # noqa: BLE001 - closing a headless env is best effort
            pass
