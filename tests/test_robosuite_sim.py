"""Simulator smoke test (a few hundred robosuite steps, well under 2 minutes)."""

from __future__ import annotations

import numpy as np
import pytest

pytestmark = pytest.mark.sim

robosuite = pytest.importorskip("robosuite")


@pytest.fixture(scope="module")
def env():
    from robosuite_bridge.env import EnvConfig, LiftEnv

    e = LiftEnv(EnvConfig(env_seed=0))
    yield e
    e.close()


def test_features_actions_and_exact_restore(env):
    from robosuite_bridge.discretize import LiftDiscretizer, ReachDiscretizer

    assert env.action_dim == 4
    env.reset([0, 0])
    F = env.feature_vector()
    assert F.shape == (12,) and F[8] == pytest.approx(0.8)
    assert np.linalg.norm(F[9:]) < 0.05  # the hand is (nearly) at rest after a reset
    assert 0.0 < F[2] - F[5] < 0.25  # hand starts above the cube
    R, L = ReachDiscretizer(), LiftDiscretizer()
    for a in (0, 4, 5):
        env.step(R.command(a))
    # the velocity columns are the grip site's linear velocity: ~0.1-0.2 m/s after full moves
    assert 0.05 < np.linalg.norm(env.feature_vector()[9:]) < 0.4
    snap = env.snapshot()
    cmd = np.array([0.3, -0.2, -0.5, 1.0])
    env.step(cmd)
    a_state, a_feat = env.env.sim.get_state().flatten().copy(), env.feature_vector()
    env.restore(snap)
    env.step(cmd)
    # the physics state and our features (read from the sim, not from observables) are bit-identical
    np.testing.assert_array_equal(env.env.sim.get_state().flatten(), a_state)
    np.testing.assert_array_equal(env.feature_vector(), a_feat)
    assert env.success() == bool(L.is_success(env.feature_vector())[0])


def test_short_study_builds_checked_models_and_evaluates(env, tmp_path):
    import catmdp

    if not hasattr(catmdp, "ZigZag"):
        pytest.skip("catmdp.ZigZag not available yet")
    from robosuite_bridge.loop import StudyConfig, run_seed
    from robosuite_bridge.model import build_models
    from robosuite_bridge.samples import SampleStore

    cfg = StudyConfig(eval_every=250, eval_episodes=2, reach_horizon=40, lift_horizon=15)
    s0 = env.steps
    rows = run_seed(0, 250, tmp_path, cfg, progress=False, env=env)
    assert rows and int(rows[-1]["train_steps"]) >= 250
    data, n_ep, resets = SampleStore(tmp_path / "seed_0" / "samples").load_all()
    assert len(data) == int(rows[-1]["train_steps"]) and resets == n_ep
    assert env.steps - s0 == len(data) + int(rows[-1]["eval_steps"])
    m = build_models(data, cfg.reach, cfg.lift)
    m.check()
    assert m.reach.n_actions > 0


# ------------------------------------------------ section 4.2 tasks (tasks.py)
@pytest.mark.parametrize("task", ["stack", "nut", "can"])
def test_task_env_features_and_short_study(task, tmp_path):
    """A ~100-step compositional run per task: features, checked morphisms, the composite
    solved, the Theorem 3 report printed, one evaluation episode."""
    from robosuite_bridge import study
    from robosuite_bridge.tasks import N_TASK_FEAT, TASKS, TaskEnv, phases_for

    env = TaskEnv(task, 0)
    try:
        env.reset([0, 0])
        F = env.feature_vector()
        assert F.shape == (N_TASK_FEAT,) and not env.success()
        assert np.isnan(F[-1]) if task != "nut" else F[-1] == pytest.approx(env.yaw_error(), abs=1e-12)  # YAW_ERR
        assert 0.0 < F[2] - F[5] < 0.3  # the hand starts above the grasp point
        assert not phases_for(task)[1].goal(F)[0]  # the object is not raised at reset
        h = TASKS[task].raise_height
        assert F[8] + h == pytest.approx({"stack": 0.84, "nut": 0.90, "can": 1.00}[task])
        logs = []
        rows = study.run(task, "compositional", 0, 100, tmp_path, 100, 1, env=env, log=logs.append)
        assert len(rows) == 1 and int(rows[0]["train_steps"]) >= 100
        assert any("Theorem 3" in str(x) for x in logs) and rows[0]["forward_moving"] is True
        if task == "stack":
            rb = study.run(task, "baseline", 0, 60, tmp_path, 60, 1, env=env, log=logs.append)
            assert len(rb) == 1
    finally:
        env.close()


@pytest.mark.parametrize("task", ["can", "nut"])
def test_episode_seed_fixes_composite_sampler_placements(task):
    """PickPlace and NutAssembly place objects with a SequentialCompositeSampler, whose own
    rng is never read: the episode seed must reach every sampler inside it."""
    from robosuite_bridge.tasks import TaskEnv

    env = TaskEnv(task, 0)
    try:
        got = []
        for seed in ([7, 1], [7, 2], [7, 1]):
            env.reset(seed)
            got.append(env.feature_vector()[3:6].copy())
        np.testing.assert_array_equal(got[0], got[2])
        assert np.abs(got[0] - got[1]).max() > 1e-4
    finally:
        env.close()


def test_nut_hand_drifts_sideways_while_the_servo_turns_it_and_its_feature_shows_the_turn():
    """``TaskSpec.reach_yaw`` (round 54): from a reset whose yaw error is 1.32 rad the servo turns the hand
    about 0.13 rad a step, and with no move commanded the hand drifts over 4 cm sideways in five steps,
    the drift's sign the error's; from one of 0.16 rad it stays within 1 cm.  The feature column
    ``YAW_ERR`` is the env's yaw error at every step."""
    from robosuite_bridge.discretize import HAND, YAW_ERR
    from robosuite_bridge.tasks import TaskEnv

    env = TaskEnv("nut", 0)
    try:
        drift = {}
        for placement in ([7, 2000006], [7, 2000003]):
            env.reset(placement)
            F0 = env.feature_vector()
            errs = [F0[YAW_ERR]]
            for _ in range(5):
                env.step(np.array([0.0, 0.0, 0.0, -1.0]))
                F = env.feature_vector()
                assert F[YAW_ERR] == pytest.approx(env.yaw_error(), abs=1e-12)
                errs.append(F[YAW_ERR])
            drift[placement[1]] = (errs, (F[HAND] - F0[HAND])[:2])
        errs, (dx, dy) = drift[2000006]
        assert errs[0] < -1.2 and all(0.08 < b - a < 0.2 for a, b in zip(errs, errs[1:]))
        assert dy < -0.04 and abs(dx) < 0.02
        errs, move = drift[2000003]
        assert abs(errs[0]) < 0.2 and abs(errs[-1]) < 0.02 and np.abs(move).max() < 0.01
    finally:
        env.close()


def test_nut_handle_frame_reads_the_handle_s_axis_as_the_simulator_has_it():
    """``TaskSpec.reach_frame`` handle (round 53): the round peg lies at ``NUT_PEG_XY``, so the goal feature
    gives the handle's axis (the nut's centre -> the handle site) as the simulator has it, and the frame's
    offset is the hand's from the handle site along and across that axis, at the reset and after moves."""
    from dataclasses import replace

    from robosuite_bridge.tasks import NUT_PEG_XY, TASKS, TaskEnv, handle_axis, phases_for

    r = phases_for(replace(TASKS["nut"], reach_frame="handle"))[0]
    env = TaskEnv("nut", 0)
    try:
        for placement in ([7, 2000001], [7, 2000002]):
            env.reset(placement)
            e, d = env.env, env.env.sim.data
            np.testing.assert_allclose(d.body_xpos[e.peg2_body_id][:2], NUT_PEG_XY, atol=1e-9)
            for k in range(3):
                nut = e.nuts[e.nut_id]
                handle = d.site_xpos[e.sim.model.site_name2id(nut.important_sites["handle"])]
                u = (handle - d.body_xpos[e.obj_body_id[nut.name]])[:2]
                u /= np.linalg.norm(u)
                F = env.feature_vector()
                np.testing.assert_allclose(handle_axis(F, NUT_PEG_XY)[0], u, atol=1e-6)
                off = F[:2] - handle[:2]
                np.testing.assert_allclose(r.local(F)[0, :2] - F[3:5], [off @ u, u[0] * off[1] - u[1] * off[0]],
                                           atol=1e-9)
                env.step(r.command(k, F, None))
    finally:
        env.close()


def test_nut_goal_is_where_a_scripted_release_places_the_nut():
    """``scripted_release`` (no model): released on the peg's axis at the place goal the nut
    goes down the peg; released 3 cm beside the axis it does not."""
    from robosuite_bridge.diagnose import scripted_release
    from robosuite_bridge.tasks import TaskEnv

    env = TaskEnv("nut", 0)
    try:
        r = scripted_release(env, [7, 2_000_000], np.zeros(3))
        assert r["success"] and np.abs(r["offset"]).max() < 0.003
        assert not scripted_release(env, [7, 2_000_000], np.array([0.03, 0.0, 0.0]))["success"]
    finally:
        env.close()


def test_nut_release_hold_places_a_nut_the_gripper_alone_leaves_on_the_peg_top():
    """1.5 cm off the peg's axis (inside the place state's 2 cm centre cell), placement [7,
    2000001]: opening the gripper alone leaves the nut on the peg top; the place phase's own
    ``open`` without centring, which holds the hand where the release began (fix 10), places
    it (``drop --open task``; docs/robosuite_study.md, round 12)."""
    import dataclasses

    from robosuite_bridge.diagnose import scripted_release
    from robosuite_bridge.tasks import TaskEnv, phases_for

    env = TaskEnv("nut", 0)
    try:
        off = 0.015 * np.array([np.cos(2.39996), np.sin(2.39996), 0.0])
        assert not scripted_release(env, [7, 2_000_001], off)["success"]
        hold = dataclasses.replace(phases_for("nut")[-1], centre_xy=0.0)
        assert scripted_release(env, [7, 2_000_001], off, place=hold)["success"]
    finally:
        env.close()


def test_nut_open_centring_places_a_nut_released_off_the_axis():
    """1.5 cm off the peg's axis (inside the place state's 2 cm centre cell) the gripper alone
    and the release hold alone leave the nut on the peg top; the place phase's own ``open``
    (``centre_xy``: centre, then release, the yaw held) places it (docs/robosuite_study.md,
    round 12; fix 21)."""
    import dataclasses

    from robosuite_bridge.diagnose import scripted_release
    from robosuite_bridge.tasks import TaskEnv, phases_for

    place = phases_for("nut")[-1]
    env = TaskEnv("nut", 0)
    try:
        off = np.array([0.015, 0.0, 0.0])
        assert not scripted_release(env, [7, 2_000_000], off)["success"]
        assert not scripted_release(env, [7, 2_000_000], off, place=dataclasses.replace(place, centre_xy=0.0))["success"]
        assert scripted_release(env, [7, 2_000_000], off, place=place)["success"]
    finally:
        env.close()


def _held_over_the_peg(env, P, offset) -> dict:
    """Grasp Nut's nut (placement [7, 2000000]), carry it to the goal + ``offset`` and start place ``P``: its ctx."""
    from robosuite_bridge.diagnose import _servo, scripted_grasp
    from robosuite_bridge.discretize import HAND
    from robosuite_bridge.tasks import GOAL, OBJ

    scripted_grasp(env, [7, 2_000_000], 0.15)
    F = _servo(env, lambda F: F[HAND] - (F[OBJ] - F[GOAL] - np.asarray(offset)), 1.0, 40)
    ctx: dict = {}
    P.start(F, ctx)
    return ctx


def _place_steps(env, P, ctx, actions) -> list[float]:
    """Send place ``P``'s command for each of ``actions`` (as ``P.executed`` makes it) until robosuite's success;
    the object - goal height after each step."""
    from robosuite_bridge.tasks import GOAL, OBJ, send_command

    dz = []
    for a in actions:
        F = env.feature_vector()
        send_command(env, P.command(P.executed(a, F, ctx), F, ctx), P.hold_yaw)
        F = env.feature_vector()
        dz.append(float(F[OBJ][2] - F[GOAL][2]))
        if env.success():
            break
    return dz


def test_nut_place_floor_keeps_a_nut_lowered_off_the_axis_above_the_peg_top():
    """Carried 8 mm off the peg's axis 1 cm below the goal, ten steps of place's ``-z*1`` lower the nut past 3 cm
    below the goal, the height of the nut round 55's trace found stuck on the peg's top (measured: to -4.9 cm);
    with ``place_floor`` -0.025 (round 56) it stays above -3 cm (measured: -2.5 cm at the tenth step), and the
    phase's ``open`` then places it."""
    import dataclasses

    from robosuite_bridge.tasks import TaskEnv, phases_for

    free = phases_for("nut")[-1]
    env = TaskEnv("nut", 0)
    try:
        lowest = {}
        for floor in (0.0, -0.025):
            P = dataclasses.replace(free, floor_z=floor)
            down = [P.action_name(a) for a in range(P.n_actions)].index("-z*1")
            ctx = _held_over_the_peg(env, P, (0.008, 0.0, -0.01))
            lowest[floor] = min(_place_steps(env, P, ctx, [down] * 10))
            if floor:
                _place_steps(env, P, ctx, [int(np.flatnonzero(P.still)[0])] * (25 + P.centre_steps))
                assert env.success()
        assert lowest[0.0] <= -0.03 < lowest[-0.025]
    finally:
        env.close()


def test_nut_release_commit_holds_the_hand_while_the_released_nut_slides_down():
    """Released on the peg's axis 2.5 cm below the goal (placement [7, 2000000]), a policy that chooses ``+x*1`` at
    every step after the release pushes the nut off the peg (the route of round 56's traced failures with ``place_grip`` 0.2);
    with ``release_commit`` the choices are executed as ``open`` until the fingers are wide and the nut slides down
    the peg (measured: placed in 9 steps)."""
    import dataclasses

    from robosuite_bridge.tasks import TASKS, TaskEnv, phases_for

    free = phases_for(dataclasses.replace(TASKS["nut"], centre_commit=True))[-1]
    env = TaskEnv("nut", 0)
    try:
        placed = {}
        for commit in (False, True):
            P = dataclasses.replace(free, release_commits=commit)
            push = [P.action_name(a) for a in range(P.n_actions)].index("+x*1")
            ctx = _held_over_the_peg(env, P, (0.001, 0.0, -0.025))
            _place_steps(env, P, ctx, [int(np.flatnonzero(P.still)[0])] + [push] * 20)
            placed[commit] = bool(env.success())
        assert placed == {False: False, True: True}
    finally:
        env.close()


def test_nut_place_turns_a_handle_pointing_away_sideways_and_keeps_the_nut():
    """Fix 25 (``TaskSpec.turn_handle``): after a scripted grasp and rise, closed-grip place
    commands (the yaw held) turn the handle off the +x half-plane onto the nearer of +-90
    degrees, a few degrees a step, and stop there; a handle pointing back is left alone; the
    nut stays in the fingers, level."""
    from robosuite_bridge.diagnose import scripted_grasp
    from robosuite_bridge.tasks import TaskEnv, send_command

    env = TaskEnv("nut", 0)
    try:
        for j, check in ((0, lambda y: y[-1] > y[0] + 0.5 and np.all(np.diff(y) > 0) and np.all(np.diff(y) < 0.16)),
                         (4, lambda y: abs(y[-1] + np.pi / 2) < 0.03),
                         (5, lambda y: np.ptp(y) < 0.02)):
            scripted_grasp(env, [7, 2_000_000 + j])
            yaws = [env._yaws()[1]]
            for _ in range(14):
                send_command(env, np.array([0.0, 0.0, 0.0, 1.0]), True)
                yaws.append(env._yaws()[1])
            assert check(np.array(yaws)), (j, np.degrees(yaws).round(1).tolist())
            assert env.feature_vector()[5] > env.table_z + 0.1 and env.tilt() < 5.0, j
    finally:
        env.close()


def test_can_lift_closing_in_place_raises_the_can_that_rising_while_closing_loses():
    """Round 22 (``TaskSpec.lift_close``): from the can's grasp point with an open grip,
    ``up1/close`` at once leaves the can behind; with the close sent in place while the
    accumulated command is below -0.25 the same actions raise it, as three ``hold0/close``
    first do without the rule (``scripted_lift``)."""
    from dataclasses import replace

    from catmdp.errors import ConfigurationError
    from robosuite_bridge.diagnose import scripted_lift
    from robosuite_bridge.tasks import TASKS, TaskEnv, phases_for

    env = TaskEnv("can", 0)
    try:
        for close, hold, actions, raised in ((None, 0.0, ["up1/close"], False), (-0.25, 0.0, ["up1/close"], True),
                                             (None, 0.0, ["hold0/close"] * 3 + ["up1/close"], True),
                                             (-0.25, 2.0, ["up1/close"], True)):  # the last: Can's default
            lift = phases_for(replace(TASKS["can"], lift_close=close, lift_close_hold=hold))[1]
            assert scripted_lift(env, [7, 2_000_000], lift, actions) == raised, (close, hold, actions)
        with pytest.raises(ConfigurationError, match="up2/close"):
            scripted_lift(env, [7, 2_000_000], lift, ["up2/close"])
    finally:
        env.close()


def test_can_descent_rests_on_the_can_top_or_above_the_reached_box_on_the_bin_wall():
    """Round 28 (fix 39, ``TaskSpec.reach_top``): an open hand lowered by reach's ``-z*0.3`` over
    the can's centre comes to rest with its palm on the can's top, inside reached's 1 cm box, on
    placement [7, 3000000]; on [7, 3000001] (the can near bin 1's wall) the palm rests on the wall
    instead, 1.0-2.0 cm above the grasp point: outside the 1 cm box, inside the 2 cm one."""
    from robosuite_bridge.diagnose import scripted_descent
    from robosuite_bridge.tasks import TaskEnv

    env = TaskEnv("can", 0)
    try:
        free, walled = (scripted_descent(env, [7, 3_000_000 + j]) for j in (0, 1))
    finally:
        env.close()
    for r in (free, walled):
        assert r["xy_in"][-1] and abs(r["dz"][-1] - r["dz"][-2]) < 0.002  # at rest over the can
    assert free["palm"][-1] and not free["other"][-1] and -0.01 <= free["dz"][-1] < 0.01
    assert walled["other"][-1] and not walled["palm"][-1] and 0.01 <= walled["dz"][-1] < 0.02


def test_task_features_end_with_the_fingers_width_rate():
    """Column ``W_RATE``: the fingers' separation rate from the simulator (m/s): at rest after a
    reset, negative while a close command moves them, positive while an open one does, with the
    sign of the width's change over the step (but on the step that reverses them: the rate is
    instantaneous, the change the step's whole)."""
    from robosuite_bridge.discretize import W_RATE, W
    from robosuite_bridge.tasks import TaskEnv

    env = TaskEnv("can", 0)
    try:
        env.reset([0, 0])
        F = env.feature_vector()
        assert abs(F[W_RATE]) < 1e-3
        for k, g in enumerate((1.0, 1.0, 1.0, -1.0, -1.0, -1.0)):
            env.step(np.array([0.0, 0.0, 0.0, g]))
            F2 = env.feature_vector()
            if k != 3:
                assert np.sign(F2[W_RATE]) == np.sign(F2[W] - F[W]) == -g and abs(F2[W_RATE]) > 0.01, k
            F = F2
    finally:
        env.close()


def test_lift_raised_to_cans_height_succeeds_there_only():
    """``TaskEnv("lift", spec=raise_height 0.20)``: success (the episode's end) is the cube 0.20 m
    above the table, Can's ``raised``; at Lift's own 0.04 it is robosuite's ``_check_success()``."""
    from dataclasses import replace

    from catmdp.errors import ConfigurationError
    from robosuite_bridge.tasks import TASKS, TaskEnv, phases_for

    hi = replace(TASKS["lift"], raise_height=0.20)
    with pytest.raises(ConfigurationError, match="spec of task 'lift'"):
        TaskEnv("can", 0, hi)
    envs = TaskEnv("lift", 0), TaskEnv("lift", 0, hi)
    try:
        got = []
        for e in envs:
            e.reset([0, 0])
            joint = e.env.cube.joints[0]
            for rise in (0.0, 0.10, 0.25):
                q = e.env.sim.data.get_joint_qpos(joint).copy()
                q[2] = e.table_z + rise + 0.021
                e.env.sim.data.set_joint_qpos(joint, q)
                e.env.sim.forward()
                F = e.feature_vector()
                assert e.success() == bool(phases_for(e.spec)[-1].goal(F)[0])
                got.append(e.success())
        assert envs[0].success() == bool(envs[0].env._check_success())
        assert got == [False, True, True, False, False, True]
    finally:
        for e in envs:
            e.close()


def test_rest_heights_of_reuse():
    """``study.REST_HEIGHT``: the grasp point above the table column at rest, at every placement
    (Can reuse re-bases the cube's samples by the difference, ``study.at_rest_of``)."""
    from robosuite_bridge.study import REST_HEIGHT
    from robosuite_bridge.tasks import TaskEnv

    for task, h in REST_HEIGHT.items():
        env = TaskEnv(task, 0)
        try:
            for j in range(3):
                env.reset([7, j])
                F = env.feature_vector()
                assert F[5] - F[8] == pytest.approx(h, abs=0.002), (task, j)
        finally:
            env.close()


@pytest.mark.slow
def test_nut_seed_0_draws_the_committed_run(tmp_path):
    """The current code and the pinned packages (constraints.txt) still draw the study's Nut
    seed 0 (round 17, docs/img/study_curves.csv) to its 5k checkpoint in every column but wall
    time: the documented command, in a process of its own, so that benchmarks/_blas.py pins the
    BLAS kernels before numpy loads (2-4 minutes here; docs/rounds/round_44.md)."""
    import csv
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    subprocess.run([sys.executable, str(root / "benchmarks" / "robosuite_study.py"), "--tasks", "nut", "--methods",
                    "compositional", "--steps", "5000", "--eval-every", "5000", "--eval-episodes", "10", "--seeds", "1",
                    "--seed0", "0", "--out", str(tmp_path), "--no-report"], check=True, capture_output=True, cwd=root)
    with open(tmp_path / "nut" / "compositional" / "seed_0" / "curve.csv", newline="") as fh:
        got = list(csv.DictReader(fh))[-1]
    with open(root / "docs" / "img" / "study_curves.csv", newline="") as fh:
        want = next(r for r in csv.DictReader(fh) if (r["task"], r["method"], r["seed"]) == ("nut", "compositional", "0"))
    cols = ["train_steps", "sampled_steps", "episodes", "success_rate", "eval_episodes", "eval_steps", "fallback_steps",
            "outcomes", "forward_moving"]
    assert {c: got[c] for c in cols} == {c: want[c] for c in cols}


@pytest.mark.parametrize("task", ["lift", "stack", "nut", "can"])
def test_only_cans_object_lies_at_rest_where_the_reset_places_it(task):
    """``AT_REST_AT_RESET``: after three steps of an open hand held still, far above the object, Can's
    can is within 1 mm of where the reset placed it; Lift's and Stack's cube and Nut's nut have fallen more than
    5 mm (robosuite places them above the table), so their distance from there is no push.  Every object
    falls straight down: in the table's plane (``pushed``, ``ReachPhase.fail_plane``) it moved under 1 mm."""
    from robosuite_bridge.tasks import AT_REST_AT_RESET, TaskEnv, pushed

    env = TaskEnv(task, 0)
    try:
        for seed in ([0, 0], [0, 1]):
            env.reset(seed)
            o0 = env.feature_vector()[3:6].copy()
            for _ in range(3):
                env.step(np.array([0.0, 0.0, 0.0, -1.0]))
            moved, plane = (float(pushed(env.feature_vector()[3:6] - o0, p)) for p in (False, True))
            assert moved < 0.001 if task in AT_REST_AT_RESET else moved > 0.005, (task, seed, moved)
            assert plane < 0.001, (task, seed, plane)
    finally:
        env.close()


def test_can_carried_at_place_grip_is_held_and_released_sooner():
    """Round 50 (``TaskSpec.place_grip``): after a scripted lift, place's ``+y*1`` carries the can
    as before with the grip stepped down to 0.2 (the hand - can offset moves under 5 mm), and its
    ``open`` parts the fingers (by 1 mm) in 3 steps, against 6 from the closed grip's +1."""
    from dataclasses import replace

    from robosuite_bridge.diagnose import scripted_lift
    from robosuite_bridge.discretize import CMD, HAND, W
    from robosuite_bridge.tasks import OBJ, TASKS, TaskEnv, phases_for

    env = TaskEnv("can", 0)
    parted = {}
    try:
        for grip in (None, 0.2):
            lift, place = phases_for(replace(TASKS["can"], place_grip=grip))[1::2]
            assert scripted_lift(env, [7, 2_000_000], lift, ["up1/close"])
            names = [place.action_name(a) for a in range(place.n_actions)]
            F = env.feature_vector()
            off0, ctx = F[HAND] - F[OBJ], {}
            for _ in range(8):
                env.step(place.command(names.index("+y*1"), F, ctx))
                F = env.feature_vector()
            assert np.linalg.norm(F[HAND] - F[OBJ] - off0) < 0.005, grip
            assert F[CMD] == pytest.approx(1.0 if grip is None else 0.2), grip
            w0, parted[grip] = F[W], 0
            while F[W] <= w0 + 0.001 and parted[grip] < 8:
                env.step(place.command(names.index("open"), F, ctx))
                F = env.feature_vector()
                parted[grip] += 1
    finally:
        env.close()
    assert parted == {None: 6, 0.2: 3}


def test_resetyaw_reads_nut_s_recorded_episodes_at_their_resets(tmp_path, capsys):
    """``robosuite_diagnose.py resetyaw`` (round 54): the episodes of a held-out CSV binned by the yaw error
    the env has at each placement's reset (placements [7, 2000003] ... [7, 2000006]: the first 0.16 rad, the
    last, the failure, 1.32); another task's runs are refused."""
    import csv
    import runpy
    from pathlib import Path

    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    cols = ["task", "method", "seed", "train_steps", "outcomes", "eval_episodes", "placements", "episode_outcomes"]
    for task in ("nut", "stack"):
        with open(tmp_path / f"heldout_{task}.csv", "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(cols)
            w.writerow([task, "compositional", 1, 100, "place_limit=1;success=3", 4, "7,2000003",
                        "success success success place_limit"])
    assert main(["resetyaw", "--csv", str(tmp_path / "heldout_nut.csv"), "--edges", "0.3,1.2"]) == 0
    out = capsys.readouterr().out
    assert "4 episodes of 1 runs on 4 placements" in out
    assert "[0, 0.3) rad: 2 / 2" in out and "[0.3, 1.2) rad: 1 / 1" in out
    assert "[1.2, inf) rad: 0 / 1 succeeded (0.000); failed: place_limit 1" in out
    with pytest.raises(SystemExit, match="Nut runs"):
        main(["resetyaw", "--csv", str(tmp_path / "heldout_stack.csv")])
