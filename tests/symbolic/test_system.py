"""flatctl.symbolic.System: construction, validation, names, time derivatives along f,
parameter signs, JSON and LaTeX.
"""

import re

import pytest
import sympy as sp

import flatctl as fc
from flatctl import ModelError, System
from flatctl.symbolic import MAX_NAME_LENGTH

from _support import rich_latex


def test_unicycle_is_3_7():
    sys = fc.unicycle()
    _x, _y, th, v, w = (sys[n] for n in ("x", "y", "theta", "v", "omega"))
    assert sys.state_names == ("x", "y", "theta") and sys.input_names == ("v", "omega")
    expected = sp.Matrix([v * sp.cos(th), v * sp.sin(th), w])
    assert sp.simplify(sys.f - expected) == sp.zeros(3, 1)
    assert all(s.is_real for s in (*sys.states, *sys.inputs))


def test_extended_unicycle_is_3_6():
    sys = fc.extended_unicycle()
    _x, _y, v, th, a, w = (sys[n] for n in ("x", "y", "v", "theta", "a", "omega"))
    assert sys.state_names == ("x", "y", "v", "theta") and sys.input_names == ("a", "omega")
    assert sp.simplify(sys.f - sp.Matrix([v * sp.cos(th), v * sp.sin(th), a, w])) == \
        sp.zeros(4, 1)


def test_symbols_matched_by_name_and_assumptions_kept():
    x, u, k = sp.symbols("x u k")  # no assumptions: matched to the system's own symbols
    sys = System.create("lin", ["x"], ["u"], {x: -k * x + u}, ["k"], positive=["k"])
    assert sys["k"].is_positive and sys["x"].is_real
    assert sys.f[0].free_symbols == {sys["x"], sys["u"], sys["k"]}


def test_time_derivative_with_and_without_law():
    sys = fc.unicycle()
    x, y, th, v = (sys[n] for n in ("x", "y", "theta", "v"))
    d = sys.time_derivative(x**2 + y**2)
    assert sp.simplify(d - 2 * v * (x * sp.cos(th) + y * sp.sin(th))) == 0
    closed = sys.time_derivative(x**2 + y**2, law={"v": -x, "omega": 0})
    assert sp.simplify(closed + 2 * x * (x * sp.cos(th) + y * sp.sin(th))) == 0
    assert sys.closed_loop({"v": 1, "omega": th})[2] == th


@pytest.mark.parametrize("kwargs, fragment", [
    (dict(states=["x", "y"], inputs=["u"], dynamics=[sp.Symbol("u")]), "2 states"),
    (dict(states=["x"], inputs=["u"], dynamics={"x": sp.Symbol("z")}), "undeclared symbol 'z'"),
    (dict(states=["x", "x"], inputs=[], dynamics=[0, 0]), "Duplicate name 'x'"),
    (dict(states=["x"], inputs=["x"], dynamics=[0]), "Duplicate name 'x'"),
    (dict(states=["x"], inputs=[], dynamics={"y": 0}), "not a state"),
    (dict(states=["x"], inputs=[], dynamics={"x": "x+1"}), "never evaluates text"),
    (dict(states=["lambda"], inputs=[], dynamics=[0]), "not usable"),
    (dict(states=["pi"], inputs=[], dynamics=[0]), "not usable"),
    (dict(states=[], inputs=[], dynamics=[]), "no state"),
    (dict(states=["x"], inputs=[], dynamics=[0], positive=["q"]), "not declared"),
    (dict(states="xy", inputs=[], dynamics=[0, 0]), "must be a list of names"),
    (dict(states=["x"], inputs="u", dynamics=[0]), "must be a list of names"),
    (dict(states=["x"], inputs=[], dynamics=[0], parameters=["k"], positive="k"),
     "must be a list of names"),
    (dict(states=["x" * 65], inputs=[], dynamics=[0]), "at most 64"),
    (dict(states=["x\u0443"], inputs=[], dynamics=[0]), "U+0443"),
    (dict(states=["x"], inputs=[], dynamics=[float("nan")]), "non-finite"),
    (dict(states=["x"], inputs=[], dynamics=[True]), "bool"),
    (dict(states=["x"], inputs=[], dynamics=[sp.zoo]), "infinite or undefined"),
    (dict(states=["x"], inputs=[], dynamics=[sp.Symbol("x") + sp.nan]), "infinite or undefined"),
])
def test_model_errors(kwargs, fragment):
    with pytest.raises(ModelError, match=re.escape(fragment)):
        System.create("bad", **kwargs)


@pytest.mark.parametrize("name", ["unicycle", "extended-unicycle", "mass_spring-2",
                                  "strogatz-7.2.3", "a" * MAX_NAME_LENGTH])
def test_system_names_in_the_rule_are_kept(name):
    assert System.create(name, ["x"], [], [0]).name == name


@pytest.mark.parametrize("name, fragment", [
    ("a" * (MAX_NAME_LENGTH + 1), f"at most {MAX_NAME_LENGTH}"),
    ("../../x", "not a system name"), ("a/b", "not a system name"),
    ("my robot", "not a system name"),
    ("2dof", "not a system name"), ("-x", "not a system name"), ("\u00e9", "U+00E9"),
    ("", "empty"), (3, "must be a string"),
])
def test_system_names_outside_the_rule_are_refused(name, fragment):
    """A system name becomes a law name, reports and file names: ASCII, bounded."""
    with pytest.raises(ModelError, match=re.escape(fragment)) as info:
        System.create(name, ["x"], [], [0])
    assert "Fix:" in str(info.value)
    with pytest.raises(ModelError, match=re.escape(fragment)):  # also built without create
        System(name, (sp.Symbol("x", real=True),), (), (), sp.ImmutableMatrix([0]))


def test_law_validation():
    sys = fc.unicycle()
    x = sys["x"]
    with pytest.raises(ModelError, match="misses the inputs \\['omega'\\]"):
        sys.law({"v": -x})
    with pytest.raises(ModelError, match="'a', which is not an input"):
        sys.law({"v": -x, "omega": 0, "a": 1})
    with pytest.raises(ModelError, match="may not use 'v'"):
        sys.law({"v": -x, "omega": sys["v"]})
    law = sys.law({"omega": 0, "v": -x})
    assert list(law) == list(sys.inputs)


def test_json_and_latex():
    sys = fc.unicycle()
    data = sys.to_json()
    assert data["dynamics"]["x"] == "v*cos(theta)"
    assert r"\dot{x}" in sys.latex()
    assert rich_latex(sys) == f"$${sys.latex()}$$"       # what a notebook displays
