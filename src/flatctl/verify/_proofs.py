"""The search side of a verification's claims: a certificate for each claim, or a
counterexample, or an honest "unknown".

Owns the claims (:func:`equilibrium_claims`, :func:`positivity_claim`,
:func:`vdot_sign_claim`, :func:`vdot_definite_claim`, :func:`lasalle_claim`) and the
searches behind them: term splits (several forms of the expression), definite quadratic
forms, sums of squares (polynomial and rational expressions, S-procedure on the region),
interval branch and bound (bounded regions), exact zero sets, LaSalle, counterexamples.
:func:`~flatctl.verify._claim_check.check_claim` then hands each certificate to the
independent checker and records its verdict; nothing is established that the checker did
not accept.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from ..errors import ModelError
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
    TermSplit,
    ZeroPoint,
)
from ._checker import _ldl_pivots, exact_zero
from ._claim_domain import (
    DEF,
    LASALLE,
    NOT_AS,
    PD,
    SIGN,
    _in_domain,
    _nonzero,
    _sos_constraints,
    value_at,
)
from ._budget import attempt
from ._facts import Sign
from ._lasalle import largest_invariant_set
from ._piece_rules import innermost_atom
from ._multipliers import ByMultiplier
from ._piecewise import ByCases, case_split, cases_zero_set
from ._positivity import multiplier_certificate
from ._strictness import coordinate_family, local_decrease
from ._problem import Problem
from ._refutation import search_positive
from ._sign_search import find_fact, find_fact_with_sign, group_at_minimum, group_by_symbols
from ._zero_sets import ZeroSet, solve_zero_set

__all__ = ["equilibrium_claims", "lasalle_claim", "positivity_claim", "vdot_definite_claim",
           "vdot_sign_claim"]


def equilibrium_claims(pb: Problem) -> list[Claim]:
    """x_eq is an equilibrium of the closed loop, and V(x_eq) = 0."""
    at = tuple(pb.eq.items())
    f_eq = [value_at(f, pb.eq) for f in pb.field_raw]
    discrete = pb.system.is_discrete
    if discrete:                         # a fixed point of the update: f(x_eq) - x_eq = 0
        f_eq = [v - pb.eq[s] for v, s in zip(f_eq, pb.states)]
    moving = [(s, v) for s, v in zip(pb.states, f_eq) if not exact_zero(v)]
    # a refutation carries the strict sign facts the checker re-verifies (a number's sign
    # it recomputes itself)
    facts = tuple(f for f in (find_fact(v, pb.domain) for _, v in moving)
                  if f is not None and f.sign.strict)
    lhs = tuple(f - s for f, s in zip(pb.field_raw, pb.states)) if discrete else \
        tuple(pb.field_raw)
    eq_claim = Claim("equilibrium", "f(x_eq, law(x_eq)) = x_eq" if discrete else
                     "f(x_eq, law(x_eq)) = 0", not moving,
                     Identity(lhs, (0,) * len(pb.field_raw), at),
                     method="exact substitution",
                     note="" if not moving else "the closed loop moves there: " + ", ".join(
                         (f"{s}[k+1] - {s}[k] = {sp.sstr(v)}" if discrete else
                          f"d{s}/dt = {sp.sstr(v)}") for s, v in moving),
                     extra={"facts": facts})
    if moving and not any(_nonzero(v, pb) for _, v in moving):
        eq_claim = dataclasses.replace(eq_claim, holds=None)
    v_eq = value_at(pb.V, pb.eq)
    v_fact = None if exact_zero(v_eq) else find_fact(v_eq, pb.domain)
    v_claim = Claim("V(eq) = 0", "V(x_eq) = 0", exact_zero(v_eq), Identity(pb.V, 0, at),
                    method="exact substitution",
                    note="" if exact_zero(v_eq) else f"V(x_eq) = {sp.sstr(v_eq)}",
                    extra={"facts": (v_fact,) if v_fact is not None else ()})
    if not v_claim.holds and not _nonzero(v_eq, pb):
        v_claim = dataclasses.replace(v_claim, holds=None)
    return [eq_claim, v_claim]


# ---------------------------------------------------------------- term splits
def _forms(pb: Problem, expr: sp.Expr, is_vdot: bool, domain=None):
    domain = pb.domain if domain is None else domain
    yield "as simplified", sp.Add.make_args(expr)
    yield "grouped by state", group_by_symbols(expr, pb.states, domain)
    tight = group_at_minimum(expr, pb.states, domain)
    if tight is not None:
        yield "grouped by state, convex groups at their minimum", tight
    yield "expanded", sp.Add.make_args(sp.expand(expr))
    yield "factored", (sp.factor(expr),)
    if is_vdot:
        yield from _grouped_by_input(pb)


def _grouped_by_input(pb: Problem):
    sys = pb.system
    if not all(sp.diff(fi, u, 2) == 0 for fi in sys.f for u in sys.inputs):
        return
    grad = [sp.diff(pb.V, s) for s in sys.states]
    drift = sp.Add(*[g * fi.xreplace(dict.fromkeys(sys.inputs, 0)) for g, fi in
                     zip(grad, sys.f)])
    groups = [sp.simplify(drift)] if drift != 0 else []
    for u in sys.inputs:
        gain = sp.Add(*[g * sp.diff(fi, u) for g, fi in zip(grad, sys.f)])
        groups.append(sp.factor(sp.simplify(gain * pb.law[u])))
    yield "grouped by input (V-dot = L_f V + sum L_g V u)", tuple(g for g in groups if g != 0)


def _term_split(pb: Problem, expr: sp.Expr, want: Sign, is_vdot: bool,
                domain=None) -> TermSplit | None:
    domain = pb.domain if domain is None else domain
    for label, terms in _forms(pb, expr, is_vdot, domain):
        facts = [find_fact_with_sign(t, want, domain) for t in terms]
        if terms and all(f is not None for f in facts):
            return TermSplit(expr, tuple(terms), tuple(f for f in facts if f), want, label)
    return None


def _cases(pb: Problem, expr: sp.Expr, want: Sign):
    """A case split of ``expr`` (piecewise terms) signed ``want`` on every piece, or None."""
    if innermost_atom(expr) is None:
        return None
    return case_split(expr, pb.domain, lambda e, d: _term_split(pb, e, want, False, d))


def _zero_set_of(terms, pb: Problem, deadline=None) -> ZeroSet:
    return solve_zero_set(terms, pb.states, pb.domain, center=pb.eq, deadline=deadline)


def _only_equilibrium(zs: ZeroSet, pb: Problem) -> bool | None:
    """True: the zero set is the equilibrium alone (complete); False with a non-equilibrium
    branch; None when undecided."""
    others = [b for b in zs.branches if not b.contains(pb.eq) or b.free]
    if others:
        return False
    if not zs.complete or (zs.radius != sp.oo and pb.region.is_global):
        return None
    return bool(zs.branches)


def _zero_point(zs: ZeroSet, pb: Problem, expr: sp.Expr) -> ZeroPoint | None:
    """An exact point of a non-equilibrium branch where ``expr`` vanishes, in the domain
    (parameters set to 1 where the branch or the equilibrium depends on them)."""
    params = {p: sp.Integer(1) for p in pb.parameters}
    eq = {s: as_sympy(v).xreplace(params) for s, v in pb.eq.items()}
    for b in zs.branches:
        for value in (1, sp.Rational(1, 10), -1):
            free = {s: eq[s] + value for s in b.free}
            point = {s: sp.simplify(as_sympy(v).xreplace({**free, **params}))
                     for s, v in b.solution.items()}
            point.update(free)
            full = {s: point.get(s, eq[s]) for s in pb.states}
            if not all(v.is_number for v in full.values()):
                continue
            if all(exact_zero(full[s] - eq[s]) for s in pb.states):
                continue
            if exact_zero(value_at(expr, {**full, **params})) and _in_domain(full, pb):
                return ZeroPoint(expr, tuple({**full, **params}.items()))
    return None


# ---------------------------------------------------------------- quadratic forms
def _quadratic(pb: Problem, expr: sp.Expr, want: Sign) -> QuadraticCertificate | None:
    """expr == (x - x_eq)^T Q (x - x_eq) with Q's LDL^T pivots of sign ``want``."""
    ds = [sp.Dummy(s.name) for s in pb.states]
    shifted = expr.xreplace({s: d + pb.eq[s] for s, d in zip(pb.states, ds)})
    try:
        poly = sp.Poly(sp.expand(shifted), *ds)
    except sp.PolynomialError:
        return None
    if poly.is_zero or not poly.is_homogeneous or poly.total_degree() != 2:
        return None
    n = len(ds)
    Q = sp.zeros(n, n)
    for monom, coeff in poly.terms():
        i, j = [k for k, p in enumerate(monom) for _ in range(p)]
        Q[i, j] = Q[j, i] = coeff if i == j else coeff / 2
    pivots = _ldl_pivots(Q)
    if pivots is None:
        return None
    facts = [find_fact_with_sign(p, want, pb.domain) for p in pivots]
    if any(f is None for f in facts):
        return None
    return QuadraticCertificate(expr, pb.states, tuple(pb.eq[s] for s in pb.states),
                                sp.ImmutableMatrix(Q), tuple(f for f in facts if f))


# ---------------------------------------------------------------- sums of squares
def _gram(pb: Problem, expr: sp.Expr, negate: bool, *, margin, deadline) -> ByGram | None:
    """SOS of -expr (negate) or expr, after clearing a signed denominator."""
    try:
        from ._sos import find_sos
    except ImportError:  # pragma: no cover - the SOS engine is part of the package
        return None
    num, den = sp.fraction(sp.cancel(sp.together(expr)))
    variables = (*pb.states, *pb.parameters)
    den_fact = None
    if den != 1:
        den_fact = find_fact(den, pb.domain)
        if den_fact is None or not den_fact.sign.strict:
            return None
        if den_fact.sign == Sign.NEGATIVE:
            negate = not negate
    if not (num.is_polynomial(*variables) and all(
            c.is_Rational for c in sp.Poly(num, *variables).coeffs())):
        return None
    target = sp.expand(-num if negate else num)
    if not all(pb.eq[s].is_Rational for s in pb.states):
        return None  # an equilibrium that depends on parameters: no numeric SOS
    try:
        cert = find_sos(target, variables, _sos_constraints(pb, variables), strict=pb.states,
                        center={s: pb.eq[s] for s in pb.states}, margin=margin,
                        deadline=deadline)
    except ModelError:  # constraints or coefficients outside the SOS engine's reach
        return None
    return None if cert is None else ByGram(cert, num, den, den_fact, negate)


# ---------------------------------------------------------------- interval boxes
def _box(pb: Problem, expr: sp.Expr, negate: bool, deadline) -> ByBox | None:
    if not pb.domain.bounded(pb.states) or (expr.free_symbols - set(pb.states)):
        return None
    try:
        from ._boxes import certify_negative
    except ImportError:  # pragma: no cover
        return None
    box = pb.domain.box(pb.states)
    V, c = (pb.V, pb.region.value) if pb.region.kind == "sublevel" else (None, None)
    cert = certify_negative(-expr if negate else expr, pb.states, box,
                            {s: pb.eq[s] for s in pb.states}, V=V, c=c, deadline=deadline)
    return None if cert is None else ByBox(cert, negate)


# ---------------------------------------------------------------- the claims
def positivity_claim(pb: Problem, seed: int = 0) -> Claim:
    """V > 0 on the domain away from the equilibrium."""
    V, statement = pb.V, f"V > 0 on {pb.domain.description} except at the equilibrium"
    if not (V.free_symbols & set(pb.states)):
        point = {s: pb.eq[s] + 1 for s in pb.states}
        return Claim(PD, statement, False, ZeroPoint(V - value_at(V, point), ()),
                     note="V does not depend on the states", method="constant V")
    split = _term_split(pb, V, Sign.NONNEGATIVE, False)
    if split is not None:
        zs = _zero_set_of(split.terms, pb)
        only = _only_equilibrium(zs, pb)
        if only:
            return Claim(PD, statement, True, ByTerms(split, zs), method="terms and zero set",
                         note="V >= 0 term by term; V = 0 only at the equilibrium")
        if only is False:
            zp = _zero_point(zs, pb, V)
            if zp is not None:
                return Claim(PD, statement, False, zp, method="zero set",
                             note=f"V = 0 at {dict(zp.point)}" + _local_hint(zs, pb))
    cases = _cases(pb, V, Sign.NONNEGATIVE)
    if cases is not None:
        zs = cases_zero_set(V, cases, pb.states, pb.domain, center=pb.eq)
        if _only_equilibrium(zs, pb):
            return Claim(PD, statement, True, ByCases(V, Sign.NONNEGATIVE, cases, zs),
                         method="case split and zero set",
                         note="V >= 0 on every piece; V = 0 only at the equilibrium")
    quad = attempt("V > 0 as a quadratic form", _quadratic, pb, V, Sign.POSITIVE,
                   failures=pb.failures)
    if quad is not None:
        return Claim(PD, statement, True, quad, method="quadratic form (LDL^T)",
                     note="V is a positive definite quadratic form")
    gram = attempt("V > 0 by a sum of squares", _gram, pb, V, False, margin="auto",
                   deadline=None, failures=pb.failures)
    if gram is not None and gram.sos.margin > 0:
        return Claim(PD, statement, True, gram, method="sum of squares",
                     note=f"V >= {gram.sos.margin} |x - x_eq|^2")
    box = attempt("V > 0 by interval boxes", _box, pb, V, True, None, failures=pb.failures)
    if box is not None:
        return Claim(PD, statement, True, box, method="interval branch and bound")
    cex = attempt("a point where V <= 0", search_positive, -V, -V, pb.states, pb.parameters,
                  pb.eq, pb.domain, quantity="V", seed=seed, failures=pb.failures)
    if cex is not None:
        return Claim(PD, statement, False, cex, method="counterexample",
                     note=f"V < 0 at {dict(cex.state)}")
    mult = attempt("V > 0 with a positive multiplier", multiplier_certificate, pb, V, False,
                   faces=False, failures=pb.failures)
    if mult is not None and mult.sos.margin > 0:
        return Claim(PD, statement, True, mult, method="sum of squares with a multiplier",
                     note=f"m V >= {mult.sos.margin} |x - x_eq|^2 with m > 0")
    return Claim(PD, statement, None, note="no certificate and no counterexample found")


def _local_hint(zs: ZeroSet, pb: Problem) -> str:
    """When every other zero of V is an isolated point: how far the nearest one is."""
    others = [b for b in zs.branches if not (b.is_point() and b.contains(pb.eq))]
    if not others or any(not b.is_point() for b in others):
        return ""
    dist = min(sp.sqrt(sum((b.solution[s] - pb.eq[s]) ** 2 for s in pb.states))
               for b in others)
    return (f"; V is positive definite near the equilibrium: its nearest other zero is at "
            f"distance {sp.sstr(sp.simplify(dist))}, so a region inside that ball proves it")


def vdot_sign_claim(pb: Problem, seed: int = 0) -> Claim:
    """V-dot <= 0 on the domain."""
    statement = f"V-dot <= 0 on {pb.domain.description}"
    if pb.identically_zero:
        return Claim(SIGN, statement, True, Identity(pb.vdot_raw, 0),
                     method="identity (V-dot = 0: V is conserved)")
    split = _term_split(pb, pb.vdot, Sign.NONPOSITIVE, True)
    if split is not None:
        return Claim(SIGN, statement, True, ByTerms(split), method="terms")
    cases = _cases(pb, pb.vdot, Sign.NONPOSITIVE)
    if cases is not None:
        return Claim(SIGN, statement, True, ByCases(pb.vdot, Sign.NONPOSITIVE, cases),
                     method="case split")
    quad = attempt("V-dot <= 0 as a quadratic form", _quadratic, pb, pb.vdot, Sign.NEGATIVE,
                   failures=pb.failures)
    if quad is not None:
        return Claim(SIGN, statement, True, quad, method="quadratic form (LDL^T)",
                     extra={"strict": True})
    gram = attempt("V-dot <= 0 by a sum of squares", _gram, pb, pb.vdot, True, margin="auto",
                   deadline=None, failures=pb.failures)
    if gram is not None:
        return Claim(SIGN, statement, True, gram, method="sum of squares",
                     extra={"strict": gram.sos.margin > 0})
    box = attempt("V-dot <= 0 by interval boxes", _box, pb, pb.vdot, False, None,
                  failures=pb.failures)
    if box is not None:
        return Claim(SIGN, statement, True, box, method="interval branch and bound",
                     extra={"strict": True})
    cex = attempt("a point where V-dot > 0", search_positive, pb.vdot, pb.vdot_raw, pb.states,
                  pb.parameters, pb.eq, pb.domain, quantity="vdot", seed=seed,
                  failures=pb.failures)
    if cex is not None:
        return Claim(SIGN, statement, False, cex, method="counterexample",
                     note=f"V-dot > 0 at {dict(cex.state)}, {cex.radius:.3g} from the "
                     "equilibrium")
    mult = attempt("V-dot <= 0 with a positive multiplier", multiplier_certificate, pb,
                   pb.vdot, True, faces=True, failures=pb.failures)
    if mult is not None:
        return Claim(SIGN, statement, True, mult, method="sum of squares with a multiplier",
                     extra={"strict": mult.sos.margin > 0 and bool(mult.sos.strict)})
    return Claim(SIGN, statement, None, note="no certificate and no counterexample found")


def _vdot_equations(pb: Problem, sign: Claim) -> tuple[sp.Expr, ...] | None:
    """Equations whose common zeros are exactly {V-dot = 0} (given the sign certificate)."""
    cert = sign.certificate
    if isinstance(cert, Identity):
        return ()
    if isinstance(cert, ByTerms):
        return cert.split.terms
    if isinstance(cert, (ByGram, ByMultiplier)) and cert.sos.margin == 0 and \
            len(cert.sos.blocks) == 1:
        from ._gram import zero_generators   # for a multiplier: the zeros of m * V-dot
        return tuple(zero_generators(cert.sos))
    return None


def _vdot_zero_set(pb: Problem, sign: Claim) -> ZeroSet | None:
    """The zero set of V-dot as the sign certificate gives it (its equations, or for a
    case split the pieces' terms), or None."""
    if "vdot zero set" in sign.extra:      # solved once for definiteness and LaSalle
        return sign.extra["vdot zero set"]
    cert = sign.certificate
    zs: ZeroSet | None
    if isinstance(cert, ByCases):
        zs = cases_zero_set(cert.target, cert.tree, pb.states, pb.domain, center=pb.eq)
    else:
        eqs = _vdot_equations(pb, sign)
        zs = None if eqs is None else _zero_set_of(eqs, pb)
    sign.extra["vdot zero set"] = zs
    return zs


def vdot_definite_claim(pb: Problem, sign: Claim) -> Claim:
    """V-dot < 0 on the domain away from the equilibrium."""
    statement = f"V-dot < 0 on {pb.domain.description} except at the equilibrium"
    if sign.extra.get("strict"):
        return Claim(DEF, statement, True, sign.certificate, method=sign.method)
    zs = _vdot_zero_set(pb, sign)
    if zs is None:
        return Claim(DEF, statement, None, note="the zero set of V-dot is not available")
    only = _only_equilibrium(zs, pb)
    if only:
        return Claim(DEF, statement, True, ByZeroSet(sign.certificate, zs),
                     method="zero set of V-dot")
    zp = _zero_point(zs, pb, pb.vdot_raw) if only is False else None
    if only is None and not pb.identically_zero:
        gram = attempt("V-dot < 0 by a sum of squares with a margin", _gram, pb, pb.vdot, True,
                       margin="auto", deadline=None, failures=pb.failures)
        if gram is not None and gram.sos.margin > 0:
            scaled = "" if gram.denominator == 1 else f" * ({sp.sstr(gram.denominator)})"
            return Claim(DEF, statement, True, gram, method="sum of squares with a margin",
                         note=f"-V-dot{scaled} >= {gram.sos.margin} |x - x_eq|^2")
    note = ("V-dot vanishes at " + str(dict(zp.point))) if zp else "undecided"
    return Claim(DEF, statement, False if zp else None, zp, method="zero set of V-dot",
                 note=note)


def lasalle_claim(pb: Problem, sign: Claim) -> Claim:
    """The largest invariant set in {V-dot = 0}: the equilibrium alone, or not."""
    if pb.system.is_discrete:
        local = attempt("Delta V < 0 near the equilibrium", local_decrease, pb,
                        lambda q: _gram(q, q.vdot, True, margin="auto", deadline=None),
                        failures=pb.failures)
        if local is not None:
            return Claim(LASALLE, "Delta V < 0 near the equilibrium except there", True,
                         local, method="strict decrease near the equilibrium",
                         note=f"Delta V < 0 on 0 < |x - x_eq| <= {sp.sstr(local.radius)}")
        return Claim(LASALLE, "the largest invariant set in {Delta V = 0} is the equilibrium",
                     None, note="a discrete-time model: the invariant set of its update in "
                     "{Delta V = 0} is not computed (LaSalle's flow argument is for "
                     "continuous time); Delta V < 0 away from x_eq decides alone")
    zs = _vdot_zero_set(pb, sign)
    if zs is None:
        return Claim(LASALLE, "the largest invariant set in {V-dot = 0} is the equilibrium",
                     None, note="the zero set of V-dot is not available")
    la = largest_invariant_set(pb.field, pb.states, zs, pb.eq, pb.domain)
    if la.asymptotically_stable is None:
        return _beyond_lasalle(pb, la)
    if la.asymptotically_stable is False:
        fam = next(b for b in la.branches if b.kind == "family-through-equilibrium").branch
        family = InvariantFamily(tuple(fam.solution.items()), fam.free)
        return Claim(NOT_AS, "solutions with constant V > 0 pass arbitrarily close to the "
                     "equilibrium", True, family, method="LaSalle (invariant family)",
                     note=f"invariant set {sp.sstr(la.invariant_set)}",
                     extra={"lasalle": la})
    return Claim(LASALLE, "the largest invariant set in {V-dot = 0} is the equilibrium",
                 la.asymptotically_stable, la if la.asymptotically_stable else None,
                 method="LaSalle (exact)", note="; ".join(la.steps[-3:]),
                 extra={"source": sign.certificate, "lasalle": la})


def _beyond_lasalle(pb: Problem, la) -> Claim:
    """LaSalle undecided: an invariant coordinate family through x_eq (not asymptotically
    stable), or V-dot < 0 on a ball about x_eq except there (asymptotically stable)."""
    family = coordinate_family(pb)
    if family is not None:
        return Claim(NOT_AS, "solutions with constant V > 0 pass arbitrarily close to the "
                     "equilibrium", True, family, method="invariant coordinate family",
                     note="V-dot = 0 on " + ", ".join(f"{s} = {sp.sstr(v)}"
                                                     for s, v in family.solution))
    local = attempt("V-dot < 0 near the equilibrium", local_decrease, pb,
                    lambda q: _gram(q, q.vdot, True, margin="auto", deadline=None),
                    failures=pb.failures)
    if local is not None:
        return Claim(LASALLE, "the largest invariant set in {V-dot = 0} is the equilibrium",
                     True, local, method="strict decrease near the equilibrium",
                     note=f"V-dot < 0 on 0 < |x - x_eq| <= {sp.sstr(local.radius)}")
    return Claim(LASALLE, "the largest invariant set in {V-dot = 0} is the equilibrium",
                 None, None, method="LaSalle (exact)", note="; ".join(la.steps[-3:]))
