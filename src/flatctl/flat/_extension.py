"""Dynamic extension: an input becomes a state driven by a new input (the step from the
unicycle (3.7) to the extended unicycle (3.6)); used by the flatness analysis and by the
reformulation that looks for a regular J."""

from __future__ import annotations

import sympy as sp

from ..errors import ModelError
from ..symbolic import System

__all__ = ["extend"]


def extend(sys: System, input: str, *, new_input: str | None = None) -> System:
    """Dynamic extension: the input becomes a state driven by a new input.

    The extended input is appended as the **last** state, with d(input)/dt = new_input;
    the new input takes the old input's slot, so the input order (and the columns of J)
    are kept. Declared units are kept (the new state has its input's unit; the new input
    has none). ``extend(unicycle(), 'v')`` has states (x, y, theta, v) and inputs
    (a, omega): the extended unicycle (3.6) up to the state order.

    Parameters
    ----------
    sys : System
    input : str
        Name of the input to extend.
    new_input : str, optional
        Name of the new input; default ``'a'`` for ``'v'``, otherwise ``input + '_dot'``.

    Raises
    ------
    ModelError
        When ``input`` is not an input or ``new_input`` is already taken.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> big = extend(unicycle(), "v")
    >>> big.state_names, big.input_names
    (('x', 'y', 'theta', 'v'), ('a', 'omega'))
    """
    if input not in sys.input_names:
        raise ModelError(f"extend(): {input!r} is not an input of {sys.name!r}; inputs: "
                         f"{list(sys.input_names)}.")
    new = new_input or ("a" if input == "v" else f"{input}_dot")
    taken = (*sys.state_names, *sys.input_names, *sys.parameter_names)
    if new in taken:
        raise ModelError(f"extend(): the new input name {new!r} is already used in "
                         f"{sys.name!r}. Fix: pass new_input='<free name>'.")
    u, w = sys[input], sp.Symbol(new, real=True)
    return System.create(f"{sys.name}-ext-{input}", (*sys.states, u),
                         tuple(w if s == u else s for s in sys.inputs), (*sys.f, w),
                         parameters=sys.parameters, units=sys.units)
