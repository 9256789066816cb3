"""Rigorous one-sided bounds of an expression on exact boxes, and the deciders and
refuters of the branch and bound built on them.

Owns :class:`_Bound`: the natural interval extension, refined for smooth expressions by
monotonicity (a partial derivative of one sign on the box B moves the extreme to a face,
giving the reduced box B') and by the mean-value form

    f(B') ⊆ f(m) + grad f(B') . (B' - m),   m the midpoint of B',

the better of the two kept; the smooth vocabulary (+ * powers exp log sin cos tan sinh
cosh tanh atan asin acos) where the refinement and the local argument apply; the
deciders (rigorously expr < 0 or V > c on a box; V > c on a box) and the refuters (the
claim rigorously fails at a box's midpoint, never the center), all at a given precision.
"""

from __future__ import annotations

from functools import lru_cache

import sympy as sp
from mpmath.libmp import fzero, mpf_gt, mpf_lt, mpi_add, mpi_mul, mpi_sub

from ._interval import compile_expression, rational_box, rational_interval

_SMOOTH = (sp.Add, sp.Mul, sp.Pow, sp.exp, sp.log, sp.sin, sp.cos, sp.tan, sp.sinh, sp.cosh,
           sp.tanh, sp.atan, sp.asin, sp.acos)


def _is_smooth(expr):
    return all(isinstance(e, _SMOOTH) or e.is_Symbol or e.is_Rational or e.is_Float
               or e is sp.pi or e is sp.E for e in sp.preorder_traversal(expr))


class _Bound:
    """A rigorous one-sided bound (upper or lower) of expr on exact boxes: the natural
    interval extension, refined for smooth expressions by monotonicity (a partial
    derivative of one sign on the box moves the extreme to a face) and the mean-value form
    f(m) + grad f(B') . (B' - m) on the reduced box B'."""

    def __init__(self, expr, variables, prec, upper):
        self.tape = compile_expression(expr, variables)
        self.grads = _gradient_tapes(expr, variables)
        self.prec, self.k = prec, 1 if upper else 0

    def _run(self, tapes, b):
        ivs = rational_box(b, self.prec)
        outs = [t.run(ivs, self.prec) for t in tapes]
        return None if any(o is None for o in outs) else outs

    def natural(self, b):
        out = self._run((self.tape,), b)
        return None if out is None else out[0][self.k]

    def refined(self, b):
        g = None if self.grads is None else self._run(self.grads, b)
        if g is None:
            return None
        pieces = list(b)
        for i, (lo, hi) in enumerate(g):
            if mpf_gt(lo, fzero) or mpf_lt(hi, fzero):  # monotone in x_i on the box
                end = b[i][1] if mpf_gt(lo, fzero) == (self.k == 1) else b[i][0]
                pieces[i] = (end, end)
        faces = tuple(pieces)
        g = g if faces == b else self._run(self.grads, faces)
        mid = tuple((lo + hi) / 2 for lo, hi in faces)
        fm = self._run((self.tape,), tuple((m, m) for m in mid))
        nat = self._run((self.tape,), faces)
        if g is None or fm is None or nat is None:
            return None
        out, prec = fm[0], self.prec
        for gi, box_i, m in zip(g, rational_box(faces, prec), mid):
            step = mpi_sub(box_i, rational_interval(m, prec), prec)
            out = mpi_add(out, mpi_mul(gi, step, prec), prec)
        a, b2 = out[self.k], nat[0][self.k]
        return (a if mpf_lt(a, b2) else b2) if self.k else (a if mpf_gt(a, b2) else b2)


@lru_cache(maxsize=64)
def _gradient_tapes(expr, variables):
    if not _is_smooth(expr):
        return None
    tapes = tuple(compile_expression(sp.diff(expr, v), variables) for v in variables)
    return None if any(t is None for t in tapes) else tapes


def _negative_decider(expr, variables, V, c, prec):
    """decide(box): True if rigorously expr < 0 on the box, or V > c on it."""
    fb = _Bound(expr, variables, prec, upper=True)
    vb = None if V is None else _Bound(V, variables, prec, upper=False)
    if fb.tape is None or (vb is not None and vb.tape is None):
        return None
    c_hi = None if c is None else rational_interval(c, prec)[1]
    above = lambda v: v is not None and mpf_gt(v, c_hi)
    below = lambda u: u is not None and mpf_lt(u, fzero)

    def decide(b):
        if vb is not None and above(vb.natural(b)):
            return True
        if below(fb.natural(b)):
            return True
        return (vb is not None and above(vb.refined(b))) or below(fb.refined(b))
    return decide


def _above_decider(V, variables, c, prec):
    """decide(box): True if rigorously V > c on the box."""
    vb = _Bound(V, variables, prec, upper=False)
    if vb.tape is None:
        return None
    c_hi = rational_interval(c, prec)[1]
    above = lambda v: v is not None and mpf_gt(v, c_hi)
    return lambda b: above(vb.natural(b)) or above(vb.refined(b))


def _midpoint_refuter(variables, prec, fails, center=None):
    """refute(box): the claim rigorously fails at the box midpoint (never the center)."""
    def refute(b):
        mid = tuple((lo + hi) / 2 for lo, hi in b)
        return mid != center and fails(rational_box(tuple((m, m) for m in mid), prec))
    return refute


def _negative_refuter(expr, variables, V, c, center, prec):
    ftape = compile_expression(expr, variables)
    vtape = None if V is None else compile_expression(V, variables)
    c_lo = None if c is None else rational_interval(c, prec)[0]

    if ftape is None:
        return None

    def fails(ivs):  # expr(m) >= 0 and V(m) <= c, both proven
        f = ftape.run(ivs, prec)
        v = None if vtape is None else vtape.run(ivs, prec)
        return f is not None and not mpf_lt(f[0], fzero) and (
            vtape is None or (v is not None and not mpf_gt(v[1], c_lo)))
    return _midpoint_refuter(variables, prec, fails, center)


def _above_refuter(V, variables, c, prec):
    vtape, c_lo = compile_expression(V, variables), rational_interval(c, prec)[0]
    if vtape is None:
        return None

    def fails(ivs):  # V(m) <= c proven
        v = vtape.run(ivs, prec)
        return v is not None and not mpf_gt(v[1], c_lo)
    return _midpoint_refuter(variables, prec, fails)
