"""The dynamics as CasADi functions, and the integrators planning and simulation share.

- :func:`dynamics_function`: ``f(x, u, p) -> xdot`` through the one bridge;
- :func:`rk4_function`: classic RK4 steps with the input held (zero-order hold), the
  step of multiple shooting (:mod:`flatctl.planning`) and of every rollout
  (:mod:`flatctl.sim`);
- :func:`hermite_function`: the Hermite-Simpson cubic of direct collocation.

Each is built once per system and cached.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca

from ..errors import InputError
from ..symbolic import System
from . import _bridge as bridge

__all__ = ["check_sample_time", "dynamics_function", "hermite_function", "plant_step",
           "rk4_function"]


@lru_cache(maxsize=32)
def dynamics_function(sys: System) -> ca.Function:
    """``f(x, u, p) -> xdot`` of ``sys``, built once per system (through the bridge)."""
    return bridge.system_function(sys)


@lru_cache(maxsize=32)
def rk4_function(sys: System, substeps: int = 1) -> ca.Function:
    """``(x, u, p, h) -> x(h)``: ``substeps`` classic RK4 steps of length h / substeps
    with the input held at ``u`` (one step by default).

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> step = rk4_function(unicycle())
    >>> [round(float(v), 6) for v in step([0, 0, 0], [1, 0], [], 2.0).full().ravel()]
    [2.0, 0.0, 0.0]
    """
    if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
        raise InputError(f"substeps must be an integer >= 1; got {substeps!r}. Fix: e.g. "
                         "substeps=4.")
    f = dynamics_function(sys)
    x, u = ca.SX.sym("x", sys.nstates), ca.SX.sym("u", sys.ninputs)
    p, h = ca.SX.sym("p", len(sys.parameters)), ca.SX.sym("h")
    d, z = h / substeps, x
    for _ in range(substeps):
        k1 = f(z, u, p)
        k2 = f(z + d / 2 * k1, u, p)
        k3 = f(z + d / 2 * k2, u, p)
        k4 = f(z + d * k3, u, p)
        z = z + d / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return ca.Function("rk4" if substeps == 1 else f"rk4x{substeps}", [x, u, p, h], [z],
                       ["x", "u", "p", "h"], ["x_next"])


@lru_cache(maxsize=32)
def hermite_function(sys: System) -> ca.Function:
    """The Hermite-Simpson interpolant ``(xk, xk1, u, p, h, s) -> x(t_k + s)``.

    The cubic through x_k and x_k+1 with slopes f(x_k, u) and f(x_k+1, u); at s = h/2
    it is the collocation point x_c of the transcription.
    """
    f = dynamics_function(sys)
    n, m = sys.nstates, sys.ninputs
    xk, xk1, u = ca.SX.sym("xk", n), ca.SX.sym("xk1", n), ca.SX.sym("u", m)
    p, h, s = ca.SX.sym("p", len(sys.parameters)), ca.SX.sym("h"), ca.SX.sym("s")
    tau = s / h
    h00, h10 = 2 * tau**3 - 3 * tau**2 + 1, tau**3 - 2 * tau**2 + tau
    h01, h11 = -2 * tau**3 + 3 * tau**2, tau**3 - tau**2
    x = h00 * xk + h10 * h * f(xk, u, p) + h01 * xk1 + h11 * h * f(xk1, u, p)
    return ca.Function("hermite", [xk, xk1, u, p, h, s], [x],
                       ["xk", "xk1", "u", "p", "h", "s"], ["x"])


@lru_cache(maxsize=32)
def plant_step(sys: System, substeps: int = 1) -> ca.Function:
    """``(x, u, p, h) -> x_next``: the RK4 step of length h of a continuous model (input
    held), the update x[k+1] = f(x[k], u[k]) of a discrete one (``h`` is then its sample
    time, checked by the callers with :func:`check_sample_time`)."""
    if not sys.is_discrete:
        return rk4_function(sys, substeps)
    f = dynamics_function(sys)
    x, u = ca.SX.sym("x", sys.nstates), ca.SX.sym("u", sys.ninputs)
    p, h = ca.SX.sym("p", len(sys.parameters)), ca.SX.sym("h")
    return ca.Function("update", [x, u, p, h], [f(x, u, p)], ["x", "u", "p", "h"],
                       ["x_next"])


def check_sample_time(sys: System, dt, where: str) -> float:
    """``dt`` for a step of ``sys``: any positive step of a continuous model; the sample
    time of a discrete one (None gives it), else an InputError naming both."""
    if not sys.is_discrete:
        return dt
    sample = float(sys.dt or 0.0)          # set (> 0) on every discrete model
    if dt is None or abs(float(dt) - sample) <= 1e-12 * sample:
        return sample
    raise InputError(f"{where}: dt = {dt!r} s, but {sys.name!r} is a discrete-time model "
                     f"with the sample time dt = {sys.dt:g} s; its steps cannot be resized. "
                     f"Fix: dt={sys.dt:g} (CLI --dt {sys.dt:g}), or leave dt out.")
