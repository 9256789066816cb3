"""Lyapunov verification (stage 2 of the pipeline): claims that never outrun their proof.

Owns :func:`verify_lyapunov` and its result (:class:`LyapunovResult`, :class:`Verdict`),
regions (:class:`Region`: global, ball, box, sublevel set), the certificates behind every
claim (:class:`Claim` and the certificate types; sign facts :class:`SignFact` from a
library of rules stated with their exact checks, monotone and convex functions among
them; exact case splits of piecewise terms; exact real zero sets; LaSalle's invariant
set; sums of squares with exact rational Gram matrices, also times a positivity
multiplier; interval branch and bound; exact counterexamples), and the independent
checker that accepts a claim only after re-verifying its certificate exactly. "unknown"
is an honest answer.

May import: :mod:`flatctl.errors`, :mod:`flatctl.symbolic`. Sympy, numpy, mpmath; CVXPY
with Clarabel for sums of squares (loaded on first use); no CasADi, no python-control.
"""

from ._budget import DEFAULT_TIMEOUT
from ._certificates import (
    ByBox,
    ByGram,
    ByTerms,
    ByZeroSet,
    Claim,
    Identity,
    InvariantFamily,
    QuadraticCertificate,
    TermSplit,
    ZeroPoint,
)
from ._box_certificates import (
    EnclosureCertificate,
    NegativeOnBoxCertificate,
    SublevelCertificate,
)
from ._boxes import (
    box_encloses_component,
    certify_negative,
    check_encloses,
    check_negative,
    check_sublevel,
    max_sublevel_interval,
)
from ._estimate import RegionEstimate, estimate_region
from ._facts import RULES, Domain, Sign, SignFact, check_fact
from ._gram import GramBlock, SOSCertificate, check_sos, zero_generators
from ._interval import interval_eval, sign_at
from ._lasalle import LaSalle
from ._refutation import Counterexample
from ._regions import Region
from ._sign_search import find_fact
from ._sos import find_sos, max_sublevel, sublevel_certificate
from ._verifier import LyapunovResult, Verdict, verify_lyapunov
from ._zero_sets import ZeroSet, solve_zero_set

__all__ = [
    "DEFAULT_TIMEOUT",
    "EnclosureCertificate",
    "GramBlock",
    "NegativeOnBoxCertificate",
    "RegionEstimate",
    "SOSCertificate",
    "SublevelCertificate",
    "box_encloses_component",
    "certify_negative",
    "check_encloses",
    "check_negative",
    "check_sos",
    "check_sublevel",
    "estimate_region",
    "find_sos",
    "interval_eval",
    "max_sublevel",
    "max_sublevel_interval",
    "sign_at",
    "sublevel_certificate",
    "zero_generators",
    "RULES",
    "ByBox",
    "ByGram",
    "ByTerms",
    "ByZeroSet",
    "Claim",
    "Counterexample",
    "Domain",
    "Identity",
    "InvariantFamily",
    "LaSalle",
    "LyapunovResult",
    "QuadraticCertificate",
    "Region",
    "Sign",
    "SignFact",
    "TermSplit",
    "Verdict",
    "ZeroPoint",
    "ZeroSet",
    "check_fact",
    "find_fact",
    "solve_zero_set",
    "verify_lyapunov",
]
