"""A model file's numbers for running it: the ``[parameters]`` table and ``[plan]``.

Each refusal names the key and the value that arrived; values are exact; the plan's
numbers are checked against the system's names.
"""

import math

import pytest
import sympy as sp

from flatctl.errors import ModelError
from flatctl.symbolic import MAX_PLAN_INTERVALS, PlanSpec, load_model, loads_model

from _support import EXAMPLES

HEAD = '''
name = "cart"
states = ["p", "v"]
inputs = ["F"]
positive = ["m", "c"]
{extra}
[dynamics]
p = "v"
v = "(F - c*v)/m"
'''
VALUES = "[parameters]\nm = 2.0\nc = 0.1\n"


def cart(extra: str = VALUES, tail: str = ""):
    return loads_model(HEAD.format(extra=extra) + tail, source="cart.toml")


def refused(extra: str = VALUES, tail: str = "") -> str:
    with pytest.raises(ModelError) as info:
        cart(extra, tail)
    return str(info.value)


def test_the_table_declares_the_parameters_in_order_with_exact_values():
    model = cart()
    assert model.system.parameter_names == ("m", "c")
    assert model.params == {"m": 2, "c": sp.Rational(1, 10)}     # 0.1 by its decimal text
    assert model.system["m"].is_positive                           # the declared sign holds
    assert model.to_json()["parameters"] == {"m": "2", "c": "1/10"}


def test_the_list_form_gives_no_values():
    model = cart('parameters = ["m", "c"]')
    assert model.system.parameter_names == ("m", "c") and model.params == {}


@pytest.mark.parametrize("extra, fragments", [
    ("[parameters]\nm = -1\nc = 0.1\n", ["cart.toml: [parameters].m = -1", "positive"]),
    ("[parameters]\nm = \"2\"\nc = 0.1\n", ["[parameters].m", "'2'", "number"]),
    ("[parameters]\nm = [2]\nc = 0.1\n", ["[parameters].m", "[2]"]),
    ("[parameters]\nm = nan\nc = 0.1\n", ["[parameters].m", "finite"]),
    ("assumptions = [\"m < 1\"]\n[parameters]\nm = 2\nc = 0.1\n",
     ["m = 2", "assumptions[0] = m < 1"]),
])
def test_bad_values_are_refused_naming_key_and_value(extra, fragments):
    message = refused(extra)
    for fragment in fragments:
        assert fragment in message, message


def test_overrides_merge_by_name_and_are_checked_like_the_file():
    model = cart()
    assert model.parameter_values({"c": 0.25}) == {"m": 2, "c": sp.Rational(1, 4)}
    with pytest.raises(ModelError, match=r"'mm' is not a parameter of 'cart' \(did you mean "
                                         r"'m'\?\)"):
        model.parameter_values({"mm": 1})
    with pytest.raises(ModelError, match=r"--param m = 0 contradicts"):
        model.parameter_values({"m": 0}, where="--param")


PLAN = '''
[plan]
x0 = [0, 0]
xf = {p = 1.5}
bounds = {F = [-1, 1], v = [-inf, 2]}
tf = 4
N = 30
'''


def test_plan_is_read_with_its_forms():
    spec = cart(tail=PLAN).plan
    assert dict(spec.x0) == {"p": 0.0, "v": 0.0}       # a list: every state, in order
    assert dict(spec.xf) == {"p": 1.5}                  # a table: a subset, the rest free
    assert dict(spec.bounds) == {"F": (-1.0, 1.0), "v": (-math.inf, 2.0)}
    assert (spec.tf, spec.N) == (4.0, 30)
    assert spec.to_json()["bounds"]["v"] == [None, 2.0]   # an open side is null in JSON
    free = cart(tail="[plan]\nx0 = [0, 0]\nxf = [1, 0]\n").plan
    assert (free.tf, free.N, dict(free.bounds)) == (None, 50, {})


@pytest.mark.parametrize("plan, fragments", [
    ("x0 = [0]\nxf = [1, 0]", ["[plan].x0 lists 1 numbers", "2 states ['p', 'v']"]),
    ("x0 = [0, 0]\nxf = {q = 1}", ["[plan].xf.q", "'q' is not a state"]),
    ("x0 = [0, 0]\nxf = {vv = 1}", ["did you mean 'v'?"]),
    ("x0 = [0, 0]", ["needs the key(s) ['xf']"]),
    ("x0 = [0, 0]\nxf = [1, 0]\nbounds = {G = [0, 1]}", ["[plan].bounds.G", "not a state or "
                                                         "input"]),
    ("x0 = [0, 0]\nxf = [1, 0]\nbounds = {F = [1, -1]}", ["[plan].bounds.F = [1, -1]",
                                                          "swap them"]),
    ("x0 = [0, 0]\nxf = [1, 0]\nbounds = {F = [1]}", ["[plan].bounds.F", "[lo, hi]"]),
    ("x0 = [0, 0]\nxf = [1, 0]\ntf = 0", ["[plan].tf must be > 0", "got 0"]),
    ("x0 = [0, 0]\nxf = [1, 0]\nN = 1", ["[plan].N", "from 2 to 10000", "got 1"]),
    ("x0 = [0, 0]\nxf = [1, 0]\nN = 2.5", ["[plan].N", "got 2.5"]),
    (f"x0 = [0, 0]\nxf = [1, 0]\nN = {MAX_PLAN_INTERVALS + 1}", ["got 10001"]),
    ("x0 = [0, 0]\nxf = [1, \"a\"]", ["[plan].xf[1] (v)", "'a'"]),
    ("x0 = [0, 0]\nxf = [1, 0]\nbound = {F = [0, 1]}", ["unknown key(s) ['bound']",
                                                       "did you mean 'bounds'?"]),
])
def test_bad_plans_are_refused_naming_key_and_value(plan, fragments):
    message = refused(tail="[plan]\n" + plan + "\n")
    assert message.startswith("cart.toml: [plan]"), message
    for fragment in fragments:
        assert fragment in message, message


def test_a_plan_that_is_not_a_table_is_refused():
    text = HEAD.format(extra="plan = 3\n" + VALUES)
    with pytest.raises(ModelError, match=r"\[plan\] must be a TOML table; got int 3"):
        loads_model(text, source="cart.toml")


def test_planspec_checks_what_it_is_given():
    assert PlanSpec({"p": 0}, {"p": 1}).N == 50
    with pytest.raises(ModelError, match="lo > hi"):
        PlanSpec({"p": 0}, {"p": 1}, {"F": (1, 0)})
    with pytest.raises(ModelError, match=r"PlanSpec\.N"):
        PlanSpec({"p": 0}, {"p": 1}, N=0)
    with pytest.raises(ModelError, match=r"PlanSpec.x0\['p'\] must be finite"):
        PlanSpec({"p": math.inf}, {"p": 1})


def test_the_example_robot_loads_with_its_numbers():
    model = load_model(EXAMPLES / "hovercraft.toml")
    assert model.params == {"m": 2, "c": sp.Rational(1, 2), "k": 1, "d": sp.Rational(3, 2)}
    assert dict(model.plan.xf) == {"x": 4.0, "y": 2.0, "vx": 0.0, "vy": 0.0}
    assert model.plan.N == 60 and model.plan.tf is None
    assert dict(model.system.units)["Fx"] == "N"
