"""Diagnostics of finished study runs (docs/robosuite_study.md, "Where the discretization
falls short"): where the last phase released the object against the episode's success,
and traces of the final model's failing evaluation episodes.  Read-only on the runs.  And
one without a run: a scripted grasp and release at a chosen offset from the goal (where a
release can succeed at all)."""

from __future__ import annotations

from collections import Counter
from dataclasses import replace

import numpy as np

from catmdp.errors import ConfigurationError

from .discretize import CMD, HAND, W, hand_object_xy, hand_speed
from .samples import NO_PESSIMISM, Pessimism
from .study import greedy_chooser, is_exploit
from .tasks import (
    GOAL,
    NUT_PEG_XY,
    OBJ,
    LiftPhase,
    PhaseExplorer,
    PlaceDiscretizer,
    TaskSamples,
    handle_axis,
    in_frame,
    object_moved,
    phase_data,
    phase_estimate,
    run_task_episode,
    send_command,
)

__all__ = ["cell_values", "finger_motion", "hand_moves", "lift_starts", "lift_table", "motion_dependence", "motion_rises", "object_moves", "object_pushed", "pair_outcomes", "palm_contacts", "raised_and_held", "release_ends", "release_offsets", "release_table", "scripted_descent",
           "scripted_grasp", "scripted_lift", "scripted_release", "trace_failures", "training_outcomes"]


def pair_outcomes(data: TaskSamples, i: int, P, pairs, xy_edges=()) -> list[dict]:
    """Where phase ``i``'s samples of each ``(cell, action)`` pair went (cells and actions of
    ``P``, phase i of the task; ``data`` may be another task's samples, binned as recycle bins
    them): ``n``, the fraction that stayed in the cell and the fraction that ended in a goal
    cell; with ``xy_edges`` (m), the same per bin [e_k, e_k+1) of the hand's xy distance from
    the object's axis at the sample, one row each (``lo``, ``hi``; the whole pair: -inf, inf)."""
    m = data.phase == i
    F, c, c2, act = data.F[m], P.cells(data.F[m]), P.cells(data.F2[m]), data.action[m]
    goal = np.isin(c2, list(P.terminal_cells()))
    r = np.hypot(*(F[:, HAND] - F[:, OBJ])[:, :2].T)
    bands = [(-np.inf, np.inf)] + list(zip(xy_edges[:-1], xy_edges[1:]))
    rows = []
    for cell, a in pairs:
        k = (c == cell) & (act == a)
        for lo, hi in bands:
            b = k & (r >= lo) & (r < hi)
            n = int(b.sum())
            rows.append({"cell": int(cell), "action": int(a), "lo": lo, "hi": hi, "n": n,
                         "stay": float(np.mean(c2[b] == cell)) if n else float("nan"),
                         "goal": float(np.mean(goal[b])) if n else float("nan")})
    return rows


def _stayed(est) -> np.ndarray:
    """Per pair of an estimate without pseudo-samples, the fraction of its samples that stayed in its cell."""
    return np.asarray(est.counts[np.arange(len(est.pairs)), est.pairs[:, 0]]).ravel() / np.maximum(est.n, 1)


def cell_values(phases, data: TaskSamples, sources, i: int, cells, gamma: float = 0.95,
                pessimism: Pessimism = NO_PESSIMISM) -> list[dict]:
    """Why the evaluated policy (``study.greedy_chooser``'s) acts as it does at phase ``i``'s
    ``cells``: per (cell, action) pair sampled there, ``n`` (own and ``sources``' samples, as
    the model), the fraction that stayed in the cell, the evaluation model's mean reward ``R``
    (lowered by ``pessimism``) and ``Q`` = R + gamma T V (V the composite optimum's values on
    phase i), the explorer's ``Q_explore`` (``PhaseExplorer``, no pessimism), and whether the
    policy ``chosen`` it."""
    P = phases[i]
    sources = sources or {}
    d = phase_data(data, sources.get(i), i, P)
    est, plain = (phase_estimate(d, i, P, pessimism=p) for p in (pessimism, NO_PESSIMISM))
    ex = PhaseExplorer(data, phases, gamma, 0.0, sources=sources)
    _, (pol, _) = greedy_chooser(phases, data, sources, gamma, ex, pessimism)
    k = np.asarray(est.counts.sum(axis=1)).ravel()
    Q = est.R_float + gamma * (est.counts @ np.asarray(pol.values[i], float)) / np.maximum(k, 1)
    stay = _stayed(plain)
    rows = []
    for cell in cells:
        for j in np.flatnonzero(est.pairs[:, 0] == cell):
            a = int(est.pairs[j, 1])
            rows.append({"cell": int(cell), "action": a, "n": int(est.n[j]), "stay": float(stay[j]),
                         "R": float(est.R_float[j]), "Q": float(Q[j]), "Q_explore": float(ex.q[i][cell, a]),
                         "chosen": bool(pol.tables[i][cell] == a)})
    return rows


def object_moves(data: TaskSamples, i: int, move: np.ndarray, action: int, rows, cols, min_n: int = 5) -> list[dict]:
    """Phase ``i``'s samples of ``action`` (its hand displacement ``move``): the median object
    displacement along the move per step (m), by bins of the object's absolute position, ``rows``
    and ``cols`` each ``(axis, edges)`` with axis one of x, y, z (cells with ``min_n`` samples)."""
    m = (data.phase == i) & (data.action == action)
    o, o2 = data.F[m][:, OBJ], data.F2[m][:, OBJ]
    along = (o2 - o) @ (np.asarray(move[:3], float) / np.linalg.norm(move[:3]))
    (ra, re), (ca, ce) = rows, cols
    r, c = (np.digitize(o[:, "xyz".index(ax)], e) for ax, e in ((ra, re), (ca, ce)))
    out = []
    for bi in range(1, len(re)):
        for bj in range(1, len(ce)):
            k = (r == bi) & (c == bj)
            if k.sum() >= min_n:
                out.append({ra: (re[bi - 1], re[bi]), ca: (ce[bj - 1], ce[bj]), "n": int(k.sum()),
                            "median": float(np.median(along[k]))})
    return out


def hand_moves(data: TaskSamples, i: int, n_actions: int, min_n: int = 20) -> list[dict]:
    """Phase ``i``'s samples per action (those with ``min_n`` samples): ``{"action", "n", "median"}``,
    the median of the hand's displacement per step (m, x y z), what a move covers in the simulator
    (a descending move against its two one-axis parts: docs, round 49)."""
    m = data.phase == i
    a, d = data.action[m], data.F2[m][:, HAND] - data.F[m][:, HAND]
    n = np.bincount(a, minlength=n_actions)
    return [{"action": k, "n": int(n[k]), "median": np.median(d[a == k], axis=0)}
            for k in np.flatnonzero(n >= min_n)]


def episode_starts(data: TaskSamples, what: str) -> np.ndarray:
    """The index of each episode's first sample (the training steps before it) in a run's samples, which must be
    in episode order (a run's ``samples.npz``; ``what`` names the caller in the error)."""
    ep = data.episode
    if len(ep) and np.any(np.diff(ep) < 0):
        raise ConfigurationError(f"{what} needs the samples in episode order (a run's samples.npz)")
    return np.flatnonzero(np.diff(ep, prepend=ep[:1] - 1))


def training_outcomes(data: TaskSamples, phases, after: int = 0, exploit_every: int = 2) -> dict:
    """How a run's training episodes begun at or after ``after`` training steps ended, for its
    explore and its exploit episodes (``study.is_exploit``; the exploit ones run the policy the
    checkpoints evaluate, on the training placements): ``{"explore": counts, "exploit": counts}``,
    counts ``{"episodes", "success", <phase name>: the failures that ended in that phase}``.
    Hundreds of episodes per run where a checkpoint has 10: a finer yardstick of a change to one
    phase, though not the issue's (their models change along the way)."""
    ep, first = data.episode, episode_starts(data, "training outcomes")
    length = np.diff(np.append(first, len(ep)))
    last, begun = first + length - 1, np.cumsum(length) - length  # begun: training steps before each episode
    keep = begun >= after
    k, end_phase, won = ep[first][keep], data.phase[last][keep], data.success[last][keep]
    exploit = is_exploit(k, exploit_every)
    out = {}
    for kind, m in (("explore", ~exploit), ("exploit", exploit)):
        failed = np.bincount(end_phase[m & ~won], minlength=len(phases))
        out[kind] = {"episodes": int(m.sum()), "success": int((m & won).sum()),
                     **{ph.name: int(n) for ph, n in zip(phases, failed)}}
    return out


def object_pushed(data: TaskSamples, i: int = 0, dist: float = 0.01, plane: bool = False) -> dict:
    """The authors' Can reach failure (``tasks.AUTHORS_EPISODE``; docs, round 46) in a run's training
    samples: of the episodes that ran phase ``i``, those with a step of it after which the object lay
    more than ``dist`` m from its position at the episode's first step (in the table's plane with
    ``plane``, ``tasks.pushed``).  ``{"phases", "pushed", "rows"}``, rows: each pushed episode's first
    such sample (its index in ``data``)."""
    ep = data.episode
    episode_starts(data, "object_pushed")
    inside = data.phase == i
    far = inside & (object_moved(data, plane)[1] > dist)
    rows = np.flatnonzero(far)
    _, once = np.unique(ep[rows], return_index=True)
    return {"phases": int(len(np.unique(ep[inside]))), "pushed": int(len(once)), "rows": rows[once]}


def push_sides(data: TaskSamples, dist: float = 0.01, low: float = 0.03, near: float = 0.10) -> dict:
    """Round 53 (``TaskSpec.reach_frame``): Nut's reach pushes in the handle's frame (``tasks.in_frame``, x along
    the nut's centre -> handle axis, the ring at x < 0).  ``x``: the hand's frame x (m) at each pushed episode's
    first push step (``object_pushed``, in the plane); ``sides``: of the reach steps before any push with the hand
    under ``low`` m above the grasp point and within ``near`` m of it in the plane, per side of the handle (x below
    -1 cm, within 1 cm, above), how many and the fraction that began a push."""
    x = np.full(len(data), np.nan)
    r0 = data.phase == 0
    x[r0] = in_frame(data.F[r0], handle_axis(data.F[r0], NUT_PEG_XY))[:, 0] - data.F[r0, OBJ.start]
    r = object_pushed(data, 0, dist, plane=True)
    before, after = object_moved(data, True)
    off = data.F[:, HAND] - data.F[:, OBJ]
    m = r0 & (before <= dist) & (off[:, 2] < low) & (np.hypot(off[:, 0], off[:, 1]) < near)
    sides = {}
    for name, side in (("ring", x < -0.01), ("handle", np.abs(x) <= 0.01), ("far", x > 0.01)):
        n = int((m & side).sum())
        sides[name] = {"n": n, "pushes": float((after[m & side] > dist).mean()) if n else float("nan")}
    return {"x": x[r["rows"]], "sides": sides}


def resting_steps(data: TaskSamples, reach, speed: float = 0.02, near: float = 0.02) -> list[dict]:
    """Round 51 (``TaskSpec.reach_rest``): the reach steps (phase 0, ``reach`` its ``ReachPhase``) from a hand
    within ``near`` m of the grasp point in each axis and outside reached, split by the hand's speed before
    the step (below ``speed`` m/s: at rest).  Per split: n, the fraction that stayed in their offset cell
    (the speed axis aside) and the fraction that entered reached."""
    d = data.select(data.phase == 0)
    off, off2 = reach.d.offset(d.F), reach.d.offset(d.F2)
    box = replace(reach.d, speed_edges=())
    inside = (np.abs(off).max(axis=1) < near) & ~reach.goal(d.F)
    slow = hand_speed(d.F, 3, "resting_steps") < speed
    stayed = box.cells(d.F) == box.cells(d.F2)
    entered = reach.goal(d.F2)
    out = []
    for name, m in (("at rest", inside & slow), ("moving", inside & ~slow)):
        n = int(m.sum())
        out.append({"hand": name, "n": n, "stayed": float(stayed[m].mean()) if n else float("nan"),
                    "entered": float(entered[m].mean()) if n else float("nan"),
                    "moved_mm": float(np.median(np.linalg.norm(off2[m] - off[m], axis=1)) * 1000) if n else float("nan")})
    return out


MOTIONS = ("closing", "still", "opening")


def reset_yaw_table(placed: dict, yaw_of, edges=(0.3, 0.6, 0.9, 1.2)) -> list[dict]:
    """Round 54 (``TaskSpec.reach_yaw``): the final models' episodes (``study.final_placements``: per run,
    each placement's outcome) by the hand's yaw error at the placement's reset, ``yaw_of(placement)``
    (rad), binned by its size at ``edges``.  Per bin (``lo``, ``hi``): episodes ``n``, ``success``,
    and the failures by outcome; a ``yaw_of`` that is not a number is an error naming the placement."""
    bins = np.asarray((0.0, *edges, np.inf))
    eps = [(pl, why) for run in placed.values() for pl, why in run.items()]
    y = np.abs(np.array([float(yaw_of(pl)) for pl, _ in eps]))
    if (bad := np.flatnonzero(~np.isfinite(y))).size:
        raise ConfigurationError(f"placement {list(eps[bad[0]][0])}: yaw error {y[bad[0]]!r} at its reset")
    k = np.searchsorted(bins, y, side="right") - 1
    ok = np.array([why == "success" for _, why in eps], bool)
    return [{"lo": float(bins[i]), "hi": float(bins[i + 1]), "n": int((k == i).sum()), "success": int(ok[k == i].sum()),
             "failures": Counter(why for (_, why), j in zip(eps, k) if j == i and why != "success")}
            for i in range(len(bins) - 1)]


def finger_motion(data: TaskSamples, i: int, dead: float = 1e-3) -> tuple[np.ndarray, np.ndarray]:
    """Phase ``i``'s samples that follow one of the same phase and episode (their features
    continuing its next features): their indices and the fingers' motion over that previous
    step, 0 closing / 1 still / 2 opening (the width changed by more than ``dead`` m).  Reads
    only the width, so runs saved before the width-rate column have it too."""
    t = np.flatnonzero((data.phase[1:] == i) & (data.phase[:-1] == i) & (data.episode[1:] == data.episode[:-1])) + 1
    t = t[np.all(np.isclose(data.F[t, :GOAL.stop], data.F2[t - 1, :GOAL.stop]), axis=1)]
    dw = data.F[t, W] - data.F[t - 1, W]
    return t, 1 + (dw > dead).astype(np.int64) - (dw < -dead)


def _motion_samples(runs, i: int):
    """``finger_motion``'s samples of every run, pooled: features, next features, actions, motions."""
    parts = [(d, *finger_motion(d, i)) for d in runs]
    return tuple(np.concatenate(x) for x in zip(*[(d.F[t], d.F2[t], d.action[t], m) for d, t, m in parts]))


def _codes(x: np.ndarray) -> np.ndarray:
    """x's values as dense codes 0 .. n_distinct - 1."""
    return np.unique(x, return_inverse=True)[1].ravel()


def _g_statistic(k: np.ndarray, m: np.ndarray, y: np.ndarray) -> float:
    """The G statistic of m x y summed over strata k (2 sum n log(n N / (n_m n_y)) per stratum);
    k and y dense codes (``_codes``)."""
    nm, ny = int(m.max()) + 1, int(y.max()) + 1
    idx, n = np.unique((k * nm + m) * ny + y, return_counts=True)
    km, yy = np.divmod(idx, ny)
    kk = km // nm
    return float(2 * np.sum(n * np.log(n * np.bincount(k)[kk] / (np.bincount(k * nm + m)[km]
                                                                  * np.bincount(k * ny + y)[kk * ny + yy]))))


def motion_dependence(runs, i: int, P, perms: int = 20, exact_cmd: bool = False, seed: int = 0) -> list[dict]:
    """Is phase ``i``'s cell (``P``, a lift) Markov in the fingers' motion (``finger_motion``)?
    Within each (cell, action) stratum (with ``exact_cmd``, also the gripper's exact accumulated
    command, a multiple of 0.2), the G statistic of motion x next cell, and of motion x each
    axis of the next cell, summed over strata, against its mean, sd and max under ``perms``
    permutations of the motion within strata (a conditional-independence test whose null
    carries the small-count bias).  One row per target: ``excess`` = (G - null mean) / 2n, a
    conditional mutual information in nats."""
    rng = np.random.default_rng(seed)
    F, F2, act, m = _motion_samples(runs, i)
    key = P.cells(F).astype(np.int64) * P.n_actions + act
    if exact_cmd:
        key = key * 11 + np.rint(5 * (F[:, CMD] + 1)).astype(np.int64)
    c2 = P.cells(F2)
    targets = [("cell", c2)] + list(zip(P.grid.names, np.unravel_index(c2, P.grid.shape)))
    order, k = np.argsort(key, kind="stable"), _codes(key)
    rows = []
    for name, y in targets:
        y = _codes(y)
        null = np.empty(perms)
        for j in range(perms):  # m permuted within strata: sorted by (stratum, a random key)
            mp = np.empty_like(m)
            mp[order] = m[np.lexsort((rng.random(len(m)), key))]
            null[j] = _g_statistic(k, mp, y)
        g = _g_statistic(k, m, y)
        rows.append({"target": name, "n": len(m), "G": g, "null_mean": float(null.mean()), "null_sd": float(null.std()),
                     "null_max": float(null.max()), "excess": (g - float(null.mean())) / 2 / len(m)})
    return rows


def motion_rises(runs, i: int, P, min_n: int = 30) -> list[dict]:
    """Phase ``i``'s (a lift's) samples with the gripper commanded closed (command >= 0.25): per
    action and object-height bin, the fraction whose object rose a height bin, by the fingers'
    motion over the previous step (rows where at least two motions have ``min_n`` samples)."""
    F, F2, act, m = _motion_samples(runs, i)
    zo, zo2 = (np.unravel_index(P.cells(X), P.grid.shape)[0] for X in (F, F2))
    closed = F[:, CMD] >= 0.25
    rows = []
    for a in range(P.n_actions):
        for b in np.unique(zo[closed & (act == a)]):
            k = closed & (act == a) & (zo == b)
            n = np.bincount(m[k], minlength=3)
            if (n >= min_n).sum() >= 2:
                up = np.bincount(m[k], weights=zo2[k] > b, minlength=3)
                rows.append({"action": P.action_name(a), "zo_bin": int(b), "n": n.tolist(),
                             "rise": [float(u / c) if c else float("nan") for u, c in zip(up, n)]})
    return rows


def _released(data: TaskSamples, phases):
    """The place phase, its sample mask, and the first ``open`` sample of each episode that
    commanded one (indices into ``data``, by increasing episode)."""
    P = phases[-1]
    if not isinstance(P, PlaceDiscretizer):
        raise ConfigurationError(f"release offsets need a place phase last, not {P.name}")
    place = data.phase == len(phases) - 1
    m = place & np.isin(data.action, np.flatnonzero(P.still))
    _, first = np.unique(data.episode[m], return_index=True)
    return P, place, np.flatnonzero(m)[first]


def place_phases(data: TaskSamples, phases, after: int = 0, exploit_every: int = 2, low: float = 0.03,
                 off: float = 0.005, near: float = 0.03) -> dict:
    """Round 55 (``PlaceDiscretizer.centre_xy``, ``TaskSpec.centre_commit``): how the place phases of a run's
    training episodes begun at or after ``after`` steps centred, released and failed, explore and exploit
    apart.  An ``open`` sample is a release where the gripper's accumulated command fell (or stayed at -1),
    else a centring step (the grip held closed).  Per kind: ``phases``, ``success``; ``centred``, the phases
    with a centring step, ``interrupted``, the centred ones with a move chosen after their first centring
    step and before their first release (or the phase's end), and the successes of each
    (``success_interrupted``, ``success_uninterrupted``); ``released`` and its successes
    (``success_released``); ``dragged``, the phases with a move chosen after their first release while the
    command was still above 0, the fingers closed on the object (round 56), and its successes
    (``success_dragged``); of the failures, ``fell`` (the
    phase's abort at its last step), ``unopened`` (no ``open`` at all) and ``unopened_low``, those whose
    object ended ``low`` m or more below the goal and ``off`` m or more off its axis, and of these
    ``unopened_low_beneath``, those never within ``near`` m of the axis higher than ``low`` below the goal,
    where a floor held over the peg only would not have stopped the lowering (round 57)."""
    P, m, eps, inv = _place_samples(data, phases, after)
    F, F2 = data.F[m], data.F2[m]
    opened = np.isin(data.action[m], np.flatnonzero(P.still))
    c0, c1 = F[:, CMD], F2[:, CMD]
    release = opened & ((c1 < c0 - 0.05) | ((c0 <= -0.95) & (c1 <= -0.95)))
    centring = opened & ~release
    pos, big = np.arange(len(inv)), len(inv) + 1
    first_c, first_r = np.full(len(eps), big), np.full(len(eps), big)
    np.minimum.at(first_c, inv[centring], pos[centring])
    np.minimum.at(first_r, inv[release], pos[release])
    between = ~opened & (pos > first_c[inv]) & (pos < first_r[inv])
    holding = ~opened & (pos > first_r[inv]) & (c0 > 0)
    count = lambda w: np.bincount(inv, weights=w, minlength=len(eps)) > 0  # noqa: E731
    interrupted, won, any_open, dragged = count(between), count(data.success[m]), count(opened), count(holding)
    centred, released = first_c < big, first_r < big
    last = np.flatnonzero(np.diff(inv, append=len(eps)))  # each phase's last sample
    o2 = P.offset(F2)
    end, above = o2[last], count((np.hypot(o2[:, 0], o2[:, 1]) < near) & (o2[:, 2] > -low))
    fell = np.array([P.abort(f, {}) for f in F2[last]], dtype=bool)
    lowered = (end[:, 2] <= -low) & (np.hypot(end[:, 0], end[:, 1]) >= off)
    exploit = is_exploit(eps, exploit_every)
    out = {}
    for kind, k in (("explore", ~exploit), ("exploit", exploit)):
        lost = k & ~won
        out[kind] = {"phases": int(k.sum()), "success": int((k & won).sum()), "centred": int((k & centred).sum()),
                     "interrupted": int((k & interrupted).sum()), "success_interrupted": int((k & interrupted & won).sum()),
                     "success_uninterrupted": int((k & centred & ~interrupted & won).sum()),
                     "released": int((k & released).sum()), "success_released": int((k & released & won).sum()),
                     "dragged": int((k & dragged).sum()),
                     "success_dragged": int((k & dragged & won).sum()), "fell": int((lost & fell).sum()),
                     "unopened": int((lost & ~any_open & ~fell).sum()),
                     "unopened_low": int((lost & ~any_open & ~fell & lowered).sum()),
                     "unopened_low_beneath": int((lost & ~any_open & ~fell & lowered & ~above).sum())}
    return out


def _place_samples(data: TaskSamples, phases, after: int):
    """The last (place) phase, the mask of its samples in training episodes begun at or after ``after`` steps,
    their episodes and each sample's index among them."""
    P = phases[-1]
    if not isinstance(P, PlaceDiscretizer):
        raise ConfigurationError(f"place phases need a place phase last, not {P.name}")
    ep, first = data.episode, episode_starts(data, "place phases")
    begun = np.repeat(first, np.diff(np.append(first, len(ep))))  # training steps before each sample's episode
    m = (data.phase == len(phases) - 1) & (begun >= after)
    eps, inv = np.unique(ep[m], return_inverse=True)
    return P, m, eps, inv


def place_arrivals(data: TaskSamples, phases, after: int = 0, exploit_every: int = 2, near: float = 0.08,
                   edges=(-0.06, -0.05, -0.04, -0.03, -0.02, -0.01, 0.01)) -> dict:
    """Round 57: the place phases of ``place_phases`` by the object's height below the goal (dz, m) after its
    first step within ``near`` m of the goal's axis, binned by ``edges`` (the outermost bins open): per kind
    (explore, exploit) a row per bin with its phases ``n`` and ``success`` among them; phases never that near
    are left out."""
    P, m, eps, inv = _place_samples(data, phases, after)
    o = P.offset(data.F2[m])
    pos = np.arange(len(inv))
    first = np.full(len(eps), len(inv))
    inside = np.hypot(o[:, 0], o[:, 1]) < near
    np.minimum.at(first, inv[inside], pos[inside])
    reached = first < len(inv)
    dz = o[first[reached], 2]
    won = (np.bincount(inv, weights=data.success[m], minlength=len(eps)) > 0)[reached]
    b, exploit = np.digitize(dz, edges), is_exploit(eps[reached], exploit_every)
    lo, hi = np.r_[-np.inf, edges], np.r_[edges, np.inf]
    return {kind: [{"lo": float(lo[j]), "hi": float(hi[j]), "n": int((k & (b == j)).sum()),
                    "success": int((k & (b == j) & won).sum())} for j in range(len(lo))]
            for kind, k in (("explore", ~exploit), ("exploit", exploit))}


def release_offsets(data: TaskSamples, phases) -> tuple[np.ndarray, np.ndarray]:
    """Per episode whose last (place) phase commanded ``open``: the object - goal offset
    (dx, dy, dz) before its first ``open``, and whether the episode succeeded."""
    P, _, first = _released(data, phases)
    eps, inv = np.unique(data.episode, return_inverse=True)
    won = np.bincount(inv.ravel(), weights=data.success, minlength=len(eps)) > 0
    return P.offset(data.F[first]), won[np.searchsorted(eps, data.episode[first])]


def release_ends(data: TaskSamples, phases) -> np.ndarray:
    """The object - goal offset after the last place step of the episodes of
    ``release_offsets`` (same order): where a released object ended up."""
    P, place, first = _released(data, phases)
    idx = np.flatnonzero(place)[::-1]
    eps, last = np.unique(data.episode[idx], return_index=True)  # the last place sample of each
    return P.offset(data.F2[idx[last][np.searchsorted(eps, data.episode[first])]])


def _binned(x, x_edges, y, y_edges, *hits) -> list[tuple]:
    """The non-empty 2-D bins [x_edges[i], x_edges[i + 1]) x [y_edges[j], y_edges[j + 1]) (full
    edges, outermost included): (i, j, count, fraction of each of ``hits``...), in C order."""
    ny = len(y_edges) - 1
    key = (np.digitize(x, x_edges) - 1) * ny + np.digitize(y, y_edges) - 1
    n = np.bincount(key, minlength=(len(x_edges) - 1) * ny)
    h = [np.bincount(key, weights=np.asarray(f, float), minlength=len(n)) for f in hits]
    return [(int(b // ny), int(b % ny), int(n[b]), *(float(f[b] / n[b]) for f in h)) for b in np.flatnonzero(n)]


def release_table(offsets, success, radii=(0, 0.003, 0.005, 0.0075, 0.01, 0.015, 0.02, 0.05, np.inf),
                  dz=(-np.inf, 0.01, 0.03, np.inf)) -> list[dict]:
    """Success by the release's xy radius ||(dx, dy)|| and height dz (bins [lo, hi)); only
    non-empty bins."""
    off = np.atleast_2d(offsets)
    return [{"r_lo": radii[i], "r_hi": radii[i + 1], "dz_lo": dz[j], "dz_hi": dz[j + 1], "n": n, "success": f}
            for i, j, n, f in _binned(np.hypot(off[:, 0], off[:, 1]), radii, off[:, 2], dz, success)]


def lift_starts(data: TaskSamples, phases, early: int = 6) -> dict:
    """Per episode that entered the lift phase, at the phase's first step: the hand's xy
    ``speed`` and its offset to the grasp point (``dx``, ``dy``, ``dz``); how far the object
    rose over the phase (``rise``: its height after the last step less at the first); and whether the
    phase ended by losing the object (``LiftPhase.lost`` after its last step) within its
    first ``early`` steps (``lost``); whether it ran its whole ``LiftPhase.horizon`` without
    raising the object (``horizon``: ``run_task_episode``'s ``lift_horizon``); ``pushed``: the
    largest hand-object xy distance after any of its steps but the one that lost the object
    (0 for a phase lost at its first step), the warning a pushed can gives (docs, round 41)."""
    k = next((i for i, p in enumerate(phases) if isinstance(p, LiftPhase)), None)
    if k is None:
        raise ConfigurationError(f"lift starts need a lift phase, not {[p.name for p in phases]}")
    idx = np.flatnonzero(data.phase == k)
    _, first, n = np.unique(data.episode[idx], return_index=True, return_counts=True)
    start, end = idx[first], idx[first + n - 1]
    off = data.F[start][:, HAND] - data.F[start][:, OBJ]
    P = phases[k]
    lost = P.lost(data.F2[end])
    dist = hand_object_xy(data.F2[idx])
    dist[(first + n - 1)[lost]] = 0.0  # the step that lost it is the abort, not its warning
    return {"speed": hand_speed(data.F[start], 2, "lift starts"), "dx": off[:, 0], "dy": off[:, 1], "dz": off[:, 2],
            "rise": data.F2[end][:, OBJ][:, 2] - data.F[start][:, OBJ][:, 2],
            "pushed": np.maximum.reduceat(dist, first) if len(first) else np.zeros(0),
            "lost": lost & (n <= early), "horizon": (n >= P.horizon) & ~P.goal(data.F2[end])}


LIFT_OUTCOMES = ("lost", "horizon")


def lift_table(starts: dict, rows=("speed", (0.03, 0.06)), cols=("dz", (0.0, 0.005))) -> list[dict]:
    """``lift_starts`` binned by two of its quantities, ``(name, interior edges)`` each (bins
    [lo, hi)): the count and the fraction of each of ``LIFT_OUTCOMES``, non-empty bins only."""
    (rn, r_edges), (cn, c_edges) = rows, cols
    for name in (rn, cn):
        if name not in starts or name in LIFT_OUTCOMES:
            raise ConfigurationError(f"lift starts are binned by {sorted(set(starts) - set(LIFT_OUTCOMES))}, not {name!r}")
    if rn == cn:
        raise ConfigurationError(f"lift table: rows and columns are both {rn!r}; bin two quantities")
    rb, cb = (-np.inf, *r_edges, np.inf), (-np.inf, *c_edges, np.inf)
    return [{rn: (rb[i], rb[i + 1]), cn: (cb[j], cb[j + 1]), "n": n, **dict(zip(LIFT_OUTCOMES, f))}
            for i, j, n, *f in _binned(starts[rn], rb, starts[cn], cb, *(starts[o] for o in LIFT_OUTCOMES))]


def trace_failures(env, phases, data: TaskSamples, phase: int, n_eps: int, placements, gamma: float = 0.95,
                   pessimism: Pessimism = NO_PESSIMISM, last: int = 20, sources=None, retry=False,
                   every: bool = False, authors=None) -> list[dict]:
    """Run the evaluated policy (``study.evaluate``'s) on ``n_eps`` placements ``[p0, p1 +
    j]``; for each episode the outcome, where ``phase`` first commanded ``open`` (no hand
    motion: ``release``, the object - goal offset, the env's ``yaw_error`` and ``tilt`` if it
    has them, or None), and for the failures the last ``last`` steps of ``phase``: offsets, finger
    width and command, cell, action, that pair's sample count ``n``, the fraction of its
    samples that stayed in the cell, and the model's value.  ``sources``: the per-phase model
    sources of a reuse or recycle run (``study.sources_for``; None: compositional); ``retry``:
    ``run_task_episode``'s (``TaskSpec.retry``), as ``authors`` (``TaskSpec.authors``: the authors' episode, None
    ours); ``every``: the successes' last steps too."""
    P = phases[phase]
    still = P.still if isinstance(P, PlaceDiscretizer) else np.zeros(P.n_actions, bool)
    sources = sources or {}
    est = phase_estimate(phase_data(data, sources.get(phase), phase, P), phase, P)
    stay = _stayed(est)
    index = est.pair_index()
    choose, (pol, _) = greedy_chooser(phases, data, sources, gamma, None, pessimism)
    steps: list[tuple[np.ndarray, np.ndarray, int, int]] = []
    release: dict = {}

    def logged(i, c):
        a = choose(i, c)
        if i == phase:
            F = env.feature_vector()
            off = F[OBJ] - F[GOAL]
            if still[a] and not release:
                release.update(offset=off, yaw=getattr(env, "yaw_error", lambda: None)(),
                               tilt=getattr(env, "tilt", lambda: None)())
            steps.append((off, F, c, a))
        return a

    def line(off, F, c, a, sent):  # the pair sent (``executed``: Can's lift brake), and what was chosen if not it
        k = index.get((c, sent))
        return (f"obj-goal {np.round(off, 3)} hand-obj {np.round(F[HAND] - F[OBJ], 3)} "
                f"w {F[W]:.3f} cmd {F[CMD]:.2f} cell {c} {P.action_name(sent)}"
                f"{'' if sent == a else f' (chose {P.action_name(a)})'} "
                f"n={0 if k is None else est.n[k]} stay={0.0 if k is None else stay[k]:.2f} "
                f"V={pol.values[phase][c]:.2f}")

    out = []
    for j in range(n_eps):
        steps.clear()
        release.clear()
        s, ok, st, why = run_task_episode(env, phases, logged, [placements[0], placements[1] + j], retry=retry,
                                        authors=authors)
        sent = s.action[s.phase == phase]
        out.append({"episode": j, "success": bool(ok), "reason": why, "steps": st, "release": dict(release) or None,
                    "trace": [] if ok and not every else [line(*x, int(e)) for x, e in zip(steps, sent)][max(len(steps) - last, 0):]})
    return out


def _servo(env, target, grip: float, steps: int, tol: float = 0.002) -> np.ndarray:
    """Move the hand to ``target`` (a function of the features; OSC's 5 cm per unit command,
    proportional, clipped) with the gripper command ``grip``, for up to ``steps`` steps or until
    within ``tol`` on every axis; the last features."""
    F = env.feature_vector()
    for _ in range(steps):
        d = target(F) - F[HAND]
        if np.abs(d).max() < tol:
            break
        env.step(np.r_[np.clip(d / 0.05, -1.0, 1.0), grip])
        F = env.feature_vector()
    return F


def _arrive(env, placement, offset, rest: int) -> np.ndarray:
    """``env.reset(placement)``, the hand 6 cm over the grasp point + ``offset``, down onto it,
    then ``rest`` steps of OSC's zero command, the gripper open; the last features."""
    env.reset(placement)
    off = np.asarray(offset, dtype=np.float64)
    _servo(env, lambda F: F[OBJ] + off + (0.0, 0.0, 0.06), -1.0, 25)
    F = _servo(env, lambda F: F[OBJ] + off, -1.0, 15)
    for _ in range(rest):
        env.step(np.array([0.0, 0.0, 0.0, -1.0]))
        F = env.feature_vector()
    return F


def palm_contacts(env) -> tuple[bool, bool]:
    """(the object, anything else): what the gripper's hand geom (``*hand_collision``, the palm)
    touches in the current contacts (``env``: a ``TaskEnv``; the object is its body tree)."""
    m, d = env.env.sim.model, env.env.sim.data
    root = m.body_rootid[env._obj_body()]
    obj = other = False
    for k in range(d.ncon):
        g = (d.contact[k].geom1, d.contact[k].geom2)
        for a, b in (g, g[::-1]):
            if (m.geom_id2name(a) or "").endswith("hand_collision"):
                hit = m.body_rootid[m.geom_bodyid[b]] == root
                obj, other = obj or hit, other or not hit
    return obj, other


def scripted_descent(env, placement, offset=(0.0, 0.0), steps: int = 14, move: float = 0.3) -> dict:
    """No model: the hand 6 cm over the grasp point + (dx, dy), the gripper open, then ``steps``
    of reach's ``-z*move``; per step after it, the hand's offset dz to the grasp point, what the
    palm touches (``palm_contacts``: the object, anything else), the object's tilt (degrees) and
    whether the hand is in reach's 1 cm xy box."""
    off = np.r_[np.asarray(offset, dtype=np.float64), 0.0]
    env.reset(placement)
    _servo(env, lambda F: F[OBJ] + off + (0.0, 0.0, 0.06), -1.0, 25)
    rows = []
    for _ in range(steps):
        env.step(np.array([0.0, 0.0, -move, -1.0]))
        F = env.feature_vector()
        d = F[HAND] - F[OBJ]
        rows.append((d[2], *palm_contacts(env), env.tilt(), bool(np.abs(d[:2]).max() < 0.01)))
    dz, palm, other, tilt, inside = (np.array(c) for c in zip(*rows))
    return {"dz": dz, "palm": palm, "other": other, "tilt": tilt, "xy_in": inside}


def scripted_grasp(env, placement, carry: float = 0.15, offset=(0.0, 0.0, 0.0), rest: int = 0) -> np.ndarray:
    """A scripted grasp, no model: ``_arrive`` at grasp point + ``offset`` (after ``rest``
    zero steps), close (8 steps) and rise ``carry``; returns the features."""
    _arrive(env, placement, offset, rest)
    for _ in range(8):
        env.step(np.array([0.0, 0.0, 0.0, 1.0]))
    top = env.feature_vector()[HAND] + (0.0, 0.0, carry)
    return _servo(env, lambda F: top, 1.0, 15)


def raised_and_held(lift: LiftPhase, F) -> bool:
    """The lift's goal holds at features F and its abort does not (the object is in the hand)."""
    return bool(lift.goal(F)[0] and not lift.lost(F)[0])


def scripted_lift(env, placement, lift: LiftPhase, actions, offset=(0.0, 0.0, 0.0), rest: int = 0) -> bool:
    """No model: ``_arrive`` at grasp point + ``offset``, then the lift phase's own commands
    for ``actions`` (names; the last repeats) until its goal, its abort or its horizon;
    whether the object was raised and held."""
    names = [lift.action_name(a) for a in range(lift.n_actions)]
    unknown = sorted(set(actions) - set(names))
    if not actions or unknown:
        raise ConfigurationError(f"lift actions {unknown or 'none'} given; the lift's are {names}")
    F = _arrive(env, placement, offset, rest)
    ctx: dict = {}
    lift.start(F, ctx)
    for t in range(lift.horizon):
        env.step(lift.command(names.index(actions[min(t, len(actions) - 1)]), F, ctx))
        F = env.feature_vector()
        if lift.goal(F)[0] or lift.lost(F)[0]:
            break
    return raised_and_held(lift, F)


def scripted_release(env, placement, offset, carry: float = 0.15, wait: int = 25,
                     place: PlaceDiscretizer | None = None) -> dict:
    """A scripted grasp and release, no model: ``scripted_grasp``, then the hand carries the
    grasp point to goal + ``offset`` (within 2 mm), then commands ``open`` for up to ``wait`` steps: the gripper alone, or
    with ``place`` that phase's own ``open`` (Nut: its release hold, fix 10, and centring,
    whose steps are added to ``wait``, the yaw held as in training: fix 21).  Returns
    robosuite's success and the object - goal offset before the release (what was reached,
    not asked)."""
    scripted_grasp(env, placement, carry)
    F = _servo(env, lambda F: F[HAND] - (F[OBJ] - F[GOAL] - offset), 1.0, 40)
    at = F[OBJ] - F[GOAL]
    ctx: dict = {}
    if place is None:
        def release(F):
            return np.array([0.0, 0.0, 0.0, -1.0])
        hold_yaw, steps = False, wait
    else:
        place.start(F, ctx)
        opening = int(np.flatnonzero(place.still)[0])

        def release(F):
            return place.command(opening, F, ctx)
        hold_yaw, steps = place.hold_yaw, wait + place.centre_steps
    for _ in range(steps):
        send_command(env, release(env.feature_vector()), hold_yaw)
        if env.success():
            break
    return {"success": bool(env.success()), "offset": at}
