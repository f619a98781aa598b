"""Command line: ``lift --steps N --seeds K --out DIR`` (wired as ``catmdp robosuite ...``).

Runs (or resumes) the per-seed studies of ``robosuite_bridge.loop.run_seed``, then
writes ``DIR/curve.csv`` (every checkpoint of every seed), ``DIR/summary.csv`` (mean
and standard deviation over seeds per checkpoint bin) and, if matplotlib is
installed, ``DIR/curve.png`` beside the authors' compositional SAC curve
(``--anchors``, default /work/shared/anchors/composex_eval_curves.csv if present).

Seeds run one after another in this process by default (one simulator at a time);
``--workers W`` (embedded dask LocalCluster) or ``--scheduler ADDRESS`` (an existing
dask scheduler) run them as parallel tasks when ``dask.distributed`` is installed.
"""

from __future__ import annotations

import argparse
import csv
import io
import os
from pathlib import Path

import numpy as np

from .loop import CURVE_FIELDS, StudyConfig, curve_suffix, run_seed
from .samples import atomic_write_bytes

DEFAULT_ANCHORS = "/work/shared/anchors/composex_eval_curves.csv"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="robosuite_bridge", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    q = sub.add_parser("lift", help="Lift: sample, build, compose, solve, evaluate; write the curve")
    q.add_argument("--steps", type=int, default=13000, help="training simulator steps per seed")
    q.add_argument("--seeds", type=int, default=3, help="number of seeds (0..K-1)")
    q.add_argument("--seed-offset", type=int, default=0)
    q.add_argument("--out", required=True, help="output directory (resumable)")
    q.add_argument("--eval-every", type=int, default=1000)
    q.add_argument("--eval-episodes", type=int, default=20)
    q.add_argument("--gamma", type=float, default=0.95)
    q.add_argument("--epsilon", type=float, default=0.1)
    q.add_argument("--solve-mode", choices=("composite", "stitched"), default="composite",
                   help="value iteration on the composite, or per component and stitched (Theorem 3)")
    q.add_argument("--speed-edges", default=None,
                   help="reach hand-speed bin edges in m/s, comma separated ('' = no speed axis)")
    q.add_argument("--stay", choices=("yes", "no"), default=None, help="reach action 'stay' (zero move)")
    q.add_argument("--pessimism", type=float, default=0.0,
                   help="evaluation models: mean reward - c/sqrt(n) (0: plain means)")
    q.add_argument("--reward-mode", choices=("sample", "potential"), default="sample",
                   help="model rewards: mean observed, or cell-resolution potential differences")
    q.add_argument("--xy-hold-gain", type=float, default=None,
                   help="lift phase: servo x, y to the entry point with this gain (0: command 0)")
    q.add_argument("--workers", type=int, default=1, help=">1: parallel seeds on a dask LocalCluster")
    q.add_argument("--scheduler", default=None, help="address of a running dask scheduler")
    q.add_argument("--anchors", default=DEFAULT_ANCHORS)
    q.add_argument("--no-progress", action="store_true")
    return p


def _run_one(seed, steps, out, cfg, progress):
    return run_seed(seed, steps, out, cfg, progress=progress)


def run_lift(args) -> dict:
    from dataclasses import replace

    reach = StudyConfig().reach
    if args.speed_edges is not None:
        edges = tuple(float(x) for x in args.speed_edges.split(",") if x.strip())
        reach = replace(reach, speed_edges=edges)
    if args.stay is not None:
        reach = replace(reach, include_stay=args.stay == "yes")
    lift = StudyConfig().lift
    if args.xy_hold_gain is not None:
        lift = replace(lift, xy_hold_gain=args.xy_hold_gain)
    cfg = StudyConfig(reach=reach, lift=lift, eval_every=args.eval_every, eval_episodes=args.eval_episodes,
                      gamma=args.gamma, epsilon=args.epsilon, solve_mode=args.solve_mode,
                      reward_mode=args.reward_mode, pessimism=args.pessimism)
    seeds = list(range(args.seed_offset, args.seed_offset + args.seeds))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    progress = not args.no_progress
    if args.scheduler or args.workers > 1:
        try:
            from dask.distributed import Client, LocalCluster
        except ImportError as exc:
            raise SystemExit("--workers/--scheduler need dask.distributed (pip install 'dask[distributed]')") from exc
        if args.scheduler:
            client = Client(args.scheduler)
            cluster = None
        else:
            cluster = LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True)
            client = Client(cluster)
        try:
            futs = [client.submit(_run_one, s, args.steps, str(out), cfg, False, pure=False) for s in seeds]
            all_rows = [r for f in futs for r in f.result()]
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    else:
        all_rows = []
        for s in seeds:
            all_rows += _run_one(s, args.steps, out, cfg, progress)
    return write_outputs(all_rows, out, args.eval_every, args.anchors, args.solve_mode, curve_suffix(cfg))


def summarize(rows, eval_every: int) -> list[dict]:
    """Mean and std over seeds per checkpoint bin floor(train_steps / eval_every)."""
    bins: dict[int, list] = {}
    for r in rows:
        k = int(r["train_steps"]) // eval_every
        bins.setdefault(k, []).append(r)
    out = []
    for k in sorted(bins):
        rs = bins[k]
        sr = np.array([float(r["success_rate"]) for r in rs])
        st = np.array([int(r["train_steps"]) for r in rs])
        out.append({"checkpoint": k * eval_every, "mean_train_steps": float(st.mean()),
                    "success_mean": float(sr.mean()), "success_std": float(sr.std(ddof=0)),
                    "success_min": float(sr.min()), "success_max": float(sr.max()), "n_seeds": len(rs)})
    return out


def steps_to(summary, level: float):
    for r in summary:
        if r["success_mean"] >= level:
            return r["mean_train_steps"]
    return None


def _write_csv(path: Path, rows, fields) -> None:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(fields), extrasaction="ignore")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    atomic_write_bytes(path, buf.getvalue().encode())


def read_anchor(path, run: str = "CompLift-v1"):
    """The authors' curve: mean success over their seeds per env_step, for ``run``."""
    if not path or not os.path.exists(path):
        return None
    by: dict[int, list] = {}
    with open(path, newline="") as fh:
        for r in csv.DictReader(fh):
            if r["run"] == run:
                by.setdefault(int(r["env_step"]), []).append(float(r["success_rate"]))
    if not by:
        return None
    xs = np.array(sorted(by))
    return xs, np.array([np.mean(by[x]) for x in xs])


def write_outputs(rows, out: Path, eval_every: int, anchors=DEFAULT_ANCHORS, mode: str = "composite",
                  sfx: str | None = None) -> dict:
    rows = sorted(rows, key=lambda r: (int(r["seed"]), int(r["train_steps"])))
    if sfx is None:
        sfx = "" if mode == "composite" else f"_{mode}"
    _write_csv(out / f"curve{sfx}.csv", rows, CURVE_FIELDS)
    summary = summarize(rows, eval_every)
    _write_csv(out / f"summary{sfx}.csv", summary, list(summary[0]) if summary else ["checkpoint"])
    result = {"summary": summary, "steps_to_0.9": steps_to(summary, 0.9),
              "final": summary[-1] if summary else None}
    anchor = read_anchor(anchors)
    if anchor is not None:
        xs, ys = anchor
        hit = xs[np.flatnonzero(ys >= 0.9)]
        result["authors_steps_to_0.9"] = int(hit[0]) if len(hit) else None
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return result
    fig, ax = plt.subplots(figsize=(7, 4))
    if summary:
        x = np.array([r["mean_train_steps"] for r in summary])
        m = np.array([r["success_mean"] for r in summary])
        s = np.array([r["success_std"] for r in summary])
        ax.plot(x, m, "o-", label=f"catmdp zig-zag ({mode}), exact count models ({summary[0]['n_seeds']} seeds)")
        ax.fill_between(x, np.clip(m - s, 0, 1), np.clip(m + s, 0, 1), alpha=0.25)
    if anchor is not None:
        ax.plot(anchor[0], anchor[1], "-", color="gray", label="authors: compositional SAC (CompLift-v1)")
    base = read_anchor(anchors, "BaselineCompLift-v1")
    if base is not None:
        ax.plot(base[0], base[1], ":", color="gray", label="authors: SAC baseline")
    ax.axhline(0.9, color="k", lw=0.5, ls="--")
    ax.set_xscale("symlog", linthresh=1000)
    ax.set_xlim(left=0)
    ax.set_xlabel("simulator steps (training)")
    ax.set_ylabel("success rate (20 episodes)")
    ax.set_ylim(-0.02, 1.02)
    ax.legend(loc="lower right", fontsize=8)
    ax.set_title("robosuite Lift (Panda, OSC_POSITION, 10 Hz)")
    fig.tight_layout()
    fig.savefig(out / f"curve{sfx}.png", dpi=120)
    plt.close(fig)
    return result


def replot(out, eval_every: int = 1000, anchors=DEFAULT_ANCHORS, mode: str = "composite",
           sfx: str | None = None) -> dict:
    """Rewrite the combined CSVs and the PNG from the per-seed curve files (no simulator)."""
    out = Path(out)
    if sfx is None:
        sfx = "" if mode == "composite" else f"_{mode}"
    name = f"curve{sfx}.csv"
    rows = []
    for p in sorted(out.glob(f"seed_*/{name}")):
        with open(p, newline="") as fh:
            rows += list(csv.DictReader(fh))
    return write_outputs(rows, out, eval_every, anchors, mode, sfx)


def main(argv=None) -> int:
    args = _parser().parse_args(argv)
    if args.cmd == "lift":
        res = run_lift(args)
        print(f"steps to mean success >= 0.9: {res['steps_to_0.9']}; final: {res['final']}")
        if "authors_steps_to_0.9" in res:
            print(f"authors (compositional SAC) steps to 0.9: {res['authors_steps_to_0.9']}")
        print(f"wrote {Path(args.out) / 'curve.csv'}, summary.csv" +
              (", curve.png" if (Path(args.out) / "curve.png").exists() else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
