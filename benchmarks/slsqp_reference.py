"""The course exercise's transcription of the reference problem, solved by SciPy SLSQP.

Unicycle from (0, 0, -pi/2) to (5, 5, -pi/2), |v| <= 0.5, |omega| <= 1, free tf, cost
time_weight * tf + integral (v^2 + omega^2) dt. Written the way the exercise does it:
one decision vector z = [tf, states (N+1 x 3, row by row), inputs (N x 2)], the
dynamics steps as equality constraints (Euler as in the exercise, or RK4), simple
bounds on the inputs and tf, and ``scipy.optimize.minimize(method="SLSQP")`` with its
default finite-difference gradients. Used by ``bench_ocp.py`` as a baseline; run it
directly to print the optimum: ``python benchmarks/slsqp_reference.py``.
"""

from __future__ import annotations

import time

import numpy as np
from scipy.optimize import Bounds, minimize

S_DIM, U_DIM = 3, 2
V_MAX, OM_MAX = 0.5, 1.0
S_0 = np.array([0.0, 0.0, -np.pi / 2])
S_F = np.array([5.0, 5.0, -np.pi / 2])


def pack(tf: float, s: np.ndarray, u: np.ndarray) -> np.ndarray:
    """[tf, s (N+1 x 3) row by row, u (N x 2) row by row]."""
    return np.concatenate([[tf], s.ravel(), u.ravel()])


def unpack(z: np.ndarray, N: int) -> tuple[float, np.ndarray, np.ndarray]:
    s = z[1:1 + (N + 1) * S_DIM].reshape(N + 1, S_DIM)
    u = z[1 + (N + 1) * S_DIM:].reshape(N, U_DIM)
    return float(z[0]), s, u


def _f(s: np.ndarray, u: np.ndarray) -> np.ndarray:
    th = s[:, 2]
    return np.stack([u[:, 0] * np.cos(th), u[:, 0] * np.sin(th), u[:, 1]], axis=1)


def _step(s: np.ndarray, u: np.ndarray, h: float, scheme: str) -> np.ndarray:
    if scheme == "euler":
        return s + h * _f(s, u)
    k1 = _f(s, u)
    k2 = _f(s + h / 2 * k1, u)
    k3 = _f(s + h / 2 * k2, u)
    k4 = _f(s + h * k3, u)
    return s + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def initial_guess(N: int, direction: int = 1, tf: float = 17.0) -> np.ndarray:
    """Straight line, heading along it (or reversed), constant speed."""
    tau = np.linspace(0.0, 1.0, N + 1)[:, None]
    s = S_0 + (S_F - S_0) * tau
    s[1:-1, 2] = np.pi / 4 if direction > 0 else -3 * np.pi / 4
    u = np.zeros((N, U_DIM))
    u[:, 0] = direction * np.hypot(*(S_F - S_0)[:2]) / tf
    return pack(tf, s, u)


def optimize_trajectory(N: int = 20, time_weight: float = 1.0, scheme: str = "euler",
                        direction: int = 1, maxiter: int = 500):
    """(tf, s, u, scipy result, seconds) of the SLSQP solve."""
    def cost(z):
        tf, _, u = unpack(z, N)
        return tf / N * np.sum(time_weight + u[:, 0] ** 2 + u[:, 1] ** 2)

    def dynamics(z):
        tf, s, u = unpack(z, N)
        return (s[1:] - _step(s[:-1], u, tf / N, scheme)).ravel()

    def boundary(z):
        _, s, _ = unpack(z, N)
        return np.concatenate([s[0] - S_0, s[-1] - S_F])

    lo = pack(1e-3, np.full((N + 1, S_DIM), -np.inf), np.tile([-V_MAX, -OM_MAX], (N, 1)))
    hi = pack(np.inf, np.full((N + 1, S_DIM), np.inf), np.tile([V_MAX, OM_MAX], (N, 1)))
    start = time.perf_counter()
    res = minimize(cost, initial_guess(N, direction), method="SLSQP", bounds=Bounds(lo, hi),
                   constraints=[{"type": "eq", "fun": dynamics}, {"type": "eq", "fun": boundary}],
                   options={"maxiter": maxiter, "ftol": 1e-9})
    seconds = time.perf_counter() - start
    tf, s, u = unpack(res.x, N)
    return tf, s, u, res, seconds


if __name__ == "__main__":
    for n in (20, 50):
        tf, s, u, res, sec = optimize_trajectory(n)
        print(f"SLSQP Euler N={n}: tf = {tf:.4f} s, cost = {res.fun:.4f}, {res.message} "
              f"({res.nit} iterations, {sec:.2f} s)")
