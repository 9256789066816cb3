"""Sets of initial states for sweeps and sampled regions of attraction.

A :class:`StartSet` is the states (one row per start) and how they were made: a grid
(:func:`grid_starts`), uniform random starts in a box (:func:`box_starts`), or uniform
random starts in the part of a box where a function V stays below a level
(:func:`sublevel_starts`). Boxes name each state's interval; a state a box leaves out is
held at the box's ``center``. V is given as data, never as text to evaluate: ``None`` (the
distance to the center: a ball), a sympy expression in the states (compiled through the
bridge of :mod:`flatctl.compile`), the name of one of the controller's law diagnostics
(``"V"`` of the pose law is (3.10)), or a callable on rows of states.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import sympy as sp

from ..errors import InputError, ModelError
from ._inputs import MAX_RESULT_BYTES

__all__ = ["Box", "StartSet", "box_of", "box_starts", "grid_starts", "level_function",
           "sublevel_starts"]

#: Most candidate draws :func:`sublevel_starts` makes per start it keeps.
MAX_DRAWS_PER_START = 1000


@dataclass(frozen=True)
class Box:
    """An axis-aligned box of states: ``lo``, ``hi`` (one bound per state; equal bounds
    hold a state fixed) and its ``center``; ``periodic`` names states whose interval is a
    whole period (an angle in [-pi, pi]), so its faces are no boundary."""

    state_names: tuple[str, ...]
    lo: tuple[float, ...]
    hi: tuple[float, ...]
    center: tuple[float, ...]
    periodic: tuple[str, ...] = ()

    def __post_init__(self):
        for name, a, b, c in zip(self.state_names, self.lo, self.hi, self.center):
            if not (math.isfinite(a) and math.isfinite(b) and a <= b):
                raise InputError(f"The box of {name!r} must be a finite interval lo <= hi; got "
                                 f"({a!r}, {b!r}). Fix: e.g. {{{name!r}: (-1.0, 1.0)}}.")
            if not a <= c <= b:
                raise InputError(f"The center {c!r} of {name!r} lies outside its box "
                                 f"[{a!r}, {b!r}]. Fix: a center inside the box.")
        bad = [p for p in self.periodic if p not in self.state_names]
        if bad:
            raise ModelError(f"periodic names {bad}, which are not states "
                             f"{list(self.state_names)}. Fix: name states.")

    @property
    def free(self) -> np.ndarray:
        """Mask of the states that vary in the box (lo < hi)."""
        return np.array(self.hi) > np.array(self.lo)

    def to_json(self) -> dict:
        return {"bounds": {n: [a, b] for n, a, b in zip(self.state_names, self.lo, self.hi)},
                "center": list(self.center), "periodic": list(self.periodic)}


def box_of(sys, box, center=None, periodic: Sequence[str] = ()) -> Box:
    """A :class:`Box` of ``sys``'s states from a half-width (every state in
    [c - h, c + h]) or a mapping ``{state: (lo, hi)}`` (the states left out held at the
    center); ``center`` defaults to the box's midpoint (0 for states left out).

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> b = box_of(unicycle(), {"x": (-1, 1), "y": (0, 2)})
    >>> b.lo, b.hi, b.center
    ((-1.0, 0.0, 0.0), (1.0, 2.0, 0.0), (0.0, 1.0, 0.0))
    """
    if isinstance(box, Box):
        return box
    names = sys.state_names
    c0 = None if center is None else _floats(center, sys.nstates, "center", names)
    if isinstance(box, Mapping):
        unknown = [k for k in box if k not in names]
        if unknown:
            raise ModelError(f"The box names {unknown}, which are not states of {sys.name!r} "
                             f"{list(names)}. Fix: name its states.")
        lo, hi = [], []
        for i, n in enumerate(names):
            if n in box:
                pair = _floats(box[n], 2, f"box[{n!r}]", ("lo", "hi"))
                lo.append(pair[0])
                hi.append(pair[1])
            else:
                fixed = 0.0 if c0 is None else float(c0[i])
                lo.append(fixed)
                hi.append(fixed)
    else:
        h = _floats(box, 1, "box", ("half-width",))[0]
        if h <= 0:
            raise InputError(f"A box half-width must be > 0; got {box!r}. Fix: e.g. box=2.0 "
                             "or box={'x': (-1, 1), ...}.")
        around = np.zeros(sys.nstates) if c0 is None else c0
        lo, hi = list(around - h), list(around + h)
    mid = [(a + b) / 2 for a, b in zip(lo, hi)] if c0 is None else list(c0)
    return Box(names, tuple(map(float, lo)), tuple(map(float, hi)), tuple(map(float, mid)),
               tuple(periodic))


def _floats(value, size: int, what: str, names) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{what} must be numbers; got {value!r}.") from None
    if arr.size != size or not np.all(np.isfinite(arr)):
        raise InputError(f"{what} needs {size} finite number(s) {list(names)}; got {value!r}.")
    return arr


@dataclass(frozen=True, eq=False)
class StartSet:
    """Initial states, one row per start, and how they were made.

    Attributes
    ----------
    states : ndarray, shape (n, nx)
    state_names : tuple of str
    kind : {'given', 'grid', 'box', 'sublevel'}
    description : dict
        JSON-able: the grid axes, the box, the seed, V and its level.
    """

    states: np.ndarray
    state_names: tuple[str, ...]
    kind: str = "given"
    description: Mapping = field(default_factory=dict)

    def __post_init__(self):
        arr = np.array(self.states, dtype=float, order="C")
        if arr.ndim != 2 or arr.shape[1] != len(self.state_names) or arr.shape[0] == 0:
            raise ModelError(f"starts must have shape (n, {len(self.state_names)}) (one row "
                             f"per start, columns {list(self.state_names)}); got {arr.shape}.")
        if not np.all(np.isfinite(arr)):
            k = int(np.argmin(np.isfinite(arr).all(axis=1)))
            raise InputError(f"starts must be finite; row {k} is {arr[k].tolist()}. Fix: "
                             "drop it.")
        arr.setflags(write=False)
        object.__setattr__(self, "states", arr)
        object.__setattr__(self, "description", dict(self.description))

    def __len__(self) -> int:
        return self.states.shape[0]

    def to_json(self) -> dict:
        return {"kind": self.kind, "count": len(self), **self.description}


def grid_starts(sys, axes: Mapping, *, center=None) -> StartSet:
    """Every combination of values on the named states' axes (the others at ``center``,
    default 0): ``{state: (lo, hi, count)}`` (evenly spaced, ends included) or
    ``{state: [values]}``.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> g = grid_starts(unicycle(), {"x": (-1, 1, 3), "theta": [0.0, 1.0]})
    >>> g.states.shape, g.states[:2].tolist()
    ((6, 3), [[-1.0, 0.0, 0.0], [-1.0, 0.0, 1.0]])
    """
    names = sys.state_names
    unknown = [k for k in axes if k not in names]
    if unknown or not axes:
        raise ModelError(f"A grid names states of {sys.name!r} {list(names)}; got "
                         f"{list(axes)}. Fix: e.g. {{{names[0]!r}: (-1, 1, 5)}}.")
    base = np.zeros(sys.nstates) if center is None else _floats(center, sys.nstates,
                                                                 "center", names)
    values = {}
    for n, spec in axes.items():
        values[n] = _axis(spec, f"grid axis {n!r}")
    order = [n for n in names if n in values]
    _count(math.prod(values[n].size for n in order), sys.nstates)   # before the mesh
    mesh = np.meshgrid(*[values[n] for n in order], indexing="ij")
    states = np.tile(base, (mesh[0].size, 1))
    for n, m in zip(order, mesh):
        states[:, names.index(n)] = m.ravel()
    desc = {"axes": {n: values[n].tolist() for n in order}}
    return StartSet(states, names, "grid", desc)


def _axis(spec, what: str) -> np.ndarray:
    if isinstance(spec, tuple) and len(spec) == 3 and float(spec[2]).is_integer():
        lo, hi, count = float(spec[0]), float(spec[1]), int(spec[2])
        if count < 1 or not (math.isfinite(lo) and math.isfinite(hi)):
            raise InputError(f"{what}: (lo, hi, count) needs finite ends and count >= 1; got "
                             f"{spec!r}.")
        return np.linspace(lo, hi, _count(count))
    arr = _floats(spec, np.size(spec), what, ("values",))
    if arr.size == 0:
        raise InputError(f"{what} has no values. Fix: (lo, hi, count) or a list of values.")
    return arr


def box_starts(sys, box, n: int, *, seed: int = 0, center=None,
               periodic: Sequence[str] = ()) -> StartSet:
    """``n`` starts drawn uniformly in a box (see :func:`box_of`) from
    ``numpy.random.default_rng(seed)``.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> s = box_starts(unicycle(), {"x": (-5, 5), "y": (-5, 5)}, 4, seed=1)
    >>> s.states.shape, bool((abs(s.states[:, :2]) <= 5).all()), s.states[:, 2].tolist()
    ((4, 3), True, [0.0, 0.0, 0.0, 0.0])
    """
    b = box_of(sys, box, center, periodic)
    count = _count(n, sys.nstates)
    states = np.random.default_rng(seed).uniform(b.lo, b.hi, (count, sys.nstates))
    return StartSet(states, sys.state_names, "box", {"box": b.to_json(), "seed": seed})


def _count(n, nx: int = 1) -> int:
    """The number of starts, checked: an integer >= 1 whose states fit in memory."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError(f"The number of starts must be an integer >= 1; got {n!r}.")
    size = int(n) * nx * 8
    if size > MAX_RESULT_BYTES:
        raise InputError(f"{int(n)} starts of {nx} states need {size / 2**30:.1f} GiB (limit "
                         f"MAX_RESULT_BYTES = {MAX_RESULT_BYTES / 2**30:.0f} GiB). Fix: at most "
                         f"{MAX_RESULT_BYTES // (8 * nx)} starts (CLI: --starts).")
    return int(n)


def level_function(sys, V=None, *, center=None, controller=None,
                   periodic: Sequence[str] = (), periods=None
                   ) -> tuple[Callable[[np.ndarray], np.ndarray], str]:
    """(function rows (N, nx) -> values (N,), description) of V.

    ``V`` is None (the Euclidean distance to ``center``; periodic states count their
    wrapped difference, ``periods`` their period), a sympy expression in the states, the
    name of a diagnostic of ``controller.law`` (evaluated at its default reference), or
    a callable on the rows.
    """
    names = sys.state_names
    c = np.zeros(sys.nstates) if center is None else _floats(center, sys.nstates, "center",
                                                              names)
    if V is None:
        wrap = [names.index(p) for p in periodic]
        span = np.asarray(periods if periods is not None else [2 * math.pi] * len(wrap))

        def distance(X):
            d = np.asarray(X, dtype=float) - c
            if wrap:
                d[:, wrap] = (d[:, wrap] + span / 2) % span - span / 2
            return np.sqrt(np.sum(d**2, axis=1))
        return distance, f"|x - {np.round(c, 6).tolist()}|"
    if isinstance(V, str):
        return _diagnostic_level(V, controller), f"the law's diagnostic {V!r}"
    if isinstance(V, sp.Basic):
        return _expression_level(sys, V), f"V = {V}"
    if callable(V):
        return (lambda X: np.asarray(V(np.asarray(X, dtype=float)), dtype=float).ravel(),
                getattr(V, "__name__", "V(x)"))
    raise ModelError(f"V must be None (a ball), a sympy expression in the states, the name of "
                     f"a law diagnostic or a callable on rows of states; got "
                     f"{type(V).__name__} {V!r:.60}.")


def _expression_level(sys, V: sp.Basic):
    from ..compile import casadi_function
    extra = sorted(str(s) for s in V.free_symbols - set(sys.states))
    if extra:
        raise ModelError(f"V = {V} uses {extra}, which are not states of {sys.name!r} "
                         f"{list(sys.state_names)}. Fix: substitute their values first "
                         "(V.subs({...})).")
    fn = casadi_function("flatctl_level", [("x", sys.states)], [("V", [V])])

    def values(X):
        X = np.asarray(X, dtype=float)
        return np.asarray(fn.map(X.shape[0])(X.T)).ravel()
    return values


def _diagnostic_level(name: str, controller):
    from ._diagnostics import evaluate_diagnostics
    law = getattr(controller, "law", None)
    names = tuple(getattr(law, "diagnostic_names", ()))
    if name not in names:
        raise ModelError(f"V = {name!r} names no diagnostic of the controller's law "
                         f"{getattr(law, 'name', None)!r} (its diagnostics: {list(names)}). "
                         "Fix: one of those, a sympy expression in the states, or a callable.")
    ref = controller.default_reference
    if ref is None:
        raise ModelError(f"V = {name!r}: the law {getattr(law, 'name', None)!r} has no "
                         "default reference to "
                         "evaluate its diagnostics at. Fix: pass V as a sympy expression "
                         "in the states or a callable.")
    row = np.asarray(ref, dtype=float).reshape(1, -1)
    backend = getattr(controller, "backend", "vm")

    def values(X):
        X = np.ascontiguousarray(X, dtype=float)
        return evaluate_diagnostics(controller, X, row, backend)[name]
    return values


def sublevel_starts(sys, V, level: float, box, n: int, *, seed: int = 0, center=None,
                    controller=None, periodic: Sequence[str] = ()) -> StartSet:
    """``n`` starts uniform in {x in box : V(x) <= level}: uniform draws in the box
    (``default_rng(seed)``), kept when V(x) <= level, in the order drawn.

    Raises
    ------
    InputError
        Fewer than one draw in :data:`MAX_DRAWS_PER_START` lands in the set (it is
        nearly empty inside the box).

    Examples
    --------
    >>> import sympy as sp
    >>> from flatctl.symbolic import unicycle
    >>> sys = unicycle()
    >>> x, y = sys["x"], sys["y"]
    >>> s = sublevel_starts(sys, x**2 + y**2, 1.0, {"x": (-2, 2), "y": (-2, 2)}, 50)
    >>> bool((s.states[:, 0]**2 + s.states[:, 1]**2 <= 1.0).all()), len(s)
    (True, 50)
    """
    b = box_of(sys, box, center, periodic)
    count = _count(n, sys.nstates)
    fn, what = level_function(sys, V, center=b.center, controller=controller,
                              periodic=b.periodic, periods=_periods(b))
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    have, drawn, batch = 0, 0, max(64, 2 * count)
    while have < count:
        if drawn >= MAX_DRAWS_PER_START * count:
            raise InputError(f"Only {have} of {drawn} uniform draws in the box have "
                             f"{what} <= {level!r}; the set is (nearly) empty there. Fix: a "
                             "larger level, or a box around the set.")
        X = rng.uniform(b.lo, b.hi, (batch, sys.nstates))
        drawn += batch
        inside = X[fn(X) <= level]
        kept.append(inside)
        have += inside.shape[0]
    states = np.vstack(kept)[:count]
    return StartSet(states, sys.state_names, "sublevel",
                    {"box": b.to_json(), "seed": seed, "V": what, "level": float(level)})


def _periods(b: Box) -> list[float]:
    return [b.hi[b.state_names.index(p)] - b.lo[b.state_names.index(p)] for p in b.periodic]
