"""The vocabulary of sign facts: what is known of a sign, the domain of a claim, a fact.

Owns :class:`Sign`, :class:`Domain` (symbol intervals and constraints g >= 0 / g > 0),
:class:`SignFact` (an expression, its sign and the rule that shows it, with the sub-facts
it rests on) and the small exact helpers every rule uses (the sign of a number, the sign
of a product, exact identity). The rules themselves and their verifiers are in
:mod:`flatctl.verify._facts` (the classic ones) and :mod:`flatctl.verify._monotone`
(monotone and convex functions); both read this module, neither the other's search.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

import sympy as sp

from ..symbolic import as_sympy

__all__ = ["Domain", "Sign", "SignFact"]


class Sign(str, Enum):
    """What is known of the sign of an expression."""

    POSITIVE = "> 0"
    NONNEGATIVE = ">= 0"
    NEGATIVE = "< 0"
    NONPOSITIVE = "<= 0"
    ZERO = "= 0"

    @property
    def nonneg(self) -> bool:
        return self in (Sign.POSITIVE, Sign.NONNEGATIVE, Sign.ZERO)

    @property
    def nonpos(self) -> bool:
        return self in (Sign.NEGATIVE, Sign.NONPOSITIVE, Sign.ZERO)

    @property
    def strict(self) -> bool:
        """Never zero."""
        return self in (Sign.POSITIVE, Sign.NEGATIVE)

    def implies(self, claim: Sign) -> bool:
        """This sign is at least as strong as ``claim``."""
        if self == claim:
            return True
        weaker = {Sign.POSITIVE: {Sign.NONNEGATIVE}, Sign.NEGATIVE: {Sign.NONPOSITIVE},
                  Sign.ZERO: {Sign.NONNEGATIVE, Sign.NONPOSITIVE}}
        return claim in weaker.get(self, set())


@dataclass(frozen=True)
class Domain:
    """Where a claim is made: symbol intervals and constraints g >= 0, all exact.

    ``bounds`` maps a symbol to closed ``(lo, hi)`` (sympy numbers, ``-oo``/``oo`` for an
    open side); ``constraints`` are expressions g with g >= 0 on the domain (region,
    state domains, parameter relations); ``strict`` those with g > 0.
    """

    bounds: Mapping[sp.Symbol, tuple[sp.Expr, sp.Expr]]
    constraints: tuple[sp.Expr, ...] = ()
    strict: tuple[sp.Expr, ...] = ()
    description: str = "all real values (global)"
    component: tuple | None = None  # (V, c, eq): the claims hold on this component only

    def __post_init__(self):
        bounds = {s: (as_sympy(lo), as_sympy(hi)) for s, (lo, hi) in
                  dict(self.bounds).items()}
        object.__setattr__(self, "bounds", bounds)
        object.__setattr__(self, "constraints", tuple(as_sympy(g) for g in self.constraints))
        object.__setattr__(self, "strict", tuple(as_sympy(g) for g in self.strict))

    def interval(self, s: sp.Symbol) -> tuple[sp.Expr, sp.Expr]:
        lo, hi = self.bounds.get(s, (-sp.oo, sp.oo))
        if s.is_nonnegative and (lo == -sp.oo or bool(lo < 0)):
            lo = sp.Integer(0)
        return lo, hi

    def bounded(self, symbols) -> bool:
        return all(all(v.is_finite for v in self.interval(s)) for s in symbols)

    def box(self, symbols) -> dict[sp.Symbol, tuple[sp.Expr, sp.Expr]]:
        return {s: self.interval(s) for s in symbols}

    def to_json(self) -> dict:
        return {"description": self.description,
                "bounds": {str(s): [str(a), str(b)] for s, (a, b) in self.bounds.items()},
                "constraints": [f"{g} >= 0" for g in self.constraints]
                + [f"{g} > 0" for g in self.strict]}


#: Rules whose own statement the prose names, with the facts it rests on.
_NAMED_WITH_PARTS = ("monotone", "sector", "log-convex", "exp-convex")


@dataclass(frozen=True)
class SignFact:
    """``expr`` has ``sign`` on the domain, by ``rule`` (see the module table)."""

    expr: sp.Expr
    sign: Sign
    rule: str
    parts: tuple[SignFact, ...] = ()

    def sentence(self) -> str:
        return f"{sp.sstr(self.expr)} {self.sign.value} ({self.rule})"

    def reasons(self) -> tuple[str, ...]:
        """Leaf facts in words, for the certificate's prose (a rule about a function --
        monotone, convex, sector -- is named with what it rests on)."""
        if not self.parts:
            return (self.sentence(),)
        below = tuple(r for p in self.parts for r in p.reasons())
        if self.rule in _NAMED_WITH_PARTS:
            return (f"{self.sentence()} given " + ", ".join(below),)
        return below

    def to_json(self) -> dict:
        out: dict = {"expr": str(self.expr), "sign": self.sign.value, "rule": self.rule}
        if self.parts:
            out["parts"] = [p.to_json() for p in self.parts]
        return out


# ---------------------------------------------------------------- helpers of the rules
def _sign_of_number(x: sp.Expr) -> Sign | None:
    if x.free_symbols or not x.is_comparable:
        return None
    if x.is_zero:
        return Sign.ZERO
    return Sign.POSITIVE if bool(x > 0) else Sign.NEGATIVE


def _combine_product(signs) -> Sign:
    negative, strict = False, True
    for s in signs:
        if s == Sign.ZERO:
            return Sign.ZERO
        negative ^= s.nonpos
        strict &= s.strict
    if negative:
        return Sign.NEGATIVE if strict else Sign.NONPOSITIVE
    return Sign.POSITIVE if strict else Sign.NONNEGATIVE


def _same(a: sp.Expr, b: sp.Expr) -> bool:
    """Exact identity of two expressions (structural, else by expansion, else as rational
    functions over a common denominator: -x^4 (x^2 + 2) / (x^2 + 1)^2 is
    x^2 / (x^2 + 1)^2 - x^2)."""
    if a == b:
        return True
    d = a - b
    if sp.expand(d) == 0:
        return True
    return (d.has(sp.Pow) and any(e.is_negative for e in (p.exp for p in d.atoms(sp.Pow)))
            and sp.cancel(sp.together(d)) == 0)
