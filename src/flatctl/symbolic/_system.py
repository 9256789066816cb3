"""Symbolic control systems: dx/dt = f(x, u, p), or x[k+1] = f(x[k], u[k], p).

The object every stage of flatctl starts from (eqs 3.6, 3.7 and the polar form 3.9
are all instances). A :class:`System` owns its symbols: states and inputs are real
sympy Symbols, parameters are real and may carry the assumption ``positive`` or
``nonnegative``. Expressions handed in by users are matched to the system's own
symbols *by name*, so ``sympy.Symbol("x")`` and the system's real ``x`` are the same
thing to flatctl; a name the system does not declare is a :class:`ModelError`.

A feedback *law* is a mapping ``{input: expression in states and parameters}``.

A system is continuous-time (``kind = "continuous"``, f is dx/dt) or discrete-time
(``kind = "discrete"``, f is the next state x[k+1] after a sample time ``dt``, 1 by
default). Every stage reads ``kind``: a derivative along a discrete model
(:meth:`System.time_derivative`) is refused with the fix -- its counterpart is the
difference :meth:`System.difference`, V(f(x)) - V(x).

A system may carry the *units* of its names (``{"x": "m", "kappa": "1/m"}``, text for
plots and reports, never computed with; :mod:`flatctl.symbolic._units`); they are not
part of equality.

Names are checked by the rules of :mod:`flatctl.symbolic._identifiers` (ASCII, at most
64 characters; a system name may contain ``-`` and ``.``), numbers must be finite, and
building a system takes time linear in its number of symbols and equations.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field

import sympy as sp

from ..errors import ModelError
from ._display import short
from ._declarations import (as_expr, check_name, check_system_name, key_name, make_symbol,
                            names_of, signs)
from ._units import ReadOnlyMap, Units, check_units

__all__ = ["KINDS", "System", "Law", "check_parameter_sign", "plain_number"]

#: The kinds of model: f is dx/dt, or the next state x[k+1].
KINDS = ("continuous", "discrete")

#: A law as flatctl stores it: input symbol -> expression in states and parameters.
Law = Mapping[sp.Symbol, sp.Expr]


@dataclass(frozen=True, repr=False)
class System:
    """A symbolic control system dx/dt = f(x, u, p).

    Build one with :meth:`System.create`; the dataclass fields are the canonical,
    validated form.

    Attributes
    ----------
    name : str
        A short name used in messages and file names.
    states, inputs, parameters : tuple of sympy.Symbol
        Real symbols; parameters may be ``positive`` or ``nonnegative``.
    f : sympy.ImmutableMatrix
        Column of time derivatives, one row per state.
    notes : tuple of str
        How the system was obtained (e.g. the checks of a change of coordinates).
    units : mapping of str to str
        Units of state, input and parameter names (``{"kappa": "1/m"}``), for labels;
        empty by default. Not part of equality.
    values : mapping of str to float
        Known values of parameters (a model file's ``[parameters]``), read-only: planning,
        simulation, compiled laws and trackers use them where a call passes none, so the
        Python door and the command line give one answer. Empty by default. Not part of
        equality (:meth:`with_values`).
    kind : {"continuous", "discrete"}
        ``f`` is dx/dt, or the next state x[k+1].
    dt : float or None
        The sample time of a discrete model (s; > 0), None for a continuous one.
    """

    name: str
    states: tuple[sp.Symbol, ...]
    inputs: tuple[sp.Symbol, ...]
    parameters: tuple[sp.Symbol, ...]
    f: sp.ImmutableMatrix
    notes: tuple[str, ...] = field(default=(), compare=False)
    units: Mapping[str, str] = field(default_factory=Units, compare=False)
    values: Mapping[str, float] = field(default_factory=dict, compare=False, repr=False)
    kind: str = "continuous"
    dt: float | None = None
    _by_name: Mapping[str, sp.Symbol] = field(init=False, repr=False, compare=False)
    #: the symbols an expression may use: (states and parameters, and inputs too)
    _allowed: tuple[frozenset, frozenset] = field(init=False, repr=False, compare=False)

    # ------------------------------------------------------------------ building
    @classmethod
    def create(
        cls,
        name: str,
        states: Sequence[str | sp.Symbol],
        inputs: Sequence[str | sp.Symbol],
        dynamics: Mapping[str | sp.Symbol, object] | Sequence[object],
        parameters: Sequence[str | sp.Symbol] = (),
        positive: Iterable[str] = (),
        nonnegative: Iterable[str] = (),
        units: Mapping[str | sp.Symbol, str] | None = None,
        kind: str = "continuous",
        dt: float | None = None,
    ) -> System:
        """Build and validate a system.

        Parameters
        ----------
        name : str
            Name of the system.
        states, inputs, parameters : sequence of str or sympy.Symbol
            Declared symbols, in order.
        dynamics : mapping or sequence
            ``{state: dx/dt}`` (every state exactly once), or a sequence aligned with
            ``states``. Entries are sympy expressions or numbers.
        positive, nonnegative : iterable of str
            Names among ``parameters`` (or states) that carry that assumption.
        units : mapping, optional
            ``{name: unit}`` for states, inputs and parameters, e.g. ``{"x": "m"}``.
        kind : {"continuous", "discrete"}
            ``"discrete"``: ``dynamics`` give the next state x[k+1] = f(x[k], u[k], p).
        dt : float, optional
            The sample time of a discrete model (default 1); not for a continuous one.

        Raises
        ------
        ModelError
            Duplicate or bad names, wrong dynamics count, undeclared symbols, a unit for
            a name the system does not declare or an unusable unit text.

        Examples
        --------
        >>> import sympy as sp
        >>> from flatctl import System
        >>> x, u = sp.symbols("x u")
        >>> sys = System.create("integrator", ["x"], ["u"], {x: u})
        >>> sys.time_derivative(x**2)
        2*u*x
        """
        check_system_name(name)
        states, inputs, parameters = (names_of(items, role, name) for items, role in (
            (states, "states"), (inputs, "inputs"), (parameters, "parameters")))
        positive, nonnegative = signs(name, [*states, *parameters], positive, nonnegative)

        def assume(item):
            n = item if isinstance(item, str) else item.name
            if n in positive:
                return {"positive": True}
            if n in nonnegative:
                return {"nonnegative": True}
            return {}

        xs = tuple(make_symbol(s, "State", name, **assume(s)) for s in states)
        us = tuple(make_symbol(s, "Input", name) for s in inputs)
        ps = tuple(make_symbol(s, "Parameter", name, **assume(s)) for s in parameters)
        if not xs:
            raise ModelError(f"System {name!r} declares no state. Fix: list at least one.")
        seen: dict[str, str] = {}
        for role, symbols in (("state", xs), ("input", us), ("parameter", ps)):
            for s in symbols:
                if s.name in seen:
                    raise ModelError(f"Duplicate name {s.name!r} in {name!r}: declared as "
                                     f"{seen[s.name]} and as {role}. Fix: rename one.")
                seen[s.name] = role
        by_name = {s.name: s for s in (*xs, *us, *ps)}
        rows = cls._dynamics_rows(name, xs, dynamics)
        allowed = set(by_name.values())
        rows = [cls._canonical(by_name, allowed, e, f"dynamics of {s.name!r} in {name!r}")
                for s, e in zip(xs, rows)]
        return cls(name, xs, us, ps, sp.ImmutableMatrix(rows),
                   units=check_units(units, by_name, repr(name)), kind=kind,
                   dt=(1.0 if dt is None and kind == "discrete" else dt))

    @classmethod
    def discrete(cls, name: str, states, inputs, update, parameters=(), *, dt: float = 1.0,
                 **options) -> System:
        """A discrete-time system x[k+1] = f(x[k], u[k], p) with sample time ``dt``
        (:meth:`create` with ``kind="discrete"``; ``update`` as ``dynamics`` there).

        Examples
        --------
        >>> import sympy as sp
        >>> x, u = sp.symbols("x u")
        >>> sys = System.discrete("halving", [x], [u], {x: x / 2 + u}, dt=0.1)
        >>> sys.kind, sys.dt, sys.difference(x**2)
        ('discrete', 0.1, -x**2 + (u + x/2)**2)
        """
        return cls.create(name, states, inputs, update, parameters, kind="discrete", dt=dt,
                          **options)

    @staticmethod
    def _dynamics_rows(name, xs, dynamics) -> list[sp.Expr]:
        names = [s.name for s in xs]
        if isinstance(dynamics, Mapping):
            keyed, known = {}, set(names)
            for k, v in dynamics.items():
                kn = key_name(k)
                if kn not in known:
                    raise ModelError(f"Dynamics of {name!r} name {kn!r}, which is not a state; "
                                     f"states: {names}.")
                if kn in keyed:
                    raise ModelError(f"Dynamics of {name!r} give {kn!r} twice.")
                keyed[kn] = v
            missing = [n for n in names if n not in keyed]
            if missing:
                raise ModelError(f"Dynamics of {name!r} miss the states {missing}: "
                                 f"{len(keyed)} equations for {len(names)} states.")
            return [as_expr(keyed[n], f"dynamics of {n!r} in {name!r}") for n in names]
        if isinstance(dynamics, sp.MatrixBase):
            dynamics = list(dynamics)
        if isinstance(dynamics, (str, bytes)) or not isinstance(dynamics, Sequence):
            raise ModelError(f"Dynamics of {name!r} must be a mapping state -> expression or a "
                             f"sequence; got {type(dynamics).__name__}.")
        if len(dynamics) != len(xs):
            raise ModelError(f"System {name!r} has {len(xs)} states {names} but "
                             f"{len(dynamics)} dynamics equations. Fix: give one dx/dt per "
                             "state.")
        return [as_expr(e, f"dynamics of {n!r} in {name!r}") for n, e in zip(names, dynamics)]

    @staticmethod
    def _canonical(by_name: Mapping[str, sp.Symbol], allowed: set | frozenset, expr,
                   where: str) -> sp.Expr:
        expr = as_expr(expr, where)
        swap = {}
        for s in expr.free_symbols:
            s_name = getattr(s, "name", None)
            target = by_name.get(s_name) if isinstance(s_name, str) else None
            if target is None:
                raise ModelError(f"{where} uses the undeclared symbol {str(s)!r}; declared: "
                                 f"{sorted(by_name)}. Fix: declare it or correct the name.")
            if target not in allowed:
                raise ModelError(f"{where} may not use {target.name!r} here; allowed: "
                                 f"{sorted(a.name for a in allowed)}.")
            if s is not target and s != target:
                swap[s] = target
        return expr.xreplace(swap) if swap else expr

    def __post_init__(self):
        check_system_name(self.name)
        for role, group in (("State", self.states), ("Input", self.inputs),
                            ("Parameter", self.parameters)):
            for s in group:
                if not isinstance(s, sp.Symbol):
                    raise ModelError(f"{role}s of {self.name!r} are sympy Symbols; got "
                                     f"{type(s).__name__} {short(repr(s))}. Fix: build the "
                                     "system with System.create.")
                check_name(s.name, role, self.name)
        by_name = {s.name: s for s in (*self.states, *self.inputs, *self.parameters)}
        if len(by_name) != len(self.states) + len(self.inputs) + len(self.parameters):
            raise ModelError(f"Duplicate symbol names in {self.name!r}.")
        if self.f.shape != (len(self.states), 1):
            raise ModelError(f"f of {self.name!r} has shape {self.f.shape}; expected "
                             f"({len(self.states)}, 1).")
        if self.kind not in KINDS:
            raise ModelError(f"kind of {self.name!r} must be one of {KINDS}; got "
                             f"{self.kind!r}. Fix: kind=\"discrete\" for x[k+1] = f(x[k], "
                             "u[k]), else leave it out.")
        if self.kind == "continuous" and self.dt is not None:
            raise ModelError(f"dt is the sample time of a discrete model; {self.name!r} is "
                             f"continuous (got dt = {self.dt!r}). Fix: kind=\"discrete\", or "
                             "drop dt.")
        if self.kind == "discrete":
            dt = self.dt
            if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not (
                    0 < dt < math.inf):
                raise ModelError(f"dt of the discrete model {self.name!r} must be a finite "
                                 f"number of seconds > 0; got {dt!r}. Fix: e.g. dt = 0.1.")
            object.__setattr__(self, "dt", float(dt))
        object.__setattr__(self, "_by_name", by_name)
        object.__setattr__(self, "units", check_units(self.units, by_name, repr(self.name)))
        object.__setattr__(self, "values", self._checked_values(self.values))
        no_inputs = frozenset((*self.states, *self.parameters))
        object.__setattr__(self, "_allowed", (no_inputs, no_inputs | frozenset(self.inputs)))

    def _checked_values(self, values) -> Mapping[str, float]:
        names = {p.name: p for p in self.parameters}
        out = {}
        for name, value in dict(values or {}).items():
            if name not in names:
                raise ModelError(f"values of {self.name!r} name {name!r}, which is not a "
                                 f"parameter; parameters: {sorted(names)}.")
            v = float(value)
            if not (v == v and abs(v) != float("inf")) or (names[name].is_positive
                                                           and v <= 0):
                raise ModelError(f"the value of {name!r} of {self.name!r} must be a finite "
                                 f"number{' > 0' if names[name].is_positive else ''}; got "
                                 f"{value!r}.")
            if (names[name].is_positive or names[name].is_nonnegative) and \
                    0 < v < SMALLEST_NORMAL:
                raise ModelError(f"the value of {name!r} of {self.name!r} is {value!r}, below "
                                 f"the smallest normal double {SMALLEST_NORMAL:g} (a subnormal: "
                                 "its reciprocal overflows). Fix: the value in other units, "
                                 "or 0 where the parameter may vanish.")
            out[name] = v
        return ReadOnlyMap(out)     # read-only, and it pickles (sweeps send systems)

    def with_values(self, values: Mapping[str, object]) -> System:
        """The same system with these parameter values known (see ``values``).

        Examples
        --------
        >>> import sympy as sp
        >>> sys = System.create("decay", ["x"], [], {"x": -sp.Symbol("k") * sp.Symbol("x")},
        ...                     ["k"], positive=["k"])
        >>> dict(sys.with_values({"k": 2}).values)
        {'k': 2.0}
        """
        import dataclasses
        # checked and converted to floats by __post_init__ (it refuses what is not a number)
        return dataclasses.replace(self, values=dict(values))  # type: ignore[arg-type]

    # ------------------------------------------------------------------ access
    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def input_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.inputs)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.parameters)

    @property
    def nstates(self) -> int:
        return len(self.states)

    @property
    def ninputs(self) -> int:
        return len(self.inputs)

    def __getitem__(self, name: str) -> sp.Symbol:
        """The system's own symbol of that name (state, input or parameter)."""
        try:
            return self._by_name[name]
        except KeyError:
            raise ModelError(f"{self.name!r} has no symbol {name!r}; it has "
                             f"{sorted(self._by_name)}.") from None

    @property
    def dynamics(self) -> dict[sp.Symbol, sp.Expr]:
        """``{state: dx/dt}``."""
        return dict(zip(self.states, self.f))

    # ------------------------------------------------------------------ checking
    def expr(self, value, where: str = "expression", allow_inputs: bool = True) -> sp.Expr:
        """Validate ``value`` and rewrite it in this system's symbols.

        Raises
        ------
        ModelError
            When it uses a name the system does not declare (or an input where only
            states and parameters are allowed).
        """
        allowed = self._allowed[1 if allow_inputs else 0]
        return self._canonical(self._by_name, allowed, value, f"{where} of {self.name!r}")

    def law(self, law: Mapping[str | sp.Symbol, object]) -> dict[sp.Symbol, sp.Expr]:
        """Validate a feedback law: exactly one expression per input, in states and
        parameters only.

        Raises
        ------
        ModelError
            A missing input, a key that is not an input, or an expression that uses an
            input or an undeclared name.
        """
        if not isinstance(law, Mapping):
            raise ModelError(f"A law for {self.name!r} is a mapping input -> expression; got "
                             f"{type(law).__name__}.")
        out: dict[sp.Symbol, sp.Expr] = {}
        inputs = set(self.input_names)
        for key, value in law.items():
            kn = key_name(key)
            if kn not in inputs:
                raise ModelError(f"The law names {kn!r}, which is not an input of "
                                 f"{self.name!r}; inputs: {list(self.input_names)}.")
            out[self[kn]] = self.expr(value, f"law for {kn!r}", allow_inputs=False)
        missing = [n for n in self.input_names if self[n] not in out]
        if missing:
            raise ModelError(f"The law for {self.name!r} misses the inputs {missing}. Fix: give "
                             "one expression per input.")
        return {u: out[u] for u in self.inputs}

    # ------------------------------------------------------------------ calculus
    def closed_loop(self, law: Mapping[str | sp.Symbol, object]) -> sp.ImmutableMatrix:
        """f(x, law(x), p): the closed-loop vector field."""
        return self.f.xreplace(self.law(law))

    @property
    def is_discrete(self) -> bool:
        return self.kind == "discrete"

    def require_continuous(self, stage: str) -> None:
        """Raise ModelError when this model is discrete-time: ``stage`` needs dx/dt."""
        if self.is_discrete:
            raise ModelError(f"{stage} needs a time derivative along the dynamics, and "
                             f"{self.name!r} is a discrete-time model (x[k+1] = f(x[k], u[k]), "
                             f"dt = {self.dt:g} s): it has none. Fix: a continuous model "
                             "(kind = \"continuous\"), or a stage that works on steps "
                             "(verify with Delta V, simulate, plan, TV-LQR, MPC).")

    def next_value(self, expr, law: Mapping | None = None) -> sp.Expr:
        """``expr`` one step later, expr(f(x, u)) (discrete models; with ``law`` the
        inputs are replaced by it first)."""
        e = self.expr(expr, "expression to advance")
        update = self.f if law is None else self.closed_loop(law)
        if law is not None:
            e = e.xreplace(self.law(law))
        return e.xreplace(dict(zip(self.states, update)))

    def difference(self, expr, law: Mapping | None = None) -> sp.Expr:
        """Delta of ``expr`` along a discrete model: expr(f(x, u)) - expr(x), the
        counterpart of the time derivative (not simplified)."""
        if not self.is_discrete:
            raise ModelError(f"difference() is the step of a discrete model; {self.name!r} is "
                             "continuous. Fix: time_derivative().")
        e = self.expr(expr, "expression to difference")
        if law is not None:
            e = e.xreplace(self.law(law))
        return self.next_value(expr, law) - e

    def change_along(self, expr, law: Mapping | None = None) -> sp.Expr:
        """The time derivative (continuous) or the one-step difference (discrete) of
        ``expr``: what a Lyapunov function must make negative."""
        return self.difference(expr, law) if self.is_discrete else \
            self.time_derivative(expr, law)

    def time_derivative(self, expr, law: Mapping | None = None) -> sp.Expr:
        """d/dt of ``expr`` along the dynamics: grad(expr) . f (not simplified).

        With ``law`` the inputs are replaced by it (closed loop); without, the result
        may contain inputs. ``expr`` may contain inputs only when no law is given
        (inputs are then treated as constants, as in a Lie derivative). Refused for a
        discrete model (:meth:`difference` is its counterpart).
        """
        self.require_continuous("time_derivative()")
        e = self.expr(expr, "expression to differentiate")
        field_ = self.f if law is None else self.closed_loop(law)
        if law is not None:
            e = e.xreplace(self.law(law))
        return sp.Add(*[sp.diff(e, s) * fi for s, fi in zip(self.states, field_)])

    # ------------------------------------------------------------------ output
    def to_json(self) -> dict:
        """Names and dynamics as text; ``units`` only when the system declares some."""
        out = {
            "name": self.name,
            "states": list(self.state_names),
            "inputs": list(self.input_names),
            "parameters": list(self.parameter_names),
            "dynamics": {s.name: str(e) for s, e in zip(self.states, self.f)},
            "kind": self.kind,
            "dt": self.dt,
        }
        if self.units:
            out["units"] = dict(self.units)
        return out

    def latex(self) -> str:
        left = (lambda s: rf"{sp.latex(s)}[k+1]") if self.is_discrete else \
            (lambda s: rf"\dot{{{sp.latex(s)}}}")
        rows = r" \\ ".join(rf"{left(s)} &= {sp.latex(e)}" for s, e in zip(self.states, self.f))
        return rf"\begin{{aligned}} {rows} \end{{aligned}}"

    def _repr_latex_(self) -> str:
        return f"$${self.latex()}$$"

    def __repr__(self) -> str:
        group = lambda names: "(" + short(", ".join(names)) + ")"
        kind = f", discrete dt={self.dt:g}" if self.is_discrete else ""
        return (f"System({short(self.name, 40)!r}, states={group(self.state_names)}, inputs="
                f"{group(self.input_names)}, parameters={group(self.parameter_names)}{kind})")

    def __str__(self) -> str:
        lines = [f"{self.name}: states {list(self.state_names)}, inputs "
                 f"{list(self.input_names)}, parameters {list(self.parameter_names)}"]
        if self.is_discrete:
            lines[0] += f", discrete-time, dt = {self.dt:g} s"
            lines += [f"  {s.name}[k+1] = {e}" for s, e in zip(self.states, self.f)]
        else:
            lines += [f"  d{s.name}/dt = {e}" for s, e in zip(self.states, self.f)]
        return "\n".join(lines)


#: The smallest positive normal double: a declared positive or nonnegative value below it
#: (a subnormal such as 1e-320) is refused -- its reciprocal overflows.
SMALLEST_NORMAL = 2.2250738585072014e-308


def check_parameter_sign(system: System, name: str, value, where: str) -> None:
    """Raise ModelError when ``value`` breaks the sign ``name`` is declared with
    (``positive``: > 0, ``nonnegative``: >= 0) in ``system``; ``where`` names the value."""
    sym = next((p for p in system.parameters if p.name == name), None)
    if sym is None or not (sym.is_positive or sym.is_nonnegative):
        return
    if (sym.is_positive and not value > 0) or (sym.is_nonnegative and value < 0):
        sign = "positive" if sym.is_positive else "nonnegative"
        raise ModelError(f"{where} = {value} contradicts the declaration {sign} = "
                         f"[{name!r}, ...] of {system.name!r}. Fix: give a {sign} value "
                         "or correct the declaration.")
    if value != 0 and abs(float(value)) < SMALLEST_NORMAL:
        raise ModelError(f"{where} = {float(value):.3g} is a subnormal number (below "
                         f"{SMALLEST_NORMAL:.3g}, "
                         f"where doubles lose their precision and 1/{name} overflows) for the "
                         f"{'positive' if sym.is_positive else 'nonnegative'} {name!r} of "
                         f"{system.name!r}. Fix: give its value in units where it is a normal "
                         "number, e.g. 1e-3.")


def plain_number(value):
    """``value`` as a float when it is a real sympy number (a model file's exact values,
    ``ModelFile.params``), else unchanged (the caller checks it as it checks any input)."""
    return float(value) if isinstance(value, sp.Number) and value.is_real else value
