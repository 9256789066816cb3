"""The library of sign facts: each rule stated where it is defined, with its exact check.

A :class:`SignFact` says "``expr`` has sign ``sign`` on the domain, by rule ``rule``",
with the sub-facts it rests on (``parts``). The search (:mod:`flatctl.verify._sign_search`)
proposes facts; the checker (:func:`check_fact`) accepts one only when the rule's own
verifier below confirms it from the expression, the parts (checked recursively) and the
domain -- never from the search's word. A rule that does not apply answers False.

Rules (the statement each verifier checks):

==================  ===========================================================================
``number``          a real constant: its sign by exact comparison (sympy evaluates constants
                    such as pi/2 - 1 to guaranteed digits)
``assumption``      a symbol declared positive / nonnegative (sympy assumptions)
``bounds``          a symbol whose domain interval [lo, hi] lies in [0, oo) or (-oo, 0]
``constraint``      an expression identical to a domain constraint g >= 0 (or g > 0), or to -g
``affine-constraint``  a*g + b exactly, g a domain constraint, a and b numbers whose signs fix
                    the sign (r**2 - 2 = -(1 - r**2) - 1 < 0 on the unit ball)
``even-power``      b**(2k) >= 0; > 0 when the part proves b != 0
``power``           b**k (k an integer): the sign of b to that power (b != 0 when k < 0)
``root``            b**(p/q) with b >= 0 (> 0 when b > 0)
``exp``, ``cosh``   exp(u) > 0, cosh(u) > 0 for real u
``abs``             |u| >= 0
``cos-shift``       a + c*cos(u) >= 0 and a + c*sin(u) >= 0 when a >= |c| (> 0 when a > |c|);
                    e.g. 1 - cos(u) >= 0
``odd-sector``      u*g(u) >= 0 for g odd and nondecreasing: tanh, atan, sinh, asinh, erf,
                    sign, sat(u, L) = min(max(u, -L), L) with L > 0, and sin(u) while
                    |u| <= pi on the domain
``product``         the product of the parts' signs (parts multiply to expr exactly)
``sum``             parts of one sign add to that sign (parts add to expr exactly)
``interval``        rigorous interval arithmetic over the domain box (all symbols bounded)
``monotone``,       monotone and convex functions (ln(1 + u) has the sign of u, s - 1 - ln s
``sector``,         >= 0, e^u - 1 - u >= 0, ...): stated and verified in
``log-convex``,     :mod:`flatctl.verify._monotone`
``exp-convex``
==================  ===========================================================================
"""

from __future__ import annotations

from collections.abc import Callable
from functools import lru_cache

import sympy as sp


__all__ = ["RULES", "Domain", "Sign", "SignFact", "check_fact", "sat_argument"]


from ._fact_types import Domain, Sign, SignFact, _combine_product, _same, _sign_of_number
from ._monotone import VERIFIERS as _MONOTONE_VERIFIERS


def sat_argument(g: sp.Expr) -> tuple[sp.Expr, sp.Expr] | None:
    """(u, L) when ``g`` is the saturation min(max(u, -L), L) (either nesting), else None."""
    for outer, inner_t, sgn in ((sp.Min, sp.Max, 1), (sp.Max, sp.Min, -1)):
        if isinstance(g, outer) and len(g.args) == 2:
            for a, b in (g.args, g.args[::-1]):
                if isinstance(b, inner_t) and len(b.args) == 2:
                    for u, m in (b.args, b.args[::-1]):
                        if sgn == 1 and _same(m, -a):
                            return u, a
                        if sgn == -1 and _same(a, -m):
                            return u, m
    return None


_ODD_NONDECREASING = (sp.tanh, sp.atan, sp.sinh, sp.asinh, sp.erf, sp.sign)


def _sector_pair(expr: sp.Expr, domain: Domain) -> bool:
    """``expr`` is u*g(u) with g odd and nondecreasing (on the domain for sin)."""
    if not isinstance(expr, sp.Mul) or len(expr.args) != 2:
        return False
    for u, g in (expr.args, expr.args[::-1]):
        if isinstance(g, _ODD_NONDECREASING) and _same(g.args[0], u):
            return True
        sat = sat_argument(g)
        if sat is not None and _same(sat[0], u) and _strictly_positive_constant(sat[1]):
            return True
        if isinstance(g, sp.sin) and _same(g.args[0], u) and _within_pi(u, domain):
            return True
    return False


def _strictly_positive_constant(L: sp.Expr) -> bool:
    if L.free_symbols:
        return bool(L.is_positive)
    return _sign_of_number(L) == Sign.POSITIVE


def _within_pi(u: sp.Expr, domain: Domain) -> bool:
    if not domain.bounded(u.free_symbols):
        return False
    rng = _enclosure(u, domain)
    if rng is None:
        return False
    lo, hi = rng
    return bool(lo >= -sp.pi) and bool(hi <= sp.pi)


def _enclosure(expr: sp.Expr, domain: Domain) -> tuple[sp.Rational, sp.Rational] | None:
    """Exact rational bounds of ``expr`` over the domain box (rigorous interval
    arithmetic, :mod:`flatctl.verify._interval`), or None."""
    from ._interval import interval_eval, mpf_to_fraction
    box = domain.box(expr.free_symbols)
    try:
        rng = interval_eval(expr, box)
    except (ValueError, TypeError, ArithmeticError):
        return None
    if rng is None:
        return None
    lo, hi = (mpf_to_fraction(v._mpi_[0]) for v in rng)
    return sp.Rational(lo.numerator, lo.denominator), sp.Rational(hi.numerator, hi.denominator)


def _cos_shift(expr: sp.Expr) -> Sign | None:
    """Sign of a + c*cos(u) (or sin) when a >= |c|, else None."""
    if not isinstance(expr, sp.Add) or len(expr.args) != 2:
        return None
    for a, term in (expr.args, expr.args[::-1]):
        c, rest = term.as_coeff_Mul()
        if isinstance(rest, (sp.cos, sp.sin)) and _sign_of_number(a) is not None:
            margin = a - abs(c)
            s = _sign_of_number(margin)
            if s == Sign.POSITIVE:
                return Sign.POSITIVE
            if s == Sign.ZERO:
                return Sign.NONNEGATIVE
    return None


# ---------------------------------------------------------------- the rules' verifiers
Verifier = Callable[[SignFact, Domain], bool]


def _v_number(f: SignFact, d: Domain) -> bool:
    return _sign_of_number(f.expr) == f.sign


def _v_assumption(f: SignFact, d: Domain) -> bool:
    e = f.expr
    if not isinstance(e, sp.Symbol):
        return False
    known = {Sign.POSITIVE: e.is_positive, Sign.NONNEGATIVE: e.is_nonnegative,
             Sign.NEGATIVE: e.is_negative, Sign.NONPOSITIVE: e.is_nonpositive}
    return bool(known.get(f.sign))


def _v_bounds(f: SignFact, d: Domain) -> bool:
    if not isinstance(f.expr, sp.Symbol):
        return False
    lo, hi = d.interval(f.expr)
    return {Sign.POSITIVE: lo.is_finite and bool(lo > 0), Sign.NONNEGATIVE: bool(lo >= 0),
            Sign.NEGATIVE: hi.is_finite and bool(hi < 0),
            Sign.NONPOSITIVE: bool(hi <= 0)}.get(f.sign, False)


def _v_constraint(f: SignFact, d: Domain) -> bool:
    e = f.expr
    if f.sign == Sign.NONNEGATIVE:
        return any(_same(e, g) for g in (*d.constraints, *d.strict))
    if f.sign == Sign.POSITIVE:
        return any(_same(e, g) for g in d.strict)
    if f.sign == Sign.NONPOSITIVE:
        return any(_same(-e, g) for g in (*d.constraints, *d.strict))
    if f.sign == Sign.NEGATIVE:
        return any(_same(-e, g) for g in d.strict)
    return False


def affine_in_constraint(e: sp.Expr, g: sp.Expr, symbols) -> tuple[sp.Expr, sp.Expr] | None:
    """(a, b) numbers with e == a*g + b identically (polynomials in ``symbols``), or None."""
    return _affine_in_constraint(e, g, tuple(symbols))


@lru_cache(maxsize=4096)
def _affine_in_constraint(e: sp.Expr, g: sp.Expr, symbols) -> tuple[sp.Expr, sp.Expr] | None:
    a = sp.Dummy("a")
    try:
        poly = sp.Poly(sp.expand(e - a * g), *symbols)
    except sp.PolynomialError:
        return None
    eqs = [c for m, c in poly.terms() if any(m)]
    if not eqs:
        return None
    sol = sp.solve(eqs, a, dict=True)
    if len(sol) != 1 or a not in sol[0]:
        return None
    coef = sol[0][a]
    const = sp.expand(e - coef * g)
    if not (coef.is_number and const.is_number) or const.free_symbols:
        return None
    return coef, const


def _v_affine_constraint(f: SignFact, d: Domain) -> bool:
    """e == a*g + b with g >= 0 (or > 0) a domain constraint and a, b numbers of signs that
    fix the sign of e (e.g. r**2 - 2 = -(1 - r**2) - 1 < 0 on the unit ball)."""
    syms = sorted(f.expr.free_symbols, key=str)
    for g in (*d.constraints, *d.strict):
        got = affine_in_constraint(f.expr, g, syms)
        if got is None:
            continue
        a, b = got
        strict_g = g in d.strict
        if a == 0:
            continue
        up = bool(a > 0)  # e increases with g >= 0: e >= b
        bound = _sign_of_number(b)
        if up:
            s = Sign.POSITIVE if (bound == Sign.POSITIVE or (bound == Sign.ZERO and strict_g)) \
                else Sign.NONNEGATIVE if bound == Sign.ZERO else None
        else:
            s = Sign.NEGATIVE if (bound == Sign.NEGATIVE or (bound == Sign.ZERO and strict_g)) \
                else Sign.NONPOSITIVE if bound == Sign.ZERO else None
        if s is not None and s.implies(f.sign):
            return True
    return False


def _v_even_power(f: SignFact, d: Domain) -> bool:
    e = f.expr
    if not (e.is_Pow and e.exp.is_Integer and e.exp > 0 and e.exp % 2 == 0):
        return False
    if f.sign == Sign.NONNEGATIVE:
        return bool(e.base.is_real is not False)
    if f.sign == Sign.POSITIVE and len(f.parts) == 1:
        p = f.parts[0]
        return p.expr == e.base and p.sign.strict and check_fact(p, d)
    return False


def _v_power(f: SignFact, d: Domain) -> bool:
    e = f.expr
    if not (e.is_Pow and e.exp.is_Integer) or len(f.parts) != 1:
        return False
    p = f.parts[0]
    if p.expr != e.base or not check_fact(p, d):
        return False
    k = int(e.exp)
    if k < 0 and not p.sign.strict:
        return False
    return _combine_product([p.sign] * abs(k)) == f.sign


def _v_root(f: SignFact, d: Domain) -> bool:
    e = f.expr
    if not (e.is_Pow and e.exp.is_Rational and not e.exp.is_Integer) or len(f.parts) != 1:
        return False
    p = f.parts[0]
    if p.expr != e.base or not p.sign.nonneg or not check_fact(p, d):
        return False
    want = Sign.POSITIVE if p.sign == Sign.POSITIVE else Sign.NONNEGATIVE
    return f.sign in (want, Sign.NONNEGATIVE) and (e.exp > 0 or p.sign.strict)


def _v_exp(f: SignFact, d: Domain) -> bool:
    return (isinstance(f.expr, (sp.exp, sp.cosh)) and f.expr.args[0].is_real is not False
            and f.sign in (Sign.POSITIVE, Sign.NONNEGATIVE))


def _v_abs(f: SignFact, d: Domain) -> bool:
    return isinstance(f.expr, sp.Abs) and f.sign == Sign.NONNEGATIVE


def _v_cos_shift(f: SignFact, d: Domain) -> bool:
    s = _cos_shift(f.expr)
    return s is not None and s.implies(f.sign)


def _v_odd_sector(f: SignFact, d: Domain) -> bool:
    return f.sign == Sign.NONNEGATIVE and _sector_pair(f.expr, d)


def _v_product(f: SignFact, d: Domain) -> bool:
    if not f.parts or not _same(sp.Mul(*[p.expr for p in f.parts]), f.expr):
        return False
    if not all(check_fact(p, d) for p in f.parts):
        return False
    return _combine_product([p.sign for p in f.parts]).implies(f.sign)


def _v_sum(f: SignFact, d: Domain) -> bool:
    if not f.parts or not _same(sp.Add(*[p.expr for p in f.parts]), f.expr):
        return False
    if not all(check_fact(p, d) for p in f.parts):
        return False
    signs = [p.sign for p in f.parts]
    if all(s.nonneg for s in signs):
        got = Sign.POSITIVE if any(s == Sign.POSITIVE for s in signs) else Sign.NONNEGATIVE
    elif all(s.nonpos for s in signs):
        got = Sign.NEGATIVE if any(s == Sign.NEGATIVE for s in signs) else Sign.NONPOSITIVE
    else:
        return False
    return got.implies(f.sign)


def _v_interval(f: SignFact, d: Domain) -> bool:
    syms = f.expr.free_symbols
    if not d.bounded(syms):
        return False
    rng = _enclosure(f.expr, d)
    if rng is None:
        return False
    lo, hi = rng
    return {Sign.POSITIVE: bool(lo > 0), Sign.NONNEGATIVE: bool(lo >= 0),
            Sign.NEGATIVE: bool(hi < 0), Sign.NONPOSITIVE: bool(hi <= 0)}.get(f.sign, False)


#: rule name -> its verifier (the statements are in the module docstring).
RULES: dict[str, Verifier] = {
    "number": _v_number, "assumption": _v_assumption, "bounds": _v_bounds,
    "constraint": _v_constraint, "affine-constraint": _v_affine_constraint,
    "even-power": _v_even_power, "power": _v_power,
    "root": _v_root, "exp": _v_exp, "cosh": _v_exp, "abs": _v_abs, "cos-shift": _v_cos_shift,
    "odd-sector": _v_odd_sector, "product": _v_product, "sum": _v_sum, "interval": _v_interval,
}


def _with_checker(verify) -> Verifier:
    return lambda f, d: verify(f, d, check_fact)


RULES.update({name: _with_checker(v) for name, v in _MONOTONE_VERIFIERS.items()})


def check_fact(fact: SignFact, domain: Domain) -> bool:
    """The checker's verdict on one fact (recursively on its parts): True only when the
    named rule confirms it exactly."""
    verifier = RULES.get(fact.rule)
    try:
        return bool(verifier is not None and verifier(fact, domain))
    except (TypeError, ValueError, AttributeError, RecursionError):  # undecidable: refuse
        return False
