"""Discretizers: continuous robosuite features -> finite cells, discrete actions -> commands.

Plain frozen dataclasses, no simulator needed.  A :class:`Grid` is a product of 1-D
nonuniform bins given by interior edges (each axis has ``len(edges) + 1`` cells, the
outer two unbounded); a value ``x`` falls in bin ``searchsorted(edges, x, "right")``,
i.e. bins are half-open ``[e_i, e_{i+1})``.  Cells are numbered in C order over the axes.

Feature vectors (one row per sample, see ``FEATURES``) are built by
``robosuite_bridge.env.LiftEnv.feature_vector``: hand xyz, cube xyz, gripper width,
gripper command, table height.  The two sub-task discretizations of the paper:

- :class:`ReachDiscretizer` (M_r): the hand-cube offset ``p_r - p_o`` (the paper's
  state [p_r, p_o] reduced to the offset, which is what the reach dynamics and reward
  depend on); actions are hand displacements along one axis at two magnitudes; the
  goal (subprocess ``reached``) is the central cell, the box |offset_i| < 1 cm.
- :class:`LiftDiscretizer` (M_l): object height above the table, hand height relative
  to the object (together a linear reparametrization of the paper's [z_r, z_o]),
  gripper width, and the gripper's accumulated command (added: width alone is not
  Markov, see docs/robosuite.md); actions are {up, hold, down} x {open, close}, x/y held
  (servoed to the lift-start position).

Defaults were chosen by measurement (docs/robosuite.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from catmdp.errors import ConfigurationError

__all__ = ["FEATURES", "Grid", "LiftDiscretizer", "ReachDiscretizer", "feature_index", "reach_edges_z"]

FEATURES = ("hand_x", "hand_y", "hand_z", "cube_x", "cube_y", "cube_z", "width", "grip_cmd", "table_z",
            "hand_vx", "hand_vy", "hand_vz")


def feature_index(name: str) -> int:
    return FEATURES.index(name)


HAND = slice(0, 3)
CUBE = slice(3, 6)
W, CMD, TABLE = 6, 7, 8
VEL = slice(9, 12)
W_RATE = 15
"""The task feature vector's column of the fingers' width rate, m/s."""
YAW_ERR = 16
"""The task feature vector's last column (``tasks.N_TASK_FEAT``): the hand's yaw error to Nut's handle
(rad, ``tasks.yaw_error``; NaN for a task that does not servo the yaw)."""


def hand_speed(F, dims: int, option: str) -> np.ndarray:
    """||v|| of the first ``dims`` hand-velocity columns (3: speed, 2: xy speed) of each
    feature row; a feature vector without them is a clear error naming ``option``."""
    F = np.atleast_2d(F)
    if F.shape[1] < VEL.stop:
        raise ConfigurationError(f"{option} needs feature vectors with hand velocity ({VEL.stop} columns)")
    return np.linalg.norm(F[:, VEL][:, :dims], axis=1)


def hand_object_xy(F) -> np.ndarray:
    """The hand-object xy distance (m) of each feature row: the lift's abort (``LiftPhase.lost``)
    and its optional axis (``LiftDiscretizer.xy_offset_edges``)."""
    F = np.atleast_2d(F)
    return np.linalg.norm(F[:, HAND][:, :2] - F[:, CUBE][:, :2], axis=1)


def feature_column(F, col: int, need: str, old: str) -> np.ndarray:
    """Column ``col`` of each feature row; rows without it (NaN, or too few columns) are a clear
    error: ``need`` (what needs it) naming the first such row, ``old`` why such rows exist."""
    F = np.atleast_2d(F)
    if F.shape[1] <= col:
        raise ConfigurationError(f"{need}; the feature rows have {F.shape[1]} columns{old}")
    bad = np.flatnonzero(~np.isfinite(F[:, col]))
    if len(bad):
        raise ConfigurationError(f"{need}; row {int(bad[0])} of {len(F)} has {F[bad[0], col]!r} there{old}")
    return F[:, col]


def finger_rate(F) -> np.ndarray:
    """Column ``W_RATE`` of each feature row (``feature_column``; NaN in samples saved before it existed)."""
    return feature_column(F, W_RATE, f"finger_rate_edges (--lift-fingers) needs the fingers' width rate, feature column "
                          f"{W_RATE}", " (samples saved before the column existed cannot be read with it)")


def hand_yaw_error(F) -> np.ndarray:
    """Column ``YAW_ERR`` of each feature row (``feature_column``): the hand's yaw error to the handle, rad."""
    return feature_column(F, YAW_ERR, f"yaw_edges (--reach-yaw) needs the hand's yaw error, feature column {YAW_ERR}",
                          " (a task that does not servo the yaw, and samples saved before round 54, have none)")


@dataclass(frozen=True)
class Grid:
    """Product of nonuniform 1-D bins; ``edges[i]`` are axis i's increasing interior edges."""

    edges: tuple[tuple[float, ...], ...]
    names: tuple[str, ...] = ()

    def __post_init__(self):
        for i, e in enumerate(self.edges):
            if any(b <= a for a, b in zip(e, e[1:])):
                raise ConfigurationError(f"axis {i}: edges must be strictly increasing, got {e}")
        if self.names and len(self.names) != len(self.edges):
            raise ConfigurationError(f"one name per axis: {len(self.names)} names for {len(self.edges)} axes")

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(e) + 1 for e in self.edges)

    @property
    def n_cells(self) -> int:
        return int(np.prod(self.shape))

    def bins(self, X) -> np.ndarray:
        """Per-axis bin indices, shape (n, n_axes), for points X of shape (n, n_axes)."""
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        if X.shape[1] != len(self.edges):
            raise ConfigurationError(f"points have {X.shape[1]} coordinates, grid has {len(self.edges)} axes")
        return np.stack([np.searchsorted(np.asarray(e, dtype=np.float64), X[:, i], side="right")
                         for i, e in enumerate(self.edges)], axis=1).astype(np.int64)

    def cells(self, X) -> np.ndarray:
        """Cell index of each point (C order over the axes)."""
        b = self.bins(X)
        return np.ravel_multi_index(tuple(b.T), self.shape).astype(np.int64)

    def unravel(self, cells) -> np.ndarray:
        return np.stack(np.unravel_index(np.asarray(cells, dtype=np.int64), self.shape), axis=1)

    def bounds(self, cell: int) -> list[tuple[float, float]]:
        """The box [lo, hi) of a cell, axis by axis (infinite outer bins)."""
        out = []
        for i, b in enumerate(self.unravel([cell])[0]):
            e = (-np.inf, *self.edges[i], np.inf)
            out.append((float(e[b]), float(e[b + 1])))
        return out

    def center(self, cells) -> np.ndarray:
        """A representative point per cell: the bin midpoint, or for an outer bin the
        edge moved outward by the neighbouring bin width (used by nominal priors)."""
        b = self.unravel(cells)
        out = np.empty(b.shape, dtype=np.float64)
        for i, edges in enumerate(self.edges):
            e = np.asarray(edges, dtype=np.float64)
            w_lo = e[1] - e[0] if len(e) > 1 else 0.01
            w_hi = e[-1] - e[-2] if len(e) > 1 else 0.01
            ext = np.concatenate([[e[0] - w_lo], e, [e[-1] + w_hi]])
            out[:, i] = 0.5 * (ext[b[:, i]] + ext[b[:, i] + 1])
        return out

    def label(self, cell: int) -> str:
        parts = []
        for i, (lo, hi) in enumerate(self.bounds(cell)):
            n = self.names[i] if self.names else f"x{i}"
            parts.append(f"{n}[{lo:g},{hi:g})")
        return " ".join(parts)


_XY = (-0.10, -0.05, -0.03, -0.02, -0.01, 0.01, 0.02, 0.03, 0.05, 0.10)
_Z = (-0.02, -0.01, 0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.17)


def reach_edges_z(top: float) -> tuple[float, ...]:
    """Reach's default z edges with the goal box's top edge (0.01) moved to ``top`` (m above the
    grasp point; the edges in (0, top] dropped): the goal cell becomes dz in [-0.01, top)."""
    if not 0.0 < top < 0.05:
        raise ConfigurationError(f"the reached box's z top must lie in (0, 0.05) m, got {top!r}")
    return tuple(sorted({e for e in _Z if not 0.0 < e <= top} | {top}))


def diagonal_moves(m: float) -> list[np.ndarray]:
    """The four xy diagonals (+-m, +-m, 0): robosuite's OSC moves each axis as far as a one-axis
    command of m does, so a carry takes max(|dx|, |dy|) steps instead of |dx| + |dy|."""
    return [np.array([sx * m, sy * m, 0.0]) for sx in (1.0, -1.0) for sy in (1.0, -1.0)]


def axis_moves(magnitudes) -> list[np.ndarray]:
    """The one-axis moves (+-m along x, y, z for each magnitude m, in that order): every moving
    phase's first actions."""
    return [np.array([sign * m if k == axis else 0.0 for k in range(3)])
            for m in magnitudes for axis in range(3) for sign in (1.0, -1.0)]


def extra_moves(m: float, diagonal: bool, descend: bool) -> list[np.ndarray]:
    """The moves appended after a phase's one-axis actions (which keep their indices): the four xy
    diagonals at m if ``diagonal``; then, if ``descend``, each xy move at m (+-x, +-y, and those
    diagonals) with -z at m, so a hand travels and descends in one step (``TaskSpec.descend``)."""
    diag = diagonal_moves(m) if diagonal else []
    if not descend:
        return diag
    lateral = axis_moves((m,))[:4]  # +x, -x, +y, -y
    return diag + [v - np.array([0.0, 0.0, m]) for v in lateral + diag]


def move_name(v) -> str:
    """``+x*1``, ``+x-y*1`` (a diagonal) or ``stay`` for a hand displacement's first three components."""
    axes = np.flatnonzero(np.asarray(v)[:3])
    if not len(axes):
        return "stay"
    return "".join(f"{'+' if v[k] > 0 else '-'}{'xyz'[k]}" for k in axes) + f"*{abs(v[axes[0]]):g}"


@dataclass(frozen=True)
class ReachDiscretizer:
    """M_r: cells over the hand-cube offset d = p_r - p_o (m); actions move the hand.

    ``moves`` are the discrete actions as 3-D commands in robosuite's normalized units
    (1.0 = 5 cm target displacement; measured actual motion is ~2 cm per 0.1 s step at
    1.0 and ~0.7 cm at 0.3); the gripper is commanded open (-1) throughout.  The goal
    cell is the one containing offset 0; with the default edges it is the box
    |d_i| < 1 cm (contains the paper's ball ||d|| < 1 cm; see docs for why a box).
    ``task_reward`` is added when a transition enters the goal (the paper's r_task).
    """

    edges_xy: tuple[float, ...] = _XY
    edges_z: tuple[float, ...] = _Z
    magnitudes: tuple[float, ...] = (1.0, 0.3)
    gripper: float = -1.0
    task_reward: float = 10.0
    nominal_gain: float = 0.04
    """Prior (exploration only): expected offset change per unit command, m (measured ~0.02-0.04)."""
    speed_edges: tuple[float, ...] = ()
    """Optional 4th axis: hand speed ||v|| (m/s) bins; the goal then also needs the lowest bin
    (the arm's velocity is hidden state of the OSC dynamics; see docs), unless not ``speed_goal``."""
    speed_goal: bool = True
    """With ``speed_edges``: False folds the goal box's cells of every speed into ``goal_cell`` (the
    lowest bin's), so reached is the offset box alone and the axis only tells the other cells apart
    (``TaskSpec.reach_rest``)."""
    include_stay: bool = False
    """Add the action 'stay' (zero displacement: the controller brakes)."""
    nominal_speed: float = 0.2
    """Prior (exploration only): speed after a step, m/s per unit command (measured 0.22)."""
    diagonal: bool = False
    """Add the four xy diagonals at the first magnitude (``diagonal_moves``), after the other
    actions: one step moves x and y at once (``TaskSpec.diagonal``)."""
    descend: bool = False
    """Add the descending moves (``extra_moves``): one step moves in xy and down (``TaskSpec.descend``)."""
    yaw_edges: tuple[float, ...] = ()
    """Optional last axis: the hand's yaw error to the handle (rad, ``hand_yaw_error``; ``TaskSpec.reach_yaw``).
    While Nut's yaw servo turns the hand, the hand drifts sideways, up to 16 mm a step, the drift's sign the
    error's (round 54).  The goal box is folded over it: reached is the offset box at any yaw.  Not kept
    (round 54: 205 / 250 against 229 without it)."""

    @property
    def grid(self) -> Grid:
        axes = [(self.edges_xy, "dx"), (self.edges_xy, "dy"), (self.edges_z, "dz")]
        axes += [(self.speed_edges, "speed")] * bool(self.speed_edges) + [(self.yaw_edges, "yaw")] * bool(self.yaw_edges)
        return Grid(tuple(e for e, _ in axes), tuple(n for _, n in axes))

    @property
    def n_cells(self) -> int:
        return self.grid.n_cells

    @property
    def moves(self) -> np.ndarray:
        out = axis_moves(self.magnitudes)
        if self.include_stay:
            out.append(np.zeros(3))
        return np.asarray(out + extra_moves(self.magnitudes[0], self.diagonal, self.descend))

    @property
    def n_actions(self) -> int:
        return len(self.moves)

    def action_name(self, a: int) -> str:
        return move_name(self.moves[a])

    def command(self, a: int) -> np.ndarray:
        """The 4-D robosuite action for discrete action a."""
        return np.concatenate([self.moves[int(a)], [self.gripper]])

    def offset(self, F) -> np.ndarray:
        F = np.atleast_2d(F)
        return F[:, HAND] - F[:, CUBE]

    def state(self, F) -> np.ndarray:
        """The continuous reach state: the offset, plus the hand speed if ``speed_edges``, plus the
        yaw error if ``yaw_edges``."""
        F = np.atleast_2d(F)
        cols = [self.offset(F)]
        if self.speed_edges:
            cols.append(hand_speed(F, 3, "speed_edges"))
        if self.yaw_edges:
            cols.append(hand_yaw_error(F))
        return np.column_stack(cols)

    def state_cells(self, x) -> np.ndarray:
        """The cells of continuous reach states (rows of ``state``), the goal box folded into
        ``goal_cell`` at every speed unless ``speed_goal``, and at every yaw error."""
        c = self.grid.cells(x)
        fold = [3] * bool(self.speed_edges and not self.speed_goal) + [3 + bool(self.speed_edges)] * bool(self.yaw_edges)
        if fold:
            settled = np.array(x, dtype=np.float64)
            settled[:, fold] = 0.0
            c = np.where(self.grid.cells(settled) == self.goal_cell, self.goal_cell, c)
        return c

    def cells(self, F) -> np.ndarray:
        return self.state_cells(self.state(F))

    @property
    def goal_cell(self) -> int:
        return int(self.grid.cells(np.zeros((1, len(self.grid.edges))))[0])

    def is_goal(self, F) -> np.ndarray:
        return self.cells(F) == self.goal_cell

    def reward(self, F, F2) -> np.ndarray:
        """||p_r - p_o|| - ||p_r' - p_o'|| plus ``task_reward`` on entering the goal."""
        d0 = np.linalg.norm(self.offset(F), axis=1)
        d1 = np.linalg.norm(self.offset(F2), axis=1)
        return d0 - d1 + self.task_reward * self.is_goal(F2)


@dataclass(frozen=True)
class LiftDiscretizer:
    """M_l: cells over (z_o - z_table, z_r - z_o, w, gripper command).

    Object-height edges include 0.04 so robosuite's success (cube centre > table +
    0.04) is a union of cells; the relative-height edges include +-1 cm so that every
    ``reached`` state (|d_z| < 1 cm) lands in one relative-height bin; width and
    command edges separate open / closing / holding (measured widths: open 0.080,
    holding the cube ~0.047, closed empty ~0).  Actions: {up, hold, down} x {open,
    close} with x, y held at the lift-start position by a servo (``xy_hold_gain``; 0 for
    commanding 0).  ``task_reward`` is added on success.
    """

    edges_zo: tuple[float, ...] = (0.012, 0.026, 0.032, 0.04, 0.06, 0.10)
    edges_dz: tuple[float, ...] = (-0.02, -0.01, 0.01, 0.02, 0.04, 0.08)
    edges_w: tuple[float, ...] = (0.03, 0.044, 0.055, 0.07)
    edges_cmd: tuple[float, ...] = (-0.75, -0.25, 0.25, 0.75)
    z_moves: tuple[float, ...] = (1.0, 0.0, -1.0)
    grip_moves: tuple[float, ...] = (-1.0, 1.0)
    task_reward: float = 10.0
    use_grip_cmd: bool = True
    xy_hold_gain: float = 2.0
    """0: x, y commanded 0 (robosuite's OSC then re-targets the current position each
    step, and the hand was measured to drift up to 3.2 cm in 15 lift steps); > 0: x, y
    servo to the hand position at the start of the lift phase, command =
    clip(gain * (xy_hold - xy) / 0.05, -1, 1) (drift measured <= 3 mm with gain 2)."""
    xy_speed_edges: tuple[float, ...] = ()
    """Optional last axis: the hand's xy speed (m/s) bins.  Can: a hand that arrives from
    reach still moving closes its fingers off the can (lift phases of round 6's 5 runs
    starting below 0.06 m/s aborted 5-6% of the time, above it 10-22%); with the axis the
    model values the two starts apart (docs/robosuite_study.md, fix 17)."""
    finger_rate_edges: tuple[float, ...] = ()
    """Optional last axis: the fingers' width rate (m/s, < 0 closing; column ``W_RATE`` of the
    task features).  () : none.  On round 33's Can samples the next cell given (cell, action)
    depends on the fingers' motion over the last step, with the exact command too, and from the
    can at rest with the command closed ``up1/close`` raised it 0.83 of the time with the fingers
    still and 0.50 while they closed (docs/robosuite_study.md, round 34)."""
    xy_offset_edges: tuple[float, ...] = ()
    """Optional last axis: the hand-object xy distance (m).  () : none.  The lift holds x, y at
    its start, so a can pushed or tipped by the fingers slides off the hand unseen until the
    3 cm abort (``LiftPhase.xy_abort``): in round 39's Can samples (seeds 33-34, both arms) 51
    of the 54 lifts that aborted had a step 1.5-3 cm off first, and 51 of the 239 lifts with
    such a step aborted, against 3 of the other 1,412 (docs, round 41)."""
    close_in_place: float | None = None
    """A close action's z move is sent as 0 while the gripper's accumulated command is below
    this (an edge of ``edges_cmd``, so the rule is a function of the cell and the action): the
    fingers close in place before the hand moves.  None: off.  Can, scripted from rest at the
    grasp point (docs, round 22): ``up1/close`` from the open grip raised the can in 0 of 80,
    with the rule at -0.25 in 79 (``TaskSpec.lift_close``)."""
    close_hold_gain: float = 0.0
    """> 0 (with ``close_in_place``): instead of 0, the close's z is servoed to the hand's height
    where the current run of in-place closes began, clip(gain * (z_at - z) / 0.05, -1, 1), as
    ``xy_hold_gain`` holds x, y: a hand arriving fast rose 1-2.5 cm while z 0 was sent (docs,
    round 22; Can's default since round 23, ``TaskSpec.lift_close_hold``)."""

    def __post_init__(self):
        if self.close_in_place is not None and not (self.use_grip_cmd and self.close_in_place in self.edges_cmd):
            raise ConfigurationError(f"close_in_place {self.close_in_place!r} must be one of the command edges "
                                     f"{self.edges_cmd} (with use_grip_cmd), so that the rule is a function of the cell")
        if list(self.finger_rate_edges) != sorted(set(self.finger_rate_edges)):
            raise ConfigurationError(f"finger_rate_edges must be increasing edges (m/s), got {self.finger_rate_edges!r}")
        if list(self.xy_offset_edges) != sorted(set(self.xy_offset_edges)) or any(e <= 0 for e in self.xy_offset_edges):
            raise ConfigurationError(f"xy_offset_edges must be increasing positive edges (m), got {self.xy_offset_edges!r}")
        if not 0.0 <= self.close_hold_gain <= 10.0 or (self.close_hold_gain > 0 and self.close_in_place is None):
            raise ConfigurationError(f"close_hold_gain {self.close_hold_gain!r} must lie in [0, 10] and, above 0, "
                                     "needs close_in_place (it servoes the in-place close's height)")

    @property
    def grid(self) -> Grid:
        e = [self.edges_zo, self.edges_dz, self.edges_w]
        names = ["zo", "zr-zo", "w"]
        if self.use_grip_cmd:
            e.append(self.edges_cmd)
            names.append("cmd")
        if self.xy_speed_edges:
            e.append(self.xy_speed_edges)
            names.append("xy speed")
        if self.finger_rate_edges:
            e.append(self.finger_rate_edges)
            names.append("finger rate")
        if self.xy_offset_edges:
            e.append(self.xy_offset_edges)
            names.append("xy offset")
        return Grid(tuple(e), tuple(names))

    @property
    def n_cells(self) -> int:
        return self.grid.n_cells

    @property
    def n_actions(self) -> int:
        return len(self.z_moves) * len(self.grip_moves)

    def _split(self, a: int) -> tuple[float, float]:
        return self.z_moves[a // len(self.grip_moves)], self.grip_moves[a % len(self.grip_moves)]

    def action_name(self, a: int) -> str:
        z, g = self._split(int(a))
        return f"{'up' if z > 0 else 'down' if z < 0 else 'hold'}{abs(z):g}/{'close' if g > 0 else 'open'}"

    def closing_in_place(self, a: int, F=None) -> bool:
        """Whether action a at features F is a close sent in place (``close_in_place``): a close
        while the gripper's accumulated command is below that edge."""
        if self.close_in_place is None or self._split(int(a))[1] <= 0:
            return False
        if F is None:
            raise ConfigurationError("close_in_place needs the current features F to command a close")
        return bool(np.asarray(F, dtype=np.float64)[CMD] < self.close_in_place)

    def command(self, a: int, F=None, hold_xy=None, close_z=None) -> np.ndarray:
        """The robosuite action: z move and gripper of action a (for a close while the grip is
        open, ``close_in_place``: z 0, or with ``close_hold_gain`` servoed to ``close_z``); x, y
        held (see ``xy_hold_gain``; needs the current features F and the hold point)."""
        z, g = self._split(int(a))
        cmd = np.array([0.0, 0.0, z, g])
        if self.closing_in_place(a, F):
            cmd[2] = 0.0
            if self.close_hold_gain > 0 and close_z is not None:
                cmd[2] = np.clip(self.close_hold_gain * (close_z - np.asarray(F, dtype=np.float64)[2]) / 0.05, -1.0, 1.0)
        if self.xy_hold_gain > 0 and F is not None and hold_xy is not None:
            err = np.asarray(hold_xy, dtype=np.float64)[:2] - np.asarray(F, dtype=np.float64)[:2]
            cmd[:2] = np.clip(self.xy_hold_gain * err / 0.05, -1.0, 1.0)
        return cmd

    def features(self, F) -> np.ndarray:
        F = np.atleast_2d(F)
        cols = [F[:, 5] - F[:, TABLE], F[:, 2] - F[:, 5], F[:, W]]
        if self.use_grip_cmd:
            cols.append(F[:, CMD])
        if self.xy_speed_edges:
            cols.append(hand_speed(F, 2, "xy_speed_edges"))
        if self.finger_rate_edges:
            cols.append(finger_rate(F))
        if self.xy_offset_edges:
            cols.append(hand_object_xy(F))
        return np.stack(cols, axis=1)

    def cells(self, F) -> np.ndarray:
        return self.grid.cells(self.features(F))

    def reward(self, F, F2, success2=None) -> np.ndarray:
        """(|z_r - z_o| - |z_r' - z_o'|) + (z_r' - z_r), plus ``task_reward`` on success."""
        F, F2 = np.atleast_2d(F), np.atleast_2d(F2)
        r = np.abs(F[:, 2] - F[:, 5]) - np.abs(F2[:, 2] - F2[:, 5]) + (F2[:, 2] - F[:, 2])
        if success2 is None:
            success2 = self.is_success(F2)
        return r + self.task_reward * np.asarray(success2, dtype=np.float64)

    def success_height(self) -> float:
        """Height over the table the object must exceed: robosuite Lift's 0.04."""
        return 0.04

    def is_success(self, F) -> np.ndarray:
        """robosuite Lift's check: cube centre above table + 0.04 (same formula)."""
        F = np.atleast_2d(F)
        return F[:, 5] > F[:, TABLE] + self.success_height()

    def success_cells(self) -> tuple[int, ...]:
        """The cells whose object-height bin lies entirely above ``success_height`` (the
        success test is a union of them when the height is an edge; terminal)."""
        b = self.grid.unravel(np.arange(self.n_cells))
        lo = np.concatenate([[-np.inf], np.asarray(self.edges_zo)])[b[:, 0]]
        return tuple(np.flatnonzero(lo >= self.success_height()).tolist())

    def interface_cell(self, cube_half: float = 0.021, width_open: float = 0.08) -> int:
        """The lift cell of every ``reached`` state: cube resting on the table, hand at the
        cube's height (|d_z| < 1 cm), gripper fully open, command -1 (hand at rest, fingers
        still, over the object's centre)."""
        x = [cube_half, 0.0, width_open] + ([-1.0] if self.use_grip_cmd else [])
        x += [0.0] * (bool(self.xy_speed_edges) + bool(self.finger_rate_edges) + bool(self.xy_offset_edges))
        return int(self.grid.cells(np.asarray([x]))[0])


@dataclass(frozen=True)
class BridgeConfig:
    """All discretization choices of one study (both sub-task MDPs)."""

    reach: ReachDiscretizer = field(default_factory=ReachDiscretizer)
    lift: LiftDiscretizer = field(default_factory=LiftDiscretizer)
