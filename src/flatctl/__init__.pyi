"""Type stubs of the public door: the names ``flatctl/__init__.py`` imports lazily."""

from ._version import __version__ as __version__
from .errors import (
    CallError as CallError,
    CodegenError as CodegenError,
    ControllerFallbackWarning as ControllerFallbackWarning,
    FlatctlError as FlatctlError,
    FlatctlWarning as FlatctlWarning,
    InputError as InputError,
    ModelError as ModelError,
    NotFlatError as NotFlatError,
    OutputExistsError as OutputExistsError,
    PoleError as PoleError,
    SimulationError as SimulationError,
    SolveError as SolveError,
)
from .symbolic import (
    System as System,
    unicycle as unicycle,
    extended_unicycle as extended_unicycle,
    builtin as builtin,
    change_coordinates as change_coordinates,
    polar_coordinates as polar_coordinates,
    goal_frame as goal_frame,
    goal_frame_map as goal_frame_map,
    wrap_angle as wrap_angle,
    saturate as saturate,
    signed_floor as signed_floor,
    ModelFile as ModelFile,
    load_model as load_model,
    loads_model as loads_model,
    parse_expression as parse_expression,
)
from .verify import (
    verify_lyapunov as verify_lyapunov,
    LyapunovResult as LyapunovResult,
    Verdict as Verdict,
    Counterexample as Counterexample,
    LaSalle as LaSalle,
    Region as Region,
    RegionEstimate as RegionEstimate,
    estimate_region as estimate_region,
)
from .flat import (
    flatness as flatness,
    extend as extend,
    FlatnessResult as FlatnessResult,
    FlatParametrization as FlatParametrization,
    GainDesign as GainDesign,
    design_gains as design_gains,
    error_dynamics as error_dynamics,
    gains_from_damping as gains_from_damping,
    gains_from_pole_sets as gains_from_pole_sets,
    gains_from_poles as gains_from_poles,
    parse_poles as parse_poles,
    poles_from_damping as poles_from_damping,
)
from .laws import (
    FeedbackLaw as FeedbackLaw,
    pose_system as pose_system,
    pose_lyapunov as pose_lyapunov,
    pose_law as pose_law,
    pose_feedback_law as pose_feedback_law,
    tracking_law as tracking_law,
    extended_unicycle_tracking_law as extended_unicycle_tracking_law,
    kinematic_tracking_law as kinematic_tracking_law,
    initial_speed as initial_speed,
)
from .compile import (
    CompiledLaw as CompiledLaw,
    StatefulCompiledLaw as StatefulCompiledLaw,
    compile_law as compile_law,
    Controller as Controller,
    StatefulController as StatefulController,
    PoseController as PoseController,
    FlatTracker as FlatTracker,
    KinematicTracker as KinematicTracker,
)
from .trackers import (
    LQRTracker as LQRTracker,
    MPCTracker as MPCTracker,
    lqr_tracker as lqr_tracker,
    mpc_tracker as mpc_tracker,
    tv_lqr_gains as tv_lqr_gains,
)
from .codegen import (
    generate_c as generate_c,
    verify_c as verify_c,
)
from .planning import (
    Planner as Planner,
    FlatPlanner as FlatPlanner,
    plan as plan,
    OCPProblem as OCPProblem,
    Trajectory as Trajectory,
)
from .sim import (
    simulate as simulate,
    monte_carlo as monte_carlo,
    SimulationResult as SimulationResult,
    MonteCarloResult as MonteCarloResult,
    to_control as to_control,
    Comparison as Comparison,
    compare_trackers as compare_trackers,
    sweep as sweep,
    sweep_summary as sweep_summary,
    save_sweep as save_sweep,
    StartSet as StartSet,
    box_starts as box_starts,
    grid_starts as grid_starts,
    sublevel_starts as sublevel_starts,
    estimate_roa_sampled as estimate_roa_sampled,
    RoaEstimate as RoaEstimate,
)
from .plot import (
    plot_trajectory as plot_trajectory,
    plot_paths as plot_paths,
    plot_states as plot_states,
    plot_inputs as plot_inputs,
    plot_lyapunov as plot_lyapunov,
    plot_tracking_error as plot_tracking_error,
    plot_comparison as plot_comparison,
    plot_roa as plot_roa,
)
from .cli import (
    run_demo as run_demo,
    course_reference as course_reference,
    plan_json as plan_json,
    plan_report as plan_report,
)

__all__: list[str]
