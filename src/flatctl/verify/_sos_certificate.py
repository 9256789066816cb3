"""The exact Gram matrices of the SOS search written back as a
:class:`~flatctl.verify._gram.SOSCertificate` in the original variables.

Owns the change of basis out of the shifted coordinates: each basis monomial ``y^a`` of
``y = x - x0`` is expanded into monomials of ``x`` (binomially, ``T`` the matrix of
coefficients, ``z_y = T z_x``), so ``z_y^T G z_y = z_x^T (T^T G T) z_x``; and the
assembly of the blocks (zero blocks and zero rows dropped) with the target, margin,
center and strict variables, ready for the independent checker.
"""

from __future__ import annotations

import math
from fractions import Fraction

import sympy as sp

from ._gram import GramBlock, SOSCertificate
from ._sos_program import Exp, _Problem


def _monomial_expr(e: Exp, variables) -> sp.Expr:
    out = sp.Integer(1)
    for v, k in zip(variables, e):
        out *= v**k
    return out


def _unshift(prob: _Problem, basis: list[Exp], G: list[list[Fraction]]):
    """Basis monomials of ``y = x - x0`` -> monomials of x, with ``G_x = T^T G T``."""
    shift = [Fraction(0)] * prob.n
    for s, c in zip(prob.strict, prob.center):
        shift[prob.variables.index(s)] = c
    if not any(shift):
        return basis, G
    rows = []
    for a in basis:
        poly: dict[Exp, Fraction] = {(0,) * prob.n: Fraction(1)}
        for k, ak in enumerate(a):
            if not ak:
                continue
            factor = {}
            for j in range(ak + 1):
                coef = Fraction(math.comb(ak, j)) * (-shift[k]) ** (ak - j)
                if coef:
                    factor[j] = coef
            new: dict[Exp, Fraction] = {}
            for m, v in poly.items():
                for j, cf in factor.items():
                    mm = m[:k] + (m[k] + j,) + m[k + 1:]
                    new[mm] = new.get(mm, Fraction(0)) + v * cf
            poly = new
        rows.append({m: v for m, v in poly.items() if v})
    xb = sorted({m for r in rows for m in r}, key=lambda e: (sum(e), tuple(-k for k in e)))
    idx = {m: k for k, m in enumerate(xb)}
    nb, nx = len(basis), len(xb)
    T = [[Fraction(0)] * nx for _ in range(nb)]
    for i, r in enumerate(rows):
        for m, v in r.items():
            T[i][idx[m]] = v
    GT = [[sum((G[i][k] * T[k][q] for k in range(nb) if T[k][q]), Fraction(0))
           for q in range(nx)] for i in range(nb)]
    Gx = [[Fraction(0)] * nx for _ in range(nx)]
    for p in range(nx):
        for q in range(p, nx):
            s = sum((T[i][p] * GT[i][q] for i in range(nb) if T[i][p]), Fraction(0))
            Gx[p][q] = Gx[q][p] = s
    return xb, Gx


def _certificate(prob: _Problem, margin: Fraction, c: Fraction | None,
                 grams: list[list[list[Fraction]]]) -> SOSCertificate:
    blocks = []
    for b, G in zip(prob.blocks, grams):
        if not any(any(row) for row in G):
            continue  # a zero block adds nothing
        basis, Gx = _unshift(prob, b.basis, G)
        keep = [k for k in range(len(basis)) if Gx[k][k] != 0 or any(Gx[k])]
        blocks.append(GramBlock(
            b.expr(c),
            tuple(_monomial_expr(basis[k], prob.variables) for k in keep),
            tuple(tuple(Gx[i][j] for j in keep) for i in keep)))
    return SOSCertificate(prob.target_expr, prob.variables, tuple(blocks), margin,
                          prob.center, prob.strict)
