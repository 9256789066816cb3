"""The feedback-law object every later stage consumes: :class:`FeedbackLaw`.

Defined in the symbolic stage because model files build one (their ``[lyapunov.law]``)
and it is plain sympy data; :mod:`flatctl.laws` re-exports it with the chapter's laws.

A law u = pi(x, r; p) is one sympy expression per control output, in named groups of
symbols (state, reference, parameters; memory and a sample time for dynamic feedback),
with the human-readable notes of its guards and optional *diagnostics*: named scalar
expressions (a Lyapunov function, error measures) that simulation evaluates along a
run without knowing which law it runs.

Everything a law carries is checked when it is built, before later stages turn it into
files, CasADi functions and C: its name follows the law-name rule of
:mod:`flatctl.symbolic._identifiers` (``"pose"``, ``"flat_tracker"``; at most 64 ASCII
characters), its symbols, outputs and diagnostics have identifier names, its expressions
are sympy objects or finite numbers (text is refused, never parsed), and its sampling
spans are finite positive numbers.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from fractions import Fraction

import sympy as sp

from ..errors import ModelError
from ._display import short
from ._identifiers import law_name_for, law_name_problem, symbol_name_problem

__all__ = ["DIAGNOSTIC_NAMES", "FeedbackLaw"]

#: Diagnostic names with a meaning to simulation and plots (others are carried along):
#:
#: - ``"V"``: a Lyapunov function; ``SimulationResult.V`` and ``plot_lyapunov`` use it;
#: - ``"position_error"``, ``"heading_error"``: final errors and the convergence test of
#:   ``monte_carlo`` (``heading_error`` in rad, in [0, pi]);
#: - ``"error_<output>"``: one component of the tracking error (the flat output minus
#:   its reference); together they give ``tracking_error`` and ``rms_error``.
DIAGNOSTIC_NAMES = ("V", "position_error", "heading_error", "error_<output>")


@dataclass(frozen=True)
class FeedbackLaw:
    """A compilable feedback law u = pi(x, r; p).

    Attributes
    ----------
    name : str
        Identifier-like name (``'pose'``, ``'flat_tracker'``).
    states : tuple of sympy.Symbol
        The measured state x, in order.
    reference : tuple of sympy.Symbol
        The goal or reference r, in order (may be empty: a regulator).
    parameters : tuple of sympy.Symbol
        Gains and limits, baked in as constants when compiled.
    outputs : tuple of str
        Names of the control outputs, in order.
    exprs : tuple of sympy.Expr
        One expression per output, in the symbols above only.
    guards : tuple of str
        Human-readable notes on every guard the expressions contain (wraps, floors,
        saturation, switching rules).
    memory : tuple of sympy.Symbol
        Controller states carried between calls (dynamic feedback, e.g. the speed v of
        the kinematic tracker); empty for static laws.
    memory_next : tuple of sympy.Expr
        The value of each memory symbol after this call (may use ``step``).
    step : sympy.Symbol or None
        The sample time symbol ``dt`` a stateful law needs at run time.
    diagnostics : tuple of (str, sympy.Expr)
        Named scalar expressions in states, reference and parameters that simulation
        evaluates at every sample (see :data:`DIAGNOSTIC_NAMES`).
    sampling : tuple of (str, float)
        Half-width of the random test inputs by symbol name (states, reference, memory;
        default 3), for the checks of generated C.
    edge_inputs : callable, optional
        ``edge_inputs(law, params) -> (X, R, M)``: finite rows where the law is delicate
        (wraps, singular sets), run by the checks of generated C. Not part of equality.
    flat_outputs : tuple of sympy.Expr
        For a tracker of flat outputs: the outputs z = h(x) its reference rows are made of
        (a Trajectory's ``flat(t, flatness=...)`` gives those rows); empty otherwise.

    Examples
    --------
    >>> import sympy as sp
    >>> x, k = sp.symbols("x k", real=True)
    >>> law = FeedbackLaw("p", (x,), (), (k,), ("u",), (-k * x,), diagnostics=(("V", x**2),))
    >>> law.diagnostic("V")
    x**2
    """

    name: str
    states: tuple[sp.Symbol, ...]
    reference: tuple[sp.Symbol, ...]
    parameters: tuple[sp.Symbol, ...]
    outputs: tuple[str, ...]
    exprs: tuple[sp.Expr, ...]
    guards: tuple[str, ...] = ()
    memory: tuple[sp.Symbol, ...] = ()
    memory_next: tuple[sp.Expr, ...] = ()
    step: sp.Symbol | None = None
    diagnostics: tuple[tuple[str, sp.Expr], ...] = ()
    sampling: tuple[tuple[str, float], ...] = ()
    #: known values of (some of) the parameters, e.g. a model file's ``[parameters]``:
    #: what :func:`flatctl.compile.compile_law` uses where a call passes none
    values: tuple[tuple[str, float], ...] = field(default=(), compare=False)
    edge_inputs: Callable | None = field(default=None, compare=False, repr=False)
    flat_outputs: tuple[sp.Expr, ...] = ()

    def __post_init__(self):
        problem = law_name_problem(self.name)
        if problem is not None:
            raise ModelError(f"The FeedbackLaw name {problem}. Fix: name the law with ASCII "
                             "letters and digits joined by single '_', e.g. 'pose_clip'.")
        self._check_parts()
        if len(self.outputs) != len(self.exprs):
            raise ModelError(f"FeedbackLaw {self.name!r}: {len(self.outputs)} output names but "
                             f"{len(self.exprs)} expressions.")
        if len(self.memory) != len(self.memory_next):
            raise ModelError(f"FeedbackLaw {self.name!r}: {len(self.memory)} memory symbols but "
                             f"{len(self.memory_next)} update expressions.")
        known = set(self.states) | set(self.reference) | set(self.parameters) | set(self.memory)
        if self.step is not None:
            known.add(self.step)
        named = list(zip(self.outputs, self.exprs)) + [
            (f"next {m}", e) for m, e in zip(self.memory, self.memory_next)]
        for name, e in named:
            extra = sorted(str(s) for s in e.free_symbols - known)
            if extra:
                raise ModelError(f"FeedbackLaw {self.name!r}: output {name!r} uses {extra}, "
                                 "which are neither states, reference nor parameters.")
        self._check_diagnostics(set(self.states) | set(self.reference) | set(self.parameters))

    def _check_parts(self) -> None:
        """Groups as tuples of named Symbols (names distinct), outputs as identifiers,
        expressions as sympy objects, guards as text, sampling spans as finite numbers > 0."""
        where = f"FeedbackLaw {self.name!r}"
        seen: dict[str, str] = {}
        for group in ("states", "reference", "parameters", "memory"):
            symbols = _as_tuple(getattr(self, group), f"{where}: {group}")
            for s in symbols:
                _check_symbol(s, f"{where}: {group}", seen, group)
            object.__setattr__(self, group, symbols)
        if self.step is not None:
            _check_symbol(self.step, f"{where}: step", seen, "step")
        outputs = _as_tuple(self.outputs, f"{where}: outputs")
        for o in outputs:
            _check_label(o, f"{where}: output", outputs)
        object.__setattr__(self, "outputs", outputs)
        for group in ("exprs", "memory_next"):
            exprs = _as_tuple(getattr(self, group), f"{where}: {group}")
            object.__setattr__(self, group, tuple(
                _law_expr(e, f"{where}: {group}[{i}]") for i, e in enumerate(exprs)))
        guards = _as_tuple(self.guards, f"{where}: guards")
        if not all(isinstance(g, str) for g in guards):
            raise ModelError(f"{where}: guards are notes (str); got {short(repr(guards))}. "
                             "Fix: give a tuple of strings.")
        object.__setattr__(self, "guards", guards)
        object.__setattr__(self, "sampling", _checked_sampling(self.sampling, where))
        if self.edge_inputs is not None and not callable(self.edge_inputs):
            raise ModelError(f"{where}: edge_inputs must be callable or None; got "
                             f"{type(self.edge_inputs).__name__}.")

    def _check_diagnostics(self, known: set) -> None:
        seen = set()
        where = f"FeedbackLaw {self.name!r}"
        items = _as_tuple(self.diagnostics, f"{where}: diagnostics")
        checked = []
        for item in items:
            if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)):
                raise ModelError(f"{where}: diagnostics are (name, expression) pairs; got "
                                 f"{short(repr(item))}.")
            name, expr = item
            _check_label(name, f"{where}: diagnostic", ())
            if name in seen:
                raise ModelError(f"FeedbackLaw {self.name!r}: diagnostic {name!r} is given "
                                 "twice. Fix: one expression per name.")
            seen.add(name)
            expr = _law_expr(expr, f"{where}: diagnostic {name!r}")
            checked.append((name, expr))
            extra = sorted(str(s) for s in expr.free_symbols - known)
            if extra:
                raise ModelError(f"FeedbackLaw {self.name!r}: diagnostic {name!r} uses {extra}; "
                                 "a diagnostic may use states, reference and parameters only.")
        object.__setattr__(self, "diagnostics", tuple(checked))

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def reference_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.reference)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.parameters)

    @property
    def memory_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.memory)

    @property
    def stateful(self) -> bool:
        """True for dynamic feedback (the law carries memory between calls)."""
        return bool(self.memory)

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.diagnostics)

    def span(self, name: str, default: float = 3.0) -> float:
        """Half-width of random test inputs for the symbol ``name`` (see ``sampling``)."""
        return dict(self.sampling).get(name, default)

    def diagnostic(self, name: str) -> sp.Expr | None:
        """The diagnostic expression of that name, or None."""
        return dict(self.diagnostics).get(name)

    @classmethod
    def from_mapping(cls, system, law: Mapping, *, name: str | None = None,
                     diagnostics: Mapping[str, sp.Expr] | None = None) -> FeedbackLaw:
        """A regulator u = pi(x; p) of ``system`` from ``{input: expression}`` (a model
        file's ``[lyapunov.law]``): the system's states and parameters, no reference.

        Examples
        --------
        >>> import sympy as sp
        >>> from flatctl.symbolic import System
        >>> x, u, k = sp.symbols("x u k", real=True)
        >>> sys = System.create("integrator", ["x"], ["u"], [u], ["k"], positive=["k"])
        >>> FeedbackLaw.from_mapping(sys, {"u": -k * x}).exprs
        (-k*x,)
        """
        checked = system.law(law)
        label = name or law_name_for(system.name)
        exprs = tuple(checked[u] for u in system.inputs)
        diags = tuple((diagnostics or {}).items())
        # the parameters the law (or its diagnostics) uses: it does not demand the others
        used = set().union(*(e.free_symbols for e in (*exprs, *(d for _, d in diags))))
        params = tuple(p for p in system.parameters if p in used)
        values = tuple((p.name, system.values[p.name]) for p in params
                       if p.name in system.values)
        return cls(label, system.states, (), params, system.input_names, exprs,
                   (f"the law of {system.name!r} as given (no guards added)",),
                   diagnostics=diags, values=values)

    def as_mapping(self) -> dict[str, sp.Expr]:
        """``{output name: expression}`` (what verify_lyapunov and System.law take)."""
        return dict(zip(self.outputs, self.exprs))

    def with_diagnostics(self, extra: Mapping[str, sp.Expr]) -> FeedbackLaw:
        """The same law with diagnostics added (or replaced by name)."""
        merged = dict(self.diagnostics)
        merged.update(extra)
        return replace(self, diagnostics=tuple(merged.items()))

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "states": list(self.state_names),
            "reference": list(self.reference_names),
            "parameters": list(self.parameter_names),
            "law": {n: str(e) for n, e in zip(self.outputs, self.exprs)},
            "guards": list(self.guards),
            "memory": {str(m): str(e) for m, e in zip(self.memory, self.memory_next)},
            "diagnostics": {n: str(e) for n, e in self.diagnostics},
        }

    def latex(self) -> str:
        """The law as aligned LaTeX equations: one row per output (and memory update)."""
        rows = [rf"{sp.latex(sp.Symbol(o))} &= {sp.latex(e)}"
                for o, e in zip(self.outputs, self.exprs)]
        rows += [rf"{sp.latex(m)}^{{+}} &= {sp.latex(e)}"
                 for m, e in zip(self.memory, self.memory_next)]
        return r"\begin{aligned} " + r" \\ ".join(rows) + r" \end{aligned}"

    def _repr_latex_(self) -> str:
        return f"$${self.latex()}$$"

    def __repr__(self) -> str:
        group = lambda names: "(" + short(", ".join(names)) + ")"
        return (f"FeedbackLaw({short(self.name, 40)!r}, states={group(self.state_names)}, "
                f"reference={group(self.reference_names)}, outputs={group(self.outputs)}, "
                f"{len(self.parameters)} parameters"
                + (f", memory={group(self.memory_names)}" if self.memory else "") + ")")


def _as_tuple(value: object, where: str) -> tuple:
    if isinstance(value, (str, bytes, Mapping)) or not hasattr(value, "__iter__"):
        raise ModelError(f"{where} must be a tuple; got {type(value).__name__} "
                         f"{short(repr(value))}. Fix: give a tuple, e.g. (x, y).")
    return tuple(value)


def _check_symbol(s: object, where: str, seen: dict[str, str], group: str) -> None:
    """A sympy Symbol with an identifier name, not used by another group already."""
    if not isinstance(s, sp.Symbol):
        raise ModelError(f"{where}: expected sympy Symbols; got {type(s).__name__} "
                         f"{short(repr(s))}. Fix: use sympy.Symbol('name', real=True).")
    problem = symbol_name_problem(s.name)
    if problem is not None:
        raise ModelError(f"{where}: the symbol name {problem}. Fix: rename the symbol.")
    if s.name in seen:
        raise ModelError(f"{where}: the name {s.name!r} is used twice (in {seen[s.name]} and "
                         f"{group}). Fix: give every symbol of a law its own name.")
    seen[s.name] = group


def _check_label(name: object, where: str, siblings: tuple) -> None:
    """An output or diagnostic name: an identifier, given once among ``siblings``."""
    problem = symbol_name_problem(name)
    if problem is not None:
        raise ModelError(f"{where} name {problem}. Fix: use an identifier such as 'v'.")
    if siblings.count(name) > 1:
        raise ModelError(f"{where} {name!r} is given twice. Fix: name each output once.")


def _law_expr(value: object, where: str) -> sp.Basic:
    """A sympy object as it is; an int, Fraction or finite float as a sympy number; text
    and everything else refused (text is never evaluated)."""
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float, Fraction)):
        raise ModelError(f"{where}: expected a sympy expression or a number; got "
                         f"{type(value).__name__} {short(repr(value))}. Fix: build it with "
                         "sympy from the law's symbols (text is never parsed here).")
    if isinstance(value, float) and not math.isfinite(value):
        raise ModelError(f"{where}: got the non-finite number {value!r}. Fix: give a finite "
                         "number or an expression.")
    return sp.Rational(value.numerator, value.denominator) if isinstance(value, Fraction) \
        else sp.Integer(value) if isinstance(value, int) else sp.Float(value)


def _checked_sampling(sampling: object, where: str) -> tuple[tuple[str, float], ...]:
    """(name, half-width) pairs with finite half-widths > 0."""
    out = []
    for item in _as_tuple(sampling, f"{where}: sampling"):
        ok = isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)
        span = item[1] if ok else None
        if not ok or isinstance(span, bool) or not isinstance(span, (int, float)) or \
                not (math.isfinite(span) and span > 0):
            raise ModelError(f"{where}: sampling entries are (name, half-width) with a finite "
                             f"half-width > 0; got {short(repr(item))}. Fix: e.g. "
                             "(('x', 3.0),).")
        out.append((item[0], float(span)))
    return tuple(out)
