"""Certificates: the data behind every claim of the verifier (exact, inspectable).

A :class:`Claim` names what is claimed (``"V positive definite"``, ``"V-dot <= 0"``, ...),
what the search concluded (``holds``: True, False with a counterexample, None when
unknown), the certificate object, and the checker's verdict on it (``accepted``). The
certificate types:

- :class:`Identity` -- ``lhs == rhs`` exactly (V-dot identically zero, f(eq) = 0, V(eq) = 0);
- :class:`TermSplit` -- ``target == sum(terms)`` exactly, each term with a
  :class:`~flatctl.verify._facts.SignFact` of one sign;
- :class:`QuadraticCertificate` -- ``target == (x - x0)^T Q (x - x0)`` with the pivots of
  Q's LDL^T each signed by a fact (definite forms, also with symbolic parameters);
- :class:`~flatctl.verify._gram.SOSCertificate` -- sums of squares with exact rational Gram
  matrices (and S-procedure multipliers for regions and parameter constraints);
- :class:`~flatctl.verify._zero_sets.ZeroSet` -- the real zero set as a tree of checkable
  steps;
- :class:`~flatctl.verify._lasalle.LaSalle` -- the invariant set, round by round;
- :class:`InvariantFamily` -- a family of solutions through the equilibrium on which V-dot
  vanishes (so the equilibrium is not asymptotically stable);
- :class:`~flatctl.verify._counterexamples.Counterexample` -- an exact point refuting a sign;
- :class:`~flatctl.verify._piecewise.ByCases` -- a case split of piecewise terms, a term
  split on every piece;
- :class:`~flatctl.verify._multipliers.ByMultiplier` -- a sum of squares of m * p with m
  > 0 off the equilibrium;
- :class:`~flatctl.verify._strictness.ByLocalDecrease` -- V-dot < 0 on a ball about the
  equilibrium except there.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import sympy as sp

from ._facts import Sign, SignFact

if TYPE_CHECKING:
    from ._box_certificates import NegativeOnBoxCertificate
    from ._gram import SOSCertificate
    from ._zero_sets import ZeroSet

__all__ = ["ByBox", "ByGram", "ByTerms", "ByZeroSet", "Claim", "Identity", "InvariantFamily",
           "QuadraticCertificate", "TermSplit", "ZeroPoint"]


@dataclass(frozen=True)
class Identity:
    """``lhs == rhs`` for all values of the symbols (checked exactly), component by
    component when both are tuples; ``at`` is a point to substitute first (removable
    singularities taken at their limit)."""

    lhs: Any
    rhs: Any
    at: tuple[tuple[sp.Symbol, sp.Expr], ...] = ()

    def to_json(self) -> dict:
        return {"type": "identity", "lhs": str(self.lhs), "rhs": str(self.rhs)}


@dataclass(frozen=True)
class TermSplit:
    """``target == sum(terms)`` with every term's sign fact implying ``sign``."""

    target: sp.Expr
    terms: tuple[sp.Expr, ...]
    facts: tuple[SignFact, ...]
    sign: Sign
    form: str = "simplified"

    def to_json(self) -> dict:
        return {"type": "terms", "form": self.form, "sign": self.sign.value,
                "terms": [f.to_json() for f in self.facts]}

    def lines(self) -> list[str]:
        out = [f"split {self.form} into {len(self.terms)} term(s), each {self.sign.value}:"]
        for f in self.facts:
            out.append(f"  {sp.sstr(f.expr)} {f.sign.value}: " + "; ".join(f.reasons()))
        return out


@dataclass(frozen=True)
class QuadraticCertificate:
    """``target == z^T Q z`` with z = x - x0 and Q's LDL^T pivots signed by facts."""

    target: sp.Expr
    variables: tuple[sp.Symbol, ...]
    center: tuple[sp.Expr, ...]
    matrix: sp.ImmutableMatrix
    pivots: tuple[SignFact, ...]

    def to_json(self) -> dict:
        return {"type": "quadratic", "variables": [str(v) for v in self.variables],
                "matrix": [[str(q) for q in row] for row in self.matrix.tolist()],
                "pivots": [p.to_json() for p in self.pivots]}


@dataclass(frozen=True)
class InvariantFamily:
    """Solutions with V-dot = 0 through the equilibrium: ``x_s = phi_s(free)``.

    The checker verifies exactly: the equilibrium lies on the family, V-dot vanishes on
    it, and the closed loop is tangent to it (the family is invariant).
    """

    solution: tuple[tuple[sp.Symbol, sp.Expr], ...]
    free: tuple[sp.Symbol, ...]
    trajectory: str | None = None

    def to_json(self) -> dict:
        return {"type": "invariant family", "solution": {str(s): str(v) for s, v in
                                                         self.solution},
                "free": [str(s) for s in self.free], "trajectory": self.trajectory}


@dataclass(frozen=True)
class Claim:
    """One claim, its certificate, and the checker's verdict.

    ``holds``: True when a certificate was found, False when a counterexample (or an
    invariant family, a nonzero value) refutes it, None when unknown. ``accepted`` is the
    independent checker's verdict on ``certificate``; a claim counts only when both agree.
    """

    name: str
    statement: str
    holds: bool | None
    certificate: Any = None
    accepted: bool = False
    note: str = ""
    method: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def established(self) -> bool | None:
        """True: shown and checked. False: refuted and checked. None: neither."""
        if self.certificate is None or not self.accepted or self.holds is None:
            return None
        return self.holds

    def details(self) -> list[str]:
        """The certificate in words (the facts used, the zero set, the steps)."""
        cert, out = self.certificate, []
        split = getattr(cert, "split", None)
        if isinstance(split, TermSplit):
            out += split.lines()
        zs = getattr(cert, "zero_set", None)
        if zs is not None and hasattr(zs, "branches"):
            out.append(f"zero set: {sp.sstr(zs.as_set())}")
        if hasattr(cert, "steps"):
            out += list(cert.steps)
        if isinstance(cert, QuadraticCertificate):
            out.append(f"Q = {sp.sstr(cert.matrix)}; pivots: "
                       + ", ".join(p.sentence() for p in cert.pivots))
        sos = getattr(cert, "sos", None)
        if sos is not None:
            out.append(f"sum of squares: {len(sos.blocks)} Gram block(s), margin {sos.margin}")
        return out

    def to_json(self) -> dict:
        cert = self.certificate
        return {"claim": self.name, "statement": self.statement, "holds": self.holds,
                "checked": bool(self.accepted), "method": self.method, "note": self.note,
                "certificate": cert.to_json() if hasattr(cert, "to_json") else None}


@dataclass(frozen=True)
class ByTerms:
    """A term split, and (for definiteness) the exact zero set of its terms."""

    split: TermSplit
    zero_set: ZeroSet | None = None   # of the terms

    def to_json(self) -> dict:
        out = self.split.to_json()
        if self.zero_set is not None:
            out["zero_set"] = str(self.zero_set.as_set())
        return out


@dataclass(frozen=True)
class ByZeroSet:
    """V-dot < 0 away from the equilibrium: V-dot <= 0 by ``source`` (whose certificate
    also gives the equations of {V-dot = 0}), and the exact zero set of those equations
    is the equilibrium alone."""

    source: Any                     # ByTerms | ByGram | Identity
    zero_set: ZeroSet

    def to_json(self) -> dict:
        return {"type": "zero set", "source": self.source.to_json(),
                "zero_set": str(self.zero_set.as_set())}


@dataclass(frozen=True)
class ByGram:
    """A sum-of-squares certificate of ``numerator`` (times the sign of the denominator):
    the claim's expression is ``numerator / denominator`` with the denominator signed."""

    sos: SOSCertificate             # of -numerator or numerator
    numerator: sp.Expr
    denominator: sp.Expr
    denominator_fact: SignFact | None
    negated: bool                   # the SOS is of -numerator

    def to_json(self) -> dict:
        return {"type": "sum of squares", "numerator": str(self.numerator),
                "denominator": str(self.denominator), "sos": self.sos.to_json()}


@dataclass(frozen=True)
class ByBox:
    """A branch-and-bound interval certificate that ``sign * expr < 0`` on the region."""

    box: NegativeOnBoxCertificate
    negated: bool                   # the certificate is of -expr (a positivity claim)
    enclosure: Any = None           # certificate that the sublevel component is in the box

    def to_json(self) -> dict:
        return {"type": "interval branch and bound", "negated": self.negated,
                "leaves": len(getattr(self.box, "leaves", ()))}


@dataclass(frozen=True)
class ZeroPoint:
    """``expr == 0`` exactly at ``point``, which is not the equilibrium (refutes a strict
    claim such as V > 0 or V-dot < 0 away from the equilibrium)."""

    expr: sp.Expr
    point: tuple[tuple[sp.Symbol, sp.Expr], ...]

    def to_json(self) -> dict:
        return {"type": "zero point", "point": {str(s): str(v) for s, v in self.point}}
