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
