"""A model file through the whole chain from the shell, once per law family: the robot is
``examples/hovercraft.toml`` (double integrators with drag, flat outputs (x, y), a
spring-damper parking law). Its reference is planned from ``[plan]`` (or read back from
``flatctl plan --json``), each tracker (flatness, TV-LQR, MPC) and the parking law are
simulated along it, and their C is generated and checked against Python.
"""

import json

import numpy as np
import pytest

from flatctl.codegen import find_compiler

from _support import EXAMPLES, run_cli

HOVER = str(EXAMPLES / "hovercraft.toml")
POLES = "-1+1j,-1-1j"


@pytest.mark.parametrize("law", ["lqr", pytest.param("mpc", marks=pytest.mark.thorough)])
def test_the_tracker_families_follow_the_plan_from_the_command_line(capsys, tmp_path, law):
    # started on the planned reference (3 m in 7.5 s), no noise: the error stays at the
    # mismatch between the planner's collocation and the 0.1 s RK4 plant, well below 2 cm.
    # The MPC's (its native C of 20 steps: 8 s of gcc) in the thorough tier: the same flow,
    # flatctl simulate FILE --law mpc, runs in the default tier in tests/cli/test_trackers.py
    # on smaller models (and tests/cli/test_compare.py simulates this file's MPC)
    status, out, err = run_cli(capsys, "simulate", HOVER, "--law", law, "--Q", "10,10,1,1",
                               "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["law"] == law and data["controller"] == f"{law}_tracker"
    assert data["steps"] == 75 and 0 < data["rms_error"] < 0.02
    assert data["final_heading_error"] is None  # the hovercraft has no heading

@pytest.mark.parametrize("law", ["lqr", pytest.param("mpc", marks=pytest.mark.thorough)])
def test_the_tracker_families_c_from_the_command_line(capsys, tmp_path, law):
    # the C of the same tracker equals its Python on random inputs (exit 0 = passed); the
    # MPC's (its C is the largest: 10 s of gcc) in the thorough tier, the MPC's CLI C is
    # checked in the default run by tests/cli/test_trackers.py on a smaller model
    if find_compiler() is None:
        pytest.skip("no C compiler: this test needs one")
    status, out, err = run_cli(capsys, "codegen", HOVER, "--law", law, "--Q", "10,10,1,1",
                               "--out", tmp_path / "c", "--check", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["check"]["passed"] is True and data["check"]["max_abs_error"] <= 1e-12
    assert (tmp_path / "c" / f"hovercraft_{law}.c").is_file()


def test_simulate_tracker_follows_the_plan_and_a_reference_file_alike(capsys, tmp_path):
    status, out, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                               "--json")
    assert status == 0, err
    planned = json.loads(out)
    assert planned["converged"] is True and planned["rms_error"] < 1e-3
    assert planned["controller"] == "flat_tracker"
    status, out, _ = run_cli(capsys, "plan", HOVER, "--json")
    ref = tmp_path / "plan.json"
    ref.write_text(out)
    assert planned["reference_tf"] == json.loads(out)["tf"]
    status, out, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--kp", "2",
                               "--kd", "2", "--reference", ref, "--json")
    assert status == 0, err
    read = json.loads(out)
    # -1 +/- 1j are kp = kd = 2, and the same deterministic plan: the same run
    np.testing.assert_allclose(read["final_state"], planned["final_state"], rtol=0,
                               atol=1e-12)
    status, out, err = run_cli(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                               "--reference", ref, "--param", "m=2.5", "--json")
    assert status == 0 and "planned with m = 2; this run uses m = 2.5" in err
    assert json.loads(out)["converged"] is True   # 25 % heavier, still within 1 mm


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler (cc/gcc) found")
def test_codegen_of_both_laws_checks_against_python(capsys, tmp_path):
    out = tmp_path / "c"
    status, text, err = run_cli(capsys, "codegen", HOVER, "--law", "tracker", "--poles", POLES,
                                "--limit", "Fx=2", "--out", out, "--check", "--json")
    assert status == 0, err
    data = json.loads(text)
    assert data["check"]["passed"] is True
    assert (out / "hovercraft_tracker.c").exists() and (out / "hovercraft_tracker.h").exists()
    status, text, err = run_cli(capsys, "codegen", HOVER, "--law", "lyapunov", "--param", "k=2",
                                "--out", out, "--check", "--json")
    assert status == 0, err
    assert json.loads(text)["check"]["passed"] is True
    assert "static const double hovercraft_lyapunov_K = 2.0;" in \
        (out / "hovercraft_lyapunov.c").read_text()          # --param k=2 is baked in
    status, _, err = run_cli(capsys, "codegen", HOVER, "--law", "lyapunov", "--out", out)
    assert status == 2 and "--force" in err and "force=True" not in err
