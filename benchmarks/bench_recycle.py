"""Recycle: warm-started value iteration on perturbed components (lift-a-block -> lift-a-can).

    python benchmarks/bench_recycle.py [--n 100] [--gamma 0.95] [--tol 1e-6] [--repeat 3]

Base component: an n x n slippery grid (goal at a corner with a 0-reward self-loop, 4 moves,
intended with prob 1 - 2 slip, side-slip with prob slip each, walls: stay, reward -1 per
move).  Perturbations change T (slip), R (step cost) or both.  For each, value iteration
(``catmdp.solve.value_iteration``, Jacobi sweeps, guaranteed MacQueen bound <= tol) is
run cold (from 0) and warm (``warm_start`` = values of the unperturbed model); printed:
sweeps, best-of-K wall time, ratios, and ||v_warm - v_cold||_inf against the sum of the
two guaranteed bounds (the answers agree within them).  Also Howard policy iteration
cold (myopic start) vs warm (``warm_start`` = the unperturbed optimal policy): improvement
steps and time.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from catmdp import MDP  # noqa: E402
from catmdp.solve import policy_iteration, value_iteration  # noqa: E402


def slippery_grid(n: int, slip: float = 0.1, step: float = -1.0, goal=None) -> MDP:
    N = n
    S = N * N
    r, c = np.divmod(np.arange(S), N)
    goal = S - 1 if goal is None else goal
    moves = np.array([(-1, 0), (0, 1), (1, 0), (0, -1)])

    def dest(d):
        return np.clip(r + moves[d, 0], 0, N - 1) * N + np.clip(c + moves[d, 1], 0, N - 1)

    ng = np.flatnonzero(np.arange(S) != goal)
    rows, cols, vals, psi, rew = [], [], [], [], []
    a = 0
    for d in range(4):
        for dd, p in ((d, 1 - 2 * slip), ((d + 1) % 4, slip), ((d + 3) % 4, slip)):
            rows.append(a + np.arange(len(ng)))
            cols.append(dest(dd)[ng])
            vals.append(np.full(len(ng), p))
        psi.append(ng)
        rew.append(np.full(len(ng), step))
        a += len(ng)
    rows.append([a])
    cols.append([goal])
    vals.append([1.0])
    psi.append([goal])
    rew.append([0.0])
    T = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(a + 1, S))
    return MDP.from_arrays(S, np.concatenate(psi), T, np.concatenate(rew))


def timed(fn, repeat):
    best, out = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return out, best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--gamma", type=float, default=0.95)
    ap.add_argument("--tol", type=float, default=1e-6)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args(argv)
    n, g, tol = args.n, args.gamma, args.tol
    base = value_iteration(slippery_grid(n), g, tol=tol)
    family = [
        ("T: slip 0.10 -> 0.12", dict(slip=0.12)),
        ("T: slip 0.10 -> 0.15", dict(slip=0.15)),
        ("T: slip 0.10 -> 0.20", dict(slip=0.20)),
        ("R: step -1 -> -1.05", dict(step=-1.05)),
        ("R: step -1 -> -1.5", dict(step=-1.5)),
        ("T+R: slip .12, step -1.1", dict(slip=0.12, step=-1.1)),
    ]
    print(f"base: {n}x{n} grid, gamma {g}, tol {tol}: {base.iterations} sweeps")
    print(f"{'perturbation':<26}{'cold it':>8}{'warm it':>8}{'it ratio':>9}{'cold s':>8}{'warm s':>8}"
          f"{'t ratio':>8}{'|dv|':>10}{'bounds':>10} | {'PI cold':>7}{'PI warm':>8}{'cold s':>7}{'warm s':>7}")
    for name, kw in family:
        M = slippery_grid(n, **kw)
        cold, tc = timed(lambda M=M: value_iteration(M, g, tol=tol), args.repeat)
        warm, tw = timed(lambda M=M: value_iteration(M, g, tol=tol, warm_start=base.values), args.repeat)
        dv = float(np.max(np.abs(cold.values - warm.values)))
        assert dv <= cold.bound + warm.bound + 1e-12
        pc, tpc = timed(lambda M=M: policy_iteration(M, g), args.repeat)
        pw, tpw = timed(lambda M=M: policy_iteration(M, g, warm_start=base.policy), args.repeat)
        assert np.max(np.abs(pc.values - pw.values)) <= pc.bound + pw.bound + 1e-12
        print(f"{name:<26}{cold.iterations:>8}{warm.iterations:>8}{warm.iterations / cold.iterations:>9.2f}"
              f"{tc:>8.3f}{tw:>8.3f}{tw / tc:>8.2f}{dv:>10.1e}{cold.bound + warm.bound:>10.1e} | "
              f"{pc.iterations:>7}{pw.iterations:>8}{tpc:>7.3f}{tpw:>7.3f}", flush=True)


if __name__ == "__main__":
    main()
