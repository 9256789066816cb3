"""The compiled closed-loop rollout behind :func:`flatctl.sim.simulate`.

One sample period of a sampled-data loop (the course's ``simulate_car_dyn``):

    u_k = pi(x_k, r_k)  (or (u_k, m_k+1) = pi(x_k, r_k, m_k, dt) for a stateful law),
    x_k+1 = RK4 step of length dt of dx/dt = f(x, u_k + w_k, p)  (zero-order hold),

as one CasADi Function ``step(x, m, r, w) -> (x_next, m_next, u)`` built from the
controller's ``.function`` and :func:`flatctl.compile.rk4_function`, expanded to
SX and unrolled with ``Function.mapaccum`` over a fixed chunk of steps. Two chunk
lengths (:data:`CHUNK_STEPS`) are compiled once per (system, controller, dt, params);
a horizon of any length runs as a sequence of chunks (the last one padded), so the
number of steps is not part of the cache key.

Backends: ``"c"`` generates C from the chunk functions, builds a shared library with
the system compiler (:func:`flatctl.compile.load_shared`: ``$CC``, else ``cc``/``gcc``;
``-O2 -std=c99 -shared -fPIC``), cached on disk under :func:`flatctl.compile.cache_dir`
(``$FLATCTL_CACHE_DIR`` or the per-user cache) keyed by a hash of the source and the build
command, checked before loading (owner, mode, SHA-256; its C names carry the step's
identity), and calls it through ctypes on the caller's numpy buffers (no copies); ``"vm"``
evaluates the same functions in CasADi's virtual machine; ``"auto"`` takes ``"c"`` when a
compiler exists.
Nothing here is symbolic: no sympy on the run path.
"""

from __future__ import annotations

import ctypes
import threading
import warnings
from collections import OrderedDict
from pathlib import Path

import casadi as ca
import numpy as np

from .._c import casadi_source, find_compiler, load_shared, source_tag
from ..compile import plant_step
from ..errors import CodegenError, InputError, ModelError

__all__ = ["BACKENDS", "CFLAGS", "CHUNK_STEPS", "MAX_INLINE_INSTRUCTIONS", "ChunkedMap", "Rollout",
           "clear_rollout_cache",
           "compiled_rollout", "step_function"]

#: The two chunk lengths (steps) of the compiled rollout: long chunks carry the bulk of a
#: horizon, short ones the remainder, so at most 255 padded steps are ever computed.
#: 4096 steps of ~0.1 us dwarf the ~5 us cost of one ctypes call.
CHUNK_STEPS = (4096, 256)
#: Accepted values of ``backend``.
BACKENDS = ("auto", "c", "vm")
#: A step whose expansion to SX is longer than this many instructions keeps its function
#: calls and runs in CasADi's VM (a C compiler needs minutes for straight-line code of a
#: few 10^5 instructions; the laws of flatctl have a few hundred).
MAX_INLINE_INSTRUCTIONS = 50_000
#: Compiler flags of the rollout library (:data:`flatctl.compile.SHARED_FLAGS` are added).
CFLAGS = ("-O2", "-std=c99")
_MEMORY_CACHE: OrderedDict = OrderedDict()
_MEMORY_LOCK = threading.Lock()
_MEMORY_CACHE_SIZE = 32


# ---------------------------------------------------------------- the step function
def _controller_kind(controller) -> str:
    if controller is None:
        return "open-loop"
    memory = tuple(getattr(controller.law, "memory", ()))
    n_in = controller.function.n_in()
    if (n_in == 4) != bool(memory):
        raise ModelError(
            f"Controller {controller.law.name!r}: its law has {len(memory)} memory symbols "
            f"but its function takes {n_in} inputs; the protocol is (x, r) -> (u) for a static "
            "law and (x, r, m, dt) -> (u, m_next) for a stateful one. Fix: rebuild the "
            "compiled controller from its law.")
    return "stateful" if memory else "static"


def step_function(sys, controller, dt: float, params=()) -> ca.Function:
    """``step(x, m, r, w) -> (x_next, m_next, u)``: one ZOH sample period, RK4 plant.

    ``controller`` follows the compiled-controller protocol (``.law``, ``.function``) or
    is None (open loop: ``r`` is the input u_d itself). ``w`` is added to the commanded
    input ``u`` before the plant sees it; ``u`` is returned as commanded.

    Examples
    --------
    >>> from flatctl.symbolic import unicycle
    >>> step = step_function(unicycle(), None, 0.5)
    >>> x_next, _, u = step([0, 0, 0], [], [1.0, 0.0], [0.0, 0.0])
    >>> x_next.full().ravel().tolist(), u.full().ravel().tolist()
    ([0.5, 0.0, 0.0], [1.0, 0.0])
    """
    kind = _controller_kind(controller)
    nx, nu = sys.nstates, sys.ninputs
    nm = len(controller.law.memory) if kind == "stateful" else 0
    nr = nu if kind == "open-loop" else controller.function.size1_in(1)
    x, m = ca.MX.sym("x", nx), ca.MX.sym("m", nm)
    r, w = ca.MX.sym("r", nr), ca.MX.sym("w", nu)
    if kind == "open-loop":
        u, m_next = r, m
    elif kind == "static":
        u, m_next = controller.function(x, r), m
    else:
        u, m_next = controller.function(x, r, m, dt)
    x_next = plant_step(sys)(x, u + w, ca.DM(list(params)), dt)
    # dense outputs: a structurally zero command (u = 0) must still be written as zeros
    x_next, m_next, u = (ca.densify(e) for e in (x_next, m_next, u))
    step = ca.Function("flatctl_step", [x, m, r, w], [x_next, m_next, u],
                       ["x", "m", "r", "w"], ["x_next", "m_next", "u"])
    try:
        expanded = step.expand()
    except RuntimeError:  # an External or otherwise non-expandable controller: MX (VM only)
        return step
    # an External stays a call inside SX (no C to generate for it), and a controller that
    # calls its pieces many times (an MPC's interior-point iterations) would inline
    # into straight-line code too long to compile: both keep the MX step (VM)
    # the length first: it alone decides for the long ones (an MPC's step expands to
    # millions of instructions, whose scan for calls, one Python call each, took seconds)
    if expanded.n_instructions() > MAX_INLINE_INSTRUCTIONS:
        return step
    calls = any(expanded.instruction_id(k) == ca.OP_CALL
                for k in range(expanded.n_instructions()))
    return step if calls else expanded


# ---------------------------------------------------------------- shared library
def _tag(function: ca.Function) -> str:
    """The identity the exported names of ``function``'s chunks carry: a hash of its C."""
    return source_tag(casadi_source([function], "flatctl_rollout_") + repr(CHUNK_STEPS))


def _load_library(functions: list[ca.Function]) -> tuple[ctypes.CDLL, Path]:
    """C of ``functions`` in one shared library, built once per source hash and checked
    (:func:`flatctl.compile.load_shared`, under :func:`flatctl.compile.cache_dir`): it must
    export each function and its ``_work`` query under their identity-bearing names."""
    symbols = [n for f in functions for n in (f.name(), f"{f.name()}_work")]
    lib, path = load_shared(casadi_source(functions, "flatctl_rollout_"), "rollout", symbols,
                            flags=CFLAGS)
    return lib, Path(path)


class _CFunction:
    """One generated CasADi function in a shared library, called on numpy buffers.

    The work arrays are per thread, so threads may share one cached rollout.
    """

    def __init__(self, lib: ctypes.CDLL, name: str, n_in: int, n_out: int):
        self._f = getattr(lib, name)
        self._f.restype = ctypes.c_int
        self._f.argtypes = [ctypes.c_void_p] * 4 + [ctypes.c_int]
        sizes = [ctypes.c_longlong() for _ in range(4)]
        getattr(lib, f"{name}_work")(*[ctypes.byref(s) for s in sizes])
        self._sizes = tuple(max(s.value, 1) for s in sizes)
        self._local = threading.local()
        self.n_in, self.n_out = n_in, n_out

    def _work(self):
        work = getattr(self._local, "work", None)
        if work is None:
            n_arg, n_res, n_iw, n_w = self._sizes
            work = ((ctypes.c_void_p * n_arg)(), (ctypes.c_void_p * n_res)(),
                    (ctypes.c_longlong * n_iw)(), np.empty(n_w))
            self._local.work = work
        return work

    def __call__(self, inputs, outputs) -> None:
        arg, res, iw, w = self._work()
        for i, a in enumerate(inputs):
            arg[i] = a.ctypes.data if a.size else None
        for i, a in enumerate(outputs):
            res[i] = a.ctypes.data if a.size else None
        if self._f(arg, res, iw, w.ctypes.data, 0):
            raise CodegenError("The compiled rollout returned an error code.")


# ---------------------------------------------------------------- the rollout
class Rollout:
    """A compiled rollout: chunk functions of :data:`CHUNK_STEPS` steps and their runner.

    Attributes
    ----------
    step : casadi.Function
        ``(x, m, r, w) -> (x_next, m_next, u)``.
    chunks : tuple of casadi.Function
        The mapaccum'ed step, one per chunk length.
    backend : {"c", "vm"}
    library : pathlib.Path or None
        The shared library (backend ``"c"``).
    """

    def __init__(self, step: ca.Function, backend: str):
        self.step = step
        self.nx, self.nm, self.nr, self.nu = (step.size1_in(i) for i in range(4))
        # the C names carry the step's identity: flatctl_rollout_<tag>_4096, ..._256
        prefix = f"flatctl_rollout_{_tag(step)}" if backend == "c" else "flatctl_rollout"
        self.chunks = tuple(step.mapaccum(f"{prefix}_{k}", k, 2) for k in CHUNK_STEPS)
        self.backend, self.library = backend, None
        if backend == "c":
            lib, self.library = _load_library(list(self.chunks))
            self._c = tuple(_CFunction(lib, f.name(), 4, 3) for f in self.chunks)

    def _call(self, which: int, x, m, r, w, xs, ms, us) -> None:
        if self.backend == "c":
            self._c[which]((x, m, r, w), (xs, ms, us))
            return
        out = self.chunks[which](x.reshape(-1, 1), m.reshape(-1, 1), r.T, w.T)
        for dest, value in zip((xs, ms, us), out):
            dest[...] = value.full().T

    def run(self, x0, m0, R, W, X, M, U) -> int | None:
        """Fill ``X[1:]``, ``M[1:]``, ``U`` from ``x0``, ``m0``; stop at a non-finite state.

        ``R`` (n or 1, nr) and ``W`` (n or 1, nu) are per-step rows (one row: held for all
        steps); ``X`` (n+1, nx), ``M`` (n+1, nm), ``U`` (n, nu) are C-contiguous outputs
        written in place (row = time). Returns the first step k whose x_k+1 or m_k+1 is not
        finite, or None.
        """
        n = U.shape[0]
        held: dict[tuple[int, int], np.ndarray] = {}
        X[0], M[0] = x0, m0
        k0 = 0
        while k0 < n:
            which = 0 if n - k0 >= CHUNK_STEPS[0] else 1
            length = min(CHUNK_STEPS[which], n - k0)
            bad = self._chunk(which, k0, length, R, W, X, M, U, held)
            if bad is not None:
                return k0 + bad
            k0 += length
        return None

    def _chunk(self, which, k0, length, R, W, X, M, U, held) -> int | None:
        size = CHUNK_STEPS[which]
        pad = length < size
        rows = [self._rows(A, k0, length, size, held) for A in (R, W)]
        outs = [np.empty((size, A.shape[1])) if pad else A[s:s + size]
                for A, s in ((X, k0 + 1), (M, k0 + 1), (U, k0))]
        self._call(which, X[k0], M[k0], *rows, *outs)
        if pad:
            X[k0 + 1:k0 + 1 + length] = outs[0][:length]
            M[k0 + 1:k0 + 1 + length] = outs[1][:length]
            U[k0:k0 + length] = outs[2][:length]
        xs, ms = X[k0 + 1:k0 + 1 + length], M[k0 + 1:k0 + 1 + length]
        if np.isfinite(xs).all() and np.isfinite(ms).all():
            return None
        ok = np.isfinite(xs).all(axis=1) & np.isfinite(ms).all(axis=1)
        return int(np.argmin(ok))

    @staticmethod
    def _rows(A, k0, length, size, held):
        """Rows k0 .. k0+size of ``A`` (padded with its last row); a one-row ``A`` is
        repeated once per chunk size and kept in ``held``."""
        if A.shape[0] == 1:
            key = (id(A), size)
            if key not in held:
                held[key] = np.ascontiguousarray(np.broadcast_to(A, (size, A.shape[1])))
            return held[key]
        if length == size:
            return A[k0:k0 + size]
        out = np.empty((size, A.shape[1]))
        out[:length], out[length:] = A[k0:k0 + length], A[k0 + length - 1]
        return out


def _resolve_backend(backend: str, step: ca.Function) -> str:
    if backend not in BACKENDS:
        raise InputError(f"backend must be one of {BACKENDS}; got {backend!r}. Fix: use 'auto'.")
    if backend == "vm":
        return "vm"
    expandable = step.is_a("SXFunction")
    if backend == "c" and not expandable:
        raise CodegenError("backend='c' needs a controller function that expands to SX (this "
                           "one does not, e.g. an External). Fix: use backend='vm'.")
    if backend == "c":
        return "c"
    return "c" if expandable and find_compiler() is not None else "vm"


def compiled_rollout(sys, controller, dt: float, params=(), backend: str = "auto") -> Rollout:
    """The :class:`Rollout` of (system, controller, dt, params), built once and cached.

    The cache holds the controller's function, so its ``id`` stays unique while cached.
    With ``backend="auto"`` a failing C build falls back to the VM with a warning.
    """
    fn = None if controller is None else controller.function
    key = (sys, id(fn), float(dt), tuple(float(p) for p in params), backend)
    with _MEMORY_LOCK:                  # simulations may run in several threads
        hit = _MEMORY_CACHE.get(key)
        if hit is not None and hit[0] is fn:
            _MEMORY_CACHE.move_to_end(key)
            return hit[1]
    step = step_function(sys, controller, dt, params)
    chosen = _resolve_backend(backend, step)
    try:
        rollout = Rollout(step, chosen)
    except CodegenError as exc:
        if backend != "auto":
            raise
        warnings.warn(f"{exc} Falling back to CasADi's VM.", RuntimeWarning, stacklevel=2)
        rollout = Rollout(step, "vm")
    with _MEMORY_LOCK:
        _MEMORY_CACHE[key] = (fn, rollout)
        while len(_MEMORY_CACHE) > _MEMORY_CACHE_SIZE:
            _MEMORY_CACHE.popitem(last=False)
    return rollout


def clear_rollout_cache() -> None:
    """Forget the rollouts built in this process (the libraries on disk stay cached)."""
    with _MEMORY_LOCK:
        _MEMORY_CACHE.clear()


class ChunkedMap:
    """A CasADi Function mapped over rows of numpy arrays, chunk by chunk.

    ``fn`` takes column vectors; called with arrays of shape (n or 1, size_in(i)) (one
    row = one evaluation, a single row is held for all n), it returns one (n, size_out(j))
    array per output. Backend ``"c"`` runs ``fn.map(CHUNK_STEPS[0])`` from a shared library
    (built and cached like the rollout), ``"vm"`` CasADi's own evaluation.
    """

    def __init__(self, fn: ca.Function, backend: str):
        self.function, self.size = fn, CHUNK_STEPS[0]
        self.backend = _resolve_backend(backend, fn)
        name = f"{fn.name()}_{_tag(fn)}_map" if self.backend == "c" else f"{fn.name()}_map"
        self._mapped = fn.map(name, "serial", self.size, [], [])
        if self.backend == "c":
            lib, _ = _load_library([self._mapped])
            self._c = _CFunction(lib, self._mapped.name(), fn.n_in(), fn.n_out())

    def __call__(self, *inputs) -> list[np.ndarray]:
        n = max(a.shape[0] for a in inputs)
        outs = [np.empty((n, self.function.size1_out(j))) for j in range(self.function.n_out())]
        if self.backend == "vm":
            values = self.function(*[np.asarray(a).T for a in inputs])
            values = values if isinstance(values, (list, tuple)) else [values]
            for dest, v in zip(outs, values):
                dest[...] = np.broadcast_to(v.full().T, dest.shape)
            return outs
        held: dict[tuple[int, int], np.ndarray] = {}
        for k0 in range(0, n, self.size):
            length = min(self.size, n - k0)
            rows = [Rollout._rows(a, k0, length, self.size, held) for a in inputs]
            scratch = [np.empty((self.size, o.shape[1])) for o in outs]
            self._c(rows, scratch)
            for dest, s in zip(outs, scratch):
                dest[k0:k0 + length] = s[:length]
        return outs
