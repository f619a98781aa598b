"""Hand-worked examples of morphisms, subprocesses, pushouts and zig-zags."""

import numpy as np
import pytest
from examples import lift, reach

import catmdp
from catmdp import MDP, Morphism
from catmdp.errors import ColimitError, FactorizationError, MorphismError, ZigZagError


def test_morphism_error_lists_every_violation():
    M = reach()
    m = Morphism(M, M, [0, 1, 2], [1, 0, 2, 3])  # swaps approach and wait
    with pytest.raises(MorphismError) as exc:
        m.check()
    conds = sorted({(v.condition, v.index) for v in exc.value.violations})
    assert conds == [("R", 0), ("R", 1), ("T", 0), ("T", 1)]
    assert "action 0 ('approach')" in str(exc.value)


def test_morphism_shape_errors():
    M = reach()
    with pytest.raises(MorphismError, match="one entry per source element"):
        Morphism(M, M, [0, 1], [0, 1, 2, 3])
    with pytest.raises(MorphismError, match=r"g\[3\] = 9 is out of range"):
        Morphism(M, M, [0, 1, 2], [0, 1, 2, 9])


def test_float_tolerance_is_explicit():
    M = reach().to_float()
    R = M.R.copy()
    R[0] += 1e-7
    M2 = MDP.from_arrays(M.n_states, M.psi, M.T, R)
    m = Morphism(M, M2, np.arange(3), np.arange(4))
    assert not m.is_morphism()              # default tolerance 1e-9
    assert m.is_morphism(atol=1e-6)


def test_subprocess_full_and_puncture():
    M = reach()
    n = catmdp.subprocess(M, ["near", "at"])
    assert n.source.action_labels == ("close",)   # "back" leaves {near, at}
    assert n.is_subprocess() and not n.is_full()
    nf, incl = catmdp.puncture(M, n)
    assert nf.is_full() and incl.source.n_actions == 3
    goal = catmdp.subprocess(M, ["at"])
    assert goal.is_full() and goal.source.n_actions == 0
    with pytest.raises(FactorizationError, match="state 0"):
        catmdp.factor(catmdp.identity(M), goal)


def test_pushout_glues_reach_and_lift_along_at():
    R, L = reach(), lift()
    n = catmdp.subprocess(R, ["at"])
    into_lift = Morphism(n.source, L, [0], [])
    po = catmdp.pushout(n, into_lift)
    C = po.apex
    assert C.n_states == 4 and C.n_actions == 6
    a, b = po.legs
    assert a.is_subprocess() and b.is_subprocess()
    assert a.f[2] == b.f[0]  # "at" is shared
    w = po.universal(a, b)
    assert w.same_maps(catmdp.identity(C))
    with pytest.raises(ColimitError, match="expected 2 cocone maps"):
        po.universal(a)


def test_zigzag_validation_and_forward_moving():
    R, L = reach(), lift()
    n = catmdp.subprocess(R, ["at"])
    Z = catmdp.ZigZag([R, L], [(n, Morphism(n.source, L, [0], []))])
    assert Z.is_forward_moving()
    assert Z.composite().apex.n_states == 4
    with pytest.raises(ZigZagError, match="2 components need 1 interfaces"):
        catmdp.ZigZag([R, L], [])
    with pytest.raises(ZigZagError, match="must end at M_1"):
        catmdp.ZigZag([R, L], [(n, n)])


def test_zigzag_rejects_a_non_morphism_interface():
    R, L = reach(), lift()
    nn = catmdp.subprocess(R, ["near", "at"])   # has the action "close" (reward 1)
    bad = Morphism(nn.source, L, [0, 1], [0])    # sends it to "raise" (reward 2)
    with pytest.raises(ZigZagError, match="right morphism"):
        catmdp.ZigZag([R, L], [(nn, bad)])


def test_coequalizer_and_coproduct():
    L = lift()
    cp = catmdp.coproduct(L, L)
    assert cp.apex.n_states == 4
    n = catmdp.subprocess(L, ["up"])
    i0, i1 = cp.legs
    ce = catmdp.coequalizer(n.then(i0), n.then(i1))
    (q,) = ce.legs
    assert ce.apex.n_states == 3 and ce.apex.n_actions == 3
    q.check()


def test_colimit_of_a_cyclic_diagram():
    """A diagram with a loop: M --swap--> M glues each orbit of the automorphism."""
    import networkx as nx

    M = MDP.from_dict({"states": ["l", "c", "r"], "actions": {
        "go-l": {"state": "c", "T": {"l": 1}, "R": 1},
        "go-r": {"state": "c", "T": {"r": 1}, "R": 1},
        "stay-l": {"state": "l", "T": {"l": 1}, "R": 0},
        "stay-r": {"state": "r", "T": {"r": 1}, "R": 0},
    }})
    swap = Morphism(M, M, [2, 1, 0], [1, 0, 3, 2]).check()
    G = nx.MultiDiGraph()
    G.add_node("M", mdp=M)
    G.add_edge("M", "M", morphism=swap)
    C = catmdp.colimit(G)
    assert C.apex.n_states == 2 and C.apex.n_actions == 2   # {l, r}, {c}; {go-l, go-r}, {stay-*}
    (q,) = C.legs
    assert (q @ swap).same_maps(q)
    # universal: a map that is invariant under swap factors uniquely
    t = catmdp.terminal(M)
    w = C.universal(t)
    assert (w @ q).same_maps(t)
    # a two-object cycle A -> B -> A of isomorphisms glues A and B
    H = nx.MultiDiGraph()
    H.add_node("A", mdp=M)
    H.add_node("B", mdp=M)
    H.add_edge("A", "B", morphism=catmdp.identity(M))
    H.add_edge("B", "A", morphism=swap)
    assert catmdp.colimit(H).apex.n_states == 2
