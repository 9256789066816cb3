"""The two precisions of generated C: IEEE-754 binary64 (``double``) and binary32 (``float``).

Everything that depends on the precision is here: the C type, literals (``0.4`` or
``0.4f``), libm names (``sin`` or ``sinf``), the bit pattern of the finiteness test, the
static assertion that stops a build on a target whose type is not that format, the
numpy type the verifier rounds inputs to, and the tolerance of the checks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import CodegenError

__all__ = ["PRECISIONS", "Precision", "precision_of"]


@dataclass(frozen=True)
class Precision:
    """One floating-point format of generated C."""

    name: str            # "double" | "float"
    ctype: str
    suffix: str          # of literals and libm functions
    numpy: type
    uint: str            # the unsigned type of the same width (<stdint.h>)
    exponent_mask: str   # C literal: the exponent bits (all ones: inf or NaN)
    quiet_nan: str       # C literal: the bits of a quiet NaN
    mantissa_digits: int
    max_exponent: int
    assertion: str       # suffix of the static-assertion typedef
    #: relative size of one unit in the last place
    eps: float

    @property
    def largest(self) -> float:
        return float(np.finfo(self.numpy).max)

    def fn(self, name: str) -> str:
        """The libm function ``name`` in this precision (``sin`` -> ``sinf``)."""
        return name + self.suffix

    def literal(self, value: float) -> str:
        """A C literal that reads back as ``value`` rounded to this precision.

        Raises
        ------
        CodegenError
            ``value`` is not finite in this precision (the caller names the parameter).
        """
        with np.errstate(over="ignore"):
            v = self.numpy(value)
        if not math.isfinite(float(v)):
            raise CodegenError(f"{value!r} is not a finite {self.name}")
        text = repr(float(value)) if self.name == "double" else str(v)
        if not any(c in text for c in ".en"):
            text += ".0"
        text += self.suffix
        return f"({text})" if text.startswith("-") else text

    def rounded(self, array) -> np.ndarray:
        """``array`` rounded to this precision, as float64 (exactly the C inputs)."""
        with np.errstate(over="ignore"):
            return np.asarray(array, dtype=float).astype(self.numpy).astype(float)

    def static_assertion(self, name: str) -> str:
        """A C99 static assertion that the C type is this IEEE-754 format."""
        macro = "DBL" if self.name == "double" else "FLT"
        limits = (f"{macro}_MANT_DIG == {self.mantissa_digits} && "
                  f"{macro}_MAX_EXP == {self.max_exponent}")
        size = np.dtype(self.numpy).itemsize
        why = ("double must be IEEE-754 binary64: on targets where it is 32-bit (AVR) or "
               "another format, regenerate with precision=\"float\""
               if self.name == "double" else "float must be IEEE-754 binary32")
        return (f"/* {why}; the compiler stops here (negative array size) otherwise. */\n"
                f"typedef char {name}_{self.assertion}[(sizeof({self.ctype}) == {size} && "
                f"sizeof({self.uint}) == {size} && FLT_RADIX == 2 && {limits}) ? 1 : -1];\n")


PRECISIONS = {
    "double": Precision("double", "double", "", np.float64, "uint64_t",
                        "UINT64_C(0x7ff0000000000000)", "UINT64_C(0x7ff8000000000000)", 53,
                        1024, "needs_ieee_double", 2.0**-52),
    "float": Precision("float", "float", "f", np.float32, "uint32_t",
                       "UINT32_C(0x7f800000)", "UINT32_C(0x7fc00000)", 24, 128,
                       "needs_ieee_float", 2.0**-23),
}


def precision_of(value: object) -> Precision:
    """The :class:`Precision` called ``value`` ('double' or 'float'), else CodegenError."""
    if isinstance(value, Precision):
        return value
    found = PRECISIONS.get(value) if isinstance(value, str) else None
    if found is None:
        raise CodegenError(f"precision must be 'double' or 'float'; got {value!r}. Fix: "
                           "precision='float' for single-precision FPUs (Cortex-M4F) and "
                           "targets whose double is 32-bit (AVR).")
    return found
