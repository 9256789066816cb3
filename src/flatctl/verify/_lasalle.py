"""LaSalle's invariance principle, exactly: the largest invariant set M in {V-dot = 0}.

Z_0 is the zero set of V-dot, a union of branches (solved states phi(free states)). On a
branch S = {x_s = phi_s(x_free)} a solution stays in S only if every defining function
h_s = x_s - phi_s(x_free) has zero derivative along the closed loop:

    L_f h_s = f_s(x) - sum_j d phi_s / d x_j * f_j(x) = 0 on S,

with the free states really free (the derivative of phi is taken, not set to zero). The
nonzero ones are new equations in the free states; solving them (by the checkable steps of
:mod:`flatctl.verify._zero_sets`) gives Z_1, and so on until every branch is invariant
(at most n rounds: each round solves a free state or stops). A branch with no free state
(a point) is invariant iff it is an equilibrium.

The result classifies the invariant branches: the equilibrium itself; other equilibria
(isolated, at a positive distance); families through the equilibrium (they carry
solutions with constant V > 0, so the equilibrium is not asymptotically stable); other
families. Asymptotic stability (local) holds when no branch passes through the
equilibrium except the equilibrium point itself and the zero sets were complete near it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import sympy as sp

from ..symbolic import as_sympy, guard_removable
from ._facts import Domain
from ._zero_sets import Branch, ZeroSet, solve_zero_set

__all__ = ["InvariantBranch", "LaSalle", "Settlement", "largest_invariant_set",
           "restricted_lie_derivatives"]

KINDS = ("equilibrium", "other-equilibrium", "family-through-equilibrium", "family-elsewhere",
         "unknown", "not-invariant")


@dataclass(frozen=True)
class Settlement:
    """One branch, the restricted Lie derivatives on it, and what they lead to.

    A leaf is invariant (every derivative is 0; ``kind`` says what it is) or dropped (a
    point that is not an equilibrium, ``kind == "not-invariant"``); otherwise ``zero_set``
    solves the nonzero derivatives in the free states and ``children`` continue from its
    branches.
    """

    branch: Branch
    derivatives: tuple[sp.Expr, ...]
    kind: str = ""
    zero_set: ZeroSet | None = None
    children: tuple[Settlement, ...] = ()

    def leaves(self):
        if not self.children:
            yield self
        for c in self.children:
            yield from c.leaves()


@dataclass(frozen=True)
class InvariantBranch:
    """One branch of the invariant set and what it is."""

    branch: Branch
    kind: str

    def sentence(self) -> str:
        return f"{self.branch.sentence()}: {self.kind.replace('-', ' ')}"


@dataclass(frozen=True)
class LaSalle:
    """The largest invariant set inside {V-dot = 0} (LaSalle's invariance principle).

    ``asymptotically_stable`` is True when M near the equilibrium is the equilibrium
    alone, False when a family of solutions with constant V passes through it, None when
    a step could not be decided (the verdict is then "unknown").
    """

    zero_set: sp.Basic
    invariant_set: sp.Basic
    asymptotically_stable: bool | None
    steps: tuple[str, ...]
    branches: tuple[InvariantBranch, ...] = ()
    vdot_zero_set: ZeroSet | None = None
    settlements: tuple[Settlement, ...] = ()
    trajectory: str | None = None

    def to_json(self) -> dict:
        return {"invariant_set": str(self.invariant_set),
                "asymptotically_stable": self.asymptotically_stable,
                "branches": [b.sentence() for b in self.branches],
                "trajectory": self.trajectory}


def restrict(expr: sp.Expr, solution: dict) -> sp.Expr:
    """``expr`` on the set ``solution`` (state -> value), removable singularities such as
    sin(x)/x or rho/rho taken at their limit (the closed loop's continuous extension)."""
    e = guard_removable(expr)
    r = e.xreplace(solution)
    if not r.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
        return r
    for s, v in solution.items():
        nxt = e.subs(s, v)
        e = sp.limit(e, s, v) if nxt.has(sp.nan, sp.zoo, sp.oo, -sp.oo) else nxt
    return e


def restricted_lie_derivatives(field, states, branch: Branch) -> list[sp.Expr]:
    """L_f (x_s - phi_s(free)) on the branch, for every solved state s (not simplified)."""
    index = {s: i for i, s in enumerate(states)}
    out = []
    for s, phi in branch.solution.items():
        d = field[index[s]] - sum((sp.diff(phi, x) * field[index[x]] for x in branch.free),
                                  sp.Integer(0))
        out.append(restrict(d, branch.solution))
    return out


def _simplified(e: sp.Expr) -> sp.Expr:
    e = sp.cancel(sp.together(e)) if not e.is_number else e
    if e != 0 and sp.count_ops(e) < 400:
        s = sp.simplify(e)
        # simplify may rewrite sign(x)*sqrt(|x|) as a Piecewise: keep the plainer form
        if not (s.has(sp.Piecewise) and not e.has(sp.Piecewise)):
            e = s
    return e


def _through(branch: Branch, eq: dict) -> bool:
    return branch.contains(eq)


def _classify(branch: Branch, field, states, eq: dict) -> str:
    if branch.is_point():
        point = {s: branch.solution[s] for s in states}
        if all(sp.simplify(point[s] - eq[s]) == 0 for s in states):
            return "equilibrium"
        return "other-equilibrium"
    if _through(branch, eq):
        return "family-through-equilibrium"
    if all(v.is_polynomial(*branch.free) for v in branch.solution.values()):
        return "family-elsewhere"  # a closed graph missing eq: at a positive distance
    return "unknown"


def _settle(branch: Branch, field, states, domain, eq, deadline) -> Settlement | None:
    """The settlement tree of one branch, or None when a step is undecided."""
    if deadline is not None and time.monotonic() > deadline:
        return None
    derivs = tuple(_simplified(d) for d in restricted_lie_derivatives(field, states, branch))
    new = tuple(d for d in derivs if d != 0)
    if not new:
        return Settlement(branch, derivs, _classify(branch, field, states, eq))
    if branch.is_point():
        return Settlement(branch, derivs, "not-invariant")
    sub = solve_zero_set(new, branch.free, domain, center=eq, deadline=deadline)
    if not sub.complete:
        return None
    children = []
    for sb in sub.branches:
        merged = {s: as_sympy(v).xreplace(sb.solution) for s, v in branch.solution.items()}
        merged.update(sb.solution)
        nb = Branch({s: merged[s] for s in states if s in merged},
                    tuple(x for x in states if x not in merged))
        child = _settle(nb, field, states, domain, eq, deadline)
        if child is None:
            return None
        children.append(child)
    return Settlement(branch, derivs, "", sub, tuple(children))


def largest_invariant_set(field, states, zero_set: ZeroSet, eq: dict, domain: Domain, *,
                          deadline: float | None = None) -> LaSalle:
    """LaSalle on {V-dot = 0} given as ``zero_set`` (its tree); ``field`` the closed loop.

    Examples
    --------
    >>> import sympy as sp
    >>> from flatctl.verify._facts import Domain
    >>> from flatctl.verify._zero_sets import solve_zero_set
    >>> x, v = sp.symbols("x v", real=True)
    >>> field = [v, -x - v]                         # mass-spring-damper, V-dot = -v**2
    >>> z = solve_zero_set([v**2], (x, v), Domain({}))
    >>> la = largest_invariant_set(field, (x, v), z, {x: 0, v: 0}, Domain({}))
    >>> la.asymptotically_stable, [b.kind for b in la.branches]
    (True, ['equilibrium'])
    """
    steps = [f"{{V-dot = 0}} = {sp.sstr(zero_set.as_set())}"]
    if not zero_set.complete:
        steps.append("the zero set of V-dot could not be solved completely: undecided")
        return LaSalle(zero_set.as_set(), sp.nan, None, tuple(steps), (), zero_set)
    found: list[InvariantBranch] = []
    settlements: list[Settlement] = []
    for b in zero_set.branches:
        settled = _settle(b, field, states, domain, eq, deadline)
        if settled is None:
            steps.append(f"on {b.sentence()} the invariance conditions could not be solved")
            return LaSalle(zero_set.as_set(), sp.nan, None, tuple(steps), tuple(found),
                           zero_set)
        settlements.append(settled)
        for leaf in settled.leaves():
            if leaf.kind == "not-invariant":
                continue
            found.append(InvariantBranch(leaf.branch, leaf.kind))
            steps.append(f"from {b.sentence()} -> {leaf.branch.sentence()} "
                         f"({leaf.kind.replace('-', ' ')})")
        for node in _inner(settled):
            how = ", ".join(f"{sp.sstr(e)} = 0" for e in node.derivatives if e != 0)
            steps.append(f"  on {node.branch.sentence()} invariance needs {how}")
    kinds = {f.kind for f in found}
    if "unknown" in kinds:
        verdict: bool | None = None
    elif "family-through-equilibrium" in kinds:
        verdict = False
    else:
        verdict = True
    invariant = sp.Or(*[sp.And(*[sp.Eq(s, v) for s, v in f.branch.solution.items()])
                        if f.branch.solution else sp.true for f in found]) if found else sp.false
    if zero_set.radius != sp.oo:
        steps.append(f"(complete within distance {sp.sstr(zero_set.radius)} of the "
                     "equilibrium: further zeros of V-dot lie farther)")
    return LaSalle(zero_set.as_set(), invariant, verdict, tuple(steps), tuple(found), zero_set,
                   tuple(settlements))


def _inner(node: Settlement):
    if node.children:
        yield node
        for c in node.children:
            yield from _inner(c)
