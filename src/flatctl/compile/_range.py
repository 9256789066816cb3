"""Range checks: the intermediates of a law that must be finite for its command to mean anything.

Most operations carry a non-finite value through to the result (``inf - inf`` is NaN,
``sin(inf)`` is NaN), so a final check of the command catches it. A few *absorb* it
and return a finite, wrong number: ``fmin(NaN, 1) = 1`` and ``fmax(inf, -1) = inf``
clipped to a limit (saturation), a comparison with NaN is false (a switch takes a
branch), ``atan2(inf, inf) = pi/4``, ``1/inf = 0``, ``exp(-inf) = 0``, ``atan``,
``tanh``, ``erf``, ``sign``, ``pow``, ``fmod`` and ``copysign``. The **range rule** of
flatctl: a law's value is undefined (an error, never a command) when an operand of such
an operation is not finite. Generated C (``NAME_ERR_RANGE``), the compiled Python path
(:class:`~flatctl.compile.CompiledLaw` raises ``InputError``) and the numpy reference
(:func:`flatctl.compile.reference_function`, NaN rows) all apply it, so an overflow such
as ``x = 1e308`` is refused alike instead of being clipped to full saturation.

Two readers of the same rule, independent of each other:

- :func:`checked_instructions` on a CasADi SX function (what the C writer and the
  finiteness flag of the compiled path check), and
- :func:`range_operands` on the sympy expressions (what the numpy reference checks).

Operands in a branch a switch does not take count too: CasADi's SX evaluates both sides
of ``if_else``, and so do C and numpy.
"""

from __future__ import annotations

import sympy as sp

from ..symbolic import as_sympy, wrap_angle

__all__ = ["commanded_memory", "range_operands"]


def _absorbing_args(e) -> tuple:
    """The arguments of the sympy node ``e`` that the range rule checks (maybe none)."""
    if isinstance(e, (sp.Min, sp.Max, sp.atan2, sp.sign, sp.atan, sp.tanh, sp.erf, sp.exp,
                      sp.sinc, wrap_angle, sp.Heaviside)):
        return e.args[:1] if isinstance(e, sp.Heaviside) else e.args
    if isinstance(e, sp.core.relational.Relational):
        return e.args
    if isinstance(e, sp.Mod):
        return e.args[1:]
    if isinstance(e, sp.Pow):
        base, ex = e.args
        if ex.is_Integer:
            return (base,) if ex <= 0 else ()
        return (base,) if ex.is_Number else (base, ex)
    return ()


def range_operands(exprs) -> list[sp.Expr]:
    """The distinct sub-expressions of ``exprs`` that must be finite (the range rule at
    the sympy level: arguments of Min/Max, relations, atan2, atan, tanh, erf, exp, sign,
    sinc, wrap_angle, Heaviside, the divisor of Mod, the base of x**-n and of x**y).

    Numbers and bare symbols are left out (the caller checks its inputs).

    Examples
    --------
    >>> x, y = sp.symbols("x y", real=True)
    >>> range_operands([sp.Min(x * y, 1) + sp.sin(x)])
    [x*y]
    """
    seen, stack = set(), [as_sympy(e) for e in exprs]
    found: dict[sp.Expr, None] = {}
    while stack:
        e = stack.pop()
        if e in seen or not isinstance(e, sp.Basic):
            continue
        seen.add(e)
        for a in _absorbing_args(e):
            if isinstance(a, sp.Expr) and not (a.is_Number or a.is_Symbol):
                found.setdefault(a, None)
        stack.extend(e.args)
    return sorted(found, key=sp.default_sort_key)


def commanded_memory(law) -> tuple[tuple[int, int], ...]:
    """``(memory index, output index)`` pairs where the law commands its own next memory
    (the kinematic tracker commands v = v_next): after an error these entries are set to
    the command sent, 0.

    Examples
    --------
    >>> from flatctl.laws import FeedbackLaw
    >>> v, a, dt = sp.symbols("v a dt", real=True)
    >>> law = FeedbackLaw("k", (a,), (), (), ("v",), (v + a * dt,), memory=(v,),
    ...                   memory_next=(v + a * dt,), step=dt)
    >>> commanded_memory(law)
    ((0, 0),)
    """
    return tuple((i, law.exprs.index(e)) for i, e in enumerate(law.memory_next)
                 if e in law.exprs)
