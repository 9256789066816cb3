"""Case splits for piecewise terms: a sign claim decided piece by piece, as a certificate.

When V or V-dot holds |a|, max, min, sign, Heaviside or the saturation sat(u, L) and no
term split signs it as a whole, the domain is split by the sign of a switching function
(the rules and the pieces: :mod:`flatctl.verify._piece_rules`) until, on every piece, the
expression -- with the decided terms replaced by their values -- is signed by a term split
on the piece's domain (the domain with the piece's constraint). V-dot = x (max(0, x) -
2x) of a leaky ReLU is -x^2 on x >= 0 and -2 x^2 on x <= 0: <= 0 on both.

Owns the certificate (:class:`ByCases`: the split tree, :class:`CaseSplit` nodes and
:class:`CaseLeaf` leaves, each leaf with its :class:`~flatctl.verify._certificates.TermSplit`),
its search (:func:`case_split`) and the zero set of the claimed expression composed from
the leaves (:func:`cases_zero_set`: a ``cases`` step of :mod:`flatctl.verify._zero_sets`
per split, then on each piece the leaf's terms and their zeros), which definiteness ("= 0
only at the equilibrium") and LaSalle use. The checker
(:mod:`flatctl.verify._piecewise_check`) recomputes every piece from the split alone.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import sympy as sp

from ._certificates import TermSplit
from ._facts import Domain, Sign
from ._piece_rules import PIECES, innermost_atom, on_piece, piece_domain, switch
from ._zero_sets import Node, Step, ZeroSet, solve_zero_set

__all__ = ["ByCases", "CaseLeaf", "CaseSplit", "case_split", "cases_zero_set"]

#: Most pieces one split tree may have (beyond: no certificate).
MAX_PIECES = 16


@dataclass(frozen=True)
class CaseLeaf:
    """One piece: the claimed expression there (decided terms replaced) and its split."""

    expr: sp.Expr
    split: TermSplit


@dataclass(frozen=True)
class CaseSplit:
    """Split by the sign of ``switch``: one child per nonempty piece of ``kind``
    ("closed": s >= 0, s <= 0; "open": s > 0, s < 0, s = 0), in that order."""

    switch: sp.Expr
    kind: str
    children: tuple[CaseSplit | CaseLeaf, ...]


@dataclass(frozen=True)
class ByCases:
    """``target`` has ``sign`` on every piece of ``tree``; for a definiteness claim the
    zero set of ``target`` (composed from the pieces) is the equilibrium alone."""

    target: sp.Expr
    sign: Sign
    tree: CaseSplit | CaseLeaf
    zero_set: ZeroSet | None = None

    @property
    def steps(self) -> tuple[str, ...]:
        return tuple(_lines(self.tree, "", self.sign))

    def to_json(self) -> dict:
        return {"type": "case split", "sign": self.sign.value, "tree": _json(self.tree)}


def _lines(node, indent: str, sign: Sign):
    if isinstance(node, CaseLeaf):
        facts = "; ".join(f.sentence() for f in node.split.facts)
        yield f"{indent}{sp.sstr(node.expr)} {sign.value}: {facts}"
        return
    rels = ", ".join(PIECES[node.kind])
    yield f"{indent}split on the sign of {sp.sstr(node.switch)} ({rels} 0)"
    for child in node.children:
        yield from _lines(child, indent + "  ", sign)


def _json(node) -> dict:
    if isinstance(node, CaseLeaf):
        return {"expr": str(node.expr), "terms": node.split.to_json()}
    return {"switch": str(node.switch), "kind": node.kind,
            "pieces": [_json(c) for c in node.children]}


def _leaves(node):
    if isinstance(node, CaseLeaf):
        yield node
        return
    for c in node.children:
        yield from _leaves(c)


Splitter = Callable[[sp.Expr, Domain], "TermSplit | None"]


def case_split(expr: sp.Expr, domain: Domain, split: Splitter,
               depth: int = 0) -> CaseSplit | CaseLeaf | None:
    """A split tree whose every leaf ``split`` signs, or None. ``split(expr, domain)`` is
    the caller's term split on a piece (the sign it wants is the caller's)."""
    here = split(expr, domain)
    if here is not None:
        return CaseLeaf(expr, here)
    atom = innermost_atom(expr)
    if atom is None or depth > 4:
        return None
    got = switch(atom)
    if got is None:
        return None
    s, kind = got
    children = []
    for rel in PIECES[kind]:
        piece = piece_domain(domain, s, rel)
        if piece is None:
            continue
        child = case_split(on_piece(expr, s, rel), piece, split, depth + 1)
        if child is None:
            return None
        children.append(child)
    tree = CaseSplit(s, kind, tuple(children))
    return tree if sum(1 for _ in _leaves(tree)) <= MAX_PIECES else None


def cases_zero_set(target: sp.Expr, tree: CaseSplit | CaseLeaf, unknowns, domain: Domain,
                   *, center=None, deadline=None) -> ZeroSet:
    """The zero set of ``target`` from the split: a ``cases`` step per split, then on
    each piece ``target`` as the sum of the leaf's signed terms, which vanish together."""
    state = {"complete": True, "radius": sp.oo, "notes": []}

    def build(expr, node, dom, extra) -> Node:
        if isinstance(node, CaseLeaf):
            terms, facts = node.split.terms, node.split.facts
            sub = solve_zero_set((*terms, *extra), unknowns, dom, center=center,
                                 deadline=deadline)
            state["complete"] = state["complete"] and sub.complete
            state["radius"] = sp.Min(state["radius"], sub.radius)
            if sub.note:
                state["notes"].append(sub.note)
            return Node((expr, *extra), (),
                        Step("sum-of-squares", expr, tuple(terms), tuple(facts)), (sub.root,))
        children: list[Node] = []
        for rel in PIECES[node.kind]:
            piece = piece_domain(dom, node.switch, rel)
            if piece is None:
                continue
            child = node.children[len(children)]
            more = (node.switch,) if rel == "==" else ()   # the piece s = 0 carries s = 0
            children.append(build(on_piece(expr, node.switch, rel), child, piece,
                                  (*extra, *more)))
        return Node((expr, *extra), (), Step("cases", expr, (node.switch, node.kind)),
                    tuple(children))

    root = build(target, tree, domain, ())
    return ZeroSet((target,), tuple(unknowns), domain, root, bool(state["complete"]),
                   state["radius"], tuple((center or {}).items()), "; ".join(state["notes"]))
