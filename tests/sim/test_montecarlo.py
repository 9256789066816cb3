"""flatctl.sim.monte_carlo: every start converges, the runs equal simulate's, progress,
Ctrl-C keeps the runs finished, and the course's trackers run in it.
"""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

import flatctl
import flatctl.symbolic as models
from flatctl import laws
from flatctl.compile import PoseController
from flatctl.sim import CONVERGED_HEADING, CONVERGED_POSITION, monte_carlo, pose_errors, simulate
from flatctl.trackers import lqr_tracker, mpc_tracker

from _support import wrap_pi

POSE_GAINS = {"k1": 1.0, "k2": 1.0, "k3": 1.0, "v_max": 0.5, "omega_max": 1.0,
              "rho_eps": laws.POSE_RHO_EPS}
GOAL = np.array([1.0, -2.0, 0.7])


@pytest.fixture(scope="module")
def pose():
    return PoseController(**POSE_GAINS, goal=tuple(GOAL))


def pose_V(x0, goal, k3):
    """(3.10) at the goal-frame polar coordinates (3.8) of x0, in plain floats."""
    c, s = math.cos(goal[2]), math.sin(goal[2])
    xe, ye = c * (x0[0] - goal[0]) + s * (x0[1] - goal[1]), -s * (x0[0] - goal[0]) + c * (
        x0[1] - goal[1])
    alpha = float(wrap_pi(math.atan2(ye, xe) - (x0[2] - goal[2]) + math.pi))
    delta = float(wrap_pi(alpha + x0[2] - goal[2]))
    return (xe**2 + ye**2) / 2 + (alpha**2 + k3 * delta**2) / 2


#: V(0) from the rollout against pose_V: the same formula evaluated in another order.
V_RTOL = 1e-14


def test_monte_carlo_200_starts_all_converge(pose):
    rng = np.random.default_rng(2024)
    x0s = np.column_stack([GOAL[0] + rng.uniform(-5, 5, 200), GOAL[1] + rng.uniform(-5, 5, 200),
                           rng.uniform(-math.pi, math.pi, 200)])
    mc = monte_carlo(models.unicycle(), pose, x0s, tf=60.0, dt=0.01, progress=False)
    print(f"\nMonte Carlo: {mc}")
    assert mc.converged_fraction == 1.0 and mc.runs == 200 and mc.steps == 6000
    pos, head = pose_errors(mc.final_states, GOAL)
    # the law's own (compiled) error diagnostics against numpy's: rounding apart only
    np.testing.assert_allclose(mc.position_error, pos, rtol=1e-9, atol=1e-15)
    np.testing.assert_allclose(mc.heading_error, head, rtol=1e-9, atol=1e-15)
    w = mc.worst
    assert mc.position_error[w] / CONVERGED_POSITION == pytest.approx(max(
        np.max(mc.position_error / CONVERGED_POSITION),
        np.max(mc.heading_error / CONVERGED_HEADING)))
    doc = mc.to_json()
    assert set(doc) >= {"runs", "converged_fraction", "worst", "sim_seconds"}
    assert (doc["runs"], doc["converged_fraction"], doc["worst"]) == (200, 1.0, w)
    assert doc["worst_x0"] == x0s[w].tolist()


def test_monte_carlo_matches_simulate_and_keeps_trajectories(pose, capsys):
    x0s = [[2.0, 2.0, 0.0], [-1.0, 0.0, 3.0], [0.0, -4.0, 1.0]]
    mc = monte_carlo(models.unicycle(), pose, x0s, tf=3.0, dt=0.01, noise_std=0.1, seed=5,
                     trajectories=True, progress=True)
    first = simulate(models.unicycle(), pose, x0s[0], tf=3.0, dt=0.01, noise_std=0.1, seed=5)
    assert np.array_equal(mc.states[0], first.states)
    assert np.array_equal(mc.inputs[0], first.inputs)
    assert np.array_equal(mc.final_states, mc.states[:, :, -1])  # rows = runs
    assert mc.states.shape == (3, 3, 301) and mc.inputs.shape == (3, 2, 301)
    assert mc.x0s.shape == mc.final_states.shape == (3, 3)
    np.testing.assert_allclose(mc.time, first.time, rtol=0, atol=1e-15)
    # tqdm is optional: flatctl draws its progress bar with it when it is installed and
    # falls back to plain lines otherwise (test_monte_carlo_progress_without_tqdm).
    pytest.importorskip("tqdm")
    assert "monte carlo" in capsys.readouterr().err
    monte_carlo(models.unicycle(), pose, x0s, tf=3.0, dt=0.01, progress=False)
    assert "monte carlo" not in capsys.readouterr().err


def test_monte_carlo_progress_without_tqdm(pose, capsys, monkeypatch):
    """Without tqdm the progress is a plain line on stderr every tenth of the runs."""
    monkeypatch.setitem(sys.modules, "tqdm.auto", None)   # import now raises ImportError
    x0s = [[1.0 + 0.1 * i, 0.0, 0.0] for i in range(20)]
    monte_carlo(models.unicycle(), pose, x0s, tf=0.5, dt=0.01, progress=True)
    lines = [ln for ln in capsys.readouterr().err.splitlines() if "monte carlo" in ln]
    assert lines[-1] == "monte carlo: 20/20 runs" and len(lines) == 10


def test_real_pose_controller_monte_carlo():
    controllers = flatctl.compile
    pose = controllers.PoseController(goal=tuple(GOAL))  # the package's default gains
    rng = np.random.default_rng(7)
    x0s = np.column_stack([GOAL[0] + rng.uniform(-5, 5, 200), GOAL[1] + rng.uniform(-5, 5, 200),
                           rng.uniform(-math.pi, math.pi, 200)])
    mc = monte_carlo(models.unicycle(), pose, x0s, tf=60.0, dt=0.01, progress=False)
    assert mc.converged_fraction == 1.0
    res = simulate(models.unicycle(), pose, [1.0, -2.0, 0.7 + 3.0], tf=60.0, dt=0.01)
    assert res.final_position_error < CONVERGED_POSITION
    assert res.final_heading_error < CONVERGED_HEADING
    assert np.array_equal(res.goal, GOAL) and res.V is not None
    assert res.V[0] == pytest.approx(pose_V(res.states[:, 0], GOAL, pose.params["k3"]),
                                     rel=V_RTOL)


def test_ctrl_c_keeps_the_monte_carlo_runs_finished(pose, monkeypatch):
    from flatctl.sim import MonteCarloInterrupted
    from flatctl.sim import _montecarlo
    x0s = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [-1.0, 0.5, 1.0], [2.0, 2.0, 0.0]]
    full = monte_carlo(models.unicycle(), pose, x0s, tf=5.0, dt=0.01, progress=False)
    calls = {"n": 0}
    real_run = _montecarlo.run

    def interrupted_on_the_third(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return real_run(*args, **kwargs)
    monkeypatch.setattr(_montecarlo, "run", interrupted_on_the_third)
    with pytest.raises(MonteCarloInterrupted) as info:
        monte_carlo(models.unicycle(), pose, x0s, tf=5.0, dt=0.01, progress=False)
    stop = info.value
    assert isinstance(stop, KeyboardInterrupt) and (stop.done, stop.requested) == (2, 4)
    assert stop.partial.runs == 2
    np.testing.assert_array_equal(stop.partial.final_states, full.final_states[:2])
    np.testing.assert_array_equal(stop.partial.position_error, full.position_error[:2])
    calls["n"] = 2                       # the very first run is interrupted: nothing kept
    with pytest.raises(MonteCarloInterrupted) as info:
        monte_carlo(models.unicycle(), pose, x0s, tf=5.0, dt=0.01, progress=False)
    assert info.value.partial is None and info.value.done == 0


#: The issue's problem: weights, bounds, sample time, noise of the course.
Q, R = [10.0, 10.0, 1.0, 1.0], [1.0, 1.0]
BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
DT, NOISE = 0.1, math.sqrt(0.2)


def test_monte_carlo_runs_both_trackers(eu, course):
    from flatctl.sim import monte_carlo
    x0s = course.states[:, 0] + np.array([[0.0, 0.0, 0.0, 0.0], [0.1, -0.1, 0.0, 0.05]])
    for trk in (lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS),
                mpc_tracker(eu, course, Q, R, N=10, dt=DT, bounds=BOUNDS, backend="vm")):
        mc = monte_carlo(eu, trk, x0s, tf=5.0, dt=DT, noise_std=0.1, seed=4)
        assert mc.position_error.shape == (2,)
        assert np.all(mc.position_error < 0.1)   # at tf, against the reference
