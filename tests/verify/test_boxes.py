"""Box certificates built on interval arithmetic (flatctl.verify._boxes).

- certify_negative gives certificates the checker accepts; tampered or malformed ones are
  rejected, and no false certificate is ever given;
- sublevel regions and enclosing boxes; the damped pendulum gets a certified sublevel
  set, cross-checked by sampling.
"""

from __future__ import annotations

import dataclasses
import json
from fractions import Fraction

import numpy as np
import pytest
import sympy as sp

from flatctl.verify._boxes import (
    box_encloses_component,
    certify_negative,
    check_encloses,
    check_negative,
    check_sublevel,
    max_sublevel_interval,
)

x, y = sp.symbols("x y", real=True)
QUARTIC = -x**2 - y**2 + x**4
BOX = {x: (Fraction(-9, 10), Fraction(9, 10)), y: (-1, 1)}
ORIGIN = {x: 0, y: 0}


@pytest.fixture(scope="module")
def quartic_cert():
    cert = certify_negative(QUARTIC, (x, y), BOX, ORIGIN)
    assert cert is not None
    return cert


def test_certificate_is_accepted_and_serializable(quartic_cert):
    ok, why = check_negative(quartic_cert)
    assert ok, why
    assert quartic_cert.local_radius > Fraction(1, 10)
    assert quartic_cert.local_bounds.mu > 0
    doc = json.loads(json.dumps(quartic_cert.to_json()))
    assert doc["local_radius"] == str(quartic_cert.local_radius)
    assert "leaves" in repr(quartic_cert)


def test_tampered_certificates_are_rejected(quartic_cert):
    leaves = quartic_cert.leaves
    for k in (0, len(leaves) // 2, len(leaves) - 1):
        fewer = dataclasses.replace(quartic_cert, leaves=leaves[:k] + leaves[k + 1:])
        assert not check_negative(fewer)[0]
    wider = dataclasses.replace(quartic_cert, local_radius=2 * quartic_cert.local_radius)
    assert not check_negative(wider)[0]
    la = quartic_cert.local_bounds
    bigger_mu = dataclasses.replace(quartic_cert, local_bounds=dataclasses.replace(la, mu=3))
    assert not check_negative(bigger_mu)[0]
    grown = dataclasses.replace(quartic_cert, box=((Fraction(-1), Fraction(1)),) * 2)
    assert not check_negative(grown)[0]
    other = dataclasses.replace(quartic_cert, expr=QUARTIC + x**2 / 2 + y**2 / 2)
    assert not check_negative(other)[0]


def test_malformed_certificates_and_deadlines(quartic_cert):
    point = tuple((Fraction(0), Fraction(0)) for _ in range(2))  # a point leaf never covers
    assert not check_negative(dataclasses.replace(quartic_cert, leaves=(point,)))[0]
    short = ((Fraction(0), Fraction(1)),)
    assert not check_negative(dataclasses.replace(quartic_cert, leaves=(short,)))[0]
    assert not check_negative(dataclasses.replace(quartic_cert, prec=2))[0]
    notes = []
    assert certify_negative(QUARTIC, (x, y), BOX, ORIGIN, deadline=0.0, notes=notes) is None
    assert "deadline" in notes[0]


def test_no_false_certificates():
    assert certify_negative(QUARTIC, (x, y), {x: (-1, 1), y: (-1, 1)}, ORIGIN) is None
    notes = []  # zero at (+-1, 0), which the floating-point pre-search does not sample here
    assert certify_negative(QUARTIC, (x, y), {x: (-1, 1), y: (-Fraction(1, 2), 1)}, ORIGIN,
                            notes=notes) is None
    assert "branch and bound" in notes[0]
    assert certify_negative(-x**2, (x, y), BOX, ORIGIN) is None            # semidefinite
    assert certify_negative(-x**4 - y**2, (x, y), BOX, ORIGIN) is None     # Hessian singular
    # expr(center) < 0 needs no local argument (and Abs has none)
    assert certify_negative(sp.Abs(x) - 1 - y**2, (x, y), BOX, ORIGIN) is not None
    assert certify_negative(-1 - x**2, (x,), {x: (-5, 5)}, None) is not None


def test_region_discards_leaves_outside_the_sublevel_set():
    box = {x: (-2, 2), y: (-2, 2)}
    cert = certify_negative(QUARTIC, (x, y), box, ORIGIN, V=x**2 + y**2, c=Fraction(1, 2))
    assert cert is not None and check_negative(cert)[0]
    assert not check_negative(dataclasses.replace(cert, region_c=Fraction(4)))[0]
    assert certify_negative(QUARTIC, (x, y), box, ORIGIN, V=x**2 + y**2, c=2) is None


def test_box_enclosure():
    V = x**2 + x * y + y**2
    enc = box_encloses_component(V, 1, ORIGIN, {x: (-2, 2), y: (-2, 2)})
    assert enc is not None and check_encloses(enc)[0]
    assert not check_encloses(dataclasses.replace(enc, c=Fraction(5)))[0]
    assert not check_encloses(dataclasses.replace(enc, faces=enc.faces[1:]))[0]
    assert box_encloses_component(V, 1, ORIGIN, {x: (-1, 1), y: (-1, 1)}) is None


x1, x2 = sp.symbols("x1 x2", real=True)
#: Damped pendulum x1' = x2, x2' = -(g/l) sin x1 - (k/m) x2 with g/l = k/m = 1, and the
#: strict Lyapunov function of Khalil, Nonlinear Systems (3rd ed.), Example 4.4:
#: V = x^T P x / 2 + (g/l)(1 - cos x1), P = [[(k/m)^2/2, (k/m)/2], [(k/m)/2, 1]] (a cross
#: term), so V = (x1 + x2)^2/4 + x2^2/4 + 1 - cos x1 and Vdot = -(x1 sin x1 + x2^2)/2.
PENDULUM_F = (x2, -sp.sin(x1) - x2)
PENDULUM_V = (x1 + x2) ** 2 / 4 + x2**2 / 4 + 1 - sp.cos(x1)


@pytest.fixture(scope="module")
def pendulum():
    vdot = sp.expand(sum(sp.diff(PENDULUM_V, s) * f for s, f in zip((x1, x2), PENDULUM_F)))
    assert sp.simplify(vdot + (x1 * sp.sin(x1) + x2**2) / 2) == 0
    hessian = sp.hessian(vdot, (x1, x2)).subs({x1: 0, x2: 0})
    assert hessian == -sp.eye(2)  # negative definite: the strict construction works
    found = max_sublevel_interval(vdot, PENDULUM_V, (x1, x2), {x1: 0, x2: 0})
    assert found is not None
    return vdot, found


def test_pendulum_sublevel_certificate(pendulum):
    _, (c, cert) = pendulum
    ok, why = check_sublevel(cert)
    assert ok, why
    assert 3 < c < Fraction(366, 100)  # the true bound: min V on {Vdot >= 0, x != 0} = 3.6599
    assert cert.negative.local_radius > 0


def test_pendulum_component_sampled_by_numpy(pendulum):
    vdot, (c, cert) = pendulum
    fv = sp.lambdify((x1, x2), PENDULUM_V, "numpy")
    fd = sp.lambdify((x1, x2), vdot, "numpy")
    (a1, b1), (a2, b2) = ((float(lo), float(hi)) for lo, hi in cert.enclosure.box)
    rng = np.random.default_rng(11)
    pts = np.empty((0, 2))
    while len(pts) < 20_000:
        p = rng.uniform((a1, a2), (b1, b2), (50_000, 2))
        pts = np.vstack([pts, p[fv(p[:, 0], p[:, 1]) <= float(c)]])
    pts = pts[:20_000]
    assert np.all(fd(pts[:, 0], pts[:, 1]) < 0)
    t = rng.uniform(0, 1, 5000)  # and V > c on the box boundary
    for edge in ((a1 + 0 * t, a2 + (b2 - a2) * t), (b1 + 0 * t, a2 + (b2 - a2) * t),
                 (a1 + (b1 - a1) * t, a2 + 0 * t), (a1 + (b1 - a1) * t, b2 + 0 * t)):
        assert np.all(fv(*edge) > float(c))
