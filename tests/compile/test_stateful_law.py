"""A stateful compiled law and threads: ``step`` and ``reset`` refuse to run while another
thread is inside one (CallError naming ``copy()``), so no update is ever lost or mixed;
``copy()`` gives each thread its own controller and memory.

The calls are interleaved as finely as CPython allows (``sys.setswitchinterval``).
"""

from __future__ import annotations

import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import sympy as sp

from flatctl.compile import FlatTracker, KinematicTracker, PoseController, StatefulCompiledLaw
from flatctl.errors import CallError
from flatctl.laws import FeedbackLaw

THREADS = 8
CALLS = 1500          # per thread


@pytest.fixture
def fine_switching():
    """Switch threads every microsecond (CPython's default is 5 ms)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(old)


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


def _counter() -> StatefulCompiledLaw:
    """u = s, s <- s + x dt: the memory counts the steps taken with x = dt = 1."""
    x, s, dt = sp.symbols("x s dt", real=True)
    law = FeedbackLaw("counter", (x,), (), (), ("u",), (s,), memory=(s,),
                      memory_next=(s + x * dt,), step=dt)
    return StatefulCompiledLaw(law, {})


ONE = np.array([1.0])


@pytest.mark.usefixtures("fine_switching")
def test_a_step_while_another_thread_is_inside_one_is_refused_and_changes_nothing():
    c = _counter()
    c.step(ONE, None, 1.0)
    c._guard.acquire()               # another thread is inside step (held deterministically)
    try:
        errors = []

        def intruder():
            for call in (lambda: c.step(ONE, None, 1.0), lambda: c.reset(5.0),
                         lambda: c.reset()):
                try:
                    call()
                except CallError as exc:
                    errors.append(str(exc))
        t = threading.Thread(target=intruder)
        t.start()
        t.join()
    finally:
        c._guard.release()
    assert len(errors) == 3
    assert all("used from two threads at once" in e and "copy()" in e for e in errors)
    np.testing.assert_array_equal(c.memory, [1.0])        # the refused calls left it alone
    assert c.step(ONE, None, 1.0)[0] == 1.0 and c.memory[0] == 2.0


@pytest.mark.usefixtures("fine_switching")
def test_a_kinematic_tracker_refuses_concurrent_steps_too():
    kin = KinematicTracker(kp=2.0, kd=2.0)
    ref = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    kin.step(np.zeros(3), ref, 0.1)
    before = kin.v
    kin._guard.acquire()
    try:
        with ThreadPoolExecutor(1) as pool:
            err = pool.submit(lambda: kin.step(np.zeros(3), ref, 0.1)).exception()
    finally:
        kin._guard.release()
    assert isinstance(err, CallError) and "KinematicTracker" in str(err)
    assert kin.v == before


@pytest.mark.usefixtures("fine_switching")
def test_8_threads_stepping_one_controller_never_lose_or_mix_an_update():
    """Every step either runs whole or is refused: the memory counts exactly the steps
    that returned, and each returned the count before it (0, 1, 2, ... once each)."""
    c = _counter()
    c.reset(0.0)

    def work(_):
        got, refused = [], 0
        for _ in range(CALLS):
            try:
                got.append(float(c.step(ONE, None, 1.0)[0]))
            except CallError:
                refused += 1
        return got, refused
    results = _in_threads(work)
    returned = sorted(u for got, _ in results for u in got)
    assert len(returned) + sum(r for _, r in results) == THREADS * CALLS
    assert returned == [float(k) for k in range(len(returned))]
    assert c.memory[0] == len(returned)


@pytest.mark.usefixtures("fine_switching")
def test_a_copy_per_thread_gives_each_the_serial_trajectory():
    kin = KinematicTracker(kp=2.0, kd=2.0)
    X, R = _rows(300, 3, 1) * 0.1, _rows(300, 6, 2) * 0.1
    R[:, 2] += 1.0
    serial = kin.copy()
    want = np.array([serial.step(x, r, 0.05) for x, r in zip(X, R)])
    copies = [kin.copy() for _ in range(THREADS)]
    got = _in_threads(lambda k: np.array([copies[k].step(x, r, 0.05) for x, r in zip(X, R)]))
    for g in got:
        np.testing.assert_array_equal(g, want)
    assert kin.memory is None                   # the original never stepped


@pytest.mark.usefixtures("fine_switching")
def test_copy_keeps_parameters_memory_and_default_reference_but_shares_nothing():
    c = _counter()
    c.step(ONE, None, 1.0)
    d = c.copy()
    assert d.memory[0] == 1.0 and d.params == c.params and d.law is c.law
    d.step(ONE, None, 1.0)
    assert (c.memory[0], d.memory[0]) == (1.0, 2.0)
    pose = PoseController(goal=(1.0, 2.0, 0.5))
    twin = pose.copy()
    x = np.array([0.3, -0.2, 0.1])
    assert twin.goal == pose.goal and np.array_equal(twin(x), pose(x))
    trk = FlatTracker(kp=2.0, kd=2.0)
    kin = trk.kinematic
    kin.reset(0.7)
    other = trk.copy()
    assert other.kinematic is not kin and other.kinematic.v == 0.7
