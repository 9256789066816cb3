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

from dataclasses import dataclass, replace

import sympy as sp

from .coordinates import goal_frame_map, polar_coordinates
from .errors import ModelError
from .functions import guard_removable, saturate, wrap_angle
from .system import System

__all__ = [
    "FeedbackLaw",
    "POSE_RHO_EPS",
    "pose_system",
    "pose_lyapunov",
    "pose_law",
    "pose_feedback_law",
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
    xe, ye, the = goal_frame_map(x, y, th, (xg, yg, thg))
    alpha = wrap_angle(sp.atan2(ye, xe) - the + sp.pi)
    polar_values = {"rho": sp.sqrt(xe**2 + ye**2), "alpha": alpha,
                    "delta": wrap_angle(alpha + the)}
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
