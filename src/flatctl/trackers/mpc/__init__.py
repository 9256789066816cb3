"""The nonlinear MPC of section 3.1, in one home: problem, QP solver, step, tracker, C.

- the problem as data (:class:`PredictiveLaw`, :func:`predictive_law`: weights, horizon,
  bounds, symbol layouts, the :data:`COUNTERS`);
- flatctl's own QP solver (:class:`StageQP`: a Riccati-based primal-dual interior point
  in SX, soft state bounds; :func:`polish_function`: its active-set polish);
- the step (:class:`MPCSolver`: linearization at the shifted plan, the interior start,
  the iterations, the polish, the finish with its fallback; RTI or SQP; its C as the C
  toolchain's iterative step);
- the tracker (:class:`MPCTracker`, :func:`mpc_tracker`: native step, warm start,
  counters, reference windows) and what it tells code generation (its ``SolverEntry``).

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.compile`,
:mod:`flatctl._c`, :mod:`flatctl.trackers.lqr` and :mod:`flatctl.trackers._common`.
"""

from ._problem import COUNTERS, MAX_HORIZON, PredictiveLaw, predictive_law
from ._polish import POLISH_RHO, POLISH_ROUNDS, POLISH_SOLVES, POLISH_TOL, polish_function
from ._qp import MU_MIN, StageQP
from ._solver import (
    EXIT_MU,
    ITERATIONS,
    MAX_ITERATIONS,
    METHODS,
    MU_TOL,
    RES_TOL,
    SOFT_WEIGHT,
    SQP_ITERATIONS,
    STAT_TOL,
    MPCSolver,
    build_solver,
)
from ._tracker import MAX_ITERATIONS_CAP, MPCTracker, mpc_tracker

__all__ = [
    "COUNTERS",
    "EXIT_MU",
    "ITERATIONS",
    "MAX_HORIZON",
    "MAX_ITERATIONS",
    "MAX_ITERATIONS_CAP",
    "METHODS",
    "MU_MIN",
    "MU_TOL",
    "POLISH_RHO",
    "POLISH_ROUNDS",
    "POLISH_SOLVES",
    "POLISH_TOL",
    "RES_TOL",
    "SOFT_WEIGHT",
    "SQP_ITERATIONS",
    "STAT_TOL",
    "MPCSolver",
    "MPCTracker",
    "PredictiveLaw",
    "StageQP",
    "build_solver",
    "mpc_tracker",
    "polish_function",
    "predictive_law",
]
