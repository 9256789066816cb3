"""C code generation (stage 6 of the pipeline): compiled laws become C for the robot.

Owns the C writer (:func:`generate_c`: ``NAME.c``, ``NAME.h``, the self-test
``NAME_test.c``, the JSON sidecar and the folder's build kit -- CMake, PlatformIO,
README), in double or float; the rules for C names; the emitter that turns a law's CasADi
SX function into static straight-line C; the C text templates (entry points, return
codes, harness); the sidecar format shared by writer, kit and verifier; the numerical
limits of a law; and the verification of generated C against the independent numpy
evaluation of the law (:func:`verify_c`). ``generate_c(controller, directory)`` is the
one way to write C: compiled laws have no method that writes files.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`, :mod:`flatctl.verify`,
:mod:`flatctl.flat`, :mod:`flatctl.laws`, :mod:`flatctl.compile`.
"""

from ._harness import STRICT_C_FLAGS, BuiltC, build_c
from ._kit import KIT_FILES, c_conflicts
from ._limits import LIMIT_TOL, numerical_limits, shift_pairs
from ._names import MAX_NAME, check_identifier
from ..compile import PRECISIONS
from ._sidecar import ATOL, FLOAT_RANGE_TOL, RTOL, SIDECAR_FORMAT, read_sidecar
from ._templates import RETURN_CODES
from ._verify import VerifyReport, json_safe, verify_c
from ._writer import CodegenResult, generate_c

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
    "generate_c",
    "json_safe",
    "numerical_limits",
    "read_sidecar",
    "shift_pairs",
    "verify_c",
]
