"""Feedback laws as symbolic expressions with their guards.

- Pose stabilization, Example 3.2.1: the candidate (3.10) and the law (3.11) on the polar
  system (3.9), and the complete pose feedback in Cartesian goal-frame coordinates
  (wraps, sinc guard, final-approach rule, saturation) that :mod:`flatctl.compiled` and
  :mod:`flatctl.codegen` compile.
- Flatness-based tracking, Example 3.1.1 and (3.2), (3.4): u = J^-1 (w - b).

Every law that leaves this module for compilation is a :class:`FeedbackLaw`: one sympy
expression per control output, in named groups of symbols (state, reference, parameters).
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from .errors import ModelError

__all__ = ["FeedbackLaw"]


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
        The goal or reference r, in order (may be empty).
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

    def __post_init__(self):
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
            extra = sorted(str(s) for s in sp.sympify(e).free_symbols - known)
            if extra:
                raise ModelError(f"FeedbackLaw {self.name!r}: output {name!r} uses {extra}, "
                                 "which are neither states, reference nor parameters.")

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def reference_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.reference)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.parameters)

    def to_json(self) -> dict:
        return {
            "name": self.name,
            "states": list(self.state_names),
            "reference": list(self.reference_names),
            "parameters": list(self.parameter_names),
            "law": {n: str(e) for n, e in zip(self.outputs, self.exprs)},
            "guards": list(self.guards),
            "memory": {str(m): str(e) for m, e in zip(self.memory, self.memory_next)},
        }
