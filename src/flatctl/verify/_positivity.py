"""The search for positivity multipliers (:mod:`flatctl.verify._multipliers`): m * p as
a sum of squares when p itself is not one.

For each multiplier in turn (|x - x0|^2 when p is a form about x0, then (1 + |x - x0|^2)^k
for k = 1, 2) the product goes to :func:`~flatctl.verify._sos.find_sos`. A product that is
a sum of squares only on the boundary of the PSD cone -- it vanishes at points off the
coordinate faces, as (1 + |x|^2)^2 M(1 + x, 1 + y, 1) does at (0, 0), (-2, 0), (0, -2),
(-2, -2) -- defeats the rounding there; then a facial reduction by its zeros is tried:

1. rational zeros of p (those of the product: m > 0 off x0), found by local minimization
   from a grid about x0 and kept only when p vanishes there exactly;
2. coordinates shifted to their centroid (where the Newton polytope also sees the
   directions in which the product grows slowly);
3. the Newton-polytope monomials z, reduced to the polynomials that vanish at every zero
   (an exact rational null space of the rows z(p)): every Gram matrix of the product has
   these z(p) in its kernel, so nothing is lost;
4. one SDP on the reduced basis (maximizing the smallest eigenvalue), the Gram matrix
   rounded to rationals and projected exactly onto the identity (a least-norm rational
   correction), accepted only when :func:`~flatctl.verify._gram.check_sos` accepts it.

Floating point only searches; the certificate is exact and re-checked.
"""

from __future__ import annotations

import itertools
import time
from fractions import Fraction

import numpy as np
import sympy as sp

from ._facts import Sign
from ._gram import GramBlock, SOSCertificate, check_sos
from ._multipliers import KINDS, ByMultiplier, multiplier
from ._problem import Problem
from ._sign_search import find_fact

__all__ = ["find_multiplier_sos", "multiplier_certificate"]

#: Grid of starting points per coordinate (around the center) for the zero search.
_GRID = (-3, -1.5, 0, 1.5, 3)
#: A local minimum counts as a zero below this (relative to the largest coefficient).
_ZERO_TOL = 1e-9
#: Rounding grids for the reduced Gram matrix.
_DENOMINATORS = (10**4, 10**8)
#: The reduced SDP must have an eigenvalue margin above this (relative) to round.
_INTERIOR = 1e-7


def multiplier_certificate(pb: Problem, expr: sp.Expr, negate: bool, *, faces: bool,
                           margin="auto") -> ByMultiplier | None:
    """A multiplier certificate of -expr (``negate``) or expr >= 0 on the claim's domain,
    after clearing a denominator of known strict sign; None when none was found."""
    num, den = sp.fraction(sp.cancel(sp.together(expr)))
    den_fact = None
    if den != 1:
        den_fact = find_fact(den, pb.domain)
        if den_fact is None or not den_fact.sign.strict:
            return None
        if den_fact.sign == Sign.NEGATIVE:
            negate = not negate
    states = pb.states
    if pb.parameters and num.free_symbols & set(pb.parameters):
        return None
    if not (num.is_polynomial(*states) and all(
            c.is_Rational for c in sp.Poly(num, *states).coeffs())):
        return None
    if not all(pb.eq[s].is_Rational for s in states):
        return None
    body = sp.expand(-num if negate else num)
    found = find_multiplier_sos(body, states, [pb.eq[s] for s in states], margin=margin,
                                faces=faces)
    if found is None:
        return None
    kind, power, cert = found
    return ByMultiplier(cert, kind, power, num, den, den_fact, negate)


def find_multiplier_sos(target: sp.Expr, states, center, *, margin="auto", faces=True,
                        deadline: float | None = None):
    """(kind, power, certificate) with ``certificate`` an exact SOS of m * target, or None.

    ``margin``: as :func:`~flatctl.verify._sos.find_sos` (about ``center`` in every state);
    the facial reduction is tried with margin 0 only (a product with zeros off the center
    has no margin)."""
    from ._sos import find_sos
    states = tuple(states)
    center = tuple(sp.Rational(c) for c in center)
    shifted = sp.expand(target.xreplace({s: s + c for s, c in zip(states, center)}))
    try:
        homogeneous = sp.Poly(shifted, *states).is_homogeneous
    except sp.PolynomialError:
        return None
    zeros: list | None = None
    for kind, power in KINDS:
        if kind == "form" and not homogeneous:
            continue
        if deadline is not None and time.monotonic() > deadline:
            return None
        m = multiplier(kind, power, states, center)
        product = sp.expand(m * target)
        cert = find_sos(product, states, strict=states, center=dict(zip(states, center)),
                        margin=margin, deadline=deadline)
        if cert is None and faces:
            if zeros is None:    # those of target: m > 0 off x0, where both vanish
                zeros = (_rational_zeros(target, states, center, deadline)
                         if len(states) <= 3 else None) or []
            cert = _face_reduced(product, states, zeros, deadline)
        if cert is not None:
            return kind, power, cert
    return None


def _rational_zeros(poly: sp.Expr, states, center,
                   deadline) -> list[tuple[sp.Rational, ...]] | None:
    """Exact rational zeros of ``poly`` near local minima from a grid of starts about
    ``center``; None when a start runs to a negative value (then ``poly`` is not >= 0: no
    certificate)."""
    from scipy.optimize import minimize
    f = sp.lambdify(states, poly, "numpy")
    grad = sp.lambdify(states, [sp.diff(poly, s) for s in states], "numpy")
    scale = max(abs(float(c)) for c in sp.Poly(poly, *states).coeffs()) or 1.0
    found: list[tuple[sp.Rational, ...]] = []
    with np.errstate(all="ignore"):
        for offset in itertools.product(_GRID, repeat=len(states)):
            start = [float(c) + d for c, d in zip(center, offset)]
            if deadline is not None and time.monotonic() > deadline:
                break
            res = minimize(lambda p: float(f(*p)) / scale, np.array(start, dtype=float),
                           jac=lambda p: np.array(grad(*p), dtype=float) / scale,
                           method="BFGS")
            if not np.isfinite(res.fun) or res.fun < -_ZERO_TOL:
                return None
            if not (np.all(np.isfinite(res.x)) and res.fun < _ZERO_TOL):
                continue
            point = tuple(sp.Rational(Fraction(float(v)).limit_denominator(64)) for v in res.x)
            if point not in found and poly.xreplace(dict(zip(states, point))) == 0:
                found.append(point)
    return found


def _face_reduced(product: sp.Expr, states, zeros, deadline) -> SOSCertificate | None:
    """An exact SOS of ``product`` on the polynomials vanishing at its rational ``zeros``."""
    from ._sos_program import _newton_basis
    if not zeros or len(states) > 3:
        return None
    shift = tuple(sum(p[k] for p in zeros) / len(zeros) for k in range(len(states)))
    local = sp.expand(product.xreplace({s: s + c for s, c in zip(states, shift)}))
    poly = sp.Poly(local, *states)
    basis = _newton_basis([tuple(int(e) for e in m) for m in poly.monoms()], len(states))
    if not basis:
        return None
    rows = sp.Matrix([[sp.prod([(p[k] - shift[k]) ** e[k] for k in range(len(states))])
                       for e in basis] for p in zeros])
    null = rows.nullspace()
    if not null:
        return None
    monomials = [sp.prod([s**e[k] for k, s in enumerate(states)]) for e in basis]
    reduced = [sp.expand(sum(n[i] * monomials[i] for i in range(len(basis)))) for n in null]
    gram = _reduced_gram(local, reduced, states, deadline)
    if gram is None:
        return None
    back = {s: s - c for s, c in zip(states, shift)}
    block = GramBlock(sp.Integer(1), tuple(sp.expand(q.xreplace(back)) for q in reduced), gram)
    cert = SOSCertificate(product, tuple(states), (block,), Fraction(0), (), ())
    return cert if check_sos(cert)[0] else None


def _coefficient_map(target, basis, states):
    """(A, b, pairs): the identity sum_{i<=j} w_ij H_ij q_i q_j == target, exactly."""
    pairs = [(i, j) for i in range(len(basis)) for j in range(i, len(basis))]
    rows: dict = {}
    cols = []
    for i, j in pairs:
        prod = sp.Poly(sp.expand(basis[i] * basis[j] * (1 if i == j else 2)), *states)
        col = {m: sp.Rational(c) for m, c in prod.terms()}
        cols.append(col)
        for m in col:
            rows.setdefault(m, len(rows))
    tpoly = sp.Poly(target, *states)
    for m in tpoly.monoms():
        rows.setdefault(m, len(rows))
    A = [[sp.Integer(0)] * len(pairs) for _ in rows]
    for k, col in enumerate(cols):
        for m, c in col.items():
            A[rows[m]][k] = c
    b = [sp.Integer(0)] * len(rows)
    for m, c in tpoly.terms():
        b[rows[m]] = sp.Rational(c)
    return A, b, pairs


def _reduced_gram(target, basis, states, deadline):
    """An exact PSD Gram matrix of ``target`` on ``basis`` (rounded, projected), or None."""
    import cvxpy as cp
    A, b, pairs = _coefficient_map(target, basis, states)
    An = np.array(A, dtype=float)
    bn = np.array(b, dtype=float)
    scale = float(np.max(np.abs(bn))) or 1.0
    n = len(basis)
    H = cp.Variable((n, n), symmetric=True)
    t = cp.Variable()
    h = cp.hstack([H[i, j] for i, j in pairs])
    problem = cp.Problem(cp.Maximize(t), [H - t * np.eye(n) >> 0, An @ h == bn / scale,
                                          t <= 1])
    opts = {}
    if deadline is not None:
        left = deadline - time.monotonic()
        if left <= 0:
            return None
        opts["time_limit"] = left
    try:
        problem.solve(solver=cp.CLARABEL, **opts)
    except cp.error.SolverError:
        return None
    if problem.status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) or t.value is None \
            or float(t.value) < _INTERIOR:
        return None
    Hn = np.array(H.value, dtype=float) * scale
    for den in _DENOMINATORS:
        gram = _project([Fraction(round(Hn[i, j] * den), den) for i, j in pairs], A, b)
        if gram is None:
            continue
        full = [[Fraction(0)] * n for _ in range(n)]
        for (i, j), v in zip(pairs, gram):
            full[i][j] = full[j][i] = v
        out = tuple(tuple(row) for row in full)
        from ._gram import ldl_psd
        if ldl_psd(out)[0]:
            return out
    return None


def _project(h0: list[Fraction], A, b) -> list[Fraction] | None:
    """h0 + A^T y with A (h0 + A^T y) = b exactly (least-norm correction), or None."""
    from sympy.polys.matrices import DomainMatrix
    QQ = sp.QQ
    Am = DomainMatrix([[QQ(int(v.p), int(v.q)) for v in row] for row in A],
                      (len(A), len(h0)), QQ)
    h = DomainMatrix([[QQ(v.numerator, v.denominator)] for v in h0], (len(h0), 1), QQ)
    bm = DomainMatrix([[QQ(int(v.p), int(v.q))] for v in b], (len(b), 1), QQ)
    r = bm - Am * h
    M = Am * Am.transpose()
    aug = M.hstack(r)
    R, pivots = aug.rref()
    if len(b) in pivots:
        return None  # inconsistent
    rows = R.to_Matrix()
    y = [sp.Integer(0)] * len(b)
    for k, p in enumerate(pivots):
        y[p] = rows[k, len(b)]
    yv = DomainMatrix([[QQ(int(sp.Rational(v).p), int(sp.Rational(v).q))] for v in y],
                      (len(b), 1), QQ)
    out = (h + Am.transpose() * yv).to_Matrix()
    return [Fraction(int(sp.Rational(out[k, 0]).p), int(sp.Rational(out[k, 0]).q))
            for k in range(len(h0))]
