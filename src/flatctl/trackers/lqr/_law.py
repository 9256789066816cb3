"""The time-varying LQR tracker of section 3.1 (linearization about the reference) as a law.

Along a reference x_d(t), u_d(t) the error e = x - x_d of the discretized dynamics
x_k+1 = F(x_k, u_k) obeys, to first order, e_k+1 = A_k e_k + B_k (u_k - u_d,k) with
A_k = dF/dx, B_k = dF/du at the reference. The LQR of (A_k, B_k) with weights Q, R gives
gains K_k (:func:`flatctl.compile.tv_lqr_gains`: a backward discrete Riccati recursion)
and the law

    u = sat(u_d - K (x - x_d)),    sat: each input clipped to its bounds,

which is what this module builds: a static :class:`~flatctl.laws.FeedbackLaw` whose
reference row carries x_d, u_d **and the gain K** (row-major, ``K_<input>_<state>``), so
the same compiled law, its C and its self-test serve every time-varying gain table: the
gains are *passed in* with the reference (the rows of
:meth:`flatctl.compile.LQRTracker.reference_rows`). The law knows nothing of how K was
computed; the gain computation needs CasADi Jacobians and lives in :mod:`flatctl.compile`.

Differences x - x_d are plain differences (no angle wrap): a reference with a continuous
heading is assumed, as for the other trackers of this stage.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import sympy as sp

from ...errors import ModelError
from ...symbolic import FeedbackLaw, System

__all__ = ["lqr_law", "reference_symbols", "tracking_outputs"]


def tracking_outputs(sys: System, outputs=None) -> tuple[str, ...]:
    """The states whose error scores a tracking run: ``outputs``, else ('x', 'y') when the
    model has both, else every state.

    Examples
    --------
    >>> from flatctl.symbolic import extended_unicycle
    >>> tracking_outputs(extended_unicycle())
    ('x', 'y')
    """
    if outputs is None:
        names = sys.state_names
        return ("x", "y") if {"x", "y"} <= set(names) else tuple(names)
    chosen = tuple(str(o) for o in outputs)
    bad = [o for o in chosen if o not in sys.state_names]
    if bad or not chosen:
        raise ModelError(f"outputs {bad or list(chosen)} must be states of {sys.name!r} "
                         f"{list(sys.state_names)}. Fix: name one or more of its states.")
    return chosen


def reference_symbols(sys: System, suffix: str = "_d") -> tuple[sp.Symbol, ...]:
    """One real symbol ``<name><suffix>`` per state, then per input, checked unused."""
    taken = {*sys.state_names, *sys.input_names, *sys.parameter_names}
    out = []
    for name in (*sys.state_names, *sys.input_names):
        ref = f"{name}{suffix}"
        if ref in taken:
            raise ModelError(f"{sys.name!r} already has a symbol named {ref!r}, which the "
                             f"tracker needs for the reference of {name!r}. Fix: rename it.")
        out.append(sp.Symbol(ref, real=True))
    return tuple(out)


def _bound_symbols(sys: System, bounds: Mapping | None):
    """[(input index, lower symbol or None, upper symbol or None)] and their values."""
    bounds = dict(bounds or {})
    unknown = sorted(set(bounds) - set(sys.input_names))
    if unknown:
        raise ModelError(f"bounds of the LQR law name {unknown}, which are not inputs of "
                         f"{sys.name!r} {list(sys.input_names)}. Fix: bound inputs only (the "
                         "law saturates its command).")
    limits, values = [], {}
    for i, name in enumerate(sys.input_names):
        lo, hi = _pair(bounds.get(name, (None, None)), name)
        lo_s = sp.Symbol(f"{name}_lo", real=True) if lo is not None else None
        hi_s = sp.Symbol(f"{name}_hi", real=True) if hi is not None else None
        if lo_s is not None:
            values[lo_s.name] = lo
        if hi_s is not None:
            values[hi_s.name] = hi
        limits.append((i, lo_s, hi_s))
    return limits, values


def _pair(value, name: str) -> tuple[float | None, float | None]:
    try:
        lo, hi = value
    except (TypeError, ValueError):
        raise ModelError(f"bounds[{name!r}] must be a pair (lo, hi) (None or inf for an open "
                         f"side); got {value!r}.") from None
    out: list[float | None] = []
    for v in (lo, hi):
        if v is None or (isinstance(v, (int, float)) and not isinstance(v, bool)
                         and math.isinf(v)):
            out.append(None)
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float)) or math.isnan(v):
            raise ModelError(f"bounds[{name!r}] must hold numbers; got {value!r}.")
        out.append(float(v))
    if out[0] is not None and out[1] is not None and not out[0] < out[1]:
        raise ModelError(f"bounds[{name!r}] = {value!r} is empty: need lo < hi.")
    return out[0], out[1]


def lqr_law(sys: System, *, bounds: Mapping | None = None, outputs=None,
            name: str = "lqr_tracker") -> tuple[FeedbackLaw, dict[str, float]]:
    """The law u = sat(u_d - K (x - x_d)) of ``sys`` and the values of its bound parameters.

    Parameters
    ----------
    sys : System
    bounds : mapping, optional
        ``{input: (lo, hi)}``: the command is clipped to [lo, hi] (None or inf for an open
        side); an input not named is not clipped.
    outputs : sequence of str, optional
        The states whose error the diagnostics report (``error_<state>`` and their norm
        ``position_error``); default :func:`tracking_outputs`.
    name : str

    Returns
    -------
    law : FeedbackLaw
        States x; reference (x_d, u_d, K) with ``K_<input>_<state>`` row-major; parameters
        ``<input>_lo`` / ``<input>_hi`` of the bounded inputs.
    params : dict
        The bound values, for :func:`flatctl.compile.compile_law`.

    Examples
    --------
    >>> from flatctl.symbolic import extended_unicycle
    >>> law, params = lqr_law(extended_unicycle(), bounds={"a": (-0.5, 0.5)})
    >>> law.reference_names[:6]
    ('x_d', 'y_d', 'v_d', 'theta_d', 'a_d', 'omega_d')
    >>> law.parameter_names, params
    (('a_lo', 'a_hi'), {'a_lo': -0.5, 'a_hi': 0.5})
    >>> law.exprs[0].args[0], law.exprs[0].args[1].args[0]    # max(a_lo, min(a_hi, ...))
    (a_lo, a_hi)
    """
    refs = reference_symbols(sys)
    nx = sys.nstates
    xd, ud = refs[:nx], refs[nx:]
    gains = sp.Matrix(sys.ninputs, nx, lambda i, j: sp.Symbol(
        f"K_{sys.input_names[i]}_{sys.state_names[j]}", real=True))
    taken = {*sys.state_names, *sys.input_names, *sys.parameter_names}
    clash = sorted(taken & {s.name for s in gains})
    if clash:
        raise ModelError(f"{sys.name!r} already has symbols named {clash}, which the LQR law "
                         "needs for its gains. Fix: rename them.")
    err = sp.Matrix([x - d for x, d in zip(sys.states, xd)])
    limits, values = _bound_symbols(sys, bounds)
    exprs, guards, params = [], [], []
    for (i, lo, hi), u_d in zip(limits, ud):
        expr = u_d - (gains.row(i) * err)[0]
        if hi is not None:
            expr = sp.Min(expr, hi)
        if lo is not None:
            expr = sp.Max(expr, lo)
        if lo is not None or hi is not None:
            u = sys.input_names[i]
            guards.append(f"saturation: {u} clipped to [{lo or '-inf'}, {hi or 'inf'}]")
        params += [s for s in (lo, hi) if s is not None]
        exprs.append(expr)
    chosen = tracking_outputs(sys, outputs)
    errors = [(f"error_{o}", err[sys.state_names.index(o)]) for o in chosen]
    diagnostics = (*errors, ("position_error", sp.sqrt(sum(e**2 for _, e in errors))))
    sampling = tuple((s.name, 1.0) for s in gains)
    law = FeedbackLaw(name, sys.states, (*xd, *ud, *gains), tuple(params), sys.input_names,
                      tuple(exprs), tuple(guards), diagnostics=diagnostics, sampling=sampling)
    return law, values
