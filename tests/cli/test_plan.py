"""``flatctl plan``: its JSON document and report, a model file's ``[plan]`` and what the
command line overrides, refusals and warnings.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

import flatctl as fc
from flatctl.cli import plan_json, plan_report
from flatctl.planning import Planner

from _support import EXAMPLES, run_cli

PLAN = ["plan", "unicycle", "--x0", "0,0,-1.5708", "--xf", "5,5,-1.5708",
        "--bound", "v=-0.5:0.5", "--bound", "omega=-1:1", "--N", "20"]


def test_plan_json_keys(capsys, tmp_path):
    figure = tmp_path / "plan.png"
    status, out, err = run_cli(capsys, *PLAN, "--json", "--plot", str(figure))
    assert status == 0, err
    data = json.loads(out)
    assert {"tf", "cost", "status", "iterations", "solve_seconds", "build_seconds", "time",
            "states", "inputs"} <= set(data)
    assert data["status"] == "Solve_Succeeded"
    assert 14.0 < data["tf"] < 17.0
    assert max(abs(v) for v in data["inputs"]["v"]) <= 0.5 + 1e-9
    assert len(data["states"]["x"]) == len(data["time"]) == 21
    assert figure.stat().st_size > 10_000
    status, _, err = run_cli(capsys, *PLAN, "--plot", str(figure))  # no silent overwrite
    assert status == 2 and "--force" in err


def test_plan_infeasible_exit_1(capsys):
    status, _, err = run_cli(capsys, *PLAN, "--tf", "5")
    assert status == 1 and "Infeasible" in err and "Traceback" not in err


@pytest.mark.parametrize("extra, fragment", [
    (["--bound", "v=1:0"], "v"), (["--bound", "q=-1:1"], "q"), (["--obstacle", "1,2"], "3"),
])
def test_plan_bad_input_exit_2(capsys, extra, fragment):
    status, _, err = run_cli(capsys, *PLAN, *extra)
    assert status == 2 and fragment in err


def test_a_goal_equal_to_the_start_warns(capsys):
    status, out, err = run_cli(capsys, "plan", "unicycle", "--x0", "0,0,0", "--xf", "0,0,0",
                               "--N", "10", "--json")
    assert status == 0
    assert "warning: the goal xf equals the start x0" in err
    assert json.loads(out)["tf"] < 1e-5


HOVER = str(EXAMPLES / "hovercraft.toml")
M, C, K, D = 2.0, 0.5, 1.0, 1.5      # the file's [parameters]
#: The planner's boundary conditions hold to IPOPT's tolerance (1e-8), re-checked.
PLAN_ATOL = 1e-6


def test_plan_uses_the_plan_section_and_the_command_line_overrides_it(capsys):
    status, out, err = run_cli(capsys, "plan", HOVER, "--json")
    assert status == 0, err
    doc = json.loads(out)
    assert 7.0 < doc["tf"] < 8.0 and len(doc["time"]) == 61            # [plan] N = 60
    final = [doc["states"][n][-1] for n in ("x", "y", "vx", "vy")]
    np.testing.assert_allclose(final, [4, 2, 0, 0], atol=PLAN_ATOL)
    assert max(abs(v) for v in doc["inputs"]["Fx"]) <= 1 + PLAN_ATOL   # [plan] bounds
    assert doc["problem"]["params"] == {"m": M, "c": C, "k": K, "d": D}
    status, out, err = run_cli(capsys, "plan", HOVER, "--xf", "x=3,y=0,vx=0,vy=0", "--N", "20",
                               "--param", "m=4", "--json")
    assert status == 0, err
    heavy = json.loads(out)
    assert len(heavy["time"]) == 21 and abs(heavy["states"]["x"][-1] - 3) < PLAN_ATOL
    assert heavy["problem"]["params"]["m"] == 4.0


X0 = [0.0, 0.0, -np.pi / 2]
XF = [5.0, 5.0, -np.pi / 2]
BOUNDS = {"v": (-0.5, 0.5), "omega": (-1.0, 1.0)}


@pytest.fixture(scope="module")
def planner():
    return Planner(fc.unicycle(), bounds=BOUNDS, N=50)


def test_plan_json_and_report(planner):
    traj = planner.solve(X0, XF)
    doc = plan_json(traj)
    for key in ("tf", "cost", "status", "iterations", "solve_seconds", "build_seconds",
                "time", "states", "inputs"):
        assert key in doc
    assert set(doc["states"]) == {"x", "y", "theta"} and len(doc["inputs"]["v"]) == 51
    assert json.loads(json.dumps(doc))["problem"]["free_tf"] is True
    assert "Solve_Succeeded" in plan_report(traj)
