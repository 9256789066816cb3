"""Flat outputs -> orders, drift b, decoupling matrix J, singular set, parametrization.

Implements the structure behind (3.3) and Example 3.1.1. Each output z_i = h_i(x) of
dx/dt = f(x, u) is differentiated along f until an input appears, at the order
r_i = q_i + 1; stacking the top derivatives gives

    z^(r) = b(x) + J(x) u,        J_ik = d z_i^(r_i) / d u_k,   b = z^(r) at u = 0,

so u = J^-1 (w - b) turns the system into the chains of integrators z^(r) = w (3.3).
For the extended unicycle (3.6) with z = (x, y): r = (2, 2), b = 0,
J = [[cos θ, -v sin θ], [sin θ, v cos θ]], det J = v, singular where v = 0.

The flat parametrization (states and inputs from z and its derivatives, with the driving
direction an explicit choice) is solved by :mod:`flatctl.flat` and kept on
the result; its singular set is named too (xd^2 + yd^2 = 0 for the unicycle).
:func:`extend` is the dynamic extension that turns a singular J into a regular one.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import sympy as sp

from ..errors import ModelError, NotFlatError
from ._parametrization import (
    FlatParametrization,
    evaluate,
    flat_symbols,
    parametrize,
    round_trip_error,
    vanishing_factors,
    zero_set,
)
from ..symbolic import System, short
from ._extension import extend
from ._reformulate import Reformulation, substitute_inputs
from ._reformulate import reformulate as reformulate_system

__all__ = ["FlatParametrization", "FlatnessResult", "extend", "flatness"]


def _output_exprs(sys: System, outputs) -> tuple[tuple[sp.Expr, ...], tuple[str, ...]]:
    if isinstance(outputs, (str, sp.Basic)) or not isinstance(outputs, Sequence) or not outputs:
        raise ModelError(f"flatness() needs a non-empty list of outputs for {sys.name!r}; got "
                         f"{outputs!r}. Fix: e.g. ['x', 'y'] or [sys['x'], sys['y']].")
    exprs, names = [], []
    for i, out in enumerate(outputs):
        if isinstance(out, str):
            out = sys[out]
            if out not in sys.states:
                raise ModelError(f"Output {out.name!r} of {sys.name!r} is not a state; states: "
                                 f"{list(sys.state_names)}.")
        h = sys.expr(out, f"output {i + 1}", allow_inputs=False)
        if not h.free_symbols & set(sys.states):
            raise ModelError(f"Output {h} of {sys.name!r} does not depend on the state. Fix: "
                             "give an expression in the states.")
        if h in exprs:
            raise ModelError(f"Output {h} of {sys.name!r} is given twice.")
        exprs.append(h)
        names.append(h.name if isinstance(h, sp.Symbol) else f"z{i + 1}")
    return tuple(exprs), tuple(names)


def _derivative_chain(sys: System, h: sp.Expr) -> tuple[tuple[sp.Expr, ...], sp.Expr]:
    """(h, h', ..., h^(r-1)) free of inputs and h^(r), the first that has an input."""
    chain = [h]
    for _ in range(sys.nstates):
        d = sp.simplify(sys.time_derivative(chain[-1]))
        if any(sp.simplify(sp.diff(d, u)) != 0 for u in d.free_symbols & set(sys.inputs)):
            return tuple(chain), d
        chain.append(d.xreplace(dict.fromkeys(sys.inputs, 0)))
    raise NotFlatError(f"Output {h} of {sys.name!r}: no input appears in its first "
                       f"{sys.nstates} time derivatives (n = {sys.nstates} states), so it has "
                       "no relative degree and cannot be a flat output. Fix: choose an output "
                       "that the inputs can move.")


def _affine_split(sys: System, h: sp.Expr, top: sp.Expr) -> tuple[sp.Expr, list[sp.Expr]]:
    """b_i and row i of J from h^(r) = b_i + sum_k J_ik u_k (checked affine)."""
    row = [sp.simplify(sp.diff(top, u)) for u in sys.inputs]
    bad = [u.name for u, g in zip(sys.inputs, row) if g.free_symbols & set(sys.inputs)]
    if bad:
        raise NotFlatError(f"Output {h} of {sys.name!r}: its derivative {top} is not affine in "
                           f"the inputs {bad}, so z^(r) = b + J u does not hold. Fix: extend "
                           "those inputs (flatctl.extend) so they enter affinely.")
    return sp.simplify(top.xreplace(dict.fromkeys(sys.inputs, 0))), row


def _structure(sys: System, hs: Sequence[sp.Expr]):
    """orders, derivatives, b, J for these outputs (no rank check)."""
    derivs, drift, rows = [], [], []
    for h in hs:
        chain, top = _derivative_chain(sys, h)
        b_i, row = _affine_split(sys, h, top)
        derivs.append(chain)
        drift.append(b_i)
        rows.append(row)
    return (tuple(len(c) for c in derivs), tuple(derivs), sp.ImmutableMatrix(drift),
            sp.ImmutableMatrix(rows))


def _rank_test(J: sp.ImmutableMatrix) -> tuple[sp.Expr | None, sp.Expr, str]:
    """(det J or None, the expression whose zeros are the singular set, a note)."""
    if J.is_square:
        det = sp.factor(sp.simplify(J.det()))
        return det, det, "J loses rank where det J = 0"
    gram = sp.factor(sp.simplify((J * J.T).det()))
    return None, gram, (f"J is {J.rows}x{J.cols} (not square): it loses row rank where "
                        f"det(J J^T) = 0, det(J J^T) = {gram}")


def _singular_error(sys, hs, J, test) -> NotFlatError:
    names = ", ".join(str(h) for h in hs)
    zero = [u.name for k, u in enumerate(sys.inputs) if all(g == 0 for g in J.col(k))]
    live = sorted((u for k, u in enumerate(sys.inputs) if u.name not in zero),
                  key=lambda u: -sum(g != 0 for g in J.col(sys.inputs.index(u))))
    what = "det J" if J.is_square else "det(J J^T)"
    msg = f"J is singular for outputs ({names}) of {sys.name!r}: {what} = 0 identically; "
    msg += (f"the input{'s' if len(zero) > 1 else ''} {', '.join(map(repr, zero))} "
            f"appear{'' if len(zero) > 1 else 's'} with zero gain." if zero else
            f"its columns are linearly dependent (rank {J.rank()} < {J.rows}).")
    blocked = None
    for u in live:
        try:
            big = extend(sys, u.name)
            test_ext = _rank_test(_structure(big, [big.expr(h) for h in hs])[3])[1]
        except (NotFlatError, ModelError) as exc:
            if blocked is None and "not affine" in str(exc):
                blocked = (u.name, exc)
            continue
        if test_ext != 0:
            return NotFlatError(f"{msg} Try flatctl.extend(sys, {u.name!r}) (dynamic "
                                f"extension): with it, {what} = {test_ext}.")
    if blocked is not None:
        name, why = blocked
        return NotFlatError(f"{msg} Extending {name!r} (flatctl.extend) is the next step, but "
                            f"then: {why} flatness(..., reformulate=True) (the default; CLI: "
                            "without --as-written) substitutes such an input and extends.")
    if live:
        return NotFlatError(f"{msg} Try flatctl.extend(sys, {live[0].name!r}) (dynamic "
                            "extension) and call flatness again; one extension is not enough.")
    return NotFlatError(f"{msg} Fix: choose other outputs.")


# ---------------------------------------------------------------- the result
@dataclass(frozen=True, repr=False)
class FlatnessResult:
    """The linearizing structure z^(r) = b(x) + J(x) u of a system for chosen outputs.

    Attributes
    ----------
    system : System
    outputs : tuple of sympy.Expr
        z = h(x), in the system's symbols.
    output_names : tuple of str
        The symbol name of each output, or ``'z<i>'`` for an expression (1-based).
    orders : tuple of int
        r_i = q_i + 1: the first derivative of z_i that contains an input.
    derivatives : tuple of tuple of sympy.Expr
        Per output (z_i, z_i', ..., z_i^(r_i - 1)), in states and parameters only.
    drift : sympy.ImmutableMatrix
        b, one row per output.
    J : sympy.ImmutableMatrix
        The decoupling matrix: rows per output, columns per input.
    det : sympy.Expr or None
        det J, factored; None when J is not square.
    singular_set : sympy Boolean
        Where J loses rank: ``Or`` of ``Eq(factor, 0)`` (``false`` if never).
    singular_factors : tuple of sympy.Expr
        Those factors (det J, or det(J J^T) when J is not square).
    singular_note : str
        Which rank test was used.
    parametrization : FlatParametrization or None
    parametrization_note : str
        The patterns that solved it, or why there is none.
    reformulation : Reformulation or None
        When the model as written needed input substitutions or dynamic extensions:
        how ``system`` (the one analysed) came from it, and the maps back.
    """

    system: System
    outputs: tuple[sp.Expr, ...]
    output_names: tuple[str, ...]
    orders: tuple[int, ...]
    derivatives: tuple[tuple[sp.Expr, ...], ...]
    drift: sp.ImmutableMatrix
    J: sp.ImmutableMatrix
    det: sp.Expr | None
    singular_set: sp.Basic
    singular_factors: tuple[sp.Expr, ...]
    singular_note: str
    parametrization: FlatParametrization | None
    parametrization_note: str
    reformulation: Reformulation | None = None

    def __post_init__(self):
        m, sys = len(self.outputs), self.system
        if not (len(self.orders) == len(self.derivatives) == self.J.rows == self.drift.rows
                == len(self.output_names) == m) or self.J.cols != sys.ninputs:
            raise ModelError(f"FlatnessResult of {sys.name!r}: {m} outputs but orders "
                             f"{self.orders}, b {self.drift.shape}, J {self.J.shape}.")
        for name, r, chain in zip(self.output_names, self.orders, self.derivatives):
            if len(chain) != r or any(set(sys.inputs) & d.free_symbols for d in chain):
                raise ModelError(f"FlatnessResult of {sys.name!r}: the derivatives of "
                                 f"{name!r} must be r = {r} input-free expressions.")

    def flat_values(self, x, u=None, params: Mapping[str, float] | None = None) -> dict:
        """{name + 'd'*j: z_i^(j)} at the state ``x`` (j < r_i; j = r_i too with ``u``).

        Parameters
        ----------
        x, u : sequence of float or arrays
            State (and input) in the system's order; arrays give a batch.
        params : mapping, optional
            ``{parameter name: value}`` for every system parameter.

        Examples
        --------
        >>> from flatctl.symbolic import extended_unicycle
        >>> fr = flatness(extended_unicycle(), ["x", "y"])
        >>> fr.flat_values([0.0, 0.0, 2.0, 0.0])
        {'x': 0.0, 'xd': 2.0, 'y': 0.0, 'yd': 0.0}
        """
        sys, params = self.system, dict(params or {})
        missing = [p.name for p in sys.parameters if p.name not in params]
        if missing:
            raise ModelError(f"flat_values of {sys.name!r} needs the parameter values "
                             f"{missing}. Fix: pass params={{name: value}}.")
        syms = (*sys.states, *sys.parameters, *(sys.inputs if u is not None else ()))
        vals = [*x, *[params[p.name] for p in sys.parameters], *(u if u is not None else ())]
        out = {}
        for name, chain, j in zip(self.output_names, self.derivatives, range(len(self.J))):
            exprs = list(chain) + ([self.drift[j] + (self.J.row(j) * sp.Matrix(sys.inputs))[0]]
                                   if u is not None else [])
            for k, v in enumerate(evaluate(exprs, syms, vals)):
                out[name + "d" * k] = v.item() if v.ndim == 0 else v
        return out

    def written_inputs(self) -> dict | None:
        """The inputs of the model as written in the flat outputs and their derivatives
        (the parametrization's inputs mapped back through the reformulation); None
        without a parametrization. Without a reformulation: the parametrization's own.
        """
        par = self.parametrization
        if par is None:
            return None
        if self.reformulation is None:
            return dict(par.inputs)
        flat = {**par.states, **par.inputs}
        return {u: sp.simplify(e.xreplace(flat))
                for u, e in self.reformulation.original_inputs.items()}

    def to_json(self) -> dict:
        par = self.parametrization
        how = self.reformulation
        written = self.written_inputs() if how is not None else None
        return {**({} if how is None else {
            "reformulation": how.to_json(),
            "written_inputs": None if written is None else {
                u.name: str(e) for u, e in written.items()}}), **self._json(par)}

    def _json(self, par) -> dict:
        return {
            "system": self.system.name,
            "outputs": [str(h) for h in self.outputs],
            "output_names": list(self.output_names),
            "orders": list(self.orders),
            "drift": [str(e) for e in self.drift],
            "J": [[str(e) for e in self.J.row(i)] for i in range(self.J.rows)],
            "det": None if self.det is None else str(self.det),
            "singular_set": str(self.singular_set),
            "singular_note": self.singular_note,
            "parametrization": None if par is None else {
                s.name: str(e) for s, e in (*par.states.items(), *par.inputs.items())},
            "parametrization_singular_set": None if par is None else str(par.singular_set),
            "direction": None if par is None else par.direction,
            "parametrization_note": self.parametrization_note,
        }

    def report(self) -> str:
        """Human-readable summary: orders, b, J, det J, singular set, parametrization."""
        names = ", ".join(self.output_names)
        cols = ", ".join(self.system.input_names)
        lines = [f"Flatness of {self.system.name!r} for outputs ({names}): z^(r) = b + J u",
                 f"  orders r: {self.orders}",
                 f"  b = {list(self.drift)}",
                 f"  J (columns {cols}) = {self.J.tolist()}",
                 f"  det J = {self.det}",
                 f"  singular set: {self.singular_set}  ({self.singular_note})"]
        if self.reformulation is not None:
            how = self.reformulation
            lines[0] = (f"Flatness of {how.original.name!r} for outputs ({names}), analysed "
                        f"as {self.system.name!r} (states {', '.join(self.system.state_names)}"
                        f"; inputs {cols}): z^(r) = b + J u")
            lines[1:1] = ["  reformulated:", *how.report()]
        par = self.parametrization
        if par is None:
            lines.append(f"  parametrization: none ({self.parametrization_note})")
            return "\n".join(lines)
        lines.append(f"  parametrization (direction {par.direction:+d}), singular set "
                     f"{par.singular_set}:")
        lines += [f"    {s} = {e}" for s, e in (*par.states.items(), *par.inputs.items())]
        if self.reformulation is not None:
            lines.append("  inputs as written:")
            lines += [f"    {u} = {e}" for u, e in (self.written_inputs() or {}).items()]
        return "\n".join(lines)

    def to_control(self, *, direction: int | None = None,
                   params: Mapping[str, float] | None = None, name: str | None = None):
        """python-control's flat system: ``control.flatsys.FlatSystem``.

        Built from this result: forward (x, u) -> flag from the derivative chain and
        z^(r) = b + J u, reverse flag -> (x, u) from the parametrization, and the
        dynamics f(x, u, p) as its update function (outputs: the flat outputs). The flag
        of output i is (z_i, z_i', ..., z_i^(r_i)), r_i = ``orders[i]``. So
        ``control.flatsys.point_to_point`` plans on a flatctl-derived model.

        Parameters
        ----------
        direction : {+1, -1}, optional
            Driving direction of the reverse map (the sign of the radius of a polar
            pair, e.g. v = +-sqrt(xd^2 + yd^2)); default the parametrization's own. A
            different one re-derives the parametrization.
        params : mapping, optional
            ``{name: value}`` for every system parameter (the FlatSystem's ``params``).
        name : str, optional
            The python-control system name (default ``<system>-flat``).

        Returns
        -------
        control.flatsys.FlatSystem

        Raises
        ------
        NotFlatError
            No parametrization (zero dynamics, J not square, or no solver pattern):
            the reverse map cannot be built; the message says why.
        ModelError
            Missing or unknown parameter values, a bad direction.

        Examples
        --------
        >>> from flatctl.symbolic import extended_unicycle
        >>> fsys = flatness(extended_unicycle(), ["x", "y"]).to_control()
        >>> [z.tolist() for z in fsys.forward([0.0, 0.0, 1.0, 0.0], [0.5, 0.0])]
        [[0.0, 1.0, 0.5], [0.0, 0.0, 0.0]]
        >>> x, u = fsys.reverse([[0.0, 1.0, 0.5], [0.0, 0.0, 0.0]])
        >>> x.tolist(), u.tolist()
        ([0.0, 0.0, 1.0, 0.0], [0.5, 0.0])
        """
        from ._flatsys import flat_system

        result = self
        if direction is not None and direction not in (1, -1):
            raise ModelError(f"direction must be +1 (forward) or -1 (backward); got "
                             f"{direction!r}.")
        par = self.parametrization
        if par is not None and direction is not None and direction != par.direction:
            result = flatness(self.system, list(self.outputs), direction=direction)
        return flat_system(result, params=params, name=name)

    def __repr__(self) -> str:
        par = "none" if self.parametrization is None else (
            f"direction {self.parametrization.direction:+d}")
        return (f"FlatnessResult({short(self.system.name, 40)!r}, outputs="
                f"({short(', '.join(self.output_names))}), orders={self.orders}, "
                f"det J = {short(self.det if self.det is not None else 'n/a')}, "
                f"parametrization {par})")

    def latex(self) -> str:
        r = ", ".join(map(str, self.orders))
        return (rf"r = ({r}),\quad b = {sp.latex(self.drift)},\quad J = {sp.latex(self.J)},"
                rf"\quad \det J = {sp.latex(self.det)},\quad "
                rf"\text{{singular: }} {sp.latex(self.singular_set)}")

    def _repr_latex_(self) -> str:
        return f"$${self.latex()}$$"


def flatness(sys: System, outputs: Sequence[str | sp.Expr], *,
             direction: int = 1, reformulate: bool = True) -> FlatnessResult:
    """Orders, drift b, decoupling matrix J, singular set and parametrization.

    Parameters
    ----------
    sys : System
    outputs : sequence of str or sympy.Expr
        State names, or expressions in the states (and parameters).
    direction : {+1, -1}
        Driving direction of the parametrization (sign of the radius of a polar pair,
        e.g. v = +-sqrt(xd**2 + yd**2) and theta = atan2(+-yd, +-xd)).
    reformulate : bool
        When the model as written fails (an input not affine, J singular): replace an
        input that enters through one invertible map by a new input (tan(delta) / b ->
        w_delta, delta = atan(b w_delta)) and apply the dynamic extension that makes J
        regular, as often as needed (:mod:`flatctl.flat._reformulate`); the result then
        analyses that system and carries ``reformulation`` (the maps back to the inputs
        as written; the map's singular set joins the result's). False: the model as
        written, or the error that says why not.

    Returns
    -------
    FlatnessResult

    Raises
    ------
    NotFlatError
        An output no input reaches within n derivatives, a derivative not affine in
        the inputs, more outputs than inputs, or J singular everywhere (the message
        names the input with zero gain and a dynamic extension that helps).
    ModelError
        Bad outputs or direction.

    Examples
    --------
    >>> from flatctl.symbolic import extended_unicycle
    >>> fr = flatness(extended_unicycle(), ["x", "y"])
    >>> fr.orders, fr.det, fr.singular_set
    ((2, 2), v, Eq(v, 0))
    >>> fr.J
    Matrix([
    [cos(theta), -v*sin(theta)],
    [sin(theta),  v*cos(theta)]])
    >>> fr.parametrization.states[extended_unicycle()["theta"]]
    atan2(yd, xd)
    """
    if direction not in (1, -1):
        raise ModelError(f"direction must be +1 or -1 (driving forward/backward); got "
                         f"{direction!r}.")
    sys.require_continuous("flatness (the derivatives z^(r) = b + J u)")
    hs, names = _output_exprs(sys, outputs)
    if not reformulate:
        return _analyse(sys, hs, names, direction)
    result, how = reformulate_system(
        sys, lambda s: _analyse(s, tuple(s.expr(h) for h in hs), names, direction),
        lambda s, _exc: _extension_for(s, hs))
    if how is None:
        return result
    factors = (*result.singular_factors, *(f for f in how.singular_factors
                                           if f not in result.singular_factors))
    return replace(result, singular_set=zero_set(factors), singular_factors=factors,
                   reformulation=how)


def _extension_for(sys: System, hs) -> str | None:
    """The input whose dynamic extension makes J regular for these outputs (after the
    substitutions it may then need), or None."""
    try:
        J = _structure(sys, [sys.expr(h) for h in hs])[3]
    except NotFlatError:
        return None
    live = sorted((u for k, u in enumerate(sys.inputs) if any(g != 0 for g in J.col(k))),
                  key=lambda u: -sum(g != 0 for g in J.col(sys.inputs.index(u))))
    for u in live:
        big = extend(sys, u.name)
        for candidate in (big, substitute_inputs(big)[0] if not _affine(big) else None):
            if candidate is None:
                continue
            try:
                if _rank_test(_structure(candidate, [candidate.expr(h) for h in hs])[3])[1] \
                        != 0:
                    return u.name
            except (NotFlatError, ModelError):
                continue
    return None


def _affine(sys: System) -> bool:
    return all(sp.diff(e, u, 2) == 0 for e in sys.f for u in sys.inputs)


def _analyse(sys: System, hs, names, direction: int) -> FlatnessResult:
    """The analysis of the system as it is (no reformulation)."""
    if len(hs) > sys.ninputs:
        raise NotFlatError(f"{len(hs)} outputs ({', '.join(names)}) but {sys.name!r} has only "
                           f"{sys.ninputs} inputs: J would be {len(hs)}x{sys.ninputs} and "
                           f"cannot have rank {len(hs)}. Fix: choose at most {sys.ninputs}.")
    orders, derivs, b, J = _structure(sys, hs)
    det, test, note = _rank_test(J)
    if test == 0:
        raise _singular_error(sys, hs, J, test)
    factors = vanishing_factors(test)
    flat_syms = flat_symbols(sys, hs, names, orders)
    par, why = parametrize(sys, orders, derivs, b, J, flat_syms, direction)
    if par is not None:
        why = round_trip_error(sys, par, derivs, b, J) or "solved by: " + "; ".join(
            par.patterns)
        par = par if why.startswith("solved") else None
    return FlatnessResult(sys, hs, names, orders, derivs, b, J, det, zero_set(factors),
                          factors, note, par, why)
