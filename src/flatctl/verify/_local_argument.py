"""The local argument near the center x0, where interval bounds of expr cannot be < 0.

Let f(x0) = 0, grad f(x0) = 0, -H - mu*I PSD for the Hessian H at x0 and a rational
mu > 0, and |d^3 f/dx_i dx_j dx_k| <= M on the cube Q = x0 + [-rho, rho]^n. For x in Q,
h = x - x0, Taylor's theorem with the Lagrange remainder along the segment [x0, x] (inside
the convex Q) gives f(x) = h^T H h / 2 + R with |R| <= (M/6) sum_ijk |h_i h_j h_k|
= (M/6) |h|_1^3 <= (M/6) n^(3/2) |h|_2^3, so f(x) <= |h|^2 (-mu/2 + M n^(3/2) |h| / 6),
which is < 0 for 0 < |h|_2 <= r0 whenever r0 <= rho (then the ball lies in Q) and
(r0 M)^2 n^3 < 9 mu^2 (checked exactly in rationals). Boxes inside that ball are done.
f must be smooth on Q: only + * powers exp log sin cos tan sinh cosh tanh atan asin acos
are admitted, and f with its first, second and third partials must have finite interval
bounds on Q (so no pole, no log of a nonpositive or sqrt of a touching-zero argument).

Owns the search of the argument (the exact Hessian, mu from its eigenvalues made
rational and checked by an exact LDL^T, the largest rho found by bisection) and its
re-check for :func:`~flatctl.verify._boxes.check_negative` (every number recomputed).
"""

from __future__ import annotations

from fractions import Fraction
from functools import lru_cache

import numpy as np
import sympy as sp

from ._box_bisection import _dyadic_floor
from ._box_bounds import _is_smooth
from ._box_certificates import LocalArgument
from ._interval import compile_expression, mpf_to_fraction, rational_box


def _psd(m) -> bool:
    """Exact LDL^T over Fractions: pivots >= 0, a zero pivot's column must be zero."""
    a = [list(row) for row in m]
    n = len(a)
    if any(a[i][j] != a[j][i] for i in range(n) for j in range(n)):
        return False
    for k in range(n):
        d = a[k][k]
        if d < 0 or (d == 0 and any(a[i][k] != 0 for i in range(k + 1, n))):
            return False
        for i in range(k + 1, n):
            if d:
                f = a[i][k] / d
                for j in range(k + 1, n):
                    a[i][j] -= f * a[k][j]
    return True


def _shifted(hessian, mu):
    n = len(hessian)
    return [[-hessian[i][j] - (mu if i == j else 0) for j in range(n)] for i in range(n)]


@lru_cache(maxsize=64)
def _derivatives(expr, variables):
    """(expr with its first and second partials, the third partials)."""
    n, lower, third = len(variables), [expr], []
    for i in range(n):
        di = sp.diff(expr, variables[i])
        lower.append(di)
        for j in range(i, n):
            dij = sp.diff(di, variables[j])
            lower.append(dij)
            third += [sp.diff(dij, variables[k]) for k in range(j, n)]
    return tuple(lower), tuple(third)


def _exact_taylor(expr, variables, center):
    """The exact Hessian at the center if value and gradient vanish there, else None."""
    at = {v: sp.Rational(c.numerator, c.denominator) for v, c in zip(variables, center)}
    exact = lambda e: sp.simplify(e.xreplace(at))
    if exact(expr) != 0 or any(exact(sp.diff(expr, v)) != 0 for v in variables):
        return None
    rows = [[exact(sp.diff(expr, u, v)) for v in variables] for u in variables]
    if not all(h.is_Rational for row in rows for h in row):
        return None
    return tuple(tuple(Fraction(int(h.p), int(h.q)) for h in row) for row in rows)


def _third_bound(expr, variables, center, rho, prec):
    """Rigorous M >= |third partials| on center + [-rho, rho]^n, or None (not smooth there)."""
    lower, third = _derivatives(expr, variables)
    ivs = rational_box(tuple((c - rho, c + rho) for c in center), prec)
    m = Fraction(0)
    for k, e in enumerate(lower + third):
        tape = compile_expression(e, variables)
        out = None if tape is None else tape.run(ivs, prec)
        if out is None:
            return None
        if k >= len(lower):
            m = max(m, abs(mpf_to_fraction(out[0])), abs(mpf_to_fraction(out[1])))
    return m


def _local_ok(r0, mu, m, n):
    return (r0 * m) ** 2 * n ** 3 < 9 * mu ** 2


def _choose_mu(hessian):
    lam = float(np.linalg.eigvalsh(-np.array(hessian, dtype=float)).min())
    for factor in (1 - 1e-6, 0.5, 0.25):
        mu = Fraction(lam * factor).limit_denominator(10 ** 6)
        if mu > 0 and _psd(_shifted(hessian, mu)):
            return mu
    return None


@lru_cache(maxsize=64)
def _local_argument(expr, variables, center, reach, prec):
    """(LocalArgument, r0) with the largest r0 found by bisection on rho, or None."""
    if not _is_smooth(expr):
        return None
    hessian = _exact_taylor(expr, variables, center)
    mu = None if hessian is None else _choose_mu(hessian)
    if mu is None:
        return None
    n = len(variables)
    bound = lambda rho: _third_bound(expr, variables, center, rho, prec)
    ok = lambda rho, m: m is not None and _local_ok(rho, mu, m, n)
    best, lo, hi = None, Fraction(0), reach
    m = bound(hi)
    if ok(hi, m):
        best = (hi, m)
    else:
        guess = hi / 2 if not m else _dyadic_floor(0.99 * 3 * mu / (m * n ** 1.5))
        for _ in range(30):  # find some rho that works
            if guess <= 0:
                return None
            mg = bound(min(guess, hi))
            if ok(min(guess, hi), mg):
                best, lo = (min(guess, hi), mg), min(guess, hi)
                break
            guess /= 2
        if best is None:
            return None
        for _ in range(12):  # then bisect between lo (works) and hi (fails)
            mid = _dyadic_floor(float(lo + hi) / 2)
            if not lo < mid < hi:
                break
            mm = bound(mid)
            best, lo, hi = ((mid, mm), mid, hi) if ok(mid, mm) else (best, lo, mid)
    rho, m = best
    return LocalArgument(hessian, mu, rho, m), rho


def _check_local(cert):
    la, r0, n = cert.local_bounds, cert.local_radius, len(cert.variables)
    if la is None or cert.center is None or not 0 < r0 <= la.rho:
        return "the local radius must satisfy 0 < r0 <= rho"
    if not _is_smooth(cert.expr):
        return "the expression is not in the smooth vocabulary of the local argument"
    hessian = _exact_taylor(cert.expr, cert.variables, cert.center)
    if hessian is None or hessian != la.hessian:
        return "value, gradient or Hessian at the center differ from the certificate"
    if not (la.mu > 0 and _psd(_shifted(hessian, la.mu))):
        return "-H - mu*I is not PSD"
    m = _third_bound(cert.expr, cert.variables, cert.center, la.rho, cert.prec)
    if m is None or not _local_ok(r0, la.mu, m, n):
        return f"(r0*M)^2 n^3 < 9 mu^2 fails (M = {m})"
    return None
