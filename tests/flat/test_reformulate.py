"""Flatness through non-affine inputs (flatctl.flat._reformulate): the steering-angle car
of python-control's examples/kincar-flatsys.py as written, against its hand-written flat
maps; the same car with the speed as a state; an actuator nonlinearity; refusals."""

import numpy as np
import pytest
import sympy as sp
from scipy.integrate import solve_ivp

import flatctl as fc
from flatctl.errors import NotFlatError
from flatctl.flat import flatness
from flatctl.flat._reformulate import substitute_inputs

X, Y, TH, V, D, A, U = sp.symbols("x y theta v delta a u", real=True)
B = sp.Symbol("b", positive=True)
WHEELBASE = 3.0


def kincar():
    """kincar-flatsys.py's vehicle_update: inputs (v, delta), theta' = v tan(delta) / b."""
    return fc.System.create("kincar", [X, Y, TH], [V, D], {
        X: V * sp.cos(TH), Y: V * sp.sin(TH), TH: V / B * sp.tan(D)},
        parameters=[B], positive=["b"])


# python-control's examples/kincar-flatsys.py, its two maps as the example writes them
def pc_forward(x, u, b=WHEELBASE):
    z = [np.zeros(3), np.zeros(3)]
    z[0][0], z[1][0] = x[0], x[1]
    z[0][1], z[1][1] = u[0] * np.cos(x[2]), u[0] * np.sin(x[2])
    thdot = (u[0] / b) * np.tan(u[1])
    z[0][2], z[1][2] = -u[0] * thdot * np.sin(x[2]), u[0] * thdot * np.cos(x[2])
    return z


def pc_reverse(z, b=WHEELBASE):
    th = np.arctan2(z[1][1], z[0][1])
    v = z[0][1] * np.cos(th) + z[1][1] * np.sin(th)
    thdot_v = z[1][2] * np.cos(th) - z[0][2] * np.sin(th)
    return np.array([z[0][0], z[1][0], th]), np.array([v, np.arctan2(thdot_v, v**2 / b)])


@pytest.fixture(scope="module")
def car_flat():
    return flatness(kincar(), ["x", "y"])


def test_the_car_as_written_is_substituted_and_extended(car_flat):
    how = car_flat.reformulation
    (sub,) = how.substitutions
    assert sub.input == D and sp.simplify(sub.forward - sp.tan(D) / B) == 0
    assert sp.simplify(sub.inverse - sp.atan(B * sub.new)) == 0
    assert how.extended == ("v",)
    assert car_flat.system.state_names == ("x", "y", "theta", "v")
    assert car_flat.system.input_names == ("a", "w_delta")
    # J of the analysed car, det J = v^2: singular at v = 0, and the map's edge cos(delta) = 0
    w = sub.new
    assert sp.simplify(car_flat.J - sp.Matrix([[sp.cos(TH), -V**2 * sp.sin(TH)],
                                               [sp.sin(TH), V**2 * sp.cos(TH)]])) == sp.zeros(2)
    assert car_flat.singular_set == sp.Or(sp.Eq(V, 0), sp.Eq(sp.cos(D), 0))
    # the inputs as written, in the flat outputs: v = |z'|, delta = atan(b * curvature)
    xd, yd, xdd, ydd = sp.symbols("xd yd xdd ydd", real=True)
    written = {u.name: e for u, e in car_flat.written_inputs().items()}
    names = {s.name: s for s in car_flat.parametrization.flat_order}
    swap = {names[n]: s for n, s in (("xd", xd), ("yd", yd), ("xdd", xdd), ("ydd", ydd))}
    assert sp.simplify(written["v"].xreplace(swap) - sp.sqrt(xd**2 + yd**2)) == 0
    curvature = (xd * ydd - xdd * yd) / (xd**2 + yd**2) ** sp.Rational(3, 2)
    assert sp.simplify(written["delta"].xreplace(swap) - sp.atan(B * curvature)) == 0
    assert w not in written["delta"].free_symbols


def test_to_control_equals_the_hand_written_maps(car_flat):
    fsys = car_flat.to_control(params={"b": WHEELBASE})
    assert fsys.state_labels == ["x", "y", "theta"] and fsys.input_labels == ["v", "delta"]
    rng = np.random.default_rng(7)
    worst = 0.0
    for _ in range(300):
        x = rng.uniform(-5, 5, 3)
        u = np.array([rng.uniform(0.3, 15.0), rng.uniform(-1.3, 1.3)])
        for mine, theirs in zip(fsys.forward(x, u), pc_forward(x, u)):
            worst = max(worst, np.max(np.abs(mine - theirs) / (1 + np.abs(theirs))))
        z = pc_forward(x, u)
        for mine, theirs in zip(fsys.reverse(z), pc_reverse(z)):
            worst = max(worst, np.max(np.abs(mine - theirs)))
    assert worst < 1e-12


def test_point_to_point_on_the_derived_car_reaches_the_goal(car_flat):
    import control.flatsys as cfs
    fsys = car_flat.to_control(params={"b": WHEELBASE})
    x0, u0, xf, uf, T = [0.0, -2.0, 0.0], [10.0, 0.0], [40.0, 2.0, 0.0], [10.0, 0.0], 4.0
    traj = cfs.point_to_point(fsys, T, x0, u0, xf, uf, basis=cfs.PolyFamily(6))
    t = np.linspace(0.0, T, 401)
    xd, ud = traj.eval(t)
    sol = solve_ivp(lambda s, z: fsys.updfcn(s, z, [np.interp(s, t, ud[0]),
                                                    np.interp(s, t, ud[1])]),
                    (0.0, T), x0, t_eval=t, rtol=1e-10, atol=1e-10)
    assert np.max(np.abs(xd[:, -1] - xf)) < 1e-9
    assert np.max(np.abs(sol.y - xd)) < 2e-3     # linear input interpolation between 401 points
    # and it is python-control's own result on its hand-written maps
    ref = cfs.FlatSystem(lambda x, u, params=None: pc_forward(x, u),
                         lambda z, params=None: pc_reverse(z), fsys.updfcn, inputs=2,
                         outputs=2, states=3)
    theirs = cfs.point_to_point(ref, T, x0, u0, xf, uf, basis=cfs.PolyFamily(6))
    assert np.max(np.abs(theirs.eval(t)[0] - xd)) < 1e-9
    assert np.max(np.abs(theirs.eval(t)[1] - ud)) < 1e-9


def test_the_car_with_speed_as_a_state_is_substituted_only():
    car = fc.System.create("kincar-acc", [X, Y, TH, V], [A, D], {
        X: V * sp.cos(TH), Y: V * sp.sin(TH), TH: V / B * sp.tan(D), V: A},
        parameters=[B], positive=["b"])
    res = flatness(car, ["x", "y"])
    assert res.reformulation.extended == () and len(res.reformulation.substitutions) == 1
    assert res.det == V**2 and res.orders == (2, 2)
    fsys = res.to_control(params={"b": WHEELBASE})
    x, u = np.array([1.0, 2.0, 0.3, 4.0]), np.array([0.5, 0.2])
    back_x, back_u = fsys.reverse(fsys.forward(x, u))
    assert np.allclose(back_x, x, atol=1e-12) and np.allclose(back_u, u, atol=1e-12)


def test_an_actuator_nonlinearity_and_its_range():
    xx, vv = sp.symbols("x v", real=True)
    k = sp.Symbol("k", positive=True)
    sys = fc.System.create("soft-actuator", [xx, vv], [U], {xx: vv, vv: k * sp.atan(U)},
                           parameters=[k], positive=["k"])
    res = flatness(sys, ["x"])
    (sub,) = res.reformulation.substitutions
    assert sp.simplify(sub.inverse - sp.tan(sub.new / k)) == 0
    # the new input must stay inside k * (-pi/2, pi/2): its edge is in the singular set
    assert res.singular_set == sp.Eq(sp.cos(sub.new / k), 0)
    xdd = res.parametrization.flat_order[-1]
    assert sp.simplify(res.written_inputs()[U] - sp.tan(xdd / k)) == 0
    assert "Interval.open(-pi*k/2, pi*k/2)" in sub.domain


def test_refusals_name_the_maps():
    xx, vv = sp.symbols("x v", real=True)
    two = fc.System.create("two-maps", [xx, vv], [U], {xx: sp.sin(U), vv: sp.cos(U)})
    with pytest.raises(NotFlatError, match=r"cos\(u\), sin\(u\): not one map"):
        substitute_inputs(two)
    even = fc.System.create("even", [xx], [U], {xx: U**2})
    with pytest.raises(NotFlatError, match=r"u\*\*2 has no single real inverse"):
        substitute_inputs(even)
    # the model as written: the old refusal, unchanged
    with pytest.raises(NotFlatError, match=r"not affine in the inputs \['delta'\]"):
        flatness(fc.System.create("kincar-acc", [X, Y, TH, V], [A, D], {
            X: V * sp.cos(TH), Y: V * sp.sin(TH), TH: V / B * sp.tan(D), V: A},
            parameters=[B], positive=["b"]), ["x", "y"], reformulate=False)


def test_a_tracker_for_a_reformulated_model_is_refused(car_flat):
    from flatctl.laws import tracking_law
    with pytest.raises(NotFlatError, match=r"reformulating it \(delta -> w_delta.*v extended"):
        tracking_law(car_flat)


def test_cli_flatness_of_the_car_file(tmp_path, capsys):
    import json

    from flatctl.cli import main
    path = tmp_path / "kincar.toml"
    path.write_text('name = "kincar"\nstates = ["x", "y", "theta"]\ninputs = ["v", "delta"]\n'
                    'parameters = ["b"]\npositive = ["b"]\n[dynamics]\nx = "v*cos(theta)"\n'
                    'y = "v*sin(theta)"\ntheta = "v*tan(delta)/b"\n[flatness]\n'
                    'outputs = ["x", "y"]\n')
    assert main(["flatness", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["reformulation"]["substitutions"][0]["map"] == "w_delta = tan(delta)/b"
    assert data["reformulation"]["extended"] == ["v"]
    assert data["written_inputs"]["delta"].startswith("atan(b*")
    assert main(["flatness", str(path), "--as-written"]) == 2
    err = capsys.readouterr().err
    assert "Extending 'v'" in err and "not affine in the inputs ['delta']" in err
    assert "reformulate=True" in err
