"""Exact case splits for piecewise terms (flatctl.verify._piece_rules, _piecewise,
_piecewise_check, and the ``cases`` step of the zero sets).

Each textbook-style case derives the sign of V-dot on every piece here (substituting
x = p and x = -p with p > 0, or the three saturation regimes), then asks the verifier; the
rules are shown not to prove what is false (an unstable piecewise field is refuted, never
proven), and tampered split certificates -- a piece left out, the pieces swapped, a switch
that decides nothing, a wrong piece kind -- are refused by the checker.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from flatctl.symbolic import System, saturate
from flatctl.verify import Domain, Sign, verify_lyapunov
from flatctl.verify._checker import check_zero_set
from flatctl.verify._piece_rules import on_piece, piece_domain, value_on
from flatctl.verify._piecewise import ByCases, CaseSplit
from flatctl.verify._piecewise_check import check_cases
from flatctl.verify._zero_sets import solve_zero_set

x, x1, x2 = sp.symbols("x x1 x2", real=True)
p = sp.Symbol("p", positive=True)
GLOBAL = Domain({})


def _system(name, states, f):
    return System.create(name, [v.name for v in states], [],
                         {v.name: fi for v, fi in zip(states, f)})


def lie(V, f, states):
    return sp.expand(sum(sp.diff(V, v) * fi for v, fi in zip(states, f)))


# ---------------------------------------------------------------- the rules themselves
def test_the_value_of_each_piecewise_term_on_its_pieces():
    a, b = sp.symbols("a b", real=True)
    assert value_on(sp.Abs(a), a, ">=") == a and value_on(sp.Abs(a), a, "<=") == -a
    assert value_on(sp.Abs(a), -a, ">=") == -a            # -a >= 0 is a <= 0
    m = sp.Max(a, b)
    s_ = sp.expand(m.args[0] - m.args[1])
    assert {value_on(m, s_, ">="), value_on(m, s_, "<=")} == {a, b}
    assert value_on(sp.sign(a), a, ">") == 1 and value_on(sp.sign(a), a, "==") == 0
    assert value_on(sp.sign(a), a, ">=") is None          # sign is not decided on s >= 0
    assert value_on(sp.Heaviside(a), a, "==") == sp.Heaviside(0)
    assert value_on(sp.Abs(a), b, ">=") is None           # another switch decides nothing


def test_saturation_splits_into_its_three_regimes():
    sat = saturate(x, 1)
    # on x >= 1 it is 1, on x <= -1 it is -1, in between x
    upper = on_piece(on_piece(sat, x + 1, ">="), x - 1, ">=")
    middle = on_piece(on_piece(sat, x + 1, ">="), x - 1, "<=")
    lower = on_piece(sat, x + 1, "<=")
    assert (upper, middle, lower) == (1, x, -1)
    assert all(sat.subs(x, v) == w for v, w in ((2, 1), (sp.Rational(1, 3), sp.Rational(1, 3)),
                                                 (-5, -1)))


def test_a_piece_is_empty_only_when_its_interval_is():
    box = Domain({x: (1, 1)})
    assert piece_domain(box, x, ">") is not None          # x = 1 satisfies x > 0
    assert piece_domain(box, x - 1, ">") is None          # x > 1 with x <= 1
    assert piece_domain(Domain({x: (0, 2)}), x - 3, ">=") is None
    half = piece_domain(GLOBAL, -x, ">=")                 # -x >= 0: x <= 0
    assert half.interval(x) == (-sp.oo, 0) and -x in half.constraints


# ---------------------------------------------------------------- textbook-style cases
def test_piecewise_linear_decay_needs_a_split_on_abs():
    # x' = -2x + |x| (Johansson & Rantzer setting): x' = -x for x > 0, -3x for x < 0;
    # V = x^2, V-dot = -2x^2 (x > 0), -6x^2 (x < 0): negative definite, piece by piece
    f = (-2 * x + sp.Abs(x),)
    vdot = lie(x**2, f, (x,))
    assert sp.expand(vdot.subs(x, p) + 2 * p**2) == 0
    assert sp.expand(vdot.subs(x, -p) + 6 * p**2) == 0
    res = verify_lyapunov(_system("abs-decay", (x,), f), x**2)
    assert res.proven and res.asymptotically_stable is True
    sign = res.claim("V-dot <= 0")
    assert sign.accepted and isinstance(sign.certificate, ByCases)
    assert res.claim("V-dot < 0 away from the equilibrium").established is True


def test_saturated_positive_feedback_dominated_by_damping():
    # x1' = x2, x2' = -x1 - 2 x2 + sat(x2): V = x1^2 + x2^2, V-dot = 2 x2 (sat(x2) - 2 x2):
    # -2 x2^2 on |x2| <= 1, 2|x2| - 4 x2^2 <= -2 x2^2 beyond; on x2 = 0, x2' = -x1: LaSalle
    f = (x2, -x1 - 2 * x2 + saturate(x2, 1))
    vdot = lie(x1**2 + x2**2, f, (x1, x2))
    assert sp.expand(vdot.subs(x2, sp.Rational(1, 2)) + sp.Rational(1, 2)) == 0
    assert sp.expand(vdot.subs(x2, 1 + p) - (2 * (1 + p) - 4 * (1 + p) ** 2)) == 0
    assert sp.expand(vdot.subs(x2, -1 - p) - (2 * (1 + p) - 4 * (1 + p) ** 2)) == 0
    res = verify_lyapunov(_system("sat-feedback", (x1, x2), f), x1**2 + x2**2)
    assert res.proven and res.asymptotically_stable is True
    tree = res.claim("V-dot <= 0").certificate.tree
    assert isinstance(tree, CaseSplit)


def test_quadratic_damper_lasalle_through_abs():
    # Slotine & Li Sec. 3.4 with m = b = k = 1: x'' + x'|x'| + x = 0, V = (x^2 + v^2)/2,
    # V-dot = -|v|^3; on v = 0: v' = -x = 0. The zero set goes through |v| = 0 iff v = 0.
    v = sp.Symbol("v", real=True)
    f = (v, -v * sp.Abs(v) - x)
    V = (x**2 + v**2) / 2
    assert sp.expand(lie(V, f, (x, v)) + v**2 * sp.Abs(v)) == 0
    res = verify_lyapunov(_system("quadratic-damper", (x, v), f), V)
    assert res.proven and res.asymptotically_stable is True


def test_heaviside_gain_splits_into_three_pieces():
    # x' = -x - H(x) x: V-dot = -2x^2 (1 + H(x)) <= 0, with H(0) = 1/2 on the piece x = 0
    f = (-x - sp.Heaviside(x) * x,)
    res = verify_lyapunov(_system("heaviside-gain", (x,), f), x**2)
    assert res.proven and res.asymptotically_stable is True
    tree = res.claim("V-dot <= 0").certificate.tree
    assert tree.kind == "open" and len(tree.children) == 3


def test_the_zero_set_splits_on_max():
    # max(0, x) - 1 = 0: only x = 1 (on x <= 0 the piece is -1 != 0)
    e = sp.Max(0, x) - 1
    z = solve_zero_set([e], (x,), GLOBAL)
    assert z.complete and [b.solution for b in z.branches] == [{x: 1}]
    assert z.root.step.rule == "cases" and check_zero_set(z, [e])[:2] == (True, True)


# ---------------------------------------------------------------- where a split must not prove
def test_an_unstable_piece_is_refuted_not_proven():
    # x' = -x + (3/2)|x| = x/2 on x > 0: unstable; V-dot = x^2 > 0 there
    f = (-x + sp.Rational(3, 2) * sp.Abs(x),)
    vdot = lie(x**2, f, (x,))
    assert sp.expand(vdot.subs(x, p) - p**2) == 0
    res = verify_lyapunov(_system("abs-unstable", (x,), f), x**2)
    assert not res.proven and res.status == "refuted"
    assert res.counterexample is not None and res.counterexample.state["x"] > 0


def test_a_destabilizing_relay_is_refuted():
    # x' = -x + sign(x): V-dot = -2x^2 + 2|x| > 0 for 0 < |x| < 1
    f = (-x + sp.sign(x),)
    assert sp.expand(lie(x**2, f, (x,)).subs(x, sp.Rational(1, 2)) - sp.Rational(1, 2)) == 0
    res = verify_lyapunov(_system("relay", (x,), f), x**2)
    assert not res.proven and res.status == "refuted"


def test_no_split_certificate_exists_for_a_false_sign():
    # x (max(0, x) - x/2) is x^2/2 > 0 on x > 0: no piece tree can sign it <= 0
    from flatctl.verify._piecewise import case_split
    from flatctl.verify._certificates import TermSplit
    from flatctl.verify._sign_search import find_fact_with_sign

    def split(e, d):
        fact = find_fact_with_sign(e, Sign.NONPOSITIVE, d)
        return None if fact is None else TermSplit(e, (e,), (fact,), Sign.NONPOSITIVE)
    assert case_split(x * (sp.Max(0, x) - x / 2), GLOBAL, split) is None


# ---------------------------------------------------------------- tampered certificates
def _leaky():
    f = (-x + sp.Max(0, x) / 2,)
    res = verify_lyapunov(_system("leaky", (x,), f), x**2)
    cert = res.claim("V-dot <= 0").certificate
    assert isinstance(cert, ByCases) and isinstance(cert.tree, CaseSplit)
    return cert, lie(x**2, f, (x,))


def test_the_untampered_split_is_accepted():
    cert, vdot = _leaky()
    assert check_cases(cert, GLOBAL, vdot, Sign.NONPOSITIVE)[0]


def test_a_split_with_a_piece_left_out_is_refused():
    cert, vdot = _leaky()
    tree = dataclasses.replace(cert.tree, children=cert.tree.children[:1])
    ok, why = check_cases(dataclasses.replace(cert, tree=tree), GLOBAL, vdot, Sign.NONPOSITIVE)
    assert not ok and "pieces" in why


def test_swapped_pieces_are_refused():
    cert, vdot = _leaky()
    tree = dataclasses.replace(cert.tree, children=cert.tree.children[::-1])
    assert not check_cases(dataclasses.replace(cert, tree=tree), GLOBAL, vdot,
                           Sign.NONPOSITIVE)[0]


def test_a_switch_that_decides_no_term_is_refused():
    cert, vdot = _leaky()
    tree = dataclasses.replace(cert.tree, switch=x - 1)
    ok, why = check_cases(dataclasses.replace(cert, tree=tree), GLOBAL, vdot, Sign.NONPOSITIVE)
    assert not ok and "decides no" in why


def test_a_wrong_kind_of_split_is_refused():
    cert, vdot = _leaky()
    tree = dataclasses.replace(cert.tree, kind="open")      # three pieces expected
    assert not check_cases(dataclasses.replace(cert, tree=tree), GLOBAL, vdot,
                           Sign.NONPOSITIVE)[0]


def test_a_split_of_another_expression_is_refused():
    cert, vdot = _leaky()
    assert not check_cases(cert, GLOBAL, vdot + x**2, Sign.NONPOSITIVE)[0]
    assert not check_cases(cert, GLOBAL, vdot, Sign.NONNEGATIVE)[0]


def test_a_cases_step_with_a_branch_left_out_is_refused():
    e = sp.Abs(x) - 1                    # zeros x = 1 (x >= 0) and x = -1 (x <= 0)
    z = solve_zero_set([e], (x,), GLOBAL)
    assert sorted(b.solution[x] for b in z.branches) == [-1, 1]
    assert check_zero_set(z, [e])[:2] == (True, True)
    cut = dataclasses.replace(z.root, children=z.root.children[:1])
    assert check_zero_set(dataclasses.replace(z, root=cut), [e])[0] is False
