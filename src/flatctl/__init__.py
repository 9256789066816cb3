"""flatctl: derive, prove, plan, compile and generate C for robot feedback controllers."""

from .errors import CodegenError, FlatctlError, ModelError, NotFlatError, PoleError, SolveError
from .models import builtin, extended_unicycle, unicycle
from .system import System

__version__ = "0.1.0"

__all__ = [
    "FlatctlError", "ModelError", "NotFlatError", "PoleError", "SolveError", "CodegenError",
    "System", "unicycle", "extended_unicycle", "builtin",
]
