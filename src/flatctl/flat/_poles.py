"""Desired poles as checked numbers: from sequences, from a damping ratio and natural
frequency, and from text.

Owns the checks every pole set passes before gains are designed from it: numbers (no
bool, no text), finite, a count equal to the channel's order when given, complex poles in
conjugate pairs made exact (partners within ``CONJ_RTOL``), and Re p < 0 unless
``allow_unstable``; one flat sequence is one channel, a sequence of sequences one per
channel. The poles of ``s^2 + 2 zeta omega_n s + omega_n^2`` are
``-zeta omega_n ± omega_n sqrt(zeta^2 - 1)`` (a real pair for zeta >= 1, else
``-zeta omega_n ± i omega_n sqrt(1 - zeta^2)``) with omega_n > 0 and zeta >= 0 (zeta = 0
only with ``allow_unstable``) (:func:`poles_from_damping`). :func:`parse_poles` reads
comma-separated pole text, never evaluated, within ``MAX_POLES`` items of
``MAX_ITEM_CHARS`` characters.
"""

from __future__ import annotations

import cmath
import math
from collections.abc import Sequence
from typing import Any, cast

import numpy as np

from ..errors import PoleError

__all__ = ["MAX_ITEM_CHARS", "MAX_POLES", "parse_poles", "poles_from_damping"]

#: A complex pole and its partner may differ from exact conjugates by this (relative).
CONJ_RTOL = 1e-9
#: Limits of the text parser (the CLI reads untrusted text).
MAX_POLES = 64
MAX_ITEM_CHARS = 64

_TEXT = (str, bytes)


def _fmt(p: complex) -> str:
    p = complex(p)
    return f"{p.real:g}" if p.imag == 0 else f"({p.real:g}{p.imag:+g}j)"


def _as_number(value: object, where: str) -> complex:
    bad = isinstance(value, (*_TEXT, bool, np.bool_))
    try:
        z = None if bad else complex(cast(Any, value))  # refused at run time if no number
    except (TypeError, ValueError):
        z = None
    if z is None:
        raise PoleError(f"{where}: expected a number, got {type(value).__name__} {value!r}. "
                        "Fix: give int, float or complex values such as -2 or -1+1j "
                        "(text goes through parse_poles).")
    if not cmath.isfinite(z):
        raise PoleError(f"{where}: got the non-finite value {value!r}. Fix: give finite "
                        "numbers.")
    if not math.isfinite(abs(z)):
        raise PoleError(f"{where}: |{value!r}| overflows the range of a double. Fix: rescale "
                        "time (e.g. s -> ms) so that the numbers are moderate.")
    return z


def _checked_order(order: object, where: str) -> int | None:
    """None, or a channel order: an int >= 1 (a bool or a float is refused)."""
    if order is None:
        return None
    if isinstance(order, (bool, np.bool_)) or not isinstance(order, (int, np.integer)) \
            or order < 1:
        raise PoleError(f"{where}: an order is an int >= 1; got {type(order).__name__} "
                        f"{order!r}. Fix: give the number of poles of the channel, e.g. 2.")
    return int(order)


def _checked_flag(allow_unstable: object) -> bool:
    if not isinstance(allow_unstable, (bool, np.bool_)):
        raise PoleError(f"allow_unstable must be True or False; got "
                        f"{type(allow_unstable).__name__} {allow_unstable!r}. Fix: pass a "
                        "bool.")
    return bool(allow_unstable)


def _finite(values: tuple[float, ...], what: str, given: object) -> tuple[float, ...]:
    """``values`` if all are finite; else the overflow as a PoleError."""
    if not all(math.isfinite(v) for v in values):
        raise PoleError(f"{what} from {given!r} overflow the range of a double: "
                        f"{tuple(values)}. Fix: rescale time (e.g. s -> ms) so that the "
                        "poles (and their product) stay moderate.")
    return values


def _unpaired(p: complex, poles: list[complex], where: str) -> PoleError:
    c = _fmt(p.conjugate())
    return PoleError(f"{where}: the complex pole {_fmt(p)} has no conjugate {c} in "
                     f"{[_fmt(q) for q in poles]}; complex poles must come in conjugate "
                     f"pairs for the gains to be real. Fix: add {c} or make the pole real.")


def _pair_conjugates(poles: list[complex], where: str) -> list[complex]:
    """Make conjugate pairs exact; refuse a complex pole without its partner."""
    out = [complex(p.real, 0.0) if abs(p.imag) <= CONJ_RTOL * abs(p) else p for p in poles]
    free = [i for i, p in enumerate(out) if p.imag < 0]
    for i, p in enumerate(out):
        if p.imag > 0:
            j = next((j for j in free if abs(out[j] - p.conjugate()) <= CONJ_RTOL * abs(p)),
                     None)
            if j is None:
                raise _unpaired(p, poles, where)
            free.remove(j)
            mean = p / 2 + out[j].conjugate() / 2  # halves first: no overflow near 1e308
            out[i], out[j] = mean, mean.conjugate()
    if free:
        raise _unpaired(out[free[0]], poles, where)
    return out


def _checked_dt(dt: object) -> float | None:
    if dt is None:
        return None
    if isinstance(dt, bool) or not isinstance(dt, (int, float, np.floating)) or not (
            0 < float(dt) < math.inf):
        raise PoleError(f"dt (the sample time of discrete error dynamics) must be a number "
                        f"> 0 or None; got {dt!r}. Fix: e.g. dt=0.1.")
    return float(dt)


def _checked_poles(poles: object, order: int | None, allow_unstable: bool,
                   where: str = "poles", dt: float | None = None) -> list[complex]:
    if isinstance(poles, _TEXT) or not hasattr(poles, "__iter__"):
        raise PoleError(f"{where}: expected a sequence of numbers, got {type(poles).__name__} "
                        f"{poles!r}. Fix: give a list such as [-1, -2]; for text such as "
                        "'-1+1j,-1-1j' use parse_poles(text).")
    items = list(poles)
    order, allow_unstable = _checked_order(order, where), _checked_flag(allow_unstable)
    if not items:
        raise PoleError(f"{where}: the pole list is empty; a channel of order r needs r >= 1 "
                        "poles. Fix: give one pole per derivative of the error, e.g. [-1, -2].")
    if order is not None and len(items) != order:
        raise PoleError(f"{where}: order={order} needs {order} poles, got {len(items)}: "
                        f"{items!r}. Fix: give exactly {order} poles.")
    values = _pair_conjugates([_as_number(v, f"{where}[{i}]") for i, v in enumerate(items)],
                              where)
    if dt is not None:      # discrete error dynamics: decay inside the unit circle
        outside = [p for p in values if abs(p) >= 1]
        if outside and not allow_unstable:
            p = outside[0]
            raise PoleError(f"{where}: the pole {_fmt(p)} has |z| = {abs(p):g} >= 1, so the "
                            f"discrete error dynamics (dt = {dt:g} s) would not decay. Fix: "
                            f"choose |z| < 1 (e.g. z = exp(s dt) of a continuous pole s: "
                            f"{math.exp(-1.0 * dt):.4g} for s = -1) or pass "
                            "allow_unstable=True.")
        return values
    unstable = [p for p in values if p.real >= 0]
    if unstable and not allow_unstable:
        p = unstable[0]
        raise PoleError(f"{where}: the pole {_fmt(p)} has Re = {p.real:g} >= 0, so the error "
                        "dynamics (3.5) would not decay. Fix: choose Re < 0 (e.g. "
                        f"{_fmt(complex(-abs(p.real) or -1.0, p.imag))}) or pass "
                        "allow_unstable=True.")
    return values


def _checked_sets(pole_sets: object, orders: Sequence[int] | None,
                  allow_unstable: bool, dt: float | None = None) -> list[list[complex]]:
    sets = [] if isinstance(pole_sets, _TEXT) else list(cast(Any, pole_sets))
    if isinstance(orders, _TEXT) or (orders is not None and not hasattr(orders, "__len__")):
        raise PoleError(f"orders must be a list of ints, one per channel; got "
                        f"{type(orders).__name__} {orders!r}. Fix: e.g. orders=[2, 1].")
    if not sets or (orders is not None and len(orders) != len(sets)):
        raise PoleError(f"expected one pole set per output channel (and one order each if "
                        f"given), got {pole_sets!r} (empty or not matching orders={orders!r})."
                        " Fix: e.g. [[-1, -2], [-3]] with orders=[2, 1].")
    return [_checked_poles(s, None if orders is None else orders[i], allow_unstable,
                           f"channel {i} poles", dt) for i, s in enumerate(sets)]


def _checked_damping(zeta: object, omega_n: object, allow_unstable: bool) -> tuple[float, float]:
    z, w = _as_number(zeta, "zeta"), _as_number(omega_n, "omega_n")
    allow_unstable = _checked_flag(allow_unstable)
    problem = ("must be real" if z.imag or w.imag else
               "needs omega_n > 0" if w.real <= 0 else
               "needs zeta >= 0 (negative damping grows)" if z.real < 0 else
               "puts both poles on the imaginary axis (undamped, not decaying); pass "
               "allow_unstable=True to accept it" if z.real == 0 and not allow_unstable else "")
    if problem:
        raise PoleError(f"zeta={zeta!r}, omega_n={omega_n!r}: {problem}. Fix: give "
                        "0 < zeta (e.g. 0.7) and omega_n > 0 in rad/s (e.g. 2.0).")
    return z.real, w.real


def poles_from_damping(zeta: float, omega_n: float, *,
                       allow_unstable: bool = False) -> tuple[complex, complex]:
    """The two poles of ``s^2 + 2 zeta omega_n s + omega_n^2`` (input for design_gains).

    Examples
    --------
    >>> poles_from_damping(0.6, 5.0)
    ((-3+4j), (-3-4j))
    >>> poles_from_damping(1.25, 4.0)
    ((-2+0j), (-8+0j))
    """
    z, w = _checked_damping(zeta, omega_n, allow_unstable)
    if z >= 1:
        root = w * math.sqrt(z * z - 1.0)
        fast, slow = _finite((-z * w + root, -z * w - root), "the poles", (zeta, omega_n))
        return (complex(fast, 0.0), complex(slow, 0.0))
    re, im = _finite((-z * w, w * math.sqrt(1.0 - z * z)), "the poles", (zeta, omega_n))
    return (complex(re, im), complex(re, -im))


def _channels(obj: object, what: str) -> list:
    """One flat sequence of numbers is one channel; a sequence of sequences is several."""
    if isinstance(obj, _TEXT) or not hasattr(obj, "__iter__"):
        raise PoleError(f"{what}: expected numbers, got {type(obj).__name__} {obj!r}. Fix: "
                        "give e.g. [-1, -2] or [[-1, -2], [-3]]; text goes to parse_poles.")
    items = list(obj)
    kinds = {isinstance(i, (list, tuple, np.ndarray)) and np.ndim(i) >= 1 for i in items}
    if kinds == {True, False}:
        raise PoleError(f"{what}: {obj!r} mixes numbers and lists. Fix: give one flat list "
                        "(one channel) or a list of lists (one per channel).")
    return [list(i) for i in items] if kinds == {True} else [items]


def parse_poles(text: str) -> list[complex]:
    """Parse comma-separated pole literals such as ``'-1+1j, -1-1j, -2'``; never evaluates.

    Each item, spaces removed, is read by Python's :class:`complex`; at most ``MAX_POLES``
    items of at most ``MAX_ITEM_CHARS`` characters; non-finite values are refused.

    Examples
    --------
    >>> parse_poles("-1+1j, -1-1j, -2")
    [(-1+1j), (-1-1j), (-2+0j)]
    """
    if not isinstance(text, str):
        raise PoleError(f"parse_poles expects text, got {type(text).__name__} {text!r}. "
                        "Fix: pass a string such as '-1,-2'.")
    items = text.split(",")
    if len(items) > MAX_POLES:
        raise PoleError(f"{len(items)} poles given; at most {MAX_POLES} are accepted. Fix: "
                        "give fewer poles.")
    out = []
    for i, raw in enumerate(items):
        item = "".join(raw.split())
        if len(item) > MAX_ITEM_CHARS:
            raise PoleError(f"pole item {i} is {len(item)} characters long (at most "
                            f"{MAX_ITEM_CHARS}): {item[:MAX_ITEM_CHARS]!r}... Fix: shorten it.")
        try:
            z = complex(item)
        except ValueError:
            z = None
        if z is None or not cmath.isfinite(z):
            raise PoleError(f"pole item {i} {raw.strip()!r} is not a finite number. Fix: "
                            "write poles like -2 or -1+1j, separated by commas.")
        out.append(z)
    return out
