"""The README section of one generated controller, rendered from its checked sidecar.

The section is built from the sidecar's structured data only, by one renderer for the
controller being written and for every other one already in the folder: names must be
C identifiers, numbers must be numbers, kinds and precisions known words, prototypes one
line of printable text inside a code block; every free text (a law's name, a guard) is
escaped for Markdown. Nothing of a sidecar is pasted verbatim -- a file planted in the
folder cannot put markup or links into a README that carries flatctl's marker.
"""

from __future__ import annotations

import math
import re

from .._c import PRECISIONS
from ..errors import CodegenError
from . import _templates as ct

__all__ = ["escape_markdown", "readme_from_sidecar"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]{0,62}$")
_PROTOTYPE = re.compile(r"^[A-Za-z_][A-Za-z0-9_ ,*(){}\[\];]{0,400}$")
_MD_SPECIAL = re.compile(r"([\\`*_{}\[\]()#+\-.!|<>~])")
#: The return codes of a solver step's C (codegen/_solver_c.py writes the same).
_SOLVER_CODE = ("ERR_SOLVER", 7, "the QP was not solved (not converged or not finite): u is "
                "the fallback within the bounds; the previous plan is kept, shifted")


def escape_markdown(text: object) -> str:
    """``text`` as literal Markdown on one line: a code span (literal by definition) when
    it holds no backtick, else every markup character escaped."""
    plain = "".join(c if c.isprintable() else " " for c in str(text)).strip()
    if plain and "`" not in plain:
        return f"`{plain}`"
    return _MD_SPECIAL.sub(r"\\\1", plain)


def _name(value: object, what: str) -> str:
    if not isinstance(value, str) or not _NAME.match(value):
        raise CodegenError(f"{what} is not a C identifier: {str(value)[:40]!r}")
    return value


def _number(value: object, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value):
        raise CodegenError(f"{what} is not a finite number: {str(value)[:40]!r}")
    return float(value)


def _names(values: object, what: str) -> list[str]:
    if not isinstance(values, (list, tuple)):
        raise CodegenError(f"{what} is not a list of names")
    return [_name(v, what) for v in values]


def _unit(n: str) -> str:
    return f"{n} [{ct.UNITS.get(n, 'model units')}]"


def _power(k) -> str:
    if k is None:
        return "below 1"
    return f"1e{int(_number(k, 'a numerical limit'))}"


def _limits_table(limits: object) -> list[str]:
    lines: list[str] = []
    if not isinstance(limits, dict):
        raise CodegenError("numerical_limits is not a table")
    for entry, rows in limits.items():
        lines += [f"`{_name(entry, 'an entry point')}`:", "",
                  "| input | how | accurate up to | finite up to |", "|---|---|---|---|"]
        for r in rows if isinstance(rows, list) else []:
            names = " and ".join(f"`{n}`" for n in _names(r.get("inputs"), "a limit's input"))
            how = ("both moved by M (coordinates relative to any origin)"
                   if r.get("how") == "translation" else "set to ±M")
            lines.append(f"| {names} | {how} | \\|M\\| ≤ {_power(r.get('accurate_up_to'))} "
                         f"| \\|M\\| ≤ {_power(r.get('finite_up_to'))} |")
        lines.append("")
    return lines


def _entry_lines(entry: dict, name: str) -> list[str]:
    law = entry.get("law")
    function = _name(entry.get("function"), "an entry point")
    if not function.startswith(name):
        raise CodegenError(f"the entry point {function!r} is not one of {name!r}")
    if not isinstance(law, dict):          # a solver step: its API is in the header
        return [f"`{function}` — a solver step (see `{name}.h` for its vectors).", ""]
    lines = [f"`{function}` — law {escape_markdown(law.get('name', ''))}:",
             f"- state x = ({', '.join(_unit(n) for n in _names(law.get('states'), 'a state'))})"]
    reference = _names(law.get("reference", []), "a reference name")
    lines.append(f"- reference = ({', '.join(_unit(n) for n in reference)})" if reference
                 else "- no reference (a regulator)")
    memory = law.get("memory") or {}
    if memory:
        carried = [_name(n, "a memory name") for n in memory]
        lines.append(f"- carried in `{name}_state`: {', '.join(_unit(n) for n in carried)}; "
                     "dt [s] > 0")
    outputs = _names(list(law.get("law", {})), "an output")
    lines.append(f"- command u = ({', '.join(_unit(n) for n in outputs)})")
    lines += [f"- guard: {escape_markdown(g)}" for g in law.get("guards", [])]
    return [*lines, ""]


def _prototypes(data: dict, name: str) -> list[str]:
    out = []
    for e in data.get("entry_points", []):
        for p in e.get("prototypes", []):
            if not isinstance(p, str) or not _PROTOTYPE.match(p) or name not in p:
                raise CodegenError(f"a prototype of {name!r} is not one line of C")
            out.append(p)
    return out


def readme_from_sidecar(data: dict) -> str:
    """The README.md section of the controller a checked sidecar describes.

    Raises
    ------
    CodegenError
        A field that is not of its kind (the kit then leaves the sidecar out).
    """
    name = _name(data.get("name"), "the name")
    prec = data.get("precision")
    if prec not in PRECISIONS:
        raise CodegenError(f"the precision {str(prec)[:20]!r} is not one of "
                           f"{sorted(PRECISIONS)}")
    controller = data.get("controller") or {}
    kind = _name(str(controller.get("kind", "")).replace("-", "_"), "the controller kind")
    up = name.upper()
    entries = data.get("entry_points", [])
    solver = any(not isinstance(e.get("law"), dict) for e in entries)
    lines = [f"## {name} ({kind.replace('_', '-')}, {prec})", "",
             f"Files: `{name}.c`, `{name}.h` (the API), `{name}_test.c` (self-test), "
             f"`{name}.json` (what flatctl generated). Build: `cc -std=c99 -O2 -c {name}.c` "
             "and link with `-lm`.", "", "```c", *_prototypes(data, name),
             f"int {name}_selftest(void);", "```", ""]
    for e in entries:
        lines += _entry_lines(e, name)
    params = controller.get("params") or {}
    if params:
        lines += ["Parameters and limits (baked in as constants):", ""]
        lines += [f"- `{_name(p, 'a parameter')}` = {_number(v, p)!r} "
                  f"{ct.UNITS.get(p, '(model units)')}" for p, v in params.items()]
        lines.append("")
    codes = [*ct.RETURN_CODES, *([_SOLVER_CODE] if solver else [])]
    lines += ["Return codes:", ""] + [f"- `{up}_{s}` = {v}: {d}" for s, v, d in codes]
    lines += ["", "Every entry point writes `u` once, after reading all inputs: the command, "
              "or u = 0 with a nonzero code. Finiteness is tested on the exponent bits, so "
              "the checks hold under `-ffast-math`. Reentrant: stack only, no globals, no "
              "heap.", ""]
    if prec == "float":
        lines += ["Precision: `float` throughout (literals, libm's `sinf`, `atan2f`, ...; no "
                  "double operation). Checked against the double law by `verify_c`: |error| "
                  "≤ 1e-4 of each output's range except where the law is ill-conditioned at "
                  "float resolution; such rows are counted, not hidden.", ""]
        for entry, est in (data.get("float_estimate") or {}).items():
            lines += [f"Float estimate for `{_name(entry, 'an entry point')}`: max error "
                      f"{_number(est.get('max_error_of_range'), 'an error'):.1e} of each "
                      f"output's range over {int(_number(est.get('rows'), 'a count'))} "
                      f"rows; {100 * _number(est.get('ill_conditioned'), 'a fraction'):.2f} % "
                      "ill-conditioned at float resolution.", ""]
    else:
        lines += ["Precision: IEEE-754 `double`; the file refuses to compile where double is "
                  "another format (a C99 static assertion; e.g. AVR: regenerate with "
                  "`precision=\"float\"`).", ""]
    pairs = data.get("shift_pairs") or []
    if pairs:
        shown = ", ".join(f"`{_name(s, 'an input')}` and `{_name(r, 'an input')}` enter "
                          f"only as `{s} - {r}`" for s, r in pairs)
        lines += [f"Relative inputs: {shown}. Pass such coordinates relative to a nearby "
                  f"origin to keep the full accuracy of {prec} far from the map origin.", ""]
    if data.get("numerical_limits"):
        lines += ["Numerical limits of the law ('accurate': rounding the input moves the "
                  "command by ≤ 1e-4 of its range; 'finite': no overflow):", ""]
        lines += _limits_table(data["numerical_limits"])
    lines += [f"Self-test: call `{name}_selftest()` on the target (0 = pass, else 1 + the "
              f"index of the first failing vector), or on a host: "
              f"`cc -std=c99 -D{up}_SELFTEST_MAIN {name}.c {name}_test.c -lm && ./a.out`.", ""]
    return "\n".join(lines)
