"""The category laws of MDP (section 3), in exact arithmetic, each with a broken input."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

import catmdp
import catmdp.strategies as cs
from catmdp.errors import ColimitError, CompositionError, FactorizationError, MorphismError


@st.composite
def chains(draw):
    """A composable chain A -f-> B -g-> C -h-> D of random morphisms."""
    D = draw(cs.mdps(max_states=4))
    h = draw(cs.morphism_into(D, max_states=4))
    g = draw(cs.morphism_into(h.source, max_states=4))
    f = draw(cs.morphism_into(g.source, max_states=4))
    return f, g, h


def _broken(m, data):
    """A copy of m with one condition broken; returns (broken morphism, condition)."""
    M1, M2 = m.source, m.target
    kind = data.draw(st.sampled_from(["R", "T", "psi"]))
    a = data.draw(st.integers(0, M1.n_actions - 1))
    if kind == "R":
        R = list(M2.R_exact)
        R[m.g[a]] = R[m.g[a]] + Fraction(1, 7)
        M2b = catmdp.MDP.from_exact(M2.n_states, M2.psi, M2.T_num_csr, M2.T_den, R)
        return catmdp.Morphism(M1, M2b, m.f, m.g), "R"
    if kind == "T":
        s = int(M1.T.indices[M1.T.indptr[a]])  # a successor of a
        f = m.f.copy()
        f[s] = (f[s] + 1) % M2.n_states
        assume(M2.n_states > 1)
        return catmdp.Morphism(M1, M2, f, m.g), "T or psi"
    other = np.flatnonzero(M2.psi != M2.psi[m.g[a]])
    assume(len(other))
    g = m.g.copy()
    g[a] = other[0]
    return catmdp.Morphism(M1, M2, m.f, g), "psi"


@given(cs.mdps(min_states=2, min_actions=1), st.data())
def test_generated_morphisms_are_morphisms_and_broken_ones_are_rejected(M, data):
    m = data.draw(cs.morphism_into(M, min_actions=1))
    m.check()
    b, cond = _broken(m, data)
    assert not b.is_morphism()
    with pytest.raises(MorphismError) as exc:
        b.check()
    assert exc.value.violations and any(v.condition in cond for v in exc.value.violations)


@given(chains())
def test_identity_and_associativity(chain):
    f, g, h = chain
    for m in chain:
        assert (catmdp.identity(m.target) @ m).same_maps(m)
        assert (m @ catmdp.identity(m.source)).same_maps(m)
    left, right = (h @ g) @ f, h @ (g @ f)
    assert left.same_maps(right)
    left.check()  # the composite of morphisms is a morphism


@given(chains())
def test_composition_rejects_mismatched_ends(chain):
    f, g, h = chain
    assume(not f.target.same_as(h.source, atol=0.0))
    with pytest.raises(CompositionError):
        h @ f


@given(cs.mdps(), st.data())
def test_terminal_object_is_unique_morphism_to_pt_V(M, data):
    t = catmdp.terminal(M).check()
    assert t.target.n_states == 1
    # any other action map into pt_V is not a morphism (uniqueness)
    V = t.target
    g = np.array(data.draw(st.lists(st.integers(0, max(V.n_actions - 1, 0)), min_size=M.n_actions,
                                    max_size=M.n_actions)), dtype=np.int64)
    other = catmdp.Morphism(M, V, np.zeros(M.n_states, dtype=np.int64), g)
    assert other.is_morphism() == np.array_equal(g, t.g)
    # every other morphism out of M into a pt_W with V in W factors through pt_V's values
    assert {r for r in V.R_exact} == set(M.R_exact)


@given(cs.mdps(min_actions=1))
def test_paper_pt_is_not_terminal_once_rewards_differ(M):
    """The paper's pt (one state, one action) receives a morphism iff M has one reward value."""
    pt = catmdp.point_mdp([0])
    only = catmdp.Morphism(M, pt, np.zeros(M.n_states, np.int64), np.zeros(M.n_actions, np.int64))
    assert only.is_morphism() == (set(M.R_exact) == {0})


@given(cs.mdps(min_states=0))
def test_empty_mdp_is_initial(M):
    i = catmdp.initial(M).check()
    assert i.source.n_states == 0 and i.source.n_actions == 0


@given(cs.mdps(), st.data())
def test_subprocess_factorization(M, data):
    """Any subprocess with state space S1 factors uniquely through the canonical one."""
    n = data.draw(cs.subprocesses(M))
    assert n.is_subprocess()
    canon = catmdp.subprocess(M, n.f)
    assert canon.is_subprocess()
    h = catmdp.factor(n, canon).check()
    assert (canon @ h).same_maps(n)
    assert h.is_injective()
    # uniqueness: canon is injective, so canon . h = n pins h down
    assert np.array_equal(canon.f[h.f], n.f) and np.array_equal(canon.g[h.g], n.g)


@given(cs.mdps(min_states=2), st.data())
def test_factorization_fails_outside_the_subprocess(M, data):
    full = catmdp.identity(M)
    mask = np.array(data.draw(st.lists(st.booleans(), min_size=M.n_states, max_size=M.n_states)))
    assume(not mask.all())
    with pytest.raises(FactorizationError):
        catmdp.factor(full, catmdp.subprocess(M, mask))


@given(cs.mdps(), st.data())
def test_canonical_subprocess_is_maximal(M, data):
    mask = np.array(data.draw(st.lists(st.booleans(), min_size=M.n_states, max_size=M.n_states)))
    n = catmdp.subprocess(M, mask)
    inside = catmdp.closed_actions(M, mask)
    assert set(n.g.tolist()) == set(np.flatnonzero(inside).tolist())
    assert n.is_subprocess()


@given(cs.spans(), st.data())
def test_pushout_square_and_universal_property(span, data):
    m1, m2 = span
    po = catmdp.pushout(m1, m2)
    a, b = po.legs
    a.check(), b.check()
    assert (a @ m1).same_maps(b @ m2)
    # another cocone: the legs followed by a random morphism q out of the apex
    q = data.draw(cs.morphism_from(po.apex))
    w = po.universal(a.then(q), b.then(q))
    w.check()
    assert w.same_maps(q)  # uniqueness: the mediating map is q itself
    assert (w @ a).same_maps(a.then(q)) and (w @ b).same_maps(b.then(q))


@given(cs.spans(), st.data())
def test_pushout_rejects_a_non_cocone(span, data):
    m1, m2 = span
    po = catmdp.pushout(m1, m2)
    a, b = po.legs
    # glue two distinct apex states in a's copy only: the square no longer commutes
    assume(po.apex.n_states >= 2 and m1.source.n_states >= 1)
    q = data.draw(cs.morphism_from(po.apex))
    s = int(a.f[m1.f[0]])
    t = data.draw(st.integers(0, q.target.n_states - 1))
    assume(t != q.f[s])
    f = q.f[a.f].copy()
    f[m1.f[0]] = t
    bad = catmdp.Morphism(a.source, q.target, f, q.g[a.g])
    with pytest.raises(ColimitError):
        po.universal(bad, b.then(q))


@given(cs.mdps(min_states=2, min_actions=1), st.data())
def test_pushout_rejects_an_input_that_is_not_a_morphism(M, data):
    m = data.draw(cs.morphism_into(M, min_actions=1))
    b, _ = _broken(m, data)
    with pytest.raises(ColimitError):
        catmdp.pushout(b, catmdp.identity(b.source))


@given(cs.spans(injective=True))
def test_gluing_subprocesses_stay_subprocesses(span):
    """Proposition (gluing): if M3 is a subprocess of M1 and M2, so are M1, M2 of the pushout."""
    po = catmdp.pushout(*span)
    for leg in po.legs:
        assert leg.is_subprocess()


@given(cs.zigzags())
def test_zigzag_colimit_equals_iterated_pushouts(Z):
    C = Z.composite()
    Ci, legs_i = Z.composite_iterated()
    w = Z.canonical_iso()
    assert w.is_injective() and w.is_surjective()
    w.check()
    for leg, leg_i in zip(C.legs, legs_i):
        assert (w @ leg).same_maps(leg_i)
    # the inverse is a morphism too (w is an isomorphism of MDPs)
    inv_f = np.empty_like(w.f)
    inv_f[w.f] = np.arange(len(w.f))
    inv_g = np.empty_like(w.g)
    inv_g[w.g] = np.arange(len(w.g))
    catmdp.Morphism(Ci, C.apex, inv_f, inv_g).check()


@given(cs.mdps(), st.data())
def test_puncture_yields_a_full_subprocess(M, data):
    n = data.draw(cs.subprocesses(M))
    n_full, incl = catmdp.puncture(M, n)
    assert n_full.is_subprocess() and n_full.is_full() and incl.is_subprocess()
    assert (incl @ n_full).same_maps(n)
    # a canonical subprocess is full iff nothing was removed
    assert n.is_full() == (incl.source.n_actions == M.n_actions)


@given(cs.mdps(), st.data())
def test_coequalizer_of_a_pair_with_a_quotient(M, data):
    """Coequalize m and m' = (two morphisms N -> M that differ); universal property via
    a map that already equalizes them."""
    e = data.draw(cs.extension_of(M))
    X = e.target
    # two copies of M inside X + X, glued by the coequalizer back into one
    cp = catmdp.coproduct(X, X)
    i0, i1 = cp.legs
    ce = catmdp.coequalizer(e.then(i0), e.then(i1))
    (q,) = ce.legs
    q.check()
    assert (q @ i0 @ e).same_maps(q @ i1 @ e)
    # the fold map X + X -> X equalizes them; it factors uniquely through q
    fold = cp.universal(catmdp.identity(X), catmdp.identity(X))
    w = ce.universal(fold)
    assert (w @ q).same_maps(fold)


@given(st.lists(cs.mdps(min_states=0, max_states=3), max_size=3), st.data())
def test_coproduct_universal(ms, data):
    cp = catmdp.coproduct(*ms)
    assert cp.apex.n_states == sum(M.n_states for M in ms)
    for leg in cp.legs:
        assert leg.is_subprocess() and leg.is_full()
    maps = [catmdp.terminal(M, rewards=cs.REWARDS) for M in ms]
    if ms:
        w = cp.universal(*maps)
        for leg, m in zip(cp.legs, maps):
            assert (w @ leg).same_maps(m)
