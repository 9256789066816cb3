"""flatctl.sim.compare_trackers: the course's four trackers on the same noise, within the
bounds and the issue's figures, drawn; malformed arguments refused.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flatctl as fc
from flatctl.errors import ModelError
from flatctl.sim import compare_trackers
from flatctl.trackers import lqr_tracker, mpc_tracker

QM, RM = np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2)
BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}


@pytest.fixture(scope="module")
def eu_course():
    return fc.extended_unicycle(), fc.course_reference()


@pytest.fixture(scope="module")
def lqr(eu_course):
    sys_, traj = eu_course
    return fc.lqr_tracker(sys_, traj, QM, RM, dt=0.1, bounds=BOUNDS)


@pytest.mark.parametrize("kwargs, match", [
    (dict(trackers=["lqr"]), "needs at least one tracker, by name"),
    (dict(seeds=3), "seeds must be a sequence"),
    (dict(seeds=["a"]), "seeds must be a sequence"),
    (dict(timing_repeats=0), "timing_repeats must be an integer >= 1"),
])
def test_compare_refuses_malformed_arguments(eu_course, lqr, kwargs, match):
    sys_, traj = eu_course
    args = {"trackers": {"lqr": lqr}, **kwargs}
    with pytest.raises(ModelError, match=match):
        compare_trackers(sys_, traj, **args)


#: The issue's problem: weights, bounds, sample time, noise of the course.
Q, R = [10.0, 10.0, 1.0, 1.0], [1.0, 1.0]
DT, NOISE = 0.1, math.sqrt(0.2)


def test_bounds_hold_under_noise_and_tracking_matches_the_issue(eu, course):
    mpc = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS, backend="vm")
    lqr = lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS)
    trackers = {"flatness": fc.FlatTracker(kp=2, kd=2, a_max=0.5, omega_max=1.0),
                "tv-lqr": lqr, "mpc": mpc, "open loop": None}
    cmp = compare_trackers(eu, course, trackers, noise_std=NOISE, seeds=(1, 2),
                           timing_repeats=1)
    doc = cmp.to_json()["trackers"]
    for name, score in doc.items():
        assert set(score) >= {"rms_error", "max_error", "final_error",
                              "input_bound_violations", "step_us_median", "step_us_p99"}
        assert score["input_bound_violations"] == 0, name
    assert doc["mpc"]["qp_fails"] == 0 and doc["mpc"]["clips"] == 0
    seed1 = {n: s["per_seed"][0]["rms_error"] for n, s in doc.items()}
    # the issue's figures (seed 1, the demo's): MPC <= 0.045 m, TV-LQR <= 0.042 m
    assert seed1["mpc"] <= 0.045 and seed1["tv-lqr"] <= 0.042
    assert seed1["flatness"] > seed1["tv-lqr"] and seed1["open loop"] > 1.0
    U = cmp.runs["mpc"].inputs
    # inside the bounds, and on them where they are active (the polish lands there)
    assert np.all(np.abs(U[0]) <= 0.5) and np.all(np.abs(U[1]) <= 1.0)
    assert np.any(np.abs(U[1]) == 1.0)
    fig = fc.plot_comparison(cmp)
    assert len(fig.axes) == 4 and fig._repr_png_()[:4] == b"\x89PNG"
