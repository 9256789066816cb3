"""A CasADi SX function as one straight-line static C function, in double or float.

flatctl writes the C of a law itself, from the instruction list of the law's CasADi SX
function (the one sympy -> CasADi bridge of :mod:`flatctl.compile` made it), instead of
through CasADi's code generator: then every helper is ``static`` and prefixed, no macro
can change a type (no ``casadi_real``), float code uses ``float`` literals and the
``f`` functions of libm throughout, and the range rule
(:func:`flatctl.compile.checked_instructions`) becomes explicit checks.

Each instruction becomes one ``const`` local (single assignment, named ``aK`` after the
instruction); inputs and constants are used in place. ``min``/``max`` and comparisons are
conditional expressions (no libm call); a constant integer power up to 8 is a product.
Every value the range rule checks is tested right after it is computed with
``NAME_bad`` -- a test of the exponent bits through ``memcpy``, which ``-ffast-math``
cannot remove -- and the function returns nonzero when one of them or an output is not
finite.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence

import casadi as ca

from ..errors import CodegenError
from ._precision import Precision
from ._range import checked_instructions

__all__ = ["emit_function", "finiteness_helpers"]

_UNARY_LIBM = {
    ca.OP_SQRT: "sqrt", ca.OP_SIN: "sin", ca.OP_COS: "cos", ca.OP_TAN: "tan",
    ca.OP_ASIN: "asin", ca.OP_ACOS: "acos", ca.OP_ATAN: "atan", ca.OP_EXP: "exp",
    ca.OP_LOG: "log", ca.OP_FLOOR: "floor", ca.OP_CEIL: "ceil", ca.OP_FABS: "fabs",
    ca.OP_ERF: "erf", ca.OP_SINH: "sinh", ca.OP_COSH: "cosh", ca.OP_TANH: "tanh",
    ca.OP_ASINH: "asinh", ca.OP_ACOSH: "acosh", ca.OP_ATANH: "atanh", ca.OP_LOG1P: "log1p",
    ca.OP_EXPM1: "expm1",
}
_BINARY_LIBM = {ca.OP_ATAN2: "atan2", ca.OP_POW: "pow", ca.OP_FMOD: "fmod",
                ca.OP_COPYSIGN: "copysign", ca.OP_HYPOT: "hypot",
                ca.OP_REMAINDER: "remainder"}
_INFIX = {ca.OP_ADD: "+", ca.OP_SUB: "-", ca.OP_MUL: "*", ca.OP_DIV: "/"}
_COMPARE = {ca.OP_LT: "<", ca.OP_LE: "<=", ca.OP_EQ: "==", ca.OP_NE: "!="}
_OP_NAMES = {getattr(ca, n): n[3:].lower() for n in dir(ca) if n.startswith("OP_")}


def _power(a: str, n: int, one: str) -> str:
    if n == 0:
        return one
    prod = " * ".join([a] * abs(n))
    return prod if n > 0 else f"{one} / ({prod})"


@functools.cache
def _one_zero(prec: Precision) -> tuple[str, str]:
    """The literals 1 and 0 of ``prec`` (written once, not once per instruction)."""
    return prec.literal(1.0), prec.literal(0.0)


def _rhs(op: int, a: list[str], prec: Precision, power: float | None) -> str:
    """C expression of one instruction on operand expressions ``a`` (atoms)."""
    one, zero = _one_zero(prec)
    if op in _INFIX:
        return f"{a[0]} {_INFIX[op]} {a[1]}"
    if op in _UNARY_LIBM:
        return f"{prec.fn(_UNARY_LIBM[op])}({a[0]})"
    if op in _BINARY_LIBM:
        return f"{prec.fn(_BINARY_LIBM[op])}({a[0]}, {a[1]})"
    if op in _COMPARE:
        return f"({a[0]} {_COMPARE[op]} {a[1]} ? {one} : {zero})"
    simple = {
        ca.OP_NEG: lambda: f"-{a[0]}", ca.OP_SQ: lambda: f"{a[0]} * {a[0]}",
        ca.OP_TWICE: lambda: f"{a[0]} + {a[0]}", ca.OP_INV: lambda: f"{one} / {a[0]}",
        ca.OP_ASSIGN: lambda: a[0],
        ca.OP_NOT: lambda: f"({a[0]} != {zero} ? {zero} : {one})",
        ca.OP_AND: lambda: f"({a[0]} != {zero} && {a[1]} != {zero} ? {one} : {zero})",
        ca.OP_OR: lambda: f"({a[0]} != {zero} || {a[1]} != {zero} ? {one} : {zero})",
        ca.OP_IF_ELSE_ZERO: lambda: f"({a[0]} != {zero} ? {a[1]} : {zero})",
        ca.OP_FMIN: lambda: f"({a[0]} < {a[1]} ? {a[0]} : {a[1]})",
        ca.OP_FMAX: lambda: f"({a[0]} > {a[1]} ? {a[0]} : {a[1]})",
        ca.OP_SIGN: lambda: (f"({a[0]} > {zero} ? {one} : ({a[0]} < {zero} ? "
                             f"{prec.literal(-1.0)} : {a[0]}))"),
    }
    if op in simple:
        return simple[op]()
    if op == ca.OP_CONSTPOW:
        if power is not None and power == int(power) and abs(power) <= 8:
            return _power(a[0], int(power), one)
        return f"{prec.fn('pow')}({a[0]}, {a[1]})"
    raise CodegenError(f"The law uses the CasADi operation {_OP_NAMES.get(op, op)!r}, which "
                       "flatctl's C writer has no C for. Fix: rewrite the law with the "
                       "functions of flatctl.compile.SUPPORTED.")


def _constant(value: float, prec: Precision, name: str) -> str:
    if math.isnan(value):
        return f"{name}_nan()"
    if math.isinf(value):
        raise CodegenError(f"The law contains the constant {value}; generated C cannot hold "
                           "it. Fix: give the law a finite bound instead (e.g. a large "
                           "limit parameter).")
    try:
        return prec.literal(value)
    except CodegenError:
        raise CodegenError(f"The law contains the constant {value!r}, which is not a finite "
                           f"{prec.name}. Fix: precision='double', or rescale the law."
                           ) from None


def emit_function(fn: ca.Function, *, name: str, function: str, signature: str,
                  inputs: Sequence[Callable[[int], str]], arguments: Sequence[str | None],
                  outputs: Sequence[str], prec: Precision,
                  checks: bool = True) -> tuple[str, bool]:
    """``(C text, uses_nan)`` of ``static int FUNCTION(SIGNATURE)`` evaluating ``fn``.

    ``inputs[i](nz)`` is the C expression of entry ``nz`` of input ``i`` (an array
    element, a named constant, a scalar argument); ``arguments[i]`` is the C parameter
    that input ``i`` arrives in (None for the baked-in parameters), marked used with
    ``(void)`` when the law does not read it; ``outputs[i]`` names the array output ``i``
    is written to. The function returns 0, or 1 when a checked intermediate or an output
    is not finite (the outputs are written either way; the caller discards them).
    ``checks=False`` leaves the tests out (it returns 0): for a piece whose caller tests
    what it finally uses itself (the MPC's iterations, whose iterate is tested once at
    the end) -- a quarter of the iteration's instructions.
    ``uses_nan`` tells the caller to define ``NAME_nan()`` (a Piecewise without a
    default branch holds NaN there).
    """
    checked = checked_instructions(fn)
    held: dict[int, str] = {}             # work slot -> C atom holding its value now
    power: dict[int, float] = {}          # work slot -> constant value, if any
    body = ["  int bad = 0;"] if checks else []
    written: list[str] = []
    read: set[int] = set()
    uses_nan = False
    for k in range(fn.n_instructions()):
        op, args = fn.instruction_id(k), fn.instruction_input(k)
        res = fn.instruction_output(k)
        if op == ca.OP_OUTPUT:
            target = f"{outputs[res[0]]}[{res[1]}]"
            body.append(f"  {target} = {held[args[0]]};")
            written.append(target)
            continue
        if op == ca.OP_INPUT:
            held[res[0]] = inputs[args[0]](args[1])
            power.pop(res[0], None)
            read.add(args[0])
            continue
        if op == ca.OP_CONST:
            value = float(fn.instruction_constant(k))
            held[res[0]], power[res[0]] = _constant(value, prec, name), value
            uses_nan |= math.isnan(value)
            continue
        operands = [held[i] for i in args]
        rhs = _rhs(op, operands, prec, power.get(args[1]) if len(args) > 1 else None)
        var = f"a{k}"
        body.append(f"  const {prec.ctype} {var} = {rhs};")
        held[res[0]] = var
        power.pop(res[0], None)
        if checks and k in checked:
            body.append(f"  bad |= {name}_bad({var});")
    if checks:
        body += [f"  bad |= {name}_bad({target});" for target in written]
    unused = [f"  (void){a};" for i, a in enumerate(arguments) if a and i not in read]
    text = (f"static int {function}({signature})\n{{\n" + "\n".join(unused + body)
            + f"\n  return {'bad' if checks else '0'};\n}}\n")
    return text, uses_nan


def finiteness_helpers(name: str, prec: Precision, *, vectors: bool, nan: bool) -> str:
    """``NAME_bad`` (one value), ``NAME_bad_n`` (an array) and ``NAME_nan``: finiteness
    by the exponent bits through memcpy, which -ffast-math / -ffinite-math-only cannot
    fold away (``isfinite`` they may)."""
    t, u = prec.ctype, prec.uint
    text = (f"/* 1 when v is NaN or infinite: all exponent bits set. A bit test, not isfinite(),\n"
            f"   so that -ffast-math / -ffinite-math-only cannot remove it. */\n"
            f"static int {name}_bad({t} v)\n{{\n  {u} bits;\n  memcpy(&bits, &v, sizeof bits);\n"
            f"  return (bits & {prec.exponent_mask}) == {prec.exponent_mask};\n}}\n")
    if vectors:
        text += (f"\nstatic int {name}_bad_n(const {t} *v, int n)\n{{\n  int i, bad = 0;\n"
                 f"  for (i = 0; i < n; ++i) bad |= {name}_bad(v[i]);\n  return bad;\n}}\n")
    if nan:
        text += (f"\n/* A quiet NaN from its bits (a branch the law leaves undefined). */\n"
                 f"static {t} {name}_nan(void)\n{{\n  const {u} bits = {prec.quiet_nan};\n"
                 f"  {t} v;\n  memcpy(&v, &bits, sizeof v);\n  return v;\n}}\n")
    return text
