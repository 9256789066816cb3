"""Parameter values on the command line: ``--param NAME=VALUE`` and a file's ``[parameters]``.

Every command that takes a model takes ``--param`` (repeatable). Values come from the
model file's ``[parameters]`` table, and the command line wins name by name; both are
checked against the model's declared signs and assumptions
(:meth:`flatctl.symbolic.ModelFile.parameter_values`). What a command does with them:

- ``plan``, ``simulate``, ``codegen``: the numbers the plant, the law and the C use; a
  parameter without a value is an error naming it and the two ways to give it;
- ``verify``, ``flatness``: parameters stay symbolic (claims for every value the
  declarations allow) unless ``--param`` fixes some: those are substituted exactly
  (:func:`fixed_model`) and the claims are for those values. ``verify --estimate-region``
  uses every value (file and command line).
"""

from __future__ import annotations

from fractions import Fraction

import sympy as sp

from ..errors import ModelError
from ._common import UsageError, parse_params

__all__ = ["FixedModel", "fixed_model", "fixed_system", "require_params", "resolve_params"]


def resolve_params(system, model, items, *, use_file: bool = True) -> dict[str, Fraction]:
    """Exact values by name: the file's ``[parameters]`` (when ``use_file``) updated by
    ``--param`` items, checked; a built-in model takes none."""
    given = parse_params(items)
    if model is None:
        if given and not system.parameter_names:
            raise UsageError(f"--param {next(iter(given))}=...: the built-in model "
                             f"{system.name!r} has no parameters. Fix: drop --param.")
        return given
    try:
        values = model.parameter_values(given, where="--param")
    except ModelError as exc:
        raise UsageError(str(exc)) from None
    if not use_file:
        values = {n: v for n, v in values.items() if n in given}
    return {n: Fraction(int(v.p), int(v.q)) for n, v in values.items()}


def require_params(system, values, command: str, names=None) -> dict[str, float]:
    """Float values of ``names`` (default every parameter of ``system``), or a UsageError
    naming the missing ones and the two ways to give them."""
    names = system.parameter_names if names is None else names
    missing = [n for n in names if n not in values]
    if missing:
        example = " ".join(f"--param {n}=VALUE" for n in missing[:3])
        raise UsageError(f"{command} needs values of the parameters {missing} of "
                         f"{system.name!r}. Fix: give {example} (repeatable), or a "
                         "[parameters] table in the model file (name = number).")
    return {n: float(values[n]) for n in names}


def fixed_system(system, values):
    """``system`` with the parameters in ``values`` replaced by their exact numbers (the
    others stay symbolic), and the substitution used (old symbol -> number)."""
    if not values:
        return system, {}
    from ..symbolic import System
    sub = {p: sp.Rational(v.numerator, v.denominator) for p in system.parameters
           for n, v in values.items() if p.name == n}
    kept = [p for p in system.parameters if p not in sub]
    symbols = (*system.states, *kept)
    positive = [s.name for s in symbols if s.is_positive]
    nonnegative = [s.name for s in symbols if s.is_nonnegative and not s.is_positive]
    names = {s.name for s in (*system.states, *system.inputs, *kept)}
    units = {k: u for k, u in dict(system.units).items() if k in names}
    fixed = System.create(system.name, system.state_names, system.input_names,
                          [e.xreplace(sub) for e in system.f], [p.name for p in kept],
                          positive, nonnegative, units=units, kind=system.kind,
                          dt=system.dt)
    return fixed, sub


class FixedModel:
    """A model file's pieces with some parameters fixed (what ``verify`` checks)."""

    def __init__(self, model, values):
        self.system, sub = fixed_system(model.system, values)
        by_name = {s.name: s for s in (*self.system.states, *self.system.inputs,
                                       *self.system.parameters)}
        rename = {s: by_name[s.name] for s in (*model.system.states, *model.system.inputs,
                                                *model.system.parameters)
                  if s.name in by_name}

        def put(e):
            return e.xreplace(sub).xreplace(rename)

        self.V = None if model.V is None else put(model.V)
        self.law = None if model.law is None else {u.name: put(e) for u, e in
                                                   model.law.items()}
        self.equilibrium = None if model.equilibrium is None else {
            s.name: put(v) for s, v in model.equilibrium.items()}
        self.domain = self._relations(model.domain, put, "domain")
        self.assumptions = self._relations(model.assumptions, put, "assumptions")
        self.region = model.region

    @staticmethod
    def _relations(relations, put, key: str) -> tuple:
        out = []
        for i, rel in enumerate(relations):
            fixed = put(rel)
            if fixed is sp.false:
                raise UsageError(f"--param: with these values {key}[{i}] = {rel} is false. "
                                 "Fix: give values that satisfy it.")
            if fixed is not sp.true:
                out.append(fixed)
        return tuple(out)


def fixed_model(model, values) -> FixedModel:
    """:class:`FixedModel` of ``model`` with ``values`` substituted exactly."""
    return FixedModel(model, values)
