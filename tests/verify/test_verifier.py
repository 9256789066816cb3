"""Lyapunov verification (flatctl.verify.verify_lyapunov): the seed (3.10)+(3.11), wrong
laws refuted with real counterexamples, own systems, LaSalle, sums of squares, an honest
"unknown", the result's JSON and LaTeX, bad inputs.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl import Verdict, verify_lyapunov
from flatctl.errors import ModelError
from flatctl.symbolic import NUMPY_MODULES, loads_model

from _support import rich_latex

#: Random points at which a proven V-dot <= 0 is re-checked numerically.
N_CHECK = 2000
#: A counterexample's reported V-dot against the exact value at its point (30 digits):
#: a double-precision evaluation of a few terms, so rounding only.
CEX_RTOL = 1e-12


def _assert_nonpositive_numerically(result, seed=0):
    sys = result.system
    syms = (*sys.states, *sys.parameters)
    f = sp.lambdify(syms, result.vdot_raw, modules=NUMPY_MODULES)
    rng = np.random.default_rng(seed)
    cols = [rng.uniform(0.1, 5, N_CHECK) if (s.is_positive or s.is_nonnegative)
            else rng.uniform(-5, 5, N_CHECK) for s in syms]
    vals = np.asarray(f(*cols), dtype=float)
    assert np.all(vals[np.isfinite(vals)] <= 1e-9)


@pytest.fixture(scope="module")
def seed_result(pose_seed):
    """verify_lyapunov of the seed, computed once (the result is frozen)."""
    return verify_lyapunov(*pose_seed)


def test_seed_closed_form_and_verdict(pose_seed, seed_result):
    polar = pose_seed[0]
    res = seed_result
    rho, alpha, k1, k2 = (polar[n] for n in ("rho", "alpha", "k1", "k2"))
    assert sp.simplify(res.vdot - (-k1 * rho**2 * sp.cos(alpha)**2 - k2 * alpha**2)) == 0
    assert sp.simplify(res.vdot_raw - res.vdot) == 0
    assert res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.V_positive_definite is True
    assert res.counterexample is None
    assert res.proven and res.status == "proven"
    _assert_nonpositive_numerically(res)
    assert any("k1 > 0" in c for c in res.certificate)


def test_seed_lasalle(pose_seed, seed_result):
    polar = pose_seed[0]
    res = seed_result
    rho, alpha, delta = (polar[n] for n in ("rho", "alpha", "delta"))
    assert res.lasalle is not None and res.asymptotically_stable
    assert res.lasalle.invariant_set == sp.And(sp.Eq(rho, 0), sp.Eq(alpha, 0), sp.Eq(delta, 0))
    assert res.lasalle.zero_set == sp.And(sp.Eq(rho, 0), sp.Eq(alpha, 0))
    assert any("-delta*k1*k3" in s for s in res.lasalle.steps)


def test_alpha_dot_on_zero_set_is_minus_k1_k3_delta(polar):
    """On rho = 0, alpha = 0 the closed loop gives alpha-dot = -k1 k3 delta (a limit)."""
    field = polar.closed_loop(fc.pose_law(polar))
    rho, alpha, delta, k1, k3 = (polar[n] for n in ("rho", "alpha", "delta", "k1", "k3"))
    got = sp.limit(sp.simplify(field[1]).subs(rho, 0), alpha, 0)   # sympy's own limit
    assert sp.simplify(got + k1 * k3 * delta) == 0
    res = verify_lyapunov(polar, fc.pose_lyapunov(polar), fc.pose_law(polar))
    assert any("-delta*k1*k3" in step for step in res.lasalle.steps)


def test_removable_singularity_limit(polar):
    alpha = polar["alpha"]
    expr = sp.sin(alpha) * sp.cos(alpha) / alpha
    assert sp.limit(expr, alpha, 0) == 1
    guarded = fc.symbolic.guard_removable(expr)
    assert guarded.subs(alpha, 0) == 1
    f = sp.lambdify([alpha], guarded, modules=NUMPY_MODULES)
    assert f(0.0) == 1.0 and abs(f(1e-8) - 1.0) < 1e-15


def _wrong_laws(polar):
    rho, alpha, delta, k1, k2, k3 = (polar[n] for n in
                                     ("rho", "alpha", "delta", "k1", "k2", "k3"))
    v = k1 * rho * sp.cos(alpha)
    sc = sp.sin(alpha) * sp.cos(alpha) / alpha
    return {
        "flipped k3 term": {"v": v, "omega": k2 * alpha + k1 * sc * (alpha - k3 * delta)},
        "dropped k1 term": {"v": v, "omega": k2 * alpha},
        "v sign flipped": {"v": -v, "omega": k2 * alpha + k1 * sc * (alpha + k3 * delta)},
    }


@pytest.mark.parametrize("name", ["flipped k3 term", "dropped k1 term", "v sign flipped"])
def test_wrong_laws_refuted_with_real_counterexample(polar, name):
    V = fc.pose_lyapunov(polar)
    res = verify_lyapunov(polar, V, _wrong_laws(polar)[name])
    assert res.verdict is Verdict.INDEFINITE and res.status == "refuted"
    cex = res.counterexample
    assert cex is not None and cex.quantity == "vdot" and cex.vdot > 0
    # independent re-check: the raw V-dot at the point, exact rationals
    point = {polar[k]: sp.Rational(v) for k, v in {**cex.state, **cex.parameters}.items()}
    exact = sp.N(res.vdot_raw.xreplace(point), 30)
    assert exact > 0
    assert cex.vdot == pytest.approx(float(exact), rel=CEX_RTOL)  # the value it reports
    assert all(cex.parameters[k] > 0 for k in ("k1", "k2", "k3"))  # assumptions respected


def test_negative_k2_without_positive_assumption(pose_seed):
    polar, V, law = pose_seed
    res = verify_lyapunov(polar, V, law, assumptions={"k2": "real"})
    assert res.verdict is Verdict.INDEFINITE
    assert res.counterexample.parameters["k2"] < 0
    claim = res.claim("V-dot <= 0")
    assert claim.established is False and claim.accepted   # the exact re-check agreed


def test_definite_system(linear_definite):
    x, y = linear_definite["x"], linear_definite["y"]
    res = verify_lyapunov(linear_definite, (x**2 + y**2) / 2)
    assert sp.simplify(res.vdot + x**2 + y**2) == 0
    assert res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable and res.lasalle is None


def test_semidefinite_needs_lasalle(mass_spring_damper):
    s = mass_spring_damper
    x, v, k, c = (s[n] for n in ("x", "v", "k", "c"))
    res = verify_lyapunov(s, k * x**2 / 2 + v**2 / 2, {"u": 0})
    assert sp.simplify(res.vdot + c * v**2) == 0
    assert res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.lasalle.invariant_set == sp.And(sp.Eq(x, 0), sp.Eq(v, 0))
    assert res.asymptotically_stable


def test_V_not_positive_definite(linear_definite):
    x, y = linear_definite["x"], linear_definite["y"]
    res = verify_lyapunov(linear_definite, x**2 - y**2)
    assert res.V_positive_definite is False and res.status == "refuted"
    semi = verify_lyapunov(linear_definite, x**2 / 2)
    assert semi.V_positive_definite is False and "V = 0 at" in semi.V_reason
    assert semi.counterexample.quantity == "V" and semi.counterexample.state["x"] == 0.0


def test_V_zero_off_equilibrium_counterexample(mass_spring_damper):
    s = mass_spring_damper
    # u = k x cancels the spring: V-dot = -c v^2 <= 0, but V = v^2/2 vanishes for v = 0
    res = verify_lyapunov(s, s["v"] ** 2 / 2, {"u": s["k"] * s["x"]})
    assert res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.V_positive_definite is False and not res.proven and res.lasalle is None
    cex = res.counterexample
    assert cex.quantity == "V" and cex.V == 0.0 and cex.state["x"] != 0.0


def test_refuted_outside_a_region():
    """V-dot = -x^2 + x^6 is negative near 0 only: refuted at some |x| > 1."""
    x = sp.Symbol("x")
    sys = fc.System.create("tiny", ["x"], [], {"x": -x + x**5})
    res = verify_lyapunov(sys, x**2 / 2)
    # V-dot = -x^2 + x^6 > 0 for |x| > 1: refuted, with an exact point
    assert res.verdict is Verdict.INDEFINITE and abs(res.counterexample.state["x"]) > 1


def test_to_json_keys_and_latex(seed_result):
    res = seed_result
    data = json.loads(json.dumps(res.to_json()))
    assert {"system", "states", "V", "vdot", "verdict", "V_positive_definite", "certificate",
            "counterexample", "lasalle"} <= set(data)
    assert data["lasalle"]["invariant_set"] == "Eq(alpha, 0) & Eq(delta, 0) & Eq(rho, 0)"
    assert data["lasalle"]["asymptotically_stable"] is True
    assert data["region"] == {"kind": "global", "value": None, "certified": True,
                              "method": data["region"]["method"]}
    assert data["vdot_identically_zero"] is False and data["status"] == "proven"
    assert data["verdict"] == "negative semidefinite"
    assert r"\dot V" in res.latex()
    assert rich_latex(res) == f"$${res.latex()}$$"       # what a notebook displays


def test_bad_inputs(pose_seed):
    polar, V, law = pose_seed
    with pytest.raises(fc.ModelError, match="misses the inputs"):
        verify_lyapunov(polar, V, {"v": 0})
    with pytest.raises(fc.ModelError, match="may not use 'v'"):
        verify_lyapunov(polar, V + polar["v"], law)
    with pytest.raises(fc.ModelError, match="'positive', 'nonnegative' or 'real'"):
        verify_lyapunov(polar, V, law, assumptions={"k1": "big"})


def test_quartic_is_a_sum_of_squares():
    """V-dot = -x^4 + 2x^2 y - 2y^2 = -(x^2 - y)^2 - y^2: not term by term and not a
    quadratic form, but a sum of squares with an exact rational Gram matrix; zero only at
    the origin, so negative definite."""
    x, y = sp.symbols("x y")
    sys = fc.System.create("quartic", ["x", "y"], [], {"x": -x**3 + x * y, "y": x**2 - 2 * y})
    res = verify_lyapunov(sys, (x**2 + y**2) / 2)
    x, y = sys["x"], sys["y"]
    assert sp.expand(res.vdot - (-x**4 + 2 * x**2 * y - 2 * y**2)) == 0
    assert res.claim("V-dot <= 0").method == "sum of squares"
    assert res.verdict is Verdict.NEGATIVE_DEFINITE and res.asymptotically_stable


def test_unknown_is_honest():
    """V-dot = -x^2 + x sin(x) - y^2 = -x (x - sin x) - y^2 <= 0 everywhere (|sin x| <= |x|),
    but no rule of the fact library shows it and no counterexample exists: 'unknown'."""
    x, y = sp.symbols("x y")
    sys = fc.System.create("sine", ["x", "y"], [], {"x": -x + sp.sin(x), "y": -y})
    res = verify_lyapunov(sys, (x**2 + y**2) / 2)
    assert res.verdict is Verdict.UNKNOWN and res.status == "unknown"
    assert res.counterexample is None and not res.proven
    assert res.asymptotically_stable is None


@pytest.mark.parametrize("sys_", [None, "unicycle"])
def test_verify_lyapunov_needs_a_system(sys_):
    with pytest.raises(ModelError, match="needs a flatctl System"):
        verify_lyapunov(sys_, sp.Symbol("x") ** 2)


def test_model_file_equilibrium_and_assumptions_reach_the_verifier():
    model = loads_model('''
name = "shifted"
states = ["x"]
inputs = []
parameters = ["a"]
positive = ["a"]
assumptions = ["a < 3"]
[dynamics]
x = "-a*(x - 1)"
[lyapunov]
V = "(x - 1)**2"
equilibrium = {x = 1}
''')
    res = verify_lyapunov(model.system, model.V, model.law, list(model.assumptions),
                          equilibrium=model.equilibrium)
    assert res.proven and res.asymptotically_stable is True
    assert res.equilibrium[model.system["x"]] == 1
