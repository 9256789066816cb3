"""Closed-loop simulation: compiled sampled-data rollouts, input noise, Monte Carlo.

The experiments of chapter 3: pose stabilization of the unicycle (3.7) by the law (3.11)
with the candidate V (3.10) along the run, and trajectory tracking (3.2)/(3.4) of the
extended unicycle (3.6), open loop (u = u_d) versus closed loop, with noise.

Semantics (the course exercise's ``simulate_car_dyn``): at t_k = k dt the controller
sees the state x_k and commands u_k; the plant receives the *applied* input
u_k + w_k, w_k ~ N(0, diag(noise_std^2)) from ``numpy.random.default_rng(seed)``, held
over [t_k, t_k+1) and integrated by one RK4 step. The whole rollout is one compiled
CasADi function (:mod:`flatctl.rollout`), not a Python loop.

Layout: one row per time, like the python-control ``timepts`` but transposed (python-
control stores (nx, n)): ``states`` (n+1, nx), ``inputs`` and ``applied`` (n, nu), the
row k of an input being the one held on [t_k, t_k+1).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import sympy as sp

from . import bridge
from . import simsetup as _setup
from .errors import ModelError, SimulationError
from .functions import np_wrap_angle
from .laws import pose_lyapunov, pose_polar_map
from .rollout import ChunkedMap, compiled_rollout
from .simresult import (
    CONVERGED_HEADING,
    CONVERGED_POSITION,
    MonteCarloResult,
    SimulationResult,
    converged,
    pose_errors,
)
from .simsetup import MAX_STEPS
from .system import System

__all__ = ["CONVERGED_HEADING", "CONVERGED_POSITION", "MAX_STEPS", "MAX_TRAJECTORY_BYTES",
           "MonteCarloResult", "SimulationError", "SimulationResult", "converged",
           "monte_carlo", "pose_errors", "simulate"]

#: Largest array of full trajectories :func:`monte_carlo` allocates (``trajectories=True``).
MAX_TRAJECTORY_BYTES = 2 * 1024**3
#: Pose laws are recognised by these reference names (the goal pose).
POSE_REFERENCE = ("x_g", "y_g", "theta_g")
_PROGRESS_AFTER = 1.0  # seconds: show a progress bar when a Monte Carlo run is longer


# ---------------------------------------------------------------- the run
@dataclass
class _Plan:
    """Everything a rollout needs except x0 and the noise (shared by Monte Carlo runs)."""

    sys: object
    controller: object
    n: int
    dt: float
    times: np.ndarray
    per_step: np.ndarray  # rows (n or 1, nr) fed to the rollout: reference, or u_d
    rows: np.ndarray  # reference rows (n+1 or 1, nr)
    names: tuple
    reference: object
    m0: np.ndarray
    noise: np.ndarray
    rollout: object
    build_seconds: float

    @property
    def label(self) -> str:
        return "open-loop" if self.controller is None else self.controller.law.name

    @property
    def pose(self) -> bool:
        return self.controller is not None and self.names == POSE_REFERENCE


def _prepare(sys, controller, *, tf, dt, reference, noise_std, params, m0, backend) -> _Plan:
    n = _setup.steps(tf, dt)
    times = np.arange(n + 1) * float(dt)
    noise, p = _setup.noise_levels(noise_std, sys), _setup.parameter_values(sys, params)
    if controller is not None:
        controller = _setup.check_controller(sys, controller)
    elif reference is None:
        raise ModelError("Open loop (controller=None) needs reference= a Trajectory whose "
                         "inputs u_d(t) are applied. Fix: pass reference=traj.")
    rows, names = _setup.reference_rows(controller, reference, times)
    if controller is None:
        per_step = _setup.open_loop_inputs(sys, reference, times)
    else:
        per_step = rows if rows.shape[0] == 1 else rows[:n]
    memory0 = _setup.initial_memory(controller, rows[0], names, m0)
    start = time.perf_counter()
    rollout = compiled_rollout(sys, controller, float(dt), p, backend)
    return _Plan(sys, controller, n, float(dt), times, per_step, rows, names, reference,
                 memory0, noise, rollout, time.perf_counter() - start)


def _draw(rng, std: np.ndarray, n: int) -> np.ndarray:
    """Noise rows (n, nu); a single zero row when there is no noise."""
    if not np.any(std > 0):
        return np.zeros((1, std.size))
    return rng.standard_normal((n, std.size)) * std


def _run(plan: _Plan, x0, W, X=None, run: str = ""):
    sys, n = plan.sys, plan.n
    X = np.empty((n + 1, sys.nstates)) if X is None else X
    M, U = np.empty((n + 1, plan.m0.size)), np.empty((n, sys.ninputs))
    start = time.perf_counter()
    bad = plan.rollout.run(x0, plan.m0, plan.per_step, W, X, M, U)
    seconds = time.perf_counter() - start
    if bad is not None:
        raise SimulationError(
            f"The rollout{run} of {plan.label!r} on {sys.name!r} produced a non-finite state "
            f"at step {bad} (t = {bad * plan.dt:.6g} -> {(bad + 1) * plan.dt:.6g} s): from x = "
            f"{X[bad].tolist()} the command u = {U[bad].tolist()} gave x = "
            f"{X[bad + 1].tolist()}, memory {M[bad + 1].tolist()}. Fix: guard the law's "
            "singular set (e.g. v_floor for the tracker), start away from it, or reduce dt.")
    return X, M, U, seconds


# ---------------------------------------------------------------- scores
def _columns(names, *options):
    for opt in options:
        if opt in names:
            return names.index(opt)
    return None


def _reference_heading(plan: _Plan, row) -> float:
    ref, tf = plan.reference, plan.times[-1]
    ref_states = getattr(getattr(ref, "system", None), "state_names", ())
    if hasattr(ref, "at") and "theta" in ref_states:
        return float(np.asarray(ref.at(tf)[0]).ravel()[list(ref_states).index("theta")])
    jx, jy = _columns(plan.names, "xd_d", "xd"), _columns(plan.names, "yd_d", "yd")
    if jx is None or jy is None or math.hypot(row[jx], row[jy]) < 1e-12:
        return float("nan")
    return math.atan2(row[jy], row[jx])


def _final_errors(plan: _Plan, finals) -> tuple[np.ndarray, np.ndarray]:
    """Position and heading errors at tf of final states (runs, nx): w.r.t. the goal of a
    pose run, the reference of a tracking run; NaN where undefined."""
    sn, nan = plan.sys.state_names, np.full(finals.shape[0], np.nan)
    if plan.pose:
        return pose_errors(finals, plan.rows[-1], sn)
    jx, jy = _columns(plan.names, "x_d", "x"), _columns(plan.names, "y_d", "y")
    if jx is None or jy is None or not {"x", "y"} <= set(sn):
        return nan, nan
    row = plan.rows[-1]
    position = np.hypot(finals[:, sn.index("x")] - row[jx], finals[:, sn.index("y")] - row[jy])
    if "theta" not in sn:
        return position, nan
    wrapped = np_wrap_angle(finals[:, sn.index("theta")] - _reference_heading(plan, row))
    return position, np.abs(wrapped)


def _tracking(plan: _Plan, X):
    """(reference rows (n+1, nr), error (n+1, 2), rms) of a tracking run, or None."""
    names, sn = plan.names, plan.sys.state_names
    jx, jy = _columns(names, "x_d", "x"), _columns(names, "y_d", "y")
    if plan.pose or jx is None or jy is None or not {"x", "y"} <= set(sn):
        return None
    rows = np.broadcast_to(plan.rows, (plan.n + 1, plan.rows.shape[1]))
    err = X[:, [sn.index("x"), sn.index("y")]] - rows[:, [jx, jy]]
    return rows, err, float(np.sqrt(np.mean(np.sum(err**2, axis=1))))


@lru_cache(maxsize=4)
def _lyapunov_map(backend: str) -> ChunkedMap:
    """V (3.10) of the goal-frame polar state, wrapped as the pose law wraps, compiled
    once (through the bridge) and mapped over rows (x, goal, k3)."""
    x, y, th, xg, yg, thg = sp.symbols("x y theta x_g y_g theta_g", real=True)
    polar = System.create("pose-polar", ["rho", "alpha", "delta"], [], [0, 0, 0], ["k3"],
                          positive=["k3"], nonnegative=["rho"])
    values = {polar[n]: e for n, e in pose_polar_map((x, y, th), (xg, yg, thg)).items()}
    V = pose_lyapunov(polar).xreplace(values)
    fn = bridge.casadi_function("pose_lyapunov", [("x", (x, y, th)), ("goal", (xg, yg, thg)),
                                                  ("k3", (polar["k3"],))], [("V", [V])])
    return ChunkedMap(fn, backend)


def _lyapunov(plan: _Plan, X) -> np.ndarray | None:
    params = getattr(plan.controller, "params", None) or {}
    sn = plan.sys.state_names
    if not plan.pose or "k3" not in params or not {"x", "y", "theta"} <= set(sn):
        return None
    pose = np.ascontiguousarray(X[:, [sn.index(n) for n in ("x", "y", "theta")]])
    k3 = np.array([[float(params["k3"])]])
    return _lyapunov_map(plan.rollout.backend)(pose, plan.rows, k3)[0][:, 0]


# ---------------------------------------------------------------- public API
def simulate(sys, controller, x0, *, tf: float, dt: float, reference=None,
             noise_std=0.0, seed: int | None = None, params=None, m0=None,
             backend: str = "auto") -> SimulationResult:
    """Closed-loop (or open-loop) rollout with zero-order hold, RK4 plant and input noise.

    Parameters
    ----------
    sys : System
        The plant; its state names must equal the controller's (``law.state_names``).
    controller : compiled controller or None
        ``.law``, ``.params`` and ``.function`` ((x, r) -> u, or (x, r, m, dt) ->
        (u, m_next) for a stateful law); None for open loop (u = u_d from ``reference``).
        A controller with a ``.kinematic`` form that fits ``sys`` (a FlatTracker on the
        unicycle) runs in that form.
    x0 : array_like, shape (nx,)
    tf, dt : float
        Horizon and sample period (s); n = floor(tf / dt) steps (tf rounded down).
    reference : optional
        Pose laws: None (the controller's ``goal``) or a goal row (x_g, y_g, theta_g).
        Trackers: an object with ``flat(t)`` (a Trajectory; (nr, len(t)) rows), a callable
        t -> row, an array (n or n+1, nr) (n rows: the last is held at tf) or one row.
        Open loop: a Trajectory; ``at(t_k)`` inputs are applied.
    noise_std : float or array_like (nu,)
        Standard deviation of the Gaussian noise added to the applied inputs.
    seed : int, optional
        Seed of ``numpy.random.default_rng`` for the noise.
    params : mapping or sequence, optional
        Values of the plant's parameters (none for the built-in unicycles).
    m0 : array_like, optional
        Initial controller memory; default ``controller.initial_memory(r_0)``, else the
        reference speed |(xd_d, yd_d)| for a carried ``v``, else zeros.
    backend : {"auto", "c", "vm"}
        Compiled C (shared library) or CasADi's VM; "auto" is C when a compiler exists.

    Returns
    -------
    SimulationResult

    Raises
    ------
    ModelError
        State or input names that do not match, a wrong number of values in x0.
    ValueError
        Non-finite x0, dt <= 0, tf <= 0 or tf < dt, more than MAX_STEPS steps, negative
        noise_std.
    SimulationError
        A non-finite state during the rollout (the first such step is named).

    Examples
    --------
    >>> from flatctl.models import unicycle
    >>> from flatctl.trajectory import Trajectory
    >>> traj = Trajectory(unicycle(), [0.0, 2.0], [[0, 1], [0, 0], [0, 0]],
    ...                   [[0.5, 0.5], [0, 0]])
    >>> res = simulate(unicycle(), None, [0, 0, 0], tf=2.0, dt=0.1, reference=traj,
    ...                backend="vm")
    >>> res.steps, res.final_state.round(9).tolist(), res.applied.shape
    (20, [1.0, 0.0, 0.0], (20, 2))
    """
    plan = _prepare(sys, controller, tf=tf, dt=dt, reference=reference, noise_std=noise_std,
                    params=params, m0=m0, backend=backend)
    x0 = _setup.vector(x0, sys.nstates, "x0", sys.state_names)
    W = _draw(np.random.default_rng(seed), plan.noise, plan.n)
    X, M, U, seconds = _run(plan, x0, W)
    position, heading = _final_errors(plan, X[-1:])
    track = _tracking(plan, X)
    return SimulationResult(
        sys.name, plan.label, plan.times, X, U, U + W, sys.state_names, sys.input_names,
        memory=M if M.shape[1] else None, V=_lyapunov(plan, X),
        goal=plan.rows[-1] if plan.pose else None,
        reference=None if track is None else track[0],
        tracking_error=None if track is None else track[1],
        final_position_error=float(position[0]), final_heading_error=float(heading[0]),
        rms_error=None if track is None else track[2], dt=plan.dt, noise_std=plan.noise,
        seed=seed, sim_seconds=seconds, build_seconds=plan.build_seconds,
        backend=plan.rollout.backend)


def _initial_states(sys, x0s) -> np.ndarray:
    arr = np.array(x0s, dtype=float)
    if arr.ndim != 2 or arr.shape[1] != sys.nstates or arr.shape[0] == 0:
        raise ModelError(f"x0s must have shape (runs, {sys.nstates}) (one row per run, "
                         f"columns {list(sys.state_names)}); got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        k = int(np.argmin(np.isfinite(arr).all(axis=1)))
        raise ValueError(f"x0s must be finite; row {k} is {arr[k].tolist()}. Fix: drop it.")
    return arr


def _progress_bar(progress, runs: int, first_seconds: float):
    """A tqdm bar (one done) when forced or when the runs should take over a second."""
    show = progress if progress is not None else first_seconds * runs > _PROGRESS_AFTER
    if not show or runs < 2:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:  # tqdm is optional: a plain line on stderr instead
        return _TextProgress(runs)
    return tqdm(total=runs, initial=1, unit="run", desc="monte carlo")


class _TextProgress:
    """Progress on stderr in tenths, for machines without tqdm (same update/close)."""

    def __init__(self, total: int):
        self.total, self.done, self.shown = total, 1, 0

    def update(self, n: int = 1) -> None:
        self.done += n
        tenth = 10 * self.done // self.total
        if tenth > self.shown:
            self.shown = tenth
            print(f"monte carlo: {self.done}/{self.total} runs", file=sys.stderr, flush=True)

    def close(self) -> None:
        pass


def monte_carlo(sys, controller, x0s, *, tf: float, dt: float, reference=None,
                noise_std=0.0, seed: int | None = None, progress: bool | None = None,
                trajectories: bool = False, params=None, m0=None,
                backend: str = "auto") -> MonteCarloResult:
    """:func:`simulate` from many initial states; final states and errors as arrays.

    The runs go one after the other through the same compiled rollout (built once). Run i
    draws its noise after run i-1 from one ``default_rng(seed)``, so run 0 equals
    ``simulate(..., seed=seed)`` and results do not depend on how runs are grouped.

    Parameters
    ----------
    x0s : array_like, shape (runs, nx)
    progress : bool, optional
        A tqdm bar: None shows it when the first run predicts more than a second in all;
        True/False force it. Without tqdm installed, a line on stderr every tenth.
    trajectories : bool
        Keep every state (runs, n+1, nx) (at most MAX_TRAJECTORY_BYTES); default only the
        final states.
    sys, controller, tf, dt, reference, noise_std, seed, params, m0, backend
        As for :func:`simulate`.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ModelError, ValueError, SimulationError
        As :func:`simulate`; a bad x0s shape; trajectories too large for memory.

    Examples
    --------
    >>> from flatctl.models import unicycle
    >>> from flatctl.trajectory import Trajectory
    >>> traj = Trajectory(unicycle(), [0.0, 1.0], [[0, 1], [0, 0], [0, 0]], [[1, 1], [0, 0]])
    >>> mc = monte_carlo(unicycle(), None, [[0, 0, 0], [0, 1e-4, 0]], tf=1.0, dt=0.1,
    ...                  reference=traj, backend="vm")
    >>> mc.final_states.shape, mc.converged.tolist()
    ((2, 3), [True, True])
    """
    wall = time.perf_counter()
    plan = _prepare(sys, controller, tf=tf, dt=dt, reference=reference, noise_std=noise_std,
                    params=params, m0=m0, backend=backend)
    x0s = _initial_states(sys, x0s)
    runs, n, nx = x0s.shape[0], plan.n, sys.nstates
    states = None
    if trajectories:
        size = runs * (n + 1) * nx * 8
        if size > MAX_TRAJECTORY_BYTES:
            raise ValueError(f"trajectories=True needs {size / 2**30:.1f} GiB for {runs} runs "
                             f"of {n} steps (limit MAX_TRAJECTORY_BYTES = "
                             f"{MAX_TRAJECTORY_BYTES / 2**30:.0f} GiB). Fix: fewer runs or "
                             "steps, or trajectories=False (final states only).")
        states = np.empty((runs, n + 1, nx))
    finals, sim = _monte_carlo_runs(plan, x0s, np.random.default_rng(seed), states, progress)
    position, heading = _final_errors(plan, finals)
    return MonteCarloResult(
        sys.name, plan.label, x0s, finals, position, heading, converged(position, heading),
        steps=n, dt=plan.dt, states=states, goal=plan.rows[-1] if plan.pose else None,
        sim_seconds=sim, wall_seconds=time.perf_counter() - wall,
        backend=plan.rollout.backend, seed=seed)


def _monte_carlo_runs(plan: _Plan, x0s, rng, states, progress):
    """Run every x0 through the plan's rollout; (final states, rollout seconds)."""
    X = np.empty((plan.n + 1, plan.sys.nstates))
    finals, sim, bar = np.empty_like(x0s), 0.0, None
    try:
        for i, x0 in enumerate(x0s):
            started = time.perf_counter()
            Xi = X if states is None else states[i]
            _, _, _, seconds = _run(plan, x0, _draw(rng, plan.noise, plan.n), Xi,
                                    run=f" {i} (x0 = {x0.tolist()})")
            sim += seconds
            finals[i] = Xi[-1]
            if i == 0:
                bar = _progress_bar(progress, x0s.shape[0], time.perf_counter() - started)
            elif bar is not None:
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
    return finals, sim
