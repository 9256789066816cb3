"""flatctl.planning.Trajectory: frozen arrays and shape checks, interpolation consistent
with the transcription, flat outputs and their derivatives for the tracker, JSON.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import flatctl as fc
from flatctl.errors import ModelError, NotFlatError
from flatctl.flat import flatness
from flatctl.planning import Trajectory, plan

from _support import unicycle_rhs, unicycle_rk4_step

EXT_BOUNDS = {"v": (-0.5, 0.5), "a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
#: Closed-form checks evaluate the same formulas in another order: double rounding.
EXACT = 1e-12


@pytest.fixture(scope="module")
def ext_traj():
    """The tracker's reference: extended unicycle, v0 = vf = 0.5, free tf, N = 30."""
    return plan(fc.extended_unicycle(), [0, 0, 0.5, -np.pi / 2], [5, 5, 0.5, -np.pi / 2],
                bounds=EXT_BOUNDS, N=30)


@pytest.fixture(scope="module")
def colloc_traj():
    return plan(fc.unicycle(), [0, 0, 0], [2, 1, 0], bounds={"v": (-0.5, 0.5)}, N=12,
                method="collocation")


def _hand_made(N=4):
    rng = np.random.default_rng(1)
    return Trajectory(fc.unicycle(), np.linspace(0, 2, N + 1), rng.normal(size=(3, N + 1)),
                      rng.normal(size=(2, N + 1)))


def test_arrays_are_copied_and_read_only():
    states = np.zeros((3, 3))
    traj = Trajectory(fc.unicycle(), [0, 1, 2], states, np.zeros((2, 3)))
    states[0, 0] = 7.0
    assert traj.states[0, 0] == 0.0
    with pytest.raises(ValueError):
        traj.states[0, 0] = 1.0
    with pytest.raises(AttributeError):
        traj.cost = 1.0


@pytest.mark.parametrize("times, states, inputs, words", [
    ([0, 1], np.zeros((2, 2)), np.zeros((2, 2)), "states must have shape \\(3, 2\\)"),
    ([0, 1], np.zeros((3, 2)), np.zeros((2, 3)), "inputs must have shape \\(2, 2\\)"),
    ([1, 2], np.zeros((3, 2)), np.zeros((2, 2)), "start at 0"),
    ([0, 0], np.zeros((3, 2)), np.zeros((2, 2)), "increase strictly"),
    ([0, 1], np.full((3, 2), np.nan), np.zeros((2, 2)), "non-finite"),
])
def test_shape_checks(times, states, inputs, words):
    with pytest.raises(ValueError, match=words):
        Trajectory(fc.unicycle(), times, states, inputs)


def test_interpolation_and_params_checked():
    with pytest.raises(ValueError, match="interpolation"):
        Trajectory(fc.unicycle(), [0, 1], np.zeros((3, 2)), np.zeros((2, 2)),
                   interpolation="linear")
    with pytest.raises(ValueError, match="params needs 0 values"):
        Trajectory(fc.unicycle(), [0, 1], np.zeros((3, 2)), np.zeros((2, 2)), params=[1.0])


def test_at_is_the_rk4_step_from_the_node():
    traj = _hand_made()
    for t in (0.0, 0.1, 0.5, 0.77, 1.3, 1.99):
        k = min(int(t / 0.5), 3)
        x, u = traj.at(t)
        assert np.allclose(u, traj.inputs[:, k], atol=0, rtol=0)
        assert np.allclose(x, unicycle_rk4_step(traj.states[:, k], traj.inputs[:, k],
                                             t - traj.time[k]),
                           rtol=0, atol=EXACT)


def test_at_nodes_scalar_and_vector_shapes():
    traj = _hand_made()
    x, u = traj.at(traj.time)
    assert x.shape == (3, 5) and u.shape == (2, 5)
    assert np.allclose(x, traj.states, rtol=0, atol=0)
    scalar = traj.at(0.3)[0]
    assert scalar.shape == (3,)
    assert np.allclose(scalar, unicycle_rk4_step(traj.states[:, 0], traj.inputs[:, 0], 0.3),
                       rtol=0, atol=EXACT)
    nested = traj.at([[0.3, 0.4]])[0]
    assert nested.shape == (3, 2)
    assert np.array_equal(nested, np.column_stack([scalar, traj.at(0.4)[0]]))


def test_beyond_tf_holds_the_final_state():
    traj = _hand_made()
    x, u = traj.at([traj.tf, traj.tf + 1.0])
    assert np.allclose(x, traj.states[:, -1:], rtol=0, atol=0)
    assert np.allclose(u[:, 0], traj.inputs[:, -1]) and np.all(u[:, 1] == 0)


@pytest.mark.parametrize("t", [-0.1, float("nan"), [0.0, -1.0]])
def test_bad_times_name_the_value(t):
    with pytest.raises(ValueError, match="got t = "):
        _hand_made().at(t)


def test_collocation_interpolant_is_hermite_simpson(colloc_traj):
    traj = colloc_traj
    assert traj.interpolation == "hermite"
    f = unicycle_rhs
    for k in range(traj.N):
        xk, xk1, uk = traj.states[:, k], traj.states[:, k + 1], traj.inputs[:, k]
        h = traj.time[k + 1] - traj.time[k]
        xc = (xk + xk1) / 2 + h / 8 * (f(xk, uk) - f(xk1, uk))
        assert np.allclose(traj.at(traj.time[k] + h / 2)[0], xc, rtol=0, atol=EXACT)
        # continuous at the nodes (the cubic ends at x_k+1)
        assert np.allclose(traj.at(traj.time[k + 1] - 1e-12)[0], xk1, rtol=0, atol=1e-9)


def test_flat_order_and_closed_form(ext_traj):
    traj = ext_traj
    assert traj.flat_names() == ("x", "y", "xd", "yd", "xdd", "ydd")
    t = np.linspace(0.0, traj.tf, 7 * traj.N + 1)
    z = traj.flat(t)
    (x, y, v, th), (a, om) = traj.at(t)
    want = [x, y, v * np.cos(th), v * np.sin(th), a * np.cos(th) - v * om * np.sin(th),
            a * np.sin(th) + v * om * np.cos(th)]
    assert np.allclose(z, want, rtol=0, atol=EXACT)


def test_flat_derivatives_match_the_interpolant(ext_traj):
    """Central differences (step d) of z and z' inside intervals against z' and z''.

    v and theta are linear on an interval (held a, omega), so RK4 gives them exactly and
    z' = (v cos theta, v sin theta) differentiates to z'' = b + J u up to the
    difference error d^2 |z'''| / 6 ~ 1e-9. The positions are Simpson's rule in s, whose
    s-derivative differs from z' by <= 5 s^4 / 2880 max|g''''| with g = v cos(theta),
    |g''''| <= v_max omega_max^4 + 4 a_max omega_max^3 (= 2.5 here).
    """
    traj, d = ext_traj, 1e-4
    s = 0.4 * traj.tf / traj.N
    tm = traj.time[:-1] + s
    zp, zm, z = traj.flat(tm + d), traj.flat(tm - d), traj.flat(tm)
    diff = (zp[:4] - zm[:4]) / (2 * d)
    assert np.allclose(diff[2:], z[4:], rtol=0, atol=1e-7)
    assert np.allclose(diff[:2], z[2:4], rtol=0, atol=5 * s**4 / 2880 * 2.5 + 1e-7)


def test_flat_beyond_tf_and_scalar(ext_traj):
    traj = ext_traj
    end = traj.flat(traj.tf + 2.0)
    assert end.shape == (6,)
    assert np.allclose(end, [5.0, 5.0, 0, 0, 0, 0], rtol=0, atol=1e-6)
    assert np.all(end[2:] == 0)
    with pytest.raises(ValueError, match="t = "):
        traj.flat(-1.0)


def test_flat_accepts_a_flatness_result(ext_traj):
    result = flatness(fc.extended_unicycle(), ["x", "y"])
    assert np.allclose(ext_traj.flat(1.0, result), ext_traj.flat(1.0), rtol=0, atol=0)
    with pytest.raises(ModelError, match="FlatnessResult is for"):
        _hand_made().flat(0.5, result)


def test_unicycle_positions_are_not_flat_with_static_feedback():
    with pytest.raises(NotFlatError, match="extend"):
        _hand_made().flat(0.5)


def test_to_json_round_trip(ext_traj):
    doc = json.loads(json.dumps(ext_traj.to_json()))
    assert doc["tf"] == pytest.approx(ext_traj.tf)
    assert list(doc["states"]) == ["x", "y", "v", "theta"]
    assert len(doc["time"]) == len(doc["inputs"]["a"]) == ext_traj.N + 1
    assert doc["problem"]["x0"]["v"] == 0.5 and doc["status"] == "Solve_Succeeded"
    assert "extended-unicycle" in str(ext_traj)


def test_from_json_round_trips_the_plan_document(ext_traj):
    doc = json.loads(json.dumps(ext_traj.to_json()))     # what flatctl plan --json writes
    back = Trajectory.from_json(doc, fc.extended_unicycle())
    np.testing.assert_array_equal(back.time, ext_traj.time)
    np.testing.assert_array_equal(back.states, ext_traj.states)
    np.testing.assert_array_equal(back.inputs, ext_traj.inputs)
    assert (back.interpolation, back.cost, back.stats["status"]) == (
        "rk4", ext_traj.cost, "Solve_Succeeded")
    t = np.linspace(0.0, ext_traj.tf * 1.1, 37)   # between nodes and beyond tf
    np.testing.assert_allclose(back.at(t)[0], ext_traj.at(t)[0], rtol=0, atol=EXACT)
    np.testing.assert_allclose(back.flat(t), ext_traj.flat(t), rtol=0, atol=EXACT)


def test_from_json_refuses_another_systems_document(ext_traj):
    doc = ext_traj.to_json()
    with pytest.raises(ModelError, match=r"states are \['x', 'y', 'v', 'theta'\] \(it is a "
                                         r"trajectory of 'extended-unicycle'\), but "
                                         r"'unicycle' has the states \['x', 'y', 'theta'\]"):
        Trajectory.from_json(doc, fc.unicycle())
    with pytest.raises(ModelError, match=r"lacks the key\(s\) \['inputs'\]"):
        Trajectory.from_json({"time": [0, 1], "states": {}}, fc.unicycle())
    bad = {**doc, "time": ["a"] * len(doc["time"])}
    with pytest.raises(fc.InputError, match="not numbers"):
        Trajectory.from_json(bad, fc.extended_unicycle())


def test_from_json_takes_parameter_values_from_the_document_or_the_caller():
    spring = fc.loads_model('name = "s"\nstates = ["x", "v"]\ninputs = ["u"]\n'
                            'parameters = ["k"]\n[dynamics]\nx = "v"\nv = "-k*x + u"\n').system
    traj = Trajectory(spring, [0.0, 1.0], [[1.0, 0.5], [0.0, -0.8]], [[0.0, 0.0]],
                      params=[2.0])
    doc = {**traj.to_json(), "problem": {"params": {"k": 2.0}}}
    assert Trajectory.from_json(doc, spring).params.tolist() == [2.0]
    assert Trajectory.from_json(doc, spring, params={"k": 3.0}).params.tolist() == [3.0]
    with pytest.raises(ModelError, match=r"needs values of the parameters \['k'\]"):
        Trajectory.from_json(traj.to_json(), spring)


def test_a_sample_a_rounding_below_a_knot_takes_the_knots_input():
    # k * dt computed in floating point lands an ulp or so below the plan's knot; the
    # input there is the interval the knot starts, not the one before (that shifted a
    # whole TV-LQR run by one interval and left a 6 cm error)
    traj = fc.plan(fc.extended_unicycle(), [0, 0, 1, 0], [5, 2, 1, 0], N=20, tf=5.0)
    knots = traj.time[1:-1]
    below = np.nextafter(np.nextafter(knots, 0.0), 0.0)          # two ulps below
    np.testing.assert_array_equal(traj.at(below)[1], traj.at(knots)[1])
    np.testing.assert_array_equal(traj.at(below)[1], traj.inputs[:, 1:-1])
    # a real time before the knot is still the interval before
    np.testing.assert_array_equal(traj.at(knots - 1e-9)[1], traj.inputs[:, :-2])
