"""What the MPC tracker tells code generation: its :class:`~flatctl.compile.SolverEntry`.

The entry carries the solver's pieces (:attr:`MPCSolver.c_step`), the cold start as an SX
function of the reference row (the plan = the reference window, zero multipliers and
counters: ``NAME_init_from_ref``), the independent reference (the MX step in CasADi's
VM), test rows along the tracker's own reference, and the lines that describe it in the C
comments. :mod:`flatctl.codegen` writes and verifies the C from these alone.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ...compile import SolverEntry, plant_step
from .._common import sample_times
from ._solver import RES_TOL

#: An :class:`~flatctl.trackers.MPCTracker` (this module is below the one that defines it).
MPCTracker = Any

__all__ = ["solver_entry"]

#: Standard deviations of the test rows' state offsets and input noise (the rows cover
#: warm starts of every kind: on the reference, off it, after disturbed steps).
ROW_STATE_NOISE = 0.1
ROW_INPUT_NOISE = 0.3


def _cold_start(tracker: MPCTracker) -> ca.Function:
    """``r -> m0``: :meth:`MPCTracker.initial_memory` as an SX function."""
    law = tracker.law
    nx, nu, N = law.nx, law.nu, law.N
    r = ca.SX.sym("r", len(law.reference))
    stages = [ca.vertcat(r[nx * (N + 1) + k * nu:nx * (N + 1) + (k + 1) * nu],
                         r[(k + 1) * nx:(k + 2) * nx]) for k in range(N)]
    m0 = ca.vertcat(*stages, ca.SX.zeros(len(law.memory) - law.nz))
    return ca.Function("flatctl_mpc_cold_start", [r], [m0], ["r"], ["m0"])


def _rows(tracker: MPCTracker, n: int, seed: int):
    """(X, R, M) rows along the tracker's reference: the tracker run in CasADi's VM with
    input noise and state offsets, its memory before each step."""
    traj, dt = tracker.trajectory, tracker.dt
    times = sample_times(traj, dt)
    rows = tracker.reference_rows(None, times)
    rng = np.random.default_rng(seed)
    fn = tracker.vm_function        # CasADi's VM: independent of the emitter's C
    step = plant_step(tracker.system)
    X: list[np.ndarray] = []
    R: list[np.ndarray] = []
    M: list[np.ndarray] = []
    while len(X) < n:
        k0 = int(rng.integers(0, max(1, len(times) - 12)))
        x = np.array(traj.at(times[k0])[0]) + rng.normal(0, ROW_STATE_NOISE, tracker.law.nx)
        m = tracker.initial_memory(rows[k0])
        for k in range(k0, min(k0 + 10, len(times))):
            X.append(x.copy())
            R.append(rows[k])
            M.append(m.copy())
            u, m = (np.asarray(v).ravel() for v in fn(x, rows[k], m, dt))
            w = rng.normal(0, ROW_INPUT_NOISE, u.size)
            x = np.asarray(step(x, u + w, tracker.plant_params, dt)).ravel()
            if len(X) >= n:
                break
    return np.array(X), np.array(R), np.array(M)


def _doc(tracker: MPCTracker) -> tuple[str, ...]:
    law, solver = tracker.law, tracker.solver
    method = ("Gauss-Newton real-time iteration (one QP per step)" if solver.outer == 1 else
              f"SQP, {solver.outer} QPs per step")
    bounds = ", ".join(f"{k} in [{a}, {b}]" for k, (a, b) in law.to_json()["bounds"].items())
    iterations = (f"{solver.iterations} iterations (fixed)" if solver.exit_mu is None else
                  f"at most {solver.iterations} iterations (it stops once mu <= "
                  f"{solver.exit_mu!r} and the residuals <= {RES_TOL!r}; a QP not solved "
                  f"by then goes on, up to {solver.cap})")
    lines = [f"Nonlinear MPC of {law.system.name!r}: multiple shooting over N = {law.N} "
             f"{'steps of the discrete model' if law.system.is_discrete else 'RK4 steps'} "
             f"of dt = {law.dt!r} s,",
             f"{method}; each QP by a Riccati-based interior point, {iterations},",
             "then polished onto its active bounds (kept when it verifies).",
             f"  bounds: {bounds or 'none'}",
             f"  Q = {law.Q.tolist()}", f"  R = {law.R.tolist()}",
             f"  x     = {{{', '.join(law.state_names)}}} (measured state)",
             f"  ref   = x_d at t, t+dt, ..., t+N dt ({law.nx} x {law.N + 1}), u_d at t .. "
             f"t+(N-1) dt ({law.nu} x {law.N}), then the",
             f"          terminal weight P ({law.nx} x {law.nx}): MPCTracker.reference_rows",
             f"  u     = {{{', '.join(law.outputs)}}}"]
    lines += [f"  note: {g}" for g in law.guards]
    return tuple(lines)


def solver_entry(tracker: MPCTracker) -> SolverEntry:
    """The tracker's C entry point (see the module)."""
    law = tracker.law
    return SolverEntry(tracker.solver.c_step, _cold_start(tracker), tracker.vm_function,
                       lambda n, seed: _rows(tracker, n, seed), tracker.dt,
                       len(law.memory) - 3, _doc(tracker), tuple(law.state_names),
                       tuple(law.outputs))
