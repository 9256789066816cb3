"""Units of a system's names: ``System.create(..., units=...)``, a model file's ``[units]``,
and how they travel through extension and changes of coordinates.
"""

from __future__ import annotations

import pickle

import pytest
import sympy as sp

import flatctl as fc
from flatctl.symbolic import MAX_UNIT_LENGTH, Units

from _support import POLAR_ARM_MODEL

#: The curvature-input car of the issue: kappa in 1/m.
CAR = """\
name = "car"
states = ["x", "y", "theta"]
inputs = ["v", "kappa"]

[dynamics]
x = "v*cos(theta)"
y = "v*sin(theta)"
theta = "v*kappa"
"""


def _car(units_table: str) -> fc.ModelFile:
    return fc.loads_model(CAR + "\n[units]\n" + units_table, "car.toml")


def test_model_file_units_reach_the_system():
    model = _car('kappa = "1/m"\nx = "m"\ntheta = "rad"')
    assert dict(model.system.units) == {"kappa": "1/m", "x": "m", "theta": "rad"}
    assert model.to_json()["system"]["units"] == {"kappa": "1/m", "x": "m", "theta": "rad"}
    assert fc.loads_model(CAR).system.units == {}          # optional
    assert "units" not in fc.loads_model(CAR).system.to_json()


def test_parameters_may_carry_units():
    model = fc.loads_model(POLAR_ARM_MODEL, "polar_arm.toml")
    assert model.system.units["J0"] == "kg*m^2" and model.system.units["F"] == "N"


@pytest.mark.parametrize(("table", "pattern"), [
    ('kapa = "1/m"', r"car\.toml: \[units\]\.kapa: 'kapa' is not a state, input or parameter "
                     r"of 'car' \(did you mean 'kappa'\?\).*Fix"),
    ('t = "s"', r"\[units\]\.t: 't' is not a state.*time is always in s"),
    ("kappa = 3", r"\[units\]\.kappa: the unit 3 is of type int, not text\. Fix"),
    ('kappa = ""', r"\[units\]\.kappa: the unit '' is empty\. Fix"),
    ('kappa = "$1/m$"', r"\[units\]\.kappa: the unit '\$1/m\$' contains '\$'\. Fix"),
    ('x = "[m]"', r"\[units\]\.x: .* contains '\['"),
    (f'x = "{"m" * (MAX_UNIT_LENGTH + 1)}"', r"\[units\]\.x: .* 33 characters long \(at most "
                                              r"32\)"),
    ('x = "m\\nm"', r"\[units\]\.x: .* contains '\\n'"),
])
def test_bad_units_name_the_key_and_the_fix(table, pattern):
    with pytest.raises(fc.ModelError, match=pattern):
        _car(table)


def test_units_must_be_a_table():
    with pytest.raises(fc.ModelError, match=r"car\.toml: \[units\] must be a table.*Fix"):
        fc.loads_model('units = "m"\n' + CAR, "car.toml")


def test_system_create_checks_units_and_leaves_them_out_of_equality():
    u = sp.Symbol("u")
    sys = fc.System.create("lin", ["x"], ["u"], [u], units={"x": "m", u: "m/s"})
    assert isinstance(sys.units, Units) and dict(sys.units) == {"x": "m", "u": "m/s"}
    bare = fc.System.create("lin", ["x"], ["u"], [u])
    assert sys == bare and hash(sys) == hash(bare)          # units are labels, not the model
    assert pickle.loads(pickle.dumps(sys)).units == {"x": "m", "u": "m/s"}
    with pytest.raises(TypeError):
        sys.units["x"] = "km"  # type: ignore[index]
    with pytest.raises(fc.ModelError, match=r"units of 'lin': the key 'y' is not a state.*"
                                            r"declared: \['u', 'x'\]\. Fix"):
        fc.System.create("lin", ["x"], ["u"], [u], units={"y": "m"})
    with pytest.raises(fc.ModelError, match=r"units of 'lin' must be a mapping.*got str"):
        fc.System.create("lin", ["x"], ["u"], [u], units="m")  # type: ignore[arg-type]


def test_units_survive_extension_and_coordinates():
    sys = fc.System.create("uni", ["x", "y", "theta"], ["v", "omega"],
                           list(fc.unicycle().f), units={"x": "m", "v": "m/s",
                                                         "omega": "rad/s"})
    big = fc.extend(sys, "v")
    assert dict(big.units) == {"x": "m", "v": "m/s", "omega": "rad/s"}  # v is a state now
    polar = fc.polar_coordinates(sys)
    assert dict(polar.units) == {"v": "m/s", "omega": "rad/s"}   # the old states are gone
