"""Unit tests of robosuite_bridge on synthetic samples: no simulator needed
(must pass without robosuite installed)."""

from __future__ import annotations

import os
from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from robosuite_bridge.discretize import Grid, LiftDiscretizer, ReachDiscretizer
from robosuite_bridge.samples import EpisodeSamples, SampleStore, estimate

catmdp = pytest.importorskip("catmdp")
HAVE_ZIGZAG = all(hasattr(catmdp, n) for n in ("ZigZag", "Morphism", "subprocess"))
needs_zigzag = pytest.mark.skipif(not HAVE_ZIGZAG, reason="catmdp.ZigZag/Morphism/subprocess not available yet")

R, L = ReachDiscretizer(), LiftDiscretizer()
TABLE = 0.8


def fv(hand, cube, w=0.08, cmd=-1.0, vel=(0.0, 0.0, 0.0)):
    return np.r_[np.asarray(hand, float), np.asarray(cube, float), w, cmd, TABLE, np.asarray(vel, float)]


CUBE = np.array([0.0, 0.0, TABLE + 0.021])


# ------------------------------------------------------------------- Grid
def test_grid_half_open_bins_and_c_order():
    g = Grid(((0.0, 1.0), (-1.0,)))
    assert g.shape == (3, 2) and g.n_cells == 6
    assert g.bins([[-0.5, -2.0], [0.0, -1.0], [1.0, 5.0]]).tolist() == [[0, 0], [1, 1], [2, 1]]
    assert g.cells([[0.5, 0.0]]).tolist() == [3]  # (1, 1) -> 1*2 + 1
    assert g.unravel([3]).tolist() == [[1, 1]]
    assert g.bounds(3) == [(0.0, 1.0), (-1.0, np.inf)]


def test_grid_rejects_unsorted_edges_and_wrong_dimension():
    with pytest.raises(ValueError):
        Grid(((0.0, 0.0),))
    with pytest.raises(ValueError):
        Grid(((0.0,),)).cells([[1.0, 2.0]])


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-0.3, 0.3), min_size=3, max_size=3))
def test_grid_point_lies_in_its_cell_bounds(x):
    g = R.grid
    c = int(g.cells([x])[0])
    for v, (lo, hi) in zip(x, g.bounds(c)):
        assert lo <= v < hi


# ------------------------------------------------------------- reach
def test_reach_goal_is_the_one_centimetre_box():
    assert R.cells(fv(CUBE, CUBE))[0] == R.goal_cell
    inside = fv(CUBE + [0.0099, -0.0099, 0.0099], CUBE)
    assert R.is_goal(inside)[0]
    for d in ([0.0101, 0, 0], [0, -0.0101, 0], [0, 0, 0.0101], [0, 0, -0.0101]):
        assert not R.is_goal(fv(CUBE + d, CUBE))[0]
    # the paper's ball ||d|| < 1 cm is contained in the box
    rng = np.random.default_rng(0)
    d = rng.normal(size=(500, 3))
    d = d / np.linalg.norm(d, axis=1, keepdims=True) * rng.uniform(0, 0.00999, size=(500, 1))
    F = np.array([fv(CUBE + x, CUBE) for x in d])
    assert R.is_goal(F).all()


def test_reach_actions_and_commands():
    assert R.n_actions == 12
    for a in range(R.n_actions):
        c = R.command(a)
        assert c.shape == (4,) and c[3] == -1.0 and np.count_nonzero(c[:3]) == 1
        assert np.all(np.abs(c[:3]) <= 1.0)
    assert R.action_name(0) == "+x*1" and R.action_name(7) == "-x*0.3"


def test_reach_reward_is_distance_decrease_plus_task_reward():
    F = fv(CUBE + [0.05, 0, 0], CUBE)
    F2 = fv(CUBE + [0.02, 0, 0], CUBE)
    assert R.reward(F, F2)[0] == pytest.approx(0.03)
    G = fv(CUBE + [0.001, 0, 0], CUBE)
    assert R.reward(F2, G)[0] == pytest.approx(0.019 + R.task_reward)


# -------------------------------------------------------------- lift
def test_lift_interface_cell_contains_every_reached_state():
    rng = np.random.default_rng(1)
    cells = set()
    for _ in range(300):
        half = rng.uniform(0.020, 0.022)
        cube = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), TABLE + half])
        d = rng.uniform(-0.0099, 0.0099, size=3)
        F = fv(cube + d, cube, w=rng.uniform(0.071, 0.081), cmd=-1.0)
        assert R.is_goal(F)[0]
        cells.add(int(L.cells(F)[0]))
    assert cells == {L.interface_cell()}


def test_lift_success_matches_robosuite_formula_and_is_a_union_of_cells():
    lo = fv(CUBE, CUBE + [0, 0, 0.0189])  # centre at table + 0.0399
    hi = fv(CUBE, CUBE + [0, 0, 0.0191])
    assert not L.is_success(lo)[0] and L.is_success(hi)[0]
    sc = set(L.success_cells())
    assert int(L.cells(hi)[0]) in sc and int(L.cells(lo)[0]) not in sc


def test_lift_actions_hold_xy_and_reward():
    assert L.n_actions == 6
    for a in range(L.n_actions):
        c = L.command(a)
        assert c[0] == 0.0 and c[1] == 0.0 and c[3] in (-1.0, 1.0)
    assert L.action_name(1) == "up1/close" and L.action_name(2) == "hold0/open"
    F = fv(CUBE, CUBE)
    both_up = fv(CUBE + [0, 0, 0.02], CUBE + [0, 0, 0.02])
    hand_only = fv(CUBE + [0, 0, 0.02], CUBE)
    # lifting with the cube: |dz| unchanged, height gain 0.02 (+ success bonus if above 4 cm)
    assert L.reward(F, both_up, [False])[0] == pytest.approx(0.02)
    # lifting the hand alone: the two terms cancel
    assert L.reward(F, hand_only, [False])[0] == pytest.approx(0.0)
    assert L.reward(F, both_up, [True])[0] == pytest.approx(0.02 + L.task_reward)


def test_lift_without_grip_command_feature():
    L3 = LiftDiscretizer(use_grip_cmd=False)
    assert len(L3.grid.shape) == 3
    assert L3.cells(fv(CUBE, CUBE))[0] == L3.interface_cell()


# --------------------------------------------------------- estimator
def test_estimate_exact_counts_and_rounded_rewards():
    cells = [0, 0, 0, 2, 0]
    acts = [1, 1, 1, 0, 0]
    nxt = [1, 1, 2, 2, 0]
    rew = [0.1, 0.2, 0.3, 1.0, 1 / 3]
    e = estimate(cells, acts, nxt, rew, n_cells=3, n_actions=2)
    assert e.pairs.tolist() == [[0, 0], [0, 1], [2, 0]]
    assert e.counts.toarray().tolist() == [[1, 0, 0], [0, 2, 1], [0, 0, 1]]
    assert e.n.tolist() == [1, 3, 1]
    assert e.R[1] == Fraction(1, 5) and e.R[0] == Fraction(1, 3)
    assert all(r.denominator <= 10**6 for r in e.R)
    M = e.to_mdp()
    assert M.is_exact and M.n_states == 3 and M.n_actions == 3
    assert M.psi.tolist() == [0, 0, 2]
    row = M.T[[1]].toarray()[0]
    assert row.tolist() == pytest.approx([0, 2 / 3, 1 / 3])
    assert list(M.T_den) == [1, 3, 1]


def test_estimate_excludes_terminal_cells_and_handles_empty():
    e = estimate([0, 1], [0, 0], [1, 1], [0.0, 0.0], n_cells=2, n_actions=1, exclude_cells=(1,))
    assert e.pairs.tolist() == [[0, 0]]
    z = estimate([], [], [], [], n_cells=4, n_actions=2)
    assert len(z.pairs) == 0
    M = z.to_mdp()
    assert M.n_states == 4 and M.n_actions == 0


# ----------------------------------------------------------- storage
def _episode(n, seed=0):
    rng = np.random.default_rng(seed)
    return EpisodeSamples(rng.normal(size=(n, 12)), rng.normal(size=(n, 12)), np.zeros(n, np.int8),
                          rng.integers(0, 12, n).astype(np.int16), np.zeros(n, bool))


def test_store_roundtrip_atomic_and_resumes_from_consistent_prefix(tmp_path):
    st_ = SampleStore(tmp_path / "s")
    for k in range(3):
        st_.write(k, _episode(5 + k, k))
    st_.write(4, _episode(2, 4))  # a gap: episode 3 missing -> episode 4 is not loaded
    (tmp_path / "s" / ".ep_000005.npz.123.tmp").write_bytes(b"partial")  # a killed write
    data, n_ep, resets = st_.load_all()
    assert (n_ep, resets, len(data)) == (3, 3, 5 + 6 + 7)
    s1, _ = st_.read(1)
    np.testing.assert_array_equal(s1.F, _episode(6, 1).F)
    assert not [p for p in os.listdir(tmp_path / "s") if p.endswith(".tmp") and "123" not in p]
    with np.load(st_.path(0), allow_pickle=False) as z:
        assert set(z.files) >= {"F", "F2", "phase", "action", "success", "resets"}


def test_meta_roundtrip(tmp_path):
    st_ = SampleStore(tmp_path)
    assert st_.read_meta() is None
    st_.write_meta({"a": 1})
    assert st_.read_meta() == {"a": 1}


# ------------------------------------------------- models and zig-zag
def _synthetic_data():
    """Reach: straight down to the goal (two routes); lift: close, then up to success."""
    F, F2, ph, act, succ = [], [], [], [], []

    def add(f, f2, p, a, s=False):
        F.append(f), F2.append(f2), ph.append(p), act.append(a), succ.append(s)

    down = 5  # -z*1
    add(fv(CUBE + [0, 0, 0.04], CUBE), fv(CUBE + [0, 0, 0.015], CUBE), 0, down)
    add(fv(CUBE + [0, 0, 0.04], CUBE), fv(CUBE + [0, 0, 0.025], CUBE), 0, down)
    add(fv(CUBE + [0, 0, 0.015], CUBE), fv(CUBE + [0, 0, 0.0], CUBE), 0, 11)  # -z*0.3
    add(fv(CUBE + [0, 0, 0.025], CUBE), fv(CUBE + [0, 0, 0.015], CUBE), 0, 11)
    close, up_close = 3, 1  # hold/close, up/close
    add(fv(CUBE, CUBE), fv(CUBE, CUBE, w=0.05, cmd=0.0), 1, close)
    add(fv(CUBE, CUBE, w=0.05, cmd=0.0), fv(CUBE + [0, 0, 0.03], CUBE + [0, 0, 0.03], w=0.047, cmd=1.0),
        1, up_close, True)
    add(fv(CUBE, CUBE), fv(CUBE + [0, 0, 0.03], CUBE), 1, 0)  # up/open: hand leaves the cube
    return EpisodeSamples(np.array(F), np.array(F2), np.array(ph, np.int8), np.array(act, np.int16),
                          np.array(succ))


@needs_zigzag
def test_models_pass_morphism_checks_and_compose():
    from robosuite_bridge.model import build_models, solve

    m = build_models(_synthetic_data(), R, L, labels=True)
    m.check()
    assert m.reached.n_states == 1 and m.reached.n_actions == 0
    assert list(m.to_reach.f) == [R.goal_cell] and list(m.to_lift.f) == [L.interface_cell()]
    assert m.reach.is_exact and m.lift.is_exact
    zz = catmdp.ZigZag(components=[m.reach, m.lift], interfaces=[(m.to_reach, m.to_lift)])
    comp = zz.composite()
    assert comp.apex.n_states == m.reach.n_states + m.lift.n_states - 1
    leg_r, leg_l = comp.legs
    assert leg_r.f[R.goal_cell] == leg_l.f[L.interface_cell()]
    leg_r.check()
    leg_l.check()
    t = solve(m, gamma=0.95)
    start = int(R.cells(fv(CUBE + [0, 0, 0.04], CUBE))[0])
    assert t.reach[start] == 5
    assert t.lift[L.interface_cell()] == 3  # close first, not "up/open"
    c2 = int(L.cells(fv(CUBE, CUBE, w=0.05, cmd=0.0))[0])
    assert t.lift[c2] == 1
    # the composite propagates lift's value into reach: the start is worth more than reach alone
    assert t.values_reach[start] > R.task_reward


# ------------------------------------------------ loop with a fake env
class FakeEnv:
    """Point-mass kinematics standing in for robosuite: the hand moves 2 cm per unit
    command; closing at the cube for 2 steps grasps it; success when the cube is lifted."""

    table_z = TABLE

    def __init__(self):
        self.steps = self.resets = 0

    def reset(self, seed=None):
        rng = np.random.default_rng(seed)
        self.cube = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-0.03, 0.03), TABLE + 0.021])
        self.hand = np.array([-0.1, 0.0, 1.0])
        self.cmd, self.grasp = 0.0, 0
        self.vel = np.zeros(3)
        self.resets += 1

    def step(self, a):
        a = np.asarray(a, float)
        self.vel = 0.2 * a[:3]
        self.hand = self.hand + 0.02 * a[:3]
        self.hand[2] = max(self.hand[2], TABLE + 0.005)
        self.cmd = float(np.clip(self.cmd + 0.5 * np.sign(a[3]), -1, 1))
        near = np.linalg.norm(self.hand - self.cube) < 0.015
        self.grasp = self.grasp + 1 if (near and self.cmd > 0) else (self.grasp if self.cmd > 0 else 0)
        if self.grasp >= 2:
            self.cube = self.hand.copy()
        self.steps += 1

    def width(self):
        return 0.08 if self.cmd <= -1 else 0.047 if self.grasp else 0.08 - 0.04 * (self.cmd + 1) / 2

    def feature_vector(self):
        return np.r_[self.hand, self.cube, self.width(), self.cmd, TABLE, self.vel]

    def success(self):
        return bool(self.cube[2] > TABLE + 0.04)

    def close(self):
        pass


@needs_zigzag
def test_run_seed_on_fake_env_learns_and_resumes(tmp_path):
    from robosuite_bridge.loop import StudyConfig, run_seed

    cfg = StudyConfig(eval_every=500, eval_episodes=5, reach_horizon=40, lift_horizon=15)
    env = FakeEnv()
    rows = run_seed(0, 1000, tmp_path, cfg, progress=False, env=env)
    assert len(rows) >= 2
    assert float(rows[-1]["success_rate"]) >= 0.8
    n_files = len(list((tmp_path / "seed_0" / "samples").glob("ep_*.npz")))
    # resume: nothing new to do, the curve is read back, no simulator steps taken
    env2 = FakeEnv()
    rows2 = run_seed(0, 1000, tmp_path, cfg, progress=False, env=env2)
    assert env2.steps == 0 and len(rows2) == len(rows)
    assert len(list((tmp_path / "seed_0" / "samples").glob("ep_*.npz"))) == n_files
    # a different configuration may not silently reuse the samples
    with pytest.raises(ValueError):
        run_seed(0, 1000, tmp_path, StudyConfig(gamma=0.9), progress=False, env=FakeEnv())


@needs_zigzag
def test_run_seed_is_reproducible(tmp_path):
    from robosuite_bridge.loop import StudyConfig, run_seed

    cfg = StudyConfig(eval_every=200, eval_episodes=3, reach_horizon=40, lift_horizon=15)
    run_seed(3, 200, tmp_path / "a", cfg, progress=False, env=FakeEnv())
    run_seed(3, 200, tmp_path / "b", cfg, progress=False, env=FakeEnv())
    a = SampleStore(tmp_path / "a" / "seed_3" / "samples").load_all()[0]
    b = SampleStore(tmp_path / "b" / "seed_3" / "samples").load_all()[0]
    np.testing.assert_array_equal(a.F, b.F)
    np.testing.assert_array_equal(a.action, b.action)


def test_summary_and_outputs(tmp_path):
    from robosuite_bridge.cli import steps_to, summarize, write_outputs

    rows = [{"seed": s, "train_steps": t + s, "episodes": 1, "resets": 1, "success_rate": sr,
             "eval_episodes": 20, "eval_steps": 100}
            for s in (0, 1) for t, sr in ((1000, 0.5 + 0.1 * s), (2000, 0.95))]
    summ = summarize(rows, 1000)
    assert [r["checkpoint"] for r in summ] == [1000, 2000]
    assert summ[0]["success_mean"] == pytest.approx(0.55) and summ[0]["success_std"] == pytest.approx(0.05)
    assert steps_to(summ, 0.9) == pytest.approx(2000.5)
    anchors = tmp_path / "anch.csv"
    anchors.write_text("run,seed_run,env_step,success_rate,episodes\n"
                       "CompLift-v1,a,0,0.0,20\nCompLift-v1,a,2000,0.95,20\nCompLift-v1,b,2000,0.9,20\n")
    res = write_outputs(rows, tmp_path, 1000, str(anchors))
    assert res["authors_steps_to_0.9"] == 2000
    assert (tmp_path / "curve.csv").exists() and (tmp_path / "summary.csv").exists()


@needs_zigzag
def test_stitched_policy_agrees_with_composite_on_synthetic_models():
    from robosuite_bridge.model import build_models, solve

    m = build_models(_synthetic_data(), R, L)
    a = solve(m, gamma=0.95, mode="composite")
    b = solve(m, gamma=0.95, mode="stitched")
    np.testing.assert_array_equal(a.reach, b.reach)
    np.testing.assert_array_equal(a.lift, b.lift)
    assert b.solver.startswith("stitched(")
    with pytest.raises(ValueError):
        solve(m, mode="nope")


@needs_zigzag
def test_stitched_mode_reuses_samples_and_writes_its_own_curve(tmp_path):
    from dataclasses import replace

    from robosuite_bridge.loop import StudyConfig, run_seed

    cfg = StudyConfig(eval_every=250, eval_episodes=2, reach_horizon=40, lift_horizon=15)
    run_seed(1, 500, tmp_path, cfg, progress=False, env=FakeEnv())
    env = FakeEnv()
    rows = run_seed(1, 500, tmp_path, replace(cfg, solve_mode="stitched"), progress=False, env=env)
    # no new training samples: only evaluation steps, at the same checkpoints
    assert env.resets == 2 * len(rows)
    assert (tmp_path / "seed_1" / "curve_stitched.csv").exists()
    base = [int(r["train_steps"]) for r in run_seed(1, 500, tmp_path, cfg, progress=False, env=FakeEnv())]
    assert [int(r["train_steps"]) for r in rows] == base


def test_reach_speed_axis_and_stay_action():
    Rs = ReachDiscretizer(speed_edges=(0.1,), include_stay=True)
    assert Rs.n_cells == 2 * R.n_cells and Rs.n_actions == 13
    assert Rs.action_name(12) == "stay" and not np.any(Rs.command(12)[:3])
    slow = fv(CUBE, CUBE, vel=(0.05, 0.0, 0.0))
    fast = fv(CUBE, CUBE, vel=(0.2, 0.0, 0.0))
    assert Rs.is_goal(slow)[0] and not Rs.is_goal(fast)[0]
    with pytest.raises(ValueError):
        Rs.cells(slow[:9])


def test_old_nine_column_files_are_padded(tmp_path):
    import io

    from robosuite_bridge.samples import atomic_write_bytes

    buf = io.BytesIO()
    np.savez(buf, F=np.zeros((2, 9)), F2=np.ones((2, 9)), phase=np.zeros(2, np.int8),
             action=np.zeros(2, np.int16), success=np.zeros(2, bool), resets=np.int64(1))
    atomic_write_bytes(tmp_path / "ep_000000.npz", buf.getvalue())
    s, _ = SampleStore(tmp_path).read(0)
    assert s.F.shape == (2, 12) and np.isnan(s.F[:, 9:]).all()
    assert R.cells(s.F).tolist() == [R.goal_cell] * 2  # the offset-only reach ignores velocity


@needs_zigzag
def test_fake_env_study_with_speed_axis(tmp_path):
    from robosuite_bridge.loop import StudyConfig, run_seed

    cfg = StudyConfig(reach=ReachDiscretizer(speed_edges=(0.1,), include_stay=True), eval_every=500,
                      eval_episodes=3, reach_horizon=40, lift_horizon=15)
    rows = run_seed(0, 500, tmp_path, cfg, progress=False, env=FakeEnv())
    assert rows and int(rows[-1]["train_steps"]) >= 500


def test_lift_xy_hold_servo():
    Lh = LiftDiscretizer(xy_hold_gain=2.0)
    F = fv(CUBE + [0.01, -0.05, 0], CUBE)
    c = Lh.command(1, F, hold_xy=CUBE[:2])
    assert c[0] == pytest.approx(-0.4) and c[1] == pytest.approx(1.0) and c[2] == 1.0 and c[3] == 1.0
    L0 = LiftDiscretizer(xy_hold_gain=0.0)
    assert L0.command(1, F, hold_xy=CUBE[:2])[:2].tolist() == [0.0, 0.0]  # gain 0: command 0
    assert L.xy_hold_gain == 2.0
    assert Lh.command(1)[:2].tolist() == [0.0, 0.0]


def test_config_compatibility_with_older_meta():
    from robosuite_bridge.loop import _compatible

    assert _compatible({"a": 1, "lift": {"x": 1}}, {"a": 1, "lift": {"x": 1, "xy_hold_gain": 0.0}})
    assert not _compatible({"lift": {"x": 1}}, {"lift": {"x": 1, "xy_hold_gain": 2.0}})
    assert not _compatible({"lift": {"x": 1}}, {"lift": {"x": 2}})
    assert _compatible({"lift": {"gone": 1}}, {"lift": {}})


@needs_zigzag
def test_potential_rewards_make_cycles_worthless():
    from robosuite_bridge.model import estimates

    # two cells, back and forth; each observed step happened to decrease the distance
    a = fv(CUBE + [0.005, 0.0, 0.11], CUBE)
    b = fv(CUBE + [0.015, 0.0, 0.10], CUBE)
    a2 = fv(CUBE + [0.005, 0.0, 0.095], CUBE)
    F = np.array([a, b])
    F2 = np.array([b, a2])
    d = EpisodeSamples(F, F2, np.zeros(2, np.int8), np.array([0, 1], np.int16), np.zeros(2, bool))
    er_s, _ = estimates(d, R, L, reward_mode="sample")
    er_p, _ = estimates(d, R, L, reward_mode="potential")
    assert sum(er_s.R_float) > 0.009  # the sample rewards make the cycle look profitable
    assert sum(er_p.R_float) == pytest.approx(0.0, abs=1e-12)
    with pytest.raises(ValueError):
        estimates(d, R, L, reward_mode="x")


@needs_zigzag
def test_potential_lift_reward_matches_paper_on_exact_cells():
    from robosuite_bridge.model import estimates

    F = np.array([fv(CUBE, CUBE)])
    F2 = np.array([fv(CUBE + [0, 0, 0.03], CUBE + [0, 0, 0.03], w=0.047, cmd=1.0)])
    d = EpisodeSamples(F, F2, np.ones(1, np.int8), np.array([1], np.int16), np.ones(1, bool))
    _, el = estimates(d, R, L, reward_mode="potential")
    _, el_s = estimates(d, R, L, reward_mode="sample")
    assert el.R_float[0] == pytest.approx(el_s.R_float[0])  # one point per cell: identical
