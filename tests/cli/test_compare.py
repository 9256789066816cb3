"""``flatctl compare``: the course's trackers side by side, a model file's (scored on its
flat outputs), and the checks that run before the work.
"""

from __future__ import annotations

import json
import math

import pytest

from flatctl.cli import main

from _support import CART_DAMPER_MODEL, EXAMPLES, run_cli

CART = CART_DAMPER_MODEL


def test_compare_scores_a_model_on_its_flat_outputs(capsys, tmp_path):
    # flat output p (no x, y): every tracker is scored on p, the one the flatness
    # tracker tracks (it used to fail with "tuple.index(x): x not in tuple")
    model = tmp_path / "cart.toml"
    model.write_text(CART)
    status, out, err = run_cli(capsys, "compare", model, "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["outputs"] == ["p"]
    assert set(data["trackers"]) == {"open loop", "flatness", "tv-lqr", "mpc"}
    for name, score in data["trackers"].items():
        assert math.isfinite(score["rms_error"]) and score["input_bound_violations"] == 0, name
    # closed loops track closer than open loop under the same noise
    assert data["trackers"]["flatness"]["rms_error"] < data["trackers"]["open loop"]["rms_error"]


def test_compare_checks_its_plot_path_and_noise_before_it_runs(capsys, tmp_path, monkeypatch):
    model = tmp_path / "cart.toml"
    model.write_text(CART)
    import flatctl.sim as fsim

    def no_work(*args, **kwargs):
        raise AssertionError("compare ran although its pre-checks should have refused")

    monkeypatch.setattr(fsim, "compare_trackers", no_work)
    status, out, err = run_cli(capsys, "compare", model, "--plot", tmp_path / "nodir" / "c.png")
    assert status == 2 and "--plot" in err and "does not exist" in err and out == ""
    (tmp_path / "c.png").write_bytes(b"mine")
    status, _, err = run_cli(capsys, "compare", model, "--plot", tmp_path / "c.png")
    assert status == 2 and "--force" in err
    assert (tmp_path / "c.png").read_bytes() == b"mine"
    status, _, err = run_cli(capsys, "compare", model, "--noise", "-1")
    assert status == 2 and "--noise must be a finite number >= 0" in err
    status, _, err = run_cli(capsys, "compare", "extended-unicycle", "--seeds", "0")
    assert status == 2 and "--seeds must be >= 1" in err


# The course's study through the CLI is the same flow (compare_trackers on the course's four
# trackers, the issue's noise and bounds, the figure drawn) as the default tier's
# tests/sim/test_compare.py::test_bounds_hold_under_noise_and_tracking_matches_the_issue,
# at the same cost (plus 10 s of gcc for the MPC's native step): thorough tier (CI runs it
# every time). Its refusal of --seeds 0 is also checked in the default tier, above.
@pytest.mark.thorough
def test_flatctl_compare_prints_the_issue_keys(capsys, tmp_path):
    figure = tmp_path / "compare.png"
    assert main(["compare", "extended-unicycle", "--json", "--plot", str(figure)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc["trackers"]) == ["open loop", "flatness", "tv-lqr", "mpc"]
    for score in doc["trackers"].values():
        assert {"rms_error", "max_error", "final_error", "input_bound_violations",
                "step_us_median", "step_us_p99"} <= set(score)
    assert doc["trackers"]["mpc"]["rms_error"] <= 0.045
    assert doc["plot"] == "compare.png" and figure.read_bytes()[:4] == b"\x89PNG"
    assert main(["compare", "extended-unicycle", "--seeds", "0"]) == 2


def test_flatctl_compare_takes_a_model_file(capsys):
    from flatctl.cli import main
    assert main(["compare", str(EXAMPLES / "hovercraft.toml"), "--json", "--horizon",
                 "10"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["bounds"] == {"Fx": [-1.0, 1.0], "Fy": [-1.0, 1.0]}
    # the file has [flatness] outputs (x, y): its flatness tracker runs too (kp = kd = 2)
    assert list(doc["trackers"]) == ["open loop", "flatness", "tv-lqr", "mpc"]
    for name in ("flatness", "tv-lqr", "mpc"):
        assert doc["trackers"][name]["rms_error"] < 0.5 * doc["trackers"]["open loop"][
            "rms_error"], name
    assert all(s["input_bound_violations"] == 0 for s in doc["trackers"].values())
    # --poles sets the flatness tracker's gains; a file without [flatness] refuses them
    assert main(["compare", str(EXAMPLES / "hovercraft.toml"), "--json", "--horizon", "10",
                 "--poles", "-3+3j,-3-3j"]) == 0
    fast = json.loads(capsys.readouterr().out)["trackers"]["flatness"]
    assert fast["rms_error"] < doc["trackers"]["flatness"]["rms_error"]
