"""Tests of the package's shape: stages, doors, laziness, errors.

- no import circle inside any room, read from the source by an AST scan of every import
  (module level, lazy, TYPE_CHECKING, ``import_module``) -- the import-linter contracts of
  pyproject.toml (layers between rooms, acyclic siblings) run as their own CI step;
- every module is at most 600 lines; codegen never asks a controller for its ``solver``;
- the root door's lazy table, its ``__init__.pyi`` and every stage's ``__all__`` agree;
- every ``raise`` in the package raises a flatctl error (no bare ValueError & co.);
- ``import flatctl`` loads no heavy dependency; ``__version__`` is the installed one.
"""

from __future__ import annotations

import ast
import builtins
import importlib
import importlib.metadata
import json
import subprocess
import sys
from pathlib import Path

import pytest

import flatctl
from flatctl import errors

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "src" / "flatctl"
STAGES = ("symbolic", "verify", "flat", "laws", "_c", "compile", "trackers", "codegen",
          "planning", "sim", "plot", "cli")
#: The most lines a module of the package may have (STYLE.md: ~500, 600 at most).
MAX_MODULE_LINES = 600


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _imports(path: Path, modules: set[str]) -> set[str]:
    """Every flatctl module ``path`` imports: module level, inside functions, under
    TYPE_CHECKING, and ``import_module("...")`` with a literal name."""
    me, is_pkg = _module_name(path), path.name == "__init__.py"

    def absolute(level: int, name: str | None) -> str:
        if not level:
            return name or ""
        base = me.split(".") if is_pkg else me.split(".")[:-1]
        base = base[:len(base) - (level - 1)]
        return ".".join(base + ([name] if name else []))

    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            target = absolute(node.level, node.module)
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                found.add(sub if sub in modules else target)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
        elif (isinstance(node, ast.Call) and getattr(node.func, "id", getattr(
                node.func, "attr", None)) == "import_module" and node.args
              and isinstance(node.args[0], ast.Constant)):
            text = node.args[0].value
            level = len(text) - len(text.lstrip("."))
            found.add(absolute(level, text.lstrip(".") or None))
    return {m for m in found if m in modules and m != me}


def _graph() -> dict[str, set[str]]:
    paths = {_module_name(p): p for p in PACKAGE.rglob("*.py")}
    return {m: _imports(p, set(paths)) for m, p in paths.items()}


def _cycles(nodes: set[str], edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        for w in sorted(edges.get(v, ())):
            if w not in nodes:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))
    for v in sorted(nodes):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle_inside_any_room():
    # an independent reader of what lint-imports' acyclic_siblings contract checks: every
    # room's own modules (its door excluded) and the rooms among themselves
    graph = _graph()
    rooms: dict[str, set[str]] = {}
    for m in graph:
        parent = m.rsplit(".", 1)[0] if "." in m else ""
        rooms.setdefault(parent, set()).add(m)
    found = []
    for parent, members in rooms.items():
        inner = {m for m in members if m != parent}
        # a sub-room counts as one node: its modules' imports are its own
        squash = {m: {t if t in inner else next((i for i in inner if t.startswith(i + ".")),
                                                t) for t in graph[m]} for m in inner}
        for m in list(inner):
            for sub in (s for s in graph if s.startswith(m + ".")):
                squash[m] |= {next((i for i in inner if t == i or t.startswith(i + ".")), t)
                              for t in graph[sub]}
        found += _cycles(inner, {m: squash[m] - {m} for m in inner})
    assert not found, f"import circles: {found}"


def test_the_import_graph_reader_finds_a_circle(tmp_path):
    # the reader above must be able to fail: two modules that import each other lazily
    assert _cycles({"a", "b"}, {"a": {"b"}, "b": {"a"}}) == [["a", "b"]]
    assert _cycles({"a", "b"}, {"a": {"b"}, "b": set()}) == []


def test_every_module_is_at_most_600_lines():
    long = {str(p.relative_to(PACKAGE)): n for p in sorted(PACKAGE.rglob("*.py"))
            if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_no_dispatch_on_a_controllers_solver():
    # codegen reads controllers through the CTarget protocol only
    offending = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*.py")
                 if 'getattr(controller, "solver"' in p.read_text()
                 or "getattr(controller, 'solver'" in p.read_text()]
    assert not offending


def test_the_mpc_lives_in_one_room():
    mpc = [str(p.relative_to(PACKAGE)) for p in PACKAGE.rglob("*mpc*.py")]
    assert all(p.startswith("trackers/mpc/") for p in mpc), mpc


def _stub_table() -> dict[str, str]:
    """public name -> stage, as the door's type stub lists them."""
    stub = ast.parse((PACKAGE / "__init__.pyi").read_text())
    return {alias.name: node.module for node in stub.body
            if isinstance(node, ast.ImportFrom) and node.module in STAGES
            for alias in node.names}


def test_every_public_name_comes_from_its_stage_and_the_stub_lists_it():
    table = _stub_table()
    public = set(flatctl.__all__) - {"__version__", *errors.__all__}
    assert public == set(table), "the door's __all__ and its type stub differ"
    for name, stage in table.items():
        module = importlib.import_module(f"flatctl.{stage}")
        assert name in module.__all__, f"{name} is not in flatctl.{stage}.__all__"
        assert getattr(flatctl, name) is getattr(module, name)


@pytest.mark.parametrize("stage", STAGES)
def test_every_stage_door_says_what_it_owns_and_may_import(stage):
    module = importlib.import_module(f"flatctl.{stage}")
    doc = module.__doc__ or ""
    assert "May import" in doc, f"flatctl.{stage} does not say what it imports"
    for name in module.__all__:
        assert hasattr(module, name), f"flatctl.{stage}.__all__ lists a missing {name!r}"
        assert not name.startswith("_"), f"flatctl.{stage} exports the private {name!r}"


_BUILTIN_ERRORS = {n for n in dir(builtins) if n.endswith(("Error", "Exception"))}


def _raised_names(tree: ast.AST):
    for node in ast.walk(tree):
        if isinstance(node, ast.Raise) and node.exc is not None:
            target = node.exc.func if isinstance(node.exc, ast.Call) else node.exc
            if isinstance(target, ast.Name):
                yield node.lineno, target.id


def test_every_raise_is_a_flatctl_error():
    offending = []
    for path in sorted(PACKAGE.rglob("*.py")):
        tree = ast.parse(path.read_text())
        for line, name in _raised_names(tree):
            # module __getattr__ must raise AttributeError: Python's protocol for it
            if name in _BUILTIN_ERRORS and not (name == "AttributeError"
                                                 and path.name == "__init__.py"):
                offending.append(f"{path.relative_to(PACKAGE)}:{line} raises {name}")
    assert not offending, "\n".join(offending)


def test_flatctl_errors_are_also_the_builtin_errors_callers_expect():
    assert issubclass(errors.ModelError, ValueError)
    assert issubclass(errors.InputError, ValueError)
    assert issubclass(errors.CallError, TypeError)
    assert issubclass(errors.OutputExistsError, FileExistsError)
    assert issubclass(errors.SolveError, RuntimeError)
    # every name of flatctl.errors is an error flatctl raises or a warning it gives
    for name in errors.__all__:
        kind = getattr(errors, name)
        assert issubclass(kind, (errors.FlatctlError, errors.FlatctlWarning)), name
        assert issubclass(kind, errors.FlatctlError) != issubclass(kind, Warning), name
    assert issubclass(errors.ControllerFallbackWarning, RuntimeWarning)


def test_import_flatctl_is_light_and_versioned():
    code = ("import sys, json, flatctl; print(json.dumps([m for m in ('casadi', 'control', "
            "'matplotlib', 'scipy', 'sympy') if m in sys.modules]))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert json.loads(done.stdout) == []
    assert flatctl.__version__ == importlib.metadata.version("flatctl")


def test_the_verify_stage_loads_no_casadi():
    code = ("import sys, json, flatctl.verify, flatctl.laws; print(json.dumps("
            "[m for m in ('casadi', 'control') if m in sys.modules]))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          check=True)
    assert json.loads(done.stdout) == []
