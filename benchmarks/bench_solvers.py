"""Solver benchmark: catmdp against pymdptoolbox, mdpsolver and stormpy.

Families
  random : n states, 4 actions per state, 8 random successors per action (random
           probabilities), rewards U[0,1), gamma 0.95.
  grid   : w x w grid, actions N/E/S/W, intended move w.p. 0.8 and each
           perpendicular move w.p. 0.1 (walls: stay), reward -1 per step, one goal
           (terminal, corner 0), gamma 0.999 (long horizon).

Every solver runs in its own subprocess on the same arrays (saved once as .npy),
so its peak resident memory (ru_maxrss, which includes the interpreter, the
loaded input arrays and the solver's own model) is measured in isolation.  Build
time (conversion of the arrays into the solver's model) and solve time are timed
separately.  All value vectors are checked against catmdp's (max abs difference
<= 1e-6); each peer is asked for a tighter tolerance than that.

    python benchmarks/bench_solvers.py                  # 1e4, 1e5, 1e6 + grid 1000
    python benchmarks/bench_solvers.py --quick          # 1e4 + grid 100, for development
    python benchmarks/bench_solvers.py --sizes 10000 100000 --grid 0

Peers that are not importable are skipped with a message.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
AGREE = 1e-6
TOL = 1e-7  # catmdp's guaranteed bound; peers are given comparable or tighter settings


# ------------------------------------------------------------------ families


def random_family(n: int, k: int = 4, m: int = 8, seed: int = 0):
    """psi, indptr, indices, data, R of the random family (CSR, sorted, rows sum to 1)."""
    rng = np.random.default_rng(seed)
    A = n * k
    idx = rng.integers(0, n, size=(A, m), dtype=np.int32)
    idx.sort(axis=1)
    data = rng.random((A, m))
    # merge duplicate successors (rare for large n): zero the repeats, add into the first
    dup = np.zeros((A, m), dtype=bool)
    dup[:, 1:] = idx[:, 1:] == idx[:, :-1]
    if dup.any():
        for j in range(1, m):  # a run of equal columns accumulates into its first entry
            rows = np.flatnonzero(dup[:, j])
            first = np.full(len(rows), j - 1)
            while True:
                more = dup[rows, first]
                if not more.any():
                    break
                first[more] -= 1
            data[rows, first] += data[rows, j]
        data[dup] = 0.0
    data /= data.sum(axis=1, keepdims=True)
    keep = ~dup.ravel()
    lens = (~dup).sum(axis=1)
    indptr = np.zeros(A + 1, dtype=np.int32)
    np.cumsum(lens, out=indptr[1:])
    psi = np.repeat(np.arange(n, dtype=np.int64), k)
    R = rng.random(A)
    return dict(n=n, psi=psi, indptr=indptr, indices=idx.ravel()[keep], data=data.ravel()[keep], R=R,
                gamma=0.95)


def grid_family(w: int, slip: float = 0.2):
    n = w * w
    goal = 0
    s = np.arange(n)
    x, y = s % w, s // w
    nonterm = s[s != goal]
    moves = [(0, -1), (1, 0), (0, 1), (-1, 0)]
    dest = [np.clip(y + dy, 0, w - 1) * w + np.clip(x + dx, 0, w - 1) for dx, dy in moves]
    ns = len(nonterm)
    rows, cols, vals = [], [], []
    for a in range(4):
        for d, pr in ((a, 1 - slip), ((a + 1) % 4, slip / 2), ((a + 3) % 4, slip / 2)):
            rows.append(np.arange(ns) * 4 + a)
            cols.append(dest[d][nonterm])
            vals.append(np.full(ns, pr))
    import scipy.sparse as sp

    T = sp.csr_array((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                     shape=(4 * ns, n))
    T.sum_duplicates()
    T.sort_indices()
    return dict(n=n, psi=np.repeat(nonterm, 4).astype(np.int64), indptr=T.indptr.astype(np.int32),
                indices=T.indices.astype(np.int32), data=T.data, R=-np.ones(4 * ns), gamma=0.999)


def save(fam: dict, d: str) -> str:
    os.makedirs(d, exist_ok=True)
    for key in ("psi", "indptr", "indices", "data", "R"):
        np.save(os.path.join(d, key + ".npy"), fam[key])
    with open(os.path.join(d, "meta.json"), "w") as f:
        json.dump({"n": fam["n"], "gamma": fam["gamma"]}, f)
    return d


def load(d: str) -> dict:
    with open(os.path.join(d, "meta.json")) as f:
        fam = json.load(f)
    for key in ("psi", "indptr", "indices", "data", "R"):
        fam[key] = np.load(os.path.join(d, key + ".npy"))
    return fam


def rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


# ------------------------------------------------------------------ workers


def with_self_loops(fam):
    """Per-state action lists for peers that need >= 1 action per state: terminal
    states get a reward-0 self-loop (same values).  Returns (rows_of_state, extra)."""
    n, psi = fam["n"], fam["psi"]
    counts = np.bincount(psi, minlength=n)
    return counts, np.flatnonzero(counts == 0)


def work_catmdp(fam, opts):
    import scipy.sparse as sp

    from catmdp import MDP
    from catmdp import solve as S

    n = fam["n"]
    t0 = time.perf_counter()
    T = sp.csr_array((fam["data"], fam["indices"], fam["indptr"]), shape=(len(fam["psi"]), n))
    M = MDP(n, fam["psi"], T, fam["R"])  # the dataclass constructor validates (Definition 1)
    build = time.perf_counter() - t0
    del fam
    t0 = time.perf_counter()
    r = S.solve(M, opts["gamma"], method=opts.get("method", "auto"), tol=TOL)
    solve = time.perf_counter() - t0
    info = dict(method=r.method, sweeps=r.iterations, backups_per_action=r.backups / max(M.n_actions, 1),
                bound=r.bound, rss_mb=rss_mb())  # peak before the bandwidth probe below
    if opts.get("bandwidth"):
        info.update(bandwidth(M))
    return r.values, build, solve, info


def bandwidth(M):
    """Achieved memory bandwidth of one full sweep vs a streaming copy."""
    from catmdp import solve as S

    T = M.T
    V = np.zeros(M.n_states)
    out = np.empty(M.n_actions)
    S._matvec(T, V, out)
    reps = 5
    t0 = time.perf_counter()
    for _ in range(reps):
        S._matvec(T, V, out)
    t_mv = (time.perf_counter() - t0) / reps
    nbytes = T.data.nbytes + T.indices.nbytes + T.indptr.nbytes + out.nbytes + V.nbytes
    big = np.ones(max(T.data.nbytes // 8, 1 << 24))
    dst = np.empty_like(big)
    np.copyto(dst, big)
    t0 = time.perf_counter()
    for _ in range(3):
        np.copyto(dst, big)
    t_cp = (time.perf_counter() - t0) / 3
    return dict(sweep_s=t_mv, sweep_GBps=nbytes / t_mv / 1e9, copy_GBps=2 * big.nbytes / t_cp / 1e9,
                sweep_bytes=nbytes)


def work_mdptoolbox(fam, opts):
    import mdptoolbox.mdp as mtb
    import scipy.sparse as sp

    n = fam["n"]
    counts, term = with_self_loops(fam)
    if len(term) or not np.all(counts == counts[0]):
        raise RuntimeError("pymdptoolbox needs the same actions at every state")
    k = int(counts[0])
    t0 = time.perf_counter()
    T = sp.csr_array((fam["data"], fam["indices"], fam["indptr"]), shape=(n * k, n))
    P = [sp.csr_matrix(T[a::k]) for a in range(k)]
    R = fam["R"].reshape(n, k)
    g = opts["gamma"]
    vi = mtb.ValueIteration(P, R, g, epsilon=1e-9, max_iter=100_000)
    build = time.perf_counter() - t0
    # its span stopping returns uncorrected iterates (off by ~gamma^k/(1-gamma)); to reach the
    # same accuracy it must run k sweeps with gamma^k * max|R| / (1 - gamma) <= 1e-8
    k = int(np.ceil(np.log(1e-8 * (1 - g) / max(np.abs(R).max(), 1e-300)) / np.log(g)))
    vi.max_iter, vi.thresh = k, 0.0
    t0 = time.perf_counter()
    vi.run()
    solve = time.perf_counter() - t0
    return np.asarray(vi.V, dtype=float), build, solve, dict(method="ValueIteration, fixed k",
                                                            sweeps=int(vi.iter))


def work_mdpsolver(fam, opts):
    import mdpsolver

    n = fam["n"]
    ptr, idx, data, psi, R = fam["indptr"], fam["indices"], fam["data"], fam["psi"], fam["R"]
    counts, term = with_self_loops(fam)
    t0 = time.perf_counter()
    # mdpsolver's sparse input: per state, per action, lists of probabilities / columns
    starts = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(counts, out=starts[1:])
    order = np.argsort(psi, kind="stable")
    probs, cols, rew = [], [], []
    idx_l, data_l, ptr_l, R_l = idx.tolist(), data.tolist(), ptr.tolist(), R.tolist()
    for s in range(n):
        acts = order[starts[s]:starts[s + 1]].tolist()
        if not acts:
            probs.append([[1.0]])
            cols.append([[s]])
            rew.append([0.0])
            continue
        probs.append([data_l[ptr_l[a]:ptr_l[a + 1]] for a in acts])
        cols.append([idx_l[ptr_l[a]:ptr_l[a + 1]] for a in acts])
        rew.append([R_l[a] for a in acts])
    del idx_l, data_l, ptr_l, R_l, fam
    mdl = mdpsolver.model()
    mdl.mdp(discount=opts["gamma"], rewards=rew, tranMatProbs=probs, tranMatColumns=cols)
    del probs, cols, rew
    build = time.perf_counter() - t0
    t0 = time.perf_counter()
    mdl.solve(algorithm="mpi", tolerance=1e-8, verbose=False)
    solve = time.perf_counter() - t0
    return np.asarray(mdl.getValueVector(), dtype=float), build, solve, dict(method="mpi tol=1e-8")


def work_storm(fam, opts):
    import stormpy
    import stormpy.environments as senv
    from stormpy import datastructures as ds
    from stormpy import models as md

    n = fam["n"]
    ptr, idx, data, psi, R = fam["indptr"], fam["indices"], fam["data"], fam["psi"], fam["R"]
    counts, term = with_self_loops(fam)
    t0 = time.perf_counter()
    # Storm needs >= 1 choice per state (no deadlocks): terminal states get a self-loop
    order = np.argsort(psi, kind="stable")
    c2 = np.maximum(counts, 1)
    groups = np.zeros(n, dtype=np.int64)
    np.cumsum(c2[:-1], out=groups[1:])
    lens = np.diff(ptr)[order]
    # row of each action in Storm's row order (actions grouped by state, groups in state order)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    so = psi[order]
    row_of_act = np.empty(len(psi), dtype=np.int64)
    row_of_act[order] = groups[so] + np.arange(len(psi)) - starts[so]
    n_rows = int(c2.sum())
    rows = np.repeat(row_of_act[order], lens)
    src = np.arange(lens.sum()) + np.repeat(ptr[order] - np.concatenate([[0], np.cumsum(lens)[:-1]]), lens)
    cols = idx[src]
    vals = data[src]
    if len(term):
        rows = np.concatenate([rows, groups[term]])
        cols = np.concatenate([cols, term])
        vals = np.concatenate([vals, np.ones(len(term))])
        o = np.argsort(rows, kind="stable")
        rows, cols, vals = rows[o], cols[o], vals[o]
    builder = ds.SparseMatrixBuilder[float](rows=n_rows, columns=n, entries=len(rows),
                                            has_custom_row_grouping=True, row_groups=n)
    builder.add_next_values(rows, cols, vals, groups)
    del rows, cols, vals, src
    Tm = builder.build()
    rew = np.zeros(n_rows)
    rew[row_of_act] = R
    lab = md.StateLabeling(n)
    lab.add_label("init")
    lab.set_states("init", ds.BitVector(n, True))
    rm = md.SparseRewardModel(optional_state_action_reward_vector=rew)
    comp = md.SparseModelComponents(transition_matrix=Tm, state_labeling=lab, reward_models={"r": rm})
    model = md.SparseMdp(comp)
    del comp, Tm, rew
    prop = stormpy.parse_properties(f"Rmax=? [ Cdiscount={opts['gamma']} ]")[0]
    build = time.perf_counter() - t0
    env = stormpy.Environment()
    mm = env.solver().min_max()
    method = opts.get("storm_method", "VALUE_ITERATION")
    mm.method = getattr(senv.MinMaxMethod, method)
    mm.precision = stormpy.Rational(opts.get("storm_precision", "1/1000000000"))
    mm.relative_termination_criterion = False
    t0 = time.perf_counter()
    res = stormpy.model_checking(model, prop, only_initial_states=False, environment=env)
    solve = time.perf_counter() - t0
    vals = np.asarray(res.get_value_vector(), dtype=float) if hasattr(res, "get_value_vector") else \
        np.array([res.get_value(s) for s in range(n)])
    return vals, build, solve, dict(method=method + " prec=" + opts.get("storm_precision", "1e-9"))


WORKERS = {"catmdp": work_catmdp, "pymdptoolbox": work_mdptoolbox, "mdpsolver": work_mdpsolver,
           "stormpy": work_storm}
MODULES = {"catmdp": "catmdp", "pymdptoolbox": "mdptoolbox", "mdpsolver": "mdpsolver", "stormpy": "stormpy"}


def worker_main(peer, data_dir, out, opts_json):
    opts = json.loads(opts_json)
    fam = load(data_dir)
    opts.setdefault("gamma", fam["gamma"])
    rss_loaded = rss_mb()
    vals, build, solve, info = WORKERS[peer](fam, opts)
    np.save(out + ".npy", vals)
    with open(out + ".json", "w") as f:
        json.dump(dict(build=build, solve=solve, rss_loaded_mb=rss_loaded, **{"rss_mb": rss_mb(), **info}), f)


# ------------------------------------------------------------------ driver


def available(peer) -> bool:
    try:
        __import__(MODULES[peer])
        return True
    except Exception as exc:  # noqa: BLE001
        print(f"  [skip] {peer}: not importable ({type(exc).__name__}: {exc})")
        return False


def run_peer(peer, data_dir, opts, timeout):
    out = os.path.join(data_dir, f"out_{peer}_{opts.get('storm_method', opts.get('method', ''))}")
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", peer, data_dir, out, json.dumps(opts)]
    t0 = time.perf_counter()
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, dict(error=f"timeout after {timeout:.0f} s")
    if p.returncode != 0:
        return None, dict(error=(p.stderr.strip().splitlines() or ["?"])[-1][:160])
    with open(out + ".json") as f:
        info = json.load(f)
    info["wall"] = time.perf_counter() - t0
    return np.load(out + ".npy"), info


def report(title, results, ref_name="catmdp"):
    print(f"\n{title}")
    hdr = f"{'solver':<34}{'build s':>9}{'solve s':>9}{'total s':>9}{'peak MB':>9}{'x time':>8}{'x mem':>7}  {'max|dv|':>9}  notes"
    print(hdr)
    print("-" * len(hdr))
    ref = results.get(ref_name)
    for name, (vals, info) in results.items():
        if vals is None:
            print(f"{name:<34}  {info['error']}")
            continue
        tot = info["build"] + info["solve"]
        if ref is not None and ref[0] is not None:
            rt = ref[1]["build"] + ref[1]["solve"]
            xt, xm = tot / rt, info["rss_mb"] / ref[1]["rss_mb"]
            dv = float(np.abs(vals - ref[0]).max())
            ok = "ok" if dv <= AGREE else "DISAGREE"
        else:
            xt = xm = float("nan")
            dv, ok = float("nan"), ""
        notes = info.get("method", "")
        if "sweeps" in info:
            notes += f", {info['sweeps']} sweeps"
        if "backups_per_action" in info:
            notes += f" ({info['backups_per_action']:.1f} backups/action)"
        print(f"{name:<34}{info['build']:>9.2f}{info['solve']:>9.2f}{tot:>9.2f}{info['rss_mb']:>9.0f}"
              f"{xt:>8.1f}{xm:>7.1f}  {dv:>9.1e}  {ok} {notes}")
        if "sweep_GBps" in info:
            print(f"{'':<34}one sweep {info['sweep_s'] * 1e3:.0f} ms over {info['sweep_bytes'] / 1e6:.0f} MB = "
                  f"{info['sweep_GBps']:.1f} GB/s; streaming copy bound {info['copy_GBps']:.1f} GB/s")
    sys.stdout.flush()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="*", default=None, help="random-family state counts")
    ap.add_argument("--grid", type=int, default=None, help="grid width (0: skip the grid family)")
    ap.add_argument("--quick", action="store_true", help="sizes 1e4 and grid 100")
    ap.add_argument("--peers", nargs="*", default=["catmdp", "pymdptoolbox", "mdpsolver", "stormpy"])
    ap.add_argument("--toolbox-max", type=int, default=10_000, help="largest n given to pymdptoolbox")
    ap.add_argument("--storm-grid-methods", nargs="*",
                    default=["VALUE_ITERATION", "POLICY_ITERATION", "TOPOLOGICAL"])
    ap.add_argument("--mdpsolver-grid-max", type=int, default=300,
                    help="largest grid width given to mdpsolver (47 s already at 300)")
    ap.add_argument("--timeout", type=float, default=900.0, help="seconds per solver run")
    ap.add_argument("--worker", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        return worker_main(*args.worker)
    sizes = args.sizes if args.sizes is not None else ([10_000] if args.quick else [10_000, 100_000, 1_000_000])
    grid = args.grid if args.grid is not None else (100 if args.quick else 1000)
    peers = [p for p in args.peers if available(p)]
    print(f"python {sys.version.split()[0]}, numpy {np.__version__}, cpus {os.cpu_count()}")
    with tempfile.TemporaryDirectory(prefix="bench_solvers_") as tmp:
        for n in sizes:
            d = save(random_family(n), os.path.join(tmp, f"random_{n}"))
            results = {}
            for peer in peers:
                if peer == "pymdptoolbox" and n > args.toolbox_max:
                    print(f"  [skip] pymdptoolbox at n={n} (> --toolbox-max {args.toolbox_max})")
                    continue
                opts = {"bandwidth": True} if peer == "catmdp" else {}
                label = peer
                results[label] = run_peer(peer, d, opts, args.timeout)
            report(f"random family: {n} states, 4 actions, 8 successors, gamma 0.95", results)
        if grid:
            d = save(grid_family(grid), os.path.join(tmp, f"grid_{grid}"))
            results = {}
            if "catmdp" in peers:
                results["catmdp"] = run_peer("catmdp", d, {}, args.timeout)
                results["catmdp (vi, plain sweeps)"] = run_peer(
                    "catmdp", d, {"method": "vi"}, min(args.timeout, 120.0)) if grid <= 200 else (
                    None, dict(error="skipped: plain VI needs ~1e4+ sweeps at gamma 0.999"))
            if "stormpy" in peers:
                for m in args.storm_grid_methods:
                    results[f"stormpy {m.lower()}"] = run_peer("stormpy", d, {"storm_method": m}, args.timeout)
            if "mdpsolver" in peers and grid <= args.mdpsolver_grid_max:
                results["mdpsolver"] = run_peer("mdpsolver", d, {}, args.timeout)
            elif "mdpsolver" in peers:
                print(f"  [skip] mdpsolver on the {grid}x{grid} grid (> --mdpsolver-grid-max)")
            report(f"grid family: {grid}x{grid}, slip 0.2, step reward -1, goal terminal, gamma 0.999",
                   results)


if __name__ == "__main__":
    main()
