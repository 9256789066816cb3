"""The C toolchain: everything flatctl needs to write, build and load C, and nothing about
controllers.

Owns the straight-line emitter (:func:`emit_function`: a CasADi SX function as one static
C function, in either of the :data:`PRECISIONS`, with the finiteness helpers and the range
rule's checks, :func:`checked_instructions`), the C text of an iterative solver's step
(:mod:`flatctl._c._iterative`: the loop over a solver's pieces that both the native MPC
step and its generated C run), compiler discovery and the flags (:func:`find_compiler`,
:data:`STRICT_FLAGS`, :data:`STRICT_C_FLAGS`, :data:`FAST_MATH_FLAGS`), the native build
and its checked private cache (:func:`build_shared`, :func:`load_shared`,
:func:`build_library`, :func:`cache_dir`, :func:`clear_caches`), and the rules for C names
(:func:`check_identifier`).

Compiled laws (:mod:`flatctl.compile`), the trackers (:mod:`flatctl.trackers`) and the
writer of the user's files (:mod:`flatctl.codegen`) all build on this room; it imports
none of them.

May import: :mod:`flatctl.errors` (and CasADi, numpy).
"""

from ._build import (
    DOUBLE_P,
    FAST_MATH_FLAGS,
    SHARED_FLAGS,
    STRICT_C_FLAGS,
    STRICT_FLAGS,
    batch_kernel,
    bind_batch,
    build_library,
    build_shared,
    casadi_source,
    compile_command,
    find_compiler,
    load_shared,
    require_compiler,
    run_compiler,
    source_tag,
)
from ._cache import cache_dir, clear_caches, remember
from ._emit import emit_function, finiteness_helpers
from ._iterative import IterativeStep
from ._names import DERIVED_SUFFIXES, MAX_NAME, check_identifier, include_guard
from ._precision import PRECISIONS, Precision, precision_of
from ._range import ABSORBING, checked_instructions

__all__ = [
    "ABSORBING",
    "DERIVED_SUFFIXES",
    "DOUBLE_P",
    "FAST_MATH_FLAGS",
    "IterativeStep",
    "MAX_NAME",
    "PRECISIONS",
    "SHARED_FLAGS",
    "STRICT_C_FLAGS",
    "STRICT_FLAGS",
    "Precision",
    "batch_kernel",
    "bind_batch",
    "build_library",
    "build_shared",
    "cache_dir",
    "casadi_source",
    "check_identifier",
    "checked_instructions",
    "clear_caches",
    "compile_command",
    "emit_function",
    "find_compiler",
    "finiteness_helpers",
    "include_guard",
    "load_shared",
    "precision_of",
    "remember",
    "require_compiler",
    "run_compiler",
    "source_tag",
]
