"""Exact rounding of the SDP's Gram matrices and their projection onto the identity
(Peyrl-Parrilo), in its own ``Fraction`` arithmetic (not the checker's).

Owns step 4 of :func:`~flatctl.verify._sos.find_sos`: the multiplier blocks are rounded
as ``F F^T`` with ``F`` a rounded eigen-factor (exactly PSD); the plain block (multiplier
1) absorbs the exact residual

    r = target - margin * q - sum_{b != plain} m_b z_b^T G_b z_b

by the explicit orthogonal projection onto the affine space ``{G : z^T G z = r}``
(each coefficient of the error ``r - z^T G z`` spread evenly over the Gram entries that
produce it). When
there is no plain block, or it cannot absorb the residual, all blocks are projected
jointly: the minimal Frobenius correction ``dG = W^-1 A^T y`` with ``A W^-1 A^T y = e``
(``e`` the residual of the rounded blocks, ``A`` the coefficient map of the identity on
the upper-triangular Gram entries, ``W`` weighting a diagonal entry 1 and an
off-diagonal pair 2), solved exactly over the rationals. Several rounding grids are
tried (coarse first: simpler numbers); a rounding counts only when
:func:`~flatctl.verify._gram.check_sos` accepts its certificate.
"""

from __future__ import annotations

import logging
import time
from fractions import Fraction

import numpy as np
import sympy as sp

from ._gram import SOSCertificate, check_sos
from ._sos_certificate import _certificate
from ._sos_program import Exp, QPoly, _add, _Deadline, _Problem

#: The SOS search logs under the name of its public module, as before the split.
_log = logging.getLogger("flatctl.verify._sos")

#: Rounding grids (denominators) tried in turn: coarse ones snap entries that sit exactly
#: on a simple rational (faces of the PSD cone); fine ones keep the float solution.
_DENOMINATORS = (10**3, 10**6, 10**9)


def _round(v: float, den: int) -> Fraction:
    return Fraction(round(v * den), den)


def _qadd(a: QPoly, b: QPoly, s: Fraction = Fraction(1)) -> None:
    """``a += s * b`` in place."""
    for m, v in b.items():
        w = a.get(m, 0) + s * v
        if w:
            a[m] = w
        else:
            a.pop(m, None)


def _quad_times(mult: QPoly, basis: list[Exp], G: list[list[Fraction]]) -> QPoly:
    quad: QPoly = {}
    nb = len(basis)
    for i in range(nb):
        for j in range(i, nb):
            g = G[i][j]
            if g:
                m = _add(basis[i], basis[j])
                quad[m] = quad.get(m, 0) + (g if i == j else 2 * g)
    out: QPoly = {}
    for beta, cb in mult.items():
        for m, v in quad.items():
            k = _add(beta, m)
            out[k] = out.get(k, 0) + cb * v
    return {m: v for m, v in out.items() if v}


def _psd_factor_round(G: np.ndarray, den: int) -> list[list[Fraction]]:
    """``F F^T`` with ``F`` a rounded eigen-factor of ``G``: exactly PSD by construction."""
    w, U = np.linalg.eigh((G + G.T) / 2)
    F = U * np.sqrt(np.clip(w, 0.0, None))
    Fq = [[_round(v, den) for v in row] for row in F]
    nb = len(Fq)
    out = [[Fraction(0)] * nb for _ in range(nb)]
    for i in range(nb):
        for j in range(i, nb):
            s = sum((a * b for a, b in zip(Fq[i], Fq[j])), Fraction(0))
            out[i][j] = out[j][i] = s
    return out


def _residual(prob: _Problem, margin: Fraction, c: Fraction | None,
              fixed: dict[int, list[list[Fraction]]]) -> QPoly:
    r = dict(prob.target)
    if margin:
        _qadd(r, prob.q, -margin)
    for bi, G in fixed.items():
        b = prob.blocks[bi]
        _qadd(r, _quad_times(b.mult(c), b.basis, G), Fraction(-1))
    return r


def _project_plain(basis: list[Exp], G: list[list[Fraction]], r: QPoly) -> bool:
    """Make ``z^T G z == r`` by the explicit orthogonal projection (in place); False if
    some coefficient of ``r`` cannot be produced by the basis."""
    nb = len(basis)
    pairs: dict[Exp, list[tuple[int, int]]] = {}
    for i in range(nb):
        for j in range(nb):
            pairs.setdefault(_add(basis[i], basis[j]), []).append((i, j))
    e = dict(r)
    _qadd(e, _quad_times({(0,) * len(basis[0]): Fraction(1)}, basis, G), Fraction(-1))
    for m, v in e.items():
        if m not in pairs:
            return False
        ps = pairs[m]
        d = v / len(ps)
        for i, j in ps:
            G[i][j] += d
    return True


def _project_joint(prob: _Problem, c: Fraction | None, grams: list[list[list[Fraction]]],
                   r: QPoly) -> bool:
    """Make the whole identity hold exactly: minimal Frobenius correction of all blocks,
    from an exact rational solve of the normal equations (in place)."""
    from sympy.polys.matrices import DomainMatrix

    QQ = sp.QQ
    cols = []  # (block, i, j, weight, {monomial: coefficient})
    for bi, b in enumerate(prob.blocks):
        mult = b.mult(c)
        nb = len(b.basis)
        for i in range(nb):
            for j in range(i, nb):
                w = 1 if i == j else 2
                col: dict[Exp, Fraction] = {}
                ab = _add(b.basis[i], b.basis[j])
                for beta, cb in mult.items():
                    k = _add(beta, ab)
                    col[k] = col.get(k, 0) + w * cb
                cols.append((bi, i, j, w, {k: v for k, v in col.items() if v}))
    e = dict(r)
    for bi, b in enumerate(prob.blocks):
        _qadd(e, _quad_times(b.mult(c), b.basis, grams[bi]), Fraction(-1))
    if not e:
        return True
    rows = sorted(set(e) | {k for *_, col in cols for k in col})
    index = {m: k for k, m in enumerate(rows)}
    nr = len(rows)
    # M = A W^-1 A^T
    M = [[Fraction(0)] * nr for _ in range(nr)]
    for *_, w, col in cols:
        items = [(index[k], v) for k, v in col.items()]
        for a, va in items:
            for b2, vb in items:
                M[a][b2] += va * vb / w
    rhs = [e.get(m, Fraction(0)) for m in rows]
    dm = DomainMatrix([[QQ(v.numerator, v.denominator) for v in M[a]]
                       + [QQ(rhs[a].numerator, rhs[a].denominator)] for a in range(nr)],
                      (nr, nr + 1), QQ)
    R, pivots = dm.rref()
    if nr in pivots:
        return False  # inconsistent: r is not in the range of the identity map
    Rl = R.to_list()
    y = [Fraction(0)] * nr
    for rowi, p in enumerate(pivots):
        v = Rl[rowi][nr]
        y[p] = Fraction(int(v.numerator), int(v.denominator))
    for bi, i, j, w, col in cols:
        d = sum((y[index[k]] * v for k, v in col.items()), Fraction(0)) / w
        if d:
            grams[bi][i][j] += d
            if i != j:
                grams[bi][j][i] += d
    return True


def _round_project(prob: _Problem, sol, margin: Fraction, c: Fraction | None,
                   deadline: float | None) -> SOSCertificate | None:
    _, _, fgrams = sol
    fgrams = [G * prob.scale for G in fgrams]
    plain = [bi for bi, b in enumerate(prob.blocks) if b.plain]
    for den in _DENOMINATORS:
        if deadline is not None and time.monotonic() > deadline:
            raise _Deadline("while rounding")
        attempts = []
        if plain:
            attempts.append("plain")
        attempts.append("joint")
        for how in attempts:
            if how == "plain":
                main = plain[0]
                fixed = {bi: _psd_factor_round(G, den) for bi, G in enumerate(fgrams)
                         if bi != main}
                r = _residual(prob, margin, c, fixed)
                G0 = [[_round(v, den) for v in row] for row in (fgrams[main] + fgrams[main].T)
                      / 2]
                if not _project_plain(prob.blocks[main].basis, G0, r):
                    continue
                grams = [fixed.get(bi, G0) for bi in range(len(prob.blocks))]
            else:
                grams = [[[_round(v, den) for v in row] for row in (G + G.T) / 2]
                         for G in fgrams]
                r = _residual(prob, margin, c, {})
                if not _project_joint(prob, c, grams, r):
                    continue
            cert = _certificate(prob, margin, c, grams)
            ok, why = check_sos(cert)
            if ok:
                return cert
            _log.debug("rounding 1/%d (%s) rejected: %s", den, how, why)
    return None
