"""Dynamic feedback compiled: :class:`StatefulCompiledLaw`, a law with memory.

Owns the step ``u = pi(x, r, m)``, ``m_next = phi(x, r, m, dt)`` (``c.step(x, r, dt)``
returns u and advances the carried memory), :meth:`~StatefulCompiledLaw.reset` and
:attr:`~StatefulCompiledLaw.memory`; the memory starts from :meth:`initial_memory` of the
first reference unless a reset set it. After a failed step the memory the law commands
itself (:func:`~flatctl.compile._range.commanded_memory`) is set to 0, the stop that
generated C commands.

Threads: a stateful law's memory is one trajectory, so ``step`` and ``reset`` refuse to
run while another thread is inside them (a :class:`~flatctl.errors.CallError` naming the
fix, ``controller.copy()`` for each thread) instead of mixing two trajectories.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping

import numpy as np

from ..errors import CallError, FlatctlError, InputError
from ._buffers import real_array as _real_array
from ._compiled import _Compiled
from ._protocols import busy_error
from ._range import commanded_memory

__all__ = ["StatefulCompiledLaw"]

_INF = math.inf


class StatefulCompiledLaw(_Compiled):
    """A :class:`~flatctl.laws.FeedbackLaw` with memory (dynamic feedback), compiled.

    ``step(x, r, dt)`` returns u and advances the memory to ``m_next``; the memory
    starts from :meth:`reset` (default: :meth:`initial_memory` of the first reference).
    Same parameters as :class:`CompiledLaw`.

    Not shareable between threads while stepping: the memory is one trajectory. A
    ``step`` or ``reset`` that starts while another thread is inside one raises
    :class:`~flatctl.errors.CallError` (never a silently mixed memory); give each thread
    its own controller (:meth:`copy`). Steps from several threads one after another are
    one trajectory, as in one thread.

    Examples
    --------
    >>> import numpy as np, sympy as sp
    >>> from flatctl.laws import FeedbackLaw
    >>> x, s, k, dt = sp.symbols("x s k dt", real=True)
    >>> integral = FeedbackLaw("pi", (x,), (), (k,), ("u",), (-k * (x + s),),
    ...                        memory=(s,), memory_next=(s + x * dt,), step=dt)
    >>> c = StatefulCompiledLaw(integral, {"k": 1.0})
    >>> c.step(np.array([1.0]), None, 0.5), c.memory
    (array([-1.]), array([0.5]))
    """

    def __init__(self, law, params: Mapping[str, float], **options):
        if not law.memory:
            raise CallError(f"{law.name!r} carries no memory: compile it with CompiledLaw "
                            "(or compile_law, which chooses).")
        super().__init__(law, params, **options)
        self._memory_set = False
        self._commanded = commanded_memory(law)

    def step(self, x, r, dt: float) -> np.ndarray:
        """One sample: u, and the memory advanced to ``m_next``.

        After an error no command is returned, and the memory the law commands itself
        (the kinematic tracker's v: :func:`~flatctl.compile._range.commanded_memory`) is
        set to 0 -- the stop that generated C commands (u = 0) in that case, so the next
        good step starts from the speed actually commanded instead of jumping back to the
        old one; other memory is left as it was.

        Raises
        ------
        InputError
            dt not a finite number > 0, a wrong shape or a non-finite entry (named).
        """
        if not self._acquire(False):
            raise self._busy()
        try:
            if type(dt) is not float:
                dt = _checked_dt(dt)
            if not 0.0 < dt < _INF:
                raise InputError(f"dt must be a finite number > 0 (the sample time in s); "
                                 f"got {dt!r}.")
            b = self._b
            given = self._load(b, x, r)
            phase = self._phase
            if not self._memory_set:
                self._mem[phase][...] = self.initial_memory(b.r if given else b.rdef)
            b.dt_view[0] = dt
            b.runs[given][phase]()
            if b.flag_view[0] != 0.0:
                self._raise_nonfinite(not given)
            self._phase, self._memory_set = 1 - phase, True
            return b.u.copy()
        except FlatctlError:
            self._stop()
            raise
        finally:
            self._release()

    def _busy(self) -> CallError:
        return busy_error(self)

    def _stop(self) -> None:
        """The memory after a failed step: commanded entries 0 (see :meth:`step`)."""
        if not self._commanded:
            return
        mem = self._mem[self._phase]
        if not self._memory_set:
            mem[...] = 0.0
        for i, _ in self._commanded:
            mem[i] = 0.0
        self._memory_set = True

    def initial_memory(self, r) -> np.ndarray:
        """Memory used when :meth:`step` runs before any :meth:`reset` value: zeros."""
        return np.zeros(len(self._law.memory))

    def reset(self, m0=None) -> None:
        """Forget the memory (``m0=None``: start again from :meth:`initial_memory`), or
        set it to ``m0``."""
        if not self._guard.acquire(False):
            raise self._busy()
        try:
            self._reset(m0)
        finally:
            self._guard.release()

    def _reset(self, m0) -> None:
        if m0 is None:
            self._memory_set = False
            return
        m0 = np.atleast_1d(_real_array(m0, "memory"))
        names = list(self._law.memory_names)
        if m0.shape != (len(names),) or not np.all(np.isfinite(m0)):
            raise InputError(f"memory must be {len(names)} finite numbers {names}; got "
                             f"{m0.tolist()}.")
        self._mem[self._phase][...] = m0
        self._memory_set = True

    @property
    def memory(self) -> np.ndarray | None:
        """The carried memory, or None before the first step after a reset."""
        return self._mem[self._phase].copy() if self._memory_set else None


def _checked_dt(dt) -> float:
    if isinstance(dt, numbers.Real) and not isinstance(dt, bool):
        return float(dt)
    raise InputError(f"dt must be a finite number > 0 (the sample time in s); got {dt!r}.")
