"""The notebooks are part of the product: each one runs top to bottom, in under 2 min."""

import shutil
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOKS = sorted((Path(__file__).parents[1] / "notebooks").glob("*.ipynb"))
#: The issue's limit per notebook.
LIMIT_SECONDS = 120


def test_the_four_notebooks_exist():
    assert [p.name for p in NOTEBOOKS] == [
        "01_pose_stabilization.ipynb", "02_trajectory_tracking.ipynb",
        "03_gain_design.ipynb", "04_codegen.ipynb"]


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs(path, tmp_path):
    work = tmp_path / path.name
    shutil.copy(path, work)   # run in a scratch directory: the repository stays clean
    nb = nbformat.read(work, as_version=4)
    t = time.perf_counter()
    nbclient.NotebookClient(nb, timeout=LIMIT_SECONDS, kernel_name="python3",
                            resources={"metadata": {"path": str(tmp_path)}}).execute()
    seconds = time.perf_counter() - t
    assert seconds < LIMIT_SECONDS
    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if o.get("output_type") == "error"]
    assert not errors
    text = nbformat.writes(nb)
    assert "/work/" not in text and "/home/" not in text  # no absolute paths in outputs
