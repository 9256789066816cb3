"""The words of the expression language and its tokenizer: text -> tokens, never evaluated.

Owns what a model-file expression may contain: the functions (:data:`FUNCTIONS`, with
their arities; ``sat(x, L)`` = :func:`~flatctl.symbolic.saturate`, clipping to [-L, L]),
the reserved names, the limits of the text (:data:`MAX_EXPRESSION_LENGTH`, number
literals of at most 100 characters with ``|exponent| <= 308``, the range of a C double),
the refusal of every character outside the grammar with its fix (``^``, ``//``, ``%``,
``@``, attribute access, quotes, comparisons outside a relation, non-ASCII lookalikes),
and :func:`_tokenize`, which stops at the first refused character. Also what sympy may
raise while it builds a node (``_SYMPY_FAILURES``) and the short repr of a value in an
error message (``_show``), which the parser and the model-file reader share.
"""

from __future__ import annotations

import re
import unicodedata
from collections.abc import Callable, Mapping
from types import MappingProxyType
from typing import NamedTuple, cast

import sympy as sp

from ._vocabulary import saturate

#: How many arguments a function takes: exactly ``n`` (an int), or ``(fewest, most)``
#: with ``most`` None for no upper limit.
Arity = int | tuple[int, int | None]


def _sat(x: sp.Expr, limit: sp.Expr | None = None) -> sp.Expr:
    """``sat(x, L)`` of the model-file language (``sat(x)``: L = 1)."""
    return saturate(x, sp.Integer(1) if limit is None else limit)


#: Function name -> (sympy function, arity). The arity is an int for a fixed number of
#: arguments (``sin``: 1, ``atan2``: 2) and ``(fewest, most)`` otherwise, ``most`` None
#: meaning no limit: ``sat`` takes (1, 2), ``min`` and ``max`` take (2, None).
FUNCTIONS: Mapping[str, tuple[Callable[..., sp.Expr], Arity]] = MappingProxyType({
    "sin": (sp.sin, 1), "cos": (sp.cos, 1), "tan": (sp.tan, 1), "asin": (sp.asin, 1),
    "acos": (sp.acos, 1), "atan": (sp.atan, 1), "atan2": (sp.atan2, 2),
    "sinh": (sp.sinh, 1), "cosh": (sp.cosh, 1), "tanh": (sp.tanh, 1), "exp": (sp.exp, 1),
    "log": (sp.log, 1), "sqrt": (sp.sqrt, 1), "abs": (sp.Abs, 1), "sign": (sp.sign, 1),
    "sat": (_sat, (1, 2)), "min": (sp.Min, (2, None)), "max": (sp.Max, (2, None)),
})
#: Longest expression text accepted, in characters.
MAX_EXPRESSION_LENGTH = 10_000
_MAX_LITERAL = 100          # characters in one number literal
_MAX_EXPONENT = 308         # |e| in 1e-3 notation: the range of a C double
#: What sympy may raise while it builds a node from bounded parts (e.g. an AttributeError
#: of its own when it runs out of precision); each becomes a ModelError naming the token.
_SYMPY_FAILURES = (ArithmeticError, AttributeError, LookupError, MemoryError,
                   NotImplementedError, RecursionError, TypeError, ValueError)
_TOKEN = re.compile(r"(?P<ws>[ \t\r\n]+)|(?P<num>(?:[0-9]+\.?[0-9]*|\.[0-9]+)"
                    r"(?:[eE][+-]?[0-9]+)?)|(?P<name>[A-Za-z_][A-Za-z0-9_]*)"
                    r"|(?P<op>\*\*|[-+*/(),])|(?P<rel><=|>=|==|!=|<|>)")
_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]*")
_TRAILING = re.compile(r"[A-Za-z0-9_.]*")
_RESERVED = frozenset({"pi", "E", "I", "oo", "nan", "zoo"})
_QUOTES = ("string literals are not allowed", "write the expression itself, without quotes")
_REFUSED = {
    "^": ("'^' is not a power here", "write powers with '**', e.g. x**2"),
    "//": ("floor division '//' is not supported", "use '/' (exact division)"),
    "%": ("'%' (modulo) is not supported", "rewrite without it"),
    "@": ("'@' (matrix product) is not supported", "write products with '*'"),
    ".": ("'.' outside a number (attribute access) is not allowed",
          "use only numbers, declared names and the functions " + ", ".join(FUNCTIONS)),
    "'": _QUOTES, '"': _QUOTES,
    "<": ("a comparison is not allowed in an expression",
          "write an arithmetic expression here; comparisons belong in relations"),
    ">": ("a comparison is not allowed in an expression",
          "write an arithmetic expression here; comparisons belong in relations"),
    "=": ("'=' is not allowed in an expression",
          "write the expression only (a model file assigns with TOML: key = \"...\")"),
}
#: Overrides of _REFUSED in a relation.
_REFUSED_IN_RELATION = {
    "=": ("'=' is not a comparison", "use one of <, <=, >, >= (equalities are not accepted)"),
    "!": ("'!' is not a comparison", "use one of <, <=, >, >= ('!=' is not accepted)"),
}


def _show(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


class _Token(NamedTuple):
    kind: str       # 'num', 'name', 'op', 'rel', 'end', 'bad' (or 'arg': a whole argument)
    text: str
    pos: int        # 0-based offset into the text
    problem: str = ""
    fix: str = ""


def _bad_char(text: str, i: int, relation: bool = False) -> _Token:
    ch = text[i]
    if not ch.isascii():
        return _Token("bad", ch, i, f"the non-ASCII character U+{ord(ch):04X} "
                      f"({unicodedata.name(ch, 'unnamed')}) is not allowed", "retype it in "
                      "ASCII; a lookalike of a Latin letter or digit is a different character")
    op = "//" if text.startswith("//", i) else ch
    refused = {**_REFUSED, **_REFUSED_IN_RELATION} if relation else _REFUSED
    if relation and op == "=" and text[i + 1:i + 2] in ("<", ">"):
        return _Token("bad", text[i:i + 2], i, "this is not a comparison operator",
                      f"write {text[i + 1]}= (the '=' comes second)")
    problem, fix = refused.get(op, ("this character is not part of the expression grammar",
                                     "use numbers, names, + - * / **, ( ) and function calls"))
    return _Token("bad", op, i, problem, fix)


def _number_token(text: str, i: int, end: int) -> _Token:
    # _TRAILING matches the empty string, so it always matches
    lit, tail = text[i:end], cast("re.Match[str]", _TRAILING.match(text, end)).end()
    if tail > end:
        return _Token("bad", text[i:tail], i, "a number directly followed by a name, digit "
                      "or '.' (implicit multiplication is not supported)",
                      f"write the product with '*' (e.g. {lit}*{text[end:tail]}); numbers "
                      "look like 2, 0.5, .5, 2. or 1e-3")
    exponent = lit.lower().partition("e")[2]
    if len(lit) > _MAX_LITERAL or (exponent and abs(int(exponent)) > _MAX_EXPONENT):
        return _Token("bad", lit, i, f"the number literal is out of range (at most "
                      f"{_MAX_LITERAL} characters and |exponent| <= {_MAX_EXPONENT})",
                      "give the constant as a parameter or with fewer digits")
    return _Token("num", lit, i)


def _tokenize(text: str, relation: bool = False) -> list[_Token]:
    """Tokens up to the first refused character (a 'bad' token), then 'end'.

    Comparison operators are tokens ('rel') only in a ``relation``; in an expression
    they are refused characters.
    """
    out, i = [], 0
    while i < len(text):
        m = _TOKEN.match(text, i)
        if m and m.lastgroup == "ws":
            i = m.end()
            continue
        if m is None or text.startswith("//", i) or (m.lastgroup == "rel" and not relation):
            tok = _bad_char(text, i, relation)
        else:
            # every alternative of _TOKEN is a named group: lastgroup is set
            tok = (_number_token(text, i, m.end()) if m.lastgroup == "num"
                   else _Token(cast(str, m.lastgroup), m.group(), i))
        out.append(tok)
        if tok.kind == "bad":
            break
        i += len(tok.text)
    return [*out, _Token("end", "", len(text))]
