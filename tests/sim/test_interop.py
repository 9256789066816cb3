"""python-control interop of flatctl.sim, tested by calling python-control.

- ``flatctl.sim.to_control(sys, law, params)``: ``control.input_output_response`` of
  the continuous-time closed loop against flatctl's sampled-data simulation, against
  the exact solutions of a linear loop, and against Richardson extrapolation for the
  nonlinear pose law (3.11);
- ``to_control()`` of SimulationResult, Trajectory and MonteCarloResult: python-control's
  ``TimeResponseData`` with the same numbers and names.

How far the two simulations may differ. flatctl holds u_k = pi(x_k) over each step
(zero-order hold, the course's sampled-data loop); python-control integrates the
continuous feedback u = pi(x(t)). The hold, not the integrators, sets the gap: writing
u_k = pi(x(t)) + pi_x xdot (t - t_k) + O(dt^2) and averaging the sawtooth t - t_k over a
step gives, to first order, x_zoh - x = (dt / 2) y with
y' = A_cl y + B K A_cl x, y(0) = 0 for a linear loop (A_cl = A - B K): an O(dt) gap,
~1e-3 here. RK4's own error (local ~ (|A| dt)^5 / 120 |x|, global ~ its sum over n
steps) and the ODE solver's are far below it; each is checked against an exact solution
with its own tolerance below, and the gap against its first-order prediction, up to the
next order of the expansion, which is smaller by a factor ~ dt times the loop's rate.
"""

from __future__ import annotations

import math

import control
import numpy as np
import pytest
import scipy.linalg as sl
import sympy as sp

import flatctl as fc
from flatctl.errors import ModelError

#: solve_ivp settings for python-control's input_output_response (RK45).
IVP = {"rtol": 1e-10, "atol": 1e-12}
#: Global error of that solver against an exact solution: each accepted step keeps its
#: local error under atol + rtol |x| ~ 1e-10 (|x| <= 1 here); over the few hundred steps
#: of a 5 s run of a stable loop the sum stays under 1e-8 (measured: 4e-11).
IVP_TOL = 1e-8
#: flatctl's RK4 under zero-order hold against the exact ZOH discretization
#: x_k+1 = (e^{A dt} - int_0^dt e^{A s} ds B K) x_k: RK4 of a linear ODE with a held
#: input is its degree-4 Taylor polynomial, local error <= (|A| dt)^5 / 120 |(x, u)|
#: ~ 5e-16 at dt = 1e-3, |A| = 2.1, so <= 3e-12 over 5000 steps, plus as many roundings
#: (~1e-16 each). 1e-10 leaves a margin (measured: 6e-14).
RK4_TOL = 1e-10
#: The rate (1/s) that bounds |d f_cl / dx| of the loops tested: |A_cl| = 5.4 for the
#: mass-spring-damper, |omega| <= 5.7 rad/s and k2 = 2 for the pose run. The next order
#: of the hold's expansion in dt is smaller than the first by about dt * this rate.
LOOP_RATE = 10.0
#: Halving dt halves the first-order gap: the ratio is 2 up to that next order.
RATIO_TOL = 0.05
#: The planner's transcription (one RK4 step per interval, h = tf / N = 0.25 s) against
#: the exact plant: on the extended unicycle RK4 is Simpson's rule on x, y with local
#: error <= h^5 / 2880 |x^(5)|, |x^(5)| <~ |v| (|a| + |omega|)^4 ~ 1.2 * 0.86^4 = 0.66 here
#: (|u| <= 0.43), i.e. 2.2e-7 per interval and 4.5e-6 over N = 20 (measured: 5e-8).
PLAN_RK4_TOL = 5e-6


@pytest.fixture(scope="module")
def msd_loop():
    """The mass-spring-damper x'' = -k x - c x' + u with u = -k1 x - k2 v (a regulator)."""
    x, v, u, k, c, k1, k2 = sp.symbols("x v u k c k1 k2", real=True)
    sys = fc.System.create("mass-spring-damper", ["x", "v"], ["u"],
                           {"x": v, "v": -k * x - c * v + u}, ["k", "c"], positive=["k", "c"])
    law = fc.FeedbackLaw("pd", (x, v), (), (k1, k2), ("u",), (-k1 * x - k2 * v,))
    values = {"k": 2.0, "c": 0.5, "k1": 3.0, "k2": 1.5}
    A, B = np.array([[0.0, 1.0], [-2.0, -0.5]]), np.array([[0.0], [1.0]])
    return sys, law, values, A, B, np.array([[3.0, 1.5]])


def _continuous(loop, T, dt, x0, inputs=0.0):
    time = np.arange(round(T / dt) + 1) * dt
    return control.input_output_response(loop, time, inputs, x0, solve_ivp_kwargs=IVP)


def test_linear_closed_loop_matches_simulate_and_the_exact_solutions(msd_loop):
    sys, law, values, A, B, K = msd_loop
    x0, T, dt = np.array([1.0, 0.0]), 5.0, 1e-3
    loop = fc.to_control(sys, law, values)
    assert (loop.nstates, loop.ninputs, loop.noutputs) == (2, 0, 2)
    assert loop.state_labels == ["x", "v"] and loop.params == values
    ct = _continuous(loop, T, dt, x0)
    ctrl = fc.compile_law(law, {"k1": 3.0, "k2": 1.5})
    sd = fc.simulate(sys, ctrl, x0, tf=T, dt=dt, params={"k": 2.0, "c": 0.5})
    np.testing.assert_allclose(sd.time, ct.time, rtol=0, atol=1e-12)
    # python-control's continuous loop against e^{A_cl t} x0
    Acl = A - B @ K
    exact = np.stack([sl.expm(Acl * t) @ x0 for t in ct.time], axis=1)
    assert np.max(np.abs(ct.states - exact)) < IVP_TOL
    # flatctl's sampled-data loop against the exact ZOH discretization
    M = sl.expm(np.block([[A, B], [np.zeros((1, 3))]]) * dt)
    step = M[:2, :2] - M[:2, 2:] @ K
    zoh = np.empty_like(exact)
    zoh[:, 0] = x0
    for k in range(zoh.shape[1] - 1):
        zoh[:, k + 1] = step @ zoh[:, k]
    assert np.max(np.abs(sd.states - zoh)) < RK4_TOL
    # the gap between them is the hold's first-order term (dt / 2) y
    aug = np.block([[Acl, np.zeros((2, 2))], [B @ K @ Acl, Acl]])
    y = np.stack([(sl.expm(aug * t) @ np.r_[x0, 0.0, 0.0])[2:] for t in ct.time], axis=1)
    gap, first = sd.states - ct.states, dt / 2 * y
    assert 5e-4 < np.max(np.abs(gap)) < 1e-3  # what "matches" means for a held input
    assert np.max(np.abs(gap - first)) < LOOP_RATE * dt * np.max(np.abs(first))


def test_pose_law_closed_loop_converges_to_the_sampled_data_loop():
    """The nonlinear (3.11), saturated and not: the gap is first order in dt (halving dt
    halves it) and Richardson's extrapolation 2 x(dt/2) - x(dt) removes it."""
    x0, T, dt = np.array([2.0, 1.0, 0.3]), 5.0, 2e-3
    for limits in ({"v_max": 10.0, "omega_max": 10.0}, {"v_max": 0.5, "omega_max": 1.0}):
        pose = fc.PoseController(k1=1.0, k2=2.0, k3=1.0, goal=(0.0, 0.0, 0.0), **limits)
        loop = fc.to_control(fc.unicycle(), pose)  # the goal is the loop's input
        assert loop.input_labels == ["x_g", "y_g", "theta_g"]
        ct = _continuous(loop, T, dt, x0, np.zeros((3, round(T / dt) + 1)))
        coarse = fc.simulate(fc.unicycle(), pose, x0, tf=T, dt=dt).states
        fine = fc.simulate(fc.unicycle(), pose, x0, tf=T, dt=dt / 2).states[:, ::2]
        gap, half = np.max(np.abs(coarse - ct.states)), np.max(np.abs(fine - ct.states))
        assert 1e-4 < gap < 1e-2
        assert abs(gap / half - 2.0) < RATIO_TOL
        assert np.max(np.abs(2 * fine - coarse - ct.states)) < LOOP_RATE * dt * gap


def test_plant_and_params(msd_loop):
    sys, law, values, *_ = msd_loop
    plant = fc.to_control(sys, params={"k": 2.0, "c": 0.5})
    assert plant.input_labels == ["u"] and plant.name == "mass-spring-damper"
    np.testing.assert_allclose(plant.dynamics(0.0, [1.0, 2.0], [3.0]), [2.0, -2 - 1 + 3],
                               rtol=0, atol=1e-15)
    # params given to python-control per call override the defaults
    resp = control.input_output_response(plant, [0.0, 1.0], 0.0, [1.0, 0.0],
                                         params={"k": 0.0, "c": 0.0}, solve_ivp_kwargs=IVP)
    np.testing.assert_allclose(resp.states[:, -1], [1.0, 0.0], rtol=0, atol=IVP_TOL)
    # a mapping law (a model file's [lyapunov.law]) closes the loop with no inputs
    mapping = fc.to_control(sys, {"u": -3 * sys["x"]}, {"k": 2.0, "c": 0.5})
    np.testing.assert_allclose(mapping.dynamics(0.0, [1.0, 0.0], []), [0.0, -5.0])
    # a compiled controller brings its own parameter values
    ctrl = fc.compile_law(law, {"k1": 3.0, "k2": 1.5})
    assert fc.to_control(sys, ctrl, {"k": 2.0, "c": 0.5}).params == values


def test_flatctl_and_flatctl_sim_export_the_same_function():
    assert fc.to_control is fc.sim.to_control
    assert not hasattr(fc.System, "to_control")  # the symbolic stage has no python-control


@pytest.mark.parametrize("kwargs, match", [
    ({"params": None}, r"needs values for the parameters \['k', 'c', 'k1', 'k2'\]"),
    ({"params": {"k": 1, "c": 1, "k1": 1, "k2": 1, "kk": 2}}, r"\['kk'\]"),
    ({"params": {"k": 1, "c": float("nan"), "k1": 1, "k2": 1}}, "not finite"),
    ({"params": [1, 2]}, "mapping"),
])
def test_bad_parameters_name_the_fix(msd_loop, kwargs, match):
    sys, law, *_ = msd_loop
    with pytest.raises(ModelError, match=match):
        fc.to_control(sys, law, **kwargs)


def test_laws_that_do_not_fit_are_refused(msd_loop):
    sys, law, values, *_ = msd_loop
    with pytest.raises(ModelError, match="measures the states"):
        fc.to_control(fc.unicycle(), law)
    with pytest.raises(ModelError, match="carries memory"):
        fc.to_control(fc.unicycle(), fc.KinematicTracker(kp=2.0, kd=2.0))
    with pytest.raises(ModelError, match="mapping input -> expression"):
        fc.to_control(sys, 3.0, values)
    with pytest.raises(ModelError, match="flatctl System"):
        fc.to_control("unicycle")


def test_simulation_result_to_control():
    pose = fc.PoseController(goal=(1.0, -2.0, 0.7))
    res = fc.simulate(fc.unicycle(), pose, [0.0, 0.0, 0.0], tf=2.0, dt=0.01, noise_std=0.1,
                      seed=3)
    data = res.to_control()
    assert isinstance(data, control.TimeResponseData)
    assert data.states.shape == (3, 201) and data.inputs.shape == (2, 201)
    np.testing.assert_array_equal(data.time, res.time)
    np.testing.assert_array_equal(data.states, res.states)
    np.testing.assert_array_equal(data.outputs, res.states)
    np.testing.assert_array_equal(data.inputs, res.inputs)  # commanded, not applied
    assert data.state_labels == ["x", "y", "theta"] and data.input_labels == ["v", "omega"]
    assert data.sysname == "unicycle"
    t, y = data  # python-control's own unpacking (time, outputs)
    assert t[-1] == pytest.approx(2.0) and y.shape == (3, 201)


def test_trajectory_to_control_and_the_planned_dynamics():
    eu = fc.extended_unicycle()
    traj = fc.plan(eu, [0, 0, 1, 0], [5, 2, 1, 0], N=20, tf=5.0)
    data = traj.to_control()
    assert data.states.shape == (4, 21) and data.inputs.shape == (2, 21)
    np.testing.assert_array_equal(data.time, traj.time)
    assert data.state_labels == ["x", "y", "v", "theta"] and data.input_labels == ["a", "omega"]
    # python-control replays the plan's held inputs on flatctl's plant. It interpolates
    # inputs linearly between its time points, so each jump gets a point 1e-9 s before
    # the node (an input error of |du| 1e-9 s there); the replay then differs from the
    # planned nodes by the planner's own transcription error (PLAN_RK4_TOL)
    plant = fc.to_control(eu)
    time = np.sort(np.r_[traj.time, traj.time[1:-1] - 1e-9])
    replay = control.input_output_response(plant, time, traj.at(time)[1], traj.states[:, 0],
                                           solve_ivp_kwargs=IVP)
    nodes = np.isin(replay.time, traj.time)
    assert np.max(np.abs(replay.states[:, nodes] - traj.states)) < PLAN_RK4_TOL


def test_monte_carlo_to_control_has_one_trace_per_run():
    pose = fc.PoseController(goal=(0.0, 0.0, 0.0))
    x0s = [[1.0, 1.0, 0.0], [-1.0, 0.5, 2.0], [0.3, -2.0, -1.0]]
    mc = fc.monte_carlo(fc.unicycle(), pose, x0s, tf=1.0, dt=0.01, trajectories=True,
                        progress=False)
    data = mc.to_control()
    assert data.ntraces == 3 and data.states.shape == (3, 3, 101)  # (nx, runs, nt)
    assert data.inputs.shape == (2, 3, 101) and data.trace_labels == ["run 0", "run 1", "run 2"]
    np.testing.assert_array_equal(data.states[:, 1], mc.states[1])
    np.testing.assert_array_equal(data.states[:, :, 0], np.array(x0s).T)
    one = fc.simulate(fc.unicycle(), pose, x0s[2], tf=1.0, dt=0.01)
    np.testing.assert_array_equal(data.states[:, 2], one.states)
    np.testing.assert_array_equal(data.inputs[:, 2], one.inputs)
    finals = fc.monte_carlo(fc.unicycle(), pose, x0s, tf=1.0, dt=0.01, progress=False)
    with pytest.raises(ValueError, match="trajectories=True"):
        finals.to_control()
    assert math.isclose(float(data.time[-1]), 1.0)
