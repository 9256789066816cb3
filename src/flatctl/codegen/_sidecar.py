"""The JSON sidecar ``NAME.json`` beside generated C: what the files hold, read back safely.

The sidecar records the controller kind, its options and parameter values (the header
comment repeats them for people), the precision, the entry points, the numerical limits,
the README section of the controller and the SHA-256 of the C files. A JSON file is
parsed exactly and safely; parsing the C comment back would be brittle. Writer, kit and
verifier share this module's constants and readers.
"""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

from .._c import PRECISIONS, check_identifier
from ..errors import CodegenError, FlatctlWarning

__all__ = ["ATOL", "FLOAT_RANGE_TOL", "RTOL", "SIDECAR_FORMAT", "check_matching",
           "read_sidecar", "sidecars_in", "targets", "validate_sidecar"]

#: C vs Python agreement in double: |c - p| <= ATOL + RTOL*|p|. Both paths round
#: differently (operation order, libm vs numpy); observed differences are ~1e-15.
ATOL = RTOL = 1e-12
#: Float C vs the double law: |c - p| <= FLOAT_RANGE_TOL * (range of that output over the
#: rows checked), the accuracy goal of single precision (float's epsilon is 1.2e-7; the
#: laws lose a few hundred ulps in their wraps and divisions at most).
FLOAT_RANGE_TOL = 1e-4
#: ``format`` of the JSON sidecar.
SIDECAR_FORMAT = "flatctl-codegen/2"


def targets(directory: Path, name: str) -> tuple[Path, Path, Path, Path]:
    """``(NAME.c, NAME.h, NAME_test.c, NAME.json)`` in ``directory``."""
    c, h, t, j = (directory / f"{name}{ext}" for ext in (".c", ".h", "_test.c", ".json"))
    return c, h, t, j


def _digest(path: Path) -> str | None:
    if path.is_symlink() or not path.is_file():
        return None
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return None


def validate_sidecar(directory: Path, data: dict) -> str | None:
    """Why the sidecar ``data`` in ``directory`` cannot describe a controller to the kit
    (None: it can): its name passes the C-name check and is its file's stem, its
    precision is known, its NAME.c and NAME.h are regular files whose SHA-256 it
    records, and its README section renders from checked fields."""
    from ._kit_readme import readme_from_sidecar
    name = data.get("name")
    try:
        check_identifier(name)
    except CodegenError as exc:
        return f"its name: {exc}"
    if data.get("precision") not in PRECISIONS:
        return (f"its precision {str(data.get('precision'))[:20]!r} is not one of "
                f"{sorted(PRECISIONS)}")
    recorded = data.get("sha256")
    for path in targets(Path(directory), str(name))[:2]:
        digest = _digest(path)
        if digest is None:
            return f"{path.name} is missing or not a regular file"
        if not isinstance(recorded, dict) or recorded.get(path.name) != digest:
            return f"{path.name} is not the file its sidecar records (SHA-256)"
    try:
        readme_from_sidecar(data)
    except (CodegenError, AttributeError, TypeError, ValueError) as exc:
        return f"a field is not of its kind ({exc})"
    return None


def sidecars_in(directory: Path) -> list[dict]:
    """Every valid flatctl sidecar in ``directory`` (sorted by name): other JSON is
    ignored; a sidecar of flatctl's format that does not validate
    (:func:`validate_sidecar`) is named in a warning and left out."""
    found = []
    for path in sorted(Path(directory).glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except (json.JSONDecodeError, UnicodeDecodeError, OSError, RecursionError):
            continue
        if not (isinstance(data, dict) and data.get("format") == SIDECAR_FORMAT):
            continue
        problem = ("its name is not its file's stem" if path.stem != data.get("name")
                   else validate_sidecar(directory, data))
        if problem is not None:
            warnings.warn(f"{path.name} is left out of the folder's build kit: {problem}. "
                          "Fix: regenerate that controller with flatctl, or remove the "
                          "file.", FlatctlWarning, stacklevel=3)
            continue
        found.append(data)
    return found


def read_sidecar(directory: Path, name: str) -> dict:
    """The sidecar of ``NAME`` in ``directory``, checked to be a flatctl sidecar.

    Raises
    ------
    CodegenError
        A missing file, invalid JSON or a foreign format (each names the fix).
    """
    paths = targets(directory, name)
    missing = [p for p in (paths[0], paths[1], paths[3]) if not p.exists()]
    if missing:
        raise CodegenError(f"{missing[0]} is missing. Fix: write the files first with "
                           f"generate_c(controller, {str(directory)!r}, {name!r}).")
    try:
        data = json.loads(paths[3].read_text())
    except (json.JSONDecodeError, UnicodeDecodeError, OSError) as exc:
        raise CodegenError(f"{paths[3]} cannot be read as JSON ({exc}). Fix: regenerate the "
                           "files with generate_c(..., force=True).") from None
    if not isinstance(data, dict) or data.get("format") != SIDECAR_FORMAT:
        found = data.get("format") if isinstance(data, dict) else None
        raise CodegenError(f"{paths[3]} is not a flatctl sidecar of format "
                           f"{SIDECAR_FORMAT!r} (found {found!r}). Fix: regenerate with "
                           "generate_c(..., force=True).")
    return data


def check_matching(controller, data: dict, path: Path) -> None:
    """Raise unless ``controller`` is the one the sidecar ``data`` describes."""
    spec = controller.to_spec()
    want = data["controller"]
    if spec.get("kind") != want.get("kind") or spec["params"] != want.get("params"):
        raise CodegenError(f"{path} describes {want.get('kind')!r} with {want.get('params')}, "
                           f"but the controller given is {spec.get('kind')!r} with "
                           f"{spec['params']}. Fix: pass the controller the files were "
                           "generated from, or regenerate them.")
