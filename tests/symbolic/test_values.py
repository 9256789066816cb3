"""flatctl.symbolic.as_sympy (``sympify`` without its ``eval``): numbers stay exact, and
text given where an expression is meant is refused by every public API, never evaluated
(``sympy.sympify`` would run it as Python): a canary that would create a file is passed
to each.
"""

from __future__ import annotations

from fractions import Fraction

import casadi as ca
import numpy as np
import pytest
import sympy as sp

from flatctl.compile import casadi_function, to_casadi
from flatctl.errors import ModelError
from flatctl.symbolic import as_sympy
from flatctl.verify import (
    Domain,
    box_encloses_component,
    certify_negative,
    estimate_region,
    find_fact,
    find_sos,
    interval_eval,
    max_sublevel,
    max_sublevel_interval,
    sign_at,
    solve_zero_set,
    sublevel_certificate,
)

x, y = sp.symbols("x y", real=True)


def _canary(marker) -> str:
    return f"__import__('pathlib').Path({str(marker)!r}).touch() or x"


CALLS = {
    "find_sos target": lambda t: find_sos(t, [x]),
    "find_sos constraint": lambda t: find_sos(x**2, [x], [t]),
    "find_sos center": lambda t: find_sos(x**2, [x], center=[t]),
    "interval_eval": lambda t: interval_eval(t, {x: (0, 1)}),
    "sign_at expression": lambda t: sign_at(t, {x: 1}),
    "sign_at point": lambda t: sign_at(x, {x: t}),
    "certify_negative": lambda t: certify_negative(t, [x], {x: (-1, 1)}, {x: 0}),
    "box_encloses_component": lambda t: box_encloses_component(t, 1, {x: 0}, {x: (-1, 1)}),
    "max_sublevel_interval": lambda t: max_sublevel_interval(t, x**2, [x], {x: 0}),
    "sublevel_certificate": lambda t: sublevel_certificate(t, x**2, [x], [0], 1),
    "max_sublevel": lambda t: max_sublevel(t, x**2, [x], [0]),
    "find_fact": lambda t: find_fact(t, Domain({})),
    "solve_zero_set": lambda t: solve_zero_set([t], [x], Domain({})),
    "to_casadi": lambda t: to_casadi(t, {x: ca.SX.sym("x")}),
    "casadi_function": lambda t: casadi_function("f", [("x", [x])], [("u", [t])]),
    "estimate_region params": lambda t: estimate_region(
        _with_parameter(), sp.Symbol("x", real=True) ** 2, params={"a": t}),
    "as_sympy in a tuple": lambda t: as_sympy((1, t)),
    "as_sympy in a list": lambda t: as_sympy([t]),
}


def _with_parameter():
    from flatctl.symbolic import System
    xs, a = sp.symbols("x a", real=True)
    return System.create("decay", ["x"], [], {"x": -a * xs}, ["a"], positive=["a"])


@pytest.mark.parametrize("api", sorted(CALLS))
def test_text_is_refused_never_evaluated(api, tmp_path):
    marker = tmp_path / "evaluated"
    with pytest.raises(ModelError, match="never parse"):
        CALLS[api](_canary(marker))
    assert not marker.exists()


def test_the_canary_would_be_noticed():
    """The test of the test: sympify does run the canary."""
    import tempfile
    from pathlib import Path
    with tempfile.TemporaryDirectory() as tmp:
        marker = Path(tmp) / "evaluated"
        sp.sympify((_canary(marker),), strict=True)
        assert marker.exists()


def test_as_sympy_keeps_numbers_exact_and_refuses_what_is_not_a_value():
    assert as_sympy(Fraction(1, 3)) == sp.Rational(1, 3) and as_sympy(np.int64(4)) == 4
    assert as_sympy(np.float64(0.5)) == sp.Float(0.5) and as_sympy(x) is x
    assert as_sympy(sp.Matrix([1, x])) == sp.ImmutableMatrix([1, x])
    for bad in (True, None, object(), {x: 1}, b"x"):
        with pytest.raises(ModelError):
            as_sympy(bad)
