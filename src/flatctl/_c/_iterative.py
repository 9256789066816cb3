"""The C of an iterative solver's step: its SX pieces through the emitter, and the loop.

A step of this kind maps ``(x, r, m, dt) -> (u, m_next)`` where the carried memory ``m``
holds a warm-start iterate (the primal ``z`` and, when the problem has bounds, the
multipliers ``ll``, ``lu``) followed by counters. It is made of four SX functions:

- ``linearize(z_bar, x, r) -> d``: the data of one subproblem at the warm start;
- ``start(z, ll, lu) -> (z, ll, lu)``: an interior starting point;
- ``iteration(z, ll, lu, d) -> (z, ll, lu, mu, res)``: one iteration, returning the
  iterate's complementarity ``mu`` and largest residual ``res``;
- ``finish(z, ll, lu, m, ok) -> (u, m_next)``: the command and the next memory, given
  whether the subproblem was solved.

:class:`IterativeStep` writes them as static C functions (``NAME_linearize``,
``NAME_start``, ``NAME_ipm``, ``NAME_finish``) and the loop that composes them: ``outer``
times linearize, start, then at most ``iterations`` iterations, breaking out once
``mu <= exit_mu`` and ``res <= res_tol`` when the step has an exit (else it runs them
all: a fixed cost). The native MPC step of :mod:`flatctl.trackers` and the user's C of
:mod:`flatctl.codegen` are both written from it, so they run the same loop. Nothing here
knows what the pieces solve.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import casadi as ca

from ._build import build_shared
from ._cache import remember
from ._emit import emit_function, finiteness_helpers
from ._precision import Precision, precision_of

__all__ = ["NATIVE_NAME", "IterativeStep"]

#: The exported name of a native step (one per library: each step loads its own).
NATIVE_NAME = "flatctl_iterative_step"


def _element(label: str, scalar: bool) -> Callable[[int], str]:
    return (lambda nz: label) if scalar else (lambda nz: f"{label}[{nz}]")


@dataclass(frozen=True, eq=False)
class IterativeStep:
    """The four SX pieces of an iterative step, their sizes and the loop's counts.

    ``sizes`` has ``nx``, ``nu``, ``nr``, ``nm`` (the step's vectors), ``nz``, ``nl``,
    ``nh`` (the iterate: primal, lower and upper multipliers; 0 when absent) and ``nd``
    (the data of a subproblem). ``exit_mu`` None: always ``iterations`` iterations.
    """

    linearize: ca.Function
    start: ca.Function
    iteration: ca.Function
    finish: ca.Function
    sizes: Mapping[str, int] = field(repr=False)
    iterations: int
    outer: int
    exit_mu: float | None
    mu_tol: float
    res_tol: float

    # ------------------------------------------------------------ pieces
    def pieces(self, name: str, prec: Precision) -> list[str]:
        """The static functions of the pieces (flatctl's emitter). Only ``NAME_finish``
        tests its values (its code is the step's ERR_RANGE): the others return 0, and what
        they leave non-finite fails the step's solved test on the iterate."""
        n, t = self.sizes, prec.ctype

        def emit(fn, suffix, groups, outs, checks=False):
            args: list[str] = []
            inputs: list[Callable[[int], str]] = []
            arguments: list[str | None] = []
            for label, size in groups:
                if size == 0:
                    inputs.append(_element("0", True))
                    arguments.append(None)
                    continue
                args.append(f"{t} {label}" if size == -1 else f"const {t} {label}[{size}]")
                inputs.append(_element(label, size == -1))
                arguments.append(label)
            names = []
            for label, size in outs:   # an empty output (no bound, no multiplier): no argument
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
            emit(self.linearize, "linearize", [("zb", nz), ("x", n["nx"]), ("r", n["nr"])],
                 [("d", nd)]),
            emit(self.start, "start", [("z", nz), ("ll", nl), ("lu", nh)],
                 [("zo", nz), ("llo", nl), ("luo", nh)]),
            emit(self.iteration, "ipm", [("z", nz), ("ll", nl), ("lu", nh), ("d", nd)],
                 [("zo", nz), ("llo", nl), ("luo", nh), ("mu", 1), ("res", 1)]),
            emit(self.finish, "finish", [("z", nz), ("ll", nl), ("lu", nh),
                                         ("m", n["nm"]), ("ok", -1)],
                 [("u", n["nu"]), ("mn", n["nm"])], checks=True),
        ]

    # ------------------------------------------------------------ the loop's text
    def multipliers(self, index: str) -> str:
        """``, ll[index], lu[index]`` for the multiplier arrays the problem has (a
        bound-free problem has none: the pieces take no such argument)."""
        n = self.sizes
        return "".join(f", {label}[{index}]" for label, size in (("ll", n["nl"]),
                                                                 ("lu", n["nh"])) if size)

    def iterate_arrays(self) -> str:
        """``z[2][NZ], ll[2][NL], lu[2][NH]``: the two iterates (those arrays the problem
        has), to declare in the step's precision."""
        n = self.sizes
        return ", ".join(f"{label}[2][{n[key]}]" for label, key in
                         (("z", "nz"), ("ll", "nl"), ("lu", "nh")) if n[key])

    def load_iterate(self, memory: str, indent: str) -> list[str]:
        """The C lines copying the carried iterate from ``memory`` into the first one."""
        n = self.sizes
        nz, nl = n["nz"], n["nl"]
        return [f"{indent}memcpy({label}[0], {memory} + {start}, sizeof {label}[0]);"
                for label, start, size in (("z", 0, nz), ("ll", nz, nl),
                                           ("lu", nz + nl, n["nh"])) if size]

    def loop(self, name: str, indent: str = "    ") -> list[str]:
        """The C lines of one step's subproblems (see the module).

        Uses the caller's ``z[2][NZ], ll[2][NL], lu[2][NH], d[ND], mu[1], res[1]``,
        ``int o, k, cur`` (``cur`` indexes the current iterate), ``x`` and ``ref``.
        """
        up = name.upper()
        cur, nxt = self.multipliers("cur"), self.multipliers("1 - cur")
        exit_test = ([f"    if (k > 0 && mu[0] <= {up}_EXIT_MU && res[0] <= {up}_RES_TOL) "
                      "break;"] if self.exit_mu is not None else [])
        lines = [f"for (o = 0; o < {self.outer}; ++o) {{",
                 f"  (void){name}_linearize(z[cur], x, ref, d);",
                 f"  (void){name}_start(z[cur]{cur}, z[1 - cur]{nxt});",
                 "  cur = 1 - cur;",
                 f"  for (k = 0; k < {self.iterations}; ++k) {{",
                 *exit_test,
                 f"    (void){name}_ipm(z[cur]{cur}, d, z[1 - cur]{nxt}, mu, res);",
                 "    cur = 1 - cur;", "  }", "}"]
        return [indent + line for line in lines]

    def defines(self, name: str) -> str:
        """``#define NAME_MU_TOL``, ``NAME_RES_TOL`` (and ``NAME_EXIT_MU``) lines."""
        up = name.upper()
        text = f"#define {up}_MU_TOL {self.mu_tol!r}\n#define {up}_RES_TOL {self.res_tol!r}\n"
        if self.exit_mu is not None:
            text += f"#define {up}_EXIT_MU {self.exit_mu!r}\n"
        return text

    # ------------------------------------------------------------ native
    def native_source(self, name: str = NATIVE_NAME) -> str:
        """One translation unit: the pieces, ``NAME_run`` (the loop and the solved test:
        mu <= mu_tol, res <= res_tol, the iterate's absolute sum < 1e300) and the CasADi
        calling convention of ``(x, r, m, dt) -> (u, m_next)`` under ``NAME`` (dense
        inputs and outputs; an absent input reads as zeros, an absent output is skipped),
        so ``casadi.external(NAME, library)`` loads it."""
        prec = precision_of("double")
        n, up = self.sizes, name.upper()
        nx, nu, nr, nm, nz, nl, nh = (n[k] for k in ("nx", "nu", "nr", "nm", "nz", "nl", "nh"))
        size_sum = [f"  for (k = 0; k < {size}; ++k) size += fabs({label}[cur][k]);"
                    for label, size in (("z", nz), ("ll", nl), ("lu", nh)) if size]
        run = "\n".join([
            f"static void {name}_run(const double *x, const double *ref, const double *m, "
            "double *u, double *mn)", "{",
            f"  double {self.iterate_arrays()};",
            f"  double d[{n['nd']}], mu[1] = {{0.0}}, res[1] = {{0.0}};",
            "  double size = 0.0;", "  int o, k, cur = 0;", *self.load_iterate("m", "  "),
            *self.loop(name, "  "), *size_sum,
            f"  (void){name}_finish(z[cur]{self.multipliers('cur')}, m, (mu[0] <= "
            f"{up}_MU_TOL && res[0] <= {up}_RES_TOL && size < 1e300) ? 1.0 : 0.0, u, mn);",
            "}", ""])
        return ("/* An iterative step of flatctl: its pieces through flatctl's emitter "
                "(double). */\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n\n"
                + self.defines(name) + "\n"
                + finiteness_helpers(name, prec, vectors=False, nan=False) + "\n"
                + "\n".join(self.pieces(name, prec)) + "\n" + run
                + _casadi_abi(name, (nx, nr, nm, 1), (nu, nm)))

    def digest(self) -> str:
        """What the C of this step is made of, by digest (equal pieces, equal C)."""
        text = "".join(f.serialize() for f in (self.linearize, self.start, self.iteration,
                                               self.finish))
        text += repr((sorted(self.sizes.items()), self.iterations, self.outer,
                      self.exit_mu, self.mu_tol, self.res_tol))
        return hashlib.sha256(text.encode()).hexdigest()

    def native(self) -> ca.Function:
        """The step as C in a cached shared library, loaded as a CasADi external. Writing
        the C takes ~0.5 s for a 20-step MPC; a step whose pieces serialize to the same
        text (~40 ms to tell) reuses the library loaded in this process."""
        return _native_loaded(_NativeKey(self.digest(), self))


@dataclass(frozen=True)
class _NativeKey:
    digest: str
    step: IterativeStep = field(compare=False, hash=False)


@remember
@functools.lru_cache(maxsize=16)
def _native_loaded(key: _NativeKey) -> ca.Function:
    path = build_shared(key.step.native_source(NATIVE_NAME), "flatctl_step")
    return ca.external(NATIVE_NAME, str(path))


def _casadi_abi(name: str, sizes_in: tuple[int, ...], sizes_out: tuple[int, ...]) -> str:
    """CasADi's calling convention around ``NAME_run(x, ref, m, u, mn)`` (inputs
    ``x, r, m, dt``; outputs ``u, m_next``)."""
    nx, nr, nm, _ = sizes_in
    nu = sizes_out[0]
    sparsity = "\n".join(f"static const long long int {name}_sp{i}[3] = {{{size}, 1, 1}};"
                         for i, size in enumerate(sorted(set(sizes_in + sizes_out))))
    sp_index = {size: i for i, size in enumerate(sorted(set(sizes_in + sizes_out)))}

    def table(kind: str, rows, ctype: str) -> str:
        cases = "".join(f"    case {i}: return {value};\n" for i, value in enumerate(rows))
        return (f"EXPORT {ctype} {name}_{kind}(long long int i)\n{{\n  switch (i) {{\n{cases}"
                "    default: return 0;\n  }\n}\n")
    return "\n".join([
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
