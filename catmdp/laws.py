"""Every law and theorem of the paper as a checkable property over generated cases.

Each ``Law`` pairs a hypothesis strategy with a check that raises ``AssertionError``
on a counterexample.  ``property_tests/`` runs them under pytest; ``catmdp verify
--laws`` runs them with ``run_laws`` and prints a table (cases tried, counterexamples,
the smallest one found, time).  A law marked ``expected_false`` is a statement of the
paper that is false as written: the search is expected to find a counterexample
(see docs/paper_errata.md).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction

import numpy as np
from hypothesis import strategies as st

from . import strategies as cs
from .colimit import coequalizer, coproduct, pushout
from .errors import ColimitError, FactorizationError, MorphismError
from .mdp import MDP, point_mdp
from .morphism import Morphism, identity, initial, terminal
from .subprocess import closed_actions, factor, puncture, subprocess


@dataclass(frozen=True)
class Law:
    name: str
    statement: str
    strategy: st.SearchStrategy
    check: Callable
    expected_false: bool = False


def _require(cond: bool, message: str):
    if not cond:
        raise AssertionError(message)


# ---------------------------------------------------------------- strategies


@st.composite
def chains(draw):
    """A composable chain A -f-> B -g-> C -h-> D of random morphisms."""
    D = draw(cs.mdps(max_states=4))
    h = draw(cs.morphism_into(D, max_states=4))
    g = draw(cs.morphism_into(h.source, max_states=4))
    f = draw(cs.morphism_into(g.source, max_states=4))
    return f, g, h


@st.composite
def broken_morphisms(draw):
    """(a morphism m, a copy of m with one condition broken, the condition's name)."""
    M2 = draw(cs.mdps(min_states=2, min_actions=1))
    m = draw(cs.morphism_into(M2, min_actions=1))
    M1 = m.source
    a = draw(st.integers(0, M1.n_actions - 1))
    other = np.flatnonzero(M2.psi != M2.psi[m.g[a]])
    kinds = ["R", "T"] + (["psi"] if len(other) else [])
    kind = draw(st.sampled_from(kinds))
    if kind == "R":
        R = list(M2.R_exact)
        R[m.g[a]] = R[m.g[a]] + Fraction(1, 7)
        M2b = MDP.from_exact(M2.n_states, M2.psi, M2.T_num_csr, M2.T_den, R)
        return m, Morphism(M1, M2b, m.f, m.g), "R"
    if kind == "T":
        s = int(M1.T.indices[M1.T.indptr[a]])  # a successor of a
        f = m.f.copy()
        f[s] = (f[s] + 1) % M2.n_states
        return m, Morphism(M1, M2, f, m.g), "T"
    g = m.g.copy()
    g[a] = other[0]
    return m, Morphism(M1, M2, m.f, g), "psi"


@st.composite
def pushouts_with_cocone(draw):
    """A span, its pushout, and another cocone (the legs followed by a random q)."""
    m1, m2 = draw(cs.spans())
    po = pushout(m1, m2)
    q = draw(cs.morphism_from(po.apex))
    return m1, m2, po, q


@st.composite
def subprocess_cases(draw):
    M = draw(cs.mdps())
    return M, draw(cs.subprocesses(M))


@st.composite
def mask_cases(draw, min_states=1):
    M = draw(cs.mdps(min_states=min_states))
    mask = np.array(draw(st.lists(st.booleans(), min_size=M.n_states, max_size=M.n_states)), dtype=bool)
    return M, mask


@st.composite
def terminal_cases(draw):
    M = draw(cs.mdps())
    t = terminal(M)
    g = draw(st.lists(st.integers(0, max(t.target.n_actions - 1, 0)), min_size=M.n_actions,
                      max_size=M.n_actions))
    return M, np.asarray(g, dtype=np.int64)


@st.composite
def coequalizer_cases(draw):
    M = draw(cs.mdps(max_states=4))
    return draw(cs.extension_of(M))


# ---------------------------------------------------------------- checks


def _identity_assoc(chain):
    f, g, h = chain
    for m in chain:
        _require((identity(m.target) @ m).same_maps(m), "id . m != m")
        _require((m @ identity(m.source)).same_maps(m), "m . id != m")
    left, right = (h @ g) @ f, h @ (g @ f)
    _require(left.same_maps(right), "(h g) f != h (g f)")
    _require(left.is_morphism(), "a composite of morphisms is not a morphism")


def _broken_rejected(case):
    m, b, cond = case
    _require(m.is_morphism(), "a generated morphism fails its check")
    vs = b.violations()
    _require(bool(vs), f"a morphism with a broken {cond} condition passes its check")
    try:
        b.check()
    except MorphismError as exc:
        _require(bool(exc.violations), "MorphismError without violations")
    else:
        raise AssertionError("check() did not raise")


def _terminal_unique(case):
    M, g = case
    t = terminal(M)
    _require(t.is_morphism(), "terminal(M) is not a morphism")
    other = Morphism(M, t.target, np.zeros(M.n_states, dtype=np.int64), g)
    _require(other.is_morphism() == np.array_equal(g, t.g),
             "a second morphism M -> pt_V exists, or the terminal one is rejected")


def _paper_pt_terminal(M):
    """The paper: every MDP has a (unique) morphism to pt. False once rewards differ."""
    pt = point_mdp([0])
    only = Morphism(M, pt, np.zeros(M.n_states, np.int64), np.zeros(M.n_actions, np.int64))
    _require(only.is_morphism(), f"no morphism {M!r} -> pt: the rewards {sorted(set(M.R_exact))} "
             "are not all 0")


def _initial(M):
    i = initial(M)
    _require(i.is_morphism() and i.source.n_states == 0, "empty MDP is not initial")


def _factorization(case):
    M, n = case
    canon = subprocess(M, n.f)
    _require(n.is_subprocess() and canon.is_subprocess(), "not a subprocess")
    h = factor(n, canon)
    _require(h.is_morphism() and h.is_injective(), "the factor is not a subprocess")
    _require((canon @ h).same_maps(n), "canon . h != n")


def _factorization_fails(case):
    M, mask = case
    if mask.all():
        return
    try:
        factor(identity(M), subprocess(M, mask))
    except FactorizationError:
        return
    raise AssertionError("id_M factored through a proper subprocess")


def _maximal(case):
    M, mask = case
    n = subprocess(M, mask)
    _require(set(n.g.tolist()) == set(np.flatnonzero(closed_actions(M, mask)).tolist()),
             "canonical actions differ from psi^-1(S1) cap T^-1(P_S1)")
    _require(n.is_subprocess(), "canonical subprocess is not a subprocess")


def _pushout_universal(case):
    m1, m2, po, q = case
    a, b = po.legs
    _require(a.is_morphism() and b.is_morphism(), "a leg is not a morphism")
    _require((a @ m1).same_maps(b @ m2), "the pushout square does not commute")
    w = po.universal(a.then(q), b.then(q))
    _require(w.is_morphism(), "mediating map is not a morphism")
    _require(w.same_maps(q), "mediating map is not unique")
    _require((w @ a).same_maps(a.then(q)) and (w @ b).same_maps(b.then(q)), "w . leg != cocone")


def _pushout_rejects_noncocone(case):
    m1, m2, po, q = case
    a, b = po.legs
    if m1.source.n_states == 0 or q.target.n_states < 2:
        return
    f = q.f[a.f].copy()
    s = int(m1.f[0])
    f[s] = (f[s] + 1) % q.target.n_states
    bad = Morphism(a.source, q.target, f, q.g[a.g])
    try:
        po.universal(bad, b.then(q))
    except ColimitError:
        return
    raise AssertionError("a non-commuting cocone was accepted")


def _pushout_rejects_nonmorphism(case):
    _, b, _ = case
    try:
        pushout(b, identity(b.source))
    except ColimitError:
        return
    raise AssertionError("pushout of a non-morphism was accepted")


def _gluing(span):
    po = pushout(*span)
    _require(all(leg.is_subprocess() for leg in po.legs), "a leg of a pushout of subprocesses is "
             "not a subprocess")


def _zigzag_colimit(Z):
    C = Z.composite()
    Ci, legs_i = Z.composite_iterated()
    w = Z.canonical_iso()
    _require(w.is_injective() and w.is_surjective() and w.is_morphism(), "not an isomorphism")
    for leg, leg_i in zip(C.legs, legs_i):
        _require((w @ leg).same_maps(leg_i), "the isomorphism does not commute with the legs")
    inv_f = np.empty_like(w.f)
    inv_f[w.f] = np.arange(len(w.f))
    inv_g = np.empty_like(w.g)
    inv_g[w.g] = np.arange(len(w.g))
    _require(Morphism(Ci, C.apex, inv_f, inv_g).is_morphism(), "the inverse is not a morphism")


def _puncture(case):
    M, n = case
    n_full, incl = puncture(M, n)
    _require(n_full.is_subprocess() and n_full.is_full() and incl.is_subprocess(), "not full")
    _require((incl @ n_full).same_maps(n), "incl . n_full != n")


def _coequalizer(e):
    X = e.target
    cp = coproduct(X, X)
    i0, i1 = cp.legs
    ce = coequalizer(e.then(i0), e.then(i1))
    (q,) = ce.legs
    _require(q.is_morphism(), "coequalizer map is not a morphism")
    _require((q @ i0 @ e).same_maps(q @ i1 @ e), "q does not coequalize")
    fold = cp.universal(identity(X), identity(X))
    w = ce.universal(fold)
    _require((w @ q).same_maps(fold), "fold does not factor through the coequalizer")


def _coproduct(ms):
    cp = coproduct(*ms)
    _require(cp.apex.n_states == sum(M.n_states for M in ms), "wrong size")
    _require(all(leg.is_subprocess() and leg.is_full() for leg in cp.legs), "injections not full")
    if ms:
        maps = [terminal(M, rewards=cs.REWARDS) for M in ms]
        w = cp.universal(*maps)
        _require(all((w @ leg).same_maps(m) for leg, m in zip(cp.legs, maps)), "not universal")


CATEGORY_LAWS: list[Law] = [
    Law("morphism check", "generated morphisms pass; one broken condition is caught",
        broken_morphisms(), _broken_rejected),
    Law("identity and associativity", "id . m = m = m . id; (h g) f = h (g f)", chains(), _identity_assoc),
    Law("terminal object", "M -> pt_V exists and is unique", terminal_cases(), _terminal_unique),
    Law("paper: pt is terminal", "every MDP has a morphism to the one-action pt",
        cs.mdps(min_actions=1), _paper_pt_terminal, expected_false=True),
    Law("initial object", "the empty MDP maps uniquely into every MDP", cs.mdps(min_states=0), _initial),
    Law("subprocess factorization", "a subprocess on S1 factors uniquely through the canonical one",
        subprocess_cases(), _factorization),
    Law("factorization fails outside", "id_M does not factor through a proper subprocess",
        mask_cases(min_states=2), _factorization_fails),
    Law("canonical subprocess", "A1 = psi^-1(S1) cap T^-1(P_S1) is a subprocess", mask_cases(), _maximal),
    Law("pushout universal property", "square commutes; mediating map exists, is a morphism, unique",
        pushouts_with_cocone(), _pushout_universal),
    Law("pushout rejects non-cocones", "a non-commuting cocone is refused", pushouts_with_cocone(),
        _pushout_rejects_noncocone),
    Law("pushout rejects non-morphisms", "a span with a broken map is refused", broken_morphisms(),
        _pushout_rejects_nonmorphism),
    Law("gluing", "subprocess legs stay subprocesses (Proposition)", cs.spans(injective=True), _gluing),
    Law("zig-zag colimit = iterated pushouts", "one colimit is canonically isomorphic to C_n",
        cs.zigzags(), _zigzag_colimit),
    Law("puncture", "puncturing yields a full subprocess", subprocess_cases(), _puncture),
    Law("coequalizer", "coequalizes and is universal", coequalizer_cases(), _coequalizer),
    Law("coproduct", "injections are full subprocesses; universal",
        st.lists(cs.mdps(min_states=0, max_states=3), max_size=3), _coproduct),
]


def all_laws() -> list[Law]:
    """The category laws plus the Theorem 3 laws (which need the solvers)."""
    from .theorem3 import THEOREM3_LAWS
    return CATEGORY_LAWS + THEOREM3_LAWS


def violates(law: Law, x) -> bool:
    """True when the generated case x is a counterexample to the law."""
    try:
        law.check(x)
    except AssertionError:
        return True
    return False


def find_counterexample(law: Law, max_examples: int = 2000):
    """The smallest counterexample hypothesis finds (it shrinks the first one), or None."""
    from hypothesis import find, settings
    from hypothesis.errors import NoSuchExample

    try:
        return find(law.strategy, lambda x: violates(law, x),
                    settings=settings(max_examples=max_examples, database=None, deadline=None))
    except NoSuchExample:
        return None


@dataclass(frozen=True)
class LawResult:
    law: Law
    cases: int
    counterexamples: int
    smallest: str
    seconds: float


def run_law(law: Law, cases: int, seed: int | None = 0) -> LawResult:
    """Search ``cases`` generated cases for a counterexample; hypothesis shrinks the
    first one found to a smallest one, which is reported."""
    from hypothesis import HealthCheck, given, settings
    from hypothesis import seed as hseed

    tried = [0]
    failing: list = []

    @settings(max_examples=cases, deadline=None, database=None,
              suppress_health_check=list(HealthCheck), print_blob=False)
    @given(law.strategy)
    def run(x):
        tried[0] += 1
        try:
            law.check(x)
        except AssertionError as exc:
            failing.append((x, str(exc)))
            raise

    if seed is not None:
        run = hseed(seed)(run)
    t0 = time.perf_counter()
    try:
        run()
        found = 0
    except AssertionError:
        found = 1
    dt = time.perf_counter() - t0
    smallest = ""
    if failing:
        x, msg = failing[-1]
        smallest = f"{msg} | {describe(x)}"
    return LawResult(law, tried[0], found, smallest, dt)


def describe(x) -> str:
    """A short text of a generated case (MDPs as their dict form)."""
    if isinstance(x, MDP):
        return str(x.to_dict())
    if isinstance(x, Morphism):
        return f"f={x.f.tolist()} g={x.g.tolist()} from {describe(x.source)} to {describe(x.target)}"
    if isinstance(x, (tuple, list)):
        return "(" + "; ".join(describe(y) for y in x) + ")"
    if hasattr(x, "components"):
        return "ZigZag(" + "; ".join(describe(M) for M in x.components) + ")"
    return repr(x)


def run_laws(cases: int = 100, seed: int | None = 0, laws: list[Law] | None = None,
             progress: Callable | None = None) -> list[LawResult]:
    out = []
    for law in laws or all_laws():
        r = run_law(law, cases, seed)
        out.append(r)
        if progress:
            progress(r)
    return out
