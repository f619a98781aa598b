"""Round trips and cross-checks of catmdp.io against gymnasium, pymdptoolbox, Storm and networkx."""

import os
import zipfile
from fractions import Fraction

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp
from examples import lift, reach

import catmdp
from catmdp import MDP, Morphism, io
from catmdp.errors import FileFormatError, MDPValidationError


def reach_lift_zigzag():
    R, L = reach(), lift()
    n = catmdp.subprocess(R, ["at"])
    return catmdp.ZigZag([R, L], [(n, Morphism(n.source, L, [0], []))])


def float_mdp():
    """A float MDP with an action-less (terminal) state 3 and uneven action counts."""
    T = np.array([[0.2, 0.8, 0, 0], [0, 0, 0.1, 0.9], [0.3, 0, 0, 0.7], [0, 0, 0, 1.0], [1 / 3, 1 / 3, 1 / 3, 0]])
    return MDP.from_arrays(4, [0, 0, 1, 2, 2], T, [1.0, -0.5, 2.25, 0.0, 1e-3],
                           state_labels=[(0, 0), (0, 1), (1, 0), "goal"],
                           action_labels=["a", "b", "c", "d", "e"])


def numpy_vi(P, n_s, n_a, gamma, tol=1e-12):
    """Independent value iteration on a gymnasium table, terminated => no future value."""
    V = np.zeros(n_s)
    while True:
        Q = np.array([[sum(p * (r + gamma * (0.0 if term else V[s2])) for p, s2, r, term in P[s][a])
                       for a in range(n_a)] for s in range(n_s)])
        Vn = Q.max(axis=1)
        if np.max(np.abs(Vn - V)) < tol:
            return Vn
        V = Vn


# ------------------------------------------------------------------ gymnasium


def test_frozenlake_8x8_matches_independent_value_iteration():
    gym = pytest.importorskip("gymnasium")
    from catmdp.solve import value_iteration

    env = gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True)
    P = env.unwrapped.P
    M = io.from_gymnasium(env)
    assert (M.n_states, M.n_actions) == (65, 256)
    assert M.state_labels[9] == (1, 1) and M.state_labels[64] == io.TERMINAL_LABEL
    assert M.action_labels[:4] == ("LEFT", "DOWN", "RIGHT", "UP")
    assert M.action_counts[64] == 0  # the absorbing sink has no actions
    gamma = 0.95
    ref = numpy_vi(P, 64, 4, gamma)
    res = value_iteration(M, gamma, 1e-10)
    np.testing.assert_allclose(res.values[:64], ref, atol=1e-6)
    assert res.values[64] == 0
    assert ref.max() > 0.1  # a non-trivial check
    # exact version: 0.333... -> 1/3
    E = io.from_gymnasium(env, max_denominator=3)
    assert E.is_exact and set(E.T_den.tolist()) == {1, 3}


def test_taxi_and_cliffwalking_tables():
    gym = pytest.importorskip("gymnasium")
    from catmdp.solve import value_iteration

    taxi = gym.make("Taxi-v4" if "Taxi-v4" in gym.registry else "Taxi-v3")
    M = io.from_gymnasium(taxi)
    assert (M.n_states, M.n_actions) == (501, 3000)
    assert M.action_labels[:6] == ("SOUTH", "NORTH", "EAST", "WEST", "PICKUP", "DROPOFF")
    assert M.state_labels[0] == tuple(taxi.unwrapped.decode(0))
    ref = numpy_vi(taxi.unwrapped.P, 500, 6, 0.9, tol=1e-9)
    np.testing.assert_allclose(value_iteration(M, 0.9, 1e-9).values[:500], ref, atol=1e-6)
    cliff = gym.make("CliffWalking-v1" if "CliffWalking-v1" in gym.registry else "CliffWalking-v0")
    C = io.from_gymnasium(cliff)
    assert C.n_states == 49 and C.state_labels[47] == (3, 11) and C.action_labels[:4] == ("UP", "RIGHT", "DOWN", "LEFT")
    ref = numpy_vi(cliff.unwrapped.P, 48, 4, 0.9, tol=1e-10)
    np.testing.assert_allclose(value_iteration(C, 0.9, 1e-10).values[:48], ref, atol=1e-6)


def test_gymnasium_table_round_trip():
    from catmdp.solve import value_iteration

    M = float_mdp()
    with pytest.raises(MDPValidationError, match="same number of actions"):
        io.to_gymnasium_P(M)
    P = {0: {0: [(1.0, 1, 1.0, False)], 1: [(0.5, 0, 2.0, False), (0.5, 2, 0.0, True)]},
         1: {0: [(1.0, 0, -1.0, False)], 1: [(1.0, 2, 3.0, True)]},
         2: {0: [(1.0, 2, 0.0, True)], 1: [(1.0, 2, 0.0, True)]}}
    G = io.from_gymnasium(P)
    assert G.n_states == 4 and np.isclose(G.R[1], 1.0)
    v = numpy_vi(P, 3, 2, 0.9)
    np.testing.assert_allclose(value_iteration(G, 0.9, 1e-12).values[:3], v, atol=1e-9)
    G2 = io.from_gymnasium(io.to_gymnasium_P(G))
    np.testing.assert_allclose(value_iteration(G2, 0.9, 1e-12).values[:4], value_iteration(G, 0.9, 1e-12).values,
                               atol=1e-9)
    with pytest.raises(MDPValidationError, match="not .prob, next_state"):
        io.from_gymnasium({0: {0: [(1.0, 0)]}})
    with pytest.raises(MDPValidationError, match="out of range"):
        io.from_gymnasium({0: {0: [(1.0, 5, 0.0, False)]}})


# --------------------------------------------------------------- pymdptoolbox


def test_pymdptoolbox_round_trip_and_padding():
    rng = np.random.default_rng(0)
    S, A = 5, 3
    P = rng.random((A, S, S))
    P /= P.sum(axis=2, keepdims=True)
    R = rng.normal(size=(S, A))
    M = io.from_pymdptoolbox(P, R)
    assert M.n_actions == S * A and M.psi[4] == 1 and np.isclose(M.R[4], R[1, 1])
    np.testing.assert_allclose(M.T[4].toarray().ravel(), P[1, 1])
    P2, R2 = io.to_pymdptoolbox(M)
    np.testing.assert_allclose(P2, P, atol=1e-15)
    np.testing.assert_allclose(R2, R)
    assert io.from_pymdptoolbox(P2, R2).same_as(M)
    Ps, Rs = io.to_pymdptoolbox(M, sparse=True)
    assert io.from_pymdptoolbox(Ps, Rs).same_as(M)
    # transition-reward matrices (A, S, S) and a state-reward vector
    W = rng.normal(size=(A, S, S))
    Mw = io.from_pymdptoolbox(P, W)
    np.testing.assert_allclose(Mw.R.reshape(S, A), (P * W).sum(axis=2).T)
    Mv = io.from_pymdptoolbox(list(P), np.arange(S, dtype=float))
    np.testing.assert_allclose(Mv.R.reshape(S, A), np.repeat(np.arange(S)[:, None], A, axis=1))
    with pytest.raises(MDPValidationError, match="shape"):
        io.from_pymdptoolbox(P, np.zeros((S + 1, A)))


def test_to_pymdptoolbox_pads_only_on_request():
    from catmdp.solve import value_iteration

    M = float_mdp()  # state 0: 2 actions, 1: 1, 2: 2, 3: none
    with pytest.raises(MDPValidationError, match=r"state 1 \(\(0, 1\)\) has 1: it lacks its action number 1"):
        io.to_pymdptoolbox(M)
    with pytest.raises(ValueError, match="pad must be one of"):
        io.to_pymdptoolbox(M, pad="zero")
    with pytest.raises(MDPValidationError, match="finite"):
        io.to_pymdptoolbox(M, pad="self_loop", pad_reward=-np.inf)
    P, R = io.to_pymdptoolbox(M, pad="self_loop")
    assert np.array_equal(io.to_pymdptoolbox(M, pad="self_loop_penalty")[1], R)
    Pu, Ru = io.to_pymdptoolbox(M, pad="self_loop", pad_reward=-7.0)
    assert Ru[1, 1] == -7.0 and Ru[3, 0] == 0 and np.array_equal(Pu, P)
    assert P.shape == (2, 4, 4) and R.shape == (4, 2)
    assert P[1, 1, 1] == 1 and R[1, 1] == min(0, M.R.min()) - 1  # dominated self-loop
    assert P[0, 3, 3] == P[1, 3, 3] == 1 and R[3, 0] == R[3, 1] == 0  # terminal: zero-reward loops
    Mp = io.from_pymdptoolbox(P, R)
    for gamma in (0.0, 0.5, 0.99):
        np.testing.assert_allclose(value_iteration(Mp, gamma, 1e-11).values,
                                   value_iteration(M, gamma, 1e-11).values, atol=1e-9)
    mdptoolbox = pytest.importorskip("mdptoolbox.mdp")
    vi = mdptoolbox.ValueIteration(P, R, 0.9, epsilon=1e-12, max_iter=100000)
    vi.run()
    np.testing.assert_allclose(np.asarray(vi.V), value_iteration(M, 0.9, 1e-11).values, atol=1e-6)
    assert all(M.psi[M.actions_at(s)[k]] == s for s, k in enumerate(vi.policy) if k < M.action_counts[s])


def test_pymdptoolbox_solver_agrees_on_frozenlake():
    gym = pytest.importorskip("gymnasium")
    mdptoolbox = pytest.importorskip("mdptoolbox.mdp")
    from catmdp.solve import value_iteration

    M = io.from_gymnasium(gym.make("FrozenLake-v1", map_name="4x4", is_slippery=True))
    P, R = io.to_pymdptoolbox(M, pad="self_loop")
    pi = mdptoolbox.PolicyIteration(P, R, 0.9)
    pi.run()
    np.testing.assert_allclose(np.asarray(pi.V), value_iteration(M, 0.9, 1e-11).values, atol=1e-6)


# ------------------------------------------------------------------- PRISM


def test_prism_round_trip_float_and_exact(tmp_path):
    M = float_mdp()
    paths = io.write_prism(M, tmp_path / "m")
    tra = open(paths["tra"]).read().splitlines()
    assert tra[0] == "mdp" and tra[1] == "0 0 0 0.2" and "3 0 3 1" in tra  # terminal self-loop
    lab = open(paths["lab"]).read()
    assert lab.startswith("#DECLARATION\ninit terminal\n#END\n0 init\n3 terminal")
    assert "rtra" not in paths
    assert io.prism_labels(tmp_path / "m") == {"init": [0], "terminal": [3]}
    back = io.read_prism(tmp_path / "m")
    assert back.same_as(M, atol=0.0) and back.action_counts[3] == 0
    E = reach()
    paths = io.write_prism(E, tmp_path / "e", init=[0, 1], labels={"goal": [2]})
    assert "1/4" in open(paths["rtra"]).read() and "1/4" not in open(paths["tra"]).read()
    Eb = io.read_prism(tmp_path / "e")
    assert Eb.is_exact and Eb.same_as(E)
    assert io.read_prism(tmp_path / "e", exact=False).same_as(E.to_float(), atol=0.0)
    assert io.prism_labels(tmp_path / "e")["goal"] == [2]
    with pytest.raises(FileFormatError, match="rtra not found"):
        io.read_prism(tmp_path / "m", exact=True)
    # writing a float MDP over an exact one removes the stale exact sidecars
    io.write_prism(M, tmp_path / "e")
    assert io.read_prism(tmp_path / "e").same_as(M, atol=0.0)


def test_prism_bad_files(tmp_path):
    io.write_prism(float_mdp(), tmp_path / "m")
    (tmp_path / "m.tra").write_text("dtmc\n0 0 0 1\n")
    with pytest.raises(FileFormatError, match="first line must be 'mdp'"):
        io.read_prism(tmp_path / "m")
    (tmp_path / "m.tra").write_text("mdp\n0 0 1 zero\n")
    with pytest.raises(FileFormatError, match=r"m.tra:2: bad number"):
        io.read_prism(tmp_path / "m")
    (tmp_path / "m.tra").write_text("mdp\n0 0 1 0.5\n1 0 1 1\n2 0 2 1\n3 0 3 1\n")
    (tmp_path / "m.trew").write_text("")
    with pytest.raises(MDPValidationError, match="sum to 0.5"):
        io.read_prism(tmp_path / "m")
    with pytest.raises(FileFormatError, match="cannot read"):
        io.read_prism(tmp_path / "nothing")


def _storm_values(stormpy, prefix, prop):
    model = stormpy.build_model_from_explicit(str(prefix) + ".tra", str(prefix) + ".lab",
                                              transition_rewards=str(prefix) + ".trew")
    env = stormpy.Environment()
    mm = env.solver().min_max()
    mm.precision = stormpy.Rational("1/1000000000000")
    mm.relative_termination_criterion = False
    res = stormpy.model_checking(model, stormpy.parse_properties(prop)[0], environment=env)
    return np.asarray(res.get_value_vector())


def test_storm_agrees_discounted_and_total_reward(tmp_path):
    stormpy = pytest.importorskip("stormpy")
    gym = pytest.importorskip("gymnasium")
    from catmdp.solve import value_iteration

    M = io.from_gymnasium(gym.make("FrozenLake-v1", map_name="8x8", is_slippery=True))
    io.write_prism(M, tmp_path / "fl")
    storm = _storm_values(stormpy, tmp_path / "fl", "Rmax=? [ Cdiscount=9/10 ]")
    np.testing.assert_allclose(storm, value_iteration(M, 0.9, 1e-11).values, atol=1e-6)
    # total reward on a model where every policy reaches the terminal state
    E = reach().restrict([0, 1, 2], [0, 2])  # approach, close: always reaches 'at' (no actions)
    io.write_prism(E, tmp_path / "r")
    storm = _storm_values(stormpy, tmp_path / "r", 'Rmax=? [ F "terminal" ]')
    np.testing.assert_allclose(storm, value_iteration(E, 1.0, 1e-11).values, atol=1e-6)
    np.testing.assert_allclose(storm, [7 / 3, 1.0, 0.0], atol=1e-9)  # 4/3 approaches + close
    storm = _storm_values(stormpy, tmp_path / "r", "Rmin=? [ C ]")
    np.testing.assert_allclose(storm, [7 / 3, 1.0, 0.0], atol=1e-9)  # 4/3 approaches + close


# ----------------------------------------------------------------- networkx


def test_networkx_round_trip():
    for M in (float_mdp(), reach()):
        G = io.to_networkx(M)
        assert G.number_of_nodes() == M.n_states + M.n_actions
        assert G.number_of_edges() == M.n_actions + M.T.nnz
        assert nx.is_bipartite(G)
        B = io.from_networkx(G)
        assert B.is_exact == M.is_exact and B.same_as(M, atol=0.0)
        assert B.state_labels == M.state_labels and B.action_labels == M.action_labels
    G = io.to_networkx(reach())
    assert G.nodes[("a", 0)]["reward_exact"] == "1" and G.edges[("a", 0), ("s", 1)]["probability_exact"] == "3/4"
    assert G.nodes[("s", 2)]["label"] == "at"


def test_diagram_to_networkx():
    Z = reach_lift_zigzag()
    G = io.diagram_to_networkx(Z)
    assert set(G.nodes) == {("M", 0), ("M", 1), ("N", 0), "colimit"}
    assert G.nodes[("M", 0)]["n_states"] == 3 and G.nodes["colimit"]["n_states"] == 4
    kinds = {(u, v): d["kind"] for u, v, d in G.edges(data=True)}
    assert kinds[(("N", 0), ("M", 0))] == "full"
    assert kinds[(("N", 0), ("M", 1))] == "subprocess"
    assert kinds[(("M", 0), "colimit")] == "leg"
    D = io.diagram_to_networkx(Z.diagram())
    assert "colimit" not in D and D.number_of_edges() == 2
    po = catmdp.pushout(Z.interfaces[0][0], Z.interfaces[0][1])
    assert io.diagram_to_networkx(po).nodes["colimit"]["n_states"] == 4
    # a non-injective morphism is "morphism"
    M = reach()
    t = catmdp.terminal(M)
    D = nx.MultiDiGraph()
    D.add_node("M", mdp=M)
    D.add_node("pt", mdp=t.target)
    D.add_edge("M", "pt", morphism=t)
    assert io.diagram_to_networkx(D).edges["M", "pt", 0]["kind"] == "morphism"
    with pytest.raises(TypeError):
        io.diagram_to_networkx(42)


# ------------------------------------------------------------- native .npz


def big_exact():
    big = Fraction(3 ** 80, 7 ** 40)  # numerator and denominator far beyond int64
    return MDP.from_dict({"states": [("room", 0), ("room", 1), "end"], "actions": [
        {"name": ("go", 1), "state": ("room", 0), "T": {("room", 1): "2/3", ("room", 0): "1/3"}, "R": big},
        {"name": "stay", "state": ("room", 1), "T": {("room", 1): 1}, "R": "-5/7"},
    ]})


def test_save_load_mdps(tmp_path):
    for i, M in enumerate((float_mdp(), reach(), big_exact(), catmdp.empty_mdp(),
                           MDP.from_arrays(2, [0], [[0.5, 0.5]], [1.0]))):
        p = tmp_path / f"m{i}.npz"
        io.save(M, p)
        B = io.load(p)
        assert isinstance(B, MDP) and B.is_exact == M.is_exact and B.same_as(M, atol=0.0)
        assert B.state_labels == M.state_labels and B.action_labels == M.action_labels
        if M.is_exact:
            assert list(B.R_exact) == list(M.R_exact)
    assert io.load(tmp_path / "m2.npz").R_exact[0] == Fraction(3 ** 80, 7 ** 40)
    with np.load(tmp_path / "m0.npz", allow_pickle=False) as z:  # plain arrays only
        assert int(z["version"]) == io.FORMAT_VERSION and str(z["kind"]) == "MDP"


def test_save_load_morphism_and_zigzag(tmp_path):
    Z = reach_lift_zigzag()
    m = Z.interfaces[0][0]
    io.save(m, tmp_path / "m.npz")
    b = io.load(tmp_path / "m.npz", kind="Morphism")
    assert b.source.same_as(m.source) and b.target.same_as(m.target)
    assert np.array_equal(b.f, m.f) and np.array_equal(b.g, m.g) and b.is_subprocess()
    io.save(Z, tmp_path / "z.npz")
    Zb = io.load(tmp_path / "z.npz")
    assert isinstance(Zb, catmdp.ZigZag) and len(Zb.components) == 2
    assert Zb.composite().apex.same_as(Z.composite().apex)
    assert Zb.interfaces[0][0].source is Zb.interfaces[0][1].source
    with pytest.raises(TypeError, match="takes an MDP"):
        io.save("not an mdp", tmp_path / "x.npz")


def test_load_rejects_bad_files(tmp_path):
    p = tmp_path / "m.npz"
    io.save(big_exact(), p)
    raw = p.read_bytes()
    # truncated
    (tmp_path / "trunc.npz").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(FileFormatError, match="trunc.npz"):
        io.load(tmp_path / "trunc.npz")
    # flipped bytes throughout the file: always FileFormatError, never a raw error
    positions = range(0, len(raw), max(1, len(raw) // 60))
    rejected = 0
    for pos in positions:
        bad = bytearray(raw)
        bad[pos] ^= 0xFF
        (tmp_path / "flip.npz").write_bytes(bytes(bad))
        try:
            io.load(tmp_path / "flip.npz")
        except FileFormatError:
            rejected += 1
    assert rejected >= len(positions) // 2  # zip CRCs catch flips in the data
    # wrong kind, foreign npz, not a zip, missing, newer version, empty
    with pytest.raises(FileFormatError, match="holds a MDP, expected a ZigZag"):
        io.load(p, kind="ZigZag")
    np.savez(tmp_path / "foreign.npz", x=np.arange(3))
    with pytest.raises(FileFormatError, match="not a catmdp file"):
        io.load(tmp_path / "foreign.npz")
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(FileFormatError, match="text.npz"):
        io.load(tmp_path / "text.npz")
    with pytest.raises(FileFormatError, match="no such file"):
        io.load(tmp_path / "missing.npz")
    (tmp_path / "empty.npz").write_bytes(b"")
    with pytest.raises(FileFormatError):
        io.load(tmp_path / "empty.npz")
    with np.load(p, allow_pickle=False) as z:
        arrays = dict(z)
    arrays["version"] = np.asarray(io.FORMAT_VERSION + 1)
    np.savez(tmp_path / "new.npz", **arrays)
    with pytest.raises(FileFormatError, match="version 2 is not supported"):
        io.load(tmp_path / "new.npz")
    arrays["version"] = np.asarray(1)
    arrays["mdp/T_num"] = arrays["mdp/T_num"][:-1]
    np.savez(tmp_path / "inc.npz", **arrays)
    with pytest.raises(FileFormatError, match="do not match"):
        io.load(tmp_path / "inc.npz")
    arrays = dict(np.load(p, allow_pickle=False))
    arrays["mdp/T_num"] = arrays["mdp/T_num"] + 1
    np.savez(tmp_path / "sum.npz", **arrays)
    with pytest.raises(FileFormatError, match="sum to"):
        io.load(tmp_path / "sum.npz")
    with pytest.raises(FileFormatError):  # pickled object arrays are refused
        np.savez(tmp_path / "obj.npz", format=np.array(["catmdp-npz"], dtype=object))
        io.load(tmp_path / "obj.npz")


def test_save_is_atomic(tmp_path, monkeypatch):
    p = tmp_path / "m.npz"
    io.save(reach(), p)
    before = p.read_bytes()

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(np, "savez_compressed", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        io.save(float_mdp(), p)
    monkeypatch.undo()
    assert p.read_bytes() == before  # old file intact
    assert sorted(os.listdir(tmp_path)) == ["m.npz"]  # no temp file left behind
    assert zipfile.is_zipfile(p)
    io.save(float_mdp(), p)
    assert io.load(p).same_as(float_mdp())


def test_unsaveable_labels(tmp_path):
    M = MDP.from_arrays(1, [0], sp.csr_array(np.ones((1, 1))), [0.0], state_labels=[object()])
    with pytest.raises(MDPValidationError, match="cannot save labels"):
        io.save(M, tmp_path / "x.npz")
    assert not os.listdir(tmp_path)


@pytest.mark.filterwarnings("ignore::scipy.sparse.SparseEfficiencyWarning")  # inside pymdptoolbox
def test_pymdptoolbox_forest_example_sparse():
    mdptoolbox = pytest.importorskip("mdptoolbox")
    import mdptoolbox.example  # noqa: F811
    import mdptoolbox.mdp  # noqa: F811

    from catmdp.solve import value_iteration

    P, R = mdptoolbox.example.forest(S=6, r1=4, r2=2, p=0.1, is_sparse=True)  # list of csr matrices
    M = io.from_pymdptoolbox(P, R)
    Pd, Rd = mdptoolbox.example.forest(S=6, r1=4, r2=2, p=0.1)
    assert io.from_pymdptoolbox(Pd, Rd).same_as(M, atol=0.0)
    # PolicyIteration is exact; pymdptoolbox's ValueIteration caps its own iteration count
    pi = mdptoolbox.mdp.PolicyIteration(P, R, 0.9)
    pi.run()
    np.testing.assert_allclose(np.asarray(pi.V), value_iteration(M, 0.9, 1e-11).values, atol=1e-6)
