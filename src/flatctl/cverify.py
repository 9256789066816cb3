"""Verification of generated C against the Python law, and the ``flatctl codegen`` glue.

:func:`verify_c` reads the sidecar ``NAME.json`` written by
:func:`flatctl.codegen.generate_c`, rebuilds the controller it names, compiles ``NAME.c``
with a small harness under the strict flags (``-std=c99 -Wall -Wextra -Werror
-pedantic -O2``, plus ``-shared -fPIC``), and compares every entry point with the law
evaluated by ``sympy.lambdify``/numpy (:func:`flatctl.compiled.reference_function`) on
random inputs and on the edge inputs of the pose law (3.11) and the tracker (Example
3.1.1): alpha = 0 and +-pi exactly, delta on its cut, rho = 0, 1e-9 and rho_eps, large
angles, v = 0, -0.0, +-1e-9, +-v_min, -0.3; non-finite entries and dt <= 0 must give a
nonzero return code and u = 0.
"""

from __future__ import annotations

import ctypes
import json
import math
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import cbuild
from . import ctemplates as ct
from .codegen import (ATOL, RTOL, SIDECAR_FORMAT, _entries, _targets, controller_from_spec,
                      generate_c)
from .compiled import reference_function
from .errors import CodegenError, ModelError

__all__ = ["CodegenOutcome", "VerifyReport", "build_controller", "codegen_report", "verify_c"]

#: Half-width of the random inputs by symbol name (angles beyond +-pi exercise the wraps).
_SPAN = {"x": 5.0, "y": 5.0, "theta": 2 * math.pi, "v": 2.0, "x_g": 3.0, "y_g": 3.0,
         "theta_g": math.pi, "x_d": 5.0, "y_d": 5.0, "xd_d": 2.0, "yd_d": 2.0, "xdd_d": 1.0,
         "ydd_d": 1.0}
_BAD = (math.nan, math.inf, -math.inf)
_DP, _IP = cbuild.DOUBLE_P, ctypes.POINTER(ctypes.c_int)


@dataclass(frozen=True)
class VerifyReport:
    """C vs Python on one generated file set. ``passed`` iff every entry of every row has
    ``|c - p| <= ATOL + RTOL*|p|`` (and every bad input gave a nonzero code and u = 0).

    ``max_rel_error`` is taken over entries with p != 0, so values near zero, where the
    absolute error governs, dominate it; ``max_mixed_error`` is ``|c - p| / max(1, |p|)``,
    the one-number summary of the pass rule (<= 1e-12 means agreement).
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
    reference: str = "sympy.lambdify (numpy)"
    tolerance: dict = field(default_factory=lambda: {"atol": ATOL, "rtol": RTOL})

    def __post_init__(self):
        if self.passed and self.failures:
            raise CodegenError("VerifyReport: passed with failures listed.")

    def to_json(self) -> dict:
        return {"name": self.name, "laws": list(self.laws), "passed": self.passed,
                "max_abs_error": self.max_abs_error, "max_rel_error": self.max_rel_error,
                "max_mixed_error": self.max_mixed_error,
                "n_points": self.n_points, "n_edge": self.n_edge, "compiler": self.compiler,
                "flags": list(self.flags), "worst_input": self.worst_input,
                "failures": list(self.failures), "reference": self.reference,
                "tolerance": dict(self.tolerance)}

    def report(self) -> str:
        lines = [f"verify {self.name}: {'PASSED' if self.passed else 'FAILED'} "
                 f"({', '.join(self.laws)})",
                 f"  {self.n_points} random + {self.n_edge} edge inputs, C vs "
                 f"{self.reference}", f"  max abs error {self.max_abs_error:.3g}, max rel "
                 f"error {self.max_rel_error:.3g}, max |c-p|/max(1,|p|) "
                 f"{self.max_mixed_error:.3g} (tolerance {ATOL:g} + {RTOL:g}*|u|)",
                 f"  compiler {self.compiler} {' '.join(self.flags)}"]
        if self.worst_input:
            lines.append(f"  worst input: {self.worst_input}")
        lines += [f"  FAIL {f}" for f in self.failures]
        return "\n".join(lines)


# ---------------------------------------------------------------- inputs
def _random_block(names, rng, n) -> np.ndarray:
    return np.column_stack([rng.uniform(-1, 1, n) * _SPAN.get(nm, 3.0) for nm in names]
                           or [np.zeros(n)])[:, :len(names)]


def _random_rows(law, params, rng, n):
    X, R = _random_block(law.state_names, rng, n), _random_block(law.reference_names, rng, n)
    if law.reference_names == ("x_g", "y_g", "theta_g") and law.state_names[:2] == ("x", "y"):
        k = n // 5  # near the goal: rho from 1e-9 to 1e-2 (inside and outside rho_eps)
        rho, phi = 10 ** rng.uniform(-9, -2, k), rng.uniform(-math.pi, math.pi, k)
        X[:k, 0], X[:k, 1] = R[:k, 0] + rho * np.cos(phi), R[:k, 1] + rho * np.sin(phi)
    M = rng.uniform(-2, 2, (n, len(law.memory)))
    DT = rng.uniform(1e-3, 0.1, n)
    return X, R, M, DT


def _pose_edges(params):
    eps = params.get("rho_eps", 1e-4)
    local = [(-1, 0, 0), (1, 0, math.pi), (-2, 0, 0), (1, 0, 0), (1, 0, 2 * math.pi),
             (1, -0.0, -0.0), (2, 0, -2 * math.pi), (3, 0, 0), (0, 0, 0), (0, 0, 1),
             (0, 0, -1), (0, 0, math.pi), (0, 0, -math.pi), (0, 0, 3 * math.pi), (0, 0, 1e3),
             (1e-9, 0, 0.5), (0, -1e-9, 2), (-1e-9, 1e-9, -3), (eps, 0, 0), (-eps, 0, 1),
             (0.5, 0.5, 3 * math.pi), (-0.5, 0.25, -3 * math.pi), (1, 1, 1e6)]
    goals = [(0, 0, 0), (1.5, -2, 0), (-3, 0.25, 0)]
    X = [(g[0] + a, g[1] + b, th) for g in goals for a, b, th in local]
    R = [g for g in goals for _ in local]
    X += [(2, 1, th) for th in (math.pi / 2, -math.pi / 2, 0.0, 2.5)]
    R += [(2, 1, math.pi / 2)] * 4
    return np.array(X, float), np.array(R, float)


def _speed_values(params):
    vm = params.get("v_min", 1e-4)
    return (0.0, -0.0, 1e-9, -1e-9, vm, -vm, -0.3, 0.3, 1.0)


def _edge_rows(law, params):
    """Finite edge rows (X, R, M, DT) for the law's kind."""
    nx, nr, nm = len(law.states), len(law.reference), len(law.memory)
    if law.reference_names == ("x_g", "y_g", "theta_g"):
        X, R = _pose_edges(params)
        M, DT = np.zeros((len(X), nm)), np.full(len(X), 0.01)
        return X, R, M, DT
    rows = []
    refs = [np.zeros(nr), np.array([1.0, -2.0, 0.5, -0.5, 0.1, 0.2][:nr] + [0.0] * (nr - 6))]
    for v in _speed_values(params):
        for th in (0.0, math.pi, -math.pi / 2):
            for ref in refs:
                x = {"v": v, "theta": th}
                xs = [x.get(s, 0.25 * i) for i, s in enumerate(law.state_names)]
                ms = [v] * nm
                rows.append((xs, list(ref), ms, 0.01))
    X, R, M = (np.array([r[i] for r in rows], float).reshape(len(rows), size)
               for i, size in enumerate((nx, nr, nm)))
    return X, R, M, np.array([r[3] for r in rows], float)


def _bad_rows(law):
    """Rows that must fail: a non-finite entry in each slot, then dt <= 0 / not finite."""
    nx, nr, nm = len(law.states), len(law.reference), len(law.memory)
    base = (np.full(nx, 0.5), np.full(nr, 0.25), np.full(nm, 0.5), 0.01)
    rows = []
    for slot, size in ((0, nx), (1, nr), (2, nm)):
        for i in range(size):
            for bad in _BAD:
                row = [b.copy() if isinstance(b, np.ndarray) else b for b in base]
                row[slot][i] = bad
                rows.append(row)
    if nm:
        rows += [[*base[:3], dt] for dt in (0.0, -0.0, -1e-3, *_BAD)]
    blocks = tuple(np.array([r[i] for r in rows], float).reshape(len(rows), size)
                   for i, size in enumerate((nx, nr, nm)))
    return blocks + (np.array([r[3] for r in rows], float),)


# ---------------------------------------------------------------- build + run
@contextmanager
def _folder(build_dir):
    if build_dir is not None:
        Path(build_dir).mkdir(parents=True, exist_ok=True)
        yield Path(build_dir)
    else:
        with tempfile.TemporaryDirectory(prefix="flatctl-verify-") as tmp:
            yield Path(tmp)


def _harness(name: str, entries) -> str:
    parts = [f'#include "{name}.h"\n']
    for i, e in enumerate(entries):
        parts.append(ct.harness_step(name, e.c_name, i, e.dims, e.memory) if e.memory
                     else ct.harness_static(e.c_name, i, e.dims))
    return "\n".join(parts)


def _build(directory: Path, name: str, entries, folder: Path, compiler: str):
    harness = folder / f"{name}_harness.c"
    harness.write_text(_harness(name, entries))
    lib = folder / f"lib{name}_verify.so"
    flags = (*cbuild.STRICT_FLAGS, *cbuild.SHARED_FLAGS, f"-I{directory}")
    cbuild.run_compiler(cbuild.compile_command(compiler, [directory / f"{name}.c", harness], lib,
                                       flags), f"{name}.c")
    return ctypes.CDLL(str(lib))


def _run_c(lib, index, entry, X, R, M, DT):
    n, nu, nm = len(X), entry.dims[2], len(entry.memory)
    X, R = np.ascontiguousarray(X), np.ascontiguousarray(R if R.size else np.zeros((n, 1)))
    U, MN, RC = np.zeros((n, nu)), np.zeros((n, max(nm, 1))), np.zeros(n, dtype=np.intc)
    fn = getattr(lib, f"flatctl_eval_{index}")
    if nm:
        M, DT = np.ascontiguousarray(M), np.ascontiguousarray(DT)
        fn(ctypes.c_longlong(n), *(a.ctypes.data_as(_DP) for a in (X, R, M, DT, U, MN)),
           RC.ctypes.data_as(_IP))
        return np.hstack([U, MN[:, :nm]]), RC
    fn(ctypes.c_longlong(n), *(a.ctypes.data_as(_DP) for a in (X, R, U)),
       RC.ctypes.data_as(_IP))
    return U, RC


def _python(entry, X, R, M, DT):
    ref = reference_function(entry.law, entry.compiled.params)
    if entry.memory:
        U, MN = ref(X, R, M, DT)
        return np.hstack([U, MN])
    return ref(X, R)


# ---------------------------------------------------------------- compare
def _compare(entry, X, R, M, DT, C, RC, P, acc):
    """Fold one block of finite rows into ``acc`` (errors, worst row, failures)."""
    err = np.abs(C - P)
    ok_p = np.isfinite(P).all(axis=1)
    bad_rc = (RC != 0) & ok_p
    for k in np.flatnonzero(bad_rc)[:3]:
        acc["failures"].append(f"{entry.c_name}: return code {RC[k]} for finite input "
                               f"x={X[k].tolist()}, r={R[k].tolist()}")
    rows = ok_p & (RC == 0)
    scaled = np.where(rows[:, None], err / (ATOL + RTOL * np.abs(P)), 0.0)
    rel = np.where(rows[:, None] & (P != 0), err / np.where(P != 0, np.abs(P), 1.0), 0.0)
    mixed = np.where(rows[:, None], err / np.maximum(1.0, np.abs(P)), 0.0)
    acc["abs"] = max(acc["abs"], float(err[rows].max(initial=0.0)))
    acc["rel"] = max(acc["rel"], float(rel.max(initial=0.0)))
    acc["mixed"] = max(acc["mixed"], float(mixed.max(initial=0.0)))
    k = int(np.argmax(scaled.max(axis=1))) if len(X) else 0
    if len(X) and scaled[k].max() >= acc["worst_scaled"]:
        acc["worst_scaled"] = float(scaled[k].max())
        acc["worst"] = {"entry": entry.c_name, "x": X[k].tolist(), "r": R[k].tolist(),
                        **({"m": M[k].tolist(), "dt": float(DT[k])} if entry.memory else {}),
                        "c": C[k].tolist(), "python": P[k].tolist(),
                        "abs_error": float(err[k].max())}
    for k in np.flatnonzero(scaled.max(axis=1) > 1.0)[:3]:
        acc["failures"].append(f"{entry.c_name}: C {C[k].tolist()} vs Python {P[k].tolist()} "
                               f"at x={X[k].tolist()}, r={R[k].tolist()}")


def _check_bad(entry, X, RC, C, acc):
    for k in np.flatnonzero((RC == 0) | (np.abs(C[:, :entry.dims[2]]) != 0).any(axis=1))[:3]:
        acc["failures"].append(f"{entry.c_name}: expected a nonzero return code and u = 0 for "
                               f"x={X[k].tolist()}; got {RC[k]} and u={C[k].tolist()}")


# ---------------------------------------------------------------- verify_c
def _sidecar(directory: Path, name: str) -> dict:
    paths = _targets(directory, name)
    missing = [p for p in paths if not p.exists()]
    if missing:
        raise CodegenError(f"{missing[0]} is missing. Fix: write the files first with "
                           f"generate_c(controller, {str(directory)!r}, {name!r}).")
    try:
        data = json.loads(paths[2].read_text())
    except json.JSONDecodeError as exc:
        raise CodegenError(f"{paths[2]} is not valid JSON ({exc}). Fix: regenerate the "
                           "files with generate_c(..., force=True).") from None
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT:
        raise CodegenError(f"{paths[2]} is not a flatctl sidecar (format "
                           f"{SIDECAR_FORMAT!r}). Fix: regenerate with generate_c.")
    return data


def _matching(controller, data, path) -> None:
    spec = controller.to_spec()
    want = data["controller"]
    if spec.get("kind") != want.get("kind") or spec["params"] != want.get("params"):
        raise CodegenError(f"{path} describes {want.get('kind')!r} with {want.get('params')}, "
                           f"but the controller given is {spec.get('kind')!r} with "
                           f"{spec['params']}. Fix: pass the controller the files were "
                           "generated from, or regenerate them.")


def verify_c(directory, name: str = "controller", *, controller=None, n_random: int = 10_000,
             seed: int = 0, build_dir=None) -> VerifyReport:
    """Build the generated C with the system compiler and compare it with the Python law.

    Parameters
    ----------
    directory, name : path-like, str
        Where :func:`flatctl.codegen.generate_c` wrote ``NAME.c``/``.h``/``.json``.
    controller : CompiledLaw, optional
        Needed only for laws the sidecar cannot rebuild (kind ``'law'``); checked
        against the sidecar otherwise.
    n_random : int
        Random inputs per entry point (plus the edge inputs).
    seed : int
        Seed of the random inputs.
    build_dir : path-like, optional
        Where the harness and library are built (default: a temporary directory).

    Returns
    -------
    VerifyReport

    Raises
    ------
    CodegenError
        Missing or foreign files, no C compiler ($CC, cc, gcc), or a build error
        (warnings are errors under the strict flags).
    """
    directory, name = Path(directory), ct.check_identifier(name)
    data = _sidecar(directory, name)
    controller = controller or controller_from_spec(data["controller"])
    _matching(controller, data, _targets(directory, name)[2])
    compiler = cbuild.find_compiler()
    if compiler is None:
        raise CodegenError("No C compiler found ($CC, cc, gcc); cannot verify the generated "
                           "C. Fix: install gcc or set CC.")
    entries = _entries(controller, name)
    rng = np.random.default_rng(seed)
    acc = {"abs": 0.0, "rel": 0.0, "mixed": 0.0, "worst": None, "worst_scaled": -1.0,
           "failures": []}
    n_edge = 0
    with _folder(build_dir) as folder:
        lib = _build(directory, name, entries, folder, compiler)
        for i, e in enumerate(entries):
            params = dict(e.compiled.params)
            for block in (_random_rows(e.law, params, rng, n_random), _edge_rows(e.law, params)):
                C, RC = _run_c(lib, i, e, *block)
                _compare(e, *block, C, RC, _python(e, *block), acc)
            bad = _bad_rows(e.law)
            C, RC = _run_c(lib, i, e, *bad)
            _check_bad(e, bad[0], RC, C, acc)
            n_edge += len(_edge_rows(e.law, params)[0]) + len(bad[0])
    return VerifyReport(name, tuple(e.law.name for e in entries), acc["abs"], acc["rel"],
                        acc["mixed"], n_random * len(entries), n_edge, Path(compiler).name,
                        (*cbuild.STRICT_FLAGS, *cbuild.SHARED_FLAGS), not acc["failures"],
                        acc["worst"], tuple(acc["failures"][:10]))


# ---------------------------------------------------------------- CLI glue
@dataclass(frozen=True)
class CodegenOutcome:
    """What ``flatctl codegen`` did: the files written and, with ``--check``, the report."""

    result: object
    verification: VerifyReport | None = None

    @property
    def exit_code(self) -> int:
        """0, or 1 when the check ran and failed."""
        return 0 if self.verification is None or self.verification.passed else 1

    def to_json(self) -> dict:
        return {**self.result.to_json(), "check": None if self.verification is None
                else self.verification.to_json()}

    def report(self) -> str:
        text = self.result.report()
        return text if self.verification is None else text + "\n" + self.verification.report()


_POSE_KEYS = ("k1", "k2", "k3", "v_max", "omega_max", "rho_eps", "saturation", "goal",
              "backend")
_TRACKER_KEYS = ("kp", "kd", "poles", "v_min", "a_max", "omega_max", "direction", "backend")


def build_controller(kind: str, **options):
    """The controller ``flatctl codegen KIND`` compiles; None values mean "default".

    ``kind='pose'`` takes k1, k2, k3, v_max, omega_max, rho_eps, saturation, goal;
    ``kind='tracker'`` takes kp and kd (a number or an (x, y) pair) or poles (one pole
    set, or two for per-axis gains), v_min, a_max, omega_max, direction; both take
    backend (see :class:`~flatctl.compiled.CompiledLaw`).

    Raises
    ------
    ModelError
        Unknown kind or option, kp/kd together with poles, or bad values.

    Examples
    --------
    >>> build_controller("tracker", poles=[-1, -2]).params["kd_y"]
    3.0
    """
    from .controllers import FlatTracker, PoseController
    keys = {"pose": _POSE_KEYS, "tracker": _TRACKER_KEYS}.get(kind)
    if keys is None:
        raise ModelError(f"codegen knows the controllers 'pose' and 'tracker'; got {kind!r}.")
    given = {k: v for k, v in options.items() if v is not None}
    unknown = sorted(set(given) - set(keys))
    if unknown:
        raise ModelError(f"codegen {kind}: unknown options {unknown}; known: {list(keys)}.")
    if kind == "pose":
        if "goal" in given:
            given["goal"] = tuple(given["goal"])
        return PoseController(**given)
    poles = given.pop("poles", None)
    if poles is not None:
        if "kp" in given or "kd" in given:
            raise ModelError("codegen tracker: give either --kp/--kd or --poles, not both.")
        return FlatTracker.from_poles(poles, **given)
    if "kp" not in given or "kd" not in given:
        raise ModelError("codegen tracker needs --kp and --kd (e.g. --kp 2,2 --kd 2,2) or "
                         "--poles (e.g. --poles=-1,-2).")
    return FlatTracker(**given)


def codegen_report(kind: str, out, *, name: str | None = None, force: bool = False,
                   check: bool = False, build_dir=None, **options) -> CodegenOutcome:
    """``flatctl codegen KIND --out DIR [--name N] [--force] [--check] [options]``.

    Builds the controller (:func:`build_controller`), writes the files
    (:func:`flatctl.codegen.generate_c`) and, with ``check``, runs :func:`verify_c`.
    Print ``outcome.report()`` (or ``outcome.to_json()``) and exit with
    ``outcome.exit_code``; a :class:`~flatctl.errors.FlatctlError` or ``ValueError`` is
    bad input (exit 2).
    """
    controller = build_controller(kind, **options)
    name = name or ("pose_controller" if kind == "pose" else "tracker")
    result = generate_c(controller, out, name=name, force=force)
    report = verify_c(out, name, controller=controller, build_dir=build_dir) if check else None
    return CodegenOutcome(result, report)
