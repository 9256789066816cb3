"""Stability on a declared set needs a set the flow cannot leave: the invariance claim.

Lyapunov's theorem is about a neighbourhood of the equilibrium. A claim made on a set K --
declared state signs (``nonnegative = ["y"]``), state domains (``y >= 0``), a box region --
is a claim of stability only when trajectories that start in K near x_eq stay in K: V
decreasing on K says nothing about a trajectory that leaves it (x' = -x, y' = -x^2 - y^2
with V = x^2 + y on {y >= 0}: V-dot = -3x^2 - y^2 < 0 there, yet from (1/2, 0) y turns
negative and runs off to -inf in finite time).

The constraints of K that hold strictly at x_eq are satisfied on a whole neighbourhood of
it and need nothing. Each one that is *active* there, g(x_eq) = 0 with g >= 0 on K, is a
boundary piece through the equilibrium; K is forward invariant near x_eq (Nagumo's
condition, for a locally Lipschitz closed loop) when on every such piece

    g-dot = grad(g) . f >= 0   on {g = 0} intersected with K,

with grad(g) nowhere zero and the active pieces' normals independent. flatctl shows this
for pieces that are affine in one state with a constant coefficient (state signs, box
faces, domains such as y >= 0 or y >= x^2): it solves g = 0 for that state, restricts
g-dot to the face, and proves the restriction >= 0 on the face by a sign fact (or finds it
identically zero: the pose law's rho-dot = -k1 rho cos(alpha)^2 vanishes on rho = 0). When a
face has an exact point where g-dot < 0, the flow leaves K there: the set is *not*
invariant, and stability stays unknown (leaving K does not refute the system's stability
either). An equilibrium outside K, or on a strict constraint's boundary, is unknown too.

:func:`invariance_claim` searches; :func:`flatctl.verify._claim_check.check_claim`
re-verifies the certificate (:class:`ByInvariance`) on its own: which constraints are
active, each face's solution, g-dot recomputed from the closed loop, each sign fact by the
rule checkers, a leaving point by its exact sign.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import sympy as sp

from ._certificates import Claim
from ._claim_domain import INV, boundary_constraints, face_domain, value_at
from ._facts import SignFact
from ._problem import Problem
from ._refutation import exact_sign
from ._sign_search import find_fact

__all__ = ["BoundaryPiece", "ByInvariance", "invariance_claim", "solve_face"]

#: Coordinates tried (with their negatives) for a point where the flow leaves a face.
_PROBES = (sp.Rational(1, 2), sp.Integer(1), sp.Rational(1, 4), sp.Integer(2),
           sp.Rational(1, 10))


@dataclass(frozen=True)
class BoundaryPiece:
    """One active constraint g >= 0 of the claim's set: on its face g = 0,
    ``variable = value``, and g-dot there is ``restricted``, >= 0 by ``fact`` (None: it is
    identically zero)."""

    g: sp.Expr
    variable: sp.Symbol
    value: sp.Expr
    restricted: sp.Expr
    fact: SignFact | None

    def sentence(self) -> str:
        why = "identically 0" if self.fact is None else self.fact.sentence()
        return (f"on {sp.sstr(self.g)} = 0 ({self.variable} = {sp.sstr(self.value)}): "
                f"d/dt({sp.sstr(self.g)}) = {sp.sstr(self.restricted)}, {why}")


@dataclass(frozen=True)
class ByInvariance:
    """The active pieces of the claim's set with their certificates, or the point
    (``leaving``: piece index and an exact point) where the flow leaves through one."""

    pieces: tuple[BoundaryPiece, ...]
    leaving: tuple[int, tuple] | None = None

    @property
    def steps(self) -> tuple[str, ...]:
        lines = [p.sentence() for p in self.pieces]
        if self.leaving is not None:
            k, point = self.leaving
            at = ", ".join(f"{s} = {sp.sstr(v)}" for s, v in point)
            lines.append(f"the flow leaves through {sp.sstr(self.pieces[k].g)} = 0 at {at}")
        return tuple(lines)


def solve_face(g: sp.Expr, states) -> tuple[sp.Symbol, sp.Expr] | None:
    """(x_i, value) with g = 0 exactly when x_i = value, for a g affine in some state x_i
    with a constant nonzero coefficient (so grad g is never zero); None otherwise."""
    for s in states:
        a = sp.diff(g, s)
        if a.is_number and a != 0 and not sp.diff(g, s, 2).free_symbols and \
                sp.diff(g, s, 2) == 0:
            return s, sp.expand(s - g / a)
    return None


def _restriction(pb: Problem, g: sp.Expr, var: sp.Symbol, value: sp.Expr) -> sp.Expr:
    gdot = sp.Add(*[sp.diff(g, s) * f for s, f in zip(pb.states, pb.field_raw)])
    restricted = value_at(gdot, {var: value}) if var in gdot.free_symbols else gdot
    return sp.simplify(restricted)


def _nonnegative(e: sp.Expr, domain) -> SignFact | None:
    """A fact ``form >= 0`` for ``e`` as written, expanded or factored (the checker
    verifies that the form equals ``e``)."""
    for form in (e, sp.expand(e), sp.factor(e)):
        fact = find_fact(form, domain)
        if fact is not None and fact.sign.nonneg:
            return fact
    return None


def _leaving_point(pb: Problem, piece: BoundaryPiece) -> tuple | None:
    """An exact point of the face, in the claim's set, where g-dot < 0."""
    from ._claim_domain import _in_domain
    others = [s for s in pb.states if s != piece.variable]
    params = {p: sp.Integer(1) for p in pb.parameters}
    grid = ([pb.eq[s] + d for d in (sp.Integer(0), *_PROBES, *(-v for v in _PROBES))]
            for s in others)
    for combo in itertools.islice(itertools.product(*grid), 4000):
        point = dict(zip(others, combo))
        point[piece.variable] = piece.value.xreplace({**point, **params})
        full = {**point, **params}
        if not _in_domain(full, pb):
            continue
        if exact_sign(piece.restricted, full) == -1:
            return tuple((s, full[s]) for s in (*pb.states, *pb.parameters))
    return None


def invariance_claim(pb: Problem) -> Claim | None:
    """The claim that the declared set is forward invariant near x_eq, or None when no
    constraint is active there (the equilibrium is interior: nothing to show)."""
    closed, strict = boundary_constraints(pb)
    active: list[sp.Expr] = []
    for g, is_strict in [(g, False) for g in closed] + [(g, True) for g in strict]:
        at = value_at(g, pb.eq)
        sign = exact_sign(at, {p: sp.Integer(1) for p in pb.parameters}) \
            if not at.free_symbols else None
        fact = find_fact(at, pb.domain) if sign is None else None
        if sign == 1 or (fact is not None and fact.sign.strict and fact.sign.nonneg):
            continue                                   # strict at x_eq: a neighbourhood
        if sign == 0 or (at.free_symbols == set() and at == 0) or sp.simplify(at) == 0:
            if is_strict:
                return Claim(INV, "the declared set contains x_eq", None,
                             note=f"x_eq is on the boundary {sp.sstr(g)} = 0 of the open "
                             f"set {sp.sstr(g)} > 0, so not in it: declare {sp.sstr(g)} >= 0")
            active.append(g)
            continue
        return Claim(INV, "the declared set contains a neighbourhood of x_eq", None,
                     note=f"{sp.sstr(g)} >= 0 at x_eq is {sp.sstr(at)}, not shown positive: "
                     "the equilibrium may be outside the declared set")
    if not active:
        return None
    if pb.system.is_discrete:
        return Claim(INV, "the declared set is forward invariant near x_eq", None,
                     note="a discrete-time model: forward invariance of the declared set "
                     "needs g(f(x)) >= 0 wherever g(x) >= 0, which is not checked (the face "
                     "argument is for flows)")
    pieces, unknown = [], []
    for g in active:
        solved = solve_face(g, pb.states)
        if solved is None:
            unknown.append(f"{sp.sstr(g)} = 0 is not affine in a state with a constant "
                           "coefficient")
            continue
        var, value = solved
        restricted = _restriction(pb, g, var, value)
        if restricted.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
            unknown.append(f"d/dt({sp.sstr(g)}) is not defined on {sp.sstr(g)} = 0")
            continue
        fact = None if restricted == 0 else _nonnegative(restricted,
                                                         face_domain(pb, var, value))
        pieces.append(BoundaryPiece(g, var, value, restricted, fact))
        if restricted != 0 and fact is None:
            leaving = _leaving_point(pb, pieces[-1])
            if leaving is not None:
                cert = ByInvariance(tuple(pieces), (len(pieces) - 1, leaving))
                at = ", ".join(f"{s} = {sp.sstr(v)}" for s, v in leaving)
                return Claim(INV, "the declared set is forward invariant near x_eq", False,
                             cert, method="a point where the flow leaves the set",
                             note=f"the flow leaves the declared set through "
                             f"{sp.sstr(g)} = 0 at {at} (d/dt({sp.sstr(g)}) < 0 there): "
                             "stability on this set is not shown")
            unknown.append(f"d/dt({sp.sstr(g)}) = {sp.sstr(restricted)} >= 0 on "
                           f"{sp.sstr(g)} = 0 is not shown")
    if unknown:
        return Claim(INV, "the declared set is forward invariant near x_eq", None,
                     ByInvariance(tuple(pieces)), note="; ".join(unknown))
    if len(pieces) > 1:
        M = sp.Matrix([[sp.diff(p.g, q.variable) for q in pieces] for p in pieces])
        det = sp.simplify(M.det())
        if not (det.is_number and det != 0):
            return Claim(INV, "the declared set is forward invariant near x_eq", None,
                         ByInvariance(tuple(pieces)), note="the boundary pieces through x_eq "
                         "do not have independent normals")
    return Claim(INV, "the declared set is forward invariant near x_eq", True,
                 ByInvariance(tuple(pieces)), method="g-dot >= 0 on each boundary piece "
                 "through x_eq (Nagumo)")
