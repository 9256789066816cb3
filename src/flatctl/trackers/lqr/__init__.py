"""The time-varying LQR of section 3.1: the law, its Riccati gains, the tracker.

Owns the symbolic law u = sat(u_d - K (x - x_d)) with its gains passed in the reference
row (:func:`lqr_law`, :func:`reference_symbols`, :func:`tracking_outputs`), the backward
Riccati recursion and the frozen-time gains (:func:`riccati_gains`, :func:`dare_gains`),
the gains along a reference (:func:`tv_lqr_gains`) and the compiled tracker
(:class:`LQRTracker`, :func:`lqr_tracker`).

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.compile`,
:mod:`flatctl._c`, and :mod:`flatctl.trackers._common`.
"""

from ._law import lqr_law, reference_symbols, tracking_outputs
from ._riccati import RICCATI_CHUNKS, dare_gains, riccati_gains, symmetric
from ._tracker import LQRTracker, lqr_tracker, tv_lqr_gains

__all__ = [
    "RICCATI_CHUNKS",
    "LQRTracker",
    "dare_gains",
    "lqr_law",
    "lqr_tracker",
    "reference_symbols",
    "riccati_gains",
    "symmetric",
    "tracking_outputs",
    "tv_lqr_gains",
]
