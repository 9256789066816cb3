"""What both kinds of compiled feedback law share: the base class :class:`_Compiled`.

Owns the parameter check (a finite real value for every parameter of the law, > 0 where
declared positive), the backend choice (:data:`BACKENDS`), the parameters baked into
``.function``, the single-call input path with its buffers, and the messages that name a
bad entry. The two kinds of law built on it:

- :class:`~flatctl.compile.CompiledLaw` -- a static law u = pi(x, r): ``c(x, r)``,
  ``c.batch(X, R)`` (:mod:`._compiled_law`, with :func:`~flatctl.compile.compile_law`);
- :class:`~flatctl.compile.StatefulCompiledLaw` -- dynamic feedback (``law.memory``
  non-empty): ``c.step(x, r, dt)`` returns u and advances the carried memory;
  ``c.reset(m0)`` (:mod:`._stateful_law`).

Both satisfy the protocols of :mod:`flatctl.compile` (:class:`Controller`,
:class:`StatefulController`): ``.law``, ``.params`` (read-only ``{name: float}`` of the
values baked in, in the order of ``law.parameters``), ``.function`` -- a
``casadi.Function`` (SX, so it can be expanded and embedded in a ``mapaccum`` rollout)
with the parameters baked in as constants:

* static law: ``(x[nx], r[nr]) -> (u[nu])``, names ``('x', 'r') -> ('u',)``;
* stateful law: ``(x, r, m[nm], dt) -> (u, m_next)``, names
  ``('x', 'r', 'm', 'dt') -> ('u', 'm_next')``.

Vectors are ordered as ``law.states``, ``law.reference``, ``law.memory``, ``law.outputs``.
A law without a reference (a regulator) needs none anywhere: ``c(x)``, ``c.batch(X)``.

Evaluation paths (built once per law and cached; nothing symbolic on the call path;
:mod:`flatctl.compile._lowering` builds them):

- a single call goes through a CasADi ``FunctionBuffer`` bound to preallocated numpy
  arrays, over the law's C (a CasADi ``external`` from a shared library built once per
  source hash under :func:`flatctl.compile.cache_dir`), or over CasADi's virtual machine
  when there is no compiler: a fraction of a microsecond against ~25 us for a plain
  ``Function`` call. The function also returns a finiteness flag (every input and output
  times a run-time zero: NaN as soon as one is not finite), so the check costs one
  comparison and only a bad flag makes Python look for the entry to name. This path is
  written once (:meth:`CompiledLaw.__call__`, :meth:`StatefulCompiledLaw.step`) and every
  controller uses it;
- a batch runs the same library's C row loop over the caller's numpy rows through
  ctypes (no copies), split over threads for large batches (ctypes releases the GIL);
  without a compiler, CasADi's VM maps the function over the rows.

Errors: a non-finite input raises :class:`~flatctl.errors.InputError` (a ``ValueError``)
naming the entry (``"state[2] (theta) is nan"``); a wrong shape names the shape expected
and received; calling a static law's ``step`` (or a stateful law directly) is a
:class:`~flatctl.errors.CallError` (a ``TypeError``).

Threads: each thread that calls a static law gets its own buffers (a ``threading.local``
set, made on its first call); a stateful law's memory is one trajectory, guarded by the
lock every object gets here (:mod:`._stateful_law`); :meth:`_Compiled.copy` gives each
thread its own controller.
"""

from __future__ import annotations

import copy as _copy
import math
import threading
import warnings
from collections.abc import Mapping
from types import MappingProxyType
from typing import cast

import casadi as ca
import numpy as np

from ..errors import CallError, CodegenError, InputError, ModelError
from .. import _c as cbuild
from ._buffers import Buffers as _Buffers
from ._buffers import real_array as _real_array
from ._protocols import LawEntry
from ._lowering import baked_function, default_threads, flagged_function, native

__all__ = ["BACKENDS"]

#: Accepted ``backend`` values.
BACKENDS = ("auto", "c", "vm")


def _validated(law, params: Mapping[str, float]) -> dict[str, float]:
    if not isinstance(params, Mapping):
        raise ModelError(f"params of {law.name!r} must be a mapping name -> value; got "
                         f"{type(params).__name__}. Fix: e.g. {{'k': 1.0}}.")
    names = law.parameter_names
    missing = [n for n in names if n not in params]
    extra = sorted(set(params) - set(names))
    if missing or extra:
        hint = (" (values this law does not use, e.g. another law's gains: keep only its "
                "own, {k: v for k, v in params.items() if k in law.parameter_names})"
                if extra and not missing else "")
        raise ModelError(f"Law {law.name!r} takes the parameters {list(names)}; missing "
                         f"{missing}, unknown {extra}. Fix: give exactly those{hint}.")
    out = {}
    for sym in law.parameters:
        value = params[sym.name]
        if isinstance(value, (bool, np.bool_)):
            raise ModelError(f"Parameter {sym.name!r} of {law.name!r} must be a number; got "
                             f"the bool {value!r}.")
        if isinstance(value, (str, bytes)) or np.iscomplexobj(value):
            raise ModelError(f"Parameter {sym.name!r} of {law.name!r} must be a real number; "
                             f"got {value!r} of type {type(value).__name__} (text is never "
                             "parsed). Fix: pass a float.")
        try:
            value = float(value)
        except (TypeError, ValueError):
            raise ModelError(f"Parameter {sym.name!r} of {law.name!r} must be a number; got "
                             f"{value!r} of type {type(value).__name__}.") from None
        if not math.isfinite(value) or (sym.is_positive and value <= 0):
            need = "a finite number > 0" if sym.is_positive else "a finite number"
            raise ModelError(f"Parameter {sym.name!r} of {law.name!r} must be {need}; got "
                             f"{value!r}.")
        out[sym.name] = value
    return out


class _Compiled:
    """What both kinds of compiled law share: parameters, backends, buffers, messages."""

    def __init__(self, law, params: Mapping[str, float], *, reference=None,
                 backend: str = "auto", labels: tuple[str, str] = ("state", "reference"),
                 threads: int | None = None):
        if backend not in BACKENDS:
            raise ModelError(f"backend must be one of {BACKENDS}; got {backend!r}.")
        self._law, self._backend, self._labels = law, backend, labels
        self._threads = default_threads() if threads is None else max(1, int(threads))
        self._params = MappingProxyType(_validated(law, params))
        self._pvec = np.array(list(self._params.values()), dtype=float)
        self._function = baked_function(law, self._pvec)
        built = self._native()
        self._batch_entry = built[1] if built else None
        self._setup_fast(built[0] if built else flagged_function(law))
        self._default: np.ndarray | None = None
        if reference is not None:
            self._default = self._vector(reference, 1)
            self._check_finite_default()
        elif not law.reference:
            self._default = np.zeros(0)  # a regulator: no reference needed anywhere
        if self._default is not None:
            self._rdef[...] = self._default

    # ------------------------------------------------------------ protocol
    @property
    def law(self):
        """The :class:`~flatctl.laws.FeedbackLaw` compiled."""
        return self._law

    @property
    def params(self) -> Mapping[str, float]:
        """The parameter values baked in (read-only)."""
        return self._params

    @property
    def function(self) -> ca.Function:
        """``(x, r) -> (u)`` or ``(x, r, m, dt) -> (u, m_next)``, parameters baked in."""
        return self._function

    @property
    def default_reference(self) -> np.ndarray | None:
        """The reference used when a call passes none (a copy), or None."""
        return None if self._default is None else self._default.copy()

    @property
    def stateful(self) -> bool:
        """True for a law with memory (use :meth:`StatefulCompiledLaw.step`)."""
        return bool(self._law.memory)

    @property
    def labels(self) -> tuple[str, str]:
        """Names of the state and reference vectors in messages and generated C."""
        return self._labels

    @property
    def backend(self) -> str:
        """``'c'`` when calls and batches run the law's compiled C, else ``'vm'``."""
        return "c" if self._native_path else "vm"

    def c_entries(self) -> tuple[LawEntry, ...]:
        """The C entry points :mod:`flatctl.codegen` writes (the :class:`CTarget` protocol):
        this law, as ``NAME`` or, with memory, ``NAME_step``."""
        return (LawEntry("_step" if self._law.memory else "", self, self._start_memory()),)

    def _start_memory(self) -> tuple | None:
        """``(memory expressions, direction symbol)`` for ``NAME_init_from_ref``, or None."""
        return None

    def to_spec(self) -> dict:
        """What the C sidecar records; ``kind: 'law'`` cannot be rebuilt from it alone."""
        return {"kind": "law", "law": self._law.name, "params": dict(self._params)}

    def __repr__(self) -> str:
        ps = ", ".join(f"{k}={v!r}" for k, v in self._params.items())
        return f"{type(self).__name__}({self._law.name!r}, {ps})"

    # ------------------------------------------------------------ building
    def _native(self):
        self._native_path = False
        if self._backend == "vm" or (self._backend == "auto" and cbuild.find_compiler() is None):
            return None
        try:
            built = native(self._law)
        except CodegenError as exc:
            if self._backend == "c":
                raise
            warnings.warn(f"Using CasADi's virtual machine for {self._law.name!r}: {exc}",
                          RuntimeWarning, stacklevel=4)
            return None
        self._native_path = True
        return built

    def _setup_fast(self, fast: ca.Function) -> None:
        """The shapes, the concurrency guard and this thread's buffer set (:class:`_Buffers`)
        of the single-call path."""
        law = self._law
        nm = len(law.memory)
        self._nx, self._nr, self._nu = len(law.states), len(law.reference), len(law.exprs)
        self._rshape = (self._nr,)
        self._fast, self._phase = fast, 0
        self._adopt(_Buffers(self, (np.zeros(nm), np.zeros(nm))))

    def _adopt(self, b: _Buffers) -> None:
        """Make ``b`` the buffer set of the thread that builds this object (the one
        :meth:`StatefulCompiledLaw.step` always uses: its memory is the object's state);
        other threads calling a static law get their own (:meth:`_thread_buffers`)."""
        self._guard = threading.Lock()
        self._acquire, self._release = self._guard.acquire, self._guard.release
        self._tls = threading.local()
        self._tls.b = self._b = b
        self._rdef, self._mem = b.rdef, b.mem

    def _thread_buffers(self) -> _Buffers:
        """The buffer set of a thread that calls this static law for the first time."""
        b = _Buffers(self, (np.zeros(0), np.zeros(0)))
        if self._default is not None:
            b.rdef[...] = self._default
        self._tls.b = b
        return b

    def copy(self):
        """An independent controller with the same law, parameters, default reference and
        backend, its own buffers and guard and, for a stateful law, its own memory
        (starting from this one's): what each thread that steps needs.

        Examples
        --------
        >>> import numpy as np, sympy as sp
        >>> from flatctl.compile import StatefulCompiledLaw
        >>> from flatctl.laws import FeedbackLaw
        >>> x, s, dt = sp.symbols("x s dt", real=True)
        >>> law = FeedbackLaw("count", (x,), (), (), ("u",), (s,), memory=(s,),
        ...                   memory_next=(s + x * dt,), step=dt)
        >>> a = StatefulCompiledLaw(law, {})
        >>> _ = a.step(np.array([1.0]), None, 1.0)
        >>> b = a.copy()
        >>> _ = b.step(np.array([1.0]), None, 1.0)
        >>> a.memory, b.memory
        (array([1.]), array([2.]))
        """
        new = _copy.copy(self)
        new._adopt(_Buffers(new, (self._mem[0].copy(), self._mem[1].copy())))
        if new._default is not None:
            new._rdef[...] = new._default
        return new

    # ------------------------------------------------------------ loading inputs
    def _load(self, b: _Buffers, x, r) -> bool:
        """Check and copy x (and r) into the buffers ``b``: the one input path of every
        call. Returns True when r was given (False: the default reference is used)."""
        # a memoryview takes exactly a float64 vector of the right shape (a plain copy,
        # strides allowed) and refuses anything else -- another dtype (complex, text,
        # object, bool, int), shape or a list -- which then goes through the checks
        try:
            b.xv[:] = x
        except (TypeError, ValueError):
            b.xv[:] = self._vector(x, 0)  # type: ignore[call-overload]  # ndarray: a buffer
        if r is None:
            if self._default is None:
                raise CallError(f"{self._law.name!r} has no default {self._labels[1]}; pass "
                                f"one: {self._labels[1]}={list(self._law.reference_names)}.")
            return False
        try:
            b.rv[:] = r
        except (TypeError, ValueError):
            b.rv[:] = self._vector(r, 1)  # type: ignore[call-overload]  # ndarray: a buffer
        return True

    # ------------------------------------------------------------ messages
    def _check_finite_default(self) -> None:
        """A default reference (a pose goal) must be finite: refused when it is built."""
        label, names = self._labels[1], self._names(1)
        for i, v in enumerate(cast(np.ndarray, self._default)):
            if not math.isfinite(v):
                raise InputError(f"The default {label} of {self._law.name!r} must be finite; "
                                 f"{label}[{i}] ({names[i]}) is {v}. Fix: give finite "
                                 f"values {list(names)}.")

    def _names(self, which: int) -> tuple[str, ...]:
        return self._law.state_names if which == 0 else self._law.reference_names

    def _vector(self, value, which: int) -> np.ndarray:
        label, names = self._labels[which], self._names(which)
        arr = _real_array(value, f"{label} ({len(names)} numbers {list(names)})")
        if arr.shape != (len(names),):
            raise self._shape_error(which, arr.shape, single=True)
        return arr

    def _matrix(self, value, which: int) -> np.ndarray:
        arr = _real_array(value, f"{self._labels[which]}s")
        if arr.ndim != 2 or arr.shape[1] != len(self._names(which)):
            raise self._shape_error(which, arr.shape, single=False)
        return np.ascontiguousarray(arr)

    def _shape_error(self, which, got, single, n="N") -> InputError:
        label, names = self._labels[which], self._names(which)
        want = f"({len(names)},)" if single else f"({n}, {len(names)})"
        noun = label if single else label + "s"
        return InputError(f"{noun} must have shape {want} (entries {', '.join(names)}); got "
                          f"shape {tuple(got)}.")

    def _raise_nonfinite(self, default_ref: bool, b: _Buffers | None = None):
        b = self._b if b is None else b
        r = b.rdef if default_ref else b.r
        groups = [(self._labels[0], self._law.state_names, b.x),
                  (self._labels[1], self._law.reference_names, r)]
        if self._law.memory:
            groups.append(("memory", self._law.memory_names, self._mem[self._phase]))
        for label, names, values in groups:
            for i, v in enumerate(values):
                if not math.isfinite(v):
                    raise InputError(f"{label}[{i}] ({names[i]}) is {v}; every entry must be "
                                     "finite.")
        raise InputError(f"{self._law.name!r} gives no command for the finite inputs "
                         f"{b.x.tolist()}, {r.tolist()}: its output {b.u.tolist()} or "
                         "an intermediate it clips, compares or divides by is not finite "
                         "(the range rule of flatctl.compile._range); the inputs are out of "
                         "the law's numeric range.")
