"""``flatctl simulate``: the pose law, the tracker, Monte Carlo and a model file's laws
(cross-checked against an RK4 written here in numpy, tests/_support.py), warnings,
refusals, and Ctrl-C during a Monte Carlo (exit 130).
"""

import json
import os
import signal
import subprocess
import sys

import numpy as np
import pytest

from flatctl.sim import MAX_RESULT_BYTES, monte_carlo_bytes

from _support import CART_DAMPER_MODEL, EXAMPLES, rk4_step, run_cli


@pytest.mark.parametrize("argv, fragment", [
    (["simulate", "track", "--dt", "10"], "--dt 10 s gives 1 step(s) over tf = 18.1"),
    (["simulate", "pose", "--x0", "1,1,0", "--dt", "30"], "gives 0 step(s) over tf = 25 s"),
    (["simulate", "pose", "--x0", "1,1,0", "--tf", "0.01"], "a sampled run needs at least 10"),
])
def test_a_run_of_a_few_steps_is_refused(capsys, argv, fragment):
    status, _, err = run_cli(capsys, *argv)
    assert status == 2 and fragment in err, err


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a child needs POSIX signals")
def _sigint_default():
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_during_a_monte_carlo_prints_the_runs_finished():
    # the run says when its first runs are done (its progress on stderr); the signal goes
    # then, however long the import and the build took: no clock, no sleep
    proc = subprocess.Popen([sys.executable, "-m", "flatctl", "simulate", "pose",
                             "--monte-carlo", "1000000", "--seed", "1", "--json",
                             "--progress"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, bufsize=0,
                            # as in a terminal: SIGINT delivered, even when this test runs
                            # in a background job (where SIGINT is ignored and inherited)
                            preexec_fn=_sigint_default)
    try:
        seen = b""
        while b"monte carlo" not in seen:      # unbuffered: communicate() reads the rest
            byte = os.read(proc.stderr.fileno(), 1)
            assert byte, f"the run ended before any progress: {seen!r}"
            seen += byte
        proc.send_signal(signal.SIGINT)
        out, rest = proc.communicate(timeout=600)     # a hang guard only
    finally:
        proc.kill()
    err = (seen + rest).decode()
    assert proc.returncode == 130, err
    data = json.loads(out)
    assert data["interrupted"] is True and data["requested"] == 1_000_000
    assert 0 < data["runs"] < 1_000_000 and data["converged_fraction"] == 1.0
    # the last line is the interruption's own, after the progress line it ended
    last = err.strip().splitlines()[-1]
    assert last.startswith("flatctl simulate: interrupted (Ctrl-C) "
                           f"after {data['runs']} of 1000000")
    assert "Traceback" not in err


def test_a_monte_carlo_that_would_not_fit_is_refused_with_the_number(capsys):
    status, _, err = run_cli(capsys, "simulate", "pose", "--monte-carlo", "1000000000")
    steps = 60 * 200        # the Monte Carlo default tf = 60 s at dt = 0.005 s
    size = monte_carlo_bytes(3, 2, 10**9, steps)
    assert status == 2
    assert f"about {size / 2**30:.1f} GiB" in err and "limit 2 GiB" in err
    assert f"at most {10**9 * MAX_RESULT_BYTES // size} runs per call" in err


def test_not_converged_at_tf_is_a_field_and_a_warning(capsys):
    status, out, err = run_cli(capsys, "simulate", "pose", "--x0", "-1,-1,0", "--json")
    data = json.loads(out)
    assert status == 0 and data["converged"] is False
    assert data["final_heading_error"] == pytest.approx(0.0117, abs=5e-4)   # > 0.01 rad
    assert "warning: not converged at tf = 25 s" in err and "a longer --tf" in err
    # 15 s longer: converged, no warning, the documented keys and numbers
    status, out, err = run_cli(capsys, "simulate", "pose", "--x0", "-1,-1,0", "--tf", "40",
                               "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["converged"] is True and err == ""
    assert {"final_state", "final_position_error", "final_heading_error", "steps",
            "sim_seconds"} <= set(data)
    assert data["steps"] == 8000 and data["final_position_error"] < 1e-3
    assert data["final_heading_error"] < 1e-2


def test_the_start_at_the_goal_warns(capsys):
    status, _, err = run_cli(capsys, "simulate", "pose", "--x0", "1,2,0", "--goal", "1,2,0")
    assert status == 0 and "the start --x0 1,2,0 is the goal" in err


CART = CART_DAMPER_MODEL


def test_a_tracker_off_the_plans_grid_is_told_the_plans_step(capsys, tmp_path):
    # the plan steps 5.05 s / 50; the TV-LQR runs at 0.1 s, ends at 5.0 s and cannot
    # reproduce the reference between its knots: the warning says both, and the step it
    # suggests makes the run exact
    model = tmp_path / "cart.toml"
    model.write_text(CART.replace("tf = 5\n", "tf = 5.05\n"))
    status, _, err = run_cli(capsys, "simulate", model, "--law", "lqr")
    assert status == 0
    assert "not converged at tf = 5 s (the last whole step of 0.1 s before the reference's " \
           "tf = 5.05 s)" in err
    suggested = err.split("or --dt ")[1].split(" ")[0]
    assert float(suggested) == pytest.approx(0.101, rel=1e-12)
    status, out, err = run_cli(capsys, "simulate", model, "--law", "lqr", "--dt", suggested,
                               "--json")
    data = json.loads(out)
    assert status == 0 and data["converged"] and data["final_position_error"] < 1e-9
    assert "not converged" not in err



def test_simulate_pose_monte_carlo(capsys):
    status, out, err = run_cli(capsys, "simulate", "pose", "--monte-carlo", "50", "--box", "10",
                               "--seed", "1", "--dt", "0.01", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["converged_fraction"] == 1.0 and data["runs"] == 50
    assert {"worst", "worst_x0", "worst_position_error"} <= set(data)


def test_simulate_track_json(capsys):
    status, out, err = run_cli(capsys, "simulate", "track", "--noise", "0.447", "--seed", "3",
                               "--dt", "0.01", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert {"rms_error", "final_error", "steps"} <= set(data)
    assert data["rms_error"] < 0.1


def test_simulate_bad_input(capsys):
    status, _, err = run_cli(capsys, "simulate", "pose")
    assert status == 2 and "--x0" in err
    status, _, err = run_cli(capsys, "simulate", "pose", "--x0", "0,0,nan")
    assert status == 2 and "finite" in err


HOVER = str(EXAMPLES / "hovercraft.toml")
M, C, K, D = 2.0, 0.5, 1.0, 1.5      # the file's [parameters]
#: flatctl's rollout and the numpy RK4 below run the same arithmetic in another order:
#: 5000 steps of rounding at ~1e-16 each.
RK4_ATOL = 1e-10


def hover_closed_loop(x, m=M, c=C, k=K, d=D):
    """The parking law and the plant in closed form (the file's equations, typed again)."""
    u = np.array([-k * x[0] - d * x[2], -k * x[1] - d * x[3]])
    return u, lambda s: np.array([s[2], s[3], (u[0] - c * s[2]) / m, (u[1] - c * s[3]) / m])


def test_simulate_lyapunov_matches_an_independent_rk4(capsys):
    status, out, err = run_cli(capsys, "simulate", HOVER, "--law", "lyapunov", "--x0", "2,1,0,0",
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


def test_monte_carlo_of_the_parking_law(capsys):
    status, out, err = run_cli(capsys, "simulate", HOVER, "--law", "lyapunov", "--monte-carlo",
                               "25", "--box", "4", "--seed", "2", "--dt", "0.01", "--json")
    assert status == 0, err
    data = json.loads(out)
    assert data["runs"] == 25 and data["converged_fraction"] == 1.0
    assert max(abs(v) for v in data["worst_x0"]) <= 2.0    # inside the box of side 4
