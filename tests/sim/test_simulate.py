"""flatctl.sim.simulate: pose convergence and V (3.10), noise, open- versus closed-loop
tracking, reference forms, compiled laws run like the course's controllers, a model file's
exact parameter values, and one controller simulated from 8 threads.
"""

from __future__ import annotations

import math
import sys
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest
import sympy as sp

import flatctl
import flatctl.symbolic as models
from flatctl import laws
from flatctl._c import find_compiler
from flatctl.compile import FlatTracker, KinematicTracker, PoseController, rk4_function
from flatctl.errors import SimulationError
from flatctl.planning import Trajectory
from flatctl.sim import CONVERGED_HEADING, CONVERGED_POSITION, monte_carlo, simulate

from _support import wrap_pi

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


def test_non_finite_state_names_the_first_step():
    gains = {k: v for k, v in TRACK_GAINS.items() if k != "v_min"}
    bare = flatctl.compile.compile_law(laws.extended_unicycle_tracking_law(), gains)  # no floor
    with pytest.raises(SimulationError, match=r"step 0 \(t = 0 -> 0.01 s\)"):
        simulate(models.extended_unicycle(), bare, [0.0, 0.0, 0.0, 0.0], tf=1.0, dt=0.01,
                 reference=wave)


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


def test_a_model_files_exact_parameter_values_are_taken_as_numbers():
    # ModelFile.params holds sympy Rationals; plan and simulate take them as they are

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


THREADS = 8


@pytest.fixture
def fine_switching():
    """Switch threads every microsecond (CPython's default is 5 ms)."""
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    yield
    sys.setswitchinterval(old)


BACKENDS = ["c", "vm"] if find_compiler() is not None else ["vm"]


def _rows(n, width, seed):
    return np.random.default_rng(seed).uniform(-3.0, 3.0, (n, width))


def _in_threads(work, n=THREADS):
    """``work(k)`` for k < n, all started together; their results in order."""
    start = threading.Barrier(n)

    def run(k):
        start.wait()
        return work(k)
    with ThreadPoolExecutor(max_workers=n) as pool:
        return list(pool.map(run, range(n)))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.usefixtures("fine_switching")
def test_8_threads_simulating_with_one_controller_match_serial_bit_for_bit(backend):
    """A rollout runs the controller's function, never its buffers or memory: sharing one
    controller (stateful too) between simulating threads is safe."""
    from flatctl.sim import simulate
    from flatctl.symbolic import unicycle
    pose, kin = PoseController(), KinematicTracker(kp=2.0, kd=2.0)
    starts = _rows(THREADS, 3, 11)
    ref = np.array([0.0, 0.0, 0.5, 0.0, 0.0, 0.0])

    def run(k):
        a = simulate(unicycle(), pose, starts[k], tf=2.0, dt=0.01, backend=backend)
        b = simulate(unicycle(), kin, starts[k] * 0.1, tf=2.0, dt=0.01, reference=ref,
                     backend=backend)
        return a.states, b.states
    serial = [run(k) for k in range(THREADS)]
    for k, (a, b) in enumerate(_in_threads(run)):
        np.testing.assert_array_equal(a, serial[k][0])
        np.testing.assert_array_equal(b, serial[k][1])
