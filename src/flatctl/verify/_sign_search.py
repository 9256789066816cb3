"""The search for sign facts: propose a :class:`~flatctl.verify._facts.SignFact` for a term.

Only proposes; :func:`flatctl.verify._facts.check_fact` decides. A product is signed from
its factors, pairing u with g(u) first (the sector facts u*tanh(u) >= 0, ...); a sum from
its terms when they share a sign; a few shapes by their own rules (a + c cos u,
even powers, exp, |u|); otherwise by interval arithmetic when the domain bounds every
symbol. Returns None when nothing applies: the sign is then unknown.
"""

from __future__ import annotations

import sympy as sp

from ..symbolic import as_sympy
from ._facts import Domain, Sign, SignFact, _combine_product, _cos_shift, _sector_pair, \
    _sign_of_number, check_fact
from ._monotone import convex_form, monotone_forms, sector_kernels

__all__ = ["find_fact", "find_fact_with_sign", "group_at_minimum", "group_by_symbols"]


def _constraint_fact(e: sp.Expr, domain: Domain) -> SignFact | None:
    """e is a domain constraint, its negative, or affine in one with a fixed sign."""
    for sign in (Sign.POSITIVE, Sign.NEGATIVE, Sign.NONNEGATIVE, Sign.NONPOSITIVE):
        for rule in ("constraint", "affine-constraint"):
            fact = SignFact(e, sign, rule)
            if (domain.constraints or domain.strict) and check_fact(fact, domain):
                return fact
    return None


def _symbol_fact(s: sp.Symbol, domain: Domain) -> SignFact | None:
    strict = _constraint_fact(s, domain)
    if strict is not None and strict.sign.strict:
        return strict
    for sign, test in ((Sign.POSITIVE, s.is_positive), (Sign.NONNEGATIVE, s.is_nonnegative),
                       (Sign.NEGATIVE, s.is_negative), (Sign.NONPOSITIVE, s.is_nonpositive)):
        if test:
            return SignFact(s, sign, "assumption")
    for sign in (Sign.POSITIVE, Sign.NONNEGATIVE, Sign.NEGATIVE, Sign.NONPOSITIVE):
        fact = SignFact(s, sign, "bounds")
        if check_fact(fact, domain):
            return fact
    return None


def _pow_fact(e: sp.Pow, domain: Domain) -> SignFact | None:
    base, k = e.base, e.exp
    part = find_fact(base, domain)
    if k.is_Integer and k > 0 and k % 2 == 0:
        if part is not None and part.sign.strict:
            return SignFact(e, Sign.POSITIVE, "even-power", (part,))
        return SignFact(e, Sign.NONNEGATIVE, "even-power")
    if part is None:
        return None
    if k.is_Integer:
        if k < 0 and not part.sign.strict:
            return None
        return SignFact(e, _combine_product([part.sign] * abs(int(k))), "power", (part,))
    if k.is_Rational and part.sign.nonneg:
        return SignFact(e, Sign.POSITIVE if part.sign == Sign.POSITIVE else Sign.NONNEGATIVE,
                        "root", (part,))
    return None


def _mul_fact(e: sp.Mul, domain: Domain) -> SignFact | None:
    factors = list(e.args)
    parts: list[SignFact] = []
    used: set[int] = set()
    for i, u in enumerate(factors):  # sector pairs u*g(u) first
        for j, g in enumerate(factors):
            if i != j and i not in used and j not in used and _sector_pair(sp.Mul(u, g),
                                                                           domain):
                parts.append(SignFact(sp.Mul(u, g), Sign.NONNEGATIVE, "odd-sector"))
                used |= {i, j}
    for i, u in enumerate(factors):  # then u*h(w) with h(w) - h(w0) of the sign of u
        for j, g in enumerate(factors):
            if i < j and i not in used and j not in used:
                fact = _monotone_sector(u, g, domain)
                if fact is not None:
                    parts.append(fact)
                    used |= {i, j}
    for i, f in enumerate(factors):
        if i in used:
            continue
        fact = find_fact(f, domain)
        if fact is None:
            return None
        parts.append(fact)
    return SignFact(e, _combine_product([p.sign for p in parts]), "product", tuple(parts))


def _add_fact(e: sp.Add, domain: Domain) -> SignFact | None:
    shifted = _cos_shift(e)
    if shifted is not None:
        return SignFact(e, shifted, "cos-shift")
    parts = [find_fact(t, domain) for t in e.args]
    if all(p is not None for p in parts):
        signs = [p.sign for p in parts if p is not None]
        if all(s.nonneg for s in signs):
            s = Sign.POSITIVE if Sign.POSITIVE in signs else Sign.NONNEGATIVE
            return SignFact(e, s, "sum", tuple(p for p in parts if p is not None))
        if all(s.nonpos for s in signs):
            s = Sign.NEGATIVE if Sign.NEGATIVE in signs else Sign.NONPOSITIVE
            return SignFact(e, s, "sum", tuple(p for p in parts if p is not None))
    curved = _monotone_fact(e, domain) or _convex_fact(e, domain)
    if curved is not None:
        return curved
    factored = sp.factor(e)
    if isinstance(factored, sp.Mul) and factored != e:
        fact = _mul_fact(factored, domain)
        if fact is not None:
            return SignFact(e, fact.sign, "product", fact.parts)
    return _constraint_fact(e, domain)


# ---------------------------------------------------------------- monotone and convex
def _domain_parts(form, domain: Domain) -> tuple[SignFact, ...] | None:
    """The facts the form's domain needs (w > 0 for log, w >= 0 for a root; none for the
    others), or None when they are not shown."""
    if form.needs is None:
        return ()
    fact = find_fact_with_sign(form.inner, form.needs, domain)
    return None if fact is None else (fact,)


def _monotone_fact(e: sp.Expr, domain: Domain) -> SignFact | None:
    """e = c*(h(w) - h(w0)) signed like c*(w - w0) (rule ``monotone``)."""
    for form in monotone_forms(e):
        need = _domain_parts(form, domain)
        kernel = find_fact(form.kernel, domain)
        c_sign = _sign_of_number(form.coefficient)
        if need is None or kernel is None or c_sign is None:
            continue
        return SignFact(e, _combine_product([c_sign, kernel.sign]), "monotone",
                        (kernel, *need))
    return None


def _monotone_sector(u: sp.Expr, g: sp.Expr, domain: Domain) -> SignFact | None:
    """u*g >= 0 (or <= 0) when u and g have the sign of one d (rule ``sector``)."""
    for sign, forms in sector_kernels(u, g):
        needs = [_domain_parts(f, domain) for f in forms]
        if any(n is None for n in needs):
            continue
        parts = tuple(p for n in needs if n is not None for p in n)
        return SignFact(sp.Mul(u, g), Sign.NONNEGATIVE if sign > 0 else Sign.NONPOSITIVE,
                        "sector", parts)
    return None


def _convex_fact(e: sp.Expr, domain: Domain) -> SignFact | None:
    """a*w - b*log(w) + k or c*exp(u) - a*u + k above its minimum (``log-convex``,
    ``exp-convex``)."""
    form = convex_form(e)
    if form is None:
        return None
    m = _sign_of_number(form.minimum)
    sign = {Sign.POSITIVE: Sign.POSITIVE, Sign.ZERO: Sign.NONNEGATIVE}.get(m) if m else None
    if sign is None:
        return None
    if form.kind == "exp":
        return SignFact(e, sign, "exp-convex")
    part = find_fact_with_sign(form.inner, Sign.POSITIVE, domain)
    return None if part is None else SignFact(e, sign, "log-convex", (part,))


def _interval_fact(e: sp.Expr, domain: Domain) -> SignFact | None:
    if not e.free_symbols or not domain.bounded(e.free_symbols):
        return None
    for sign in (Sign.POSITIVE, Sign.NEGATIVE, Sign.NONNEGATIVE, Sign.NONPOSITIVE):
        fact = SignFact(e, sign, "interval")
        if check_fact(fact, domain):
            return fact
    return None


def find_fact(e: sp.Expr, domain: Domain) -> SignFact | None:
    """A proposed sign fact for ``e`` on ``domain``, or None (sign unknown)."""
    e = as_sympy(e)
    s = _sign_of_number(e)
    if s is not None:
        return SignFact(e, s, "number")
    fact: SignFact | None = None
    if isinstance(e, sp.Symbol):
        fact = _symbol_fact(e, domain)
    elif e.is_Pow:
        fact = _pow_fact(e, domain)
    elif isinstance(e, (sp.exp, sp.cosh)) and e.args[0].is_real is not False:
        fact = SignFact(e, Sign.POSITIVE, type(e).__name__)
    elif isinstance(e, sp.Abs):
        fact = SignFact(e, Sign.NONNEGATIVE, "abs")
    elif isinstance(e, (sp.log, sp.atan, sp.tanh, sp.sinh, sp.asinh, sp.erf)):
        fact = _monotone_fact(e, domain)
    elif isinstance(e, sp.Mul):
        fact = _mul_fact(e, domain)
    elif isinstance(e, sp.Add):
        fact = _add_fact(e, domain)
    if (fact is None or not fact.sign.strict) and not isinstance(e, sp.Symbol) \
            and e.free_symbols:
        constrained = _constraint_fact(e, domain)
        if constrained is not None and (fact is None or constrained.sign.strict):
            fact = constrained
    if fact is None or not fact.sign.strict:
        better = _interval_fact(e, domain) if fact is None or e.free_symbols else None
        if better is not None and (fact is None or better.sign.strict):
            return better
    return fact


def find_fact_with_sign(e: sp.Expr, want: Sign, domain: Domain) -> SignFact | None:
    """A fact for ``e`` at least as strong as ``want`` (e.g. ``<= 0``), or None."""
    fact = find_fact(e, domain)
    return fact if fact is not None and fact.sign.implies(want) else None


def _groups(expr: sp.Expr, symbols) -> tuple[list[sp.Expr], sp.Expr]:
    """The terms of ``expr`` summed by the ``symbols`` they use, and the constant terms."""
    groups: dict[frozenset, sp.Expr] = {}
    constants: sp.Expr = sp.Integer(0)
    for t in sp.Add.make_args(expr):
        key = frozenset(t.free_symbols & set(symbols))
        if key:
            groups[key] = groups.get(key, sp.Integer(0)) + t
        else:
            constants += t
    return list(groups.values()), constants


def _merge_constants(out: list[sp.Expr], constants: sp.Expr,
                     domain: Domain) -> tuple[sp.Expr, ...]:
    """The constant terms join the first group whose sign they change to a signed one."""
    if constants != 0:
        best = None
        for i, g in enumerate(out):
            alone, merged = find_fact(g, domain), find_fact(g + constants, domain)
            if merged is None:
                continue
            # best: a group without a sign, or whose sign direction the constant flips
            rank = 0 if alone is None or alone.sign.nonpos != merged.sign.nonpos else 1
            if best is None or rank < best[0]:
                best = (rank, i)
        if best is not None:
            out[best[1]] = out[best[1]] + constants
        else:
            out.append(constants)
    return tuple(out)


def group_by_symbols(expr: sp.Expr, symbols, domain: Domain) -> tuple[sp.Expr, ...]:
    """The terms of ``expr`` summed by the ``symbols`` they use; the constant terms join
    the first group whose sign they change to a signed one (1 and -cos(x) give 1 - cos(x))."""
    out, constants = _groups(expr, symbols)
    return _merge_constants(out, constants, domain)


def group_at_minimum(expr: sp.Expr, symbols, domain: Domain) -> tuple[sp.Expr, ...] | None:
    """Like :func:`group_by_symbols`, with every convex group (a*w - b*log(w), c*exp(u) -
    a*u; :mod:`._monotone`) shifted down to its minimum value 0, the shifts moved to the
    constant terms: x - ln x + y - ln y - 2 gives (x - 1 - ln x, y - 1 - ln y). None when
    no group is convex."""
    out, constants = _groups(expr, symbols)
    shifted = False
    for i, g in enumerate(out):
        form = convex_form(g)
        if form is not None and form.minimum.is_number and form.minimum != 0:
            out[i] = g - form.minimum
            constants += form.minimum
            shifted = True
    if not shifted:
        return None
    return _merge_constants(out, sp.nsimplify(constants) if constants.is_Float
                            else sp.simplify(constants), domain)
