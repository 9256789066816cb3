"""Nonlinear model predictive control of section 3.1 (optimization-based tracking) as data.

At every sample t_k the tracker measures x and solves, over the next N steps of the
discretized dynamics (:func:`flatctl.compile.plant_step`: the RK4 step of a continuous
model with the input held over dt, the update x[k+1] = f(x[k], u[k]) of a discrete one at
its own dt -- multiple shooting: the states are variables too),

    minimize    sum_{j<N} |x_j - x_d,j|_Q^2 + |u_j - u_d,j|_R^2 + |x_N - x_d,N|_P^2
    subject to  x_0 = x,  x_j+1 = F(x_j, u_j),  lo <= u_j <= hi,  lo <= x_j+1 <= hi,

and commands u_0. P is the terminal weight: the cost-to-go of the time-varying LQR at
t_k+N, passed in with the reference (so that with loose bounds the MPC *is* the TV-LQR to
first order, by Bellman's principle). No sympy expression gives u_0, so the law is this
description: the symbol groups the rest of flatctl reads (states, reference, memory,
outputs, diagnostics), the weights, the horizon and the bounds.
:class:`flatctl.trackers.MPCTracker` builds the solver.

Layouts (all row-major, one vector each):

- reference row r: x_d,0 .. x_d,N (``<state>_d<j>``), u_d,0 .. u_d,N-1
  (``<input>_d<j>``), then P (``P_<i>_<j>``), nx(N+1) + nu N + nx^2 numbers;
- decision vector z: stage j = [u_j, x_j+1], j = 0..N-1 (x_0 = x is not a variable);
- memory m: the last QP's iterate -- z of the last plan (``z<i>``), the slacks of the
  soft state bounds (``sl<i>``: the lower ones, then the upper ones), the multipliers of
  the finite lower bounds of z (``ll<i>``), of the slacks' sl >= 0 (``lsl<i>``) and of the
  finite upper bounds (``lu<i>``) -- and three counters: ``status`` (0 after a solved QP,
  1 after a fallback), ``fails`` (fallbacks so far) and ``clips`` (commands that had to be
  clipped into the bounds: 0 when the solver keeps them, as it does).

The state bounds are soft (an exact L1 penalty, :data:`~flatctl.trackers.mpc.SOFT_WEIGHT`),
the input bounds hard: a QP is always feasible.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from ...errors import ModelError
from ...symbolic import System
from .._common import check_weights
from ..lqr import tracking_outputs

__all__ = ["COUNTERS", "MAX_HORIZON", "PredictiveLaw", "predictive_law"]

#: The counters at the end of an MPC's memory.
COUNTERS = ("status", "fails", "clips")
#: The longest horizon (steps) an MPC is built for: the SX pieces and their C grow with N
#: (a horizon of 200 takes tens of seconds to build); longer horizons are refused up front.
MAX_HORIZON = 200


def _bounds(sys: System, bounds) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(x_lo, x_hi, u_lo, u_hi) with -inf/+inf for open sides."""
    bounds = dict(bounds or {})
    names = {*sys.state_names, *sys.input_names}
    unknown = sorted(set(bounds) - names)
    if unknown:
        raise ModelError(f"bounds name {unknown}, which are neither states nor inputs of "
                         f"{sys.name!r}. Fix: bound {sorted(names)} by name.")
    out = []
    for group in (sys.state_names, sys.input_names):
        lo, hi = np.full(len(group), -math.inf), np.full(len(group), math.inf)
        for i, n in enumerate(group):
            if n not in bounds:
                continue
            try:
                a, b = bounds[n]
            except (TypeError, ValueError):
                raise ModelError(f"bounds[{n!r}] must be a pair (lo, hi); got "
                                 f"{bounds[n]!r}.") from None
            a = -math.inf if a is None else float(a)
            b = math.inf if b is None else float(b)
            if math.isnan(a) or math.isnan(b) or not a < b:
                raise ModelError(f"bounds[{n!r}] = {bounds[n]!r} must satisfy lo < hi. Fix: "
                                 f"e.g. bounds={{{n!r}: (-1.0, 1.0)}}, or None for an open "
                                 "side.")
            lo[i], hi[i] = a, b
        out += [lo, hi]
    return out[0], out[1], out[2], out[3]


@dataclass(frozen=True, eq=False)
class PredictiveLaw:
    """The MPC tracker's definition: weights, horizon, bounds and its symbol groups.

    Built by :func:`predictive_law`; read like a :class:`~flatctl.laws.FeedbackLaw` by
    simulation (states, reference, memory, outputs, diagnostics) but with no expression
    for u: :class:`flatctl.compile.MPCTracker` solves for it.
    """

    name: str
    system: System
    Q: np.ndarray
    R: np.ndarray
    N: int
    dt: float
    x_lo: np.ndarray
    x_hi: np.ndarray
    u_lo: np.ndarray
    u_hi: np.ndarray
    states: tuple[sp.Symbol, ...]
    reference: tuple[sp.Symbol, ...]
    memory: tuple[sp.Symbol, ...]
    outputs: tuple[str, ...]
    diagnostics: tuple[tuple[str, sp.Expr], ...]
    parameters: tuple[sp.Symbol, ...] = ()
    guards: tuple[str, ...] = ()
    flat_outputs: tuple[sp.Expr, ...] = ()
    step: sp.Symbol | None = None
    sampling: tuple[tuple[str, float], ...] = field(default=())

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def reference_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.reference)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        return ()

    @property
    def memory_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.memory)

    @property
    def diagnostic_names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.diagnostics)

    @property
    def stateful(self) -> bool:
        return True

    @property
    def nx(self) -> int:
        return len(self.states)

    @property
    def nu(self) -> int:
        return len(self.outputs)

    @property
    def nz(self) -> int:
        """Length of the decision vector z (N stages of [u_j, x_j+1])."""
        return self.N * (self.nx + self.nu)

    def bounded(self) -> tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]:
        """((indices into z, values) of the finite lower bounds, same for the upper)."""
        lo = np.tile(np.r_[self.u_lo, self.x_lo], self.N)
        hi = np.tile(np.r_[self.u_hi, self.x_hi], self.N)
        il, ih = np.flatnonzero(np.isfinite(lo)), np.flatnonzero(np.isfinite(hi))
        return (il, lo[il]), (ih, hi[ih])

    def soft(self) -> tuple[np.ndarray, np.ndarray]:
        """Which of the :meth:`bounded` lower and upper bounds are soft: the states'."""
        (il, _), (ih, _) = self.bounded()
        w = self.nx + self.nu
        return il % w >= self.nu, ih % w >= self.nu

    def diagnostic(self, name: str):
        return dict(self.diagnostics).get(name)

    def to_json(self) -> dict:
        bound = lambda lo, hi, names: {n: [None if math.isinf(a) else float(a),
                                           None if math.isinf(b) else float(b)]
                                       for n, a, b in zip(names, lo, hi)
                                       if math.isfinite(a) or math.isfinite(b)}
        return {"name": self.name, "system": self.system.name, "N": self.N, "dt": self.dt,
                "Q": self.Q.tolist(), "R": self.R.tolist(),
                "bounds": {**bound(self.x_lo, self.x_hi, self.state_names),
                           **bound(self.u_lo, self.u_hi, self.outputs)},
                "states": list(self.state_names), "outputs": list(self.outputs),
                "reference": f"{len(self.reference)} numbers: x_d,0..N, u_d,0..N-1, P",
                "memory": f"{len(self.memory)} numbers: z, multipliers, {', '.join(COUNTERS)}",
                "guards": list(self.guards),
                "diagnostics": {n: str(e) for n, e in self.diagnostics}}

    def __repr__(self) -> str:
        return (f"PredictiveLaw({self.name!r}, system={self.system.name!r}, N={self.N}, "
                f"dt={self.dt:g}, states={self.state_names}, outputs={self.outputs})")


def predictive_law(sys: System, Q, R, *, N: int, dt: float, bounds: Mapping | None = None,
                   outputs=None, name: str = "mpc_tracker") -> PredictiveLaw:
    """The MPC tracker's definition for ``sys`` (see the module for the problem).

    Parameters
    ----------
    sys : System
    Q, R : array_like
        State and input weights (matrices or their diagonals); Q >= 0, R > 0.
    N : int
        Horizon in steps (>= 1).
    dt : float
        Step of the prediction model (s), the sample time the tracker runs at.
    bounds : mapping, optional
        ``{state or input: (lo, hi)}``, None or inf for an open side.
    outputs : sequence of str, optional
        The states whose error the diagnostics report (default
        :func:`~flatctl.laws.tracking_outputs`).

    Examples
    --------
    >>> from flatctl.symbolic import extended_unicycle
    >>> law = predictive_law(extended_unicycle(), [10, 10, 1, 1], [1, 1], N=20, dt=0.1,
    ...                      bounds={"a": (-0.5, 0.5), "omega": (-1, 1)})
    >>> law.nz, len(law.reference), len(law.memory)
    (120, 140, 203)
    """
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
        raise ModelError(f"N (the horizon in steps) must be an integer >= 1; got {N!r}. "
                         "Fix: e.g. N=20.")
    if N > MAX_HORIZON:
        raise ModelError(f"N = {N} steps is beyond MAX_HORIZON = {MAX_HORIZON} (the MPC's "
                         f"pieces and C grow with the horizon). Fix: N <= {MAX_HORIZON}, e.g. "
                         "N=20 (CLI: --horizon 20), or a coarser dt.")
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < math.inf:
        raise ModelError(f"dt must be a finite number > 0 (s); got {dt!r}. Fix: e.g. dt=0.1.")
    Qm, Rm = check_weights(sys, Q, R)
    x_lo, x_hi, u_lo, u_hi = _bounds(sys, bounds)
    N = int(N)
    sym = lambda n: sp.Symbol(n, real=True)
    taken = {*sys.state_names, *sys.input_names, *sys.parameter_names}
    xs = [[sym(f"{s}_d{j}") for s in sys.state_names] for j in range(N + 1)]
    us = [[sym(f"{u}_d{j}") for u in sys.input_names] for j in range(N)]
    P = [sym(f"P_{i}_{j}") for i in range(sys.nstates) for j in range(sys.nstates)]
    reference = (*(s for row in xs for s in row), *(s for row in us for s in row), *P)
    clash = sorted(taken & {s.name for s in reference})
    if clash:
        raise ModelError(f"{sys.name!r} has symbols named {clash}, which the MPC's reference "
                         "needs. Fix: rename them.")
    law = PredictiveLaw(name, sys, Qm, Rm, N, float(dt), x_lo, x_hi, u_lo, u_hi, sys.states,
                        reference, (), sys.input_names, ())
    (il, _), (ih, _) = law.bounded()
    ns = int(sum(mask.sum() for mask in law.soft()))
    memory = (*(sym(f"z{i}") for i in range(law.nz)), *(sym(f"sl{i}") for i in range(ns)),
              *(sym(f"ll{i}") for i in range(il.size)), *(sym(f"lsl{i}") for i in range(ns)),
              *(sym(f"lu{i}") for i in range(ih.size)), *(sym(c) for c in COUNTERS))
    chosen = tracking_outputs(sys, outputs)
    errors = [(f"error_{o}", sys.states[sys.state_names.index(o)]
               - xs[0][sys.state_names.index(o)]) for o in chosen]
    diagnostics = (*errors, ("position_error", sp.sqrt(sum(e**2 for _, e in errors))))
    guards = ("u is the first input of the QP solution (input bounds as hard constraints, "
              "state bounds soft: an exact L1 penalty); a solved QP's active bounds are "
              "met exactly (the polish), every other command is strictly inside them",
              "a QP that is not solved gives its last iterate's first input when that "
              "iterate is finite and primal feasible, else the previous plan's input for "
              "this step, clipped to the bounds (status 1, fails + 1)",
              "x - x_d is a plain difference (no angle wrap)")
    return PredictiveLaw(name, sys, Qm, Rm, N, float(dt), x_lo, x_hi, u_lo, u_hi, sys.states,
                         reference, memory, sys.input_names, diagnostics, guards=guards)
