"""The other tracking families of section 3.1: time-varying LQR and nonlinear MPC.

Checked three ways where it applies: against independent computations (a numpy Riccati
recursion, python-control's dlqr, SciPy's QP-free reasoning by first-order expansion),
against each other (MPC with loose bounds = TV-LQR to first order; RTI -> SQP), and C
against Python (the generated C of both trackers, built and run here).
"""

from __future__ import annotations

import itertools
import json
import math
import subprocess

import numpy as np
import pytest

import flatctl as fc
from flatctl.codegen import generate_c, verify_c
from flatctl.codegen import find_compiler
from flatctl.trackers import lqr_tracker, mpc_tracker, tv_lqr_gains
from flatctl.trackers.lqr import riccati_gains
from flatctl.trackers.mpc import EXIT_MU, MU_TOL, POLISH_ROUNDS, RES_TOL, STAT_TOL
from flatctl.errors import InputError, ModelError
from flatctl.planning import plan
from flatctl.sim import compare_trackers, simulate
from flatctl.symbolic import loads_model

#: The issue's problem: weights, bounds, sample time, noise of the course.
Q, R = [10.0, 10.0, 1.0, 1.0], [1.0, 1.0]
BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
DT, NOISE = 0.1, math.sqrt(0.2)
#: Loose bounds: never active near the reference (the barrier's pull on u is ~1e-10).
LOOSE = {"a": (-50.0, 50.0), "omega": (-50.0, 50.0)}
#: First order: the offset of the state, and the tolerance on (u - u_d) / EPS against
#: -K delta (second-order terms are O(EPS) relative).
EPS, FIRST_ORDER_RTOL = 1e-4, 2e-3

needs_cc = pytest.mark.skipif(find_compiler() is None, reason="no C compiler on this machine")

PENDULUM = """
name = "torque-pendulum"
states = ["th", "om"]
inputs = ["tau"]
positive = ["g", "b"]

[parameters]
g = 9.81
b = 0.2

[units]
th = "rad"
om = "rad/s"
tau = "1/s^2"

[dynamics]
th = "om"
om = "-g*sin(th) - b*om + tau"

[plan]
x0 = [0, 0]
xf = {th = 1.5, om = 0}
bounds = {tau = [-12, 12]}
N = 40
tf = 3.0
"""


@pytest.fixture(scope="module")
def course():
    return fc.course_reference()


@pytest.fixture(scope="module")
def pendulum():
    model = loads_model(PENDULUM)
    params = {k: float(v) for k, v in model.parameter_values().items()}
    spec = model.plan
    traj = plan(model.system, dict(spec.x0), dict(spec.xf), bounds=dict(spec.bounds),
                N=spec.N, tf=spec.tf, params=params)
    return model.system, traj, params


# ---------------------------------------------------------------- TV-LQR
def test_gains_match_an_independent_recursion_and_dlqr(eu, course):
    times, K, P = tv_lqr_gains(eu, course, Q, R, dt=DT)
    assert times.size == 182 and K.shape == (182, 2, 4) and P.shape == (182, 4, 4)
    A, B = fc.trackers.discrete_jacobians(eu, *course.at(times), DT)
    Qm, Rm = np.diag(Q), np.diag(R)
    Pk, worst = Qm, 0.0
    for k in range(times.size - 2, -1, -1):       # numpy, step by step
        Kk = np.linalg.solve(Rm + B[k].T @ Pk @ B[k], B[k].T @ Pk @ A[k])
        Pk = Qm + A[k].T @ Pk @ (A[k] - B[k] @ Kk)
        worst = max(worst, float(np.abs(Kk - K[k]).max()))
    assert worst < 1e-10
    control = pytest.importorskip("control")
    _, Kf, _ = tv_lqr_gains(eu, course, Q, R, dt=DT, frozen=True)
    Kd, _, _ = control.dlqr(A[40], B[40], Qm, Rm)
    assert np.abs(Kf[40] - Kd).max() < 1e-8


def test_finite_differences_confirm_the_jacobians(eu, course):
    x, u = course.at(3.0)
    A, B = fc.trackers.discrete_jacobians(eu, x.reshape(-1, 1), u.reshape(-1, 1), DT)
    step = fc.compile.rk4_function(eu)
    f = lambda x, u: np.asarray(step(x, u, [], DT)).ravel()
    h = 1e-6
    Afd = np.column_stack([(f(x + h * e, u) - f(x - h * e, u)) / (2 * h) for e in np.eye(4)])
    Bfd = np.column_stack([(f(x, u + h * e) - f(x, u - h * e)) / (2 * h) for e in np.eye(2)])
    assert np.abs(Afd - A[0]).max() < 1e-8 and np.abs(Bfd - B[0]).max() < 1e-8


def test_lqr_on_the_reference_commands_the_reference_input(eu, course):
    trk = lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS)
    rows = trk.reference_rows(None, trk.times)
    assert rows.shape == (182, 4 + 2 + 8)
    for k in (0, 50, 120):
        u_d = np.clip(rows[k, 4:6], [-0.5, -1.0], [0.5, 1.0])
        assert np.allclose(trk(rows[k, :4], rows[k]), u_d)


def test_riccati_gains_converge_to_the_dare_far_from_the_end():
    A = np.array([[[1.0, 0.1], [0.0, 1.0]]] * 300)
    B = np.array([[[0.0], [0.1]]] * 300)
    K, _ = riccati_gains(A, B, np.eye(2), np.eye(1), np.eye(2))
    # far from the end the recursion has converged to the DARE's gain
    Kd, _ = fc.trackers.lqr.dare_gains(A[:1], B[:1], np.eye(2), np.eye(1))
    assert np.abs(K[0] - Kd[0]).max() < 1e-9


def test_frozen_gains_refuse_an_uncontrollable_point(eu):
    stop = fc.Trajectory(eu, [0.0, 1.0], np.zeros((4, 2)), np.zeros((2, 2)))
    with pytest.raises(ModelError, match="stabilizable"):
        tv_lqr_gains(eu, stop, Q, R, dt=0.5, frozen=True)


# ---------------------------------------------------------------- MPC vs TV-LQR
def _consistent(sys, traj, dt):
    """The reference resampled so that x_k+1 = F(x_k, u_k) exactly on the dt grid (the
    course plan switches its inputs between the samples)."""
    times = fc.trackers.sample_times(traj, dt)
    U = traj.at(times)[1]
    step = fc.compile.rk4_function(sys)
    X = [traj.states[:, 0]]
    for k in range(times.size - 1):
        X.append(np.asarray(step(X[-1], U[:, k], [], dt)).ravel())
    return fc.Trajectory(sys, times, np.array(X).T, U)


def test_mpc_with_loose_bounds_is_the_tv_lqr_to_first_order(eu, course):
    ref = _consistent(eu, course, DT)
    lqr = lqr_tracker(eu, ref, Q, R, dt=DT, backend="vm")
    mpc = mpc_tracker(eu, ref, Q, R, N=20, dt=DT, bounds=LOOSE, backend="vm")
    L, M = lqr.reference_rows(None, lqr.times), mpc.reference_rows(None, lqr.times)
    rng = np.random.default_rng(3)
    for k in (0, 40, 100):
        mpc.reset()
        on = mpc.step(L[k, :4], M[k], DT)
        assert np.abs(on - L[k, 4:6]).max() < 1e-6      # on the reference: u = u_d
        delta = rng.normal(size=4)
        mpc.reset()
        du_mpc = (mpc.step(L[k, :4] + EPS * delta, M[k], DT) - on) / EPS
        assert np.allclose(du_mpc, -lqr.gains[k] @ delta, rtol=FIRST_ORDER_RTOL,
                           atol=FIRST_ORDER_RTOL)


def test_rti_iterated_converges_to_the_sqp_solution(eu, course):
    rows = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS,
                       backend="vm").reference_rows(None, [0.0, DT])
    x = rows[0, :4] + np.array([0.3, -0.3, 0.05, 0.2])     # a bound is active
    u = {}
    for n in (1, 2, 3, 4, 6, 8, 16):     # sqp_iterations=1 is the RTI step
        mpc = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS, method="sqp",
                          sqp_iterations=n, backend="vm")
        u[n] = mpc.step(x, rows[0], DT)
    gaps = [float(np.abs(u[n] - u[16]).max()) for n in (1, 2, 3, 4, 6, 8)]
    # Gauss-Newton ignores the constraints' curvature: a linear rate (~5x per iteration)
    assert gaps[0] > 1e-2 and all(b < a / 2 for a, b in itertools.pairwise(gaps))
    assert gaps[-1] < 1e-5
    # the issue's goal on the reference: along a run from x_d(0), RTI's first input is
    # within 1e-3 of the converged SQP's from the same state and warm start
    rti = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS, backend="vm")
    sqp = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS, method="sqp",
                      backend="vm")
    rows = rti.reference_rows(None, np.arange(60) * DT)
    step = fc.compile.rk4_function(eu)
    x, worst = course.states[:, 0], 0.0
    for k in range(rows.shape[0]):
        sqp.reset(rti.memory if rti.memory is not None else rti.initial_memory(rows[k]))
        u = rti.step(x, rows[k], DT)
        worst = max(worst, float(np.abs(u - sqp.step(x, rows[k], DT)).max()))
        x = np.asarray(step(x, u, [], DT)).ravel()
    assert worst < 1e-3


def _polish(S, z, ll, lu, d, rounds, act=None):
    """Polish rounds of the step (from the iterate's active set, or on from a hint)."""
    first, act = (1.0, np.zeros(S.sizes["na"])) if act is None else (0.0, act)
    for _ in range(rounds):
        zp, llp, lup, ok, act = S.polish(z, ll, lu, d, act, first)
        first = 0.0
        if float(ok):
            return (zp, llp, lup), True, act
    return (z, ll, lu), False, act


def _qp_iterations(mpc, x, row, m):
    """(u, m_next, iterations run, residual after the first) of one RTI step, from the
    solver's pieces: the loop rule of flatctl._c.IterativeStep, in Python."""
    S, n = mpc.solver, mpc.solver.sizes
    nz, nl, nh = n["nz"], n["nl"], n["nh"]
    z, ll, lu = m[:nz], m[nz:nz + nl], m[nz + nl:nz + nl + nh]
    d = S.linearize(z, x, row)
    z, ll, lu = S.start(z, ll, lu)
    mu = res = stat = np.inf
    for k in range(S.cap + 1):
        if k > 0:     # after every iteration a polish round; all of them after the last
            last = k == S.cap or (res <= RES_TOL and stat <= STAT_TOL and (
                mu <= EXIT_MU or (k >= S.iterations and mu <= MU_TOL)))
            polished, ok, act = _polish(S, z, ll, lu, d, 1)
            if not ok and last:
                polished, ok, act = _polish(S, z, ll, lu, d, POLISH_ROUNDS - 1, act)
            if ok or last:
                break
        z, ll, lu, mu, res, stat = S.iteration(z, ll, lu, d)
        mu, res, stat = float(mu), float(res), float(stat)
        if k == 0:
            first = res
    solved = mu <= MU_TOL and res <= RES_TOL and stat <= STAT_TOL
    u, m_next = S.finish(*polished, m, float(ok or solved), float(res <= RES_TOL))
    return np.asarray(u).ravel(), np.asarray(m_next).ravel(), k, first


def test_the_early_exit_stops_solved_qps_and_equals_the_fixed_count(eu, course):
    early = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS, backend="vm")
    fixed = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS, backend="vm",
                        early_exit=False)
    assert early.params["exit_mu"] == EXIT_MU and fixed.params["exit_mu"] == 0.0
    assert "at most 10" in repr(early) and "at most" not in repr(fixed)
    rows = early.reference_rows(None, np.arange(60) * DT)
    step = fc.compile.rk4_function(eu)
    noise = np.random.default_rng(2).normal(scale=NOISE, size=(60, 2))
    x, m, counts, firsts, worst = course.states[:, 0], early.initial_memory(rows[0]), [], [], 0.0
    for k in range(rows.shape[0]):
        early.reset(m)
        fixed.reset(m)
        u, m_next, its, first = _qp_iterations(early, x, rows[k], m)
        # the composed step (CasADi's conditional) runs the same iterations as the loop
        assert np.abs(early.step(x, rows[k], DT) - u).max() <= 1e-12
        assert np.abs(early.memory - m_next).max() <= 1e-9
        worst = max(worst, float(np.abs(fixed.step(x, rows[k], DT) - u).max()))
        counts.append(its)
        firsts.append(first)
        m = m_next
        x = np.asarray(step(x, u + noise[k], [], DT)).ravel()
    assert early.counters["fails"] == 0 and fixed.counters["fails"] == 0
    # solved QPs: stopping at mu <= 1e-7 instead of running all 10 (mu ~ 1e-8) left a
    # weakly active input ~mu / multiplier off (8e-5 before the polish); both are now
    # polished onto the same active set, so they agree to rounding
    assert worst < 1e-9
    # warm-started, a QP is solved in a few iterations (its polish verifies after the
    # first at most steps here), and the first one takes the full step that ends the
    # warm start's dynamics residual
    assert np.median(counts) <= 4 and max(counts) < 10
    assert np.median(counts) == 1
    assert np.mean(np.array(firsts) <= RES_TOL) > 0.9


def test_bounds_hold_under_noise_and_tracking_matches_the_issue(eu, course):
    mpc = mpc_tracker(eu, course, Q, R, N=20, dt=DT, bounds=BOUNDS, backend="vm")
    lqr = lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS)
    trackers = {"flatness": fc.FlatTracker(kp=2, kd=2, a_max=0.5, omega_max=1.0),
                "tv-lqr": lqr, "mpc": mpc, "open loop": None}
    cmp = compare_trackers(eu, course, trackers, noise_std=NOISE, seeds=(1, 2),
                           timing_repeats=1)
    doc = cmp.to_json()["trackers"]
    for name, score in doc.items():
        assert set(score) >= {"rms_error", "max_error", "final_error",
                              "input_bound_violations", "step_us_median", "step_us_p99"}
        assert score["input_bound_violations"] == 0, name
    assert doc["mpc"]["qp_fails"] == 0 and doc["mpc"]["clips"] == 0
    seed1 = {n: s["per_seed"][0]["rms_error"] for n, s in doc.items()}
    # the issue's figures (seed 1, the demo's): MPC <= 0.045 m, TV-LQR <= 0.042 m
    assert seed1["mpc"] <= 0.045 and seed1["tv-lqr"] <= 0.042
    assert seed1["flatness"] > seed1["tv-lqr"] and seed1["open loop"] > 1.0
    U = cmp.runs["mpc"].inputs
    # inside the bounds, and on them where they are active (the polish lands there)
    assert np.all(np.abs(U[0]) <= 0.5) and np.all(np.abs(U[1]) <= 1.0)
    assert np.any(np.abs(U[1]) == 1.0)
    fig = fc.plot_comparison(cmp)
    assert len(fig.axes) == 4 and fig._repr_png_()[:4] == b"\x89PNG"


def test_an_unsolved_qp_gives_the_documented_fallback(eu, course):
    # one interior-point iteration in all (max_iterations=1): the QP is not solved
    mpc = mpc_tracker(eu, course, Q, R, N=10, dt=DT, bounds={**BOUNDS, "v": (-0.5, 0.5)},
                      backend="vm", iterations=1, max_iterations=1)
    row = mpc.reference_rows(None, [0.0, DT])[0]
    m0 = mpc.initial_memory(row)
    x = row[:4] + np.array([0.0, 0.0, 0.5, 0.0])    # v = 1, 0.5 outside its bound
    mpc.reset(m0)
    u = mpc.step(x, row, DT)
    assert mpc.counters == {"status": 1, "fails": 1, "clips": 0}
    # the step was cut short of the dynamics: the previous plan's input
    assert np.array_equal(u, np.clip(m0[:2], [-0.5, -1.0], [0.5, 1.0]))
    # with the default iterations the same start is solved: the state bound is soft
    solved = mpc_tracker(eu, course, Q, R, N=10, dt=DT, bounds={**BOUNDS, "v": (-0.5, 0.5)},
                         backend="vm")
    solved.reset(m0)
    solved.step(x, row, DT)
    assert solved.counters == {"status": 0, "fails": 0, "clips": 0}


def test_mpc_refuses_what_it_cannot_do(eu, course):
    with pytest.raises(ModelError, match="method"):
        mpc_tracker(eu, course, Q, R, N=5, dt=DT, method="newton", backend="vm")
    with pytest.raises(ModelError, match="horizon"):
        mpc_tracker(eu, course, Q, R, N=0, dt=DT, backend="vm")
    with pytest.raises(ModelError, match="positive definite"):
        mpc_tracker(eu, course, Q, [1.0, 0.0], N=5, dt=DT, backend="vm")
    mpc = mpc_tracker(eu, course, Q, R, N=5, dt=DT, backend="vm")
    with pytest.raises(ModelError, match="dt"):
        simulate(eu, mpc, course.states[:, 0], tf=1.0, dt=0.05)
    row = mpc.reference_rows(None, [0.0, DT])[0]
    with pytest.raises(InputError, match=r"state\[2\] \(v\) is nan"):
        mpc.step([0.0, 0.0, math.nan, 0.0], row, DT)


# ---------------------------------------------------------------- another model
def test_a_pendulum_from_a_model_file_through_both_trackers(pendulum):
    sys, traj, params = pendulum
    B = {"tau": (-12.0, 12.0)}
    lqr = lqr_tracker(sys, traj, [10, 1], [0.1], dt=0.05, bounds=B)
    mpc = mpc_tracker(sys, traj, [10, 1], [0.1], N=10, dt=0.05, bounds=B, backend="vm")
    runs = {c.law.name: simulate(sys, c, [0.1, 0.0], tf=traj.tf, dt=0.05, params=params)
            for c in (lqr, mpc)}
    opened = simulate(sys, None, [0.1, 0.0], tf=traj.tf, dt=0.05, reference=traj,
                      params=params)
    for res in runs.values():
        assert res.error_names == ("error_th", "error_om")
        assert res.rms_error < 0.5 * opened.rms_error
        assert np.abs(res.final_error).max() < 0.05
    assert abs(runs["mpc_tracker"].rms_error - runs["lqr_tracker"].rms_error) < 5e-3


# ---------------------------------------------------------------- C equals Python
@needs_cc
def test_lqr_c_equals_python(eu, course, tmp_path):
    lqr = lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS)
    generate_c(lqr, tmp_path, "lqr")
    report = verify_c(tmp_path, "lqr", controller=lqr, n_random=2000)
    assert report.passed, report.report()
    assert report.max_mixed_error < 1e-12


@needs_cc
@pytest.mark.parametrize(("early_exit", "bounds"), [(True, {"tau": (-4, 4)}),
                                                    (False, {"tau": (-4, 4)}),
                                                    (True, {}), (True, {"om": (-3, 5)})])
def test_mpc_c_equals_python_and_its_selftest_passes(pendulum, tmp_path, early_exit, bounds):
    sys, traj, _ = pendulum
    mpc = mpc_tracker(sys, traj, [10, 1], [0.1], N=10, dt=0.05, bounds=bounds,
                      backend="vm", early_exit=early_exit)
    out = generate_c(mpc, tmp_path, "pend_mpc")
    assert out.entry_points == ("pend_mpc_step",)
    report = verify_c(tmp_path, "pend_mpc", controller=mpc, n_random=120)
    assert report.passed, report.report()
    assert report.max_mixed_error <= 1e-9
    exe = tmp_path / "selftest"
    subprocess.run([find_compiler(), "-std=c99", "-O2", "-DPEND_MPC_SELFTEST_MAIN",
                    str(tmp_path / "pend_mpc.c"), str(tmp_path / "pend_mpc_test.c"), "-lm",
                    "-o", str(exe)], check=True, capture_output=True)
    done = subprocess.run([str(exe)], capture_output=True, text=True)
    assert done.returncode == 0, done.stdout
    header = (tmp_path / "pend_mpc.h").read_text()
    assert "PEND_MPC_ERR_SOLVER 7" in header and "pend_mpc_init_from_ref" in header
    assert ("PEND_MPC_EXIT_MU 1e-07" in header) == early_exit
    assert ("break;" in (tmp_path / "pend_mpc.c").read_text()) == early_exit
    with pytest.raises(fc.CodegenError, match="double"):
        generate_c(mpc, tmp_path, "pend_f", precision="float")


@needs_cc
@pytest.mark.parametrize("bounds", [{"tau": (-4, 4)}, {}, {"om": (-3, 5)}])
def test_mpc_native_step_equals_the_vm(pendulum, bounds):
    sys, traj, _ = pendulum
    vm = mpc_tracker(sys, traj, [10, 1], [0.1], N=10, dt=0.05, bounds=bounds, backend="vm")
    # backend="c" raises when the C does not build (no silent fallback to the VM)
    c = mpc_tracker(sys, traj, [10, 1], [0.1], N=10, dt=0.05, bounds=bounds, backend="c")
    assert c.backend == "c"
    rows = vm.reference_rows(None, np.arange(20) * 0.05)
    x = np.array([0.2, 0.0])
    for k in range(15):
        u1, u2 = vm.step(x, rows[k], 0.05), c.step(x, rows[k], 0.05)
        assert np.abs(u1 - u2).max() < 1e-12
        x = x + 0.05 * np.array([x[1], -9.81 * np.sin(x[0]) + u1[0]])
    assert np.abs(vm.memory - c.memory).max() < 1e-9


# ---------------------------------------------------------------- the command line
def test_flatctl_compare_prints_the_issue_keys(capsys, tmp_path):
    from flatctl.cli import main
    figure = tmp_path / "compare.png"
    assert main(["compare", "extended-unicycle", "--json", "--plot", str(figure)]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert list(doc["trackers"]) == ["open loop", "flatness", "tv-lqr", "mpc"]
    for score in doc["trackers"].values():
        assert {"rms_error", "max_error", "final_error", "input_bound_violations",
                "step_us_median", "step_us_p99"} <= set(score)
    assert doc["trackers"]["mpc"]["rms_error"] <= 0.045
    assert doc["plot"] == "compare.png" and figure.read_bytes()[:4] == b"\x89PNG"
    assert main(["compare", "extended-unicycle", "--seeds", "0"]) == 2


def test_flatctl_compare_takes_a_model_file(capsys):
    from _support import EXAMPLES
    from flatctl.cli import main
    assert main(["compare", str(EXAMPLES / "hovercraft.toml"), "--json", "--horizon",
                 "10"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["bounds"] == {"Fx": [-1.0, 1.0], "Fy": [-1.0, 1.0]}
    # the file has [flatness] outputs (x, y): its flatness tracker runs too (kp = kd = 2)
    assert list(doc["trackers"]) == ["open loop", "flatness", "tv-lqr", "mpc"]
    for name in ("flatness", "tv-lqr", "mpc"):
        assert doc["trackers"][name]["rms_error"] < 0.5 * doc["trackers"]["open loop"][
            "rms_error"], name
    assert all(s["input_bound_violations"] == 0 for s in doc["trackers"].values())
    # --poles sets the flatness tracker's gains; a file without [flatness] refuses them
    assert main(["compare", str(EXAMPLES / "hovercraft.toml"), "--json", "--horizon", "10",
                 "--poles", "-3+3j,-3-3j"]) == 0
    fast = json.loads(capsys.readouterr().out)["trackers"]["flatness"]
    assert fast["rms_error"] < doc["trackers"]["flatness"]["rms_error"]


#: A double integrator whose plan bounds a state (the speeds) as well as the inputs.
DI2 = """
name = "di2"
states = ["x", "y", "vx", "vy"]
inputs = ["ax", "ay"]

[dynamics]
x = "vx"
y = "vy"
vx = "ax"
vy = "ay"

[plan]
x0 = [0, 0, 0, 0]
xf = [5, 3, 0, 0]
bounds = {ax = [-1, 1], ay = [-1, 1], vx = [-1, 1], vy = [-1, 1]}
N = 60
"""


#: A swing-up through a torque bound (|tau| <= 2.5) that binds for long stretches.
TPEND = """
name = "tpend"
states = ["th", "om"]
inputs = ["tau"]
positive = ["g", "l", "m", "c"]

[parameters]
g = 9.81
l = 1.0
m = 1.0
c = 0.1

[dynamics]
th = "om"
om = "-g/l*sin(th) - c*om/(m*l**2) + tau/(m*l**2)"

[plan]
x0 = [0, 0]
xf = [3.14159, 0]
bounds = {tau = [-2.5, 2.5]}
tf = 10
N = 100
"""


def test_the_cli_mpc_takes_state_bounds_and_reports_its_fallbacks(tmp_path, capsys):
    from flatctl.cli import main
    model = tmp_path / "di2.toml"
    model.write_text(DI2)
    assert main(["simulate", str(model), "--law", "mpc", "--horizon", "10", "--noise",
                 "0.2", "--seed", "1"]) == 0
    out = capsys.readouterr().out
    assert "constraints {'ax': (-1.0, 1.0), 'ay': (-1.0, 1.0), 'vx': (-1.0, 1.0), " \
           "'vy': (-1.0, 1.0)} (inputs and states" in out
    # a swing-up whose torque bound binds, with noise larger than the bound and three
    # interior-point iterations in all per QP: QPs fail, and the CLI says so in its own
    # words, and in --json
    pend = tmp_path / "tpend.toml"
    pend.write_text(TPEND)
    assert main(["simulate", str(pend), "--law", "mpc", "--noise", "3", "--seed", "3",
                 "--iterations", "3", "--max-iterations", "3", "--json"]) == 1
    done = capsys.readouterr()
    doc = json.loads(done.out)   # exit 1: the controller failed on some steps
    assert doc["qp_fails"] > 0 and doc["clips"] == 0
    assert doc["fallbacks"] == doc["qp_fails"] and doc["first_fallback_time"] > 0
    line = next(t for t in done.err.splitlines() if "fell back on" in t)
    assert line.startswith("flatctl simulate: warning: ") and line.endswith(
        "Fix: more --iterations, a longer --horizon, a start nearer the reference, less "
        "--noise or looser bounds (exit 1: the controller failed on some steps).")
    assert f"fell back on {doc['fallbacks']} of 100 steps" in line


def test_flatctl_codegen_builds_the_mpc_for_its_dt(tmp_path, capsys):
    from flatctl.cli import main
    model = tmp_path / "di2.toml"
    model.write_text(DI2)
    assert main(["codegen", str(model), "--law", "mpc", "--horizon", "5", "--dt", "0.05",
                 "--out", str(tmp_path / "c"), "--json"]) == 0
    header = (tmp_path / "c" / "di2_mpc.h").read_text()
    assert "RK4 steps of dt = 0.05 s" in header
    capsys.readouterr()
    assert main(["codegen", str(model), "--law", "lqr", "--dt", "0", "--out",
                 str(tmp_path / "c0")]) == 2
    assert "--dt must be a finite number > 0" in capsys.readouterr().err
    # a fixed cost for the robot: every step runs all --iterations (no early exit)
    assert main(["codegen", str(model), "--law", "mpc", "--horizon", "5", "--iterations",
                 "8", "--fixed-iterations", "--out", str(tmp_path / "fixed")]) == 0
    assert "8 iterations (fixed)" in (tmp_path / "fixed" / "di2_mpc.h").read_text()
    assert "break;" not in (tmp_path / "fixed" / "di2_mpc.c").read_text()
    assert "break;" in (tmp_path / "c" / "di2_mpc.c").read_text()
    capsys.readouterr()
    assert main(["codegen", str(model), "--law", "lqr", "--iterations", "8", "--out",
                 str(tmp_path / "c1")]) == 2
    assert "--iterations does not apply" in capsys.readouterr().err


def test_monte_carlo_runs_both_trackers(eu, course):
    from flatctl.sim import monte_carlo
    x0s = course.states[:, 0] + np.array([[0.0, 0.0, 0.0, 0.0], [0.1, -0.1, 0.0, 0.05]])
    for trk in (lqr_tracker(eu, course, Q, R, dt=DT, bounds=BOUNDS),
                mpc_tracker(eu, course, Q, R, N=10, dt=DT, bounds=BOUNDS, backend="vm")):
        mc = monte_carlo(eu, trk, x0s, tf=5.0, dt=DT, noise_std=0.1, seed=4)
        assert mc.position_error.shape == (2,)
        assert np.all(mc.position_error < 0.1)   # at tf, against the reference
