"""The symbolic sections of a model file: sat, min and max in ``[dynamics]``, built as the
exact sympy objects, and their refusals naming the token.
"""

from __future__ import annotations

import json

import pytest
import sympy as sp

from flatctl.errors import ModelError
from flatctl.symbolic import ModelFile, loads_model, saturate

BASE = """\
name = "demo"
states = ["x", "y"]
inputs = ["u"]
parameters = ["k", "rho", "a", "b", "L", "c"]
positive = ["k", "L"]
nonnegative = ["c"]
#TOP
[dynamics]
x = "y"
y = "-k*x + u"

[lyapunov]
V = "k*x**2/2 + y**2/2"
#LYAPUNOV
[lyapunov.law]
u = "-y"
"""


def model(top: str = "", lyapunov: str = "", dynamics: str | None = None) -> ModelFile:
    text = BASE.replace("#TOP", top).replace("#LYAPUNOV", lyapunov)
    if dynamics is not None:
        text = text.replace('y = "-k*x + u"', f"y = {json.dumps(dynamics)}")
    return loads_model(text, source="demo.toml")


def test_sat_min_max_in_model_files():
    m = model(dynamics="-k*x + sat(u, L) + min(x, y, 0) - max(x, c)")
    x, y, u, k, L, c = (m.system[n] for n in ("x", "y", "u", "k", "L", "c"))
    assert m.system.f[1] == -k * x + saturate(u, L) + sp.Min(x, y, 0) - sp.Max(x, c)
    assert model(dynamics="-k*x + sat(u)").system.f[1] == -k * x + saturate(u, 1)


BAD_FUNCTIONS = [
    ("-k*x + sat(u, -1)", "'-1' at column 15", "must be positive"),
    ("-k*x + sat(u, 0)", "'0' at column 15", "must be positive"),
    ("-k*x + sat(u, x)", "'x' at column 15", "not a parameter"),
    ("-k*x + sat(u, y + 1)", "'y + 1' at column 15", "not a parameter"),
    ("-k*x + sat(u, rho)", "'rho' at column 15", "sign is not known"),
    ("-k*x + sat(u, c)", "'c' at column 15", "sign is not known"),  # only nonnegative
    ("-k*x + sat(u, L - 1)", "'L - 1' at column 15", "sign is not known"),
    ("-k*x + sat(u, 1, 2)", "'sat' at column 8", "1 or 2 arguments"),
    ("-k*x + min(u)", "'min' at column 8", "at least 2 arguments, got 1"),
    ("-k*x + max()", "'max' at column 8", "got 0"),
]


@pytest.mark.parametrize("dynamics, token, problem", BAD_FUNCTIONS,
                         ids=[d for d, _, _ in BAD_FUNCTIONS])
def test_bad_sat_min_max_in_model_files(dynamics, token, problem):
    with pytest.raises(ModelError) as info:
        model(dynamics=dynamics)
    msg = str(info.value)
    assert msg.startswith("demo.toml: [dynamics].y: ") and token in msg and problem in msg, msg
