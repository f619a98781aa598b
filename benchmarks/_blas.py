"""Imported by the simulator scripts before numpy: OpenBLAS's kernels pinned to ``Haswell``.

OpenBLAS picks its kernels for the CPU when it is loaded, and robosuite's controllers compute
through it, so one command drew different runs on two machines: Can seed 0 took 77 episodes
to its 5k checkpoint on the Intel Xeon of rounds 1-21 and 78 on an AMD EPYC, whose default
kernels are ``Cooperlake`` (AVX-512).  With ``OPENBLAS_CORETYPE=Haswell`` (AVX2) the AMD
machine reproduces the Xeon's runs sample for sample (docs/robosuite_study.md, round 23).  An
``OPENBLAS_CORETYPE`` already in the environment wins: rounds 22-23 ran with ``Cooperlake``."""

import os
import platform

CORETYPE = "Haswell"

if platform.machine().lower() in ("x86_64", "amd64"):
    os.environ.setdefault("OPENBLAS_CORETYPE", CORETYPE)
