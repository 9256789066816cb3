"""flatctl.compile.compile_law: a law built by hand compiles (static and refused as
stateful), its parameter values are checked, and the C backend without a compiler is a
clear error.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import flatctl.compile as fcomp
from flatctl.compile import compile_law
from flatctl.errors import CallError, CodegenError, ModelError
from flatctl.laws import FeedbackLaw
from flatctl.symbolic import saturate, signed_floor, wrap_angle


def test_a_law_built_by_hand_compiles():
    x, r, k, c = sp.symbols("x r k c", real=True)
    law = FeedbackLaw("hand", (x,), (r,), (k, c),
                      ("u", "w"), (saturate(-k * wrap_angle(x - r), 1), signed_floor(x, c)))
    comp = fcomp.compile_law(law, {"k": 2.0, "c": 0.1}, reference=[0.0])
    np.testing.assert_allclose(comp(np.array([0.2])), [-0.4, 0.2])
    np.testing.assert_allclose(comp(np.array([-0.0])), [0.0, 0.1])
    np.testing.assert_allclose(comp.batch(np.array([[4.0], [-0.05]])),
                               [[1.0, 4.0], [0.1, -0.1]])
    with pytest.raises(ModelError, match="missing"):
        fcomp.compile_law(law, {"k": 2.0})
    assert not hasattr(comp, "step")                # a static law has no memory to step
    with pytest.raises(CallError, match="carries no memory"):
        fcomp.StatefulCompiledLaw(law, {"k": 2.0, "c": 0.1})


def test_backend_c_without_compiler_is_a_clear_error(monkeypatch):
    x, k = sp.symbols("x k", real=True)
    law = FeedbackLaw("no_cc_law", (x,), (), (k,), ("u",), (-k * x,))
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "")  # no cc, no gcc
    with pytest.raises(CodegenError, match="No C compiler"):
        fcomp.compile_law(law, {"k": 1.0}, backend="c")
    auto = fcomp.compile_law(law, {"k": 1.0})
    assert auto.backend == "vm" and auto(np.array([2.0]), np.zeros(0))[0] == -2.0


@pytest.mark.parametrize("value", [math.nan, math.inf, True, "1.5", 2j])
def test_compile_law_refuses_bad_parameter_values(value):
    x, k = sp.symbols("x k", real=True)
    law = FeedbackLaw("p", (x,), (), (k,), ("u",), (-k * x,))
    with pytest.raises(ModelError, match="'k'"):
        compile_law(law, {"k": value})
