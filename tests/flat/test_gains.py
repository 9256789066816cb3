"""flatctl.flat's gain design: gains of (3.4) from poles, checked on the error dynamics
(3.5).

Each result is checked three ways: exact values against the closed form (examples of the
spec), a round trip through python-control (poles, damp, place, ss2tf) and a numeric
cross-check (simulated error decay).
"""

from __future__ import annotations

import dataclasses
import json
import math

import control
import numpy as np
import pytest
import sympy as sp
from hypothesis import given, settings, strategies as st
from scipy.optimize import linear_sum_assignment

from flatctl.errors import FlatctlError, PoleError
from flatctl.flat import (
    COEF_RTOL,
    GainDesign,
    POLE_RTOL,
    check_gains,
    design_gains,
    error_dynamics,
    gains_from_damping,
    gains_from_pole_sets,
    gains_from_poles,
    poles_from_damping,
)

from _support import rich_latex

EPS = np.finfo(float).eps
#: control.place (Yang-Tits) on the companion chain, distinct poles |p| <= 11, order <= 5:
#: measured <= 6e-10 relative over 3000 random integer-grid sets; 1e-8 leaves a margin.
PLACE_RTOL = 1e-8
#: Simulation uses the exact matrix exponential (no ODE integrator): only rounding remains.
SIM_ATOL = 1e-9
#: Slope of log|e| fitted where the next pole's share is below exp(-1.5 * 8) ~ 6e-6.
DECAY_RTOL = 1e-3


def multiple_root_rtol(r: int) -> float:
    """Worst eigenvalue accuracy of an r-fold root of a companion matrix.

    A relative coefficient perturbation eta moves an r-fold root p by
    rho with rho**r = eta * sum_{j<r} binom(r, j) |p|^r, i.e. rho/|p| = ((2^r - 1) eta)^(1/r).
    With eta = eps that is 1.5e-8 (r=2), 1.2e-5 (r=3), 1.5e-3 (r=5); measured: 9.0e-6 for
    [-1]*3, 1.2e-3 for [-5]*5. A factor 10 covers eta of a few eps.
    """
    return max(POLE_RTOL, 10.0 * ((2.0**r - 1.0) * EPS) ** (1.0 / r))


def matched_rel_errors(computed, desired) -> np.ndarray:
    """Relative errors under the best one-to-one matching (robust for repeated pairs,
    where sorting can pair -1+1j with -1-1j after a 1e-16 shift of the real part)."""
    computed, desired = np.asarray(computed, complex), np.asarray(desired, complex)
    cost = np.abs(computed[:, None] - desired[None, :]) / np.abs(desired)[None, :]
    rows, cols = linear_sum_assignment(cost)
    return cost[rows, cols]


def chain(r: int) -> tuple[np.ndarray, np.ndarray]:
    """The open-loop chain of r integrators e^(r) = w."""
    A = np.diag(np.ones(r - 1), 1)
    B = np.zeros((r, 1))
    B[-1, 0] = 1.0
    return A, B


@pytest.mark.parametrize("poles, gains", [
    ([-1, -2], (2.0, 3.0)),
    ([-2, -2], (4.0, 4.0)),
    ([-1 + 1j, -1 - 1j], (2.0, 2.0)),
    ([-1, -2, -3], (6.0, 11.0, 6.0)),
    ([-4], (4.0,)),
    ([-1, -1, -1], (1.0, 3.0, 3.0)),
    ([-1 + 1j, -1 - 1j, -1 + 1j, -1 - 1j], (4.0, 8.0, 8.0, 4.0)),
])
def test_gains_of_the_spec_examples_are_exact(poles, gains):
    got = gains_from_poles(poles)
    assert got == gains
    assert all(type(k) is float for k in got)
    # independent expansion: numpy's complex poly, k_j multiplies e^(j)
    assert np.allclose(got, np.real(np.poly(poles))[:0:-1], rtol=1e-14, atol=0)


def test_order_keyword_and_input_kinds():
    assert gains_from_poles([-1, -2, -3], order=3) == (6.0, 11.0, 6.0)
    assert gains_from_poles(np.array([-1.0, -2.0])) == (2.0, 3.0)
    assert gains_from_poles((sp.Integer(-1), np.float32(-2))) == (2.0, 3.0)
    # conjugates equal to 1e-12 relative are paired and made exact
    assert gains_from_poles([-1 + 1j, -1 - (1 + 1e-12) * 1j]) == pytest.approx((2.0, 2.0))


def test_damping_form():
    k0, k1 = gains_from_damping(1 / math.sqrt(2), math.sqrt(2))
    assert k0 == pytest.approx(2.0, rel=1e-15) and k1 == pytest.approx(2.0, rel=1e-15)
    assert gains_from_damping(0.5, 2.0) == (4.0, 2.0)
    for zeta, wn in [(0.3, 2.0), (1.0, 3.0), (2.5, 0.7)]:
        poles = poles_from_damping(zeta, wn)
        assert gains_from_poles(poles) == pytest.approx(gains_from_damping(zeta, wn),
                                                        rel=1e-14)
    assert poles_from_damping(1.25, 4.0) == (-2 + 0j, -8 + 0j)
    assert gains_from_damping(0.0, 3.0, allow_unstable=True) == (9.0, 0.0)


def test_per_output_sets_of_different_orders():
    sets = [[-1, -2], [-1, -2, -3], [-4]]
    assert gains_from_pole_sets(sets) == ((2.0, 3.0), (6.0, 11.0, 6.0), (4.0,))
    assert gains_from_pole_sets(sets, orders=[2, 3, 1])[1] == (6.0, 11.0, 6.0)
    d = design_gains(sets)
    assert d.gains == ((2.0, 3.0), (6.0, 11.0, 6.0), (4.0,))
    sys = d.statespace
    assert (sys.nstates, sys.ninputs, sys.noutputs) == (6, 3, 3)
    assert sys.state_labels == ["e0", "e0_d1", "e1", "e1_d1", "e1_d2", "e2"]
    assert sys.input_labels == ["dw0", "dw1", "dw2"]
    assert sys.output_labels == ["e0", "e1", "e2"]
    assert d.max_pole_error <= POLE_RTOL
    assert matched_rel_errors(control.poles(sys), [-1, -2, -1, -2, -3, -4]).max() <= POLE_RTOL


def test_gain_matrix_follows_the_matlab_sign_convention():
    d = design_gains([[-1, -2], [-4]])
    A0 = np.zeros((3, 3))
    A0[0, 1] = 1.0
    # closed loop A = A0 - B K with u = -K x
    np.testing.assert_array_equal(d.statespace.A, A0 - d.statespace.B @ d.K)
    np.testing.assert_array_equal(d.K, [[2.0, 3.0, 0.0], [0.0, 0.0, 4.0]])


@pytest.mark.parametrize("poles", [
    [-1, -2], [-1 + 1j, -1 - 1j], [-1, -2, -3], [-0.5, -1 + 2j, -1 - 2j, -3],
    [-1, -2, -3, -4, -5],
])
def test_distinct_poles_round_trip_through_python_control(poles):
    d = design_gains(poles)
    assert d.pole_tolerance == POLE_RTOL
    assert d.max_pole_error <= POLE_RTOL
    assert d.max_coefficient_error <= COEF_RTOL
    # what a user computes from the StateSpace, independently of the design's bookkeeping
    assert matched_rel_errors(control.poles(d.statespace), poles).max() <= POLE_RTOL
    expected = np.sort_complex(np.asarray(poles, complex))
    np.testing.assert_allclose(d.closed_loop_poles, expected, rtol=POLE_RTOL)
    # place returns K with u = -K x; for the companion chain K equals the gains
    K = control.place(*chain(len(poles)), poles)
    np.testing.assert_allclose(K.ravel(), d.gains[0], rtol=PLACE_RTOL)
    np.testing.assert_allclose(d.K.ravel(), K.ravel(), rtol=PLACE_RTOL)


def test_damp_gives_zeta_and_omega_of_the_complex_pair():
    d = design_gains([-1 + 1j, -1 - 1j])
    for zeta, wn in d.damping:
        assert zeta == pytest.approx(1 / math.sqrt(2), rel=1e-12)
        assert wn == pytest.approx(math.sqrt(2), rel=1e-12)
    wn, zeta, _ = control.damp(d.statespace, doprint=False)
    np.testing.assert_allclose(zeta, 1 / math.sqrt(2), rtol=1e-12)
    np.testing.assert_allclose(wn, math.sqrt(2), rtol=1e-12)
    zeta, wn = 0.3, 2.5
    d = design_gains(poles_from_damping(zeta, wn))
    assert all(z == pytest.approx(zeta, rel=1e-12) and w == pytest.approx(wn, rel=1e-12)
               for z, w in d.damping)


@pytest.mark.parametrize("poles", [
    [-2, -2], [-1, -1, -1], [-3, -3, -3, -3], [-5] * 5, [-1 + 1j, -1 - 1j] * 2,
    [-0.1, -0.1, -10], [-1000, -1000],
])
def test_repeated_poles_are_checked_on_the_characteristic_polynomial(poles):
    """The companion eigenvalues of an r-fold root are accurate to ~eps^(1/r) only
    (measured with python-control 0.10: [-1]*3 -> 9e-6, [-5]*5 -> 1.2e-3); the 1e-9
    check is carried by the characteristic polynomial, the poles to their own bound."""
    d = design_gains(poles)
    desired = np.real(np.poly(poles))
    assert d.max_coefficient_error <= COEF_RTOL
    np.testing.assert_allclose(np.poly(d.statespace.A), desired, rtol=COEF_RTOL, atol=0)
    den = control.ss2tf(d.statespace).den[0][0]
    np.testing.assert_allclose(den / den[0], desired, rtol=COEF_RTOL, atol=0)
    multiplicity = max(sum(1 for q in poles if q == p) for p in poles)
    assert d.max_pole_error <= multiple_root_rtol(multiplicity)
    assert d.max_pole_error <= d.pole_tolerance
    assert d.pole_tolerance > POLE_RTOL       # the looser pole bound is stated, not hidden
    assert "tolerance" in d.report()
    with pytest.raises(ValueError):
        control.place(*chain(len(poles)), poles)   # why place is not used for gains


def test_triple_root_pole_error_is_reported_honestly():
    d = design_gains([-1, -1, -1])
    errors = matched_rel_errors(control.poles(d.statespace), [-1, -1, -1])
    assert d.max_pole_error == pytest.approx(errors.max(), rel=1e-6, abs=EPS)
    assert d.max_pole_error <= multiple_root_rtol(3)


def test_coefficient_check_refuses_what_it_cannot_verify():
    with pytest.raises(PoleError, match="decades") as info:
        design_gains([-1e-5, -1e5])
    assert "rescale time" in str(info.value)
    assert gains_from_poles([-1e-5, -1e5]) == (1.0, 100000.00001)   # gains alone are fine


def test_check_catches_a_wrong_gain_even_for_a_triple_root():
    """The looser pole bound of a repeated root does not blunt the check: a relative gain
    error of 1e-8 is refused by the characteristic polynomial check (1e-9)."""
    poles = [complex(-1.0)] * 3
    check_gains(poles, (1.0, 3.0, 3.0))
    with pytest.raises(PoleError, match="characteristic polynomial"):
        check_gains(poles, (1.0, 3.0, 3.0 * (1 + 1e-8)))
    with pytest.raises(PoleError):
        check_gains([complex(-1.0), complex(-2.0)], (3.0, 2.0))   # gains reversed


def test_simulated_error_matches_the_closed_form():
    t = np.linspace(0.0, 10.0, 1001)
    for poles, exact in [
        ([-1, -3], lambda t: 1.5 * np.exp(-t) - 0.5 * np.exp(-3 * t)),
        ([-2, -2], lambda t: (1 + 2 * t) * np.exp(-2 * t)),
        ([-1 + 2j, -1 - 2j], lambda t: np.exp(-t) * (np.cos(2 * t) + 0.5 * np.sin(2 * t))),
    ]:
        resp = control.initial_response(design_gains(poles).statespace, t, X0=[1.0, 0.0])
        np.testing.assert_allclose(resp.outputs, exact(t), rtol=0, atol=SIM_ATOL)


@pytest.mark.parametrize("sets", [[[-1, -3]], [[-0.5, -2, -4]], [[-1, -3 + 1j, -3 - 1j]],
                                  [[-1, -2.5], [-0.5, -2, -4]]])
def test_error_decays_at_the_rate_of_the_slowest_pole(sets):
    d = design_gains(sets)
    t = np.linspace(0.0, 14.0, 1401)
    x0 = np.concatenate([[1.0] + [0.0] * (len(s) - 1) for s in sets])
    y = np.atleast_2d(control.initial_response(d.statespace, t, X0=x0).outputs)
    tail = (t >= 8.0) & (t <= 12.0)
    for i, s in enumerate(sets):
        slowest = max(complex(p).real for p in s)
        slope = np.polyfit(t[tail], np.log(np.abs(y[i, tail])), 1)[0]
        assert slope == pytest.approx(slowest, rel=DECAY_RTOL)
        # |e(t)| stays inside a constant times exp(Re p_slow t) (no faster growth)
        assert np.all(np.abs(y[i]) * np.exp(-slowest * t) <= 3.0)


def test_design_is_frozen_and_serializes_to_the_documented_keys():
    d = design_gains([-1, -2])
    with pytest.raises(dataclasses.FrozenInstanceError):
        d.gains = ((1.0, 1.0),)
    data = d.to_json()
    assert set(data) == {"poles", "gains", "closed_loop_poles", "max_pole_error", "zeta",
                         "omega_n", "named_gains", "dt"}
    assert data["named_gains"] == [{"kp": 2.0, "kd": 3.0}]   # the names --kp/--kd take
    assert data["poles"] == [[[-1.0, 0.0], [-2.0, 0.0]]]     # always one list per channel
    assert data["gains"] == [[2.0, 3.0]]
    assert data["closed_loop_poles"] == [[-2.0, 0.0], [-1.0, 0.0]]
    assert data["zeta"] == [1.0, 1.0] and data["omega_n"] == [2.0, 1.0]
    assert data["max_pole_error"] <= POLE_RTOL
    json.dumps(data, allow_nan=False)
    unstable = design_gains([0.0, -1.0], allow_unstable=True).to_json()
    assert None in unstable["zeta"]                           # zeta undefined at the origin
    json.dumps(unstable, allow_nan=False)


def test_report_and_latex():
    d = design_gains([[-1 + 1j, -1 - 1j], [-4]])
    text = d.report()
    assert "k0=2, k1=2" in text and "k0=4" in text
    assert "0.7071" in text and "1.414" in text and "python-control" in text
    latex = rich_latex(d)                # what a notebook displays (no public latex())
    assert latex.startswith("$$") and "s^{2} +2\\,s +2" in latex
    assert "k_{0,0} = 2" in latex and "k_{1,0} = 4" in latex


def test_post_init_rejects_an_inconsistent_design():
    d = design_gains([-1, -2])
    with pytest.raises(PoleError, match="check failed"):
        dataclasses.replace(d, max_pole_error=1.0)
    with pytest.raises(PoleError, match="orders"):
        dataclasses.replace(d, gains=((2.0,),))


@pytest.mark.parametrize("call, needle", [
    (lambda: gains_from_poles([-1 + 1j]), "(-1+1j)"),
    (lambda: gains_from_poles([-1 + 1j, -1 - 2j]), "(-1+1j)"),
    (lambda: gains_from_poles([-1 - 1j, -2]), "(-1-1j)"),
    (lambda: gains_from_poles([-1, -2], order=3), "order=3"),
    (lambda: gains_from_poles([-1, float("nan")]), "nan"),
    (lambda: gains_from_poles([-1, float("-inf")]), "inf"),
    (lambda: gains_from_poles([]), "empty"),
    (lambda: gains_from_poles([-1, "a"]), "str 'a'"),
    (lambda: gains_from_poles([-1, None]), "NoneType"),
    (lambda: gains_from_poles([-1, sp.Symbol("p")]), "Symbol"),
    (lambda: gains_from_poles([True, -1]), "bool"),
    (lambda: gains_from_poles("-1,-2"), "parse_poles"),
    (lambda: gains_from_poles([0.5, -1]), "0.5"),
    (lambda: gains_from_poles([0, -1]), "Re = 0"),
    (lambda: gains_from_poles([1j, -1j]), "allow_unstable"),
    (lambda: gains_from_pole_sets([[-1], [-1, -2]], orders=[1, 1]), "order=1"),
    (lambda: gains_from_pole_sets([]), "empty"),
    (lambda: design_gains([[-1, -2], -3]), "mixes"),
    (lambda: gains_from_damping(0.0, 2.0), "zeta=0.0"),
    (lambda: gains_from_damping(-0.5, 2.0), "zeta=-0.5"),
    (lambda: gains_from_damping(0.7, 0.0), "omega_n=0.0"),
    (lambda: gains_from_damping(0.7, float("nan")), "nan"),
    (lambda: gains_from_damping("0.7", 1.0), "str"),
    (lambda: error_dynamics([]), "no gains"),
    (lambda: error_dynamics([2.0, 1j]), "1j"),
    (lambda: error_dynamics([2.0, "k"]), "str"),
])
def test_pole_errors_name_the_value_and_the_fix(call, needle):
    with pytest.raises(PoleError) as info:
        call()
    message = str(info.value)
    assert needle in message
    assert "Fix" in message
    assert isinstance(info.value, (FlatctlError, ValueError))


def test_allow_unstable_accepts_right_half_plane_poles():
    assert gains_from_poles([1, -1], allow_unstable=True) == (-1.0, 0.0)
    d = design_gains([0.5, -2], allow_unstable=True)
    assert d.gains == ((-1.0, 1.5),)
    assert d.max_pole_error <= POLE_RTOL


@pytest.mark.parametrize("call, needle", [
    (lambda: gains_from_poles([-1e308] * 2), "overflow the range of a double"),
    (lambda: gains_from_poles([-1e200] * 2), "overflow the range of a double"),
    (lambda: gains_from_poles([-1e308 + 1e308j, -1e308 - 1e308j]), "overflow"),
    (lambda: design_gains([-1e200] * 2), "overflow the range of a double"),
    (lambda: gains_from_pole_sets([[-1], [-1e308] * 2]), "channel 1 poles"),
    (lambda: gains_from_damping(1e200, 1e200), "overflow the range of a double"),
    (lambda: poles_from_damping(1e200, 1e200), "overflow the range of a double"),
    (lambda: check_gains([-1e308 + 1e308j, -1e308 - 1e308j], (1.0, 2.0)), "overflows"),
    (lambda: gains_from_poles([-1], order=True), "an order is an int"),
    (lambda: gains_from_poles([-1], order=1.0), "an order is an int"),
    (lambda: gains_from_pole_sets([[-1]], orders=[True]), "an order is an int"),
    (lambda: gains_from_pole_sets([[-1, -2]], orders=2), "orders must be a list"),
    (lambda: gains_from_poles([1], allow_unstable="no"), "allow_unstable must be True"),
    (lambda: gains_from_poles([True, -1]), "got bool"),
    (lambda: gains_from_damping(True, 2.0), "got bool"),
    (lambda: gains_from_damping(0.7, np.bool_(True)), "got bool"),
    (lambda: gains_from_poles([float("nan"), -1]), "non-finite"),
    (lambda: gains_from_damping(0.7, float("inf")), "non-finite"),
    (lambda: check_gains([float("nan"), -1], (2.0, 3.0)), "non-finite"),
    (lambda: check_gains([-1, -2], (True, 3.0)), "got bool"),
    (lambda: check_gains([-1, -2], (2.0,)), "2 poles but 1 gains"),
    (lambda: check_gains("-1,-2", (2.0, 3.0)), "parse_poles"),
])
def test_hostile_numbers_are_refused_with_a_pole_error(call, needle):
    with pytest.raises(PoleError) as info:
        call()
    assert needle in str(info.value) and "Fix:" in str(info.value)


def test_large_but_representable_poles_still_design():
    d = design_gains([-1e100] * 3)          # gains up to 1e300: finite, checked
    assert all(math.isfinite(k) for k in d.gains[0]) and d.max_pole_error <= d.pole_tolerance


@st.composite
def stable_pole_sets(draw, values=None):
    """Order 1-5, real poles and conjugate pairs with -10 <= Re <= -0.1, 0.1 <= Im <= 10."""
    order = draw(st.integers(1, 5))
    real = st.floats(-10.0, -0.1) if values is None else values[0]
    imag = st.floats(0.1, 10.0) if values is None else values[1]
    poles: list[complex] = []
    while len(poles) < order:
        if order - len(poles) >= 2 and draw(st.booleans()):
            p = complex(draw(real), draw(imag))
            poles += [p, p.conjugate()]
        else:
            poles.append(complex(draw(real), 0.0))
    return poles


@settings(max_examples=100, deadline=None)
@given(stable_pole_sets())
def test_property_gains_real_polynomial_recovered_poles_match(poles):
    """Hypothesis happily draws repeated values (-0.1 five times), so a pole can be an r-fold
    root: its tolerance is multiple_root_rtol(r); the polynomial carries the 1e-9."""
    gains = gains_from_poles(poles)
    assert all(type(k) is float and math.isfinite(k) for k in gains)
    d = design_gains(poles)
    desired = np.real(np.poly(poles))
    np.testing.assert_allclose([1.0, *gains[::-1]], desired, rtol=1e-12, atol=0)
    np.testing.assert_allclose(np.poly(d.statespace.A), desired, rtol=COEF_RTOL, atol=0)
    errors = matched_rel_errors(control.poles(d.statespace), poles)
    assert errors.max() <= multiple_root_rtol(len(poles))
    assert d.max_pole_error <= min(d.pole_tolerance, multiple_root_rtol(len(poles)))


@settings(max_examples=100, deadline=None)
@given(stable_pole_sets(values=(st.integers(-10, -1), st.integers(1, 5))))
def test_property_distinct_poles_meet_1e9_and_agree_with_place(poles):
    if len(set(poles)) < len(poles):
        poles = sorted(set(poles), key=lambda p: (p.real, p.imag))
    d = design_gains(poles)
    assert d.max_pole_error <= POLE_RTOL
    assert matched_rel_errors(control.poles(d.statespace), poles).max() <= POLE_RTOL
    K = control.place(*chain(len(poles)), poles)
    np.testing.assert_allclose(K.ravel(), d.gains[0], rtol=PLACE_RTOL)


def test_gain_design_is_exported_type():
    d = design_gains([-1])
    assert isinstance(d, GainDesign)
    assert d.gains == ((1.0,),)          # s + 1: k0 = 1 exactly


def test_gains_that_overflow_are_refused():
    with pytest.raises(PoleError, match="overflow"):
        gains_from_poles([-1e308] * 2)
