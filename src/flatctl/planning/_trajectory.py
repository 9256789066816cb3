"""Trajectory: the open-loop reference x_d(t), u_d(t) of section 3.1, step 1.

A :class:`Trajectory` holds a solution on a time grid ``time`` (N + 1 nodes) and
evaluates it anywhere, consistently with the transcription that produced it (arrays in
python-control's layout: one column per time point; ``to_control()`` gives a
``control.TimeResponseData``):

- inputs are zero-order hold: u(t) = u_k on [t_k, t_k+1), and u(tf) is the last column
  (u_N-1 for a planned trajectory);
- the state inside interval k is the RK4 step of length t - t_k from node k with u_k
  (``interpolation="rk4"``, multiple shooting) or the Hermite-Simpson cubic
  (``interpolation="hermite"``, collocation); see :mod:`flatctl.planning`.

For flat outputs z = h(x) with orders r_i (:func:`flatctl.flat.flatness`),
:meth:`Trajectory.flat` returns z_d and its derivatives for the tracker (3.4):
z^(j) = derivatives[i][j](x(t)) for j < r_i and z^(r) = b + J u(t), exactly, not by
finite differences. Beyond tf the trajectory holds the final state, with zero inputs
and zero flat-output derivatives.
"""

from __future__ import annotations

import types
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
import sympy as sp

from ..compile import casadi_function, hermite_function, rk4_function
from ..errors import InputError, ModelError
from ..flat import flatness as flatness_of
from ..symbolic import System, html_table, short
from ._flatcurve import FlatCurve, Identity

__all__ = ["Trajectory", "flat_outputs"]

_INTERPOLATIONS = ("rk4", "hermite", "discrete", "flat")
#: Most RK4 substeps per interval a trajectory (and the planner) uses.
MAX_SUBSTEPS = 64


def _document_substeps(value) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise InputError(f"The trajectory document's substeps must be an integer; got "
                         f"{value!r}. Fix: give the output of flatctl plan --json.")
    return value


def _frozen_array(value, name: str, ndim: int) -> np.ndarray:
    arr = np.array(value, dtype=float, copy=True)
    if arr.ndim != ndim:
        raise InputError(f"Trajectory.{name} must be {ndim}-D; got shape {arr.shape}.")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"Trajectory.{name} has non-finite entries (NaN or inf). Fix: pass "
                         "the values of a successful solve.")
    arr.setflags(write=False)
    return arr


@lru_cache(maxsize=32)
def flat_outputs(sys: System, outputs: tuple[str, ...]):
    """:func:`flatctl.flat.flatness` of ``sys`` for named outputs, computed once."""
    return flatness_of(sys, list(outputs), reformulate=False)   # the trajectory's own states


@lru_cache(maxsize=32)
def _flat_function(key: Identity):
    """(names, CasADi Function (x, u, p) -> (z stack, z of x)) of a FlatnessResult,
    built once through the bridge."""
    result = key.obj
    sys = result.system
    names, exprs = _flat_exprs(result)
    rest = [result.derivatives[i][0] for i in range(len(result.orders))]
    fn = casadi_function(
        "flat_outputs", [("x", sys.states), ("u", sys.inputs), ("p", sys.parameters)],
        [("z", exprs), ("z_rest", rest)])
    return names, fn


def _flat_exprs(result) -> tuple[tuple[str, ...], list[sp.Expr]]:
    """Names and expressions of z, z', ..., z^(r) ordered by derivative order first."""
    sys = result.system
    top = result.drift + result.J * sp.Matrix(sys.inputs)
    names, exprs = [], []
    for j in range(max(result.orders) + 1):
        for i, (name, r) in enumerate(zip(result.output_names, result.orders)):
            if j < r:
                names.append(name + "d" * j)
                exprs.append(result.derivatives[i][j])
            elif j == r:
                names.append(name + "d" * j)
                exprs.append(top[i])
    return tuple(names), exprs


#: Query times within this fraction of the shortest interval of a knot are read as the
#: knot (see :meth:`Trajectory.at`): rounding of k * dt, a few ulps, not a real time
#: before the knot (1e-9 s before a knot of a 0.25 s grid is still the interval before).
SNAP = 1e-10


@dataclass(frozen=True, eq=False, repr=False)
class Trajectory:
    """A planned trajectory: time, states, inputs and the problem it solved.

    Arrays follow python-control's layout (``control.TimeResponseData``): one row per
    signal, one column per time point.

    Attributes
    ----------
    system : System
    time : ndarray, shape (N + 1,)
        Nodes, strictly increasing, from 0 to ``tf``.
    states : ndarray, shape (nstates, N + 1)
        The state at each node.
    inputs : ndarray, shape (ninputs, N + 1)
        Column k is the input held on [t_k, t_k+1); the last column repeats u_N-1 (the
        input at t = tf), so every array has one column per time point.
    tf : float
    cost : float
        The objective value (``time_weight * tf`` + integral of u' R u dt; no time
        term when tf was fixed).
    stats : mapping
        ``status``, ``iterations``, ``solve_seconds``, ``build_seconds`` and more.
    problem : object or None
        The problem description that produced it (:class:`flatctl.planning.OCPProblem`).
    params : ndarray
        Values of the system parameters, in ``system.parameters`` order.
    interpolation : {"rk4", "hermite", "discrete", "flat"}
        The interpolant consistent with the transcription (``"discrete"``: a
        discrete-time model's samples, each held until the next; ``"flat"``: the
        planned curve of the flat outputs, exact at every time, its inputs continuous).
    substeps : int
        RK4 steps per interval of the ``"rk4"`` interpolant (the planner's multiple
        shooting substeps; 1 by default).

    Examples
    --------
    >>> import numpy as np
    >>> from flatctl.symbolic import unicycle
    >>> traj = Trajectory(unicycle(), [0.0, 1.0, 2.0], np.zeros((3, 3)), np.zeros((2, 3)))
    >>> traj.tf, traj.states.shape, traj.states.flags.writeable
    (2.0, (3, 3), False)
    """

    system: System
    time: np.ndarray
    states: np.ndarray
    inputs: np.ndarray
    cost: float = float("nan")
    stats: Mapping = field(default_factory=dict)
    problem: object | None = None
    params: np.ndarray = field(default_factory=lambda: np.zeros(0))
    interpolation: str = "rk4"
    substeps: int = 1
    #: the curve of a flat plan (:class:`~flatctl.planning.FlatPlanner`); None otherwise
    curve: FlatCurve | None = None

    def __post_init__(self):
        if not isinstance(self.system, System):
            raise ModelError(f"Trajectory.system must be a flatctl System; got "
                             f"{type(self.system).__name__}.")
        put = lambda k, v: object.__setattr__(self, k, v)
        times = _frozen_array(self.time, "time", 1)
        if times.size < 2 or times[0] != 0.0 or np.any(np.diff(times) <= 0):
            raise InputError(f"Trajectory.time must start at 0 and increase strictly, with at "
                             f"least 2 nodes; got {times[:3]}... ({times.size} nodes).")
        put("time", times)
        for name, rows in (("states", self.system.nstates), ("inputs", self.system.ninputs)):
            arr = _frozen_array(self.states if name == "states" else self.inputs, name, 2)
            if arr.shape != (rows, times.size):
                raise InputError(f"Trajectory.{name} must have shape ({rows}, {times.size}) "
                                 f"(one row per {name[:-1]} of {self.system.name!r}, one "
                                 f"column per time); got {arr.shape}.")
            put(name, arr)
        params = _frozen_array(np.atleast_1d(self.params), "params", 1)
        if params.size != len(self.system.parameters):
            raise InputError(f"Trajectory.params needs {len(self.system.parameters)} values "
                             f"{list(self.system.parameter_names)}; got {params.size}.")
        put("params", params)
        if self.interpolation not in _INTERPOLATIONS:
            raise InputError(f"Trajectory.interpolation must be one of {_INTERPOLATIONS}; got "
                             f"{self.interpolation!r}.")
        if isinstance(self.substeps, bool) or not isinstance(self.substeps, (int, np.integer)) \
                or not 1 <= self.substeps <= MAX_SUBSTEPS:
            raise InputError(f"Trajectory.substeps must be an integer from 1 to "
                             f"{MAX_SUBSTEPS}; got {self.substeps!r}.")
        put("substeps", int(self.substeps))
        if (self.interpolation == "flat") != isinstance(self.curve, FlatCurve):
            raise InputError("Trajectory.interpolation 'flat' goes with its FlatCurve "
                             "(curve=...), and a curve with interpolation 'flat'. Fix: the "
                             "trajectory of FlatPlanner.solve, or another interpolation.")
        put("cost", float(self.cost))
        put("stats", types.MappingProxyType(dict(self.stats)))

    # ------------------------------------------------------------------ access
    @property
    def tf(self) -> float:
        """The final time (the last node)."""
        return float(self.time[-1])

    @property
    def N(self) -> int:
        """The number of intervals."""
        return self.time.size - 1

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.system.state_names

    @property
    def input_names(self) -> tuple[str, ...]:
        return self.system.input_names

    # ------------------------------------------------------------------ evaluation
    @staticmethod
    def _query(t) -> tuple[np.ndarray, bool]:
        tt = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(tt)) or np.any(tt < 0):
            bad = tt[~(np.isfinite(tt) & (tt >= 0))] if tt.ndim else tt
            raise InputError(f"Trajectory times must be finite and >= 0 (the trajectory starts "
                             f"at t = 0); got t = {bad}. Fix: shift the query times.")
        return np.atleast_1d(tt).ravel(), tt.ndim == 0

    def _interpolate(self, tt: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        times, N = self.time, self.N
        # a time within SNAP of a knot (k * dt rounding just below k * h) is the knot: the
        # input of the interval it starts, never the one before (one ulp would otherwise
        # shift a whole run's inputs by an interval)
        snap = SNAP * float(np.min(np.diff(times)))
        k = np.clip(np.searchsorted(times, tt + snap, side="right") - 1, 0, N - 1)
        s, h = np.maximum(tt - times[k], 0.0), times[k + 1] - times[k]
        xk, uk = self.states[:, k], self.inputs[:, k]
        p = self.params.reshape(-1, 1)
        if self.curve is not None:          # the flat plan: exact everywhere
            x, uk = self.curve.evaluate(tt)
        elif self.interpolation == "discrete":      # the sample held until the next
            x = xk
        elif self.interpolation == "rk4":
            x = rk4_function(self.system, self.substeps)(xk, uk, p, s[None, :])
        else:
            x = hermite_function(self.system)(xk, self.states[:, k + 1], uk, p, h[None, :],
                                              s[None, :])
        x = np.array(x, dtype=float).reshape(self.system.nstates, tt.size)
        end, beyond = tt >= self.tf - snap, tt > self.tf + snap
        x[:, end] = self.states[:, -1:]
        u = np.array(uk, dtype=float)
        u[:, end] = self.inputs[:, -1:]
        u[:, beyond] = 0.0
        return x, u

    def at(self, t) -> tuple[np.ndarray, np.ndarray]:
        """States and inputs at time(s) ``t``, consistent with the transcription.

        Parameters
        ----------
        t : float or array_like
            Times >= 0; beyond ``tf`` the final state is held with zero inputs.

        Returns
        -------
        states, inputs : ndarray
            Shapes (nstates,) and (ninputs,) for a scalar ``t``, else
            (nstates, len(t)) and (ninputs, len(t)).

        Raises
        ------
        ValueError
            A negative or non-finite time (named in the message).

        Examples
        --------
        >>> import numpy as np
        >>> from flatctl.symbolic import unicycle
        >>> traj = Trajectory(unicycle(), [0.0, 2.0], [[0, 1], [0, 0], [0, 0]],
        ...                   [[0.5, 0.5], [0, 0]])
        >>> x, u = traj.at(1.0)
        >>> x.round(6).tolist(), u.tolist()
        ([0.5, 0.0, 0.0], [0.5, 0.0])
        """
        tt, scalar = self._query(t)
        x, u = self._interpolate(tt)
        return (x[:, 0], u[:, 0]) if scalar else (x, u)

    # ------------------------------------------------------------------ flat outputs
    def _flatness(self, flatness):
        if flatness is None:
            if not {"x", "y"} <= set(self.state_names):
                raise ModelError(f"Trajectory.flat() of {self.system.name!r} has no default "
                                 "flat outputs (the default is the states ('x', 'y')). Fix: "
                                 "pass flatness=['out1', ...] or a FlatnessResult.")
            flatness = ("x", "y")
        if isinstance(flatness, Sequence) and not isinstance(flatness, str):
            return flat_outputs(self.system, tuple(
                self.system.expr(o, "flat output", allow_inputs=False)
                if isinstance(o, sp.Basic) else str(o) for o in flatness))
        if not hasattr(flatness, "derivatives"):
            raise ModelError(f"flatness must be a FlatnessResult or a list of output names; "
                             f"got {type(flatness).__name__} {flatness!r}.")
        if flatness.system != self.system:
            raise ModelError(f"The FlatnessResult is for {flatness.system.name!r}, the "
                             f"trajectory for {self.system.name!r}. Fix: compute flatness "
                             "of the trajectory's own system.")
        return flatness

    def flat_names(self, flatness=None) -> tuple[str, ...]:
        """Names of the rows :meth:`flat` returns, e.g. ``('x', 'y', 'xd', 'yd', 'xdd',
        'ydd')`` for the extended unicycle with outputs (x, y)."""
        return _flat_function(Identity(self._flatness(flatness)))[0]

    def flat(self, t, flatness=None) -> np.ndarray:
        """Flat outputs z_d and their derivatives up to z^(r) at time(s) ``t``.

        Rows are ordered all z, then all z', ..., each output up to its own order r_i:
        for the extended unicycle with outputs (x, y): (x, y, xd, yd, xdd, ydd).

        Parameters
        ----------
        t : float or array_like
            Times >= 0. Beyond ``tf``: z of the final state, zero derivatives.
        flatness : FlatnessResult or sequence of str or sympy expressions, optional
            The flat outputs (state names or expressions in the states); default the
            states ``('x', 'y')``. A tracker's law names its own (``law.flat_outputs``).

        Returns
        -------
        ndarray
            Shape (sum(r_i + 1),) for a scalar ``t``, else (sum(r_i + 1), len(t)).

        Raises
        ------
        ValueError
            A negative or non-finite time.
        ModelError, NotFlatError
            No usable flat outputs for this system.
        """
        names, fn = _flat_function(Identity(self._flatness(flatness)))
        tt, scalar = self._query(t)
        x, u = self._interpolate(tt)
        z, z_rest = fn(x, u, self.params.reshape(-1, 1))
        z = np.array(z, dtype=float).reshape(len(names), tt.size)
        beyond = tt > self.tf
        if np.any(beyond):
            z[:, beyond] = 0.0
            rest = np.array(z_rest, dtype=float).reshape(-1, tt.size)
            z[:rest.shape[0], beyond] = rest[:, beyond]
        return z[:, 0] if scalar else z

    # ------------------------------------------------------------------ output
    def to_json(self) -> dict:
        """A plain dict: tf, cost, solver stats, time, states and inputs by name."""
        stats = self.stats
        out = {
            "system": self.system.name,
            "tf": self.tf,
            "cost": self.cost,
            "status": stats.get("status"),
            "iterations": stats.get("iterations"),
            "solve_seconds": stats.get("solve_seconds"),
            "build_seconds": stats.get("build_seconds"),
            "time": self.time.tolist(),
            "states": {n: row.tolist() for n, row in zip(self.state_names, self.states)},
            "inputs": {n: row.tolist() for n, row in zip(self.input_names, self.inputs)},
            "interpolation": self.interpolation,
            "substeps": self.substeps,
        }
        if hasattr(self.problem, "to_json"):
            out["problem"] = self.problem.to_json()
        if self.curve is not None:
            out["curve"] = self.curve.to_json()
        return out

    @classmethod
    def from_json(cls, data: Mapping, system: System, params=None) -> Trajectory:
        """Rebuild a trajectory of ``system`` from :meth:`to_json` (``flatctl plan --json``).

        Parameters
        ----------
        data : mapping
            With ``time`` (list), ``states`` and ``inputs`` (``{name: list}``, one per
            state and input of ``system``); ``interpolation``, ``cost``, ``status`` and
            ``problem.params`` are used when present.
        system : System
            The system it must belong to: its state and input names must be exactly the
            document's.
        params : mapping, optional
            Parameter values by name; default the document's ``problem.params``.

        Raises
        ------
        ModelError
            Missing keys, names that are not the system's, a different system's document.
        InputError
            Lengths that disagree, non-finite or non-numeric entries, times that do not
            start at 0 and increase.

        Examples
        --------
        >>> from flatctl.symbolic import unicycle
        >>> traj = Trajectory(unicycle(), [0.0, 1.0], [[0, 1], [0, 0], [0, 0]],
        ...                   [[1, 1], [0, 0]])
        >>> Trajectory.from_json(traj.to_json(), unicycle()).states[0].tolist()
        [0.0, 1.0]
        """
        if not isinstance(data, Mapping):
            raise ModelError(f"A trajectory document is a JSON object (flatctl plan --json); "
                             f"got {type(data).__name__}. Fix: give that document.")
        missing = [k for k in ("time", "states", "inputs") if k not in data]
        if missing:
            raise ModelError(f"The trajectory document lacks the key(s) {missing}; it needs "
                             "'time', 'states' and 'inputs' (flatctl plan --json writes "
                             "them). Fix: give the output of flatctl plan --json.")
        rows = {}
        for key, names in (("states", system.state_names), ("inputs", system.input_names)):
            given = data[key]
            if not isinstance(given, Mapping) or list(given) != list(names):
                got = list(given) if isinstance(given, Mapping) else type(given).__name__
                other = data.get("system")
                whose = f" (it is a trajectory of {other!r})" if isinstance(other, str) and \
                    other != system.name else ""
                raise ModelError(f"The trajectory's {key} are {got}{whose}, but "
                                 f"{system.name!r} has the {key} {list(names)}. Fix: plan "
                                 "the reference on the same model.")
            rows[key] = [given[n] for n in names]
        if params is None:
            problem = data.get("problem")
            stored = problem.get("params") if isinstance(problem, Mapping) else None
            params = stored if isinstance(stored, Mapping) else {}
        values = [params.get(n) if isinstance(params, Mapping) else None
                  for n in system.parameter_names]
        if any(v is None for v in values):
            absent = [n for n, v in zip(system.parameter_names, values) if v is None]
            raise ModelError(f"The trajectory of {system.name!r} needs values of the "
                             f"parameters {absent} (the document has none). Fix: pass "
                             "params={name: value}.")
        try:
            arrays = [np.array(v, dtype=float) for v in (data["time"], rows["states"],
                                                         rows["inputs"], values)]
        except (TypeError, ValueError):
            raise InputError("The trajectory document holds entries that are not numbers. "
                             "Fix: give the output of flatctl plan --json.") from None
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise InputError("The trajectory document holds non-finite numbers. Fix: give "
                             "the output of flatctl plan --json.")
        stats = {k: data[k] for k in ("status", "iterations") if k in data}
        cost = data.get("cost")
        interpolation = str(data.get("interpolation", "rk4"))
        curve = FlatCurve.from_json(data.get("curve"), system, arrays[3]) \
            if interpolation == "flat" else None
        return cls(system, arrays[0], arrays[1], arrays[2],
                   cost=float(cost) if isinstance(cost, (int, float)) else float("nan"),
                   stats=stats, params=arrays[3],
                   interpolation=interpolation,
                   substeps=_document_substeps(data.get("substeps", 1)), curve=curve)

    def to_control(self):
        """The trajectory as ``control.TimeResponseData``: ``time``, the states as outputs
        and states, the inputs as inputs, labelled by the system's names.

        Examples
        --------
        >>> from flatctl.symbolic import unicycle
        >>> traj = Trajectory(unicycle(), [0.0, 1.0], [[0, 1], [0, 0], [0, 0]],
        ...                   [[1, 1], [0, 0]])
        >>> data = traj.to_control()
        >>> data.time.tolist(), data.states[0].tolist(), data.input_labels
        ([0.0, 1.0], [0.0, 1.0], ['v', 'omega'])
        """
        import control

        names = list(self.state_names)
        return control.TimeResponseData(
            self.time, self.states, states=self.states, inputs=self.inputs,
            output_labels=names, state_labels=names, input_labels=list(self.input_names),
            title=f"Trajectory of {self.system.name}", sysname=self.system.name)

    def _facts(self) -> list[tuple[str, object]]:
        stats = self.stats
        rows: list[tuple[str, object]] = [
            ("system", self.system.name),
            ("tf", f"{self.tf:.6g} s, {self.N} intervals ({self.interpolation})"),
            ("cost", f"{self.cost:.6g}"),
            ("status", f"{stats.get('status', 'n/a')}"
                       + (f", {stats['iterations']} iterations" if "iterations" in stats
                          else "")),
            ("start", np.array2string(self.states[:, 0], precision=4)),
            ("end", np.array2string(self.states[:, -1], precision=4)),
            ("states", ", ".join(self.state_names)), ("inputs", ", ".join(self.input_names))]
        return rows

    def _repr_html_(self) -> str:
        return html_table("Trajectory", self._facts())

    def __repr__(self) -> str:
        status = short(self.stats.get("status", "n/a"), 40)
        return (f"Trajectory({short(self.system.name, 40)!r}, tf={self.tf:.6g}, N={self.N}, "
                f"cost={self.cost:.6g}, status={status!r}, "
                f"states=({short(', '.join(self.state_names))}), "
                f"inputs=({short(', '.join(self.input_names))}))")

    def __str__(self) -> str:
        status = self.stats.get("status", "n/a")
        return (f"Trajectory of {self.system.name!r}: tf = {self.tf:.6g} s, {self.N} "
                f"intervals, cost = {self.cost:.6g}, status {status}")
