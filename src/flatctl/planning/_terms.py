"""The cost and the named constraints of the planner's NLP, from an :class:`OCPProblem`.

Everything here is CasADi built from sympy through the one bridge
(:func:`flatctl.compile.casadi_function`), so the costs and constraints users write are
differentiated exactly. With h = tf / N, t_k = k h and the input held on each interval:

- running cost (a discrete model: the sum over its steps of L(x_k, u_k, t_k), default
  sum u_k' R u_k, as python-control's discrete costs): Simpson's rule on each interval,
  h/6 (L(x_k, u_k, t_k) + 4 L(x_k+1/2, u_k, t_k + h/2) + L(x_k+1, u_k, t_k+1)), with
  x_k+1/2 the midpoint of the transcription's own interpolant (fourth order like the
  transcriptions); the default (no cost given) is h sum u_k' R u_k, exact for held inputs;
- terminal cost: phi(x_N, tf) plus the soft final states' miss
  e' W e, e = given * (x_N - xf), W = P_f + diag(xf_weight);
- time weight: time_weight * tf when tf is free;
- path constraints at every node (the last with the last input) and every interval
  midpoint, terminal constraints at x_N; each disc obstacle is the path constraint
  (r + margin)^2 - ((x - cx)^2 + (y - cy)^2) <= 0 at the same points.

:class:`Rows` records which rows of g each name owns, so a failed solve can name the
constraints that are violated or active at its best iterate.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import sympy as sp

from ..compile import casadi_function
from ..symbolic import FINAL_TIME, TIME, Constraint

__all__ = ["Rows", "constraint_margins", "constraint_rows", "nlp_cost", "obstacle_constraints",
           "soft_states"]


@dataclass(frozen=True)
class Rows:
    """A named block of constraint rows g[start:stop] (``le``: g <= 0, ``eq``: g = 0).

    ``states`` are the indices of the states a path constraint in the states alone
    depends on (empty otherwise); its rows at the first and last node are
    ``start`` and ``start + N``, opened when x0 (xf) fixes all those states -- the row
    is then a constant, checked before the solve, and an equality there would make the
    NLP look over-determined.
    """

    name: str
    start: int
    stop: int
    kind: str
    states: tuple[int, ...] = ()
    last: int | None = None


def obstacle_constraints(sys, obstacles, margin: float) -> tuple[Constraint, ...]:
    """Disc obstacles as named path constraints ``obstacle_1``, ``obstacle_2``, ..."""
    if not obstacles:
        return ()
    x, y = (sys.states[sys.state_names.index(n)] for n in ("x", "y"))
    out = []
    for j, (cx, cy, r) in enumerate(obstacles, 1):
        rr = sp.Float(r + margin, 17) ** 2
        expr = rr - (x - sp.Float(cx, 17)) ** 2 - (y - sp.Float(cy, 17)) ** 2
        out.append(Constraint(f"obstacle_{j}", expr, "le", "path",
                              f"(x - {cx:g})**2 + (y - {cy:g})**2 >= ({r:g} + {margin:g})**2"))
    return tuple(out)


def _time_group(sys, symbol) -> list:
    """The time symbol's group, empty when the model has a name of its own spelled so."""
    own = {*sys.states, *sys.inputs, *sys.parameters}
    return [] if symbol in own else [symbol]


def _path_function(sys, exprs) -> ca.Function:
    return casadi_function("flatctl_path", [("x", sys.states), ("u", sys.inputs),
                                            ("p", sys.parameters),
                                            ("t", _time_group(sys, TIME))],
                           [("g", exprs)])


def _terminal_function(sys, exprs) -> ca.Function:
    return casadi_function("flatctl_terminal", [("x", sys.states), ("p", sys.parameters),
                                                ("tf", _time_group(sys, FINAL_TIME))],
                           [("g", exprs)])


def _time_arg(group: list, value):
    return value if group else ca.DM(0, 1)


def _interval_values(sys, exprs, X, U, p, mids, h, N):
    """The path function at the left end, midpoint and right end of every interval,
    each with that interval's held input: three (len(exprs) x N) blocks."""
    f = _path_function(sys, exprs).map(N)
    tgroup = _time_group(sys, TIME)
    k = ca.DM(np.arange(N, dtype=float)).T
    P = ca.repmat(p, 1, N)
    return (f(X[:, :N], U, P, _time_arg(tgroup, k * h)),
            f(mids, U, P, _time_arg(tgroup, (k + 0.5) * h)),
            f(X[:, 1:], U, P, _time_arg(tgroup, (k + 1) * h)))


def nlp_cost(pb, X, U, T, p, given, xf, mids, h):
    """The NLP objective (CasADi SX) of the problem ``pb`` (see the module)."""
    sys, N = pb.system, pb.N
    tf = T if pb.tf is None else pb.tf
    if sys.is_discrete:     # a sum over the steps (python-control's discrete costs)
        if pb.cost is None:
            cost = ca.sum1(ca.sum2(U * ca.mtimes(ca.DM(pb.R), U)))
        else:
            left = _interval_values(sys, [pb.cost], X, U, p, mids, h, N)[0]
            cost = ca.sum2(left)
    elif pb.cost is None:
        cost = h * ca.sum1(ca.sum2(U * ca.mtimes(ca.DM(pb.R), U)))
    else:
        left, mid, right = _interval_values(sys, [pb.cost], X, U, p, mids, h, N)
        cost = h / 6 * (ca.sum2(left) + 4 * ca.sum2(mid) + ca.sum2(right))
    if pb.terminal_cost is not None:
        phi = _terminal_function(sys, [pb.terminal_cost])
        cost = cost + phi(X[:, N], p, _time_arg(_time_group(sys, FINAL_TIME), tf))
    W = _soft_weight(pb)
    if W is not None:
        e = given * (X[:, N] - xf)
        cost = cost + ca.mtimes([e.T, ca.DM(W), e])
    if pb.tf is None:
        cost = cost + pb.time_weight * T
    return cost


def _soft_weight(pb) -> np.ndarray | None:
    """W = P_f + diag(xf_weight), or None (no soft final state)."""
    if pb.P_f is None and not pb.xf_weight:
        return None
    n = pb.system.nstates
    W = np.zeros((n, n)) if pb.P_f is None else np.array(pb.P_f, dtype=float)
    for name, w in pb.xf_weight.items():
        i = pb.system.state_names.index(name)
        W[i, i] += w
    return W


def soft_states(pb) -> np.ndarray:
    """Which final states are soft (a bool per state): all with P_f, else xf_weight's."""
    n = pb.system.nstates
    if pb.P_f is not None:
        return np.ones(n, dtype=bool)
    return np.array([s in pb.xf_weight for s in pb.system.state_names], dtype=bool)


def _path_rows(sys, c: Constraint, X, U, p, mids, h, N):
    """A path constraint's rows, the input held on each interval: in the inputs alone,
    once per interval; otherwise at the N + 1 nodes (node k with u_k, the last with
    u_N-1) and, for an inequality, also at the N midpoints and -- when it involves inputs
    -- at the right end of each interval with its own input. (Equalities at the nodes
    only: more would over-determine a held input.)"""
    syms = c.expr.free_symbols
    has_u = bool(syms & set(sys.inputs))
    has_x = bool(syms & {*sys.states, TIME})
    left, mid, right = _interval_values(sys, [c.expr], X, U, p, mids, h, N)
    if not has_x:
        return left.T
    nodes = [left, right[:, N - 1]]
    if sys.is_discrete:     # the samples are all there is
        return ca.horzcat(*nodes).T
    if c.kind == "le":
        nodes += [mid, right[:, :N - 1]] if has_u else [mid]
    return ca.horzcat(*nodes).T


def constraint_rows(pb, X, U, T, p, mids, start: int, obstacles=()):
    """(g pieces, Rows) of the named path and terminal constraints, from row ``start``."""
    sys, N = pb.system, pb.N
    tf = T if pb.tf is None else pb.tf
    h = tf / N
    path = [c for c in (*obstacles, *pb.constraints) if c.where == "path"]
    terminal = [c for c in pb.constraints if c.where == "terminal"]
    pieces, rows = [], []
    for c in path:
        piece = _path_rows(sys, c, X, U, p, mids, h, N)
        syms = c.expr.free_symbols
        states = () if syms & {*sys.inputs, TIME} else tuple(
            i for i, s in enumerate(sys.states) if s in syms)
        rows.append(Rows(c.name, start, start + piece.numel(), c.kind, states,
                         start + N if states else None))
        pieces.append(piece)
        start += piece.numel()
    if terminal:
        f = _terminal_function(sys, [c.expr for c in terminal])
        G = f(X[:, N], p, _time_arg(_time_group(sys, FINAL_TIME), tf))
        for j, c in enumerate(terminal):
            rows.append(Rows(c.name, start, start + 1, c.kind))
            pieces.append(G[j])
            start += 1
    return pieces, rows


def constraint_margins(traj, factor: int = 10) -> dict[str, float]:
    """``{name: worst}`` of each named constraint of the trajectory's problem, resampled
    ``factor`` times per interval: the largest g of an inequality g <= 0 (<= 0 holds),
    the largest |g| of an equality. A check of the solution between the points the NLP
    constrains."""
    pb = traj.problem
    constraints = getattr(pb, "constraints", ())
    if not constraints:
        return {}
    sys = pb.system
    params = np.array([pb.params[n] for n in sys.parameter_names], dtype=float)
    grid = np.linspace(0.0, traj.tf, factor * traj.N + 1)
    X, U = traj.at(grid[:-1])
    X = np.hstack([X, traj.states[:, -1:]])
    U = np.hstack([U, traj.inputs[:, -1:]])
    out = {}
    path = [c for c in constraints if c.where == "path"]
    if path:
        f = _path_function(sys, [c.expr for c in path])
        tg = grid[None, :] if _time_group(sys, TIME) else np.zeros((0, grid.size))
        G = np.array(f.map(grid.size)(X, U, np.tile(params[:, None], grid.size), tg))
        for j, c in enumerate(path):
            out[c.name] = float(G[j].max() if c.kind == "le" else np.abs(G[j]).max())
    terminal = [c for c in constraints if c.where == "terminal"]
    if terminal:
        f = _terminal_function(sys, [c.expr for c in terminal])
        tf = [traj.tf] if _time_group(sys, FINAL_TIME) else np.zeros(0)
        G = np.array(f(traj.states[:, -1], params, tf)).ravel()
        for j, c in enumerate(terminal):
            out[c.name] = float(G[j] if c.kind == "le" else abs(G[j]))
    return out
