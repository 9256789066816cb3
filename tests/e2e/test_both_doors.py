"""One answer from both doors: a model file's regulator simulated from Python and from the
command line gives the same diagnostics, and the file's parameter values reach plan() from
Python as they reach ``flatctl plan``."""

from __future__ import annotations

import json

import pytest

import flatctl as fc
from _support import EXAMPLES, run_cli

HOVER = EXAMPLES / "hovercraft.toml"
X0 = [1.0, 0.5, 0.0, 0.0]


def test_a_regulator_from_python_and_from_the_cli_agree(capsys):
    model = fc.load_model(HOVER)
    res = fc.simulate(model.system, fc.compile_law(model.feedback_law), X0, tf=10.0, dt=0.01)
    py = res.to_json()
    status, out, _ = run_cli(capsys, "simulate", HOVER, "--law", "lyapunov", "--x0",
                             ",".join(map(str, X0)), "--tf", "10", "--dt", "0.01", "--json")
    cli = json.loads(out)
    assert status == 0
    for key in ("final_position_error", "converged", "steps", "fallbacks"):
        assert py[key] == cli[key], key
    # a real number, not the NaN / None a regulator once got from Python
    assert 1e-3 < py["final_position_error"] < 1e-1 and py["converged"] is False


def test_the_files_parameter_values_reach_plan_from_python():
    model = fc.load_model(HOVER)
    values = dict(model.system.values)
    assert values == {"m": 2.0, "c": 0.5, "k": 1.0, "d": 1.5}
    kept = fc.plan(model.system, [0, 0, 0, 0], [4, 2, 0, 0], tf=8.0)
    given = fc.plan(model.system.with_values({}), [0, 0, 0, 0], [4, 2, 0, 0], tf=8.0,
                    params=values)
    heavier = fc.plan(model.system.with_values({}), [0, 0, 0, 0], [4, 2, 0, 0], tf=8.0,
                      params={**values, "m": 4.0})
    assert kept.cost == pytest.approx(given.cost, rel=1e-9)
    assert heavier.cost > 2 * kept.cost        # the values matter: twice the mass
