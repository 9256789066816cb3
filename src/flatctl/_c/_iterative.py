"""The C of an iterative solver's step: its SX pieces through the emitter, and the loop.

A step of this kind maps ``(x, r, m, dt) -> (u, m_next)`` where the carried memory ``m``
holds a warm-start iterate (the primal ``z`` and, when the problem has bounds, the
multipliers ``ll``, ``lu``) followed by counters. It is made of these SX functions:

- ``linearize(z_bar, x, r) -> d``: the data of one subproblem at the warm start;
- ``start(z, ll, lu) -> (z, ll, lu)``: an interior starting point;
- ``iteration(z, ll, lu, d) -> (z, ll, lu, mu, res, stat)``: one iteration, returning the
  iterate's complementarity ``mu``, its largest primal residual ``res`` and its largest
  dual (stationarity) residual ``stat``;
- ``polish(z, ll, lu, d, act, first) -> (z, ll, lu, ok, act_next)`` (optional): one
  round of a refinement of the last iterate, ``ok`` 1 when the refined point verified as
  a solution (else the iterate comes back unchanged); ``act`` (``na`` numbers) is a hint
  from the round before, ignored when ``first`` is 1, ``act_next`` the hint for the next
  round -- at most ``polish_rounds`` rounds, each only when the one before failed;
- ``finish(z, ll, lu, m, ok, feasible) -> (u, m_next)``: the command and the next memory,
  given whether the subproblem was solved and, if not, whether its last iterate is
  primal feasible.

:class:`IterativeStep` writes them as static C functions (``NAME_linearize``,
``NAME_start``, ``NAME_ipm``, ``NAME_polish``, ``NAME_finish``) and the loop that composes
them, the **loop rule** (:meth:`IterativeStep.loop`): ``outer`` times linearize, start,
one iteration, then

- with an exit: after every iteration one polish round, the subproblem ending once a
  round verifies; the iterations end after the first iterate with ``mu <= exit_mu``,
  ``res <= res_tol`` and ``stat <= stat_tol``, or, once ``iterations`` have run, after
  the first *solved* one (``mu <= mu_tol``, same residuals), or at ``max_iterations`` --
  and after that last iterate the polish has all its ``polish_rounds``;
- without an exit: exactly ``iterations`` iterations, then every polish round (a round
  after one that verified repeats it exactly): a fixed cost.

The step is solved when the last subproblem's polish verified or its iterate is solved,
finite either way; if not, ``finish`` learns whether the iterate is primal feasible
(``res <= res_tol``). The native MPC step of :mod:`flatctl.trackers` and the user's C of
:mod:`flatctl.codegen` are both written from it, and :meth:`IterativeStep.function`
composes the same rule in MX (CasADi conditionals for the branches): the MPC's Python
step. Nothing here knows what the pieces solve.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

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
    (the data of a subproblem), and ``na`` with a polish (its hint). ``exit_mu`` None:
    always ``iterations`` iterations; else
    at most ``max_iterations`` (at least ``iterations``). ``error_input``: the command of
    a step refused for its inputs (inside the bounds; empty: zeros).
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
    polish: ca.Function | None = None
    polish_rounds: int = 1
    max_iterations: int = 0
    stat_tol: float = float("inf")
    error_input: tuple[float, ...] = ()

    @property
    def cap(self) -> int:
        """The most iterations a subproblem runs."""
        return self.iterations if self.exit_mu is None else max(self.iterations,
                                                                self.max_iterations)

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
                 [("zo", nz), ("llo", nl), ("luo", nh), ("mu", 1), ("res", 1), ("stat", 1)]),
            *([] if self.polish is None else [
                emit(self.polish, "polish", [("z", nz), ("ll", nl), ("lu", nh), ("d", nd),
                                             ("act", n.get("na", 0)), ("first", -1)],
                     [("zo", nz), ("llo", nl), ("luo", nh), ("ok", 1),
                      ("acto", n.get("na", 0))])]),
            emit(self.finish, "finish", [("z", nz), ("ll", nl), ("lu", nh),
                                         ("m", n["nm"]), ("ok", -1), ("feasible", -1)],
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
        """``z[2][NZ], ll[2][NL], lu[2][NH]`` (and the polish's ``act[2][NA]``): the two
        iterates (those arrays the problem has), to declare in the step's precision."""
        n = self.sizes
        return ", ".join(f"{label}[2][{n[key]}]" for label, key in
                         (("z", "nz"), ("ll", "nl"), ("lu", "nh"), ("act", "na"))
                         if n.get(key, 0) and (key != "na" or self.polish is not None))

    def load_iterate(self, memory: str, indent: str) -> list[str]:
        """The C lines copying the carried iterate from ``memory`` into the first one."""
        n = self.sizes
        nz, nl = n["nz"], n["nl"]
        return [f"{indent}memcpy({label}[0], {memory} + {start}, sizeof {label}[0]);"
                for label, start, size in (("z", 0, nz), ("ll", nz, nl),
                                           ("lu", nz + nl, n["nh"])) if size]

    def exit_test(self, up: str) -> str:
        """The C test that ends the iterations of a subproblem early (after ``k``)."""
        solved = (f" || (k >= {self.iterations} && mu[0] <= {up}_MU_TOL)"
                  if self.cap > self.iterations else "")
        return (f"res[0] <= {up}_RES_TOL && stat[0] <= {up}_STAT_TOL && (mu[0] <= "
                f"{up}_EXIT_MU{solved})")

    def locals(self, t: str) -> list[str]:
        """The declarations :meth:`loop` and :meth:`verdict` use (scalars in type ``t``;
        the iterate arrays come from :meth:`iterate_arrays`)."""
        rounds = ("" if self.polish is None else
                  "r, fin, " if self.exit_mu is not None else "r, ")
        return [f"{t} d[{self.sizes['nd']}], mu[1] = {{0.0}}, res[1] = {{0.0}}, "
                "stat[1] = {0.0}, pol[1] = {0.0};",
                f"int o, k, {rounds}cur = 0, solved, feasible, finite, ok;"]

    def loop(self, name: str, indent: str = "    ") -> list[str]:
        """The C lines of one step's subproblems: the loop rule (see the module).

        Per subproblem: linearize, start, one iteration, then after every iteration k
        (with an exit; without, only after the last): a polish round -- its rounds up to
        ``polish_rounds`` when this is the last iteration (k = the cap, or the exit test
        holds) -- breaking out once one verifies; else the next iteration. Uses the
        caller's :meth:`iterate_arrays` and :meth:`locals`, ``x`` and ``ref``.
        """
        up = name.upper()
        cur, nxt = self.multipliers("cur"), self.multipliers("1 - cur")
        early = self.exit_mu is not None
        body = [f"    (void){name}_ipm(z[cur]{cur}, d, z[1 - cur]{nxt}, mu, res, stat);",
                "    cur = 1 - cur;"]
        if self.polish is None:
            lines = [f"  for (k = 0; k < {self.cap}; ++k) {{",
                     *([f"    if (k > 0 && {self.exit_test(up)}) break;"] if early else []),
                     *body, "  }"]
        else:
            na = self.sizes.get("na", 0)
            hint = (lambda i: f", act[{i}]") if na else (lambda i: "")
            clear = ["memset(act[0], 0, sizeof act[0]);"] if na else []
            polish = (f"(void){name}_polish(z[cur]{cur}, d{hint('r % 2')}, r == 0 ? 1.0 : "
                      f"0.0, z[1 - cur]{nxt}, pol{hint('1 - r % 2')});")
            if early:
                lines = ["  pol[0] = 0.0;", f"  for (k = 0; k <= {self.cap}; ++k) {{",
                         "    if (k > 0) {",
                         f"      fin = k == {self.cap} || ({self.exit_test(up)});",
                         *(f"      {v}" for v in clear),
                         f"      for (r = 0; r < (fin ? {self.polish_rounds} : 1); ++r) {{",
                         f"        {polish}", "        if (pol[0] != 0.0) break;", "      }",
                         "      if (pol[0] != 0.0) {", "        cur = 1 - cur;",
                         "        break;", "      }", "      if (fin) break;", "    }", *body,
                         "  }"]
            else:   # a fixed cost: every iteration and every round (a round after the
                # one that verified repeats it exactly: its set is that round's)
                lines = [f"  for (k = 0; k < {self.cap}; ++k) {{", *body, "  }",
                         *(f"  {v}" for v in clear),
                         f"  for (r = 0; r < {self.polish_rounds}; ++r) {polish}",
                         "  if (pol[0] != 0.0) cur = 1 - cur;"]
        lines = [f"for (o = 0; o < {self.outer}; ++o) {{",
                 f"  (void){name}_linearize(z[cur], x, ref, d);",
                 f"  (void){name}_start(z[cur]{cur}, z[1 - cur]{nxt});",
                 "  cur = 1 - cur;", *lines, "}"]
        return [indent + line for line in lines]

    def verdict(self, name: str, indent: str, finite: list[str],
                good: Callable[[str], str] | None = None) -> list[str]:
        """The C lines after :meth:`loop`: ``ok`` (the last subproblem's polish verified,
        or its iterate is solved: mu <= mu_tol, res <= res_tol, stat <= stat_tol) and
        ``feasible`` (res <= res_tol), both for a finite iterate.

        ``finite`` are the lines that set ``finite`` for ``z[cur]``, ``ll[cur]``,
        ``lu[cur]``; ``good(v)`` a C test that the scalar v is finite (under -ffast-math,
        where a NaN may compare true), if any.
        """
        up = name.upper()
        g = (lambda v: f"{good(v)} && ") if good is not None else (lambda v: "")
        lines = [f"solved = {g('mu[0]')}mu[0] <= {up}_MU_TOL && {g('res[0]')}res[0] <= "
                 f"{up}_RES_TOL && {g('stat[0]')}stat[0] <= {up}_STAT_TOL;",
                 f"feasible = {g('res[0]')}res[0] <= {up}_RES_TOL;", *finite,
                 "ok = finite && (pol[0] != 0.0 || solved);", "feasible = finite && feasible;"]
        return [indent + line for line in lines]

    # ------------------------------------------------------------ the same rule in MX
    def _mx_exit(self, k: int, mu, res, stat):
        """:meth:`exit_test` as an MX expression."""
        residuals = ca.logic_and(res <= self.res_tol, stat <= self.stat_tol)
        tight = mu <= self.exit_mu
        if self.cap > self.iterations and k >= self.iterations:
            tight = ca.logic_or(tight, mu <= self.mu_tol)
        return ca.logic_and(residuals, tight)

    def _mx_rounds(self, z, ll, lu, ok, act, d):
        """The polish's rounds after the first, each only when the one before failed (with
        a fixed count, every round: one after a verified round repeats it exactly)."""
        n = self.sizes
        zs, lls, lus = (ca.MX.sym(v, n[key]) for v, key in (("z", "nz"), ("ll", "nl"),
                                                             ("lu", "nh")))
        oks, acts, ds = ca.MX.sym("ok"), ca.MX.sym("act", n.get("na", 0)), \
            ca.MX.sym("d", n["nd"])
        args = [oks, zs, lls, lus, acts, ds]
        assert self.polish is not None
        z1, ll1, lu1, ok1, act1 = self.polish(zs, lls, lus, ds, acts, 0)
        run = ca.Function("flatctl_polish_round", args, [z1, ll1, lu1, ok1, act1])
        keep = ca.Function("flatctl_polish_kept", args, [zs, lls, lus, oks, acts])
        guarded = ca.Function.conditional("flatctl_polish_rounds", [run], keep)
        z0, ll0, lu0 = z, ll, lu
        for _ in range(self.polish_rounds - 1):         # ok = 0: the next round
            if self.exit_mu is None:
                zn, lln, lun, ok, act = self.polish(z0, ll0, lu0, d, act, 0)
                z, ll, lu = zn, lln, lun
            else:
                z, ll, lu, ok, act = guarded(ok, ok, z, ll, lu, act, d)
        return z, ll, lu, ok

    def _mx_body(self, k: int) -> ca.Function:
        """What the loop does after iteration k, as an MX function of its state
        ``(stop, z, ll, lu, mu, res, stat, pol, stop, d) -> (z, ll, lu, mu, res, stat,
        pol, stop)``: nothing once ``stop`` is 1; else the polish round(s) and, unless
        they end the subproblem, the next iteration (CasADi conditionals: branches)."""
        n = self.sizes
        z, ll, lu = (ca.MX.sym(v, n[key]) for v, key in (("z", "nz"), ("ll", "nl"),
                                                          ("lu", "nh")))
        mu, res, stat, pol, stop = (ca.MX.sym(v) for v in ("mu", "res", "stat", "pol", "stop"))
        d = ca.MX.sym("d", n["nd"])
        state = [z, ll, lu, mu, res, stat, pol, stop]
        early = self.exit_mu is not None
        iterate = [*self.iteration(z, ll, lu, d), ca.MX(0), ca.MX(0)]
        stopped = [z, ll, lu, mu, res, stat, pol, ca.MX(1)]
        if self.polish is None:
            body = [ca.if_else(self._mx_exit(k, mu, res, stat), a, b)
                    for a, b in zip(stopped, iterate)] if early else iterate
        elif not early and k < self.cap:
            body = iterate
        else:
            z1, ll1, lu1, ok1, act1 = self.polish(z, ll, lu, d, ca.MX.zeros(n.get("na", 0)), 1)
            final = ca.MX(1) if k == self.cap else self._mx_exit(k, mu, res, stat)
            parts = [ca.MX.sym(v, x.sparsity()) for v, x in
                     (("z1", z1), ("ll1", ll1), ("lu1", lu1), ("ok1", ok1), ("act1", act1))]
            args = [*state, *parts, d]
            zr, llr, lur, okr = self._mx_rounds(parts[0], parts[1], parts[2], parts[3],
                                                parts[4], d)
            branches = [ca.Function(f"flatctl_{label}_{k}", args, outs) for label, outs in (
                ("polished", [*parts[:3], mu, res, stat, ca.MX(1), ca.MX(1)]),
                ("rounds", [zr, llr, lur, mu, res, stat, okr, ca.MX(1)]),
                ("next", iterate))]
            choose = ca.Function.conditional(f"flatctl_after_{k}", branches[:2], branches[2])
            index = ca.if_else(ok1, 0, ca.if_else(final, 1, 2))
            body = choose.call([index, *state, z1, ll1, lu1, ok1, act1, d])
        run = ca.Function(f"flatctl_after_{k}_run", [*state, d], body)
        keep = ca.Function(f"flatctl_after_{k}_keep", [*state, d], state)
        return ca.Function.conditional(f"flatctl_after_{k}_guarded", [run], keep)

    def function(self, name: str) -> ca.Function:
        """``(x, r, m, dt) -> (u, m_next)``: the step as one MX function of the pieces, by
        the rule of :meth:`loop` and :meth:`verdict` (dt is not read: the pieces hold the
        step's own) -- what CasADi's VM runs, the reference the C is checked against."""
        n = self.sizes
        x, r = ca.MX.sym("x", n["nx"]), ca.MX.sym("r", n["nr"])
        m, dt = ca.MX.sym("m", n["nm"]), ca.MX.sym("dt")
        nz, nl, nh = n["nz"], n["nl"], n["nh"]
        z, ll, lu = m[:nz], m[nz:nz + nl], m[nz + nl:nz + nl + nh]
        pol = ca.MX(0)
        bodies = [self._mx_body(k) for k in range(1, self.cap + 1)]
        for _ in range(self.outer):
            d = self.linearize(z, x, r)
            z, ll, lu = self.start(z, ll, lu)
            z, ll, lu, mu, res, stat = self.iteration(z, ll, lu, d)
            pol = stop = ca.MX(0)
            for k, body in enumerate(bodies, start=1):
                if self.polish is None and k == self.cap:
                    break                      # the cap's iterations are done
                z, ll, lu, mu, res, stat, pol, stop = body(stop, z, ll, lu, mu, res, stat,
                                                           pol, stop, d)
        finite = ca.sum1(ca.fabs(ca.vertcat(z, ll, lu))) < 1e300
        solved = ca.logic_and(ca.logic_and(mu <= self.mu_tol, res <= self.res_tol),
                              stat <= self.stat_tol)
        ok = ca.logic_and(finite, ca.logic_or(pol, solved))
        feasible = ca.logic_and(finite, res <= self.res_tol)
        u, m_next = self.finish(z, ll, lu, m, ok, feasible)
        return ca.Function(name, [x, r, m, dt], [u, m_next], ["x", "r", "m", "dt"],
                           ["u", "m_next"])

    def error_values(self) -> tuple[float, ...]:
        """The command of a step refused for its inputs (zeros when none is given)."""
        return self.error_input or (0.0,) * self.sizes["nu"]

    def defines(self, name: str) -> str:
        """``#define NAME_MU_TOL``, ``NAME_RES_TOL``, ``NAME_STAT_TOL`` (and
        ``NAME_EXIT_MU``) lines."""
        up = name.upper()
        text = (f"#define {up}_MU_TOL {self.mu_tol!r}\n#define {up}_RES_TOL {self.res_tol!r}\n"
                f"#define {up}_STAT_TOL {self.stat_tol!r}\n")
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
        n = self.sizes
        nx, nu, nr, nm, nz, nl, nh = (n[k] for k in ("nx", "nu", "nr", "nm", "nz", "nl", "nh"))
        size_sum = [f"for (k = 0; k < {size}; ++k) size += fabs({label}[cur][k]);"
                    for label, size in (("z", nz), ("ll", nl), ("lu", nh)) if size]
        run = "\n".join([
            f"static void {name}_run(const double *x, const double *ref, const double *m, "
            "double *u, double *mn)", "{",
            f"  double {self.iterate_arrays()};", *(f"  {v}" for v in self.locals("double")),
            "  double size = 0.0;", *self.load_iterate("m", "  "), *self.loop(name, "  "),
            *self.verdict(name, "  ", [*size_sum, "finite = size < 1e300;"]),
            f"  (void){name}_finish(z[cur]{self.multipliers('cur')}, m, ok ? 1.0 : 0.0, "
            "feasible ? 1.0 : 0.0, u, mn);",
            "}", ""])
        return ("/* An iterative step of flatctl: its pieces through flatctl's emitter "
                "(double). */\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n\n"
                + self.defines(name) + "\n"
                + finiteness_helpers(name, prec, vectors=False, nan=False) + "\n"
                + "\n".join(self.pieces(name, prec)) + "\n" + run
                + _casadi_abi(name, (nx, nr, nm, 1), (nu, nm)))

    def digest(self) -> str:
        """What the C of this step is made of, by digest (equal pieces, equal C)."""
        pieces = (self.linearize, self.start, self.iteration, self.polish, self.finish)
        text = "".join(f.serialize() for f in pieces if f is not None)
        text += repr((sorted(self.sizes.items()), self.iterations, self.outer,
                      self.exit_mu, self.mu_tol, self.res_tol, self.polish is None, self.cap,
                      self.stat_tol, self.error_input, self.polish_rounds))
        return hashlib.sha256(text.encode()).hexdigest()

    def native(self) -> ca.Function:
        """The step as C in a cached shared library, loaded as a CasADi external. Writing
        the C takes ~0.5 s for a 20-step MPC; a step whose pieces serialize to the same
        text (~40 ms to tell) reuses the library loaded in this process."""
        return _native_loaded(_NativeKey(self.digest(), self))


#: Flags of the in-process step's library. -O1, not -O2: on the 20-step MPC of the course
#: (1.4 MB of straight-line C, two pieces of ~15 000 lines) gcc takes 8.2 s at -O1 and
#: 13.7 s at -O2 (register allocation of the long pieces), and the step runs as fast
#: (157 vs 156 us for a cold-start QP); -O0 builds in 2.3 s but runs 2.5x slower. The C
#: written for users keeps their flags (codegen).
NATIVE_FLAGS = ("-O1", "-std=c99")


@dataclass(frozen=True)
class _NativeKey:
    digest: str
    step: IterativeStep = field(compare=False, hash=False)


@functools.lru_cache(maxsize=1)
def _writer_tag() -> str:
    """A digest of the code that writes the native step's C (this room's modules): a
    cached library keyed by a step's digest is one this code wrote."""
    digest = hashlib.sha256()
    for path in sorted(Path(__file__).parent.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return digest.hexdigest()[:20]


@remember
@functools.lru_cache(maxsize=16)
def _native_loaded(key: _NativeKey) -> ca.Function:
    # keyed by the pieces' digest and the emitter's own code: a library built before (by
    # this or another process) is found without writing its C (1.3 s for the course's
    # 20-step MPC, against 40 ms for the digest)
    path = build_shared(lambda: key.step.native_source(NATIVE_NAME), "flatctl_step",
                        flags=NATIVE_FLAGS, key=f"{key.digest}:{_writer_tag()}")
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
