"""The notebooks are part of the product: each one is stored executed (a reader sees its
figures and numbers on a code host), asserts its key numbers in code, runs top to bottom
without an error, shows a figure from every plotting cell and leaves no machine path in its
outputs. (How long they take is not a unit test's matter.)

A *plotting cell* is a code cell whose code calls a function named ``plot`` or ``plot_*``
(``fc.plot_paths(...)``, ``ax.plot(...)``), found by walking the cell's syntax tree, so a
mention in a comment or a string does not count. It must leave an ``image/png`` output.
``notebooks/store_executed.py`` re-executes and stores them.
"""

import ast
import base64
import shutil

import pytest

from _support import NOTEBOOKS, machine_paths

# Jupyter's notebook format and runner are optional: they come with the test extra, and
# flatctl never imports them; without them the notebooks cannot be read or run here.
nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK_PATHS = sorted(NOTEBOOKS.glob("*.ipynb"))
#: A hang guard per cell (nbclient's timeout), not a speed requirement.
CELL_TIMEOUT_SECONDS = 600
#: The largest stored figure: a 12 x 4.5 in figure at the inline 80 dpi is about 45 kB
#: of PNG; four times that means a figure was stored at a much higher resolution.
MAX_PNG_BYTES = 200_000
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _code_cells(nb):
    return [c for c in nb.cells if c.cell_type == "code"]


def _called_names(source: str) -> set[str]:
    """Names of the functions a cell calls (``fc.plot_paths(...)`` -> ``plot_paths``)."""
    names = set()
    for node in ast.walk(ast.parse(source)):  # the notebooks use no IPython magics
        if isinstance(node, ast.Call):
            func = node.func
            names.add(func.attr if isinstance(func, ast.Attribute) else
                      func.id if isinstance(func, ast.Name) else "")
    return names


def is_plotting_cell(cell) -> bool:
    """A code cell that calls ``plot`` or ``plot_*`` (see the module docstring)."""
    return cell.cell_type == "code" and any(
        n == "plot" or n.startswith("plot_") for n in _called_names(cell.source))


def _asserts(cell) -> int:
    return sum(isinstance(node, ast.Assert) for node in ast.walk(ast.parse(cell.source)))


def _images(cell) -> list[bytes]:
    return [base64.b64decode(o["data"]["image/png"]) for o in cell.get("outputs", [])
            if "image/png" in o.get("data", {})]


def _errors(nb) -> list:
    return [o for c in _code_cells(nb) for o in c.get("outputs", [])
            if o.get("output_type") == "error"]


def test_the_seven_notebooks_exist():
    assert [p.name for p in NOTEBOOK_PATHS] == [
        "01_pose_stabilization.ipynb", "02_trajectory_tracking.ipynb",
        "03_gain_design.ipynb", "04_codegen.ipynb", "05_your_own_model.ipynb",
        "06_choosing_a_tracker.ipynb", "07_optimal_control.ipynb"]


def test_plotting_cells_are_found_by_their_calls():
    cell = nbformat.v4.new_code_cell
    assert is_plotting_cell(cell("fc.plot_paths(runs)"))
    assert is_plotting_cell(cell("fig = InlineFigure()\nax = fig.subplots()\nax.plot(t, e)\nfig"))
    assert not is_plotting_cell(cell("# fc.plot_paths(runs) would draw it\nprint('plot_')"))
    assert not is_plotting_cell(nbformat.v4.new_markdown_cell("fc.plot_paths(runs)"))


@pytest.mark.parametrize("path", NOTEBOOK_PATHS, ids=lambda p: p.stem)
def test_notebook_is_stored_executed_and_asserts_its_numbers(path):
    nb = nbformat.read(path, as_version=4)
    code = _code_cells(nb)
    assert all(c.execution_count is not None for c in code), "stored without running"
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))  # in order
    assert not _errors(nb)
    assert sum(_asserts(c) for c in code) >= 3, "a notebook checks its key numbers"
    for c in code:
        assert "execution" not in c.metadata  # no timestamps: a re-run rewrites the same file
        if is_plotting_cell(c):
            images = _images(c)
            assert images, f"plotting cell without a stored figure: {c.source[:60]!r}"
            assert all(i.startswith(PNG_MAGIC) and len(i) < MAX_PNG_BYTES for i in images)
        assert "<Figure size" not in str(c.get("outputs", []))  # a figure shown as text
    text = path.read_text(encoding="utf-8")
    leaked = [p for p in machine_paths() if p in text]
    assert not leaked, leaked


#: Re-executed in the default run: the chapter's first example (a smoke test of the kernel,
#: the plots and the asserts). Every notebook is re-executed in the thorough tier (the
#: flows they show are each tested once in tests/e2e; re-running all seven took ~95 s of
#: the default run's CPU). The stored outputs of all seven are checked above, always.
DEFAULT_RUN = ("01_pose_stabilization",)


@pytest.mark.parametrize("path", [
    pytest.param(p, marks=() if p.stem in DEFAULT_RUN else pytest.mark.thorough)
    for p in NOTEBOOK_PATHS], ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    work = tmp_path / path.name
    shutil.copy(path, work)   # run in a scratch directory: the repository stays clean
    nb = nbformat.read(work, as_version=4)
    for cell in _code_cells(nb):
        cell.outputs = []     # what is checked below is this run's, not the stored outputs
    nbclient.NotebookClient(nb, timeout=CELL_TIMEOUT_SECONDS, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    assert not _errors(nb)    # every assert in the notebook held
    plotting = [c for c in _code_cells(nb) if is_plotting_cell(c)]
    blank = [c.source[:60] for c in plotting if not _images(c)]
    assert not blank, f"plotting cells that showed no image/png: {blank}"
    text = nbformat.writes(nb)
    leaked = [p for p in machine_paths(tmp_path) if p in text]
    assert not leaked, leaked  # no absolute paths in outputs


def test_plotting_notebooks_have_figures():
    """Every notebook but the C one draws; the count guards against a plotting cell
    turning into text (04 generates and times C and has no figure)."""
    counts = {p.stem: sum(map(is_plotting_cell, nbformat.read(p, as_version=4).cells))
              for p in NOTEBOOK_PATHS}
    assert counts == {"01_pose_stabilization": 2, "02_trajectory_tracking": 3,
                      "03_gain_design": 1, "04_codegen": 0, "05_your_own_model": 5,
                      "06_choosing_a_tracker": 3, "07_optimal_control": 3}
