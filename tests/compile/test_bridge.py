"""The one sympy -> CasADi bridge: every node against lambdify/numpy, the guards at their
edges (sinc, wrap, signed floor, Piecewise), typed errors, memoised conversion.
"""

from __future__ import annotations

import math

import casadi as ca
import mpmath
import numpy as np
import pytest
import sympy as sp

import flatctl.compile as bridge
from flatctl.errors import CodegenError
from flatctl.symbolic import NUMPY_MODULES, np_wrap_angle, signed_floor, wrap_angle

#: Agreement of CasADi and numpy on the same expression: both use libm-quality
#: functions; operation order differs, so a few ulp (relative) plus a tiny absolute part.
RTOL, ATOL = 1e-13, 1e-14
#: Guarded sinc against the exact value (mpmath, 50 digits): series and sin(x)/x are
#: both within a couple of ulp of the correctly rounded result.
SINC_RTOL = 4e-16

x, y, z = sp.symbols("x y z", real=True)


def cas(expr, symbols=(x, y, z)):
    """expr as a CasADi Function of the given symbols, evaluated on rows."""
    f = bridge.casadi_function("f", [("v", symbols)], [("out", [expr])])
    return lambda *cols: np.asarray(f(np.vstack(cols))).ravel()


def points(n=400, seed=1, lo=-3.0, hi=3.0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(lo, hi, n) for _ in range(3)]


NODES = {
    "add-mul-pow": x * y + 3 * z**2 - x / 7 + y**3 - 2,
    "negative powers": (x**2 + 1) ** -2 + 1 / (y**2 + 1),
    "sqrt": sp.sqrt(x**2 + y**2) + 1 / sp.sqrt(z**2 + 1),
    "real power": (x**2 + 1) ** sp.Rational(1, 3) + (y**2 + 2) ** 0.7,
    "trig": sp.sin(x) + sp.cos(y) + sp.tan(z / 3),
    "reciprocal trig": sp.sec(x / 3) + sp.csc(y / 4 + 2) + sp.cot(z / 5 + 1),
    "inverse trig": sp.asin(x / 4) + sp.acos(y / 4) + sp.atan(z),
    "hyperbolic": sp.sinh(x / 2) + sp.cosh(y / 2) + sp.tanh(z),
    "inverse hyperbolic": sp.asinh(x) + sp.acosh(y**2 + 1) + sp.atanh(z / 4),
    "exp-log-erf": sp.exp(x / 2) + sp.log(y**2 + 1) + sp.erf(z),
    "atan2": sp.atan2(y, x) + sp.atan2(-z, x),
    "abs-sign": sp.Abs(x) * sp.sign(y) + sp.Abs(z - 1),
    "floor-ceiling": sp.floor(x) + sp.ceiling(y),
    "mod": sp.Mod(x, 1.5) + sp.Mod(y, -2),
    "min-max": sp.Min(x, y, z) + sp.Max(x, 2 * y) + sp.Min(sp.Max(z, -1), 1),
    "heaviside": sp.Heaviside(x) + sp.Heaviside(y, 0),
    "pi-e": sp.pi * x + sp.E * y,
    "relations": sp.Piecewise((1, x < y), (2, x <= z), (3, sp.Eq(y, z)), (4, sp.Ne(x, z)),
                              (5, True)),
    "and-or-not": sp.Piecewise((x, sp.And(x > 0, y > 0)), (y, sp.Or(z > 1, sp.Not(x > -1))),
                               (z, True)),
    "sinc": sp.sinc(x) + sp.sinc(2 * y),
    "wrap": wrap_angle(5 * x) + wrap_angle(y * z),
}


@pytest.mark.parametrize("name", list(NODES))
def test_every_node_against_lambdify(name):
    expr = NODES[name]
    reference = sp.lambdify((x, y, z), expr, modules=[*NUMPY_MODULES[:1], "scipy",
                                                      "numpy"])
    cols = points()
    with np.errstate(all="ignore"):
        want = np.broadcast_to(reference(*cols), cols[0].shape)
    got = cas(expr)(*cols)
    np.testing.assert_allclose(got, want, rtol=RTOL, atol=ATOL)


def test_system_function_matches_the_dynamics():
    from flatctl.symbolic import extended_unicycle
    sys = extended_unicycle()
    f = bridge.system_function(sys)
    assert f.name() == "extended_unicycle_dynamics"
    out = np.asarray(f([1.0, 2.0, 0.5, 0.3], [0.2, -0.1], [])).ravel()
    assert out.tolist() == pytest.approx([0.5 * math.cos(0.3), 0.5 * math.sin(0.3), 0.2, -0.1])


SINC_POINTS = [0.0, 1e-300, -1e-300, 1e-5, -1e-5, 1e-4, np.nextafter(1e-4, 0),
               np.nextafter(1e-4, 1), -1e-4, 0.5, 1.0, -1.0, 3.0, 1e3]


def exact(fn, v):
    with mpmath.workdps(50):
        return float(fn(mpmath.mpf(v))) if v != 0 else None


@pytest.mark.parametrize("v", SINC_POINTS)
def test_sinc_guard_is_exact_near_and_away_from_zero(v):
    want = 1.0 if v == 0 else exact(lambda t: mpmath.sin(t) / t, v)
    for expr in (sp.sinc(x), sp.sin(x) / x):
        got = cas(expr, (x,))(np.array([v]))[0]
        assert got == pytest.approx(want, rel=SINC_RTOL, abs=0), (expr, v)


@pytest.mark.parametrize("v", SINC_POINTS)
def test_one_minus_cos_over_square_is_guarded(v):
    want = 0.5 if v == 0 else exact(lambda t: 2 * mpmath.sin(t / 2) ** 2 / t**2, v)
    got = cas((1 - sp.cos(x)) / x**2, (x,))(np.array([v]))[0]
    assert got == pytest.approx(want, rel=4 * SINC_RTOL, abs=0)


@pytest.mark.parametrize("expr, at_zero", [
    (sp.sin(x) * sp.cos(x) / x, 1.0),       # the term of the pose law (3.11)
    (sp.sin(2 * x) / x, 2.0),
    (sp.sin(x) ** 2 / x**2, 1.0),
    (sp.sin(x) ** 2 / x, 0.0),
    (3 * (2 - 2 * sp.cos(x)) / x**2, 3.0),
    (sp.sin(x * y) / (x * y), 1.0),
])
def test_removable_singularities_have_their_limit(expr, at_zero):
    f = cas(expr, (x, y))
    assert f(np.array([0.0]), np.array([0.7]))[0] == pytest.approx(at_zero, abs=1e-15)
    cols = [c * 10.0 ** np.linspace(-6, 0, c.size) for c in points(200, seed=4)[:2]]
    with mpmath.workdps(60):                   # the exact value, free of cancellation
        ref = sp.lambdify((x, y), expr, "mpmath")
        want = [float(ref(mpmath.mpf(a), mpmath.mpf(b))) for a, b in zip(*cols)]
    np.testing.assert_allclose(f(*cols), want, rtol=1e-14, atol=0)


def test_sinc_has_a_finite_derivative_at_zero():
    s = ca.SX.sym("s")
    g = ca.Function("g", [s], [ca.jacobian(bridge.to_casadi(sp.sin(x) / x, {x: s}), s)])
    assert float(g(0.0)) == 0.0
    assert float(g(1e-5)) == pytest.approx(-1e-5 / 3, rel=1e-9)


WRAP_POINTS = [math.pi, -math.pi, 3 * math.pi, -3 * math.pi, 5 * math.pi, -7 * math.pi,
               np.nextafter(math.pi, 4), np.nextafter(-math.pi, 0), np.nextafter(-math.pi, -4),
               0.0, -0.0, 1.0, -2.5, 1e6, -1e6, 1e16, -1e16, 1e300, -1e300,
               *(k * math.pi for k in range(-1999, 2000, 2))]


def test_wrap_lands_in_the_half_open_interval_with_its_tie_rule():
    v = np.array(WRAP_POINTS)
    got = cas(wrap_angle(x), (x,))(v)
    assert np.all(got > -math.pi) and np.all(got <= math.pi)
    assert got[0] == math.pi and got[1] == math.pi            # -pi -> +pi exactly
    assert got[2] == math.pi and got[3] == math.pi            # 3pi, -3pi (as doubles)
    odd = np.arange(-1999, 2000, 2)                           # k*pi: at the tie, +-rounding
    assert np.all(np.abs(np.abs(got[19:]) - math.pi) <= 4e-16 * np.abs(odd) * math.pi)
    np.testing.assert_array_equal(got, np_wrap_angle(v))   # bitwise twin
    with mpmath.workdps(60):
        for a, w in zip(WRAP_POINTS[:19], got[:19]):
            turns = (mpmath.mpf(a) - mpmath.mpf(w)) / (2 * mpmath.pi)
            assert abs(turns - mpmath.nint(turns)) < 1e-15 * max(1, abs(a)), a


def test_wrap_agrees_with_the_functions_twin_everywhere():
    """The numpy twin flatctl.symbolic.np_wrap_angle carries the same correction step as the
    bridge, so the two agree bit for bit, edges included, and stay in (-pi, pi]."""
    v = np.concatenate([np.array(WRAP_POINTS), np.random.default_rng(2).uniform(-50, 50, 5000)])
    twin = np_wrap_angle(v)
    assert np.all((twin > -math.pi) & (twin <= math.pi))
    np.testing.assert_array_equal(cas(wrap_angle(x), (x,))(v), twin)


@pytest.mark.parametrize("v, want", [(-0.3, -0.3), (-0.0, 1e-4), (0.0, 1e-4), (1e-300, 1e-4),
                                     (-1e-300, -1e-4), (1e-4, 1e-4), (-1e-4, -1e-4),
                                     (2.0, 2.0), (-5e-5, -1e-4)])
def test_signed_floor_keeps_the_sign(v, want):
    got = cas(signed_floor(x, 1e-4), (x,))(np.array([v]))[0]
    assert got == want
    ref = sp.lambdify(x, signed_floor(x, 1e-4), modules=NUMPY_MODULES)(np.array([v]))[0]
    assert got == ref


def test_piecewise_without_default_branch_is_nan_outside():
    f = cas(sp.Piecewise((x, x > 0), (-2 * x, x < -1)), (x,))
    out = f(np.array([1.0, -2.0, -0.5]))
    assert out[0] == 1.0 and out[1] == 4.0 and math.isnan(out[2])


def test_piecewise_branches_do_not_leak_nan():
    # The unselected branch is infinite/NaN at these points: if_else must not mix it in.
    f = cas(sp.Piecewise((1 / x, sp.Ne(x, 0)), (0, True))
            + sp.Piecewise((sp.log(x), x > 0), (1, True)), (x,))
    np.testing.assert_array_equal(f(np.array([0.0, -1.0])), [1.0, 0.0])


def test_unknown_functions_raise_codegenerror_naming_them():
    g = sp.Function("g")
    with pytest.raises(CodegenError, match=r"gamma.*undefined function 'g'|undefined function "
                                           r"'g'.*gamma") as info:
        cas(sp.sin(x) + sp.gamma(x) + g(y))
    assert "Fix:" in str(info.value)
    assert bridge.unsupported(sp.gamma(x) + g(y) + sp.sin(z)) == [g(y), sp.gamma(x)]


@pytest.mark.parametrize("expr, words", [
    (sp.Symbol("x") + 1, "other assumptions"),          # same name, not real
    (sp.Symbol("w", real=True), "known:"),
    (sp.I * x, "ImaginaryUnit"),
    (sp.Derivative(sp.Function("g")(x), x), "Derivative"),
])
def test_other_conversion_errors_say_what_and_how(expr, words):
    with pytest.raises(CodegenError, match=words):
        cas(expr)


def test_a_symbol_in_two_input_groups_is_an_error():
    with pytest.raises(CodegenError, match="twice"):
        bridge.casadi_function("f", [("a", [x]), ("b", [x])], [("u", [x])])


def test_shared_subtrees_convert_once():
    e = x
    for _ in range(40):                       # 2^40 nodes as a tree, 120 distinct nodes
        e = sp.sin(e) * sp.cos(e) + y
    # Unmemoised, the conversion would walk 2^40 nodes; the instruction count shows each
    # distinct node converted once (the conversion time is a benchmark matter, not a test's).
    f = bridge.casadi_function("deep", [("v", [x, y])], [("u", [e])])
    assert f.n_instructions() < 10 * 40
    ref = 0.1
    for _ in range(40):
        ref = math.sin(ref) * math.cos(ref) + 0.2
    assert float(f([0.1, 0.2])) == pytest.approx(ref, rel=1e-13)


def test_long_chains_do_not_recurse():
    e = x
    for _ in range(3000):
        e = sp.sin(e) + x
    f = bridge.casadi_function("chain", [("v", [x])], [("u", [e])])
    ref = 0.3
    for _ in range(3000):                     # the same chain in plain floats
        ref = math.sin(ref) + 0.3
    # e -> sin(e) + 0.3 contracts (|cos| < 0.4 near its fixed point), so the rounding of
    # the two evaluations does not accumulate: they agree like any one expression (RTOL).
    assert float(f(0.3)) == pytest.approx(ref, rel=RTOL, abs=0)


def test_a_shared_cache_reuses_conversions_across_calls():
    s = ca.SX.sym("s", 2)
    mapping, cache = {x: s[0], y: s[1]}, {}
    common = sp.atan2(y, x) + sp.sqrt(x**2 + y**2)
    first = bridge.to_casadi(common * 2, mapping, cache)
    size = len(cache)
    second = bridge.to_casadi(common + 1, mapping, cache)
    assert len(cache) <= size + 3              # only the new root and its constant
    assert ca.depends_on(first, s) and ca.depends_on(second, s)
    both = ca.Function("both", [s], [first, second])
    a, b = 0.3, -1.2
    want = math.atan2(b, a) + math.hypot(a, b)
    got = [float(v) for v in both([a, b])]
    assert got == pytest.approx([2 * want, want + 1], rel=RTOL, abs=ATOL)
