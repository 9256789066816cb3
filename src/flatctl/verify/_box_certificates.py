"""The certificates of the interval branch and bound, as frozen data (exact boxes, exact
numbers), with their JSON form (exact rationals as strings).

Owns :class:`LocalArgument` (the Hessian H at the center, mu with -H - mu*I PSD, and M
bounding every third partial on the cube center + [-rho, rho]^n),
:class:`NegativeOnBoxCertificate` (expr < 0 on box ∩ {V <= c} minus the center: the
leaves in depth-first bisection order and the radius the local argument covers),
:class:`EnclosureCertificate` (V > c on every face of a box with the center inside, so
the component of {V <= c} through the center lies in the box) and
:class:`SublevelCertificate` (both, about the same V, c, box and center). Their checkers
are in :mod:`._boxes`.
"""

from __future__ import annotations

from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from ._interval import DEFAULT_PREC

__all__ = ["EnclosureCertificate", "LocalArgument", "NegativeOnBoxCertificate",
           "SublevelCertificate"]


def _s(q) -> str | None:
    return None if q is None else str(Fraction(q))


def _box_json(b):
    return [[_s(lo), _s(hi)] for lo, hi in b]


@dataclass(frozen=True)
class LocalArgument:
    """What the local argument used: Hessian H at the center, mu with -H - mu*I PSD, and
    M bounding every third partial on the cube center + [-rho, rho]^n."""

    hessian: tuple[tuple[Fraction, ...], ...]
    mu: Fraction
    rho: Fraction
    third_bound: Fraction

    def to_json(self):
        return {"hessian": [[_s(v) for v in row] for row in self.hessian], "mu": _s(self.mu),
                "rho": _s(self.rho), "third_bound": _s(self.third_bound)}


@dataclass(frozen=True, repr=False)
class NegativeOnBoxCertificate:
    """expr < 0 on (box ∩ {region_V <= region_c}) minus the center (checked by
    :func:`check_negative`). Leaves are listed in depth-first bisection order; on each, the
    interval bound gives expr < 0 or region_V > region_c; the Euclidean ball of radius
    ``local_radius`` around the center is covered by the local argument."""

    expr: sp.Expr
    variables: tuple[sp.Symbol, ...]
    center: tuple[Fraction, ...] | None
    box: tuple[tuple[Fraction, Fraction], ...]
    leaves: tuple[tuple[tuple[Fraction, Fraction], ...], ...]
    local_radius: Fraction | None
    local_bounds: LocalArgument | None
    region_V: sp.Expr | None = None
    region_c: Fraction | None = None
    prec: int = DEFAULT_PREC

    def __repr__(self):
        region = "" if self.region_V is None else f" on {{V <= {self.region_c}}}"
        return (f"NegativeOnBoxCertificate({self.expr} < 0{region}, {len(self.leaves)} leaves,"
                f" local radius {self.local_radius})")

    def to_json(self):
        return {"expr": str(self.expr), "variables": [str(v) for v in self.variables],
                "center": None if self.center is None else [_s(v) for v in self.center],
                "box": _box_json(self.box), "leaves": [_box_json(b) for b in self.leaves],
                "local_radius": _s(self.local_radius),
                "local_bounds": None if self.local_bounds is None else self.local_bounds.to_json(),
                "region_V": None if self.region_V is None else str(self.region_V),
                "region_c": _s(self.region_c), "prec": self.prec}


@dataclass(frozen=True, repr=False)
class EnclosureCertificate:
    """V > c on every face of ``box`` and the center (V(center) <= c) strictly inside it, so
    the connected component of {V <= c} containing the center lies in the box. ``faces``
    holds (axis, side 0 = lower / 1 = upper, leaves in depth-first bisection order)."""

    V: sp.Expr
    c: Fraction
    variables: tuple[sp.Symbol, ...]
    center: tuple[Fraction, ...]
    box: tuple[tuple[Fraction, Fraction], ...]
    faces: tuple[tuple[int, int, tuple], ...]
    prec: int = DEFAULT_PREC

    def __repr__(self):
        n = sum(len(f[2]) for f in self.faces)
        return f"EnclosureCertificate(V > {self.c} on the box boundary, {n} face pieces)"

    def to_json(self):
        return {"V": str(self.V), "c": _s(self.c), "variables": [str(v) for v in self.variables],
                "center": [_s(v) for v in self.center], "box": _box_json(self.box),
                "faces": [[a, s, [_box_json(b) for b in leaves]] for a, s, leaves in self.faces],
                "prec": self.prec}


@dataclass(frozen=True, repr=False)
class SublevelCertificate:
    """The component of {V <= c} containing the center lies in the box (``enclosure``) and
    Vdot < 0 on it minus the center (``negative``, with region V <= c on the same box)."""

    c: Fraction
    enclosure: EnclosureCertificate
    negative: NegativeOnBoxCertificate

    def __repr__(self):
        return (f"SublevelCertificate(Vdot < 0 on {{V <= {self.c}}}, "
                f"{len(self.negative.leaves)} leaves)")

    def to_json(self):
        return {"c": _s(self.c), "enclosure": self.enclosure.to_json(),
                "negative": self.negative.to_json()}
