"""Compilation (stage 5 of the pipeline): symbolic laws become fast native functions.

Owns the ONE sympy -> CasADi bridge (:func:`to_casadi` and the functions built on it),
the native build and its cache (:func:`find_compiler`, :func:`cache_dir`,
:func:`build_shared`, :func:`load_shared`: a private cache whose libraries are checked
before loading), compiled laws -- static (:class:`CompiledLaw`) and stateful
(:class:`StatefulCompiledLaw`) -- behind the :class:`Controller` /
:class:`StatefulController` protocols, the course controllers (:class:`PoseController`,
:class:`FlatTracker`, :class:`KinematicTracker`) with the kind -> class registry that
rebuilds controllers from a spec, the numpy reference evaluation used for independent
cross-checks, the range rule (the intermediates that must be finite for a command to
mean anything: :func:`range_operands`, :func:`checked_instructions`), and the
dynamics/integrator functions that planning and simulation share
(:func:`rk4_function`, :func:`hermite_function`); and the other tracker families of
section 3.1: the time-varying LQR (:func:`tv_lqr_gains`, :class:`LQRTracker`,
:func:`lqr_tracker`: exact Jacobians of the RK4 step, a backward Riccati recursion) and the
nonlinear MPC (:class:`MPCTracker`, :func:`mpc_tracker`: multiple shooting, Gauss-Newton
RTI or SQP, each QP by flatctl's own Riccati-based interior point, :class:`StageQP`);
and flatctl's own C emitter (:func:`emit_function`: an SX function as one straight-line
static C function, in either of the :data:`PRECISIONS`), which writes the MPC's native
step here and every law's C in :mod:`flatctl.codegen`.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.verify`,
:mod:`flatctl.flat`, :mod:`flatctl.laws`.
"""

from ._bridge import (
    SINC_SERIES_BELOW,
    SUPPORTED,
    casadi_function,
    system_function,
    to_casadi,
    unsupported,
)
from ._build import (
    SHARED_FLAGS,
    STRICT_FLAGS,
    build_shared,
    cache_dir,
    casadi_source,
    compile_command,
    find_compiler,
    load_shared,
    run_compiler,
    source_tag,
)
from ._compiled import BACKENDS, CompiledLaw, StatefulCompiledLaw, compile_law
from ._controllers import (
    CONTROLLER_KINDS,
    FlatTracker,
    KinematicTracker,
    PoseController,
    controller_from_spec,
    register_controller,
)
from ._emit import emit_function, finiteness_helpers
from ._integrators import dynamics_function, hermite_function, rk4_function
from ._lqr import LQRTracker, discrete_jacobians, lqr_tracker, sample_times, tv_lqr_gains
from ._mpc import METHODS, MPCSolver, MPCTracker, mpc_tracker
from ._riccati import StageQP, dare_gains, riccati_gains
from ._lowering import PARALLEL_ROWS, clear_caches, generic_function, reference_function
from ._precision import PRECISIONS, Precision, precision_of
from ._protocols import Controller, StatefulController
from ._range import ABSORBING, checked_instructions, commanded_memory, range_operands

__all__ = [
    "ABSORBING",
    "BACKENDS",
    "CONTROLLER_KINDS",
    "PARALLEL_ROWS",
    "SHARED_FLAGS",
    "STRICT_FLAGS",
    "SINC_SERIES_BELOW",
    "SUPPORTED",
    "CompiledLaw",
    "Controller",
    "FlatTracker",
    "KinematicTracker",
    "LQRTracker",
    "METHODS",
    "MPCSolver",
    "PRECISIONS",
    "Precision",
    "MPCTracker",
    "PoseController",
    "StatefulCompiledLaw",
    "StageQP",
    "StatefulController",
    "build_shared",
    "cache_dir",
    "casadi_function",
    "casadi_source",
    "checked_instructions",
    "clear_caches",
    "compile_command",
    "commanded_memory",
    "compile_law",
    "controller_from_spec",
    "dare_gains",
    "discrete_jacobians",
    "dynamics_function",
    "emit_function",
    "find_compiler",
    "finiteness_helpers",
    "generic_function",
    "hermite_function",
    "load_shared",
    "lqr_tracker",
    "mpc_tracker",
    "precision_of",
    "range_operands",
    "reference_function",
    "register_controller",
    "riccati_gains",
    "rk4_function",
    "run_compiler",
    "sample_times",
    "source_tag",
    "system_function",
    "to_casadi",
    "tv_lqr_gains",
    "unsupported",
]
