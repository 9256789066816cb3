"""The python-control check of a gain design: one channel's gains against its desired
poles (:func:`check_gains`, :class:`GainCheck`).

The check of a design (two numbers, both kept in :class:`~flatctl.flat.GainDesign`)
-----------------------------------------------------------------------------------
Each channel is realized in companion form, state ``(e, e', ...)``; ``control.damp`` on its
block gives python-control's closed-loop poles (computed per block: LAPACK's balancing of
the stacked matrix degraded a clustered root from 8e-8 to 7e-6 in a measured case).

1. *Characteristic polynomial*, always to ``COEF_RTOL = 1e-9``: ``numpy.poly`` of those
   poles must give the desired coefficients, each to a relative 1e-9. This backward error
   fails for a wrong, misplaced or sign-flipped gain, and it is met for repeated poles.
2. *Poles*, to ``POLE_RTOL = 1e-9`` where that is possible: each pole, matched one-to-one
   to a desired one, must lie within ``max(POLE_RTOL, POLE_SAFETY * rho)`` (relative), where
   ``rho`` solves ``rho * prod_{k != i}(|p_i - p_k| + rho) = eta * sum_j |c_j| |p_i|^j``
   with ``eta = max(measured coefficient error, eps)``: the first-order root movement the
   measured backward error can cause. Well separated poles get ``rho ~ 1e-15``, i.e. the
   plain 1e-9 check. An m-fold root gets ``rho ~ eta^(1/m)``: companion eigenvalues of a
   repeated root are only that accurate (python-control 0.10: [-2, -2] exact,
   [-1000, -1000] 1.1e-8, [-1]*3 9.0e-6, [-3]*4 1.8e-4, [-5]*5 1.2e-3), so a 1e-9 pole
   check could not be met honestly there and check 1 carries the 1e-9. Over 5000 random
   sets with clusters the observed error never exceeded 1.4 rho (hence ``POLE_SAFETY=10``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import PoleError
from ..symbolic import short
from ._error_dynamics import _char_poly, _checked_gains, error_dynamics
from ._poles import _channels, _checked_poles, _fmt

__all__ = ["COEF_RTOL", "POLE_RTOL", "POLE_SAFETY", "GainCheck", "check_gains"]

#: Relative accuracy of the recovered characteristic polynomial coefficients.
COEF_RTOL = 1e-9
#: Relative accuracy of the closed-loop poles wherever perturbation theory allows it.
POLE_RTOL = 1e-9
#: Margin over the first-order root movement rho (observed error <= 1.4 rho).
POLE_SAFETY = 10.0

_EPS = float(np.finfo(float).eps)


def _weights(coeffs: np.ndarray) -> np.ndarray:
    """Denominators of coefficient errors; a zero coefficient (possible only for unstable
    sets: stable polynomials have all coefficients > 0) uses the largest one."""
    w = np.abs(coeffs)
    return np.where(w > 0, w, w.max())


def _perturbation_radius(poles: list[complex], coeffs: np.ndarray, eta: float) -> np.ndarray:
    """Relative first-order root movement ``rho`` caused by relative coefficient errors eta."""
    from scipy.optimize import brentq
    w, r = _weights(coeffs), len(poles)
    out = np.empty(r)
    for i, p in enumerate(poles):
        rhs = eta * sum(w[r - j] * abs(p) ** j for j in range(r))
        if not math.isfinite(rhs):  # overflow: check_gains refuses the non-finite radius
            out[i] = math.inf
            continue
        gaps = np.array([abs(p - q) for k, q in enumerate(poles) if k != i])

        def excess(x, gaps=gaps, rhs=rhs):
            return x * np.prod(gaps + x) - rhs
        # excess(hi) >= hi**r - rhs > 0 at hi = 2 rhs^(1/r), since all gaps >= 0
        rho = brentq(excess, 0.0, 2.0 * rhs ** (1.0 / r), xtol=1e-300, rtol=1e-6)
        out[i] = rho / (abs(p) or 1.0)
    return out


@dataclass(frozen=True, repr=False)
class GainCheck:
    """python-control's view of one channel's gains and the numbers of both checks
    (:func:`check_gains`)."""

    poles: np.ndarray       # closed-loop poles computed by python-control
    wn: np.ndarray          # natural frequencies (control.damp)
    zeta: np.ndarray        # damping ratios (control.damp)
    coef_err: float         # relative error of the rebuilt characteristic polynomial
    pole_err: float         # largest relative pole error, matched one-to-one
    tol: float              # largest pole tolerance applied

    def __repr__(self) -> str:
        return (f"GainCheck(poles={short(', '.join(map(_fmt, self.poles)))}, coefficient "
                f"error {self.coef_err:.2g}, pole error {self.pole_err:.2g} (tolerance "
                f"{self.tol:.2g}))")


def check_gains(poles: Sequence[complex], gains: Sequence[float], *,
                dt: float | None = None) -> GainCheck:
    """Check one channel's gains against its desired poles with python-control.

    The error dynamics (3.5) of ``gains`` are built as a ``control.StateSpace``; their
    poles (``control.damp``; with ``dt`` a discrete StateSpace, its z-plane poles) must
    give back the characteristic polynomial of ``poles``
    to :data:`COEF_RTOL` and the poles themselves to :data:`POLE_RTOL` (looser, with the
    bound printed, for clustered or repeated poles).

    Raises
    ------
    PoleError
        When either check fails (the message gives both numbers), for malformed poles or
        gains (see :func:`gains_from_poles`; bools are refused), a count mismatch, or a
        check whose numbers overflow the range of a double.

    Examples
    --------
    >>> check_gains([-1, -2], (2.0, 3.0)).coef_err < 1e-15
    True
    """
    poles = _checked_poles(poles, None, True, dt=dt)
    gains = tuple(_checked_gains(list(_channels(gains, "gains")[0]), "gains"))
    if len(gains) != len(poles):
        raise PoleError(f"check_gains: {len(poles)} poles but {len(gains)} gains {gains}; a "
                        "channel of order r has r of each. Fix: pass the gains of these poles "
                        "(gains_from_poles).")
    import control
    from scipy.optimize import linear_sum_assignment
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        wn, zeta, computed = control.damp(error_dynamics(gains, dt=dt), doprint=False)
        desired = _char_poly(poles)
        coef_err = float(np.max(np.abs(np.real(np.poly(computed)) - desired)
                                / _weights(desired)))
        tol = np.maximum(POLE_RTOL, POLE_SAFETY * _perturbation_radius(
            poles, desired, max(coef_err, _EPS)))
    if not (math.isfinite(coef_err) and np.all(np.isfinite(tol))
            and np.all(np.isfinite(computed))):
        raise PoleError(f"poles {[_fmt(p) for p in poles]}: the check of these gains "
                        "overflows the range of a double (the characteristic polynomial or "
                        "its sensitivity is beyond 1.8e308). Fix: rescale time (e.g. s -> ms) "
                        "so that the poles are moderate.")
    d = np.asarray(poles)
    rel = np.abs(computed[:, None] - d[None, :]) / np.where(d == 0, 1.0, np.abs(d))[None, :]
    rows, cols = linear_sum_assignment(rel / tol[None, :])
    if coef_err > COEF_RTOL or np.any(rel[rows, cols] > tol[cols]):
        mags = [abs(p) for p in poles if p] or [1.0]
        raise PoleError(
            f"poles {[_fmt(p) for p in poles]}: python-control's closed-loop poles give the "
            f"characteristic polynomial to {coef_err:.2g} (needed {COEF_RTOL:g}) and the poles "
            f"to {rel[rows, cols].max():.2g} (needed {tol.max():.2g}); |p| spans "
            f"{math.log10(max(mags) / min(mags)):.1f} decades. Fix: rescale time (e.g. s -> "
            "ms) so that the poles of one channel lie within a few decades.")
    return GainCheck(computed, wn, zeta, coef_err, float(rel[rows, cols].max()),
                         float(tol.max()))
