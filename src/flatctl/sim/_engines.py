"""Where a sweep's chunks run: this process's threads, or Dask.

- ``"threads"`` (the default): a thread pool of this process. The rollouts and the
  scoring run in C through ctypes, which releases the GIL, so threads use every core
  with nothing to install and nothing to serialize.
- ``"sync"``: one chunk after the other in the calling thread (debugging, baselines).
- ``"dask"``: a ``dask.distributed.LocalCluster`` started for the sweep (one process per
  core, one thread each) and closed after it; an address ``"tcp://host:8786"`` or a
  ``dask.distributed.Client`` uses an existing cluster. The payload is scattered once
  to every worker; each worker rebuilds the compiled laws from their specs.

Every engine calls the same :func:`flatctl.sim._sweepjobs.run_chunk` on the same tasks,
so the numbers are the same on every engine, bit for bit. A chunk whose worker fails (a
lost worker, a payload that does not unpickle) comes back as runs with status
``error`` and the failure's message, never as a lost or fatal chunk.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed

from ..errors import InputError
from ._sweepjobs import Payload, failed_chunk, forget, run_chunk

__all__ = ["EngineUnavailableError", "ENGINES", "engine_name", "map_chunks", "progress_bar"]

#: The names ``scheduler=`` takes (besides a Dask address or Client).
ENGINES = ("threads", "sync", "dask")
#: A sweep longer than this many start-steps shows a progress bar when ``progress=None``.
PROGRESS_AFTER_START_STEPS = 2 * 10**7


class EngineUnavailableError(InputError):
    """The engine asked for cannot run here (Dask not installed, no scheduler at the
    address); the command line exits with status 3."""

    exit_status = 3


def _is_client(obj) -> bool:
    return all(hasattr(obj, m) for m in ("submit", "gather", "scatter"))


def engine_name(scheduler) -> str:
    """``'threads'``, ``'sync'``, ``'dask'`` (a LocalCluster), ``'dask:ADDRESS'`` or
    ``'dask:client'``; an InputError for anything else."""
    if scheduler is None or scheduler == "threads":
        return "threads"
    if scheduler in ("sync", "dask"):
        return str(scheduler)
    if isinstance(scheduler, str) and "://" in scheduler:
        return f"dask:{scheduler}"
    if _is_client(scheduler):
        return "dask:client"
    raise InputError(f"scheduler must be one of {ENGINES}, a Dask scheduler address such as "
                     f"'tcp://10.0.0.5:8786', or a dask.distributed.Client; got "
                     f"{scheduler!r:.60}. Fix: scheduler='dask' for a local cluster.")


class _TextProgress:
    """Progress of a sweep on stderr in tenths (when tqdm is not installed)."""

    def __init__(self, total: int):
        self.total, self.done, self.shown = total, 0, 0

    def update(self, n: int = 1) -> None:
        self.done += n
        tenth = 10 * self.done // max(self.total, 1)
        if tenth > self.shown:
            self.shown = tenth
            print(f"sweep: {self.done}/{self.total} runs", file=sys.stderr, flush=True)

    def close(self) -> None:
        pass


def progress_bar(progress: bool | None, runs: int, start_steps: int):
    """A tqdm bar over runs (a line on stderr each tenth without tqdm), or None: shown when
    ``progress`` is True, or None and the sweep is longer than
    :data:`PROGRESS_AFTER_START_STEPS`."""
    show = progress if progress is not None else start_steps > PROGRESS_AFTER_START_STEPS
    if not show:
        return None
    try:
        from tqdm.auto import tqdm
    except ImportError:
        return _TextProgress(runs)
    return tqdm(total=runs, unit="run", desc="sweep")


def map_chunks(payload: Payload, tasks: Sequence[tuple], scheduler, workers: int | None,
               on_result: Callable[[tuple, dict], None]) -> dict:
    """Run every task on the engine ``scheduler`` names; ``on_result(task, chunk)`` for each
    as it finishes (in the calling thread). Returns ``{"engine", "workers"}``."""
    name = engine_name(scheduler)
    if name == "sync":
        for task in tasks:
            on_result(task, run_chunk(payload, task))
        forget(payload.token)
        return {"engine": "sync", "workers": 1}
    if name == "threads":
        count = max(1, int(workers or os.cpu_count() or 1))
        _threads(payload, tasks, count, on_result)
        return {"engine": "threads", "workers": count}
    if not payload.factory.portable:
        raise InputError("This controller has no spec another process can rebuild it from "
                         "(a controller object of an unregistered kind). Fix: pass its "
                         "spec (controller.to_spec() of a registered kind), or a factory "
                         "function params -> controller, or use scheduler='threads'.")
    return _dask(payload, tasks, scheduler, workers, on_result)


def _threads(payload, tasks, count, on_result) -> None:
    try:
        with ThreadPoolExecutor(max_workers=count, thread_name_prefix="flatctl-sweep") as pool:
            futures = {pool.submit(run_chunk, payload, t): t for t in tasks}
            try:
                for fut in as_completed(futures):
                    task = futures[fut]
                    try:
                        chunk = fut.result()
                    except Exception as exc:  # a lost chunk is reported, never dropped
                        chunk = failed_chunk(payload, task[4] - task[3],
                                             f"worker failure: {type(exc).__name__}: {exc}")
                    on_result(task, chunk)
            except KeyboardInterrupt:
                for fut in futures:
                    fut.cancel()
                raise
    finally:
        forget(payload.token)


def _client(scheduler, workers):
    """(client, things to close) for ``scheduler``."""
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise EngineUnavailableError(
            f"scheduler={scheduler!r} needs Dask: it is not installed. Fix: pip install "
            "'flatctl[dask]' (dask[distributed]), or use scheduler='threads'.") from None
    if _is_client(scheduler):
        return scheduler, []
    if scheduler == "dask":
        # every listener on the loopback interface only: nothing on the network can
        # reach the scheduler or the workers (and no dashboard at all)
        cluster = LocalCluster(n_workers=max(1, int(workers or os.cpu_count() or 1)),
                               threads_per_worker=1, processes=True, host="127.0.0.1",
                               dashboard_address=None, silence_logs=logging.ERROR)
        client = Client(cluster)
        return client, [client, cluster]
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise EngineUnavailableError(f"No Dask scheduler answers at {scheduler!r}: {exc}. "
                                     "Fix: start one (dask scheduler) or check the "
                                     "address.") from None
    return client, [client]


def _reason(fut) -> str:
    """Why a Dask future did not finish: its exception, or its status (cancelled)."""
    try:
        exc = fut.exception()
    except Exception as why:  # a cancelled future has no exception to give
        exc = why
    return f"{type(exc).__name__}: {exc}"


def _dask(payload, tasks, scheduler, workers, on_result) -> dict:
    client, closers = _client(scheduler, workers)
    from dask.distributed import as_completed as dask_completed
    try:
        count = len(client.scheduler_info().get("workers", {}))
        shared = client.scatter(payload, broadcast=True, hash=False)
        futures = client.map(run_chunk, [shared] * len(tasks), list(tasks), pure=False)
        index = {f.key: t for f, t in zip(futures, tasks)}
        try:
            for fut in dask_completed(futures):
                task = index[fut.key]
                if fut.status == "finished":
                    chunk = fut.result()
                else:  # a lost worker, a payload that does not unpickle: per-run errors
                    chunk = failed_chunk(payload, task[4] - task[3],
                                         f"worker failure: {_reason(fut)}")
                fut.release()
                on_result(task, chunk)
        except KeyboardInterrupt:
            client.cancel(futures)
            raise
        with contextlib.suppress(Exception):  # a worker gone by now has nothing to forget
            client.run(forget, payload.token)
        return {"engine": engine_name(scheduler), "workers": count}
    finally:
        for obj in closers:
            obj.close()
