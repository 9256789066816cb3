"""Open-loop reference by a CasADi optimal control problem (section 3.1, step 1).

Designs x_d(t), u_d(t) for the tracker (3.2)/(3.4) by solving

    minimize    integral_0^tf L(x, u, t) dt + phi(x(tf), tf) + time_weight * tf
    over x, u, tf    (L default u' R u; phi adds P_f / xf_weight on a soft final state;
                      the time term only when tf is free)
    subject to  dx/dt = f(x, u, p),  x(0) = x0,  x(tf) = xf  (all states, a subset, a box
                xf_bounds, or soft), lo <= x, u <= hi  (by name), named path constraints
                g(x, u, t) <= 0 or == 0 (disc obstacles among them), named terminal
                constraints on x(tf), tf,

transcribed by RK4 multiple shooting or Hermite-Simpson collocation
(:mod:`flatctl.planning._transcription`) into one NLP that IPOPT solves. The NLP is built once
per :class:`Planner`; x0 and xf are NLP parameters, so re-solves only re-run IPOPT
(warm-started from the last solution). Every solve is checked twice: IPOPT's status,
then the constraint violation and the boundary conditions re-evaluated here; a failure
is a :class:`~flatctl.errors.SolveError`, never a silently wrong trajectory.

Obstacle clearance is enforced at the nodes and at the interval midpoints of the
consistent interpolant, on discs inflated by ``obstacle_margin``; the margin covers the
sagitta of the path between those points (see :class:`Planner`).
"""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from typing import Any

import casadi as ca
import numpy as np

from ..errors import ModelError, SolveError
from ..symbolic import System, integrator_inputs, integrator_states, planar_structure
from ._problem import OCPProblem, check_boundary
from ._guesses import fill_ends, guess_directions, straight_line_guess
from ._terms import Rows, constraint_rows, nlp_cost, obstacle_constraints, soft_states
from ._trajectory import MAX_SUBSTEPS, Trajectory
from ._transcription import (
    INTERPOLATION,
    Layout,
    integration_error,
    interval_maps,
    substeps_for,
)

__all__ = ["ACCEPTED_STATUS", "FEASIBILITY_TOL", "Planner", "plan"]

#: Largest constraint violation (dynamics defects, boundary conditions, obstacle
#: clearance, bounds) accepted after a solve. IPOPT's own tolerance is 1e-8 (scaled);
#: 1e-6 leaves room for its scaling without letting a wrong trajectory through.
FEASIBILITY_TOL = 1e-6
#: IPOPT statuses that count as converged (the solution is then re-checked anyway).
ACCEPTED_STATUS = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
#: constr_viol_tol 1e-9 (IPOPT's default 1e-4): every defect is met to 1e-9, so N
#: intervals add up to at most about N * 1e-9 of re-integration error, within
#: integration_tol (it costs about one iteration more)
_IPOPT = {"print_level": 0, "sb": "yes", "honor_original_bounds": "yes",
          "constr_viol_tol": 1e-9}
_WARM = {"warm_start_init_point": "yes", "warm_start_bound_push": 1e-9,
         "warm_start_bound_frac": 1e-9, "warm_start_slack_bound_frac": 1e-9,
         "warm_start_slack_bound_push": 1e-9, "warm_start_mult_bound_push": 1e-9,
         "mu_init": 1e-5}
_TF_MIN = 1e-6
#: Rest-to-rest time-optimal constants of a chain of r integrators driven by |u| <= U over
#: a distance D: T = (c_r D / U)^(1/r) (bang-bang: 1 switch for r = 2, 3 for r = 3, ...).
_CHAIN_CONSTANTS = (1.0, 4.0, 32.0, 512.0)
#: Factors of the tf guess tried in turn when every attempt at the first guess fails
#: (free tf): a short sweep, since IPOPT may call a problem infeasible from a guess far
#: from the time the motion needs.
TF_SWEEP = (2.0, 4.0, 0.5, 8.0)


# ---------------------------------------------------------------- the planner
@dataclass
class _Attempt:
    label: str
    status: str
    iterations: int
    seconds: float
    w: np.ndarray
    cost: float
    violation: float
    ok: bool
    lam_x: np.ndarray | None = None
    lam_g: np.ndarray | None = None


class Planner:
    """An optimal control problem built once, re-solved for new x0/xf.

    Parameters
    ----------
    sys : System
    bounds : mapping, optional
        ``{name: (lo, hi)}`` on states and inputs (None or inf for an open side). Input
        bounds hold everywhere (held inputs); state bounds are imposed at the nodes.
    N : int
        Number of intervals (>= 2).
    tf : float, optional
        Fixed final time; None (default) makes tf a decision variable.
    time_weight : float
        Weight of tf in the cost (free tf only).
    R : array_like, optional
        Input weight (m x m, or m diagonal entries); default identity.
    obstacles : sequence of (cx, cy, r)
        Discs on the states (x, y).
    method : {"multiple-shooting", "collocation"}
    params : mapping, optional
        Values of the system parameters.
    obstacle_margin : float
        Discs are inflated by this much at the nodes and interval midpoints. Between two
        such points (path length L, time s = h/2) the path can cut into the disc by at
        most the chord's sagitta L**2 / (8 r) plus the arc's own bulge L omega s / 8;
        for the unicycle at |v| <= 0.5, |omega| <= 1, N = 50, tf ~ 15 s: L <= 0.08,
        about 3.3e-3 at r = 0.5, below the default 0.01.
    max_iter : int
        IPOPT's iteration limit per attempt.
    cost : str or sympy expression, optional
        The running cost L(x, u, t) in the model's names (``t`` is time), replacing the
        default integral of u' R u; text is read by the safe parser.
    terminal_cost : str or sympy expression, optional
        phi(x(tf), tf) in the states, parameters and ``tf``.
    Q, x_ref, u_ref : optional
        The quadratic shorthand L = (x - x_ref)' Q (x - x_ref) + (u - u_ref)' R (u - u_ref)
        (Q, R symmetric positive semidefinite; references as sequences or by name).
    P_f : array_like, optional
        Makes the final state soft: (x(tf) - xf)' P_f (x(tf) - xf) joins the cost over the
        states xf gives, and x(tf) is no longer forced to xf.
    constraints, terminal_constraints : mapping, optional
        ``{name: "g <= h" | "g >= h" | "g == h"}``: path constraints (every node and
        interval midpoint) in states, inputs, parameters and ``t``; terminal ones in the
        final state, parameters and ``tf``. Their names appear in the messages of an
        infeasible problem.
    xf_bounds : mapping, optional
        ``{state: (lo, hi)}``: the final state in a box (the state may be left out of
        xf).
    xf_weight : mapping, optional
        ``{state: weight}``: these final states are soft, weight * (x_i(tf) - xf_i)**2
        joins the cost.
    substeps : int, optional
        RK4 steps per interval of multiple shooting (more accuracy at the same number of
        variables). None (default): 1, raised after a solve whose integration error
        estimate (the local errors by step doubling, added up) exceeds
        ``integration_tol`` -- to the power of two the fourth order predicts, then the
        NLP is rebuilt and re-solved from that solution (``stats["substeps"]``,
        ``stats["integration_error"]``).
    integration_tol : float or None
        The largest integration error estimate accepted without refining (default
        1e-6, in the states' units); None: never refine.
    tf_guess : float, optional
        Free tf: the final time of the initial guesses. Default: from the model's own
        scales -- the straight-line distance over 80 % of the speed limit for a planar
        vehicle, and the rest-to-rest time-optimal bound of every chain of integrators
        driven by a bounded input (T = (c_r D / U)^(1/r)) -- and, when every attempt from
        it fails, a short sweep of it times :data:`TF_SWEEP`.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> planner = Planner(unicycle(), bounds={"v": (-0.5, 0.5), "omega": (-1, 1)}, N=20)
    >>> traj = planner.solve([0, 0, 0], [1, 0, 0])
    >>> round(traj.tf, 3), traj.stats["status"]
    (2.0, 'Solve_Succeeded')
    """

    def __init__(self, sys: System, *, bounds: Mapping | None = None, N: int = 50,
                 tf: float | None = None, time_weight: float = 1.0, R=None,
                 obstacles: Sequence = (), method: str = "multiple-shooting",
                 params: Mapping | None = None, obstacle_margin: float = 0.01,
                 max_iter: int = 1000, tf_guess: float | None = None, cost=None,
                 terminal_cost=None, Q=None, x_ref=None, u_ref=None, P_f=None,
                 constraints: Mapping | None = None,
                 terminal_constraints: Mapping | None = None,
                 xf_bounds: Mapping | None = None, xf_weight: Mapping | None = None,
                 substeps: int | None = None, integration_tol: float | None = 1e-6):
        if method == "flat":
            raise ModelError("method 'flat' plans in the flat outputs' basis, which is "
                             "FlatPlanner's. Fix: FlatPlanner(sys, outputs=('x', 'y'), "
                             "tf=...), or method 'multiple-shooting' / 'collocation'.")
        self.problem = OCPProblem.create(
            sys, bounds=bounds, N=N, tf=tf, time_weight=time_weight, R=R, obstacles=obstacles,
            method=method, params=params, obstacle_margin=obstacle_margin, cost=cost,
            terminal_cost=terminal_cost, Q=Q, x_ref=x_ref, u_ref=u_ref, P_f=P_f,
            constraints=constraints, terminal_constraints=terminal_constraints,
            xf_bounds=xf_bounds, xf_weight=xf_weight)
        self._max_iter = int(max_iter)
        if tf_guess is not None and (isinstance(tf_guess, bool) or not isinstance(
                tf_guess, (int, float)) or not 0 < tf_guess < np.inf):
            raise ModelError(f"tf_guess must be a finite number of seconds > 0; got "
                             f"{tf_guess!r}. Fix: e.g. tf_guess=5.0 (CLI: --tf-guess 5).")
        self._tf_given = None if tf_guess is None else float(tf_guess)
        self._auto = substeps is None and method == "multiple-shooting"
        if substeps is not None:
            if isinstance(substeps, bool) or not isinstance(substeps, int) or not (
                    1 <= substeps <= MAX_SUBSTEPS) or method != "multiple-shooting":
                raise ModelError(f"substeps (RK4 steps per interval of multiple shooting) "
                                 f"must be an integer from 1 to {MAX_SUBSTEPS}; got "
                                 f"{substeps!r} with method {method!r}. Fix: e.g. "
                                 "substeps=4, or None to choose them from integration_tol.")
            self.problem = replace(self.problem, substeps=substeps)
        if integration_tol is not None and (isinstance(integration_tol, bool) or not
                                            isinstance(integration_tol, (int, float)) or
                                            not 0 < integration_tol < np.inf):
            raise ModelError(f"integration_tol must be a number > 0 or None; got "
                             f"{integration_tol!r}. Fix: e.g. 1e-6.")
        self._tol = integration_tol
        self._warm_solver: ca.Function | None = None
        self._last: _Attempt | None = None
        start = time.perf_counter()
        self._build()
        self.build_seconds = time.perf_counter() - start

    # ------------------------------------------------------------ building
    def _build(self) -> None:
        pb = self.problem
        sys, N = pb.system, pb.N
        n, m, npar = sys.nstates, sys.ninputs, len(sys.parameters)
        self.layout = lay = Layout(n, m, N, pb.tf is None)
        # MX with the interval maps kept as maps: building the NLP and its derivatives
        # costs about the same for any N (the cold solves run on this graph); the warm
        # re-solves use the NLP expanded to SX once (faster iterations, built on first use)
        w = ca.MX.sym("w", lay.size)
        # parameters: x0, xf, the model's parameters, and which xf entries are given
        P = ca.MX.sym("p", 3 * n + npar)
        x0p, xfp, pp, given = P[:n], P[n:2 * n], P[2 * n:2 * n + npar], P[2 * n + npar:]
        X, U, T = lay.unpack(w)
        tf = T if pb.tf is None else pb.tf
        h = tf / N
        defects, mids = interval_maps(sys, pb.method, X, U, pp, h, pb.substeps)
        g = [ca.vec(defects), X[:, 0] - x0p, X[:, N] - xfp]
        self._rows = [Rows("dynamics", 0, n * N, "eq"), Rows("x(0)", n * N, n * N + n, "eq"),
                      Rows("x(tf)", n * N + n, n * N + 2 * n, "eq")]
        pieces, named = constraint_rows(
            pb, X, U, T, pp, mids, n * N + 2 * n,
            obstacle_constraints(sys, pb.obstacles, pb.obstacle_margin))
        g += pieces
        self._rows += named
        cost = nlp_cost(pb, X, U, T, pp, given, xfp, mids, h)
        g = ca.vertcat(*g)
        # IPOPT needs a dense objective: a structurally zero one (R = 0 and a fixed tf) is
        # a feasibility problem, stored as an explicit 0
        cost = ca.densify(cost)
        self._nlp = {"x": w, "p": P, "f": cost, "g": g}
        self._check = ca.Function("check", [w, P], [g, cost])
        self._solver = self._nlpsol({}, expand=False)
        self._lbx, self._ubx = self._variable_bounds()
        self._soft = soft_states(pb)
        self._bx = (self._lbx, self._ubx)

    def _nlpsol(self, extra: dict, *, expand: bool = True) -> ca.Function:
        opts: dict[str, Any] = {"expand": expand, "print_time": False,
                "ipopt": {**_IPOPT, "max_iter": self._max_iter, **extra}}
        return ca.nlpsol("flatctl_ocp", "ipopt", self._nlp, opts)

    def _variable_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        pb, lay = self.problem, self.layout
        sys = pb.system
        lo = [np.full((k, cols), -np.inf) for k, cols in ((sys.nstates, lay.N + 1),
                                                         (sys.ninputs, lay.N))]
        hi = [-a for a in lo]
        for name, (a, b) in pb.bounds.items():
            group, names = (0, sys.state_names) if name in sys.state_names else \
                (1, sys.input_names)
            lo[group][names.index(name)], hi[group][names.index(name)] = a, b
        for name, (a, b) in pb.xf_bounds.items():       # x(tf) in a box
            i = sys.state_names.index(name)
            lo[0][i, -1], hi[0][i, -1] = max(lo[0][i, -1], a), min(hi[0][i, -1], b)
        self._box = (lo, hi)
        return lay.pack(lo[0], lo[1], _TF_MIN), lay.pack(hi[0], hi[1], np.inf)

    @property
    def warm_solver(self) -> ca.Function:
        """The same NLP with IPOPT's warm-start options (built on first use)."""
        if self._warm_solver is None:
            start = time.perf_counter()
            self._warm_solver = self._nlpsol(_WARM)
            self.build_seconds += time.perf_counter() - start
        return self._warm_solver

    # ------------------------------------------------------------ solving
    def solve(self, x0, xf, *, guess=None, warm: bool = True, u0=None,
              uf=None) -> Trajectory:
        """Solve for new boundary conditions; the NLP is not rebuilt.

        Parameters
        ----------
        x0, xf : sequence or mapping
            All states in order, or ``{name: value}`` for the states to fix.
        guess : None, "forward", "backward" or Trajectory
            None tries both driving directions (unless the bounds or a fixed boundary
            speed decide) and keeps the cheaper solution; a Trajectory is resampled.
        warm : bool
            Start from the last solution with IPOPT's warm-start options; on failure
            the cold guesses are tried. Warm re-solves stay on the last solution's branch
            (e.g. driving direction); pass ``warm=False`` for a full search.
        u0, uf : sequence or mapping, optional
            Inputs at the ends (python-control's point-to-point ``u0``, ``uf``): the held
            input of the first (last) interval, all inputs or some by name.

        Returns
        -------
        Trajectory

        Raises
        ------
        SolveError
            No attempt converged and passed the feasibility re-check (the message lists
            each attempt with IPOPT's status; ``.status`` is the best attempt's).
        ValueError, ModelError
            Bad x0/xf, or a start or goal inside an obstacle or outside the bounds.
        """
        sys = self.problem.system
        x0v, xfv = check_boundary(sys, x0, "x0"), check_boundary(sys, xf, "xf")
        problem = self.problem.with_boundary(x0v, xfv)
        p = self._parameters(x0v, xfv)
        lbg, ubg = self._constraint_bounds(x0v, xfv)
        problem = problem.with_inputs(*(self._end_values(v, w) for v, w in
                                        ((u0, "u0"), (uf, "uf"))))   # checks the bounds
        self._bx = self._input_ends(u0, uf)
        start, attempts = time.perf_counter(), []
        if warm and guess is None and self._last is not None:
            attempts.append(self._run("warm", self.warm_solver, self._last.w, p, lbg, ubg,
                                      self._last))
        if not (attempts and attempts[0].ok):
            for label, w0 in self._guesses(x0v, xfv, guess):
                attempts.append(self._run(label, self._solver, w0, p, lbg, ubg))
        if not any(a.ok for a in attempts) and guess is None and self.problem.tf is None:
            for factor in TF_SWEEP:     # a short sweep of the tf guess
                tried = [self._run(f"{label}, tf x {factor:g}", self._solver, w0, p, lbg, ubg)
                         for label, w0 in self._guesses(x0v, xfv, None, factor)]
                attempts += tried
                if any(a.ok for a in tried):
                    break
        ok = [a for a in attempts if a.ok]
        seconds = time.perf_counter() - start
        if not ok:
            raise self._failure(attempts, seconds, p, lbg, ubg)
        best = min(ok, key=lambda a: a.cost)
        self._last = best
        traj = self._trajectory(best, attempts, seconds, problem)
        error = integration_error(sys, self.problem.method, traj.states, traj.inputs[:, :-1],
                                  traj.params, traj.tf / traj.N, self.problem.substeps)
        if self._auto and self._tol is not None and error > self._tol and \
                self.problem.substeps < MAX_SUBSTEPS:
            M = substeps_for(error, self._tol, self.problem.substeps, MAX_SUBSTEPS)
            self.problem = replace(self.problem, substeps=M)
            start = time.perf_counter()
            self._warm_solver, self._last = None, None
            self._build()
            self.build_seconds += time.perf_counter() - start
            refined = self.solve(x0, xf, guess=traj, warm=False, u0=u0, uf=uf)
            refined_stats = {**refined.stats, "coarse_integration_error": error,
                             "solve_seconds": refined.stats["solve_seconds"] + seconds}
            return replace(refined, stats=refined_stats)
        return replace(traj, stats={**traj.stats, "integration_error": error,
                                    "substeps": self.problem.substeps})

    def _end_values(self, value, what: str) -> dict[str, float] | None:
        if value is None:
            return None
        names = self.problem.system.input_names
        v = check_boundary(self.problem.system, value, what, names=names)
        return {n: float(a) for n, a in zip(names, v) if not np.isnan(a)}

    def _input_ends(self, u0, uf) -> tuple[np.ndarray, np.ndarray]:
        """lbx, ubx with the first and last held inputs pinned to u0, uf (in the input
        bounds: :meth:`OCPProblem.with_inputs` checked them)."""
        lbx, ubx = self._lbx.copy(), self._ubx.copy()
        lay, sys = self.layout, self.problem.system
        n, m, N = sys.nstates, sys.ninputs, lay.N
        for value, what, k in ((u0, "u0", 0), (uf, "uf", N - 1)):
            for name, a in (self._end_values(value, what) or {}).items():
                i = n * (N + 1) + m * k + sys.input_names.index(name)
                lbx[i] = ubx[i] = a
        return lbx, ubx

    def _constraint_bounds(self, x0v, xfv) -> tuple[np.ndarray, np.ndarray]:
        """lbg, ubg: dynamics and the given boundary values exact (free and soft final
        states open), named constraints by kind."""
        size = self._rows[-1].stop
        lbg, ubg = np.zeros(size), np.zeros(size)
        open0 = np.isnan(x0v)
        openf = np.isnan(xfv) | self._soft
        for rows, opened in ((self._rows[1], open0), (self._rows[2], openf)):
            lbg[rows.start:rows.stop] = np.where(opened, -np.inf, 0.0)
            ubg[rows.start:rows.stop] = np.where(opened, np.inf, 0.0)
        for r in self._rows[3:]:
            if r.kind == "le":
                lbg[r.start:r.stop] = -np.inf
            for row, opened in ((r.start, open0), (r.last, openf)):
                if r.states and not np.any(opened[list(r.states)]):
                    lbg[row], ubg[row] = -np.inf, np.inf    # a constant, checked before
        return lbg, ubg

    def _parameters(self, x0v, xfv) -> np.ndarray:
        return np.concatenate([np.nan_to_num(x0v), np.nan_to_num(xfv),
                               list(self.problem.params.values()),
                               (~np.isnan(xfv)).astype(float)])

    def _speed_bounds(self) -> tuple[float, float]:
        st, sys = planar_structure(self.problem.system), self.problem.system
        if st is None:
            return (-np.inf, np.inf)
        kind, idx = st.speed
        name = (sys.input_names if kind == "input" else sys.state_names)[idx]
        return self.problem.bounds.get(name, (-np.inf, np.inf))

    def _guesses(self, x0v, xfv, guess, factor: float = 1.0):
        """(label, w0) pairs of initial guesses (free tf: the tf guess times ``factor``)."""
        pb, lay = self.problem, self.layout
        if isinstance(guess, Trajectory):
            if guess.system.state_names != pb.system.state_names:
                raise ModelError(f"The guess is a trajectory of {guess.system.name!r}, not of "
                                 f"{pb.system.name!r}. Fix: pass a trajectory of this system.")
            grid = np.linspace(0.0, guess.tf, lay.N + 1)
            X, U = guess.at(grid)
            return [("guess", lay.pack(X, U[:, :-1], guess.tf))]
        choices = {None: None, "forward": (1,), "backward": (-1,)}
        if not isinstance(guess, (str, type(None))) or guess not in choices:
            raise ModelError(f"guess must be None, 'forward', 'backward' or a Trajectory; got "
                             f"{guess!r}.")
        lo_v, hi_v = self._speed_bounds()
        dirs = choices[guess] or guess_directions(pb.system, x0v, xfv, (lo_v, hi_v))
        out = []
        for d in dirs:
            tf = pb.tf or factor * (self._tf_given or self._tf_guess(
                x0v, xfv, hi_v if d > 0 else -lo_v))
            X, U = straight_line_guess(pb.system, lay.N, x0v, xfv, tf, d, *self._box)
            out.append(("forward" if d > 0 else "backward", lay.pack(X, U, tf)))
        return out

    def _tf_guess(self, x0v, xfv, speed_max: float) -> float:
        """The model's own time scale for the move (see ``tf_guess`` of the class), >= 1:
        a planar vehicle's distance over 80 % of its speed limit (1 m/s unbounded), each
        integrator chain's rest-to-rest time-optimal bound under its input's limit, and
        each rate-bounded state's distance over 80 % of its rate bound."""
        sys, bounds = self.problem.system, self.problem.bounds
        names = sys.state_names
        a, b = fill_ends(x0v, xfv)
        times = [1.0]
        if {"x", "y"} <= set(names):
            ends = [v[[names.index("x"), names.index("y")]] for v in (a, b)]
            speed = 0.8 * speed_max if np.isfinite(speed_max) and speed_max > 0 else 1.0
            times.append(float(np.hypot(*(ends[1] - ends[0]))) / speed)
        rate = dict(integrator_states(sys))          # x_i' = x_j
        for i, j in rate.items():
            lo, hi = bounds.get(names[j], (-np.inf, np.inf))
            limit = hi if b[i] >= a[i] else -lo
            if np.isfinite(limit) and limit > 0:
                times.append(abs(b[i] - a[i]) / (0.8 * limit))
        driven = {i: k for k, i in integrator_inputs(sys)}   # x_i' = u_k
        for head in range(sys.nstates):
            order, tail = 1, head
            while tail in rate and order < len(_CHAIN_CONSTANTS):
                tail, order = rate[tail], order + 1
            if tail not in driven:
                continue
            lo, hi = bounds.get(sys.input_names[driven[tail]], (-np.inf, np.inf))
            limit = min(abs(lo), abs(hi))
            if np.isfinite(limit) and limit > 0:
                times.append((_CHAIN_CONSTANTS[order - 1] * abs(b[head] - a[head]) / limit)
                             ** (1.0 / order))
        return max(times)

    def _run(self, label, solver, w0, p, lbg, ubg, warm: _Attempt | None = None) -> _Attempt:
        args = {"x0": w0, "p": p, "lbx": self._bx[0], "ubx": self._bx[1], "lbg": lbg,
                "ubg": ubg}
        if warm is not None:
            args.update(lam_x0=warm.lam_x, lam_g0=warm.lam_g)
        start = time.perf_counter()
        sol = solver(**args)
        seconds = time.perf_counter() - start
        stats = solver.stats()
        w = np.array(sol["x"], dtype=float).ravel()
        violation = self._violation(w, p, lbg, ubg)
        status = str(stats.get("return_status", "unknown"))
        ok = status in ACCEPTED_STATUS and violation <= FEASIBILITY_TOL
        return _Attempt(label, status, int(stats.get("iter_count", -1)), seconds, w,
                        float(sol["f"]), violation, ok, np.array(sol["lam_x"]).ravel(),
                        np.array(sol["lam_g"]).ravel())

    def _violation(self, w, p, lbg, ubg) -> float:
        """Largest violation of any constraint or bound at ``w``, re-evaluated here."""
        if not np.all(np.isfinite(w)):
            return np.inf
        g, _ = self._check(w, p)
        g = np.array(g, dtype=float).ravel()
        parts = [lbg - g, g - ubg, self._bx[0] - w, w - self._bx[1]]
        worst = max(float(np.max(np.maximum(a, 0.0), initial=0.0)) for a in parts)
        return worst if np.all(np.isfinite(g)) else np.inf

    def constraint_report(self, w, p, lbg, ubg, tol: float = FEASIBILITY_TOL) -> dict:
        """``{"violated": {name: by}, "active": [names]}`` at the decision vector ``w``:
        the named constraints (and the dynamics, x(0), x(tf), bounds by variable) that
        are violated by more than ``tol`` or hold with equality within ``tol``
        (inequalities only; equalities are active by definition and left out)."""
        violated, active = {}, []
        if not np.all(np.isfinite(w)):
            return {"violated": {"iterate": float("inf")}, "active": []}
        g = np.array(self._check(w, p)[0], dtype=float).ravel()
        for r in self._rows:
            sl = slice(r.start, r.stop)
            worst = float(np.max(np.maximum(np.maximum(lbg[sl] - g[sl], g[sl] - ubg[sl]),
                                            0.0), initial=0.0))
            if worst > tol:
                violated[r.name] = worst
            elif r.kind == "le" and np.any(g[sl] > ubg[sl] - tol):
                active.append(r.name)
        X, U, _ = self.layout.unpack(w)
        sys, (lo, hi) = self.problem.system, self._box
        for group, (names, V) in enumerate(((sys.state_names, X), (sys.input_names, U))):
            for i, name in enumerate(names):
                below, above = lo[group][i] - V[i], V[i] - hi[group][i]
                worst = float(np.max(np.maximum(np.maximum(below, above), 0.0)))
                if worst > tol:
                    violated[f"bound {name}"] = worst
                elif np.any(np.abs(below) <= tol) or np.any(np.abs(above) <= tol):
                    active.append(f"bound {name}")
        return {"violated": violated, "active": active}

    def _failure(self, attempts: list[_Attempt], seconds: float, p, lbg, ubg) -> SolveError:
        best = min(attempts, key=lambda a: (a.violation, a.cost))
        lines = [f"{a.label}: IPOPT {a.status} after {a.iterations} iterations, max "
                 f"violation {a.violation:.3g}" for a in attempts]
        report = self.constraint_report(best.w, p, lbg, ubg)
        named = ("; at the best iterate (" + best.label + ") violated: "
                 + (", ".join(f"{k} (by {v:.3g})" for k, v in report["violated"].items())
                    or "none") + "; active: " + (", ".join(report["active"]) or "none"))
        pb = self.problem
        tf = "free" if pb.tf is None else f"{pb.tf:g} s"
        return SolveError(
            f"No feasible trajectory for {pb.system.name!r} (tf {tf}, N = {pb.N}, "
            f"{pb.method}); attempts: " + "; ".join(lines) + named + f". Accepted: status in "
            f"{ACCEPTED_STATUS} and violation <= {FEASIBILITY_TOL}. Fix: "
            + ("a final time guess (tf_guess=..., CLI --tf-guess S), a fixed final time "
               "(tf=..., CLI --tf S), a larger time weight (time_weight=..., CLI "
               "--time-weight W), or looser bounds" if pb.tf is None else
               "a longer fixed final time (tf=..., CLI --tf S), a free final time "
               "(tf=None, CLI: without --tf), or looser bounds")
            + (", or obstacles moved" if pb.obstacles else "")
            + (", or the named constraints loosened" if pb.constraints else "") + ".",
            status=best.status,
            stats={"attempts": [_attempt_stats(a) for a in attempts],
                   "violated": report["violated"], "active": report["active"],
                   "solve_seconds": seconds, "build_seconds": self.build_seconds})

    def _trajectory(self, best: _Attempt, attempts, seconds, problem) -> Trajectory:
        pb, lay = self.problem, self.layout
        X, U, T = lay.unpack(best.w)
        tf = float(T) if pb.tf is None else pb.tf
        lo, hi = self._box
        U = np.clip(U, lo[1], hi[1])
        stats = {"status": best.status, "iterations": best.iterations,
                 "solve_seconds": seconds, "build_seconds": self.build_seconds,
                 "attempt": best.label, "max_violation": best.violation,
                 "attempts": tuple(_attempt_stats(a) for a in attempts)}
        return Trajectory(pb.system, np.linspace(0.0, tf, pb.N + 1), X,
                          np.hstack([U, U[:, -1:]]), cost=best.cost, stats=stats,
                          problem=problem, params=np.array(list(pb.params.values())),
                          substeps=pb.substeps, interpolation="discrete" if
                          pb.system.is_discrete else INTERPOLATION[pb.method])


def _attempt_stats(a: _Attempt) -> dict:
    return {"guess": a.label, "status": a.status, "iterations": a.iterations,
            "seconds": a.seconds, "cost": a.cost, "max_violation": a.violation,
            "accepted": a.ok}


def plan(sys: System, x0, xf, *, bounds: Mapping | None = None, N: int = 50,
         tf: float | None = None, time_weight: float = 1.0, R=None,
         obstacles: Sequence = (), method: str = "multiple-shooting", guess=None,
         params: Mapping | None = None, obstacle_margin: float = 0.01,
         tf_guess: float | None = None, u0=None, uf=None, **objectives) -> Trajectory:
    """Plan an open-loop reference from x0 to xf: build a :class:`Planner` and solve.

    See :class:`Planner` for the parameters (``objectives``: ``cost``,
    ``terminal_cost``, ``Q``, ``x_ref``, ``u_ref``, ``P_f``, ``constraints``,
    ``terminal_constraints``, ``xf_bounds``, ``xf_weight``) and :meth:`Planner.solve` for
    ``guess``, ``u0`` and ``uf``.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> traj = plan(unicycle(), [0, 0, 0], {"x": 1.0, "y": 0.0}, N=10,
    ...             bounds={"v": (-0.5, 0.5)})
    >>> round(traj.tf, 3), traj.states.shape
    (2.0, (3, 11))
    """
    planner = Planner(sys, bounds=bounds, N=N, tf=tf, time_weight=time_weight, R=R,
                      obstacles=obstacles, method=method, params=params,
                      obstacle_margin=obstacle_margin, tf_guess=tf_guess, **objectives)
    return planner.solve(x0, xf, guess=guess, u0=u0, uf=uf)

