"""Open-loop planning (stage 7 of the pipeline): the reference x_d(t), u_d(t).

Owns the validated optimal control problem (:class:`OCPProblem`: bounds, N, tf fixed or
free, the cost and named constraints as users write them, disc obstacles, boundary
conditions fixed, free, boxed or soft), its transcriptions (RK4
multiple shooting, Hermite-Simpson collocation), the initial guesses (straight lines,
both driving directions), the planner built once and re-solved warm
(:class:`Planner`, :func:`plan`, CasADi + IPOPT), the planner in a flat system's flat
outputs' basis (:class:`FlatPlanner`: Chebyshev curves, flatctl's own SQP, QPs by DAQP;
:class:`FlatCurve` its exact curve), and :class:`Trajectory`, which
evaluates a solution anywhere consistently with its transcription and gives the flat
outputs and their derivatives exactly (arrays in python-control's layout, ``time``,
``states`` (nx, N+1), ``inputs`` (nu, N+1); ``to_control()`` gives a
``control.TimeResponseData``). Named ``planning`` (not ``plan``) so that
``flatctl.plan`` stays the function.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.verify`,
:mod:`flatctl.flat`, :mod:`flatctl.laws`, :mod:`flatctl.compile`, :mod:`flatctl.codegen`.
"""

from ._flat import FlatPlanner
from ._flatcurve import FlatCurve
from ._planner import ACCEPTED_STATUS, FEASIBILITY_TOL, Planner, plan
from ._problem import OCPProblem, check_boundary
from ._terms import constraint_margins
from ._trajectory import Trajectory, flat_outputs
from ._transcription import INTERPOLATION, METHODS

__all__ = [
    "ACCEPTED_STATUS",
    "FEASIBILITY_TOL",
    "FlatCurve",
    "FlatPlanner",
    "INTERPOLATION",
    "METHODS",
    "OCPProblem",
    "Planner",
    "Trajectory",
    "check_boundary",
    "constraint_margins",
    "flat_outputs",
    "plan",
]
