"""The whole chain from the shell, once: ``flatctl demo`` writes every file and number it
promises, and refuses to overwrite them.
"""

import json

import pytest

from _support import run_cli


def test_demo_writes_everything_and_refuses_to_overwrite(capsys, tmp_path):
    out = tmp_path / "demo"
    status, text, err = run_cli(capsys, "demo", "--out", str(out), "--monte-carlo", "20",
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
    status, _, err = run_cli(capsys, "demo", "--out", str(out))
    assert status == 2 and "--force" in err
    assert (out / "plan.png").stat().st_mtime_ns == stamp
