"""Unit tests of the section-4.2 tasks (robosuite_bridge.tasks / study) on synthetic
samples and a point-mass fake environment: no simulator (passes without robosuite)."""

from __future__ import annotations

import csv
import os
from collections import Counter
from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from catmdp.errors import ConfigurationError
from robosuite_bridge.samples import Pessimism, estimate
from robosuite_bridge.tasks import (
    N_TASK_FEAT,
    TASKS,
    LiftPhase,
    Monolithic,
    PhaseExplorer,
    PlaceDiscretizer,
    RaiseDiscretizer,
    ReachPhase,
    TaskSamples,
    TransportDiscretizer,
    build_task_models,
    phases_for,
    run_task_episode,
    solve_task,
    switch_cells,
)

catmdp = pytest.importorskip("catmdp")
TABLE = 0.8


def fv(hand, obj, w=0.08, cmd=-1.0, goal=(0.05, -0.05, TABLE + 0.065), rate=0.0, yaw=np.nan):
    """A feature row (``N_TASK_FEAT`` columns); ``yaw`` the hand's yaw error (NaN: a task without the servo)."""
    return np.r_[np.asarray(hand, float), np.asarray(obj, float), w, cmd, TABLE, 0.0, 0.0, 0.0, np.asarray(goal, float), rate,
                 yaw]


# ----------------------------------------------------------- discretizers
@pytest.mark.parametrize("task", ["stack", "nut", "can"])
def test_raised_is_a_union_of_terminal_lift_cells(task):
    ph = phases_for(task)[1]
    assert isinstance(ph, LiftPhase) and ph.d.raise_height in ph.d.edges_zo
    h = TASKS[task].raise_height
    rng = np.random.default_rng(0)
    term = set(ph.terminal_cells())
    for z in rng.uniform(0.0, h + 0.1, 300):
        F = fv([0, 0, TABLE + z], [0, 0, TABLE + z], 0.047, 1.0)
        assert bool(ph.goal(F)[0]) == (int(ph.cells(F)[0]) in term) == (z > h)


def test_lift_task_keeps_the_original_lift_bins():
    ph = phases_for("lift")[1]
    from robosuite_bridge.discretize import LiftDiscretizer

    assert ph.d.edges_zo == LiftDiscretizer().edges_zo and ph.last
    assert RaiseDiscretizer(raise_height=0.07).edges_zo.count(0.07) == 1


def test_can_lift_sees_the_hands_xy_speed():
    """Can's lift state has an xy-speed axis (a hand still moving when it closes pushes the
    can); z speed does not enter it, and Stack's and Nut's lift states ignore the velocity."""
    at_rest = fv([0, 0, TABLE + 0.06], [0, 0, TABLE + 0.06], 0.08, -1.0)
    sliding, sinking = at_rest.copy(), at_rest.copy()
    sliding[9:12], sinking[9:12] = (0.1, 0.05, 0.0), (0.0, 0.0, -0.2)
    can, stack = phases_for("can")[1], phases_for("stack")[1]
    cells = [int(can.cells(F)[0]) for F in (at_rest, sliding, sinking)]
    assert can.grid.names[-1] == "xy speed" and cells[0] == cells[2] != cells[1]
    assert can.grid.unravel(cells[:2])[:, :-1].tolist()[0] == can.grid.unravel(cells[:2])[:, :-1].tolist()[1]
    assert len({int(stack.cells(F)[0]) for F in (at_rest, sliding)}) == 1 == len({int(phases_for("nut")[1].cells(F)[0])
                                                                                for F in (at_rest, sliding)})
    reached = fv([0, 0, TABLE + 0.021], [0, 0, TABLE + 0.021], 0.08, -1.0)
    assert can.d.interface_cell() == int(can.cells(reached)[0])  # the hand at rest
    with pytest.raises(ValueError, match="hand velocity"):
        can.cells(at_rest[:9])


def test_transport_crossed_is_hand_y_above_centre_line():
    T = TransportDiscretizer()
    term = set(T.terminal_cells())
    for y in np.linspace(-0.3, 0.3, 121):
        F = fv([0.1, y, 1.0], [0.1, y, 1.0])
        assert bool(T.goal(F)[0]) == (y > 0.03) == (int(T.cells(F)[0]) in term)
    assert all(m[3] == 1.0 for m in T.moves)  # gripper held closed
    F, F2 = fv([0.1, 0.0, 1.0], [0.1, 0.0, 1.0]), fv([0.1, 0.05, 1.0], [0.1, 0.05, 1.0])
    assert T.reward(F, F2, [False])[0] == pytest.approx(0.05 + 10.0)


def test_place_state_actions_and_reward():
    P = PlaceDiscretizer()
    assert P.n_actions == 13 and P.action_name(12) == "open" and P.moves[12].tolist() == [0, 0, 0, -1]
    g = np.array([0.05, -0.05, TABLE + 0.065])
    at = fv(g, g, 0.04, 1.0)
    assert P.offset(at).tolist() == [[0.0, 0.0, 0.0]]
    assert P.grid.n_cells == 9 * 9 * 7 * 2 * 2
    far = fv(g + [0.03, 0, 0], g + [0.03, 0, 0], 0.04, 1.0)
    assert P.reward(far, at, [True])[0] == pytest.approx(0.03 + 10.0)
    assert P.cells(far)[0] != P.cells(at)[0]


# ------------------------------------------------------------ fake envs
class FakeStack:
    """Point mass: the hand moves 2 cm per unit command; closing near the object for 2
    steps grasps it; opening while holding drops it: stacked (success) when within 1.5 cm
    of the goal in xy and above the goal height - 1 cm, else onto the table."""

    def __init__(self, goal=(0.05, -0.05, TABLE + 0.065), can=False):
        self.goal0, self.can = np.asarray(goal, float), can
        self.steps = 0

    def reset(self, seed=None):
        rng = np.random.default_rng(seed)
        self.obj = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03) - (0.2 if self.can else 0),
                             TABLE + 0.021])
        self.hand = self.obj + np.array([-0.06, 0.0, 0.1])
        self.cmd, self.grasp, self.done = -1.0, 0, False

    def step(self, a):
        a = np.asarray(a, float)
        self.hand = self.hand + 0.02 * a[:3]
        self.hand[2] = max(self.hand[2], TABLE + 0.005)
        self.cmd = float(np.clip(self.cmd + 0.5 * np.sign(a[3]), -1, 1))
        near = np.linalg.norm(self.hand - self.obj) < 0.015
        if self.grasp >= 2 and self.cmd <= 0:
            ok = np.linalg.norm(self.obj[:2] - self.goal0[:2]) < 0.015 and self.obj[2] > self.goal0[2] - 0.01
            self.obj = np.r_[self.obj[:2], self.goal0[2] if ok else TABLE + 0.021]
            self.done, self.grasp = ok, 0
        self.grasp = self.grasp + 1 if (near and self.cmd > 0) else (self.grasp if self.cmd > 0 else 0)
        if self.grasp >= 2:
            self.obj = self.hand.copy()
        self.steps += 1

    def feature_vector(self):
        w = 0.08 if self.cmd <= -1 else 0.047 if self.grasp else 0.08 - 0.04 * (self.cmd + 1) / 2
        return np.r_[self.hand, self.obj, w, self.cmd, TABLE, 0, 0, 0, self.goal0, 0.0, np.nan]  # no yaw servo

    def success(self):
        return bool(self.done)

    def close(self):
        pass


def _samples(env, phases, n_eps=40, seed=0):
    from robosuite_bridge.tasks import PhaseExplorer

    eps = []
    for k in range(n_eps):
        ex = PhaseExplorer(TaskSamples.concat(eps), phases, 0.95, 0.2)
        rng = np.random.default_rng([seed, k])
        ep, *_ = run_task_episode(env, phases, lambda i, c, x=ex, r=rng: x.act(i, c, r), [seed, k], episode=k)
        eps.append(ep)
    return TaskSamples.concat(eps)


@pytest.fixture(scope="module")
def stack_data():
    return _samples(FakeStack(), phases_for("stack"))


def test_samples_have_task_features_and_phase_switches(stack_data):
    d = stack_data
    assert d.F.shape[1] == N_TASK_FEAT and len(d) > 100
    assert set(np.unique(d.phase)) >= {0, 1}
    g, s = switch_cells(d, 0, phases_for("stack"))
    assert len(g) > 0 and set(g.tolist()) == {phases_for("stack")[0].d.goal_cell}
    # switches are where one phase's last F2 is the next phase's first F
    idx = np.flatnonzero((d.phase[:-1] == 0) & (d.phase[1:] == 1) & (d.episode[:-1] == d.episode[1:]))
    np.testing.assert_array_equal(d.F2[idx], d.F[idx + 1])


def test_stack_models_check_compose_and_satisfy_theorem3_report(stack_data):
    phases = phases_for("stack")
    m = build_task_models(stack_data, phases)
    m.check()
    assert len(m.mdps) == 3 and len(m.interfaces) == 2
    for (inc, out), ph in zip(m.interfaces, phases):
        assert inc.source.n_actions == 0 and inc.source.n_states == len(ph.terminal_cells())
        assert out.target is m.mdps[phases.index(ph) + 1]
    assert all(M.is_exact for M in m.mdps)
    pol = solve_task(m, 0.95, report=True)
    assert pol.forward_moving is True and pol.report is not None and "Theorem 3" in str(pol.report)
    st = solve_task(m, 0.95, mode="stitched")
    for t, M in zip(pol.tables + st.tables, m.mdps + m.mdps):
        assert t.shape == (M.n_states,)


def _episode(phases, choose, seed, retry, env=None):
    from robosuite_bridge.tasks import run_task_episode as run

    return run(env or FakeStack(), phases, choose, [seed, 0], retry=retry)


def test_retry_sends_a_failed_phase_back_to_reach_within_the_budget(stack_data):
    """TaskSpec.retry (the paper's reset to M_0): a lift that rises without the cube runs out its
    horizon, and the episode goes on at reach, in the same simulator episode, until the budget."""
    from robosuite_bridge.tasks import PhaseExplorer, episode_budget

    phases = phases_for("stack")
    ex = PhaseExplorer(stack_data, phases, 0.95, 0.0)
    up_open = [phases[1].action_name(a) for a in range(phases[1].n_actions)].index("up1/open")
    choose = lambda i, c: up_open if i == 1 else ex.act(i, c, None, 0.0)  # noqa: E731
    s0, ok0, n0, why0 = _episode(phases, choose, 3, retry=False)
    s1, ok1, n1, why1 = _episode(phases, choose, 3, retry=True)
    assert not ok0 and why0 == "lift_horizon" and list(s0.phase).count(1) == phases[1].horizon
    assert not ok1 and n1 == episode_budget(phases) == 60 + 25 + 30 and why1.endswith("_budget")
    back = np.flatnonzero((s1.phase[:-1] == 1) & (s1.phase[1:] == 0))
    assert len(back) >= 1 and back[0] == n0 - 1  # reach again right where the lift ran out
    np.testing.assert_array_equal(s1.F[n0], s1.F2[n0 - 1])  # the same simulator episode goes on


def test_retry_never_loses_an_episode_it_would_have_won(stack_data):
    """Up to its first failure an episode with retry is the episode without it (the policy and the
    simulator are deterministic), so every success without retry is one with it, in as many steps."""
    from robosuite_bridge.tasks import PhaseExplorer

    phases = phases_for("stack")
    ex = PhaseExplorer(stack_data, phases, 0.95, 0.0)
    won = lost = 0
    for seed in range(8):
        for lift_pick in (None, 2):  # the explorer's lift, or hold0/open for ever (a lift horizon)
            choose = lambda i, c, a=lift_pick: a if (i == 1 and a is not None) else ex.act(i, c, None, 0.0)  # noqa: E731
            s0, ok0, n0, why0 = _episode(phases, choose, seed, retry=False)
            s1, ok1, n1, _ = _episode(phases, choose, seed, retry=True)
            np.testing.assert_array_equal(s1.F[:n0], s0.F)
            np.testing.assert_array_equal(s1.action[:n0], s0.action)
            if ok0:
                won += 1
                assert ok1 and n1 == n0
            else:
                lost += 1
                assert n1 > n0 or why0.endswith("_budget")
    assert won and lost  # both kinds of episode were checked


def _option_and_episodes(monkeypatch, argv, key):
    """``argv``'s phase options parsed, and a list that records each ``study.run_task_episode`` call as
    (a training episode?, its keyword ``key``) from then on."""
    import argparse

    from robosuite_bridge import study

    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    seen: list = []
    real = study.run_task_episode
    monkeypatch.setattr(study, "run_task_episode", lambda *a, **k: seen.append(("episode" in k, k.get(key))) or real(*a, **k))
    return study.phase_overrides(ap.parse_args(argv)), seen


def test_retry_option_reaches_every_training_and_evaluation_episode(tmp_path, monkeypatch):
    from robosuite_bridge import study

    overrides, seen = _option_and_episodes(monkeypatch, ["--retry", "on"], "retry")
    assert overrides == {"retry": True}
    spec = study.replace(study.TASKS["stack"], retry=True)
    study.run("stack", "compositional", 0, 300, tmp_path, 150, 2, env=FakeStack(), log=lambda *_: None, spec=spec)
    assert len(seen) > 4 and all(r for _, r in seen) and {t for t, _ in seen} == {True, False}
    seen.clear()
    study.heldout(tmp_path, "stack", [0], 2, env_for=lambda t, s: FakeStack(), log=lambda *_: None, spec=spec)
    assert seen == [(False, True)] * 2


def test_retry_stops_at_a_failure_with_no_step_since_the_last_reset():
    """A chain whose first phase fails where it starts (a lift with the hand 6 cm off the cube:
    its xy abort) ends at that failure instead of resetting for ever."""
    lift = phases_for("stack")[1]
    s, ok, n, why = _episode((lift,), lambda i, c: 0, 0, retry=True)
    assert (ok, n, why, len(s)) == (False, 0, "lift_abort", 0)


def _authors(phases, choose, seed, authors, env=None):
    from robosuite_bridge.tasks import run_task_episode as run

    return run(env or FakeStack(), phases, choose, [seed, 0], authors=authors)


def test_authors_episode_ends_only_at_success_or_the_time_limit(stack_data):
    """TaskSpec.authors_episode (their evaluate(), docs round 46): a lift that rises without the cube
    runs out no horizon of its own; the episode goes on in the lift, never back to reach, to the limit."""
    from robosuite_bridge.tasks import AUTHORS_EPISODE, PhaseExplorer

    phases = phases_for("stack")
    ex = PhaseExplorer(stack_data, phases, 0.95, 0.0)
    up_open = [phases[1].action_name(a) for a in range(phases[1].n_actions)].index("up1/open")
    choose = lambda i, c: up_open if i == 1 else ex.act(i, c, None, 0.0)  # noqa: E731
    s0, ok0, n0, why0 = _episode(phases, choose, 3, retry=False)
    s1, ok1, n1, why1 = _authors(phases, choose, 3, AUTHORS_EPISODE["stack"])
    assert not ok0 and why0 == "lift_horizon" and n0 < 75
    assert (ok1, n1, why1, len(s1)) == (False, 75, "lift_limit", 75)
    assert np.all(np.diff(s1.phase) >= 0)  # the sub-tasks switch one way
    np.testing.assert_array_equal(s1.F[:n0], s0.F)


def test_authors_episode_is_ours_up_to_its_first_failure_or_the_limit(stack_data):
    """Deterministic policy and simulator: the two episodes agree step by step until ours fails or
    the authors' limit comes; a success of ours within the limit is theirs in as many steps, and a
    later one is theirs lost at the limit."""
    from robosuite_bridge.tasks import AuthorsEpisode, PhaseExplorer

    phases = phases_for("stack")
    ex = PhaseExplorer(stack_data, phases, 0.95, 0.0)
    seen = Counter()
    for seed in range(8):
        for limit, moved in ((75, None), (20, None), (75, 0.01)):  # the cube moves in lift and place, not reach
            for lift_pick in (None, 2):  # the explorer's lift, or hold0/open for ever (a lift horizon)
                choose = lambda i, c, a=lift_pick: a if (i == 1 and a is not None) else ex.act(i, c, None, 0.0)  # noqa: E731
                s0, ok0, n0, why0 = _episode(phases, choose, seed, retry=False)
                s1, ok1, n1, why1 = _authors(phases, choose, seed, AuthorsEpisode(limit, moved))
                m = min(n0, limit)
                np.testing.assert_array_equal(s1.F[:m], s0.F[:m])
                np.testing.assert_array_equal(s1.action[:m], s0.action[:m])
                assert n1 <= limit and (ok1 or (n1 == limit and why1.endswith("_limit")))
                if ok0 and n0 <= limit:
                    assert ok1 and n1 == n0
                    seen["won"] += 1
                elif ok0:
                    assert not ok1 and why1.endswith("_limit")
                    seen["late"] += 1
                else:
                    assert n1 >= m
                    seen["lost"] += 1
    assert set(seen) == {"won", "late", "lost"}  # every kind of episode was checked


class _Pushed(FakeStack):
    """The object slides 4 mm a step while nothing holds it (a hand pushing it)."""

    def step(self, a):
        super().step(a)
        if not self.grasp:
            self.obj = self.obj + np.array([0.004, 0.0, 0.0])


def test_authors_reach_fails_when_the_object_moved_from_its_start():
    """Can's one failure criterion (their pick_place_can.py): the object more than reach_moved m from
    its position at reset, in reach: after 3 steps of 4 mm (1.2 cm), not after 2 (0.8 cm)."""
    from robosuite_bridge.tasks import AUTHORS_EPISODE, AuthorsEpisode

    phases = phases_for("stack")
    assert AUTHORS_EPISODE["can"] == AuthorsEpisode(100, 0.01) and AUTHORS_EPISODE["stack"].reach_moved is None
    s, ok, n, why = _authors(phases, lambda i, c: 0, 0, AuthorsEpisode(100, 0.01), env=_Pushed())
    assert (ok, n, why) == (False, 3, "reach_moved")
    s, ok, n, why = _authors(phases, lambda i, c: 0, 0, AuthorsEpisode(100), env=_Pushed())
    assert n == 100 and why.endswith("_limit")


def test_reach_moved_ends_our_episode_where_the_authors_reach_fails():
    """TaskSpec.reach_moved (the authors' Can failure in training and in our evaluation): the episode
    ends when the object lies more than reach_moved from its reset position, at the step the authors'
    episode ends; off, the reach goes on pushing."""
    from robosuite_bridge.tasks import AuthorsEpisode

    phases = phases_for(replace(TASKS["stack"], reach_moved=0.01))
    assert phases[0].fail_moved == 0.01 and phases_for("stack")[0].fail_moved is None
    _, ok, n, why = _episode(phases, lambda i, c: 0, 0, retry=False, env=_Pushed())
    assert (ok, n, why) == (False, 3, "reach_moved")
    assert _authors(phases, lambda i, c: 0, 0, AuthorsEpisode(100, 0.01), env=_Pushed())[2:] == (3, "reach_moved")
    assert _episode(phases_for("stack"), lambda i, c: 0, 0, retry=False, env=_Pushed())[3] == "reach_horizon"


def _reach_samples():
    """Reach samples from one cell c (the hand 5 cm above the object at its reset position): episode 0,
    action 4 pushes the object 2 cm and stops 3 cm above it, then action 0 from there; episode 1,
    action 5 to that same offset with the object where it was; episode 2, action 6 pushes it and ends
    in the reached box (the goal)."""
    rows = []
    for ep, a, push, dz in ((0, 4, 0.02, 0.03), (1, 5, 0.0, 0.03), (2, 6, 0.02, 0.0)):
        f = np.zeros(N_TASK_FEAT)
        f[3:6] = (0.0, 0.0, TABLE + 0.02)
        f[0:3] = f[3:6] + (0.0, 0.0, 0.05)
        f2 = f.copy()
        f2[3:6] = f[3:6] + (push, 0.0, 0.0)
        f2[0:3] = f2[3:6] + (0.0, 0.0, dz)
        rows.append((f, f2, ep, a))
        if ep == 0:
            rows.append((f2, f2 + np.r_[0.0, 0.0, -0.01, np.zeros(N_TASK_FEAT - 3)], ep, 0))
    F, F2, ep, a = zip(*rows)
    n = len(rows)
    return TaskSamples(np.array(F), np.array(F2), np.zeros(n, np.int8), np.array(a, np.int16), np.zeros(n, bool),
                       np.array(ep, np.int64))


def test_reach_moved_sends_a_push_to_the_fail_cell_and_the_optimum_around_it():
    """With reach_moved, a transition that moved the object enters reach's absorbing fail cell (no
    goal bonus, no actions, nothing sampled from it), so the model values the clean action above the
    push; without it the push and the clean action are the same transition."""
    from robosuite_bridge.loop import explore_q
    from robosuite_bridge.tasks import phase_estimate

    on, off = phases_for(replace(TASKS["stack"], reach_moved=0.01))[0], phases_for("stack")[0]
    assert (on.n_cells, on.fail_cell, off.fail_cell) == (off.n_cells + 1, off.n_cells, None)
    assert on.dead_cells() == (on.d.goal_cell, on.fail_cell) and off.dead_cells() == (off.d.goal_cell,)
    data = _reach_samples()
    c, c2 = (int(x) for x in on.cells(data.F[:2]))
    e_on, e_off = phase_estimate(data, 0, on), phase_estimate(data, 0, off)
    assert sorted(e_on.pairs.tolist()) == [[c, 4], [c, 5], [c, 6]]  # the step after the push: from the fail cell
    assert sorted(e_off.pairs.tolist()) == sorted([[c, 4], [c, 5], [c, 6], [c2, 0]])
    T = {int(a): t for (_, a), t in zip(e_on.pairs, e_on.to_mdp().T.toarray())}
    assert T[4][on.fail_cell] == T[6][on.fail_cell] == 1 and T[5][c2] == 1
    r_on, r_off = ({int(a): r for (x, a), r in zip(e.pairs, e.R_float) if x == c} for e in (e_on, e_off))
    assert r_on[4] == pytest.approx(r_on[5]) == pytest.approx(r_off[4]) == pytest.approx(0.02)
    assert r_on[6] == pytest.approx(0.05) and r_off[6] == pytest.approx(10.05)  # a push earns no goal bonus
    q_on = explore_q(e_on, on.explore_prior(), on.dead_cells(), 0.95)
    q_off = explore_q(e_off, off.explore_prior(), off.dead_cells(), 0.95)
    assert q_on.shape == (on.n_cells, on.n_actions) and not np.any(q_on[on.fail_cell])
    assert q_on[c, 5] > q_on[c, 4] + 5 and q_off[c, 4] == pytest.approx(q_off[c, 5])


def test_reach_moved_is_a_small_distance_of_a_first_reach_and_not_retry():
    for bad in (-0.01, 0.5, True):
        with pytest.raises(ConfigurationError, match="reach_moved"):
            replace(TASKS["can"], reach_moved=bad)
    with pytest.raises(ConfigurationError, match="not with retry"):
        replace(TASKS["stack"], reach_moved=0.01, retry=True)
    with pytest.raises(ConfigurationError, match=r"not with retry.*--reach-moved 0"):  # Can's default since round 48
        replace(TASKS["can"], retry=True)
    assert replace(TASKS["can"], retry=True, reach_moved=0.0).retry  # the runs of round 43
    assert TASKS["can"].reach_moved == 0.01 and all(TASKS[t].reach_moved == 0.0 for t in ("lift", "stack", "nut"))


def test_the_baseline_runs_without_the_zigzags_reach_failure_and_diagonals():
    """``study.baseline_spec``: the monolithic MDP has neither (every baseline run), whatever the
    task's defaults (Can's reach_moved since round 48, its place_grip since 51, its place diagonals since
    59); set to anything else they are refused."""
    from robosuite_bridge import study

    for task in TASKS:
        b = study.baseline_spec(task, TASKS[task])
        assert b.reach_moved == 0.0 and b.diagonal == () and b.commits == TASKS[task].commits
        assert b == replace(TASKS[task], reach_moved=0.0, diagonal=(), place_grip=None)
        assert study.baseline_spec(task, b) == b  # given off explicitly
    assert study.baseline_spec("can", TASKS["can"]) != TASKS["can"]
    for bad in (replace(TASKS["can"], reach_moved=0.02), replace(TASKS["can"], diagonal=("reach", "place")),
                replace(TASKS["can"], place_commit=True), replace(TASKS["can"], authors_episode=True)):
        with pytest.raises(ConfigurationError, match="not the baseline"):
            study.baseline_spec("can", bad)


class _Falling(FakeStack):
    """The object is reset 6 cm up and falls straight down in two steps, as Nut's nut (round 52); it
    slides 4 mm a step from the third step on when ``push``."""

    def __init__(self, push=False):
        super().__init__()
        self.push = push

    def reset(self, seed=None):
        super().reset(seed)
        self.obj[2] += 0.06
        self.t = 0

    def step(self, a):
        super().step(a)
        self.t += 1
        if not self.grasp:
            self.obj[2] = max(self.obj[2] - 0.03, TABLE + 0.021)
            if self.push and self.t >= 3:
                self.obj = self.obj + np.array([0.004, 0.0, 0.0])


def test_reach_moved_measures_the_push_in_the_plane_where_the_object_falls_at_the_reset():
    """Round 52 (``ReachPhase.fail_plane``): where the object falls straight down after the reset (every
    task but Can, ``AT_REST_AT_RESET``), ``--reach-moved`` measures the push in the table's plane, so the
    fall alone fails no reach, in the episode, in the model and in ``pushed``; a push in x still does.
    Measured in space (the fail_plane False of Can) the fall would fail every reach at its first step."""
    from robosuite_bridge.diagnose import object_pushed
    from robosuite_bridge.tasks import AT_REST_AT_RESET, object_moved, phase_estimate, pushed

    assert AT_REST_AT_RESET == ("can",)
    assert not phases_for("can")[0].fail_plane and all(phases_for(t)[0].fail_plane for t in ("lift", "stack", "nut"))
    assert pushed([0.0, 0.0, -0.06], plane=True) == 0.0 and pushed([0.0, 0.0, -0.06]) == pytest.approx(0.06)
    assert pushed([[0.003, 0.004, 0.1]], plane=True) == pytest.approx([0.005])
    ph = phases_for(replace(TASKS["nut"], reach_moved=0.01))
    assert ph[0].fail_moved == 0.01 and ph[0].fail_plane
    stack = phases_for(replace(TASKS["stack"], reach_moved=0.01))
    in_space = (replace(stack[0], fail_plane=False),) + tuple(stack[1:])
    assert _episode(in_space, lambda i, c: 0, 0, retry=False, env=_Falling())[2:] == (1, "reach_moved")
    d, ok, n, why = _episode(stack, lambda i, c: 0, 0, retry=False, env=_Falling())
    assert why == "reach_horizon" and n == stack[0].horizon
    assert np.all(object_moved(d, plane=True)[1] == 0.0) and np.all(object_moved(d)[1][1:] > 0.05)
    assert object_pushed(d, 0, 0.01, plane=True)["pushed"] == 0 and object_pushed(d, 0, 0.01)["pushed"] == 1
    into_fail = [phase_estimate(d, 0, p[0]).counts[:, [p[0].fail_cell]].sum() for p in (stack, in_space)]
    assert into_fail[0] == 0 and into_fail[1] == 1  # the model's absorbing cell: in space the fall enters it
    _, ok, n, why = _episode(stack, lambda i, c: 0, 0, retry=False, env=_Falling(push=True))
    assert (ok, n, why) == (False, 5, "reach_moved")  # 4 mm a step from the third: 1.2 cm after the fifth


def test_reach_moved_option_reaches_training_and_evaluation(tmp_path):
    """``--reach-moved``: a run with it ends its training and evaluation episodes where the object was
    pushed 1 cm (every reach of ``_Pushed`` pushes it, so none lasts beyond 3 steps)."""
    import argparse

    from robosuite_bridge import study

    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--reach-moved", "0.01"])) == {"reach_moved": 0.01}
    spec = replace(TASKS["stack"], reach_moved=0.01)
    assert study.heldout_name("stack", replace(spec, authors_episode=True)) == "heldout_moved0.01_authorson.csv"
    rows = study.run("stack", "compositional", 0, 60, tmp_path, 30, 2, env=_Pushed(), log=lambda *_: None, spec=spec)
    d = TaskSamples.load(tmp_path / "stack" / "compositional" / "seed_0" / "samples.npz")
    assert len(d) >= 60 and np.all(d.phase == 0) and np.bincount(d.episode).max() == 3
    assert all(r["outcomes"] == "reach_moved=2" for r in rows)


def test_diagonal_moves_come_after_every_other_action_of_the_phases_named():
    """TaskSpec.diagonal: reach, transport and place get the four xy diagonals at their first
    magnitude, appended, so every other action keeps its index, name and command; the phases not
    named are as without diagonals (Can's default names place since round 59)."""
    for task, named in (("nut", ("reach", "place")), ("can", ("transport",)), ("can", ("reach", "transport", "place"))):
        base, diag = phases_for(replace(TASKS[task], diagonal=())), phases_for(replace(TASKS[task], diagonal=named))
        for b, d in zip(base, diag):
            extra = 4 if b.name in named else 0
            assert d.n_actions == b.n_actions + extra
            for a in range(b.n_actions):
                assert d.action_name(a) == b.action_name(a)
                np.testing.assert_array_equal(d.command(a, np.zeros(N_TASK_FEAT), {}), b.command(a, np.zeros(N_TASK_FEAT), {}))
            names = [d.action_name(a) for a in range(b.n_actions, d.n_actions)]
            assert names == ([] if not extra else ["+x+y*1", "+x-y*1", "-x+y*1", "-x-y*1"])
            for a in range(b.n_actions, d.n_actions):
                cmd = d.command(a, np.zeros(N_TASK_FEAT), {})
                assert np.all(np.abs(cmd[:2]) == 1.0) and cmd[2] == 0.0
                assert len(cmd) == 4 and cmd[3] == (-1.0 if b.name == "reach" else 1.0)  # reach open, the carries closed
    assert [phases_for("stack")[0].action_name(a) for a in (0, 5, 11)] == ["+x*1", "-z*1", "-z*0.3"]


def test_diagonal_reach_prior_takes_the_diagonal_toward_an_object_off_in_x_and_y():
    """The explorer's nominal prior knows a diagonal step closes an (x, y) offset faster than an axis step."""
    from robosuite_bridge.loop import explore_q
    from robosuite_bridge.tasks import phase_estimate

    ph = phases_for(replace(TASKS["nut"], diagonal=("reach",)))[0]
    f = np.zeros(N_TASK_FEAT)
    f[3:6] = (0.0, 0.0, TABLE + 0.02)
    f[0:3] = f[3:6] + (-0.07, -0.07, 0.0)
    c = int(ph.cells(f)[0])
    e = phase_estimate(TaskSamples.empty(), 0, ph)
    q = explore_q(e, ph.explore_prior(), ph.dead_cells(), 0.95)
    assert ph.action_name(int(np.argmax(q[c]))) == "+x+y*1"


def test_descending_moves_come_after_the_diagonals_of_the_phases_named():
    """TaskSpec.descend: each first-magnitude xy move (+-x, +-y, then the diagonals where the phase
    has them) with -z at that magnitude, appended after every other action (which keeps its index,
    name and command); the phases not named are unchanged."""
    for task, diag, named in (("can", (), ("reach", "place")), ("nut", ("reach", "place"), ("reach", "place")),
                              ("can", ("transport",), ("reach", "transport"))):
        base = phases_for(replace(TASKS[task], diagonal=diag))
        desc = phases_for(replace(TASKS[task], diagonal=diag, descend=named))
        for b, d in zip(base, desc):
            lateral = ["+x", "-x", "+y", "-y"] + (["+x+y", "+x-y", "-x+y", "-x-y"] if b.name in diag else [])
            extra = len(lateral) if b.name in named else 0
            assert d.n_actions == b.n_actions + extra
            for a in range(b.n_actions):
                assert d.action_name(a) == b.action_name(a)
                np.testing.assert_array_equal(d.command(a, np.zeros(N_TASK_FEAT), {}), b.command(a, np.zeros(N_TASK_FEAT), {}))
            names = [d.action_name(a) for a in range(b.n_actions, d.n_actions)]
            assert names == ([] if not extra else [f"{v}-z*1" for v in lateral])
            for a in range(b.n_actions, d.n_actions):
                cmd = d.command(a, np.zeros(N_TASK_FEAT), {})
                assert cmd[2] == -1.0 and np.count_nonzero(cmd[:2]) == (1 if a < b.n_actions + 4 else 2)
                assert cmd[3] == (-1.0 if b.name == "reach" else 1.0)  # reach open, the carries closed
    for task, bad in (("nut", ("lift",)), ("stack", ("transport",))):
        with pytest.raises(ConfigurationError, match="descend names"):
            replace(TASKS[task], descend=bad)


def test_descending_reach_prior_takes_the_step_that_travels_and_descends():
    """The explorer's nominal prior knows a step moving in x and down closes an (x, z) offset
    faster than either axis alone."""
    from robosuite_bridge.loop import explore_q
    from robosuite_bridge.tasks import phase_estimate

    ph = phases_for(replace(TASKS["can"], descend=("reach",)))[0]
    f = np.zeros(N_TASK_FEAT)
    f[3:6] = (0.0, 0.0, TABLE + 0.02)
    f[0:3] = f[3:6] + (-0.07, 0.0, 0.07)
    c = int(ph.cells(f)[0])
    q = explore_q(phase_estimate(TaskSamples.empty(), 0, ph), ph.explore_prior(), ph.dead_cells(), 0.95)
    assert ph.action_name(int(np.argmax(q[c]))) == "+x-z*1"


def test_descend_option_reaches_the_spec_and_is_not_the_baselines():
    import argparse

    from robosuite_bridge import study

    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--descend", "reach,place"])) == {"descend": ("reach", "place")}
    assert study.phase_overrides(ap.parse_args(["--descend", "none"])) == {"descend": ()}
    spec = replace(TASKS["nut"], diagonal=("reach", "place"), descend=("reach", "place"))
    assert study.heldout_name("nut", spec) == "heldout_diagreach-place_descreach-place.csv"
    assert study.heldout_name("can", TASKS["can"]) == "heldout.csv"
    with pytest.raises(ConfigurationError, match="not the baseline"):
        study.baseline_spec("can", replace(TASKS["can"], descend=("reach",)))
    assert study.baseline_spec("can", replace(TASKS["can"], descend=())).descend == ()


def test_place_commit_keeps_the_grip_opening_after_the_first_open():
    """TaskSpec.place_commit: place's ``hold_open``, Nut's since round 3 (its place unchanged by the
    field), an option for Can and Stack; after the phase's first ``open`` a move keeps the gripper
    opening, without it the move closes the grip again.  Refused without a place phase and by the
    baseline; the option reaches the spec and names its held-out CSVs."""
    import argparse

    from robosuite_bridge import study
    from robosuite_bridge.tasks import NUT_XY, PlaceDiscretizer

    nut = phases_for("nut")[-1]
    assert nut == PlaceDiscretizer(edges_xy=NUT_XY, horizon=60, hold_open=True, release_hold_gain=2.0,
                                   random_open_xy=0.05, centre_xy=0.002, hold_yaw=True)
    assert not phases_for(replace(TASKS["nut"], place_commit=False))[-1].hold_open
    assert not phases_for("can")[-1].hold_open and not phases_for("stack")[-1].hold_open
    f = np.zeros(N_TASK_FEAT)
    for task in ("can", "stack"):
        off, on = phases_for(task)[-1], phases_for(replace(TASKS[task], place_commit=True))[-1]
        assert replace(on, hold_open=False) == off
        opening = int(np.flatnonzero(on.still)[0])
        for P, grip in ((off, 1.0), (on, -1.0)):
            ctx: dict = {}
            P.start(f, ctx)
            assert P.command(0, f, ctx)[3] == 1.0  # before any open: the move holds the grip closed
            assert P.command(opening, f, ctx)[3] == -1.0
            assert P.command(0, f, ctx)[3] == grip  # after it: committed, or closed again
            P.start(f, ctx)
            assert P.command(0, f, ctx)[3] == 1.0  # a new place phase: not committed yet
    assert study.heldout_name("nut", replace(TASKS["nut"], place_commit=True)) == "heldout.csv"  # Nut's own
    for task, bad in (("lift", True), ("can", "on"), ("can", 1)):
        with pytest.raises(ConfigurationError, match="place_commit is on or off"):
            replace(TASKS[task], place_commit=bad)
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--place-commit", "on"])) == {"place_commit": True}
    assert study.heldout_name("can", replace(TASKS["can"], place_commit=True)) == "heldout_commiton.csv"
    assert study.heldout_name("nut", replace(TASKS["nut"], place_commit=False)) == "heldout_commitoff.csv"
    assert study.heldout_name("nut", TASKS["nut"]) == "heldout.csv"


def test_diagonal_names_phases_that_move_the_hand_in_xy():
    import argparse

    from robosuite_bridge import study

    for task, bad in (("nut", ("lift",)), ("nut", ("transport",)), ("stack", ("reach", "carry"))):
        with pytest.raises(ConfigurationError, match="diagonal names"):
            replace(TASKS[task], diagonal=bad)
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--diagonal", "reach,place"])) == {"diagonal": ("reach", "place")}
    assert study.phase_overrides(ap.parse_args(["--diagonal", "none"])) == {"diagonal": ()}
    assert study.heldout_name("nut", replace(TASKS["nut"], diagonal=("reach", "place"))) == "heldout_diagreach-place.csv"
    # Can's default since round 59 (place's diagonals); without them, as every Can run before it, "none"
    assert TASKS["can"].diagonal == ("place",) and all(TASKS[t].diagonal == () for t in ("lift", "stack", "nut"))
    assert study.heldout_name("can", replace(TASKS["can"], diagonal=())) == "heldout_diagnone.csv"
    assert study.heldout_name("can", replace(TASKS["can"], diagonal=("place",))) == "heldout.csv"
    assert study.heldout_name("nut", replace(TASKS["nut"], descend=("reach",))) == "heldout_descreach.csv"


def test_authors_episode_is_not_retry():
    from robosuite_bridge.tasks import AUTHORS_EPISODE

    with pytest.raises(ConfigurationError, match="two different episodes"):
        run_task_episode(FakeStack(), phases_for("stack"), lambda i, c: 0, [0, 0], retry=True,
                         authors=AUTHORS_EPISODE["stack"])
    with pytest.raises(ConfigurationError, match="two different episodes"):
        replace(TASKS["stack"], retry=True, authors_episode=True)
    assert replace(TASKS["can"], authors_episode=True).authors == AUTHORS_EPISODE["can"] and TASKS["can"].authors is None


def test_authors_episode_option_reaches_evaluation_episodes_only(tmp_path, monkeypatch):
    from robosuite_bridge import study
    from robosuite_bridge.tasks import AUTHORS_EPISODE

    overrides, seen = _option_and_episodes(monkeypatch, ["--authors-episode", "on"], "authors")
    assert overrides == {"authors_episode": True}
    spec = study.replace(study.TASKS["stack"], authors_episode=True)
    study.run("stack", "compositional", 0, 300, tmp_path, 150, 2, env=FakeStack(), log=lambda *_: None, spec=spec)
    train = [a for t, a in seen if t]
    evals = [a for t, a in seen if not t]
    assert len(train) > 4 and train.count(None) == len(train)  # training episodes: ours
    assert len(evals) == 4 and all(a == AUTHORS_EPISODE["stack"] for a in evals)  # 2 checkpoints x 2 episodes
    seen.clear()
    study.heldout(tmp_path, "stack", [0], 2, env_for=lambda t, s: FakeStack(), log=lambda *_: None, spec=spec)
    assert seen == [(False, AUTHORS_EPISODE["stack"])] * 2
    assert (tmp_path / "stack" / "compositional" / "heldout_authorson.csv").exists()
    for bad in (spec, replace(TASKS["stack"], reach_moved=0.01), replace(TASKS["stack"], diagonal=("place",)),
                replace(TASKS["stack"], place_commit=True)):
        with pytest.raises(ConfigurationError, match="not the baseline"):
            study.run("stack", "baseline", 0, 300, tmp_path, 150, 2, env=FakeStack(), log=lambda *_: None, spec=bad)


def test_pessimistic_models_lower_rare_pairs_most(stack_data):
    phases = phases_for("stack")
    plain, pess = build_task_models(stack_data, phases), build_task_models(stack_data, phases, pessimism=Pessimism(1.0))
    pess.check()
    for a, b in zip(plain.ests, pess.ests):
        np.testing.assert_allclose(a.R_float - b.R_float, 1.0 / np.sqrt(a.n))
        assert (a.counts != b.counts).nnz == 0


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(0, 4), st.sampled_from([0.0, 0.5, 2.0]))
def test_stay_pseudo_samples_shrink_each_pair_towards_no_effect(seed, k, c):
    """Pessimism(c, k): every sampled pair gets k samples on its own cell with reward 0, so
    T(own) = (count + k) / (n + k), R = n mean / (n + k) - c / sqrt(n); n stays the real count;
    k = 0 is the plain estimate."""
    rng = np.random.default_rng(seed)
    m, nc, na = int(rng.integers(1, 60)), 6, 3
    cells, acts, nxt = rng.integers(0, nc, m), rng.integers(0, na, m), rng.integers(0, nc, m)
    rew = rng.normal(size=m)
    base = estimate(cells, acts, nxt, rew, nc, na)
    e = estimate(cells, acts, nxt, rew, nc, na, pessimism=c, stay=k)
    np.testing.assert_array_equal(e.pairs, base.pairs)
    np.testing.assert_array_equal(e.n, base.n)
    own = (np.arange(len(e.pairs)), e.pairs[:, 0])
    diff = (e.counts - base.counts).toarray()
    assert (diff[own] == k).all() and diff.sum() == k * len(e.pairs)
    np.testing.assert_allclose(e.R_float, base.R_float * base.n / (base.n + k) - c / np.sqrt(base.n))
    M = e.to_mdp()  # exact: T(own) = (count + k) / (n + k) as a rational
    assert M.is_exact
    num = M.T_num_csr
    for i, (cell, _) in enumerate(e.pairs):
        assert Fraction(int(num[i, cell]), int(M.T_den[i])) == Fraction(int(base.counts[i, cell]) + k, int(e.n[i]) + k)


def test_stay_phases_give_the_pseudo_samples_to_the_named_phases_only(stack_data):
    """Pessimism(0, 3, ("place",)): place's estimate is Pessimism(0, 3)'s, reach's and lift's the plain ones."""
    phases = phases_for("stack")
    plain = build_task_models(stack_data, phases)
    every = build_task_models(stack_data, phases, pessimism=Pessimism(0.0, 3))
    place = build_task_models(stack_data, phases, pessimism=Pessimism(0.0, 3, ("place",)))
    place.check()
    for ph, p, a, e in zip(phases, place.ests, plain.ests, every.ests):
        want, other = (e, a) if ph.name == "place" else (a, e)
        assert (p.counts != want.counts).nnz == 0 and (p.counts != other.counts).nnz > 0
        np.testing.assert_array_equal(p.R_float, want.R_float)


def test_stay_phases_must_name_the_tasks_phases():
    with pytest.raises(ValueError, match="'stack'.*'transport'"):
        replace(TASKS["stack"], eval_stay=3, eval_stay_phases=("transport",))
    with pytest.raises(ValueError, match="stay_phases"):
        Pessimism(0.0, 3, "place")


def test_pessimism_by_replaces_c_in_the_named_phases_only(stack_data):
    """Pessimism(0, reward_by=(("place", 1.0),)): place's estimate is Pessimism(1)'s, reach's and lift's c = 0's."""
    phases = phases_for("stack")
    plain = build_task_models(stack_data, phases)
    every = build_task_models(stack_data, phases, pessimism=Pessimism(1.0))
    place = build_task_models(stack_data, phases, pessimism=Pessimism(0.0, reward_by=(("place", 1.0),)))
    assert Pessimism(0.5, reward_by=(("place", 0.1),)).reward_for("place") == 0.1
    assert Pessimism(0.5, reward_by=(("place", 0.1),)).reward_for("lift") == 0.5
    for ph, p, a, e in zip(phases, place.ests, plain.ests, every.ests):
        want, other = (e, a) if ph.name == "place" else (a, e)
        np.testing.assert_array_equal(p.R_float, want.R_float)
        assert np.any(p.R_float != other.R_float)


def test_pessimism_by_is_checked_where_it_is_made():
    import argparse

    from robosuite_bridge import study
    for bad in ((("place", -1.0),), (("place", float("nan")),), (("place", True),), ("place",),
                (("place", 0.1), ("place", 0.2))):
        with pytest.raises(ValueError, match="reward_by"):
            Pessimism(1.0, reward_by=bad)
    with pytest.raises(ValueError, match="'stack'.*eval_pessimism_by.*'transport'"):
        replace(TASKS["stack"], eval_pessimism_by=(("transport", 0.1),))
    can = replace(TASKS["can"], eval_pessimism_by=(("place", 0.1),))
    assert can.pessimism.reward_for("place") == 0.1 and can.pessimism.reward_for("lift") == 1.0
    assert study.heldout_name("can", can) == "heldout_pbyplace0.1.csv"
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--pessimism-by", "place=0.1,lift=0.5"])) == \
        {"eval_pessimism_by": (("place", 0.1), ("lift", 0.5))}
    with pytest.raises(SystemExit):
        ap.parse_args(["--pessimism-by", "place=x"])


def test_transition_bound_solves_the_named_phases_robustly(stack_data):
    """Pessimism(transition_by=(("lift", c),)): lift's actions get L1 radius c / sqrt(n), the other
    phases 0; the composite is then solved by catmdp.robust, whose values never exceed the nominal
    ones and equal them at c = 0; the option parses, is checked and names its held-out file."""
    import argparse

    from catmdp.robust import robust_value_iteration
    from robosuite_bridge import study
    from robosuite_bridge.tasks import transition_radii

    phases = phases_for("stack")
    m = build_task_models(stack_data, phases)
    assert transition_radii(m, Pessimism()) is None
    radii = transition_radii(m, Pessimism(transition_by=(("lift", 2.0),)))
    for ph, r, e in zip(phases, radii, m.ests):
        np.testing.assert_allclose(r, (2.0 if ph.name == "lift" else 0.0) / np.sqrt(e.n))
    plain, zero = solve_task(m, 0.95), solve_task(m, 0.95, radius=[0 * r for r in radii])
    rob = solve_task(m, 0.95, radius=radii)
    for a, z, b in zip(plain.values, zero.values, rob.values):
        np.testing.assert_allclose(z, a, atol=1e-7)
        assert np.all(b <= a + 1e-7)
    lift = phases.index(next(ph for ph in phases if ph.name == "lift"))
    assert np.any(rob.values[lift] < plain.values[lift] - 1e-3)
    own = robust_value_iteration(m.mdps[lift], 0.95, radii[lift])  # stitched: each phase alone
    st_rob = solve_task(m, 0.95, mode="stitched", radius=radii)
    acts = m.mdps[lift].action_counts > 0  # its goal cells take the next phase's values on the apex
    np.testing.assert_allclose(st_rob.values[lift][acts], own.values[acts], atol=1e-6)
    for bad in ((("lift", -1.0),), (("lift", 0.1), ("lift", 0.2))):
        with pytest.raises(ValueError, match="transition_by"):
            Pessimism(transition_by=bad)
    with pytest.raises(ValueError, match="'stack'.*eval_transition_by.*'transport'"):
        replace(TASKS["stack"], eval_transition_by=(("transport", 0.1),))
    can = replace(TASKS["can"], eval_transition_by=(("lift", 0.5),))
    assert can.pessimism.transition_for("lift") == 0.5 and can.pessimism.transition_for("place") == 0.0
    assert study.heldout_name("can", can) == "heldout_ptlift0.5.csv"
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--pessimism-t", "lift=0.5"])) == {"eval_transition_by": (("lift", 0.5),)}


def test_place_y_splits_the_y_axis_alone():
    """TaskSpec.place_y: place's dy edges, dx's unchanged; a sample's cell splits by its side of the new edge."""
    from robosuite_bridge import study
    from robosuite_bridge.tasks import GOAL, OBJ, WIDE_XY
    ys = tuple(sorted(WIDE_XY + (-0.16,)))
    can = replace(TASKS["can"], place_y=ys)
    P0, P = phases_for("can")[3], phases_for(can)[3]
    assert P.grid.shape == (13, 14) + P0.grid.shape[2:] and P.edges_xy == P0.edges_xy == WIDE_XY
    F = np.zeros((2, N_TASK_FEAT))
    F[:, OBJ] = [[0.17, 0.22, 0.93], [0.17, 0.26, 0.93]]   # before and at bin 2's divider wall
    F[:, GOAL] = [0.198, 0.402, 1.0]
    c0, c = P0.cells(F), P.cells(F)
    assert c0[0] == c0[1] and c[0] != c[1]
    assert np.unravel_index(c, P.grid.shape)[1].tolist() == [2, 3]
    assert study.heldout_name("can", can) == "heldout_py" + "-".join(f"{e:g}" for e in ys) + ".csv"


def test_place_z_splits_the_z_axis_alone():
    """TaskSpec.place_z: place's dz edges, dx's and dy's unchanged; a nut 3.1 and one 5.9 cm below the goal share
    the default's cell and are split by an edge at -0.045."""
    from robosuite_bridge import study
    from robosuite_bridge.tasks import GOAL, OBJ
    zs = (-0.06, -0.045, -0.03, -0.01, 0.01, 0.03, 0.08)
    nut = replace(TASKS["nut"], place_z=zs)
    P0, P = phases_for("nut")[2], phases_for(nut)[2]
    assert P.name == P0.name == "place" and P.edges_z == zs and P0.edges_z == zs[:1] + zs[2:]
    assert P.grid.shape[2] == P0.grid.shape[2] + 1 and P.grid.shape[:2] == P0.grid.shape[:2]
    assert P.edges_xy == P0.edges_xy and P.centre_commits == P0.centre_commits
    F = np.zeros((2, N_TASK_FEAT))
    F[:, GOAL] = [0.2, 0.1, 0.9]
    F[:, OBJ] = [[0.25, 0.1, 0.9 - 0.031], [0.25, 0.1, 0.9 - 0.059]]
    c0, c = P0.cells(F), P.cells(F)
    assert c0[0] == c0[1] and c[0] != c[1]
    assert np.unravel_index(c, P.grid.shape)[2].tolist() == [2, 1]
    assert study.heldout_name("nut", nut) == "heldout_pz" + "-".join(f"{e:g}" for e in zs) + ".csv"


@pytest.mark.parametrize("key, task", [("place_y", "can"), ("place_z", "nut")])
def test_place_edges_must_increase_in_a_place_phase(key, task):
    """TaskSpec.place_y, place_z: edges that do not increase, or a task without place, are refused by name."""
    for bad in ((0.01, -0.01), (0.01, 0.01)):
        with pytest.raises(ValueError, match=key):
            replace(TASKS[task], **{key: bad})
    with pytest.raises(ValueError, match=key):
        replace(TASKS["lift"], **{key: (0.1,)})


def test_pessimism_rejects_bad_bounds():
    for bad in (dict(reward=-1.0), dict(reward=float("nan")), dict(stay=-1), dict(stay=1.5), dict(stay=True)):
        with pytest.raises(ValueError, match="Pessimism"):
            Pessimism(**bad)
    with pytest.raises(ValueError, match="stay"):
        estimate([0], [0], [0], [0.0], 1, 1, stay=-2)


def test_reuse_sources_replace_and_recycle_adds_or_refines(stack_data):
    phases = phases_for("stack")
    half = stack_data.select(stack_data.episode < 20)
    rest = stack_data.select(stack_data.episode >= 20)
    reused = build_task_models(rest, phases, {0: half, 1: half})
    ref = build_task_models(half, phases)
    for i in (0, 1):
        np.testing.assert_array_equal(reused.ests[i].pairs, ref.ests[i].pairs)
        assert (reused.ests[i].counts != ref.ests[i].counts).nnz == 0
    own = build_task_models(rest, phases)
    np.testing.assert_array_equal(reused.ests[2].n, own.ests[2].n)  # later phases: only the new samples
    rec = build_task_models(rest, phases, {1: ("add", half)})
    assert rec.ests[1].n.sum() == ref.ests[1].n.sum() + own.ests[1].n.sum()
    rec.check()
    ref_ = build_task_models(rest, phases, {1: ("refine", half)})  # own pairs: own samples only
    ref_.check()
    n_of = lambda e: dict(zip(map(tuple, e.pairs), e.n))  # noqa: E731
    got, mine, src = n_of(ref_.ests[1]), n_of(own.ests[1]), n_of(ref.ests[1])
    assert set(got) == set(mine) | set(src)
    assert set(mine) & set(src) and set(src) - set(mine)  # the fixture tests both branches
    for pair, n in got.items():
        assert n == mine.get(pair, src.get(pair))
    with pytest.raises(ValueError, match="phase 1"):
        build_task_models(rest, phases, {1: ("mix", half)})


def test_recycle_order_explores_on_own_samples_and_breaks_ties_by_the_recycled_models(stack_data):
    """Fix 36 (``TaskSpec.recycle_order``, source mode ``"order"``): the models are recycle's
    (``"refine"``), the explorer's Q is the task's own, and among its tied actions it picks
    those the recycled models' Q ranks best."""
    from robosuite_bridge import study

    phases = phases_for("stack")
    half = stack_data.select(stack_data.episode < 20)
    rest = stack_data.select(stack_data.episode >= 20)
    a, b = build_task_models(rest, phases, {1: ("order", half)}), build_task_models(rest, phases, {1: ("refine", half)})
    for ea, eb in zip(a.ests, b.ests):
        np.testing.assert_array_equal(ea.pairs, eb.pairs)
        assert (ea.counts != eb.counts).nnz == 0
    own = PhaseExplorer(rest, phases, 0.95, 0.0)
    rec = PhaseExplorer(rest, phases, 0.95, 0.0, sources={1: ("refine", half)})
    ordered = PhaseExplorer(rest, phases, 0.95, 0.0, sources={1: ("order", half)}, warm=own)
    np.testing.assert_allclose(ordered.q[1], own.q[1], atol=1e-5)  # warm start: the same fixed point
    np.testing.assert_allclose(ordered.tie[1], rec.q[1], atol=1e-5)
    assert ordered.tie[0] is None and ordered.tie[2] is None
    rng = np.random.default_rng(0)
    tied = differs = 0
    for c in range(phases[1].n_cells):
        q, t = ordered.q[1][c], ordered.tie[1][c]
        best = np.flatnonzero(q >= q.max() - 1e-12)
        want = set(best[t[best] >= t[best].max() - 1e-12].tolist())
        got = {ordered.act(1, c, rng) for _ in range(30)}
        assert got <= want and ordered.act(1, c, None) in want
        tied += len(best) > 1 and len(want) < len(best)
        r = rec.q[1][c]
        differs += set(np.flatnonzero(r >= r.max() - 1e-12).tolist()).isdisjoint(best.tolist())
    assert tied and differs  # the fixture has ties the block's samples break, and pairs recycle rules out
    lift = TaskSamples.empty()
    can = TASKS["can"]
    src, _ = study.sources_for("recycle", "can", lift, replace(can, recycle_order=True))
    assert [m for m, _ in src.values()] == ["order", "order"]
    assert study.sources_for("compositional", "can", None, replace(can, recycle_order=True)) == ({}, ())
    assert can.recycle_order is False
    assert study.heldout_name("can", replace(can, recycle_order=True)) == "heldout_orderon.csv"
    import argparse

    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--recycle-order", "on"])) == {"recycle_order": True}


def test_recycle_exploit_runs_the_recycled_phases_by_the_exploit_policy(tmp_path, monkeypatch, stack_data):
    """Fix 37 (``TaskSpec.recycle_exploit``): explore episodes also build the exploit policy,
    and ``settled`` lets it act in the recycled phases (reach, lift) only; off, the explore
    episodes never build it."""
    from robosuite_bridge import study

    assert TASKS["can"].recycle_exploit is False
    known, explore = (lambda i, c: 100 + c), (lambda i, c: -c)
    choose = study.settled(known, explore, (0, 1))
    assert [choose(0, 3), choose(1, 4), choose(2, 5), choose(3, 6)] == [103, 104, -5, -6]
    calls = []
    real = study.greedy_chooser
    monkeypatch.setattr(study, "greedy_chooser", lambda *a, **k: calls.append(1) or real(*a, **k))
    lift = stack_data.select(stack_data.phase < 2)
    env = FakeStack(goal=(0.05, 0.3, TABLE + 0.2), can=True)
    for on in (False, True):
        monkeypatch.setitem(study.TASKS, "can", replace(study.TASKS["can"], recycle_exploit=on))
        calls.clear()
        study.run("can", "recycle", 0, 300, tmp_path / str(on), 300, 1, lift=lift, env=env, log=lambda *_: None)
        n_eps = len(list((tmp_path / str(on) / "can" / "recycle" / "seed_0" / "episodes").glob("*.npz")))
        assert n_eps >= 4 and len(calls) == 1 + (n_eps if on else n_eps // 2)  # + the one evaluation
    import argparse

    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--recycle-exploit", "on"])) == {"recycle_exploit": True}


def test_recycle_at_rest_rebases_the_blocks_samples_as_reuse_does(stack_data):
    """``TaskSpec.recycle_at_rest``: recycle's block samples re-based to the can at rest
    (``study.at_rest_of``: the table column 0.03 lower, nothing else); off, the default, they
    are the block's own, and the can's lift model built from them differs."""
    from robosuite_bridge import study

    can = TASKS["can"]
    assert can.recycle_at_rest is False
    src, frozen = study.sources_for("recycle", "can", stack_data, can)
    assert frozen == () and all(m == "refine" and s is stack_data for m, s in src.values())
    on = replace(can, recycle_at_rest=True)
    src, frozen = study.sources_for("recycle", "can", stack_data, on)
    assert frozen == () and sorted(src) == [0, 1] and src[0][1] is src[1][1]
    moved = src[1][1]
    np.testing.assert_array_equal(moved.F[:, 8], stack_data.F[:, 8] - 0.03)
    np.testing.assert_array_equal(moved.F2[:, 8], stack_data.F2[:, 8] - 0.03)
    np.testing.assert_array_equal(np.delete(moved.F, 8, axis=1), np.delete(stack_data.F, 8, axis=1))
    lift = phases_for("can")[1]
    at = stack_data.phase == 1
    assert not np.array_equal(lift.cells(moved.F[at]), lift.cells(stack_data.F[at]))
    assert np.array_equal(phases_for("can")[0].cells(moved.F), phases_for("can")[0].cells(stack_data.F))
    assert study.heldout_name("can", on) == "heldout_atreston.csv"
    import argparse
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--recycle-at-rest", "on"])) == {"recycle_at_rest": True}


def test_recycle_reach_off_recycles_the_lift_alone(stack_data):
    """Fix 38 (``TaskSpec.recycle_reach`` False): only the lift is refined with the block's
    samples; reach's model is the task's own, as compositional's."""
    from robosuite_bridge import study

    can = TASKS["can"]
    assert can.recycle_reach is True
    half = stack_data.select(stack_data.episode < 20)
    rest = stack_data.select(stack_data.episode >= 20)
    src, frozen = study.sources_for("recycle", "can", half, replace(can, recycle_reach=False))
    assert frozen == () and list(src) == [1] and src[1][0] == "refine" and src[1][1] is half
    both, _ = study.sources_for("recycle", "can", half, can)
    phases = phases_for("stack")
    own, lift_only, recycled = (build_task_models(rest, phases, s) for s in ({}, src, both))

    def same(a, b):
        return np.array_equal(a.pairs, b.pairs) and (a.counts != b.counts).nnz == 0
    assert same(lift_only.ests[0], own.ests[0]) and not same(recycled.ests[0], own.ests[0])
    assert same(lift_only.ests[1], recycled.ests[1]) and not same(lift_only.ests[1], own.ests[1])
    assert study.heldout_name("can", replace(can, recycle_reach=False)) == "heldout_recyclereachoff.csv"
    import argparse

    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--recycle-reach", "off"])) == {"recycle_reach": False}


def test_can_chain_has_transport_and_four_components():
    phases = phases_for("can")
    assert [p.name for p in phases] == ["reach", "lift", "transport", "place"]
    data = _samples(FakeStack(goal=(0.05, 0.3, TABLE + 0.2), can=True), phases, n_eps=30)
    m = build_task_models(data, phases)
    m.check()
    assert len(m.interfaces) == 3
    pol = solve_task(m, 0.95)
    assert len(pol.tables) == 4


def test_monolithic_baseline_is_one_product_mdp(stack_data):
    phases = phases_for("stack")
    mono = Monolithic(phases)
    assert mono.n_actions == sum(p.n_actions for p in phases)
    # re-express the phase actions in the union action set
    d = stack_data
    a = d.action.astype(np.int64) + mono.offsets[d.phase.astype(np.int64)]
    data = TaskSamples(d.F, d.F2, np.zeros(len(d), np.int8), a.astype(np.int16), d.success, d.episode)
    est = mono.estimate(data)
    M = est.to_mdp()
    assert M.n_states == len(mono.index) and M.is_exact
    keys = mono.keys(d.F)
    assert keys.shape == (len(d), 3)
    # the product has at least as many distinct states as any single phase's cells
    assert len(mono.index) >= max(len(np.unique(k)) for k in keys.T)
    assert mono.split(mono.offsets[2] + 3) == (2, 3)
    st = mono.stage(d.F)
    assert set(np.unique(st)) <= {0, 1, 2}


def test_baseline_stage_counts_crossed_only_while_the_can_is_raised():
    mono = Monolithic(phases_for("can"))
    F = np.zeros((3, N_TASK_FEAT))
    F[:, 8] = 0.80  # the table column: Can's bin floor; raised = grasp point above 1.00 m
    F[:, 0:3] = [0.1, 0.10, 1.10]  # the hand past the centre line (crossed: y > 0.03)
    F[0, 3:6] = [0.0, -0.25, 0.82]  # the can left on the floor: the empty hand crossed
    F[1, 3:6] = F[1, 0:3]  # carried across
    F[2, 0:3] = F[2, 3:6] = [0.1, -0.20, 1.10]  # raised, not yet across
    assert mono.stage(F).tolist() == [0, 3, 2]


def test_study_run_on_fake_env_writes_curves(tmp_path):
    from robosuite_bridge import study

    rows = study.run("stack", "compositional", 0, 400, tmp_path, 200, 2, env=FakeStack(), log=lambda *_: None)
    assert len(rows) == 2 and all(int(r["train_steps"]) >= 200 for r in rows)
    rows_b = study.run("stack", "baseline", 0, 200, tmp_path, 200, 2, env=FakeStack(), log=lambda *_: None)
    assert len(rows_b) == 1 and 0.0 <= rows_b[0]["success_rate"] <= 1.0
    lift = TaskSamples.load(tmp_path / "stack" / "compositional" / "seed_0" / "samples.npz")
    rows_r = study.run("stack", "reuse", 0, 200, tmp_path, 200, 2, lift=lift, env=FakeStack(), log=lambda *_: None)
    assert rows_r[0]["sampled_steps"] <= rows_r[0]["train_steps"]
    got = study.collect(tmp_path)
    assert {r["method"] for r in got} == {"compositional", "baseline", "reuse"}
    assert study.main(["--tasks", "stack", "--methods", "compositional,reuse", "--out", str(tmp_path), "--summary"]) == 0
    assert "| stack | compositional |" in (tmp_path / "summary.md").read_text()
    with open(tmp_path / "curves.csv") as fh:  # --summary also writes OUT's curves: all of them, not the subset
        assert len(fh.readlines()) == 1 + len(got)
    # --curves: a saved curves.csv stands in for the pairs OUT has no run of, never for OUT's own
    from catmdp.errors import ConfigurationError

    ours = [r for r in got if r["method"] == "compositional"]
    saved = tmp_path / "saved.csv"
    study._write(saved, [dict(r, success_rate="1.0") for r in got] + [dict(ours[0], task="nut")])
    new = tmp_path / "new"
    (new / "stack").mkdir(parents=True)
    (new / "stack" / "compositional").symlink_to(tmp_path / "stack" / "compositional")
    both = study.collect(new, saved)
    assert sorted({(r["task"], r["method"]) for r in both}) == [
        ("nut", "compositional"), ("stack", "baseline"), ("stack", "compositional"), ("stack", "reuse")]
    assert [r for r in both if r["task"] == "stack" and r["method"] == "compositional"] == ours
    assert study.main(["--tasks", "stack,nut", "--out", str(new), "--summary", "--curves", str(saved)]) == 0
    assert "| nut | compositional |" in (new / "summary.md").read_text()
    for argv in ([], ["--heldout", "1"]):  # neither a run nor --heldout reads it
        with pytest.raises(ConfigurationError, match="--curves"):
            study.main(["--out", str(new), "--curves", str(saved), *argv])
    with pytest.raises(ValueError):
        study.sources_for("recycle", "stack", lift)
    src, frozen = study.sources_for("recycle", "can", lift)  # reach and lift fine-tuned, none frozen
    assert frozen == () and all(src[i][0] == "refine" and src[i][1] is lift for i in (0, 1)) and len(src) == 2


def test_study_resumes_a_killed_run_to_the_same_result(tmp_path):
    """A run killed mid-interval (some episodes on disk, a checkpoint missing) and re-run
    ends with the samples and curve of an uninterrupted run (the fake env is deterministic)."""
    from robosuite_bridge import study

    quiet = dict(env=FakeStack(), log=lambda *_: None)
    ref = study.run("stack", "compositional", 0, 400, tmp_path / "ref", 200, 2, **quiet)
    cut = tmp_path / "cut"
    first = study.run("stack", "compositional", 0, 200, cut, 200, 2, **quiet)
    assert len(first) == 1
    root = cut / "stack" / "compositional" / "seed_0"
    eps = sorted((root / "episodes").glob("ep_*.npz"))
    eps[-1].unlink()  # killed while the last episode was being written: it never landed
    (root / "ep_gap_is_ignored.npz").write_bytes(b"")
    logs = []
    again = study.run("stack", "compositional", 0, 400, cut, 200, 2, env=FakeStack(), log=logs.append)
    assert any("resuming" in m for m in logs)
    assert [(r["train_steps"], r["success_rate"]) for r in again] == [(r["train_steps"], r["success_rate"]) for r in ref]
    a = TaskSamples.load(root / "samples.npz")
    b = TaskSamples.load(tmp_path / "ref" / "stack" / "compositional" / "seed_0" / "samples.npz")
    for k in TaskSamples.KEYS:
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k))
    # a finished run re-run with the same budget samples nothing more
    n_files = len(list((root / "episodes").glob("ep_*.npz")))
    study.run("stack", "compositional", 0, 400, cut, 200, 2, **quiet)
    assert len(list((root / "episodes").glob("ep_*.npz"))) == n_files


def test_a_run_records_its_settings_and_refuses_to_be_extended_with_others(tmp_path):
    """``seed_K/spec.json`` (``study.SPEC_FILE``): the ``TaskSpec`` a run was trained with.  A run
    asked to go on with other settings names them and samples nothing; a run made before the
    record existed resumes as before; a held-out evaluation with other settings says so."""
    import json

    from robosuite_bridge import study

    quiet = dict(env=FakeStack(), log=lambda *_: None)
    study.run("stack", "compositional", 0, 200, tmp_path, 100, 1, **quiet)
    root = tmp_path / "stack" / "compositional" / "seed_0"
    assert json.loads((root / "spec.json").read_text()) == study.spec_record(TASKS["stack"])
    assert study.spec_changes(root, TASKS["stack"]) == {}
    n = len(list((root / "episodes").glob("ep_*.npz")))
    other = replace(TASKS["stack"], reach_top=0.02, eval_stay=3)
    assert study.spec_changes(root, other) == {"eval_stay": (0, 3), "reach_top": (0.01, 0.02)}
    with pytest.raises(ConfigurationError, match=r"trained with other settings \(eval_stay 0 there, 3 here, "
                                                 r"reach_top 0.01 there, 0.02 here\)"):
        study.run("stack", "compositional", 0, 400, tmp_path, 100, 1, spec=other, **quiet)
    assert len(list((root / "episodes").glob("ep_*.npz"))) == n
    rec = json.loads((root / "spec.json").read_text())
    del rec["recycle_at_rest"]  # a field added after the run was recorded: its default
    (root / "spec.json").write_text(json.dumps(rec))
    assert study.spec_changes(root, TASKS["stack"]) == {}
    assert study.spec_changes(root, replace(TASKS["stack"], recycle_at_rest=True)) == {"recycle_at_rest": (False, True)}
    for task in ("nut", "can"):  # place_commit (round 48): a record without it was made with the task's own release
        old = study.spec_record(TASKS[task])
        del old["place_commit"]
        (root / "spec.json").write_text(json.dumps(old))
        assert study.spec_changes(root, TASKS[task]) == {}
        assert study.spec_changes(root, replace(TASKS[task], place_commit=task == "can")) == \
            {"place_commit": (None, task == "can")}
    (root / "spec.json").write_text(json.dumps(rec))
    (root / "spec.json").unlink()  # a run made before round 41: resumed, and not given a record it may not match
    study.run("stack", "compositional", 0, 300, tmp_path, 100, 1, **quiet)
    assert len(list((root / "episodes").glob("ep_*.npz"))) > n and not (root / "spec.json").exists()
    (root / "spec.json").write_text(json.dumps(study.spec_record(TASKS["stack"])))
    logs = []
    study.heldout(tmp_path, "stack", [0], 1, spec=replace(TASKS["stack"], eval_stay=3), log=logs.append,
                  env_for=lambda t, s: FakeStack())
    assert any("evaluation only, with settings other than the run's (eval_stay 0 there, 3 here)" in m for m in logs)


def test_study_refuses_to_train_through_a_link_into_another_run(tmp_path):
    from robosuite_bridge import study

    quiet = dict(env=FakeStack(), log=lambda *_: None)
    study.run("stack", "compositional", 0, 100, tmp_path / "a", 100, 1, **quiet)
    before = sorted((tmp_path / "a" / "stack" / "compositional" / "seed_0" / "episodes").iterdir())
    (tmp_path / "table" / "stack").mkdir(parents=True)
    (tmp_path / "table" / "stack" / "compositional").symlink_to(tmp_path / "a" / "stack" / "compositional")
    with pytest.raises(ValueError, match="a link into another study"):
        study.run("stack", "compositional", 0, 300, tmp_path / "table", 100, 1, **quiet)
    assert sorted((tmp_path / "a" / "stack" / "compositional" / "seed_0" / "episodes").iterdir()) == before
    (tmp_path / "alias").symlink_to(tmp_path / "a")  # --out itself a link: the run is its own
    rows = study.run("stack", "compositional", 0, 200, tmp_path / "alias", 100, 1, **quiet)
    assert rows[-1]["train_steps"] >= 200


def test_exploit_episodes_run_the_evaluated_policy(tmp_path, monkeypatch):
    from robosuite_bridge import study

    calls = []
    real = study.greedy_chooser
    monkeypatch.setattr(study, "greedy_chooser", lambda *a, **k: calls.append(1) or real(*a, **k))
    quiet = dict(env=FakeStack(), log=lambda *_: None)
    study.run("stack", "compositional", 0, 300, tmp_path / "x", 300, 1, exploit_every=0, **quiet)
    assert calls == [1]  # the one evaluation only
    study.run("stack", "compositional", 0, 300, tmp_path / "y", 300, 1, exploit_every=2, **quiet)
    n_eps = len(list((tmp_path / "y" / "stack" / "compositional" / "seed_0" / "episodes").glob("*.npz")))
    assert len(calls) - 2 == n_eps // 2  # every second training episode, plus the evaluation


@pytest.mark.parametrize("on", [False, True])
def test_the_frontier_rule_is_the_tasks_choice(tmp_path, monkeypatch, on):
    from dataclasses import replace

    from robosuite_bridge import study

    calls = []
    real = study.frontier
    monkeypatch.setattr(study, "frontier", lambda *a: calls.append(1) or real(*a))
    monkeypatch.setitem(study.TASKS, "stack", replace(study.TASKS["stack"], frontier=on))
    study.run("stack", "compositional", 0, 300, tmp_path, 300, 1, exploit_every=2, env=FakeStack(), log=lambda *_: None)
    n_eps = len(list((tmp_path / "stack" / "compositional" / "seed_0" / "episodes").glob("*.npz")))
    assert n_eps >= 2 and len(calls) == (n_eps // 2 if on else 0)


def test_exploit_episodes_explore_where_the_greedy_model_knows_no_path():
    from robosuite_bridge.study import frontier

    V = {(0, 1): 2.5, (0, 2): 0.0, (1, 3): -0.6}
    choose = frontier(lambda i, c: 100 + c, lambda i, c: V[(i, c)], lambda i, c: -1)
    assert [choose(0, 1), choose(0, 2), choose(1, 3)] == [101, -1, -1]  # V <= 0: the explorer acts


def test_yaw_servo_turns_the_short_way_modulo_pi():
    from robosuite_bridge.tasks import TASKS, yaw_error, yaw_servo

    assert yaw_servo(0.0, 0.1) == pytest.approx(0.2)
    assert yaw_servo(0.0, np.pi - 0.1) == pytest.approx(-0.2)  # the gripper is symmetric: -0.1, not +3.04
    assert yaw_servo(3.0, -3.0) == pytest.approx((2 * np.pi - 6.0) / 0.5)  # across the +-pi seam
    assert yaw_servo(0.0, 1.2) == 1.0 and yaw_servo(0.0, -1.2) == -1.0
    assert yaw_error(0.0, np.pi - 0.1) == pytest.approx(-0.1) and yaw_error(0.2, 0.5) == pytest.approx(0.3)
    assert [t for t, spec in TASKS.items() if spec.servo_yaw] == ["nut"]
    # the measured per-task choices (docs/robosuite_study.md, fixes 13-15)
    assert {t: (spec.eval_pessimism, spec.frontier) for t, spec in TASKS.items()} == {
        "lift": (1.0, True), "stack": (0.0, False), "nut": (1.0, True), "can": (1.0, True)}


def test_handle_turn_turns_a_handle_pointing_away_onto_the_nearer_side():
    from catmdp.errors import ConfigurationError
    from robosuite_bridge.tasks import TASKS, TaskSpec, handle_turn

    assert handle_turn(0.3, 0.3) == 0.3 and handle_turn(-0.3, 0.3) == -0.3  # clipped, the nearer side
    assert handle_turn(np.pi / 2 - 0.05, 0.3) == pytest.approx(0.1)  # the error over 0.5 rad
    assert handle_turn(-np.pi / 2 + 0.05, 1.0) == pytest.approx(-0.1)
    assert handle_turn(0.0, 1.0) == 1.0  # straight away: turned to +pi/2
    for yaw in (np.pi / 2, 2.0, np.pi, -2.5, -np.pi / 2):  # sideways or towards the robot: no turn
        assert handle_turn(yaw, 0.3) == 0.0
    assert [t for t, spec in TASKS.items() if spec.turn_handle] == ["nut"] and TASKS["nut"].turn_handle == 0.3
    with pytest.raises(ConfigurationError, match="turn_handle"):
        TaskSpec("nut", "NutAssemblyRound", ("reach",), 0.08, servo_yaw=True, turn_handle=1.5)
    with pytest.raises(ConfigurationError, match="'stack'.*servo_yaw"):
        TaskSpec("stack", "Stack", ("reach",), 0.04, turn_handle=0.3)


def test_nut_place_holds_the_yaw_the_grasp_servoes_it():
    """Nut: while the gripper is commanded open the hand's yaw is servoed onto the handle
    (``yaw_servo`` of ``yaw_error``: the grasp), but not in the place phase, whose ``open``
    releases the nut (the servo turned it there: docs, rounds 10, 12 and 13); a closed grip
    never turns."""
    from robosuite_bridge.tasks import TASKS, Monolithic, TaskEnv, phases_for, run_task_episode

    class Inner:
        def step(self, a):
            self.sent = np.asarray(a)

    env = TaskEnv.__new__(TaskEnv)  # no simulator: the command path only
    env.spec, env.inner, env._yaws = TASKS["nut"], Inner(), lambda: (0.0, 0.3)
    assert env.yaw_error() == pytest.approx(0.3)
    env.step([0.1, 0.0, 0.0, -1.0])
    assert env.inner.sent.tolist() == [0.1, 0.0, 0.0, 0.0, 0.0, pytest.approx(0.6), -1.0]
    env.step([0.1, 0.0, 0.0, -1.0], hold_yaw=True)
    assert env.inner.sent.tolist() == [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -1.0]
    env.step([0.1, 0.0, 0.0, 1.0])
    assert env.inner.sent.tolist() == [0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]
    # in place a closed grip turns a handle pointing away (+x) sideways, slowly (turn_handle)
    env.step([0.1, 0.0, 0.0, 1.0], hold_yaw=True)
    assert env.inner.sent.tolist() == [0.1, 0.0, 0.0, 0.0, 0.0, pytest.approx(0.3), 1.0]
    env.step([0.1, 0.0, 0.0, 0.0], hold_yaw=True)  # a grip held (place_grip) turns it as a closed one
    assert env.inner.sent.tolist() == [0.1, 0.0, 0.0, 0.0, 0.0, pytest.approx(0.3), 0.0]
    env._obj_axis = lambda: np.array([0.0, -np.sin(0.1), np.cos(0.1)])  # pitched 0.1 rad about x
    assert env.tilt() == pytest.approx(np.degrees(0.1))
    env.spec = TASKS["stack"]
    assert env.yaw_error() is None

    phases = phases_for("nut")
    assert [p.hold_yaw for p in phases] == [False, False, True]
    assert not any(p.hold_yaw for t in ("stack", "can") for p in phases_for(t))
    mono = Monolithic(phases)
    assert [mono.hold_yaw(a) for a in mono.offsets[:3]] == [False, False, True]

    class Recording(FakeStack):
        def step(self, a, hold_yaw=False):
            self.held.append(hold_yaw)
            super().step(a)

    for chain, held in ((phases[2:], True), (phases[:1], False)):  # place alone, reach alone
        fake = Recording()
        fake.held = []
        run_task_episode(fake, chain, lambda i, c: 0, 0, record=False)
        assert len(fake.held) == chain[0].horizon and set(fake.held) == {held}


def test_study_summary_aligns_seeds_by_checkpoint_and_judges_the_target():
    from catmdp.errors import ConfigurationError
    from robosuite_bridge import study

    def row(seed, steps, succ, method="compositional"):
        return {"task": "stack", "method": method, "seed": seed, "train_steps": steps, "success_rate": succ,
                "eval_episodes": 10}
    rows = [row(0, 1000, 0.8), row(0, 2010, 1.0), row(0, 3000, 1.0),
            row(1, 1020, 1.0), row(1, 2000, 0.8), row(1, 3050, 0.9),
            row(0, 1000, 0.0, "baseline")]
    # the authors' final: their last five checkpoints' mean (0.93 here), not the last one (0.90)
    y = np.array([0.0, 0.5, 0.95, 0.93, 0.90, 0.95, 0.97, 0.90])
    anchors = {"CompStack-v1": (np.arange(8) * 10000, y, None, np.column_stack([np.rint(100 * y), np.full(8, 100)]))}
    got = {r["method"]: r for r in study.summary(rows, anchors)}
    comp = got["compositional"]
    assert comp["seeds"] == 2 and comp["first_0.9"] == 1020 and comp["steps"] == 3050  # the slower seed's steps
    assert comp["final_mean"] == pytest.approx(0.95) and comp["final_std"] == pytest.approx(0.05)
    assert comp["authors_first_0_9"] == 20000 and comp["target_steps"] == 2000 and comp["met"] is True
    assert "met" not in got["baseline"] and got["baseline"]["first_0.9"] is None
    # the last checkpoints pooled: 10 + 9 of 20 episodes against the authors' 93 of 100
    assert comp["authors_final"] == pytest.approx(0.93) and comp["authors_last"] == pytest.approx(0.90)
    assert (comp["final_wins"], comp["final_episodes"], comp["authors_wins"], comp["authors_episodes"]) == (19, 20, 465, 500)
    assert comp["final_ci"] == pytest.approx(study.success_interval(19, 20)) and comp["p_below"] > 0.5
    text = study.summary_markdown(study.summary(rows, anchors))
    lo, hi = comp["final_ci"]
    assert (f"| stack | compositional | 2 | 1,020 | 20,000 | 2,000 | 0.95 +- 0.05 (3,050) | 0.93 (0.90) | yes | "
            f"19/20 [{lo:.2f}, {hi:.2f}] vs 465/500 (p {comp['p_below']:.3f}) |") in text
    assert "| stack | baseline | 1 | never | - | - | 0.00 +- 0.00 (1,000) | - | - | 0/10 [0.00, 0.31] |" in text
    low = study.summary([row(0, 1000, 0.0), row(1, 1000, 0.1)], anchors)  # p as --paired prints it
    assert "1/20 [0.00, 0.25] vs 465/500 (p < 0.001) |" in study.summary_markdown(low)
    with pytest.raises(ConfigurationError, match="stack/compositional seed 1 at 2000 steps has no eval_episodes"):
        study.summary([{k: v for k, v in r.items() if k != "eval_episodes" or r is not rows[4]} for r in rows], anchors)
    # a final below the authors' fails the target even when 0.9 came early; 0.92 beats their
    # last step (0.90) but not their final (0.93)
    rows[5]["success_rate"] = 0.7
    assert study.summary(rows, anchors)[1]["met"] is False
    rows[2]["success_rate"], rows[5]["success_rate"] = 0.94, 0.9
    assert study.summary(rows, anchors)[1]["met"] is False


def test_savings_are_the_steps_between_first_mean_levels_of_a_method_and_compositional():
    """``study.savings``: per level, the first checkpoint at which each method's mean over
    seeds reaches it; saved = compositional's steps - the method's (negative: it costs steps),
    for ours and for the authors' runs; a level either never reaches is not a saving."""
    from robosuite_bridge import study

    def row(method, seed, steps, succ):
        return {"task": "can", "method": method, "seed": seed, "train_steps": steps, "success_rate": succ,
                "eval_episodes": 10}
    comp = [(5000, 0.2, 0.4), (10000, 0.6, 0.6), (15000, 0.8, 0.9), (20000, 1.0, 0.9)]
    rec = [(5000, 0.6, 0.5), (10000, 0.7, 0.8), (15000, 0.8, 0.8), (20000, 0.8, 1.0)]
    rows = [row(m, s, st, v[s]) for m, pts in (("compositional", comp), ("recycle", rec))
            for st, *v in pts for s in (0, 1)]
    rows += [row("baseline", 0, 5000, 0.0)]
    x = np.array([0, 100000, 200000, 300000])
    anchors = {"CompPickPlaceCan-v1": (x, np.array([0.0, 0.5, 0.7, 0.95]), None, None),
               "CompPickPlaceCan-v1-recycle": (x, np.array([0.6, 0.8, 0.9, 0.9]), None, None)}
    got = study.savings(study.summary(rows, anchors), levels=(0.5, 0.7, 0.9, 0.95))
    assert [(r["task"], r["method"], r["seeds"]) for r in got] == [("can", "recycle", (2, 2))] * 4
    by = {r["level"]: r for r in got}
    # ours: compositional's means 0.3 / 0.6 / 0.85 / 0.95, recycle's 0.55 / 0.75 / 0.8 / 0.9
    assert (by[0.5]["ours_compositional"], by[0.5]["ours_method"], by[0.5]["ours_saved"]) == (10000, 5000, 5000)
    assert (by[0.7]["ours_compositional"], by[0.7]["ours_method"], by[0.7]["ours_saved"]) == (15000, 10000, 5000)
    assert (by[0.9]["ours_compositional"], by[0.9]["ours_method"], by[0.9]["ours_saved"]) == (20000, 20000, 0)
    assert by[0.95]["ours_method"] is None and by[0.95]["ours_saved"] is None
    # the authors': compositional 100k / 200k / 300k / 300k, recycle 0 / 100k / 200k / never
    assert [by[v]["authors_saved"] for v in (0.5, 0.7, 0.9, 0.95)] == [100000, 100000, 100000, None]
    text = study.savings_markdown(got)
    assert "| can | recycle | 2 / 2 | 0.50 | 10,000 | 5,000 | 5,000 (50%) | 100,000 | 0 | 100,000 (100%) |" in text
    assert "| can | recycle | 2 / 2 | 0.95 | 20,000 | never | - | 300,000 | never | - |" in text
    assert study.savings(study.summary([r for r in rows if r["method"] != "compositional"], anchors)) == []


def test_the_authors_finals_are_the_issues_numbers():
    """The issue's finals (Stack 0.91, Nut 0.96, Can 0.98; baselines 0.33, 0.19, 0.46) are the
    authors' 5-seed means over their last five checkpoints (``study.AUTHORS_FINAL``), from the
    shipped curves; their last steps alone differ (0.93, 0.98, 1.00; 0.30, 0.20, 0.44).
    Read from ``tests/data/anchor_finals.csv``, every seed's rows of those runs' last five
    checkpoints cut from the shipped file (so a clone without ``../shared`` runs it too),
    and checked against the shipped file where it is."""
    from pathlib import Path

    from catmdp import plot
    from robosuite_bridge import study

    anchors = plot.load_anchor_curves(Path(__file__).parent / "data" / "anchor_finals.csv")
    if plot.ANCHORS_CSV.exists():
        full = plot.load_anchor_curves(plot.ANCHORS_CSV, runs=list(anchors))
        for run, (steps, y, n, counts) in anchors.items():
            fs, fy, fn, fc = full[run]
            np.testing.assert_array_equal(steps, fs[-study.AUTHORS_FINAL:])
            np.testing.assert_array_equal(y, fy[-study.AUTHORS_FINAL:])
            np.testing.assert_array_equal(counts, fc[-study.AUTHORS_FINAL:])
            assert len(steps) == study.AUTHORS_FINAL and (n == 5).all()
    issue = {("stack", "compositional"): 0.91, ("nut", "compositional"): 0.96, ("can", "compositional"): 0.98,
             ("stack", "baseline"): 0.33, ("nut", "baseline"): 0.19, ("can", "baseline"): 0.46}
    last = {}
    for (task, method), want in issue.items():
        rows = [{"task": task, "method": method, "seed": 0, "train_steps": 100, "success_rate": 1.0,
                 "eval_episodes": 10}]
        got = study.summary(rows, anchors)[0]
        assert round(got["authors_final"], 2) == want, (task, method)
        assert got["authors_episodes"] == 5 * 5 * 20  # 5 checkpoints x 5 seeds x 20 episodes
        last[task, method] = round(got["authors_last"], 2)
    assert last != issue


def test_success_interval_is_the_exact_binomial_one_and_p_below_is_fishers_tail():
    """Clopper-Pearson: at the lower end L, P(X >= k | L) = 2.5%; at the upper end U,
    P(X <= k | U) = 2.5%; 0 wins give L = 0 and n wins U = 1.  p_below is the hypergeometric
    probability of our wins or fewer given the pooled wins (Fisher's one-sided test)."""
    from scipy import stats

    from robosuite_bridge import study

    for k, n in ((46, 50), (1, 10), (7, 30)):
        lo, hi = study.success_interval(k, n)
        assert lo < k / n < hi
        assert stats.binom.sf(k - 1, n, lo) == pytest.approx(0.025, rel=1e-6)
        assert stats.binom.cdf(k, n, hi) == pytest.approx(0.025, rel=1e-6)
    assert study.success_interval(0, 10)[0] == 0.0 and study.success_interval(10, 10)[1] == 1.0
    assert study.success_interval(0, 0) == (0.0, 1.0)
    rows = [{"task": "can", "method": "compositional", "seed": s, "train_steps": 100, "success_rate": w / 10,
             "eval_episodes": 10} for s, w in enumerate((10, 9, 9, 10, 8))]
    anchors = {"CompPickPlaceCan-v1": (np.array([0, 10]), np.array([1.0, 1.0]), None, np.array([[100, 100], [100, 100]]))}
    got = study.summary(rows, anchors)[0]
    wins, n, a_wins, a_n = 46, 50, 200, 200  # theirs pooled over both checkpoints; 46 + 200 of 250 won
    tail = stats.hypergeom.cdf(wins, n + a_n, wins + a_wins, n)
    assert (got["final_wins"], got["final_episodes"]) == (wins, n) and got["p_below"] == pytest.approx(tail)
    assert got["p_below"] < 0.05 and got["met"] is False


def _curve_csv(path, rows, method="compositional", episodes=None):
    """A CSV of evaluation rows (seed, steps, episodes, outcomes); ``episodes``: per row its
    (placements "p0,p1", episode outcomes), as ``run_episodes`` records them."""
    from robosuite_bridge import study

    path.parent.mkdir(parents=True, exist_ok=True)
    study._write(path, [{"task": "can", "method": method, "seed": s, "train_steps": t, "eval_episodes": n,
                         "outcomes": o} | (dict(zip(("placements", "episode_outcomes"), episodes[i])) if episodes else {})
                        for i, (s, t, n, o) in enumerate(rows)])
    return str(path)


def test_run_episodes_records_each_outcome_in_placement_order():
    from robosuite_bridge import study

    seen = []

    def run(pl):
        seen.append(list(pl))
        return pl[1] % 3 == 0, 10 + pl[1] % 3, "success" if pl[1] % 3 == 0 else f"kind{pl[1] % 3}"

    r = study.run_episodes(run, 4, 30, 5)
    assert seen == [[4, 30 + j] for j in range(5)]
    assert r["episode_outcomes"] == "success kind1 kind2 success kind1" and r["placements"] == "4,30"
    assert (r["success_rate"], r["eval_episodes"], r["eval_steps"], r["outcomes"]) == (0.4, 5, 54, "kind1=2;kind2=1;success=2")
    assert r["episode_steps"] == "10 11 12 10 11"
    split = study.run_episodes(lambda pl: (*run(pl), np.array([3, pl[1] % 3, 7])), 4, 30, 3)
    assert split["episode_steps"] == "3+0+7 3+1+7 3+2+7" and split["episode_outcomes"] == "success kind1 kind2"


def test_evaluation_rows_record_each_episodes_steps_by_phase(stack_data):
    """evaluate's episode_steps: per episode, its steps in each phase, summing to its steps."""
    from robosuite_bridge import study

    phases = phases_for("stack")
    r = study.evaluate(FakeStack(), phases, stack_data, {}, 0, 4, 0.95)
    split = [[int(k) for k in e.split("+")] for e in r["episode_steps"].split()]
    assert len(split) == 4 and all(len(e) == 3 for e in split) and sum(map(sum, split)) == r["eval_steps"]
    assert any(e[2] > 0 for e in split)  # some episode reached place
    choose, _ = study.greedy_chooser(phases, stack_data, {}, 0.95, None)
    for j, e in enumerate(split):  # the same episodes, run again: their steps in reach, lift, place
        s, *_ = run_task_episode(FakeStack(), phases, choose, [0, 1_000_000 + j])
        assert e == np.bincount(s.phase, minlength=3).tolist()


def test_paired_finals_pair_recorded_episodes_placement_by_placement(tmp_path):
    """With each episode recorded by placement, the pairs give the placements won by one arm
    only and the pooled row the exact McNemar test (binomial on those), which Fisher's test of
    the pooled counts cannot give; a run with an unrecorded row, or an arm on other placements,
    is not paired so; episodes that disagree with their counts, or a placement met twice, are errors."""
    from scipy import stats

    from robosuite_bridge import study

    ok, lh = "success", "lift_horizon"
    a = [_curve_csv(tmp_path / "a/heldout.csv", [(1, 9000, 4, "lift_horizon=1;success=3"), (2, 9000, 3, "success=3")],
                    episodes=[("7,2000000", f"{ok} {lh} {ok} {ok}"), ("7,2000000", f"{ok} {ok} {ok}")]),
         _curve_csv(tmp_path / "a/heldout_at7-2000004.csv", [(1, 9000, 2, "lift_horizon=2")],
                    episodes=[("7,2000004", f"{lh} {lh}")])]
    b = [_curve_csv(tmp_path / "b/heldout.csv", [(1, 9000, 4, "lift_horizon=1;success=3"), (2, 9000, 3, "success=3")],
                    episodes=[("7,2000000", f"{lh} {ok} {ok} {ok}"), ("7,2000000", f"{ok} {ok} {ok}")]),
         _curve_csv(tmp_path / "b/heldout_at7-2000004.csv", [(1, 9000, 2, "success=2")],
                    episodes=[("7,2000004", f"{ok} {ok}")])]
    pa, pb = study.final_placements(a), study.final_placements(b)
    assert pa[("can", "compositional", 1)] == {(7, 2_000_000): ok, (7, 2_000_001): lh, (7, 2_000_002): ok,
                                               (7, 2_000_003): ok, (7, 2_000_004): lh, (7, 2_000_005): lh}
    rows = study.paired(study.final_episodes(a), study.final_episodes(b), placed=(pa, pb))
    assert [(r["a_only"], r["b_only"]) for r in rows] == [(1, 3), (0, 0), (1, 3)]  # equal counts hide 1 + 1 swaps
    assert rows[-1]["mcnemar_p"] == pytest.approx(stats.binomtest(3, 4, 0.5).pvalue) == pytest.approx(0.625)
    assert rows[-1]["p"] == pytest.approx(stats.fisher_exact([[6, 3], [8, 1]]).pvalue)
    text = study.paired_markdown(rows)
    assert "exact McNemar p 0.625" in text and "| 1, 3 |" in text
    # reuse against compositional: paired by task and seed, placements too
    r = [_curve_csv(tmp_path / "r/heldout.csv", [(1, 9000, 4, "success=4"), (2, 9000, 3, "lift_horizon=3")],
                    method="reuse", episodes=[("7,2000000", " ".join([ok] * 4)), ("7,2000000", " ".join([lh] * 3))])]
    a1 = a[:1]
    rows = study.paired(study.final_episodes(a1), study.final_episodes(r), placed=(study.final_placements(a1),
                                                                                    study.final_placements(r)))
    assert rows[-1]["key"] is None and (rows[-1]["a_only"], rows[-1]["b_only"]) == (3, 1)
    # a run with one unrecorded row is not paired placement by placement, and then neither is the pooled row
    u = a + [_curve_csv(tmp_path / "a/heldout_more.csv", [(2, 9000, 1, "success=1")])]
    assert set(study.final_placements(u)) == {("can", "compositional", 1)}
    rows = study.paired(study.final_episodes(u), study.final_episodes(b + [u[-1]]),
                        placed=(study.final_placements(u), study.final_placements(b + [u[-1]])))
    assert "a_only" in rows[0] and "a_only" not in rows[1] and "mcnemar_p" not in rows[-1]
    assert "McNemar" not in study.paired_markdown(rows) and "| - |" in study.paired_markdown(rows)
    with pytest.raises(ConfigurationError, match="different placements"):
        shifted = [_curve_csv(tmp_path / "c/heldout.csv", [(2, 9000, 3, "success=3")], episodes=[("7,2000001", "success " * 3)])]
        two = a[:1]
        study.paired({k: v for k, v in study.final_episodes(two).items() if k[2] == 2}, study.final_episodes(shifted),
                     placed=({k: v for k, v in study.final_placements(two).items() if k[2] == 2},
                             study.final_placements(shifted)))
    with pytest.raises(ConfigurationError, match=r"placement \[7, 2000000\] evaluated twice"):
        study.final_placements(a + [_curve_csv(tmp_path / "a/heldout_copy.csv", [(1, 9000, 1, "success=1")],
                                               episodes=[("7,2000000", ok)])])
    with pytest.raises(ConfigurationError, match="are not its outcomes 'success=1'"):
        study.final_placements([_curve_csv(tmp_path / "d/heldout.csv", [(1, 9000, 1, "success=1")],
                                           episodes=[("7,2000000", lh)])])


def test_paired_finals_count_the_last_checkpoint_and_every_heldout_row_once(tmp_path):
    """A curve.csv gives its last checkpoint (not an earlier, better one), a heldout*.csv every
    row; a file reached twice counts once; the pooled row's p is Fisher's two-sided test."""
    from scipy import stats

    from robosuite_bridge import study

    a = [_curve_csv(tmp_path / "a/seed_1/curve.csv", [(1, 5000, 10, "success=10"), (1, 9000, 10, "lift_abort=3;success=7")]),
         _curve_csv(tmp_path / "a/h/heldout.csv", [(1, 9000, 20, "success=20"), (2, 9000, 20, "place_horizon=2;success=18")])]
    b = [_curve_csv(tmp_path / "b/seed_1/curve.csv", [(1, 9000, 10, "success=10")]),
         _curve_csv(tmp_path / "b/h/heldout.csv", [(1, 9000, 20, "reach_horizon=1;success=19"), (2, 9000, 20, "success=20")])]
    ea = study.final_episodes(a + [str(tmp_path / "a/seed_1/../seed_1/curve.csv")])
    assert ea == {("can", "compositional", 1): {"success": 27, "lift_abort": 3},
                  ("can", "compositional", 2): {"success": 18, "place_horizon": 2}}
    rows = study.paired(ea, study.final_episodes(b))
    assert [(r["a"], r["b"], r["b_minus_a"]) for r in rows] == [(27, 29, 2), (18, 20, 2), (45, 49, 4)]
    assert rows[0]["a_failures"] == {"lift_abort": 3} and rows[0]["b_failures"] == {"reach_horizon": 1}
    assert rows[-1]["p"] == pytest.approx(stats.fisher_exact([[45, 5], [49, 1]]).pvalue)
    assert "+4" in study.paired_markdown(rows) and "lift_abort 3" in study.paired_markdown(rows)


def test_paired_finals_are_tested_against_the_authors_as_the_summary_is(tmp_path):
    """The pooled row gives each arm of one task and method its one-sided Fisher p against the
    authors' final episodes (the summary's ``p_below``); an arm whose run the authors do not
    report (Can reuse) gets none, and without their episode counts neither does."""
    from scipy import stats

    from robosuite_bridge import study

    anchors = {"CompPickPlaceCan-v1": (np.array([0, 10]), np.array([1.0, 0.98]), None,
                                       np.array([[100, 100], [98, 100]]))}
    a = study.final_episodes([_curve_csv(tmp_path / "a/curve.csv", [(1, 9000, 50, "lift_abort=4;success=46")])])
    b = study.final_episodes([_curve_csv(tmp_path / "b/curve.csv", [(1, 9000, 50, "lift_abort=1;success=49")])])
    pooled = study.paired(a, b, anchors)[-1]
    assert study.authors_final_episodes("can", "compositional", anchors) == (198, 200)
    for arm, wins in (("a", 46), ("b", 49)):
        assert pooled[f"{arm}_authors"][:2] == (198, 200)
        assert pooled[f"{arm}_authors"][2] == pytest.approx(stats.hypergeom.cdf(wins, 250, wins + 198, 50))
    assert pooled["a_authors"][2] < 0.05 < pooled["b_authors"][2]
    text = study.paired_markdown(study.paired(a, b, anchors))
    assert f"A vs the authors' 198 / 200: one-sided p {pooled['a_authors'][2]:.3f}" in text
    reuse = study.final_episodes([_curve_csv(tmp_path / "r/curve.csv", [(1, 9000, 50, "success=50")], method="reuse")])
    pooled = study.paired(a, reuse, anchors)[-1]
    assert "a_authors" in pooled and "b_authors" not in pooled
    no_counts = {"CompPickPlaceCan-v1": anchors["CompPickPlaceCan-v1"][:3] + (None,)}
    assert "a_authors" not in study.paired(a, b, no_counts)[-1]
    two = a | {("stack", "compositional", 1): a[("can", "compositional", 1)]}
    both = anchors | {"CompStack-v1": anchors["CompPickPlaceCan-v1"]}  # an arm of two tasks: neither's authors
    assert "a_authors" not in study.paired(two, two, both)[-1]


def test_paired_finals_refuse_unpaired_or_unequal_arms(tmp_path):
    from robosuite_bridge import study

    one = study.final_episodes([_curve_csv(tmp_path / "a/curve.csv", [(1, 9000, 10, "success=10")])])
    with pytest.raises(ConfigurationError, match=r"only in B \[\('can', 'compositional', 2\)\]"):
        study.paired(one, study.final_episodes([_curve_csv(tmp_path / "b/curve.csv", [(2, 9000, 10, "success=10")])]))
    with pytest.raises(ConfigurationError, match="10 episodes in A, 20 in B"):
        study.paired(one, study.final_episodes([_curve_csv(tmp_path / "c/curve.csv", [(1, 9000, 20, "success=20")])]))
    # two methods, one per arm, pair by seed (compositional against reuse); a second method in an arm does not
    reuse = study.final_episodes([_curve_csv(tmp_path / "r/curve.csv", [(1, 9000, 10, "lift_horizon=6;success=4")],
                                             method="reuse")])
    rows = study.paired(one, reuse)
    assert rows[0]["key"] == ("can", "compositional vs reuse", 1) and rows[0]["b_minus_a"] == -6
    assert rows[0]["b_failures"] == {"lift_horizon": 6}
    with pytest.raises(ConfigurationError, match="only in A"):
        study.paired(one | {("can", "recycle", 1): one[("can", "compositional", 1)]}, reuse)
    with pytest.raises(ConfigurationError, match=r"only in B \[\('can', 'reuse', 2\)\]"):
        study.paired(one, study.final_episodes([_curve_csv(tmp_path / "s/curve.csv", [(2, 9000, 10, "success=10")],
                                                           method="reuse")]))
    with pytest.raises(ConfigurationError, match="add up to 9, not its 10"):
        study.final_episodes([_curve_csv(tmp_path / "d/curve.csv", [(1, 9000, 10, "success=9")])])
    with pytest.raises(ConfigurationError, match="'success9' is not KIND=COUNT"):
        study.final_episodes([_curve_csv(tmp_path / "e/curve.csv", [(1, 9000, 10, "success9")])])
    with pytest.raises(ConfigurationError, match="no CSV matches"):
        study.main(["--paired", str(tmp_path / "none*.csv"), str(tmp_path / "a/curve.csv")])
    with pytest.raises(ConfigurationError, match="would ignore --pessimism-by, --tasks"):  # as --curves without --summary
        study.main(["--paired", "x", "y", "--tasks", "can", "--pessimism-by", "place=0"])


def test_success_is_absorbing_so_values_stay_below_the_task_reward(stack_data):
    """Every successful place transition enters the done cell (terminal, no actions), in the
    composed models and in the baseline: no policy can collect the task reward twice, so
    no value exceeds task reward + the largest shaping sum (the bug this replaced let the
    composite optimum cycle for ~5x the task reward)."""
    phases = phases_for("stack")
    assert stack_data.success.any()
    m = build_task_models(stack_data, phases)
    P, M = phases[2], m.mdps[2]
    assert M.n_states == P.n_cells
    est = m.ests[2]
    into_done = est.counts[:, [P.done_cell]].toarray().ravel()
    assert into_done.sum() == int(stack_data.success[stack_data.phase == 2].sum()) > 0
    assert not np.any(est.pairs[:, 0] == P.done_cell)  # no action leaves done
    pol = solve_task(m, 0.95)
    assert max(float(np.max(v)) for v in pol.values) < 10.0 + 10.0 + 10.0 + 1.0  # three task rewards at most
    mono = Monolithic(phases)
    d = stack_data
    a = d.action.astype(np.int64) + mono.offsets[d.phase.astype(np.int64)]
    e = mono.estimate(TaskSamples(d.F, d.F2, np.zeros(len(d), np.int8), a.astype(np.int16), d.success, d.episode))
    assert e.counts[:, [0]].sum() == int(d.success.sum()) and not np.any(e.pairs[:, 0] == 0)
    import catmdp

    V = np.asarray(catmdp.value_iteration(e.to_mdp().to_float(), 0.95, tol=1e-8).values)
    assert V[0] == 0.0 and V.max() < 31.0
    assert np.all(mono.q_explore(e, 0.95)[0] == 10.1)  # done: never acted in, terminal


def test_nut_open_centres_the_nut_over_the_goal_before_releasing():
    P = phases_for("nut")[2]
    OPEN = P.n_actions - 1
    assert P.centre_xy == 0.002 and phases_for("stack")[2].centre_xy == 0 == phases_for("can")[3].centre_xy
    goal = (0.0, 0.0, TABLE + 0.17)
    off = fv([0.008, -0.004, 1.0], [0.008, -0.004, 0.99], 0.05, 1.0, goal)  # 8.9 mm off the axis
    ctx: dict = {}
    P.start(off, ctx)
    c = P.command(OPEN, off, ctx)  # grip closed, the hand moved against the offset, height held
    assert np.allclose(c, [-0.64, 0.32, 0.0, 1.0]) and "release_at" not in ctx
    low = fv([0.008, -0.004, 0.99], [0.008, -0.004, 0.98], 0.05, 1.0, goal)
    assert P.command(OPEN, low, ctx)[2] > 0  # back up to where this ``open`` began
    P.command(0, off, ctx)  # a move between: the next ``open`` holds its own height
    assert P.command(OPEN, low, ctx)[2] == 0.0
    for _ in range(P.centre_steps - 3):
        assert P.command(OPEN, off, ctx)[3] == 1.0
    assert P.command(OPEN, off, ctx)[3] == -1.0 and "release_at" in ctx  # the phase's centring steps used up
    ctx = {}
    P.start(off, ctx)
    near = fv([0.0015, 0.0, 1.0], [0.0015, 0.0, 0.99], 0.05, 1.0, goal)  # within 2 mm: release at once
    assert P.command(OPEN, near, ctx).tolist() == [0.0, 0.0, 0.0, -1.0]
    P.start(off, ctx)
    assert P.command(OPEN, off, ctx)[3] == 1.0  # a new phase centres again


def _nut_option_named_and_refused(args: list[str], over: dict, csv: str) -> None:
    """A Nut place option: ``args`` parse to the ``TaskSpec`` fields ``over``, which name the held-out CSV ``csv``,
    and the baseline refuses them."""
    import argparse

    from robosuite_bridge import study

    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(args)) == over
    spec = replace(TASKS["nut"], **over)
    assert study.heldout_name("nut", spec) == csv
    with pytest.raises(ConfigurationError, match="not the baseline"):
        study.baseline_spec("nut", spec)


def test_centre_commit_runs_the_centring_on_to_the_release():
    """TaskSpec.centre_commit (round 55): after place's first centring step every choice is executed as
    ``open`` until the release begins, so the centring runs on (the height held where it began) and the
    nut is released; without it a move chosen between centring steps is executed.  After the release the
    choices are free again (``hold_open`` keeps the gripper opening).  Nut only, a bool; the baseline
    refuses it; it names its held-out CSVs."""
    from robosuite_bridge import study

    P, off_P = phases_for(replace(TASKS["nut"], centre_commit=True))[2], phases_for("nut")[2]
    assert P == replace(off_P, centre_commits=True) and not off_P.centre_commits
    OPEN = int(np.flatnonzero(P.still)[0])
    goal = (0.0, 0.0, TABLE + 0.17)
    off = fv([0.008, -0.004, 1.0], [0.008, -0.004, 0.99], 0.05, 1.0, goal)  # 8.9 mm off the axis
    for ph, chosen_after in ((P, OPEN), (off_P, 0)):
        ctx: dict = {}
        ph.start(off, ctx)
        assert ph.executed(0, off, ctx) == 0  # no centring yet: a move is a move
        a = ph.executed(OPEN, off, ctx)
        assert ph.command(a, off, ctx)[3] == 1.0 and ctx["centring"] == 1
        assert ph.executed(0, off, ctx) == chosen_after
    ctx = {}
    P.start(off, ctx)
    steps = [P.command(P.executed(a, off, ctx), off, ctx) for a in [OPEN] + [0] * P.centre_steps]
    assert all(c[3] == 1.0 and c[2] == 0.0 for c in steps[:P.centre_steps])  # centring, the height held
    assert steps[-1][3] == -1.0 and "release_at" in ctx  # then the release
    assert P.executed(0, off, ctx) == 0 and P.command(0, off, ctx)[3] == -1.0  # free again, the grip opening
    P.start(off, ctx)
    assert P.executed(0, off, ctx) == 0  # a new phase: not committed
    near = fv([0.0015, 0.0, 1.0], [0.0015, 0.0, 0.99], 0.05, 1.0, goal)  # within 2 mm: released at once
    assert P.command(P.executed(OPEN, near, ctx), near, ctx)[3] == -1.0 and P.executed(0, near, ctx) == 0
    for task, bad in (("can", True), ("stack", True), ("nut", "on"), ("nut", 1)):
        with pytest.raises(ConfigurationError, match="centre_commit is on or off"):
            replace(TASKS[task], centre_commit=bad)
    from robosuite_bridge.tasks import PlaceDiscretizer

    with pytest.raises(ConfigurationError, match="centring that is off"):
        PlaceDiscretizer(centre_commits=True)
    _nut_option_named_and_refused(["--centre-commit", "on"], {"centre_commit": True}, "heldout_centrecommiton.csv")
    assert study.baseline_spec("nut", replace(TASKS["nut"], centre_commit=False)) == study.baseline_spec("nut", TASKS["nut"])


def test_centre_height_goal_centres_the_nut_at_the_goals_height():
    """TaskSpec.centre_height goal (round 55): the centring steps servo the nut's height to the goal's
    (a nut 5 mm below it: up, gain ``centre_gain``; above it: down) instead of holding the height where that
    ``open`` began; xy as before, the grip closed; the release unchanged.  Nut only; the baseline refuses it."""
    held, P = phases_for("nut")[2], phases_for(replace(TASKS["nut"], centre_height="goal"))[2]
    assert P == replace(held, centre_to_goal=True) and not held.centre_to_goal
    OPEN = int(np.flatnonzero(P.still)[0])
    goal = (0.0, 0.0, TABLE + 0.17)
    for dz, want in ((-0.005, 0.4), (0.0025, -0.2)):
        low = fv([0.008, -0.004, goal[2] + dz + 0.01], [0.008, -0.004, goal[2] + dz], 0.05, 1.0, goal)
        for ph, z in ((P, want), (held, 0.0)):
            ctx: dict = {}
            ph.start(low, ctx)
            assert np.allclose(ph.command(OPEN, low, ctx), [-0.64, 0.32, z, 1.0]) and "release_at" not in ctx
    near = fv([0.001, 0.0, 1.0], [0.001, 0.0, goal[2] - 0.03], 0.05, 1.0, goal)  # on the axis: released at once
    assert P.command(OPEN, near, {})[3] == -1.0
    for task, bad in (("can", "goal"), ("nut", "up"), ("stack", "goal")):
        with pytest.raises(ConfigurationError, match="centre_height is one of"):
            replace(TASKS[task], centre_height=bad)
    _nut_option_named_and_refused(["--centre-height", "goal"], {"centre_height": "goal"}, "heldout_centregoal.csv")


def test_release_commit_holds_the_hand_until_the_fingers_are_wide():
    """TaskSpec.release_commit (round 56): once place's release began, every choice is executed as ``open`` (the
    hand held at the release point, the gripper opening) while the fingers are not yet wider than the width edge,
    for at most ``release_steps`` steps; then the choices are free again.  Before the release, and without it,
    a move is a move.  Nut only, a bool; the baseline refuses it; it names its held-out CSVs."""
    P, off_P = phases_for(replace(TASKS["nut"], release_commit=True))[2], phases_for("nut")[2]
    assert P == replace(off_P, release_commits=True) and not off_P.release_commits
    OPEN = int(np.flatnonzero(P.still)[0])
    goal = (0.0, 0.0, TABLE + 0.17)
    near = fv([0.001, 0.0, 1.0], [0.001, 0.0, goal[2] - 0.03], 0.05, 1.0, goal)  # within 2 mm: released at once
    wide = fv([0.001, 0.0, 1.0], [0.001, 0.0, goal[2] - 0.03], P.edges_w[-1] + 0.002, -1.0, goal)
    for ph, after in ((P, OPEN), (off_P, 0)):
        ctx: dict = {}
        ph.start(near, ctx)
        assert ph.executed(0, near, ctx) == 0  # before the release: a move
        ph.command(ph.executed(OPEN, near, ctx), near, ctx)
        assert "release_at" in ctx
        assert ph.executed(0, near, ctx) == after and ph.executed(0, wide, ctx) == 0
    ctx = {}
    P.start(near, ctx)
    P.command(OPEN, near, ctx)
    assert [P.executed(0, near, ctx) for _ in range(P.release_steps + 1)] == [OPEN] * P.release_steps + [0]
    P.start(near, ctx)
    assert P.executed(0, near, ctx) == 0  # a new phase: not committed
    for task, bad in (("can", True), ("stack", True), ("nut", "on")):
        with pytest.raises(ConfigurationError, match="release_commit is on or off"):
            replace(TASKS[task], release_commit=bad)
    _nut_option_named_and_refused(["--release-commit", "on"], {"release_commit": True}, "heldout_releasecommiton.csv")


def test_place_floor_keeps_the_held_nut_above_the_pegs_top():
    """TaskSpec.place_floor (round 56): while place holds the nut (before the phase's release) a move's -z command
    is raised so that, at OSC's nominal 5 cm per unit command, it lowers the nut no lower than the goal + floor:
    at 5 mm above it -z*1 becomes -0.1, at or below it 0; +z, the xy channels, the gripper, and every move after the
    release are unchanged.  Nut only (a negative height; 0 off); the baseline refuses it."""
    free, P = phases_for("nut")[2], phases_for(replace(TASKS["nut"], place_floor=-0.025))[2]
    assert P == replace(free, floor_z=-0.025) and free.floor_z == 0.0
    name = [P.action_name(a) for a in range(P.n_actions)]
    DOWN, UP, OPEN = name.index("-z*1"), name.index("+z*1"), int(np.flatnonzero(P.still)[0])
    goal = (0.0, 0.0, TABLE + 0.17)
    for dz, want in ((-0.02, -0.1), (-0.025, 0.0), (-0.04, 0.0), (0.2, -1.0)):
        F = fv([0.008, 0.0, goal[2] + dz + 0.01], [0.008, 0.0, goal[2] + dz], 0.05, 1.0, goal)
        assert np.allclose(P.command(DOWN, F, {}), [0.0, 0.0, want, 1.0])
        assert np.allclose(free.command(DOWN, F, {}), [0.0, 0.0, -1.0, 1.0])
        assert np.allclose(P.command(UP, F, {}), free.command(UP, F, {}))
    low = fv([0.008, 0.0, goal[2] - 0.02], [0.008, 0.0, goal[2] - 0.03], 0.05, 1.0, goal)
    ctx: dict = {}
    P.start(low, ctx)
    P.command(OPEN, fv([0.001, 0.0, 1.0], [0.001, 0.0, goal[2] - 0.03], 0.05, 1.0, goal), ctx)  # released at once
    assert "release_at" in ctx and np.allclose(P.command(DOWN, low, ctx), [0.0, 0.0, -1.0, -1.0])
    for task, bad in (("can", -0.025), ("stack", -0.025), ("nut", 0.01), ("nut", True)):
        with pytest.raises(ConfigurationError, match="place_floor is"):
            replace(TASKS[task], place_floor=bad)
    _nut_option_named_and_refused(["--place-floor", "-0.025"], {"place_floor": -0.025}, "heldout_floor-0.025.csv")


def test_can_bins_and_nominal_priors():
    from robosuite_bridge.tasks import WIDE_XY, raise_edges

    assert raise_edges(0.2) == (0.012, 0.026, 0.032, 0.04, 0.06, 0.08, 0.1, 0.12, 0.14, 0.16, 0.18, 0.2)
    assert raise_edges(0.08)[-2:] == (0.06, 0.08)
    can = phases_for("can")
    assert can[3].edges_xy == WIDE_XY and phases_for("stack")[2].edges_xy != WIDE_XY
    nut_place = phases_for("nut")[2]
    assert nut_place.edges_xy[0] == -0.40 and nut_place.edges_xy[-1] == 0.40 and nut_place.horizon == 60 == can[3].horizon
    over = (0.0, 0.0, TABLE + 0.065)  # the nut over the goal: ``open`` releases at once (no centring)
    opened, closed = fv([0, 0, 1.0], [0, 0, 1.0], 0.08, -1.0, over), fv([0, 0, 1.0], [0, 0, 1.0], 0.05, 1.0, over)
    OPEN = nut_place.n_actions - 1
    assert np.flatnonzero(nut_place.still).tolist() == [OPEN] and nut_place.action_name(OPEN) == "open"
    assert nut_place.command(0, opened, {})[3] == 1.0  # command < 0 but never released here: hold on
    ctx: dict = {}
    nut_place.start(closed, ctx)
    assert nut_place.command(0, closed, ctx)[3] == 1.0
    assert nut_place.command(OPEN, closed, ctx).tolist() == [0.0, 0.0, 0.0, -1.0]  # hand at the release point
    drifted = fv([0, 0, 0.99], [0, 0, 0.99], 0.05, 0.8, over)
    c = nut_place.command(OPEN, drifted, ctx)
    assert c[3] == -1.0 and c[2] > 0 and c[:2].tolist() == [0.0, 0.0]  # servoed back up to z = 1.0
    assert nut_place.command(0, drifted, ctx)[3] == -1.0  # released: the moves keep opening
    nut_place.start(closed, ctx)
    assert nut_place.command(0, closed, ctx)[3] == 1.0  # a new place phase starts unreleased
    stack_place = phases_for("stack")[2]
    ctx = {}
    assert stack_place.command(OPEN, closed, ctx)[3] == -1.0
    assert stack_place.command(0, opened, ctx)[3] == 1.0  # Stack, Can: moves close the gripper
    assert not np.any(stack_place.command(OPEN, drifted, ctx)[:3])  # and ``open`` commands no motion
    assert phases_for("can")[1].horizon == 40 and phases_for("stack")[1].horizon == 25
    for ph in (can[2], can[3]):
        kind, c2, rew = ph.nominal_prior()
        assert kind == "nominal" and c2.shape == rew.shape == (ph.n_cells, ph.n_actions)
        assert c2.min() >= 0 and c2.max() < ph.n_cells
    P = can[3]
    _, c2, rew = P.nominal_prior()
    at_goal = int(P.cells(fv([0, 0, 1.0], [0.0, 0.0, 1.0], 0.05, 1.0, goal=(0.0, 0.0, 1.0)))[0])
    assert rew[at_goal, 12] == 10.0 and c2[at_goal, 12] == P.done_cell  # open at the goal: done (absorbing)
    assert P.terminal_cells() == (P.done_cell,) and P.done_cell == P.n_cells - 1
    assert rew[0, 12] == -0.5
    # Nut (hold_open): in a released cell the moves carry nothing; holding, they carry the nut
    _, c2n, rewn = nut_place.nominal_prior()
    far = dict(goal=(0.03, 0.0, 1.0))  # 3 cm short in x
    held = int(nut_place.cells(fv([0, 0, 1.0], [0.0, 0.0, 1.0], 0.05, 1.0, **far))[0])
    freed = int(nut_place.cells(fv([0, 0, 1.0], [0.0, 0.0, 1.0], 0.05, -1.0, **far))[0])
    wide = int(nut_place.cells(fv([0, 0, 1.0], [0.0, 0.0, 1.0], 0.08, 0.5, **far))[0])
    assert held != freed != wide
    assert c2n[held, 0] != held and rewn[held, 0] > 0  # +x towards the goal, closer
    for cell in (freed, wide):
        assert np.all(c2n[cell, :OPEN] == cell) and np.all(rewn[cell, :OPEN] == 0.0)
    can_freed = int(P.cells(fv([0, 0, 1.0], [0.0, 0.0, 1.0], 0.05, -1.0, **far))[0])
    assert c2[can_freed, 0] != can_freed  # Can (moves re-close the grip): as before


def test_heldout_runs_each_final_model_on_the_heldout_placements(tmp_path, monkeypatch):
    from robosuite_bridge import study

    quiet = dict(env=FakeStack(), log=lambda *_: None)
    for seed in (0, 1):
        study.run("stack", "compositional", seed, 200, tmp_path, 200, 1, **quiet)
    seeds = []
    real = study.run_task_episode
    monkeypatch.setattr(study, "run_task_episode", lambda env, ph, ch, s, **k: seeds.append(list(s)) or real(env, ph, ch, s, **k))
    rows = study.heldout(tmp_path, "stack", [0, 1], 3, env_for=lambda t, s: FakeStack(), log=lambda *_: None)
    assert seeds == [[7, 2_000_000 + j] for j in range(3)] * 2  # disjoint from [seed, 1_000_000 + j]
    assert [(r["seed"], r["eval_episodes"]) for r in rows] == [(0, 3), (1, 3)]
    saved = list(csv.DictReader(open(tmp_path / "stack" / "compositional" / "heldout.csv")))
    assert [float(r["success_rate"]) for r in saved] == [r["success_rate"] for r in rows]
    # each episode recorded in placement order, and read back by placement with the run's own checkpoint
    assert [r["placements"] for r in saved] == ["7,2000000"] * 2
    for r in saved:
        assert Counter(r["episode_outcomes"].split()) == study.outcome_counts(r["outcomes"], "here")
    held = study.final_placements([tmp_path / "stack" / "compositional" / "heldout.csv",
                                   tmp_path / "stack" / "compositional" / "seed_0" / "curve.csv"])
    assert set(held) == {("stack", "compositional", 0), ("stack", "compositional", 1)}
    assert sorted(held[("stack", "compositional", 0)]) == [(0, 1_000_000)] + [(7, 2_000_000 + j) for j in range(3)]
    seeds.clear()
    study.heldout(tmp_path, "stack", [1], 2, env_for=lambda t, s: FakeStack(), log=lambda *_: None, placements=(0, 1_000_000))
    assert seeds == [[0, 1_000_000], [0, 1_000_001]]  # seed 1's model on seed 0's evaluation placements
    with pytest.raises(FileNotFoundError, match="seed 2"):
        study.heldout(tmp_path, "stack", [2], 3, env_for=lambda t, s: FakeStack(), log=lambda *_: None)
    # a variant (other placements, other lower bounds) is written beside heldout.csv, never over it
    assert (tmp_path / "stack" / "compositional" / "heldout_at0-1000000.csv").exists()
    assert [float(r["success_rate"]) for r in csv.DictReader(open(tmp_path / "stack" / "compositional" /
                                                                  "heldout.csv"))] == [r["success_rate"] for r in rows]
    spec = study.replace(study.TASKS["stack"], eval_pessimism=3.0, eval_stay=2)
    assert study.heldout_name("stack", spec) == "heldout_p3_stay2.csv"
    assert study.heldout_name("stack", study.TASKS["stack"]) == "heldout.csv"
    assert study.heldout_name("can", study.replace(study.TASKS["can"], retry=True, reach_moved=0.0)) == \
        "heldout_moved0_retryon.csv"


def test_study_script_reports_bad_input_in_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    from catmdp.errors import BAD_INPUT, run_reporting

    script = Path(__file__).parents[1] / "benchmarks" / "robosuite_study.py"
    p = subprocess.run([sys.executable, str(script), "--tasks", "stack", "--out", str(tmp_path), "--upto", "300"],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == BAD_INPUT and "Traceback" not in p.stderr
    assert p.stderr.strip().splitlines()[-1] == ("robosuite_study.py: error: --upto and --placements choose the "
                                                 "models and placements of --heldout N; without it the study would "
                                                 "run and ignore them")
    assert run_reporting(lambda argv: 0, "x") == 0
    with pytest.raises(KeyError):  # not bad input: a bug still shows its traceback
        run_reporting(lambda argv: {}["k"], "x")


def test_heldout_runs_reuse_and_recycle_models_with_their_lift_samples(tmp_path, monkeypatch, stack_data):
    from robosuite_bridge import study

    lift = stack_data.select(stack_data.phase < 2)
    study.run("stack", "reuse", 0, 150, tmp_path, 150, 1, lift=lift, env=FakeStack(), log=lambda *_: None)
    got = []
    real = study.evaluate
    monkeypatch.setattr(study, "evaluate", lambda env, ph, data, src, *a, **k: got.append(src) or real(env, ph, data, src, *a, **k))
    rows = study.heldout(tmp_path, "stack", [0], 2, env_for=lambda t, s: FakeStack(), log=lambda *_: None,
                         method="reuse", lift_for=lambda seed: lift)
    assert [r["method"] for r in rows] == ["reuse"] and got[0][0] is lift and got[0][1] is lift
    assert (tmp_path / "stack" / "reuse" / "heldout.csv").exists()
    with pytest.raises(ValueError, match="not baseline"):
        study.heldout(tmp_path, "stack", [0], 2, method="baseline")
    with pytest.raises(ValueError, match="needs Lift samples"):
        study.heldout(tmp_path, "stack", [0], 2, env_for=lambda t, s: FakeStack(), method="reuse")


def test_study_figures_without_the_authors_curves_show_ours(tmp_path, monkeypatch, capsys):
    import catmdp.plot
    from robosuite_bridge import study

    pytest.importorskip("matplotlib")
    rows = study.run("stack", "compositional", 0, 200, tmp_path, 200, 1, env=FakeStack(), log=lambda *_: None)
    monkeypatch.setattr(catmdp.plot, "ANCHORS_CSV", tmp_path / "absent.csv")  # a clone without ../shared
    paths = study.plot(tmp_path, rows, ["stack"])
    assert paths == [str(tmp_path / "stack.png"), str(tmp_path / "stack_logx.png")]
    assert all(os.path.getsize(p) > 0 for p in paths)
    assert "no authors' curves at" in capsys.readouterr().err


def test_heldout_upto_runs_the_model_after_a_step_budget(tmp_path, monkeypatch):
    from robosuite_bridge import study

    quiet = dict(env=FakeStack(), log=lambda *_: None)
    study.run("stack", "compositional", 0, 400, tmp_path, 200, 1, **quiet)
    root = tmp_path / "stack" / "compositional" / "seed_0"
    eps, rows = study.resume(root)
    ends = np.cumsum([len(e) for e in eps])
    assert len(study.first_steps(root, rows[0]["train_steps"])) == rows[0]["train_steps"]  # a checkpoint's model
    assert len(study.first_steps(root, rows[0]["train_steps"] - 1)) == ends[ends < rows[0]["train_steps"]][-1]
    assert np.array_equal(study.first_steps(root, int(ends[-1])).F, TaskSamples.load(root / "samples.npz").F, equal_nan=True)
    sizes = []
    real = study.evaluate
    monkeypatch.setattr(study, "evaluate", lambda env, ph, data, *a, **k: sizes.append(len(data)) or real(env, ph, data, *a, **k))
    study.heldout(tmp_path, "stack", [0], 1, env_for=lambda t, s: FakeStack(), log=lambda *_: None, upto=300)
    assert sizes == [ends[ends <= 300][-1]]
    assert (root.parent / "heldout_upto300.csv").exists()
    assert not (root.parent / "heldout.csv").exists()  # the final models' file is never written by a variant
    with pytest.raises(ValueError, match="fewer than 100000"):
        study.first_steps(root, 100_000)
    (root / "samples.npz").unlink()  # a killed run: its episodes still give the model after 300 steps
    sizes.clear()
    study.heldout(tmp_path, "stack", [0], 1, env_for=lambda t, s: FakeStack(), log=lambda *_: None, upto=300)
    assert sizes == [ends[ends <= 300][-1]]
    with pytest.raises(FileNotFoundError, match="no finished run"):
        study.heldout(tmp_path, "stack", [0], 1, env_for=lambda t, s: FakeStack(), log=lambda *_: None)
    with pytest.raises(ValueError, match="--upto and --placements choose"):
        study.main(["--tasks", "stack", "--out", str(tmp_path), "--upto", "300"])


def test_release_offsets_take_each_episodes_first_open_of_the_last_phase():
    from robosuite_bridge.diagnose import release_ends, release_offsets, release_table

    phases = phases_for("stack")
    OPEN = phases[2].n_actions - 1
    g = np.array([0.05, -0.05, TABLE + 0.065])
    rows = [  # (episode, phase, action, object - goal offset, success after the step)
        (0, 2, 0, [0.02, 0.0, 0.0], False), (0, 2, OPEN, [0.004, 0.0, 0.0], False),
        (0, 2, OPEN, [0.04, 0.0, 0.0], True),
        (1, 1, OPEN, [0.3, 0.0, 0.0], False), (1, 2, OPEN, [0.0, 0.012, 0.02], False),
        (2, 2, 3, [0.0, 0.0, 0.0], True)]  # no open: not counted
    F = np.array([fv(g + o, g + o) for _, _, _, o, _ in rows])
    d = TaskSamples(F, F, np.array([r[1] for r in rows], np.int8), np.array([r[2] for r in rows], np.int16),
                    np.array([r[4] for r in rows]), np.array([r[0] for r in rows], np.int64))
    off, ok = release_offsets(d, phases)
    assert np.allclose(off, [[0.004, 0, 0], [0, 0.012, 0.02]]) and ok.tolist() == [True, False]
    # where each ended: the offset after its last place step (F2 = F here)
    assert np.allclose(release_ends(d, phases), [[0.04, 0, 0], [0, 0.012, 0.02]])
    table = release_table(off, ok)
    assert [(t["r_lo"], t["dz_lo"], t["n"], t["success"]) for t in table] == [(0.003, -np.inf, 1, 1.0), (0.01, 0.01, 1, 0.0)]


def test_place_phases_tell_centring_from_release_and_count_the_failures_ends():
    """``diagnose.place_phases`` (round 55): an ``open`` whose gripper command held is a centring step, one whose
    command fell (or stayed at -1) a release; a move after the first centring step and before the release
    interrupts it; a move after the release began, the command still above 0, drags (round 56); failures by how
    they ended, the low ones never near the axis above the low line apart (round 57); episodes begun before
    ``after`` and other phases left out."""
    from robosuite_bridge.diagnose import place_phases

    phases = phases_for("nut")
    P = phases[2]
    OPEN = int(np.flatnonzero(P.still)[0])
    g = np.array([0.0, 0.0, TABLE + 0.17])
    rows = [  # (episode, phase, action, object - goal offset after the step, command before, after, success)
        (0, 2, OPEN, [0.004, 0, 0], 1.0, 1.0, False), (0, 2, 0, [0.004, 0, 0], 1.0, 1.0, False),  # interrupted
        (0, 2, OPEN, [0.001, 0, 0], 1.0, 0.8, True),
        (1, 1, OPEN, [0.3, 0, 0], 1.0, 1.0, False),  # the lift: not place's
        (1, 2, OPEN, [0.004, 0, 0], 1.0, 1.0, False), (1, 2, OPEN, [0.001, 0, 0], 1.0, 0.8, False),
        (1, 2, 0, [0.001, 0, -0.16], 0.8, 0.6, False),  # centred, not interrupted, released; then fell
        (2, 2, 0, [0.02, 0, -0.04], 1.0, 1.0, False), (2, 2, 0, [0.02, 0, -0.05], 1.0, 1.0, False),  # never opened, low
        (3, 2, OPEN, [0.001, 0, 0], -1.0, -1.0, True),  # a release at -1: not centred
        (3, 2, 0, [0.001, 0, 0], -1.0, -1.0, False),  # a move after it, the fingers parted: not a drag
        (4, 2, 0, [0.02, 0, 0.01], 1.0, 1.0, False),  # never opened, not low
        (5, 2, 0, [0.02, 0, -0.16], 1.0, 1.0, False),  # fell, never opened: counted as fell
        (6, 2, 0, [0.05, 0, -0.04], 1.0, 1.0, False), (6, 2, 0, [0.02, 0, -0.01], 1.0, 1.0, False),  # far; near, high,
        (6, 2, 0, [0.02, 0, -0.04], 1.0, 1.0, False)]  # then lowered there: low, not beneath (episode 2 is)
    F = np.array([fv(g, g, 0.05, r[4], g) for r in rows])
    F2 = np.array([fv(g + r[3], g + r[3], 0.05, r[5], g) for r in rows])
    d = TaskSamples(F, F2, np.array([r[1] for r in rows], np.int8), np.array([r[2] for r in rows], np.int16),
                    np.array([r[6] for r in rows]), np.array([r[0] for r in rows], np.int64))
    out = place_phases(d, phases, exploit_every=0)
    assert out["exploit"]["phases"] == 0
    assert out["explore"] == {"phases": 7, "success": 2, "centred": 2, "interrupted": 1, "success_interrupted": 1,
                              "success_uninterrupted": 0, "released": 3, "success_released": 2, "dragged": 1, "success_dragged": 0,
                              "fell": 2, "unopened": 3, "unopened_low": 2, "unopened_low_beneath": 1}
    later = place_phases(d, phases, after=3, exploit_every=0)["explore"]  # episode 0 began at step 0: left out
    assert later["phases"] == 6 and later["interrupted"] == 0 and later["dragged"] == 1
    with pytest.raises(ConfigurationError, match="place phase last"):
        place_phases(d, phases[:2])


def test_place_arrivals_bin_place_phases_by_the_height_they_came_near_the_axis_at():
    """``diagnose.place_arrivals`` (round 57): each place phase by the object's dz after its first step within
    ``near`` of the goal's axis (later steps, and phases never that near, left out), explore and exploit apart."""
    from robosuite_bridge.diagnose import place_arrivals

    phases = phases_for("nut")
    g = np.array([0.0, 0.0, TABLE + 0.17])
    rows = [  # (episode, phase, object - goal offset after the step, success); episodes 1 and 3 exploit
        (0, 1, [0.01, 0, -0.045], False),  # the lift: not place's
        (0, 2, [0.2, 0, -0.045], False), (0, 2, [0.07, 0, -0.045], False), (0, 2, [0.0, 0, -0.01], True),
        (1, 2, [0.1, 0.05, 0.02], False), (1, 2, [0.0, 0.05, -0.035], False),  # first near (r 0.05) at -0.035
        (2, 2, [0.0, 0.3, 0.0], False),  # never near
        (3, 2, [0.0, 0.02, 0.005], True)]
    F = np.array([fv(g, g, 0.05, 1.0, g) for _ in rows])
    F2 = np.array([fv(g + r[2], g + r[2], 0.05, 1.0, g) for r in rows])
    d = TaskSamples(F, F2, np.array([r[1] for r in rows], np.int8), np.zeros(len(rows), np.int16),
                    np.array([r[3] for r in rows]), np.array([r[0] for r in rows], np.int64))
    out = place_arrivals(d, phases, near=0.08, edges=(-0.04, 0.0, 0.01))
    assert [(r["lo"], r["hi"]) for r in out["explore"]] == [(-np.inf, -0.04), (-0.04, 0.0), (0.0, 0.01), (0.01, np.inf)]
    assert [(r["n"], r["success"]) for r in out["explore"]] == [(1, 1), (0, 0), (0, 0), (0, 0)]
    assert [(r["n"], r["success"]) for r in out["exploit"]] == [(0, 0), (1, 0), (1, 1), (0, 0)]
    assert sum(r["n"] for k in out.values() for r in k) == 3


def test_lift_starts_give_how_far_the_object_was_pushed_before_it_was_lost():
    """``lift_starts``' ``pushed``: the largest hand-object xy distance after a lift step, the
    step that lost the object left out; ``lift --rows pushed=0.015`` bins the lifts by it."""
    from robosuite_bridge.diagnose import lift_starts, lift_table

    phases = phases_for("can")
    o = np.array([0.1, 0.2, TABLE + 0.06])

    def row(ep, off_after):
        return ep, fv(o, o), fv(o + (off_after, 0.0, 0.0), o)

    rows = [row(0, 0.005), row(0, 0.02), row(0, 0.04),  # pushed 2 cm, then lost
            row(1, 0.05),  # lost at its first step: no warning
            row(2, 0.012), row(2, 0.025), row(2, 0.0),  # pushed 2.5 cm, and kept
            row(3, 0.0), row(3, 0.035)]  # lost from the centre in one step
    d = TaskSamples(np.array([r[1] for r in rows]), np.array([r[2] for r in rows]), np.ones(len(rows), np.int8),
                    np.zeros(len(rows), np.int16), np.zeros(len(rows), bool), np.array([r[0] for r in rows], np.int64))
    st = lift_starts(d, phases, early=1000)
    np.testing.assert_allclose(st["pushed"], [0.02, 0.0, 0.025, 0.0])
    assert st["lost"].tolist() == [True, True, False, True]
    table = lift_table(st, ("pushed", (0.015,)), ("dz", ()))
    assert [(t["pushed"], t["n"], t["lost"]) for t in table] == [((-np.inf, 0.015), 2, 1.0), ((0.015, np.inf), 2, 0.5)]


def test_lift_starts_count_the_lifts_that_lose_the_object_early_or_run_out_their_horizon():
    from robosuite_bridge.diagnose import lift_starts, lift_table

    phases = phases_for("can")
    o = np.array([0.0, 0.0, TABLE + 0.06])
    H, up = phases[1].horizon, np.array([0.0, 0.0, 0.3])  # 0.3 m up: raised (the can's 0.2)

    def row(ep, ph, hand_off, vxy=(0.0, 0.0), lost=False, raised=False):
        F = fv(o + hand_off, o)
        F[9:11] = vxy
        # after the step: 4 cm off in x (the abort), raised, or on the object
        F2 = fv(o + (0.04, 0, 0), o) if lost else fv(o + up, o + up) if raised else fv(o, o)
        return ep, ph, F, F2

    rows = [row(0, 0, (0.05, 0, 0.03)), row(0, 1, (0, 0, 0.008), (0.08, 0.0)), row(0, 1, (0, 0, 0.008), lost=True),
            row(1, 1, (0, 0, 0.002), (0.01, 0.0)), row(1, 1, (0, 0, 0.0)), row(1, 2, (0, 0, 0.1)),
            *[row(2, 1, (0, 0, -0.002), (0.0, 0.05), lost=k == 6) for k in range(7)],  # lost at its 7th step: late
            row(3, 0, (0.05, 0, 0.03)),  # never lifts
            *[row(4, 1, (0, 0, 0.015)) for _ in range(H)],  # the whole horizon on the can: a lift horizon
            *[row(5, 1, (0, 0, 0.015), raised=k == H - 1) for k in range(H)],  # raised at its last step
            *[row(6, 1, (0, 0, 0.015), lost=k == H - 1) for k in range(H)],  # lost at its last step: the horizon first
            *[row(7, 1, (0, 0, 0.015)) for _ in range(H - 1)]]  # cut short (the budget): neither
    d = TaskSamples(np.array([r[2] for r in rows]), np.array([r[3] for r in rows]), np.array([r[1] for r in rows], np.int8),
                    np.zeros(len(rows), np.int16), np.zeros(len(rows), bool), np.array([r[0] for r in rows], np.int64))
    st = lift_starts(d, phases, early=6)
    assert np.allclose(st["speed"], [0.08, 0.01, 0.05, 0, 0, 0, 0])
    assert np.allclose(st["dz"], [0.008, 0.002, -0.002, 0.015, 0.015, 0.015, 0.015])
    assert st["lost"].tolist() == [True, False, False, False, False, False, False]
    assert st["horizon"].tolist() == [False, False, False, True, False, True, False]
    assert lift_starts(d, phases, early=7)["lost"].tolist() == [True, False, True, False, False, False, False]
    assert np.allclose(st["dx"], 0.0) and np.allclose(st["dy"], 0.0)
    assert np.allclose(st["rise"], [0, 0, 0, 0, 0.3, 0, 0])  # episode 5 raised the can 0.3 m; the rest left it on the table
    table = lift_table(st, ("speed", (0.03, 0.06)), ("dz", (0.0, 0.005)))
    assert [(t["speed"][0], t["dz"][0], t["n"], t["lost"], t["horizon"]) for t in table] == [
        (-np.inf, 0.0, 1, 0.0, 0.0), (-np.inf, 0.005, 4, 0.0, 0.5), (0.03, -np.inf, 1, 0.0, 0.0),
        (0.06, 0.005, 1, 1.0, 0.0)]
    assert [(t["dz"], t["n"]) for t in lift_table(st, ("dx", ()), ("dz", (0.0,)))] == [
        ((-np.inf, 0.0), 1), ((0.0, np.inf), 6)]
    with pytest.raises(ValueError, match="lift phase"):
        lift_starts(d, phases[:1])
    with pytest.raises(ValueError, match="not 'lost'"):
        lift_table(st, ("lost", ()), ("dz", ()))
    with pytest.raises(ValueError, match="not 'horizon'"):
        lift_table(st, ("speed", ()), ("horizon", ()))
    with pytest.raises(ValueError, match="both 'speed'"):
        lift_table(st, ("speed", (0.06,)), ("speed", ()))


def test_trace_failures_prints_the_failing_episodes_steps_of_one_phase(tmp_path):
    from robosuite_bridge import study
    from robosuite_bridge.diagnose import trace_failures
    from robosuite_bridge.tasks import AUTHORS_EPISODE

    study.run("stack", "compositional", 0, 200, tmp_path, 200, 1, env=FakeStack(), log=lambda *_: None)
    data = TaskSamples.load(tmp_path / "stack" / "compositional" / "seed_0" / "samples.npz")
    phases = phases_for("stack")
    rows = trace_failures(FakeStack(), phases, data, 0, 3, (0, 1_000_000), last=4)
    ev = study.evaluate(FakeStack(), phases, data, {}, 0, 3, 0.95)
    assert sum(r["success"] for r in rows) == round(ev["success_rate"] * 3)  # the evaluated policy
    for r in rows:
        assert (r["trace"] == []) == r["success"]
        assert len(r["trace"]) <= 4 and all(" n=" in line and "V=" in line for line in r["trace"])
    assert any(not r["success"] for r in rows), "the 200-step model should fail somewhere (else nothing is traced)"
    assert all(r["release"] is None for r in rows)  # reach has no ``open``
    quiet = trace_failures(FakeStack(), phases, data, 0, 3, (0, 1_000_000), last=0)
    theirs = trace_failures(FakeStack(), phases, data, 0, 3, (0, 1_000_000), last=0, authors=AUTHORS_EPISODE["stack"])
    ev = study.evaluate(FakeStack(), phases, data, {}, 0, 3, 0.95, authors=AUTHORS_EPISODE["stack"])
    assert sum(r["success"] for r in theirs) == round(ev["success_rate"] * 3)  # the authors' episode, as evaluated
    assert all(r["success"] or r["reason"].endswith(("_limit", "_moved")) for r in theirs)
    assert [r["reason"] for r in theirs] != [r["reason"] for r in quiet]  # ours ends at phase horizons
    assert [r["success"] for r in quiet] == [r["success"] for r in rows] and all(r["trace"] == [] for r in quiet)
    study.run("stack", "compositional", 0, 400, tmp_path / "b", 400, 1, env=FakeStack(), log=lambda *_: None)
    data = TaskSamples.load(tmp_path / "b" / "stack" / "compositional" / "seed_0" / "samples.npz")
    placed = trace_failures(FakeStack(), phases, data, 2, 3, (0, 1_000_000), last=4)
    every = trace_failures(FakeStack(), phases, data, 2, 3, (0, 1_000_000), last=4, every=True)  # successes too
    assert [r["success"] for r in every] == [r["success"] for r in placed] and all(r["trace"] for r in every)
    assert [r["trace"] for r in every if not r["success"]] == [r["trace"] for r in placed if not r["success"]]
    won = [r["release"] for r in placed if r["success"]]  # each success released the cube; FakeStack has no yaw
    assert won and all(rel["yaw"] is None and rel["tilt"] is None and np.hypot(*rel["offset"][:2]) < 0.015
                       for rel in won)


def test_pair_outcomes_count_where_each_pairs_samples_went(tmp_path, capsys, stack_data):
    """``diagnose.pair_outcomes`` (``robosuite_diagnose.py pairs``): per (cell, action) pair of a
    phase, its samples, the fraction that stayed in the cell and that reached a goal cell, and
    the same per band of the hand's xy distance from the object's axis (the bands partition it)."""
    import runpy
    from pathlib import Path

    from robosuite_bridge.diagnose import pair_outcomes
    from robosuite_bridge.tasks import HAND, OBJ

    P = phases_for("stack")[0]
    m = stack_data.phase == 0
    c, c2, act = P.cells(stack_data.F[m]), P.cells(stack_data.F2[m]), stack_data.action[m]
    keys, n = np.unique(np.stack([c, act], 1), axis=0, return_counts=True)
    (cell, a), = keys[[np.argmax(n)]]
    leaves = keys[[np.argmax(np.where(keys[:, 0] != cell, n, 0))]]
    edges = (0.0, 0.005, 0.02, np.inf)
    rows = pair_outcomes(stack_data, 0, P, [(cell, a), tuple(leaves[0]), (10**6, 0)], edges)
    whole, *bands = rows[:4]
    k = (c == cell) & (act == a)
    assert (whole["n"], whole["lo"]) == (k.sum(), -np.inf) and whole["n"] == n.max()
    assert whole["stay"] == np.mean(c2[k] == cell)
    assert whole["goal"] == np.mean(c2[k] == P.d.goal_cell)
    assert sum(b["n"] for b in bands) == whole["n"]
    r = np.hypot(*(stack_data.F[m][k][:, HAND] - stack_data.F[m][k][:, OBJ])[:, :2].T)
    assert [b["n"] for b in bands] == [int(np.sum((r >= lo) & (r < hi))) for lo, hi in zip(edges[:-1], edges[1:])]
    assert rows[4]["n"] > 0 and rows[4]["cell"] == leaves[0][0]
    assert rows[-1]["n"] == 0 and np.isnan(rows[-1]["stay"])  # a pair never sampled
    study_run = tmp_path / "stack" / "compositional" / "seed_0"
    study_run.mkdir(parents=True)
    stack_data.save(study_run / "samples.npz")
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    name = P.action_name(int(a))
    assert main(["pairs", "--out", str(tmp_path), "--task", "stack", "--phase", "0", "--pairs", f"{cell}:{name}"]) == 0
    assert f"({cell}, {name}): n={whole['n']:4d} stay {whole['stay']:.2f}" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["pairs", "--out", str(tmp_path), "--task", "stack", "--phase", "0", "--pairs", f"{cell}:up"])
    assert "reach's actions" in capsys.readouterr().err
    stack_data.save(tmp_path / "lift.npz")  # the same samples as Lift samples: a compositional run's pairs --source lift
    args = ["pairs", "--out", str(tmp_path), "--task", "stack", "--phase", "0", "--pairs", f"{cell}:{name}"]
    assert main(args + ["--source", "lift", "--lift-samples", str(tmp_path / "lift.npz")]) == 0
    assert f"({cell}, {name}): n={whole['n']:4d} stay {whole['stay']:.2f}" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # read by --source lift only
        main(args + ["--lift-samples", str(tmp_path / "lift.npz")])
    assert "would be ignored" in capsys.readouterr().err


def test_cell_values_are_the_evaluation_models_q_and_the_policy_maximises_them(tmp_path, capsys, stack_data):
    """``diagnose.cell_values`` (``robosuite_diagnose.py values``): per action sampled at a cell,
    its n and stay as counted, R the lowered mean reward, Q = R + gamma T V of the composite's
    values; the evaluated policy's action there has the largest Q; Q_explore is the explorer's."""
    import runpy
    from pathlib import Path

    from robosuite_bridge.diagnose import cell_values

    phases, pes = phases_for("stack"), Pessimism(1.0, 3)
    P, m = phases[2], stack_data.phase == 2
    c, act = P.cells(stack_data.F[m]), stack_data.action[m]
    c2 = np.where(stack_data.success[m], P.done_cell, P.cells(stack_data.F2[m]))  # a success enters done
    cells, n = np.unique(c, return_counts=True)
    top = [int(x) for x in cells[np.argsort(-n)[:3]]]
    rows = cell_values(phases, stack_data, {}, 2, top, 0.95, pes)
    ex = PhaseExplorer(stack_data, phases, 0.95, 0.0)
    pol = solve_task(build_task_models(stack_data, phases, pessimism=pes), 0.95)
    for cell in top:
        mine = [r for r in rows if r["cell"] == cell]
        assert sorted(r["action"] for r in mine) == np.unique(act[c == cell]).tolist()
        for r in mine:
            k = (c == cell) & (act == r["action"])
            assert r["n"] == k.sum() and r["stay"] == pytest.approx(np.mean(c2[k] == cell), abs=1e-12)
            assert r["Q_explore"] == ex.q[2][cell, r["action"]]
        assert sum(r["chosen"] for r in mine) == 1  # Bellman: V(cell) = max_a Q(cell, a), taken by the policy
        assert next(r["Q"] for r in mine if r["chosen"]) == pytest.approx(max(r["Q"] for r in mine), abs=1e-6)
        assert max(r["Q"] for r in mine) == pytest.approx(pol.values[2][cell], abs=1e-6)
    low = cell_values(phases, stack_data, {}, 2, top[:1], 0.95, Pessimism(0.0, 3))
    assert all(r["R"] > q["R"] for r, q in zip(low, rows))  # c / sqrt(n) lowers every mean
    study_run = tmp_path / "stack" / "compositional" / "seed_0"
    study_run.mkdir(parents=True)
    stack_data.save(study_run / "samples.npz")
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    assert main(["values", "--out", str(tmp_path), "--task", "stack", "--phase", "2", "--cells", str(top[0])]) == 0
    assert "<- chosen" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["values", "--out", str(tmp_path), "--task", "stack", "--phase", "2", "--cells", str(P.n_cells)])
    assert "values needs --cells" in capsys.readouterr().err


def test_hand_moves_are_the_hands_median_displacement_per_action(tmp_path, capsys):
    """``diagnose.hand_moves`` (``robosuite_diagnose.py hand``): per action of the phase with
    ``min_n`` samples, the median of the hand's displacement over a step; other phases ignored."""
    import runpy
    from pathlib import Path

    from robosuite_bridge.diagnose import hand_moves
    from robosuite_bridge.discretize import HAND

    spec = replace(TASKS["can"], descend=("reach",))
    P = phases_for(spec)[0]
    fwd, desc = (next(k for k in range(P.n_actions) if P.action_name(k) == x) for x in ("+x*1", "+x-z*1"))
    n = 60
    F = np.zeros((n, N_TASK_FEAT))
    F2 = F.copy()
    act = np.repeat([fwd, desc, 0], 20).astype(np.int16)
    F2[:20, HAND.start] = 0.018
    F2[20:40, HAND.start], F2[20:40, HAND.start + 2] = 0.017, -0.019
    F2[20:23, HAND.start] = 1.0  # three outliers do not move a median
    phase = np.r_[np.zeros(40, np.int8), np.ones(20, np.int8)]  # the last 20 are another phase's
    data = TaskSamples(F, F2, phase, act, np.zeros(n, bool), np.zeros(n, np.int64))
    got = {P.action_name(r["action"]): (r["n"], tuple(np.round(r["median"], 6))) for r in hand_moves(data, 0, P.n_actions)}
    assert got == {"+x*1": (20, (0.018, 0.0, 0.0)), "+x-z*1": (20, (0.017, 0.0, -0.019))}
    assert hand_moves(data, 0, P.n_actions, min_n=21) == []
    run = tmp_path / "can" / "compositional" / "seed_0"
    run.mkdir(parents=True)
    data.save(run / "samples.npz")
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    assert main(["hand", "--out", str(tmp_path), "--task", "can", "--seeds", "1", "--phase", "0", "--descend", "reach"]) == 0
    assert "+x-z*1 n=    20  +17.0   +0.0  -19.0" in capsys.readouterr().out


def test_object_moves_are_median_displacements_along_the_move_by_position_bin(tmp_path, capsys):
    """``diagnose.object_moves`` (``robosuite_diagnose.py moves``): bins of the object's absolute
    position, the median of its displacement projected on the move's direction, bins under
    ``min_n`` samples left out."""
    import runpy
    from pathlib import Path

    from robosuite_bridge.diagnose import object_moves
    from robosuite_bridge.tasks import OBJ

    P = phases_for("can")[3]
    up = next(k for k in range(P.n_actions) if P.action_name(k) == "+y*1")
    n = 40
    F = np.zeros((n, N_TASK_FEAT))
    F[:, OBJ] = np.column_stack([np.full(n, 0.15), np.repeat([0.22, 0.26], n // 2), np.tile([0.92, 0.96], n // 2)])
    F2 = F.copy()
    blocked = (F[:, OBJ][:, 1] > 0.24) & (F[:, OBJ][:, 2] < 0.94)
    F2[:, OBJ.start + 1] += np.where(blocked, 0.002, 0.02)
    F2[:, OBJ.start] += 0.5  # sideways motion does not count along +y
    F2[:, OBJ.start + 2] += 0.01
    F2[:3, OBJ.start + 1] -= 0.1  # three outliers do not move a median
    data = TaskSamples(F, F2, np.full(n, 3, np.int8), np.full(n, up, np.int16), np.zeros(n, bool), np.zeros(n, np.int64))
    rows = object_moves(data, 3, P.moves[up], up, ("z", (0.9, 0.94, 0.98)), ("y", (0.2, 0.24, 0.3)))
    got = {(r["z"], r["y"]): (r["n"], round(r["median"], 6)) for r in rows}
    assert got == {((0.9, 0.94), (0.2, 0.24)): (10, 0.02), ((0.9, 0.94), (0.24, 0.3)): (10, 0.002),
                   ((0.94, 0.98), (0.2, 0.24)): (10, 0.02), ((0.94, 0.98), (0.24, 0.3)): (10, 0.02)}
    assert object_moves(data, 3, P.moves[up], up, ("z", (0.9, 0.94, 0.98)), ("y", (0.2, 0.24, 0.3)), min_n=11) == []
    down, rise = (next(k for k in range(P.n_actions) if P.action_name(k) == x) for x in ("-y*1", "+z*1"))
    assert object_moves(data, 3, P.moves[down], up, ("z", (0.9, 0.98)), ("y", (0.2, 0.3)))[0]["median"] < 0
    assert object_moves(data, 3, P.moves[rise], up, ("z", (0.9, 0.98)), ("y", (0.2, 0.3)))[0]["median"] == \
        pytest.approx(0.01)
    run = tmp_path / "can" / "compositional" / "seed_0"
    run.mkdir(parents=True)
    data.save(run / "samples.npz")
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    args = ["moves", "--out", str(tmp_path), "--task", "can", "--seeds", "1", "--phase", "3", "--action", "+y*1"]
    assert main(args + ["--rows", "z=0.9,0.94,0.98", "--cols", "y=0.2,0.24,0.3"]) == 0
    assert "z [0.9, 0.94) y [0.24, 0.3): n=   10 median   2.0 mm" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(args + ["--rows", "speed=0.9,1", "--cols", "y=0.2,0.3"])
    assert "AXIS=E1,E2" in capsys.readouterr().err


def test_diagnose_theorem3_and_trace_build_a_reuse_run_with_its_lift_samples(tmp_path, capsys, stack_data):
    """``--method reuse`` (or recycle) reads OUT/<task>/<method> and builds the run's models with
    its Lift samples, as the study evaluated them: the printed report is that model's, the
    traced episodes are the evaluated policy's; without Lift samples it is a ConfigurationError."""
    import runpy
    from pathlib import Path

    from catmdp.errors import ConfigurationError
    from robosuite_bridge import study
    from robosuite_bridge.diagnose import trace_failures

    lift = stack_data.select(stack_data.phase < 2)
    lift.save(tmp_path / "lift.npz")
    study.run("stack", "reuse", 0, 150, tmp_path, 150, 1, lift=lift, env=FakeStack(), log=lambda *_: None)
    data = TaskSamples.load(tmp_path / "stack" / "reuse" / "seed_0" / "samples.npz")
    phases, src = phases_for("stack"), study.sources_for("reuse", "stack", lift)[0]
    _, (pol, _) = study.greedy_chooser(phases, data, src, 0.95, None, study.TASKS["stack"].pessimism, report=True)
    _, (own, _) = study.greedy_chooser(phases, data, {}, 0.95, None, study.TASKS["stack"].pessimism, report=True)
    assert study.theorem3_text(pol) != study.theorem3_text(own)  # the Lift samples change the models
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    args = ["theorem3", "--out", str(tmp_path), "--task", "stack", "--method", "reuse", "--seeds", "1"]
    assert main(args + ["--lift-samples", str(tmp_path / "lift.npz")]) == 0
    assert capsys.readouterr().out == f"stack seed 0: forward-moving: {pol.forward_moving}\n{study.theorem3_text(pol)}\n"
    with pytest.raises(ConfigurationError, match="need Lift samples"):
        main(args)
    with pytest.raises(SystemExit):  # Lift samples for a compositional run: refused, not ignored
        main(["theorem3", "--out", str(tmp_path), "--task", "stack", "--lift-samples", str(tmp_path / "lift.npz")])
    assert "would be ignored" in capsys.readouterr().err
    rows = trace_failures(FakeStack(), phases, data, 1, 3, (0, 1_000_000), last=2, sources=src)
    ev = study.evaluate(FakeStack(), phases, data, src, 0, 3, 0.95)
    assert sum(r["success"] for r in rows) == round(ev["success_rate"] * 3)


def test_scripted_release_succeeds_over_the_goal_only():
    from robosuite_bridge.diagnose import scripted_release

    env = FakeStack()  # stacked when released within 1.5 cm in xy and above the goal - 1 cm
    for off, ok in (((0, 0, 0), True), ((0.004, -0.004, 0.0), True), ((0.03, 0, 0), False),
                    ((0, 0, -0.02), False), ((0, 0, 0.02), True)):
        r = scripted_release(env, [0, 0], np.array(off, float))
        assert r["success"] == ok, off
        assert np.abs(r["offset"] - off).max() < 0.003  # the release happened where it was asked


def test_scripted_grasp_closes_at_the_offset_asked_after_resting():
    """``scripted_grasp``'s offset and rest: the hand closes at grasp point + offset (FakeStack
    grasps within 1.5 cm: raised at 4 mm, left on the table at 3 cm), after ``rest`` zero steps."""
    from robosuite_bridge.diagnose import scripted_grasp

    env = FakeStack()
    for off, raised in (((0.004, 0.0, 0.0), True), ((0.03, 0.0, 0.0), False)):
        F = scripted_grasp(env, [0, 0], 0.1, off)
        assert (F[5] > TABLE + 0.05) == raised, off
    used = []
    for rest in (0, 3):
        n = env.steps
        F = scripted_grasp(env, [0, 0], 0.0, (0.03, 0.0, 0.01), rest=rest)
        assert np.abs(F[0:3] - F[3:6] - (0.03, 0.0, 0.01)).max() < 0.003  # closed where asked, not on the object
        used.append(env.steps - n)
    assert used[1] == used[0] + 3  # the same servo and close steps, and the rest


def test_diagnose_grasp_actions_parse_into_the_lift_sequence():
    import runpy
    from pathlib import Path

    parse = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["lift_actions"]
    assert parse("hold0/close*3,up1/close") == ["hold0/close"] * 3 + ["up1/close"]
    assert parse("up1/close") == ["up1/close"]
    with pytest.raises(ConfigurationError, match="whole number"):
        parse("hold0/close*x")


def test_diagnose_cli_release_prints_the_table_of_the_runs_samples(tmp_path, capsys):
    import runpy
    from pathlib import Path

    from catmdp.errors import ConfigurationError
    from robosuite_bridge import study
    from robosuite_bridge.diagnose import release_offsets

    for seed in (0, 1):
        study.run("stack", "compositional", seed, 300, tmp_path, 300, 1, env=FakeStack(), log=lambda *_: None)
    n = sum(len(release_offsets(TaskSamples.load(tmp_path / "stack" / "compositional" / f"seed_{s}" / "samples.npz"),
                                phases_for("stack"))[1]) for s in (0, 1))
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    assert main(["release", "--out", str(tmp_path), "--task", "stack", "--seeds", "2", "--by-height", "off",
                 "--radii", "0.01"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith(f"stack: {n} episodes with an open") and n > 0
    assert sum(int(line.split("n=")[1].split()[0]) for line in out[1:]) == n
    assert main(["release", "--out", str(tmp_path), "--task", "stack", "--seeds", "2", "--by-height", "off",
                 "--ends", "1.0"]) == 0
    out = capsys.readouterr().out.splitlines()
    k = next(i for i, line in enumerate(out) if "failed episodes released within 1" in line)
    failed = int(out[k].split()[0])
    assert failed == n - int(out[0].split(", ")[1].split()[0])  # every failure is within 1 m
    assert sum(int(line.rsplit(": ", 1)[1]) for line in out[k + 1:]) == failed and len(out[k + 1:]) == 5
    with pytest.raises(FileNotFoundError, match="seed_2.*no finished compositional run of stack seed 2"):
        main(["release", "--out", str(tmp_path), "--task", "stack", "--seeds", "3"])
    runs = [tmp_path / "stack" / "compositional" / f"seed_{s}" for s in (0, 1)]
    early = sum(len(release_offsets(study.first_steps(r, 150), phases_for("stack"))[1]) for r in runs)
    assert main(["release", "--out", str(tmp_path), "--task", "stack", "--seeds", "2", "--upto", "150"]) == 0
    assert capsys.readouterr().out.startswith(f"stack: {early} episodes with an open") and early < n
    with pytest.raises(ConfigurationError, match="fewer than 10000"):
        main(["theorem3", "--out", str(tmp_path), "--task", "stack", "--seeds", "1", "--upto", "10000"])
    assert main(["theorem3", "--out", str(tmp_path), "--task", "stack", "--seeds", "2"]) == 0
    out = capsys.readouterr().out
    assert [line for line in out.splitlines() if line.startswith("stack seed")] == [
        f"stack seed {s}: forward-moving: True" for s in (0, 1)]
    assert out.count("Theorem 3 report") == 2 and "stitched" in out
    from robosuite_bridge.diagnose import lift_starts
    lifts = [lift_starts(TaskSamples.load(r / "samples.npz"), phases_for("stack")) for r in runs]
    assert main(["lift", "--out", str(tmp_path), "--task", "stack", "--seeds", "2", "--rows", "dx=-0.003,0"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0] == (f"stack: {sum(len(x['lost']) for x in lifts)} lift phases, "
                      f"{sum(int(x['lost'].sum()) for x in lifts)} lost the object within 6 steps, "
                      f"{sum(int(x['horizon'].sum()) for x in lifts)} ran out the lift's horizon")
    assert sum(int(line.split("n=")[1].split()[0]) for line in out[1:]) == sum(len(x["lost"]) for x in lifts) > 0
    assert main(["lift", "--out", str(tmp_path), "--task", "stack", "--seeds", "2", "--rows", "dz=", "--cols", "speed=0.06"]) == 0
    lines = capsys.readouterr().out.splitlines()[1:]  # one dz bin: the speed's two at most
    assert 1 <= len(lines) <= 2 and all(line.startswith("  dz [-inf, inf) speed [") for line in lines)
    assert sum(int(line.split("n=")[1].split()[0]) for line in lines) == sum(len(x["lost"]) for x in lifts)
    with pytest.raises(SystemExit):
        main(["theorem3", "--task", "stack"])  # no --out
    assert "theorem3 needs --out" in capsys.readouterr().err
    with pytest.raises(ValueError, match="place phase last, not lift"):
        release_offsets(TaskSamples.load(tmp_path / "stack" / "compositional" / "seed_0" / "samples.npz"),
                        phases_for("lift"))


def test_study_cli_overrides_the_tasks_pessimism_and_frontier(tmp_path, monkeypatch):
    from robosuite_bridge import study

    got = []
    monkeypatch.setattr(study, "run", lambda t, m, s, *a, spec=None, **k: got.append((t, spec)))
    monkeypatch.setattr(study, "_outputs", lambda *a: None)
    study.main(["--tasks", "stack,nut", "--methods", "compositional", "--out", str(tmp_path),
                "--pessimism", "0.5", "--frontier", "on", "--stay", "2"])
    assert [(t, s.eval_pessimism, s.frontier, s.pessimism) for t, s in got] == [
        ("stack", 0.5, True, Pessimism(0.5, 2)), ("nut", 0.5, True, Pessimism(0.5, 2, ("place",)))]
    got.clear()
    study.main(["--tasks", "stack,nut", "--methods", "compositional", "--out", str(tmp_path),
                "--stay-phases", "all"])  # every phase gets each task's own count
    assert [(t, s.pessimism.stay_phases, s.eval_stay) for t, s in got] == [("stack", None, 0), ("nut", None, 3)]
    got.clear()
    study.main(["--tasks", "nut", "--methods", "compositional", "--out", str(tmp_path), "--stay-phases", "lift,place"])
    assert got[0][1].eval_stay_phases == ("lift", "place")
    got.clear()
    with pytest.raises(ValueError, match="'stack'.*'transport'"):
        study.main(["--tasks", "stack", "--methods", "compositional", "--out", str(tmp_path), "--stay-phases", "transport"])
    study.main(["--tasks", "stack", "--methods", "compositional", "--out", str(tmp_path)])
    assert got == [("stack", study.TASKS["stack"])]
    with pytest.raises(ValueError, match="stay"):  # before anything runs
        study.main(["--tasks", "stack", "--methods", "compositional", "--out", str(tmp_path), "--stay", "-1"])


def test_nut_explorer_never_opens_at_random_far_from_the_goal():
    """Nut's ``open`` commits the release: the explorer's random draws (epsilon = 1 here)
    include it only within ``random_open_xy`` of the goal; Stack's include it everywhere."""
    rng = np.random.default_rng(0)
    for task, far_open in (("nut", False), ("stack", True)):
        phases = phases_for(task)
        place = phases[2]
        ex = PhaseExplorer(TaskSamples.empty(), phases, epsilon=1.0)
        OPEN = place.n_actions - 1
        far = int(place.cells(fv([0, 0, 1.0], [0.0, 0.0, 1.0], 0.05, 1.0, goal=(0.2, 0.0, 1.0)))[0])
        near = int(place.cells(fv([0, 0, 1.0], [0.0, 0.0, 1.0], 0.05, 1.0, goal=(0.0, 0.0, 1.0)))[0])
        at_far = {ex.act(2, far, rng) for _ in range(400)}
        at_near = {ex.act(2, near, rng) for _ in range(400)}
        assert at_near == set(range(place.n_actions))
        assert (OPEN in at_far) == far_open and len(at_far - {OPEN}) == OPEN


def test_the_bridge_raises_only_typed_errors_that_name_the_bad_value():
    """Every ``raise`` of the bridge is a ``catmdp.errors`` type (one module of typed
    errors), and bad settings name the offending value."""
    import ast
    import pathlib

    from catmdp.errors import CatMDPError, ConfigurationError
    from robosuite_bridge import study
    from robosuite_bridge.discretize import Grid

    root = pathlib.Path(study.__file__).parent
    untyped = []
    for f in sorted(root.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Raise) and node.exc is not None:
                exc = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
                name = getattr(exc, "id", getattr(exc, "attr", ""))
                if name.endswith(("ValueError", "TypeError", "KeyError", "RuntimeError")):
                    untyped.append(f"{f.name}:{node.lineno}")
    assert not untyped
    assert issubclass(ConfigurationError, CatMDPError) and issubclass(ConfigurationError, ValueError)
    for bad, match in ((lambda: study.sources_for("shuffle", "can", TaskSamples.empty()), "'shuffle'"),
                       (lambda: study.sources_for("recycle", "nut", TaskSamples.empty()), "'nut'"),
                       (lambda: Grid(((0.0, 1.0),), ("a", "b")), "2 names for 1 axes"),
                       (lambda: Grid(((1.0, 0.0),)), r"axis 0"),
                       (lambda: build_task_models(TaskSamples.empty(), phases_for("stack"), {1: ("mix", None)}), "'mix'")):
        with pytest.raises(ConfigurationError, match=match):
            bad()


def test_heldout_names_say_which_phases_got_the_pseudo_samples():
    from robosuite_bridge.study import heldout_name

    stack, nut = TASKS["stack"], TASKS["nut"]  # Stack: no pseudo-samples; Nut: 3, on place only
    assert heldout_name("stack", stack) == "heldout.csv" and heldout_name("nut", nut) == "heldout.csv"
    assert heldout_name("stack", replace(stack, eval_stay=3)) == "heldout_stay3.csv"
    assert heldout_name("stack", replace(stack, eval_stay=3, eval_stay_phases=("place",))) == \
        "heldout_stay3_stayplace.csv"
    assert heldout_name("nut", replace(nut, eval_stay_phases=None)) == "heldout_stayall.csv"
    assert heldout_name("nut", replace(nut, eval_stay_phases=("lift", "place"))) == "heldout_staylift-place.csv"
    assert nut.pessimism.stay_for("place") == 3 and nut.pessimism.stay_for("lift") == 0


def test_reach_speed_makes_reached_need_a_slow_hand():
    """``TaskSpec.reach_speed``: reach gets the hand-speed axis and ``stay``; a hand at the
    grasp point still moving faster than the first edge has not reached; the default is none."""
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    slow = replace(can, reach_speed=(0.06,))
    r, r0 = phases_for(slow)[0], phases_for(can)[0]
    assert r.d.speed_edges == (0.06,) and r.n_actions == r0.n_actions + 1 == 13
    assert r.action_name(12) == "stay" and r0.d.speed_edges == ()
    still = fv([0, 0, TABLE + 0.02], [0, 0, TABLE + 0.02])
    moving = still.copy()
    moving[9:12] = (0.05, 0.0, -0.04)  # ||v|| 0.064 m/s
    assert r0.goal(moving)[0] and r0.goal(still)[0]
    assert r.goal(still)[0] and not r.goal(moving)[0]
    assert r.terminal_cells() == (int(r.cells(still)[0]),)
    assert heldout_name("can", slow) == "heldout_reach0.06.csv" and heldout_name("can", can) == "heldout.csv"
    for bad in ((0.1, 0.06), (0.0,), (0.06, 0.06)):
        with pytest.raises(ConfigurationError, match="reach_speed"):
            replace(can, reach_speed=bad)


def test_reach_rest_splits_the_cells_by_speed_but_reached_is_the_box_at_any_speed():
    """``TaskSpec.reach_rest`` (round 51): reach's cells gain a two-bin hand-speed axis (no ``stay``),
    so a hand at rest beside the grasp point is a cell of its own; a hand in the goal box is reached
    moving or not (one goal cell), in the cells and in the exploration prior alike."""
    from robosuite_bridge.loop import reach_prior
    from robosuite_bridge.study import ZIGZAG_ONLY, baseline_spec, heldout_name

    nut = TASKS["nut"]
    rest = replace(nut, reach_rest=0.02)
    r, r0 = phases_for(rest)[0], phases_for(nut)[0]
    assert r.d.speed_edges == (0.02,) and not r.d.speed_goal and r0.d.speed_edges == ()
    assert r.n_actions == r0.n_actions and r.n_cells == 2 * r0.n_cells
    still = fv([0, 0, TABLE + 0.02], [0, 0, TABLE + 0.02])
    moving = still.copy()
    moving[9:12] = (0.05, 0.0, -0.04)  # ||v|| 0.064 m/s
    assert r.goal(still)[0] and r.goal(moving)[0] and r.terminal_cells() == (int(r.cells(moving)[0]),)
    beside_still, beside_moving = still.copy(), moving.copy()
    beside_still[0] = beside_moving[0] = 0.015  # 1.5 cm from the grasp point in x: outside the box
    c_still, c_moving = int(r.cells(beside_still)[0]), int(r.cells(beside_moving)[0])
    assert c_still != c_moving and r0.cells(beside_still)[0] == r0.cells(beside_moving)[0]
    assert r.d.goal_cell not in (c_still, c_moving)
    # the prior's moves arrive moving; those into the box enter the goal cell from both speeds' cells
    _, c2, _ = reach_prior(r.d)
    _, c20, _ = reach_prior(r0.d)
    assert (c2 == r.d.goal_cell).sum() == 2 * (c20 == r0.d.goal_cell).sum() > 0
    assert heldout_name("nut", rest) == "heldout_rest0.02.csv" and heldout_name("nut", nut) == "heldout.csv"
    assert ZIGZAG_ONLY["reach_rest"] == 0.0
    with pytest.raises(ConfigurationError, match="reach-rest"):
        baseline_spec("nut", rest)
    for bad in (-0.01, 1.0, True):
        with pytest.raises(ConfigurationError, match="reach_rest"):
            replace(nut, reach_rest=bad)
    with pytest.raises(ConfigurationError, match="reach_rest"):
        replace(nut, reach_rest=0.02, reach_speed=(0.06,))


def test_resting_steps_split_reach_near_the_grasp_point_by_the_hand_s_speed():
    """``diagnose.resting_steps`` (``robosuite_diagnose.py rest``, round 51): only reach steps from within
    ``near`` of the grasp point and outside reached count; a hand below ``speed`` is at rest; stayed is
    the offset cell unchanged (whatever the run's speed axis), entered is reached after the step."""
    from robosuite_bridge.diagnose import resting_steps

    def row(hand, v, hand2, phase=0):
        f = fv(hand, [0, 0, TABLE + 0.02])
        f[9:12] = v
        return f, fv(hand2, [0, 0, TABLE + 0.02]), phase

    z = TABLE + 0.02
    rows = [row([0.015, 0, z], (0, 0, 0), [0.015, 0.001, z]),       # at rest, stays
            row([0.015, 0, z], (0.01, 0, 0), [0.005, 0, z]),        # at rest (0.01 m/s), enters reached
            row([0.015, 0, z], (0.05, 0, 0), [0.005, 0, z]),        # moving, enters reached
            row([0.015, 0, z], (0.05, 0, 0), [0.016, 0, z]),        # moving, stays
            row([0.015, 0, z], (0.05, 0, 0), [0.016, 0, z], 1),     # not reach: left out
            row([0.04, 0, z], (0, 0, 0), [0.04, 0, z]),             # 4 cm away: left out
            row([0.0, 0, z], (0, 0, 0), [0.0, 0, z])]               # in reached already: left out
    F, F2, ph = map(np.array, zip(*rows))
    n = len(ph)
    d = TaskSamples(F, F2, ph.astype(np.int8), np.zeros(n, np.int16), np.zeros(n, bool), np.zeros(n, np.int64))
    for spec in (TASKS["nut"], replace(TASKS["nut"], reach_rest=0.02)):
        rest, moving = resting_steps(d, phases_for(spec)[0], speed=0.02, near=0.02)
        assert (rest["hand"], rest["n"], rest["stayed"], rest["entered"]) == ("at rest", 2, 0.5, 0.5)
        assert (moving["n"], moving["stayed"], moving["entered"]) == (2, 0.5, 0.5)
    assert resting_steps(d, phases_for(TASKS["nut"])[0], speed=0.005)[0]["n"] == 1


def test_estimate_refuses_actions_outside_the_phase():
    """An action index past the phase's actions (samples of a reach with ``stay`` read by one
    without) would fold into the next cell's pairs: a clear error naming it instead."""
    ok = estimate([0, 1], [1, 0], [1, 1], [0.0, 0.0], n_cells=2, n_actions=2)
    assert ok.pairs.tolist() == [[0, 1], [1, 0]]
    with pytest.raises(ConfigurationError, match="action 2 at cell 0"):
        estimate([0, 1], [2, 0], [1, 1], [0.0, 0.0], n_cells=2, n_actions=2)
    with pytest.raises(ConfigurationError, match="action -1 at cell 1"):
        estimate([0, 1], [0, -1], [1, 1], [0.0, 0.0], n_cells=2, n_actions=2)


def test_a_reach_speed_run_is_read_back_with_its_setting_only(tmp_path, capsys):
    """A run trained with ``reach_speed`` samples reach's ``stay``; held-out evaluation and the
    diagnose CLI build its models with the same setting (``spec`` / ``--reach-speed``), and
    without it the samples' ``stay`` is refused by name, not folded into another pair."""
    import runpy
    from pathlib import Path

    from robosuite_bridge import study

    slow = replace(TASKS["stack"], reach_speed=(0.06,))
    study.run("stack", "compositional", 0, 300, tmp_path, 300, 1, env=FakeStack(), log=lambda *_: None, spec=slow)
    data = TaskSamples.load(tmp_path / "stack" / "compositional" / "seed_0" / "samples.npz")
    assert (data.action[data.phase == 0] == 12).any()  # reach's 13th action, stay
    rows = study.heldout(tmp_path, "stack", [0], 2, spec=slow, env_for=lambda t, s: FakeStack(), log=lambda *_: None)
    assert len(rows) == 1 and (tmp_path / "stack" / "compositional" / "heldout_reach0.06.csv").exists()
    with pytest.raises(ConfigurationError, match="action 12 at cell"):
        study.heldout(tmp_path, "stack", [0], 2, env_for=lambda t, s: FakeStack(), log=lambda *_: None)
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    args = ["theorem3", "--out", str(tmp_path), "--task", "stack", "--seeds", "1"]
    _, (pol, _) = study.greedy_chooser(phases_for(slow), data, {}, 0.95, None, slow.pessimism, report=True)
    assert main(args + ["--reach-speed", "0.06"]) == 0
    assert capsys.readouterr().out == f"stack seed 0: forward-moving: {pol.forward_moving}\n{study.theorem3_text(pol)}\n"
    with pytest.raises(ConfigurationError, match="outside 0..11"):
        main(args)
    with pytest.raises(SystemExit):  # not numbers: argparse's usage error, not a ValueError inside
        main(args + ["--reach-speed", "0.03,fast"])
    assert "invalid bin_edges value: '0.03,fast'" in capsys.readouterr().err
    with pytest.raises(ConfigurationError, match="reach_speed must be increasing"):
        main(args + ["--reach-speed", "0.1,0.03"])


class FakeMoving(FakeStack):
    """FakeStack with the hand's velocity: the last command's move per 0.05 s step."""

    def reset(self, seed=None):
        super().reset(seed)
        self.v = np.zeros(3)

    def step(self, a):
        before = self.hand.copy()
        super().step(a)
        self.v = (self.hand - before) / 0.05

    def feature_vector(self):
        F = super().feature_vector()
        F[9:12] = self.v
        return F


def test_the_lift_brake_executes_and_records_hold_open_at_the_hand():
    """``TaskSpec.lift_brake``: while the hand's xy speed is at or above it at the lift's start
    (at most ``brake_steps`` steps), the lift executes and records ``hold0/open`` with its hold
    point at the hand (OSC's zero command), then the policy's actions, held where it stopped."""
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    lift = phases_for(replace(can, lift_brake=0.03))[1]
    assert lift.brake_speed == 0.03 and phases_for(can)[1].brake_speed == 0.0
    hold_open = 2
    assert lift.action_name(hold_open) == "hold0/open" and lift.action_name(1) == "up1/close"
    fast, slow = fv([0.01, 0, TABLE + 0.02], [0, 0, TABLE + 0.02]), fv([0.012, 0, TABLE + 0.02], [0, 0, TABLE + 0.02])
    fast[9:12] = (0.03, 0.0, -0.2)  # xy 0.03 m/s: braked (z speed does not count)
    slow[9:12] = (0.02, 0.02, -0.2)  # xy 0.028
    ctx: dict = {}
    lift.start(fast, ctx)
    for _ in range(lift.brake_steps):
        assert lift.executed(1, fast, ctx) == hold_open
        assert lift.command(hold_open, fast, ctx).tolist() == [0.0, 0.0, 0.0, -1.0]
    assert lift.executed(1, fast, ctx) == 1  # at most brake_steps steps
    ctx = {}
    lift.start(fast, ctx)
    assert lift.executed(1, fast, ctx) == hold_open and lift.executed(1, slow, ctx) == 1
    assert ctx["hold_xy"].tolist() == slow[0:2].tolist()  # held where it stopped
    assert lift.executed(1, fast, ctx) == 1  # braked once, at the start only
    off, ctx = phases_for(can)[1], {}
    off.start(fast, ctx)
    assert off.executed(1, fast, ctx) == 1 and ctx["hold_xy"].tolist() == fast[0:2].tolist()
    assert heldout_name("can", replace(can, lift_brake=0.03)) == "heldout_brake0.03.csv"
    for bad in (-0.01, 1.0):
        with pytest.raises(ConfigurationError, match="lift_brake"):
            replace(can, lift_brake=bad)


def test_the_lift_holds_a_grip_that_holds_the_object_up():
    """``TaskSpec.lift_hold_grip``: an ``x/open`` is executed and recorded as ``x/close`` while the
    object is that high or more above the table column (a union of cells: the edge is one of the
    object-height axis'), untouched below it, and every action untouched without the rule; the
    rule runs after the brake; the edge must be one of the axis'."""
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    lift, off = phases_for(replace(can, lift_hold_grip=0.08))[1], phases_for(can)[1]
    names = [lift.action_name(a) for a in range(lift.n_actions)]
    assert names == ["up1/open", "up1/close", "hold0/open", "hold0/close", "down1/open", "down1/close"]
    up, at, low = (fv([0, 0, TABLE + z + 0.01], [0, 0, TABLE + z], w=0.05, cmd=0.2) for z in (0.12, 0.0801, 0.0799))
    for F in (up, at, low):
        ctx: dict = {}
        lift.start(F, ctx)
        held = F is not low
        assert [lift.executed(a, F, ctx) for a in range(6)] == ([1, 1, 3, 3, 5, 5] if held else list(range(6)))
        assert [off.executed(a, F, ctx) for a in range(6)] == list(range(6))
    c_at, c_low = lift.cells(np.stack([at, low]))
    assert np.unravel_index(c_at, lift.grid.shape)[0] == np.unravel_index(c_low, lift.grid.shape)[0] + 1
    braked = phases_for(replace(can, lift_hold_grip=0.08, lift_brake=0.03))[1]
    fast = up.copy()
    fast[9:12] = (0.05, 0.0, 0.0)
    ctx = {}
    braked.start(fast, ctx)
    assert braked.executed(1, fast, ctx) == 3  # the brake's hold0/open, then held closed
    assert heldout_name("can", replace(can, lift_hold_grip=0.08)) == "heldout_holdgrip0.08.csv"
    with pytest.raises(ConfigurationError, match="hold_grip.*edge"):
        replace(can, lift_hold_grip=0.09)
    with pytest.raises(ConfigurationError, match="no lift phase"):
        replace(TASKS["stack"], phases=("reach",), lift_hold_grip=0.04)


def test_the_explorer_never_picks_an_open_the_held_grip_replaces(stack_data):
    """With ``lift_hold_grip`` the lift's opens in the held cells are ``blocked_actions``: worth -inf
    to ``explore_q`` (their samples are recorded as closes, so their optimism would never resolve)
    and never drawn at random; elsewhere, and without the rule, the explorer is unchanged."""
    from robosuite_bridge.tasks import PhaseExplorer

    spec = replace(TASKS["stack"], lift_hold_grip=0.026)
    phases, plain = phases_for(spec), phases_for("stack")
    lift = phases[1]
    b = lift.blocked_actions()
    assert plain[1].blocked_actions() is None and b.shape == (lift.n_cells, lift.n_actions)
    zo = np.unravel_index(np.arange(lift.n_cells), lift.grid.shape)[0]
    held = zo >= lift.d.edges_zo.index(0.026) + 1
    assert (b.any(axis=1) == held).all() and (b[held] == [True, False] * 3).all()
    ex, ex0 = PhaseExplorer(stack_data, phases), PhaseExplorer(stack_data, plain)
    assert np.isneginf(ex.q[1][b]).all() and np.isfinite(ex.q[1][~b]).all()
    greedy = np.array([ex.act(1, c, None) for c in range(lift.n_cells)])
    assert not b[np.arange(lift.n_cells), greedy].any()
    rng = np.random.default_rng(0)
    cells = np.flatnonzero(held)[:50]
    drawn = np.array([[ex.act(1, c, rng, epsilon=1.0) for _ in range(12)] for c in cells])
    assert not b[cells[:, None], drawn].any()
    drawn0 = np.array([[ex0.act(1, c, rng, epsilon=1.0) for _ in range(12)] for c in cells])
    assert b[cells[:, None], drawn0].any()  # without the rule, opens are drawn there
    np.testing.assert_array_equal(ex.q[0], ex0.q[0])  # other phases unchanged


def test_the_lift_closes_in_place_while_the_grip_is_open():
    """``TaskSpec.lift_close`` (``LiftDiscretizer.close_in_place``): a close action's z move is
    sent as 0 while the gripper's accumulated command is below the edge, and as chosen from
    there on; open actions, and every action without the rule, are untouched; the baseline's
    lift stage sends the same commands.  The edge must be a command edge (a function of the cell)."""
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    on = phases_for(replace(can, lift_close=-0.25, lift_close_hold=0.0))
    off = phases_for(replace(can, lift_close=None, lift_close_hold=0.0))
    lift = on[1]
    mono = Monolithic(on)
    k = mono.offsets[1]
    for cmd in (-1.0, -0.6, -0.2, 0.4, 1.0):
        F = fv([0.0, 0, TABLE + 0.07], [0, 0, TABLE + 0.06], cmd=cmd)
        for a in range(lift.n_actions):
            z, g = lift.d._split(a)
            sent = lift.command(a, F, {"hold_xy": F[0:2]})
            assert sent[2] == (0.0 if g > 0 and cmd < -0.25 else z), (cmd, lift.action_name(a))
            assert off[1].command(a, F, {"hold_xy": F[0:2]})[2] == z
            assert mono.command(k + a, F, {"hold_xy": F[0:2], "last_phase": 1}).tolist() == sent.tolist()
    with pytest.raises(ConfigurationError, match="needs the current features"):
        lift.d.command(1)
    for bad in (-0.3, 0.0):
        with pytest.raises(ConfigurationError, match="command edges"):
            replace(can, lift_close=bad)
    assert heldout_name("can", replace(can, lift_close_hold=0.0)) == "heldout_closehold0.csv"
    assert heldout_name("can", replace(can, lift_close=None, lift_close_hold=0.0)) == "heldout_closeoff_closehold0.csv"


def test_the_in_place_close_holds_the_height_where_it_began():
    """``TaskSpec.lift_close_hold`` (``LiftDiscretizer.close_hold_gain``): an in-place close's z
    is servoed to the hand's height at the first close of the run, clip(gain * dz / 0.05); an
    open, a close past the edge or a new lift start ends the run, and the next run holds its own
    height (Can's default, fix 33).  The gain needs the rule and must lie in [0, 10]."""
    can = TASKS["can"]
    assert (can.lift_close, can.lift_close_hold) == (-0.25, 2.0)
    lift = phases_for(can)[1]
    up_close, up_open = lift.d.z_moves.index(1.0) * 2 + 1, lift.d.z_moves.index(1.0) * 2
    at = fv([0.0, 0, TABLE + 0.07], [0, 0, TABLE + 0.06], cmd=-1.0)
    ctx: dict = {}
    lift.start(at, ctx)
    assert lift.command(up_close, at, ctx)[2] == 0.0 and ctx["close_z"] == at[2]
    risen = fv([0.0, 0, TABLE + 0.08], [0, 0, TABLE + 0.06], cmd=-0.6)
    assert lift.command(up_close, risen, ctx)[2] == pytest.approx(-0.4)  # 2 x -1 cm / 5 cm
    far = fv([0.0, 0, TABLE + 0.12], [0, 0, TABLE + 0.06], cmd=-0.6)
    assert lift.command(up_close, far, ctx)[2] == -1.0  # clipped
    closed = fv([0.0, 0, TABLE + 0.08], [0, 0, TABLE + 0.06], cmd=0.0)
    assert lift.command(up_close, closed, ctx)[2] == 1.0 and "close_z" not in ctx  # past the edge: as chosen
    assert lift.command(up_close, risen, ctx)[2] == 0.0 and ctx["close_z"] == risen[2]  # a new run: its own height
    assert lift.command(up_open, risen, ctx)[2] == 1.0 and "close_z" not in ctx
    lift.command(up_close, risen, ctx)
    lift.start(at, ctx)
    assert "close_z" not in ctx
    assert phases_for(replace(can, lift_close_hold=0.0))[1].command(up_close, risen, {"close_z": at[2]})[2] == 0.0
    for bad in ({"lift_close": None}, {"lift_close_hold": -1.0}, {"lift_close_hold": 11.0}):
        with pytest.raises(ConfigurationError, match="close_hold_gain"):
            replace(can, **bad)


def test_the_capped_close_holds_no_higher_than_the_lift_started(capsys):
    """``TaskSpec.lift_close_cap`` (``LiftPhase.close_cap``, fix 34): a run of in-place closes
    begun above the lift's start height is servoed down to it, one begun below holds its own;
    off (the default) holds where the run began.  The cap needs the height hold; ``--lift-close-cap``
    takes on or off and names its held-out file."""
    import argparse

    from robosuite_bridge.study import add_phase_options, heldout_name, phase_overrides

    can = TASKS["can"]
    assert can.lift_close_cap is False
    capped, plain = phases_for(replace(can, lift_close_cap=True))[1], phases_for(can)[1]
    up_close, up_open = capped.d.z_moves.index(1.0) * 2 + 1, capped.d.z_moves.index(1.0) * 2
    at = fv([0.0, 0, TABLE + 0.07], [0, 0, TABLE + 0.06], cmd=-1.0)
    risen = fv([0.0, 0, TABLE + 0.085], [0, 0, TABLE + 0.06], cmd=-1.0)
    low = fv([0.0, 0, TABLE + 0.06], [0, 0, TABLE + 0.06], cmd=-1.0)
    for lift, want in ((capped, (at[2], -0.6)), (plain, (risen[2], 0.0))):
        ctx: dict = {}
        lift.start(at, ctx)
        assert lift.command(up_open, risen, ctx)[2] == 1.0  # up1/open raised the hand 1.5 cm
        cmd = lift.command(up_close, risen, ctx)
        assert ctx["close_z"] == pytest.approx(want[0]) and cmd[2] == pytest.approx(want[1])
    ctx = {}
    capped.start(at, ctx)
    assert capped.command(up_close, low, ctx)[2] == 0.0 and ctx["close_z"] == low[2]  # below the start: its own
    with pytest.raises(ConfigurationError, match="lift_close_cap"):
        replace(can, lift_close_cap=True, lift_close_hold=0.0)
    with pytest.raises(ConfigurationError, match="close_hold_gain is 0.0"):  # built directly, not via a spec
        LiftPhase(close_cap=True)
    ap = argparse.ArgumentParser()
    add_phase_options(ap)
    assert phase_overrides(ap.parse_args(["--lift-close-cap", "on"])) == {"lift_close_cap": True}
    assert phase_overrides(ap.parse_args(["--lift-close-cap", "off"])) == {"lift_close_cap": False}
    assert heldout_name("can", replace(can, lift_close_cap=True)) == "heldout_closecapon.csv"
    assert heldout_name("can", can) == "heldout.csv"
    with pytest.raises(SystemExit):
        ap.parse_args(["--lift-close-cap", "yes"])
    assert "--lift-close-cap: invalid on_off value: 'yes'" in capsys.readouterr().err


def test_lift_close_off_restores_the_runs_made_before_fix_33(capsys):
    """``--lift-close off`` (``study.close_edge``, ``phase_overrides``): no in-place close and no
    height hold, Can's lift before fix 33; a number is an edge; anything else is refused by name."""
    import argparse

    from robosuite_bridge.study import add_phase_options, heldout_name, phase_overrides

    ap = argparse.ArgumentParser()
    add_phase_options(ap)
    assert phase_overrides(ap.parse_args([])) == {}
    off = phase_overrides(ap.parse_args(["--lift-close", "off"]))
    assert off == {"lift_close": None, "lift_close_hold": 0.0}
    spec = replace(TASKS["can"], **off)
    assert not phases_for(spec)[1].d.closing_in_place(1, fv([0.0, 0, TABLE + 0.07], [0, 0, TABLE + 0.06], cmd=-1.0))
    assert heldout_name("can", spec) == "heldout_closeoff_closehold0.csv"
    assert phase_overrides(ap.parse_args(["--lift-close=-0.25", "--lift-close-hold", "0"])) == \
        {"lift_close": -0.25, "lift_close_hold": 0.0}
    with pytest.raises(SystemExit):
        ap.parse_args(["--lift-close", "of"])
    assert "--lift-close: invalid close_edge value: 'of'" in capsys.readouterr().err


def test_an_episode_records_the_braked_action_it_sent():
    """``run_task_episode`` sends and records ``executed``'s action: with the brake the lift's
    first rows from a fast start are ``hold0/open`` whatever the chooser said, without it never."""
    env = FakeMoving()
    moves = phases_for("stack")[0].d.moves

    def choose(i, cell):  # reach: the move towards the grasp point, z first (it arrives moving in xy); lift: up1/close
        d = env.obj - env.hand
        d[:2] *= 0.2 if abs(d[2]) > 0.005 else 1.0
        return 1 if i == 1 else int(np.argmax(moves[:, :3] @ d))

    for brake in (0.03, 0.0):
        phases = phases_for(replace(TASKS["stack"], lift_brake=brake))
        braked = lifts = 0
        for k in range(8):
            s, *_ = run_task_episode(env, phases, choose, [3, k])
            rows = np.flatnonzero(s.phase == 1)
            lifts += len(rows) > 0
            fast = np.cumprod(np.linalg.norm(s.F[rows, 9:11], axis=1) >= 0.03).astype(bool)
            fast[phases[1].brake_steps:] = False
            assert s.action[rows].tolist() == np.where(fast & (brake > 0), 2, 1).tolist()
            braked += int(fast.sum())
        assert lifts == 8 and braked > 0  # every reach arrives, some of them moving


def test_trace_prints_the_braked_action_sent_and_the_one_chosen(tmp_path):
    """``trace_failures`` prints the pair each step sent (``executed``), and what the policy
    chose where the brake overrode it: the first ``brake_steps`` lift steps of a hand that
    always reads 0.05 m/s in x."""
    from robosuite_bridge import study
    from robosuite_bridge.diagnose import trace_failures

    class FakeFast(FakeStack):
        def feature_vector(self):
            F = super().feature_vector()
            F[9] = 0.05
            return F

    study.run("stack", "compositional", 0, 200, tmp_path, 200, 1, env=FakeStack(), log=lambda *_: None)
    data = TaskSamples.load(tmp_path / "stack" / "compositional" / "seed_0" / "samples.npz")
    phases = phases_for(replace(TASKS["stack"], lift_brake=0.03))
    rows = [r for r in trace_failures(FakeFast(), phases, data, 1, 3, (0, 1_000_000), last=50) if r["trace"]]
    assert rows, "the 200-step model should fail in the lift (else nothing is traced)"
    for r in rows:
        sent = [line.split(" cell ")[1].split()[1] for line in r["trace"]]
        assert sent[:phases[1].brake_steps] == ["hold0/open"] * phases[1].brake_steps
        assert all(("(chose " in line) == (k < phases[1].brake_steps) for k, line in enumerate(r["trace"]))


def test_transport_y_edges_are_an_option_of_can_that_keeps_crossed_a_union_of_cells():
    """``TaskSpec.transport_y``: Can's transport gets those y edges (3 cm bins: a +y step leaves
    its cell, so the model sees the progress a 10 cm bin hid); ``crossed`` stays the union of the
    cells above ``cross_y``, which must be an edge; a task without transport refuses the option."""
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    edges = tuple(round(-0.30 + 0.03 * k, 2) for k in range(12))
    fine, coarse = phases_for(replace(can, transport_y=edges))[2], phases_for(can)[2]
    assert fine.edges_y == edges and coarse.edges_y == TransportDiscretizer().edges_y
    assert fine.n_cells == 4 * 13 * 6 and fine.n_actions == coarse.n_actions
    term = set(fine.terminal_cells())
    for y in np.linspace(-0.35, 0.1, 91):
        F = fv([0.05, y, 1.0], [0.05, y, 1.0])
        assert bool(fine.goal(F)[0]) == (y > 0.03) == (int(fine.cells(F)[0]) in term)
    a, b = fv([0.05, -0.29, 1.02], [0.05, -0.29, 1.02]), fv([0.05, -0.26, 1.02], [0.05, -0.26, 1.02])
    assert fine.cells(a)[0] != fine.cells(b)[0] and coarse.cells(a)[0] == coarse.cells(b)[0]
    assert heldout_name("can", replace(can, transport_y=(-0.1, 0.03))) == "heldout_ty-0.1-0.03.csv"
    with pytest.raises(ConfigurationError, match="contain cross_y 0.03"):
        phases_for(replace(can, transport_y=(-0.1, 0.0)))
    with pytest.raises(ConfigurationError, match="no transport phase"):
        replace(TASKS["stack"], transport_y=edges)


def test_reach_top_moves_the_reached_box_top_and_nothing_else():
    """Fix 39 (``TaskSpec.reach_top``, Can's default since round 28): reached is dz in [-0.01, top)
    above the grasp point (a palm resting on bin 1's wall over the can, 1.0-1.2 cm, is inside it at
    0.02) with |dx|, |dy| < 1 cm as before; the other tasks keep the 1 cm box; the option parses,
    names its held-out file and refuses a top outside (0, 0.05)."""
    import argparse

    from robosuite_bridge import study
    from robosuite_bridge.discretize import ReachDiscretizer, reach_edges_z

    can = TASKS["can"]
    assert can.reach_top == 0.02 and all(TASKS[t].reach_top == 0.01 for t in ("lift", "stack", "nut"))
    tall, box = phases_for(can)[0], phases_for(replace(can, reach_top=0.01))[0]
    assert tall.d.edges_z == (-0.02, -0.01, 0.02, 0.03, 0.05, 0.08, 0.12, 0.17) and tall.d.edges_xy == box.d.edges_xy
    assert tall.n_actions == box.n_actions and tall.n_cells == box.n_cells - 11 * 11
    obj = np.array([0.05, -0.05, 0.86])
    for dz in -0.0295 + 0.001 * np.arange(70):  # off the edges: no float ties
        for dx in (0.0, 0.009, 0.011):
            F = fv(obj + [dx, 0.0, dz], obj)
            assert bool(tall.goal(F)[0]) == (-0.01 <= dz < 0.02 and dx < 0.01) == (int(tall.cells(F)[0]) in set(tall.terminal_cells()))
            assert bool(box.goal(F)[0]) == (-0.01 <= dz < 0.01 and dx < 0.01)
    assert study.heldout_name("can", can) == "heldout.csv"
    assert study.heldout_name("can", replace(can, reach_top=0.01)) == "heldout_reachtop0.01.csv"
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--reach-top", "0.01"])) == {"reach_top": 0.01}
    for bad in (0.0, -0.01, 0.05):
        with pytest.raises(ConfigurationError, match="z top must lie in"):
            replace(can, reach_top=bad)
    assert all(phases_for(t)[0] == ReachPhase(fail_plane=True) for t in ("lift", "stack", "nut"))  # their defaults unchanged
    assert box == ReachPhase(fail_moved=0.01) and tall == ReachPhase(ReachDiscretizer(edges_z=reach_edges_z(0.02)),
                                                                     fail_moved=0.01)  # Can's reach_moved


def test_training_outcomes_split_explore_from_exploit_episodes_and_name_the_phase_each_failed_in(tmp_path, capsys):
    """``diagnose.training_outcomes`` (``robosuite_diagnose.py outcomes``): each training episode
    begun at or after ``after`` steps counted once, as explore or exploit by ``study.is_exploit``
    (the rule ``run`` trains by), as a success or a failure of the phase it ended in."""

    from robosuite_bridge.diagnose import training_outcomes
    from robosuite_bridge.study import is_exploit

    phases = phases_for("stack")  # reach, lift, place
    # episode k: its phases, its last step's success (k odd: exploit with exploit_every 2)
    eps = [([0, 0, 0], False), ([0, 0, 1, 2], True), ([0, 1, 1], False), ([0, 1, 2, 2], False)]
    ph = np.concatenate([p for p, _ in eps])
    ep = np.concatenate([np.full(len(p), k) for k, (p, _) in enumerate(eps)])
    won = np.concatenate([np.r_[np.zeros(len(p) - 1, bool), ok] for p, ok in eps])
    F = np.zeros((len(ph), N_TASK_FEAT))
    d = TaskSamples(F, F.copy(), ph.astype(np.int8), np.zeros(len(ph), np.int16), won, ep.astype(np.int64))
    z = {"reach": 0, "lift": 0, "place": 0}
    assert training_outcomes(d, phases) == {"explore": {"episodes": 2, "success": 0, **z, "reach": 1, "lift": 1},
                                            "exploit": {"episodes": 2, "success": 1, **z, "place": 1}}
    # episodes begin after 0, 3, 7 and 10 steps
    assert training_outcomes(d, phases, after=3)["explore"] == {"episodes": 1, "success": 0, **z, "lift": 1}
    assert training_outcomes(d, phases, after=8) == {"explore": {"episodes": 0, "success": 0, **z},
                                                     "exploit": {"episodes": 1, "success": 0, **z, "place": 1}}
    assert training_outcomes(d, phases, exploit_every=3)["exploit"] == {"episodes": 1, "success": 0, **z, "lift": 1}
    assert training_outcomes(d, phases, exploit_every=0)["exploit"]["episodes"] == 0
    assert is_exploit(np.arange(4)).tolist() == [False, True, False, True] and not is_exploit(5, 0)
    empty = TaskSamples.empty()
    assert training_outcomes(empty, phases) == {k: {"episodes": 0, "success": 0, **z} for k in ("explore", "exploit")}
    with pytest.raises(ConfigurationError, match="episode order"):
        training_outcomes(TaskSamples(F, F, d.phase, d.action, d.success, d.episode[::-1].copy()), phases)
    out = _diagnose_run(tmp_path, "stack", d, capsys, "outcomes", "--after", "3")
    assert out[-1] == ("stack/compositional seeds 0-0, episodes begun at or after 3 steps: explore 0 / 1 succeeded "
                       "(0.000), failed in reach 0, lift 1, place 0; exploit 1 / 2 succeeded (0.500), failed in "
                       "reach 0, lift 0, place 1")


def _diagnose_run(tmp_path, task, data, capsys, what, *args):
    """``robosuite_diagnose.py WHAT`` on ``data`` saved as compositional seed 0 of ``task``: its output lines."""
    import runpy
    from pathlib import Path

    run = tmp_path / task / "compositional" / "seed_0"
    run.mkdir(parents=True)
    data.save(run / "samples.npz")
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    assert main([what, "--out", str(tmp_path), "--task", task, "--seeds", "1", *args]) == 0
    return capsys.readouterr().out.splitlines()


def test_transport_horizon_is_an_option_of_can_that_sets_its_transport_phase_only():
    """``TaskSpec.transport_horizon``: Can's transport phase gets that horizon (Can's default 45 since
    round 34; the runs before it 30), every other phase and field stays; the held-out file names a
    horizon other than the default; a task without transport, or no step count, is refused."""
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    short, default = phases_for(replace(can, transport_horizon=30)), phases_for(can)
    assert can.transport_horizon == 45 and default[2].horizon == 45 and default[2] == TransportDiscretizer(horizon=45)
    assert short[2] == TransportDiscretizer() and short[2].horizon == 30
    assert replace(short[2], horizon=45) == default[2] and short[:2] + short[3:] == default[:2] + default[3:]
    assert heldout_name("can", replace(can, transport_horizon=30)) == "heldout_th30.csv"
    assert heldout_name("can", can) == "heldout.csv"
    for bad in (0, 2.5, True):
        with pytest.raises(ConfigurationError, match="transport_horizon"):
            replace(can, transport_horizon=bad)
    with pytest.raises(ConfigurationError, match="transport_horizon"):
        replace(TASKS["stack"], transport_horizon=45)


def test_lift_fingers_add_the_width_rate_as_the_lifts_last_axis_and_old_samples_are_refused():
    """``TaskSpec.lift_fingers``: the lift's cells get a last axis, the fingers' width rate
    (feature column ``W_RATE``), refining the default cells; every other phase stays; the
    held-out file names it; bad edges, and rows without the column (NaN), are clear errors."""
    from robosuite_bridge.discretize import W_RATE, LiftDiscretizer
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    spec = replace(can, lift_fingers=(-0.01, 0.01))
    fing, default = phases_for(spec), phases_for(can)
    L, L0 = fing[1], default[1]
    assert L.d.grid.names[-1] == "finger rate" and L.n_cells == 3 * L0.n_cells
    assert fing[:1] + fing[2:] == default[:1] + default[2:] and replace(L.d, finger_rate_edges=()) == L0.d
    rng = np.random.default_rng(0)
    F = np.array([fv([0, 0, TABLE + z], [0, 0, TABLE + 0.06], w, c, rate=r)
                  for z, w, c, r in zip(rng.uniform(0.05, 0.2, 300), rng.uniform(0, 0.08, 300),
                                        rng.choice(np.linspace(-1, 1, 11), 300), rng.uniform(-0.06, 0.06, 300))])
    c, c0 = L.cells(F), L0.cells(F)
    np.testing.assert_array_equal(c // 3, c0)  # the last axis refines the default cells
    np.testing.assert_array_equal(c % 3, np.searchsorted([-0.01, 0.01], F[:, W_RATE], "right"))
    assert heldout_name("can", spec) == "heldout_fingers-0.01-0.01.csv"
    with pytest.raises(ConfigurationError, match="finger_rate_edges"):
        LiftDiscretizer(finger_rate_edges=(0.01, -0.01))
    with pytest.raises(ConfigurationError, match="finger_rate_edges"):
        replace(can, lift_fingers=(0.01, 0.01))
    old = F.copy()
    old[7, W_RATE] = np.nan
    with pytest.raises(ConfigurationError, match="row 7 of 300"):
        L.cells(old)
    with pytest.raises(ConfigurationError, match="have 15 columns"):
        L.cells(F[:, :W_RATE])
    L0.cells(old)  # without the axis the column is never read


def test_lift_offset_adds_the_hand_object_xy_distance_as_the_lifts_last_axis():
    """``TaskSpec.lift_offset``: the lift's cells get a last axis, the hand-object xy distance,
    refining the default cells; every reached state (|dx|, |dy| < 1 cm) is in its first bin and
    the interface cell is the lift's; every other phase stays; the held-out file and the
    option name it; bad edges are clear errors."""
    import argparse

    from robosuite_bridge import study
    from robosuite_bridge.discretize import LiftDiscretizer

    can = TASKS["can"]
    spec = replace(can, lift_offset=(0.015,))
    off, default = phases_for(spec), phases_for(can)
    L, L0 = off[1], default[1]
    assert L.d.grid.names[-1] == "xy offset" and L.n_cells == 2 * L0.n_cells
    assert off[:1] + off[2:] == default[:1] + default[2:] and replace(L.d, xy_offset_edges=()) == L0.d
    rng = np.random.default_rng(0)
    xy = rng.uniform(-0.03, 0.03, (300, 2))
    F = np.array([fv([0.1 + dx, 0.2 + dy, TABLE + z], [0.1, 0.2, TABLE + 0.06], w, c)
                  for (dx, dy), z, w, c in zip(xy, rng.uniform(0.05, 0.2, 300), rng.uniform(0, 0.08, 300),
                                               rng.choice(np.linspace(-1, 1, 11), 300))])
    c, c0 = L.cells(F), L0.cells(F)
    np.testing.assert_array_equal(c // 2, c0)  # the last axis refines the default cells
    np.testing.assert_array_equal(c % 2, np.hypot(xy[:, 0], xy[:, 1]) >= 0.015)
    reached = np.abs(xy).max(axis=1) < 0.01
    assert reached.sum() > 20 and np.all(c[reached] % 2 == 0)
    assert L.d.interface_cell() // 2 == L0.d.interface_cell() and L.d.interface_cell() % 2 == 0
    assert study.heldout_name("can", spec) == "heldout_offset0.015.csv"
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--lift-offset", "0.015"])) == {"lift_offset": (0.015,)}
    for bad in ((0.02, 0.01), (0.0,), (-0.01,)):
        with pytest.raises(ConfigurationError, match="xy_offset_edges"):
            LiftDiscretizer(xy_offset_edges=bad)
    with pytest.raises(ConfigurationError, match="xy_offset_edges"):
        replace(can, lift_offset=(0.01, 0.01))


@pytest.mark.parametrize("cols", [15, 16])
def test_samples_saved_before_the_width_rate_or_yaw_column_load_with_them_nan(tmp_path, cols):
    """``TaskSamples.load``: a file of 15 feature columns (every run before round 34) or 16 (before
    round 54) loads with the columns it lacks (``W_RATE``, ``YAW_ERR``) NaN and every other array
    unchanged; a file of ``N_TASK_FEAT`` columns is read as saved."""
    from robosuite_bridge.discretize import W_RATE, YAW_ERR

    assert (W_RATE, YAW_ERR, N_TASK_FEAT) == (15, 16, 17)
    rng = np.random.default_rng(1)
    new = TaskSamples(rng.normal(size=(5, N_TASK_FEAT)), rng.normal(size=(5, N_TASK_FEAT)), np.arange(5, dtype=np.int8),
                      np.arange(5, dtype=np.int16), np.array([0, 1, 0, 0, 1], bool), np.zeros(5, np.int64))
    np.savez(tmp_path / "old.npz", **{k: getattr(new, k)[:, :cols] if k in ("F", "F2") else getattr(new, k)
                                      for k in TaskSamples.KEYS})
    new.save(tmp_path / "new.npz")
    old, back = TaskSamples.load(tmp_path / "old.npz"), TaskSamples.load(tmp_path / "new.npz")
    for k in TaskSamples.KEYS:
        np.testing.assert_array_equal(getattr(back, k), getattr(new, k))
    assert old.F.shape == old.F2.shape == (5, N_TASK_FEAT)
    assert np.isnan(old.F[:, cols:]).all() and np.isnan(old.F2[:, cols:]).all()
    np.testing.assert_array_equal(old.F[:, :cols], new.F[:, :cols])
    for k in ("phase", "action", "success", "episode"):
        np.testing.assert_array_equal(getattr(old, k), getattr(new, k))
    assert len(TaskSamples.concat([old, back])) == 10


def test_motion_dependence_finds_a_next_cell_that_depends_on_the_fingers_last_motion_and_no_other(tmp_path, capsys):
    """``diagnose.finger_motion`` / ``motion_dependence`` / ``motion_rises`` on two-step lift
    episodes whose second step starts in one cell: the object rises iff the fingers were still
    over the first step (the G statistic beyond every permutation, ~log 2 nats of excess on the
    height), or at random (within the null); the first step of each episode has no motion."""
    from robosuite_bridge.diagnose import finger_motion, motion_dependence, motion_rises

    L = phases_for("can")[1]
    up = [L.action_name(a) for a in range(L.n_actions)].index("up1/close")
    rng = np.random.default_rng(3)

    def episodes(depends):
        F, F2 = [], []
        for e in range(400):
            still = e % 2 == 0
            rises = still if depends else bool(rng.random() < 0.5)
            f0 = fv([0, 0, TABLE + 0.05], [0, 0, TABLE + 0.05], 0.03 if still else 0.045, 1.0)
            f1 = fv([0, 0, TABLE + 0.05], [0, 0, TABLE + 0.05], 0.03, 1.0)
            z2 = TABLE + (0.07 if rises else 0.05)
            F += [f0, f1]
            F2 += [f1, fv([0, 0, z2], [0, 0, z2], 0.03, 1.0)]
        n = len(F)
        return TaskSamples(np.array(F), np.array(F2), np.ones(n, np.int8), np.full(n, up, np.int16), np.zeros(n, bool),
                           np.repeat(np.arange(n // 2), 2))

    dep, indep = episodes(True), episodes(False)
    t, m = finger_motion(dep, 1)
    np.testing.assert_array_equal(t, np.arange(1, 800, 2))
    np.testing.assert_array_equal(m, np.tile([1, 0], 200))  # still, closing
    got = {r["target"]: r for r in motion_dependence([dep], 1, L, perms=10)}
    assert got["zo"]["G"] > got["zo"]["null_max"] and got["zo"]["excess"] == pytest.approx(np.log(2), abs=0.02)
    assert got["cell"]["G"] > got["cell"]["null_max"] and got["w"]["G"] == 0
    null = {r["target"]: r for r in motion_dependence([indep], 1, L, perms=10)}
    assert abs(null["zo"]["excess"]) < 0.01
    rises = motion_rises([dep], 1, L)
    assert [(r["action"], r["n"], r["rise"][:2]) for r in rises] == [("up1/close", [200, 200, 0], [0.0, 1.0])]
    out = _diagnose_run(tmp_path, "can", dep, capsys, "motion", "--perms", "5")
    assert len(out) == 1 + len(L.grid.names) + 1 and out[0].startswith("can/compositional seeds 0-0, 400 lift samples, next cell")
    assert out[-1] == "  up1/close from object-height bin 4, closed: closing n 200 rose 0.00, still n 200 rose 1.00, opening n 0 rose nan"


def test_reuse_needs_lift_samples_that_reach_the_tasks_raised(stack_data):
    """Can reuse: the frozen lift is built from Lift's samples alone, so they must reach Can's
    ``raised`` (0.20 above the table column); Lift's own end at 0.04.  ``--raise-height``
    (``TaskSpec.raise_height``) makes a Lift run lift as high, and names itself in held-out files."""
    from robosuite_bridge import study

    low = stack_data
    assert low.phase.tolist().count(1) > 0 and np.any(phases_for("stack")[1].goal(low.F2[low.phase == 1]))
    src, frozen = study.sources_for("reuse", "stack", low)  # Stack's raised is Lift's
    assert frozen == (0, 1) and src == {0: low, 1: low}
    with pytest.raises(ConfigurationError, match=r"reuse on can: none of the \d+ Lift lift samples .* "
                                                 r"--raise-height 0\.2"):
        study.sources_for("reuse", "can", low)
    F2 = low.F2.copy()
    last = np.flatnonzero(low.phase == 1)[-1]
    F2[last, 5] = F2[last, 8] + 0.21  # one lift sample ends above Can's raised
    high = replace(low, F2=F2)
    src, frozen = study.sources_for("reuse", "can", high)
    assert frozen == (0, 1) and src[0] is src[1]
    # re-based to the can at rest (0.06 above its floor, the cube 0.03): only the table column moves
    np.testing.assert_array_equal(src[1].F[:, 8], high.F[:, 8] - 0.03)
    np.testing.assert_array_equal(np.delete(src[1].F2, 8, axis=1), np.delete(high.F2, 8, axis=1))
    rebased = phases_for("can")[1].cells(src[1].F[high.phase == 1])
    assert not np.array_equal(rebased, phases_for("can")[1].cells(high.F[high.phase == 1]))
    F2[last, 5] = F2[last, 8] + 0.18  # 0.21 above the re-based column: raised, refused without it
    assert study.sources_for("reuse", "can", replace(low, F2=F2))[1] == (0, 1)
    F2[last, 5] = F2[last, 8] + 0.16
    with pytest.raises(ConfigurationError, match="highest rise 0.190 m"):
        study.sources_for("reuse", "can", replace(low, F2=F2))
    ap = __import__("argparse").ArgumentParser()
    study.add_phase_options(ap)
    over = study.phase_overrides(ap.parse_args(["--raise-height", "0.2"]))
    assert over == {"raise_height": 0.2}
    hi = replace(TASKS["lift"], **over)
    lift_phase = phases_for(hi)[1]
    assert lift_phase.d.raise_height == 0.2 and lift_phase.horizon == 40 and phases_for("lift")[1].horizon == 25
    assert study.heldout_name("lift", hi) == "heldout_raise0.2.csv"
    for bad in (0.0, -0.1, 0.5, True):
        with pytest.raises(ConfigurationError, match="raise_height"):
            replace(TASKS["lift"], raise_height=bad)


def test_object_pushed_counts_the_reach_phases_that_moved_the_object_from_its_start(tmp_path, capsys):
    """``diagnose.object_pushed`` (``robosuite_diagnose.py pushed``, the authors' Can reach failure):
    an episode counts once, at its first reach sample that leaves the object more than ``dist`` from
    where the episode began; later phases and other episodes' starts do not count."""
    import runpy
    from pathlib import Path

    from robosuite_bridge.diagnose import object_pushed
    from robosuite_bridge.tasks import OBJ

    # episode 0: reach pushes 6 mm a step (out of 1 cm after its 2nd step); 1: reach still, lift moves it;
    # 2: starts 5 cm from episode 1's object and stays (its own start counts); 3: no reach sample (lift: all but 2)
    eps = [(np.array([0, 0, 0, 1]), 0.006, 0.0), (np.array([0, 0, 1, 1]), 0.0, 0.05),
           (np.array([0, 0]), 0.0, 0.0), (np.array([1, 1]), 0.02, 0.02)]
    F, F2, ph, ep = [], [], [], []
    for k, (p, reach_push, lift_push) in enumerate(eps):
        o = np.array([0.05 * k, 0.0, 0.82])
        for q in p:
            f = np.zeros(N_TASK_FEAT)
            f[OBJ] = o
            f[0:3] = o + [0.03, 0.0, 0.01]
            o = o + [reach_push if q == 0 else lift_push, 0.0, 0.0]
            f2 = f.copy()
            f2[OBJ] = o
            F.append(f), F2.append(f2), ph.append(q), ep.append(k)
    n = len(ph)
    d = TaskSamples(np.array(F), np.array(F2), np.array(ph, np.int8), np.zeros(n, np.int16), np.zeros(n, bool),
                    np.array(ep, np.int64))
    r = object_pushed(d, 0, 0.01)
    assert (r["phases"], r["pushed"], r["rows"].tolist()) == (3, 1, [1])
    assert object_pushed(d, 0, 0.02)["pushed"] == 0 and object_pushed(d, 1, 0.01)["pushed"] == 3
    with pytest.raises(ConfigurationError, match="episode order"):
        object_pushed(TaskSamples(d.F, d.F2, d.phase, d.action, d.success, d.episode[::-1].copy()))
    run = tmp_path / "can" / "compositional" / "seed_0"
    run.mkdir(parents=True)
    d.save(run / "samples.npz")
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    assert main(["pushed", "--out", str(tmp_path), "--task", "can", "--seeds", "1"]) == 0
    out = capsys.readouterr().out
    assert "seed 0: 1 of 3 reach phases moved the object more than 0.01 m" in out
    assert "xy distance from the object's axis (quartiles, mm) 30, 30, 30" in out


def test_phase_steps_split_the_recorded_episodes_by_outcome_and_phase(tmp_path, capsys):
    """``study.phase_steps`` (``robosuite_diagnose.py steps``): per task, method and outcome, the
    median and max steps in each phase and in all; rows without ``episode_steps`` are left out, and a
    split that is not the task's phases, or not one per episode, is an error naming the row."""
    import runpy
    from pathlib import Path

    from robosuite_bridge import study

    def csv_of(path, rows):
        path.parent.mkdir(parents=True, exist_ok=True)
        study._write(path, [{"task": "stack", "method": "compositional", "seed": s, "train_steps": 9000,
                             "eval_episodes": len(o.split()), "outcomes": "", "placements": f"{s},0",
                             "episode_outcomes": o, "episode_steps": e} for s, o, e in rows])
        return str(path)

    a = csv_of(tmp_path / "a/heldout.csv", [(1, "success success place_limit", "10+5+20 20+5+30 15+5+55"),
                                            (2, "success", ""), (3, "success", "40+5+25")])
    got = study.phase_steps([a])
    assert got == [{"task": "stack", "method": "compositional", "outcome": "place_limit", "n": 1,
                    "median": (15.0, 5.0, 55.0), "max": (15, 5, 55), "total": (75.0, 75)},
                   {"task": "stack", "method": "compositional", "outcome": "success", "n": 3,
                    "median": (20.0, 5.0, 25.0), "max": (40, 5, 30), "total": (55.0, 70)}]
    with pytest.raises(ConfigurationError, match="not split by stack's 3 phases"):
        study.phase_steps([csv_of(tmp_path / "b/heldout.csv", [(1, "success", "10+5")])])
    with pytest.raises(ConfigurationError, match="2 episode steps for its 1 episode outcomes"):
        study.phase_steps([csv_of(tmp_path / "c/heldout.csv", [(1, "success", "10+5+1 3+3+3")])])
    main = runpy.run_path(str(Path(__file__).parents[1] / "benchmarks" / "robosuite_diagnose.py"))["main"]
    assert main(["steps", "--csv", a]) == 0
    assert ("stack/compositional success: n=3 median reach 20 + lift 5 + place 25 (total 55), max 40 + 5 + 30 "
            "(total 70)") in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main(["steps", "--csv", str(tmp_path / "none*.csv")])


def test_heldout_names_write_each_setting_once_in_the_files_order():
    from robosuite_bridge import study

    assert [study.suffix_value(v) for v in (True, False, None, 0.01, 45, ("reach", "place"), (("place", 0.1), ("lift", 2.0)), ())] == \
        ["on", "off", "off", "0.01", "45", "reach-place", "place0.1-lift2", "none"]
    for f, _ in study.HELDOUT_SUFFIXES:  # a renamed TaskSpec field fails here, not in a file name
        assert hasattr(TASKS["can"], f), f
    can = replace(TASKS["can"], reach_moved=0.0, eval_stay_phases=(), transport_horizon=30, place_y=(-0.2, -0.1),
                  eval_pessimism_by=(("place", 0.1),), retry=True)
    assert study.heldout_name("can", can, placements=(3, 1000000), upto=25000) == \
        "heldout_stayall_moved0_py-0.2--0.1_pbyplace0.1_th30_retryon_at3-1000000_upto25000.csv"


def test_place_grip_steps_the_closing_command_toward_the_carry_grip():
    import argparse

    from robosuite_bridge import study
    from robosuite_bridge.discretize import CMD

    off = replace(TASKS["can"], place_grip=None)  # every Can run before round 51 (round 50's trained draws excepted)
    place = phases_for(TASKS["can"])[-1]  # Can's default since round 51
    assert place.grip == 0.2 and phases_for(off)[-1].grip is None
    assert TASKS["can"].place_grip == 0.2 and all(TASKS[t].place_grip is None for t in ("lift", "stack", "nut"))
    F = np.zeros(16)
    move = int(np.flatnonzero(~place.still)[0])
    opened = int(np.flatnonzero(place.still)[0])
    for cmd, g in ((1.0, -1.0), (0.8, -1.0), (0.2 + 1e-9, 0.0), (0.19999999, 0.0), (0.0, 1.0), (-0.4, 1.0)):
        F[CMD] = cmd
        out = place.command(move, F, {})
        assert out[3] == g and np.array_equal(out[:3], place.moves[move][:3])
        assert place.command(opened, F, {})[3] == -1.0  # open still opens
    F[CMD] = 1.0
    assert phases_for(off)[-1].command(move, F, {})[3] == 1.0  # off: +1, as before
    for bad in (True, 1.5, -0.1):
        with pytest.raises(ConfigurationError, match="place_grip"):
            replace(TASKS["can"], place_grip=bad)
    with pytest.raises(ConfigurationError, match="place_grip"):
        replace(TASKS["lift"], place_grip=0.2)
    assert phases_for(replace(TASKS["nut"], place_grip=0.2))[-1].grip == 0.2
    ap = argparse.ArgumentParser()
    study.add_phase_options(ap)
    assert study.phase_overrides(ap.parse_args(["--place-grip", "0.2"])) == {"place_grip": 0.2}
    assert study.phase_overrides(ap.parse_args(["--place-grip", "none"])) == {"place_grip": None}
    with pytest.raises(ConfigurationError, match="--place-grip takes"):
        study.grip_command("tight")
    assert study.heldout_name("can", TASKS["can"]) == "heldout.csv"
    assert study.heldout_name("can", off) == "heldout_pgripoff.csv"  # an earlier Can run's, repeated
    assert study.heldout_name("nut", replace(TASKS["nut"], place_grip=0.2)) == "heldout_pgrip0.2.csv"
    assert study.baseline_spec("can", TASKS["can"]).place_grip is None  # the task's default: off for the baseline
    with pytest.raises(ConfigurationError, match="place-grip"):
        study.baseline_spec("can", replace(TASKS["can"], place_grip=0.5))


# ------------------------------------------------ reach in the handle's frame (round 53)
def _nut_at(yaw, offset, hand_z=0.03, speed=(0.0, 0.0, 0.0), yaw_err=0.0):
    """A Nut feature row: the handle at (0.1, 0.05), its axis at ``yaw`` (the goal feature the peg shifted
    by 6 cm along it), the hand at the frame offset ``offset`` (x along the axis) turned into the world,
    its yaw error to the handle ``yaw_err``."""
    from robosuite_bridge.tasks import NUT_PEG_XY

    u = np.array([np.cos(yaw), np.sin(yaw)])
    handle = np.array([0.1, 0.05, TABLE + 0.03])
    world = offset[0] * u + offset[1] * np.array([-u[1], u[0]])
    F = fv(handle + np.r_[world, hand_z], handle, goal=np.r_[np.asarray(NUT_PEG_XY) + 0.06 * u, TABLE + 0.17], yaw=yaw_err)
    F[9:12] = speed
    return F


def test_reach_in_the_handle_s_frame_is_the_world_s_turned_by_the_handle_s_yaw():
    """``TaskSpec.reach_frame`` ``handle``: a scene turned about the handle (the hand, and the handle's axis
    with it) has the cells, goal, reward and, turned, the moves of the scene with the axis along +x; there
    the handle's frame is the world's, so they are the default reach's."""
    nut = TASKS["nut"]
    for base in (nut, replace(nut, diagonal=("reach", "place"), reach_moved=0.01), replace(nut, reach_rest=0.02)):
        r, r0 = phases_for(replace(base, reach_frame="handle"))[0], phases_for(base)[0]
        assert r.frame_origin is not None and r0.frame_origin is None and r.n_cells == r0.n_cells
        rng = np.random.default_rng(0)
        for _ in range(200):
            yaw = rng.uniform(-np.pi, np.pi)
            off, off2 = rng.uniform(-0.12, 0.12, 2), rng.uniform(-0.03, 0.03, 2)
            hz, hz2 = rng.uniform(-0.03, 0.2, 2)
            v = rng.uniform(-0.05, 0.05, 3)
            F, F2 = _nut_at(yaw, off, hz, v), _nut_at(yaw, off2, hz2)
            G, G2 = _nut_at(0.0, off, hz, v), _nut_at(0.0, off2, hz2)
            assert r.cells(F)[0] == r.cells(G)[0] == r0.cells(G)[0]
            assert r.goal(F2)[0] == r.goal(G2)[0] == r0.goal(G2)[0]
            assert r.reward(F, F2, None)[0] == pytest.approx(r0.reward(G, G2, None)[0], abs=1e-12)
            a = int(rng.integers(r.n_actions))
            cmd, cmd0 = r.command(a, F, None), r0.command(a, G, None)
            c, s = np.cos(yaw), np.sin(yaw)
            np.testing.assert_allclose(cmd[:2], [c * cmd0[0] - s * cmd0[1], s * cmd0[0] + c * cmd0[1]], atol=1e-12)
            np.testing.assert_array_equal(cmd[2:], cmd0[2:])
            np.testing.assert_array_equal(r.command(a, G, None), cmd0)
    # the goal box is the frame's: a hand at the frame's corner (9, 9) mm is reached, 12.7 mm off in world y
    r, r0 = phases_for(replace(nut, reach_frame="handle"))[0], phases_for(nut)[0]
    corner, far = _nut_at(np.pi / 4, (0.009, 0.009), 0.0), _nut_at(np.pi / 4, (0.05, 0.0), 0.0)
    assert r.goal(corner)[0] and not r0.goal(corner)[0]
    assert r.reward(far, corner, None)[0] == pytest.approx(r0.reward(far, corner, None)[0] + r.task_reward, abs=1e-12)
    # the ring's side: a hand 4 cm behind the handle (towards the nut's centre) is x < 0 at every yaw
    behind = {int(r.cells(_nut_at(y, (-0.04, 0.0)))[0]) for y in np.linspace(-3, 3, 13)}
    world = {int(phases_for(nut)[0].cells(_nut_at(y, (-0.04, 0.0)))[0]) for y in np.linspace(-3, 3, 13)}
    assert len(behind) == 1 and len(world) > 4


def test_reach_frame_is_nut_s_option_read_from_its_goal_and_refused_elsewhere():
    """``reach_frame``: world or handle, handle for Nut only; a nut on its edge (the axis under 1 cm) is
    seen in the world's frame; a goal feature not a number is refused naming the row; the held-out file and
    the baseline know the option."""
    from robosuite_bridge.study import ZIGZAG_ONLY, baseline_spec, heldout_name
    from robosuite_bridge.tasks import NUT_PEG_XY, handle_axis

    nut = TASKS["nut"]
    handle = replace(nut, reach_frame="handle")
    for task in ("lift", "stack", "can"):
        with pytest.raises(ConfigurationError, match="reach_frame"):
            replace(TASKS[task], reach_frame="handle")
    with pytest.raises(ConfigurationError, match="reach_frame"):
        replace(nut, reach_frame="body")
    F = np.vstack([_nut_at(0.3, (0.02, 0.0)), _nut_at(0.3, (0.02, 0.0))])
    np.testing.assert_allclose(handle_axis(F, NUT_PEG_XY), [[np.cos(0.3), np.sin(0.3)]] * 2)
    F[1, 12:14] = np.asarray(NUT_PEG_XY) + [0.0, 0.009]  # a nut on its edge: no yaw, the world's frame
    np.testing.assert_allclose(handle_axis(F, NUT_PEG_XY), [[np.cos(0.3), np.sin(0.3)], [1.0, 0.0]])
    assert phases_for(handle)[0].cells(F)[1] == phases_for(nut)[0].cells(F)[1] != phases_for(handle)[0].cells(F)[0]
    F[1, 12] = np.nan
    with pytest.raises(ConfigurationError, match="row 1"):
        handle_axis(F, NUT_PEG_XY)
    assert heldout_name("nut", handle) == "heldout_framehandle.csv" and ZIGZAG_ONLY["reach_frame"] == "world"
    with pytest.raises(ConfigurationError, match="reach-frame"):
        baseline_spec("nut", handle)


def test_push_sides_reads_where_nut_s_pushes_begin_in_the_handle_s_frame():
    """``diagnose.push_sides`` (round 53): each pushed episode's first push step gives the hand's frame x;
    the low, near reach steps before any push are split by side of the handle, with the fraction that began a
    push.  Episode 0 (axis yaw 2.0): the hand 4 cm behind the handle, still, then a 2 cm push; 1 (yaw -1.0):
    the hand 3 cm past the handle, no push; 2: the hand 10 cm up, a push that no side counts."""
    from robosuite_bridge.diagnose import push_sides

    F, F2, ep = [], [], []
    for k, (yaw, x, hz, pushes) in enumerate([(2.0, -0.04, 0.01, (0.0, 0.02)), (-1.0, 0.03, 0.0, (0.0, 0.0)),
                                                (0.5, 0.0, 0.10, (0.02,))]):
        moved = 0.0
        for p in pushes:
            f = _nut_at(yaw, (x, 0.0), hz)
            f[3] += moved
            f[0] += moved
            f2 = f.copy()
            moved += p
            f2[3] += p
            F.append(f), F2.append(f2), ep.append(k)
    n = len(ep)
    d = TaskSamples(np.array(F), np.array(F2), np.zeros(n, np.int8), np.zeros(n, np.int16), np.zeros(n, bool),
                    np.array(ep, np.int64))
    r = push_sides(d)
    np.testing.assert_allclose(r["x"], [-0.04, 0.0], atol=1e-9)
    assert r["sides"]["ring"] == {"n": 2, "pushes": 0.5}
    assert r["sides"]["far"] == {"n": 2, "pushes": 0.0} and r["sides"]["handle"]["n"] == 0


def test_lift_cmd_edges_split_the_lift_s_cells_where_the_fingers_part():
    """``TaskSpec.lift_cmd`` (round 53): the lift's gripper-command edges; with 0 among them a held can at
    command 0.2 and at -0.2 (the fingers parting) lie in two cells, which the default's bin [-0.25, 0.25)
    merges; Can's in-place close needs its edge among them; the held-out file names the option."""
    from robosuite_bridge.study import heldout_name

    can = TASKS["can"]
    zero = replace(can, lift_cmd=(-0.75, -0.25, 0.0, 0.25, 0.75))
    lift, lift0 = phases_for(zero)[1], phases_for(can)[1]
    assert lift.d.edges_cmd == zero.lift_cmd and lift0.d.edges_cmd == (-0.75, -0.25, 0.25, 0.75)
    assert lift.n_cells == lift0.n_cells * 6 // 5
    held = [fv([0, 0, TABLE + 0.1], [0, 0, TABLE + 0.09], 0.051, c) for c in (0.2, -0.2)]
    assert lift.cells(held[0])[0] != lift.cells(held[1])[0] and lift0.cells(held[0])[0] == lift0.cells(held[1])[0]
    assert heldout_name("can", zero) == "heldout_liftcmd-0.75--0.25-0-0.25-0.75.csv"
    with pytest.raises(ConfigurationError, match="close_in_place"):
        replace(can, lift_cmd=(-0.5, 0.0, 0.5))
    for bad in ((0.5, 0.0), (-1.0, 0.0), (0.0, 0.0)):
        with pytest.raises(ConfigurationError, match="lift_cmd"):
            replace(can, lift_cmd=bad)


def test_reach_yaw_splits_reach_s_cells_by_the_yaw_error_s_sign_and_reaches_at_any_yaw():
    """``TaskSpec.reach_yaw`` (round 54): reach's cells are the default's times three bins of the hand's yaw
    error (below -E, within, from +E), the fail cell after them; the goal box is one cell at every yaw, and
    the reward is the default's; the exploration prior keeps each cell's yaw bin outside the goal."""
    from robosuite_bridge.loop import reach_prior

    nut = replace(TASKS["nut"], reach_moved=0.01)
    r, r0 = phases_for(replace(nut, reach_yaw=0.3))[0], phases_for(nut)[0]
    assert r.d.yaw_edges == (-0.3, 0.3) and r.d.grid.names[-1] == "yaw"
    assert r.n_cells == 3 * r0.d.n_cells + 1 and r.fail_cell == 3 * r0.d.n_cells
    errs = [-1.2, -0.31, -0.3, -0.1, 0.0, 0.29, 0.3, 1.5]
    F = np.vstack([_nut_at(0.4, (0.04, -0.02), 0.05, yaw_err=e) for e in errs])
    box = r0.cells(F)
    assert len(set(box.tolist())) == 1
    np.testing.assert_array_equal(r.d.grid.unravel(r.cells(F))[:, :3], r0.d.grid.unravel(box))
    np.testing.assert_array_equal(r.d.grid.unravel(r.cells(F))[:, 3], [0, 0, 1, 1, 1, 1, 2, 2])
    G = np.vstack([_nut_at(0.4, (0.003, -0.002), 0.0, yaw_err=e) for e in errs])  # in the goal box
    assert r.goal(G).all() and set(r.cells(G).tolist()) == {r.d.goal_cell} and r0.goal(G).all()
    np.testing.assert_allclose(r.reward(F, G, None), r0.reward(F, G, None), atol=1e-12)
    kind, c2, _ = reach_prior(r.d)
    assert kind == "nominal" and c2.shape == (r.d.n_cells, r.n_actions)
    own = r.d.grid.unravel(np.arange(r.d.n_cells))[:, 3]
    nxt = r.d.grid.unravel(c2.ravel())[:, 3].reshape(c2.shape)
    off = c2 != r.d.goal_cell
    assert (~off).any() and (nxt == own[:, None])[off].all()


def test_reach_yaw_is_nut_s_option_read_from_the_yaw_column_and_refused_elsewhere():
    """``reach_yaw``: an edge in [0, pi/2) for a task that servoes the yaw (Nut); a row without the yaw
    error (NaN: a task without the servo, or samples saved before round 54 padded) is refused naming the
    row; the held-out file and the baseline know the option."""
    from robosuite_bridge.discretize import YAW_ERR
    from robosuite_bridge.study import ZIGZAG_ONLY, baseline_spec, heldout_name

    nut = TASKS["nut"]
    for task in ("lift", "stack", "can"):
        with pytest.raises(ConfigurationError, match="reach_yaw"):
            replace(TASKS[task], reach_yaw=0.3)
    for bad in (-0.1, np.pi / 2, True):
        with pytest.raises(ConfigurationError, match="reach_yaw"):
            replace(nut, reach_yaw=bad)
    r = phases_for(replace(nut, reach_yaw=0.3))[0]
    F = np.vstack([_nut_at(0.4, (0.04, 0.0), yaw_err=e) for e in (0.5, np.nan, 0.1)])
    assert YAW_ERR == F.shape[1] - 1 == N_TASK_FEAT - 1
    with pytest.raises(ConfigurationError, match=r"--reach-yaw.*row 1 of 3"):
        r.cells(F)
    with pytest.raises(ConfigurationError, match="16 columns"):
        r.cells(F[:, :YAW_ERR])
    assert len(set(phases_for(nut)[0].cells(F).tolist())) == 1  # the default reads no yaw
    assert heldout_name("nut", replace(nut, reach_yaw=0.3)) == "heldout_yaw0.3.csv" and ZIGZAG_ONLY["reach_yaw"] == 0.0
    with pytest.raises(ConfigurationError, match="reach-yaw"):
        baseline_spec("nut", replace(nut, reach_yaw=0.3))


def test_reset_yaw_table_bins_the_final_episodes_by_the_yaw_error_s_size_at_their_reset():
    """``diagnose.reset_yaw_table`` (round 54): every run's episode counted once in the bin of its placement's
    |yaw error| (an edge in the bin above it; a negative error by its size), with its success or failure; a
    placement whose error is not a number is refused naming it."""
    from robosuite_bridge.diagnose import reset_yaw_table

    yaw = {(7, 1): 0.1, (7, 2): -0.3, (7, 3): 1.4, (5, 9): -1.5}
    placed = {("nut", "compositional", 1): {(7, 1): "success", (7, 2): "place_limit", (7, 3): "success"},
              ("nut", "compositional", 2): {(7, 1): "reach_limit", (7, 3): "place_limit", (5, 9): "place_limit"}}
    rows = reset_yaw_table(placed, yaw.__getitem__, edges=(0.3, 1.2))
    assert [(r["lo"], r["hi"]) for r in rows] == [(0.0, 0.3), (0.3, 1.2), (1.2, np.inf)]
    assert [(r["n"], r["success"]) for r in rows] == [(2, 1), (1, 0), (3, 1)]
    assert rows[0]["failures"] == Counter(reach_limit=1) and rows[2]["failures"] == Counter(place_limit=2)
    with pytest.raises(ConfigurationError, match=r"placement \[7, 2\]"):
        reset_yaw_table(placed, lambda pl: np.nan if pl == (7, 2) else 0.0)
