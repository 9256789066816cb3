"""Desired poles -> gains of the tracking law (3.4), checked on the error dynamics (3.5).

With the law (3.4), ``w_i = w_{i,d} - sum_{j<r} k_{i,j} e_i^(j)``, each output channel i
of the flat system (3.3) obeys the error dynamics (3.5),
``e_i^(r) + k_{i,r-1} e_i^(r-1) + ... + k_{i,0} e_i = 0``, whose characteristic polynomial
``s^r + k_{r-1} s^(r-1) + ... + k_0`` is set to ``prod(s - p)`` over the channel's desired
poles p: ``k_j`` multiplies ``e^(j)`` (index 0 is the position gain); orders may differ.

Owns the gains of one channel (:func:`gains_from_poles`), of several
(:func:`gains_from_pole_sets`), of ``s^2 + 2 zeta omega_n s + omega_n^2``
(:func:`gains_from_damping`: ``(omega_n^2, 2 zeta omega_n)``), and the checked design
:func:`design_gains` -> :class:`GainDesign` (the gains, the error dynamics as a
``control.StateSpace`` and python-control's closed-loop poles with both numbers of the
check of :mod:`._gain_check`). The poles are checked by :mod:`._poles`; the StateSpace is
built by :mod:`._error_dynamics`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PoleError
from ..symbolic import short
from ._error_dynamics import _char_poly, error_dynamics
from ._gain_check import COEF_RTOL, check_gains
from ._poles import (
    _channels,
    _checked_damping,
    _checked_dt,
    _checked_poles,
    _checked_sets,
    _finite,
    _fmt,
)

if TYPE_CHECKING:  # python-control and SciPy load on first use (CLI start-up)
    import control

__all__ = ["GainDesign", "design_gains", "gains_from_damping", "gains_from_pole_sets",
           "gains_from_poles"]


def _gains_of(poles: Sequence[complex], where: str = "poles") -> tuple[float, ...]:
    with np.errstate(over="ignore", invalid="ignore"):
        gains = tuple(float(c) for c in _char_poly(poles)[:0:-1])
    if len(gains) != len(poles):  # a pole whose square overflowed to nan was skipped
        gains = (math.nan,)
    return _finite(gains, f"{where}: the gains", [_fmt(p) for p in poles])


def gains_from_poles(poles: Sequence[complex], *, order: int | None = None,
                     allow_unstable: bool = False, dt: float | None = None
                     ) -> tuple[float, ...]:
    """Gains ``(k_0, ..., k_{r-1})`` of one channel of (3.5) with the given poles.

    Parameters
    ----------
    poles : sequence of int, float or complex
        The r desired poles; complex ones in conjugate pairs; repeats allowed.
    order : int, optional
        The channel order r; if given, ``len(poles)`` must equal it.
    allow_unstable : bool, default False
        Accept poles with Re >= 0 (with ``dt``: |z| >= 1).
    dt : float, optional
        Discrete error dynamics of a discrete-time model (sample time, s): the poles are
        z-plane poles, |z| < 1.

    Returns
    -------
    tuple of float
        ``k_j`` multiplies ``e^(j)``: ``prod(s - p) = s^r + k_{r-1} s^(r-1) + ... + k_0``.

    Raises
    ------
    PoleError
        Empty, non-numeric (bools included), non-finite, unpaired complex or (unless
        allowed) unstable poles, a count different from ``order`` (an int), or gains that
        overflow the range of a double (e.g. ``[-1e308, -1e308]``).

    Examples
    --------
    >>> gains_from_poles([-1, -2])
    (2.0, 3.0)
    >>> gains_from_poles([-2, -2])
    (4.0, 4.0)
    >>> gains_from_poles([-1 + 1j, -1 - 1j])
    (2.0, 2.0)
    >>> gains_from_poles([-1, -2, -3], order=3)
    (6.0, 11.0, 6.0)
    """
    return _gains_of(_checked_poles(poles, order, allow_unstable, dt=_checked_dt(dt)))


def gains_from_pole_sets(pole_sets: Sequence[Sequence[complex]], *,
                         orders: Sequence[int] | None = None,
                         allow_unstable: bool = False) -> tuple[tuple[float, ...], ...]:
    """Per-output form of :func:`gains_from_poles`: one pole set (any order) per channel.

    ``orders``, if given, is checked against the number of poles of each channel.

    Examples
    --------
    >>> gains_from_pole_sets([[-1, -2], [-1, -2, -3]], orders=[2, 3])
    ((2.0, 3.0), (6.0, 11.0, 6.0))
    """
    return tuple(_gains_of(s, f"channel {i} poles")
                 for i, s in enumerate(_checked_sets(pole_sets, orders, allow_unstable)))


def gains_from_damping(zeta: float, omega_n: float, *,
                       allow_unstable: bool = False) -> tuple[float, float]:
    """Gains ``(omega_n**2, 2 zeta omega_n)`` of ``s^2 + 2 zeta omega_n s + omega_n^2``.

    Raises
    ------
    PoleError
        Non-numeric (bools included) or non-finite values, ``omega_n <= 0``, ``zeta < 0``,
        ``zeta == 0`` unless ``allow_unstable=True``, or gains beyond the double range.

    Examples
    --------
    >>> gains_from_damping(1.0, 2.0)
    (4.0, 4.0)
    >>> gains_from_damping(0.5, 2.0)
    (4.0, 2.0)
    """
    z, w = _checked_damping(zeta, omega_n, allow_unstable)
    k0, k1 = _finite((w * w, 2.0 * z * w), "the gains", (zeta, omega_n))
    return (k0, k1)


@dataclass(frozen=True, repr=False)
class GainDesign:
    """Gains of (3.4) from desired poles, with the error dynamics (3.5) that checks them.

    Attributes
    ----------
    poles, gains : tuple of tuple
        Per channel: desired poles as placed (conjugates made exact); ``(k_0, ..., k_{r-1})``.
    statespace : control.StateSpace
        The error dynamics, see :func:`error_dynamics`.
    closed_loop_poles, damping : tuple
        Poles python-control computes (per channel block), sorted by (real, imag), and
        ``(zeta, omega_n)`` of each from ``control.damp``.
    max_pole_error, max_coefficient_error, pole_tolerance : float
        Largest relative pole error (matched one-to-one), largest relative error of a
        characteristic polynomial coefficient rebuilt from those poles, and the largest
        pole tolerance applied (``POLE_RTOL`` unless poles cluster; see the module notes).
    """

    poles: tuple[tuple[complex, ...], ...]
    gains: tuple[tuple[float, ...], ...]
    statespace: control.StateSpace
    closed_loop_poles: tuple[complex, ...]
    damping: tuple[tuple[float, float], ...]
    max_pole_error: float
    max_coefficient_error: float
    pole_tolerance: float
    #: the sample time of discrete error dynamics (z-plane poles), None: continuous
    dt: float | None = None

    def __post_init__(self):
        if [len(p) for p in self.poles] != [len(g) for g in self.gains] or not (
                len(self.closed_loop_poles) == len(self.damping) == self.statespace.nstates):
            raise PoleError(f"GainDesign: channel orders of poles {self.poles}, gains "
                            f"{self.gains} and the StateSpace differ. Fix: use design_gains.")
        if not (self.max_coefficient_error <= COEF_RTOL
                and self.max_pole_error <= self.pole_tolerance):
            raise PoleError(f"GainDesign: check failed (coefficient error "
                            f"{self.max_coefficient_error:.3g}, pole error "
                            f"{self.max_pole_error:.3g}). Fix: use design_gains.")

    def parameters_for(self, law) -> dict[str, float]:
        """The gain values by the parameter names of a flatness tracking law.

        Channel i of this design goes to the law's i-th flat output, whose gains are
        named ``kp_<out>``, ``kd_<out>`` (order <= 2) or ``k<j>_<out>`` (order >= 3)
        (:func:`flatctl.laws.tracking_law`); a one-channel design is applied to every
        output alike.

        Raises
        ------
        PoleError
            The channels or their orders do not match the law's gains.

        Examples
        --------
        >>> from flatctl.flat import flatness
        >>> from flatctl.laws import tracking_law
        >>> from flatctl.symbolic import extended_unicycle
        >>> law = tracking_law(flatness(extended_unicycle(), ["x", "y"]))
        >>> design_gains([-1 + 1j, -1 - 1j]).parameters_for(law)
        {'kp_x': 2.0, 'kp_y': 2.0, 'kd_x': 2.0, 'kd_y': 2.0}
        """
        import re
        pattern = re.compile(r"^k(p|d|\d+)_(.+)$")
        by_output: dict[str, dict[int, str]] = {}
        for name in getattr(law, "parameter_names", ()):
            m = pattern.match(name)
            if m:
                level = {"p": 0, "d": 1}.get(m.group(1))
                j = level if level is not None else int(m.group(1))
                by_output.setdefault(m.group(2), {})[j] = name
        outputs = list(by_output)
        if not outputs:
            raise PoleError(f"The law {getattr(law, 'name', law)!r} has no gain parameters "
                            "named kp_<out>/kd_<out>/k<j>_<out>. Fix: build it with "
                            "flatctl.laws.tracking_law.")
        channels = self.gains if len(self.gains) == len(outputs) else (
            self.gains * len(outputs) if len(self.gains) == 1 else None)
        if channels is None:
            raise PoleError(f"{len(self.gains)} channel(s) of gains for the {len(outputs)} "
                            f"flat outputs {outputs} of {law.name!r}. Fix: one pole set, or "
                            "one per output.")
        out: dict[str, float] = {}
        for name, gains in zip(outputs, channels):
            levels = by_output[name]
            if sorted(levels) != list(range(len(gains))):
                raise PoleError(f"output {name!r} of {law.name!r} has order {len(levels)} "
                                f"but its pole set gives {len(gains)} gains. Fix: give "
                                f"{len(levels)} poles for it.")
            out.update({levels[j]: float(k) for j, k in enumerate(gains)})
        return {n: out[n] for n in law.parameter_names if n in out}

    @property
    def K(self) -> np.ndarray:
        """Gain matrix in the MATLAB convention: ``w - w_d = -K x``, x the stacked error."""
        return -self.statespace.A[np.flatnonzero(self.statespace.B.any(axis=1))]

    def to_json(self) -> dict:
        """Plain dict. ``poles`` is always per channel (a list of ``[re, im]`` lists, also
        for one channel, so readers need no special case); ``gains`` per channel;
        ``closed_loop_poles`` as ``[re, im]``; ``zeta``/``omega_n`` aligned with them
        (``None`` where undefined: a pole at the origin); ``max_pole_error``;
        ``named_gains`` per channel by the tracking law's names (``{"kp": .., "kd": ..}``
        for order 2, see :meth:`named_gains`)."""
        def num(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {"poles": [[[p.real, p.imag] for p in ch] for ch in self.poles],
                "gains": [list(g) for g in self.gains],
                "named_gains": self.named_gains(),
                "closed_loop_poles": [[p.real, p.imag] for p in self.closed_loop_poles],
                "max_pole_error": float(self.max_pole_error),
                "zeta": [num(z) for z, _ in self.damping],
                "omega_n": [num(w) for _, w in self.damping], "dt": self.dt}

    def named_gains(self) -> list[dict[str, float]]:
        """Per channel, the gains by the names of :func:`flatctl.laws.tracking_law` without
        the output suffix: ``kp`` (e) and ``kd`` (e') for orders <= 2, else ``k0 ..
        k<r-1>`` -- what ``--kp``/``--kd`` of the command line take.

        Examples
        --------
        >>> design_gains([[-1, -2], [-1, -2, -3]]).named_gains()
        [{'kp': 2.0, 'kd': 3.0}, {'k0': 6.0, 'k1': 11.0, 'k2': 6.0}]
        """
        return [{(f"k{'pd'[j]}" if len(g) <= 2 else f"k{j}"): float(k) for j, k in
                 enumerate(g)} for g in self.gains]

    def report(self) -> str:
        """Short text: gains (also as kp, kd where the order is 2), python-control's
        closed-loop poles with zeta and omega_n."""
        orders = tuple(len(g) for g in self.gains)
        lines = [f"error dynamics (3.5): {len(orders)} channel(s), orders {orders}"]
        for i, (p, g, named) in enumerate(zip(self.poles, self.gains, self.named_gains())):
            ks = ", ".join(f"k{j}={k:.6g}" for j, k in enumerate(g))
            if len(g) <= 2:
                ks += " (" + ", ".join(f"{n}={k:.6g}" for n, k in named.items()) + ")"
            lines.append(f"  channel {i}: poles {', '.join(map(_fmt, p))} -> {ks}")
        lines.append("closed-loop poles (python-control)      zeta      omega_n")
        lines += [f"  {_fmt(p):36s} {z:8.4g}   {w:8.4g}"
                  for p, (z, w) in zip(self.closed_loop_poles, self.damping)]
        lines.append(f"check: max pole error {self.max_pole_error:.2g} (tolerance "
                     f"{self.pole_tolerance:.2g}); characteristic polynomial error "
                     f"{self.max_coefficient_error:.2g} (tolerance {COEF_RTOL:.0e})")
        return "\n".join(lines)

    def _repr_latex_(self) -> str:
        return self.latex()

    def __repr__(self) -> str:
        gains = "; ".join(", ".join(f"{k:.6g}" for k in g) for g in self.gains)
        return (f"GainDesign({len(self.gains)} channel(s), orders "
                f"{tuple(len(g) for g in self.gains)}, gains ({short(gains)}), max pole error "
                f"{self.max_pole_error:.2g} (tolerance {self.pole_tolerance:.2g}))")

    def latex(self) -> str:
        """The characteristic polynomial and gains of each channel, as LaTeX."""
        def power(j: int) -> str:
            return "" if j == 0 else "\\,s" if j == 1 else f"\\,s^{{{j}}}"
        rows = []
        for i, g in enumerate(self.gains):
            poly = power(len(g))[2:] + " " + " ".join(
                f"{k:+.6g}{power(j)}" for j, k in reversed(list(enumerate(g))))
            ks = ",\\ ".join(f"k_{{{i},{j}}} = {k:.6g}" for j, k in enumerate(g))
            rows.append(f"\\text{{channel {i}:}} && {poly} &&& {ks}")
        return "$$\\begin{aligned}" + " \\\\ ".join(rows) + "\\end{aligned}$$"


def design_gains(poles_or_sets: Sequence, *, allow_unstable: bool = False,
                 dt: float | None = None) -> GainDesign:
    """Gains from desired poles, checked on python-control's closed-loop poles.

    Parameters
    ----------
    poles_or_sets : sequence of numbers, or sequence of sequences
        A flat list is one channel; a list of lists is one pole set per channel.
    allow_unstable : bool, default False
        Accept poles with Re >= 0 (with ``dt``: |z| >= 1).
    dt : float, optional
        Discrete error dynamics of a discrete-time model (sample time, s): the poles are
        z-plane poles, |z| < 1.

    Returns
    -------
    GainDesign

    Raises
    ------
    PoleError
        Bad poles (see :func:`gains_from_poles`), or a failed check: poles spanning very
        many decades in one channel (e.g. [-1e-5, -1e5]) cannot be verified to 1e-9.

    Examples
    --------
    >>> d = design_gains([-1 + 1j, -1 - 1j])
    >>> d.gains
    ((2.0, 2.0),)
    >>> [(round(z, 6), round(w, 6)) for z, w in d.damping]
    [(0.707107, 1.414214), (0.707107, 1.414214)]
    >>> design_gains([[-1, -2], [-2, -2]]).gains
    ((2.0, 3.0), (4.0, 4.0))
    """
    dt = _checked_dt(dt)
    sets = _checked_sets(_channels(poles_or_sets, "poles"), None, allow_unstable, dt)
    gains = tuple(_gains_of(s) for s in sets)
    checks = [check_gains(s, g, dt=dt) for s, g in zip(sets, gains)]
    allp = np.concatenate([c.poles for c in checks])
    zeta, wn = np.concatenate([c.zeta for c in checks]), np.concatenate([c.wn for c in checks])
    order = np.lexsort((allp.imag, allp.real))
    return GainDesign(
        poles=tuple(tuple(s) for s in sets), gains=gains,
        statespace=error_dynamics(gains, dt=dt),
        closed_loop_poles=tuple(complex(p) for p in allp[order]),
        damping=tuple((float(zeta[k]), float(wn[k])) for k in order),
        max_pole_error=max(c.pole_err for c in checks),
        max_coefficient_error=max(c.coef_err for c in checks),
        pole_tolerance=max(c.tol for c in checks), dt=dt)
