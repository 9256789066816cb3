"""Closed-loop simulation: compiled sampled-data rollouts with input noise.

The experiments of chapter 3: pose stabilization of the unicycle (3.7) by the law (3.11)
with the candidate V (3.10) along the run, and trajectory tracking (3.2)/(3.4) of the
extended unicycle (3.6), open loop (u = u_d) versus closed loop, with noise -- for any
controller that follows the protocols of :mod:`flatctl.compile` and any plant.

Semantics (the course exercise's ``simulate_car_dyn``): at t_k = k dt the controller
sees the state x_k and commands u_k; the plant receives the *applied* input
u_k + w_k, w_k ~ N(0, diag(noise_std^2)) from ``numpy.random.default_rng(seed)``, held
over [t_k, t_k+1) and integrated by one RK4 step. The whole rollout is one compiled
CasADi function (:mod:`flatctl.sim._rollout`), not a Python loop. What a run is scored
by (V, errors, tracking error) comes from the law's own diagnostics
(:mod:`flatctl.sim._diagnostics`); nothing here knows which law runs.

Layout: python-control's, one column per time point: ``time`` (n+1,), ``states``
(nx, n+1), ``inputs`` and ``applied`` (nu, n+1), column k of an input being the one held
on [t_k, t_k+1) and the last column repeating the last one. The compiled rollout writes
time-major buffers (one row per step, what the chunked C calls fill in place); the result
takes their transposes once, at the end.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..compile import check_sample_time, fallback_index
from ..errors import ControllerFallbackWarning, InputError, ModelError, SimulationError
from . import _inputs as _setup
from ._diagnostics import Scores, open_loop_columns, scores
from ._results import SimulationResult
from ._rollout import Rollout, compiled_rollout

if TYPE_CHECKING:
    from ..compile import Controller, StatefulController
    from ..symbolic import System

__all__ = ["simulate"]


# ---------------------------------------------------------------- the run
@dataclass
class _Plan:
    """Everything a rollout needs except x0 and the noise (shared by Monte Carlo runs)."""

    sys: System
    controller: Controller | StatefulController | None
    n: int
    dt: float
    times: np.ndarray
    per_step: np.ndarray  # rows (n or 1, nr) fed to the rollout: reference, or u_d
    rows: np.ndarray  # reference rows (n+1 or 1, nr)
    names: tuple
    reference: object
    m0: np.ndarray
    noise: np.ndarray
    rollout: Rollout
    build_seconds: float
    open_loop_states: tuple | None

    @property
    def label(self) -> str:
        return "open-loop" if self.controller is None else self.controller.law.name

    @property
    def constant_reference(self) -> np.ndarray | None:
        """The reference row when it is one constant row (a goal), else None."""
        return self.rows[0] if self.rows.shape[0] == 1 and self.rows.shape[1] else None

    def scores(self, X, rows=None) -> Scores:
        return scores(self.controller, X, self.rows if rows is None else rows,
                      self.rollout.backend, open_loop_states=self.open_loop_states)


def prepare(sys, controller, *, tf, dt, reference, noise_std, params, m0, backend,
            outputs=None) -> _Plan:
    """Check every argument and build (or fetch) the compiled rollout."""
    _setup.check_system(sys)
    dt = check_sample_time(sys, dt, "simulate")
    if dt is None:
        raise InputError(f"simulate needs the step dt (s) for the continuous model "
                         f"{sys.name!r}. Fix: e.g. dt=0.01 (CLI --dt 0.01).")
    n = _setup.steps(tf, dt)
    times = np.arange(n + 1) * float(dt)
    noise, p = _setup.noise_levels(noise_std, sys), _setup.parameter_values(sys, params)
    if controller is not None:
        controller = _setup.check_controller(sys, controller)
        if outputs is not None:
            raise ModelError("outputs= names the states compared in open loop; a closed loop "
                             "is scored by its law's diagnostics. Fix: drop outputs=.")
    elif reference is None:
        raise ModelError("Open loop (controller=None) needs reference= a Trajectory whose "
                         "inputs u_d(t) are applied. Fix: pass reference=traj.")
    rows, names = _setup.reference_rows(controller, reference, times)
    if controller is None:
        per_step = _setup.open_loop_inputs(sys, reference, times)
        columns = open_loop_columns(sys, reference, outputs)
    else:
        per_step, columns = (rows if rows.shape[0] == 1 else rows[:n]), None
    memory0 = _setup.initial_memory(controller, rows[0], m0)
    law = getattr(controller, "law", None)
    # buffers X, M, U, applied, noise, reference rows and diagnostics; the result copies
    _setup.check_result_bytes(n, 2 * (sys.nstates + memory0.size + 2 * sys.ninputs)
                              + sys.ninputs + 2 * rows.shape[1]
                              + 2 * len(getattr(law, "diagnostics", ())))
    start = time.perf_counter()
    rollout = compiled_rollout(sys, controller, float(dt), p, backend)
    return _Plan(sys, controller, n, float(dt), times, per_step, rows, names, reference,
                 memory0, noise, rollout, time.perf_counter() - start, columns)


def draw_noise(rng, std: np.ndarray, n: int) -> np.ndarray:
    """Noise rows (n, nu); a single zero row when there is no noise."""
    if not np.any(std > 0):
        return np.zeros((1, std.size))
    return rng.standard_normal((n, std.size)) * std


def run(plan: _Plan, x0, W, X=None, label: str = ""):
    """One rollout from ``x0`` with noise rows ``W``: (X, M, U, seconds), time-major.

    X (n+1, nx) and M (n+1, nm) hold x_k and m_k; U (n+1, nu) holds u_k in rows 0..n-1
    and repeats u_n-1 in row n (the layout of the result's last column).
    """
    sys, n = plan.sys, plan.n
    X = np.empty((n + 1, sys.nstates)) if X is None else X
    M, U = np.empty((n + 1, plan.m0.size)), np.empty((n + 1, sys.ninputs))
    start = time.perf_counter()
    bad = plan.rollout.run(x0, plan.m0, plan.per_step, W, X, M, U[:n])
    seconds = time.perf_counter() - start
    U[n] = U[n - 1]
    if bad is not None:
        raise SimulationError(
            f"The rollout{label} of {plan.label!r} on {sys.name!r} produced a non-finite state "
            f"at step {bad} (t = {bad * plan.dt:.6g} -> {(bad + 1) * plan.dt:.6g} s): from x = "
            f"{X[bad].tolist()} the command u = {U[bad].tolist()} gave x = "
            f"{X[bad + 1].tolist()}, memory {M[bad + 1].tolist()}. Fix: guard the law's "
            "singular set (e.g. v_floor for the tracker), start away from it, or reduce dt.")
    return X, M, U, seconds


# ---------------------------------------------------------------- public API
def fallback_steps(controller, M: np.ndarray) -> np.ndarray:
    """The steps k (0 .. n-1) after which ``controller``'s fallback flag was set: the
    steps that applied the fallback (memory rows M[k + 1])."""
    index = fallback_index(controller) if controller is not None else None
    if index is None or M.ndim != 2 or M.shape[0] < 2 or not 0 <= index < M.shape[1]:
        return np.zeros(0, dtype=int)
    return np.flatnonzero(M[1:, index] != 0)


def warn_fallbacks(steps: np.ndarray, total: int, dt: float, what: str = "the run") -> None:
    """One :class:`~flatctl.errors.ControllerFallbackWarning` for the fallback steps of a
    run (nothing when there are none)."""
    if steps.size:
        warnings.warn(f"the controller fell back on {steps.size} of {total} steps of {what} "
                      f"(first at t = {steps[0] * dt:g} s): its QP was not solved within its "
                      "iterations and the documented fallback was applied there, so bounds "
                      "and tracking may not hold. Fix: more iterations (mpc_tracker("
                      "iterations=...), CLI --iterations), a start nearer the reference, less "
                      "noise or looser bounds; res.fallbacks and res.first_fallback_time say "
                      "where.", ControllerFallbackWarning, stacklevel=3)


def simulate(sys, controller, x0, *, tf: float, dt: float | None = None, reference=None,
             noise_std=0.0, seed: int | None = None, params=None, m0=None,
             backend: str = "auto", outputs=None) -> SimulationResult:
    """Closed-loop (or open-loop) rollout with zero-order hold, RK4 plant and input noise.

    Parameters
    ----------
    sys : System
        The plant; its state names must equal the controller's (``law.state_names``).
    controller : Controller, StatefulController or None
        A compiled law (:mod:`flatctl.compile`): ``.law``, ``.params``, ``.function``
        ((x, r) -> u, or (x, r, m, dt) -> (u, m_next) for a stateful law); None for open
        loop (u = u_d from ``reference``).
    x0 : array_like, shape (nx,)
    tf, dt : float
        Horizon and sample period (s); n = floor(tf / dt) steps (tf rounded down). A
        discrete-time model steps by its own sample time: dt is then that (or None).
    reference : optional
        None (the controller's ``default_reference``: a pose goal, or nothing for a
        regulator), a row, an object with ``flat(t)`` (a Trajectory; (nr, len(t)) rows), a
        callable t -> row, or an array (nr, n+1) or (nr, n) (python-control's layout, one
        column per time; with n columns the last is held at tf; time-major rows work too).
        Open loop: a Trajectory; ``at(t_k)`` inputs are applied.
    noise_std : float or array_like (nu,)
        Standard deviation of the Gaussian noise added to the applied inputs.
    seed : int, optional
        Seed of ``numpy.random.default_rng`` for the noise.
    params : mapping or sequence, optional
        Values of the plant's parameters (none for the built-in unicycles).
    m0 : array_like, optional
        Initial controller memory; default ``controller.initial_memory(r_0)``, else zeros.
    backend : {"auto", "c", "vm"}
        Compiled C (shared library) or CasADi's VM; "auto" is C when a compiler exists.
    outputs : sequence of str, optional
        Open loop only: the states whose error against the reference trajectory is the
        tracking error (default: every state). A closed loop is scored by its law.

    Returns
    -------
    SimulationResult
        With the law's diagnostics along the run (``V``, errors), the tracking error and
        its RMS where the law (or ``outputs``) defines one.

    Raises
    ------
    ModelError
        State or input names that do not match, a wrong number of values in x0.
    InputError
        Non-finite x0, dt <= 0, tf <= 0 or tf < dt, more than MAX_STEPS steps, negative
        noise_std.
    SimulationError
        A non-finite state during the rollout (the first such step is named).

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> from flatctl.planning import Trajectory
    >>> traj = Trajectory(unicycle(), [0.0, 2.0], [[0, 1], [0, 0], [0, 0]],
    ...                   [[0.5, 0.5], [0, 0]])
    >>> res = simulate(unicycle(), None, [0, 0, 0], tf=2.0, dt=0.1, reference=traj,
    ...                backend="vm")
    >>> res.steps, res.final_state.round(9).tolist(), res.states.shape, res.applied.shape
    (20, [1.0, 0.0, 0.0], (3, 21), (2, 21))
    """
    plan = prepare(sys, controller, tf=tf, dt=dt, reference=reference, noise_std=noise_std,
                   params=params, m0=m0, backend=backend, outputs=outputs)
    x0 = _setup.vector(x0, sys.nstates, "x0", sys.state_names)
    if seed is not None and not isinstance(seed, np.random.SeedSequence) and (
            isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ModelError(f"seed must be an integer >= 0 (or None, or a SeedSequence); got "
                         f"{seed!r}. Fix: e.g. seed=1.")
    W = draw_noise(np.random.default_rng(seed), plan.noise, plan.n)
    X, M, U, seconds = run(plan, x0, W)
    sc = plan.scores(X)
    track = sc.tracking_error
    reference_rows = None
    if track is not None:
        reference_rows = np.broadcast_to(plan.rows, (plan.n + 1, plan.rows.shape[1])).T
    rms = None if track is None else float(np.sqrt(np.mean(np.sum(track**2, axis=1))))
    applied = U  # no noise (one zero row): the commanded input (the result copies it)
    if W.shape[0] > 1 or W.any():
        applied = np.empty_like(U)
        np.add(U[:-1], W, out=applied[:-1])
        applied[-1] = applied[-2]
    fell = fallback_steps(controller, M)
    warn_fallbacks(fell, plan.n, plan.dt)
    # the one transposition: time-major rollout buffers -> python-control's (n, nt)
    return SimulationResult(
        sys.name, plan.label, plan.times, X.T, U.T, applied.T, sys.state_names,
        sys.input_names, memory=M.T if M.shape[1] else None, V=sc.diagnostics.get("V"),
        goal=plan.constant_reference, reference=reference_rows,
        tracking_error=None if track is None else track.T,
        final_position_error=float(sc.position_error[-1]),
        final_heading_error=float(sc.heading_error[-1]), rms_error=rms, dt=plan.dt,
        noise_std=plan.noise, seed=seed, sim_seconds=seconds, build_seconds=plan.build_seconds,
        backend=plan.rollout.backend, diagnostics=sc.diagnostics,
        error_names=sc.error_names, units=sys.units,
        reference_names=() if reference_rows is None else tuple(plan.names),
        fallbacks=int(fell.size),
        first_fallback_time=float(plan.times[fell[0]]) if fell.size else None)
