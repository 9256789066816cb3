"""The model-file keys of the Lyapunov verifier: ``assumptions``, ``domain``,
``[lyapunov].equilibrium`` and ``[lyapunov].region``.

Every accepted form with its exact parsed value, every refused form with a message that
names the key and the offending token, hostile text refused without evaluation.
"""

from __future__ import annotations

import builtins
import json

import pytest
import sympy as sp

from flatctl.errors import ModelError
from flatctl.symbolic import ModelFile, loads_model, parse_relation

X, Y = sp.symbols("x y", real=True)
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


BASE = """\
name = "demo"
states = ["x", "y"]
inputs = ["u"]
parameters = ["k", "rho", "a", "b", "L", "c"]
positive = ["k", "L"]
nonnegative = ["c"]
#TOP
[dynamics]
x = "y"
y = "-k*x + u"

[lyapunov]
V = "k*x**2/2 + y**2/2"
#LYAPUNOV
[lyapunov.law]
u = "-y"
"""


def model(top: str = "", lyapunov: str = "", dynamics: str | None = None) -> ModelFile:
    text = BASE.replace("#TOP", top).replace("#LYAPUNOV", lyapunov)
    if dynamics is not None:
        text = text.replace('y = "-k*x + u"', f"y = {json.dumps(dynamics)}")
    return loads_model(text, source="demo.toml")


def test_new_keys_default_to_nothing():
    m = model()
    assert m.assumptions == () and m.domain == ()
    assert m.equilibrium is None and m.region is None


def test_assumptions_are_parsed_exactly():
    m = model('assumptions = ["rho < 1", "a*b > 1", "0.5 <= c"]')
    rho, a, b, c = (m.system[n] for n in ("rho", "a", "b", "c"))
    assert m.assumptions == (sp.StrictLessThan(rho, 1), sp.StrictGreaterThan(a * b, 1),
                             sp.LessThan(sp.Rational(1, 2), c))
    assert all(r.free_symbols <= set(m.system.parameters) for r in m.assumptions)
    # a redundant assumption is kept as written, not folded to True
    assert model('assumptions = ["k > 0"]').assumptions == (
        sp.StrictGreaterThan(m.system["k"], 0, evaluate=False),)


def test_domain_is_parsed_exactly():
    m = model('domain = ["x > -1", "x**2 + y**2 <= 4*k"]')
    x, y, k = (m.system[n] for n in ("x", "y", "k"))
    assert m.domain == (sp.StrictGreaterThan(x, -1), sp.LessThan(x**2 + y**2, 4 * k))
    assert m.assumptions == ()


def test_equilibrium_values_are_exact_and_complete():
    m = model(lyapunov='equilibrium = {x = 0.1, y = "sqrt(k)/2"}')
    x, y, k = (m.system[n] for n in ("x", "y", "k"))
    assert m.equilibrium == {x: sp.Rational(1, 10), y: sp.sqrt(k) / 2}
    assert list(m.equilibrium) == [x, y]
    partial = model(lyapunov="equilibrium = {y = 2}").equilibrium
    assert partial == {x: 0, y: 2} and all(isinstance(v, sp.Integer) for v in partial.values())
    # the literal text, not the double: 0.10000000000000000001 is not 1/10
    literal = model(lyapunov="equilibrium = {x = 0.10000000000000000001}").equilibrium
    assert literal[x] == sp.Rational(10**19 + 1, 10**20)
    assert model(lyapunov="equilibrium = {x = 1e-3, y = -2.5e2}").equilibrium == {
        x: sp.Rational(1, 1000), y: -250}


@pytest.mark.parametrize("line, expected", [
    ('region = "V <= 2"', ("sublevel", sp.Integer(2))),
    ('region = "V <= 0.1"', ("sublevel", sp.Rational(1, 10))),
    ('region = "V<=1/3"', ("sublevel", sp.Rational(1, 3))),
    ("region = {ball = 0.5}", ("ball", sp.Rational(1, 2))),
    ("region = {ball = 1}", ("ball", sp.Integer(1))),
    ('region = {ball = "2/3"}', ("ball", sp.Rational(2, 3))),
    ("region = {box = {x = [-1, 1], y = [-2, 2]}}",
     ("box", {X: (sp.Integer(-1), sp.Integer(1)), Y: (sp.Integer(-2), sp.Integer(2))})),
    ('region = {box = {y = [-0.1, "1/3"]}}',
     ("box", {Y: (-sp.Rational(1, 10), sp.Rational(1, 3))})),
    ("[lyapunov.region.box]\nx = [-1.5, 2]",
     ("box", {X: (-sp.Rational(3, 2), sp.Integer(2))})),
])
def test_regions_are_parsed_exactly(line, expected):
    m = model(lyapunov=line)
    kind, spec = m.region
    assert kind == expected[0]
    if kind == "box":
        assert {s.name: b for s, b in spec.items()} == {s.name: b for s, b in expected[1].items()}
        assert all(s in m.system.states for s in spec)
        assert all(isinstance(v, sp.Rational) for b in spec.values() for v in b)
    else:
        assert spec == expected[1] and isinstance(spec, sp.Rational)


def test_box_keeps_state_order_and_leaves_unlisted_states_unbounded():
    m = model(lyapunov="region = {box = {y = [-2, 2], x = [-1, 1]}}")
    assert list(m.region[1]) == [m.system["x"], m.system["y"]]
    assert list(model(lyapunov="region = {box = {y = [-2, 2]}}").region[1]) == [m.system["y"]]


def test_everything_together_and_to_json():
    m = model('assumptions = ["rho < 1"]\ndomain = ["x > -1"]',
              'equilibrium = {x = 0.5}\nregion = {box = {x = [-0.5, 1]}}')
    j = m.to_json()
    assert j["assumptions"] == ["rho < 1"] and j["domain"] == ["x > -1"]
    assert j["lyapunov"]["equilibrium"] == {"x": "1/2", "y": "0"}
    assert j["lyapunov"]["region"] == {"box": {"x": ["-1/2", "1"]}}
    assert model(lyapunov='region = "V <= 2.5"').to_json()["lyapunov"]["region"] == {
        "sublevel": "5/2"}
    assert model(lyapunov="region = {ball = 0.5}").to_json()["lyapunov"]["region"] == {
        "ball": "1/2"}
    plain = model().to_json()
    assert plain["assumptions"] == [] and plain["domain"] == []
    assert plain["lyapunov"]["equilibrium"] is None and plain["lyapunov"]["region"] is None
    symbols = {s.name: s for s in (*m.system.states, *m.system.parameters)}
    assert parse_relation(j["domain"][0], symbols, where="json") == m.domain[0]


BAD = [
    # assumptions
    ('assumptions = ["rho"]', "", "assumptions[0]", "end of text"),
    ('assumptions = ["rho + 1"]', "", "assumptions[0]", "comparison operator"),
    ('assumptions = ["rho == 1"]', "", "assumptions[0]", "'=='"),
    ('assumptions = ["rho != 1"]', "", "assumptions[0]", "'!='"),
    ('assumptions = ["rho = 1"]', "", "assumptions[0]", "'='"),
    ('assumptions = ["a < b < 1"]', "", "assumptions[0]", "'<' at column 7"),
    ('assumptions = ["rho < 1", "u < 1"]', "", "assumptions[1]", "'u' is an input"),
    ('assumptions = ["x < 1"]', "", "assumptions[0]", "'x' is a state"),
    ('assumptions = ["rho*y < 1"]', "", "assumptions[0]", "'domain'"),
    ('assumptions = ["q < 1"]', "", "assumptions[0]", "'q'"),
    ('assumptions = ["k < 0"]', "", "assumptions[0]", "'k < 0'"),
    ('assumptions = ["(rho < 1)"]', "", "assumptions[0]", "inside parentheses"),
    ('assumptions = ["rho < 1, a > 2"]', "", "assumptions[0]", "','"),
    ('assumptions = ["1 < 2"]', "", "assumptions[0]", "constants only"),
    ('assumptions = "rho < 1"', "", "assumptions", "'rho < 1'"),
    ("assumptions = [1]", "", "assumptions", "[1]"),
    ('asumptions = ["rho < 1"]', "", "'asumptions'", "did you mean 'assumptions'"),
    # domain
    ('domain = ["u > 0"]', "", "domain[0]", "'u' is an input"),
    ('domain = ["x + u > 0"]', "", "domain[0]", "'u' at column 5"),
    ('domain = ["rho > 0"]', "", "domain[0]", "'rho > 0'"),
    ('domain = ["x =< 1"]', "", "domain[0]", "'=<'"),
    ('domain = ["x < y < 1"]', "", "domain[0]", "chained"),
    ('domain = ["x > 1"]', "", "domain[0]", "x > 1"),
    ('domain = ["y**2 < 0"]', "", "domain[0]", "'y**2 < 0'"),
    ('domain = ["w > 1"]', "", "domain[0]", "'w'"),
    ('domain = "x > -1"', "", "domain", "'x > -1'"),
    # equilibrium
    ("", "equilibrium = {u = 1}", "[lyapunov].equilibrium", "'u' is an input"),
    ("", "equilibrium = {k = 1}", "[lyapunov].equilibrium", "'k' is a parameter"),
    ("", "equilibrium = {z = 1}", "[lyapunov].equilibrium", "'z'"),
    ("", 'equilibrium = {x = "u"}', "[lyapunov].equilibrium.x", "'u' is an input"),
    ("", 'equilibrium = {x = "2*u + 1"}', "[lyapunov].equilibrium.x", "'u' at column 3"),
    ("", 'equilibrium = {x = "y"}', "[lyapunov].equilibrium.x", "'y' is a state"),
    ("", 'equilibrium = {x = "q"}', "[lyapunov].equilibrium.x", "'q'"),
    ("", "equilibrium = {x = true}", "[lyapunov].equilibrium.x", "True"),
    ("", "equilibrium = {x = inf}", "[lyapunov].equilibrium.x", "finite"),
    ("", "equilibrium = {x = [1]}", "[lyapunov].equilibrium.x", "[1]"),
    ("", "equilibrium = [0, 0]", "[lyapunov].equilibrium", "[0, 0]"),
    ("", 'equilibrium = "x = 0"', "[lyapunov].equilibrium", "'x = 0'"),
    ('domain = ["x < 1"]', "equilibrium = {x = 2}", "domain[0]", "x = 2"),
    # region
    ("", "region = {ball = 0}", "[lyapunov].region.ball", "got 0"),
    ("", "region = {ball = -0.5}", "[lyapunov].region.ball", "-0.5"),
    ("", 'region = {ball = "r"}', "[lyapunov].region.ball", "'r'"),
    ("", 'region = {ball = "pi"}', "[lyapunov].region.ball", "pi"),
    ("", "region = {ball = false}", "[lyapunov].region.ball", "False"),
    ("", "region = {ball = 1e999}", "[lyapunov].region.ball", "'1E+999'"),
    ("", "region = {box = {x = [1, -1]}}", "[lyapunov].region.box.x", "[1, -1]"),
    ("", "region = {box = {x = [1, 1]}}", "[lyapunov].region.box.x", "[1, 1]"),
    ("", "region = {box = {x = [0.5, 0.25]}}", "[lyapunov].region.box.x", "[0.5, 0.25]"),
    ("", "region = {box = {u = [0, 1]}}", "[lyapunov].region.box", "'u' is an input"),
    ("", "region = {box = {k = [0, 1]}}", "[lyapunov].region.box", "'k' is a parameter"),
    ("", "region = {box = {xx = [0, 1]}}", "[lyapunov].region.box", "did you mean 'x'"),
    ("", "region = {box = {x = [-1]}}", "[lyapunov].region.box.x", "[-1]"),
    ("", "region = {box = {x = [-1, 0, 1]}}", "[lyapunov].region.box.x", "[-1, 0, 1]"),
    ("", 'region = {box = {x = [-1, "y"]}}', "[lyapunov].region.box.x", "'y'"),
    ("", "region = {box = {}}", "[lyapunov].region.box", "{}"),
    ("", "region = {box = {x = [1, 2]}}", "[lyapunov].region.box.x", "x = 0"),
    ("", "region = {disk = 1}", "[lyapunov].region", "'disk'"),
    ("", "region = {ball = 1, box = {x = [-1, 1]}}", "[lyapunov].region", "'ball'"),
    ("", "region = 3", "[lyapunov].region", "3"),
    ("", 'region = "V >= 2"', "[lyapunov].region", "'>=' at column 3"),
    ("", 'region = "V < 2"', "[lyapunov].region", "'<' at column 3"),
    ("", 'region = "W <= 2"', "[lyapunov].region", "'W' at column 1"),
    ("", 'region = "x <= 2"', "[lyapunov].region", "'x' at column 1"),
    ("", 'region = "2*V <= 2"', "[lyapunov].region", "'2*V' at column 1"),
    ("", 'region = "2 >= V"', "[lyapunov].region", "'2' at column 1"),
    ("", 'region = "V <= 0"', "[lyapunov].region", "'0' at column 6"),
    ("", 'region = "V <= -1"', "[lyapunov].region", "'-1' at column 6"),
    ("", 'region = "V <= k"', "[lyapunov].region", "'k' at column 6"),
    ("", 'region = "V <= u"', "[lyapunov].region", "'u' is an input"),
    ("", 'region = "V <= sqrt(2)"', "[lyapunov].region", "'sqrt(2)' at column 6"),
    ("", 'region = "V"', "[lyapunov].region", "end of text"),
    ("", 'region = "V == 2"', "[lyapunov].region", "'=='"),
    ("", "equilibrium = {y = 3}\nregion = \"V <= 1/2\"", "[lyapunov].region", "V = 9/2"),
    ("", "regoin = {ball = 1}", "'regoin'", "did you mean 'region'"),
]


@pytest.mark.parametrize("top, lyapunov, key, token", BAD,
                         ids=[f"{i}:{(t + ' ' + lp)[:40]}" for i, (t, lp, _, _) in enumerate(BAD)])
def test_bad_verifier_keys_name_the_key_and_token(top, lyapunov, key, token):
    with pytest.raises(ModelError) as info:
        model(top, lyapunov)
    msg = str(info.value)
    assert msg.startswith("demo.toml") and key in msg and token in msg, msg
    assert "Fix:" in msg, msg


BAD_FUNCTIONS = [
    ("-k*x + sat(u, -1)", "'-1' at column 15", "must be positive"),
    ("-k*x + sat(u, 0)", "'0' at column 15", "must be positive"),
    ("-k*x + sat(u, x)", "'x' at column 15", "not a parameter"),
    ("-k*x + sat(u, y + 1)", "'y + 1' at column 15", "not a parameter"),
    ("-k*x + sat(u, rho)", "'rho' at column 15", "sign is not known"),
    ("-k*x + sat(u, c)", "'c' at column 15", "sign is not known"),  # only nonnegative
    ("-k*x + sat(u, L - 1)", "'L - 1' at column 15", "sign is not known"),
    ("-k*x + sat(u, 1, 2)", "'sat' at column 8", "1 or 2 arguments"),
    ("-k*x + min(u)", "'min' at column 8", "at least 2 arguments, got 1"),
    ("-k*x + max()", "'max' at column 8", "got 0"),
]


def test_at_least_25_bad_inputs_are_tabled():
    assert len(BAD) + len(BAD_FUNCTIONS) + len(RELATION_REFUSALS) >= 25


HOSTILE = [
    "__import__('os').system('echo hacked') > 0",
    "().__class__.__bases__[0].__subclasses__() < 1",
    "x.__class__ < 1",
    "lambda: 1 < 2",
    "open('/etc/passwd').read() > 0",
    'eval("1") < 2',
    "exec('import os') < 1",
    "x < 1; import os",
    "x < 1 if y else 2",
    "x < 1 or True",
    "not x < 1",
    "[x] < 1",
    "{} < 1",
    "'x' < 1",
    "x @ y < 1",
    "x < 1 # comment",
    "x\n< 1\n; del x",
    "\u0445 < 1",
    "x\u00a0< 1",
    "x\x00 < 1",
    "1e999 < x",
    "2**10**10 < x",
    "(" * 101 + "x" + ")" * 101 + " < 1",
    "1" * 20_000 + " < x",
    "sat(x, __import__('os')) < 1",
    "getattr(x, 'y') < 1",
]
PLACES = {
    "assumptions[0]": lambda s: (f"assumptions = [{json.dumps(s)}]", ""),
    "domain[0]": lambda s: (f"domain = [{json.dumps(s)}]", ""),
    "[lyapunov].region": lambda s: ("", f"region = {json.dumps(s)}"),
    "[lyapunov].region.ball": lambda s: ("", f"region = {{ball = {json.dumps(s)}}}"),
    "[lyapunov].region.box.x": lambda s: ("", f"region = {{box = {{x = [-1, {json.dumps(s)}]}}}}"),
    "[lyapunov].equilibrium.y": lambda s: ("", f"equilibrium = {{y = {json.dumps(s)}}}"),
}


@pytest.fixture
def no_evaluation(monkeypatch):
    """Any eval/exec of text during the test fails it (sympify and parse_expr use eval)."""
    calls = []

    def refuse(*args, **kwargs):
        calls.append(args[:1])
        raise AssertionError(f"text was evaluated: {args[:1]!r}")

    monkeypatch.setattr(builtins, "eval", refuse)
    monkeypatch.setattr(builtins, "exec", refuse)
    yield calls
    assert calls == []


@pytest.mark.parametrize("place", sorted(PLACES))
@pytest.mark.parametrize("text", HOSTILE, ids=[repr(t[:24]) for t in HOSTILE])
def test_hostile_strings_in_new_keys_are_refused_without_evaluation(place, text, no_evaluation):
    top, lyapunov = PLACES[place](text)
    with pytest.raises(ModelError) as info:
        model(top, lyapunov)
    msg = str(info.value)
    assert msg.startswith(f"demo.toml: {place}"), msg
    assert "Fix:" in msg, msg


def test_modelfile_validates_the_new_fields():
    m = model()
    s = m.system
    x, y, u, rho = (s[n] for n in ("x", "y", "u", "rho"))
    plain_x, plain_rho = sp.Symbol("x"), sp.Symbol("rho")
    ok = ModelFile(s, m.V, m.law, None, "api", assumptions=[sp.Lt(plain_rho, 1)],
                   domain=(sp.Gt(plain_x, -1),), equilibrium={"x": 0.1},
                   region=("box", {plain_x: (-1, 0.5)}))
    assert ok.assumptions == (sp.StrictLessThan(rho, 1),)  # rewritten in the system's symbols
    assert ok.domain == (sp.StrictGreaterThan(x, -1),)
    assert ok.equilibrium == {x: sp.Rational(1, 10), y: 0}
    assert ok.region == ("box", {x: (-1, sp.Rational(1, 2))})
    assert ModelFile(s, m.V, m.law, None, "api", region=("ball", 0.25)).region == (
        "ball", sp.Rational(1, 4))
    bad = [
        ({"assumptions": (sp.Lt(x, 1),)}, "assumptions[0]"),
        ({"assumptions": (sp.Eq(rho, 1),)}, "assumptions[0]"),
        ({"assumptions": (sp.Lt(u, 1),)}, "assumptions[0]"),
        ({"assumptions": sp.Lt(rho, 1)}, "assumptions"),
        ({"domain": (sp.Lt(rho, 1),)}, "domain[0]"),
        ({"domain": (sp.Lt(x, -1),)}, "domain[0]"),
        ({"equilibrium": {"u": 1}}, "[lyapunov].equilibrium"),
        ({"equilibrium": {x: y}}, "[lyapunov].equilibrium.x"),
        ({"equilibrium": {"x": "1"}}, "[lyapunov].equilibrium.x"),
        ({"region": ("ball", 0)}, "[lyapunov].region.ball"),
        ({"region": ("ball", "1")}, "[lyapunov].region.ball"),
        ({"region": ("disk", 1)}, "[lyapunov].region"),
        ({"region": ("box", {"x": (1, 0)})}, "[lyapunov].region.box.x"),
        ({"region": ("box", {"u": (0, 1)})}, "[lyapunov].region.box"),
        ({"region": ("sublevel", -1)}, "[lyapunov].region.sublevel"),
    ]
    for kwargs, key in bad:
        with pytest.raises(ModelError) as info:
            ModelFile(s, m.V, m.law, None, "api", **kwargs)
        assert str(info.value).startswith("api: ") and key in str(info.value), kwargs
    with pytest.raises(ModelError, match=r"\[lyapunov\]"):
        ModelFile(s, None, None, None, "api", region=("ball", 1))
