"""Positivity multipliers: p >= 0 from m * p = a sum of squares, m > 0 off the equilibrium.

The Motzkin polynomial x^4 y^2 + x^2 y^4 + 1 - 3 x^2 y^2 is >= 0 (AM-GM) but not a sum of
squares; (x^2 + y^2 + 1) times it is one. A multiplier m that is strictly positive away
from the equilibrium x0 turns an exact sum-of-squares identity for m * p into p >= 0:

- ``form``:   m = |x - x0|^2 (> 0 off x0), for p a polynomial: p >= 0 off x0, hence at x0
  too by continuity (the complement of a point is dense);
- ``affine``: m = (1 + |x - x0|^2)^k, k = 1 or 2 (>= 1 everywhere): p >= 0 everywhere.

With a margin, m * p - margin * |x - x0|^2 is the sum of squares and p > 0 off x0.

Owns the certificate (:class:`ByMultiplier`), the multipliers (:func:`multiplier`, the
rule: the checker recomputes m from the kind, the power and the equilibrium, never reads
it from the search) and its checker :func:`check_multiplier` (the exact Gram identity by
:func:`~flatctl.verify._gram.check_sos`, the product recomputed, the denominator's sign,
S-procedure multipliers only from the domain). The search: :mod:`flatctl.verify._positivity`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import sympy as sp

from ._checker import exact_zero
from ._facts import Domain, Sign, SignFact, check_fact

if TYPE_CHECKING:
    from ._gram import SOSCertificate

__all__ = ["KINDS", "ByMultiplier", "check_multiplier", "multiplier"]

#: (kind, power) in the order the search tries them.
KINDS = (("form", 1), ("affine", 1), ("affine", 2))


def multiplier(kind: str, power: int, states, center) -> sp.Expr | None:
    """The multiplier m of ``kind`` and ``power`` around ``center`` (None: not a rule)."""
    q = sp.Add(*[(s - c) ** 2 for s, c in zip(states, center)])
    if kind == "form" and power == 1:
        return q
    if kind == "affine" and power in (1, 2):
        return (1 + q) ** power
    return None


@dataclass(frozen=True)
class ByMultiplier:
    """``sos`` certifies ``m * (sign * numerator)`` (m = :func:`multiplier` of ``kind``,
    ``power`` around the equilibrium) with the claim's expression ``numerator /
    denominator`` and the denominator signed by ``denominator_fact``."""

    sos: SOSCertificate
    kind: str
    power: int
    numerator: sp.Expr
    denominator: sp.Expr
    denominator_fact: SignFact | None
    negated: bool                   # the SOS is of m * (-numerator)

    @property
    def steps(self) -> tuple[str, ...]:
        what = {"form": "|x - x_eq|^2", "affine": f"(1 + |x - x_eq|^2)^{self.power}"}
        return (f"multiplier {what.get(self.kind, self.kind)} > 0 off the equilibrium; "
                f"{len(self.sos.blocks)} Gram block(s), margin {self.sos.margin}",)

    def to_json(self) -> dict:
        return {"type": "sum of squares with a multiplier", "kind": self.kind,
                "power": self.power, "numerator": str(self.numerator),
                "denominator": str(self.denominator), "sos": self.sos.to_json()}


def check_multiplier(cert: ByMultiplier, claimed: sp.Expr, want: int, strict: bool,
                     states, center, domain: Domain, allowed) -> tuple[bool, str]:
    """(accepted, reason): ``want * claimed >= 0`` on the domain (``> 0`` off the center
    when ``strict``), by the multiplier's identity re-checked exactly."""
    from ._gram import check_sos
    m = multiplier(cert.kind, cert.power, states, center)
    if m is None:
        return False, f"no multiplier rule {cert.kind!r} of power {cert.power}"
    ok, why = check_sos(cert.sos)
    if not ok:
        return False, why
    if not exact_zero(claimed - cert.numerator / cert.denominator):
        return False, "the numerator/denominator is not the claimed expression"
    sign = -1 if cert.negated else 1
    if cert.denominator != 1:
        fact = cert.denominator_fact
        if fact is None or fact.expr != cert.denominator or not fact.sign.strict \
                or not check_fact(fact, domain):
            return False, "the denominator's sign is not shown"
        if fact.sign == Sign.NEGATIVE:
            sign = -sign
    if sign != want:
        return False, "the sum of squares is not of the claimed sign"
    body = -cert.numerator if cert.negated else cert.numerator
    if cert.kind == "form" and not body.is_polynomial(*states):
        return False, "a form multiplier needs a polynomial (continuity at the center)"
    if sp.expand(cert.sos.target - sp.expand(m * body)) != 0:
        return False, "the sum of squares is not the multiplier times the expression"
    for block in cert.sos.blocks:
        if block.multiplier != 1 and not any(exact_zero(block.multiplier - g) for g in allowed):
            return False, f"the multiplier {block.multiplier} is not a domain constraint"
    if strict:
        about = dict(zip(cert.sos.strict, cert.sos.center))
        if not (cert.sos.margin > 0 and set(about) == set(states) and all(
                sp.Rational(about[s].numerator, about[s].denominator) == c
                for s, c in zip(states, center))):
            return False, "a strict claim needs a positive margin about the equilibrium"
    return True, "exact Gram matrix of the multiplier times the expression, multiplier > 0"
