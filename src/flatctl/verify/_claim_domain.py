"""What the search and the check of a claim share: the claims' names, exact values at a
point, and the claim's domain.

Owns the names of the claims (V positive definite, V-dot <= 0, V-dot < 0 away from the
equilibrium, LaSalle, not asymptotically stable), :func:`value_at` (an expression at a
point, removable singularities such as sin(x)/x at their limit), a value's proven strict
sign, membership of an exact point in the claim's domain (bounds, constraints g >= 0 and
g > 0, and for a sublevel region the component of {V <= c} around the equilibrium), and
the domain constraints a sum of squares may use as multipliers (the polynomial ones, and
``s >= 0`` for a variable declared nonnegative). Both :mod:`._proofs` (search) and
:mod:`._claim_check` (check) read them here, so neither imports the other.
"""

from __future__ import annotations

import sympy as sp

from ..errors import InputError
from ..symbolic import as_sympy
from ._facts import Domain
from ._problem import Problem
from ._refutation import exact_sign
from ._regions import relation_constraint
from ._sign_search import find_fact

__all__ = ["ball_around", "boundary_constraints", "face_domain", "value_at"]

PD, SIGN, DEF = "V positive definite", "V-dot <= 0", "V-dot < 0 away from the equilibrium"
LASALLE, NOT_AS = "LaSalle: invariant set is the equilibrium", "not asymptotically stable"
INV = "the declared set is forward invariant"


# ---------------------------------------------------------------- the claim's set
def boundary_constraints(pb: Problem) -> tuple[tuple[sp.Expr, ...], tuple[sp.Expr, ...]]:
    """The constraints that make up the claim's set K in the states, as (closed g >= 0,
    open g > 0): declared state signs, the state domains, and a box region's faces (a
    ball or a sublevel region is centred on x_eq: it contains a neighbourhood of it)."""
    closed: list[sp.Expr] = []
    strict: list[sp.Expr] = []
    for s in pb.states:
        if s.is_positive:
            strict.append(s)
        elif s.is_nonnegative:
            closed.append(s)
    for rel in pb.relations:
        g, is_strict = relation_constraint(rel)
        if g.free_symbols & set(pb.states):
            (strict if is_strict else closed).append(g)
    if pb.region.kind == "box":
        by_name = {s.name: s for s in pb.states}
        for name, (lo, hi) in pb.region.value.items():
            closed += [by_name[name] - lo, hi - by_name[name]]
    return tuple(closed), tuple(strict)


def face_domain(pb: Problem, var: sp.Symbol, value: sp.Expr):
    """The claim's domain restricted to the face ``var = value``: the other symbols'
    bounds, and the constraints with ``var`` replaced (those that become numbers drop)."""
    dom = pb.domain
    bounds = {s: b for s, b in dom.bounds.items() if s != var}

    def on_face(gs):
        out = []
        for g in gs:
            h = sp.expand(as_sympy(g).xreplace({var: value}))
            if h.free_symbols:
                out.append(h)
        return tuple(out)
    return Domain(bounds, on_face(dom.constraints), on_face(dom.strict),
                  f"{dom.description}, on {var} = {sp.sstr(value)}")


def ball_around(pb: Problem, radius: sp.Expr) -> Domain:
    """The claim's domain intersected with the ball |x - x_eq| <= radius: the constraint
    radius^2 - |x - x_eq|^2 >= 0, and every state's interval within radius of x_eq."""
    dom = pb.domain
    bounds = dict(dom.bounds)
    for s in pb.states:
        lo, hi = dom.interval(s)
        c = pb.eq[s]
        bounds[s] = (c - radius if lo == -sp.oo or bool(c - radius > lo) else lo,
                     c + radius if hi == sp.oo or bool(c + radius < hi) else hi)
    ball = radius**2 - sp.Add(*[(s - pb.eq[s]) ** 2 for s in pb.states])
    return Domain(bounds, (*dom.constraints, ball), dom.strict,
                  f"{dom.description}, within {sp.sstr(radius)} of the equilibrium",
                  dom.component)


# ---------------------------------------------------------------- values at a point
def value_at(expr: sp.Expr, point: dict) -> sp.Expr:
    """``expr`` at ``point``, removable singularities (sin(x)/x, ...) at their limit."""
    from ..symbolic import guard_removable
    e = guard_removable(as_sympy(expr))
    r = e.xreplace(point)
    if not r.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
        return sp.simplify(r) if r.free_symbols or not r.is_Number else r
    for s, v in point.items():
        e = sp.limit(e, s, v) if e.subs(s, v).has(sp.nan, sp.zoo) else e.subs(s, v)
    return sp.simplify(e)


def _nonzero(v: sp.Expr, pb: Problem) -> bool:
    fact = find_fact(v, pb.domain)
    return fact is not None and fact.sign.strict


# ---------------------------------------------------------------- the claim's domain
def _in_domain(point: dict, pb: Problem) -> bool:
    """The exact point lies in the claim's domain: bounds, constraints g >= 0 (and > 0),
    and for a sublevel region the component around the equilibrium."""
    from ._component import in_component
    dom = pb.domain
    for s, (lo, hi) in dom.bounds.items():
        if s in point and not (bool(point[s] >= lo) and bool(point[s] <= hi)):
            return False
    full = {s: point.get(s, pb.eq[s]) for s in pb.states}
    full.update({p: point.get(p, sp.Integer(1)) for p in pb.parameters})
    full = {k: as_sympy(v).xreplace({p: full[p] for p in pb.parameters}) for k, v in
            full.items()}
    try:
        if any(exact_sign(g, full) not in (0, 1) for g in dom.constraints):
            return False
        if any(exact_sign(g, full) != 1 for g in dom.strict):
            return False
    except InputError:  # a coordinate that is not an exact number
        return False
    if dom.component is not None:
        V, c, eq = dom.component
        return in_component(V.xreplace({p: full[p] for p in pb.parameters}), c, eq,
                            {s: full[s] for s in pb.states})
    return True


def _sos_constraints(pb: Problem, variables) -> list[sp.Expr]:
    out = [g for g in (*pb.domain.constraints, *pb.domain.strict)
           if g.is_polynomial(*variables)]
    out += [s for s in variables if s.is_nonnegative]
    return out
