"""Exact geometry of the branch and bound: boxes of Fractions, the bisection rule, the
depth-first search and its exact replay.

Owns the rule -- a box is halved across its widest side (the lowest index on ties) --
and both of its uses: :func:`_branch_and_bound` (the search: the decided leaves in
depth-first order, or why not: too many boxes, the deadline, a box undecided at the
smallest width, or a refuted midpoint) and :func:`_replay` (the checker: the leaves and
the covered part partition the root under the same rule, in exact rational arithmetic).
Also the shape check of listed leaves, the ball test (a box lies in the Euclidean ball
|x - c| <= r when its farthest corner does), a box's faces, and the dyadic rounding of a
float, floor(x 2^b) / 2^b.
"""

from __future__ import annotations

import math
import time
from fractions import Fraction

from ..errors import InputError
from ._box_certificates import _box_json
from ._interval import to_fraction


def _as_box(box, variables):
    out = tuple((to_fraction(box[v][0]), to_fraction(box[v][1])) for v in variables)
    if any(lo > hi for lo, hi in out):
        raise InputError(f"empty box {out}")
    return out


def _as_point(point, variables):
    return tuple(to_fraction(point[v]) for v in variables)


def _bisect(b):
    i = max(range(len(b)), key=lambda k: (b[k][1] - b[k][0], -k))
    lo, hi = b[i]
    mid = (lo + hi) / 2
    return b[:i] + ((lo, mid),) + b[i + 1:], b[:i] + ((mid, hi),) + b[i + 1:]


def _width(b):
    return max(hi - lo for lo, hi in b)


def _within(inner, outer):
    return all(olo <= ilo and ihi <= ohi for (ilo, ihi), (olo, ohi) in zip(inner, outer))


def _ball_test(center, radius):
    if radius is None:
        return lambda b: False
    r2 = radius * radius
    return lambda b: sum(max((lo - c) ** 2, (hi - c) ** 2)
                         for (lo, hi), c in zip(b, center)) <= r2


def _malformed(root, leaves, prec):
    """Why the leaves cannot be checked (wrong shape, not exact, degenerate), or None."""
    if not (isinstance(prec, int) and 10 <= prec <= 100000):
        return f"precision {prec!r} out of range"
    for leaf in leaves:
        if len(leaf) != len(root) or not all(
                isinstance(lo, Fraction) and isinstance(hi, Fraction)
                and (lo < hi or (lo == hi and rlo == rhi))
                for (lo, hi), (rlo, rhi) in zip(leaf, root)):
            return f"malformed leaf {leaf!r}"
    return None


def _replay(root, leaves, covered):
    """None if the leaves (depth-first order) and ``covered`` partition ``root`` under the
    bisection rule, else the reason. Exact rational arithmetic throughout."""
    pos, stack = 0, [root]
    while stack:
        b = stack.pop()
        if covered(b):
            continue
        nxt = leaves[pos] if pos < len(leaves) else None
        if nxt == b:
            pos += 1
        elif nxt is not None and _within(nxt, b):
            left, right = _bisect(b)
            stack += [right, left]
        else:
            return f"the box {[[str(v) for v in s] for s in b]} is covered by no leaf"
    return None if pos == len(leaves) else f"{len(leaves) - pos} leaves outside the bisection"


def _branch_and_bound(root, decide, covered, *, deadline, max_boxes, refute=None, depth=40):
    """Depth-first bisection; (leaves, "") or (None, reason). ``refute(box)`` may prove the
    claim false at a point of an undecided box (the search then stops at once)."""
    floor = _width(root) / 2 ** depth
    stack, leaves, count = [root], [], 0
    while stack:
        count += 1
        if count > max_boxes:
            return None, f"more than {max_boxes} boxes"
        if deadline is not None and time.monotonic() > deadline:
            return None, f"deadline exceeded after {count} boxes"
        b = stack.pop()
        if covered(b):
            continue
        if decide(b):
            leaves.append(b)
            continue
        if _width(b) <= floor:
            return None, f"undecided at the smallest width near {[float(lo) for lo, _ in b]}"
        if refute is not None and refute(b):
            return None, f"the claim fails at the midpoint of {_box_json(b)}"
        left, right = _bisect(b)
        stack += [right, left]
    return leaves, ""


def _face(root, axis, side):
    v = root[axis][side]
    return root[:axis] + ((v, v),) + root[axis + 1:]


def _center_inside(center, box):
    return all(lo < v < hi for v, (lo, hi) in zip(center, box))


def _dyadic_floor(x: float, bits=20) -> Fraction:
    return Fraction(math.floor(x * 2 ** bits), 2 ** bits)
