"""The one way flatctl writes a file the user sees: checked first, all or nothing.

Every output (generated C and its sidecar, the build kit, figures, JSON reports) goes
through :func:`write_files` (or :func:`write_file`, :func:`write_figure` for one file).
What is guaranteed:

1. **The whole set is checked before the first byte is written.** A path that exists in
   any form -- a file, a symbolic link, also a *dangling* one (``os.path.lexists``) -- is
   refused with :class:`~flatctl.errors.OutputExistsError` naming it and the fix
   (``force=True``, ``--force`` on the command line), unless ``force`` (or the caller
   listed it in ``replace``: a file it recognised as one flatctl wrote). A folder in the
   way, a missing or unwritable parent folder and a path named twice are refused with
   :class:`~flatctl.errors.InputError`, even with ``force``.
2. **A link is never followed.** Each file is written to a new temporary file in the
   target's folder (created exclusively, ``O_NOFOLLOW``), flushed to disk (``fsync``) and
   renamed over the target (``os.replace``, atomic): a symbolic link at the target is
   replaced by the file, the link's target is never opened. A new file (not ``force``)
   is put in place with ``os.link``, which refuses to replace a file created meanwhile.
3. **Nothing half-written stays.** Every temporary file is complete before the first
   rename. On any error -- a full disk (ENOSPC), a read-only folder, a file created
   meanwhile -- every temporary file is removed, and the files this call already put in
   place are undone: removed when they did not exist before, restored (from a hard link
   taken just before the rename) when they did. Then one error names the file and the
   reason; a rerun is not refused because of files this call wrote.

Not covered: a crash or power loss in the middle of the renames leaves each file whole
(old or new) but the set possibly mixed, plus at most a hidden ``.flatctl-*.tmp`` file;
on a file system without hard links an overwritten file cannot be restored and keeps its
new content. A new file gets the permissions of the umask (``0o666`` minus it); a file
replaced keeps its permission bits (unless a private ``mode`` is asked for).

This module is the lowest layer of the package: the standard library and
:mod:`flatctl.errors` only.
"""

from __future__ import annotations

import contextlib
import errno
import io
import os
import secrets
import stat
from collections.abc import Collection, Mapping
from pathlib import Path

from .errors import FlatctlError, InputError, OutputExistsError

__all__ = ["FORCE", "check_flag", "ensure_folder", "figure_bytes", "output_folder",
           "write_figure", "write_file", "write_files"]

#: What a file may hold: bytes as they are, text as UTF-8.
Data = bytes | bytearray | memoryview | str

_NOFOLLOW = getattr(os, "O_NOFOLLOW", 0)
_CLOEXEC = getattr(os, "O_CLOEXEC", 0)
_BINARY = getattr(os, "O_BINARY", 0)
#: errno values of ``os.link`` on a file system without hard links.
_NO_LINKS = {errno.EPERM, errno.ENOTSUP, errno.EOPNOTSUPP, errno.ENOSYS, errno.EMLINK,
             errno.EXDEV}
#: How the fix of an existing file is named by default (the API's and the CLI's words).
FORCE = "force=True (command line: --force)"


def _fix_for(exc: OSError) -> str:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        return "Fix: free space on that disk (or lift the quota), or write to another folder."
    if exc.errno in (errno.EACCES, errno.EPERM, errno.EROFS):
        return "Fix: choose a folder you may write to."
    return "Fix: check the path and the disk, then run again."


def _as_bytes(data: Data, path: Path) -> bytes:
    if isinstance(data, str):
        return data.encode("utf-8")
    if isinstance(data, (bytes, bytearray, memoryview)):
        return bytes(data)
    raise InputError(f"Cannot write {str(path)!r}: expected text or bytes, got "
                     f"{type(data).__name__}. Fix: pass str or bytes.")


def output_folder(folder, what: str = "directory") -> Path:
    """``folder`` as a Path, checked: a str or os.PathLike naming a path (not bytes, not
    empty, no NUL character) -- an InputError naming the value otherwise.

    Examples
    --------
    >>> output_folder("c_out").name
    'c_out'
    """
    if isinstance(folder, (bytes, bytearray)) or not isinstance(folder, (str, os.PathLike)):
        raise InputError(f"{what} must be a path (str or os.PathLike); got "
                         f"{type(folder).__name__} {folder!r:.40}. Fix: e.g. "
                         f"{what}='c_out'.")
    text = os.fspath(folder)
    if isinstance(text, bytes) or not text or "\x00" in text:
        raise InputError(f"{what} {text!r:.40} is not a usable path (empty, bytes or a NUL "
                         f"character). Fix: e.g. {what}='c_out'.")
    return Path(text)


def check_flag(value, what: str = "force") -> bool:
    """``value`` if it is a bool (numpy's too), else an InputError: a string such as "no"
    is true in Python, so a flag that guards files takes True or False only."""
    if isinstance(value, bool) or type(value).__name__ == "bool_":
        return bool(value)
    raise InputError(f"{what} must be True or False; got {type(value).__name__} {value!r:.40}. "
                     f"Fix: {what}=True (overwrite) or {what}=False.")


def ensure_folder(folder) -> Path:
    """``folder`` and its parents, created if missing; InputError if that fails.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     ensure_folder(Path(tmp) / "a" / "b").is_dir()
    True
    """
    folder = Path(folder)
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise InputError(f"Cannot create the folder {str(folder)!r}: "
                         f"{exc.strerror or exc}. {_fix_for(exc)}") from None
    return folder


def _force_fix(force_name: str) -> str:
    return f"Fix: pass {force_name} to replace it, or choose another name or folder."


def _checked(files: Mapping, force: bool, replace: Collection, force_name: str
             ) -> list[tuple[Path, bytes, bool]]:
    """(path, bytes, existed) for every file, or the first reason to write none."""
    allowed = {os.path.abspath(p) for p in replace}
    seen: set[str] = set()
    out = []
    for raw, data in files.items():
        path = Path(raw)
        key = os.path.abspath(path)
        if key in seen:
            raise InputError(f"{str(path)!r} is named twice in one set of files. Fix: give "
                             "every file its own name.")
        seen.add(key)
        parent = path.parent
        if not parent.is_dir():
            raise InputError(f"Cannot write {str(path)!r}: the folder {str(parent)!r} does not "
                             "exist. Fix: create it first, or choose an existing folder.")
        if not os.access(parent, os.W_OK | os.X_OK):
            raise InputError(f"Cannot write {str(path)!r}: the folder {str(parent)!r} is not "
                             "writable. Fix: choose a folder you may write to.")
        existed = os.path.lexists(path)
        if existed and path.is_dir() and not path.is_symlink():
            raise InputError(f"Cannot write {str(path)!r}: it is a folder; flatctl replaces "
                             "files only, never folders. Fix: remove it or choose another name.")
        if existed and not force and key not in allowed:
            what = "a symbolic link" if path.is_symlink() else "a file"
            raise OutputExistsError(f"{path} exists already ({what}); nothing was written. "
                                    f"{_force_fix(force_name)}")
        out.append((path, _as_bytes(data, path), existed))
    return out


def _temporary(folder: Path, suffix: str) -> Path:
    return folder / f".flatctl-{secrets.token_hex(6)}{suffix}"


def _write_temporary(path: Path, data: bytes, mode: int) -> Path:
    """A complete, fsync'ed copy of ``data`` in a new file beside ``path``."""
    tmp = _temporary(path.parent, ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | _NOFOLLOW | _CLOEXEC | _BINARY,
                 mode)
    try:
        try:
            st = os.lstat(path)
        except OSError:
            st = None
        if (mode == 0o666 and st is not None and stat.S_ISREG(st.st_mode)
                and hasattr(os, "fchmod")):
            os.fchmod(fd, stat.S_IMODE(st.st_mode) & 0o777)   # a replaced file keeps its mode
        view = memoryview(data)
        while view:
            view = view[os.write(fd, view):]
        os.fsync(fd)
    except BaseException:
        os.close(fd)
        _remove(tmp)
        raise
    os.close(fd)
    return tmp


def _remove(path: Path | None) -> None:
    if path is None:
        return
    with contextlib.suppress(OSError):
        os.unlink(path)


def _put_new(tmp: Path, path: Path, force: bool, force_name: str) -> None:
    """``tmp`` becomes ``path``, which did not exist at the check: never clobbering a file
    created since, unless ``force``."""
    late = (f"{path} was created by someone else while flatctl wrote it; nothing was "
            f"written. {_force_fix(force_name)}")
    try:
        os.link(tmp, path, follow_symlinks=False)
    except NotImplementedError:                     # no link() without following here
        if os.path.lexists(path) and not force:
            raise OutputExistsError(late) from None
        os.replace(tmp, path)
        return
    except FileExistsError:
        if not force:
            raise OutputExistsError(late) from None
        os.replace(tmp, path)
        return
    except OSError as exc:
        if exc.errno not in _NO_LINKS:
            raise
        if os.path.lexists(path) and not force:      # no hard links here: check, then rename
            raise OutputExistsError(late) from None
        os.replace(tmp, path)
        return
    _remove(tmp)


def _backup(path: Path) -> Path | None:
    """A hard link to the file (or link) at ``path``, to restore it; None if impossible."""
    bak = _temporary(path.parent, ".bak")
    try:
        os.link(path, bak, follow_symlinks=False)
    except (OSError, NotImplementedError):
        return None
    return bak


def _sync_folders(paths) -> None:
    for folder in {p.parent for p in paths}:
        try:
            fd = os.open(folder, os.O_RDONLY | _CLOEXEC)
        except OSError:
            continue
        try:
            os.fsync(fd)
        except OSError:
            pass            # folders cannot be fsync'ed everywhere (Windows, some mounts)
        finally:
            os.close(fd)


def write_files(files: Mapping[Path, Data], *, force: bool,
                replace: Collection[Path | str] = (), mode: int = 0o666,
                force_name: str = FORCE) -> tuple[Path, ...]:
    """Write every file of ``files`` (path -> text or bytes), or none of them.

    See the module for the guarantees.

    Parameters
    ----------
    files : mapping of path to str or bytes
        Text is written as UTF-8, bytes as they are; in this order.
    force : bool
        Replace existing files and links (a link itself, never its target).
    replace : collection of paths, optional
        Paths the caller recognised as its own earlier output: replaced without ``force``.
    mode : int
        Permission bits of a new file, before the umask (0o600: private).
    force_name : str
        How the caller's users ask for ``force``, for the fix in the message.

    Returns
    -------
    tuple of pathlib.Path
        The paths written, in order.

    Raises
    ------
    OutputExistsError
        A path exists (a dangling link too) and neither ``force`` nor ``replace`` allows it.
    InputError
        A folder in the way, a missing or read-only parent folder, a path given twice, or
        an operating-system error while writing (a full disk, ...): nothing of the set stays.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     a, b = Path(tmp) / "a.txt", Path(tmp) / "b.bin"
    ...     _ = write_files({a: "one\\n", b: b"\\x00\\x01"}, force=False)
    ...     try:
    ...         write_files({b: b"new", a: "two"}, force=False)
    ...     except OutputExistsError as exc:
    ...         print(type(exc).__name__, a.read_text() == "one\\n")
    OutputExistsError True
    """
    plan = _checked(files, force, replace, force_name)
    temps: list[tuple[Path, Path, bool]] = []
    done: list[tuple[Path, Path | None, bool]] = []
    current = plan[0][0] if plan else Path()
    try:
        for path, data, existed in plan:
            current = path
            temps.append((path, _write_temporary(path, data, mode), existed))
        for path, tmp, existed in temps:
            current = path
            if existed:
                bak = _backup(path)
                done.append((path, bak, True))
                os.replace(tmp, path)
            else:
                _put_new(tmp, path, force, force_name)
                done.append((path, None, False))
    except BaseException as exc:
        _undo(done, temps)
        if isinstance(exc, OSError) and not isinstance(exc, FlatctlError):
            raise InputError(f"Cannot write {str(current)!r}: {exc.strerror or exc}; nothing "
                             f"was written (files of this set already in place were put "
                             f"back). {_fix_for(exc)}") from None
        raise
    for _, bak, _ in done:
        _remove(bak)
    _sync_folders([p for p, _, _ in plan])
    return tuple(p for p, _, _ in plan)


def _undo(done, temps) -> None:
    """Put back what :func:`write_files` changed, newest first; remove its temporary files."""
    for path, bak, existed in reversed(done):
        try:
            if bak is not None:
                os.replace(bak, path)
            elif not existed:
                os.unlink(path)
        except OSError:
            pass
        _remove(bak)    # still there when the rename never happened (two links to one file)
    for _, tmp, _ in temps:
        _remove(tmp)


def write_file(path: Path | str, data: Data, *, force: bool, mode: int = 0o666,
               force_name: str = FORCE) -> Path:
    """Write one file, as :func:`write_files` does (checked, atomic, no link followed).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = write_file(Path(tmp) / "x.txt", "hello", force=False)
    ...     p.read_text()
    'hello'
    """
    return write_files({Path(path): data}, force=force, mode=mode, force_name=force_name)[0]


def figure_bytes(figure, format: str, **savefig_options) -> bytes:
    """The bytes of a matplotlib figure in ``format`` (``'png'``, ``'pdf'``), rendered in
    memory: nothing touches the disk until :func:`write_files` writes them."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format=format, **savefig_options)
    return buffer.getvalue()


def write_figure(figure, path: Path | str, *, force: bool, force_name: str = FORCE,
                 **savefig_options) -> Path:
    """Render ``figure`` in memory (format from the suffix) and write it with
    :func:`write_file`: a full disk leaves no truncated image."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    return write_file(path, figure_bytes(figure, fmt, **savefig_options), force=force,
                      force_name=force_name)
