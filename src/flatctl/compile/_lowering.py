"""A :class:`~flatctl.laws.FeedbackLaw` as functions: CasADi, native C and a numpy reference.

What :mod:`flatctl.compile` runs, built once per law and cached for the process:

- :func:`generic_function` -- the law through :mod:`flatctl.compile`, parameters as an
  input: ``(x, r, p[, m, dt]) -> (u[, m_next])``;
- :func:`baked_function` -- the same with the parameter values as constants (the
  ``.function`` of the compiled-controller protocol);
- :func:`flagged_function` -- the generic function plus a finiteness flag;
- :func:`native` -- the generic and flagged functions as C in a shared library (built
  once per source hash into :func:`flatctl.compile.cache_dir`), with a row loop for
  batches run over threads by :func:`native_batch`;
- :func:`reference_function` -- the law through ``sympy.lambdify``/numpy, independent of
  CasADi, for cross-checks.
"""

from __future__ import annotations

import functools
import os
import re
import threading
from collections.abc import Callable, Mapping
from concurrent.futures import ThreadPoolExecutor

import casadi as ca
import numpy as np
import sympy as sp

from .. import _c as cbuild
from .._c import checked_instructions, remember
from . import _bridge as bridge
from ._range import range_operands
from ..symbolic import NUMPY_MODULES

__all__ = ["PARALLEL_ROWS", "baked_function", "clear_caches", "default_threads",
           "flagged_function", "generic_function", "native", "native_batch",
           "reference_function", "vm_batch"]

_DP = cbuild.DOUBLE_P
_BUILD_LOCK = threading.Lock()


# ---------------------------------------------------------------- symbolic, once per law
def _ident(name: str) -> str:
    """``name`` made a C/CasADi identifier (the law's name is free text)."""
    out = re.sub(r"\W", "_", name)
    return out if out[:1].isalpha() else f"law_{out}"


@functools.lru_cache(maxsize=64)
def generic_function(law) -> ca.Function:
    """The law with its parameters as an input: ``(x, r, p[, m, dt]) -> (u[, m_next])``.

    Converted once per law (through :mod:`flatctl.compile`) and cached.
    """
    inputs = [("x", law.states), ("r", law.reference), ("p", law.parameters)]
    outputs = [("u", law.exprs)]
    if law.memory:
        dt = law.step if law.step is not None else sp.Dummy("dt")
        inputs += [("m", law.memory), ("dt", [dt])]
        outputs.append(("m_next", law.memory_next))
    return bridge.casadi_function(f"{_ident(law.name)}_law", inputs, outputs)


def baked_function(law, pvec: np.ndarray) -> ca.Function:
    """``(x, r) -> (u)`` or ``(x, r, m, dt) -> (u, m_next)`` with ``p = pvec`` as constants."""
    gen = generic_function(law)
    names = ["x", "r", "m", "dt"] if law.memory else ["x", "r"]
    sizes = [len(law.states), len(law.reference), len(law.memory), 1]
    args = [ca.SX.sym(n, k) for n, k in zip(names, sizes)]
    full: list[ca.SX | ca.DM] = [args[0], args[1], ca.DM(pvec), *args[2:]]
    outs = gen.call(full)
    return ca.Function(_ident(law.name), args, outs, names, ["u", "m_next"][:len(outs)])


@functools.lru_cache(maxsize=64)
def flagged_function(law) -> ca.Function:
    """:func:`generic_function` plus one input ``z`` (always 0) and one output ``flag``.

    ``flag = sum(z * e)`` over every input and output entry and every intermediate the
    range rule checks (:mod:`flatctl.compile._range`): 0 when all are finite, NaN
    otherwise (each product is 0 or NaN, so finite huge values cannot overflow the sum);
    ``z`` is an input so that CasADi cannot fold the products away.
    """
    gen = generic_function(law)
    ins = gen.sx_in()
    outs = gen.call(ins)
    values = gen.instructions_sx()
    checked = [values[k] for k in sorted(checked_instructions(gen))]
    z = ca.SX.sym("z")
    terms = [ca.sum1(z * v) for v in (*ins, *outs, *checked) if v.numel()]
    return ca.Function(f"{_ident(law.name)}_fast", [*ins, z],
                       [*outs, sum(terms, ca.SX(0))])


def _wrap_in(dtype):
    """:func:`flatctl.symbolic.np_wrap_angle` in ``dtype`` (its pi rounded to it, as C's)."""
    pi, two_pi = dtype(np.pi), dtype(2.0 * np.pi)

    def wrap(x):
        x = np.asarray(x, dtype=dtype)
        y = x - two_pi * np.ceil((x - pi) / two_pi)
        y = np.where(y > pi, y - two_pi, y)
        return np.where(y <= -pi, y + two_pi, y)
    return wrap


@functools.lru_cache(maxsize=64)
def _reference_parts(law, range_checks: bool, dtype):
    """The lambdified outputs (and range-rule operands) of ``law``, once per law."""
    modules = NUMPY_MODULES if dtype is np.float64 else [{"wrap_angle": _wrap_in(dtype)},
                                                          "numpy"]
    dt = [law.step if law.step is not None else sp.Dummy("dt")] if law.memory else []
    symbols = [*law.states, *law.reference, *law.parameters, *law.memory, *dt]
    groups = [list(law.exprs)] + ([list(law.memory_next)] if law.memory else [])
    fns = [sp.lambdify(symbols, g, modules=modules) for g in groups]
    operands = range_operands([*law.exprs, *law.memory_next]) if range_checks else []
    guard = sp.lambdify(symbols, operands, modules=modules) if operands else None
    return fns, guard


def reference_function(law, params: Mapping[str, float], *, range_checks: bool = True,
                       dtype=np.float64) -> Callable:
    """The law evaluated by ``sympy.lambdify``/numpy, independent of CasADi.

    Returns ``f(X, R[, M, dt]) -> U`` (or ``(U, M_next)`` for a stateful law) on rows:
    ``X`` of shape (N, nx), ``R`` (N, nr), ``M`` (N, nm), ``dt`` (N,). With
    ``range_checks`` (the default) a row is all NaN where an input is not finite or the
    range rule of :mod:`flatctl.compile._range` finds a non-finite operand of a clip,
    switch, division or other absorbing operation: the rows where compiled laws and
    generated C refuse to give a command. ``dtype=np.float32`` evaluates in single
    precision throughout (inputs, parameters, constants, the wrap), as float C does --
    what decides where float overflows.

    Examples
    --------
    >>> import sympy as sp
    >>> from flatctl.laws import FeedbackLaw
    >>> x, k = sp.symbols("x k", real=True)
    >>> law = FeedbackLaw("p", (x,), (), (k,), ("u",), (sp.Min(-k * x, 1),))
    >>> reference_function(law, {"k": 2.0})(np.array([[1.0], [-1e308]]), np.zeros((2, 0)))
    array([[-2.],
           [nan]])
    """
    dtype = np.dtype(dtype).type
    pvals = [dtype(params[n]) for n in law.parameter_names]
    fns, guard = _reference_parts(law, range_checks, dtype)

    def evaluate(X, R, M=None, DT=None):
        X, R = np.atleast_2d(X).astype(dtype), np.atleast_2d(R).astype(dtype)
        n = X.shape[0]
        cols = [*X.T, *R.T, *(np.full(n, p, dtype=dtype) for p in pvals)]
        if law.memory:
            cols += [*np.atleast_2d(M).astype(dtype).T,
                     np.broadcast_to(np.asarray(DT, dtype=dtype), (n,))]
        with np.errstate(all="ignore"):
            out = [np.column_stack([np.broadcast_to(np.asarray(v, float), (n,))
                                    for v in f(*cols)]) for f in fns]
            if range_checks:
                ok = np.all([np.isfinite(np.asarray(c, float)) for c in cols], axis=0)
                for v in guard(*cols) if guard is not None else ():
                    ok &= np.isfinite(np.broadcast_to(np.asarray(v, float), (n,)))
                for o in out:
                    o[~ok] = np.nan
        return out[0] if len(out) == 1 else tuple(out)

    return evaluate


# ---------------------------------------------------------------- batch backends
def _renamed(function: ca.Function, name: str) -> ca.Function:
    """The same SX function under another name."""
    ins = function.sx_in()
    return ca.Function(name, ins, function.call(ins), function.name_in(), function.name_out())


@functools.lru_cache(maxsize=64)
def native(law):
    """``(fast, batch)`` from the law's C, built once per source hash (cached on disk).

    ``fast`` is :func:`flagged_function` as a CasADi ``external``; ``batch`` the ctypes
    row loop of the batch kernel of :mod:`flatctl.compile._build` (None for a stateful law).
    Every exported symbol carries the law's identity -- a hash of its C
    (:func:`~flatctl.compile.source_tag`): ``<name>_<tag>_law``, ``<name>_<tag>_fast``,
    ``flatctl_<name>_<tag>_batch`` -- and the library is loaded only if it exports them
    (:func:`~flatctl.compile.load_shared`), so no other law's library can stand in.

    Raises
    ------
    CodegenError
        No compiler, or the build failed.
    """
    base = _ident(law.name)
    stem = f"flatctl_{base}"
    gen, fast = generic_function(law), flagged_function(law)
    tag = cbuild.source_tag(cbuild.casadi_source([gen, fast], f"{stem}_"))
    gen, fast = _renamed(gen, f"{base}_{tag}_law"), _renamed(fast, f"{base}_{tag}_fast")
    source = cbuild.casadi_source([gen, fast], f"{stem}_{tag}_")
    symbols = [fast.name()]
    if not law.memory:
        symbols.append(f"{stem}_{tag}_batch")
        source += cbuild.batch_kernel(fast, symbols[-1])
    with _BUILD_LOCK:
        lib, path = cbuild.load_shared(source, stem, symbols)
    entry = None if law.memory else cbuild.bind_batch(lib, symbols[-1])
    return ca.external(fast.name(), path), entry


def vm_batch(law, pvec, X, R) -> tuple[np.ndarray, np.ndarray]:
    """Rows through CasADi's VM: ``(U, ok)`` from :func:`flagged_function` called on
    (nx, N) columns, which maps it serially (measured: as fast as ``map(N, 'thread', 2)``
    on 2 shared cores, and no map to build); ``ok[k]`` is False where the range rule or a
    non-finite entry refuses row k."""
    n = X.shape[0]
    u, flag = flagged_function(law)(X.T, R.T, pvec, 0.0)
    U = np.asarray(u).reshape(-1, n).T.copy()
    return U, np.asarray(flag).reshape(n) == 0.0


#: Batches of at least this many rows are split over threads (ctypes releases the GIL;
#: the C loop shares nothing). Below it, thread start-up costs more than it saves.
PARALLEL_ROWS = 8192
_POOL: list = []


def default_threads() -> int:
    """Threads for a batch: the cores this process may use, at most 4."""
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        cores = os.cpu_count() or 1
    return max(1, min(4, cores))


def native_batch(entry, pvec, X, R, stride, U, threads) -> int:
    """Run the C row loop, in ``threads`` contiguous chunks; -1 or the first bad row."""
    n = X.shape[0]
    parts = threads if n >= PARALLEL_ROWS else 1
    edges = np.linspace(0, n, parts + 1).astype(int)

    def chunk(a, b):
        bad = entry(b - a, X[a:].ctypes.data_as(_DP), R[(a if stride else 0):].ctypes.data_as(_DP),
                    stride, pvec.ctypes.data_as(_DP), U[a:].ctypes.data_as(_DP))
        return -1 if bad < 0 else a + bad

    if parts == 1:
        return chunk(0, n)
    with _BUILD_LOCK:
        if not _POOL or _POOL[0]._max_workers < parts:
            _POOL[:] = [ThreadPoolExecutor(max_workers=parts, thread_name_prefix="flatctl")]
    found = [r for r in _POOL[0].map(chunk, edges[:-1], edges[1:]) if r >= 0]
    return min(found, default=-1)


for _cached in (generic_function, flagged_function, native, _reference_parts):
    remember(_cached)
#: Forget the laws' CasADi functions and the libraries loaded in this process (every
#: room's in-process caches); the built libraries on disk stay.
clear_caches = cbuild.clear_caches
