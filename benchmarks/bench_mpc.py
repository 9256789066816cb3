"""Benchmark: flatctl's TV-LQR and MPC trackers against their baselines, all in one run.

The issue's problem: the course reference (extended unicycle, x, y, v, theta), |a| <= 0.5,
|omega| <= 1, input noise std sqrt(0.2) on both inputs (seed 1, the demo's), dt = 0.1,
N = 20, Q = diag(10, 10, 1, 1), R = I. Every MPC runs the same closed loop (the same noise
draws) and is timed per step, solver call only:

- warm IPOPT MPC: CasADi ``nlpsol('ipopt')`` on the same multiple-shooting NLP, built once
  (x and the reference row as parameters), warm-started from the shifted primal and dual;
- do-mpc (``dompc_reference.py``; only when do-mpc imports here, or in the interpreter
  named by ``$DOMPC_PYTHON``: never a dependency of flatctl; ``pip install .[bench]``);
- ``sqpmethod`` + ``qrqp``: CasADi's SQP on the same NLP, warm-started likewise;
- the qrqp RTI in one CasADi Function (the QP route flatctl did *not* take): one
  Gauss-Newton QP per step by CasADi's qrqp, in CasADi's VM and as its generated C;
- flatctl's RTI: ``MPCTracker.step`` from Python (native C behind a FunctionBuffer), the
  same step in CasADi's VM, and the C of ``generate_c`` in a C loop (``-O2``).

Also: RTI against converged SQP along the reference, the tracking RMS of every tracker
(``compare_trackers``), TV-LQR gains for 181 and 1 812 points against python-control's
``dlqr`` per point; the ratios again in paired rounds (``--rounds``). Usage: ``python
benchmarks/bench_mpc.py [--repeats K] [--rounds K]`` (3-5 min).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import casadi as ca
import numpy as np

import flatctl as fc
from flatctl.codegen import generate_c
from flatctl._c import build_shared, casadi_source, find_compiler
from flatctl.trackers import lqr_tracker, mpc_tracker, tv_lqr_gains
from flatctl.compile import rk4_function
from flatctl.sim import compare_trackers

Q, R = [10.0, 10.0, 1.0, 1.0], [1.0, 1.0]
BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}
U_LO, U_HI = np.array([-0.5, -1.0]), np.array([0.5, 1.0])
N, DT, NOISE, SEED = 20, 0.1, math.sqrt(0.2), 1
HERE = Path(__file__).resolve().parent
GOALS = {"python_median_us": 100.0, "python_p99_us": 1000.0, "c_loop_median_us": 60.0,
         "vs_dompc": 100.0, "vs_ipopt": 20.0, "rti_vs_sqp": 1e-3, "rms_mpc": 0.045,
         "rms_lqr": 0.042, "gains_181_ms": 10.0, "gains_1812_ms": 50.0, "stretch_c_us": 25.0}


def stats(seconds) -> dict:
    us = np.asarray(seconds) * 1e6
    return {"median_us": float(np.median(us)), "p99_us": float(np.percentile(us, 99)),
            "steps": int(us.size)}


# ---------------------------------------------------------------- the closed loop
class Loop:
    """The course closed loop: the same noise for every controller; times one call each."""

    def __init__(self, sys, traj, rows):
        self.sys, self.traj, self.rows = sys, traj, rows
        self.step = rk4_function(sys)
        self.noise = np.random.default_rng(SEED).standard_normal((rows.shape[0], 2)) * NOISE

    def run(self, control, repeats: int = 1):
        """control(k, x) -> u; (step times over every repeat, states of the last one)."""
        times, X = [], None
        for _ in range(repeats):
            x, X = self.traj.states[:, 0].copy(), []
            reset = getattr(control, "reset", None)
            if reset is not None:
                reset()
            for k in range(self.rows.shape[0] - 1):
                X.append(x)
                start = time.perf_counter()
                u = control(k, x)
                times.append(time.perf_counter() - start)
                x = np.asarray(self.step(x, np.asarray(u).ravel() + self.noise[k], [],
                                         DT)).ravel()
        return times, np.array(X)


# ---------------------------------------------------------------- the NLP baselines
def shooting_nlp(sys):
    """The same multiple-shooting problem as an NLP: w = [u_0, x_1, ..., u_N-1, x_N],
    p = [x, reference row] (the row of MPCTracker.reference_rows)."""
    nx, nu = 4, 2
    F = rk4_function(sys)
    w, p = ca.SX.sym("w", N * (nx + nu)), ca.SX.sym("p", nx + nx * (N + 1) + nu * N + nx * nx)
    x0, r = p[:nx], p[nx:]
    Qm, Rm = np.diag(Q), np.diag(R)
    P = ca.reshape(r[nx * (N + 1) + nu * N:], nx, nx)
    J, g, x = 0, [], x0
    for k in range(N):
        u, xn = w[k * 6:k * 6 + 2], w[k * 6 + 2:k * 6 + 6]
        ud, xd = r[nx * (N + 1) + k * nu:nx * (N + 1) + (k + 1) * nu], r[(k + 1) * nx:(k + 2) * nx]
        J += ca.bilin(Rm, u - ud, u - ud) / 2
        J += ca.bilin(P if k == N - 1 else Qm, xn - xd, xn - xd) / 2
        g.append(F(x, u, ca.DM(), DT) - xn)
        x = xn
    lbw = np.tile(np.r_[U_LO, [-np.inf] * 4], N)
    ubw = np.tile(np.r_[U_HI, [np.inf] * 4], N)
    return {"x": w, "p": p, "f": J, "g": ca.vertcat(*g)}, lbw, ubw


class WarmNLP:
    """A CasADi nlpsol stepping along the loop, warm-started from its shifted solution."""

    def __init__(self, solver, lbw, ubw, rows, cold):
        self.solver, self.lbw, self.ubw, self.rows, self.cold = solver, lbw, ubw, rows, cold
        self.reset()

    def reset(self):
        self.w, self.lam_x, self.lam_g = None, 0.0, 0.0

    def __call__(self, k, x):
        w0 = self.cold(self.rows[k]) if self.w is None else self.w
        sol = self.solver(x0=w0, p=np.r_[x, self.rows[k]], lbx=self.lbw, ubx=self.ubw, lbg=0,
                          ubg=0, lam_x0=self.lam_x, lam_g0=self.lam_g)
        w = np.asarray(sol["x"]).ravel()
        shift = lambda v: np.r_[v[6:], v[-6:]]
        self.w = shift(w)
        self.lam_x, self.lam_g = shift(np.asarray(sol["lam_x"]).ravel()), \
            np.r_[np.asarray(sol["lam_g"]).ravel()[4:], np.asarray(sol["lam_g"]).ravel()[-4:]]
        return w[:2]


def qrqp_rti(nlp, lbw, ubw):
    """One Gauss-Newton QP per step by qrqp, in one MX Function:
    (w_bar, lam_x, lam_g, p) -> (w, lam_x, lam_g)."""
    w, p, g = nlp["x"], nlp["p"], nlp["g"]
    H, grad = ca.hessian(nlp["f"], w)
    A = ca.jacobian(g, w)
    lin = ca.Function("qrqp_lin", [w, p], [H, grad, A, g]).expand()
    qp = ca.conic("qrqp_rti_qp", "qrqp", {"h": H.sparsity(), "a": A.sparsity()},
                  {"print_iter": False, "print_header": False, "print_info": False,
                   "error_on_fail": False})
    wb, lx, lg = ca.MX.sym("wb", w.numel()), ca.MX.sym("lx", w.numel()), ca.MX.sym("lg", g.numel())
    pm = ca.MX.sym("p", p.numel())
    Hm, gm, Am, gg = lin(wb, pm)
    sol = qp(h=Hm, g=gm, a=Am, lba=-gg, uba=-gg, lbx=lbw - wb, ubx=ubw - wb, lam_x0=lx,
             lam_a0=lg)
    return ca.Function("qrqp_rti", [wb, lx, lg, pm], [wb + sol["x"], sol["lam_x"], sol["lam_a"]])


class Stepper:
    """An RTI Function (w_bar, lam_x, lam_g, p) -> (w, lam_x, lam_g) along the loop."""

    def __init__(self, fn, rows, cold):
        self.fn, self.rows, self.cold = fn, rows, cold
        self.reset()

    def reset(self):
        self.w, self.lx, self.lg = None, np.zeros(N * 6), np.zeros(N * 4)

    def __call__(self, k, x):
        w0 = self.cold(self.rows[k]) if self.w is None else self.w
        w, lx, lg = (np.asarray(v).ravel() for v in self.fn(w0, self.lx, self.lg,
                                                             np.r_[x, self.rows[k]]))
        self.w, self.lx = np.r_[w[6:], w[-6:]], np.r_[lx[6:], lx[-6:]]
        self.lg = np.r_[lg[4:], lg[-4:]]
        return w[:2]


# ---------------------------------------------------------------- flatctl in a C loop
C_LOOP = r"""
#define _POSIX_C_SOURCE 199309L
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "mpc.h"
#include "loop_data.h"
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t);
  return (double)t.tv_sec + 1e-9 * (double)t.tv_nsec; }
static int cmp(const void *a, const void *b) { double d = *(const double *)a - *(const double *)b;
  return (d > 0) - (d < 0); }
int main(void) {
  static double t[STEPS * PASSES]; int p, k, n = 0, fails = 0; double u[MPC_NU]; mpc_state s;
  for (p = 0; p < PASSES; ++p) {
    mpc_init_from_ref(&s, RS);
    for (k = 0; k < STEPS; ++k) {
      double a = now();
      if (mpc_step(&s, XS + MPC_NX * k, RS + MPC_NR * k, 0.1, u)) fails++;
      t[n++] = now() - a;
    }
  }
  qsort(t, (size_t)n, sizeof(double), cmp);
  printf("%g %g %d\n", t[n / 2] * 1e6, t[(int)(0.99 * n)] * 1e6, fails);
  return 0;
}
"""


def c_loop(mpc, X, rows, passes: int = 20, builds=(("O2", ["-O2"]),
                                                   ("O3_native", ["-O3", "-march=native"]))
           ) -> dict:
    """The generated C replaying the loop's states (its own warm start), per build."""
    cc = find_compiler()
    if cc is None:
        return {}
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        generate_c(mpc, tmp, "mpc")
        arr = lambda name, A: (f"static const double {name}[{A.size}] = {{"
                               + ", ".join(repr(float(v)) for v in A.ravel()) + "};\n")
        Path(tmp, "loop_data.h").write_text(f"#define STEPS {len(X)}\n#define PASSES {passes}\n"
                                            + arr("XS", X) + arr("RS", rows[:len(X)]))
        Path(tmp, "loop.c").write_text(C_LOOP)
        for label, flags in builds:
            exe = Path(tmp, f"loop_{label}")
            subprocess.run([cc, "-std=c99", *flags, "-I", tmp, "-o", str(exe),
                            str(Path(tmp, "loop.c")), str(Path(tmp, "mpc.c")), "-lm"], check=True)
            med, p99, fails = subprocess.run([str(exe)], capture_output=True, text=True,
                                             check=True).stdout.split()
            out[label] = {"median_us": float(med), "p99_us": float(p99), "fails": int(fails)}
    return out


# ---------------------------------------------------------------- do-mpc
def dompc(loop, rows) -> dict | None:
    python = os.environ.get("DOMPC_PYTHON")
    try:
        import do_mpc  # noqa: F401
        python = sys.executable
    except ImportError:
        pass
    if python is None:
        return None
    nx, nu = 4, 2
    windows = [np.column_stack([r[:nx * (N + 1)].reshape(N + 1, nx),
                                np.vstack([r[nx * (N + 1):nx * (N + 1) + nu * N].reshape(N, nu),
                                           r[nx * (N + 1) + nu * (N - 1):nx * (N + 1) + nu * N]])])
               for r in rows[:-1]]
    data = {"N": N, "dt": DT, "Q": np.diag(Q).tolist(), "R": np.diag(R).tolist(),
            "u_lo": U_LO.tolist(), "u_hi": U_HI.tolist(), "x0": loop.traj.states[:, 0].tolist(),
            "windows": np.array(windows).tolist(), "noise": loop.noise.tolist()}
    done = subprocess.run([python, str(HERE / "dompc_reference.py")], input=json.dumps(data),
                          capture_output=True, text=True)
    if done.returncode != 0:
        return {"error": done.stderr.strip()[-400:]}
    out = json.loads(done.stdout.strip().splitlines()[-1])
    ms = np.array(out["step_ms"])
    return {"version": out["version"], "median_us": float(np.median(ms) * 1e3),
            "p99_us": float(np.percentile(ms, 99) * 1e3), "rms": out["rms"]}


def paired_ratios(loop, rows, ours, ipopt, rounds: int) -> list[dict]:
    """The ratios measured in pairs, so that the host's load (which swings by 1.5x here
    from minute to minute) weighs on both sides alike: each round times one flatctl pass,
    then IPOPT and do-mpc, then flatctl again; a ratio is the baseline's median over the
    mean of the two flatctl medians around it."""
    out = []
    for _ in range(rounds):
        before = float(np.median(loop.run(ours, 1)[0])) * 1e6
        t_ipopt = float(np.median(loop.run(ipopt, 1)[0])) * 1e6
        dm = dompc(loop, rows)
        after = float(np.median(loop.run(ours, 1)[0])) * 1e6
        ours_us = 0.5 * (before + after)
        out.append({"flatctl_us": ours_us, "vs_ipopt": t_ipopt / ours_us,
                    "vs_dompc": dm["median_us"] / ours_us if dm and "median_us" in dm
                    else float("nan")})
    return out


# ---------------------------------------------------------------- the rest
def rti_vs_sqp(sys, traj, rows) -> float:
    rti = mpc_tracker(sys, traj, Q, R, N=N, dt=DT, bounds=BOUNDS)
    sqp = mpc_tracker(sys, traj, Q, R, N=N, dt=DT, bounds=BOUNDS, method="sqp")
    step, x, worst = rk4_function(sys), traj.states[:, 0], 0.0
    for k in range(rows.shape[0] - 1):
        sqp.reset(rti.memory if rti.memory is not None else rti.initial_memory(rows[k]))
        u = rti.step(x, rows[k], DT)
        worst = max(worst, float(np.abs(u - sqp.step(x, rows[k], DT)).max()))
        x = np.asarray(step(x, u, [], DT)).ravel()
    return worst


def gains(sys, traj, repeats: int) -> dict:
    out = {}
    for dt, key in ((0.1, "181"), (0.01, "1812")):
        tv_lqr_gains(sys, traj, Q, R, dt=dt)
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            t, _, _ = tv_lqr_gains(sys, traj, Q, R, dt=dt)
            times.append(time.perf_counter() - start)
        out[key] = {"points": int(t.size), "median_ms": statistics.median(times) * 1e3}
    try:
        import control
    except ImportError:
        return out
    t = np.arange(182) * 0.1
    A, B = fc.trackers.discrete_jacobians(sys, *traj.at(t), 0.1)
    times = []
    for k in range(0, 180, 18):
        start = time.perf_counter()
        control.dlqr(A[k], B[k], np.diag(Q), np.diag(R))
        times.append(time.perf_counter() - start)
    out["dlqr_per_point_ms"] = statistics.median(times) * 1e3
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=3, help="passes over the loop per timing")
    ap.add_argument("--json", default=None, help="also write the figures to this file")
    ap.add_argument("--rounds", type=int, default=3,
                    help="paired rounds for the ratios: flatctl, IPOPT, do-mpc, flatctl again")
    args = ap.parse_args()
    sys_, traj = fc.extended_unicycle(), fc.course_reference()
    start = time.perf_counter()
    mpc = mpc_tracker(sys_, traj, Q, R, N=N, dt=DT, bounds=BOUNDS)
    build_s = time.perf_counter() - start
    rows = mpc.reference_rows(None, np.arange(math.floor(traj.tf / DT + 1e-9) + 1) * DT)
    loop = Loop(sys_, traj, rows)
    cold = lambda r: mpc.initial_memory(r)[:N * 6]
    fig: dict = {"build_s": build_s}

    class Ours:
        def reset(self):
            mpc.reset()

        def __call__(self, k, x):
            return mpc.step(x, rows[k], DT)
    t_ours, X = loop.run(Ours(), args.repeats)
    fig["flatctl_python"] = stats(t_ours)
    mx = mpc.solver.step_function()

    class OursVM:
        def reset(self):
            self.m = None

        def __call__(self, k, x):
            m = mpc.initial_memory(rows[k]) if self.m is None else self.m
            u, m = mx(x, rows[k], m, DT)
            self.m = np.asarray(m).ravel()
            return np.asarray(u).ravel()
    fig["flatctl_vm"] = stats(loop.run(OursVM(), 1)[0])
    fig["flatctl_c_loop"] = c_loop(mpc, X, rows)
    fixed = mpc_tracker(sys_, traj, Q, R, N=N, dt=DT, bounds=BOUNDS, early_exit=False)
    fig["flatctl_c_loop"].update({f"fixed {fixed.solver.iterations} iterations, {k}": v
                                  for k, v in c_loop(fixed, X, rows, builds=(
                                      ("O2", ["-O2"]),)).items()})
    nlp, lbw, ubw = shooting_nlp(sys_)
    ipopt = ca.nlpsol("bench_ipopt", "ipopt", nlp, {
        "print_time": False, "ipopt": {"print_level": 0, "sb": "yes",
                                       "warm_start_init_point": "yes", "mu_init": 1e-5,
                                       "warm_start_bound_push": 1e-9,
                                       "warm_start_mult_bound_push": 1e-9}})
    fig["ipopt_warm"] = stats(loop.run(WarmNLP(ipopt, lbw, ubw, rows, cold), 1)[0])
    sqp = ca.nlpsol("bench_sqp", "sqpmethod", nlp, {
        "qpsol": "qrqp", "print_time": False, "print_header": False, "print_iteration": False,
        "print_status": False, "qpsol_options": {"print_iter": False, "print_header": False,
                                                 "print_info": False, "error_on_fail": False}})
    fig["sqpmethod_qrqp"] = stats(loop.run(WarmNLP(sqp, lbw, ubw, rows, cold), 1)[0])
    rti_fn = qrqp_rti(nlp, lbw, ubw)
    fig["qrqp_rti_vm"] = stats(loop.run(Stepper(rti_fn, rows, cold), 1)[0])
    if find_compiler() is not None:
        lib = build_shared(casadi_source([rti_fn], "bench_qrqp_"), "bench_qrqp_rti")
        fig["qrqp_rti_c"] = stats(loop.run(Stepper(ca.external("qrqp_rti", str(lib)), rows,
                                                   cold), args.repeats)[0])
    fig["dompc"] = dompc(loop, rows)
    fig["paired"] = paired_ratios(loop, rows, Ours(), WarmNLP(ipopt, lbw, ubw, rows, cold),
                                  args.rounds) if fig["dompc"] and \
        "median_us" in fig["dompc"] else []
    fig["rti_vs_sqp_max"] = rti_vs_sqp(sys_, traj, rows)
    lqr = lqr_tracker(sys_, traj, Q, R, dt=DT, bounds=BOUNDS)
    cmp = compare_trackers(sys_, traj, {
        "open loop": None, "flatness": fc.FlatTracker(kp=2, kd=2, a_max=0.5, omega_max=1.0),
        "tv-lqr": lqr, "mpc": mpc}, noise_std=NOISE, seeds=tuple(range(1, 11)),
        timing_repeats=1)
    fig["tracking"] = {n: {"rms_seed1": s.per_seed[0]["rms_error"], "rms_mean_10": s.rms_error,
                           "violations": s.input_bound_violations}
                       for n, s in cmp.scores.items()}
    fig["gains"] = gains(sys_, traj, 7)
    report(fig)
    if args.json:
        Path(args.json).write_text(json.dumps(fig, indent=2))


def report(fig: dict) -> None:
    py, c = fig["flatctl_python"], fig["flatctl_c_loop"].get("O2", {})
    ip, dm = fig["ipopt_warm"], fig["dompc"]
    print(f"flatctl MPC built in {fig['build_s']:.1f} s (C compiled, cached afterwards)\n")
    print(f"{'per step (N = 20)':<42} {'median us':>10} {'p99 us':>10}")
    rows = [("flatctl RTI, Python step (native C)", py),
            ("flatctl RTI, CasADi VM", fig["flatctl_vm"])]
    rows += [(f"flatctl RTI, generated C in a C loop ({k})", v)
             for k, v in fig["flatctl_c_loop"].items()]
    rows += [("qrqp RTI in one Function (VM)", fig["qrqp_rti_vm"])]
    if "qrqp_rti_c" in fig:
        rows.append(("qrqp RTI, generated C loaded back", fig["qrqp_rti_c"]))
    rows += [("sqpmethod + qrqp (warm)", fig["sqpmethod_qrqp"]), ("IPOPT MPC (warm)", ip)]
    if dm and "median_us" in dm:
        rows.append((f"do-mpc {dm['version']}", dm))
    for label, s in rows:
        print(f"{label:<42} {s['median_us']:>10.1f} {s['p99_us']:>10.1f}")
    if not dm:
        print("do-mpc: not installed (set DOMPC_PYTHON to an interpreter with do-mpc; never a "
              "dependency)")
    elif "error" in dm:
        print(f"do-mpc failed: {dm['error']}")
    g, tr = fig["gains"], fig["tracking"]
    print("\nTV-LQR gains: " + ", ".join(f"{v['points']} points {v['median_ms']:.1f} ms"
                                         for k, v in g.items() if k in ("181", "1812"))
          + (f"; python-control dlqr {g['dlqr_per_point_ms']:.1f} ms per point"
             if "dlqr_per_point_ms" in g else ""))
    print("tracking RMS [m] (seed 1 / mean of 10 seeds), commanded inputs out of bounds:")
    for n, v in tr.items():
        print(f"  {n:<10} {v['rms_seed1']:.4f} / {v['rms_mean_10']:.4f}, {v['violations']}")
    G = GOALS
    checks = [
        ("MPC step from Python median <= 100 us", py["median_us"],
         py["median_us"] <= G["python_median_us"]),
        ("MPC step from Python p99 <= 1 ms", py["p99_us"], py["p99_us"] <= G["python_p99_us"]),
        ("generated C in a C loop median <= 60 us", c.get("median_us", float("nan")),
         c.get("median_us", 1e9) <= G["c_loop_median_us"]),
        (">= 20x faster than warm IPOPT", ip["median_us"] / py["median_us"],
         ip["median_us"] / py["median_us"] >= G["vs_ipopt"]),
        ("RTI within 1e-3 of converged SQP on the reference", fig["rti_vs_sqp_max"],
         fig["rti_vs_sqp_max"] <= G["rti_vs_sqp"]),
        ("MPC RMS <= 0.045 m (seed 1)", tr["mpc"]["rms_seed1"],
         tr["mpc"]["rms_seed1"] <= G["rms_mpc"]),
        ("TV-LQR RMS <= 0.042 m (seed 1)", tr["tv-lqr"]["rms_seed1"],
         tr["tv-lqr"]["rms_seed1"] <= G["rms_lqr"]),
        ("no commanded input out of bounds", sum(v["violations"] for v in tr.values()),
         all(v["violations"] == 0 for v in tr.values())),
        ("TV-LQR gains, 181 points <= 10 ms", g["181"]["median_ms"],
         g["181"]["median_ms"] <= G["gains_181_ms"]),
        ("TV-LQR gains, 1812 points <= 50 ms", g["1812"]["median_ms"],
         g["1812"]["median_ms"] <= G["gains_1812_ms"]),
        ("stretch: own QP in C <= 25 us (early exit)", c.get("median_us", float("nan")),
         c.get("median_us", 1e9) <= G["stretch_c_us"]),
    ]
    fixed = next((v for k, v in fig["flatctl_c_loop"].items() if k.startswith("fixed")), None)
    if fixed:
        checks.append(("stretch: own QP in C <= 25 us (fixed count)", fixed["median_us"],
                       fixed["median_us"] <= G["stretch_c_us"]))
    if dm and "median_us" in dm:
        checks.insert(4, (">= 100x faster than do-mpc", dm["median_us"] / py["median_us"],
                          dm["median_us"] / py["median_us"] >= G["vs_dompc"]))
    if fig.get("paired"):
        pr = fig["paired"]
        print("\npaired rounds (flatctl us / x IPOPT / x do-mpc): " + "; ".join(
            f"{r['flatctl_us']:.1f} / {r['vs_ipopt']:.1f} / {r['vs_dompc']:.1f}" for r in pr))
        for key, goal, label in (("vs_dompc", G["vs_dompc"], ">= 100x do-mpc"),
                                 ("vs_ipopt", G["vs_ipopt"], ">= 20x warm IPOPT")):
            med = float(np.median([r[key] for r in pr]))
            low = min(r[key] for r in pr)
            checks.append((f"paired, median of {len(pr)} rounds: {label}", med, med >= goal))
            checks.append((f"paired, worst of {len(pr)} rounds: {label}", low, low >= goal))
    print("\ngoal                                                  measured   status")
    for label, value, ok in checks:
        print(f"  {label:<50} {value:>10.4g}   {'met' if ok else 'NOT met'}")


if __name__ == "__main__":
    main()
