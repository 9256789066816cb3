"""The one bridge from sympy to CasADi.

Every conversion of a sympy expression into CasADi SX in flatctl goes through
:func:`to_casadi` (and the helpers built on it, :func:`casadi_function` and
:func:`system_function`). No other module converts.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import casadi as ca
import sympy as sp

from .errors import CodegenError
from .functions import guard_removable, wrap_angle

__all__ = ["to_casadi", "casadi_function", "system_function"]

_UNARY = {
    sp.sin: ca.sin, sp.cos: ca.cos, sp.tan: ca.tan,
    sp.asin: ca.asin, sp.acos: ca.acos, sp.atan: ca.atan,
    sp.sinh: ca.sinh, sp.cosh: ca.cosh, sp.tanh: ca.tanh,
    sp.exp: ca.exp, sp.log: ca.log, sp.Abs: ca.fabs, sp.sign: ca.sign,
    sp.floor: ca.floor, sp.ceiling: ca.ceil,
}


def to_casadi(expr: sp.Expr, mapping: Mapping[sp.Symbol, ca.SX]) -> ca.SX:
    """Convert one sympy expression to CasADi SX, symbols taken from ``mapping``.

    Raises
    ------
    CodegenError
        For a symbol missing from ``mapping`` or a function with no CasADi counterpart.
    """
    cache: dict[sp.Basic, ca.SX] = {}
    return _convert(guard_removable(sp.sympify(expr)), mapping, cache)


def _convert(e, mapping, cache):
    if e in cache:
        return cache[e]
    out = _convert_node(e, mapping, cache)
    cache[e] = out
    return out


def _convert_node(e, mapping, cache):
    conv = lambda a: _convert(a, mapping, cache)  # noqa: E731
    if isinstance(e, sp.Symbol):
        if e not in mapping:
            raise CodegenError(f"Symbol {e.name!r} has no CasADi counterpart here; known: "
                               f"{sorted(s.name for s in mapping)}.")
        return mapping[e]
    if e.is_Number or e in (sp.pi, sp.E):
        return ca.SX(float(e))
    if isinstance(e, sp.Add):
        return sum((conv(a) for a in e.args[1:]), conv(e.args[0]))
    if isinstance(e, sp.Mul):
        out = conv(e.args[0])
        for a in e.args[1:]:
            out = out * conv(a)
        return out
    if isinstance(e, sp.Pow):
        base, ex = e.args
        if ex == sp.Rational(1, 2):
            return ca.sqrt(conv(base))
        if ex == -1:
            return 1 / conv(base)
        if ex.is_Integer:
            return ca.constpow(conv(base), int(ex))
        return conv(base) ** conv(ex)
    if type(e) in _UNARY:
        return _UNARY[type(e)](conv(e.args[0]))
    if isinstance(e, sp.atan2):
        return ca.atan2(conv(e.args[0]), conv(e.args[1]))
    if isinstance(e, sp.sinc):
        return _sinc(conv(e.args[0]))
    if isinstance(e, wrap_angle):
        x = conv(e.args[0])
        return x - 2 * ca.pi * ca.ceil((x - ca.pi) / (2 * ca.pi))
    if isinstance(e, sp.Max):
        args = [conv(a) for a in e.args]
        out = args[0]
        for a in args[1:]:
            out = ca.fmax(out, a)
        return out
    if isinstance(e, sp.Min):
        args = [conv(a) for a in e.args]
        out = args[0]
        for a in args[1:]:
            out = ca.fmin(out, a)
        return out
    if isinstance(e, sp.Piecewise):
        out = None
        for value, cond in reversed(e.args):
            v = conv(value)
            out = v if out is None or cond == sp.true else ca.if_else(conv(cond), v, out)
        return out
    if isinstance(e, sp.core.relational.Relational):
        a, b = conv(e.lhs), conv(e.rhs)
        ops = {sp.StrictLessThan: ca.lt, sp.LessThan: ca.le, sp.StrictGreaterThan: ca.gt,
               sp.GreaterThan: ca.ge, sp.Equality: ca.eq, sp.Unequality: ca.ne}
        return ops[type(e)](a, b)
    if isinstance(e, (sp.And, sp.Or, sp.Not)):
        args = [conv(a) for a in e.args]
        if isinstance(e, sp.Not):
            return ca.logic_not(args[0])
        f = ca.logic_and if isinstance(e, sp.And) else ca.logic_or
        out = args[0]
        for a in args[1:]:
            out = f(out, a)
        return out
    raise CodegenError(f"No CasADi counterpart for the sympy function {type(e).__name__!r} in "
                       f"{e}. Supported: + - * / **, sqrt, trig/hyperbolic, exp, log, Abs, "
                       "sign, atan2, sinc, wrap_angle, Min, Max, Piecewise.")


#: |x| below this uses the Taylor series of sin(x)/x. At 1e-4 the series
#: 1 - x^2/6 + x^4/120 has error < x^6/5040 ~ 2e-28, far below double precision.
SINC_SERIES_BELOW = 1e-4


def _sinc(x):
    series = 1 - x**2 / 6 + x**4 / 120
    safe = ca.if_else(ca.fabs(x) < SINC_SERIES_BELOW, 1.0, x)
    return ca.if_else(ca.fabs(x) < SINC_SERIES_BELOW, series, ca.sin(safe) / safe)


def casadi_function(name: str, inputs: Sequence[tuple[str, Sequence[sp.Symbol]]],
                    outputs: Sequence[tuple[str, Sequence[sp.Expr]]]) -> ca.Function:
    """A CasADi Function of vector inputs (named groups of symbols) and vector outputs.

    Examples
    --------
    >>> import sympy as sp
    >>> x = sp.Symbol("x", real=True)
    >>> f = casadi_function("f", [("x", [x])], [("y", [x**2])])
    >>> float(f(3.0))
    9.0
    """
    mapping, sx_in = {}, []
    for label, syms in inputs:
        vec = ca.SX.sym(label, len(syms))
        sx_in.append(vec)
        for i, s in enumerate(syms):
            mapping[s] = vec[i]
    sx_out = [ca.vertcat(*[to_casadi(e, mapping) for e in exprs]) if len(exprs) else
              ca.SX(0, 1) for _, exprs in outputs]
    return ca.Function(name, sx_in, sx_out, [n for n, _ in inputs], [n for n, _ in outputs])


def system_function(sys) -> ca.Function:
    """``f(x, u, p) -> xdot`` of a :class:`~flatctl.system.System` as a CasADi Function."""
    return casadi_function(
        f"{sys.name.replace('-', '_')}_dynamics",
        [("x", sys.states), ("u", sys.inputs), ("p", sys.parameters)],
        [("xdot", list(sys.f))],
    )
