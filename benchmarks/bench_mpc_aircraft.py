"""Benchmark: python-control's ``mpc_aircraft`` example, posed as it is written -- a
discrete-time LTI model x[k+1] = A x[k] + B u[k] at dt = 0.2 --, run by flatctl's MPC on
the discrete model and by python-control's ``create_mpc_iosystem``, in one run.

The problem (the example's): the 5-state aircraft model, Q = C^T diag(10, 10, 10, 10) C,
R = diag(3, 2), the terminal cost Q, a horizon of 5 steps (6 time points), inputs
|u1| <= 5, |u2| <= 6, the target x_d = (I - A)^-1 B u_d with u_d = (0.8, -0.3), 60 steps
from x = 0. Both closed loops step the same A, B; each controller is timed per step on its
solve only (python-control: one ``OptimalControlProblem.compute_trajectory`` warm-started
from the shifted last solution, as its ``_update`` does -- its closed loop calls it twice
per step, in ``_output`` and ``_update``, which is not counted against it; flatctl:
``MPCTracker.step``, native C behind its buffer). Reported: the median step time and the
ratio, the final distance to the target, the closed-loop cost sum_k |x_k - x_d|_Q^2 +
|u_k - u_d|_R^2, the largest input-bound excess and flatctl's QP fallbacks. The step
inputs of the two are compared too (they solve the same QP: python-control's SLSQP to its
tolerance).

Usage: ``python benchmarks/bench_mpc_aircraft.py [--steps K] [--json FILE]`` (~30 s).
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings

import numpy as np

DT = 0.2
A = np.array([[0.99, 0.01, 0.18, -0.09, 0], [0, 0.94, 0, 0.29, 0],
              [0, 0.14, 0.81, -0.9, 0], [0, -0.2, 0, 0.95, 0], [0, 0.09, 0, 0, 0.9]])
B = np.array([[0.01, -0.02], [-0.14, 0], [0.05, -0.2], [0.02, 0], [-0.01, 0]])
C = np.array([[0, 1, 0, 0, -1], [0, 0, 1, 0, 0], [0, 0, 0, 1, 0], [1, 0, 0, 0, 0]])
Q = C.T @ np.diag([10.0] * 4) @ C
R = np.diag([3.0, 2.0])
UD = np.array([0.8, -0.3])
XD = np.linalg.solve(np.eye(5) - A, B @ UD)
LO, HI = np.array([-5.0, -6.0]), np.array([5.0, 6.0])
N = 5


def closed_loop_cost(X, U):
    return float(sum((x - XD) @ Q @ (x - XD) + (u - UD) @ R @ (u - UD)
                     for x, u in zip(X[:-1], U)))


def run_flatctl(steps):
    import sympy as sp

    import flatctl as fc
    from flatctl.trackers import mpc_tracker
    xs, us = sp.symbols("x1:6", real=True), sp.symbols("u1:3", real=True)
    update = sp.Matrix(A) * sp.Matrix(xs) + sp.Matrix(B) * sp.Matrix(us)
    sys_ = fc.System.discrete("aircraft", xs, us, list(update), dt=DT)
    T = np.arange(steps + N + 1) * DT
    ref = fc.Trajectory(sys_, T, np.tile(XD[:, None], (1, T.size)),
                        np.tile(UD[:, None], (1, T.size)), interpolation="discrete")
    t0 = time.perf_counter()
    mpc = mpc_tracker(sys_, ref, Q, R, N=N, terminal=Q,
                      bounds={"u1": (LO[0], HI[0]), "u2": (LO[1], HI[1])})
    build = time.perf_counter() - t0
    rows = mpc.reference_rows(None, np.arange(steps) * DT)
    x, X, U, times = np.zeros(5), [np.zeros(5)], [], []
    for k in range(steps):
        a = time.perf_counter()
        u = mpc.step(x, rows[k], DT)
        times.append(time.perf_counter() - a)
        x = A @ x + B @ u
        X.append(x)
        U.append(u)
    return dict(X=np.array(X), U=np.array(U), times=times, build=build,
                fails=mpc.counters["fails"])


def run_python_control(steps):
    import control as ct
    import control.optimal as obc
    model = ct.ss(A, B, np.eye(5), 0, DT)
    cost = obc.quadratic_cost(model, Q, R, x0=XD, u0=UD)
    terminal = obc.quadratic_cost(model, Q, None, x0=XD)
    cons = [obc.input_range_constraint(model, LO, HI)]
    ocp = obc.OptimalControlProblem(model, np.arange(N + 1) * DT, cost,
                                    trajectory_constraints=cons, terminal_cost=terminal)
    x, X, U, times = np.zeros(5), [np.zeros(5)], [], []
    guess = np.tile(UD[:, None], (1, N + 1))
    for _ in range(steps):
        a = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = ocp.compute_trajectory(x, initial_guess=guess, print_summary=False)
        times.append(time.perf_counter() - a)
        u = res.inputs[:, 0]
        guess = np.hstack([res.inputs[:, 1:], res.inputs[:, -1:]])
        x = A @ x + B @ u
        X.append(x)
        U.append(u)
    return dict(X=np.array(X), U=np.array(U), times=times)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    fl, pc = run_flatctl(args.steps), run_python_control(args.steps)
    out = {}
    for name, r in (("flatctl", fl), ("python-control", pc)):
        excess = float(np.max(np.maximum(r["U"] - HI, LO - r["U"]).clip(min=0)))
        out[name] = dict(step_us=statistics.median(r["times"]) * 1e6,
                         final_distance=float(np.linalg.norm(r["X"][-1] - XD)),
                         cost=closed_loop_cost(r["X"], r["U"]), bound_excess=excess)
    out["flatctl"]["build_s"] = fl["build"]
    out["flatctl"]["qp_fails"] = fl["fails"]
    out["speedup"] = out["python-control"]["step_us"] / out["flatctl"]["step_us"]
    out["max_input_difference"] = float(np.max(np.abs(fl["U"] - pc["U"])))
    print(f"mpc_aircraft, {args.steps} steps of dt = {DT} s, N = {N}")
    print(f"{'':16}{'step (us)':>12}{'final |x - x_d|':>18}{'cost':>12}{'bound excess':>14}")
    for name in ("flatctl", "python-control"):
        r = out[name]
        print(f"{name:16}{r['step_us']:12.1f}{r['final_distance']:18.4f}{r['cost']:12.4f}"
              f"{r['bound_excess']:14.2e}")
    print(f"speedup (median step, python-control / flatctl): {out['speedup']:.0f}x; "
          f"flatctl QP fallbacks: {fl['fails']}; build {fl['build']:.2f} s; largest "
          f"difference of the applied inputs: {out['max_input_difference']:.2e}")
    if args.json:
        with open(args.json, "x", encoding="utf-8") as f:
            json.dump(out, f, indent=2)
    return out


if __name__ == "__main__":
    main()
