"""Figures are written headless (Agg canvas) to tmp_path and are non-empty PNGs."""

import numpy as np
import pytest
import scipy.sparse as sp

import catmdp
from catmdp import MDP, Morphism

pytest.importorskip("matplotlib")
from catmdp import plot  # noqa: E402

PNG = b"\x89PNG\r\n\x1a\n"


def room(cells, goal):
    """Deterministic grid room on the given (row, col) cells; moves N/S/E/W inside the
    room (reward -1), no actions at ``goal``."""
    index = {c: i for i, c in enumerate(cells)}
    psi, rows, names = [], [], []
    for c in cells:
        if c == goal:
            continue
        for name, (dr, dc) in (("UP", (-1, 0)), ("DOWN", (1, 0)), ("LEFT", (0, -1)), ("RIGHT", (0, 1))):
            t = (c[0] + dr, c[1] + dc)
            if t in index:
                psi.append(index[c])
                rows.append(index[t])
                names.append(name)
    T = sp.csr_array((np.ones(len(rows), dtype=np.int64), rows, np.arange(len(rows) + 1)),
                     shape=(len(rows), len(cells)))
    return MDP.from_exact(len(cells), psi, T, 1, [-1] * len(rows), state_labels=cells, action_labels=names)


def two_rooms():
    """Room A (rows 0-2, cols 0-2) has its goal at the door (1, 3); room B (cols 3-5)
    starts there: glued along the one-state subprocess at the door."""
    A = room([(r, c) for r in range(3) for c in range(3)] + [(1, 3)], goal=(1, 3))
    B = room([(r, c) for r in range(3) for c in range(3, 6)], goal=(2, 5))
    door_A = catmdp.subprocess(A, [A.state_labels.index((1, 3))])
    N = door_A.source
    to_B = Morphism(N, B, [B.state_labels.index((1, 3))], [])
    return catmdp.ZigZag([A, B], [(door_A, to_B)])


def assert_png(path):
    data = path.read_bytes()
    assert len(data) > 1000 and data.startswith(PNG)


def test_draw_zigzag_matplotlib(tmp_path):
    Z = two_rooms()
    C = Z.composite()
    assert C.apex.n_states == 18  # 10 + 9 - 1 glued door
    assert plot.draw_zigzag(Z, tmp_path / "z.png", engine="matplotlib") == "matplotlib"
    assert_png(tmp_path / "z.png")
    engine = plot.draw_zigzag(Z, tmp_path / "auto.png")  # graphviz if dot exists, else matplotlib
    assert engine in ("graphviz", "matplotlib")
    assert_png(tmp_path / "auto.png")
    # the reach/lift example: labels are not grid coordinates -> spring layout
    R = MDP.from_dict({"states": ["far", "at"], "actions": {
        "go": {"state": "far", "T": {"at": "1/2", "far": "1/2"}, "R": 1}}})
    L = MDP.from_dict({"states": ["at", "up"], "actions": {"lift": {"state": "at", "T": {"up": 1}, "R": 2}}})
    n = catmdp.subprocess(R, ["at"])
    Z2 = catmdp.ZigZag([R, L], [(n, Morphism(n.source, L, [0], []))])
    plot.draw_zigzag(Z2, tmp_path / "z2.png", engine="matplotlib")
    assert_png(tmp_path / "z2.png")
    with pytest.raises(ValueError, match="engine must be"):
        plot.draw_zigzag(Z, tmp_path / "x.png", engine="tikz")


def test_zigzag_dot_colours_components():
    Z = two_rooms()
    dot = plot.zigzag_dot(Z)
    assert dot.startswith("digraph zigzag {") and dot.rstrip().endswith("}")
    legs = Z.composite().legs
    door = int(legs[0].f[Z.components[0].state_labels.index((1, 3))])
    assert int(legs[1].f[Z.components[1].state_labels.index((1, 3))]) == door
    # the glued door is striped with both colours; other states have one
    assert f'c{door} [shape=box, style="striped", fillcolor="{plot._colour(0)}:{plot._colour(1)}"' in dot
    assert dot.count('style="striped"') == 1
    assert dot.count(f'fillcolor="{plot._colour(0)}"') == 9 + 1  # 9 room-A states + the M0 box
    assert "N0 -> M0" in dot and "N0 -> M1" in dot


def test_draw_zigzag_graphviz_when_available(tmp_path):
    if not plot._graphviz_available():
        with pytest.raises(RuntimeError, match="dot"):
            plot.draw_zigzag(two_rooms(), tmp_path / "g.png", engine="graphviz")
        pytest.skip("Graphviz 'dot' binary or graphviz package not installed")
    plot.draw_zigzag(two_rooms(), tmp_path / "g.png", engine="graphviz")
    assert_png(tmp_path / "g.png")


def test_plot_grid_values(tmp_path):
    rng = np.random.default_rng(1)
    V = rng.random(16)
    fig = plot.plot_grid_values(V, (4, 4), policy_arrows=[0, 1, 2, 3] * 3 + [-1, "UP", (1, 1), "PICKUP"],
                                path=tmp_path / "g.png", title="values")
    assert fig is not None
    assert_png(tmp_path / "g.png")
    V2 = V.reshape(4, 4).copy()
    V2[1, 1] = np.nan  # a wall
    plot.plot_grid_values(V2, (4, 4), policy_arrows=np.full((4, 4), 2), path=tmp_path / "g2.png")
    assert_png(tmp_path / "g2.png")
    with pytest.raises(ValueError, match="values\\[:-1\\]"):
        plot.plot_grid_values(np.zeros(17), (4, 4))
    with pytest.raises(ValueError, match="policy entries"):
        plot.plot_grid_values(V, (4, 4), policy_arrows=[0, 1])
    with pytest.raises(ValueError, match="no direction"):
        plot.plot_grid_values(V, (4, 4), policy_arrows=[9] * 16)


def test_plot_grid_values_frozenlake(tmp_path):
    gym = pytest.importorskip("gymnasium")
    from catmdp import io
    from catmdp.solve import value_iteration

    M = io.from_gymnasium(gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True))
    res = value_iteration(M, 0.99, 1e-8)
    pol = [M.action_labels[a] if a >= 0 else None for a in res.policy[:-1]]  # names: LEFT/DOWN/...
    plot.plot_grid_values(res.values[:-1], (8, 8), policy_arrows=pol, path=tmp_path / "fl.png")
    assert_png(tmp_path / "fl.png")


def test_plot_curves_with_anchors(tmp_path):
    steps = np.arange(0, 250_001, 2000)
    curves = {"CompLift-v1": (steps, 1 - np.exp(-steps / 50_000)),
              "mine (3 seeds)": [(steps, np.clip(steps / 2e5 + 0.05 * k, 0, 1)) for k in range(3)]}
    plot.plot_curves(curves, tmp_path / "c.png")
    assert_png(tmp_path / "c.png")
    if plot.ANCHORS_CSV.exists():
        anc = plot.load_anchor_curves(plot.ANCHORS_CSV)
        assert "CompLift-v1" in anc
        x, y, k, counts = anc["CompLift-v1"]
        assert np.all(np.diff(x) > 0) and k.max() == 5 and 0 <= y.min() and y.max() <= 1
        np.testing.assert_allclose(counts[:, 0] / counts[:, 1], y)
        fig = plot.plot_curves(curves, tmp_path / "ca.png", anchors=True, anchor_runs=["CompLift-v1", "CompStack-v1"])
        assert len(fig.axes[0].lines) == 4
        assert_png(tmp_path / "ca.png")
    csv = tmp_path / "a.csv"
    csv.write_text("run,seed_run,env_step,success_rate,episodes\n"
                   "r,s1,0,0.0,20\nr,s1,10,0.5,20\nr,s2,0,0.2,20\nr,s2,10,0.7,20\n")
    x, y, k, counts = plot.load_anchor_curves(csv)["r"]
    np.testing.assert_allclose(y, [0.1, 0.6])
    assert list(k) == [2, 2] and counts.tolist() == [[4, 40], [24, 40]]
    (tmp_path / "n.csv").write_text("run,seed_run,env_step,success_rate\nr,s1,0,0.5\n")
    assert plot.load_anchor_curves(tmp_path / "n.csv")["r"][3] is None
    fig = plot.plot_curves({"r": (x, y)}, tmp_path / "cb.png", anchors=csv)
    assert fig.axes[0].lines[0].get_color() == fig.axes[0].lines[1].get_color()
    assert_png(tmp_path / "cb.png")
    plot.plot_curves({}, tmp_path / "cc.png", anchors={"given": ([0, 1], [0.2, 0.4])})
    assert_png(tmp_path / "cc.png")
    with pytest.raises(ValueError, match="columns"):
        (tmp_path / "bad.csv").write_text("a,b\n1,2\n")
        plot.load_anchor_curves(tmp_path / "bad.csv")
