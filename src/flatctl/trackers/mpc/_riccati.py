"""The Riccati factorization and solve of the MPC's QPs, in SX (the linear algebra of
:class:`~flatctl.trackers.mpc.StageQP`'s Newton steps and of its polish).

One factorization of an equality-constrained LQ problem with stage weights Q~_k, R~_k (the
interior point's barrier terms, or the polish's penalty, on their diagonals) and terminal
weight Q~_N, backwards (P_N = Q~_N):

    Huu_k = R~_k + B_k' P_k+1 B_k,  Hux_k = B_k' P_k+1 A_k,  K_k = -Huu_k^-1 Hux_k,
    P_k = Q~_k + A_k' P_k+1 A_k + Hux_k' K_k,

then any number of solves with the same factors (the affine terms backwards, the rollout
forwards): O(N (nx + nu)^3) per factorization, O(N (nx + nu)^2) per solve. Every division
is one reciprocal per Cholesky pivot; the solves multiply.
"""

from __future__ import annotations

import casadi as ca

from ..lqr import symmetric

__all__ = ["chol", "chol_solve", "factor", "reciprocal", "solve"]


def reciprocal(v):
    """1 / v as a value to multiply by. Written 2 / (2 v) -- the same number, since
    doubling is exact -- because CasADi rewrites x * (1 / v) back into x / v, and one
    division per use is what the reciprocal is there to save."""
    return 2 / (2 * v)


def chol(M: list[list]) -> tuple[list[list], list]:
    """(L, 1 / diag(L)) with L L' = M: the reciprocals are kept so that every solve
    multiplies (a division costs several multiplications in C)."""
    n = len(M)
    L: list[list] = [[None] * n for _ in range(n)]
    inv: list = [None] * n
    for j in range(n):
        L[j][j] = ca.sqrt(M[j][j] - sum((L[j][k] * L[j][k] for k in range(j)), ca.SX(0)))
        inv[j] = reciprocal(L[j][j])
        for i in range(j + 1, n):
            L[i][j] = (M[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))) * inv[j]
    return L, inv


def chol_solve(factor_: tuple[list[list], list], b: ca.SX) -> ca.SX:
    """(L L')^-1 b, column by column, from :func:`chol`'s factor."""
    L, inv = factor_
    n, cols = len(L), []
    for c in range(b.shape[1]):
        y: list = [None] * n
        for i in range(n):
            y[i] = (b[i, c] - sum((L[i][k] * y[k] for k in range(i)), ca.SX(0))) * inv[i]
        x: list = [None] * n
        for i in range(n - 1, -1, -1):
            x[i] = (y[i] - sum((L[k][i] * x[k] for k in range(i + 1, n)), ca.SX(0))) * inv[i]
        cols.append(ca.vertcat(*x))
    return ca.horzcat(*cols)


def factor(A, B, Qt, Rt, QN, nu: int) -> list:
    """Per stage (P_k+1, L_k, K_k, Hux_k), backwards; P symmetric from its triangle.
    ``Qt`` holds the weights of x_1 .. x_N-1, ``Rt`` those of u_0 .. u_N-1."""
    N, P = len(A), QN
    out: list = [None] * N
    for k in range(N - 1, -1, -1):
        PA, PB = ca.mtimes(P, A[k]), ca.mtimes(P, B[k])
        Huu = Rt[k] + ca.mtimes(B[k].T, PB)
        Hux = ca.mtimes(PB.T, A[k])
        L = chol([[Huu[i, j] for j in range(nu)] for i in range(nu)])
        K = -chol_solve(L, Hux)
        out[k] = (P, L, K, Hux)
        if k > 0:
            P = symmetric(Qt[k - 1] + ca.mtimes(A[k].T, PA) + ca.mtimes(Hux.T, K))
    return out


def solve(fact, A, B, c, q, r, x0):
    """x_1..x_N, u_0..u_N-1 of the equality-constrained LQ problem with linear terms q
    (of x_1..x_N) and r (of u_0..u_N-1), from one factorization."""
    N, p = len(A), q[-1]
    ks: list = [None] * N
    for k in range(N - 1, -1, -1):
        P, L, _, Hux = fact[k]
        pc = ca.mtimes(P, c[k]) + p
        ks[k] = -chol_solve(L, r[k] + ca.mtimes(B[k].T, pc))
        if k > 0:
            p = q[k - 1] + ca.mtimes(A[k].T, pc) + ca.mtimes(Hux.T, ks[k])
    xs, us, x = [], [], x0
    for k in range(N):
        u = ca.mtimes(fact[k][2], x) + ks[k]
        x = ca.mtimes(A[k], x) + ca.mtimes(B[k], u) + c[k]
        us.append(u)
        xs.append(x)
    return xs, us
