"""Monotone and convex facts for log, sqrt and exp (flatctl.verify._monotone).

Every positive case derives its sign here first -- by calculus in sympy (a derivative and
its sign, the value at the minimum) and by exact evaluation at sample points -- and then
asks the rule checker; every rule is also shown NOT to apply where its hypothesis fails
(so a rule that proved too much fails a test), and tampered facts or zero-set steps are
refused by the checker.
"""

from __future__ import annotations

import dataclasses

import pytest
import sympy as sp

from flatctl.symbolic import System
from flatctl.verify import Domain, Sign, SignFact, check_fact, find_fact, verify_lyapunov
from flatctl.verify._checker import check_zero_set
from flatctl.verify._zero_sets import Node, Step, ZeroSet, solve_zero_set

x, y, u, s = sp.symbols("x y u s", real=True)
GLOBAL = Domain({})
#: Sample points of the exact cross-checks (rationals, both signs, near and far from 0).
SAMPLES = [sp.Rational(k, 4) for k in (-11, -7, -3, -1, 1, 3, 7, 11, 40)]


def on(*strict) -> Domain:
    """The domain where every expression of ``strict`` is > 0."""
    return Domain({}, (), tuple(strict))


def sign_at(e, point) -> int:
    v = sp.nsimplify(e.xreplace(point))
    return 0 if v == 0 else (1 if sp.N(v, 30) > 0 else -1)


def assert_sign_holds(e, sign: Sign, var, where=lambda v: True):
    """The claimed sign at every sample point of the domain (exact, 30 digits)."""
    for v in SAMPLES:
        if not where(v):
            continue
        got = sign_at(e, {var: v})
        ok = {Sign.POSITIVE: got > 0, Sign.NONNEGATIVE: got >= 0, Sign.NEGATIVE: got < 0,
              Sign.NONPOSITIVE: got <= 0}[sign]
        assert ok, (e, v, got)


def _system(name, states, f):
    return System.create(name, [v.name for v in states], [],
                         {v.name: fi for v, fi in zip(states, f)})


# ---------------------------------------------------------------- the rules, positive
def test_log_of_one_plus_u_has_the_sign_of_u_on_u_greater_than_minus_one():
    # d/du ln(1 + u) = 1/(1 + u) > 0 on u > -1 and ln(1) = 0: sign(ln(1 + u)) = sign(u)
    assert sp.diff(sp.log(1 + u), u) == 1 / (u + 1) and sp.log(1) == 0
    dom = Domain({u: (-1, sp.oo)}, (), (u + 1,))
    fact = find_fact(u * sp.log(1 + u), dom)
    assert fact is not None and fact.sign == Sign.NONNEGATIVE and check_fact(fact, dom)
    assert_sign_holds(u * sp.log(1 + u), Sign.NONNEGATIVE, u, lambda v: v > -1)


def test_log_of_one_plus_a_square_is_nonnegative_and_zero_only_at_zero():
    fact = find_fact(sp.log(1 + x**2), GLOBAL)
    assert fact.rule == "monotone" and fact.sign == Sign.NONNEGATIVE
    assert check_fact(fact, GLOBAL)
    assert_sign_holds(sp.log(1 + x**2), Sign.NONNEGATIVE, x)
    z = solve_zero_set([sp.log(1 + x**2)], (x,), GLOBAL)
    assert z.complete and [b.solution for b in z.branches] == [{x: 0}]
    assert check_zero_set(z, [sp.log(1 + x**2)])[:2] == (True, True)


def test_sqrt_of_one_plus_u_minus_one_has_the_sign_of_u():
    # sqrt(1 + u) - 1 = u / (sqrt(1 + u) + 1) on u >= -1
    assert sp.simplify(sp.sqrt(1 + u) - 1 - u / (sp.sqrt(1 + u) + 1)) == 0
    dom = Domain({u: (0, sp.oo)}, (u,), (u + 1,))
    fact = find_fact(sp.sqrt(1 + u) - 1, dom)
    assert fact.rule == "monotone" and fact.sign == Sign.NONNEGATIVE and check_fact(fact, dom)
    neg = Domain({u: (-1, 0)}, (-u, u + 1))
    fact = find_fact(sp.sqrt(1 + u) - 1, neg)
    assert fact is not None and fact.sign == Sign.NONPOSITIVE and check_fact(fact, neg)


def test_s_minus_one_minus_log_s_is_nonnegative_with_its_zero_at_one():
    phi = s - 1 - sp.log(s)
    # phi(1) = phi'(1) = 0, phi'' = 1/s^2 > 0: the minimum 0 at s = 1
    assert phi.subs(s, 1) == 0 and sp.diff(phi, s).subs(s, 1) == 0
    assert sp.diff(phi, s, 2) == s**-2
    dom = on(s)
    fact = find_fact(phi, dom)
    assert fact.rule == "log-convex" and fact.sign == Sign.NONNEGATIVE and check_fact(fact, dom)
    assert_sign_holds(phi, Sign.NONNEGATIVE, s, lambda v: v > 0)
    z = solve_zero_set([phi], (s,), dom)
    assert z.complete and [b.solution for b in z.branches] == [{s: 1}]
    assert z.root.step.rule == "convex-zero"
    assert check_zero_set(z, [phi])[:2] == (True, True)


def test_exp_minus_one_has_the_sign_of_u_and_exp_minus_one_minus_u_is_nonnegative():
    g = sp.exp(u) - 1 - u
    assert g.subs(u, 0) == 0 and sp.diff(g, u).subs(u, 0) == 0 and sp.diff(g, u, 2) == sp.exp(u)
    fact = find_fact(g, GLOBAL)
    assert fact.rule == "exp-convex" and fact.sign == Sign.NONNEGATIVE and check_fact(fact, GLOBAL)
    assert_sign_holds(g, Sign.NONNEGATIVE, u)
    sector = find_fact(u * (sp.exp(u) - 1), GLOBAL)
    assert sector.sign == Sign.NONNEGATIVE and check_fact(sector, GLOBAL)
    z = solve_zero_set([sp.exp(u) - 1], (u,), GLOBAL)       # e^u = 1 iff u = 0
    assert z.complete and [b.solution for b in z.branches] == [{u: 0}]
    assert z.root.step.rule == "monotone-zero"


def test_a_log_convex_group_with_a_positive_minimum_is_strictly_positive():
    # s - ln s has its minimum 1 at s = 1: > 0 on s > 0
    fact = find_fact(s - sp.log(s), on(s))
    assert fact.sign == Sign.POSITIVE and check_fact(fact, on(s))
    assert_sign_holds(s - sp.log(s), Sign.POSITIVE, s, lambda v: v > 0)


# ---------------------------------------------------------------- textbook cases
def test_lotka_volterra_predator_prey_conserves_its_log_energy():
    # Strogatz Sec. 6.5 / HSD Ch. 11: x' = x(1 - y), y' = y(x - 1) on the open quadrant
    # conserves V = x - 1 - ln x + y - 1 - ln y (closed orbits around (1, 1)): stable, not
    # asymptotically stable.
    f = (x * (1 - y), y * (x - 1))
    V = x - 1 - sp.log(x) + y - 1 - sp.log(y)
    assert sp.simplify(sp.diff(V, x) * f[0] + sp.diff(V, y) * f[1]) == 0
    res = verify_lyapunov(_system("lotka-volterra", (x, y), f), V, equilibrium={"x": 1, "y": 1},
                          domain=[x > 0, y > 0])
    assert res.proven and res.asymptotically_stable is False
    pd = res.claim("V positive definite")
    assert pd.accepted and {f.rule for f in pd.certificate.split.facts} == {"log-convex"}


def test_equilibrium_away_from_one_with_a_scaled_log():
    # x' = 2 - x on x > 0 with V = x - 2 - 2 ln(x/2) (the same convex shape about x = 2):
    # V-dot = (1 - 2/x)(2 - x) = -(x - 2)^2 / x < 0 off x = 2.
    V = x - 2 - 2 * sp.log(x / 2)
    vdot = sp.diff(V, x) * (2 - x)
    assert sp.simplify(vdot + (x - 2) ** 2 / x) == 0
    assert sp.diff(V, x).subs(x, 2) == 0 and sp.diff(V, x, 2).subs(x, 2) > 0
    res = verify_lyapunov(_system("shifted-log", (x,), (2 - x,)), V, equilibrium={"x": 2},
                          domain=[x > 0])
    assert res.proven and res.asymptotically_stable is True


def test_exponential_restoring_force_in_lasalle():
    # x'' + x' + (e^x - 1) = 0: V = e^x1 - 1 - x1 + x2^2/2, V-dot = -x2^2; on x2 = 0
    # invariance needs e^x1 - 1 = 0, i.e. x1 = 0 (exp is injective on the reals)
    x1, x2 = sp.symbols("x1 x2", real=True)
    f = (x2, -(sp.exp(x1) - 1) - x2)
    V = sp.exp(x1) - 1 - x1 + x2**2 / 2
    assert sp.simplify(sp.diff(V, x1) * f[0] + sp.diff(V, x2) * f[1] + x2**2) == 0
    res = verify_lyapunov(_system("exp-spring", (x1, x2), f), V)
    assert res.proven and res.asymptotically_stable is True
    steps = " ".join(res.lasalle.steps)
    assert "exp(x1)" in steps


# ---------------------------------------------------------------- where the rules must not apply
def test_log_of_one_plus_u_is_not_signed_without_its_domain():
    # ln(1 + u) has the sign of u, which is unknown on all of R (and ln is not real below -1)
    assert find_fact(sp.log(1 + u), GLOBAL) is None
    forged = SignFact(sp.log(1 + u), Sign.NONNEGATIVE, "monotone",
                      (SignFact(u + 1, Sign.POSITIVE, "assumption"),))
    assert not check_fact(forged, GLOBAL)
    # on u > -1 the kernel u has no sign either: the rule needs one
    dom = Domain({u: (-1, sp.oo)}, (), (u + 1,))
    assert find_fact(sp.log(1 + u), dom) is None


def test_a_convex_group_below_zero_at_its_minimum_gets_no_sign():
    # s - 2 - ln s has minimum -1 at s = 1: negative there, so no sign fact
    phi = s - 2 - sp.log(s)
    assert phi.subs(s, 1) == -1
    assert find_fact(phi, on(s)) is None
    assert not check_fact(SignFact(phi, Sign.NONNEGATIVE, "log-convex",
                                   (SignFact(s, Sign.POSITIVE, "constraint"),)), on(s))
    # e^u - 1 - 2u: minimum 1 - 2 ln 2 < 0 at u = ln 2
    g = sp.exp(u) - 1 - 2 * u
    assert sp.N(g.subs(u, sp.log(2))) < 0
    assert not check_fact(SignFact(g, Sign.NONNEGATIVE, "exp-convex"), GLOBAL)


def test_log_convexity_needs_a_positive_argument():
    # the fact s - 1 - ln s >= 0 rests on s > 0: refused without it
    phi = s - 1 - sp.log(s)
    assert find_fact(phi, GLOBAL) is None
    assert not check_fact(SignFact(phi, Sign.NONNEGATIVE, "log-convex"), GLOBAL)


def test_a_log_candidate_that_goes_negative_is_refuted_not_proven():
    # V = ln(1 + x^2) - x^2/2 + y^2: V(2, 0) = ln 5 - 2 < 0
    V = sp.log(1 + x**2) - x**2 / 2 + y**2
    assert sp.N(V.subs({x: 2, y: 0})) < 0
    res = verify_lyapunov(_system("bad-log", (x, y), (-x, -y)), V)
    assert not res.proven and res.V_positive_definite is False


def test_sector_with_opposite_kernels_is_nonpositive_not_nonnegative():
    # u * (1 - e^u) <= 0: the rule must give <= 0, never >= 0
    e = u * (1 - sp.exp(u))
    fact = find_fact(e, GLOBAL)
    assert fact is not None and fact.sign.nonpos and not fact.sign.nonneg
    assert not check_fact(dataclasses.replace(fact, sign=Sign.NONNEGATIVE), GLOBAL)
    assert_sign_holds(e, Sign.NONPOSITIVE, u)


# ---------------------------------------------------------------- tampered certificates
def test_a_monotone_fact_with_the_wrong_kernel_is_refused():
    fact = find_fact(sp.log(1 + x**2), GLOBAL)
    kernel = fact.parts[0]
    wrong = dataclasses.replace(fact, parts=(dataclasses.replace(kernel, expr=x**4),
                                             *fact.parts[1:]))
    assert check_fact(fact, GLOBAL) and not check_fact(wrong, GLOBAL)


def test_a_log_convex_fact_with_a_forged_domain_part_is_refused():
    phi = s - 1 - sp.log(s)
    fact = find_fact(phi, on(s))
    forged = dataclasses.replace(fact, parts=(SignFact(s, Sign.POSITIVE, "constraint"),))
    assert check_fact(forged, on(s))
    assert not check_fact(forged, on(s + 1))       # s > 0 is not a constraint there


def _tree(e, rule, kernel, var, domain) -> ZeroSet:
    """A complete zero-set tree: ``e`` by ``rule`` to ``kernel``, then kernel linear in var."""
    a, b = sp.Poly(kernel, var).all_coeffs()
    leaf = Node((), ((var, -b / a),), None, ())
    solve = Node((kernel,), (), Step("linear", kernel, (var, a, b)), (leaf,))
    return ZeroSet((e,), (var,), domain, Node((e,), (), Step(rule, e, (kernel,)), (solve,)),
                   True)


def test_the_hand_built_zero_tree_is_accepted_with_the_right_kernel():
    assert check_zero_set(_tree(sp.exp(u) - 1, "monotone-zero", u, u, GLOBAL),
                          [sp.exp(u) - 1])[:2] == (True, True)
    phi = s - 1 - sp.log(s)
    assert check_zero_set(_tree(phi, "convex-zero", s - 1, s, on(s)), [phi])[:2] == (True, True)


@pytest.mark.parametrize("rule, kernel", [("monotone-zero", u - 1), ("convex-zero", u),
                                         ("monotone-zero", 2 * u + 1)])
def test_a_zero_step_with_the_wrong_kernel_is_refused(rule, kernel):
    e = sp.exp(u) - 1
    assert check_zero_set(_tree(e, rule, kernel, u, GLOBAL), [e])[0] is False


def test_a_convex_zero_step_is_refused_when_the_minimum_is_not_zero():
    # s - ln s > 0 everywhere on s > 0: a step claiming its zeros are s = 1 is refused
    e = s - sp.log(s)
    assert check_zero_set(_tree(e, "convex-zero", s - 1, s, on(s)), [e])[0] is False
