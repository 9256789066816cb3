"""Local claims: flatctl.verify.Region and the claims made on one.

Expected numbers are derived here, independently of the verifier.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from flatctl.errors import ModelError
from flatctl.symbolic import System
from flatctl.verify import Region, estimate_region, verify_lyapunov

x1, x2 = sp.symbols("x1 x2", real=True)


def test_damped_pendulum_is_locally_asymptotically_stable():
    b = sp.Symbol("b", positive=True)
    pend = System.create("pendulum", [x1, x2], [], [x2, -sp.sin(x1) - b * x2], ["b"],
                         positive=["b"])
    V = 1 - sp.cos(x1) + x2**2 / 2
    glob = verify_lyapunov(pend, V)
    assert glob.status == "refuted" and glob.counterexample.quantity == "V"
    assert abs(abs(glob.counterexample.state["x1"]) - 2 * np.pi) < 1e-12  # V(2 pi, 0) = 0
    local = verify_lyapunov(pend, V, region=Region.ball(1))
    assert local.proven and local.asymptotically_stable is True
    assert local.claim("LaSalle: invariant set is the equilibrium").accepted
    est = estimate_region(pend, V, params={"b": 1})
    # {V <= c} stays inside |x1| < pi for c < 2: the exact bound is 2 (V(pi, 0) = 2)
    assert est.checked and est.method == "LaSalle on a box" and 1.9 < float(est.c) < 2


def test_bad_regions_are_refused():
    with pytest.raises(ModelError, match="> 0"):
        Region.ball(0)
    with pytest.raises(ModelError, match="lo < hi"):
        Region.box({"x": (1, 1)})
    with pytest.raises(ModelError, match="Region"):
        Region.parse("V <= 2")
