"""What code generation returns: :class:`CodegenResult` (the files written) and
:class:`VerifyReport` (C against Python), with :func:`json_safe` for their JSON."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

from ..errors import CodegenError
from ..symbolic import short
from ._sidecar import ATOL, FLOAT_RANGE_TOL, RTOL

__all__ = ["CodegenResult", "VerifyReport", "json_safe"]


@dataclass(frozen=True, repr=False)
class CodegenResult:
    """What :func:`generate_c` wrote."""

    name: str
    directory: Path
    files: tuple[Path, ...]
    entry_points: tuple[str, ...]
    spec: dict = field(repr=False)
    precision: str = "double"

    def to_json(self) -> dict:
        return {"name": self.name, "directory": str(self.directory), "precision": self.precision,
                "files": [p.name for p in self.files], "entry_points": list(self.entry_points),
                "controller": self.spec}

    def __repr__(self) -> str:
        files = ", ".join(p.name for p in self.files)
        return (f"CodegenResult({short(self.name, 40)!r}, files=({short(files)}) in "
                f"{short(Path(self.directory).name, 40)!r}, entry points="
                f"({short(', '.join(self.entry_points))}), {self.precision})")

    def report(self) -> str:
        ps = ", ".join(f"{k}={_number(v)}" for k, v in self.spec["params"].items())
        return (f"wrote {', '.join(p.name for p in self.files)} in {self.directory} "
                f"({self.precision})\nentry points: {', '.join(self.entry_points)}\n"
                f"{self.spec['kind']}: {ps}")


def _number(v) -> str:
    """A parameter as the report shows it: ``20`` for 20.0, else the exact repr."""
    if isinstance(v, float) and v.is_integer() and abs(v) < 1e15:
        return str(int(v))
    return repr(v)


def json_safe(obj):
    """``obj`` with every non-finite float as the string 'nan', 'inf' or '-inf'."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else ("nan" if math.isnan(obj) else
                                               ("inf" if obj > 0 else "-inf"))
    if isinstance(obj, dict):
        return {k: json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    return obj


@dataclass(frozen=True, repr=False)
class VerifyReport:
    """C vs Python on one generated file set; ``passed`` iff nothing failed.

    ``max_abs_error``, ``max_rel_error`` (over p != 0) and ``max_mixed_error``
    (``|c - p| / max(1, |p|)``) are taken over the well-conditioned rows;
    ``max_range_error`` is ``|c - p|`` as a fraction of each output's range (the float
    accuracy measure). ``n_refused`` rows are those where Python gives no command and C
    returned an error with u = 0 as it must; ``n_ill_conditioned`` rows differed by more
    than the tolerance but the law takes C's value within 16 ulps of the inputs.
    """

    name: str
    laws: tuple[str, ...]
    max_abs_error: float
    max_rel_error: float
    max_mixed_error: float
    n_points: int
    n_edge: int
    compiler: str
    flags: tuple[str, ...]
    passed: bool
    worst_input: dict | None
    failures: tuple[str, ...] = ()
    reference: str = "sympy.lambdify (numpy), range rule"
    tolerance: dict = field(default_factory=lambda: {"atol": ATOL, "rtol": RTOL})
    precision: str = "double"
    max_range_error: float = 0.0
    n_refused: int = 0
    n_ill_conditioned: int = 0
    n_law_nonfinite: int = 0
    #: rows where the C returned a solver's documented fallback (an MPC's ERR_SOLVER)
    n_fallback: int = 0

    def __post_init__(self):
        if self.passed and self.failures:
            raise CodegenError("VerifyReport: passed with failures listed.")

    def to_json(self) -> dict:
        return json_safe({
            "name": self.name, "laws": list(self.laws), "passed": self.passed,
            "precision": self.precision, "max_abs_error": self.max_abs_error,
            "max_rel_error": self.max_rel_error, "max_mixed_error": self.max_mixed_error,
            "max_range_error": self.max_range_error, "n_points": self.n_points,
            "n_edge": self.n_edge, "n_refused": self.n_refused,
            "n_ill_conditioned": self.n_ill_conditioned,
            "n_law_nonfinite": self.n_law_nonfinite, "n_fallback": self.n_fallback,
            "compiler": self.compiler,
            "flags": list(self.flags), "worst_input": self.worst_input,
            "failures": list(self.failures), "reference": self.reference,
            "tolerance": dict(self.tolerance)})

    def __repr__(self) -> str:
        verdict = "passed" if self.passed else f"FAILED ({len(self.failures)} failures)"
        return (f"VerifyReport({short(self.name, 40)!r}, {verdict}, laws="
                f"({short(', '.join(self.laws))}), {self.n_points} random + {self.n_edge} "
                f"edge inputs, max |c-p|/max(1,|p|) {self.max_mixed_error:.3g}, "
                f"{self.precision})")

    def report(self) -> str:
        tol = (f"{self.tolerance['atol_scaled']:g}*max(1,|p|)"
               if "atol_scaled" in self.tolerance else
               f"{ATOL:g} + {RTOL:g}*|u|" if self.precision == "double" else
               f"{FLOAT_RANGE_TOL:g} of each output's range")
        lines = [f"verify {self.name}: {'PASSED' if self.passed else 'FAILED'} "
                 f"({', '.join(self.laws)}; {self.precision})",
                 f"  {self.n_points} random + {self.n_edge} edge/range/bad inputs, C vs "
                 f"{self.reference}",
                 f"  max abs error {self.max_abs_error:.3g}, max rel error "
                 f"{self.max_rel_error:.3g}, max |c-p|/max(1,|p|) {self.max_mixed_error:.3g}, "
                 f"max |c-p|/range {self.max_range_error:.3g} (tolerance {tol})",
                 f"  {self.n_refused} rows refused as the law requires (error code, u = 0); "
                 f"{self.n_ill_conditioned} ill-conditioned at {self.precision} resolution; "
                 f"{self.n_law_nonfinite} in the operating range where the law itself has no "
                 "finite command",
                 f"  compiler {self.compiler} {' '.join(self.flags)}"]
        if self.n_fallback:
            lines.insert(-1, f"  {self.n_fallback} rows where the QP was not solved: C and "
                             "Python both gave the documented fallback (the previous plan's "
                             "input), checked like the others")
        if self.worst_input:
            lines.append(f"  worst input: {self.worst_input}")
        lines += [f"  FAIL {f}" for f in self.failures]
        return "\n".join(lines)
