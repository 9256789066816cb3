"""The verifier's keys of a model file: ``assumptions``, ``domain``,
``[lyapunov].equilibrium`` and ``[lyapunov].region``, and exact numbers.

Owns the reading of relations (``<``, ``<=``, ``>``, ``>=``) in the parameters
(``assumptions``) or in the states and parameters (``domain``, each involving a state),
refused when false for every value the declarations allow; of the equilibrium (a number
or an expression in parameters per state; unlisted states are 0); of the region to
certify (``"V <= c"`` with c > 0, ``{ball = r}`` with r > 0, or ``{box = {x = [lo, hi],
...}}`` with lo < hi); and of numbers, exactly: a float by its decimal text (0.1 ->
1/10), both in a file and when given to :class:`~flatctl.symbolic.ModelFile` directly.
Also :func:`_decided`, sympy's decision of a relation from the symbols' signs, which the
checks of a :class:`~flatctl.symbolic.ModelFile` reuse.
"""

from __future__ import annotations

import difflib
import math
from decimal import Decimal
from fractions import Fraction

import sympy as sp

from ..errors import ModelError
from ._expression import _parse, _parse_relation
from ._expression_tokens import _SYMPY_FAILURES, _show, _Token
from ._modelsymbolic import _check_keys
from ._system import System

_REGIONS = ("ball", "box")


def _rational(value: object, where: str, what: str) -> sp.Rational:
    """A number of a model file, exactly: a float by its decimal text (0.1 -> 1/10).

    TOML floats arrive as :class:`~decimal.Decimal` (their literal text); Python floats
    are read by ``repr``; strings by the expression parser (no names), e.g. ``"1/3"``.
    """
    if isinstance(value, sp.Rational):
        return value
    if isinstance(value, Fraction):
        return sp.Rational(value.numerator, value.denominator)
    if isinstance(value, bool) or not isinstance(value, (int, float, Decimal, str)):
        raise ModelError(f"{where}: {what} must be a number such as 1 or 0.5; got "
                         f"{type(value).__name__} {_show(value)}. Fix: write a number.")
    if (isinstance(value, Decimal) and not value.is_finite()) or (
            isinstance(value, float) and not math.isfinite(value)):
        raise ModelError(f"{where}: {what} must be finite; got {value}. Fix: write a "
                         "finite number.")
    text = value if isinstance(value, str) else repr(value) if isinstance(value, float) \
        else str(value)
    number = _parse(text, {}, where)
    if not number.is_Rational:
        raise ModelError(f"{where}: {what} must be a rational number; got {number} from "
                         f"{text!r}. Fix: write a decimal or a fraction, e.g. 0.5 or \"1/3\".")
    return number


def _decided(relation: sp.Relational) -> bool | None:
    """True or False when sympy decides the relation from the symbols' signs, else None."""
    try:
        value = type(relation)(relation.lhs, relation.rhs)  # evaluated this time
    except _SYMPY_FAILURES:  # a comparison sympy cannot make: undecided
        return None
    return True if value is sp.true else False if value is sp.false else None


def _whole(text: str) -> _Token:
    """The whole (stripped) text as one token, for errors about a relation as a whole."""
    return _Token("arg", text.strip(), len(text) - len(text.lstrip()))


def _relations(system: System, value: object, key: str, source: str) -> tuple:
    """Top-level ``assumptions`` (parameters only) or ``domain`` (states and parameters)."""
    if value is None:
        return ()
    where = f"{source}: {key}"
    example = '["rho < 1", "a*b > 1"]' if key == "assumptions" else '["x > -1"]'
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ModelError(f"{where} must be a list of relations such as {example}; got "
                         f"{type(value).__name__} {_show(value)}. Fix: write each relation as "
                         "a quoted string in a list.")
    params = {p.name: p for p in system.parameters}
    refused: dict[str, str | tuple[str, str]] = {
        u: (f"{u!r} is an input; {key} may not use inputs", "inputs follow from the law; "
            f"{'constrain parameters' if key == 'assumptions' else 'constrain the states'}")
        for u in system.input_names}
    if key == "assumptions":
        symbols = params
        refused.update({x: (f"{x!r} is a state; assumptions constrain parameters only",
                            f"put a condition on the states in the top-level key 'domain', "
                            f"e.g. domain = [\"{x} > -1\"]") for x in system.state_names})
    else:
        symbols = {**{s.name: s for s in system.states}, **params}
    out = []
    for i, text in enumerate(value):
        parts = _parse_relation(text, symbols, f"{where}[{i}]", refused, system.parameter_names)
        if key == "domain" and not parts.relation.free_symbols & set(system.states):
            raise parts.parser.error(_whole(text), "a domain relation must involve a state",
                                     "put a condition on parameters alone in the top-level "
                                     "key 'assumptions'")
        if _decided(parts.relation) is False:
            raise parts.parser.error(_whole(text), "this relation is false for every value "
                                     "the declarations allow", "correct it, or the signs "
                                     "declared in 'positive' and 'nonnegative'")
        out.append(parts.relation)
    return tuple(out)


def _not_a_state(system: System, name: str, where: str, fix: str) -> ModelError:
    role = ("is an input, not a state" if name in system.input_names else
            "is a parameter, not a state" if name in system.parameter_names else
            "is not a declared state")
    near = difflib.get_close_matches(name, system.state_names, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    return ModelError(f"{where}: the key {name!r} {role}{hint}; states: "
                      f"{list(system.state_names)}. Fix: {fix}.")


def _equilibrium(system: System, value: object, source: str) -> dict | None:
    """``[lyapunov].equilibrium = {x = 1, y = "sqrt(k)"}``; unlisted states are 0."""
    if value is None:
        return None
    where = f"{source}: [lyapunov].equilibrium"
    first = system.state_names[0]
    if not isinstance(value, dict):
        raise ModelError(f"{where} must be a table of state = value such as {{{first} = 1}}; "
                         f"got {type(value).__name__} {_show(value)}. Fix: write equilibrium "
                         f"= {{{first} = 0}} (unlisted states are 0).")
    states = set(system.state_names)
    for name in value:
        if name not in states:
            raise _not_a_state(system, name, where, "give values of states only (unlisted "
                               "states are 0)")
    params = {p.name: p for p in system.parameters}
    refused: dict[str, str | tuple[str, str]] = {
        n: (f"{n!r} is {role}; an equilibrium value is a number or an expression in "
            "parameters", "give the value itself, e.g. 1 or \"sqrt(k)\" with k a parameter")
        for role, names in (("a state", system.state_names), ("an input", system.input_names))
        for n in names}
    out: dict[sp.Symbol, sp.Expr] = {}
    for s in system.states:
        v, w = value.get(s.name, 0), f"{where}.{s.name}"
        out[s] = (_parse(v, params, w, refused, system.parameter_names) if isinstance(v, str)
                  else _rational(v, w, "an equilibrium value"))
    return out


def _region(system: System, value: object, source: str) -> tuple | None:
    """``[lyapunov].region``: "V <= c", {ball = r} or {box = {x = [lo, hi], ...}}."""
    if value is None:
        return None
    where = f"{source}: [lyapunov].region"
    if isinstance(value, str):
        V = sp.Symbol("V", real=True)
        symbols = {**{s.name: s for s in (*system.states, *system.parameters)}, "V": V}
        refused = {u: (f"{u!r} is an input", "a sublevel region is V <= c with c a positive "
                       "number, e.g. region = \"V <= 2\"") for u in system.input_names}
        parts = _parse_relation(value, symbols, where, refused, system.parameter_names)
        rel, error = parts.relation, parts.parser.error
        if rel.lhs != V:
            raise error(parts.left, "a sublevel region is written V <= c, with the candidate "
                        "V alone on the left", "write e.g. region = \"V <= 2\"")
        if parts.op.text != "<=":
            raise error(parts.op, "a sublevel region is the closed set V <= c", "write "
                        "region = \"V <= 2\"; other regions are {ball = r} or {box = {...}}")
        if not (rel.rhs.is_Rational and rel.rhs > 0):
            raise error(parts.right, "the level c of V <= c must be a positive number",
                        "write a positive decimal or fraction, e.g. V <= 2 or V <= 1/2")
        return ("sublevel", rel.rhs)
    if not isinstance(value, dict) or len(value) != 1:
        raise ModelError(f"{where} must be \"V <= c\", {{ball = r}} or {{box = {{x = [lo, hi]}}}}"
                         f"; got {type(value).__name__} {_show(value)}. Fix: write one of "
                         "these forms.")
    _check_keys(value, _REGIONS, where)
    (kind, spec), = value.items()
    if kind == "ball":
        radius = _rational(spec, f"{where}.ball", "the radius")
        if radius <= 0:
            raise ModelError(f"{where}.ball: the radius must be > 0; got {spec}. Fix: write a "
                             "positive radius, e.g. {ball = 0.5}.")
        return ("ball", radius)
    if not isinstance(spec, dict) or not spec:
        raise ModelError(f"{where}.box must be a non-empty table of state = [lo, hi] such as "
                         f"{{{system.state_names[0]} = [-1, 1]}}; got {_show(spec)}. Fix: "
                         "bound at least one state (states not listed are unbounded).")
    box, states = {}, set(system.state_names)
    for name, bounds in spec.items():
        w = f"{where}.box.{name}"
        if name not in states:
            raise _not_a_state(system, name, f"{where}.box", "bound states only")
        if not isinstance(bounds, list) or len(bounds) != 2:
            raise ModelError(f"{w} must be an interval [lo, hi] of two numbers; got "
                             f"{_show(bounds)}. Fix: write e.g. {name} = [-1, 1].")
        lo, hi = (_rational(b, w, "a bound") for b in bounds)
        if not lo < hi:
            raise ModelError(f"{w}: the interval [{bounds[0]}, {bounds[1]}] needs lo < hi; got "
                             f"lo = {lo} >= hi = {hi}. Fix: write [lo, hi] with lo < hi.")
        box[system[name]] = (lo, hi)
    return ("box", {s: box[s] for s in system.states if s in box})


def _exact(value: object, system: System | None, where: str, what: str) -> sp.Expr:
    """A value given to :class:`ModelFile` directly: a Python number exactly (a float by its
    decimal text), or (with a ``system``) a sympy expression in its parameters. Text is
    never parsed here."""
    if isinstance(value, str):
        kinds = "a number" if system is None else "a number or a sympy expression"
        raise ModelError(f"{where}: {what} is the string {_show(value)}; text is parsed only "
                         f"in model files. Fix: give {kinds}.")
    if isinstance(value, (int, float, Fraction, Decimal, sp.Rational)) and \
            not isinstance(value, bool):
        return _rational(value, where, what)
    if system is None:
        raise ModelError(f"{where}: {what} must be a number; got {type(value).__name__} "
                         f"{_show(value)}. Fix: give an int, float or Fraction.")
    try:
        expr = system.expr(value, what, allow_inputs=False)
    except ModelError as exc:
        raise ModelError(f"{where}: {exc}") from exc
    states = sorted(s.name for s in expr.free_symbols & set(system.states))
    if states:
        raise ModelError(f"{where}: {what} {expr} uses the state(s) {states}. Fix: use "
                         "numbers and parameters only.")
    return expr
