"""The verification problem, checked and in canonical form: what every claim is about.

:func:`prepare` validates the system, V, the law, the assumptions (kinds by name, and
relations), the equilibrium, the region and the state domains; derives the closed loop
and V-dot = grad(V) . f(x, law(x)); and builds the exact
:class:`~flatctl.verify._facts.Domain` of the claims.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
import dataclasses
from dataclasses import dataclass
from typing import Any

import sympy as sp

from ..errors import ModelError
from ..symbolic import FeedbackLaw, System, guard_removable
from ._budget import Budget
from ._facts import Domain
from ._regions import Region, build_domain

__all__ = ["Problem", "prepare"]

_KINDS = ("positive", "nonnegative", "real")


@dataclass(frozen=True)
class Problem:
    """System, candidate, law, equilibrium, region and domain of one verification."""

    system: System
    V: sp.Expr
    law: dict
    eq: dict
    field_raw: tuple[sp.Expr, ...]      # f(x, law(x)) as derived
    field: tuple[sp.Expr, ...]          # simplified, removable singularities guarded
    vdot_raw: sp.Expr
    vdot: sp.Expr
    identically_zero: bool
    region: Region
    domain: Domain
    relations: tuple[sp.Basic, ...]
    notes: tuple[str, ...] = ()
    enclosure: Any = None   # EnclosureCertificate: box around the sublevel component
    #: methods whose back end failed (see :func:`flatctl.verify._budget.attempt`)
    failures: list = dataclasses.field(default_factory=list, compare=False, repr=False)

    @property
    def states(self) -> tuple[sp.Symbol, ...]:
        return self.system.states

    @property
    def parameters(self) -> tuple[sp.Symbol, ...]:
        return self.system.parameters


def _split_assumptions(assumptions) -> tuple[dict, list]:
    if assumptions is None:
        return {}, []
    if isinstance(assumptions, Mapping):
        return dict(assumptions), []
    if isinstance(assumptions, (str, bytes)) or not isinstance(assumptions, Sequence):
        raise ModelError("assumptions must be a mapping name -> 'positive' | 'nonnegative' | "
                         f"'real', or a sequence of relations; got {type(assumptions).__name__}.")
    kinds: dict = {}
    relations: list = []
    for a in assumptions:
        if isinstance(a, Mapping):
            kinds.update(a)
        elif isinstance(a, sp.core.relational.Relational):
            relations.append(a)
        elif a is sp.true or a is True:
            continue  # already implied by the declared signs (e.g. c > 0 for c positive)
        elif a is sp.false or a is False:
            raise ModelError("an assumption contradicts the declared signs (it evaluated to "
                             "False). Fix: correct the relation or the declared sign.")
        else:
            raise ModelError(f"an assumption must be a sympy relation (e.g. rho < 1); got "
                             f"{a!r}. Fix: build it from the system's symbols, or use a "
                             "model file's assumptions = [...].")
    return kinds, relations


def _with_kinds(sys: System, kinds: Mapping) -> System:
    """Re-declare parameters/states with the given sign assumptions."""
    if not kinds:
        return sys
    for name, kind in kinds.items():
        sys[name]  # raises ModelError for unknown names
        if kind not in _KINDS:
            raise ModelError(f"Assumption for {name!r} must be 'positive', 'nonnegative' or "
                             f"'real'; got {kind!r}.")

    def kind_of(s):
        if s.name in kinds:
            return kinds[s.name]
        return "positive" if s.is_positive else "nonnegative" if s.is_nonnegative else "real"

    syms = (*sys.states, *sys.parameters)
    new = {s.name: sp.Symbol(s.name, real=True, **({} if kind_of(s) == "real" else
                                                    {kind_of(s): True})) for s in syms}
    swap = {s: new[s.name] for s in syms}
    return System(sys.name, tuple(swap[s] for s in sys.states), sys.inputs,
                  tuple(swap[s] for s in sys.parameters), sys.f.xreplace(swap), sys.notes,
                  kind=sys.kind, dt=sys.dt)


def _equilibrium(sys: System, equilibrium) -> dict:
    eq = {s: sp.Integer(0) for s in sys.states}
    if equilibrium is None:
        return eq
    if not isinstance(equilibrium, Mapping):
        raise ModelError(f"equilibrium must be a mapping state -> value; got "
                         f"{type(equilibrium).__name__}. Fix: e.g. {{'x': 1, 'y': 0}}.")
    for name, value in equilibrium.items():
        s = sys[name if isinstance(name, str) else name.name]
        if s not in eq:
            raise ModelError(f"equilibrium names {s.name!r}, which is not a state of "
                             f"{sys.name!r}; states: {list(sys.state_names)}.")
        if isinstance(value, float):
            value = sp.Rational(str(value))
        eq[s] = sys.expr(value, "equilibrium", allow_inputs=False)
    return eq


def _relations(sys: System, relations, where: str, states_allowed: bool) -> tuple:
    out = []
    for rel in relations:
        if not isinstance(rel, sp.core.relational.Relational) or isinstance(
                rel, (sp.Eq, sp.Ne)):
            raise ModelError(f"{where}: expected a relation <, <=, > or >=; got {rel!r}.")
        lhs = sys.expr(rel.lhs, where, allow_inputs=False)
        rhs = sys.expr(rel.rhs, where, allow_inputs=False)
        if not states_allowed and (lhs.free_symbols | rhs.free_symbols) & set(sys.states):
            raise ModelError(f"{where}: {rel} uses a state; parameter assumptions use "
                             "parameters only. Fix: pass state domains as domain=[...].")
        out.append(rel.func(lhs, rhs))
    return tuple(out)


def _plainer(e: sp.Expr) -> sp.Expr:
    """sympy.simplify, unless it turns a plain expression into a Piecewise (it rewrites
    sign(x)*sqrt(|x|) as Piecewise((0, x = 0), (x/|sqrt(x)|, True)))."""
    s = sp.simplify(e)
    return e if s.has(sp.Piecewise) and not e.has(sp.Piecewise) else s


def _simplest(expr: sp.Expr, budget: Budget) -> sp.Expr:
    options = [expr, sp.expand(expr)]
    if sp.count_ops(expr) < 2000:
        options.append(budget.run("simplify V-dot", sp.simplify, expr, default=expr))
    return min(options, key=sp.count_ops)


def prepare(sys: System, V, law, assumptions, equilibrium, region: Region, domain,
            budget: Budget) -> Problem:
    """Validate and derive everything a verification needs (see :class:`Problem`)."""
    if not isinstance(sys, System):
        raise ModelError(f"verify_lyapunov needs a flatctl System; got {type(sys).__name__} "
                         f"{sys!r:.60}. Fix: build one with System.create or load_model.")
    kinds, param_relations = _split_assumptions(assumptions)
    sys = _with_kinds(sys, kinds)
    if isinstance(law, FeedbackLaw):
        if law.reference or law.memory:
            raise ModelError(f"verify_lyapunov needs a static regulator u = pi(x); the law "
                             f"{law.name!r} also takes a reference or carries memory. Fix: "
                             "substitute the reference, or verify the law as a mapping.")
        law = law.as_mapping()
    law_c = sys.law(law or {})
    V = sys.expr(V, "V", allow_inputs=False)
    eq = _equilibrium(sys, equilibrium)
    relations = (_relations(sys, param_relations, "assumptions", False)
                 + _relations(sys, tuple(domain or ()), "domain", True))
    field_raw = tuple(sys.closed_loop(law_c))
    field = tuple(budget.run("simplify the closed loop", lambda e: guard_removable(
        _plainer(e)) if sp.count_ops(e) < 400 else guard_removable(e), e,
        default=guard_removable(e)) for e in field_raw)
    vdot_raw = sys.change_along(V, law_c)    # Delta V = V(f(x)) - V(x) for a discrete one
    vdot = _simplest(vdot_raw, budget)
    zero = vdot == 0 or budget.run("V-dot identically zero", lambda: sp.simplify(vdot) == 0,
                                   default=False)
    enclosure = None
    if region.kind == "sublevel":
        from ._component import enclosing_box
        enclosure = budget.run("enclose the sublevel component", enclosing_box, V,
                               region.value, sys.states, eq, budget.deadline)
    dom = build_domain(sys.states, sys.parameters, eq, V, region, relations, enclosure)
    notes = () if region.kind != "sublevel" or enclosure is not None else (
        "no box enclosing the sublevel component was found: claims use no bounds",)
    return Problem(sys, V, law_c, eq, field_raw, field, vdot_raw, vdot, bool(zero), region,
                   dom, relations, notes, enclosure)
