"""The recursive-descent parser of the expression language: tokens -> sympy, never evaluated.

Owns :class:`_Parser`, which builds sympy objects directly from the tokens of
:mod:`._expression_tokens` by the grammar::

    sum     := product (('+' | '-') product)*
    product := unary (('*' | '/') unary)*
    unary   := ('-' | '+') unary | power
    power   := atom ['**' unary]            # right-associative, -x**2 == -(x**2)
    atom    := NUMBER | NAME | FUNCTION '(' sum (',' sum)* ')' | '(' sum ')'
    relation := sum ('<' | '<=' | '>' | '>=') sum     # parse_relation only

Numbers are exact (``0.5`` -> 1/2, ``1e-3`` -> 1/1000); names are the declared symbols and
``pi``; a relation compares two sums exactly once (``==``, ``!=`` and chains such as
``a < b < c`` are refused) and is kept with the text of its parts (:class:`_Relation`)
for later checks. Every node is checked against the limits of
:mod:`flatctl.symbolic._bounds` before and after sympy builds it, and anything sympy
raises while building becomes a :class:`~flatctl.errors.ModelError` naming where the text
comes from, the token and its column.
"""

from __future__ import annotations

import difflib
import keyword
from collections.abc import Collection, Mapping
from fractions import Fraction
from operator import neg
from typing import NamedTuple

import sympy as sp

from ..errors import ModelError
from ._bounds import MAX_NESTING, Bounds, Refused
from ._expression_tokens import (
    _SYMPY_FAILURES,
    FUNCTIONS,
    Arity,
    _show,
    _Token,
    _tokenize,
)

#: How a call is written, for the arity error's fix (default: ``name(x)``).
_CALLS = {"atan2": "atan2(y, x)", "sat": "sat(x, L) or sat(x) (L = 1)",
          "min": "min(a, b, ...)", "max": "max(a, b, ...)"}
_RELATIONS = {"<": sp.StrictLessThan, "<=": sp.LessThan, ">": sp.StrictGreaterThan,
              ">=": sp.GreaterThan}


class _Parser:
    """Recursive descent over the token list; every error names where, token, column."""

    def __init__(self, text: str, symbols: Mapping[str, sp.Symbol], where: str,
                 refused: Mapping[str, str | tuple[str, str]],
                 parameters: Collection[str] = (), relation: bool = False):
        self.text, self.symbols, self.where, self.refused = text, symbols, where, refused
        self.tokens, self.i, self.depth = _tokenize(text, relation), 0, 0
        self.in_relation = relation
        self.parameters = parameters    # the names a sat(x, L) limit may use
        self.bounds = Bounds()

    # ---------------------------------------------------------------- helpers
    def error(self, tok: _Token, problem: str, fix: str) -> ModelError:
        line = self.text.count("\n", 0, tok.pos) + 1
        col = tok.pos - (self.text.rfind("\n", 0, tok.pos) + 1) + 1
        at = f"column {col}" if line == 1 else f"line {line}, column {col}"
        shown = "end of text" if tok.kind == "end" else repr(tok.text)
        msg = f"{self.where}: {problem}: {shown} at {at}. Fix: {fix}."
        if len(self.text) <= 80 and self.text.isascii() and self.text.isprintable():
            msg += f"\n    {self.text}\n    {' ' * tok.pos}^"
        return ModelError(msg)

    def peek(self, *texts: str) -> bool:
        tok = self.tokens[self.i]
        if tok.kind == "bad":
            raise self.error(tok, tok.problem, tok.fix)
        return tok.kind == "op" and tok.text in texts

    def take(self) -> _Token:
        self.peek()
        self.i += 1
        return self.tokens[self.i - 1]

    def nested(self, tok: _Token, parse):
        """``parse()`` one level deeper; the depth limit keeps recursion bounded."""
        self.depth += 1
        if self.depth > MAX_NESTING:
            raise self.error(tok, f"the expression nests deeper than {MAX_NESTING} levels",
                             "split it with intermediate parameters or flatten it")
        self.refuse(tok, self.bounds.tick)
        value = parse()
        self.depth -= 1
        return value

    def refuse(self, tok: _Token, check, *args) -> None:
        """Run a check of :class:`~flatctl.symbolic._bounds.Bounds`; its refusal names
        ``tok``."""
        try:
            check(*args)
        except Refused as exc:
            raise self.error(tok, exc.problem, exc.fix) from None

    def build(self, tok: _Token, what: str, make, *args) -> sp.Expr:
        """``make(*args)``, then the bounds of every new node of the result."""
        try:
            value = make(*args)
        except _SYMPY_FAILURES as exc:
            raise self.error(tok, f"sympy cannot build this {what} ({type(exc).__name__}: "
                             f"{_show(str(exc))})", "check the arguments, or write the "
                             "expression with smaller constants") from None
        self.refuse(tok, self.bounds.check, value)
        return value

    def unexpected(self, tok: _Token, operand: bool = False) -> ModelError:
        """Error for ``tok`` where an operand (``operand=True``) or an operator was due."""
        if tok.kind == "end":
            return self.error(tok, "the expression ends early", "complete the expression")
        if tok.kind == "name" and keyword.iskeyword(tok.text):
            return self.error(tok, "Python keywords are not allowed", "write arithmetic only")
        if operand:
            return self.error(tok, "an operand is missing before this token",
                              "put a number, name or parenthesized expression there")
        if tok.kind in ("name", "num") or tok.text == "(":
            return self.error(tok, "an operator is missing before this token (implicit "
                              "multiplication is not supported)", "write products with "
                              "'*', e.g. x*y or 2*(x + 1)")
        if tok.text == ")":
            return self.error(tok, "unmatched ')'", "remove it or add the matching '('")
        if tok.kind == "rel":
            return self.error(tok, "a comparison inside parentheses or a function call is not "
                              "allowed", "compare two whole expressions, e.g. x + y <= 1")
        return self.error(tok, "',' outside a function call", "write one relation per entry, "
                          "e.g. [\"x < 1\", \"y > 2\"]" if self.in_relation else
                          "use one expression")

    def span(self, first: int, stop: int) -> _Token:
        """The text of the tokens ``first`` up to (not including) ``stop`` as one token."""
        start = self.tokens[first].pos
        return _Token("arg", self.text[start:self.tokens[stop].pos].rstrip(), start)

    # ---------------------------------------------------------------- grammar
    def parse(self) -> sp.Expr:
        expr = self.sum()
        if self.tokens[self.i].kind != "end":
            self.peek()
            raise self.unexpected(self.tokens[self.i])
        return expr

    def relation(self) -> _Relation:
        """relation := sum REL sum, with exactly one comparison."""
        left = self.sum()
        op = self.tokens[self.i]
        if op.kind == "end":
            raise self.error(op, "a relation needs a comparison operator", "write one of "
                             "<, <=, >, >= between two expressions, e.g. x > -1")
        if op.kind != "rel":
            self.peek()
            raise self.unexpected(op)
        if op.text in ("==", "!="):
            raise self.error(op, f"{'an equality' if op.text == '==' else 'a disequality'} "
                             "is not accepted as a relation", "use one of <, <=, >, >=; write "
                             "an equality a == b as the two relations a <= b and a >= b")
        lhs, self.i = self.span(0, self.i), self.i + 1
        first = self.i
        right = self.sum()
        nxt = self.tokens[self.i]
        if nxt.kind == "rel":
            raise self.error(nxt, "chained comparisons are not supported", "write one "
                             "relation per entry, e.g. [\"a < b\", \"b < c\"]")
        if nxt.kind != "end":
            self.peek()
            raise self.unexpected(nxt)
        if not (left.free_symbols | right.free_symbols):
            raise self.error(op, "this relation compares constants only", "a relation must "
                             "use a declared name, e.g. x > -1")
        relation = self.build(op, "relation", lambda: _RELATIONS[op.text](left, right,
                                                                          evaluate=False))
        return _Relation(relation, lhs, op, self.span(first, self.i), self)

    def sum(self) -> sp.Expr:
        first = self.tokens[self.i]
        terms = [self.product()]
        while self.peek("+", "-"):
            sign = self.take()
            term = self.product()
            terms.append(term if sign.text == "+" else self.build(sign, "sign", neg, term))
        return self.build(first, "sum", sp.Add, *terms) if len(terms) > 1 else terms[0]

    def product(self) -> sp.Expr:
        first = self.tokens[self.i]
        factors = [self.unary()]
        while self.peek("*", "/"):
            op = self.take()
            factor = self.unary()
            if op.text == "/" and factor == 0:
                raise self.error(op, "division by zero", "remove the division by 0")
            factors.append(factor if op.text == "*" else self.build(op, "division", sp.Pow,
                                                                    factor, sp.S.NegativeOne))
        return self.build(first, "product", sp.Mul, *factors) if len(factors) > 1 \
            else factors[0]

    def unary(self) -> sp.Expr:
        if not self.peek("+", "-"):
            return self.power()
        tok = self.take()
        operand = self.nested(tok, self.unary)
        return self.build(tok, "sign", neg, operand) if tok.text == "-" else operand

    def power(self) -> sp.Expr:
        base = self.atom()
        if not self.peek("**"):
            return base
        tok = self.take()
        exponent = self.nested(tok, self.unary)
        self.refuse(tok, self.bounds.power, base, exponent)
        return self.build(tok, "power", sp.Pow, base, exponent)

    def atom(self) -> sp.Expr:
        tok = self.take()
        if tok.kind == "num":  # exact: Fraction reads 0.5, .5, 2. and 1e-3 as rationals
            return (sp.Integer(int(tok.text)) if tok.text.isdigit()
                    else sp.Rational(*Fraction(tok.text).as_integer_ratio()))
        if tok.kind == "name":
            return self.name(tok)
        if tok.text != "(":
            raise self.unexpected(tok, operand=True)
        return self.nested(tok, lambda: self.closed(tok, "'('", self.sum()))

    def closed(self, opening: _Token, what: str, value):
        """Consume the ')' that closes ``opening`` and return ``value``."""
        if self.tokens[self.i].kind == "end":
            raise self.error(opening, f"{what} is never closed", "add the missing ')'")
        if not self.peek(")"):
            raise self.unexpected(self.tokens[self.i])
        self.take()
        return value

    def name(self, tok: _Token) -> sp.Expr:
        name, nxt = tok.text, self.tokens[self.i]
        called = nxt.kind == "op" and nxt.text == "("
        if keyword.iskeyword(name):
            raise self.unexpected(tok)
        if name in FUNCTIONS:
            if not called:
                raise self.error(tok, f"the function {name!r} is used without a call",
                                 f"write {name}(...) with parentheses")
            return self.call(tok)
        if called:
            if name in self.symbols or name == "pi":
                raise self.error(tok, f"{name!r} is a symbol, not a function, and cannot be "
                                 "called", f"write a product as {name}*(...)")
            raise self.error(tok, "unknown function", "use one of " + ", ".join(FUNCTIONS))
        if name == "pi":
            return sp.pi
        if name in self.symbols:
            return self.symbols[name]
        if name in self.refused:
            reason = self.refused[name]
            problem, fix = (reason, "express it through those names") if isinstance(
                reason, str) else reason
            raise self.error(tok, problem, fix)
        near = difflib.get_close_matches(name, [*self.symbols, "pi"], n=1)
        known = sorted(self.symbols)
        known = known if len(known) <= 20 else [*known[:20], "..."]
        fix = (f"declare it or correct the spelling"
               f"{f' (did you mean {near[0]!r}?)' if near else ''}; known names: {known}")
        raise self.error(tok, "unknown name", "write Euler's number as exp(1)"
                         if name == "E" else fix)

    def arguments(self) -> tuple[list[sp.Expr], list[_Token]]:
        """The arguments of a call and, for error messages, the text of each."""
        args: list[sp.Expr] = []
        texts: list[_Token] = []
        if self.peek(")"):
            return args, texts
        while True:
            first = self.i
            args.append(self.sum())
            texts.append(self.span(first, self.i))
            if not self.peek(","):
                break
            self.take()
        return args, texts

    def call(self, tok: _Token) -> sp.Expr:
        func, arity = FUNCTIONS[tok.text]
        opening = self.take()
        args, texts = self.nested(opening, lambda: self.closed(
            opening, f"the call '{tok.text}('", self.arguments()))
        fewest, most = (arity, arity) if isinstance(arity, int) else arity
        if len(args) < fewest or (most is not None and len(args) > most):
            raise self.error(tok, f"{tok.text} takes {_arity_text(arity)}, got {len(args)}",
                             f"call it as {_CALLS.get(tok.text, tok.text + '(x)')}")
        if tok.text == "sat" and len(args) == 2:
            self.check_limit(args[1], texts[1])
        self.refuse(tok, self.bounds.arguments, tok.text, args)
        settle = tok.text in ("sat", "min", "max")
        return self.build(tok, "call", lambda: _settle_min_max(func(*args)) if settle
                          else func(*args))

    def check_limit(self, limit: sp.Expr, text: _Token) -> None:
        """The L of sat(x, L): a positive number or a parameter declared positive."""
        constants = {self.symbols[n] for n in self.parameters if n in self.symbols}
        others = sorted(str(s) for s in limit.free_symbols if s not in constants)
        if others:
            which = "is not a parameter" if len(others) == 1 else "are not parameters"
            raise self.error(text, f"the limit L of sat(x, L) uses {others}, which {which}",
                             "use a positive number or a parameter declared positive (listed "
                             "in 'parameters' and in 'positive')")
        if self.positive(limit, text) is not True:
            raise self.error(text, "the limit L of sat(x, L) must be positive"
                             + (f", got {limit}" if limit.is_number else
                                " and its sign is not known"),
                             "use a positive number, or declare the parameter in 'positive'")

    def positive(self, limit: sp.Expr, text: _Token) -> bool | None:
        """Whether ``limit`` is positive: a constant by the bounded evaluation of
        :class:`~flatctl.symbolic._bounds.Bounds`, an expression in parameters by the
        parameters' declared signs (bounded: every power in it obeys the limits)."""
        self.refuse(text, self.bounds.check, limit)
        if not limit.free_symbols:
            return self.bounds.sign(limit)
        try:
            return limit.is_positive
        except _SYMPY_FAILURES:
            return None


class _Relation(NamedTuple):
    """A parsed relation and where its parts are in the text (for later checks)."""
    relation: sp.Relational
    left: _Token        # the left side's text
    op: _Token
    right: _Token       # the right side's text
    parser: _Parser     # .error(token, problem, fix) builds a message in the parser's style


def _settle_min_max(expr: sp.Expr) -> sp.Expr:
    """Rebuild Min/Max nodes bottom-up until nothing changes.

    sympy's absorption rules can leave an unevaluated node behind, e.g. ``Max(x, sat(x))``
    comes out as ``Max(x, Min(-1, 1))``; rebuilt it is ``Max(-1, x)``, the form the same
    text parses to when written that way.
    """
    for _ in range(MAX_NESTING):
        settled = expr.replace(lambda e: isinstance(e, (sp.Min, sp.Max)),
                               lambda e: e.func(*e.args))
        if settled == expr:
            break
        expr = settled
    return expr


def _arity_text(arity: Arity) -> str:
    if isinstance(arity, int):
        return f"exactly {arity} argument{'s' if arity > 1 else ''}"
    fewest, most = arity
    if most is None:
        return f"at least {fewest} arguments"
    return f"{fewest} {'or' if most == fewest + 1 else 'to'} {most} arguments"
