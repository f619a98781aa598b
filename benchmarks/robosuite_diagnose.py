"""Diagnostics of finished ``robosuite_study.py`` runs (docs/robosuite_study.md).

    # the last phase's release offset against success, over the samples of every seed
    python benchmarks/robosuite_diagnose.py release --out DIR --task nut --seeds 5
    # ... and where the failed releases within 15 mm of the axis ended (the object's final dz)
    python benchmarks/robosuite_diagnose.py release --out DIR --task nut --seeds 5 --ends 0.015
    # the final model's evaluation episodes: outcomes, where the phase first opened (and the
    # hand's yaw error to the nut's handle, the object's tilt), the failing ones' last steps of the phase
    /work/venv-robo/bin/python benchmarks/robosuite_diagnose.py trace --out DIR --task can \
        --seed 4 --phase 1 --episodes 10 [--placements 7,2000000] [--last 20] [--upto STEPS]

    # no run: a scripted grasp and release at goal + (r cos t, r sin t, dz), t the golden
    # angle x j on placement [S, B + j]: success by release height and distance from the axis
    /work/venv-robo/bin/python benchmarks/robosuite_diagnose.py drop --task nut \
        --dz=-0.03,-0.01,0,0.02 --radii 0,0.005,0.01 --episodes 12 [--placements 7,2000000] [--open task]
    # no run: a scripted grasp at grasp point + (dx, 0, dz), the hand at rest --rest steps before
    # it closes: how many objects are raised and held, by offset
    /work/venv-robo/bin/python benchmarks/robosuite_diagnose.py grasp --task can \
        --dx=-0.01,-0.005,0,0.005,0.01 --dz 0,0.01 --episodes 10 [--rest 3]
    # ... the lift phase's own actions from there instead (the last repeats; phase options apply)
    /work/venv-robo/bin/python benchmarks/robosuite_diagnose.py grasp --task can \
        --dx=-0.01,0,0.01 --dz 0,0.01 --episodes 8 --actions hold0/close*3,up1/close [--lift-close=-0.25]
    # no run: the hand from 6 cm over the grasp point + (dx, 0) down by --steps of reach's -z*--move,
    # the gripper open: where it comes to rest against reached's z box, what the palm touches
    /work/venv-robo/bin/python benchmarks/robosuite_diagnose.py descend --task can \
        --dx 0,0.004,0.008 --episodes 20 [--move 0.3] [--steps 14] [--placements 7,2000000]

    # the final models' forward-moving check and Theorem 3 report (as a run prints it at its
    # last checkpoint unless --no-report), for runs made with --no-report
    python benchmarks/robosuite_diagnose.py theorem3 --out DIR --task nut --seeds 5
    # the lift phases' starts (hand xy speed, height over the grasp point; or the object's rise
    # over the phase) against losing the object early (the lift's abort within --early steps)
    # and running out the lift's horizon
    python benchmarks/robosuite_diagnose.py lift --out DIR --task can --seeds 5 [--rows speed=0.03,0.06] [--cols dz=0,0.005]

    # where a phase's (cell, action) pairs went in a run's samples (or in the Lift samples it
    # recycles, --source lift): stayed, reached the goal; --xy: by the hand's distance from the axis
    python benchmarks/robosuite_diagnose.py pairs --out DIR --task can --method recycle --seed 1 \
        --phase 0 --pairs 603:-z*1,604:-z*1 [--xy 0,0.004,0.007,0.01,0.02] [--source lift]

    # the authors' Can reach failure in the training samples: the reach phases (the first phase) after a step of which the object
    # lay more than --dist m from its start (in the table's plane for the tasks whose object falls at the reset, all but can);
    # at that step the hand's offset to it and the action sent
    python benchmarks/robosuite_diagnose.py pushed --out DIR --task can --seeds 5 --seed0 35 [--dist 0.01]
    # what each action of a phase covers: the hand's median displacement per step in the runs' samples
    python benchmarks/robosuite_diagnose.py hand --out DIR --task can --seeds 5 --seed0 47 --phase 0 --descend reach,place
    # reach's steps from a hand near the grasp point and outside reached, at rest (below --speed m/s) or moving:
    # how often each stayed in its offset cell, entered reached (why --reach-rest; round 51)
    python benchmarks/robosuite_diagnose.py rest --out DIR --task nut --seeds 5 --seed0 15 --diagonal reach,place
    # where the final models' recorded evaluation episodes spent their steps, by phase, per task, method and outcome
    # (CSV globs, as robosuite_study.py --paired reads them: heldout*.csv every row, a curve.csv its last checkpoint)
    python benchmarks/robosuite_diagnose.py steps --csv "DIR*/*/*/heldout*.csv"
    # Nut: the same episodes by the hand's yaw error to the handle at each placement's reset (the env reset there;
    # --edges: the error's size, rad), success and the failures' outcomes per bin (why --reach-yaw; round 54)
    /work/venv-robo/bin/python benchmarks/robosuite_diagnose.py resetyaw --csv "DIR*/nut/*/heldout*.csv" [--edges 0.3,0.6,0.9,1.2]

    # how the training episodes begun after --after steps ended, explore and exploit apart
    # (success, or the phase they failed in), per seed and pooled
    python benchmarks/robosuite_diagnose.py outcomes --out DIR --task can --method recycle --seeds 15 --after 30000
    # Nut: how those episodes' place phases centred, released and failed (an open that keeps the grip closed is a
    # centring step): how many were centred, how many of those moved between centring and release, their success;
    # the failures that fell, that never opened, and of those the ones that ended 3 cm or more below the goal, off its axis
    # (round 55); --arrivals R: also the place phases by the object's height to the goal when it first came within R (m)
    # of the goal's axis, and how many of them succeeded, pooled over the seeds (round 57)
    python benchmarks/robosuite_diagnose.py place --out DIR --task nut --seeds 5 --seed0 30 --after 15000 \
        --diagonal reach,place --reach-moved 0.01 [--centre-commit on] [--arrivals 0.08]

    # is the lift's cell Markov in the fingers' motion over the last step?  G tests within
    # (cell, action) strata against permutations (--exact-cmd on: the exact command too), and
    # how often the object rose a height bin with the gripper closed, by that motion
    python benchmarks/robosuite_diagnose.py motion --out DIR --task can --seeds 15 [--perms 20] [--exact-cmd on]

    # why the final model acts as it does at a phase's cells: each sampled action's n, stay, the
    # evaluation model's lowered reward and Q, the explorer's Q (phase options and --pessimism-by apply)
    python benchmarks/robosuite_diagnose.py values --out DIR --task can --seed 28 --phase 3 --cells 1513
    # where an action moves the object: the median displacement along its move per step, by the
    # object's absolute position (two of x, y, z), pooled over the seeds' samples of the phase
    python benchmarks/robosuite_diagnose.py moves --out DIR --task can --seeds 5 --seed0 25 --phase 3 \
        --action +y*1 --rows z=0.85,0.9,0.94,0.98,1.05 --cols y=0.15,0.2,0.24,0.27,0.3

``release``, ``theorem3``, ``lift``, ``pairs``, ``outcomes``, ``place``, ``motion``, ``values``, ``moves``, ``pushed`` and ``rest`` read samples
only, ``steps`` the study's CSVs (no simulator); ``trace``, ``drop``,
``grasp`` and ``descend`` run robosuite.
"""

from __future__ import annotations

import argparse
import glob
import sys
from collections import Counter
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import benchmarks._blas  # noqa: E402, F401  (before numpy: the same kernels on every x86 CPU)

# isort: split
import numpy as np  # noqa: E402

from catmdp.errors import ConfigurationError, run_reporting  # noqa: E402
from robosuite_bridge.diagnose import (  # noqa: E402
    LIFT_OUTCOMES,
    MOTIONS,
    cell_values,
    hand_moves,
    lift_starts,
    lift_table,
    motion_dependence,
    motion_rises,
    object_moves,
    object_pushed,
    pair_outcomes,
    place_arrivals,
    place_phases,
    push_sides,
    raised_and_held,
    release_ends,
    release_offsets,
    release_table,
    reset_yaw_table,
    resting_steps,
    scripted_descent,
    scripted_grasp,
    scripted_lift,
    scripted_release,
    trace_failures,
    training_outcomes,
)
from robosuite_bridge.discretize import HAND  # noqa: E402
from robosuite_bridge.study import (  # noqa: E402
    add_phase_options,
    final_placements,
    first_steps,
    greedy_chooser,
    lift_samples_for,
    phase_overrides,
    phase_steps,
    sources_for,
    theorem3_text,
)
from robosuite_bridge.tasks import OBJ, TASKS, LiftPhase, TaskSamples, phases_for  # noqa: E402


def reset_yaw(paths, edges) -> int:
    """``resetyaw``: ``reset_yaw_table`` of the Nut runs' final-model episodes, the env reset at each placement."""
    from robosuite_bridge.tasks import TaskEnv

    placed = final_placements(paths)
    if not placed or any(task != "nut" for task, *_ in placed):
        raise SystemExit(f"resetyaw reads Nut runs' recorded episodes; got the runs {sorted(placed)}")
    env, cache = TaskEnv("nut", 0), {}

    def yaw_of(pl):
        if pl not in cache:
            env.reset(list(pl))
            cache[pl] = env.yaw_error()
        return cache[pl]

    try:
        rows = reset_yaw_table(placed, yaw_of, edges)
    finally:
        env.close()
    print(f"{sum(r['n'] for r in rows)} episodes of {len(placed)} runs on {len(cache)} placements")
    for r in rows:
        fails = ", ".join(f"{k} {v}" for k, v in sorted(r["failures"].items())) or "none"
        print(f"|yaw error| [{r['lo']:g}, {r['hi']:g}) rad: {r['success']} / {r['n']} succeeded"
              f" ({r['success'] / max(r['n'], 1):.3f}); failed: {fails}")
    return 0


def _outcome_text(kind: str, c: dict) -> str:
    n = c["episodes"]
    fails = ", ".join(f"{k} {v}" for k, v in c.items() if k not in ("episodes", "success"))
    return f"{kind} {c['success']} / {n} succeeded ({c['success'] / max(n, 1):.3f}), failed in {fails}"


def _place_text(kind: str, c: dict) -> str:
    unint = c["centred"] - c["interrupted"]
    return (f"{kind} {c['phases']} place phases, {c['success']} succeeded; {c['centred']} centred, {c['interrupted']} "
            f"of them interrupted ({c['success_interrupted']} succeeded), {unint} not ({c['success_uninterrupted']} "
            f"succeeded); {c['released']} released ({c['success_released']} succeeded), {c['dragged']} of them moved "
            f"while still holding ({c['success_dragged']} succeeded); failed: {c['fell']} fell, {c['unopened']} never opened "
            f"({c['unopened_low']} of them ended low, off the axis; {c['unopened_low_beneath']} of those came within 3 cm of the axis "
            f"only below the goal - 3 cm)")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("what", choices=("release", "trace", "drop", "grasp", "descend", "theorem3", "lift", "pairs",
                                     "outcomes", "motion", "values", "moves", "hand", "pushed", "rest", "steps",
                                     "resetyaw", "place"))
    ap.add_argument("--out", help="release, trace, theorem3, lift, pairs, outcomes, motion: a study directory (OUT/<task>/<method>/seed_K/samples.npz)")
    ap.add_argument("--method", default="compositional", choices=("compositional", "reuse", "recycle"),
                    help="the runs read; trace and theorem3 build reuse's and recycle's models with their Lift samples")
    ap.add_argument("--lift-samples", default=None, metavar="PATH",
                    help="reuse, recycle: the Lift samples (default OUT/lift/compositional/seed_K/samples.npz, as the study)")
    ap.add_argument("--task", default="nut", choices=sorted(TASKS))
    add_phase_options(ap)  # the runs' settings, as robosuite_study.py's
    ap.add_argument("--seeds", type=int, default=5, help="release, theorem3, lift, outcomes, motion: seeds seed0 .. seed0 + seeds - 1")
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--seed", type=int, default=0, help="trace: the run whose final model is traced")
    ap.add_argument("--phase", type=int, default=-1, help="trace: the phase index to print (-1: the last)")
    ap.add_argument("--episodes", type=int, default=10)
    ap.add_argument("--placements", default=None, metavar="S,B", help="trace: [S, B + j] (default: the seed's own, S=seed, B=1000000)")
    ap.add_argument("--last", type=int, default=20)
    ap.add_argument("--every", choices=("on", "off"), default="off",
                    help="trace: print the successful episodes' last --last steps too (default: the failures' only)")
    ap.add_argument("--upto", type=int, default=None, metavar="STEPS",
                    help="release, trace, theorem3: the runs' models after their first STEPS training steps "
                         "(a checkpoint's model when STEPS is its step count) instead of their final ones")
    ap.add_argument("--radii", default=None, metavar="R1,R2,...",
                    help="release: interior xy radius edges in m (default 0.003,0.005,0.0075,0.01,0.015,0.02,0.05); "
                         "drop: the release's distances from the goal axis (default 0)")
    ap.add_argument("--dz", default="0", metavar="Z1,Z2,...", help="drop: the release heights above the goal; grasp: the "
                    "hand's height over the grasp point (m; negative first: --dz=-0.01,0)")
    ap.add_argument("--dx", default="0", metavar="X1,X2,...", help="grasp, descend: the hand's x offset from the grasp point (m)")
    ap.add_argument("--move", type=float, default=0.3, help="descend: the magnitude of reach's -z move sent")
    ap.add_argument("--steps", type=int, default=14, help="descend: how many -z moves, from 6 cm over the grasp point")
    ap.add_argument("--rest", type=int, default=0, help="grasp: OSC zero-command steps between arriving and closing")
    ap.add_argument("--actions", default=None, metavar="A*K,B",
                    help="grasp: instead of the scripted close and rise, the lift phase's actions (the last repeats), "
                         "e.g. hold0/close*3,up1/close")
    ap.add_argument("--rows", default="speed=0.03,0.06", metavar="Q=E1,E2,...",
                    help="lift: the table's rows, a quantity of each lift (at its start, speed: the hand's xy speed, m/s; "
                         "dx, dy, dz: the hand's offset to the grasp point, m; over the phase, rise: the object's rise, m) "
                         "and its interior bin edges")
    ap.add_argument("--cols", default="dz=0,0.005", metavar="Q=E1,E2,...", help="lift: the table's columns, as --rows")
    ap.add_argument("--early", type=int, default=6, help="lift: a lift that lost the object within this many steps")
    ap.add_argument("--open", choices=("gripper", "task"), default="gripper",
                    help="drop: release by opening the gripper alone, or by the task's place phase's own open "
                         "(Nut: its release hold and centring)")
    ap.add_argument("--by-height", choices=("on", "off"), default="on", help="release: split each radius bin by dz")
    ap.add_argument("--ends", type=float, default=None, metavar="R",
                    help="release: also count the failed episodes released within R (m) of the goal axis by the "
                         "object's dz to the goal after their last place step")
    ap.add_argument("--after", type=int, default=0, metavar="STEPS",
                    help="outcomes, place: the training episodes begun at or after STEPS training steps")
    ap.add_argument("--exploit-every", type=int, default=2, help="outcomes, place: the runs' --exploit-every")
    ap.add_argument("--arrivals", type=float, default=None, metavar="R",
                    help="place: also the place phases by the object's dz to the goal when first within R (m) of its axis")
    ap.add_argument("--perms", type=int, default=20, help="motion: permutations of the null")
    ap.add_argument("--exact-cmd", choices=("on", "off"), default="off",
                    help="motion: strata by the gripper's exact accumulated command too")
    ap.add_argument("--pairs", default=None, metavar="CELL:ACTION,...",
                    help="pairs: the (cell, action) pairs of --phase, actions by name (603:-z*1,604:-z*1)")
    ap.add_argument("--xy", default=None, metavar="E1,E2,...",
                    help="pairs: also by the hand's xy distance from the object's axis, these bin edges (m)")
    ap.add_argument("--cells", default=None, metavar="C1,C2", help="values: the cells of --phase")
    ap.add_argument("--action", default=None, metavar="NAME", help="moves: an action of --phase by name (+y*1)")
    ap.add_argument("--source", choices=("own", "lift"), default="own",
                    help="pairs: the run's own samples, or the Lift samples it recycles (binned by its cells)")
    ap.add_argument("--dist", type=float, default=0.01, help="pushed: the object's distance from its start (m)")
    ap.add_argument("--speed", type=float, default=0.02, help="rest: a hand slower than this (m/s) is at rest")
    ap.add_argument("--near", type=float, default=0.02, help="rest: the steps from within this (m, each axis) of the grasp point")
    ap.add_argument("--csv", default=None, metavar="GLOB,...", help="steps, resetyaw: comma-separated globs of the study's CSVs")
    ap.add_argument("--edges", default="0.3,0.6,0.9,1.2", metavar="E1,E2,...",
                    help="resetyaw: interior edges of the yaw error's size at the reset (rad)")
    a = ap.parse_args(argv)
    if a.what in ("steps", "resetyaw"):
        paths = [p for g in (a.csv or "").split(",") if g for p in sorted(glob.glob(g))]
        if not paths:
            ap.error(f"{a.what} needs --csv, globs that match the study's CSVs, got {a.csv!r}")
        if a.what == "resetyaw":
            return reset_yaw(paths, tuple(float(x) for x in a.edges.split(",") if x.strip()))
        for r in phase_steps(paths):
            names = TASKS[r["task"]].phases
            print(f"{r['task']}/{r['method']} {r['outcome']}: n={r['n']} median " +
                  " + ".join(f"{n} {v:g}" for n, v in zip(names, r["median"])) +
                  f" (total {r['total'][0]:g}), max " + " + ".join(str(v) for v in r["max"]) + f" (total {r['total'][1]})")
        return 0
    if a.what in ("drop", "grasp", "descend"):
        return {"drop": drop, "grasp": grasp, "descend": descend}[a.what](a)
    if a.out is None:
        ap.error(f"{a.what} needs --out (a study directory)")
    if a.lift_samples is not None and a.method == "compositional" and not (a.what == "pairs" and a.source == "lift"):
        ap.error("--lift-samples builds reuse's and recycle's models (and is read by pairs --source lift); "
                 "with --method compositional it would be ignored")
    spec = replace(TASKS[a.task], **phase_overrides(a))
    phases = phases_for(spec)
    runs = Path(a.out) / a.task / a.method

    def samples(seed):
        path = runs / f"seed_{seed}" / "samples.npz"
        if a.upto is not None:
            return first_steps(path.parent, a.upto)
        if not path.exists():
            raise FileNotFoundError(f"{path}: no finished {a.method} run of {a.task} seed {seed}")
        return TaskSamples.load(path)

    def sources(seed):  # sources_for gives compositional {}; only reuse and recycle read Lift samples
        return sources_for(a.method, a.task, lift_samples_for(a.method, a.lift_samples, a.out, seed), spec)[0]
    if a.what == "release":
        runs_data = [samples(s) for s in range(a.seed0, a.seed0 + a.seeds)]
        parts = [release_offsets(d, phases) for d in runs_data]
        off, ok = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
        print(f"{a.task}: {len(ok)} episodes with an open in the last phase, {int(ok.sum())} successful")
        bins = {}
        if a.radii:
            bins["radii"] = (0.0, *(float(x) for x in a.radii.split(",")), np.inf)
        if a.by_height == "off":
            bins["dz"] = (-np.inf, np.inf)
        for r in release_table(off, ok, **bins):
            print(f"  r [{r['r_lo']:g}, {r['r_hi']:g}) dz [{r['dz_lo']:g}, {r['dz_hi']:g}): "
                  f"n={r['n']:4d} success {r['success']:.2f}")
        if a.ends is not None:
            end = np.concatenate([release_ends(d, phases) for d in runs_data])
            bad = ~ok & (np.hypot(off[:, 0], off[:, 1]) < a.ends)
            edges = (-np.inf, -0.06, -0.03, -0.01, 0.01, np.inf)
            n = np.bincount(np.digitize(end[bad, 2], edges[1:-1]), minlength=len(edges) - 1)
            print(f"{int(bad.sum())} failed episodes released within {a.ends:g} of the axis, by their final dz:")
            for lo, hi, k in zip(edges[:-1], edges[1:], n):
                print(f"  dz [{lo:g}, {hi:g}): {k}")
        return 0
    if a.what == "lift":
        parts = [lift_starts(samples(s), phases, a.early) for s in range(a.seed0, a.seed0 + a.seeds)]
        starts = {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}
        print(f"{a.task}: {len(starts['lost'])} lift phases, {int(starts['lost'].sum())} lost the object "
              f"within {a.early} steps, {int(starts['horizon'].sum())} ran out the lift's horizon")
        bins = [(q, tuple(float(x) for x in e.split(",") if x)) for q, _, e in (b.partition("=") for b in (a.rows, a.cols))]
        for r in lift_table(starts, *bins):
            print("  " + " ".join(f"{q} [{r[q][0]:g}, {r[q][1]:g})" for q, _ in bins) + f": n={r['n']:4d} "
                  + " ".join(f"{o} {r[o]:.3f}" for o in LIFT_OUTCOMES))
        return 0
    i = a.phase % len(phases)  # pairs, values, moves and trace: --phase, its actions by name
    P = phases[i]
    names = {P.action_name(k): k for k in range(P.n_actions)}
    if a.what == "pairs":
        try:
            pairs = [(int(c), names[n]) for c, _, n in (x.partition(":") for x in (a.pairs or "").split(",") if x)]
        except (KeyError, ValueError):
            ap.error(f"--pairs takes CELL:ACTION with {P.name}'s actions {sorted(names)}, got {a.pairs!r}")
        if not pairs:
            ap.error("pairs needs --pairs")
        data = samples(a.seed) if a.source == "own" else lift_samples_for("recycle", a.lift_samples, a.out, a.seed)
        edges = tuple(float(x) for x in a.xy.split(",")) if a.xy else ()
        print(f"{a.task}/{a.method} seed {a.seed}, {a.source} samples, phase {P.name}:")
        for r in pair_outcomes(data, i, P, pairs, edges):
            band = "" if r["lo"] == -np.inf else f"  xy [{1000 * r['lo']:g}, {1000 * r['hi']:g}) mm"
            print(f"  ({r['cell']}, {P.action_name(r['action'])}){band}: n={r['n']:4d} stay {r['stay']:.2f} "
                  f"goal {r['goal']:.2f}")
        return 0
    if a.what == "values":
        try:
            cells = [int(x) for x in (a.cells or "").split(",") if x]
        except ValueError:
            ap.error(f"--cells takes cell indices C1,C2, got {a.cells!r}")
        if not cells or min(cells) < 0 or max(cells) >= P.n_cells:
            ap.error(f"values needs --cells, indices of {P.name}'s {P.n_cells} cells, got {a.cells!r}")
        print(f"{a.task}/{a.method} seed {a.seed}, phase {P.name}, evaluation model {spec.pessimism}:")
        for r in cell_values(phases, samples(a.seed), sources(a.seed), i, cells, 0.95, spec.pessimism):
            print(f"  ({r['cell']}, {P.action_name(r['action'])}): n={r['n']:5d} stay {r['stay']:.2f} R {r['R']:+.3f} "
                  f"Q {r['Q']:+.3f} explorer Q {r['Q_explore']:+.3f}{'  <- chosen' if r['chosen'] else ''}")
        return 0
    if a.what == "hand":
        data = TaskSamples.concat([samples(s) for s in range(a.seed0, a.seed0 + a.seeds)])
        print(f"{a.task}/{a.method} seeds {a.seed0}-{a.seed0 + a.seeds - 1}, phase {P.name}: the hand's median "
              "displacement per step (mm, x y z) by action")
        for r in hand_moves(data, i, P.n_actions):
            print(f"  {P.action_name(r['action']):>9s} n={r['n']:6d} " + " ".join(f"{1000 * v:+6.1f}" for v in r["median"]))
        return 0
    if a.what == "moves":
        if a.action not in names or not np.any(P.moves[names[a.action]][:3]):
            ap.error(f"moves needs --action, one of {P.name}'s moves {sorted(n for n, k in names.items() if np.any(P.moves[k][:3]))}")
        bins = [(q, tuple(float(x) for x in e.split(",") if x)) for q, _, e in (b.partition("=") for b in (a.rows, a.cols))]
        if any(q not in ("x", "y", "z") or len(e) < 2 for q, e in bins):
            ap.error(f"moves needs --rows and --cols AXIS=E1,E2,... with AXIS x, y or z, got {a.rows!r}, {a.cols!r}")
        data = TaskSamples.concat([samples(s) for s in range(a.seed0, a.seed0 + a.seeds)])
        (rq, _), (cq, _) = bins
        print(f"{a.task}/{a.method} seeds {a.seed0}-{a.seed0 + a.seeds - 1}, phase {P.name}, {a.action}: the object's "
              f"median move along it per step, by its {rq} (rows) and {cq}:")
        for r in object_moves(data, i, P.moves[names[a.action]], names[a.action], *bins):
            print(f"  {rq} [{r[rq][0]:g}, {r[rq][1]:g}) {cq} [{r[cq][0]:g}, {r[cq][1]:g}): n={r['n']:5d} "
                  f"median {1000 * r['median']:5.1f} mm")
        return 0
    if a.what == "rest":
        if not (0 < a.speed < 1 and 0 < a.near < 0.1):
            ap.error(f"rest needs --speed in (0, 1) m/s and --near in (0, 0.1) m, got {a.speed!r}, {a.near!r}")
        print(f"{a.task}/{a.method}: reach's steps from within {a.near:g} m of the grasp point, outside reached; "
              f"at rest below {a.speed:g} m/s")
        for seed in range(a.seed0, a.seed0 + a.seeds):
            for r in resting_steps(samples(seed), phases[0], a.speed, a.near):
                print(f"  seed {seed} {r['hand']:>7s}: n={r['n']:5d} stayed in their cell {r['stayed']:.2f}, entered "
                      f"reached {r['entered']:.2f}, median move {r['moved_mm']:.1f} mm")
        return 0
    if a.what == "pushed":
        if not 0 < a.dist < 1:
            ap.error(f"--dist is a distance in (0, 1) m, got {a.dist!r}")
        pooled = [0, 0]
        offs, sent = [], Counter()
        for seed in range(a.seed0, a.seed0 + a.seeds):
            d = samples(seed)
            r = object_pushed(d, 0, a.dist, plane=phases[0].fail_plane)
            pooled[0] += r["phases"]
            pooled[1] += r["pushed"]
            offs.append(d.F[r["rows"]][:, HAND] - d.F[r["rows"]][:, OBJ])
            sent.update(phases[0].action_name(int(k)) for k in d.action[r["rows"]])
            print(f"{a.task}/{a.method} seed {seed}: {r['pushed']} of {r['phases']} {phases[0].name} phases moved the object "
                  f"more than {a.dist:g} m")
        off = np.concatenate(offs)
        print(f"{a.task}/{a.method} seeds {a.seed0}-{a.seed0 + a.seeds - 1}: {pooled[1]} of {pooled[0]} {phases[0].name} phases")
        if len(off):
            q = lambda x: ", ".join(f"{1000 * v:.0f}" for v in np.percentile(x, [25, 50, 75]))  # noqa: E731
            print(f"  at the first such step, the hand's xy distance from the object's axis (quartiles, mm) "
                  f"{q(np.hypot(off[:, 0], off[:, 1]))}, its height over the grasp point {q(off[:, 2])}")
            print("  actions: " + ", ".join(f"{n} {k}" for n, k in sent.most_common(6)))
        if a.task == "nut":  # round 53: where, in the handle's frame (x along the nut's centre -> handle axis)
            xs = [push_sides(samples(seed), a.dist) for seed in range(a.seed0, a.seed0 + a.seeds)]
            x = np.concatenate([r["x"] for r in xs])
            print(f"  in the handle's frame: {np.mean(x < 0):.0%} began on the ring's side (x < 0); their x "
                  f"(10th, 25th, 50th, 75th, 90th percentiles, mm) "
                  + ", ".join(f"{1000 * v:.0f}" for v in np.percentile(x, [10, 25, 50, 75, 90])))
            for side in ("ring", "handle", "far"):
                n = sum(r["sides"][side]["n"] for r in xs)
                k = sum(r["sides"][side]["n"] * r["sides"][side]["pushes"] for r in xs if r["sides"][side]["n"])
                print(f"  reach steps with the hand low and near, {side} side: {n}, of which {k / max(n, 1):.1%} began a push")
        return 0
    if a.what == "outcomes":
        pooled: dict = {}
        for seed in range(a.seed0, a.seed0 + a.seeds):
            res = training_outcomes(samples(seed), phases, a.after, a.exploit_every)
            print(f"{a.task}/{a.method} seed {seed}: " + "; ".join(_outcome_text(k, c) for k, c in res.items()))
            for kind, c in res.items():
                pooled.setdefault(kind, dict.fromkeys(c, 0))
                for key, v in c.items():
                    pooled[kind][key] += v
        print(f"{a.task}/{a.method} seeds {a.seed0}-{a.seed0 + a.seeds - 1}, episodes begun at or after {a.after} "
              f"steps: " + "; ".join(_outcome_text(k, c) for k, c in pooled.items()))
        return 0
    if a.what == "place":
        pooled, rows = {}, []
        for seed in range(a.seed0, a.seed0 + a.seeds):
            data = samples(seed)
            res = place_phases(data, phases, a.after, a.exploit_every)
            if a.arrivals is not None:
                rows.append(place_arrivals(data, phases, a.after, a.exploit_every, a.arrivals))
            print(f"{a.task}/{a.method} seed {seed}: " + "; ".join(_place_text(k, c) for k, c in res.items()))
            for kind, c in res.items():
                pooled[kind] = {key: pooled.get(kind, {}).get(key, 0) + v for key, v in c.items()}
        print(f"{a.task}/{a.method} seeds {a.seed0}-{a.seed0 + a.seeds - 1}, episodes begun at or after {a.after} "
              f"steps: " + "; ".join(_place_text(k, c) for k, c in pooled.items()))
        if rows:
            print(f"the place phases by the object's dz to the goal when first within {a.arrivals:g} m of its axis:")
            for kind in rows[0]:
                for j, r in enumerate(rows[0][kind]):
                    n, k = sum(x[kind][j]["n"] for x in rows), sum(x[kind][j]["success"] for x in rows)
                    print(f"  {kind} dz [{r['lo']:g}, {r['hi']:g}): {k} / {n} succeeded"
                          + (f" ({k / n:.3f})" if n else ""))
        return 0
    if a.what == "motion":
        i = next(k for k, ph in enumerate(phases) if isinstance(ph, LiftPhase))
        runs_data = [samples(s) for s in range(a.seed0, a.seed0 + a.seeds)]
        for r in motion_dependence(runs_data, i, phases[i], a.perms, a.exact_cmd == "on"):
            print(f"{a.task}/{a.method} seeds {a.seed0}-{a.seed0 + a.seeds - 1}, {r['n']} lift samples, next "
                  f"{r['target']}: G {r['G']:.0f}, permuted {r['null_mean']:.0f} +- {r['null_sd']:.0f} (max "
                  f"{r['null_max']:.0f}), excess {r['excess']:.4f} nats")
        for r in motion_rises(runs_data, i, phases[i]):
            print(f"  {r['action']} from object-height bin {r['zo_bin']}, closed: " + ", ".join(
                f"{name} n {n} rose {u:.2f}" for name, n, u in zip(MOTIONS, r["n"], r["rise"])))
        return 0
    if a.what == "theorem3":
        for seed in range(a.seed0, a.seed0 + a.seeds):
            _, (pol, _) = greedy_chooser(phases, samples(seed), sources(seed), 0.95, None, spec.pessimism,
                                         report=True)
            print(f"{a.task} seed {seed}: forward-moving: {pol.forward_moving}")
            print(theorem3_text(pol))
        return 0
    from robosuite_bridge.tasks import TaskEnv

    data = samples(a.seed)
    at = placements(a, (a.seed, 1_000_000))
    env = TaskEnv(a.task, a.seed, spec)
    try:
        rows = trace_failures(env, phases, data, i, a.episodes, at,
                              pessimism=spec.pessimism, last=a.last, sources=sources(a.seed), retry=spec.retry,
                              every=a.every == "on", authors=spec.authors)
    finally:
        env.close()
    for r in rows:
        rel = r["release"]
        at = "" if rel is None else (f"; first open at xy {1000 * np.hypot(*rel['offset'][:2]):.1f} mm, "
                                     f"dz {1000 * rel['offset'][2]:.1f} mm" +
                                     ("" if rel["yaw"] is None else f", yaw error {np.degrees(rel['yaw']):.1f} deg") +
                                     ("" if rel["tilt"] is None else f", tilt {rel['tilt']:.1f} deg"))
        print(f"episode {r['episode']}: {r['reason']} after {r['steps']} steps{at}")
        for line in r["trace"]:
            print("  " + line)
    print(f"{sum(r['success'] for r in rows)}/{len(rows)} successful")
    return 0


def placements(a, default: tuple[int, int]) -> tuple[int, ...]:
    """``--placements S,B`` as integers, else ``default``."""
    return tuple(int(x) for x in a.placements.split(",")) if a.placements else default


def drop(a) -> int:
    """The ``drop`` command: ``scripted_release`` over the grid of --dz x --radii."""
    from robosuite_bridge.tasks import TaskEnv

    at = placements(a, (7, 2_000_000))
    env = TaskEnv(a.task, 0)
    place = phases_for(a.task)[-1] if a.open == "task" else None
    try:
        for dz in (float(x) for x in a.dz.split(",")):
            for r in (float(x) for x in (a.radii or "0").split(",")):
                ok = [scripted_release(env, [at[0], at[1] + j],
                                       np.array([r * np.cos(2.39996 * j), r * np.sin(2.39996 * j), dz]),
                                       place=place)["success"]
                      for j in range(a.episodes)]
                print(f"dz {1000 * dz:+.0f} mm, r {1000 * r:.0f} mm: {sum(ok)}/{len(ok)} placed", flush=True)
    finally:
        env.close()
    return 0


def lift_actions(text: str) -> list[str]:
    """``--actions``: ``hold0/close*3,up1/close`` -> three ``hold0/close`` then ``up1/close``."""
    out = []
    for tok in text.split(","):
        name, _, k = tok.partition("*")
        if k and not k.isdigit():
            raise ConfigurationError(f"--actions {tok!r}: the count after '*' must be a whole number")
        out += [name] * (int(k) if k else 1)
    return out


def grasp(a) -> int:
    """The ``grasp`` command over the grid of --dx x --dz, from grasp point + (dx, 0, dz):
    ``scripted_grasp`` (close in place, rise), or with --actions ``scripted_lift`` (the
    lift phase's own commands, the phase options applied); raised (the lift's goal) and
    held (not its abort) counted."""
    from robosuite_bridge.tasks import TaskEnv

    at = placements(a, (7, 2_000_000))
    env = TaskEnv(a.task, 0)
    lift = phases_for(replace(TASKS[a.task], **phase_overrides(a)))[1]

    def held(j, off):
        if a.actions:
            return scripted_lift(env, [at[0], at[1] + j], lift, lift_actions(a.actions), off, a.rest)
        return raised_and_held(lift, scripted_grasp(env, [at[0], at[1] + j], 0.20, off, a.rest))
    try:
        for dz in (float(x) for x in a.dz.split(",")):
            for dx in (float(x) for x in a.dx.split(",")):
                ok = [held(j, (dx, 0.0, dz)) for j in range(a.episodes)]
                print(f"dx {1000 * dx:+.0f} mm, dz {1000 * dz:+.0f} mm: {sum(ok)}/{len(ok)} raised and held"
                      + (f" ({a.actions})" if a.actions else ""), flush=True)
    finally:
        env.close()
    return 0


def descend(a) -> int:
    """The ``descend`` command: for each --dx, ``scripted_descent`` on --episodes placements;
    where the hand rests (its dz to the grasp point after the last move) against reached's z
    box, and what the palm touches there."""
    from robosuite_bridge.tasks import TaskEnv

    at = placements(a, (7, 2_000_000))
    env = TaskEnv(a.task, 0)
    try:
        for dx in (float(x) for x in a.dx.split(",")):
            runs = [scripted_descent(env, [at[0], at[1] + j], (dx, 0.0), a.steps, a.move) for j in range(a.episodes)]
            dz = np.array([r["dz"][-1] for r in runs])
            last = {k: np.array([r[k][-1] for r in runs]) for k in ("palm", "other", "xy_in")}
            tilted = sum(r["tilt"][-1] > 10.0 for r in runs)
            print(f"dx {1000 * dx:+.0f} mm, -z*{a.move:g} x {a.steps}: {len(runs)} descents, the hand at rest at dz "
                  f"{1000 * dz.min():+.1f} .. {1000 * dz.max():+.1f} mm (median {1000 * np.median(dz):+.1f}); the palm on "
                  f"the {a.task} in {int(last['palm'].sum())}, on something else in {int(last['other'].sum())}; at "
                  f"dz >= 10 mm in {int((dz >= 0.01).sum())}, >= 20 mm in {int((dz >= 0.02).sum())}; out of the 1 cm xy "
                  f"box in {int((~last['xy_in']).sum())}; tilted over 10 deg in {tilted}", flush=True)
            print("  dz (mm): " + " ".join(f"{1000 * z:+.1f}" + ("*" if o else "") for z, o in zip(dz, last["other"]))
                  + "  (*: the palm on something else too)", flush=True)
    finally:
        env.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(run_reporting(main, Path(__file__).name))
