"""Transcriptions of dx/dt = f(x, u, p) into NLP constraints, and their interpolants.

Section 3.1, step 1: the open-loop design of x_d(t), u_d(t) as an optimal control
problem. Time is cut into N intervals of length h = tf / N; the input is held
constant on each interval (zero-order hold, u_k on [t_k, t_k+1)). Two transcriptions:

- ``"multiple-shooting"``: classic RK4 steps per interval (one by default,
  x_k+1 = x_k + h/6 (k1 + 2 k2 + 2 k3 + k4); M ``substeps`` of h / M for accuracy at
  the same number of variables); inside the interval the state is the same number of
  RK4 steps over s = t - t_k from x_k with u_k (:func:`flatctl.compile.rk4_function`).
- ``"collocation"``: compressed Hermite-Simpson direct collocation,
  x_c = (x_k + x_k+1)/2 + h/8 (f_k - f_k+1),  x_k+1 - x_k = h/6 (f_k + 4 f_c + f_k+1),
  with f_k = f(x_k, u_k), f_k+1 = f(x_k+1, u_k); inside the interval the state is the
  cubic Hermite polynomial through (x_k, f_k), (x_k+1, f_k+1)
  (:func:`flatctl.compile.hermite_function`).

Both are fourth order. A discrete-time model is its own transcription: the defects are
x_k+1 - f(x_k, u_k) with h its sample time, and its trajectory holds each sample
(interpolation ``"discrete"``). Every CasADi expression here comes from
:func:`flatctl.compile.dynamics_function` and its integrators; nothing in this module
converts sympy itself.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..compile import dynamics_function, rk4_function
from ..symbolic import System

__all__ = ["INTERPOLATION", "METHODS", "Layout", "interval_maps"]

#: The transcriptions :func:`interval_maps` knows.
METHODS = ("multiple-shooting", "collocation")
#: The interpolant that is consistent with each transcription (a discrete model:
#: ``"discrete"``, the sample held).
INTERPOLATION = {"multiple-shooting": "rk4", "collocation": "hermite"}


def interval_maps(sys: System, method: str, X, U, p, h, substeps: int = 1):
    """(defects, midpoints) of all N intervals, each n x N.

    ``X`` is n x (N+1), ``U`` is m x N, ``p`` the parameter vector, ``h`` the step.
    A defect is zero when the interval obeys the transcription; the midpoint is the
    state at t_k + h/2 of the consistent interpolant. Multiple shooting takes
    ``substeps`` RK4 steps per interval (its interpolant the same number of steps of
    length s / substeps).
    """
    N = U.shape[1]
    if sys.is_discrete:     # the steps are the model: x[k+1] = f(x[k], u[k]); no midpoint
        f = dynamics_function(sys).map(N)
        return X[:, 1:] - f(X[:, :-1], U, p), X[:, :-1]
    if method == "multiple-shooting":
        rk4 = rk4_function(sys, substeps).map(N)
        return X[:, 1:] - rk4(X[:, :-1], U, p, h), rk4(X[:, :-1], U, p, h / 2)
    f = dynamics_function(sys).map(N)
    fk, fk1 = f(X[:, :-1], U, p), f(X[:, 1:], U, p)
    xc = (X[:, :-1] + X[:, 1:]) / 2 + h / 8 * (fk - fk1)
    fc = f(xc, U, p)
    return X[:, 1:] - X[:, :-1] - h / 6 * (fk + 4 * fc + fk1), xc


@dataclass(frozen=True)
class Layout:
    """Where states, inputs and tf sit in the NLP decision vector.

    w = [vec(X) (node after node), vec(U) (interval after interval), tf (if free)].
    """

    nstates: int
    ninputs: int
    N: int
    free_tf: bool

    @property
    def size(self) -> int:
        return self.nstates * (self.N + 1) + self.ninputs * self.N + int(self.free_tf)

    def unpack(self, w):
        """(X, U, tf-or-None) from a decision vector (numpy or CasADi)."""
        n, m, N = self.nstates, self.ninputs, self.N
        nx = n * (N + 1)
        symbolic = isinstance(w, (ca.SX, ca.MX))
        X = ca.reshape(w[:nx], n, N + 1) if symbolic else \
            np.reshape(np.asarray(w, float)[:nx], (n, N + 1), order="F")
        U = ca.reshape(w[nx:nx + m * N], m, N) if symbolic else \
            np.reshape(np.asarray(w, float)[nx:nx + m * N], (m, N), order="F")
        return X, U, (w[-1] if self.free_tf else None)

    def pack(self, X, U, tf=None) -> np.ndarray:
        parts = [np.ravel(X, order="F"), np.ravel(U, order="F")]
        return np.concatenate(parts + ([[float(tf)]] if self.free_tf else []))




def integration_error(sys: System, method: str, X, U, p, h: float, substeps: int = 1) -> float:
    """An estimate of how far the re-integrated trajectory strays from the nodes: the sum
    over the intervals of the largest difference between x_k+1 and a twice finer
    integration from x_k (RK4 with 2 * substeps steps for multiple shooting, 8 for
    collocation) -- the local errors added up, as a re-integration accumulates them
    (step doubling: the finer step's own error is 16 times smaller)."""
    N = U.shape[1]
    if sys.is_discrete:
        return 0.0      # the nodes are the model's own steps: nothing is integrated
    finer = 2 * substeps if method == "multiple-shooting" else 8
    step = rk4_function(sys, finer).map(N)
    P = np.tile(np.asarray(p, dtype=float).reshape(-1, 1), (1, N))
    nxt = np.array(step(X[:, :-1], U, P, h), dtype=float)
    return float(np.sum(np.max(np.abs(nxt - X[:, 1:]), axis=0)))


def substeps_for(error: float, tol: float, substeps: int, limit: int) -> int:
    """The power-of-two RK4 substeps that bring an error estimate at ``substeps`` under
    ``tol`` (fourth order: the error falls as substeps**-4), with a factor 2 of margin;
    at most ``limit``."""
    need = substeps * (2.0 * error / tol) ** 0.25
    out = substeps
    while out < need and out < limit:
        out *= 2
    return out
