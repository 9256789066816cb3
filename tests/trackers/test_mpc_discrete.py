"""The MPC on a discrete-time model x[k+1] = A x[k] + B u[k]: its prediction is the model's
own update at its own dt (no RK4 of it), its first input is the QP's -- rebuilt here from
the reference row's documented layout and solved by CVXPY with Clarabel --, a dt that is
not the model's is refused, and the closed loop and the generated C behave."""

from __future__ import annotations

import numpy as np
import pytest

from flatctl.codegen import find_compiler, generate_c, verify_c
from flatctl.errors import InputError
from flatctl.planning import plan
from flatctl.sim import simulate
from flatctl.symbolic import loads_model
from flatctl.trackers import mpc_tracker

cp = pytest.importorskip("cvxpy")

DT = 0.1
#: A discrete double integrator (exact zero-order hold of x'' = u at dt = 0.1).
DINT = f"""
name = "dint-zoh"
kind = "discrete"
dt = {DT}
states = ["x", "v"]
inputs = ["u"]
[dynamics]
x = "x + {DT}*v + {DT ** 2 / 2}*u"
v = "v + {DT}*u"
"""
A = np.array([[1.0, DT], [0.0, 1.0]])
B = np.array([[DT ** 2 / 2], [DT]])
Q, R, N = [10.0, 1.0], [0.1], 12
U_MAX = 0.8


@pytest.fixture(scope="module")
def dint():
    sys_ = loads_model(DINT).system
    ref = plan(sys_, [0.0, 0.0], [1.0, 0.0], N=40)
    return sys_, ref


def independent_first_input(row, x0, P):
    """u_0 of the MPC's QP (hard input bounds), from the row's documented layout:
    x_d,0..x_d,N, u_d,0..u_d,N-1, then the terminal weight."""
    nx, nu = 2, 1
    xd = row[:nx * (N + 1)].reshape(N + 1, nx)
    ud = row[nx * (N + 1):nx * (N + 1) + nu * N].reshape(N, nu)
    X, U = cp.Variable((N + 1, nx)), cp.Variable((N, nu))
    cost = 0
    for j in range(N):
        cost += cp.sum(cp.multiply(Q, cp.square(X[j] - xd[j])))
        cost += cp.sum(cp.multiply(R, cp.square(U[j] - ud[j])))
    cost += cp.quad_form(X[N] - xd[N], P)
    cons = [X[0] == x0, cp.abs(U) <= U_MAX]
    cons += [X[j + 1] == A @ X[j] + B @ U[j] for j in range(N)]
    cp.Problem(cp.Minimize(cost), cons).solve(solver=cp.CLARABEL, tol_gap_abs=1e-12,
                                               tol_gap_rel=1e-12, tol_feas=1e-12)
    return U.value[0]


def test_the_first_input_is_the_qps_and_the_dt_is_the_models(dint):
    sys_, ref = dint
    mpc = mpc_tracker(sys_, ref, Q, R, N=N, bounds={"u": (-U_MAX, U_MAX)}, backend="vm")
    assert mpc.dt == DT
    P = np.diag([50.0, 5.0])
    fixed = mpc_tracker(sys_, ref, Q, R, N=N, dt=DT, bounds={"u": (-U_MAX, U_MAX)},
                        terminal=P, backend="vm")
    worst, active = 0.0, 0
    for k, offset in enumerate(([0.6, -0.4], [-0.3, 0.9], [0.0, 0.0], [1.0, 1.0])):
        t = float(ref.time[5 * k])
        row = fixed.reference_rows(None, [t, t + DT])[0]
        x0 = np.array(ref.at(t)[0]) + offset
        fixed.reset(fixed.initial_memory(row))
        u = fixed.step(x0, row, DT)
        assert fixed.counters["status"] == 0
        expect = independent_first_input(row, x0, P)
        worst = max(worst, float(np.max(np.abs(u - expect))))
        active += int(abs(abs(float(u[0])) - U_MAX) < 1e-9)
    assert worst < 1e-6 and active >= 1      # one RTI step is exact on a linear model
    with pytest.raises(InputError, match=r"discrete-time model with the sample time"):
        mpc_tracker(sys_, ref, Q, R, N=N, dt=0.05)


def test_the_closed_loop_reaches_the_plan_and_the_c_equals_python(dint, tmp_path):
    sys_, ref = dint
    mpc = mpc_tracker(sys_, ref, Q, R, N=N, bounds={"u": (-U_MAX, U_MAX)})
    res = simulate(sys_, mpc, [0.3, 0.0], tf=ref.tf, reference=ref)
    assert res.fallbacks == 0 and np.all(np.abs(res.inputs) <= U_MAX)
    assert abs(res.states[0, -1] - 1.0) < 1e-3 and abs(res.states[1, -1]) < 1e-2
    # the model's own update, step by step (no integration of a discrete model)
    x1 = A @ res.states[:, 0] + B @ res.inputs[:, 0]
    assert np.allclose(res.states[:, 1], x1, atol=1e-14)
    if find_compiler() is None:
        pytest.skip("no C compiler on this machine")
    generate_c(mpc, tmp_path, "dmpc")
    report = verify_c(tmp_path, "dmpc", controller=mpc, n_random=300)
    assert report.passed and report.max_abs_error < 1e-9
