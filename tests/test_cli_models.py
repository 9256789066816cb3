"""Model files all the way through the command line: plan, simulate and codegen of a
FILE.toml with ``--law``, ``--param``, ``[parameters]``, ``[plan]`` and ``--reference``.

The robot is ``examples/hovercraft.toml`` (double integrators with drag, flat outputs
(x, y), a spring-damper parking law). Its parking run is cross-checked against an RK4
written here in numpy (tests/_support.py), with the law and the plant in closed form.
"""

import json

import numpy as np
import pytest
import sympy as sp

from flatctl.cli import LAWS, main
from flatctl.codegen import find_compiler

from _support import EXAMPLES, rk4_step

HOVER = str(EXAMPLES / "hovercraft.toml")
M, C, K, D = 2.0, 0.5, 1.0, 1.5      # the file's [parameters]
#: flatctl's rollout and the numpy RK4 below run the same arithmetic in another order:
#: 5000 steps of rounding at ~1e-16 each.
RK4_ATOL = 1e-10
#: The planner's boundary conditions hold to IPOPT's tolerance (1e-8), re-checked.
PLAN_ATOL = 1e-6
POLES = "-1+1j,-1-1j"


def run(capsys, *argv):
    status = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def test_the_registry_lists_the_laws_a_file_can_build():
    assert list(LAWS) == ["lyapunov", "tracker", "lqr", "mpc"]
    assert not LAWS["lyapunov"].tracks and LAWS["tracker"].tracks
    assert LAWS["tracker"].options == {"poles", "kp", "kd", "limit", "v_min"}
    assert LAWS["lqr"].tracks and LAWS["lqr"].options == {"Q", "R"}
    assert LAWS["mpc"].tracks and LAWS["mpc"].options == {"Q", "R", "horizon", "iterations",
                                                          "fixed_iterations"}


@pytest.mark.parametrize("law", ["lqr", "mpc"])
def test_the_tracker_families_follow_the_plan_from_the_command_line(capsys, tmp_path, law):
    # started on the planned reference (3 m in 7.5 s), no noise: the error stays at the
    # mismatch between the planner's collocation and the 0.1 s RK4 plant, well below 2 cm
    status, out, err = run(capsys, "simulate", HOVER, "--law", law, "--Q", "10,10,1,1",
                           "--json")
    data = json.loads(out)
    assert data["law"] == law and data["controller"] == f"{law}_tracker"
    assert data["steps"] == 75 and 0 < data["rms_error"] < 0.02
    assert data["final_heading_error"] is None  # the hovercraft has no heading
    # the C of the same tracker equals its Python on random inputs (exit 0 = passed)
    if find_compiler() is None:
        pytest.skip("no C compiler: the C half of this test needs one")
    status, out, err = run(capsys, "codegen", HOVER, "--law", law, "--out", tmp_path / "c",
                           "--check", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["check"]["passed"] is True and data["check"]["max_abs_error"] <= 1e-12
    assert (tmp_path / "c" / f"hovercraft_{law}.c").is_file()


def test_options_of_another_law_are_refused(capsys):
    status, _, err = run(capsys, "simulate", HOVER, "--law", "lqr", "--horizon", "10")
    assert status == 2 and "--horizon" in err
    status, _, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--Q", "1")
    assert status == 2 and "--Q" in err


def hover_closed_loop(x, m=M, c=C, k=K, d=D):
    """The parking law and the plant in closed form (the file's equations, typed again)."""
    u = np.array([-k * x[0] - d * x[2], -k * x[1] - d * x[3]])
    return u, lambda s: np.array([s[2], s[3], (u[0] - c * s[2]) / m, (u[1] - c * s[3]) / m])


def test_simulate_lyapunov_matches_an_independent_rk4(capsys):
    status, out, err = run(capsys, "simulate", HOVER, "--law", "lyapunov", "--x0", "2,1,0,0",
                           "--dt", "0.01", "--tf", "20", "--json")
    assert status == 0, err
    data = json.loads(out)
    x = np.array([2.0, 1.0, 0.0, 0.0])
    for _ in range(2000):           # zero-order hold: u from x_k, held over the step
        _, f = hover_closed_loop(x)
        x = rk4_step(f, x, 0.01)
    np.testing.assert_allclose(data["final_state"], x, rtol=0, atol=RK4_ATOL)
    assert data["steps"] == 2000 and data["law"] == "lyapunov"
    assert data["final_position_error"] == pytest.approx(np.linalg.norm(x), abs=RK4_ATOL)
    assert data["converged"] is True and data["params"] == {"m": M, "c": C, "k": K, "d": D}


def test_param_overrides_the_file_value(capsys):
    status, out, err = run(capsys, "simulate", HOVER, "--law", "lyapunov", "--x0",
                           "x=2,y=1", "--dt", "0.01", "--tf", "5", "--param", "m=4",
                           "--param", "d=0.5", "--json")
    assert status == 0, err
    x = np.array([2.0, 1.0, 0.0, 0.0])
    for _ in range(500):
        _, f = hover_closed_loop(x, m=4.0, d=0.5)
        x = rk4_step(f, x, 0.01)
    np.testing.assert_allclose(json.loads(out)["final_state"], x, rtol=0, atol=RK4_ATOL)


def test_plan_uses_the_plan_section_and_the_command_line_overrides_it(capsys):
    status, out, err = run(capsys, "plan", HOVER, "--json")
    assert status == 0, err
    doc = json.loads(out)
    assert 7.0 < doc["tf"] < 8.0 and len(doc["time"]) == 61            # [plan] N = 60
    final = [doc["states"][n][-1] for n in ("x", "y", "vx", "vy")]
    np.testing.assert_allclose(final, [4, 2, 0, 0], atol=PLAN_ATOL)
    assert max(abs(v) for v in doc["inputs"]["Fx"]) <= 1 + PLAN_ATOL   # [plan] bounds
    assert doc["problem"]["params"] == {"m": M, "c": C, "k": K, "d": D}
    status, out, err = run(capsys, "plan", HOVER, "--xf", "x=3,y=0,vx=0,vy=0", "--N", "20",
                           "--param", "m=4", "--json")
    assert status == 0, err
    heavy = json.loads(out)
    assert len(heavy["time"]) == 21 and abs(heavy["states"]["x"][-1] - 3) < PLAN_ATOL
    assert heavy["problem"]["params"]["m"] == 4.0


def test_simulate_tracker_follows_the_plan_and_a_reference_file_alike(capsys, tmp_path):
    status, out, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                           "--json")
    assert status == 0, err
    planned = json.loads(out)
    assert planned["converged"] is True and planned["rms_error"] < 1e-3
    assert planned["controller"] == "flat_tracker"
    status, out, _ = run(capsys, "plan", HOVER, "--json")
    ref = tmp_path / "plan.json"
    ref.write_text(out)
    assert planned["reference_tf"] == json.loads(out)["tf"]
    status, out, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--kp", "2",
                           "--kd", "2", "--reference", ref, "--json")
    assert status == 0, err
    read = json.loads(out)
    # -1 +/- 1j are kp = kd = 2, and the same deterministic plan: the same run
    np.testing.assert_allclose(read["final_state"], planned["final_state"], rtol=0,
                               atol=1e-12)
    status, out, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                           "--reference", ref, "--param", "m=2.5", "--json")
    assert status == 0 and "planned with m = 2; this run uses m = 2.5" in err
    assert json.loads(out)["converged"] is True   # 25 % heavier, still within 1 mm


@pytest.mark.parametrize("content, fragment", [
    ("{not json", "is not a JSON document (line 1, column 2)"),
    ('{"time": [0, 1]}', "lacks the key(s) ['states', 'inputs']"),
    ('{"system": "unicycle", "time": [0, 1], "states": {"x": [0, 1], "y": [0, 0], '
     '"theta": [0, 0]}, "inputs": {"v": [1, 1], "omega": [0, 0]}}',
     "it is a trajectory of 'unicycle'"),
])
def test_a_bad_reference_file_is_one_line(capsys, tmp_path, content, fragment):
    ref = tmp_path / "ref.json"
    ref.write_text(content)
    status, _, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                         "--reference", ref)
    assert status == 2 and fragment in err and err.count("\n") == 1, err


def test_the_law_default_and_the_gains_each_law_needs(capsys):
    status, _, err = run(capsys, "simulate", HOVER, "--x0", "1,0,0,0")
    assert status == 2 and "choose --law lyapunov or --law tracker" in err
    status, _, err = run(capsys, "simulate", HOVER, "--law", "tracker")
    assert status == 2 and "--law tracker needs gains: --poles" in err
    status, _, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                         "--v-min", "0.01")
    assert status == 2 and "J of 'hovercraft' is regular (det J = m**(-2))" in err
    status, _, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--poles", POLES,
                         "--limit", "Fz=1")
    assert status == 2 and "'Fz' is not an input of 'hovercraft'" in err
    status, _, err = run(capsys, "simulate", HOVER, "--law", "tracker", "--kp", "2,3,4",
                         "--kd", "2")
    assert status == 2 and "one per output ['x', 'y'] (2); got 3" in err


def test_a_file_without_values_asks_for_them(capsys):
    msd = EXAMPLES / "mass_spring_damper.toml"      # parameters = ["k", "c"], no values
    status, _, err = run(capsys, "simulate", msd, "--x0", "1,0")
    assert status == 2
    assert "needs values of the parameters ['k', 'c']" in err and "--param k=VALUE" in err
    status, out, err = run(capsys, "simulate", msd, "--x0", "1,0", "--param", "k=1",
                           "--param", "c=1", "--tf", "30", "--json")
    assert status == 0, err
    assert json.loads(out)["converged"] is True       # LaSalle's case: it does converge


ORDER_ONE = '''
name = "drift"
states = ["p"]
inputs = ["u"]
[flatness]
outputs = ["p"]
[plan]
x0 = [0]
xf = [1]
bounds = {u = [-1, 1]}
N = 20
'''


def test_outputs_of_order_one_take_poles_not_kp_kd(capsys, tmp_path):
    model = tmp_path / "drift.toml"
    model.write_text(ORDER_ONE + "[dynamics]\np = \"u\"\n")
    status, _, err = run(capsys, "simulate", model, "--kp", "2", "--kd", "1")
    assert status == 2 and "orders [1]" in err and "--poles" in err
    status, out, err = run(capsys, "simulate", model, "--poles", "-3", "--json")
    assert status == 0, err
    assert json.loads(out)["converged"] is True


def test_monte_carlo_of_the_parking_law(capsys):
    status, out, err = run(capsys, "simulate", HOVER, "--law", "lyapunov", "--monte-carlo",
                           "25", "--box", "4", "--seed", "2", "--dt", "0.01", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["runs"] == 25 and data["converged_fraction"] == 1.0
    assert max(abs(v) for v in data["worst_x0"]) <= 2.0    # inside the box of side 4


def test_verify_and_flatness_fix_parameters_exactly(capsys):
    status, out, err = run(capsys, "verify", HOVER, "--param", "m=3", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["fixed_parameters"] == {"m": "3"} and data["asymptotically_stable"]
    x, y, vx, vy, k, m = sp.symbols("x y vx vy k m")
    assert sp.expand(sp.sympify(data["V"]) - (k * (x**2 + y**2) + 3 * (vx**2 + vy**2)) / 2) == 0
    status, out, err = run(capsys, "verify", HOVER, "--json")   # symbolic: every m > 0
    assert sp.expand(sp.sympify(json.loads(out)["V"]) - (k * (x**2 + y**2)
                                                        + m * (vx**2 + vy**2)) / 2) == 0
    status, out, err = run(capsys, "flatness", HOVER, "--param", "m=3", "--json")
    assert status == 0, err
    assert json.loads(out)["det"] == "1/9"


@pytest.mark.skipif(find_compiler() is None, reason="no C compiler (cc/gcc) found")
def test_codegen_of_both_laws_checks_against_python(capsys, tmp_path):
    out = tmp_path / "c"
    status, text, err = run(capsys, "codegen", HOVER, "--law", "tracker", "--poles", POLES,
                            "--limit", "Fx=2", "--out", out, "--check", "--json")
    assert status == 0, err
    data = json.loads(text)
    assert data["check"]["passed"] is True
    assert (out / "hovercraft_tracker.c").exists() and (out / "hovercraft_tracker.h").exists()
    status, text, err = run(capsys, "codegen", HOVER, "--law", "lyapunov", "--param", "k=2",
                            "--out", out, "--check", "--json")
    assert status == 0, err
    assert json.loads(text)["check"]["passed"] is True
    assert "static const double hovercraft_lyapunov_K = 2.0;" in \
        (out / "hovercraft_lyapunov.c").read_text()          # --param k=2 is baked in
    status, _, err = run(capsys, "codegen", HOVER, "--law", "lyapunov", "--out", out)
    assert status == 2 and "--force" in err and "force=True" not in err
