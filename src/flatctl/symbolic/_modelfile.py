"""TOML model files -> :class:`ModelFile` (a :class:`~flatctl.symbolic.System` and what to
verify or use), parsed safely (no eval).

Owns :class:`ModelFile` -- the parsed file, whose invariants are checked again when it is
built directly in Python -- and the loaders :func:`loads_model` and :func:`load_model`.
A model file declares a system dx/dt = f(x, u, p) in the form of the unicycle (3.7)
and the extended unicycle (3.6); optionally a Lyapunov candidate V with the feedback
law to verify along the closed loop (Example 3.2.1, (3.10)-(3.11)), and optionally
the flat outputs z of Section 3.1.1 ((3.3)-(3.5)) (read by :mod:`._modelsymbolic`). For
the Lyapunov verifier a file may also state assumptions on the parameters, the domain of
the states, the equilibrium and the region to certify (read by :mod:`._modelverify`; see
:func:`loads_model`), and the numbers for running the model (``[parameters]`` values,
``[plan]``: :mod:`._modelsections`).

Expressions are read by :mod:`flatctl.symbolic.parse_expression` (a tokenizer and recursive-descent
parser that builds sympy objects directly and never evaluates text).

Loading is bounded: at most 1 MB of text, TOML nested at most 32 levels
(:mod:`flatctl.symbolic._toml`), the parser's limits on every expression, names of at most
64 ASCII characters, and time linear in the number of names and equations (every
membership test is against a set or a dict: 20 000 states load in well under a second).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from decimal import Decimal
from pathlib import Path
from typing import cast

import sympy as sp

from ..errors import ModelError
from ._bounds import FILE_SECONDS, time_budget
from ._display import short
from ._expression import FUNCTIONS, MAX_EXPRESSION_LENGTH, parse_expression
from ._expression_tokens import _show
from ._law import FeedbackLaw
from ._modelsections import (
    PlanSpec,
    check_parameter_values,
    read_plan,
    split_parameters,
)
from ._modelsymbolic import (
    _TOP_KEYS,
    _check_keys,
    _declarations,
    _dynamics,
    _flatness,
    _lyapunov,
)
from ._modelverify import (
    _decided,
    _equilibrium,
    _exact,
    _not_a_state,
    _region,
    _relations,
)
from ._system import System, check_system_name, key_name
from ._toml import read_toml
from ._units import with_file_units

__all__ = ["FUNCTIONS", "MAX_EXPRESSION_LENGTH", "ModelFile", "load_model", "loads_model",
           "parse_expression"]

_MAX_FILE_BYTES = 1_000_000
_COMPARISONS = ("<", "<=", ">", ">=")


@dataclass(frozen=True, repr=False)
class ModelFile:
    """A parsed model file: the system and what the file asks to verify or use.

    Attributes
    ----------
    system : System
        States, inputs, parameters (with their assumptions) and dynamics.
    V : sympy.Expr or None
        Lyapunov candidate in states and parameters ([lyapunov].V).
    law : dict of sympy.Symbol to sympy.Expr or None
        One expression per input in states and parameters ([lyapunov.law]).
    outputs : tuple of sympy.Expr or None
        Flat outputs in states and parameters ([flatness].outputs).
    source : str
        The file path, or ``"<string>"``.
    assumptions : tuple of sympy.Relational
        Relations (<, <=, >, >=) in the parameters only (top-level ``assumptions``), in
        addition to the signs declared by ``positive`` and ``nonnegative``.
    domain : tuple of sympy.Relational
        Relations in the states (and parameters) that delimit where the model holds
        (top-level ``domain``); each involves a state. The equilibrium lies in it.
    equilibrium : dict of sympy.Symbol to sympy.Expr or None
        The point to verify, one exact value (a number or an expression in parameters)
        per state, in state order ([lyapunov].equilibrium; unlisted states are 0). None:
        not given (the origin).
    region : tuple or None
        What to certify ([lyapunov].region): ``("sublevel", c)`` is {V <= c},
        ``("ball", r)`` is |x - x0| <= r about the equilibrium x0, ``("box", {x: (lo,
        hi), ...})`` bounds the listed states (the others are unbounded); c, r, lo, hi
        are exact sympy Rationals (c, r > 0, lo < hi). None: not given.
    params : dict of str to sympy.Rational
        Parameter values by name from a ``[parameters]`` table (``m = 2``), exact, in
        the system's parameter order, within the declared signs and assumptions; empty
        when the file gives none. :meth:`parameter_values` adds values given elsewhere.
    plan : PlanSpec or None
        The reference problem of ``[plan]`` (x0, xf, bounds, tf, N); None: not given.
    """

    system: System
    V: sp.Expr | None
    law: dict[sp.Symbol, sp.Expr] | None
    outputs: tuple[sp.Expr, ...] | None
    source: str
    assumptions: tuple[sp.Relational, ...] = ()
    domain: tuple[sp.Relational, ...] = ()
    equilibrium: dict[sp.Symbol, sp.Expr] | None = None
    region: tuple | None = None
    params: Mapping[str, sp.Rational] = field(default_factory=dict)
    plan: PlanSpec | None = None

    def __post_init__(self):
        where = f"{self.source}: model of {getattr(self.system, 'name', self.system)!r}"
        if not isinstance(self.system, System):
            raise ModelError(f"{where}: system must be a System; got "
                             f"{type(self.system).__name__}.")
        if (self.V is None) != (self.law is None):
            raise ModelError(f"{where}: V and law come together (the [lyapunov] section); "
                             f"got V={_show(self.V)}, law={_show(self.law)}.")
        if self.V is not None and self.law is not None:  # both or neither (checked above)
            object.__setattr__(self, "V", self.system.expr(self.V, "V", allow_inputs=False))
            object.__setattr__(self, "law", self.system.law(self.law))
        if self.outputs is not None:
            outs = tuple(self.system.expr(z, "flat output", allow_inputs=False)
                         for z in self.outputs)
            if not outs or len(set(outs)) != len(outs) or len(outs) != self.system.ninputs:
                raise ModelError(f"{where}: the flat outputs ([flatness].outputs) "
                                 f"{list(outs)} must be distinct, "
                                 f"one per input ({self.system.ninputs}: "
                                 f"{list(self.system.input_names)}). Fix: list exactly "
                                 f"{self.system.ninputs} different output(s).")
            if any(not (z.free_symbols & set(self.system.states)) for z in outs):
                raise ModelError(f"{where}: every flat output ([flatness].outputs) must "
                                 "depend on a state; got "
                                 f"{list(outs)}. Fix: use expressions in the states.")
            object.__setattr__(self, "outputs", outs)
        for key in ("assumptions", "domain"):
            object.__setattr__(self, key, self._checked_relations(key, where))
        if (self.equilibrium is not None or self.region is not None) and self.V is None:
            raise ModelError(f"{where}: an equilibrium or region belongs to a Lyapunov "
                             f"candidate ([lyapunov]); got V=None. Fix: give V and the law.")
        if self.equilibrium is not None:
            object.__setattr__(self, "equilibrium", self._checked_equilibrium(where))
        if self.region is not None:
            object.__setattr__(self, "region", self._checked_region(where))
        if self.V is not None:
            self._check_contains_equilibrium(where)
        object.__setattr__(self, "params", check_parameter_values(
            self.system, self.assumptions, self.params, f"{where}: params"))
        if self.params:      # the values travel with the system: plan, simulate, compile_law
            object.__setattr__(self, "system", self.system.with_values(
                {n: float(v) for n, v in self.params.items()}))
        if self.plan is not None:
            if not isinstance(self.plan, PlanSpec):
                raise ModelError(f"{where}: plan must be a PlanSpec or None; got "
                                 f"{type(self.plan).__name__} {_show(self.plan)}.")
            self.plan.check_names(self.system, where)

    def parameter_values(self, overrides: Mapping[str, object] | None = None,
                         where: str = "parameter values") -> dict[str, sp.Rational]:
        """The file's ``params`` updated by ``overrides`` (by name; numbers), exact, in
        the system's parameter order, checked like the file's own values.

        Raises
        ------
        ModelError
            An override names no parameter, is not a finite number, or breaks a declared
            sign or an assumption (the message starts with ``where``).

        Examples
        --------
        >>> m = loads_model('''
        ... name = "spring"
        ... states = ["x", "v"]
        ... inputs = ["u"]
        ... positive = ["k", "c"]
        ... [parameters]
        ... k = 2
        ... c = 0.5
        ... [dynamics]
        ... x = "v"
        ... v = "-k*x - c*v + u"
        ... ''')
        >>> m.params, m.parameter_values({"c": 1})
        ({'k': 2, 'c': 1/2}, {'k': 2, 'c': 1})
        """
        merged = {**self.params, **check_parameter_values(
            self.system, (), dict(overrides or {}), where)}
        return check_parameter_values(self.system, self.assumptions, merged, where)

    def _checked_relations(self, key: str, where: str) -> tuple[sp.Relational, ...]:
        value = getattr(self, key)
        if isinstance(value, (str, sp.Basic)) or not isinstance(value, (tuple, list)):
            raise ModelError(f"{where}: {key} must be a tuple of relations such as "
                             f"(x < 1,); got {type(value).__name__} {_show(value)}.")
        states, out = set(self.system.states), []
        for i, rel in enumerate(value):
            w = f"{key}[{i}]"
            if not isinstance(rel, sp.core.relational.Relational) or \
                    rel.rel_op not in _COMPARISONS:
                raise ModelError(f"{where}: {w} must be a sympy relation <, <=, > or >= "
                                 f"(e.g. sympy.Lt(x, 1)); got {_show(rel)}. Fix: give one "
                                 "such relation (== and != are not accepted).")
            try:
                lhs, rhs = (self.system.expr(side, w, allow_inputs=False) for side in rel.args)
            except ModelError as exc:
                raise ModelError(f"{where}: {exc}") from exc
            rel = type(rel)(lhs, rhs, evaluate=False)
            used = sorted(s.name for s in rel.free_symbols & states)
            if key == "assumptions" and used:
                raise ModelError(f"{where}: {w} = {rel} uses the state(s) {used}; assumptions "
                                 "constrain parameters only. Fix: put it in the domain.")
            if key == "domain" and not used:
                raise ModelError(f"{where}: {w} = {rel} involves no state. Fix: put a "
                                 "condition on parameters alone in the assumptions.")
            if _decided(rel) is False:
                raise ModelError(f"{where}: {w} = {rel} is false for every value the "
                                 "declared signs allow. Fix: correct it or the signs.")
            out.append(rel)
        return tuple(out)

    def _checked_equilibrium(self, where: str) -> dict[sp.Symbol, sp.Expr]:
        w = f"{where}: [lyapunov].equilibrium"
        if not isinstance(self.equilibrium, Mapping):
            raise ModelError(f"{w} must be a mapping state -> value; got "
                             f"{type(self.equilibrium).__name__} {_show(self.equilibrium)}.")
        given: dict[str, sp.Expr] = {}
        states = set(self.system.state_names)
        for key, value in self.equilibrium.items():
            name = key_name(key)
            if name not in states:
                raise _not_a_state(self.system, name, w, "give values of states only")
            if name in given:
                raise ModelError(f"{w} gives {name!r} twice. Fix: give each state once.")
            given[name] = _exact(value, self.system, f"{w}.{name}", "an equilibrium value")
        return {s: given.get(s.name, sp.Integer(0)) for s in self.system.states}

    def _checked_region(self, where: str) -> tuple:
        w = f"{where}: [lyapunov].region"
        region = self.region
        if not isinstance(region, tuple) or len(region) != 2 or \
                region[0] not in ("sublevel", "ball", "box"):
            raise ModelError(f"{w} must be (\"sublevel\", c), (\"ball\", r) or (\"box\", "
                             f"{{x: (lo, hi)}}); got {_show(region)}.")
        kind, spec = region
        if kind != "box":
            number = _exact(spec, None, f"{w}.{kind}", "the level" if kind == "sublevel"
                            else "the radius")
            if number <= 0:
                raise ModelError(f"{w}.{kind} must be > 0; got {number}. Fix: give a "
                                 "positive number.")
            return (kind, number)
        if not isinstance(spec, Mapping) or not spec:
            raise ModelError(f"{w}.box must be a non-empty mapping state -> (lo, hi); got "
                             f"{_show(spec)}.")
        box: dict[str, tuple[sp.Rational, sp.Rational]] = {}
        states = set(self.system.state_names)
        for key, bounds in spec.items():
            name = key_name(key)
            if name not in states:
                raise _not_a_state(self.system, name, f"{w}.box", "bound states only")
            if isinstance(bounds, (str, sp.Basic)) or not isinstance(bounds, (tuple, list)) \
                    or len(bounds) != 2:
                raise ModelError(f"{w}.box.{name} must be a pair (lo, hi); got "
                                 f"{_show(bounds)}.")
            lo, hi = (_exact(b, None, f"{w}.box.{name}", "a bound") for b in bounds)
            if not lo < hi or name in box:
                raise ModelError(f"{w}.box.{name}: needs lo < hi, given once; got "
                                 f"({lo}, {hi}). Fix: correct the interval.")
            box[name] = (lo, hi)
        return ("box", {s: box[s.name] for s in self.system.states if s.name in box})

    def _check_contains_equilibrium(self, where: str) -> None:
        """The domain, a box and a sublevel set contain the equilibrium (when decidable)."""
        x0 = self.equilibrium or {s: sp.Integer(0) for s in self.system.states}
        first = list(x0.items())[:10]
        shown = ", ".join(f"{s} = {v}" for s, v in first) + (", ..." if len(x0) > 10 else "")
        for i, rel in enumerate(self.domain):
            at = type(rel)(rel.lhs.xreplace(x0), rel.rhs.xreplace(x0), evaluate=False)
            if _decided(at) is False:
                raise ModelError(f"{where}: the equilibrium ({shown}) is outside the domain: "
                                 f"domain[{i}] = {rel} fails there. Fix: correct the domain "
                                 "or [lyapunov].equilibrium.")
        if self.region is None or self.region[0] == "ball":
            return
        if self.region[0] == "sublevel":
            V = cast(sp.Expr, self.V)
            level = V.xreplace(x0)
            if _decided(sp.LessThan(level, self.region[1], evaluate=False)) is False:
                raise ModelError(f"{where}: [lyapunov].region = \"V <= {self.region[1]}\" "
                                 f"misses the equilibrium ({shown}), where V = {level}. Fix: "
                                 "raise the level.")
            return
        for s, (lo, hi) in self.region[1].items():
            inside = [_decided(sp.GreaterThan(x0[s], lo, evaluate=False)),
                      _decided(sp.LessThan(x0[s], hi, evaluate=False))]
            if False in inside:
                raise ModelError(f"{where}: [lyapunov].region.box.{s} = [{lo}, {hi}] misses "
                                 f"the equilibrium {s} = {x0[s]}. Fix: widen the interval.")

    @property
    def feedback_law(self) -> FeedbackLaw | None:
        """``[lyapunov.law]`` as a :class:`~flatctl.symbolic.FeedbackLaw` (a regulator in
        the system's states and parameters, with V and ``position_error`` -- the distance
        |x - x_eq| to the equilibrium -- as its diagnostics, and the file's parameter values
        as its defaults): what ``compile_law``, ``simulate`` and ``generate_c`` take, from
        Python as from the command line. None without a law."""
        if self.law is None:
            return None
        eq = self.equilibrium or {s: sp.Integer(0) for s in self.system.states}
        distance = sp.sqrt(sum((s - eq[s]) ** 2 for s in self.system.states))
        diagnostics = {"position_error": distance}
        if self.V is not None:
            diagnostics = {"V": self.V, **diagnostics}
        return FeedbackLaw.from_mapping(self.system, self.law, diagnostics=diagnostics)

    def __repr__(self) -> str:
        parts = [f"ModelFile({short(self.system.name, 40)!r}",
                 f"source={short(os.path.basename(self.source) or self.source, 40)!r}",
                 f"states=({short(', '.join(self.system.state_names))})"]
        if self.V is not None:
            parts.append(f"V={short(self.V, 50)}")
        if self.law is not None:
            parts.append(f"law for ({short(', '.join(u.name for u in self.law))})")
        if self.outputs is not None:
            parts.append(f"flat outputs ({short(', '.join(map(str, self.outputs)))})")
        return ", ".join(parts) + ")"

    def to_json(self) -> dict:
        """Plain-dict form for the CLI (expressions and exact numbers as sympy strings)."""
        lyap = None if self.V is None or self.law is None else {
            "V": str(self.V), "law": {u.name: str(e) for u, e in self.law.items()},
            "equilibrium": None if self.equilibrium is None else {
                s.name: str(v) for s, v in self.equilibrium.items()},
            "region": None if self.region is None else {
                self.region[0]: {s.name: [str(lo), str(hi)]
                                 for s, (lo, hi) in self.region[1].items()}
                if self.region[0] == "box" else str(self.region[1])}}
        outs = None if self.outputs is None else [str(z) for z in self.outputs]
        return {"source": self.source, "system": self.system.to_json(), "lyapunov": lyap,
                "flatness": None if outs is None else {"outputs": outs},
                "assumptions": [str(r) for r in self.assumptions],
                "domain": [str(r) for r in self.domain],
                "parameters": {n: str(v) for n, v in self.params.items()},
                "plan": None if self.plan is None else self.plan.to_json()}


def loads_model(text: str, source: str = "<string>") -> ModelFile:
    """Parse the text of a TOML model file.

    Parameters
    ----------
    text : str
        TOML with the keys name, states, inputs, dynamics (required), parameters,
        positive, nonnegative (optional) and the optional sections [lyapunov]
        (V and [lyapunov.law], both required in it unless there are no inputs),
        [flatness] (outputs) and [units] (``kappa = "1/m"``: the units of states, inputs
        and parameters, which reach the plots' labels). ``parameters`` may be a table
        ``[parameters]`` of ``name = number`` lines instead of a list: it declares the
        parameters in that order with their values (``ModelFile.params``). An optional
        ``[plan]`` section states the reference problem for planning and tracking:
        ``x0``, ``xf`` (a list of every state, or a table of some by name), ``bounds``
        (``{name = [lo, hi]}`` for states and inputs), ``tf`` (absent: free) and ``N``
        (default 50) (``ModelFile.plan``, a :class:`PlanSpec`). For the verifier,
        optionally: top-level
        ``assumptions = ["rho < 1", "a*b > 1"]`` (relations in parameters),
        ``domain = ["x > -1"]`` (relations in states and parameters), and in
        [lyapunov] ``equilibrium = {x = 1, y = 0}`` (numbers or expressions in
        parameters; unlisted states are 0) and ``region = "V <= 2"``,
        ``region = {ball = 0.5}`` or ``region = {box = {x = [-1, 1], y = [-2, 2]}}``.
        Numbers are exact: a float is read by its decimal text (0.1 -> 1/10).
    source : str
        Name used in error messages, usually the file path.

    Returns
    -------
    ModelFile

    Raises
    ------
    ModelError
        Malformed TOML, a missing or unknown key, a wrong type or a bad expression;
        the message names the key (``"model.toml: [dynamics].x"``).

    Examples
    --------
    >>> m = loads_model('''
    ... name = "integrator"
    ... states = ["x"]
    ... inputs = ["u"]
    ... [dynamics]
    ... x = "u"
    ... [lyapunov]
    ... V = "x**2/2"
    ... law = {u = "-x"}
    ... ''')
    >>> m.system.time_derivative(m.V, m.law)
    -x**2
    >>> m = loads_model('''
    ... name = "decay"
    ... states = ["x"]
    ... inputs = []
    ... parameters = ["a"]
    ... positive = ["a"]
    ... assumptions = ["a < 2"]
    ... domain = ["x > -1"]
    ... [dynamics]
    ... x = "-a*x*(1 + x)"
    ... [lyapunov]
    ... V = "x**2"
    ... region = {box = {x = [-0.5, 1]}}
    ... ''')
    >>> m.assumptions, m.domain, m.equilibrium, m.region
    ((a < 2,), (x > -1,), None, ('box', {x: (-1/2, 1)}))
    """
    with time_budget(FILE_SECONDS, f"loading the model file {source} ({FILE_SECONDS:g} s)"):
        return _loads_model(text, source)


def _loads_model(text: str, source: str) -> ModelFile:
    if not isinstance(text, str):
        raise ModelError(f"{source}: model text must be a str; got {type(text).__name__}. "
                         "Fix: decode the bytes as UTF-8 or use load_model(path).")
    data = read_toml(text, source)
    _check_keys(data, _TOP_KEYS, f"{source}: top level")
    data, values = split_parameters(data, source)  # [parameters] name = value: names + values
    missing = [k for k in ("name", "states", "inputs", "dynamics") if k not in data]
    if missing:
        raise ModelError(f"{source}: missing required key(s) {missing}. Fix: add them "
                         "(see examples/unicycle_lyapunov.toml).")
    if not isinstance(data["name"], str) or not data["name"].strip():
        raise ModelError(f"{source}: key 'name' must be a non-empty string; got "
                         f"{_show(data['name'])}.")
    try:
        check_system_name(data["name"])
    except ModelError as exc:
        raise ModelError(f"{source}: key 'name': {exc}") from None
    system = with_file_units(_dynamics(data, _declarations(data, source), source),
                             data.get("units"), source)
    V, law = _lyapunov(system, data.get("lyapunov"), source)
    outputs = _flatness(system, data.get("flatness"), source)
    lyapunov = data.get("lyapunov")
    numbers = "assumptions" in data or "domain" in data or values is not None or (
        isinstance(lyapunov, dict) and ("equilibrium" in lyapunov or "region" in lyapunov))
    # floats by their literal decimal text, where numbers are read (the strings are the same)
    exact = read_toml(text, source, parse_float=Decimal) if numbers else data
    lyapunov = exact.get("lyapunov") or {}
    assumptions = _relations(system, exact.get("assumptions"), "assumptions", source)
    params = None if values is None else check_parameter_values(
        system, assumptions, exact["parameters"], f"{source}: [parameters]")
    return ModelFile(system, V, law, outputs, source, assumptions,
                     _relations(system, exact.get("domain"), "domain", source),
                     _equilibrium(system, lyapunov.get("equilibrium"), source),
                     _region(system, lyapunov.get("region"), source), params or {},
                     read_plan(system, data.get("plan"), source))


def load_model(path: str | os.PathLike) -> ModelFile:
    """Read a TOML model file (UTF-8) and parse it with :func:`loads_model`.

    Parameters
    ----------
    path : str or os.PathLike
        The file; its path is the ``source`` in error messages.

    Returns
    -------
    ModelFile

    Raises
    ------
    ModelError
        The file is missing, unreadable, over 1 MB or not UTF-8, or its content is
        refused by :func:`loads_model`.

    Examples
    --------
    >>> load_model("no/such/model.toml")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    flatctl.errors.ModelError: Model file 'no/such/model.toml' does not exist. Fix: ...
    """
    if not isinstance(path, (str, os.PathLike)):
        raise ModelError(f"A model file path is a str or pathlib.Path; got "
                         f"{type(path).__name__} {_show(path)}.")
    name = os.fspath(path)
    try:
        with Path(path).open("rb") as fh:
            raw = fh.read(_MAX_FILE_BYTES + 1)
    except FileNotFoundError:
        raise ModelError(f"Model file {name!r} does not exist. Fix: check the path (relative "
                         "paths start at the current directory).") from None
    except OSError as exc:
        raise ModelError(f"Cannot read model file {name!r}: {exc.strerror or exc}. Fix: give "
                         "a readable file.") from None
    if len(raw) > _MAX_FILE_BYTES:
        raise ModelError(f"Model file {name!r} is larger than {_MAX_FILE_BYTES} bytes. Fix: "
                         "a model file is a short TOML text; check the path.")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ModelError(f"Model file {name!r} is not UTF-8 text: byte "
                         f"{raw[exc.start]:#04x} at offset {exc.start}. Fix: save it as "
                         "UTF-8.") from None
    return loads_model(text, source=name)
