"""The symbolic sections of a model file: the declarations, ``[dynamics]``,
``[lyapunov]`` (the candidate V and its law) and ``[flatness]`` (the flat outputs).

Owns the reading of the top-level name lists (``states``, ``inputs``, ``parameters``,
``positive``, ``nonnegative``: ASCII identifiers of at most ``MAX_NAME_LENGTH``
characters, each listed once, no keyword, function or reserved name; signs only for
states and parameters), of the dynamics dx/dt = f(x, u, p) in the form of the unicycle
(3.7) and the extended unicycle (3.6) into a :class:`~flatctl.symbolic.System`, of a
Lyapunov candidate V with the feedback law to verify along the closed loop (Example
3.2.1, (3.10)-(3.11)), and of the flat outputs z of Section 3.1.1 ((3.3)-(3.5)); V, the
law and the outputs use states and parameters only. Also the check of a table's keys
(unknown keys named with the nearest allowed one) that every section shares. Every
membership test is against a set or a dict: loading stays linear in the number of names.
"""

from __future__ import annotations

import difflib
import keyword
from collections import Counter
from collections.abc import Mapping

import sympy as sp

from ..errors import ModelError
from ._expression import _parse
from ._expression_tokens import _IDENT, _RESERVED, FUNCTIONS, _show
from ._identifiers import MAX_NAME_LENGTH
from ._system import KINDS, System

_TOP_KEYS = ("name", "states", "inputs", "parameters", "positive", "nonnegative",
             "dynamics", "lyapunov", "flatness", "assumptions", "domain", "units", "plan",
             "kind", "dt")
_SECTIONS = {"lyapunov": ("V", "law", "equilibrium", "region"), "flatness": ("outputs",)}


def _check_keys(table: Mapping, allowed: tuple[str, ...], where: str) -> None:
    known = set(allowed)
    unknown = [k for k in table if k not in known]
    if unknown:
        near = difflib.get_close_matches(unknown[0], allowed, n=1)
        hint = f" (did you mean {near[0]!r}?)" if near else ""
        raise ModelError(f"{where}: unknown key(s) {unknown}{hint}; allowed: {list(allowed)}. "
                         "Fix: correct or remove them.")


def _table(value: object, where: str) -> dict:
    if not isinstance(value, dict):
        raise ModelError(f"{where} must be a TOML table; got {type(value).__name__} "
                         f"{_show(value)}. Fix: write it as a [section] of key = \"...\" lines.")
    return value


def _names(data: Mapping, key: str, source: str) -> list[str]:
    value = data.get(key, [])
    where = f"{source}: key {key!r}"
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise ModelError(f"{where} must be a list of names such as [\"x\", \"y\"]; got "
                         f"{type(value).__name__} {_show(value)}.")
    for name in value:
        if not name.isascii():
            bad = next(c for c in name if not c.isascii())
            raise ModelError(f"{where}: the name {_show(name)} contains the non-ASCII "
                             f"character U+{ord(bad):04X}. Fix: retype it in ASCII.")
        if not _IDENT.fullmatch(name) or keyword.iskeyword(name) or name in FUNCTIONS \
                or name in _RESERVED:
            raise ModelError(f"{where}: {_show(name)} is not usable as a name (a letter or "
                             "'_' followed by letters, digits, '_'; not a keyword, function or "
                             f"one of {sorted(_RESERVED)}). Fix: rename it.")
        if len(name) > MAX_NAME_LENGTH:
            raise ModelError(f"{where}: the name {_show(name)} is {len(name)} characters "
                             f"long; at most {MAX_NAME_LENGTH} are allowed. Fix: shorten it.")
    if len(set(value)) != len(value):
        twice = sorted(n for n, count in Counter(value).items() if count > 1)
        raise ModelError(f"{where} lists {twice} more than once. Fix: list each name once.")
    return value


def _declarations(data: Mapping, source: str) -> dict[str, list[str]]:
    lists = {k: _names(data, k, source) for k in _TOP_KEYS[1:6]}
    if not lists["states"]:
        raise ModelError(f"{source}: key 'states' is empty. Fix: declare at least one state.")
    assumable = set(lists["states"]) | set(lists["parameters"])
    for key in ("positive", "nonnegative"):
        wrong = [n for n in lists[key] if n not in assumable]
        if wrong:
            raise ModelError(f"{source}: key {key!r} names {wrong}, which are not states or "
                             f"parameters; assumptions apply to {sorted(assumable)}. Fix: "
                             "declare them or correct the names.")
    both = sorted(set(lists["positive"]) & set(lists["nonnegative"]))
    if both:
        raise ModelError(f"{source}: {both} are listed as both 'positive' and 'nonnegative'. "
                         "Fix: keep one (positive implies nonnegative).")
    return lists


def _dynamics(data: Mapping, lists: Mapping[str, list[str]], source: str) -> System:
    table = _table(data["dynamics"], f"{source}: [dynamics]")
    states = lists["states"]
    declared = set(states)
    extra = [k for k in table if k not in declared]
    missing = [s for s in states if s not in table]
    if extra or missing:
        wrong = (f"{extra} are not states; " if extra else "") + (
            f"missing {missing}; " if missing else "")
        raise ModelError(f"{source}: [dynamics] must give each state once; {wrong}states: "
                         f"{states}. Fix: one line per state, e.g. {states[0]} = \"...\".")
    assume = {n: {"positive": True} for n in lists["positive"]}
    assume.update({n: {"nonnegative": True} for n in lists["nonnegative"]})
    names = [*states, *lists["inputs"], *lists["parameters"]]
    symbols = {n: sp.Symbol(n, real=True, **assume.get(n, {})) for n in names}
    rows = [_parse(table[s], symbols, f"{source}: [dynamics].{s}",
                   parameters=lists["parameters"]) for s in states]
    kind, dt = _kind(data, source)
    try:
        return System.create(data["name"], [symbols[n] for n in states],
                             [symbols[n] for n in lists["inputs"]], rows,
                             [symbols[n] for n in lists["parameters"]], lists["positive"],
                             lists["nonnegative"], kind=kind, dt=dt)
    except ModelError as exc:
        raise ModelError(f"{source}: {exc}") from exc


def _kind(data: Mapping, source: str) -> tuple[str, float | None]:
    """``kind = "discrete"`` (each [dynamics] entry is x[k+1]) and its ``dt``."""
    kind = data.get("kind", "continuous")
    if kind not in KINDS:
        raise ModelError(f"{source}: kind must be one of {list(KINDS)}; got {_show(kind)}. "
                         "Fix: kind = \"discrete\" when each [dynamics] entry gives x[k+1], "
                         "else leave it out.")
    dt = data.get("dt")
    if dt is not None and kind != "discrete":
        raise ModelError(f"{source}: dt is the sample time of a discrete model; this one is "
                         "continuous. Fix: add kind = \"discrete\", or drop dt.")
    if dt is not None and (isinstance(dt, bool) or not isinstance(dt, (int, float)) or
                           not 0 < dt < float("inf")):
        raise ModelError(f"{source}: dt must be a number of seconds > 0; got {_show(dt)}. "
                         "Fix: e.g. dt = 0.1.")
    return kind, (None if dt is None else float(dt))


def _allowed(system: System, what: str) -> tuple[dict, dict]:
    symbols = {s.name: s for s in (*system.states, *system.parameters)}
    refused = {u.name: f"{u.name!r} is an input; {what} may use states and parameters only"
               for u in system.inputs}
    return symbols, refused


def _lyapunov(system: System, section: object, source: str):
    if section is None:
        return None, None
    table = _table(section, f"{source}: [lyapunov]")
    _check_keys(table, _SECTIONS["lyapunov"], f"{source}: [lyapunov]")
    if "V" not in table:
        raise ModelError(f"{source}: [lyapunov] needs the key 'V' (the candidate). Fix: add "
                         "V = \"...\" or remove the section.")
    symbols, refused = _allowed(system, "V")
    V = _parse(table["V"], symbols, f"{source}: [lyapunov].V", refused, system.parameter_names)
    if "law" not in table and system.inputs:
        raise ModelError(f"{source}: [lyapunov] needs a [lyapunov.law] table with one "
                         f"expression per input {list(system.input_names)}. Fix: add it.")
    law_table = _table(table.get("law", {}), f"{source}: [lyapunov.law]")
    _check_keys(law_table, system.input_names, f"{source}: [lyapunov.law]")
    missing = [u for u in system.input_names if u not in law_table]
    if missing:
        raise ModelError(f"{source}: [lyapunov.law] misses the inputs {missing}. Fix: give "
                         "one expression per input.")
    symbols, refused = _allowed(system, "a law")
    law = {u: _parse(e, symbols, f"{source}: [lyapunov.law].{u}", refused,
                     system.parameter_names) for u, e in law_table.items()}
    try:
        return V, system.law(law)
    except ModelError as exc:
        raise ModelError(f"{source}: [lyapunov.law]: {exc}") from exc


def _flatness(system: System, section: object, source: str):
    if section is None:
        return None
    where = f"{source}: [flatness]"
    table = _table(section, where)
    _check_keys(table, _SECTIONS["flatness"], where)
    outputs = table.get("outputs")
    if not isinstance(outputs, list) or not outputs:
        raise ModelError(f"{where}.outputs must be a non-empty list of expressions such as "
                         f"[\"x\", \"y\"]; got {_show(outputs)}.")
    symbols, refused = _allowed(system, "a flat output")
    parsed = tuple(_parse(e, symbols, f"{where}.outputs[{i}]", refused, system.parameter_names)
                   for i, e in enumerate(outputs))
    return parsed
