"""Tracker families of section 3.1 that need more than one formula, each in a home of its own.

- :mod:`flatctl.trackers.lqr` -- the time-varying LQR: Riccati recursion, gains along a
  reference, the compiled tracker (:class:`LQRTracker`, :func:`lqr_tracker`,
  :func:`tv_lqr_gains`);
- :mod:`flatctl.trackers.mpc` -- the nonlinear MPC: problem, windows, flatctl's own
  interior-point QP, RTI/SQP, counters (:class:`MPCTracker`, :func:`mpc_tracker`).

What the families share about a reference (sample times, the linearization along it,
the weights) is :mod:`flatctl.trackers._common`. Every tracker follows the protocols of
:mod:`flatctl.compile` (``Controller`` / ``StatefulController`` for simulation and
sweeps, ``CTarget`` for code generation); later tracker kinds join here.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.verify`,
:mod:`flatctl.flat`, :mod:`flatctl.laws`, :mod:`flatctl._c`, :mod:`flatctl.compile`.
Inside, ``mpc`` may import ``lqr`` (the terminal weight is the LQR cost-to-go), never the
reverse.
"""

from ._common import check_weights, discrete_jacobians, sample_times
from .lqr import LQRTracker, lqr_law, lqr_tracker, reference_symbols, tracking_outputs, \
    tv_lqr_gains
from .mpc import COUNTERS, MPCTracker, PredictiveLaw, mpc_tracker, predictive_law

__all__ = [
    "COUNTERS",
    "LQRTracker",
    "MPCTracker",
    "PredictiveLaw",
    "check_weights",
    "discrete_jacobians",
    "lqr_law",
    "lqr_tracker",
    "mpc_tracker",
    "predictive_law",
    "reference_symbols",
    "sample_times",
    "tracking_outputs",
    "tv_lqr_gains",
]
