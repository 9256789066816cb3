"""Tests of flatctl.simulate: the compiled rollout against a plain Python loop, pose
convergence and V (3.10), noise, Monte Carlo, open- versus closed-loop tracking, errors."""

from __future__ import annotations

import dataclasses
import json
import math
import sys

import numpy as np
import pytest

import flatctl
import flatctl.symbolic as models
from flatctl import laws
from flatctl.compile import FlatTracker, KinematicTracker, PoseController, rk4_function
from flatctl._c import cache_dir, find_compiler
from flatctl.errors import ModelError, SimulationError
from flatctl.planning import Trajectory
from flatctl.sim import (
    CONVERGED_HEADING,
    CONVERGED_POSITION,
    MAX_STEPS,
    MonteCarloResult,
    SimulationResult,
    clear_rollout_cache,
    compiled_rollout,
    monte_carlo,
    pose_errors,
    simulate,
)

from _support import unicycle_rk4_step, wrap_pi

#: The compiled rollout and the Python loop evaluate the same CasADi controller and the
#: same RK4 formula; only the order of a few floating-point operations differs, so over a
#: few hundred steps of O(1) states they agree to a few ulps. 1e-12 leaves a margin.
LOOP_TOLERANCE = 1e-12
#: The kinematic tracker's initial speed against its closed form: a few roundings.
SPEED_RTOL = 1e-15
#: V may not rise by more than this per step where (3.11) acts unsaturated (ulps of V ~ 10).
V_RISE_TOLERANCE = 1e-12
POSE_GAINS = {"k1": 1.0, "k2": 1.0, "k3": 1.0, "v_max": 0.5, "omega_max": 1.0,
              "rho_eps": laws.POSE_RHO_EPS}
TRACK_GAINS = {"kp_x": 2.0, "kp_y": 2.0, "kd_x": 2.0, "kd_y": 2.0, "v_min": 1e-3}
GOAL = np.array([1.0, -2.0, 0.7])
BACKENDS = ["vm", pytest.param("c", marks=pytest.mark.skipif(
    find_compiler() is None, reason="no C compiler: the shared-library backend is untested"))]


@pytest.fixture(scope="module")
def pose():
    return PoseController(**POSE_GAINS, goal=tuple(GOAL))


@pytest.fixture(scope="module")
def tracker():
    return FlatTracker(kp=2.0, kd=2.0, v_min=1e-3)


@pytest.fixture(scope="module")
def kinematic():
    return KinematicTracker(kp=2.0, kd=2.0, v_min=1e-3)


def wave(t):
    """A smooth reference (x_d, y_d, xd_d, yd_d, xdd_d, ydd_d): x = t/2, y = sin(t/2)."""
    t = np.asarray(t, dtype=float)
    return np.array([0.5 * t, np.sin(0.5 * t), 0.5 + 0 * t, 0.5 * np.cos(0.5 * t), 0 * t,
                     -0.25 * np.sin(0.5 * t)])


@pytest.fixture(scope="module")
def wave_trajectory():
    """The wave as a Trajectory of the extended unicycle: u_d from the flat outputs, the
    states integrated by flatctl's own RK4 step on purpose, so that at()/flat() (which
    interpolate with that step) are consistent with the stored states: what is tested
    with it is the replay, not the integrator (that is python_loop's job)."""
    sys, h = models.extended_unicycle(), 0.01
    times = np.arange(2001) * h
    _, _, xd, yd, xdd, ydd = wave(times)
    v = np.hypot(xd, yd)
    inputs = np.vstack([(xd * xdd + yd * ydd) / v, (xd * ydd - yd * xdd) / v**2])
    states = np.empty((4, times.size))
    states[:, 0] = [0.0, 0.0, v[0], math.atan2(yd[0], xd[0])]
    step = rk4_function(sys)
    for k in range(times.size - 1):
        states[:, k + 1] = np.asarray(step(states[:, k], inputs[:, k], [], h)).ravel()
    return Trajectory(sys, times, states, inputs)


def python_loop(ctrl, x0, n, dt, refs, noise, m0=()):
    """The course's loop: u_k from x_k through the controller's CasADi function, plus
    noise, held over dt, one RK4 step."""
    x, m, xs, us = np.array(x0, dtype=float), np.array(m0, dtype=float), [x0], []
    for k in range(n):
        if ctrl.law.memory:
            u, m = (np.asarray(v).ravel() for v in ctrl.function(x, refs[k], m, dt))
        else:
            u = np.asarray(ctrl.function(x, refs[k])).ravel()
        us.append(u)
        x = unicycle_rk4_step(x, u + noise[k], dt)
        xs.append(x)
    return np.array(xs), np.array(us)


# ---------------------------------------------------------------- against a Python loop
@pytest.mark.parametrize("backend", BACKENDS)
def test_pose_rollout_equals_the_python_loop(pose, backend):
    n, dt, std = 300, 0.01, 0.1
    res = simulate(models.unicycle(), pose, [3.0, 1.0, -2.0], tf=n * dt, dt=dt,
                   noise_std=std, seed=7, backend=backend)
    noise = std * np.random.default_rng(7).standard_normal((n, 2))
    xs, us = python_loop(pose, [3.0, 1.0, -2.0], n, dt, [GOAL] * n, noise)
    assert res.backend == backend and res.steps == n
    # python-control's layout: one column per time point; the loop's lists are time-major
    assert np.max(np.abs(res.states - xs.T)) < LOOP_TOLERANCE
    assert np.max(np.abs(res.inputs[:, :-1] - us.T)) < LOOP_TOLERANCE
    assert np.max(np.abs(res.applied[:, :-1] - (us + noise).T)) < LOOP_TOLERANCE
    # the last column repeats the last held input
    assert np.array_equal(res.inputs[:, -1], res.inputs[:, -2])
    assert np.array_equal(res.applied[:, -1], res.applied[:, -2])


@pytest.mark.parametrize("backend", BACKENDS)
def test_stateful_rollout_equals_the_python_loop(kinematic, backend):
    n, dt = 250, 0.02
    times = np.arange(n + 1) * dt
    res = simulate(models.unicycle(), kinematic, [0.1, -0.1, 0.9], tf=n * dt, dt=dt,
                   reference=wave, noise_std=[0.05, 0.02], seed=3, backend=backend)
    noise = np.random.default_rng(3).standard_normal((n, 2)) * [0.05, 0.02]
    v0 = laws.initial_speed(wave(0.0))
    xs, us = python_loop(kinematic, [0.1, -0.1, 0.9], n, dt, wave(times).T, noise, [v0])
    assert res.memory[0, 0] == pytest.approx(v0)
    assert np.max(np.abs(res.states - xs.T)) < LOOP_TOLERANCE
    assert np.max(np.abs(res.inputs[:, :-1] - us.T)) < LOOP_TOLERANCE
    assert np.allclose(res.memory[0, 1:], res.inputs[0, :-1], rtol=0, atol=0)  # v = v_next


def test_both_backends_agree_on_a_long_run(pose):
    if find_compiler() is None:
        pytest.skip("no C compiler: only the VM backend exists here")
    runs = [simulate(models.unicycle(), pose, [-4.0, 3.0, 2.0], tf=60.0, dt=0.01, backend=b)
            for b in ("c", "vm")]
    # Equal on x86-64 (no FMA contraction at -O2); a compiler that fuses multiply-adds
    # changes the last bits, which the converging loop damps out.
    assert np.allclose(runs[0].states, runs[1].states, rtol=0, atol=1e-9)
    assert np.allclose(runs[0].V, runs[1].V, rtol=0, atol=1e-9)


# ---------------------------------------------------------------- pose stabilization
@pytest.mark.parametrize("x0", [
    [5.0, 5.0, 0.0], [-4.0, 3.0, 2.0], [1.0, -2.0, 0.7 + math.pi], [1.0, -2.0, 0.7 - 3.0],
    [1.0, -2.0, -2.0], [1.0 + 1e-9, -2.0, 0.7], [6.0, -2.0, 0.7 + math.pi]])
def test_pose_controller_converges(pose, x0):
    res = simulate(models.unicycle(), pose, x0, tf=60.0, dt=0.01)
    assert res.final_position_error < CONVERGED_POSITION
    assert res.final_heading_error < CONVERGED_HEADING
    assert np.array_equal(res.goal, GOAL)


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


def test_lyapunov_starts_at_the_closed_form(pose):
    x0 = np.array([3.0, 1.5, -2.5])
    res = simulate(models.unicycle(), pose, x0, tf=0.1, dt=0.01)
    assert res.V[0] == pytest.approx(pose_V(x0, GOAL, POSE_GAINS["k3"]), rel=V_RTOL)


def _unsaturated_far(res):
    rho = np.hypot(*(res.states[:2] - GOAL[:2, None]))
    u = res.inputs[:, :-1]  # the input held over each step
    free = (np.abs(u[0]) < POSE_GAINS["v_max"]) & (np.abs(u[1]) < POSE_GAINS["omega_max"])
    return free & (rho[:-1] >= laws.POSE_RHO_EPS) & (rho[1:] >= laws.POSE_RHO_EPS)


def test_lyapunov_never_rises_where_the_law_is_unsaturated(pose):
    """(3.11) gives V-dot = -k1 rho^2 cos^2(alpha) - k2 alpha^2 <= 0; sampled with ZOH and
    RK4 at dt = 0.01 the step differences stay <= 0 where v and omega are not clipped and
    rho >= rho_eps. Clipped steps and the final-approach ball are excluded (see below)."""
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(8):
        x0 = GOAL + rng.uniform([-3, -3, -math.pi], [3, 3, math.pi])
        res = simulate(models.unicycle(), pose, x0, tf=60.0, dt=0.01)
        mask = _unsaturated_far(res)
        assert np.all(np.diff(res.V)[mask] <= V_RISE_TOLERANCE)
        checked += mask.sum()
    assert checked > 4000  # the regime is most of each approach, not a corner case


def test_lyapunov_can_rise_under_saturation(pose):
    """Honest limit: clipping v, omega breaks the V-dot identity; V rose here."""
    res = simulate(models.unicycle(), pose, [0.35, -1.87, 2.19], tf=30.0, dt=0.01)
    rises = np.diff(res.V) > 1e-4  # +2e-3 in one step here, with omega clipped at -1
    assert rises.any() and not np.any(rises & _unsaturated_far(res))
    assert np.all(np.abs(res.inputs[1, :-1][rises]) == POSE_GAINS["omega_max"])


# ---------------------------------------------------------------- noise
def test_noise_is_reproducible_and_recorded(pose):
    run = lambda seed, std=0.2: simulate(models.unicycle(), pose, [2.0, 2.0, 0.0], tf=5.0,
                                          dt=0.01, noise_std=std, seed=seed)
    a, b, c = run(11), run(11), run(12)
    assert np.array_equal(a.states, b.states) and np.array_equal(a.applied, b.applied)
    assert not np.allclose(a.states, c.states)
    w = a.applied - a.inputs
    assert 0.17 < w.std() < 0.23 and abs(w.mean()) < 0.02
    quiet = run(11, 0.0)
    assert np.array_equal(quiet.applied, quiet.inputs)
    one = run(11, [0.0, 0.3])
    assert np.array_equal(one.applied[0], one.inputs[0])
    assert not np.array_equal(one.applied[1], one.inputs[1])


# ---------------------------------------------------------------- Monte Carlo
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


# ---------------------------------------------------------------- tracking
def test_open_loop_replays_the_trajectory_and_feedback_beats_it_under_noise(
        tracker, wave_trajectory):
    sys, traj = models.extended_unicycle(), wave_trajectory
    x0 = traj.states[:, 0]
    exact = simulate(sys, None, x0, tf=traj.tf, dt=0.01, reference=traj)
    assert exact.rms_error < 1e-12 and exact.controller == "open-loop"
    kw = {"tf": traj.tf, "dt": 0.01, "reference": traj, "noise_std": math.sqrt(0.2), "seed": 4}
    open_loop, closed = simulate(sys, None, x0, **kw), simulate(sys, tracker, x0, **kw)
    assert np.allclose(open_loop.applied - open_loop.inputs, closed.applied - closed.inputs,
                       rtol=0, atol=1e-12)  # the same noise: (u + w) - u is w up to rounding
    assert closed.rms_error < open_loop.rms_error / 5
    assert closed.final_position_error < 0.1 < open_loop.final_position_error
    assert closed.reference.shape == (6, 2001) and closed.tracking_error.shape == (2, 2001)
    # the columns are the trajectory's flat outputs at the sample times, and the error is
    # the position minus the reference position
    np.testing.assert_array_equal(closed.reference, traj.flat(closed.time))
    np.testing.assert_allclose(closed.tracking_error,
                               closed.states[:2] - closed.reference[:2],
                               rtol=0, atol=LOOP_TOLERANCE)
    np.testing.assert_array_equal(closed.final_error, closed.tracking_error[:, -1])


def test_reference_forms_agree(tracker):
    sys, x0, n, dt = models.extended_unicycle(), [0.0, 0.1, 0.5, 0.9], 400, 0.01
    times = np.arange(n + 1) * dt
    scalar_only = lambda t: [0.5 * t, math.sin(0.5 * t), 0.5, 0.5 * math.cos(0.5 * t), 0.0,
                             -0.25 * math.sin(0.5 * t)]
    # a callable (vectorised or not), python-control's (nr, nt) and (nr, n) arrays, and
    # time-major rows
    runs = [simulate(sys, tracker, x0, tf=n * dt, dt=dt, reference=r)
            for r in (wave, scalar_only, wave(times), wave(times[:-1]), wave(times).T)]
    for other in (*runs[1:3], runs[4]):
        assert np.max(np.abs(other.states - runs[0].states)) < 1e-12
    assert np.array_equal(runs[3].states, runs[0].states)  # n columns: same inputs
    assert np.array_equal(runs[3].reference[:, -1], runs[3].reference[:, -2])  # held at tf
    assert runs[0].rms_error < 0.1


def test_kinematic_tracker_on_the_unicycle(kinematic):
    res = simulate(models.unicycle(), kinematic, [0.0, 0.0, math.atan2(0.5, 0.5)], tf=20.0,
                   dt=0.01, reference=wave)
    assert res.memory.shape == (1, 2001) and res.rms_error < 1e-3
    # the reference speed |(xd_d, yd_d)(0)|: a square root of a sum of squares, rounding only
    assert res.memory[0, 0] == pytest.approx(math.hypot(0.5, 0.5), rel=SPEED_RTOL)
    np.testing.assert_array_equal(res.memory[0, 1:], res.inputs[0, :-1])  # v held = v_next
    assert res.final_position_error < 1e-3 and res.final_heading_error < 1e-3


def test_to_json_keys(pose, tracker):
    p = simulate(models.unicycle(), pose, [2.0, 0.0, 0.0], tf=1.0, dt=0.01).to_json()
    assert set(p) == {"final_state", "final_position_error", "final_heading_error", "steps",
                      "sim_seconds", "converged", "fallbacks", "first_fallback_time"}
    assert p["converged"] is False  # 1 s from 2 m away: still on the way
    t = simulate(models.extended_unicycle(), tracker, [0, 0, 0.5, 0.8], tf=1.0, dt=0.01,
                 reference=wave).to_json()
    assert set(t) == set(p) | {"rms_error", "final_error"}
    assert json.loads(json.dumps(t))["steps"] == 100


def test_result_is_frozen(pose):
    res = simulate(models.unicycle(), pose, [2.0, 0.0, 0.0], tf=1.0, dt=0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.states = None
    with pytest.raises(ValueError):
        res.states[0, 0] = 1.0
    assert res.time[-1] == pytest.approx(1.0) and res.states.shape == (3, 101)
    np.testing.assert_allclose(res.time, np.arange(101) * 0.01, rtol=0, atol=1e-15)
    assert res.inputs.shape == res.applied.shape == (2, 101) and res.V.shape == (101,)
    assert all(d.shape == (101,) for d in res.diagnostics.values())
    np.testing.assert_array_equal(res.final_state, res.states[:, -1])
    assert res.reference is None and res.tracking_error is None and res.rms_error is None


def test_results_refuse_time_major_arrays():
    time = np.arange(4.0)
    args = ("unicycle", "pose", time)
    names = (("x", "y", "theta"), ("v", "omega"))
    with pytest.raises(ValueError, match=r"states must have shape \(3, 4\).*transpose"):
        SimulationResult(*args, np.zeros((4, 3)), np.zeros((2, 4)), np.zeros((2, 4)), *names)
    with pytest.raises(ValueError, match=r"inputs must have shape \(2, 4\).*last column"):
        SimulationResult(*args, np.zeros((3, 4)), np.zeros((2, 3)), np.zeros((2, 3)), *names)
    with pytest.raises(ValueError, match=r"states must have shape \(2, 3, 4\)"):
        MonteCarloResult("unicycle", "pose", np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2),
                         np.zeros(2), np.ones(2, bool), steps=3, states=np.zeros((2, 4, 3)))


# ---------------------------------------------------------------- errors
@pytest.mark.parametrize("kwargs, match", [
    ({"x0": [0.0, math.nan, 0.0]}, "finite"),
    ({"x0": [0.0, 0.0]}, r"\['x', 'y', 'theta'\]"),
    ({"dt": 0.0}, "dt must be"), ({"dt": -0.1}, "dt must be"),
    ({"tf": 0.0}, "tf must be"), ({"tf": 0.005}, "shorter than one step"),
    ({"tf": 1e7, "dt": 1e-2}, "MAX_STEPS"), ({"noise_std": -0.1}, "noise_std"),
    ({"noise_std": [0.1, 0.1, 0.1]}, "noise_std"), ({"backend": "gpu"}, "backend"),
])
def test_bad_arguments(pose, kwargs, match):
    args = {"x0": [1.0, 1.0, 0.0], "tf": 1.0, "dt": 0.01} | kwargs
    x0 = args.pop("x0")
    with pytest.raises(ValueError, match=match):
        simulate(models.unicycle(), pose, x0, **args)
    assert MAX_STEPS == 10**8


def test_model_mismatch_and_missing_reference(pose, tracker):
    with pytest.raises(ModelError, match=r"\['x', 'y', 'theta'\].*\['x', 'y', 'v', 'theta'\]"):
        simulate(models.extended_unicycle(), pose, [0, 0, 0, 0], tf=1.0, dt=0.01)
    with pytest.raises(ModelError, match="no default reference"):
        simulate(models.extended_unicycle(), tracker, [0, 0, 1, 0], tf=1.0, dt=0.01)
    with pytest.raises(ModelError, match="Open loop"):
        simulate(models.unicycle(), None, [0, 0, 0], tf=1.0, dt=0.01)


def test_non_finite_state_names_the_first_step():
    gains = {k: v for k, v in TRACK_GAINS.items() if k != "v_min"}
    bare = flatctl.compile.compile_law(laws.extended_unicycle_tracking_law(), gains)  # no floor
    with pytest.raises(SimulationError, match=r"step 0 \(t = 0 -> 0.01 s\)"):
        simulate(models.extended_unicycle(), bare, [0.0, 0.0, 0.0, 0.0], tf=1.0, dt=0.01,
                 reference=wave)


def test_library_cache_directory(pose, tmp_path, monkeypatch):
    if find_compiler() is None:
        pytest.skip("no C compiler: nothing is built")
    monkeypatch.setenv("FLATCTL_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    first = compiled_rollout(models.unicycle(), pose, 0.0125, (), "c")
    assert tmp_path in first.library.parents and first.library.exists()
    stamp = first.library.stat().st_mtime_ns
    clear_rollout_cache()
    again = compiled_rollout(models.unicycle(), pose, 0.0125, (), "c")
    assert again is not first and again.library == first.library
    assert again.library.stat().st_mtime_ns == stamp  # reused, not rebuilt
    assert compiled_rollout(models.unicycle(), pose, 0.0125, (), "c") is again


# ---------------------------------------------------------------- real compiled controllers
def test_compiled_law_controllers_run_like_the_local_ones(pose, tracker):
    compiled = flatctl.compile
    real_pose = compiled.compile_law(laws.pose_feedback_law(), POSE_GAINS)
    a = simulate(models.unicycle(), real_pose, [3.0, 1.0, -2.0], tf=3.0, dt=0.01,
                 reference=GOAL, noise_std=0.1, seed=1)
    b = simulate(models.unicycle(), pose, [3.0, 1.0, -2.0], tf=3.0, dt=0.01, noise_std=0.1,
                 seed=1)
    assert np.max(np.abs(a.states - b.states)) < LOOP_TOLERANCE
    assert np.max(np.abs(a.V - b.V)) < LOOP_TOLERANCE
    real_tracker = compiled.compile_law(laws.extended_unicycle_tracking_law(v_floor=1e-3),
                                        TRACK_GAINS)
    c = simulate(models.extended_unicycle(), real_tracker, [0, 0, 0.5, 0.8], tf=4.0, dt=0.01,
                 reference=wave)
    d = simulate(models.extended_unicycle(), tracker, [0, 0, 0.5, 0.8], tf=4.0, dt=0.01,
                 reference=wave)
    assert np.max(np.abs(c.states - d.states)) < LOOP_TOLERANCE
    mc = monte_carlo(models.unicycle(), real_pose, [[5.0, 5.0, 0.0], [1.0, -2.0, 3.0]],
                     tf=60.0, dt=0.01, reference=GOAL)
    assert mc.converged.all()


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


def test_real_flat_tracker_open_versus_closed_loop(wave_trajectory):
    controllers = flatctl.compile
    trk = controllers.FlatTracker(kp=2.0, kd=2.0, v_min=1e-3)
    traj, noise = wave_trajectory, {"noise_std": math.sqrt(0.2), "seed": 9}
    x0 = traj.states[:, 0]
    kw = {"tf": traj.tf, "dt": 0.01, "reference": traj, **noise}
    open_loop = simulate(models.extended_unicycle(), None, x0, **kw)
    closed = simulate(models.extended_unicycle(), trk, x0, **kw)
    assert closed.rms_error < open_loop.rms_error / 5
    kinematic = simulate(models.unicycle(), trk.kinematic, x0[[0, 1, 3]], tf=traj.tf, dt=0.01,
                         reference=wave, **noise)  # the kinematic form: v is memory
    assert kinematic.controller == trk.kinematic.law.name
    assert kinematic.memory[0, 0] == pytest.approx(0.5 * math.sqrt(2))  # reference speed
    assert kinematic.rms_error < open_loop.rms_error / 3


# ---------------------------------------------------------------- Ctrl-C and memory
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


def test_work_that_would_not_fit_is_refused_before_it_runs(pose, monkeypatch):
    from flatctl.errors import InputError
    from flatctl.sim import _inputs, _montecarlo, monte_carlo_bytes
    size = monte_carlo_bytes(3, 2, 50, 100)
    monkeypatch.setattr(_montecarlo, "MAX_RESULT_BYTES", size - 1)
    with pytest.raises(InputError, match=rf"50 Monte Carlo runs need about .* GiB .* Fix: at "
                                         rf"most {50 * (size - 1) // size} runs per call"):
        monte_carlo(models.unicycle(), pose, np.zeros((50, 3)), tf=1.0, dt=0.01)
    monkeypatch.setattr(_inputs, "MAX_RESULT_BYTES", 8 * 101 * 10)
    with pytest.raises(InputError, match=r"100 steps need about .* Fix: at most \d+ steps"):
        simulate(models.unicycle(), pose, [1.0, 0.0, 0.0], tf=1.0, dt=0.01)


def test_a_model_files_exact_parameter_values_are_taken_as_numbers():
    # ModelFile.params holds sympy Rationals; plan and simulate take them as they are
    import sympy as sp

    from flatctl.planning import plan
    from flatctl.symbolic import loads_model
    mf = loads_model('name = "cart"\nstates = ["p", "v"]\ninputs = ["F"]\n'
                     'positive = ["m"]\n[parameters]\nm = 1.5\n'
                     '[dynamics]\np = "v"\nv = "F/m"\n')
    assert isinstance(mf.params["m"], sp.Rational) and mf.params["m"] == sp.Rational(3, 2)
    traj = plan(mf.system, [0, 0], [1, 0], tf=4.0, N=20, bounds={"F": (-1, 1)},
                params=mf.params)
    assert traj.stats["status"] == "Solve_Succeeded"
    floats = {"m": 1.5}
    a = simulate(mf.system, None, [0.0, 0.0], tf=4.0, dt=0.01, reference=traj,
                 params=mf.params, outputs=["p"])
    b = simulate(mf.system, None, [0.0, 0.0], tf=4.0, dt=0.01, reference=traj,
                 params=floats, outputs=["p"])
    np.testing.assert_array_equal(a.states, b.states)
