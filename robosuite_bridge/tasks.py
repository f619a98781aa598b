"""The paper's whole experiment section (4.2) as chains of exact count MDPs.

Tasks (robosuite name, zig-zag):

- ``lift``  (Lift):             reach <- reached -> lift
- ``stack`` (Stack):            reach <- reached -> lift <- raised -> place
- ``nut``   (NutAssemblyRound): reach <- reached -> lift <- raised -> place
- ``can``   (PickPlaceCan):     reach <- reached -> lift <- raised -> transport <- crossed -> place

Every phase is a discretizer (continuous features -> cells, discrete action -> robosuite
command, reward, goal test = the interface to the next phase, terminal cells).  Models
are estimated from samples with ``samples.estimate`` (exact counts, ``MDP.from_counts``);
each interface N_i is ``catmdp.subprocess(M_i, goal cells of phase i)`` (no actions: the
goal cells are terminal in M_i) and N_i -> M_{i+1} sends every goal cell to the cell of
M_{i+1} in which episodes observed at that goal cell started phase i+1 (the modal one;
cells never observed go to the overall modal start cell).  With no actions in N_i both
legs are genuine morphisms (``Morphism.check()`` passes); the composite is
``catmdp.ZigZag(...)``, solved by ``catmdp.value_iteration``; the apex policy is pulled
back to one action per cell and phase.

Feature vector (``N_TASK_FEAT`` = 17 columns): ``discretize.FEATURES`` (hand xyz, object
grasp point xyz, finger width, gripper command, table height, hand velocity), the
*goal of the grasp point* xyz (Stack: on top of cube B; Nut: above the round peg,
shifted by the handle-centre offset; Can: above the centre of the can's bin quadrant) and
the fingers' width rate (``discretize.W_RATE``; NaN in samples saved before it existed) and
the hand's yaw error to Nut's handle (``discretize.YAW_ERR``; NaN for the other tasks and in samples
saved before round 54).
No simulator is needed here; ``TaskEnv`` (robosuite, lazily) lives in this module too.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from catmdp.errors import ConfigurationError

from .discretize import (
    CMD,
    HAND,
    TABLE,
    W_RATE,
    YAW_ERR,
    Grid,
    LiftDiscretizer,
    ReachDiscretizer,
    W,
    axis_moves,
    extra_moves,
    hand_object_xy,
    hand_speed,
    move_name,
    reach_edges_z,
)
from .samples import NO_PESSIMISM, Estimate, Pessimism, estimate

__all__ = ["TASKS", "TaskSpec", "RaiseDiscretizer", "TransportDiscretizer", "PlaceDiscretizer",
           "TaskSamples", "phases_for", "build_task_models", "solve_task", "transition_radii", "Monolithic", "TaskEnv",
           "N_TASK_FEAT", "AUTHORS_EPISODE", "AT_REST_AT_RESET", "pushed", "AuthorsEpisode", "run_task_episode", "PhaseExplorer", "yaw_error",
           "yaw_servo", "handle_turn", "handle_axis", "in_frame", "NUT_PEG_XY", "REACH_FRAMES"]

N_TASK_FEAT = 17
OBJ = slice(3, 6)
GOAL = slice(12, 15)


# ------------------------------------------------------------------ tasks
@dataclass(frozen=True)
class TaskSpec:
    name: str
    env_name: str
    phases: tuple[str, ...]
    raise_height: float
    """Interface ``raised``: object grasp point above this height, relative to the table
    column (Stack 0.84 m abs, table 0.80; Nut 0.90 m, table 0.82; Can 1.00 m, bin floor 0.80)."""
    goal_dz: float = 0.0
    """Height of the place goal of the grasp point above its target reference (see TaskEnv).
    Nut: 0.17 (the handle 4 cm above the peg top), raised from 0.15: a release 1-3 cm above
    the 0.15 goal succeeded more often than one lower at every distance from the axis (744
    training releases of round 8), and scripted releases within 5 mm of the axis
    (``robosuite_diagnose.py drop``) at 0.14 / 0.15 / 0.16 / 0.17 / 0.19 placed the nut in
    13 / 19 / 23 / 23 / 23 of 24 (docs, round 11): the centre z cell (+-1 cm) is now that band."""
    eval_pessimism: float = 1.0
    """The models solved for evaluation (and exploit episodes) lower each mean reward by
    c / sqrt(n) (``samples.estimate``'s lower confidence bound): without it the composite
    optima cycled through, or pushed into, place pairs sampled a few times whose noisy
    shaping rewards summed positive (traced on Can and Nut).  Tuned with 20 episodes on
    placements [7, 2e6 + j], disjoint from the evaluation placements, c = 0 -> 1.0: Can
    (seed 0, 20k samples) 0.00 -> 0.70; Nut (seed 0 at 15k / 30k, seed 1 at 30k samples)
    0.70 -> 0.70, 0.40 -> 0.65, 0.10 -> 0.75.  Stack: 0 (see ``frontier``)."""
    eval_stay: int = 0
    """The evaluation models' "no effect" pseudo-samples per pair (``samples.Pessimism.stay``).
    Nut and Can 3 (their place phase only), the others 0: on every phase 3 did not help on
    the held-out placements (docs, round 6); on Nut's place only it removed the rare-pair
    value traps next to the release (two of fix 25's 60 checkpoint models), ten seeds placing
    384 of 400 held-out nuts (final and 28,800-step models) against fix 25's 380; on Can's
    place only five seeds' final models placed 96 of 100 held-out cans against 84 (round 17)."""
    eval_stay_phases: tuple[str, ...] | None = None
    """The phases that get ``eval_stay`` (``Pessimism.stay_phases``); None: every phase."""
    eval_pessimism_by: tuple[tuple[str, float], ...] = ()
    """Per-phase values of c that replace ``eval_pessimism`` in the phases they name
    (``Pessimism.reward_by``): () : none.  An option (docs, round 37): Can's place pairs that
    exploit episodes sample thousands of times pay c / sqrt(n) ~ 0.02 a step, their
    alternatives ~0.2, ten times the place's best shaping reward a step."""
    eval_transition_by: tuple[tuple[str, float], ...] = ()
    """The phases whose evaluation models trust each pair's T only up to an L1 radius c / sqrt(n)
    (``Pessimism.transition_by``, solved by ``catmdp.robust``): () : none, every T exact.  An
    option, not kept (docs, round 42): on seven final Can models, 20 placements each disjoint
    from the reported ones, lift at c 0.5 and 1 and every phase at 0.5 succeeded in 136, 135 and
    133 of 140 against the default's 137."""
    reach_speed: tuple[float, ...] = ()
    """Reach's hand-speed edges (``ReachDiscretizer.speed_edges``, with its ``stay`` action): the
    interface ``reached`` then also needs the hand slower than the first edge.  () : none."""
    reach_rest: float = 0.0
    """> 0: reach's cells are split by the hand's speed at this edge (m/s; ``ReachDiscretizer.speed_edges``
    with ``speed_goal`` False, no ``stay``): a hand at rest, blocked by the object or the table, is told
    from one arriving, and reached stays the offset box at any speed.  Round 51: within 2 cm of Nut's
    grasp point, round 48's training steps from a hand below 0.02 m/s stayed in their cell 72-89% of the
    time (seeds 15-19), from a faster one 32-42%.  0: off (every run before round 51).  Not with ``reach_speed``."""
    reach_top: float = 0.01
    """The top of the reached box's z window (m above the grasp point; ``discretize.reach_edges_z``):
    reached is dz in [-0.01, reach_top).  Can's is 0.02 (fix 39, round 28): an open hand lowered
    over the can's centre rests with its palm on the can's top at dz -2 .. +10 mm, the 1 cm box's
    top at the top of that range, and where the palm meets bin 1's wall at 1.0-1.2 cm, above it
    (``robosuite_diagnose.py descend``; docs, round 28)."""
    diagonal: tuple[str, ...] = ()
    """The phases (of reach, transport, place) whose actions include the four xy diagonals at their
    first magnitude (``discretize.diagonal_moves``), after their other actions: a carry then takes
    max(|dx|, |dy|) steps, not |dx| + |dy|, against the authors' time limits (round 46: Nut's
    successes took a median 66 of their 75 steps).  () : none, every move along one axis.  Nut's
    ``("reach", "place")`` is an option, not the default: round 48's fresh seeds 15-19 did not meet
    the 0.9 half in the authors' episode (its final models 225 / 250 there, round 47's 226).  Can's default since
    round 59 is ``("place",)``: against Can's previous default on the same seeds and placements (the authors'
    episode) it placed 243 / 250 against 236 and 246 against 237 (round 58; one-sided McNemar p 0.072, 0.018), and
    on fresh seeds 62-66 244 against 232 (round 59; p 0.008, confirmed), the place phase's successes a median 24
    steps against 30.  ``("reach", "place")`` lost (round 58: 232 against 236, reach pushing the can more often)."""
    descend: tuple[str, ...] = ()
    """The phases (of reach, transport, place) whose actions include the descending moves
    (``discretize.extra_moves``): each first-magnitude xy move (+-x, +-y, and the diagonals where
    ``diagonal`` names the phase) with -z at that magnitude, appended after the phase's other
    actions: a hand above and away from its target then travels and descends in one step,
    max(|dxy|, |dz|) steps instead of their sum (round 48: the remaining failures ran out of the
    authors' time limits).  () : none.  An option, not kept (round 49, each against its comparison on the
    same seeds, the authors' episode): in place they break it (Can 205 / 250 against 227, two-cell
    loops; Nut with the diagonals 70 / 250, the nut dropped); in reach they save 4-5 steps of the
    successes and win none (Can 225 against 227, Nut 219 against the diagonals' 225)."""
    reach_moved: float = 0.0
    """> 0: reach fails when the object lies more than this (m) from its reset position, the authors'
    Can failure criterion (0.01; ``ReachPhase.fail_moved``): training and evaluation episodes end
    there (``reach_moved``), and reach's model has an absorbing failure cell that those transitions
    enter.  0: off, reach's model cannot see a push (round 46: 31% of Can's training reaches moved
    the can 1 cm).  Not with ``retry`` (a retried reach starts from a moved object).  Can: 0.01 since
    round 48 (built in round 47; confirmed on fresh seeds 47-51 in round 48: the 0.9 half met in the
    authors' episode at 30,061 steps, the final models 227 / 250 there); every Can run before it: 0.
    The other tasks' objects are still falling at the reset (``AT_REST_AT_RESET``), straight down: for
    them the push is measured in the table's plane (``ReachPhase.fail_plane``; round 52: Nut's nut falls
    60 mm and moves 0.00 mm in x, y in its first five steps)."""
    reach_frame: str = "world"
    """Reach's frame (``ReachPhase.frame_origin``): ``world``, the offset and moves in the world's axes
    (every run before round 53), or ``handle`` (Nut only): the offset, cells, reward, goal test and
    moves in the handle's frame, x along the nut's centre -> handle axis, so that the nut's ring lies at
    x < 0 whatever the yaw the reset drew (round 53: 73% of job 4's training pushes of round 52 began on
    the ring's side).  An option, not kept: trained on seeds 15-19 with the diagonals and ``reach_moved``
    0.01 it placed 208 / 250 in the authors' episode against 232 in the world's frame (round 53)."""
    reach_yaw: float = 0.0
    """> 0 (Nut only: ``servo_yaw``): reach's cells are split by the hand's yaw error to the handle at
    -reach_yaw and +reach_yaw (rad; ``ReachDiscretizer.yaw_edges``), reached the offset box at any yaw.
    Round 54: while the servo turns the hand (about 0.13 rad a step from an error of 1.3 rad), the hand
    drifts sideways, 12-16 mm a step above 0.5 rad, none below 0.15, and the final models of Nut's
    best arm placed 0.85 of the episodes whose reset's error was at least 1.2 rad against 0.94 below
    0.3.  0: off (every run before round 54).  An option, not kept: trained at 0.3 on seeds 25-29 with the
    diagonals and ``reach_moved`` 0.01 it placed 205 / 250 in the authors' episode against 229 without it,
    its failures slow places (round 54)."""
    place_grip: float | None = None
    """The gripper command (robosuite's accumulated one, +1 closed) at which place carries the object
    (``PlaceDiscretizer.grip``): its closed-grip commands step the command toward it instead of
    closing, robosuite's 0.2 a step, so the fingers part sooner after ``open`` begins: from 0.2 in 3
    steps, against 6 from +1 (round 50, tests/test_robosuite_sim.py; in a traced Can release the fingers
    held the can until the command fell below 0).  None: +1, the other tasks' default.  Can: 0.2 since
    round 51 (confirmed there on fresh seeds 57-61: the 0.9 half in the authors' episode at 25,099 steps,
    the final models 236 / 250 there against a fresh default's 222, one-sided McNemar p 0.006; over its
    three trained draws 698 / 750 against 671, p 0.003); every Can run before it: None (round 50's
    trained draws excepted: 225 / 250 against 227 on seeds 47-51, 237 against 222 on fresh 52-56).
    Nut: not kept (round 56, trained with the diagonals, ``reach_moved`` 0.01 and ``centre_commit``,
    seeds 30-34): 220 / 250 in the authors' episode against 226 without it; the fingers part before the
    released nut has slid, and a move chosen then pushed it off the peg."""
    place_commit: bool | None = None
    """Place's release commits (``PlaceDiscretizer.hold_open``): after the phase's first ``open`` every
    move keeps the gripper opening.  None: the task's own (``commits``), as before the field existed
    (a run's record without it means None): Nut on since round 3 (its released nut slides down the
    peg), Can and Stack off.  Can: an option, not kept (round 48): the release dithered, a move chosen
    while the gripper's command still fell closing the grip again (22 of 40 traced place phases began
    ``open`` more than once), yet committed, seeds 47-51 placed 219 / 250 in the authors' episode
    against 227 without it, their place no faster."""
    centre_commit: bool = False
    """Nut only (the place that centres, ``PlaceDiscretizer.centre_xy``): place's first centring step commits
    the release (``PlaceDiscretizer.centre_commits``), every later choice executed as ``open`` until the
    release begins.  Round 54 traced a draw's slow places to the release cells, where ``open`` is a
    centring step while the nut is 2 mm or more off the axis and the policy chose ``open``, ``+z``, ``-z``,
    ``open``, ... until the phase's last steps.  False: off (every run before round 55).  An option, not
    confirmed (round 55, with the diagonals and ``reach_moved`` 0.01, the authors' episode): trained on seeds
    30-34 it placed 226 / 250 against 204 without it (McNemar p 0.005), on seeds 25-29 227 against 229."""
    centre_height: str = "held"
    """Nut only (``PlaceDiscretizer.centre_to_goal``): the height place's centring steps servo the nut to:
    ``held``, where that ``open`` began (every run before round 55), or ``goal``, the goal's, so that a nut
    lowered onto the peg's top off the axis is lifted off it as it is centred.  An option, not kept (round 55,
    with the diagonals, ``reach_moved`` 0.01 and ``centre_commit``, seeds 30-34): 133 / 250 in the authors'
    episode, two seeds of five never placing a nut; at evaluation only on models trained without it 169 / 250
    against their 204."""
    release_commit: bool = False
    """Nut only (``PlaceDiscretizer.release_commits``): once place's release began, every choice is executed
    (and recorded) as ``open`` until the fingers are wide, so the hand stays at the release point while the
    nut slides down the peg.  Traced (round 56, ``place_grip`` 0.2, seed 33): three of three failures chose
    ``+x*1`` as the command reached 0, and pushed the unslid nut off the peg.  False: off (every run before
    round 56).  An option (with the diagonals, ``reach_moved`` 0.01 and ``centre_commit``, the authors'
    episode), confirmed on two draws of four: seeds 30-34 placed 238 / 250 against 226 without it (McNemar
    one-sided p 0.029), 25-29 230 against 227 (p 0.711; round 56), 35-39 239 against 238, 40-44 232 against
    210 (p 0.001; round 57); the four pooled 939 / 1,000 against 901 (p 0.001), the 0.9 half met on each."""
    place_floor: float = 0.0
    """Nut only (``PlaceDiscretizer.floor_z``): the lowest object - goal height (m, below 0) to which place's
    moves lower the nut while it is held, so that it is not lowered onto the peg's top off the axis, where
    centring moves the hand and not the nut (round 55; 40 of the 102 failed exploit place phases of its arm
    never opened and ended 3 cm or more below the goal, 5 mm or more off the axis).  0: off (every run
    before round 56).  An option, not kept: trained at -0.025 (round 56, with the diagonals, ``reach_moved``
    0.01 and ``centre_commit``) its seeds 30-32 placed 107 / 150 in the authors' episode against 132 without
    it.  The floor holds at any distance from the peg, and place begins with the nut below it (3.9 cm below
    the goal, 34 cm away), where ``-z`` then does nothing and a policy chose it to the episode's end."""
    transport_y: tuple[float, ...] = ()
    """Can: transport's y edges (``TransportDiscretizer.edges_y``; they must contain its ``cross_y``).
    () : the default 10 cm bins, in which a 2 cm step of ``+y`` mostly stays in its cell (docs,
    round 21)."""
    place_y: tuple[float, ...] = ()
    """Place's y edges (``PlaceDiscretizer.edges_y``, offsets from the goal, m); () : its xy edges.
    An option (docs, round 37): Can's place cell y offset [-0.20, -0.10) holds bin 2's divider
    wall (y 0.27-0.29, the goal at 0.40), which stops a can carried below its top, while the
    cell's nearer part is free."""
    place_z: tuple[float, ...] = ()
    """Place's z edges (``PlaceDiscretizer.edges_z``, offsets from the goal, m); () : its default
    (-0.06, -0.03, -0.01, 0.01, 0.03, 0.08).  An option (round 58): Nut's cell [-0.06, -0.03) holds
    both a nut carried 3.1 cm below the goal, which clears the peg's top, and one at 5.9 cm, which
    meets it; phases whose nut came within 8 cm of the axis more than 3 cm below the goal succeeded
    249 / 292, the rest 858 / 883 (round 57, ``robosuite_diagnose.py place --arrivals 0.08``).  Not kept: an
    edge at -0.045 on round 57's best arm (round 58) placed 233 / 250 against 232 (seeds 40-44) and 224 against 239
    (35-39, McNemar p 0.017) in the authors' episode, its place phases succeeding less often at every height."""
    transport_horizon: int = 30
    """Can: transport's horizon (``TransportDiscretizer.horizon``, steps); the field's 30 is the
    horizon of every run before round 34.  At ``+y*1``'s ~2.2 cm a step a hand at y -0.43 crosses
    0.03 in ~21, at ``+y*0.5``'s ~1.1 cm it needs ~42 (docs, round 32).  Can: 45 (round 34, by a
    rule written first: trained on fresh seeds 15-19 of both arms, 483 of 500 final-model episodes
    against the rule's 477, and none failed at transport; at 30, 11 of round 33's 1,500 did)."""
    lift_brake: float = 0.0
    """> 0: the zig-zag's lift brakes a hand that arrives at or above this xy speed (m/s;
    ``LiftPhase.brake_speed``) with robosuite OSC's zero command before its policy acts (the
    baseline's monolithic MDP has no lift start and is not braked).  0, the default: on fix 27's
    Can models at 0.03 own + held-out episodes fell from 142 to 138 of 150 (docs, round 21)."""
    lift_close: float | None = None
    """The lift's close actions hold z while the gripper's accumulated command is below this
    (``LiftDiscretizer.close_in_place``, an edge of its command bins; the zig-zag and the
    baseline alike).  None: off.  Can: -0.25 with ``lift_close_hold`` 2 (fix 33).  Sent as
    z 0 (fix 32, trained, seeds 0-4 x 40k): own + held-out 132 of 150 against fix 27 re-run's
    127, within the seeds' spread (docs, round 22)."""
    lift_close_hold: float = 0.0
    """> 0 (with ``lift_close``): the in-place close servoes the hand's height to where it began
    with this gain (``LiftDiscretizer.close_hold_gain``) instead of sending z 0.  Can: 2 (fix
    33, trained, seeds 0-4 x 40k): own + held-out 140 of 150 against fix 32's 132 and fix 27
    re-run's 127 on OpenBLAS's Cooperlake kernels, 145 against fix 27's 142 on Haswell (docs,
    round 23)."""
    lift_fingers: tuple[float, ...] = ()
    """The lift's width-rate edges (m/s; ``LiftDiscretizer.finger_rate_edges``): the fingers'
    motion as the lift's last axis.  () : none (docs, round 34)."""
    lift_offset: tuple[float, ...] = ()
    """The lift's hand-object xy-distance edges (m; ``LiftDiscretizer.xy_offset_edges``): a can
    pushed off the fingers as the lift's last axis.  () : none (docs, round 41)."""
    lift_cmd: tuple[float, ...] = ()
    """The lift's gripper-command edges (``LiftDiscretizer.edges_cmd``); () : its (-0.75, -0.25, 0.25, 0.75).
    robosuite's accumulated command moves 0.2 a step and the fingers part only below 0 (round 50), which the
    default bin [-0.25, 0.25) holds on both sides: in two traced lifts of round 52's recycle seed 58 the policy
    alternated ``open`` and ``close`` there and the can fell at the first ``open`` from 0 (round 53).  With 0
    an edge the parting is one.  An option, not kept (round 53): at evaluation only round 52's five recycle
    models placed 244 / 250 with it against 239; trained on the same seeds, 236."""
    lift_hold_grip: float = 0.0
    """> 0: the lift's ``x/open`` is executed and recorded as ``x/close`` while the object is this
    high or more above the table column (m; an edge of the lift's object-height axis;
    ``LiftPhase.hold_grip``; the zig-zag's lift: the baseline's monolithic MDP is not changed).
    0: off.  An option, not kept (docs, round 42): on seeds 40-41 its final models succeeded in 83
    of 100 episodes against the default's 94, its training lifts losing the can more often."""
    lift_close_cap: bool = False
    """With ``lift_close_hold``: the height an in-place close holds is at most the hand's height
    at the lift's start (``LiftPhase.close_cap``), so a close begun after an ``up*/open`` returns
    the fingers to where reach delivered them (fix 34; docs, round 24)."""
    recycle_order: bool = False
    """Recycle only: the explorer (explore episodes, the evaluation fallback) estimates the
    recycled phases from the task's own samples, as compositional's, and breaks its ties
    (e.g. untried optimistic pairs) by the recycled models' Q (``phase_data`` mode
    ``"order"``): the block's samples order the can's untried actions instead of ruling out
    those they found poor; exploit episodes and evaluation keep the recycled models (fix 36;
    docs, round 25)."""
    recycle_exploit: bool = False
    """Recycle only: in explore episodes too, the recycled phases act by the exploit
    episodes' policy (``study.settled``: the composite optimum of the recycled models where
    it knows a path, the explorer elsewhere), and only the task's own phases explore: the
    recycled skill is fine-tuned on the policy it gives, as the paper's recycling fine-tunes a
    trained policy (fix 37; docs, round 26)."""
    recycle_reach: bool = True
    """Recycle only: reach is recycled too (the block's reach samples refine the can's, as
    its lift's); False: only the lift is, as the issue words recycling ("the lift model
    learned on the block is refined with can samples"), and reach is estimated from the
    can's own samples alone, as compositional's (fix 38, not kept: behind the default at
    10k-20k on both draws; docs, round 27)."""
    recycle_at_rest: bool = False
    """Recycle only: the block's samples re-based to the can at rest (``study.at_rest_of``, as Can
    reuse's always are): the table column lowered by the rest heights' difference (Can: 0.03), so
    that the cube at rest lies in the can-at-rest cells of the lift.  False: as measured, the
    block's cube lifted 3 cm lies there (docs, round 41)."""
    retry: bool = False
    """A phase's failure (its horizon or abort) sends the episode back to the first phase, M_0, as
    the paper's section 4.2 has it ("resetting the agent to the beginning of the task"), within the
    episode's budget, the sum of the phases' horizons (``run_task_episode``): training and evaluation
    episodes alike, the zig-zag's (the baseline's one MDP has that horizon already).  False: a failure
    ends the episode, as in every run before round 43.  Not kept for training (docs, round 43: Can's
    runs made half as many episodes, transport and place half the samples, and seed 45 ended at 0.4);
    ``--heldout --retry on`` on a run trained without it retries at evaluation only: the default's
    ten final models of rounds 41-42 then succeed in 488 of 500 episodes against 472 without."""
    authors_episode: bool = False
    """Evaluation episodes (the curves' checkpoints and ``--heldout``; never training episodes) run
    as the authors' code runs them (``AUTHORS_EPISODE``, docs round 46): no phase horizon or abort
    ends the episode, only robosuite's success, the authors' time limit for the task, or their one
    failure criterion (Can's reach).  False: our episode (``run_task_episode``).  Not with ``retry``."""
    frontier: bool = True
    """Exploit episodes follow the greedy policy only where its model values the state above
    0 and explore elsewhere (``study.frontier``); False: the greedy policy everywhere.
    Stack: off, with c = 0.  Its 2 x 2 runs (5 seeds, 30k steps; success at 30k over the 50
    evaluation / 100 held-out [7, 2e6 + j] episodes): c = 0 without the frontier 0.98 / 0.92,
    with it 0.94 / 0.84; c = 1 without 0.92 / 0.87, with 0.68 / 0.71 (see docs)."""
    servo_yaw: bool = False
    """Nut: robosuite's OSC_POSE controller, and while the gripper is commanded open the hand's
    yaw is servoed to the handle's axis (``yaw_servo``) by the low-level command, not learned:
    with a fixed orientation a scripted grasp of the handle lifted the nut in 5 of 8
    placements (diagonal handles slip), servoed through this class in 10 of 10 (see docs)."""
    turn_handle: float = 0.0
    """> 0 (with ``servo_yaw``): in a phase that holds the yaw, while the grip is closed the
    hand's yaw turns a handle pointing away from the robot (+x) sideways (``handle_turn``),
    at most this command (x 0.5 rad) a step.  Nut: its failed releases were tilted nuts,
    released with the handle pointing away, near the arm's full extension (docs, round 15);
    turned at 1.0 (0.5 rad a step) the handle slipped out of the fingers (round 15); at 0.3
    ten seeds placed 192 of 200 held-out nuts against fix 21's 177 (round 16, fix 25)."""

    def __post_init__(self):
        Pessimism(self.eval_pessimism, self.eval_stay, self.eval_stay_phases,  # validates them when the spec is made
                  self.eval_pessimism_by, self.eval_transition_by)
        for key, named in (("eval_stay_phases", self.eval_stay_phases or ()),
                           ("eval_pessimism_by", [p for p, _ in self.eval_pessimism_by]),
                           ("eval_transition_by", [p for p, _ in self.eval_transition_by])):
            if unknown := sorted(set(named) - set(self.phases)):
                raise ConfigurationError(f"task {self.name!r}: {key} names {unknown}, not among its phases "
                                         f"{list(self.phases)}")
        for key in ("place_y", "place_z"):
            if (edges := getattr(self, key)) and ("place" not in self.phases or list(edges) != sorted(set(edges))):
                raise ConfigurationError(f"task {self.name!r}: {key} must be increasing edges of a place phase, "
                                         f"got {edges!r} (phases {list(self.phases)})")
        if isinstance(self.raise_height, bool) or not 0.0 < self.raise_height < 0.5:
            raise ConfigurationError(f"task {self.name!r}: raise_height is the lift's rise in (0, 0.5) m above the "
                                     f"table column, got {self.raise_height!r}")
        if not 0.0 <= self.turn_handle <= 1.0:
            raise ConfigurationError(f"turn_handle must lie in [0, 1] (a normalized command), got {self.turn_handle!r}")
        if list(self.reach_speed) != sorted(set(self.reach_speed)) or any(e <= 0 for e in self.reach_speed):
            raise ConfigurationError(f"task {self.name!r}: reach_speed must be increasing positive edges (m/s), "
                                     f"got {self.reach_speed!r}")
        if isinstance(self.reach_rest, bool) or not 0.0 <= self.reach_rest < 1.0 or (self.reach_rest and self.reach_speed):
            raise ConfigurationError(f"task {self.name!r}: reach_rest is a hand-speed edge in [0, 1) m/s, not with "
                                     f"reach_speed, got {self.reach_rest!r} (reach_speed {self.reach_speed!r})")
        reach_edges_z(self.reach_top)  # validates it
        if self.transport_y and "transport" not in self.phases:
            raise ConfigurationError(f"task {self.name!r} has no transport phase for transport_y {self.transport_y!r}")
        if self.transport_horizon != 30 and ("transport" not in self.phases or isinstance(self.transport_horizon, bool)
                                             or not isinstance(self.transport_horizon, int) or self.transport_horizon < 1):
            raise ConfigurationError(f"task {self.name!r}: transport_horizon is a step count >= 1 of its transport "
                                     f"phase, got {self.transport_horizon!r} (phases {list(self.phases)})")
        if not 0.0 <= self.lift_brake < 1.0:
            raise ConfigurationError(f"task {self.name!r}: lift_brake is an xy speed in [0, 1) m/s, got {self.lift_brake!r}")
        if self.lift_cmd and (list(self.lift_cmd) != sorted(set(self.lift_cmd)) or not -1 < self.lift_cmd[0] <= self.lift_cmd[-1] < 1):
            raise ConfigurationError(f"task {self.name!r}: lift_cmd must be increasing gripper-command edges in (-1, 1), "
                                     f"got {self.lift_cmd!r}")
        if (self.lift_close is not None or self.lift_close_hold or self.lift_close_cap or self.lift_fingers or self.lift_offset
                or self.lift_cmd):
            d = LiftDiscretizer(close_in_place=self.lift_close, close_hold_gain=self.lift_close_hold,  # validates them
                                finger_rate_edges=self.lift_fingers, xy_offset_edges=self.lift_offset,
                                edges_cmd=self.lift_cmd or LiftDiscretizer.edges_cmd)
            if self.lift_close_cap:  # no spec of TASKS sets it: LiftPhase, defined below, exists by then
                LiftPhase(d=d, close_cap=True)
        if self.lift_hold_grip:  # no spec of TASKS sets it: phases_for, defined below, exists by then
            if "lift" not in self.phases:
                raise ConfigurationError(f"task {self.name!r} has no lift phase for lift_hold_grip {self.lift_hold_grip!r}")
            phases_for(self)  # LiftPhase checks it is an edge of the object-height axis
        for moves in ("diagonal", "descend"):
            if bad := sorted(set(getattr(self, moves)) - (set(self.phases) & {"reach", "transport", "place"})):
                raise ConfigurationError(f"task {self.name!r}: {moves} names {bad}, not among its phases that move "
                                         f"the hand in xy ({[p for p in self.phases if p != 'lift']})")
        if isinstance(self.reach_moved, bool) or not 0.0 <= self.reach_moved < 0.5 or (
                self.reach_moved and (self.retry or self.phases[0] != "reach")):
            raise ConfigurationError(f"task {self.name!r}: reach_moved is a distance in [0, 0.5) m that fails a first "
                                     f"phase reach, not with retry; got {self.reach_moved!r} (phases "
                                     f"{list(self.phases)}, retry {self.retry}; Can's default is 0.01 since "
                                     "round 48: with retry give --reach-moved 0)")
        if self.reach_frame not in REACH_FRAMES or (self.reach_frame == "handle" and self.name != "nut"):
            raise ConfigurationError(f"task {self.name!r}: reach_frame is one of {list(REACH_FRAMES)}, handle for "
                                     f"Nut only (its goal feature gives the handle's axis); got {self.reach_frame!r}")
        if isinstance(self.reach_yaw, bool) or not 0.0 <= self.reach_yaw < np.pi / 2 or (self.reach_yaw and not self.servo_yaw):
            raise ConfigurationError(f"task {self.name!r}: reach_yaw is a yaw-error edge in [0, pi/2) rad of a task that "
                                     f"servoes the hand's yaw (Nut), got {self.reach_yaw!r} (servo_yaw {self.servo_yaw})")
        if self.place_commit is not None and (not isinstance(self.place_commit, bool) or "place" not in self.phases):
            raise ConfigurationError(f"task {self.name!r}: place_commit is on or off (a bool) of a place phase, got "
                                     f"{self.place_commit!r} (phases {list(self.phases)})")
        for f in ("centre_commit", "release_commit"):  # Nut's commitments of its place
            if not isinstance(v := getattr(self, f), bool) or (v and self.name != "nut"):
                raise ConfigurationError(f"task {self.name!r}: {f} is on or off (a bool) of the place that centres "
                                         f"the object before its release (Nut's), got {v!r}")
        if self.centre_height not in CENTRE_HEIGHTS or (self.centre_height != "held" and self.name != "nut"):
            raise ConfigurationError(f"task {self.name!r}: centre_height is one of {list(CENTRE_HEIGHTS)}, goal for "
                                     f"the place that centres the object before its release (Nut's); got {self.centre_height!r}")
        if isinstance(self.place_floor, bool) or not -0.06 <= self.place_floor <= 0.0 or \
                (self.place_floor and self.name != "nut"):
            raise ConfigurationError(f"task {self.name!r}: place_floor is a height below the goal in [-0.06, 0] (m; 0: "
                                     f"off) of the place that centres the object (Nut's), got {self.place_floor!r}")
        if self.place_grip is not None and (isinstance(self.place_grip, bool) or not 0.0 <= self.place_grip <= 1.0
                                            or "place" not in self.phases):
            raise ConfigurationError(f"task {self.name!r}: place_grip is a gripper command in [0, 1] of a place phase, "
                                     f"got {self.place_grip!r} (phases {list(self.phases)})")
        if self.authors_episode and self.retry:
            raise ConfigurationError(f"task {self.name!r}: authors_episode and retry are two different episodes "
                                     "(the authors' has no reset within it); choose one")
        if self.turn_handle > 0 and not self.servo_yaw:
            raise ConfigurationError(f"task {self.name!r}: turn_handle needs servo_yaw (OSC_POSE turns the hand)")

    @property
    def authors(self) -> AuthorsEpisode | None:
        """The authors' evaluation episode of this task with ``authors_episode``, else None (ours)."""
        return AUTHORS_EPISODE[self.name] if self.authors_episode else None

    @property
    def commits(self) -> bool:
        """Whether place's release commits: ``place_commit``, or where None the task's own (Nut)."""
        return self.name == "nut" if self.place_commit is None else self.place_commit

    @property
    def pessimism(self) -> Pessimism:
        """The evaluation models' lower bounds (``eval_pessimism``, ``eval_stay``, ``eval_stay_phases``,
        ``eval_pessimism_by``, ``eval_transition_by``)."""
        return Pessimism(self.eval_pessimism, self.eval_stay, self.eval_stay_phases, self.eval_pessimism_by,
                         self.eval_transition_by)


REACH_FRAMES = ("world", "handle")
"""``TaskSpec.reach_frame``'s values."""

CENTRE_HEIGHTS = ("held", "goal")
"""``TaskSpec.centre_height``'s values."""

NUT_PEG_XY = (0.23, -0.10)
"""The round peg's (peg2's) xy in NutAssemblyRound's arena (m, fixed; tests/test_robosuite_sim.py): Nut's goal
feature is it shifted by handle minus the nut's centre (``TaskEnv.feature_vector``), so goal xy minus it is the
handle's axis (``handle_axis``)."""


TASKS = {
    "lift": TaskSpec("lift", "Lift", ("reach", "lift"), 0.04),
    "stack": TaskSpec("stack", "Stack", ("reach", "lift", "place"), 0.04, 0.045, eval_pessimism=0.0, frontier=False),
    "nut": TaskSpec("nut", "NutAssemblyRound", ("reach", "lift", "place"), 0.08, 0.17, servo_yaw=True,
                    turn_handle=0.3, eval_stay=3, eval_stay_phases=("place",)),
    "can": TaskSpec("can", "PickPlaceCan", ("reach", "lift", "transport", "place"), 0.20, 0.20,
                    eval_stay=3, eval_stay_phases=("place",), lift_close=-0.25, lift_close_hold=2.0, reach_top=0.02,
                    transport_horizon=45, reach_moved=0.01, place_grip=0.2, diagonal=("place",)),
}


def yaw_error(hand_yaw, target_yaw) -> float:
    """``target_yaw - hand_yaw`` wrapped into [-pi/2, pi/2) (the parallel gripper is symmetric)."""
    return float((target_yaw - hand_yaw + np.pi / 2) % np.pi - np.pi / 2)


def yaw_servo(hand_yaw, target_yaw, gain: float = 0.5) -> float:
    """Normalized z-rotation command turning the hand's yaw onto ``target_yaw`` modulo pi:
    the ``yaw_error`` over ``gain`` (OSC_POSE's 0.5 rad per unit command), clipped to [-1, 1]."""
    return float(np.clip(yaw_error(hand_yaw, target_yaw) / gain, -1.0, 1.0))


def handle_turn(handle_yaw, limit: float, gain: float = 0.5) -> float:
    """Normalized z-rotation command turning a handle whose axis (nut centre -> handle)
    points into the +x half-plane onto the nearer of +-pi/2, clipped to [-limit, limit];
    0 once it points sideways or back (``TaskSpec.turn_handle``)."""
    if np.cos(handle_yaw) <= 0:
        return 0.0
    return float(np.clip((np.copysign(np.pi / 2, handle_yaw) - handle_yaw) / gain, -limit, limit))


def handle_axis(F, origin) -> np.ndarray:
    """Unit xy rows: the handle's axis (the nut's centre -> the handle) of feature rows ``F``, read from
    the goal feature as goal xy minus ``origin`` (``NUT_PEG_XY``; 6 cm long for a nut lying flat).  Where
    it is under 1 cm long the nut stands on its edge (tilted over 80 degrees: seen in place, a nut hung on
    the peg) and has no yaw; there the axis is the world's x, so the frame is the world's.  Refused, naming
    the first row, where the goal feature is not a number."""
    u = np.atleast_2d(F)[:, GOAL][:, :2] - np.asarray(origin, dtype=np.float64)
    if (bad := ~np.isfinite(u).all(axis=1)).any():
        i = int(np.argmax(bad))
        raise ConfigurationError(f"the handle's axis cannot be read at feature row {i}: its goal xy is "
                                 f"{np.atleast_2d(F)[i, GOAL][:2].tolist()} (a handle frame needs Nut's goal feature)")
    n = np.linalg.norm(u, axis=1)
    flat = n >= 0.01
    return np.where(flat[:, None], u / np.where(flat, n, 1.0)[:, None], [1.0, 0.0])


def in_frame(F, u) -> np.ndarray:
    """Feature rows ``F`` with the hand's xy position turned about the grasp point by minus the yaw of
    the unit rows ``u``: the hand's offset in the frame whose x axis is ``u`` (``ReachPhase.frame_origin``).
    The other columns as they are (reach reads the hand's velocity only as a speed)."""
    F = np.array(np.atleast_2d(F), dtype=np.float64)
    c, s = u[:, 0], u[:, 1]
    o = F[:, OBJ.start:OBJ.start + 2]
    x, y = (F[:, HAND.start:HAND.start + 2] - o).T
    F[:, HAND.start:HAND.start + 2] = o + np.column_stack([c * x + s * y, c * y - s * x])
    return F


# ------------------------------------------------------------- phases
class _Phase:
    """Common interface: cells(F), n_cells, n_actions, command(a, F, ctx), reward(F, F2, succ2),
    goal(F, succ) (bool per row: the phase is done), terminal_cells(), abort(F, ctx),
    executed(a, F, ctx) (the action sent and recorded for the chosen a), horizon,
    task_reward (the bonus its reward pays on its goal), done_cell (the absorbing cell that
    successful transitions enter, or None), fail_cell (the absorbing cell that transitions
    moving the object more than ``fail_moved`` from its reset position enter, or None: the
    first phase only), hold_yaw (``TaskEnv.step``'s yaw servo off)."""

    horizon = 25
    done_cell: int | None = None
    fail_cell: int | None = None
    fail_moved: float | None = None
    fail_plane = False
    hold_yaw = False

    def terminal_cells(self) -> tuple:
        raise NotImplementedError  # every phase names the cells its goal test holds in

    def dead_cells(self) -> tuple:
        """The cells the phase's model has no actions in: its terminal cells and its fail cell."""
        return tuple(self.terminal_cells()) + (() if self.fail_cell is None else (self.fail_cell,))

    def abort(self, F, ctx) -> bool:
        return False

    def start(self, F, ctx) -> None:
        pass

    def executed(self, a: int, F, ctx) -> int:
        return a


@dataclass(frozen=True)
class ReachPhase(_Phase):
    d: ReachDiscretizer = field(default_factory=ReachDiscretizer)
    horizon: int = 60
    name: str = "reach"
    fail_moved: float | None = None
    """Not None (``TaskSpec.reach_moved``): the reach fails when the object lies more than this (m)
    from its reset position, the authors' Can failure criterion: the episode ends (``reach_moved``,
    ``run_task_episode``) and the model's transitions that moved it enter ``fail_cell``, absorbing
    and worth 0, so the optimum pays for a push with the reached goal's value."""
    fail_plane: bool = False
    """With ``fail_moved``: the distance measured in the table's plane (x, y) only (``pushed``), for an
    object that falls straight down after the reset (not ``AT_REST_AT_RESET``); False: in space."""
    frame_origin: tuple[float, float] | None = None
    """Not None (``TaskSpec.reach_frame`` ``handle``): the phase sees the features in the handle's frame
    (``in_frame``, the axis ``handle_axis`` of this origin) and its moves, that frame's, are turned into the
    world's by the handle's yaw; None: the world's frame."""

    grid = property(lambda s: s.d.grid)
    n_cells = property(lambda s: s.d.n_cells + (s.fail_moved is not None))
    fail_cell = property(lambda s: None if s.fail_moved is None else s.d.n_cells)  # type: ignore[assignment]
    n_actions = property(lambda s: s.d.n_actions)
    task_reward = property(lambda s: s.d.task_reward)

    def explore_prior(self):
        """``loop.reach_prior`` of the discretizer, the fail cell (terminal) staying where it is."""
        from .loop import reach_prior

        kind, c2, rew = reach_prior(self.d)
        if self.fail_cell is None:
            return kind, c2, rew
        return kind, np.vstack([c2, np.full((1, c2.shape[1]), self.fail_cell)]), np.vstack([rew, np.zeros((1, rew.shape[1]))])

    def local(self, F) -> np.ndarray:
        """Feature rows ``F`` in the phase's frame (``frame_origin``)."""
        F = np.atleast_2d(F)
        return F if self.frame_origin is None else in_frame(F, handle_axis(F, self.frame_origin))

    def cells(self, F):
        return self.d.cells(self.local(F))

    def command(self, a, F, ctx):
        cmd = self.d.command(a)
        if self.frame_origin is not None:
            (c, s), = handle_axis(F, self.frame_origin)
            cmd[:2] = c * cmd[0] - s * cmd[1], s * cmd[0] + c * cmd[1]
        return cmd

    def action_name(self, a):
        return self.d.action_name(a)

    def reward(self, F, F2, succ2):
        return self.d.reward(self.local(F), self.local(F2))

    def goal(self, F, succ=None):
        return self.d.is_goal(self.local(F))

    def terminal_cells(self):
        return (self.d.goal_cell,)


@dataclass(frozen=True)
class RaiseDiscretizer(LiftDiscretizer):
    """The lift MDP with the interface ``raised`` (object above ``raise_height`` over the
    table column) instead of Lift's success; the object-height edges contain the threshold,
    so ``raised`` is a union of cells (terminal).  For ``raise_height`` 0.04 it is Lift's."""

    raise_height: float = 0.04

    def __post_init__(self):
        super().__post_init__()
        if self.raise_height not in self.edges_zo:
            object.__setattr__(self, "edges_zo", tuple(sorted(set(self.edges_zo) | {self.raise_height})))

    def success_height(self) -> float:
        return self.raise_height


def raise_edges(h: float) -> tuple[float, ...]:
    """Lift's object-height edges below ``h``, then 2 cm steps from 0.06 up to ``h`` (the can
    is raised 14 cm from rest: one 10 cm bin hid all progress; measured, see docs)."""
    base = {0.012, 0.026, 0.032, 0.04, 0.06}
    steps = {round(x, 3) for x in np.arange(0.08, h - 1e-9, 0.02)}
    return tuple(sorted({e for e in base | steps if e < h} | {h}))


@dataclass(frozen=True)
class LiftPhase(_Phase):
    d: LiftDiscretizer = field(default_factory=RaiseDiscretizer)
    horizon: int = 25
    xy_abort: float = 0.03
    last: bool = False
    """Lift is the last phase (task Lift): its goal is robosuite's success."""
    brake_speed: float = 0.0
    """> 0: while the hand's xy speed is at or above this at the lift's start (at most
    ``brake_steps`` steps), ``hold0/open`` is executed and recorded whatever the policy chose,
    its hold point the hand itself: robosuite OSC's zero command, which damps the hand; the
    hold point is then where it stopped.  Can's training lifts lost the can within 6 steps
    0.9% of the time from below 0.03 m/s, 5.6-12.3% from above 0.06 (docs, round 20)."""
    close_cap: bool = False
    """The height an in-place close is held at (``LiftDiscretizer.close_hold_gain``) is the lower
    of the hand's height where the run of closes began and at the lift's start
    (``TaskSpec.lift_close_cap``): fix 33's remaining aborts closed 1.1-1.8 cm above the grasp
    point after an ``up1/open`` (docs, round 23)."""
    brake_steps: int = 4
    hold_grip: float = 0.0
    """> 0: while the object is at least this high above the table column (an edge of the
    object-height axis, so the rule is a function of the cell), an ``x/open`` is executed and
    recorded as ``x/close`` (``TaskSpec.lift_hold_grip``): the lift never loosens a grip that
    holds the object up.  Can's training lifts with the can 2 cm or more above rest dropped it
    (by over 1 cm in a step) after 3.7% of ``up1/open`` steps against 0.8% of ``up1/close``
    (docs, round 42).  The explorer never picks the opens it replaces (``blocked_actions``):
    before that fix, seed 40's training lifts ran out the horizon 201 times against 123."""
    name: str = "lift"

    def __post_init__(self):
        if self.close_cap and not self.d.close_hold_gain:
            raise ConfigurationError("LiftPhase close_cap (TaskSpec.lift_close_cap) caps the height close_hold_gain "
                                     f"(TaskSpec.lift_close_hold) servoes to; its close_hold_gain is {self.d.close_hold_gain!r}")
        if self.hold_grip and self.hold_grip not in self.d.edges_zo:
            raise ConfigurationError(f"LiftPhase hold_grip (TaskSpec.lift_hold_grip) must be an edge of the lift's "
                                     f"object-height axis {self.d.edges_zo}, got {self.hold_grip!r}")

    grid = property(lambda s: s.d.grid)
    n_cells = property(lambda s: s.d.n_cells)
    n_actions = property(lambda s: s.d.n_actions)
    task_reward = property(lambda s: s.d.task_reward)

    def cells(self, F):
        return self.d.cells(F)

    def start(self, F, ctx):
        ctx["hold_xy"] = np.asarray(F)[0:2].copy()
        ctx["braked"] = 0 if self.brake_speed > 0 else None
        ctx["start_z"] = float(np.asarray(F)[2])
        ctx.pop("close_z", None)

    def executed(self, a, F, ctx):
        """``hold0/open`` at the hand while braking (``brake_speed``); ``x/close`` for an
        ``x/open`` while the object is ``hold_grip`` or more above the table column; else a."""
        a = self._braked(a, F, ctx)
        ng = len(self.d.grip_moves)
        if self.hold_grip and self.d.grip_moves[a % ng] < 0:
            F = np.asarray(F)
            if F[5] - F[TABLE] >= self.hold_grip:
                return a - a % ng + self.d.grip_moves.index(max(self.d.grip_moves))
        return a

    def blocked_actions(self):
        """(cell, action) mask of the pairs never executed as chosen (``hold_grip``'s opens in the
        cells where the object is that high), or None: the explorer never picks them."""
        if not self.hold_grip:
            return None
        zo = np.unravel_index(np.arange(self.n_cells), self.grid.shape)[0]
        held = zo >= self.d.edges_zo.index(self.hold_grip) + 1
        opens = np.asarray(self.d.grip_moves)[np.arange(self.n_actions) % len(self.d.grip_moves)] < 0
        return held[:, None] & opens[None, :]

    def _braked(self, a, F, ctx):
        k = ctx.get("braked")
        if k is None:
            return a
        ctx["hold_xy"] = np.asarray(F)[0:2].copy()
        if k < self.brake_steps and hand_speed(F, 2, "brake_speed")[0] >= self.brake_speed:
            ctx["braked"] = k + 1
            return self.d.z_moves.index(0.0) * len(self.d.grip_moves) + self.d.grip_moves.index(-1.0)
        ctx["braked"] = None
        return a

    def command(self, a, F, ctx):
        """The discretizer's command; ``close_z``: the hand's height where the current run of
        in-place closes began (``LiftDiscretizer.close_hold_gain``), with ``close_cap`` at most
        the height at the lift's start."""
        if self.d.closing_in_place(a, F):
            z = float(np.asarray(F)[2])
            ctx.setdefault("close_z", min(z, ctx.get("start_z", z)) if self.close_cap else z)
        else:
            ctx.pop("close_z", None)
        return self.d.command(a, F, ctx.get("hold_xy"), ctx.get("close_z"))

    def action_name(self, a):
        return self.d.action_name(a)

    def reward(self, F, F2, succ2):
        F, F2 = np.atleast_2d(F), np.atleast_2d(F2)
        r = np.abs(F[:, 2] - F[:, 5]) - np.abs(F2[:, 2] - F2[:, 5]) + (F2[:, 2] - F[:, 2])
        return r + self.d.task_reward * self.d.is_success(F2)

    def goal(self, F, succ=None):
        return self.d.is_success(F)

    def terminal_cells(self):
        return self.d.success_cells()

    def lost(self, F) -> np.ndarray:
        """Per feature row: the hand more than ``xy_abort`` from the object in xy (the abort)."""
        return hand_object_xy(F) > self.xy_abort

    def abort(self, F, ctx):
        return bool(self.lost(F)[0])


def _moves(mags, gripper):
    """``discretize.axis_moves`` with the gripper command."""
    return [np.r_[v, gripper] for v in axis_moves(mags)]


def _extras(d, gripper) -> list[np.ndarray]:
    """``discretize.extra_moves`` at discretizer d's first magnitude (``d.diagonal``, ``d.descend``)
    with the gripper command, appended after d's other actions, which keep their indices."""
    return [np.r_[v, gripper] for v in extra_moves(d.magnitudes[0], d.diagonal, d.descend)]


def _move_name(v):
    if not np.any(v[:3]):
        return "open" if v[3] < 0 else "stay"
    return move_name(v)


@dataclass(frozen=True)
class TransportDiscretizer(_Phase):
    """M_t (Can): state the hand position p_r (absolute, m), actions hand displacements
    with the gripper held closed, reward y' - y (+ ``task_reward`` on ``crossed``);
    ``crossed`` = hand y > ``cross_y`` (the table's centre line, 0.03), a union of cells.
    Abort (failure) when the object leaves the hand (> ``drop_dist``)."""

    edges_x: tuple[float, ...] = (0.0, 0.1, 0.2)
    edges_y: tuple[float, ...] = (-0.3, -0.2, -0.1, -0.03, 0.03)
    edges_z: tuple[float, ...] = (0.95, 1.0, 1.05, 1.1, 1.2)
    magnitudes: tuple[float, ...] = (1.0, 0.5)
    diagonal: bool = False
    """Add the xy diagonals (``_extras``; ``TaskSpec.diagonal``)."""
    descend: bool = False
    """Add the descending moves (``_extras``; ``TaskSpec.descend``)."""
    cross_y: float = 0.03
    task_reward: float = 10.0
    drop_dist: float = 0.06
    horizon: int = 30
    name: str = "transport"

    def __post_init__(self):
        if list(self.edges_y) != sorted(set(self.edges_y)) or self.cross_y not in self.edges_y:
            raise ConfigurationError(f"transport's y edges must increase and contain cross_y {self.cross_y:g} "
                                     f"(crossed is then a union of cells), got {self.edges_y!r}")

    @property
    def grid(self):
        return Grid((self.edges_x, self.edges_y, self.edges_z), ("x", "y", "z"))

    n_cells = property(lambda s: s.grid.n_cells)

    @property
    def moves(self):
        return np.asarray(_moves(self.magnitudes, 1.0) + _extras(self, 1.0))

    n_actions = property(lambda s: len(s.moves))

    def action_name(self, a):
        return _move_name(self.moves[a])

    def cells(self, F):
        return self.grid.cells(np.atleast_2d(F)[:, HAND])

    def command(self, a, F, ctx):
        return self.moves[int(a)].copy()

    def reward(self, F, F2, succ2):
        F, F2 = np.atleast_2d(F), np.atleast_2d(F2)
        return F2[:, 1] - F[:, 1] + self.task_reward * self.goal(F2)

    def goal(self, F, succ=None):
        return np.atleast_2d(F)[:, 1] > self.cross_y

    def terminal_cells(self):
        b = self.grid.unravel(np.arange(self.n_cells))
        lo = np.concatenate([[-np.inf], np.asarray(self.edges_y)])[b[:, 1]]
        return tuple(np.flatnonzero(lo >= self.cross_y).tolist())

    def abort(self, F, ctx):
        F = np.asarray(F)
        return bool(np.linalg.norm(F[0:3] - F[3:6]) > self.drop_dist)

    nominal_gain: float = 0.04

    def nominal_prior(self):
        """Exploration prior for unsampled pairs: the hand moves by ``nominal_gain`` x command
        from the cell centre; reward y' - y (+ task reward on crossing)."""
        c = self.grid.center(np.arange(self.n_cells))
        nxt = c[:, None, :] + self.nominal_gain * self.moves[None, :, :3]
        c2 = self.grid.cells(nxt.reshape(-1, 3)).reshape(self.n_cells, self.n_actions)
        rew = nxt[:, :, 1] - c[:, None, 1] + self.task_reward * (nxt[:, :, 1] > self.cross_y)
        return ("nominal", c2, rew)


@dataclass(frozen=True)
class PlaceDiscretizer(_Phase):
    """M_p: state the object - goal offset (3 axes, nonuniform, fine near 0), the finger
    width and the gripper's accumulated command (the hand is the object while holding:
    the hand - object offset is dropped); actions hand displacements with the gripper
    closed, plus ``open`` (Delta w: no motion, gripper -1).  Reward ||d|| - ||d'|| plus
    ``task_reward`` on robosuite's success (the last phase: its goal is the task's success).
    Abort when the object fell (below ``fall_z`` over the table) without success."""

    edges_xy: tuple[float, ...] = (-0.10, -0.05, -0.02, -0.01, 0.01, 0.02, 0.05, 0.10)
    edges_z: tuple[float, ...] = (-0.06, -0.03, -0.01, 0.01, 0.03, 0.08)
    edges_y: tuple[float, ...] = ()
    """The y axis's edges where they differ from ``edges_xy`` (() : ``edges_xy``).  Can: a y edge
    at bin 2's divider wall (``TaskSpec.place_y``; docs, round 37)."""
    edges_w: tuple[float, ...] = (0.075,)
    edges_cmd: tuple[float, ...] = (0.0,)
    magnitudes: tuple[float, ...] = (1.0, 0.3)
    diagonal: bool = False
    """Add the xy diagonals (``_extras``, after ``open``; ``TaskSpec.diagonal``)."""
    descend: bool = False
    """Add the descending moves (``_extras``, after ``open`` and the diagonals; ``TaskSpec.descend``)."""
    grip: float | None = None
    """The gripper command the closed-grip commands hold (``carry``; ``TaskSpec.place_grip``); None: +1."""
    task_reward: float = 10.0
    fall_z: float = 0.02
    horizon: int = 30
    name: str = "place"

    @property
    def grid(self):
        return Grid((self.edges_xy, self.edges_y or self.edges_xy, self.edges_z, self.edges_w, self.edges_cmd),
                    ("dx", "dy", "dz", "w", "cmd"))

    done_cell = property(lambda s: s.grid.n_cells)
    """The absorbing cell every successful transition enters (terminal): without it the
    success reward could be collected again from the cell the object lands in, and the
    solved policy cycled through rarely sampled pairs valued far above the task reward
    (measured on Can: values ~47 for a reward of 10; see docs)."""
    n_cells = property(lambda s: s.grid.n_cells + 1)

    @property
    def moves(self):
        return np.asarray(_moves(self.magnitudes, 1.0) + [np.array([0.0, 0.0, 0.0, -1.0])] + _extras(self, 1.0))

    n_actions = property(lambda s: len(s.moves))

    @property
    def still(self):
        """Bool per action: no hand motion, i.e. ``open`` (the release)."""
        return ~np.any(self.moves[:, :3], axis=1)

    def action_name(self, a):
        return _move_name(self.moves[a])

    def offset(self, F):
        F = np.atleast_2d(F)
        return F[:, OBJ] - F[:, GOAL]

    def cells(self, F):
        F = np.atleast_2d(F)
        return self.grid.cells(np.column_stack([self.offset(F), F[:, W], F[:, CMD]]))

    def start(self, F, ctx):
        for k in ("release_at", "centre_z", "centring", "releasing"):
            ctx.pop(k, None)

    def command(self, a, F, ctx):
        """Action a's command.  ``open`` (no move): first, with ``centre_xy`` > 0, up to
        ``centre_steps`` centring steps a phase (grip closed); then, with ``release_hold_gain``
        > 0, the hand is servoed to where the current run of ``open`` began.  With
        ``hold_open``, every action after the first release of the phase keeps the gripper
        opening; before it, with ``floor_z``, a move lowers the object no lower than it."""
        m = self.moves[int(a)].copy()
        F = np.asarray(F)
        if not np.any(m[:3]):
            if "release_at" not in ctx and self._centring(F, ctx):
                e = self.offset(F)[0]
                dz = -e[2] if self.centre_to_goal else ctx.setdefault("centre_z", F[HAND][2]) - F[HAND][2]
                return self.carry(np.r_[np.clip(self.centre_gain * np.r_[-e[:2], dz] / 0.05, -1.0, 1.0), 1.0], F)
            at = ctx.setdefault("release_at", F[HAND].copy())
            if self.release_hold_gain > 0:
                m[:3] = np.clip(self.release_hold_gain * (at - F[HAND]) / 0.05, -1.0, 1.0)
        elif self.hold_open and "release_at" in ctx:
            m[3] = -1.0
        else:
            ctx.pop("release_at", None)
            ctx.pop("centre_z", None)
            if self.floor_z and m[2] < 0:
                m[2] = max(m[2], min(0.0, (self.floor_z - self.offset(F)[0, 2]) / 0.05))
        return self.carry(m, F)

    def carry(self, m, F):
        """Command ``m`` with its closing gripper channel (+1) a step of robosuite's accumulated
        command toward ``grip``: its sign, 0 (hold) within 0.1 of it; unchanged where ``grip`` is None."""
        if self.grip is None or m[3] <= 0:
            return m
        e = self.grip - float(np.asarray(F).reshape(-1)[CMD])
        return np.r_[m[:3], 0.0 if abs(e) < 0.1 else np.sign(e)]

    def executed(self, a, F, ctx):
        """``open`` for any choice once a centring step began and the release has not (``centre_commits``), or
        once the release began while the fingers are not wider than ``edges_w[-1]``, for at most
        ``release_steps`` choices (``release_commits``); else a."""
        if (self.centre_commits and ctx.get("centring", 0) and "release_at" not in ctx) or self._releasing(F, ctx):
            return int(np.flatnonzero(self.still)[0])
        return a

    def _releasing(self, F, ctx) -> bool:
        """Whether this choice falls in the release's commitment (``release_commits``), counting it."""
        if not self.release_commits or "release_at" not in ctx or ctx.get("releasing", 0) >= self.release_steps \
                or np.asarray(F).reshape(-1)[W] > self.edges_w[-1]:
            return False
        ctx["releasing"] = ctx.get("releasing", 0) + 1
        return True

    def __post_init__(self):
        if (self.centre_commits or self.centre_to_goal) and self.centre_xy <= 0:
            raise ConfigurationError(f"place: centre_commits and centre_to_goal change a centring that is off "
                                     f"(centre_xy {self.centre_xy!r})")

    def _centring(self, F, ctx) -> bool:
        """Whether this ``open`` is a centring step (``centre_xy``), counting it."""
        if self.centre_xy <= 0 or ctx.get("centring", 0) >= self.centre_steps \
                or np.hypot(*self.offset(F)[0, :2]) < self.centre_xy:
            return False
        ctx["centring"] = ctx.get("centring", 0) + 1
        return True

    def reward(self, F, F2, succ2):
        d0 = np.linalg.norm(self.offset(F), axis=1)
        d1 = np.linalg.norm(self.offset(F2), axis=1)
        return d0 - d1 + self.task_reward * np.asarray(succ2, dtype=np.float64)

    def goal(self, F, succ=None):
        return np.asarray(succ, dtype=bool).reshape(-1)

    def terminal_cells(self):
        return (self.done_cell,)

    def abort(self, F, ctx):
        F = np.asarray(F)
        return bool(F[5] < F[TABLE] + self.fall_z)

    hold_open: bool = False
    """Once ``open`` has been commanded in the phase, the moves keep the gripper opening
    instead of closing it again.  Nut: the released nut needs several steps to slide down
    the peg, and re-closing on the handle stopped it (0 successes in 274 training episodes,
    21 of them opening inside the release box).  The commitment is the first ``open``, not
    the gripper command's sign (as first built): the gripper command moves 0.2 per step, so
    ``open`` from a closed grip took 5 steps to reach 0, the hand drifted out of the release
    cell on 21% of those steps and the moves there re-closed the grip (traced: 8 of 10
    evaluation failures of seed 4 at 30k); and 5% of Nut's place phases began with the
    command still below 0 (the nut is raised while the gripper closes), where the moves
    opened a grip that had never been released.  The moves after the release are recorded
    as moves: while the gripper command is still above 0 (5 steps) they are samples of the
    closed-grip cells' moves too (0.3-1% of them; one made a value trap at a checkpoint:
    docs, round 14); executing and recording them as ``open`` (fix 22) placed fewer
    held-out nuts on ten seeds (162 / 200 against 177): not kept."""
    release_hold_gain: float = 0.0
    """> 0: ``open`` servos the hand to the release point (as Lift's ``xy_hold_gain``):
    with command 0 robosuite's OSC drifts (Nut: 90th percentile 6.5 mm per ``open`` step
    in z, measured on seed 4's 30k samples)."""
    centre_xy: float = 0.0
    """> 0: ``open`` first centres the object over the goal, grip closed: while its xy
    offset is at least ``centre_xy`` (and for at most ``centre_steps`` steps a phase) the
    command servoes the hand to cancel the offset, gain ``centre_gain`` over OSC's 5 cm per
    unit command, the height held where that ``open`` began; then it releases as before.
    Nut: scripted releases at the goal height placed the nut 12 / 11 / 8 of 12 on the axis, 5
    mm and 1 cm off it (round 11), and the trained runs released 4.5-12 mm off (round 10);
    with centring 12 / 12 / 12 (round 12).  Trained only with ``hold_yaw`` (fix 21)."""
    centre_gain: float = 4.0
    centre_steps: int = 8
    centre_to_goal: bool = False
    """With ``centre_xy``: the centring steps servo the object to the goal's height too, instead of holding
    the height where that ``open`` began (``TaskSpec.centre_height`` goal; round 55).  Traced (round 55): a
    nut lowered onto the peg's top 4-5 mm off the axis (3.2 cm below the goal, the handle 8 mm above the
    peg) did not move as the centring moved the hand, and its release there left it beside the peg."""
    release_commits: bool = False
    """Once the phase's release began, every choice is executed (and recorded) as ``open`` while the fingers
    are not wider than ``edges_w[-1]``, for at most ``release_steps`` choices (``TaskSpec.release_commit``;
    round 56)."""
    release_steps: int = 12
    floor_z: float = 0.0
    """< 0: before the phase's release, a move's -z command is raised to at most lower the object to the
    goal's height + ``floor_z`` at OSC's nominal 5 cm per unit command (``TaskSpec.place_floor``; round 56).
    0: off."""
    centre_commits: bool = False
    """With ``centre_xy``: the phase's first centring step commits the release.  Every later choice is
    executed (and recorded) as ``open`` until the release begins, so the centring runs on to its end
    (the offset under ``centre_xy``, or ``centre_steps`` steps) and the object is released.  Without
    it the policy may move between centring steps, and the cell does not show how many of the phase's
    ``centre_steps`` are left (``TaskSpec.centre_commit``; round 55)."""
    nominal_gain: float = 0.04
    release_box: tuple[float, float] = (0.015, 0.03)
    """Prior only: ``open`` is valued ``task_reward`` where the cell centre is within
    (xy, z) of the goal, -0.5 elsewhere."""
    hold_yaw: bool = False
    """With ``TaskSpec.servo_yaw``: the phase's commands hold the hand's yaw (``TaskEnv.step``)
    instead of servoing it onto the handle while the gripper is commanded open.  Nut: the
    servo, meant for the grasp, also turned the hand during the release, the fingers still on
    the handle (a centred nut moved 1 cm off the axis as the hand turned 6 degrees: round
    12).  Held alone it trained worse (round 10); held with ``centre_xy``, seeds 0-4: held-out
    91 / 100 against fix 20's 85, no seed worse (docs, fix 21)."""
    random_open_xy: float | None = None
    """Exploration only: where set, the explorer's random draws (epsilon) include ``open``
    only in cells whose centre is within this xy distance of the goal (``random_actions``).
    Nut, where ``open`` commits the release (``hold_open``): in round 3's runs 24-59% of the
    explore episodes' place phases first opened > 5 cm from the peg axis, and releases
    beyond 5 cm succeeded 3% of the time (342 releases; docs/robosuite_study.md)."""

    def random_actions(self):
        """(cell, action) mask of the explorer's random draws, or None (every action)."""
        if self.random_open_xy is None:
            return None
        n = self.grid.n_cells
        mask = np.ones((n + 1, self.n_actions), dtype=bool)
        still = self.still
        near = np.abs(self.grid.center(np.arange(n))[:, :2]).max(axis=1) < self.random_open_xy
        mask[:n, still] = near[:, None]
        return mask

    def nominal_prior(self):
        """Exploration prior for unsampled pairs (the object moves with the hand: the offset
        moves by ``nominal_gain`` x command from the cell centre, distance reward; ``open``
        see ``release_box``), as ``loop.Explorer``'s reach prior.  With ``hold_open`` the
        moves of a released cell (gripper command below 0, or the fingers in the widest
        width bin) keep the gripper opening and carry nothing: they stay, reward 0.  Nut,
        before (traced on seed 3 of the round-3 runs): the prior moved the released nut to
        the goal, valued the released cells' moves ~7, and the explorer opened the gripper
        7-10 cm short of the peg (``open`` sampled 120 times there, never a success; 48 of
        the 107 exploit episodes of the second half released > 15 mm from the axis)."""
        n, nA = self.grid.n_cells, self.n_actions
        c = self.grid.center(np.arange(n))
        x = np.repeat(c[:, None, :], nA, axis=1)  # (cell, action, axis)
        x[:, :, :3] += self.nominal_gain * self.moves[None, :, :3]
        c2 = np.full((n + 1, nA), self.done_cell, np.int64)
        rew = np.zeros((n + 1, nA))
        c2[:n] = self.grid.cells(x.reshape(n * nA, -1)).reshape(n, nA)
        rew[:n] = np.linalg.norm(c[:, None, :3], axis=2) - np.linalg.norm(x[:, :, :3], axis=2)
        near = (np.abs(c[:, :2]).max(axis=1) < self.release_box[0]) & (np.abs(c[:, 2]) < self.release_box[1])
        still = self.still
        c2[:n, still] = np.where(near, self.done_cell, np.arange(n))[:, None]
        rew[:n, still] = np.where(near, self.task_reward, -0.5)[:, None]
        if self.hold_open:
            free = (c[:, 4] < 0) | (c[:, 3] > self.edges_w[-1])  # released: the moves carry nothing
            c2[:n][np.ix_(free, ~still)] = np.flatnonzero(free)[:, None]
            rew[:n][np.ix_(free, ~still)] = 0.0
        return ("nominal", c2, rew)


WIDE_XY = (-0.30, -0.20, -0.10, -0.05, -0.02, -0.01, 0.01, 0.02, 0.05, 0.10, 0.20, 0.30)
"""Place xy edges for Can: the can crosses the centre line ~0.37 m short of its bin quadrant."""
NUT_XY = (-0.40, *WIDE_XY, 0.40)
"""Place xy edges for Nut: the nut is raised ~0.34 m (x) from the round peg; with the
default +-0.10 edges every place step ran inside one outer bin and ``open`` was tried
there (measured: 0 successes in 181 episodes, see docs)."""


def phases_for(task: str | TaskSpec, **over) -> tuple:
    """The phase objects of a task (defaults; ``over[name]`` replaces one)."""
    spec = TASKS[task] if isinstance(task, str) else task
    out = []
    for i, p in enumerate(spec.phases):
        if p in over:
            out.append(over[p])
        elif p == "reach":
            out.append(ReachPhase(ReachDiscretizer(edges_z=reach_edges_z(spec.reach_top),
                                                   speed_edges=spec.reach_speed or (spec.reach_rest,) * bool(spec.reach_rest),
                                                   include_stay=bool(spec.reach_speed), speed_goal=not spec.reach_rest,
                                                   diagonal="reach" in spec.diagonal,
                                                   descend="reach" in spec.descend,
                                                   yaw_edges=(-spec.reach_yaw, spec.reach_yaw) if spec.reach_yaw else ()),
                                  fail_moved=spec.reach_moved or None, fail_plane=spec.name not in AT_REST_AT_RESET,
                                  frame_origin=NUT_PEG_XY if spec.reach_frame == "handle" else None))
        elif p == "lift":
            h = spec.raise_height
            out.append(LiftPhase(RaiseDiscretizer(edges_zo=raise_edges(h) if h != 0.04 else
                                                  LiftDiscretizer().edges_zo, raise_height=h,
                                                  # Can: a hand still moving pushes the can (fix 17)
                                                  xy_speed_edges=(0.06,) if spec.name == "can" else (),
                                                  close_in_place=spec.lift_close,
                                                  close_hold_gain=spec.lift_close_hold,
                                                  finger_rate_edges=spec.lift_fingers,
                                                  xy_offset_edges=spec.lift_offset,
                                                  edges_cmd=spec.lift_cmd or LiftDiscretizer.edges_cmd),
                                 last=(i == len(spec.phases) - 1), brake_speed=spec.lift_brake,
                                 close_cap=spec.lift_close_cap, hold_grip=spec.lift_hold_grip,
                                 # Can: closing takes ~5 steps, the 0.14 m rise ~7 at 2.2 cm per
                                 # step; 25 cut off training lifts (seed 0, last half of the 40k:
                                 # 106 of 114 lift failures at the horizon; measured, see docs).
                                 # A lift above Nut's 0.08 (Lift raised to Can's 0.20) gets Can's
                                 horizon=40 if spec.name == "can" or h > 0.08 else 25))
        elif p == "transport":
            T = TransportDiscretizer(horizon=spec.transport_horizon, diagonal="transport" in spec.diagonal,
                                     descend="transport" in spec.descend)
            out.append(replace(T, edges_y=spec.transport_y) if spec.transport_y else T)
        elif p == "place":
            # Can: the bin quadrant accepts +-9 cm (x) / +-12 cm (y), and the can starts place
            # ~0.37 m short of it: release prior box 6 cm.  Can and Nut carry ~0.35 m: with
            # horizon 40 the successful place phases took median 33 / 36 steps, max 40 (cut
            # off; seed 0, 25k-30k steps), horizon 60 (measured, see docs)
            P = (PlaceDiscretizer(edges_xy=WIDE_XY, release_box=(0.06, 0.05), horizon=60)
                 if spec.name == "can" else
                 PlaceDiscretizer(edges_xy=NUT_XY, horizon=60, release_hold_gain=2.0,
                                  random_open_xy=0.05, centre_xy=0.002, hold_yaw=True,
                                  centre_commits=spec.centre_commit,
                                  centre_to_goal=spec.centre_height == "goal", floor_z=spec.place_floor,
                                  release_commits=spec.release_commit)
                 if spec.name == "nut" else PlaceDiscretizer())
            out.append(replace(P, edges_y=spec.place_y, edges_z=spec.place_z or P.edges_z,
                               diagonal="place" in spec.diagonal, descend="place" in spec.descend,
                               hold_open=spec.commits, grip=spec.place_grip))
        else:
            raise ConfigurationError(f"unknown phase {p!r} in task {spec.name!r}")
    return tuple(out)


# ------------------------------------------------------------- samples
@dataclass
class TaskSamples:
    """Samples (one per simulator step) of one task: features before/after (16 columns),
    the phase index, the action within the phase, robosuite's success after the step,
    and the episode index (to find phase switches)."""

    F: np.ndarray
    F2: np.ndarray
    phase: np.ndarray
    action: np.ndarray
    success: np.ndarray
    episode: np.ndarray

    KEYS = ("F", "F2", "phase", "action", "success", "episode")

    @classmethod
    def empty(cls):
        return cls(np.zeros((0, N_TASK_FEAT)), np.zeros((0, N_TASK_FEAT)), np.zeros(0, np.int8),
                   np.zeros(0, np.int16), np.zeros(0, bool), np.zeros(0, np.int64))

    def __len__(self):
        return len(self.phase)

    @classmethod
    def concat(cls, parts):
        parts = [p for p in parts if p is not None]
        if not parts:
            return cls.empty()
        return cls(*(np.concatenate([getattr(p, k) for p in parts]) for k in cls.KEYS))

    def select(self, mask):
        return TaskSamples(*(getattr(self, k)[mask] for k in self.KEYS))

    def save(self, path):
        import io
        from pathlib import Path

        from .samples import atomic_write_bytes

        buf = io.BytesIO()
        np.savez(buf, **{k: getattr(self, k) for k in self.KEYS})
        atomic_write_bytes(Path(path), buf.getvalue())

    @classmethod
    def load(cls, path):
        """A saved ``samples.npz`` (or episode); files saved before the width-rate column
        existed (15 feature columns) or the yaw error's (16) get them as NaN."""
        with np.load(path, allow_pickle=False) as z:
            out = cls(*(z[k] for k in cls.KEYS))
        if out.F.shape[1] in (W_RATE, YAW_ERR):
            out = replace(out, F=_pad(out.F), F2=_pad(out.F2))
        return out

    @classmethod
    def from_lift_store(cls, root, limit_steps: int | None = None):
        """Samples of the original Lift study (``SampleStore``, 12 feature columns): the goal
        columns are NaN (reach and lift never read them)."""
        from .samples import SampleStore

        store = SampleStore(root)
        parts, n = [], 0
        for k, ep in enumerate(store.episodes()):
            if ep != k or (limit_steps is not None and n >= limit_steps):
                break
            s, _ = store.read(ep)
            parts.append(cls(_pad(s.F), _pad(s.F2), s.phase.astype(np.int8), s.action.astype(np.int16),
                             s.success.astype(bool), np.full(len(s), k, np.int64)))
            n += len(s)
        return cls.concat(parts)


def _pad(X):
    """Feature rows padded with NaN to ``N_TASK_FEAT`` columns (the columns they were saved without)."""
    return np.hstack([X, np.full((len(X), N_TASK_FEAT - X.shape[1]), np.nan)])


def phase_estimate(data: TaskSamples, i: int, ph, max_denominator=10**6,
                   pessimism: Pessimism = NO_PESSIMISM) -> Estimate:
    m = data.phase == i
    F, F2 = data.F[m], data.F2[m]
    c, c2 = ph.cells(F), ph.cells(F2)
    if ph.done_cell is not None:  # success is absorbing (the last phase)
        c2 = np.where(data.success[m], ph.done_cell, c2)
    r = ph.reward(F, F2, data.success[m])
    if ph.fail_cell is not None:  # the object moved: the reach failed (absorbing, no goal bonus)
        before, after = (d[m] > ph.fail_moved for d in object_moved(data, ph.fail_plane))
        c, c2 = np.where(before, ph.fail_cell, c), np.where(after, ph.fail_cell, c2)
        r = np.where(after, r - ph.task_reward * ph.goal(F2), r)
    return estimate(c, data.action[m], c2, r, ph.n_cells, ph.n_actions, max_denominator,
                    exclude_cells=ph.dead_cells(), pessimism=pessimism.reward_for(ph.name),
                    stay=pessimism.stay_for(ph.name))


def pushed(delta, plane: bool = False) -> np.ndarray:
    """The lengths of object displacements ``delta`` (rows of 3, m): in space, or in the table's plane
    (x, y) with ``plane`` (``ReachPhase.fail_plane``)."""
    return np.linalg.norm(np.asarray(delta, float)[..., :2 if plane else 3], axis=-1)


def object_moved(data: TaskSamples, plane: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per sample, the object's distance (m; ``pushed``, in the plane with ``plane``) from its position
    at its episode's first sample (the reset), before and after the step: the authors' Can reach failure
    (``AUTHORS_EPISODE``, ``ReachPhase.fail_moved``).  A new episode starts wherever the episode index
    changes."""
    ep = data.episode
    first = np.flatnonzero(np.diff(ep, prepend=ep[:1] - 1))
    o = data.F[np.repeat(first, np.diff(np.append(first, len(ep))))][:, OBJ]
    return pushed(data.F[:, OBJ] - o, plane), pushed(data.F2[:, OBJ] - o, plane)


def phase_data(data: TaskSamples, src, i: int, ph) -> TaskSamples:
    """The samples phase i's model is estimated from: ``data`` (``src`` None); another task's
    samples re-indexed to phase i, which replace them (``src`` a TaskSamples: reuse); or
    another task's samples added to them (``("add", s)``), or added only at the (cell,
    action) pairs of phase i that ``data`` has not sampled (``("refine", s)``: recycle, the
    task's own samples of a pair replace the source's; ``("order", s)`` the same models,
    which ``PhaseExplorer`` uses only to break its ties)."""
    if src is None:
        return data
    if not isinstance(src, tuple):
        return src
    mode, s = src
    if mode in ("refine", "order"):
        def keys(d):
            m = d.phase == i
            return m, ph.cells(d.F[m]).astype(np.int64) * ph.n_actions + d.action[m]
        m_s, k_s = keys(s)
        _, k_own = keys(data)
        keep = ~m_s
        keep[m_s] = ~np.isin(k_s, k_own)
        s = s.select(keep)
    elif mode != "add":
        raise ConfigurationError(f"unknown source mode {mode!r} for phase {i}")
    return TaskSamples.concat([s, data])


def source_samples(src) -> TaskSamples | None:
    """The other task's samples of a ``phase_data`` source (None, samples, or (mode, samples))."""
    return src[1] if isinstance(src, tuple) else src


def switch_cells(data: TaskSamples, i: int, phases) -> tuple[np.ndarray, np.ndarray]:
    """(goal cell of phase i, start cell of phase i+1) at every observed switch i -> i+1."""
    ph = data.phase
    idx = np.flatnonzero((ph[:-1] == i) & (ph[1:] == i + 1) & (data.episode[:-1] == data.episode[1:]))
    # the last sample of phase i ends where phase i+1 starts (F2 of i == F of i+1)
    if len(idx) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return phases[i].cells(data.F2[idx]), phases[i + 1].cells(data.F[idx + 1])


# -------------------------------------------------------------- models
@dataclass
class TaskModels:
    phases: tuple
    mdps: list
    ests: list
    interfaces: list  # (N_i -> M_i, N_i -> M_{i+1})

    def check(self):
        for a, b in self.interfaces:
            a.check()
            b.check()

    def zigzag(self):
        import catmdp

        return catmdp.ZigZag(components=list(self.mdps), interfaces=[tuple(p) for p in self.interfaces])


def build_task_models(data: TaskSamples, phases, sources: dict | None = None,
                      max_denominator=10**6, pessimism: Pessimism = NO_PESSIMISM) -> TaskModels:
    """Exact MDPs per phase, from ``phase_data`` of each phase's source ``sources[i]``."""
    import catmdp

    sources = sources or {}
    ests, mdps = [], []
    for i, ph in enumerate(phases):
        e = phase_estimate(phase_data(data, sources.get(i), i, ph), i, ph, max_denominator, pessimism)
        ests.append(e)
        mdps.append(e.to_mdp())
    ifs = []
    for i in range(len(phases) - 1):
        goal = list(phases[i].terminal_cells())
        inc = catmdp.subprocess(mdps[i], goal)
        N = inc.source
        if N.n_actions:
            raise AssertionError(f"phase {i}: goal cells must be terminal")
        gc, sc = switch_cells(TaskSamples.concat([source_samples(sources.get(i + 1)), data]), i, phases)
        f = _modal_map(np.asarray(inc.f), gc, sc, phases[i + 1])
        ifs.append((inc, catmdp.Morphism(N, mdps[i + 1], f, np.zeros(0, dtype=np.int64))))
    return TaskModels(tuple(phases), mdps, ests, ifs)


def _modal_map(goal_cells, gc, sc, nxt) -> np.ndarray:
    if len(sc):
        vals, cnt = np.unique(sc, return_counts=True)
        default = int(vals[np.argmax(cnt)])
    else:
        default = int(getattr(nxt, "default_start", 0))
    out = np.full(len(goal_cells), default, dtype=np.int64)
    for k, g in enumerate(goal_cells):
        m = gc == g
        if m.any():
            v, c = np.unique(sc[m], return_counts=True)
            out[k] = int(v[np.argmax(c)])
    return out


@dataclass
class TaskPolicy:
    tables: list          # per phase: action per cell (-1: none)
    values: list
    report: object = None  # Theorem3Report or None
    forward_moving: bool | None = None


def _pull(leg, est, policy, V, n):
    from .model import _pullback

    return _pullback(leg, est, policy, V, n)


def transition_radii(models: TaskModels, pessimism: Pessimism) -> list[np.ndarray] | None:
    """Per phase, the L1 radius c / sqrt(n) of each of its model's actions (``Pessimism.transition_by``;
    n the pair's real sample count); None when no phase has one (every T exact)."""
    cs = [pessimism.transition_for(ph.name) for ph in models.phases]
    if not any(cs):
        return None
    return [c / np.sqrt(np.maximum(np.asarray(e.n, dtype=np.float64), 1.0)) for c, e in zip(cs, models.ests)]


def _optimum(M, gamma, radius):
    """Value iteration on M: ``catmdp.value_iteration``, or ``catmdp.robust`` with ``radius``."""
    import catmdp
    from catmdp.robust import robust_value_iteration

    if radius is None:
        return catmdp.value_iteration(M.to_float(), gamma, tol=1e-8)
    return robust_value_iteration(M, gamma, radius, tol=1e-8)


def solve_task(models: TaskModels, gamma=0.95, mode="composite", report=False, radius=None) -> TaskPolicy:
    """Compose (``catmdp.ZigZag``) and solve: ``composite`` = value iteration on C_n;
    ``stitched`` = each component alone, ``catmdp.stitched_policy``.  ``radius``: per phase,
    one L1 radius per action of its model (``transition_radii``): robust value iteration,
    each radius carried to the apex along its leg.  ``report``: also run
    ``catmdp.check_theorem3(Z, gamma, exact=False)`` (of the nominal models) and the
    forward-moving check."""
    import catmdp

    zz = models.zigzag()
    comp = zz.composite()
    if mode == "composite":
        r_apex = None
        if radius is not None:  # interfaces have no actions: each apex action is one phase's
            r_apex = np.zeros(comp.apex.n_actions)
            for leg, r in zip(comp.legs, radius):
                r_apex[np.asarray(leg.g, dtype=np.int64)] = r
        res = _optimum(comp.apex, gamma, r_apex)
        V, pol = np.asarray(res.values, float), np.asarray(res.policy, np.int64)
    elif mode == "stitched":
        pis, Vs = [], []
        for i, M in enumerate(models.mdps):
            r = _optimum(M, gamma, None if radius is None else radius[i])
            pis.append(np.asarray(r.policy, np.int64))
            Vs.append(np.asarray(r.values, float))
        pol, _ = catmdp.stitched_policy(zz, pis)
        V = np.zeros(comp.apex.n_states)
        for leg, v in zip(comp.legs, Vs):
            V[np.asarray(leg.f)] = v
    else:
        raise ConfigurationError(f"mode must be 'composite' or 'stitched', got {mode!r}")
    tables, values = [], []
    for leg, e, M in zip(comp.legs, models.ests, models.mdps):
        t, v = _pull(leg, e, pol, V, M.n_states)
        tables.append(t)
        values.append(v)
    out = TaskPolicy(tables, values, forward_moving=bool(zz.is_forward_moving()))
    if report:
        out.report = catmdp.check_theorem3(zz, gamma, exact=False)
    return out


# ---------------------------------------------------------- exploration
class PhaseExplorer:
    """Greedy in the empirical model of each phase (``loop.explore_q``); unsampled pairs are
    optimistic (the task reward + 0.1), except reach (``loop.reach_prior``) and, with
    ``nominal=True`` (default), transport and place (their ``nominal_prior``).  Also the
    evaluation fallback where a model has no action."""

    def __init__(self, data: TaskSamples, phases, gamma=0.95, epsilon=0.1, sources=None, nominal=True,
                 warm: PhaseExplorer | None = None):
        """``warm``: the previous episode's explorer; its values start value iteration
        (recycling, as ``catmdp.recycle``: the same fixed point; measured on Can's 29k
        samples, 0.32 s -> 0.14 s, identical greedy actions)."""
        from .loop import explore_q

        self.phases, self.epsilon = phases, epsilon
        self.random = [ph.random_actions() if hasattr(ph, "random_actions") else None for ph in phases]
        self.blocked = [ph.blocked_actions() if hasattr(ph, "blocked_actions") else None for ph in phases]
        for i, b in enumerate(self.blocked):
            if b is not None:
                self.random[i] = ~b if self.random[i] is None else self.random[i] & ~b
        sources = sources or {}
        self.q: list[np.ndarray] = []
        self.tie: list[np.ndarray | None] = []
        for i, ph in enumerate(phases):
            src = sources.get(i)
            if isinstance(ph, ReachPhase):
                prior = ph.explore_prior()
            elif nominal and hasattr(ph, "nominal_prior"):
                prior = ph.nominal_prior()
            else:
                prior = ("optimistic", ph.task_reward + 0.1)

            def q_of(d, Q0, i=i, ph=ph, prior=prior):
                V0 = None if Q0 is None else Q0.max(axis=1)
                return explore_q(phase_estimate(d, i, ph), prior, ph.dead_cells(), gamma, V0=V0,
                                 blocked=self.blocked[i])
            ordered = isinstance(src, tuple) and src[0] == "order"
            self.q.append(q_of(data if ordered else phase_data(data, src, i, ph), None if warm is None else warm.q[i]))
            self.tie.append(q_of(phase_data(data, src, i, ph), None if warm is None else warm.tie[i]) if ordered else None)

    def act(self, i, cell, rng, epsilon=None):
        q = self.q[i][cell]
        eps = self.epsilon if epsilon is None else epsilon
        if rng is not None and rng.random() < eps:
            allowed = self.random[i]
            if allowed is None:
                return int(rng.integers(len(q)))
            pick = np.flatnonzero(allowed[cell])
            return int(pick[rng.integers(len(pick))])
        best = np.flatnonzero(q >= q.max() - 1e-12)
        tie = self.tie[i]
        if tie is not None and len(best) > 1:
            t = tie[cell, best]
            best = best[t >= t.max() - 1e-12]
        return int(best[0]) if rng is None else int(rng.choice(best))


def send_command(env, cmd, hold_yaw: bool):
    """``env.step(cmd)``, with ``hold_yaw=True`` only for a phase that holds the yaw (the Lift
    study's envs take no such keyword)."""
    return env.step(cmd, hold_yaw=True) if hold_yaw else env.step(cmd)


@dataclass(frozen=True)
class AuthorsEpisode:
    """An evaluation episode as the authors' code runs one (``bakirtzisg/ComposeX``: ``train_comp_sac.py``'s
    ``evaluate()`` on ``compx/environments/*.py``; docs, round 46): the sub-tasks switch one way on their
    success criteria and have no horizons; the episode ends at robosuite's success, at gym's TimeLimit
    (``steps``, the env's ``max_episode_steps``), or at a failure criterion, of which there is one: Can's
    reach, the object moved more than ``reach_moved`` m from its position at reset (``None``: none).
    Nothing sends an episode back to M_0 within it: the paper's reset is the next episode."""
    steps: int
    reach_moved: float | None = None


AUTHORS_EPISODE = {"lift": AuthorsEpisode(50), "stack": AuthorsEpisode(75), "nut": AuthorsEpisode(75),
                   "can": AuthorsEpisode(100, 0.01)}
"""The authors' episode of each task (their ``register_envs``' ``max_episode_steps`` and
``_evaluate_task``'s ``task_failed``)."""


AT_REST_AT_RESET = ("can",)
"""The tasks whose object lies at rest where robosuite's reset places it (PickPlace's ``z_offset``
0), so that its distance from there measures a push (``reach_moved``, ``diagnose.object_pushed``).
Lift's and Stack's cubes are placed 1 cm up (``z_offset`` 0.01) and Nut's nut 2 cm: they are
still falling there.  Three steps of an open hand held still, far above, move Lift's and Stack's
cube 10.1 mm, Nut's grasp point 60 mm and Can's can 0.3 mm from where the reset placed them (five
placements each, alike; docs round 49), so in those three every distance in space would count as a push.
They fall straight down (0.00 mm in x, y over their first five steps in every training episode of
round 51's Nut seed 15 and round 52's Lift seed 57: docs round 52), so their push is measured in the
table's plane (``ReachPhase.fail_plane``, ``pushed``)."""


def episode_budget(phases) -> int:
    """The steps an episode can take: the sum of its phases' horizons (``run_task_episode``
    with ``retry``; the baseline's episode horizon in ``study.run``)."""
    return int(sum(p.horizon for p in phases))


def run_task_episode(env, phases, choose, episode_seed, record=True, episode=0, retry=False,
                     authors: AuthorsEpisode | None = None):
    """One episode through the phase chain: switch to phase i+1 when phase i's goal holds;
    stop at robosuite's success, a phase horizon or a phase abort.  With ``retry``
    (``TaskSpec.retry``, the paper's section 4.2: a sub-task's failure criterion "resets the
    agent to the beginning of the task", M_0), a phase's horizon or abort sends the episode
    back to the first phase instead, until ``episode_budget(phases)`` steps in all (reason
    ``<phase>_budget``, the phase it ran out in) or a failure with no step since the last
    reset (its own reason).  With ``authors`` (``TaskSpec.authors_episode``), no horizon or
    abort: stop at success, at ``authors.steps`` steps (``<phase>_limit``) or, in the first
    phase, when the object moved more than ``authors.reach_moved`` from its start
    (``<phase>_moved``); without ``authors``, the first phase's ``fail_moved`` is that test (in the
    table's plane with its ``fail_plane``), before its horizon, abort and goal.  Returns (TaskSamples, success, steps, reason)."""
    if retry and authors is not None:
        raise ConfigurationError("run_task_episode: retry and authors are two different episodes; choose one")
    env.reset(episode_seed)
    F = env.feature_vector()
    i, t, ctx = 0, 0, dict[str, object]()
    rows: dict[str, list] = {k: [] for k in ("F", "F2", "phase", "action", "success")}
    success, steps, reason = False, 0, "success"
    budget, reset_at = (episode_budget(phases) if authors is None else authors.steps), -1
    start, moved = np.array(F[OBJ], float), phases[0].fail_moved if authors is None else authors.reach_moved
    plane = authors is None and phases[0].fail_plane
    phases[0].start(F, ctx)
    while True:
        if i == 0 and moved is not None and pushed(F[OBJ] - start, plane) > moved:
            reason = f"{phases[0].name}_moved"  # the authors check it before the reach's success
            break
        while i < len(phases) - 1 and phases[i].goal(F, [False])[0]:
            i, t = i + 1, 0
            phases[i].start(F, ctx)
        ph = phases[i]
        if (retry or authors is not None) and steps >= budget:
            reason = f"{ph.name}_{'budget' if authors is None else 'limit'}"
            break
        failed = (None if authors is not None else f"{ph.name}_horizon" if t >= ph.horizon else
                  f"{ph.name}_abort" if ph.abort(F, ctx) else None)
        if failed is not None:
            if not retry or steps == reset_at:
                reason = failed
                break
            i, t, reset_at = 0, 0, steps
            phases[0].start(F, ctx)
            continue
        cell = int(ph.cells(F)[0])
        a = ph.executed(int(choose(i, cell)), F, ctx)
        send_command(env, ph.command(a, F, ctx), ph.hold_yaw)
        steps += 1
        t += 1
        F2 = env.feature_vector()
        success = env.success()
        if record:
            for k, v in (("F", F), ("F2", F2), ("phase", i), ("action", a), ("success", success)):
                rows[k].append(v)
        F = F2
        if success:
            break
    n = len(rows["phase"])
    nF = len(F)  # N_TASK_FEAT; the Lift study's env (loop.run_episode): 12
    s = TaskSamples(np.asarray(rows["F"]).reshape(-1, nF), np.asarray(rows["F2"]).reshape(-1, nF),
                    np.asarray(rows["phase"], np.int8), np.asarray(rows["action"], np.int16),
                    np.asarray(rows["success"], bool), np.full(n, episode, np.int64))
    return s, success, steps, reason


# ------------------------------------------------------------ baseline
class Monolithic:
    """The paper's baseline: one discretized MDP of the whole task.  State = the product of
    all phases' cells (same bins), only observed products get an index; actions = the union
    of the phases' actions (lift actions hold x, y at the hand position where the last run
    of lift actions began); reward = the dense reward of the stage the state is in (stage
    read from the features: the first phase whose goal does not hold) plus the task
    rewards; terminal = robosuite's success.  Exploration: greedy in the empirical model,
    unsampled (state, action) optimistic (R-max)."""

    DONE = ("done",)
    """Key of the absorbing state every successful transition enters (index 0, terminal)."""

    def __init__(self, phases):
        self.phases = phases
        self.offsets = np.cumsum([0] + [p.n_actions for p in phases])
        self.n_actions = int(self.offsets[-1])
        self.index: dict = {self.DONE: 0}

    def keys(self, F):
        F = np.atleast_2d(F)
        return np.stack([p.cells(F) for p in self.phases], axis=1)

    def states(self, F, grow=True):
        out = []
        for k in map(tuple, self.keys(F).tolist()):
            if k not in self.index:
                if not grow:
                    out.append(-1)
                    continue
                self.index[k] = len(self.index)
            out.append(self.index[k])
        return np.asarray(out, dtype=np.int64)

    def stage(self, F):
        """The furthest interface that holds: stage i + 1 where phase i's goal does (reach's
        goal stops holding once a grasped object slips in the hand; raised still counts).
        From raised on, an interface counts only while the earlier ones hold too (the object
        is carried): Can's crossed is a hand position, which the empty hand reaches too (as
        built without this, the Can baseline reached "crossed" with the can not raised in 141
        of the 211 training episodes of the last halves of its two 40k-step runs: a potential
        of 30 for an empty hand)."""
        F = np.atleast_2d(F)
        st = np.zeros(len(F), dtype=np.int64)
        no = np.zeros(len(F), bool)
        carried = np.ones(len(F), bool)
        for i, p in enumerate(self.phases[:-1]):
            g = p.goal(F, no)
            if i > 0:
                carried &= g
                g = carried
            st[g] = i + 1
        return st

    def split(self, a):
        i = int(np.searchsorted(self.offsets, a, side="right") - 1)
        return i, int(a - self.offsets[i])

    def hold_yaw(self, a) -> bool:
        """Whether union action a's phase holds the hand's yaw (``_Phase.hold_yaw``)."""
        return self.phases[self.split(a)[0]].hold_yaw

    def command(self, a, F, ctx):
        i, b = self.split(a)
        if i != ctx.get("last_phase"):
            self.phases[i].start(F, ctx)
            ctx["last_phase"] = i
        return self.phases[i].command(b, F, ctx)

    def reward(self, F, F2, succ2):
        """The summed reward: the shaping of the stage the state is in, the stages' task
        rewards as a potential 10 x stage (potential-based, Ng et al. 1999: +10 on entering
        a stage, -10 on falling back, so the bonus cannot be farmed by leaving and re-entering
        the reach box, which a per-entry bonus allowed: values ~100 for three bonuses of 10),
        and the final task reward on success."""
        F, F2, succ2 = np.atleast_2d(F), np.atleast_2d(F2), np.asarray(succ2, dtype=bool)
        st, st2 = self.stage(F), self.stage(F2)
        bonus = np.array([float(p.task_reward) for p in self.phases])
        potential = np.concatenate([[0.0], np.cumsum(bonus[:-1])])  # Phi(stage)
        r = potential[st2] - potential[st] + bonus[-1] * succ2
        for i, p in enumerate(self.phases):
            m = st == i
            if m.any():  # the stage's shaping: its reward without its own task bonus (paid on its goal)
                r[m] += p.reward(F[m], F2[m], succ2[m]) - bonus[i] * p.goal(F2[m], succ2[m])
        return r

    def estimate(self, data: TaskSamples):
        s, s2 = self.states(data.F), self.states(data.F2)
        s2 = np.where(np.asarray(data.success, bool), self.index[self.DONE], s2)
        return estimate(s, data.action.astype(np.int64), s2, self.reward(data.F, data.F2, data.success),
                        len(self.index), self.n_actions)

    def q_explore(self, est, gamma=0.95):
        """The exploration Q (``loop.explore_q``): unsampled pairs optimistic (R-max,
        the task reward + 0.1), ``DONE`` terminal."""
        from .loop import explore_q

        return explore_q(est, ("optimistic", self.phases[-1].task_reward + 0.1), (0,), gamma)


def run_mono_episode(env, mono: Monolithic, choose, episode_seed, horizon, record=True, episode=0):
    env.reset(episode_seed)
    F = env.feature_vector()
    ctx: dict = {}
    rows: dict[str, list] = {k: [] for k in ("F", "F2", "action", "success")}
    success, steps, reason = False, 0, "horizon"
    for _ in range(horizon):
        s = int(mono.states(F[None], grow=True)[0])
        a = int(choose(s))
        send_command(env, mono.command(a, F, ctx), mono.hold_yaw(a))
        steps += 1
        F2 = env.feature_vector()
        success = env.success()
        if record:
            for k, v in (("F", F), ("F2", F2), ("action", a), ("success", success)):
                rows[k].append(v)
        F = F2
        if success:
            reason = "success"
            break
    n = len(rows["action"])
    return TaskSamples(np.asarray(rows["F"]).reshape(-1, N_TASK_FEAT), np.asarray(rows["F2"]).reshape(-1, N_TASK_FEAT),
                       np.zeros(n, np.int8), np.asarray(rows["action"], np.int16), np.asarray(rows["success"], bool),
                       np.full(n, episode, np.int64)), success, steps, reason


# -------------------------------------------------------------- simulator
class TaskEnv:
    """robosuite Stack / NutAssemblyRound / PickPlaceCan / Lift with the 17-column feature
    vector (``LiftEnv``'s 12 with the task's grasp point as the object, its goal, the
    fingers' width rate, the hand's yaw error to Nut's handle).
    Grasp point: Lift cube / Stack cube A / the round nut's handle site / the can body.
    Goal: Stack cube B + (0, 0, 0.045) (cube A's centre when stacked); Nut: the round peg
    (peg2) xy and z = table + 0.17 (4 cm above the peg top, 0.95 m), shifted by handle - nut
    centre; Can: centre of the can's bin-2 quadrant at z = bin floor + 0.2."""

    def __init__(self, task: str, seed: int = 0, spec: TaskSpec | None = None):
        self.spec = spec or TASKS[task]
        if self.spec.name != task:
            raise ConfigurationError(f"TaskEnv({task!r}) was given the spec of task {self.spec.name!r}")
        from .env import EnvConfig, LiftEnv, silence_robosuite_macros

        silence_robosuite_macros()
        import robosuite
        from robosuite.controllers import load_part_controller_config
        from robosuite.controllers.composite.composite_controller_factory import (
            refactor_composite_controller_config,
        )

        part = load_part_controller_config(default_controller="OSC_POSE" if self.spec.servo_yaw else "OSC_POSITION")
        ctrl = refactor_composite_controller_config(part, "Panda", ["right"])
        env = robosuite.make(self.spec.env_name, robots="Panda", controller_configs=ctrl, has_renderer=False,
                             has_offscreen_renderer=False, use_camera_obs=False, control_freq=10, horizon=1000,
                             hard_reset=False, ignore_done=True, seed=seed)
        inner = LiftEnv.__new__(LiftEnv)
        inner.config, inner.env, inner.robot = EnvConfig(env_seed=seed), env, env.robots[0]
        inner.steps = inner.resets = 0
        inner.obs = None
        self.inner = inner
        self.env = env
        if task in ("lift",):
            self.table_z = float(env.model.mujoco_arena.table_offset[2])
        elif task == "stack":
            self.table_z = float(env.model.mujoco_arena.table_offset[2])
        elif task == "nut":
            self.table_z = float(env.table_offset[2])
        else:
            self.table_z = float(env.bin1_pos[2])
        inner.table_z = self.table_z
        inner.env.cube_body_id = self._obj_body()  # LiftEnv._ids reads cube_body_id

    def _obj_body(self):
        e = self.env
        if self.spec.name == "lift":
            return e.cube_body_id
        if self.spec.name == "stack":
            return e.cubeA_body_id
        if self.spec.name == "nut":
            return e.obj_body_id[e.nuts[e.nut_id].name]
        return e.obj_body_id["Can"]

    steps = property(lambda s: s.inner.steps)

    def reset(self, episode_seed=None):
        return self.inner.reset(episode_seed)

    def step(self, a, hold_yaw: bool = False):
        """A 4-D command (dx, dy, dz, gripper); with ``servo_yaw`` sent as OSC_POSE's 7-D
        (dx, dy, dz, 0, 0, rz, gripper), rz = ``yaw_servo`` to the handle while opening;
        with ``hold_yaw`` (the phase's: Nut's place, whose ``open`` releases) 0 while opening
        and ``handle_turn`` (``TaskSpec.turn_handle``) while the grip is closed or held (gripper 0:
        ``TaskSpec.place_grip``)."""
        if not self.spec.servo_yaw:
            return self.inner.step(a)
        a = np.asarray(a, dtype=np.float64)
        if not hold_yaw:
            rz = yaw_servo(*self._yaws()) if a[3] < 0 else 0.0
        else:
            rz = handle_turn(self._yaws()[1], self.spec.turn_handle) if a[3] >= 0 and self.spec.turn_handle > 0 else 0.0
        return self.inner.step(np.array([a[0], a[1], a[2], 0.0, 0.0, rz, a[3]]))

    def _obj_axis(self) -> np.ndarray:
        """The object body's z axis in the world frame."""
        return self.env.sim.data.body_xmat[self._obj_body()].reshape(3, 3)[:, 2].copy()

    def tilt(self) -> float:
        """The object's tilt: the angle (degrees) of its body z axis from the vertical."""
        return float(np.degrees(np.arccos(np.clip(self._obj_axis()[2], -1.0, 1.0))))

    def yaw_error(self) -> float | None:
        """The hand's yaw error to the handle's axis (``yaw_error``, rad), or None without
        ``servo_yaw``."""
        return yaw_error(*self._yaws()) if self.spec.servo_yaw else None

    def _yaws(self):
        """(hand yaw, handle axis yaw): the grip site's x axis and the nut centre -> handle."""
        e, d = self.env, self.env.sim.data
        m = d.site_xmat[self.env.robots[0].eef_site_id["right"]].reshape(3, 3)
        nut = e.nuts[e.nut_id]
        u = d.site_xpos[e.sim.model.site_name2id(nut.important_sites["handle"])] - d.body_xpos[e.obj_body_id[nut.name]]
        return float(np.arctan2(m[1, 0], m[0, 0])), float(np.arctan2(u[1], u[0]))

    def success(self):
        """robosuite's ``_check_success()``; Lift's with a ``raise_height`` other than its 0.04
        (robosuite's threshold): the cube above the table by that height, so that a Lift run
        with Can's 0.20 (``--raise-height``) lifts as high as Can's ``raised`` (Can reuse)."""
        if self.spec.name == "lift" and self.spec.raise_height != TASKS["lift"].raise_height:
            cube_z = float(self.env.sim.data.body_xpos[self.env.cube_body_id][2])
            return cube_z > self.table_z + self.spec.raise_height
        return bool(self.env._check_success())

    def feature_vector(self):
        F = self.inner.feature_vector()  # hand, object body, w, cmd, table, vel
        e, d = self.env, self.env.sim.data
        body = F[3:6].copy()
        if self.spec.name == "nut":
            nut = e.nuts[e.nut_id]
            F[3:6] = d.site_xpos[e.sim.model.site_name2id(nut.important_sites["handle"])]
        grasp = F[3:6]
        if self.spec.name == "lift":
            goal = body + np.array([0, 0, 0.04])
        elif self.spec.name == "stack":
            goal = d.body_xpos[e.cubeB_body_id] + np.array([0, 0, self.spec.goal_dz])
        elif self.spec.name == "nut":
            peg = d.body_xpos[e.peg2_body_id]
            goal = np.array([peg[0], peg[1], self.table_z + self.spec.goal_dz]) + (grasp - body) * np.array([1, 1, 0])
        else:
            tgt = e.target_bin_placements[e.object_to_id["can"]]
            goal = np.array([tgt[0], tgt[1], self.table_z + self.spec.goal_dz])
        yaw = yaw_error(*self._yaws()) if self.spec.servo_yaw else np.nan
        return np.concatenate([F, goal, [self.inner.finger_rate(), yaw]])

    def close(self):
        self.inner.close()


def timed(fn, *a, **k):
    t = time.time()
    out = fn(*a, **k)
    return out, time.time() - t

