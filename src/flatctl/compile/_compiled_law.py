"""A static feedback law u = pi(x, r) compiled (:class:`CompiledLaw`), and
:func:`compile_law`, which compiles any law into the right kind.

Owns :class:`CompiledLaw` -- ``c(x, r)`` for one sample (the single-call path of
:class:`~flatctl.compile._compiled._Compiled`), ``c.batch(X, R)`` for rows (the law's C
row loop through ctypes, split over threads for large batches, or CasADi's VM mapped over
the rows), with the first non-finite entry or row named -- and :func:`compile_law`: a
:class:`CompiledLaw`, or a :class:`~flatctl.compile.StatefulCompiledLaw` when the law
carries memory, from a :class:`~flatctl.laws.FeedbackLaw` or a mapping ``{input:
expression}`` with the system it measures.

Threads: a static law is safe to share -- each thread that calls it gets its own buffers
(a ``threading.local`` set, made on its first call), and a batch allocates its output
and shares nothing, so results are bit for bit those of serial calls.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from ..errors import CallError, InputError, ModelError
from ..laws import FeedbackLaw
from ._buffers import real_array as _real_array
from ._compiled import _Compiled
from ._lowering import native_batch, vm_batch
from ._stateful_law import StatefulCompiledLaw

__all__ = ["CompiledLaw", "compile_law"]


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


def compile_law(law, params: Mapping[str, float] | None = None, *, system=None, **options
                ) -> CompiledLaw | StatefulCompiledLaw:
    """Compile ``law`` with ``params`` baked in: a :class:`CompiledLaw`, or a
    :class:`StatefulCompiledLaw` when the law carries memory.

    ``law`` is a :class:`~flatctl.laws.FeedbackLaw` (e.g. ``load_model(f).feedback_law``),
    or a mapping ``{input: expression}`` (``load_model(f).law``) together with
    ``system=`` (the regulator then measures the system's states). A law that knows
    values of its parameters (``load_model(f).feedback_law``: the file's ``[parameters]``)
    uses them where ``params`` gives none; otherwise ``params`` gives a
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
    if law.values:   # the law's known values (a model file's), and any given on top
        defaults = dict(law.values)
        if params is not None and not isinstance(params, Mapping):
            raise ModelError(f"params of {law.name!r} must be a mapping name -> value; got "
                             f"{type(params).__name__}. Fix: e.g. {{'k': 1.0}}.")
        merged = {**defaults, **dict(params or {})}
        # a model's values for parameters this law does not use are not an error
        params = {k: v for k, v in merged.items()
                  if k in law.parameter_names or k not in defaults}
    return cls(law, {} if params is None else params, **options)
