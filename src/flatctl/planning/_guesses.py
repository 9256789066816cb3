"""Initial guesses of the planner: straight lines, both driving directions.

Built from the structure of the model (:func:`flatctl.symbolic.planar_structure`: which
states are x, y and the heading, where the signed speed sits) and from which inputs
integrate a state exactly (theta' = omega).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..symbolic import System, integrator_inputs, integrator_states, planar_structure

__all__ = ["fill_ends", "guess_directions", "straight_line_guess"]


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
                        direction: int, lower: Sequence[np.ndarray],
                        upper: Sequence[np.ndarray]) -> tuple:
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
    if st is None:
        # a chain of integrators (p' = v): the rate state moves the guess along the line at
        # the constant rate it needs, so the guess is consistent with the chain
        for i, j in integrator_states(sys):
            X[j, 1:-1] = (b[i] - a[i]) / tf
    integrated = dict(integrator_inputs(sys))
    for j in range(sys.ninputs):
        if j in integrated:
            U[j] = np.diff(X[integrated[j]]) / h
        elif not (st is not None and st.speed == ("input", j)):
            lo, hi = lower[1][j, 0], upper[1][j, 0]
            # the middle of a finite range, else 0 (lo + hi of an open range is -inf + inf)
            U[j] = 0.5 * (lo + hi) if np.isfinite(lo) and np.isfinite(hi) else 0.0
    return np.clip(X, lower[0], upper[0]), np.clip(U, lower[1], upper[1])
