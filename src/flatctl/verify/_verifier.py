"""Lyapunov verification: every claim with a certificate, every certificate re-checked.

For Example 3.2.1 -- the polar unicycle (3.9), the candidate (3.10) and the law (3.11) --
:func:`verify_lyapunov` derives V-dot = -k1 rho^2 cos(alpha)^2 - k2 alpha^2, certifies it
term by term (k1, k2 > 0, squares >= 0: negative semidefinite) and completes the proof
with LaSalle: on rho = 0, alpha = 0 the closed loop gives alpha-dot = -k1 k3 delta, so
only the origin is invariant and the origin is asymptotically stable.

The same steps run for any system, V and law, globally (all states within the declared
domains) or on a region:

1. the equilibrium is one (f(x_eq) = 0) and V(x_eq) = 0;
2. V-dot identically zero? (a conserved V: stable, and LaSalle decides);
3. V positive definite: term by term (monotone and convex facts for log, roots and exp
   included) with the zero set solved exactly, piece by piece for piecewise terms, a
   definite quadratic form, or a sum of squares (also times a positivity multiplier);
   otherwise a counterexample (an exact point);
4. V-dot <= 0: term by term, a case split for |a|, max, min, sign, Heaviside and sat, a
   quadratic form, a sum of squares (S-procedure on the region), interval arithmetic on a
   bounded region; otherwise a counterexample; failing both, a sum of squares times a
   multiplier |x - x_eq|^2 or (1 + |x - x_eq|^2)^k (Motzkin);
5. V-dot < 0 away from the equilibrium: its exact zero set, or a strict certificate (a sum
   of squares with a margin on the region);
6. otherwise LaSalle: the largest invariant set in {V-dot = 0}, exactly; failing that, an
   invariant coordinate family through x_eq (not asymptotically stable), or V-dot < 0 on
   a ball about x_eq except there (asymptotically stable).

Each claim's certificate goes to the independent checker (:mod:`flatctl.verify._checker`);
"proven" only when it accepts. Every step runs under a time budget; what runs out or
cannot be decided is "unknown", naming the step.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from enum import Enum

import sympy as sp

from ..errors import ModelError
from ..symbolic import System
from ._budget import DEFAULT_TIMEOUT, Budget
from ._certificates import Claim, ZeroPoint
from ._lasalle import LaSalle
from ._problem import Problem, prepare
from ._claim_check import check_claim
from ._claim_domain import value_at
from ._claim_domain import INV
from ._invariance import invariance_claim
from ._proofs import (
    equilibrium_claims,
    lasalle_claim,
    positivity_claim,
    vdot_definite_claim,
    vdot_sign_claim,
)
from ._refutation import Counterexample
from ._regions import Region

__all__ = ["LyapunovResult", "Verdict", "verify_lyapunov"]


class Verdict(str, Enum):
    """The sign of V-dot, in the words users read."""

    NEGATIVE_DEFINITE = "negative definite"
    NEGATIVE_SEMIDEFINITE = "negative semidefinite"
    IDENTICALLY_ZERO = "identically zero"
    INDEFINITE = "indefinite"
    UNKNOWN = "unknown"


def _claim(claims, name) -> Claim | None:
    return next((c for c in claims if c.name == name), None)


@dataclass(frozen=True)
class LyapunovResult:
    """What :func:`verify_lyapunov` found: the claims, their certificates and verdicts.

    ``proven`` (stable in the sense of Lyapunov) is True only when the checker accepted
    every one of: x_eq is an equilibrium, V(x_eq) = 0, V positive definite and V-dot <= 0,
    all on ``region`` (global: all states within the declared domains; the claims are then
    about the equilibrium, and global asymptotic stability would also need V radially
    unbounded, which is not claimed). ``asymptotically_stable`` additionally needs V-dot
    < 0 away from the equilibrium, or LaSalle's invariant set near it to be the
    equilibrium alone; it is False when an invariant family through the equilibrium was
    found and checked, None when undecided.
    """

    system: System
    V: sp.Expr
    law: dict
    vdot_raw: sp.Expr
    vdot: sp.Expr
    verdict: Verdict
    claims: tuple[Claim, ...]
    counterexample: Counterexample | None
    lasalle: LaSalle | None
    equilibrium: dict
    region: Region
    vdot_identically_zero: bool
    unknown_steps: tuple[str, ...] = ()

    def __post_init__(self):
        cex = self.counterexample
        negative = self.verdict in (Verdict.NEGATIVE_DEFINITE, Verdict.NEGATIVE_SEMIDEFINITE,
                                    Verdict.IDENTICALLY_ZERO)
        if negative and cex is not None and cex.quantity == "vdot":
            raise ModelError("A V-dot counterexample contradicts a negative verdict.")

    # ------------------------------------------------------------ verdicts
    def claim(self, name: str) -> Claim | None:
        """The claim of that name (``"V positive definite"``, ``"V-dot <= 0"``, ...)."""
        return _claim(self.claims, name)

    def _established(self, name: str) -> bool | None:
        c = self.claim(name)
        return None if c is None else c.established

    @property
    def V_positive_definite(self) -> bool | None:
        return self._established("V positive definite")

    @property
    def V_reason(self) -> str:
        c = self.claim("V positive definite")
        return "" if c is None else c.note

    @property
    def proven(self) -> bool:
        """Stable (Lyapunov): the four claims shown and checked, and -- when the claims are
        made on a set whose boundary passes through x_eq (declared state signs, state
        domains, a box region's face) -- that set shown forward invariant near x_eq."""
        core = all(self._established(n) is True for n in
                   ("equilibrium", "V(eq) = 0", "V positive definite", "V-dot <= 0"))
        if self.claim(INV) is None:          # x_eq interior to the set (or no set at all)
            return core
        return core and self._established(INV) is True

    @property
    def invariant_set_shown(self) -> bool | None:
        """Whether the claims' set is forward invariant near x_eq: None when x_eq is
        interior to it (nothing to show) or not decided; True shown; False the flow leaves
        it (a checked point)."""
        return self._established(INV)

    @property
    def asymptotically_stable(self) -> bool | None:
        """True: shown. False: shown not to be (an invariant family through the
        equilibrium). None: not shown either way -- a refuted candidate V says nothing about
        the system itself."""
        if not self.proven:
            return None
        if self._established("V-dot < 0 away from the equilibrium") is True:
            return True
        las = self._established("LaSalle: invariant set is the equilibrium")
        if las is True:
            return True
        if self._established("not asymptotically stable") is True:
            return False
        return None

    @property
    def status(self) -> str:
        """``'proven'``, ``'refuted'`` (a checked counterexample) or ``'unknown'``."""
        if self.proven:
            return "proven"
        if any(c.established is False for c in self.claims
               if c.name in ("equilibrium", "V(eq) = 0", "V positive definite", "V-dot <= 0")):
            return "refuted"
        return "unknown"

    @property
    def certificate(self) -> tuple[str, ...]:
        """The claims in words, with how each was shown and checked."""
        lines = []
        for c in self.claims:
            mark = {True: "shown", False: "refuted", None: "unknown"}[c.established]
            lines.append(f"{c.name}: {mark}" + (f" by {c.method}" if c.method else "")
                         + (" (checked)" if c.accepted else "") + (f" -- {c.note}" if c.note
                                                                   else ""))
            lines += [f"  {d}" for d in c.details()]
        lines += [f"unknown: {s}" for s in self.unknown_steps]
        return tuple(lines)

    def to_json(self) -> dict:
        method = ", ".join(sorted({c.method for c in self.claims if c.method and c.accepted}))
        return {
            "system": self.system.name,
            "states": list(self.system.state_names),
            "V": str(self.V),
            "vdot": str(self.vdot),
            "verdict": self.verdict.value,
            "V_positive_definite": self.V_positive_definite,
            "V_reason": self.V_reason,
            "certificate": list(self.certificate),
            "counterexample": None if self.counterexample is None
            else self.counterexample.to_json(),
            "lasalle": None if self.lasalle is None else self.lasalle.to_json(),
            "equilibrium": {s.name: str(v) for s, v in self.equilibrium.items()},
            "region": self.region.to_json(self.proven, method),
            "vdot_identically_zero": self.vdot_identically_zero,
            "status": self.status,
            "stable": self.proven,
            "asymptotically_stable": self.asymptotically_stable,
            "claims": [c.to_json() for c in self.claims],
            "unknown_steps": list(self.unknown_steps),
        }

    def latex(self) -> str:
        lines = [rf"V = {sp.latex(self.V)}", rf"\dot V = {sp.latex(self.vdot)}",
                 rf"\text{{verdict: }} \dot V \text{{ {self.verdict.value}}}",
                 rf"\text{{status: {self.status}; asymptotically stable: "
                 rf"{self.asymptotically_stable}}}"]
        if self.lasalle is not None:
            lines.append(rf"\text{{LaSalle: largest invariant set }} "
                         rf"{sp.latex(self.lasalle.invariant_set)}")
        return r"\begin{aligned}" + r" \\ ".join("&" + s for s in lines) + r"\end{aligned}"

    def _repr_latex_(self) -> str:
        return f"$${self.latex()}$$"

    def __repr__(self) -> str:
        return (f"LyapunovResult({self.system.name!r}, status={self.status!r}, verdict="
                f"{self.verdict.value!r}, asymptotically_stable={self.asymptotically_stable},"
                f" region={self.region.kind!r})")


def _verdict(claims, identically_zero: bool) -> Verdict:
    sign, definite = _claim(claims, "V-dot <= 0"), _claim(
        claims, "V-dot < 0 away from the equilibrium")
    if sign is not None and sign.established is False:
        return Verdict.INDEFINITE
    if sign is None or sign.established is not True:
        return Verdict.UNKNOWN
    if identically_zero:
        return Verdict.IDENTICALLY_ZERO
    if definite is not None and definite.established is True:
        return Verdict.NEGATIVE_DEFINITE
    return Verdict.NEGATIVE_SEMIDEFINITE


def _first_counterexample(claims, pb: Problem) -> Counterexample | None:
    """The first checked counterexample, with both V and V-dot filled in at its point."""
    for name in ("V positive definite", "V-dot <= 0"):
        c = _claim(claims, name)
        if c is None or c.established is not False:
            continue
        cex = c.certificate
        if isinstance(cex, ZeroPoint) and cex.point:
            cex = _zero_point_counterexample(cex, pb)
        if isinstance(cex, Counterexample):
            point = dict(cex.point)
            values = [_float_at(expr, point) for expr in (pb.V, pb.vdot_raw)]
            return dataclasses.replace(cex, V=values[0], vdot=values[1])
    return None


def _float_at(expr: sp.Expr, point: dict) -> float | None:
    """``expr`` at the exact point to 30 digits, for display (no simplification: at a
    point with long rationals sympy.simplify of exp and log terms can run for minutes);
    a removable singularity is taken at its limit."""
    from ..symbolic import guard_removable
    e = guard_removable(sp.sympify(expr)).xreplace(point)
    if e.has(sp.nan, sp.zoo, sp.oo, -sp.oo):
        e = value_at(expr, point)
    try:
        v = sp.N(e, 30)
    except (TypeError, ValueError, ArithmeticError):
        return None
    return float(v) if v.is_number and v.is_real and v.is_finite else None


def _zero_point_counterexample(zp: ZeroPoint, pb: Problem) -> Counterexample:
    point = dict(zp.point)
    dist = float(sp.sqrt(sum((point.get(s, pb.eq[s]) - pb.eq[s]) ** 2 for s in pb.states)))
    return Counterexample({s.name: float(point.get(s, pb.eq[s])) for s in pb.states},
                          {p.name: float(point.get(p, 1)) for p in pb.parameters}, "V", 0.0,
                          "0", tuple(zp.point), dist, V=0.0)


def verify_lyapunov(sys: System, V, law=None, assumptions=None, *, equilibrium=None,
                    region=None, domain=(), seed: int = 0,
                    timeout: float | None = DEFAULT_TIMEOUT) -> LyapunovResult:
    """Verify a Lyapunov candidate ``V`` for ``sys`` under the feedback ``law``.

    Parameters
    ----------
    sys : System
        The system; its parameters' assumptions (positive, nonnegative) are used.
    V : sympy expression
        Candidate in states and parameters.
    law : mapping, optional
        ``{input: expression in states and parameters}``; every input once (omit for a
        system without inputs).
    assumptions : mapping or sequence, optional
        ``{name: 'positive' | 'nonnegative' | 'real'}`` overriding the declared ones,
        and/or relations in the parameters (``[rho < 1, a*b > 1]``, sympy relationals).
    equilibrium : mapping, optional
        ``{state: value}``; default the origin.
    region : Region or None
        Where the claims are made: None (global, within the state domains),
        ``Region.ball(r)``, ``Region.box({"x": (lo, hi)})``, ``Region.sublevel(c)``.
    domain : sequence of relations, optional
        State domains, e.g. ``[x > -1]`` (sympy relationals in states and parameters).
    seed : int
        Seed of the counterexample search.
    timeout : float or None
        Seconds for the whole verification (default 20); steps that run out are
        "unknown" (``result.unknown_steps`` names them).

    Returns
    -------
    LyapunovResult

    Examples
    --------
    >>> from flatctl.laws import pose_law, pose_lyapunov, pose_system
    >>> polar = pose_system()
    >>> res = verify_lyapunov(polar, pose_lyapunov(polar), pose_law(polar))
    >>> res.vdot
    -alpha**2*k2 - k1*rho**2*cos(alpha)**2
    >>> res.verdict.value, res.asymptotically_stable
    ('negative semidefinite', True)
    """
    budget = Budget(timeout)
    pb = prepare(sys, V, law, assumptions, equilibrium, Region.parse(region), domain, budget)
    claims = list(equilibrium_claims(pb))
    if all(c.holds for c in claims):
        inv = budget.run("the declared set is forward invariant", invariance_claim, pb,
                         default=Claim(INV, "the declared set is forward invariant near x_eq",
                                       None, note="out of time"))
        if inv is not None:
            claims.append(inv)
        claims += _sign_claims(pb, budget, seed)
    checked = tuple(check_claim(c, pb) for c in claims)
    steps = tuple(budget.exhausted) + pb.notes + tuple(pb.failures)
    inv = _claim(checked, INV)
    if inv is not None and inv.established is not True:
        steps += (f"{INV}: {inv.note or 'not shown'}",)
    return LyapunovResult(
        pb.system, pb.V, pb.law, pb.vdot_raw, pb.vdot, _verdict(checked, pb.identically_zero),
        checked, _first_counterexample(checked, pb), _lasalle_of(checked), pb.eq, pb.region,
        pb.identically_zero, steps)


def _lasalle_of(claims) -> LaSalle | None:
    for c in claims:
        if isinstance(c.certificate, LaSalle):
            return c.certificate
        if isinstance(c.extra.get("lasalle"), LaSalle):
            return c.extra["lasalle"]
    return None


def _sign_claims(pb: Problem, budget: Budget, seed: int) -> list[Claim]:
    out = []
    pd = budget.run("V positive definite", positivity_claim, pb, seed,
                    default=Claim("V positive definite", "V > 0 away from the equilibrium",
                                  None, note="out of time"))
    out.append(pd)
    sign = budget.run("V-dot <= 0", vdot_sign_claim, pb, seed,
                      default=Claim("V-dot <= 0", "V-dot <= 0", None, note="out of time"))
    out.append(sign)
    if sign.holds is not True:
        return out
    definite = budget.run("V-dot < 0 away from the equilibrium", vdot_definite_claim, pb,
                          sign, default=None)
    if definite is not None:
        out.append(definite)
    if (definite is None or definite.holds is not True) and pd.holds is True:
        las = budget.run("LaSalle", lasalle_claim, pb, sign, default=None)
        if las is not None:
            out.append(las)
    return out

