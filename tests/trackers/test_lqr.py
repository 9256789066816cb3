"""The time-varying LQR of section 3.1: gains against an independent numpy Riccati
recursion and python-control's dlqr, the reference input on the reference, the DARE far
from the end, refusals, and its generated C against Python.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flatctl as fc
from flatctl.codegen import find_compiler, generate_c, verify_c
from flatctl.errors import ModelError
from flatctl.trackers import lqr_tracker, tv_lqr_gains
from flatctl.trackers.lqr import riccati_gains

#: The issue's problem: weights, bounds, sample time, noise of the course.
Q, R = [10.0, 10.0, 1.0, 1.0], [1.0, 1.0]
BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
DT, NOISE = 0.1, math.sqrt(0.2)
needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")


def test_gains_match_an_independent_recursion_and_dlqr(eu, course):
    times, K, P = tv_lqr_gains(eu, course, Q, R, dt=DT)
    assert times.size == 182 and K.shape == (182, 2, 4) and P.shape == (182, 4, 4)
    A, B = fc.trackers.discrete_jacobians(eu, *course.at(times), DT)
    Qm, Rm = np.diag(Q), np.diag(R)
    Pk, worst = Qm, 0.0
    for k in range(times.size - 2, -1, -1):       # numpy, step by step
        Kk = np.linalg.solve(Rm + B[k].T @ Pk @ B[k], B[k].T @ Pk @ A[k])
        Pk = Qm + A[k].T @ Pk @ (A[k] - B[k] @ Kk)
        worst = max(worst, float(np.abs(Kk - K[k]).max()))
    assert worst < 1e-10
    control = pytest.importorskip("control")
    _, Kf, _ = tv_lqr_gains(eu, course, Q, R, dt=DT, frozen=True)
    Kd, _, _ = control.dlqr(A[40], B[40], Qm, Rm)
    assert np.abs(Kf[40] - Kd).max() < 1e-8


def test_lqr_on_the_reference_commands_the_reference_input(eu, course):
    trk = lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS)
    rows = trk.reference_rows(None, trk.times)
    assert rows.shape == (182, 4 + 2 + 8)
    for k in (0, 50, 120):
        u_d = np.clip(rows[k, 4:6], [-0.5, -1.0], [0.5, 1.0])
        assert np.allclose(trk(rows[k, :4], rows[k]), u_d)


def test_riccati_gains_converge_to_the_dare_far_from_the_end():
    A = np.array([[[1.0, 0.1], [0.0, 1.0]]] * 300)
    B = np.array([[[0.0], [0.1]]] * 300)
    K, _ = riccati_gains(A, B, np.eye(2), np.eye(1), np.eye(2))
    # far from the end the recursion has converged to the DARE's gain
    Kd, _ = fc.trackers.lqr.dare_gains(A[:1], B[:1], np.eye(2), np.eye(1))
    assert np.abs(K[0] - Kd[0]).max() < 1e-9


def test_frozen_gains_refuse_an_uncontrollable_point(eu):
    stop = fc.Trajectory(eu, [0.0, 1.0], np.zeros((4, 2)), np.zeros((2, 2)))
    with pytest.raises(ModelError, match="stabilizable"):
        tv_lqr_gains(eu, stop, Q, R, dt=0.5, frozen=True)


@needs_cc
def test_lqr_c_equals_python(eu, course, tmp_path):
    lqr = lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS)
    generate_c(lqr, tmp_path, "lqr")
    report = verify_c(tmp_path, "lqr", controller=lqr, n_random=2000)
    assert report.passed, report.report()
    assert report.max_mixed_error < 1e-12


#: The same weights as matrices (the trackers take diagonals and matrices alike).
QM, RM = np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2)


@pytest.fixture(scope="module")
def eu_course():
    return fc.extended_unicycle(), fc.course_reference()


@pytest.mark.parametrize("kwargs, match", [
    (dict(bounds={"a": 1}), r"bounds\['a'\] must be a pair"),
    (dict(bounds=[("a", (-1, 1))]), "bounds must be a mapping"),
])
def test_lqr_refuses_malformed_bounds(eu_course, kwargs, match):
    sys_, traj = eu_course
    with pytest.raises(ModelError, match=match):
        fc.lqr_tracker(sys_, traj, QM, RM, dt=0.1, **kwargs)
