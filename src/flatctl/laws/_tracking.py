"""Flatness-based tracking, Example 3.1.1 and (3.2), (3.4): u = J^-1 (w - b).

u = J^-1 (w - b),  w_i = z_{i,d}^(r_i) - sum_j k_{i,j} (z_i^(j) - z_{i,d}^(j))   (3.4)
makes the error obey e^(r) + sum_j K_j e^(j) = 0 (3.5). Example 3.1.1 is the extended
unicycle with z = (x, y): a = cos(theta) w1 + sin(theta) w2,
omega = (-sin(theta) w1 + cos(theta) w2) / v. Its stateful kinematic form carries v as
controller memory for the unicycle (3.7).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import sympy as sp

from ..errors import ModelError, NotFlatError
from ..flat import flatness
from ..symbolic import as_sympy, extended_unicycle, saturate, signed_floor, wrap_angle
from ._edges import tracking_edge_inputs
from ..symbolic import FeedbackLaw

__all__ = ["DIRECTION", "TRACKER_OMEGA_MAX", "TRACKER_V_MAX", "extended_unicycle_tracking_law",
           "initial_speed", "initial_speed_expr", "kinematic_tracking_law", "tracking_law"]

#: Default limit of |v| (m/s) of the course's trackers (``FlatTracker``,
#: ``KinematicTracker``; ``v_max=None`` turns it off): twice the course's envelope
#: |v| <= 0.5 m/s, so the feed-forward of its references is never clipped and feedback
#: keeps as much again for corrections, and about the top speed of small indoor robots.
TRACKER_V_MAX = 1.0
#: Default limit of |omega| (rad/s) of the course's trackers (``omega_max=None`` turns
#: it off): twice the course's |omega| <= 1 rad/s. Without it the law's 1/v commands
#: omega ~ 10^4 rad/s at rest (v floored at v_min = 1e-4).
TRACKER_OMEGA_MAX = 2.0
#: The sign of the initial carried speed in :func:`initial_speed_expr` (+1 forward, -1
#: reverse): an argument of generated C's ``NAME_init_from_ref``.
DIRECTION = sp.Symbol("direction", real=True)


def _flat_gain_name(output: str, order: int, j: int) -> str:
    """kp_<out>, kd_<out> for orders r <= 2; k<j>_<out> (j = 0..r-1) for r >= 3."""
    return f"k{'pd'[j]}_{output}" if order <= 2 else f"k{j}_{output}"


def _tracking_symbols(flat):
    """Reference symbols (level-major: all z_d, all z_d', ...) and gains (level-major)."""
    names, orders = flat.output_names, flat.orders
    ref = {(i, j): sp.Symbol(f"{n}{'d' * j}_d", real=True)
           for j in range(max(orders) + 1) for i, (n, r) in enumerate(zip(names, orders))
           if j <= r}
    gains = {(i, j): sp.Symbol(_flat_gain_name(n, r, j), real=True)
             for j in range(max(orders)) for i, (n, r) in enumerate(zip(names, orders))
             if j < r}
    return ref, gains


def _floored_row(flat, row, placeholders, v_min):
    """One row of J^-1 times the placeholders, signed floor on vanishing denominators."""
    num, den = sp.fraction(sp.together(sum(g * s for g, s in zip(row, placeholders))))
    factors, floored = [], []
    for fac in sp.Mul.make_args(sp.factor(den)):
        base, exp = fac.as_base_exp()
        hit = v_min is not None and (base in flat.singular_factors
                                     or -base in flat.singular_factors)
        factors.append(signed_floor(base, v_min) ** exp if hit else fac)
        floored += [base] if hit else []
    return num / sp.Mul(*factors), floored


def _check_limits(flat, v_floor, saturation) -> dict:
    sys = flat.system
    if v_floor is not None and not (isinstance(v_floor, (int, float)) and v_floor > 0):
        raise ModelError(f"v_floor must be a positive number (the smallest |v| the law "
                         f"divides by) or None; got {v_floor!r}. Fix: e.g. v_floor=1e-3.")
    saturation = dict(saturation or {})
    for key, limit in saturation.items():
        if key not in sys.input_names:
            raise ModelError(f"saturation names {key!r}, which is not an input of "
                             f"{sys.name!r}; inputs: {list(sys.input_names)}.")
        if not (isinstance(limit, (int, float)) and limit > 0):
            raise ModelError(f"saturation[{key!r}] must be a positive number; got {limit!r}.")
    return saturation


def _state_limit(sys, state: str, limit) -> tuple[str, sp.Symbol, str]:
    """(driving input, limit symbol, guard) of a state limit: the input u with
    state' = u is cut so that it never drives |state| beyond ``<state>_max``."""
    if state not in sys.state_names or not (isinstance(limit, (int, float)) and limit > 0):
        raise ModelError(f"state_limits[{state!r}] must name a state of {sys.name!r} "
                         f"({list(sys.state_names)}) with a positive limit; got {limit!r}.")
    rate = sys.f[sys.state_names.index(state)]
    if rate not in sys.inputs:
        raise ModelError(f"state_limits[{state!r}]: {state}' = {rate} is not one input of "
                         f"{sys.name!r}, so no input can hold |{state}| <= {state}_max. Fix: "
                         "limit a state whose derivative is an input (v of the extended "
                         "unicycle).")
    sym = sp.Symbol(f"{state}_max", positive=True)
    note = (f"state limit: {rate} cut to <= 0 where {state} >= {state}_max and to >= 0 where "
            f"{state} <= -{state}_max (it never drives |{state}| beyond {state}_max); "
            f"suggested {state}_max = {limit}")
    return rate.name, sym, note


def tracking_law(flat, *, v_floor: float | None = None,
                 saturation: dict[str, float] | None = None,
                 state_limits: dict[str, float] | None = None,
                 name: str = "flat_tracker") -> FeedbackLaw:
    """The flatness-based tracker u = J^-1 (w - b) with w from (3.4).

    Gains are symbolic parameters: ``kp_<out>``, ``kd_<out>`` when r_i <= 2, else
    ``k<j>_<out>`` for e^(j), j = 0..r_i-1; ordered level-major (kp_x, kp_y, kd_x, kd_y),
    then the system parameters, ``v_min``, and the limits ``<input>_max``. Reference
    symbols are ``<out> + 'd'*j + '_d'``, all z_d first, then all z_d', ...

    Parameters
    ----------
    flat : FlatnessResult
        With a square J (``flat.det`` not None).
    v_floor : float, optional
        When given, every denominator factor of J^-1 that vanishes on the singular set
        (v for the unicycle) becomes ``signed_floor(factor, v_min)``; the number is the
        suggested value of the parameter ``v_min``, recorded in the guards. Without it
        the law is unguarded and infinite on the singular set.
    saturation : dict, optional
        ``{input: limit}``: clip that output to [-<input>_max, <input>_max].
    state_limits : dict, optional
        ``{state: limit}`` for a state whose derivative is an input (v' = a): that
        input is cut to 0 where it would drive |state| beyond ``<state>_max`` (a
        parameter after the input limits).
    name : str

    Raises
    ------
    NotFlatError
        When J is not square.
    ModelError
        Bad v_floor or saturation.

    Examples
    --------
    >>> from flatctl.flat import flatness
    >>> from flatctl.symbolic import extended_unicycle
    >>> law = tracking_law(flatness(extended_unicycle(), ["x", "y"]))
    >>> law.reference_names
    ('x_d', 'y_d', 'xd_d', 'yd_d', 'xdd_d', 'ydd_d')
    >>> law.parameter_names
    ('kp_x', 'kp_y', 'kd_x', 'kd_y')
    """
    sys = flat.system
    how = getattr(flat, "reformulation", None)
    if how is not None:
        changes = [f"{s.input} -> {s.new} = {s.forward}" for s in how.substitutions] + [
            f"{name} extended" for name in how.extended]
        raise NotFlatError(
            f"tracking_law derives u = J^-1 (w - b) for the inputs of the system analysed, "
            f"but the flatness of {how.original.name!r} was found only after reformulating it "
            f"({'; '.join(changes)}): the law would command {list(sys.input_names)}, not the "
            f"model's {list(how.original.input_names)}. Fix: write the model in the "
            f"reformulated form (states {list(sys.state_names)}, inputs "
            f"{list(sys.input_names)}) and derive the tracker for it, or call "
            "flatness(..., reformulate=False) to see why the model as written is not "
            "flat in this form.")
    if flat.det is None:
        raise NotFlatError(f"tracking_law needs a square J; {sys.name!r} has J of shape "
                           f"{flat.J.shape}. Fix: choose as many outputs as inputs.")
    saturation = _check_limits(flat, v_floor, saturation)
    ref, gains = _tracking_symbols(flat)
    w = [ref[i, r] - sum(gains[i, j] * (flat.derivatives[i][j] - ref[i, j]) for j in range(r))
         for i, r in enumerate(flat.orders)]
    v_min = sp.Symbol("v_min", positive=True) if v_floor is not None else None
    inverse = (flat.J.adjugate() / flat.det).applyfunc(sp.simplify)
    holes = [sp.Dummy(f"s{i}") for i in range(len(w))]
    fill = {s: wi - bi for s, wi, bi in zip(holes, w, flat.drift)}
    exprs, guards, limits = [], [], []
    for k, u in enumerate(sys.inputs):
        expr, floored = _floored_row(flat, inverse.row(k), holes, v_min)
        expr = expr.xreplace(fill)
        guards += [f"signed floor on {f} in {u.name}: {f} -> copysign(max(|{f}|, v_min), {f})"
                   f" ({f} >= 0 counts as positive, a negative {f} keeps its sign); J is "
                   f"singular where {flat.singular_set}; suggested v_min = {v_floor}"
                   for f in floored]
        if u.name in saturation:
            limits.append(sp.Symbol(f"{u.name}_max", positive=True))
            expr = saturate(expr, limits[-1])
            guards.append(f"saturation: {u.name} clipped to [-{u.name}_max, {u.name}_max]; "
                          f"suggested {u.name}_max = {saturation[u.name]}")
        exprs.append(expr)
    for state, limit in (state_limits or {}).items():
        driving, sym, note = _state_limit(sys, state, limit)
        k, s = sys.input_names.index(driving), sys.states[sys.state_names.index(state)]
        exprs[k] = sp.Piecewise((sp.Min(exprs[k], 0), s >= sym),
                                (sp.Max(exprs[k], 0), s <= -sym), (exprs[k], True))
        limits.append(sym)
        guards.append(note)
    if v_min is not None and not any("signed floor" in g for g in guards):
        guards.append(f"v_min unused: no denominator of J^-1 vanishes on the singular set "
                      f"{flat.singular_set}")
    used = set().union(*(as_sympy(e).free_symbols for e in exprs))
    # only the model parameters the law uses (a regulator's gains in the same model file
    # are not the tracker's)
    params = (*gains.values(), *(p for p in sys.parameters if p in used),
              *([v_min] if v_min is not None else []), *limits)
    singular = tuple(f.name for f in flat.singular_factors if isinstance(f, sp.Symbol))
    return FeedbackLaw(name, sys.states, tuple(ref.values()), params, sys.input_names,
                       tuple(exprs), tuple(guards), diagnostics=_tracking_diagnostics(flat, ref),
                       sampling=_tracking_sampling(sys, ref),
                       edge_inputs=tracking_edge_inputs(singular),
                       flat_outputs=tuple(d[0] for d in flat.derivatives))


def _tracking_sampling(sys, ref) -> tuple[tuple[str, float], ...]:
    """Random test spans: 5 for outputs, 2 for first derivatives (speeds), 1 above; angles
    (a state named theta) over two turns."""
    spans = [(s.name, 2 * math.pi if s.name == "theta" else 2.0 if s.name == "v" else 5.0)
             for s in sys.states]
    spans += [(sym.name, (5.0, 2.0)[j] if j < 2 else 1.0) for (_, j), sym in ref.items()]
    return tuple(spans)


def _tracking_diagnostics(flat, ref) -> tuple[tuple[str, sp.Expr], ...]:
    """``error_<out>`` = z_i - z_i,d for every flat output, and their Euclidean norm as
    ``position_error``."""
    errors = [(f"error_{n}", flat.derivatives[i][0] - ref[i, 0])
              for i, n in enumerate(flat.output_names)]
    norm = sp.sqrt(sum(e**2 for _, e in errors))
    return (*errors, ("position_error", norm))


def extended_unicycle_tracking_law(**options) -> FeedbackLaw:
    """:func:`tracking_law` of ``flatness(extended_unicycle(), ['x', 'y'])`` (Example 3.1.1).

    Examples
    --------
    >>> law = extended_unicycle_tracking_law(v_floor=1e-3)
    >>> law.outputs, law.state_names
    (('a', 'omega'), ('x', 'y', 'v', 'theta'))
    """
    law = tracking_law(flatness(extended_unicycle(), ["x", "y"]), **options)
    theta = law.states[law.state_names.index("theta")]
    xd, yd = (law.reference[law.reference_names.index(n)] for n in ("xd_d", "yd_d"))
    off = sp.Abs(wrap_angle(theta - sp.atan2(yd, xd)))
    # heading against the reference velocity, for either driving direction: in [0, pi/2]
    return law.with_diagnostics({"heading_error": sp.Min(off, sp.pi - off)})


def kinematic_tracking_law(law: FeedbackLaw, carried: str = "v", *,
                           driving: str | None = None) -> FeedbackLaw:
    """The stateful tracker for the kinematic robot: ``carried`` becomes controller memory.

    The law computes its outputs with the carried value, then
    ``carried_next = carried + driving * dt`` and commands ``carried_next`` in place of
    ``driving`` (zero-order hold over the step ``dt``), as the course exercise does.

    Parameters
    ----------
    law : FeedbackLaw
        A law whose states include ``carried`` and whose outputs include ``driving``.
    carried : str
        The state the kinematic robot takes as an input (``'v'``).
    driving : str, optional
        The output that drives it; default the :func:`flatctl.flat.extend` naming
        (``'a'`` for ``'v'``, otherwise ``carried + '_dot'``).

    Examples
    --------
    >>> kin = kinematic_tracking_law(extended_unicycle_tracking_law(v_floor=1e-3))
    >>> kin.state_names, kin.outputs, kin.memory, kin.step
    (('x', 'y', 'theta'), ('v', 'omega'), (v,), dt)
    """
    driving = driving or ("a" if carried == "v" else f"{carried}_dot")
    if carried not in law.state_names or driving not in law.outputs:
        raise ModelError(f"kinematic_tracking_law: {law.name!r} must have the state "
                         f"{carried!r} and the output {driving!r}; it has states "
                         f"{list(law.state_names)} and outputs {list(law.outputs)}.")
    if "dt" in (*law.state_names, *law.reference_names, *law.parameter_names):
        raise ModelError(f"kinematic_tracking_law: {law.name!r} already uses the name 'dt'.")
    mem, dt = law.states[law.state_names.index(carried)], sp.Symbol("dt", positive=True)
    nxt = mem + law.exprs[law.outputs.index(driving)] * dt
    bound = next((p for p in law.parameters if p.name == f"{carried}_max"), None)
    if bound is not None:  # the commanded value obeys the state limit too
        nxt = saturate(nxt, bound)
    pairs = [(carried, nxt) if o == driving else (o, e) for o, e in zip(law.outputs, law.exprs)]
    clipped = f", clipped to [-{carried}_max, {carried}_max]" if bound is not None else ""
    note = (f"dynamic feedback: {carried} is controller memory, {carried}_next = {carried} + "
            f"{driving}*dt{clipped} and the commanded {carried} is {carried}_next (zero-order "
            f"hold over dt); start it at the reference speed direction*|(xd_d, yd_d)| at t0; "
            f"after an error the command is 0 and so is the carried {carried}")
    kept = tuple((n, e) for n, e in law.diagnostics if mem not in e.free_symbols)
    return FeedbackLaw(f"{law.name}_kinematic", tuple(s for s in law.states if s != mem),
                       law.reference, law.parameters, tuple(o for o, _ in pairs),
                       tuple(e for _, e in pairs), (*law.guards, note), (mem,), (nxt,), dt,
                       diagnostics=kept, sampling=law.sampling, edge_inputs=law.edge_inputs,
                       flat_outputs=law.flat_outputs)


def initial_speed_expr(law: FeedbackLaw) -> sp.Expr:
    """:func:`initial_speed` as an expression: ``DIRECTION * sqrt(xd_d**2 + yd_d**2)`` in
    the reference symbols of ``law`` (what generated C's ``NAME_init_from_ref`` computes).

    Examples
    --------
    >>> initial_speed_expr(kinematic_tracking_law(extended_unicycle_tracking_law()))
    direction*sqrt(xd_d**2 + yd_d**2)
    """
    names = law.reference_names
    if "xd_d" not in names or "yd_d" not in names:
        raise ModelError(f"initial_speed_expr needs the references xd_d and yd_d; {law.name!r} "
                         f"has {list(names)}.")
    xd, yd = (law.reference[names.index(n)] for n in ("xd_d", "yd_d"))
    return DIRECTION * sp.sqrt(xd**2 + yd**2)


def initial_speed(ref_row, direction: int = 1) -> float:
    """Initial carried speed: direction * |(xd_d, yd_d)| of the reference at t0.

    ``ref_row`` is (x_d, y_d, xd_d, yd_d, ...) or a mapping with 'xd_d', 'yd_d'.

    Examples
    --------
    >>> initial_speed([0.0, 0.0, 3.0, 4.0, 0.0, 0.0], direction=-1)
    -5.0
    """
    if direction not in (1, -1):
        raise ModelError(f"direction must be +1 or -1; got {direction!r}.")
    if isinstance(ref_row, Mapping):
        xd, yd = ref_row["xd_d"], ref_row["yd_d"]
    elif len(ref_row) >= 4:
        xd, yd = ref_row[2], ref_row[3]
    else:
        raise ModelError(f"initial_speed needs (x_d, y_d, xd_d, yd_d, ...); got {ref_row!r}.")
    return float(direction * math.hypot(xd, yd))
