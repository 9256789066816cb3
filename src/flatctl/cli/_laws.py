"""``--law``: which controller ``simulate FILE.toml`` and ``codegen FILE.toml`` build.

A small registry, :data:`LAWS`, maps a name to a :class:`LawSpec`: its one-line help,
the options it takes (every other law option is refused for it), whether it follows a
reference, and the function that builds the compiled controller from the model file.

- ``lyapunov`` -- the file's ``[lyapunov.law]``, a regulator (no reference), with V and
  the distance to the equilibrium as its diagnostics;
- ``tracker`` -- the flatness tracker (3.4) of the file's ``[flatness]`` outputs, gains
  from ``--poles`` (one set for every output, or ``;``-separated per output) or
  ``--kp``/``--kd`` (order-2 outputs); ``--limit INPUT=MAX`` clips an input; ``--v-min``
  floors the vanishing denominators of J^-1 (default 1e-3 where J has a singular set).
  Its reference is planned from the file's ``[plan]`` or read from ``--reference``
  (the document of ``flatctl plan --json``).

A new tracker family plugs in with one entry here (and its flags in
:func:`add_law_options`); its builder gets the reference on demand
(:meth:`LawContext.reference`) when it is built along it.
"""

from __future__ import annotations

import re


from ._common import UsageError, parse_floats
from ._params import require_params
from ._references import Built, LawContext, LawSpec, planned_reference, read_reference
from ._trackers import TRACKER_LAWS, add_tracker_options

__all__ = ["LAWS", "LAW_OPTIONS", "Built", "LawContext", "LawSpec", "add_law_options",
           "choose_law", "planned_reference", "pole_sets", "read_reference", "tracker_gains"]

#: Default floor of |v|-like denominators of J^-1 (the course tracker's v_min).
DEFAULT_V_FLOOR = 1e-3


def pole_sets(text: str):
    """``"-1,-2"`` -> one pole set; ``"-1,-2;-3,-4"`` -> one set per channel."""
    from ..flat import parse_poles
    parts = text.split(";")
    return [parse_poles(p) for p in parts] if len(parts) > 1 else parse_poles(text)


def _per_output(text: str, what: str, outputs: tuple[str, ...]) -> list[float]:
    values = parse_floats(text, what)
    if len(values) == 1:
        values = values * len(outputs)
    if len(values) != len(outputs):
        raise UsageError(f"{what} {text!r}: one number for every output, or one per output "
                         f"{list(outputs)} ({len(outputs)}); got {len(values)}.")
    if any(v <= 0 for v in values):
        raise UsageError(f"{what} {text!r}: gains must be > 0 (e'' + kd e' + kp e = 0 decays "
                         "only then). Fix: positive gains, or --poles.")
    return values


def tracker_gains(law, flat, args) -> tuple[dict[str, float], str]:
    """The gain parameters of a tracking law by name, from --poles or --kp/--kd."""
    from ..flat import design_gains
    if args.poles is not None and (args.kp is not None or args.kd is not None):
        raise UsageError("give the gains as --poles or as --kp/--kd, not both.")
    outputs, orders = flat.output_names, flat.orders
    if args.poles is not None:
        design = design_gains(pole_sets(args.poles))
        return design.parameters_for(law), f"gains from poles {args.poles}"
    if args.kp is None and args.kd is None:
        raise UsageError("--law tracker needs gains: --poles \"-1+1j,-1-1j\" (one set for "
                         "every output, ';' between per-output sets) or --kp 2 --kd 2.")
    if any(r != 2 for r in orders) or args.kp is None or args.kd is None:
        if any(r != 2 for r in orders):
            raise UsageError(f"--kp/--kd are the gains of order-2 outputs; the outputs "
                             f"{list(outputs)} have orders {list(orders)}. Fix: give --poles "
                             "(one pole per order).")
        raise UsageError("give both --kp and --kd (or --poles).")
    kp, kd = (_per_output(t, w, outputs) for t, w in ((args.kp, "--kp"), (args.kd, "--kd")))
    gains = {f"kp_{n}": k for n, k in zip(outputs, kp)}
    gains.update({f"kd_{n}": k for n, k in zip(outputs, kd)})
    return gains, f"gains kp {args.kp}, kd {args.kd}"


def _limits(items, system) -> dict[str, float]:
    """``--limit Fx=2`` (repeatable) -> {input: limit}."""
    out: dict[str, float] = {}
    for item in items or ():
        name, sep, value = item.partition("=")
        name = name.strip()
        if not sep or not name:
            raise UsageError(f"--limit: expected INPUT=MAX like {system.input_names[0]}=2; got "
                             f"{item!r}.")
        if name not in system.input_names:
            raise UsageError(f"--limit {item!r}: {name!r} is not an input of {system.name!r}; "
                             f"inputs: {list(system.input_names)}.")
        if name in out:
            raise UsageError(f"--limit: {name!r} is given twice. Fix: give it once.")
        limit = parse_floats(value, f"--limit {name}", 1)[0]
        if limit <= 0:
            raise UsageError(f"--limit {item!r}: the limit must be > 0 (|{name}| <= MAX). Fix: "
                             "a positive number.")
        out[name] = limit
    return out


# ---------------------------------------------------------------- builders
def _for(law, values: dict[str, float]) -> dict[str, float]:
    """The values of the parameters ``law`` takes (a law may use only some of the model's)."""
    return {n: values[n] for n in law.parameter_names if n in values}


def _lyapunov(ctx: LawContext) -> Built:
    from ..compile import compile_law
    model = ctx.model
    law = model.feedback_law
    if law is None:
        raise UsageError(f"{model.source!r} has no [lyapunov.law] for --law lyapunov. Fix: add "
                         "a [lyapunov] section with V and [lyapunov.law], or use --law "
                         "tracker.")
    # the file's law carries V and the distance to the equilibrium as its diagnostics, as
    # it does from Python (ModelFile.feedback_law): one answer from both doors
    params = require_params(model.system, ctx.values, ctx.command)
    return Built(compile_law(law, _for(law, params)), params,
                 (f"law: [lyapunov.law] of {model.source!r} (a regulator; its "
                  "'position error' is the distance |x - x_eq| to the equilibrium)",))


def _tracker(ctx: LawContext) -> Built:
    from ..compile import compile_law
    from ..flat import flatness
    from ..laws import tracking_law
    model, args = ctx.model, ctx.args
    if model.outputs is None:
        raise UsageError(f"{model.source!r} has no [flatness] outputs for --law tracker. Fix: "
                         "add [flatness] outputs = [...], or use --law lyapunov.")
    sys_ = model.system
    flat = flatness(sys_, list(model.outputs))
    singular = bool(flat.singular_factors)
    if args.v_min is not None and not singular:
        raise UsageError(f"--v-min floors the denominators of J^-1 that vanish on its singular "
                         f"set, but J of {sys_.name!r} is regular (det J = {flat.det}). Fix: "
                         "drop --v-min.")
    v_floor = (DEFAULT_V_FLOOR if args.v_min is None else args.v_min) if singular else None
    if v_floor is not None and not v_floor > 0:
        raise UsageError(f"--v-min must be > 0; got {args.v_min}.")
    limits = _limits(args.limit, sys_)
    law = tracking_law(flat, v_floor=v_floor, saturation=limits or None)
    gains, how = tracker_gains(law, flat, args)
    plant = require_params(sys_, ctx.values, ctx.command)
    params = _for(law, {**gains, **plant, **({"v_min": v_floor} if v_floor is not None else {}),
                        **{f"{u}_max": v for u, v in limits.items()}})
    notes = [f"law: flatness tracker (3.4) of the outputs {list(flat.output_names)} "
             f"(orders {list(flat.orders)}), {how}"]
    if v_floor is not None:
        notes.append(f"J is singular where {flat.singular_set}: denominators floored at "
                     f"v_min = {v_floor:g}")
    return Built(compile_law(law, params), plant, tuple(notes))


#: name -> LawSpec: the laws ``--law`` can build from a model file.
LAWS: dict[str, LawSpec] = {
    "lyapunov": LawSpec("lyapunov", "the file's [lyapunov.law] (a regulator to the "
                        "equilibrium)", frozenset(), False, _lyapunov),
    "tracker": LawSpec("tracker", "the flatness tracker (3.4) of the file's [flatness] "
                       "outputs, following a planned reference",
                       frozenset({"poles", "kp", "kd", "limit", "v_min"}), True, _tracker),
}
# the tracker families of section 3.1 (time-varying LQR, MPC) plug in as two more entries
LAWS.update(TRACKER_LAWS)
#: Every option some law takes (refused for the laws that do not).
LAW_OPTIONS = frozenset().union(*(spec.options for spec in LAWS.values()))


def choose_law(model, name: str | None) -> LawSpec:
    """The LawSpec of ``--law NAME``, or the file's only law when not given."""
    if name is not None:
        return LAWS[name]
    has = [n for n, present in (("lyapunov", model.law is not None),
                                ("tracker", model.outputs is not None)) if present]
    if len(has) == 1:
        return LAWS[has[0]]
    if not has:
        raise UsageError(f"{model.source!r} has neither a [lyapunov.law] nor [flatness] "
                         "outputs: there is no controller to build. Fix: add one of them.")
    raise UsageError(f"{model.source!r} has both a [lyapunov.law] and [flatness] outputs. "
                     "Fix: choose --law lyapunov or --law tracker.")


def add_law_options(p, *, reference: bool) -> None:
    """The flags of ``--law`` and of the laws in :data:`LAWS` (model-file targets)."""
    p.add_argument("--law", choices=tuple(LAWS), default=None,
                   help="FILE.toml: the controller -- " + "; ".join(
                       f"'{s.name}': {s.summary}" for s in LAWS.values())
                   + " (default: the file's only one)")
    p.add_argument("--limit", action="append", default=[], metavar="INPUT=MAX",
                   help="--law tracker: clip |INPUT| <= MAX (repeatable; default no limit)")
    add_tracker_options(p)
    if reference:
        p.add_argument("--reference", metavar="PLAN.json", default=None,
                       help="--law tracker: the reference, a 'flatctl plan FILE --json' "
                       "document (default: planned from the file's [plan] section)")


# ---------------------------------------------------------------- references
def c_name(system_name: str, law: str) -> str:
    """A C identifier for the entry point: ``hovercraft_tracker``."""
    base = re.sub(r"[^A-Za-z0-9]+", "_", system_name).strip("_") or "model"
    if base[0].isdigit():
        base = "m_" + base
    return f"{base}_{law}"
