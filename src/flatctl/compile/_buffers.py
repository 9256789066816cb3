"""The buffers of the single-call path of :mod:`flatctl.compile._compiled`, and its input
check.

- :class:`Buffers`: one set of numpy arrays bound to CasADi ``FunctionBuffer`` objects
  (x, r, the default r, u, the finiteness flag and, for a stateful law, memory and dt),
  used by one thread at a time;
- :func:`real_array`: a value as a float array, with complex, text, bool and object
  input refused by name (numpy would cast it).
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from ..errors import InputError


class _Compiled(Protocol):
    """What a buffer set reads of the compiled law that owns it."""

    @property
    def law(self) -> Any: ...

    _nx: int
    _nr: int
    _nu: int
    _pvec: np.ndarray
    _fast: Any

__all__ = ["Buffers", "real_array"]


class Buffers:
    """One set of arrays bound to CasADi FunctionBuffers: x, r (given), rdef (default),
    u, flag and, for a stateful law, the memory (ping-ponging between two arrays, so a
    step copies nothing back and a failed step keeps it) and dt. ``runs[given][phase]``
    evaluates the law on them; a set is used by one thread at a time."""

    __slots__ = ("dt", "dt_view", "flag", "flag_view", "keep", "mem", "r", "rdef",
                 "run_default", "run_given", "runs", "rv", "u", "x", "xv", "zero")

    def __init__(self, c: _Compiled, mem: tuple[np.ndarray, np.ndarray]):
        nm = len(c.law.memory)
        self.x, self.r, self.rdef = np.zeros(c._nx), np.zeros(c._nr), np.zeros(c._nr)
        self.mem, self.dt = mem, np.zeros(1)
        self.u, self.flag, self.zero = np.zeros(c._nu), np.zeros(1), np.zeros(1)
        # numpy's stubs give ndarray the buffer protocol (__buffer__) only on Python >= 3.12
        self.flag_view = memoryview(self.flag)  # type: ignore[arg-type]
        self.dt_view: memoryview[float] = memoryview(self.dt)  # type: ignore[arg-type]
        self.xv = memoryview(self.x)  # type: ignore[arg-type]
        self.rv = memoryview(self.r)  # type: ignore[arg-type]
        self.keep: list = []
        self.runs: list[list] = [[None, None], [None, None]]  # [given][phase]
        for given, rbuf in ((True, self.r), (False, self.rdef)):
            for phase in ((0, 1) if nm else (0,)):
                m_in, m_out = mem[phase], mem[1 - phase]
                args = [self.x, rbuf, c._pvec, *([m_in, self.dt] if nm else []), self.zero]
                ress = [self.u, *([m_out] if nm else []), self.flag]
                buf, run = c._fast.buffer()
                # CasADi's stubs require the size argument, which CasADi itself makes
                # optional; numpy's give ndarray __buffer__ only on Python >= 3.12
                for i, arr in enumerate(args):
                    buf.set_arg(i, memoryview(arr))  # type: ignore[arg-type]
                for i, arr in enumerate(ress):
                    buf.set_res(i, memoryview(arr))  # type: ignore[arg-type]
                self.keep.append(buf)  # the arrays and buffers live as long as the set
                self.runs[given][phase] = run
        self.run_given, self.run_default = self.runs[True][0], self.runs[False][0]


def _has_bool(value) -> bool:
    """True when a (nested) list or tuple holds a bool (numpy turns it into 1 or 0)."""
    return any(isinstance(v, (bool, np.bool_)) or (isinstance(v, (list, tuple)) and
                                                   _has_bool(v)) for v in value)


def real_array(value, what: str) -> np.ndarray:
    """``value`` as a float array; complex, string, bool and object input refused (named
    by its dtype), never cast."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError) as exc:          # ragged nesting and the like
        raise InputError(f"{what}: expected real numbers; got {value!r:.80} ({exc}). Fix: "
                         "pass floats.") from None
    if arr.dtype.kind not in "fiu":
        raise InputError(f"{what}: expected real numbers; got an array of dtype "
                         f"{arr.dtype} ({value!r:.80}). Fix: pass floats.")
    if isinstance(value, (list, tuple)) and _has_bool(value):
        raise InputError(f"{what}: expected real numbers; got a bool in {value!r:.80}. "
                         "Fix: pass floats (True and False are not numbers here).")
    return arr.astype(float, copy=False)
