"""The error dynamics (3.5) of the tracking law (3.4) as a ``control.StateSpace``, and the
characteristic polynomial of a pole set.

Owns :func:`error_dynamics`: channel i of order r obeys
``e_i^(r) + k_{i,r-1} e_i^(r-1) + ... + k_{i,0} e_i = 0``, realized in companion form
(state ``(e_i, ..., e_i^(r-1))``, the gains on the last row, a disturbance ``dw_i`` of the
virtual input entering there, output ``e_i``), the channels stacked block-diagonally; and
the real coefficients of ``prod(s - p) = s^r + k_{r-1} s^(r-1) + ... + k_0``, built from
real factors (``s - p`` and ``s^2 - 2 Re(p) s + |p|^2`` for a conjugate pair).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..errors import PoleError
from ._poles import _as_number, _channels

if TYPE_CHECKING:  # python-control and SciPy load on first use (CLI start-up)
    import control

__all__ = ["error_dynamics"]


def _char_poly(poles: Sequence[complex]) -> np.ndarray:
    """Real coefficients of prod(s - p), highest power first, built from real factors."""
    coeffs = np.ones(1)
    for p in poles:
        re, im = np.float64(p.real), np.float64(p.imag)  # overflow gives inf, never raises
        if p.imag > 0:
            coeffs = np.convolve(coeffs, [1.0, -2.0 * re, re * re + im * im])
        elif p.imag == 0:
            coeffs = np.convolve(coeffs, [1.0, -p.real])
    return coeffs


def _checked_gains(gains: list, where: str) -> list[float]:
    if not gains:
        raise PoleError(f"{where}: no gains; a channel of order r has r gains. Fix: give "
                        "e.g. (2.0, 3.0) for r = 2.")
    values = [_as_number(g, f"{where}[{j}]") for j, g in enumerate(gains)]
    for j, z in enumerate(values):
        if z.imag:
            raise PoleError(f"{where}[{j}]: the gain {gains[j]!r} is complex; gains are "
                            "real. Fix: derive them with gains_from_poles.")
    return [z.real for z in values]


def error_dynamics(gains_or_sets: Sequence, *, name: str = "error_dynamics",
                   dt: float | None = None) -> control.StateSpace:
    """The error dynamics (3.5): a block-diagonal chain of integrators closed by the gains.

    Channel i of order r: state ``(e_i, ..., e_i^(r-1))`` named ``ei, ei_d1, ...``, companion
    block ``[[0, 1, 0, ...], ..., [-k0, ..., -k_{r-1}]]``, input ``dwi`` (a disturbance of the
    virtual input w_i) on its last row, output ``ei``, ``D = 0``.

    Parameters
    ----------
    gains_or_sets : sequence of float, or sequence of sequences of float
        One channel's gains ``(k_0, ..., k_{r-1})``, or one such sequence per channel.
    name : str, default 'error_dynamics'
        The python-control system name.
    dt : float, optional
        A sample time: the discrete error dynamics e[k+r] + k_{r-1} e[k+r-1] + ... +
        k_0 e[k] = 0 of a discrete-time model (the same companion matrix, a discrete
        ``control.StateSpace`` with this ``dt``).

    Returns
    -------
    control.StateSpace

    Examples
    --------
    >>> import control
    >>> sys = error_dynamics((2.0, 3.0))
    >>> sys.A
    array([[ 0.,  1.],
           [-2., -3.]])
    >>> sorted(control.poles(sys).real.tolist())
    [-2.0, -1.0]
    >>> error_dynamics([(2.0, 3.0), (5.0,)]).state_labels
    ['e0', 'e0_d1', 'e1']
    """
    blocks = [_checked_gains(g, f"channel {i} gains")
              for i, g in enumerate(_channels(gains_or_sets, "gains"))]
    n, m = sum(len(g) for g in blocks), len(blocks)
    A, B, C = np.zeros((n, n)), np.zeros((n, m)), np.zeros((m, n))
    states, row = [], 0
    for i, g in enumerate(blocks):
        r = len(g)
        A[row:row + r - 1, row + 1:row + r] = np.eye(r - 1)
        A[row + r - 1, row:row + r] = -np.asarray(g)
        B[row + r - 1, i] = C[i, row] = 1.0
        states += [f"e{i}"] + [f"e{i}_d{j}" for j in range(1, r)]
        row += r
    import control
    return control.ss(A, B, C, np.zeros((m, m)), *(() if dt is None else (dt,)),
                      states=states, name=name, inputs=[f"dw{i}" for i in range(m)],
                      outputs=[f"e{i}" for i in range(m)])
