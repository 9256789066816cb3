"""The sampled region of attraction (flatctl.sim.estimate_roa_sampled).

Known answers: the pose law (3.11) without saturation converges from every start of the
box, so the largest ball is the box's inscribed one (exactly its half-width); with omega
clipped to 0.45 rad/s the robot starting ahead of the goal turns at the limit for so long
that it misses tf = 40 s, and the estimate stops at the nearest such failure -- checked
against an independent Monte Carlo of the same starts.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flatctl as fc
from flatctl.errors import InputError, ModelError
from flatctl.sim import box_starts, estimate_roa_sampled, monte_carlo, simulate

from _support import wrap_pi

BOX = {"x": (-3.0, 3.0), "y": (-3.0, 3.0), "theta": (-math.pi, math.pi)}
CLIPPED = fc.PoseController(k1=1.0, omega_max=0.45)      # v_max 0.5 m/s (the course's)


def _distance(states):
    """|x - 0| with theta's difference wrapped to (-pi, pi]: plain numpy."""
    s = np.asarray(states)
    return np.sqrt(s[:, 0] ** 2 + s[:, 1] ** 2 + wrap_pi(s[:, 2]) ** 2)


def test_the_unsaturated_law_fills_the_box_ball():
    free = fc.PoseController(k1=1.0, v_max=100.0, omega_max=100.0)
    est = fc.estimate_roa_sampled(free, fc.unicycle(), BOX, 150, periodic=["theta"],
                                  tf=30.0, dt=0.01, seed=1)
    assert (est.level, est.limited_by, est.box_level_method) == (3.0, "box", "exact")
    assert est.failures == 0 and est.first_failure is None and est.samples == 150
    states = box_starts(fc.unicycle(), BOX, 150, seed=1).states
    assert np.array_equal(est.starts, states)
    np.testing.assert_allclose(est.levels, _distance(states), rtol=1e-15, atol=1e-15)
    assert est.inside == int((_distance(states) < 3.0).sum()) and 0 < est.inside < 150
    doc = est.to_json()
    assert doc["level"] == 3.0 and doc["first_failure"] is None and doc["failures"] == 0


@pytest.fixture(scope="module")
def clipped():
    return fc.estimate_roa_sampled(CLIPPED, fc.unicycle(), BOX, 200, periodic=["theta"],
                                   tf=40.0, dt=0.01, seed=0)


def test_the_clipped_law_stops_at_its_nearest_failure(clipped):
    est = clipped
    mc = monte_carlo(fc.unicycle(), CLIPPED, est.starts, tf=40.0, dt=0.01, progress=False)
    assert np.array_equal(est.converged, mc.converged)
    d = _distance(est.starts)
    nearest = int(np.argmin(np.where(mc.converged, np.inf, d)))
    f = est.first_failure
    assert f is not None and f.index == nearest and f.status == "not_converged"
    assert est.limited_by == "failure" and est.level == f.level
    assert f.level == pytest.approx(d[nearest], rel=1e-15)
    assert f.level < 1.0 < est.box_level == 3.0       # a failure close to the goal
    assert mc.converged[d < est.level].all() and est.inside == int((d < est.level).sum())
    assert 0.2 < mc.converged_fraction < 0.8          # the clipping matters
    # the failure is real: the same start, simulated alone, is not there at tf
    res = simulate(fc.unicycle(), CLIPPED, list(f.state), tf=40.0, dt=0.01)
    assert res.converged is False
    assert f.position_error == res.final_position_error
    unclipped = fc.PoseController(k1=1.0, omega_max=100.0)
    assert simulate(fc.unicycle(), unclipped, list(f.state), tf=40.0, dt=0.01).converged


def test_a_sublevel_set_of_a_given_V():
    sys = fc.unicycle()
    x, y = sys["x"], sys["y"]
    free = fc.PoseController(k1=1.0, v_max=100.0, omega_max=100.0)
    est = fc.estimate_roa_sampled(free, sys, BOX, 60, V=x**2 + y**2, periodic=["theta"],
                                  tf=30.0, dt=0.01)
    # the smallest x^2 + y^2 on the faces x = +-3, y = +-3 is 9 (at y = 0 or x = 0)
    assert est.box_level_method == "sampled" and 9.0 <= est.box_level < 9.01
    assert est.level == est.box_level and est.failures == 0
    np.testing.assert_allclose(est.levels, est.starts[:, 0] ** 2 + est.starts[:, 1] ** 2,
                               rtol=1e-14)


def test_the_laws_own_V_is_the_closed_form_3_10(clipped):
    sys = fc.unicycle()
    est = fc.estimate_roa_sampled(CLIPPED, sys, BOX, 40, V="V", periodic=["theta"], tf=40.0,
                                  dt=0.01)
    s = est.starts
    alpha = wrap_pi(np.arctan2(s[:, 1], s[:, 0]) - s[:, 2] + math.pi)
    delta = wrap_pi(alpha + s[:, 2])
    V = (s[:, 0] ** 2 + s[:, 1] ** 2) / 2 + (alpha**2 + 0.8 * delta**2) / 2   # k3 = 0.8
    np.testing.assert_allclose(est.levels, V, rtol=1e-12)
    assert est.V == "the law's diagnostic 'V'"
    with pytest.raises(ModelError, match="diagnostics"):
        fc.estimate_roa_sampled(CLIPPED, sys, BOX, 4, V="W", tf=1.0, dt=0.1)


def test_one_parameter_set_only():
    with pytest.raises(InputError, match="one parameter set"):
        fc.estimate_roa_sampled(CLIPPED, fc.unicycle(), BOX, 4, tf=1.0, dt=0.1,
                                params={"k1": [0.4, 0.8]})


def test_roa_refuses_no_boundary_samples():
    with pytest.raises(InputError, match="boundary_samples must be an integer >= 1"):
        estimate_roa_sampled(fc.PoseController(), fc.unicycle(),
                             {"x": (-1, 1), "y": (-1, 1), "theta": (-1, 1)}, 4,
                             tf=1.0, dt=0.1, boundary_samples=0)
