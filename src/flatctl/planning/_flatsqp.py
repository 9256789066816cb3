"""The numerical pieces of :class:`~flatctl.planning.FlatPlanner`'s sequential QP.

Clenshaw-Curtis quadrature, CasADi functions mapped over many nodes (built once), a cost
term with its derivatives, the QP step by DAQP inside a trust region, the convexified
Hessian, a feasibility-restoration step and the l1 violation. Nothing here knows the
planner's problem; see :mod:`flatctl.planning._flat` for the method.
"""

from __future__ import annotations

import casadi as ca
import daqp
import numpy as np
import sympy as sp

from ..errors import InputError, SolveError

__all__ = ["CostTerm", "check_sizes", "clenshaw_curtis", "convexify", "mapped", "qp_step",
           "quadratic_form", "restore_step", "violation", "with_jacobian", "worst_of_runs"]


def clenshaw_curtis(K: int) -> tuple[np.ndarray, np.ndarray]:
    """Nodes tau_k = -cos(pi k / K), k = 0..K, on [-1, 1] and their Clenshaw-Curtis
    weights (exact for polynomials of degree K)."""
    k = np.arange(K + 1)
    theta = np.pi * k / K
    w = np.ones(K + 1)
    for j in range(1, K // 2 + 1):
        b = 1.0 if 2 * j == K else 2.0
        w -= b * np.cos(2 * j * theta) / (4 * j * j - 1)
    w *= np.where((k == 0) | (k == K), 1.0, 2.0) / K
    return -np.cos(theta), w


_MAPPED: dict = {}


def mapped(fn: ca.Function, K: int) -> ca.Function:
    """``fn.map(K)``, built once per function and K."""
    key = (id(fn), K)
    out = _MAPPED.get(key)
    if out is None or out[0] is not fn:
        if len(_MAPPED) > 256:
            _MAPPED.clear()
        out = _MAPPED[key] = (fn, fn.map(K))
    return out[1]


def check_sizes(degree, nodes, max_iter, r: int, top: int) -> tuple[int, int]:
    """(degree, nodes) of a flat plan whose outputs have orders up to r: the degree
    (default 2 (r + 1) + 7) from 2 (r + 1) - 1 (the boundary conditions) to ``top``,
    nodes (default 3 (degree + 1)) >= degree + 1, max_iter >= 1."""
    out = int(degree) if degree is not None else 2 * (r + 1) + 7
    if isinstance(degree, bool) or not 2 * (r + 1) - 1 <= out <= top:
        raise InputError(f"degree must be an integer from {2 * (r + 1) - 1} (the boundary "
                         f"conditions of order {r}) to {top}; got {degree!r}.")
    count = int(nodes) if nodes is not None else 3 * (out + 1)
    if isinstance(nodes, bool) or count < out + 1:
        raise InputError(f"nodes must be an integer >= degree + 1 = {out + 1}; got "
                         f"{nodes!r}.")
    if isinstance(max_iter, bool) or not isinstance(max_iter, int) or max_iter < 1:
        raise InputError(f"max_iter must be an integer >= 1; got {max_iter!r}.")
    return out, count


def with_jacobian(name: str, fn: ca.Function, nin: int) -> ca.Function:
    """``fn`` with a second output: its Jacobian in its first ``nin`` inputs stacked."""
    args = [ca.SX.sym(f"a{i}", fn.size1_in(i)) for i in range(fn.n_in())]
    g = fn(*args)
    return ca.Function(name, args, [g, ca.jacobian(g, ca.vertcat(*args[:nin]))])


class CostTerm:
    """A running or terminal cost and its derivatives in (x, u) at many nodes."""

    def __init__(self, name, fn: ca.Function, nin: int):
        args = [ca.SX.sym(f"a{i}", fn.size1_in(i)) for i in range(fn.n_in())]
        z = ca.vertcat(*args[:nin])
        value = fn(*args)
        grad, hess = ca.gradient(value, z), ca.hessian(value, z)[0]
        self.fn = ca.Function(name, args, [value, grad, hess])

    def __call__(self, K: int, *args):
        v, g, h = mapped(self.fn, K)(*args)
        nz = g.shape[0]
        H = h.full().reshape(nz, K, nz).transpose(1, 0, 2)
        return v.full().ravel(), g.full().T, H


def violation(v, lo, hi) -> float:
    """The l1 excess of values v over [lo, hi] (inf when any is not finite)."""
    if not np.all(np.isfinite(v)):
        return np.inf
    return float(np.sum(np.maximum(lo - v, 0.0)) + np.sum(np.maximum(v - hi, 0.0)))

# ------------------------------------------------------------ solving


def restore_step(c, v, lo, hi, A, radius) -> np.ndarray:
    """A feasibility-restoration step where the QP's linearized constraints are
    infeasible: the least-norm Gauss-Newton step on the violated rows (r = the
    excess of each over its nearer side), half of it, inside the trust region."""
    r = np.where(v < lo, v - lo, np.where(v > hi, v - hi, 0.0))
    rows = np.flatnonzero(r)
    if rows.size == 0:
        return c
    Av = A[rows]
    step = -np.linalg.lstsq(Av, r[rows], rcond=None)[0]     # least norm, any rank
    step *= min(0.5, float(np.min(radius / np.maximum(np.abs(step), 1e-300))))
    return c + step

def convexify(H, Aeq) -> np.ndarray:
    """A positive definite Hessian for the QP with the same solution where the
    reduced Hessian is positive definite: H + rho A' A over the equalities and the
    last QP's active inequalities (constant on their plane: the curvature of an active
    bound makes the Lagrangian's Hessian indefinite off that plane), then
    eigenvalues below 1e-10 of the largest raised to it."""
    H = 0.5 * (H + H.T)
    scale = max(1.0, float(np.max(np.abs(np.diag(H)))))
    AtA = Aeq.T @ Aeq if Aeq.shape[0] else None
    unit = 0.0 if AtA is None else scale / max(float(np.max(np.diag(AtA))), 1e-300)
    for factor in ((1.0, 1e2, 1e4) if AtA is not None else (0.0,)):
        trial = H if AtA is None else H + factor * unit * AtA
        try:
            np.linalg.cholesky(trial)     # positive definite: the usual case
            return trial
        except np.linalg.LinAlgError:
            continue
    lam, vec = np.linalg.eigh(trial)
    floor = 1e-10 * max(float(lam[-1]), 1.0)
    return (vec * np.maximum(np.abs(lam), floor)) @ vec.T


def qp_step(name: str, H, g, A, lo, hi, eq, radius):
    """The QP step within the box |d| <= radius (DAQP's simple bounds) and the
    multipliers of the rows of A."""
    sense = np.concatenate([np.zeros(radius.size), np.where(eq, 5, 0)]).astype(np.int32)
    lo = np.concatenate([-radius, np.where(np.isfinite(lo), lo, -1e30)])
    hi = np.concatenate([radius, np.where(np.isfinite(hi), hi, 1e30)])
    x, _, flag, info = daqp.solve(H, g, A, hi, lo, sense, primal_tol=1e-12)
    if flag < 1:
        raise SolveError(f"The flat plan of {name!r}: a QP step failed "
                         f"(DAQP exit flag {flag}: the linearized constraints are "
                         "infeasible). Fix: check that x0, xf, u0, uf and the bounds "
                         "agree, or a higher degree.", status="qp failed",
                         stats={"daqp_flag": int(flag)})
    return np.asarray(x, dtype=float), np.asarray(info["lam"], dtype=float)[radius.size:]


def quadratic_form(L, syms) -> tuple[np.ndarray, float, np.ndarray] | None:
    """(b, c0, H) with L = z'Hz/2 + b'z + c0 in z = syms, when L is a polynomial of
    degree <= 2 with numeric coefficients (the quadratic shorthand's costs): evaluated in
    numpy then, with no CasADi call; None otherwise."""
    try:
        poly = sp.Poly(L, *syms)
    except sp.PolynomialError:
        return None
    if poly.total_degree() > 2 or not all(c.is_number for c in poly.coeffs()):
        return None
    k = len(syms)
    H, b, c0 = np.zeros((k, k)), np.zeros(k), 0.0
    for powers, coef in poly.terms():
        value, idx = float(coef), [i for i, e in enumerate(powers) for _ in range(e)]
        if not idx:
            c0 = value
        elif len(idx) == 1:
            b[idx[0]] += value
        elif idx[0] == idx[1]:
            H[idx[0], idx[0]] += 2 * value
        else:
            H[idx[0], idx[1]] += value
            H[idx[1], idx[0]] += value
    return b, c0, H


def worst_of_runs(tt: np.ndarray, excess: np.ndarray, tol: float) -> list[float]:
    """The time of the largest excess in each run of consecutive points above ``tol``."""
    over = np.concatenate([[False], excess > tol, [False]])
    edges = np.flatnonzero(np.diff(over.astype(np.int8)))
    return [float(tt[a + int(np.argmax(excess[a:b]))]) for a, b in zip(edges[::2],
                                                                           edges[1::2])]
