"""The numerical limits of a law in one precision: how large inputs may be, computed from the
law itself (numpy, in double), not from the C.

- **Shift pairs**: a state and a reference entry that enter the law only through their
  difference (x and x_g of the pose law, x and x_d of the tracker). Found numerically
  (the law is unchanged when both move by the same amount) and confirmed symbolically
  (the expressions are identical after the substitution). Such coordinates may be given
  relative to any origin; in float, give them relative to the goal or reference.
- **Finite up to**: per input, the largest power of ten M such that the law, evaluated
  in the precision (numpy float32 for float), gives a command (no overflow, nothing the
  range rule refuses) for that input at +-M, at every base row (random rows within the
  law's sampling spans).
- **Accurate up to**: per input, the largest power of ten M such that rounding the input
  to the precision at magnitude M moves the command by at most :data:`LIMIT_TOL` of its
  range. For a shift pair both coordinates are moved by M (a translation of the world,
  which leaves the exact law unchanged): the distance from the origin at which the
  precision's resolution starts to cost accuracy. For other inputs the input is set to
  +-M and moved by one unit in the last place.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import sympy as sp

from ..compile import reference_function
from ..symbolic import as_sympy
from .._c import Precision

__all__ = ["LIMIT_TOL", "float_estimate", "numerical_limits", "shift_pairs"]

#: Accuracy that defines "accurate up to": this fraction of the command's range.
LIMIT_TOL = 1e-4
_BASE_ROWS = 32


def _base(law, seed: int = 7):
    rng = np.random.default_rng(seed)
    draw = [rng.uniform(-1, 1, (_BASE_ROWS, len(g))) * np.array([law.span(s.name) for s in g])
            for g in (law.states, law.reference, law.memory)]
    return [d.reshape(_BASE_ROWS, len(g)) for d, g in
            zip(draw, (law.states, law.reference, law.memory))] + [np.full(_BASE_ROWS, 0.01)]


def _evaluator(law, params, dtype=np.float64):
    ref = reference_function(law, params, dtype=dtype)

    def evaluate(rows):
        X, R, M, DT = rows
        if law.memory:
            return np.hstack(ref(X, R, M, DT))
        return ref(X, R)
    return evaluate


def _only_as_difference(exprs, s, r) -> bool:
    """True when ``s`` and ``r`` occur in ``exprs`` only as ``c*s - c*r`` inside sums."""
    stack = [as_sympy(e) for e in exprs]
    while stack:
        e = stack.pop()
        if e in (s, r):
            return False
        args = list(e.args)
        if isinstance(e, sp.Add):
            coeff = {}
            for a in args:
                c, rest = a.as_coeff_Mul()
                if rest in (s, r):
                    coeff[rest] = (c, a)
            if len(coeff) == 2 and coeff[s][0] == -coeff[r][0]:
                args = [a for a in args if a not in (coeff[s][1], coeff[r][1])]
        stack.extend(args)
    return True


def shift_pairs(law, params) -> tuple[tuple[str, str], ...]:
    """(state, reference) name pairs that enter ``law`` only as their difference.

    Found numerically (the law is unchanged when both move by the same amount) and
    confirmed symbolically (every occurrence is inside a sum ``c*s - c*r``).

    Examples
    --------
    >>> from flatctl.compile import PoseController
    >>> pose = PoseController()
    >>> shift_pairs(pose.law, pose.params)
    (('x', 'x_g'), ('y', 'y_g'))
    """
    evaluate = _evaluator(law, params)
    rows = _base(law)
    P = evaluate(rows)
    exprs = (*law.exprs, *law.memory_next)
    found = []
    for i, s in enumerate(law.states):
        for j, r in enumerate(law.reference):
            moved = [a.copy() for a in rows]
            moved[0][:, i] += 0.375
            moved[1][:, j] += 0.375
            if not np.allclose(evaluate(moved), P, rtol=1e-9, atol=1e-9, equal_nan=True):
                continue
            if _only_as_difference(exprs, s, r):
                found.append((s.name, r.name))
    return tuple(found)


def _scan(test, top: int, stride: int = 8) -> int | None:
    """Largest k in 0..top with test(10**k) true for every k up to it, or None: strides
    of ``stride`` decades, then decade by decade in the stride that failed (the limits
    are monotone in practice, so this is the linear scan at a fraction of its cost)."""
    if not test(1.0):
        return None
    good = 0
    while good < top:
        nxt = min(good + stride, top)
        if test(10.0**nxt):
            good = nxt
            continue
        for k in range(good + 1, nxt):
            if not test(10.0**k):
                return k - 1
        return nxt - 1
    return good


def numerical_limits(law, params, prec: Precision, pairs=None) -> list[dict]:
    """Per input (a shift pair counts as one): ``{"inputs", "how", "finite_up_to",
    "accurate_up_to"}``, limits as powers of ten (None: not even at 1)."""
    pairs = shift_pairs(law, params) if pairs is None else pairs
    evaluate, single = _evaluator(law, params), _evaluator(law, params, prec.numpy)
    base = _base(law)
    P0 = evaluate(base)
    ok0 = np.isfinite(P0).all(axis=1)
    span = np.ptp(P0[ok0], axis=0) if ok0.any() else np.ones(P0.shape[1])
    tol = LIMIT_TOL * np.maximum(span, 1e-12)
    top = int(np.log10(prec.largest))
    partner = dict(pairs)
    paired = set(partner.values())
    sign = np.where(np.arange(_BASE_ROWS) % 2 == 0, 1.0, -1.0)
    slots = [(0, law.state_names), (1, law.reference_names), (2, law.memory_names)]
    entries = [(slot, i, n) for slot, names in slots for i, n in enumerate(names)
               if n not in paired] + ([(3, 0, "dt")] if law.memory else [])
    out = []
    for slot, i, nm in entries:
        def put(rows, value, slot=slot, i=i):
            new = [a.copy() for a in rows]
            if slot == 3:
                new[3] = np.abs(value) * np.ones(_BASE_ROWS)
            else:
                new[slot][:, i] = value
            return new

        def finite(m, put=put):
            return bool(np.isfinite(single(put(base, m * sign))).all())

        if nm in partner:
            j = law.reference_names.index(partner[nm])

            def translated(m, i=i, j=j):
                moved = [a.copy() for a in base]
                moved[0][:, i] += m
                moved[1][:, j] += m
                P = evaluate([prec.rounded(a) for a in moved])
                return bool(np.all(np.abs(P[ok0] - P0[ok0]) <= tol))
            names, how = [nm, partner[nm]], "translation"
            accurate: Callable[[float], bool] = translated
        else:
            def rounded(m, put=put, slot=slot, i=i):
                at = [prec.rounded(a) for a in put(base, m * sign)]
                up = [a.copy() for a in at]
                if slot == 3:
                    up[3] = prec.rounded(at[3] * (1 + 2 * prec.eps))
                else:
                    up[slot][:, i] = prec.rounded(at[slot][:, i] * (1 + 2 * prec.eps))
                P, Q = evaluate(at), evaluate(up)
                good = np.isfinite(P).all(axis=1)
                return bool(good.all() and np.all(np.abs(P - Q) <= tol))
            names, how = [nm], "value"
            accurate = rounded
        fin = _scan(finite, top) if how == "value" else top
        bound = 10.0 ** (fin if fin is not None else -1)
        acc = _scan(lambda m, bound=bound, accurate=accurate: m <= bound and accurate(m), top)
        out.append({"inputs": names, "how": how, "finite_up_to": fin, "accurate_up_to": acc})
    return out


def float_estimate(law, params, rows: int = 4000, seed: int = 9) -> dict:
    """The law in float32 (numpy, operation by operation) against double on random rows
    within its sampling spans: ``{"rows", "max_error_of_range", "ill_conditioned"}`` --
    an estimate from Python of what float C gives (``verify_c`` measures the C itself).

    The error is max |float - double| over each output's range, on the rows where the
    double law moves by at most :data:`LIMIT_TOL` of the range when the inputs move by
    16 float ulps; ``ill_conditioned`` is the fraction of the other rows (a switch or a
    wrap cut within float resolution, where float and double may decide differently).
    """
    rng = np.random.default_rng(seed)
    draw = [rng.uniform(-1, 1, (rows, len(g))) * np.array([law.span(s.name) for s in g])
            for g in (law.states, law.reference, law.memory)]
    base = [prec_round(d.reshape(rows, len(g))) for d, g in
            zip(draw, (law.states, law.reference, law.memory))]
    base.append(prec_round(rng.uniform(1e-3, 0.1, rows)))
    double, single = _evaluator(law, params), _evaluator(law, params, np.float32)
    P, Q = double(base), single(base)
    ok = np.isfinite(P).all(axis=1) & np.isfinite(Q).all(axis=1)
    span = np.maximum(np.ptp(P[ok], axis=0), 1e-30) if ok.any() else np.ones(P.shape[1])
    moved = []
    for d in (-1.0, 1.0):
        shifted = [a + d * 16 * 2.0**-23 * np.maximum(np.abs(a), 1.0) for a in base[:3]]
        moved.append(np.abs(double([*shifted, base[3]]) - P))
    steady = ok & ((np.fmax(*moved) / span).max(axis=1) <= LIMIT_TOL)
    err = np.abs(Q - P) / span
    return {"rows": int(rows), "max_error_of_range": float(err[steady].max(initial=0.0)),
            "ill_conditioned": float(1 - steady.sum() / max(ok.sum(), 1))}


def prec_round(a):
    """``a`` rounded to float32, as float64."""
    return np.asarray(a, float).astype(np.float32).astype(float)
