"""Robust value iteration (``catmdp.robust``) against the same operator written plainly.

    python benchmarks/bench_robust.py [--n 1000] [--k 4] [--m 6] [--gamma 0.95] [--c 1.0]

A random MDP (n states, k actions each, m successors per action, T from Dirichlet(1)
weights, rewards N(0, 1)); each action's L1 radius c / sqrt(n_a), n_a drawn from 1..50 as
a sample count would be.  Peers, one process, the same MDP and radii:

- ``catmdp``: ``robust_value_iteration`` (vectorized; sorts the support only when the
  states' ranking changes), stopped by its guaranteed bound <= 1e-8;
- ``loop``: the obvious Python implementation, one action at a time (sort its successors
  by value, move c / 2 of mass to the worst), run for the same number of sweeps from 0;
- ``nominal``: ``value_iteration`` on the same MDP (the cost of trusting T).

Printed: seconds, sweeps, ms per sweep, the ratios to catmdp and ||v_loop - v_catmdp||_inf.
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
import scipy.sparse as sp

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))
from catmdp import MDP, value_iteration  # noqa: E402
from catmdp.robust import robust_value_iteration  # noqa: E402


def family(n, k, m, seed=0):
    rng = np.random.default_rng(seed)
    nA = n * k
    cols = rng.integers(0, n, size=(nA, m))
    w = rng.dirichlet(np.ones(m), size=nA)
    T = sp.csr_array((w.ravel(), cols.ravel(), np.arange(0, nA * m + 1, m)), shape=(nA, n))
    T.sum_duplicates()
    return MDP.from_arrays(n, np.repeat(np.arange(n), k), T, rng.normal(size=nA)), rng.integers(1, 51, nA)


def loop_sweeps(M, g, radius, sweeps):
    """The robust Bellman operator, one action at a time, ``sweeps`` times from 0."""
    T = M.T
    rows = [(T.indices[T.indptr[a]:T.indptr[a + 1]], T.data[T.indptr[a]:T.indptr[a + 1]]) for a in range(M.n_actions)]
    V = np.zeros(M.n_states)
    for _ in range(sweeps):
        Q = np.empty(M.n_actions)
        for a, (c, p) in enumerate(rows):
            s = int(M.psi[a])
            if s not in c:
                c, p = np.r_[c, s], np.r_[p, 0.0]
            o = np.argsort(-V[c], kind="stable")
            c, p = c[o], p[o].copy()
            d = min(radius[a] / 2, 1 - p[-1])
            left = d
            for j in range(len(p) - 1):
                t = min(left, p[j])
                p[j] -= t
                left -= t
            p[-1] += d
            Q[a] = M.R[a] + g * (p @ V[c])
        V = np.full(M.n_states, -np.inf)
        np.maximum.at(V, M.psi, Q)
    return V


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--k", type=int, default=4)
    ap.add_argument("--m", type=int, default=6)
    ap.add_argument("--gamma", type=float, default=0.95)
    ap.add_argument("--c", type=float, default=1.0)
    a = ap.parse_args(argv)
    M, counts = family(a.n, a.k, a.m)
    radius = a.c / np.sqrt(counts)
    print(f"n {a.n}, actions {M.n_actions}, transitions {M.T.nnz}, gamma {a.gamma}, c {a.c}")
    t = time.perf_counter()
    rob = robust_value_iteration(M, a.gamma, radius)
    t_rob = time.perf_counter() - t
    t = time.perf_counter()
    V_loop = loop_sweeps(M, a.gamma, radius, rob.iterations)
    t_loop = time.perf_counter() - t
    t = time.perf_counter()
    nom = value_iteration(M, a.gamma)
    t_nom = time.perf_counter() - t
    print(f"{'peer':<10}{'s':>9}{'sweeps':>8}{'ms/sweep':>10}{'x catmdp':>10}")
    for name, s, it in (("catmdp", t_rob, rob.iterations), ("loop", t_loop, rob.iterations),
                        ("nominal", t_nom, nom.iterations)):
        print(f"{name:<10}{s:>9.3f}{it:>8}{s / it * 1e3:>10.2f}{s / t_rob:>10.3g}")
    print(f"||v_loop - v_catmdp||_inf = {np.abs(V_loop - rob.values).max():.2e} (catmdp's bound {rob.bound:.1e}; "
          f"the loop stops after as many sweeps, unbounded); robust below nominal by up to "
          f"{(nom.values - rob.values).max():.3f}")


if __name__ == "__main__":
    main()
