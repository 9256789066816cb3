"""The region of attraction by sampling: the largest sublevel set whose samples converge.

Where no certificate reaches -- the pose law (3.11) with clipped inputs, whose V (3.10)
can rise under saturation -- the region of attraction is a question for sampling:
:func:`estimate_roa_sampled` draws starts uniformly in a box, runs them all through
:func:`~flatctl.sim.sweep`, and reports the largest level c such that every sampled start
with V(x0) < c converged by tf: c is the level of the nearest failure (the failed start
of smallest V), or, when nothing inside failed, the largest level set inside the box (a
ball: the inscribed radius, exact; another V: its smallest value sampled on the box's
faces). It is an estimate from samples, not a proof: a failure between the samples is
possible, and "converged" means within the tolerances at tf.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ._starts import Box, box_of, box_starts, level_function
from ._sweep import _factory, sweep
from ._sweepjobs import STATUS

__all__ = ["FailedStart", "RoaEstimate", "estimate_roa_sampled"]

#: Points drawn on each face of the box to find the largest level set inside it (V given).
BOUNDARY_SAMPLES = 2000
_WORDS = {v: k for k, v in STATUS.items()}


@dataclass(frozen=True)
class FailedStart:
    """A sampled start that did not converge: where, at which level, and how it ended
    (``status`` ``'not_converged'``, ``'non_finite'`` or ``'error'`` with the message)."""

    index: int
    state: tuple[float, ...]
    level: float
    status: str
    position_error: float | None
    heading_error: float | None
    message: str | None = None

    def to_json(self) -> dict:
        return {"index": self.index, "state": list(self.state), "level": self.level,
                "status": self.status, "position_error": self.position_error,
                "heading_error": self.heading_error, "message": self.message}


@dataclass(frozen=True, eq=False)
class RoaEstimate:
    """The sampled region of attraction {V < level} and how it was found.

    Attributes
    ----------
    system, controller : str
    V : str
        What the level measures (``|x - center|`` for a ball).
    box : Box
        Where the starts were drawn (with the center of the ball).
    samples : int
    level : float
        Every sampled start with V(x0) < level converged (inf: no bound found).
    limited_by : {'failure', 'box'}
        The nearest failure, or the largest level set inside the box.
    box_level : float
        That largest level inside the box; ``box_level_method`` 'exact' (a ball) or
        'sampled' (the smallest V on :data:`BOUNDARY_SAMPLES` points a face).
    inside : int
        Samples with V(x0) < level (all converged).
    first_failure : FailedStart or None
        The failed start of smallest level.
    starts, levels, converged, status : ndarray
        Per sample: x0 (samples, nx), V(x0), converged at tf, status code.
    tf, dt : float
    seed : int
        Of the starts (the noise, if any, is seeded as in :func:`sweep`).
    result : xarray.Dataset
        The sweep the estimate was read from.
    """

    system: str
    controller: str
    V: str
    box: Box
    samples: int
    level: float
    limited_by: str
    box_level: float
    box_level_method: str
    inside: int
    first_failure: FailedStart | None
    starts: np.ndarray
    levels: np.ndarray
    converged: np.ndarray
    status: np.ndarray
    tf: float
    dt: float
    seed: int
    state_names: tuple[str, ...] = ()
    result: object = field(default=None, repr=False)

    def __post_init__(self):
        for name in ("starts", "levels", "converged", "status"):
            arr = np.array(getattr(self, name))
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        if self.level > self.box_level or self.limited_by not in ("failure", "box"):
            raise InputError(f"RoaEstimate: level {self.level} must not exceed the box's "
                             f"{self.box_level} and limited_by must be 'failure' or 'box'.")
        below = self.levels < self.level
        if int(below.sum()) != self.inside or not bool(self.converged[below].all()):
            raise InputError("RoaEstimate: every sample below the level must have converged "
                             "and be counted in inside.")

    @property
    def failures(self) -> int:
        return int((~self.converged).sum())

    @property
    def converged_fraction(self) -> float:
        return float(self.converged.mean())

    def to_json(self) -> dict:
        num = lambda v: float(v) if math.isfinite(v) else None
        return {"system": self.system, "controller": self.controller, "V": self.V,
                "box": self.box.to_json(), "samples": self.samples, "level": num(self.level),
                "limited_by": self.limited_by, "box_level": num(self.box_level),
                "box_level_method": self.box_level_method, "inside": self.inside,
                "failures": self.failures, "converged_fraction": self.converged_fraction,
                "first_failure": None if self.first_failure is None else
                self.first_failure.to_json(), "tf": self.tf, "dt": self.dt, "seed": self.seed}

    def __str__(self) -> str:
        why = "the nearest failure" if self.limited_by == "failure" else "the box"
        head = (f"sampled region of attraction of {self.controller} on {self.system}: "
                f"{self.V} < {self.level:.6g} (limited by {why}); {self.inside} of "
                f"{self.samples} samples inside, {self.failures} failed in all")
        f = self.first_failure
        if f is None:
            return head
        return (f"{head}; nearest failure: start {f.index} at {np.round(f.state, 4).tolist()}"
                f" (level {f.level:.6g}, {f.status})")


def _box_level(fn, b: Box, ball: bool, samples: int, seed: int) -> tuple[float, str]:
    """The largest level set inside the box: exact for a ball, else sampled on faces."""
    lo, hi, c = np.array(b.lo), np.array(b.hi), np.array(b.center)
    faces = [i for i, n in enumerate(b.state_names) if hi[i] > lo[i] and n not in b.periodic]
    if not faces:
        return math.inf, "exact"
    if ball:
        return float(min(min(c[i] - lo[i], hi[i] - c[i]) for i in faces)), "exact"
    rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,)))
    best = math.inf
    for i in faces:
        for bound in (lo[i], hi[i]):
            X = rng.uniform(lo, hi, (samples, lo.size))
            X[:, i] = bound
            best = min(best, float(np.min(fn(X))))
    return best, "sampled"


def estimate_roa_sampled(controller, sys, box, n: int, *, V=None, tf: float, dt: float,
                         center=None, periodic: Sequence[str] = (), seed: int = 0,
                         params: Mapping | None = None, reference=None,
                         noise_std: float = 0.0, backend: str = "auto", scheduler=None,
                         workers: int | None = None, chunk_size: int | None = None,
                         progress: bool | None = None,
                         boundary_samples: int = BOUNDARY_SAMPLES) -> RoaEstimate:
    """The largest sublevel set {V < c} whose sampled starts all converge.

    Parameters
    ----------
    controller : dict, compiled controller or callable
        As for :func:`sweep`.
    sys : System
    box : float or mapping
        Where the ``n`` starts are drawn uniformly (``default_rng(seed)``): a half-width
        around ``center`` or ``{state: (lo, hi)}`` (see :func:`box_of`).
    V : None, sympy expression, str or callable, optional
        None: the distance to ``center`` (the largest ball); else as
        :func:`level_function` takes it (``"V"``: the law's own diagnostic V).
    tf, dt : float
        Horizon and sample period; a start converged when within the tolerances at tf.
    center : array_like, optional
        The equilibrium (default: the box's center).
    periodic : sequence of str
        States whose box interval is a whole period (``theta`` in [-pi, pi]): their faces
        bound nothing, and the ball measures their wrapped difference.
    params : mapping of scalars, optional
        One parameter set (the controller's or the plant's values).
    reference, noise_std, backend, scheduler, workers, chunk_size, progress
        As for :func:`sweep` (one seed: ``seed``).
    boundary_samples : int
        Points per face for the box's level when V is given.

    Returns
    -------
    RoaEstimate

    Examples
    --------
    >>> import math, flatctl as fc
    >>> est = fc.estimate_roa_sampled(
    ...     fc.PoseController(k1=1.0, v_max=50.0, omega_max=50.0), fc.unicycle(),
    ...     {"x": (-1, 1), "y": (-1, 1), "theta": (-math.pi, math.pi)}, 20,
    ...     periodic=["theta"], tf=30.0, dt=0.01, backend="vm")
    >>> est.level, est.limited_by, est.failures   # every sample converged: the box's ball
    (1.0, 'box', 0)
    """
    if params is not None and any(isinstance(v, (list, tuple, np.ndarray))
                                  for v in params.values()):
        raise InputError("estimate_roa_sampled takes one parameter set: params={name: "
                         "value}. Fix: sweep(...) for several, one estimate each.")
    if isinstance(boundary_samples, bool) or not isinstance(boundary_samples,
                                                            (int, np.integer)) \
            or boundary_samples < 1:
        raise InputError(f"boundary_samples must be an integer >= 1 (points on the box's "
                         f"boundary that bound the level); got {boundary_samples!r}. Fix: "
                         f"e.g. boundary_samples={BOUNDARY_SAMPLES}.")
    b = box_of(sys, box, center, periodic)
    starts = box_starts(sys, b, n, seed=seed)
    ds = sweep(sys, controller, starts=starts, tf=tf, dt=dt, params=params, seeds=[seed],
               noise_std=noise_std, reference=reference, backend=backend,
               scheduler=scheduler, workers=workers, chunk_size=chunk_size, progress=progress)
    one = ds.isel({d: 0 for d in ds.converged.dims if d != "start"})
    conv, status = one.converged.values.copy(), one.status.values.copy()
    built = _factory(controller, backend)(dict(params or {})) if isinstance(V, str) else None
    periods = [b.hi[b.state_names.index(p)] - b.lo[b.state_names.index(p)] for p in b.periodic]
    fn, what = level_function(sys, V, center=b.center, controller=built,
                              periodic=b.periodic, periods=periods)
    levels = np.asarray(fn(starts.states), dtype=float)
    box_level, method = _box_level(fn, b, V is None, boundary_samples, seed)
    first = _first_failure(one, starts.states, levels, conv, status, ds.attrs["messages"])
    level = box_level if first is None else min(first.level, box_level)
    limited = "failure" if first is not None and first.level <= box_level else "box"
    return RoaEstimate(sys.name, ds.attrs["controller"], what, b, len(starts), level, limited,
                       box_level, method, int((levels < level).sum()), first, starts.states,
                       levels, conv, status, float(tf), float(dt), seed, sys.state_names, ds)


def _first_failure(one, states, levels, conv, status, messages_json) -> FailedStart | None:
    import json
    failed = np.flatnonzero(~conv)
    if failed.size == 0:
        return None
    j = int(failed[np.argmin(levels[failed])])
    word = "not_converged" if status[j] == STATUS["ok"] else _WORDS[int(status[j])]
    index = int(one.error.values[j])
    message = json.loads(messages_json)[index] if index >= 0 else None
    num = lambda v: float(v) if math.isfinite(v) else None
    return FailedStart(j, tuple(float(v) for v in states[j]), float(levels[j]), word,
                       num(float(one.position_error.values[j])),
                       num(float(one.heading_error.values[j])), message)
