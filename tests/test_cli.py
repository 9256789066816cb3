"""The command line: exit statuses, JSON keys, messages on stderr without traceback."""

import json
import subprocess
import sys

import pytest

from flatctl.cli import main


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_verify_pose_json(capsys):
    status, out, err = run(capsys, "verify", "pose", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["vdot"] == "-alpha**2*k2 - k1*rho**2*cos(alpha)**2"
    assert data["verdict"] == "negative semidefinite"
    assert data["V_positive_definite"] is True
    assert data["counterexample"] is None
    assert data["lasalle"]["asymptotically_stable"] is True
    assert data["polar_dynamics"] == {"rho": "-v*cos(alpha)",
                                      "alpha": "-omega + v*sin(alpha)/rho",
                                      "delta": "v*sin(alpha)/rho"}
    assert data["states"] == ["rho", "alpha", "delta"]


def test_verify_pose_text(capsys):
    status, out, _ = run(capsys, "verify", "pose")
    assert status == 0
    for fragment in ("drho/dt = -v*cos(alpha)", "V-dot raw", "Certificate:",
                     "negative semidefinite", "LaSalle", "PROVEN"):
        assert fragment in out


def _write(tmp_path, text, name="m.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return str(p)


MODEL = """
name = "toy"
states = ["x", "y"]
inputs = ["u"]
parameters = ["k"]
positive = ["k"]
[dynamics]
x = "y"
y = "u"
[lyapunov]
V = "(k*x**2 + y**2)/2"
[lyapunov.law]
u = "{law}"
"""


def test_verify_file_proven_refuted(capsys, tmp_path):
    good = _write(tmp_path, MODEL.format(law="-k*x - y"), "good.toml")
    status, out, err = run(capsys, "verify", good, "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["verdict"] == "negative semidefinite" and data["lasalle"]["asymptotically_stable"]
    bad = _write(tmp_path, MODEL.format(law="-k*x + y"), "bad.toml")
    status, out, _ = run(capsys, "verify", bad, "--json")
    data = json.loads(out)
    assert status == 1 and data["verdict"] == "indefinite"
    assert data["counterexample"]["vdot"] > 0
    assert set(data["counterexample"]) >= {"state", "parameters", "vdot"}


def test_verify_unknown_exit_3(capsys, tmp_path):
    text = """
name = "quartic"
states = ["x", "y"]
inputs = []
[dynamics]
x = "-x**3 + x*y"
y = "x**2 - 2*y"
[lyapunov]
V = "(x**2 + y**2)/2"
[lyapunov.law]
"""
    status, out, _ = run(capsys, "verify", _write(tmp_path, text), "--json")
    assert status == 3 and json.loads(out)["verdict"] == "unknown"


@pytest.mark.parametrize("argv, fragment", [
    (["verify", "nosuchmodel"], "Unknown model 'nosuchmodel'"),
    (["verify", "missing.toml"], "missing.toml"),
    (["verify", "unicycle"], "no [lyapunov] section"),
])
def test_bad_input_exit_2(capsys, argv, fragment):
    status, out, err = run(capsys, *argv)
    assert status == 2 and fragment in err and "Traceback" not in err


def test_console_script_runs():
    """The installed entry point (not only main()) works and exits 0."""
    proc = subprocess.run([sys.executable, "-m", "flatctl.cli", "verify", "pose", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["verdict"] == "negative semidefinite"


def test_flatness_extended_unicycle_json(capsys):
    status, out, err = run(capsys, "flatness", "extended-unicycle", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["orders"] == [2, 2] and data["drift"] == ["0", "0"]
    assert data["J"] == [["cos(theta)", "-v*sin(theta)"], ["sin(theta)", "v*cos(theta)"]]
    assert data["det"] == "v" and data["singular_set"] == "Eq(v, 0)"
    assert data["parametrization"]["theta"] == "atan2(yd, xd)"


def test_flatness_not_flat_exit_2(capsys):
    status, _, err = run(capsys, "flatness", "unicycle")
    assert status == 2 and "omega" in err and "extend" in err and "Traceback" not in err


def test_flatness_model_file_outputs(capsys):
    status, out, err = run(capsys, "flatness", "examples/extended_unicycle.toml", "--json")
    assert status == 0, err
    assert json.loads(out)["det"] == "v"
    status, out, err = run(capsys, "flatness", "extended-unicycle", "--outputs", "x,nope")
    assert status == 2 and "nope" in err


def test_gains_json(capsys):
    status, out, err = run(capsys, "gains", "--poles", "-1,-2", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["gains"] == [[2.0, 3.0]]
    assert sorted(p[0] for p in data["closed_loop_poles"]) == pytest.approx([-2.0, -1.0])
    assert data["max_pole_error"] <= 1e-9
    status, out, _ = run(capsys, "gains", "--poles", "-1+1j,-1-1j", "--json")
    assert json.loads(out)["gains"] == [[pytest.approx(2.0), pytest.approx(2.0)]]


@pytest.mark.parametrize("poles, fragment", [
    ("-1,2", "Re = 2"), ("-1+1j", "conjugate"), ("-1,abc", "abc"), ("nan,-1", "nan"),
])
def test_gains_bad_poles_exit_2(capsys, poles, fragment):
    status, _, err = run(capsys, "gains", "--poles", poles)
    assert status == 2 and fragment in err and "Traceback" not in err


PLAN = ["plan", "unicycle", "--x0", "0,0,-1.5708", "--xf", "5,5,-1.5708",
        "--bound", "v=-0.5:0.5", "--bound", "omega=-1:1", "--N", "20"]


def test_plan_json_keys(capsys, tmp_path):
    figure = tmp_path / "plan.png"
    status, out, err = run(capsys, *PLAN, "--json", "--plot", str(figure))
    assert status == 0, err
    data = json.loads(out)
    assert {"tf", "cost", "status", "iterations", "solve_seconds", "build_seconds", "times",
            "states", "inputs"} <= set(data)
    assert data["status"] == "Solve_Succeeded"
    assert 14.0 < data["tf"] < 17.0
    assert max(abs(v) for v in data["inputs"]["v"]) <= 0.5 + 1e-9
    assert len(data["states"]["x"]) == len(data["times"]) == 21
    assert figure.stat().st_size > 10_000
    status, _, err = run(capsys, *PLAN, "--plot", str(figure))  # no silent overwrite
    assert status == 2 and "--force" in err


def test_plan_infeasible_exit_1(capsys):
    status, _, err = run(capsys, *PLAN, "--tf", "5")
    assert status == 1 and "Infeasible" in err and "Traceback" not in err


@pytest.mark.parametrize("extra, fragment", [
    (["--bound", "v=1:0"], "v"), (["--bound", "q=-1:1"], "q"), (["--obstacle", "1,2"], "3"),
])
def test_plan_bad_input_exit_2(capsys, extra, fragment):
    status, _, err = run(capsys, *PLAN, *extra)
    assert status == 2 and fragment in err
