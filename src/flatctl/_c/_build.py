"""C building blocks shared by compiled laws, trackers and :mod:`flatctl.codegen`.

- :func:`find_compiler`: the system C compiler (``$CC``, else ``cc``, else ``gcc``).
- :func:`cache_dir`: where built libraries are kept (``$FLATCTL_CACHE_DIR``, else the
  per-user cache directory).
- :func:`casadi_source`: CasADi's generated C for some Functions, made clean under
  ``-std=c99 -Wall -Wextra -Werror -pedantic`` (CasADi leaves some parameters unused).
- :func:`build_shared`: compile a source into a shared library once; the file name holds
  a hash of the source, the compiler and the flags, so a cached library is reused only
  for exactly the same build. :func:`load_shared` builds and loads it, and checks that it
  exports the symbols the caller expects.
- :func:`batch_kernel` / :func:`bind_batch`: a C row loop around a CasADi Function
  ``(x, r, p) -> u`` and its ctypes binding.

The cache behind :func:`build_shared` is trusted only as far as it is private: owner and
mode checks, a SHA-256 record per library, a private fallback folder
(:mod:`flatctl._c._cache`). Every exported symbol carries the identity of what was
compiled (:func:`source_tag`: e.g. ``pose_<hash>_fast``, ``flatctl_rollout_<hash>_4096``),
and :func:`load_shared` refuses (and rebuilds) a library without the symbols expected, so
two laws are never confused.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import re
import shutil
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import casadi as ca

from ..errors import CodegenError
from . import _cache
from ._cache import STALE_SECONDS, cache_dir

__all__ = [
    "DOUBLE_P",
    "FAST_MATH_FLAGS",
    "SHARED_FLAGS",
    "STALE_SECONDS",
    "STRICT_C_FLAGS",
    "STRICT_FLAGS",
    "batch_kernel",
    "bind_batch",
    "build_library",
    "build_shared",
    "cache_dir",
    "casadi_source",
    "compile_command",
    "find_compiler",
    "load_shared",
    "require_compiler",
    "run_compiler",
    "source_tag",
]

#: The warning-free standard of the C flatctl builds for itself (native laws, rollouts).
STRICT_FLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2")
#: The warning-free standard generated C meets (the verifier builds it with these).
STRICT_C_FLAGS = ("-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
                  "-Wshadow", "-Wdouble-promotion", "-Wcast-qual", "-Wstrict-prototypes",
                  "-Wmissing-prototypes", "-Wfloat-conversion")
#: Extra flags for a shared library loaded with ctypes.
SHARED_FLAGS = ("-shared", "-fPIC")
#: Flags that, given to gcc (before 13) at link time, pull in ``crtfastmath.o``: its
#: constructor sets flush-to-zero / denormals-are-zero for the whole process that loads the
#: library, changing every later float result there. :func:`build_library` compiles with
#: them and links without them.
FAST_MATH_FLAGS = ("-ffast-math", "-Ofast", "-funsafe-math-optimizations")

#: ctypes type of ``double *``.
DOUBLE_P = ctypes.POINTER(ctypes.c_double)

_FUNC_DEF = re.compile(r"^(?:static |CASADI_SYMBOL_EXPORT )*[A-Za-z_][\w \*]*?\b\w+\(([^()]*)\)"
                       r"\s*\{\s*$")


def find_compiler() -> str | None:
    """The C compiler to use, or None when there is none.

    ``$CC`` when set (a name on ``PATH`` or a path), else ``cc``, else ``gcc``.

    Examples
    --------
    >>> find_compiler() is None or isinstance(find_compiler(), str)
    True
    """
    for name in (os.environ.get("CC"), "cc", "gcc"):
        if name and shutil.which(name):
            return shutil.which(name)
    return None


def require_compiler(compiler: str | None = None) -> str:
    """``compiler`` (default :func:`find_compiler`) when it runs here, else a CodegenError
    that names what was looked for and the fix."""
    compiler = compiler or find_compiler()
    if compiler is None or shutil.which(compiler) is None:
        raise CodegenError(f"No C compiler found ({compiler or '$CC, cc, gcc'}); cannot build "
                           "the generated C. Fix: install gcc or set CC.")
    return compiler


def build_library(compiler: str, sources: Sequence[Path], library: Path,
                  flags: Sequence[str], include: Path, folder: Path, what: str) -> None:
    """Build the shared ``library`` from C ``sources`` (headers from ``include``) with
    ``flags`` plus :data:`SHARED_FLAGS`, for loading with ctypes.

    The one build of generated C (the verifier, the self-test harness, the benchmarks, the
    tests): :data:`FAST_MATH_FLAGS` reach the compile step only -- objects are compiled in
    ``folder`` and linked without them, so the library never changes the floating-point
    mode of the process that loads it.
    """
    if not any(f in FAST_MATH_FLAGS for f in flags):
        run_compiler(compile_command(compiler, sources, library,
                                     (*flags, *SHARED_FLAGS, f"-I{include}")), what)
        return
    objects = []
    for src in sources:
        obj = folder / (Path(src).stem + ".o")
        run_compiler([compiler, *flags, "-fPIC", f"-I{include}", "-c", str(src), "-o",
                      str(obj)], Path(src).name)
        objects.append(obj)
    link = [f for f in flags if f not in FAST_MATH_FLAGS and not f.startswith(("-W", "-std",
                                                                             "-pedantic"))]
    run_compiler(compile_command(compiler, objects, library, (*link, *SHARED_FLAGS)), what)


def _silence_unused(source: str) -> str:
    """Add ``(void)p;`` for every parameter of every function CasADi defines."""
    out = []
    for line in source.splitlines():
        out.append(line)
        m = _FUNC_DEF.match(line)
        if not m or m.group(1).strip() in ("", "void"):
            continue
        names = [re.findall(r"\w+", p)[-1] for p in m.group(1).split(",")]
        out.append("  " + " ".join(f"(void){n};" for n in names))
    return "\n".join(out) + "\n"


def casadi_source(functions: Sequence[ca.Function], prefix: str) -> str:
    """CasADi's C for ``functions`` (one translation unit, no header, no main).

    Internal helpers get the prefix ``prefix`` so that several generated files link
    together; the public entry points keep the Functions' own names.

    Examples
    --------
    >>> import casadi as ca
    >>> x = ca.SX.sym("x")
    >>> src = casadi_source([ca.Function("twice", [x], [2 * x])], "demo_")
    >>> "int twice(const casadi_real** arg" in src
    True
    """
    gen = ca.CodeGenerator(f"{prefix}casadi.c", {"with_header": False, "casadi_real": "double",
                                                 "prefix": prefix})
    for f in functions:
        gen.add(f)
    return _silence_unused(gen.dump())


def compile_command(compiler: str, sources: Sequence[Path], output: Path,
                    flags: Sequence[str]) -> list[str]:
    """The argument list that builds ``sources`` into ``output`` (libm linked last)."""
    return [compiler, *flags, *map(str, sources), "-o", str(output), "-lm"]


def run_compiler(command: list[str], what: str, cwd: Path | None = None
                 ) -> subprocess.CompletedProcess:
    """Run a compiler command (in ``cwd``); CodegenError with its messages when it fails."""
    try:
        done = subprocess.run(command, capture_output=True, text=True, timeout=300, cwd=cwd)
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise CodegenError(f"Could not run the C compiler for {what}: {exc}. Fix: check $CC "
                           "or install gcc.") from exc
    if done.returncode != 0:
        raise CodegenError(f"The C compiler failed on {what} (exit {done.returncode}):\n"
                           f"{done.stderr.strip()}\nCommand: {' '.join(command)}")
    return done


def source_tag(source: str) -> str:
    """A short hash of ``source``: the identity that exported symbols carry.

    Examples
    --------
    >>> len(source_tag("int f(void) { return 0; }"))
    12
    """
    return hashlib.sha256(source.encode()).hexdigest()[:12]


def _cannot_build(stem: str, folder: Path, exc: OSError) -> CodegenError:
    return CodegenError(f"Cannot build {stem}.c: {exc.strerror or exc} in the temporary cache "
                        f"{folder}. Fix: free disk space there, or set FLATCTL_CACHE_DIR to "
                        "a folder only you can write.")


def _build_into(folder: Path, library: Path, source: str, compiler: str,
                flags: Sequence[str], stem: str) -> None:
    """Compile in a private build folder inside ``folder``, then install the library."""
    tmp = Path(tempfile.mkdtemp(prefix=".build-", dir=folder))
    try:
        (tmp / f"{stem}.c").write_text(source)
        # relative names, run in the build folder: the same source gives the same bytes
        run_compiler(compile_command(compiler, [Path(f"{stem}.c")], Path(library.name), flags),
                     f"{stem}.c", cwd=tmp)
        _cache.install(tmp / library.name, library)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def build_shared(source: str | Callable[[], str], stem: str, *, compiler: str | None = None,
                 flags: Sequence[str] = ("-O2", "-std=c99"), key: str | None = None) -> Path:
    """Compile ``source`` into a shared library in :func:`cache_dir`, once.

    A cached library is returned only after the checks of :mod:`flatctl.compile._cache`
    (owner, mode, a regular file, its SHA-256 against this user's record); a damaged or
    foreign entry is rebuilt, and a cache that cannot be used is replaced by a private
    temporary one (one warning).

    Parameters
    ----------
    source : str or callable
        A complete C translation unit, or a function that writes it (called only when
        the library must be built; then ``key`` is required).
    stem : str
        The start of the library file name.
    compiler : str, optional
        Default :func:`find_compiler`.
    flags : sequence of str
        Compiler flags; :data:`SHARED_FLAGS` are added.
    key : str, optional
        What identifies the source instead of its text (with the compiler, the flags and
        CasADi's version): a digest of everything the source is written from, so that a
        cached library is found without writing the C (see
        :meth:`flatctl._c.IterativeStep.native`). Default: the source text itself.

    Returns
    -------
    pathlib.Path
        The library, named ``<stem>_<hash>.so`` (``.dll`` on Windows).

    Raises
    ------
    CodegenError
        No compiler, the compiler failed (its messages are included), or not even a
        private temporary folder can be written.
    """
    compiler = compiler or find_compiler()
    if compiler is None:
        raise CodegenError("No C compiler found ($CC, cc, gcc). Fix: install gcc or set CC.")
    flags = (*flags, *SHARED_FLAGS)
    if key is None and not isinstance(source, str):
        raise CodegenError("build_shared: a source written on demand needs a key= that "
                           "identifies it. Fix: pass key=<digest of what writes it>.")
    identity = source if key is None else f"key:{key}"
    casadi_version = ca.__version__  # type: ignore[attr-defined]  # missing from CasADi's stubs
    full = "\0".join((str(identity), compiler, *flags, casadi_version)).encode()
    suffix = ".dll" if os.name == "nt" else ".so"
    name = f"{stem}_{hashlib.sha256(full).hexdigest()[:20]}{suffix}"
    text: str | None = source if isinstance(source, str) else None
    with _cache.LOCK:
        folder = _cache.cache_folder()
        while True:
            library = folder / name
            if _cache.verified(library):
                return library
            try:
                if text is None:
                    text = source() if callable(source) else source
                _build_into(folder, library, text, compiler, flags, stem)
                return library
            except OSError as exc:      # the cache cannot be written: the private folder
                fallback = _cache.fallback_for(folder, exc)
                if fallback is None:
                    raise _cannot_build(stem, folder, exc) from None
                folder = fallback


def load_shared(source: str, stem: str, symbols: Sequence[str], *,
                compiler: str | None = None, flags: Sequence[str] = ("-O2", "-std=c99")
                ) -> tuple[ctypes.CDLL, str]:
    """:func:`build_shared`, loaded with ctypes: ``(library, the path it was loaded as)``.

    The library must export every name in ``symbols`` (names that carry the identity of
    the source, see :func:`source_tag`); one that does not is removed and rebuilt. Pass
    the path returned to anything else that loads the library (``casadi.external``), so
    that it gets the library loaded here.

    Raises
    ------
    CodegenError
        As :func:`build_shared`, or the library cannot be loaded or lacks the symbols.
    """
    problem = ""
    for attempt in range(2):
        path = build_shared(source, stem, compiler=compiler, flags=flags)
        # a library rebuilt in this process is loaded under another spelling of its path:
        # the dynamic loader would hand back the one it loaded under that name before
        name = str(path) if attempt == 0 else os.path.join(str(path.parent), ".", path.name)
        try:
            lib = ctypes.CDLL(name)
        except OSError as exc:
            problem = f"it cannot be loaded ({exc})"
        else:
            missing = [s for s in symbols if not hasattr(lib, s)]
            if not missing:
                return lib, name
            problem = f"it does not export {missing}"
        with _cache.LOCK:
            _cache.discard(path)
    raise CodegenError(f"The library built from {stem}.c is not the one expected: {problem}. "
                       "Fix: set FLATCTL_CACHE_DIR to a new empty folder, or use "
                       "backend='vm'.")


_KERNEL = """
static int %(symbol)s_finite(const double *v, long long n) {
  long long i;
  for (i = 0; i < n; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}

/* u[k] = f(x[k], r[k * r_stride / nr], p) for k < n; -1, or the first row with a
   non-finite input, output or range-checked intermediate (evaluation stops there). */
CASADI_SYMBOL_EXPORT long long %(symbol)s(long long n, const double *x, const double *r,
    long long r_stride, const double *p, double *u) {
  const casadi_real *arg[%(sz_arg)d];
  casadi_real *res[%(sz_res)d];
  casadi_int iw[%(sz_iw)d];
  casadi_real w[%(sz_w)d];
  const casadi_real zero = 0.0;
  casadi_real flag = 0.0;
  long long k;
  arg[2] = p;
  arg[3] = &zero;
  res[1] = &flag;
  for (k = 0; k < n; ++k) {
    arg[0] = x + k * %(nx)d;
    arg[1] = r + k * r_stride;
    res[0] = u + k * %(nu)d;
    if (!%(symbol)s_finite(arg[0], %(nx)d) || !%(symbol)s_finite(arg[1], %(nr)d)) return k;
    if (%(fname)s(arg, res, iw, w, 0)) return k;
    if (!(flag == 0.0) || !%(symbol)s_finite(res[0], %(nu)d)) return k;
  }
  return -1;
}
"""


def batch_kernel(function: ca.Function, symbol: str = "flatctl_batch") -> str:
    """C of ``symbol(n, x, r, r_stride, p, u)``: a row loop around ``function``.

    ``function`` is a flagged law ``(x[nx], r[nr], p[np], z) -> (u[nu], flag)``
    (:func:`flatctl.compile._lowering.flagged_function`, called with z = 0) and must be
    in the same translation unit (:func:`casadi_source`). Rows of ``x`` (N, nx) and
    ``u`` (N, nu) are contiguous; ``r`` advances by ``r_stride`` doubles per row (0: one
    reference for all rows). The loop returns -1, or the first row with a non-finite
    input or output or a nonzero flag (the range rule).
    """
    sizes = {"sz_arg": function.sz_arg(), "sz_res": function.sz_res(),
             "sz_iw": max(1, function.sz_iw()), "sz_w": max(1, function.sz_w()),
             "nx": function.numel_in(0), "nr": function.numel_in(1),
             "nu": function.numel_out(0), "fname": function.name(), "symbol": symbol}
    return _KERNEL % sizes


def bind_batch(lib: ctypes.CDLL, symbol: str = "flatctl_batch"):
    """The ctypes function ``symbol`` of a library holding :func:`batch_kernel`."""
    entry = getattr(lib, symbol)
    entry.argtypes = [ctypes.c_longlong, DOUBLE_P, DOUBLE_P, ctypes.c_longlong, DOUBLE_P,
                      DOUBLE_P]
    entry.restype = ctypes.c_longlong
    # keeps the library loaded as long as the entry lives (ctypes function pointers take
    # attributes; typeshed does not declare this one)
    entry.library = lib
    return entry
