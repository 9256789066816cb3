"""C for a solver step (a :class:`~flatctl.compile.SolverEntry`, e.g. the MPC tracker's), in
one C file.

:func:`flatctl.codegen.generate_c` writes a controller whose entry is a solver step here:
its SX pieces (the C toolchain's :class:`~flatctl._c.IterativeStep`: linearization,
interior start, one iteration, finish) each become one static straight-line function
(the emitter of every law), and the entry points loop over them by the rule of
:meth:`flatctl._c.IterativeStep.loop` (the Python step's): with the early exit at most
``max_iterations`` iterations, so a step has a known worst-case cost, breaking out once
the subproblem is solved; without, exactly ``iterations``, with no branch on data beyond
the checks; then the polish. Double precision only (the interior point drives slacks to
1e-9 and below).

Entry points (``NAME.h`` documents them; the conventions of the other laws):

- ``int NAME_step(NAME_state *s, const double x[NX], const double ref[NR], double dt,
  double u[NU])``: one sample. Returns ``NAME_OK``; ``NAME_ERR_SOLVER`` when the QP was not
  solved -- then u is the **fallback**: the last iterate's first input when that iterate
  is finite and primal feasible (it becomes the warm start), else the previous plan's
  input for this step, the previous plan kept, shifted; within the bounds either way --
  or an input error code (NULL, non-finite x, ref or carried state, a dt that is not
  ``NAME_DT`` within a relative 1e-9, a non-finite finish) with u = the safe command
  (0 clipped into the input bounds: ``NAME_SAFE_U``) and the carried state unchanged;
- ``int NAME_init_from_ref(NAME_state *s, const double ref[NR])``: the cold start (the
  entry's ``cold_start``: for the MPC the plan is the reference window) -- call it before
  the first step;
- ``void NAME_init(NAME_state *s, const double m0[NM])``: set the carried state
  (warm start and counters) as the Python controller's ``memory`` holds it.

``NAME_test.c`` holds vectors computed by the entry's independent reference
(:func:`solver_vectors`); :func:`verify_solver_c` compares the built C with it on many
rows.
"""

from __future__ import annotations

import ctypes
import hashlib
import json
import tempfile
from collections.abc import Mapping
from pathlib import Path

import casadi as ca
import numpy as np

from .._c import (
    SHARED_FLAGS,
    STRICT_C_FLAGS,
    build_library,
    check_identifier,
    emit_function,
    finiteness_helpers,
    include_guard,
    precision_of,
    require_compiler,
)
from .._files import ensure_folder, write_file, write_files
from .._version import __version__
from ..compile import SolverEntry
from ..errors import CodegenError, OutputExistsError
from . import _templates as ct
from ._kit import c_conflicts, kit_files, kit_owned
from ._reports import CodegenResult, VerifyReport
from ._sidecar import SIDECAR_FORMAT, check_matching, read_sidecar, targets

__all__ = ["SOLVER_ATOL", "SOLVER_CODES", "solver_vectors", "verify_solver_c",
           "write_solver_c"]

#: Return codes of the MPC's entry points: those of every law, and the solver's own.
SOLVER_CODES = (*((code, value, "dt is NaN, infinite, <= 0 or not the step's NAME_DT (within a "
                                  "relative 1e-9): the MPC predicts with its own dt")
                   if code == "ERR_DT" else (code, value, text)
                   for code, value, text in ct.RETURN_CODES),
                ("ERR_SOLVER", 7, "the QP was not solved (not converged or not finite): u is "
                                  "the fallback, the last iterate's input when it is finite "
                                  "and primal feasible (then the warm start), else the "
                                  "previous plan's input for this step (that plan kept, "
                                  "shifted); within the bounds"))
_CODE = {s: v for s, v, _ in SOLVER_CODES}
#: C vs Python for the MPC: |c - p| <= SOLVER_ATOL * max(1, |p|) on u and on the carried
#: plan and multipliers. Both run the same arithmetic in a different order (flatctl's
#: emitter vs CasADi's code generator); up to ten interior-point iterations and a
#: Cholesky per stage amplify the last-place differences to ~1e-10 at most on the rows
#: checked. (The early exit compares mu with EXIT_MU in both: only a mu within ~1e-10
#: relative of it could stop the two after different counts.)
SOLVER_ATOL = 1e-7


# ---------------------------------------------------------------- C text
def _step_entry(entry: SolverEntry, name: str) -> str:
    step = entry.step
    n, up = step.sizes, name.upper()
    nz, nl, nh = n["nz"], n["nl"], n["nh"]
    cur = step.multipliers("cur")
    finite = (f"finite = !{name}_bad_n(z[cur], {nz})"
              + (f" && !{name}_bad_n(ll[cur], {nl})" if nl else "")
              + (f" && !{name}_bad_n(lu[cur], {nh})" if nh else "") + ";")
    lines = [f"int {name}_step({name}_state *s, const double x[{up}_NX], "
             f"const double ref[{up}_NR], double dt, double u[{up}_NU])", "{",
             f"  static const double safe[{up}_NU] = {up}_SAFE_U;",
             f"  double out[{up}_NU] = {{0.0}}, mn[{up}_NM];",
             f"  double {step.iterate_arrays()};", *(f"  {v}" for v in step.locals("double")),
             "  int rc;",
             f"  if (!u) return {up}_ERR_NULL;",
             f"  if (!s || !x || !ref) rc = {up}_ERR_NULL;",
             f"  else if ({name}_bad_n(x, {up}_NX)) rc = {up}_ERR_STATE;",
             f"  else if ({name}_bad_n(ref, {up}_NR)) rc = {up}_ERR_REF;",
             f"  else if ({name}_bad_n(s->m, {up}_NM)) rc = {up}_ERR_MEMORY;",
             f"  else if ({name}_bad(dt) || !(fabs(dt - {up}_DT) <= 1e-9 * {up}_DT)) "
             f"rc = {up}_ERR_DT;", "  else {",
             *step.load_iterate("s->m", "    ")]
    # the loop of the step (the same lines as the tracker's native C); the solved test on
    # the exponent bits, which -ffast-math cannot fold away
    lines += [*step.loop(name, "    "),
              *step.verdict(name, "    ", [finite], good=lambda v: f"!{name}_bad({v})"),
              f"    if ({name}_finish(z[cur]{cur}, s->m, ok ? 1.0 : 0.0, feasible ? 1.0 : "
              "0.0, out, mn)) {",
              f"      rc = {up}_ERR_RANGE;", "    } else {",
              "      memcpy(s->m, mn, sizeof mn);",
              f"      rc = ok ? {up}_OK : {up}_ERR_SOLVER;", "    }", "  }",
              f"  if (rc != {up}_OK && rc != {up}_ERR_SOLVER) {{",
              f"    for (k = 0; k < {up}_NU; ++k) out[k] = safe[k];", "  }",
              f"  for (k = 0; k < {up}_NU; ++k) u[k] = out[k];", "  return rc;", "}", ""]
    return "\n".join(lines)


def _cold_start(entry: SolverEntry, name: str) -> str:
    """``NAME_cold_start(ref, m0)``: the entry's cold start through the emitter."""
    n = entry.step.sizes
    text, _ = emit_function(entry.cold_start, name=name, function=f"{name}_cold_start",
                            signature=f"const double r[{n['nr']}], double m0[{n['nm']}]",
                            inputs=[lambda nz: f"r[{nz}]"], arguments=["r"], outputs=["m0"],
                            prec=precision_of("double"), checks=False)
    return text


def _init_entries(name: str) -> str:
    up = name.upper()
    return "\n".join([
        f"void {name}_init({name}_state *s, const double m0[{up}_NM])", "{",
        "  if (s && m0) memcpy(s->m, m0, sizeof s->m);", "}", "",
        f"int {name}_init_from_ref({name}_state *s, const double ref[{up}_NR])", "{",
        "  int i;", f"  if (!s) return {up}_ERR_NULL;",
        f"  for (i = 0; i < {up}_NM; ++i) s->m[i] = 0.0;",
        f"  if (!ref) return {up}_ERR_NULL;",
        f"  if ({name}_bad_n(ref, {up}_NR)) return {up}_ERR_REF;",
        f"  (void){name}_cold_start(ref, s->m);", f"  return {up}_OK;", "}", ""])


def _header(entry: SolverEntry, name: str) -> str:
    n, up, guard = entry.step.sizes, name.upper(), include_guard(name)
    codes = "\n".join(f"#define {up}_{s} {v}" for s, v, _ in SOLVER_CODES)
    docs = "\n".join(f" *   {up}_{s} = {v}: {d.replace('NAME_', up + '_')}"
                     for s, v, d in SOLVER_CODES)
    sizes = "\n".join(f"#define {up}_{k.upper()} {v}" for k, v in
                      (("nx", n["nx"]), ("nu", n["nu"]), ("nr", n["nr"]), ("nm", n["nm"])))
    safe = ", ".join(repr(v) for v in entry.step.error_values())
    sizes += (f"\n\n/* The only sample time {name}_step accepts (within a relative 1e-9), and "
              "the command it\n   gives when it refuses its inputs (0 clipped into the input "
              f"bounds). */\n#define {up}_DT {entry.dt!r}\n#define {up}_SAFE_U {{{safe}}}\n")
    return (f"/*\n{_doc(entry, name)}\n *\n * Return codes:\n{docs}\n */\n"
            f"#ifndef {guard}\n#define {guard}\n\n#ifdef __cplusplus\nextern \"C\" {{\n#endif\n\n"
            f"{codes}\n\n/* Sizes: state, command, reference row, carried state. */\n{sizes}\n"
            + entry.step.defines(name) + "\n"
            f"/* The carried state: the warm start (shifted), the bound multipliers and the\n"
            f"   counters (the layout of the Python controller's memory). */\n"
            f"typedef struct {{ double m[{up}_NM]; }} {name}_state;\n\n"
            + "\n".join(f"{p};" for p in _prototypes(name)) + "\n"
            f"/* Runs the test vectors of {name}_test.c on this target: 0 when all pass. */\n"
            f"int {name}_selftest(void);\n\n#ifdef __cplusplus\n}}\n#endif\n\n"
            f"#endif /* {guard} */\n")


def _prototypes(name: str) -> list[str]:
    up = name.upper()
    return [f"void {name}_init({name}_state *s, const double m0[{up}_NM])",
            f"int {name}_init_from_ref({name}_state *s, const double ref[{up}_NR])",
            f"int {name}_step({name}_state *s, const double x[{up}_NX], "
            f"const double ref[{up}_NR], double dt, double u[{up}_NU])"]


def _doc(entry: SolverEntry, name: str) -> str:
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # missing from CasADi's stubs
    lines = [f" * {name}: generated by flatctl {__version__} (CasADi {casadi_version}), "
             "precision double.", " *", *(f" * {line}" for line in entry.doc)]
    return "\n".join(lines).replace("*/", "* /")


def _source(entry: SolverEntry, name: str, prec) -> str:
    head = (f"/*\n{_doc(entry, name)}\n *\n * Build: cc -std=c99 -O2 -c {name}.c (link "
            "with -lm). Finiteness is tested on the exponent bits (holds under -ffast-math).\n"
            " */\n#include <float.h>\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n"
            f"#include \"{name}.h\"\n\n{prec.static_assertion(name)}\n")
    return (head + finiteness_helpers(name, prec, vectors=True, nan=False) + "\n"
            + "\n".join(entry.step.pieces(name, prec)) + "\n" + _cold_start(entry, name)
            + "\n/* ---- entry points ---- */\n" + _init_entries(name) + "\n"
            + _step_entry(entry, name))


# ---------------------------------------------------------------- vectors
def _expected(entry: SolverEntry, X, R, M):
    fn, dt = entry.reference, entry.dt
    us, ms = [], []
    for x, r, m in zip(X, R, M):
        u, mn = fn(x, r, m, dt)
        us.append(np.asarray(u).ravel())
        ms.append(np.asarray(mn).ravel())
    U, MN = np.array(us), np.array(ms)
    codes = np.where(MN[:, entry.status] == 0, _CODE["OK"], _CODE["ERR_SOLVER"])
    return U, MN, codes


def solver_vectors(entry: SolverEntry, n: int = 6, seed: int = 13) -> list[dict]:
    """Test vectors: rows of the reference (x, ref, m -> u, m_next, code), and bad rows
    (NaN in x, ref, m; dt = 0 and dt off the step's by a relative 1e-6) with their codes
    and the safe command."""
    X, R, M = entry.rows(n, seed)
    U, MN, codes = _expected(entry, X, R, M)
    out = [{"x": X[k], "r": R[k], "m": M[k], "dt": entry.dt, "rc": int(codes[k]),
            "poison": (0, 0, 0), "want": np.r_[U[k], MN[k]]} for k in range(len(X))]
    safe = np.array(entry.step.error_values())
    for slot, code in ((0, "ERR_STATE"), (1, "ERR_REF"), (2, "ERR_MEMORY")):
        out.append({"x": X[0], "r": R[0], "m": M[0], "dt": entry.dt, "rc": _CODE[code],
                    "poison": (slot, 0, 1), "want": np.r_[safe, M[0]]})
    for dt in (0.0, entry.dt * (1 + 1e-6)):       # not the step's dt: refused
        out.append({"x": X[0], "r": R[0], "m": M[0], "dt": dt, "rc": _CODE["ERR_DT"],
                    "poison": (0, 0, 0), "want": np.r_[safe, M[0]]})
    return out


def _literal(v: float) -> str:
    return repr(float(v)) if np.isfinite(v) else "0.0"


def _selftest(entry: SolverEntry, name: str) -> str:
    up = name.upper()
    rows = solver_vectors(entry)
    arr = lambda v: "{" + ", ".join(_literal(a) for a in np.ravel(v)) + "}"
    fields = (f"double x[{up}_NX]; double r[{up}_NR]; double m[{up}_NM]; double dt; int rc; "
              f"int poison[3]; double want[{up}_NU + {up}_NM];")
    table = ",\n".join("  {" + ", ".join([arr(v["x"]), arr(v["r"]), arr(v["m"]),
                                          _literal(v["dt"]), str(v["rc"]),
                                          "{" + ", ".join(map(str, v["poison"])) + "}",
                                          arr(v["want"])]) + "}" for v in rows)
    return (f"/*\n * {name}_test.c: on-target self-test of {name}.c, {len(rows)} vectors computed "
            f"by the Python controller.\n * {name}_selftest() returns 0 when every vector "
            "passes, else 1 + the index of the first failure.\n * Host: cc -std=c99 "
            f"-D{up}_SELFTEST_MAIN {name}.c {name}_test.c -lm\n */\n"
            "#include <math.h>\n#include <stdint.h>\n#include <string.h>\n"
            f"#include \"{name}.h\"\n\n"
            f"static double {name}_nan_bits(void)\n{{\n  const uint64_t bits = "
            "UINT64_C(0x7ff8000000000000);\n  double v;\n  memcpy(&v, &bits, sizeof v);\n"
            "  return v;\n}\n\n"
            f"static int {name}_near(double got, double want)\n{{\n"
            f"  double scale = fabs(want) > 1.0 ? fabs(want) : 1.0;\n"
            f"  return fabs(got - want) <= {SOLVER_ATOL!r} * scale;\n}}\n\n"
            f"typedef struct {{ {fields} }} {name}_vector;\n"
            f"static const {name}_vector {name}_vectors[{len(rows)}] = {{\n{table}\n}};\n\n"
            f"int {name}_selftest(void)\n{{\n  int k, j;\n"
            f"  for (k = 0; k < {len(rows)}; ++k) {{\n"
            f"    const {name}_vector *v = &{name}_vectors[k];\n"
            f"    static {name}_state s;\n    double x[{up}_NX], r[{up}_NR], u[{up}_NU];\n"
            "    int ok;\n    memcpy(x, v->x, sizeof x);\n    memcpy(r, v->r, sizeof r);\n"
            f"    {name}_init(&s, v->m);\n"
            f"    if (v->poison[2] && v->poison[0] == 0) x[v->poison[1]] = {name}_nan_bits();\n"
            f"    if (v->poison[2] && v->poison[0] == 1) r[v->poison[1]] = {name}_nan_bits();\n"
            f"    if (v->poison[2] && v->poison[0] == 2) s.m[v->poison[1]] = {name}_nan_bits();\n"
            f"    ok = {name}_step(&s, x, r, v->dt, u) == v->rc;\n"
            f"    for (j = 0; j < {up}_NU; ++j) ok = ok && {name}_near(u[j], v->want[j]);\n"
            f"    for (j = 0; j < {up}_NM; ++j) {{\n"
            f"      if (v->poison[2] && v->poison[0] == 2 && j == v->poison[1]) continue;\n"
            f"      ok = ok && {name}_near(s.m[j], v->want[{up}_NU + j]);\n    }}\n"
            "    if (!ok) return k + 1;\n  }\n  return 0;\n}\n\n"
            f"#ifdef {up}_SELFTEST_MAIN\n#include <stdio.h>\n\nint main(void)\n{{\n"
            f"  int k = {name}_selftest();\n"
            f"  if (k) printf(\"{name} self-test: vector %d of {len(rows)} FAILED\\n\", k - 1);\n"
            f"  else printf(\"{name} self-test: all {len(rows)} vectors passed\\n\");\n"
            "  return k != 0;\n}\n#endif\n")


# ---------------------------------------------------------------- writer
def write_solver_c(controller, entry: SolverEntry, directory, name: str, force: bool,
                   precision: str) -> CodegenResult:
    """Write the solver step's C files, sidecar and kit (see the module)."""
    name, prec = check_identifier(name), precision_of(precision)
    if prec.name != "double":
        raise CodegenError("A solver step's interior point needs double precision (its "
                           "slacks reach 1e-9 and below). Fix: precision='double'.")
    directory = Path(directory)
    paths = targets(directory, name)
    existing = c_conflicts(directory, name)
    if existing and not force:
        raise OutputExistsError(f"{existing[0]} exists already; nothing was written. Fix: "
                                "pass force=True (CLI: --force) to overwrite, or choose "
                                "another name or directory.")
    texts = [_source(entry, name, prec), _header(entry, name), _selftest(entry, name)]
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # missing from CasADi's stubs
    spec = controller.to_spec()
    sidecar = {"format": SIDECAR_FORMAT, "flatctl": __version__, "casadi": casadi_version,
               "name": name, "precision": "double", "controller": spec,
               "entry_points": [{"function": f"{name}_step", "stateful": True,
                                 "init_from_ref": True,
                                 "prototypes": [p + ";" for p in _prototypes(name)]}],
               "sizes": dict(entry.step.sizes), "shift_pairs": [], "numerical_limits": {},
               "float_estimate": None,
               "sha256": {p.name: hashlib.sha256(t.encode()).hexdigest()
                          for p, t in zip(paths, texts)}}
    texts.append(json.dumps(sidecar, indent=2, allow_nan=False) + "\n")
    ensure_folder(directory)
    # all the files or none (checked first, temp + fsync + rename, links never followed)
    written = write_files({**dict(zip(paths, texts)), **kit_files(directory, sidecar)},
                          force=force, replace=kit_owned(directory))
    return CodegenResult(name, directory, written, (f"{name}_step",), spec, "double")


# ---------------------------------------------------------------- verification
def _harness(name: str) -> str:
    up = name.upper()
    return (f'#include "{name}.h"\n'
            f"void flatctl_mpc_eval(long long n, const double *x, const double *r, "
            f"const double *m, const double *dt, double *u, double *mn, int *rc);\n"
            f"void flatctl_mpc_eval(long long n, const double *x, const double *r, "
            f"const double *m, const double *dt, double *u, double *mn, int *rc)\n{{\n"
            f"  long long k;\n  int j;\n  static {name}_state s;\n"
            f"  for (k = 0; k < n; ++k) {{\n    {name}_init(&s, m + k * {up}_NM);\n"
            f"    rc[k] = {name}_step(&s, x + k * {up}_NX, r + k * {up}_NR, dt[k], "
            f"u + k * {up}_NU);\n"
            f"    for (j = 0; j < {up}_NM; ++j) mn[k * {up}_NM + j] = s.m[j];\n  }}\n}}\n")


def _build(directory: Path, name: str, compiler, flags, build_dir):
    compiler = require_compiler(compiler)
    flags = tuple(STRICT_C_FLAGS if flags is None else flags)
    temp = tempfile.TemporaryDirectory(prefix="flatctl-c-") if build_dir is None else None
    folder = ensure_folder(temp.name if temp is not None else build_dir)
    harness = folder / f"{name}_harness.c"
    write_file(harness, _harness(name), force=True)
    lib = folder / f"lib{name}_harness.so"
    try:
        build_library(compiler, [directory / f"{name}.c", harness], lib, flags, directory,
                      folder, f"{name}.c")
        loaded = ctypes.CDLL(str(lib))
    except (CodegenError, OSError) as exc:
        if temp is not None:
            temp.cleanup()
        if isinstance(exc, CodegenError):
            raise
        raise CodegenError(f"The built library {lib.name} cannot be loaded: {exc}") from None
    return loaded, temp, Path(compiler).name, (*flags, *SHARED_FLAGS)


def run_solver_c(lib, sizes: Mapping[str, int], X, R, M, DT):
    """(U, M_next, codes) of the built C on rows (each from a fresh NAME_init(s, M[k]))."""
    n = len(X)
    P = lambda a: np.ascontiguousarray(a, dtype=float).ctypes.data_as(ctypes.c_void_p)
    X, R, M, DT = (np.ascontiguousarray(a, dtype=float) for a in (X, R, M, DT))
    U, MN, RC = np.zeros((n, sizes["nu"])), np.zeros((n, sizes["nm"])), np.zeros(n, np.intc)
    lib.flatctl_mpc_eval(ctypes.c_longlong(n), P(X), P(R), P(M), P(DT),
                         U.ctypes.data_as(ctypes.c_void_p), MN.ctypes.data_as(ctypes.c_void_p),
                         RC.ctypes.data_as(ctypes.c_void_p))
    return U, MN, RC.astype(int)


def verify_solver_c(directory, name: str, controller, entry: SolverEntry, *,
                    n_random: int = 400, seed: int = 0, build_dir=None, compiler=None,
                    flags=None) -> VerifyReport:
    """Build the solver step's C with the strict flags and compare it with the entry's
    independent reference on ``n_random`` rows along the controller's reference (and bad
    rows)."""
    directory, name = Path(directory), check_identifier(name)
    data = read_sidecar(directory, name)
    check_matching(controller, data, targets(directory, name)[3])
    lib, temp, compiler_name, used = _build(directory, name, compiler, flags, build_dir)
    try:
        sizes = entry.step.sizes
        X, R, M = entry.rows(n_random, seed)
        U, MN, codes = _expected(entry, X, R, M)
        Uc, MNc, RCc = run_solver_c(lib, sizes, X, R, M, np.full(len(X), entry.dt))
        P, C = np.hstack([U, MN]), np.hstack([Uc, MNc])
        err = np.abs(C - P)
        scaled = err / np.maximum(1.0, np.abs(P))
        failures = [f"{name}_step: code {int(RCc[k])} where Python gives {int(codes[k])} at "
                    f"row {k}" for k in np.flatnonzero(RCc != codes)[:3]]
        bad = np.flatnonzero(scaled.max(axis=1) > SOLVER_ATOL)
        failures += [f"{name}_step: C {Uc[k].tolist()} vs Python {U[k].tolist()} at row {k} "
                     f"(max scaled error {scaled[k].max():.3g})" for k in bad[:3]]
        vec = solver_vectors(entry, n=1, seed=seed)[1:]
        for v in vec:
            x, r, m = v["x"].copy(), v["r"].copy(), v["m"].copy()
            slot, i, kind = v["poison"]
            if kind:
                (x, r, m)[slot][i] = np.nan
            Ub, MNb, RCb = run_solver_c(lib, sizes, [x], [r], [m], [v["dt"]])
            same = np.array_equal(MNb[0], m, equal_nan=True)
            safe = v["want"][:sizes["nu"]]
            if RCb[0] != v["rc"] or np.any(Ub[0] != safe) or not same:
                failures.append(f"{name}_step: bad input (slot {slot}, dt {v['dt']}): expected "
                                f"code {v['rc']}, u = {safe.tolist()}, memory kept; got code "
                                f"{int(RCb[0])}, u = {Ub[0].tolist()}")
        k = int(np.argmax(scaled.max(axis=1)))
        worst = {"entry": f"{name}_step", "x": X[k].tolist(), "c": Uc[k].tolist(),
                 "python": U[k].tolist(), "abs_error": float(err[k].max())}
        rel = np.where(P != 0, err / np.where(P != 0, np.abs(P), 1.0), 0.0)
        law_name = getattr(controller.law, "name", name)
        return VerifyReport(name, (law_name,), float(err.max()), float(rel.max()),
                            float(scaled.max()), len(X), len(vec), compiler_name, used,
                            not failures, worst, tuple(failures[:10]),
                            reference="the Python controller (its step in CasADi's VM)",
                            tolerance={"atol_scaled": SOLVER_ATOL}, n_refused=len(vec),
                            n_fallback=int((codes == _CODE["ERR_SOLVER"]).sum()))
    finally:
        if temp is not None:
            temp.cleanup()
