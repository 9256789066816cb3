"""The nonlinear MPC of section 3.1.

Checked against the TV-LQR (with loose bounds, to first order), against itself (RTI
iterated -> SQP; the early exit against the fixed iteration count, from the solver's own
pieces), on the documented fallback of an infeasible QP and the warning of a run that
used it, on parameters and terminal weights, and C against Python (its generated C and
self-test built and run here; the native step against the VM).
"""

from __future__ import annotations

import itertools
import math
import subprocess
import warnings

import numpy as np
import pytest

import flatctl as fc
from flatctl.codegen import find_compiler, generate_c, verify_c
from flatctl.errors import InputError, ModelError
from flatctl.planning import plan
from flatctl.sim import simulate
from flatctl.symbolic import loads_model
from flatctl.trackers import lqr_tracker, mpc_tracker
from flatctl.trackers.mpc import EXIT_MU, MU_TOL, POLISH_ROUNDS, RES_TOL, STAT_TOL

from _support import TORQUE_PENDULUM_MODEL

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

PENDULUM = TORQUE_PENDULUM_MODEL


@pytest.fixture(scope="module")
def pendulum():
    model = loads_model(PENDULUM)
    params = {k: float(v) for k, v in model.parameter_values().items()}
    spec = model.plan
    traj = plan(model.system, dict(spec.x0), dict(spec.xf), bounds=dict(spec.bounds),
                N=spec.N, tf=spec.tf, params=params)
    return model.system, traj, params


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
    # the goal on the reference: along a run from x_d(0), RTI's first input is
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


@needs_cc
@pytest.mark.parametrize(("early_exit", "bounds"), [
    (True, {"tau": (-4, 4)}), (True, {"om": (-3, 5)}),
    # the fixed count and the unbounded step: thorough tier (each builds another C)
    pytest.param(False, {"tau": (-4, 4)}, marks=pytest.mark.thorough),
    pytest.param(True, {}, marks=pytest.mark.thorough)])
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
    # -O1: the same C and the same IEEE arithmetic (no fast-math) as -O2, built in half the
    # time; verify_c above has built and checked it under the strict flags (-O2)
    subprocess.run([find_compiler(), "-std=c99", "-O1", "-DPEND_MPC_SELFTEST_MAIN",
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


#: The same weights as matrices (the trackers take diagonals and matrices alike).
QM, RM = np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2)


@pytest.fixture(scope="module")
def eu_course():
    return fc.extended_unicycle(), fc.course_reference()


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


def test_mpc_takes_parameters_by_name_and_refuses_bad_ones(cart):
    model, traj = cart
    sys_ = model.system
    by_name = fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params={"b": 0.4})
    exact = fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params=model.params)
    in_order = fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params=[0.4])
    assert by_name.plant_params == exact.plant_params == in_order.plant_params == (0.4,)
    for bad, match in [([0.2, 0.3], "needs 1 values"), ([math.nan], "finite number"),
                       ({"bb": 0.4}, r"unknown \['bb'\], missing \['b'\]"),
                       (["abc"], "finite number")]:
        with pytest.raises(ModelError, match=match):
            fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params=bad, backend="vm")


@pytest.mark.parametrize("terminal", [[1, 2], np.full((4, 4), np.nan), -np.eye(4), "P"])
def test_mpc_refuses_a_bad_terminal_weight(eu_course, terminal):
    sys_, traj = eu_course
    with pytest.raises(ModelError, match="terminal must be"):
        fc.mpc_tracker(sys_, traj, QM, RM, N=5, dt=0.1, terminal=terminal, backend="vm")


@pytest.mark.parametrize("backend", [
    "vm",
    # the silent run on the native step and the C rollout (gcc, about 9 s): thorough tier
    pytest.param("c", marks=[pytest.mark.thorough, needs_cc])])
def test_an_mpc_run_that_used_its_fallback_warns(eu_course, backend):
    # three interior-point iterations cannot solve the first QPs from an offset start
    sys_, traj = eu_course
    mpc = fc.mpc_tracker(sys_, traj, QM, RM, N=20, dt=0.1, bounds=BOUNDS, iterations=3,
                         max_iterations=3, backend="vm")
    x0 = traj.states[:, 0] + [0.5, -0.5, 0.0, 0.3]
    with pytest.warns(fc.errors.ControllerFallbackWarning, match=r"fell back on") as record:
        res = simulate(sys_, mpc, x0, tf=3.0, dt=0.1, reference=traj, backend="vm")
    fails = int(res.memory[-2, -1])
    assert fails >= 1 and res.fallbacks == fails
    assert f"fell back on {fails} of 30 steps" in str(record[0].message)
    assert issubclass(fc.errors.ControllerFallbackWarning, RuntimeWarning)
    # a run whose every QP is solved says nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        rollout = {"backend": "vm"} if backend == "vm" else {}    # "c": its own choice
        simulate(sys_, fc.mpc_tracker(sys_, traj, QM, RM, N=20, dt=0.1, bounds=BOUNDS,
                                      backend=backend),
                 traj.states[:, 0], tf=3.0, dt=0.1, reference=traj, **rollout)
