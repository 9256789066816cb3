"""``NAME_test.c``: ``NAME_selftest()`` and its test vectors, computed from the Python law.

The vectors are rows the verifier uses too (:mod:`flatctl.codegen._rows`): random rows in
the operating range, edge rows of the law, rows of huge inputs, and bad rows (NaN, +-inf
in each slot, dt <= 0), each with the inputs (rounded to the precision), the return code
the entry point must give, the outputs (and carried memory) the numpy reference gives
and a tolerance per value. Rows where the law is ill-conditioned at the precision (it
moves by more than a quarter of the tolerance when the inputs move by 16 units in the
last place: a wrap cut, the final-approach switch) keep only their return code and the
finiteness of their outputs: another libm may take the other side there. Non-finite
inputs are not stored as literals (``-ffinite-math-only`` may mistreat them): a row names
the entry to poison and the kind (NaN, +inf, -inf), built from its bits at run time.

``NAME_selftest()`` returns 0 when every vector passes, else 1 + the index of the first
failing one (value vectors first, then ``NAME_init_from_ref`` vectors). With
``-DUPPER_SELFTEST_MAIN`` the file also has a ``main`` that prints the outcome.
"""

from __future__ import annotations

import math

import numpy as np

from ..compile import commanded_memory
from .._c import Precision
from ._rows import Block, Reference, bad_rows, edge_rows, expected, random_rows, range_rows, \
    spread, tolerance
from ._templates import CODE

__all__ = ["selftest_source", "vectors"]

#: Vectors per entry point: random rows and (at most) edge rows; then some range rows
#: and the bad rows (three per slot, the six dt rows).
N_RANDOM, N_EDGE, N_RANGE = 12, 12, 4
#: A vector's values are compared only where the law moves by at most this fraction of
#: the tolerance under 16-ulp input perturbations.
CONDITION = 0.25
_POISON = {"nan": 1, "inf": 2, "-inf": 3}


def _kind(v: float) -> int:
    return 0 if math.isfinite(v) else _POISON["nan" if math.isnan(v) else
                                              ("inf" if v > 0 else "-inf")]


def vectors(entry, prec: Precision, seed: int = 11) -> list[dict]:
    """The test vectors of one entry point: inputs, poison, code, wanted values, tolerances."""
    law, params = entry.law, dict(entry.compiled.params)
    ref = Reference(entry, prec)
    rng = np.random.default_rng(seed)
    scale_rows = random_rows(law, prec, rng, 400)
    P_scale = expected(entry, scale_rows, reference=ref)
    tol_row = tolerance(P_scale, prec)[0] if prec.name == "float" else None
    edges = edge_rows(law, params, prec)
    pick = np.unique(np.linspace(0, len(edges) - 1, min(N_EDGE, len(edges))).astype(int)) \
        if len(edges) else np.zeros(0, int)
    blocks = [random_rows(law, prec, rng, N_RANDOM), edges.take(pick),
              range_rows(law, prec).take(slice(0, N_RANGE))]
    out = []
    commanded = {i for i, _ in commanded_memory(law)}
    nu = len(law.exprs)
    for block in blocks:
        if not len(block):
            continue
        P = expected(entry, block, reference=ref)
        tol = tolerance(P, prec) if tol_row is None else np.broadcast_to(tol_row, P.shape)
        low, high = spread(entry, block, prec, P, reference=ref)
        for k in range(len(block)):
            ok = bool(np.isfinite(P[k]).all())
            steady = ok and bool(np.all(high[k] - low[k] <= CONDITION * tol[k]))
            want = P[k] if ok else np.concatenate([np.zeros(nu), _after_error(block, k,
                                                                               commanded)])
            out.append(_vector(block, k, CODE["OK" if ok else "ERR_RANGE"], want,
                               tol[k] if steady else np.full(P.shape[1], -1.0) if ok
                               else np.zeros(P.shape[1])))
    bad = bad_rows(law, prec)
    codes = bad.codes if bad.codes is not None else np.zeros(len(bad), int)
    for k in range(len(bad)):
        poisoned = _poison(bad, k)
        if codes[k] != CODE["ERR_DT"] and (poisoned is None or poisoned[1] != 0):
            continue        # one entry per slot is enough on the target: the first
        want = np.concatenate([np.zeros(nu), _after_error(bad, k, commanded)])
        tol = np.zeros(len(want))
        if poisoned and poisoned[0] == 2 and poisoned[1] not in commanded:
            tol[nu + poisoned[1]] = -2.0     # a poisoned memory entry the law keeps: NaN
        out.append(_vector(bad, k, int(codes[k]), want, tol))
    return out


def _after_error(block: Block, k: int, commanded: set) -> np.ndarray:
    """The memory after an error: 0 for commanded entries, as given for the others."""
    m = block.M[k].copy()
    for i in commanded:
        m[i] = 0.0
    return np.where(np.isfinite(m), m, 0.0)


def _poison(block: Block, k: int) -> tuple[int, int, int] | None:
    """(slot, index, kind) of the one non-finite input of row k, or None."""
    for slot, arr in enumerate((block.X[k], block.R[k], block.M[k], np.array([block.DT[k]]))):
        for i, v in enumerate(arr):
            if not math.isfinite(v):
                return slot, i, _kind(v)
    return None


def _vector(block: Block, k: int, code: int, want, tol) -> dict:
    clean = [np.where(np.isfinite(a), a, 0.0) for a in (block.X[k], block.R[k], block.M[k])]
    dt = block.DT[k] if math.isfinite(block.DT[k]) else 0.0
    return {"x": clean[0], "r": clean[1], "m": clean[2], "dt": dt, "rc": code,
            "poison": _poison(block, k) or (0, 0, 0), "want": np.asarray(want, float),
            "tol": np.asarray(tol, float)}


def _start_vectors(entry, prec: Precision, seed: int = 12) -> list[dict]:
    """Vectors of NAME_init_from_ref: random references, both directions, a NaN one."""
    import sympy as sp

    from ..symbolic import NUMPY_MODULES
    exprs, direction = entry.start
    law = entry.law
    values = {p: entry.compiled.params[p.name] for p in law.parameters}
    fn = sp.lambdify([*law.reference, direction], [e.xreplace(values) for e in exprs],
                     modules=NUMPY_MODULES)
    rng = np.random.default_rng(seed)
    R = random_rows(law, prec, rng, 4).R
    out = []
    for r in R:
        for d in (1, -1):
            want = np.array([float(v) for v in fn(*r, float(d))])
            # a square root and a product: a few units in the last place
            tol = 16 * prec.eps * np.maximum(np.abs(want), 1.0)
            out.append({"r": r, "direction": d, "rc": CODE["OK"], "want": want, "tol": tol,
                        "poison": (0, 0, 0)})
    out.append({"r": R[0], "direction": 1, "rc": CODE["ERR_REF"],
                "want": np.zeros(len(law.memory)), "tol": np.zeros(len(law.memory)),
                "poison": (1, 0, _POISON["nan"])})
    return out


# ---------------------------------------------------------------- C text
def _array(prec: Precision, values) -> str:
    return "{" + ", ".join(prec.literal(float(v)) for v in values) + "}"


def _poison_fn(name: str, prec: Precision) -> str:
    t, u = prec.ctype, prec.uint
    inf = "UINT64_C(0x7ff0000000000000)" if prec.name == "double" else "UINT32_C(0x7f800000)"
    sign = "UINT64_C(0x8000000000000000)" if prec.name == "double" else "UINT32_C(0x80000000)"
    return (f"/* kind 1: NaN, 2: +inf, 3: -inf, from their bits (no NAN/INFINITY literals, which\n"
            f"   -ffinite-math-only may mistreat). */\n"
            f"static {t} {name}_poison(int kind)\n{{\n  {u} bits = {inf};\n  {t} v;\n"
            f"  if (kind == 1) bits = {prec.quiet_nan};\n  if (kind == 3) bits |= {sign};\n"
            f"  memcpy(&v, &bits, sizeof v);\n  return v;\n}}\n\n"
            f"/* |got - want| <= tol; tol < 0: only finiteness (-1) or nothing (-2). */\n"
            f"static int {name}_close({t} got, {t} want, {t} tol)\n{{\n"
            f"  if (tol < {prec.literal(-1.5)}) return 1;\n"
            f"  if ({name}_bad(got)) return 0;\n"
            f"  return tol < {prec.literal(0.0)} || {prec.fn('fabs')}(got - want) <= tol;\n}}\n")


def _table(entry, prec: Precision, name: str, rows: list[dict]) -> tuple[str, str]:
    """(struct + table, check loop) of one entry point's value vectors."""
    t, (nx, nr, nu), nm, i = prec.ctype, entry.dims, len(entry.memory), entry.index
    fields = ([f"{t} x[{nx}];"] * bool(nx) + [f"{t} r[{nr}];"] * bool(nr)
              + [f"{t} m[{nm}];", f"{t} dt;"] * bool(nm)
              + ["int rc;", "int poison[3];", f"{t} want[{nu + nm}];", f"{t} tol[{nu + nm}];"])
    typedef = f"typedef struct {{ {' '.join(fields)} }} {name}_vector{i};"
    init = []
    for v in rows:
        parts = ([_array(prec, v["x"])] * bool(nx) + [_array(prec, v["r"])] * bool(nr)
                 + [_array(prec, v["m"]), prec.literal(v["dt"])] * bool(nm)
                 + [str(v["rc"]), "{" + ", ".join(map(str, v["poison"])) + "}",
                    _array(prec, v["want"]), _array(prec, v["tol"])])
        init.append("  {" + ", ".join(parts) + "}")
    table = (f"{typedef}\nstatic const {name}_vector{i} {name}_vectors{i}[{len(rows)}] = {{\n"
             + ",\n".join(init) + "\n};\n")
    return table, _loop(entry, prec, name, len(rows))


def _loop(entry, prec: Precision, name: str, n: int) -> str:
    t, (nx, nr, nu), nm, i = prec.ctype, entry.dims, len(entry.memory), entry.index
    (xl, rl) = entry.labels
    zero = prec.literal(0.0)
    lines = [f"  for (k = 0; k < {n}; ++k) {{",
             f"    const {name}_vector{i} *v = &{name}_vectors{i}[k];",
             f"    {t} u[{nu}];", "    int j, rc, ok;"]
    args = []
    if nx:
        lines += [f"    {t} {xl}[{nx}];", f"    memcpy({xl}, v->x, sizeof {xl});"]
        args.append(xl)
    if nr:
        lines += [f"    {t} {rl}[{nr}];", f"    memcpy({rl}, v->r, sizeof {rl});"]
        args.append(rl)
    if nm:
        lines += [f"    {t} m[{nm}], dt = v->dt;", "    memcpy(m, v->m, sizeof m);",
                  f"    {name}_state s;"]
    poison = [(0, xl, nx), (1, rl, nr)] + ([(2, "m", nm)] if nm else [])
    for slot, arr, size in poison:
        if size:
            lines.append(f"    if (v->poison[2] && v->poison[0] == {slot}) "
                         f"{arr}[v->poison[1]] = {name}_poison(v->poison[2]);")
    if nm:
        lines.append(f"    if (v->poison[2] && v->poison[0] == 3) "
                     f"dt = {name}_poison(v->poison[2]);")
        lines.append(f"    {name}_init(&s, {', '.join(f'm[{j}]' for j in range(nm))});")
        call = f"{entry.c_name}(&s, {', '.join([*args, 'dt', 'u'])})"
    else:
        call = f"{entry.c_name}({', '.join([*args, 'u'])})"
    lines += [f"    for (j = 0; j < {nu}; ++j) u[j] = {prec.literal(9.0)};",
              f"    rc = {call};", "    ok = rc == v->rc;",
              f"    for (j = 0; j < {nu}; ++j) {{",
              f"      ok = ok && (v->rc == 0 ? {name}_close(u[j], v->want[j], v->tol[j]) "
              f": u[j] == {zero});", "    }"]
    if nm:
        fields = [f"s.{m}" for m in entry.memory]
        lines += [f"    {{ const {t} after[{nm}] = {{{', '.join(fields)}}};",
                  f"      for (j = 0; j < {nm}; ++j) ok = ok && {name}_close(after[j], "
                  f"v->want[{nu} + j], v->tol[{nu} + j]); }}"]
    lines += ["    if (!ok) return failed + k + 1;", "  }", f"  failed += {n};"]
    return "\n".join(lines)


def _start_table(entry, prec: Precision, name: str, rows: list[dict]) -> tuple[str, str]:
    t, nr, nm = prec.ctype, entry.dims[1], len(entry.memory)
    typedef = (f"typedef struct {{ {t} r[{nr}]; int direction; int rc; int poison[3]; "
               f"{t} want[{nm}]; {t} tol[{nm}]; }} {name}_start_vector;")
    init = [f"  {{{_array(prec, v['r'])}, {v['direction']}, {v['rc']}, "
            f"{{{', '.join(map(str, v['poison']))}}}, {_array(prec, v['want'])}, "
            f"{_array(prec, v['tol'])}}}" for v in rows]
    table = (f"{typedef}\nstatic const {name}_start_vector {name}_start_vectors[{len(rows)}] = "
             "{\n" + ",\n".join(init) + "\n};\n")
    fields = ", ".join(f"s.{m}" for m in entry.memory)
    loop = (f"  for (k = 0; k < {len(rows)}; ++k) {{\n"
            f"    const {name}_start_vector *v = &{name}_start_vectors[k];\n"
            f"    {t} r[{nr}];\n    {name}_state s;\n    int j, ok;\n"
            "    memcpy(r, v->r, sizeof r);\n"
            f"    if (v->poison[2]) r[v->poison[1]] = {name}_poison(v->poison[2]);\n"
            f"    ok = {name}_init_from_ref(&s, r, v->direction) == v->rc;\n"
            f"    {{ const {t} after[{nm}] = {{{fields}}};\n"
            f"      for (j = 0; j < {nm}; ++j) ok = ok && {name}_close(after[j], v->want[j], "
            "v->tol[j]); }\n"
            "    if (!ok) return failed + k + 1;\n  }\n"
            f"  failed += {len(rows)};")
    return table, loop


def selftest_source(entries, name: str, prec: Precision) -> str:
    """The text of ``NAME_test.c`` for the entry points of one generated file."""
    from .._c import finiteness_helpers
    tables, loops, total = [], [], 0
    for e in entries:
        rows = vectors(e, prec)
        table, loop = _table(e, prec, name, rows)
        tables.append(table)
        loops.append(loop)
        total += len(rows)
        if e.start is not None:
            srows = _start_vectors(e, prec)
            table, loop = _start_table(e, prec, name, srows)
            tables.append(table)
            loops.append(loop)
            total += len(srows)
    up = name.upper()
    return (f"/*\n * {name}_test.c: on-target self-test of {name}.c ({prec.name}), {total} "
            "test vectors\n * computed from the Python law by flatctl. Call "
            f"{name}_selftest() on the robot: 0 when\n * every vector passes, else 1 + the "
            "index of the first failure. Build on the host:\n"
            f" *   cc -std=c99 -D{up}_SELFTEST_MAIN {name}.c {name}_test.c -lm\n */\n"
            "#include <math.h>\n#include <stdint.h>\n#include <string.h>\n"
            f"#include \"{name}.h\"\n\n"
            + finiteness_helpers(name, prec, vectors=False, nan=False) + "\n"
            + _poison_fn(name, prec) + "\n" + "\n".join(tables) + "\n"
            f"int {name}_selftest(void)\n{{\n  int k, failed = 0;\n" + "\n".join(loops)
            + "\n  (void)failed;\n  return 0;\n}\n\n"
            f"#ifdef {up}_SELFTEST_MAIN\n#include <stdio.h>\n\nint main(void)\n{{\n"
            f"  int k = {name}_selftest();\n"
            f"  if (k) printf(\"{name} self-test: vector %d of {total} FAILED\\n\", k - 1);\n"
            f"  else printf(\"{name} self-test: all {total} vectors passed\\n\");\n"
            "  return k != 0;\n}\n#endif\n")
