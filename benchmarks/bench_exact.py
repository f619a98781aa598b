"""Exact MDP solving: catmdp.exact_solve vs Storm's exact engine (issue 8).

Models: random MDPs, 4 actions per state, 8 distinct successors per action,
probabilities multiples of 2^-20, rewards k/16 with k in [0, 160), gamma = 19/20.
Storm's exact engine refuses discounted objectives, so it gets the total-reward
encoding: every action goes to an absorbing sink with probability 1 - gamma and
otherwise follows gamma T(a); the property is Rmax=? [F "sink"].  Storm runs in a
subprocess killed after --storm-timeout seconds; where both finish, the values
must be identical rationals.

    python benchmarks/bench_exact.py                     # 100, 200, 1000 states
    python benchmarks/bench_exact.py --sizes 10000 --no-storm
    python benchmarks/bench_exact.py --quick
    python benchmarks/bench_exact.py --solvers           # exact linear solvers, small n
    python benchmarks/bench_exact.py --repr              # int64 rows vs Fraction arrays
    python benchmarks/bench_exact.py --theorem3          # exact check_theorem3, 10,000-state zig-zag
    python benchmarks/bench_exact.py --theorem3 --t3-sizes 350 350 350 --t3-glue 25
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from fractions import Fraction

import numpy as np
import scipy.sparse as sp

from catmdp import MDP

GAMMA = Fraction(19, 20)


def random_exact_mdp(n: int, k: int = 4, succ: int = 8, bits: int = 20, seed: int = 0) -> MDP:
    """Random exact MDP: k actions per state, `succ` distinct successors, probabilities
    multiples of 2^-bits (positive), rewards k/16."""
    rng = np.random.default_rng(seed)
    nA = n * k
    succ = min(succ, n)
    cols = rng.integers(0, n, size=(nA, succ))
    while True:  # redraw rows with repeated successors
        srt = np.sort(cols, axis=1)
        bad = np.flatnonzero((np.diff(srt, axis=1) == 0).any(axis=1))
        if not len(bad):
            break
        cols[bad] = rng.integers(0, n, size=(len(bad), succ))
    D = 2**bits
    cuts = np.sort(rng.choice(D - 1, size=(nA, succ - 1), replace=True) + 1, axis=1) if succ > 1 \
        else np.zeros((nA, 0), dtype=np.int64)
    num = np.diff(np.concatenate([np.zeros((nA, 1), np.int64), cuts, np.full((nA, 1), D)], axis=1), axis=1)
    num = np.maximum(num, 0)
    fix = num.sum(axis=1) - D
    num[:, 0] -= fix
    T = sp.csr_array((num.ravel(), (np.repeat(np.arange(nA), succ), cols.ravel())), shape=(nA, n))
    R = [Fraction(int(x), 16) for x in rng.integers(0, 160, nA)]
    return MDP.from_exact(n, np.repeat(np.arange(n), k), T, np.full(nA, D), R)


# ------------------------------------------------------------------ Storm


def write_drn(M: MDP, gamma: Fraction, path: str) -> None:
    """Total-reward encoding: state n is the absorbing sink."""
    n = M.n_states
    out = ["@type: MDP", "@parameters", "", "@reward_models", "rew", "@nr_states", str(n + 1),
           "@nr_choices", str(sum(max(1, int(c)) for c in M.action_counts) + 1), "@model"]
    T = M.T
    for s in range(n):
        out.append(f"state {s} [0]" + (" init" if s == 0 else ""))
        acts = M.actions_at(s).tolist()
        if not acts:
            out += ["\taction 0 [0]", f"\t\t{n} : 1"]
        for j, a in enumerate(acts):
            out.append(f"\taction {j} [{M.R_exact[a]}]")
            lo, hi = T.indptr[a], T.indptr[a + 1]
            for c, v in zip(T.indices[lo:hi].tolist(), M.T_num[lo:hi].tolist()):
                out.append(f"\t\t{c} : {gamma * Fraction(v, int(M.T_den[a]))}")
            if gamma < 1:
                out.append(f"\t\t{n} : {1 - gamma}")
    out += [f"state {n} [0] sink", "\taction 0 [0]", f"\t\t{n} : 1"]
    with open(path, "w") as fh:
        fh.write("\n".join(out) + "\n")


def storm_worker(drn: str, n: int, out: str) -> None:
    import stormpy
    import stormpy.environments as E

    t0 = time.perf_counter()
    m = stormpy.build_model_from_drn[stormpy.Rational](drn)
    t1 = time.perf_counter()
    prop = stormpy.parse_properties('Rmax=? [F "sink"]')[0]
    env = E.exact() if callable(E.exact) else E.exact
    res = stormpy.model_checking(m, prop, environment=env)
    t2 = time.perf_counter()
    vals = [str(res.get_value(s)) for s in range(n)]
    with open(out, "w") as fh:
        json.dump({"build": t1 - t0, "check": t2 - t1, "values": vals}, fh)


def run_storm(M: MDP, gamma: Fraction, timeout: float):
    with tempfile.TemporaryDirectory() as d:
        drn, out = os.path.join(d, "m.drn"), os.path.join(d, "out.json")
        write_drn(M, gamma, drn)
        t0 = time.perf_counter()
        proc = subprocess.Popen([sys.executable, __file__, "--storm-worker", drn, str(M.n_states), out],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        try:
            _, err = proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()
            return None, time.perf_counter() - t0, "timeout", None
        wall = time.perf_counter() - t0
        if proc.returncode != 0:
            return None, wall, "failed: " + err.decode()[-300:], None
        with open(out) as fh:
            data = json.load(fh)
        vals = [Fraction(v) for v in data["values"]]
        return vals, wall, f"build {data['build']:.1f}s check {data['check']:.1f}s", data["build"] + data["check"]


# ----------------------------------------------------------------- catmdp


def run_catmdp(M: MDP, gamma: Fraction):
    from catmdp.exact_solve import certify_optimal, policy_iteration_exact

    t0 = time.perf_counter()
    res = policy_iteration_exact(M, gamma)
    t1 = time.perf_counter()
    ok, _ = certify_optimal(M, res.values, gamma)
    t2 = time.perf_counter()
    assert ok
    return res, t1 - t0, t2 - t1


def main_compare(args) -> None:
    print("Storm s = Storm's build + exact check inside its subprocess (a timeout counts the whole wall)")
    print(f"{'states':>7} {'catmdp s':>9} {'certify s':>9} {'Storm s':>9} {'ratio':>7} {'agree':>6}  notes")
    for n in args.sizes:
        M = random_exact_mdp(n, seed=args.seed)
        res, t, tc = run_catmdp(M, GAMMA)
        bits = max(v.denominator.bit_length() for v in res.values)
        note = f"PI iterations {res.iterations}, denominators up to {bits} bits"
        if args.no_storm or n > args.storm_max:
            print(f"{n:>7} {t:>9.2f} {tc:>9.2f} {'-':>9} {'-':>7} {'-':>6}  {note}", flush=True)
            continue
        vals, wall, info, ts = run_storm(M, GAMMA, args.storm_timeout)
        if vals is None:
            print(f"{n:>7} {t:>9.2f} {tc:>9.2f} {'>' + format(wall, '.0f'):>9} {'>' + format(wall / t, '.0f'):>7}"
                  f" {'-':>6}  Storm {info}; {note}", flush=True)
            continue
        agree = vals == list(res.values)
        print(f"{n:>7} {t:>9.2f} {tc:>9.2f} {ts:>9.1f} {ts / t:>7.1f} {str(agree):>6}  Storm {info}; {note}",
              flush=True)


# ------------------------------------------------------------ Theorem 3


def random_zigzag(sizes=(3500, 3500, 3500), glue: int = 250, seed: int = 0):
    """M_0 <- N_0 -> M_1 <- N_1 -> M_2 from random exact components (``random_exact_mdp``,
    seeds seed, seed+1, ...): N_i is the canonical subprocess of M_i on its last ``glue``
    states (no action stays inside such a random set, so N_i has no actions) and
    N_i -> M_{i+1} sends them to the first ``glue`` states of M_{i+1}.  The composite has
    sum(sizes) - glue (len(sizes) - 1) states (10,000 by default)."""
    from catmdp import ZigZag
    from catmdp.morphism import Morphism
    from catmdp.subprocess import subprocess as sub

    comps = [random_exact_mdp(n, seed=seed + i) for i, n in enumerate(sizes)]
    ifs = []
    for i in range(len(comps) - 1):
        left = sub(comps[i], np.arange(sizes[i] - glue, sizes[i]))
        if left.source.n_actions:
            raise RuntimeError("the glued set has closed actions; pick another seed")
        ifs.append((left, Morphism(left.source, comps[i + 1], np.arange(glue), [])))
    return ZigZag(comps, ifs)


def main_theorem3(args) -> None:
    from catmdp import exact_solve as es
    from catmdp import theorem3 as t3

    t0 = time.perf_counter()
    Z = random_zigzag(tuple(args.t3_sizes), args.t3_glue, args.seed)
    C = Z.composite().apex
    t_build = time.perf_counter() - t0
    print(f"zig-zag: components {[M.n_states for M in Z.components]}, glue {args.t3_glue}, "
          f"composite {C.n_states} states / {C.n_actions} actions (built in {t_build:.1f} s)", flush=True)
    # check_theorem3's exact solves: v* and argmax sets (policy iteration without the Q
    # fractions) and the exact value of the stitched policy
    timing = {"optimal (exact PI)": [0.0, 0, 0], "evaluate (exact)": [0.0, 0, 0]}

    def timed(name, fn):
        def run(M, gamma, *a, **k):
            t = time.perf_counter()
            out = fn(M, gamma, *a, **k)
            dt = time.perf_counter() - t
            timing[name][0] += dt
            timing[name][1] += 1
            timing[name][2] += M.n_states
            print(f"    {name}({M.n_states} states): {dt:.1f} s", flush=True)
            return out
        return run

    orig = es._optimal_no_q, es._evaluate_values
    es._optimal_no_q = timed("optimal (exact PI)", orig[0])
    es._evaluate_values = timed("evaluate (exact)", orig[1])
    try:
        t0 = time.perf_counter()
        rep = t3.check_theorem3(Z, GAMMA, exact=True)
        total = time.perf_counter() - t0
    finally:
        es._optimal_no_q, es._evaluate_values = orig
    sys.set_int_max_str_digits(0)  # the report prints the exact gap (huge integers)
    for line in str(rep).splitlines():
        print(line if len(line) <= 240 else line[:200] + f" ... ({len(line)} characters)")
    bits = max(v.denominator.bit_length() for v in rep.v_star)
    solve_t = sum(v[0] for v in timing.values())
    print(f"check_theorem3(Z, 19/20, exact=True): {total:.1f} s total; exact solves "
          + ", ".join(f"{k} x{v[1]} ({v[2]} states) {v[0]:.1f} s" for k, v in timing.items())
          + f"; everything else (Q, argmax sets, gap) {total - solve_t:.1f} s; "
          f"v* denominators up to {bits} bits; gap {float(rep.gap):.3g} at state {rep.gap_state}")


# ------------------------------------------------------- linear solvers


def fraction_gauss(A: list, b: list) -> list:
    """Dense Gauss-Jordan elimination over fractions.Fraction (baseline)."""
    n = len(A)
    M = [[Fraction(x) for x in row] + [Fraction(y)] for row, y in zip(A, b)]
    for c in range(n):
        piv = next(r for r in range(c, n) if M[r][c] != 0)
        M[c], M[piv] = M[piv], M[c]
        inv = 1 / M[c][c]
        M[c] = [x * inv for x in M[c]]
        for r in range(n):
            if r != c and M[r][c] != 0:
                f = M[r][c]
                M[r] = [x - f * y for x, y in zip(M[r], M[c])]
    return [M[r][n] for r in range(n)]


def main_solvers(args) -> None:
    import flint

    from catmdp import exact_solve as es

    print(f"{'n':>5} {'catmdp lift s':>13} {'flint dixon s':>13} {'flint fflu s':>12} {'Fraction GE s':>13}")
    for n in args.solver_sizes:
        M = random_exact_mdp(n, seed=args.seed)
        pol = es._float_policy_iteration(M, float(GAMMA))
        sysm = es._System(M, pol, GAMMA)
        t0 = time.perf_counter()
        n1, d1 = es._solve_system(sysm, {})
        t1 = time.perf_counter()
        A, b = sysm.dense_fmpz()
        t2 = time.perf_counter()
        X = flint.fmpq_mat(A).solve(flint.fmpq_mat(b), algorithm="dixon")
        t3 = time.perf_counter()
        X2 = A.solve(b)
        t4 = time.perf_counter()
        ref = [Fraction(int(n1[i]), d1) for i in range(n)]
        assert [Fraction(int(X[i, 0].p), int(X[i, 0].q)) / sysm.L for i in range(n)] == ref
        assert X2 == X
        tg = "-"
        if n <= args.gauss_max:
            Al = [[int(A[i, j]) for j in range(n)] for i in range(n)]
            bl = [int(b[i, 0]) for i in range(n)]
            t5 = time.perf_counter()
            xg = fraction_gauss(Al, bl)
            tg = f"{time.perf_counter() - t5:.3f}"
            assert [x / sysm.L for x in xg] == ref
        print(f"{n:>5} {t1 - t0:>13.3f} {t3 - t2:>13.3f} {t4 - t3:>12.3f} {tg:>13}", flush=True)


# --------------------------------------------------------- representation


def main_repr(args) -> None:
    from catmdp.mdp import _row_ids, pushforward

    n = args.repr_states
    M = random_exact_mdp(n, k=1, seed=args.seed)
    rng = np.random.default_rng(args.seed)
    m = max(1, n // 10)
    f = rng.integers(0, m, n)
    t0 = time.perf_counter()
    P, d = pushforward(M, f, m)
    t_int = time.perf_counter() - t0
    # the same with an object array of Fractions
    fr = np.empty(M.T.nnz, dtype=object)
    dens = np.repeat(M.T_den, np.diff(M.T.indptr)).tolist()
    fr[:] = [Fraction(int(a), b) for a, b in zip(M.T_num.tolist(), dens)]
    t0 = time.perf_counter()
    rows = _row_ids(M.T.indptr)
    cols = f[M.T.indices]
    key = rows * m + cols
    order = np.argsort(key, kind="stable")
    ks = key[order]
    starts = np.flatnonzero(np.concatenate([[True], ks[1:] != ks[:-1]]))
    sums = np.add.reduceat(fr[order], starts)
    t_frac = time.perf_counter() - t0
    # same result?
    dd = np.repeat(d, np.diff(P.indptr))
    assert all(s == Fraction(int(a), int(b)) for s, a, b in zip(sums.tolist(), P.data.tolist(), dd.tolist()))
    # equality check of two pushforwards (the morphism condition T' f_* = ...)
    P2, d2 = pushforward(M, f, m)
    t0 = time.perf_counter()
    same_int = (np.array_equal(P.indptr, P2.indptr) and np.array_equal(P.indices, P2.indices)
                and np.array_equal(P.data, P2.data) and np.array_equal(d, d2))
    t_eq_int = time.perf_counter() - t0
    sums2 = sums.copy()
    t0 = time.perf_counter()
    same_frac = bool(np.all(sums == sums2))
    t_eq_frac = time.perf_counter() - t0
    assert same_int and same_frac
    print(f"pushforward of T through a random map, {n} states, {M.T.nnz} transitions -> {m} states")
    print(f"  equality check, int64 rows: {t_eq_int:.4f} s; Fraction array: {t_eq_frac:.4f} s "
          f"({t_eq_frac / max(t_eq_int, 1e-9):.0f}x slower)")
    print(f"  int64 canonical rows (catmdp.mdp.pushforward): {t_int:.3f} s")
    print(f"  object array of Fraction (np.add.reduceat):    {t_frac:.3f} s  ({t_frac / t_int:.0f}x slower)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 1000])
    ap.add_argument("--quick", action="store_true", help="sizes 50 100, Storm timeout 60 s")
    ap.add_argument("--storm-timeout", type=float, default=600.0)
    ap.add_argument("--storm-max", type=int, default=10**9, help="skip Storm above this size")
    ap.add_argument("--no-storm", action="store_true")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--solvers", action="store_true", help="compare exact linear solvers")
    ap.add_argument("--solver-sizes", type=int, nargs="+", default=[25, 50, 100, 200, 400])
    ap.add_argument("--gauss-max", type=int, default=100)
    ap.add_argument("--repr", action="store_true", help="int64 rows vs Fraction arrays")
    ap.add_argument("--repr-states", type=int, default=100_000)
    ap.add_argument("--theorem3", action="store_true", help="exact check_theorem3 on a random zig-zag")
    ap.add_argument("--t3-sizes", type=int, nargs="+", default=[3500, 3500, 3500])
    ap.add_argument("--t3-glue", type=int, default=250)
    ap.add_argument("--storm-worker", nargs=3, metavar=("DRN", "N", "OUT"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.storm_worker:
        drn, n, out = args.storm_worker
        storm_worker(drn, int(n), out)
        return
    if args.quick:
        args.sizes, args.storm_timeout = [50, 100], min(args.storm_timeout, 60.0)
        args.solver_sizes, args.repr_states = [25, 50], 10_000
    if args.theorem3:
        main_theorem3(args)
    elif args.repr:
        main_repr(args)
    elif args.solvers:
        main_solvers(args)
    else:
        main_compare(args)


if __name__ == "__main__":
    main()
