"""The README runs verbatim: every ```python block and every ``flatctl`` command it shows.

The rules (the README's contract with this test):

- The README is cut into sections at its level-2 headings (``## ...``); a ``###``
  subsection belongs to the section above it.
- Each section runs in a fresh temporary working directory that holds a copy of
  ``examples/``. Its ```python blocks run in order in one namespace (a block may use the
  names an earlier block of the same section defined, never those of another section),
  and its commands run in order in the same directory (a command may read a file an
  earlier command of the section wrote, e.g. ``plan.json``).
- A command is a line of a ```console block that starts with ``$ flatctl``, or a line of
  a ```bash block that starts with ``flatctl`` (or ``$ flatctl``); a trailing ``\\``
  continues it on the next line; a comment ``# exit N`` after it is the exit status
  expected (default 0); ``> FILE`` sends its stdout to FILE. The other lines of a console
  block are output shown to the reader, not checked. Commands run in-process through
  :func:`flatctl.cli.main` (the console script is that function; cli/test_main.py checks it
  once by subprocess).
- Not run: the quick start's two install lines (``python -m pip install -e . && flatctl
  demo`` and ``python -m pip install -e ".[test]" && python -m pytest``: they install
  the package and run this very suite; they start with ``python``, so the rule above
  leaves them out, and :func:`test_the_quick_start_install_lines_are_the_ones_left_out`
  says so), ```text and ```c blocks. ```toml blocks are model files: each must load, and
  the one of "Your own robot" must be ``examples/hovercraft.toml`` verbatim.
- A section whose code builds C (``verify_c`` or ``--check``) is skipped when no C
  compiler exists, saying so.
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
import shutil
from dataclasses import dataclass, field

import pytest

from flatctl.cli import main
from flatctl.codegen import find_compiler
from flatctl.symbolic import loads_model

from _support import EXAMPLES, ROOT

README = ROOT / "README.md"
_FENCE = re.compile(r"^```(\w*)\s*$")
_EXIT = re.compile(r"#\s*exit\s+(\d+)")


@dataclass
class Block:
    lang: str
    line: int  # 1-based line of the opening fence
    text: str


@dataclass
class Section:
    title: str
    blocks: list[Block] = field(default_factory=list)

    def python(self) -> list[Block]:
        return [b for b in self.blocks if b.lang == "python"]

    def commands(self) -> list[tuple[int, str]]:
        return [cmd for b in self.blocks for cmd in _commands(b)]

    @property
    def builds_c(self) -> bool:
        return any("verify_c" in b.text or "--check" in b.text for b in self.blocks
                   if b.lang in ("python", "console", "bash"))


def _sections(text: str) -> list[Section]:
    sections, current, block = [], Section("(top)"), None
    for number, line in enumerate(text.splitlines(), 1):
        fence = _FENCE.match(line)
        if block is not None:
            if fence and not fence.group(1):
                current.blocks.append(block)
                block = None
            else:
                block.text += line + "\n"
        elif fence:
            block = Block(fence.group(1), number, "")
        elif line.startswith("## "):
            sections.append(current)
            current = Section(line[3:].strip())
    sections.append(current)
    return sections


def _commands(block: Block) -> list[tuple[int, str]]:
    """(line, command) of every flatctl command of a console or bash block."""
    if block.lang not in ("console", "bash"):
        return []
    out, lines, i = [], block.text.splitlines(), 0
    while i < len(lines):
        line, start = lines[i], block.line + 1 + i
        text = line[2:] if line.startswith("$ ") else line if block.lang == "bash" else ""
        i += 1
        if not text.startswith("flatctl"):
            continue
        while text.rstrip().endswith("\\") and i < len(lines):
            text = text.rstrip()[:-1] + " " + lines[i].strip()
            i += 1
        out.append((start, text))
    return out


SECTIONS = _sections(README.read_text(encoding="utf-8"))
RUNNABLE = [s for s in SECTIONS if s.python() or s.commands()]


def _run_command(text: str) -> tuple[int, int, str, str]:
    """(status, expected status, stdout, stderr) of one README command, in-process."""
    m = _EXIT.search(text)
    expected = int(m.group(1)) if m else 0
    tokens = shlex.split(text, comments=True)
    target = None
    if ">" in tokens:
        k = tokens.index(">")
        tokens, target = tokens[:k], tokens[k + 1]
    assert tokens[0] == "flatctl", text
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        status = main(tokens[1:])
    if target is not None:
        with open(target, "w", encoding="utf-8") as fh:
            fh.write(out.getvalue())
    return status, expected, out.getvalue(), err.getvalue()


#: Sections whose snippets run in the thorough tier only (CI runs them every time): the
#: slowest two, whose flows the default run covers in tests/sim/test_sweep.py and
#: tests/trackers (11-12 s each, mostly the MPC's build and its C).
THOROUGH_SECTIONS = ("Sweeps", "Other trackers: time-varying LQR and MPC")


@pytest.mark.parametrize("section", [
    pytest.param(s, marks=pytest.mark.thorough if s.title in THOROUGH_SECTIONS else ())
    for s in RUNNABLE], ids=[s.title for s in RUNNABLE])
def test_every_snippet_of_the_section_runs(section, tmp_path, monkeypatch):
    if section.builds_c and find_compiler() is None:
        pytest.skip(f"README section {section.title!r} builds C and no C compiler exists")
    shutil.copytree(EXAMPLES, tmp_path / "examples")
    monkeypatch.chdir(tmp_path)
    namespace: dict = {"__name__": "readme"}
    for block in section.python():
        code = compile(block.text, f"README.md:{block.line}", "exec")
        exec(code, namespace)  # the README's own code, verbatim (what this test is for)
    for line, command in section.commands():
        status, expected, _out, err = _run_command(command)
        assert status == expected, f"README.md:{line}: `{command}` exited {status}, " \
            f"expected {expected}; stderr:\n{err}"


def test_the_rules_find_the_snippets():
    """Not vacuous: the commands and blocks the README shows are found, in the sections
    the rules say (numbers of the README as written)."""
    by_title = {s.title: s for s in SECTIONS}
    robot = by_title["Your own robot"]
    commands = [c for _, c in robot.commands()]
    assert len(commands) == 11   # verify, flatness, gains, plan x2, simulate x4, codegen x2
    assert commands[0] == "flatctl verify examples/hovercraft.toml"
    assert commands[-1].endswith("--law lyapunov --out c --check")
    assert any(c.endswith("--json > plan.json") for c in commands)
    flat = [c for _, c in by_title["Flatness and gains"].commands()]
    assert any(c.startswith("flatctl flatness unicycle ") and "# exit 2" in c for c in flat)
    assert sum(len(s.python()) for s in SECTIONS) >= 4
    assert sum(len(s.commands()) for s in SECTIONS) >= 20


def test_the_quick_start_install_lines_are_the_ones_left_out():
    quick = next(s for s in SECTIONS if s.title == "Quick start")
    bash = [b for b in quick.blocks if b.lang == "bash"]
    lines = [ln for b in bash for ln in b.text.splitlines() if ln.strip()]
    assert lines == ['python -m pip install -e . && flatctl demo',
                     'python -m pip install -e ".[test]" && python -m pytest']
    assert quick.commands() == []   # left out: they install flatctl and run this suite


def test_every_toml_block_is_a_model_file_and_the_robot_is_the_example():
    blocks = [(s, b) for s in SECTIONS for b in s.blocks if b.lang == "toml"]
    assert len(blocks) >= 2
    for section, block in blocks:
        model = loads_model(block.text, source=f"README.md:{block.line}")
        assert model.system.states, section.title
    robot = [b for s, b in blocks if s.title == "Your own robot"]
    assert [b.text for b in robot] == [(EXAMPLES / "hovercraft.toml").read_text()]
