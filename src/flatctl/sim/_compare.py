"""Trackers side by side (section 3.1): the same reference, the same noise, the same scores.

:func:`compare_trackers` simulates every tracker it is given -- open loop (None), the
flatness tracker, the time-varying LQR, the MPC, any controller of the protocols -- from
the same initial state over the same reference, once per seed with the same noise draws
for all (``seed`` k gives every tracker the same w_k), and scores each by the error of the
same outputs (x, y when the model has them), the commanded inputs that left the bounds,
and the time one controller step takes from Python (median and 99th percentile over the
steps of a run; timing only, not a unit-test matter).
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import ModelError
from ..trackers import COUNTERS, tracking_outputs
from . import _inputs as _setup
from ._results import SimulationResult
from ._simulate import simulate

__all__ = ["Comparison", "TrackerScore", "compare_trackers", "input_bounds"]


def input_bounds(trackers: Mapping, sys) -> dict[str, tuple[float, float]]:
    """The input bounds the trackers know: an MPC's constraints, an LQR's saturation."""
    out: dict[str, tuple[float, float]] = {}
    for c in trackers.values():
        law = getattr(c, "law", None)
        lo, hi = getattr(law, "u_lo", None), getattr(law, "u_hi", None)
        if lo is not None and hi is not None:
            for n, a, b in zip(sys.input_names, lo, hi):
                if math.isfinite(a) or math.isfinite(b):
                    out.setdefault(n, (float(a), float(b)))
        for n, (a, b) in dict(getattr(c, "bounds", None) or {}).items():
            out.setdefault(n, (-math.inf if a is None else float(a),
                               math.inf if b is None else float(b)))
    return out


@dataclass(frozen=True, eq=False)
class TrackerScore:
    """One tracker over every seed: errors (the mean over seeds; ``per_seed`` each),
    bound violations (the total), step times (microseconds, over the first seed's run)."""

    name: str
    rms_error: float
    max_error: float
    final_error: float
    input_bound_violations: int
    step_us_median: float | None
    step_us_p99: float | None
    per_seed: tuple[dict, ...] = ()
    extra: Mapping = field(default_factory=dict)
    #: steps (over every seed) on which the tracker applied its fallback
    fallbacks: int = 0

    def to_json(self) -> dict:
        return {"rms_error": self.rms_error, "max_error": self.max_error,
                "final_error": self.final_error,
                "input_bound_violations": self.input_bound_violations,
                "step_us_median": self.step_us_median, "step_us_p99": self.step_us_p99,
                "fallbacks": self.fallbacks, "per_seed": list(self.per_seed),
                **dict(self.extra)}


@dataclass(frozen=True, eq=False)
class Comparison:
    """The result of :func:`compare_trackers`: scores by tracker, the first seed's runs."""

    system: str
    outputs: tuple[str, ...]
    noise_std: tuple[float, ...]
    seeds: tuple[int, ...]
    dt: float
    bounds: Mapping[str, tuple[float, float]]
    scores: Mapping[str, TrackerScore]
    runs: Mapping[str, SimulationResult]
    reference: object = None

    def to_json(self) -> dict:
        """``{"trackers": {name: {rms_error, max_error, final_error,
        input_bound_violations, step_us_median, step_us_p99, per_seed}}, ...}``."""
        finite = lambda v: None if v is None or not math.isfinite(v) else v
        return {"system": self.system, "outputs": list(self.outputs),
                "noise_std": list(self.noise_std), "seeds": list(self.seeds), "dt": self.dt,
                "bounds": {k: [finite(a), finite(b)] for k, (a, b) in self.bounds.items()},
                "trackers": {n: s.to_json() for n, s in self.scores.items()}}

    def table(self) -> str:
        """A plain-text table of the scores."""
        head = (f"{'tracker':<10} {'RMS [m]':>9} {'max':>9} {'final':>9} {'out of bounds':>13} "
                f"{'step median us':>15} {'p99 us':>9} {'fallbacks':>9}")
        rows = [head]
        for n, s in self.scores.items():
            med = "-" if s.step_us_median is None else f"{s.step_us_median:.1f}"
            p99 = "-" if s.step_us_p99 is None else f"{s.step_us_p99:.1f}"
            rows.append(f"{n:<10} {s.rms_error:>9.4f} {s.max_error:>9.4f} {s.final_error:>9.4f} "
                        f"{s.input_bound_violations:>13d} {med:>15} {p99:>9} "
                        f"{s.fallbacks:>9d}")
        return "\n".join(rows)

    def __repr__(self) -> str:
        return (f"Comparison({self.system!r}, {len(self.scores)} trackers, seeds "
                f"{list(self.seeds)}, noise {list(self.noise_std)})")


def _violations(res: SimulationResult, bounds: Mapping) -> int:
    U = res.inputs[:, :-1]
    count = 0
    for i, n in enumerate(res.input_names):
        lo, hi = bounds.get(n, (-math.inf, math.inf))
        count += int(np.sum((U[i] < lo) | (U[i] > hi)))
    return count


def _flat_outputs(sys, trackers: Mapping):
    """The flat outputs of a flatness tracker among ``trackers`` when they are states of
    ``sys`` (that tracker is scored on them only, so all are), else None (the default
    of :func:`~flatctl.laws.tracking_outputs`: x, y or every state)."""
    for c in trackers.values():
        flat = tuple(getattr(getattr(c, "law", None), "flat_outputs", ()) or ())
        names = tuple(str(o) for o in flat)
        if names and all(n in sys.state_names for n in names):
            return names
    return None


def _errors(res: SimulationResult, outputs) -> tuple[float, float, float]:
    err = res.tracking_error
    if err is None:
        raise ModelError(f"The run of {res.controller!r} has no tracking error to score. Fix: "
                         "compare trackers of a reference.")
    missing = [o for o in outputs if f"error_{o}" not in res.error_names]
    if missing:
        raise ModelError(f"The run of {res.controller!r} tracks {list(res.error_names)}, not "
                         f"{missing}: the trackers are scored on {list(outputs)}. Fix: pass "
                         "outputs= naming states every tracker tracks.")
    rows = [res.error_names.index(f"error_{o}") for o in outputs]
    norm = np.sqrt(np.sum(err[rows] ** 2, axis=0))
    return float(np.sqrt(np.mean(norm**2))), float(norm.max()), float(norm[-1])


def _step_times(controller, res: SimulationResult, reference, repeats: int) -> np.ndarray:
    """Microseconds per controller call along the run's states and reference rows."""
    rows, _ = _setup.reference_rows(controller, reference, res.time)
    rows = np.broadcast_to(rows, (res.time.size, rows.shape[1]))
    X = np.ascontiguousarray(res.states.T)
    stateful = hasattr(controller, "step") and bool(getattr(controller.law, "memory", ()))
    out = []
    for _ in range(repeats):
        if stateful:
            controller.reset()
        for k in range(res.time.size - 1):
            x, r = X[k], np.ascontiguousarray(rows[k])
            start = time.perf_counter()
            if stateful:
                controller.step(x, r, res.dt)
            else:
                controller(x, r)
            out.append(time.perf_counter() - start)
    return np.array(out) * 1e6


def compare_trackers(sys, reference, trackers: Mapping, noise_std=0.0,
                     seeds: Sequence[int] = (1,), *, dt: float | None = None, x0=None,
                     bounds: Mapping | None = None, outputs=None, params=None,
                     timing_repeats: int = 3) -> Comparison:
    """Simulate ``trackers`` on the same reference and noise; score them alike.

    Parameters
    ----------
    sys : System
    reference : Trajectory
    trackers : mapping name -> controller or None
        None is open loop (u = u_d). Each controller follows the protocols of
        :mod:`flatctl.compile` (the MPC and LQR trackers make their own reference rows).
    noise_std : float or sequence
        Input noise (one std, or one per input).
    seeds : sequence of int
        One run per seed and tracker; seed k draws the same noise for every tracker.
    dt : float, optional
        Sample time; default the trackers' own (an MPC or LQR tracker's ``dt``), else 0.1.
    x0 : array_like, optional
        Initial state (default the reference's first state).
    bounds : mapping, optional
        ``{input: (lo, hi)}`` the commands are counted against (default: the bounds the
        trackers know, :func:`input_bounds`).
    outputs : sequence of str, optional
        The states scored (default: the flat outputs of a flatness tracker among
        ``trackers`` when they are states, else x, y when present, else every state).
    params : mapping or sequence, optional
        The plant's parameter values (default the reference's own).
    timing_repeats : int
        Passes over the first seed's run for the step times.

    Returns
    -------
    Comparison

    Raises
    ------
    ModelError
        No trackers, trackers that disagree on dt, or one that does not fit ``sys``.
    """
    if not isinstance(trackers, Mapping) or not trackers:
        raise ModelError("compare_trackers needs at least one tracker, by name: {name: "
                         f"controller or None}}; got {type(trackers).__name__}. Fix: e.g. "
                         "{'open loop': None, 'lqr': lqr_tracker(...)}.")
    if isinstance(seeds, (str, bytes)) or not hasattr(seeds, "__iter__") or any(
            isinstance(s, bool) or not isinstance(s, (int, np.integer)) for s in seeds):
        raise ModelError(f"seeds must be a sequence of integer seeds; got {seeds!r:.60}. Fix: "
                         "e.g. seeds=(1, 2, 3) or seeds=range(1, 11).")
    if isinstance(timing_repeats, bool) or not isinstance(timing_repeats, (int, np.integer)) \
            or timing_repeats < 1:
        raise ModelError(f"timing_repeats must be an integer >= 1 (passes over a run for the "
                         f"step times); got {timing_repeats!r}. Fix: e.g. timing_repeats=3.")
    steps = {c.dt for c in trackers.values() if hasattr(c, "dt")}
    if len(steps) > 1:
        raise ModelError(f"The trackers were built for different sample times {sorted(steps)}. "
                         "Fix: build them all for one dt.")
    dt = float(dt if dt is not None else (steps.pop() if steps else 0.1))
    outputs = tracking_outputs(sys, _flat_outputs(sys, trackers) if outputs is None
                               else outputs)
    x0 = reference.states[:, 0] if x0 is None else np.asarray(x0, dtype=float)
    bounds = dict(input_bounds(trackers, sys) if bounds is None else bounds)
    std = _setup.noise_levels(noise_std, sys)
    seeds = tuple(int(s) for s in seeds)
    plant = list(getattr(reference, "params", ())) if params is None else params
    if not seeds:
        raise ModelError("seeds must name at least one seed. Fix: e.g. seeds=(1,).")
    scores: dict[str, TrackerScore] = {}
    runs: dict[str, SimulationResult] = {}
    for name, c in trackers.items():
        per_seed: list[dict] = []
        first: SimulationResult | None = None
        for seed in seeds:
            res = simulate(sys, c, x0, tf=reference.tf, dt=dt, reference=reference,
                           noise_std=std, seed=seed, params=plant or None,
                           outputs=list(outputs) if c is None else None)
            rms, worst, final = _errors(res, outputs)
            entry = {"seed": seed, "rms_error": rms, "max_error": worst, "final_error": final,
                     "input_bound_violations": _violations(res, bounds),
                     "fallbacks": res.fallbacks,
                     "first_fallback_time": res.first_fallback_time}
            if res.memory is not None and tuple(c.law.memory_names[-3:]) == COUNTERS:
                entry["qp_fails"] = int(res.memory[-2, -1])
                entry["clips"] = int(res.memory[-1, -1])
            per_seed.append(entry)
            first = first or res
        if first is None:     # unreachable: seeds is not empty
            raise ModelError("compare_trackers ran no seed.")
        times = None if c is None else _step_times(c, first, reference, timing_repeats)
        mean = lambda key, runs=per_seed: float(np.mean([e[key] for e in runs]))
        extra = {}
        if "qp_fails" in per_seed[0]:
            extra = {"qp_fails": sum(e["qp_fails"] for e in per_seed),
                     "clips": sum(e["clips"] for e in per_seed)}
        scores[name] = TrackerScore(
            name, mean("rms_error"), mean("max_error"), mean("final_error"),
            int(sum(e["input_bound_violations"] for e in per_seed)),
            None if times is None else float(np.median(times)),
            None if times is None else float(np.percentile(times, 99)), tuple(per_seed),
            extra, int(sum(e["fallbacks"] for e in per_seed)))
        runs[name] = first
    return Comparison(sys.name, outputs, tuple(float(s) for s in std), seeds, dt, bounds,
                      scores, runs, reference)
