"""The solver of the nonlinear MPC of section 3.1: multiple shooting, Gauss-Newton RTI or SQP,
flatctl's own Riccati interior point.

One step of :class:`MPCTracker` (the problem is :class:`~flatctl.trackers.mpc.PredictiveLaw`):

1. **linearize** (SX): at the warm start z_bar (the last plan shifted by one step) with
   x_0 = x measured, A_j, B_j = the exact Jacobians of the RK4 step of
   :func:`flatctl.compile.rk4_function` (the step planning and simulation use) and
   c_j = F(x_bar_j, u_bar_j) - A_j x_bar_j - B_j u_bar_j; the cost is already quadratic, so
   Gauss-Newton's Hessian is exact: Q, R and the terminal P of the reference row;
2. **solve the QP** by :class:`~flatctl.trackers.mpc.StageQP`: an interior start from
   the warm primal and dual (:meth:`~flatctl.trackers.mpc.StageQP.start`), then at
   most ``iterations`` Riccati-based Mehrotra iterations, each returning the iterate's
   complementarity mu and largest dynamics residual; the QP stops early once mu <=
   :data:`EXIT_MU` and the residual <= :data:`RES_TOL` (``early_exit=False``: never);
3. ``method="rti"`` stops there (the real-time iteration: one QP per step);
   ``method="sqp"`` repeats 1-2 ``sqp_iterations`` times at the new iterate (full steps,
   the SQP solution when it has converged);
4. **finish** (SX): the QP is *solved* when every iterate entry is finite, the
   complementarity is at most :data:`MU_TOL` and the residual at most :data:`RES_TOL`.
   Then u = the plan's first input; else the **fallback**: u = the previous plan's input
   for this step (the first input of z_bar), and the previous plan is kept, shifted. Either
   way u is clipped into the input bounds (a solved QP's u is strictly inside them, so
   nothing is clipped; every clip is counted), and the memory becomes the plan shifted by
   one step with the counters ``status`` (0 solved, 1 fallback), ``fails``, ``clips``.

The composed step ``(x, r, m, dt) -> (u, m_next)`` is one CasADi Function (MX calling the
SX pieces; the iterations after the first behind a CasADi conditional): the reference run
in CasADi's VM. :attr:`MPCSolver.c_step` gives the same pieces to the C toolchain
(:class:`flatctl._c.IterativeStep`), which writes the tracker's native step and, through
:func:`flatctl.codegen.generate_c`, the robot's C.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..._c import IterativeStep
from ...compile import rk4_function
from ._problem import PredictiveLaw
from ._qp import StageQP

__all__ = ["EXIT_MU", "ITERATIONS", "METHODS", "MU_TOL", "RES_TOL", "SQP_ITERATIONS",
           "MPCSolver", "build_solver"]

#: Interior-point iterations per QP (each one Riccati factorization and two solves).
ITERATIONS = 10
#: SQP iterations per step of ``method="sqp"``.
SQP_ITERATIONS = 8
#: A QP counts as solved when its complementarity is at most this ...
MU_TOL = 1e-6
#: ... and the linearized dynamics hold within this (their largest violation).
RES_TOL = 1e-6
#: A QP stops iterating once its complementarity is at most this (ten times below
#: MU_TOL, so a QP that stops is solved with a margin) and its residual at most RES_TOL.
EXIT_MU = 1e-7
#: The interior start: bounded entries at least this fraction of their gap inside ...
START_MARGIN = 1e-3
#: ... and multipliers at least START_MU over their slack.
START_MU = 1e-2
#: Accepted ``method`` values.
METHODS = ("rti", "sqp")


def _fixed_entries(J: ca.SX) -> np.ndarray:
    """The Jacobian's constant entries (0 for structural zeros), NaN where it varies."""
    out = np.zeros(J.shape)
    for i in range(J.shape[0]):
        for j in range(J.shape[1]):
            e = J[i, j]
            out[i, j] = float(e) if e.is_constant() else np.nan
    return out


@dataclass(frozen=True, eq=False)
class MPCSolver:
    """The SX pieces of one MPC step (see the module) and how they are composed.

    ``linearize(z_bar, x, r) -> d``, ``start(z, ll, lu) -> (z, ll, lu)``,
    ``iteration(z, ll, lu, d) -> (z, ll, lu, mu, res)``,
    ``finish(z, ll, lu, m, ok) -> (u, m_next)``; at most ``iterations`` interior-point
    iterations per QP (exactly that many when ``exit_mu`` is None), ``outer`` QPs per
    step (1 for RTI).
    """

    law: PredictiveLaw
    qp: StageQP
    linearize: ca.Function
    start: ca.Function
    iteration: ca.Function
    finish: ca.Function
    iterations: int
    outer: int
    exit_mu: float | None = EXIT_MU

    @property
    def sizes(self) -> dict[str, int]:
        law, (il, _), (ih, _) = self.law, self.qp.lower, self.qp.upper
        return {"nx": law.nx, "nu": law.nu, "nr": len(law.reference), "nm": len(law.memory),
                "nz": law.nz, "nl": int(il.size), "nh": int(ih.size), "nd": self.qp.nd}

    @property
    def c_step(self) -> IterativeStep:
        """The pieces as the C toolchain's iterative step (what the native step and the
        generated C are written from)."""
        return IterativeStep(self.linearize, self.start, self.iteration, self.finish,
                             self.sizes, self.iterations, self.outer, self.exit_mu, MU_TOL,
                             RES_TOL)

    def guarded_iteration(self) -> ca.Function:
        """``(done, z, ll, lu, mu, res, d) -> (z, ll, lu, mu, res)``: the iteration when
        ``done`` is 0, the iterate unchanged when 1 (a CasADi conditional: in C a branch,
        so a converged QP costs nothing more)."""
        n = self.sizes
        z, ll, lu = (ca.MX.sym(k, n[s]) for k, s in (("z", "nz"), ("ll", "nl"), ("lu", "nh")))
        mu, res, d = ca.MX.sym("mu"), ca.MX.sym("res"), ca.MX.sym("d", n["nd"])
        args = [z, ll, lu, mu, res, d]
        run = ca.Function("flatctl_ipm_run", args, self.iteration.call([z, ll, lu, d]))
        keep = ca.Function("flatctl_ipm_keep", args, [z, ll, lu, mu, res])
        return ca.Function.conditional("flatctl_ipm_guarded", [run], keep)

    def step_function(self, name: str = "flatctl_mpc_step") -> ca.Function:
        """``(x, r, m, dt) -> (u, m_next)`` as one MX Function (dt is checked, not used:
        the model's step is the tracker's dt).

        Each QP runs at most ``iterations`` interior-point iterations; with ``exit_mu``
        set, it stops after the first iterate whose complementarity is at most
        ``exit_mu`` and whose dynamics residual is at most :data:`RES_TOL` (the C of
        :class:`flatctl._c.IterativeStep` breaks out of its loop on the same test)."""
        n = self.sizes
        x, r = ca.MX.sym("x", n["nx"]), ca.MX.sym("r", n["nr"])
        m, dt = ca.MX.sym("m", n["nm"]), ca.MX.sym("dt")
        z = m[:n["nz"]]
        ll, lu = m[n["nz"]:n["nz"] + n["nl"]], m[n["nz"] + n["nl"]:n["nz"] + n["nl"] + n["nh"]]
        mu = res = ca.MX(0)
        exit_mu, guarded = self.exit_mu, self.guarded_iteration()
        for _ in range(self.outer):
            d = self.linearize(z, x, r)
            z, ll, lu = self.start(z, ll, lu)
            z, ll, lu, mu, res = self.iteration(z, ll, lu, d)
            for _ in range(self.iterations - 1):
                if exit_mu is None:
                    z, ll, lu, mu, res = self.iteration(z, ll, lu, d)
                else:
                    done = ca.logic_and(mu <= exit_mu, res <= RES_TOL)
                    z, ll, lu, mu, res = guarded(done, z, ll, lu, mu, res, d)
        size = ca.sum1(ca.fabs(z)) + ca.sum1(ca.fabs(ll)) + ca.sum1(ca.fabs(lu))
        ok = ca.logic_and(ca.logic_and(mu <= MU_TOL, res <= RES_TOL), size < 1e300)
        u, m_next = self.finish(z, ll, lu, m, ok)
        return ca.Function(name, [x, r, m, dt], [u, m_next], ["x", "r", "m", "dt"],
                           ["u", "m_next"])


def _linearize(law: PredictiveLaw, qp: StageQP, params) -> ca.Function:
    sys, nx, nu, N = law.system, law.nx, law.nu, law.N
    zb, x, r = ca.SX.sym("z_bar", law.nz), ca.SX.sym("x", nx), ca.SX.sym("r", len(law.reference))
    w = nx + nu
    us = [zb[k * w:k * w + nu] for k in range(N)]
    xs = [x] + [zb[k * w + nu:(k + 1) * w] for k in range(N)]
    xd = [r[j * nx:(j + 1) * nx] for j in range(N + 1)]
    ud = [r[nx * (N + 1) + j * nu:nx * (N + 1) + (j + 1) * nu] for j in range(N)]
    P = ca.reshape(r[nx * (N + 1) + nu * N:], nx, nx)
    P = 0.5 * (P + P.T)
    step = rk4_function(sys)
    xv, uv = ca.SX.sym("xv", nx), ca.SX.sym("uv", nu)
    nxt = step(xv, uv, ca.DM(list(params)), law.dt)
    jac = ca.Function("flatctl_mpc_jac", [xv, uv], [ca.jacobian(nxt, xv), ca.jacobian(nxt, uv),
                                                     nxt])
    A, B, c = [], [], []
    for k in range(N):
        a, b, f = jac(xs[k], us[k])
        A.append(a)
        B.append(b)
        c.append(f - ca.mtimes(a, xs[k]) - ca.mtimes(b, us[k]))
    q = [-ca.mtimes(law.Q, xd[k]) for k in range(1, N)] + [-ca.mtimes(P, xd[N])]
    rr = [-ca.mtimes(law.R, ud[k]) for k in range(N)]
    d = qp.pack(x, A, B, c, q, rr, P)
    return ca.Function("flatctl_mpc_linearize", [zb, x, r], [d], ["z_bar", "x", "r"], ["d"])


def _finish(law: PredictiveLaw, qp: StageQP) -> ca.Function:
    nz, nu, N = law.nz, law.nu, law.N
    (il, _), (ih, _) = qp.lower, qp.upper
    nl, nh = il.size, ih.size
    z, ll, lu = ca.SX.sym("z", nz), ca.SX.sym("ll", nl), ca.SX.sym("lu", nh)
    m, ok = ca.SX.sym("m", len(law.memory)), ca.SX.sym("ok")
    zb, llb, lub = m[:nz], m[nz:nz + nl], m[nz + nl:nz + nl + nh]
    status, fails, clips = m[-3], m[-2], m[-1]
    pick = lambda a, b: ca.if_else(ok, a, b)
    u_raw = pick(z[:nu], zb[:nu])
    parts = []
    for i in range(nu):          # clip on the finite sides only (C holds no infinity)
        ui = u_raw[i]
        if math.isfinite(law.u_lo[i]):
            ui = ca.fmax(ui, float(law.u_lo[i]))
        if math.isfinite(law.u_hi[i]):
            ui = ca.fmin(ui, float(law.u_hi[i]))
        parts.append(ui)
    u = ca.vertcat(*parts)
    clipped = ca.SX(0)
    for i in range(nu):
        clipped = ca.fmax(clipped, u[i] != u_raw[i])

    def shifted(v, per_stage):
        if per_stage == 0:
            return v
        return ca.vertcat(v[per_stage:], v[v.numel() - per_stage:])
    w = nz // N
    m_next = ca.vertcat(shifted(pick(z, zb), w), shifted(pick(ll, llb), nl // N),
                        shifted(pick(lu, lub), nh // N), 1 - ok, fails + 1 - ok,
                        clips + clipped)
    del status
    return ca.Function("flatctl_mpc_finish", [z, ll, lu, m, ok], [u, m_next],
                       ["z", "ll", "lu", "m", "ok"], ["u", "m_next"])


def build_solver(law: PredictiveLaw, plant_params, iterations: int, outer: int,
                 exit_mu: float | None) -> MPCSolver:
    """The solver of ``law`` for the plant parameters: the QP's structure from the RK4
    step's Jacobian (its constant entries built in), the four pieces, the counts."""
    step = rk4_function(law.system)
    xv, uv = ca.SX.sym("x", law.nx), ca.SX.sym("u", law.nu)
    nxt = step(xv, uv, ca.DM(list(plant_params)), law.dt)
    A_fixed, B_fixed = _fixed_entries(ca.jacobian(nxt, xv)), _fixed_entries(
        ca.jacobian(nxt, uv))
    qp = StageQP(law.nx, law.nu, law.N, A_fixed, B_fixed, law.Q, law.R, *law.bounded())
    return MPCSolver(law, qp, _linearize(law, qp, plant_params),
                     qp.start(START_MARGIN, START_MU), qp.iteration(), _finish(law, qp),
                     iterations, outer, exit_mu)
