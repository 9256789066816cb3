"""The course's controllers, compiled: pose (3.11) and the flatness tracker (Example 3.1.1).

- :class:`PoseController` -- Example 3.2.1: the law (3.11) on the polar coordinates
  (3.8) of the robot in the frame of the goal pose, alpha and delta wrapped, the sinc
  guard, the final-approach rule and saturation, exactly as
  :func:`flatctl.laws.pose_feedback_law` states them.
- :class:`FlatTracker` -- Example 3.1.1: the extended unicycle (3.6) tracked with (3.4),
  output (a, omega); and its stateful kinematic form (v carried between calls,
  v <- v + a dt) for the unicycle (3.7).

Both follow the compiled-controller protocol of :mod:`flatctl.compiled` (``.law``,
``.params``, ``.function``) and write C with :meth:`generate_c` (:mod:`flatctl.codegen`).
The symbolic laws are derived once per option set and cached for the process.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import gains as _gains
from . import laws
from .compiled import CompiledLaw
from .errors import ModelError

__all__ = ["FlatTracker", "PoseController", "pose_law", "tracker_laws"]


@functools.cache
def pose_law(saturation: str = "clip"):
    """:func:`flatctl.laws.pose_feedback_law`, derived once per ``saturation``."""
    return laws.pose_feedback_law(saturation)


@functools.lru_cache(maxsize=32)
def tracker_laws(v_min: float, a_max: float | None = None, omega_max: float | None = None):
    """(extended law, kinematic law) of Example 3.1.1, derived once per option set."""
    saturation = {k: v for k, v in (("a", a_max), ("omega", omega_max)) if v is not None}
    ext = laws.extended_unicycle_tracking_law(v_floor=v_min, saturation=saturation or None)
    return ext, laws.kinematic_tracking_law(ext)


def _generate(controller, directory, name, force):
    from .codegen import generate_c
    return generate_c(controller, directory, name=name, force=force)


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
        Compiled C or CasADi's VM, see :class:`~flatctl.compiled.CompiledLaw`.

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
        return tuple(float(v) for v in self._default)

    @property
    def saturation(self) -> str:
        return self._saturation

    def __call__(self, x, goal=None) -> np.ndarray:
        """(v, omega) for the state (x, y, theta); ``goal`` overrides the default goal.

        Raises
        ------
        ValueError
            A wrong shape or a non-finite entry (named, e.g. ``state[2] (theta) is nan``).
        """
        try:  # the fast path, inlined: shape check, copy, one compiled call, flag
            if x.shape != (3,):
                x = self._vector(x, 0)
        except AttributeError:
            x = self._vector(x, 0)
        self._x[...] = x
        if goal is None:
            self._run_default()
        else:
            try:
                if goal.shape != (3,):
                    goal = self._vector(goal, 1)
            except AttributeError:
                goal = self._vector(goal, 1)
            self._r[...] = goal
            self._run_given()
        if self._flag_view[0] != 0.0:
            self._raise_nonfinite(goal is None)
        return self._u.copy()

    def batch(self, states, goals=None) -> np.ndarray:
        """(N, 2) controls for states (N, 3); goals (N, 3), (3,) or None (the default)."""
        return super().batch(states, goals)

    def generate_c(self, directory, name: str = "pose_controller", force: bool = False):
        """Write ``NAME.c``, ``NAME.h``, ``NAME.json``; see :func:`flatctl.codegen.generate_c`."""
        return _generate(self, directory, name, force)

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
    vals = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    if vals.size == 1:
        vals = np.repeat(vals, 2)
    if vals.size != 2 or not np.all(np.isfinite(vals)) or np.any(vals <= 0):
        raise ModelError(f"{name} must be one positive number or a pair (x, y) of them (the "
                         f"error dynamics (3.5) are stable only then); got {value!r}. Fix: "
                         f"e.g. {name}=(2.0, 2.0), or FlatTracker.from_poles([-1, -2]).")
    return float(vals[0]), float(vals[1])


class _KinematicTracker(CompiledLaw):
    """The stateful kinematic tracker; its memory v starts from the reference speed."""

    def __init__(self, law, params, direction, backend):
        super().__init__(law, params, backend=backend, labels=("state", "ref"))
        self.direction = direction

    def initial_memory(self, r) -> np.ndarray:
        """``[laws.initial_speed(r, direction)]``: direction * |(xd_d, yd_d)|."""
        return np.array([laws.initial_speed(r, self.direction)])


class FlatTracker(CompiledLaw):
    """The flatness tracker of Example 3.1.1, compiled; also its kinematic form.

    ``trk(x, ref)`` is the law of the extended unicycle (3.6): state (x, y, v, theta),
    reference (x_d, y_d, xd_d, yd_d, xdd_d, ydd_d), output (a, omega).
    ``trk.step(x, ref, dt)`` is the kinematic form for the unicycle (3.7): state
    (x, y, theta); the tracker carries v itself, computes a and omega with it, returns
    (v + a dt, omega) and keeps v + a dt for the next call. Before the first step (and
    after ``reset()``) v starts at the *reference* speed ``direction * |(xd_d, yd_d)|``
    of that first call (:func:`flatctl.laws.initial_speed`), not at 0, where the law's
    1/v would be largest; ``reset(v0)`` sets it explicitly.

    ``trk.law``, ``trk.params`` and ``trk.function`` (``(x, r) -> (u)``) are those of the
    extended law; ``trk.kinematic`` is the stateful form as a compiled law of its own
    (its ``.function`` is ``(x, r, m, dt) -> (u, m_next)``).

    Parameters
    ----------
    kp, kd : float or (float, float)
        Position and velocity gains (k_px, k_py), (k_dx, k_dy) of Example 3.1.1, > 0.
    v_min : float
        The signed floor on v in the law's 1/v (J is singular at v = 0).
    a_max, omega_max : float, optional
        Clip a and omega to these limits.
    direction : {+1, -1}
        Sign of the initial carried speed (driving forwards or backwards).
    backend : {'auto', 'c', 'vm'}
        Compiled C or CasADi's VM, see :class:`~flatctl.compiled.CompiledLaw`.

    Examples
    --------
    >>> import numpy as np
    >>> trk = FlatTracker(kp=(2.0, 2.0), kd=(2.0, 2.0), v_min=1e-4)
    >>> ref = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    >>> trk(np.array([0.0, 0.0, 1.0, 0.0]), ref)     # on the reference: no correction
    array([0., 0.])
    >>> trk.step(np.array([0.0, 0.0, 0.0]), ref, 0.1)  # v starts at the reference speed 1
    array([1., 0.])
    """

    def __init__(self, kp, kd, v_min: float = 1e-4, *, a_max: float | None = None,
                 omega_max: float | None = None, direction: int = 1, backend: str = "auto"):
        (kpx, kpy), (kdx, kdy) = _pair(kp, "kp"), _pair(kd, "kd")
        if not (isinstance(v_min, (int, float)) and 0 < v_min < math.inf):
            raise ModelError(f"v_min must be a finite number > 0 (the smallest |v| the law "
                             f"divides by, m/s); got {v_min!r}. Fix: e.g. v_min=1e-4.")
        if direction not in (1, -1):
            raise ModelError(f"direction must be +1 or -1; got {direction!r}.")
        ext, kin = tracker_laws(float(v_min), a_max, omega_max)
        params = {"kp_x": kpx, "kp_y": kpy, "kd_x": kdx, "kd_y": kdy, "v_min": v_min,
                  **({"a_max": a_max} if a_max is not None else {}),
                  **({"omega_max": omega_max} if omega_max is not None else {})}
        super().__init__(ext, params, backend=backend, labels=("state", "ref"))
        self.kinematic = _KinematicTracker(kin, params, direction, backend)
        self.step = self.kinematic.step  # skips one Python call on the fast path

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
        per_axis = len(poles) == 2 and all(np.ndim(p) == 1 for p in poles)
        if per_axis:
            (kpx, kdx), (kpy, kdy) = _gains.gains_from_pole_sets(poles, orders=[2, 2])
        else:
            kpx, kdx = kpy, kdy = _gains.gains_from_poles(poles, order=2)
        return cls(kp=(kpx, kpy), kd=(kdx, kdy), **kw)

    def __call__(self, x, ref) -> np.ndarray:
        """(a, omega) for the state (x, y, v, theta) and the reference row ``ref``."""
        try:  # the fast path, inlined
            if x.shape != (4,):
                x = self._vector(x, 0)
            if ref.shape != (6,):
                ref = self._vector(ref, 1)
        except AttributeError:
            x, ref = self._vector(x, 0), self._vector(ref, 1)
        self._x[...] = x
        self._r[...] = ref
        self._run_given()
        if self._flag_view[0] != 0.0:
            self._raise_nonfinite(False)
        return self._u.copy()

    def batch(self, states, refs) -> np.ndarray:
        """(N, 2) controls (a, omega) for states (N, 4) and references (N, 6) or (6,)."""
        return super().batch(states, refs)

    def step(self, x, ref, dt: float) -> np.ndarray:
        """(v, omega) of the kinematic form for the state (x, y, theta); v is carried."""
        return self.kinematic.step(x, ref, dt)

    def reset(self, v0: float | None = None) -> None:
        """Start the carried speed again: at the next reference speed (None) or at v0."""
        self.kinematic.reset(None if v0 is None else [v0])

    @property
    def v(self) -> float | None:
        """The carried speed, or None before the first step after a reset."""
        m = self.kinematic.memory
        return None if m is None else float(m[0])

    def generate_c(self, directory, name: str = "tracker", force: bool = False):
        """Write ``NAME.c`` (entry points NAME and NAME_step), ``NAME.h``, ``NAME.json``."""
        return _generate(self, directory, name, force)

    def codegen_entries(self):
        return (("", self), ("_step", self.kinematic))

    def to_spec(self) -> dict:
        return {"kind": "tracker", "options": {"direction": self.kinematic.direction},
                "params": dict(self.params)}

    @classmethod
    def from_spec(cls, spec: dict) -> FlatTracker:
        p = spec["params"]
        return cls(kp=(p["kp_x"], p["kp_y"]), kd=(p["kd_x"], p["kd_y"]), v_min=p["v_min"],
                   a_max=p.get("a_max"), omega_max=p.get("omega_max"),
                   direction=spec["options"]["direction"])

    def __repr__(self) -> str:
        p = self.params
        extra = "".join(f", {k}={p[k]!r}" for k in ("a_max", "omega_max") if k in p)
        return (f"FlatTracker(kp=({p['kp_x']!r}, {p['kp_y']!r}), kd=({p['kd_x']!r}, "
                f"{p['kd_y']!r}), v_min={p['v_min']!r}{extra})")
