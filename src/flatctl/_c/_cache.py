"""The cache of built libraries, trusted only as far as it is private.

A cached library is code that runs in the process that loads it, so (what
:func:`flatctl.compile.build_shared` relies on):

- the cache folder (:func:`cache_dir`) and its ``compiled`` folder are created 0700,
  whatever the umask. Before every use both are checked: folders (not links) owned by the
  current user and writable by no one else, and the folder holding the cache (resolved)
  not writable by others unless it has the sticky bit (so no one can rename it away);
- a library is trusted (:func:`verified`) only when it is a regular file (not a link)
  owned by the user and writable by no one else, whose SHA-256 equals the record
  ``<library>.sha256`` written beside it when this user built it (:func:`install`). A
  planted, swapped, truncated (so no SIGBUS on loading), empty or garbage file, a folder
  or an unreadable entry in its place is detected before anything loads it, and removed
  so that it is rebuilt;
- a cache that cannot be used -- not the user's, writable by others, read-only, a full
  disk -- gives one :class:`RuntimeWarning` naming it and the fix, and the process builds
  in a private temporary folder instead (0700, removed at exit): :func:`cache_folder`,
  :func:`fallback_for`;
- a library is put in place by rename after fsync, its record first; build folders a
  killed build left behind (older than :data:`STALE_SECONDS`, the user's) are removed on
  first use of a cache folder in a process.

On Windows (no user ids or permission bits) the ownership and mode checks are skipped;
the content check holds everywhere.
"""

from __future__ import annotations

import atexit
import contextlib
import hashlib
import os
import re
import shutil
import stat
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

from ..errors import CodegenError

__all__ = ["LOCK", "STALE_SECONDS", "cache_dir", "cache_folder", "clear_caches", "discard",
           "fallback_for", "install", "remember", "verified"]

#: A build folder in the cache older than this (seconds) is left over from a killed build.
STALE_SECONDS = 3600.0
#: Held while a library is checked, built or removed (builds in threads of one process).
LOCK = threading.RLock()

_FALLBACK: dict[str, Path] = {}     # configured cache folder -> this process's private one
_SWEPT: set[str] = set()            # folders whose stale build folders were removed


def cache_dir() -> Path:
    """The directory of cached builds: ``$FLATCTL_CACHE_DIR``, else the per-user cache.

    The per-user cache is ``$XDG_CACHE_HOME/flatctl`` (``~/.cache/flatctl``) on Linux,
    ``~/Library/Caches/flatctl`` on macOS and ``%LOCALAPPDATA%\\flatctl`` on Windows.

    Examples
    --------
    >>> cache_dir().name != ""
    True
    """
    env = os.environ.get("FLATCTL_CACHE_DIR")
    if env:
        return Path(env)
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "flatctl"
    if os.name == "nt" and os.environ.get("LOCALAPPDATA"):
        return Path(os.environ["LOCALAPPDATA"]) / "flatctl"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "flatctl"


# ---------------------------------------------------------------- folders
class _Unsafe(Exception):
    """Internal: why a cache folder cannot be trusted (turned into the one warning)."""


def _uid() -> int | None:
    getuid = getattr(os, "getuid", None)
    return getuid() if getuid is not None else None   # None: Windows (ACLs, not modes)


def _check_private_dir(path: Path, *, repair: bool) -> None:
    """``path`` is a folder (not a link) of this user that no one else may write to."""
    st = os.lstat(path)
    if not stat.S_ISDIR(st.st_mode):
        raise _Unsafe(f"{path} is not a folder")
    uid = _uid()
    if uid is None:
        return
    if st.st_uid != uid:
        raise _Unsafe(f"{path} belongs to user id {st.st_uid}, not to you ({uid})")
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH):
        if not repair:
            raise _Unsafe(f"{path} is writable by others (mode {stat.S_IMODE(st.st_mode):o})")
        os.chmod(path, 0o700)
    if not os.access(path, os.W_OK | os.X_OK):
        raise _Unsafe(f"{path} is not writable")


def _private_dir(path: Path, *, repair: bool) -> None:
    """Create ``path`` 0700 (whatever the umask) if missing, then check it."""
    try:
        os.mkdir(path, 0o700)
    except FileExistsError:
        pass
    else:
        os.chmod(path, 0o700)
    _check_private_dir(path, repair=repair)


def _check_parent(root: Path) -> None:
    """Others must not be able to rename the cache folder away (sticky bit, or no write)."""
    if _uid() is None:
        return
    st = os.stat(root.parent)
    if st.st_mode & (stat.S_IWGRP | stat.S_IWOTH) and not st.st_mode & stat.S_ISVTX:
        raise _Unsafe(f"{root.parent} (holding the cache) is writable by others")


def _checked_folder(root: Path) -> Path:
    """``root/compiled``, created and checked (raises _Unsafe or OSError)."""
    root = Path(os.path.realpath(root))
    os.makedirs(root.parent, exist_ok=True)
    _private_dir(root, repair=False)
    _check_parent(root)
    folder = root / "compiled"
    _private_dir(folder, repair=True)     # flatctl's own folder: a loose mode is repaired
    return folder


def _fallback(root: Path, reason: str) -> Path:
    """This process's private cache instead of ``root`` (created once, one warning)."""
    key = str(root)
    folder = _FALLBACK.get(key)
    if folder is None:
        folder = Path(tempfile.mkdtemp(prefix="flatctl-cache-"))
        os.chmod(folder, 0o700)
        atexit.register(shutil.rmtree, folder, True)
        _FALLBACK[key] = folder
        warnings.warn(f"The flatctl cache {root} cannot be used ({reason}); this process "
                      f"builds its compiled libraries in the private temporary folder "
                      f"{folder} instead (rebuilt in every process). Fix: make {root} a "
                      "folder only you can write (e.g. chmod 700), or set FLATCTL_CACHE_DIR "
                      "to such a folder.", RuntimeWarning, stacklevel=5)
    return folder


def cache_folder() -> Path:
    """The checked ``compiled`` folder of :func:`cache_dir`, or this process's private
    fallback (with one warning) when the cache cannot be used."""
    root = cache_dir()
    if str(root) in _FALLBACK:
        return _FALLBACK[str(root)]
    try:
        folder = _checked_folder(root)
    except _Unsafe as exc:
        return _fallback(root, str(exc))
    except OSError as exc:
        return _fallback(root, f"{exc.strerror or exc}: {exc.filename or root}")
    if str(folder) not in _SWEPT:
        _SWEPT.add(str(folder))
        _remove_stale(folder)
    return folder


def fallback_for(folder: Path, exc: OSError) -> Path | None:
    """The private folder to build in after writing into ``folder`` failed with ``exc``
    (one warning), or None when ``folder`` is that private folder already."""
    if folder in _FALLBACK.values():
        return None
    return _fallback(cache_dir(), f"{exc.strerror or exc}: {exc.filename or folder}")


def _remove_stale(folder: Path) -> None:
    """Remove build folders and temporary files a killed build left (the user's, old)."""
    uid, limit = _uid(), time.time() - STALE_SECONDS
    try:
        names = os.listdir(folder)
    except OSError:
        return
    for name in names:
        if not name.startswith(("tmp", ".build-", ".flatctl-")):
            continue
        path = folder / name
        try:
            st = os.lstat(path)
        except OSError:
            continue
        if st.st_mtime < limit and (uid is None or st.st_uid == uid):
            _remove(path)


# ---------------------------------------------------------------- entries
def _remove(path: Path) -> None:
    """Remove an entry whatever it is (a file, a link, a folder); errors ignored (a rebuild
    that cannot replace it then fails, and the build falls back)."""
    try:
        st = os.lstat(path)
    except OSError:
        return
    if stat.S_ISDIR(st.st_mode):
        shutil.rmtree(path, ignore_errors=True)
        return
    with contextlib.suppress(OSError):
        os.unlink(path)


def _record(library: Path) -> Path:
    return library.with_name(library.name + ".sha256")


def discard(library: Path) -> None:
    """Remove ``library`` and its record (it is rebuilt on the next use)."""
    _remove(library)
    _remove(_record(library))


def _private_file(path: Path) -> os.stat_result | None:
    """The lstat of ``path`` when it is a regular file of ours no one else may write."""
    try:
        st = os.lstat(path)
    except OSError:
        return None
    uid = _uid()
    if not stat.S_ISREG(st.st_mode) or (uid is not None and (
            st.st_uid != uid or st.st_mode & (stat.S_IWGRP | stat.S_IWOTH))):
        return None
    return st


def _sha256(path: Path, expected: os.stat_result) -> str | None:
    """SHA-256 of the file at ``path``, read without following a link or blocking on a
    FIFO, and only while it is the file ``expected`` describes."""
    flags = (os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0)
             | getattr(os, "O_BINARY", 0))
    try:
        fd = os.open(path, flags)
    except OSError:
        return None
    try:
        st = os.fstat(fd)
        if (st.st_ino, st.st_dev) != (expected.st_ino, expected.st_dev) or \
                not stat.S_ISREG(st.st_mode):
            return None
        digest = hashlib.sha256()
        while chunk := os.read(fd, 1 << 20):
            digest.update(chunk)
        return digest.hexdigest()
    except OSError:
        return None
    finally:
        os.close(fd)


def _recorded(library: Path) -> str | None:
    """The SHA-256 the record of ``library`` holds, or None (missing, foreign, garbage)."""
    record = _record(library)
    st = _private_file(record)
    if st is None or st.st_size > 256:
        return None
    try:
        text = record.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError):
        return None
    m = re.fullmatch(r"([0-9a-f]{64})  (\S+)\n", text)
    return m.group(1) if m and m.group(2) == library.name else None


def verified(library: Path) -> bool:
    """True when ``library`` is the one this user built (see the module); anything else in
    its place is removed, with its record."""
    if not os.path.lexists(library):
        return False
    st = _private_file(library)
    expected = _recorded(library) if st is not None else None
    if st is not None and expected is not None and _sha256(library, st) == expected:
        return True
    discard(library)
    return False


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | getattr(os, "O_BINARY", 0))
    try:
        os.fsync(fd)
    except OSError:
        pass            # folders cannot be fsync'ed everywhere
    finally:
        os.close(fd)


def install(built: Path, library: Path) -> None:
    """Move the freshly built file ``built`` (in a build folder beside ``library``) into
    place: private mode, fsync, its record (SHA-256) renamed in first, then the library.

    Raises
    ------
    OSError
        The folder cannot be written (the caller falls back).
    CodegenError
        The file built cannot be read.
    """
    os.chmod(built, 0o700)
    _fsync(built)
    digest = _sha256(built, os.lstat(built))
    if digest is None:
        raise CodegenError(f"The compiler wrote no readable library {built.name}. Fix: check "
                           "$CC and the disk.")
    record = built.with_name(built.name + ".record")
    fd = os.open(record, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0),
                 0o600)
    try:
        os.write(fd, f"{digest}  {library.name}\n".encode("ascii"))
        os.fsync(fd)
    finally:
        os.close(fd)
    os.replace(record, _record(library))
    os.replace(built, library)
    with contextlib.suppress(OSError):
        _fsync(library.parent)


# ---------------------------------------------------------------- in-process caches
#: ``functools`` caches of loaded libraries and built functions, by the rooms that own them
#: (compiled laws, the MPC's native step); :func:`clear_caches` forgets them all.
_IN_PROCESS: list = []


def remember(cached):
    """Register an ``functools.lru_cache``-wrapped function with :func:`clear_caches`
    (usable as a decorator above ``@functools.lru_cache``); returns it unchanged."""
    _IN_PROCESS.append(cached)
    return cached


def clear_caches() -> None:
    """Forget the CasADi functions and the libraries loaded in this process; the built
    libraries on disk stay and are reused by the next build of the same source."""
    for cached in _IN_PROCESS:
        cached.cache_clear()
