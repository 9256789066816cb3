"""The nonlinear MPC tracker of section 3.1 as a controller: :class:`MPCTracker`.

The problem is :class:`~flatctl.trackers.mpc.PredictiveLaw`, the solver
:class:`~flatctl.trackers.mpc.MPCSolver` (multiple shooting, Gauss-Newton RTI or SQP,
flatctl's own Riccati interior point). The tracker runs the solver's step as native C (the
C toolchain's :class:`~flatctl._c.IterativeStep`, loaded as a CasADi external behind a
``FunctionBuffer``) or in CasADi's VM without a compiler, carries the warm start and the
counters between samples (:class:`~flatctl.compile.StatefulController`), gives the
reference rows at the sample times (the window x_d, u_d over the horizon and the
terminal weight), and describes its C to :mod:`flatctl.codegen` (:meth:`c_entries`).

Threads: the memory is one trajectory, so ``step`` and ``reset`` refuse to run while
another thread is inside them (a :class:`~flatctl.errors.CallError`); each thread that
steps takes its own tracker (:meth:`MPCTracker.copy`), as for the compiled laws.
"""

from __future__ import annotations

import copy as _copy
import math
import threading
import warnings
from collections.abc import Mapping

import casadi as ca
import numpy as np

from ..._c import find_compiler
from ...compile import busy_error, check_sample_time, plant_step
from ...errors import (
    CallError,
    CodegenError,
    ControllerFallbackWarning,
    InputError,
    ModelError,
)
from ...symbolic import System, plain_number
from .._common import check_reference, discrete_jacobians, uniform_step
from ..lqr import riccati_gains
from ._entry import solver_entry
from ._problem import COUNTERS, PredictiveLaw, predictive_law
from ._solver import (
    EXIT_MU,
    ITERATIONS,
    MAX_ITERATIONS,
    METHODS,
    SQP_ITERATIONS,
    MPCSolver,
    build_solver,
)

__all__ = ["MAX_ITERATIONS_CAP", "MPCTracker", "mpc_tracker"]

#: The largest ``max_iterations`` accepted (every one of them is a guarded call of the MX
#: step; the C loops).
MAX_ITERATIONS_CAP = 500


def _plant_params(sys: System, reference, params) -> tuple[float, ...]:
    """The plant's parameter values: ``params`` (a mapping by name or a sequence in
    ``sys.parameters`` order), else the reference's own; finite, one per parameter."""
    names = sys.parameter_names
    if params is None and len(np.ravel(reference.params)) != len(names) and sys.values:
        params = dict(sys.values)      # a reference without them: the system's own values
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

    def __init__(self, sys: System, reference, Q, R, *, N: int, dt: float | None = None,
                 bounds: Mapping | None = None, method: str = "rti",
                 iterations: int = ITERATIONS, sqp_iterations: int = SQP_ITERATIONS,
                 terminal=None, outputs=None, params=None, backend: str = "auto",
                 early_exit: bool = True, max_iterations: int | None = None):
        check_reference(sys, reference)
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
        if max_iterations is None:
            max_iterations = max(MAX_ITERATIONS, iterations)
        if isinstance(max_iterations, (bool, np.bool_)) \
                or not isinstance(max_iterations, (int, np.integer)) \
                or not iterations <= max_iterations <= MAX_ITERATIONS_CAP:
            raise ModelError(f"max_iterations must be an integer in iterations.."
                             f"{MAX_ITERATIONS_CAP} ({iterations}..{MAX_ITERATIONS_CAP} here: "
                             "the most interior-point iterations a QP not solved after "
                             f"`iterations` may run); got {max_iterations!r}. Fix: e.g. "
                             f"max_iterations={max(MAX_ITERATIONS, iterations)}.")
        if backend not in ("auto", "c", "vm"):
            raise ModelError(f"backend must be one of ('auto', 'c', 'vm'); got {backend!r}.")
        if not isinstance(early_exit, (bool, np.bool_)):
            raise ModelError(f"early_exit must be True or False; got {early_exit!r}. Fix: "
                             "True (stop a QP once solved) or False (always `iterations`).")
        if isinstance(sys, System):         # a discrete model predicts with its own dt
            dt = check_sample_time(sys, dt, "mpc_tracker")
        self._law = predictive_law(sys, Q, R, N=N, dt=dt, bounds=bounds, outputs=outputs)
        self.system, self.trajectory, self.method = sys, reference, method
        self.dt, self.N = float(dt), int(N)
        self.plant_params = _plant_params(sys, reference, params)
        self.terminal = None if terminal is None else _terminal(sys, terminal)
        self._solver = build_solver(self._law, self.plant_params, iterations,
                                    1 if method == "rti" else sqp_iterations,
                                    EXIT_MU if early_exit else None, int(max_iterations))
        self._mx = self._solver.step_function()
        self._function, self._backend = self._compiled(backend)
        self._setup_buffers()
        self._rows_cache: dict = {}

    # ------------------------------------------------------------ building
    def _compiled(self, backend: str):
        if backend == "vm" or (backend == "auto" and find_compiler() is None):
            return self._mx, "vm"
        try:
            return self._solver.c_step.native(), "c"
        except CodegenError as exc:
            if backend == "c":
                raise
            warnings.warn(f"Using CasADi's virtual machine for the MPC: {exc}", RuntimeWarning,
                          stacklevel=3)
            return self._mx, "vm"

    def _setup_buffers(self, mem: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        n = self._solver.sizes
        self._guard = threading.Lock()
        self._x, self._r, self._dt = np.zeros(n["nx"]), np.zeros(n["nr"]), np.zeros(1)
        self._u = np.zeros(n["nu"])
        self._mem = mem or (np.zeros(n["nm"]), np.zeros(n["nm"]))
        self._status, self._warned = self.fallback_index, False
        if mem is None:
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
        """The numbers baked in: horizon, step, the interior-point iterations per QP
        (``iterations``; with the early exit a QP not solved by then runs up to
        ``max_iterations``), QPs per step, and the exit complementarity (0: none, a fixed
        count) -- the weights are ``law.Q``, ``law.R``."""
        return {"N": float(self.N), "dt": self.dt,
                "iterations": float(self._solver.iterations),
                "max_iterations": float(self._solver.cap),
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
        if not self._guard.acquire(False):
            raise busy_error(self)
        try:
            self._warned = False
            if m0 is None:
                self._memory_set = False
                return
            self._mem[self._phase][...] = self._vector(m0, self._mem[0].size, "memory")
            self._memory_set = True
        finally:
            self._guard.release()

    def copy(self) -> MPCTracker:
        """An independent tracker with the same solver and native step, its own buffers
        and guard, and its own memory (starting from this one's): what each thread that
        steps needs."""
        new = _copy.copy(self)
        new._setup_buffers((self._mem[0].copy(), self._mem[1].copy()))
        return new

    @property
    def memory(self) -> np.ndarray | None:
        return self._mem[self._phase].copy() if self._memory_set else None

    @property
    def fallback_index(self) -> int:
        """The memory entry ``status``: 1 after a step whose QP was not solved (the
        documented fallback was applied), 0 after a solved one."""
        return len(self._law.memory) - len(COUNTERS)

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

        A QP that is not solved gives the documented fallback (its last iterate's input
        when that iterate is finite and primal feasible, else the previous plan's, within
        the bounds) and counts in ``counters['fails']``; it does not raise.

        Raises
        ------
        InputError
            A wrong shape or a non-finite x or r (named), dt not the tracker's dt.
        """
        if not (isinstance(dt, (int, float)) and not isinstance(dt, bool)
                and math.isfinite(dt) and abs(dt - self.dt) <= 1e-9 * self.dt):
            raise InputError(f"The MPC predicts with dt = {self.dt!r} s; step got dt = {dt!r}. "
                             "Fix: run it at its own sample time.")
        if not self._guard.acquire(False):
            raise busy_error(self)
        try:
            self._load(self._x, x, "state")
            self._load(self._r, r, "reference row")
            phase = self._phase
            if not self._memory_set:
                self._mem[phase][...] = self.initial_memory(self._r)
            self._dt[0] = self.dt
            self._runs[phase]()
            self._phase, self._memory_set = 1 - phase, True
            if self._mem[1 - phase][self._status] != 0 and not self._warned:
                self._warned = True      # once per trajectory (reset() re-arms it)
                warnings.warn(f"the MPC's QP was not solved at this step (fails so far: "
                              f"{int(self._mem[1 - phase][self._status + 1])}); it applied "
                              "its documented fallback. Fix: more max_iterations= "
                              "(mpc_tracker), "
                              "a start nearer the reference, or looser bounds; .counters "
                              "counts them.", ControllerFallbackWarning, stacklevel=2)
            return self._u.copy()
        finally:
            self._guard.release()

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
        check_reference(self.system, reference)
        times = np.asarray(times, dtype=float)
        if times.size > 1 and abs(uniform_step(times) - self.dt) > 1e-9 * self.dt:
            raise ModelError(f"The MPC predicts with dt = {self.dt!r} s but the samples are "
                             f"{uniform_step(times)!r} s apart. Fix: simulate with dt="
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
        step = plant_step(self.system)
        x, u = reference.states[:, -1], reference.inputs[:, -1]
        t_prev, xs = reference.tf, []
        for t in ext[~inside]:
            x = np.asarray(step(x, u, list(self.plant_params), t - t_prev)).ravel()
            t_prev = t
            xs.append(x)
        return (np.hstack([X, np.array(xs).T]),
                np.hstack([U, np.repeat(u.reshape(-1, 1), (~inside).sum(), axis=1)]))

    # ------------------------------------------------------------ C
    def c_entries(self) -> tuple:
        """One :class:`~flatctl.compile.SolverEntry`: the solver step as C
        (``NAME_init``, ``NAME_init_from_ref``, ``NAME_step``)."""
        return (solver_entry(self),)

    def to_spec(self) -> dict:
        law = self._law
        return {"kind": "mpc", "law": law.name,
                "params": {k: float(v) for k, v in self.params.items()},
                "options": {**law.to_json(), "method": self.method,
                            "terminal": "tv-lqr" if self.terminal is None else "fixed"}}

    def __repr__(self) -> str:
        b, solver = self._law.to_json()["bounds"], self._solver
        count = (f"{solver.iterations} interior-point iterations" if solver.exit_mu is None
                 else f"at most {solver.iterations} interior-point iterations (up to "
                 f"{solver.cap} until solved)")
        return (f"MPCTracker({self.system.name!r}, {self.method}, N={self.N}, dt={self.dt:g}, "
                f"{count}, bounds={b}, backend={self._backend!r})")


def mpc_tracker(sys: System, reference, Q, R, *, N: int, dt: float | None = None,
                bounds: Mapping | None = None, method: str = "rti",
                iterations: int = ITERATIONS, sqp_iterations: int = SQP_ITERATIONS,
                terminal=None, outputs=None, params=None,
                backend: str = "auto", early_exit: bool = True,
                max_iterations: int | None = None) -> MPCTracker:
    """Nonlinear MPC along ``reference`` for any model (see :mod:`flatctl.trackers.mpc`).

    Parameters
    ----------
    sys : System
    reference : Trajectory
    Q, R : array_like
        Weights on x - x_d and u - u_d (matrices or diagonals).
    N : int
        Horizon in steps; dt : float, the sample time (and the model's step); a discrete
        model's own dt when left out (any other is refused).
    bounds : mapping, optional
        ``{state or input: (lo, hi)}`` as constraints of every QP (states from x_1 on):
        the inputs' hard, the states' soft -- an exact L1 penalty of
        :data:`~flatctl.trackers.mpc.SOFT_WEIGHT` times the largest weight per unit of
        violation, so that a start outside a state bound is steered back.
    method : {'rti', 'sqp'}
        Gauss-Newton real-time iteration (one QP per step, warm-started from the shifted
        plan and multipliers) or SQP (``sqp_iterations`` QPs per step).
    iterations : int
        Interior-point iterations per QP: with the early exit, the most a QP that is
        solved by then runs; without, exactly this many (a known cost).
    max_iterations : int
        With the early exit, the most interior-point iterations of a QP that is not solved
        after ``iterations`` (it goes on until it is: the cold start of a run, a large
        disturbance) -- the worst-case cost; at least ``iterations``; default
        :data:`MAX_ITERATIONS` (or ``iterations`` when that is larger).
    early_exit : bool
        Stop a QP's iterations once its largest complementarity product is at most
        :data:`EXIT_MU` and its dynamics and stationarity residuals at most
        :data:`RES_TOL`, :data:`STAT_TOL` (default); False: always run ``iterations`` (the
        same cost at every step).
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
                      early_exit=early_exit, max_iterations=max_iterations)
    # how it was made: data that pickles, so a sweep's workers can build it again
    tracker.recipe = (mpc_tracker, dict(sys=sys, reference=reference, Q=Q, R=R, N=N, dt=dt,
                                        bounds=bounds, method=method, iterations=iterations,
                                        sqp_iterations=sqp_iterations, terminal=terminal,
                                        outputs=outputs, params=params, backend=backend,
                                        early_exit=early_exit,
                                        max_iterations=max_iterations))
    return tracker
