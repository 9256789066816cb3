"""A flatness result as a ``control.flatsys.FlatSystem`` (python-control's flat systems).

python-control plans point-to-point motions of a flat system (``control.flatsys.
point_to_point``) from two maps between the state/input and the *flag* of the flat
outputs, z_i and its derivatives up to the order r_i at which an input appears:

- forward: (x, u) -> flag, from the derivative chain z_i^(j) = L_f^j h_i(x) (j < r_i)
  and the top derivative z^(r) = b(x) + J(x) u of :func:`flatctl.flat.flatness`;
- reverse: flag -> (x, u), from the flat parametrization (the solved states and
  u = J^-1 (z^(r) - b)), with its driving direction (the sign of the radius of a polar
  pair, e.g. v = +-sqrt(xd^2 + yd^2)).

Both are ``sympy.lambdify``'d once with :data:`flatctl.symbolic.NUMPY_MODULES` (this
stage comes before the CasADi bridge of :mod:`flatctl.compile`); they are called a few
times per planned point. The update function f(x, u, p) makes the result a full
``NonlinearIOSystem`` as well (simulation, linearization); its outputs are the flat
outputs.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from typing import Any

import numpy as np
import sympy as sp

from ..errors import ModelError, NotFlatError
from ..symbolic import NUMPY_MODULES

#: A :class:`~flatctl.flat.FlatnessResult` (this module is below the one that defines it).
FlatnessResult = Any

__all__ = ["flat_system"]


def _parameter_values(result: FlatnessResult, params) -> dict[str, float]:
    sys = result.system
    given = dict(params or {})
    unknown = sorted(set(given) - set(sys.parameter_names))
    missing = [n for n in sys.parameter_names if n not in given]
    if unknown or missing:
        raise ModelError(f"to_control() of the flatness of {sys.name!r} needs one value per "
                         f"parameter {list(sys.parameter_names)}; missing {missing}, unknown "
                         f"{unknown}. Fix: params={{name: value, ...}}.")
    return {n: float(given[n]) for n in sys.parameter_names}


def _vector(fn, *args) -> np.ndarray:
    return np.array(np.broadcast_arrays(*fn(*args)), dtype=float).reshape(-1)


def flat_system(result: FlatnessResult, *, params: Mapping[str, float] | None = None,
                name: str | None = None):
    """``control.flatsys.FlatSystem`` of a :class:`~flatctl.flat.FlatnessResult` in the
    driving direction of its parametrization.

    See :meth:`FlatnessResult.to_control`, which calls this (after re-deriving the
    parametrization for another direction).
    """
    from control.flatsys import FlatSystem

    sys = result.system
    par = result.parametrization
    if par is None:
        raise NotFlatError(f"The flatness of {sys.name!r} for outputs "
                           f"({', '.join(result.output_names)}) has no parametrization "
                           f"({result.parametrization_note}), so python-control's reverse map "
                           "flag -> (x, u) cannot be built. Fix: choose outputs whose orders "
                           "sum to the number of states with a square J (or extend the system: "
                           "flatctl.extend).")
    values = _parameter_values(result, params)
    p_syms = list(sys.parameters)
    tops = result.drift + result.J * sp.Matrix(sys.inputs)
    flags = [(*chain, tops[i]) for i, chain in enumerate(result.derivatives)]
    lengths = [len(f) for f in flags]
    fwd = sp.lambdify([list(sys.states), list(sys.inputs), p_syms],
                      [e for f in flags for e in f], modules=NUMPY_MODULES)
    rev = sp.lambdify([list(par.flat_order), p_syms],
                      [*par.states.values(), *par.inputs.values()], modules=NUMPY_MODULES)
    rhs = sp.lambdify([list(sys.states), list(sys.inputs), p_syms], list(sys.f),
                      modules=NUMPY_MODULES)
    names = sys.parameter_names

    def p_of(params) -> list[float]:
        merged = {**values, **(params or {})}
        return [merged[n] for n in names]

    def forward(x, u, params=None):
        x, u = np.asarray(x, dtype=float).ravel(), np.asarray(u, dtype=float).ravel()
        if x.size != sys.nstates or u.size != sys.ninputs:
            raise ModelError(f"forward() of {sys.name!r} takes a state of {sys.nstates} values "
                             f"{list(sys.state_names)} and an input of {sys.ninputs} "
                             f"{list(sys.input_names)}; got {x.size} and {u.size}.")
        flat = _vector(fwd, x, u, p_of(params))
        return list(np.split(flat, np.cumsum(lengths)[:-1]))

    def reverse(zflag, params=None):
        got = [len(np.atleast_1d(z)) for z in zflag]
        if got != lengths:
            raise ModelError(f"reverse() of {sys.name!r} takes one flag per flat output "
                             f"({', '.join(result.output_names)}) of lengths {lengths} "
                             f"(z and its derivatives up to the orders {result.orders}); got "
                             f"lengths {got}.")
        both = _vector(rev, np.concatenate([np.atleast_1d(z) for z in zflag]), p_of(params))
        return both[:sys.nstates], both[sys.nstates:]

    def updfcn(t, x, u, params=None):
        return _vector(rhs, np.asarray(x, dtype=float), np.asarray(u, dtype=float),
                       p_of(params))

    how, model = result.reformulation, sys
    if how is not None:
        forward, reverse, updfcn, model = _as_written(how, forward, reverse, p_syms, p_of)
    label = name or re.sub(r"\s+", "_", f"{model.name}-flat")
    return FlatSystem(forward, reverse, updfcn, inputs=list(model.input_names),
                      outputs=list(result.output_names), states=list(model.state_names),
                      params=dict(values), name=label)


def _as_written(how, forward, reverse, p_syms, p_of):
    """forward/reverse/update of the model as written around those of the analysed
    system: (x, u) as written -> the analysed (x, u) (an extended input's rate held at
    0, a substituted input through its map) -> flag; flag -> analysed (x, u) -> the
    states and inputs as written (through the inverses)."""
    orig, big = how.original, how.system
    args = [list(orig.states), list(orig.inputs), p_syms]
    to_big = sp.lambdify(args, [how.states[s] for s in big.states] +
                         [how.inputs[w] for w in big.inputs], modules=NUMPY_MODULES)
    back = sp.lambdify([list(big.states), list(big.inputs), p_syms],
                       [*orig.states, *[how.original_inputs[u] for u in orig.inputs]],
                       modules=NUMPY_MODULES)
    rhs = sp.lambdify(args, list(orig.f), modules=NUMPY_MODULES)
    n = big.nstates

    def fwd(x, u, params=None):
        x, u = np.asarray(x, dtype=float).ravel(), np.asarray(u, dtype=float).ravel()
        if x.size != orig.nstates or u.size != orig.ninputs:
            raise ModelError(f"forward() of {orig.name!r} takes a state of {orig.nstates} "
                             f"values {list(orig.state_names)} and an input of "
                             f"{orig.ninputs} {list(orig.input_names)}; got {x.size} and "
                             f"{u.size}.")
        both = _vector(to_big, x, u, p_of(params))
        return forward(both[:n], both[n:], params)

    def rev(zflag, params=None):
        xb, ub = reverse(zflag, params)
        both = _vector(back, xb, ub, p_of(params))
        return both[:orig.nstates], both[orig.nstates:]

    def upd(t, x, u, params=None):
        return _vector(rhs, np.asarray(x, dtype=float), np.asarray(u, dtype=float),
                       p_of(params))
    return fwd, rev, upd, orig
