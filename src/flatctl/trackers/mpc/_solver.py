"""The solver of the nonlinear MPC of section 3.1: multiple shooting, Gauss-Newton RTI or SQP,
flatctl's own Riccati interior point.

One step of :class:`MPCTracker` (the problem is :class:`~flatctl.trackers.mpc.PredictiveLaw`):

1. **linearize** (SX): at the warm start z_bar (the last plan shifted by one step) with
   x_0 = x measured, A_j, B_j = the exact Jacobians of the RK4 step of
   :func:`flatctl.compile.plant_step` (the step planning and simulation use: RK4 of a
   continuous model, the update of a discrete one) and
   c_j = F(x_bar_j, u_bar_j) - A_j x_bar_j - B_j u_bar_j; the cost is already quadratic, so
   Gauss-Newton's Hessian is exact: Q, R and the terminal P of the reference row;
2. **solve the QP** by :class:`~flatctl.trackers.mpc.StageQP`: an interior start from
   the warm primal and dual (:meth:`~flatctl.trackers.mpc.StageQP.start`), then
   Riccati-based Mehrotra iterations, each returning the iterate's largest
   complementarity product mu, its largest dynamics residual res and its largest
   stationarity residual stat; after every iteration (with the early exit, the default)
   the **polish** (:mod:`~flatctl.trackers.mpc._polish`: the iterate's active set, the
   equality-constrained QP on it, checked as the QP's KKT point) -- the QP ends once a
   polished point verifies, which warm-started is after the first iteration at most
   steps. The iterations end once mu <= :data:`EXIT_MU`, res <= :data:`RES_TOL` and
   stat <= :data:`STAT_TOL`; a QP not solved (the test of 4) after ``iterations`` goes
   on, up to ``max_iterations``, until it is -- the cold start of a run, a large
   disturbance; after the last iteration the polish has all its rounds.
   ``early_exit=False``: exactly ``iterations``, then the polish's rounds, a fixed
   cost. The state bounds are soft (an exact L1 penalty of weight :data:`SOFT_WEIGHT`
   times the largest weight), the input bounds hard;
3. ``method="rti"`` stops there (the real-time iteration: one QP per step);
   ``method="sqp"`` repeats 1-2 ``sqp_iterations`` times at the new iterate (full steps,
   the SQP solution when it has converged);
4. **finish** (SX): the QP is *solved* when its polish verified, or when the iterate is
   finite with mu <= :data:`MU_TOL`, res <= RES_TOL and stat <= STAT_TOL. Then u = the
   plan's first input. Else the **fallback** (status 1, fails + 1): the last iterate when
   it is finite and primal feasible (res <= RES_TOL; the bounds hold at every iterate) --
   its first input, and it is the next warm start --, or else the previous plan's input
   for this step (the first input of z_bar), the previous plan kept, shifted. Either way u
   is clipped into the input bounds (the solver keeps them, so nothing is clipped; every
   clip is counted), and the memory becomes the plan shifted by one step with the
   counters ``status`` (0 solved, 1 fallback), ``fails``, ``clips``.

The composed step ``(x, r, m, dt) -> (u, m_next)`` is one CasADi Function (MX calling the
SX pieces; the iterations after the first behind a CasADi conditional): the reference run
in CasADi's VM. :attr:`MPCSolver.c_step` gives the same pieces to the C toolchain
(:class:`flatctl._c.IterativeStep`), which writes the tracker's native step and, through
:func:`flatctl.codegen.generate_c`, the robot's C: all three run the loop rule of
:meth:`flatctl._c.IterativeStep.loop`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..._c import IterativeStep
from ...compile import plant_step
from ._polish import POLISH_ROUNDS, polish_function
from ._problem import PredictiveLaw
from ._qp import StageQP

__all__ = ["EXIT_MU", "ITERATIONS", "MAX_ITERATIONS", "METHODS", "MU_TOL", "RES_TOL",
           "SOFT_WEIGHT", "SQP_ITERATIONS", "STAT_TOL", "MPCSolver", "build_solver"]

#: Interior-point iterations per QP (each one Riccati factorization and two solves): with
#: the early exit, the most a QP that is solved by then runs ...
ITERATIONS = 10
#: ... and the most any QP runs (one not solved after ITERATIONS goes on until it is).
MAX_ITERATIONS = 50
#: SQP iterations per step of ``method="sqp"``.
SQP_ITERATIONS = 8
#: A QP counts as solved when its largest complementarity product is at most this ...
MU_TOL = 1e-6
#: ... the linearized dynamics hold within this (their largest violation) ...
RES_TOL = 1e-6
#: ... and the Lagrangian's gradient (inputs and soft slacks) is at most this.
STAT_TOL = 1e-6
#: A QP stops iterating once its largest complementarity product is at most this (ten
#: times below MU_TOL, so a QP that stops is solved with a margin), its residual at most
#: RES_TOL and its stationarity residual at most STAT_TOL.
EXIT_MU = 1e-7
#: The weight of the soft state bounds' L1 penalty, per unit of violation, relative to the
#: largest entry of Q and R (at least 1): above every multiplier a hard state bound has on
#: the problems flatctl solves (they are the cost's sensitivity to the bound: the weights
#: times errors summed over the horizon), so that wherever the hard QP is feasible the
#: soft one has its solution (exact penalty), and a state outside its bound is steered
#: back instead of failing every QP.
SOFT_WEIGHT = 1e4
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
    ``iteration(z, ll, lu, d) -> (z, ll, lu, mu, res, stat)``,
    ``polish(z, ll, lu, d, act, first) -> (z, ll, lu, ok, act_next)`` (one round),
    ``finish(z, ll, lu, m, ok, feasible) -> (u, m_next)``; ``iterations`` interior-point
    iterations per QP that is solved by then, at most ``max_iterations`` (exactly
    ``iterations`` when ``exit_mu`` is None), ``outer`` QPs per step (1 for RTI).
    """

    law: PredictiveLaw
    qp: StageQP
    linearize: ca.Function
    start: ca.Function
    iteration: ca.Function
    polish: ca.Function
    finish: ca.Function
    iterations: int
    outer: int
    exit_mu: float | None = EXIT_MU
    max_iterations: int = MAX_ITERATIONS

    @property
    def sizes(self) -> dict[str, int]:
        law = self.law
        nzf, nlf, nh = self.qp.iterate_sizes
        return {"nx": law.nx, "nu": law.nu, "nr": len(law.reference), "nm": len(law.memory),
                "nz": nzf, "nl": nlf, "nh": nh, "nd": self.qp.nd,
                "na": int(self.qp.lower[0].size + self.qp.upper[0].size)}

    @property
    def cap(self) -> int:
        """The most interior-point iterations a QP runs."""
        return self.iterations if self.exit_mu is None else self.max_iterations

    @property
    def c_step(self) -> IterativeStep:
        """The pieces as the C toolchain's iterative step (what the native step and the
        generated C are written from)."""
        law = self.law
        error_u = tuple(float(np.clip(0.0, lo, hi)) for lo, hi in zip(law.u_lo, law.u_hi))
        return IterativeStep(self.linearize, self.start, self.iteration, self.finish,
                             self.sizes, self.iterations, self.outer, self.exit_mu, MU_TOL,
                             RES_TOL, polish=self.polish, polish_rounds=POLISH_ROUNDS,
                             max_iterations=self.cap,
                             stat_tol=STAT_TOL, error_input=error_u)

    def step_function(self, name: str = "flatctl_mpc_step") -> ca.Function:
        """``(x, r, m, dt) -> (u, m_next)`` as one MX Function (dt is checked, not used:
        the model's step is the tracker's dt): the pieces composed by the loop rule of
        :class:`flatctl._c.IterativeStep` -- with ``exit_mu`` set, after every
        iteration a polish round, the QP ending once one verifies; the iterations end
        once mu <= ``exit_mu``, res <= RES_TOL and stat <= STAT_TOL, or, after
        ``iterations``, once the iterate is solved (mu <= MU_TOL, same residuals), at
        most ``max_iterations``; then the polish's remaining rounds. Without, exactly
        ``iterations``, then the polish."""
        return self.c_step.function(name)


def _linearize(law: PredictiveLaw, qp: StageQP, params) -> ca.Function:
    sys, nx, nu, N = law.system, law.nx, law.nu, law.N
    # z~ holds the plan and the soft slacks: the linearization reads the plan
    zf, x, r = (ca.SX.sym("z_bar", qp.iterate_sizes[0]), ca.SX.sym("x", nx),
                ca.SX.sym("r", len(law.reference)))
    zb = zf[:law.nz]
    w = nx + nu
    us = [zb[k * w:k * w + nu] for k in range(N)]
    xs = [x] + [zb[k * w + nu:(k + 1) * w] for k in range(N)]
    xd = [r[j * nx:(j + 1) * nx] for j in range(N + 1)]
    ud = [r[nx * (N + 1) + j * nu:nx * (N + 1) + (j + 1) * nu] for j in range(N)]
    P = ca.reshape(r[nx * (N + 1) + nu * N:], nx, nx)
    P = 0.5 * (P + P.T)
    step = plant_step(sys)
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
    return ca.Function("flatctl_mpc_linearize", [zf, x, r], [d], ["z_bar", "x", "r"], ["d"])


def _shift(v, blocks):
    """Each block (length, per stage) of ``v`` shifted one stage, its last stage held."""
    out, pos = [], 0
    for length, per_stage in blocks:
        part = v[pos:pos + length]
        pos += length
        out.append(part if per_stage == 0 else
                   ca.vertcat(part[per_stage:], part[length - per_stage:]))
    return ca.vertcat(*out)


def _finish(law: PredictiveLaw, qp: StageQP) -> ca.Function:
    nu, N = law.nu, law.N
    nzf, nlf, nh = qp.iterate_sizes
    rl, ru = qp.soft_rows
    nl = qp.lower[0].size
    z, ll, lu = ca.SX.sym("z", nzf), ca.SX.sym("ll", nlf), ca.SX.sym("lu", nh)
    m, ok, feasible = ca.SX.sym("m", len(law.memory)), ca.SX.sym("ok"), ca.SX.sym("feasible")
    zb, llb, lub = m[:nzf], m[nzf:nzf + nlf], m[nzf + nlf:nzf + nlf + nh]
    fails, clips = m[-2], m[-1]
    keep = ca.logic_or(ok, feasible)      # solved, or the last iterate is a fallback
    pick = lambda a, b: ca.if_else(keep, a, b)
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
    primal = [(law.nz, law.nz // N), (rl.size, rl.size // N), (ru.size, ru.size // N)]
    dual = [(nl, nl // N), (rl.size, rl.size // N), (ru.size, ru.size // N)]
    m_next = ca.vertcat(_shift(pick(z, zb), primal), _shift(pick(ll, llb), dual),
                        _shift(pick(lu, lub), [(nh, nh // N)]), 1 - ok, fails + 1 - ok,
                        clips + clipped)
    return ca.Function("flatctl_mpc_finish", [z, ll, lu, m, ok, feasible], [u, m_next],
                       ["z", "ll", "lu", "m", "ok", "feasible"], ["u", "m_next"])


def build_solver(law: PredictiveLaw, plant_params, iterations: int, outer: int,
                 exit_mu: float | None, max_iterations: int = MAX_ITERATIONS) -> MPCSolver:
    """The solver of ``law`` for the plant parameters: the QP's structure from the RK4
    step's Jacobian (its constant entries built in), the pieces, the counts."""
    step = plant_step(law.system)
    xv, uv = ca.SX.sym("x", law.nx), ca.SX.sym("u", law.nu)
    nxt = step(xv, uv, ca.DM(list(plant_params)), law.dt)
    A_fixed, B_fixed = _fixed_entries(ca.jacobian(nxt, xv)), _fixed_entries(
        ca.jacobian(nxt, uv))
    soft_lower, soft_upper = law.soft()
    weight = SOFT_WEIGHT * max(1.0, float(np.abs(law.Q).max()), float(np.abs(law.R).max()))
    qp = StageQP(law.nx, law.nu, law.N, A_fixed, B_fixed, law.Q, law.R, *law.bounded(),
                 soft_lower=soft_lower, soft_upper=soft_upper, soft_weight=weight)
    return MPCSolver(law, qp, _linearize(law, qp, plant_params),
                     qp.start(START_MARGIN, START_MU), qp.iteration(),
                     polish_function(qp, RES_TOL, STAT_TOL), _finish(law, qp),
                     iterations, outer, exit_mu, max(max_iterations, iterations))
