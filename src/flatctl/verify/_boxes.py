"""Box certificates: ``expr < 0`` on a box (or box ∩ {V <= c}) minus the equilibrium, and
``V > c`` on a box's boundary, by branch and bound on rigorous interval bounds.

Owns the searches (:func:`certify_negative`, :func:`box_encloses_component`, and
:func:`max_sublevel_interval`, the largest level c with a checked
:class:`~flatctl.verify._box_certificates.SublevelCertificate`) and the separate checkers
(:func:`check_negative`, :func:`check_encloses`, :func:`check_sublevel`). Each search
returns a frozen certificate (exact boxes, exact numbers; :mod:`._box_certificates`) and
each checker recomputes every claim: every leaf at the certificate's precision
(:mod:`._box_bounds`), the exact Hessian test and the third-derivative bound of the local
argument near the center (:mod:`._local_argument`, which states it), and coverage by
replaying the bisection exactly (the leaves are listed in depth-first order;
:mod:`._box_bisection`). Floating point only ever rejects (a sampled point where the
claim fails), never accepts.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction

import numpy as np
import sympy as sp

from ..errors import InputError
from ..symbolic import as_sympy
from ._box_bisection import (
    _as_box,
    _as_point,
    _ball_test,
    _branch_and_bound,
    _center_inside,
    _dyadic_floor,
    _face,
    _malformed,
    _replay,
    _within,
)
from ._box_bounds import _above_decider, _above_refuter, _negative_decider, _negative_refuter
from ._box_certificates import (
    EnclosureCertificate,
    NegativeOnBoxCertificate,
    SublevelCertificate,
    _box_json,
)
from ._interval import DEFAULT_PREC, sign_at, to_fraction
from ._local_argument import _check_local, _local_argument

__all__ = ["box_encloses_component", "certify_negative", "check_encloses", "check_negative",
           "check_sublevel", "max_sublevel_interval"]


# ---------------------------------------------------------------- public: certify / check
def certify_negative(expr, variables, box, center, *, V=None, c=None, deadline=None,
                     max_boxes=200000, prec=DEFAULT_PREC, check=True, notes=None):
    """Certificate that ``expr < 0`` on (box ∩ {V <= c}) minus ``center``, or None.

    ``box`` maps each variable to exact (lo, hi); ``center`` maps it to an exact rational
    (or is None: then expr < 0 on the whole region). With ``check`` the result is returned
    only if :func:`check_negative` accepts it. ``notes`` (a list) receives why it failed.

    >>> x, y = sp.symbols("x y", real=True)
    >>> half = sp.Rational(1, 2)
    >>> cert = certify_negative(-x**2 - y**2 + x**4, (x, y), {x: (-half, half), y: (-1, 1)},
    ...                         {x: 0, y: 0})
    >>> check_negative(cert)[0], cert.local_radius > 0
    (True, True)
    """
    note = notes.append if notes is not None else (lambda _: None)
    expr, variables = as_sympy(expr), tuple(variables)
    root = _as_box(box, variables)
    if (V is None) != (c is None):
        raise InputError("give both V and c, or neither")
    V, c = (None, None) if V is None else (as_sympy(V), to_fraction(c))
    ctr = None if center is None else _as_point(center, variables)
    la = r0 = None
    if ctr is not None and _within(tuple((v, v) for v in ctr), root):
        reach = max(max(v - lo, hi - v) for v, (lo, hi) in zip(ctr, root)) or Fraction(1)
        at = {v: sp.Rational(x.numerator, x.denominator) for v, x in zip(variables, ctr)}
        found = _local_argument(expr, variables, ctr, reach, prec)
        if found is not None:
            la, r0 = found
        elif sign_at(expr, at) != -1:  # expr(center) < 0 needs no local argument
            note("local argument failed: expr(center), gradient or Hessian test, or M bound")
            return None
    if _float_rejects(expr, variables, root, ctr, V, c):
        note("a sampled point has expr >= 0 (floating point search)")
        return None
    decide = _negative_decider(expr, variables, V, c, prec)
    if decide is None:
        note("the expression (or V) has no interval evaluation")
        return None
    leaves, why = _branch_and_bound(root, decide, _ball_test(ctr, r0), deadline=deadline,
                                    max_boxes=max_boxes,
                                    refute=_negative_refuter(expr, variables, V, c, ctr, prec))
    if leaves is None:
        note(f"branch and bound: {why}")
        return None
    cert = NegativeOnBoxCertificate(expr, variables, ctr, root, tuple(leaves), r0, la, V, c,
                                    prec)
    if check:
        ok, why = check_negative(cert)
        if not ok:
            note(f"checker rejected: {why}")
            return None
    return cert


def check_negative(cert: NegativeOnBoxCertificate) -> tuple[bool, str]:
    """Independent re-check of a :class:`NegativeOnBoxCertificate`: local argument (exact
    Hessian, recomputed third-derivative bound), exact coverage, every leaf rigorously."""
    if (cert.region_V is None) != (cert.region_c is None):
        return False, "region_V and region_c go together"
    why = _malformed(cert.box, cert.leaves, cert.prec)
    if why:
        return False, why
    if cert.local_radius is not None:
        why = _check_local(cert)
        if why:
            return False, why
    why = _replay(cert.box, cert.leaves, _ball_test(cert.center, cert.local_radius))
    if why:
        return False, why
    decide = _negative_decider(cert.expr, cert.variables, cert.region_V, cert.region_c,
                               cert.prec)
    if decide is None:
        return False, "no interval evaluation"
    for b in cert.leaves:
        if not decide(b):
            return False, f"leaf {_box_json(b)}: neither expr < 0 nor V > c"
    return True, f"accepted: {len(cert.leaves)} leaves, local radius {cert.local_radius}"


def box_encloses_component(V, c, center, box, *, variables=None, deadline=None,
                           max_boxes=50000, prec=DEFAULT_PREC):
    """Certificate that V > c on the boundary of ``box`` (center strictly inside, V(center)
    <= c), so the component of {V <= c} containing the center lies in the box; or None.

    >>> x, y = sp.symbols("x y", real=True)
    >>> enc = box_encloses_component(x**2 + y**2, 1, {x: 0, y: 0}, {x: (-2, 2), y: (-2, 2)})
    >>> check_encloses(enc)[0]
    True
    """
    variables = tuple(box) if variables is None else tuple(variables)
    V, c = as_sympy(V), to_fraction(c)
    root, ctr = _as_box(box, variables), _as_point(center, variables)
    at = {v: sp.Rational(x.numerator, x.denominator) for v, x in zip(variables, ctr)}
    if not _center_inside(ctr, root) or sign_at(V - c, at) not in (-1, 0):
        return None
    decide = _above_decider(V, variables, c, prec)
    if decide is None:
        return None
    faces = []
    for axis in range(len(variables)):
        for side in (0, 1):
            leaves, _ = _branch_and_bound(_face(root, axis, side), decide, lambda b: False,
                                          deadline=deadline, max_boxes=max_boxes,
                                          refute=_above_refuter(V, variables, c, prec))
            if leaves is None:
                return None
            faces.append((axis, side, tuple(leaves)))
    return EnclosureCertificate(V, c, variables, ctr, root, tuple(faces), prec)


def check_encloses(cert: EnclosureCertificate) -> tuple[bool, str]:
    """Independent re-check of an :class:`EnclosureCertificate`."""
    at = {v: sp.Rational(x.numerator, x.denominator) for v, x in zip(cert.variables, cert.center)}
    if not _center_inside(cert.center, cert.box):
        return False, "the center is not strictly inside the box"
    if sign_at(cert.V - cert.c, at) not in (-1, 0):
        return False, "V(center) <= c is not proven"
    if sorted((a, s) for a, s, _ in cert.faces) != [(a, s) for a in range(len(cert.variables))
                                                    for s in (0, 1)]:
        return False, "every face must appear once"
    decide = _above_decider(cert.V, cert.variables, cert.c, cert.prec)
    if decide is None:
        return False, "no interval evaluation of V"
    for axis, side, leaves in cert.faces:
        why = _malformed(_face(cert.box, axis, side), leaves, cert.prec) or \
            _replay(_face(cert.box, axis, side), leaves, lambda b: False)
        if why:
            return False, f"face {axis}/{side}: {why}"
        if not all(decide(b) for b in leaves):
            return False, f"face {axis}/{side}: a piece without V > c"
    return True, "accepted: V > c on the boundary"


def check_sublevel(cert: SublevelCertificate) -> tuple[bool, str]:
    """Both parts accepted, and they talk about the same V, c, box, variables and center."""
    e, n = cert.enclosure, cert.negative
    same = (e.c == cert.c == n.region_c and n.region_V == e.V and n.box == e.box
            and n.variables == e.variables and n.center == e.center)
    if not same:
        return False, "the enclosure and the negativity certificate do not match"
    for ok, why in (check_encloses(e), check_negative(n)):
        if not ok:
            return False, why
    return True, f"accepted: Vdot < 0 on the component of V <= {cert.c} (minus the center)"


# ------------------------------------------------------------------------ sublevel search
def _float_rejects(expr, variables, box, center, V=None, c=None, n=2000):
    """Search only: a grid or random point of the box (in {V <= c}, away from the center)
    where expr >= 0 in floating point. Floating point never accepts anything."""
    try:
        lo, hi = (np.array([float(b[k]) for b in box]) for k in (0, 1))
        grid = np.stack(np.meshgrid(*[np.linspace(0, 1, 5)] * len(box)), -1).reshape(-1, len(box))
        unit = np.vstack([grid[: 5**4], np.random.default_rng(0).random((n, len(box)))])
        pts = lo + (hi - lo) * unit
        cols = [np.broadcast_to(col, len(pts)) for col in pts.T]
        bad = np.asarray(sp.lambdify(variables, expr, "numpy")(*cols)) >= 0
        if center is not None:
            bad &= np.abs(pts - np.array([float(v) for v in center])).max(axis=1) > 1e-9
        if V is not None:
            bad &= np.asarray(sp.lambdify(variables, V, "numpy")(*cols)) <= float(c)
        return bool(np.any(bad))
    except Exception:  # floating point only ever rejects: any failure means no opinion
        return False


def _attempt(vdot, V, variables, center, c, widths, hint, opts, notes):
    for scale in (1.25, 1.6, 2.2, 3.0):
        box = []
        for k, (x0, w) in enumerate(zip(center, widths)):
            lo = x0 - (_dyadic_floor(scale * w * math.sqrt(c), 10) + Fraction(1, 1024))
            hi = 2 * x0 - lo
            if hint is not None:
                lo, hi = max(lo, hint[k][0]), min(hi, hint[k][1])
            box.append((lo, hi))
        bounds = dict(zip(variables, box))
        enc = box_encloses_component(V, c, dict(zip(variables, center)), bounds,
                                     variables=variables, deadline=opts["deadline"],
                                     prec=opts["prec"])
        if enc is not None:
            break
    else:
        notes.append(f"c = {c}: no candidate box has V > c on its boundary")
        return None
    why: list[str] = []
    neg = certify_negative(vdot, variables, bounds, dict(zip(variables, center)), V=V, c=c,
                           check=False, notes=why, **opts)
    notes += [f"c = {c}: {w}" for w in why]
    return None if neg is None else SublevelCertificate(c, enc, neg)


def _bracket(attempt, late, limit=20):
    """(best certificate, lo, hi): c = 1, then doubling while it works, or dividing by 4
    until it works; lo is the largest certified c, hi the smallest failed one (or None)."""
    c = Fraction(1)
    got = attempt(c)
    if got is not None:
        best, lo = got, c
        while lo < 2 ** limit and not late():
            got = attempt(2 * lo)
            if got is None:
                return best, lo, 2 * lo
            best, lo = got, 2 * lo
        return best, lo, None
    hi = c
    while hi > Fraction(1, 2 ** limit) and not late():
        got = attempt(hi / 4)
        if got is not None:
            return got, hi / 4, hi
        hi /= 4
    return None, None, None


def max_sublevel_interval(vdot, V, variables, center, *, box_hint=None, deadline=None,
                          prec=DEFAULT_PREC, rel_tol=Fraction(1, 50), max_boxes=20000,
                          notes=None):
    """The largest c found (doubling/halving, then bisection on rational c) with a checked
    :class:`SublevelCertificate`: a box enclosing the component of {V <= c} around the
    center, and Vdot < 0 on it minus the center. Returns (c, certificate) or None.

    Candidate boxes are center ± s*sqrt(2c (P^-1)_ii) (P the Hessian of V at the center),
    intersected with ``box_hint`` ({Symbol: (lo, hi)}) when given. ``max_boxes`` bounds each
    attempt; ``notes`` (a list) receives why each rejected c failed (deadline included).

    >>> x, y = sp.symbols("x y", real=True)
    >>> vdot = -x**2 - y**2 + 3*x**4/7  # Vdot < 0 on {V <= c} minus 0 iff c < 7/3
    >>> c, cert = max_sublevel_interval(vdot, x**2 + y**2, (x, y), {x: 0, y: 0},
    ...                                 rel_tol=Fraction(1, 10))
    >>> 2 <= c < Fraction(7, 3), check_sublevel(cert)[0]
    (True, True)
    """
    variables = tuple(variables)
    V, vdot = as_sympy(V), as_sympy(vdot)
    ctr = _as_point(center, variables)
    at = {v: sp.Rational(x.numerator, x.denominator) for v, x in zip(variables, ctr)}
    p = np.array(sp.hessian(V, variables).xreplace(at).evalf(), dtype=float)
    if not np.all(np.isfinite(p)) or np.linalg.eigvalsh(p).min() <= 0:
        return None
    widths = np.sqrt(2 * np.diag(np.linalg.inv(p)))
    hint = None if box_hint is None else _as_box(box_hint, variables)
    opts = {"deadline": deadline, "prec": prec, "max_boxes": max_boxes}
    notes = [] if notes is None else notes
    attempt = lambda c: _attempt(vdot, V, variables, ctr, c, widths, hint, opts, notes)
    late = lambda: deadline is not None and time.monotonic() > deadline
    best, lo, hi = _bracket(attempt, late)
    while best is not None and hi is not None and (hi - lo) > rel_tol * hi and not late():
        mid = (lo + hi) / 2
        got = attempt(mid)
        best, lo, hi = (got, mid, hi) if got is not None else (best, lo, mid)
    if late():
        notes.append("deadline reached: the result is the best c certified so far")
    if best is None:
        return None
    ok, why = check_sublevel(best)
    if not ok:
        notes.append(f"checker rejected c = {best.c}: {why}")
        return None
    return best.c, best
