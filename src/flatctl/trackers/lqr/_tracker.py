"""The time-varying LQR tracker, compiled: gains along a reference and the law that uses them.

:func:`tv_lqr_gains` linearizes the RK4-discretized dynamics x_k+1 = F(x_k, u_k) (the step
of :func:`flatctl.compile.rk4_function`, input held over h) along a reference at the
times t_k -- exact Jacobians A_k = dF/dx, B_k = dF/du by CasADi, all points in one
vectorized call -- and runs the backward discrete Riccati recursion
(:func:`flatctl.compile._riccati.riccati_gains`) or, with ``frozen=True``, solves the
infinite-horizon Riccati equation at each point (:func:`~flatctl.compile._riccati.dare_gains`).

:class:`LQRTracker` is the law u = sat(u_d - K (x - x_d)) of :func:`flatctl.laws.lqr_law`
compiled like every other law (:class:`~flatctl.compile.CompiledLaw`: FunctionBuffer fast
path over native C, batches, ``.function`` for compiled rollouts, ``generate_c``). Its
reference row carries x_d, u_d and K, so the gain table is *passed in*: the rows come from
:meth:`LQRTracker.reference_rows` (what :func:`flatctl.sim.simulate` calls), and generated
C takes the gains of the current sample with the reference (``r`` = x_d, u_d, then
K row-major) -- one C function for any reference, its table kept wherever the robot keeps
its reference.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping

import numpy as np

from ...compile import CompiledLaw, check_sample_time
from ...errors import InputError, ModelError
from ...symbolic import System
from .._common import (bounds_key, check_reference, check_weights, discrete_jacobians,
                       sample_times, uniform_step)
from ._law import lqr_law
from ._riccati import dare_gains, riccati_gains

__all__ = ["LQRTracker", "lqr_tracker", "tv_lqr_gains"]


def tv_lqr_gains(sys: System, reference, Q, R, *, dt: float | None = None, times=None,
                 Qf=None, frozen: bool = False, params=None):
    """The time-varying LQR gains K_k along ``reference`` at the sample times.

    Parameters
    ----------
    sys : System
    reference : Trajectory
        x_d(t), u_d(t) (``reference.at``); beyond its tf the final state is held with
        zero inputs, as everywhere in flatctl.
    Q, R : array_like
        Weights of the error e = x - x_d and of v = u - u_d (matrices or diagonals).
    dt : float, optional
        Sample time: times t_k = k dt up to the reference's tf (:func:`sample_times`).
    times : array_like, optional
        Equally spaced sample times instead of ``dt``.
    Qf : array_like, optional
        Terminal weight P_n at the last time (default Q).
    frozen : bool
        Frozen-time gains: the infinite-horizon LQR of each point's linearization (the
        discrete algebraic Riccati equation, solved batched by doubling), instead of the
        finite-horizon recursion.
    params : sequence, optional
        Plant parameters (default the reference's own).

    Returns
    -------
    times : ndarray (n+1,)
    K : ndarray (n+1, nu, nx)
        u_k = u_d,k - K_k (x_k - x_d,k); the last gain repeats K_n-1 (nothing follows t_n).
    P : ndarray (n+1, nx, nx)
        The cost-to-go matrices (P_n = Qf); for ``frozen`` the DARE solutions.

    Raises
    ------
    ModelError
        A bad reference or weights; frozen gains where a linearization is not stabilizable.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> from flatctl.planning import Trajectory
    >>> ref = Trajectory(unicycle(), [0.0, 2.0], [[0, 2], [0, 0], [0, 0]], [[1, 1], [0, 0]])
    >>> t, K, P = tv_lqr_gains(unicycle(), ref, [1, 1, 1], [1, 1], dt=0.5)
    >>> t.tolist(), K.shape, bool(K[0, 0, 0] > 0)
    ([0.0, 0.5, 1.0, 1.5, 2.0], (5, 2, 3), True)
    """
    check_reference(sys, reference)
    Qm, Rm = check_weights(sys, Q, R)
    Qfm = Qm if Qf is None else check_weights(sys, Qf, R)[0]
    if times is None:
        dt = check_sample_time(sys, dt, "tv_lqr_gains")
        if dt is None:
            raise ModelError("tv_lqr_gains needs dt= (the sample time) or times=. Fix: e.g. "
                             "dt=0.1.")
        times = sample_times(reference, dt)
    times = np.asarray(times, dtype=float)
    h = check_sample_time(sys, uniform_step(times), "tv_lqr_gains (times)")
    if params is None and len(np.ravel(reference.params)) != len(sys.parameters) and sys.values:
        params = [sys.values[p.name] for p in sys.parameters]
    p = reference.params if params is None else np.asarray(params, dtype=float)
    X, U = reference.at(times)
    A, B = discrete_jacobians(sys, X, U, h, p)
    n = times.size - 1
    if frozen:
        K, P = dare_gains(A, B, Qm, Rm)
        return times, K, P
    K = np.empty((n + 1, sys.ninputs, sys.nstates))
    K[:n], P = riccati_gains(A[:n], B[:n], Qm, Rm, Qfm)
    K[n] = K[n - 1]
    return times, K, P


@functools.lru_cache(maxsize=32)
def _law(sys: System, bounds: tuple, outputs):
    return lqr_law(sys, bounds=dict(bounds), outputs=outputs)


class LQRTracker(CompiledLaw):
    """The time-varying LQR tracker u = sat(u_d - K_k (x - x_d)) along a reference, compiled.

    Made by :func:`lqr_tracker`. A call takes the state and a reference row (x_d, u_d, K):
    ``trk(x, row)``; :meth:`reference_rows` gives the rows at any sample times (the gains
    of that grid, cached), and :func:`flatctl.sim.simulate` uses it, so
    ``simulate(sys, trk, x0, tf=..., dt=...)`` runs the tracker on its own reference.

    Attributes
    ----------
    system, trajectory : System, Trajectory
    Q, R, Qf : ndarray
    dt : float
        The design sample time (the grid of :attr:`gains`).
    frozen : bool
    times, gains, cost_to_go : ndarray
        The design grid, K (n+1, nu, nx) and P (n+1, nx, nx) on it.
    """

    #: (builder, arguments) when made by the public builder: plain data that pickles, so
    #: a sweep's workers can build the tracker again (see :func:`flatctl.sim.sweep`).
    recipe: tuple | None = None

    def __init__(self, sys: System, reference, Q, R, *, dt: float | None = None, bounds=None,
                 Qf=None, frozen: bool = False, outputs=None, backend: str = "auto"):
        check_reference(sys, reference)
        key = bounds_key(bounds)
        law, values = _law(sys, key, None if outputs is None else tuple(outputs))
        super().__init__(law, values, backend=backend, labels=("state", "ref"))
        self.system, self.trajectory = sys, reference
        self.Q, self.R = check_weights(sys, Q, R)
        self.Qf = self.Q if Qf is None else check_weights(sys, Qf, R)[0]
        dt = check_sample_time(sys, dt, "lqr_tracker")
        self.frozen, self.dt = bool(frozen), float(dt)
        self.bounds = dict(key)
        self.times, self.gains, self.cost_to_go = tv_lqr_gains(
            sys, reference, self.Q, self.R, dt=dt, Qf=self.Qf, frozen=frozen)
        self._rows_cache: dict = {}

    # a tracker has no default reference row: the rows depend on the time
    def __call__(self, x, r) -> np.ndarray:  # type: ignore[override]
        """u for the state ``x`` and the reference row ``r`` = (x_d, u_d, K row-major)."""
        return CompiledLaw.__call__(self, x, r)

    def row(self, x_d, u_d, K) -> np.ndarray:
        """The reference row (x_d, u_d, K row-major) of one sample."""
        return np.concatenate([np.ravel(x_d), np.ravel(u_d), np.ravel(K)])

    def reference_rows(self, reference, times) -> np.ndarray:
        """Rows (len(times), nx + nu + nu nx) at the sample ``times``: x_d, u_d and the
        gains of that grid (``reference`` None: the tracker's own; the gains of another
        grid or reference are computed once and cached)."""
        reference = self.trajectory if reference is None else reference
        try:
            times = np.asarray(times, dtype=float)
        except (TypeError, ValueError):
            raise InputError(f"times must be sample times in seconds; got {times!r:.60}. "
                             "Fix: e.g. numpy.arange(0, tf, dt).") from None
        if times.ndim != 1 or times.size == 0 or not np.all(np.isfinite(times)):
            raise InputError(f"times must be a 1-D array of finite sample times; got "
                             f"{times!r:.60}. Fix: e.g. numpy.arange(0, tf, dt).")
        key = (id(reference), times.size, float(times[0]), float(times[-1]))
        hit = self._rows_cache.get(key)
        if hit is not None and hit[0] is reference:
            return hit[1]
        if reference is self.trajectory and times.size <= self.times.size and \
                np.allclose(times, self.times[:times.size], atol=1e-12):
            K = self.gains[:times.size]
        else:
            _, K, _ = tv_lqr_gains(self.system, reference, self.Q, self.R, times=times,
                                   Qf=self.Qf, frozen=self.frozen)
        X, U = reference.at(times)
        rows = np.column_stack([X.T, U.T, K.reshape(times.size, -1)])
        rows.setflags(write=False)
        self._rows_cache = {key: (reference, rows)}
        return rows

    def to_spec(self) -> dict:
        return {"kind": "law", "law": self.law.name, "params": dict(self.params),
                "options": {"Q": self.Q.tolist(), "R": self.R.tolist(), "dt": self.dt,
                            "frozen": self.frozen, "gains": "passed in with the reference"}}

    def __repr__(self) -> str:
        kind = "frozen-time" if self.frozen else "time-varying"
        return (f"LQRTracker({self.system.name!r}, {kind}, {self.times.size} gains at dt = "
                f"{self.dt:g} s, bounds={self.bounds})")


def lqr_tracker(sys: System, reference, Q, R, *, dt: float | None = None,
                bounds: Mapping | None = None,
                Qf=None, frozen: bool = False, outputs=None,
                backend: str = "auto") -> LQRTracker:
    """Time-varying LQR along ``reference`` for any model: exact Jacobians of the
    RK4-discretized dynamics, a backward discrete Riccati recursion, u = u_d - K (x - x_d)
    saturated to ``bounds``.

    Parameters
    ----------
    sys : System
        The plant (the model the reference was planned on).
    reference : Trajectory
    Q, R : array_like
        Weights (matrices or diagonals): Q >= 0 on x - x_d, R > 0 on u - u_d.
    dt : float
        Sample time of the loop (the gains are those of this discretization).
    bounds : mapping, optional
        ``{input: (lo, hi)}``: the command is clipped into them.
    Qf : array_like, optional
        Terminal weight (default Q).
    frozen : bool
        Frozen-time gains (infinite-horizon LQR per point) instead of time-varying ones.
    outputs : sequence of str, optional
        States whose error the diagnostics report (default x, y when present).
    backend : {'auto', 'c', 'vm'}

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> from flatctl.planning import Trajectory
    >>> ref = Trajectory(unicycle(), [0.0, 2.0], [[0, 2], [0, 0], [0, 0]], [[1, 1], [0, 0]])
    >>> trk = lqr_tracker(unicycle(), ref, [1, 1, 1], [1, 1], dt=0.5, backend="vm")
    >>> rows = trk.reference_rows(None, trk.times)
    >>> trk(rows[0, :3], rows[0]).tolist()    # on the reference: u = u_d
    [1.0, 0.0]
    """
    tracker = LQRTracker(sys, reference, Q, R, dt=dt, bounds=bounds, Qf=Qf, frozen=frozen,
                      outputs=outputs, backend=backend)
    # how it was made: data that pickles, so a sweep's workers can build it again
    tracker.recipe = (lqr_tracker, dict(sys=sys, reference=reference, Q=Q, R=R, dt=dt,
                                        bounds=bounds, Qf=Qf, frozen=frozen, outputs=outputs,
                                        backend=backend))
    return tracker
