"""The declarations a :class:`~flatctl.symbolic.System` is built from, checked: names and
their roles (state, input, parameter), sign assumptions, the symbols made for them, and the
expressions handed in (sympy objects or numbers, never text)."""

from __future__ import annotations

import functools
import math
from collections.abc import Iterable

import sympy as sp

from ..errors import ModelError
from ._display import short
from ._identifiers import symbol_name_problem, system_name_problem

__all__ = ["as_expr", "check_name", "check_system_name", "closure", "key_name", "make_symbol",
           "names_of", "signs"]


def key_name(key: object) -> str:
    """The name a mapping key stands for: a str itself, a Symbol its ``name``."""
    if isinstance(key, str):
        return key
    name = getattr(key, "name", None)
    return name if isinstance(name, str) else repr(key)


def check_name(name: object, role: str, system: str) -> str:
    if not isinstance(name, str):
        raise ModelError(
            f"{role} names of {system!r} must be strings; got {short(repr(name))} of type "
            f"{type(name).__name__}. Fix: give the name as text, e.g. 'x'."
        )
    problem = symbol_name_problem(name)
    if problem is not None:
        raise ModelError(
            f"A {role.lower()} name of {system!r} is not usable: {problem}. Fix: rename it, "
            f"e.g. {role.lower()}_1."
        )
    return name


def check_system_name(name: object) -> str:
    """``name`` if it is a usable system name, else a ModelError saying why."""
    problem = system_name_problem(name)
    if problem is not None:
        raise ModelError(f"The system name {problem}. Fix: name it with ASCII letters, "
                         "digits, '_', '-' and '.', starting with a letter, e.g. 'my-robot'.")
    return name  # type: ignore[return-value]  # checked: a str


def names_of(items: object, role: str, system: str) -> list:
    """A sequence of names or symbols as a list; one string is refused (``"xy"`` would
    otherwise read as the names 'x' and 'y')."""
    if isinstance(items, (str, bytes)) or not isinstance(items, Iterable):
        raise ModelError(f"The {role} of {system!r} must be a list of names such as "
                         f"['x', 'y']; got {type(items).__name__} {short(repr(items))}. Fix: "
                         "put the names in a list.")
    return list(items)


def signs(system: str, declared: list, positive: object, nonnegative: object
           ) -> tuple[set, set]:
    """The names declared positive and nonnegative, each a state or parameter."""
    groups = tuple(set(names_of(items, f"{label} names", system)) for items, label in
                   ((positive, "positive"), (nonnegative, "nonnegative")))
    names = [key_name(n) for n in declared]
    known = set(names)
    for group, label in zip(groups, ("positive", "nonnegative")):
        unknown = sorted(str(g) for g in group if g not in known)
        if unknown:
            raise ModelError(f"{label} names {unknown} of {system!r}, which are not "
                             f"declared states or parameters (inputs carry no sign "
                             f"assumption); states and parameters: {short(names, 200)}.")
    return groups[0], groups[1]


def make_symbol(item: str | sp.Symbol, role: str, system: str, **assumptions) -> sp.Symbol:
    if isinstance(item, sp.Symbol):  # its name is checked with the others in __post_init__
        if item.is_real is False:
            raise ModelError(f"{role} {item.name!r} of {system!r} is declared non-real; flatctl "
                             "works with real symbols. Fix: declare it real=True.")
        if item.is_real and not assumptions:
            return item
        merged = {**{k: v for k, v in item.assumptions0.items() if k in ("positive",
                                                                          "nonnegative")},
                  **assumptions}
        if item.assumptions0 == closure(tuple(sorted(merged.items()))):
            return item  # the symbol it would be rebuilt as (saves building it again)
        return sp.Symbol(item.name, real=True, **merged)
    return sp.Symbol(check_name(item, role, system), real=True, **assumptions)


@functools.lru_cache(maxsize=32)
def closure(assumptions: tuple[tuple[str, bool], ...]) -> dict:
    """Every assumption a real symbol with ``assumptions`` carries (sympy's closure)."""
    return sp.Dummy(real=True, **dict(assumptions)).assumptions0


_NON_FINITE = frozenset({sp.nan, sp.zoo, sp.oo, sp.S.NegativeInfinity})


def as_expr(value: object, where: str) -> sp.Expr:
    """Accept sympy expressions and Python numbers; never parse text."""
    if isinstance(value, sp.Basic):
        if not _NON_FINITE.isdisjoint((value,) if value.is_Atom else value.atoms()):
            raise ModelError(f"{where}: got {short(value)}, which contains an infinite or "
                             "undefined value (oo, zoo or nan). Fix: give a finite expression.")
        return value
    if isinstance(value, bool):
        raise ModelError(f"{where}: expected a sympy expression or a number, got the bool "
                         f"{value!r}. Fix: give an expression.")
    if isinstance(value, int):
        return sp.Integer(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ModelError(f"{where}: got the non-finite number {value!r}. Fix: give a "
                             "finite number or an expression.")
        return sp.Float(value)
    if isinstance(value, str):
        raise ModelError(f"{where}: got the string {value!r}; flatctl never evaluates text "
                         "passed as an expression. Fix: build it with sympy from the system's "
                         "symbols (sys['x']), or load a model file with flatctl.load_model.")
    raise ModelError(f"{where}: expected a sympy expression or a number, got "
                     f"{type(value).__name__} {value!r}.")
