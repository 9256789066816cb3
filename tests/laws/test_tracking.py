"""The flatness-based tracker (3.2), (3.4) and its stateful kinematic form: the book's
formulas, higher orders, the signed floor, saturation, closed loops.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

from flatctl.errors import ModelError, NotFlatError
from flatctl.flat import extend, flatness
from flatctl.laws import (
    extended_unicycle_tracking_law,
    initial_speed,
    kinematic_tracking_law,
    tracking_law,
)
from flatctl.symbolic import System, extended_unicycle

from _support import numeric_law, unicycle_rk4_step

#: Gains of both axes: s^2 + 3 s + 2 = (s + 1)(s + 2), error poles -1 and -2.
GAINS = {"kp_x": 2.0, "kp_y": 2.0, "kd_x": 3.0, "kd_y": 3.0}
#: solve_ivp tolerances of the closed-loop run; the error then follows the analytic
#: solution of (3.5) closely (measured max deviation 2.5e-9 m), so 1e-6 is a safe bound.
RTOL, ATOL, ERR_TOL = 1e-9, 1e-12, 1e-6
#: The slowest pole is -1: the fitted decay rate of log|e| must be within 10 % of it.
RATE, RATE_TOL = -1.0, 0.1
#: Kinematic tracker: dt = 1e-3 under zero-order hold; measured final position error
#: 2.6e-4 m after 15 s (an O(dt) lag of the discrete v update; 0.36 m at t = 0).
DT, KIN_FINAL_TOL = 1e-3, 2e-3
#: The lambdified law against its closed form: the same formulas in another operation
#: order; relative rounding of a few ulp (the floored division makes values ~1e3).
CLOSED_FORM_RTOL = 1e-12


def figure_eight(t, A=2.0, T=2.0):
    """x_d = A sin(t/T), y_d = (A/2) sin(2t/T) and derivatives: a row of the reference."""
    s = t / T
    return np.array([A * np.sin(s), A / 2 * np.sin(2 * s),
                     A / T * np.cos(s), A / T * np.cos(2 * s),
                     -A / T**2 * np.sin(s), -2 * A / T**2 * np.sin(2 * s)])


def numeric(law, **params):
    """lambdify the law with the parameters baked in: f(state, reference) -> outputs."""
    return numeric_law(law, params)


@pytest.fixture(scope="module")
def chain_flat():
    x1, x2, u = sp.symbols("x1 x2 u", real=True)
    return flatness(System.create("double-integrator", [x1, x2], [u], [x2, u]), ["x1"])


@pytest.fixture(scope="module")
def plain():
    return extended_unicycle_tracking_law()


def test_equals_the_book(eu, plain):
    x, y, v, th = eu.states
    x_d, y_d, xd_d, yd_d, xdd_d, ydd_d = plain.reference
    kp_x, kp_y, kd_x, kd_y = plain.parameters
    w1 = xdd_d - kp_x * (x - x_d) - kd_x * (v * sp.cos(th) - xd_d)
    w2 = ydd_d - kp_y * (y - y_d) - kd_y * (v * sp.sin(th) - yd_d)
    a, omega = plain.exprs
    assert sp.simplify(a - (sp.cos(th) * w1 + sp.sin(th) * w2)) == 0
    assert sp.simplify(omega - (-sp.sin(th) * w1 + sp.cos(th) * w2) / v) == 0


def test_names_and_order(plain):
    assert plain.name == "flat_tracker" and plain.outputs == ("a", "omega")
    assert plain.state_names == ("x", "y", "v", "theta")
    assert plain.reference_names == ("x_d", "y_d", "xd_d", "yd_d", "xdd_d", "ydd_d")
    assert plain.parameter_names == ("kp_x", "kp_y", "kd_x", "kd_y")
    assert plain.guards == ()


@pytest.mark.parametrize("make, outputs, params", [
    (lambda: extend(extend(extended_unicycle(), "a", new_input="j"), "omega"), ["x", "y"],
     ("k0_x", "k0_y", "k1_x", "k1_y", "k2_x", "k2_y")),
])
def test_higher_order_closes_the_loop_exactly(make, outputs, params):
    """b + J u = w exactly: the outputs obey z^(r) = w, hence (3.5)."""
    flat = flatness(make(), outputs)
    law = tracking_law(flat)
    assert law.parameter_names == params
    assert law.reference_names[-2:] == ("xddd_d", "yddd_d")
    u = sp.Matrix(law.exprs)
    ref = dict(zip(law.reference_names, law.reference))
    gain = dict(zip(law.parameter_names, law.parameters))
    for i, n in enumerate(flat.output_names):
        w = ref[n + "ddd_d"] - sum(gain[f"k{j}_{n}"] * (flat.derivatives[i][j]
                                                         - ref[n + "d" * j + "_d"])
                                   for j in range(3))
        assert sp.simplify((flat.drift + flat.J * u)[i] - w) == 0


def test_floor_keeps_sign_and_stays_finite(eu):
    law = extended_unicycle_tracking_law(v_floor=1e-3)
    assert law.parameter_names[-1] == "v_min"
    assert any("signed floor on v in omega" in g and "v_min = 0.001" in g for g in law.guards)
    f = numeric(law, v_min=1e-4, **GAINS)
    book = numeric(extended_unicycle_tracking_law(), **GAINS)
    ref = [0.3, -0.2, 0.5, 0.4, 0.1, -0.3]
    for v, seen in ((-0.3, -0.3), (-1e-9, -1e-4), (0.0, 1e-4), (1e-9, 1e-4)):
        got = f(0.1, 0.2, v, 0.7, *ref)
        assert np.all(np.isfinite(got))
        # a does not divide by v; omega divides by the floored v with v's own sign
        with np.errstate(divide="ignore"):  # the unguarded omega is infinite at v = 0
            want_a = book(0.1, 0.2, v, 0.7, *ref)[0]
        want_w = book(0.1, 0.2, seen, 0.7, *ref)[1] * seen
        assert got[0] == pytest.approx(want_a, rel=1e-12)
        assert got[1] * seen == pytest.approx(want_w, rel=1e-12)
    assert np.sign(f(0.1, 0.2, -0.3, 0.7, *ref)[1]) != np.sign(f(0.1, 0.2, 0.3, 0.7, *ref)[1])


def test_floor_is_generic_in_the_vanishing_factor(eu):
    """Outputs (x, theta): det J = cos(theta), so cos(theta) is the floored factor."""
    law = tracking_law(flatness(eu, ["x", "theta"]), v_floor=1e-3)
    assert law.reference_names == ("x_d", "theta_d", "xd_d", "thetad_d", "xdd_d")
    assert law.parameter_names == ("kp_x", "kp_theta", "kd_x", "v_min")
    assert any("signed floor on cos(theta) in a" in g for g in law.guards)
    f = numeric(law, kp_x=2.0, kp_theta=1.0, kd_x=3.0, v_min=1e-3)
    # x'' = a cos(theta) - v omega sin(theta), theta' = omega: omega = w_theta and
    # a = (w_x + v sin(theta) omega) / cos(theta), the cosine floored to +v_min at pi/2
    th = np.pi / 2
    w_x = 0 - 2.0 * 0.1 - 3.0 * (1.0 * np.cos(th) - 0)
    omega = 0 - 1.0 * (th - 0)
    want = [(w_x + 1.0 * np.sin(th) * omega) / 1e-3, omega]
    got = f(0.1, 0.2, 1.0, th, 0, 0, 0, 0, 0)
    np.testing.assert_allclose(got, want, rtol=CLOSED_FORM_RTOL, atol=0)


def test_unused_floor_is_said(chain_flat):
    law = tracking_law(chain_flat, v_floor=1e-3)
    assert law.guards[-1].startswith("v_min unused") and law.parameter_names[-1] == "v_min"
    x1, x2 = law.states
    x1_d, x1d_d, x1dd_d = law.reference
    kp, kd = law.parameters[:2]
    assert law.exprs == (x1dd_d - kp * (x1 - x1_d) - kd * (x2 - x1d_d),)


def test_saturation(eu):
    law = extended_unicycle_tracking_law(v_floor=1e-3, saturation={"a": 0.5, "omega": 2.0})
    assert law.parameter_names[-3:] == ("v_min", "a_max", "omega_max")
    assert sum("saturation" in g for g in law.guards) == 2
    f = numeric(law, v_min=1e-3, a_max=0.5, omega_max=2.0, **GAINS)
    a, omega = f(5.0, -5.0, 1e-6, 0.3, 0, 0, 0, 0, 0, 0)
    assert a == pytest.approx(0.5) or a == pytest.approx(-0.5)
    assert abs(omega) == pytest.approx(2.0)


@pytest.mark.parametrize("options, match", [
    ({"v_floor": 0.0}, "v_floor must be a positive"),
    ({"saturation": {"v": 1.0}}, "not an input"),
    ({"saturation": {"a": -1.0}}, "positive number"),
])
def test_bad_options(options, match):
    with pytest.raises(ModelError, match=match):
        extended_unicycle_tracking_law(**options)


def test_non_square_J_is_refused(eu):
    with pytest.raises(NotFlatError, match="square J"):
        tracking_law(flatness(eu, ["x"]))


def _closed_loop_run(t_end=15.0):
    law = extended_unicycle_tracking_law(v_floor=1e-3)
    f = numeric(law, v_min=1e-3, **GAINS)
    r0 = figure_eight(0.0)
    x0 = np.array([r0[0] + 0.3, r0[1] - 0.2, np.hypot(r0[2], r0[3]) + 0.1,
                   np.arctan2(r0[3], r0[2]) + 0.2])

    def rhs(t, s):
        a, omega = f(*s, *figure_eight(t))
        return [s[2] * np.cos(s[3]), s[2] * np.sin(s[3]), a, omega]

    t = np.linspace(0.0, t_end, 1501)
    sol = solve_ivp(rhs, (0.0, t_end), x0, t_eval=t, rtol=RTOL, atol=ATOL, method="DOP853")
    assert sol.success
    return t, sol.y, x0, r0


def test_closed_loop_error_follows_the_designed_dynamics():
    t, y, x0, r0 = _closed_loop_run()
    ref = figure_eight(t)
    e = y[:2] - ref[:2]
    e0 = x0[:2] - r0[:2]
    ed0 = x0[2] * np.array([np.cos(x0[3]), np.sin(x0[3])]) - r0[2:4]
    # e'' + 3 e' + 2 e = 0  =>  e(t) = (2 e0 + e0') exp(-t) - (e0 + e0') exp(-2t)
    analytic = (np.outer(2 * e0 + ed0, np.exp(-t)) - np.outer(e0 + ed0, np.exp(-2 * t)))
    assert np.max(np.abs(e - analytic)) < ERR_TOL
    window = (t >= 4.0) & (t <= 12.0)
    rate = np.polyfit(t[window], np.log(np.linalg.norm(e[:, window], axis=0)), 1)[0]
    assert abs(rate - RATE) < RATE_TOL * abs(RATE)
    assert np.all(y[2] > 0.2)  # never near the singular set v = 0


def test_kinematic_form_structure(plain):
    kin = kinematic_tracking_law(plain)
    v = plain.states[2]
    assert kin.state_names == ("x", "y", "theta") and kin.outputs == ("v", "omega")
    assert kin.memory == (v,) and kin.step.name == "dt"
    assert sp.simplify(kin.memory_next[0] - (v + plain.exprs[0] * kin.step)) == 0
    assert kin.exprs == (kin.memory_next[0], plain.exprs[1])
    assert "dynamic feedback" in kin.guards[-1]
    with pytest.raises(ModelError, match="must have the state 'speed'"):
        kinematic_tracking_law(plain, carried="speed")


def test_kinematic_form_tracks_the_unicycle():
    kin = kinematic_tracking_law(extended_unicycle_tracking_law(v_floor=1e-3))
    f = numeric(kin, v_min=1e-3, **GAINS)
    r0 = figure_eight(0.0)
    s = np.array([r0[0] + 0.3, r0[1] - 0.2, np.arctan2(r0[3], r0[2]) + 0.2])
    v = initial_speed(r0)
    assert v == pytest.approx(np.hypot(r0[2], r0[3]))
    steps = 15000
    for k in range(steps):
        v_cmd, omega, v_next = f(*s, v, *figure_eight(k * DT), DT)
        s = unicycle_rk4_step(s, (v_cmd, omega), DT)
        v = v_next
    final = np.hypot(*(s[:2] - figure_eight(steps * DT)[:2]))
    assert final < KIN_FINAL_TOL


def test_initial_speed():
    row = [0.0, 0.0, 3.0, 4.0, 0.0, 0.0]
    assert initial_speed(row) == 5.0 and initial_speed(row, direction=-1) == -5.0
    assert initial_speed({"xd_d": 0.0, "yd_d": -2.0}) == 2.0
    with pytest.raises(ModelError, match="direction"):
        initial_speed(row, direction=2)
    with pytest.raises(ModelError, match="needs"):
        initial_speed([1.0, 2.0])
