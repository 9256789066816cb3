"""FlatnessResult.to_control(): python-control's flat system from flatctl's derivation.

``control.flatsys.point_to_point`` plans on the FlatSystem built from the derivative
chain (forward) and the flat parametrization (reverse); the planned inputs, integrated
by scipy through the system's own right-hand side, must reach the planned states. Models:
the extended unicycle (3.6), and from TOML model files a cart with mass and friction
(parameters) and a car with curvature input driven backwards (the direction keyword).
The car with a steering angle delta (theta' = v tan(delta) / L) is not in this class: its
input enters through tan(delta), not affinely, so z^(r) = b + J u does not hold and
flatness() says so; its curvature form kappa = tan(delta) / L is.
"""

from __future__ import annotations

import control.flatsys as fs
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import flatctl as fc
from flatctl.errors import ModelError, NotFlatError

from _support import EXAMPLES

#: solve_ivp settings of the independent integration of the planned inputs.
IVP = {"rtol": 1e-10, "atol": 1e-12, "method": "DOP853"}
#: Its global error: each step keeps its local error under atol + rtol |x| ~ 5e-10
#: (|x| <= 5 here); over the ~100 steps of a smooth 5 s run the sum stays under 1e-7
#: (measured: 1e-10 for the cars, 9e-12 for the cart).
IVP_TOL = 1e-7
#: forward(reverse(flag)) reproduces the flag up to a few roundings of sqrt/atan2.
ROUND_TRIP_TOL = 1e-12

CART = """
name = "cart"
states = ["x", "v"]
inputs = ["F"]
parameters = ["m", "c"]
positive = ["m", "c"]

[dynamics]
x = "v"
v = "(F - c*v)/m"

[flatness]
outputs = ["x"]
"""

CAR = """
name = "car"
states = ["x", "y", "theta", "v"]
inputs = ["a", "{steer}"]
{parameters}
[dynamics]
x = "v*cos(theta)"
y = "v*sin(theta)"
theta = "{turn}"
v = "a"

[flatness]
outputs = ["x", "y"]
"""
CURVATURE_CAR = CAR.format(steer="kappa", parameters="", turn="v*kappa")
STEERING_CAR = CAR.format(steer="delta", parameters='parameters = ["L"]\npositive = ["L"]',
                          turn="v*tan(delta)/L")


def flat_of(text: str):
    model = fc.loads_model(text)
    return fc.flatness(model.system, list(model.outputs))


def replay(fsys, traj, x0, T, params=None):
    """Integrate x' = f(x, u(t)) (the FlatSystem's update function) with the planned
    u(t) by scipy; states at 101 times, against the plan's own."""
    t = np.linspace(0.0, T, 101)
    u_of = lambda s: traj.eval([s])[1][:, 0]
    sol = solve_ivp(lambda s, x: fsys.updfcn(s, x, u_of(s), params), (0.0, T), x0,
                    t_eval=t, **IVP)
    return sol.y, traj.eval(t)[0]


def test_point_to_point_on_the_extended_unicycle():
    flat = fc.flatness(fc.extended_unicycle(), ["x", "y"])
    fsys = flat.to_control()
    assert isinstance(fsys, fs.FlatSystem)
    assert fsys.state_labels == ["x", "y", "v", "theta"] and fsys.output_labels == ["x", "y"]
    assert fsys.input_labels == ["a", "omega"]
    x0, xf, T = [0.0, 0.0, 1.0, 0.0], [5.0, 2.0, 1.0, 0.0], 5.0
    traj = fs.point_to_point(fsys, [0.0, T], x0, [0.0, 0.0], xf, [0.0, 0.0],
                             basis=fs.PolyFamily(6))
    x, u = traj.eval([0.0, T])
    np.testing.assert_allclose(x[:, 0], x0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(x[:, 1], xf, rtol=0, atol=1e-12)
    np.testing.assert_allclose(u, 0.0, rtol=0, atol=1e-12)
    integrated, planned = replay(fsys, traj, x0, T)
    assert np.max(np.abs(integrated[:, -1] - xf)) < IVP_TOL
    assert np.max(np.abs(integrated - planned)) < IVP_TOL   # the whole path, not only the ends
    assert planned[2].min() > 0.5  # it drives forward, away from the singular set v = 0


def test_forward_and_reverse_are_inverse():
    fsys = fc.flatness(fc.extended_unicycle(), ["x", "y"]).to_control()
    rng = np.random.default_rng(4)
    for _ in range(20):
        x = rng.normal(size=4)
        x[2] = abs(x[2]) + 0.1  # direction +1 drives forward: v > 0
        x[3] = np.arctan2(np.sin(x[3]), np.cos(x[3]))
        u = rng.normal(size=2)
        flag = fsys.forward(x, u)
        assert [len(z) for z in flag] == [3, 3]  # (z, z', z'') of each output: r = (2, 2)
        back_x, back_u = fsys.reverse(flag)
        np.testing.assert_allclose(back_x, x, rtol=0, atol=ROUND_TRIP_TOL)
        np.testing.assert_allclose(back_u, u, rtol=0, atol=ROUND_TRIP_TOL)
    with pytest.raises(ModelError, match=r"lengths \[3, 3\]"):
        fsys.reverse([[0.0, 1.0], [0.0, 1.0]])


def test_cart_from_a_model_file_with_parameters():
    flat = flat_of(CART)
    with pytest.raises(ModelError, match=r"missing \['m', 'c'\]"):
        flat.to_control()
    fsys = flat.to_control(params={"m": 2.0, "c": 0.5})
    assert fsys.params == {"m": 2.0, "c": 0.5}
    T = 2.0
    traj = fs.point_to_point(fsys, [0.0, T], [0.0, 0.0], [0.0], [1.0, 0.0], [0.0],
                             basis=fs.PolyFamily(6))
    integrated, planned = replay(fsys, traj, [0.0, 0.0], T)
    assert np.max(np.abs(integrated[:, -1] - [1.0, 0.0])) < IVP_TOL
    assert np.max(np.abs(integrated - planned)) < IVP_TOL
    # F = m xdd + c xd: the rest-to-rest quintic x = 10 s^3 - 15 s^4 + 6 s^5, s = t / T
    s = 0.3
    xd = (30 * s**2 - 60 * s**3 + 30 * s**4) / T
    xdd = (60 * s - 180 * s**2 + 120 * s**3) / T**2
    assert traj.eval([s * T])[1][0, 0] == pytest.approx(2.0 * xdd + 0.5 * xd, rel=1e-9)
    # parameters given to python-control per call override the defaults
    heavy = fs.point_to_point(fsys, [0.0, T], [0.0, 0.0], [0.0], [1.0, 0.0], [0.0],
                              basis=fs.PolyFamily(6), params={"m": 4.0, "c": 0.5})
    assert heavy.eval([s * T])[1][0, 0] == pytest.approx(4.0 * xdd + 0.5 * xd, rel=1e-9)


def test_curvature_car_driven_backwards():
    flat = flat_of(CURVATURE_CAR)
    assert flat.parametrization.direction == 1
    fsys = flat.to_control(direction=-1)  # re-derived: v = -sqrt(xd^2 + yd^2)
    x0, xf, T = [0.0, 0.0, 0.0, -1.0], [-5.0, -2.0, 0.0, -1.0], 5.0
    traj = fs.point_to_point(fsys, [0.0, T], x0, [0.0, 0.0], xf, [0.0, 0.0],
                             basis=fs.PolyFamily(6))
    integrated, planned = replay(fsys, traj, x0, T)
    assert np.max(np.abs(integrated[:, -1] - xf)) < IVP_TOL
    assert np.max(np.abs(integrated - planned)) < IVP_TOL
    assert planned[3].max() < -0.5  # v < 0: reversing all the way
    with pytest.raises(ModelError, match="direction"):
        flat.to_control(direction=0)


def test_what_cannot_be_built_says_why():
    model = fc.loads_model(STEERING_CAR)
    with pytest.raises(NotFlatError, match="not affine in the inputs"):
        fc.flatness(model.system, list(model.outputs), reformulate=False)  # tan(delta)
    msd = fc.load_model(EXAMPLES / "mass_spring_damper.toml").system
    speed = fc.flatness(msd, ["v"])  # r = 1 < 2 states: zero dynamics, no parametrization
    assert speed.parametrization is None
    with pytest.raises(NotFlatError, match="no parametrization"):
        speed.to_control(params={"k": 1.0, "c": 1.0})


def test_forward_checks_its_arguments():
    fsys = fc.flatness(fc.extended_unicycle(), ["x", "y"]).to_control()
    with pytest.raises(ModelError, match=r"state of 4 values .* got 3 and 2"):
        fsys.forward([0.0, 0.0, 1.0], [0.0, 0.0])
