"""The command line: exit statuses, JSON keys, messages on stderr without traceback."""

import json
import subprocess
import sys

import pytest

from flatctl.cli import main

from _support import DEMO_MODEL_TEMPLATE, EXAMPLES, QUARTIC_MODEL, UNKNOWN_MODEL

#: The counterexample's V-dot is an exact value printed as a float: rounding only.
FLOAT_RTOL = 1e-12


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
    for fragment in ("drho/dt = -v*cos(alpha)", "V-dot raw", "Certificate (",
                     "negative semidefinite", "LaSalle", "PROVEN"):
        assert fragment in out


def _write(tmp_path, text, name="m.toml"):
    p = tmp_path / name
    p.write_text(text, encoding="utf-8")
    return str(p)


def test_verify_file_proven_refuted(capsys, tmp_path):
    # x' = y, y' = -k x + u, V = k x^2/2 + y^2/2: V-dot = y u, so u = -y proves, u = y refutes
    good = _write(tmp_path, DEMO_MODEL_TEMPLATE.format(law="-y"), "good.toml")
    status, out, err = run(capsys, "verify", good, "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["verdict"] == "negative semidefinite" and data["lasalle"]["asymptotically_stable"]
    bad = _write(tmp_path, DEMO_MODEL_TEMPLATE.format(law="y"), "bad.toml")
    status, out, _ = run(capsys, "verify", bad, "--json")
    data = json.loads(out)
    assert status == 1 and data["verdict"] == "indefinite"
    assert set(data["counterexample"]) >= {"state", "parameters", "vdot"}
    cex = data["counterexample"]
    assert cex["vdot"] > 0
    assert cex["vdot"] == pytest.approx(cex["state"]["y"] ** 2, rel=FLOAT_RTOL)  # V-dot = y^2


def test_verify_unknown_exit_3(capsys, tmp_path):
    status, out, _ = run(capsys, "verify", _write(tmp_path, UNKNOWN_MODEL), "--json")
    assert status == 3 and json.loads(out)["verdict"] == "unknown"
    status, out, _ = run(capsys, "verify", _write(tmp_path, QUARTIC_MODEL, "q.toml"), "--json")
    assert status == 0 and json.loads(out)["verdict"] == "negative definite"   # by SOS


@pytest.mark.parametrize("argv, fragment", [
    (["verify", "nosuchmodel"], "Unknown model 'nosuchmodel'"),
    (["verify", "missing.toml"], "missing.toml"),
    (["verify", "unicycle"], "no [lyapunov] section"),
])
def test_bad_input_exit_2(capsys, argv, fragment):
    status, _out, err = run(capsys, *argv)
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
    status, _, err = run(capsys, "flatness", "unicycle", "--as-written")
    assert status == 2 and "omega" in err and "extend" in err and "Traceback" not in err
    status, out, _ = run(capsys, "flatness", "unicycle", "--json")
    data = json.loads(out)
    assert status == 0 and data["reformulation"]["extended"] == ["v"]
    assert data["written_inputs"]["v"] == "sqrt(xd**2 + yd**2)" and data["det"] == "v"


def test_flatness_model_file_outputs(capsys):
    status, out, err = run(capsys, "flatness", str(EXAMPLES / "extended_unicycle.toml"),
                           "--json")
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
    assert {"tf", "cost", "status", "iterations", "solve_seconds", "build_seconds", "time",
            "states", "inputs"} <= set(data)
    assert data["status"] == "Solve_Succeeded"
    assert 14.0 < data["tf"] < 17.0
    assert max(abs(v) for v in data["inputs"]["v"]) <= 0.5 + 1e-9
    assert len(data["states"]["x"]) == len(data["time"]) == 21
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


def test_codegen_pose_check_and_no_overwrite(capsys, tmp_path):
    out = tmp_path / "c"
    status, text, err = run(capsys, "codegen", "pose", "--out", str(out), "--k1", "0.5",
                            "--check", "--json")
    assert status == 0, err
    data = json.loads(text)
    assert (out / "pose_controller.c").exists() and (out / "pose_controller.h").exists()
    assert "pose_controller_K1 = 0.5" in (out / "pose_controller.c").read_text()
    assert data["check"]["passed"] is True
    before = (out / "pose_controller.c").read_text()
    status, _, err = run(capsys, "codegen", "pose", "--out", str(out), "--k1", "0.9")
    assert status == 2 and "--force" in err
    assert (out / "pose_controller.c").read_text() == before   # nothing lost


@pytest.mark.parametrize("argv, fragment", [
    (["codegen", "tracker", "--out", "x"], "--kp"),
    (["codegen", "pose", "--out", "x", "--name", "int"], "int"),
    (["codegen", "tracker", "--out", "x", "--kp", "2", "--kd", "2", "--poles", "-1,-2"],
     "not both"),
])
def test_codegen_bad_input(capsys, tmp_path, argv, fragment):
    argv = [a if a != "x" else str(tmp_path / "x") for a in argv]
    status, _, err = run(capsys, *argv)
    assert status == 2 and fragment in err


def test_simulate_pose_json(capsys):
    status, out, err = run(capsys, "simulate", "pose", "--x0", "-1,-1,0", "--tf", "40",
                           "--json")
    assert status == 0, err
    data = json.loads(out)
    assert {"final_state", "final_position_error", "final_heading_error", "steps",
            "sim_seconds"} <= set(data)
    assert data["steps"] == 8000 and data["final_position_error"] < 1e-3
    assert data["final_heading_error"] < 1e-2


def test_simulate_pose_monte_carlo(capsys):
    status, out, err = run(capsys, "simulate", "pose", "--monte-carlo", "50", "--box", "10",
                           "--seed", "1", "--dt", "0.01", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["converged_fraction"] == 1.0 and data["runs"] == 50
    assert {"worst", "worst_x0", "worst_position_error"} <= set(data)


def test_simulate_track_json(capsys):
    status, out, err = run(capsys, "simulate", "track", "--noise", "0.447", "--seed", "3",
                           "--dt", "0.01", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert {"rms_error", "final_error", "steps"} <= set(data)
    assert data["rms_error"] < 0.1


@pytest.mark.parametrize("blocker", ["dangling link", "foreign kit file"])
def test_demo_refuses_before_it_runs_when_anything_is_in_the_way(capsys, tmp_path, blocker,
                                                                  monkeypatch):
    out = tmp_path / "demo"
    (out / "c").mkdir(parents=True)
    if blocker == "dangling link":   # exists() is False for it; the demo must still see it
        (out / "tracking_error.png").symlink_to(tmp_path / "elsewhere.png")
    else:                            # a CMakeLists.txt of the user's own, not flatctl's
        (out / "c" / "CMakeLists.txt").write_text("project(mine)\n")
    from flatctl.cli import _demo

    def no_work():
        raise AssertionError("the demo ran although its pre-check should have refused")

    monkeypatch.setattr(_demo, "_verify_step", no_work)
    status, _, err = run(capsys, "demo", "--out", str(out))
    assert status == 2 and "nothing was written" in err and "--force" in err
    assert sorted(p.name for p in out.rglob("*")) == sorted(
        ["c", "tracking_error.png" if blocker == "dangling link" else "CMakeLists.txt"])
    assert not (tmp_path / "elsewhere.png").exists()


def test_simulate_bad_input(capsys):
    status, _, err = run(capsys, "simulate", "pose")
    assert status == 2 and "--x0" in err
    status, _, err = run(capsys, "simulate", "pose", "--x0", "0,0,nan")
    assert status == 2 and "finite" in err


def test_demo_writes_everything_and_refuses_to_overwrite(capsys, tmp_path):
    out = tmp_path / "demo"
    status, text, err = run(capsys, "demo", "--out", str(out), "--monte-carlo", "20",
                            "--json")
    assert status == 0, err
    data = json.loads(text)
    assert data["verdict"] == "negative semidefinite" and data["asymptotically_stable"]
    assert data["det"] == "v" and data["kp"] == pytest.approx(2.0)
    assert data["monte_carlo"]["converged_fraction"] == 1.0
    assert data["tracking"]["closed_rms"] < data["tracking"]["open_rms"] / 5
    for p in ("plan.png", "parking_paths.png", "parking_lyapunov.png", "tracking_paths.png",
              "tracking_error.png", "c/pose_controller.c", "c/tracker.h"):
        assert (out / p).exists(), p
    stamp = (out / "plan.png").stat().st_mtime_ns
    status, _, err = run(capsys, "demo", "--out", str(out))
    assert status == 2 and "--force" in err
    assert (out / "plan.png").stat().st_mtime_ns == stamp
