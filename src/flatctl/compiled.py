"""Compiled feedback laws: fast single calls and batches of a :class:`~flatctl.laws.FeedbackLaw`.

The controllers of the course, compiled: :class:`PoseController` (the pose law 3.11 in
the goal frame, Example 3.2.1) and :class:`FlatTracker` (Example 3.1.1, the flatness
tracker (3.4) of the extended unicycle (3.6), and its stateful kinematic form); both are
:class:`CompiledLaw` objects.

The compiled-controller protocol
--------------------------------
Every compiled controller exposes

- ``.law`` -- the :class:`~flatctl.laws.FeedbackLaw` it was compiled from;
- ``.params`` -- a read-only ``{parameter name: float}`` of the values baked in, in the
  order of ``law.parameters``;
- ``.function`` -- a ``casadi.Function`` (SX, so it can be expanded and embedded in a
  ``mapaccum`` rollout) with the parameters baked in as constants:

  * static law: ``(x[nx], r[nr]) -> (u[nu])``, names ``('x', 'r') -> ('u',)``;
  * stateful law (``law.memory`` non-empty): ``(x, r, m[nm], dt) -> (u, m_next)``,
    names ``('x', 'r', 'm', 'dt') -> ('u', 'm_next')``.

  Vectors are ordered as ``law.states``, ``law.reference``, ``law.memory`` and
  ``law.outputs``.

Evaluation paths (built once per law and cached; nothing symbolic on the call path;
:mod:`flatctl.law_functions` builds them):

- a single call goes through a CasADi ``FunctionBuffer`` bound to preallocated numpy
  arrays, over the law's C (a CasADi ``external`` from a shared library built once per
  source hash under :func:`flatctl.cbuild.cache_dir`), or over CasADi's virtual machine
  when there is no compiler: a fraction of a microsecond against ~25 us for a plain
  ``Function`` call. The function also returns a finiteness flag (every input and output
  times a run-time zero: NaN as soon as one is not finite), so the check costs one
  comparison and only a bad flag makes Python look for the entry to name;
- a batch runs the same library's C row loop over the caller's numpy rows through
  ctypes (no copies), split over threads for large batches (ctypes releases the GIL);
  without a compiler, CasADi's VM maps the function over the rows.

Errors: a non-finite input raises ``ValueError`` naming the entry (``"state[2] (theta)
is nan"``); a wrong shape raises ``ValueError`` naming the shape expected and received.
The single-call path reuses buffers: one controller object per thread.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Mapping
from types import MappingProxyType

import casadi as ca
import numpy as np

from . import cbuild
from .errors import CodegenError, ModelError
from .law_functions import (
    baked_function,
    default_threads,
    flagged_function,
    native,
    native_batch,
    reference_function,
    vm_batch,
)

__all__ = ["BACKENDS", "CompiledLaw", "compile_law", "reference_function"]

_INF = math.inf

#: Accepted ``backend`` values for batches.
BACKENDS = ("auto", "c", "vm")


# ---------------------------------------------------------------- the compiled law
def _validated(law, params: Mapping[str, float]) -> dict[str, float]:
    names = law.parameter_names
    missing = [n for n in names if n not in params]
    extra = sorted(set(params) - set(names))
    if missing or extra:
        raise ModelError(f"Law {law.name!r} takes the parameters {list(names)}; missing "
                         f"{missing}, unknown {extra}. Fix: give exactly those.")
    out = {}
    for sym in law.parameters:
        value = params[sym.name]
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


class CompiledLaw:
    """A :class:`~flatctl.laws.FeedbackLaw` compiled with its parameter values baked in.

    Parameters
    ----------
    law : FeedbackLaw
        The symbolic law.
    params : mapping
        A finite value for every parameter (``> 0`` for parameters declared positive).
    reference : array_like, optional
        Default reference r, used when a call passes none.
    backend : {'auto', 'c', 'vm'}
        What single calls and batches run: the law's C in a cached shared library
        (``'c'``; ``'auto'`` takes it when a compiler exists and the build succeeds, else
        warns and falls back) or CasADi's virtual machine (``'vm'``).
    labels : tuple of str
        Names of the state and reference vectors in messages.
    threads : int, optional
        Threads for large C batches (default :func:`default_threads`).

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
        self._default, self._memory_set = None, False
        if reference is not None:
            self._default = self._vector(reference, 1)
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
    def stateful(self) -> bool:
        """True for a law with memory: use :meth:`step`; else call the object."""
        return bool(self._law.memory)

    def __repr__(self) -> str:
        ps = ", ".join(f"{k}={v!r}" for k, v in self._params.items())
        return f"{type(self).__name__}({self._law.name!r}, {ps})"

    # ------------------------------------------------------------ C code
    def codegen_entries(self) -> tuple[tuple[str, CompiledLaw], ...]:
        """(suffix of the C entry point, compiled law) pairs :mod:`flatctl.codegen` writes."""
        return (("_step" if self._law.memory else "", self),)

    def to_spec(self) -> dict:
        """What the C sidecar records; ``kind: 'law'`` cannot be rebuilt from it alone."""
        return {"kind": "law", "law": self._law.name, "params": dict(self._params)}

    def generate_c(self, directory, name: str = "controller", force: bool = False):
        """Write ``NAME.c``, ``NAME.h``, ``NAME.json``; see :func:`flatctl.codegen.generate_c`."""
        from .codegen import generate_c
        return generate_c(self, directory, name=name, force=force)

    @property
    def backend(self) -> str:
        """``'c'`` when calls and batches run the law's compiled C, else ``'vm'``."""
        return "c" if self._native_path else "vm"

    # ------------------------------------------------------------ fast path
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
        """Bind FunctionBuffers to preallocated arrays: one per reference buffer (given,
        default) and, for a stateful law, per memory phase -- the memory ping-pongs
        between two arrays, so a step copies nothing back and a failed step keeps it."""
        law = self._law
        nm = len(law.memory)
        self._nx, self._nr, self._nu = len(law.states), len(law.reference), len(law.exprs)
        self._xshape, self._rshape = (self._nx,), (self._nr,)
        self._x, self._r, self._rdef = np.zeros(self._nx), np.zeros(self._nr), np.zeros(self._nr)
        self._mem, self._phase, self._dt = (np.zeros(nm), np.zeros(nm)), 0, np.zeros(1)
        self._static = not nm
        self._u, self._flag, self._zero = np.zeros(self._nu), np.zeros(1), np.zeros(1)
        self._flag_view, self._dt_view = memoryview(self._flag), memoryview(self._dt)
        self._buffers, self._runs = [], [[None, None], [None, None]]  # [given][phase]
        for given, rbuf in ((True, self._r), (False, self._rdef)):
            for phase in ((0, 1) if nm else (0,)):
                m_in, m_out = self._mem[phase], self._mem[1 - phase]
                args = [self._x, rbuf, self._pvec, *([m_in, self._dt] if nm else []),
                        self._zero]
                ress = [self._u, *([m_out] if nm else []), self._flag]
                buf, run = fast.buffer()
                for i, arr in enumerate(args):
                    buf.set_arg(i, memoryview(arr))
                for i, arr in enumerate(ress):
                    buf.set_res(i, memoryview(arr))
                self._buffers.append(buf)  # the arrays and buffers live as long as self
                self._runs[given][phase] = run
        self._run_given, self._run_default = self._runs[True][0], self._runs[False][0]

    def _load(self, x, r) -> bool:
        """Copy x (and r) into the buffers; True when r was given."""
        try:
            if x.shape != self._xshape:
                x = self._vector(x, 0)
        except AttributeError:
            x = self._vector(x, 0)
        self._x[...] = x
        if r is None:
            if self._default is None:
                raise TypeError(f"{self._law.name!r} has no default {self._labels[1]}; pass "
                                f"one: {self._labels[1]}={list(self._law.reference_names)}.")
            return False
        try:
            if r.shape != self._rshape:
                r = self._vector(r, 1)
        except AttributeError:
            r = self._vector(r, 1)
        self._r[...] = r
        return True

    def __call__(self, x, r=None) -> np.ndarray:
        """The control u for state ``x`` and reference ``r`` (default: the stored one).

        Raises
        ------
        ValueError
            Wrong shape, or a non-finite entry (named).
        """
        if self._law.memory:
            raise TypeError(f"{self._law.name!r} is stateful; call .step(x, r, dt).")
        (self._run_given if self._load(x, r) else self._run_default)()
        if self._flag_view[0] != 0.0:
            self._raise_nonfinite(r is None)
        return self._u.copy()

    # ------------------------------------------------------------ stateful
    def step(self, x, r, dt: float) -> np.ndarray:
        """One sample of a stateful law: u, and the memory advanced to ``m_next``.

        The memory starts from :meth:`reset` (default: :meth:`initial_memory` of the
        first reference). On an error the memory is left as it was.

        Raises
        ------
        ValueError
            dt not a finite number > 0, a wrong shape or a non-finite entry (named).
        """
        if self._static:
            raise TypeError(f"{self._law.name!r} is static; call it directly: c(x, r).")
        if type(dt) is not float:
            dt = self._checked_dt(dt)
        if not 0.0 < dt < _INF:
            raise ValueError(f"dt must be a finite number > 0 (the sample time in s); got "
                             f"{dt!r}.")
        try:  # _load, inlined: the step is the hottest call of a sampled loop
            if x.shape != self._xshape:
                x = self._vector(x, 0)
            given = r is not None
            if given and r.shape != self._rshape:
                r = self._vector(r, 1)
        except AttributeError:
            given = self._load(x, r)
        else:
            self._x[...] = x
            if given:
                self._r[...] = r
            elif self._default is None:
                self._load(x, r)  # raises: no default reference
        phase = self._phase
        if not self._memory_set:
            self._mem[phase][...] = self.initial_memory(self._r if given else self._rdef)
        self._dt_view[0] = dt
        self._runs[given][phase]()
        if self._flag_view[0] != 0.0:
            self._raise_nonfinite(not given)
        self._phase, self._memory_set = 1 - phase, True
        return self._u.copy()

    @staticmethod
    def _checked_dt(dt):
        if isinstance(dt, numbers.Real) and not isinstance(dt, bool):
            return float(dt)
        raise ValueError(f"dt must be a finite number > 0 (the sample time in s); got {dt!r}.")

    def initial_memory(self, r) -> np.ndarray:
        """Memory used when :meth:`step` runs before any :meth:`reset` value: zeros."""
        return np.zeros(len(self._law.memory))

    def reset(self, m0=None) -> None:
        """Forget the memory (``m0=None``: start again from :meth:`initial_memory`), or
        set it to ``m0``."""
        if m0 is None:
            self._memory_set = False
            return
        m0 = np.atleast_1d(np.asarray(m0, dtype=float))
        names = [s.name for s in self._law.memory]
        if m0.shape != (len(names),) or not np.all(np.isfinite(m0)):
            raise ValueError(f"memory must be {len(names)} finite numbers {names}; got "
                             f"{m0.tolist()}.")
        self._mem[self._phase][...] = m0
        self._memory_set = True

    @property
    def memory(self) -> np.ndarray | None:
        """The carried memory, or None before the first step after a reset."""
        return self._mem[self._phase].copy() if self._memory_set else None

    # ------------------------------------------------------------ batch
    def batch(self, states, refs=None) -> np.ndarray:
        """u for each row: ``states`` (N, nx), ``refs`` (N, nr), (nr,) or None -> (N, nu).

        Raises
        ------
        ValueError
            Wrong shapes, or a non-finite entry (named by row and column).
        """
        if self._law.memory:
            raise TypeError(f"{self._law.name!r} is stateful; batch its .function instead.")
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
        U[...] = vm_batch(self._function, X, R)
        if not np.all(np.isfinite(U)):
            self._raise_batch(X, R, stride, U, int(np.argmin(np.isfinite(U).all(axis=1))))
        return U

    def _batch_reference(self, refs, n):
        if refs is None:
            if self._default is None:
                raise TypeError(f"{self._law.name!r} has no default {self._labels[1]}; pass "
                                f"{self._labels[1]}s of shape ({n}, {self._nr}).")
            return np.ascontiguousarray(self._default).reshape(1, -1), 0
        R = np.asarray(refs, dtype=float)
        if R.shape == self._rshape:
            return np.ascontiguousarray(R).reshape(1, -1), 0
        if R.shape != (n, self._nr):
            raise self._shape_error(1, R.shape, single=False, n=n)
        return np.ascontiguousarray(R), self._nr

    # ------------------------------------------------------------ messages
    def _names(self, which: int) -> tuple[str, ...]:
        return self._law.state_names if which == 0 else self._law.reference_names

    def _vector(self, value, which: int) -> np.ndarray:
        label, names = self._labels[which], self._names(which)
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise ValueError(f"{label} must be {len(names)} numbers {list(names)}; got "
                             f"{value!r}.") from None
        if arr.shape != (len(names),):
            raise self._shape_error(which, arr.shape, single=True)
        return arr

    def _matrix(self, value, which: int) -> np.ndarray:
        arr = np.asarray(value, dtype=float)
        if arr.ndim != 2 or arr.shape[1] != len(self._names(which)):
            raise self._shape_error(which, arr.shape, single=False)
        return np.ascontiguousarray(arr)

    def _shape_error(self, which, got, single, n="N") -> ValueError:
        label, names = self._labels[which], self._names(which)
        want = f"({len(names)},)" if single else f"({n}, {len(names)})"
        noun = label if single else label + "s"
        return ValueError(f"{noun} must have shape {want} (entries {', '.join(names)}); got "
                          f"shape {tuple(got)}.")

    def _raise_nonfinite(self, default_ref: bool):
        r = self._rdef if default_ref else self._r
        groups = [(self._labels[0], self._law.state_names, self._x),
                  (self._labels[1], self._law.reference_names, r)]
        if self._law.memory:
            groups.append(("memory", tuple(s.name for s in self._law.memory),
                           self._mem[self._phase]))
        for label, names, values in groups:
            for i, v in enumerate(values):
                if not math.isfinite(v):
                    raise ValueError(f"{label}[{i}] ({names[i]}) is {v}; every entry must be "
                                     "finite.")
        raise ValueError(f"{self._law.name!r} returned a non-finite output "
                         f"{self._u.tolist()} for finite inputs {self._x.tolist()}, "
                         f"{r.tolist()}: the inputs are out of the law's numeric range.")

    def _check_rows(self, X, R, stride, first=0):
        """Raise for the first non-finite entry of rows ``first:`` of X (and R)."""
        for which, A in ((0, X[first:]), (1, R[first:] if stride else R)):
            bad = np.argwhere(~np.isfinite(A))
            if bad.size:
                row, col = int(bad[0][0]), int(bad[0][1])
                label, names = self._labels[which] + "s", self._names(which)
                broadcast = which == 1 and not stride
                where = f"[{col}]" if broadcast else f"[{row + first}, {col}]"
                raise ValueError(f"{label}{where} ({names[col]}) is {A[row, col]}; every "
                                 "entry must be finite.")

    def _raise_batch(self, X, R, stride, U, row):
        self._check_rows(X[:row + 1], R[:row + 1] if stride else R, stride, first=row)
        raise ValueError(f"{self._law.name!r} returned a non-finite output {U[row].tolist()} "
                         f"for the finite row {row}: {X[row].tolist()}.")


def compile_law(law, params: Mapping[str, float], **options) -> CompiledLaw:
    """Compile ``law`` with ``params`` baked in (see :class:`CompiledLaw`)."""
    return CompiledLaw(law, params, **options)


def __getattr__(name):
    # The course's controllers live in flatctl.controllers (built on this module).
    if name in ("PoseController", "FlatTracker"):
        from . import controllers
        return getattr(controllers, name)
    raise AttributeError(f"module 'flatctl.compiled' has no attribute {name!r}")
