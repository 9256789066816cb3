"""What the tracker families share (flatctl.trackers._common): the linearization along the
reference (exact Jacobians of the RK4 step, against finite differences), the reference's
sample times, the weights, and the system they need.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flatctl as fc
from flatctl.errors import InputError, ModelError

QM, RM = np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2)
BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}


@pytest.fixture(scope="module")
def eu_course():
    return fc.extended_unicycle(), fc.course_reference()


@pytest.fixture(scope="module")
def lqr(eu_course):
    sys_, traj = eu_course
    return fc.lqr_tracker(sys_, traj, QM, RM, dt=0.1, bounds=BOUNDS)


@pytest.mark.parametrize("build", [fc.lqr_tracker, fc.mpc_tracker])
def test_trackers_need_a_system(eu_course, build):
    _, traj = eu_course
    extra = {"N": 5} if build is fc.mpc_tracker else {}
    with pytest.raises(ModelError, match="needs a flatctl System; got str"):
        build("extended-unicycle", traj, QM, RM, dt=0.1, **extra)


def test_weights_and_sample_times_refuse_text(eu_course, lqr):
    sys_, traj = eu_course
    with pytest.raises(ModelError, match="Q must be numbers"):
        fc.lqr_tracker(sys_, traj, "10", RM, dt=0.1)
    for times, match in [(["a"], "sample times in seconds"), ([math.nan], "finite sample"),
                         ([0.5], "at least two equally spaced")]:
        with pytest.raises(InputError, match=match):
            lqr.reference_rows(None, times)
    assert lqr.reference_rows(None, [0.0]).shape[0] == 1    # the design grid's first sample


DT, NOISE = 0.1, math.sqrt(0.2)


def test_finite_differences_confirm_the_jacobians(eu, course):
    x, u = course.at(3.0)
    A, B = fc.trackers.discrete_jacobians(eu, x.reshape(-1, 1), u.reshape(-1, 1), DT)
    step = fc.compile.rk4_function(eu)
    f = lambda x, u: np.asarray(step(x, u, [], DT)).ravel()
    h = 1e-6
    Afd = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(4)])
    Bfd = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(2)])
    assert np.abs(Afd - A[0]).max() < 1e-8 and np.abs(Bfd - B[0]).max() < 1e-8
