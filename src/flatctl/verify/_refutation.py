"""Counterexamples: exact points where a sign claim fails, nearest the equilibrium first.

The search samples shells of growing radius around the equilibrium (the region's own
bounds when one is given, else up to :data:`GLOBAL_RADIUS`), parameters under their
assumptions and relations, with numpy; the first shell where the expression is positive
gives candidates, which are made exact (short rationals) and re-checked rigorously
(:func:`flatctl.verify._interval.sign_at`, outward-rounded interval arithmetic at the exact
point, with the raw expression before any simplification). Only then is a
:class:`Counterexample` returned, with the smallest radius where one was found. Nothing
found proves nothing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from ..symbolic import NUMPY_MODULES, as_sympy
from ._facts import Domain

__all__ = ["GLOBAL_RADIUS", "Counterexample", "exact_sign",
           "search_positive"]

#: Largest distance from the equilibrium searched when no region bounds the states.
GLOBAL_RADIUS = 10.0
#: Shell radii: from MIN_RADIUS, doubling.
MIN_RADIUS = 1e-3
_SAMPLES = 256      # directions per shell
_DIGITS = 4         # significant digits of the exact point


@dataclass(frozen=True)
class Counterexample:
    """An exact point that refutes a sign claim, re-checked rigorously.

    ``quantity`` is ``'vdot'`` (V-dot > 0 there) or ``'V'`` (V <= 0 away from the
    equilibrium); ``value`` that quantity there (a float for reading; the sign is
    certified exactly); ``point`` the exact coordinates; ``radius`` the distance from the
    equilibrium.
    """

    state: Mapping[str, float]
    parameters: Mapping[str, float]
    quantity: str
    value: float
    exact: str
    point: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()
    radius: float = math.nan
    vdot: float | None = None
    V: float | None = None
    extra: Mapping[str, float] = field(default_factory=dict)

    def to_json(self) -> dict:
        out = {"state": dict(self.state), "parameters": dict(self.parameters),
               "quantity": self.quantity,
               "exact_point": {str(s): str(v) for s, v in self.point},
               "radius": None if not math.isfinite(self.radius) else self.radius,
               "vdot": self.vdot if self.vdot is not None else
               (self.value if self.quantity == "vdot" else None)}
        if self.quantity == "V" or self.V is not None:
            out["V"] = self.V if self.V is not None else self.value
        return out


def exact_sign(expr: sp.Expr, point: Mapping[sp.Symbol, sp.Expr]) -> int | None:
    """Rigorous sign of ``expr`` at an exact point (+1, -1, 0), or None."""
    from ._interval import sign_at
    return sign_at(expr, dict(point))


def _rational(x: float) -> sp.Rational:
    if x == 0:
        return sp.Integer(0)
    e = math.floor(math.log10(abs(x))) - _DIGITS + 1
    return sp.Rational(round(x / 10**e)) * sp.Rational(10) ** e


def _parameter_box(p: sp.Symbol, domain: Domain) -> tuple[float, float, bool]:
    lo, hi = domain.interval(p)
    if p.is_positive:
        lo_f = max(float(lo), 0.05) if lo.is_finite else 0.05
        return lo_f, min(float(hi), 20.0) if hi.is_finite else 20.0, True
    lo_f = float(lo) if lo.is_finite else (0.0 if p.is_nonnegative else -10.0)
    return lo_f, float(hi) if hi.is_finite else 10.0, False


def _state_limits(s: sp.Symbol, center: float, domain: Domain) -> tuple[float, float]:
    lo, hi = domain.interval(s)
    return (float(lo) if lo.is_finite else -math.inf, float(hi) if hi.is_finite else math.inf)


def _inside(domain: Domain, point: dict) -> bool:
    """Every domain constraint holds exactly at ``point``."""
    for s, (lo, hi) in domain.bounds.items():
        if s in point and not (bool(point[s] >= lo) and bool(point[s] <= hi)):
            return False
    for g in domain.constraints:
        if exact_sign(g, point) not in (0, 1):
            return False
    if not all(exact_sign(g, point) == 1 for g in domain.strict):
        return False
    if domain.component is not None:
        from ._component import in_component
        V, c, eq = domain.component
        return in_component(V.xreplace(point), c, eq, {s: point[s] for s in eq})
    return True


def search_positive(expr: sp.Expr, raw: sp.Expr, states, parameters, center: Mapping,
                    domain: Domain, *, quantity: str = "vdot", seed: int = 0,
                    deadline: float | None = None) -> Counterexample | None:
    """An exact point of ``domain`` (states, parameters) where ``raw`` > 0, nearest the
    equilibrium first; ``expr`` (an equal, simpler form) is what is sampled."""
    states, parameters = tuple(states), tuple(parameters)
    if not all(as_sympy(center[s]).is_number for s in states):
        return _search_fixed_parameters(expr, raw, states, parameters, center, domain,
                                        quantity, seed, deadline)
    syms = (*states, *parameters)
    func = sp.lambdify(syms, expr, modules=NUMPY_MODULES)
    rng = np.random.default_rng(seed)
    c = np.array([float(center[s]) for s in states])
    limits = [_state_limits(s, ci, domain) for s, ci in zip(states, c)]
    top = min([GLOBAL_RADIUS] + [max(abs(a - ci), abs(b - ci)) for (a, b), ci in
                                 zip(limits, c) if math.isfinite(a) and math.isfinite(b)])
    pboxes = [_parameter_box(p, domain) for p in parameters]
    radius = MIN_RADIUS
    while radius <= top * (1 + 1e-12):
        if deadline is not None and time.monotonic() > deadline:
            return None
        found = _shell(func, raw, states, parameters, c, radius, limits, pboxes, rng, domain,
                       quantity, center)
        if found is not None:
            return found
        radius = min(2 * radius, top) if radius < top else 2 * radius
    return None


def _search_fixed_parameters(expr, raw, states, parameters, center, domain, quantity, seed,
                             deadline) -> Counterexample | None:
    """For an equilibrium that depends on parameters: draw parameter values first (under
    their assumptions), then search the states around the equilibrium they give."""
    rng = np.random.default_rng(seed)
    boxes = [_parameter_box(p, domain) for p in parameters]
    for _ in range(8):
        values = {}
        for p, (a, b, log) in zip(parameters, boxes):
            u = rng.uniform()
            values[p] = _rational(float(np.exp(np.log(a) + u * (np.log(b) - np.log(a))))
                                  if log else a + u * (b - a))
        if not all(exact_sign(g, values) in (0, 1) for g in domain.constraints
                   if g.free_symbols <= set(parameters)):
            continue
        fixed_center = {s: as_sympy(center[s]).xreplace(values) for s in states}
        if not all(v.is_number for v in fixed_center.values()):
            return None
        sub = Domain(domain.bounds, tuple(g.xreplace(values) for g in domain.constraints),
                     tuple(g.xreplace(values) for g in domain.strict), domain.description,
                     domain.component)
        found = search_positive(expr.xreplace(values), raw.xreplace(values), states, (),
                                fixed_center, sub, quantity=quantity, seed=seed,
                                deadline=deadline)
        if found is not None:
            point = {**dict(found.point), **values}
            if exact_sign(raw, point) == 1:
                return _make(raw, states, parameters, point,
                             np.array([float(fixed_center[s]) for s in states]), quantity)
    return None


def _shell(func, raw, states, parameters, c, radius, limits, pboxes, rng, domain, quantity,
           center):
    n = len(states)
    d = rng.standard_normal((_SAMPLES, n))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    X = c + radius * d
    for j, (a, b) in enumerate(limits):
        X[:, j] = np.clip(X[:, j], a, b)
    P = np.empty((_SAMPLES, len(parameters)))
    for j, (a, b, log) in enumerate(pboxes):
        u = rng.uniform(size=_SAMPLES)
        P[:, j] = np.exp(np.log(a) + u * (np.log(b) - np.log(a))) if log else a + u * (b - a)
    with np.errstate(all="ignore"):
        vals = np.asarray(func(*X.T, *P.T), dtype=float) * np.ones(_SAMPLES)
    vals[~np.isfinite(vals)] = -np.inf
    for k in np.argsort(-vals)[:8]:
        if vals[k] <= 0:
            break
        point = {s: _rational(x) for s, x in zip(states, X[k])}
        point.update({p: _rational(x) for p, x in zip(parameters, P[k])})
        if all(point[s] == center[s] for s in states):
            continue
        if exact_sign(raw, point) == 1 and _inside(domain, point):
            return _make(raw, states, parameters, point, c, quantity)
    return None


def _make(raw, states, parameters, point, c, quantity) -> Counterexample:
    value = sp.N(raw.xreplace(point), 20)
    dist = math.sqrt(sum((float(point[s]) - ci) ** 2 for s, ci in zip(states, c)))
    sign = -1.0 if quantity == "V" else 1.0
    return Counterexample({s.name: float(point[s]) for s in states},
                          {p.name: float(point[p]) for p in parameters}, quantity,
                          sign * float(value), sp.sstr(sign * value),
                          tuple((s, point[s]) for s in (*states, *parameters)), dist)
