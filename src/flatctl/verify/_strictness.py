"""When LaSalle's exact invariant set is out of reach: a local strict decrease, or an
invariant family of the closed loop that shows the equilibrium is not attractive.

- :class:`ByLocalDecrease` -- V-dot < 0 on the ball |x - x_eq| <= r except at x_eq, by a
  sum of squares with a margin on that ball (S-procedure with the multiplier
  r^2 - |x - x_eq|^2 and the domain's constraints). Then {V-dot = 0} meets the ball only
  at the equilibrium, so the largest invariant set in {V-dot = 0} near x_eq is x_eq
  alone: with V positive definite and V-dot <= 0, asymptotically stable (locally). The
  checker re-derives the ball's domain from r (:func:`~._claim_domain.ball_around`) and
  re-checks the sum of squares for V-dot < 0 on it, margin > 0.
- :func:`coordinate_family` -- a coordinate subspace through x_eq (some states at their
  equilibrium values, the others free) on which V-dot vanishes and the closed loop is
  tangent: an :class:`~._certificates.InvariantFamily`, re-checked exactly by
  :func:`~._checker.check_family` (the Motzkin field has the line of equilibria
  (0, s, 0)).
"""

from __future__ import annotations

import dataclasses
import itertools
from dataclasses import dataclass

import sympy as sp

from ._certificates import ByGram, InvariantFamily
from ._checker import exact_zero
from ._claim_domain import ball_around
from ._problem import Problem

__all__ = ["ByLocalDecrease", "coordinate_family", "local_decrease"]

#: Radii of the balls tried, largest first.
RADII = (sp.Integer(1), sp.Rational(1, 2), sp.Rational(1, 4))
#: Coordinate families are searched up to this many states (2^n - 2 subspaces).
MAX_STATES = 6


@dataclass(frozen=True)
class ByLocalDecrease:
    """V-dot < 0 on the ball of ``radius`` about x_eq (within the domain) except at x_eq:
    ``gram`` certifies it on that ball's domain."""

    radius: sp.Expr
    gram: ByGram

    @property
    def steps(self) -> tuple[str, ...]:
        return (f"V-dot <= -{self.gram.sos.margin} |x - x_eq|^2 on |x - x_eq| <= "
                f"{sp.sstr(self.radius)} (sum of squares, S-procedure): V-dot = 0 only at "
                "x_eq there",)

    def to_json(self) -> dict:
        return {"type": "local strict decrease", "radius": str(self.radius),
                "sos": self.gram.to_json()}


def local_decrease(pb: Problem, gram_search) -> ByLocalDecrease | None:
    """The largest ball of :data:`RADII` on which ``gram_search(pb_on_ball)`` finds V-dot
    < 0 off x_eq (a :class:`ByGram` with a positive margin), or None."""
    for r in RADII:
        on_ball = dataclasses.replace(pb, domain=ball_around(pb, r))
        gram = gram_search(on_ball)
        if gram is not None and gram.sos.margin > 0:
            return ByLocalDecrease(r, gram)
    return None


def _interior(pb: Problem) -> bool:
    """x_eq lies inside the claim's domain: every bound and constraint strict there."""
    dom = pb.domain
    for s in pb.states:
        lo, hi = dom.interval(s)
        if not ((lo == -sp.oo or bool(lo < pb.eq[s])) and (hi == sp.oo or bool(pb.eq[s] < hi))):
            return False
    at = {**{p: sp.Integer(1) for p in pb.parameters}, **pb.eq}
    for g in (*dom.constraints, *dom.strict):
        v = sp.simplify(sp.sympify(g).xreplace(at))
        if not (v.is_number and bool(v > 0)):
            return False
    return True


def coordinate_family(pb: Problem) -> InvariantFamily | None:
    """A coordinate subspace through x_eq, invariant, with V-dot = 0 on it, or None (also
    when x_eq is not interior to the domain: the family must enter it)."""
    states = pb.states
    n = len(states)
    if n > MAX_STATES or n < 2 or pb.parameters or not _interior(pb):
        return None
    index = {s: i for i, s in enumerate(states)}
    for size in range(n - 1, 0, -1):           # the largest families first
        for free in itertools.combinations(states, size):
            fixed = {s: pb.eq[s] for s in states if s not in free}
            if not exact_zero(pb.vdot_raw.xreplace(fixed)):
                continue
            if all(exact_zero(pb.field_raw[index[s]].xreplace(fixed)) for s in fixed):
                return InvariantFamily(tuple(fixed.items()), tuple(free))
    return None
