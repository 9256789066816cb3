"""Search for sum-of-squares certificates (CVXPY + Clarabel), rounded to exact ones.

Owns the public entry points :func:`find_sos`, :func:`sublevel_certificate` and
:func:`max_sublevel`: their argument checks, the search loop (SDP, rounding, facial
reduction) and the choice of margin and level (the largest rational margin below the
SDP's; bisection on the level ``c``). Floating point only SEARCHES here; a certificate is
returned only when the exact checker :func:`~flatctl.verify._gram.check_sos` accepts it.

The pipeline of :func:`find_sos`:

1. The problem is written in coordinates shifted to the center (``y = x - x0`` for the
   strict variables), where the zeros the identity forces sit on coordinate faces
   (:mod:`._sos_program`).
2. Bases. Without constraints (a plain sum of squares): the monomials ``z`` with ``2z`` in
   the Newton polytope of the (shifted) target, then pruned by diagonal consistency (a
   monomial whose square can appear in no other way is dropped). With constraints (the
   S-procedure): all monomials of degree ``0 .. d_max`` of each block, where ``d_max`` is
   half the block's degree; when the target vanishes identically at the center, monomials
   of degree 0 in the strict variables are left out (their Gram rows are forced to zero)
   (:mod:`._sos_program`).
3. One SDP: the coefficient-matching equations and ``G_b >= t I`` for every block, maximizing
   the eigenvalue margin ``t`` (so the solution is as far inside the PSD cone as possible)
   (:mod:`._sos_program`).
4. Rounding and exact projection (Peyrl-Parrilo): the multiplier blocks are rounded as
   ``F F^T`` with ``F`` a rounded factor (exactly PSD); the plain block (multiplier 1)
   absorbs the exact residual by the explicit orthogonal projection onto the affine space
   of the identity. When there is no plain block, or it cannot absorb the residual, all
   blocks are projected jointly by solving the coefficient-matching system exactly over the
   rationals. Several rounding grids are tried (coarse first: simpler numbers)
   (:mod:`._sos_rounding`; the certificate in the original variables:
   :mod:`._sos_certificate`).
5. When no rounding is accepted and the SDP sat on the boundary (``t ~ 0``), monomials with
   a numerically zero Gram diagonal are removed (a simple facial reduction) and the SDP is
   solved again (here).

Sizes: two to four variables of degree <= 4 give bases of <= 15 monomials; one certificate
takes tens of milliseconds (CVXPY's problem construction dominates).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Mapping, Sequence
from fractions import Fraction

import numpy as np
import sympy as sp

from ..errors import ModelError
from ..symbolic import as_sympy
from ._gram import SOSCertificate, check_sos, poly_from_expr
from ._sos_certificate import _certificate
from ._sos_program import _SDP, _Block, _build_problem, _Deadline, _Problem
from ._sos_rounding import _residual, _round_project

__all__ = ["find_sos", "max_sublevel", "sublevel_certificate"]

_log = logging.getLogger(__name__)

#: Clarabel's default accuracy is ~1e-8; an eigenvalue margin below this (in units of the
#: target's largest coefficient) is treated as "on the boundary".
_T_BOUNDARY = 1e-7
#: Below this (same units) the SDP says: no certificate with these bases.
_T_INFEASIBLE = -1e-7
#: Gram diagonals below this fraction of the block's largest diagonal count as zero for the
#: facial reduction (well above the solver accuracy, well below meaningful entries).
_DIAG_ZERO = 1e-6
#: Facial-reduction rounds before giving up.
_MAX_PRUNE_ROUNDS = 3
#: max_sublevel: stop bisecting when (hi - lo) / hi is below this.
_BISECT_REL = 5e-4
_MAX_BISECT = 40


# --------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------


def _fraction(value: object, what: str) -> Fraction:
    if isinstance(value, Fraction):
        return value
    if isinstance(value, bool):
        raise ModelError(f"{what}: expected an exact number, got {value!r}")
    if isinstance(value, int):
        return Fraction(value)
    if isinstance(value, float):
        raise ModelError(f"{what}: expected an exact number (Fraction, int, sympy Rational or "
                         f"'p/q'), got the float {value!r}")
    try:
        e = as_sympy(value)
    except (sp.SympifyError, TypeError):
        raise ModelError(f"{what}: expected an exact number, got {value!r}") from None
    if not e.is_Rational:
        raise ModelError(f"{what}: expected an exact rational number, got {value!r}")
    return Fraction(int(e.p), int(e.q))


def _check_multiplier_degree(d: object) -> None:
    if d is None:
        return
    if isinstance(d, bool) or not isinstance(d, int) or d < 0 or d % 2:
        raise ModelError(f"multiplier_degree must be an even integer >= 0, got {d!r}")


def _symbols(variables: Sequence[sp.Symbol], what: str) -> tuple[sp.Symbol, ...]:
    out = tuple(variables)
    for v in out:
        if not isinstance(v, sp.Symbol):
            raise ModelError(f"{what}: expected sympy Symbols, got {v!r}")
    if len(set(out)) != len(out):
        raise ModelError(f"{what}: symbols repeat in {out}")
    return out


def _constraint_expr(g: object) -> sp.Expr:
    """``g >= 0`` as an expression: an Expr itself, or a relation ``a >= b`` / ``a <= b``."""
    e = as_sympy(g)
    if isinstance(e, (sp.GreaterThan, sp.StrictGreaterThan)):
        return e.lhs - e.rhs
    if isinstance(e, (sp.LessThan, sp.StrictLessThan)):
        return e.rhs - e.lhs
    if isinstance(e, sp.Rel):
        raise ModelError(f"constraint {e} is not an inequality (use g >= 0)")
    if not isinstance(e, sp.Expr):
        raise ModelError(f"constraint {e} is not a polynomial g (meaning g >= 0)")
    return e


def _strict_center(variables, strict, center) -> tuple[tuple[sp.Symbol, ...],
                                                     tuple[Fraction, ...]]:
    if isinstance(center, Mapping):
        keys = _symbols(list(center), "center")
        if not strict:
            strict = keys
        strict = _symbols(strict, "strict")
        if set(keys) != set(strict):
            raise ModelError(f"center names {keys} but the strict variables are {strict}")
        values = tuple(_fraction(center[s], f"center[{s}]") for s in strict)
    else:
        strict = _symbols(strict, "strict")
        if center is None:
            values = (Fraction(0),) * len(strict)
        else:
            values = tuple(_fraction(c, "center") for c in center)
            if len(values) != len(strict):
                raise ModelError(f"center has {len(values)} values for {len(strict)} strict "
                                 f"variables {strict}")
    for s in strict:
        if s not in variables:
            raise ModelError(f"strict variable {s} is not among the variables {variables}")
    return strict, values


# --------------------------------------------------------------------------------------
# The search: SDP, rounding, facial reduction
# --------------------------------------------------------------------------------------


def _prune(prob: _Problem, fgrams: list[np.ndarray]) -> bool:
    """Drop monomials whose Gram diagonal is numerically zero; True when something changed."""
    changed = False
    new_blocks = []
    for b, G in zip(prob.blocks, fgrams):
        d = np.diag(G)
        top = max(float(np.max(np.abs(G))), 1e-300)
        keep = [k for k in range(len(b.basis)) if d[k] > _DIAG_ZERO * max(top, 1.0)]
        if len(keep) != len(b.basis):
            changed = True
        if keep:
            new_blocks.append(_Block(b.mult0, b.mult1, b.expr0, b.expr1,
                                     [b.basis[k] for k in keep]))
    prob.blocks = new_blocks
    prob._sdp = None
    return changed


def _solve_exact(prob: _Problem, c: Fraction | None, deadline: float | None,
                 margin_for: Callable[[float, float], Fraction]) -> SOSCertificate | None:
    """SDP, rounding/projection, facial reduction rounds. ``margin_for(t, m)`` gives the
    exact margin to use from the SDP's (t, m) (scaled back to the target's units)."""
    for _round_no in range(_MAX_PRUNE_ROUNDS + 1):
        if not prob.blocks:
            if prob.mode == "tied":
                return None  # a strict margin needs a block to absorb it
            r = _residual(prob, prob.margin if prob.mode == "fixed" else Fraction(0), c, {})
            if r:
                return None
            empty = _certificate(prob, Fraction(0), c, [])
            return empty if check_sos(empty)[0] else None
        if prob._sdp is None:
            prob._sdp = _SDP(prob)
        sol = prob._sdp.solve(c, deadline)
        if sol is None:
            return None
        t, m, fgrams = sol
        if prob.mode != "maxmargin" and t < _T_INFEASIBLE:
            _log.debug("SDP eigenvalue margin %.3g < 0: no certificate with these bases", t)
            return None
        if prob.mode == "tied" and t <= _T_BOUNDARY:
            # no strict margin from this solve: on the boundary, so try a facial reduction
            if not _prune(prob, fgrams):
                _log.debug("SDP eigenvalue margin %.3g: no strict certificate", t)
                return None
            continue
        margin = margin_for(t * prob.scale, m * prob.scale)
        cert = _round_project(prob, sol, margin, c, deadline)
        if cert is not None:
            return cert
        if prob.mode != "maxmargin" and t > _T_BOUNDARY:
            _log.debug("interior SDP solution (t = %.3g) but no rounding accepted", t)
        if not _prune(prob, fgrams):
            return None
    return None


def _simplest_between(lo: Fraction, hi: Fraction) -> Fraction:
    """The rational with the smallest denominator in ``[lo, hi]`` (0 <= lo <= hi)."""
    fl = lo.numerator // lo.denominator
    if fl == lo:
        return Fraction(fl)
    if fl + 1 <= hi:
        return Fraction(fl + 1)
    return fl + 1 / _simplest_between(1 / (hi - fl), 1 / (lo - fl))


def _rational_in(a: float, b: float) -> Fraction:
    return _simplest_between(Fraction(a), Fraction(b))


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------


def find_sos(target: sp.Expr, variables: Sequence[sp.Symbol], constraints: Sequence = (), *,
             strict: Sequence[sp.Symbol] = (), center: Sequence | Mapping | None = None,
             margin: str | Fraction | int = "auto", multiplier_degree: int | None = None,
             deadline: float | None = None) -> SOSCertificate | None:
    """A checked certificate of ``target - margin*|strict - center|^2 = s0 + sum_j s_j g_j``.

    ``s0, s_j`` are sums of squares and ``g_j`` the ``constraints`` (expressions meaning
    ``g >= 0``, or relations ``a >= b``). Parameters are ordinary ``variables`` with
    constraints such as ``p >= 0``. ``margin``: a Fraction (or int), or ``"auto"`` for the
    largest rational margin found, else 0 (``"auto"`` with no ``strict`` variables is 0).
    ``multiplier_degree`` (even): the degree of every ``s_j``; by default the largest that
    keeps ``s_j g_j`` within the degree of ``s0``. Returns None when no certificate was found
    (not SOS with these bases, numerical failure, or ``deadline`` -- a
    ``time.monotonic()`` value -- passed); never an unchecked one.

    Basis: without constraints the Newton-polytope-reduced monomials; with constraints all
    monomials of degree 0 .. half the block degree, less those whose Gram rows are forced to
    zero (see the module docstring). Monomials are in the variables shifted to ``center``
    during the search; the certificate is written back in plain monomials of the variables.

    >>> x, y = sp.symbols("x y")
    >>> cert = find_sos(2*x**4 + 2*x**3*y - x**2*y**2 + 5*y**4, (x, y))
    >>> check_sos(cert)[0], cert.blocks[0].basis
    (True, (x**2, x*y, y**2))
    >>> find_sos(x**2 - 1, (x,)) is None
    True
    """
    if deadline is not None and time.monotonic() > deadline:
        _log.debug("find_sos: deadline passed before the start")
        return None
    variables = _symbols(variables, "variables")
    strict, center = _strict_center(variables, strict, center)
    cons = tuple(_constraint_expr(g) for g in constraints)
    _check_multiplier_degree(multiplier_degree)
    if isinstance(margin, str):
        if margin != "auto":
            raise ModelError(f"margin must be 'auto' or an exact number >= 0, got {margin!r}")
    else:
        margin = _fraction(margin, "margin")
        if margin < 0:
            raise ModelError(f"margin must be >= 0, got {margin}")
    try:
        return _find_sos(target, variables, cons, strict, center, margin, multiplier_degree,
                         deadline)
    except _Deadline as exc:
        _log.debug("find_sos: deadline passed %s", exc)
        return None


def _find_sos(target, variables, cons, strict, center, margin, multiplier_degree, deadline):
    def build(mode, m=Fraction(0)):
        return _build_problem(target, variables, cons, strict, center, mode, m,
                              multiplier_degree)

    if margin == "auto" and not strict:
        margin = Fraction(0)
    if margin != "auto":
        prob = build("fixed", margin)
        return _solve_exact(prob, None, deadline, _constant_margin(margin))
    # auto: the largest margin, then the most interior Gram matrices for a rational below it
    probe = build("maxmargin")
    if probe.blocks:
        if probe._sdp is None:
            probe._sdp = _SDP(probe)
        sol = probe._sdp.solve(None, deadline)
    else:
        sol = None
    best = sol[1] * probe.scale if sol is not None else 0.0
    if best > _T_BOUNDARY * probe.scale:
        for lo, hi in ((0.99, 0.999), (0.9, 0.99), (0.5, 0.6), (0.1, 0.15)):
            m = _rational_in(lo * best, hi * best)
            cert = _solve_exact(build("fixed", m), None, deadline, _constant_margin(m))
            if cert is not None:
                return cert
    prob = build("fixed", Fraction(0))
    return _solve_exact(prob, None, deadline, _constant_margin(Fraction(0)))


def _constant_margin(margin: Fraction) -> Callable[[float, float], Fraction]:
    return lambda t, m: margin


def _sublevel_problem(neg_vdot, V, variables, center, constraints, multiplier_degree):
    _check_multiplier_degree(multiplier_degree)
    variables = _symbols(variables, "variables")
    if not isinstance(center, Mapping):
        center = dict(zip(variables, center))
    strict, cvals = _strict_center(variables, (), center)
    cons = tuple(_constraint_expr(g) for g in constraints)
    Ve = as_sympy(V)
    # ModelError naming the expression when it is not a polynomial with rational coefficients
    pt = poly_from_expr(neg_vdot, variables)
    pv = poly_from_expr(Ve, variables)
    if multiplier_degree is None:
        dt = max((sum(m) for m in pt), default=0)
        dv = max((sum(m) for m in pv), default=0)
        multiplier_degree = max(dt - dv, 0)
        multiplier_degree += multiplier_degree % 2
    return _build_problem(neg_vdot, variables, cons, strict, cvals, "tied", Fraction(0),
                          multiplier_degree, param_block=(-Ve, sp.Integer(1)))


def _tied_margin(t: float, m: float) -> Fraction:
    return _rational_in(0.5 * t, 0.9 * t)


def sublevel_certificate(neg_vdot: sp.Expr, V: sp.Expr, variables: Sequence[sp.Symbol],
                         center: Mapping | Sequence, c: Fraction | int, *,
                         constraints: Sequence = (), deadline: float | None = None,
                         multiplier_degree: int | None = None) -> SOSCertificate | None:
    """Certificate of ``-Vdot - eps|x - x0|^2 = s0 + lam*(c - V) + sum_i s_i g_i``, ``eps > 0``.

    ``neg_vdot`` is ``-dV/dt`` (a polynomial in ``variables``), ``center`` the equilibrium as
    a mapping ``{state: value}`` (its keys are the states; other variables are parameters)
    or a sequence over all ``variables``; ``c`` a positive exact number. Then ``Vdot < 0`` on
    ``{V <= c}`` (and the constraints) except at ``x0``. The multiplier ``lam`` has degree
    ``multiplier_degree`` (default ``deg(neg_vdot) - deg(V)``, made even).

    >>> x = sp.Symbol("x")
    >>> cert = sublevel_certificate(2*x**2 - 2*x**4, x**2, (x,), {x: 0}, sp.Rational(1, 2))
    >>> check_sos(cert)[0], cert.margin > 0
    (True, True)
    """
    if deadline is not None and time.monotonic() > deadline:
        return None
    c = _fraction(c, "c")
    if c <= 0:
        raise ModelError(f"c must be > 0, got {c}")
    prob = _sublevel_problem(neg_vdot, V, variables, center, constraints, multiplier_degree)
    try:
        return _solve_exact(prob, c, deadline, _tied_margin)
    except _Deadline as exc:
        _log.debug("sublevel_certificate: deadline passed %s", exc)
        return None


def max_sublevel(neg_vdot: sp.Expr, V: sp.Expr, variables: Sequence[sp.Symbol],
                 center: Mapping | Sequence, *, constraints: Sequence = (),
                 deadline: float | None = None, c_hint: Fraction | int | None = None,
                 multiplier_degree: int | None = None
                 ) -> tuple[Fraction, SOSCertificate] | None:
    """The largest rational ``c`` found with a checked :func:`sublevel_certificate`.

    Bisection on ``c`` (feasibility is monotone: a certificate for ``c`` gives one for every
    smaller ``c``), starting from ``c_hint`` (default 1) and doubling or halving to bracket,
    until the bracket is within 0.05 %. Every accepted step is checked exactly. When
    ``deadline`` passes, the best ``c`` certified so far is returned (None if there is none).

    >>> x = sp.Symbol("x")
    >>> c, cert = max_sublevel(2*x**2 - 2*x**4, x**2, (x,), {x: 0})
    >>> 0.99 < c < 1, check_sos(cert)[0]
    (True, True)
    """
    if deadline is not None and time.monotonic() > deadline:
        return None
    prob = _sublevel_problem(neg_vdot, V, variables, center, constraints, multiplier_degree)
    blocks0 = list(prob.blocks)
    best: tuple[Fraction, SOSCertificate] | None = None

    def attempt(c: Fraction) -> SOSCertificate | None:
        if prob.blocks != blocks0:  # a facial reduction of an earlier step: start afresh
            prob.blocks = list(blocks0)
            prob._sdp = None
        return _solve_exact(prob, c, deadline, _tied_margin)

    try:
        c = _fraction(c_hint, "c_hint") if c_hint is not None else Fraction(1)
        if c <= 0:
            raise ModelError(f"c_hint must be > 0, got {c}")
        lo: Fraction | None = None
        hi: Fraction | None = None
        cert = attempt(c)
        if cert is not None:
            lo, best = c, (c, cert)
            for _ in range(30):
                c = 2 * c
                cert = attempt(c)
                if cert is None:
                    hi = c
                    break
                lo, best = c, (c, cert)
            else:
                return best
        else:
            hi = c
            for _ in range(30):
                c = c / 2
                cert = attempt(c)
                if cert is not None:
                    lo, best = c, (c, cert)
                    break
            else:
                return None
        for _ in range(_MAX_BISECT):
            if (hi - lo) / hi <= _BISECT_REL:
                break
            w = hi - lo
            c = _simplest_between(lo + w * Fraction(45, 100), lo + w * Fraction(55, 100))
            cert = attempt(c)
            if cert is not None:
                lo, best = c, (c, cert)
            else:
                hi = c
    except _Deadline as exc:
        _log.debug("max_sublevel: deadline passed %s; best so far %s", exc,
                   best[0] if best else None)
    return best
