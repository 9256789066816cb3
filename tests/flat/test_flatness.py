"""flatctl.flat.flatness: exact structure (orders, drift, J, singular set), errors that
name the fix, dynamic extension, parametrization round trips.
"""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
import sympy as sp

from flatctl.errors import ModelError, NotFlatError
from flatctl.flat import FlatnessResult, extend, flatness
from flatctl.symbolic import System, extended_unicycle, np_wrap_angle, unicycle

from _support import rich_latex

#: Round trips are exact formulas evaluated in double precision on O(1) values; 1e-9
#: leaves six orders of margin over rounding (~1e-15) while catching any formula error.
RT_TOL = 1e-9
#: Number of random points per round trip (the brief asks for at least 50).
N_POINTS = 64


def zero(expr) -> bool:
    """Exact identity: sympy simplifies the difference to 0."""
    if isinstance(expr, sp.MatrixBase):
        return sp.simplify(expr) == sp.zeros(*expr.shape)
    return sp.simplify(expr) == 0


@pytest.fixture(scope="module")
def seed(eu):
    return flatness(eu, ["x", "y"])


@pytest.fixture(scope="module")
def seed_back(eu):
    return flatness(eu, ["x", "y"], direction=-1)


@pytest.fixture(scope="module")
def jerk_unicycle():
    """The extended unicycle with a and omega extended again: r = (3, 3)."""
    return extend(extend(extended_unicycle(), "a", new_input="j"), "omega")


@pytest.fixture(scope="module")
def chain():
    """A damped, nonlinear triple integrator: x3' = -sin(x1) - c x3 + (1 + x1^2) u."""
    x1, x2, x3, u, c = sp.symbols("x1 x2 x3 u c", real=True)
    return System.create("damped-chain", [x1, x2, x3], [u],
                         [x2, x3, -sp.sin(x1) - c * x3 + (1 + x1**2) * u],
                         parameters=[c], positive=["c"])


@pytest.fixture(scope="module")
def flyer():
    """Extended unicycle plus a vertical axis under gravity: three flat outputs."""
    x, y, z, v, th, w, a, om, c, g = sp.symbols("x y z v theta w a omega c g", real=True)
    return System.create("flyer", [x, y, z, v, th, w], [a, om, c],
                         [v * sp.cos(th), v * sp.sin(th), w, a, om, c - g],
                         parameters=[g], positive=["g"])


def test_seed_orders_drift_J_det(eu, seed):
    v, th = eu["v"], eu["theta"]
    assert seed.orders == (2, 2)
    assert seed.outputs == (eu["x"], eu["y"]) and seed.output_names == ("x", "y")
    assert zero(seed.drift - sp.zeros(2, 1))
    J = sp.Matrix([[sp.cos(th), -v * sp.sin(th)], [sp.sin(th), v * sp.cos(th)]])
    assert zero(seed.J - J)
    assert seed.det == v
    assert seed.singular_set == sp.Eq(v, 0)
    assert seed.singular_factors == (v,)
    assert seed.derivatives == ((eu["x"], v * sp.cos(th)), (eu["y"], v * sp.sin(th)))


def test_seed_parametrization_exact(seed, seed_back, eu):
    xd, yd, xdd, ydd = sp.symbols("xd yd xdd ydd", real=True)
    speed = sp.sqrt(xd**2 + yd**2)
    for res, s in ((seed, 1), (seed_back, -1)):
        par = res.parametrization
        assert par.direction == s
        assert [[z.name for z in g] for g in par.flat_symbols] == [["x", "xd", "xdd"],
                                                                     ["y", "yd", "ydd"]]
        assert par.states[eu["theta"]] == sp.atan2(s * yd, s * xd)
        assert zero(par.states[eu["v"]] - s * speed)
        assert zero(par.inputs[eu["a"]] - s * (xd * xdd + yd * ydd) / speed)
        assert zero(par.inputs[eu["omega"]] - (xd * ydd - yd * xdd) / speed**2)
        assert par.singular_set == sp.Eq(xd**2 + yd**2, 0)


@pytest.mark.parametrize("direction", [1, -1])
def test_seed_round_trip_state_flat_state(eu, seed, seed_back, direction):
    res = seed if direction == 1 else seed_back
    rng = np.random.default_rng(1)
    x = np.array([rng.normal(size=N_POINTS), rng.normal(size=N_POINTS),
                  direction * rng.uniform(0.2, 3.0, N_POINTS),
                  rng.uniform(-np.pi, np.pi, N_POINTS)])
    u = rng.normal(size=(2, N_POINTS))
    flat = res.flat_values(x, u)
    back = res.parametrization.state_at(flat)
    assert np.allclose(back[:3], x[:3], rtol=RT_TOL, atol=RT_TOL)
    assert np.allclose(np_wrap_angle(back[3] - x[3]), 0.0, rtol=0, atol=RT_TOL)
    assert np.allclose(res.parametrization.input_at(flat), u, rtol=RT_TOL, atol=RT_TOL)


def test_direction_is_a_real_choice(seed_back):
    # a robot driving forward is not what the backward parametrization returns
    flat = {"x": 0.0, "xd": 1.0, "xdd": 0.0, "y": 0.0, "yd": 0.0, "ydd": 0.0}
    x, y, v, theta = seed_back.parametrization.state_at(flat)
    assert (x, y, v) == (0.0, 0.0, -1.0)
    assert abs(np_wrap_angle(theta - np.pi)) == 0.0  # atan2(-0.0, -1) = -pi, the same heading


def test_kinematic_unicycle_is_not_flat_and_suggests_extension():
    with pytest.raises(NotFlatError) as info:
        flatness(unicycle(), ["x", "y"], reformulate=False)
    msg = str(info.value)
    assert "det J = 0 identically" in msg and "'unicycle'" in msg
    assert "the input 'omega' appears with zero gain" in msg
    assert "flatctl.extend(sys, 'v')" in msg and "det J = v" in msg


def test_suggestion_is_generic_not_by_name(eu):
    # z = (x + cos theta, y + sin theta): a has zero gain, extending omega regularizes J
    th = eu["theta"]
    with pytest.raises(NotFlatError, match=r"input 'a' appears with zero gain.*"
                                           r"extend\(sys, 'omega'\).*det J = 1"):
        flatness(eu, [eu["x"] + sp.cos(th), eu["y"] + sp.sin(th)], reformulate=False)


def test_the_suggested_extension_is_applied_by_default(seed, eu):
    # the kinematic unicycle as written: flatctl extends v itself (the extension it
    # suggests above) and states the result for the inputs as written
    res = flatness(unicycle(), ["x", "y"])
    how = res.reformulation
    assert how.extended == ("v",) and how.substitutions == ()
    assert res.system.state_names == ("x", "y", "theta", "v")
    assert res.J == seed.J and res.det == seed.det and res.singular_set == seed.singular_set
    named = {s.name: s for s in res.parametrization.flat_order}
    xd, yd = named["xd"], named["yd"]
    written = res.written_inputs()
    assert sp.simplify(written[unicycle()["v"]] - sp.sqrt(xd**2 + yd**2)) == 0
    assert set(written) == set(unicycle().inputs)
    th = eu["theta"]
    other = flatness(eu, [eu["x"] + sp.cos(th), eu["y"] + sp.sin(th)])
    assert other.reformulation.extended == ("omega",) and other.det == 1


def test_output_no_input_reaches():
    x, c, u = sp.symbols("x c u", real=True)
    sys = System.create("drifting", [x, c], [u], [u, 0])
    with pytest.raises(NotFlatError, match=r"Output c of 'drifting'.*first 2 time deriv"):
        flatness(sys, ["c"])


def test_more_outputs_than_inputs(flyer):
    with pytest.raises(NotFlatError, match=r"3 outputs.*only 2 inputs"):
        flatness(extended_unicycle(), ["x", "y", "theta"])


def test_non_affine_input_is_named():
    x, u = sp.symbols("x u", real=True)
    sys = System.create("cubic", [x], [u], [u**3])
    with pytest.raises(NotFlatError, match=r"not affine in the inputs \['u'\].*"
                                           r"Reformulating did not help.*u\*\*3"):
        flatness(sys, ["x"])


def test_extend_unicycle_equals_extended_unicycle(seed, eu):
    big = extend(unicycle(), "v")
    assert big.state_names == ("x", "y", "theta", "v") and big.input_names == ("a", "omega")
    assert set(big.state_names) == set(eu.state_names)
    res = flatness(big, ["x", "y"])
    assert res.orders == seed.orders and res.det == seed.det
    assert res.J == seed.J and res.drift == seed.drift
    assert res.singular_set == seed.singular_set
    mine = {s.name: e for s, e in res.parametrization.states.items()}
    assert mine == {s.name: e for s, e in seed.parametrization.states.items()}


def test_extend_defaults_and_errors():
    assert extend(unicycle(), "omega").input_names == ("v", "omega_dot")
    assert extend(unicycle(), "v", new_input="accel").input_names == ("accel", "omega")
    with pytest.raises(ModelError, match="'theta' is not an input"):
        extend(unicycle(), "theta")
    with pytest.raises(ModelError, match="new_input"):
        extend(unicycle(), "v", new_input="x")


def test_jerk_unicycle_order_three(jerk_unicycle, seed):
    s = jerk_unicycle
    v, th, a, om = s["v"], s["theta"], s["a"], s["omega"]
    res = flatness(s, ["x", "y"])
    assert res.orders == (3, 3) and res.det == v
    assert zero(res.J - seed.J)
    b = sp.Matrix([-2 * a * om * sp.sin(th) - v * om**2 * sp.cos(th),
                   2 * a * om * sp.cos(th) - v * om**2 * sp.sin(th)])
    assert zero(res.drift - b)
    rng = np.random.default_rng(2)
    x = np.array([rng.normal(size=N_POINTS), rng.normal(size=N_POINTS),
                  rng.uniform(0.2, 3.0, N_POINTS), rng.uniform(-np.pi, np.pi, N_POINTS),
                  rng.normal(size=N_POINTS), rng.normal(size=N_POINTS)])
    u = rng.normal(size=(2, N_POINTS))
    flat = res.flat_values(x, u)
    back = res.parametrization.state_at(flat)
    assert np.allclose(np_wrap_angle(back[3] - x[3]), 0.0, rtol=0, atol=RT_TOL)
    assert np.allclose(np.delete(back, 3, 0), np.delete(x, 3, 0), rtol=RT_TOL, atol=RT_TOL)
    assert np.allclose(res.parametrization.input_at(flat), u, rtol=RT_TOL, atol=RT_TOL)


def test_damped_chain_drift_exact(chain):
    x1, x2, x3, u, c = (chain[n] for n in ("x1", "x2", "x3", "u", "c"))
    res = flatness(chain, ["x1"])
    assert res.orders == (3,) and res.derivatives == ((x1, x2, x3),)
    assert zero(res.drift[0] - (-sp.sin(x1) - c * x3))
    assert sp.ImmutableMatrix([[x1**2 + 1]]) == res.J
    assert res.singular_set == sp.false  # 1 + x1^2 > 0 on the reals
    z, zd, zdd, zddd = res.parametrization.flat_symbols[0]
    assert res.parametrization.states == {x1: z, x2: zd, x3: zdd}
    assert zero(res.parametrization.inputs[u] - (zddd + sp.sin(z) + c * zdd) / (1 + z**2))
    rng = np.random.default_rng(3)
    x, uu = rng.normal(size=(3, N_POINTS)), rng.normal(size=(1, N_POINTS))
    flat = res.flat_values(x, uu, params={"c": 0.7})
    assert np.allclose(res.parametrization.state_at(flat, {"c": 0.7}), x, rtol=0, atol=RT_TOL)
    assert np.allclose(res.parametrization.input_at(flat, {"c": 0.7}), uu, rtol=0, atol=RT_TOL)


def test_three_outputs(flyer):
    v, th, g = flyer["v"], flyer["theta"], flyer["g"]
    res = flatness(flyer, ["x", "y", "z"])
    assert res.orders == (2, 2, 2) and res.det == v
    assert zero(res.drift - sp.Matrix([0, 0, -g]))
    J = sp.Matrix([[sp.cos(th), -v * sp.sin(th), 0], [sp.sin(th), v * sp.cos(th), 0],
                   [0, 0, 1]])
    assert zero(res.J - J)
    zdd = res.parametrization.flat_symbols[2][2]
    assert res.parametrization.inputs[flyer["c"]] == g + zdd
    rng = np.random.default_rng(4)
    x = rng.normal(size=(6, N_POINTS))
    x[3] = rng.uniform(0.2, 3.0, N_POINTS)
    x[4] = rng.uniform(-np.pi, np.pi, N_POINTS)
    u = rng.normal(size=(3, N_POINTS))
    flat = res.flat_values(x, u, params={"g": 9.81})
    back = res.parametrization.state_at(flat, {"g": 9.81})
    assert np.allclose(np_wrap_angle(back[4] - x[4]), 0.0, rtol=0, atol=RT_TOL)
    assert np.allclose(np.delete(back, 4, 0), np.delete(x, 4, 0), rtol=0, atol=RT_TOL)
    assert np.allclose(res.parametrization.input_at(flat, {"g": 9.81}), u, rtol=0, atol=RT_TOL)


def test_zero_dynamics_gives_no_parametrization(eu):
    res = flatness(eu, ["x", "theta"])
    assert res.orders == (2, 1) and res.det == sp.cos(eu["theta"])
    assert res.singular_set == sp.Eq(sp.cos(eu["theta"]), 0)
    assert res.parametrization is None and "zero" in res.parametrization_note


def test_non_square_uses_gram_determinant(eu):
    v, th = eu["v"], eu["theta"]
    res = flatness(eu, ["x"])
    assert res.det is None and "det(J J^T)" in res.singular_note
    assert zero(res.singular_factors[0] - (sp.cos(th)**2 + v**2 * sp.sin(th)**2))
    assert res.to_json()["det"] is None


def test_json_report_latex_frozen(seed):
    data = json.loads(json.dumps(seed.to_json()))
    assert data["orders"] == [2, 2] and data["det"] == "v" and data["drift"] == ["0", "0"]
    assert data["J"] == [["cos(theta)", "-v*sin(theta)"], ["sin(theta)", "v*cos(theta)"]]
    assert data["singular_set"] == "Eq(v, 0)"
    assert data["parametrization"]["theta"] == "atan2(yd, xd)"
    text = seed.report()
    for piece in ("orders r: (2, 2)", "det J = v", "Eq(v, 0)", "theta = atan2(yd, xd)"):
        assert piece in text
    assert r"\det J = v" in seed.latex()
    assert rich_latex(seed) == f"$${seed.latex()}$$"     # what a notebook displays
    with pytest.raises(dataclasses.FrozenInstanceError):
        seed.det = 0
    assert isinstance(seed, FlatnessResult)


@pytest.mark.parametrize("outputs, match", [
    (["a"], "not a state"), (["nope"], "no symbol 'nope'"), ([], "non-empty"),
    ("x", "non-empty"), (["x", "x"], "twice"),
])
def test_bad_outputs(eu, outputs, match):
    with pytest.raises(ModelError, match=match):
        flatness(eu, outputs)


def test_bad_direction(eu):
    with pytest.raises(ModelError, match="direction must be"):
        flatness(eu, ["x", "y"], direction=0)


def test_polar_pattern_with_a_gain():
    """x' = R v cos(theta), y' = R v sin(theta): the polar pair with K = R."""
    x, y, v, th, a, om, R = sp.symbols("x y v theta a omega R", real=True)
    sys = System.create("wheel", [x, y, v, th], [a, om],
                        [R * v * sp.cos(th), R * v * sp.sin(th), a, om],
                        parameters=[R], positive=["R"])
    res = flatness(sys, ["x", "y"])
    xd, yd = res.parametrization.flat_symbols[0][1], res.parametrization.flat_symbols[1][1]
    assert res.det == sys["R"]**2 * sys["v"]
    assert zero(res.parametrization.states[sys["v"]] - sp.sqrt(xd**2 + yd**2) / sys["R"])
    rng = np.random.default_rng(5)
    xs = np.array([rng.normal(size=N_POINTS), rng.normal(size=N_POINTS),
                   rng.uniform(0.2, 3.0, N_POINTS), rng.uniform(-np.pi, np.pi, N_POINTS)])
    u = rng.normal(size=(2, N_POINTS))
    flat = res.flat_values(xs, u, params={"R": 0.5})
    back = res.parametrization.state_at(flat, {"R": 0.5})
    assert np.allclose(back[:3], xs[:3], rtol=0, atol=RT_TOL)
    assert np.allclose(res.parametrization.input_at(flat, {"R": 0.5}), u, rtol=0, atol=RT_TOL)


def test_unrecognized_equation_falls_back_honestly():
    x, y, u = sp.symbols("x y u", real=True)
    sys = System.create("cubic-link", [x, y], [u], [y**3 + y, u])
    res = flatness(sys, ["x"])
    assert res.orders == (2,) and res.singular_set == sp.false  # J = 3 y^2 + 1 > 0
    assert res.parametrization is None
    assert "no recognized pattern solves for ['y']" in res.parametrization_note
    assert res.to_json()["parametrization"] is None
    assert "parametrization: none" in res.report()
