"""Exact zero sets (flatctl.verify.solve_zero_set): real and complete, bounded by the
domain or local, families that keep free states, and incomplete where undecidable.
"""

import sympy as sp

from flatctl.verify import Domain, solve_zero_set

a, b, x, y = sp.symbols("a b x y", real=True)
GLOBAL = Domain({})


def _points(z):
    return sorted(tuple(sp.sstr(b.solution[s]) for s in z.unknowns) for b in z.branches
                  if not b.free)


def test_zero_sets_are_real_and_complete():
    z = solve_zero_set([x**2, x + y], (x, y), GLOBAL)
    assert z.complete and _points(z) == [("0", "0")]
    z = solve_zero_set([x**3 - 2 * x], (x,), GLOBAL)
    assert _points(z) == [("-sqrt(2)",), ("0",), ("sqrt(2)",)]
    z = solve_zero_set([x**2 + 1], (x,), GLOBAL)          # no real root: empty, not complex
    assert z.complete and z.branches == ()
    z = solve_zero_set([(x**2 - y)**2 + y**2], (x, y), GLOBAL)   # a sum of squares
    assert z.complete and _points(z) == [("0", "0")]


def test_periodic_zero_sets_are_bounded_by_the_domain_or_local():
    z = solve_zero_set([sp.sin(x), y], (x, y), Domain({x: (-7, 7)}))
    assert _points(z) == sorted([("-2*pi", "0"), ("-pi", "0"), ("0", "0"), ("pi", "0"),
                                 ("2*pi", "0")])
    z = solve_zero_set([1 - sp.cos(x), y], (x, y), GLOBAL)
    # the nearest roots are kept (witnesses), farther ones (|x| >= 4*pi) left out
    assert z.radius == 4 * sp.pi
    assert _points(z) == sorted([("-2*pi", "0"), ("0", "0"), ("2*pi", "0")])


def test_a_family_keeps_its_free_states():
    q1, p1, q2, p2 = sp.symbols("q1 p1 q2 p2", real=True)
    z = solve_zero_set([p1 - p2], (q1, p1, q2, p2), GLOBAL)
    (branch,) = z.branches
    assert branch.free == (q1, p1, q2) and branch.solution == {p2: p1}


def test_undecidable_equations_make_the_set_incomplete():
    z = solve_zero_set([x**2 * y + sp.sin(x * y) + y**3 - 1], (x, y), GLOBAL)
    assert not z.complete
