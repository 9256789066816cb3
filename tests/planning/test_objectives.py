"""Costs and constraints as users write them (flatctl.symbolic._objectives, the planner's
NLP terms): each kind against a hand-solved case, the model file's [plan] keys, the CLI,
refusals, inputs at the ends and the RK4 substeps chosen from the integration error."""

import json

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.errors import InputError, ModelError, SolveError
from flatctl.planning import Planner, constraint_margins, plan

XS, US, X1, X2, U1, U2 = sp.symbols("x u x1 x2 u1 u2", real=True)


@pytest.fixture(scope="module")
def integrator():
    return fc.System.create("integrator", [XS], [US], {XS: US})


@pytest.fixture(scope="module")
def pair():
    return fc.System.create("pair", [X1, X2], [U1, U2], {X1: U1, X2: U2})


# ---------------------------------------------------------------- costs, hand-solved
def test_state_cost_to_a_reference_is_the_riccati_value(integrator):
    # min int_0^T (x - 1)^2 + u^2, x' = u, x(0) = 0, x(T) free: p' = p^2 - 1, p(T) = 0,
    # p = tanh(T - t), cost = p(0) (x0 - 1)^2 = tanh(T); held inputs converge to it
    for N, tol in ((20, 1e-3), (80, 5e-5)):
        r = plan(integrator, [0], {}, tf=2.0, N=N, cost="(x - 1)**2 + u**2")
        assert abs(r.cost - np.tanh(2.0)) < tol and r.cost >= np.tanh(2.0) - 1e-9
    short = plan(integrator, [0], {}, tf=2.0, N=80, Q=[1], R=[1], x_ref=[1])
    assert abs(short.cost - np.tanh(2.0)) < 5e-5      # the quadratic shorthand, the same


def test_time_in_the_running_cost(integrator):
    # min int_0^1 (u - t)^2 with u held on N intervals: u_k = the interval's mean time,
    # cost N h^3 / 12 exactly (Simpson is exact on this quadratic)
    N = 20
    r = plan(integrator, [0], {}, tf=1.0, N=N, cost="(u - t)**2")
    assert abs(r.cost - N * (1 / N) ** 3 / 12) < 1e-10
    assert abs(r.states[0, -1] - 0.5) < 1e-9


def test_terminal_cost_in_tf(integrator):
    # free tf, x' = u from 0 to 1: int u^2 = 1/T, plus T^2 at tf: T = 2^(-1/3)
    r = plan(integrator, [0], [1], N=20, cost="u**2", terminal_cost="tf**2",
             time_weight=1e-12)
    T = 0.5 ** (1 / 3)
    assert abs(r.tf - T) < 1e-6 and abs(r.cost - (1 / T + T**2)) < 1e-6


def test_terminal_constraint_on_tf(integrator):
    # free tf, int u^2 + tf from 0 to 1: 1/T + T, optimum T = 1; tf >= 1.5 makes it 1.5
    r = plan(integrator, [0], [1], N=20, terminal_constraints={"late": "tf >= 1.5"})
    assert abs(r.tf - 1.5) < 1e-7 and abs(r.cost - (1 / 1.5 + 1.5)) < 1e-7


def test_soft_final_state(integrator, pair):
    # int u^2 + P (x(1) - 1)^2, P = 1: u = 1/2, x(1) = 1/2, cost 1/2
    r = plan(integrator, [0], [1], tf=1.0, N=10, P_f=[[1]])
    assert abs(r.cost - 0.5) < 1e-9 and abs(r.states[0, -1] - 0.5) < 1e-9
    # one state soft (weight 1), the other exact: 1 (x1) + 1/2 (x2)
    r = plan(pair, [0, 0], [1, 1], tf=1.0, N=10, xf_weight={"x2": 1.0})
    assert abs(r.cost - 1.5) < 1e-9 and np.allclose(r.states[:, -1], [1.0, 0.5], atol=1e-9)


# ---------------------------------------------------------------- constraints
def test_path_constraint_on_the_state(integrator):
    # min int_0^2 (u - 1)^2 s.t. x <= 1: by Jensen u = 1/2 (cost 1/2), x(2) = 1 active
    planner = Planner(integrator, tf=2.0, N=40, cost="(u - 1)**2",
                      constraints={"cap": "x <= 1"})
    r = planner.solve([0], {})
    assert abs(r.cost - 0.5) < 1e-7 and abs(r.states[0, -1] - 1.0) < 1e-7
    assert constraint_margins(r)["cap"] <= 1e-7


def test_equality_path_constraint_and_terminal_constraint(integrator, pair):
    r = plan(pair, [0, 0], {"x1": 1}, tf=1.0, N=20, constraints={"same": "x1 == x2"})
    assert abs(r.cost - 2.0) < 1e-9 and np.allclose(r.states[0], r.states[1], atol=1e-9)
    r = plan(integrator, [0], {}, tf=1.0, N=20, cost="(u-1)**2",
             terminal_constraints={"end": "x >= 1.5"})
    assert abs(r.cost - 0.25) < 1e-7 and abs(r.states[0, -1] - 1.5) < 1e-7


def test_final_state_in_a_box(integrator):
    r = plan(integrator, [0], {}, tf=1.0, N=20, cost="(u-1)**2", xf_bounds={"x": (0.3, 0.5)})
    assert abs(r.cost - 0.25) < 1e-7 and abs(r.states[0, -1] - 0.5) < 1e-7


def test_input_constraint_is_held_per_interval(pair):
    # pointwise min (u1 - 2)^2 + (u2 - 2)^2 s.t. u1 + u2 <= 1: u = (1/2, 1/2), 4.5 per second
    r = plan(pair, [0, 0], {}, tf=1.0, N=8, cost="(u1 - 2)**2 + (u2 - 2)**2",
             constraints={"budget": "u1 + u2 <= 1"})
    assert abs(r.cost - 4.5) < 1e-7 and np.allclose(r.inputs, 0.5, atol=1e-7)
    assert abs(constraint_margins(r)["budget"]) <= 1e-7     # active, not exceeded


def test_obstacles_are_named_constraints():
    uni = fc.unicycle()
    r = plan(uni, [0, 0, 0], [4, 0, 0], N=40, tf=10.0, bounds={"v": (-1, 1), "omega": (-1, 1)},
             obstacles=[(2.0, 0.2, 0.5)])
    assert [c.name for c in r.problem.constraints] == []     # obstacles keep their own key
    x, y = r.states[0], r.states[1]
    assert np.min(np.hypot(x - 2.0, y - 0.2)) >= 0.5 + 0.01 - 1e-7


def test_infeasible_names_the_violated_constraint(integrator):
    with pytest.raises(SolveError) as info:
        plan(integrator, [0], [2], tf=1.0, N=10, bounds={"u": (-1, 1)},
             constraints={"cap": "x <= 3"})
    msg = str(info.value)
    assert "violated:" in msg and "x(tf)" in msg
    assert "bound u" in msg            # active or violated at the best iterate
    assert info.value.stats["violated"]


def test_a_start_that_violates_a_constraint_is_refused_first(integrator):
    with pytest.raises(InputError, match=r"start x0 violates the path constraint 'floor'"):
        plan(integrator, [0], [1], tf=1.0, constraints={"floor": "x >= 0.2"})


# ---------------------------------------------------------------- refusals
@pytest.mark.parametrize("kwargs, match", [
    ({"cost": "x**2 + w"}, r"cost: unknown name: 'w'"),
    ({"cost": "x**2", "R": [1]}, r"R weighs the default"),
    ({"cost": "x**2", "Q": [1]}, r"not both"),
    ({"Q": [[1, 2], [2, 1]]}, r"must be a finite 1x1"),
    ({"Q": [-1]}, r"positive semidefinite"),
    ({"terminal_cost": "u**2"}, r"terminal_cost: unknown name: 'u'"),
    ({"constraints": {"c": "x < "}}, r"constraint 'c'"),
    ({"constraints": {"bad name": "x <= 1"}}, r"must be a word"),
    ({"constraints": {"c": "1 <= 2"}}, r"compares constants only"),
    ({"constraints": {"c": "t <= 2"}}, r"does not involve the trajectory"),
    ({"xf_weight": {"x": -1.0}}, r"must be > 0"),
    ({"xf_bounds": {"u": (0, 1)}}, r"final states only"),
    ({"x_ref": {"nope": 1.0}, "Q": [1]}, r"x_ref names \['nope'\]"),
])
def test_bad_costs_and_constraints_are_named(integrator, kwargs, match):
    with pytest.raises((ModelError, InputError), match=match):
        Planner(integrator, tf=1.0, N=5, **kwargs)


def test_text_is_never_evaluated(integrator):
    with pytest.raises(ModelError):
        Planner(integrator, tf=1.0, N=5, cost="__import__('os').system('true')")


# ---------------------------------------------------------------- ends and accuracy
def test_inputs_at_the_ends(pair):
    r = plan(pair, [0, 0], [1, 1], tf=1.0, N=10, u0=[2.0, 0.0], uf={"u2": 3.0})
    assert np.allclose(r.inputs[:, 0], [2.0, 0.0]) and abs(r.inputs[1, -2] - 3.0) < 1e-12
    assert r.problem.u0 == {"u1": 2.0, "u2": 0.0} and r.problem.uf == {"u2": 3.0}
    with pytest.raises(InputError, match=r"u0\['u1'\] = 5.0 lies outside its bounds"):
        plan(pair, [0, 0], [1, 1], tf=1.0, N=10, bounds={"u1": (-1, 1)}, u0=[5.0, 0.0])


def test_substeps_from_the_integration_error():
    # a fast turn: one RK4 step per interval misses by ~1e-4; the planner raises the
    # substeps until its estimate is under 1e-6, and re-integration agrees
    from scipy.integrate import solve_ivp
    uni = fc.unicycle()
    planner = Planner(uni, tf=2.0, N=10, cost="0.01*(v**2 + omega**2) + 50*(y - 1)**2")
    r = planner.solve([0, 0, 0.8], {})
    assert r.substeps > 1 and r.stats["integration_error"] <= 1e-6
    assert r.stats["coarse_integration_error"] > 1e-6
    x = np.array([0.0, 0.0, 0.8])
    for k in range(r.N):
        u = r.inputs[:, k]
        x = solve_ivp(lambda t, s, u=u: [u[0] * np.cos(s[2]), u[0] * np.sin(s[2]), u[1]],
                      (0, r.time[k + 1] - r.time[k]), x, rtol=1e-12, atol=1e-12).y[:, -1]
    assert np.max(np.abs(x - r.states[:, -1])) <= 1e-6
    fixed = Planner(uni, tf=2.0, N=10, cost="0.01*(v**2 + omega**2) + 50*(y - 1)**2", substeps=1)
    assert fixed.solve([0, 0, 0.8], {}).substeps == 1
    doc = r.to_json()
    assert doc["substeps"] == r.substeps
    back = fc.Trajectory.from_json(doc, uni)
    assert back.substeps == r.substeps and np.allclose(back.at(0.37)[0], r.at(0.37)[0])


# ---------------------------------------------------------------- model files, CLI
FILE = """
name = "corridor-unicycle"
states = ["x", "y", "theta"]
inputs = ["v", "omega"]

[dynamics]
x = "v*cos(theta)"
y = "v*sin(theta)"
theta = "omega"

[plan]
x0 = [0, 0, 0]
xf = {x = 4, y = 0}
tf = 10
N = 40
cost = "(v - 0.5)**2 + omega**2 + 0.1*theta**2"
terminal_cost = "10*theta**2"
bounds = {v = [-1, 1], omega = [-1, 1]}
xf_weight = {y = 100}

[plan.constraints]
corridor = "y <= 0.5"
"""


def test_model_file_plan_keys(tmp_path, capsys):
    from flatctl.cli import main
    model = fc.loads_model(FILE)
    spec = model.plan
    assert spec.objectives()["constraints"] == {"corridor": "y <= 0.5"}
    assert spec.objectives()["xf_weight"] == {"y": 100.0}
    path = tmp_path / "corridor.toml"
    path.write_text(FILE)
    assert main(["plan", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["problem"]["cost"].startswith("omega**2")
    assert data["problem"]["constraints"][0]["name"] == "corridor"
    assert data["constraint_margins"]["corridor"] <= 1e-6
    direct = plan(model.system, [0, 0, 0], {"x": 4, "y": 0}, tf=10, N=40,
                  bounds={"v": (-1, 1), "omega": (-1, 1)}, **spec.objectives())
    assert abs(direct.cost - data["cost"]) < 1e-9


BARE = FILE[:FILE.index("cost =")]


@pytest.mark.parametrize("line, match", [
    ('cost = 3', r"\[plan\].cost must be an expression in quotes"),
    ('cost = "x**2 + nope"', r"nope"),
    ('Q = [1, -1, 0]', r"positive semidefinite"),
    ('xf_weight = {q = 1}', r"xf_weight must be a table state = weight"),
    ('xf_bounds = {v = [0, 1]}', r"final states only"),
    ('costs = "x"', r"unknown key\(s\) \['costs'\] \(did you mean 'cost'\?\)"),
])
def test_model_file_plan_refusals(line, match):
    with pytest.raises(ModelError, match=match):
        fc.loads_model(BARE + line + "\n")
