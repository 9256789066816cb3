"""flatctl's own QP solver of the MPC: a Riccati-based primal-dual interior point in SX.

:class:`StageQP` is the QP of one multiple-shooting MPC step,

    min  sum_j 1/2 x_j'Q x_j + q_j'x_j + 1/2 u_j'R u_j + r_j'u_j + 1/2 x_N'P x_N + q_N'x_N
         + w sum_i (sl_i + su_i)
    s.t. x_0 given, x_j+1 = A_j x_j + B_j u_j + c_j,
         lo <= z <= hi on the hard entries (the inputs),
         lo - sl <= z <= hi + su, sl, su >= 0 on the soft entries (the states),

solved by a primal-dual interior point (Mehrotra predictor-corrector) whose every Newton
step is one Riccati factorization (:mod:`~flatctl.trackers.mpc._riccati`, shared by the
predictor and the corrector) and two solves, O(N (nx + nu)^3) per iteration instead of the
O((N (nx + nu))^3) of a dense KKT system. A soft bound is an exact L1 penalty of weight w
(above every multiplier the hard bound would have, the answer is the hard problem's
wherever that is feasible, and a state outside its bound is steered back instead of making
the QP infeasible); its slack is condensed out of the Newton system per entry as HPIPM
does: the entry's barrier curvature becomes S1 S2 / (S1 + S2) (S1 of the bound, S2 of
sl >= 0).

The iteration is one SX function (:meth:`StageQP.iteration`), run at most a given number of
times (the caller stops once the iterate it returns is solved): straight-line code with no
branch, no allocation and a known cost, which flatctl's C emitter writes like any law.
Iterates stay strictly inside the bounds (fraction to the boundary 0.995, a full step when
it keeps every slack above 0.5 % of its value), so a command taken from any iterate is
within them. Each iterate comes with its three KKT measures: the largest complementarity
product, the largest violation of the linearized dynamics, and the largest stationarity
residual (the Lagrangian's gradient in the inputs and slacks, the costates from the
backward recursion lambda_N = P x_N + q_N - ll_N + lu_N, lambda_k = Q x_k + q_k +
A_k' lambda_k+1 - ll_k + lu_k, which zero the state rows). The structural zeros and
constants of A_j, B_j (the Jacobian's sparsity) are built in, and only the upper triangle
of each P is computed. :mod:`~flatctl.trackers.mpc._polish` lands a solved iterate on its
active bounds.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ._riccati import factor, reciprocal, solve

__all__ = ["MU_MIN", "TAU", "StageQP"]

#: Smallest complementarity target of the interior point: keeps every slack > 0.
MU_MIN = 1e-8
#: Fraction to the boundary of the interior point's steps.
TAU = 0.995

_EMPTY = ca.SX(0, 1)


def _ratio(dv, inv_v):
    """max(0, max_i -dv_i / v_i): 1 / the longest step keeping v + a dv >= 0."""
    worst = ca.SX(0.0)
    for i in range(dv.numel()):
        worst = ca.fmax(worst, -dv[i] * inv_v[i])
    return worst


def _largest(v, start=None):
    """max_i |v_i| (0 for an empty v), by a chain of fmax."""
    worst = ca.SX(0) if start is None else start
    for i in range(v.numel()):
        worst = ca.fmax(worst, ca.fabs(v[i]))
    return worst


def _pick(v, rows) -> ca.SX:
    return v[rows.tolist()] if len(rows) else _EMPTY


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
    soft_lower, soft_upper : ndarray of bool, optional
        Which of those bounds are soft (an L1 penalty of ``soft_weight`` per unit of
        violation); default none.

    The data vector d of one QP is [x_0, then per stage j: the varying entries of A_j and
    of B_j (column-major) and c_j, then q_1 .. q_N, r_0 .. r_N-1, P (column-major)]. The
    iterate is (z~, ll~, lu) with z~ = [z, sl, su] (the slacks of the soft lower and upper
    bounds, in bound order), ll~ = [ll, the multipliers of sl >= 0 and su >= 0], lu: every
    multiplier of a lower bound row (hard or soft) in ll, of an upper one in lu.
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
    soft_lower: np.ndarray | None = None
    soft_upper: np.ndarray | None = None
    soft_weight: float = 0.0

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

    @property
    def soft_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions among the lower and among the upper bound rows of the soft ones."""
        nl, nh = self.lower[0].size, self.upper[0].size
        pick = lambda mask, n: (np.zeros(0, int) if mask is None else
                                np.flatnonzero(np.asarray(mask, bool)[:n]))
        return pick(self.soft_lower, nl), pick(self.soft_upper, nh)

    @property
    def iterate_sizes(self) -> tuple[int, int, int]:
        """Lengths of z~, ll~ and lu (see the class)."""
        rl, ru = self.soft_rows
        ns = rl.size + ru.size
        return self.nz + ns, self.lower[0].size + ns, self.upper[0].size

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
    def split(self, z):
        """(x_1..x_N, u_0..u_N-1) of z."""
        nx, nu = self.nx, self.nu
        w = nx + nu
        return ([z[k * w + nu:(k + 1) * w] for k in range(self.N)],
                [z[k * w:k * w + nu] for k in range(self.N)])

    def pack_z(self, xs, us) -> ca.SX:
        return ca.vertcat(*[v for k in range(self.N) for v in (us[k], xs[k])])

    def scatter(self, rows_values) -> ca.SX:
        """A vector over z with each (indices, values) pair added at its indices."""
        out = ca.SX(self.nz, 1)
        for idx, values in rows_values:
            if len(idx):
                out[idx.tolist()] = out[idx.tolist()] + values
        return out

    def parts(self, zf, llf):
        """(z, sl, su, ll, lsl, lsu) of an iterate's z~ and ll~."""
        nz, nl = self.nz, self.lower[0].size
        ns = self.soft_rows[0].size
        a, b = nz + ns, nl + ns
        return (zf[:nz], zf[nz:a], zf[a:], llf[:nl], llf[nl:b], llf[b:])

    def slacks(self, z, sl, su):
        """(s, t): z - lo + sl and hi - z + su on the lower and upper bound rows."""
        (il, lv), (ih, hv) = self.lower, self.upper
        rl, ru = self.soft_rows
        s = z[il.tolist()] - lv if il.size else _EMPTY
        t = hv - z[ih.tolist()] if ih.size else _EMPTY
        if rl.size:
            s[rl.tolist()] = s[rl.tolist()] + sl
        if ru.size:
            t[ru.tolist()] = t[ru.tolist()] + su
        return s, t

    def gaps(self, z, x0, A, B, c) -> list:
        """A_j x_j + B_j u_j + c_j - x_j+1 of ``z``, j = 0..N-1."""
        xs, us = self.split(z)
        return [ca.mtimes(A[k], x0 if k == 0 else xs[k - 1]) + ca.mtimes(B[k], us[k]) + c[k]
                - xs[k] for k in range(self.N)]

    def gradient(self, z, q, r, P):
        """The cost's gradient at ``z``: (Q x_j + q_j for j = 1..N-1 and P x_N + q_N,
        R u_j + r_j for j = 0..N-1)."""
        xs, us = self.split(z)
        gx = [ca.mtimes(self.Q, xs[k]) + q[k] for k in range(self.N - 1)]
        gx.append(ca.mtimes(P, xs[-1]) + q[-1])
        return gx, [ca.mtimes(self.R, us[k]) + r[k] for k in range(self.N)]

    def residual(self, z, x0, A, B, c):
        """The largest |A_j x_j + B_j u_j + c_j - x_j+1| of ``z``."""
        worst = ca.SX(0)
        for gap in self.gaps(z, x0, A, B, c):
            worst = _largest(gap, worst)
        return worst

    def stationarity(self, z, ll, lu, lsl, lsu, A, B, q, r, P):
        """The largest entry of the Lagrangian's gradient in the inputs (the costates from
        the backward recursion of the module, which zero the state rows) and in the soft
        slacks (w - ll_i - lsl_i, w - lu_i - lsu_i)."""
        (il, _), (ih, _) = self.lower, self.upper
        rl, ru = self.soft_rows
        g = self.scatter([(il, -ll), (ih, lu)])
        gx, gu = self.split(g)
        xs, us = self.split(z)
        N = self.N
        lam = ca.mtimes(P, xs[-1]) + q[-1] + gx[-1]
        worst = ca.SX(0)
        for k in range(N - 1, -1, -1):
            worst = _largest(ca.mtimes(self.R, us[k]) + r[k] + ca.mtimes(B[k].T, lam)
                             + gu[k], worst)
            if k > 0:
                lam = ca.mtimes(self.Q, xs[k - 1]) + q[k - 1] + ca.mtimes(A[k].T, lam) \
                    + gx[k - 1]
        w = self.soft_weight
        worst = _largest(w - _pick(ll, rl) - lsl, worst)
        return _largest(w - _pick(lu, ru) - lsu, worst)

    def complementarity(self, s, t, sl, su, ll, lu, lsl, lsu):
        """The largest complementarity product of the iterate."""
        prod = ca.vertcat(s * ll, t * lu, sl * lsl, su * lsu)
        worst = ca.SX(0)
        for i in range(prod.numel()):
            worst = ca.fmax(worst, prod[i])
        return worst

    def iteration(self) -> ca.Function:
        """One Mehrotra predictor-corrector step ``(z, ll, lu, d) -> (z, ll, lu, mu, res,
        stat)`` on the iterate (z~, ll~, lu) of the class.

        ``mu`` is the largest complementarity product, ``res`` the largest dynamics
        violation (the current one times 1 - the primal step: the Newton step meets the
        linearized dynamics exactly) and ``stat`` the largest stationarity residual of the
        iterate returned
        (what the caller's convergence test reads). The iterate must be strictly inside
        the bounds (:meth:`start` makes it so); it stays so. Every division of the step is
        one reciprocal per slack and multiplier, one per soft entry (its condensed
        curvature) and one per Cholesky pivot; the step lengths come from a max-ratio test
        with no branch: alpha_max = 1 / max_i(-dv_i / v_i), the step min(1, TAU
        alpha_max) -- a full step whenever it keeps every slack above (1 - TAU) of its
        value, which ends the dynamics residual of a warm start in one step.
        """
        nzf, nlf, nh = self.iterate_sizes
        (il, _), (ih, _) = self.lower, self.upper
        rl, ru = self.soft_rows
        zf, llf = ca.SX.sym("z", nzf), ca.SX.sym("ll", nlf)
        lu, d = ca.SX.sym("lu", nh), ca.SX.sym("d", self.nd)
        z, sl, su, ll, lsl, lsu = self.parts(zf, llf)
        x0, A, B, c, q, r, P = self.unpack(d)
        w = self.soft_weight
        s, t = self.slacks(z, sl, su)
        inv_s, inv_t = reciprocal(s), reciprocal(t)      # the reciprocals, once
        inv_sl, inv_su = reciprocal(sl), reciprocal(su)
        inv_ll, inv_lu = reciprocal(ll), reciprocal(lu)
        inv_lsl, inv_lsu = reciprocal(lsl), reciprocal(lsu)
        m = max(il.size + ih.size + rl.size + ru.size, 1)
        mu = (ca.dot(s, ll) + ca.dot(t, lu) + ca.dot(sl, lsl) + ca.dot(su, lsu)) / m
        sig_l, sig_u = ll * inv_s, lu * inv_t            # S1 of every bound row
        sig_sl, sig_su = lsl * inv_sl, lsu * inv_su      # S2 of the soft slacks
        # the condensed slacks: 1 / (S1 + S2) and the curvature S1 S2 / (S1 + S2)
        den_l = reciprocal(_pick(sig_l, rl) + sig_sl) if rl.size else _EMPTY
        den_u = reciprocal(_pick(sig_u, ru) + sig_su) if ru.size else _EMPTY
        eff_l, eff_u = ca.SX(sig_l), ca.SX(sig_u)
        if rl.size:
            eff_l[rl.tolist()] = _pick(sig_l, rl) * sig_sl * den_l
        if ru.size:
            eff_u[ru.tolist()] = _pick(sig_u, ru) * sig_su * den_u
        sigma_z = self.scatter([(il, eff_l), (ih, eff_u)])
        sx, su_w = self.split(sigma_z)
        # the Newton step in delta form: its right-hand side from the iterate's gradient
        # and dynamics gaps, so that a short step is as accurate as it is short (the
        # multipliers' update multiplies it by S = multiplier / slack, up to 1e12)
        gx, gu_c = self.gradient(z, q, r, P)
        gaps = self.gaps(z, x0, A, B, c)
        dx0 = ca.SX.zeros(self.nx)
        Qt = [self.Q + ca.diag(sx[k]) for k in range(self.N - 1)]
        QN = P + ca.diag(sx[-1])
        Rt = [self.R + ca.diag(su_w[k]) for k in range(self.N)]
        fact = factor(A, B, Qt, Rt, QN, self.nu)

        def newton(el, eu, esl, esu):
            """Step (dz, dsl, dsu, ds, dt, dll, dlu, dlsl, dlsu) with complementarity
            targets el, eu (bound rows) and esl, esu (soft slacks)."""
            lin_l, lin_u = -el * inv_s, eu * inv_t
            gl = _pick(el * inv_s, rl) + esl * inv_sl - w if rl.size else _EMPTY
            gu = _pick(eu * inv_t, ru) + esu * inv_su - w if ru.size else _EMPTY
            if rl.size:   # (S1 (esl / sl - w) - S2 el / s) / (S1 + S2)
                lin_l[rl.tolist()] = (_pick(sig_l, rl) * (esl * inv_sl - w)
                                      - sig_sl * _pick(el * inv_s, rl)) * den_l
            if ru.size:   # (S2 eu / t - S1 (esu / su - w)) / (S1 + S2)
                lin_u[ru.tolist()] = (sig_su * _pick(eu * inv_t, ru)
                                      - _pick(sig_u, ru) * (esu * inv_su - w)) * den_u
            lx, lu_ = self.split(self.scatter([(il, lin_l), (ih, lin_u)]))
            dxs, dus = solve(fact, A, B, gaps, [gx[k] + lx[k] for k in range(self.N)],
                             [gu_c[k] + lu_[k] for k in range(self.N)], dx0)
            dz = self.pack_z(dxs, dus)
            ds = _pick(dz, il)
            dt = -_pick(dz, ih)
            dsl = (gl - _pick(sig_l, rl) * _pick(ds, rl)) * den_l if rl.size else _EMPTY
            dsu = (gu - _pick(sig_u, ru) * _pick(dt, ru)) * den_u if ru.size else _EMPTY
            if rl.size:
                ds[rl.tolist()] = ds[rl.tolist()] + dsl
            if ru.size:
                dt[ru.tolist()] = dt[ru.tolist()] + dsu
            # (e - v dv - v ds) / slack, by the reciprocals
            dll = el * inv_s - ll - sig_l * ds if il.size else _EMPTY
            dlu = eu * inv_t - lu - sig_u * dt if ih.size else _EMPTY
            dlsl = esl * inv_sl - lsl - sig_sl * dsl if rl.size else _EMPTY
            dlsu = esu * inv_su - lsu - sig_su * dsu if ru.size else _EMPTY
            return dz, dsl, dsu, ds, dt, dll, dlu, dlsl, dlsu

        inv_p = ca.vertcat(inv_s, inv_t, inv_sl, inv_su)
        inv_d = ca.vertcat(inv_ll, inv_lu, inv_lsl, inv_lsu)
        zeros = [ca.SX.zeros(n) for n in (il.size, ih.size, rl.size, ru.size)]
        dz, dsl, dsu, ds, dt, dll, dlu, dlsl, dlsu = newton(*zeros)
        dp, dd = ca.vertcat(ds, dt, dsl, dsu), ca.vertcat(dll, dlu, dlsl, dlsu)
        pv, dv = ca.vertcat(s, t, sl, su), ca.vertcat(ll, lu, lsl, lsu)
        ap = reciprocal(ca.fmax(1.0, _ratio(dp, inv_p)))
        ad = reciprocal(ca.fmax(1.0, _ratio(dd, inv_d)))
        mu_aff = ca.dot(pv + ap * dp, dv + ad * dd) / m
        sigma = ca.fmin(1.0, (mu_aff / ca.fmax(mu, MU_MIN)) ** 3)
        target = ca.fmax(sigma * mu, MU_MIN)
        dz, dsl, dsu, ds, dt, dll, dlu, dlsl, dlsu = newton(
            target - ds * dll, target - dt * dlu, target - dsl * dlsl, target - dsu * dlsu)
        dp, dd = ca.vertcat(ds, dt, dsl, dsu), ca.vertcat(dll, dlu, dlsl, dlsu)
        ap = TAU / ca.fmax(TAU, _ratio(dp, inv_p))
        ad = TAU / ca.fmax(TAU, _ratio(dd, inv_d))
        z_n, sl_n, su_n = z + ap * dz, sl + ap * dsl, su + ap * dsu
        ll_n, lu_n, lsl_n, lsu_n = ll + ad * dll, lu + ad * dlu, lsl + ad * dlsl, lsu + ad * dlsu
        s_n, t_n = self.slacks(z_n, sl_n, su_n)
        mu_next = self.complementarity(s_n, t_n, sl_n, su_n, ll_n, lu_n, lsl_n, lsu_n)
        # the Newton step meets the linearized dynamics exactly: a step of ap leaves
        # (1 - ap) of every gap (to rounding)
        res_next = (1 - ap) * _largest(ca.vertcat(*gaps))
        stat_next = self.stationarity(z_n, ll_n, lu_n, lsl_n, lsu_n, A, B, q, r, P)
        return ca.Function("flatctl_ipm", [zf, llf, lu, d],
                           [ca.vertcat(z_n, sl_n, su_n), ca.vertcat(ll_n, lsl_n, lsu_n),
                            lu_n, mu_next, res_next, stat_next],
                           ["z", "ll", "lu", "d"],
                           ["z_next", "ll_next", "lu_next", "mu", "res", "stat"])

    def start(self, margin: float, mu0: float) -> ca.Function:
        """``(z, ll, lu) -> (z, ll, lu)``: a strictly interior start from a warm one.

        Every bounded entry is moved at least ``margin`` times its bound gap (or 1 for a
        one-sided bound) inside, and every multiplier is raised to at least ``mu0`` over
        its slack, so that the complementarity starts near ``mu0`` wherever the warm
        start sat on a bound. A soft slack starts at its warm value or ``mu0`` over its
        multiplier, whichever is larger, and that multiplier at least at w minus the
        bound's (where the slack's stationarity row w - ll_i - lsl_i vanishes).
        """
        nzf, nlf, nh = self.iterate_sizes
        nz, (il, lv), (ih, hv) = self.nz, self.lower, self.upper
        rl, ru = self.soft_rows
        zf, llf, lu = ca.SX.sym("z", nzf), ca.SX.sym("ll", nlf), ca.SX.sym("lu", nh)
        z, sl, su, ll, lsl, lsu = self.parts(zf, llf)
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
        sl0, su0 = ca.fmax(sl, 0), ca.fmax(su, 0)
        s, t = self.slacks(zn, sl0, su0)
        lln = ca.fmax(ll, mu0 / s) if il.size else ll
        lun = ca.fmax(lu, mu0 / t) if ih.size else lu
        w = self.soft_weight
        lsln = ca.fmax(ca.fmax(lsl, w - _pick(lln, rl)), mu0) if rl.size else lsl
        lsun = ca.fmax(ca.fmax(lsu, w - _pick(lun, ru)), mu0) if ru.size else lsu
        sln = ca.fmax(sl0, mu0 / lsln) if rl.size else sl
        sun = ca.fmax(su0, mu0 / lsun) if ru.size else su
        return ca.Function("flatctl_ipm_start", [zf, llf, lu],
                           [ca.vertcat(zn, sln, sun), ca.vertcat(lln, lsln, lsun), lun],
                           ["z", "ll", "lu"], ["z_start", "ll_start", "lu_start"])

