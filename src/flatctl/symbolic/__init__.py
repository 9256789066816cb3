"""Symbolic models (stage 1 of the pipeline): everything before any numerics.

Owns :class:`System` (dx/dt = f(x, u, p) with real, assumption-carrying symbols), the
built-in models (the unicycle 3.7 and its extension 3.6), the safe expression and relation
parser and TOML model files (nothing is ever evaluated as Python; parsing is bounded:
nesting, exponents, exact sizes, time, TOML depth -- ``MAX_NESTING``, ``MAX_POWER``,
``MAX_BITS``, ``MAX_ARGUMENTS``, ``PARSE_SECONDS``; the numbers a file gives for running its
model: ``[parameters]`` values and the ``[plan]`` section, :class:`PlanSpec`, with its
costs and named constraints as expressions, :class:`Constraint`), the rules for
names that become files and symbols (ASCII, at most ``MAX_NAME_LENGTH`` characters;
:func:`law_name_problem`), changes of coordinates (polar 3.8 -> 3.9, goal frame), the
structure a model shows by its equations (planar unicycle form, pure integrators), and the
sympy vocabulary of laws (angle wrap, saturation, signed floor, removable-singularity guard)
with its numpy twins for cross-checks, the units of a system's names (:class:`Units`, a
model file's ``[units]``), and the short reprs and notebook tables (:func:`short`,
:func:`html_table`) that the results of every stage share, and :func:`as_sympy`, the
``sympify`` every stage uses on a caller's value (text is refused, never evaluated).

May import: :mod:`flatctl.errors` only. No CasADi, no python-control.
"""

from ._coordinates import change_coordinates, goal_frame, goal_frame_map, polar_coordinates
from ._bounds import MAX_ARGUMENTS, MAX_BITS, MAX_NESTING, MAX_POWER, PARSE_SECONDS
from ._display import html_table, short
from ._law import DIAGNOSTIC_NAMES, FeedbackLaw
from ._expression import FUNCTIONS, MAX_EXPRESSION_LENGTH, parse_expression, parse_relation
from ._identifiers import MAX_NAME_LENGTH, law_name_problem
from ._modelfile import ModelFile, load_model, loads_model
from ._modelsections import MAX_PLAN_INTERVALS, PlanSpec
from ._objectives import (
    FINAL_TIME,
    TIME,
    Constraint,
    build_cost,
    check_reference,
    check_weight,
    endpoint_violation,
    named_constraints,
    quadratic_cost,
    terminal_weight,
)
from ._models import BUILTIN_MODELS, builtin, extended_unicycle, unicycle
from ._structure import PlanarStructure, integrator_inputs, integrator_states, planar_structure
from ._system import Law, System, check_parameter_sign, key_name, plain_number
from ._units import MAX_UNIT_LENGTH, Units, unit_problem
from ._values import as_sympy
from ._vocabulary import (
    NUMPY_MODULES,
    guard_removable,
    np_wrap_angle,
    saturate,
    signed_floor,
    wrap_angle,
)

__all__ = [
    "DIAGNOSTIC_NAMES",
    "FeedbackLaw",
    "BUILTIN_MODELS",
    "FUNCTIONS",
    "MAX_ARGUMENTS",
    "MAX_BITS",
    "MAX_EXPRESSION_LENGTH",
    "MAX_NAME_LENGTH",
    "MAX_NESTING",
    "MAX_PLAN_INTERVALS",
    "MAX_POWER",
    "MAX_UNIT_LENGTH",
    "NUMPY_MODULES",
    "PARSE_SECONDS",
    "Law",
    "ModelFile",
    "PlanSpec",
    "FINAL_TIME",
    "TIME",
    "Constraint",
    "build_cost",
    "check_reference",
    "check_weight",
    "endpoint_violation",
    "named_constraints",
    "quadratic_cost",
    "terminal_weight",
    "PlanarStructure",
    "System",
    "check_parameter_sign",
    "plain_number",
    "Units",
    "as_sympy",
    "builtin",
    "change_coordinates",
    "extended_unicycle",
    "goal_frame",
    "goal_frame_map",
    "guard_removable",
    "html_table",
    "integrator_inputs",
    "integrator_states",
    "key_name",
    "law_name_problem",
    "load_model",
    "loads_model",
    "np_wrap_angle",
    "parse_expression",
    "parse_relation",
    "planar_structure",
    "polar_coordinates",
    "saturate",
    "short",
    "signed_floor",
    "unicycle",
    "unit_problem",
    "wrap_angle",
]
