"""flatctl: derive, prove, plan, compile and generate C for robot feedback controllers.

The one public door. The pipeline's stages are subpackages, each importing only the
stages before it::

    symbolic -> verify -> flat -> laws -> _c -> compile -> trackers -> codegen
             -> planning -> sim -> plot -> cli

Every public name below is imported from its stage on first use (so ``import flatctl``
and ``flatctl verify`` do not pay for CasADi, python-control or matplotlib until they
are needed); the errors and ``__version__`` are imported at once. ``__init__.pyi`` lists
the same names for IDEs and type checkers.
"""

from importlib import import_module

from ._version import __version__
from .errors import (
    CallError,
    CodegenError,
    ControllerFallbackWarning,
    FlatctlError,
    FlatctlWarning,
    InputError,
    ModelError,
    NotFlatError,
    OutputExistsError,
    PoleError,
    SimulationError,
    SolveError,
)

#: public name -> the stage (subpackage or module) that defines it, imported on first use.
_LAZY = {
    "System": "symbolic",
    "unicycle": "symbolic",
    "extended_unicycle": "symbolic",
    "builtin": "symbolic",
    "change_coordinates": "symbolic",
    "polar_coordinates": "symbolic",
    "goal_frame": "symbolic",
    "goal_frame_map": "symbolic",
    "wrap_angle": "symbolic",
    "saturate": "symbolic",
    "signed_floor": "symbolic",
    "ModelFile": "symbolic",
    "load_model": "symbolic",
    "loads_model": "symbolic",
    "parse_expression": "symbolic",
    "verify_lyapunov": "verify",
    "LyapunovResult": "verify",
    "Verdict": "verify",
    "Counterexample": "verify",
    "LaSalle": "verify",
    "Region": "verify",
    "RegionEstimate": "verify",
    "estimate_region": "verify",
    "flatness": "flat",
    "extend": "flat",
    "FlatnessResult": "flat",
    "FlatParametrization": "flat",
    "GainDesign": "flat",
    "design_gains": "flat",
    "error_dynamics": "flat",
    "gains_from_damping": "flat",
    "gains_from_pole_sets": "flat",
    "gains_from_poles": "flat",
    "parse_poles": "flat",
    "poles_from_damping": "flat",
    "FeedbackLaw": "laws",
    "pose_system": "laws",
    "pose_lyapunov": "laws",
    "pose_law": "laws",
    "pose_feedback_law": "laws",
    "tracking_law": "laws",
    "extended_unicycle_tracking_law": "laws",
    "kinematic_tracking_law": "laws",
    "initial_speed": "laws",
    "CompiledLaw": "compile",
    "StatefulCompiledLaw": "compile",
    "compile_law": "compile",
    "Controller": "compile",
    "StatefulController": "compile",
    "PoseController": "compile",
    "FlatTracker": "compile",
    "KinematicTracker": "compile",
    "LQRTracker": "trackers",
    "MPCTracker": "trackers",
    "lqr_tracker": "trackers",
    "mpc_tracker": "trackers",
    "tv_lqr_gains": "trackers",
    "generate_c": "codegen",
    "verify_c": "codegen",
    "Planner": "planning",
    "FlatPlanner": "planning",
    "plan": "planning",
    "OCPProblem": "planning",
    "Trajectory": "planning",
    "simulate": "sim",
    "monte_carlo": "sim",
    "SimulationResult": "sim",
    "MonteCarloResult": "sim",
    "to_control": "sim",
    "compare_trackers": "sim",
    "Comparison": "sim",
    "sweep": "sim",
    "sweep_summary": "sim",
    "save_sweep": "sim",
    "StartSet": "sim",
    "box_starts": "sim",
    "grid_starts": "sim",
    "sublevel_starts": "sim",
    "estimate_roa_sampled": "sim",
    "RoaEstimate": "sim",
    "plot_trajectory": "plot",
    "plot_paths": "plot",
    "plot_states": "plot",
    "plot_inputs": "plot",
    "plot_lyapunov": "plot",
    "plot_tracking_error": "plot",
    "plot_comparison": "plot",
    "plot_roa": "plot",
    "run_demo": "cli",
    "course_reference": "cli",
    "plan_json": "cli",
    "plan_report": "cli",
}


def __getattr__(name):
    stage = _LAZY.get(name)
    if stage is None:
        raise AttributeError(f"module 'flatctl' has no attribute {name!r}")
    value = getattr(import_module(f".{stage}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_LAZY))


__all__ = [
    "__version__",
    "CallError",
    "CodegenError",
    "ControllerFallbackWarning",
    "FlatctlError",
    "FlatctlWarning",
    "InputError",
    "ModelError",
    "NotFlatError",
    "OutputExistsError",
    "PoleError",
    "SimulationError",
    "SolveError",
    *_LAZY,
]
