"""The pose law (3.10)/(3.11) of Example 3.2.1 and its numeric form (goal frame, wraps,
guards, saturation), against the book and a closed loop integrated here.
"""

import math

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.laws import POSE_RHO_EPS

from _support import numeric_law, pose_command, unicycle_rk4_step

GAINS = dict(k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0, rho_eps=POSE_RHO_EPS)
#: The lambdified law against its numpy closed form: the same formulas in another
#: operation order, double rounding of O(1) values.
AGREE = {"rtol": 1e-12, "atol": 1e-12}


def test_law_and_candidate_are_the_book(polar):
    rho, alpha, delta, k1, k2, k3 = (polar[n] for n in
                                     ("rho", "alpha", "delta", "k1", "k2", "k3"))
    law = fc.pose_law(polar)
    assert sp.simplify(law[polar["v"]] - k1 * rho * sp.cos(alpha)) == 0
    book_w = k2 * alpha + k1 * sp.sin(alpha) * sp.cos(alpha) / alpha * (alpha + k3 * delta)
    assert sp.simplify(law[polar["omega"]] - book_w) == 0
    V = fc.pose_lyapunov(polar)
    assert sp.simplify(V - (rho**2 / 2 + (alpha**2 + k3 * delta**2) / 2)) == 0
    assert all(polar[k].is_positive for k in ("k1", "k2", "k3"))


def lambdified_pose(saturation="clip", **gains):
    """The pose feedback law, lambdified: f(state, goal=(0, 0, 0)) -> (v, omega)."""
    f = numeric_law(fc.pose_feedback_law(saturation=saturation), gains)
    return lambda state, goal=(0.0, 0.0, 0.0): f(*state, *goal)


@pytest.fixture(scope="module")
def pose_numeric():
    return lambdified_pose(**GAINS)


def test_compiled_form_matches_3_11_away_from_the_goal(pose_numeric):
    rng = np.random.default_rng(0)
    for _ in range(200):
        state = (rng.uniform(-3, 3), rng.uniform(-3, 3), rng.uniform(-np.pi, np.pi))
        expect = pose_command(state, (0.0, 0.0, 0.0), **GAINS)[0]
        np.testing.assert_allclose(pose_numeric(state), expect, **AGREE)


@pytest.mark.parametrize("state, expect", [
    ((0.0, 0.0, 0.0), (0.0, 0.0)),                   # at the goal pose: nothing to do
    ((0.0, 0.0, 2.0), (0.0, -1.0)),                  # rho = 0: turn, -k2*2 clipped to -1
    ((1e-9, 0.0, 0.0), (0.0, 0.0)),                  # inside the ball, right heading
    ((-1.0, 0.0, 0.0), (0.4, 0.0)),                  # alpha = wrap(2 pi) = 0: v = k1 rho
    ((-1.0, 1e-300, 0.0), (0.4, 0.0)),               # the same up to 1e-300
    # heading off by pi: alpha = 0, delta on the wrap tie, which (-pi, pi] puts at +pi;
    # v = k1 rho = 0.4, omega = k1 k3 pi = 1.005... clipped to omega_max = 1
    ((1.0, 0.0, math.pi), (0.4, 1.0)),
    ((1.0, 0.0, -math.pi), (0.4, 1.0)),
])
def test_exact_at_singular_points(pose_numeric, state, expect):
    np.testing.assert_allclose(pose_numeric(state), expect, **AGREE)


def test_final_approach_turns_in_place(pose_numeric):
    v, w = pose_numeric((0.0, 0.0, 1.0))
    assert v == 0.0 and w == pytest.approx(-min(GAINS["k2"] * 1.0, 1.0))
    v, w = pose_numeric((POSE_RHO_EPS / 2, 0.0, -0.5))
    assert v == 0.0 and w == pytest.approx(GAINS["k2"] * 0.5)


def test_goal_frame_equivariance(pose_numeric):
    """Moving start and goal by the same rigid motion leaves the command unchanged."""
    rng = np.random.default_rng(1)
    for _ in range(50):
        s = rng.uniform(-2, 2, 3)
        phi, tx, ty = rng.uniform(-np.pi, np.pi), *rng.uniform(-3, 3, 2)
        c, si = np.cos(phi), np.sin(phi)
        moved = (c * s[0] - si * s[1] + tx, si * s[0] + c * s[1] + ty, s[2] + phi)
        np.testing.assert_allclose(pose_numeric(moved, (tx, ty, phi)), pose_numeric(s),
                                   atol=1e-9)


def test_scale_saturation_keeps_curvature():
    v, w = lambdified_pose("scale", **GAINS)((4.0, 3.0, 0.3))
    assert abs(v) <= 0.5 + 1e-15 and abs(w) <= 1.0 + 1e-15
    v0, w0 = lambdified_pose(**dict(GAINS, v_max=1e9, omega_max=1e9))((4.0, 3.0, 0.3))
    assert w / v == pytest.approx(w0 / v0, rel=1e-12)
    with pytest.raises(fc.ModelError, match="'clip' or 'scale'"):
        fc.pose_feedback_law(saturation="tanh")


def _rk4_closed_loop(control, x0, goal, tf=60.0, dt=0.01):
    """The unicycle under control(s, goal), held over each RK4 step (zero-order hold)."""
    s = np.array(x0, dtype=float)
    for _ in range(round(tf / dt)):
        s = unicycle_rk4_step(s, control(s, goal), dt)
    return s


@pytest.mark.parametrize("x0, goal", [
    ((-1.0, -1.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 2.5), (0.0, 0.0, 0.0)),       # at the goal position, wrong heading
    ((1.0, 2.0, 0.0), (3.0, -1.0, 1.0)),      # any goal pose
])
def test_closed_loop_reaches_goal_pose(pose_numeric, x0, goal):
    s = _rk4_closed_loop(pose_numeric, x0, goal)
    assert np.hypot(s[0] - goal[0], s[1] - goal[1]) < 1e-3
    heading = (s[2] - goal[2] + np.pi) % (2 * np.pi) - np.pi
    assert abs(heading) < 1e-2
