"""The command line at its edges: help, refusals, warnings, files, OS errors, Ctrl-C.

One place for the rules every command follows:

- help shows every default (:class:`HelpFormatter`);
- an option that does not apply to the chosen command and target is refused, exit 2
  (:func:`refuse_inapplicable`), never silently ignored;
- suspicious but legal settings print one ``flatctl CMD: warning: ...`` line on stderr
  (:func:`warn`), so stdout stays one JSON document under ``--json``;
- output files and directories are checked before any work runs
  (:func:`check_output_file`, :func:`check_output_dir`), and an OS error becomes one line
  naming the path (:func:`os_error_message`), never ``[Errno 2] ...``;
- fix hints that the package spells for Python callers (``pass allow_unstable=True``)
  are translated into the command's own flags (:func:`cli_spelling`).
"""

from __future__ import annotations

import argparse
import errno
import os
import re
import sys
import textwrap
from collections.abc import Iterable, Mapping
from pathlib import Path

from ._common import UsageError

__all__ = ["EXIT_INTERRUPTED", "FIGURE_SUFFIXES", "HelpFormatter", "check_output_dir",
           "check_output_file", "cli_spelling", "given", "os_error_message",
           "outputs_complete", "probe_writable", "refuse_inapplicable", "warn"]

#: Exit status after Ctrl-C (128 + SIGINT, the shell's convention).
EXIT_INTERRUPTED = 130
#: What ``--plot`` can write.
FIGURE_SUFFIXES = (".png", ".pdf")


class HelpFormatter(argparse.HelpFormatter):
    """Every option's default appended to its help, except the defaults that mean "not
    given" (None, False, an empty list: the help says what then happens). Descriptions
    are filled paragraph by paragraph; a paragraph whose lines are indented (a table of
    targets) is kept as written."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out = []
        for para in text.split("\n\n"):
            if para.startswith("  "):
                out.append("\n".join(indent + line for line in para.splitlines()))
            else:
                out.append(textwrap.fill(" ".join(para.split()), width,
                                         initial_indent=indent, subsequent_indent=indent))
        return "\n\n".join(out)

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        default = action.default
        if "%(default)" in text or not action.option_strings or default is None or \
                default is False or default == [] or default is argparse.SUPPRESS:
            return text
        return f"{text} (default: %(default)s)"


def warn(command: str, message: str) -> None:
    """One warning line on stderr (stdout stays the report or the JSON document)."""
    print(f"flatctl {command}: warning: {message}", file=sys.stderr)


# ---------------------------------------------------------------- options
def given(args: argparse.Namespace, dests: Iterable[str]) -> list[str]:
    """The options among ``dests`` that were given (not None, False or empty)."""
    out = []
    for dest in dests:
        value = getattr(args, dest, None)
        if value is not None and value is not False and value != []:
            out.append(dest)
    return out


def flag(dest: str) -> str:
    """``v_max`` -> ``--v-max`` (``N`` stays ``--N``)."""
    return "--" + dest.replace("_", "-")


def refuse_inapplicable(args: argparse.Namespace, allowed: Iterable[str], label: str,
                        optional: Iterable[str], reasons: Mapping[str, str] | None = None
                        ) -> None:
    """Exit 2 (UsageError) when an option in ``optional`` was given but is not in
    ``allowed`` for ``label`` (e.g. ``"simulate track"``); ``reasons`` explains why by dest."""
    allowed = set(allowed)
    bad = [d for d in given(args, optional) if d not in allowed]
    if not bad:
        return
    why = (reasons or {}).get(bad[0])
    takes = ", ".join(flag(d) for d in sorted(allowed & set(optional)))
    raise UsageError(f"{flag(bad[0])} does not apply to '{label}'"
                     + (f": {why}" if why else "") + f". Fix: drop {flag(bad[0])}"
                     + (f" ({label} takes {takes})." if takes else "."))


def outputs_complete() -> None:
    """Every output of the command is written: a Ctrl-C from here on changes nothing, so
    it is ignored while the report is printed (the command exits 0 with its report, not
    130 after it). Only in the main thread, where signals arrive."""
    import signal
    import threading
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)


# ---------------------------------------------------------------- files
def _writable_dir(directory: Path) -> Path | None:
    """The nearest existing ancestor of ``directory`` (itself included) when it is a
    directory we may write into (or create in), else None."""
    here = directory
    while not here.exists():
        if here.parent == here:
            return None
        here = here.parent
    if not here.is_dir() or not os.access(here, os.W_OK | os.X_OK):
        return None
    return here


def probe_writable(folder: Path, what: str, path: str) -> None:
    """Prove that files can be written in the existing ``folder``: create a temporary file
    there and remove it (permission bits alone do not tell: a read-only mount, /proc, a
    full disk). A UsageError names the folder and why, before any work."""
    import tempfile
    try:
        fd, probe = tempfile.mkstemp(prefix=".flatctl-probe-", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise UsageError(f"{what} {path!r}: the folder {str(folder)!r} cannot be written "
                         f"({exc.strerror or exc}); nothing was run. Fix: choose a writable "
                         "folder.") from None


def check_output_file(path: str | None, *, force: bool, what: str = "--plot",
                      suffixes: tuple[str, ...] = FIGURE_SUFFIXES) -> None:
    """Before any work: ``path`` is a file name with one of ``suffixes`` (not a directory)
    in a folder that a file can really be written in, and does not exist unless
    ``force``."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise UsageError(f"{what} {path!r} is a directory; {what} takes a file name. Fix: "
                         f"e.g. {what} {os.path.join(path, 'figure' + suffixes[0])}.")
    if p.suffix.lower() not in suffixes:
        kinds = " or ".join(suffixes)
        raise UsageError(f"{what} {path!r} must end in {kinds} (the file's format). "
                         f"Fix: e.g. {'figure' if suffixes == FIGURE_SUFFIXES else 'results'}"
                         f"{suffixes[0]}.")
    if p.exists() and not force:
        raise UsageError(f"{what} {path!r} exists; nothing was run. Fix: pass --force to "
                         "overwrite it, or choose another file name.")
    if p.exists() and not os.access(p, os.W_OK):
        raise UsageError(f"{what} {path!r} exists and cannot be overwritten (permission "
                         "denied). Fix: choose another file name.")
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise UsageError(f"{what} {path!r}: the folder {str(parent)!r} does not exist. Fix: "
                         "create it first, or choose a path in an existing folder.")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UsageError(f"{what} {path!r}: the folder {str(parent)!r} is not writable "
                         "(permission denied). Fix: choose a writable folder.")
    probe_writable(parent, what, path)


def check_output_dir(path: str, what: str = "--out") -> None:
    """Before any work: ``path`` is a directory we can write (or create)."""
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UsageError(f"{what} {path!r} is a file, not a directory. Fix: give a directory "
                         "(it is created if missing).")
    here = _writable_dir(p)
    if here is None:
        raise UsageError(f"{what} {path!r} cannot be created or written (permission denied, "
                         "or a part of the path is a file). Fix: choose a writable "
                         "directory.")
    probe_writable(here, what, path)


def os_error_message(exc: OSError) -> str:
    """One line naming the path: ``cannot write 'out/x.c': Permission denied``."""
    name = exc.filename if exc.filename is not None else None
    reason = exc.strerror or errno.errorcode.get(exc.errno or 0) or str(exc)
    where = f" {str(name)!r}" if name is not None else ""
    fix = {errno.ENOENT: "check the path", errno.EACCES: "choose a writable location",
           errno.EEXIST: "choose another name or pass --force",
           errno.ENOSPC: "free disk space", errno.EISDIR: "give a file name, not a folder",
           errno.ENOTDIR: "a part of the path is a file; correct the path"}.get(
        exc.errno or 0, "check the path and its permissions")
    return f"file{where}: {reason}. Fix: {fix}."


# ---------------------------------------------------------------- fix hints
#: Python spellings of fixes in package messages -> (the flag, its CLI spelling).
_HINTS: tuple[tuple[re.Pattern, str, str], ...] = (
    (re.compile(r"(?:pass )?allow_unstable=True"), "--allow-unstable", "pass --allow-unstable"),
    (re.compile(r"(?:pass )?force=True \(CLI: --force\)"), "--force", "pass --force"),
    (re.compile(r"(?:pass )?(?:force|overwrite)=True"), "--force", "pass --force"),
    (re.compile(r"(?:pass )?params=\{[^}]*\}\}?(?: \(CLI: --param NAME=VALUE\))?"),
     "--param", "give --param NAME=VALUE (repeatable) or a [parameters] table in the model "
                "file"),
    (re.compile(r"timeout=20 \(CLI: --timeout 20\)"), "--timeout", "--timeout 20"),
    (re.compile(r"pass timeout= / --timeout"), "--timeout", "pass --timeout"),
    # the planner's fixes name both spellings: keep the command's one
    (re.compile(r"a final time guess \(tf_guess=\.\.\., CLI (--tf-guess S)\)"),
     "--tf-guess", r"a final time guess (\1)"),
    (re.compile(r"a (longer fixed|fixed) final time \(tf=\.\.\., CLI (--tf S)\)"), "--tf",
     r"a \1 final time (\2)"),
    (re.compile(r"a free final time \(tf=None, CLI: (without --tf)\)"), "--tf",
     r"a free final time (\1)"),
    (re.compile(r"a larger time weight \(time_weight=\.\.\., CLI (--time-weight W)\)"),
     "--time-weight", r"a larger time weight (\1)"),
    # "Fix: e.g. dt=0.1." from the library's checks, in the flags' spelling
    (re.compile(r"\bdt=(?=[-+0-9.])"), "--dt", "--dt "),
    (re.compile(r"\btf=(?=[-+0-9.])"), "--tf", "--tf "),
    (re.compile(r"\bnoise_std=(?=[-+0-9.])"), "--noise", "--noise "),
)


def cli_spelling(message: str, flags: Iterable[str]) -> str:
    """``message`` with Python-spelled fixes in the spelling of the command's ``flags``;
    a fix whose flag the command lacks is left out (``or pass ...`` and all)."""
    known = set(flags)
    for pattern, needed, cli in _HINTS:
        if needed in known:
            message = pattern.sub(cli, message)
        elif not cli.endswith(" "):   # a value hint ("dt=0.1") stays as it is
            message = re.sub(r"(?:,? or )?" + pattern.pattern, "", message)
    # a fix left out at the head of a list leaves its comma behind
    return re.sub(r"Fix: ,\s*", "Fix: ", message).replace(", ,", ",")
