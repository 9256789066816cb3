"""Generated C, built on this machine and run on rows from Python: :func:`build_c`.

The verifier, the tests and the benchmarks call the entry points of generated C through
this one harness: ``NAME.c`` and a small row-loop file are compiled (with the strict
flags, or others: ``-ffast-math``, another compiler) into a shared library loaded with
ctypes. Rows are passed in the C's precision, so float C gets exactly the floats it would
get on a target.
"""

from __future__ import annotations

import ctypes
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .._c import (
    SHARED_FLAGS,
    STRICT_C_FLAGS,
    Precision,
    build_library,
    check_identifier,
    precision_of,
    require_compiler,
)
from .._files import ensure_folder, write_file
from ..compile import controller_from_spec
from ..errors import CodegenError
from . import _templates as ct
from ._entries import Entry, c_entries
from ._sidecar import check_matching, read_sidecar, targets

__all__ = ["BuiltC", "build_c"]


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(ctypes.c_void_p)


class BuiltC:
    """Generated C loaded from a shared library: run its entry points on numpy rows.

    Made by :func:`build_c`; use it as a context manager (or call :meth:`close`) to
    remove the build folder it owns.
    """

    def __init__(self, lib, entries: list[Entry], prec: Precision, controller, compiler: str,
                 flags: tuple[str, ...], folder: tempfile.TemporaryDirectory | None):
        self._lib, self._folder = lib, folder
        self.entries, self.precision, self.controller = entries, prec, controller
        self.compiler, self.flags = compiler, flags

    def __enter__(self) -> BuiltC:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        if self._folder is not None:
            self._folder.cleanup()
            self._folder = None

    def entry(self, which: str | int) -> Entry:
        """The entry point by C name (``'tracker_step'``) or index."""
        for e in self.entries:
            if which in (e.c_name, e.index):
                return e
        raise CodegenError(f"No entry point {which!r}; the file has "
                           f"{[e.c_name for e in self.entries]}.")

    def run(self, which: str | int, X, R=None, M=None, DT=None):
        """``(U, M_next, codes)`` of the entry point on rows X (N, nx), R (N, nr) and,
        for a stateful one, M (N, nm) and DT (N,) -- each row from a fresh
        ``NAME_init(s, M[k])``. Inputs are rounded to the C's precision."""
        e, T = self.entry(which), self.precision.numpy
        X = np.ascontiguousarray(np.atleast_2d(X), dtype=T)
        n, (_, nr, nu), nm = len(X), e.dims, len(e.memory)
        R = np.ascontiguousarray(np.zeros((n, nr)) if R is None else np.atleast_2d(R), T)
        U: np.ndarray = np.zeros((n, nu), T)
        MN: np.ndarray = np.zeros((n, max(nm, 1)), T)
        RC = np.zeros(n, np.intc)
        fn = getattr(self._lib, f"flatctl_eval_{e.index}")
        if nm:
            M = np.ascontiguousarray(np.zeros((n, nm)) if M is None else M, T)
            DT = np.ascontiguousarray(np.full(n, 0.01) if DT is None else DT, T)
            fn(ctypes.c_longlong(n), *map(_ptr, (X, R, M, DT, U, MN, RC)))
        else:
            fn(ctypes.c_longlong(n), *map(_ptr, (X, R, U, RC)))
        return U.astype(float), MN[:, :nm].astype(float), RC.astype(int)

    def start(self, which: str | int, R, direction):
        """``(M, codes)`` of ``NAME_init_from_ref`` on reference rows and directions."""
        e, T = self.entry(which), self.precision.numpy
        if e.start is None:
            raise CodegenError(f"{e.c_name} has no NAME_init_from_ref.")
        R = np.ascontiguousarray(np.atleast_2d(R), T)
        D = np.ascontiguousarray(np.broadcast_to(direction, (len(R),)), np.intc)
        M: np.ndarray = np.zeros((len(R), len(e.memory)), T)
        RC = np.zeros(len(R), np.intc)
        getattr(self._lib, f"flatctl_start_{e.index}")(ctypes.c_longlong(len(R)), _ptr(R),
                                                       _ptr(D), _ptr(M), _ptr(RC))
        return M.astype(float), RC.astype(int)


def build_c(directory, name: str = "controller", *, controller=None,
            compiler: str | None = None, flags: Sequence[str] | None = None,
            build_dir=None) -> BuiltC:
    """Compile the generated ``NAME.c`` in ``directory`` with a row-loop harness.

    Parameters
    ----------
    directory, name : path-like, str
        Where :func:`flatctl.codegen.generate_c` wrote the files.
    controller : CompiledLaw, optional
        Needed only for laws the sidecar cannot rebuild (kind ``'law'``).
    compiler : str, optional
        Default :func:`flatctl.compile.find_compiler`.
    flags : sequence of str, optional
        Default :data:`STRICT_C_FLAGS` (``-shared -fPIC`` are added).
    build_dir : path-like, optional
        Where to build (kept); default a temporary folder removed by ``close()``.

    Raises
    ------
    CodegenError
        Missing or foreign files, no compiler, a build error (warnings are errors).
    """
    directory, name = Path(directory), check_identifier(name)
    data = read_sidecar(directory, name)
    prec = precision_of(data.get("precision"))
    controller = controller or controller_from_spec(data["controller"])
    check_matching(controller, data, targets(directory, name)[3])
    compiler = require_compiler(compiler)
    flags = tuple(STRICT_C_FLAGS if flags is None else flags)
    entries = c_entries(controller, name)
    temp = tempfile.TemporaryDirectory(prefix="flatctl-c-") if build_dir is None else None
    folder = ensure_folder(temp.name if temp is not None else build_dir)
    parts = [f'#include "{name}.h"\n']
    parts += [ct.harness(e.shape(name), prec, e.index, start=e.start is not None)
              for e in entries]
    harness = folder / f"{name}_harness.c"
    # a kept build folder is the caller's: rewritten in place, never through a link
    write_file(harness, "\n".join(parts), force=True)
    lib = folder / f"lib{name}_harness.so"
    try:
        build_library(compiler, [directory / f"{name}.c", harness], lib, flags, directory,
                      folder, f"{name}.c")
        loaded = ctypes.CDLL(str(lib))
    except (CodegenError, OSError) as exc:
        if temp is not None:
            temp.cleanup()
        if isinstance(exc, CodegenError):
            raise
        raise CodegenError(f"The built library {lib.name} cannot be loaded: {exc}") from None
    return BuiltC(loaded, entries, prec, controller, Path(compiler).name,
                  (*flags, *SHARED_FLAGS), temp)
