"""Regenerate ``src/flatctl/_c/_header_macros.py``: the macros a generated controller's
name must not equal.

The generated C includes <float.h>, <math.h>, <stdint.h> and <string.h> (the self-test
also <stdio.h>); a user's program that includes the controller's header beside <signal.h>,
<locale.h> or <errno.h> must still compile. This script asks every C compiler found on
PATH (gcc in its default GNU mode with _GNU_SOURCE, clang, arm-none-eabi-gcc with newlib,
avr-gcc with avr-libc) for the macros those headers define (``-dM -E``), keeps the names
that start with a letter (flatctl's names always do), and writes them as one sorted
frozenset. tests/_c/test_names.py checks, against the compilers of the machine it runs
on, that every such macro is refused.

Usage: python tools/header_macros.py [--check]  (--check: exit 1 when the file is stale)
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

HEADERS = ("float.h", "math.h", "stdint.h", "string.h", "stdio.h", "signal.h", "locale.h",
           "errno.h")
COMPILERS = (("gcc", ("-std=gnu11", "-D_GNU_SOURCE")), ("gcc", ("-std=c99",)),
             ("clang", ("-std=gnu11", "-D_GNU_SOURCE")),
             ("arm-none-eabi-gcc", ("-std=gnu11",)), ("avr-gcc", ("-std=gnu11",)))
TARGET = Path(__file__).resolve().parents[1] / "src" / "flatctl" / "_c" / "_header_macros.py"
_NAME = re.compile(r"^#define ([A-Za-z][A-Za-z0-9_]*)")


def macros(compiler: str, flags: tuple[str, ...]) -> set[str]:
    """The letter-initial macro names ``compiler`` defines with the headers included."""
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "h.c"
        src.write_text("".join(f"#include <{h}>\n" for h in HEADERS))
        done = subprocess.run([compiler, *flags, "-dM", "-E", str(src)], capture_output=True,
                              text=True, check=False)
    if done.returncode != 0:
        return set()
    return {m.group(1) for line in done.stdout.splitlines() if (m := _NAME.match(line))}


def found() -> set[str]:
    out: set[str] = set()
    for compiler, flags in COMPILERS:
        if shutil.which(compiler):
            out |= macros(compiler, flags)
    return out


def render(names: set[str]) -> str:
    import textwrap
    body = "\n".join(textwrap.wrap(" ".join(sorted(names)), 96))
    return ('"""Macros of the C headers around a generated controller (see '
            'tools/header_macros.py).\n\nGenerated; do not edit by hand.\n"""\n\n'
            '__all__ = ["HEADER_MACROS"]\n\n'
            "#: Letter-initial macro names of <float.h>, <math.h>, <stdint.h>, <string.h>, "
            "<stdio.h>,\n#: <signal.h>, <locale.h>, <errno.h> and the compilers' predefined "
            "ones (glibc, newlib,\n#: avr-libc; GNU modes).\n"
            f'HEADER_MACROS = frozenset("""\n{body}\n""".split())  # noqa: SIM905\n')


if __name__ == "__main__":
    names = found()
    if "--check" in sys.argv[1:]:
        from flatctl._c._header_macros import HEADER_MACROS
        missing = sorted(names - HEADER_MACROS)
        print(f"{len(missing)} macros not listed" + (f": {missing[:20]}" if missing else ""))
        sys.exit(1 if missing else 0)
    TARGET.write_text(render(names))
    print(f"wrote {len(names)} macros to {TARGET.name}")
