"""Sign facts: the search proposes them, the checker accepts only what the rule shows."""

import pytest
import sympy as sp

from flatctl.verify import Domain, Sign, SignFact, check_fact, find_fact

k = sp.Symbol("k", positive=True)
r = sp.Symbol("r", nonnegative=True)
a, b, x, y = sp.symbols("a b x y", real=True)
GLOBAL = Domain({})


@pytest.mark.parametrize("term, sign", [
    (-k * r**2 * sp.cos(a)**2, Sign.NONPOSITIVE),
    (-k * a**2, Sign.NONPOSITIVE),
    (k**2, Sign.POSITIVE),
    (-3 * k, Sign.NEGATIVE),
    (k * sp.exp(a), Sign.POSITIVE),
    (sp.Abs(a) * r, Sign.NONNEGATIVE),
    (-r**3, Sign.NONPOSITIVE),
    (1 - sp.cos(a), Sign.NONNEGATIVE),                  # cos-shift
    (2 + sp.sin(a), Sign.POSITIVE),                     # cos-shift, strict
    (a * sp.tanh(a), Sign.NONNEGATIVE),                 # odd sector
    (-k * a * sp.atan(a), Sign.NONPOSITIVE),            # sector times a negative gain
    (a * sp.Min(sp.Max(a, -k), k), Sign.NONNEGATIVE),   # sat(a, k) with k > 0
    (a**2 + 1, Sign.POSITIVE),                          # a sum of one sign
])
def test_found_facts_have_the_textbook_sign_and_are_accepted(term, sign):
    fact = find_fact(term, GLOBAL)
    assert fact is not None and fact.sign is sign
    assert check_fact(fact, GLOBAL)


@pytest.mark.parametrize("term", [a * b, -a**3, a * sp.sin(a), sp.cos(a), a - b])
def test_no_fact_where_the_sign_is_not_fixed_globally(term):
    assert find_fact(term, GLOBAL) is None


def test_sin_sector_holds_only_within_pi():
    inside, outside = Domain({a: (-3, 3)}), Domain({a: (-4, 4)})
    assert find_fact(a * sp.sin(a), inside).sign is Sign.NONNEGATIVE
    assert find_fact(a * sp.sin(a), outside) is None


def test_the_checker_refuses_what_the_rule_does_not_show():
    assert not check_fact(SignFact(a**3, Sign.NONNEGATIVE, "even-power"), GLOBAL)
    assert not check_fact(SignFact(-k, Sign.POSITIVE, "number"), GLOBAL)
    assert not check_fact(SignFact(a, Sign.POSITIVE, "assumption"), GLOBAL)
    assert not check_fact(SignFact(a * sp.sin(a), Sign.NONNEGATIVE, "odd-sector"), GLOBAL)
    lie = SignFact(-k * a**2, Sign.NONNEGATIVE, "product",
                   (SignFact(-k, Sign.NEGATIVE, "number"), SignFact(a**2, Sign.NONNEGATIVE,
                                                                    "even-power")))
    assert not check_fact(lie, GLOBAL)          # -k is not a number, and the sign is wrong
    assert not check_fact(SignFact(a, Sign.NONNEGATIVE, "no-such-rule"), GLOBAL)
