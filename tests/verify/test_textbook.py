"""Textbook Lyapunov problems, each answer derived here before the verifier is asked.

Every test names its source (book, edition, example or section), derives the expected
answer without flatctl -- V-dot by ``sympy.diff`` and by hand, linearization eigenvalues,
conserved quantities differentiated, explicit solutions that do not converge, the exact
sign of V-dot at a reported counterexample at 50 digits -- and then asserts what
:func:`flatctl.verify.verify_lyapunov` must say. A wrong claim (proven or asymptotically
stable where it is false, refuted where it holds) or an "unknown" where the verifier's own
methods reach the proof is kept as the right assertion under ``xfail(strict=True)``.

Sources, by short name:

- Khalil: H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall, 2002.
- Slotine & Li: J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991.
- Strogatz: S. H. Strogatz, *Nonlinear Dynamics and Chaos*, 2nd ed., Westview, 2015.
- Sastry: S. Sastry, *Nonlinear Systems: Analysis, Stability, and Control*, Springer, 1999.
- Parrilo: P. A. Parrilo, *Structured Semidefinite Programs and Semialgebraic Geometry
  Methods in Robustness and Optimization*, PhD thesis, Caltech, 2000.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.symbolic import System
from flatctl.verify import Region, Verdict, verify_lyapunov

#: Digits of the independent evaluation of V-dot (or V) at a reported counterexample.
DIGITS = 50
#: Wall-clock hang guard of the time-budget case (not a performance assertion).
HANG_GUARD_S = 30.0

# Plain symbols: flatctl matches expressions to its own (real) symbols by name.
x, y, z, v, u = sp.symbols("x y z v u")
x1, x2 = sp.symbols("x1 x2")
q1, p1, q2, p2 = sp.symbols("q1 p1 q2 p2")
w1, w2, w3 = sp.symbols("w1 w2 w3")
th, om = sp.symbols("theta omega")
a, b, c, k, k1, k2, r, sigma, gamma = sp.symbols("a b c k k1 k2 r sigma gamma")
t = sp.Symbol("t", real=True)


def lie(V, f, states) -> sp.Expr:
    """V-dot = grad V . f, computed here with sympy.diff (not by flatctl)."""
    return sp.expand(sum((sp.diff(V, s) * fi for s, fi in zip(states, f)), sp.Integer(0)))


def plain(e) -> sp.Basic:
    """``e`` with every symbol renamed to a plain Symbol of the same name, so results of
    flatctl (real, positive symbols) compare with the expressions derived here."""
    e = sp.sympify(e)
    return e.xreplace({s: sp.Symbol(s.name) for s in e.free_symbols})


def same(got, expected) -> bool:
    return sp.simplify(plain(got) - plain(expected)) == 0


def exact_point(cex) -> dict:
    """The counterexample's exact coordinates (states and parameters) by name."""
    return {str(s): sp.sympify(val) for s, val in cex.point}


def at(expr, point: dict, digits: int = DIGITS) -> sp.Expr:
    """``expr`` at an exact point (names -> values), evaluated to ``digits`` digits."""
    return sp.N(plain(expr).xreplace({sp.Symbol(n): val for n, val in point.items()}), digits)


def eigenvalues(f, states, eq=None) -> list:
    """Eigenvalues of the Jacobian of ``f`` at ``eq`` (default: the origin), by sympy."""
    eq = eq or {}
    J = sp.Matrix(f).jacobian(sp.Matrix(states)).subs({s: eq.get(s, 0) for s in states})
    return J.eigenvals(multiple=True)


def system(name, states, f, inputs=(), parameters=(), positive=()) -> System:
    return System.create(name, [s.name for s in states], [i.name for i in inputs],
                         {s.name: fi for s, fi in zip(states, f)},
                         [p.name for p in parameters], positive=[p.name for p in positive])


def assert_conservative(res):
    """V-dot == 0: the verdict says so, and asymptotic stability is never claimed; when it
    is denied, LaSalle's invariant family through the equilibrium is the reason."""
    assert res.verdict is Verdict.IDENTICALLY_ZERO and res.vdot_identically_zero
    assert same(res.vdot, 0)
    assert res.asymptotically_stable is not True
    if res.asymptotically_stable is False:
        assert res.lasalle is not None
        assert "family-through-equilibrium" in {br.kind for br in res.lasalle.branches}
        assert res.claim("not asymptotically stable").accepted


def assert_vdot_counterexample(res, vdot_expected):
    """A refutation of V-dot <= 0 whose point really has V-dot > 0 (recomputed here)."""
    assert res.status == "refuted" and res.verdict is Verdict.INDEFINITE
    cex = res.counterexample
    assert cex is not None and cex.quantity == "vdot"
    point = exact_point(cex)
    value = at(vdot_expected, point)
    assert value.is_number and value > 0
    assert cex.vdot == pytest.approx(float(value), rel=1e-9)
    return cex, point


def assert_V_zero_counterexample(res, V):
    """A refutation of V > 0: an exact point off the equilibrium where V = 0 (checked here)."""
    assert res.status == "refuted" and res.V_positive_definite is False
    cex = res.counterexample
    assert cex is not None and cex.quantity == "V"
    point = exact_point(cex)
    assert sp.simplify(plain(V).xreplace({sp.Symbol(n): val for n, val in point.items()})) == 0
    assert cex.radius > 0
    return cex, point


# ============================================================== conservative systems
def test_undamped_duffing_energy_is_conserved_stable_not_asymptotically():
    # Strogatz, Sec. 6.5 (conservative systems x'' = -dV/dx, Theorem 6.5.1: isolated minima
    # of the energy are nonlinear centers) with the hardening-spring potential
    # x^2/2 + x^4/4 of the undamped Duffing oscillator x'' + x + x^3 = 0.
    f = (y, -x - x**3)
    E = y**2 / 2 + x**2 / 2 + x**4 / 4
    assert lie(E, f, (x, y)) == 0                     # E is a first integral
    assert sorted(eigenvalues(f, (x, y)), key=str) == sorted([sp.I, -sp.I], key=str)  # center
    # E(x0, 0) = x0^2/2 + x0^4/4 > 0 stays constant along the solution: no convergence.
    res = verify_lyapunov(system("duffing", (x, y), f), E)
    assert res.proven and res.status == "proven"
    assert_conservative(res)


def test_undamped_pendulum_energy_on_a_ball_and_globally():
    # Khalil, Example 4.2: x1' = x2, x2' = -a sin x1 (no friction), V = a(1 - cos x1) + x2^2/2,
    # V-dot = 0: stable, not asymptotically stable; also Strogatz, Sec. 6.7 (pendulum).
    f = (x2, -a * sp.sin(x1))
    V = a * (1 - sp.cos(x1)) + x2**2 / 2
    assert lie(V, f, (x1, x2)) == 0
    assert all(sp.expand(lam**2 + a) == 0 for lam in eigenvalues(f, (x1, x2)))  # +-i sqrt a
    # 1 - cos x1 = 2 sin(x1/2)^2 > 0 for 0 < |x1| < 2 pi: V is positive definite on a ball of
    # radius < 2 pi, and V(2 pi, 0) = 0 globally.
    assert sp.simplify(1 - sp.cos(x1) - 2 * sp.sin(x1 / 2) ** 2) == 0
    sys_ = system("pendulum", (x1, x2), f, parameters=(a,), positive=(a,))
    res = verify_lyapunov(sys_, V, region=Region.ball(1))
    assert res.proven
    assert_conservative(res)
    glob = verify_lyapunov(sys_, V)
    assert not glob.proven
    _, point = assert_V_zero_counterexample(glob, V)
    assert abs(point["x1"]) == 2 * sp.pi and point["x2"] == 0


def test_lotka_volterra_first_integral_around_one_one():
    # The Lotka-Volterra predator-prey equations with their conserved quantity (Sastry, Ch. 2,
    # planar dynamical systems; example number not confirmed): x' = x - xy, y' = xy - y,
    # H = x - ln x + y - ln y - 2, equilibrium (1, 1).
    f = (x - x * y, x * y - y)
    H = x - sp.log(x) + y - sp.log(y) - 2
    assert sp.simplify(lie(H, f, (x, y))) == 0                   # conserved
    eq = {x: 1, y: 1}
    assert set(eigenvalues(f, (x, y), eq)) == {sp.I, -sp.I}       # linearization: a center
    # phi(s) = s - 1 - ln s: phi(1) = phi'(1) = 0, phi'' = 1/s^2 > 0: H > 0 on the open
    # quadrant except at (1, 1); H(1, 1) = 0.
    s_ = sp.Symbol("s")
    phi = s_ - 1 - sp.log(s_)
    assert phi.subs(s_, 1) == 0 and sp.diff(phi, s_).subs(s_, 1) == 0
    assert sp.simplify(sp.diff(phi, s_, 2) - 1 / s_**2) == 0
    assert H.subs(eq) == 0
    sys_ = system("lotka-volterra", (x, y), f)
    half = sp.Rational(1, 2)
    res = verify_lyapunov(sys_, H, equilibrium={"x": 1, "y": 1},
                          region=Region.box({"x": (half, 2), "y": (half, 2)}))
    assert res.proven
    assert_conservative(res)
    # On the whole quadrant no rule shows x - 1 - ln x >= 0: proven or unknown, never refuted.
    glob = verify_lyapunov(sys_, H, equilibrium={"x": 1, "y": 1},
                           domain=[x > 0, y > 0])
    assert glob.status in ("proven", "unknown")
    assert glob.asymptotically_stable is not True
    assert glob.verdict is Verdict.IDENTICALLY_ZERO


def test_free_rigid_body_energy_casimir_about_the_major_axis():
    # Euler's equations of the free rigid body, i.e. Khalil's rigid-spacecraft exercise model
    # J w' = (J w) x w + u with u = 0 (exercise number not confirmed): I1 w1' = (I2 - I3) w2 w3,
    # ..., with I = (1, 2, 3); equilibrium: steady spin (0, 0, 1) about the major axis.
    I1, I2, I3 = 1, 2, 3
    f = (sp.Rational(I2 - I3, I1) * w2 * w3, sp.Rational(I3 - I1, I2) * w3 * w1,
         sp.Rational(I1 - I2, I3) * w1 * w2)
    W = (w1, w2, w3)
    E2 = I1 * w1**2 + I2 * w2**2 + I3 * w3**2              # twice the kinetic energy
    L2 = I1**2 * w1**2 + I2**2 * w2**2 + I3**2 * w3**2     # |angular momentum|^2
    assert lie(E2, f, W) == 0 and lie(L2, f, W) == 0       # both first integrals
    # Combined (energy-Casimir): I3*E2 - L2 = 2 w1^2 + 2 w2^2 >= 0, and (L2 - 9)^2 pins w3.
    assert sp.expand(I3 * E2 - L2 - 2 * w1**2 - 2 * w2**2) == 0
    V = (I3 * E2 - L2) + (L2 - 9) ** 2
    eq = {w1: 0, w2: 0, w3: 1}
    assert V.subs(eq) == 0 and V.subs({w1: 0, w2: 0, w3: -1}) == 0  # zero at the reverse spin
    # Not asymptotic: every (0, 0, s) is an equilibrium (f = 0), arbitrarily close to (0, 0, 1).
    assert all(fi.subs({w1: 0, w2: 0, w3: 1 + sp.Rational(1, 100)}) == 0 for fi in f)
    sys_ = system("rigid-body", W, f)
    res = verify_lyapunov(sys_, V, equilibrium={"w3": 1}, region=Region.ball(1))
    assert res.proven
    assert_conservative(res)
    glob = verify_lyapunov(sys_, V, equilibrium={"w3": 1})
    assert not glob.proven
    _, point = assert_V_zero_counterexample(glob, V)
    assert (point["w1"], point["w2"], point["w3"]) == (0, 0, -1)


# ============================================================== LaSalle
def test_coupled_oscillators_with_a_damper_are_not_asymptotically_stable():
    # Khalil, Sec. 4.2, Theorem 4.4 (LaSalle) applied to two unit oscillators coupled by a
    # damper u = -c (p1 - p2): the in-phase mode is undamped.
    f = (p1, -q1 + u, p2, -q2 - u)
    S = (q1, p1, q2, p2)
    law = {u: -c * (p1 - p2)}
    closed = [fi.subs(law) for fi in f]
    V = (q1**2 + p1**2 + q2**2 + p2**2) / 2
    assert sp.expand(lie(V, closed, S) + c * (p1 - p2) ** 2) == 0
    # q1 = q2 = cos t, p1 = p2 = -sin t solves the closed loop, with V = 1 forever.
    sol = {q1: sp.cos(t), p1: -sp.sin(t), q2: sp.cos(t), p2: -sp.sin(t)}
    assert all(sp.simplify(sp.diff(sol[s], t) - fi.subs(sol)) == 0 for s, fi in zip(S, closed))
    assert sp.simplify(V.subs(sol)) == 1
    assert {sp.I, -sp.I} <= set(eigenvalues(closed, S))       # an undamped pair, any c
    sys_ = system("coupled", S, f, inputs=(u,), parameters=(c,), positive=(c,))
    res = verify_lyapunov(sys_, V, {"u": -c * (p1 - p2)})
    assert same(res.vdot, -c * (p1 - p2) ** 2)
    assert res.proven and res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.asymptotically_stable is False
    inv = plain(res.lasalle.invariant_set)
    assert inv.subs({s: val.subs(t, sp.Rational(1, 3)) for s, val in sol.items()}) is sp.true
    assert inv == sp.And(sp.Eq(p2, p1), sp.Eq(q2, q1))


def test_two_mass_chain_with_one_damper_is_asymptotically_stable():
    # Khalil, Sec. 4.2, Corollary 4.2 (Barbashin-Krasovskii, via LaSalle): wall - spring - m1 -
    # spring - m2, damper on m2 only; unit masses and springs.
    f = (p1, -2 * q1 + q2, p2, q1 - q2 - c * p2)
    S = (q1, p1, q2, p2)
    V = (p1**2 + p2**2) / 2 + q1**2 / 2 + (q2 - q1) ** 2 / 2
    assert sp.expand(lie(V, f, S) + c * p2**2) == 0
    # On p2 = 0: q2' = 0, p2' = q1 - q2 = 0, so q1 = q2 constant, p1 = 0, p1' = -q1 = 0.
    for cval in (sp.Rational(1, 2), 1, 3):
        lam = np.linalg.eigvals(np.array(sp.Matrix(f).jacobian(S).subs(c, cval), dtype=float))
        assert np.all(lam.real < 0)
    sys_ = system("chain", S, f, parameters=(c,), positive=(c,))
    res = verify_lyapunov(sys_, V)
    assert same(res.vdot, -c * p2**2)
    assert res.proven and res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.asymptotically_stable is True
    assert plain(res.lasalle.invariant_set) == sp.And(*[sp.Eq(s, 0) for s in S])


def test_mass_spring_damper_lasalle():
    # Khalil, Sec. 1.2.3 (mass-spring system, linear spring and viscous friction) with
    # Corollary 4.2; V = k x^2/2 + v^2/2 (energy), V-dot = -c v^2.
    f = (v, -k * x - c * v)
    V = k * x**2 / 2 + v**2 / 2
    assert sp.expand(lie(V, f, (x, v)) + c * v**2) == 0
    lam = eigenvalues(f, (x, v))             # roots of s^2 + c s + k: sum -c, product k
    assert sp.simplify(sum(lam) + c) == 0 and sp.simplify(sp.Mul(*lam) - k) == 0
    sys_ = system("msd", (x, v), f, parameters=(k, c), positive=(k, c))
    res = verify_lyapunov(sys_, V)
    assert same(res.vdot, -c * v**2)
    assert res.proven and res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.asymptotically_stable is True
    assert plain(res.lasalle.invariant_set) == sp.And(sp.Eq(x, 0), sp.Eq(v, 0))


def test_unicycle_stable_not_asymptotically_stable():
    # The unicycle x' = v cos th, y' = v sin th, th' = omega with the law of the project's
    # model file, v = -k1 (x cos th + y sin th), omega = -k2 th, and V = (x^2 + y^2 + th^2)/2;
    # the invariant set by Khalil, Theorem 4.4 (LaSalle). Not a numbered textbook example.
    f = (v * sp.cos(th), v * sp.sin(th), om)
    S = (x, y, th)
    law = {v: -k1 * (x * sp.cos(th) + y * sp.sin(th)), om: -k2 * th}
    closed = [fi.subs(law) for fi in f]
    V = (x**2 + y**2 + th**2) / 2
    expected = -k1 * (x * sp.cos(th) + y * sp.sin(th)) ** 2 - k2 * th**2
    assert sp.simplify(lie(V, closed, S) - expected) == 0
    # (0, y0, 0) is an equilibrium for every y0: solutions that stay away from the origin.
    assert all(fi.subs({x: 0, y: sp.Rational(1, 10), th: 0}) == 0 for fi in closed)
    sys_ = system("unicycle", S, f, inputs=(v, om), parameters=(k1, k2), positive=(k1, k2))
    res = verify_lyapunov(sys_, V, {"v": law[v], "omega": law[om]})
    assert same(res.vdot, expected)
    assert res.proven and res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.asymptotically_stable is False
    assert plain(res.lasalle.invariant_set) == sp.And(sp.Eq(x, 0), sp.Eq(th, 0))
    assert res.lasalle.asymptotically_stable is False


def test_adaptive_control_line_of_equilibria_numeric():
    # Khalil, Sec. 1.2.6 (adaptive control) and its LaSalle example in Sec. 4.2 (Example 4.10;
    # number not confirmed): y' = a y + u, u = -kk y, kk' = gamma y^2; here a = 1, gamma = 1,
    # V = y^2/2 + (kk - b)^2/(2 gamma) with b = 2 > a: V-dot = -(b - a) y^2.
    kk = sp.Symbol("kk")
    f = (y - kk * y, y**2)
    V = y**2 / 2 + (kk - 2) ** 2 / 2
    assert sp.expand(lie(V, f, (y, kk)) + y**2) == 0
    # every (0, kk0) is an equilibrium: not asymptotically stable.
    assert all(fi.subs({y: 0, kk: sp.Rational(21, 10)}) == 0 for fi in f)
    res = verify_lyapunov(system("adaptive", (y, kk), f), V, equilibrium={"kk": 2})
    assert same(res.vdot, -y**2)
    assert res.proven and res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.asymptotically_stable is False
    assert plain(res.lasalle.invariant_set) == sp.Eq(y, 0)


def test_adaptive_control_parametric_equilibrium_with_b_greater_than_a():
    # Khalil, as above, with a, b real parameters, gamma > 0 and the relation b > a.
    kk = sp.Symbol("kk")
    f = (a * y - kk * y, gamma * y**2)
    V = y**2 / 2 + (kk - b) ** 2 / (2 * gamma)
    assert sp.expand(lie(V, f, (y, kk)) + (b - a) * y**2) == 0
    sys_ = system("adaptive-p", (y, kk), f, parameters=(a, b, gamma), positive=(gamma,))
    res = verify_lyapunov(sys_, V, equilibrium={"kk": b}, assumptions=[sys_["b"] > sys_["a"]])
    assert res.proven and res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert res.asymptotically_stable is not True   # the line y = 0 is equilibria


def test_adaptive_control_parametric_equilibrium_without_b_greater_than_a():
    # Same; without b > a, V-dot = (a - b) y^2 > 0 for b < a: refuted with b < a.
    kk = sp.Symbol("kk")
    f = (a * y - kk * y, gamma * y**2)
    V = y**2 / 2 + (kk - b) ** 2 / (2 * gamma)
    sys_ = system("adaptive-p", (y, kk), f, parameters=(a, b, gamma), positive=(gamma,))
    res = verify_lyapunov(sys_, V, equilibrium={"kk": b})
    _, point = assert_vdot_counterexample(res, (a - b) * y**2)
    assert point["b"] < point["a"]


# ============================================================== local-only results
def test_damped_pendulum_energy_globally_refuted_locally_asymptotically_stable():
    # Khalil, Example 4.3 (pendulum with friction, a = b = 1): V = (1 - cos x1) + x2^2/2 has
    # V-dot = -x2^2; V vanishes at (2 pi, 0), so it is positive definite only locally; on
    # |x| <= 1 LaSalle (x2 = 0 forces sin x1 = 0, i.e. x1 = 0) gives asymptotic stability.
    f = (x2, -sp.sin(x1) - x2)
    V = 1 - sp.cos(x1) + x2**2 / 2
    assert sp.expand(lie(V, f, (x1, x2)) + x2**2) == 0
    lam = eigenvalues(f, (x1, x2))
    assert all(sp.re(e) < 0 for e in lam)                  # (-1 +- i sqrt 3)/2
    sys_ = system("damped-pendulum", (x1, x2), f)
    glob = verify_lyapunov(sys_, V)
    assert not glob.proven and glob.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    _, point = assert_V_zero_counterexample(glob, V)
    assert abs(point["x1"]) == 2 * sp.pi and point["x2"] == 0
    loc = verify_lyapunov(sys_, V, region=Region.ball(1))
    assert same(loc.vdot, -x2**2)
    assert loc.proven and loc.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert loc.asymptotically_stable is True


def test_damped_pendulum_energy_on_the_sublevel_set_below_the_saddle():
    # Khalil, Example 4.3 and Sec. 8.2 (estimates Omega_c = {V <= c} of the region of
    # attraction): with c = 1 < 2 = V(pi, 0), the component of {V <= 1} around 0 satisfies
    # cos x1 >= x2^2/2 >= 0, so |x1| <= pi/2; there V > 0 off 0, V-dot = -x2^2 <= 0, and
    # LaSalle leaves only the origin: asymptotically stable.
    f = (x2, -sp.sin(x1) - x2)
    V = 1 - sp.cos(x1) + x2**2 / 2
    assert V.subs({x1: sp.pi, x2: 0}) == 2                     # the saddle level
    # V - 1 = x2^2/2 - cos x1: V <= 1 needs cos x1 >= 0; on x1 = +-pi/2, V = 1 + x2^2/2 >= 1,
    # and for pi/2 < |x1| < 3 pi/2, V > 1: the component is {|x1| <= pi/2, V <= 1}.
    assert sp.expand(V - 1 - x2**2 / 2 + sp.cos(x1)) == 0
    assert sp.expand(V.subs(x1, sp.pi / 2) - 1 - x2**2 / 2) == 0
    res = verify_lyapunov(system("damped-pendulum", (x1, x2), f), V, region=Region.sublevel(1))
    assert res.status != "refuted"
    assert res.proven and res.asymptotically_stable is True


def test_subcritical_pitchfork_refuted_globally_proven_on_a_small_ball():
    # Strogatz, Sec. 3.4 (subcritical pitchfork x' = r x + x^3) with r = -1: the origin is
    # stable, the fixed points +-1 unstable. V = x^2/2, V-dot = -x^2 + x^4 = -x^2 (1 - x^2).
    f = (-x + x**3,)
    V = x**2 / 2
    vdot = -x**2 + x**4
    assert lie(V, f, (x,)) == vdot
    assert eigenvalues(f, (x,)) == [-1]
    sys_ = system("pitchfork", (x,), f)
    glob = verify_lyapunov(sys_, V)
    _, point = assert_vdot_counterexample(glob, vdot)
    assert abs(point["x"]) > 1                          # V-dot <= 0 exactly on |x| <= 1
    loc = verify_lyapunov(sys_, V, region=Region.ball(sp.Rational(1, 2)))
    assert same(loc.vdot, vdot)
    assert loc.proven and loc.verdict is Verdict.NEGATIVE_DEFINITE
    assert loc.asymptotically_stable is True


def _reverse_van_der_pol():
    """Khalil, Sec. 8.2 (Example 8.5, the Van der Pol equation in reverse time, and the
    estimate with the Lyapunov-equation P, Example 8.8): x1' = -x2, x2' = x1 + (x1^2 - 1) x2,
    V = x^T P x with A^T P + P A = -I solved here (lambda_min(P) = 0.691)."""
    f = (-x2, x1 + (x1**2 - 1) * x2)
    A = sp.Matrix(f).jacobian([x1, x2]).subs({x1: 0, x2: 0})
    pa, pb, pc = sp.symbols("pa pb pc")
    P = sp.Matrix([[pa, pb], [pb, pc]])
    sol = sp.solve(list(A.T * P + P * A + sp.eye(2)), [pa, pb, pc], dict=True)
    assert len(sol) == 1
    P = P.subs(sol[0])
    assert sp.Matrix([[sp.Rational(3, 2), -sp.Rational(1, 2)], [-sp.Rational(1, 2), 1]]) == P
    assert min(P.eigenvals(), key=float) == (5 - sp.sqrt(5)) / 4     # 0.691 > 0
    X = sp.Matrix([x1, x2])
    V = sp.expand((X.T * P * X)[0, 0])
    vdot = -(x1**2 + x2**2) - x1**3 * x2 + 2 * x1**2 * x2**2     # by hand
    assert sp.expand(lie(V, f, (x1, x2)) - vdot) == 0
    assert all(sp.re(e) < 0 for e in eigenvalues(f, (x1, x2)))   # (-1 +- i sqrt 3)/2
    return f, V, vdot


def _vdp_level_supremum(V, vdot) -> float:
    """min of V over {V-dot = 0, x != 0}: V-dot(r u) = -r^2 + r^4 q(u) on the unit circle."""
    phi = np.linspace(0.0, 2 * np.pi, 400_001)
    cu, su = np.cos(phi), np.sin(phi)
    q = -(cu**3) * su + 2 * cu**2 * su**2
    Vu = 1.5 * cu**2 - cu * su + su**2
    mask = q > 0
    return float(np.min(Vu[mask] / q[mask]))


def test_reverse_van_der_pol_sublevel_two_is_certified():
    f, V, vdot = _reverse_van_der_pol()
    c_sup = _vdp_level_supremum(V, vdot)
    assert 2 < c_sup < 3                 # about 2.30: {V <= 2} is inside, {V <= 3} is not
    res = verify_lyapunov(system("vdp-reverse", (x1, x2), f), V, region=Region.sublevel(2))
    assert same(res.vdot, vdot)
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


def test_reverse_van_der_pol_sublevel_three_is_not_proven():
    f, V, vdot = _reverse_van_der_pol()
    # numpy: V-dot > 0 at sampled points of {V <= 3} (the ellipse is convex, so connected).
    g = np.linspace(-2.0, 2.0, 801)
    X1, X2 = np.meshgrid(g, g)
    Vn = sp.lambdify((x1, x2), V, "numpy")(X1, X2)
    Dn = sp.lambdify((x1, x2), vdot, "numpy")(X1, X2)
    assert np.any((Vn <= 3) & (Dn > 0))
    res = verify_lyapunov(system("vdp-reverse", (x1, x2), f), V, region=Region.sublevel(3))
    assert not res.proven and res.status in ("refuted", "unknown")
    assert res.asymptotically_stable is not True
    if res.status == "refuted":
        _, point = assert_vdot_counterexample(res, vdot)
        assert at(V, point) <= 3


def _slotine_li():
    """Slotine & Li, Example 3.8: (f, V, V-dot)."""
    f = (x1 * (x1**2 + x2**2 - 2) - 4 * x1 * x2**2, 4 * x1**2 * x2 + x2 * (x1**2 + x2**2 - 2))
    V = x1**2 + x2**2
    return f, V, 2 * (x1**2 + x2**2) * (x1**2 + x2**2 - 2)


@pytest.fixture(scope="module")
def slotine_li_on_the_unit_ball():
    """Example 3.8 verified on |x| <= 1, once for the two tests that read the result."""
    f, V, _ = _slotine_li()
    return verify_lyapunov(system("slotine-li", (x1, x2), f), V, region=Region.ball(1))


def test_slotine_li_ball_example_globally_refuted(slotine_li_on_the_unit_ball):
    # Slotine & Li, Sec. 3.4.1, Example 3.8 (local stability by the direct method):
    # x1' = x1 (x1^2 + x2^2 - 2) - 4 x1 x2^2, x2' = 4 x1^2 x2 + x2 (x1^2 + x2^2 - 2),
    # V = x1^2 + x2^2, V-dot = 2 (x1^2 + x2^2)(x1^2 + x2^2 - 2): AS on the ball |x| < sqrt 2.
    f = (x1 * (x1**2 + x2**2 - 2) - 4 * x1 * x2**2, 4 * x1**2 * x2 + x2 * (x1**2 + x2**2 - 2))
    V = x1**2 + x2**2
    vdot = 2 * (x1**2 + x2**2) * (x1**2 + x2**2 - 2)
    assert sp.expand(lie(V, f, (x1, x2)) - vdot) == 0
    assert eigenvalues(f, (x1, x2)) == [-2, -2]
    glob = verify_lyapunov(system("slotine-li", (x1, x2), f), V)
    cex, _ = assert_vdot_counterexample(glob, vdot)
    assert cex.radius > np.sqrt(2)
    assert (f, V, vdot) == _slotine_li()
    loc = slotine_li_on_the_unit_ball
    assert same(loc.vdot, vdot)
    assert loc.proven


def test_slotine_li_ball_example_asymptotically_stable_on_the_unit_ball(
        slotine_li_on_the_unit_ball):
    # on |x| <= 1: x1^2 + x2^2 - 2 <= -1 < 0, so V-dot < 0 except at the origin.
    res = slotine_li_on_the_unit_ball
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


def _strict_pendulum():
    """Khalil, Example 4.3 (second part): V = x^T P x / 2 + a (1 - cos x1) with a = b = 1,
    P = [[b^2/2, b/2], [b/2, 1]]: V-dot = -(b/2)(a x1 sin x1 + x2^2)."""
    f = (x2, -sp.sin(x1) - x2)
    X = sp.Matrix([x1, x2])
    P = sp.Matrix([[sp.Rational(1, 2), sp.Rational(1, 2)], [sp.Rational(1, 2), 1]])
    assert all(ev > 0 for ev in P.eigenvals())
    V = (X.T * P * X)[0, 0] / 2 + 1 - sp.cos(x1)
    assert sp.expand(V - ((x1 + x2) ** 2 / 4 + x2**2 / 4 + 1 - sp.cos(x1))) == 0
    vdot = -(x1 * sp.sin(x1) + x2**2) / 2
    assert sp.simplify(lie(V, f, (x1, x2)) - vdot) == 0
    return f, V, vdot


def test_khalil_strict_pendulum_function_on_a_ball_of_radius_three():
    f, V, vdot = _strict_pendulum()
    # |x1| <= 3 < pi on the ball: x1 sin x1 > 0 for 0 < |x1| <= 3.
    assert sp.N(3 * sp.sin(3), DIGITS) > 0 and sp.pi > 3
    res = verify_lyapunov(system("pendulum-strict", (x1, x2), f), V, region=Region.ball(3))
    assert same(res.vdot, vdot)
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


def test_khalil_strict_pendulum_function_on_a_sublevel_set():
    f, V, _ = _strict_pendulum()
    # V <= 1 implies 1 - cos x1 <= 1, i.e. cos x1 >= 0: the component is in |x1| <= pi/2.
    res = verify_lyapunov(system("pendulum-strict", (x1, x2), f), V, region=Region.sublevel(1))
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


# ============================================================== sector nonlinearities
def test_tanh_sector_globally():
    # Khalil, Example 4.1 (x' = -g(x) with x g(x) > 0 for x != 0; V = x^2/2 gives
    # V-dot = -x g(x)) with g = tanh.
    f = (-sp.tanh(x),)
    V = x**2 / 2
    assert lie(V, f, (x,)) == -x * sp.tanh(x)
    assert eigenvalues(f, (x,)) == [-1]
    res = verify_lyapunov(system("tanh", (x,), f), V)
    assert same(res.vdot, -x * sp.tanh(x))
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


def test_cubic_plus_relay_sector_globally():
    # Khalil, Example 4.1 with g(x) = x^3 + sign(x) (a relay: discontinuous at 0, solutions in
    # Filippov's sense reach 0 in finite time); V-dot = -x^4 - |x| < 0 for x != 0.
    f = (-x**3 - sp.sign(x),)
    V = x**2 / 2
    vdot = -x**4 - x * sp.sign(x)
    assert lie(V, f, (x,)) == sp.expand(vdot)
    xr = sp.Symbol("xr", real=True)
    assert sp.simplify(xr * sp.sign(xr) - sp.Abs(xr)) == 0
    res = verify_lyapunov(system("relay", (x,), f), V)
    assert same(res.vdot, vdot)
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


def test_saturated_spring_with_a_lure_type_function():
    # Khalil, Example 4.3's construction (V = x^T P x / 2 + integral of the restoring force,
    # the Lur'e form) for x'' + c x' + sat(x) = 0, sat(s) = min(max(s, -1), 1), c > 0:
    # V = ((c x1 + x2)^2 + x2^2)/4 + int_0^x1 sat, int_0^s sat = s sat(s) - sat(s)^2/2,
    # V-dot = -(c/2)(x1 sat(x1) + x2^2): globally asymptotically stable.
    sat = sp.Min(sp.Max(x1, -1), 1)
    f = (x2, -sat - c * x2)
    integral = x1 * sat - sat**2 / 2
    for s_val, want in ((sp.Rational(1, 2), sp.Rational(1, 8)), (3, sp.Rational(5, 2)),
                        (-3, sp.Rational(5, 2))):
        assert integral.subs(x1, s_val) == want                    # s^2/2 or |s| - 1/2
    V = ((c * x1 + x2) ** 2 + x2**2) / 4 + integral
    vdot = -(c / 2) * (x1 * sat + x2**2)
    res = verify_lyapunov(system("saturated", (x1, x2), f, parameters=(c,), positive=(c,)), V)
    # flatctl's V-dot equals the hand-derived one off the kinks |x1| = 1 (exact rationals)
    rng = np.random.default_rng(3)
    for _ in range(12):
        pt = {x1: sp.Rational(int(rng.integers(-300, 300)), 101),
              x2: sp.Rational(int(rng.integers(-300, 300)), 103), c: sp.Rational(7, 5)}
        assert sp.simplify(plain(res.vdot).xreplace(pt) - vdot.xreplace(pt)) == 0
    # Piecewise sector terms are outside the rule library: proven or unknown, never wrong.
    assert res.status in ("proven", "unknown")
    assert res.asymptotically_stable is not False
    if res.proven:
        assert res.asymptotically_stable is True


def test_sine_sector_needs_abs_x_at_most_pi():
    # Khalil, Example 4.1 with g = sin on (-a, a), a = pi (x sin x > 0 for 0 < |x| < pi);
    # Strogatz, Example 2.4.1 (x' = sin x; here time reversed).
    f = (-sp.sin(x),)
    V = x**2 / 2
    vdot = -x * sp.sin(x)
    assert lie(V, f, (x,)) == vdot
    sys_ = system("sine", (x,), f)
    res = verify_lyapunov(sys_, V, region=Region.ball(3))
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True
    wide = verify_lyapunov(sys_, V, region=Region.ball(4))
    _, point = assert_vdot_counterexample(wide, vdot)
    assert sp.pi < abs(point["x"]) <= 4


# ============================================================== parameter-dependent answers
def test_proportional_gain_positive_versus_real():
    # Khalil, Example 4.1 with g(x) = k x: x' = u, u = -k x, V = x^2/2, V-dot = -k x^2.
    f = (u,)
    V = x**2 / 2
    assert lie(V, [fi.subs(u, -k * x) for fi in f], (x,)) == -k * x**2
    sys_ = system("gain", (x,), f, inputs=(u,), parameters=(k,), positive=(k,))
    pos = verify_lyapunov(sys_, V, {"u": -k * x})
    assert pos.proven and pos.verdict is Verdict.NEGATIVE_DEFINITE
    assert pos.asymptotically_stable is True
    real = verify_lyapunov(sys_, V, {"u": -k * x}, assumptions={"k": "real"})
    cex, point = assert_vdot_counterexample(real, -k * x**2)
    assert point["k"] < 0 and cex.parameters["k"] < 0


def _damped_oscillator_real_c():
    f = (v, -x - c * v)
    V = x**2 / 2 + v**2 / 2
    assert sp.expand(lie(V, f, (x, v)) + c * v**2) == 0
    return system("oscillator", (x, v), f, parameters=(c,)), V


@pytest.fixture(scope="module")
def damped_oscillator_with_c_positive():
    """The oscillator with friction c verified under assumptions=[c > 0], once for the two
    tests that read the result."""
    sys_, V = _damped_oscillator_real_c()
    return verify_lyapunov(sys_, V, assumptions=[sys_["c"] > 0])


def test_damping_parameter_real_versus_relation(damped_oscillator_with_c_positive):
    # Khalil, Sec. 1.2.3 (mass-spring, unit mass and spring) with friction coefficient c:
    # undeclared sign -> refuted with c < 0; assumptions=[c > 0] -> stable.
    sys_, V = _damped_oscillator_real_c()
    free = verify_lyapunov(sys_, V)
    _, point = assert_vdot_counterexample(free, -c * v**2)
    assert point["c"] < 0
    rel = damped_oscillator_with_c_positive
    assert same(rel.vdot, -c * v**2)
    assert rel.proven and rel.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    kind = verify_lyapunov(sys_, V, assumptions={"c": "positive"})
    assert kind.proven and kind.asymptotically_stable is True


def test_damping_parameter_relation_gives_asymptotic_stability(
        damped_oscillator_with_c_positive):
    assert damped_oscillator_with_c_positive.asymptotically_stable is True


def _lorenz():
    # Strogatz, Sec. 9.2 ("global stability of the origin" for r < 1): V = x^2/sigma + y^2 +
    # z^2 gives V-dot = -2 x^2 + 2 (1 + r) x y - 2 y^2 - 2 b z^2 (the cubic terms cancel).
    f = (sigma * (y - x), r * x - y - x * z, x * y - b * z)
    V = x**2 / sigma + y**2 + z**2
    vdot = -2 * x**2 + 2 * (1 + r) * x * y - 2 * y**2 - 2 * b * z**2
    assert sp.simplify(lie(V, f, (x, y, z)) - vdot) == 0
    # the (x, y) block [[-2, 1 + r], [1 + r, -2]] is negative definite iff (1 + r)^2 < 4
    Q = sp.Matrix([[-2, 1 + r], [1 + r, -2]])
    assert sp.factor(Q.det()) == sp.factor(4 - (1 + r) ** 2)
    sys_ = system("lorenz", (x, y, z), f, parameters=(sigma, r, b), positive=(sigma, r, b))
    return sys_, V, vdot


def test_lorenz_origin_parametric_r():
    sys_, V, vdot = _lorenz()
    half = verify_lyapunov(sys_, V, assumptions=[sys_["r"] <= sp.Rational(1, 2)])
    assert same(half.vdot, vdot)
    assert half.proven and half.verdict is Verdict.NEGATIVE_DEFINITE
    assert half.asymptotically_stable is True
    free = verify_lyapunov(sys_, V)
    _, point = assert_vdot_counterexample(free, vdot)
    assert point["r"] > 1                               # V-dot <= 0 for every r <= 1


def test_lorenz_origin_asymptotically_stable_for_r_below_one():
    sys_, V, _ = _lorenz()
    res = verify_lyapunov(sys_, V, assumptions=[sys_["r"] < 1])
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


# ============================================================== wrong candidates
def _spiral():
    # Khalil, Sec. 4.3 (linear systems, Theorem 4.6): x' = -x + y, y' = -x - y, eigenvalues
    # -1 +- i; a Lyapunov function must satisfy Theorem 4.1 (V(0) = 0, V > 0 elsewhere).
    f = (-x + y, -x - y)
    assert set(eigenvalues(f, (x, y))) == {-1 + sp.I, -1 - sp.I}
    return system("spiral", (x, y), f), f


def test_V_depending_on_one_of_two_states_is_refuted():
    sys_, _ = _spiral()
    V = x**2                                     # zero on the whole line x = 0
    res = verify_lyapunov(sys_, V)
    assert not res.proven
    _, point = assert_V_zero_counterexample(res, V)
    assert point["x"] == 0 and point["y"] != 0


def test_constant_V_is_refuted_at_the_equilibrium():
    sys_, _ = _spiral()
    res = verify_lyapunov(sys_, sp.Integer(7))          # V(0) = 7 != 0
    assert res.status == "refuted" and not res.proven
    claim = res.claim("V(eq) = 0")
    assert claim.established is False and claim.accepted
    assert res.asymptotically_stable is None


def test_zero_V_is_refuted_not_positive_definite():
    sys_, _ = _spiral()
    res = verify_lyapunov(sys_, sp.Integer(0))          # V-dot = 0 too, but V is not > 0
    assert res.status == "refuted" and not res.proven
    assert res.V_positive_definite is False
    assert res.asymptotically_stable is None


def test_candidate_that_never_vanishes_is_refuted():
    # Khalil, Theorem 4.1 (V(0) = 0 is required) on the project's polar unicycle.
    polar = fc.pose_system()
    rho, alpha, delta = polar["rho"], polar["alpha"], polar["delta"]
    V = rho**2 + alpha**2 + delta**2 + 1
    assert V.subs({rho: 0, alpha: 0, delta: 0}) == 1
    res = verify_lyapunov(polar, V, fc.pose_law(polar))
    assert res.status == "refuted" and not res.proven
    assert res.claim("V(eq) = 0").established is False


def test_negative_damping_law_refuted_arbitrarily_close_to_the_equilibrium():
    # Khalil, Sec. 1.2.3 and Theorem 4.7 (instability by linearization): u = +c v pumps energy
    # in; V = k x^2/2 + v^2/2 has V-dot = c v^2 > 0 at points arbitrarily close to 0.
    f = (v, -k * x + u)
    closed = [fi.subs(u, c * v) for fi in f]
    V = k * x**2 / 2 + v**2 / 2
    assert sp.expand(lie(V, closed, (x, v)) - c * v**2) == 0
    lam = eigenvalues(closed, (x, v))
    assert sp.simplify(sum(lam) - c) == 0          # trace c > 0: an eigenvalue with Re > 0
    sys_ = system("msd-u", (x, v), f, inputs=(u,), parameters=(k, c), positive=(k, c))
    res = verify_lyapunov(sys_, V, {"u": c * v})
    cex, _ = assert_vdot_counterexample(res, c * v**2)
    assert cex.radius < 0.1


# ============================================================== the same problem two ways
@pytest.mark.parametrize("form", ["1 - cos", "2 sin^2"])
def test_pendulum_energy_written_two_ways(form):
    # Khalil, Example 4.3 (a = b = 1); 1 - cos x1 == 2 sin(x1/2)^2.
    f = (x2, -sp.sin(x1) - x2)
    pot = 1 - sp.cos(x1) if form == "1 - cos" else 2 * sp.sin(x1 / 2) ** 2
    assert sp.simplify(pot - (1 - sp.cos(x1))) == 0
    V = pot + x2**2 / 2
    assert sp.simplify(lie(V, f, (x1, x2)) + x2**2) == 0
    sys_ = system("damped-pendulum", (x1, x2), f)
    loc = verify_lyapunov(sys_, V, region=Region.ball(1))
    assert loc.proven and loc.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert loc.asymptotically_stable is True
    glob = verify_lyapunov(sys_, V)
    assert not glob.proven and glob.status == "refuted"
    assert_V_zero_counterexample(glob, V)


def test_damper_inline_versus_damper_as_a_law():
    # Khalil, Sec. 1.2.3: x'' = -k x - c x' written with the friction in the dynamics, and as
    # the input u = -c x' of x'' = -k x + u. Same closed loop, same answer.
    V = k * x**2 / 2 + v**2 / 2
    inline = verify_lyapunov(system("inline", (x, v), (v, -k * x - c * v), parameters=(k, c),
                                    positive=(k, c)), V)
    law = verify_lyapunov(system("law", (x, v), (v, -k * x + u), inputs=(u,),
                                 parameters=(k, c), positive=(k, c)), V, {"u": -c * v})
    for res in (inline, law):
        assert same(res.vdot, -c * v**2)
        assert res.proven and res.asymptotically_stable is True
    assert inline.verdict is law.verdict is Verdict.NEGATIVE_SEMIDEFINITE


# ============================================================== polynomial / sums of squares
def test_strogatz_liapunov_function_example():
    # Strogatz, Example 7.2.3: x' = -x + 4y, y' = -x - y^3 with V = x^2 + a y^2; a = 4 removes
    # the cross terms: V-dot = -2 x^2 - 8 y^4 (so no closed orbits).
    f = (-x + 4 * y, -x - y**3)
    aa = sp.Symbol("aa")
    general = lie(x**2 + aa * y**2, f, (x, y))
    assert sp.expand(general - (-2 * x**2 + (8 - 2 * aa) * x * y - 2 * aa * y**4)) == 0
    V = x**2 + 4 * y**2
    res = verify_lyapunov(system("strogatz-7.2.3", (x, y), f), V)
    assert same(res.vdot, -2 * x**2 - 8 * y**4)
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


def test_sum_of_squares_example_not_term_by_term():
    # Parrilo, Ch. 7 (Lyapunov functions by sums of squares; example number not confirmed):
    # x1' = -x1 - 2 x2^2, x2' = -x2 - x1 x2 - 2 x2^3 with V = x1^2 + 2 x2^2:
    # V-dot = -2 x1^2 - 8 x1 x2^2 - 4 x2^2 - 8 x2^4 = -2 (x1 + 2 x2^2)^2 - 4 x2^2.
    f = (-x1 - 2 * x2**2, -x2 - x1 * x2 - 2 * x2**3)
    V = x1**2 + 2 * x2**2
    vdot = -2 * (x1 + 2 * x2**2) ** 2 - 4 * x2**2
    assert sp.expand(lie(V, f, (x1, x2)) - vdot) == 0
    assert sp.expand(vdot).coeff(x1 * x2**2) == -8          # a mixed-sign term: not termwise
    res = verify_lyapunov(system("sos", (x1, x2), f), V)
    assert same(res.vdot, vdot)
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


def test_lorenz_three_state_numeric():
    # Strogatz, Sec. 9.2 with sigma = 10, b = 8/3, r = 1/2: the quadratic form
    # -2 x^2 + 3 x y - 2 y^2 - 16 z^2/3 (cubic terms cancel) is negative definite.
    f = (10 * (y - x), x / 2 - y - x * z, x * y - sp.Rational(8, 3) * z)
    V = x**2 / 10 + y**2 + z**2
    vdot = -2 * x**2 + 3 * x * y - 2 * y**2 - sp.Rational(16, 3) * z**2
    assert sp.expand(lie(V, f, (x, y, z)) - vdot) == 0
    Q = sp.hessian(vdot, (x, y, z)) / 2
    assert all(ev < 0 for ev in Q.eigenvals())
    res = verify_lyapunov(system("lorenz-numeric", (x, y, z), f), V)
    assert same(res.vdot, vdot)
    assert res.proven and res.verdict is Verdict.NEGATIVE_DEFINITE
    assert res.asymptotically_stable is True


# ============================================================== time budget
@pytest.mark.slow
def test_degree_sixteen_candidate_within_the_time_budget():
    # The unicycle above with V = (x^2 + y^2 + th^2 + x y + k1 th)^8: V vanishes at
    # (0, 0, -k1) (th^2 + k1 th = 0), so it is not positive definite: the right answers are
    # "refuted" or an honest "unknown" naming the steps that ran out; never "proven".
    base = x**2 + y**2 + th**2 + x * y + k1 * th
    assert base.subs({x: 0, y: 0, th: -k1}) == 0
    f = (v * sp.cos(th), v * sp.sin(th), om)
    sys_ = system("unicycle", (x, y, th), f, inputs=(v, om), parameters=(k1, k2),
                  positive=(k1, k2))
    law = {"v": -k1 * (x * sp.cos(th) + y * sp.sin(th)), "omega": -k2 * th}
    start = time.monotonic()
    res = verify_lyapunov(sys_, base**8, law, timeout=5)
    elapsed = time.monotonic() - start
    assert elapsed < HANG_GUARD_S                          # a hang guard only
    assert not res.proven and res.status in ("unknown", "refuted")
    if res.status == "unknown":
        assert res.unknown_steps
    else:
        assert_V_zero_counterexample(res, base**8)


# ============================================================== regions: membership probes
def test_consensus_with_a_zero_of_V_outside_the_ball():
    # A constructed probe (not a textbook example) on the two-agent consensus protocol
    # x' = y - x, y' = x - y, for which x + y is conserved. V = (x^2 + y^2)(x + y - 3/2)^2
    # vanishes off 0 only on the line x + y = 3/2, at distance 3/(2 sqrt 2) > 1 from 0.
    f = (y - x, x - y)
    V = (x**2 + y**2) * (x + y - sp.Rational(3, 2)) ** 2
    vdot = -2 * (x - y) ** 2 * (x + y - sp.Rational(3, 2)) ** 2
    assert sp.expand(lie(V, f, (x, y)) - vdot) == 0
    assert sp.Rational(3, 2) / sp.sqrt(2) > 1
    # x = y = s are equilibria through 0: stable, not asymptotically stable.
    assert all(fi.subs({x: sp.Rational(1, 10), y: sp.Rational(1, 10)}) == 0 for fi in f)
    res = verify_lyapunov(system("consensus", (x, y), f), V, region=Region.ball(1))
    assert res.status != "refuted"
    assert res.proven and res.asymptotically_stable is not True
