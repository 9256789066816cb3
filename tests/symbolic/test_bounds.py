"""Bounded parsing: hostile and fuzzed expressions and model files end quickly, in a sympy
expression (a ModelFile) or a ModelError naming where.

Three layers:

- the hostile inputs and their neighbours, each run in one child process with a timeout,
  so that a regression to a hang fails the test instead of stopping the suite (and the
  message names the input that hung);
- hypothesis fuzzing of the expression parser and of model files: a CI profile of
  ``CI_EXAMPLES`` examples per test that runs by default, and a thorough profile of
  ``THOROUGH_EXAMPLES`` marked ``thorough`` (its own CI step, fresh seeds); every example
  must end within ``DEADLINE_MS`` in an expression or a ModelError -- any other exception
  fails the test;
- the 20 000-state model file that took > 10 s when loading was quadratic, loaded under a
  generous hang guard (the measurement is ``benchmarks/bench_modelfile.py``).
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import pytest
import sympy as sp
from hypothesis import HealthCheck, given, settings, strategies as st

from flatctl.errors import ModelError
from flatctl.symbolic import (
    FUNCTIONS,
    MAX_ARGUMENTS,
    MAX_BITS,
    MAX_NESTING,
    MAX_POWER,
    ModelFile,
    loads_model,
    parse_expression,
)
from flatctl.symbolic._bounds import time_budget

#: Per-example deadline of the fuzz tests: parses take milliseconds; 2 s leaves room for
#: a loaded CI machine and still fails an input that makes sympy work without bound.
DEADLINE_MS = 2000
CI_EXAMPLES = 300
THOROUGH_EXAMPLES = 10_000
#: One hostile input must end within this (a hang guard, not a speed goal).
HANG_GUARD_SECONDS = 5.0
#: The whole child process of hostile inputs (start-up and imports included).
CHILD_TIMEOUT_SECONDS = 180

X, Y = sp.symbols("x y", real=True)
K = sp.Symbol("k", positive=True)
SYMBOLS = {"x": X, "y": Y, "k": K}

FUZZ_SETTINGS = settings(max_examples=CI_EXAMPLES, deadline=DEADLINE_MS, database=None,
                         suppress_health_check=[HealthCheck.too_slow,
                                                HealthCheck.data_too_large,
                                                HealthCheck.filter_too_much])
THOROUGH_SETTINGS = settings(FUZZ_SETTINGS, max_examples=THOROUGH_EXAMPLES)
#: (expression, a fragment of the ModelError's message).
HOSTILE_EXPRESSIONS = [
    # the inputs of the issue
    ("pi**1e308", "the exponent 1000000000"),
    ("x**999999999", "the exponent 999999999"),
    ("(x+1)**999999999", "the exponent 999999999"),
    ("asin(sin(2**4999))", "the exponent 4999"),
    ("sqrt(cos(-pi**1e308))", "the exponent 1000000000"),
    ("log(sinh(x**3.14159**2))", "the exponent 98695877281/10000000000"),
    # their neighbours: huge constants inside functions, powers sympy forms itself
    ("asin(sin(1e300*1e300))", "beyond the range of a double"),
    ("sqrt(cos(1e300*1e300))", "beyond the range of a double"),
    ("sin(exp(1000))", "beyond the range of a double"),
    ("x**60*x**60", "the exponent 120"),
    ("x**(1/97)*x**(1/89)", "the exponent 186/8633"),
    ("x**(pi**5)", "the exponent pi**5"),
    ("2**10**10", f"more than {MAX_BITS} bits"),
    ("*".join(["1e300"] * 40), f"exceeds {MAX_BITS} bits"),
    ("(" * (MAX_NESTING + 1) + "x" + ")" * (MAX_NESTING + 1), f"deeper than {MAX_NESTING}"),
    ("sin(" * (MAX_NESTING + 1) + "x" + ")" * (MAX_NESTING + 1), f"deeper than {MAX_NESTING}"),
    ("-" * (MAX_NESTING + 1) + "x", f"deeper than {MAX_NESTING}"),
    ("log(1 - pi)", "non-real"),
    ("(-2)**pi", "non-real"),
    ("acos(1 + 1e-9)", "non-real"),
    ("tan(pi/2)", "infinity"),
]


def _model(dynamics_x: str) -> str:
    return (f'name = "hostile"\nstates = ["x"]\ninputs = ["u"]\n[dynamics]\n'
            f"x = {json.dumps(dynamics_x)}\n")


_HEAD = 'name = "hostile"\nstates = ["x"]\ninputs = ["u"]\n'
_DEEP = 3000
#: (label, model text, a fragment of the ModelError's message).
HOSTILE_MODELS = [
    *[(f"[dynamics].x = {text[:30]!r}", _model(text), fragment)
      for text, fragment in HOSTILE_EXPRESSIONS],
    ("arrays 3000 deep", _HEAD + "a = " + "[" * _DEEP + "]" * _DEEP
     + '\n[dynamics]\nx = "u"\n', "deeper than 32 levels"),
    ("inline tables 3000 deep", _HEAD + "a = " + "{b = " * _DEEP + "1" + "}" * _DEEP
     + '\n[dynamics]\nx = "u"\n', "deeper than 32 levels"),
    ("dotted keys 3000 deep", _HEAD + '[dynamics]\nx = "u"\n[lyapunov]\nV = "x**2"\n'
     'law = {u = "-x"}\nregion' + ".b" * _DEEP + " = 1\n", "deeper than 32 levels"),
    ("table header 3000 deep", _HEAD + '[dynamics]\nx = "u"\n[t' + ".b" * _DEEP + "]\n",
     "deeper than 32 levels"),
    ("20000 duplicate states", 'name = "d"\nstates = [' + ", ".join(['"x"'] * 20_000)
     + ']\ninputs = []\n[dynamics]\nx = "0"\n', "lists ['x'] more than once"),
    ("name '../../x'", _model("u").replace('"hostile"', '"../../x"'), "key 'name'"),
    ("name of 300 characters", _model("u").replace('"hostile"', '"' + "a" * 300 + '"'),
     "at most 64"),
    ("state of 300 characters", _model("u").replace('["x"]', '["' + "x" * 300 + '"]'),
     "at most 64"),
]

_CHILD = r"""
import json, sys, time
import sympy as sp
from flatctl.errors import FlatctlError
from flatctl.symbolic import loads_model, parse_expression
x = sp.Symbol("x", real=True)
for i, (kind, text) in enumerate(json.load(sys.stdin)):
    print(json.dumps({"start": i}), flush=True)
    start = time.perf_counter()
    try:
        if kind == "expression":
            parse_expression(text, {"x": x}, where="hostile")
        else:
            loads_model(text, source="hostile.toml")
        outcome, message = "accepted", ""
    except FlatctlError as exc:
        outcome, message = type(exc).__name__, str(exc)
    except BaseException as exc:
        outcome, message = "escaped " + type(exc).__name__, str(exc)[:300]
    print(json.dumps({"done": i, "outcome": outcome, "message": message,
                      "seconds": time.perf_counter() - start}), flush=True)
"""

#: (label, kind, text, what the message starts with, a fragment of it).
CASES = [(repr(t[:40]), "expression", t, "hostile: ", f) for t, f in HOSTILE_EXPRESSIONS] + [
    (label, "model", t, "hostile.toml: "
     + ("[dynamics].x: " if i < len(HOSTILE_EXPRESSIONS) else ""), f)
    for i, (label, t, f) in enumerate(HOSTILE_MODELS)]


def _label(case) -> str:
    label, kind, text, *_ = case
    return f"{kind} {label}" + (f" ({len(text)} chars)" if len(text) > 40 else "")


@pytest.fixture(scope="module")
def hostile_outcomes() -> dict[int, dict]:
    """Every hostile case run once, in a child process that the timeout can stop."""
    payload = json.dumps([(kind, text) for _, kind, text, *_ in CASES])
    try:
        proc = subprocess.run([sys.executable, "-c", _CHILD], input=payload, text=True,
                              capture_output=True, timeout=CHILD_TIMEOUT_SECONDS)
        out = proc.stdout
    except subprocess.TimeoutExpired as exc:
        out = exc.stdout.decode() if isinstance(exc.stdout, bytes) else exc.stdout or ""
    lines = [json.loads(line) for line in out.splitlines() if line.startswith("{")]
    started = [r["start"] for r in lines if "start" in r]
    done = {r["done"]: r for r in lines if "done" in r}
    if started and started[-1] not in done:
        pytest.fail(f"the hostile input {_label(CASES[started[-1]])} did not end within "
                    f"{CHILD_TIMEOUT_SECONDS} s (or killed the child)")
    return done


@pytest.mark.parametrize("index", range(len(CASES)), ids=[_label(c) for c in CASES])
def test_hostile_input_ends_quickly_in_a_model_error(hostile_outcomes, index):
    *_, where, fragment = CASES[index]
    result = hostile_outcomes.get(index)
    assert result is not None, "the child process stopped before this input"
    assert result["outcome"] == "ModelError", result
    assert result["message"].startswith(where), result["message"]
    assert fragment in result["message"], result["message"]
    assert "Fix:" in result["message"]
    assert result["seconds"] < HANG_GUARD_SECONDS, result


def test_limits_are_what_the_parser_documents():
    """The exponent and nesting limits hold exactly at their edges."""
    assert parse_expression(f"x**{MAX_POWER}", SYMBOLS) == X**MAX_POWER
    assert parse_expression(f"x**(-{MAX_POWER - 1}/{MAX_POWER})", SYMBOLS) == \
        X**sp.Rational(-(MAX_POWER - 1), MAX_POWER)
    assert parse_expression("x**pi + 2**0.5", SYMBOLS) == X**sp.pi + sp.sqrt(2)
    for text in (f"x**{MAX_POWER + 1}", f"x**(1/{MAX_POWER + 1})"):
        with pytest.raises(ModelError, match="is out of range"):
            parse_expression(text, SYMBOLS)
    deep = "atan(" * MAX_NESTING + "x" + ")" * MAX_NESTING
    assert parse_expression(deep, SYMBOLS).func is sp.atan
    assert parse_expression("max(" + ", ".join(["x"] * MAX_ARGUMENTS) + ")", SYMBOLS) == X
    with pytest.raises(ModelError, match=f"at most {MAX_ARGUMENTS} arguments"):
        parse_expression("max(max(x, y, sin(x), cos(y)), max(x*y, x**3, y**3, k*x), y**5)",
                         SYMBOLS)  # nine incomparable arguments once sympy flattens them


def test_a_spent_time_budget_refuses_the_next_step():
    """The budget is checked between the steps of a parse (a model file's budget, set by
    loads_model, bounds all of its expressions together); 0 s refuses at once."""
    with time_budget(0.0, "this test's budget"), pytest.raises(
            ModelError, match="this test's budget took longer than its budget"):
        parse_expression("sin(x) + 1", SYMBOLS, where="budget")
    assert parse_expression("sin(x) + 1", SYMBOLS) == sp.sin(X) + 1  # outside: no limit


NUMBERS = ["0", "1", "2", "0.5", ".5", "3.", "1e-3", "1e308", "1e-308", "999999999",
           "3.14159", "2**4999", "1e300*1e300", "10**100", "(1/97)"]
NAMES = ["x", "y", "k", "pi", "E", "I", "oo", "zoo", "nan", "undeclared", "__import__",
         "lambda"]
EXPONENTS = ["2", "-1", "0.5", "3.14159", "3.14159**2", "1e308", "999999999", "pi**1e308",
             "(1/97)", "x", "-x", "100", "101", "(1/3)", "(-2)", "pi", "k"]
TWO_ARGUMENTS = ["atan2", "min", "max", "sat"]
LEAVES = st.sampled_from(NUMBERS + NAMES)


def _grammar(children):
    return st.one_of(
        st.tuples(children, st.sampled_from(["+", "-", "*", "/"]), children)
        .map(lambda t: f"({t[0]}) {t[1]} ({t[2]})"),
        st.tuples(children, st.sampled_from(EXPONENTS)).map(lambda t: f"({t[0]})**{t[1]}"),
        st.tuples(st.sampled_from(sorted(FUNCTIONS)), children).map(lambda t: f"{t[0]}({t[1]})"),
        st.tuples(st.sampled_from(TWO_ARGUMENTS), children, children)
        .map(lambda t: f"{t[0]}({t[1]}, {t[2]})"),
        children.map(lambda c: f"-{c}"),
    )


#: Grammatical expressions with hostile leaves and exponents.
TREES = st.recursive(LEAVES, _grammar, max_leaves=10)
#: Token soup: mostly ungrammatical, sometimes valid.
TOKENS = st.lists(st.sampled_from(
    [*NUMBERS, *NAMES, *FUNCTIONS, "(", ")", ",", "**", "*", "/", "+", "-", " ", "^", "//",
     "%", ".", "'", "[", "=", "<", "\u00e9", "\x00", "\n"]), max_size=30).map("".join)
EXPRESSIONS = st.one_of(TREES, TOKENS, st.text(max_size=40))


def _pow_in_limits(power: sp.Pow) -> bool:
    e = power.exp
    return not e.is_Rational or (abs(e.p) <= MAX_POWER and e.q <= MAX_POWER)


def check_expression(text: str) -> None:
    """An expression within the limits, or a ModelError naming where; nothing else."""
    try:
        result = parse_expression(text, SYMBOLS, where="fuzz", parameters=["k"])
    except ModelError as exc:
        assert str(exc).startswith("fuzz: "), str(exc)
        assert "Fix:" in str(exc), str(exc)
        return
    assert isinstance(result, sp.Basic)
    assert not result.has(sp.zoo, sp.oo, -sp.oo, sp.nan, sp.I), (text, result)
    assert all(_pow_in_limits(p) for p in result.atoms(sp.Pow)), (text, result)


@FUZZ_SETTINGS
@given(EXPRESSIONS)
def test_fuzzed_expressions_end_in_an_expression_or_a_model_error(text):
    check_expression(text)


@pytest.mark.thorough
@THOROUGH_SETTINGS
@given(EXPRESSIONS)
def test_fuzzed_expressions_thoroughly(text):
    check_expression(text)


BASE_MODEL = """\
name = "fuzz"
states = ["x", "y"]
inputs = ["u"]
parameters = ["k"]
positive = ["k"]
assumptions = [{assume}]
domain = [{domain}]

[dynamics]
x = {x}
y = {y}

[lyapunov]
V = {V}
equilibrium = {{x = 0, y = 0}}
region = {{box = {{x = [-1, 1], y = [-2, 2]}}}}
[lyapunov.law]
u = {u}

[flatness]
outputs = [{z}]
"""
DEFAULTS = {"assume": "k < 10", "domain": "x > -5", "x": "y", "y": "-k*x + u",
            "V": "k*x**2/2 + y**2/2", "u": "-y", "z": "x"}
RELATION_TEXTS = st.tuples(EXPRESSIONS, st.sampled_from(["<", "<=", ">", ">=", "==", ""]),
                           EXPRESSIONS).map(" ".join)
SNIPPETS = ["[", "]", "{", "}", '"', "'", "'''", '"""', "=", "\n", "[dynamics]\n",
            "[lyapunov]\n", "[[x]]\n", "a.b.c = 1\n", "x = 1\n", "nan", "inf", "1e400", "-0",
            "\\", "#", "[" * 40, "{a = " * 40, "\u00e9", "\x00", "\ufeff", "true", "[]", "{}",
            "x.y" * 50, "1979-05-27T07:32:00Z"]
KEYS = ["name", "states", "inputs", "parameters", "positive", "nonnegative", "dynamics",
        "lyapunov", "flatness", "assumptions", "domain", "V", "law", "region", "equilibrium",
        "outputs", "bogus", "x", "u"]
VALUES = ['"x"', "1", "1.5", "nan", "inf", "true", "[]", '["x", "x"]', "[1, 2]", "{}",
          "{x = [-1, 1]}", "{ball = 0.5}", "{ball = -1}", "{box = {x = [1, -1]}}",
          '"V <= 2"', '"V <= -1"', '"' + "a" * 300 + '"', "[" * 40 + "]" * 40, '"u"',
          '["k"]', '{x = "sqrt(k)"}', "{x = 1e400}", '["x > 1"]']

# positions are drawn as integers (in millionths of the text): no float strategy, whose
# subnormal check fails once a library built with -ffast-math is loaded in the process
_MUTATION = st.one_of(
    st.tuples(st.just("insert"), st.integers(0, 10**6),
              st.sampled_from(SNIPPETS) | st.text(max_size=8)),
    st.tuples(st.just("delete"), st.integers(0, 10**6), st.integers(1, 30)),
    st.tuples(st.just("line"), st.sampled_from(KEYS), st.sampled_from(VALUES)),
)


@st.composite
def model_texts(draw) -> str:
    """The base model with fuzzed expressions and relations, then textual mutations."""
    fields = dict(DEFAULTS)
    for key in draw(st.sets(st.sampled_from(sorted(DEFAULTS)), max_size=3)):
        fields[key] = draw(RELATION_TEXTS if key in ("assume", "domain") else EXPRESSIONS)
    text = BASE_MODEL.format(**{k: json.dumps(v, ensure_ascii=False) for k, v in fields.items()})
    for kind, where, what in draw(st.lists(_MUTATION, max_size=3)):
        if kind == "line":  # replace the top-level line of that key, or add one on top
            line = f"{where} = {what}"
            text, found = re.subn(rf"^{where} = .*$", line.replace("\\", r"\\"), text,
                                  count=1, flags=re.M)
            text = text if found else f"{line}\n{text}"
            continue
        at = where * len(text) // 10**6
        text = text[:at] + what + text[at:] if kind == "insert" else text[:at] + text[at + what:]
    return text


def check_model(text: str) -> None:
    """A ModelFile whose law and JSON form build, or a ModelError naming the file."""
    try:
        model = loads_model(text, source="fuzz.toml")
        law = model.feedback_law
        model.to_json()
    except ModelError as exc:
        assert "fuzz.toml" in str(exc), str(exc)
        return
    assert isinstance(model, ModelFile)
    assert law is None or law.name.endswith("_law")


def test_the_base_model_loads():
    check_model(BASE_MODEL.format(**{k: json.dumps(v) for k, v in DEFAULTS.items()}))


@FUZZ_SETTINGS
@given(model_texts())
def test_fuzzed_model_files_end_in_a_model_or_a_model_error(text):
    check_model(text)


@pytest.mark.thorough
@THOROUGH_SETTINGS
@given(model_texts())
def test_fuzzed_model_files_thoroughly(text):
    check_model(text)


def chain_model(n: int) -> str:
    """An n-state integrator chain x0' = x1, ..., with every state declared nonnegative."""
    names = [f"x{i}" for i in range(n)]
    listed = ", ".join(f'"{s}"' for s in names)
    rows = "\n".join(f'{s} = "{nxt}"' for s, nxt in zip(names, [*names[1:], "u"]))
    return (f'name = "chain"\nstates = [{listed}]\ninputs = ["u"]\nnonnegative = [{listed}]\n'
            f'[dynamics]\n{rows}\n[lyapunov]\nV = "x0**2"\nlaw = {{u = "-x0"}}\n')


def test_twenty_thousand_states_load_under_the_hang_guard():
    text = chain_model(20_000)
    start = time.perf_counter()
    model = loads_model(text)
    elapsed = time.perf_counter() - start
    assert model.system.nstates == 20_000
    assert model.system.f[19_999] == model.system["u"]
    assert elapsed < HANG_GUARD_SECONDS, f"{elapsed:.1f} s (quadratic loading took > 10 s)"
