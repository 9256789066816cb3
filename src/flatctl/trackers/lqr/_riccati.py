"""Riccati recursions of the time-varying LQR (section 3.1): gains along a reference.

For e_k+1 = A_k e_k + B_k v_k, :func:`riccati_gains` runs the backward recursion
P_n = Q_f and, for k = n-1 .. 0, K_k = (R + B'PB)^-1 B'PA, P_k = Q + A'P(A - B K_k): the
gains of the time-varying LQR along a reference (u = u_d - K_k e) and the cost-to-go P_k
(which the MPC also takes as its terminal weight); :func:`dare_gains` gives the
frozen-time (per-point infinite-horizon) gains by the structure-preserving doubling
algorithm, batched over points.
"""

from __future__ import annotations

import functools

import casadi as ca
import numpy as np

from ...errors import ModelError

__all__ = ["RICCATI_CHUNKS", "dare_gains", "riccati_gains", "symmetric"]

# ---------------------------------------------------------------- numpy: TV-LQR gains
#: Steps of the backward recursion per call of its mapaccum'ed step (CasADi's VM):
#: long chunks for the bulk, short ones for the rest.
RICCATI_CHUNKS = (256, 16)


@functools.lru_cache(maxsize=16)
def _riccati_chunk(nx: int, nu: int, steps: int) -> ca.Function:
    """``steps`` backward Riccati steps in one call: ``(P, A, B, Q, R) -> (P_end, K, P)``
    with A (nx, nx steps), B (nx, nu steps) in backward order; Q, R held."""
    P, A, B = ca.SX.sym("P", nx, nx), ca.SX.sym("A", nx, nx), ca.SX.sym("B", nx, nu)
    Q, R = ca.SX.sym("Q", nx, nx), ca.SX.sym("R", nu, nu)
    PB = ca.mtimes(P, B)
    K = ca.solve(R + ca.mtimes(B.T, PB), ca.mtimes(PB.T, A))
    P_prev = symmetric(Q + ca.mtimes(A.T, ca.mtimes(P, A) - ca.mtimes(PB, K)))
    step = ca.Function("flatctl_riccati_step", [P, A, B, Q, R], [P_prev, K, P_prev])
    return step.mapaccum("flatctl_riccati", steps, 1)


def riccati_gains(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray,
                  Qf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K (n, nu, nx), P (n+1, nx, nx)) of the backward recursion from P_n = Qf.

    The recursion runs in CasADi's virtual machine, :data:`RICCATI_CHUNKS` steps a call
    (a step of numpy calls costs ~25 us, one of the VM a fraction of that).

    Examples
    --------
    >>> A, B = np.array([[[1.0, 0.1], [0.0, 1.0]]] * 3), np.array([[[0.0], [0.1]]] * 3)
    >>> K, P = riccati_gains(A, B, np.eye(2), np.eye(1), np.eye(2))
    >>> K.shape, P.shape, bool(np.all(np.linalg.eigvalsh(P) > 0))
    ((3, 1, 2), (4, 2, 2), True)
    """
    n, nx, nu = A.shape[0], A.shape[1], B.shape[2]
    K, P = np.empty((n, nu, nx)), np.empty((n + 1, nx, nx))
    P[n] = Pk = np.asarray(Qf, dtype=float)
    Ab, Bb = A[::-1], B[::-1]          # backward order
    done = 0
    while done < n:
        size = RICCATI_CHUNKS[0] if n - done >= RICCATI_CHUNKS[0] else RICCATI_CHUNKS[1]
        take = min(size, n - done)
        a = np.zeros((size, nx, nx)) + np.eye(nx)
        b = np.zeros((size, nx, nu))
        a[:take], b[:take] = Ab[done:done + take], Bb[done:done + take]
        # CasADi is column-major: a stack of matrices side by side is (nx, nx * size)
        _, Ks, Ps = _riccati_chunk(nx, nu, size)(
            Pk, np.hstack(list(a)), np.hstack(list(b)), Q, R)
        Ks = np.asarray(Ks).reshape(nu, size, nx).transpose(1, 0, 2)[:take]
        Ps = np.asarray(Ps).reshape(nx, size, nx).transpose(1, 0, 2)[:take]
        idx = n - 1 - done - np.arange(take)
        K[idx], P[idx] = Ks, Ps
        Pk = P[idx[-1]]
        done += take
    return K, P


def dare_gains(A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, *,
               iterations: int = 60, rtol: float = 1e-11) -> tuple[np.ndarray, np.ndarray]:
    """Frozen-time gains: the infinite-horizon DARE at every point, batched (doubling).

    The structure-preserving doubling iteration A <- A (I + G H)^-1 A,
    G <- G + A (I + G H)^-1 G A', H <- H + A' H (I + G H)^-1 A from (A, B R^-1 B', Q)
    converges quadratically to the stabilizing P when (A, B) is stabilizable and (A, Q)
    detectable at that point; K = (R + B'PB)^-1 B'PA.

    Raises
    ------
    ModelError
        A point where the iteration does not converge (no stabilizing solution: the
        linearization there is not stabilizable), named by its index.
    """
    n, nx = A.shape[0], A.shape[1]
    G = B @ np.linalg.solve(R, np.swapaxes(B, 1, 2))
    H = np.broadcast_to(Q, (n, nx, nx)).copy()
    Ak, eye = A.copy(), np.eye(nx)
    for _ in range(iterations):
        W = np.linalg.solve(eye + G @ H, np.concatenate([Ak, G], axis=2))
        WA, WG = W[:, :, :nx], W[:, :, nx:]
        H_next = H + np.swapaxes(Ak, 1, 2) @ H @ WA
        G = G + Ak @ WG @ np.swapaxes(Ak, 1, 2)
        Ak = Ak @ WA
        change = np.abs(H_next - H).max(axis=(1, 2)) / np.maximum(1.0, np.abs(H_next).max(
            axis=(1, 2)))
        H = 0.5 * (H_next + np.swapaxes(H_next, 1, 2))
        if np.all(change <= rtol):
            break
    bad = np.flatnonzero(~(np.isfinite(H).all(axis=(1, 2)) & (change <= 1e3 * rtol)))
    if bad.size:
        raise ModelError(f"The frozen-time Riccati equation has no stabilizing solution at "
                         f"{bad.size} reference points (first: index {int(bad[0])}): the "
                         "linearization there is not stabilizable. Fix: use the "
                         "time-varying gains (frozen=False), or a reference that keeps the "
                         "model controllable (e.g. nonzero speed).")
    BT = np.swapaxes(B, 1, 2)
    K = np.linalg.solve(R + BT @ H @ B, BT @ H @ A)
    return K, H


def symmetric(M: ca.SX) -> ca.SX:
    """M from its upper triangle only (the lower one is never computed)."""
    return ca.triu(M) + ca.triu(M, False).T
