"""Nonnegativity beyond plain sums of squares, and strict decrease on a region
(flatctl.verify._multipliers, _positivity, _strictness).

The positive cases derive their answer here without flatctl's search: the polynomial is
>= 0 by AM-GM (checked exactly at sample points), is *not* a sum of squares (the plain SOS
search finds nothing), and the multiplier identity is re-expanded here. The rules are shown
not to apply to a polynomial that takes negative values, and tampered certificates -- a
changed Gram entry, another multiplier power, a flipped sign, a margin about another point
-- are refused by the checker.
"""

from __future__ import annotations

import dataclasses
import itertools
from fractions import Fraction

import sympy as sp

from flatctl.symbolic import System
from flatctl.verify import Region, check_sos, find_sos, verify_lyapunov
from flatctl.verify._gram import GramBlock
from flatctl.verify._multipliers import ByMultiplier, check_multiplier, multiplier
from flatctl.verify._positivity import _rational_zeros, find_multiplier_sos

x, y, z = sp.symbols("x y z", real=True)
XYZ = (x, y, z)
#: Choi & Lam (1977): nonnegative by AM-GM, not a sum of squares.
CHOI_LAM = x**4 * y**2 + y**4 * z**2 + z**4 * x**2 - 3 * x**2 * y**2 * z**2
MOTZKIN = x**4 * y**2 + x**2 * y**4 + z**6 - 3 * x**2 * y**2 * z**2
GRID = [sp.Rational(k, 3) for k in (-4, -2, -1, 0, 1, 3, 5)]


def _system(name, states, f):
    return System.create(name, [v.name for v in states], [],
                         {v.name: fi for v, fi in zip(states, f)})


def lie(V, f, states):
    return sp.expand(sum(sp.diff(V, v) * fi for v, fi in zip(states, f)))


def amgm_nonnegative(p, variables) -> bool:
    """p >= 0 at every grid point (exact)."""
    return all(p.xreplace(dict(zip(variables, pt))) >= 0
               for pt in itertools.product(GRID, repeat=len(variables)))


def _cert(kind_power_sos, claimed, negated=False):
    """The certificate of ``claimed`` (its SOS is of m * claimed, or of m * (-claimed))."""
    kind, power, sos = kind_power_sos
    return ByMultiplier(sos, kind, power, claimed, sp.Integer(1), None, negated)


# ---------------------------------------------------------------- the method, positive
def test_choi_lam_form_times_the_squared_norm_is_a_sum_of_squares():
    assert amgm_nonnegative(CHOI_LAM, XYZ)
    assert find_sos(CHOI_LAM, XYZ) is None                  # not a sum of squares
    found = find_multiplier_sos(CHOI_LAM, XYZ, (0, 0, 0))
    assert found is not None and found[:2] == ("form", 1)
    sos = found[2]
    assert check_sos(sos)[0]
    # the identity, re-expanded here from the Gram matrix
    (block,) = sos.blocks
    zvec = sp.Matrix(block.basis)
    G = sp.Matrix([[sp.Rational(v.numerator, v.denominator) for v in row] for row in block.gram])
    assert sp.expand((zvec.T * G * zvec)[0] - (x**2 + y**2 + z**2) * CHOI_LAM) == 0
    cert = _cert(found, CHOI_LAM)
    ok, why = check_multiplier(cert, CHOI_LAM, 1, False, XYZ, (0, 0, 0), None, ())
    assert ok, why


def test_the_choi_lam_field_is_stable_not_asymptotically():
    # x' = -x^3 y^2, y' = -y^3 z^2, z' = -z^3 x^2 + 3 x^2 y^2 z with V = |x|^2/2:
    # V-dot = -S (Choi-Lam), <= 0; the axes are lines of equilibria: not attractive.
    f = (-x**3 * y**2, -y**3 * z**2, -z**3 * x**2 + 3 * x**2 * y**2 * z)
    V = (x**2 + y**2 + z**2) / 2
    assert sp.expand(lie(V, f, XYZ) + CHOI_LAM) == 0
    assert all(fi.subs({x: 1, y: 0, z: 0}) == 0 for fi in f)
    res = verify_lyapunov(_system("choi-lam", XYZ, f), V)
    assert res.proven and res.asymptotically_stable is False
    assert isinstance(res.claim("V-dot <= 0").certificate, ByMultiplier)


def test_motzkin_about_an_equilibrium_at_one_one():
    # P = M(x, y, 1) >= 0 vanishes at (+-1, +-1); about x_eq = (1, 1) the multiplier is
    # (1 + |x - x_eq|^2)^k. V = (x - 1)^2 + (y - 1)^2 with a field making V-dot = -P.
    P = sp.expand(MOTZKIN.subs(z, 1))
    assert amgm_nonnegative(P, (x, y)) and P.subs({x: 1, y: 1}) == 0
    assert find_sos(P, (x, y)) is None
    found = find_multiplier_sos(P, (x, y), (1, 1))
    assert found is not None and found[0] == "affine"
    m = multiplier(found[0], found[1], (x, y), (1, 1))
    assert sp.expand(found[2].target - m * P) == 0 and check_sos(found[2])[0]


def test_the_zeros_that_face_the_reduction_are_found_exactly():
    P = sp.expand(MOTZKIN.subs({x: 1 + x, y: 1 + y, z: 1}, simultaneous=True))
    zeros = _rational_zeros(sp.expand((1 + x**2 + y**2) ** 2 * P), (x, y), (0, 0), None)
    assert sorted(zeros) == sorted([(0, 0), (-2, 0), (0, -2), (-2, -2)])


def test_strict_decrease_on_a_ball_by_a_margin():
    # Khalil-style x1' = -x1 + x1 x2, x2' = -x2 on |x| <= 1/2: V = x1^2 + x2^2,
    # V-dot = -2 x1^2 (1 - x2) - 2 x2^2 <= -x1^2 - 2 x2^2 there (1 - x2 >= 1/2)
    x1, x2 = sp.symbols("x1 x2", real=True)
    f = (-x1 + x1 * x2, -x2)
    vdot = lie(x1**2 + x2**2, f, (x1, x2))
    assert sp.expand(vdot - (-2 * x1**2 * (1 - x2) - 2 * x2**2)) == 0
    res = verify_lyapunov(_system("bilinear", (x1, x2), f), x1**2 + x2**2,
                          region=Region.ball(sp.Rational(1, 2)))
    assert res.proven and res.asymptotically_stable is True


# ---------------------------------------------------------------- where it must not apply
def test_a_polynomial_with_negative_values_gets_no_multiplier_certificate():
    bad = MOTZKIN - sp.Rational(1, 100) * x**2 * y**2 * z**2
    assert bad.subs({x: 1, y: 1, z: 1}) < 0
    assert find_multiplier_sos(bad, XYZ, (0, 0, 0)) is None
    P = sp.expand(MOTZKIN.subs(z, 1)) - sp.Rational(1, 50)
    assert P.subs({x: 1, y: 1}) < 0
    assert find_multiplier_sos(P, (x, y), (0, 0)) is None


def test_a_field_whose_vdot_is_motzkin_minus_a_little_is_not_proven():
    # V-dot = -(M - x^2 y^2 z^2/10) > 0 at (1, 1, 1): refuted, never proven
    f = (-x**3 * y**2, -x**2 * y**3,
         -z**5 + 3 * x**2 * y**2 * z + sp.Rational(1, 10) * x**2 * y**2 * z)
    V = (x**2 + y**2 + z**2) / 2
    vdot = lie(V, f, XYZ)
    assert vdot.subs({x: 1, y: 1, z: 1}) > 0
    res = verify_lyapunov(_system("motzkin-minus", XYZ, f), V)
    assert not res.proven


# ---------------------------------------------------------------- tampered certificates
def _choi_lam_cert():
    found = find_multiplier_sos(CHOI_LAM, XYZ, (0, 0, 0))
    return _cert(found, -CHOI_LAM, negated=True)   # V-dot = -S, the SOS of m S


def _accepts(cert, claimed=-CHOI_LAM, want=-1, strict=False, center=(0, 0, 0)):
    return check_multiplier(cert, claimed, want, strict, XYZ, center, None, ())


def test_the_untampered_multiplier_certificate_is_accepted():
    ok, why = _accepts(_choi_lam_cert())
    assert ok, why


def test_a_changed_gram_entry_is_refused():
    cert = _choi_lam_cert()
    (block,) = cert.sos.blocks
    rows = [list(r) for r in block.gram]
    rows[0][0] += Fraction(1, 7)
    bad = dataclasses.replace(block, gram=tuple(tuple(r) for r in rows))
    sos = dataclasses.replace(cert.sos, blocks=(bad,))
    assert not _accepts(dataclasses.replace(cert, sos=sos))[0]


def test_another_multiplier_is_refused():
    cert = _choi_lam_cert()
    assert not _accepts(dataclasses.replace(cert, kind="affine", power=1))[0]
    assert not _accepts(dataclasses.replace(cert, power=2))[0]        # no such form rule
    assert not _accepts(dataclasses.replace(cert, kind="ball"))[0]


def test_a_flipped_sign_or_another_expression_is_refused():
    cert = _choi_lam_cert()
    assert not _accepts(cert, want=1)[0]                     # claims V-dot >= 0
    assert not _accepts(dataclasses.replace(cert, negated=False))[0]
    assert not _accepts(cert, claimed=-CHOI_LAM - x**6)[0]


def test_a_strict_claim_without_a_margin_about_the_equilibrium_is_refused():
    cert = _choi_lam_cert()
    ok, why = _accepts(cert, strict=True)
    assert not ok and "margin" in why


def test_a_multiplier_block_not_from_the_domain_is_refused():
    cert = _choi_lam_cert()
    extra = GramBlock(1 - x**2, (sp.Integer(1),), ((Fraction(0),),))
    sos = dataclasses.replace(cert.sos, blocks=(*cert.sos.blocks, extra))
    assert check_sos(sos)[0]                                   # the identity still holds
    assert not _accepts(dataclasses.replace(cert, sos=sos))[0]


# ---------------------------------------------------------------- strictness near x_eq
def _problem(name, states, f, V, **kw):
    from flatctl.verify._budget import Budget
    from flatctl.verify._problem import prepare
    return prepare(_system(name, states, f), V, None, None, kw.get("equilibrium"),
                   Region.parse(kw.get("region")), kw.get("domain", ()), Budget(20))


def _motzkin_plane():
    P = sp.expand(MOTZKIN.subs({x: 1 + x, y: 1 + y, z: 1}, simultaneous=True))
    A = sp.expand(sp.Add(*[m for m in P.as_ordered_terms() if m.has(x)]) / x)
    B = sp.expand((P - x * A) / y)
    return (-A / 2, -B / 2), x**2 + y**2, P


def _lasalle_claim(cert):
    from flatctl.verify._certificates import Claim
    return Claim("LaSalle: invariant set is the equilibrium", "", True, cert)


def test_a_strict_decrease_near_the_equilibrium_is_a_checked_lasalle_claim():
    # -V-dot = P(x, y) = M(1 + x, 1 + y, 1) has a positive definite Hessian at 0
    # (P = 4 x^2 + 4 y^2 + 4 x y + ... there: (4, 2; 2, 4) > 0), so V-dot < 0 near 0
    from flatctl.verify._claim_check import check_claim
    from flatctl.verify._proofs import _gram
    from flatctl.verify._strictness import local_decrease
    f, V, P = _motzkin_plane()
    H = sp.hessian(P, (x, y)).subs({x: 0, y: 0})
    assert H.det() > 0 and H[0, 0] > 0
    pb = _problem("motzkin2", (x, y), f, V)
    local = local_decrease(pb, lambda q: _gram(q, q.vdot, True, margin="auto", deadline=None))
    assert local is not None and local.gram.sos.margin > 0
    assert check_claim(_lasalle_claim(local), pb).accepted
    # tampered: the same certificate claimed on a larger ball is refused
    bigger = dataclasses.replace(local, radius=local.radius * 4)
    assert not check_claim(_lasalle_claim(bigger), pb).accepted


def test_no_strict_decrease_where_vdot_vanishes_near_the_equilibrium():
    # the Motzkin field's V-dot vanishes on the lines (s, 0, 0) and (0, s, 0) through the
    # equilibrium (lines of equilibria)
    from flatctl.verify._proofs import _gram
    from flatctl.verify._strictness import coordinate_family, local_decrease
    f = (-x**3 * y**2, -x**2 * y**3, -z**5 + 3 * x**2 * y**2 * z)
    V = (x**2 + y**2 + z**2) / 2
    assert sp.expand(lie(V, f, XYZ) + MOTZKIN) == 0
    pb = _problem("motzkin3", XYZ, f, V)
    assert local_decrease(pb, lambda q: _gram(q, q.vdot, True, margin="auto",
                                              deadline=None)) is None
    family = coordinate_family(pb)
    assert family is not None and dict(family.solution) in ({x: 0, z: 0}, {y: 0, z: 0})


def test_an_invariant_family_is_rechecked_and_a_forged_one_refused():
    from flatctl.verify._certificates import Claim, InvariantFamily
    from flatctl.verify._claim_check import check_claim
    f = (-x**3 * y**2, -x**2 * y**3, -z**5 + 3 * x**2 * y**2 * z)
    pb = _problem("motzkin3", XYZ, f, (x**2 + y**2 + z**2) / 2)
    good = InvariantFamily(((x, sp.Integer(0)), (z, sp.Integer(0))), (y,))
    forged = InvariantFamily(((x, sp.Integer(0)),), (y, z))       # z' != 0 there
    claim = Claim("not asymptotically stable", "", True, good)
    assert check_claim(claim, pb).accepted
    assert not check_claim(dataclasses.replace(claim, certificate=forged), pb).accepted


def test_an_asymptotically_stable_field_has_no_invariant_family():
    from flatctl.verify._strictness import coordinate_family
    pb = _problem("decay", (x, y), (-x, -y), x**2 + y**2)
    assert coordinate_family(pb) is None


def test_a_margin_on_the_cleared_numerator_shows_strictness_and_zero_margin_does_not():
    # x' = 2 - x on x > 0 with V = x - 2 - 2 ln(x/2): V-dot = -(x - 2)^2 / x, and the
    # cleared numerator -(x - 2)^2 has the margin 1: V-dot < 0 off x = 2
    from flatctl.verify._certificates import ByGram
    from flatctl.verify._claim_check import check_claim
    V = x - 2 - 2 * sp.log(x / 2)
    assert sp.simplify(sp.diff(V, x) * (2 - x) + (x - 2) ** 2 / x) == 0
    kw = {"equilibrium": {"x": 2}, "domain": [x > 0]}
    res = verify_lyapunov(_system("shifted-log", (x,), (2 - x,)), V, **kw)
    definite = res.claim("V-dot < 0 away from the equilibrium")
    assert definite.established is True and isinstance(definite.certificate, ByGram)
    cert = definite.certificate
    assert cert.sos.margin > 0 and cert.denominator == x
    pb = _problem("shifted-log", (x,), (2 - x,), V, **kw)
    flat = dataclasses.replace(cert, sos=dataclasses.replace(cert.sos, margin=Fraction(0)))
    assert not check_claim(dataclasses.replace(definite, certificate=flat, accepted=False),
                           pb).accepted
