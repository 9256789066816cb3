"""Monte Carlo: :func:`flatctl.sim.simulate` from many initial states, one compiled rollout.

Run i draws its noise after run i-1 from one ``default_rng(seed)``, so run 0 equals
``simulate(..., seed=seed)`` and results do not depend on how runs are grouped. Final
errors come from the law's diagnostics at the final states (:mod:`flatctl.sim._diagnostics`).

Memory is checked before anything runs (:func:`monte_carlo_bytes` against
:data:`MAX_RESULT_BYTES`). Ctrl-C between runs raises :class:`MonteCarloInterrupted`, a
``KeyboardInterrupt`` that carries the result of the runs finished (``.partial``).
"""

from __future__ import annotations

import sys
import time
import warnings

import numpy as np

from ..errors import ControllerFallbackWarning, InputError, ModelError
from ._inputs import MAX_RESULT_BYTES, real_values
from ._results import MonteCarloResult, converged
from ._simulate import draw_noise, fallback_steps, prepare, run

__all__ = ["MAX_TRAJECTORY_BYTES", "MonteCarloInterrupted", "monte_carlo",
           "monte_carlo_bytes"]

#: Largest array of full trajectories :func:`monte_carlo` allocates (``trajectories=True``).
MAX_TRAJECTORY_BYTES = 2 * 1024**3
_PROGRESS_AFTER = 1.0  # seconds: show a progress bar when a Monte Carlo run is longer


class MonteCarloInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`monte_carlo`: a ``KeyboardInterrupt`` (so it stops callers as
    Ctrl-C does) that carries what was finished.

    Attributes
    ----------
    partial : MonteCarloResult or None
        The runs finished before the interrupt (None when none had finished).
    done, requested : int
        Runs finished and runs asked for.
    """

    def __init__(self, partial: MonteCarloResult | None, done: int, requested: int):
        super().__init__(f"Monte Carlo interrupted after {done} of {requested} runs")
        self.partial, self.done, self.requested = partial, done, requested


def monte_carlo_bytes(nx: int, nu: int, runs: int, steps: int, *, nm: int = 0,
                      trajectories: bool = False) -> int:
    """Estimated peak bytes of :func:`monte_carlo`: per run the initial and final states,
    the final errors and their scores (and, with ``trajectories``, every state and input);
    plus one run's buffers.

    Examples
    --------
    >>> monte_carlo_bytes(3, 2, 1000, 6000)
    344040
    """
    per_run = 8 * (3 * nx + 4) + (8 * (steps + 1) * (nx + nu) if trajectories else 0)
    return int(runs) * per_run + 8 * (steps + 1) * (nx + nu + nm)


def _initial_states(sys, x0s) -> np.ndarray:
    arr = real_values(x0s, "x0s")
    if arr.ndim != 2 or arr.shape[1] != sys.nstates or arr.shape[0] == 0:
        raise ModelError(f"x0s must have shape (runs, {sys.nstates}) (one row per run, "
                         f"columns {list(sys.state_names)}); got {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        k = int(np.argmin(np.isfinite(arr).all(axis=1)))
        raise InputError(f"x0s must be finite; row {k} is {arr[k].tolist()}. Fix: drop it.")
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
                backend: str = "auto", outputs=None) -> MonteCarloResult:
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
        Keep every state and commanded input, ``states`` (runs, nx, n+1) and ``inputs``
        (runs, nu, n+1) (python-control's layout per run; at most MAX_TRAJECTORY_BYTES);
        default only the final states.
    sys, controller, tf, dt, reference, noise_std, seed, params, m0, backend, outputs
        As for :func:`simulate`.

    Returns
    -------
    MonteCarloResult

    Raises
    ------
    ModelError, ValueError, SimulationError
        As :func:`simulate`; a bad x0s shape; runs or trajectories too large for memory
        (checked before the first run; the message gives the size and the most runs that
        fit).
    MonteCarloInterrupted
        Ctrl-C between runs; ``.partial`` is the result of the runs finished.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> from flatctl.planning import Trajectory
    >>> traj = Trajectory(unicycle(), [0.0, 1.0], [[0, 1], [0, 0], [0, 0]], [[1, 1], [0, 0]])
    >>> mc = monte_carlo(unicycle(), None, [[0, 0, 0], [0, 1e-4, 0]], tf=1.0, dt=0.1,
    ...                  reference=traj, backend="vm")
    >>> mc.final_states.shape, mc.converged.tolist()
    ((2, 3), [True, True])
    """
    wall = time.perf_counter()
    plan = prepare(sys, controller, tf=tf, dt=dt, reference=reference, noise_std=noise_std,
                   params=params, m0=m0, backend=backend, outputs=outputs)
    x0s = _initial_states(sys, x0s)
    runs, n, nx, nu = x0s.shape[0], plan.n, sys.nstates, sys.ninputs
    size = monte_carlo_bytes(nx, nu, runs, n, nm=plan.m0.size)
    if size > MAX_RESULT_BYTES:
        fit = max(1, runs * MAX_RESULT_BYTES // size)
        raise InputError(f"{runs} Monte Carlo runs need about {size / 2**30:.1f} GiB for their "
                         f"states and scores (limit MAX_RESULT_BYTES = "
                         f"{MAX_RESULT_BYTES / 2**30:.0f} GiB). Fix: at most {fit} runs per "
                         "call; run more calls with other seeds and pool the results.")
    kept = None
    if trajectories:
        size = runs * (n + 1) * (nx + nu) * 8
        if size > MAX_TRAJECTORY_BYTES:
            raise InputError(f"trajectories=True needs {size / 2**30:.1f} GiB for {runs} runs "
                             f"of {n} steps (limit MAX_TRAJECTORY_BYTES = "
                             f"{MAX_TRAJECTORY_BYTES / 2**30:.0f} GiB). Fix: fewer runs or "
                             "steps, or trajectories=False (final states only).")
        kept = (np.empty((runs, nx, n + 1)), np.empty((runs, nu, n + 1)))
    fell = np.zeros(runs, dtype=int)
    finals, sim, done = _monte_carlo_runs(plan, x0s, np.random.default_rng(seed), kept,
                                          progress, (controller, fell))
    if fell[:done].any():
        warnings.warn(f"the controller fell back on {int(fell[:done].sum())} steps in "
                      f"{int((fell[:done] > 0).sum())} of {done} Monte Carlo runs (first: run "
                      f"{int(np.flatnonzero(fell[:done])[0])}): its documented fallback was "
                      "applied there. Fix: more iterations, starts nearer the reference, or "
                      "looser bounds; the result's fallback_runs and fallback_steps count "
                      "them.", ControllerFallbackWarning, stacklevel=2)
    if done < runs:
        partial = None if done == 0 else _result(
            plan, x0s[:done], finals[:done], None if kept is None else (kept[0][:done],
                                                                        kept[1][:done]),
            sim, wall, seed, fell[:done])
        raise MonteCarloInterrupted(partial, done, runs)
    return _result(plan, x0s, finals, kept, sim, wall, seed, fell)


def _result(plan, x0s, finals, kept, sim, wall, seed, fell) -> MonteCarloResult:
    """The result of the runs ``x0s`` -> ``finals``: scores at the final states."""
    sys = plan.sys
    sc = plan.scores(finals, plan.rows[-1:])
    position, heading = sc.position_error, sc.heading_error
    return MonteCarloResult(
        sys.name, plan.label, x0s, finals, position, heading, converged(position, heading),
        steps=plan.n, dt=plan.dt, states=None if kept is None else kept[0],
        goal=plan.constant_reference, sim_seconds=sim,
        wall_seconds=time.perf_counter() - wall, backend=plan.rollout.backend, seed=seed,
        inputs=None if kept is None else kept[1], state_names=sys.state_names,
        input_names=sys.input_names, fallback_runs=int((fell > 0).sum()),
        fallback_steps=int(fell.sum()))


def _monte_carlo_runs(plan, x0s, rng, kept, progress, fallbacks):
    """Run every x0 through the plan's rollout; (final states, rollout seconds, runs done).
    With ``kept`` = (states, inputs) each run's time-major buffers are stored transposed;
    ``fallbacks`` = (controller, counts) counts each run's fallback steps.
    Ctrl-C stops between runs: fewer runs are done than asked for."""
    controller, fell = fallbacks
    X = np.empty((plan.n + 1, plan.sys.nstates))
    finals, sim, bar, done = np.empty_like(x0s), 0.0, None, 0
    drawing = False     # True while the bar is being made (a Ctrl-C may land there)
    try:
        for i, x0 in enumerate(x0s):
            started = time.perf_counter()
            _, M, U, seconds = run(plan, x0, draw_noise(rng, plan.noise, plan.n), X,
                                   label=f" {i} (x0 = {x0.tolist()})")
            fell[i] = fallback_steps(controller, M).size
            sim += seconds
            finals[i] = X[-1]
            if kept is not None:
                kept[0][i], kept[1][i] = X.T, U.T
            done = i + 1
            if i == 0:
                drawing = True
                bar = _progress_bar(progress, x0s.shape[0], time.perf_counter() - started)
                drawing = False
            elif bar is not None:
                bar.update(1)
    except KeyboardInterrupt:
        pass  # the runs finished so far are the result (monte_carlo raises with them)
    finally:
        if bar is not None:
            bar.close()
        elif drawing:       # interrupted while the bar drew itself: end its line
            print(file=sys.stderr, flush=True)
    return finals, sim, done
