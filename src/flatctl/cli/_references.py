"""What every ``--law`` builder works with: its context, its result, and the reference.

- :class:`LawContext` -- the model file, the parsed options, the parameter values, and
  the reference on demand; :class:`Built` -- the compiled controller and the plant's
  values; :class:`LawSpec` -- one entry of the registry (:data:`flatctl.cli.LAWS`);
- :func:`read_reference` (``--reference PLAN.json``, checked against the model) and
  :func:`planned_reference` (the file's ``[plan]``).

Below both the registry (:mod:`flatctl.cli._laws`) and the tracker families' builders
(:mod:`flatctl.cli._trackers`), which import it.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._common import UsageError
from ._edges import warn
from ._params import require_params

__all__ = ["MAX_JSON_DEPTH", "MAX_REFERENCE_BYTES", "Built", "LawContext", "LawSpec",
           "planned_reference", "read_reference"]

#: Largest reference document --reference reads (a plan of N = 10 000 is about 2 MB).
MAX_REFERENCE_BYTES = 64 * 1024**2
#: Deepest nesting of brackets a --reference document may have (a plan's is 4).
MAX_JSON_DEPTH = 32


def _json_depth(text: str) -> int:
    """The deepest nesting of [ and { outside strings (stops counting past the limit)."""
    depth = deepest = 0
    in_string = escaped = False
    for ch in text:
        if in_string:
            if escaped:
                escaped = False
            elif ch == "\\":
                escaped = True
            elif ch == '"':
                in_string = False
        elif ch == '"':
            in_string = True
        elif ch in "[{":
            depth += 1
            if depth > deepest:
                deepest = depth
                if deepest > MAX_JSON_DEPTH:
                    return deepest
        elif ch in "]}":
            depth -= 1
    return deepest


@dataclass(frozen=True)
class LawContext:
    """What a builder gets: the model file, the parsed options, the parameter values, and
    the reference on demand (:meth:`reference`: ``--reference`` or the file's ``[plan]``,
    planned once), for laws built along their reference (a time-varying LQR, an MPC)."""

    model: Any
    args: Any
    values: dict
    command: str
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def reference(self):
        """The Trajectory to follow (computed on first use, then kept)."""
        if "reference" not in self._cache:
            path = getattr(self.args, "reference", None)
            self._cache["reference"] = (
                read_reference(path, self.model.system, self.values, self.command) if path
                else planned_reference(self.model, self.values, self.command))
        return self._cache["reference"]


@dataclass(frozen=True)
class Built:
    """A compiled controller and what simulating it needs."""

    controller: Any
    plant_params: dict[str, float]
    notes: tuple[str, ...] = ()


@dataclass(frozen=True)
class LawSpec:
    """One ``--law`` entry."""

    name: str
    summary: str
    options: frozenset[str]
    tracks: bool
    build: Callable[[LawContext], Built]


# ---------------------------------------------------------------- gains


def read_reference(path: str, system, values, command: str):
    """The Trajectory of a ``flatctl plan --json`` document, checked against ``system``."""
    from ..errors import FlatctlError
    from ..planning import Trajectory
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"--reference {path!r} is a directory. Fix: give the JSON file "
                         "that 'flatctl plan FILE --json > plan.json' wrote.")
    try:
        with p.open("rb") as fh:
            raw = fh.read(MAX_REFERENCE_BYTES + 1)
    except FileNotFoundError:
        raise UsageError(f"--reference {path!r} does not exist. Fix: write it first with "
                         "'flatctl plan FILE --json > plan.json', or check the path.") from None
    except OSError as exc:
        raise UsageError(f"--reference {path!r} cannot be read: {exc.strerror or exc}. Fix: "
                         "give a readable file.") from None
    if len(raw) > MAX_REFERENCE_BYTES:
        raise UsageError(f"--reference {path!r} is larger than {MAX_REFERENCE_BYTES} bytes; a "
                         "plan document is far smaller. Fix: check the path.")
    try:
        text = raw.decode("utf-8-sig")
        depth = _json_depth(text)
        if depth > MAX_JSON_DEPTH:
            raise UsageError(f"--reference {path!r} nests brackets more than {MAX_JSON_DEPTH} "
                             "levels deep; a plan document nests 4. Fix: give the output of "
                             "'flatctl plan FILE --json'.")
        data = json.loads(text)
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        where = f" (line {exc.lineno}, column {exc.colno})" \
            if isinstance(exc, json.JSONDecodeError) else ""
        raise UsageError(f"--reference {path!r} is not a JSON document{where}. Fix: give the "
                         "output of 'flatctl plan FILE --json'.") from None
    problem = data.get("problem") if isinstance(data, dict) else None
    stored = problem.get("params") if isinstance(problem, dict) else None
    current = {n: float(v) for n, v in values.items()}
    params = stored if isinstance(stored, dict) and stored else current
    try:
        traj = Trajectory.from_json(data, system, params=params)
    except FlatctlError as exc:
        raise UsageError(f"--reference {path!r}: {exc}") from None
    changed = [n for n, v in current.items() if isinstance(params.get(n), (int, float))
               and params[n] != v]
    if changed:
        warn(command, f"the reference {path!r} was planned with "
             + ", ".join(f"{n} = {params[n]:g}" for n in changed) + "; this run uses "
             + ", ".join(f"{n} = {current[n]:g}" for n in changed) + ".")
    return traj


def planned_reference(model, values, command: str):
    """The reference of a model file's ``[plan]`` section, planned with ``values``."""
    from ..planning import plan
    spec = model.plan
    if spec is None:
        raise UsageError(f"--law tracker follows a reference: {model.source!r} has no [plan] "
                         "section. Fix: add [plan] with x0, xf (and bounds, tf, N), or pass "
                         "--reference plan.json (written by 'flatctl plan FILE --json').")
    from ._plan import same_place
    params = require_params(model.system, values, command)
    if same_place(model.system, dict(spec.x0), dict(spec.xf)):
        warn(command, f"[plan] of {model.source!r}: the goal xf equals the start x0, so the "
             "reference stays put. Fix: a different xf.")
    return plan(model.system, dict(spec.x0), dict(spec.xf), bounds=dict(spec.bounds), N=spec.N,
                tf=spec.tf, params=params, **spec.objectives())
