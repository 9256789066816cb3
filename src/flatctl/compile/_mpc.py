"""The nonlinear MPC tracker of section 3.1, compiled: multiple shooting, Gauss-Newton RTI or
SQP, flatctl's own Riccati interior point, native C.

One step of :class:`MPCTracker` (the problem is :class:`flatctl.laws.PredictiveLaw`):

1. **linearize** (SX): at the warm start z_bar (the last plan shifted by one step) with
   x_0 = x measured, A_j, B_j = the exact Jacobians of the RK4 step of
   :func:`flatctl.compile.rk4_function` (the step planning and simulation use) and
   c_j = F(x_bar_j, u_bar_j) - A_j x_bar_j - B_j u_bar_j; the cost is already quadratic, so
   Gauss-Newton's Hessian is exact: Q, R and the terminal P of the reference row;
2. **solve the QP** by :class:`flatctl.compile._riccati.StageQP`: an interior start from
   the warm primal and dual (:meth:`~flatctl.compile._riccati.StageQP.start`), then at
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
SX pieces; the iterations after the first behind a CasADi conditional, a branch in C);
the Python path runs it as C, built
like every compiled law (:func:`flatctl.compile.casadi_source`,
:func:`flatctl.compile.build_shared`, a CasADi ``external`` behind a ``FunctionBuffer``)
-- or in CasADi's VM without a compiler. :func:`flatctl.codegen.generate_c` writes the same
pieces with flatctl's own emitter (:attr:`MPCTracker.solver`).
"""

from __future__ import annotations

import functools
import hashlib
import math
import warnings
from collections.abc import Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from ..errors import CallError, CodegenError, InputError, ModelError
from ..laws import COUNTERS, PredictiveLaw, predictive_law
from ..symbolic import System, plain_number
from . import _build as cbuild
from . import _mpc_c
from ._integrators import rk4_function
from ._lqr import _check_reference, _uniform_step, discrete_jacobians
from ._riccati import StageQP, riccati_gains

__all__ = ["EXIT_MU", "ITERATIONS", "METHODS", "MU_TOL", "RES_TOL", "SQP_ITERATIONS", "MPCSolver",
           "MPCTracker", "mpc_tracker"]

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

    # ------------------------------------------------------------ C (flatctl's emitter)
    def c_pieces(self, name: str, prec) -> list[str]:
        """The static C functions of the pieces (:mod:`flatctl.compile._mpc_c`)."""
        return _mpc_c.solver_pieces(self, name, prec)

    def c_loop(self, name: str, indent: str = "    ") -> list[str]:
        """The C lines of the step's QPs, the loop of :meth:`step_function`."""
        return _mpc_c.solver_loop(self, name, indent)

    def c_defines(self, name: str) -> str:
        """``NAME_MU_TOL``, ``NAME_RES_TOL`` and (with an exit) ``NAME_EXIT_MU``."""
        return _mpc_c.tolerances(self, name)

    def c_multipliers(self, index: str) -> str:
        """``, ll[index], lu[index]`` for the multiplier arrays the problem has."""
        return _mpc_c.multipliers(self, index)

    def c_iterates(self, memory: str, indent: str = "    ") -> tuple[str, list[str]]:
        """(the two iterates' arrays to declare as double, the lines loading the first
        from the carried memory ``memory``)."""
        return _mpc_c.iterate_arrays(self), _mpc_c.load_iterate(self, memory, indent)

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
        :func:`flatctl.codegen.generate_c` breaks out of its loop on the same test)."""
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


def _plant_params(sys: System, reference, params) -> tuple[float, ...]:
    """The plant's parameter values: ``params`` (a mapping by name or a sequence in
    ``sys.parameters`` order), else the reference's own; finite, one per parameter."""
    names = sys.parameter_names
    if params is None:
        values = list(np.ravel(reference.params))
    elif isinstance(params, Mapping):
        unknown = sorted(set(map(str, params)) - set(names))
        missing = [n for n in names if n not in params]
        if unknown or missing:
            raise ModelError(f"params must give exactly the parameters {list(names)} of "
                             f"{sys.name!r}; unknown {unknown}, missing {missing}. Fix: "
                             "params={name: value, ...} for each of them.")
        values = [params[n] for n in names]
    else:
        values = list(np.ravel(np.asarray(params, dtype=object)))
    out = []
    for name, v in zip(names, values):
        v = plain_number(v)
        if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) \
                or not math.isfinite(float(v)):
            raise ModelError(f"params[{name!r}] must be a finite number; got {v!r}. Fix: "
                             "give its value, e.g. 1.0.")
        out.append(float(v))
    if len(values) != len(names):
        raise ModelError(f"params needs {len(names)} values {list(names)} of {sys.name!r}; "
                         f"got {len(values)}. Fix: one value per parameter, in that order, "
                         "or a mapping by name.")
    return tuple(out)


def _terminal(sys: System, terminal) -> np.ndarray:
    """A fixed terminal weight: nx x nx, finite, symmetric positive semidefinite."""
    n = sys.nstates
    try:
        P = np.array(terminal, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"terminal must be an {n} x {n} matrix of numbers; got "
                         f"{terminal!r:.60}.") from None
    if P.shape != (n, n) or not np.all(np.isfinite(P)) \
            or np.linalg.eigvalsh(0.5 * (P + P.T)).min() < -1e-12:
        raise ModelError(f"terminal must be a finite positive semidefinite {n} x {n} matrix "
                         f"(the weight of the last predicted state); got shape {P.shape}. "
                         "Fix: e.g. terminal=Q, or leave it out (the TV-LQR cost-to-go).")
    return P


#: The exported name of the native step (one per library: each tracker loads its own).
NATIVE_NAME = "flatctl_mpc_step"


@dataclass(frozen=True)
class _NativeKey:
    """What the native C of a solver is made of, by digest (equal pieces, equal C)."""

    digest: str
    solver: MPCSolver = field(compare=False, hash=False)


@functools.lru_cache(maxsize=16)
def _native_loaded(key: _NativeKey) -> ca.Function:
    path = cbuild.build_shared(_mpc_c.native_source(key.solver, NATIVE_NAME), "flatctl_mpc")
    return ca.external(NATIVE_NAME, str(path))


def _native(solver: MPCSolver) -> ca.Function:
    """The step as the emitter's C (:func:`flatctl.compile._mpc_c.native_source`) in a
    cached shared library, loaded as a CasADi external. Writing the C takes ~0.5 s for
    N = 20; a tracker whose pieces serialize to the same text (~40 ms to tell) reuses the
    library loaded in this process."""
    text = "".join(f.serialize() for f in (solver.linearize, solver.start, solver.iteration,
                                           solver.finish))
    text += repr((sorted(solver.sizes.items()), solver.iterations, solver.outer,
                  solver.exit_mu))
    return _native_loaded(_NativeKey(hashlib.sha256(text.encode()).hexdigest(), solver))


class MPCTracker:
    """Nonlinear MPC tracking a reference (see the module); made by :func:`mpc_tracker`.

    Follows :class:`~flatctl.compile.StatefulController`: ``step(x, r, dt)`` returns u
    and advances the memory (the warm start and the counters); :meth:`reference_rows`
    gives the rows r at the sample times (the reference window and the terminal weight),
    which :func:`flatctl.sim.simulate` uses. ``.function`` is ``(x, r, m, dt) -> (u,
    m_next)``: the native C (an External: simulation runs it from CasADi's VM, one call
    per step) or, without a compiler, the MX function itself.

    Attributes
    ----------
    law : PredictiveLaw
    solver : MPCSolver
        The SX pieces (what generated C is made of).
    method : {'rti', 'sqp'}
    system, trajectory, dt, N, terminal
    """

    #: (builder, arguments) when made by the public builder: plain data that pickles, so
    #: a sweep's workers can build the tracker again (see :func:`flatctl.sim.sweep`).
    recipe: tuple | None = None

    def __init__(self, sys: System, reference, Q, R, *, N: int, dt: float,
                 bounds: Mapping | None = None, method: str = "rti",
                 iterations: int = ITERATIONS, sqp_iterations: int = SQP_ITERATIONS,
                 terminal=None, outputs=None, params=None, backend: str = "auto",
                 early_exit: bool = True):
        _check_reference(sys, reference)
        if method not in METHODS:
            raise ModelError(f"method must be one of {METHODS}; got {method!r}. Fix: 'rti' "
                             "(one QP per step) or 'sqp' (iterated).")
        for label, value in (("iterations", iterations), ("sqp_iterations", sqp_iterations)):
            if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) \
                    or not 1 <= value <= 100:
                default = ITERATIONS if label == "iterations" else SQP_ITERATIONS
                raise ModelError(f"{label} must be an integer in 1..100; got {value!r}. Fix: "
                                 f"e.g. {label}={default}.")
        iterations, sqp_iterations = int(iterations), int(sqp_iterations)
        if backend not in ("auto", "c", "vm"):
            raise ModelError(f"backend must be one of ('auto', 'c', 'vm'); got {backend!r}.")
        if not isinstance(early_exit, (bool, np.bool_)):
            raise ModelError(f"early_exit must be True or False; got {early_exit!r}. Fix: "
                             "True (stop a QP once solved) or False (always `iterations`).")
        self._law = predictive_law(sys, Q, R, N=N, dt=dt, bounds=bounds, outputs=outputs)
        self.system, self.trajectory, self.method = sys, reference, method
        self.dt, self.N = float(dt), int(N)
        self.plant_params = _plant_params(sys, reference, params)
        self.terminal = None if terminal is None else _terminal(sys, terminal)
        self._solver = self._build_solver(iterations, 1 if method == "rti" else sqp_iterations,
                                          EXIT_MU if early_exit else None)
        self._mx = self._solver.step_function()
        self._function, self._backend = self._compiled(backend)
        self._setup_buffers()
        self._rows_cache: dict = {}

    # ------------------------------------------------------------ building
    def _build_solver(self, iterations: int, outer: int, exit_mu: float | None) -> MPCSolver:
        law = self._law
        step = rk4_function(self.system)
        xv, uv = ca.SX.sym("x", law.nx), ca.SX.sym("u", law.nu)
        nxt = step(xv, uv, ca.DM(list(self.plant_params)), law.dt)
        A_fixed, B_fixed = _fixed_entries(ca.jacobian(nxt, xv)), _fixed_entries(
            ca.jacobian(nxt, uv))
        qp = StageQP(law.nx, law.nu, law.N, A_fixed, B_fixed, law.Q, law.R, *law.bounded())
        return MPCSolver(law, qp, _linearize(law, qp, self.plant_params),
                         qp.start(START_MARGIN, START_MU), qp.iteration(),
                         _finish(law, qp), iterations, outer, exit_mu)

    def _compiled(self, backend: str):
        if backend == "vm" or (backend == "auto" and cbuild.find_compiler() is None):
            return self._mx, "vm"
        try:
            return _native(self._solver), "c"
        except CodegenError as exc:
            if backend == "c":
                raise
            warnings.warn(f"Using CasADi's virtual machine for the MPC: {exc}", RuntimeWarning,
                          stacklevel=3)
            return self._mx, "vm"

    def _setup_buffers(self) -> None:
        n = self._solver.sizes
        self._x, self._r, self._dt = np.zeros(n["nx"]), np.zeros(n["nr"]), np.zeros(1)
        self._u = np.zeros(n["nu"])
        self._mem = (np.zeros(n["nm"]), np.zeros(n["nm"]))
        self._phase, self._memory_set = 0, False
        self._buffers, self._runs = [], []
        for phase in (0, 1):
            buf, run = self._function.buffer()
            for i, arr in enumerate((self._x, self._r, self._mem[phase], self._dt)):
                buf.set_arg(i, memoryview(arr))  # type: ignore[arg-type]
            for i, arr in enumerate((self._u, self._mem[1 - phase])):
                buf.set_res(i, memoryview(arr))  # type: ignore[arg-type]
            self._buffers.append(buf)
            self._runs.append(run)

    # ------------------------------------------------------------ protocol
    @property
    def law(self) -> PredictiveLaw:
        return self._law

    @property
    def params(self) -> Mapping[str, float]:
        """The numbers baked in: horizon, step, the most interior-point iterations per QP,
        QPs per step, and the exit complementarity (0: none, a fixed count) -- the weights
        are ``law.Q``, ``law.R``."""
        return {"N": float(self.N), "dt": self.dt,
                "iterations": float(self._solver.iterations),
                "sqp_iterations": float(self._solver.outer),
                "exit_mu": float(self._solver.exit_mu or 0.0)}

    @property
    def function(self) -> ca.Function:
        """``(x, r, m, dt) -> (u, m_next)``: the native C (flatctl's emitter, loaded as a
        CasADi external) or, without a compiler, :attr:`vm_function`."""
        return self._function

    @property
    def vm_function(self) -> ca.Function:
        """The same step as CasADi's MX function of the SX pieces, run in CasADi's VM:
        the reference the native and the generated C are checked against."""
        return self._mx

    @property
    def default_reference(self) -> np.ndarray | None:
        return None

    @property
    def solver(self) -> MPCSolver:
        return self._solver

    @property
    def backend(self) -> str:
        return self._backend

    @property
    def stateful(self) -> bool:
        return True

    @property
    def labels(self) -> tuple[str, str]:
        return ("state", "ref")

    def initial_memory(self, r) -> np.ndarray:
        """The cold start from a reference row: the plan z = the reference window, zero
        multipliers (the interior start raises them), zero counters."""
        law = self._law
        r = self._vector(r, self._r.size, "reference row")
        nx, nu, N = law.nx, law.nu, law.N
        xd = r[:nx * (N + 1)].reshape(N + 1, nx)
        ud = r[nx * (N + 1):nx * (N + 1) + nu * N].reshape(N, nu)
        z = np.concatenate([np.r_[ud[k], xd[k + 1]] for k in range(N)])
        return np.concatenate([z, np.zeros(len(law.memory) - z.size)])

    def reset(self, m0=None) -> None:
        """Forget the memory (None: cold start from the next reference row) or set it."""
        if m0 is None:
            self._memory_set = False
            return
        self._mem[self._phase][...] = self._vector(m0, self._mem[0].size, "memory")
        self._memory_set = True

    @property
    def memory(self) -> np.ndarray | None:
        return self._mem[self._phase].copy() if self._memory_set else None

    @property
    def counters(self) -> dict[str, int] | None:
        """``{'status', 'fails', 'clips'}`` of the carried memory, or None before a step.

        Only :meth:`step` advances it: :func:`flatctl.sim.simulate` runs
        :attr:`function` and leaves the tracker as it was -- a run's counters are the
        last column of its memory, ``res.memory[-3:, -1]`` (status, fails, clips)."""
        m = self.memory
        return None if m is None else {k: int(v) for k, v in zip(COUNTERS, m[-3:])}

    @property
    def plan(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The carried plan (shifted one step): states (nx, N) and inputs (nu, N)."""
        m = self.memory
        if m is None:
            return None
        law = self._law
        z = m[:law.nz].reshape(law.N, law.nx + law.nu)
        return z[:, law.nu:].T.copy(), z[:, :law.nu].T.copy()

    def step(self, x, r, dt: float) -> np.ndarray:
        """One sample: u, and the memory advanced (warm start shifted, counters).

        A QP that is not solved gives the documented fallback (the previous plan's input,
        within the bounds) and counts in ``counters['fails']``; it does not raise.

        Raises
        ------
        InputError
            A wrong shape or a non-finite x or r (named), dt not the tracker's dt.
        """
        if not (isinstance(dt, (int, float)) and not isinstance(dt, bool)
                and math.isfinite(dt) and abs(dt - self.dt) <= 1e-9 * self.dt):
            raise InputError(f"The MPC predicts with dt = {self.dt!r} s; step got dt = {dt!r}. "
                             "Fix: run it at its own sample time.")
        self._load(self._x, x, "state")
        self._load(self._r, r, "reference row")
        phase = self._phase
        if not self._memory_set:
            self._mem[phase][...] = self.initial_memory(self._r)
        self._dt[0] = self.dt
        self._runs[phase]()
        self._phase, self._memory_set = 1 - phase, True
        return self._u.copy()

    def __call__(self, x, r=None) -> np.ndarray:
        raise CallError("MPCTracker carries a warm start between samples: call "
                        "step(x, r, dt), not the tracker itself.")

    def _load(self, buf: np.ndarray, value, what: str) -> None:
        """Copy ``value`` into ``buf``: a real array of the right shape and finite entries
        takes the fast path (one copy, one sum); anything else the checks of _vector."""
        kind = getattr(getattr(value, "dtype", None), "kind", "")
        if kind in ("f", "i", "u") and value.shape == buf.shape:
            buf[...] = value
            if math.isfinite(float(buf.sum())):
                return
        buf[...] = self._vector(value, buf.size, what)

    def _vector(self, value, size: int, what: str) -> np.ndarray:
        arr = np.asarray(value)
        if arr.dtype.kind not in "fiu":
            raise InputError(f"{what}: expected real numbers; got dtype {arr.dtype}.")
        arr = arr.astype(float).ravel()
        if arr.size != size:
            raise InputError(f"{what} must have {size} entries; got shape {np.shape(value)}.")
        if not np.all(np.isfinite(arr)):
            i = int(np.argmin(np.isfinite(arr)))
            names = self._law.state_names if what == "state" else self._law.reference_names
            label = names[i] if what != "memory" else self._law.memory_names[i]
            raise InputError(f"{what}[{i}] ({label}) is {arr[i]}; every entry must be finite.")
        return arr

    # ------------------------------------------------------------ references
    def reference_rows(self, reference, times) -> np.ndarray:
        """Rows (len(times), nr) at the sample ``times`` (spaced by the tracker's dt): the
        window x_d, u_d over the horizon (continued past the reference's tf as a trajectory
        of the model: :meth:`_window_reference`) and the terminal weight P (the TV-LQR
        cost-to-go at the window's end along the same reference, P = Q at its last time,
        or the fixed ``terminal``). ``reference`` None: the tracker's."""
        reference = self.trajectory if reference is None else reference
        _check_reference(self.system, reference)
        times = np.asarray(times, dtype=float)
        if times.size > 1 and abs(_uniform_step(times) - self.dt) > 1e-9 * self.dt:
            raise ModelError(f"The MPC predicts with dt = {self.dt!r} s but the samples are "
                             f"{_uniform_step(times)!r} s apart. Fix: simulate with dt="
                             f"{self.dt!r}, or build the tracker for that dt.")
        key = (id(reference), times.size, float(times[0]))
        hit = self._rows_cache.get(key)
        if hit is not None and hit[0] is reference:
            return hit[1]
        law, N, nx = self._law, self.N, self._law.nx
        ext = times[0] + np.arange(times.size + N) * self.dt
        X, U = self._window_reference(reference, ext)
        if self.terminal is None:
            A, B = discrete_jacobians(self.system, X, U, self.dt, self.plant_params)
            _, P = riccati_gains(A[:-1], B[:-1], law.Q, law.R, law.Q)
            Pw = P.reshape(ext.size, nx * nx)
        else:
            Pw = np.broadcast_to(self.terminal.ravel(), (ext.size, nx * nx))
        rows = np.empty((times.size, len(law.reference)))
        for k in range(times.size):
            rows[k] = np.concatenate([X[:, k:k + N + 1].T.ravel(), U[:, k:k + N].T.ravel(),
                                      Pw[min(k + N, ext.size - 1)]])
        rows.setflags(write=False)
        self._rows_cache = {key: (reference, rows)}
        return rows

    def _window_reference(self, reference, ext: np.ndarray):
        """x_d, u_d at ``ext``; past the reference's tf it goes on as a trajectory of the
        model -- the last input held, the state stepped by the same RK4 step -- because the
        final state held with zero inputs (``Trajectory.at`` there) is not one for most
        models (a pendulum held off its rest angle, a unicycle at speed standing still),
        and a window reaching past tf would steer toward it."""
        inside = ext <= reference.tf + 1e-12
        X, U = (np.array(a) for a in reference.at(ext[inside]))
        if inside.all():
            return X, U
        step = rk4_function(self.system)
        x, u = reference.states[:, -1], reference.inputs[:, -1]
        t_prev, xs = reference.tf, []
        for t in ext[~inside]:
            x = np.asarray(step(x, u, list(self.plant_params), t - t_prev)).ravel()
            t_prev = t
            xs.append(x)
        return (np.hstack([X, np.array(xs).T]),
                np.hstack([U, np.repeat(u.reshape(-1, 1), (~inside).sum(), axis=1)]))

    def to_spec(self) -> dict:
        law = self._law
        return {"kind": "mpc", "law": law.name,
                "params": {k: float(v) for k, v in self.params.items()},
                "options": {**law.to_json(), "method": self.method,
                            "terminal": "tv-lqr" if self.terminal is None else "fixed"}}

    def __repr__(self) -> str:
        b = self._law.to_json()["bounds"]
        return (f"MPCTracker({self.system.name!r}, {self.method}, N={self.N}, dt={self.dt:g}, "
                f"{'at most ' if self._solver.exit_mu is not None else ''}"
                f"{self._solver.iterations} interior-point iterations, bounds={b}, "
                f"backend={self._backend!r})")


def mpc_tracker(sys: System, reference, Q, R, *, N: int, dt: float,
                bounds: Mapping | None = None, method: str = "rti",
                iterations: int = ITERATIONS, sqp_iterations: int = SQP_ITERATIONS,
                terminal=None, outputs=None, params=None,
                backend: str = "auto", early_exit: bool = True) -> MPCTracker:
    """Nonlinear MPC along ``reference`` for any model (see :mod:`flatctl.compile._mpc`).

    Parameters
    ----------
    sys : System
    reference : Trajectory
    Q, R : array_like
        Weights on x - x_d and u - u_d (matrices or diagonals).
    N : int
        Horizon in steps; dt : float, the sample time (and the model's step).
    bounds : mapping, optional
        ``{state or input: (lo, hi)}`` as constraints of every QP (states from x_1 on).
    method : {'rti', 'sqp'}
        Gauss-Newton real-time iteration (one QP per step, warm-started from the shifted
        plan and multipliers) or SQP (``sqp_iterations`` QPs per step).
    iterations : int
        The most interior-point iterations per QP (a known worst-case cost).
    early_exit : bool
        Stop a QP's iterations once its complementarity is at most :data:`EXIT_MU` and
        its dynamics residual at most :data:`RES_TOL` (default); False: always run
        ``iterations`` (the same cost at every step).
    terminal : array_like, optional
        A fixed terminal weight; default the TV-LQR cost-to-go at the window's end.
    outputs : sequence of str, optional
        States whose error the diagnostics report (default x, y when present).
    params : sequence, optional
        Plant parameters (default the reference's).
    backend : {'auto', 'c', 'vm'}

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> from flatctl.planning import Trajectory
    >>> ref = Trajectory(unicycle(), [0.0, 2.0], [[0, 2], [0, 0], [0, 0]], [[1, 1], [0, 0]])
    >>> mpc = mpc_tracker(unicycle(), ref, [1, 1, 1], [1, 1], N=3, dt=0.5,
    ...                   bounds={"v": (-2, 2)}, backend="vm")
    >>> rows = mpc.reference_rows(None, [0.0, 0.5])
    >>> mpc.step([0.0, 0.0, 0.0], rows[0], 0.5).round(6).tolist(), mpc.counters["fails"]
    ([1.0, 0.0], 0)
    """
    tracker = MPCTracker(sys, reference, Q, R, N=N, dt=dt, bounds=bounds, method=method,
                      iterations=iterations, sqp_iterations=sqp_iterations, terminal=terminal,
                      outputs=outputs, params=params, backend=backend,
                      early_exit=early_exit)
    # how it was made: data that pickles, so a sweep's workers can build it again
    tracker.recipe = (mpc_tracker, dict(sys=sys, reference=reference, Q=Q, R=R, N=N, dt=dt,
                                        bounds=bounds, method=method, iterations=iterations,
                                        sqp_iterations=sqp_iterations, terminal=terminal,
                                        outputs=outputs, params=params, backend=backend,
                                        early_exit=early_exit))
    return tracker
