"""Local claims and regions of attraction: Region, estimate_region, the CLI and model files.

Expected numbers are derived here, independently of the verifier: the Lyapunov equation
solved exactly with sympy, V-dot checked by numpy sampling inside the certified set.
"""

from __future__ import annotations

import contextlib
import json
import signal
import time

import numpy as np
import pytest
import sympy as sp
from _support import EXAMPLES

from flatctl.cli import main
from flatctl.errors import ModelError
from flatctl.symbolic import System, loads_model
from flatctl.verify import Region, estimate_region, verify_lyapunov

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


def test_van_der_pol_on_regions(vdp):
    sys, V = vdp
    inside = verify_lyapunov(sys, V, region=Region.sublevel(2))
    assert inside.proven and inside.asymptotically_stable is True
    too_big = verify_lyapunov(sys, V, region=Region.sublevel(3))
    assert not too_big.proven                  # V-dot > 0 somewhere in {V <= 3}:
    _, vdot = _sample_vdot(sys, V, 3.0, np.random.default_rng(1))
    assert np.max(vdot) > 0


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


def test_bad_regions_are_refused():
    with pytest.raises(ModelError, match="> 0"):
        Region.ball(0)
    with pytest.raises(ModelError, match="lo < hi"):
        Region.box({"x": (1, 1)})
    with pytest.raises(ModelError, match="Region"):
        Region.parse("V <= 2")


def test_the_budget_answers_unknown_in_time():
    x, y, th = sp.symbols("x y theta", real=True)
    k1 = sp.Symbol("k1", positive=True)
    sys = System.create("u", [x, y, th], ["v", "omega"],
                        [sp.Symbol("v") * sp.cos(th), sp.Symbol("v") * sp.sin(th),
                         sp.Symbol("omega")], ["k1"], positive=["k1"])
    law = {"v": -k1 * (x * sp.cos(th) + y * sp.sin(th)), "omega": -th}
    start = time.monotonic()
    res = verify_lyapunov(sys, (x**2 + y**2 + th**2 + x * y + k1 * th)**8, law, timeout=3)
    assert time.monotonic() - start < 30          # a hang guard, not a speed test
    assert res.status == "unknown" and res.unknown_steps


@pytest.mark.skipif(not hasattr(signal, "setitimer"), reason="no interval timer here")
def test_a_swallowed_time_signal_fires_again():
    # the timer's OutOfTime can land where Python ignores exceptions (a gc callback, a
    # __del__): simulated by code that swallows it; the budget still ends the step
    from flatctl.verify._budget import REARM_SECONDS, Budget

    def swallows_once():
        with contextlib.suppress(Exception):   # standing in for a gc callback
            time.sleep(2.0)
        time.sleep(2.0)     # without a second signal this would run its full 2 s
        return "finished"

    budget = Budget(0.1)
    start = time.monotonic()
    assert budget.run("swallowing step", swallows_once, default="cut") == "cut"
    assert time.monotonic() - start < 1.0 + REARM_SECONDS
    assert budget.exhausted == ["swallowing step"]
    time.sleep(3 * REARM_SECONDS)   # the step's exit cancelled the timer: no stray signal


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_cli_regions_and_estimates(capsys, tmp_path):
    path = str(EXAMPLES / "pendulum_local.toml")
    status, out, _ = run(capsys, "verify", path, "--json")   # the file's region: a ball
    data = json.loads(out)
    assert status == 0 and data["region"]["kind"] == "ball" and data["region"]["certified"]
    assert data["asymptotically_stable"] is True and data["vdot_identically_zero"] is False
    # on |x| <= 4 V is still positive definite (its next zero is at (2 pi, 0)): proven,
    # local asymptotic stability (the other equilibria (+-pi, 0) are isolated)
    status, out, _ = run(capsys, "verify", path, "--ball", "4", "--json")
    assert status == 0 and json.loads(out)["region"]["value"] == 4.0
    status, out, _ = run(capsys, "verify", path, "--ball", "7", "--json")
    assert status == 1 and json.loads(out)["counterexample"]["V"] == 0.0   # V(2 pi, 0) = 0
    status, out, _ = run(capsys, "verify", path, "--estimate-region", "--param", "b=1",
                         "--json")
    data = json.loads(out)
    assert status == 0 and data["region"]["kind"] == "sublevel" and data["region"]["certified"]
    assert 1.9 < data["region"]["value"] < 2
    status, _, err = run(capsys, "verify", path, "--region", "V >= 2")
    assert status == 2 and "V <= 2" in err
    status, _, err = run(capsys, "verify", path, "--estimate-region")
    assert status == 2 and "--param" in err


def test_cli_duffing_is_stable_not_asymptotically(capsys):
    status, out, _ = run(capsys, "verify", str(EXAMPLES / "duffing_undamped.toml"), "--json")
    data = json.loads(out)
    assert status == 0 and data["verdict"] == "identically zero"
    assert data["vdot_identically_zero"] is True and data["asymptotically_stable"] is False


def test_model_file_equilibrium_and_assumptions_reach_the_verifier():
    model = loads_model('''
name = "shifted"
states = ["x"]
inputs = []
parameters = ["a"]
positive = ["a"]
assumptions = ["a < 3"]
[dynamics]
x = "-a*(x - 1)"
[lyapunov]
V = "(x - 1)**2"
equilibrium = {x = 1}
''')
    res = verify_lyapunov(model.system, model.V, model.law, list(model.assumptions),
                          equilibrium=model.equilibrium)
    assert res.proven and res.asymptotically_stable is True
    assert res.equilibrium[model.system["x"]] == 1
