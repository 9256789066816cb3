"""Compilation (stage 5 of the pipeline): symbolic laws become fast native functions.

Owns the ONE sympy -> CasADi bridge (:func:`to_casadi` and the functions built on it:
:func:`casadi_function`, :func:`system_function`, the dynamics and integrator functions
that planning, simulation and the trackers share -- :func:`rk4_function`,
:func:`hermite_function`), and compiled laws: the lowering of a law to CasADi, native C and
a numpy reference (:func:`generic_function`, :func:`reference_function`, with the range
rule at the sympy level, :func:`range_operands`), static (:class:`CompiledLaw`) and
stateful (:class:`StatefulCompiledLaw`) laws behind the :class:`Controller` /
:class:`StatefulController` protocols, the course controllers (:class:`PoseController`,
:class:`FlatTracker`, :class:`KinematicTracker`) with the kind -> class registry that
rebuilds controllers from a spec, and the seam of code generation (:class:`CTarget`,
:class:`LawEntry`, :class:`SolverEntry`). Native builds, the cache and the emitter are the
C toolchain's (:mod:`flatctl._c`); the tracker families are :mod:`flatctl.trackers`.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.verify`,
:mod:`flatctl.flat`, :mod:`flatctl.laws`, :mod:`flatctl._c`.
"""

from ._bridge import (
    SINC_SERIES_BELOW,
    SUPPORTED,
    casadi_function,
    system_function,
    to_casadi,
    unsupported,
)
from ._compiled import BACKENDS
from ._compiled_law import CompiledLaw, compile_law
from ._controllers import (
    CONTROLLER_KINDS,
    FlatTracker,
    KinematicTracker,
    PoseController,
    controller_from_spec,
    register_controller,
)
from ._integrators import (
    check_sample_time,
    dynamics_function,
    hermite_function,
    plant_step,
    rk4_function,
)
from ._lowering import PARALLEL_ROWS, clear_caches, generic_function, reference_function
from ._protocols import (
    Controller,
    CTarget,
    LawEntry,
    SolverEntry,
    StatefulController,
    busy_error,
    fallback_index,
)
from ._range import commanded_memory, range_operands
from ._stateful_law import StatefulCompiledLaw

__all__ = [
    "BACKENDS",
    "CONTROLLER_KINDS",
    "PARALLEL_ROWS",
    "SINC_SERIES_BELOW",
    "SUPPORTED",
    "CTarget",
    "CompiledLaw",
    "Controller",
    "FlatTracker",
    "KinematicTracker",
    "LawEntry",
    "PoseController",
    "SolverEntry",
    "StatefulCompiledLaw",
    "StatefulController",
    "busy_error",
    "check_sample_time",
    "casadi_function",
    "clear_caches",
    "commanded_memory",
    "compile_law",
    "controller_from_spec",
    "dynamics_function",
    "fallback_index",
    "generic_function",
    "hermite_function",
    "range_operands",
    "reference_function",
    "register_controller",
    "plant_step",
    "rk4_function",
    "system_function",
    "to_casadi",
    "unsupported",
]
