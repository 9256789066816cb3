"""Rigorous interval arithmetic (flatctl.verify._interval).

- every supported node encloses the true value (mpmath at 50 digits) at 10^4 random
  points of random boxes, awkward ones included (multiples of pi/2, 0, the ends of the
  domains); domain violations and unknown nodes give None;
- sign_at is 0 only by exact simplification, and raises its precision for tiny values.
"""

from __future__ import annotations

import math
import secrets
import zlib
from fractions import Fraction

import mpmath
import numpy as np
import pytest
import sympy as sp

from flatctl.symbolic import wrap_angle
from flatctl.verify._interval import interval_eval, sign_at

x, y = sp.symbols("x y", real=True)
#: Random boxes per function in the default run (a fixed seed per function), and in the
#: thorough tier (fresh seeds, printed on a failure): python -m pytest -m thorough.
N_POINTS = 2_000
THOROUGH_POINTS = 10_000
HALF_PI = math.pi / 2


def _mp(bound):
    return mpmath.mp.make_mpf(bound._mpi_[0])


def _mpq(q: Fraction):
    return mpmath.mpf(q.numerator) / q.denominator


def _box_around(rng, center, lo_lim=-math.inf, hi_lim=math.inf):
    """A random exact box around a float center (10 % degenerate) and an exact point in it."""
    center = min(max(center, float(lo_lim)), float(hi_lim))
    w = 10.0 ** rng.uniform(-15, 0) * max(1.0, abs(center)) * (rng.random() > 0.1)
    lo = Fraction(max(center - w, lo_lim))
    hi = Fraction(min(center + w, hi_lim))
    lo, hi = min(lo, hi), max(lo, hi)
    point = lo + (hi - lo) * Fraction(rng.random())
    return (lo, hi), point


def _centers(rng, lo, hi, special=(), n=N_POINTS):
    """Uniform centers with a quarter drawn next to special (awkward) points."""
    out = rng.uniform(lo, hi, n)
    if special:
        picks = rng.integers(0, len(special), n // 4)
        out[: n // 4] = np.array(special)[picks] * (1 + rng.normal(0, 1e-14, picks.size))
    return out


def _check_unary(expr, ref, centers, lo_lim=-math.inf, hi_lim=math.inf, seed=0):
    rng = np.random.default_rng(seed)
    for center in centers:
        box, point = _box_around(rng, float(center), lo_lim, hi_lim)
        out = interval_eval(expr, {x: box})
        assert out is not None, (expr, box)
        with mpmath.workdps(50):
            want = ref(_mpq(point))
            assert _mp(out[0]) <= want <= _mp(out[1]), (expr, box, point)


KPI = [k * HALF_PI for k in range(-12, 13)]
UNARY = [
    ("sin", sp.sin(x), mpmath.sin, (-40, 40), KPI, {}),
    ("cos", sp.cos(x), mpmath.cos, (-40, 40), KPI, {}),
    ("exp", sp.exp(x), mpmath.exp, (-60, 60), [0.0], {}),
    ("sinh", sp.sinh(x), mpmath.sinh, (-30, 30), [0.0, 1e-20], {}),
    ("cosh", sp.cosh(x), mpmath.cosh, (-30, 30), [0.0], {}),
    ("tanh", sp.tanh(x), mpmath.tanh, (-30, 30), [0.0, 1e-25], {}),
    ("atan", sp.atan(x), mpmath.atan, (-1e3, 1e3), [0.0], {}),
    ("asin", sp.asin(x), mpmath.asin, (-1, 1), [-1.0, 0.0, 1.0], {"lo_lim": -1, "hi_lim": 1}),
    ("acos", sp.acos(x), mpmath.acos, (-1, 1), [-1.0, 0.0, 1.0], {"lo_lim": -1, "hi_lim": 1}),
    ("log", sp.log(x), mpmath.log, (1e-12, 100), [1e-300, 1.0], {"lo_lim": 1e-300}),
    ("sqrt", sp.sqrt(x), mpmath.sqrt, (0, 100), [0.0, 1e-200], {"lo_lim": 0}),
    ("abs", sp.Abs(x), abs, (-5, 5), [0.0], {}),
    ("sign", sp.sign(x), mpmath.sign, (-5, 5), [0.0], {}),
    ("heaviside", sp.Heaviside(x), lambda t: mpmath.mpf(0.5) if t == 0 else (t > 0) * 1,
     (-5, 5), [0.0], {}),
    ("cube", x**3, lambda t: t**3, (-10, 10), [0.0], {}),
    ("even power", x**4 - 2 * x**2, lambda t: t**4 - 2 * t**2, (-3, 3), [0.0, 1.0], {}),
    ("inverse square", x**-2, lambda t: t**-2, (0.001, 50), [1.0], {"lo_lim": 1e-6}),
    ("x**(2/3)", x ** sp.Rational(2, 3), lambda t: mpmath.cbrt(t) ** 2, (0, 50), [0.0],
     {"lo_lim": 0}),
    ("x**(-3/2)", x ** sp.Rational(-3, 2), lambda t: t ** mpmath.mpf(-1.5), (0.01, 50), [1.0],
     {"lo_lim": 1e-9}),
    ("2**x", 2**x, lambda t: mpmath.mpf(2) ** t, (-20, 20), [0.0], {}),
    ("sinc", sp.sinc(x), lambda t: mpmath.sinc(t), (-20, 20), [0.0, math.pi], {}),
    ("pi, rationals", sp.pi * x / 7 + sp.Rational(1, 3),
     lambda t: mpmath.pi * t / 7 + mpmath.mpf(1) / 3, (-10, 10), [0.0], {}),
    ("piecewise", sp.Piecewise((x**2, x < 1), (2 - x, True)),
     lambda t: t**2 if t < 1 else 2 - t, (-3, 3), [1.0], {}),
]


@pytest.mark.parametrize("name, expr, ref, span, special, lims", UNARY,
                         ids=[u[0] for u in UNARY])
def test_enclosures_contain_the_true_value(name, expr, ref, span, special, lims):
    rng = np.random.default_rng(zlib.crc32(name.encode()))
    _check_unary(expr, ref, _centers(rng, *span, special), **lims)


@pytest.mark.thorough
@pytest.mark.parametrize("name, expr, ref, span, special, lims", UNARY,
                         ids=[u[0] for u in UNARY])
def test_enclosures_contain_the_true_value_thoroughly(name, expr, ref, span, special, lims):
    seed = secrets.randbits(32)
    rng = np.random.default_rng(seed)
    try:
        _check_unary(expr, ref, _centers(rng, *span, special, n=THOROUGH_POINTS), seed=seed,
                     **lims)
    except AssertionError as exc:
        raise AssertionError(f"seed {seed}: {exc}") from exc


def test_tan_encloses_away_from_poles_and_refuses_poles():
    rng = np.random.default_rng(7)
    for _ in range(N_POINTS):
        k = int(rng.integers(-6, 7))
        center = k * math.pi + rng.uniform(-1.5, 1.5)
        box, point = _box_around(rng, center, k * math.pi - 1.55, k * math.pi + 1.55)
        out = interval_eval(sp.tan(x), {x: box})
        with mpmath.workdps(50):
            assert _mp(out[0]) <= mpmath.tan(_mpq(point)) <= _mp(out[1])
    for k in (-3, -1, 1, 5):  # exact odd multiples of pi/2, and boxes around them
        assert interval_eval(sp.tan(x), {x: (k * sp.pi / 2, k * sp.pi / 2)}) is None
        c = Fraction(k * HALF_PI)
        assert interval_eval(sp.tan(x), {x: (c - Fraction(1, 10**6), c + Fraction(1, 10**6))}) \
            is None
    with mpmath.workdps(60):
        near = Fraction(mpmath.nstr(mpmath.pi / 2, 50)) - Fraction(1, 10**30)  # below the pole
    assert interval_eval(sp.tan(x), {x: (near, near)}) is None  # 60 bits cannot tell
    lo, hi = interval_eval(sp.tan(x), {x: (near, near)}, prec=200)
    assert 1e29 < _mp(lo) <= _mp(hi) < 1e31


def test_two_variable_nodes():
    rng = np.random.default_rng(3)
    cases = [(sp.Min(x, y, 1), lambda a, b: min(a, b, 1)),
             (sp.Max(x, y**2), lambda a, b: max(a, b**2)),
             (x * y - y**2 + 3 * x, lambda a, b: a * b - b**2 + 3 * a),
             (sp.exp(x) / (1 + y**2), lambda a, b: mpmath.exp(a) / (1 + b**2))]
    for expr, ref in cases:
        for _ in range(N_POINTS // 4):
            bx, px = _box_around(rng, rng.uniform(-3, 3))
            by, py = _box_around(rng, rng.uniform(-3, 3))
            lo, hi = interval_eval(expr, {x: bx, y: by})
            with mpmath.workdps(50):
                assert _mp(lo) <= ref(_mpq(px), _mpq(py)) <= _mp(hi)


def test_exact_multiples_of_half_pi_and_domain_edges():
    lo, hi = interval_eval(sp.sin(x), {x: (sp.pi / 2, sp.pi / 2)})
    assert _mp(lo) <= 1 == _mp(hi)
    lo, hi = interval_eval(sp.cos(x), {x: (sp.pi / 2, sp.pi / 2)})
    assert _mp(lo) < 0 < _mp(hi) and _mp(hi) - _mp(lo) < 1e-15
    lo, hi = interval_eval(sp.sin(x), {x: (0, sp.pi)})  # the maximum at pi/2 is inside
    assert _mp(hi) == 1 and _mp(lo) <= 0
    assert interval_eval(sp.log(x), {x: (0, 1)}) is None
    assert interval_eval(sp.log(x), {x: (-1, -Fraction(1, 2))}) is None
    lo, hi = interval_eval(sp.log(x), {x: (Fraction(1, 10**300), Fraction(1, 10**300))})
    assert abs(_mp(lo) + 300 * mpmath.log(10)) < 1e-12
    assert interval_eval(sp.asin(x), {x: (0, 1 + Fraction(1, 10**30))}) is None
    assert interval_eval(sp.sqrt(x), {x: (-Fraction(1, 10**30), 1)}) is None
    assert interval_eval(1 / x, {x: (-1, 1)}) is None
    assert interval_eval(x**-2, {x: (0, 1)}) is None
    lo, _ = interval_eval(x**2, {x: (-3, 2)})  # the even-power rule
    assert _mp(lo) == 0


def test_unknown_nodes_and_partial_rules_give_none():
    assert interval_eval(sp.gamma(x), {x: (1, 2)}) is None
    assert interval_eval(sp.floor(x), {x: (1, 2)}) is None
    assert interval_eval(x + y, {x: (1, 2)}) is None  # y has no interval
    assert interval_eval(sp.Piecewise((x, x > 0)), {x: (-1, 1)}) is None  # may be undefined
    assert interval_eval(wrap_angle(x), {x: (-4, 0)}) is None
    lo, hi = interval_eval(wrap_angle(x), {x: (-3, 3)})  # identity inside (-pi, pi]
    assert (_mp(lo), _mp(hi)) == (-3, 3)
    lo, hi = interval_eval(sp.Piecewise((x, x > 0), (-x, True)), {x: (1, 2)})
    assert (_mp(lo), _mp(hi)) == (1, 2)


def _random_expr(rng, depth):
    """A random tree over the supported vocabulary (domains kept by construction)."""
    unary = [sp.sin, sp.cos, sp.exp, sp.atan, sp.tanh, sp.sinh, sp.cosh, sp.Abs, sp.sign,
             lambda e: sp.log(1 + e**2), lambda e: sp.sqrt(1 + e**2),
             lambda e: sp.asin(sp.tanh(e)), lambda e: sp.acos(sp.sin(e)), lambda e: e**3,
             lambda e: 1 / (2 + sp.sin(e)), lambda e: sp.Min(e, 1), lambda e: sp.Heaviside(e),
             lambda e: sp.Piecewise((e, e > 0), (e**2, True)),
             lambda e: (1 + e**2) ** sp.Rational(1, 3)]
    binary = [lambda a, b: a + b, lambda a, b: a * b, lambda a, b: a - 2 * b,
              lambda a, b: a / (1 + b**2), lambda a, b: sp.Max(a, b)]
    if depth == 0:
        return [x, y, sp.Rational(int(rng.integers(-5, 6)), int(rng.integers(1, 5))),
                sp.pi / 3][int(rng.integers(0, 4))]
    if rng.random() < 0.5:
        return unary[int(rng.integers(0, len(unary)))](_random_expr(rng, depth - 1))
    return binary[int(rng.integers(0, len(binary)))](_random_expr(rng, depth - 1),
                                                     _random_expr(rng, depth - 1))


def test_random_expression_trees():
    rng = np.random.default_rng(5)
    checked = 0
    for _ in range(300):
        expr = _random_expr(rng, int(rng.integers(1, 5)))
        if expr.has(sp.zoo, sp.nan):
            continue
        ref = sp.lambdify((x, y), expr, "mpmath")
        for _ in range(5):
            bx, px = _box_around(rng, rng.uniform(-4, 4))
            by, py = _box_around(rng, rng.uniform(-4, 4))
            out = interval_eval(expr, {x: bx, y: by})
            assert out is not None, (expr, bx, by)
            with mpmath.workdps(50):
                assert _mp(out[0]) <= ref(_mpq(px), _mpq(py)) <= _mp(out[1]), (expr, px, py)
            checked += 1
    assert checked > 1000


def test_sign_at_zero_only_by_exact_simplification():
    assert sign_at(sp.sin(x), {x: sp.pi}) == 0              # sympy builds sin(pi) = 0
    assert sign_at(sp.cos(x) - 1, {x: 2 * sp.pi}) == 0
    assert sign_at(sp.sin(x) ** 2 + sp.cos(x) ** 2 - 1, {x: sp.Rational(1, 3)}) == 0
    assert sign_at((x + 1) ** 2 - x**2 - 2 * x - 1, {x: sp.pi / 7}) == 0
    assert sign_at(sp.sin(x / 3), {x: 2 * sp.pi}) == 1


def test_sign_at_sin_355_113_and_tiny_values():
    q = sp.Rational(355, 113)
    with mpmath.workdps(60):
        want = int(mpmath.sign(mpmath.sin(mpmath.mpf(355) / 113)))
    assert want == -1  # 355/113 exceeds pi by 2.7e-7
    assert sign_at(sp.sin(x), {x: q}) == want
    with mpmath.workdps(120):
        below = sp.Rational(int(mpmath.floor(mpmath.pi * 10**79)), 10**79)  # pi - O(1e-79)
        above = below + sp.Rational(1, 10**79)
        want = [int(mpmath.sign(mpmath.sin(mpmath.mpf(q.p) / q.q))) for q in (below, above)]
    assert want == [1, -1]
    assert [sign_at(sp.sin(x), {x: q}) for q in (below, above)] == want  # needs ~270 bits
    with mpmath.workdps(400):
        close = sp.Rational(mpmath.nstr(mpmath.pi, 300, strip_zeros=False))
    assert sign_at(sp.sin(x), {x: close}) is None    # nonzero, beyond 200 digits: unknown
    assert sign_at(sp.sin(x), {x: close}, max_digits=350) in (1, -1)
