"""A static compiled law is safe to share between threads: ``__call__`` uses buffers of the
calling thread and ``batch`` allocates its output, so 8 threads get bit for bit the serial
results (the C backend and CasADi's VM alike), and an error in one thread does not leak
into another.

The calls are interleaved as finely as CPython allows (``sys.setswitchinterval``), so a
shared buffer would show up as wrong numbers.
"""

from __future__ import annotations

import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

from flatctl.codegen import find_compiler
from flatctl.compile import FlatTracker, PARALLEL_ROWS, PoseController

THREADS = 8
CALLS = 1500          # per thread


@pytest.fixture
def fine_switching():
    """Switch threads every microsecond (CPython's default is 5 ms)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(old)


BACKENDS = ["c", "vm"] if find_compiler() is not None else ["vm"]


def _rows(n, width, seed):
    return np.random.default_rng(seed).uniform(-3.0, 3.0, (n, width))


def _in_threads(work, n=THREADS):
    """``work(k)`` for k < n, all started together; their results in order."""
    start = threading.Barrier(n)

    def run(k):
        start.wait()
        return work(k)
    with ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(run, range(n)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.usefixtures("fine_switching")
def test_one_pose_controller_called_from_8_threads_matches_serial_bit_for_bit(backend):
    pose = PoseController(backend=backend)
    X = [_rows(CALLS, 3, k) for k in range(THREADS)]
    G = [_rows(CALLS, 3, 100 + k) for k in range(THREADS)]
    serial = [np.array([pose(x, g) for x, g in zip(X[k], G[k])]) for k in range(THREADS)]
    default = [np.array([pose(x) for x in X[k]]) for k in range(THREADS)]

    def work(k):
        out = np.empty((CALLS, 2))
        for i in range(CALLS):      # alternate the given and the default goal
            out[i] = pose(X[k][i], G[k][i]) if i % 2 else pose(X[k][i])
        return out
    for k, got in enumerate(_in_threads(work)):
        want = np.where(np.arange(CALLS)[:, None] % 2 == 1, serial[k], default[k])
        np.testing.assert_array_equal(got, want)


@pytest.mark.usefixtures("fine_switching")
def test_one_tracker_called_from_8_threads_matches_serial_bit_for_bit():
    trk = FlatTracker(kp=2.0, kd=2.0)
    X = [_rows(CALLS, 4, k) for k in range(THREADS)]
    R = [_rows(CALLS, 6, 50 + k) for k in range(THREADS)]
    serial = [np.array([trk(x, r) for x, r in zip(X[k], R[k])]) for k in range(THREADS)]
    got = _in_threads(lambda k: np.array([trk(x, r) for x, r in zip(X[k], R[k])]))
    for k in range(THREADS):
        np.testing.assert_array_equal(got[k], serial[k])


@pytest.mark.usefixtures("fine_switching")
def test_errors_in_one_thread_do_not_leak_into_another():
    pose = PoseController()
    X = _rows(400, 3, 7)
    want = pose.batch(X)

    def work(k):
        out = []
        for i, x in enumerate(X):
            if k % 2:                       # odd threads feed NaN states every other call
                bad = x.copy()
                bad[i % 3] = np.nan
                with pytest.raises(ValueError, match=r"is nan"):
                    pose(bad)
            out.append(pose(x))
        return np.array(out)
    for got in _in_threads(work):
        np.testing.assert_array_equal(got, want)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("rows", [500, PARALLEL_ROWS + 1000])   # serial and split batches
@pytest.mark.usefixtures("fine_switching")
def test_one_controller_batched_from_8_threads_matches_serial_bit_for_bit(backend, rows):
    pose = PoseController(backend=backend)
    X = [_rows(rows, 3, k) for k in range(THREADS)]
    serial = [pose.batch(x) for x in X]
    for k, got in enumerate(_in_threads(lambda k: pose.batch(X[k]))):
        np.testing.assert_array_equal(got, serial[k])
