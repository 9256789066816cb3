"""Stability on a declared set needs a set the flow cannot leave (flatctl.verify._invariance).

Each case derives here, without flatctl, whether the set is forward invariant near the
equilibrium (the boundary pieces through it and g-dot on each), then asserts what the
verifier must say; the certificates are tampered with to show the checker refuses them.
"""

from __future__ import annotations

import dataclasses

import pytest
import sympy as sp

from flatctl.laws import pose_law, pose_lyapunov, pose_system
from flatctl.symbolic import System
from flatctl.verify import Region, verify_lyapunov
from flatctl.verify._claim_check import check_claim
from flatctl.verify._problem import prepare
from flatctl.verify._budget import Budget

INV = "the declared set is forward invariant"
x, y = sp.symbols("x y", real=True)


def lie(g, f, states):
    return sp.expand(sum(sp.diff(g, s) * fi for s, fi in zip(states, f)))


def _system(name, f, **kw):
    return System.create(name, ["x", "y"], [], {"x": f[0], "y": f[1]}, **kw)


def test_the_pose_law_keeps_its_proof_on_rho_nonnegative():
    # rho >= 0 is declared; the equilibrium rho = 0 is on its boundary; rho-dot =
    # -k1 rho cos(alpha)^2 vanishes on rho = 0, so {rho >= 0} is invariant (it is the
    # polar coordinates' own half-line) and the proof of Example 3.2.1 stands
    polar = pose_system()
    rho = polar["rho"]
    assert rho.is_nonnegative
    k1, alpha = polar["k1"], polar["alpha"]
    res = verify_lyapunov(polar, pose_lyapunov(polar), pose_law(polar))
    inv = res.claim(INV)
    assert inv is not None and inv.established is True and inv.accepted
    (piece,) = inv.certificate.pieces
    assert piece.g == rho and piece.value == 0 and piece.restricted == 0
    closed = dict(zip(polar.states, polar.closed_loop(polar.law(pose_law(polar)))))
    assert sp.simplify(closed[rho] + k1 * rho * sp.cos(alpha) ** 2) == 0
    assert res.proven and res.asymptotically_stable is True


def test_an_orthant_whose_faces_are_invariant_is_shown_invariant():
    # x' = -x - x y, y' = x y - y: Kolmogorov form, each face x = 0, y = 0 is invariant
    # (g-dot = 0 there); V = x + y, V-dot = -x - y < 0 on the orthant off the origin
    f = (-x - x * y, x * y - y)
    assert lie(x, f, (x, y)).subs(x, 0) == 0 and lie(y, f, (x, y)).subs(y, 0) == 0
    res = verify_lyapunov(_system("orthant", f), x + y, domain=[x >= 0, y >= 0])
    inv = res.claim(INV)
    assert inv.established is True and len(inv.certificate.pieces) == 2
    assert res.proven and res.asymptotically_stable is True


def test_a_curved_boundary_affine_in_one_state():
    # x' = -x, y' = -2 y on {y >= x^2}: g = y - x^2, g-dot = -2y + 2x^2 = -2 g, zero on g = 0
    f = (-x, -2 * y)
    g = y - x**2
    assert sp.expand(lie(g, f, (x, y)) + 2 * g) == 0
    res = verify_lyapunov(_system("parabola", f), x**2 + y**2, domain=[y >= x**2])
    inv = res.claim(INV)
    assert inv.established is True
    (piece,) = inv.certificate.pieces
    assert piece.variable.name == "y" and sp.expand(piece.value - x**2) == 0
    assert res.proven


def test_a_face_the_flow_crosses_is_not_invariant_and_stability_is_unknown():
    # the trap: x' = -x, y' = -x^2 - y^2 on {y >= 0}; y' = -x^2 < 0 on y = 0, x != 0
    f = (-x, -x**2 - y**2)
    res = verify_lyapunov(_system("trap", f), x**2 + y, domain=[y >= 0])
    assert res.status == "unknown" and not res.proven and res.invariant_set_shown is False
    assert res.V_positive_definite is True and res.claim("V-dot <= 0").established is True
    leaving = dict(res.claim(INV).certificate.leaving[1])
    point = {str(s): v for s, v in leaving.items()}
    assert point["y"] == 0 and (-point["x"] ** 2) < 0
    assert any("leaves the declared set" in s for s in res.unknown_steps)


def test_an_interior_equilibrium_needs_no_invariance_claim():
    # x' = -x on {x > -1}: the equilibrium 0 is interior; the claim is local, as before
    res = verify_lyapunov(System.create("leak", ["x"], [], {"x": -x}), x**2, domain=[x > -1])
    assert res.claim(INV) is None and res.proven and res.asymptotically_stable is True


def test_a_ball_or_sublevel_region_is_centred_on_the_equilibrium():
    f = (-x, -y)
    for region in (Region.ball(1), Region.sublevel(2)):
        res = verify_lyapunov(_system("sink", f), x**2 + y**2, region=region)
        assert res.claim(INV) is None and res.proven


def test_an_equilibrium_outside_or_on_an_open_boundary_is_unknown():
    f = (-x, -y)
    outside = verify_lyapunov(_system("sink", f), x**2 + y**2, domain=[x >= 1])
    assert outside.status == "unknown" and "outside" in outside.claim(INV).note
    open_edge = verify_lyapunov(_system("sink", f), x**2 + y**2, domain=[y > 0])
    assert open_edge.status == "unknown" and "open set" in open_edge.claim(INV).note


def test_a_box_face_through_the_equilibrium():
    f = (-x, -y)
    res = verify_lyapunov(_system("sink", f), x**2 + y**2,
                          region=Region.box({"x": (0, 1), "y": (-1, 1)}))
    inv = res.claim(INV)
    assert inv.established is True and [p.g for p in inv.certificate.pieces] == [x]
    assert res.proven


@pytest.mark.parametrize("tamper", ["restriction", "fact sign", "drop a piece", "point"])
def test_the_checker_refuses_a_tampered_certificate(tamper):
    f = (-x - x * y, x * y - y)
    sys = _system("orthant", f)
    res = verify_lyapunov(sys, x + y, domain=[x >= 0, y >= 0])
    claim = res.claim(INV)
    cert = claim.certificate
    pb = prepare(sys, x + y, None, None, None, Region(), [x >= 0, y >= 0], Budget(20))
    if tamper == "restriction":       # g-dot on the face x = 0 is 0, not y
        bad = dataclasses.replace(cert, pieces=(dataclasses.replace(
            cert.pieces[0], restricted=y, fact=None), *cert.pieces[1:]))
    elif tamper == "fact sign":       # a restriction claimed identically zero that is not
        bad = dataclasses.replace(cert, pieces=(dataclasses.replace(
            cert.pieces[0], restricted=-y**2 - 1, fact=None), *cert.pieces[1:]))
    elif tamper == "drop a piece":    # y >= 0 is active too
        bad = dataclasses.replace(cert, pieces=cert.pieces[:1])
    else:                             # a leaving point where the flow does not leave
        bad = dataclasses.replace(cert, leaving=(0, ((x, 0), (y, 1))))
        claim = dataclasses.replace(claim, holds=False)
    checked = check_claim(dataclasses.replace(claim, certificate=bad, accepted=False), pb)
    assert checked.accepted is False and checked.established is None
