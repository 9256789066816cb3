"""Verification of generated C against the Python law: a check that can fail.

:func:`verify_c` reads the sidecar ``NAME.json`` written by
:func:`flatctl.codegen.generate_c`, rebuilds the controller it names, compiles ``NAME.c``
with a small harness under the strict flags (:data:`STRICT_C_FLAGS`, plus ``-shared
-fPIC``; another compiler or extra flags such as ``-ffast-math`` on request) and compares
every entry point with the law evaluated by ``sympy.lambdify``/numpy
(:func:`flatctl.compile.reference_function`, with the range rule) on the rows of
:mod:`flatctl.codegen._rows`, given to both exactly as the C's precision holds them:

- random rows in the law's operating range and its edge rows: C must agree within the
  tolerance (double: 1e-12 + 1e-12 |u|; float: 1e-4 of each output's range). A row
  outside it counts as *ill-conditioned* -- not as a failure -- only when the law itself
  takes C's value within 16 units in the last place of the inputs (a switch or a cut
  the precision cannot resolve); rows where the *law* gives no finite command are a
  failure of the law ("it overflows for these gains"), and C must still refuse them;
- range rows (entries at +-1e308, or +-3e38 in float): where Python gives no command C
  must return ``NAME_ERR_RANGE`` with u = 0, elsewhere agree;
- bad rows (NaN, +-inf, dt <= 0): the documented return code, u = 0, and the carried
  memory after the error (commanded entries 0, others kept);
- ``NAME_init_from_ref``: the memory from the reference, both directions, NaN refused.

Every count is reported (nothing skipped) and ``to_json()`` is valid JSON (non-finite
numbers become the strings ``"nan"``, ``"inf"``, ``"-inf"``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._c import Precision, check_identifier
from ..compile import commanded_memory, controller_from_spec, SolverEntry
from ..errors import CodegenError
from . import _templates as ct
from ._entries import Entry, target_entries
from ._harness import BuiltC, build_c
from ._reports import VerifyReport
from ._rows import Block, Reference, bad_rows, edge_rows, expected, random_rows, range_rows, \
    spread, tolerance
from ._sidecar import ATOL, FLOAT_RANGE_TOL, RTOL, read_sidecar
from ._solver_c import verify_solver_c

__all__ = ["verify_c"]

def _run(built: BuiltC, e: Entry, block: Block):
    """(C outputs with the memory after the call appended, return codes) of ``block``."""
    U, MN, RC = built.run(e.index, block.X, block.R, block.M, block.DT)
    return (np.hstack([U, MN]) if e.memory else U), RC


# ---------------------------------------------------------------- compare
@dataclass(frozen=True)
class _Tally:
    abs_error: float = 0.0
    rel_error: float = 0.0
    mixed_error: float = 0.0
    range_error: float = 0.0
    worst: dict | None = None
    worst_scaled: float = -1.0
    refused: int = 0
    ill: int = 0
    law_nonfinite: int = 0
    failures: tuple[str, ...] = ()

    def merged(self, o: _Tally) -> _Tally:
        worst, scaled = ((o.worst, o.worst_scaled) if o.worst is not None
                         and o.worst_scaled >= self.worst_scaled
                         else (self.worst, self.worst_scaled))
        return _Tally(max(self.abs_error, o.abs_error), max(self.rel_error, o.rel_error),
                      max(self.mixed_error, o.mixed_error),
                      max(self.range_error, o.range_error), worst, scaled,
                      self.refused + o.refused, self.ill + o.ill,
                      self.law_nonfinite + o.law_nonfinite, self.failures + o.failures)


def _where(e: Entry, block: Block, k: int) -> str:
    text = f"x={block.X[k].tolist()}"
    text += f", r={block.R[k].tolist()}" if e.law.reference else ""
    return text + (f", m={block.M[k].tolist()}, dt={float(block.DT[k])}" if e.memory else "")


def _after_error(e: Entry, block: Block) -> np.ndarray:
    """The memory each row must hold after an error: commanded entries 0, others kept."""
    M = block.M.copy()
    for i, _ in commanded_memory(e.law):
        M[:, i] = 0.0
    return M


def _refusals(e: Entry, block: Block, C, RC, rows, codes=None) -> tuple[str, ...]:
    """Failures among ``rows`` that must be refused: the code, u = 0, the memory rule."""
    nu = e.dims[2]
    want_rc = codes if codes is not None else np.full(len(block), ct.CODE["ERR_RANGE"])
    bad = rows & ((want_rc != RC) | (C[:, :nu] != 0).any(axis=1))
    if e.memory:
        after = _after_error(e, block)
        same = (C[:, nu:] == after) | (np.isnan(C[:, nu:]) & np.isnan(after))
        bad |= rows & ~same.all(axis=1)
    return tuple(f"{e.c_name}: expected return code {int(want_rc[k])}, u = 0"
                 + (f" and memory {_after_error(e, block)[k].tolist()}" if e.memory else "")
                 + f" at {_where(e, block, k)}; got code {int(RC[k])}, {C[k].tolist()}"
                 for k in np.flatnonzero(bad)[:3])


def _compare(e: Entry, block: Block, C, RC, P, tol, prec: Precision, kind: str,
             ref) -> _Tally:
    """The numbers and failures of one block of finite rows (random, edge or range)."""
    finite = np.isfinite(P).all(axis=1)
    fails = list(_refusals(e, block, C, RC, ~finite))
    law_nonfinite = 0
    if kind != "range" and (~finite).any():
        law_nonfinite = int((~finite).sum())
        k = int(np.flatnonzero(~finite)[0])
        fails.append(f"{e.c_name}: the law itself gives no finite command at {law_nonfinite} "
                     f"of the {kind} inputs in its operating range, e.g. {_where(e, block, k)} "
                     f"(Python {P[k].tolist()}): the gains or limits overflow {prec.name}. Fix: "
                     "smaller gains, or limits on the outputs.")
    fails += [f"{e.c_name}: code {int(RC[k])} where the law gives {P[k].tolist()} at "
              f"{_where(e, block, k)}" for k in np.flatnonzero(finite & (RC != 0))[:3]]
    rows = finite & (RC == 0)
    err = np.where(rows[:, None], np.abs(C - P), 0.0)
    over = rows & (err > tol).any(axis=1)
    ill = np.zeros(len(block), bool)
    if over.any():
        sub = block.take(over)
        low, high = spread(e, sub, prec, P[over], reference=ref)
        inside = ((C[over] >= low - tol[over]) & (C[over] <= high + tol[over])).all(axis=1)
        ill[np.flatnonzero(over)[inside]] = True
        fails += [f"{e.c_name}: C {C[k].tolist()} vs Python {P[k].tolist()} at "
                  f"{_where(e, block, k)}" for k in np.flatnonzero(over & ~ill)[:3]]
    good = rows & ~ill
    gerr = np.where(good[:, None], err, 0.0)
    rel = np.where(good[:, None] & (P != 0), gerr / np.where(P != 0, np.abs(P), 1.0), 0.0)
    mixed = gerr / np.maximum(1.0, np.abs(np.nan_to_num(P)))
    span = tol / (FLOAT_RANGE_TOL if prec.name == "float" else 1.0)
    scaled = gerr / np.maximum(tol, 1e-300)
    worst, worst_scaled = None, -1.0
    if good.any():
        k = int(np.argmax(np.where(good, scaled.max(axis=1), -1.0)))
        worst_scaled = float(scaled[k].max())
        worst = {"entry": e.c_name, "kind": kind, "x": block.X[k].tolist(),
                 "r": block.R[k].tolist(),
                 **({"m": block.M[k].tolist(), "dt": float(block.DT[k])} if e.memory else {}),
                 "c": C[k].tolist(), "python": P[k].tolist(), "abs_error": float(gerr[k].max())}
    return _Tally(float(gerr.max(initial=0.0)), float(rel.max(initial=0.0)),
                  float(mixed.max(initial=0.0)),
                  float((gerr / np.maximum(span, 1e-300)).max(initial=0.0))
                  if prec.name == "float" else 0.0,
                  worst, worst_scaled, int((~finite).sum()), int(ill.sum()), law_nonfinite,
                  tuple(fails))


def _check_start(built: BuiltC, e: Entry, prec: Precision, rng) -> _Tally:
    """NAME_init_from_ref against the start expressions, both directions, NaN refused."""
    import sympy as sp

    from ..symbolic import NUMPY_MODULES
    exprs, direction = e.start
    law = e.law
    values = {p: e.compiled.params[p.name] for p in law.parameters}
    fn = sp.lambdify([*law.reference, direction], [x.xreplace(values) for x in exprs],
                     modules=NUMPY_MODULES)
    R = random_rows(law, prec, rng, 200).R
    R = np.vstack([R, R[:2]])
    R[-2:, 0] = (math.nan, math.inf)
    D = np.where(np.arange(len(R)) % 2 == 0, 1, -1)
    with np.errstate(all="ignore"):
        want = np.column_stack([np.broadcast_to(np.asarray(v, float), (len(R),))
                                for v in fn(*R.T, D.astype(float))])
    want[-2:] = 0.0
    M, RC = built.start(e.index, R, D)
    want_rc = np.full(len(R), ct.CODE["OK"])
    want_rc[-2:] = ct.CODE["ERR_REF"]
    close = np.abs(M - want) <= 16 * prec.eps * np.maximum(np.abs(want), 1.0)
    bad = np.flatnonzero((want_rc != RC) | ~close.all(axis=1))[:3]
    return _Tally(failures=tuple(
        f"{e.c_name[:-5]}_init_from_ref: ref={R[k].tolist()}, direction={int(D[k])}: got code "
        f"{int(RC[k])}, memory {M[k].tolist()}; expected {int(want_rc[k])}, {want[k].tolist()}"
        for k in bad))


# ---------------------------------------------------------------- verify_c
def verify_c(directory, name: str = "controller", *, controller=None, n_random: int = 10_000,
             seed: int = 0, build_dir=None, compiler: str | None = None,
             flags: Sequence[str] | None = None) -> VerifyReport:
    """Build the generated C and compare it with the Python law (see the module).

    Parameters
    ----------
    directory, name : path-like, str
        Where :func:`flatctl.codegen.generate_c` wrote the files.
    controller : CompiledLaw, optional
        Needed only for laws the sidecar cannot rebuild (kind ``'law'``); checked
        against the sidecar otherwise.
    n_random : int
        Random inputs per entry point (plus the edge, range and bad rows).
    seed : int
        Seed of the random inputs.
    build_dir : path-like, optional
        Where the harness and library are built (default: a temporary directory).
    compiler : str, optional
        The C compiler (default :func:`flatctl.compile.find_compiler`).
    flags : sequence of str, optional
        Compiler flags (default :data:`~flatctl.codegen.STRICT_C_FLAGS`); e.g. add
        ``-ffast-math``.

    Returns
    -------
    VerifyReport

    Raises
    ------
    CodegenError
        Missing or foreign files, no C compiler, or a build error (warnings are errors);
        ``n_random`` not an integer >= 0, ``flags`` not a sequence of strings.

    Notes
    -----
    An MPC is checked on at most 400 random rows (each is a full solver step).
    """
    if isinstance(n_random, bool) or not isinstance(n_random, (int, np.integer)) \
            or n_random < 0:
        raise CodegenError(f"n_random must be an integer >= 0 (random points to compare); "
                           f"got {n_random!r}. Fix: e.g. n_random=10000.")
    if flags is not None and (isinstance(flags, (str, bytes))
                              or not all(isinstance(f, str) for f in flags)):
        raise CodegenError(f"flags must be a sequence of strings, one flag each; got "
                           f"{flags!r:.60}. Fix: e.g. flags=['-O2', '-std=c99'].")
    if controller is None:
        data = read_sidecar(Path(directory), check_identifier(name))
        controller = controller_from_spec(data["controller"])
    listed = target_entries(controller)
    if isinstance(listed[0], SolverEntry):     # a solver step: its own rows and harness
        return verify_solver_c(directory, name, controller, listed[0],
                               n_random=min(n_random, 400), seed=seed, build_dir=build_dir,
                               compiler=compiler, flags=flags)
    rng = np.random.default_rng(seed)
    tally, n_edge = _Tally(), 0
    with build_c(directory, name, controller=controller, compiler=compiler, flags=flags,
                 build_dir=build_dir) as built:
        prec, entries = built.precision, built.entries
        for e in entries:
            ref = Reference(e, prec)
            params = dict(e.compiled.params)
            blocks = [("random", random_rows(e.law, prec, rng, n_random)),
                      ("edge", edge_rows(e.law, params, prec)), ("range", range_rows(e.law, prec))]
            P_random = expected(e, blocks[0][1], reference=ref)
            for kind, block in blocks:
                C, RC = _run(built, e, block)
                P = P_random if kind == "random" else expected(e, block, reference=ref)
                tol = (tolerance(P, prec) if prec.name == "double" else
                       np.broadcast_to(tolerance(P_random, prec)[0], P.shape))
                tally = tally.merged(_compare(e, block, C, RC, P, tol, prec, kind, ref))
            bad = bad_rows(e.law, prec)
            C, RC = _run(built, e, bad)
            tally = tally.merged(_Tally(failures=_refusals(e, bad, C, RC,
                                                           np.ones(len(bad), bool), bad.codes)))
            if e.start is not None:
                tally = tally.merged(_check_start(built, e, prec, rng))
            n_edge += len(blocks[1][1]) + len(blocks[2][1]) + len(bad)
        compiler_name, used_flags = built.compiler, built.flags
    tol_doc = ({"atol": ATOL, "rtol": RTOL} if prec.name == "double" else
               {"fraction_of_range": FLOAT_RANGE_TOL})
    return VerifyReport(name, tuple(e.law.name for e in entries), tally.abs_error,
                        tally.rel_error, tally.mixed_error, n_random * len(entries), n_edge,
                        compiler_name, used_flags, not tally.failures,
                        tally.worst, tally.failures[:10], tolerance=tol_doc,
                        precision=prec.name, max_range_error=tally.range_error,
                        n_refused=tally.refused, n_ill_conditioned=tally.ill,
                        n_law_nonfinite=tally.law_nonfinite)
