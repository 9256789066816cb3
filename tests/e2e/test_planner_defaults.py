"""The planner works with its defaults on problems it was not tuned on: free-final-time
rest-to-rest plans from the command line with no option, each re-integrated here by SciPy
from the planned inputs (held on each interval, as the planner's RK4 transcription holds
them) and held to the physics' own bounds."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from _support import run_cli

TRIPLE = """
name = "triple-integrator"
states = ["p", "v", "a"]
inputs = ["j"]
[dynamics]
p = "v"
v = "a"
a = "j"
[plan]
x0 = [0, 0, 0]
xf = [1, 0, 0]
bounds = {j = [-5, 5]}
"""

#: A torque-limited swing-up: |u| <= 0.5 is half of what holds the pendulum level, so it
#: must pump energy over several swings.
SWING = """
name = "pendulum-swing-up"
states = ["theta", "omega"]
inputs = ["u"]
[dynamics]
theta = "omega"
omega = "u - sin(theta) - omega/10"
[plan]
x0 = [0, 0]
xf = [3.141592653589793, 0]
bounds = {u = [-0.5, 0.5]}
"""


def _replay(doc, rhs, x0):
    """x(tf) from SciPy with the plan's inputs held on each interval."""
    t = np.array(doc["time"])
    (u,) = (np.array(v) for v in doc["inputs"].values())
    x = np.array(x0, dtype=float)
    for k in range(len(t) - 1):
        x = solve_ivp(lambda _, s, uk=u[k]: rhs(s, uk), (t[k], t[k + 1]), x,
                      method="DOP853", rtol=1e-11, atol=1e-12).y[:, -1]
    return x, u


def _plan(tmp_path, capsys, text):
    path = tmp_path / "model.toml"
    path.write_text(text)
    status, out, err = run_cli(capsys, "plan", path, "--json")
    assert status == 0, err
    doc = json.loads(out)
    assert doc["status"] == "Solve_Succeeded" and doc["problem"]["free_tf"] is True
    return doc


def test_a_rest_to_rest_triple_integrator_plans_with_no_option(tmp_path, capsys):
    doc = _plan(tmp_path, capsys, TRIPLE)
    x, u = _replay(doc, lambda s, j: [s[1], s[2], j], [0, 0, 0])
    assert np.max(np.abs(u)) <= 5 + 1e-9
    assert np.linalg.norm(x - [1, 0, 0]) < 1e-3
    # no plan beats the bang-bang minimum time of a jerk-limited rest-to-rest move,
    # T = (32 d / J_max)^(1/3) = 1.857 s for d = 1, J_max = 5 (e.g. Biagiotti & Melchiorri,
    # Trajectory Planning for Automatic Machines and Robots, sec. 3.4): the plan is one
    # and its time is a real one
    assert doc["tf"] >= (32 * 1 / 5) ** (1 / 3)


def test_a_torque_limited_swing_up_plans_with_no_option(tmp_path, capsys):
    doc = _plan(tmp_path, capsys, SWING)
    x, u = _replay(doc, lambda s, v: [s[1], v - np.sin(s[0]) - s[1] / 10], [0, 0])
    assert np.max(np.abs(u)) <= 0.5 + 1e-9
    assert np.linalg.norm(x - [np.pi, 0]) < 1e-2
    # it pumps: the swing passes theta = 0 going both ways before it goes up
    theta = np.array(doc["states"]["theta"])
    assert theta.min() < -0.3 and doc["tf"] > 2 * np.pi


@pytest.mark.parametrize("extra, fix", [(("--tf-guess", "0"), "--tf-guess")])
def test_a_bad_tf_guess_is_refused_with_the_flag(tmp_path, capsys, extra, fix):
    path = tmp_path / "model.toml"
    path.write_text(TRIPLE)
    status, _, err = run_cli(capsys, "plan", path, *extra)
    assert status == 2 and fix in err
