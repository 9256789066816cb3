"""Curves in the flat outputs' basis: the trajectory a flat planner plans.

A flat system's states and inputs are functions of its flat outputs z and their
derivatives up to the orders r_i (:func:`flatctl.flat.flatness`, the flag). Each flat
output here is one polynomial on [0, tf] in the Chebyshev basis,

    z_i(t) = sum_k c_ik T_k(tau),   tau = 2 t / tf - 1,

so z_i^(j)(t) = (2 / tf)^j sum_k c_ik T_k^(j)(tau) exactly (Chebyshev polynomials keep the
coefficients well conditioned up to high degree, where monomials do not). The states and
the inputs *as the model writes them* follow from the flag by the flat parametrization:
for a model that needed a reformulation (an input through tan(delta), a dynamic
extension) the inputs are mapped back (``FlatnessResult.written_inputs``), so a curve of
python-control's kinematic car gives (x, y, theta) and (v, delta) as written.

:func:`flat_maps` turns one :class:`~flatctl.flat.FlatnessResult` into CasADi functions
(flag, p) -> (states, inputs), with their first and second derivatives for the planner,
once per result. :class:`FlatCurve` is a solved curve: it evaluates anywhere in [0, tf],
exactly (no interpolation of samples), and writes itself to JSON.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np
import sympy as sp
from numpy.polynomial import chebyshev as cheb

from ..compile import casadi_function
from ..errors import InputError, ModelError, NotFlatError
from ..symbolic import NUMPY_MODULES, System

__all__ = ["FineGrid", "FlatCurve", "FlatMaps", "Identity", "basis_matrices", "first_curve",
           "flag_chain", "flat_maps"]

#: Highest polynomial degree of a flat output (beyond it the Chebyshev derivative
#: matrices of order 3-4 lose digits: their entries grow like degree^(2j)).
MAX_DEGREE = 48


def basis_matrices(degree: int, tf: float, times, order: int) -> np.ndarray:
    """E[j, q, k] = d^j/dt^j T_k(2 t_q / tf - 1), j = 0..order: a curve's coefficients c
    (degree + 1 per output) give z^(j)(t_q) = E[j] @ c."""
    tau = 2.0 * np.asarray(times, dtype=float).ravel() / tf - 1.0
    return _basis(degree, order, float(tf), tuple(tau.tolist()))


@lru_cache(maxsize=64)
def _basis(degree: int, order: int, tf: float, tau: tuple) -> np.ndarray:
    V = cheb.chebvander(np.array(tau), degree)               # T_k(tau_q)
    D = np.zeros((degree + 1, degree + 1))                   # c -> coefficients of c'
    for k in range(1, degree + 1):
        e = np.zeros(degree + 1)
        e[k] = 1.0
        d = cheb.chebder(e)
        D[:d.size, k] = d
    out = np.empty((order + 1, len(tau), degree + 1))
    M = np.eye(degree + 1)
    for j in range(order + 1):
        out[j] = V @ M * (2.0 / tf) ** j
        M = D @ M
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class FlatMaps:
    """The flat parametrization of one FlatnessResult as CasADi functions.

    ``system`` is the model as written (its states and inputs are what the maps give);
    the flag is output-major: (z_1, z_1', ..., z_1^(r_1), z_2, ...). ``value(F, p)``
    gives the stacked (x, u) per column of flags F; ``derivatives(F, p)`` gives, in one
    column (one conversion to numpy), (x, u), the structural nonzeros of d(x, u)/dF and
    those of the second derivatives of every entry of (x, u) (stacked row by row):
    ``jacobian_pattern`` and
    ``hessian_pattern`` say where the nonzeros go (row, column) -- a car's reverse map
    has 10 of 30 and 24 of 180, so only those cross from CasADi to numpy.
    """

    result: Any
    system: System
    output_names: tuple[str, ...]
    orders: tuple[int, ...]
    value: ca.Function
    derivatives: ca.Function
    jacobian_pattern: tuple[Any, ...]
    hessian_pattern: tuple[Any, ...]
    #: (x, u, p) -> the flag entries z_i^(j), j < r_i, at a state and input as written
    #: (output-major; NaN where an unknown value enters)
    forward: ca.Function
    #: (flag, p) -> the factors that vanish on the parametrization's singular set
    singular: ca.Function
    #: numpy versions of ``value`` and ``singular`` (sympy.lambdify, vectorized over
    #: columns): thousands of points of a fine grid cost microseconds, not milliseconds
    value_numpy: Any = None
    singular_numpy: Any = None

    @property
    def nflag(self) -> int:
        return sum(r + 1 for r in self.orders)

    def offsets(self) -> list[int]:
        """Where each output's flag starts."""
        out, k = [], 0
        for r in self.orders:
            out.append(k)
            k += r + 1
        return out


class Identity:
    """Hash and compare an object by identity (FlatnessResult holds unhashable maps), as
    an lru_cache key."""

    __slots__ = ("obj",)

    def __init__(self, obj):
        self.obj = obj

    def __hash__(self) -> int:
        return id(self.obj)

    def __eq__(self, other) -> bool:
        return isinstance(other, Identity) and other.obj is self.obj


def flat_maps(result) -> FlatMaps:
    """:class:`FlatMaps` of a FlatnessResult with a parametrization (built once).

    Raises
    ------
    NotFlatError
        The result has no parametrization (no reverse map to plan with).
    """
    return _flat_maps(Identity(result))


@lru_cache(maxsize=16)
def _flat_maps(key: Identity) -> FlatMaps:
    result = key.obj
    par = result.parametrization
    if par is None:
        raise NotFlatError(f"The flat outputs {list(result.output_names)} of "
                           f"{result.system.name!r} have no flat parametrization "
                           f"({result.parametrization_note}): there is no map from the "
                           "flat outputs back to the states and inputs to plan with. Fix: "
                           "other flat outputs, or Planner (an NLP on the model itself).")
    how = result.reformulation
    written = result.system if how is None else how.original
    states_of = {s.name: e for s, e in par.states.items()}
    missing = [s.name for s in written.states if s.name not in states_of]
    if missing:
        raise ModelError(f"The flat parametrization of {result.system.name!r} does not give "
                         f"the states {missing} of {written.name!r}. Fix: plan on the "
                         "analysed system.")
    inputs_of = {s.name: e for s, e in (result.written_inputs() or {}).items()}
    xu = [states_of[s.name] for s in written.states] + \
        [inputs_of[u.name] for u in written.inputs]
    flag = [s for group in par.flat_symbols for s in group]
    fn = casadi_function("flat_reverse", [("flag", flag), ("p", written.parameters)],
                         [("xu", xu)])
    F, p = ca.SX.sym("F", len(flag)), ca.SX.sym("p", len(written.parameters))
    z = fn(F, p)
    J = ca.jacobian(z, F)
    H = ca.vertcat(*[ca.hessian(z[i], F)[0] for i in range(z.numel())])
    nz = lambda M: ca.vertcat(*[M.nz[k] for k in range(M.nnz())]) if M.nnz() else \
        ca.SX(0, 1)
    deriv = ca.Function("flat_reverse_derivatives", [F, p], [ca.vertcat(z, nz(J), nz(H))])
    pattern = lambda M: tuple(np.array(a, dtype=np.intp) for a in M.sparsity().get_triplet())
    chain = [e for group in result.derivatives for e in group]
    if how is not None:
        chain = [e.xreplace(dict(how.states)) for e in chain]
    forward = casadi_function("flat_forward", [("x", written.states), ("u", written.inputs),
                                               ("p", written.parameters)], [("chain", chain)])
    factors = singular_factors(par.singular_set)
    return FlatMaps(result, written, tuple(result.output_names), tuple(result.orders),
                    fn, deriv, pattern(J), pattern(H), forward, casadi_function(
                        "flat_singular", [("flag", flag), ("p", written.parameters)],
                        [("factors", factors)]),
                    _Vectorized(flag, written.parameters, xu),
                    _Vectorized(flag, written.parameters, factors))


class _Vectorized:
    """Expressions in (flag, p) evaluated by numpy over columns: (rows x points)."""

    def __init__(self, flag, params, exprs):
        self.rows = len(exprs)
        self.fn = sp.lambdify([*flag, *params], list(exprs), modules=NUMPY_MODULES)

    def __call__(self, F: np.ndarray, p: np.ndarray) -> np.ndarray:
        K = F.shape[1]
        if self.rows == 0:
            return np.zeros((0, K))
        with np.errstate(all="ignore"):      # NaN/inf are the caller's to judge
            out = self.fn(*F, *np.asarray(p, dtype=float))
        return np.array([np.broadcast_to(np.asarray(o, dtype=float), (K,)) for o in out])


def singular_factors(condition) -> list:
    """The expressions whose zeros make up a singular set Eq(a, b) | Eq(c, d) | ...
    (``false``: none)."""
    if condition in (sp.false, False):
        return []
    parts = condition.args if isinstance(condition, sp.Or) else (condition,)
    out = []
    for part in parts:
        if not isinstance(part, sp.Equality):
            raise ModelError(f"The singular set {condition} is not a union of equations; "
                             "the flat planner cannot watch it. Fix: Planner(...).")
        out.append(part.lhs - part.rhs)
    return out


def flags(maps: FlatMaps, coefficients: np.ndarray, E: np.ndarray) -> np.ndarray:
    """The flags (nflag x points) of coefficients (outputs x (degree + 1)) with the
    basis matrices E of :func:`basis_matrices`."""
    rows = []
    for i, r in enumerate(maps.orders):
        for j in range(r + 1):
            rows.append(E[j] @ coefficients[i])
    return np.array(rows)


def flag_chain(maps: FlatMaps, x, u, p) -> np.ndarray:
    """The flag at a state and input as written: z_i^(j) for j < r_i (NaN where an
    unknown -- NaN -- value enters), NaN in the top derivatives; output-major."""
    chain = maps.forward(x, u, p).full().ravel()
    out = np.full(maps.nflag, np.nan)
    k = 0
    for o, r in zip(maps.offsets(), maps.orders):
        out[o:o + r] = chain[k:k + r]
        k += r
    return out


def first_curve(maps: FlatMaps, degree: int, tf: float, times, start, end) -> np.ndarray:
    """Coefficients of a first curve: each flat output fitted by least squares to the
    flag values known at the ends (``start``, ``end`` from :func:`flag_chain`, weighted
    1e3) and to the straight line between its end values at ``times``; an unknown first
    derivative is the line's slope, a higher one 0."""
    E0, E1 = (basis_matrices(degree, tf, [t], max(maps.orders)) for t in (0.0, tf))
    Eq = basis_matrices(degree, tf, times, 0)[0]
    times = np.asarray(times, dtype=float)
    out = []
    for o, r in zip(maps.offsets(), maps.orders):
        za = 0.0 if np.isnan(start[o]) else start[o]
        zb = za if np.isnan(end[o]) else end[o]
        rows, rhs = [Eq], [za + (zb - za) * times / tf]
        for j in range(r):
            for E, known, edge in ((E0, start, za), (E1, end, zb)):
                val = edge if j == 0 else known[o + j]
                if np.isnan(val):
                    val = (zb - za) / tf if j == 1 else 0.0
                rows.append(1e3 * E[j])
                rhs.append(1e3 * np.atleast_1d(val))
        out.append(np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)[0])
    return np.concatenate(out)


class FineGrid:
    """Many points on [0, tf] with the basis built once: the flags, the states and
    inputs, and the distance to the singular set of a curve's coefficients there."""

    def __init__(self, maps: FlatMaps, degree: int, tf: float, points: int, params):
        self.maps, self.params = maps, np.asarray(params, dtype=float)
        self.times = np.linspace(0.0, tf, points)
        self._E = basis_matrices(degree, tf, self.times, max(maps.orders))

    def flags(self, c: np.ndarray) -> np.ndarray:
        return flags(self.maps, c.reshape(len(self.maps.orders), -1), self._E)

    def values(self, c: np.ndarray) -> np.ndarray:
        """(x, u) at every point (rows of the model's states, then inputs)."""
        return self.maps.value_numpy(self.flags(c), self.params)

    def singular_distance(self, c: np.ndarray) -> float:
        """The smallest |factor| of the singular set on the grid (inf: none; 0 where a
        value is not finite)."""
        if self.maps.singular_numpy.rows == 0:
            return np.inf
        vals = self.maps.singular_numpy(self.flags(c), self.params)
        return float(np.min(np.abs(vals))) if np.all(np.isfinite(vals)) else 0.0


@dataclass(frozen=True, eq=False, repr=False)
class FlatCurve:
    """A planned curve of the flat outputs and the states and inputs it gives.

    Attributes
    ----------
    maps : FlatMaps
    tf : float
    coefficients : ndarray, shape (outputs, degree + 1)
        Chebyshev coefficients on [0, tf], one row per flat output.
    params : ndarray
        The model's parameter values (its order).
    """

    maps: FlatMaps
    tf: float
    coefficients: np.ndarray
    params: np.ndarray

    def __post_init__(self):
        c = np.array(self.coefficients, dtype=float, copy=True)
        if c.ndim != 2 or c.shape[0] != len(self.maps.orders) or not np.all(np.isfinite(c)):
            raise InputError(f"FlatCurve coefficients must be finite, one row per flat "
                             f"output {list(self.maps.output_names)}; got shape {c.shape}.")
        c.setflags(write=False)
        object.__setattr__(self, "coefficients", c)

    @property
    def degree(self) -> int:
        return self.coefficients.shape[1] - 1

    def flag(self, t) -> np.ndarray:
        """The flags at times ``t`` (inside [0, tf]): nflag x len(t)."""
        tt = np.clip(np.atleast_1d(np.asarray(t, dtype=float)), 0.0, self.tf)
        E = basis_matrices(self.degree, self.tf, tt, max(self.maps.orders))
        return flags(self.maps, self.coefficients, E)

    def evaluate(self, t) -> tuple[np.ndarray, np.ndarray]:
        """(states, inputs) at times ``t`` as the model writes them, each one column per
        time (times are clipped to [0, tf])."""
        F = self.flag(t)
        xu = self.maps.value_numpy(F, self.params)
        n = self.maps.system.nstates
        return xu[:n], xu[n:]

    def to_json(self) -> dict:
        return {"basis": "chebyshev", "tf": self.tf,
                "outputs": list(self.maps.output_names),
                "coefficients": self.coefficients.tolist()}

    @classmethod
    def from_json(cls, data: object, system: System, params: np.ndarray) -> FlatCurve:
        """Rebuild from :meth:`to_json`: the flatness of ``system`` for the document's
        outputs is derived again (sympy), the coefficients read back."""
        from ..flat import flatness

        if not isinstance(data, Mapping) or data.get("basis") != "chebyshev" or not \
                isinstance(data.get("outputs"), list):
            raise ModelError("A flat trajectory document's 'curve' needs basis 'chebyshev', "
                             "'outputs', 'tf' and 'coefficients'. Fix: give the output of "
                             "Trajectory.to_json() of a flat plan.")
        result = flatness(system, list(data["outputs"]))
        try:
            coefficients = np.array(data["coefficients"], dtype=float)
            tf = float(data["tf"])
        except (KeyError, TypeError, ValueError):
            raise InputError("The flat trajectory document's curve holds entries that are "
                             "not numbers. Fix: give the output of Trajectory.to_json().") \
                from None
        return cls(flat_maps(result), tf, coefficients, np.asarray(params, dtype=float))
