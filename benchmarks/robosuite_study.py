"""The paper's section 4.2 on robosuite: Lift, Stack, Nut assembly, Pick-and-place can.

    /work/venv-robo/bin/python benchmarks/robosuite_study.py --tasks lift,stack,nut,can \
        --methods compositional,baseline,reuse,recycle --steps N --seeds K --out DIR

Writes DIR/curves.csv (every checkpoint of every task/method/seed), DIR/<task>/<method>/
seed_<k>/{curve.csv,samples.npz} and DIR/<task>.png (our curves with the authors' runs
from /work/shared/anchors/composex_eval_curves.csv on the same axes).  See
docs/robosuite_study.md and robosuite_bridge/study.py.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import benchmarks._blas  # noqa: E402, F401  (before numpy: the same kernels on every x86 CPU)

# isort: split
from catmdp.errors import run_reporting  # noqa: E402
from robosuite_bridge.study import main  # noqa: E402

if __name__ == "__main__":
    raise SystemExit(run_reporting(main, Path(__file__).name))
