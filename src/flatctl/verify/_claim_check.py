"""The check side of a verification's claims: each certificate re-verified by the
independent checker before a claim is accepted.

Owns :func:`check_claim`: the claim with the checker's verdict on its certificate, for
every kind of certificate -- an exact identity, a term split with its zero set, a
quadratic form (LDL^T pivots), exact Gram matrices (the identity, the denominator's sign,
the multipliers being domain constraints, a positive margin for a strict claim), interval
boxes covering the region, an exact counterexample or zero, the zero set of V-dot, and
LaSalle's invariant set or family (with the closed loop it used). The claimed expression
(V, or V-dot recomputed here) and the equations of {V-dot = 0} are derived here from the
certificates themselves, not taken from the search (:mod:`._proofs`); nothing is
established that the checker did not accept.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from ..symbolic import as_sympy
from ._certificates import (
    ByBox,
    ByGram,
    ByTerms,
    ByZeroSet,
    Claim,
    Identity,
    InvariantFamily,
    QuadraticCertificate,
    ZeroPoint,
)
from ._checker import (
    check_family,
    check_identity,
    check_lasalle,
    check_quadratic,
    check_term_split,
    check_zero_set,
    exact_zero,
    change_along,
    time_derivative,
)
from ._claim_domain import (
    DEF,
    INV,
    LASALLE,
    PD,
    SIGN,
    _in_domain,
    _sos_constraints,
    ball_around,
    boundary_constraints,
    face_domain,
    value_at,
)
from ._facts import Sign, check_fact
from ._invariance import ByInvariance, solve_face
from ._lasalle import LaSalle
from ._multipliers import ByMultiplier, check_multiplier
from ._piecewise import ByCases
from ._piecewise_check import check_cases
from ._strictness import ByLocalDecrease
from ._problem import Problem
from ._refutation import Counterexample, exact_sign

__all__ = ["check_claim"]


def check_claim(claim: Claim, pb: Problem) -> Claim:
    """The claim with the independent checker's verdict on its certificate."""
    try:
        ok, why = _check(claim, pb)
        if ok and pb.enclosure is not None and claim.holds:
            from ._boxes import check_encloses
            enc_ok, enc_why = check_encloses(pb.enclosure)
            if not enc_ok or sp.simplify(pb.enclosure.V - pb.V) != 0:
                ok, why = False, f"the box around the sublevel component: {enc_why}"
    except (TypeError, ValueError, AttributeError, NotImplementedError, RecursionError) as exc:
        ok, why = False, f"the checker could not decide ({type(exc).__name__})"
    note = claim.note if ok else (claim.note + "; " if claim.note else "") + f"not accepted: {why}"
    return dataclasses.replace(claim, accepted=ok, note=note)


def _claimed_expr(claim: Claim, pb: Problem) -> sp.Expr:
    if claim.name == PD:
        return pb.V
    return change_along(pb)   # recomputed here


def _check(claim: Claim, pb: Problem) -> tuple[bool, str]:
    cert = claim.certificate
    if cert is None:
        return False, "no certificate"
    if isinstance(cert, Identity):
        return _check_identity_claim(claim, cert, pb)
    if isinstance(cert, ByTerms):
        return _check_by_terms(claim, cert, pb)
    if isinstance(cert, QuadraticCertificate):
        want = Sign.POSITIVE if claim.name == PD else Sign.NEGATIVE
        return check_quadratic(cert, pb.domain, _claimed_expr(claim, pb), want)
    if isinstance(cert, ByGram):
        return _check_gram(claim, cert, pb)
    if isinstance(cert, ByBox):
        return _check_box(claim, cert, pb)
    if isinstance(cert, Counterexample):
        return _check_counterexample(claim, cert, pb)
    if isinstance(cert, ZeroPoint):
        return _check_zero_point(claim, cert, pb)
    if isinstance(cert, ByZeroSet):
        return _check_by_zero_set(cert, pb)
    if isinstance(cert, LaSalle):
        eqs, why = _equations_from(claim.extra.get("source"), pb)
        if eqs is None:
            return False, why
        ok, why = _field_matches(pb)
        return check_lasalle(cert, pb.field, pb.states, pb.eq, eqs) if ok else (False, why)
    if isinstance(cert, ByInvariance):
        return _check_invariance(claim, cert, pb)
    if isinstance(cert, ByCases):
        return _check_cases_claim(claim, cert, pb)
    if isinstance(cert, ByMultiplier):
        return check_multiplier(cert, _claimed_expr(claim, pb), 1 if claim.name == PD else -1,
                                claim.name in (PD, DEF), pb.states,
                                [pb.eq[s] for s in pb.states], pb.domain,
                                _sos_constraints(pb, cert.sos.variables))
    if isinstance(cert, ByLocalDecrease):
        return _check_local_decrease(claim, cert, pb)
    if isinstance(cert, InvariantFamily):
        ok, why = _field_matches(pb)
        vdot = change_along(pb)
        return check_family(cert, vdot, pb.field, pb.states, pb.eq) if ok else (False, why)
    return False, f"unknown certificate {type(cert).__name__}"


def _check_identity_claim(claim, cert: Identity, pb) -> tuple[bool, str]:
    if claim.name == "equilibrium":
        values = [value_at(f, pb.eq) for f in pb.field_raw]
        if pb.system.is_discrete:       # a fixed point: f(x_eq) = x_eq
            values = [v - pb.eq[s] for v, s in zip(values, pb.states)]
        if claim.holds:
            return all(exact_zero(v) for v in values), "f(x_eq) = 0 exactly"
        return any(_shown_nonzero(v, claim.extra.get("facts", ()), pb) for v in values), \
            "f(x_eq) != 0"
    if claim.name == "V(eq) = 0":
        v = value_at(pb.V, pb.eq)
        if claim.holds:
            return exact_zero(v), "V(x_eq) = 0"
        return _shown_nonzero(v, claim.extra.get("facts", ()), pb), "V(x_eq) != 0"
    if claim.name == SIGN:
        return check_identity(Identity(_claimed_expr(claim, pb), 0))
    return False, "an identity does not certify this claim"


def _check_cases_claim(claim, cert: ByCases, pb) -> tuple[bool, str]:
    """Every piece re-derived and signed; for V > 0 also the composed zero set of V."""
    if claim.name not in (PD, SIGN):
        return False, "a case split does not certify this claim"
    want = Sign.NONNEGATIVE if claim.name == PD else Sign.NONPOSITIVE
    ok, why = check_cases(cert, pb.domain, _claimed_expr(claim, pb), want)
    if not ok or claim.name == SIGN:
        return ok, why
    if cert.zero_set is None:
        return False, "no zero set"
    return _only_eq_zero_set(cert.zero_set, (pb.V,), pb)


def _check_local_decrease(claim, cert: ByLocalDecrease, pb) -> tuple[bool, str]:
    """V-dot < 0 off x_eq on the ball of the given radius (its domain derived here)."""
    if claim.name != LASALLE or not (cert.radius.is_number and bool(cert.radius > 0)):
        return False, "a local decrease certifies only LaSalle's claim, on a ball r > 0"
    on_ball = dataclasses.replace(pb, domain=ball_around(pb, cert.radius))
    ok, why = _check_gram(Claim(DEF, "", True, cert.gram), cert.gram, on_ball)
    return ok, f"on the ball of radius {sp.sstr(cert.radius)}: {why}"


def _shown_nonzero(v: sp.Expr, facts, pb) -> bool:
    """``v`` (recomputed here) is nonzero: an exact number's sign, or one of the search's
    strict sign facts about exactly ``v``, confirmed by the rule checkers."""
    if not v.free_symbols:
        return exact_sign(v, {}) in (1, -1)
    return any(f.sign.strict and exact_zero(f.expr - v) and check_fact(f, pb.domain)
               for f in facts)


def _check_by_terms(claim, cert: ByTerms, pb) -> tuple[bool, str]:
    want = Sign.NONNEGATIVE if claim.name == PD else Sign.NONPOSITIVE
    split = cert.split
    if split.sign != want:
        return False, "the terms have the wrong sign"
    ok, why = check_term_split(split, pb.domain, _claimed_expr(claim, pb))
    if not ok:
        return False, why
    if claim.name == SIGN:
        return True, "V-dot <= 0 term by term"
    if cert.zero_set is None:
        return False, "no zero set"
    return _only_eq_zero_set(cert.zero_set, split.terms, pb)


def _only_eq_zero_set(zs, equations, pb) -> tuple[bool, str]:
    valid, complete, why = check_zero_set(zs, equations)
    if not (valid and complete):
        return False, f"zero set: {why if not valid else 'incomplete'}"
    if zs.radius != sp.oo and pb.region.is_global:
        return False, "the zero set is complete only near the equilibrium"
    if not zs.branches or any(b.free or not b.contains(pb.eq) for b in zs.branches):
        return False, "the zero set is not the equilibrium alone"
    return True, "the terms vanish together only at the equilibrium"


def _equations_from(source, pb) -> tuple[tuple | None, str]:
    """Re-check the V-dot <= 0 certificate ``source`` and derive from it (here) the
    equations whose common zeros are {V-dot = 0}."""
    if source is None:
        return None, "no V-dot certificate"
    ok, why = _check(Claim(SIGN, "", True, source), pb)
    if not ok:
        return None, f"V-dot certificate: {why}"
    if isinstance(source, Identity):
        return (), ""
    if isinstance(source, ByTerms):
        return source.split.terms, ""
    if isinstance(source, (ByGram, ByMultiplier)) and source.sos.margin == 0 and \
            len(source.sos.blocks) == 1:   # a multiplier's: the zeros of m * V-dot, a superset
        from ._gram import zero_generators
        return tuple(zero_generators(source.sos)), ""
    if isinstance(source, ByCases):      # V-dot itself, split again by the zero set
        return (change_along(pb),), ""
    return None, "this V-dot certificate does not give its zero set"


def _check_by_zero_set(cert: ByZeroSet, pb) -> tuple[bool, str]:
    eqs, why = _equations_from(cert.source, pb)
    if eqs is None:
        return False, why
    return _only_eq_zero_set(cert.zero_set, eqs, pb)


def _field_matches(pb) -> tuple[bool, str]:
    """The guarded closed loop used by LaSalle equals the derived one where that is
    defined (sinc(u) stands for sin(u)/u, its continuous extension at u = 0)."""
    for guarded, raw in zip(pb.field, pb.field_raw):
        plain = guarded.replace(sp.sinc, lambda u: sp.sin(u) / u)
        if not exact_zero(plain - raw):
            return False, "the simplified closed loop is not the derived one"
    return True, ""


def _check_gram(claim, cert: ByGram, pb) -> tuple[bool, str]:
    from ._gram import check_sos
    ok, why = check_sos(cert.sos)
    if not ok:
        return False, why
    expr = _claimed_expr(claim, pb)
    if not exact_zero(expr - cert.numerator / cert.denominator):
        return False, "the numerator/denominator is not the claimed expression"
    if cert.denominator != 1 and (cert.denominator_fact is None or not check_fact(
            cert.denominator_fact, pb.domain) or cert.denominator_fact.expr !=
            cert.denominator or not cert.denominator_fact.sign.strict):
        return False, "the denominator's sign is not shown"
    sign = -1 if cert.negated else 1
    if cert.denominator_fact is not None and cert.denominator_fact.sign == Sign.NEGATIVE:
        sign = -sign
    want = -1 if claim.name in (SIGN, DEF) else 1
    if sign != want or not exact_zero(cert.sos.target - (sign * cert.numerator if sign == 1
                                                         else -cert.numerator)):
        return False, "the sum of squares is not of the claimed sign"
    allowed = _sos_constraints(pb, cert.sos.variables)
    for block in cert.sos.blocks:
        if block.multiplier != 1 and not any(exact_zero(block.multiplier - g) for g in allowed):
            return False, f"the multiplier {block.multiplier} is not a domain constraint"
    if claim.name in (PD, DEF) and not cert.sos.margin > 0:
        return False, "a strict claim needs a positive margin"
    return True, "exact Gram matrices, identity and multipliers checked"


def _check_box(claim, cert: ByBox, pb) -> tuple[bool, str]:
    from ._boxes import check_negative
    ok, why = check_negative(cert.box)
    if not ok:
        return False, why
    expr = _claimed_expr(claim, pb)
    target = -expr if cert.negated else expr
    if cert.negated != (claim.name == PD) or not exact_zero(cert.box.expr - target):
        return False, "the box certificate is not of the claimed expression"
    box = pb.domain.box(pb.states)
    covered = dict(zip(cert.box.variables, cert.box.box))
    for s, (lo, hi) in box.items():
        blo, bhi = covered[s]
        if not (bool(as_sympy(blo) <= lo) and bool(as_sympy(bhi) >= hi)):
            return False, "the certified box does not cover the region"
    return True, "interval branch and bound re-checked"


def _check_counterexample(claim, cex: Counterexample, pb) -> tuple[bool, str]:
    point = dict(cex.point)
    expr = _claimed_expr(claim, pb)
    target = -expr if cex.quantity == "V" else expr
    if set(point) != set(pb.states) | set(pb.parameters) or not _in_domain(point, pb):
        return False, "the point is not in the domain"
    if all(exact_zero(point[s] - pb.eq[s]) for s in pb.states):
        return False, "the point is the equilibrium"
    return exact_sign(target, point) == 1, "exact sign at the point"


def _check_zero_point(claim, zp: ZeroPoint, pb) -> tuple[bool, str]:
    point = dict(zp.point)
    expr = _claimed_expr(claim, pb)
    if not point:  # a V that does not depend on the states
        return not (expr.free_symbols & set(pb.states)), "V does not depend on the states"
    if all(exact_zero(point.get(s, pb.eq[s]) - pb.eq[s]) for s in pb.states):
        return False, "the point is the equilibrium"
    full = {s: point.get(s, pb.eq[s]) for s in pb.states}
    full.update({p: point.get(p, sp.Integer(1)) for p in pb.parameters})
    return exact_zero(value_at(expr, full)) and _in_domain(full, pb), "zero there exactly"


def _check_invariance(claim, cert: ByInvariance, pb) -> tuple[bool, str]:
    """The pieces are exactly the constraints active at x_eq; each face solves g = 0; g-dot
    (recomputed here from the closed loop) restricted to it is the piece's; its sign fact
    checks on the face (or it is identically zero); a leaving point is on its face, in the
    set, with g-dot < 0 there exactly."""
    if claim.name != INV:
        return False, "an invariance certificate does not certify this claim"
    closed, _ = boundary_constraints(pb)
    active = [g for g in closed if exact_zero(value_at(g, pb.eq))]
    if not all(any(exact_zero(p.g - g) for g in active) for p in cert.pieces):
        return False, "a piece is not a constraint active at x_eq"
    if claim.holds is True and len(active) != len(cert.pieces):
        return False, "not every constraint active at x_eq has its piece"
    for k, p in enumerate(cert.pieces):
        if solve_face(p.g, pb.states) is None or p.variable in p.value.free_symbols \
                or not exact_zero(p.g.xreplace({p.variable: p.value})):
            return False, f"the face of {p.g} is not solved"
        gdot = time_derivative(p.g, pb.states, pb.field_raw)
        if not exact_zero(value_at(gdot, {p.variable: p.value}) - p.restricted):
            return False, f"d/dt({p.g}) on its face is not the recorded restriction"
        if cert.leaving is not None and cert.leaving[0] == k:
            point = dict(cert.leaving[1])
            if not (exact_zero(p.g.xreplace(point)) and _in_domain(point, pb)
                    and exact_sign(p.restricted, point) == -1):
                return False, "the leaving point is not on the face with d/dt(g) < 0"
            continue
        if claim.holds is not True:
            continue
        if p.fact is None:
            if not exact_zero(p.restricted):
                return False, f"d/dt({p.g}) on its face is not identically zero"
        elif not (p.fact.sign.nonneg and exact_zero(p.fact.expr - p.restricted)
                  and check_fact(p.fact, face_domain(pb, p.variable, p.value))):
            return False, f"d/dt({p.g}) >= 0 on its face is not confirmed"
    if claim.holds is False:
        return (cert.leaving is not None), "a point where the flow leaves the set"
    return True, "g-dot >= 0 on every boundary piece through x_eq, re-derived"
