"""flatctl: derive, prove, plan, compile and generate C for robot feedback controllers.

The one public door. The symbolic core (systems, coordinates, flatness, laws, Lyapunov
verification) and ``simulate`` are imported eagerly (a function named like its module
must be bound after the module is loaded, or the module would shadow it); modules that
pull in CasADi, python-control or matplotlib are imported on first use of one of their
names, so ``flatctl verify`` starts quickly.
"""

from importlib import import_module

from .coordinates import change_coordinates, goal_frame, goal_frame_map, polar_coordinates
from .errors import (
    CodegenError,
    FlatctlError,
    ModelError,
    NotFlatError,
    PoleError,
    SimulationError,
    SolveError,
)
from .flatness import FlatnessResult, FlatParametrization, extend, flatness
from .functions import saturate, signed_floor, wrap_angle
from .laws import (
    FeedbackLaw,
    pose_feedback_law,
    pose_law,
    pose_lyapunov,
    pose_system,
)
from .lyapunov import Counterexample, LaSalle, LyapunovResult, Verdict, verify_lyapunov
from .models import builtin, extended_unicycle, unicycle
from .simulate import monte_carlo, simulate
from .system import System

__version__ = "0.1.0"

#: name -> module that defines it, imported on first access.
_LAZY = {
    "ModelFile": "modelfile", "load_model": "modelfile", "loads_model": "modelfile",
    "parse_expression": "expression",
    "tracking_law": "laws", "extended_unicycle_tracking_law": "laws",
    "kinematic_tracking_law": "laws", "initial_speed": "laws",
    "Planner": "ocp", "plan": "ocp", "plan_json": "ocp", "plan_report": "ocp",
    "OCPProblem": "ocp_problem", "Trajectory": "trajectory",
    "plot_trajectory": "plotting",
    "PoseController": "controllers", "FlatTracker": "controllers",
    "CompiledLaw": "compiled", "compile_law": "compiled",
    "generate_c": "codegen", "verify_c": "codegen",
    "run_demo": "demo", "course_reference": "demo",
    "SimulationResult": "simresult", "MonteCarloResult": "simresult",
    "plot_paths": "plotting", "plot_states": "plotting", "plot_inputs": "plotting",
    "plot_lyapunov": "plotting", "plot_tracking_error": "plotting",
    "GainDesign": "gains", "design_gains": "gains", "error_dynamics": "gains",
    "gains_from_damping": "gains", "gains_from_pole_sets": "gains",
    "gains_from_poles": "gains", "parse_poles": "gains", "poles_from_damping": "gains",
}


def __getattr__(name):
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'flatctl' has no attribute {name!r}")
    value = getattr(import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "FlatctlError", "ModelError", "NotFlatError", "PoleError", "SolveError", "CodegenError",
    "SimulationError",
    "System", "unicycle", "extended_unicycle", "builtin",
    "change_coordinates", "polar_coordinates", "goal_frame", "goal_frame_map",
    "wrap_angle", "saturate", "signed_floor",
    "FeedbackLaw", "pose_system", "pose_lyapunov", "pose_law", "pose_feedback_law",
    "verify_lyapunov", "LyapunovResult", "Verdict", "Counterexample", "LaSalle",
    "flatness", "extend", "FlatnessResult", "FlatParametrization", "simulate", "monte_carlo",
    *_LAZY,
]
