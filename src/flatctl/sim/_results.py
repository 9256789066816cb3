"""Results of :mod:`flatctl.sim` and the convergence test of a run.

- :class:`SimulationResult` — one rollout: time, states, commanded and applied inputs,
  the law's diagnostics along the run (V (3.10) of a pose run), the reference and the
  tracking error of a tracking run.
- :class:`MonteCarloResult` — many rollouts from many initial states: final states,
  final errors, the ``converged`` mask and the worst case.

Layout: python-control's (``control.TimeResponseData``): one column per time point,
``time`` (nt,), ``states`` (nx, nt), ``inputs`` (nu, nt); Monte Carlo trajectories
(runs, nx, nt). ``to_control()`` hands a result to python-control.
- :func:`pose_errors`, :func:`converged` — position error, wrapped heading error, and the
  convergence test (:data:`CONVERGED_POSITION`, :data:`CONVERGED_HEADING`).
"""

from __future__ import annotations

import math
from types import MappingProxyType
from collections.abc import Mapping
from dataclasses import dataclass, field, fields

import numpy as np

from ..errors import InputError
from ..symbolic import html_table, np_wrap_angle, short

__all__ = ["CONVERGED_HEADING", "CONVERGED_POSITION", "MonteCarloResult", "SimulationResult",
           "converged", "pose_errors"]

#: A pose run has converged when the final position is within this distance (m) of the
#: goal: ten times the final-approach radius POSE_RHO_EPS = 1e-4 m of the pose law.
CONVERGED_POSITION = 1e-3
#: ... and the final heading within this angle (rad) of the goal heading (about 0.6 deg).
CONVERGED_HEADING = 1e-2


def pose_errors(states, goal, state_names=("x", "y", "theta")) -> tuple[np.ndarray, np.ndarray]:
    """Position error |p - p_g| and wrapped heading error |wrap(theta - theta_g)|.

    Parameters
    ----------
    states : array_like, shape (..., nx)
        One state per row, with ``state_names`` naming the columns (rows as in
        ``MonteCarloResult.final_states``; for a run's (nx, nt) ``states``, pass ``.T``).
    goal : array_like, shape (3,) or (..., 3)
        (x_g, y_g, theta_g).
    state_names : sequence of str
        Must contain ``x``, ``y`` and ``theta``.

    Returns
    -------
    position, heading : ndarray
        Shape ``states.shape[:-1]``; heading in [0, pi].

    Examples
    --------
    >>> p, h = pose_errors([[3.0, 4.0, 7.0]], [0.0, 0.0, 0.5])
    >>> float(p[0]), round(float(h[0]), 6)
    (5.0, 0.216815)
    """
    s, g = np.asarray(states, dtype=float), np.asarray(goal, dtype=float)
    ix, iy, ith = (list(state_names).index(n) for n in ("x", "y", "theta"))
    position = np.hypot(s[..., ix] - g[..., 0], s[..., iy] - g[..., 1])
    heading = np.abs(np_wrap_angle(s[..., ith] - g[..., 2]))
    return position, heading


def converged(position_error, heading_error, position_tol: float = CONVERGED_POSITION,
              heading_tol: float = CONVERGED_HEADING) -> np.ndarray:
    """Mask of runs within ``position_tol`` (m) and ``heading_tol`` (rad).

    A NaN position error (undefined) is not converged; a NaN heading error means the
    law defines none (a tracker of outputs without a heading) and is not tested.

    Examples
    --------
    >>> converged([1e-4, 1e-4, 2e-3, 1e-4, np.nan], [1e-3, 0.1, 0.0, np.nan, 0.0]).tolist()
    [True, False, False, True, False]
    """
    p, h = np.asarray(position_error, dtype=float), np.asarray(heading_error, dtype=float)
    return (p < position_tol) & ((h < heading_tol) | np.isnan(h))


def _freeze(obj, name: str, ndim: int | None = None) -> None:
    value = getattr(obj, name)
    if value is None:
        return
    arr = np.array(value, dtype=float if name != "converged" else bool, order="C")
    if ndim is not None and arr.ndim != ndim:
        raise InputError(f"{type(obj).__name__}.{name} must be {ndim}-D; got {arr.shape}.")
    arr.setflags(write=False)
    object.__setattr__(obj, name, arr)


def _number(value) -> float | None:
    """JSON-safe float: NaN (an undefined error) becomes None."""
    return None if value is None or not math.isfinite(value) else float(value)


def _time_response(time, states, inputs, state_names, input_names, sysname: str, title: str,
                   trace_labels=None):
    """``control.TimeResponseData`` with the states as outputs and states (one trace, or
    several when the arrays carry a trace axis: (n, traces, nt))."""
    import control

    return control.TimeResponseData(
        time, states, states=states, inputs=inputs, output_labels=list(state_names),
        state_labels=list(state_names), input_labels=list(input_names), title=title,
        sysname=sysname, multi_trace=trace_labels is not None, trace_labels=trace_labels)


def _shape_error(cls: str, name: str, shape, got) -> InputError:
    return InputError(f"{cls}.{name} must have shape {shape} (python-control's layout: one "
                      f"row per signal, one column per time point); got {got}. Fix: transpose "
                      f"time-major arrays (.T), and repeat the last input in the last column.")


@dataclass(frozen=True, eq=False, repr=False)
class SimulationResult:
    """One sampled-data rollout (zero-order hold over ``dt``, RK4 plant).

    Arrays follow python-control's layout (``control.TimeResponseData``): one row per
    signal, one column per time point t_k = k dt, k = 0..n (nt = n + 1 columns).

    Attributes
    ----------
    system, controller : str
        Names of the plant and of the law (``"open-loop"`` when u = u_d).
    time : ndarray, shape (nt,)
        t_k = k dt; the last one is tf rounded down to a whole number of steps.
    states : ndarray, shape (nx, nt)
        Column k is x(t_k).
    inputs : ndarray, shape (nu, nt)
        Column k is the commanded u_k (the controller's output, after its own
        saturation), held on [t_k, t_k+1). Nothing is held after tf: the last column
        repeats u_n-1, as in :class:`~flatctl.planning.Trajectory`, so that every array
        has one column per time point.
    applied : ndarray, shape (nu, nt)
        What the plant received: ``inputs`` + noise w_k, held on [t_k, t_k+1); the last
        column repeats the last applied input likewise.
    state_names, input_names : tuple of str
    memory : ndarray, shape (nm, nt), or None
        The controller memory m_k of a stateful law (e.g. the carried speed v).
    V : ndarray, shape (nt,), or None
        Pose runs: (3.10) at the goal-frame polar state with the controller's k3.
    goal : ndarray, shape (3,), or None
        Pose runs: the goal (x_g, y_g, theta_g) at tf.
    reference : ndarray, shape (nr, nt), or None
        Tracking runs: the reference at every t_k (one row per reference symbol).
    reference_names : tuple of str
        Names of the ``reference`` rows: the law's reference symbols (``x_d``, ``y_d``,
        ``xd_d``, ...), or the reference trajectory's states in open loop.
    tracking_error : ndarray, shape (k, nt), or None
        Tracking runs: each output minus its reference (rows ``error_names``; for the
        extended unicycle (x - x_d, y - y_d)).
    final_position_error, final_heading_error : float
        At tf, w.r.t. the goal (pose) or the reference (tracking; heading of the reference
        state, or of its velocity); NaN when undefined.
    rms_error : float or None
        Tracking runs: sqrt(mean_k |p_k - p_d,k|^2) over all nt times.
    dt : float
    noise_std : ndarray, shape (nu,)
    seed : int or None
    sim_seconds : float
        Wall time of the compiled rollout alone.
    build_seconds : float
        Time spent building (or fetching from the cache) the compiled rollout.
    backend : {"c", "vm"}
    diagnostics : dict of str -> ndarray (nt,)
        Every diagnostic of the law along the run (``V``, ``position_error``, ...).
    error_names : tuple of str
        Names of the tracking error rows (``error_x``, ``error_y``, ...).
    units : mapping of str to str
        The plant's units (``System.units``: ``{"x": "m", "kappa": "1/m"}``), read-only;
        the plots label states, inputs and errors with them.
    fallbacks : int
        Steps on which the controller applied its documented fallback instead of its
        designed command (an MPC whose QP was not solved); 0 for a controller that never
        falls back (:func:`flatctl.compile.fallback_index`).
    first_fallback_time : float or None
        t_k of the first such step (the command held on [t_k, t_k+1)), None when none.

    Examples
    --------
    >>> import numpy as np
    >>> res = SimulationResult("unicycle", "pose", np.arange(3.0), np.zeros((3, 3)),
    ...                        np.zeros((2, 3)), np.zeros((2, 3)), ("x", "y", "theta"),
    ...                        ("v", "omega"), dt=1.0)
    >>> res.steps, res.tf, res.final_state.tolist()
    (2, 2.0, [0.0, 0.0, 0.0])
    >>> print(repr(res)[:53])
    SimulationResult('pose' on 'unicycle', 2 steps of 1 s
    """

    system: str
    controller: str
    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    applied: np.ndarray
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    memory: np.ndarray | None = None
    V: np.ndarray | None = None
    goal: np.ndarray | None = None
    reference: np.ndarray | None = None
    tracking_error: np.ndarray | None = None
    final_position_error: float = float("nan")
    final_heading_error: float = float("nan")
    rms_error: float | None = None
    dt: float = float("nan")
    noise_std: np.ndarray = field(default_factory=lambda: np.zeros(0))
    seed: int | None = None
    sim_seconds: float = 0.0
    build_seconds: float = 0.0
    backend: str = "vm"
    diagnostics: Mapping[str, np.ndarray] = field(default_factory=dict)
    error_names: tuple[str, ...] = ()
    units: Mapping[str, str] = field(default_factory=dict)
    reference_names: tuple[str, ...] = ()
    fallbacks: int = 0
    first_fallback_time: float | None = None

    def __post_init__(self):
        object.__setattr__(self, "units", MappingProxyType(dict(self.units)))
        frozen = {}
        for key, values in dict(self.diagnostics).items():
            frozen[key] = np.array(values, dtype=float)
            frozen[key].setflags(write=False)
        object.__setattr__(self, "diagnostics", MappingProxyType(frozen))
        for name, ndim in (("time", 1), ("states", 2), ("inputs", 2), ("applied", 2),
                           ("memory", 2), ("V", 1), ("goal", 1), ("reference", 2),
                           ("tracking_error", 2), ("noise_std", 1)):
            _freeze(self, name, ndim)
        nt = self.time.size
        shapes = {"states": (len(self.state_names), nt), "inputs": (len(self.input_names), nt),
                  "applied": (len(self.input_names), nt), "V": (nt,),
                  "tracking_error": (len(self.error_names), nt)}
        shapes |= dict.fromkeys(self.diagnostics, (nt,))
        for name, shape in shapes.items():
            value = self.diagnostics[name] if name in self.diagnostics else getattr(self, name)
            if value is not None and value.shape != shape:
                raise _shape_error("SimulationResult", name, shape, value.shape)
        for name in ("memory", "reference"):
            value = getattr(self, name)
            if value is not None and value.shape[1] != nt:
                raise _shape_error("SimulationResult", name, (value.shape[0], nt), value.shape)
        if self.reference_names and (self.reference is None or
                                     len(self.reference_names) != self.reference.shape[0]):
            rows = None if self.reference is None else self.reference.shape[0]
            raise InputError(f"SimulationResult.reference_names names "
                             f"{len(self.reference_names)} rows but the reference has {rows}. "
                             "Fix: one name per reference row (or none).")

    @property
    def steps(self) -> int:
        """The number of steps n (= nt - 1)."""
        return self.time.size - 1

    @property
    def tf(self) -> float:
        return float(self.time[-1])

    @property
    def final_state(self) -> np.ndarray:
        """x(tf), shape (nx,)."""
        return self.states[:, -1]

    @property
    def final_error(self) -> np.ndarray | None:
        """Tracking runs: the tracking error at tf (one entry per ``error_names``)."""
        return None if self.tracking_error is None else self.tracking_error[:, -1]

    @property
    def converged(self) -> bool | None:
        """Whether the run ended within :data:`CONVERGED_POSITION` of its goal or reference
        (and within :data:`CONVERGED_HEADING` where the law defines a heading error), as
        :func:`converged` tests Monte Carlo runs; None when the law defines no final
        error (``final_position_error`` is NaN).

        Examples
        --------
        >>> import numpy as np
        >>> res = SimulationResult("unicycle", "pose", np.arange(2.0), np.zeros((3, 2)),
        ...                        np.zeros((2, 2)), np.zeros((2, 2)), ("x", "y", "theta"),
        ...                        ("v", "omega"), final_position_error=1e-4,
        ...                        final_heading_error=0.05)
        >>> res.converged
        False
        """
        if not math.isfinite(self.final_position_error):
            return None
        return bool(converged(self.final_position_error, self.final_heading_error))

    def to_control(self):
        """The run as ``control.TimeResponseData``: time, the states as outputs and
        states, the commanded inputs as inputs, labelled by name.

        Examples
        --------
        >>> import numpy as np
        >>> res = SimulationResult("unicycle", "pose", np.arange(3.0), np.ones((3, 3)),
        ...                        np.zeros((2, 3)), np.zeros((2, 3)), ("x", "y", "theta"),
        ...                        ("v", "omega"))
        >>> data = res.to_control()
        >>> data.states.shape, data.inputs.shape, data.state_labels
        ((3, 3), (2, 3), ['x', 'y', 'theta'])
        """
        return _time_response(self.time, self.states, self.inputs, self.state_names,
                              self.input_names, self.system,
                              f"{self.controller} on {self.system}")

    def to_json(self) -> dict:
        """``final_state``, ``final_position_error``, ``final_heading_error``,
        ``converged`` (:attr:`converged`: true, false or null), ``steps``,
        ``sim_seconds``, ``fallbacks`` and ``first_fallback_time``; tracking runs add
        ``rms_error`` and ``final_error``."""
        out = {"final_state": self.final_state.tolist(),
               "final_position_error": _number(self.final_position_error),
               "final_heading_error": _number(self.final_heading_error),
               "converged": self.converged,
               "steps": self.steps, "sim_seconds": float(self.sim_seconds),
               "fallbacks": int(self.fallbacks),
               "first_fallback_time": self.first_fallback_time}
        if self.tracking_error is not None:
            out["rms_error"] = _number(self.rms_error)
            out["final_error"] = self.tracking_error[:, -1].tolist()  # = final_error
        return out

    def _facts(self) -> list[tuple[str, object]]:
        rows: list[tuple[str, object]] = [
            ("run", f"{self.controller!r} on {self.system!r}"),
            ("steps", f"{self.steps} of {self.dt:g} s (tf = {self.tf:g} s)"),
            ("states", ", ".join(self.state_names)), ("inputs", ", ".join(self.input_names)),
            ("final state", np.array2string(self.final_state, precision=4)),
            ("final position error", f"{self.final_position_error:.3g}")]
        if not np.isnan(self.final_heading_error):  # NaN: the law defines no heading
            rows.append(("final heading error", f"{self.final_heading_error:.3g}"))
        if self.rms_error is not None:
            rows.append(("RMS tracking error", f"{self.rms_error:.3g}"))
        if self.diagnostics:
            rows.append(("diagnostics", ", ".join(self.diagnostics)))
        if self.fallbacks:
            rows.append(("FALLBACKS", f"{self.fallbacks} of {self.steps} steps, first at t = "
                         f"{self.first_fallback_time:g} s"))
        rows.append(("rollout", f"{self.sim_seconds:.3g} s ({self.backend})"))
        return rows

    def _repr_html_(self) -> str:
        return html_table("SimulationResult", self._facts())

    def __repr__(self) -> str:
        rms = "" if self.rms_error is None else f", RMS error {self.rms_error:.3g}"
        return (f"SimulationResult({short(self.controller, 40)!r} on {short(self.system, 40)!r}, "
                f"{self.steps} steps of {self.dt:g} s, nx={len(self.state_names)}, "
                f"nu={len(self.input_names)}, final position error "
                f"{self.final_position_error:.3g}{self._heading()}{rms})")

    def __str__(self) -> str:
        return (f"SimulationResult: {self.controller!r} on {self.system!r}, {self.steps} steps "
                f"of {self.dt:g} s, final position error {self.final_position_error:.3g}"
                f"{self._heading()}, {self.sim_seconds:.3g} s ({self.backend})")

    def _heading(self) -> str:
        # a law without a heading (NaN heading error) does not mention one
        h = self.final_heading_error
        return "" if np.isnan(h) else f", heading error {h:.3g}"


@dataclass(frozen=True, eq=False, repr=False)
class MonteCarloResult:
    """Rollouts from many initial states with one controller.

    Per-run vectors are rows (``x0s``, ``final_states``: one row per run, as they are
    given); kept trajectories follow python-control's multi-trace layout with the run
    first: ``states`` (runs, nx, nt), ``inputs`` (runs, nu, nt).

    Attributes
    ----------
    system, controller : str
    x0s : ndarray, shape (runs, nx)
        Row i is the initial state of run i.
    final_states : ndarray, shape (runs, nx)
        Row i is x(tf) of run i.
    position_error, heading_error : ndarray, shape (runs,)
        At tf, w.r.t. the goal (pose) or the reference (tracking).
    converged : ndarray of bool, shape (runs,)
        Within :data:`CONVERGED_POSITION` and :data:`CONVERGED_HEADING`.
    steps : int
    dt : float
    states : ndarray, shape (runs, nx, nt), or None
        Only when asked for (``trajectories=True``): ``states[i]`` is laid out like
        :attr:`SimulationResult.states` of run i.
    inputs : ndarray, shape (runs, nu, nt), or None
        With ``states``: the commanded inputs, the last column repeating the last one.
    goal : ndarray or None
    sim_seconds : float
        Total wall time of the compiled rollouts.
    wall_seconds : float
        Wall time of the whole call (noise, checks, progress included).
    backend : str
    seed : int or None
    state_names, input_names : tuple of str
    """

    system: str
    controller: str
    x0s: np.ndarray
    final_states: np.ndarray
    position_error: np.ndarray
    heading_error: np.ndarray
    converged: np.ndarray
    steps: int = 0
    dt: float = float("nan")
    states: np.ndarray | None = None
    goal: np.ndarray | None = None
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    backend: str = "vm"
    seed: int | None = None
    inputs: np.ndarray | None = None
    state_names: tuple[str, ...] = ()
    input_names: tuple[str, ...] = ()
    #: runs on which the controller fell back on at least one step (see
    #: :attr:`SimulationResult.fallbacks`), and fallback steps over all runs
    fallback_runs: int = 0
    fallback_steps: int = 0

    def __post_init__(self):
        for f in fields(self):
            if f.name in ("x0s", "final_states", "position_error", "heading_error",
                          "converged", "states", "inputs", "goal"):
                _freeze(self, f.name)
        runs, nt = self.x0s.shape[0], self.steps + 1
        for name, width in (("states", self.x0s.shape[1]), ("inputs", len(self.input_names))):
            value = getattr(self, name)
            if value is not None and value.shape != (runs, width, nt):
                raise _shape_error("MonteCarloResult", name, (runs, width, nt), value.shape)

    @property
    def runs(self) -> int:
        return self.x0s.shape[0]

    @property
    def time(self) -> np.ndarray:
        """t_k = k dt, shape (steps + 1,): the time points of kept trajectories."""
        return np.arange(self.steps + 1) * self.dt

    @property
    def converged_fraction(self) -> float:
        return float(np.mean(self.converged))

    @property
    def worst(self) -> int:
        """Index of the run farthest from convergence: the largest of position error /
        CONVERGED_POSITION and heading error / CONVERGED_HEADING (NaN counts as worst)."""
        score = np.maximum(self.position_error / CONVERGED_POSITION,
                           self.heading_error / CONVERGED_HEADING)
        return int(np.argmax(np.where(np.isnan(score), np.inf, score)))

    @property
    def steps_per_second(self) -> float:
        """Throughput of the compiled rollouts (steps of all runs / sim_seconds)."""
        return self.runs * self.steps / self.sim_seconds if self.sim_seconds > 0 else math.inf

    def to_control(self):
        """The kept trajectories as one multi-trace ``control.TimeResponseData`` (one
        trace per run, labelled ``run <i>``; python-control's (n, traces, nt) layout).

        Raises
        ------
        InputError
            The trajectories were not kept.
        """
        if self.states is None:
            raise InputError(f"MonteCarloResult of {self.controller!r} on {self.system!r} kept "
                             "only the final states, so there are no trajectories to hand to "
                             "python-control. Fix: monte_carlo(..., trajectories=True).")
        names = self.state_names or tuple(f"x[{i}]" for i in range(self.states.shape[1]))
        inputs = None if self.inputs is None else self.inputs.transpose(1, 0, 2)
        return _time_response(self.time, self.states.transpose(1, 0, 2), inputs, names,
                              self.input_names, self.system,
                              f"{self.controller} on {self.system}: {self.runs} runs",
                              trace_labels=[f"run {i}" for i in range(self.runs)])

    def to_json(self) -> dict:
        w = self.worst
        return {"runs": self.runs, "steps": self.steps,
                "converged_fraction": self.converged_fraction, "worst": w,
                "worst_x0": self.x0s[w].tolist(),
                "worst_position_error": _number(self.position_error[w]),
                "worst_heading_error": _number(self.heading_error[w]),
                "sim_seconds": float(self.sim_seconds),
                "wall_seconds": float(self.wall_seconds),
                "fallback_runs": int(self.fallback_runs),
                "fallback_steps": int(self.fallback_steps)}

    def _repr_html_(self) -> str:
        w = self.worst
        return html_table("MonteCarloResult", [
            ("runs", f"{self.runs} x {self.steps} steps of {self.dt:g} s"),
            ("controller", f"{self.controller!r} on {self.system!r}"),
            ("converged", f"{100 * self.converged_fraction:.1f}%"),
            ("worst run", f"{w}: x0 = {self.x0s[w].tolist()}, position error "
                          f"{self.position_error[w]:.3g}, heading error "
                          f"{self.heading_error[w]:.3g}"),
            ("trajectories", "kept" if self.states is not None else "final states only"),
            ("rollouts", f"{self.sim_seconds:.3g} s ({self.backend})")])

    def __repr__(self) -> str:
        kept = ", trajectories kept" if self.states is not None else ""
        return (f"MonteCarloResult({short(self.controller, 40)!r} on {short(self.system, 40)!r}, "
                f"{self.runs} runs of {self.steps} steps, "
                f"{100 * self.converged_fraction:.1f}% converged, worst run {self.worst}{kept})")

    def __str__(self) -> str:
        return (f"MonteCarloResult: {self.runs} runs of {self.steps} steps, "
                f"{100 * self.converged_fraction:.1f}% converged, worst run {self.worst}, "
                f"{self.sim_seconds:.3g} s ({self.steps_per_second:.3g} steps/s)")
