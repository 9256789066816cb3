"""``flatctl verify``: the pose law and model files (proven, refuted, unknown), regions and
estimates, exit statuses, messages on stderr without a traceback.
"""

from __future__ import annotations

import json

import pytest

from _support import DEMO_MODEL_TEMPLATE, EXAMPLES, QUARTIC_MODEL, UNKNOWN_MODEL, run_cli

#: The counterexample's V-dot is an exact value printed as a float: rounding only.
FLOAT_RTOL = 1e-12


def test_verify_pose_text(capsys):
    status, out, _ = run_cli(capsys, "verify", "pose")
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
    status, out, err = run_cli(capsys, "verify", good, "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["verdict"] == "negative semidefinite" and data["lasalle"]["asymptotically_stable"]
    bad = _write(tmp_path, DEMO_MODEL_TEMPLATE.format(law="y"), "bad.toml")
    status, out, _ = run_cli(capsys, "verify", bad, "--json")
    data = json.loads(out)
    assert status == 1 and data["verdict"] == "indefinite"
    assert set(data["counterexample"]) >= {"state", "parameters", "vdot"}
    cex = data["counterexample"]
    assert cex["vdot"] > 0
    assert cex["vdot"] == pytest.approx(cex["state"]["y"] ** 2, rel=FLOAT_RTOL)  # V-dot = y^2


def test_verify_unknown_exit_3(capsys, tmp_path):
    status, out, _ = run_cli(capsys, "verify", _write(tmp_path, UNKNOWN_MODEL), "--json")
    assert status == 3 and json.loads(out)["verdict"] == "unknown"
    status, out, _ = run_cli(capsys, "verify", _write(tmp_path, QUARTIC_MODEL, "q.toml"), "--json")
    assert status == 0 and json.loads(out)["verdict"] == "negative definite"   # by SOS


@pytest.mark.parametrize("argv, fragment", [
    (["verify", "nosuchmodel"], "Unknown model 'nosuchmodel'"),
    (["verify", "missing.toml"], "missing.toml"),
    (["verify", "unicycle"], "no [lyapunov] section"),
])
def test_bad_input_exit_2(capsys, argv, fragment):
    status, _out, err = run_cli(capsys, *argv)
    assert status == 2 and fragment in err and "Traceback" not in err


def test_cli_regions_and_estimates(capsys, tmp_path):
    path = str(EXAMPLES / "pendulum_local.toml")
    status, out, _ = run_cli(capsys, "verify", path, "--json")   # the file's region: a ball
    data = json.loads(out)
    assert status == 0 and data["region"]["kind"] == "ball" and data["region"]["certified"]
    assert data["asymptotically_stable"] is True and data["vdot_identically_zero"] is False
    # on |x| <= 4 V is still positive definite (its next zero is at (2 pi, 0)): proven,
    # local asymptotic stability (the other equilibria (+-pi, 0) are isolated)
    status, out, _ = run_cli(capsys, "verify", path, "--ball", "4", "--json")
    assert status == 0 and json.loads(out)["region"]["value"] == 4.0
    status, out, _ = run_cli(capsys, "verify", path, "--ball", "7", "--json")
    assert status == 1 and json.loads(out)["counterexample"]["V"] == 0.0   # V(2 pi, 0) = 0
    status, out, _ = run_cli(capsys, "verify", path, "--estimate-region", "--param", "b=1",
                             "--json")
    data = json.loads(out)
    assert status == 0 and data["region"]["kind"] == "sublevel" and data["region"]["certified"]
    assert 1.9 < data["region"]["value"] < 2
    status, _, err = run_cli(capsys, "verify", path, "--region", "V >= 2")
    assert status == 2 and "V <= 2" in err
    status, _, err = run_cli(capsys, "verify", path, "--estimate-region")
    assert status == 2 and "--param" in err


def test_cli_duffing_is_stable_not_asymptotically(capsys):
    status, out, _ = run_cli(capsys, "verify", str(EXAMPLES / "duffing_undamped.toml"), "--json")
    data = json.loads(out)
    assert status == 0 and data["verdict"] == "identically zero"
    assert data["vdot_identically_zero"] is True and data["asymptotically_stable"] is False
