"""Monotone and convex functions: sign rules with their exact verifiers, and their zeros.

A strictly increasing h gives every expression ``c*(h(w) - h(w0))`` the sign of
``c*(w - w0)``, zero exactly where w = w0; a convex one is bounded below by its value at
its minimum, attained there only. These are the facts behind ln(1 + u) having the sign of
u (u > -1), ln(1 + x^2) > 0 off x = 0, sqrt(1 + u) - 1 having the sign of u, e^u = 1 only
at u = 0, s - 1 - ln s >= 0 (= 0 only at s = 1) and e^u - 1 - u >= 0 (= 0 only at u = 0).

Rules (the statement each verifier checks from the expression and its parts):

================  ===========================================================================
``monotone``      e == c*h(w) + k exactly, c and k numbers, c != 0, h strictly increasing on
                  its real domain: log (w > 0, shown by a part), w**r with r > 0 a
                  non-integer rational (w >= 0, a part), exp, atan, tanh, sinh, asinh, erf (w
                  real); w0 the number with h(w0) = -k/c. Then e has the sign of c*(w - w0):
                  the first part signs d = w - w0 (expanded)
``sector``        e == A*B exactly where A and B each have the sign of one d: A is a number
                  times d, or a monotone expression whose d is a number times d (the domain
                  parts of its log or root are given): e >= 0 when the numbers' signs agree
                  (u*ln(1 + u) >= 0 on u > -1), <= 0 when they differ
``log-convex``    e == a*w - b*log(w) + k exactly, a and b positive numbers, w > 0 (a part):
                  e >= m = b - b*log(b/a) + k, with equality only at a*w = b; e > 0 when
                  m > 0, e >= 0 when m = 0 (w - 1 - ln w >= 0)
``exp-convex``    e == c*exp(u) - a*u + k exactly, c and a positive numbers, u real:
                  e >= m = a - a*log(a/c) + k, with equality only at u = log(a/c)
================  ===========================================================================

Zeros (steps of :mod:`flatctl.verify._zero_sets`, replayed by the checker): a monotone e
vanishes exactly where its d does (``monotone-zero``: log(w) = 0 iff w = 1 for real w,
e^u = 1 iff u = 0, ...); a convex one with m = 0 exactly where a*w - b (resp.
u - log(a/c)) does (``convex-zero``).

The parsers here are the rules' statements, read by both the search
(:mod:`flatctl.verify._sign_search`) and the checker; the verifiers receive the checker's
``check`` for the parts.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import sympy as sp

from ._fact_types import Domain, Sign, SignFact, _combine_product, _same, _sign_of_number

__all__ = ["VERIFIERS", "ConvexForm", "MonotoneForm", "convex_form", "monotone_forms",
           "sector_kernels", "zero_kernel", "zero_kernel_ok"]

Check = Callable[[SignFact, Domain], bool]

#: Strictly increasing on the whole real line (for a real argument).
_INCREASING_ON_R = (sp.exp, sp.atan, sp.tanh, sp.sinh, sp.asinh, sp.erf)
_INVERSE = {sp.exp: sp.log, sp.atan: sp.tan, sp.tanh: sp.atanh, sp.sinh: sp.asinh,
            sp.asinh: sp.sinh, sp.erf: sp.erfinv, sp.log: sp.exp}


@dataclass(frozen=True)
class MonotoneForm:
    """``e == c*h(w) + k``: ``atom`` = h(w), ``inner`` = w, ``level`` = w0 with
    c*h(w0) + k = 0, ``needs`` the sign w must have (> 0 for log, >= 0 for a root)."""

    coefficient: sp.Expr
    atom: sp.Expr
    inner: sp.Expr
    level: sp.Expr
    needs: Sign | None

    @property
    def kernel(self) -> sp.Expr:
        """d = w - w0: e has the sign of c*d and vanishes exactly where d does."""
        return sp.expand(self.inner - self.level)


def _number(e: sp.Expr) -> bool:
    return bool(e.is_number and not e.free_symbols and e.is_finite and e.is_real)


def _holds(rel) -> bool:
    """A relation between numbers, decided exactly (False when sympy cannot decide)."""
    try:
        return bool(rel)
    except TypeError:
        return False


def _linear_in(e: sp.Expr, atom: sp.Expr) -> tuple[sp.Expr, sp.Expr] | None:
    """(c, k) numbers with e == c*atom + k exactly (atom replaced by a placeholder)."""
    got = _linear_in_rest(e, atom)
    if got is None or not _number(got[1]):
        return None
    return got


def _candidates(e: sp.Expr) -> list[sp.Expr]:
    out = list(e.atoms(sp.log, *_INCREASING_ON_R))
    out += [p for p in e.atoms(sp.Pow) if p.exp.is_Rational and not p.exp.is_Integer
            and p.exp > 0]
    return sorted(out, key=sp.default_sort_key)


def _level(atom: sp.Expr, value: sp.Expr) -> tuple[sp.Expr, Sign | None] | None:
    """(w0, needs) with h(w0) = value for the atom's h, or None when value is not taken."""
    if isinstance(atom, sp.Pow):
        if not _holds(value >= 0):
            return None
        return sp.Pow(value, 1 / atom.exp), Sign.NONNEGATIVE
    fn = type(atom)
    if fn is not sp.log and atom.args[0].is_real is not True:
        return None   # exp, atan, ... are injective on the real line only
    if fn is sp.exp and not _holds(value > 0):
        return None
    if fn in (sp.tanh, sp.erf) and not _holds(abs(value) < 1):
        return None
    if fn is sp.atan and not _holds(abs(value) < sp.pi / 2):
        return None
    w0 = _INVERSE[fn](value)
    if not (_number(w0) and sp.simplify(fn(w0) - value) == 0):
        return None
    return w0, (Sign.POSITIVE if fn is sp.log else None)


def monotone_forms(e: sp.Expr) -> list[MonotoneForm]:
    """Every reading of ``e`` as c*h(w) + k with h strictly increasing (see the table)."""
    out = []
    for atom in _candidates(e):
        ck = _linear_in(e, atom)
        if ck is None:
            continue
        c, k = ck
        level = _level(atom, -k / c)
        if level is None:
            continue
        inner = atom.base if isinstance(atom, sp.Pow) else atom.args[0]
        out.append(MonotoneForm(c, atom, inner, level[0], level[1]))
    return out


def _domain_part_ok(form: MonotoneForm, parts, d: Domain, check: Check) -> bool:
    if form.needs is None:
        return True
    return any(_same(p.expr, form.inner) and p.sign.implies(form.needs) and check(p, d)
               for p in parts)


def _v_monotone(f: SignFact, d: Domain, check: Check) -> bool:
    if not f.parts:
        return False
    kernel_fact = f.parts[0]
    for form in monotone_forms(f.expr):
        if not _same(kernel_fact.expr, form.kernel):
            continue
        if not (_domain_part_ok(form, f.parts[1:], d, check) and check(kernel_fact, d)):
            continue
        c_sign = _sign_of_number(form.coefficient)
        if c_sign is not None and _combine_product([c_sign, kernel_fact.sign]).implies(f.sign):
            return True
    return False


# ---------------------------------------------------------------- sector pairs
def _kernels(F: sp.Expr) -> list[tuple[sp.Expr, int, MonotoneForm | None]]:
    """(d, sign of the number, form): F has the sign of that number times d."""
    out: list[tuple[sp.Expr, int, MonotoneForm | None]] = [(F, 1, None)]
    for form in monotone_forms(F):
        c = _sign_of_number(form.coefficient)
        if c in (Sign.POSITIVE, Sign.NEGATIVE):
            out.append((form.kernel, 1 if c == Sign.POSITIVE else -1, form))
    return out


def sector_kernels(A: sp.Expr, B: sp.Expr) -> list[tuple[int, tuple[MonotoneForm, ...]]]:
    """Readings of A*B as a sector pair: (sign of the product where d != 0, the monotone
    forms used, whose domain needs the parts must show). Only pairs with a monotone side."""
    out = []
    for da, sa, fa in _kernels(A):
        for db, sb, fb in _kernels(B):
            if fa is None and fb is None:
                continue
            if da.is_number or db.is_number:
                continue
            try:
                ratio = sp.cancel(sp.together(da / db))
            except (ZeroDivisionError, TypeError, ValueError):
                continue
            r = _sign_of_number(ratio) if _number(ratio) else None
            if r not in (Sign.POSITIVE, Sign.NEGATIVE):
                continue
            sign = sa * sb * (1 if r == Sign.POSITIVE else -1)
            out.append((sign, tuple(f for f in (fa, fb) if f is not None)))
    return out


def _v_sector(f: SignFact, d: Domain, check: Check) -> bool:
    e = f.expr
    if not isinstance(e, sp.Mul) or len(e.args) != 2:
        return False
    A, B = e.args
    for sign, forms in sector_kernels(A, B):
        if not all(_domain_part_ok(form, f.parts, d, check) for form in forms):
            continue
        got = Sign.NONNEGATIVE if sign > 0 else Sign.NONPOSITIVE
        if got.implies(f.sign):
            return True
    return False


# ---------------------------------------------------------------- convex functions
@dataclass(frozen=True)
class ConvexForm:
    """``e == a*w - b*log(w) + k`` (kind "log") or ``e == b*exp(w) - a*w + k`` (kind
    "exp"), a and b positive numbers; ``minimum`` m, attained only where ``at_minimum``
    (a*w - b, resp. w - log(a/b)) vanishes."""

    kind: str
    inner: sp.Expr
    minimum: sp.Expr
    at_minimum: sp.Expr


def _slope(rest: sp.Expr, w: sp.Expr) -> tuple[sp.Expr, sp.Expr] | None:
    """(a, k) numbers with rest == a*w + k exactly."""
    syms = sorted(w.free_symbols, key=str)
    if not syms:
        return None
    s = syms[0]
    dw = sp.diff(w, s)
    if dw == 0:
        return None
    a = sp.cancel(sp.together(sp.diff(rest, s) / dw))
    if not _number(a):
        return None
    k = sp.simplify(rest - a * w)
    if not _number(k):
        return None
    return a, k


def convex_form(e: sp.Expr) -> ConvexForm | None:
    """The reading of ``e`` as a convex function of one log or exp atom (see the table)."""
    if not isinstance(e, sp.Add):
        return None
    for atom in sorted(e.atoms(sp.log, sp.exp), key=sp.default_sort_key):
        ck = _linear_in_rest(e, atom)
        if ck is None:
            continue
        coef, rest = ck
        w = atom.args[0]
        ak = _slope(rest, w)
        if ak is None:
            continue
        a, k = ak
        if isinstance(atom, sp.log):
            b = -coef
            if not (_holds(a > 0) and _holds(b > 0)):
                continue
            m = sp.simplify(b - b * sp.log(b / a) + k)
            return ConvexForm("log", w, m, sp.expand(a * w - b))
        b, a = coef, -a
        if w.is_real is not True or not (_holds(a > 0) and _holds(b > 0)):
            continue
        m = sp.simplify(a - a * sp.log(a / b) + k)
        return ConvexForm("exp", w, m, sp.expand(w - sp.log(a / b)))
    return None


def _linear_in_rest(e: sp.Expr, atom: sp.Expr) -> tuple[sp.Expr, sp.Expr] | None:
    """(coefficient, rest) with e == coefficient*atom + rest exactly, the coefficient a
    nonzero number and the atom gone from the rest."""
    d = sp.Dummy("h")
    E = e.xreplace({atom: d})
    if E.has(atom):
        return None
    c = sp.expand(sp.diff(E, d))
    if not (_number(c) and c != 0):
        return None
    rest = sp.expand(E - c * d)
    if rest.has(d):
        return None
    return c, rest


def _v_convex(kind: str):
    def verify(f: SignFact, d: Domain, check: Check) -> bool:
        form = convex_form(f.expr)
        if form is None or form.kind != kind:
            return False
        if kind == "log" and not any(_same(p.expr, form.inner) and p.sign == Sign.POSITIVE
                                     and check(p, d) for p in f.parts):
            return False
        m = _sign_of_number(form.minimum)
        got = {Sign.POSITIVE: Sign.POSITIVE, Sign.ZERO: Sign.NONNEGATIVE}.get(m) \
            if m is not None else None
        return got is not None and got.implies(f.sign)
    return verify


#: rule name -> verifier(fact, domain, check): registered in :data:`._facts.RULES`.
VERIFIERS = {"monotone": _v_monotone, "sector": _v_sector, "log-convex": _v_convex("log"),
             "exp-convex": _v_convex("exp")}


# ---------------------------------------------------------------- zeros
def zero_kernel(e: sp.Expr) -> tuple[str, sp.Expr] | None:
    """(rule, d): e == 0 exactly where d == 0 (``monotone-zero``, ``convex-zero``)."""
    for form in monotone_forms(e):
        return "monotone-zero", form.kernel
    for convex in (convex_form(e), convex_form(-e)):   # -e: the same zeros
        if convex is not None and _sign_of_number(convex.minimum) == Sign.ZERO:
            return "convex-zero", convex.at_minimum
    return None


def zero_kernel_ok(rule: str, e: sp.Expr, d: sp.Expr) -> bool:
    """The checker's side of :func:`zero_kernel`: ``d`` is a kernel of ``e`` by ``rule``."""
    if rule == "monotone-zero":
        return any(_same(form.kernel, d) for form in monotone_forms(e))
    return rule == "convex-zero" and any(
        form is not None and _sign_of_number(form.minimum) == Sign.ZERO
        and _same(form.at_minimum, d) for form in (convex_form(e), convex_form(-e)))
