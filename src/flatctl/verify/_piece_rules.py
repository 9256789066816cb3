"""Exact case splits of piecewise terms: on which piece each term takes which value.

A piecewise term is decided by the sign of one switching function s of its arguments:

==============  ==============  ======================================================
term            switch s        value on each piece
==============  ==============  ======================================================
|a|             a               a on s >= 0; -a on s <= 0
max(a, b, ...)  a - b           max(a, ...) on s >= 0; max(b, ...) on s <= 0
min(a, b, ...)  a - b           min(b, ...) on s >= 0; min(a, ...) on s <= 0
sign(a)         a               1 on s > 0; -1 on s < 0; 0 on s = 0
Heaviside(a)    a               1 on s > 0; 0 on s < 0; H(0) (its second argument) on s = 0
==============  ==============  ======================================================

(a, b the arguments in sympy's order). The saturation sat(u, L) = min(max(u, -L), L) of
:func:`flatctl.symbolic.saturate` is two of them: max(u, -L) on the sign of u + L, then
min(., L) on the sign of u - L. A continuous term (|a|, max, min) splits the domain into
the closed pieces s >= 0 and s <= 0 (both values agree on s = 0); sign and Heaviside into
s > 0, s < 0 and s = 0. The pieces cover the domain by construction.

This module states the rules (:func:`switch`, :func:`value_on`, :func:`on_piece`,
:func:`piece_domain`); the search (:mod:`flatctl.verify._piecewise`) and the checker
(:mod:`flatctl.verify._piecewise_check` and the zero-set replay) both read them, and the
checker recomputes every piece's expression and domain from the split alone.
"""

from __future__ import annotations

import dataclasses

import sympy as sp

from ._fact_types import Domain, _same

__all__ = ["PIECES", "PIECEWISE", "innermost_atom", "on_piece", "piece_domain", "switch",
           "value_on"]

#: The piecewise functions split here.
PIECEWISE = (sp.Abs, sp.Max, sp.Min, sp.sign, sp.Heaviside)
#: kind -> the relations ``s REL 0`` of its pieces, in the order of a split's children.
PIECES = {"closed": (">=", "<="), "open": (">", "<", "==")}
_FLIP = {">=": "<=", "<=": ">=", ">": "<", "<": ">", "==": "=="}
#: Most rounds of replacement (a term's value may be another decided term).
_ROUNDS = 8


def switch(atom: sp.Expr) -> tuple[sp.Expr, str] | None:
    """(s, kind) of a piecewise term, or None when it is not one."""
    if isinstance(atom, sp.Abs):
        return atom.args[0], "closed"
    if isinstance(atom, (sp.Max, sp.Min)) and len(atom.args) >= 2:
        return sp.expand(atom.args[0] - atom.args[1]), "closed"
    if isinstance(atom, (sp.sign, sp.Heaviside)):
        return atom.args[0], "open"
    return None


def value_on(atom: sp.Expr, s: sp.Expr, rel: str) -> sp.Expr | None:
    """The value of ``atom`` where ``s REL 0``, when its switch is s or -s; else None."""
    got = switch(atom)
    if got is None:
        return None
    t, kind = got
    if _same(t, s):
        r = rel
    elif _same(t, -s):
        r = _FLIP[rel]
    else:
        return None
    if kind == "closed":
        upper = r in (">=", ">", "==")       # t >= 0
        if isinstance(atom, sp.Abs):
            return t if upper else -t
        args = list(atom.args)
        drop = 1 if upper == isinstance(atom, sp.Max) else 0
        return atom.func(*(a for i, a in enumerate(args) if i != drop))
    if r in (">=", "<="):
        return None
    if isinstance(atom, sp.sign):
        return {">": sp.Integer(1), "<": sp.Integer(-1), "==": sp.Integer(0)}[r]
    return {">": sp.Integer(1), "<": sp.Integer(0)}.get(r, sp.Heaviside(0, *atom.args[1:]))


def _atoms(expr: sp.Expr) -> list[sp.Expr]:
    return sorted((a for a in sp.preorder_traversal(expr) if isinstance(a, PIECEWISE)
                   and switch(a) is not None), key=sp.default_sort_key)


def innermost_atom(expr: sp.Expr) -> sp.Expr | None:
    """The first piecewise term of ``expr`` whose arguments hold no piecewise term."""
    for a in _atoms(expr):
        if not any(isinstance(b, PIECEWISE) for arg in a.args
                   for b in sp.preorder_traversal(arg)):
            return a
    return None


def splits(expr: sp.Expr, s: sp.Expr) -> bool:
    """Some piecewise term of ``expr`` is decided by the sign of ``s``."""
    return any(value_on(a, s, ">=") is not None or value_on(a, s, ">") is not None
               for a in _atoms(expr))


def on_piece(expr: sp.Expr, s: sp.Expr, rel: str) -> sp.Expr:
    """``expr`` with every piecewise term decided by ``s REL 0`` replaced by its value."""
    def decided(a):
        return isinstance(a, PIECEWISE) and value_on(a, s, rel) is not None

    out = sp.sympify(expr)
    for _ in range(_ROUNDS):
        new = out.replace(decided, lambda a: value_on(a, s, rel))
        if new == out:
            break
        out = new
    return out


def _affine_in_one(s: sp.Expr) -> tuple[sp.Symbol, sp.Expr, sp.Expr] | None:
    """(v, a, b) numbers a != 0, b with s == a*v + b, else None."""
    syms = s.free_symbols
    if len(syms) != 1:
        return None
    (v,) = tuple(syms)
    try:
        poly = sp.Poly(s, v)
    except sp.PolynomialError:
        return None
    if poly.degree() != 1:
        return None
    a, b = poly.all_coeffs()
    if not (a.is_number and b.is_number and a.is_real and b.is_real and a != 0):
        return None
    return v, a, b


def piece_domain(domain: Domain, s: sp.Expr, rel: str) -> Domain | None:
    """``domain`` with ``s REL 0`` added (a constraint; the interval of a symbol when s is
    affine in it); None when the piece is empty (its interval is)."""
    cons, strict = list(domain.constraints), list(domain.strict)
    if rel == ">=":
        cons.append(s)
    elif rel == "<=":
        cons.append(-s)
    elif rel == ">":
        strict.append(s)
    elif rel == "<":
        strict.append(-s)
    else:
        cons += [s, -s]
    bounds = dict(domain.bounds)
    affine = _affine_in_one(s)
    if affine is not None:
        v, a, b = affine
        root = -b / a
        lo, hi = domain.interval(v)
        # s REL 0 as a relation of v to the root: v >= root ("up"), v <= root, or v = root
        r = _FLIP[rel] if bool(a < 0) else rel
        if r in (">=", ">", "==") and (lo == -sp.oo or bool(root > lo)):
            lo = root
        if r in ("<=", "<", "==") and (hi == sp.oo or bool(root < hi)):
            hi = root
        if lo != -sp.oo and hi != sp.oo and bool(lo > hi):
            return None
        if (r == ">" and hi != sp.oo and bool(hi <= root)) or \
                (r == "<" and lo != -sp.oo and bool(lo >= root)):
            return None     # v > root with v <= hi <= root, or v < root with v >= lo >= root
        bounds[v] = (lo, hi)
    return dataclasses.replace(domain, bounds=bounds, constraints=tuple(cons),
                               strict=tuple(strict),
                               description=f"{domain.description}, on {sp.sstr(s)} {rel} 0")
