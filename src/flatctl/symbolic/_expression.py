"""A safe expression parser: text -> sympy, never evaluated.

Owns the entry points :func:`parse_expression` and :func:`parse_relation` (and the
model-file reader's ``_parse``/``_parse_relation``, which skip the per-call check of a
symbol table built from checked names): the checks of the text (a string, at most
:data:`MAX_EXPRESSION_LENGTH` characters, not empty) and of the symbol table, and the
failures of deep recursion or memory as a :class:`~flatctl.errors.ModelError`.

Model files (:mod:`flatctl.symbolic.load_model`) and the command line read expressions with
this tokenizer (:mod:`._expression_tokens`) and recursive-descent parser
(:mod:`._expression_parser`, which states the grammar); they build sympy objects directly
and never call ``eval``, ``exec``, ``sympify`` or ``parse_expr``.

Numbers are exact (``0.5`` -> 1/2, ``1e-3`` -> 1/1000); names are the declared
symbols and ``pi``; functions are the keys of :data:`FUNCTIONS`: the elementary
functions, ``sat(x, L)`` = :func:`~flatctl.symbolic.saturate` (clipping to [-L, L];
``sat(x)`` clips to [-1, 1]; L is a positive number or a parameter declared positive),
and ``min(a, b, ...)``, ``max(a, b, ...)``. A relation compares two sums exactly once:
``==``, ``!=`` and chains such as ``a < b < c`` are refused.

Parsing always ends quickly: the limits of :mod:`flatctl.symbolic._bounds` (nesting,
exponents, exact sizes, constants within the double range, a time budget) are checked on
each node before and after sympy builds it, and anything sympy raises while building
(``RecursionError``, ``MemoryError``, ``OverflowError``, an ``AttributeError`` of its own)
becomes a :class:`~flatctl.errors.ModelError` naming where the text comes from.
"""

from __future__ import annotations

from collections.abc import Collection, Mapping
from types import MappingProxyType

import sympy as sp

from ..errors import ModelError
from ._expression_parser import _Parser, _Relation
from ._expression_tokens import _RESERVED, FUNCTIONS, MAX_EXPRESSION_LENGTH, _show

__all__ = ["FUNCTIONS", "MAX_EXPRESSION_LENGTH", "parse_expression", "parse_relation"]


def _parser(text: object, symbols: Mapping[str, sp.Symbol], where: str,
            refused: Mapping[str, str | tuple[str, str]], parameters: Collection[str],
            relation: bool, check_symbols: bool) -> _Parser:
    what, example = ("relation", '"x > -1"') if relation else ("expression", '"0"')
    if not isinstance(text, str):
        raise ModelError(f"{where}: {'a' if relation else 'an'} {what} must be a string; got "
                         f"{type(text).__name__} {_show(text)}. Fix: quote it, e.g. "
                         f"{example}.")
    if len(text) > MAX_EXPRESSION_LENGTH:
        raise ModelError(f"{where}: the {what} is {len(text)} characters long; the limit "
                         f"is {MAX_EXPRESSION_LENGTH}. Fix: shorten it or introduce states.")
    if not text.strip():
        raise ModelError(f"{where}: the {what} is empty ({text!r}). Fix: write one, "
                         f"e.g. {example}.")
    for name, value in symbols.items() if check_symbols else ():
        if name in FUNCTIONS or name in _RESERVED or not isinstance(value, sp.Symbol):
            raise ModelError(f"{where}: the symbol table maps {name!r} to {_show(value)}; "
                             "names must not be function names or constants and values must "
                             "be sympy Symbols. Fix: rename it.")
    return _Parser(text, symbols, where, refused, parameters, relation)


def _guarded(where: str, parse):
    """``parse()``, with the failures of deep recursion or memory as a ModelError."""
    try:
        return parse()
    except RecursionError:
        raise ModelError(f"{where}: the expression nests too deeply for the Python stack "
                         "left to the parser. Fix: flatten it, or introduce intermediate "
                         "states or parameters.") from None
    except MemoryError:
        raise ModelError(f"{where}: the expression needs more memory than is available. "
                         "Fix: shorten it or use smaller constants.") from None


def _parse(text: object, symbols: Mapping[str, sp.Symbol], where: str,
           refused: Mapping[str, str | tuple[str, str]] = MappingProxyType({}),
           parameters: Collection[str] = (), check_symbols: bool = False) -> sp.Expr:
    """:func:`parse_expression` for the model-file reader, whose symbol tables are built
    from checked names (``check_symbols=False`` skips the per-call check of the table,
    which would make loading quadratic in the number of names)."""
    return _guarded(where, lambda: _parser(text, symbols, where, refused, parameters, False,
                                           check_symbols).parse())


def _parse_relation(text: object, symbols: Mapping[str, sp.Symbol], where: str,
                    refused: Mapping[str, str | tuple[str, str]] = MappingProxyType({}),
                    parameters: Collection[str] = (), check_symbols: bool = False
                    ) -> _Relation:
    return _guarded(where, lambda: _parser(text, symbols, where, refused, parameters, True,
                                           check_symbols).relation())


def parse_expression(text: str, symbols: Mapping[str, sp.Symbol], *,
                     where: str = "<expression>", parameters: Collection[str] = ()) -> sp.Expr:
    """Parse arithmetic text into a sympy expression without evaluating any code.

    Parameters
    ----------
    text : str
        At most :data:`MAX_EXPRESSION_LENGTH` ASCII characters in the grammar of
        :mod:`flatctl.symbolic._expression_parser` (numbers, the names in ``symbols``,
        ``pi``, ``+ - * / **``, parentheses, the functions in :data:`FUNCTIONS`).
    symbols : mapping of str to sympy.Symbol
        The names the expression may use.
    where : str
        Where the text comes from, e.g. ``"model.toml: [dynamics].x"``; it starts
        every error message.
    parameters : collection of str
        The names in ``symbols`` that are constants (parameters): the limit ``L`` of
        ``sat(x, L)`` may use these (and must be positive); by default none, so ``L``
        must be a positive number.

    Returns
    -------
    sympy.Expr
        Built with exact numbers: ``0.5`` is ``Rational(1, 2)``.

    Raises
    ------
    ModelError
        Naming ``where``, the offending token, its 1-based column and a fix; also when a
        limit of :mod:`flatctl.symbolic._bounds` is exceeded (``MAX_NESTING`` levels, numeric
        exponents p/q with ``|p|, q <= MAX_POWER``, ``MAX_BITS`` bits per exact number,
        constant arguments of elementary functions within the double range,
        ``PARSE_SECONDS`` of time) or sympy fails while building a node.

    Examples
    --------
    >>> import sympy as sp
    >>> x, th = sp.symbols("x theta", real=True)
    >>> parse_expression("-x**2 + 0.5*cos(theta)", {"x": x, "theta": th})
    -x**2 + cos(theta)/2
    >>> parse_expression("x^2", {"x": x}, where="demo")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    flatctl.errors.ModelError: demo: '^' is not a power here: '^' at column 2. Fix: ... x**2.
        x^2
         ^
    >>> L = sp.Symbol("L", positive=True)
    >>> parse_expression("sat(x, L) + max(x, 0, theta)", {"x": x, "theta": th, "L": L},
    ...                  parameters=["L"])
    Max(0, theta, x) + Min(L, Max(-L, x))
    """
    return _parse(text, symbols, where, parameters=parameters, check_symbols=True)


def parse_relation(text: str, symbols: Mapping[str, sp.Symbol], *, where: str,
                   refused: Mapping[str, str] | None = None,
                   parameters: Collection[str] = ()) -> sp.Relational:
    """Parse one comparison ``a < b``, ``a <= b``, ``a > b`` or ``a >= b``, never evaluated.

    Parameters
    ----------
    text : str
        Two expressions in the grammar of :func:`parse_expression` joined by exactly
        one of ``<``, ``<=``, ``>``, ``>=``.
    symbols : mapping of str to sympy.Symbol
        The names the relation may use.
    where : str
        Where the text comes from, e.g. ``"model.toml: domain[0]"``; it starts every
        error message.
    refused : mapping of str to str, optional
        Names that are known but not allowed here, with the reason given in the error
        (e.g. ``{"u": "'u' is an input; a domain may use states and parameters only"}``).
    parameters : collection of str
        As in :func:`parse_expression` (the names a ``sat`` limit may use).

    Returns
    -------
    sympy.Relational
        ``StrictLessThan``, ``LessThan``, ``StrictGreaterThan`` or ``GreaterThan``,
        built unevaluated (sympy does not fold ``k > 0`` to ``True`` even when ``k`` is
        positive) with exact numbers; ``str()`` of it parses back to the same relation.

    Raises
    ------
    ModelError
        Naming ``where``, the offending token and its 1-based column: no comparison,
        ``==``, ``!=``, a chain such as ``a < b < c``, a comparison inside parentheses,
        a relation of constants only, or any error of :func:`parse_expression`.

    Examples
    --------
    >>> import sympy as sp
    >>> x, k = sp.Symbol("x", real=True), sp.Symbol("k", positive=True)
    >>> parse_relation("x**2 <= 2*k", {"x": x, "k": k}, where="demo")
    x**2 <= 2*k
    >>> parse_relation("0 < x < 1", {"x": x}, where="demo")  # doctest: +ELLIPSIS
    Traceback (most recent call last):
    ...
    flatctl.errors.ModelError: demo: chained comparisons are not supported: '<' at column 7. ...
        0 < x < 1
              ^
    """
    return _parse_relation(text, symbols, where, MappingProxyType(dict(refused or {})),
                           parameters, check_symbols=True).relation
