"""Differential flatness and gain design (stage 3 of the pipeline).

Owns the flatness analysis of a :class:`~flatctl.symbolic.System` for chosen outputs
(relative orders, drift b, decoupling matrix J with z^(r) = b + J u, its singular set,
dynamic extension), the flat parametrization of states and inputs with its round-trip
check, and gains from desired poles of the error dynamics (3.5), checked with
python-control (``control.StateSpace``/``control.poles``), and the result as
python-control's flat system (``FlatnessResult.to_control()`` ->
``control.flatsys.FlatSystem``, for ``control.flatsys.point_to_point``). ``parse_poles``
lives here, not in the CLI: it is the safe reader of pole text that the errors of this
stage point Python users to.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic` (and python-control).
"""

from ._flatness import FlatnessResult, FlatParametrization, extend, flatness
from ._reformulate import InputSubstitution, Reformulation
from ._error_dynamics import error_dynamics
from ._gain_check import COEF_RTOL, POLE_RTOL, POLE_SAFETY, GainCheck, check_gains
from ._gains import (
    GainDesign,
    design_gains,
    gains_from_damping,
    gains_from_pole_sets,
    gains_from_poles,
)
from ._poles import MAX_ITEM_CHARS, MAX_POLES, parse_poles, poles_from_damping
from ._parametrization import ROUND_TRIP_TOL, vanishing_factors, zero_set

__all__ = [
    "COEF_RTOL",
    "MAX_ITEM_CHARS",
    "MAX_POLES",
    "POLE_RTOL",
    "POLE_SAFETY",
    "ROUND_TRIP_TOL",
    "FlatParametrization",
    "InputSubstitution",
    "Reformulation",
    "FlatnessResult",
    "GainCheck",
    "GainDesign",
    "check_gains",
    "design_gains",
    "error_dynamics",
    "extend",
    "flatness",
    "gains_from_damping",
    "gains_from_pole_sets",
    "gains_from_poles",
    "parse_poles",
    "poles_from_damping",
    "vanishing_factors",
    "zero_set",
]
