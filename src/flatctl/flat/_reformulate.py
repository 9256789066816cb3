"""Reformulations that bring a model into the form z^(r) = b + J u: input substitution
through an invertible map, and dynamic extension.

A steering-angle car, theta' = v tan(delta) / b, is not affine in delta; everywhere
delta appears it appears as tan(delta) / b, so the new input w_delta = tan(delta) / b
(the curvature) enters affinely, and delta = atan(b w_delta) maps it back. The map is
invertible where d w / d delta = 1 / (b cos(delta)^2) is finite and nonzero: its
singular set cos(delta) = 0 (the inverse covers |delta| < pi/2) joins the result's.

:func:`substitute_inputs` finds such maps: for each input u that f does not contain
affinely, every maximal sub-expression of f in u (and parameters) alone, with the
parameter factors that multiply it everywhere, must be one and the same g(u), and
``w = g(u)`` must have exactly one real solution u = g^-1(w) (sympy's ``solve``,
checked by substituting back at sample points). :func:`reformulate` alternates
substitution and the dynamic extension :func:`extend` suggests (a singular J whose
extension by one input is regular) until the analysis holds -- the car as written,
inputs (v, delta), becomes states (x, y, theta, v) and inputs (a, w_delta). The
:class:`Reformulation` keeps the maps both ways, so the results (parametrization,
python-control's flat system) are stated for the inputs as written.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import sympy as sp

from ..errors import ModelError, NotFlatError
from ..symbolic import System
from ._extension import extend

__all__ = ["InputSubstitution", "Reformulation", "reformulate", "substitute_inputs"]

#: Most rounds of substitution and extension :func:`reformulate` tries.
MAX_ROUNDS = 4


@dataclass(frozen=True)
class InputSubstitution:
    """w = g(u) replaces the input u; u = g^-1(w) maps back.

    ``singular`` are the factors where either map is not invertible or not smooth: d g /
    d u zero or undefined (in u: cos(delta) for tan(delta)), d g^-1 / d w zero or
    undefined (in w: cos(w / k) for w = k atan(u), the edge of the range of g);
    ``domain`` describes both ranges.
    """

    input: sp.Symbol
    new: sp.Symbol
    forward: sp.Expr
    inverse: sp.Expr
    singular: tuple[sp.Expr, ...]
    domain: str

    def to_json(self) -> dict:
        return {"input": self.input.name, "new_input": self.new.name,
                "map": f"{self.new} = {self.forward}",
                "inverse": f"{self.input} = {self.inverse}",
                "singular": [str(f) for f in self.singular], "domain": self.domain}


@dataclass(frozen=True)
class Reformulation:
    """How the analysed system came from the model as written.

    Attributes
    ----------
    original, system : System
        The model as written and the one analysed.
    substitutions : tuple of InputSubstitution
    extended : tuple of str
        Inputs made states by dynamic extension, in order (each driven by a new input
        named in ``system``).
    states : dict
        The analysed system's states in the original states and inputs.
    inputs : dict
        The analysed system's inputs in the original states and inputs (an extension's
        new input, the rate of an input, is taken as 0: held inputs, as
        python-control's kinematic car example does).
    original_inputs : dict
        The original inputs in the analysed system's states and inputs.
    """

    original: System
    system: System
    substitutions: tuple[InputSubstitution, ...]
    extended: tuple[str, ...]
    states: dict
    inputs: dict
    original_inputs: dict

    @property
    def singular_factors(self) -> tuple[sp.Expr, ...]:
        """Where a substitution is not invertible or not smooth (cos(delta) for
        tan(delta), in the input as written; cos(w / k) for k atan(u), in the new input):
        the edges of the maps' ranges, part of the singular set."""
        return tuple(f for s in self.substitutions for f in s.singular)

    def report(self) -> list[str]:
        lines = []
        for s in self.substitutions:
            lines.append(f"  input {s.input} enters through {s.forward}: new input {s.new} = "
                         f"{s.forward}, {s.input} = {s.inverse} ({s.domain})")
        for name in self.extended:
            new = self.system.input_names[self.original.input_names.index(name)] \
                if name in self.original.input_names else "?"
            lines.append(f"  input {name} extended: a state with {name}' = {new} (dynamic "
                         "extension)")
        return lines

    def to_json(self) -> dict:
        return {"original_system": self.original.name, "system": self.system.name,
                "states": list(self.system.state_names),
                "inputs": list(self.system.input_names),
                "substitutions": [s.to_json() for s in self.substitutions],
                "extended": list(self.extended),
                "original_inputs": {k.name: str(v) for k, v in self.original_inputs.items()}}


# ---------------------------------------------------------------- substitution
def _affine_in(exprs, u: sp.Symbol) -> bool:
    return all(sp.diff(e, u, 2) == 0 for e in exprs)


def _occurrences(expr: sp.Expr, u: sp.Symbol, params: set) -> list[sp.Expr]:
    """The maximal sub-expressions of ``expr`` in u and parameters alone, each with the
    parameter-only factors of the product it sits in."""
    allowed = {u} | params
    out = []

    def walk(e, parent_factors=()):
        syms = e.free_symbols
        if u not in syms:
            return
        if syms <= allowed:
            extra = [f for f in parent_factors if f.free_symbols and f.free_symbols <= params]
            out.append(sp.Mul(e, *extra))
            return
        if isinstance(e, sp.Mul):
            for a in e.args:
                walk(a, e.args)
        else:
            for a in e.args:
                walk(a)
    walk(expr)
    return out


def _fresh(name: str, taken: set[str]) -> str:
    while name in taken:
        name += "_"
    return name


def _samples(u: sp.Symbol, params) -> list[dict]:
    values = [{p: sp.Rational(3, 2) + k for k, p in enumerate(params)}]
    return [{**v, u: sp.Rational(a, 7)} for v in values for a in (-5, -2, 1, 3, 6)]


def _inverse(g: sp.Expr, u: sp.Symbol, w: sp.Symbol, params) -> sp.Expr | None:
    """The one real solution u of w = g(u), checked at sample points; None otherwise."""
    try:
        sols = sp.solve(sp.Eq(w, g), u, dict=False)
    except (NotImplementedError, ValueError, TypeError):
        return None
    good = []
    for s in sols:
        ok = True
        for point in _samples(u, params):
            wv = g.xreplace(point).evalf(30)
            back = s.xreplace({**{p: point[p] for p in params}, w: wv}).evalf(30)
            if not back.is_real or abs(back - point[u]) > 1e-20:
                ok = False
                break
        if ok:
            good.append(s)
    return good[0] if len(good) == 1 else None


def _map_singularities(g: sp.Expr, u: sp.Symbol) -> tuple[sp.Expr, ...]:
    """Factors in u where d g / d u vanishes or is undefined."""
    d = sp.simplify(sp.trigsimp(sp.diff(g, u)))
    num, den = sp.fraction(sp.together(d))
    out = []
    for part in (num, den):
        for f in sp.factor_list(part)[1] if part.free_symbols & {u} else ():
            base = f[0]
            if u in base.free_symbols and base not in out and not (
                    base.is_positive or base.is_negative):     # u**2 + 1 never vanishes
                out.append(base)
    return tuple(out)


def _ranges(g: sp.Expr, inverse: sp.Expr, u: sp.Symbol, w: sp.Symbol):
    """(the values w = g(u) takes, the values u = g^-1(w) takes over them), as sympy
    sets (the real line when sympy cannot tell)."""
    from sympy.calculus.util import function_range
    try:
        new = function_range(g, u, sp.S.Reals)
        old = function_range(inverse, w, new)
    except (NotImplementedError, ValueError, TypeError):
        return sp.S.Reals, sp.S.Reals
    return new, old


def _domain(g, inverse, u, w) -> str:
    new, old = _ranges(g, inverse, u, w)
    text = f"{u} = {inverse} covers {u} in {old}"
    return text if new == sp.S.Reals else f"{w} in {new}; {text}"


def substitute_inputs(sys: System, *, names: Callable[[str], str] | None = None
                      ) -> tuple[System, tuple[InputSubstitution, ...]]:
    """Replace each input that enters non-affinely through one invertible map.

    Returns the new system (inputs in the same slots) and the substitutions made (none:
    the system itself). Raises NotFlatError when an input is not affine and no single
    invertible map covers its occurrences (the message names them).
    """
    params = set(sys.parameters)
    taken = {*sys.state_names, *sys.input_names, *sys.parameter_names}
    subs, new_inputs, f = [], list(sys.inputs), list(sys.f)
    for k, u in enumerate(sys.inputs):
        if _affine_in(f, u):
            continue
        occ = set()
        for e in f:
            occ.update(_occurrences(e, u, params))
        if len(occ) != 1:
            shown = ", ".join(sorted(map(str, occ))) or "none"
            raise NotFlatError(
                f"Input {u} of {sys.name!r} enters the dynamics non-affinely through "
                f"{shown}: not one map w = g({u}) that a new input could replace. Fix: "
                f"write the model with an input that enters affinely, or one map of {u}.")
        g = occ.pop()
        name = _fresh((names or (lambda s: f"w_{s}"))(u.name), taken)
        taken.add(name)
        w = sp.Symbol(name, real=True)
        inv = _inverse(g, u, w, [p for p in sys.parameters if p in g.free_symbols])
        if inv is None:
            raise NotFlatError(
                f"Input {u} of {sys.name!r} enters through {g}, but w = {g} has no single real "
                f"inverse {u} = g^-1(w) (sympy finds none, or several). Fix: write the model "
                "with an input that enters affinely.")
        f = [_replace(e, g, w, u) for e in f]
        if any(u in e.free_symbols for e in f):
            raise NotFlatError(f"Input {u} of {sys.name!r}: replacing {g} by {w} leaves {u} in "
                               "the dynamics. Fix: write the model with one map of it.")
        singular = (*_map_singularities(g, u), *_map_singularities(inv, w))
        subs.append(InputSubstitution(u, w, g, inv, singular, _domain(g, inv, u, w)))
        new_inputs[k] = w
    if not subs:
        return sys, ()
    out = System.create(f"{sys.name}-subst", sys.states, new_inputs, f,
                        parameters=sys.parameters,
                        units={k: v for k, v in dict(sys.units).items()
                               if k not in {s.input.name for s in subs}})
    return out, tuple(subs)


def _replace(e: sp.Expr, g: sp.Expr, w: sp.Symbol, u: sp.Symbol) -> sp.Expr:
    """e with every occurrence of g (with its parameter factors) replaced by w."""
    if u not in e.free_symbols:
        return e
    direct = e.subs(g, w)
    if u not in direct.free_symbols:
        return direct
    # g = core * factors: replace the core by w / factors
    for core in [a for a in (g.args if isinstance(g, sp.Mul) else ()) if u in a.free_symbols]:
        rest = sp.simplify(g / core)
        alt = e.xreplace({core: w / rest})
        if u not in alt.free_symbols:
            return sp.simplify(alt)
    return direct


# ---------------------------------------------------------------- the loop
def reformulate(sys: System, analyse: Callable[[System], object],
                extension_for: Callable[[System, Exception], str | None]):
    """(result, Reformulation or None): ``analyse(sys)``, and on a NotFlatError the
    substitutions and extensions that let it succeed (at most :data:`MAX_ROUNDS`).

    ``extension_for(system, error)`` names the input whose dynamic extension regularizes
    a singular J (None when none does).
    """
    current = sys
    subs: list = []
    extended: list[str] = []
    last: Exception | None = None
    for _ in range(MAX_ROUNDS):
        try:
            result = analyse(current)
        except NotFlatError as exc:
            last = exc
        else:
            if current is sys:
                return result, None
            return result, _record(sys, current, tuple(subs), tuple(extended))
        try:
            nxt, made = substitute_inputs(current)
        except NotFlatError as exc:     # the analysis' own words first, then why not
            raise NotFlatError(f"{last} Reformulating did not help: {exc}") from None
        if made:
            subs += made
            current = nxt
            continue
        name = extension_for(current, last)
        if name is None:
            break
        extended.append(name)
        current = extend(current, name)
    assert last is not None
    raise last


def _record(original: System, final: System, subs, extended) -> Reformulation:
    """The maps between the original and the analysed system."""
    orig_u = {u.name: u for u in original.inputs}
    # analysed inputs in original terms: substitution w = g(u); extension input = 0
    sub_by_new = {s.new.name: s for s in subs}
    inputs, states = {}, {}
    for s in final.states:
        if s.name in original.state_names:
            states[s] = s
        elif s.name in orig_u:
            states[s] = orig_u[s.name]
        elif s.name in sub_by_new:
            states[s] = sub_by_new[s.name].forward
        else:
            raise ModelError(f"reformulation of {original.name!r}: state {s} has no origin.")
    for w in final.inputs:
        if w.name in orig_u:
            inputs[w] = orig_u[w.name]
        elif w.name in sub_by_new:
            inputs[w] = sub_by_new[w.name].forward
        else:
            inputs[w] = sp.Integer(0)     # the rate of an extended input: held
    final_syms = {s.name: s for s in (*final.states, *final.inputs)}
    back = {}
    for u in original.inputs:
        s = next((s for s in subs if s.input == u), None)
        if s is not None:
            back[u] = s.inverse.xreplace({s.new: final_syms[s.new.name]})
        else:
            back[u] = final_syms[u.name]
    return Reformulation(original, final, subs, extended, states, inputs, back)
