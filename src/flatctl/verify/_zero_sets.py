"""Real zero sets with certificates: solve {e = 0 for every e} by checkable steps.

Zero sets decide definiteness (V-dot = 0 only at the equilibrium?) and LaSalle's
invariant set. ``sympy.solve`` is not used: it may miss branches or return non-real
ones. Instead every step is one rule whose claim the checker can re-verify exactly:

==================  ============================================================================
``identity``        e == 0 identically (exact): drop it
``nonzero``         e has a strict sign fact: no solution on this branch
``factor``          e == c * prod f_i**m_i (exact), c a nonzero number: a branch per f_i that
                    is not provably nonzero
``power``           e == g**k (k > 0, an integer or a rational): g = 0
``abs-zero``        e == |g|: g = 0
``monotone-zero``   e == c*(h(w) - h(w0)), h strictly increasing (log, roots, exp, atan, ...):
                    w - w0 = 0 (ln(1 + u) = 0 iff u = 0, e^u = 1 iff u = 0;
                    :mod:`flatctl.verify._monotone`)
``convex-zero``     e == a*w - b*log(w) + k or c*exp(u) - a*u + k at its minimum value 0:
                    a*w - b = 0 (resp. u - log(a/c) = 0)
``sum-of-squares``  e == sum t_j with every t_j of one sign (facts): every t_j = 0
``odd-zero``        e == h(g) with h in tanh, atan, sinh, asinh, erf, sign, sat: g = 0
``rewrite``         e == e' (exact identity, e.g. 1 - cos u == 2*sin(u/2)**2): solve e' = 0
``linear``          e == a*v + b with a a nonzero number or provably nonzero and v not in a, b:
                    v = -b/a, substituted everywhere
``roots``           e a univariate polynomial in v with numeric coefficients: a branch per real
                    root (exact: rationals or ``CRootOf``)
``trig-zero``       e == sin(a*v + b), a and b numbers, a != 0: v = (k pi - b)/a; every k when v
                    is bounded by the domain, else the k nearest the equilibrium and a radius
                    within which no other root lies (the set is then complete only locally)
``cases``           e holds a piecewise term (|a|, max, min, sign, Heaviside; sat) decided by
                    the sign of s: a branch per nonempty piece (s >= 0 / s <= 0, or s > 0 /
                    s < 0 / s = 0, :mod:`flatctl.verify._piece_rules`), solving e with the
                    term replaced by its value there, on the domain with the piece's
                    constraint (and s = 0 added on the piece s = 0). Each point of the zero
                    set lies on a piece, so no solution is lost; a branch may reach past its
                    piece (a superset, which definiteness and LaSalle may use; a reported zero
                    is re-checked exactly)
==================  ============================================================================

A :class:`ZeroSet` keeps the whole tree; its leaves are the branches (solved states as
expressions in the free states and parameters). ``complete`` is False when a step could not
be decided (the answer is then "unknown" wherever it matters); ``radius`` < oo when
periodic solutions far from the equilibrium were left out (complete only near it).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import sympy as sp

from ..symbolic import as_sympy
from ._facts import Domain, SignFact, sat_argument
from ._monotone import zero_kernel
from ._piece_rules import PIECES, innermost_atom, on_piece, piece_domain, switch
from ._sign_search import find_fact, group_by_symbols

__all__ = ["Branch", "Node", "Step", "ZeroSet", "solve_zero_set"]

_ODD_ZERO = (sp.tanh, sp.atan, sp.sinh, sp.asinh, sp.erf, sp.sign)
#: Most nodes one zero-set tree may have (each a substitution); beyond: unknown.
MAX_NODES = 400


@dataclass(frozen=True)
class Step:
    """How the first pending equation of a node is resolved (see the module table)."""

    rule: str
    equation: sp.Expr
    detail: tuple = ()
    facts: tuple[SignFact, ...] = ()


@dataclass(frozen=True)
class Node:
    """Pending equations and the solution so far; a leaf when ``step`` is None."""

    equations: tuple[sp.Expr, ...]
    solution: tuple[tuple[sp.Symbol, sp.Expr], ...]
    step: Step | None = None
    children: tuple[Node, ...] = ()


@dataclass(frozen=True)
class Branch:
    """One solution family: solved states, the free ones, and where it lies."""

    solution: dict[sp.Symbol, sp.Expr]
    free: tuple[sp.Symbol, ...]

    def is_point(self) -> bool:
        return not self.free

    def contains(self, point: dict) -> bool:
        """Whether ``point`` (every unknown -> exact value) lies on this branch."""
        sub = {s: point[s] for s in self.free}
        return all(sp.simplify(v.xreplace(sub) - point[s]) == 0
                   for s, v in self.solution.items())

    def sentence(self) -> str:
        parts = [f"{s} = {sp.sstr(v)}" for s, v in self.solution.items()]
        free = f" ({', '.join(map(str, self.free))} free)" if self.free else ""
        return ("{" + ", ".join(parts) + "}" if parts else "everywhere") + free


@dataclass(frozen=True)
class ZeroSet:
    """The real solutions of ``equations`` for ``unknowns`` on ``domain``, as a tree."""

    equations: tuple[sp.Expr, ...]
    unknowns: tuple[sp.Symbol, ...]
    domain: Domain
    root: Node
    complete: bool
    radius: sp.Expr = field(default=sp.oo)  # complete within this distance of `center`
    center: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()
    note: str = ""

    @property
    def branches(self) -> tuple[Branch, ...]:
        out = []
        stack = [self.root]
        while stack:
            node = stack.pop()
            if node.step is None:
                sol = dict(node.solution)
                out.append(Branch(sol, tuple(u for u in self.unknowns if u not in sol)))
            stack.extend(reversed(node.children))
        return tuple(out)

    def as_set(self) -> sp.Basic:
        bs = self.branches
        if not bs:
            return sp.false
        return sp.Or(*[sp.And(*[sp.Eq(s, v) for s, v in b.solution.items()]) if b.solution
                       else sp.true for b in bs])


class _Budget(Exception):
    pass


def _light(e: sp.Expr) -> sp.Expr:
    """A cheap canonical form: together/cancel then expand-free factor of numbers."""
    e = as_sympy(e)
    if e.is_number:
        return sp.nsimplify(e) if e.is_Float else e
    if e.is_polynomial():
        return e   # no fraction to clear (cancel would only expand it)
    try:
        c = sp.cancel(sp.together(e))
    except (sp.PolynomialError, TypeError, ValueError):
        c = e
    return min((e, c), key=sp.count_ops)


class _Solver:
    def __init__(self, unknowns, domain, deadline, center):
        self.unknowns, self.domain, self.deadline = tuple(unknowns), domain, deadline
        self.center = dict(center or {})
        self.nodes, self.complete, self.radius, self.notes = 0, True, sp.oo, []

    def tick(self):
        self.nodes += 1
        if self.nodes > MAX_NODES or (self.deadline is not None
                                      and time.monotonic() > self.deadline):
            raise _Budget

    # ------------------------------------------------------------ the tree
    def node(self, equations, solution) -> Node:
        self.tick()
        eqs = [_light(e) for e in equations]
        if not eqs:
            return Node((), tuple(solution))
        eqs.sort(key=self._difficulty)
        e, rest = eqs[0], eqs[1:]
        step, children = self.resolve(e, rest, solution)
        return Node(tuple(eqs), tuple(solution), step, children)

    def _difficulty(self, e):
        unk = [u for u in self.unknowns if u in e.free_symbols]
        return (len(unk), sp.count_ops(e))

    def resolve(self, e, rest, solution):
        if e == 0 or (e.is_number and e.is_zero):
            return Step("identity", e), (self.node(rest, solution),)
        fact = find_fact(e, self.domain)
        if fact is not None and fact.sign.strict:
            return Step("nonzero", e, facts=(fact,)), ()
        for rule in (self._factor, self._power, self._odd_zero, self._abs_zero,
                     self._curve_zero, self._sum_of_squares, self._rewrite, self._linear,
                     self._roots, self._trig, self._cases):
            got = rule(e, rest, solution)
            if got is not None:
                return got
        self.complete = False
        self.notes.append(f"could not solve {sp.sstr(e)} = 0")
        return Step("unresolved", e), ()

    # ------------------------------------------------------------ rules
    def _factor(self, e, rest, solution):
        try:
            c, factors = sp.factor_list(e)
        except (sp.PolynomialError, NotImplementedError, ValueError, TypeError):
            c, body = e.as_coeff_Mul()
            factors = [f.as_base_exp() for f in sp.Mul.make_args(body)]
        factors = [(f, m) for f, m in factors if not (f.is_number and f != 0)]
        if not (c.is_number and c != 0):
            return None
        if len(factors) == 1 and factors[0][1] == 1 and (c == 1 or isinstance(e, sp.Add)):
            return None  # irreducible (a sum up to a number): the other rules take e itself
        kept: list = []
        dropped: list = []
        for f, _m in factors:
            fact = find_fact(f, self.domain)
            (dropped if fact is not None and fact.sign.strict else kept).append((f, fact))
        detail = (c, tuple((f, m) for f, m in factors))
        children = tuple(self.node([f, *rest], solution) for f, _ in kept)
        return Step("factor", e, detail, tuple(fa for _, fa in dropped)), children

    def _power(self, e, rest, solution):
        if e.is_Pow and e.exp.is_Rational and e.exp > 0:
            return Step("power", e, (e.base,)), (self.node([e.base, *rest], solution),)
        return None

    def _abs_zero(self, e, rest, solution):
        if isinstance(e, sp.Abs):
            g = e.args[0]
            return Step("abs-zero", e, (g,)), (self.node([g, *rest], solution),)
        return None

    def _curve_zero(self, e, rest, solution):
        got = zero_kernel(e)
        if got is None:
            return None
        rule, d = got
        return Step(rule, e, (d,)), (self.node([d, *rest], solution),)

    def _odd_zero(self, e, rest, solution):
        g = None
        if isinstance(e, _ODD_ZERO):
            g = e.args[0]
        else:
            sat = sat_argument(e)
            if sat is not None and (sat[1].is_positive or (sat[1].is_number
                                                           and bool(sat[1] > 0))):
                g = sat[0]
        if g is None:
            return None
        return Step("odd-zero", e, (g,)), (self.node([g, *rest], solution),)

    def _sum_of_squares(self, e, rest, solution):
        if not isinstance(e, sp.Add):
            return None
        grouped = group_by_symbols(e, self.unknowns, self.domain)
        for terms in (e.args, grouped, sp.Add.make_args(sp.expand(e))):
            if len(terms) < 2:
                continue
            facts = [find_fact(t, self.domain) for t in terms]
            if any(f is None for f in facts):
                continue
            signs = [f.sign for f in facts if f is not None]
            if all(s.nonneg for s in signs) or all(s.nonpos for s in signs):
                return (Step("sum-of-squares", e, tuple(terms), tuple(f for f in facts if f)),
                        (self.node([*terms, *rest], solution),))
        return None

    def _rewrite(self, e, rest, solution):
        _c, body = e.as_coeff_Mul()
        # c*(1 - cos u) == 2c*sin(u/2)**2 ; c*cos(u) == c*sin(u + pi/2)
        if isinstance(body, sp.Add) and len(body.args) == 2:
            num, term = body.args if body.args[0].is_Number else body.args[::-1]
            k, rest_t = term.as_coeff_Mul()
            if isinstance(rest_t, sp.cos) and num.is_Number and k == -num and num != 0:
                new = sp.sin(rest_t.args[0] / 2)
                return Step("rewrite", e, (new,)), (self.node([new, *rest], solution),)
        if isinstance(body, sp.cos):
            new = sp.sin(body.args[0] + sp.pi / 2)
            return Step("rewrite", e, (new,)), (self.node([new, *rest], solution),)
        return None

    def _linear(self, e, rest, solution):
        best = None
        for v in self.unknowns:
            if v not in e.free_symbols:
                continue
            try:
                poly = sp.Poly(e, v)
            except sp.PolynomialError:
                continue
            if poly.degree() != 1:
                continue
            a, b = poly.all_coeffs()
            if v in a.free_symbols or v in b.free_symbols:
                continue
            fact = None if a.is_number else find_fact(a, self.domain)
            if (a.is_number and a != 0) or (fact is not None and fact.sign.strict):
                score = (0 if a.is_number else 1, sp.count_ops(b))
                if best is None or score < best[0]:
                    best = (score, v, a, b, fact)
        if best is None:
            return None
        _, v, a, b, fact = best
        value = _light(-b / a)
        return (Step("linear", e, (v, a, b), (fact,) if fact else ()),
                (self.node(*self.substitute(v, value, rest, solution)),))

    def _cases(self, e, rest, solution):
        atom = innermost_atom(e)
        if atom is None:
            return None
        got = switch(atom)
        if got is None:
            return None
        sw, kind = got
        outer, children = self.domain, []
        try:
            for rel in PIECES[kind]:
                piece = piece_domain(outer, sw, rel)
                if piece is None:
                    continue   # an empty piece
                self.domain = piece
                eqs = [on_piece(e, sw, rel), *rest] + ([sw] if rel == "==" else [])
                children.append(self.node(eqs, solution))
        finally:
            self.domain = outer
        return Step("cases", e, (sw, kind)), tuple(children)

    def substitute(self, v, value, rest, solution):
        new_rest = [r.xreplace({v: value}) for r in rest]
        new_sol = [(s, _light(x.xreplace({v: value}))) for s, x in solution] + [(v, value)]
        return new_rest, new_sol

    def _roots(self, e, rest, solution):
        unk = [u for u in self.unknowns if u in e.free_symbols]
        if len(unk) != 1 or (e.free_symbols - {unk[0]}):
            return None
        v = unk[0]
        try:
            poly = sp.Poly(e, v)
        except sp.PolynomialError:
            return None
        if not all(c.is_Rational for c in poly.all_coeffs()):
            return None
        roots = tuple(dict.fromkeys(sp.real_roots(poly)))
        lo, hi = self.domain.interval(v)
        inside = tuple(r for r in roots if bool(r >= lo) and bool(r <= hi))
        children = tuple(self.node(*self.substitute(v, r, rest, solution)) for r in inside)
        return Step("roots", e, (v, roots)), children

    def _trig(self, e, rest, solution):
        if not isinstance(e, sp.sin):
            return None
        arg = e.args[0]
        unk = [u for u in self.unknowns if u in arg.free_symbols]
        if len(unk) != 1 or (arg.free_symbols - {unk[0]}):
            return None
        v = unk[0]
        try:
            poly = sp.Poly(arg, v)
        except sp.PolynomialError:
            return None
        if poly.degree() != 1:
            return None
        a, b = poly.all_coeffs()
        if not (a.is_number and a != 0 and b.is_number):
            return None
        lo, hi = self.domain.interval(v)
        if lo.is_finite and hi.is_finite:
            ks = _k_range(a, b, lo, hi)
            radius = None
        else:
            v0 = self.center.get(v, sp.Integer(0))
            k0 = sp.floor((a * v0 + b) / sp.pi + sp.Rational(1, 2))
            ks = (k0 - 1, k0, k0 + 1)   # the nearest roots; farther ones are left out
            radius = 2 * sp.pi / abs(a) - abs((k0 * sp.pi - b) / a - v0)
            self.radius = sp.Min(self.radius, radius)
            self.notes.append(f"{sp.sstr(e)} = 0 has further roots |{v} - {v0}| >= "
                              f"{sp.sstr(radius)}")
        children = tuple(self.node(*self.substitute(v, (k * sp.pi - b) / a, rest, solution))
                         for k in ks)
        return Step("trig-zero", e, (v, a, b, ks, radius)), children


def _k_range(a, b, lo, hi) -> tuple:
    """Every integer k with lo <= (k pi - b)/a <= hi (exact)."""
    ends = sorted([(a * lo + b) / sp.pi, (a * hi + b) / sp.pi], key=lambda t: float(t))
    k_lo, k_hi = sp.ceiling(ends[0]), sp.floor(ends[1])
    return tuple(sp.Integer(k) for k in range(int(k_lo), int(k_hi) + 1))


def solve_zero_set(equations, unknowns, domain: Domain, *, center=None,
                   deadline: float | None = None) -> ZeroSet:
    """Real solutions of every ``e = 0`` for ``unknowns`` on ``domain``, with the tree.

    Examples
    --------
    >>> import sympy as sp
    >>> from flatctl.verify._facts import Domain
    >>> x, y = sp.symbols("x y", real=True)
    >>> z = solve_zero_set([x**2, x + y], (x, y), Domain({}))
    >>> [b.sentence() for b in z.branches], z.complete
    (['{x = 0, y = 0}'], True)
    """
    solver = _Solver(unknowns, domain, deadline, center)
    eqs = tuple(as_sympy(e) for e in equations)
    try:
        root = solver.node(list(eqs), [])
    except _Budget:
        return ZeroSet(eqs, tuple(unknowns), domain, Node(eqs, (), Step("unresolved", sp.S(0))),
                       False, note="the zero set ran out of its budget")
    return ZeroSet(eqs, tuple(unknowns), domain, root, solver.complete, solver.radius,
                   tuple((center or {}).items()), "; ".join(solver.notes))
