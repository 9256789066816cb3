"""The checker's reading of a case split (:class:`~flatctl.verify._piecewise.ByCases`).

Nothing of the search's pieces is taken on trust: from the claimed expression (V, or V-dot
recomputed by the caller) and the split alone, every piece's domain (the claim's domain
with the piece's constraint s >= 0, s <= 0, s > 0, s < 0 or s = 0) and expression (each
piecewise term decided there replaced by its value) are recomputed with the rules of
:mod:`flatctl.verify._piece_rules`; the pieces of a split are exactly those of its kind,
so they cover the domain (a piece is left out only when its interval is empty); each split
decides a term of the expression it splits; and every leaf's term split is re-checked
against the recomputed expression on the recomputed domain, with the claimed sign.
"""

from __future__ import annotations

from ._checker import check_term_split, exact_zero
from ._facts import Domain, Sign
from ._piece_rules import PIECES, on_piece, piece_domain, splits
from ._piecewise import ByCases, CaseLeaf, CaseSplit

__all__ = ["check_cases"]


def check_cases(cert: ByCases, domain: Domain, claimed, sign: Sign) -> tuple[bool, str]:
    """(accepted, reason): ``claimed`` has ``sign`` on ``domain``, piece by piece."""
    if cert.sign != sign:
        return False, "the pieces have the wrong sign"
    if not exact_zero(cert.target - claimed):
        return False, "the case split is not of the claimed expression"
    count = [0]
    ok, why = _node(cert.tree, claimed, domain, sign, count)
    if not ok:
        return False, why
    return True, f"{count[0]} piece(s), each {sign.value}, checked"


def _node(node, expr, domain: Domain, sign: Sign, count) -> tuple[bool, str]:
    if isinstance(node, CaseLeaf):
        if not exact_zero(node.expr - expr):
            return False, "a piece's expression is not the recomputed one"
        if node.split.sign != sign:
            return False, "a piece's terms have the wrong sign"
        count[0] += 1
        ok, why = check_term_split(node.split, domain, expr)
        return (True, "") if ok else (False, f"on {domain.description}: {why}")
    if not isinstance(node, CaseSplit) or node.kind not in PIECES:
        return False, "not a case split"
    if not splits(expr, node.switch):
        return False, f"the sign of {node.switch} decides no piecewise term"
    pieces = [(d, rel) for rel in PIECES[node.kind]
              if (d := piece_domain(domain, node.switch, rel)) is not None]
    if len(node.children) != len(pieces):
        return False, f"{len(node.children)} pieces given, {len(pieces)} nonempty ones exist"
    for child, (piece, rel) in zip(node.children, pieces):
        ok, why = _node(child, on_piece(expr, node.switch, rel), piece, sign, count)
        if not ok:
            return False, why
    return True, ""
