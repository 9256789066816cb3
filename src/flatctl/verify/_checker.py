"""The second reader: re-verifies every certificate exactly, independently of the search.

Nothing here trusts the search's conclusions. It recomputes what it can (V-dot from V and
the closed loop, restricted Lie derivatives, ranges of integers k with k*pi in an
interval, real-root counts by Sturm sequences), checks identities exactly (expansion,
cancellation, simplification -- an identity not shown is refused), re-checks every sign
fact with the rule verifiers of :mod:`flatctl.verify._facts`, replays zero-set trees step
by step, and delegates sums of squares and interval certificates to their own exact
checkers (:func:`flatctl.verify._gram.check_sos`, :func:`flatctl.verify._interval`'s).

Every function returns ``(accepted, reason)``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import sympy as sp

from ..symbolic import as_sympy
from ._certificates import Identity, InvariantFamily, QuadraticCertificate, TermSplit
from ._facts import Domain, Sign, check_fact, sat_argument
from ._monotone import zero_kernel_ok
from ._piece_rules import PIECES, on_piece, piece_domain, splits
from ._zero_sets import Node, ZeroSet

__all__ = ["check_family", "check_identity", "check_lasalle", "check_quadratic",
           "change_along", "check_term_split", "check_zero_set", "exact_zero",
           "one_step_change", "time_derivative"]

_ODD_ZERO = (sp.tanh, sp.atan, sp.sinh, sp.asinh, sp.erf, sp.sign)
_SIMPLIFY_OPS = 600  # larger expressions are not handed to sympy.simplify (time)


def exact_zero(e: sp.Expr) -> bool:
    """True only when ``e`` is shown to be identically zero (exactly)."""
    e = as_sympy(e)
    if e == 0:
        return True
    if _rational_polynomial(e):   # expansion is canonical: zero iff it expands to 0
        return sp.expand(e) == 0
    for transform in (sp.expand, lambda x: sp.cancel(sp.together(x)), sp.expand_trig):
        try:
            if transform(e) == 0:
                return True
        except (sp.PolynomialError, TypeError, ValueError, RecursionError):
            continue
    if sp.count_ops(e) > _SIMPLIFY_OPS:
        return False
    try:
        return sp.simplify(e) == 0 or sp.trigsimp(sp.expand(e)) == 0
    except (TypeError, ValueError, RecursionError, NotImplementedError):
        return False


def _rational_polynomial(e: sp.Expr) -> bool:
    """``e`` is a polynomial in its symbols with rational coefficients (as written)."""
    if not e.is_polynomial():
        return False
    try:
        return all(c.is_Rational for c in sp.Poly(e, *sorted(e.free_symbols, key=str)).coeffs()) \
            if e.free_symbols else e.is_Rational
    except (sp.PolynomialError, sp.GeneratorsNeeded):
        return False


def time_derivative(V: sp.Expr, states: Sequence[sp.Symbol], field: Sequence[sp.Expr]):
    """grad(V) . f, computed here (not by the code that searched)."""
    return sp.Add(*[sp.diff(V, s) * f for s, f in zip(states, field)])


def one_step_change(V: sp.Expr, states: Sequence[sp.Symbol], update: Sequence[sp.Expr]):
    """Delta V = V(f(x)) - V(x) along a discrete model x[k+1] = f(x[k]), computed here."""
    return V.xreplace(dict(zip(states, update))) - V


def change_along(pb) -> sp.Expr:
    """The problem's V-dot (continuous) or Delta V (discrete), recomputed from V and the
    closed loop by the checker itself."""
    if pb.system.is_discrete:
        return one_step_change(pb.V, pb.states, pb.field_raw)
    return time_derivative(pb.V, pb.states, pb.field_raw)


def check_identity(c: Identity) -> tuple[bool, str]:
    if isinstance(c.lhs, tuple):
        ok = len(c.lhs) == len(c.rhs) and all(exact_zero(a - b) for a, b in zip(c.lhs, c.rhs))
    else:
        ok = exact_zero(as_sympy(c.lhs) - as_sympy(c.rhs))
    return ok, "identity holds exactly" if ok else "identity not shown"


def check_term_split(c: TermSplit, domain: Domain, claimed: sp.Expr) -> tuple[bool, str]:
    """``claimed == target == sum(terms)``, each term's fact valid and of the sign."""
    if not exact_zero(c.target - claimed):
        return False, "the split is not of the claimed expression"
    if len(c.terms) != len(c.facts) or not exact_zero(c.target - sp.Add(*c.terms)):
        return False, "the terms do not add up to the expression"
    for t, f in zip(c.terms, c.facts):
        if f.expr != t or not f.sign.implies(c.sign) or not check_fact(f, domain):
            return False, f"the fact {f.sentence()} is not accepted"
    return True, f"{len(c.terms)} term(s), each {c.sign.value}, checked"


def check_quadratic(c: QuadraticCertificate, domain: Domain, claimed: sp.Expr,
                    want: Sign) -> tuple[bool, str]:
    """target == z^T Q z (exact), Q symmetric, LDL^T pivots of the claimed strict sign."""
    Q = sp.Matrix(c.matrix)
    z = sp.Matrix([v - x0 for v, x0 in zip(c.variables, c.center)])
    if Q != Q.T or not exact_zero(claimed - c.target) or \
            not exact_zero(c.target - (z.T * Q * z)[0]):
        return False, "the quadratic form does not match the expression"
    pivots = _ldl_pivots(Q)
    if pivots is None or len(pivots) != len(c.pivots):
        return False, "LDL^T of Q needs a pivot that is not shown nonzero"
    for p, f in zip(pivots, c.pivots):
        if not exact_zero(p - f.expr) or not f.sign.implies(want) or not check_fact(f, domain):
            return False, f"pivot {sp.sstr(p)} is not shown {want.value}"
    return True, f"Q's {len(pivots)} LDL^T pivots are {want.value} (exact)"


def _ldl_pivots(Q: sp.Matrix) -> list[sp.Expr] | None:
    A, n, out = Q.copy(), Q.shape[0], []
    for k in range(n):
        d = sp.cancel(A[k, k])
        if d == 0:
            return None
        out.append(d)
        for i in range(k + 1, n):
            m = A[i, k] / d
            for j in range(k + 1, n):
                A[i, j] = sp.cancel(A[i, j] - m * A[k, j])
    return out


# ---------------------------------------------------------------- zero sets
def _equiv(a: sp.Expr, b: sp.Expr) -> bool:
    """Same zero set: equal, or a nonzero constant multiple."""
    a, b = as_sympy(a), as_sympy(b)
    if _rational_polynomial(a) and _rational_polynomial(b):   # exact, without a gcd
        gens = sorted(a.free_symbols | b.free_symbols, key=str)
        if not gens:
            return a == b or (a != 0 and b != 0)
        pa, pb = sp.Poly(a, *gens), sp.Poly(b, *gens)
        if pa.is_zero or pb.is_zero:
            return pa.is_zero and pb.is_zero
        return (pa * pb.LC() - pb * pa.LC()).is_zero
    if exact_zero(a - b):
        return True
    try:
        r = sp.cancel(sp.together(a / b))
    except (ZeroDivisionError, TypeError, ValueError):
        return False
    return bool(r.is_number and r != 0 and r.is_finite)


def _same_list(got: Sequence[sp.Expr], want: Sequence[sp.Expr]) -> bool:
    left = list(got)
    for w in want:
        hit = next((i for i, g in enumerate(left) if _equiv(g, w)), None)
        if hit is None:
            if exact_zero(w):
                continue
            return False
        left.pop(hit)
    return all(exact_zero(g) for g in left)


def _subst(v, value, eqs, sol):
    return ([e.xreplace({v: value}) for e in eqs],
            [(s, x.xreplace({v: value})) for s, x in sol] + [(v, value)])


class _Replay:
    """Replays a zero-set tree from the equations it must solve."""

    def __init__(self, zs: ZeroSet):
        self.zs, self.domain, self.unknowns = zs, zs.domain, zs.unknowns
        self.complete, self.reason = True, ""

    def fail(self, why: str) -> bool:
        self.reason = self.reason or why
        return False

    def node(self, n: Node, eqs, sol) -> bool:
        if not _same_list(n.equations, eqs):
            return self.fail(f"pending equations {n.equations} are not {tuple(eqs)}")
        if len(n.solution) != len(sol) or any(a != b or not exact_zero(x - y) for (a, x), (b, y)
                                              in zip(n.solution, sol)):
            return self.fail("the carried solution does not follow from the steps")
        if n.step is None:
            return (not n.equations or all(exact_zero(e) for e in n.equations)) or \
                self.fail("a leaf with pending equations")
        e = n.step.equation
        rest = list(n.equations)
        hit = next((i for i, g in enumerate(rest) if _equiv(g, e)), None)
        if hit is None:
            return self.fail(f"{e} is not a pending equation")
        rest.pop(hit)
        rule = getattr(self, "_" + n.step.rule.replace("-", "_"), None)
        if rule is None:
            return self.fail(f"unknown step {n.step.rule!r}")
        return rule(n, e, rest, list(sol))

    def _children(self, n, expected) -> bool:
        if len(n.children) != len(expected):
            return self.fail(f"{n.step.rule}: {len(n.children)} branches, expected "
                             f"{len(expected)}")
        return all(self.node(c, eqs, sol) for c, (eqs, sol) in zip(n.children, expected))

    def _unresolved(self, n, e, rest, sol):
        self.complete = False
        return True

    def _identity(self, n, e, rest, sol):
        return (exact_zero(e) or self.fail("not identically zero")) and \
            self._children(n, [(rest, sol)])

    def _nonzero(self, n, e, rest, sol):
        ok = any(f.sign.strict and _equiv(f.expr, e) and exact_zero(f.expr - e)
                 and check_fact(f, self.domain) for f in n.step.facts)
        return (ok or self.fail(f"{e} is not shown nonzero")) and self._children(n, [])

    def _factor(self, n, e, rest, sol):
        c, factors = n.step.detail
        if not (c.is_number and c != 0) or not exact_zero(
                e - c * sp.Mul(*[f**m for f, m in factors])):
            return self.fail(f"{e} is not the product of its factors")
        expected = []
        for f, _m in factors:
            dropped = any(fa.sign.strict and exact_zero(fa.expr - f)
                          and check_fact(fa, self.domain) for fa in n.step.facts)
            if not dropped:
                expected.append(([f, *rest], sol))
        return self._children(n, expected)

    def _power(self, n, e, rest, sol):
        (g,) = n.step.detail
        ok = e.is_Pow and e.exp.is_Rational and e.exp > 0 and exact_zero(e.base - g)
        return (ok or self.fail("not a power")) and self._children(n, [([g, *rest], sol)])

    def _abs_zero(self, n, e, rest, sol):
        (g,) = n.step.detail
        ok = isinstance(e, sp.Abs) and exact_zero(e.args[0] - g)
        return (ok or self.fail("not |g|")) and self._children(n, [([g, *rest], sol)])

    def _kernel_step(self, n, e, rest, sol):
        (d,) = n.step.detail
        ok = zero_kernel_ok(n.step.rule, e, d)
        return (ok or self.fail(f"{e} = 0 is not {d} = 0 by {n.step.rule}")) and \
            self._children(n, [([d, *rest], sol)])

    _monotone_zero = _convex_zero = _kernel_step

    def _odd_zero(self, n, e, rest, sol):
        (g,) = n.step.detail
        sat = sat_argument(e)
        ok = (isinstance(e, _ODD_ZERO) and exact_zero(e.args[0] - g)) or (
            sat is not None and exact_zero(sat[0] - g) and
            (sat[1].is_positive or (sat[1].is_number and bool(sat[1] > 0))))
        return (ok or self.fail("not an odd function of g")) and \
            self._children(n, [([g, *rest], sol)])

    def _sum_of_squares(self, n, e, rest, sol):
        terms = list(n.step.detail)
        facts = list(n.step.facts)
        if len(facts) != len(terms) or not exact_zero(e - sp.Add(*terms)):
            return self.fail("the terms do not add up")
        for t, f in zip(terms, facts):
            if f.expr != t or not check_fact(f, self.domain):
                return self.fail(f"{f.sentence()} not accepted")
        signs = [f.sign for f in facts]
        if not (all(s.nonneg for s in signs) or all(s.nonpos for s in signs)):
            return self.fail("terms of both signs")
        return self._children(n, [([*terms, *rest], sol)])

    def _rewrite(self, n, e, rest, sol):
        (new,) = n.step.detail
        ok = False
        for p in (1, 2):
            try:
                r = sp.simplify(e / new**p)
            except (ZeroDivisionError, TypeError, ValueError):
                continue
            ok = ok or bool(r.is_number and r != 0 and r.is_finite)
        return (ok or self.fail(f"{e} = 0 is not equivalent to {new} = 0")) and \
            self._children(n, [([new, *rest], sol)])

    def _linear(self, n, e, rest, sol):
        v, a, b = n.step.detail
        if v not in self.unknowns or v in a.free_symbols | b.free_symbols or \
                not exact_zero(e - (a * v + b)):
            return self.fail("not linear in the variable")
        nonzero = (a.is_number and a != 0) or any(
            f.sign.strict and exact_zero(f.expr - a) and check_fact(f, self.domain)
            for f in n.step.facts)
        if not nonzero:
            return self.fail(f"the coefficient {a} is not shown nonzero")
        return self._children(n, [_subst(v, -b / a, rest, sol)])

    def _roots(self, n, e, rest, sol):
        v, roots = n.step.detail
        try:
            poly = sp.Poly(e, v)
        except sp.PolynomialError:
            return self.fail("not a polynomial")
        if e.free_symbols - {v} or not all(c.is_Rational for c in poly.all_coeffs()):
            return self.fail("not univariate with rational coefficients")
        if sp.Poly(sp.sqf_part(poly.as_expr()), v).count_roots() != len(roots):
            return self.fail("the number of real roots differs (Sturm)")
        for r in roots:
            ok = poly.eval(r) == 0 if r.is_Rational else (
                isinstance(r, sp.CRootOf) and sp.rem(poly.as_expr(), r.poly.as_expr(), v) == 0)
            if not ok:
                return self.fail(f"{r} is not a root")
        lo, hi = self.domain.interval(v)
        inside = [r for r in roots if bool(r >= lo) and bool(r <= hi)]
        return self._children(n, [_subst(v, r, rest, sol) for r in inside])

    def _cases(self, n, e, rest, sol):
        sw, kind = n.step.detail
        if kind not in PIECES or not splits(e, sw):
            return self.fail(f"the sign of {sw} decides no piecewise term of {e}")
        outer, expected = self.domain, []
        for rel in PIECES[kind]:
            piece = piece_domain(outer, sw, rel)
            if piece is not None:
                eqs = [on_piece(e, sw, rel), *rest] + ([sw] if rel == "==" else [])
                expected.append((piece, eqs))
        if len(n.children) != len(expected):
            return self.fail(f"cases: {len(n.children)} branches for {len(expected)} pieces")
        try:
            for child, (piece, eqs) in zip(n.children, expected):
                self.domain = piece
                if not self.node(child, eqs, sol):
                    return False
        finally:
            self.domain = outer
        return True

    def _trig_zero(self, n, e, rest, sol):
        v, a, b, ks, _radius = n.step.detail
        if not (isinstance(e, sp.sin) and a.is_number and a != 0 and b.is_number and
                exact_zero(e.args[0] - (a * v + b))):
            return self.fail("not sin(a*v + b)")
        lo, hi = self.domain.interval(v)
        if lo.is_finite and hi.is_finite:
            ends = sorted([(a * lo + b) / sp.pi, (a * hi + b) / sp.pi], key=float)
            want = tuple(range(int(sp.ceiling(ends[0])), int(sp.floor(ends[1])) + 1))
            if tuple(int(k) for k in ks) != want:
                return self.fail("the integers k are not those of the interval")
        else:
            v0 = dict(self.zs.center).get(v, sp.Integer(0))
            if len(ks) != 3 or ks[1] - ks[0] != 1 or ks[2] - ks[1] != 1:
                return self.fail("an unbounded periodic step keeps three consecutive k")
            # every omitted root is at least this far from v0
            gap = 2 * sp.pi / abs(a) - abs((ks[1] * sp.pi - b) / a - v0)
            if not (bool(gap > 0) and bool(sp.simplify(self.zs.radius - gap) <= 0)):
                return self.fail("the radius of completeness is not justified")
        return self._children(n, [_subst(v, (k * sp.pi - b) / a, rest, sol) for k in ks])


def check_zero_set(zs: ZeroSet, equations: Sequence[sp.Expr]) -> tuple[bool, bool, str]:
    """(valid, complete, reason): the tree solves exactly ``equations``, every step checked."""
    replay = _Replay(zs)
    ok = replay.node(zs.root, list(equations), [])
    if not ok:
        return False, False, replay.reason
    return True, replay.complete and zs.complete, "every step checked"


def _is_point(b, states, eq) -> bool:
    return not b.free and all(exact_zero(b.solution[s] - eq[s]) for s in states)


def check_family(fam: InvariantFamily, vdot: sp.Expr, field, states,
                 eq: Mapping) -> tuple[bool, str]:
    """The family passes through eq, V-dot vanishes on it, and it is invariant (exact)."""
    sol = dict(fam.solution)
    if set(sol) | set(fam.free) != set(states) or set(sol) & set(fam.free) or not fam.free:
        return False, "not a family of states"
    at_eq = {s: eq[s] for s in fam.free}
    if not all(exact_zero(v.xreplace(at_eq) - eq[s]) for s, v in sol.items()):
        return False, "the equilibrium is not on the family"
    if not exact_zero(_on(vdot, sol)):
        return False, "V-dot does not vanish on the family"
    index = {s: i for i, s in enumerate(states)}
    for s, phi in sol.items():
        d = field[index[s]] - sum((sp.diff(phi, x) * field[index[x]] for x in fam.free),
                                  sp.Integer(0))
        if not exact_zero(_on(d, sol)):
            return False, f"the closed loop leaves the family ({s})"
    return True, "the family is invariant, contains the equilibrium and V-dot = 0 on it"


def check_lasalle(la, field, states, eq: Mapping, vdot_equations) -> tuple[bool, str]:
    """The positive LaSalle claim: M near eq is {eq}, every step re-checked."""
    zs = la.vdot_zero_set
    if zs is None:
        return False, "no zero set"
    valid, complete, why = check_zero_set(zs, vdot_equations)
    if not (valid and complete):
        return False, f"zero set of V-dot: {why if not valid else 'incomplete'}"
    leaves = zs.branches
    if len(leaves) != len(la.settlements):
        return False, "not every branch of {V-dot = 0} was examined"
    for b, st in zip(leaves, la.settlements):
        if st.branch.solution != b.solution:
            return False, "a settlement does not start from its branch"
        ok, why = _check_settlement(st, field, states, eq)
        if not ok:
            return False, why
    return True, "every branch of {V-dot = 0} settles to the equilibrium or away from it"


def _on(expr: sp.Expr, solution: Mapping) -> sp.Expr:
    """``expr`` on the set ``solution``: substitution, and where that gives 0/0 the limit
    (the continuous extension of a removable singularity such as sin(x)/x)."""
    from ..symbolic import guard_removable
    e = guard_removable(expr)
    r = e.xreplace(dict(solution))
    if not r.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
        return r
    for s, v in solution.items():
        nxt = e.subs(s, v)
        e = sp.limit(e, s, v) if nxt.has(sp.nan, sp.zoo, sp.oo, -sp.oo) else nxt
    return e


def _check_settlement(st, field, states, eq) -> tuple[bool, str]:
    index = {s: i for i, s in enumerate(states)}
    b = st.branch
    derivs = []
    for s, phi in b.solution.items():
        d = field[index[s]] - sum((sp.diff(phi, x) * field[index[x]] for x in b.free),
                                  sp.Integer(0))
        derivs.append(_on(d, b.solution))
    if len(derivs) != len(st.derivatives) or not all(
            exact_zero(d - r) for d, r in zip(derivs, st.derivatives)):
        return False, f"the invariance conditions on {b.sentence()} do not match"
    new = [r for r in st.derivatives if not exact_zero(r)]
    if not new:
        if _is_point(b, states, eq):
            return True, ""
        if not b.free:
            return True, ""  # another equilibrium: isolated, at a positive distance
        if b.contains(dict(eq)):
            return False, f"the family {b.sentence()} passes through the equilibrium"
        if all(v.is_polynomial(*b.free) for v in b.solution.values()):
            return True, ""
        return False, f"cannot tell how far {b.sentence()} is from the equilibrium"
    if not b.free:
        return True, ""  # a point that is not an equilibrium is not invariant
    if st.zero_set is None:
        return False, "invariance conditions left unsolved"
    valid, complete, why = check_zero_set(st.zero_set, new)
    if not (valid and complete):
        return False, f"invariance conditions: {why if not valid else 'incomplete'}"
    leaves = st.zero_set.branches
    if len(leaves) != len(st.children):
        return False, "not every solution of the invariance conditions was followed"
    for leaf, child in zip(leaves, st.children):
        merged = {s: as_sympy(v).xreplace(leaf.solution) for s, v in b.solution.items()}
        merged.update(leaf.solution)
        if set(merged) != set(child.branch.solution) or not all(
                exact_zero(merged[s] - child.branch.solution[s]) for s in merged):
            return False, "a child branch does not follow from its parent"
        ok, why = _check_settlement(child, field, states, eq)
        if not ok:
            return False, why
    return True, ""
