"""C text of the generated controllers around the law functions: return codes, helpers,
entry points, prototypes and the verification harness.

Used by :mod:`flatctl.codegen`; nothing here builds or runs anything. Every entry point
checks its pointers and inputs (exponent bits, so ``-ffast-math`` keeps the checks),
evaluates the law into local arrays and writes ``u`` once at the end: the command, or
u = 0 with a nonzero return code -- only after every input was read, so ``u`` may even
overlap an input.
"""

from __future__ import annotations

from dataclasses import dataclass

from .._c import Precision

__all__ = ["RETURN_CODES", "UNITS", "EntryShape", "harness", "init_entry",
           "init_from_ref_entry", "prototypes", "static_entry", "step_entry", "vector_doc"]

#: Return codes of the entry points (suffix, value, meaning).
RETURN_CODES = (
    ("OK", 0, "success: u holds the command"),
    ("ERR_NULL", 1, "a pointer argument is NULL"),
    ("ERR_STATE", 2, "an entry of x is NaN or infinite"),
    ("ERR_REF", 3, "an entry of the goal/reference is NaN or infinite"),
    ("ERR_MEMORY", 4, "the carried controller state (*s) is NaN or infinite"),
    ("ERR_DT", 5, "dt is NaN, infinite or <= 0"),
    ("ERR_RANGE", 6, "the inputs are outside the law's numeric range: the command, or an "
                     "intermediate it clips, compares or divides by, is not finite"),
)
CODE = {suffix: value for suffix, value, _ in RETURN_CODES}

#: SI units by symbol name (documentation in the header and README).
UNITS = {
    "x": "m", "y": "m", "theta": "rad", "v": "m/s", "omega": "rad/s", "a": "m/s^2",
    "x_g": "m", "y_g": "m", "theta_g": "rad", "x_d": "m", "y_d": "m", "xd_d": "m/s",
    "yd_d": "m/s", "xdd_d": "m/s^2", "ydd_d": "m/s^2", "dt": "s",
    "k1": "1/s", "k2": "1/s", "k3": "1", "v_max": "m/s", "omega_max": "rad/s",
    "rho_eps": "m", "kp_x": "1/s^2", "kp_y": "1/s^2", "kd_x": "1/s", "kd_y": "1/s",
    "v_min": "m/s", "a_max": "m/s^2",
}


@dataclass(frozen=True)
class EntryShape:
    """What the text of one entry point needs: its C names, vector labels and sizes."""

    name: str              # the controller's NAME (prefix of every symbol)
    function: str          # NAME or NAME_step
    law_function: str      # NAME_law0, NAME_law1
    labels: tuple[str, str]
    nx: int
    nr: int
    nu: int
    memory: tuple[str, ...]
    commanded: tuple[int, ...] = ()     # memory entries the law commands (zeroed on error)

    @property
    def up(self) -> str:
        return self.name.upper()


def vector_doc(label: str, names, note: str) -> str:
    items = ", ".join(f"{n} [{UNITS.get(n, 'model units')}]" for n in names)
    return f" *   {label:5s} = {{{items}}}\n *           {note}"


def _zeros(prec: Precision, n: int) -> str:
    return "{" + ", ".join([prec.literal(0.0)] * max(n, 1)) + "}"


def _arg(prec: Precision, label: str, n: int, const: bool = True) -> list[str]:
    """A vector argument, or none for an empty vector (a regulator has no reference)."""
    return [f"{'const ' if const else ''}{prec.ctype} {label}[{n}]"] if n else []


def static_signature(e: EntryShape, prec: Precision) -> str:
    (xl, rl) = e.labels
    args = [*_arg(prec, xl, e.nx), *_arg(prec, rl, e.nr), *_arg(prec, "u", e.nu, False)]
    return f"int {e.function}({', '.join(args)})"


def step_signature(e: EntryShape, prec: Precision) -> str:
    (xl, rl) = e.labels
    args = [f"{e.name}_state *s", *_arg(prec, xl, e.nx), *_arg(prec, rl, e.nr),
            f"{prec.ctype} dt", *_arg(prec, "u", e.nu, False)]
    return f"int {e.function}({', '.join(args)})"


def _input_checks(e: EntryShape, *, stateful: bool) -> list[str]:
    (xl, rl), up = e.labels, e.up
    ptrs = ["!s"] if stateful else []
    ptrs += [f"!{xl}"] * bool(e.nx) + [f"!{rl}"] * bool(e.nr)
    lines = [f"  if ({' || '.join(ptrs)}) rc = {up}_ERR_NULL;"] if ptrs else ["  if (0) {}"]
    if e.nx:
        lines.append(f"  else if ({e.name}_bad_n({xl}, {e.nx})) rc = {up}_ERR_STATE;")
    if e.nr:
        lines.append(f"  else if ({e.name}_bad_n({rl}, {e.nr})) rc = {up}_ERR_REF;")
    return lines


def _finish(e: EntryShape, prec: Precision, extra_error: list[str]) -> list[str]:
    zero = prec.literal(0.0)
    lines = [f"  if (rc != {e.up}_OK) {{"]
    lines += [f"    out[{i}] = {zero};" for i in range(e.nu)] + extra_error + ["  }"]
    lines += [f"  u[{i}] = out[{i}];" for i in range(e.nu)] + ["  return rc;", "}", ""]
    return lines


def static_entry(e: EntryShape, prec: Precision) -> str:
    """``int NAME(const T x[nx], const T r[nr], T u[nu])`` (no r for a regulator)."""
    (xl, rl) = e.labels
    call = ", ".join([xl] * bool(e.nx) + [rl] * bool(e.nr) + ["out"])
    lines = [static_signature(e, prec), "{", f"  {prec.ctype} out[{e.nu}] = "
             f"{_zeros(prec, e.nu)};", "  int rc;", f"  if (!u) return {e.up}_ERR_NULL;"]
    lines += _input_checks(e, stateful=False)
    lines.append(f"  else rc = {e.law_function}({call}) ? {e.up}_ERR_RANGE : {e.up}_OK;")
    return "\n".join(lines + _finish(e, prec, []))


def step_entry(e: EntryShape, prec: Precision) -> str:
    """``int NAME_step(NAME_state *s, x, r, dt, u)``: carries the memory in ``*s``; after
    an error u = 0 and the memory the law commands is set to 0 (the command sent)."""
    (xl, rl), nm, t, up = e.labels, len(e.memory), prec.ctype, e.up
    zero = prec.literal(0.0)
    load = ", ".join(f"s->{m}" for m in e.memory)
    call = ", ".join([xl] * bool(e.nx) + [rl] * bool(e.nr) + ["m", "dt", "out", "mn"])
    lines = [step_signature(e, prec), "{", f"  {t} out[{e.nu}] = {_zeros(prec, e.nu)};",
             f"  {t} mn[{nm}] = {_zeros(prec, nm)};", "  int rc;",
             f"  if (!u) return {up}_ERR_NULL;"]
    lines += _input_checks(e, stateful=True)
    lines += ["  else {", f"    const {t} m[{nm}] = {{{load}}};",
              f"    if ({e.name}_bad_n(m, {nm})) rc = {up}_ERR_MEMORY;",
              f"    else if ({e.name}_bad(dt) || !(dt > {zero})) rc = {up}_ERR_DT;",
              f"    else rc = {e.law_function}({call}) ? {up}_ERR_RANGE : {up}_OK;", "  }",
              f"  if (rc == {up}_OK) {{"]
    lines += [f"    s->{m} = mn[{i}];" for i, m in enumerate(e.memory)] + ["  }"]
    stop = ([f"    if (s) {{ /* the commanded {', '.join(e.memory[i] for i in e.commanded)}: "
             "the command sent, 0 */"]
            + [f"      s->{e.memory[i]} = {zero};" for i in e.commanded] + ["    }"]
            if e.commanded else [])
    return "\n".join(lines + _finish(e, prec, stop))


def init_entry(e: EntryShape, prec: Precision) -> tuple[str, str]:
    """(prototype, definition) of ``void NAME_init(NAME_state *s, T v0, ...)``."""
    args = ", ".join(f"{prec.ctype} {m}0" for m in e.memory)
    proto = f"void {e.name}_init({e.name}_state *s, {args})"
    body = "".join(f"    s->{m} = {m}0;\n" for m in e.memory)
    return proto + ";", f"{proto}\n{{\n  if (s) {{\n{body}  }}\n}}\n"


def init_from_ref_signature(e: EntryShape, prec: Precision) -> str:
    return (f"int {e.name}_init_from_ref({e.name}_state *s, const {prec.ctype} "
            f"{e.labels[1]}[{e.nr}], int direction)")


def init_from_ref_entry(e: EntryShape, prec: Precision) -> str:
    """``int NAME_init_from_ref(s, ref, direction)``: the memory from the reference
    (direction >= 0 forward, < 0 reverse); on an error the memory is 0."""
    rl, nm, up = e.labels[1], len(e.memory), e.up
    zero = prec.literal(0.0)
    d = f"direction < 0 ? {prec.literal(-1.0)} : {prec.literal(1.0)}"
    lines = [init_from_ref_signature(e, prec), "{", f"  {prec.ctype} m0[{nm}] = "
             f"{_zeros(prec, nm)};", "  int rc;", f"  if (!s) return {up}_ERR_NULL;",
             f"  if (!{rl}) rc = {up}_ERR_NULL;",
             f"  else if ({e.name}_bad_n({rl}, {e.nr})) rc = {up}_ERR_REF;",
             f"  else rc = {e.name}_start({rl}, {d}, m0) ? {up}_ERR_RANGE : {up}_OK;",
             f"  if (rc != {up}_OK) {{"]
    lines += [f"    m0[{i}] = {zero};" for i in range(nm)] + ["  }"]
    lines += [f"  s->{m} = m0[{i}];" for i, m in enumerate(e.memory)]
    return "\n".join(lines + ["  return rc;", "}", ""])


def prototypes(e: EntryShape, prec: Precision, *, start: bool) -> list[str]:
    """The header lines of one entry point (the typedef and init for a stateful one)."""
    if not e.memory:
        return [static_signature(e, prec) + ";"]
    fields = " ".join(f"{prec.ctype} {m};" for m in e.memory)
    out = [f"typedef struct {{ {fields} }} {e.name}_state;", init_entry(e, prec)[0]]
    if start:
        out.append(init_from_ref_signature(e, prec) + ";")
    return [*out, step_signature(e, prec) + ";"]


# ---------------------------------------------------------------- verification harness
def harness(e: EntryShape, prec: Precision, index: int, *, start: bool) -> str:
    """Row loops ``flatctl_eval_<index>`` (and ``flatctl_start_<index>``) for ctypes."""
    t, (nx, nr, nu), nm = prec.ctype, (e.nx, e.nr, e.nu), len(e.memory)
    xs = [f"x + k * {nx}"] * bool(nx) + [f"r + k * {nr}"] * bool(nr)
    if not e.memory:
        sig = (f"void flatctl_eval_{index}(long long n, const {t} *x, const {t} *r, {t} *u, "
               "int *rc)")
        call = ", ".join([*xs, f"u + k * {nu}"])
        return (f"{sig};\n{sig}\n{{\n  long long k;\n  (void)x; (void)r;\n"
                f"  for (k = 0; k < n; ++k) rc[k] = {e.function}({call});\n}}\n")
    sig = (f"void flatctl_eval_{index}(long long n, const {t} *x, const {t} *r, const {t} *m, "
           f"const {t} *dt, {t} *u, {t} *mn, int *rc)")
    init = ", ".join(f"m[k * {nm} + {i}]" for i in range(nm))
    back = "".join(f"    mn[k * {nm} + {i}] = s.{m};\n" for i, m in enumerate(e.memory))
    call = ", ".join(["&s", *xs, "dt[k]", f"u + k * {nu}"])
    text = (f"{sig};\n{sig}\n{{\n  long long k;\n  {e.name}_state s;\n  (void)x; (void)r;\n"
            f"  for (k = 0; k < n; ++k) {{\n    {e.name}_init(&s, {init});\n"
            f"    rc[k] = {e.function}({call});\n{back}  }}\n}}\n")
    if start:
        sig = (f"void flatctl_start_{index}(long long n, const {t} *r, const int *direction, "
               f"{t} *m, int *rc)")
        back = "".join(f"    m[k * {nm} + {i}] = s.{m};\n" for i, m in enumerate(e.memory))
        text += (f"{sig};\n{sig}\n{{\n  long long k;\n  {e.name}_state s;\n"
                 f"  for (k = 0; k < n; ++k) {{\n"
                 + "".join(f"    s.{m} = {prec.literal(7.0)};\n" for m in e.memory)
                 + f"    rc[k] = {e.name}_init_from_ref(&s, r + k * {nr}, direction[k]);\n"
                 f"{back}  }}\n}}\n")
    return text
