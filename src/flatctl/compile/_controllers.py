"""The course's controllers, compiled, and the registry that rebuilds controllers by kind.

- :class:`PoseController` -- Example 3.2.1: the law (3.11) on the polar coordinates
  (3.8) of the robot in the frame of the goal pose, alpha and delta wrapped, the sinc
  guard, the final-approach rule and saturation, exactly as
  :func:`flatctl.laws.pose_feedback_law` states them.
- :class:`FlatTracker` -- Example 3.1.1: the extended unicycle (3.6) tracked with (3.4),
  output (a, omega).
- :class:`KinematicTracker` -- its stateful form for the unicycle (3.7): v is carried
  between calls (v <- v + a dt) and starts at the reference speed.

All three follow the controller protocols (:class:`~flatctl.compile.Controller`,
:class:`~flatctl.compile.StatefulController`). C is written by
:func:`flatctl.codegen.generate_c`, which rebuilds a controller from its sidecar through
:func:`controller_from_spec`: a kind -> class registry that new controller families
join with :func:`register_controller` (no module needs to know them by name).
The symbolic laws are derived once per option set and cached for the process.
"""

from __future__ import annotations

import functools
import math
import numbers
import threading
from collections.abc import Callable
from typing import Any, cast

import numpy as np

from .. import laws
from ..errors import CodegenError, ModelError
from ..flat import gains_from_pole_sets, gains_from_poles
from ._compiled_law import CompiledLaw
from ._stateful_law import StatefulCompiledLaw

__all__ = ["CONTROLLER_KINDS", "FlatTracker", "KinematicTracker", "PoseController",
           "controller_from_spec", "pose_law", "register_controller", "tracker_laws"]

_KINEMATIC_LOCK = threading.Lock()

#: kind -> ``from_spec(spec)`` of every controller :func:`controller_from_spec` rebuilds.
CONTROLLER_KINDS: dict[str, Callable[[dict], Any]] = {}


def register_controller(kind: str):
    """Class decorator: ``cls.from_spec`` rebuilds controllers whose spec has ``kind``."""
    def add(cls):
        if kind in CONTROLLER_KINDS:
            raise ModelError(f"A controller kind {kind!r} is registered already.")
        CONTROLLER_KINDS[kind] = cls.from_spec
        return cls
    return add


def controller_from_spec(spec: dict):
    """Rebuild the controller a spec (``controller.to_spec()``, a C sidecar) describes.

    Raises
    ------
    CodegenError
        A kind no registered class rebuilds (e.g. ``'law'``: pass the controller itself).
    """
    kind = spec.get("kind") if isinstance(spec, dict) else None
    build = CONTROLLER_KINDS.get(kind) if isinstance(kind, str) else None
    if build is None:
        raise CodegenError(f"A controller of kind {kind!r} ({spec.get('law')!r}) cannot be "
                           f"rebuilt from its spec; registered kinds: "
                           f"{sorted(CONTROLLER_KINDS)}. Fix: pass the compiled controller "
                           "itself (verify_c(..., controller=c)).")
    return build(spec)


@functools.cache
def pose_law(saturation: str = "clip"):
    """:func:`flatctl.laws.pose_feedback_law`, derived once per ``saturation``."""
    return laws.pose_feedback_law(saturation)


@functools.lru_cache(maxsize=32)
def tracker_laws(v_min: float, a_max: float | None = None, omega_max: float | None = None,
                 v_max: float | None = None):
    """(extended law, kinematic law) of Example 3.1.1, derived once per option set."""
    saturation = {k: v for k, v in (("a", a_max), ("omega", omega_max)) if v is not None}
    ext = laws.extended_unicycle_tracking_law(
        v_floor=v_min, saturation=saturation or None,
        state_limits={"v": v_max} if v_max is not None else None)
    return ext, laws.kinematic_tracking_law(ext)


@register_controller("pose")
class PoseController(CompiledLaw):
    """The pose controller (3.11) in the goal frame, compiled.

    Parameters
    ----------
    k1, k2, k3 : float
        Gains of (3.11), > 0.
    v_max, omega_max : float
        Limits of v (m/s) and omega (rad/s), > 0.
    goal : (x_g, y_g, theta_g)
        Default goal pose (m, m, rad); a call may pass another one.
    rho_eps : float
        Radius (m) of the final-approach ball (rotate in place to the goal heading).
    saturation : {'clip', 'scale'}
        Independent clipping (the course exercise) or curvature-preserving scaling.
    backend : {'auto', 'c', 'vm'}
        Compiled C or CasADi's VM, see :class:`~flatctl.compile.CompiledLaw`.

    Notes
    -----
    ``.function`` is ``(x, r) -> (u)`` with r the goal (x_g, y_g, theta_g).

    Examples
    --------
    >>> import numpy as np
    >>> pose = PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0)
    >>> pose(np.array([-1.0, 0.0, 0.0]))      # on the x-axis, facing the goal
    array([0.4, 0. ])
    >>> pose(np.array([0.0, 0.0, 1.0]))       # at the goal, wrong heading: turn in place
    array([ 0. , -0.8])
    """

    def __init__(self, k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0,
                 goal=(0.0, 0.0, 0.0), *, rho_eps: float = laws.POSE_RHO_EPS,
                 saturation: str = "clip", backend: str = "auto"):
        params = {"k1": k1, "k2": k2, "k3": k3, "v_max": v_max, "omega_max": omega_max,
                  "rho_eps": rho_eps}
        super().__init__(pose_law(saturation), params, reference=goal, backend=backend,
                         labels=("state", "goal"))
        self._saturation = saturation

    @property
    def goal(self) -> tuple[float, float, float]:
        """The default goal pose (x_g, y_g, theta_g)."""
        g = cast(np.ndarray, self.default_reference)
        return (float(g[0]), float(g[1]), float(g[2]))

    @property
    def saturation(self) -> str:
        return self._saturation

    def __call__(self, x, goal=None) -> np.ndarray:
        """(v, omega) for the state (x, y, theta); ``goal`` overrides the default goal.

        Raises
        ------
        InputError
            A wrong shape or a non-finite entry (named, e.g. ``state[2] (theta) is nan``).
        """
        return CompiledLaw.__call__(self, x, goal)

    def batch(self, states, goals=None) -> np.ndarray:
        """(N, 2) controls for states (N, 3); goals (N, 3), (3,) or None (the default)."""
        return super().batch(states, goals)

    def to_spec(self) -> dict:
        """What rebuilds this controller: kind, options and parameter values."""
        return {"kind": "pose", "options": {"saturation": self._saturation},
                "params": dict(self.params), "goal": list(self.goal)}

    @classmethod
    def from_spec(cls, spec: dict) -> PoseController:
        return cls(**spec["params"], goal=tuple(spec.get("goal", (0.0, 0.0, 0.0))),
                   saturation=spec["options"]["saturation"])

    def __repr__(self) -> str:
        ps = ", ".join(f"{k}={v!r}" for k, v in self.params.items())
        return f"PoseController({ps}, goal={self.goal}, saturation={self._saturation!r})"


def _pair(value, name: str) -> tuple[float, float]:
    if isinstance(value, bool):
        value = [value]  # refused below as not a real number
    try:
        arr = np.atleast_1d(np.asarray(value))
    except (TypeError, ValueError):
        arr = np.array([None])      # ragged: refused below
    if arr.dtype.kind not in "fiu" or (isinstance(value, (list, tuple)) and
                                       any(isinstance(v, (bool, np.bool_)) for v in value)):
        raise ModelError(f"{name} must be one positive number or a pair (x, y) of them; got "
                         f"{value!r}.")
    vals = arr.astype(float).ravel()
    if vals.size == 1:
        vals = np.repeat(vals, 2)
    if vals.size != 2 or not np.all(np.isfinite(vals)) or np.any(vals <= 0):
        raise ModelError(f"{name} must be one positive number or a pair (x, y) of them (the "
                         f"error dynamics (3.5) are stable only then); got {value!r}. Fix: "
                         f"e.g. {name}=(2.0, 2.0), or FlatTracker.from_poles([-1, -2]).")
    return float(vals[0]), float(vals[1])


def _positive(value) -> bool:
    """A real number (not a bool, not text) in (0, inf): ints, floats, numpy scalars."""
    return (isinstance(value, numbers.Real) and not isinstance(value, (bool, np.bool_))
            and 0 < float(value) < math.inf)


def _limit(value, name: str, unit: str) -> dict:
    """``{name: float(value)}`` for a limit, ``{}`` for None (the limit turned off)."""
    if value is None:
        return {}
    if not _positive(value):
        raise ModelError(f"{name} must be a finite number > 0 ({unit}) or None to turn the "
                         f"limit off; got {value!r}.")
    return {name: float(value)}


def _tracker_options(kp, kd, v_min, a_max, omega_max, v_max, direction) -> dict:
    """The validated parameter values of the tracker laws of Example 3.1.1, in the
    laws' parameter order (gains, v_min, a_max, omega_max, v_max)."""
    (kpx, kpy), (kdx, kdy) = _pair(kp, "kp"), _pair(kd, "kd")
    if not _positive(v_min):
        raise ModelError(f"v_min must be a finite number > 0 (the smallest |v| the law "
                         f"divides by, m/s); got {v_min!r}. Fix: e.g. v_min=1e-4.")
    if direction not in (1, -1) or isinstance(direction, bool):
        raise ModelError(f"direction must be +1 or -1; got {direction!r}.")
    return {"kp_x": kpx, "kp_y": kpy, "kd_x": kdx, "kd_y": kdy, "v_min": float(v_min),
            **_limit(a_max, "a_max", "m/s^2"), **_limit(omega_max, "omega_max", "rad/s"),
            **_limit(v_max, "v_max", "m/s")}


def _laws_for(params: dict):
    return tracker_laws(params["v_min"], params.get("a_max"), params.get("omega_max"),
                        params.get("v_max"))


def _gains_from_poles(poles) -> tuple[tuple[float, float], tuple[float, float]]:
    """((kp_x, kp_y), (kd_x, kd_y)) from one pole set or a pair of per-axis sets."""
    per_axis = len(poles) == 2 and all(np.ndim(p) == 1 for p in poles)
    if per_axis:
        (kpx, kdx), (kpy, kdy) = gains_from_pole_sets(poles, orders=[2, 2])
    else:
        kpx, kdx = kpy, kdy = gains_from_poles(poles, order=2)
    return (kpx, kpy), (kdx, kdy)


@register_controller("kinematic-tracker")
class KinematicTracker(StatefulCompiledLaw):
    """The flatness tracker of Example 3.1.1 for the kinematic unicycle (3.7), compiled.

    ``trk.step(x, ref, dt)`` with state (x, y, theta): the tracker carries v itself,
    computes a and omega with it, returns (v + a dt, omega) and keeps v + a dt for the
    next call. Before the first step (and after ``reset()``) v starts at the *reference*
    speed ``direction * |(xd_d, yd_d)|`` of that first call
    (:func:`flatctl.laws.initial_speed`), not at 0, where the law's 1/v would be largest;
    ``reset(v0)`` sets it explicitly.

    Parameters are those of :class:`FlatTracker`; the commanded v is clipped to
    [-v_max, v_max] (default :data:`flatctl.laws.TRACKER_V_MAX`) and omega to
    [-omega_max, omega_max] (default :data:`flatctl.laws.TRACKER_OMEGA_MAX`).

    After an error (a non-finite input, dt <= 0, the range rule) ``step`` raises and the
    carried v becomes 0: the stop (u = 0) that generated C commands in that case
    (:meth:`~flatctl.compile.StatefulCompiledLaw.step`).

    Examples
    --------
    >>> import numpy as np
    >>> kin = KinematicTracker(kp=2.0, kd=2.0, v_min=1e-4)
    >>> ref = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    >>> kin.step(np.array([0.0, 0.0, 0.0]), ref, 0.1)  # v starts at the reference speed 1
    array([1., 0.])
    >>> kin.v
    1.0
    """

    def __init__(self, kp, kd, v_min: float = 1e-4, *, a_max: float | None = None,
                 omega_max: float | None = laws.TRACKER_OMEGA_MAX,
                 v_max: float | None = laws.TRACKER_V_MAX, direction: int = 1,
                 backend: str = "auto"):
        params = _tracker_options(kp, kd, v_min, a_max, omega_max, v_max, direction)
        _, kin = _laws_for(params)
        super().__init__(kin, params, backend=backend, labels=("state", "ref"))
        self.direction = direction

    @classmethod
    def from_poles(cls, poles, **kw) -> KinematicTracker:
        """Gains from the desired poles of (3.5); see :meth:`FlatTracker.from_poles`."""
        kp, kd = _gains_from_poles(poles)
        return cls(kp=kp, kd=kd, **kw)

    def initial_memory(self, r) -> np.ndarray:
        """``[laws.initial_speed(r, direction)]``: direction * |(xd_d, yd_d)|."""
        return np.array([laws.initial_speed(r, self.direction)])

    def reset(self, m0=None) -> None:
        """Start the carried speed again: at the next reference speed (None) or at
        ``m0`` (a number v0, or ``[v0]``)."""
        super().reset(None if m0 is None else np.atleast_1d(m0))

    def _start_memory(self):
        """``((v0,), direction)``: the initial carried speed as an expression of the
        reference and the sign symbol (:func:`flatctl.laws.initial_speed_expr`), which
        generated C turns into ``NAME_init_from_ref(s, ref, direction)``."""
        return (laws.initial_speed_expr(self.law),), laws.DIRECTION

    @property
    def v(self) -> float | None:
        """The carried speed, or None before the first step after a reset."""
        m = self.memory
        return None if m is None else float(m[0])

    def to_spec(self) -> dict:
        return {"kind": "kinematic-tracker", "options": {"direction": self.direction},
                "params": dict(self.params)}

    @classmethod
    def from_spec(cls, spec: dict) -> KinematicTracker:
        return cls(**_tracker_kwargs(spec))


def _tracker_kwargs(spec: dict) -> dict:
    p = spec["params"]
    return {"kp": (p["kp_x"], p["kp_y"]), "kd": (p["kd_x"], p["kd_y"]), "v_min": p["v_min"],
            "a_max": p.get("a_max"), "omega_max": p.get("omega_max"),
            "v_max": p.get("v_max"), "direction": spec["options"]["direction"]}


@register_controller("tracker")
class FlatTracker(CompiledLaw):
    """The flatness tracker of Example 3.1.1 for the extended unicycle (3.6), compiled.

    ``trk(x, ref)``: state (x, y, v, theta), reference (x_d, y_d, xd_d, yd_d, xdd_d,
    ydd_d), output (a, omega). ``trk.kinematic`` is the :class:`KinematicTracker` with
    the same gains (for the unicycle 3.7; built on first use); generated C holds both
    (entry points ``NAME`` and ``NAME_step``).

    Parameters
    ----------
    kp, kd : float or (float, float)
        Position and velocity gains (k_px, k_py), (k_dx, k_dy) of Example 3.1.1, > 0.
    v_min : float
        The signed floor on v in the law's 1/v (J is singular at v = 0).
    a_max : float, optional
        Clip a to [-a_max, a_max] (m/s^2); off by default.
    omega_max : float or None
        Clip omega to [-omega_max, omega_max] (rad/s); default
        :data:`flatctl.laws.TRACKER_OMEGA_MAX` = 2, None turns it off.
    v_max : float or None
        Never drive |v| beyond v_max (m/s): a is cut to 0 where it would (and the
        kinematic form clips its commanded v); default :data:`flatctl.laws.TRACKER_V_MAX`
        = 1, None turns it off.
    direction : {+1, -1}
        Sign of the initial carried speed of the kinematic form.
    backend : {'auto', 'c', 'vm'}
        Compiled C or CasADi's VM, see :class:`~flatctl.compile.CompiledLaw`.

    Examples
    --------
    >>> import numpy as np
    >>> trk = FlatTracker(kp=(2.0, 2.0), kd=(2.0, 2.0), v_min=1e-4)
    >>> ref = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    >>> trk(np.array([0.0, 0.0, 1.0, 0.0]), ref)     # on the reference: no correction
    array([0., 0.])
    """

    def __init__(self, kp, kd, v_min: float = 1e-4, *, a_max: float | None = None,
                 omega_max: float | None = laws.TRACKER_OMEGA_MAX,
                 v_max: float | None = laws.TRACKER_V_MAX, direction: int = 1,
                 backend: str = "auto"):
        params = _tracker_options(kp, kd, v_min, a_max, omega_max, v_max, direction)
        ext, _ = _laws_for(params)
        super().__init__(ext, params, backend=backend, labels=("state", "ref"))
        self.direction = direction
        self._options = {"kp": kp, "kd": kd, "v_min": v_min, "a_max": a_max,
                         "omega_max": omega_max, "v_max": v_max, "direction": direction,
                         "backend": backend}
        self._kinematic: KinematicTracker | None = None

    @classmethod
    def from_poles(cls, poles, **kw) -> FlatTracker:
        """Gains from the desired poles of the error dynamics (3.5), both axes alike, or
        per axis from a pair of pole sets ``[[x poles], [y poles]]``.

        Examples
        --------
        >>> trk = FlatTracker.from_poles([-1, -2])
        >>> trk.params["kp_x"], trk.params["kd_x"]
        (2.0, 3.0)
        """
        kp, kd = _gains_from_poles(poles)
        return cls(kp=kp, kd=kd, **kw)

    @property
    def kinematic(self) -> KinematicTracker:
        """The stateful kinematic form with the same gains (one object, built once)."""
        if self._kinematic is None:
            with _KINEMATIC_LOCK:           # one object, also when threads ask at once
                if self._kinematic is None:
                    self._kinematic = KinematicTracker(**self._options)
        return self._kinematic

    def copy(self) -> FlatTracker:
        """An independent tracker (see :meth:`CompiledLaw.copy`), with its own kinematic
        form (a copy of this one's, with its memory, when it was built)."""
        new = cast(FlatTracker, super().copy())
        new._kinematic = None if self._kinematic is None else self._kinematic.copy()
        return new

    # a tracker has no default reference: ``ref`` is required, unlike in CompiledLaw
    def __call__(self, x, ref) -> np.ndarray:  # type: ignore[override]
        """(a, omega) for the state (x, y, v, theta) and the reference row ``ref``."""
        return CompiledLaw.__call__(self, x, ref)

    def batch(self, states, refs) -> np.ndarray:  # type: ignore[override]
        """(N, 2) controls (a, omega) for states (N, 4) and references (N, 6) or (6,)."""
        return super().batch(states, refs)

    def c_entries(self):
        """The static tracker as ``NAME`` and its kinematic form as ``NAME_step``."""
        return (*CompiledLaw.c_entries(self), *self.kinematic.c_entries())

    def to_spec(self) -> dict:
        return {"kind": "tracker", "options": {"direction": self.direction},
                "params": dict(self.params)}

    @classmethod
    def from_spec(cls, spec: dict) -> FlatTracker:
        return cls(**_tracker_kwargs(spec))

    def __repr__(self) -> str:
        p = self.params
        extra = "".join(f", {k}={p.get(k)!r}" for k in ("a_max", "omega_max", "v_max"))
        return (f"FlatTracker(kp=({p['kp_x']!r}, {p['kp_y']!r}), kd=({p['kd_x']!r}, "
                f"{p['kd_y']!r}), v_min={p['v_min']!r}{extra})")
