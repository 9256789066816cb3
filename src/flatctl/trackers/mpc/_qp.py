"""flatctl's own QP solver of the MPC: a Riccati-based primal-dual interior point in SX.

:class:`StageQP` is the QP of one multiple-shooting MPC step,

    min  sum_j 1/2 x_j'Q x_j + q_j'x_j + 1/2 u_j'R u_j + r_j'u_j + 1/2 x_N'P x_N + q_N'x_N
    s.t. x_0 given, x_j+1 = A_j x_j + B_j u_j + c_j,  lo <= z <= hi (finite entries),

solved by a primal-dual interior point (Mehrotra predictor-corrector) whose every Newton
step is one Riccati factorization (shared by the predictor and the corrector) and two
solves, O(N (nx + nu)^3) per iteration instead of the O((N (nx + nu))^3) of a dense KKT
system. The iteration is one SX function (:meth:`StageQP.iteration`), run at most a given
number of times (the caller stops once the iterate it returns is solved): straight-line
code with no branch, no allocation and a known cost, which flatctl's C emitter writes like
any law. Iterates stay strictly inside the bounds (fraction to the boundary 0.995, a full
step when it keeps every slack above 0.5 % of its value), so a command taken from any
iterate is within them. The structural zeros and constants of A_j, B_j (the Jacobian's
sparsity: 1 on the diagonal, dt where an input drives a state) are built in, and only the
upper triangle of each P is computed.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..lqr import symmetric

__all__ = ["MU_MIN", "TAU", "StageQP"]

#: Smallest complementarity target of the interior point: keeps every slack > 0.
MU_MIN = 1e-8
#: Fraction to the boundary of the interior point's steps.
TAU = 0.995


def _reciprocal(v):
    """1 / v as a value to multiply by. Written 2 / (2 v) -- the same number, since
    doubling is exact -- because CasADi rewrites x * (1 / v) back into x / v, and one
    division per use is what the reciprocal is there to save."""
    return 2 / (2 * v)


def _chol(M: list[list]) -> tuple[list[list], list]:
    """(L, 1 / diag(L)) with L L' = M: the reciprocals are kept so that every solve
    multiplies (a division costs several multiplications in C)."""
    n = len(M)
    L: list[list] = [[None] * n for _ in range(n)]
    inv: list = [None] * n
    for j in range(n):
        L[j][j] = ca.sqrt(M[j][j] - sum((L[j][k] * L[j][k] for k in range(j)), ca.SX(0)))
        inv[j] = _reciprocal(L[j][j])
        for i in range(j + 1, n):
            L[i][j] = (M[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), ca.SX(0))) * inv[j]
    return L, inv


def _chol_solve(factor: tuple[list[list], list], b: ca.SX) -> ca.SX:
    """(L L')^-1 b, column by column, from :func:`_chol`'s factor."""
    L, inv = factor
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


@dataclass(frozen=True, eq=False)
class StageQP:
    """The structure of one MPC QP and its interior-point functions (see the module).

    Parameters
    ----------
    nx, nu, N : int
    A_fixed, B_fixed : ndarray
        Shapes (nx, nx) and (nx, nu): the value of every entry the Jacobian fixes (0 for a
        structural zero, a constant such as 1 or dt), NaN for the entries that vary (these
        come with the data, column-major).
    Q, R : ndarray
        Stage weights (the terminal one comes with the data).
    lower, upper : (indices into z, values)
        Finite bounds of z = [u_0, x_1, u_1, x_2, ..., u_N-1, x_N].

    The data vector d of one QP is [x_0, then per stage j: the varying entries of A_j and
    of B_j (column-major) and c_j, then q_1 .. q_N, r_0 .. r_N-1, P (column-major)].
    """

    nx: int
    nu: int
    N: int
    A_fixed: np.ndarray
    B_fixed: np.ndarray
    Q: np.ndarray
    R: np.ndarray
    lower: tuple[np.ndarray, np.ndarray]
    upper: tuple[np.ndarray, np.ndarray]

    @property
    def nz(self) -> int:
        return self.N * (self.nx + self.nu)

    @property
    def n_varying(self) -> tuple[int, int]:
        return int(np.isnan(self.A_fixed).sum()), int(np.isnan(self.B_fixed).sum())

    @property
    def nd(self) -> int:
        na, nb = self.n_varying
        return self.nx + self.N * (na + nb + self.nx) + self.N * (self.nx + self.nu) \
            + self.nx * self.nx

    # ------------------------------------------------------------ data packing
    def _matrix(self, fixed: np.ndarray, values) -> ca.SX:
        """An SX matrix with the fixed entries as constants and ``values`` elsewhere."""
        rows, cols = fixed.shape
        M = ca.SX(rows, cols)
        it = iter(values)
        for j in range(cols):
            for i in range(rows):
                v = fixed[i, j]
                if np.isnan(v):
                    M[i, j] = next(it)
                elif v != 0:
                    M[i, j] = float(v)
        return M

    def unpack(self, d: ca.SX):
        """(x0, A list, B list, c list, q list (x_1..x_N), r list, P) from data ``d``."""
        nx, nu, N = self.nx, self.nu, self.N
        na, nb = self.n_varying
        pos = 0

        def take(n):
            nonlocal pos
            out = d[pos:pos + n]
            pos += n
            return out
        x0 = take(nx)
        A, B, c = [], [], []
        for _ in range(N):
            A.append(self._matrix(self.A_fixed, ca.vertsplit(take(na)) if na else []))
            B.append(self._matrix(self.B_fixed, ca.vertsplit(take(nb)) if nb else []))
            c.append(take(nx))
        q = [take(nx) for _ in range(N)]
        r = [take(nu) for _ in range(N)]
        P = ca.reshape(take(nx * nx), nx, nx)
        return x0, A, B, c, q, r, P

    def pack(self, x0, A, B, c, q, r, P) -> ca.SX:
        """The data vector from its parts (SX or numeric), the inverse of :meth:`unpack`."""
        mask_a, mask_b = np.isnan(self.A_fixed).T.ravel(), np.isnan(self.B_fixed).T.ravel()
        parts = [ca.vec(x0)]
        for k in range(self.N):
            parts += [ca.vec(A[k])[np.flatnonzero(mask_a).tolist()],
                      ca.vec(B[k])[np.flatnonzero(mask_b).tolist()], ca.vec(c[k])]
        parts += [ca.vec(v) for v in q] + [ca.vec(v) for v in r] + [ca.vec(P)]
        return ca.vertcat(*parts)

    # ------------------------------------------------------------ the pieces
    def _split(self, z):
        """(x_1..x_N, u_0..u_N-1) of z."""
        nx, nu = self.nx, self.nu
        w = nx + nu
        return ([z[k * w + nu:(k + 1) * w] for k in range(self.N)],
                [z[k * w:k * w + nu] for k in range(self.N)])

    def _factor(self, A, B, Qt, Rt, QN):
        """Per stage (P_k+1, L_k, K_k, Hux_k), backwards; P symmetric from its triangle."""
        N, P = self.N, QN
        out: list = [None] * N
        for k in range(N - 1, -1, -1):
            PA, PB = ca.mtimes(P, A[k]), ca.mtimes(P, B[k])
            Huu = Rt[k] + ca.mtimes(B[k].T, PB)
            Hux = ca.mtimes(PB.T, A[k])
            L = _chol([[Huu[i, j] for j in range(self.nu)] for i in range(self.nu)])
            K = -_chol_solve(L, Hux)
            out[k] = (P, L, K, Hux)
            if k > 0:
                P = symmetric(Qt[k - 1] + ca.mtimes(A[k].T, PA) + ca.mtimes(Hux.T, K))
        return out

    def _solve(self, fact, A, B, c, q, r, x0):
        """x_1..x_N, u_0..u_N-1 of the equality-constrained LQ problem (one factorization)."""
        N, p = self.N, q[-1]
        ks: list = [None] * N
        for k in range(N - 1, -1, -1):
            P, L, _, Hux = fact[k]
            pc = ca.mtimes(P, c[k]) + p
            ks[k] = -_chol_solve(L, r[k] + ca.mtimes(B[k].T, pc))
            if k > 0:
                p = q[k - 1] + ca.mtimes(A[k].T, pc) + ca.mtimes(Hux.T, ks[k])
        xs, us, x = [], [], x0
        for k in range(N):
            u = ca.mtimes(fact[k][2], x) + ks[k]
            x = ca.mtimes(A[k], x) + ca.mtimes(B[k], u) + c[k]
            us.append(u)
            xs.append(x)
        return xs, us

    def _pack_z(self, xs, us) -> ca.SX:
        return ca.vertcat(*[v for k in range(self.N) for v in (us[k], xs[k])])

    def iteration(self) -> ca.Function:
        """One Mehrotra predictor-corrector step ``(z, ll, lu, d) -> (z, ll, lu, mu, res)``.

        ``ll``, ``lu`` are the multipliers of the finite lower and upper bounds (> 0),
        ``mu`` the complementarity and ``res`` the largest dynamics violation of the
        iterate returned (what the caller's convergence test reads). ``z`` must be strictly
        inside the bounds (:meth:`start` makes it so); it stays so. Every division of the
        step is one reciprocal per slack and multiplier (2 (nl + nh) in all) and one per
        Cholesky pivot; the step lengths come from a max-ratio test with no branch:
        alpha_max = 1 / max_i(-dv_i / v_i), the step min(1, TAU alpha_max) -- a full step
        whenever it keeps every slack above (1 - TAU) of its value, which ends the
        dynamics residual of a warm start in one step.
        """
        nz, (il, lv), (ih, hv) = self.nz, self.lower, self.upper
        z, d = ca.SX.sym("z", nz), ca.SX.sym("d", self.nd)
        ll, lu = ca.SX.sym("ll", il.size), ca.SX.sym("lu", ih.size)
        x0, A, B, c, q, r, P = self.unpack(d)
        empty = ca.SX(0, 1)
        s = z[il.tolist()] - lv if il.size else empty
        t = hv - z[ih.tolist()] if ih.size else empty
        inv_s, inv_t = _reciprocal(s), _reciprocal(t)     # the reciprocals, once
        inv_ll, inv_lu = _reciprocal(ll), _reciprocal(lu)
        m = max(il.size + ih.size, 1)
        mu = (ca.dot(s, ll) + ca.dot(t, lu)) / m
        sig_l, sig_u = ll * inv_s, lu * inv_t
        sigma_z = ca.SX(nz, 1)
        if il.size:
            sigma_z[il.tolist()] = sigma_z[il.tolist()] + sig_l
        if ih.size:
            sigma_z[ih.tolist()] = sigma_z[ih.tolist()] + sig_u
        sx, su = self._split(sigma_z)
        zx, zu = self._split(z)
        Qt = [self.Q + ca.diag(sx[k]) for k in range(self.N - 1)]
        QN = P + ca.diag(sx[-1])
        Rt = [self.R + ca.diag(su[k]) for k in range(self.N)]
        fact = self._factor(A, B, Qt, Rt, QN)

        def newton(el, eu):
            """Step (dz, ds, dt, dll, dlu) with complementarity targets el, eu."""
            lin = ca.SX(nz, 1)
            if il.size:
                lin[il.tolist()] = lin[il.tolist()] - el * inv_s
            if ih.size:
                lin[ih.tolist()] = lin[ih.tolist()] + eu * inv_t
            lx, lu_ = self._split(lin)
            qs = [q[k] - sx[k] * zx[k] + lx[k] for k in range(self.N)]
            rs = [r[k] - su[k] * zu[k] + lu_[k] for k in range(self.N)]
            xs, us = self._solve(fact, A, B, c, qs, rs, x0)
            dz = self._pack_z(xs, us) - z
            ds = dz[il.tolist()] if il.size else empty
            dt = -dz[ih.tolist()] if ih.size else empty
            # (el - ll s - ll ds) / s and (eu - lu t - lu dt) / t, by the reciprocals
            dll = el * inv_s - ll - sig_l * ds if il.size else empty
            dlu = eu * inv_t - lu - sig_u * dt if ih.size else empty
            return dz, ds, dt, dll, dlu

        def ratio(dv, inv_v):
            """max(0, max_i -dv_i / v_i): 1 / the longest step keeping v + a dv >= 0."""
            worst = ca.SX(0.0)
            for i in range(dv.numel()):
                worst = ca.fmax(worst, -dv[i] * inv_v[i])
            return worst

        inv_p, inv_d = ca.vertcat(inv_s, inv_t), ca.vertcat(inv_ll, inv_lu)
        zero_l, zero_u = ca.SX.zeros(il.size), ca.SX.zeros(ih.size)
        dz, ds, dt, dll, dlu = newton(zero_l, zero_u)
        ap = _reciprocal(ca.fmax(1.0, ratio(ca.vertcat(ds, dt), inv_p)))
        ad = _reciprocal(ca.fmax(1.0, ratio(ca.vertcat(dll, dlu), inv_d)))
        mu_aff = (ca.dot(s + ap * ds, ll + ad * dll) + ca.dot(t + ap * dt, lu + ad * dlu)) / m
        sigma = ca.fmin(1.0, (mu_aff / ca.fmax(mu, MU_MIN)) ** 3)
        target = ca.fmax(sigma * mu, MU_MIN)
        dz, ds, dt, dll, dlu = newton(target - ds * dll, target - dt * dlu)
        ap = TAU / ca.fmax(TAU, ratio(ca.vertcat(ds, dt), inv_p))
        ad = TAU / ca.fmax(TAU, ratio(ca.vertcat(dll, dlu), inv_d))
        z_next, ll_next, lu_next = z + ap * dz, ll + ad * dll, lu + ad * dlu
        s_n = z_next[il.tolist()] - lv if il.size else empty
        t_n = hv - z_next[ih.tolist()] if ih.size else empty
        mu_next = (ca.dot(s_n, ll_next) + ca.dot(t_n, lu_next)) / m
        res_next = self._residual(z_next, x0, A, B, c)
        return ca.Function("flatctl_ipm", [z, ll, lu, d],
                           [z_next, ll_next, lu_next, mu_next, res_next],
                           ["z", "ll", "lu", "d"],
                           ["z_next", "ll_next", "lu_next", "mu", "res"])

    def start(self, margin: float, mu0: float) -> ca.Function:
        """``(z, ll, lu) -> (z, ll, lu)``: a strictly interior start from a warm one.

        Every bounded entry is moved at least ``margin`` times its bound gap (or 1 for a
        one-sided bound) inside, and every multiplier is raised to at least ``mu0`` over
        its slack, so that the complementarity starts near ``mu0`` wherever the warm
        start sat on a bound.
        """
        nz, (il, lv), (ih, hv) = self.nz, self.lower, self.upper
        z = ca.SX.sym("z", nz)
        ll, lu = ca.SX.sym("ll", il.size), ca.SX.sym("lu", ih.size)
        lo, hi = np.full(nz, -np.inf), np.full(nz, np.inf)
        lo[il], hi[ih] = lv, hv
        gap = np.where(np.isfinite(lo) & np.isfinite(hi), hi - lo, 1.0)
        zs = []
        for i in range(nz):
            zi = z[i]
            if np.isfinite(lo[i]):
                zi = ca.fmax(zi, lo[i] + margin * gap[i])
            if np.isfinite(hi[i]):
                zi = ca.fmin(zi, hi[i] - margin * gap[i])
            zs.append(zi)
        zn = ca.vertcat(*zs)
        s = zn[il.tolist()] - lv if il.size else ca.SX(0, 1)
        t = hv - zn[ih.tolist()] if ih.size else ca.SX(0, 1)
        lln = ca.fmax(ll, mu0 / s) if il.size else ll
        lun = ca.fmax(lu, mu0 / t) if ih.size else lu
        return ca.Function("flatctl_ipm_start", [z, ll, lu], [zn, lln, lun],
                           ["z", "ll", "lu"], ["z_start", "ll_start", "lu_start"])

    def _residual(self, z, x0, A, B, c):
        """The largest |A_j x_j + B_j u_j + c_j - x_j+1| of ``z``."""
        xs, us = self._split(z)
        worst, x = ca.SX(0), x0
        for k in range(self.N):
            gap = ca.mtimes(A[k], x) + ca.mtimes(B[k], us[k]) + c[k] - xs[k]
            for i in range(self.nx):
                worst = ca.fmax(worst, ca.fabs(gap[i]))
            x = xs[k]
        return worst
