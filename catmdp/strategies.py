"""Hypothesis strategies for finite MDPs, morphisms, subprocesses, spans and zig-zags.

Exported for users who verify category laws with property-based tests.  Everything
generated is exact (rational) unless ``exact=False``, and every generated morphism is
a genuine morphism by construction:
- ``morphism_into(M2)`` builds a source M1 and m: M1 -> M2 by choosing f, picking for
  each new action a target action whose support lies in f's image, and splitting each
  target probability among the preimages of its successor (any f, g: neither injective
  nor surjective in general);
- ``extension_of(N)`` adds states and actions to N (an injective, usually non-full
  morphism N -> M), and ``quotient_of(M)`` identifies states by a random partition and
  actions with equal state class, pushforward and reward (a surjective morphism);
  ``morphism_from(N)`` composes the two.
"""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import scipy.sparse as sp
from hypothesis import strategies as st

from .mdp import MDP, pushforward
from .morphism import Morphism
from .subprocess import closed_actions, factor, inclusion, puncture, subprocess
from .zigzag import ZigZag

REWARDS = (0, 1, 2, Fraction(1, 2), -1)
"""Reward values drawn by default: few, so that equal rewards (and merges) are common."""


def _build(n_states, psi, rows, rewards, exact=True) -> MDP:
    """MDP from rows given as {state: Fraction} dicts."""
    n_actions = len(psi)
    indptr = np.zeros(n_actions + 1, dtype=np.int64)
    idx, num, den = [], [], np.ones(n_actions, dtype=np.int64)
    for a, row in enumerate(rows):
        d = int(np.lcm.reduce([int(p.denominator) for p in row.values()] or [1]))
        den[a] = d
        for c in sorted(row):
            if row[c]:
                idx.append(c)
                num.append(int(row[c] * d))
        indptr[a + 1] = len(idx)
    T = sp.csr_array((np.asarray(num, dtype=np.int64), np.asarray(idx, dtype=np.int64), indptr),
                     shape=(n_actions, n_states))
    M = MDP.from_exact(n_states, np.asarray(psi, dtype=np.int64), T, den, list(rewards))
    return M if exact else M.to_float()


@st.composite
def distributions(draw, n_states: int, max_support: int = 3, max_weight: int = 4):
    """A distribution {state: Fraction} on range(n_states) with integer weights."""
    k = draw(st.integers(1, min(max_support, n_states)))
    support = draw(st.lists(st.integers(0, n_states - 1), min_size=k, max_size=k, unique=True))
    weights = draw(st.lists(st.integers(1, max_weight), min_size=k, max_size=k))
    total = sum(weights)
    return {s: Fraction(w, total) for s, w in zip(support, weights)}


@st.composite
def mdps(draw, min_states: int = 1, max_states: int = 5, max_actions: int = 8,
         rewards=REWARDS, exact: bool = True, min_actions: int = 0) -> MDP:
    """A random finite MDP; some states may have no actions."""
    n = draw(st.integers(min_states, max_states))
    if n == 0:
        return _build(0, [], [], [], exact)
    n_actions = draw(st.integers(min_actions, max_actions))
    psi = draw(st.lists(st.integers(0, n - 1), min_size=n_actions, max_size=n_actions))
    rows = [draw(distributions(n)) for _ in psi]
    rs = draw(st.lists(st.sampled_from(rewards), min_size=n_actions, max_size=n_actions))
    return _build(n, sorted(psi), rows, rs, exact)


def _rows(M: MDP) -> list[dict]:
    out = []
    for a in range(M.n_actions):
        lo, hi = M.T.indptr[a], M.T.indptr[a + 1]
        out.append({int(c): Fraction(int(x), int(M.T_den[a]))
                    for c, x in zip(M.T.indices[lo:hi], M.T_num[lo:hi])})
    return out


@st.composite
def morphism_into(draw, M2: MDP, max_states: int = 6, max_actions: int = 8,
                  min_actions: int = 0) -> Morphism:
    """A random morphism m: M1 -> M2 with a new source M1 (M2 exact); at least
    ``min_actions`` actions when M2 has any (then f hits the state of one of them)."""
    if M2.n_states == 0:
        return Morphism(_build(0, [], [], []), M2, np.zeros(0, np.int64), np.zeros(0, np.int64))
    n1 = draw(st.integers(1, max_states))
    f = np.array(draw(st.lists(st.integers(0, M2.n_states - 1), min_size=n1, max_size=n1)), dtype=np.int64)
    if min_actions and M2.n_actions:
        # make sure one action of M2 is available: hit its state and its support
        a2 = draw(st.integers(0, M2.n_actions - 1))
        need = np.concatenate([[M2.psi[a2]], M2.T.indices[M2.T.indptr[a2]:M2.T.indptr[a2 + 1]]])
        f = np.concatenate([f, need]).astype(np.int64)
        n1 = len(f)
    image = np.zeros(M2.n_states, dtype=bool)
    image[f] = True
    allowed = np.flatnonzero(closed_actions(M2, image))
    rows2 = _rows(M2)
    pre = {int(t): np.flatnonzero(f == t).tolist() for t in np.flatnonzero(image)}
    psi, rows, g, rs = [], [], [], []
    if len(allowed):
        n_act = draw(st.integers(min(min_actions, max_actions), max_actions))
        for _ in range(n_act):
            a2 = int(draw(st.sampled_from(allowed.tolist())))
            s1 = draw(st.sampled_from(pre[int(M2.psi[a2])]))
            row: dict[int, Fraction] = {}
            for t, p in rows2[a2].items():
                ks = pre[t]
                w = draw(st.lists(st.integers(1, 3), min_size=len(ks), max_size=len(ks)))
                for s, wk in zip(ks, w):
                    row[s] = row.get(s, 0) + p * Fraction(wk, sum(w))
            psi.append(s1)
            rows.append(row)
            g.append(a2)
            rs.append(M2.R_exact[a2])
    order = np.argsort(np.asarray(psi, dtype=np.int64), kind="stable")
    M1 = _build(n1, [psi[i] for i in order], [rows[i] for i in order], [rs[i] for i in order])
    return Morphism(M1, M2, f, np.asarray([g[i] for i in order], dtype=np.int64))


@st.composite
def extension_of(draw, N: MDP, max_new_states: int = 3, max_new_actions: int = 4) -> Morphism:
    """An injective morphism N -> M: N plus new states and new actions (anywhere)."""
    k = draw(st.integers(0, max_new_states))
    n = N.n_states + k
    if n == 0:
        return Morphism(N, N, np.zeros(0, np.int64), np.zeros(0, np.int64))
    new_a = draw(st.integers(0, max_new_actions))
    psi = list(N.psi.tolist()) + draw(st.lists(st.integers(0, n - 1), min_size=new_a, max_size=new_a))
    rows = _rows(N) + [draw(distributions(n)) for _ in range(new_a)]
    rs = list(N.R_exact) + draw(st.lists(st.sampled_from(REWARDS), min_size=new_a, max_size=new_a))
    order = np.argsort(np.asarray(psi, dtype=np.int64), kind="stable")
    M = _build(n, [psi[i] for i in order], [rows[i] for i in order], [rs[i] for i in order])
    pos = np.empty(len(order), dtype=np.int64)
    pos[order] = np.arange(len(order))
    return Morphism(N, M, np.arange(N.n_states), pos[: N.n_actions])


@st.composite
def quotient_of(draw, M: MDP, merge_actions: bool | None = None) -> Morphism:
    """A surjective morphism M -> Q: a random state partition; actions with equal state
    class, pushforward and reward are identified (or none are, if merge_actions=False)."""
    if M.n_states == 0:
        return Morphism(M, M, np.zeros(0, np.int64), np.zeros(0, np.int64))
    labels = draw(st.lists(st.integers(0, M.n_states - 1), min_size=M.n_states, max_size=M.n_states))
    _, c = np.unique(np.asarray(labels), return_inverse=True)
    c = c.astype(np.int64).ravel()
    k = int(c.max()) + 1
    P, den = pushforward(M, c, k)
    merge = draw(st.booleans()) if merge_actions is None else merge_actions
    keys: dict[tuple, int] = {}
    g: list[int] = []
    reps: list[int] = []
    for a in range(M.n_actions):
        lo, hi = P.indptr[a], P.indptr[a + 1]
        key: tuple = (int(c[M.psi[a]]), int(den[a]), tuple(P.indices[lo:hi].tolist()),
               tuple(P.data[lo:hi].tolist()), M.R_exact[a])
        if not merge:
            key = (a,)
        if key not in keys:
            keys[key] = len(reps)
            reps.append(a)
        g.append(keys[key])
    reps_arr = np.asarray(reps, dtype=np.int64)
    psi = c[M.psi[reps_arr]] if len(reps) else np.zeros(0, np.int64)
    order = np.argsort(psi, kind="stable")
    pos = np.empty(len(order), dtype=np.int64)
    pos[order] = np.arange(len(order))
    rows = []
    for a in reps_arr[order]:
        lo, hi = P.indptr[a], P.indptr[a + 1]
        rows.append({int(t): Fraction(int(x), int(den[a])) for t, x in zip(P.indices[lo:hi], P.data[lo:hi])})
    Q = _build(k, psi[order], rows, M.R_exact[reps_arr[order]] if len(reps) else [])
    return Morphism(M, Q, c, pos[np.asarray(g, dtype=np.int64)] if g else np.zeros(0, np.int64))


@st.composite
def morphism_from(draw, N: MDP) -> Morphism:
    """A random morphism out of N: an extension followed by a quotient."""
    e = draw(extension_of(N))
    q = draw(quotient_of(e.target))
    return e.then(q)


@st.composite
def subprocesses(draw, M: MDP, maximal: bool | None = None, full: bool = False) -> Morphism:
    """A subprocess N -> M on a random state subset: the canonical one, or (maximal=False)
    one with some of its actions dropped; ``full=True`` makes it full by keeping only
    closed sets whose every action stays inside."""
    if M.n_states == 0:
        return subprocess(M, np.zeros(0, dtype=np.int64))
    mask = np.array(draw(st.lists(st.booleans(), min_size=M.n_states, max_size=M.n_states)))
    if full:
        # grow the set until closed under all its actions' supports: then canonical = full
        while True:
            inside = mask[M.psi]
            reach = np.zeros(M.n_states, dtype=bool)
            rows = np.repeat(np.arange(M.n_actions), np.diff(M.T.indptr))
            reach[M.T.indices[inside[rows]]] = True
            new = mask | reach
            if np.array_equal(new, mask):
                break
            mask = new
    n = subprocess(M, mask)
    keep_all = maximal if maximal is not None else draw(st.booleans())
    if keep_all or full or n.source.n_actions == 0:
        return n
    keep = np.array(draw(st.lists(st.booleans(), min_size=n.source.n_actions,
                                  max_size=n.source.n_actions)))
    return inclusion(n.source, keep).then(n)


@st.composite
def spans(draw, injective: bool = False):
    """A span (m1: N -> M1, m2: N -> M2); with ``injective`` both legs are subprocesses."""
    N = draw(mdps(max_states=4, max_actions=5))
    if injective:
        return draw(extension_of(N)), draw(extension_of(N))
    return draw(morphism_from(N)), draw(morphism_from(N))


@st.composite
def zigzags(draw, max_components: int = 3, forward_moving: bool | None = None,
            max_states: int = 4) -> ZigZag:
    """A zig-zag M_0 <- N_0 -> M_1 <- ... -> M_n; each M_{i+1} extends N_i (optionally
    quotiented).  ``forward_moving=True`` makes every N_i full in M_i by puncturing M_i
    (removing the actions that leave N_i), with N_i chosen away from N_{i-1}'s image so
    that N_{i-1} -> M_i still factors through the punctured M_i."""
    k = draw(st.integers(1, max_components))
    comps = [draw(mdps(min_states=1, max_states=max_states, max_actions=6))]
    ifs: list[tuple[Morphism, Morphism]] = []
    fm = draw(st.booleans()) if forward_moving is None else forward_moving
    for _ in range(k - 1):
        M = comps[-1]
        if fm:
            mask = np.array(draw(st.lists(st.booleans(), min_size=M.n_states, max_size=M.n_states)),
                            dtype=bool)
            if ifs:
                mask[ifs[-1][1].f] = False
            left, incl = puncture(M, subprocess(M, mask))
            if ifs:
                ifs[-1] = (ifs[-1][0], factor(ifs[-1][1], incl))
            comps[-1] = incl.source
        else:
            left = draw(subprocesses(M))
        right = draw(extension_of(left.source)) if draw(st.booleans()) else draw(morphism_from(left.source))
        comps.append(right.target)
        ifs.append((left, right))
    return ZigZag(comps, ifs)
