"""TOML model files (flatctl.symbolic.loads_model, load_model, ModelFile): the example
files against the built-ins and closed forms, the base model, bad files that name the
key, outputs, models without inputs, invariants, paths.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import flatctl
from flatctl.errors import ModelError
from flatctl.symbolic import ModelFile, load_model, loads_model, parse_expression

from _support import DEMO_MODEL, EXAMPLES

#: lambdify evaluates in double precision; the formulas are a few operations deep.
NUMERIC_RTOL = 1e-12


def is_zero(e: sp.Expr) -> bool:
    return sp.simplify(e) == 0


def test_unicycle_example_exact_dynamics_v_and_law():
    m = load_model(EXAMPLES / "unicycle_lyapunov.toml")
    sys_ = m.system
    x, y, th, v, om = (sys_[n] for n in ("x", "y", "theta", "v", "omega"))
    k1, k2 = sys_["k1"], sys_["k2"]
    assert sys_.state_names == ("x", "y", "theta")
    assert sys_.input_names == ("v", "omega")
    assert all(sys_[k].is_positive for k in ("k1", "k2", "k3"))
    expected = [v * sp.cos(th), v * sp.sin(th), om]
    assert all(is_zero(a - b) for a, b in zip(sys_.f, expected))
    assert is_zero(m.V - (x**2 + y**2 + th**2) / 2)
    assert list(m.law) == [v, om]
    assert is_zero(m.law[v] + k1 * (x * sp.cos(th) + y * sp.sin(th)))
    assert is_zero(m.law[om] + k2 * th)
    assert m.outputs == (x, y)
    # the closed loop decreases V: V' = -k1 (x cos + y sin)^2 - k2 theta^2
    vdot = sys_.time_derivative(m.V, m.law)
    assert is_zero(vdot + k1 * (x * sp.cos(th) + y * sp.sin(th)) ** 2 + k2 * th**2)
    assert m.source.endswith("unicycle_lyapunov.toml")


def test_unicycle_example_equals_builtin_and_numeric_crosscheck():
    loaded = load_model(EXAMPLES / "unicycle_lyapunov.toml").system
    builtin = flatctl.unicycle()
    assert loaded.states == builtin.states and loaded.inputs == builtin.inputs
    assert loaded.f == builtin.f
    assert sp.simplify(loaded.f - builtin.f) == sp.zeros(3, 1)
    args = (*loaded.states, *loaded.inputs)
    f = sp.lambdify(args, loaded.f, "numpy")
    pt = (0.3, -1.2, 0.7, 1.5, -0.4)
    want = [1.5 * math.cos(0.7), 1.5 * math.sin(0.7), -0.4]
    np.testing.assert_allclose(np.ravel(f(*pt)), want, rtol=NUMERIC_RTOL)


def test_mass_spring_damper_example_semidefinite_vdot():
    m = load_model(str(EXAMPLES / "mass_spring_damper.toml"))
    s = m.system
    x, v, u, k, c = (s[n] for n in ("x", "v", "u", "k", "c"))
    assert is_zero(s.f[0] - v) and is_zero(s.f[1] - (-k * x - c * v + u))
    assert s["k"].is_positive and s["c"].is_positive
    assert m.law == {u: sp.Integer(0)}
    assert is_zero(m.V - (k * x**2 / 2 + v**2 / 2))
    assert is_zero(s.time_derivative(m.V, m.law) + c * v**2)
    assert m.outputs is None


def test_extended_unicycle_example_equals_builtin():
    m = load_model(EXAMPLES / "extended_unicycle.toml")
    ref = flatctl.extended_unicycle()
    assert m.system.f == ref.f and m.system.states == ref.states
    assert m.outputs == (ref["x"], ref["y"])
    assert m.V is None and m.law is None


def test_not_positive_definite_example():
    m = load_model(EXAMPLES / "not_positive_definite.toml")
    s = m.system
    x, y = s.states
    assert x**2 / 2 == m.V
    closed = s.closed_loop(m.law)
    A = closed.jacobian(s.states)
    assert closed.subs({x: 0, y: 0}) == sp.zeros(2, 1)
    assert all(sp.re(ev) < 0 for ev in A.eigenvals())  # asymptotically stable
    assert m.V.subs(x, 0) == 0  # vanishes on x = 0 for every y: not positive definite
    assert is_zero(s.time_derivative(m.V, m.law) + x**2)


def test_to_json_round_trip_through_text():
    m = load_model(EXAMPLES / "unicycle_lyapunov.toml")
    j = m.to_json()
    assert j["system"]["dynamics"] == {"x": "v*cos(theta)", "y": "v*sin(theta)",
                                       "theta": "omega"}
    assert j["flatness"] == {"outputs": ["x", "y"]}
    symbols = {s.name: s for s in (*m.system.states, *m.system.parameters)}
    assert parse_expression(j["lyapunov"]["V"], symbols) == m.V


#: The model file with every section (x' = y, y' = -k x + u, V, law u = -y, outputs).
BASE = DEMO_MODEL


def variant(old: str, new: str) -> str:
    assert old in BASE
    return BASE.replace(old, new)


def test_base_model_loads():
    m = loads_model(BASE, source="demo.toml")
    x, y, u, k = (m.system[n] for n in ["x", "y", "u", "k"])
    assert m.system.f == sp.ImmutableMatrix([y, -k * x + u])
    assert m.law == {u: -y} and m.outputs == (x,)
    assert is_zero(m.system.time_derivative(m.V, m.law) + y**2)
    assert isinstance(m, ModelFile) and m.source == "demo.toml"


@pytest.mark.parametrize("text, key", [
    ("name = ", "not valid TOML"),
    (BASE + "\n[dynamics]\nx = \"1\"\n", "not valid TOML"),
    (variant('x = "y"\n', 'x = "y"\nx = "1"\n'), "not valid TOML"),
    (variant('name = "demo"\n', ""), "'name'"),
    (variant('states = ["x", "y"]\n', ""), "'states'"),
    (variant('inputs = ["u"]\n', ""), "'inputs'"),
    ("name = 'a'\nstates = ['x']\ninputs = []\n", "'dynamics'"),
    (variant('name = "demo"', "name = 3"), "'name'"),
    (variant('states = ["x", "y"]', 'states = "x"'), "'states'"),
    (variant('states = ["x", "y"]', "states = []"), "'states'"),
    (variant('parameters = ["k"]', "parameters = [1]"), "'parameters'"),
    (variant('states = ["x", "y"]', 'states = ["x", "x"]'), "'states'"),
    (variant('states = ["x", "y"]', 'states = ["x", "sin"]'), "'states'"),
    (variant('states = ["x", "y"]', 'states = ["x", "\u0443"]'), "U+0443"),
    (variant('inputs = ["u"]', 'inputs = ["u", "x"]'), "Duplicate name 'x'"),
    (variant('positive = ["k"]', 'positive = ["q"]'), "'positive'"),
    (variant('positive = ["k"]', 'positive = ["u"]'), "'positive'"),
    (variant('positive = ["k"]', 'positive = ["k"]\nnonnegative = ["k"]'), "'nonnegative'"),
    (variant('name = "demo"', 'name = "demo"\nstats = ["x"]'), "'stats'"),
    (variant("[flatness]", "[flatnes]"), "'flatnes'"),
    (variant('x = "y"', "x = 1"), "[dynamics].x"),
    (variant('y = "-k*x + u"\n', ""), "[dynamics]"),
    (variant('y = "-k*x + u"', 'y = "-k*x + u"\nz = "1"'), "'z'"),
    (variant('y = "-k*x + u"', 'y = "-k*x + w"'), "[dynamics].y"),
    (variant("[dynamics]\n", "dynamics = 1\n[dynamics_]\n"), "'dynamics_'"),
    (variant('V = "k*x**2/2 + y**2/2"\n', ""), "'V'"),
    (variant('V = "k*x**2/2 + y**2/2"', 'V = "k*x**2/2 + u**2"'), "[lyapunov].V"),
    (variant('V = "k*x**2/2 + y**2/2"', 'V = "x**2 + u"'), "'u' is an input"),
    (variant('V = "k*x**2/2 + y**2/2"', 'V = 2'), "[lyapunov].V"),
    (variant("[lyapunov.law]", "[lyapunov.laws]"), "'laws'"),
    (variant('u = "-y"', 'u = "-y + q"'), "'q'"),
    (variant('V = "k*x**2/2 + y**2/2"', 'V = "x**2"\nW = "y"'), "'W'"),
    (variant('[lyapunov.law]\nu = "-y"\n', ""), "[lyapunov.law]"),
    (variant('u = "-y"', 'w = "-y"'), "'w'"),
    (variant('u = "-y"', 'u = "-y"\nw = "1"'), "'w'"),
    (variant('u = "-y"', 'u = "-u"'), "[lyapunov.law].u"),
    (variant('[lyapunov.law]\nu = "-y"', 'law = "u = -y"'), "[lyapunov.law]"),
    (variant("[lyapunov]\n", "lyapunov = 3\n[lyap]\n"), "'lyap'"),
    (variant('outputs = ["x"]', 'outputs = "x"'), "[flatness].outputs"),
    (variant('outputs = ["x"]', "outputs = []"), "[flatness].outputs"),
    (variant('outputs = ["x"]', 'outputs = ["u"]'), "[flatness].outputs[0]"),
    (variant('outputs = ["x"]', 'outputs = ["x", "y"]'), "[flatness].outputs"),
    (variant('outputs = ["x"]', 'outputs = ["k"]'), "[flatness].outputs"),
    (variant('outputs = ["x"]', 'output = ["x"]'), "'output'"),
])
def test_bad_model_files_name_the_key(text, key):
    with pytest.raises(ModelError) as info:
        loads_model(text, source="demo.toml")
    msg = str(info.value)
    assert msg.startswith("demo.toml") and key in msg, msg


def test_outputs_accept_expressions_and_parameters():
    m = loads_model(variant('outputs = ["x"]', 'outputs = ["x + k*y"]'))
    assert m.outputs == (m.system["x"] + m.system["k"] * m.system["y"],)


def test_model_without_inputs_may_omit_the_law():
    text = ('name = "decay"\nstates = ["x"]\ninputs = []\n[dynamics]\nx = "-x"\n'
            '[lyapunov]\nV = "x**2"\n')
    m = loads_model(text)
    assert m.law == {} and is_zero(m.system.time_derivative(m.V, m.law) + 2 * m.V)


def test_nonnegative_is_accepted():
    m = loads_model(variant('positive = ["k"]', 'nonnegative = ["k"]'))
    assert m.system["k"].is_nonnegative and m.system["k"].is_positive is None


def test_modelfile_checks_its_invariants():
    m = loads_model(BASE)
    with pytest.raises(ModelError, match="V and law come together"):
        ModelFile(m.system, m.V, None, None, "x")
    with pytest.raises(ModelError, match="misses the inputs"):
        ModelFile(m.system, m.V, {}, None, "x")
    with pytest.raises(ModelError, match="must be a System"):
        ModelFile("sys", None, None, None, "x")


def test_load_model_from_tmp_path(tmp_path):
    path = tmp_path / "demo.toml"
    path.write_text(BASE, encoding="utf-8")
    m = load_model(path)
    assert m.source == str(path) and m.system.name == "demo"
    assert load_model(str(path)).system == m.system
    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    assert load_model(bom).system == m.system


def test_load_model_errors_name_the_path(tmp_path):
    missing = tmp_path / "missing.toml"
    with pytest.raises(ModelError, match="does not exist") as info:
        load_model(missing)
    assert str(missing) in str(info.value)
    latin1 = tmp_path / "latin1.toml"
    latin1.write_bytes(BASE.replace('"demo"', '"d\xe9mo"').encode("latin-1"))
    with pytest.raises(ModelError, match=r"not UTF-8 text: byte 0xe9 at offset 9"):
        load_model(latin1)
    with pytest.raises(ModelError, match="Cannot read"):
        load_model(tmp_path)
    with pytest.raises(ModelError, match=r"str or pathlib\.Path"):
        load_model(3)
    bad = tmp_path / "bad.toml"
    bad.write_text(variant('x = "y"', 'x = "y ^ 2"'), encoding="utf-8")
    with pytest.raises(ModelError, match=r"bad\.toml: \[dynamics\]\.x: .*'\^' at column 3"):
        load_model(bad)


def test_duffing_example_has_no_inputs_and_no_law():
    m = load_model(EXAMPLES / "duffing_undamped.toml")
    x, y = m.system.states
    assert m.system.inputs == () and m.law == {}
    assert m.system.f == sp.ImmutableMatrix([y, -x - x**3])
    assert sp.expand(m.V - (x**2 / 2 + x**4 / 4 + y**2 / 2)) == 0
    assert sp.expand(m.system.time_derivative(m.V, m.law)) == 0  # conserved: not asymptotic
    assert m.region is None and m.equilibrium is None


def test_pendulum_example_is_local():
    m = load_model(EXAMPLES / "pendulum_local.toml")
    x1, x2 = m.system.states
    (b,) = m.system.parameters
    assert b.is_positive and m.system.inputs == ()
    assert m.system.f == sp.ImmutableMatrix([x2, -sp.sin(x1) - b * x2])
    assert sp.expand(m.V - (1 - sp.cos(x1) + x2**2 / 2)) == 0
    assert m.region == ("ball", 1)
    assert sp.simplify(m.system.time_derivative(m.V, m.law) + b * x2**2) == 0
