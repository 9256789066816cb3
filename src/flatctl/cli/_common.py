"""What every ``flatctl`` command shares: exit codes, output, number and model parsing."""

from __future__ import annotations

import json
import math
import re
from fractions import Fraction
from pathlib import Path

from ..errors import InputError

__all__ = ["EXIT_BAD_INPUT", "EXIT_FAILED", "EXIT_INTERNAL", "EXIT_OK", "EXIT_REFUTED",
           "EXIT_UNKNOWN", "OFF", "UsageError", "emit", "json_default", "load_system_arg",
           "parse_floats", "parse_limit", "parse_params", "parse_range"]

#: The word that turns a limit option off (``--v-max off``).
OFF = "off"

#: Exit statuses: each means one thing. 0 done / proven; 1 refuted (a checked
#: counterexample), a plan that failed, generated C that failed its check, a run whose
#: controller failed (see each command); 2 bad input; 3 unknown (what was not shown is
#: named); 4 an internal error of flatctl (a defect: never an answer); 130 Ctrl-C.
EXIT_OK, EXIT_REFUTED, EXIT_BAD_INPUT, EXIT_UNKNOWN, EXIT_INTERNAL = 0, 1, 2, 3, 4
#: A run whose controller fell back on some steps (the same status as a failed solve).
EXIT_FAILED = EXIT_REFUTED


class UsageError(InputError):
    """Bad command-line input (exit 2)."""


def json_default(obj):
    try:
        import numpy as np
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
    except ImportError:  # pragma: no cover
        pass
    return str(obj)


def emit(data: dict, text: str, as_json: bool) -> None:
    """One JSON object (``--json``; never NaN or inf tokens), else the text report."""
    if as_json:
        print(json.dumps(data, indent=2, default=json_default, allow_nan=False))
    else:
        print(text)


#: A decimal number as the command line takes it: no underscores (Python's float reads
#: "1_0" as 10), no hexadecimal, no "inf"/"nan" words (those are refused as non-finite).
_DECIMAL = re.compile(r"^\s*[-+]?(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?\s*$")


def parse_floats(text: str, what: str, count: int | None = None) -> list[float]:
    """``"0,0,-1.5708"`` -> floats (finite, decimal notation), checking the count."""
    parts = text.split(",")
    bad = [t for t in parts if not _DECIMAL.match(t) and t.strip().lower().lstrip("+-")
           not in ("inf", "infinity", "nan")]
    if bad:
        raise UsageError(f"{what}: expected comma-separated decimal numbers like 0,0,-1.5708; "
                         f"got {text!r} ({bad[0].strip()!r} is not one: no underscores or "
                         "hexadecimal).")
    try:
        values = [float(t) for t in parts]
    except ValueError:
        raise UsageError(f"{what}: expected comma-separated numbers like 0,0,-1.5708; got "
                         f"{text!r}.") from None
    if any(not math.isfinite(v) for v in values):
        raise UsageError(f"{what}: every value must be finite; got {text!r}.")
    if count is not None and len(values) != count:
        raise UsageError(f"{what}: expected {count} numbers, got {len(values)} ({text!r}).")
    return values


def parse_limit(text: str | None, what: str):
    """A limit option (``--v-max``, ``--a-max`` ...): a number > 0, :data:`OFF` (``off`` or
    ``none``: the limit turned off) or None (not given: the default)."""
    if text is None:
        return None
    if text.strip().lower() in ("off", "none"):
        return OFF
    value = parse_floats(text, what, 1)[0]
    if value <= 0:
        raise UsageError(f"{what} must be > 0 or 'off'; got {text!r}. Fix: e.g. {what} 1.5, "
                         f"or {what} off.")
    return value


def parse_range(item: str, what: str) -> tuple[str, tuple[float, float]]:
    """``NAME=LO:HI`` (``--bound v=-0.5:0.5``, ``--box x=-1:1``) -> (name, (lo, hi)), lo < hi."""
    name, sep, rng = item.partition("=")
    lo, sep2, hi = rng.partition(":")
    name = name.strip()
    if not sep or not sep2 or not name:
        raise UsageError(f"{what}: expected NAME=LO:HI items like x=-1:1; got {item!r}.")
    lo_v = parse_floats(lo, f"{what} {name} low", 1)[0]
    hi_v = parse_floats(hi, f"{what} {name} high", 1)[0]
    if not lo_v < hi_v:
        raise UsageError(f"{what} {item!r}: LO must be below HI. Fix: e.g. "
                         f"{name}={min(lo_v, hi_v)}:{max(lo_v, hi_v) + (lo_v == hi_v)}.")
    return name, (lo_v, hi_v)


def parse_params(items) -> dict[str, Fraction]:
    """``["k=2", "c=0.5"]`` (``--param NAME=VALUE``, repeatable) -> exact values by name."""
    out: dict[str, Fraction] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--param: expected NAME=VALUE like k=2; got {item!r}.")
        if name in out:
            raise UsageError(f"--param: {name!r} is given twice. Fix: give it once.")
        number = parse_floats(value, f"--param {name}", 1)[0]
        out[name] = Fraction(value.strip()) if _decimal(value) else Fraction(number)
    return out


def _decimal(text: str) -> bool:
    try:
        Fraction(text.strip())
    except (ValueError, ZeroDivisionError):
        return False
    return True


def load_system_arg(spec: str):
    """A built-in model name or a TOML model file -> (System, ModelFile | None)."""
    from ..symbolic import BUILTIN_MODELS, builtin
    if spec.replace("_", "-") in BUILTIN_MODELS:
        return builtin(spec), None
    if spec.endswith(".toml") or Path(spec).exists():
        from ..symbolic import load_model
        model = load_model(spec)
        return model.system, model
    raise UsageError(f"Unknown model {spec!r}: give one of {sorted(BUILTIN_MODELS)} or a "
                     "model file FILE.toml.")
