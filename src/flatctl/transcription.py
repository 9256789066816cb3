"""Transcriptions of dx/dt = f(x, u, p) into NLP constraints, and their interpolants.

Section 3.1, step 1: the open-loop design of x_d(t), u_d(t) as an optimal control
problem. Time is cut into N intervals of length h = tf / N; the input is held
constant on each interval (zero-order hold, u_k on [t_k, t_k+1)). Two transcriptions:

- ``"multiple-shooting"``: one classic RK4 step per interval,
  x_k+1 = x_k + h/6 (k1 + 2 k2 + 2 k3 + k4); inside the interval the state is the RK4
  step of length s = t - t_k from x_k with u_k (:func:`rk4_function`).
- ``"collocation"``: compressed Hermite-Simpson direct collocation,
  x_c = (x_k + x_k+1)/2 + h/8 (f_k - f_k+1),  x_k+1 - x_k = h/6 (f_k + 4 f_c + f_k+1),
  with f_k = f(x_k, u_k), f_k+1 = f(x_k+1, u_k); inside the interval the state is the
  cubic Hermite polynomial through (x_k, f_k), (x_k+1, f_k+1) (:func:`hermite_function`).

Both are fourth order. Every CasADi expression here comes from
:func:`flatctl.bridge.system_function`; nothing in this module converts sympy itself.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np
import sympy as sp

from . import bridge
from .system import System

__all__ = [
    "INTERPOLATION",
    "METHODS",
    "Layout",
    "PlanarStructure",
    "dynamics_function",
    "fill_ends",
    "guess_directions",
    "hermite_function",
    "integrator_inputs",
    "interval_maps",
    "planar_structure",
    "rk4_function",
    "straight_line_guess",
]

#: The transcriptions :func:`interval_maps` knows.
METHODS = ("multiple-shooting", "collocation")
#: The interpolant that is consistent with each transcription.
INTERPOLATION = {"multiple-shooting": "rk4", "collocation": "hermite"}


@lru_cache(maxsize=32)
def dynamics_function(sys: System) -> ca.Function:
    """``f(x, u, p) -> xdot`` of ``sys``, built once per system (through the bridge)."""
    return bridge.system_function(sys)


@lru_cache(maxsize=32)
def rk4_function(sys: System) -> ca.Function:
    """One RK4 step ``(x, u, p, h) -> x(h)`` with the input held at ``u``.

    Examples
    --------
    >>> from flatctl.models import unicycle
    >>> step = rk4_function(unicycle())
    >>> [round(float(v), 6) for v in step([0, 0, 0], [1, 0], [], 2.0).full().ravel()]
    [2.0, 0.0, 0.0]
    """
    f = dynamics_function(sys)
    x, u = ca.SX.sym("x", sys.nstates), ca.SX.sym("u", sys.ninputs)
    p, h = ca.SX.sym("p", len(sys.parameters)), ca.SX.sym("h")
    k1 = f(x, u, p)
    k2 = f(x + h / 2 * k1, u, p)
    k3 = f(x + h / 2 * k2, u, p)
    k4 = f(x + h * k3, u, p)
    return ca.Function("rk4", [x, u, p, h], [x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)],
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


def interval_maps(sys: System, method: str, X, U, p, h):
    """(defects, midpoints) of all N intervals, each n x N.

    ``X`` is n x (N+1), ``U`` is m x N, ``p`` the parameter vector, ``h`` the step.
    A defect is zero when the interval obeys the transcription; the midpoint is the
    state at t_k + h/2 of the consistent interpolant.
    """
    N = U.shape[1]
    if method == "multiple-shooting":
        rk4 = rk4_function(sys).map(N)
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
        X = ca.reshape(w[:nx], n, N + 1) if isinstance(w, ca.SX) else \
            np.reshape(np.asarray(w, float)[:nx], (n, N + 1), order="F")
        U = ca.reshape(w[nx:nx + m * N], m, N) if isinstance(w, ca.SX) else \
            np.reshape(np.asarray(w, float)[nx:nx + m * N], (m, N), order="F")
        return X, U, (w[-1] if self.free_tf else None)

    def pack(self, X, U, tf=None) -> np.ndarray:
        parts = [np.ravel(X, order="F"), np.ravel(U, order="F")]
        return np.concatenate(parts + ([[float(tf)]] if self.free_tf else []))


@dataclass(frozen=True)
class PlanarStructure:
    """A unicycle-like structure x' = sigma cos(theta), y' = sigma sin(theta).

    ``speed`` is ``("input" | "state", index)``: where sigma, the signed speed, sits.
    """

    x: int
    y: int
    theta: int
    speed: tuple[str, int]


@lru_cache(maxsize=32)
def planar_structure(sys: System) -> PlanarStructure | None:
    """Detect x' = sigma cos(theta), y' = sigma sin(theta) with sigma a state or input.

    Used only to build initial guesses (heading along the straight line, signed speed).

    Examples
    --------
    >>> from flatctl.models import extended_unicycle
    >>> planar_structure(extended_unicycle())
    PlanarStructure(x=0, y=1, theta=3, speed=('state', 2))
    """
    names = sys.state_names
    if "x" not in names or "y" not in names:
        return None
    ix, iy = names.index("x"), names.index("y")
    fx, fy = sys.f[ix], sys.f[iy]
    for k, th in enumerate(sys.states):
        if k in (ix, iy) or th not in fx.free_symbols:
            continue
        sigma = sp.simplify(fx / sp.cos(th))
        if not isinstance(sigma, sp.Symbol) or sp.simplify(fy - sigma * sp.sin(th)) != 0:
            continue
        if sigma in sys.inputs:
            return PlanarStructure(ix, iy, k, ("input", sys.inputs.index(sigma)))
        if sigma in sys.states:
            return PlanarStructure(ix, iy, k, ("state", sys.states.index(sigma)))
    return None


@lru_cache(maxsize=32)
def integrator_inputs(sys: System) -> tuple[tuple[int, int], ...]:
    """Pairs (input j, state i) with dx_i/dt = u_j exactly (theta' = omega, v' = a)."""
    pairs = []
    for j, u in enumerate(sys.inputs):
        for i, fi in enumerate(sys.f):
            if fi == u:
                pairs.append((j, i))
                break
    return tuple(pairs)


def fill_ends(x0: np.ndarray, xf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Boundary values with free (NaN) entries taken from the other end, else 0."""
    a = np.where(np.isnan(x0), np.where(np.isnan(xf), 0.0, xf), x0)
    return a, np.where(np.isnan(xf), a, xf)


def guess_directions(sys: System, x0: np.ndarray, xf: np.ndarray,
                     speed_bounds: tuple[float, float]) -> tuple[int, ...]:
    """Driving directions (+1 forward, -1 backward) worth trying as initial guesses.

    Both, unless the system has no unicycle-like structure (then one generic guess),
    the speed bounds exclude one sign, or a fixed nonzero boundary speed picks one.
    """
    st = planar_structure(sys)
    if st is None:
        return (1,)
    lo, hi = speed_bounds
    dirs = [d for d in (1, -1) if (hi > 0 if d > 0 else lo < 0)]
    if st.speed[0] == "state":
        fixed = [v for v in (x0[st.speed[1]], xf[st.speed[1]]) if not np.isnan(v) and v != 0]
        if fixed:
            dirs = [d for d in dirs if any(np.sign(v) == d for v in fixed)] or dirs
    return tuple(dirs) or (1,)


def straight_line_guess(sys: System, N: int, x0: np.ndarray, xf: np.ndarray, tf: float,
                        direction: int, lower: tuple, upper: tuple) -> tuple:
    """(X, U): states interpolated along the straight line, a nonzero signed speed.

    With the planar structure the heading turns from theta0 to the line's heading (or
    its reverse for ``direction = -1``) in the first 15 % of the nodes and to thetaf in
    the last 15 %; inputs that integrate a state (theta' = omega) are its finite
    differences; other inputs sit at the middle of their bounds (or 0). ``lower`` and
    ``upper`` are (X bounds, U bounds) used to clip the guess.
    """
    a, b = fill_ends(x0, xf)
    tau = np.linspace(0.0, 1.0, N + 1)
    X = a[:, None] + (b - a)[:, None] * tau[None, :]
    U = np.zeros((sys.ninputs, N))
    st = planar_structure(sys)
    if st is not None:
        dx, dy = b[st.x] - a[st.x], b[st.y] - a[st.y]
        length = float(np.hypot(dx, dy))
        psi = np.arctan2(dy, dx) + (np.pi if direction < 0 else 0.0) if length > 1e-9 \
            else a[st.theta]
        psi += 2 * np.pi * np.round((a[st.theta] - psi) / (2 * np.pi))
        X[st.theta] = (psi + (a[st.theta] - psi) * np.clip(1 - tau / 0.15, 0, 1)
                       + (b[st.theta] - psi) * np.clip((tau - 0.85) / 0.15, 0, 1))
        speed = direction * length / tf
        kind, idx = st.speed
        if kind == "input":
            U[idx] = speed
        else:
            X[idx, 1:-1] = speed
            X[idx, 0] = speed if np.isnan(x0[idx]) else x0[idx]
            X[idx, -1] = speed if np.isnan(xf[idx]) else xf[idx]
    h = tf / N
    integrated = dict(integrator_inputs(sys))
    for j in range(sys.ninputs):
        if j in integrated:
            U[j] = np.diff(X[integrated[j]]) / h
        elif not (st is not None and st.speed == ("input", j)):
            lo, hi = lower[1][j, 0], upper[1][j, 0]
            U[j] = 0.5 * (lo + hi) if np.isfinite(lo + hi) else 0.0
    return np.clip(X, lower[0], upper[0]), np.clip(U, lower[1], upper[1])
