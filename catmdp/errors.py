"""Typed exceptions of catmdp, all in one module.

Every error names the offending state or action (by index, and by label where
the MDP carries labels) so that bad input never surfaces as a numpy crash.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass


class CatMDPError(Exception):
    """Base class of every error raised by catmdp."""


class MDPValidationError(CatMDPError, ValueError):
    """An MDP's data violates Definition 1 (shapes, ranges, distributions)."""


class ExactOverflowError(CatMDPError, OverflowError):
    """An exact rational does not fit the 63-bit integer representation."""


class MorphismError(CatMDPError, ValueError):
    """A pair (f, g) violates one of the three conditions of a morphism.

    ``violations`` lists each failing (condition, action, lhs, rhs).
    """

    def __init__(self, message: str, violations: tuple = ()):
        super().__init__(message)
        self.violations = tuple(violations)


class CompositionError(CatMDPError, ValueError):
    """Two morphisms do not compose: the target of one is not the source of the other."""


class FactorizationError(CatMDPError, ValueError):
    """A morphism does not factor through the given one."""


class ColimitError(CatMDPError, ValueError):
    """A diagram or cocone is malformed, or an input map is not a morphism."""


class ZigZagError(CatMDPError, ValueError):
    """A zig-zag diagram is malformed (lengths, sources, targets, subprocess legs)."""


class SolverError(CatMDPError, ValueError):
    """A solver was given an unsupported problem (e.g. gamma = 1 with a non-terminating policy)."""


class ConvergenceError(SolverError):
    """An iterative solver hit its iteration limit before its error bound was met."""


class FileFormatError(CatMDPError, ValueError):
    """A file is missing, corrupt, truncated, or not of the expected format."""


class ConfigurationError(CatMDPError, ValueError):
    """An option, mode, method, phase or discretizer setting is not one the code supports,
    or data do not match it (the robosuite bridge's bad input; names the offending value)."""


@dataclass(frozen=True)
class Violation:
    """One failed condition of a morphism at one source action (or state)."""

    condition: str  # "psi", "T", "R", or a structural name
    index: int  # source action (or state) index
    where: str  # human-readable name of the action/state
    lhs: object
    rhs: object

    def __str__(self) -> str:
        left, right = _SIDES.get(self.condition, ("lhs", "rhs"))
        return f"[{self.condition}] at {self.where}: {left} = {_fmt(self.lhs)} but {right} = {_fmt(self.rhs)}"


_SIDES = {
    "psi": ("f(psi1(a))", "psi2(g(a))"),
    "T": ("f_* T1(a)", "T2(g(a))"),
    "R": ("R1(a)", "R2(g(a))"),
}


def _fmt(x) -> str:
    if isinstance(x, dict):
        return "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in x.items()) + "}"
    if isinstance(x, float):
        return f"{x:.12g}"
    return str(x)


BAD_INPUT = 2
"""The exit status of a command given bad input (``catmdp``'s CLI and the benchmark scripts)."""


def run_reporting(main, prog: str, argv=None) -> int:
    """``main(argv)``, with bad input (a CatMDPError, or a missing file) reported as one line
    ``prog: error: ...`` on stderr and exit status ``BAD_INPUT`` instead of a traceback."""
    try:
        return int(main(argv) or 0)
    except (CatMDPError, FileNotFoundError) as exc:
        print(f"{prog}: error: {str(exc).splitlines()[0]}", file=sys.stderr)
        return BAD_INPUT
