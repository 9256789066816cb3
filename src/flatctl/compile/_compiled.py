"""Compiled feedback laws: fast single calls and batches of a :class:`~flatctl.laws.FeedbackLaw`.

Two classes, one per kind of law:

- :class:`CompiledLaw` -- a static law u = pi(x, r): ``c(x, r)``, ``c.batch(X, R)``;
- :class:`StatefulCompiledLaw` -- dynamic feedback (``law.memory`` non-empty):
  ``c.step(x, r, dt)`` returns u and advances the carried memory; ``c.reset(m0)``.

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

Threads: a static law is safe to share -- each thread that calls it gets its own buffers
(a ``threading.local`` set, made on its first call), and a batch allocates its output
and shares nothing, so results are bit for bit those of serial calls. A stateful law's
memory is one trajectory, so ``step`` and ``reset`` refuse to run while another thread is
inside them (a :class:`~flatctl.errors.CallError` naming the fix, ``controller.copy()``
for each thread) instead of mixing two trajectories.
"""

from __future__ import annotations

import copy as _copy
import math
import numbers
import threading
import warnings
from collections.abc import Mapping
from types import MappingProxyType
from typing import cast

import casadi as ca
import numpy as np

from ..errors import CallError, CodegenError, FlatctlError, InputError, ModelError
from ..laws import FeedbackLaw
from .. import _c as cbuild
from ._buffers import Buffers as _Buffers
from ._buffers import real_array as _real_array
from ._protocols import LawEntry, busy_error
from ._range import commanded_memory
from ._lowering import (
    baked_function,
    default_threads,
    flagged_function,
    native,
    native_batch,
    vm_batch,
)

__all__ = ["BACKENDS", "CompiledLaw", "StatefulCompiledLaw", "compile_law"]

_INF = math.inf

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
        self._xshape, self._rshape = (self._nx,), (self._nr,)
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


class CompiledLaw(_Compiled):
    """A static :class:`~flatctl.laws.FeedbackLaw` compiled with its parameters baked in.

    Parameters
    ----------
    law : FeedbackLaw
        The symbolic law (no memory; see :class:`StatefulCompiledLaw` otherwise).
    params : mapping
        A finite value for every parameter (``> 0`` for parameters declared positive).
    reference : array_like, optional
        Default reference r, used when a call passes none (a law without reference
        needs none).
    backend : {'auto', 'c', 'vm'}
        What single calls and batches run: the law's C in a cached shared library
        (``'c'``; ``'auto'`` takes it when a compiler exists and the build succeeds, else
        warns and falls back) or CasADi's virtual machine (``'vm'``).
    labels : tuple of str
        Names of the state and reference vectors in messages.
    threads : int, optional
        Threads for large C batches (default: the usable cores, at most 4).

    Notes
    -----
    Safe to share between threads: a call uses buffers of the calling thread (made on
    its first call), a batch allocates its output; results are bit for bit those of
    serial calls.

    Examples
    --------
    >>> import numpy as np, sympy as sp
    >>> from flatctl.laws import FeedbackLaw
    >>> x, r, k = sp.symbols("x r k", real=True)
    >>> law = FeedbackLaw("p", (x,), (r,), (k,), ("u",), (-k * (x - r),))
    >>> c = CompiledLaw(law, {"k": 2.0})
    >>> c(np.array([1.5]), np.array([0.5]))
    array([-2.])
    """

    def __init__(self, law, params: Mapping[str, float], **options):
        if law.memory:
            raise CallError(f"{law.name!r} carries memory {list(law.memory_names)}: compile it "
                            "with StatefulCompiledLaw (or compile_law, which chooses).")
        super().__init__(law, params, **options)

    def __call__(self, x, r=None) -> np.ndarray:
        """The control u for state ``x`` and reference ``r`` (default: the stored one).

        Raises
        ------
        InputError
            Wrong shape, or a non-finite entry (named).
        CallError
            No reference given and none stored.
        """
        try:
            b = self._tls.b
        except AttributeError:          # the first call from this thread
            b = self._thread_buffers()
        (b.run_given if self._load(b, x, r) else b.run_default)()
        if b.flag_view[0] != 0.0:
            self._raise_nonfinite(r is None, b)
        return b.u.copy()

    def batch(self, states, refs=None) -> np.ndarray:
        """u for each row: ``states`` (N, nx), ``refs`` (N, nr), (nr,) or None -> (N, nu).

        Raises
        ------
        InputError
            Wrong shapes, or a non-finite entry (named by row and column).
        """
        X = self._matrix(states, 0)
        R, stride = self._batch_reference(refs, X.shape[0])
        U = np.empty((X.shape[0], self._nu))
        if X.shape[0] == 0:
            return U
        if self._batch_entry is not None:
            bad = native_batch(self._batch_entry, self._pvec, X, R, stride, U, self._threads)
            if bad >= 0:
                self._raise_batch(X, R, stride, U, int(bad))
            return U
        self._check_rows(X, R, stride)
        U[...], ok = vm_batch(self._law, self._pvec, X, R)
        if not np.all(ok):
            self._raise_batch(X, R, stride, U, int(np.argmin(ok)))
        return U

    def _batch_reference(self, refs, n):
        if refs is None:
            if self._default is None:
                raise CallError(f"{self._law.name!r} has no default {self._labels[1]}; pass "
                                f"{self._labels[1]}s of shape ({n}, {self._nr}).")
            return np.ascontiguousarray(self._default).reshape(1, -1), 0
        R = _real_array(refs, f"{self._labels[1]}s")
        if R.shape == self._rshape:
            return np.ascontiguousarray(R).reshape(1, -1), 0
        if R.shape != (n, self._nr):
            raise self._shape_error(1, R.shape, single=False, n=n)
        return np.ascontiguousarray(R), self._nr

    def _check_rows(self, X, R, stride, first=0):
        """Raise for the first non-finite entry of rows ``first:`` of X (and R)."""
        for which, A in ((0, X[first:]), (1, R[first:] if stride else R)):
            bad = np.argwhere(~np.isfinite(A))
            if bad.size:
                row, col = int(bad[0][0]), int(bad[0][1])
                label, names = self._labels[which] + "s", self._names(which)
                broadcast = which == 1 and not stride
                where = f"[{col}]" if broadcast else f"[{row + first}, {col}]"
                raise InputError(f"{label}{where} ({names[col]}) is {A[row, col]}; every "
                                 "entry must be finite.")

    def _raise_batch(self, X, R, stride, U, row):
        self._check_rows(X[:row + 1], R[:row + 1] if stride else R, stride, first=row)
        raise InputError(f"{self._law.name!r} gives no command for the finite row {row}: "
                         f"{X[row].tolist()}: its output {U[row].tolist()} or an intermediate "
                         "it clips, compares or divides by is not finite (the range rule of "
                         "flatctl.compile._range).")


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


def compile_law(law, params: Mapping[str, float] | None = None, *, system=None, **options
                ) -> CompiledLaw | StatefulCompiledLaw:
    """Compile ``law`` with ``params`` baked in: a :class:`CompiledLaw`, or a
    :class:`StatefulCompiledLaw` when the law carries memory.

    ``law`` is a :class:`~flatctl.laws.FeedbackLaw` (e.g. ``load_model(f).feedback_law``),
    or a mapping ``{input: expression}`` (``load_model(f).law``) together with
    ``system=`` (the regulator then measures the system's states). ``params`` gives a
    value for every parameter of the law (none needed when it has none).

    Raises
    ------
    ModelError
        ``law`` is neither, a mapping without ``system=``, or bad parameter values.

    Examples
    --------
    >>> import numpy as np, sympy as sp
    >>> from flatctl.laws import FeedbackLaw
    >>> x, k = sp.symbols("x k", real=True)
    >>> ctl = compile_law(FeedbackLaw("p", (x,), (), (k,), ("u",), (-k * x,)), {"k": 3.0})
    >>> ctl(np.array([2.0]))
    array([-6.])
    """
    if isinstance(law, Mapping) and not isinstance(law, FeedbackLaw):
        if system is None:
            raise ModelError("compile_law got a mapping {input: expression}; it needs the "
                             "system whose states it measures. Fix: compile_law(law, params, "
                             "system=sys), or pass model.feedback_law.")
        law = FeedbackLaw.from_mapping(system, law)
    if not isinstance(law, FeedbackLaw):
        raise ModelError(f"compile_law needs a FeedbackLaw; got {type(law).__name__} "
                         f"{law!r:.80}. Fix: build one (flatctl.laws) or take a model file's "
                         "law: load_model(path).feedback_law.")
    cls = StatefulCompiledLaw if law.memory else CompiledLaw
    return cls(law, {} if params is None else params, **options)
