"""The simulator scripts pin OpenBLAS's kernels before numpy loads it (``benchmarks/_blas.py``):
runs drawn on two CPUs differed by their default kernels (docs/robosuite_study.md, round 23)."""

import ast
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCRIPTS = ("robosuite_study.py", "robosuite_diagnose.py", "robosuite_lift.py")
CORE = """
import ctypes, glob, os, sys
sys.path.insert(0, {root!r})
import benchmarks._blas
import numpy
libs = glob.glob(os.path.join(os.path.dirname(numpy.__file__) + ".libs", "*openblas*"))
name = None
for lib in libs:
    for sym in ("openblas_get_corename64_", "scipy_openblas_get_corename64_", "openblas_get_corename"):
        f = getattr(ctypes.CDLL(lib), sym, None)
        if f is not None:
            f.restype = ctypes.c_char_p
            name = f().decode()
print(os.environ.get("OPENBLAS_CORETYPE"), name)
"""


@pytest.mark.parametrize("script", SCRIPTS)
def test_each_simulator_script_pins_the_kernels_before_anything_imports_numpy(script):
    tree = ast.parse((ROOT / "benchmarks" / script).read_text())
    stdlib = set(sys.stdlib_module_names) | {"__future__"}
    first = next(n for n in tree.body if isinstance(n, ast.Import | ast.ImportFrom)
                 and (n.names[0].name if isinstance(n, ast.Import) else n.module).split(".")[0] not in stdlib)
    assert isinstance(first, ast.Import) and first.names[0].name == "benchmarks._blas", script


@pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"), reason="OpenBLAS core types are x86's")
def test_the_pin_loads_the_haswell_kernels_and_yields_to_one_already_set():
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_CORETYPE"}
    run = [sys.executable, "-c", CORE.format(root=str(ROOT))]
    var, name = subprocess.run(run, env=env, capture_output=True, text=True, check=True).stdout.split()
    assert var == "Haswell"
    assert name in ("None", "Haswell"), name  # None: this numpy's OpenBLAS does not name its core
    var, name = subprocess.run(run, env=env | {"OPENBLAS_CORETYPE": "Sandybridge"}, capture_output=True,
                               text=True, check=True).stdout.split()
    assert var == "Sandybridge" and name in ("None", "Sandybridge"), name
