"""``--law lqr`` and ``--law mpc`` for model files: state bounds as the MPC's constraints,
its fallbacks reported in the CLI's own words, C for the MPC's sample time and fixed
iteration count, and a zero horizon refused.
"""

from __future__ import annotations

import json

import pytest

from flatctl.cli import main

from _support import CART_DAMPER_MODEL, run_cli

#: A double integrator whose plan bounds a state (the speeds) as well as the inputs.
DI2 = """
name = "di2"
states = ["x", "y", "vx", "vy"]
inputs = ["ax", "ay"]

[dynamics]
x = "vx"
y = "vy"
vx = "ax"
vy = "ay"

[plan]
x0 = [0, 0, 0, 0]
xf = [5, 3, 0, 0]
bounds = {ax = [-1, 1], ay = [-1, 1], vx = [-1, 1], vy = [-1, 1]}
N = 60
"""


#: A swing-up through a torque bound (|tau| <= 2.5) that binds for long stretches.
TPEND = """
name = "tpend"
states = ["th", "om"]
inputs = ["tau"]
positive = ["g", "l", "m", "c"]

[parameters]
g = 9.81
l = 1.0
m = 1.0
c = 0.1

[dynamics]
th = "om"
om = "-g/l*sin(th) - c*om/(m*l**2) + tau/(m*l**2)"

[plan]
x0 = [0, 0]
xf = [3.14159, 0]
bounds = {tau = [-2.5, 2.5]}
tf = 10
N = 100
"""


def test_the_cli_mpc_takes_state_bounds_and_reports_its_fallbacks(tmp_path, capsys):
    model = tmp_path / "di2.toml"
    model.write_text(DI2)
    # horizon 5: what is checked here (the state bounds become constraints, a run with no
    # fallback exits 0) does not depend on the horizon; the C of 10 steps took 10 s of gcc
    assert main(["simulate", str(model), "--law", "mpc", "--horizon", "5", "--noise",
                 "0.2", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "constraints {'ax': (-1.0, 1.0), 'ay': (-1.0, 1.0), 'vx': (-1.0, 1.0), " \
           "'vy': (-1.0, 1.0)} (inputs and states" in out
    # a swing-up whose torque bound binds, with noise larger than the bound and three
    # interior-point iterations in all per QP: QPs fail, and the CLI says so in its own
    # words, and in --json
    pend = tmp_path / "tpend.toml"
    pend.write_text(TPEND)
    assert main(["simulate", str(pend), "--law", "mpc", "--noise", "3", "--seed", "3",
                 "--iterations", "3", "--max-iterations", "3", "--json"]) == 1
    done = capsys.readouterr()
    doc = json.loads(done.out)   # exit 1: the controller failed on some steps
    assert doc["law"] == "mpc" and doc["controller"] == "mpc_tracker"
    assert doc["qp_fails"] > 0 and doc["clips"] == 0
    assert doc["fallbacks"] == doc["qp_fails"] and doc["first_fallback_time"] > 0
    line = next(t for t in done.err.splitlines() if "fell back on" in t)
    assert line.startswith("flatctl simulate: warning: ") and line.endswith(
        "Fix: more --iterations, a longer --horizon, a start nearer the reference, less "
        "--noise or looser bounds (exit 1: the controller failed on some steps).")
    assert f"fell back on {doc['fallbacks']} of 100 steps" in line


def test_flatctl_codegen_builds_the_mpc_for_its_dt(tmp_path, capsys):
    model = tmp_path / "di2.toml"
    model.write_text(DI2)
    assert main(["codegen", str(model), "--law", "mpc", "--horizon", "5", "--dt", "0.05",
                 "--out", str(tmp_path / "c"), "--json"]) == 0
    header = (tmp_path / "c" / "di2_mpc.h").read_text()
    assert "RK4 steps of dt = 0.05 s" in header
    capsys.readouterr()
    assert main(["codegen", str(model), "--law", "lqr", "--dt", "0", "--out",
                 str(tmp_path / "c0")]) == 2
    assert "--dt must be a finite number > 0" in capsys.readouterr().err
    # a fixed cost for the robot: every step runs all --iterations (no early exit)
    assert main(["codegen", str(model), "--law", "mpc", "--horizon", "5", "--iterations",
                 "8", "--fixed-iterations", "--out", str(tmp_path / "fixed")]) == 0
    assert "8 iterations (fixed)" in (tmp_path / "fixed" / "di2_mpc.h").read_text()
    assert "break;" not in (tmp_path / "fixed" / "di2_mpc.c").read_text()
    assert "break;" in (tmp_path / "c" / "di2_mpc.c").read_text()
    capsys.readouterr()
    assert main(["codegen", str(model), "--law", "lqr", "--iterations", "8", "--out",
                 str(tmp_path / "c1")]) == 2
    assert "--iterations does not apply" in capsys.readouterr().err


CART = CART_DAMPER_MODEL


@pytest.mark.parametrize("command", ["simulate", "sweep"])
def test_a_zero_horizon_is_refused_not_read_as_the_default(capsys, tmp_path, command):
    model = tmp_path / "cart.toml"
    model.write_text(CART)
    extra = ["--starts", "2", "--tf", "1"] if command == "sweep" else []
    status, _, err = run_cli(capsys, command, model, "--law", "mpc", "--horizon", "0", *extra)
    assert status == 2 and "--horizon must be >= 1" in err
