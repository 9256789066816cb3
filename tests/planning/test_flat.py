"""FlatPlanner: planning in the flat outputs' basis (src/flatctl/planning/_flat.py and
_flatcurve.py), against a hand-solved problem, the NLP planner and a re-integration."""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import flatctl as fc
from flatctl.errors import ModelError
from flatctl.planning import FlatPlanner, Planner, Trajectory
from flatctl.planning._flat import clenshaw_curtis

B = 3.0


@pytest.fixture(scope="module")
def kincar():
    """python-control's kinematic car as kincar-flatsys.py writes it (inputs v and the
    steering angle delta), and its flatness for (x, y) (tan(delta) substituted, v
    extended, both automatically)."""
    x, y, th, v, d = sp.symbols("x y theta v delta", real=True)
    car = fc.System.create("kincar", [x, y, th], [v, d], {
        x: v * sp.cos(th), y: v * sp.sin(th), th: v / B * sp.tan(d)})
    return car, fc.flatness(car, ["x", "y"])


def car_rhs(_t, s, u):
    return [u[0] * np.cos(s[2]), u[0] * np.sin(s[2]), u[0] / B * np.tan(u[1])]


KINCAR = dict(Q=np.diag([0, 0.1, 0]), R=np.diag([0.1, 1]), x_ref=[40, 2, 0], u_ref=[10, 0])
X0, XF, U_END = [0.0, -2.0, 0.0], [40.0, 2.0, 0.0], [10.0, 0.0]


def test_clenshaw_curtis_is_exact_for_polynomials_of_its_degree():
    tau, w = clenshaw_curtis(12)
    for k in range(13):
        exact = 0.0 if k % 2 else 2.0 / (k + 1)
        assert abs(w @ tau ** k - exact) < 1e-14
    assert tau[0] == -1.0 and tau[-1] == 1.0


def test_double_integrator_min_energy_is_the_cubic():
    """min int u^2 dt, p'' = u, (0, 0) -> (1, 0) in 1 s: u = 6 - 12 t, cost 12 (the
    classic minimum-energy transfer, solved by hand from the Euler-Lagrange equation
    u'' = 0 with the four boundary conditions)."""
    p, v, u = sp.symbols("p v u", real=True)
    di = fc.System.create("double-integrator", [p, v], [u], {p: v, v: u})
    traj = FlatPlanner(di, outputs=["p"], tf=1.0, degree=7).solve([0, 0], [1, 0])
    t = np.linspace(0, 1, 41)
    x, uu = traj.at(t)
    assert np.max(np.abs(uu[0] - (6 - 12 * t))) < 1e-8
    assert np.max(np.abs(x[0] - (3 * t ** 2 - 2 * t ** 3))) < 1e-9
    assert abs(traj.cost - 12.0) < 1e-8
    assert traj.stats["status"] == "converged" and traj.interpolation == "flat"


def test_kincar_point_to_point_reaches_and_reintegrates(kincar):
    _, res = kincar
    traj = FlatPlanner(res, tf=4.0, bounds={"delta": (-0.5, 0.5)}, **KINCAR).solve(
        X0, XF, u0=U_END, uf=U_END)
    assert np.max(np.abs(traj.states[:, -1] - XF)) < 1e-9
    assert np.max(np.abs(traj.states[:, 0] - X0)) < 1e-9
    for end in (0, -1):
        assert np.max(np.abs(traj.inputs[:, end] - U_END)) < 1e-9
    # the dynamics hold by construction: re-integrating the planned (continuous) inputs
    # reproduces the planned states
    sol = solve_ivp(lambda t, s: car_rhs(t, s, traj.at(t)[1]), (0, 4.0), X0,
                    method="DOP853", rtol=1e-12, atol=1e-12, dense_output=True)
    grid = np.linspace(0, 4.0, 81)
    assert np.max(np.abs(sol.sol(grid) - traj.at(grid)[0])) < 1e-7


def test_kincar_cost_is_no_worse_than_the_nlp_planner(kincar):
    """The same problem by the NLP planner (RK4 multiple shooting, held inputs): the
    flat plan's cost is at most the NLP's (a different method and solver)."""
    car, res = kincar
    flat = FlatPlanner(res, tf=4.0, bounds={"delta": (-0.5, 0.5)}, **KINCAR).solve(
        X0, XF, u0=U_END, uf=U_END)
    nlp = Planner(car, N=100, tf=4.0, bounds={"delta": (-0.5, 0.5)}, **KINCAR).solve(
        X0, XF, guess="forward", u0=U_END, uf=U_END)
    assert flat.cost <= nlp.cost + 1e-3
    assert flat.cost > 0.5 * nlp.cost


def test_input_limits_hold_between_the_nodes(kincar):
    _, res = kincar
    limits = {"v": (8.0, 12.0), "delta": (-0.1, 0.1)}
    traj = FlatPlanner(res, tf=4.0, bounds=limits, **KINCAR).solve(
        X0, XF, u0=U_END, uf=U_END)
    _, U = traj.at(np.linspace(0, 4.0, 20001))
    assert U[0].min() >= 8.0 - 1e-9 and U[0].max() <= 12.0 + 1e-9
    assert np.abs(U[1]).max() <= 0.1 + 1e-9
    assert np.max(np.abs(traj.states[:, -1] - XF)) < 1e-9


def test_soft_final_state_and_a_terminal_cost(kincar):
    _, res = kincar
    soft = FlatPlanner(res, tf=4.0, R=np.diag([0.1, 1]), u_ref=[10, 0],
                       P_f=np.diag([1, 10, 10])).solve(X0, XF)
    hard = FlatPlanner(res, tf=4.0, R=np.diag([0.1, 1]), u_ref=[10, 0]).solve(X0, XF)
    assert soft.cost <= hard.cost + 1e-9          # the soft goal can only cost less
    assert np.max(np.abs(soft.states[:, -1] - XF)) < 0.5
    # a terminal cost that vanishes at the imposed final state changes nothing
    term = FlatPlanner(res, tf=4.0, R=np.diag([0.1, 1]), u_ref=[10, 0],
                       terminal_cost="(x - 40)**2 + 10*(y - 2)**2").solve(X0, XF)
    assert abs(term.cost - hard.cost) < 1e-8


def test_path_constraint_by_name_holds_on_the_fine_grid(kincar):
    _, res = kincar
    traj = FlatPlanner(res, tf=4.0, constraints={"corridor": "y <= 1.5"},
                       **KINCAR).solve(X0, [40.0, 1.0, 0.0], u0=U_END, uf=U_END)
    X, _ = traj.at(np.linspace(0, 4.0, 20001))
    assert X[1].max() <= 1.5 + 1e-9


def test_json_round_trip_gives_the_same_curve(kincar):
    car, res = kincar
    traj = FlatPlanner(res, tf=4.0, **KINCAR).solve(X0, XF, u0=U_END, uf=U_END)
    back = Trajectory.from_json(traj.to_json(), car)
    grid = np.linspace(0, 4.0, 37)
    for a, b in zip(traj.at(grid), back.at(grid)):
        assert np.max(np.abs(a - b)) < 1e-12
    assert back.interpolation == "flat"


def test_refusals_name_the_fix(kincar):
    car, res = kincar
    with pytest.raises(ModelError, match="fixed final time"):
        FlatPlanner(res, tf=None)
    with pytest.raises(ModelError, match="outputs"):
        FlatPlanner(car, tf=4.0)
    with pytest.raises(ModelError, match="equality"):
        FlatPlanner(res, tf=4.0, constraints={"lane": "y == 0"})
    with pytest.raises(ModelError, match="FlatPlanner"):
        Planner(car, tf=4.0, method="flat")
    with pytest.raises(ModelError, match="singular set"):       # a car that never moves
        FlatPlanner(res, tf=4.0).solve(X0, X0)


def test_a_bound_active_over_an_arc_holds_and_costs_little_more_than_the_nlp(kincar):
    """python-control's steering-optimal.py, approach 1 (cost to the reference, free
    final state): the steering limit is active over an arc at the start, which a
    polynomial can only hug with a back-off; it holds on the fine grid and the cost
    stays within 5 % of the NLP planner's (held inputs follow an arc exactly)."""
    car, res = kincar
    kw = dict(Q=np.diag([0.1, 10, 0.1]), R=np.diag([0.1, 1]), x_ref=[100, 2, 0],
              u_ref=[10, 0], bounds={"delta": (-0.5, 0.5)})
    flat = FlatPlanner(res, tf=10.0, **kw).solve(X0, {})
    nlp = Planner(car, N=100, tf=10.0, **kw).solve(X0, {}, guess="forward")
    _, U = flat.at(np.linspace(0, 10.0, 20001))
    assert np.abs(U[1]).max() <= 0.5 + 1e-9
    assert nlp.cost <= flat.cost <= 1.05 * nlp.cost


@pytest.mark.parametrize("seed", [7, pytest.param(11, marks=pytest.mark.thorough)])
def test_random_car_plans_are_right_or_refused(kincar, seed):
    """Random goals, horizons and limits for the car: every plan returned reaches its goal
    and holds its limits on a 20 001-point grid, and every other outcome is a SolveError
    (never another exception, never a wrong trajectory). Twelve cases (the thorough tier
    adds twelve more); the flat basis solved 8 of seed 7's and 5 of seed 11's when this
    was written -- bang-bang steering arcs are where it gives up, and the NLP planner,
    the fix it names, solves most of those -- so fewer than 4 is a regression."""
    from flatctl.errors import SolveError

    _, res = kincar
    rng = np.random.default_rng(seed)
    solved = 0
    for k in range(12):
        xf = [rng.uniform(5, 60), rng.uniform(-10, 10), rng.uniform(-1, 1)]
        tf = rng.uniform(2, 8)
        lim = {"delta": (-0.5, 0.5)} if k % 2 else {"v": (1, 20), "delta": (-0.4, 0.4)}
        try:
            traj = FlatPlanner(res, tf=tf, bounds=lim, R=np.diag([0.1, 1])).solve(X0, xf)
        except SolveError:
            continue
        solved += 1
        _, U = traj.at(np.linspace(0, tf, 20001))
        assert np.abs(traj.states[:, -1] - xf).max() < 1e-8
        assert np.abs(U[1]).max() <= lim["delta"][1] + 1e-9
        assert U[0].min() >= lim.get("v", (-np.inf,))[0] - 1e-9
    assert solved >= 4
