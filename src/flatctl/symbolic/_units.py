"""Units of a system's names: ``{name: unit text}`` for states, inputs and parameters.

A unit is a short label for plots and reports (``"m"``, ``"1/m"``, ``"rad/s"``,
``"N*m"``, ``"m/s²"``); flatctl never computes with it. Declared in Python by
``System.create(..., units={...})`` or in a model file by a ``[units]`` table. Only
the system's own state, input and parameter names may carry a unit (time is always in
seconds), and a unit is at most :data:`MAX_UNIT_LENGTH` characters of printable text
without ``$`` (matplotlib would read it as mathematics), ``\\`` or square brackets (the
plots write ``name [unit]``).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Iterable, Iterator, Mapping

from ..errors import ModelError
from ._display import short

__all__ = ["MAX_UNIT_LENGTH", "ReadOnlyMap", "Units", "check_units", "unit_problem",
           "with_file_units"]

#: Longest unit text accepted (``"kg*m^2/s^2"`` is 10).
MAX_UNIT_LENGTH = 32
_REFUSED = "$\\[]"


class ReadOnlyMap(Mapping):
    """A read-only mapping that hashes, compares and pickles like a tuple of pairs (a
    ``MappingProxyType`` does not pickle, and frozen results travel to sweep workers).

    Examples
    --------
    >>> import pickle
    >>> m = ReadOnlyMap({"k": 2.0})
    >>> m["k"], pickle.loads(pickle.dumps(m)) == m, hash(m) == hash(ReadOnlyMap(k=2.0))
    (2.0, True, True)
    """

    __slots__ = ("_items",)
    _items: dict

    def __init__(self, items=(), **more):
        self._items = dict(items, **more)

    def __getitem__(self, key):
        return self._items[key]

    def __iter__(self) -> Iterator:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __hash__(self) -> int:
        return hash(tuple(self._items.items()))

    def __reduce__(self):
        return (type(self), (tuple(self._items.items()),))

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self._items!r})"


class Units(ReadOnlyMap):
    """A read-only ``{name: unit}`` mapping (see :class:`ReadOnlyMap`).

    Examples
    --------
    >>> u = Units({"x": "m"})
    >>> u["x"], dict(u), u == {"x": "m"}
    ('m', {'x': 'm'}, True)
    """

    __slots__ = ()
    _items: dict[str, str]

    def __init__(self, items: Mapping[str, str] | Iterable[tuple[str, str]] = ()):
        super().__init__(items)


def unit_problem(unit: object) -> str | None:
    """Why ``unit`` is not a usable unit text, or None when it is.

    Examples
    --------
    >>> unit_problem("1/m") is None, unit_problem("$x$")
    (True, "contains '$'")
    """
    if not isinstance(unit, str):
        return f"is of type {type(unit).__name__}, not text"
    if not unit.strip():
        return "is empty"
    if len(unit) > MAX_UNIT_LENGTH:
        return f"is {len(unit)} characters long (at most {MAX_UNIT_LENGTH})"
    bad = next((c for c in unit if c in _REFUSED or not c.isprintable()), None)
    if bad is not None:
        return f"contains {bad!r}"
    return None


def check_units(units: object, names: Iterable[str], where: str) -> Units:
    """``units`` checked against the declared ``names``, as a read-only :class:`Units`.

    Keys may be names (str) or sympy Symbols; the result is keyed by name, in the order
    given, each unit stripped of surrounding blanks.

    Raises
    ------
    ModelError
        Not a mapping, a key that is not one of ``names`` (named, with the declared
        names), or a unit that :func:`unit_problem` refuses (named, with the reason).

    Examples
    --------
    >>> dict(check_units({"x": "m"}, ["x", "u"], "'demo'"))
    {'x': 'm'}
    >>> check_units({"t": "s"}, ["x", "u"], "'demo'")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    flatctl.errors.ModelError: units of 'demo': the key 't' is not a state, input or ...
    """
    if units is None:
        return Units()
    if not isinstance(units, Mapping):
        raise ModelError(f"units of {where} must be a mapping name -> unit text such as "
                         f"{{'x': 'm'}}; got {type(units).__name__} {short(repr(units))}. Fix: "
                         "pass a dict.")
    declared = set(names)
    out: dict[str, str] = {}
    for key, unit in units.items():
        name = key if isinstance(key, str) else getattr(key, "name", None)
        if not isinstance(name, str) or name not in declared:
            raise ModelError(f"units of {where}: the key {short(repr(name or key))} is not a "
                             f"state, input or parameter; declared: {sorted(declared)}. Fix: "
                             "give units of declared names only (time is always in s).")
        problem = unit_problem(unit)
        if problem is not None:
            raise ModelError(f"units of {where}: the unit of {name!r}, {short(repr(unit))}, "
                             f"{problem}. Fix: write a short plain label such as \"m/s\" or "
                             "\"1/m\".")
        if name in out:
            raise ModelError(f"units of {where} give {name!r} twice. Fix: give it once.")
        out[name] = unit.strip()
    return Units(out)


def with_file_units(system, table: object, source: str):
    """``system`` with the units of a model file's ``[units]`` table (None: unchanged).

    Raises
    ------
    ModelError
        ``[units]`` is not a table, a key is not a state, input or parameter of the
        system, or a value is not a usable unit text; the message names the key
        (``"car.toml: [units].kapa"``).
    """
    if table is None:
        return system
    where = f"{source}: [units]"
    if not isinstance(table, dict):
        raise ModelError(f"{where} must be a table of name = \"unit\" lines such as "
                         f"[units] x = \"m\"; got {type(table).__name__} {short(repr(table))}."
                         " Fix: write it as a [units] section.")
    declared = (*system.state_names, *system.input_names, *system.parameter_names)
    for key, unit in table.items():
        if key not in declared:
            near = difflib.get_close_matches(key, declared, n=1)
            hint = f" (did you mean {near[0]!r}?)" if near else ""
            raise ModelError(f"{where}.{key}: {key!r} is not a state, input or parameter of "
                             f"{system.name!r}{hint}; declared: {list(declared)}. Fix: give "
                             "units of declared names only (time is always in s).")
        problem = unit_problem(unit)
        if problem is not None:
            raise ModelError(f"{where}.{key}: the unit {short(repr(unit))} {problem}. Fix: "
                             "write a short quoted label such as \"m/s\" or \"1/m\".")
    return dataclasses.replace(system, units={**system.units, **table})
