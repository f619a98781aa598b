"""Pushout of two large MDPs glued along a shared full subprocess; time per element.

Two random MDPs with n states, 4 actions per state and 8 successors per action; their
first n/10 states are identical and closed (their actions stay among them), so the
canonical subprocess N on those states is a full subprocess of both and the span
M1 <- N -> M2 glues n/10 states and 4n/10 actions.  Prints the pushout time (which
includes checking that both maps of the span are morphisms), the time of one full
morphism check of a leg, and the time per element (states + actions +
transitions of the inputs); it should grow linearly.

    python benchmarks/bench_colimit.py [--sizes 10000 100000 1000000] [--exact]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp

import catmdp

K, B = 4, 8  # actions per state, successors per action


def random_pair(n: int, seed: int, exact: bool):
    rng = np.random.default_rng(seed)
    k = n // 10
    n_act = n * K
    psi = np.repeat(np.arange(n), K)
    cols = rng.integers(0, n, size=(n_act, B))
    cols[: k * K] = rng.integers(0, k, size=(k * K, B))  # the shared region is closed
    cols.sort(axis=1)
    num = rng.integers(1, 2**10, size=(n_act, B))
    R = rng.integers(-5, 6, size=n_act)

    def build(cols, num, R):
        den = num.sum(axis=1)
        T = sp.csr_array((num.ravel(), cols.ravel(), np.arange(0, n_act * B + 1, B)), shape=(n_act, n))
        M = catmdp.MDP.from_exact(n, psi, T, den, R.tolist())
        return M if exact else M.to_float()

    M1 = build(cols, num, R)
    cols2, num2, R2 = cols.copy(), num.copy(), R.copy()
    rest = slice(k * K, None)
    cols2[rest] = np.sort(rng.integers(0, n, size=(n_act - k * K, B)), axis=1)
    num2[rest] = rng.integers(1, 2**10, size=(n_act - k * K, B))
    R2[rest] = rng.integers(-5, 6, size=n_act - k * K)
    M2 = build(cols2, num2, R2)
    return M1, M2, k


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10_000, 100_000, 1_000_000])
    ap.add_argument("--exact", action="store_true", help="exact MDPs (canonical integer rows)")
    args = ap.parse_args(argv)
    print(f"{'states':>9s} {'actions':>9s} {'glued':>8s} {'build s':>8s} {'subproc s':>9s} "
          f"{'pushout s':>9s} {'ns/element':>10s} {'apex states':>11s} {'leg check s':>11s}")
    for n in args.sizes:
        t0 = time.perf_counter()
        M1, M2, k = random_pair(n, 0, args.exact)
        t_build = time.perf_counter() - t0
        t0 = time.perf_counter()
        n1 = catmdp.subprocess(M1, np.arange(k))
        n2 = catmdp.subprocess(M2, np.arange(k))
        m2 = catmdp.Morphism(n1.source, M2, n2.f, n2.g)
        t_sub = time.perf_counter() - t0
        t0 = time.perf_counter()
        po = catmdp.pushout(n1, m2)
        t_po = time.perf_counter() - t0
        t0 = time.perf_counter()
        po.legs[1].check()
        t_check = time.perf_counter() - t0
        elements = 2 * (n + n * K + n * K * B)
        assert po.apex.n_states == 2 * n - k and po.apex.n_actions == 2 * n * K - k * K
        print(f"{n:9d} {2 * n * K:9d} {k:8d} {t_build:8.2f} {t_sub:9.2f} {t_po:9.2f} "
              f"{1e9 * t_po / elements:10.1f} {po.apex.n_states:11d} {t_check:11.2f}", flush=True)


if __name__ == "__main__":
    main()
