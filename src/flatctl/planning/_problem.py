"""The validated description of an optimal control problem (section 3.1, step 1).

:class:`OCPProblem` is what a :class:`~flatctl.planning.Trajectory` keeps as
``problem``: the system, bounds by name, N, the transcription, tf (fixed or free), the
cost weights, disc obstacles, parameter values and the boundary conditions x0/xf (all
states or a subset by name). :meth:`OCPProblem.create` checks every value and names the
fix; :func:`check_boundary` turns x0/xf into state-length arrays with NaN where free.
"""

from __future__ import annotations

import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
import sympy as sp

from ..errors import InputError, ModelError
from ..symbolic import (
    Constraint,
    System,
    build_cost,
    check_parameter_sign,
    check_weight,
    endpoint_violation,
    named_constraints,
    plain_number,
    quadratic_cost,
    short,
    terminal_weight,
)
from ._transcription import METHODS

__all__ = ["OCPProblem", "check_boundary"]


# ---------------------------------------------------------------- validation
def _number(value, what: str) -> float:
    value = plain_number(value)   # ModelFile.params gives exact values
    if isinstance(value, bool) or not isinstance(value, (int, float, np.number)):
        raise InputError(
            f"{what} must be a number; got {type(value).__name__} {value!r}. Fix: give a "
            "float, e.g. 1.0.")
    return float(value)


def _finite(value, what: str, fix: str) -> float:
    v = _number(value, what)
    if not np.isfinite(v):
        raise InputError(f"{what} must be finite; got {v!r}. Fix: {fix}.")
    return v


def _check_bounds(sys: System, bounds) -> dict[str, tuple[float, float]]:
    if bounds is None:
        return {}
    if not isinstance(bounds, Mapping):
        raise ModelError(f"bounds must be a mapping name -> (lo, hi); got "
                         f"{type(bounds).__name__}. Fix: e.g. {{'v': (-0.5, 0.5)}}.")
    known = (*sys.state_names, *sys.input_names)
    out = {}
    for name, pair in bounds.items():
        if name not in known:
            raise ModelError(f"bounds name {name!r}, which is not a state or input of "
                             f"{sys.name!r}; states {list(sys.state_names)}, inputs "
                             f"{list(sys.input_names)}. Fix: use one of those names.")
        if isinstance(pair, (str, bytes)) or not isinstance(pair, Sequence) or len(pair) != 2:
            raise InputError(f"bounds[{name!r}] must be a pair (lo, hi); got {pair!r}. Fix: "
                             "e.g. (-0.5, 0.5); use None for an open side.")
        lo, hi = (-np.inf if pair[0] is None else _number(pair[0], f"bounds[{name!r}] lo"),
                  np.inf if pair[1] is None else _number(pair[1], f"bounds[{name!r}] hi"))
        if np.isnan(lo) or np.isnan(hi) or lo == np.inf or hi == -np.inf:
            raise InputError(f"bounds[{name!r}] = {pair!r} is not a usable interval. Fix: "
                             "finite numbers, or None / -inf / inf for an open side.")
        if lo > hi:
            raise InputError(f"bounds[{name!r}] = ({lo}, {hi}) has lo > hi. Fix: swap them: "
                             f"({hi}, {lo}).")
        out[name] = (lo, hi)
    return out


def _check_R(R, m: int) -> np.ndarray:
    return np.eye(m) if R is None else check_weight(R, m, "R")


def _check_obstacles(sys: System, obstacles) -> tuple[tuple[float, float, float], ...]:
    obstacles = tuple(obstacles or ())
    if obstacles and not {"x", "y"} <= set(sys.state_names):
        raise ModelError(f"Disc obstacles act on the states (x, y), which {sys.name!r} lacks "
                         f"(states {list(sys.state_names)}). Fix: drop the obstacles.")
    out = []
    for ob in obstacles:
        if isinstance(ob, (str, bytes)) or not isinstance(ob, Sequence) or len(ob) != 3:
            raise InputError(f"An obstacle is a disc (cx, cy, r); got {ob!r}.")
        cx, cy, r = (_finite(v, f"obstacle {ob!r}", "give finite cx, cy, r") for v in ob)
        if r <= 0:
            raise InputError(f"Obstacle {ob!r} has radius r = {r} <= 0. Fix: give r > 0.")
        out.append((cx, cy, r))
    return tuple(out)


def _check_params(sys: System, params) -> dict[str, float]:
    """Every parameter's value: ``params`` over the system's own known values (a model
    file's ``[parameters]``)."""
    params = {**dict(sys.values), **dict(params or {})}
    unknown = sorted(set(params) - set(sys.parameter_names))
    missing = [p for p in sys.parameter_names if p not in params]
    if unknown or missing:
        raise ModelError(f"params of {sys.name!r}: unknown {unknown}, missing {missing}; "
                         f"parameters {list(sys.parameter_names)}. Fix: params={{name: "
                         "value}} for each parameter.")
    values = {p: _finite(params[p], f"params[{p!r}]", "give a finite value")
              for p in sys.parameter_names}
    for p, v in values.items():
        check_parameter_sign(sys, p, v, f"params[{p!r}]")
    return values


def _costs(sys, cost, terminal_cost, Q, R, x_ref, u_ref):
    """(L, phi): the written costs or the quadratic shorthand's running cost; L None is
    the default integral of u'Ru (R alone keeps that default)."""
    quadratic = Q is not None or x_ref is not None or u_ref is not None
    if cost is not None and R is not None:
        raise ModelError("R weighs the default running cost u'Ru; with cost= given it would "
                         "be ignored. Fix: write the input terms into cost, or drop R.")
    if cost is not None and quadratic:
        raise ModelError("give the running cost as cost= or as the quadratic shorthand (Q, "
                         "x_ref, u_ref, R), not both. Fix: write the quadratic terms into "
                         "cost, or drop cost.")
    L, phi = build_cost(sys, cost, terminal_cost)
    if quadratic:
        L = quadratic_cost(sys, Q=Q, R=R, x_ref=x_ref, u_ref=u_ref)
    return L, phi


def _check_soft(sys: System, weights) -> dict[str, float]:
    """``{state: weight > 0}``: final states reached softly (the weight times the squared
    miss joins the terminal cost) instead of exactly."""
    out = {}
    for name, w in dict(weights or {}).items():
        if name not in sys.state_names:
            raise ModelError(f"xf_weight names {name!r}, not a state of {sys.name!r} "
                             f"{list(sys.state_names)}. Fix: weight final states only.")
        value = _finite(w, f"xf_weight[{name!r}]", "give a weight > 0")
        if value <= 0:
            raise InputError(f"xf_weight[{name!r}] must be > 0; got {w!r}.")
        out[name] = value
    return out


def check_boundary(sys: System, value, which: str, *,
                   names: tuple[str, ...] | None = None) -> np.ndarray:
    """x0/xf as a state-length array, NaN where the state is left free (``names``: of
    other quantities, e.g. the inputs for u0/uf)."""
    kind = "state" if names is None else "input"
    names = sys.state_names if names is None else names
    out = np.full(len(names), np.nan)
    if isinstance(value, Mapping):
        for name, v in value.items():
            if name not in names:
                raise ModelError(f"{which} names {name!r}, which is not a {kind} of "
                                 f"{sys.name!r}; {kind}s {list(names)}.")
            out[names.index(name)] = _finite(v, f"{which}[{name!r}]", "give a finite value")
        return out
    arr = np.array(value, dtype=object).ravel() if not np.isscalar(value) else None
    if arr is None or arr.size != len(names):
        raise InputError(f"{which} must give all {len(names)} {kind}s {list(names)} (or be a "
                         f"mapping name -> value for a subset); got {value!r}.")
    return np.array([_finite(v, f"{which}[{n!r}]", "give a finite value")
                     for n, v in zip(names, arr)])


# ---------------------------------------------------------------- the problem
def _check_scalars(N, tf, time_weight, method, margin) -> tuple:
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 2:
        raise InputError(f"N (number of intervals) must be an integer >= 2; got {N!r}. Fix: "
                         "e.g. N=50.")
    if tf is not None and (_finite(tf, "tf", "give tf > 0 or None (free)") <= 0):
        raise InputError(f"tf must be > 0 (or None for a free final time); got {tf!r}.")
    weight = _finite(time_weight, "time_weight", "give a weight >= 0")
    if weight < 0 or (tf is None and weight == 0):
        raise InputError(f"time_weight must be >= 0, and > 0 when tf is free (otherwise the "
                         f"cost falls as tf grows without end); got {time_weight!r}.")
    if method not in (*METHODS, "flat"):      # "flat": FlatPlanner's own problems
        raise InputError(f"method must be one of {METHODS}; got {method!r}.")
    margin = _finite(margin, "obstacle_margin", "give a margin >= 0")
    if margin < 0:
        raise InputError(f"obstacle_margin must be >= 0; got {margin!r}.")
    return int(N), None if tf is None else float(tf), weight, margin


def _discrete_horizon(sys: System, N, tf, method: str, obstacles) -> float:
    """A discrete model's horizon is N steps of its sample time: tf = N dt, fixed."""
    if method != "multiple-shooting":
        raise ModelError(f"{sys.name!r} is a discrete-time model: its steps x[k+1] = f(x[k], "
                         f"u[k]) are the transcription; method {method!r} (a collocation of "
                         "dx/dt) does not apply. Fix: the default method.")
    if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 2:
        return tf       # _check_scalars names it
    horizon = N * float(sys.dt or 0.0)       # set (> 0) on every discrete model
    if tf is not None and abs(float(tf) - horizon) > 1e-9 * horizon:
        raise InputError(f"tf = {tf!r} s, but {sys.name!r} is a discrete-time model: its "
                         f"horizon is N steps of dt = {sys.dt:g} s, N = {N}: tf = {horizon:g}. "
                         f"Fix: N = {float(tf) * N / horizon:g} steps (an integer), or leave tf "
                         "out.")
    return horizon


@dataclass(frozen=True, eq=False, repr=False)
class OCPProblem:
    """The description of an optimal control problem, as a Trajectory keeps it.

    Build it with :meth:`create` (which validates). ``x0``/``xf`` are
    ``{state: value}`` of the fixed boundary conditions (None in a planner's template
    before a solve); ``tf`` is None when free.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> pb = OCPProblem.create(unicycle(), bounds={"v": (-0.5, 0.5)}, N=20)
    >>> pb.tf is None, pb.R.tolist()
    (True, [[1.0, 0.0], [0.0, 1.0]])
    """

    system: System
    N: int
    method: str
    bounds: Mapping[str, tuple[float, float]]
    tf: float | None
    time_weight: float
    R: np.ndarray
    obstacles: tuple[tuple[float, float, float], ...]
    obstacle_margin: float
    params: Mapping[str, float] = field(default_factory=dict)
    x0: Mapping[str, float] | None = None
    xf: Mapping[str, float] | None = None
    #: the running cost L(x, u, t) and terminal cost phi(x(tf), tf); None: the default
    #: integral of u'Ru (L) and none (phi)
    cost: sp.Expr | None = None
    terminal_cost: sp.Expr | None = None
    #: named path and terminal constraints (the disc obstacles among them)
    constraints: tuple[Constraint, ...] = ()
    #: final states kept in a box {state: (lo, hi)}, and softened {state: weight}
    xf_bounds: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    xf_weight: Mapping[str, float] = field(default_factory=dict)
    #: the weight of the miss x(tf) - xf in the terminal cost, or None
    P_f: np.ndarray | None = None
    #: RK4 steps per interval of multiple shooting
    substeps: int = 1
    #: the held inputs of the first and last interval, by name (None: free)
    u0: Mapping[str, float] | None = None
    uf: Mapping[str, float] | None = None

    def __post_init__(self):
        R = np.array(self.R, dtype=float)
        R.setflags(write=False)
        object.__setattr__(self, "R", R)
        for name in ("bounds", "params", "x0", "xf", "xf_bounds", "xf_weight", "u0", "uf"):
            value = getattr(self, name)
            if value is not None:
                object.__setattr__(self, name, types.MappingProxyType(dict(value)))

    @classmethod
    def create(cls, sys: System, *, bounds: Mapping | None = None, N: int = 50,
               tf: float | None = None, time_weight: float = 1.0, R=None,
               obstacles: Sequence = (), method: str = "multiple-shooting",
               params: Mapping | None = None, obstacle_margin: float = 0.01,
               cost=None, terminal_cost=None, Q=None, x_ref=None, u_ref=None, P_f=None,
               constraints: Mapping | None = None,
               terminal_constraints: Mapping | None = None,
               xf_bounds: Mapping | None = None,
               xf_weight: Mapping | None = None) -> OCPProblem:
        """Validate every value (see :class:`flatctl.planning.Planner` for their meaning).

        Raises
        ------
        ModelError
            Not a System, a System without inputs, unknown names in bounds/params,
            obstacles without (x, y).
        ValueError
            lo > hi, N < 2, tf <= 0, non-finite values, radius <= 0, bad R or method.
        """
        if not isinstance(sys, System):
            raise ModelError(f"plan() needs a flatctl System; got {type(sys).__name__}. Fix: "
                             "flatctl.builtin('unicycle') or a model file.")
        if sys.ninputs == 0:
            raise ModelError(f"{sys.name!r} has no inputs: there is nothing to plan (its "
                             "motion from x0 is fixed by its dynamics). Fix: plan a model "
                             "with inputs, or simulate this one.")
        if sys.is_discrete:
            tf = _discrete_horizon(sys, N, tf, method, obstacles)
        N, tf, weight, margin = _check_scalars(N, tf, time_weight, method, obstacle_margin)
        L, phi = _costs(sys, cost, terminal_cost, Q, R, x_ref, u_ref)
        named = (*named_constraints(sys, constraints, "path"),
                 *named_constraints(sys, terminal_constraints, "terminal"))
        if len({c.name for c in named}) != len(named):
            raise ModelError("constraint names must be distinct across the path and terminal "
                             "constraints. Fix: rename one.")
        final_box = _check_bounds(sys, xf_bounds)
        if set(final_box) - set(sys.state_names):
            raise ModelError(f"xf_bounds bound final states only; got {sorted(final_box)}.")
        soft = _check_soft(sys, xf_weight)
        return cls(sys, N, method, _check_bounds(sys, bounds), tf, weight,
                   _check_R(R, sys.ninputs), _check_obstacles(sys, obstacles), margin,
                   _check_params(sys, params), cost=L, terminal_cost=phi, constraints=named,
                   xf_bounds=final_box, xf_weight=soft, P_f=terminal_weight(sys, P_f))

    def with_boundary(self, x0v: np.ndarray, xfv: np.ndarray) -> OCPProblem:
        """This problem with boundary conditions (arrays from :func:`check_boundary`),
        after checking them against the state bounds and the obstacles."""
        soft = self.P_f is not None or bool(self.xf_weight)
        target = xfv.copy()
        if soft:        # a soft goal is a target, not a point the path must reach
            names = self.system.state_names
            target[[self.P_f is not None or n in self.xf_weight for n in names]] = np.nan
        for which, v in (("x0", x0v), ("xf", target)):
            self._check_endpoint(which, v)
        names = self.system.state_names
        fixed = lambda v: {n: float(a) for n, a in zip(names, v) if not np.isnan(a)}
        return replace(self, x0=fixed(x0v), xf=fixed(xfv))

    def with_inputs(self, u0: Mapping | None, uf: Mapping | None) -> OCPProblem:
        """This problem with the inputs at the ends (by name, or None), after checking
        them against the input bounds."""
        for what, given in (("u0", u0), ("uf", uf)):
            for name, a in (given or {}).items():
                lo, hi = self.bounds.get(name, (-np.inf, np.inf))
                if not lo <= a <= hi:
                    raise InputError(f"{what}[{name!r}] = {a} lies outside its bounds "
                                     f"({lo}, {hi}). Fix: change {what} or the bounds.")
        return replace(self, u0=u0, uf=uf)

    def _check_endpoint(self, which: str, v: np.ndarray) -> None:
        names = self.system.state_names
        for name, (lo, hi) in self.bounds.items():
            k = names.index(name) if name in names else None
            if k is not None and not np.isnan(v[k]) and not lo <= v[k] <= hi:
                raise InputError(f"{which}[{name!r}] = {v[k]} lies outside its bounds "
                                 f"({lo}, {hi}). Fix: change {which} or the bounds.")
        point = {n: float(a) for n, a in zip(names, v) if not np.isnan(a)}
        for c in self.constraints:
            if c.where == "terminal" and which == "x0":
                continue
            bad = endpoint_violation(self.system, c, point, self.params)
            if bad is not None:
                where = "start x0" if which == "x0" else "goal xf"
                raise InputError(f"The {where} violates the {c.where} constraint "
                                 f"{c.name!r} ({c.text}) by {bad:.3g}. Fix: change {which} "
                                 "or the constraint.")
        if not self.obstacles:
            return
        px, py = v[names.index("x")], v[names.index("y")]
        where = "start" if which == "x0" else "goal"
        for cx, cy, r in self.obstacles:
            if np.hypot(px - cx, py - cy) < r + self.obstacle_margin:
                raise InputError(f"The {where} (x, y) = ({px}, {py}) lies inside the obstacle "
                                 f"(cx, cy, r) = ({cx}, {cy}, {r}) or its margin "
                                 f"{self.obstacle_margin}. Fix: move the {where} or the "
                                 "obstacle.")

    def __repr__(self) -> str:
        tf = "free" if self.tf is None else f"{self.tf:g} s"
        ends = lambda v: "free" if v is None else "(" + short(", ".join(
            f"{k}={val:g}" for k, val in v.items())) + ")"
        return (f"OCPProblem({short(self.system.name, 40)!r}, {self.method}, N={self.N}, "
                f"tf {tf}, bounds on ({short(', '.join(self.bounds), 40)}), "
                f"{len(self.obstacles)} obstacle(s), x0 {ends(self.x0)}, xf {ends(self.xf)})")

    def to_json(self) -> dict:
        """A plain dict (open bounds as None)."""
        clean = lambda v: None if not np.isfinite(v) else float(v)
        return {
            "system": self.system.name, "N": self.N, "method": self.method,
            "substeps": self.substeps,
            "bounds": {k: [clean(lo), clean(hi)] for k, (lo, hi) in self.bounds.items()},
            "tf": self.tf, "free_tf": self.tf is None, "time_weight": self.time_weight,
            "R": self.R.tolist(), "obstacles": [list(o) for o in self.obstacles],
            "obstacle_margin": self.obstacle_margin, "params": dict(self.params),
            "cost": None if self.cost is None else str(self.cost),
            "terminal_cost": None if self.terminal_cost is None else str(self.terminal_cost),
            "constraints": [c.to_json() for c in self.constraints],
            "xf_bounds": {k: [float(a), float(b)] for k, (a, b) in self.xf_bounds.items()},
            "xf_weight": dict(self.xf_weight),
            "P_f": None if self.P_f is None else self.P_f.tolist(),
            "x0": None if self.x0 is None else dict(self.x0),
            "xf": None if self.xf is None else dict(self.xf),
            "u0": None if self.u0 is None else dict(self.u0),
            "uf": None if self.uf is None else dict(self.uf),
        }
