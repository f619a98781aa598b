"""Round 46's curves in the authors' episode (docs/rounds/round_46.md).

    python3 docs/runs/round46/curves46.py ARM TASK METHOD SRC SEED...

Each seed's ``SRC/TASK/METHOD/seed_K/curve.csv`` with every checkpoint's evaluation replaced by the
same model's in the authors' episode: ``/tmp/c46ARM_K`` (``--heldout 10 --placements K,1000000 --upto
T --authors-episode on``) for each checkpoint but the last, ``/tmp/e46ARMo_K`` (the final model on the
same placements) for the last; written with the run's ``spec.json`` to
``/tmp/sum46ARM/TASK/METHOD/seed_K/`` for ``robosuite_study.py --summary``.  Each replacing row must
be of the checkpoint's own 10 placements.
"""

import csv
import shutil
import sys
from pathlib import Path

KEYS = ("success_rate", "eval_episodes", "eval_steps", "fallback_steps", "outcomes", "placements", "episode_outcomes",
        "episode_steps")


def main(arm: str, task: str, method: str, src: str, *seeds: str) -> None:
    for s in seeds:
        run = Path(src) / task / method / f"seed_{s}"
        rows = list(csv.DictReader(open(run / "curve.csv")))
        out = Path(f"/tmp/sum46{arm}") / task / method / f"seed_{s}"
        out.mkdir(parents=True, exist_ok=True)
        shutil.copy(run / "spec.json", out / "spec.json")
        new = []
        for k, r in enumerate(rows):
            f = (Path(f"/tmp/e46{arm}o_{s}") / task / method / f"heldout_authorson_at{s}-1000000.csv"
                 if k == len(rows) - 1 else Path(f"/tmp/c46{arm}_{s}") / task / method /
                 f"heldout_authorson_at{s}-1000000_upto{r['train_steps']}.csv")
            (h,) = list(csv.DictReader(open(f)))
            if not (int(h["eval_episodes"]) == int(r["eval_episodes"]) == 10 and h["placements"] == f"{s},1000000"):
                raise SystemExit(f"{f}: not the checkpoint's own 10 placements")
            new.append(r | {key: h.get(key, "") for key in KEYS})
        with open(out / "curve.csv", "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(new[0]))
            w.writeheader()
            w.writerows(new)
        print(out, " ".join(r["success_rate"] for r in new))


if __name__ == "__main__":
    main(*sys.argv[1:])
