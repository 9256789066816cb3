"""The range rule on CasADi SX functions: which intermediates must be finite.

Most operations carry a non-finite value through to the result (``inf - inf`` is NaN), so
a final check of a function's outputs catches it. A few *absorb* it and return a finite,
wrong number (``fmin(NaN, 1) = 1``, ``atan2(inf, inf) = pi/4``, ``1/inf = 0``, a
comparison with NaN is false). :func:`checked_instructions` lists the instructions of an
SX function whose results feed such an operation: the emitter
(:func:`flatctl._c.emit_function`) tests them, and the compiled path's finiteness flag
too. The same rule on sympy expressions (:func:`flatctl.compile.range_operands`) is a
second, independent reader of it.
"""

from __future__ import annotations

import casadi as ca

__all__ = ["ABSORBING", "checked_instructions"]

#: CasADi operation -> positions of the operands whose non-finite value it could absorb.
ABSORBING: dict[int, tuple[int, ...]] = {
    ca.OP_FMIN: (0, 1), ca.OP_FMAX: (0, 1), ca.OP_LT: (0, 1), ca.OP_LE: (0, 1),
    ca.OP_EQ: (0, 1), ca.OP_NE: (0, 1), ca.OP_NOT: (0,), ca.OP_AND: (0, 1),
    ca.OP_OR: (0, 1), ca.OP_IF_ELSE_ZERO: (0,), ca.OP_SIGN: (0,), ca.OP_COPYSIGN: (1,),
    ca.OP_ATAN2: (0, 1), ca.OP_ATAN: (0,), ca.OP_TANH: (0,), ca.OP_ERF: (0,),
    ca.OP_EXP: (0,), ca.OP_EXPM1: (0,), ca.OP_INV: (0,), ca.OP_DIV: (1,),
    ca.OP_POW: (0, 1), ca.OP_CONSTPOW: (0,), ca.OP_FMOD: (1,), ca.OP_REMAINDER: (1,),
}
#: Operations whose result is 0 or 1 whatever their operands: never worth a check.
_BOOLEAN = frozenset({ca.OP_LT, ca.OP_LE, ca.OP_EQ, ca.OP_NE, ca.OP_NOT, ca.OP_AND,
                      ca.OP_OR})
_FREE = frozenset({ca.OP_INPUT, ca.OP_CONST})


def checked_instructions(fn: ca.Function) -> frozenset[int]:
    """Indices of the instructions of the SX function ``fn`` whose result must be finite.

    A result is checked when an absorbing operation (:data:`ABSORBING`) uses it, unless
    it is an input (checked by the caller), a constant, or a comparison (0 or 1).
    ``CONSTPOW`` absorbs only for an exponent <= 0 (``inf**2`` stays infinite).
    """
    writer: dict[int, int] = {}          # work slot -> instruction that last wrote it
    value: dict[int, float] = {}          # work slot -> constant held, if any
    marked: set[int] = set()
    for k in range(fn.n_instructions()):
        op, args = fn.instruction_id(k), fn.instruction_input(k)
        if op in ABSORBING and not (op == ca.OP_CONSTPOW and value.get(args[1], -1.0) > 0):
            for pos in ABSORBING[op]:
                src = writer.get(args[pos])
                if src is not None and fn.instruction_id(src) not in _FREE | _BOOLEAN:
                    marked.add(src)
        if op == ca.OP_OUTPUT:
            continue
        out = fn.instruction_output(k)[0]
        writer[out] = k
        if op == ca.OP_CONST:
            value[out] = float(fn.instruction_constant(k))
        else:
            value.pop(out, None)
    return frozenset(marked)
