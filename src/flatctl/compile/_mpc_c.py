"""The MPC step as C from flatctl's own emitter: the solver's pieces, its loop, and the
CasADi calling convention that loads that C back as the tracker's native function.

One text, two users:

- :class:`flatctl.compile.MPCTracker` builds :func:`native_source` into a shared library
  and loads it with ``casadi.external``: ``MPCTracker.step``, ``.function`` and every
  simulation run the emitter's C (straight-line ``const`` locals; CasADi's own C of the
  same MX step reads every input through a NULL test and takes ~1.7x as long);
- :func:`flatctl.codegen.generate_c` wraps :func:`solver_pieces` and :func:`solver_loop`
  in the checked entry points, error codes and self-test of the robot's C.

The MX step (:meth:`flatctl.compile.MPCSolver.step_function`, run in CasADi's VM) stays
the independent reference both are checked against.
"""

from __future__ import annotations

from collections.abc import Callable

from ._emit import emit_function, finiteness_helpers
from ._precision import Precision, precision_of

__all__ = ["iterate_arrays", "load_iterate", "multipliers", "native_source",
           "solver_loop", "solver_pieces", "tolerances"]


def solver_pieces(solver, name: str, prec: Precision) -> list[str]:
    """The static functions ``NAME_linearize``, ``NAME_start``, ``NAME_ipm``,
    ``NAME_finish`` of the solver's SX pieces (flatctl's emitter). Only ``NAME_finish``
    tests its values (its code is the step's ERR_RANGE): the others return 0, and what
    they leave non-finite fails the step's solved test on the iterate (the fallback)."""
    n = solver.sizes
    t = prec.ctype

    def element(label: str, scalar: bool) -> Callable[[int], str]:
        return (lambda nz: label) if scalar else (lambda nz: f"{label}[{nz}]")

    def emit(fn, suffix, groups, outs, checks=False):
        args: list[str] = []
        inputs: list[Callable[[int], str]] = []
        arguments: list[str | None] = []
        for label, size in groups:
            if size == 0:
                inputs.append(element("0", True))
                arguments.append(None)
                continue
            args.append(f"{t} {label}" if size == -1 else f"const {t} {label}[{size}]")
            inputs.append(element(label, size == -1))
            arguments.append(label)
        names = []
        for label, size in outs:      # an empty output (no bound, no multiplier): no argument
            if size:
                args.append(f"{t} {label}[{size}]")
            names.append(label)
        text, _ = emit_function(fn, name=name, function=f"{name}_{suffix}",
                                signature=", ".join(args), inputs=inputs,
                                arguments=arguments, outputs=names, prec=prec,
                                checks=checks)
        return text
    nz, nl, nh, nd = n["nz"], n["nl"], n["nh"], n["nd"]
    return [
        emit(solver.linearize, "linearize", [("zb", nz), ("x", n["nx"]), ("r", n["nr"])],
             [("d", nd)]),
        emit(solver.start, "start", [("z", nz), ("ll", nl), ("lu", nh)],
             [("zo", nz), ("llo", nl), ("luo", nh)]),
        emit(solver.iteration, "ipm", [("z", nz), ("ll", nl), ("lu", nh), ("d", nd)],
             [("zo", nz), ("llo", nl), ("luo", nh), ("mu", 1), ("res", 1)]),
        emit(solver.finish, "finish", [("z", nz), ("ll", nl), ("lu", nh), ("m", n["nm"]),
                                       ("ok", -1)], [("u", n["nu"]), ("mn", n["nm"])],
             checks=True),
    ]


def multipliers(solver, index: str) -> str:
    """``, ll[index], lu[index]`` for the multiplier arrays the problem has (a bound-free
    problem has none: the pieces take no such argument)."""
    n = solver.sizes
    return "".join(f", {label}[{index}]" for label, size in (("ll", n["nl"]), ("lu", n["nh"]))
                   if size)


def iterate_arrays(solver) -> str:
    """``z[2][NZ], ll[2][NL], lu[2][NH]``: the two iterates (those arrays the problem has),
    to declare as ``double``."""
    n = solver.sizes
    return ", ".join(f"{label}[2][{n[key]}]" for label, key in (("z", "nz"), ("ll", "nl"),
                                                                ("lu", "nh")) if n[key])


def load_iterate(solver, memory: str, indent: str) -> list[str]:
    """The C lines copying the carried plan and multipliers from ``memory`` into the
    first iterate (the layout of ``MPCTracker.memory``)."""
    n = solver.sizes
    nz, nl, nh = n["nz"], n["nl"], n["nh"]
    return [f"{indent}memcpy({label}[0], {memory} + {start}, sizeof {label}[0]);"
            for label, start, size in (("z", 0, nz), ("ll", nz, nl), ("lu", nz + nl, nh))
            if size]


def solver_loop(solver, name: str, indent: str = "    ") -> list[str]:
    """The C lines of one step's QPs, as :meth:`MPCSolver.step_function` composes them:
    ``outer`` times linearize at ``z[cur]``, the interior start, then at most
    ``iterations`` interior-point iterations (breaking out once ``mu <= NAME_EXIT_MU`` and
    ``res <= NAME_RES_TOL`` when the solver has an exit).

    Uses the caller's ``double z[2][NZ], ll[2][NL], lu[2][NH], d[ND], mu[1], res[1]``,
    ``int o, k, cur`` (``cur`` indexes the current iterate), ``x`` and ``ref``.
    """
    up = name.upper()
    cur, nxt = multipliers(solver, "cur"), multipliers(solver, "1 - cur")
    exit_test = ([f"    if (k > 0 && mu[0] <= {up}_EXIT_MU && res[0] <= {up}_RES_TOL) break;"]
                 if solver.exit_mu is not None else [])
    lines = [f"for (o = 0; o < {solver.outer}; ++o) {{",
             f"  (void){name}_linearize(z[cur], x, ref, d);",
             f"  (void){name}_start(z[cur]{cur}, z[1 - cur]{nxt});",
             "  cur = 1 - cur;",
             f"  for (k = 0; k < {solver.iterations}; ++k) {{",
             *exit_test,
             f"    (void){name}_ipm(z[cur]{cur}, d, z[1 - cur]{nxt}, mu, res);",
             "    cur = 1 - cur;", "  }", "}"]
    return [indent + line for line in lines]


def tolerances(solver, name: str) -> str:
    """``#define NAME_MU_TOL``, ``NAME_RES_TOL`` (and ``NAME_EXIT_MU``) lines."""
    from ._mpc import MU_TOL, RES_TOL
    up = name.upper()
    text = f"#define {up}_MU_TOL {MU_TOL!r}\n#define {up}_RES_TOL {RES_TOL!r}\n"
    if solver.exit_mu is not None:
        text += f"#define {up}_EXIT_MU {solver.exit_mu!r}\n"
    return text


def native_source(solver, name: str) -> str:
    """One translation unit: the pieces, ``NAME_run`` (the loop and the solved test of
    :meth:`MPCSolver.step_function`, exactly: mu <= MU_TOL, res <= RES_TOL, the iterate's
    absolute sum < 1e300) and the CasADi calling convention of ``(x, r, m, dt) -> (u,
    m_next)`` under ``NAME`` (dense inputs and outputs; an absent input reads as zeros,
    an absent output is skipped), so ``casadi.external(NAME, library)`` loads it."""
    prec = precision_of("double")
    n, up = solver.sizes, name.upper()
    nx, nu, nr, nm, nz, nl, nh = (n[k] for k in ("nx", "nu", "nr", "nm", "nz", "nl", "nh"))
    size_sum = [f"  for (k = 0; k < {size}; ++k) size += fabs({label}[cur][k]);"
                for label, size in (("z", nz), ("ll", nl), ("lu", nh)) if size]
    run = "\n".join([
        f"static void {name}_run(const double *x, const double *ref, const double *m, "
        "double *u, double *mn)", "{",
        f"  double {iterate_arrays(solver)};",
        f"  double d[{n['nd']}], mu[1] = {{0.0}}, res[1] = {{0.0}};",
        "  double size = 0.0;", "  int o, k, cur = 0;", *load_iterate(solver, "m", "  "),
        *solver_loop(solver, name, "  "), *size_sum,
        f"  (void){name}_finish(z[cur]{multipliers(solver, 'cur')}, m, (mu[0] <= {up}_MU_TOL "
        f"&& res[0] <= {up}_RES_TOL && size < 1e300) ? 1.0 : 0.0, u, mn);", "}", ""])
    sizes_in, sizes_out = (nx, nr, nm, 1), (nu, nm)
    sparsity = "\n".join(f"static const long long int {name}_sp{i}[3] = {{{size}, 1, 1}};"
                         for i, size in enumerate(sorted(set(sizes_in + sizes_out))))
    sp_index = {size: i for i, size in enumerate(sorted(set(sizes_in + sizes_out)))}

    def table(kind: str, rows, ctype: str) -> str:
        cases = "".join(f"    case {i}: return {value};\n" for i, value in enumerate(rows))
        return (f"EXPORT {ctype} {name}_{kind}(long long int i)\n{{\n  switch (i) {{\n{cases}"
                "    default: return 0;\n  }\n}\n")
    abi = "\n".join([
        "/* ---- the CasADi calling convention (casadi_int = long long int) ---- */",
        "#if defined(_WIN32)", "#define EXPORT __declspec(dllexport)", "#else",
        "#define EXPORT", "#endif", sparsity, "",
        f"EXPORT int {name}(const double **arg, double **res, long long int *iw, "
        "double *w, int mem)", "{",
        f"  double x[{nx}], ref[{nr}], m[{nm}], u[{nu}], mn[{nm}];", "  int i;",
        "  (void)iw; (void)w; (void)mem;",
        *(f"  for (i = 0; i < {size}; ++i) {label}[i] = arg[{k}] ? arg[{k}][i] : 0.0;"
          for k, (label, size) in enumerate((("x", nx), ("ref", nr), ("m", nm)))),
        f"  {name}_run(x, ref, m, u, mn);",
        "  if (res[0]) memcpy(res[0], u, sizeof u);",
        "  if (res[1]) memcpy(res[1], mn, sizeof mn);", "  return 0;", "}", "",
        f"EXPORT long long int {name}_n_in(void) {{ return 4; }}",
        f"EXPORT long long int {name}_n_out(void) {{ return 2; }}",
        f"EXPORT int {name}_checkout(void) {{ return 0; }}",
        f"EXPORT void {name}_release(int mem) {{ (void)mem; }}",
        f"EXPORT void {name}_incref(void) {{ }}", f"EXPORT void {name}_decref(void) {{ }}",
        table("name_in", ('"x"', '"r"', '"m"', '"dt"'), "const char *"),
        table("name_out", ('"u"', '"m_next"'), "const char *"),
        table("sparsity_in", (f"{name}_sp{sp_index[s]}" for s in sizes_in),
              "const long long int *"),
        table("sparsity_out", (f"{name}_sp{sp_index[s]}" for s in sizes_out),
              "const long long int *"),
        f"EXPORT int {name}_work(long long int *sz_arg, long long int *sz_res, "
        "long long int *sz_iw, long long int *sz_w)", "{",
        "  if (sz_arg) *sz_arg = 4;", "  if (sz_res) *sz_res = 2;", "  if (sz_iw) *sz_iw = 0;",
        "  if (sz_w) *sz_w = 0;", "  return 0;", "}", ""])
    return ("/* The MPC step of flatctl: its solver through flatctl's emitter (double). */\n"
            "#include <math.h>\n#include <stdint.h>\n#include <string.h>\n\n"
            + tolerances(solver, name) + "\n"
            + finiteness_helpers(name, prec, vectors=False, nan=False) + "\n"
            + "\n".join(solver_pieces(solver, name, prec)) + "\n" + run + abi)
