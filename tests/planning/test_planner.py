"""flatctl.planning.plan and Planner: the course's reference problem (both branches, both
transcriptions), bounds on dense resampling, an independent plant integration,
fixed/infeasible final times, obstacles, re-solves and guesses, systems with parameters.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import flatctl as fc
from flatctl.cli import plan_report
from flatctl.errors import ModelError, SolveError
from flatctl.planning import FEASIBILITY_TOL, Planner, plan

from _support import unicycle_rhs

X0 = [0.0, 0.0, -np.pi / 2]
XF = [5.0, 5.0, -np.pi / 2]
BOUNDS = {"v": (-0.5, 0.5), "omega": (-1.0, 1.0)}
V_MAX, OMEGA_MAX = 0.5, 1.0
EXT_BOUNDS = {"v": (-0.5, 0.5), "a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
#: The tracker's reference uses the course's boundary speed v0 = vf = 0.5 (its flat
#: trajectory): the planned v then stays >= ~0.38, far from det J = v = 0.
EXT_X0, EXT_XF = [0.0, 0.0, 0.5, -np.pi / 2], [5.0, 5.0, 0.5, -np.pi / 2]
#: Slack on top of the analytic RK4/Hermite error bounds for IPOPT's tolerance (1e-8)
#: and solve_ivp's (rtol 1e-11).
SOLVER_SLACK = 1e-7
#: The forward (course) branch of the reference problem at N = 50; the continuous
#: optimum is 16.90 s (N = 200 gives 16.902), Euler N = 20 gives 16.687.
FORWARD_TF_N50 = (16.85, 17.0)
#: The backward branch at N = 50 (continuous optimum 14.512 s).
BACKWARD_TF_N50 = (14.50, 14.53)


@pytest.fixture(scope="module")
def planner():
    return Planner(fc.unicycle(), bounds=BOUNDS, N=50)


@pytest.fixture(scope="module", params=["multiple-shooting", "collocation"])
def reference(request):
    """(method, best, forward) trajectories of the course problem at N = 50."""
    pl = Planner(fc.unicycle(), bounds=BOUNDS, N=50, method=request.param)
    return request.param, pl.solve(X0, XF), pl.solve(X0, XF, guess="forward")


def _zoh_rollout(traj, per_interval=10):
    """solve_ivp interval by interval with the held input: (times, states)."""
    x, ts, xs = traj.states[:, 0], [], []
    for k in range(traj.N):
        t = np.linspace(traj.time[k], traj.time[k + 1], per_interval + 1)
        sol = solve_ivp(lambda _t, s, u: unicycle_rhs(s, u), (t[0], t[-1]), x,
                        args=(traj.inputs[:, k],), t_eval=t, rtol=1e-11, atol=1e-12)
        ts.append(t[:-1])
        xs.append(sol.y[:, :-1])
        x = sol.y[:, -1]
    return np.concatenate(ts + [[traj.tf]]), np.hstack(xs + [x[:, None]])


def _rk4_tolerance(traj, method):
    """Error bound of the transcription against the exact plant (ZOH input).

    On an interval with constant (v, omega), theta is linear (RK4 exact) and RK4 on
    x' = v cos(theta) is Simpson's rule: local error <= h^5 |v| omega^4 / 2880, and x, y
    do not feed back, so the global error is <= tf h^4 v_max omega_max^4 / 2880. The
    Hermite cubic inside an interval adds <= h^4 max|x''''| / 384 <= h^4 v omega^3 / 384.
    """
    h = traj.tf / traj.N
    bound = traj.tf * h**4 * V_MAX * OMEGA_MAX**4 / 2880
    if method == "collocation":
        bound += h**4 * V_MAX * OMEGA_MAX**3 / 384
    return bound + SOLVER_SLACK


def test_reference_branches(reference):
    _, best, forward = reference
    assert BACKWARD_TF_N50[0] < best.tf < BACKWARD_TF_N50[1]
    assert FORWARD_TF_N50[0] < forward.tf < FORWARD_TF_N50[1]
    assert best.cost < forward.cost - 1.0
    assert best.stats["attempt"] == "backward"
    assert {a["guess"] for a in best.stats["attempts"]} == {"forward", "backward"}
    # backward all the way; the forward branch reverses briefly at both ends (v < 0)
    assert np.all(best.inputs[0] < 0) and np.mean(forward.inputs[0] > 0) > 0.8


def test_transcriptions_agree_for_the_unicycle(reference):
    # For the unicycle with held inputs both schemes reduce to Simpson's rule on x, y
    # (theta is linear), so their optima coincide up to IPOPT's tolerance.
    _, best, _ = reference
    other = Planner(fc.unicycle(), bounds=BOUNDS, N=50).solve(X0, XF)
    assert abs(best.tf - other.tf) < 1e-6


def test_bounds_hold_on_dense_resampling(reference):
    _, best, forward = reference
    for traj in (best, forward):
        _, u = traj.at(np.linspace(0.0, traj.tf, 10 * traj.N + 1))
        assert np.all(np.abs(u[0]) <= V_MAX) and np.all(np.abs(u[1]) <= OMEGA_MAX)


def test_boundary_conditions_hold(reference):
    _, best, _ = reference
    assert np.allclose(best.states[:, 0], X0, rtol=0, atol=FEASIBILITY_TOL)
    assert np.allclose(best.states[:, -1], XF, rtol=0, atol=FEASIBILITY_TOL)
    assert best.stats["max_violation"] <= FEASIBILITY_TOL


def test_plant_reproduces_states(reference):
    method, best, forward = reference
    for traj in (best, forward):
        t, x_ivp = _zoh_rollout(traj)
        x_traj, _ = traj.at(t)
        assert np.max(np.abs(x_ivp - x_traj)) <= _rk4_tolerance(traj, method)


def test_extended_unicycle_reference_for_the_tracker():
    traj = plan(fc.extended_unicycle(), EXT_X0, EXT_XF, bounds=EXT_BOUNDS, N=50)
    assert 17.5 < traj.tf < 18.5
    v = traj.states[traj.state_names.index("v")]
    assert v.min() > 0.3  # J = [[cos, -v sin], [sin, v cos]] stays regular
    _, u = traj.at(np.linspace(0.0, traj.tf, 10 * traj.N + 1))
    assert np.all(np.abs(u[0]) <= 0.5) and np.all(np.abs(u[1]) <= 1.0)


def test_fixed_tf_15_is_found_backwards():
    traj = plan(fc.unicycle(), X0, XF, bounds=BOUNDS, N=50, tf=15.0)
    assert traj.tf == 15.0
    assert traj.stats["attempt"] == "backward"
    assert np.all(traj.inputs[0] <= 0)
    assert np.allclose(traj.states[:, -1], XF, rtol=0, atol=FEASIBILITY_TOL)


def test_infeasible_tf_raises_with_status():
    with pytest.raises(SolveError) as info:
        plan(fc.unicycle(), X0, XF, bounds=BOUNDS, N=20, tf=5.0)
    err = info.value
    assert err.status is not None and err.status not in ("Solve_Succeeded",)
    assert "tf 5 s" in str(err) and err.stats["attempts"]


def test_obstacle_clearance_on_dense_resampling():
    obstacle = (2.5, 2.5, 0.6)
    pl = Planner(fc.unicycle(), bounds=BOUNDS, N=50, obstacles=[obstacle])
    traj = pl.solve(X0, XF)
    x, _ = traj.at(np.linspace(0.0, traj.tf, 100 * traj.N + 1))
    gap = np.hypot(x[0] - obstacle[0], x[1] - obstacle[1]) - obstacle[2]
    assert gap.min() >= 0.0
    assert gap.min() < 0.05  # the obstacle is active: the free path crosses it
    assert "min clearance" in plan_report(traj)


def test_start_inside_obstacle_is_rejected():
    pl = Planner(fc.unicycle(), bounds=BOUNDS, N=10, obstacles=[(0.0, 0.1, 0.5)])
    with pytest.raises(ValueError, match=r"start .* inside the obstacle"):
        pl.solve(X0, XF)


def test_warm_resolve_matches_cold(planner):
    planner.solve(X0, XF)
    x0 = [0.2, -0.1, -np.pi / 2]
    warm = planner.solve(x0, XF)
    cold = planner.solve(x0, XF, warm=False)
    assert warm.stats["attempt"] == "warm"
    assert abs(warm.cost - cold.cost) < 1e-6
    assert np.allclose(warm.states[:, 0], x0, rtol=0, atol=FEASIBILITY_TOL)


def test_subset_boundary_conditions(planner):
    free_heading = planner.solve(X0, {"x": 5.0, "y": 5.0}, warm=False)
    assert np.allclose(free_heading.states[:2, -1], [5.0, 5.0], rtol=0, atol=FEASIBILITY_TOL)
    assert free_heading.cost < planner.solve(X0, XF, warm=False).cost
    assert dict(free_heading.problem.xf) == {"x": 5.0, "y": 5.0}


def test_guess_from_a_trajectory(planner):
    first = planner.solve(X0, XF, warm=False)
    again = planner.solve(X0, XF, guess=first)
    assert again.stats["attempt"] == "guess" and abs(again.tf - first.tf) < 1e-6


def test_system_with_parameters_and_no_planar_structure():
    v, u, m = sp.symbols("v u m")
    sys = fc.System.create("mass", ["x", "v"], ["u"], {"x": v, "v": u / m}, ["m"],
                           positive=["m"])
    traj = plan(sys, [0, 0], [1, 0], bounds={"u": (-1, 1)}, N=20, tf=3.0, params={"m": 2.0})
    assert np.allclose(traj.states[:, -1], [1.0, 0.0], rtol=0, atol=FEASIBILITY_TOL)
    assert traj.params.tolist() == [2.0]


def test_bad_guess_and_system(planner):
    with pytest.raises(ModelError, match="guess must be"):
        planner.solve(X0, XF, guess="sideways")
    with pytest.raises(ModelError, match="System"):
        Planner("unicycle")
    with pytest.raises(ValueError, match="outside its bounds"):
        Planner(fc.extended_unicycle(), bounds=EXT_BOUNDS, N=10).solve(
            [0, 0, 0.9, 0], EXT_XF)


DOUBLE_INTEGRATOR = """
name = "double-integrator"
states = ["p", "v"]
inputs = ["a"]
[dynamics]
p = "v"
v = "a"
"""


@pytest.mark.parametrize("v_bound", [(-np.inf, 0.8), (-0.8, np.inf), (-0.8, 0.8)])
@pytest.mark.parametrize("N", [20, 50, 80])
def test_a_one_sided_rate_bound_on_a_chain_of_integrators(v_bound, N):
    # p' = v, v' = a, |a| <= 1, v <= 0.8, from rest to rest over 1 m. The minimum time is
    # bang-coast-bang: 0.8 s to reach 0.8 m/s, 0.36 m at 0.8 m/s, 0.8 s to stop = 2.05 s
    # (bang-bang, 2 s, when v is not bounded above);
    # with a negligible input weight the planner must find it (the discretization and
    # IPOPT's tolerance keep it slightly above). An only-from-above bound used to end in
    # IPOPT's local infeasibility from a guess with v = 0 and tf = 1.
    sys_ = fc.loads_model(DOUBLE_INTEGRATOR, "double_integrator.toml").system
    from flatctl.symbolic import integrator_states
    assert integrator_states(sys_) == ((0, 1),)
    traj = plan(sys_, [0, 0], [1, 0], bounds={"a": (-1, 1), "v": v_bound}, N=N, R=[[1e-9]])
    v_max = min(v_bound[1], 1.0)   # bang-bang (no coast) peaks at 1 m/s over 1 m
    t_min = 2 * v_max + (1 - v_max**2) / v_max     # 2.05 s at 0.8 m/s, 2 s unbounded
    assert t_min - 1e-6 <= traj.tf <= t_min + 0.01
    assert traj.states[1].max() <= v_max + 1e-6 and np.abs(traj.inputs).max() <= 1 + 1e-6
    assert abs(traj.states[0, -1] - 1) < 1e-6 and abs(traj.states[1, -1]) < 1e-6


def test_a_model_without_inputs_is_refused_with_a_fix():
    # found by the CLI fuzz: IPOPT's 'Expected a dense f' escaped as a RuntimeError
    from flatctl.symbolic import load_model
    from _support import EXAMPLES
    sys_ = load_model(EXAMPLES / "duffing_undamped.toml").system
    with pytest.raises(ModelError, match="no inputs: there is nothing to plan"):
        plan(sys_, [0.0, 0.0], [0.1, 0.0], tf=0.5)


def test_a_zero_input_weight_with_a_fixed_tf_is_a_feasibility_problem():
    # the cost is structurally zero; the plan still meets the boundary conditions
    traj = plan(fc.unicycle(), [0, 0, 0], [1, 0, 0], tf=4.0, R=np.zeros((2, 2)),
                bounds={"v": (-0.5, 0.5), "omega": (-1, 1)})
    assert traj.stats["status"] == "Solve_Succeeded" and traj.cost == 0.0
    np.testing.assert_allclose(traj.states[:, -1], [1, 0, 0], atol=1e-8)


CART = """\
name = "cart"
states = ["p", "v"]
inputs = ["F"]
positive = ["b"]
[parameters]
b = 0.4
[dynamics]
p = "v"
v = "F - b*v"
"""


@pytest.fixture(scope="module")
def cart():
    model = fc.loads_model(CART)
    traj = fc.plan(model.system, [0, 0], [1, 0], tf=4.0, N=20, bounds={"F": (-1, 1)},
                   params=model.params)
    return model, traj


def test_a_plan_without_input_bounds_raises_no_numpy_warning(cart):
    model, _ = cart
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        traj = fc.plan(model.system, [0, 0], [1, 0], tf=4.0, N=20, params=model.params)
    assert traj.stats["status"] == "Solve_Succeeded"
