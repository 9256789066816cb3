"""Numbers a model file gives for running its model: ``[parameters]`` values and ``[plan]``.

The symbolic sections of a model file (dynamics, Lyapunov candidate and law, flat outputs)
keep their parameters symbolic; a file may also give the numbers that planning,
simulation and C need, so that the command line runs without repeating them:

- ``[parameters]`` written as a table ``name = number`` (instead of the list form
  ``parameters = ["m", "c"]``) declares the parameters, in that order, *and* their values.
  The values are exact (a TOML float is read by its decimal text) and must respect the
  declared signs (``positive``, ``nonnegative``) and the ``assumptions``.
- ``[plan]`` -- the reference a tracker follows: ``x0`` and ``xf`` (every state in order
  as a list, or a subset by name as a table), ``bounds`` (``name = [lo, hi]`` for states
  and inputs; ``-inf``/``inf`` for an open side), ``tf`` (fixed final time, s; absent:
  free) and ``N`` (intervals, default 50); and the cost and constraints as users write
  them: ``cost`` and ``terminal_cost`` (expressions in the model's names, ``t`` and
  ``tf``), the quadratic shorthand ``Q``, ``R``, ``x_ref``, ``u_ref``, ``P_f`` (weights as
  a list of diagonal entries or a list of rows; references as a list or a table by
  name), ``time_weight``, ``xf_bounds`` (``state = [lo, hi]``), ``xf_weight``
  (``state = weight``: a soft final state), and the tables ``[plan.constraints]`` and
  ``[plan.terminal_constraints]`` (``name = "relation"``). It becomes a
  :class:`PlanSpec`; every expression is parsed and every weight checked when the file is
  read.

Every refusal names the file, the key and the value that arrived, and the fix.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from decimal import Decimal
from fractions import Fraction
from types import MappingProxyType

import sympy as sp

from ..errors import InputError, ModelError
from ._expression_tokens import _show
from ._objectives import build_cost, check_reference, check_weight, named_constraints
from ._system import System, check_parameter_sign

__all__ = ["MAX_PLAN_INTERVALS", "OBJECTIVE_KEYS", "PLAN_KEYS", "PlanSpec",
           "check_parameter_values", "read_plan", "split_parameters"]

#: Keys of a model file's ``[plan]`` section.
PLAN_KEYS = ("x0", "xf", "bounds", "tf", "N", "time_weight", "cost", "terminal_cost", "Q",
             "R", "x_ref", "u_ref", "P_f", "xf_bounds", "xf_weight", "constraints",
             "terminal_constraints")
#: The keys of ``[plan]`` that pose the cost and the constraints (:meth:`PlanSpec.objectives`).
OBJECTIVE_KEYS = PLAN_KEYS[5:]
#: Most intervals a model file's ``[plan]`` may ask for (the transcription has about
#: N * (states + inputs) variables; 10 000 intervals already take IPOPT seconds).
MAX_PLAN_INTERVALS = 10_000
_DEFAULT_N = 50


# ---------------------------------------------------------------- [parameters]
def split_parameters(data: Mapping, source: str) -> tuple[dict, dict | None]:
    """``(data, None)`` when ``parameters`` is the list of names (or absent); for the table
    form ``(data with parameters = its keys, the table)``."""
    table = data.get("parameters")
    if not isinstance(table, dict):
        return dict(data), None
    nested = [k for k, v in table.items() if isinstance(v, (dict, list))]
    if nested:
        raise ModelError(f"{source}: [parameters].{nested[0]} must be a number such as 0.5; "
                         f"got {_show(table[nested[0]])}. Fix: one line name = number per "
                         "parameter (or the list form parameters = [\"m\", \"c\"] without "
                         "values).")
    return {**data, "parameters": list(table)}, table


def _exact_number(value: object, where: str) -> sp.Rational:
    """A parameter value exactly: an int, a TOML float by its decimal text, a Fraction or
    a sympy Rational (text is refused: values are numbers)."""
    if isinstance(value, bool) or not isinstance(value, (int, float, Decimal, Fraction,
                                                         sp.Rational)):
        raise ModelError(f"{where} must be a number such as 2 or 0.5; got "
                         f"{type(value).__name__} {_show(value)}. Fix: write a number "
                         "(without quotes).")
    if isinstance(value, sp.Rational):
        return value
    if isinstance(value, Fraction):
        return sp.Rational(value.numerator, value.denominator)
    if (isinstance(value, Decimal) and not value.is_finite()) or (
            isinstance(value, float) and not math.isfinite(value)):
        raise ModelError(f"{where} must be finite; got {value}. Fix: write a finite number.")
    return sp.Rational(str(value) if isinstance(value, Decimal) else repr(value)
                       if isinstance(value, float) else value)


def _unknown_parameter(system: System, name: str, where: str) -> ModelError:
    names = list(system.parameter_names)
    near = difflib.get_close_matches(name, names, n=1)
    hint = f" (did you mean {near[0]!r}?)" if near else ""
    if not names:
        return ModelError(f"{where}: {name!r} is not a parameter: {system.name!r} has no "
                          "parameters. Fix: drop the value.")
    return ModelError(f"{where}: {name!r} is not a parameter of {system.name!r}{hint}; "
                      f"parameters: {names}. Fix: give values of these names only.")


def check_parameter_values(system: System, assumptions, values: Mapping[str, object],
                           where: str) -> dict[str, sp.Rational]:
    """Exact values by parameter name, in the system's parameter order, checked against
    the declared signs and every assumption the values decide.

    Raises
    ------
    ModelError
        A name that is not a parameter, a value that is not a finite number, a negative
        value of a ``positive`` or ``nonnegative`` parameter, or values under which an
        assumption is false (the message names it).

    Examples
    --------
    >>> a, x = sp.symbols("a x", real=True)
    >>> sys = System.create("decay", ["x"], [], [-a * x], ["a"], positive=["a"])
    >>> check_parameter_values(sys, (), {"a": 0.5}, "values")
    {'a': 1/2}
    """
    if not isinstance(values, Mapping):
        raise ModelError(f"{where} must be a mapping name -> number; got "
                         f"{type(values).__name__} {_show(values)}. Fix: e.g. {{'k': 2}}.")
    by_name = {p.name: p for p in system.parameters}
    exact: dict[str, sp.Rational] = {}
    for name, value in values.items():
        if name not in by_name:
            raise _unknown_parameter(system, str(name), where)
        key = f"{where}.{name}" if where.endswith("]") else f"{where} {name}"
        number = _exact_number(value, key)
        check_parameter_sign(system, str(name), number, key)
        exact[name] = number
    substitution = {by_name[n]: v for n, v in exact.items()}
    for i, rel in enumerate(assumptions or ()):
        if rel.xreplace(substitution) is sp.false:
            used = ", ".join(f"{s.name} = {exact[s.name]}" for s in sorted(
                rel.free_symbols, key=lambda s: s.name) if s.name in exact)
            raise ModelError(f"{where}: the values {used} violate assumptions[{i}] = {rel}. "
                             "Fix: give values that satisfy it, or correct the assumption.")
    return {p: exact[p] for p in system.parameter_names if p in exact}


# ---------------------------------------------------------------- [plan]
def _plan_number(value: object, where: str, *, infinite: bool = False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, Decimal)):
        raise ModelError(f"{where} must be a number such as 0 or 1.5; got "
                         f"{type(value).__name__} {_show(value)}. Fix: write a number "
                         "(without quotes).")
    number = float(value)
    if math.isnan(number) or (math.isinf(number) and not infinite):
        allowed = " (-inf or inf only for an open side of a bound)" if infinite else ""
        raise ModelError(f"{where} must be finite{allowed}; got {value}. Fix: write a finite "
                         "number.")
    return number


def _boundary(system: System, value: object, where: str) -> dict[str, float]:
    """``[0, 0, 1]`` (every state, in order) or ``{x = 0, y = 0}`` (a subset by name)."""
    names = system.state_names
    if isinstance(value, list):
        if len(value) != len(names):
            raise ModelError(f"{where} lists {len(value)} numbers {_show(value)}, but "
                             f"{system.name!r} has {len(names)} states {list(names)}. Fix: "
                             "one number per state in that order, or a table of some states "
                             f"by name, e.g. {{{names[0]} = 0}}.")
        return {n: _plan_number(v, f"{where}[{i}] ({n})") for i, (n, v) in
                enumerate(zip(names, value))}
    if not isinstance(value, dict) or not value:
        raise ModelError(f"{where} must be a list of every state [{', '.join('0' for _ in names)}]"
                         f" or a table of states by name such as {{{names[0]} = 0}}; got "
                         f"{type(value).__name__} {_show(value)}. Fix: write one of these.")
    for name in value:
        if name not in names:
            near = difflib.get_close_matches(name, names, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ModelError(f"{where}.{name}: {name!r} is not a state of {system.name!r}"
                             f"{hint}; states: {list(names)}. Fix: name states only (the "
                             "states not listed are left free).")
    return {n: _plan_number(value[n], f"{where}.{n}") for n in names if n in value}


def _bounds(system: System, value: object, where: str) -> dict[str, tuple[float, float]]:
    if not isinstance(value, dict):
        raise ModelError(f"{where} must be a table name = [lo, hi] such as "
                         f"{{{(system.input_names or system.state_names)[0]} = [-1, 1]}}; got "
                         f"{type(value).__name__} {_show(value)}. Fix: write it so.")
    known = (*system.state_names, *system.input_names)
    out = {}
    for name, pair in value.items():
        w = f"{where}.{name}"
        if name not in known:
            near = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ModelError(f"{w}: {name!r} is not a state or input of {system.name!r}"
                             f"{hint}; states {list(system.state_names)}, inputs "
                             f"{list(system.input_names)}. Fix: bound those names only.")
        if not isinstance(pair, list) or len(pair) != 2:
            raise ModelError(f"{w} must be an interval [lo, hi] of two numbers; got "
                             f"{_show(pair)}. Fix: write e.g. {name} = [-1, 1] (-inf or inf "
                             "for an open side).")
        lo, hi = (_plan_number(b, w, infinite=True) for b in pair)
        if lo > hi:
            raise ModelError(f"{w} = [{pair[0]}, {pair[1]}] needs lo <= hi; got lo = {lo} > "
                             f"hi = {hi}. Fix: swap them: [{pair[1]}, {pair[0]}].")
        out[name] = (lo, hi)
    return out


def _intervals(value: object, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not (
            2 <= value <= MAX_PLAN_INTERVALS):
        raise ModelError(f"{where} (the number of intervals) must be an integer from 2 to "
                         f"{MAX_PLAN_INTERVALS}; got {_show(value)}. Fix: e.g. N = 50.")
    return value


def read_plan(system: System, value: object, source: str) -> PlanSpec | None:
    """A model file's ``[plan]`` section as a :class:`PlanSpec` (None when absent).

    Raises
    ------
    ModelError
        Not a table, an unknown or missing key, a name that is not a state (x0, xf) or
        a state or input (bounds), a number that is not finite, lo > hi, tf <= 0, N not
        an integer in [2, MAX_PLAN_INTERVALS]; the message names the key and the value.
    """
    if value is None:
        return None
    where = f"{source}: [plan]"
    if not isinstance(value, dict):
        raise ModelError(f"{where} must be a TOML table; got {type(value).__name__} "
                         f"{_show(value)}. Fix: write it as a [plan] section.")
    unknown = [k for k in value if k not in PLAN_KEYS]
    if unknown:
        near = difflib.get_close_matches(unknown[0], PLAN_KEYS, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ModelError(f"{where}: unknown key(s) {unknown}{hint}; allowed: "
                         f"{list(PLAN_KEYS)}. Fix: correct or remove them.")
    missing = [k for k in ("x0", "xf") if k not in value]
    if missing:
        raise ModelError(f"{where} needs the key(s) {missing}: the start x0 and the goal xf "
                         f"(every state [..] or some by name {{{system.state_names[0]} = 0}}). "
                         "Fix: add them.")
    tf = None
    if "tf" in value:
        tf = _plan_number(value["tf"], f"{where}.tf")
        if tf <= 0:
            raise ModelError(f"{where}.tf must be > 0 (seconds); got {value['tf']}. Fix: a "
                             "positive final time, or remove tf for a free final time.")
    return PlanSpec(_boundary(system, value["x0"], f"{where}.x0"),
                    _boundary(system, value["xf"], f"{where}.xf"),
                    _bounds(system, value.get("bounds", {}), f"{where}.bounds"), tf,
                    _intervals(value.get("N", _DEFAULT_N), f"{where}.N"),
                    _objectives(system, value, where))


def _objectives(system: System, value: Mapping, where: str) -> dict:
    """The cost and constraint keys of ``[plan]``, each checked as the planner will use
    it (expressions parsed in the model's names, weights symmetric positive semidefinite,
    names of states and inputs known)."""
    out: dict = {}
    for key in ("cost", "terminal_cost"):
        if key in value:
            if not isinstance(value[key], str):
                raise ModelError(f"{where}.{key} must be an expression in quotes such as "
                                 f"\"x**2 + u**2\"; got {_show(value[key])}. Fix: write it "
                                 "as a string.")
            out[key] = value[key]
    try:
        build_cost(system, out.get("cost"), out.get("terminal_cost"))
    except ModelError as exc:
        raise ModelError(f"{where}: {exc}") from None
    if "time_weight" in value:
        out["time_weight"] = _plan_number(value["time_weight"], f"{where}.time_weight")
    sizes = {"Q": system.nstates, "R": system.ninputs, "P_f": system.nstates}
    for key, n in sizes.items():
        if key in value:
            out[key] = _matrix(value[key], n, f"{where}.{key}")
    for key, names in (("x_ref", system.state_names), ("u_ref", system.input_names)):
        if key in value:
            ref = value[key]
            ref = {k: _plan_number(v, f"{where}.{key}.{k}") for k, v in ref.items()} \
                if isinstance(ref, dict) else [_plan_number(v, f"{where}.{key}") for v in
                                               (ref if isinstance(ref, list) else [ref])]
            try:
                check_reference(ref, names, f"{where}.{key}")
            except (ModelError, InputError) as exc:
                raise ModelError(str(exc)) from None
            out[key] = ref
    if "xf_bounds" in value:
        box = _bounds(system, value["xf_bounds"], f"{where}.xf_bounds")
        bad = [k for k in box if k not in system.state_names]
        if bad:
            raise ModelError(f"{where}.xf_bounds bounds final states only; {bad} are inputs. "
                             "Fix: bound them in [plan].bounds.")
        out["xf_bounds"] = box
    if "xf_weight" in value:
        table = value["xf_weight"]
        if not isinstance(table, dict) or set(table) - set(system.state_names):
            raise ModelError(f"{where}.xf_weight must be a table state = weight over the "
                             f"states {list(system.state_names)}; got {_show(table)}. Fix: "
                             "e.g. xf_weight = {x = 10}.")
        out["xf_weight"] = {k: _plan_number(v, f"{where}.xf_weight.{k}")
                            for k, v in table.items()}
        if any(v <= 0 for v in out["xf_weight"].values()):
            raise ModelError(f"{where}.xf_weight: every weight must be > 0; got "
                             f"{_show(table)}.")
    for key, kind in (("constraints", "path"), ("terminal_constraints", "terminal")):
        if key in value:
            table = value[key]
            if not isinstance(table, dict) or not all(isinstance(v, str)
                                                      for v in table.values()):
                raise ModelError(f"{where}.{key} must be a table [plan.{key}] of name = "
                                 f"\"relation\" such as corridor = \"y <= 1\"; got "
                                 f"{_show(table)}. Fix: write it so.")
            named_constraints(system, table, kind)
            out[key] = dict(table)
    return out


def _matrix(value: object, n: int, where: str) -> list:
    """A weight from TOML: n diagonal entries, or n rows of n numbers; checked."""
    rows: list
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        rows = [[_plan_number(v, where) for v in r] for r in value]
    elif isinstance(value, list):
        rows = [_plan_number(v, where) for v in value]
    else:
        rows = [_plan_number(value, where)] * n
    try:
        check_weight(rows, n, where)
    except InputError as exc:
        raise ModelError(str(exc)) from None
    return rows


@dataclass(frozen=True)
class PlanSpec:
    """The reference problem a model file states in ``[plan]`` (numbers only).

    Attributes
    ----------
    x0, xf : mapping of str to float
        Start and goal by state name (every state, or the fixed subset; the others free).
    bounds : mapping of str to (float, float)
        ``{name: (lo, hi)}`` for states and inputs (infinite for an open side).
    tf : float or None
        Fixed final time (s); None: free (the planner minimises time and effort).
    N : int
        Number of intervals.

    Examples
    --------
    >>> spec = PlanSpec({"x": 0.0}, {"x": 1.0}, {"u": (-1.0, 1.0)})
    >>> spec.N, spec.tf, spec.to_json()["bounds"]
    (50, None, {'u': [-1.0, 1.0]})
    """

    x0: Mapping[str, float]
    xf: Mapping[str, float]
    bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    tf: float | None = None
    N: int = _DEFAULT_N
    #: the cost and constraint keys as read (see :meth:`objectives`)
    objective: Mapping[str, object] = field(default_factory=dict)

    def __post_init__(self):
        for key in ("x0", "xf", "bounds"):
            value = getattr(self, key)
            if not isinstance(value, Mapping):
                raise ModelError(f"PlanSpec.{key} must be a mapping by name; got "
                                 f"{type(value).__name__} {_show(value)}. Fix: e.g. "
                                 "{'x': 0.0}.")
        checked = {k: {n: _plan_number(v, f"PlanSpec.{k}[{n!r}]") for n, v in
                       getattr(self, k).items()} for k in ("x0", "xf")}
        bounds = {}
        for name, pair in self.bounds.items():
            if isinstance(pair, (str, bytes)) or len(pair) != 2:
                raise ModelError(f"PlanSpec.bounds[{name!r}] must be a pair (lo, hi); got "
                                 f"{_show(pair)}. Fix: e.g. (-1.0, 1.0).")
            lo, hi = (_plan_number(b, f"PlanSpec.bounds[{name!r}]", infinite=True)
                      for b in pair)
            if lo > hi:
                raise ModelError(f"PlanSpec.bounds[{name!r}] = ({lo}, {hi}) has lo > hi. Fix: "
                                 "swap them.")
            bounds[name] = (lo, hi)
        if self.tf is not None and not _plan_number(self.tf, "PlanSpec.tf") > 0:
            raise ModelError(f"PlanSpec.tf must be > 0 or None (free); got {self.tf!r}.")
        _intervals(self.N, "PlanSpec.N")
        object.__setattr__(self, "x0", MappingProxyType(checked["x0"]))
        object.__setattr__(self, "xf", MappingProxyType(checked["xf"]))
        object.__setattr__(self, "bounds", MappingProxyType(bounds))
        if self.tf is not None:
            object.__setattr__(self, "tf", float(self.tf))
        unknown = sorted(set(self.objective) - set(OBJECTIVE_KEYS))
        if unknown:
            raise ModelError(f"PlanSpec.objective: unknown key(s) {unknown}; allowed: "
                             f"{list(OBJECTIVE_KEYS)}.")
        object.__setattr__(self, "objective", MappingProxyType(dict(self.objective)))

    def objectives(self) -> dict:
        """The keyword arguments of :func:`flatctl.plan` for the cost and constraints
        (``cost``, ``Q``, ``constraints``, ...): those the file gives."""
        return {k: (dict(v) if isinstance(v, Mapping) else v)
                for k, v in self.objective.items()}

    def check_names(self, system: System, where: str) -> None:
        """Raise a ModelError when a name is not a state (x0, xf) or a state or input
        (bounds) of ``system``."""
        for key in ("x0", "xf"):
            bad = [n for n in getattr(self, key) if n not in system.state_names]
            if bad:
                raise ModelError(f"{where}: [plan].{key} names {bad}, not states of "
                                 f"{system.name!r} {list(system.state_names)}. Fix: name "
                                 "states only.")
        known = (*system.state_names, *system.input_names)
        bad = [n for n in self.bounds if n not in known]
        if bad:
            raise ModelError(f"{where}: [plan].bounds names {bad}, not states or inputs of "
                             f"{system.name!r}. Fix: bound {list(known)} only.")

    def to_json(self) -> dict:
        """Plain dict (an open side of a bound as None)."""
        side = lambda v: None if math.isinf(v) else v
        return {"x0": dict(self.x0), "xf": dict(self.xf),
                "bounds": {k: [side(lo), side(hi)] for k, (lo, hi) in self.bounds.items()},
                "tf": self.tf, "N": self.N,
                **{k: ({n: ([side(b[0]), side(b[1])] if isinstance(b, tuple) else b)
                           for n, b in v.items()} if isinstance(v, Mapping) else v)
                   for k, v in self.objective.items()}}
