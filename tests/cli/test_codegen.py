"""``flatctl codegen``: the controller named on the command line (build_controller,
codegen_report), its check, float code with limits off, a check that fails, refusals and
no silent overwrite.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from flatctl.cli import build_controller, codegen_report
from flatctl.codegen import find_compiler
from flatctl.errors import ModelError

from _support import pose_command, run_cli

#: A compiled law against its numpy closed form (tests/_support.py): libm functions,
#: different operation order; observed <= 3e-15 relative, 1e-12 leaves a margin (as in
#: test_compiled).
AGREE = {"rtol": 1e-12, "atol": 1e-12}
CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc): the "
                              "generated C cannot be built here")


@needs_cc
def test_codegen_report_writes_checks_and_reports(tmp_path):
    outcome = codegen_report("pose", tmp_path / "out", k1=0.5, check=True,
                             build_dir=tmp_path / "b")
    assert outcome.exit_code == 0 and outcome.verification.passed
    assert "pose_controller.c" in outcome.report() and "PASSED" in outcome.report()
    assert json.loads(json.dumps(outcome.to_json()))["check"]["passed"] is True
    tracker = codegen_report("tracker", tmp_path / "out", poles=[[-1, -2], [-2, -2]],
                             name="trk")
    assert tracker.exit_code == 0 and tracker.verification is None
    assert tracker.result.entry_points == ("trk", "trk_step")


@pytest.mark.parametrize("kind, options, words", [
    ("rover", {}, "'pose' and 'tracker'"),
    ("pose", {"kp": 1.0}, "unknown options"),
    ("tracker", {"kp": 1.0, "kd": 1.0, "poles": [-1, -2]}, "not both"),
    ("tracker", {"kp": 1.0}, "needs --kp and --kd"),
    ("pose", {"k1": -1.0}, "'k1'"),
])
def test_build_controller_rejects_bad_input(kind, options, words):
    with pytest.raises((ModelError, ValueError), match=words):
        build_controller(kind, **options)


def test_build_controller_defaults_and_goal():
    pose = build_controller("pose", k2=1.2, goal=[1, 2, math.pi / 2], saturation="scale")
    assert pose.params["k2"] == 1.2 and pose.goal == (1.0, 2.0, math.pi / 2)
    assert build_controller("tracker", kp=[1, 2], kd=3, v_min=1e-3).params["kp_y"] == 2.0
    want = pose_command(np.zeros(3), pose.goal, **pose.params, saturation="scale")[0]
    np.testing.assert_allclose(pose(np.zeros(3)), want, **AGREE)


@needs_cc
def test_check_fails_when_the_law_overflows_for_the_gains(tmp_path, capsys):
    from flatctl.cli import main as cli_main
    status = cli_main(["codegen", "tracker", "--out", str(tmp_path / "o"), "--kp", "1e308",
                       "--kd", "1e308", "--check", "--json"])
    out = capsys.readouterr().out
    data = json.loads(out)                         # valid JSON: no inf/nan tokens
    assert status == 1 and data["check"]["passed"] is False
    assert data["check"]["n_law_nonfinite"] > 0 and data["check"]["n_refused"] > 0
    assert any("overflow double" in f for f in data["check"]["failures"])
    assert "Infinity" not in out and "NaN" not in out


@needs_cc
def test_cli_codegen_float_with_limits_off(tmp_path, capsys):
    from flatctl.cli import main as cli_main
    status = cli_main(["codegen", "tracker", "--out", str(tmp_path), "--kp", "2", "--kd", "2",
                       "--precision", "float", "--omega-max", "off", "--v-max", "0.8",
                       "--a-max", "1.5", "--check", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert status == 0 and data["precision"] == "float" and data["check"]["passed"]
    params = data["controller"]["params"]
    assert "omega_max" not in params and params["v_max"] == 0.8 and params["a_max"] == 1.5
    assert "float u[2]" in (tmp_path / "tracker.h").read_text()
    with pytest.raises(ModelError, match="cannot be turned off"):
        build_controller("pose", v_max="off")


def test_codegen_pose_check_and_no_overwrite(capsys, tmp_path):
    out = tmp_path / "c"
    status, text, err = run_cli(capsys, "codegen", "pose", "--out", str(out), "--k1", "0.5",
                                "--check", "--json")
    assert status == 0, err
    data = json.loads(text)
    assert (out / "pose_controller.c").exists() and (out / "pose_controller.h").exists()
    assert "pose_controller_K1 = 0.5" in (out / "pose_controller.c").read_text()
    assert data["check"]["passed"] is True
    before = (out / "pose_controller.c").read_text()
    status, _, err = run_cli(capsys, "codegen", "pose", "--out", str(out), "--k1", "0.9")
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
    status, _, err = run_cli(capsys, *argv)
    assert status == 2 and fragment in err
