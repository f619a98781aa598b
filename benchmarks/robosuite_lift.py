"""Full robosuite Lift study (a script, not a test).

    /work/venv-robo/bin/python benchmarks/robosuite_lift.py --steps 13000 --seeds 3 \
        --out /tmp/robosuite_lift

Runs ``robosuite_bridge.cli`` ``lift`` (resumable: re-running continues from the
stored samples), then prints the measured numbers the issue asks for: success vs
simulator steps (mean, std, min, max over seeds), steps until mean success >= 0.9,
final success, simulator throughput, and the authors' compositional SAC reference
(steps to 0.9 from /work/shared/anchors/composex_eval_curves.csv).  Writes
``results.json`` beside the curve CSV and PNG.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import benchmarks._blas  # noqa: E402, F401  (before numpy: the same kernels on every x86 CPU)

# isort: split
from robosuite_bridge.cli import _parser, run_lift  # noqa: E402


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=13000)
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default="/tmp/robosuite_lift")
    ap.add_argument("--eval-every", type=int, default=1000)
    ap.add_argument("--eval-episodes", type=int, default=20)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--solve-mode", default="composite", choices=("composite", "stitched"))
    ap.add_argument("--speed-edges", default=None)
    ap.add_argument("--stay", default=None, choices=("yes", "no"))
    ap.add_argument("--xy-hold-gain", default=None)
    ap.add_argument("--reward-mode", default="sample", choices=("sample", "potential"))
    ap.add_argument("--pessimism", default="0")
    a = ap.parse_args(argv)
    args = _parser().parse_args(["lift", "--steps", str(a.steps), "--seeds", str(a.seeds), "--out", a.out,
                                 "--eval-every", str(a.eval_every), "--eval-episodes", str(a.eval_episodes),
                                 "--workers", str(a.workers), "--solve-mode", a.solve_mode,
                                 "--reward-mode", a.reward_mode, "--pessimism", a.pessimism]
                        + ([] if a.speed_edges is None else ["--speed-edges", a.speed_edges])
                        + ([] if a.stay is None else ["--stay", a.stay])
                        + ([] if a.xy_hold_gain is None else ["--xy-hold-gain", a.xy_hold_gain]))
    t0 = time.time()
    res = run_lift(args)
    wall = time.time() - t0
    import csv

    sfx = ("" if a.solve_mode == "composite" else f"_{a.solve_mode}") + \
        ("" if not float(a.pessimism) else f"_p{float(a.pessimism):g}")
    rows = list(csv.DictReader(open(Path(a.out) / f"curve{sfx}.csv")))
    train = sum(int(r["train_steps"]) for r in rows if int(r["train_steps"]) == max(
        int(q["train_steps"]) for q in rows if q["seed"] == r["seed"]))
    evals = sum(int(r["eval_steps"]) for r in rows)
    res.update({"wall_s_this_call": round(wall, 1), "train_steps_total": train, "eval_steps_total": evals,
                "resets_total": sum(int(r["resets"]) for r in rows if int(r["train_steps"]) == max(
                    int(q["train_steps"]) for q in rows if q["seed"] == r["seed"]))})
    if wall > 1:
        res["sim_steps_per_s_incl_overhead"] = round((train + evals) / wall, 1)
    print(f"{'ckpt':>6} {'steps':>8} {'mean':>6} {'std':>6} {'min':>5} {'max':>5}")
    for r in res["summary"]:
        print(f"{r['checkpoint']:>6} {r['mean_train_steps']:>8.0f} {r['success_mean']:>6.3f} "
              f"{r['success_std']:>6.3f} {r['success_min']:>5.2f} {r['success_max']:>5.2f}")
    print(json.dumps({k: v for k, v in res.items() if k != "summary"}, indent=1, default=str))
    (Path(a.out) / f"results{sfx}.json").write_text(json.dumps(res, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
