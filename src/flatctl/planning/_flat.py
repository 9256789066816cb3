"""A planner in the flat outputs' basis (section 3.1: a flat system's motion is a curve of
its flat outputs).

For a differentially flat model every trajectory is a curve z(t) of the flat outputs,
and the states and inputs follow from z and its derivatives without integrating
anything (:mod:`flatctl.planning._flatcurve`). :class:`FlatPlanner` plans there: each
flat output is a Chebyshev polynomial on [0, tf], and the problem of :class:`Planner`
(the same costs, bounds, named constraints and boundary conditions, as the same
:class:`OCPProblem`) becomes a small NLP in the coefficients,

    minimize    sum_q w_q L(x(t_q), u(t_q), t_q) + phi(x(tf), tf)    (Clenshaw-Curtis)
    subject to  x(0) = x0, x(tf) = xf, u(0) = u0, u(tf) = uf (those given),
                bounds and path constraints at the nodes, terminal constraints,

solved by a sequential QP of flatctl's own (:mod:`flatctl.planning._flatsqp`): exact
first and second derivatives through the flat parametrization (CasADi), the constraints'
curvature in the Hessian, made positive definite on the active constraints' plane; QP
steps by DAQP (a dense active-set solver) in a trust region, an l1 merit line search
with a second-order correction. The dynamics hold by construction: re-integrating the
planned inputs reproduces the planned states to the integrator's accuracy.

Inequalities hold at the nodes and their midpoints; between them a polynomial can bulge
past a bound, so after convergence each is checked on a grid of at least 4 000 points;
where one is exceeded, that point joins the nodes, every inequality backs off by the
excess and the problem is re-solved from the last solution (``stats["refinements"]``,
``stats["margin"]``). Refused, with :class:`Planner` as the fix: a free final time, an
equality path constraint (it would pin the curve at every node), a plan through or near
the parametrization's singular set (e.g. a car that stops).

Choices where the problem is silent: ``u0``/``uf`` are the inputs *at* t = 0 and tf
(the curve's inputs are continuous; python-control's point_to_point also fixes the
inputs' rates there, this planner leaves them free), and the degree is
2 (r + 1) + 7 for the highest flat-output order r (13 for a car), on 3 (degree + 1)
nodes.
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..errors import ModelError, SolveError
from ..flat import FlatnessResult, flatness
from ..symbolic import FINAL_TIME, TIME, System
from ._flatsqp import (
    CostTerm,
    check_sizes,
    clenshaw_curtis,
    convexify,
    mapped,
    qp_step,
    quadratic_form,
    restore_step,
    violation,
    with_jacobian,
    worst_of_runs,
)
from ._flatcurve import (
    MAX_DEGREE,
    FlatCurve,
    basis_matrices,
    FineGrid,
    first_curve,
    flag_chain,
    flat_maps,
)
from ._problem import OCPProblem, check_boundary
from ._terms import (
    _path_function,
    _soft_weight,
    _terminal_function,
    _time_group,
    obstacle_constraints,
    soft_states,
)
from ._trajectory import Trajectory

__all__ = ["FlatPlanner", "clenshaw_curtis"]

#: Largest excess of a bound or inequality accepted on the fine grid after a solve.
FEASIBILITY_TOL = 1e-9
#: A plan whose singular-set factors (e.g. xd^2 + yd^2 of a car: its speed squared)
#: come this close to 0 on the fine grid is refused: the states and inputs are not
#: defined there, and near it they are ill-conditioned.
SINGULAR_TOL = 1e-6
#: The fine grid for the inequality check: this many points per node interval.
FINE = 20
_MAX_REFINEMENTS = 8


class FlatPlanner:
    """Optimal control of a flat model in its flat outputs' basis (see the module).

    Parameters
    ----------
    flat : FlatnessResult or System
        A flatness result with a parametrization, or a model with ``outputs``.
    tf : float
        The final time (fixed; a free final time needs :class:`Planner`).
    outputs : sequence of str, optional
        The flat outputs when ``flat`` is a System (e.g. ``("x", "y")``).
    degree : int, optional
        The polynomial degree of each flat output (default 2 (r + 1) + 7).
    nodes : int, optional
        Quadrature and constraint nodes (default 3 (degree + 1)).
    N : int
        Intervals of the returned trajectory's samples (the curve is exact anywhere).
    bounds, R, Q, x_ref, u_ref, P_f, cost, terminal_cost, constraints,
    terminal_constraints, xf_bounds, xf_weight, obstacles, obstacle_margin, params
        As for :class:`Planner` (the same :class:`OCPProblem`), in the names of the
        model as written.
    max_iter : int
        SQP iterations per solve.

    Examples
    --------
    >>> import numpy as np
    >>> from flatctl.symbolic import extended_unicycle
    >>> planner = FlatPlanner(extended_unicycle(), outputs=("x", "y"), tf=4.0,
    ...                       bounds={"a": (-1, 1)})
    >>> traj = planner.solve([0, 0, 1, 0], [2, 1, 1, 0])
    >>> traj.stats["status"], bool(np.abs(traj.states[:, -1] - [2, 1, 1, 0]).max() < 1e-9)
    ('converged', True)
    """

    def __init__(self, flat, *, tf: float, outputs: Sequence[str] | None = None,
                 degree: int | None = None, nodes: int | None = None, N: int = 100,
                 bounds: Mapping | None = None, R=None, Q=None, x_ref=None, u_ref=None,
                 P_f=None, cost=None, terminal_cost=None, constraints: Mapping | None = None,
                 terminal_constraints: Mapping | None = None,
                 xf_bounds: Mapping | None = None, xf_weight: Mapping | None = None,
                 obstacles: Sequence = (), obstacle_margin: float = 0.0,
                 params: Mapping | None = None, max_iter: int = 100):
        start = time.perf_counter()
        if isinstance(flat, System):
            if outputs is None:
                raise ModelError(f"FlatPlanner of the model {flat.name!r} needs its flat "
                                 "outputs. Fix: outputs=('x', 'y') (or pass a "
                                 "FlatnessResult).")
            flat = flatness(flat, list(outputs))
        elif not isinstance(flat, FlatnessResult):
            raise ModelError(f"FlatPlanner needs a FlatnessResult or a System; got "
                             f"{type(flat).__name__}. Fix: flatctl.flatness(sys, ['x', 'y']).")
        if tf is None:
            raise ModelError("FlatPlanner plans on a fixed final time; tf=None (free) needs "
                             "Planner. Fix: tf=... seconds, or Planner(sys, ...).")
        self.maps = maps = flat_maps(flat)
        self.problem = pb = OCPProblem.create(
            maps.system, bounds=bounds, N=N, tf=tf, R=R, obstacles=obstacles,
            method="flat", params=params, obstacle_margin=obstacle_margin, cost=cost,
            terminal_cost=terminal_cost, Q=Q, x_ref=x_ref, u_ref=u_ref, P_f=P_f,
            constraints=constraints, terminal_constraints=terminal_constraints,
            xf_bounds=xf_bounds, xf_weight=xf_weight)
        for c in pb.constraints:
            if c.where == "path" and c.kind == "eq":
                raise ModelError(f"The path constraint {c.name!r} ({c.text}) is an equality: "
                                 "in a flat basis it would pin the curve at every node. "
                                 "Fix: Planner(...) for it, or two inequalities with a "
                                 "tolerance.")
        self.degree, self.nodes = check_sizes(degree, nodes, max_iter, max(maps.orders),
                                              MAX_DEGREE)
        self._max_iter = max_iter
        self._margin = 0.0
        self._entry_key: tuple | None = None
        self._entry_cache: tuple = ()
        self._warm: tuple | None = None
        self._x_ref = x_ref
        self._p = np.array([pb.params[n] for n in maps.system.parameter_names], dtype=float)
        self._tf = float(tf)
        tau, w = clenshaw_curtis(self.nodes)
        self._t = (tau + 1.0) * self._tf / 2.0
        self._w = w * self._tf / 2.0
        self._grid = FineGrid(maps, self.degree, self._tf, max(FINE * self.nodes, 4000) + 1,
                              self._p)
        self._build()
        self.build_seconds = time.perf_counter() - start

    def _build(self) -> None:
        pb, maps = self.problem, self.maps
        W = maps.system
        n, m = W.nstates, W.ninputs
        self._nxu = n + m
        tgroup, fgroup = _time_group(W, TIME), _time_group(W, FINAL_TIME)
        self._quadratic = quadratic_form(pb.cost, (*W.states, *W.inputs)) if \
            pb.cost is not None else (np.zeros(n + m), 0.0, np.block(
                [[np.zeros((n, n)), np.zeros((n, m))], [np.zeros((m, n)), 2 * pb.R]]))
        self._running = None if self._quadratic is not None else CostTerm(
            "flat_running", _path_function(W, [pb.cost]), 2)
        self._terminal = None if pb.terminal_cost is None else CostTerm(
            "flat_terminal", _terminal_function(W, [pb.terminal_cost]), 1)
        self._tg, self._fg = bool(tgroup), bool(fgroup)
        path = [c for c in (*obstacle_constraints(W, pb.obstacles, pb.obstacle_margin),
                            *pb.constraints) if c.where == "path"]
        self._path_fn = with_jacobian("flat_path", _path_function(
            W, [c.expr for c in path]), 2) if path else None
        terminal = [c for c in pb.constraints if c.where == "terminal"]
        self._terminal_cons = terminal
        self._terminal_fn = with_jacobian("flat_terminal_g", _terminal_function(
            W, [c.expr for c in terminal]), 1) if terminal else None
        names = (*W.state_names, *W.input_names)
        self._boxes = [(names.index(k), lo, hi) for k, (lo, hi) in pb.bounds.items()]
        self._soft_W = _soft_weight(pb)
        self._soft = soft_states(pb)
        self._nc = len(maps.orders) * (self.degree + 1)

    def _G(self, times) -> np.ndarray:
        """(points, nflag, nc): the flag at each time as a linear map of the
        coefficients."""
        maps, d = self.maps, self.degree
        E = basis_matrices(d, self._tf, times, max(maps.orders))
        G = np.zeros((E.shape[1], maps.nflag, self._nc))
        for i, (o, r) in enumerate(zip(maps.offsets(), maps.orders)):
            for j in range(r + 1):
                G[:, o + j, i * (d + 1):(i + 1) * (d + 1)] = E[j]
        return G

    def _values(self, c, G, derivatives: bool = True) -> tuple[np.ndarray, Any, Any]:
        """(x, u) at the nodes of G (rows of (x, u), a column per node), with their
        first and second derivatives in the flag when asked (else None)."""
        F = (G @ c).T
        K = F.shape[1]
        P = np.tile(self._p.reshape(-1, 1), (1, K))
        if not derivatives:
            return self.maps.value_numpy(F, self._p), None, None
        out = mapped(self.maps.derivatives, K)(F, P).full()
        nxu, nf = self._nxu, self.maps.nflag
        nj = self.maps.jacobian_pattern[0].size
        J = np.zeros((K, nxu, nf))
        rows, cols = self.maps.jacobian_pattern
        J[:, rows, cols] = out[nxu:nxu + nj].T
        H = np.zeros((K, nxu, nf, nf))
        rows, cols = self.maps.hessian_pattern
        H[:, rows // nf, rows % nf, cols] = out[nxu + nj:].T
        return out[:nxu], J, H

    def _objective(self, c, G, need_derivatives: bool, curvature=None, values=None):
        """f, and with derivatives the gradient and the Lagrangian's Hessian in c: with
        ``curvature`` ((nodes, nxu) multipliers of the entry rows) their second
        derivatives through the parametrization join it (quadratic convergence)."""
        n = self.maps.system.nstates
        K = self.nodes + 1
        if values is None:
            values = self._values(c, G[:K], need_derivatives)
        z, J, Hr = values[0][:, :K], values[1], values[2]
        if need_derivatives:
            J, Hr = J[:K], Hr[:K]
        if not np.all(np.isfinite(z)):
            return np.inf, None, None
        X, U = z[:n], z[n:]
        if self._quadratic is not None:    # L = z'Hz/2 + b'z + c0 (the default, Q/R)
            b, c0, Hq = self._quadratic
            lg = (Hq @ z + b[:, None]).T
            lv = 0.5 * np.einsum("kz,zk->k", lg + b[None, :], z) + c0
            lh = np.broadcast_to(Hq, (K, self._nxu, self._nxu))
        else:
            args = [X, U, np.tile(self._p.reshape(-1, 1), (1, K))]
            args.append(self._t[None, :] if self._tg else np.zeros((0, K)))
            assert self._running is not None        # not a quadratic form: a CostTerm
            lv, lg, lh = self._running(K, *args)
        f = float(self._w @ lv)
        gz = self._w[:, None] * lg                      # (K, nxu)
        hz = self._w[:, None, None] * lh                # (K, nxu, nxu)
        xK = X[:, -1]
        if self._terminal is not None:
            tv, tg, th = self._terminal(1, xK, self._p, np.array([[self._tf]]) if self._fg else
                                        np.zeros((0, 1)))
            f += float(tv[0])
            gz[-1, :n] += tg[0]
            hz[-1, :n, :n] += th[0]
        if self._soft_W is not None:
            e = self._given * np.nan_to_num(xK - self._xf)
            Wm = self._soft_W * np.outer(self._given, self._given)
            f += float(e @ Wm @ e)
            gz[-1, :n] += 2 * Wm @ e
            hz[-1, :n, :n] += 2 * Wm
        if not need_derivatives:
            return f, None, None
        Jt = J.transpose(0, 2, 1)
        gF = (Jt @ gz[:, :, None])[:, :, 0]
        weights = gz if curvature is None else gz + curvature[:K]
        M = Jt @ hz @ J + (weights[:, :, None, None] * Hr).sum(axis=1)
        GK = G[:K]
        GKt = GK.transpose(0, 2, 1)
        g = (GKt @ gF[:, :, None]).sum(axis=0)[:, 0]
        Hc = (GKt @ M @ GK).sum(axis=0)
        if curvature is not None and curvature.shape[0] > K and values is not None:
            # constraints at the other nodes (midpoints, added points) curve too
            lam, Hx, Gx = curvature[K:], values[2][K:], G[K:]
            Mx = (lam[:, :, None, None] * Hx).sum(axis=1)
            Hc = Hc + (Gx.transpose(0, 2, 1) @ Mx @ Gx).sum(axis=0)
        return f, g, Hc

    def _entry_rows(self, K: int):
        """The rows that bound single entries of (x, u) at single nodes: (node, entry,
        lower, upper, is_equality) arrays -- the boundary conditions, the final box and
        the bounds at every node (backed off by the margin) -- built once per node set."""
        key = (K, self._margin)
        if self._entry_key == key:
            return self._entry_cache
        n, last, m = self.maps.system.nstates, self.nodes, self._margin
        node, entry, lo, hi, eq = [], [], [], [], []

        def add(k, i, a, b, is_eq):
            node.append(k)
            entry.append(i)
            lo.append(a)
            hi.append(b)
            eq.append(is_eq)

        for vec, k, shift in ((self._x0, 0, 0), (self._xf_hard, last, 0), (self._u0, 0, n),
                              (self._uf, last, n)):
            for e in np.flatnonzero(~np.isnan(vec)):
                add(k, shift + e, vec[e], vec[e], True)
        for i, a, b in self._xf_box:
            add(last, i, a, b, False)
        for i, a, b in self._boxes:
            for k in range(K):
                add(k, i, a + m, b - m, False)
        self._entry_key = key
        self._entry_cache = (np.array(node, dtype=np.intp), np.array(entry, dtype=np.intp),
                             np.array(lo, dtype=float), np.array(hi, dtype=float),
                             np.array(eq, dtype=bool))
        return self._entry_cache

    def _constraints(self, c, G, need_jacobian: bool, values=None):
        """Rows (value, lower, upper, is_equality, jacobian) of every constraint at the
        coefficients ``c``, G over all constraint nodes (the quadrature nodes first): the
        entry rows of :meth:`_entry_rows` first, then the path and terminal constraints."""
        n = self.maps.system.nstates
        z, J, _ = self._values(c, G, need_jacobian) if values is None else values
        K = z.shape[1]
        A: Any = J @ G if need_jacobian else None
        node, entry, lo0, hi0, eq0 = self._entry_rows(K)
        vals, lo, hi, eq = [z[entry, node]], [lo0], [hi0], [eq0]
        rows = [A[node, entry]] if need_jacobian else []
        m = self._margin
        if self._path_fn is not None:
            P = np.tile(self._p.reshape(-1, 1), (1, K))
            g, dg = mapped(self._path_fn, K)(z[:n], z[n:], P, self._ctimes[None, :]
                                              if self._tg else np.zeros((0, K)))
            g = g.full()
            vals.append(g.ravel())
            lo.append(np.full(g.size, -np.inf))
            hi.append(np.full(g.size, -m))
            eq.append(np.zeros(g.size, dtype=bool))
            if need_jacobian:
                dg = dg.full().reshape(g.shape[0], K, self._nxu)
                rows.append(np.einsum("jkz,kzc->jkc", dg, A).reshape(g.size, self._nc))
        if self._terminal_fn is not None:
            g, dg = self._terminal_fn(z[:n, self.nodes], self._p, np.array([[self._tf]])
                                      if self._fg else np.zeros((0, 1)))
            g, kinds = g.full().ravel(), [con.kind for con in self._terminal_cons]
            vals.append(g)
            lo.append(np.array([-np.inf if k == "le" else 0.0 for k in kinds]))
            hi.append(np.zeros(g.size))
            eq.append(np.array([k == "eq" for k in kinds], dtype=bool))
            if need_jacobian:
                rows.append(dg.full() @ A[self.nodes, :n])
        out = [np.concatenate(vals), np.concatenate(lo), np.concatenate(hi),
               np.concatenate(eq), np.vstack(rows) if need_jacobian else None]
        return out, z

    def solve(self, x0, xf, *, u0=None, uf=None) -> Trajectory:
        """Plan from x0 to xf (all states in order, or ``{name: value}`` for those to
        fix; a state left out of xf is free); ``u0``/``uf``: the inputs at t = 0 and tf
        (all, or some by name).

        Raises
        ------
        SolveError
            The SQP did not converge, a QP failed, or the fine grid still exceeds a bound
            after the refinements (the message says which).
        InputError, ModelError
            Bad x0/xf/u0/uf; a start or goal outside the bounds; a first guess on the
            parametrization's singular set.
        """
        pb, W = self.problem, self.maps.system
        x0v, xfv = check_boundary(W, x0, "x0"), check_boundary(W, xf, "xf")
        problem = pb.with_boundary(x0v, xfv)
        u0v = np.full(W.ninputs, np.nan) if u0 is None else check_boundary(
            W, u0, "u0", names=W.input_names)
        ufv = np.full(W.ninputs, np.nan) if uf is None else check_boundary(
            W, uf, "uf", names=W.input_names)
        problem = problem.with_inputs(
            *({n: float(a) for n, a in zip(W.input_names, v) if not np.isnan(a)} or None
              for v in (u0v, ufv)))
        self._x0, self._xf = x0v, xfv
        self._xf_hard = np.where(self._soft, np.nan, xfv)
        self._given = (~np.isnan(xfv)).astype(float)
        self._u0, self._uf = u0v, ufv
        self._xf_box = [(W.state_names.index(k), a, b) for k, (a, b) in pb.xf_bounds.items()]
        self._entry_key = None          # the entry rows hold this solve's ends
        start = time.perf_counter()
        c = self._guess(x0v, xfv, u0v, ufv)
        # inequalities hold at the quadrature nodes and their midpoints; where the fine
        # grid still finds an excess, that point joins the nodes and every inequality
        # backs off by the excess found (a polynomial on an active arc bulges past its
        # nodes by about the same amount each time)
        extra = list(0.5 * (self._t[1:] + self._t[:-1]))
        self._margin, self._warm = 0.0, None
        iterations, refinements = 0, 0
        while True:
            self._ctimes = np.concatenate([self._t, extra])
            G = self._G(self._ctimes)
            try:
                c, its = self._sqp(c, G)
            except np.linalg.LinAlgError as exc:
                raise SolveError(f"The flat plan of {W.name!r}: a linear solve failed ({exc})."
                                 " Fix: Planner(...).", status="linear algebra") from exc
            iterations += its
            worst, add = self._fine_check(c)
            if worst <= FEASIBILITY_TOL or refinements == _MAX_REFINEMENTS:
                break
            extra = sorted(set(extra) | set(add))
            self._margin += worst + FEASIBILITY_TOL
            refinements += 1
        seconds = time.perf_counter() - start
        near = self._grid.singular_distance(c)
        if near <= SINGULAR_TOL:
            raise SolveError(f"The flat plan of {W.name!r} passes through the flat "
                             "parametrization's singular set (where "
                             f"{self.maps.result.parametrization.singular_set}; smallest "
                             f"factor {near:.3g} on the fine grid): its states and inputs are "
                             "not defined there. Fix: boundary conditions that keep the "
                             "motion away from it, or Planner(...).", status="singular",
                             stats={"singular_distance": near})
        if worst > 1e-6:
            raise SolveError(f"The flat plan of {W.name!r} exceeds a bound or inequality by "
                             f"{worst:.3g} between its nodes after {refinements} "
                             "refinements. Fix: a higher degree (degree=...), more nodes, or "
                             "Planner(...).", status="infeasible between nodes",
                             stats={"max_violation": worst})
        curve = FlatCurve(self.maps, self._tf, c.reshape(len(self.maps.orders), -1), self._p)
        grid = np.linspace(0.0, self._tf, pb.N + 1)
        X, U = curve.evaluate(grid)
        f, _, _ = self._objective(c, self._G(self._t), False)
        stats = {"status": "converged", "iterations": iterations, "solve_seconds": seconds,
                 "build_seconds": self.build_seconds, "max_violation": max(worst, 0.0),
                 "refinements": refinements, "degree": self.degree,
                 "nodes": self.nodes + 1 + len(extra), "basis": "chebyshev",
                 "margin": self._margin}
        return Trajectory(W, grid, X, U, cost=f, stats=stats, problem=problem,
                          params=self._p, interpolation="flat", curve=curve)

    def _sqp(self, c, G):
        """SQP from ``c`` on the nodes of G; a re-solve after a refinement starts from
        the last one's penalty, trust region and constraint curvature (by node time)."""
        its, active = 0, np.zeros(0, dtype=bool)
        # a trust region on the coefficients, per output relative to its size: a QP step
        # from far away can leave the region where the linearization means anything
        blocks = len(self.maps.orders)
        mu, region, curvature = 1.0, 0.1, None
        if self._warm is not None:
            mu, region, kept = self._warm
            curvature = np.array([kept.get(t, np.zeros(self._nxu)) for t in self._ctimes])
        for its in range(1, self._max_iter + 1):
            size = np.abs(c.reshape(blocks, -1)).max(axis=1, keepdims=True)
            radius = np.broadcast_to(region * (1.0 + size), (blocks, self.degree + 1)
                                     ).ravel()
            values = self._values(c, G, True)
            (v, lo, hi, eq, A), _ = self._constraints(c, G, True, values)
            f, g, H = self._objective(c, G, True, curvature, values)
            if not np.isfinite(f) or not np.all(np.isfinite(v)):
                raise SolveError(f"The flat plan of {self.maps.system.name!r} reached the "
                                 "flat parametrization's singular set (states or inputs "
                                 f"not finite; it is singular where "
                                 f"{self.maps.result.parametrization.singular_set}). Fix: "
                                 "other boundary conditions, or Planner(...).",
                                 status="singular", stats={"iterations": its})
            H = convexify(H, A[eq | active] if active.size == eq.size else A[eq])
            viol = violation(v, lo, hi)
            try:
                d, lam = qp_step(self.maps.system.name, H, g, A, lo - v, hi - v, eq, radius)
            except SolveError:
                if its == self._max_iter:
                    raise
                # the linearization is infeasible in the trust region: a restoration step
                # toward the violated rows, and room for the next QP
                c = restore_step(c, v, lo, hi, A, radius)
                region = min(2.0 * region, 1e3)
                continue
            small = float(np.max(np.abs(d))) <= 1e-10 * (1.0 + float(np.max(np.abs(c))))
            if viol <= FEASIBILITY_TOL and (small or abs(float(g @ d)) <= 1e-13 * (
                    1.0 + abs(f))):
                return self._keep(c, its, mu, region, curvature)
            curvature = self._curvature(lam)
            active = lam != 0.0
            # Powell's update: at least the largest multiplier, and free to fall again once
            # the multipliers do (a penalty that only grows stalls the steps later on)
            top = 1.1 * float(np.max(np.abs(lam), initial=0.0))
            mu = max(top, 0.5 * (mu + top), 1e-8)
            merit = f + mu * viol
            slope = float(g @ d) - mu * viol
            alpha, step = 1.0, d
            while alpha > 1e-10:
                trial = c + alpha * step
                values = self._values(trial, G, False)
                ft, _, _ = self._objective(trial, G, False, values=values)
                (vt, _, _, _, _), _ = self._constraints(trial, G, False, values)
                mt = ft + mu * violation(vt, lo, hi)
                if np.isfinite(mt) and mt <= merit + 1e-4 * alpha * min(slope, 0.0):
                    break
                if alpha == 1.0 and step is d and np.all(np.isfinite(vt)):
                    # the full step was refused: a second-order correction (the QP again,
                    # its constraints shifted by the residuals at the trial point) keeps
                    # the curvature of the constraints from rejecting a good step
                    shift = vt - v - A @ d
                    try:
                        step, _ = qp_step(self.maps.system.name, H, g, A, lo - v - shift,
                                          hi - v - shift, eq, radius)
                        continue
                    except SolveError:
                        step = d
                alpha *= 0.5
            else:
                if viol <= FEASIBILITY_TOL and abs(slope) <= 1e-9 * (1.0 + abs(f)):
                    # at a KKT point to rounding: nothing left to gain
                    return self._keep(c, its, mu, region, curvature)
                if region > 1e-6:       # no descent: a smaller trust region, a new QP
                    region *= 0.1
                    continue
                raise SolveError(f"The flat plan of {self.maps.system.name!r}: the line "
                                 "search failed (no descent along the QP step). Fix: other "
                                 "boundary conditions, a higher degree, or Planner(...).",
                                 status="line search failed", stats={"iterations": its})
            c = trial
            # the region grows only where the merit fell as the QP model predicted
            at_edge = bool(np.any(np.abs(alpha * step) >= 0.99 * radius))
            predicted = mu * viol - alpha * float(g @ step + 0.5 * alpha * step @ H @ step)
            ratio = (merit - mt) / predicted if predicted > 0 else 1.0
            if alpha < 1.0 or ratio < 0.25:
                region = max(0.25 * region, 1e-8)
            elif ratio > 0.75 and at_edge:
                region = min(2.0 * region, 1e3)
            if alpha == 1.0 and float(np.max(np.abs(d))) <= 1e-12 * (1.0 + float(
                    np.max(np.abs(c)))):
                return self._keep(c, its, mu, region, curvature)
        raise SolveError(f"The flat plan of {self.maps.system.name!r} did not converge in "
                         f"{self._max_iter} SQP iterations. Fix: max_iter=..., or "
                         "Planner(...).", status="max iterations",
                         stats={"iterations": its})

    def _keep(self, c, its, mu, region, curvature):
        """(c, its), the SQP's state kept for a re-solve on more nodes."""
        rows = {} if curvature is None else dict(zip(self._ctimes.tolist(), curvature))
        self._warm = (mu, region, rows)
        return c, its

    def _curvature(self, lam) -> np.ndarray:
        """The QP's multipliers of the entry rows as a (nodes, nxu) array (the next
        Hessian's constraint part)."""
        node, entry = self._entry_rows(self._ctimes.size)[:2]
        out = np.zeros((self._ctimes.size, self._nxu))
        np.add.at(out, (node, entry), lam[:node.size])
        return out

    def _fine_check(self, c) -> tuple[float, list[float]]:
        """The largest excess of a bound or path inequality on the fine grid, and the
        times to add as nodes (the worst of each run of exceeding points)."""
        if not self._boxes and self._path_fn is None:
            return 0.0, []
        tt, z, n = self._grid.times, self._grid.values(c), self.maps.system.nstates
        excess = np.full(tt.size, -np.inf)
        for i, a, b in self._boxes:
            excess = np.maximum(excess, np.maximum(a - z[i], z[i] - b))
        if self._path_fn is not None:
            K = tt.size
            g, _ = mapped(self._path_fn, K)(z[:n], z[n:], np.tile(self._p.reshape(-1, 1), (
                1, K)), tt[None, :] if self._tg else np.zeros((0, K)))
            excess = np.maximum(excess, np.max(g.full(), axis=0))
        if not np.all(np.isfinite(excess)):
            return np.inf, []
        return float(np.max(excess)), worst_of_runs(tt, excess, FEASIBILITY_TOL)

    def _guess(self, x0v, xfv, u0v, ufv) -> np.ndarray:
        """Coefficients of a first curve (:func:`first_curve`), checked to be off the
        singular set."""
        W, maps = self.maps.system, self.maps
        target = xfv.copy()
        ref = self._x_ref
        if isinstance(ref, Sequence) and not isinstance(ref, str) and len(ref) == W.nstates:
            with contextlib.suppress(TypeError, ValueError):      # symbolic: not used here
                target = np.where(np.isnan(target), np.array(ref, dtype=float), target)
        start = np.where(np.isnan(x0v), target, x0v)
        target = np.where(np.isnan(target), start, target)
        ends = [flag_chain(maps, v, u, self._p) for v, u in ((start, u0v), (target, ufv))]
        c = first_curve(maps, self.degree, self._tf, self._t, *ends)
        f, _, _ = self._objective(c, self._G(self._t), False)
        if not np.isfinite(f) or self._grid.singular_distance(c) <= SINGULAR_TOL:
            raise ModelError(f"The first guess of the flat plan of {W.name!r} lies on the "
                             "flat parametrization's singular set (where "
                             f"{maps.result.parametrization.singular_set}), e.g. a curve "
                             "that does not move. Fix: boundary conditions that move the "
                             "flat outputs, or Planner(...).")
        return c
