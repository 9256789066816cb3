"""The time budget of the symbolic steps (flatctl.verify._budget): "unknown" naming the
step, never a hang -- even when the timer's signal is swallowed once.
"""

from __future__ import annotations

import contextlib
import signal
import time

import pytest
import sympy as sp

from flatctl.symbolic import System
from flatctl.verify import verify_lyapunov


def test_the_budget_answers_unknown_in_time():
    x, y, th = sp.symbols("x y theta", real=True)
    k1 = sp.Symbol("k1", positive=True)
    sys = System.create("u", [x, y, th], ["v", "omega"],
                        [sp.Symbol("v") * sp.cos(th), sp.Symbol("v") * sp.sin(th),
                         sp.Symbol("omega")], ["k1"], positive=["k1"])
    law = {"v": -k1 * (x * sp.cos(th) + y * sp.sin(th)), "omega": -th}
    start = time.monotonic()
    res = verify_lyapunov(sys, (x**2 + y**2 + th**2 + x * y + k1 * th)**8, law, timeout=3)
    assert time.monotonic() - start < 30          # a hang guard, not a speed test
    assert res.status == "unknown" and res.unknown_steps


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="no interval timer here")
def test_a_swallowed_time_signal_fires_again():
    # the timer's OutOfTime can land where Python ignores exceptions (a gc callback, a
    # __del__): simulated by code that swallows it; the budget still ends the step
    from flatctl.verify._budget import REARM_SECONDS, Budget

    def swallows_once():
        with contextlib.suppress(Exception):   # standing in for a gc callback
            time.sleep(2.0)
        time.sleep(2.0)     # without a second signal this would run its full 2 s
        return "finished"

    budget = Budget(0.1)
    start = time.monotonic()
    assert budget.run("swallowing step", swallows_once, default="cut") == "cut"
    assert time.monotonic() - start < 1.0 + REARM_SECONDS
    assert budget.exhausted == ["swallowing step"]
    time.sleep(3 * REARM_SECONDS)   # the step's exit cancelled the timer: no stray signal
