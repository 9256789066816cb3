"""Tests of flatctl.plotting: the figure of ``flatctl plan --plot`` and safe saving."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.ocp import plan
from flatctl.plotting import plot_trajectory
from flatctl.trajectory import Trajectory


@pytest.fixture(scope="module")
def traj():
    return plan(fc.unicycle(), [0, 0, 0], [2, 2, 0], bounds={"v": (-0.5, 0.5),
                "omega": (-1, 1)}, N=15, obstacles=[(1.0, 1.0, 0.3)])


def test_figure_panels(traj):
    fig = plot_trajectory(traj)
    path_ax, input_ax = fig.axes
    assert len(path_ax.patches) == 2  # the obstacle and its margin
    assert {t.get_text() for t in input_ax.get_legend().get_texts()} == {"v", "omega"}
    # 2 inputs + 4 bound lines
    assert len(input_ax.lines) == 6


def test_saves_png_and_pdf_without_overwriting(traj, tmp_path):
    for name in ("plan.png", "plan.pdf"):
        out = tmp_path / name
        plot_trajectory(traj, path=out)
        assert out.stat().st_size > 0
        with pytest.raises(FileExistsError, match=name):
            plot_trajectory(traj, path=out)
        plot_trajectory(traj, path=out, overwrite=True)


def test_bad_suffix(traj, tmp_path):
    with pytest.raises(ValueError, match=r"\.png"):
        plot_trajectory(traj, path=tmp_path / "plan.svg")


def test_non_planar_system_plots_inputs_only():
    sys = fc.System.create("integrator", ["q"], ["u"], {"q": sp.Symbol("u")})
    t = Trajectory(sys, [0, 1], np.zeros((1, 2)), np.ones((1, 2)))
    assert len(plot_trajectory(t).axes) == 1
