"""A second textbook suite for :func:`flatctl.verify.verify_lyapunov`: fresh problems, each
answer derived here (sympy, numpy) before the verifier is asked.

None of these problems is in ``tests/verify/test_textbook.py``. Every test names its source;
"number not confirmed" means the example or exercise number was not checked against the
book, and "constructed" means the instance was built for this suite (the theorem it
illustrates is named). The derivations use only sympy and numpy: V-dot by ``sympy.diff``,
Jacobian eigenvalues, explicit solutions, exact identities (sums of squares written out),
sign arguments on each piece of a piecewise function, and the exact value of V or V-dot at
a reported counterexample (50 digits). They go through :func:`derived`, which raises
:class:`DerivationError`, so that a wrong derivation is never mistaken for an expected
failure of the verifier.

How the answers are judged:

- a false proof (``proven`` or ``asymptotically_stable`` where the truth is otherwise), a
  wrong refutation, or a crash is a failure; :func:`expect` raises :class:`WrongAnswer`
  for the first two, which no ``xfail`` here accepts (``raises=AssertionError``);
- where the verifier answers "unknown" today but the truth is known, the test asserts the
  truth under ``xfail(strict=True, reason="unknown today: ...")``; where it gives a false
  answer today, likewise with ``reason="FALSE PROOF today: ..."`` (or ``"CRASH today:
  ..."``). Strict: when the verifier is fixed the test passes, pytest reports XPASS as a
  failure, and the marker and the ``today`` column of :data:`CASES` are updated together
  (:func:`test_score_table_matches_the_markers` checks that they agree and prints the
  score; ``python tests/verify/test_textbook_fresh.py`` prints it too).

Sources, by short name:

- Khalil: H. K. Khalil, *Nonlinear Systems*, 3rd ed., Prentice Hall, 2002.
- Slotine & Li: J.-J. E. Slotine and W. Li, *Applied Nonlinear Control*, Prentice Hall, 1991.
- HSD: M. W. Hirsch, S. Smale, R. L. Devaney, *Differential Equations, Dynamical Systems,
  and an Introduction to Chaos*, 2nd ed., Academic Press, 2004.
- Sontag: E. D. Sontag, "A 'universal' construction of Artstein's theorem on nonlinear
  stabilization", Systems & Control Letters 13 (1989); also *Mathematical Control Theory*,
  2nd ed., Springer, 1998 (section number not confirmed).
- AKP: A. A. Ahmadi, M. Krstic, P. A. Parrilo, "A globally asymptotically stable polynomial
  vector field with no polynomial Lyapunov function", IEEE CDC 2011 (the Lyapunov function
  ln(1 + x^2) + y^2 as recalled; re-derived here, not re-read).
- AP: A. A. Ahmadi, P. A. Parrilo, "Converse results on existence of sum of squares
  Lyapunov functions", IEEE CDC 2011 (a counterexample built on the Motzkin polynomial;
  the vector fields below are constructed in that spirit, not copied).
- Motzkin: T. S. Motzkin, "The arithmetic-geometric inequality", 1967 (the polynomial);
  not a sum of squares (Choi, Lam & Reznick) -- cited, not re-derived here.
- SOSTOOLS: S. Prajna, A. Papachristodoulou, P. Seiler, P. A. Parrilo, *SOSTOOLS User's
  Guide*, demo SOSDEMO2 "Lyapunov function search" (Sec. 4.2 of the v3/v4 manual).
- HCH: W. M. Haddad, V. Chellaboina, Q. Hui, *Nonnegative and Compartmental Dynamical
  Systems*, Princeton, 2010 (linear Lyapunov functions 1^T x of compartmental systems).
- SHV: M. W. Spong, S. Hutchinson, M. Vidyasagar, *Robot Modeling and Control*, Wiley, 2006
  (PD control with gravity compensation; section number not confirmed).
- Strogatz: S. H. Strogatz, *Nonlinear Dynamics and Chaos*, 2nd ed., Westview, 2015.
- Johansson & Rantzer: M. Johansson, A. Rantzer, "Computation of piecewise quadratic
  Lyapunov functions for hybrid systems", IEEE TAC 43 (1998) -- cited for the setting only.
- Ortega et al.: R. Ortega, A. van der Schaft, I. Mareels, B. Maschke, "Putting energy back
  in control", IEEE Control Systems Magazine 21 (2001) -- cited for the setting only.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from flatctl.symbolic import System, saturate
from flatctl.verify import Region, Verdict, verify_lyapunov

# ================================================================ the table of cases
#: test name -> (source, the published / derived answer, today's verifier answer). The
#: ``today`` text starts with its category: "correct", "unknown", "FALSE PROOF", "CRASH".
CASES: dict[str, tuple[str, str, str]] = {
    # -- (a, b) declared domains and equilibria on their boundary
    "test_domain_trap_y_nonnegative_is_not_invariant[domain]": (
        "constructed (domain trap; cf. Khalil Sec. 4.1 -- Lyapunov's theorem needs a "
        "neighbourhood of the equilibrium)",
        "NOT stable: y >= 0 is not forward invariant, solutions from (eps, 0) reach y = -oo "
        "in finite time", "correct: unknown, the flow leaves the declared set (a checked point)"),
    "test_domain_trap_y_nonnegative_is_not_invariant[nonnegative-state]": (
        "same, y declared a nonnegative state of the System", "NOT stable",
        "correct: unknown, the flow leaves the declared set (a checked point)"),
    "test_domain_trap_y_nonnegative_is_not_invariant[nonnegative-assumption]": (
        "same, assumptions={'y': 'nonnegative'}", "NOT stable",
        "correct: unknown, the flow leaves the declared set (a checked point)"),
    "test_domain_trap_y_nonnegative_is_not_invariant[box-region]": (
        "same, Region.box with 0 <= y <= 1", "NOT stable",
        "correct: unknown, the flow leaves the declared set (a checked point)"),
    "test_saddle_with_a_quadrant_domain_is_not_stable": (
        "constructed (linear saddle; Khalil Theorem 4.7, instability by linearization)",
        "NOT stable: eigenvalue +1, (0, -eps) leaves the quadrant",
        "correct: unknown, the flow leaves the declared set (a checked point)"),
    "test_compartmental_orthant_linear_V": (
        "constructed mass-action instance of HCH (V = 1^T x on the orthant)",
        "asymptotically stable on the invariant orthant; V = x + y globally refuted",
        "correct"),
    "test_compartmental_invariant_box_region": (
        "same system, box [0, 1]^2 (forward invariant)", "asymptotically stable on the box",
        "correct"),
    "test_semistable_quadratic_on_the_half_line": (
        "constructed (semistable x' = -x^2; cf. Strogatz Sec. 2.4 half-stable points)",
        "asymptotically stable on the invariant half-line x >= 0; V = x^2 globally refuted",
        "correct"),
    "test_log_decay_on_its_natural_domain": (
        "constructed (Khalil Example 4.1 sector form x' = -g(x), g = ln(1 + x) on x > -1)",
        "asymptotically stable",
        "correct (was unknown: the sign of ln(1 + x)); now x ln(1 + x) >= 0 by the sector rule "
        "(ln(1 + x) has the sign of x on x > -1), zero set by monotone-zero"),
    "test_softening_spring_with_damping_interior_equilibrium": (
        "constructed (softening Duffing spring x'' + x' + x - x^3/3 = 0; Khalil Sec. 8.2 "
        "setting)", "asymptotically stable (local; the equilibrium is interior to |x1| < 1)",
        "correct"),
    # -- (c) piecewise V-dot
    "test_slotine_li_nonlinear_mass_damper_spring": (
        "Slotine & Li Sec. 3.4 (m x'' + b x'|x'| + k0 x + k1 x^3 = 0), example number not "
        "confirmed", "asymptotically stable (LaSalle: v = 0 forces x = 0)",
        "correct (was unknown: LaSalle on v^2 |v| = 0); now the abs-zero step |v| = 0 iff v = 0"),
    "test_saturated_damping_lasalle": (
        "constructed (Khalil Sec. 4.2 LaSalle with a saturated damper)",
        "asymptotically stable", "correct"),
    "test_leaky_relu_decay": (
        "constructed (piecewise-linear system, cf. Johansson & Rantzer 1998)",
        "asymptotically stable",
        "correct (was unknown: no case split on Max); now a case split on the sign of x, each "
        "piece signed and its zero set solved"),
    "test_relu_amplifier_is_refuted": (
        "constructed (piecewise-linear, x' = x for x > 0)",
        "refuted: V-dot = 2 x^2 > 0 for x > 0", "correct"),
    "test_square_root_spring_with_damping": (
        "constructed (x'' + x' + sign(x) sqrt|x| = 0; Khalil Sec. 4.2 with "
        "V = integral of the restoring force)", "asymptotically stable",
        "correct (was unknown: |x1|^(3/2) = 0); now the power step for rational exponents and abs-"
        "zero, LaSalle through sign and sqrt|x1|"),
    # -- (d) log / sqrt / exp
    "test_lotka_volterra_limited_growth_on_the_quadrant": (
        "HSD Ch. 11 (predator-prey with limited growth), instance x' = x(2 - x - y), "
        "y' = y(x - 1); number not confirmed",
        "asymptotically stable at (1, 1) (V = x - 1 - ln x + y - 1 - ln y, LaSalle)",
        "correct (was unknown: s - 1 - ln s >= 0); now the log-convex rule on the convex groups at"
        " their minimum, convex-zero for LaSalle"),
    "test_lotka_volterra_limited_growth_on_a_box": (
        "same, on the box [1/2, 2]^2", "asymptotically stable", "correct"),
    "test_saturating_sqrt_spring_globally": (
        "constructed (restoring force x/sqrt(1 + x^2); Khalil Sec. 4.2 energy function)",
        "globally asymptotically stable",
        "correct (was unknown: sqrt(1 + x1^2) - 1 > 0); now the monotone rule (sign of x1^2) and "
        "monotone-zero"),
    "test_saturating_sqrt_spring_on_a_ball": (
        "same, on the unit ball", "asymptotically stable", "correct"),
    "test_exponential_spring_globally": (
        "constructed (restoring force e^x - 1, Toda-type potential)",
        "globally asymptotically stable",
        "correct (was unknown: e^x1 - 1 - x1 > 0, e^x1 = 1); now the exp-convex rule and monotone-"
        "zero for LaSalle"),
    "test_exponential_spring_on_a_ball": (
        "same, on the unit ball", "asymptotically stable",
        "correct (was unknown: LaSalle on e^x1 - 1 = 0); now monotone-zero"),
    "test_sontag_universal_formula_cubic_drift": (
        "Sontag 1989 (universal formula) on x' = x^3 + u with V = x^2/2",
        "globally asymptotically stable", "correct"),
    "test_ahmadi_krstic_parrilo_log_lyapunov_function": (
        "AKP (x' = -x + x y, y' = -y)", "globally asymptotically stable",
        "correct (was unknown: ln(1 + x^2) > 0 off 0); now the monotone rule and monotone-zero"),
    "test_khalil_exercise_quadratic_V_on_the_unit_ball": (
        "Khalil Ch. 4 exercises (quadratic V for x1' = -x1 + x1 x2, x2' = -x2); "
        "attribution from memory, number not confirmed", "asymptotically stable on |x| <= 1",
        "correct (was unknown: strict V-dot < 0 on the ball); now the zero set splits the signed "
        "sum into its terms"),
    "test_khalil_exercise_quadratic_V_globally_refuted": (
        "same, globally", "refuted: V-dot > 0 for x2 > 1", "correct"),
    "test_log_potential_conservative_globally": (
        "constructed (x'' = -x/(1 + x^2), potential ln(1 + x^2)/2; Strogatz Sec. 6.5)",
        "stable, not asymptotically stable",
        "correct (was unknown: ln(1 + x^2) > 0 off 0); now the monotone rule and monotone-zero"),
    "test_log_potential_conservative_on_a_ball": (
        "same, on the unit ball", "stable, not asymptotically stable", "correct"),
    # -- (e) Motzkin
    "test_motzkin_form_vdot_homogeneous": (
        "Motzkin form as -V-dot (constructed, in the spirit of AP)",
        "stable, not asymptotically stable (a line of equilibria (0, s, 0))",
        "correct (was unknown: not a sum of squares); now (x^2 + y^2 + z^2)(-V-dot) is one, and "
        "the invariant line (0, s, 0)"),
    "test_motzkin_shifted_plane_globally": (
        "-V-dot = M(1 + x, 1 + y) (constructed, in the spirit of AP)",
        "stable and (locally) asymptotically stable; other equilibria at distance >= 2",
        "correct (was unknown: not a sum of squares); now (1 + |x|^2)^2 (-V-dot) is one (facial "
        "reduction by its zeros), LaSalle on its zero generators"),
    "test_motzkin_shifted_plane_on_the_unit_ball": (
        "same, on the unit ball", "asymptotically stable", "correct"),
    # -- (f) pendulum
    "test_pendulum_pd_with_gravity_compensation": (
        "SHV (PD + gravity compensation); Slotine & Li Sec. 3.5 robot position control, "
        "number not confirmed", "globally asymptotically stable", "correct"),
    "test_inverted_pendulum_potential_energy_shaping": (
        "constructed (energy shaping, cf. Ortega et al., IEEE CSM 2001)",
        "asymptotically stable on a ball; V refuted globally (V(2 pi, 0) = 0)", "correct"),
    # -- (g) linear systems, P from the Lyapunov equation
    "test_linear_lyapunov_equation_second_order": (
        "Khalil Sec. 4.3, Theorem 4.6 (A^T P + P A = -I), A = [[0, 1], [-2, -3]]",
        "asymptotically stable", "correct"),
    "test_linear_lyapunov_equation_third_order_companion": (
        "Khalil Sec. 4.3, Theorem 4.6; companion matrix of (s + 1)(s + 2)(s + 3)",
        "asymptotically stable", "correct"),
    "test_linear_saddle_lyapunov_equation_gives_an_indefinite_P": (
        "Khalil Sec. 4.3 (the Lyapunov equation for an unstable A)",
        "refuted: P indefinite, V < 0 near the x1 axis", "correct"),
    "test_nonnormal_matrix_identity_candidate_fails_P_succeeds": (
        "constructed (Khalil Sec. 4.3; a non-normal Hurwitz A)",
        "V = |x|^2 refuted, V = x^T P x proven", "correct"),
    # -- (h) wrong candidates
    "test_indefinite_quadratic_candidate_is_refuted": (
        "constructed (Khalil Theorem 4.1 needs V > 0)", "refuted: V < 0 at a point",
        "correct"),
    "test_negative_cubic_damping_energy_is_refuted": (
        "constructed (x'' - x'^3 + x = 0; linearization a center)",
        "refuted: V-dot = x2^4 > 0; the origin is unstable", "correct"),
    "test_wrong_equilibrium_is_refuted_right_one_proven": (
        "constructed (x' = 1 - x)", "refuted at 0 (not an equilibrium); proven at 1",
        "correct"),
    "test_center_made_asymptotically_stable_by_cubic_terms": (
        "constructed (Khalil Sec. 4.3: linearization inconclusive on the imaginary axis)",
        "globally asymptotically stable", "correct"),
    "test_center_made_unstable_by_cubic_terms": (
        "same with the cubic terms reversed", "refuted: V-dot = 2 r^4 > 0, unstable",
        "correct"),
    # -- (i) conservative
    "test_pure_cubic_oscillator": (
        "constructed (x'' + x^3 = 0; linearization eigenvalues 0, 0)",
        "stable, not asymptotically stable", "correct"),
    "test_cubic_potential_well_locally_and_globally": (
        "constructed (x'' = -x + x^2; Strogatz Sec. 6.5 conservative systems)",
        "stable, not AS on a ball; V refuted globally", "correct"),
    "test_harmonic_oscillator_lyapunov_equation_with_zero_Q": (
        "Khalil Sec. 4.3 (A^T P + P A = 0 for a center)",
        "stable, not asymptotically stable", "correct"),
    # -- (j) LaSalle
    "test_lasalle_cubic_spring_linear_damper": (
        "Khalil Sec. 4.2, the LaSalle example x1' = x2, x2' = -h1(x1) - h2(x2), "
        "number not confirmed; h1 = x1^3, h2 = x2", "asymptotically stable", "correct"),
    "test_variable_gradient_strict_V_for_the_cubic_spring": (
        "Khalil Sec. 4.1 variable-gradient example for x1' = x2, x2' = -h(x1) - a x2, "
        "number not confirmed; h = x1^3, a = 1, k = 1/2",
        "asymptotically stable (V-dot negative definite)", "correct"),
    "test_lasalle_three_state_chain": (
        "constructed (LaSalle with three rounds of invariance)", "asymptotically stable",
        "correct"),
    "test_two_axes_of_equilibria": (
        "constructed (x' = -x y^2, y' = -x^2 y)", "stable, not asymptotically stable",
        "correct"),
    # -- region-of-attraction and polynomial cases
    "test_slotine_li_variable_gradient_example": (
        "Slotine & Li Sec. 3.5 variable gradient (x1' = -2 x1, x2' = -2 x2 + 2 x1 x2^2), "
        "Example 3.20 -- number not confirmed",
        "asymptotically stable on the unit ball; V-dot > 0 for x1 x2 > 1", "correct"),
    "test_invariant_hyperbola_on_the_unit_ball": (
        "region-of-attraction example x1' = -x1 + x1^2 x2, x2' = -x2 (Khalil Ch. 8 "
        "setting; attribution not confirmed)", "asymptotically stable on |x| <= 1",
        "correct (was unknown: strict V-dot < 0 on the ball); now the zero set splits the signed "
        "sum into its terms"),
    "test_invariant_hyperbola_globally_refuted": (
        "same, globally", "refuted: V-dot > 0 near x1 x2 = 2", "correct"),
    "test_khalil_exercise_lines_of_equilibria": (
        "Khalil Ch. 4 exercises (x1' = x2(1 - x1^2), x2' = -(x1 + x2)(1 - x1^2)); "
        "attribution from memory, number not confirmed",
        "asymptotically stable on a ball; V refuted globally", "correct"),
    "test_khalil_exercise_cubic_damping_quadratic_V": (
        "Khalil Ch. 4 exercises (x1' = -x1 - x2, x2' = 2 x1 - x2^3); attribution from "
        "memory, number not confirmed",
        "globally asymptotically stable", "correct"),
    "test_sostools_sosdemo2_rational_field": (
        "SOSTOOLS SOSDEMO2", "globally asymptotically stable (V = 3x1^2 + 3x2^2 + x3^2)",
        "correct"),
    "test_cascade_with_a_quartic_V": (
        "constructed cascade x1' = -x1 + x2^2, x2' = -x2 (not a numbered example)",
        "globally asymptotically stable", "correct"),
}

# Plain symbols: flatctl matches expressions to its own (real) symbols by name.
x, y, z, v = sp.symbols("x y z v")
x1, x2, x3 = sp.symbols("x1 x2 x3")
th, om, u = sp.symbols("theta omega u")
a, d, kp, kd = sp.symbols("a d kp kd")
t = sp.Symbol("t", real=True)

#: Seconds per verification (a budget, not a performance assertion).
TIMEOUT = 20
#: Digits of the independent evaluation at a reported counterexample.
DIGITS = 50


# ================================================================ helpers
class DerivationError(Exception):
    """A fact derived here without flatctl did not hold: the test itself is wrong."""


class WrongAnswer(Exception):
    """The verifier claimed something false (a false proof or a wrong refutation). Not an
    AssertionError, so that no ``xfail(raises=AssertionError)`` accepts it."""


def derived(fact, what: str = "") -> None:
    """Check a fact derived here (a bool, numpy bool or a decided sympy relation)."""
    try:
        ok = bool(fact)
    except TypeError:          # an undecided sympy relation
        ok = False
    if not ok:
        raise DerivationError(what or "a derivation failed")


def lie(V, f, states) -> sp.Expr:
    """V-dot = grad V . f, computed here with sympy.diff (not by flatctl)."""
    return sp.expand(sum((sp.diff(V, s) * fi for s, fi in zip(states, f)), sp.Integer(0)))


def plain(e) -> sp.Basic:
    """``e`` with every symbol renamed to a plain Symbol of the same name."""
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


def system(name, states, f, inputs=(), parameters=(), positive=(), nonnegative=()) -> System:
    return System.create(name, [s.name for s in states], [i.name for i in inputs],
                         {s.name: fi for s, fi in zip(states, f)},
                         [p.name for p in parameters], positive=[p.name for p in positive],
                         nonnegative=[p.name for p in nonnegative])


def lyapunov_P(A: sp.Matrix, Q: sp.Matrix) -> sp.Matrix:
    """The symmetric solution of A^T P + P A + Q = 0, by sympy (unique when it is)."""
    n = A.shape[0]
    syms = sp.symbols(f"p0:{n * (n + 1) // 2}")
    P = sp.zeros(n, n)
    k = 0
    for i in range(n):
        for j in range(i, n):
            P[i, j] = P[j, i] = syms[k]
            k += 1
    sol = sp.solve(list(A.T * P + P * A + Q), syms, dict=True)
    derived(len(sol) == 1 and not set(sol[0]) ^ set(syms), "a unique P")
    return P.subs(sol[0])


def quadratic(P: sp.Matrix, states) -> sp.Expr:
    X = sp.Matrix(states)
    return sp.expand((X.T * P * X)[0, 0])


def verify(*args, **kwargs):
    kwargs.setdefault("timeout", TIMEOUT)
    return verify_lyapunov(*args, **kwargs)


def expect(res, status: str, asymptotic: bool | None = None) -> None:
    """The truth: ``status`` ("proven" or "refuted") and, when not None, asymptotic
    stability. False claims raise WrongAnswer; a missing answer fails an assert."""
    if res.proven and status != "proven":
        raise WrongAnswer(f"false proof: the verifier says proven, the truth is {status}")
    if res.status == "refuted" and status != "refuted":
        raise WrongAnswer("wrong refutation: " + "; ".join(res.certificate))
    if asymptotic is False and res.asymptotically_stable is True:
        raise WrongAnswer("false claim of asymptotic stability")
    if asymptotic is True and res.asymptotically_stable is False:
        raise WrongAnswer("asymptotic stability wrongly denied")
    assert res.status == status, res.certificate
    if asymptotic is not None:
        assert res.asymptotically_stable is asymptotic, res.certificate


def expect_conservative(res) -> None:
    """V-dot == 0 and V positive definite: stable, not asymptotically stable."""
    expect(res, "proven", asymptotic=False)
    assert res.verdict is Verdict.IDENTICALLY_ZERO and res.vdot_identically_zero
    assert res.claim("not asymptotically stable").accepted


def expect_vdot_counterexample(res, vdot_expected):
    """A refutation of V-dot <= 0 whose point really has V-dot > 0 (recomputed here)."""
    expect(res, "refuted")
    assert res.verdict is Verdict.INDEFINITE
    cex = res.counterexample
    assert cex is not None and cex.quantity == "vdot"
    point = exact_point(cex)
    value = at(vdot_expected, point)
    assert value.is_number and value > 0
    assert cex.vdot == pytest.approx(float(value), rel=1e-9)
    return cex, point


def expect_V_counterexample(res, V):
    """A refutation of V > 0: an exact point off the equilibrium with V <= 0 (checked)."""
    expect(res, "refuted")
    assert res.V_positive_definite is False
    cex = res.counterexample
    assert cex is not None and cex.quantity == "V"
    point = exact_point(cex)
    value = sp.simplify(plain(V).xreplace({sp.Symbol(n): val for n, val in point.items()}))
    assert value == 0 or at(value, {}) < 0
    assert cex.radius > 0
    return cex, point


def unknown_today(why: str):
    return pytest.mark.xfail(strict=True, raises=AssertionError,
                             reason=f"unknown today: {why}")


def false_proof_today(why: str):
    return pytest.mark.xfail(strict=True, raises=AssertionError,
                             reason=f"FALSE PROOF today: {why}")


def rk4(f, state, dt, steps, stop):
    """Classical Runge-Kutta on a numpy field; returns (t, state) when stop(state)."""
    s = np.array(state, dtype=float)
    for i in range(steps):
        k1 = f(s)
        k2 = f(s + dt / 2 * k1)
        k3 = f(s + dt / 2 * k2)
        k4 = f(s + dt * k3)
        s = s + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if stop(s):
            return (i + 1) * dt, s
    return None, s


# ================================================================ (a, b) domain traps
def _trap():
    # x' = -x, y' = -x^2 - y^2 with V = x^2 + y: on y >= 0, V >= 0 with V = 0 only at 0, and
    # V-dot = -3 x^2 - y^2 < 0 off 0 -- every hypothesis "on the domain" holds.
    f = (-x, -x**2 - y**2)
    V = x**2 + y
    derived(lie(V, f, (x, y)) == -3 * x**2 - y**2)
    # The set is not forward invariant: on its boundary y = 0, y' = -x^2 < 0 for x != 0.
    derived(f[1].subs(y, 0) == -x**2)
    # From (eps, 0), any eps != 0: x = eps e^-t; y' <= -x^2 gives y(t) <= Y(t) with
    # Y = -eps^2 (1 - e^-2t)/2, so y(1) < 0; from then on y' <= -y^2, and z' = -z^2,
    # z(1) = y1 < 0 has z = y1/(1 + y1 (t - 1)) -> -oo at t = 1 - 1/y1: y blows down first.
    eps, y1 = sp.symbols("eps y1", real=True)
    Y = -eps**2 * (1 - sp.exp(-2 * t)) / 2
    derived(sp.simplify(sp.diff(Y, t) + (eps * sp.exp(-t)) ** 2) == 0 and Y.subs(t, 0) == 0)
    derived(sp.simplify(Y.subs(t, 1) + eps**2 * (1 - sp.exp(-2)) / 2) == 0)
    zz = y1 / (1 + y1 * (t - 1))
    derived(sp.simplify(sp.diff(zz, t) + zz**2) == 0 and zz.subs(t, 1) == y1)
    (t_escape,) = sp.solve(sp.Eq(1 + y1 * (t - 1), 0), t)
    derived(sp.simplify(t_escape - (1 - 1 / y1)) == 0)
    # Numerically from (1/2, 0): y < -1000 before t = 12 (RK4, step 1e-3).
    tb, _ = rk4(lambda s: np.array([-s[0], -s[0] ** 2 - s[1] ** 2]), (0.5, 0.0), 1e-3,
                 12_000, lambda s: s[1] < -1e3)
    derived(tb is not None and tb < 12, "finite-time escape from (1/2, 0)")
    return f, V


@pytest.mark.parametrize("how", ["domain", "nonnegative-state", "nonnegative-assumption",
                                 "box-region"])
def test_domain_trap_y_nonnegative_is_not_invariant(how):
    # Constructed trap (Khalil Sec. 4.1: Theorem 4.1 asks for V on a neighbourhood D of the
    # equilibrium; a set with the equilibrium on its boundary is not one).
    f, V = _trap()
    if how == "domain":
        res = verify(system("trap", (x, y), f), V, domain=[y >= 0])
    elif how == "nonnegative-state":
        res = verify(system("trap", (x, y), f, nonnegative=(y,)), V)
    elif how == "nonnegative-assumption":
        res = verify(system("trap", (x, y), f), V, assumptions={"y": "nonnegative"})
    else:
        res = verify(system("trap", (x, y), f), V,
                     region=Region.box({"x": (-1, 1), "y": (0, 1)}))
    assert not res.proven
    assert res.asymptotically_stable is not True
    # V > 0 and V-dot <= 0 do hold on the set: refuting them would be wrong too.
    if res.V_positive_definite is False or res.claim("V-dot <= 0").established is False:
        raise WrongAnswer("refuted a claim that holds on the declared set")
    # the reason is named and checked: a point of the face y = 0 where y' < 0
    assert res.status == "unknown" and res.invariant_set_shown is False
    leaving = res.claim("the declared set is forward invariant").certificate.leaving[1]
    point = {str(s): v for s, v in leaving}
    assert point["y"] == 0 and f[1].xreplace({x: point["x"], y: 0}) < 0


def test_saddle_with_a_quadrant_domain_is_not_stable():
    # Constructed: x' = y, y' = x (a saddle, eigenvalues +-1: unstable by Khalil Thm 4.7),
    # V = x - y on the quadrant x >= 0, y <= 0: V >= 0 (= 0 only at 0), V-dot = y - x <= 0.
    f = (y, x)
    V = x - y
    derived(lie(V, f, (x, y)) == y - x)
    derived(sorted(eigenvalues(f, (x, y))) == [-1, 1])
    # From (0, -eps): x = -eps sinh t < 0 for t > 0 (the quadrant is left), |y| = eps cosh t.
    eps = sp.Symbol("eps", positive=True)
    sol = (-eps * sp.sinh(t), -eps * sp.cosh(t))
    derived(all(sp.simplify(sp.diff(s, t) - fi.subs({x: sol[0], y: sol[1]})) == 0
                for s, fi in zip(sol, f)))
    derived(sp.limit(sol[1], t, sp.oo) == -sp.oo)
    res = verify(system("saddle-quadrant", (x, y), f), V, domain=[x >= 0, y <= 0])
    assert not res.proven
    assert res.asymptotically_stable is not True
    assert res.status == "unknown" and res.invariant_set_shown is False


def _compartmental():
    # x' = -x - x y, y' = x y - y (mass action with outflows): Kolmogorov form x*(...),
    # y*(...), so each coordinate keeps its sign (x(t) = x0 exp(-int(1 + y))): the orthant is
    # forward invariant, its faces x = 0 and y = 0 are themselves invariant (g' = 0 there).
    f = (-x - x * y, x * y - y)
    derived(sp.expand(f[0] - x * (-1 - y)) == 0 and sp.expand(f[1] - y * (x - 1)) == 0)
    V = x + y                                   # HCH: the total mass 1^T x
    derived(lie(V, f, (x, y)) == -x - y)        # < 0 on the orthant off 0
    return f, V


def test_compartmental_orthant_linear_V():
    f, V = _compartmental()
    sys_ = system("compartmental", (x, y), f)
    res = verify(sys_, V, domain=[x >= 0, y >= 0])
    expect(res, "proven", asymptotic=True)
    assert same(res.vdot, -x - y) and res.verdict is Verdict.NEGATIVE_DEFINITE
    glob = verify(sys_, V)                      # x + y < 0 off the orthant
    expect_V_counterexample(glob, V)


def test_compartmental_invariant_box_region():
    f, V = _compartmental()
    # On [0, 1]^2: x' = -x(1 + y) <= 0 and y' = y(x - 1) <= 0, with the signs kept: the
    # box is forward invariant; the equilibrium is its corner.
    derived(all(sp.expand(fi.subs({x: sp.Rational(i, 4), y: sp.Rational(j, 4)})) <= 0
                for fi in f for i in range(5) for j in range(5)))
    res = verify(system("compartmental", (x, y), f), V,
                 region=Region.box({"x": (0, 1), "y": (0, 1)}))
    expect(res, "proven", asymptotic=True)


def test_semistable_quadratic_on_the_half_line():
    # x' = -x^2: x(t) = x0/(1 + x0 t) -> 0 for x0 >= 0, blows up at t = -1/x0 for x0 < 0.
    f = (-x**2,)
    x0 = sp.Symbol("x0")
    sol = x0 / (1 + x0 * t)
    derived(sp.simplify(sp.diff(sol, t) + sol**2) == 0 and sol.subs(t, 0) == x0)
    derived(sp.limit(sol.subs(x0, sp.Rational(1, 3)), t, sp.oo) == 0)
    sys_ = system("semistable", (x,), f)
    res = verify(sys_, x, domain=[x >= 0])      # V = x, V-dot = -x^2
    derived(lie(x, f, (x,)) == -x**2)
    expect(res, "proven", asymptotic=True)
    glob = verify(sys_, x**2)                    # V-dot = -2 x^3 > 0 for x < 0
    _, point = expect_vdot_counterexample(glob, -2 * x**3)
    assert point["x"] < 0


def test_log_decay_on_its_natural_domain():
    # Khalil Example 4.1 form x' = -g(x) with g = ln(1 + x) on x > -1: ln(1 + x) =
    # integral_0^x ds/(1 + s) has the sign of x, so V-dot = -x ln(1 + x) < 0 off 0. The
    # domain is forward invariant (x' -> +oo as x -> -1+) and 0 is interior to it.
    f = (-sp.log(1 + x),)
    s_ = sp.Symbol("s")
    xp = sp.Symbol("xp", positive=True)
    derived(sp.simplify(sp.integrate(1 / (1 + s_), (s_, 0, xp)) - sp.log(1 + xp)) == 0)
    derived(sp.limit(f[0], x, -1, "+") == sp.oo)
    derived(lie(x**2 / 2, f, (x,)) == -x * sp.log(1 + x))
    derived(eigenvalues(f, (x,)) == [-1])
    res = verify(system("log-decay", (x,), f), x**2 / 2, domain=[x > -1])
    expect(res, "proven", asymptotic=True)


def test_softening_spring_with_damping_interior_equilibrium():
    # x'' + x' + x - x^3/3 = 0 (softening spring): saddles at x1 = +-sqrt 3. V = energy,
    # V-dot = -x2^2. V > 0 on 0 < |x1| < sqrt 6. The domain |x1| < 1 is NOT forward invariant
    # (x1' = x2 > 0 on x1 = 1), but it is a neighbourhood of the equilibrium: the local
    # claims stand. LaSalle: x2 = 0 forces x1 - x1^3/3 = 0, i.e. x1 = 0 inside |x1| < 1.
    f = (x2, -x1 + x1**3 / 3 - x2)
    V = x2**2 / 2 + x1**2 / 2 - x1**4 / 12
    derived(lie(V, f, (x1, x2)) == -x2**2)
    derived(sp.factor(x1**2 / 2 - x1**4 / 12) == -x1**2 * (x1**2 - 6) / 12)
    derived(set(sp.solve(-x1 + x1**3 / 3, x1)) == {0, sp.sqrt(3), -sp.sqrt(3)})
    derived(all(sp.re(e) < 0 for e in eigenvalues(f, (x1, x2))))
    res = verify(system("softening", (x1, x2), f), V, domain=[x1 > -1, x1 < 1])
    expect(res, "proven", asymptotic=True)
    assert same(res.vdot, -x2**2)


# ================================================================ (c) piecewise V-dot
def test_slotine_li_nonlinear_mass_damper_spring():
    # Slotine & Li Sec. 3.4 (number not confirmed): m x'' + b x'|x'| + k0 x + k1 x^3 = 0 with
    # m = b = k0 = k1 = 1, V = v^2/2 + x^2/2 + x^4/4, V-dot = -|v|^3; on v = 0, v' = -x - x^3
    # = -x (1 + x^2) = 0 forces x = 0: asymptotically stable (globally).
    f = (v, -v * sp.Abs(v) - x - x**3)
    V = v**2 / 2 + x**2 / 2 + x**4 / 4
    derived(sp.expand(lie(V, f, (x, v)) + v**2 * sp.Abs(v)) == 0)
    vp = sp.Symbol("vp", positive=True)
    derived(sp.expand((v**2 * sp.Abs(v)).subs(v, -vp) - vp**3) == 0)
    derived(sp.solveset(-x - x**3, x, sp.S.Reals) == sp.FiniteSet(0))
    res = verify(system("msd-quadratic-damper", (x, v), f), V)
    assert res.proven                 # stable; asymptotic stability by LaSalle
    expect(res, "proven", asymptotic=True)


def test_saturated_damping_lasalle():
    # x1' = x2, x2' = -x1 - sat(x2) with V = x1^2 + x2^2: V-dot = -2 x2 sat(x2) <= 0 (x2^2 on
    # |x2| <= 1, 2|x2| beyond); on x2 = 0: x2' = -x1 = 0. Asymptotically stable (globally).
    sat = saturate(x2, 1)
    f = (x2, -x1 - sat)
    V = x1**2 + x2**2
    derived(sp.expand(lie(V, f, (x1, x2)) + 2 * x2 * sat) == 0)
    p = sp.Symbol("p", positive=True)
    derived(sat.subs(x2, 1 + p) == 1 and sat.subs(x2, -1 - p) == -1)
    derived(all(sat.subs(x2, sp.Rational(k, 8)) == sp.Rational(k, 8) for k in range(-8, 9)))
    res = verify(system("saturated-damper", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)
    assert plain(res.lasalle.invariant_set) == sp.And(sp.Eq(x1, 0), sp.Eq(x2, 0))


def test_leaky_relu_decay():
    # x' = -x + max(0, x)/2: x' = -x/2 for x > 0, -x for x < 0. V = x^2: V-dot = -x^2 for
    # x > 0, -2 x^2 for x < 0.
    f = (-x + sp.Max(0, x) / 2,)
    vdot = lie(x**2, f, (x,))
    p = sp.Symbol("p", positive=True)
    derived(sp.expand(vdot.subs(x, p) + p**2) == 0 and sp.expand(vdot.subs(x, -p) + 2 * p**2)
            == 0)
    res = verify(system("leaky-relu", (x,), f), x**2)
    expect(res, "proven", asymptotic=True)


def test_relu_amplifier_is_refuted():
    # x' = -x + 2 max(0, x) = x for x > 0: unstable; V = x^2 has V-dot = 2 x^2 there.
    f = (-x + 2 * sp.Max(0, x),)
    vdot = lie(x**2, f, (x,))
    p = sp.Symbol("p", positive=True)
    derived(sp.expand(vdot.subs(x, p) - 2 * p**2) == 0)
    res = verify(system("relu-amplifier", (x,), f), x**2)
    _, point = expect_vdot_counterexample(res, vdot)
    assert point["x"] > 0


def test_square_root_spring_with_damping():
    # x'' + x' + sign(x) sqrt|x| = 0; V = (2/3)|x1|^(3/2) + x2^2/2 (the integral of the
    # restoring force, C^1), V-dot = -x2^2 along every solution; on x2 = 0 staying there
    # needs sign(x1) sqrt|x1| = 0, i.e. x1 = 0 (weakly invariant sets suffice for the
    # continuous, non-Lipschitz field): asymptotically stable.
    xr, vr = sp.symbols("x1 x2", real=True)
    force = sp.sign(xr) * sp.sqrt(sp.Abs(xr))
    Vr = sp.Rational(2, 3) * sp.Abs(xr) ** sp.Rational(3, 2) + vr**2 / 2
    vdot_r = sp.diff(Vr, xr) * vr + sp.diff(Vr, vr) * (-force - vr)
    derived(sp.simplify(vdot_r + vr**2) == 0)
    p = sp.Symbol("p", positive=True)
    derived(sp.simplify(sp.diff(Vr, xr).subs(xr, p) - sp.sqrt(p)) == 0)
    derived(sp.simplify(sp.diff(Vr, xr).subs(xr, -p) + sp.sqrt(p)) == 0)
    f = (x2, -sp.sign(x1) * sp.sqrt(sp.Abs(x1)) - x2)
    V = sp.Rational(2, 3) * sp.Abs(x1) ** sp.Rational(3, 2) + x2**2 / 2
    res = verify(system("sqrt-spring", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)


# ================================================================ (d) log / sqrt / exp
def _lotka_volterra_limited_growth():
    # HSD Ch. 11 predator-prey with limited growth, x' = x(2 - x - y), y' = y(x - 1);
    # equilibrium (1, 1), V = (x - 1 - ln x) + (y - 1 - ln y), V-dot = -(x - 1)^2.
    f = (x * (2 - x - y), y * (x - 1))
    V = x - 1 - sp.log(x) + y - 1 - sp.log(y)
    derived(sp.simplify(lie(V, f, (x, y)) + (x - 1) ** 2) == 0)
    s_ = sp.Symbol("s", positive=True)
    phi = s_ - 1 - sp.log(s_)          # phi(1) = phi'(1) = 0, phi'' = 1/s^2 > 0: phi >= 0
    derived(phi.subs(s_, 1) == 0 and sp.diff(phi, s_).subs(s_, 1) == 0)
    derived(sp.simplify(sp.diff(phi, s_, 2) - 1 / s_**2) == 0)
    # LaSalle: on x = 1, x' = 1 - y must vanish: y = 1. Linearization at (1, 1) is stable.
    derived(sp.expand(f[0].subs(x, 1)) == 1 - y)
    lam = eigenvalues(f, (x, y), {x: 1, y: 1})
    derived(all(sp.re(e) < 0 for e in lam))
    return f, V


def test_lotka_volterra_limited_growth_on_the_quadrant():
    f, V = _lotka_volterra_limited_growth()
    res = verify(system("lv-limited", (x, y), f), V, equilibrium={"x": 1, "y": 1},
                 domain=[x > 0, y > 0])
    expect(res, "proven", asymptotic=True)


def test_lotka_volterra_limited_growth_on_a_box():
    f, V = _lotka_volterra_limited_growth()
    half = sp.Rational(1, 2)
    res = verify(system("lv-limited", (x, y), f), V, equilibrium={"x": 1, "y": 1},
                 region=Region.box({"x": (half, 2), "y": (half, 2)}))
    expect(res, "proven", asymptotic=True)
    assert same(res.vdot, -(x - 1) ** 2)


def _sqrt_spring():
    # x'' + x' + x/sqrt(1 + x^2) = 0; V = sqrt(1 + x1^2) - 1 + x2^2/2, V-dot = -x2^2;
    # sqrt(1 + s^2) - 1 = s^2/(sqrt(1 + s^2) + 1) > 0 off 0 and -> oo: radially unbounded.
    f = (x2, -x1 / sp.sqrt(1 + x1**2) - x2)
    V = sp.sqrt(1 + x1**2) - 1 + x2**2 / 2
    derived(sp.simplify(lie(V, f, (x1, x2)) + x2**2) == 0)
    derived(sp.simplify(sp.sqrt(1 + x1**2) - 1 - x1**2 / (sp.sqrt(1 + x1**2) + 1)) == 0)
    derived(sp.solve(x1 / sp.sqrt(1 + x1**2), x1) == [0])
    return f, V


def test_saturating_sqrt_spring_globally():
    f, V = _sqrt_spring()
    res = verify(system("sqrt-spring", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)


def test_saturating_sqrt_spring_on_a_ball():
    f, V = _sqrt_spring()
    res = verify(system("sqrt-spring", (x1, x2), f), V, region=Region.ball(1))
    expect(res, "proven", asymptotic=True)


def _exp_spring():
    # x'' + x' + (e^x - 1) = 0; V = e^x1 - 1 - x1 + x2^2/2, V-dot = -x2^2;
    # g(s) = e^s - 1 - s: g(0) = g'(0) = 0, g'' = e^s > 0; LaSalle: e^x1 = 1 iff x1 = 0.
    f = (x2, -(sp.exp(x1) - 1) - x2)
    V = sp.exp(x1) - 1 - x1 + x2**2 / 2
    derived(sp.simplify(lie(V, f, (x1, x2)) + x2**2) == 0)
    g = sp.exp(x1) - 1 - x1
    derived(g.subs(x1, 0) == 0 and sp.diff(g, x1).subs(x1, 0) == 0)
    derived(sp.diff(g, x1, 2) == sp.exp(x1))
    derived(sp.solveset(sp.exp(x1) - 1, x1, sp.S.Reals) == sp.FiniteSet(0))
    return f, V


def test_exponential_spring_globally():
    f, V = _exp_spring()
    res = verify(system("exp-spring", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)


def test_exponential_spring_on_a_ball():
    f, V = _exp_spring()
    res = verify(system("exp-spring", (x1, x2), f), V, region=Region.ball(1))
    assert res.proven                 # stable; asymptotic stability by LaSalle
    expect(res, "proven", asymptotic=True)


def test_sontag_universal_formula_cubic_drift():
    # Sontag 1989: for x' = f + g u and a CLF V, u = -(a + sqrt(a^2 + b^4))/b with a = L_f V,
    # b = L_g V gives V-dot = -sqrt(a^2 + b^4). Here f = x^3, g = 1, V = x^2/2: a = x^4,
    # b = x, and for real x sqrt(x^8 + x^4) = x^2 sqrt(x^4 + 1): u = -x^3 - x sqrt(x^4 + 1).
    xr = sp.Symbol("x", real=True)
    A_, B_ = xr**4, xr
    u_formula = -(A_ + sp.sqrt(A_**2 + B_**4)) / B_
    law = -xr**3 - xr * sp.sqrt(xr**4 + 1)
    derived(sp.simplify(u_formula - law) == 0)
    vdot = sp.expand(xr * (xr**3 + law))
    derived(sp.simplify(vdot + sp.sqrt(A_**2 + B_**4)) == 0)
    sys_ = system("sontag", (x,), (x**3 + u,), inputs=(u,))
    res = verify(sys_, x**2 / 2, {"u": -x**3 - x * sp.sqrt(x**4 + 1)})
    expect(res, "proven", asymptotic=True)
    assert same(res.vdot, -x**2 * sp.sqrt(x**4 + 1))
    assert res.verdict is Verdict.NEGATIVE_DEFINITE


def test_ahmadi_krstic_parrilo_log_lyapunov_function():
    # AKP: x' = -x + x y, y' = -y is GAS with no polynomial Lyapunov function;
    # V = ln(1 + x^2) + y^2 works: (1 + x^2) V-dot = -2 q(y) with
    # q = (1 + x^2) y^2 - x^2 y + x^2, whose discriminant -3 x^4 - 4 x^2 < 0 for x != 0.
    f = (-x + x * y, -y)
    V = sp.log(1 + x**2) + y**2
    q = (1 + x**2) * y**2 - x**2 * y + x**2
    derived(sp.simplify(lie(V, f, (x, y)) * (1 + x**2) + 2 * q) == 0)
    derived(sp.expand(sp.discriminant(q, y) - (-3 * x**4 - 4 * x**2)) == 0)
    derived(sp.limit(sp.log(1 + x**2), x, sp.oo) == sp.oo)          # radially unbounded
    res = verify(system("akp", (x, y), f), V)
    expect(res, "proven", asymptotic=True)


def _khalil_bilinear():
    # Khalil Ch. 4 exercises (attribution from memory, number not confirmed):
    # x1' = -x1 + x1 x2, x2' = -x2 with a quadratic V = x1^2 + x2^2:
    # V-dot = -2 x1^2 (1 - x2) - 2 x2^2.
    f = (-x1 + x1 * x2, -x2)
    V = x1**2 + x2**2
    vdot = -2 * x1**2 * (1 - x2) - 2 * x2**2
    derived(sp.expand(lie(V, f, (x1, x2)) - vdot) == 0)
    return f, V, vdot


def test_khalil_exercise_quadratic_V_on_the_unit_ball():
    f, V, vdot = _khalil_bilinear()
    # On |x| <= 1: 1 - x2 >= 0, so V-dot <= -2 x2^2, and x2 = 0 leaves -2 x1^2: V-dot < 0 off 0.
    derived(sp.expand(vdot.subs(x2, 0) + 2 * x1**2) == 0)
    res = verify(system("bilinear", (x1, x2), f), V, region=Region.ball(1))
    assert res.proven                 # stable; asymptotic by V-dot < 0 off 0
    expect(res, "proven", asymptotic=True)


def test_khalil_exercise_quadratic_V_globally_refuted():
    f, V, vdot = _khalil_bilinear()
    derived(vdot.subs({x1: 3, x2: 2}) == 10)
    res = verify(system("bilinear", (x1, x2), f), V)
    _, point = expect_vdot_counterexample(res, vdot)
    assert point["x2"] > 1                          # V-dot <= 0 wherever x2 <= 1


def _log_potential():
    # x'' = -x/(1 + x^2): potential ln(1 + x^2)/2 (> 0 off 0, radially unbounded), energy
    # conserved. Not asymptotic: V is constant > 0 along every nonzero solution.
    f = (y, -x / (1 + x**2))
    V = y**2 / 2 + sp.log(1 + x**2) / 2
    derived(sp.simplify(lie(V, f, (x, y))) == 0)
    derived(set(eigenvalues(f, (x, y))) == {sp.I, -sp.I})
    return f, V


def test_log_potential_conservative_globally():
    f, V = _log_potential()
    res = verify(system("log-potential", (x, y), f), V)
    expect_conservative(res)


def test_log_potential_conservative_on_a_ball():
    f, V = _log_potential()
    res = verify(system("log-potential", (x, y), f), V, region=Region.ball(1))
    expect_conservative(res)


# ================================================================ (e) Motzkin
_MOTZKIN_XYZ = x**4 * y**2 + x**2 * y**4 + z**6 - 3 * x**2 * y**2 * z**2


def _motzkin_is_nonnegative():
    """(x^2 + y^2 + z^2) M = a sum of squares, written out and expanded here: M >= 0."""
    squares = ((x**2 * y * z - y * z**3) ** 2 + (x * y**2 * z - x * z**3) ** 2
               + (x**2 * y**2 - z**4) ** 2 + sp.Rational(1, 4) * (x * y**3 - x**3 * y) ** 2
               + sp.Rational(3, 4) * (x * y**3 + x**3 * y - 2 * x * y * z**2) ** 2)
    derived(sp.expand((x**2 + y**2 + z**2) * _MOTZKIN_XYZ - squares) == 0)


def test_motzkin_form_vdot_homogeneous():
    # Constructed (in the spirit of AP): x' = -x^3 y^2, y' = -x^2 y^3, z' = -z^5 + 3 x^2 y^2 z
    # with V = (x^2 + y^2 + z^2)/2 has V-dot = -M(x, y, z), the Motzkin form: >= 0 (AM-GM),
    # not a sum of squares. Every (0, s, 0) is an equilibrium: stable, not asymptotically.
    f = (-x**3 * y**2, -x**2 * y**3, -z**5 + 3 * x**2 * y**2 * z)
    V = (x**2 + y**2 + z**2) / 2
    derived(sp.expand(lie(V, f, (x, y, z)) + _MOTZKIN_XYZ) == 0)
    _motzkin_is_nonnegative()
    derived(all(fi.subs({x: 0, y: sp.Rational(1, 10), z: 0}) == 0 for fi in f))
    res = verify(system("motzkin3", (x, y, z), f), V)
    expect(res, "proven", asymptotic=False)


def _motzkin_plane():
    # Constructed: P(x, y) = M(1 + x, 1 + y, 1) >= 0 (the identity above at z = 1), zero
    # exactly where |1 + x| = |1 + y| = 1: (0, 0), (-2, 0), (0, -2), (-2, -2). Split
    # P = x A + y B and set f = -(A, B)/2, so V = x^2 + y^2 has V-dot = -P.
    P = sp.expand(_MOTZKIN_XYZ.subs({x: 1 + x, y: 1 + y, z: 1}, simultaneous=True))
    A = sp.expand(sp.Add(*[m for m in P.as_ordered_terms() if m.has(x)]) / x)
    B = sp.expand((P - x * A) / y)
    f = (-A / 2, -B / 2)
    V = x**2 + y**2
    derived(sp.expand(lie(V, f, (x, y)) + P) == 0)
    _motzkin_is_nonnegative()
    zeros = [(0, 0), (-2, 0), (0, -2), (-2, -2)]
    derived(all(P.subs({x: p, y: q}) == 0 for p, q in zeros))
    # the other zeros of V-dot are equilibria (so not globally attractive), at distance >= 2
    derived(all(fi.subs({x: p, y: q}) == 0 for fi in f for p, q in zeros))
    derived(all(eigenvalue < 0 for eigenvalue in eigenvalues(f, (x, y))))
    return f, V, P


def test_motzkin_shifted_plane_globally():
    f, V, _ = _motzkin_plane()
    res = verify(system("motzkin2", (x, y), f), V)
    expect(res, "proven", asymptotic=True)


def test_motzkin_shifted_plane_on_the_unit_ball():
    f, V, P = _motzkin_plane()
    res = verify(system("motzkin2", (x, y), f), V, region=Region.ball(1))
    expect(res, "proven", asymptotic=True)
    assert same(res.vdot, -P)


# ================================================================ (f) pendulum
def test_pendulum_pd_with_gravity_compensation():
    # SHV / Slotine & Li Sec. 3.5 (numbers not confirmed): theta'' = -a sin(theta) + u,
    # u = a sin(theta) - kp theta - kd omega cancels gravity; V = kp theta^2/2 + omega^2/2,
    # V-dot = -kd omega^2; LaSalle: omega = 0 forces theta = 0. Globally AS.
    f = (om, -a * sp.sin(th) + u)
    law = a * sp.sin(th) - kp * th - kd * om
    closed = [fi.subs(u, law) for fi in f]
    V = kp * th**2 / 2 + om**2 / 2
    derived(sp.expand(lie(V, closed, (th, om)) + kd * om**2) == 0)
    lam = eigenvalues(closed, (th, om))             # roots of s^2 + kd s + kp
    derived(sp.simplify(sum(lam) + kd) == 0 and sp.simplify(sp.Mul(*lam) - kp) == 0)
    sys_ = system("pendulum-u", (th, om), f, inputs=(u,), parameters=(a, kp, kd),
                  positive=(a, kp, kd))
    res = verify(sys_, V, {"u": law})
    expect(res, "proven", asymptotic=True)
    assert same(res.vdot, -kd * om**2)


def test_inverted_pendulum_potential_energy_shaping():
    # Constructed (energy shaping): the inverted pendulum theta'' = a sin(theta) + u with
    # u = -2 a sin(theta) - d omega has the closed loop theta'' = -a sin(theta) - d omega:
    # V = a (1 - cos theta) + omega^2/2, V-dot = -d omega^2; V(2 pi, 0) = 0.
    f = (om, a * sp.sin(th) + u)
    law = -2 * a * sp.sin(th) - d * om
    closed = [fi.subs(u, law) for fi in f]
    V = a * (1 - sp.cos(th)) + om**2 / 2
    derived(sp.expand(lie(V, closed, (th, om)) + d * om**2) == 0)
    derived(V.subs({th: 2 * sp.pi, om: 0}) == 0)
    sys_ = system("inverted", (th, om), f, inputs=(u,), parameters=(a, d), positive=(a, d))
    res = verify(sys_, V, {"u": law}, region=Region.ball(1))
    expect(res, "proven", asymptotic=True)
    glob = verify(sys_, V, {"u": law})
    _, point = expect_V_counterexample(glob, V)
    assert abs(point["theta"]) == 2 * sp.pi


# ================================================================ (g) linear systems
def test_linear_lyapunov_equation_second_order():
    # Khalil Sec. 4.3, Theorem 4.6: A Hurwitz iff A^T P + P A = -Q has P > 0 (Q = I).
    A = sp.Matrix([[0, 1], [-2, -3]])
    derived(sorted(A.eigenvals(multiple=True)) == [-2, -1])
    P = lyapunov_P(A, sp.eye(2))
    derived(sp.Matrix([[sp.Rational(5, 4), sp.Rational(1, 4)],
                       [sp.Rational(1, 4), sp.Rational(1, 4)]]) == P)
    derived(all(e > 0 for e in P.eigenvals()))
    V = quadratic(P, (x1, x2))
    f = list(A * sp.Matrix([x1, x2]))
    derived(lie(V, f, (x1, x2)) == -x1**2 - x2**2)
    res = verify(system("linear2", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)
    assert res.verdict is Verdict.NEGATIVE_DEFINITE


def test_linear_lyapunov_equation_third_order_companion():
    A = sp.Matrix([[0, 1, 0], [0, 0, 1], [-6, -11, -6]])
    derived(sp.factor(A.charpoly().as_expr()) == sp.factor(
        (sp.Symbol("lambda") + 1) * (sp.Symbol("lambda") + 2) * (sp.Symbol("lambda") + 3)))
    P = lyapunov_P(A, sp.eye(3))
    derived(all(P[:k, :k].det() > 0 for k in (1, 2, 3)))        # Sylvester
    S = (x1, x2, x3)
    V = quadratic(P, S)
    f = list(A * sp.Matrix(S))
    derived(lie(V, f, S) == -x1**2 - x2**2 - x3**2)
    res = verify(system("linear3", S, f), V)
    expect(res, "proven", asymptotic=True)


def test_linear_saddle_lyapunov_equation_gives_an_indefinite_P():
    # Khalil Sec. 4.3: for A = diag(1, -2) (unstable) the Lyapunov equation with Q = I has
    # the unique solution P = diag(-1/2, 1/4): indefinite, so V = x^T P x is no Lyapunov
    # function (V < 0 on the x1 axis).
    A = sp.diag(1, -2)
    P = lyapunov_P(A, sp.eye(2))
    derived(sp.diag(-sp.Rational(1, 2), sp.Rational(1, 4)) == P)
    V = quadratic(P, (x1, x2))
    f = list(A * sp.Matrix([x1, x2]))
    derived(lie(V, f, (x1, x2)) == -x1**2 - x2**2)
    res = verify(system("saddle", (x1, x2), f), V)
    expect_V_counterexample(res, V)


def test_nonnormal_matrix_identity_candidate_fails_P_succeeds():
    # A = [[-1, 10], [0, -1]] is Hurwitz (eigenvalue -1 twice) but V = |x|^2 has
    # V-dot = -2 x1^2 + 20 x1 x2 - 2 x2^2, indefinite; the Lyapunov-equation P works.
    A = sp.Matrix([[-1, 10], [0, -1]])
    derived(A.eigenvals() == {-1: 2})
    f = list(A * sp.Matrix([x1, x2]))
    vdot_I = lie(x1**2 + x2**2, f, (x1, x2))
    derived(vdot_I == -2 * x1**2 + 20 * x1 * x2 - 2 * x2**2)
    sys_ = system("nonnormal", (x1, x2), f)
    _, point = expect_vdot_counterexample(verify(sys_, x1**2 + x2**2), vdot_I)
    assert point["x1"] * point["x2"] > 0
    P = lyapunov_P(A, sp.eye(2))
    derived(sp.Matrix([[sp.Rational(1, 2), sp.Rational(5, 2)],
                       [sp.Rational(5, 2), sp.Rational(51, 2)]]) == P)
    res = verify(sys_, quadratic(P, (x1, x2)))
    expect(res, "proven", asymptotic=True)


# ================================================================ (h) wrong candidates
def test_indefinite_quadratic_candidate_is_refuted():
    # The spiral x' = -x + y, y' = -x - y is AS, but V = x1^2 + 3 x1 x2 + x2^2 is indefinite
    # (det [[1, 3/2], [3/2, 1]] = -5/4 < 0): Theorem 4.1 does not apply.
    f = (-x1 + x2, -x1 - x2)
    V = x1**2 + 3 * x1 * x2 + x2**2
    derived(sp.Matrix([[1, sp.Rational(3, 2)], [sp.Rational(3, 2), 1]]).det() < 0)
    derived(V.subs({x1: 1, x2: -1}) == -1)
    res = verify(system("spiral", (x1, x2), f), V)
    _, point = expect_V_counterexample(res, V)
    assert point["x1"] * point["x2"] < 0


def test_negative_cubic_damping_energy_is_refuted():
    # x'' - x'^3 + x = 0: linearization a center (inconclusive), energy V-dot = x2^4 >= 0:
    # energy grows, the origin is unstable (the time-reversal of x'' + x'^3 + x = 0).
    f = (x2, -x1 + x2**3)
    V = (x1**2 + x2**2) / 2
    derived(lie(V, f, (x1, x2)) == x2**4)
    derived(set(eigenvalues(f, (x1, x2))) == {sp.I, -sp.I})
    res = verify(system("negative-damping", (x1, x2), f), V)
    cex, point = expect_vdot_counterexample(res, x2**4)
    assert point["x2"] != 0 and cex.radius < 0.1


def test_wrong_equilibrium_is_refuted_right_one_proven():
    # x' = 1 - x: 0 is not an equilibrium (f(0) = 1); x = 1 is, with V = (x - 1)^2,
    # V-dot = -2 (x - 1)^2.
    f = (1 - x,)
    derived(f[0].subs(x, 0) == 1 and sp.solve(f[0], x) == [1])
    sys_ = system("affine", (x,), f)
    wrong = verify(sys_, x**2)
    expect(wrong, "refuted")
    assert wrong.claim("equilibrium").established is False
    V = (x - 1) ** 2
    derived(sp.expand(lie(V, f, (x,)) + 2 * (x - 1) ** 2) == 0)
    right = verify(sys_, V, equilibrium={"x": 1})
    expect(right, "proven", asymptotic=True)


def _rotating_cubic(sign):
    r2 = x1**2 + x2**2
    f = (x2 + sign * x1 * r2, -x1 + sign * x2 * r2)
    derived(set(eigenvalues(f, (x1, x2))) == {sp.I, -sp.I})     # linearization: a center
    derived(sp.expand(lie(r2, f, (x1, x2)) - sign * 2 * r2**2) == 0)
    return f, r2


def test_center_made_asymptotically_stable_by_cubic_terms():
    # x1' = x2 - x1 r^2, x2' = -x1 - x2 r^2: V = r^2, V-dot = -2 r^4 < 0 off 0.
    f, V = _rotating_cubic(-1)
    res = verify(system("center-damped", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)
    assert res.verdict is Verdict.NEGATIVE_DEFINITE


def test_center_made_unstable_by_cubic_terms():
    # Reversed cubic terms: (r^2)' = 2 r^4, r^2(t) = r0^2/(1 - 2 r0^2 t) escapes in finite
    # time from any r0 > 0.
    f, V = _rotating_cubic(+1)
    r0 = sp.Symbol("r0", positive=True)
    w = r0**2 / (1 - 2 * r0**2 * t)
    derived(sp.simplify(sp.diff(w, t) - 2 * w**2) == 0)
    res = verify(system("center-pumped", (x1, x2), f), V)
    expect_vdot_counterexample(res, 2 * V**2)


# ================================================================ (i) conservative
def test_pure_cubic_oscillator():
    # x'' + x^3 = 0: linearization eigenvalues 0, 0 (inconclusive); E = x2^2/2 + x1^4/4 is
    # conserved and positive definite: stable, not asymptotically stable.
    f = (x2, -x1**3)
    V = x2**2 / 2 + x1**4 / 4
    derived(lie(V, f, (x1, x2)) == 0)
    derived(eigenvalues(f, (x1, x2)) == [0, 0])
    expect_conservative(verify(system("cubic-oscillator", (x1, x2), f), V))


def test_cubic_potential_well_locally_and_globally():
    # x'' = -x + x^2: potential x^2/2 - x^3/3 > 0 for 0 != x < 3/2, saddle at (1, 0).
    f = (x2, -x1 + x1**2)
    V = x2**2 / 2 + x1**2 / 2 - x1**3 / 3
    derived(lie(V, f, (x1, x2)) == 0)
    derived(sp.factor(x1**2 / 2 - x1**3 / 3) == -x1**2 * (2 * x1 - 3) / 6)
    sys_ = system("cubic-well", (x1, x2), f)
    expect_conservative(verify(sys_, V, region=Region.ball(sp.Rational(1, 2))))
    glob = verify(sys_, V)
    _, point = expect_V_counterexample(glob, V)
    assert point["x1"] >= sp.Rational(3, 2)


def test_harmonic_oscillator_lyapunov_equation_with_zero_Q():
    # x'' + 4 x = 0: A^T P + P A = 0 has the solutions P = c diag(4, 1); c = 1.
    A = sp.Matrix([[0, 1], [-4, 0]])
    c_ = sp.Symbol("c")
    p11, p12, p22 = sp.symbols("p11 p12 p22")
    P = sp.Matrix([[p11, p12], [p12, p22]])
    sol = sp.solve(list(A.T * P + P * A), [p11, p12, p22], dict=True)
    derived(len(sol) == 1 and sp.simplify(P.subs(sol[0]).subs(p22, c_)
                                          - c_ * sp.diag(4, 1)) == sp.zeros(2, 2))
    V = quadratic(sp.diag(4, 1), (x1, x2))
    f = list(A * sp.Matrix([x1, x2]))
    derived(lie(V, f, (x1, x2)) == 0)
    expect_conservative(verify(system("harmonic", (x1, x2), f), V))


# ================================================================ (j) LaSalle
def test_lasalle_cubic_spring_linear_damper():
    # Khalil Sec. 4.2 (x1' = x2, x2' = -h1(x1) - h2(x2), V = int h1 + x2^2/2, V-dot =
    # -x2 h2(x2)) with h1 = x1^3, h2 = x2: linearization eigenvalues 0, -1 (inconclusive);
    # on x2 = 0, x2' = -x1^3 = 0 forces x1 = 0.
    f = (x2, -x1**3 - x2)
    V = x1**4 / 4 + x2**2 / 2
    derived(lie(V, f, (x1, x2)) == -x2**2)
    derived(sorted(eigenvalues(f, (x1, x2))) == [-1, 0])
    res = verify(system("cubic-spring", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)
    assert res.verdict is Verdict.NEGATIVE_SEMIDEFINITE
    assert plain(res.lasalle.invariant_set) == sp.And(sp.Eq(x1, 0), sp.Eq(x2, 0))


def test_variable_gradient_strict_V_for_the_cubic_spring():
    # Khalil Sec. 4.1 (variable gradient) for x1' = x2, x2' = -h(x1) - a x2:
    # V = x^T [[k a, k], [k, 1]] x / 2 + int_0^x1 h, V-dot = -k x1 h(x1) - (a - k) x2^2.
    # With h = x1^3, a = 1, k = 1/2: V-dot = -x1^4/2 - x2^2/2, negative definite.
    kk, aa = sp.symbols("kk aa")
    h = x1**3
    fg = (x2, -h - aa * x2)
    Vg = (kk * aa * x1**2 + 2 * kk * x1 * x2 + x2**2) / 2 + x1**4 / 4
    derived(sp.expand(lie(Vg, fg, (x1, x2)) + kk * x1 * h + (aa - kk) * x2**2) == 0)
    f = tuple(e.subs(aa, 1) for e in fg)
    V = sp.expand(Vg.subs({aa: 1, kk: sp.Rational(1, 2)}))
    derived(sp.Matrix([[sp.Rational(1, 4), sp.Rational(1, 4)],
                       [sp.Rational(1, 4), sp.Rational(1, 2)]]).det() > 0)
    derived(lie(V, f, (x1, x2)) == -x1**4 / 2 - x2**2 / 2)
    res = verify(system("cubic-spring", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)
    assert res.verdict is Verdict.NEGATIVE_DEFINITE


def test_lasalle_three_state_chain():
    # x1' = x2, x2' = -x1 + x3, x3' = -x2 - x3 (damper on x3 only): V = |x|^2/2,
    # V-dot = -x3^2; x3 = 0 => x3' = -x2 = 0 => x2' = -x1 = 0. Hurwitz (Routh).
    S = (x1, x2, x3)
    f = (x2, -x1 + x3, -x2 - x3)
    V = (x1**2 + x2**2 + x3**2) / 2
    derived(lie(V, f, S) == -x3**2)
    lam = np.linalg.eigvals(np.array(sp.Matrix(f).jacobian(S), dtype=float))
    derived(np.all(lam.real < 0))
    res = verify(system("chain3", S, f), V)
    expect(res, "proven", asymptotic=True)
    assert plain(res.lasalle.invariant_set) == sp.And(*[sp.Eq(s, 0) for s in S])


def test_two_axes_of_equilibria():
    # x' = -x y^2, y' = -x^2 y: V = x^2 + y^2, V-dot = -4 x^2 y^2 <= 0; both axes consist of
    # equilibria, so the origin is stable but not asymptotically stable.
    f = (-x * y**2, -x**2 * y)
    V = x**2 + y**2
    derived(lie(V, f, (x, y)) == -4 * x**2 * y**2)
    derived(all(fi.subs(pt) == 0 for fi in f for pt in ({x: 0, y: sp.Rational(1, 7)},
                                                        {x: sp.Rational(1, 7), y: 0})))
    res = verify(system("axes", (x, y), f), V)
    expect(res, "proven", asymptotic=False)


# ================================================================ regions of attraction
def test_slotine_li_variable_gradient_example():
    # Slotine & Li Sec. 3.5 (Example 3.20, number not confirmed): x1' = -2 x1,
    # x2' = -2 x2 + 2 x1 x2^2, V = x1^2 + x2^2, V-dot = -4 x1^2 - 4 x2^2 (1 - x1 x2):
    # negative definite where x1 x2 < 1 (on |x| <= 1, x1 x2 <= 1/2).
    f = (-2 * x1, -2 * x2 + 2 * x1 * x2**2)
    V = x1**2 + x2**2
    vdot = -4 * x1**2 - 4 * x2**2 * (1 - x1 * x2)
    derived(sp.expand(lie(V, f, (x1, x2)) - vdot) == 0)
    sys_ = system("slotine-li-vg", (x1, x2), f)
    res = verify(sys_, V, region=Region.ball(1))
    expect(res, "proven", asymptotic=True)
    glob = verify(sys_, V)
    _, point = expect_vdot_counterexample(glob, vdot)
    assert point["x1"] * point["x2"] > 1


def _hyperbola():
    # x1' = -x1 + x1^2 x2, x2' = -x2: w = x1 x2 obeys w' = w (w - 2), so the hyperbola
    # x1 x2 = 2 is invariant and the region of attraction is {x1 x2 < 2}.
    f = (-x1 + x1**2 * x2, -x2)
    w = x1 * x2
    derived(sp.expand(lie(w, f, (x1, x2)) - w * (w - 2)) == 0)
    V = x1**2 + x2**2
    vdot = -2 * x1**2 + 2 * x1**3 * x2 - 2 * x2**2
    derived(sp.expand(lie(V, f, (x1, x2)) - vdot) == 0)
    return f, V, vdot


def test_invariant_hyperbola_on_the_unit_ball():
    f, V, vdot = _hyperbola()
    # On |x| <= 1: (-x1^2 - 2 x2^2) - V-dot = x1^2 (1 - 2 x1 x2) >= 0, because
    # 1 - 2 x1 x2 = (1 - |x|^2) + (x1 - x2)^2 >= 0; so V-dot <= -x1^2 - 2 x2^2 < 0 off 0.
    derived(sp.expand(-x1**2 - 2 * x2**2 - vdot - x1**2 * (1 - 2 * x1 * x2)) == 0)
    derived(sp.expand(1 - 2 * x1 * x2 - ((1 - x1**2 - x2**2) + (x1 - x2) ** 2)) == 0)
    res = verify(system("hyperbola", (x1, x2), f), V, region=Region.ball(1))
    assert res.proven                 # stable; asymptotic by V-dot < 0 off 0
    expect(res, "proven", asymptotic=True)


def test_invariant_hyperbola_globally_refuted():
    f, V, vdot = _hyperbola()
    res = verify(system("hyperbola", (x1, x2), f), V)
    _, point = expect_vdot_counterexample(res, vdot)
    assert point["x1"] * point["x2"] > 1     # V-dot <= -2 x1^2 (1 - x1 x2) - 2 x2^2


def test_khalil_exercise_lines_of_equilibria():
    # Khalil Ch. 4 exercises (from memory, number not confirmed): x1' = x2 (1 - x1^2),
    # x2' = -(x1 + x2)(1 - x1^2); the lines x1 = +-1 are equilibria. V = x1^2 + x2^2,
    # V-dot = -2 x2^2 (1 - x1^2): <= 0 on |x1| <= 1; LaSalle there: x2 = 0 forces
    # x1 (1 - x1^2) = 0, i.e. x1 = 0 on |x| <= 1/2.
    f = (x2 * (1 - x1**2), -(x1 + x2) * (1 - x1**2))
    V = x1**2 + x2**2
    vdot = -2 * x2**2 * (1 - x1**2)
    derived(sp.expand(lie(V, f, (x1, x2)) - vdot) == 0)
    derived(all(fi.subs({x1: 1, x2: sp.Rational(3, 7)}) == 0 for fi in f))
    sys_ = system("lines", (x1, x2), f)
    res = verify(sys_, V, region=Region.ball(sp.Rational(1, 2)))
    expect(res, "proven", asymptotic=True)
    glob = verify(sys_, V)
    _, point = expect_vdot_counterexample(glob, vdot)
    assert abs(point["x1"]) > 1


def test_khalil_exercise_cubic_damping_quadratic_V():
    # Khalil Ch. 4 exercises (from memory, not confirmed): x1' = -x1 - x2, x2' = 2 x1 - x2^3,
    # V = 2 x1^2 + x2^2: V-dot = -4 x1^2 - 2 x2^4, negative definite; V radially unbounded.
    f = (-x1 - x2, 2 * x1 - x2**3)
    V = 2 * x1**2 + x2**2
    derived(lie(V, f, (x1, x2)) == -4 * x1**2 - 2 * x2**4)
    res = verify(system("cubic-damping", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)
    assert res.verdict is Verdict.NEGATIVE_DEFINITE


def test_sostools_sosdemo2_rational_field():
    # SOSTOOLS SOSDEMO2: x1' = -x1^3 - x1 x3^2, x2' = -x2 - x1^2 x2,
    # x3' = -x3 - 3 x3/(x3^2 + 1) + 3 x1^2 x3; V in x1^2, x2^2, x3^2 with V >= |x|^2.
    # V = 3 x1^2 + 3 x2^2 + x3^2 cancels the x1^2 x3^2 terms:
    # V-dot = -6 x1^4 - 6 x1^2 x2^2 - 6 x2^2 - 2 x3^2 - 6 x3^2/(x3^2 + 1).
    S = (x1, x2, x3)
    f = (-x1**3 - x1 * x3**2, -x2 - x1**2 * x2, -x3 - 3 * x3 / (x3**2 + 1) + 3 * x1**2 * x3)
    V = 3 * x1**2 + 3 * x2**2 + x3**2
    vdot = (-6 * x1**4 - 6 * x1**2 * x2**2 - 6 * x2**2 - 2 * x3**2
            - 6 * x3**2 / (x3**2 + 1))
    derived(sp.simplify(lie(V, f, S) - vdot) == 0)
    derived(sp.expand(V - (x1**2 + x2**2 + x3**2)) == 2 * x1**2 + 2 * x2**2)
    res = verify(system("sosdemo2", S, f), V)
    expect(res, "proven", asymptotic=True)
    assert res.verdict is Verdict.NEGATIVE_DEFINITE


def test_cascade_with_a_quartic_V():
    # x1' = -x1 + x2^2, x2' = -x2 with V = x1^2/2 + x2^4/4:
    # V-dot = -x1^2 + x1 x2^2 - x2^4 = -(x1 - x2^2/2)^2 - 3 x2^4/4 (mixed signs termwise).
    f = (-x1 + x2**2, -x2)
    V = x1**2 / 2 + x2**4 / 4
    derived(sp.expand(lie(V, f, (x1, x2)) + (x1 - x2**2 / 2) ** 2
                      + sp.Rational(3, 4) * x2**4) == 0)
    res = verify(system("cascade", (x1, x2), f), V)
    expect(res, "proven", asymptotic=True)
    assert res.verdict is Verdict.NEGATIVE_DEFINITE


# ================================================================ the score
_CATEGORIES = ("correct", "unknown", "FALSE PROOF", "CRASH")


def _category(text: str) -> str:
    return next(c for c in _CATEGORIES if text.startswith(c))


def score(table=None) -> dict[str, int]:
    """Counts by today's category, from :data:`CASES`."""
    counts = dict.fromkeys(_CATEGORIES, 0)
    for _, _, today in (table or CASES).values():
        counts[_category(today)] += 1
    return counts


def score_line(counts: dict[str, int]) -> str:
    total = sum(counts.values())
    return (f"{counts['correct']} correct / {counts['unknown']} unknown / "
            f"{counts['FALSE PROOF']} false proofs / {counts['CRASH']} crashes, of {total}")


def test_score_table_matches_the_markers(request):
    """Every collected case is in CASES with its source and truth, and today's category
    agrees with its marker (none: correct; xfail reasons 'unknown today', 'FALSE PROOF
    today', 'CRASH today'). Prints the score."""
    here = Path(__file__).resolve()
    items = [it for it in request.session.items
             if Path(str(it.path)).resolve() == here and it.name != request.node.name]
    if len(items) < len(CASES):
        pytest.skip("only part of the module was collected")
    names = {it.name for it in items}
    assert names == set(CASES), (sorted(names - set(CASES)), sorted(set(CASES) - names))
    for it in items:
        source, truth, today = CASES[it.name]
        assert source and truth and today, it.name
        mark = it.get_closest_marker("xfail")
        if mark is None:
            marked = "correct"
        else:
            reason = mark.kwargs.get("reason", "")
            marked = {"unknown today": "unknown", "FALSE PROOF today": "FALSE PROOF",
                      "CRASH today": "CRASH"}[reason.split(":")[0]]
            assert mark.kwargs.get("strict") is True, it.name
        assert _category(today) == marked, (it.name, today, marked)
    print("\ntextbook-fresh score today: " + score_line(score()))


if __name__ == "__main__":
    width = max(len(n) for n in CASES)
    for name, (_, _, today) in CASES.items():
        print(f"{name:<{width}}  {today}")
    print(score_line(score()))
