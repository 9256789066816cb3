"""Regions of attraction (flatctl.verify.estimate_region): the largest certified
sublevel set {V <= c}.

Expected numbers are derived here, independently of the verifier: the Lyapunov equation
solved exactly with sympy, V-dot checked by numpy sampling inside the certified set.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from flatctl.errors import ModelError
from flatctl.symbolic import System
from flatctl.verify import estimate_region

x1, x2 = sp.symbols("x1 x2", real=True)
#: Drake's published SOS estimate for the reverse-time Van der Pol oscillator with V from
#: the Lyapunov equation (Q = I); the issue asks for a certified c within 10 % of it.
DRAKE_VDP_C = 2.29
#: Samples of the certified sublevel set checked with numpy (rejection sampling).
SAMPLES = 20_000


def _lyapunov_P(A: sp.Matrix) -> sp.Matrix:
    """P with A^T P + P A = -I, solved exactly."""
    n = A.shape[0]
    P = sp.Matrix(n, n, lambda i, j: sp.Symbol(f"p{min(i, j)}{max(i, j)}"))
    sol = sp.solve(list(A.T * P + P * A + sp.eye(n)), list(P.free_symbols), dict=True)[0]
    return P.subs(sol)


@pytest.fixture(scope="module")
def vdp():
    sys = System.create("vdp-reverse", [x1, x2], [], [-x2, x1 + (x1**2 - 1) * x2])
    P = _lyapunov_P(sys.f.jacobian([x1, x2]).subs({x1: 0, x2: 0}))
    assert sp.Matrix([[sp.Rational(3, 2), -sp.Rational(1, 2)],
                           [-sp.Rational(1, 2), 1]]) == P
    z = sp.Matrix([x1, x2])
    return sys, (z.T * P * z)[0]


def _sample_vdot(sys, V, c, rng, box=4.0):
    pts = rng.uniform(-box, box, (SAMPLES * 10, 2))
    f = sp.lambdify((x1, x2), V, "numpy")
    vdot = sp.lambdify((x1, x2), sys.time_derivative(V), "numpy")
    inside = pts[f(pts[:, 0], pts[:, 1]) <= c][:SAMPLES]
    return inside, vdot(inside[:, 0], inside[:, 1])


def test_van_der_pol_region_is_certified_within_ten_percent_of_drake(vdp):
    sys, V = vdp
    est = estimate_region(sys, V)
    assert est.checked and est.method.startswith("sum of squares")
    assert float(est.c) >= 0.9 * DRAKE_VDP_C
    inside, vdot = _sample_vdot(sys, V, float(est.c), np.random.default_rng(0))
    away = np.hypot(inside[:, 0], inside[:, 1]) > 1e-9
    assert len(inside) == SAMPLES and np.all(vdot[away] < 0)
    data = est.to_json()["region"]
    assert data["kind"] == "sublevel" and data["certified"] and data["value"] == float(est.c)


def test_a_region_parameter_needs_a_value():
    b = sp.Symbol("b", positive=True)
    pend = System.create("pendulum", [x1, x2], [], [x2, -sp.sin(x1) - b * x2], ["b"],
                         positive=["b"])
    with pytest.raises(ModelError, match="params="):
        estimate_region(pend, 1 - sp.cos(x1) + x2**2 / 2)


def test_cubic_region_has_the_exact_bound():
    """x' = -x + x^3, V = x^2: V-dot = -2x^2 + 2x^4 < 0 iff 0 < |x| < 1, i.e. V < 1."""
    x = sp.Symbol("x", real=True)
    est = estimate_region(System.create("cubic", ["x"], [], [-x + x**3]), x**2)
    assert est.checked and 0.99 < float(est.c) < 1
