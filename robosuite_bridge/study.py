"""The section-4.2 study: tasks x methods x seeds with a simulator step budget.

Methods (see docs/robosuite_study.md):

- ``compositional``: per-phase exact count models composed along the zig-zag, solved on
  the composite; exploration greedy per phase (optimistic / nominal prior), epsilon 0.1.
- ``baseline``: one monolithic discretized MDP (``tasks.Monolithic``), same bins, same budget.
- ``reuse`` (stack, can): the reach and lift models come from Lift samples (``--lift-samples``),
  only the later phases' samples are used to build models; all simulator steps are still
  counted on the x-axis (``train_steps``), the new-phase steps separately (``sampled_steps``).
- ``recycle`` (can): the reach and lift models are the can's samples plus the block's (Lift's)
  at the pairs the can has not sampled (``tasks.phase_data``, ``refine``): fine-tuned, as the
  paper's recycling, not frozen; with ``--recycle-order on`` (fix 36) the explorer explores
  on the can's own samples and only breaks its ties by those models; with ``--recycle-reach
  off`` (fix 38) only the lift is recycled.

Resumable: every episode is written atomically to ``OUT/<task>/<method>/seed_K/episodes/``
as it ends, every checkpoint to ``curve.csv``; running the same command again continues
from there (``resume``), and a larger ``--steps`` extends a finished run.  ``seed_K/spec.json``
records the ``TaskSpec`` a run was trained with: extending it with other settings is refused,
and a held-out evaluation with others says so (evaluation only).

Rows: ``task, method, seed, train_steps, sampled_steps, episodes, success_rate, eval_episodes,
eval_steps, fallback_steps, outcomes, wall_s``; one CSV for all, one PNG per task.
"""

from __future__ import annotations

import csv
import glob
import io
import json
import sys
import time
from collections import Counter
from dataclasses import MISSING, asdict, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from catmdp.errors import ConfigurationError

from .samples import NO_PESSIMISM, Pessimism, atomic_write_bytes
from .tasks import (
    TASKS,
    Monolithic,
    PhaseExplorer,
    TaskEnv,
    TaskSamples,
    TaskSpec,
    build_task_models,
    episode_budget,
    phases_for,
    run_mono_episode,
    run_task_episode,
    solve_task,
    transition_radii,
)

FIELDS = ("task", "method", "seed", "train_steps", "sampled_steps", "episodes", "success_rate", "eval_episodes",
          "eval_steps", "fallback_steps", "outcomes", "forward_moving", "wall_s", "placements", "episode_outcomes",
          "episode_steps")

ANCHOR_RUNS = {
    "lift": {"compositional": "CompLift-v1", "baseline": "BaselineCompLift-v1"},
    "stack": {"compositional": "CompStack-v1", "baseline": "BaselineCompStack-v1", "reuse": "CompStack-v1-reuse"},
    "nut": {"compositional": "CompNut-v1", "baseline": "BaselineCompNut-v1"},
    "can": {"compositional": "CompPickPlaceCan-v1", "baseline": "BaselineCompPickPlaceCan-v1",
            "recycle": "CompPickPlaceCan-v1-recycle"},
}
AUTHORS_FINAL = 5
"""The authors' final success = their 5-seed mean averaged over their last ``AUTHORS_FINAL``
evaluation checkpoints (2,000 steps apart): it reproduces every final of the issue to two
decimals (Stack 0.91, Nut 0.96, Can 0.98; baselines 0.33, 0.19, 0.46), which their last step
alone does not (0.93, 0.98, 1.00; 0.30, 0.20, 0.44)."""
LEVELS = (0.5, 0.7, 0.9)
"""The mean success levels ``savings`` compares methods at (0.9: the issue's target level)."""
LEGACY_LIFT = "/tmp/robosuite_lift_hold/seed_0/samples"
HELDOUT = (7, 2_000_000)
"""Held-out placements ``[7, 2_000_000 + j]``: disjoint from every seed's evaluation
placements ``[seed, 1_000_000 + j]`` (the tuning placements of docs/robosuite_study.md)."""


def load_lift_samples(path) -> TaskSamples:
    p = Path(path)
    if p.is_dir():
        return TaskSamples.from_lift_store(p)
    return TaskSamples.load(p)


def find_lift(given, out, seed: int) -> Path:
    """The Lift samples reuse and recycle draw on: ``given`` (``--lift-samples``), else
    ``OUT/lift/compositional/seed_K/samples.npz``, else ``LEGACY_LIFT``."""
    cand = [given, Path(out) / "lift" / "compositional" / f"seed_{seed}" / "samples.npz", LEGACY_LIFT]
    src = next((Path(c) for c in cand if c and Path(c).exists()), None)
    if src is None:
        raise ConfigurationError("reuse/recycle need Lift samples: run --tasks lift first (or give --lift-samples)")
    return src


def lift_samples_for(method: str, given, out, seed: int, log=None) -> TaskSamples | None:
    """The Lift samples ``method`` draws on for seed K (``find_lift``); None for compositional
    and baseline, which draw on none.  ``log``: told which file and how many samples."""
    if method in ("compositional", "baseline"):
        return None
    src = find_lift(given, out, seed)
    lift = load_lift_samples(src)
    if log is not None:
        log(f"[{method}/seed {seed}] reusing {len(lift)} Lift samples from {src}")
    return lift


def bin_edges(text: str) -> tuple[float, ...]:
    """An argparse ``type``: comma-separated bin edges (``--reach-speed 0.03,0.1``); argparse
    turns its error into the usage error "invalid bin_edges value: '...'"."""
    try:
        return tuple(float(x) for x in text.split(",") if x.strip())
    except ValueError:
        raise ConfigurationError(f"bin edges must be comma-separated numbers, got {text!r}") from None


def number_or(name: str, word: str, option: str, what: str):
    """An argparse ``type`` called ``name`` (argparse's usage error names it) for ``option``: a number
    (``what``), or ``word``, returned as it is for ``phase_overrides`` to map; anything else an error
    naming the option."""
    def parse(text: str) -> float | str:
        if text.strip().lower() == word:
            return word
        try:
            return float(text)
        except ValueError:
            raise ConfigurationError(f"{option} takes {what} or '{word}', got {text!r}") from None
    parse.__name__ = parse.__qualname__ = name
    return parse


close_edge = number_or("close_edge", "off", "--lift-close", "a command edge")
"""``--lift-close``: ``off`` is no in-place close, and so no height hold (the runs before Can's fix 33)."""
grip_command = number_or("grip_command", "none", "--place-grip", "a gripper command in [0, 1]")
"""``--place-grip``: ``none`` is place closing with +1 (the other tasks' default; every Can run before round 51
but round 50's trained draws)."""


def on_off(text: str) -> bool:
    """An argparse ``type``: ``on`` or ``off`` (``--lift-close-cap``)."""
    t = text.strip().lower()
    if t not in ("on", "off"):
        raise ConfigurationError(f"expected 'on' or 'off', got {text!r}")
    return t == "on"


def phase_values(text: str) -> tuple[tuple[str, float], ...]:
    """An argparse ``type``: ``PHASE=C,...`` as (phase, c) pairs (``--pessimism-by place=0.1``)."""
    try:
        return tuple((p.strip(), float(c)) for p, _, c in (x.partition("=") for x in text.split(",") if x))
    except ValueError:
        raise ConfigurationError(f"expected PHASE=C,... (e.g. place=0.1), got {text!r}") from None


def phase_names(text: str) -> tuple[str, ...]:
    """An argparse ``type``: comma-separated phase names (``--diagonal reach,place``); ``none``: ()."""
    return () if text.strip().lower() == "none" else tuple(x.strip() for x in text.split(",") if x.strip())


PHASE_OPTIONS = (
    ("--raise-height", "raise_height", float, "DZ", "the lift's raised: the grasp point DZ m above the table "
     "column (default: the task's: Lift and Stack 0.04, Nut 0.08, Can 0.20); Lift run with Can's 0.20 gives the "
     "samples Can's reuse needs"),
    ("--reach-speed", "reach_speed", bin_edges, "E1,E2", "reach's hand-speed edges (m/s)"),
    ("--reach-rest", "reach_rest", float, "V", "reach's cells split by the hand's speed at V m/s, reached at any "
     "speed: a hand at rest against the object is told from one arriving (default 0: off)"),
    ("--reach-top", "reach_top", float, "DZ", "the top of reached's z window, m above the grasp point "
     "(default: the task's, Can 0.02 since fix 39, where a hand resting on bin 1's wall stops over the can; the others 0.01)"),
    ("--diagonal", "diagonal", phase_names, "PHASE,PHASE", "the phases (reach, transport, place) whose actions "
     "include the four xy diagonals, one step moving x and y at once (none: no phase; default: the task's)"),
    ("--descend", "descend", phase_names, "PHASE,PHASE", "the phases (reach, transport, place) whose actions "
     "include the descending moves: each xy move (and diagonal) with -z, one step travelling and descending "
     "(none: no phase; default: the task's, none)"),
    ("--reach-moved", "reach_moved", float, "DIST", "reach fails when the object lies DIST m from its reset "
     "position (the authors' Can failure): episodes end there, reach's model has a failure cell (default: Can 0.01 since "
     "round 48, the others 0: off; Can's runs before round 48: 0; Can only: the other tasks' objects fall at the reset)"),
    ("--reach-frame", "reach_frame", str, "world|handle", "reach's offset, cells and moves in the world's axes "
     "or (Nut only) in the handle's frame, x along the nut's centre -> handle axis (default world)"),
    ("--reach-yaw", "reach_yaw", float, "RAD", "Nut: reach's cells split by the hand's yaw error to the handle at "
     "-RAD and +RAD, the servo's turn, in which the hand drifts sideways; reached at any yaw (default 0: off)"),
    ("--transport-y", "transport_y", bin_edges, "E1,E2", "Can: transport's y edges (m, containing 0.03; a leading minus needs --transport-y=-0.3,...)"),
    ("--place-commit", "place_commit", on_off, "on|off", "place's release commits: after its first open every move "
     "keeps the gripper opening (default: Nut on, Can and Stack off)"),
    ("--centre-commit", "centre_commit", on_off, "on|off", "Nut: place's first centring step (an open while the "
     "nut is 2 mm or more off the axis) commits the release: every later choice is executed as open until the "
     "release begins (default off)"),
    ("--centre-height", "centre_height", str, "held|goal", "Nut: the height place's centring steps servo the nut "
     "to: where that open began (held, the default) or the goal's, lifting a nut lowered onto the peg off it"),
    ("--release-commit", "release_commit", on_off, "on|off", "Nut: once place's release began every choice is "
     "executed as open until the fingers are wide, the hand held while the nut slides down the peg (default off)"),
    ("--place-floor", "place_floor", float, "DZ", "Nut: while place holds the nut its moves lower it no lower "
     "than the goal + DZ (m, below 0), keeping it off the peg's top (default 0: off)"),
    ("--place-grip", "place_grip", grip_command, "CMD", "place carries the object at this gripper command "
     "(robosuite's accumulated one, +1 closed) instead of +1, so that open parts the fingers sooner (none: +1; "
     "default: the task's, none)"),
    ("--place-y", "place_y", bin_edges, "E1,E2", "place's y edges (offsets from the goal, m; a leading minus "
     "needs --place-y=-0.3,...; default: its xy edges)"),
    ("--place-z", "place_z", bin_edges, "E1,E2", "place's z edges (offsets from the goal, m; a leading minus "
     "needs --place-z=-0.06,...; default: -0.06,-0.03,-0.01,0.01,0.03,0.08)"),
    ("--pessimism-by", "eval_pessimism_by", phase_values, "PHASE=C", "the evaluation models' c in the phases "
     "named (default: eval_pessimism in every phase)"),
    ("--pessimism-t", "eval_transition_by", phase_values, "PHASE=C", "the evaluation models' T of the phases "
     "named trusted up to an L1 radius C / sqrt(n) (robust value iteration; default: none, T exact)"),
    ("--transport-horizon", "transport_horizon", int, "STEPS", "Can: transport's horizon (default 45 since round 34; the runs before it: 30)"),
    ("--lift-brake", "lift_brake", float, "SPEED", "brake a hand arriving at the lift at or above SPEED m/s xy (0: off)"),
    ("--lift-close", "lift_close", close_edge, "CMD", "the lift's close actions hold z while the gripper's "
     "accumulated command is below CMD (a lift command edge, --lift-close=-0.25: Can's default; off: never)"),
    ("--lift-close-hold", "lift_close_hold", float, "GAIN", "the in-place close's height servoed to where it "
     "began with GAIN (Can's default 2; 0: z 0 sent)"),
    ("--lift-fingers", "lift_fingers", bin_edges, "E1,E2", "the lift's fingers' width-rate edges (m/s, < 0 "
     "closing; a leading minus needs --lift-fingers=-0.01,...): their motion as a lift axis (default none)"),
    ("--lift-offset", "lift_offset", bin_edges, "E1,E2", "the lift's hand-object xy-distance edges (m): a can "
     "pushed off the fingers as a lift axis (default none)"),
    ("--lift-cmd", "lift_cmd", bin_edges, "E1,E2", "the lift's gripper-command edges (a leading minus needs "
     "--lift-cmd=-0.75,...; default -0.75,-0.25,0.25,0.75; with --lift-close its value among them)"),
    ("--lift-hold-grip", "lift_hold_grip", float, "ZO", "the lift's x/open executed and recorded as x/close while "
     "the object is ZO m or more above the table column (an edge of its object-height axis, Can: 0.08 is 2 cm above "
     "rest; default 0: off)"),
    ("--lift-close-cap", "lift_close_cap", on_off, "on|off", "the held height at most the hand's at the "
     "lift's start (fix 34; default off)"),
    ("--recycle-order", "recycle_order", on_off, "on|off", "recycle's explorer on the can's own samples, its "
     "ties broken by the recycled models (fix 36; default off)"),
    ("--recycle-exploit", "recycle_exploit", on_off, "on|off", "recycle's explore episodes run the recycled "
     "phases by the exploit policy, exploring only the can's own phases (fix 37; default off)"),
    ("--recycle-reach", "recycle_reach", on_off, "on|off", "recycle's reach refined with the block's samples "
     "too (default on); off: the lift alone recycled, reach from the can's own samples (fix 38)"),
    ("--recycle-at-rest", "recycle_at_rest", on_off, "on|off", "recycle's block samples re-based to the can at "
     "rest, as reuse's (default off)"),
    ("--retry", "retry", on_off, "on|off", "a phase's horizon or abort sends the episode back to reach within the "
     "sum of the phases' horizons (the paper's reset to M_0; default off; with --heldout on a run trained without "
     "it: at evaluation only)"),
    ("--authors-episode", "authors_episode", on_off, "on|off", "evaluation episodes as the authors' code runs them: "
     "no phase horizon or abort, their time limit (Stack, Nut 75, Can 100 steps), Can's reach failure (the can moved "
     "1 cm); training episodes unchanged (default off; not with --retry on)"),
)
"""The ``TaskSpec`` settings of a run's phases as options: (flag, field, type, metavar, help)."""


def add_phase_options(ap) -> None:
    """``PHASE_OPTIONS`` on an argparse parser: a run made with one must be read with it too."""
    for flag, name, typ, metavar, text in PHASE_OPTIONS:
        ap.add_argument(flag, dest=name, type=typ, default=None, metavar=metavar,
                        help=f"{text}; TaskSpec.{name}: train, evaluate and diagnose a run with the same")


def phase_overrides(a) -> dict:
    """The ``TaskSpec`` fields that ``add_phase_options``'s parsed options ``a`` set
    (``--lift-close off``: ``lift_close`` None and, unless given, ``lift_close_hold`` 0; ``--place-grip
    none``: ``place_grip`` None)."""
    over = {f: getattr(a, f) for _, f, *_ in PHASE_OPTIONS if getattr(a, f) is not None}
    if over.get("lift_close") == "off":
        over["lift_close"] = None
        over.setdefault("lift_close_hold", 0.0)
    if over.get("place_grip") == "none":
        over["place_grip"] = None
    return over


ZIGZAG_ONLY: dict[str, Any] = {"reach_moved": 0.0, "reach_rest": 0.0, "reach_frame": "world", "reach_yaw": 0.0,
                               "diagonal": (), "descend": (), "place_grip": None, "centre_commit": False,
                               "centre_height": "held", "place_floor": 0.0, "release_commit": False}
"""The ``TaskSpec`` fields of the zig-zag's phases that the baseline turns off (``baseline_spec``), with their off values."""


def baseline_spec(task: str, spec: TaskSpec) -> TaskSpec:
    """The baseline's spec: ``spec`` with the zig-zag's own episode and phase settings off, as in
    every baseline run (its one monolithic MDP has no reach of its own to fail, and its actions
    are the phases' along one axis): ``reach_moved``, ``reach_rest`` and ``reach_yaw`` 0, ``reach_frame`` world, ``diagonal`` and ``descend`` (),
    ``place_grip`` None whatever the task's defaults (Can's reach_moved since round 48, its place_grip since
    51, its place diagonals since 59).  Refused where ``spec`` sets those to anything but off or the task's defaults, or ``place_commit``
    other than the task's, or ``authors_episode``."""
    d = TASKS[task]
    if spec.authors_episode or spec.commits != d.commits or \
            any(getattr(spec, f) not in (off, getattr(d, f)) for f, off in ZIGZAG_ONLY.items()):
        raise ConfigurationError("--authors-episode, --reach-moved, --reach-rest, --reach-frame, --reach-yaw, --diagonal, --descend, --place-commit, --centre-commit, --centre-height, --place-floor, --release-commit and "
                                 "--place-grip change the zig-zag's episodes or phases, not the baseline's monolithic MDP")
    return replace(spec, **ZIGZAG_ONLY)


def undefined(task: str, method: str) -> bool:
    """Method x task combinations the study skips: reuse off stack and can, recycle off can."""
    return method == "reuse" and task not in ("stack", "can") or method == "recycle" and task != "can"


def sources_for(method: str, task: str, lift: TaskSamples | None, spec: TaskSpec | None = None) -> tuple[dict, tuple]:
    """(model sources per phase, frozen phases whose own samples are not used).  Recycle
    reads ``spec`` (default ``TASKS[task]``): ``recycle_order``, mode ``"order"`` for
    ``"refine"``; ``recycle_reach`` False, the lift alone recycled."""
    if method in ("compositional", "baseline"):
        return {}, ()
    if lift is None:
        raise ConfigurationError(f"{method} needs Lift samples (--lift-samples)")
    if method == "reuse":
        if task not in ("stack", "can"):
            raise ConfigurationError(f"reuse is defined for stack and can (reach and lift from Lift), not {task!r}")
        lift = at_rest_of(lift, task)
        reaches_raised(task, lift, spec or TASKS[task])
        return {0: lift, 1: lift}, (0, 1)
    if method == "recycle":
        if task != "can":
            raise ConfigurationError(f"recycle is defined for can (the block's reach and lift refined with can samples), not {task!r}")
        spec = spec or TASKS[task]
        mode = "order" if spec.recycle_order else "refine"
        if spec.recycle_at_rest:
            lift = at_rest_of(lift, task)
        return {i: (mode, lift) for i in ((0, 1) if spec.recycle_reach else (1,))}, ()
    raise ConfigurationError(f"unknown method {method!r} (compositional, baseline, reuse, recycle)")


REST_HEIGHT = {"lift": 0.030, "stack": 0.030, "can": 0.060}
"""The grasp point's height above the table column with the object at rest, at every placement
(``TaskEnv`` after a reset: the cube's centre, the can's; a simulator test keeps these)."""


def at_rest_of(lift: TaskSamples, task: str) -> TaskSamples:
    """Lift's samples re-based to ``task``'s object at rest: the table column lowered by
    ``REST_HEIGHT[task] - REST_HEIGHT["lift"]`` (Can: 0.03), so that the cube at rest is the can
    at rest on the lift's object-height axis, the only feature that reads the column.  Without it
    the can at rest lies in the cells where the block's samples hold a cube lifted 3 cm, and
    Can reuse's frozen lift had no sample in the cells its lifts began in (docs, round 40).
    Reuse always; recycle with ``TaskSpec.recycle_at_rest``."""
    dz = REST_HEIGHT[task] - REST_HEIGHT["lift"]
    if dz == 0.0:
        return lift
    F, F2 = lift.F.copy(), lift.F2.copy()
    F[:, 8] -= dz
    F2[:, 8] -= dz
    return replace(lift, F=F, F2=F2)


def reaches_raised(task: str, lift: TaskSamples, spec: TaskSpec) -> None:
    """Reuse's frozen lift is built from ``lift`` alone: it knows a path to ``task``'s
    ``raised`` only if some of its lift samples end there.  Lift's own (raise height 0.04)
    end at 0.04, below Can's 0.20: ``ConfigurationError``, naming the highest rise."""
    ph = phases_for(spec)[1]
    at = lift.phase == 1
    if not at.any() or not ph.goal(lift.F2[at]).any():
        top = float(np.max(lift.F2[at, 5] - lift.F2[at, 8])) if at.any() else float("nan")
        raise ConfigurationError(
            f"reuse on {task}: none of the {int(at.sum())} Lift lift samples reaches {task}'s raised (grasp point "
            f"{spec.raise_height:g} m above the table column; their highest rise {top:.3f} m), so the reused lift "
            f"has no path to it: give Lift samples of a run with --raise-height {spec.raise_height:g}")


SPEC_FILE = "spec.json"
"""A run directory's record of the ``TaskSpec`` it was trained with (since round 41)."""


def spec_record(spec: TaskSpec) -> dict:
    """``spec`` as the JSON object ``SPEC_FILE`` holds (tuples as lists)."""
    return json.loads(json.dumps(asdict(spec)))


def spec_changes(root, spec: TaskSpec) -> dict[str, tuple]:
    """``{field: (recorded, given)}`` for each ``TaskSpec`` field on which ``spec`` differs from
    what run ``root`` recorded in ``SPEC_FILE``; a field the record lacks (added later) counts
    as its default.  ``{}`` when they agree, or for a run made before the record existed."""
    path = Path(root) / SPEC_FILE
    if not path.exists():
        return {}
    old, new = json.loads(path.read_text()), spec_record(spec)
    defaults = spec_record(replace(spec, **{f.name: f.default for f in fields(spec) if f.default is not MISSING}))
    return {k: (old.get(k, defaults.get(k)), v) for k, v in new.items() if old.get(k, defaults.get(k)) != v}


def changes_text(changes: dict[str, tuple]) -> str:
    return ", ".join(f"{k} {a!r} there, {b!r} here" for k, (a, b) in changes.items())


def run(task: str, method: str, seed: int, steps: int, out: Path, eval_every: int, eval_episodes: int,
        gamma: float = 0.95, epsilon: float = 0.1, lift: TaskSamples | None = None, report=True,
        log=print, env=None, exploit_every: int = 2, spec: TaskSpec | None = None) -> list[dict]:
    """Train ``steps`` simulator steps, evaluating every ``eval_every``.  Every
    ``exploit_every``-th training episode runs the greedy policy that is evaluated (the
    composite optimum of the current exact models) instead of the explorer: its samples
    correct the rarely sampled pairs that policy relies on (0: explore only).  ``spec``
    (default ``TASKS[task]``) gives the pessimism and the frontier rule (ablations)."""
    spec = spec or TASKS[task]
    if method == "baseline":
        spec = baseline_spec(task, spec)
    exploit_policy = frontier if spec.frontier else (lambda greedy, value, explore: greedy)
    phases = phases_for(spec)
    sources, frozen = sources_for(method, task, lift, spec)
    settle = tuple(sources) if method == "recycle" and spec.recycle_exploit else ()
    root = Path(out) / task / method / f"seed_{seed}"
    if root.resolve() != Path(out).resolve() / task / method / f"seed_{seed}":
        raise ConfigurationError(f"{root} resolves to {root.resolve()}, a link into another study: training here "
                                 "would extend that run (a table's directory of links is for --summary and "
                                 "--heldout); give the run's own directory as --out, or copy it with cp -rL")
    own_env = env is None
    env = env or TaskEnv(task, seed, spec)
    if changes := spec_changes(root, spec):
        raise ConfigurationError(f"{root} was trained with other settings ({changes_text(changes)}): extending it "
                                 "would mix them; give its options again, or another --out")
    (root / "episodes").mkdir(parents=True, exist_ok=True)
    eps, rows = resume(root)
    if not eps and not (root / SPEC_FILE).exists():
        atomic_write_bytes(root / SPEC_FILE, json.dumps(spec_record(spec), indent=1, sort_keys=True).encode())

    def new_steps(ep):  # the steps whose samples build models (not those of frozen, reused phases)
        return len(ep) if method == "baseline" else int(np.sum(~np.isin(ep.phase, frozen)))
    n = sum(len(e) for e in eps)
    sampled = sum(new_steps(e) for e in eps)
    if eps:
        log(f"[{task}/{method}/seed {seed}] resuming: {len(eps)} episodes, {n} steps, {len(rows)} checkpoints")
    t0 = time.time() - (float(rows[-1]["wall_s"]) if rows else 0.0)
    done = int(rows[-1]["train_steps"]) if rows else 0
    targets = [t for t in list(range(eval_every, steps, eval_every)) + [steps] if t > done]
    mono = Monolithic(phases) if method == "baseline" else None
    ex = None
    horizon = episode_budget(phases)
    try:
        while targets:
            data = TaskSamples.concat(eps)
            if n >= targets[0]:
                while targets and n >= targets[0]:
                    targets.pop(0)
                final = not targets
                r = (evaluate_mono(env, mono, data, seed, eval_episodes, horizon, gamma) if mono is not None else
                     evaluate(env, phases, data, sources, seed, eval_episodes, gamma, report=report and final,
                              log=log, pessimism=spec.pessimism, retry=spec.retry, authors=spec.authors))
                r.update(task=task, method=method, seed=seed, train_steps=n, sampled_steps=sampled,
                         episodes=len(eps), wall_s=round(time.time() - t0, 1))
                rows.append(r)
                log(f"[{task}/{method}/seed {seed}] steps {n} (sampled {sampled}) success {r['success_rate']:.2f} "
                    f"{r['outcomes']} fallback {r['fallback_steps']} wall {r['wall_s']}s")
                _write(root / "curve.csv", rows)
                continue
            k = len(eps)
            rng = np.random.default_rng([seed, k])
            exploit = is_exploit(k, exploit_every)
            if mono is not None:
                est = mono.estimate(data)
                Q = mono.q_explore(est, gamma)
                nA = mono.n_actions

                def explore(s, Q=Q, rng=rng, nA=nA):
                    if s >= len(Q) or rng.random() < epsilon:
                        return int(rng.integers(nA))
                    q = Q[s]
                    return int(rng.choice(np.flatnonzero(q >= q.max() - 1e-12)))
                choose = explore
                if exploit:
                    greedy, _, V = mono_chooser(est, Q, gamma)
                    choose = exploit_policy(greedy, lambda s, V=V: V[s] if s < len(V) else 0.0, explore)
                ep, _, st, _ = run_mono_episode(env, mono, choose, [seed, k], horizon, episode=k)
            else:
                ex = PhaseExplorer(data, phases, gamma, epsilon, sources=sources, warm=ex)
                act = lambda i, c, x=ex, r=rng: x.act(i, c, r)  # noqa: E731
                if exploit or settle:
                    greedy, (pol, _) = greedy_chooser(phases, data, sources, gamma, ex, spec.pessimism)
                    known = exploit_policy(greedy, lambda i, c, p=pol: p.values[i][c], act)
                    act = known if exploit else settled(known, act, settle)
                ep, _, st, _ = run_task_episode(env, phases, act, [seed, k], episode=k, retry=spec.retry)
            ep.save(root / "episodes" / f"ep_{k:06d}.npz")  # atomic: a killed run resumes here
            eps.append(ep)
            n += st
            sampled += new_steps(ep)
        TaskSamples.concat(eps).save(root / "samples.npz")
    finally:
        if own_env:
            env.close()
    return rows


def is_exploit(k, exploit_every: int = 2):
    """Whether training episode ``k`` (an int or an array of them) is an exploit episode of
    ``run``: every ``exploit_every``-th (0: none)."""
    return (exploit_every > 0) & (np.asarray(k) % max(exploit_every, 1) == exploit_every - 1)


def frontier(greedy, value, explore):
    """The exploit episodes' policy: the greedy policy where its (pessimistic) model values
    the state above 0, i.e. knows a path to the task's reward; the explorer elsewhere.
    With the greedy policy alone, exploit episodes on Can (seed 1, 10k-25k steps) reached
    place in 23-26 episodes per 5k steps and dithered there (V < 0: no known path), while
    the explore episodes, spread over all four phases, reached place in 0-5: place was
    never explored (0.0 success up to 30k)."""
    def choose(*state):
        return greedy(*state) if value(*state) > 0 else explore(*state)
    return choose


def settled(known, explore, phases):
    """Fix 37's explore episodes (``TaskSpec.recycle_exploit``): the recycled ``phases`` act
    by ``known``, the exploit episodes' policy, the others by ``explore``."""
    def choose(i, c):
        return known(i, c) if i in phases else explore(i, c)
    return choose


def greedy_chooser(phases, data, sources, gamma, fallback, pessimism: Pessimism = NO_PESSIMISM, report=False):
    """The policy evaluated (and run in exploit episodes): the composite optimum of the exact
    models, pulled back per phase; where a model has no action at a cell, ``fallback``'s
    greedy action (counted; None: a greedy ``PhaseExplorer`` of ``data``, as in evaluation).
    Returns (choose, (policy, fallback counter))."""
    if fallback is None:
        fallback = PhaseExplorer(data, phases, gamma, 0.0, sources=sources)
    models = build_task_models(data, phases, sources, pessimism=pessimism)
    models.check()
    pol = solve_task(models, gamma, report=report, radius=transition_radii(models, pessimism))
    nfb = [0]

    def choose(i, c):
        a = pol.tables[i][c]
        if a < 0:
            nfb[0] += 1
            return fallback.act(i, c, None, 0.0)
        return int(a)
    return choose, (pol, nfb)


def theorem3_text(pol) -> str:
    """A solved ``TaskPolicy``'s Theorem 3 report, indented as a run logs it at its last checkpoint."""
    return "  Theorem 3 report (exact=False):\n    " + str(pol.report).replace("\n", "\n    ")


def evaluate(env, phases, data, sources, seed, n_eps, gamma, report=False, log=print, pessimism: Pessimism = NO_PESSIMISM,
             placements=None, retry=False, authors=None):
    """Success of the greedy policy over ``n_eps`` episodes on placements
    ``[placements[0], placements[1] + j]`` (default ``(seed, 1_000_000)``: the curves' own);
    ``retry``, ``authors``: ``run_task_episode``'s."""
    p0, p1 = placements or (seed, 1_000_000)
    choose, (pol, nfb) = greedy_chooser(phases, data, sources, gamma, None, pessimism, report)
    if report:
        log(f"  forward-moving: {pol.forward_moving}")
        log(theorem3_text(pol))
    def episode(pl):
        s, ok, n, why = run_task_episode(env, phases, choose, pl, retry=retry, authors=authors)
        return ok, n, why, np.bincount(s.phase, minlength=len(phases))
    r = run_episodes(episode, p0, p1, n_eps)
    return r | {"fallback_steps": nfb[0], "forward_moving": pol.forward_moving}


def run_episodes(run, p0: int, p1: int, n_eps: int) -> dict:
    """An evaluation row's episodes: ``run(placement) -> (ok, steps, outcome[, steps per phase])`` on
    placements ``[p0, p1 + j]``, j < ``n_eps``; the counts, and (since round 45) ``placements`` "p0,p1"
    with ``episode_outcomes``, each episode's outcome in placement order, which ``final_placements``
    pairs episode by episode, and (since round 46) ``episode_steps``, each episode's steps in the same
    order, split by phase (``25+9+41``) where ``run`` gives the split."""
    wins, steps, seq, lengths = 0, 0, [], []
    for j in range(n_eps):
        ok, st, why, *split = run([p0, p1 + j])
        wins += ok
        steps += st
        seq.append(why)
        lengths.append("+".join(str(int(k)) for k in split[0]) if split else str(st))
    return {"success_rate": wins / max(n_eps, 1), "eval_episodes": n_eps, "eval_steps": steps,
            "outcomes": ";".join(f"{k}={v}" for k, v in sorted(Counter(seq).items())),
            "placements": f"{p0},{p1}", "episode_outcomes": " ".join(seq), "episode_steps": " ".join(lengths)}


def mono_chooser(est, Q, gamma):
    """The baseline's greedy policy: value iteration on its exact model (``est``, from
    ``Monolithic.estimate``); where it has no action, the exploration Q's argmax (``Q``,
    ``Monolithic.q_explore``; counted).  Returns (choose, fallback counter, the model's
    values)."""
    import catmdp

    M = est.to_mdp()
    res = catmdp.value_iteration(M.to_float(), gamma, tol=1e-8)
    policy = np.asarray(res.policy, np.int64)
    table = np.where(policy >= 0, est.pairs[np.maximum(policy, 0), 1], -1) if len(est.pairs) else policy
    nfb = [0]

    def choose(s):
        if s < len(table) and table[s] >= 0:
            return int(table[s])
        nfb[0] += 1
        return int(np.argmax(Q[s])) if s < len(Q) else 0
    return choose, nfb, np.asarray(res.values, float)


def evaluate_mono(env, mono, data, seed, n_eps, horizon, gamma):
    est = mono.estimate(data)
    choose, nfb, _ = mono_chooser(est, mono.q_explore(est, gamma), gamma)
    r = run_episodes(lambda pl: run_mono_episode(env, mono, choose, pl, horizon, record=False)[1:], seed, 1_000_000, n_eps)
    return r | {"fallback_steps": nfb[0], "forward_moving": ""}


def first_steps(root, upto: int) -> TaskSamples:
    """The samples of a run's whole episodes within its first ``upto`` training steps: the
    model it had after that budget (a checkpoint's model when ``upto`` is its step count)."""
    eps, _ = resume(root)
    ends = np.cumsum([len(e) for e in eps])
    if not len(ends) or ends[-1] < upto:
        raise ConfigurationError(f"{root}: {int(ends[-1]) if len(ends) else 0} training steps, fewer than {upto}")
    return TaskSamples.concat(eps[:int(np.searchsorted(ends, upto, side="right"))])


def heldout(out, task: str, seeds, n_eps: int, gamma: float = 0.95, spec: TaskSpec | None = None,
            log=print, env_for=None, placements=HELDOUT, upto: int | None = None,
            method: str = "compositional", lift_for=None) -> list[dict]:
    """Run the final model of each finished run ``OUT/<task>/<method>/seed_K`` (its
    ``samples.npz``; with ``upto``, its model after ``upto`` training steps, ``first_steps``,
    of a finished or a killed run;
    reuse and recycle with the Lift samples ``lift_for(K)``) on ``n_eps`` placements
    ``[placements[0], placements[1] + j]`` (default ``HELDOUT``); rows also written to
    ``OUT/<task>/<method>/`` under ``heldout_name`` (``heldout.csv`` for the task's own
    settings and final models: a variant never overwrites it)."""
    if method == "baseline":
        raise ConfigurationError("--heldout runs the zig-zag's models (compositional, reuse, recycle), not baseline")
    spec = spec or TASKS[task]
    env_for = env_for or (lambda t, s: TaskEnv(t, s, spec))
    phases = phases_for(spec)
    base = Path(out) / task / method
    rows = []
    for seed in seeds:
        path = base / f"seed_{seed}" / "samples.npz"
        if upto is None and not path.exists():
            raise FileNotFoundError(f"{path}: no finished run of {task} seed {seed}")
        data = TaskSamples.load(path) if upto is None else first_steps(path.parent, upto)  # a killed run's too
        if changes := spec_changes(path.parent, spec):
            log(f"[{task}/{method}/heldout/seed {seed}] evaluation only, with settings other than the run's "
                f"({changes_text(changes)})")
        sources, _ = sources_for(method, task, None if lift_for is None else lift_for(seed), spec)
        env = env_for(task, seed)
        try:
            r = evaluate(env, phases, data, sources, seed, n_eps, gamma, pessimism=spec.pessimism,
                         placements=placements, retry=spec.retry, authors=spec.authors)
        finally:
            env.close()
        r.update(task=task, method=method, seed=seed, train_steps=len(data), sampled_steps=len(data))
        log(f"[{task}/{method}/heldout/seed {seed}] {len(data)} samples: success {r['success_rate']:.2f} {r['outcomes']}")
        rows.append(r)
    _write(base / heldout_name(task, spec, placements, upto), rows)
    return rows


HELDOUT_SUFFIXES = (
    ("raise_height", "raise"), ("eval_pessimism", "p"), ("eval_stay", "stay"), ("eval_stay_phases", "stay"),
    ("reach_speed", "reach"), ("reach_rest", "rest"), ("reach_top", "reachtop"), ("reach_moved", "moved"), ("reach_frame", "frame"), ("reach_yaw", "yaw"),
    ("diagonal", "diag"),
    ("descend", "desc"), ("commits", "commit"), ("centre_commit", "centrecommit"), ("centre_height", "centre"), ("place_floor", "floor"), ("release_commit", "releasecommit"), ("place_grip", "pgrip"), ("lift_brake", "brake"), ("lift_close", "close"),
    ("lift_close_hold", "closehold"), ("lift_close_cap", "closecap"), ("lift_hold_grip", "holdgrip"),
    ("lift_fingers", "fingers"), ("lift_offset", "offset"), ("lift_cmd", "liftcmd"), ("recycle_order", "order"),
    ("recycle_reach", "recyclereach"), ("recycle_at_rest", "atrest"), ("transport_y", "ty"), ("place_y", "py"), ("place_z", "pz"),
    ("eval_pessimism_by", "pby"), ("eval_transition_by", "pt"), ("transport_horizon", "th"), ("retry", "retry"),
    ("authors_episode", "authors"))
"""``heldout_name``'s suffixes, in file-name order: (``TaskSpec`` attribute, prefix), the value
written by ``suffix_value`` (``diagnone``: Can without its place diagonals).  ``eval_stay_phases`` None or ()
is every phase: ``stayall``."""


def suffix_value(v) -> str:
    """A setting as a file name writes it: ``on`` / ``off`` for a bool, ``off`` for None, %g for a
    number, a tuple's items joined by ``-`` and a pair's two by nothing (``(("place", 0.1),)`` ->
    ``place0.1``), ``none`` for (), as the command line writes it (``--diagonal none``)."""
    if v is None or isinstance(v, bool):
        return "on" if v else "off"
    if isinstance(v, (int, float)):
        return f"{v:g}"
    if isinstance(v, tuple):
        return "-".join("".join(map(suffix_value, e)) if isinstance(e, tuple) else suffix_value(e) for e in v) or "none"
    return str(v)


def heldout_name(task: str, spec: TaskSpec, placements=HELDOUT, upto: int | None = None) -> str:
    """``heldout.csv``, with a suffix for each setting that differs from ``TASKS[task]``
    (``HELDOUT_SUFFIXES``), the held-out placements and the final model:
    ``heldout_p3_stay2_at0-1000000_upto25000.csv``."""
    d = TASKS[task]
    parts = [pre + suffix_value(v or ("all",) if f == "eval_stay_phases" else v)
             for f, pre in HELDOUT_SUFFIXES if (v := getattr(spec, f)) != getattr(d, f)]
    parts += ([f"at{placements[0]}-{placements[1]}"] if tuple(placements) != HELDOUT else []) + \
        ([f"upto{upto}"] if upto is not None else [])
    return "heldout" + "".join("_" + p for p in parts) + ".csv"


def resume(root) -> tuple[list[TaskSamples], list[dict]]:
    """What a killed or finished run left in ``root``: its episodes (the contiguous prefix of
    ``episodes/ep_XXXXXX.npz``) and its checkpoint rows (``curve.csv``, those at or below the
    episodes' step count).  Resuming re-runs nothing already sampled or evaluated; a run
    given more ``steps`` extends the old one."""
    root = Path(root)
    eps = []
    for k, p in enumerate(sorted((root / "episodes").glob("ep_*.npz"))):
        if p.name != f"ep_{k:06d}.npz":
            break
        eps.append(TaskSamples.load(p))
    n = sum(len(e) for e in eps)
    rows: list[dict] = []
    if (root / "curve.csv").exists():
        with open(root / "curve.csv", newline="") as fh:
            for line in csv.DictReader(fh):
                r: dict = dict(line)
                for key, typ in (("seed", int), ("train_steps", int), ("sampled_steps", int), ("episodes", int),
                                 ("success_rate", float), ("eval_episodes", int), ("eval_steps", int),
                                 ("fallback_steps", int), ("wall_s", float)):
                    r[key] = typ(r[key])
                if r["train_steps"] <= n:
                    rows.append(r)
    return eps, rows


def _write(path, rows):
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(FIELDS), extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    atomic_write_bytes(Path(path), buf.getvalue().encode())


def _read(path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def collect(out, curves=None) -> list[dict]:
    """Every checkpoint row of OUT's runs (``OUT/<task>/<method>/seed_K/curve.csv``), and
    with ``curves`` (a ``curves.csv``, e.g. docs/img/study_curves.csv) that file's rows of
    the (task, method) pairs OUT has no run of."""
    rows = [r for p in sorted(Path(out).glob("*/*/seed_*/curve.csv")) for r in _read(p)]
    if curves is not None:
        have = {(r["task"], r["method"]) for r in rows}
        rows += [r for r in _read(curves) if (r["task"], r["method"]) not in have]
    return rows


def success_interval(wins: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The exact (Clopper-Pearson) ``level`` interval of a success rate seen as wins of n
    episodes; (0, 1) for no episodes."""
    if n == 0:
        return 0.0, 1.0
    ci = stats.binomtest(wins, n).proportion_ci(level, method="exact")
    return float(ci.low), float(ci.high)


def _anchors(anchors: dict | None) -> dict:
    """``anchors``, or the authors' curves (``catmdp.plot.load_anchor_curves``), or {} without their file."""
    if anchors is not None:
        return anchors
    from catmdp.plot import load_anchor_curves

    try:
        return load_anchor_curves()
    except FileNotFoundError:
        return {}


def authors_final_episodes(task: str, method: str, anchors: dict) -> tuple[int, int] | None:
    """The authors' (successful, all) evaluation episodes of ``task``/``method``'s run pooled
    over their last ``AUTHORS_FINAL`` checkpoints and seeds (Can compositional: 489 / 500);
    None without that run or its episode counts."""
    run = ANCHOR_RUNS.get(task, {}).get(method)
    if run not in anchors or anchors[run][3] is None:
        return None
    wins, n = (int(c) for c in anchors[run][3][-AUTHORS_FINAL:].sum(axis=0))
    return wins, n


def p_below(wins: int, n: int, theirs: tuple[int, int]) -> float:
    """One-sided Fisher exact p that our ``wins`` of ``n`` is a lower success rate than theirs."""
    return float(stats.fisher_exact([[wins, n - wins], [theirs[0], theirs[1] - theirs[0]]], alternative="less").pvalue)


def first_reaching(steps, mean, levels=LEVELS) -> dict:
    """{level: the first of ``steps`` whose ``mean`` success is at least level (None: never)};
    means are averages of rates of 10 or 20 episodes, compared with a 1e-9 tolerance."""
    out = {}
    for level in levels:
        hit = np.flatnonzero(np.asarray(mean) >= level - 1e-9)
        out[level] = int(steps[hit[0]]) if len(hit) else None
    return out


def summary(rows, anchors: dict | None = None) -> list[dict]:
    """Per (task, method): the mean over seeds at each checkpoint ordinal (checkpoint k of
    every seed; steps = the largest of the seeds' step counts there, so "first >= 0.9" is
    never flattered), the first such checkpoint with mean >= 0.9, the last common one's
    mean and std, next to the authors' run (first 5-seed mean >= 0.9; final: the mean over
    their last ``AUTHORS_FINAL`` checkpoints, the issue's numbers, and ``authors_last``, the
    last step's) and the issue's target (one tenth of their steps, final at least theirs).
    The last checkpoint's episodes are also pooled over seeds: ``final_wins`` of
    ``final_episodes`` with an exact (Clopper-Pearson) 95% interval ``final_ci``, against
    the authors' episodes pooled over those last checkpoints and seeds, and ``p_below``: the
    one-sided Fisher exact test's p-value that our success rate is below theirs (small = a
    real shortfall, not evaluation noise).  ``means`` (and ``authors_means``) keep the
    (steps, mean) curve for ``savings``."""
    anchors = _anchors(anchors)
    out = []
    for task, method in sorted({(r["task"], r["method"]) for r in rows}):
        per: dict[int, list[tuple[int, float, int]]] = {}
        for r in rows:
            if r["task"] == task and r["method"] == method:
                if not str(r.get("eval_episodes", "")).strip():
                    raise ConfigurationError(f"curve row {task}/{method} seed {r['seed']} at {r['train_steps']} steps "
                                             "has no eval_episodes (a curves.csv of robosuite_study.py has them)")
                per.setdefault(int(r["seed"]), []).append(
                    (int(r["train_steps"]), float(r["success_rate"]), int(r["eval_episodes"])))
        k = min(len(v) for v in per.values())
        cp = np.array([sorted(v)[:k] for v in per.values()])  # (seed, checkpoint, (steps, success, episodes))
        steps, succ = cp[:, :, 0].max(axis=0).astype(np.int64), cp[:, :, 1]
        mean = succ.mean(axis=0)
        n = int(cp[:, -1, 2].sum())
        wins = int(np.rint(cp[:, -1, 1] @ cp[:, -1, 2]))
        row = {"task": task, "method": method, "seeds": len(per), "steps": int(steps[-1]),
               "curve": " ".join(f"{s}:{m:.2f}" for s, m in zip(steps, mean)),
               "first_0.9": first_reaching(steps, mean, (0.9,))[0.9], "means": (steps, mean),
               "final_mean": float(mean[-1]), "final_std": float(succ[:, -1].std()),
               "final_wins": wins, "final_episodes": n, "final_ci": success_interval(wins, n)}
        run = ANCHOR_RUNS.get(task, {}).get(method)
        if run in anchors:
            x, y = anchors[run][:2]
            row.update(authors_run=run, authors_first_0_9=first_reaching(x, y, (0.9,))[0.9], authors_means=(x, y),
                       authors_final=float(y[-AUTHORS_FINAL:].mean()), authors_last=float(y[-1]))
            if (theirs := authors_final_episodes(task, method, anchors)) is not None:
                row.update(authors_wins=theirs[0], authors_episodes=theirs[1], p_below=p_below(wins, n, theirs))
            if method != "baseline" and row["authors_first_0_9"] is not None:
                target = row["authors_first_0_9"] / 10
                row["target_steps"] = target
                row["met"] = bool(row["first_0.9"] is not None and row["first_0.9"] <= target
                                  and row["final_mean"] >= row["authors_final"] - 1e-9)
        out.append(row)
    return out


def outcome_counts(text: str, where: str) -> Counter:
    """A row's ``outcomes`` (``lift_horizon=1;success=9``) as a Counter; ``where`` names the row in errors."""
    out: Counter = Counter()
    for item in filter(None, text.split(";")):
        kind, _, n = item.partition("=")
        if not kind or not n.isdigit():
            raise ConfigurationError(f"{where}: outcome {item!r} is not KIND=COUNT")
        out[kind] += int(n)
    return out


def _key(r) -> tuple:
    return r["task"], r["method"], int(r["seed"])


def _final_rows(paths):
    """(where, row) for the final models' evaluation rows in the CSVs ``paths``: every row of a
    ``heldout*.csv`` and the last checkpoint's row of any other (a run's ``curve.csv``); a file
    named twice (e.g. through a link) counts once.  ``where`` names the row in errors."""
    for path in dict.fromkeys(Path(p).resolve() for p in paths):
        rows = _read(path)
        if not path.name.startswith("heldout"):
            last: dict[tuple, dict] = {}
            for r in rows:
                if _key(r) not in last or int(r["train_steps"]) > int(last[_key(r)]["train_steps"]):
                    last[_key(r)] = r
            rows = list(last.values())
        yield from ((f"{path}, seed {r['seed']} at {r['train_steps']} steps", r) for r in rows)


def final_episodes(paths) -> dict[tuple, Counter]:
    """The final models' evaluation episodes in the CSVs ``paths`` (``_final_rows``), per
    (task, method, seed): outcome counts summed over their rows; a row whose outcomes do not add
    up to its ``eval_episodes`` is an error naming it."""
    out: dict[tuple, Counter] = {}
    for where, r in _final_rows(paths):
        c = outcome_counts(r["outcomes"], where)
        if c.total() != int(r["eval_episodes"]):
            raise ConfigurationError(f"{where}: outcomes add up to {c.total()}, not its {r['eval_episodes']} episodes")
        out.setdefault(_key(r), Counter()).update(c)
    return out


def final_placements(paths) -> dict[tuple, dict[tuple[int, int], str]]:
    """``final_episodes`` episode by episode: per (task, method, seed), each episode's outcome by
    its placement ``(p0, p1 + j)``, for the runs all of whose rows record them (``run_episodes``,
    since round 45); a run with a row that does not is left out.  A row whose episodes disagree
    with its counts, or a placement met twice in one run (a file given under two names, or a
    curve.csv's last checkpoint with a held-out run on its own placements), is an error naming it."""
    out: dict[tuple, dict[tuple[int, int], str]] = {}
    unrecorded = set()
    for where, r in _final_rows(paths):
        seq = (r.get("episode_outcomes") or "").split()
        if not seq:
            unrecorded.add(_key(r))
            continue
        if Counter(seq) != outcome_counts(r["outcomes"], where):
            raise ConfigurationError(f"{where}: its episodes {dict(Counter(seq))} are not its outcomes {r['outcomes']!r}")
        p0, p1 = (int(x) for x in r["placements"].split(","))
        run = out.setdefault(_key(r), {})
        for j, o in enumerate(seq):
            if (p0, p1 + j) in run:
                raise ConfigurationError(f"{where}: placement {[p0, p1 + j]} evaluated twice for this run")
            run[(p0, p1 + j)] = o
    return {k: v for k, v in out.items() if k not in unrecorded}


def phase_steps(paths) -> list[dict]:
    """Where the final models' recorded episodes (``episode_steps``, since round 46) spent their steps:
    per (task, method, outcome) over the rows of ``_final_rows(paths)`` that record them, ``n`` and
    each phase's median and max steps (``median``, ``max``: tuples in phase order), and the episodes'
    median and max ``total``.  An episode whose split is not its row's phase count is an error naming it."""
    groups: dict[tuple, list[list[int]]] = {}
    for where, r in _final_rows(paths):
        split = (r.get("episode_steps") or "").split()
        if not split:
            continue
        seq = r["episode_outcomes"].split()
        if len(seq) != len(split):
            raise ConfigurationError(f"{where}: {len(split)} episode steps for its {len(seq)} episode outcomes")
        n_ph = len(TASKS[r["task"]].phases)
        for why, e in zip(seq, split):
            steps = [int(k) for k in e.split("+")]
            if len(steps) != n_ph:
                raise ConfigurationError(f"{where}: episode steps {e!r} are not split by {r['task']}'s {n_ph} phases")
            groups.setdefault((r["task"], r["method"], why), []).append(steps)
    out = []
    for (task, method, why), eps in sorted(groups.items()):
        x = np.asarray(eps)
        out.append({"task": task, "method": method, "outcome": why, "n": len(x),
                    "median": tuple(float(v) for v in np.median(x, axis=0)), "max": tuple(int(v) for v in x.max(axis=0)),
                    "total": (float(np.median(x.sum(axis=1))), int(x.sum(axis=1).max()))})
    return out


def mcnemar(a_only: int, b_only: int) -> float:
    """The exact McNemar test's two-sided p: of the episodes one arm won and the other lost on
    the same placement, B's share against 1/2 (binomial); 1 when there are none."""
    n = a_only + b_only
    return float(stats.binomtest(b_only, n, 0.5).pvalue) if n else 1.0


def paired(a: dict[tuple, Counter], b: dict[tuple, Counter], anchors: dict | None = None,
           placed: tuple[dict, dict] | None = None) -> list[dict]:
    """Two arms' ``final_episodes`` paired by (task, method, seed): per pair each arm's wins of
    its episodes, B's wins less A's and each arm's failures by kind; then the pooled row
    ``key None`` with the two-sided Fisher exact p of the two arms' pooled counts and, for an
    arm of one task and method whose run the authors report with episode counts, ``a_authors``
    / ``b_authors`` = (their wins, episodes, our one-sided ``p_below``), as ``summary``'s.  The
    arms must hold the same keys with the same episode counts (the same placements).  Two arms of
    different methods (e.g. compositional against reuse), one method per task in each, pair by
    (task, seed), keyed ``(task, "A's method vs B's", seed)``.  ``anchors``: as ``summary``'s.
    ``placed``: the arms' ``final_placements``; a pair both of whose runs record their episodes
    gets ``a_only`` / ``b_only``, the placements one arm won and the other lost, and when every
    pair does, the pooled row gets their sums and ``mcnemar_p``, the exact McNemar test's: the
    paired test, where Fisher's ``p`` treats the arms' episodes as independent."""
    anchors = _anchors(anchors)
    theirs = {arm: authors_final_episodes(runs[0][0], runs[0][1], anchors) if len(runs) == 1 else None
              for arm, runs in (("a", sorted({k[:2] for k in a})), ("b", sorted({k[:2] for k in b})))}
    pa, pb = placed or ({}, {})
    if set(a) != set(b) and (rekey := _across_methods(a, b)) is not None:
        a, b, pa, pb = map(rekey, (a, b, pa, pb))
    if set(a) != set(b):
        raise ConfigurationError(f"unpaired runs: only in A {sorted(set(a) - set(b))}, only in B {sorted(set(b) - set(a))}")
    rows: list[dict] = []
    for k in sorted(a) + [None]:
        ca, cb = (sum(x.values(), Counter()) for x in (a, b)) if k is None else (a[k], b[k])
        if ca.total() != cb.total():
            raise ConfigurationError(f"{k}: {ca.total()} episodes in A, {cb.total()} in B (not the same placements)")
        wa, wb, n = ca["success"], cb["success"], ca.total()
        row: dict = {"key": k, "episodes": n, "a": wa, "b": wb, "b_minus_a": wb - wa,
                     "a_failures": {f: v for f, v in sorted(ca.items()) if f != "success"},
                     "b_failures": {f: v for f, v in sorted(cb.items()) if f != "success"}}
        if k is not None and k in pa and k in pb:
            if set(pa[k]) != set(pb[k]):
                raise ConfigurationError(f"{k}: A's and B's episodes are on different placements")
            row["a_only"] = sum(pa[k][q] == "success" != pb[k][q] for q in pa[k])
            row["b_only"] = sum(pb[k][q] == "success" != pa[k][q] for q in pa[k])
        if k is None:
            row["p"] = float(stats.fisher_exact([[wa, n - wa], [wb, n - wb]]).pvalue)
            if rows and all("a_only" in r for r in rows):
                row["a_only"], row["b_only"] = (sum(r[f] for r in rows) for f in ("a_only", "b_only"))
                row["mcnemar_p"] = mcnemar(row["a_only"], row["b_only"])
            for arm, w in (("a", wa), ("b", wb)):
                if (t := theirs[arm]) is not None:
                    row[f"{arm}_authors"] = (*t, p_below(w, n, t))
        rows.append(row)
    return rows


def _across_methods(a: dict[tuple, Counter], b: dict[tuple, Counter]):
    """The re-keying of ``paired``'s arms (and their placements) by (task, "method vs method",
    seed), or None unless each arm has one method per task and both hold the same (task, seed)
    pairs."""
    def methods(x):
        m: dict = {}
        for t, meth, _ in x:
            m.setdefault(t, set()).add(meth)
        return m
    ma, mb = methods(a), methods(b)
    if ma.keys() != mb.keys() or any(len(v) != 1 for v in (*ma.values(), *mb.values())) or \
            {(t, s) for t, _, s in a} != {(t, s) for t, _, s in b}:
        return None
    name = {t: f"{next(iter(ma[t]))} vs {next(iter(mb[t]))}" for t in ma}
    return lambda x: {(t, name[t], s): c for (t, _, s), c in x.items()}


def _p(p: float) -> str:
    return "< 0.001" if p < 0.001 else f"{p:.3f}"


def paired_markdown(rows: list[dict]) -> str:
    """``paired`` as a markdown table."""
    def fails(d):
        return ", ".join(f"{k} {v}" for k, v in d.items()) or "-"

    lines = ["| task / method / seed | episodes | A | B | B - A | won by A only, B only | A's failures | B's failures |",
             "|" + " --- |" * 8]
    for r in rows:
        if r["key"] is None:
            theirs = "".join(f"; {arm.upper()} vs the authors' {t[0]} / {t[1]}: one-sided p {_p(t[2])}"
                             for arm in "ab" if (t := r.get(f"{arm}_authors")) is not None)
            mc = f"; exact McNemar p {_p(r['mcnemar_p'])}" if "mcnemar_p" in r else ""
            key = f"all (two-sided Fisher p {_p(r['p'])}{mc}{theirs})"
        else:
            key = " / ".join(map(str, r["key"]))
        only = f"{r['a_only']}, {r['b_only']}" if "a_only" in r else "-"
        lines.append(f"| {key} | {r['episodes']} | {r['a']} | {r['b']} | {r['b_minus_a']:+d} | {only} | "
                     f"{fails(r['a_failures'])} | {fails(r['b_failures'])} |")
    return "\n".join(lines)


def steps_text(v) -> str:
    """A step count in a markdown table: ``12,345``, or ``never`` for None."""
    return "never" if v is None else f"{int(v):,}"


def summary_markdown(table: list[dict]) -> str:
    """``summary`` as a markdown table (the one in docs/robosuite_study.md)."""
    n = steps_text
    lines = ["| task | method | seeds | ours: first mean >= 0.9 | authors: first >= 0.9 | target | "
             f"ours: final mean +- std (steps) | authors: final, last {AUTHORS_FINAL} checkpoints (last) | met? | "
             "final episodes: ours [95% CI] "
             "vs authors' (p ours below) |", "|" + " --- |" * 10]
    for r in table:
        a = "authors_run" in r
        lo, hi = r["final_ci"]
        pooled = f"{r['final_wins']}/{r['final_episodes']} [{lo:.2f}, {hi:.2f}]" + (
            f" vs {r['authors_wins']}/{r['authors_episodes']} (p {_p(r['p_below'])})" if "p_below" in r else "")
        cells = [r["task"], r["method"], str(r["seeds"]), n(r["first_0.9"]),
                 n(r["authors_first_0_9"]) if a else "-", n(r["target_steps"]) if "target_steps" in r else "-",
                 f"{r['final_mean']:.2f} +- {r['final_std']:.2f} ({r['steps']:,})",
                 f"{r['authors_final']:.2f} ({r['authors_last']:.2f})" if a else "-",
                 ("yes" if r["met"] else "no") if "met" in r else "-", pooled]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def savings(table: list[dict], levels=LEVELS) -> list[dict]:
    """The issue's "how many steps recycling saves" (and reuse): for every ``summary`` row
    of a method that starts from Lift's samples, per mean success level, the first
    checkpoint each of it and the same task's compositional row reaches it, and
    ``saved`` = compositional's steps - the method's (negative: it costs steps; None: one
    never reaches it), ours and the authors'.  Ours are resolved to the eval interval (5,000
    steps in the study), theirs to 2,000; the seeds are each row's (pair them by --seed0)."""
    comp = {r["task"]: r for r in table if r["method"] == "compositional"}
    out = []
    for r in table:
        c = comp.get(r["task"])
        if r["method"] not in ("reuse", "recycle") or c is None:
            continue
        firsts = {who: [first_reaching(x[key][0], x[key][1], levels) for x in (c, r)]
                  for who, key in (("ours", "means"), ("authors", "authors_means")) if key in r and key in c}
        for level in levels:
            row = {"task": r["task"], "method": r["method"], "level": level, "seeds": (c["seeds"], r["seeds"])}
            for who, (fc, fm) in firsts.items():
                a, b = fc[level], fm[level]
                row.update({f"{who}_compositional": a, f"{who}_method": b,
                            f"{who}_saved": None if a is None or b is None else a - b})
            out.append(row)
    return out


def savings_markdown(rows: list[dict]) -> str:
    """``savings`` as a markdown table (saved as steps and as a share of compositional's; the
    seeds of both rows, which the comparison pairs only when they are the same seeds)."""
    n = steps_text

    def saved(r, who):
        d, a = r.get(f"{who}_saved"), r.get(f"{who}_compositional")
        return "-" if d is None else f"{d:,} ({d / a:.0%})" if a else f"{d:,}"
    lines = ["| task | method | seeds (compositional / method) | mean level | ours: compositional | ours: method | "
             "ours: saved | authors: compositional | authors: method | authors: saved |", "|" + " --- |" * 10]
    for r in rows:
        cells = [r["task"], r["method"], "{} / {}".format(*r["seeds"]), f"{r['level']:.2f}"]
        for who in ("ours", "authors"):
            cells += ([n(r[f"{who}_compositional"]), n(r[f"{who}_method"]), saved(r, who)]
                      if f"{who}_saved" in r else ["-", "-", "-"])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def plot(out, rows, tasks):
    """One figure per task (and its log-x twin): our curves and, where ``catmdp.plot.ANCHORS_CSV``
    is (``../shared`` beside the repository, or CATMDP_ANCHORS), the authors' runs."""
    from catmdp.plot import ANCHORS_CSV, plot_curves

    anchored = Path(ANCHORS_CSV).is_file()
    if not anchored:
        print(f"no authors' curves at {ANCHORS_CSV} (set CATMDP_ANCHORS): the figures show ours only",
              file=sys.stderr)
    paths = []
    for t in tasks:
        curves = {}
        for m in sorted({r["method"] for r in rows if r["task"] == t}):
            per_seed = []
            for s in sorted({r["seed"] for r in rows if r["task"] == t and r["method"] == m}):
                rr = [r for r in rows if r["task"] == t and r["method"] == m and r["seed"] == s]
                per_seed.append((np.array([float(r["train_steps"]) for r in rr]),
                                 np.array([float(r["success_rate"]) for r in rr])))
            curves[f"ours {m}"] = per_seed
        if not curves:
            continue
        runs = list(ANCHOR_RUNS.get(t, {}).values())
        p = Path(out) / f"{t}.png"
        try:
            fig = plot_curves(curves, p, anchors=anchored or None, anchor_runs=runs,
                              title=f"{t}: ours vs the authors' runs" if anchored else f"{t}: ours")
            paths.append(str(p))
            # our budgets are ~1% of theirs: the same axes with a log x-axis as well
            ax = fig.axes[0]
            ax.set_xscale("log")
            ax.set_xlim(left=1000)
            q = Path(out) / f"{t}_logx.png"
            fig.savefig(q, dpi=120, bbox_inches="tight")
            paths.append(str(q))
            import matplotlib.pyplot as plt

            plt.close(fig)
        except ImportError:
            pass
    return paths


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="robosuite section-4.2 study")
    ap.add_argument("--tasks", default="stack")
    ap.add_argument("--methods", default="compositional,baseline")
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--seed0", type=int, default=0)
    ap.add_argument("--out", default="/tmp/robosuite_study")
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--eval-episodes", type=int, default=10)
    ap.add_argument("--gamma", type=float, default=0.95)
    ap.add_argument("--epsilon", type=float, default=0.1)
    ap.add_argument("--lift-samples", default=None,
                    help="Lift samples for reuse/recycle: a TaskSamples .npz or a SampleStore dir "
                         f"(default OUT/lift/compositional/seed_K/samples.npz, else {LEGACY_LIFT})")
    ap.add_argument("--no-report", action="store_true")
    ap.add_argument("--exploit-every", type=int, default=2,
                    help="every N-th training episode runs the evaluated greedy policy (0: never)")
    ap.add_argument("--pessimism", type=float, default=None,
                    help="override the tasks' evaluation pessimism c (TaskSpec.eval_pessimism; ablations)")
    ap.add_argument("--stay", type=int, default=None,
                    help="override the evaluation models' 'no effect' pseudo-samples per pair (TaskSpec.eval_stay)")
    ap.add_argument("--stay-phases", default=None, metavar="P,Q",
                    help="override the phases that get them (TaskSpec.eval_stay_phases; 'all': every phase)")
    add_phase_options(ap)
    ap.add_argument("--frontier", choices=("on", "off"), default=None,
                    help="override the tasks' frontier rule for exploit episodes (TaskSpec.frontier; ablations)")
    ap.add_argument("--heldout", type=int, default=0, metavar="N",
                    help="run nothing else: each finished compositional run's final model on N held-out placements")
    ap.add_argument("--placements", default=None, metavar="S,B",
                    help="with --heldout: placements [S, B + j] instead of the held-out [7, 2000000 + j] "
                         "(e.g. another seed's evaluation placements S,1000000)")
    ap.add_argument("--upto", type=int, default=None, metavar="STEPS",
                    help="with --heldout: each run's model after its first STEPS training steps (whole episodes), "
                         "not its final one")
    ap.add_argument("--summary", action="store_true",
                    help="run nothing: print the table of OUT's curves of TASKS x METHODS against the authors' "
                         "(also OUT/summary.md) and write OUT/curves.csv (every curve of OUT) and the tasks' figures")
    ap.add_argument("--curves", default=None, metavar="CSV",
                    help="with --summary: also the rows of this curves.csv (e.g. docs/img/study_curves.csv) for the "
                         "task/method pairs OUT has no run of")
    ap.add_argument("--paired", nargs=2, default=None, metavar=("A", "B"),
                    help="run nothing: print two arms' final-model episodes paired by task, method and seed; each arm "
                         "a comma-separated list of CSV globs (heldout*.csv: every row; a curve.csv: its last checkpoint); arms of "
                         "one method each may differ in method (compositional against reuse: paired by task and seed)")
    a = ap.parse_args(argv)
    if a.paired:
        flag = {x.dest: x.option_strings[0] for x in ap._actions}
        ignored = sorted(flag[k] for k, v in vars(a).items() if k != "paired" and v != ap.get_default(k))
        if ignored:
            raise ConfigurationError(f"--paired reads only its two arms' CSVs; it would ignore {', '.join(ignored)}")
        arms = []
        for arm in a.paired:
            paths = [p for g in arm.split(",") if g for p in sorted(glob.glob(g))]
            if not paths:
                raise ConfigurationError(f"--paired: no CSV matches {arm!r}")
            arms.append((final_episodes(paths), final_placements(paths)))
        (ea, pa), (eb, pb) = arms
        print(paired_markdown(paired(ea, eb, placed=(pa, pb))))
        return 0
    tasks = [t for t in a.tasks.split(",") if t]
    methods = [m for m in a.methods.split(",") if m]
    for t in tasks:
        if t not in TASKS:
            raise ConfigurationError(f"unknown task {t!r} (one of {sorted(TASKS)})")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    over = {k: v for k, v in (("eval_pessimism", a.pessimism), ("eval_stay", a.stay),
                              ("frontier", None if a.frontier is None else a.frontier == "on")) if v is not None}
    over.update(phase_overrides(a))
    if a.stay_phases is not None:  # "all": None, every phase
        over["eval_stay_phases"] = None if a.stay_phases == "all" else tuple(p for p in a.stay_phases.split(",") if p)
    specs = {t: replace(TASKS[t], **over) for t in tasks}
    if not a.heldout and (a.upto is not None or a.placements is not None):
        raise ConfigurationError("--upto and --placements choose the models and placements of --heldout N; "
                                 "without it the study would run and ignore them")
    if a.curves is not None and not a.summary:
        raise ConfigurationError("--curves adds a curves.csv to --summary; without it the study would run and ignore it")
    if a.heldout:
        at = tuple(int(x) for x in a.placements.split(",")) if a.placements else HELDOUT
        for t in tasks:
            for m in methods:
                if m == "baseline" or undefined(t, m):
                    print(f"skip {t}/{m} (held-out runs the zig-zag's models of the defined methods)")
                    continue
                rows = heldout(out, t, range(a.seed0, a.seed0 + a.seeds), a.heldout, a.gamma, specs[t],
                               placements=at, upto=a.upto, method=m,
                               lift_for=lambda s, m=m: lift_samples_for(m, a.lift_samples, out, s))
                wins = sum(r["success_rate"] * r["eval_episodes"] for r in rows)
                print(f"{t}/{m}: {wins:.0f}/{a.heldout * len(rows)} held-out episodes")
        return 0
    if a.summary:
        every = collect(out, a.curves)
        table = summary([r for r in every if r["task"] in tasks and r["method"] in methods])
        text = summary_markdown(table)
        if saved := savings(table):
            text += "\n\nSteps saved against compositional (first checkpoint of each mean level):\n\n" + \
                savings_markdown(saved)
        atomic_write_bytes(out / "summary.md", (text + "\n").encode())
        print(text)
        _outputs(out, every, tasks)  # every curve of OUT: a summary of a subset does not drop the rest
        return 0
    for t in tasks:
        for m in methods:
            if undefined(t, m):
                print(f"skip {t}/{m} (not defined)")
                continue
            for s in range(a.seed0, a.seed0 + a.seeds):
                lift = lift_samples_for(m, a.lift_samples, out, s, log=print)
                run(t, m, s, a.steps, out, a.eval_every, a.eval_episodes, a.gamma, a.epsilon, lift,
                    report=not a.no_report, exploit_every=a.exploit_every, spec=specs[t])
    _outputs(out, collect(out), tasks)
    return 0


def _outputs(out, rows, tasks):
    _write(out / "curves.csv", rows)
    print(json.dumps({"curves": str(out / "curves.csv"), "figures": plot(out, rows, tasks)}))
