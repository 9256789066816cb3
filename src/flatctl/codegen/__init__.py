"""C code generation (stage 6 of the pipeline): compiled laws become C for the robot.

Owns the C writer (:func:`generate_c`: ``NAME.c``, ``NAME.h``, the self-test
``NAME_test.c``, the JSON sidecar and the folder's build kit -- CMake, PlatformIO,
README), in double or float, for ANY controller through one protocol
(:class:`~flatctl.compile.CTarget`: its entry points are law entries or a solver step);
the C text templates (entry points, return codes, harness); the sidecar format shared by
writer, kit and verifier; the numerical limits of a law; and the verification of
generated C against an independent evaluation in Python (:func:`verify_c`: the law by
numpy, a solver step by CasADi's VM). ``generate_c(controller, directory)`` is the one
way to write C: controllers have no method that writes files. The emitter, the C names
and the build are the C toolchain's (:mod:`flatctl._c`).

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.verify`,
:mod:`flatctl.flat`, :mod:`flatctl.laws`, :mod:`flatctl._c`, :mod:`flatctl.compile`,
:mod:`flatctl.trackers`.
"""

from .._c import MAX_NAME, PRECISIONS, STRICT_C_FLAGS, check_identifier, find_compiler
from ._harness import BuiltC, build_c
from ._kit import KIT_FILES, c_conflicts
from ._limits import LIMIT_TOL, numerical_limits, shift_pairs
from ._reports import CodegenResult, VerifyReport, json_safe
from ._sidecar import ATOL, FLOAT_RANGE_TOL, RTOL, SIDECAR_FORMAT, read_sidecar
from ._templates import RETURN_CODES
from ._verify import verify_c
from ._writer import generate_c

__all__ = [
    "ATOL",
    "FLOAT_RANGE_TOL",
    "KIT_FILES",
    "LIMIT_TOL",
    "MAX_NAME",
    "PRECISIONS",
    "RETURN_CODES",
    "RTOL",
    "SIDECAR_FORMAT",
    "STRICT_C_FLAGS",
    "BuiltC",
    "CodegenResult",
    "VerifyReport",
    "build_c",
    "c_conflicts",
    "check_identifier",
    "find_compiler",
    "generate_c",
    "json_safe",
    "numerical_limits",
    "read_sidecar",
    "shift_pairs",
    "verify_c",
]
