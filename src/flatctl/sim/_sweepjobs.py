"""The work of a sweep as a worker does it: rebuild the controller, run one chunk, score.

A sweep ships one :class:`Payload` (the plant, a controller *factory*, the parameter
sets, noise levels, seeds, starts, horizon) and many small tasks ``(p, q, s, lo, hi)``:
parameter set p, noise level q, seed s, starts lo..hi-1. A worker -- a thread of this
process or a Dask worker elsewhere -- builds the compiled law of parameter set p from
the factory (a JSON-able spec rebuilt by :func:`flatctl.compile.controller_from_spec`,
or a symbolic law compiled again), never from a pickled native handle; builds are
cached per process and made one at a time (the runs of other chunks go on meanwhile).

Each run is a compiled rollout (:mod:`flatctl.sim._rollout`) scored by the law's own
diagnostics over every step. Its noise comes from
``default_rng(SeedSequence(seed, spawn_key=(start,)))`` -- the seed and the *start's*
index, never the chunk -- so the numbers do not depend on the engine or the chunking,
and every parameter set and noise level sees the same standard-normal draws (common
random numbers: differences between gain sets are the gains', not the noise's).

Nothing fails silently and nothing is fatal: a factory that raises marks the runs of its
parameter set ``error`` (with the message), a non-finite state marks its run
``non_finite`` (with the step), any other exception marks its run ``error``.
"""

from __future__ import annotations

import copy
import json
import math
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import InputError
from ._results import converged
from ._rollout import CHUNK_STEPS
from ._simulate import draw_noise, prepare

__all__ = ["CallableFactory", "LawFactory", "Payload", "SpecFactory", "STATUS",
           "InstanceFactory", "empty_chunk", "input_limits", "run_chunk", "run_seed"]

#: Status of a run: the codes stored in a sweep's ``status`` and their meanings.
STATUS = {"ok": 0, "non_finite": 1, "error": 2, "not_run": 3}
#: A commanded input within this fraction of its limit counts as saturated.
SATURATION_TOLERANCE = 1e-9
_PLAN_CACHE_SIZE = 64
#: Steps scored at a time when looking for a run's entry into the tolerances: the rows
#: of one call of the law's mapped diagnostics (:data:`~flatctl.sim.CHUNK_STEPS`).
SCORED_BLOCK = CHUNK_STEPS[0]


# ---------------------------------------------------------------- controller factories
class SpecFactory:
    """Controllers of a registered kind rebuilt from a JSON-able spec
    (``controller.to_spec()``); a parameter set overrides entries of ``spec['params']``
    (gains, limits) or ``spec['options']`` by name."""

    portable = True

    def __init__(self, spec: dict):
        from ..compile import CONTROLLER_KINDS
        try:
            self.spec = json.loads(json.dumps(spec))
        except (TypeError, ValueError):
            raise InputError(f"A controller spec must be JSON-able (numbers, strings, lists, "
                             f"dicts); got {spec!r:.80}.") from None
        kind = self.spec.get("kind") if isinstance(self.spec, dict) else None
        if kind not in CONTROLLER_KINDS:
            raise InputError(f"A controller spec of kind {kind!r} cannot be rebuilt; "
                             f"registered kinds: {sorted(CONTROLLER_KINDS)}. Fix: pass a "
                             "factory function (params -> controller) instead.")

    @property
    def names(self) -> tuple[str, ...]:
        return (*self.spec.get("params", {}), *self.spec.get("options", {}))

    @property
    def label(self) -> str:
        return str(self.spec["kind"])

    def describe(self) -> dict:
        return copy.deepcopy(self.spec)

    def __call__(self, values: dict):
        from ..compile import controller_from_spec
        spec = copy.deepcopy(self.spec)
        for name, value in values.items():
            group = "options" if name in spec.get("options", {}) else "params"
            spec.setdefault(group, {})[name] = value
        return controller_from_spec(spec)


class LawFactory:
    """A compiled law (:func:`flatctl.compile.compile_law`) compiled again from its
    symbolic law -- data that pickles -- with a parameter set's values."""

    portable = True

    def __init__(self, law, params: dict, reference=None, backend: str = "auto"):
        self.law, self.params, self.backend = law, dict(params), backend
        self.reference = None if reference is None else np.asarray(reference, dtype=float)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self.law.parameter_names)

    @property
    def label(self) -> str:
        return str(self.law.name)

    def describe(self) -> dict:
        return {"kind": "law", "law": self.law.name, "params": self.params}

    def __call__(self, values: dict):
        from ..compile import compile_law
        return compile_law(self.law, {**self.params, **values}, reference=self.reference,
                           backend=self.backend)


class RecipeFactory:
    """A tracker that records how it was made (``controller.recipe``: its builder, a
    module-level function, and the arguments, data that pickles), built again per worker;
    a parameter set overrides the builder's scalar arguments by name (``N``, ``method``,
    ``iterations`` of an MPC)."""

    portable = True
    #: Arguments a parameter set may not override: the loop's own step and the engine's.
    FIXED = frozenset({"dt", "backend"})

    def __init__(self, recipe):
        self.build, self.arguments = recipe[0], dict(recipe[1])

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(k for k, v in self.arguments.items() if k not in self.FIXED
                     and isinstance(v, (int, float, str)) and not isinstance(v, bool))

    @property
    def label(self) -> str:
        return str(getattr(self.build, "__name__", "tracker"))

    def describe(self) -> dict:
        return {"kind": "recipe", "builder": self.label,
                **{k: self.arguments[k] for k in self.names}}

    def __call__(self, values: dict):
        # a sweep's values arrive as floats; an argument the builder took as an integer
        # (the MPC's N, its iteration counts) gets an integer back when the value is one
        given = {}
        for name, value in values.items():
            original = self.arguments.get(name)
            if (isinstance(original, int) and not isinstance(original, bool)
                    and isinstance(value, float) and value.is_integer()):
                value = int(value)
            given[name] = value
        return self.build(**{**self.arguments, **given})


class CallableFactory:
    """A user's function ``factory(**values) -> controller`` (it must pickle for Dask
    workers in other processes: a module-level function or a functools.partial)."""

    portable = True

    def __init__(self, fn):
        self.fn = fn

    names = None  # any name: the function decides

    @property
    def label(self) -> str:
        return str(getattr(self.fn, "__qualname__", type(self.fn).__name__))

    def describe(self) -> dict:
        return {"kind": "factory", "factory": self.label}

    def __call__(self, values: dict):
        return self.fn(**values)


class InstanceFactory:
    """One controller object that has no rebuildable spec: this process's threads only,
    and no parameter sets."""

    portable = False
    names: tuple[str, ...] = ()

    def __init__(self, controller):
        self.controller = controller

    @property
    def label(self) -> str:
        return str(self.controller.law.name)

    def describe(self) -> dict:
        return {"kind": "instance", "law": self.label}

    def __call__(self, values: dict):
        return self.controller


# ---------------------------------------------------------------- the payload
@dataclass(frozen=True, eq=False)
class Payload:
    """What every task of one sweep shares (shipped once per worker)."""

    token: str
    system: Any
    factory: Any
    controller_values: tuple[dict, ...]   # per parameter set: the controller's values
    plant_values: tuple[Any, ...]         # per parameter set: the plant's values (or None)
    noise: tuple[float, ...]
    seeds: tuple[int, ...]
    starts: np.ndarray
    tf: float
    dt: float
    reference: Any
    backend: str


def run_seed(seed: int, start: int) -> np.random.SeedSequence:
    """The seed of the noise of start ``start`` under seed ``seed`` in every sweep:
    ``SeedSequence(seed, spawn_key=(start,))`` (= ``SeedSequence(seed).spawn(n)[start]``);
    ``simulate(..., seed=run_seed(s, j))`` repeats that run."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(start),))


@dataclass(frozen=True)
class _Built:
    plan: Any
    limits: tuple[tuple[float, float], ...]
    fallback: int | None = None     # the controller's fallback flag in its memory


_PLANS: OrderedDict = OrderedDict()
_CONTROLLERS: OrderedDict = OrderedDict()
_CACHE_LOCK = threading.Lock()   # the dicts
_BUILD_LOCK = threading.RLock()  # one build at a time per process (compiler, caches)


def input_limits(controller, sys) -> tuple[tuple[float, float], ...]:
    """(lo, hi) per input: the law's ``<input>_max`` parameters (|u| <= max), an LQR's or
    MPC's bounds; (-inf, inf) where none."""
    from ._compare import input_bounds
    known = input_bounds({"c": controller}, sys)
    params = dict(getattr(controller, "params", {}))
    out = []
    for name in sys.input_names:
        lo, hi = known.get(name, (-math.inf, math.inf))
        m = params.get(f"{name}_max")
        if m is not None and math.isfinite(float(m)):
            lo, hi = max(lo, -float(m)), min(hi, float(m))
        out.append((float(lo), float(hi)))
    return tuple(out)


def _cached(cache: OrderedDict, key, build):
    with _CACHE_LOCK:
        if key in cache:
            cache.move_to_end(key)
            return cache[key]
    with _BUILD_LOCK:
        with _CACHE_LOCK:
            if key in cache:
                return cache[key]
        value = build()
        with _CACHE_LOCK:
            cache[key] = value
            while len(cache) > _PLAN_CACHE_SIZE:
                cache.popitem(last=False)
    return value


def _failure(exc: BaseException) -> str:
    return f"{type(exc).__name__}: {exc}"


def built_plan(payload: Payload, p: int, q: int):
    """The plan of parameter set p at noise level q (built once per process), or the
    message (str) of why it could not be built."""
    def controller():
        try:
            return payload.factory(dict(payload.controller_values[p]))
        except Exception as exc:  # a factory's failure is its parameter set's result
            return _failure(exc)

    def plan():
        from ..compile import fallback_index
        made = _cached(_CONTROLLERS, (payload.token, p), controller)
        if isinstance(made, str):
            return made
        try:
            built = prepare(payload.system, made, tf=payload.tf, dt=payload.dt,
                            reference=payload.reference, noise_std=payload.noise[q],
                            params=payload.plant_values[p], m0=None, backend=payload.backend)
            built.scores(payload.starts[:1], built.rows[:1])  # the diagnostics' C: built here
            return _Built(built, input_limits(made, payload.system), fallback_index(made))
        except Exception as exc:  # a plan that cannot be built fails its runs, named
            return _failure(exc)
    return _cached(_PLANS, (payload.token, p, q), plan)


def forget(token: str) -> None:
    """Drop this process's cached plans and controllers of one sweep."""
    with _CACHE_LOCK:
        for cache in (_PLANS, _CONTROLLERS):
            for key in [k for k in cache if k[0] == token]:
                del cache[key]


# ---------------------------------------------------------------- one chunk
def empty_chunk(k: int, nx: int, nu: int, no: int, status: str = "not_run") -> dict:
    """The arrays of ``k`` runs before they run (NaN scores, the given status)."""
    nan = lambda *shape: np.full(shape, np.nan)
    return {"final_states": nan(k, nx), "position_error": nan(k), "heading_error": nan(k),
            "output_errors": nan(k, no), "converged": np.zeros(k, bool),
            "time_to_converge": nan(k), "max_abs_u": nan(k, nu), "saturated": nan(k, nu),
            "status": np.full(k, STATUS[status], np.int8),
            "failed_step": np.full(k, -1, np.int32), "fallbacks": np.zeros(k, np.int32),
            "messages": {}, "sim_seconds": 0.0, "start_steps": 0, "output_names": ()}


def failed_chunk(payload: Payload, k: int, message: str) -> dict:
    """``k`` runs that failed together with ``message`` (a build or a worker failure)."""
    sys = payload.system
    out = empty_chunk(k, sys.nstates, sys.ninputs, 0, "error")
    out["messages"] = {message: list(range(k))}
    return out


def run_chunk(payload: Payload, task: tuple[int, int, int, int, int]) -> dict:
    """Runs ``lo .. hi-1`` of parameter set p, noise level q, seed s: the arrays of
    :func:`empty_chunk`, filled; ``messages`` maps each error message to the runs (chunk
    positions) it ended."""
    p, q, s, lo, hi = task
    built = built_plan(payload, p, q)
    if isinstance(built, str):
        return failed_chunk(payload, hi - lo, built)
    plan, sys = built.plan, payload.system
    n, nx, nu = plan.n, sys.nstates, sys.ninputs
    names = plan.scores(payload.starts[:1], plan.rows[:1]).error_names
    out = empty_chunk(hi - lo, nx, nu, len(names), "ok")
    out["output_names"] = tuple(n_[len("error_"):] for n_ in names)
    X, M = np.empty((n + 1, nx)), np.empty((n + 1, plan.m0.size))
    U = np.empty((n, nu))
    for i, j in enumerate(range(lo, hi)):
        try:
            W = draw_noise(np.random.default_rng(run_seed(payload.seeds[s], j)), plan.noise, n)
            started = time.perf_counter()
            bad = plan.rollout.run(payload.starts[j], plan.m0, plan.per_step, W, X, M, U)
            out["sim_seconds"] += time.perf_counter() - started
            out["start_steps"] += n
            if built.fallback is not None:
                out["fallbacks"][i] = np.count_nonzero(M[1:, built.fallback])
            if bad is not None:
                out["status"][i], out["failed_step"][i] = STATUS["non_finite"], bad
                continue
            _score(out, i, plan, X, U, built.limits)
        except Exception as exc:  # one run's failure is that run's result
            out["status"][i] = STATUS["error"]
            out["messages"].setdefault(_failure(exc), []).append(i)
    return out


def _rows_scores(plan, X: np.ndarray, lo: int, hi: int):
    """The law's scores of the states X[lo:hi] against their reference rows."""
    rows = plan.rows if plan.rows.shape[0] == 1 else plan.rows[lo:hi]
    return plan.scores(X[lo:hi], rows)


def _entered(plan, X: np.ndarray, lo: int, conv: np.ndarray) -> int:
    """The first step after which the run stays converged, given ``conv`` of the steps
    lo..n (the last block): earlier blocks are scored only while the run was converged
    all through the later ones."""
    while True:
        out = np.flatnonzero(~conv)
        if out.size:
            return lo + int(out[-1]) + 1
        if lo == 0:
            return 0
        hi, lo = lo, max(0, lo - SCORED_BLOCK)
        sc = _rows_scores(plan, X, lo, hi)
        conv = converged(sc.position_error, sc.heading_error)


def _score(out: dict, i: int, plan, X: np.ndarray, U: np.ndarray, limits) -> None:
    """Scores of one finished run: final errors, convergence and when, input use. The
    steps are scored backwards from tf, a block at a time, until the last one outside
    the tolerances (a run that ends outside them: the last block alone)."""
    n = X.shape[0] - 1
    lo = max(0, n + 1 - SCORED_BLOCK)
    last = _rows_scores(plan, X, lo, n + 1)
    pos, head = last.position_error, last.heading_error
    conv = converged(pos, head)
    out["final_states"][i] = X[-1]
    out["position_error"][i], out["heading_error"][i] = pos[-1], head[-1]
    if last.tracking_error is not None:
        out["output_errors"][i] = last.tracking_error[-1]
    out["converged"][i] = conv[-1]
    if conv[-1]:
        out["time_to_converge"][i] = _entered(plan, X, lo, conv) * plan.dt
    out["max_abs_u"][i] = np.max(np.abs(U), axis=0)
    for k, (lo, hi) in enumerate(limits):
        if math.isinf(lo) and math.isinf(hi):
            continue
        u = U[:, k]
        at = (u >= hi - SATURATION_TOLERANCE * max(1.0, abs(hi))) | \
            (u <= lo + SATURATION_TOLERANCE * max(1.0, abs(lo)))
        out["saturated"][i, k] = np.count_nonzero(at) * plan.dt
