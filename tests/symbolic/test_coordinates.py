"""Change of coordinates: (3.9) derived from (3.7) + (3.8); goal frame; bad inverses."""

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl import ModelError


def test_polar_dynamics_equal_3_9():
    polar = fc.polar_coordinates(fc.unicycle())
    rho, alpha, _delta, v, w = (polar[n] for n in ("rho", "alpha", "delta", "v", "omega"))
    book = sp.Matrix([-v * sp.cos(alpha), v * sp.sin(alpha) / rho - w, v * sp.sin(alpha) / rho])
    assert sp.simplify(polar.f - book) == sp.zeros(3, 1)
    assert polar.state_names == ("rho", "alpha", "delta")
    assert rho.is_nonnegative
    assert any("chain rule" in n for n in polar.notes)


def test_polar_dynamics_numeric_cross_check():
    """Finite differences of (3.8) along a unicycle trajectory match (3.9)."""
    polar = fc.polar_coordinates()
    f = sp.lambdify([*polar.states, *polar.inputs], list(polar.f))
    rng = np.random.default_rng(3)
    for _ in range(20):
        x, y, th = rng.uniform(-2, 2, 3)
        v, w = rng.uniform(-1, 1, 2)
        h = 1e-6

        def polar_of(x, y, th):
            a = np.arctan2(y, x) - th + np.pi
            return np.array([np.hypot(x, y), a, a + th])
        p0 = polar_of(x, y, th)
        p1 = polar_of(x + h * v * np.cos(th), y + h * v * np.sin(th), th + h * w)
        fd = (p1 - p0) / h
        np.testing.assert_allclose(fd, f(*p0, v, w), rtol=1e-4, atol=1e-5)


def test_goal_frame_is_the_same_problem():
    g = fc.goal_frame()
    _x, _y, th, v, w = (g[n] for n in ("x", "y", "theta", "v", "omega"))
    assert sp.simplify(g.f - sp.Matrix([v * sp.cos(th), v * sp.sin(th), w])) == sp.zeros(3, 1)
    assert set(g.parameter_names) == {"x_g", "y_g", "theta_g"}
    # polar coordinates of the goal-frame system still give (3.9)
    p = fc.polar_coordinates(g)
    assert sp.simplify(p.f[0] + p["v"] * sp.cos(p["alpha"])) == 0


def test_goal_frame_rotates_by_transpose():
    """A point one metre ahead of a goal facing +y is at (1, 0) in the goal frame."""
    xg, yg, thg = 2.0, -1.0, np.pi / 2
    ex, ey, eth = fc.goal_frame_map(sp.Float(2.0), sp.Float(0.0), sp.Float(np.pi / 2),
                                    (xg, yg, thg))
    assert abs(float(ex) - 1.0) < 1e-12 and abs(float(ey)) < 1e-12 and abs(float(eth)) < 1e-12


def test_wrong_inverse_is_refused():
    sys = fc.unicycle()
    rho, alpha, delta = sp.Symbol("rho", nonnegative=True), *sp.symbols("alpha delta")
    x, y, th = sys["x"], sys["y"], sys["theta"]
    forward = {"rho": sp.sqrt(x**2 + y**2), "alpha": sp.atan2(y, x) - th + sp.pi,
               "delta": sp.atan2(y, x) + sp.pi}
    wrong = {"x": rho * sp.cos(delta), "y": -rho * sp.sin(delta), "theta": delta - alpha}
    with pytest.raises(ModelError, match="does not invert"):
        fc.change_coordinates(sys, ["rho", "alpha", "delta"], forward, wrong)


def test_change_coordinates_validation():
    sys = fc.unicycle()
    with pytest.raises(ModelError, match="3 states but 2"):
        fc.change_coordinates(sys, ["a", "b"], {}, {})
    with pytest.raises(ModelError, match="misses"):
        fc.change_coordinates(sys, ["a", "b", "c"], {"a": sys["x"]}, {})
    with pytest.raises(ModelError, match="repeat old ones"):
        fc.change_coordinates(sys, ["x", "b", "c"], {}, {})
    with pytest.raises(ModelError, match="needs states"):
        fc.polar_coordinates(fc.System.create("s", ["q"], [], [0]))


def test_linear_change_exact():
    x, y, u = sp.symbols("x y u")
    sys = fc.System.create("chain", ["x", "y"], ["u"], {"x": y, "y": u})
    a, b = sp.symbols("a b")
    new = fc.change_coordinates(sys, ["a", "b"], {"a": x + y, "b": y}, {"x": a - b, "y": b})
    assert sp.simplify(new.f - sp.Matrix([new["b"] + new["u"], new["u"]])) == sp.zeros(2, 1)
