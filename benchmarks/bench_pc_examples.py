"""Benchmark: flatctl's planner against python-control on python-control's own examples.

Posed as python-control's examples write them, each solved by both in one run:

- ``examples/steering-optimal.py`` (bicycle model, (0, -2, 0) -> (100, 2, 0) in 10 s,
  wheelbase 3, steering saturated at 0.5 rad), its four approaches:
  1. quadratic cost to the reference (Q = diag(.1, 10, .1), R = diag(.1, 1), x_ref = xf,
     u_ref = uf), no final condition;
  2. input cost (R = diag(.1, 1), u_ref = uf), input constraints v in [8, 12],
     phi in [-0.1, 0.1], terminal cost diag(1, 10, 10) on x(tf) - xf (a soft final state);
  3. input cost (R = I, u_ref = uf), the input constraints, x(tf) = xf exactly;
  4. approach 1's cost, the input constraints, x(tf) = xf (python-control: a Bezier basis
     of 4 curves);
- ``examples/kincar-flatsys.py`` (the same car, (0, -2, 0) -> (40, 2, 0) in 4 s, inputs
  (v, delta) at (10, 0) at both ends): approach 2 (cost Q = diag(0, .1, 0),
  R = diag(.1, 1) to the reference) and approach 3 (the same with the input
  constraints), python-control by ``flatsys.point_to_point`` on its hand-written flat
  maps;
- ``examples/mpc_aircraft.ipynb``'s discrete model x[k+1] = A x[k] + B u[k]: see
  ``bench_mpc.py``.

Every solution is judged the same way, on its own re-integration: the inputs as each
tool defines them (flatctl: held on each of its N intervals; python-control: linear
between its time points, as its example re-simulates them) drive the dynamics from x0
by ``scipy.integrate.solve_ivp`` (DOP853, rtol 1e-13, atol 1e-12); the cost is the problem's own
integral on that trajectory (2001-point Simpson rule per input piece) plus its terminal
cost; the final-state error is |x(tf) - xf| where xf is imposed and |x(tf) - x_planned(tf)|
otherwise; the violation is the largest excess of an input over its constraint. Times
are wall-clock medians (flatctl: build + solve; python-control: ``solve_ocp`` /
``point_to_point``). flatctl runs both of its planners: the NLP (``Planner``, RK4
multiple shooting, held inputs) and the flat-basis planner (``FlatPlanner`` on the car's
flatness for (x, y), derived once before the timed calls as python-control's examples
write their flat maps before theirs; its inputs are continuous, re-integrated as such);
for the flat planner the first call in the process (its CasADi maps of each node count
built then) is printed beside the median. Goals (the issue's): cost <= python-control's,
final-state error <= 1e-6, >= 100x faster, no violation above 1e-6; each problem is judged
on the flatctl planner that meets most of them (the faster on a tie).

Usage: ``python benchmarks/bench_pc_examples.py [--reps R] [--N N] [--json FILE]``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time
import warnings

import numpy as np
import sympy as sp
from scipy.integrate import simpson, solve_ivp

import flatctl as fc
from flatctl.planning import FlatPlanner, Planner

WHEELBASE, MAXSTEER = 3.0, 0.5
LIMITS = {"v": (8.0, 12.0), "phi": (-0.1, 0.1)}
GOALS = {"error": 1e-6, "speedup": 100.0, "violation": 1e-6}


# ---------------------------------------------------------------- the model
def car() -> fc.System:
    """The bicycle model of both examples (states x, y, theta; inputs v, phi)."""
    x, y, th, v, phi = sp.symbols("x y theta v phi", real=True)
    return fc.System.create("steering-car", [x, y, th], [v, phi], {
        x: v * sp.cos(th), y: v * sp.sin(th), th: v / WHEELBASE * sp.tan(phi)})


def rhs(_t, s, u):
    phi = max(-MAXSTEER, min(u[1], MAXSTEER))     # the example's saturation
    return [np.cos(s[2]) * u[0], np.sin(s[2]) * u[0], u[0] / WHEELBASE * np.tan(phi)]


# ---------------------------------------------------------------- judging
class Problem:
    """One approach: cost weights, references, limits, final condition."""

    def __init__(self, name, x0, xf, uf, tf, Q, R, P=None, limits=None, exact=False,
                 inputs_at_ends=False):
        self.inputs_at_ends = inputs_at_ends
        self.name, self.x0, self.xf, self.uf, self.tf = name, np.array(x0), np.array(xf), \
            np.array(uf), tf
        self.Q, self.R, self.P = Q, R, P
        self.limits, self.exact = limits or {}, exact

    def running(self, X, U):
        e, w = X - self.xf[:, None], U - self.uf[:, None]
        out = np.einsum("ik,ij,jk->k", w, self.R, w)
        if self.Q is not None:
            out = out + np.einsum("ik,ij,jk->k", e, self.Q, e)
        return out

    def terminal(self, x):
        return 0.0 if self.P is None else float((x - self.xf) @ self.P @ (x - self.xf))


def judge(pb: Problem, pieces, planned_final) -> dict:
    """Re-integrate input pieces [(t0, t1, u(t) callable)] from x0 and score them."""
    s, cost, worst = pb.x0.astype(float), 0.0, 0.0
    for t0, t1, u in pieces:
        sol = solve_ivp(lambda t, z, u=u: rhs(t, z, u(t)), (t0, t1), s, method="DOP853",
                        rtol=1e-13, atol=1e-12, dense_output=True)
        tt = np.linspace(t0, t1, 2001)
        X, U = sol.sol(tt), np.array([u(t) for t in tt]).T
        cost += simpson(pb.running(X, U), x=tt)
        for i, name in enumerate(("v", "phi")):
            if name in pb.limits:
                lo, hi = pb.limits[name]
                worst = max(worst, float(np.max(np.maximum(lo - U[i], U[i] - hi))))
        s = sol.y[:, -1]
    cost += pb.terminal(s)
    target = pb.xf if pb.exact else planned_final
    return {"cost": cost, "error": float(np.linalg.norm(s - target)),
            "violation": max(worst, 0.0)}


# ---------------------------------------------------------------- flatctl
def posed(pb: Problem):
    """(planner keywords, goal, end inputs) of a problem, as both flatctl planners take
    them."""
    kw = {"R": pb.R, "u_ref": list(pb.uf),
          "bounds": {"phi": (-MAXSTEER, MAXSTEER), **pb.limits}}
    if pb.Q is not None:
        kw.update(Q=pb.Q, x_ref=list(pb.xf))
    if pb.P is not None:
        kw["P_f"] = pb.P
    goal = list(pb.xf) if (pb.exact or pb.P is not None) else {}
    ends = {"u0": list(pb.uf), "uf": list(pb.uf)} if pb.inputs_at_ends else {}
    return kw, goal, ends


def solve_flatctl(pb: Problem, N: int):
    kw, goal, ends = posed(pb)
    planner = Planner(car(), N=N, tf=pb.tf, **kw)
    return planner.solve(list(pb.x0), goal, guess="forward", **ends)


def car_flatness():
    """The car's flatness for the flat outputs (x, y), derived once (python-control's
    flat examples take their maps written by hand, also before the timed call)."""
    return fc.flatness(car(), ["x", "y"])


def solve_flatctl_flat(pb: Problem, flat):
    """flatctl's planner in the flat outputs' basis (FlatPlanner), the same problem."""
    kw, goal, ends = posed(pb)
    return FlatPlanner(flat, tf=pb.tf, **kw).solve(list(pb.x0), goal, **ends)


def flat_pieces(traj):
    """A flat plan's inputs are continuous: one piece, the curve's own inputs."""
    return [(0.0, traj.tf, lambda t: traj.at(t)[1])]


def flatctl_pieces(traj):
    t, U = traj.time, traj.inputs
    return [(t[k], t[k + 1], (lambda _t, u=U[:, k]: u)) for k in range(len(t) - 1)]


# ---------------------------------------------------------------- python-control
def pc_vehicle():
    import control as ct
    return ct.nlsys(lambda t, x, u, p: np.array(rhs(t, x, u)), None, states=3,
                    inputs=("v", "phi"), outputs=("x", "y", "theta"), name="vehicle")


def solve_pc_optimal(pb: Problem, approach: int):
    """The example's own call for approach 1-4 (solver options as it writes them)."""
    import control.flatsys as flat
    import control.optimal as opt
    veh, horizon = pc_vehicle(), np.linspace(0, pb.tf, 10, endpoint=True)
    bend_left = [10, 0.01]
    traj = opt.quadratic_cost(veh, pb.Q, pb.R, x0=pb.xf, u0=pb.uf) if pb.Q is not None \
        else opt.quadratic_cost(veh, None, pb.R, u0=pb.uf)
    lim = [opt.input_range_constraint(veh, [8, -0.1], [12, 0.1])]
    if approach == 1:
        res = opt.solve_ocp(veh, horizon, pb.x0, traj, initial_guess=bend_left,
                            minimize_method="trust-constr",
                            minimize_options={"finite_diff_rel_step": 0.01})
    elif approach == 2:
        term = opt.quadratic_cost(veh, pb.P, None, x0=pb.xf)
        res = opt.solve_ocp(veh, horizon, pb.x0, traj, lim, terminal_cost=term,
                            initial_guess=bend_left, minimize_method="SLSQP",
                            minimize_options={"eps": 0.01})
    elif approach == 3:
        res = opt.solve_ocp(veh, horizon, pb.x0, traj, lim,
                            terminal_constraints=[opt.state_range_constraint(veh, pb.xf,
                                                                             pb.xf)],
                            initial_guess=bend_left,
                            solve_ivp_kwargs={"atol": 1e-3, "rtol": 1e-2},
                            minimize_method="trust-constr")
    else:
        res = opt.solve_ocp(veh, horizon, pb.x0, traj, lim,
                            terminal_constraints=[opt.state_range_constraint(veh, pb.xf,
                                                                             pb.xf)],
                            initial_guess=bend_left, basis=flat.BezierFamily(4, T=pb.tf),
                            solve_ivp_kwargs={"atol": 1e-3, "rtol": 1e-2},
                            minimize_method="trust-constr")
    return res.time, res.inputs, res.states[:, -1]


def pc_pieces(t, U):
    lin = lambda s: np.array([np.interp(s, t, row) for row in U])
    return [(t[k], t[k + 1], lin) for k in range(len(t) - 1)]


# ---------------------------------------------------------------- kincar (flat)
def solve_pc_flat(pb: Problem, approach: int):
    """kincar-flatsys.py's point_to_point on its hand-written flat maps."""
    import control.flatsys as fs
    import control.optimal as opt

    fwd, rev = _hand_written_maps()
    forward = lambda s, u, params=None: fwd(s, u)
    reverse = lambda z, params=None: rev(z)

    veh = fs.FlatSystem(forward, reverse, lambda t, x, u, p: np.array(rhs(t, x, u)),
                        inputs=("v", "delta"), outputs=("x", "y"), states=("x", "y", "theta"))
    timepts = np.linspace(0, pb.tf, 10)
    cost = opt.quadratic_cost(veh, pb.Q, pb.R, x0=pb.xf, u0=pb.uf)
    if approach == 2:
        tr = fs.point_to_point(veh, timepts, pb.x0, pb.uf, pb.xf, pb.uf, cost=cost,
                               basis=fs.PolyFamily(8))
    else:
        lim = [opt.input_range_constraint(veh, [8, -0.1], [12, 0.1])]
        tr = fs.point_to_point(veh, timepts, pb.x0, pb.uf, pb.xf, pb.uf, cost=cost,
                               constraints=lim, basis=fs.BSplineFamily([0, pb.tf / 2, pb.tf], 6))
    fine = np.linspace(0, pb.tf, 501)
    xd, ud = tr.eval(fine)
    return fine, ud, xd[:, -1]


# ---------------------------------------------------------------- the run
def problems():
    x0, xf, uf = [0.0, -2.0, 0.0], [100.0, 2.0, 0.0], [10.0, 0.0]
    Q1, R1 = np.diag([0.1, 10, 0.1]), np.diag([0.1, 1])
    yield "steering 1: quadratic cost", 1, "optimal", Problem("1", x0, xf, uf, 10, Q1, R1)
    yield "steering 2: terminal cost", 2, "optimal", Problem(
        "2", x0, xf, uf, 10, None, R1, P=np.diag([1, 10, 10]), limits=LIMITS)
    yield "steering 3: terminal constraint", 3, "optimal", Problem(
        "3", x0, xf, uf, 10, None, np.eye(2), limits=LIMITS, exact=True)
    yield "steering 4: basis, terminal constraint", 4, "optimal", Problem(
        "4", x0, xf, uf, 10, Q1, R1, limits=LIMITS, exact=True)
    kx0, kxf = [0.0, -2.0, 0.0], [40.0, 2.0, 0.0]
    Qk, Rk = np.diag([0, 0.1, 0]), np.diag([0.1, 1])
    yield "kincar 2: point to point, cost", 2, "flat", Problem(
        "k2", kx0, kxf, uf, 4, Qk, Rk, exact=True, inputs_at_ends=True)
    yield "kincar 3: point to point, cost, limits", 3, "flat", Problem(
        "k3", kx0, kxf, uf, 4, Qk, Rk, limits=LIMITS, exact=True,
        inputs_at_ends=True)


def timed(fn, reps):
    out, times = None, []
    for _ in range(reps):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return out, statistics.median(times)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=5, help="flatctl repetitions (median)")
    ap.add_argument("--pc-reps", type=int, default=1, help="python-control repetitions")
    ap.add_argument("--N", type=int, default=100, help="flatctl intervals")
    ap.add_argument("--json", default=None, help="write the table as JSON to this file")
    args = ap.parse_args()
    rows, ok = [], True
    start = time.perf_counter()
    flat = car_flatness()
    derive = time.perf_counter() - start
    print(f"the car's flatness for (x, y), derived once: {derive:.2f} s")
    for label, approach, kind, pb in problems():
        traj, t_fc = timed(lambda pb=pb: solve_flatctl(pb, args.N), args.reps)
        fc_score = judge(pb, flatctl_pieces(traj), traj.states[:, -1])
        flat_row = None
        try:
            start = time.perf_counter()
            ftraj = solve_flatctl_flat(pb, flat)        # the first call: nothing cached yet
            cold = time.perf_counter() - start
            ftraj, t_flat = timed(lambda pb=pb: solve_flatctl_flat(pb, flat), args.reps)
            flat_row = {**judge(pb, flat_pieces(ftraj), ftraj.states[:, -1]),
                        "seconds": t_flat, "first_seconds": cold,
                        "iterations": ftraj.stats["iterations"],
                        "refinements": ftraj.stats["refinements"]}
        except fc.errors.SolveError as exc:
            flat_row = {"failed": str(exc)[:160]}
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            solver = solve_pc_optimal if kind == "optimal" else solve_pc_flat
            (t, U, final), t_pc = timed(lambda s=solver, pb=pb, a=approach: s(pb, a),
                                        args.pc_reps)
        pc_score = judge(pb, pc_pieces(t, U), final)
        row = {"problem": label, "flatctl": {**fc_score, "seconds": t_fc},
               "flatctl_flat": flat_row,
               "python-control": {**pc_score, "seconds": t_pc},
               "speedup": t_pc / t_fc}
        # the goals, judged on the better of flatctl's two planners that meets the others
        candidates = [("nlp", fc_score, t_fc)]
        if "seconds" in flat_row:
            candidates.append(("flat", flat_row, flat_row["seconds"]))
        judged = []
        for name, score, seconds in candidates:
            goals = {"cost": score["cost"] <= pc_score["cost"] * (1 + 1e-9),
                     "error": score["error"] <= GOALS["error"],
                     "speedup": t_pc / seconds >= GOALS["speedup"],
                     "violation": score["violation"] <= GOALS["violation"]}
            goals = {k: bool(v) for k, v in goals.items()}
            judged.append((sum(goals.values()), -seconds, name, goals))
        best = max(judged)
        row["goals"], row["judged_on"] = best[3], best[2]
        ok &= all(row["goals"].values())
        rows.append(row)
        f, p = row["flatctl"], row["python-control"]
        print(f"{label:42s} NLP: cost {f['cost']:10.5g} | error {f['error']:8.1e} | "
              f"violation {f['violation']:7.1e} | {1e3 * f['seconds']:7.1f} ms = "
              f"{row['speedup']:6.0f}x")
        if "seconds" in flat_row:
            g = flat_row
            print(f"{'':42s} flat: cost {g['cost']:10.5g} | error {g['error']:8.1e} | "
                  f"violation {g['violation']:7.1e} | {1e3 * g['seconds']:7.1f} ms "
                  f"(first {1e3 * g['first_seconds']:.1f} ms) = "
                  f"{t_pc / g['seconds']:6.0f}x")
        else:
            print(f"{'':42s} flat: failed ({flat_row['failed']})")
        print(f"{'':42s} python-control: cost {p['cost']:10.5g} | error {p['error']:8.1e} "
              f"| violation {p['violation']:7.1e} | {p['seconds']:6.2f} s -> "
              + ("all goals met" if all(row["goals"].values()) else
                 "MISSED " + ", ".join(k for k, v in row["goals"].items() if not v))
              + f" ({row['judged_on']})")
    maps = flat_maps_check()
    print(f"kincar-flatsys flat maps, derived by flatctl (inputs v, delta as written) vs "
          f"hand-written: forward/reverse max difference {maps['maps']:.1e} on 300 points; "
          f"point_to_point (PolyFamily(6)) trajectories max difference {maps['p2p']:.1e}")
    ok &= maps["maps"] <= 1e-12 and maps["p2p"] <= 1e-9
    if args.json:
        with open(args.json, "x", encoding="utf-8") as fh:
            json.dump({"rows": rows, "flat_maps": maps}, fh, indent=2)
    return 0 if ok else 1


def flat_maps_check() -> dict:
    """flatctl's flat maps of the steering-angle car as written (tan(delta) substituted,
    v extended) against kincar-flatsys.py's hand-written ones, and python-control's
    point_to_point on both."""
    import control.flatsys as fs
    x, y, th, v, d = sp.symbols("x y theta v delta", real=True)
    b = sp.Symbol("b", positive=True)
    car_as_written = fc.System.create("kincar", [x, y, th], [v, d], {
        x: v * sp.cos(th), y: v * sp.sin(th), th: v / b * sp.tan(d)}, parameters=[b],
        positive=["b"])
    derived = fc.flatness(car_as_written, ["x", "y"]).to_control(params={"b": WHEELBASE})
    fwd, rev = _hand_written_maps()
    rng, worst = np.random.default_rng(3), 0.0
    for _ in range(300):
        s = rng.uniform(-5, 5, 3)
        u = np.array([rng.uniform(0.3, 15.0), rng.uniform(-1.3, 1.3)])
        for a, c in zip(derived.forward(s, u), fwd(s, u)):
            worst = max(worst, float(np.max(np.abs(a - c) / (1 + np.abs(c)))))
        z = fwd(s, u)
        for a, c in zip(derived.reverse(z), rev(z)):
            worst = max(worst, float(np.max(np.abs(a - c))))
    hand = fs.FlatSystem(lambda s, u, params=None: fwd(s, u), lambda z, params=None: rev(z),
                         derived.updfcn, inputs=2, outputs=2, states=3)
    t = np.linspace(0, 4, 201)
    ends = ([0.0, -2.0, 0.0], [10.0, 0.0], [40.0, 2.0, 0.0], [10.0, 0.0])
    a = fs.point_to_point(derived, 4.0, *ends, basis=fs.PolyFamily(6)).eval(t)
    c = fs.point_to_point(hand, 4.0, *ends, basis=fs.PolyFamily(6)).eval(t)
    return {"maps": worst, "p2p": float(max(np.max(np.abs(a[0] - c[0])),
                                           np.max(np.abs(a[1] - c[1]))))}


def _hand_written_maps():
    """vehicle_flat_forward / vehicle_flat_reverse of kincar-flatsys.py (b = 3)."""
    def forward(s, u):
        z = [np.zeros(3), np.zeros(3)]
        z[0][0], z[1][0] = s[0], s[1]
        z[0][1], z[1][1] = u[0] * np.cos(s[2]), u[0] * np.sin(s[2])
        thdot = (u[0] / WHEELBASE) * np.tan(u[1])
        z[0][2], z[1][2] = -u[0] * thdot * np.sin(s[2]), u[0] * thdot * np.cos(s[2])
        return z

    def reverse(z):
        th = np.arctan2(z[1][1], z[0][1])
        v = z[0][1] * np.cos(th) + z[1][1] * np.sin(th)
        thdot_v = z[1][2] * np.cos(th) - z[0][2] * np.sin(th)
        return np.array([z[0][0], z[1][0], th]), np.array([v, np.arctan2(thdot_v,
                                                                            v ** 2 / WHEELBASE)])
    return forward, reverse


if __name__ == "__main__":
    raise SystemExit(main())
