"""The safe expression parser (flatctl.symbolic.parse_expression, parse_relation): the
grammar and its precedence, exact numbers, the given symbols, sat/min/max, relations,
errors that give the one-based column, hostile text refused naming the token, and round
trips printed tree -> parsed tree (hypothesis).
"""

from __future__ import annotations

import pytest
import sympy as sp
from hypothesis import HealthCheck, assume, given, settings, strategies as st
from sympy.printing.str import StrPrinter

from flatctl.errors import ModelError
from flatctl.symbolic import (
    FUNCTIONS,
    MAX_EXPRESSION_LENGTH,
    MAX_NESTING,
    parse_expression,
    parse_relation,
    saturate,
)

X, Y, Z = sp.symbols("x y z", real=True)
SYMS = {"x": X, "y": Y, "z": Z}


def parse(text: str) -> sp.Expr:
    return parse_expression(text, SYMS)


@pytest.mark.parametrize("text, expected", [
    ("-x**2", -(X**2)),
    ("(-x)**2", X**2),
    ("2**3**2", sp.Integer(512)),
    ("(2**3)**2", sp.Integer(64)),
    ("2**-1", sp.Rational(1, 2)),
    ("-2**2", sp.Integer(-4)),
    ("x - y - z", X - Y - Z),
    ("x - (y - z)", X - Y + Z),
    ("x/y/z", X / (Y * Z)),
    ("x/(y/z)", X * Z / Y),
    ("--x", X),
    ("- - -x", -X),
    ("+-+x", -X),
    ("-x*y", -X * Y),
    ("x*-y", -X * Y),
    ("x**-y**2", X ** (-(Y**2))),
    ("((((x))))", X),
    ("((x + y) * (x - y))", (X + Y) * (X - Y)),
    ("1 + 2*3", sp.Integer(7)),
    ("(1 + 2)*3", sp.Integer(9)),
    ("2*x**2/4", X**2 / 2),
    ("atan2(y, x) - pi", sp.atan2(Y, X) - sp.pi),
    ("abs(x) + sign(y)", sp.Abs(X) + sp.sign(Y)),
    ("sqrt(x**2 + y**2)", sp.sqrt(X**2 + Y**2)),
    ("exp(log(z))*tanh(x)", Z * sp.tanh(X)),
    ("asin(x)+acos(y)+atan(z)+sinh(x)+cosh(y)+tan(z)",
     sp.asin(X) + sp.acos(Y) + sp.atan(Z) + sp.sinh(X) + sp.cosh(Y) + sp.tan(Z)),
    ("\tx\n + y ", X + Y),
])
def test_precedence_and_associativity(text, expected):
    got = parse(text)
    assert got == expected
    assert sp.simplify(got - expected) == 0


@pytest.mark.parametrize("text, expected", [
    ("0.5", sp.Rational(1, 2)),
    ("1e-3", sp.Rational(1, 1000)),
    ("1E+3", sp.Integer(1000)),
    ("2.", sp.Integer(2)),
    (".5", sp.Rational(1, 2)),
    ("2.5e-1", sp.Rational(1, 4)),
    ("0.1", sp.Rational(1, 10)),
    ("007", sp.Integer(7)),
    ("12345678901234567890", sp.Integer(12345678901234567890)),
])
def test_numbers_are_exact(text, expected):
    got = parse(text)
    assert got == expected and isinstance(got, sp.Rational)
    assert got == sp.Rational(text)


def test_numbers_keep_proofs_exact():
    assert parse("0.1 + 0.2 - 0.3") == 0  # exact, unlike floats
    assert parse("0.5*x - x/2") == 0


def test_symbols_are_the_given_objects():
    k = sp.Symbol("k", positive=True)
    got = parse_expression("sqrt(k**2)", {"k": k})
    assert got == k  # the assumption survives: no Abs


def test_nesting_up_to_the_limit_is_fine():
    assert parse("(" * MAX_NESTING + "x" + ")" * MAX_NESTING) == X
    assert parse("-" * MAX_NESTING + "x") == X
    # a call costs the parser the most stack per level
    assert parse("atan(" * MAX_NESTING + "x" + ")" * MAX_NESTING).func is sp.atan


HOSTILE = [
    ("__import__('os')", "'__import__'"),
    ("().__class__", "')'"),
    ("x.__class__", "'.'"),
    ("lambda: 1", "'lambda'"),
    ("open('x')", "'open'"),
    ('eval("1")', "'eval'"),
    ("exec", "'exec'"),
    ("x; y", "';'"),
    ("x if y else z", "'if'"),
    ("[x]", "'['"),
    ("{}", "'{'"),
    ("'str'", "string literal"),
    ("x @ y", "'@'"),
    ("x ^ 2", "'**'"),
    ("x // 2", "'//'"),
    ("x % 2", "'%'"),
    ("sin()", "got 0"),
    ("atan2(x)", "atan2 takes exactly 2 arguments, got 1"),
    ("sin(x, y)", "sin takes exactly 1 argument, got 2"),
    ("foo(x)", "'foo'"),
    ("undeclared_name", "'undeclared_name'"),
    ("\u0445", "U+0445"),             # Cyrillic small letter ha
    ("\uff58", "U+FF58"),             # fullwidth x
    ("\uff11 + x", "U+FF11"),         # fullwidth digit one
    ("x\u00a0+ y", "U+00A0"),         # no-break space
    ("1" * 100_000, "100000 characters"),
    ("x+" * 6000, "12000 characters"),
    ("", "empty"),
    ("   \t", "empty"),
    ("(x + y", "never closed"),
    ("sin(x", "never closed"),
    ("x + y)", "unmatched ')'"),
    ("sin x", "'sin' is used without a call"),
    ("sin", "'sin' is used without a call"),
    ("x y", "'y'"),
    ("2x", "'2x'"),
    ("2 (x)", "'('"),
    ("x(1)", "'x' is a symbol"),
    ("pi(1)", "'pi' is a symbol"),
    ("x +", "end of text"),
    ("*x", "'*'"),
    ("x, y", "','"),
    ("x = 1", "'='"),
    ("x == y", "'='"),
    ("1e999", "'1e999'"),
    ("1.2.3", "'1.2.3'"),
    ("1/0", "division by zero"),
    ("x/(y - y)", "division by zero"),
    ("log(0)", "infinity"),
    ("0**-1", "infinity"),
    ("sqrt(-1)", "non-real"),
    ("(-8)**(1/3)", "non-real"),
    ("asin(2)", "non-real"),
    ("1\uff11", "U+FF11"),          # an ASCII digit, then a fullwidth one
    ("1_000", "'1_000'"),
    ("2**10**10", "more than 10000 bits"),
    ("(2*x)**100000", "more than 10000 bits"),
    ("E", "exp(1)"),
    ("thta", "did you mean"),
    ("x\x00", "'\\x00'"),
    ("(" * (MAX_NESTING + 1) + "x" + ")" * (MAX_NESTING + 1), f"deeper than {MAX_NESTING}"),
    ("x**" * 200 + "x", f"deeper than {MAX_NESTING}"),
]


@pytest.mark.parametrize("text, token", HOSTILE, ids=[repr(t[:20]) for t, _ in HOSTILE])
def test_hostile_strings_are_refused_naming_the_token(text, token):
    symbols = {**SYMS, "theta": sp.Symbol("theta")}
    with pytest.raises(ModelError) as info:
        parse_expression(text, symbols, where="model.toml: [dynamics].x")
    msg = str(info.value)
    assert msg.startswith("model.toml: [dynamics].x: ")
    assert token in msg
    assert "Fix:" in msg


@pytest.mark.parametrize("text, column", [
    ("x ^ 2", 3), ("x + foo(y)", 5), ("x + y)", 6), ("sin(x, y) + 1", 1), ("x + \u0445", 5),
])
def test_errors_give_the_one_based_column(text, column):
    with pytest.raises(ModelError, match=rf"at column {column}\b"):
        parse(text)


def test_multiline_text_gives_line_and_column():
    with pytest.raises(ModelError, match=r"'\^' at line 2, column 3"):
        parse("x +\ny ^ 2")


def test_length_limit_is_inclusive():
    text = "x" + "+x" * ((MAX_EXPRESSION_LENGTH - 1) // 2)
    assert len(text) <= MAX_EXPRESSION_LENGTH
    assert parse(text) == (len(text) // 2 + 1) * X


def test_non_string_and_bad_symbol_tables_are_refused():
    with pytest.raises(ModelError, match="must be a string; got int"):
        parse_expression(3, SYMS)
    with pytest.raises(ModelError, match="'sin'"):
        parse_expression("x", {"sin": X})
    with pytest.raises(ModelError, match="'x'"):
        parse_expression("x", {"x": "x"})


PREC = {"add": 1, "sub": 1, "mul": 2, "div": 2, "neg": 3, "pow": 4, "atom": 5}
UNARY_FUNCS = sorted(n for n, (_, arity) in FUNCTIONS.items() if arity == 1)


def _leaf():
    numbers = st.one_of(
        st.integers(0, 12).map(lambda n: (str(n), sp.Integer(n))),
        st.sampled_from([("0.5", sp.Rational(1, 2)), ("2.5e-1", sp.Rational(1, 4)),
                         (".75", sp.Rational(3, 4)), ("3.", sp.Integer(3))]),
    )
    names = st.sampled_from([("x", X), ("y", Y), ("z", Z), ("pi", sp.pi)])
    return st.one_of(numbers, names).map(lambda t: ("atom", t[0], t[1]))


def _node(children):
    binary = st.tuples(st.sampled_from(["add", "sub", "mul", "div"]), children, children)
    power = st.tuples(st.just("pow"), children,
                      st.sampled_from([0, 1, 2, 3, -1, -2]).map(
                          lambda n: ("atom", str(n), sp.Integer(n)) if n >= 0 else
                          ("neg", ("atom", str(-n), sp.Integer(-n)))))
    neg = st.tuples(st.just("neg"), children)
    call1 = st.tuples(st.just("call"), st.sampled_from(UNARY_FUNCS), children)
    call2 = st.tuples(st.just("call"), st.just("atan2"), children, children)
    return st.one_of(binary, power, neg, call1, call2)


TREES = st.recursive(_leaf(), _node, max_leaves=12)


def build(tree) -> sp.Expr:
    """The expression built with sympy operators directly."""
    kind = tree[0]
    if kind == "atom":
        return tree[2]
    if kind == "neg":
        return -build(tree[1])
    if kind == "call":
        return FUNCTIONS[tree[1]][0](*[build(t) for t in tree[2:]])
    a, b = build(tree[1]), build(tree[2])
    return {"add": a + b, "sub": a - b, "mul": a * b, "div": a / b, "pow": a**b}[kind]


def show(tree) -> str:
    """A printer that uses the fewest parentheses the grammar allows."""
    kind = tree[0]
    if kind in ("atom", "call"):
        return tree[1] if kind == "atom" else f"{tree[1]}({', '.join(map(show, tree[2:]))})"
    if kind == "neg":
        inner = tree[1]
        return "-" + wrap(inner, PREC[inner[0] if inner[0] != "call" else "atom"] < 3)
    left, right = tree[1], tree[2]
    lp, rp = (PREC.get(t[0], 5) for t in (left, right))
    op = {"add": " + ", "sub": " - ", "mul": "*", "div": "/", "pow": "**"}[kind]
    if kind == "pow":  # right-associative; the exponent may carry a sign
        return wrap(left, lp <= 4) + op + wrap(right, rp < 3)
    p = PREC[kind]
    return wrap(left, lp < p) + op + wrap(right, rp <= p)


def wrap(tree, needed: bool) -> str:
    return f"({show(tree)})" if needed else show(tree)


@settings(max_examples=100, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow])
@given(TREES)
def test_printed_trees_parse_back_identically(tree):
    try:
        built = build(tree)
    except (ZeroDivisionError, ValueError, TypeError):
        # sympy itself refuses some trees, e.g. atan2(0, 0/0) raises "Invalid NaN comparison"
        assume(False)
    assume(not built.has(sp.zoo, sp.oo, sp.nan, sp.I))
    text = show(tree)
    try:
        parsed = parse(text)
    except ModelError as exc:  # intermediate division by zero, e.g. (x - x)**-1
        assume("infinity" not in str(exc) and "division by zero" not in str(exc)
               and "non-real" not in str(exc))
        raise
    assert parsed == built, text


K = sp.Symbol("k", positive=True)
N = sp.Symbol("n", nonnegative=True)
LANG_SYMS = {"x": X, "y": Y, "k": K, "n": N}
PARAMS = ("k", "n")


def rel(text: str) -> sp.Relational:
    return parse_relation(text, LANG_SYMS, where="demo", parameters=PARAMS)


def expr(text: str) -> sp.Expr:
    return parse_expression(text, LANG_SYMS, where="demo", parameters=PARAMS)


def test_function_table_arities():
    assert FUNCTIONS["sin"][1] == 1 and FUNCTIONS["atan2"][1] == 2
    assert FUNCTIONS["sat"][1] == (1, 2)
    assert FUNCTIONS["min"] == (sp.Min, (2, None)) and FUNCTIONS["max"] == (sp.Max, (2, None))


@pytest.mark.parametrize("text, expected", [
    ("sat(x, 2)", saturate(X, 2)),
    ("sat(x, 2)", sp.Min(sp.Max(X, -2), 2)),
    ("sat(x)", sp.Min(sp.Max(X, -1), 1)),
    ("sat(x, k)", sp.Min(sp.Max(X, -K), K)),
    ("sat(x, 2*k + 1)", sp.Min(sp.Max(X, -2 * K - 1), 2 * K + 1)),
    ("sat(x, 0.5)", sp.Min(sp.Max(X, -sp.Rational(1, 2)), sp.Rational(1, 2))),
    ("sat(x, pi)", sp.Min(sp.Max(X, -sp.pi), sp.pi)),
    ("sat(3)", sp.Integer(1)),
    ("sat(-0.25, 0.5)", -sp.Rational(1, 4)),
    ("sat(sat(x, 3), 2)", saturate(saturate(X, 3), 2)),
    ("min(x, y)", sp.Min(X, Y)),
    ("max(x, y, 0)", sp.Max(X, Y, 0)),
    ("min(1, 2, 0.5)", sp.Rational(1, 2)),
    ("max(x, -x) - abs(x)", sp.Max(X, -X) - sp.Abs(X)),
    ("2*min(x**2, y) + max(sin(x), cos(y))", 2 * sp.Min(X**2, Y) + sp.Max(sp.sin(X), sp.cos(Y))),
])
def test_sat_min_max_build_the_exact_sympy_objects(text, expected):
    assert expr(text) == expected


@pytest.mark.parametrize("text, token, problem", [
    ("sat(x, -1)", "'-1' at column 8", "must be positive"),
    ("sat(x, 0)", "'0' at column 8", "must be positive"),
    ("sat(x, y)", "'y' at column 8", "not a parameter"),
    ("sat(x, x)", "'x' at column 8", "not a parameter"),
    ("sat(x, n)", "'n' at column 8", "sign is not known"),
    ("sat(x, k - 1)", "'k - 1' at column 8", "sign is not known"),
    ("sat(x, 1, 2)", "'sat' at column 1", "sat takes 1 or 2 arguments, got 3"),
    ("sat()", "'sat' at column 1", "got 0"),
    ("min(x)", "'min' at column 1", "min takes at least 2 arguments, got 1"),
    ("max()", "'max' at column 1", "max takes at least 2 arguments, got 0"),
    ("min", "'min' at column 1", "without a call"),
    ("x + max y", "'max' at column 5", "without a call"),
])
def test_bad_sat_min_max_name_the_token(text, token, problem):
    with pytest.raises(ModelError) as info:
        expr(text)
    msg = str(info.value)
    assert msg.startswith("demo: ") and token in msg and problem in msg and "Fix:" in msg, msg


def test_sat_limit_parameter_must_be_declared_a_parameter():
    with pytest.raises(ModelError, match="'k' at column 8"):
        parse_expression("sat(x, k)", LANG_SYMS)  # k is positive but not listed as a parameter


@pytest.mark.parametrize("text, expected", [
    ("x < 1", sp.StrictLessThan(X, 1)),
    ("x <= 1", sp.LessThan(X, 1)),
    ("x > -1", sp.StrictGreaterThan(X, -1)),
    ("x >= y", sp.GreaterThan(X, Y)),
    ("x**2 + y**2 <= 4*k", sp.LessThan(X**2 + Y**2, 4 * K)),
    ("1 < x", sp.StrictLessThan(1, X)),
    ("0.1*x<=sat(y)", sp.LessThan(X / 10, saturate(Y, 1))),
    ("-x >= -(y - 1)", sp.GreaterThan(-X, 1 - Y)),
    ("min(x, y) > max(x, y) - 1", sp.StrictGreaterThan(sp.Min(X, Y), sp.Max(X, Y) - 1)),
])
def test_relations_parse_exactly(text, expected):
    got = rel(text)
    assert isinstance(got, sp.core.relational.Relational)
    assert type(got) is type(expected)
    assert (got.lhs, got.rhs) == (expected.lhs, expected.rhs)


def test_relations_stay_unevaluated():
    assert rel("k > 0") == sp.StrictGreaterThan(K, 0, evaluate=False)  # not folded to True
    assert rel("x**2 >= 0").rhs == 0
    assert str(rel("k > 0")) == "k > 0"


RELATION_REFUSALS = [
    ("x", "end of text at column 2", "needs a comparison operator"),
    ("x + 1", "end of text at column 6", "needs a comparison operator"),
    ("x == 1", "'==' at column 3", "equality"),
    ("x != 1", "'!=' at column 3", "is not accepted"),
    ("x = 1", "'=' at column 3", "not a comparison"),
    ("x =< 1", "'=<' at column 3", "not a comparison"),
    ("x => 1", "'=>' at column 3", "not a comparison"),
    ("x < y < 1", "'<' at column 7", "chained"),
    ("0 <= x <= 1", "'<=' at column 8", "chained"),
    ("x < 1 > y", "'>' at column 7", "chained"),
    ("(x < 1)", "'<' at column 4", "inside parentheses"),
    ("sin(x < 1) > 0", "'<' at column 7", "inside parentheses"),
    ("x < 1, y > 2", "',' at column 6", "','"),
    ("< x", "'<' at column 1", "operand is missing"),
    ("x <", "end of text at column 4", "ends early"),
    ("x <> 1", "'>' at column 4", "operand is missing"),
    ("1 < 2", "'<' at column 3", "constants only"),
    ("pi > 3", "'>' at column 4", "constants only"),
    ("q < 1", "'q' at column 1", "unknown name"),
    ("x < 1 or y > 2", "'or' at column 7", "keywords"),
    ("x ^ 2 < 1", "'^' at column 3", "not a power"),
    ("x < 1/0", "'/' at column 6", "division by zero"),
    ("", "empty", "relation is empty"),
]


@pytest.mark.parametrize("text, token, problem", RELATION_REFUSALS,
                         ids=[t for t, _, _ in RELATION_REFUSALS])
def test_bad_relations_name_token_and_column(text, token, problem):
    with pytest.raises(ModelError) as info:
        rel(text)
    msg = str(info.value)
    assert msg.startswith("demo: ") and token in msg and problem in msg and "Fix:" in msg, msg


def test_relation_refused_names_and_non_strings():
    with pytest.raises(ModelError, match="'y' is an input: 'y' at column 5"):
        parse_relation("x < y", {"x": X}, where="demo", refused={"y": "'y' is an input"})
    with pytest.raises(ModelError, match="a relation must be a string; got int"):
        parse_relation(3, LANG_SYMS, where="demo")
    with pytest.raises(ModelError, match="a comparison is not allowed in an expression"):
        parse_expression("x < 1", LANG_SYMS)


class LanguagePrinter(StrPrinter):
    """sympy's str(), with the model-file spelling of the four heads it prints otherwise."""

    def _print_Min(self, e):
        return f"min({', '.join(self._print(a) for a in e.args)})"

    def _print_Max(self, e):
        return f"max({', '.join(self._print(a) for a in e.args)})"

    def _print_Abs(self, e):
        return f"abs({self._print(e.args[0])})"

    def _print_Exp1(self, e):
        return "exp(1)"


UNARY = sorted(n for n, (_, arity) in FUNCTIONS.items() if arity == 1)
LEAVES = st.sampled_from(["x", "y", "k", "n", "2", "0.5", "3/4", "pi", "1e-3"])


def _texts(children):
    return st.one_of(
        st.tuples(children, st.sampled_from([" + ", " - ", "*", "/"]), children)
        .map(lambda t: f"({t[0]}{t[1]}{t[2]})"),
        st.tuples(children, st.sampled_from(["2", "3", "-1", "(1/2)"]))
        .map(lambda t: f"({t[0]})**{t[1]}"),
        children.map(lambda c: f"-{c}"),
        st.tuples(st.sampled_from(UNARY), children).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(children, st.sampled_from(["", ", k", ", 2", ", 0.5*k + 1"]))
        .map(lambda t: f"sat({t[0]}{t[1]})"),
        st.tuples(st.sampled_from(["min", "max"]), st.lists(children, min_size=2, max_size=3))
        .map(lambda t: f"{t[0]}({', '.join(t[1])})"),
        st.tuples(children, children).map(lambda t: f"atan2({t[0]}, {t[1]})"),
    )


SIDES = st.recursive(LEAVES, _texts, max_leaves=6)
RELATION_TEXTS = st.tuples(SIDES, st.sampled_from(["<", "<=", ">", ">="]), SIDES)


@settings(max_examples=200, deadline=None, database=None,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(RELATION_TEXTS)
def test_printed_relations_parse_back_identically(parts):
    text = " ".join(parts)
    try:
        first = rel(text)
    except ModelError as exc:  # a random text may divide by zero or leave the reals
        assume(not any(s in str(exc) for s in ("infinity", "division by zero", "non-real",
                                                "constants only", "sympy cannot build")))
        raise
    printed = LanguagePrinter().doprint(first)
    again = rel(printed)
    assert type(again) is type(first), (text, printed)
    # The same sympy objects, except where sympy distributes a sign over a sum on reading:
    # -(x + y)/x prints as it reads, yet reads as (-x - y)/x. expand() settles that.
    assert again == first or all(sp.expand(a) == sp.expand(b) for a, b in
                                 zip(again.args, first.args)), (text, printed)
