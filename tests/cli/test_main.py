"""The ``flatctl`` command line itself: the console script, ``--version``, ``flatness``
and ``gains``, one gain vocabulary, and a defect of flatctl's as one line with exit 1.
"""

import json
import math
import subprocess
import sys

import pytest

import flatctl
from flatctl.cli import main

from _support import EXAMPLES, break_command, run_cli


def test_console_script_runs():
    """The installed entry point (not only main()) works and exits 0: ``verify pose --json``
    in a fresh interpreter, its document checked key by key."""
    proc = subprocess.run([sys.executable, "-m", "flatctl.cli", "verify", "pose", "--json"],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    data = json.loads(proc.stdout)
    assert data["vdot"] == "-alpha**2*k2 - k1*rho**2*cos(alpha)**2"
    assert data["verdict"] == "negative semidefinite"
    assert data["V_positive_definite"] is True
    assert data["counterexample"] is None
    assert data["lasalle"]["asymptotically_stable"] is True
    assert data["polar_dynamics"] == {"rho": "-v*cos(alpha)",
                                      "alpha": "-omega + v*sin(alpha)/rho",
                                      "delta": "v*sin(alpha)/rho"}
    assert data["states"] == ["rho", "alpha", "delta"]


def test_flatness_extended_unicycle_json(capsys):
    status, out, err = run_cli(capsys, "flatness", "extended-unicycle", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["orders"] == [2, 2] and data["drift"] == ["0", "0"]
    assert data["J"] == [["cos(theta)", "-v*sin(theta)"], ["sin(theta)", "v*cos(theta)"]]
    assert data["det"] == "v" and data["singular_set"] == "Eq(v, 0)"
    assert data["parametrization"]["theta"] == "atan2(yd, xd)"


def test_flatness_not_flat_exit_2(capsys):
    status, _, err = run_cli(capsys, "flatness", "unicycle", "--as-written")
    assert status == 2 and "omega" in err and "extend" in err and "Traceback" not in err
    status, out, _ = run_cli(capsys, "flatness", "unicycle", "--json")
    data = json.loads(out)
    assert status == 0 and data["reformulation"]["extended"] == ["v"]
    assert data["written_inputs"]["v"] == "sqrt(xd**2 + yd**2)" and data["det"] == "v"


def test_flatness_model_file_outputs(capsys):
    status, out, err = run_cli(capsys, "flatness", str(EXAMPLES / "extended_unicycle.toml"),
                               "--json")
    assert status == 0, err
    assert json.loads(out)["det"] == "v"
    status, out, err = run_cli(capsys, "flatness", "extended-unicycle", "--outputs", "x,nope")
    assert status == 2 and "nope" in err


def test_gains_json(capsys):
    status, out, err = run_cli(capsys, "gains", "--poles", "-1,-2", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["gains"] == [[2.0, 3.0]]
    assert sorted(p[0] for p in data["closed_loop_poles"]) == pytest.approx([-2.0, -1.0])
    assert data["max_pole_error"] <= 1e-9
    status, out, _ = run_cli(capsys, "gains", "--poles", "-1+1j,-1-1j", "--json")
    assert json.loads(out)["gains"] == [[pytest.approx(2.0), pytest.approx(2.0)]]


@pytest.mark.parametrize("poles, fragment", [
    ("-1,2", "Re = 2"), ("-1+1j", "conjugate"), ("-1,abc", "abc"), ("nan,-1", "nan"),
])
def test_gains_bad_poles_exit_2(capsys, poles, fragment):
    status, _, err = run_cli(capsys, "gains", "--poles", poles)
    assert status == 2 and fragment in err and "Traceback" not in err


def test_version(capsys):
    status, out, _ = run_cli(capsys, "--version")
    assert status == 0 and out.strip() == f"flatctl {flatctl.__version__}"


def test_one_gain_vocabulary(capsys):
    status, out, _ = run_cli(capsys, "gains", "--poles", "-1,-2")
    assert status == 0 and "k0=2, k1=3 (kp=2, kd=3)" in out
    status, out, _ = run_cli(capsys, "gains", "--poles", "-1,-2;-1,-2,-3", "--json")
    assert json.loads(out)["named_gains"] == [{"kp": 2.0, "kd": 3.0},
                                              {"k0": 6.0, "k1": 11.0, "k2": 6.0}]
    # simulate track takes --poles too: -1 +/- 1j are its default gains kp = kd = 2
    status, by_poles, err = run_cli(capsys, "simulate", "track", "--poles", "-1+1j,-1-1j",
                                    "--dt", "0.01", "--json")
    assert status == 0, err
    status, by_gains, err = run_cli(capsys, "simulate", "track", "--kp", "2", "--kd", "2",
                                    "--dt", "0.01", "--json")
    a, b = json.loads(by_poles), json.loads(by_gains)
    assert a["final_state"] == pytest.approx(b["final_state"], abs=1e-12)
    assert math.isclose(a["rms_error"], b["rms_error"], abs_tol=1e-12)


def test_an_unexpected_exception_is_one_line_and_exit_4(capsys, monkeypatch):
    # a defect of flatctl's (here: a command that raises RuntimeError) is one line naming
    # it, exit 4 (never an answer's status); FLATCTL_DEBUG=1 lets the traceback through
    break_command(monkeypatch, "gains", "boom\nsecond line")
    monkeypatch.delenv("FLATCTL_DEBUG", raising=False)
    status, out, err = run_cli(capsys, "gains", "--poles", "-1,-2")
    assert status == 4 and out == ""
    assert err.count("\n") == 1 and "internal error: RuntimeError: boom --" in err
    assert "second line" not in err and "FLATCTL_DEBUG=1" in err
    monkeypatch.setenv("FLATCTL_DEBUG", "1")
    with pytest.raises(RuntimeError, match="boom"):
        main(["gains", "--poles", "-1,-2"])
