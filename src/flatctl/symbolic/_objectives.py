"""Costs and constraints of an optimal control problem, as users write them (the
expressions and weights; the planner, :mod:`flatctl.planning`, poses them).

A problem's cost is a running cost L(x, u, t) integrated over [0, tf] and a terminal cost
phi(x(tf), tf), both expressions in the model's names (states, inputs, parameters, and
``t`` / ``tf``): text is read by the safe parser (:func:`flatctl.symbolic.parse_expression`,
nothing is evaluated), sympy expressions are checked to use known names only. The
quadratic shorthand builds them from weights and references:

    L   = (x - x_ref)' Q (x - x_ref) + (u - u_ref)' R (u - u_ref)
    phi = (x(tf) - x_f)' P_f (x(tf) - x_f)     (x_f = the goal xf; a free goal state: 0)

with Q, R, P_f symmetric positive semidefinite (checked). A cost that is given replaces
the default integral of u' R u; the time weight (free tf) is added as before.

Constraints are named relations ``g <= h``, ``g >= h`` or ``g == h`` between
expressions: ``path`` ones hold along the trajectory (at every node and interval
midpoint), ``terminal`` ones at tf (in x(tf) and tf). A disc obstacle is one path
constraint. Their names appear in the messages of an infeasible problem.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from functools import lru_cache

import numpy as np
import sympy as sp

from ..errors import InputError, ModelError
from ._expression import parse_expression, parse_relation
from ._system import System
from ._values import as_sympy

__all__ = ["FINAL_TIME", "TIME", "Constraint", "build_cost", "check_reference",
           "check_weight", "endpoint_violation", "named_constraints", "quadratic_cost",
           "terminal_weight"]

#: The symbols of time in a running cost (``t``) and of the final time (``tf``).
TIME = sp.Symbol("t", real=True)
FINAL_TIME = sp.Symbol("tf", positive=True)
_KINDS = {"<=": "le", ">=": "ge", "==": "eq"}


@dataclass(frozen=True)
class Constraint:
    """``expr <= 0`` (kind ``le``) or ``expr == 0`` (``eq``) along the path or at tf."""

    name: str
    expr: sp.Expr
    kind: str           # "le" or "eq"
    where: str          # "path" or "terminal"
    text: str = ""

    def to_json(self) -> dict:
        return {"name": self.name, "relation": self.text or f"{self.expr} "
                f"{'<=' if self.kind == 'le' else '=='} 0", "where": self.where}


def _names(sys: System, *, inputs: bool, time: sp.Symbol) -> dict[str, sp.Symbol]:
    """The names a cost or constraint may use; ``t`` (``tf``) unless the model has a name
    of its own spelled so (the model's name wins)."""
    out = {s.name: s for s in (*sys.states, *sys.parameters)}
    if inputs:
        out.update({u.name: u for u in sys.inputs})
    if time.name not in {*out, *sys.input_names}:
        out[time.name] = time
    return out


def _expression(value, sys: System, where: str, *, inputs: bool, time: sp.Symbol) -> sp.Expr:
    """A cost or constraint side: text by the safe parser, or a sympy expression whose
    symbols are the model's own (matched by name) -- never sympify on text."""
    names = _names(sys, inputs=inputs, time=time)
    if isinstance(value, str):
        return parse_expression(value, names, where=where, parameters=sys.parameter_names)
    try:
        expr = as_sympy(value)
    except ModelError as exc:
        raise ModelError(f"{where}: {exc}") from None
    if not isinstance(expr, sp.Expr):
        raise ModelError(f"{where} must be an expression; got {type(value).__name__} "
                         f"{value!r:.60}. Fix: e.g. 'x**2 + u**2'.")
    swap = {}
    for s in expr.free_symbols:
        if s.name not in names:
            allowed = sorted(names)
            raise ModelError(f"{where} uses {s.name!r}, which is not a name it may use; "
                             f"allowed: {allowed}. Fix: write it in those names.")
        swap[s] = names[s.name]
    return expr.xreplace(swap)


def _finite_expr(expr: sp.Expr, where: str) -> sp.Expr:
    if expr.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
        raise ModelError(f"{where} is not finite ({expr}). Fix: a finite expression.")
    return expr


def build_cost(sys: System, cost, terminal_cost) -> tuple[sp.Expr | None, sp.Expr | None]:
    """The running cost L(x, u, t) and the terminal cost phi(x, tf), checked (None: not
    given)."""
    L = None if cost is None else _finite_expr(
        _expression(cost, sys, "cost", inputs=True, time=TIME), "cost")
    phi = None if terminal_cost is None else _finite_expr(
        _expression(terminal_cost, sys, "terminal_cost", inputs=False, time=FINAL_TIME),
        "terminal_cost")
    if phi is not None and phi.free_symbols & set(sys.inputs):
        raise ModelError("terminal_cost may use the final state, the parameters and tf, not "
                         "the inputs. Fix: move input terms into the running cost.")
    return L, phi


def check_weight(value, n: int, what: str) -> np.ndarray:
    """A cost weight as a symmetric positive semidefinite n x n matrix (a scalar or n
    diagonal entries are accepted), or an InputError naming the value and the fix."""
    arr = np.array(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.ndim == 1 and arr.size == n:
        arr = np.diag(arr)
    if arr.shape != (n, n) or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must be a finite {n}x{n} matrix (or {n} diagonal entries); "
                         f"got shape {np.shape(value)}. Fix: e.g. {what}=[1]*{n}.")
    if not np.allclose(arr, arr.T) or np.linalg.eigvalsh(0.5 * (arr + arr.T)).min() < -1e-12:
        raise InputError(f"{what} must be symmetric positive semidefinite (a convex quadratic "
                         f"cost); got {arr.tolist()}. Fix: (M + M') / 2 with eigenvalues "
                         ">= 0.")
    return 0.5 * (arr + arr.T)


def check_reference(value, names: tuple[str, ...], what: str) -> np.ndarray:
    """A reference (x_ref, u_ref) as an array in the order of ``names``: a sequence, or a
    mapping by name (the names left out are 0)."""
    if value is None:
        return np.zeros(len(names))
    if isinstance(value, Mapping):
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise ModelError(f"{what} names {unknown}, not among {list(names)}. Fix: use "
                             "those names.")
        return np.array([float(value.get(n, 0.0)) for n in names])
    arr = np.array(value, dtype=float).ravel()
    if arr.size != len(names) or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} must give {len(names)} finite values {list(names)} (or a "
                         f"mapping by name); got {value!r:.60}.")
    return arr


@lru_cache(maxsize=1024)
def _rational(value: float) -> sp.Rational:
    """``nsimplify(value, rational=True)`` (0.1 -> 1/10), once per value: it costs about
    1 ms a number, and weights repeat (0, 0.1, 1, 10)."""
    return sp.Integer(0) if value == 0 else sp.nsimplify(value, rational=True)


def _quadratic(vec, W: np.ndarray, ref: np.ndarray) -> sp.Expr:
    e = [v - _rational(float(r)) for v, r in zip(vec, ref)]
    out = sp.Integer(0)
    for i in range(W.shape[0]):
        for j in range(W.shape[1]):
            if W[i, j] != 0:
                out += _rational(float(W[i, j])) * e[i] * e[j]
    return sp.expand(out)


def terminal_weight(sys: System, P_f) -> np.ndarray | None:
    """P_f checked (symmetric positive semidefinite, nx x nx), or None."""
    return None if P_f is None else check_weight(P_f, sys.nstates, "P_f")


def quadratic_cost(sys: System, *, Q=None, R=None, x_ref=None, u_ref=None) -> sp.Expr | None:
    """The running cost L of the quadratic shorthand (see the module), None when no weight
    is given. (P_f weighs the miss of the goal xf, an NLP parameter: the planner adds it.)"""
    n, m = sys.nstates, sys.ninputs
    L = None
    if Q is not None or R is not None:
        L = sp.Integer(0)
        if Q is not None:
            L += _quadratic(sys.states, check_weight(Q, n, "Q"),
                            check_reference(x_ref, sys.state_names, "x_ref"))
        if R is not None:
            L += _quadratic(sys.inputs, check_weight(R, m, "R"),
                            check_reference(u_ref, sys.input_names, "u_ref"))
    return L


def _relation(text_or_rel, sys: System, where: str, *, inputs: bool, time: sp.Symbol):
    """(expr, kind) with the relation equivalent to expr <= 0 or expr == 0."""
    names = _names(sys, inputs=inputs, time=time)
    if isinstance(text_or_rel, str):
        text = text_or_rel
        if text.count("==") == 1:
            left, right = text.split("==")
            lhs = parse_expression(left, names, where=where, parameters=sys.parameter_names)
            rhs = parse_expression(right, names, where=where, parameters=sys.parameter_names)
            return sp.expand(lhs - rhs), "eq"
        rel = parse_relation(text, names, where=where, parameters=sys.parameter_names)
    else:
        rel = text_or_rel
        if isinstance(rel, sp.Equality):
            return sp.expand(_expression(rel.lhs - rel.rhs, sys, where, inputs=inputs,
                                         time=time)), "eq"
        if not isinstance(rel, sp.core.relational.Relational):
            raise ModelError(f"{where} must be a relation 'a <= b', 'a >= b' or 'a == b'; got "
                             f"{type(rel).__name__} {rel!r:.60}.")
        rel = rel.func(_expression(rel.lhs, sys, where, inputs=inputs, time=time),
                       _expression(rel.rhs, sys, where, inputs=inputs, time=time))
    if isinstance(rel, (sp.StrictLessThan, sp.LessThan)):
        return sp.expand(rel.lhs - rel.rhs), "le"
    if isinstance(rel, (sp.StrictGreaterThan, sp.GreaterThan)):
        return sp.expand(rel.rhs - rel.lhs), "le"
    raise ModelError(f"{where}: expected <=, >= or == between two expressions; got {rel}.")


def named_constraints(sys: System, constraints, where: str) -> tuple[Constraint, ...]:
    """``{name: relation}`` (text or sympy) as checked :class:`Constraint` items; ``where``
    is ``"path"`` (states, inputs, parameters, t) or ``"terminal"`` (states, parameters,
    tf)."""
    if constraints is None:
        return ()
    if not isinstance(constraints, Mapping):
        raise ModelError(f"{where} constraints must be a mapping name -> relation; got "
                         f"{type(constraints).__name__}. Fix: e.g. {{'corridor': 'y <= 1'}}.")
    out = []
    for name, rel in constraints.items():
        if not isinstance(name, str) or not name.replace("_", "").isalnum():
            raise ModelError(f"a constraint's name must be a word (letters, digits, _); got "
                             f"{name!r}. Fix: e.g. 'corridor'.")
        label = f"{where} constraint {name!r}"
        expr, kind = _relation(rel, sys, label, inputs=where == "path",
                               time=TIME if where == "path" else FINAL_TIME)
        moving = {*sys.states, *sys.inputs} | ({FINAL_TIME} if where == "terminal" else set())
        if not expr.free_symbols & moving:
            raise ModelError(f"{label} does not involve the trajectory (it is "
                             f"{expr} {'<=' if kind == 'le' else '=='} 0). Fix: relate states "
                             "or inputs (a terminal constraint may bound tf).")
        out.append(Constraint(name, _finite_expr(expr, label), kind, where,
                              rel if isinstance(rel, str) else str(rel)))
    return tuple(out)


def endpoint_violation(sys: System, c: Constraint, point: Mapping[str, float],
                       params: Mapping[str, float], tol: float = 1e-9) -> float | None:
    """How much a constraint in the states alone (and parameters) is violated at a fixed
    boundary point (``{state: value}``); None when it involves an input, the time, or a
    state the point leaves free. (The NLP rows there are constants: opened, checked
    here.)"""
    syms = c.expr.free_symbols
    if syms & {*sys.inputs, TIME, FINAL_TIME}:
        return None
    values = {}
    for s in syms:
        if s.name in point:
            values[s] = point[s.name]
        elif s.name in params:
            values[s] = params[s.name]
        else:
            return None
    g = float(c.expr.xreplace({k: sp.Float(v, 17) for k, v in values.items()}).evalf(17))
    bad = g if c.kind == "le" else abs(g)
    return bad if bad > tol * max(1.0, *(abs(v) for v in values.values())) else None
