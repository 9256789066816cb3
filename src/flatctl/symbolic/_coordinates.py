"""Changes of coordinates: derive new dynamics by the chain rule.

- :func:`change_coordinates` — z = phi(x) with a left inverse x = psi(z): z' = Dphi(x) f(x, u)
  evaluated at x = psi(z), then simplified.
- :func:`polar_coordinates` — (3.8) rho = sqrt(x^2 + y^2), alpha = atan2(y, x) - theta + pi,
  delta = alpha + theta, which turns the unicycle (3.7) into (3.9):
  rho' = -v cos(alpha), alpha' = v sin(alpha)/rho - omega, delta' = v sin(alpha)/rho.
- :func:`goal_frame` — the pose problem for a goal (x_g, y_g, theta_g) is the same
  problem in the goal frame: position rotated by R(theta_g)^T, heading theta - theta_g.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import sympy as sp

from ..errors import ModelError
from ._system import System, key_name

__all__ = ["change_coordinates", "polar_coordinates", "goal_frame", "goal_frame_map"]

#: Largest |psi(phi(x)) - x| accepted at the random check points. The maps are
#: evaluated in double precision on O(1) values, so 1e-9 leaves ~7 digits of margin.
INVERSE_TOLERANCE = 1e-9


def _named(sys: System, mapping: Mapping, keys: Sequence[sp.Symbol], what: str,
           symbols: Mapping[str, sp.Symbol]) -> dict[sp.Symbol, sp.Expr]:
    names = {k.name: k for k in keys}
    out = {}
    for key, value in mapping.items():
        kn = key_name(key)
        if kn not in names:
            raise ModelError(f"The {what} map names {kn!r}, which is not one of "
                             f"{sorted(names)}.")
        out[names[kn]] = System._canonical(symbols, set(symbols.values()), value,
                                           f"{what} map entry {kn!r} for {sys.name!r}")
    missing = [n for n in names if names[n] not in out]
    if missing:
        raise ModelError(f"The {what} map misses {missing}; it needs one expression for each "
                         f"of {sorted(names)}.")
    return {k: out[k] for k in keys}


def _check_inverse(sys, forward, inverse, seed: int, points: int) -> list[str]:
    """psi(phi(x)) == x, symbolically where sympy can and numerically always."""
    notes = []
    composed = {x: inverse[x].xreplace(forward) for x in sys.states}
    for x in sys.states:
        if sp.simplify(composed[x] - x) == 0:
            notes.append(f"inverse checked symbolically for {x.name}")
    rng = np.random.default_rng(seed)
    args = (*sys.states, *sys.parameters)
    funcs = sp.lambdify(args, [composed[x] for x in sys.states], "numpy")
    for _ in range(points):
        vals = [rng.uniform(0.5, 2.0) if (s.is_positive or s.is_nonnegative) else
                rng.uniform(-2.0, 2.0) for s in args]
        got = np.array(funcs(*vals), dtype=float)
        err = np.abs(got - np.array(vals[:sys.nstates]))
        if not np.all(np.isfinite(got)) or err.max() > INVERSE_TOLERANCE:
            i = int(np.nanargmax(np.where(np.isfinite(err), err, np.inf)))
            at = {s.name: round(float(v), 6) for s, v in zip(args, vals)}
            raise ModelError(f"The inverse map does not invert the forward map for "
                             f"{sys.name!r}: at {at} psi(phi(x)) gives {sys.states[i].name} = "
                             f"{got[i]:.6g} instead of {vals[i]:.6g}. Fix: correct the inverse "
                             "so that substituting the forward map into it returns the states.")
    notes.append(f"inverse checked numerically at {points} random points "
                 f"(max error <= {INVERSE_TOLERANCE:g})")
    return notes


def change_coordinates(
    sys: System,
    new_states: Sequence[str | sp.Symbol],
    forward: Mapping[str | sp.Symbol, object],
    inverse: Mapping[str | sp.Symbol, object],
    *,
    name: str | None = None,
    positive: Sequence[str] = (),
    nonnegative: Sequence[str] = (),
    check_points: int = 25,
    seed: int = 0,
) -> System:
    """Express ``sys`` in new states z = phi(x), deriving z' by the chain rule (a
    discrete model: z[k+1] = phi(f(psi(z), u))).

    Parameters
    ----------
    sys : System
        The system in the old states x.
    new_states : sequence of str or Symbol
        Names of z, one per old state.
    forward : mapping
        ``{new state: phi_i(x)}`` in old states and parameters.
    inverse : mapping
        ``{old state: psi_j(z)}`` in new states and parameters, with psi(phi(x)) = x.
    name : str, optional
        Name of the new system (default ``sys.name + "-transformed"``).
    positive, nonnegative : sequence of str
        Assumptions on new states (e.g. a radius is nonnegative); they let sympy
        simplify sqrt(rho**2) to rho.
    check_points, seed : int
        Random points for the numeric inverse check.

    Returns
    -------
    System
        z' = Dphi(x) f(x, u, p) at x = psi(z), simplified; its ``notes`` say how.

    Raises
    ------
    ModelError
        Bad names, missing map entries, or an inverse that does not invert.

    Examples
    --------
    >>> import sympy as sp
    >>> from flatctl import System, change_coordinates
    >>> x, u = sp.symbols("x u")
    >>> sys = System.create("lin", ["x"], ["u"], {x: u})
    >>> z = sp.Symbol("z")
    >>> change_coordinates(sys, ["z"], {"z": 2*x}, {"x": z/2}).f[0]
    2*u
    """
    if len(new_states) != sys.nstates:
        raise ModelError(f"{sys.name!r} has {sys.nstates} states but {len(new_states)} new "
                         f"states were given ({list(new_states)}). Fix: one new state each.")
    name = name or f"{sys.name}-transformed"
    new = System.create(name, new_states, sys.inputs, [0] * sys.nstates, sys.parameters,
                        positive=positive, nonnegative=nonnegative)
    clash = set(new.state_names) & set(sys.state_names)
    if clash:
        raise ModelError(f"New state names {sorted(clash)} repeat old ones of {sys.name!r}; "
                         "the maps would be ambiguous. Fix: use distinct names.")
    old_syms = {s.name: s for s in (*sys.states, *sys.parameters)}
    new_syms = {s.name: s for s in (*new.states, *new.parameters)}
    phi = _named(sys, forward, new.states, "forward", old_syms)
    psi = _named(sys, inverse, sys.states, "inverse", new_syms)
    notes = _check_inverse(sys, phi, psi, seed, check_points)
    if sys.is_discrete:     # z[k+1] = phi(f(psi(z), u)): no derivative needed
        step = dict(zip(sys.states, sys.f))
        raw = sp.Matrix([phi[z].xreplace(step) for z in new.states])
        notes.append("update derived as z[k+1] = phi(f(x, u)) at x = psi(z)")
    else:
        raw = sp.Matrix([phi[z] for z in new.states]).jacobian(sys.states) * sys.f
        notes.append("dynamics derived by the chain rule z' = Dphi(x) f(x, u) at x = psi(z)")
    rows = [sp.simplify(sp.trigsimp(sp.simplify(e.xreplace(psi)))) for e in raw]
    kept = set(sys.input_names) | set(sys.parameter_names)  # the new states have none
    return System(name, new.states, new.inputs, new.parameters, sp.ImmutableMatrix(rows),
                  notes=tuple(sys.notes) + tuple(notes),
                  units={k: v for k, v in sys.units.items() if k in kept}, kind=sys.kind,
                  dt=sys.dt)


_POSE_STATES = ("x", "y", "theta")


def _pose_system(sys: System | None, what: str) -> System:
    """``sys`` (default: the unicycle), checked to have the states x, y, theta."""
    if sys is None:
        from ._models import unicycle
        sys = unicycle()
    if not set(_POSE_STATES) <= set(sys.state_names):
        raise ModelError(f"{what} needs states {list(_POSE_STATES)}; {sys.name!r} has "
                         f"{list(sys.state_names)}.")
    return sys


def polar_coordinates(sys: System | None = None) -> System:
    """The unicycle (3.7) in the polar coordinates (3.8); gives (3.9).

    ``sys`` must have states named ``x``, ``y``, ``theta`` (default: the built-in
    unicycle, or :func:`goal_frame` of it). The new states are ``rho`` (nonnegative),
    ``alpha`` and ``delta``; the inverse is x = -rho cos(delta), y = -rho sin(delta),
    theta = delta - alpha. The map is singular at rho = 0.

    Examples
    --------
    >>> from flatctl import polar_coordinates
    >>> polar_coordinates().f.T
    Matrix([[-v*cos(alpha), -omega + v*sin(alpha)/rho, v*sin(alpha)/rho]])
    """
    sys = _pose_system(sys, "polar_coordinates")
    x, y, th = (sys[n] for n in _POSE_STATES)
    rho = sp.Symbol("rho", nonnegative=True)
    alpha, delta = sp.symbols("alpha delta", real=True)
    phi = {"rho": sp.sqrt(x**2 + y**2), "alpha": sp.atan2(y, x) - th + sp.pi,
           "delta": sp.atan2(y, x) + sp.pi}
    psi = {"x": -rho * sp.cos(delta), "y": -rho * sp.sin(delta), "theta": delta - alpha}
    return change_coordinates(sys, ["rho", "alpha", "delta"], phi, psi,
                              name=f"{sys.name}-polar", nonnegative=["rho"])


def goal_frame_map(x, y, theta, goal) -> tuple:
    """The pose (x, y, theta) seen from the goal pose: R(theta_g)^T (p - p_g), theta - theta_g.

    Works on sympy expressions (``goal`` a triple of symbols or numbers).
    """
    xg, yg, thg = goal
    c, s = sp.cos(thg), sp.sin(thg)
    return (c * (x - xg) + s * (y - yg), -s * (x - xg) + c * (y - yg), theta - thg)


def goal_frame(sys: System | None = None) -> System:
    """The unicycle in the frame of a goal pose (parameters x_g, y_g, theta_g).

    The world states are renamed ``x_w, y_w, theta_w``; the new states ``x, y, theta``
    are the pose in the goal frame (:func:`goal_frame_map`), so the goal is the origin
    and :func:`polar_coordinates` applies unchanged. For the unicycle the dynamics come
    out identical to (3.7) — the problem is invariant under this change of frame.
    """
    sys = _pose_system(sys, "goal_frame")
    need = _POSE_STATES
    rename = {n: f"{n}_w" for n in sys.state_names}
    world = System.create(f"{sys.name}-world", [rename[n] for n in sys.state_names],
                          sys.inputs, [e.xreplace({sys[n]: sp.Symbol(rename[n], real=True)
                                                    for n in sys.state_names}) for e in sys.f],
                          [*sys.parameters, "x_g", "y_g", "theta_g"], kind=sys.kind,
                          dt=sys.dt)
    xw, yw, thw = (world[rename[n]] for n in need)
    xg, yg, thg = world["x_g"], world["y_g"], world["theta_g"]
    fx, fy, fth = goal_frame_map(xw, yw, thw, (xg, yg, thg))
    X, Y, TH = sp.symbols("x y theta", real=True)
    c, s = sp.cos(thg), sp.sin(thg)
    forward = {"x": fx, "y": fy, "theta": fth}
    inverse = {"x_w": xg + c * X - s * Y, "y_w": yg + s * X + c * Y, "theta_w": TH + thg}
    others = [n for n in sys.state_names if n not in need]
    forward.update({n: world[rename[n]] for n in others})
    inverse.update({rename[n]: sp.Symbol(n, real=True) for n in others})
    order = list(sys.state_names)
    return change_coordinates(world, order, forward, inverse, name=f"{sys.name}-goal-frame")
