"""The active-set polish of an interior-point iterate of :class:`~flatctl.trackers.mpc.StageQP`.

An interior point stops with every command strictly inside its bounds: an active bound is
missed by about mu / multiplier, a weakly active one by up to sqrt(mu). The polish lands an
iterate on its active bounds (OSQP's polish, in the Riccati structure) and checks that
the point it lands on is the QP's solution; the step tries it after every interior-point
iteration (:class:`flatctl._c.IterativeStep`), and warm-started it verifies after the
first at most steps. One round:

1. the active set: the bound rows whose multiplier exceeds their slack (of an entry bounded
   on both sides, only the side with the larger multiplier / slack; a soft bound whose
   slack exceeds its own multiplier -- a violated state bound -- is not polished: the
   iterate is kept); in a later round the previous round's set corrected as a
   primal-dual active-set step does (a row whose multiplier came out negative is freed,
   a free row whose bound was crossed is fixed), so that a row whose multiplier and slack
   are both ~sqrt(mu) -- nearly degenerate -- is told apart by the polish, not by the
   iterate;
2. the equality-constrained QP with the active entries fixed at their bounds, by a
   diagonal penalty rho dz_i^2 / 2 on them in one Riccati factorization, solved in delta
   form from the iterate with its active entries on their bounds (so a multiplier
   y_i + rho dz_i is as accurate as dz_i, and a large rho costs no digits), the
   multipliers y_i of the fixed entries refined by the method of multipliers over
   :data:`POLISH_SOLVES` solves of that factorization, from the interior point's
   multipliers (each refinement divides their error by about rho over the curvature);
3. the active entries exactly on their bounds, their multipliers the refined y;
4. the check, the QP's KKT conditions: no entry fixed on both sides, every inactive bound
   holds and every active multiplier is >= 0 (a soft bound's at most its weight), within
   :data:`POLISH_TOL`; the stationarity residual and the dynamics residual within the
   solver's tolerances; all finite. Only then the polished point replaces the iterate
   (entries within POLISH_TOL of a bound clamped onto it, multipliers clamped at 0); else
   the iterate is returned unchanged, with the corrected active set for the next round
   (at most :data:`POLISH_ROUNDS` after the last iteration, one after the others).

A verified polished point is a KKT point of the QP (primal and dual feasible,
complementary by construction, stationary): the QP's solution, to the tolerances. Cost
of a round: one factorization and POLISH_SOLVES solves, about one interior-point iteration.

Why a polish and not a lower barrier floor: pushing mu from 1e-7 to 1e-12 costs two to
three more iterations at every step and still leaves a weakly active bound ~sqrt(mu) off;
the polish costs about one iteration, lands exactly, and -- tried after every iteration --
ends most QPs two iterations earlier than the barrier's own test would.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ._qp import StageQP
from ._riccati import factor, solve

__all__ = ["POLISH_RHO", "POLISH_ROUNDS", "POLISH_SOLVES", "POLISH_TOL", "polish_function"]

#: Rounds of the polish: the first from the iterate's active set, the next ones from the
#: set corrected by the round before (run only when that one did not verify).
POLISH_ROUNDS = 3

#: The penalty on a fixed entry, relative to the largest stage weight (at least 1): far
#: above the curvature of these QPs (~1e6 at most here), so each refinement gains 3 or
#: more digits; in delta form its size costs none.
POLISH_RHO = 1e9
#: Solves of the penalized factorization: one, then refinements of the multipliers.
POLISH_SOLVES = 2
#: How far an inactive bound may be crossed, or an active multiplier fall below 0 (or a
#: soft one above its weight), in a polished point that is accepted: degenerate entries
#: (multiplier and slack both ~0) land within it on either side.
POLISH_TOL = 1e-9


def _most(values, start=None):
    """max_i values_i (start, default 0, for none)."""
    worst = ca.SX(0) if start is None else start
    for i in range(values.numel()):
        worst = ca.fmax(worst, values[i])
    return worst


def _pick(v, rows):
    return v[rows.tolist()] if len(rows) else ca.SX(0, 1)


def _classified(qp: StageQP, s, t, ll, lu):
    """(al, au): 1 on the bound rows whose multiplier exceeds their slack; of an entry
    bounded on both sides, only the side with the larger multiplier / slack."""
    (il, _), (ih, _) = qp.lower, qp.upper
    al, au = ll > s, lu > t
    upper_of = {int(i): j for j, i in enumerate(ih)}
    pairs = [(i, upper_of[int(e)]) for i, e in enumerate(il) if int(e) in upper_of]
    if pairs:
        pl, pu = [i for i, _ in pairs], [j for _, j in pairs]
        lower_wins = ll[pl] * t[pu] >= lu[pu] * s[pl]     # ll / s >= lu / t
        al[pl] = ca.logic_and(al[pl], lower_wins)
        au[pu] = ca.logic_and(au[pu], 1 - lower_wins)
    return al, au


def polish_function(qp: StageQP, res_tol: float, stat_tol: float) -> ca.Function:
    """``(z, ll, lu, d, act, first) -> (z, ll, lu, ok, act_next)``: one round of the
    polish (see the module): the polished iterate and 1 when it verified, else the
    iterate unchanged and 0. ``act`` (0 or 1 per lower, then per upper bound row) is the
    active set to polish with when ``first`` is 0 (with 1, the iterate's own: multiplier >
    slack); ``act_next`` the set corrected for the next round."""
    nzf, nlf, nh = qp.iterate_sizes
    (il, lv), (ih, hv) = qp.lower, qp.upper
    rl, ru = qp.soft_rows
    zf, llf = ca.SX.sym("z", nzf), ca.SX.sym("ll", nlf)
    lu, d = ca.SX.sym("lu", nh), ca.SX.sym("d", qp.nd)
    act, first = ca.SX.sym("act", il.size + ih.size), ca.SX.sym("first")
    z, sl, su, ll, lsl, lsu = qp.parts(zf, llf)
    x0, A, B, c, q, r, P = qp.unpack(d)
    w = qp.soft_weight
    rho = POLISH_RHO * max(1.0, float(np.abs(qp.Q).max(initial=0)),
                           float(np.abs(qp.R).max(initial=0)))
    s, t = qp.slacks(z, sl, su)
    al, au = _classified(qp, s, t, ll, lu)
    al = ca.if_else(first, al, act[:il.size]) if il.size else al
    au = ca.if_else(first, au, act[il.size:]) if ih.size else au
    violated = _most(ca.vertcat(lsl < sl, lsu < su))
    pen = qp.scatter([(il, rho * al), (ih, rho * au)])
    px, pu = qp.split(pen)
    fact = factor(A, B, [qp.Q + ca.diag(px[k]) for k in range(qp.N - 1)],
                  [qp.R + ca.diag(pu[k]) for k in range(qp.N)], P + ca.diag(px[-1]), qp.nu)
    # in delta form from the iterate with its active entries on their bounds: the
    # penalty is rho dz_i^2 / 2 there, and a multiplier y_i + rho dz_i is as accurate as
    # dz_i (a large rho costs no digits)
    zb = ca.SX(z)
    if il.size:
        zb[il.tolist()] = ca.if_else(al, ca.DM(lv), _pick(z, il))
    if ih.size:
        zb[ih.tolist()] = ca.if_else(au, ca.DM(hv), _pick(zb, ih))
    gx, gu = qp.gradient(zb, q, r, P)
    gaps, dx0 = qp.gaps(zb, x0, A, B, c), ca.SX.zeros(qp.nx)
    yl, yu = -ll, lu                                 # the Lagrangian's terms y (z_i - b_i)
    for _ in range(POLISH_SOLVES):
        lx, lr = qp.split(qp.scatter([(il, al * yl), (ih, au * yu)]))
        dxs, dus = solve(fact, A, B, gaps, [gx[k] + lx[k] for k in range(qp.N)],
                         [gu[k] + lr[k] for k in range(qp.N)], dx0)
        dz = qp.pack_z(dxs, dus)
        yl = yl + rho * _pick(dz, il) if il.size else yl
        yu = yu + rho * _pick(dz, ih) if ih.size else yu
    llp, lup = al * -yl, au * yu                     # multipliers of the fixed entries
    zs = zb + dz * (1 - qp.scatter([(il, al), (ih, au)]))   # the active entries stay on b
    lslp, lsup = w - _pick(llp, rl), w - _pick(lup, ru)   # slacks 0: sl_i >= 0 carries the rest
    sp, tp = _pick(zs, il) - lv, hv - _pick(zs, ih)
    crossed_l, crossed_u = (1 - al) * -sp, (1 - au) * -tp
    crossing = _most(ca.vertcat(crossed_l, crossed_u))
    negative = _most(ca.vertcat(-llp, -lup, -lslp, -lsup))
    # the next round's set: free a row whose multiplier is negative, fix a crossed one
    act_next = ca.vertcat(ca.logic_or(ca.logic_and(al, llp >= -POLISH_TOL),
                                      crossed_l > POLISH_TOL),
                          ca.logic_or(ca.logic_and(au, lup >= -POLISH_TOL),
                                      crossed_u > POLISH_TOL))
    zero_l, zero_u = ca.SX.zeros(rl.size), ca.SX.zeros(ru.size)
    stat = qp.stationarity(zs, llp, lup, lslp, lsup, A, B, q, r, P)
    res = qp.residual(zs, x0, A, B, c)
    size = ca.sum1(ca.fabs(zs)) + ca.sum1(ca.fabs(ca.vertcat(llp, lup, lslp, lsup)))
    both = _most(qp.scatter([(il, al), (ih, au)]))   # 2: an entry fixed on both sides
    ok = ca.logic_and(ca.logic_and(crossing <= POLISH_TOL, negative <= POLISH_TOL),
                      ca.logic_and(ca.logic_and(stat <= stat_tol, res <= res_tol),
                                   ca.logic_and(size < 1e300, violated == 0)))
    ok = ca.logic_and(ok, both <= 1)
    if il.size:      # within POLISH_TOL of a bound: onto it
        zs[il.tolist()] = ca.fmax(_pick(zs, il), lv)
    if ih.size:
        zs[ih.tolist()] = ca.fmin(_pick(zs, ih), hv)
    polished = [ca.vertcat(zs, zero_l, zero_u),
                ca.vertcat(ca.fmax(llp, 0), ca.fmax(lslp, 0), ca.fmax(lsup, 0)),
                ca.fmax(lup, 0)]
    out = [ca.if_else(ok, p, v) for p, v in zip(polished, (zf, llf, lu))]
    return ca.Function("flatctl_polish", [zf, llf, lu, d, act, first], [*out, ok, act_next],
                       ["z", "ll", "lu", "d", "act", "first"],
                       ["z_polished", "ll_polished", "lu_polished", "ok", "act_next"])
