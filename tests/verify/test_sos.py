"""Sum-of-squares certificates: search (CVXPY + Clarabel) and the exact checker.

Every certificate found is re-verified here a third time, independently of both the search
and the checker: the identity with ``sympy.expand`` and the Gram matrices with sympy's exact
PSD test (Cholesky with complete pivoting) and the exact real roots of their characteristic
polynomials.
"""

from __future__ import annotations

import ast
import dataclasses
import json
import subprocess
import sys
import time
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
import sympy as sp

from flatctl.errors import ModelError
from flatctl.verify._gram import (
    GramBlock,
    SOSCertificate,
    check_sos,
    ldl_psd,
    poly_from_expr,
    zero_generators,
)
from flatctl.verify._sos import find_sos, max_sublevel, sublevel_certificate

x, y = sp.symbols("x y", real=True)
x1, x2 = sp.symbols("x1 x2", real=True)
k = sp.Symbol("k", real=True)

#: Drake's published level for the time-reversed Van der Pol oscillator with V from the
#: Lyapunov equation A^T P + P A = -I of the linearization: rho = 2.29 (the figure the
#: verifier's design quotes; Drake's region-of-attraction example, also in R. Tedrake,
#: "Underactuated Robotics", chapter "Lyapunov Analysis"). The goal is to be within 10 % of
#: it. The exact supremum for this V (smallest V on {Vdot = 0, x != 0}) is about 2.3045;
#: the test computes an upper bound of it independently (_vdp_level_upper_bound).
DRAKE_VDP_RHO = 2.29
VDP_GOAL = 2.06  # 0.9 * DRAKE_VDP_RHO = 2.061, the design's stated figure

#: Rejection sampling of the Van der Pol check: number of accepted points and seed.
N_SAMPLES = 20_000
SEED = 20240611

#: The design's time goal for one certificate of <= 4 variables of degree <= 4 (seconds).
TIME_GOAL = 2.0


def _rat(f: Fraction) -> sp.Rational:
    return sp.Rational(f.numerator, f.denominator)


def _sympy_gram(block: GramBlock) -> sp.Matrix:
    return sp.Matrix([[_rat(v) for v in row] for row in block.gram])


def assert_identity_by_sympy(cert: SOSCertificate) -> None:
    lhs = cert.target - _rat(cert.margin) * sum(
        ((s - _rat(c)) ** 2 for s, c in zip(cert.strict, cert.center)), sp.Integer(0))
    rhs = sp.Integer(0)
    for b in cert.blocks:
        z = sp.Matrix(b.basis)
        rhs += b.multiplier * (z.T * _sympy_gram(b) * z)[0, 0]
    assert sp.expand(lhs - rhs) == 0


def assert_psd_by_sympy(cert: SOSCertificate) -> None:
    lam = sp.Symbol("lam")
    for b in cert.blocks:
        M = _sympy_gram(b)
        assert M == M.T
        assert M.is_positive_semidefinite
        if M.rows <= 9:  # exact eigenvalues (real roots of the characteristic polynomial)
            roots = sp.real_roots(sp.Poly(M.charpoly(lam).as_expr(), lam))
            assert len(roots) == M.rows  # symmetric: all eigenvalues real
            assert all(r >= 0 for r in roots)


def assert_certified(cert: SOSCertificate | None) -> SOSCertificate:
    assert cert is not None
    ok, why = check_sos(cert)
    assert ok, why
    assert_identity_by_sympy(cert)
    assert_psd_by_sympy(cert)
    return cert


SOS_CASES = {
    "x^4 + 2x^2y^2 + y^4": (x**4 + 2 * x**2 * y**2 + y**4, (x, y)),
    "(x1^2 - x2)^2 + x2^2": ((x1**2 - x2) ** 2 + x2**2, (x1, x2)),
    # Parrilo's thesis example: SOS although it is not obviously so
    "2x^4 + 2x^3y - x^2y^2 + 5y^4": (2 * x**4 + 2 * x**3 * y - x**2 * y**2 + 5 * y**4, (x, y)),
    # zeros away from the origin: the Gram matrix is singular (rank 1)
    "(x^2 - 1)^2": ((x**2 - 1) ** 2, (x,)),
    "(x - y)^2 (rank one, a line of zeros)": ((x - y) ** 2, (x, y)),
}


@pytest.mark.parametrize("name", list(SOS_CASES))
def test_known_sos_are_certified(name):
    target, variables = SOS_CASES[name]
    cert = assert_certified(find_sos(target, variables))
    assert cert.target == target
    assert cert.margin == 0
    assert all(b.multiplier == 1 for b in cert.blocks)


def test_parrilo_example_uses_the_newton_basis():
    target, variables = SOS_CASES["2x^4 + 2x^3y - x^2y^2 + 5y^4"]
    cert = find_sos(target, variables)
    assert cert.blocks[0].basis == (x**2, x * y, y**2)


def test_four_variables_degree_four_within_the_time_goal():
    a, b, c, d = sp.symbols("a b c d", real=True)
    target = ((a**2 - b * c + d) ** 2 + (a * b + c**2 - 1) ** 2 + (b - d**2 + a * c) ** 2
              + (a + b + c + d) ** 2)
    find_sos(x**2, (x,))  # import the solver outside the timing
    t0 = time.perf_counter()
    cert = find_sos(target, (a, b, c, d))
    elapsed = time.perf_counter() - t0
    assert check_sos(cert)[0]
    assert_identity_by_sympy(cert)
    assert elapsed <= TIME_GOAL


def test_auto_margin_is_strict_and_shifted_center_keeps_monomials():
    target = (x - 1) ** 2 + 2 * (y + 2) ** 2 + (x - 1) ** 4
    cert = assert_certified(find_sos(target, (x, y), strict=(x, y), center=(1, -2)))
    assert 0 < cert.margin <= 1  # the largest margin is 1 (the x-direction)
    assert cert.center == (Fraction(1), Fraction(-2))
    for b in cert.blocks:
        for z in b.basis:
            p = sp.Poly(z, x, y)
            assert p.is_monomial and p.LC() == 1
    # no margin can exceed the true one: at (1 + h, -2), target - m h^2 = h^2 + h^4 - m h^2
    assert find_sos(target, (x, y), strict=(x, y), center=(1, -2), margin=Fraction(11, 10)) \
        is None


def test_fixed_margin():
    target = x**2 + y**2 + x**4
    cert = assert_certified(find_sos(target, (x, y), strict=(x, y), margin=Fraction(1, 2)))
    assert cert.margin == Fraction(1, 2)


def test_zero_generators_vanish_exactly_on_the_zero_set():
    cert = find_sos((x - y) ** 2, (x, y))
    gens = zero_generators(cert)
    assert gens
    t = sp.Symbol("t")
    for g in gens:
        assert sp.expand(g.subs({x: t, y: t})) == 0
    # target = sum d_i g_i^2 exactly
    _, _, _, D = ldl_psd(cert.blocks[0].gram)
    d = [di for di in D if di > 0]
    assert sp.expand(sum(_rat(di) * g**2 for di, g in zip(d, gens)) - (x - y) ** 2) == 0

    cert = find_sos(SOS_CASES["(x1^2 - x2)^2 + x2^2"][0], (x1, x2))
    gens = zero_generators(cert)
    # the only common zero is the origin
    assert sp.solve(list(gens), [x1, x2], dict=True) == [{x1: 0, x2: 0}]


def _replace_gram(cert: SOSCertificate, block: int, gram) -> SOSCertificate:
    blocks = list(cert.blocks)
    blocks[block] = dataclasses.replace(blocks[block],
                                        gram=tuple(tuple(r) for r in gram))
    return dataclasses.replace(cert, blocks=tuple(blocks))


def test_tampered_entry_is_rejected():
    target, variables = SOS_CASES["2x^4 + 2x^3y - x^2y^2 + 5y^4"]
    cert = find_sos(target, variables)
    assert check_sos(cert)[0]
    G = [list(r) for r in cert.blocks[0].gram]
    eps = Fraction(1, 10**6)
    G[0][1] += eps
    G[1][0] += eps
    ok, why = check_sos(_replace_gram(cert, 0, G))
    assert not ok and "identity fails" in why
    G[1][0] -= eps  # now not symmetric
    ok, why = check_sos(_replace_gram(cert, 0, G))
    assert not ok and "symmetric" in why
    G = [list(r) for r in cert.blocks[0].gram]
    G[2][2] -= eps  # a diagonal entry: the identity (coefficient of y^4) fails
    assert not check_sos(_replace_gram(cert, 0, G))[0]


def test_non_psd_gram_with_a_true_identity_is_rejected():
    one = sp.Integer(1)
    F = Fraction
    # x^4 + y^4 = z^T G z with z = (x^2, xy, y^2), G indefinite (eigenvalue -2)
    G = ((F(1), F(0), F(1)), (F(0), F(-2), F(0)), (F(1), F(0), F(1)))
    cert = SOSCertificate(x**4 + y**4, (x, y), (GramBlock(one, (x**2, x * y, y**2), G),),
                          F(0), (), ())
    assert_identity_by_sympy(cert)  # the identity itself is true
    ok, why = check_sos(cert)
    assert not ok and "not PSD" in why
    # 2xy = (x, y) [[0, 1], [1, 0]] (x, y)^T: a zero pivot with a nonzero column
    cert = SOSCertificate(2 * x * y, (x, y),
                          (GramBlock(one, (x, y), ((F(0), F(1)), (F(1), F(0)))),), F(0), (), ())
    assert_identity_by_sympy(cert)
    ok, why = check_sos(cert)
    assert not ok and "zero" in why


def test_malformed_certificates_are_rejected_not_raised():
    cert = find_sos(x**2 + y**2, (x, y), margin=0)
    assert check_sos(cert)[0]
    bad = [
        dataclasses.replace(cert, margin=Fraction(-1)),
        dataclasses.replace(cert, margin=0.0),
        dataclasses.replace(cert, target=x**2 + y**2 + k),  # k is not a variable
        dataclasses.replace(cert, target=sp.sin(x)),
        dataclasses.replace(cert, strict=(x,), center=()),
        _replace_gram(cert, 0, [[0.5, 0.0], [0.0, 0.5]]),  # floats are not exact entries
        _replace_gram(cert, 0, [[Fraction(1)]]),  # wrong shape
        dataclasses.replace(cert, blocks=(dataclasses.replace(cert.blocks[0],
                                                              multiplier=sp.Integer(2)),)),
    ]
    for b in bad:
        ok, why = check_sos(b)
        assert not ok and why


def test_ldl_agrees_with_sympy_on_random_rational_matrices():
    rng = np.random.default_rng(SEED)
    for _ in range(60):
        n = int(rng.integers(1, 6))
        r = int(rng.integers(0, n + 1))
        B = rng.integers(-3, 4, size=(n, r))
        M = B @ B.T  # PSD of rank <= r
        if rng.random() < 0.5:  # perturb one entry symmetric: usually indefinite
            i, j = rng.integers(0, n, size=2)
            M[i, j] += 1
            M[j, i] += 1 if i != j else 0
        G = [[Fraction(int(v)) for v in row] for row in M]
        ok, _, L, D = ldl_psd(G)
        assert ok == sp.Matrix(M.tolist()).is_positive_semidefinite
        if ok:
            Ls, Ds = sp.Matrix(L), sp.diag(*D)
            assert Ls * Ds * Ls.T == sp.Matrix(M.tolist())


def test_motzkin_nonnegative_but_not_sos_gives_none():
    motzkin = x**4 * y**2 + x**2 * y**4 - 3 * x**2 * y**2 + 1
    assert find_sos(motzkin, (x, y)) is None


@pytest.mark.parametrize("target", [x**2 - 1, x**3, -x**2 - y**2, x * y])
def test_polynomials_negative_somewhere_give_none(target):
    assert find_sos(target, (x, y)) is None


@pytest.fixture(scope="module")
def vdp():
    """Reverse-time Van der Pol; V = x^T P x with A^T P + P A = -I solved exactly."""
    f = sp.Matrix([-x2, x1 + (x1**2 - 1) * x2])
    X = sp.Matrix([x1, x2])
    A = f.jacobian(X).subs({x1: 0, x2: 0})
    p11, p12, p22 = sp.symbols("p11 p12 p22")
    P = sp.Matrix([[p11, p12], [p12, p22]])
    P = P.subs(sp.solve(list(A.T * P + P * A + sp.eye(2)), [p11, p12, p22], dict=True)[0])
    assert (A.T * P + P * A + sp.eye(2)).is_zero_matrix
    assert all(v.is_Rational for v in P)
    V = sp.expand((X.T * P * X)[0, 0])
    vdot = sp.expand((sp.Matrix([V]).jacobian(X) * f)[0, 0])
    return V, vdot, P


def _vdp_level_upper_bound(V, vdot) -> float:
    """min V over sampled points of {Vdot = 0, x != 0}: no valid c can reach it."""
    th = np.linspace(0.0, np.pi, 200_001)
    c, s = np.cos(th), np.sin(th)
    q2 = sp.lambdify((x1, x2), sum(t for t in sp.Add.make_args(vdot)
                                    if sp.Poly(t, x1, x2).total_degree() == 2))
    q4 = sp.lambdify((x1, x2), sum(t for t in sp.Add.make_args(vdot)
                                    if sp.Poly(t, x1, x2).total_degree() == 4))
    a, b = q2(c, s), q4(c, s)  # Vdot(r u) = r^2 a + r^4 b
    mask = (a < 0) & (b > 0)
    r2 = -a[mask] / b[mask]
    return float(np.min(sp.lambdify((x1, x2), V)(c[mask], s[mask]) * r2))


def test_van_der_pol_region_of_attraction(vdp):
    V, vdot, P = vdp
    res = max_sublevel(-vdot, V, (x1, x2), {x1: 0, x2: 0})
    assert res is not None
    c, cert = res
    assert isinstance(c, Fraction)
    assert float(c) >= VDP_GOAL, f"c = {float(c)}, Drake: {DRAKE_VDP_RHO}"
    assert float(c) < _vdp_level_upper_bound(V, vdot)  # below the true supremum (~2.3045)
    assert_certified(cert)
    assert cert.margin > 0 and cert.strict == (x1, x2)
    assert cert.target == -vdot
    assert {sp.expand(b.multiplier) for b in cert.blocks} <= {1, sp.expand(_rat(c) - V)}

    # independently: Vdot < 0 on {V <= c} except the origin (rejection sampling on a box)
    lam_min = min(float(v) for v in P.eigenvals())
    half = float(np.sqrt(float(c) / lam_min)) * 1.001
    rng = np.random.default_rng(SEED)
    Vf = sp.lambdify((x1, x2), V, "numpy")
    Vdf = sp.lambdify((x1, x2), vdot, "numpy")
    pts = np.empty((0, 2))
    while len(pts) < N_SAMPLES:
        cand = rng.uniform(-half, half, size=(4 * N_SAMPLES, 2))
        pts = np.vstack([pts, cand[Vf(cand[:, 0], cand[:, 1]) <= float(c)]])
    pts = pts[:N_SAMPLES]
    assert len(pts) == N_SAMPLES
    vals = Vdf(pts[:, 0], pts[:, 1])
    away = np.hypot(pts[:, 0], pts[:, 1]) > 0
    assert np.all(vals[away] < 0)


def test_van_der_pol_level_above_the_supremum_is_not_certified(vdp):
    V, vdot, _ = vdp
    assert sublevel_certificate(-vdot, V, (x1, x2), {x1: 0, x2: 0}, 3) is None
    cert = sublevel_certificate(-vdot, V, (x1, x2), {x1: 0, x2: 0}, 2)
    assert_certified(cert)


def test_parameter_constraint_multiplier_certifies():
    # V-dot = -k x^2 with k >= 0: -V-dot = k * x^2 is a multiple of the constraint k
    cert = assert_certified(find_sos(k * x**2, (x, k), constraints=(k,)))
    assert any(b.multiplier == k for b in cert.blocks)
    assert {b.multiplier for b in cert.blocks} <= {1, k}
    # the same with the relation form of the assumption
    assert_certified(find_sos(k * x**2, (x, k), constraints=(sp.Ge(k, 0),)))
    # without the assumption it is false (k < 0), and nothing is certified
    assert find_sos(k * x**2, (x, k)) is None


def test_parameter_in_a_sublevel_certificate():
    # x' = -k x + x^3 with k >= 1, V = x^2: -Vdot = 2k x^2 - 2x^4 < 0 ... on {x^2 <= c}, c < 1
    neg_vdot = 2 * k * x**2 - 2 * x**4
    cert = assert_certified(sublevel_certificate(neg_vdot, x**2, (x, k), {x: 0},
                                                 Fraction(1, 2), constraints=(k - 1,)))
    assert cert.strict == (x,) and cert.margin > 0
    assert sublevel_certificate(neg_vdot, x**2, (x, k), {x: 0}, Fraction(1, 2)) is None


@pytest.mark.parametrize("bad, word", [
    (sp.sin(x) + x**2, "sin"),
    (x**2 + y, "y"),
    (sp.Float(0.5) * x**2, "0.5"),
    (1 / x, "1/x"),
    (sp.sqrt(2) * x**2, "sqrt(2)"),
])
def test_non_polynomial_targets_raise_model_error_naming_them(bad, word):
    with pytest.raises(ModelError, match=word.replace("(", r"\(").replace(")", r"\)")):
        find_sos(bad, (x,))


def test_bad_arguments():
    with pytest.raises(ModelError):
        find_sos(x**2, (x,), margin=-1)
    with pytest.raises(ModelError):
        find_sos(x**2, (x,), strict=(y,))
    with pytest.raises(ModelError):
        find_sos(x**2, (x,), strict=(x,), center=(0.5,))
    with pytest.raises(ModelError):
        sublevel_certificate(x**2, sp.exp(x), (x,), {x: 0}, 1)
    with pytest.raises(ModelError):
        poly_from_expr(x**2 + k, (x,))


def test_deadline_in_the_past_returns_none(vdp):
    past = time.monotonic() - 1.0
    V, vdot, _ = vdp
    assert find_sos(x**2 + y**2, (x, y), deadline=past) is None
    assert sublevel_certificate(-vdot, V, (x1, x2), {x1: 0, x2: 0}, 1, deadline=past) is None
    assert max_sublevel(-vdot, V, (x1, x2), {x1: 0, x2: 0}, deadline=past) is None


def test_certificate_json_repr_and_frozen():
    cert = find_sos(x**2 - x * y + y**2, (x, y), strict=(x, y))
    data = cert.to_json()
    json.dumps(data)  # plain data
    gram = data["blocks"][0]["gram"]
    assert all(isinstance(v, str) for row in gram for v in row)
    back = tuple(tuple(Fraction(v) for v in row) for row in gram)
    assert back == cert.blocks[0].gram
    assert Fraction(data["margin"]) == cert.margin > 0
    assert data["variables"] == ["x", "y"]
    text = repr(cert)
    assert text.startswith("SOSCertificate(") and len(text) < 200
    assert repr(cert.blocks[0]).startswith("GramBlock(")
    with pytest.raises(dataclasses.FrozenInstanceError):
        cert.margin = Fraction(0)
    F = Fraction
    assert GramBlock(sp.Integer(1), (x,), ((F(3, 7),),)).to_json()["gram"] == [["3/7"]]


def test_importing_the_modules_does_not_import_cvxpy():
    code = ("import sys, flatctl.verify._sos, flatctl.verify._gram; "
            "print('cvxpy' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False"


def test_checker_module_uses_exact_arithmetic_only():
    import flatctl.verify._gram as gram

    tree = ast.parse(Path(gram.__file__).read_text())
    imported = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            imported |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0:
            imported.add(node.module.split(".")[0])
    assert imported <= {"__future__", "collections", "dataclasses", "fractions", "sympy"}
    relative = {node.module for node in ast.walk(tree)
                if isinstance(node, ast.ImportFrom) and node.level > 0}
    assert relative <= {"errors"}  # nothing of the search side
