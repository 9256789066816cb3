"""Regions of attraction: the largest sublevel set {V <= c} that can be certified.

:func:`estimate_region` finds the largest c (bisection on rational c) for which

- polynomial and rational systems: a sum of squares with the S-procedure shows
  V-dot < 0 on {V <= c} minus the equilibrium (``-V-dot - eps|x|^2 = s0 + lambda (c - V)``,
  exact rational Gram matrices, :func:`flatctl.verify._sos.max_sublevel`);
- other analytic systems: interval branch and bound shows the component of {V <= c}
  around the equilibrium inside a box and V-dot < 0 on it minus the equilibrium
  (:func:`flatctl.verify._boxes.max_sublevel_interval`);
- V-dot only semidefinite (an energy with damping on part of the states): the component
  of {V <= c} lies in a box (interval certificate) on which the full verification -- V
  positive definite, V-dot <= 0 and LaSalle's invariant set being the equilibrium alone --
  is proven; then {V <= c} is positively invariant and every solution in it converges.

Every certificate is re-checked by its independent checker; V is also certified positive
definite near the equilibrium (so the component is a neighbourhood shrinking to it).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from fractions import Fraction

import sympy as sp

from ..errors import ModelError
from ..symbolic import System, as_sympy
from ._budget import DEFAULT_TIMEOUT, Budget, attempt
from ._problem import Problem, prepare
from ._regions import Region

__all__ = ["RegionEstimate", "estimate_region"]

METHODS = ("auto", "sos", "interval", "lasalle")


@dataclass(frozen=True)
class RegionEstimate:
    """The certified sublevel c of V (or None), the method, and its checked certificate."""

    system: System
    V: sp.Expr
    c: Fraction | None
    method: str
    certificate: object | None
    checked: bool
    note: str = ""
    seconds: float = 0.0
    verification: object | None = field(default=None, repr=False)

    @property
    def region(self) -> Region | None:
        return None if self.c is None else Region.sublevel(sp.Rational(self.c.numerator,
                                                                       self.c.denominator))

    def to_json(self) -> dict:
        return {"region": {"kind": "sublevel", "value": None if self.c is None else
                           float(self.c), "certified": bool(self.checked),
                           "method": self.method},
                "c_exact": None if self.c is None else str(self.c), "note": self.note,
                "seconds": self.seconds}

    def __repr__(self) -> str:
        c = "none" if self.c is None else f"{float(self.c):.6g}"
        return (f"RegionEstimate({self.system.name!r}, c={c}, method={self.method!r}, "
                f"checked={self.checked})")


def _fixed_parameters(sys: System, V, law, params) -> tuple[System, sp.Expr, dict]:
    """The system, V and law with the parameters replaced by exact numbers."""
    if not sys.parameters:
        return sys, V, law
    params = dict(params or {})
    missing = [p for p in sys.parameter_names if p not in params]
    if missing:
        raise ModelError(f"estimate_region needs numbers for the parameters {missing} of "
                         f"{sys.name!r}: a region depends on them. Fix: params={{"
                         + ", ".join(f"'{m}': ..." for m in missing) + "} (CLI: --param "
                         "NAME=VALUE).")
    values = {}
    for p in sys.parameters:
        v = params[p.name]
        if isinstance(v, bool):
            raise ModelError(f"parameter {p.name!r} must be a number; got {v!r}.")
        if isinstance(v, float) and not math.isfinite(v):
            raise ModelError(f"parameter {p.name!r} must be a finite number; got {v!r}.")
        exact = sp.Rational(str(v)) if isinstance(v, float) else \
            as_sympy(v, f"parameter {p.name!r}")
        if not (exact.is_number and exact.is_real and exact.is_finite):
            raise ModelError(f"parameter {p.name!r} must be a finite number; got {v!r}.")
        if p.is_positive and not bool(exact > 0):
            raise ModelError(f"parameter {p.name!r} is declared positive; got {v!r}.")
        values[p] = exact
    fixed = System.create(sys.name, sys.states, sys.inputs,
                          [e.xreplace(values) for e in sys.f])
    law_f = {fixed[u.name]: as_sympy(e).xreplace(values) for u, e in sys.law(law or {}).items()}
    return fixed, sys.expr(V, "V", allow_inputs=False).xreplace(values), law_f


def _strict_method(pb: Problem) -> str | None:
    """'sos' or 'interval' when V-dot is negative definite to second order at eq, else None."""
    H = sp.hessian(pb.vdot, pb.states).xreplace(pb.eq)
    try:
        if not all(v.is_number for v in H) or not (-H).is_positive_definite:
            return None
    except (TypeError, ValueError):
        return None
    num, den = sp.fraction(sp.cancel(sp.together(pb.vdot)))
    if num.is_polynomial(*pb.states) and pb.V.is_polynomial(*pb.states) and (
            den.is_number or den.is_polynomial(*pb.states)):
        return "sos"
    return "interval"


def estimate_region(sys: System, V, law=None, assumptions=None, *, equilibrium=None,
                    params=None, domain=(), method: str = "auto",
                    timeout: float | None = DEFAULT_TIMEOUT) -> RegionEstimate:
    """The largest certified c such that {V <= c} (the component around the equilibrium)
    is a region of attraction.

    Parameters
    ----------
    sys, V, law, assumptions, equilibrium, domain
        As for :func:`verify_lyapunov`.
    params : mapping, optional
        Values of the system's parameters (a region depends on them).
    method : {"auto", "sos", "interval", "lasalle"}
        "auto": a sum of squares for polynomial and rational systems, interval branch and
        bound otherwise, and the LaSalle box method when V-dot is only semidefinite.
    timeout : float or None
        Seconds for the whole search (default 20).

    Returns
    -------
    RegionEstimate
        ``c`` is None when nothing could be certified (``note`` says why).

    Examples
    --------
    >>> import sympy as sp
    >>> from flatctl.symbolic import System
    >>> x = sp.Symbol("x", real=True)
    >>> est = estimate_region(System.create("cubic", ["x"], [], [-x + x**3]), x**2)
    >>> est.method, est.checked, 0.99 < float(est.c) < 1
    ('sum of squares (S-procedure)', True, True)
    """
    if method not in METHODS:
        raise ModelError(f"method must be one of {METHODS}; got {method!r}.")
    start = time.monotonic()
    budget = Budget(timeout)
    if isinstance(sys, System) and sys.is_discrete:
        raise ModelError(f"estimate_region of the discrete-time model {sys.name!r}: a map may "
                         "jump from the component of {V <= c} around x_eq to another one, so "
                         "the largest c with Delta V < 0 there is not an estimate by itself "
                         "(not derived). Fix: verify_lyapunov(..., region=Region.sublevel(c)) "
                         "for local claims, or estimate_roa_sampled (simulated).")
    sys, V, law = _fixed_parameters(sys, V, law, params)
    pb = prepare(sys, V, law, assumptions, equilibrium, Region(), domain, budget)
    if not all(pb.eq[s].is_Rational for s in pb.states):
        raise ModelError("estimate_region needs an equilibrium with rational coordinates.")
    chosen = _strict_method(pb) if method == "auto" else method
    runner = {"sos": _by_sos, "interval": _by_interval}.get(chosen or "lasalle", _by_lasalle)
    est = runner(pb, budget)
    return _finish(est, time.monotonic() - start)


def _finish(est: RegionEstimate, seconds: float) -> RegionEstimate:
    from dataclasses import replace
    return replace(est, seconds=seconds)


def _by_sos(pb: Problem, budget: Budget) -> RegionEstimate:
    from ._gram import check_sos
    from ._sos import max_sublevel
    num, den = sp.fraction(sp.cancel(sp.together(pb.vdot)))
    if not den.is_number:
        from ._sign_search import find_fact
        fact = find_fact(den, pb.domain)
        if fact is None or not fact.sign.strict:
            return _none(pb, "sum of squares (S-procedure)", "the denominator of V-dot has "
                         "no known sign")
        if fact.sign.name == "NEGATIVE":
            num = -num
    elif den < 0:
        num = -num
    center = {s: pb.eq[s] for s in pb.states}
    found = attempt("the sum-of-squares search", max_sublevel, sp.expand(-num), pb.V,
                    pb.states, center, deadline=budget.deadline, failures=pb.failures)
    if found is None:
        return _none(pb, "sum of squares (S-procedure)", "; ".join(
            pb.failures) or "no sublevel certificate found")
    c, cert = found
    ok, why = check_sos(cert)
    ok = ok and sp.expand(cert.target + num) == 0 and cert.margin > 0 and all(
        b.multiplier == 1 or sp.expand(b.multiplier - (sp.Rational(c.numerator, c.denominator)
                                                        - pb.V)) == 0 for b in cert.blocks)
    return RegionEstimate(pb.system, pb.V, c, "sum of squares (S-procedure)", cert, ok,
                          why if not ok else _pd_note(pb))


def _pd_note(pb: Problem) -> str:
    from ._claim_check import check_claim
    from ._proofs import positivity_claim
    pd = check_claim(positivity_claim(pb), pb)
    if pd.established:
        return "V-dot < 0 on {V <= c} minus the equilibrium; V positive definite"
    return "V-dot < 0 on {V <= c} minus the equilibrium (V positive definite not shown)"


def _by_interval(pb: Problem, budget: Budget) -> RegionEstimate:
    from ._boxes import check_sublevel, max_sublevel_interval
    center = {s: pb.eq[s] for s in pb.states}
    found = attempt("the interval search", max_sublevel_interval, pb.vdot, pb.V, pb.states,
                    center, deadline=budget.deadline, failures=pb.failures)
    if found is None:
        return _none(pb, "interval branch and bound", "; ".join(
            pb.failures) or "no sublevel certificate found")
    c, cert = found
    ok, why = check_sublevel(cert)
    ok = ok and sp.simplify(cert.negative.expr - pb.vdot_raw) == 0
    return RegionEstimate(pb.system, pb.V, c, "interval branch and bound", cert, ok,
                          why if not ok else _pd_note(pb))


def _none(pb: Problem, method: str, note: str) -> RegionEstimate:
    return RegionEstimate(pb.system, pb.V, None, method, None, False, note)


def _enclosure(pb: Problem, c: Fraction, deadline):
    """An interval certificate that the component of {V <= c} lies in a box, or None."""
    import numpy as np

    from ._boxes import box_encloses_component
    H = np.array(sp.hessian(pb.V, pb.states).xreplace(pb.eq).evalf(), dtype=float)
    if not np.all(np.isfinite(H)) or np.linalg.eigvalsh(H).min() <= 0:
        return None
    widths = np.sqrt(2 * float(c) * np.diag(np.linalg.inv(H)))
    for scale in (1.05, 1.25, 1.6, 2.2, 3.0):
        box = {s: (Fraction(pb.eq[s]) - Fraction(scale * w).limit_denominator(1000),
                   Fraction(pb.eq[s]) + Fraction(scale * w).limit_denominator(1000))
               for s, w in zip(pb.states, widths)}
        cert = box_encloses_component(pb.V, c, {s: Fraction(pb.eq[s]) for s in pb.states},
                                      box, variables=pb.states, deadline=deadline)
        if cert is not None:
            return cert
    return None


def _by_lasalle(pb: Problem, budget: Budget) -> RegionEstimate:
    """Bisection on c: the component of {V <= c} inside a certified box, on which the whole
    verification (LaSalle included) proves asymptotic stability."""
    from ._boxes import check_encloses
    best, lo, hi = None, Fraction(0), None
    c = Fraction(1)
    for _ in range(24):
        if budget.expired:
            break
        ok = _lasalle_at(pb, c, budget)
        if ok is not None:
            best, lo = (c, ok), c
            c = c * 2 if hi is None else (c + hi) / 2
        else:
            hi = c
            c = (lo + c) / 2 if lo > 0 else c / 4
        if hi is not None and lo > 0 and (hi - lo) <= Fraction(1, 50) * hi:
            break
    if best is None:
        return _none(pb, "LaSalle on a box", "no sublevel set could be certified")
    c, (enc, res) = best
    checked = check_encloses(enc)[0] and res.asymptotically_stable is True
    return RegionEstimate(pb.system, pb.V, c, "LaSalle on a box", (enc, res), checked,
                          "the component of {V <= c} lies in a box on which V is positive "
                          "definite, V-dot <= 0 and LaSalle leaves only the equilibrium",
                          verification=res)


def _lasalle_at(pb: Problem, c: Fraction, budget: Budget):
    from ._verifier import verify_lyapunov
    enc = _enclosure(pb, c, budget.deadline)
    if enc is None:
        return None
    box = {s.name: (sp.Rational(lo.numerator, lo.denominator), sp.Rational(hi.numerator,
                                                                          hi.denominator))
           for s, (lo, hi) in zip(pb.states, enc.box)}
    left = budget.remaining()
    res = verify_lyapunov(pb.system, pb.V, pb.law, equilibrium=pb.eq, region=Region.box(box),
                          timeout=None if left == float("inf") else max(1.0, left))
    return (enc, res) if res.asymptotically_stable is True else None
