"""Sweeps: every combination of parameter sets, noise levels, seeds and starts, scored.

:func:`sweep` runs the closed loop of :func:`flatctl.sim.simulate` for the product
parameter sets x noise levels x seeds x starts, on this process's threads or on Dask
(:mod:`flatctl.sim._engines`), and returns an ``xarray.Dataset`` labelled by those
dimensions (:mod:`flatctl.sim._sweepdata`). Chunks of runs are the unit of work
(:mod:`flatctl.sim._sweepjobs`); their noise is seeded by (seed, start index), so a sweep
gives the same numbers on every engine and for every chunk size, bit for bit.
"""

from __future__ import annotations

import itertools
import math
import time
import uuid
from collections.abc import Mapping

import numpy as np

from ..errors import InputError, ModelError
from . import _inputs as _setup
from ._engines import engine_name, map_chunks, progress_bar
from ._starts import StartSet
from ._sweepdata import Runs, dataset, warn_failures
from ._sweepjobs import (CallableFactory, InstanceFactory, LawFactory, Payload, RecipeFactory,
                         SpecFactory)

__all__ = ["SWEEP_CHUNK_START_STEPS", "SweepInterrupted", "sweep", "sweep_bytes"]

#: Start-steps a chunk of the default size holds: about a second of work per task
#: (0.1-0.3 us a start-step, rollout and scoring), far above Dask's ~1 ms per task.
SWEEP_CHUNK_START_STEPS = 4 * 10**6
#: Fewest chunks per worker a default chunk size leaves (to share the work evenly).
_CHUNKS_PER_WORKER = 4


class SweepInterrupted(KeyboardInterrupt):
    """Ctrl-C during :func:`sweep`: carries the Dataset of the runs finished
    (``.partial``; the others have status ``not_run``)."""

    def __init__(self, partial, done: int, requested: int):
        super().__init__(f"sweep interrupted after {done} of {requested} runs")
        self.partial, self.done, self.requested = partial, done, requested


# ---------------------------------------------------------------- arguments
def _factory(controller, backend: str):
    """A picklable factory for ``controller``: a spec, a compiled law or a function."""
    if isinstance(controller, Mapping):
        return SpecFactory(dict(controller))
    recipe = getattr(controller, "recipe", None)
    if isinstance(recipe, tuple) and len(recipe) == 2 and callable(recipe[0]):
        return RecipeFactory(recipe)
    if hasattr(controller, "law") and hasattr(controller, "function"):
        from ..compile import CompiledLaw, CONTROLLER_KINDS, StatefulCompiledLaw
        spec = controller.to_spec() if callable(getattr(controller, "to_spec", None)) else {}
        if spec.get("kind") in CONTROLLER_KINDS:
            return SpecFactory(spec)
        if type(controller) in (CompiledLaw, StatefulCompiledLaw):
            ref = controller.default_reference if controller.law.reference else None
            return LawFactory(controller.law, dict(controller.params), ref, backend)
        return InstanceFactory(controller)
    if callable(controller):
        return CallableFactory(controller)
    raise ModelError(f"controller must be a controller spec (dict), a compiled controller or "
                     f"a factory function params -> controller; got {type(controller).__name__}"
                     f" {controller!r:.60}.")


def _values(name: str, value) -> list:
    """The values swept for ``name`` (numbers, or strings for options)."""
    seq = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if not seq:
        raise InputError(f"params[{name!r}] has no values. Fix: give at least one.")
    out: list[float | str] = []
    for v in seq:
        if isinstance(v, str):
            out.append(v)
            continue
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)) \
                or not math.isfinite(v):
            raise InputError(f"params[{name!r}] must be finite numbers (or option words); got "
                             f"{v!r}.")
        out.append(float(v))
    kinds = {isinstance(v, str) for v in out}
    if len(kinds) > 1:
        raise InputError(f"params[{name!r}] mixes words and numbers {seq!r:.80}: one swept "
                         "name takes numbers (a gain, a limit) or option words (a method), "
                         "not both. Fix: e.g. [0.4, 0.8] or ['rti', 'sqp'].")
    return out


def _parameter_table(params):
    """(dims [(name, values)] or None, sets [dict], fixed dict): a mapping sweeps the
    product of its sequences (scalars are fixed); a sequence of dicts lists the sets."""
    if params is None:
        return None, [{}], {}
    if isinstance(params, Mapping):
        fixed = {k: _values(k, v)[0] for k, v in params.items()
                 if not isinstance(v, (list, tuple, np.ndarray))}
        dims = [(k, _values(k, v)) for k, v in params.items() if k not in fixed]
        sets = [dict(zip([d for d, _ in dims], combo))
                for combo in itertools.product(*[vals for _, vals in dims])]
        return dims, [{**fixed, **s} for s in sets], fixed
    sets = [dict(s) for s in params]
    if not sets or any(set(s) != set(sets[0]) for s in sets):
        raise InputError("params as a list needs one or more dicts with the same names, e.g. "
                         "[{'k1': 0.2, 'k2': 0.4}, {'k1': 0.4, 'k2': 0.8}].")
    return None, [{k: _values(k, v)[0] for k, v in s.items()} for s in sets], {}


def _split(sets, sys, factory):
    """Per set: (controller values, plant values or None), names checked."""
    plant = set(sys.parameter_names)
    known = None if factory.names is None else set(factory.names)
    names = set().union(*sets)
    if isinstance(factory, InstanceFactory) and names - plant:
        raise InputError("A controller object without a rebuildable spec cannot take "
                         f"parameter sets {sorted(names - plant)}. Fix: pass its spec or a "
                         "factory function params -> controller.")
    unknown = sorted(n for n in names if n not in plant and known is not None
                     and n not in known)
    if unknown:
        raise InputError(f"params names {unknown}, which are neither parameters of the "
                         f"controller ({sorted(known or ())}) nor of {sys.name!r} "
                         f"({sorted(plant)}). Fix: sweep those names.")
    # words are options of a builder (an MPC's method); gains and plant values are numbers
    words = sorted({k for s in sets for k, v in s.items() if isinstance(v, str)
                    and (k in plant or not isinstance(factory, (RecipeFactory,
                                                                CallableFactory)))})
    if words:
        raise InputError(f"params {words} take numbers here (gains, limits, plant values); "
                         "got words. Fix: e.g. params={'k1': [0.4, 0.8]}.")
    out = []
    for s in sets:
        ctrl = {k: v for k, v in s.items() if k not in plant or (known and k in known)}
        pv = {k: v for k, v in s.items() if k in plant}
        missing = [n for n in sys.parameter_names if n not in pv]
        if missing:
            raise ModelError(f"{sys.name!r} has parameters {list(sys.parameter_names)}; "
                             f"params gives no value for {missing}. Fix: params={{"
                             f"{missing[0]!r}: value, ...}} (a number fixes it).")
        out.append((ctrl, pv or None))
    return out


def _count(values) -> int | None:
    """len(values) without materializing a range or generator (None: unknown)."""
    try:
        return len(values)
    except TypeError:
        return None


def _job_size(params, seeds, noise_std, starts) -> int:
    """The runs of a sweep, counted before any list of them is made."""
    if params is None:
        sets = 1
    elif isinstance(params, Mapping):
        sets = math.prod(_count(v) or 1 for v in params.values()
                         if isinstance(v, (list, tuple, np.ndarray)))
    else:
        sets = _count(params) or 1
    n_seeds = int(seeds) if isinstance(seeds, (int, np.integer)) and \
        not isinstance(seeds, bool) and seeds > 0 else (_count(seeds) or 1)
    levels = int(np.size(noise_std)) or 1
    return sets * n_seeds * levels * max(len(starts), 1)


def _seeds(seeds) -> tuple[int, ...]:
    values = list(range(seeds)) if isinstance(seeds, (int, np.integer)) and \
        not isinstance(seeds, bool) else list(seeds)
    if not values or any(isinstance(s, bool) or not isinstance(s, (int, np.integer))
                         or not 0 <= s < 2**31 for s in values):
        raise InputError(f"seeds must be a count K >= 1 (seeds 0 .. K-1) or integers in "
                         f"[0, 2**31); got {seeds!r}.")
    return tuple(int(s) for s in values)


def _noise(noise_std) -> tuple[float, ...]:
    levels = np.atleast_1d(np.asarray(noise_std, dtype=float))
    if levels.ndim != 1 or levels.size == 0 or not np.all(np.isfinite(levels)) \
            or np.any(levels < 0):
        raise InputError(f"noise_std must be a standard deviation >= 0 or a list of them (one "
                         f"level each, applied to every input); got {noise_std!r}.")
    return tuple(float(v) for v in levels)


def _portable(reference):
    """A Trajectory without its problem and solver stats (they do not pickle); the
    same rows on every engine."""
    from ..planning import Trajectory
    if isinstance(reference, Trajectory):
        return Trajectory(reference.system, reference.time, reference.states,
                          reference.inputs, cost=reference.cost, params=reference.params,
                          interpolation=reference.interpolation,
                          substeps=reference.substeps)
    return reference


def _chunk_size(chunk_size, n_starts: int, steps: int, jobs: int, workers: int) -> int:
    if chunk_size is not None:
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, (int, np.integer)) \
                or chunk_size < 1:
            raise InputError(f"chunk_size must be an integer >= 1 (starts per task); got "
                             f"{chunk_size!r}.")
        return min(int(chunk_size), n_starts)
    size = max(1, min(n_starts, SWEEP_CHUNK_START_STEPS // max(steps, 1)))
    if jobs * math.ceil(n_starts / size) < _CHUNKS_PER_WORKER * workers:
        size = max(1, n_starts // math.ceil(_CHUNKS_PER_WORKER * workers / jobs))
    return size


# ---------------------------------------------------------------- public API
def sweep(sys, controller, *, starts, tf: float, dt: float, params=None, seeds=1,
          noise_std=0.0, reference=None, backend: str = "auto", scheduler=None,
          workers: int | None = None, chunk_size: int | None = None,
          progress: bool | None = None):
    """Closed-loop runs for every parameter set x noise level x seed x start, scored.

    The result is an ``xarray.Dataset``: a labelled n-d array is what a product of sweeps
    is (select a gain set with ``ds.sel(k1=0.4)``, reduce over starts with
    ``ds.converged.mean("start")``), a tidy pandas DataFrame (one row per run) is one
    ``ds.to_dataframe()`` away, and ``ds.to_netcdf(path, engine="scipy")`` stores it
    with no library beyond scipy.

    Parameters
    ----------
    sys : System
        The plant.
    controller : dict, compiled controller or callable
        A controller spec (``PoseController(...).to_spec()``, a registered kind), a
        compiled controller (its spec is used when its kind is registered; a
        :func:`~flatctl.compile.compile_law` law is compiled again from its symbolic law;
        a TV-LQR or MPC tracker is built again from its ``recipe``, and parameter sets
        may override the builder's scalar arguments such as the MPC's ``N`` or
        ``method``; any other controller object runs as it is on this process's threads,
        without parameter sets), or a factory ``f(**values) -> controller`` (any
        controller family, on any engine). Workers build the compiled law from this;
        native handles are never pickled.
    starts : StartSet or array_like, shape (n, nx)
        Initial states (:func:`box_starts`, :func:`grid_starts`, :func:`sublevel_starts`).
    tf, dt : float
        Horizon and sample period (s), as for :func:`simulate`.
    params : mapping or sequence of mappings, optional
        ``{name: [values]}`` sweeps the product of the lists (one dimension per name;
        a scalar fixes a value), ``[{name: value}, ...]`` lists parameter sets (dimension
        ``param_set``). Names are the controller's (its spec's ``params``/``options``, a
        law's parameters, a factory's keywords) or the plant's (``sys.parameters``).
    seeds : int or sequence of int
        K (seeds 0 .. K-1) or the seeds. The noise of start j under seed s is drawn from
        ``default_rng(SeedSequence(s, spawn_key=(j,)))`` (:func:`run_seed`): the same for
        every parameter set and noise level.
    noise_std : float or sequence of float
        Noise levels (dimension ``noise_std``), each the std of the Gaussian noise added
        to every input. Runs without noise do not depend on the seed: they run once and
        are repeated along ``seed``.
    reference : optional
        As for :func:`simulate` (a Trajectory for a tracker).
    backend : {"auto", "c", "vm"}
    scheduler : None, "threads", "sync", "dask", a Dask address or Client
        Where the chunks run (:mod:`flatctl.sim._engines`); default this process's
        threads.
    workers : int, optional
        Threads, or the processes of ``scheduler="dask"`` (default: the cores).
    chunk_size : int, optional
        Starts per task (default: about :data:`SWEEP_CHUNK_START_STEPS` start-steps, and
        at least four tasks per worker).
    progress : bool, optional
        A progress bar on stderr (tqdm when installed): None shows it on sweeps longer
        than :data:`~flatctl.sim._engines.PROGRESS_AFTER_START_STEPS` start-steps.

    Returns
    -------
    xarray.Dataset
        Dimensions: the swept parameter names (or ``param_set``), ``noise_std``, ``seed``,
        ``start``. Per run: ``converged``, ``time_to_converge`` (s; NaN if not
        converged), ``position_error``, ``heading_error`` and ``error_<output>`` at tf,
        ``final_<state>``, ``max_abs_<input>``, ``saturated_<input>`` (s at a limit; NaN
        for an input without one), ``status`` (0 ok, 1 non_finite, 2 error, 3 not_run),
        ``failed_step`` (first non-finite step, else -1), ``error`` (index into
        ``attrs['messages']``, else -1). Per start: ``x0_<state>``. ``attrs``: the
        controller spec, tf, dt, engine, chunk size, seeding rule, timings.

    Raises
    ------
    InputError, ModelError
        Bad arguments (checked before anything runs); a Dask scheduler that is not
        installed or does not answer (:class:`EngineUnavailableError`).
    SweepInterrupted
        Ctrl-C; ``.partial`` holds the runs finished.

    Examples
    --------
    >>> import flatctl as fc
    >>> ds = fc.sweep(fc.unicycle(), fc.PoseController().to_spec(), starts=[[-1, 0, 0]],
    ...               params={"k1": [0.4, 0.8]}, tf=40.0, dt=0.01, backend="vm")
    >>> ds.converged.values.ravel().tolist(), ds.sizes["k1"]
    ([True, True], 2)
    """
    wall = time.perf_counter()
    if workers is not None and (isinstance(workers, bool)
                                or not isinstance(workers, (int, np.integer)) or workers < 1):
        raise InputError(f"workers must be an integer >= 1 (or None: one per core); got "
                         f"{workers!r}. Fix: e.g. workers=2.")
    factory = _factory(controller, backend)
    start_set = starts if isinstance(starts, StartSet) else \
        StartSet(np.asarray(starts, dtype=float), sys.state_names)
    _check_bytes(sys, _job_size(params, seeds, noise_std, start_set.states))  # before any list
    if start_set.states.shape[1] != sys.nstates:
        raise ModelError(f"starts have {start_set.states.shape[1]} columns; {sys.name!r} has "
                         f"{sys.nstates} states {list(sys.state_names)}.")
    dims, sets, fixed = _parameter_table(params)
    split = _split(sets, sys, factory)
    seed_list, levels, n = _seeds(seeds), _noise(noise_std), _setup.steps(tf, dt)
    payload = Payload(uuid.uuid4().hex, sys, factory, tuple(c for c, _ in split),
                      tuple(p for _, p in split), levels, seed_list, start_set.states,
                      float(tf), float(dt), _portable(reference), backend)
    _check_bytes(sys, len(sets) * len(levels) * len(seed_list) * len(start_set))
    tasks, width, todo = _tasks(len(sets), levels, len(seed_list), len(start_set), n,
                                chunk_size, workers)
    runs = Runs(sys, (len(sets), len(levels), len(seed_list), len(start_set)))
    m = {"sys": sys, "factory": factory, "dims": dims, "sets": sets, "fixed": fixed,
         "levels": levels, "seeds": seed_list, "starts": start_set, "tf": tf, "dt": dt,
         "steps": n, "backend": backend, "chunk_size": width, "wall": wall,
         "meta": {"engine": engine_name(scheduler), "workers": 0}}
    bar = progress_bar(progress, todo, todo * n)

    def on_result(task, chunk):
        runs.put(task, chunk)
        if bar is not None:
            bar.update(task[4] - task[3])

    try:
        m["meta"] = map_chunks(payload, tasks, scheduler, workers, on_result)
    except KeyboardInterrupt:
        raise SweepInterrupted(dataset(runs, m), runs.done, todo) from None
    finally:
        if bar is not None:
            bar.close()
    runs.repeat_noise_free(levels)
    ds = dataset(runs, m)
    warn_failures(ds)
    return ds


def sweep_bytes(sys, runs: int) -> int:
    """Estimated bytes of a sweep's result: per run the final state, max |u| and time at a
    limit per input, five scores, the codes (the outputs' errors at most nx more).

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> sweep_bytes(unicycle(), 10**6)
    122000000
    """
    return runs * (8 * (2 * sys.nstates + 2 * sys.ninputs + 4) + 10)


def _check_bytes(sys, runs: int) -> None:
    size = sweep_bytes(sys, runs)
    if size > _setup.MAX_RESULT_BYTES:
        fit = _setup.MAX_RESULT_BYTES * runs // size
        raise InputError(f"A sweep of {runs} runs needs about {size / 2**30:.1f} GiB for its "
                         f"result (limit MAX_RESULT_BYTES = "
                         f"{_setup.MAX_RESULT_BYTES / 2**30:.0f} GiB). Fix: at most {fit} runs "
                         "per call (fewer starts, seeds or parameter sets); run several "
                         "sweeps and save each (save_sweep).")


def _tasks(P: int, levels, S: int, N: int, steps: int, chunk_size, workers):
    """(tasks (p, q, s, lo, hi), chunk size, runs to do): runs without noise only for
    the first seed (they do not depend on it)."""
    import os
    jobs = [(p, q, s) for p in range(P) for q in range(len(levels)) for s in range(S)
            if levels[q] > 0 or s == 0]
    width = _chunk_size(chunk_size, N, steps, len(jobs), int(workers or os.cpu_count() or 1))
    tasks = [(p, q, s, lo, min(lo + width, N)) for p, q, s in jobs for lo in range(0, N, width)]
    return tasks, width, len(jobs) * N
