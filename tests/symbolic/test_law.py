"""FeedbackLaw: what a law carries is checked when it is built.

A law's name becomes CasADi function names, compiled-library file names and C symbols;
its outputs and symbols appear in generated C; its expressions must never be text that
something evaluates. Each is refused at construction with a ModelError that says why.
"""

from __future__ import annotations

import os
import re

import pytest
import sympy as sp

from flatctl.errors import ModelError
from flatctl.symbolic import FeedbackLaw, MAX_NAME_LENGTH, System

X, K, R, M = sp.symbols("x k r m", real=True)


def law(name="p", **changes) -> FeedbackLaw:
    parts = dict(states=(X,), reference=(), parameters=(K,), outputs=("u",), exprs=(-K * X,))
    parts.update(changes)
    return FeedbackLaw(name, **parts)


@pytest.mark.parametrize("name", ["pose", "flat_tracker", "pose_clip2", "P", "a" * 64])
def test_names_in_the_rule_are_kept(name):
    assert law(name).name == name


@pytest.mark.parametrize("name, fragment", [
    ("a" * 300, f"at most {MAX_NAME_LENGTH}"),
    ("\u00e9\u2026", "U+00E9"),
    ("../../x", "not a law name"),
    ("a__b", "not a law name"),       # CasADi refuses '__' in function names
    ("_x", "not a law name"),         # ... and a leading '_'
    ("x_", "not a law name"),         # NAME_law would contain '__'
    ("x-y", "not a law name"),
    ("1x", "not a law name"),
    ("", "empty"),
    (None, "must be a string"),
])
def test_names_outside_the_rule_are_refused(name, fragment):
    with pytest.raises(ModelError, match=re.escape(fragment)) as info:
        law(name)
    assert str(info.value).startswith("The FeedbackLaw name") and "Fix:" in str(info.value)


def test_text_as_an_expression_is_refused_and_never_evaluated():
    marker = "FLATCTL_TEST_EVALUATED"
    os.environ.pop(marker, None)
    code = f"__import__('os').environ.setdefault('{marker}', '1')"
    for changes in (dict(exprs=(code,)), dict(diagnostics=(("V", code),)),
                    dict(memory=(M,), memory_next=(code,))):
        with pytest.raises(ModelError, match="text is never parsed"):
            law(**changes)
    assert marker not in os.environ


@pytest.mark.parametrize("changes, fragment", [
    (dict(outputs=("u */ evil(); /*",)), "not an identifier"),
    (dict(outputs=("u", "u"), exprs=(X, X)), "given twice"),
    (dict(diagnostics=(("V x", X**2),)), "not an identifier"),
    (dict(states=(X,), parameters=(sp.Symbol("x", positive=True),)), "used twice"),
    (dict(states=("x",)), "sympy Symbols"),
    (dict(states=X), "must be a tuple"),
    (dict(exprs=(True,)), "got bool"),
    (dict(exprs=(float("nan"),)), "non-finite"),
    (dict(sampling=(("x", float("nan")),)), "finite half-width"),
    (dict(sampling=(("x", True),)), "finite half-width"),
    (dict(sampling=(("x", -1.0),)), "finite half-width"),
    (dict(guards=("ok", 3)), "notes"),
    (dict(edge_inputs=3), "callable"),
])
def test_malformed_parts_are_refused(changes, fragment):
    with pytest.raises(ModelError, match=re.escape(fragment)):
        law(**changes)


def test_numbers_and_lists_become_sympy_and_tuples():
    made = law(states=[X], exprs=[2], sampling=[("x", 2)])
    assert made.states == (X,) and made.exprs == (sp.Integer(2),)
    assert isinstance(made.exprs[0], sp.Integer) and made.sampling == (("x", 2.0),)
    assert hash(made) == hash(law(exprs=(2,), sampling=(("x", 2.0),)))


def test_the_default_name_of_a_model_law_follows_the_rule():
    u = sp.Symbol("u", real=True)
    for name, expected in (("extended-unicycle", "extended_unicycle_law"),
                           ("a-" * 31 + "b", None)):
        system = System.create(name, ["x"], ["u"], [u])
        label = FeedbackLaw.from_mapping(system, {"u": -system["x"]}).name
        assert label == expected or (expected is None and len(label) <= MAX_NAME_LENGTH
                                     and label.endswith("_law") and "__" not in label)
