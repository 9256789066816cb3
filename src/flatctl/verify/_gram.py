"""Sum-of-squares certificates and their exact, independent checker.

A :class:`SOSCertificate` claims the polynomial identity ::

    target - margin * sum_i (strict_i - center_i)**2  ==  sum_b multiplier_b * z_b^T G_b z_b

with every Gram matrix ``G_b`` symmetric positive semidefinite. Then ``target >=
margin * |x - x0|^2`` wherever every multiplier is >= 0 (the caller knows what the
multipliers are: region, domain and parameter constraints ``g >= 0``; ``1`` is a plain
sum of squares).

This module is the second reader that decides: :func:`check_sos` expands both sides with
its own polynomial arithmetic over :class:`fractions.Fraction` (dicts ``exponents ->
coefficient``; sympy only converts the expressions to coefficient lists through
``sympy.Poly`` over the rationals), compares every coefficient exactly, and tests every
Gram matrix by an exact LDL^T factorization. No floating point is used here, and nothing of
the search code (:mod:`._sos` and its ``_sos_*`` modules) is imported.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from fractions import Fraction

import sympy as sp

from ..errors import ModelError

__all__ = [
    "GramBlock",
    "SOSCertificate",
    "check_sos",
    "ldl_psd",
    "poly_add",
    "poly_from_expr",
    "poly_mul",
    "poly_scale",
    "poly_to_expr",
    "zero_generators",
]

#: A polynomial: exponent tuple (one entry per variable) -> nonzero Fraction coefficient.
Poly = dict[tuple[int, ...], Fraction]


# --------------------------------------------------------------------------------------
# Polynomial arithmetic over Fractions (own code, independent of the search side)
# --------------------------------------------------------------------------------------


def _short(expr: object, limit: int = 70) -> str:
    text = str(expr)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _exact(value) -> sp.Basic:
    """A sympy object as it is, an int or Fraction as a sympy Rational; anything else --
    text above all (``sympify`` would evaluate it) -- refused. The checker stays
    independent: no other flatctl module decides what it reads."""
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, (int, Fraction)) and not isinstance(value, bool):
        return sp.Rational(value.numerator, value.denominator)
    raise ModelError(f"expected a polynomial with rational coefficients, got "
                     f"{type(value).__name__} {_short(value)!r}. Fix: build it with sympy "
                     "(text is never parsed).")


def poly_from_expr(expr: object, variables: Sequence[sp.Symbol]) -> Poly:
    """The coefficient dict of ``expr``, a polynomial with rational coefficients.

    Raises :class:`~flatctl.errors.ModelError` naming the expression when it is not a
    polynomial in ``variables`` with rational coefficients (a float, another symbol, a
    function or a negative power).

    >>> x, y = sp.symbols("x y")
    >>> poly_from_expr((x + y) ** 2 / 2, (x, y)) == {
    ...     (2, 0): Fraction(1, 2), (1, 1): Fraction(1), (0, 2): Fraction(1, 2)}
    True
    """
    variables = tuple(variables)
    e = _exact(expr)
    extra = e.free_symbols - set(variables) if isinstance(e, sp.Basic) else set()
    if extra:
        names = ", ".join(sorted(str(s) for s in extra))
        raise ModelError(
            f"{_short(e)!r} is not a polynomial in {', '.join(map(str, variables))}: it also "
            f"contains {names}; pass them as variables (parameters are variables with "
            f"constraints p >= 0)")
    if not variables:
        if e.is_Rational:
            return {(): Fraction(int(e.p), int(e.q))} if e != 0 else {}
        raise ModelError(f"{_short(e)!r} is not a rational number (no variables given)")
    try:
        poly = sp.Poly(e, *variables)
    except sp.PolynomialError as exc:
        raise ModelError(
            f"{_short(e)!r} is not a polynomial in {', '.join(map(str, variables))} "
            f"({exc}); clear denominators and remove non-polynomial functions") from None
    if not (poly.domain.is_ZZ or poly.domain.is_QQ):
        raise ModelError(
            f"{_short(e)!r} has coefficients in {poly.domain}, not the rationals; use exact "
            f"rationals (sympy.Rational / fractions.Fraction) instead of floats or radicals")
    out: Poly = {}
    for monom, coeff in poly.terms():
        r = sp.Rational(poly.domain.to_sympy(coeff))
        if r != 0:
            out[tuple(int(k) for k in monom)] = Fraction(int(r.p), int(r.q))
    return out


def poly_add(a: Poly, b: Poly) -> Poly:
    """``a + b`` (zero coefficients dropped)."""
    out = dict(a)
    for m, c in b.items():
        s = out.get(m, 0) + c
        if s:
            out[m] = s
        else:
            out.pop(m, None)
    return out


def poly_scale(a: Poly, s: Fraction) -> Poly:
    """``s * a``."""
    return {m: c * s for m, c in a.items()} if s else {}


def poly_mul(a: Poly, b: Poly) -> Poly:
    """``a * b``."""
    out: Poly = {}
    for ma, ca in a.items():
        for mb, cb in b.items():
            m = tuple(i + j for i, j in zip(ma, mb))
            out[m] = out.get(m, 0) + ca * cb
    return {m: c for m, c in out.items() if c}


def poly_to_expr(a: Poly, variables: Sequence[sp.Symbol]) -> sp.Expr:
    """A sympy expression of the coefficient dict ``a``."""
    terms = []
    for m, c in sorted(a.items(), reverse=True):
        term = sp.Rational(c.numerator, c.denominator)
        for v, k in zip(variables, m):
            term *= v**k
        terms.append(term)
    return sp.Add(*terms)


# --------------------------------------------------------------------------------------
# Exact PSD test
# --------------------------------------------------------------------------------------


def ldl_psd(gram: Sequence[Sequence[Fraction]]) -> tuple[bool, str, list[list[Fraction]],
                                                           list[Fraction]]:
    """Exact LDL^T of a symmetric rational matrix: ``(is_psd, reason, L, D)``.

    No pivoting: a pivot < 0 rejects; a zero pivot is accepted only when the rest of its
    column (of the Schur complement) is zero, and then L has a unit column there. When the
    matrix is PSD, ``gram == L diag(D) L^T`` exactly with every ``D[i] >= 0``.

    >>> ok, _, L, D = ldl_psd([[Fraction(4), Fraction(2)], [Fraction(2), Fraction(1)]])
    >>> ok, D
    (True, [Fraction(4, 1), Fraction(0, 1)])
    >>> ldl_psd([[Fraction(0), Fraction(1)], [Fraction(1), Fraction(0)]])[:2]
    (False, 'pivot 0 is zero but its column is not (entry (1, 0) = 1)')
    """
    n = len(gram)
    S = [[Fraction(v) for v in row] for row in gram]
    L = [[Fraction(int(i == j)) for j in range(n)] for i in range(n)]
    D = [Fraction(0)] * n
    for k in range(n):
        p = S[k][k]
        if p < 0:
            return False, f"pivot {k} is {p} < 0", L, D
        if p == 0:
            for i in range(k + 1, n):
                if S[i][k] != 0:
                    return (False, f"pivot {k} is zero but its column is not (entry ({i}, {k}) "
                            f"= {S[i][k]})", L, D)
            continue
        D[k] = p
        rowk = S[k]
        for i in range(k + 1, n):
            li = S[i][k] / p
            L[i][k] = li
            if not li:
                continue
            row = S[i]
            for j in range(k + 1, n):
                # Schur complement: S_ij -= S_ik S_kj / p
                if rowk[j]:
                    row[j] -= li * rowk[j]
    return True, "PSD (exact LDL^T, all pivots >= 0)", L, D


# --------------------------------------------------------------------------------------
# Certificates
# --------------------------------------------------------------------------------------


def _frac_str(f: Fraction) -> str:
    return str(f)  # "3/7", "-2", "0"


@dataclass(frozen=True)
class GramBlock:
    """One term ``multiplier * z^T G z`` of a sum-of-squares identity.

    ``multiplier`` is the polynomial ``g >= 0`` this block multiplies (``1`` for the plain
    sum of squares), ``basis`` the monomials ``z`` and ``gram`` the exact symmetric PSD
    matrix ``G`` (rows of Fractions).
    """

    multiplier: sp.Expr
    basis: tuple[sp.Expr, ...]
    gram: tuple[tuple[Fraction, ...], ...]

    def to_json(self) -> dict:
        """Plain dict; exact numbers as strings like ``"3/7"``."""
        return {
            "multiplier": str(self.multiplier),
            "basis": [str(z) for z in self.basis],
            "gram": [[_frac_str(v) for v in row] for row in self.gram],
        }

    def __repr__(self) -> str:
        return (f"GramBlock(multiplier={_short(self.multiplier, 40)}, "
                f"basis size {len(self.basis)})")


@dataclass(frozen=True)
class SOSCertificate:
    """Exact certificate of ``target - margin*|strict - center|^2 == sum_b g_b z_b^T G_b z_b``.

    Accepted only when :func:`check_sos` says so; see the module docstring for the meaning.
    """

    target: sp.Expr
    variables: tuple[sp.Symbol, ...]
    blocks: tuple[GramBlock, ...]
    margin: Fraction
    center: tuple[Fraction, ...]
    strict: tuple[sp.Symbol, ...]

    def to_json(self) -> dict:
        """Plain dict; exact numbers as strings like ``"3/7"``."""
        return {
            "kind": "sos",
            "target": str(self.target),
            "variables": [str(v) for v in self.variables],
            "blocks": [b.to_json() for b in self.blocks],
            "margin": _frac_str(Fraction(self.margin)),
            "center": [_frac_str(Fraction(c)) for c in self.center],
            "strict": [str(s) for s in self.strict],
        }

    def __repr__(self) -> str:
        sizes = ", ".join(str(len(b.basis)) for b in self.blocks)
        return (f"SOSCertificate(target={_short(self.target, 50)}, {len(self.blocks)} "
                f"block(s) of basis size {sizes or '-'}, margin={self.margin})")


def _is_exact_number(v: object) -> bool:
    return isinstance(v, (Fraction, int)) and not isinstance(v, bool)


def _checked_poly(expr: object, variables: tuple[sp.Symbol, ...], what: str) -> Poly:
    try:
        return poly_from_expr(expr, variables)
    except ModelError as exc:
        raise _Reject(f"{what}: {exc}") from None


class _Reject(Exception):
    pass


def _quadratic_form(basis_polys: list[Poly], gram: tuple[tuple[Fraction, ...], ...]) -> Poly:
    out: Poly = {}
    n = len(basis_polys)
    for i in range(n):
        for j in range(i, n):
            g = Fraction(gram[i][j])
            if not g:
                continue
            prod = poly_mul(basis_polys[i], basis_polys[j])
            out = poly_add(out, poly_scale(prod, g if i == j else 2 * g))
    return out


def check_sos(cert: object) -> tuple[bool, str]:
    """Re-verify a certificate exactly: ``(accepted, reason)``.

    Expands both sides of the identity with Fraction arithmetic, compares every coefficient
    and tests every Gram matrix PSD by exact LDL^T. Never raises on a malformed
    certificate (or on anything that is not an :class:`SOSCertificate`): it is rejected
    with the reason.

    >>> x, y = sp.symbols("x y")
    >>> F = Fraction
    >>> cert = SOSCertificate(x**2 - 2*x*y + 2*y**2, (x, y),
    ...     (GramBlock(sp.Integer(1), (x, y), ((F(1), F(-1)), (F(-1), F(2)))),),
    ...     F(0), (), ())
    >>> check_sos(cert)
    (True, 'identity holds exactly (3 coefficients) and 1 Gram matrix is PSD')
    """
    try:
        return _check(cert)
    except _Reject as exc:
        return False, str(exc)


def _check(cert: object) -> tuple[bool, str]:
    if not isinstance(cert, SOSCertificate):
        raise _Reject(f"not an SOSCertificate: {type(cert).__name__}")
    variables = tuple(cert.variables)
    if not all(isinstance(v, sp.Symbol) for v in variables):
        raise _Reject("variables must be sympy Symbols")
    if len(set(variables)) != len(variables):
        raise _Reject("variables repeat")
    if not _is_exact_number(cert.margin):
        raise _Reject(f"margin {cert.margin!r} is not an exact Fraction")
    margin = Fraction(cert.margin)
    if margin < 0:
        raise _Reject(f"margin {margin} < 0")
    strict = tuple(cert.strict)
    center = tuple(cert.center)
    if len(strict) != len(center):
        raise _Reject(f"{len(strict)} strict variables but {len(center)} center values")
    if not all(s in variables for s in strict) or len(set(strict)) != len(strict):
        raise _Reject("strict variables must be distinct members of variables")
    if not all(_is_exact_number(c) for c in center):
        raise _Reject("center values must be exact Fractions")

    lhs = _checked_poly(cert.target, variables, "target")
    if margin:
        n = len(variables)
        for s, c in zip(strict, center):
            k = variables.index(s)
            e1 = tuple(int(i == k) for i in range(n))
            e2 = tuple(2 * int(i == k) for i in range(n))
            c = Fraction(c)
            # (s - c)^2 = s^2 - 2 c s + c^2
            sq: Poly = {e2: Fraction(1)}
            if c:
                sq[e1] = -2 * c
                sq[(0,) * n] = c * c
            lhs = poly_add(lhs, poly_scale(sq, -margin))

    rhs: Poly = {}
    for bi, block in enumerate(cert.blocks):
        if not isinstance(block, GramBlock):
            raise _Reject(f"block {bi} is not a GramBlock")
        gram = block.gram
        size = len(block.basis)
        if len(gram) != size or any(len(row) != size for row in gram):
            raise _Reject(f"block {bi}: Gram matrix is not {size} x {size} (the basis size)")
        for i in range(size):
            for j in range(size):
                if not _is_exact_number(gram[i][j]):
                    raise _Reject(f"block {bi}: entry ({i}, {j}) = {gram[i][j]!r} is not an "
                                  f"exact Fraction")
                if gram[i][j] != gram[j][i]:
                    raise _Reject(f"block {bi}: Gram matrix is not symmetric at ({i}, {j})")
        mult = _checked_poly(block.multiplier, variables, f"block {bi} multiplier")
        basis = [_checked_poly(z, variables, f"block {bi} basis element {k}")
                 for k, z in enumerate(block.basis)]
        if len({tuple(sorted(p.items())) for p in basis}) != len(basis):
            raise _Reject(f"block {bi}: basis elements repeat")
        rhs = poly_add(rhs, poly_mul(mult, _quadratic_form(basis, gram)))

    diff = poly_add(lhs, poly_scale(rhs, Fraction(-1)))
    if diff:
        m, c = min(diff.items())
        mono = poly_to_expr({m: Fraction(1)}, variables)
        raise _Reject(f"identity fails: {len(diff)} coefficient(s) differ, e.g. at {mono} "
                      f"(left - right = {c})")

    for bi, block in enumerate(cert.blocks):
        ok, why, _, _ = ldl_psd(block.gram)
        if not ok:
            raise _Reject(f"block {bi} (multiplier {_short(block.multiplier, 40)}): Gram "
                          f"matrix is not PSD: {why}")
    ncoef = len(lhs)
    nblocks = len(cert.blocks)
    return True, (f"identity holds exactly ({ncoef} coefficient{'s' * (ncoef != 1)}) and "
                  f"{nblocks} Gram matri{'ces are' if nblocks != 1 else 'x is'} PSD")


def zero_generators(cert: object) -> tuple[sp.Expr, ...]:
    """The polynomials ``l_i^T z`` (``d_i > 0``) of the main block's ``G = L D L^T``.

    The main block is the first block whose multiplier is 1. Where ``target == 0`` (with
    ``margin == 0`` and no multiplier blocks) exactly these polynomials vanish. Returns
    ``()`` when there is no main block, its Gram matrix is not PSD, or ``cert`` is not an
    :class:`SOSCertificate`.

    >>> x, y = sp.symbols("x y")
    >>> F = Fraction
    >>> cert = SOSCertificate((x - y)**2, (x, y),
    ...     (GramBlock(sp.Integer(1), (x, y), ((F(1), F(-1)), (F(-1), F(1)))),),
    ...     F(0), (), ())
    >>> zero_generators(cert)
    (x - y,)
    """
    if not isinstance(cert, SOSCertificate):
        return ()
    for block in cert.blocks:
        if _exact(block.multiplier) == 1:
            ok, _, L, D = ldl_psd(block.gram)
            if not ok:
                return ()
            n = len(block.basis)
            gens = []
            for i in range(n):
                if D[i] > 0:
                    gens.append(sp.Add(*[sp.Rational(L[j][i].numerator, L[j][i].denominator)
                                         * block.basis[j] for j in range(n) if L[j][i]]))
            return tuple(gens)
    return ()
