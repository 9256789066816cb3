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

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace

import sympy as sp

from .coordinates import goal_frame_map, polar_coordinates
from .errors import ModelError, NotFlatError
from .flatness import flatness
from .functions import guard_removable, saturate, signed_floor, wrap_angle
from .models import extended_unicycle
from .system import System

__all__ = [
    "POSE_RHO_EPS",
    "FeedbackLaw",
    "extended_unicycle_tracking_law",
    "initial_speed",
    "kinematic_tracking_law",
    "pose_feedback_law",
    "pose_polar_map",
    "pose_law",
    "pose_lyapunov",
    "pose_system",
    "tracking_law",
]

#: Radius (m) of the final-approach ball of :func:`pose_feedback_law`. Inside it the
#: robot only turns to the goal heading. Under (3.11) rho' = -k1 rho cos(alpha)^2 <= 0,
#: so a robot never leaves the ball once inside; 1e-4 m is ten times below the 1e-3 m
#: position tolerance used to call a pose run converged.
POSE_RHO_EPS = 1e-4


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


# ---- pose stabilization (3.9)-(3.11) ----
def pose_system(sys: System | None = None) -> System:
    """The polar system (3.9) with the positive gains k1, k2, k3 of (3.11) declared.

    ``sys`` is a system with states x, y, theta (default: the unicycle (3.7)); the
    polar dynamics are derived by :func:`flatctl.coordinates.polar_coordinates`.
    """
    polar = polar_coordinates(sys)
    gains = System.create(polar.name, polar.states, polar.inputs, list(polar.f),
                          [*polar.parameters, "k1", "k2", "k3"], positive=["k1", "k2", "k3"])
    return replace(gains, notes=polar.notes + ("gains k1, k2, k3 > 0 of (3.11) declared",))


def pose_lyapunov(polar: System) -> sp.Expr:
    """The candidate (3.10): V = rho^2/2 + (alpha^2 + k3 delta^2)/2."""
    rho, alpha, delta, k3 = (polar[n] for n in ("rho", "alpha", "delta", "k3"))
    return rho**2 / 2 + (alpha**2 + k3 * delta**2) / 2


def pose_law(polar: System) -> dict[sp.Symbol, sp.Expr]:
    """The law (3.11) as written in the book (with its removable singularity at alpha = 0).

    v = k1 rho cos(alpha), omega = k2 alpha + k1 sin(alpha) cos(alpha)/alpha (alpha + k3 delta).
    """
    rho, alpha, delta = (polar[n] for n in ("rho", "alpha", "delta"))
    k1, k2, k3 = (polar[n] for n in ("k1", "k2", "k3"))
    v = k1 * rho * sp.cos(alpha)
    omega = k2 * alpha + k1 * sp.sin(alpha) * sp.cos(alpha) / alpha * (alpha + k3 * delta)
    return polar.law({"v": v, "omega": omega})


def pose_polar_map(pose, goal) -> dict[str, sp.Expr]:
    """(3.8) of ``pose`` = (x, y, theta) seen from ``goal``, as the compiled law uses it:
    ``{"rho": ..., "alpha": ..., "delta": ...}`` with alpha and delta wrapped to (-pi, pi].
    """
    xe, ye, the = goal_frame_map(*pose, goal)
    alpha = wrap_angle(sp.atan2(ye, xe) - the + sp.pi)
    return {"rho": sp.sqrt(xe**2 + ye**2), "alpha": alpha, "delta": wrap_angle(alpha + the)}


def pose_feedback_law(saturation: str = "clip") -> FeedbackLaw:
    """The complete pose controller: (3.11) in the goal frame, as compiled to code.

    1. Goal frame (:func:`flatctl.coordinates.goal_frame_map`), then polar coordinates
       (3.8) with alpha and delta wrapped to (-pi, pi] (tie: -pi -> +pi).
    2. (3.11) with sin(alpha)/alpha as the guarded ``sinc(alpha)``.
    3. Final approach: where rho < rho_eps the robot turns in place,
       v = 0, omega = -k2 wrap(theta - theta_g) (exponential heading convergence at rate
       k2); elsewhere (3.11) acts unchanged. Needed because at rho = 0, (3.11) gives
       v = 0 and settles at a wrong heading.
    4. Saturation: ``"clip"`` clips v and omega independently (the course exercise);
       ``"scale"`` divides both by max(1, |v|/v_max, |omega|/omega_max), which keeps the
       curvature omega/v.

    Returns
    -------
    FeedbackLaw
        states (x, y, theta), reference (x_g, y_g, theta_g), parameters
        (k1, k2, k3, v_max, omega_max, rho_eps), outputs (v, omega).
    """
    if saturation not in ("clip", "scale"):
        raise ModelError(f"saturation must be 'clip' or 'scale'; got {saturation!r}.")
    x, y, th, xg, yg, thg = sp.symbols("x y theta x_g y_g theta_g", real=True)
    k1, k2, k3, v_max, w_max, eps = sp.symbols("k1 k2 k3 v_max omega_max rho_eps",
                                               positive=True)
    polar_values = pose_polar_map((x, y, th), (xg, yg, thg))
    polar = pose_system()
    swap = {polar[n]: e for n, e in polar_values.items()}
    swap.update({polar["k1"]: k1, polar["k2"]: k2, polar["k3"]: k3})
    law = {u.name: guard_removable(e.xreplace(swap)) for u, e in pose_law(polar).items()}
    far = polar_values["rho"] >= eps
    v = sp.Piecewise((law["v"], far), (0, True))
    w = sp.Piecewise((law["omega"], far), (-k2 * wrap_angle(th - thg), True))
    if saturation == "clip":
        v, w = saturate(v, v_max), saturate(w, w_max)
        sat_note = "v and omega clipped independently to [-v_max, v_max], [-omega_max, omega_max]"
    else:
        scale = 1 / sp.Max(1, sp.Abs(v) / v_max, sp.Abs(w) / w_max)
        v, w = v * scale, w * scale
        sat_note = "v and omega scaled by 1/max(1, |v|/v_max, |omega|/omega_max) (keeps omega/v)"
    guards = (
        "goal frame: position rotated by R(theta_g)^T, heading theta - theta_g",
        "alpha, delta wrapped to (-pi, pi], -pi -> +pi",
        "sin(alpha)/alpha evaluated as sinc(alpha) (1 at alpha = 0)",
        "final approach: rho < rho_eps -> v = 0, omega = -k2*wrap(theta - theta_g)",
        sat_note,
    )
    return FeedbackLaw("pose", (x, y, th), (xg, yg, thg), (k1, k2, k3, v_max, w_max, eps),
                       ("v", "omega"), (v, w), guards)


# ---- flatness-based tracking (3.2), (3.4) ----
# u = J^-1 (w - b),  w_i = z_{i,d}^(r_i) - sum_j k_{i,j} (z_i^(j) - z_{i,d}^(j))   (3.4)
# makes the error obey e^(r) + sum_j K_j e^(j) = 0 (3.5). Example 3.1.1 is the extended
# unicycle with z = (x, y): a = cos(theta) w1 + sin(theta) w2,
# omega = (-sin(theta) w1 + cos(theta) w2) / v.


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


def tracking_law(flat, *, v_floor: float | None = None,
                 saturation: dict[str, float] | None = None,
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
    name : str

    Raises
    ------
    NotFlatError
        When J is not square.
    ModelError
        Bad v_floor or saturation.

    Examples
    --------
    >>> from flatctl.flatness import flatness
    >>> from flatctl.models import extended_unicycle
    >>> law = tracking_law(flatness(extended_unicycle(), ["x", "y"]))
    >>> law.reference_names
    ('x_d', 'y_d', 'xd_d', 'yd_d', 'xdd_d', 'ydd_d')
    >>> law.parameter_names
    ('kp_x', 'kp_y', 'kd_x', 'kd_y')
    """
    sys = flat.system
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
    if v_min is not None and not any("signed floor" in g for g in guards):
        guards.append(f"v_min unused: no denominator of J^-1 vanishes on the singular set "
                      f"{flat.singular_set}")
    params = (*gains.values(), *sys.parameters, *([v_min] if v_min is not None else []),
              *limits)
    return FeedbackLaw(name, sys.states, tuple(ref.values()), params, sys.input_names,
                       tuple(exprs), tuple(guards))


def extended_unicycle_tracking_law(**options) -> FeedbackLaw:
    """:func:`tracking_law` of ``flatness(extended_unicycle(), ['x', 'y'])`` (Example 3.1.1).

    Examples
    --------
    >>> law = extended_unicycle_tracking_law(v_floor=1e-3)
    >>> law.outputs, law.state_names
    (('a', 'omega'), ('x', 'y', 'v', 'theta'))
    """
    return tracking_law(flatness(extended_unicycle(), ["x", "y"]), **options)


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
        The output that drives it; default the :func:`flatctl.flatness.extend` naming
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
    pairs = [(carried, nxt) if o == driving else (o, e) for o, e in zip(law.outputs, law.exprs)]
    note = (f"dynamic feedback: {carried} is controller memory, {carried}_next = {carried} + "
            f"{driving}*dt and the commanded {carried} is {carried}_next (zero-order hold over "
            f"dt); start it with initial_speed(reference at t0)")
    return FeedbackLaw(f"{law.name}_kinematic", tuple(s for s in law.states if s != mem),
                       law.reference, law.parameters, tuple(o for o, _ in pairs),
                       tuple(e for _, e in pairs), (*law.guards, note), (mem,), (nxt,), dt)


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
