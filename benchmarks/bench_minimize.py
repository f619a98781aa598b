"""catmdp.minimize vs Storm's strong bisimulation on the same models, in one run.

    python benchmarks/bench_minimize.py [--grid N] [--random N0] [--repeat K]

Models (float MDPs; every probability is a dyadic rational, so float sums are exact
and both tools see exactly the same numbers):
  * grid:   an N x N grid world (N odd), goal at the centre with a 0-reward self-loop,
            4 moves with 0.8 intended / 0.1 each side-slip (walls: stay), reward -1 per
            move; D4 mirror symmetry.  Default N = 317: 100,489 states.
  * random: a random MDP K on N0 states (3 actions per state, support <= 3, probabilities
            multiples of 1/8, rewards in {0, 1, 2}) and two copies of it, states shuffled
            (planted symmetry: every state is bisimilar to its copy at least).

Encoding for Storm: written as a DRN file with *state-action* rewards ([r] on each action)
and every state labelled ``init`` (so no reachability pruning), built with
``stormpy.build_model_from_drn`` and minimised with ``stormpy.transformations.
perform_bisimulation(model, R{"r"}max=? [C<=1], STRONG)``.  The property refers to the
reward model only, so Storm's strong bisimulation for MDPs keeps the reward of each
choice in the choice signature: exactly our notion (equal action reward and equal block
distribution, matched both ways).  Timed: the bisimulation call alone for Storm (not
parsing), ``minimize(M)`` for catmdp (refinement, quotient construction and exact
verification of the morphism).  Reported: blocks (states of the quotient), choices of
the quotient, best-of-K wall time, and the ratio catmdp / Storm.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from catmdp import MDP  # noqa: E402
from catmdp.reduce import minimize  # noqa: E402


def grid_world(N: int) -> MDP:
    """N x N slippery grid, goal at the centre (vectorized construction)."""
    n = N * N
    r, c = np.divmod(np.arange(n), N)
    goal = (N // 2) * N + N // 2
    moves = np.array([(-1, 0), (0, 1), (1, 0), (0, -1)])

    def step(d):
        rr = np.clip(r + moves[d, 0], 0, N - 1)
        cc = np.clip(c + moves[d, 1], 0, N - 1)
        return rr * N + cc

    nongoal = np.flatnonzero(np.arange(n) != goal)
    psi, rows, cols, vals, rew = [], [], [], [], []
    a = 0
    for d in range(4):
        for dd, p in ((d, 0.8), ((d + 1) % 4, 0.1), ((d + 3) % 4, 0.1)):
            rows.append(a + np.arange(len(nongoal)))
            cols.append(step(dd)[nongoal])
            vals.append(np.full(len(nongoal), p))
        psi.append(nongoal)
        rew.append(np.full(len(nongoal), -1.0))
        a += len(nongoal)
    psi.append([goal])
    rows.append([a])
    cols.append([goal])
    vals.append([1.0])
    rew.append([0.0])
    a += 1
    T = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(a, n))
    return MDP.from_arrays(n, np.concatenate(psi), T, np.concatenate(rew))


def random_symmetric(n0: int, seed: int = 0, k: int = 3, support: int = 3) -> MDP:
    """Two shuffled copies of one random MDP on n0 states."""
    rng = np.random.default_rng(seed)
    na = n0 * k
    psi0 = np.repeat(np.arange(n0), k)
    cols0 = rng.integers(0, n0, size=(na, support))
    w = rng.integers(1, 4, size=(na, support)).astype(float)
    w[:, -1] = 0
    w[:, -1] = 8 - w[:, :-1].sum(axis=1)  # weights sum to 8: probabilities in 1/8 units
    R0 = rng.integers(0, 3, size=na).astype(float)
    perm = rng.permutation(2 * n0)  # state i of copy c -> perm[c * n0 + i]
    psi = np.concatenate([perm[psi0], perm[n0 + psi0]])
    cols = np.concatenate([perm[cols0], perm[n0 + cols0]])
    rows = np.repeat(np.arange(2 * na), support)
    T = sp.csr_array((np.tile(w.ravel() / 8, 2), (rows, cols.ravel())), shape=(2 * na, 2 * n0))
    order = np.argsort(psi, kind="stable")  # actions grouped by state, as Storm needs
    return MDP.from_arrays(2 * n0, psi[order], T[order], np.concatenate([R0, R0])[order])


def to_drn(M: MDP, path: str) -> None:
    """DRN text: one row group per state (actions sorted by state), state-action rewards."""
    order = M.action_order
    T = M.T
    out = ["@type: MDP", "@parameters", "", "@reward_models", "r", "@nr_states", str(M.n_states),
           "@nr_choices", str(M.n_actions), "@model"]
    starts = M.action_starts
    for s in range(M.n_states):
        out.append(f"state {s} [0] init")
        for j, a in enumerate(order[starts[s]:starts[s + 1]]):
            out.append(f"\taction {j} [{float(M.R[a])!r}]")
            lo, hi = T.indptr[a], T.indptr[a + 1]
            out.extend(f"\t\t{c} : {p!r}" for c, p in zip(T.indices[lo:hi].tolist(), T.data[lo:hi].tolist()))
    with open(path, "w") as fh:
        fh.write("\n".join(out) + "\n")


def storm_bisim(M: MDP, repeat: int):
    import stormpy
    from stormpy import transformations as tr

    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, "m.drn")
        to_drn(M, path)
        model = stormpy.build_model_from_drn(path)
    assert model.nr_states == M.n_states and model.nr_choices == M.n_actions
    props = stormpy.parse_properties('R{"r"}max=? [C<=1]')
    best, q = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        q = tr.perform_bisimulation(model, props, bisimulation_type=tr.BisimulationType.STRONG)
        best = min(best, time.perf_counter() - t0)
    return q.nr_states, q.nr_choices, best


def ours(M: MDP, repeat: int):
    best, m, info = np.inf, None, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        m, info = minimize(M, return_info=True)
        best = min(best, time.perf_counter() - t0)
    return m.target.n_states, m.target.n_actions, best, info


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--grid", type=int, default=317, help="grid side N (odd); N*N states")
    ap.add_argument("--random", type=int, default=50_000, help="states of one copy of the random MDP")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-storm", action="store_true")
    args = ap.parse_args(argv)
    models = [(f"grid {args.grid}x{args.grid}", grid_world(args.grid)),
              (f"random 2x{args.random}", random_symmetric(args.random))]
    print(f"{'model':<22}{'states':>9}{'actions':>9} | {'catmdp blocks':>13}{'acts':>8}{'time s':>8}"
          f"{'rounds':>7} | {'storm blocks':>12}{'choices':>8}{'time s':>8} | {'ratio':>6}")
    for name, M in models:
        nb, na, t, info = ours(M, args.repeat)
        if args.no_storm:
            sb, sc, st = -1, -1, float("nan")
        else:
            sb, sc, st = storm_bisim(M, args.repeat)
        print(f"{name:<22}{M.n_states:>9}{M.n_actions:>9} | {nb:>13}{na:>8}{t:>8.3f}{info['rounds']:>7} | "
              f"{sb:>12}{sc:>8}{st:>8.3f} | {t / st:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
