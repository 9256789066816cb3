"""The compiled-controller protocol: the law, frozen parameters, the CasADi functions
(names, sizes) and their embedding in another function.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from flatctl import laws
from flatctl.compile import FlatTracker, PoseController
from flatctl.laws import FeedbackLaw


@pytest.fixture(scope="module")
def pose():
    return PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0, goal=(0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def trk():
    return FlatTracker(kp=(2.0, 2.0), kd=(2.0, 2.0), v_min=1e-4)


def test_the_compiled_controller_protocol(pose, trk):
    assert pose.law.name == "pose" and isinstance(pose.law, FeedbackLaw)
    assert dict(pose.params) == {"k1": 0.4, "k2": 0.8, "k3": 0.8, "v_max": 0.5,
                                 "omega_max": 1.0, "rho_eps": laws.POSE_RHO_EPS}
    with pytest.raises(TypeError):
        pose.params["k1"] = 1.0
    f = pose.function
    assert isinstance(f, ca.Function) and f.is_a("SXFunction")
    assert (f.name_in(), f.name_out(), f.size1_in(0), f.size1_in(1)) == (["x", "r"], ["u"], 3, 3)
    x, g = np.array([1.0, -2.0, 0.4]), np.array([0.5, 0.5, 1.0])
    np.testing.assert_allclose(np.asarray(f(x, g)).ravel(), pose(x, goal=g), rtol=0,
                               atol=1e-15)
    k = trk.kinematic.function
    assert (k.name_in(), k.name_out()) == (["x", "r", "m", "dt"], ["u", "m_next"])
    u, m = k([0.0, 0.0, 0.0], [0, 0, 1.0, 0, 0, 0], 1.0, 0.1)
    assert float(u[0]) == float(m) == 1.0
    assert trk.function.size1_in(0) == 4 and trk.kinematic.law.memory[0].name == "v"
    xs = ca.SX.sym("x", 3)
    embedded = ca.Function("embedded", [xs], [f(xs, g)])
    assert embedded.n_instructions() > 0
    np.testing.assert_allclose(np.asarray(embedded(x)).ravel(), pose(x, goal=g), rtol=0,
                               atol=1e-15)
