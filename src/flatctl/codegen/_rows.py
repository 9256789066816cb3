"""Test rows for generated C and the Python values they must give, shared by the verifier
and the on-target self-test.

A block of rows is ``(X, R, M, DT)`` (states, references, memory, sample times) already
rounded to the precision of the C (so C and Python see exactly the same numbers). Kinds:

- random rows within the law's sampling spans (its operating range);
- the law's edge rows (:attr:`~flatctl.laws.FeedbackLaw.edge_inputs`);
- range rows: one entry (then all entries of a slot) pushed to +-1e308 (double) or
  +-3e38 (float), finite inputs outside any operating range, where the range rule may
  refuse a command;
- bad rows: one NaN or infinite entry in each slot, and dt <= 0 or not finite, with the
  return code each must give.

:func:`expected` evaluates the numpy reference (:func:`flatctl.compile.reference_function`,
with the range rule) on a block; :func:`spread` measures how far the law moves when the
inputs move by a few units in the last place of the precision, which tells rows where the
law is ill-conditioned at that precision (near a switch or a wrap cut) from the others.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..compile import reference_function
from ..errors import CodegenError
from .._c import Precision
from ._templates import CODE

__all__ = ["Block", "Reference", "bad_rows", "edge_rows", "expected", "random_rows",
           "range_rows", "spread", "tolerance"]

#: Relative size (in units of the precision's epsilon) of the input perturbations by
#: which a row counts as ill-conditioned: 16 ulps, above the few ulps a libm or the
#: operation order of the C moves a value.
PERTURB_ULPS = 16.0
#: Perturbations tried per row.
PERTURBATIONS = 24


@dataclass(frozen=True)
class Block:
    """Rows of one entry point: inputs (rounded to the precision) and expected codes."""

    X: np.ndarray
    R: np.ndarray
    M: np.ndarray
    DT: np.ndarray
    codes: np.ndarray | None = None     # bad rows: the return code each must give

    def __len__(self) -> int:
        return len(self.X)

    def take(self, rows) -> Block:
        return Block(self.X[rows], self.R[rows], self.M[rows], self.DT[rows],
                     None if self.codes is None else self.codes[rows])


def _block(law, prec: Precision, X, R, M, DT, codes=None) -> Block:
    n = len(X)
    shaped = [np.asarray(a, float).reshape(n, k) for a, k in
              ((X, len(law.states)), (R, len(law.reference)), (M, len(law.memory)))]
    X, R, M = (prec.rounded(a) for a in shaped)
    return Block(X, R, M, prec.rounded(np.asarray(DT, float)), codes)


def random_rows(law, prec: Precision, rng, n: int) -> Block:
    """Uniform rows in +-``law.span(name)`` for each entry; dt in [1e-3, 0.1]."""
    def draw(names):
        spans = np.array([law.span(nm) for nm in names], float)
        return rng.uniform(-1, 1, (n, len(names))) * spans
    return _block(law, prec, draw(law.state_names), draw(law.reference_names),
                  draw(law.memory_names), rng.uniform(1e-3, 0.1, n))


def edge_rows(law, params, prec: Precision) -> Block:
    """The finite edge rows the law declares (``law.edge_inputs``), or none."""
    nx, nr, nm = len(law.states), len(law.reference), len(law.memory)
    if law.edge_inputs is None:
        return _block(law, prec, np.zeros((0, nx)), np.zeros((0, nr)), np.zeros((0, nm)),
                      np.zeros(0))
    X, R, M = (np.ascontiguousarray(a, dtype=float) for a in law.edge_inputs(law, params))
    if not (X.shape == (len(X), nx) and R.shape == (len(X), nr) and M.shape == (len(X), nm)):
        raise CodegenError(f"The edge inputs of {law.name!r} have shapes {X.shape}, {R.shape}, "
                           f"{M.shape}; expected (n, {nx}), (n, {nr}), (n, {nm}). Fix: the "
                           "law's edge_inputs function.")
    return _block(law, prec, X, R, M, np.full(len(X), 0.01))


def _base(law):
    nx, nr, nm = len(law.states), len(law.reference), len(law.memory)
    return np.full(nx, 0.5), np.full(nr, 0.25), np.full(nm, 0.5), 0.01


def range_rows(law, prec: Precision) -> Block:
    """Finite inputs far outside any operating range: one entry at +-1e308 (float:
    +-3e38) in turn, every entry of a slot at once with alternating signs, and dt."""
    big = 1e308 if prec.name == "double" else 3e38
    rows: list[list[Any]] = []
    sizes = (len(law.states), len(law.reference), len(law.memory))

    def base() -> list[Any]:
        return [np.array(b, float) for b in _base(law)[:3]] + [0.01]

    for slot, size in enumerate(sizes):
        for i in range(size):
            for value in (big, -big):
                row = base()
                row[slot][i] = value
                rows.append(row)
        if size > 1:
            row = base()
            row[slot][:] = big * np.where(np.arange(size) % 2 == 0, 1.0, -1.0)
            rows.append(row)
    if law.memory:
        row = base()
        row[3] = big
        rows.append(row)
    return _stack(law, prec, rows)


def bad_rows(law, prec: Precision) -> Block:
    """Rows that must fail: NaN, +inf, -inf in each entry of each slot, then dt in
    (0, -0.0, -1e-3, NaN, +-inf); ``codes`` holds the return code each must give."""
    rows: list[list[Any]] = []
    codes = []
    slots = ((len(law.states), "ERR_STATE"), (len(law.reference), "ERR_REF"),
             (len(law.memory), "ERR_MEMORY"))
    for slot, (size, code) in enumerate(slots):
        for i in range(size):
            for bad in (math.nan, math.inf, -math.inf):
                row: list[Any] = [np.array(b, float) for b in _base(law)[:3]] + [0.01]
                row[slot][i] = bad
                rows.append(row)
                codes.append(CODE[code])
    if law.memory:
        for dt in (0.0, -0.0, -1e-3, math.nan, math.inf, -math.inf):
            rows.append([*(np.array(b, float) for b in _base(law)[:3]), dt])
            codes.append(CODE["ERR_DT"])
    block = _stack(law, prec, rows)
    return Block(block.X, block.R, block.M, block.DT, np.array(codes, dtype=int))


def _stack(law, prec, rows) -> Block:
    sizes = (len(law.states), len(law.reference), len(law.memory))
    parts = [np.array([r[i] for r in rows], float).reshape(len(rows), k)
             for i, k in enumerate(sizes)]
    return _block(law, prec, parts[0], parts[1], parts[2], np.array([r[3] for r in rows], float))


class Reference:
    """The numpy reference of one entry point in the C's precision: rows (u, m_next), NaN
    where the law gives no command -- a non-finite input or the range rule. For float
    C, where it refuses is decided by the law evaluated in float32 (where float
    overflows and double does not), the values by the law in double."""

    def __init__(self, entry, prec: Precision):
        self.memory = bool(entry.memory)
        law, params = entry.law, entry.compiled.params
        self._ref = reference_function(law, params)
        self._single = (reference_function(law, params, dtype=np.float32)
                        if prec.name == "float" else None)

    def _rows(self, ref, block: Block) -> np.ndarray:
        if self.memory:
            return np.hstack(ref(block.X, block.R, block.M, block.DT))
        return ref(block.X, block.R)

    def __call__(self, block: Block) -> np.ndarray:
        P = self._rows(self._ref, block)
        if self._single is not None and len(block):
            P[~np.isfinite(self._rows(self._single, block)).all(axis=1)] = np.nan
        return P


def expected(entry, block: Block, *, reference=None) -> np.ndarray:
    """The reference (:class:`Reference`) on ``block``; ``reference`` must be one for the
    entry's precision when given (the default is the double one)."""
    from .._c import PRECISIONS
    return (reference or Reference(entry, PRECISIONS["double"]))(block)


def tolerance(P: np.ndarray, prec: Precision, rows=None) -> np.ndarray:
    """Per row and column: the allowed |c - p|. Double: 1e-12 + 1e-12 |p|. Float:
    1e-4 of the column's range over ``rows`` (default all finite rows) of P."""
    from ._sidecar import ATOL, FLOAT_RANGE_TOL, RTOL
    if prec.name == "double":
        return ATOL + RTOL * np.abs(np.nan_to_num(P))
    finite = np.isfinite(P).all(axis=1) if rows is None else rows
    span = np.zeros(P.shape[1])
    if finite.any():
        Q = P[finite]
        span = np.maximum(Q.max(axis=0) - Q.min(axis=0), np.abs(Q).max(axis=0))
    return np.broadcast_to(FLOAT_RANGE_TOL * np.maximum(span, 1e-30), P.shape).copy()


def spread(entry, block: Block, prec: Precision, P: np.ndarray, seed: int = 1,
           reference=None) -> tuple[np.ndarray, np.ndarray]:
    """(low, high): the range of the reference over inputs moved by up to
    :data:`PERTURB_ULPS` units in the last place of the precision (entry by entry,
    relative to max(|value|, 1)), P included; NaN columns stay NaN."""
    rng = np.random.default_rng(seed)
    ref = reference or Reference(entry, prec)
    low, high = P.copy(), P.copy()
    scale = PERTURB_ULPS * prec.eps
    for _ in range(PERTURBATIONS):
        X, R, M = (a + rng.uniform(-1, 1, a.shape) * scale * np.maximum(np.abs(a), 1.0)
                   for a in (block.X, block.R, block.M))
        moved = Block(X, R, M, block.DT * (1 + rng.uniform(-1, 1, block.DT.shape) * scale))
        Q = expected(entry, moved, reference=ref)
        with np.errstate(invalid="ignore"):
            low, high = np.fmin(low, Q), np.fmax(high, Q)
    return low, high
