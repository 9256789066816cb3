"""C code generation for compiled controllers: source, header, self-test, sidecar and kit.

Writes any compiled law of :mod:`flatctl.compile` -- the pose controller (3.11, Example
3.2.1), the flatness tracker (Example 3.1.1, with its stateful kinematic form), a
regulator without reference, a stateful law -- as self-contained C99/C11, in double or
float:

- ``NAME.c``: the gains and limits as named constants (``static const float NAME_K1 =
  0.4f;``), one static straight-line function per law (:mod:`flatctl._c._emit`)
  and the entry points ``NAME`` / ``NAME_init`` / ``NAME_init_from_ref`` / ``NAME_step``
  -- the only external symbols. libm only, no heap, no mutable globals, no macro that
  changes a type; clean under ``-std=c99``/``-std=c11 -Wall -Wextra -Werror -pedantic
  -Wconversion -Wshadow -Wdouble-promotion -Wcast-qual -Wstrict-prototypes
  -Wmissing-prototypes -Wfloat-conversion``; guards that survive ``-ffast-math``.
- ``NAME.h``: prototypes, return codes, vectors with units, parameters, precision.
- ``NAME_test.c``: ``NAME_selftest()`` and its table of test vectors computed from the
  Python law (:mod:`flatctl.codegen._selftest`), to run on the target.
- ``NAME.json``: the sidecar (:mod:`flatctl.codegen._sidecar`) that
  :func:`flatctl.codegen.verify_c` and the kit read.
- The folder's kit (:mod:`flatctl.codegen._kit`): ``CMakeLists.txt``, ``library.json``
  and ``README.md`` for every controller in the folder.

All of them are written as one set by :func:`flatctl._files.write_files`: checked before
the first byte (an existing file or link, also a dangling one, is refused without
``force``), each through a temporary file, fsync and rename (a link is replaced, never
followed), and on any error -- a full disk -- none of them stays half-written.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import casadi as ca

from .._c import (
    Precision,
    check_identifier,
    emit_function,
    finiteness_helpers,
    include_guard,
    precision_of,
)
from .._files import check_flag, ensure_folder, output_folder, write_files
from .._version import __version__
from ..compile import casadi_function, generic_function, SolverEntry
from ..errors import CodegenError, OutputExistsError
from . import _templates as ct
from ._entries import Entry, c_entries, target_entries
from ._kit import c_conflicts, kit_files, kit_owned
from ._limits import float_estimate, numerical_limits, shift_pairs
from ._reports import CodegenResult
from ._selftest import selftest_source
from ._sidecar import SIDECAR_FORMAT, targets
from ._solver_c import write_solver_c

__all__ = ["generate_c"]


# ---------------------------------------------------------------- entries
def _constants(entries, name: str, prec: Precision) -> dict[str, tuple[str, float]]:
    """parameter name -> (C constant name, value), shared by all entries."""
    consts: dict[str, tuple[str, float]] = {}
    for e in entries:
        for pname, value in e.compiled.params.items():
            cname = f"{name}_{pname.upper()}"
            check_identifier(cname, f"constant of parameter {pname!r}", derived=False)
            if consts.get(pname, (cname, value))[1] != value:
                raise CodegenError(f"Parameter {pname!r} has two values in one file.")
            try:
                prec.literal(value)
            except CodegenError:
                raise CodegenError(f"Parameter {pname} = {value!r} is not a finite "
                                   f"{prec.name} (largest {prec.largest:.3g}). Fix: "
                                   "precision='double', or a smaller value.") from None
            if value != 0 and prec.numpy(value) == 0:
                raise CodegenError(f"Parameter {pname} = {value!r} becomes 0 in {prec.name}. "
                                   "Fix: precision='double', or rescale the law.")
            consts[pname] = (cname, value)
    return consts


# ---------------------------------------------------------------- law functions
def _law_function(e: Entry, name: str, prec: Precision, consts, used: set) -> tuple[str, bool]:
    law, (nx, nr, nu), t = e.law, e.dims, prec.ctype
    (xl, rl) = e.labels

    def const(nz: int) -> str:
        used.add(law.parameter_names[nz])
        return consts[law.parameter_names[nz]][0]

    args = [f"const {t} {xl}[{nx}]"] * bool(nx) + [f"const {t} {rl}[{nr}]"] * bool(nr)
    inputs = [lambda nz: f"{xl}[{nz}]", lambda nz: f"{rl}[{nz}]", const]
    arguments: list[str | None] = [xl if nx else None, rl if nr else None, None]
    outputs = ["out"]
    if e.memory:
        nm = len(e.memory)
        args += [f"const {t} m[{nm}]", f"{t} dt"]
        inputs += [lambda nz: f"m[{nz}]", lambda nz: "dt"]
        arguments += ["m", "dt"]
        outputs.append("mn")
    args.append(f"{t} out[{nu}]")
    if e.memory:
        args.append(f"{t} mn[{len(e.memory)}]")
    return emit_function(generic_function(law), name=name, function=f"{name}_law{e.index}",
                         signature=", ".join(args), inputs=inputs, arguments=arguments,
                         outputs=outputs, prec=prec)


def _start_function(e: Entry, name: str, prec: Precision, consts, used: set):
    exprs, direction = e.start
    law, t, nr, nm = e.law, prec.ctype, len(e.law.reference), len(e.memory)

    def const(nz: int) -> str:
        used.add(law.parameter_names[nz])
        return consts[law.parameter_names[nz]][0]

    fn = casadi_function(f"{name}_start", [("r", law.reference), ("p", law.parameters),
                                           ("d", [direction])], [("m0", list(exprs))])
    rl = e.labels[1]
    return emit_function(fn, name=name, function=f"{name}_start",
                         signature=f"const {t} {rl}[{nr}], {t} d, {t} m0[{nm}]",
                         inputs=[lambda nz: f"{rl}[{nz}]", const, lambda nz: "d"],
                         arguments=[rl, None, "d"], outputs=["m0"], prec=prec)


# ---------------------------------------------------------------- text
def _title(controller, entry: Entry) -> str:
    kind = controller.to_spec()["kind"]
    if entry.memory:
        carried = ", ".join(entry.memory)
        return ("stateful kinematic tracker" if kind == "tracker" else
                f"{entry.law.name} (stateful)") + f": carries {carried} between calls"
    return kind if kind in ("pose", "tracker") else entry.law.name


def _doc(controller, entries, consts, name: str, prec: Precision, pairs) -> str:
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # missing from CasADi's stubs
    lines = [f" * {name}: generated by flatctl {__version__} (law through CasADi "
             f"{casadi_version}), precision {prec.name}."]
    for e in entries:
        law = e.law
        lines += [" *", f" * {e.c_name}: law {law.name!r} ({_title(controller, e)})"]
        lines += [f" *   guard: {g}" for g in law.guards]
        lines.append(ct.vector_doc(e.labels[0], law.state_names, "measured state"))
        if law.reference:
            lines.append(ct.vector_doc(e.labels[1], law.reference_names, "goal / reference"))
        else:
            lines.append(" *   (no reference: a regulator)")
        if e.memory:
            start = (f"; start with {name}_init_from_ref(s, {e.labels[1]}, direction) or "
                     f"{name}_init") if e.start else f"; start with {name}_init"
            lines.append(ct.vector_doc("*s", e.memory, f"carried in {name}_state{start}"))
            lines.append(" *   dt    = sample time [s], > 0")
        lines.append(ct.vector_doc("u", law.outputs, "command (u = 0 on any error)"))
    for s, r in pairs:
        lines.append(f" *   {s} and {r} enter only as {s} - {r}: pass them relative to a nearby\n"
                     " *           origin (the goal/reference) for full accuracy")
    lines += [" *", " * Parameters (baked in as constants):"]
    lines += [f" *   {p} = {prec.literal(v)} [{ct.UNITS.get(p, 'model units')}]   ({c})"
              for p, (c, v) in consts.items()]
    return "\n".join(lines).replace("*/", "* /")    # free text (guards) cannot end the comment


def _codes_doc(name: str) -> str:
    up = name.upper()
    return "\n".join(f" *   {up}_{s} = {v}: {d}" for s, v, d in ct.RETURN_CODES)


def _header(controller, entries, consts, name: str, prec: Precision, pairs) -> str:
    up, guard = name.upper(), include_guard(name)
    codes = "\n".join(f"#define {up}_{s} {v}" for s, v, _ in ct.RETURN_CODES)
    protos = []
    for e in entries:
        protos.append(f"/* {e.c_name}: {_title(controller, e).replace('*/', '* /')}; "
                      f"{e.labels[0]} = "
                      f"{{{', '.join(e.law.state_names)}}}"
                      + (f", {e.labels[1]} = {{{', '.join(e.law.reference_names)}}}"
                         if e.law.reference else "")
                      + f", u = {{{', '.join(e.law.outputs)}}} */")
        protos += ct.prototypes(e.shape(name), prec, start=e.start is not None)
    protos += [f"/* Runs the test vectors of {name}_test.c (computed from the Python law) "
               "on this target: 0 when all pass, else 1 + the index of the first failure. */",
               f"int {name}_selftest(void);"]
    rules = (" * Every entry point writes u once, after reading every input: the command, or\n"
             " * u = 0 with a nonzero code.")
    if any(e.memory for e in entries):
        rules += (" After an error NAME_step also sets the carried values\n * the law "
                  "commands (v of the kinematic tracker) to 0, the command sent; other\n"
                  " * carried values are kept.").replace("NAME", name)
    rules += " Reentrant: no globals, no heap, no static state; stack only."
    return (f"/*\n{_doc(controller, entries, consts, name, prec, pairs)}\n *\n"
            f" * Return codes of the entry points:\n{_codes_doc(name)}\n *\n{rules}\n */\n"
            f"#ifndef {guard}\n#define {guard}\n\n#ifdef __cplusplus\nextern \"C\" {{\n#endif\n\n"
            f"{codes}\n\n" + "\n".join(protos) + "\n\n#ifdef __cplusplus\n}\n#endif\n\n"
            f"#endif /* {guard} */\n")


def _source(controller, entries, consts, name: str, prec: Precision, pairs) -> str:
    used: set[str] = set()
    bodies, nan = [], False
    for e in entries:
        text, uses_nan = _law_function(e, name, prec, consts, used)
        bodies.append(text)
        nan |= uses_nan
        if e.start is not None:
            text, uses_nan = _start_function(e, name, prec, consts, used)
            bodies.append(text)
            nan |= uses_nan
    entry_text = []
    for e in entries:
        shape = e.shape(name)
        if e.memory:
            entry_text += [ct.init_entry(shape, prec)[1]]
            if e.start is not None:
                entry_text.append(ct.init_from_ref_entry(shape, prec))
            entry_text.append(ct.step_entry(shape, prec))
        else:
            entry_text.append(ct.static_entry(shape, prec))
    flags = ("cc -std=c99 -O2 -c " + f"{name}.c (link with -lm)")
    head = (f"/*\n{_doc(controller, entries, consts, name, prec, pairs)}\n *\n * Build: {flags}."
            " Finiteness is tested on the exponent bits, so the checks hold under\n"
            " * -ffast-math as well (results are then those of the reassociated arithmetic).\n"
            " */\n#include <float.h>\n#include <math.h>\n#include <stdint.h>\n#include <string.h>\n"
            f"#include \"{name}.h\"\n\n{prec.static_assertion(name)}\n"
            "/* Gains and limits, baked in. */\n")
    constants = [f"static const {prec.ctype} {c} = {prec.literal(v)};"
                 for p, (c, v) in consts.items() if p in used]
    return (head + "\n".join(constants) + "\n\n"
            + finiteness_helpers(name, prec, vectors=True, nan=nan) + "\n"
            + "\n".join(bodies) + "\n/* ---- entry points ---- */\n"
            + "\n".join(entry_text))


def _sidecar(controller, ents, consts, name: str, prec: Precision, entry_pairs, pairs,
             sha256: dict) -> dict:
    """The sidecar of one generated file set, with its numerical limits and README section."""
    limits = {e.c_name: numerical_limits(e.law, e.compiled.params, prec, entry_pairs[e.c_name])
              for e in ents}
    estimate = ({e.c_name: float_estimate(e.law, e.compiled.params) for e in ents}
                if prec.name == "float" else None)
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # missing from CasADi's stubs
    data = {"format": SIDECAR_FORMAT, "flatctl": __version__, "casadi": casadi_version,
            "name": name, "precision": prec.name, "controller": controller.to_spec(),
            "entry_points": [{"function": e.c_name, "law_function": f"{name}_law{e.index}",
                              "law": e.law.to_json(), "stateful": bool(e.memory),
                              "init_from_ref": e.start is not None,
                              "prototypes": ct.prototypes(e.shape(name), prec,
                                                          start=e.start is not None)}
                             for e in ents],
            "shift_pairs": [list(p) for p in pairs], "numerical_limits": limits,
            "float_estimate": estimate, "sha256": sha256}
    return data


# ---------------------------------------------------------------- generate
def generate_c(controller, directory, name: str = "controller", force: bool = False, *,
               precision: str = "double") -> CodegenResult:
    """Write ``NAME.c``, ``NAME.h``, ``NAME_test.c``, the sidecar ``NAME.json`` and the
    folder's kit (``CMakeLists.txt``, ``library.json``, ``README.md``) for ``controller``.

    Parameters
    ----------
    controller : Controller or StatefulController
        Any compiled law (:mod:`flatctl.compile`): a
        :class:`~flatctl.compile.PoseController`, a :class:`~flatctl.compile.FlatTracker`
        (which writes its kinematic form too: entry points NAME and NAME_step), any
        law through :func:`~flatctl.compile.compile_law` (regulators and stateful laws
        included; the :class:`~flatctl.trackers.LQRTracker` takes its gains with the
        reference row), or an :class:`~flatctl.trackers.MPCTracker` (its solver step
        through the same emitter; entry points NAME_init, NAME_init_from_ref, NAME_step
        and the return code NAME_ERR_SOLVER: :mod:`flatctl.codegen._solver_c`) -- any
        :class:`~flatctl.compile.CTarget`.
    directory : path-like
        Created if missing.
    name : str
        The C name of the entry point (see :func:`flatctl.codegen.check_identifier`).
    force : bool
        Overwrite existing files; otherwise nothing is written if any of them exists (the
        kit files are rewritten when flatctl wrote them, never when they are someone
        else's).
    precision : {'double', 'float'}
        ``'float'``: float types, ``f`` literals and the ``f`` functions of libm
        throughout (for single-precision FPUs such as the Cortex-M4F, and for targets
        whose double is 32-bit); ``'double'``: IEEE binary64, refused at compile time
        where double is anything else.

    Raises
    ------
    CodegenError
        A bad name or precision, a parameter that does not fit the precision, or a law
        the C writer cannot express.
    OutputExistsError
        A file exists (or a link, a dangling one too) and ``force`` is False (also a
        ``FileExistsError``).
    InputError
        The files cannot be written (a full disk, a read-only folder): none of them stays;
        ``directory`` is not a path (bytes, a NUL character) or ``force`` not a bool.

    Examples
    --------
    >>> from flatctl.compile import PoseController
    >>> out = generate_c(PoseController(), "c_out", "pose_controller")  # doctest: +SKIP
    >>> out.entry_points  # doctest: +SKIP
    ('pose_controller',)
    """
    directory, force = output_folder(directory), check_flag(force)
    listed = target_entries(controller)
    if isinstance(listed[0], SolverEntry):      # a solver step: its pieces and loop
        return write_solver_c(controller, listed[0], directory, name, force, precision)
    name, prec = check_identifier(name), precision_of(precision)
    directory = Path(directory)
    paths = targets(directory, name)
    existing = c_conflicts(directory, name)
    if existing and not force:
        raise OutputExistsError(f"{existing[0]} exists already; nothing was written. Fix: "
                                "pass force=True (CLI: --force) to overwrite, or choose "
                                "another name or directory.")
    ents = c_entries(controller, name)
    consts = _constants(ents, name, prec)
    entry_pairs = {e.c_name: shift_pairs(e.law, e.compiled.params) for e in ents}
    pairs = tuple(dict.fromkeys(p for e in ents for p in entry_pairs[e.c_name]))
    texts = [_source(controller, ents, consts, name, prec, pairs),
             _header(controller, ents, consts, name, prec, pairs),
             selftest_source(ents, name, prec)]
    sidecar = _sidecar(controller, ents, consts, name, prec, entry_pairs, pairs,
                       {p.name: hashlib.sha256(t.encode()).hexdigest()
                        for p, t in zip(paths, texts)})
    spec = sidecar["controller"]
    texts.append(json.dumps(sidecar, indent=2, allow_nan=False) + "\n")
    ensure_folder(directory)
    kit = kit_files(directory, sidecar)
    # all seven files or none (checked first, temp + fsync + rename, links never followed)
    written = write_files({**dict(zip(paths, texts)), **kit}, force=force,
                          replace=kit_owned(directory))
    return CodegenResult(name, directory, written, tuple(e.c_name for e in ents), spec,
                         prec.name)
