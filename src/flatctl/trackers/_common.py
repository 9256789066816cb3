"""What every tracker family shares about its reference: the samples and the linearization.

- :func:`check_reference`: the system is a flatctl System and the reference a trajectory of
  it (the same states and inputs);
- :func:`sample_times` / :func:`uniform_step`: the sample times t_k = k dt of a reference,
  and the step of a given grid (equally spaced, at least two);
- :func:`discrete_jacobians`: A_k, B_k of the RK4 step x_k+1 = F(x_k, u_k)
  (:func:`flatctl.compile.plant_step`, input held over h; a discrete model's own update)
  at many points in one call -- exact Jacobians by CasADi, through the one bridge;
- :func:`bounds_key`: ``{name: (lo, hi)}`` checked and sorted;
- :func:`check_weights`: the weights Q >= 0 and R > 0 of a quadratic tracking cost.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping

import casadi as ca
import numpy as np

from ..compile import plant_step
from ..errors import InputError, ModelError
from ..symbolic import System

__all__ = ["bounds_key", "check_reference", "check_weights", "discrete_jacobians",
           "sample_times", "uniform_step"]


@functools.lru_cache(maxsize=32)
def _jacobian_function(sys: System) -> ca.Function:
    """``(x, u, p, h) -> (A, B, x_next)`` of the RK4 step (a discrete model: of its update
    f itself), through the one bridge."""
    x, u = ca.SX.sym("x", sys.nstates), ca.SX.sym("u", sys.ninputs)
    p, h = ca.SX.sym("p", len(sys.parameters)), ca.SX.sym("h")
    nxt = plant_step(sys)(x, u, p, h)
    return ca.Function("flatctl_rk4_jacobians", [x, u, p, h],
                       [ca.jacobian(nxt, x), ca.jacobian(nxt, u), nxt],
                       ["x", "u", "p", "h"], ["A", "B", "x_next"])


def discrete_jacobians(sys: System, X: np.ndarray, U: np.ndarray, h: float, params=()
                       ) -> tuple[np.ndarray, np.ndarray]:
    """A (n, nx, nx) and B (n, nx, nu) of the RK4 step at the columns of X (nx, n), U (nu, n).

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> A, B = discrete_jacobians(unicycle(), np.zeros((3, 1)), np.array([[1.0], [0.0]]), 0.1)
    >>> (A[0].round(3) + 0.0).tolist(), (B[0].round(3) + 0.0).tolist()
    ([[1.0, 0.0, 0.0], [0.0, 1.0, 0.1], [0.0, 0.0, 1.0]], [[0.1, 0.0], [0.0, 0.005], [0.0, 0.1]])
    """
    n, nx, nu = X.shape[1], sys.nstates, sys.ninputs
    p = np.asarray(params, dtype=float).reshape(-1, 1)
    A, B, _ = _jacobian_function(sys)(X, U, p, h)
    A = np.asarray(A).reshape(nx, n, nx).transpose(1, 0, 2)
    B = np.asarray(B).reshape(nx, n, nu).transpose(1, 0, 2)
    return np.ascontiguousarray(A), np.ascontiguousarray(B)


def sample_times(reference, dt: float) -> np.ndarray:
    """t_k = k dt, k = 0 .. floor(tf / dt): the sample times of a reference (as simulate's)."""
    if isinstance(dt, bool) or not isinstance(dt, (int, float)) or not 0 < dt < math.inf:
        raise ModelError(f"dt must be a finite number > 0 (s); got {dt!r}. Fix: e.g. dt=0.1.")
    return np.arange(math.floor(reference.tf / dt + 1e-9) + 1) * float(dt)


def check_reference(sys: System, reference) -> None:
    if not isinstance(sys, System):
        raise ModelError(f"The tracker needs a flatctl System; got {type(sys).__name__} "
                         f"{sys!r:.60}. Fix: e.g. flatctl.builtin('extended-unicycle') or "
                         "load_model(FILE).system.")
    if not (hasattr(reference, "at") and hasattr(reference, "system")):
        raise ModelError(f"The reference must be a Trajectory (x_d(t), u_d(t): "
                         f"flatctl.plan(...)); got {type(reference).__name__}.")
    theirs = reference.system
    if (theirs.state_names, theirs.input_names) != (sys.state_names, sys.input_names):
        raise ModelError(f"The reference is a trajectory of {theirs.name!r} (states "
                         f"{list(theirs.state_names)}, inputs {list(theirs.input_names)}), not "
                         f"of {sys.name!r} {list(sys.state_names)}. Fix: plan on {sys.name!r}.")


def bounds_key(bounds) -> tuple:
    """``{name: (lo, hi)}`` as a sorted tuple (a cache key), each entry a pair."""
    if bounds is not None and not isinstance(bounds, Mapping):
        raise ModelError(f"bounds must be a mapping {{name: (lo, hi)}}; got "
                         f"{type(bounds).__name__}. Fix: e.g. bounds={{'a': (-0.5, 0.5)}}.")
    out = []
    for k, v in dict(bounds or {}).items():
        if isinstance(v, (str, bytes)) or not hasattr(v, "__len__") or len(v) != 2:
            raise ModelError(f"bounds[{k!r}] must be a pair (lo, hi); got {v!r}. Fix: e.g. "
                             f"bounds={{{k!r}: (-1.0, 1.0)}}.")
        out.append((k, tuple(v)))
    return tuple(sorted(out))


def uniform_step(times: np.ndarray) -> float:
    try:
        times = np.asarray(times, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"times must be sample times in seconds; got {times!r:.60}.") from None
    if times.ndim != 1 or times.size < 2:
        raise InputError(f"times must be at least two equally spaced sample times (the gains "
                         f"of a grid); got shape {times.shape}. Fix: e.g. "
                         "numpy.arange(0, tf, dt).")
    if not np.all(np.isfinite(times)):
        raise InputError(f"times must be finite; got {times[~np.isfinite(times)][:3]}.")
    steps = np.diff(times)
    h = float(steps.mean())
    if not (h > 0 and np.allclose(steps, h, rtol=1e-9, atol=1e-12)):
        raise InputError(f"times must be equally spaced (one gain per sample of a sampled-data "
                         f"loop); got steps from {steps.min():.6g} to {steps.max():.6g} s.")
    return h


def _weight(value, n: int, what: str) -> np.ndarray:
    """A symmetric positive (semi)definite n x n weight from a matrix or a diagonal."""
    if isinstance(value, (str, bytes, bool)):
        raise ModelError(f"{what} must be numbers (a matrix or its diagonal); got "
                         f"{value!r:.80}. Fix: e.g. {what}=[{', '.join(['1'] * n)}].")
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ModelError(f"{what} must be numbers (a matrix or its diagonal); got "
                         f"{value!r:.80}.") from None
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    if arr.ndim == 1:
        arr = np.diag(arr) if arr.size == n else arr
    example = f"{what}=[{', '.join(['1'] * n)}]"
    if arr.shape != (n, n):
        raise ModelError(f"{what} must be {n} x {n} (or {n} diagonal entries); got shape "
                         f"{arr.shape}. Fix: e.g. {example}.")
    if not np.all(np.isfinite(arr)):
        raise ModelError(f"{what} must be finite; got {arr.tolist()}. Fix: e.g. {example}.")
    if not np.allclose(arr, arr.T):
        raise ModelError(f"{what} must be symmetric; got {arr.tolist()}. Fix: e.g. "
                         f"{example}, or (M + M') / 2.")
    return arr


def check_weights(sys: System, Q, R) -> tuple[np.ndarray, np.ndarray]:
    """Q (nx x nx, >= 0) and R (nu x nu, > 0) of ``sys``, checked."""
    Qm, Rm = _weight(Q, sys.nstates, "Q"), _weight(R, sys.ninputs, "R")
    if np.linalg.eigvalsh(Qm).min() < -1e-12:
        raise ModelError(f"Q must be positive semidefinite; its eigenvalues are "
                         f"{np.linalg.eigvalsh(Qm).round(6).tolist()}. Fix: weights >= 0, "
                         f"e.g. Q=[{', '.join(['1'] * sys.nstates)}].")
    if np.linalg.eigvalsh(Rm).min() <= 0:
        raise ModelError(f"R must be positive definite (the Riccati recursion divides by "
                         f"R + B'PB); its eigenvalues are {np.linalg.eigvalsh(Rm).tolist()}. "
                         f"Fix: weights > 0, e.g. R=[{', '.join(['1'] * sys.ninputs)}].")
    return Qm, Rm
