"""Parameter values on the command line: ``--param NAME=VALUE`` over a file's
``[parameters]``, files without values, parameters fixed exactly for verify and flatness.
"""

import json

import numpy as np
import sympy as sp

from _support import EXAMPLES, rk4_step, run_cli

HOVER = str(EXAMPLES / "hovercraft.toml")
M, C, K, D = 2.0, 0.5, 1.0, 1.5      # the file's [parameters]
#: flatctl's rollout and the numpy RK4 below run the same arithmetic in another order:
#: 5000 steps of rounding at ~1e-16 each.
RK4_ATOL = 1e-10


def hover_closed_loop(x, m=M, c=C, k=K, d=D):
    """The parking law and the plant in closed form (the file's equations, typed again)."""
    u = np.array([-k * x[0] - d * x[2], -k * x[1] - d * x[3]])
    return u, lambda s: np.array([s[2], s[3], (u[0] - c * s[2]) / m, (u[1] - c * s[3]) / m])


def test_param_overrides_the_file_value(capsys):
    status, out, err = run_cli(capsys, "simulate", HOVER, "--law", "lyapunov", "--x0",
                               "x=2,y=1", "--dt", "0.01", "--tf", "5", "--param", "m=4",
                               "--param", "d=0.5", "--json")
    assert status == 0, err
    x = np.array([2.0, 1.0, 0.0, 0.0])
    for _ in range(500):
        _, f = hover_closed_loop(x, m=4.0, d=0.5)
        x = rk4_step(f, x, 0.01)
    np.testing.assert_allclose(json.loads(out)["final_state"], x, rtol=0, atol=RK4_ATOL)


def test_a_file_without_values_asks_for_them(capsys):
    msd = EXAMPLES / "mass_spring_damper.toml"      # parameters = ["k", "c"], no values
    status, _, err = run_cli(capsys, "simulate", msd, "--x0", "1,0")
    assert status == 2
    assert "needs values of the parameters ['k', 'c']" in err and "--param k=VALUE" in err
    status, out, err = run_cli(capsys, "simulate", msd, "--x0", "1,0", "--param", "k=1",
                               "--param", "c=1", "--tf", "30", "--json")
    assert status == 0, err
    assert json.loads(out)["converged"] is True       # LaSalle's case: it does converge


def test_verify_and_flatness_fix_parameters_exactly(capsys):
    status, out, err = run_cli(capsys, "verify", HOVER, "--param", "m=3", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["fixed_parameters"] == {"m": "3"} and data["asymptotically_stable"]
    x, y, vx, vy, k, m = sp.symbols("x y vx vy k m")
    assert sp.expand(sp.sympify(data["V"]) - (k * (x**2 + y**2) + 3 * (vx**2 + vy**2)) / 2) == 0
    status, out, err = run_cli(capsys, "verify", HOVER, "--json")   # symbolic: every m > 0
    assert sp.expand(sp.sympify(json.loads(out)["V"]) - (k * (x**2 + y**2)
                                                        + m * (vx**2 + vy**2)) / 2) == 0
    status, out, err = run_cli(capsys, "flatness", HOVER, "--param", "m=3", "--json")
    assert status == 0, err
    assert json.loads(out)["det"] == "1/9"
