"""flatctl.symbolic's built-in systems, looked up by name."""

import pytest

import flatctl as fc
from flatctl import ModelError


def test_builtin_lookup():
    assert fc.builtin("extended_unicycle").name == "extended-unicycle"
    with pytest.raises(ModelError, match="No built-in model 'car'"):
        fc.builtin("car")
