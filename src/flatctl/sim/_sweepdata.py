"""A sweep's result: the per-run arrays gathered from chunks, the labelled Dataset, its
summary and its netCDF file.

Every per-run variable has the dimensions (parameter names or ``param_set``, ``noise_std``,
``seed``, ``start``) and one scalar per run -- per state, input and output a variable of
its own (``final_x``, ``max_abs_v``, ``error_y``) -- so ``ds.to_dataframe()`` is one row
per run. Error messages are kept once each, in ``attrs['messages']``, and indexed per
run by ``error``; ``status`` follows the CF flag convention (``flag_values``,
``flag_meanings``). Coordinates and codes are 32-bit or smaller, so netCDF 3 (scipy)
stores the Dataset unchanged.
"""

from __future__ import annotations

import itertools
import json
import math
import time
import warnings

import numpy as np

from .._version import __version__
from ._results import CONVERGED_HEADING, CONVERGED_POSITION
from ..errors import ControllerFallbackWarning
from ._sweepjobs import STATUS

__all__ = ["RUN_DIMS", "Runs", "dataset", "save_sweep", "sweep_summary", "warn_failures"]

#: The dimensions of every run after the parameter dimensions.
RUN_DIMS = ("noise_std", "seed", "start")


class Runs:
    """The per-run arrays (parameter set, noise level, seed, start), filled by chunks."""

    def __init__(self, sys, shape: tuple[int, int, int, int]):
        nx, nu = sys.nstates, sys.ninputs
        self.shape = shape
        nan = lambda *extra: np.full((*shape, *extra), np.nan)
        self.arrays = {"final_states": nan(nx), "position_error": nan(),
                       "heading_error": nan(), "converged": np.zeros(shape, bool),
                       "time_to_converge": nan(), "max_abs_u": nan(nu), "saturated": nan(nu),
                       "status": np.full(shape, STATUS["not_run"], np.int8),
                       "failed_step": np.full(shape, -1, np.int32),
                       "fallbacks": np.zeros(shape, np.int32),
                       "error": np.full(shape, -1, np.int32)}
        self.output_names: tuple[str, ...] = ()
        self.messages: list[str] = []
        self.done, self.sim_seconds, self.start_steps = 0, 0.0, 0

    def put(self, task, chunk: dict) -> None:
        p, q, s, lo, hi = task
        where = (p, q, s, slice(lo, hi))
        if chunk["output_names"] and "output_errors" not in self.arrays:
            self.output_names = tuple(chunk["output_names"])
            self.arrays["output_errors"] = np.full((*self.shape, len(self.output_names)),
                                                   np.nan)
        for key, arr in self.arrays.items():
            if key == "error":
                continue
            value = chunk.get(key)
            if value is not None and (key != "output_errors" or value.shape[1] == arr.shape[-1]):
                arr[where] = value
        for message, positions in chunk["messages"].items():
            if message not in self.messages:
                self.messages.append(message)
            self.arrays["error"][p, q, s, lo + np.asarray(positions, dtype=int)] = \
                self.messages.index(message)
        self.done += hi - lo
        self.sim_seconds += chunk["sim_seconds"]
        self.start_steps += chunk["start_steps"]

    def repeat_noise_free(self, levels) -> None:
        """Runs without noise ran for the first seed only: the same for every seed."""
        for q, level in enumerate(levels):
            if level == 0:
                for arr in self.arrays.values():
                    arr[:, q, 1:] = arr[:, q, :1]


def dataset(runs: Runs, m: dict):
    import xarray as xr
    sys, dims, sets = m["sys"], m["dims"], m["sets"]
    if dims is not None:
        pdims = [d for d, _ in dims]
        pshape = [len(v) for _, v in dims]
        coords: dict = {d: np.asarray(v) for d, v in dims}
    else:
        pdims, pshape = ["param_set"], [len(sets)]
        coords = {"param_set": np.arange(len(sets), dtype=np.int32)}
        for name in sets[0]:
            coords[name] = ("param_set", np.asarray([s[name] for s in sets]))
    coords.update(noise_std=np.asarray(m["levels"]),
                  seed=np.asarray(m["seeds"], dtype=np.int32),
                  start=np.arange(len(m["starts"]), dtype=np.int32))
    run_dims = (*pdims, *RUN_DIMS)

    def grid(arr):
        return arr.reshape(*pshape, *arr.shape[1:])

    a = runs.arrays
    data: dict = {
        "converged": (run_dims, grid(a["converged"]), {
            "long_name": "converged at tf", "position_tolerance": CONVERGED_POSITION,
            "heading_tolerance": CONVERGED_HEADING}),
        "time_to_converge": (run_dims, grid(a["time_to_converge"]), {
            "units": "s", "long_name": "first time after which the run stays converged"}),
        "position_error": (run_dims, grid(a["position_error"]), {"long_name": "at tf"}),
        "heading_error": (run_dims, grid(a["heading_error"]), {"units": "rad",
                                                               "long_name": "at tf"}),
        "status": (run_dims, grid(a["status"]), {
            "flag_values": np.arange(len(STATUS), dtype=np.int8),
            "flag_meanings": " ".join(STATUS)}),
        "failed_step": (run_dims, grid(a["failed_step"]), {
            "long_name": "first step with a non-finite state (-1: none)"}),
        "fallbacks": (run_dims, grid(a["fallbacks"]), {
            "long_name": "steps on which the controller applied its documented fallback"}),
        "error": (run_dims, grid(a["error"]), {
            "long_name": "index into the messages attribute (-1: none)"}),
    }
    for k, name in enumerate(runs.output_names):
        data[f"error_{name}"] = (run_dims, grid(a["output_errors"][..., k]),
                                 {"long_name": f"{name} minus its reference at tf"})
    for k, name in enumerate(sys.state_names):
        data[f"final_{name}"] = (run_dims, grid(a["final_states"][..., k]), {"long_name": "at tf"})
        data[f"x0_{name}"] = (("start",), m["starts"].states[:, k], {"long_name": "start"})
    for k, name in enumerate(sys.input_names):
        data[f"max_abs_{name}"] = (run_dims, grid(a["max_abs_u"][..., k]),
                                   {"long_name": f"max |{name}| commanded"})
        data[f"saturated_{name}"] = (run_dims, grid(a["saturated"][..., k]), {
            "units": "s", "long_name": f"time {name} is commanded at a limit (NaN: none)"})
    return xr.Dataset(data, coords=coords, attrs=_attrs(runs, m))


def _attrs(runs: Runs, m: dict) -> dict:
    factory, meta = m["factory"], m["meta"]
    seconds = time.perf_counter() - m["wall"]
    return {
        "title": f"flatctl sweep: {factory.label} on {m['sys'].name}",
        "system": m["sys"].name, "controller": factory.label,
        "controller_spec": json.dumps(factory.describe(), default=str),
        "fixed_params": json.dumps(m["fixed"]), "tf": float(m["tf"]), "dt": float(m["dt"]),
        "steps": int(m["steps"]), "backend": m["backend"], "engine": meta["engine"],
        "workers": int(meta["workers"]), "chunk_size": int(m["chunk_size"]),
        "starts": json.dumps(m["starts"].to_json()),
        "seeding": "noise of start j under seed s: default_rng(SeedSequence(s, spawn_key="
                   "(j,))), the same draws for every parameter set and noise level",
        "messages": json.dumps(runs.messages), "wall_seconds": seconds,
        "sim_seconds": runs.sim_seconds, "start_steps": int(runs.start_steps),
        "start_steps_per_second": runs.start_steps / seconds if seconds > 0 else 0.0,
        "flatctl_version": __version__,
    }


def _failed(status: np.ndarray) -> int:
    """Runs that ran and failed (a run that never started is not run, not failed)."""
    return int(((status != STATUS["ok"]) & (status != STATUS["not_run"])).sum())


def warn_failures(ds) -> None:
    bad = _failed(ds.status.values)
    if bad:
        messages = json.loads(ds.attrs["messages"])
        first = f" (first: {messages[0]})" if messages else ""
        warnings.warn(f"{bad} of {ds.status.size} sweep runs failed{first}; see the status, "
                      "failed_step and error variables.", RuntimeWarning, stacklevel=3)
    fell = int((ds.fallbacks.values > 0).sum()) if "fallbacks" in ds else 0
    if fell:
        warnings.warn(f"the controller fell back on {int(ds.fallbacks.values.sum())} steps in "
                      f"{fell} of {ds.status.size} sweep runs (its documented fallback was "
                      "applied there); see the fallbacks variable. Fix: more iterations, "
                      "starts nearer the reference, or looser bounds.",
                      ControllerFallbackWarning, stacklevel=3)


def sweep_summary(ds) -> dict:
    """A plain dict of a sweep (JSON-able): counts by status, and one row per parameter
    set and noise level -- converged fraction, time to converge (median, max), max |u|
    and mean time at a limit per input.
    """
    pdims = [d for d in ds.converged.dims if d not in RUN_DIMS]
    inputs = [v[len("max_abs_"):] for v in ds.data_vars if v.startswith("max_abs_")]
    labels = [c for c in ds.coords if c not in ds.dims and "param_set" in ds[c].dims]
    rows = []
    for idx in itertools.product(*[range(ds.sizes[d]) for d in [*pdims, "noise_std"]]):
        one = ds.isel(dict(zip([*pdims, "noise_std"], idx)))
        ttc = one.time_to_converge.values
        ttc = ttc[np.isfinite(ttc)]
        row = {d: _plain(one[d].values) for d in [*pdims, *labels, "noise_std"]}
        row.update(runs=int(one.converged.size),
                   converged_fraction=float(one.converged.values.mean()),
                   failed=_failed(one.status.values),
                   not_run=int((one.status.values == STATUS["not_run"]).sum()),
                   fallback_runs=int((one.fallbacks.values > 0).sum())
                   if "fallbacks" in one else 0,
                   time_to_converge_median=float(np.median(ttc)) if ttc.size else None,
                   time_to_converge_max=float(ttc.max()) if ttc.size else None,
                   max_abs_u={u: _reduce(np.max, one[f"max_abs_{u}"].values) for u in inputs},
                   saturated_mean={u: _reduce(np.mean, one[f"saturated_{u}"].values)
                                   for u in inputs})
        rows.append(row)
    status = ds.status.values
    a = ds.attrs
    return {"system": a["system"], "controller": a["controller"],
            "dims": {d: int(n) for d, n in ds.sizes.items()}, "runs": int(status.size),
            "status": {w: int((status == c).sum()) for w, c in STATUS.items()},
            "converged_fraction": float(ds.converged.values.mean()),
            "fallback_runs": int((ds.fallbacks.values > 0).sum()) if "fallbacks" in ds else 0,
            "messages": json.loads(a["messages"]), "table": rows, "tf": a["tf"],
            "dt": a["dt"], "engine": a["engine"], "workers": a["workers"],
            "chunk_size": a["chunk_size"], "wall_seconds": a["wall_seconds"],
            "start_steps": a["start_steps"],
            "start_steps_per_second": a["start_steps_per_second"]}


def _reduce(how, values: np.ndarray) -> float | None:
    """``how`` over the finite values (None when there are none: no limit, all failed)."""
    finite = values[np.isfinite(values)]
    return float(how(finite)) if finite.size else None


def _plain(value):
    v = value.item() if hasattr(value, "item") else value
    return v if not isinstance(v, float) or math.isfinite(v) else None



def save_sweep(ds, path, *, force: bool = False):
    """Write a sweep as netCDF 3 (xarray's scipy engine: no library beyond scipy),
    through the checked, atomic writer (never over a file unless ``force``); read it
    back with ``xarray.open_dataset(path)``. Returns the path."""
    from .._files import check_flag, output_folder, write_file
    path, force = output_folder(path, "path"), check_flag(force)
    return write_file(path, bytes(ds.to_netcdf(engine="scipy")), force=force)
