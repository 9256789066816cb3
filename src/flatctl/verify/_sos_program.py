"""The SOS program of :func:`~flatctl.verify._sos.find_sos`: the identity in shifted
coordinates, its monomial bases, and its semidefinite program (CVXPY + Clarabel).

Owns the exact polynomials of the search (``Fraction`` coefficients keyed by exponent
tuples), :class:`_Problem` with one :class:`_Block` per multiplier, and :class:`_SDP`.

The identity, in coordinates shifted to the center (``y = x - x0`` for the strict
variables, where the zeros the identity forces sit on coordinate faces)::

    target(y) - margin * q(y) = sum_b m_b(y) z_b(y)^T G_b z_b(y),   q = sum_k y_k^2,

the sum over the strict variables; each multiplier ``m_b = mult0 + c * mult1`` (``c``
the level of a sublevel problem; ``m = 1`` for the plain block) and ``G_b`` its Gram
matrix on the monomial basis ``z_b``.

Bases. Without constraints (a plain sum of squares): the monomials ``z`` with ``2z`` in
the Newton polytope of the (shifted) target, then pruned by diagonal consistency (a
monomial whose square can appear in no other way is dropped). With constraints (the
S-procedure): all monomials of degree ``0 .. d_max`` of each block, where ``d_max`` is
half the block's degree; when the target vanishes identically at the center, monomials of
degree 0 in the strict variables are left out (their Gram rows are forced to zero).

The SDP: the coefficient-matching equations and ``G_b >= t I`` for every block,
maximizing the eigenvalue margin ``t`` (so the solution is as far inside the PSD cone as
possible); ``mode`` "fixed" (a given margin), "tied" (margin = t) or "maxmargin" (the
largest margin, ``G_b >= 0``). Floating point only SEARCHES here: what the SDP returns is
rounded to exact numbers (:mod:`._sos_rounding`) and checked before it is a certificate.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from fractions import Fraction
from itertools import combinations_with_replacement

import numpy as np
import sympy as sp

from ..errors import CallError
from ..symbolic import as_sympy
from ._gram import poly_from_expr

#: The SOS search logs under the name of its public module, as before the split.
_log = logging.getLogger("flatctl.verify._sos")

Exp = tuple[int, ...]
QPoly = dict[Exp, Fraction]

#: Upper bound of the eigenvalue margin t (and of an auto margin), in units of the largest
#: target coefficient, so the SDP stays bounded when multipliers are free to grow.
_T_CAP = 1.0


class _Deadline(Exception):
    pass


# --------------------------------------------------------------------------------------
# Polynomials in shifted coordinates
# --------------------------------------------------------------------------------------


def _shifted(expr: sp.Expr, variables: tuple[sp.Symbol, ...], shift: dict) -> QPoly:
    """Coefficients of ``expr(y + x0)`` (validates ``expr`` first; ModelError names it)."""
    poly_from_expr(expr, variables)  # raises ModelError naming the expression
    e = as_sympy(expr)
    if shift:
        e = e.xreplace({v: v + sp.Rational(s.numerator, s.denominator)
                        for v, s in shift.items()})
    if not variables:
        r = sp.Rational(e)
        return {(): Fraction(int(r.p), int(r.q))} if r else {}
    p = sp.Poly(e, *variables, domain=sp.QQ)
    out: QPoly = {}
    for m, c in p.terms():
        if c:
            out[tuple(int(k) for k in m)] = Fraction(int(c.numerator), int(c.denominator))
    return out


def _degree(p: QPoly) -> int:
    return max((sum(m) for m in p), default=0)


def _monomials(n: int, lo: int, hi: int) -> list[Exp]:
    out: list[Exp] = []
    for d in range(max(lo, 0), hi + 1):
        for combo in combinations_with_replacement(range(n), d):
            e = [0] * n
            for k in combo:
                e[k] += 1
            out.append(tuple(e))
    return sorted(set(out), key=lambda e: (sum(e), tuple(-k for k in e)))


def _add(a: Exp, b: Exp) -> Exp:
    return tuple(i + j for i, j in zip(a, b))


# --------------------------------------------------------------------------------------
# Bases
# --------------------------------------------------------------------------------------


def _in_hull(point: Exp, points: list[Exp]) -> bool:
    if point in points:
        return True
    from scipy.optimize import linprog

    P = np.array(points, dtype=float).T  # n x m
    m = P.shape[1]
    A = np.vstack([P, np.ones((1, m))])
    b = np.concatenate([np.array(point, dtype=float), [1.0]])
    res = linprog(np.zeros(m), A_eq=A, b_eq=b, bounds=[(0, None)] * m, method="highs")
    return res.status == 0


def _newton_basis(support: list[Exp], n: int) -> list[Exp]:
    """Monomials z with 2z in the Newton polytope of ``support``, pruned by diagonals."""
    if not support:
        return []
    degs = [sum(e) for e in support]
    lo_k = [min(e[k] for e in support) for k in range(n)]
    hi_k = [max(e[k] for e in support) for k in range(n)]
    cands = [a for a in _monomials(n, math.ceil(min(degs) / 2), max(degs) // 2)
             if all(math.ceil(lo_k[k] / 2) <= a[k] <= hi_k[k] // 2 for k in range(n))]
    basis = [a for a in cands if _in_hull(tuple(2 * k for k in a), support)]
    return _diagonal_consistent(basis, set(support))


def _diagonal_consistent(basis: list[Exp], support: set[Exp]) -> list[Exp]:
    """Drop monomials z of a plain block whose square can arise neither from ``support``
    (every other term of the identity) nor from a product of two other basis monomials:
    their Gram diagonal, hence row, is forced to zero."""
    basis = list(basis)
    changed = True
    while changed:
        changed = False
        for a in list(basis):
            sq = tuple(2 * k for k in a)
            if sq in support:
                continue
            if any(_add(b, c) == sq for b, c in combinations_with_replacement(basis, 2)
                   if b != c):
                continue
            basis.remove(a)
            changed = True
    return basis


# --------------------------------------------------------------------------------------
# The problem (shifted coordinates) and its SDP
# --------------------------------------------------------------------------------------


@dataclass
class _Block:
    mult0: QPoly                 # multiplier (shifted coordinates), part without c
    mult1: QPoly                 # part multiplied by the parameter c
    expr0: sp.Expr               # multiplier in the original variables, part without c
    expr1: sp.Expr               # part multiplied by c
    basis: list[Exp]

    def mult(self, c: Fraction | None) -> QPoly:
        out = dict(self.mult0)
        if self.mult1:
            if c is None:
                raise CallError("this multiplier block needs the level c")
            for m, v in self.mult1.items():
                s = out.get(m, 0) + c * v
                if s:
                    out[m] = s
                else:
                    out.pop(m, None)
        return out

    def expr(self, c: Fraction | None) -> sp.Expr:
        if self.mult1:
            if c is None:
                raise CallError("this multiplier block needs the level c")
            return self.expr0 + sp.Rational(c.numerator, c.denominator) * self.expr1
        return self.expr0

    @property
    def plain(self) -> bool:
        """The multiplier is the constant 1 (the block is a plain sum of squares)."""
        if self.mult1 or len(self.mult0) != 1:
            return False
        (m, v), = self.mult0.items()
        return v == 1 and not any(m)


@dataclass
class _Problem:
    target_expr: sp.Expr
    variables: tuple[sp.Symbol, ...]
    strict: tuple[sp.Symbol, ...]
    center: tuple[Fraction, ...]
    target: QPoly                # shifted
    q: QPoly                     # sum of y_k^2 over the strict variables (shifted)
    blocks: list[_Block]
    mode: str                    # "fixed" | "tied" | "maxmargin"
    margin: Fraction = Fraction(0)
    scale: float = 1.0
    _sdp: _SDP | None = field(default=None, repr=False)

    @property
    def n(self) -> int:
        return len(self.variables)


def _build_problem(target, variables, constraint_exprs, strict, center, mode, margin,
                   multiplier_degree, param_block=None) -> _Problem:
    """Shift, choose bases. ``param_block = (expr0, expr1)``: a multiplier ``expr0 + c*expr1``."""
    variables = tuple(variables)
    n = len(variables)
    shift = {s: c for s, c in zip(strict, center) if c}
    tq = _shifted(target, variables, shift)
    zero = (0,) * n
    q: QPoly = {}
    for s in strict:
        k = variables.index(s)
        q[tuple(2 * int(i == k) for i in range(n))] = Fraction(1)
    mults: list[tuple[QPoly, QPoly, sp.Expr, sp.Expr]] = []
    if param_block is not None:
        e0, e1 = param_block
        mults.append((_shifted(e0, variables, shift), _shifted(e1, variables, shift),
                      as_sympy(e0), as_sympy(e1)))
    for g in constraint_exprs:
        mults.append((_shifted(g, variables, shift), {}, g, sp.Integer(0)))
    strict_idx = [variables.index(s) for s in strict]
    scale = max((abs(float(v)) for v in tq.values()), default=1.0) or 1.0

    blocks: list[_Block] = []
    one = {zero: Fraction(1)}
    if not mults:
        newton_support = list(tq)
        if mode != "fixed" or margin:
            newton_support = sorted(set(newton_support) | set(q))
        basis = _newton_basis(newton_support, n)
        if basis:
            blocks.append(_Block(one, {}, sp.Integer(1), sp.Integer(0), basis))
        return _Problem(as_sympy(target), variables, tuple(strict), tuple(center), tq, q,
                        blocks, mode, margin, scale)

    def deg_of(m0, m1):
        return max(_degree(m0), _degree(m1))

    top = max([_degree(tq)] + [deg_of(m0, m1) + (multiplier_degree or 0)
                               for m0, m1, _, _ in mults])
    top += top % 2
    # target identically zero at the center (in the strict variables)?
    vanishes = bool(strict_idx) and all(any(m[k] for k in strict_idx) for m in tq)

    def restrict(basis, m0, m1):
        if not vanishes:
            return basis
        at_center = [m for m in set(m0) | set(m1) if not any(m[k] for k in strict_idx)]
        if not at_center:  # multiplier vanishes identically at the center
            return basis
        return [a for a in basis if any(a[k] for k in strict_idx)]

    b0 = restrict(_monomials(n, 0, top // 2), one, {})
    if b0:
        blocks.append(_Block(one, {}, sp.Integer(1), sp.Integer(0), b0))
    plain_at = len(blocks) - 1 if b0 else None
    for m0, m1, e0, e1 in mults:
        d = deg_of(m0, m1)
        if multiplier_degree is not None:
            half = multiplier_degree // 2
        else:
            if top - d < 0:
                continue
            half = (top - d) // 2
        basis = restrict(_monomials(n, 0, half), m0, m1)
        if basis:
            blocks.append(_Block(m0, m1, e0, e1, basis))
    if plain_at is not None:
        support = set(tq) | (set(q) if mode != "fixed" or margin else set())
        for b in blocks[plain_at + 1:]:
            for beta in set(b.mult0) | set(b.mult1):
                for a1, a2 in combinations_with_replacement(b.basis, 2):
                    support.add(_add(beta, _add(a1, a2)))
        pruned = _diagonal_consistent(blocks[plain_at].basis, support)
        if pruned:
            blocks[plain_at].basis = pruned
        else:
            del blocks[plain_at]
    return _Problem(as_sympy(target), variables, tuple(strict), tuple(center), tq, q,
                    blocks, mode, margin, scale)


class _SDP:
    """The CVXPY problem of a :class:`_Problem` (``c`` a Parameter when a block needs it)."""

    def __init__(self, prob: _Problem):
        import cvxpy as cp
        import scipy.sparse as sps

        self.cp = cp
        monos: dict[Exp, int] = {}

        def row(m: Exp) -> int:
            if m not in monos:
                monos[m] = len(monos)
            return monos[m]

        for m in prob.target:
            row(m)
        for m in prob.q:
            row(m)
        # per block: {0: (rows, columns, values) without c, 1: those of the c part}
        parts: list[tuple[_Block, dict[int, tuple[list[int], list[int], list[float]]]]] = []
        for b in prob.blocks:
            nb = len(b.basis)
            trip: dict[int, tuple[list[int], list[int], list[float]]] = {
                0: ([], [], []), 1: ([], [], [])}
            for i in range(nb):
                for j in range(nb):
                    ab = _add(b.basis[i], b.basis[j])
                    for which, mult in ((0, b.mult0), (1, b.mult1)):
                        for beta, coef in mult.items():
                            rr, cc, vv = trip[which]
                            rr.append(row(_add(beta, ab)))
                            cc.append(i * nb + j)
                            vv.append(float(coef))
            parts.append((b, trip))
        nm = len(monos)
        self.monos = monos
        tvec = np.zeros(nm)
        for m, coef in prob.target.items():
            tvec[monos[m]] = float(coef) / prob.scale
        qvec = np.zeros(nm)
        for m, coef in prob.q.items():
            qvec[monos[m]] = float(coef)

        self.c = cp.Parameter(nonneg=True, value=1.0)
        self.t = cp.Variable()
        self.m = cp.Variable()
        self.G = []
        lhs = 0
        cons = []
        for b, trip in parts:
            nb = len(b.basis)
            G = cp.Variable((nb, nb), symmetric=True)
            self.G.append(G)
            # G is symmetric, so the row-major index i*nb + j and column-major agree
            vecG = cp.reshape(G, (nb * nb,), order="F")
            for which in (0, 1):
                r, cidx, v = trip[which]
                if not r:
                    continue
                A = sps.csr_matrix((v, (r, cidx)), shape=(nm, nb * nb))
                lhs = lhs + (A @ vecG if which == 0 else self.c * (A @ vecG))
            cons.append(G - self.t * np.eye(nb) >> 0 if prob.mode != "maxmargin" else G >> 0)
        cons.append(lhs + self.m * qvec == tvec)
        if prob.mode == "fixed":
            cons.append(self.m == float(prob.margin) / prob.scale)
            objective = cp.Maximize(self.t)
            cons.append(self.t <= _T_CAP)
        elif prob.mode == "tied":
            cons.append(self.m == self.t)
            cons.append(self.t <= _T_CAP)
            objective = cp.Maximize(self.t)
        else:  # maxmargin
            cons += [self.m <= _T_CAP, self.m >= 0]
            objective = cp.Maximize(self.m)
        self.problem = cp.Problem(objective, cons)

    def solve(self, c: Fraction | None, deadline: float | None):
        """``(t, m, grams)`` in the SDP's units, or None when infeasible / failed."""
        cp = self.cp
        if c is not None:
            self.c.value = float(c)
        opts = {}
        if deadline is not None:
            left = deadline - time.monotonic()
            if left <= 0:
                raise _Deadline("before the SDP solve")
            opts["time_limit"] = left
        try:
            self.problem.solve(solver=cp.CLARABEL, **opts)
        except cp.error.SolverError as exc:
            _log.debug("SDP solver error: %s", exc)
            return None
        status = self.problem.status
        if deadline is not None and time.monotonic() > deadline:
            raise _Deadline("during the SDP solve")
        if status not in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE):
            _log.debug("SDP status %s", status)
            return None
        t = float(self.t.value) if self.t.value is not None else 0.0
        m = float(self.m.value) if self.m.value is not None else 0.0
        grams = [np.array(G.value, dtype=float) for G in self.G]
        if not (math.isfinite(t) and math.isfinite(m)
                and all(np.all(np.isfinite(G)) for G in grams)):
            _log.debug("SDP returned non-finite values")
            return None
        return t, m, grams
