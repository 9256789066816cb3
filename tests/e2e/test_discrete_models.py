"""Discrete-time models x[k+1] = f(x[k], u[k]) through the stages: the model (Python and
file), simulate, plan (the minimum-energy input of a discrete LTI model against its
Gramian formula), TV-LQR (against python-control's dlqr), gains (z-plane poles, checked by
python-control with dt), coordinates, and the refusals where a stage needs a derivative."""

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.errors import InputError, ModelError, PoleError
from flatctl.flat import design_gains, flatness
from flatctl.planning import plan
from flatctl.sim import simulate

X, V, U = sp.symbols("x v u", real=True)
DT = 0.1
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[0.0], [DT]])


@pytest.fixture(scope="module")
def dint():
    """The discretized double integrator (forward Euler): x+ = x + dt v, v+ = v + dt u."""
    return fc.System.discrete("dint", [X, V], [U], {X: X + DT * V, V: V + DT * U}, dt=DT)


FILE = """
name = "dint"
kind = "discrete"
dt = 0.1
states = ["x", "v"]
inputs = ["u"]

[dynamics]
x = "x + 0.1*v"
v = "v + 0.1*u"
"""


def test_the_model_in_python_and_in_a_file(dint):
    model = fc.loads_model(FILE).system       # exact decimals: 0.1 is 1/10 there
    assert model.kind == "discrete" and model.dt == DT and model.state_names == ("x", "v")
    assert sp.simplify(model.f[0] - (X + V / 10)) == 0
    assert dint.to_json()["kind"] == "discrete" and dint.to_json()["dt"] == DT
    assert fc.unicycle().to_json()["kind"] == "continuous"
    assert sp.expand(dint.difference(X**2 + V**2) - ((X + DT * V)**2 + (V + DT * U)**2
                                                   - X**2 - V**2)) == 0
    assert "x[k+1] = " in str(dint)
    for text, match in (('kind = "sampled"\n', r"kind must be one of"),
                        ('dt = 0\nkind = "discrete"\n', r"dt must be a number of seconds > 0"),
                        ('dt = 0.5\n', r"dt is the sample time of a discrete model")):
        with pytest.raises(ModelError, match=match):
            fc.loads_model(text + FILE.replace('kind = "discrete"\ndt = 0.1\n', ""))
    with pytest.raises(ModelError, match="dt is the sample time"):
        fc.System.create("c", [X], [U], {X: U}, dt=0.1)


def test_simulate_steps_the_update(dint):
    from flatctl.compile import compile_law
    from flatctl.symbolic import FeedbackLaw
    law = compile_law(FeedbackLaw.from_mapping(dint, {"u": -X - 2 * V}), system=dint)
    res = simulate(dint, law, [1.0, 0.0], tf=2.0)
    z = np.array([1.0, 0.0])
    K = np.array([[1.0, 2.0]])
    for k in range(20):
        assert np.allclose(res.states[:, k], z, atol=1e-14, rtol=0)
        z = (A - B @ K) @ z
    assert res.time[1] == pytest.approx(DT)
    with pytest.raises(InputError, match=r"sample time dt = 0.1 s"):
        simulate(dint, law, [1.0, 0.0], tf=2.0, dt=0.05)


def test_plan_is_the_minimum_energy_input(dint):
    N = 30
    r = plan(dint, [0, 0], [1, 0], N=N)
    W = sum(np.linalg.matrix_power(A, k) @ B @ B.T @ np.linalg.matrix_power(A, k).T
            for k in range(N))
    lam = np.linalg.solve(W, np.array([1.0, 0.0]))
    u = np.array([(B.T @ np.linalg.matrix_power(A, N - 1 - k).T @ lam)[0] for k in range(N)])
    assert np.max(np.abs(r.inputs[0, :-1] - u)) < 1e-9
    assert r.cost == pytest.approx(float(u @ u), rel=1e-9)
    assert r.tf == pytest.approx(N * DT) and r.interpolation == "discrete"
    assert np.allclose(r.at(0.15)[0], r.states[:, 1])        # the sample is held
    with pytest.raises(InputError, match=r"horizon is N steps of dt = 0.1 s"):
        plan(dint, [0, 0], [1, 0], N=30, tf=2.0)
    with pytest.raises(ModelError, match="collocation"):
        plan(dint, [0, 0], [1, 0], N=30, method="collocation")


def test_tv_lqr_is_python_controls_dlqr(dint):
    import control
    from flatctl.trackers import lqr_tracker, tv_lqr_gains
    ref = plan(dint, [0, 0], [1, 0], N=30)
    _, K, _ = tv_lqr_gains(dint, ref, [10, 1], [1], frozen=True)
    Kc, _, _ = control.dlqr(A, B, np.diag([10.0, 1.0]), np.eye(1))
    assert np.max(np.abs(K - Kc)) < 1e-12
    trk = lqr_tracker(dint, ref, [10, 1], [1])
    res = simulate(dint, trk, [0.05, 0.0], tf=3.0, reference=ref)
    assert abs(res.states[0, -1] - 1.0) < 0.02


def test_gains_are_z_plane_poles(dint):
    import control
    d = design_gains([0.5, 0.8], dt=DT)
    assert d.statespace.dt == DT and d.gains == ((0.4, -1.3),)   # (z-.5)(z-.8) = z^2-1.3z+.4
    assert sorted(p.real for p in control.poles(d.statespace)) == pytest.approx([0.5, 0.8])
    with pytest.raises(PoleError, match=r"\|z\| = 1.2 >= 1"):
        design_gains([1.2, 0.5], dt=DT)


def test_coordinates_of_a_discrete_model(dint):
    z, w = sp.symbols("z w", real=True)
    new = fc.change_coordinates(dint, ["z", "w"], {"z": 2 * X, "w": V}, {"x": z / 2, "v": w})
    assert new.kind == "discrete" and new.dt == DT
    assert sp.simplify(new.f[0] - (z + 2 * DT * w)) == 0


def test_stages_that_need_a_derivative_refuse(dint):
    with pytest.raises(ModelError, match=r"flatness .* needs a time derivative.*discrete-time"):
        flatness(dint, ["x"])
    with pytest.raises(ModelError, match=r"time_derivative\(\) needs a time derivative"):
        dint.time_derivative(X**2)


# ---------------------------------------------------------------- verify: Delta V
R = sp.Rational
Y = sp.Symbol("y", real=True)


@pytest.mark.parametrize("name, update, V, status, verdict, asymptotic", [
    # x+ = x/2: Delta V = -3/4 x^2 (negative definite)
    ("halving", {X: X / 2}, X**2, "proven", "negative definite", True),
    # Elaydi, Introduction to Difference Equations, sec. 4.5: x+ = y/(1+x^2),
    # y+ = x/(1+y^2), V = x^2 + y^2: Delta V <= 0, the origin stable
    ("elaydi", {X: Y / (1 + X**2), Y: X / (1 + Y**2)}, X**2 + Y**2, "proven",
     "negative semidefinite", None),
    # a rotation by an angle with cos = 3/5: V conserved, stable, not attracting
    ("rotation", {X: R(3, 5) * X - R(4, 5) * Y, Y: R(4, 5) * X + R(3, 5) * Y}, X**2 + Y**2,
     "proven", "identically zero", None),
    # x+ = 1.1 x grows: Delta V = 0.21 x^2 > 0, refuted
    ("growth", {X: R(11, 10) * X}, X**2, "refuted", "indefinite", None),
    # x+ = x + 1: the origin is not a fixed point
    ("shift", {X: X + 1}, X**2, "refuted", "unknown", None),
])
def test_verify_uses_the_one_step_difference(name, update, V, status, verdict, asymptotic):
    from flatctl.verify import verify_lyapunov
    states = [s for s in (X, Y) if s in update]
    sys = fc.System.discrete(name, states, [], update)
    res = verify_lyapunov(sys, V)
    assert res.status == status and res.verdict.value == verdict
    assert res.asymptotically_stable is asymptotic
    delta = V.xreplace(update) - V
    assert sp.simplify(res.vdot_raw - delta) == 0          # Delta V, not a derivative


def test_verify_a_discrete_lyapunov_equation_against_python_control():
    import control
    from flatctl.verify import verify_lyapunov
    A = sp.Matrix([[R(1, 2), R(1, 5)], [R(-1, 10), R(4, 5)]])
    P = sp.Matrix(2, 2, sp.symbols("p0:4"))
    P = P.subs(sp.solve(list(A.T * P * A - P + sp.eye(2)), list(P)))
    assert np.max(np.abs(np.array(P.tolist(), dtype=float)
                         - control.dlyap(np.array(A.T.tolist(), dtype=float), np.eye(2)))) < 1e-12
    z = sp.Matrix([X, Y])
    sys = fc.System.discrete("linear", [X, Y], [], list(A * z))
    res = verify_lyapunov(sys, sp.expand((z.T * P * z)[0]))
    assert res.status == "proven" and res.asymptotically_stable is True
    assert sp.simplify(res.vdot + X**2 + Y**2) == 0          # A'PA - P = -I


def test_verify_cli_on_a_discrete_file_keeps_the_keys(tmp_path, capsys):
    import json

    from flatctl.cli import main
    path = tmp_path / "halving.toml"
    path.write_text('name = "halving"\nkind = "discrete"\nstates = ["x"]\ninputs = []\n'
                    '[dynamics]\nx = "x/2"\n[lyapunov]\nV = "x**2"\n')
    cont = tmp_path / "decay.toml"
    cont.write_text('name = "decay"\nstates = ["x"]\ninputs = []\n[dynamics]\nx = "-x"\n'
                    '[lyapunov]\nV = "x**2"\n')
    assert main(["verify", str(path), "--json"]) == 0
    discrete = json.loads(capsys.readouterr().out)
    assert main(["verify", str(cont), "--json"]) == 0
    continuous = json.loads(capsys.readouterr().out)
    assert set(discrete) == set(continuous)
    assert discrete["vdot"] == "-3*x**2/4" and discrete["verdict"] == "negative definite"


def test_declared_sets_and_regions_of_a_discrete_model_stay_honest():
    from flatctl.verify import estimate_region, verify_lyapunov
    sys = fc.System.discrete("halving-pos", [X], [], {X: X / 2})
    res = verify_lyapunov(sys, X**2, domain=[X >= 0])     # x_eq on the set's boundary
    assert res.status == "unknown" and res.invariant_set_shown is None
    with pytest.raises(ModelError, match="jump from the component"):
        estimate_region(sys, X**2)


def test_to_control_of_a_discrete_model_is_discrete(dint):
    import control
    pc = fc.to_control(dint)
    assert pc.dt == DT and control.isdtime(pc)
    assert np.allclose(pc.updfcn(0, [1.0, 2.0], [3.0], {}), [1.2, 2.3])


@pytest.mark.parametrize("law", ["lqr", "mpc"])
def test_the_trackers_follow_a_discrete_plan_from_the_command_line(tmp_path, capsys, law):
    import json

    from flatctl.cli import main
    path = tmp_path / "dint.toml"
    path.write_text(FILE + '\n[plan]\nx0 = [0, 0]\nxf = [1, 0]\nN = 30\n')
    assert main(["simulate", str(path), "--law", law, "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["steps"] == 30 and doc["converged"] is True
    assert doc["final_position_error"] < 1e-9 and doc.get("fallbacks", 0) == 0
    # the step is the model's: another --dt is refused, with the fix
    assert main(["simulate", str(path), "--law", law, "--dt", "0.05"]) == 2
    assert "discrete-time model" in capsys.readouterr().err
