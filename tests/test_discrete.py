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
