"""Reduce: the coarsest homomorphic quotient of an MDP (strong probabilistic bisimulation).

Why homomorphisms and not arbitrary surjective morphisms.  In the paper's category a
morphism need not be onto the actions available at each state, so the coarsest quotient
by *surjective morphisms* is trivial: ``terminal(M)``, all states to one point and actions
identified by reward.  It does not preserve optimal values (docs/reduce_reuse_recycle.md
has the two-state example).  ``minimize`` therefore returns the coarsest quotient by MDP
homomorphisms in the sense of Ravindran and Barto (``Morphism.is_homomorphism``:
surjective on states and, at each state s, onto the actions at f(s)):

* states s ~ s' iff for every action at s there is an action at s' with equal reward and
  equal distribution over blocks, and vice versa;
* actions a ~ a' iff psi(a) ~ psi(a'), R(a) = R(a') and T(a), T(a') agree on blocks.

These preserve v*: v*_M = v*_{M_min} . f, and optimal policies lift (``lift_policy``).

Algorithm: signature partition refinement, vectorized (no Python loop per state or
action).  An action's signature mixes its reward id with an exact *linear* fingerprint
of its block distribution, F(a) = den(a)^-1 * sum_e num_e * r[block(col_e)] (mod p), two
31-bit primes p, random r per block id: independent of summation order, and equal
distributions have equal fingerprints.  A state's signature is an order-free hash of the
*set* of its action signatures (duplicates removed by one sort over (state, signature)
pairs).  Rounds are incremental: block ids are stable (states whose signature did not
change keep their block's id), so a round re-fingerprints only the actions with a
successor that changed block and re-signs only their states; it stops when nothing
changes.  Cost: first round O(nnz + |A| log |A|), later rounds O(d log d) with d the
transitions into the states that moved; at most |S| rounds (in practice the depth at
which states are first distinguished, about the diameter on a grid world); worst case
O(|S| (nnz + |A| log |A|)).  Fingerprints can collide (probability about
(|A|^2 + |S|^2) / 2^62 per round), which can only make the partition coarser; the result
is therefore verified exactly (``is_morphism`` and the homomorphism condition, O(nnz))
and recomputed with fresh random numbers if it fails, so the returned quotient is always
the coarsest homomorphic one (a Las Vegas algorithm).

Float MDPs: each stored probability is converted once to an integer number of units of
2^-60, so every pushforward sum is an exact integer sum, independent of summation order;
each pushed-forward block probability (and each reward) is then rounded to the grid of
width ``atol`` before fingerprinting.  Merged actions differ by less than atol per block
probability and per reward, so ``check(atol)`` passes.  Limitation: two values that
differ by rounding noise but straddle a grid boundary (j + 1/2) atol are separated (a
finer quotient than intended, still a valid homomorphic quotient); "bisimilar within
atol" is not transitive, so the result is the exact coarsest quotient of the rounded
MDP, not a coarsest quotient up to atol (there is none in general).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .errors import FactorizationError, MorphismError
from .mdp import ATOL, MDP, pushforward
from .morphism import Morphism

_PRIMES = (2147483647, 2147483629, 2147483587, 2147483579, 2147483563, 2147483549)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
MAX_TRIES = 3
FINE = float(2**60)
"""Float MDPs: probabilities are summed exactly as integers in units of 2^-60."""


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64 finalizer, elementwise on uint64 (wrapping arithmetic)."""
    x = np.asarray(x).astype(np.uint64, copy=True)
    x ^= x >> np.uint64(30)
    x *= _M1
    x ^= x >> np.uint64(27)
    x *= _M2
    x ^= x >> np.uint64(31)
    return x


def _powmod(base: np.ndarray, e: int, p: int) -> np.ndarray:
    """base**e mod p elementwise, p < 2^31 so that products fit in int64."""
    base = np.asarray(base, dtype=np.int64) % p
    if np.all(base == 1):
        return base
    out = np.ones_like(base)
    while e:
        if e & 1:
            out = (out * base) % p
        base = (base * base) % p
        e >>= 1
    return out


class _Rows:
    """Integer form of T used by the refinement: numerators, their residues, inverse dens."""

    def __init__(self, M: MDP, atol: float):
        T = M.T
        self.indptr, self.indices = T.indptr, T.indices
        if M.is_exact:
            num, den = M.T_num, M.T_den
            values, self.reward_id = np.unique(M.R_exact, return_inverse=True) if M.n_actions else (
                np.zeros(0), np.zeros(0, dtype=np.int64))
        else:
            # exact integer sums on a fine dyadic grid (order-free), quantized after pushforward
            num = np.rint(T.data * FINE).astype(np.int64)
            den = np.ones(M.n_actions, dtype=np.int64)
            _, self.reward_id = np.unique(np.rint(M.R / atol), return_inverse=True)
        self.float_mode = not M.is_exact
        self.atol = atol
        self.reward_id = np.asarray(self.reward_id, dtype=np.int64).ravel()
        self.num, self.den = num, den


def _consts(rows: _Rows, seed: int, n_ids: int):
    """(prime, unused, inverse denominators mod p, random weight per block id) for two primes."""
    rng = np.random.default_rng(seed)
    ps = [_PRIMES[(2 * seed) % len(_PRIMES)], _PRIMES[(2 * seed + 1) % len(_PRIMES)]]
    return [(p, None, _powmod(rows.den, p - 2, p), rng.integers(1, p, size=n_ids, dtype=np.int64)) for p in ps]


def _take(starts: np.ndarray, lens: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Concatenated index ranges starts[r] : starts[r] + lens[r] for the given rows (vectorized,
    O(output) -- unlike recomputing np.diff(indptr) per call)."""
    st, ln = starts[rows], lens[rows]
    total = int(ln.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    offs = np.repeat(st - (np.cumsum(ln) - ln), ln)
    return np.arange(total, dtype=np.int64) + offs


def _state_sigs(M: MDP, states: np.ndarray, actsig: np.ndarray) -> np.ndarray:
    """Order-free hash of the *set* of action signatures at each given state."""
    salt = np.uint64(0x632BE59BD9B4E019)
    out = np.zeros(len(states), dtype=np.uint64)
    if len(states) == 0:
        return out
    pos = _take(M.action_starts, M.action_counts, states)
    acts = M.action_order[pos]
    seg = np.repeat(np.arange(len(states)), M.action_counts[states])
    sg = actsig[acts]
    order = np.lexsort((sg, seg))
    seg, sg = seg[order], sg[order]
    keep = np.ones(len(sg), dtype=bool)
    keep[1:] = (seg[1:] != seg[:-1]) | (sg[1:] != sg[:-1])
    seg, sg = seg[keep], _mix(sg[keep] + salt)
    if len(seg):
        first = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
        out[seg[first]] = np.add.reduceat(sg, first)
    return out


def _fingerprint_rows(rows: _Rows, acts: np.ndarray, block: np.ndarray, consts, lens) -> np.ndarray:
    """Fingerprint of f_* T(a) for the given actions, f = block.

    Exact MDPs: the linear form inv(den) * sum_e num_e r[f(col_e)] mod p (no grouping
    needed: it is linear in the distribution).  Float MDPs: the entries are first summed per
    (action, block) exactly as integers (units of 2^-60), each sum is rounded to the grid
    of width atol, and the linear form is taken of the rounded sums."""
    idx = _take(rows.indptr, lens, acts)
    cols = block[rows.indices[idx]]
    ln = lens[acts]
    num = rows.num[idx]
    seg = np.repeat(np.arange(len(acts), dtype=np.int64), ln)
    if rows.float_mode and len(idx):
        key = seg * (int(block.max()) + 1) + cols
        order = np.argsort(key)
        key, seg, cols, num = key[order], seg[order], cols[order], num[order]
        start = np.flatnonzero(np.r_[True, key[1:] != key[:-1]])
        sums = np.add.reduceat(num, start)
        num = np.rint(sums / (FINE * rows.atol)).astype(np.int64)
        seg, cols = seg[start], cols[start]
    out = np.zeros(len(acts), dtype=np.int64)
    nz_rows = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]]) if len(seg) else seg
    for p, _num_p, inv_den, r in consts:
        s = np.zeros(len(acts), dtype=np.int64)
        if len(seg):
            s[seg[nz_rows]] = np.add.reduceat(((num % p) * r[cols]) % p, nz_rows) % p
        out = out * p + (s * inv_den[acts]) % p
    return out


def _refine(M: MDP, rows: _Rows, seed: int):
    """Coarsest stable partition (up to fingerprint collisions), incrementally.

    Block ids are kept stable: when a block splits, the states whose signature did not
    change keep its id and the others get new ids (if all changed alike, the id is kept).
    Only actions with a successor that changed block are re-fingerprinted, and only their
    states re-signed, so a round costs O(edges into the states that moved), not O(nnz).
    Every member of a block has the block's signature ``bsig`` (clean states keep theirs).
    Returns (block per state, fingerprint per action, rounds).
    """
    n, na = M.n_states, M.n_actions
    if n == 0:
        return np.zeros(0, dtype=np.int64), np.zeros(na, dtype=np.int64), 0
    consts = _consts(rows, seed, n)
    rid_mix = _mix(rows.reward_id.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15))
    Tt = sp.csr_array((np.ones(len(rows.indices), dtype=np.int8), rows.indices, rows.indptr),
                      shape=(na, n)).T.tocsr()  # states x actions: predecessors
    lens = np.diff(rows.indptr)
    t_lens = np.diff(Tt.indptr)

    def fingerprint(acts: np.ndarray) -> np.ndarray:
        return _fingerprint_rows(rows, acts, block, consts, lens)

    block = np.zeros(n, dtype=np.int64)
    all_acts = np.arange(na, dtype=np.int64)
    F = fingerprint(all_acts)
    actsig = _mix(F.astype(np.uint64) ^ rid_mix)
    sig = _state_sigs(M, np.arange(n), actsig)
    _, block = np.unique(sig, return_inverse=True)
    block = np.asarray(block, dtype=np.int64).ravel()
    n_blocks = int(block.max()) + 1
    big = int(np.argmax(np.bincount(block)))  # the largest block gets id 0: it does not move
    block = np.where(block == big, 0, np.where(block == 0, big, block))
    bsig = np.zeros(n, dtype=np.uint64)
    bsig[block] = sig
    moved = np.flatnonzero(block != 0)
    rounds = 1
    while len(moved):
        rounds += 1
        amask = np.zeros(na, dtype=bool)
        amask[Tt.indices[_take(Tt.indptr, t_lens, moved)]] = True
        dacts = np.flatnonzero(amask)
        F[dacts] = fingerprint(dacts)
        actsig[dacts] = _mix(F[dacts].astype(np.uint64) ^ rid_mix[dacts])
        smask = np.zeros(n, dtype=bool)
        smask[M.psi[dacts]] = True
        dstates = np.flatnonzero(smask)
        new_sig = _state_sigs(M, dstates, actsig)
        b = block[dstates]
        changed = new_sig != bsig[b]
        cs, cb, csig = dstates[changed], b[changed], new_sig[changed]
        if len(cs) == 0:
            break
        # groups (old block, new signature) among the changed states
        order = np.lexsort((csig, cb))
        cs, cb, csig = cs[order], cb[order], csig[order]
        start = np.r_[True, (cb[1:] != cb[:-1]) | (csig[1:] != csig[:-1])]
        gid = np.cumsum(start) - 1
        gfirst = np.flatnonzero(start)
        gsize = np.diff(np.r_[gfirst, len(cs)])
        gblock, gsig = cb[gfirst], csig[gfirst]
        bsize = np.bincount(block, minlength=n_blocks)
        changed_per_block = np.bincount(gblock, weights=gsize, minlength=n_blocks).astype(np.int64)
        # a block all of whose members changed keeps its id for its first group
        # (the largest such group, so that as few states as possible change id)
        keeps = np.zeros(len(gfirst), dtype=bool)
        emptied = changed_per_block[gblock] == bsize[gblock]
        by_size = np.lexsort((-gsize, gblock))
        first_of_block = np.r_[True, gblock[by_size][1:] != gblock[by_size][:-1]]
        keeps[by_size[first_of_block]] = True
        keeps &= emptied
        new_ids = np.full(len(gfirst), -1, dtype=np.int64)
        new_ids[keeps] = gblock[keeps]
        fresh = ~keeps
        new_ids[fresh] = n_blocks + np.arange(int(fresh.sum()))
        n_blocks += int(fresh.sum())
        bsig[new_ids] = gsig
        block[cs] = new_ids[gid]
        moved = cs[fresh[gid]]
    return block, F, rounds


def _canonical(labels: np.ndarray, n_labels: int | None = None) -> tuple[np.ndarray, int]:
    """Renumber class labels (ints >= 0) by their smallest member (deterministic output), O(n)."""
    if len(labels) == 0:
        return np.zeros(0, dtype=np.int64), 0
    labels = np.asarray(labels, dtype=np.int64)
    if n_labels is None:
        n_labels = int(labels.max()) + 1
    first = np.full(n_labels, len(labels), dtype=np.int64)
    np.minimum.at(first, labels, np.arange(len(labels), dtype=np.int64))
    used = np.flatnonzero(first < len(labels))
    rank = np.full(n_labels, -1, dtype=np.int64)
    rank[used[np.argsort(first[used], kind="stable")]] = np.arange(len(used))
    return rank[labels], len(used)


def _action_classes(M: MDP, rows: _Rows, block: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, int]:
    """Actions with equal (block of psi, reward, block-distribution fingerprint), hashed to
    one uint64 key (collisions are caught by the verification in ``minimize``)."""
    if M.n_actions == 0:
        return np.zeros(0, dtype=np.int64), 0
    key = _mix(_mix(block[M.psi].astype(np.uint64)) ^ _mix(rows.reward_id.astype(np.uint64) + np.uint64(7))
               ^ F.astype(np.uint64))
    order = np.argsort(key)
    ks = key[order]
    start = np.r_[True, ks[1:] != ks[:-1]]
    lab = np.empty(len(key), dtype=np.int64)
    lab[order] = np.cumsum(start) - 1
    return _canonical(lab, int(start.sum()))


def _build_quotient(M: MDP, block: np.ndarray, n_blocks: int, g: np.ndarray, n_cls: int) -> Morphism:
    reps = np.full(n_cls, M.n_actions, dtype=np.int64)
    if n_cls:
        np.minimum.at(reps, g, np.arange(M.n_actions, dtype=np.int64))
    psi_t = block[M.psi[reps]]
    if M.is_exact:
        num, den = pushforward(M, block, n_blocks, reps)
        Q = MDP.from_exact(n_blocks, psi_t, num, den, M.R_exact[reps])
    else:
        P = pushforward(M, block, n_blocks, reps)
        Q = MDP.from_arrays(n_blocks, psi_t, P, M.R[reps])
    return Morphism(M, Q, block, g)


def _not_locally_onto(m: Morphism) -> np.ndarray:
    """States s of the source where g is not onto the target actions at f(s)
    (the condition of ``Morphism.is_homomorphism``, with a sort instead of a hash unique)."""
    M1, M2 = m.source, m.target
    k = max(1, M2.n_actions)
    pairs = np.sort(M1.psi * k + m.g)
    if len(pairs):
        pairs = pairs[np.r_[True, pairs[1:] != pairs[:-1]]]
    per_state = np.bincount(pairs // k, minlength=M1.n_states)
    return np.flatnonzero(per_state != M2.action_counts[m.f])


def minimize(M: MDP, atol: float = ATOL, seed: int = 0, return_info: bool = False):
    """The surjective homomorphism M -> M_min onto the coarsest homomorphic quotient.

    Exact on exact MDPs; on float MDPs values are snapped to grids of width set by ``atol``
    (module docstring) and the result passes ``check(atol)``.  States of M_min are numbered
    by their smallest member, actions likewise; each target action carries the reward and
    pushed-forward distribution of its smallest member.  ``return_info=True`` also returns
    ``{"rounds": refinement rounds, "tries": verification attempts}``.
    """
    rows = _Rows(M, atol)
    for t in range(MAX_TRIES):
        block, F, rounds = _refine(M, rows, seed + t)
        block, n_blocks = _canonical(block)
        g, n_cls = _action_classes(M, rows, block, F)
        m = _build_quotient(M, block, n_blocks, g, n_cls)
        if m.is_morphism(atol) and len(_not_locally_onto(m)) == 0:  # == m.is_homomorphism()
            return (m, {"rounds": rounds, "tries": t + 1}) if return_info else m
    raise MorphismError("minimize: fingerprint verification failed repeatedly (this should not happen)")


def quotient(M: MDP, blocks, atol: float = ATOL) -> Morphism:
    """The homomorphic quotient of M by a given state partition (one block id per state).

    Actions are identified when at one block with equal reward and equal block
    distribution.  Raises ``MorphismError`` naming two states of one block that are not
    bisimilar relative to the partition (one has an action the other cannot match).
    """
    blocks = np.asarray(blocks)
    if blocks.shape != (M.n_states,):
        raise MorphismError(f"blocks must have one entry per state ({M.n_states}), got shape {blocks.shape}")
    _, inv = np.unique(blocks, return_inverse=True)
    block, n_blocks = _canonical(np.asarray(inv, dtype=np.int64).ravel())
    rows = _Rows(M, atol)
    for t in range(MAX_TRIES):
        F = _fingerprint_rows(rows, np.arange(M.n_actions, dtype=np.int64), block,
                              _consts(rows, t, max(n_blocks, 1)), np.diff(rows.indptr))
        g, n_cls = _action_classes(M, rows, block, F)
        m = _build_quotient(M, block, n_blocks, g, n_cls)
        if m.is_morphism(atol):
            break
    else:
        raise MorphismError("quotient: fingerprint verification failed repeatedly")
    bad = _not_locally_onto(m)
    if len(bad):
        s = int(bad[0])
        mates = np.flatnonzero(block == block[s])
        # a member of the block that has an action class s lacks
        have = set(m.g[M.actions_at(s)].tolist())
        other = next((int(u) for u in mates if set(m.g[M.actions_at(int(u))].tolist()) - have), int(mates[0]))
        missing = sorted(set(m.g[M.actions_at(other)].tolist()) - have)
        a = int(M.actions_at(other)[np.isin(m.g[M.actions_at(other)], missing)][0]) if missing else -1
        detail = f": {M.action_name(a)} has no match at {M.state_name(s)}" if a >= 0 else ""
        raise MorphismError(f"not a homomorphic quotient: {M.state_name(s)} and {M.state_name(other)} are "
                            f"in one block but not bisimilar{detail}")
    return m


def quotient_factor(q: Morphism, e: Morphism, atol: float = ATOL) -> Morphism:
    """The unique h: Q -> M_min with h . e = q, for q = minimize(M) and a homomorphic quotient
    e: M -> Q (surjective on states and actions, ``e.is_homomorphism()``).

    Raises ``FactorizationError`` naming a state (or action) that e identifies with another
    while q separates them.  ``h`` is checked to be a morphism (it is a homomorphism).
    """
    if not (e.source is q.source or e.source.same_as(q.source, atol=0.0)):
        raise FactorizationError("q and e must have the same source")
    M, Q = e.source, e.target
    if len(np.unique(e.f)) != Q.n_states or len(np.unique(e.g)) != Q.n_actions:
        raise FactorizationError("e must be surjective on states and actions")
    hf = np.zeros(Q.n_states, dtype=np.int64)
    hf[e.f] = q.f
    bad = np.flatnonzero(hf[e.f] != q.f)
    if len(bad):
        s = int(bad[0])
        t = int(e.f[s])
        other = int(np.flatnonzero((e.f == t) & (q.f != q.f[s]))[0])
        raise FactorizationError(f"e identifies {M.state_name(s)} and {M.state_name(other)} (both to "
                                 f"state {t} of Q) but they are not bisimilar")
    hg = np.zeros(Q.n_actions, dtype=np.int64)
    hg[e.g] = q.g
    bad = np.flatnonzero(hg[e.g] != q.g)
    if len(bad):
        a = int(bad[0])
        raise FactorizationError(f"e identifies {M.action_name(a)} with an action that minimize separates")
    h = Morphism(Q, q.target, hf, hg)
    h.check(atol if Q.is_exact else 2 * atol)  # float: Q's and M_min's rows are both within atol
    return h


def lift_policy(m: Morphism, policy) -> np.ndarray:
    """Pull a policy on the target of a homomorphism m back to its source.

    ``policy``: one target action per target state (-1 where it has none).  At each source
    state s the lowest-index action a at s with g(a) = policy[f(s)] is chosen; raises
    ``MorphismError`` naming s if there is none (m is then not a homomorphism).
    """
    M, Q = m.source, m.target
    policy = np.asarray(policy, dtype=np.int64)
    if policy.shape != (Q.n_states,):
        raise MorphismError(f"policy must have one entry per target state ({Q.n_states})")
    want = policy[m.f[M.psi]]
    cand = np.flatnonzero(m.g == want)
    out = np.full(M.n_states, -1, dtype=np.int64)
    states, first = np.unique(M.psi[cand], return_index=True)
    out[states] = cand[first]
    missing = np.flatnonzero((out < 0) & (M.action_counts > 0))
    if len(missing):
        s = int(missing[0])
        raise MorphismError(f"cannot lift: no action at {M.state_name(s)} maps to target action "
                            f"{int(policy[m.f[s]])} at target state {int(m.f[s])}")
    return out
