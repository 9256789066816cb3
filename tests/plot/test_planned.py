"""The figure of a planned reference (flatctl.plot.plot_trajectory, what ``flatctl plan
--plot`` writes): panels, bounds, PNG and PDF without overwriting.
"""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.planning import Trajectory
from flatctl.plot import plot_trajectory

#: The first bytes of a file of each format (the PNG signature, the PDF header).
MAGIC = {".png": b"\x89PNG\r\n\x1a\n", ".pdf": b"%PDF-"}


def _legend(ax) -> set[str]:
    return {t.get_text() for t in ax.get_legend().get_texts()}


def test_figure_panels(traj):
    fig = plot_trajectory(traj)
    path_ax, v_ax, omega_ax = fig.axes   # v [m/s] and omega [rad/s]: one axis each
    assert len(path_ax.patches) == 2  # the obstacle and its margin
    assert (_legend(v_ax), _legend(omega_ax)) == ({"v", "bound"}, {"omega", "bound"})
    assert (v_ax.get_ylabel(), omega_ax.get_ylabel()) == ("v [m/s]", "omega [rad/s]")
    # each input axis: the input and its two bounds, at the planned bounds' values
    assert [len(ax.lines) for ax in (v_ax, omega_ax)] == [3, 3]
    assert sorted(ln.get_ydata()[0] for ln in v_ax.lines[1:]) == [-0.5, 0.5]


def test_saves_png_and_pdf_without_overwriting(traj, tmp_path):
    for name in ("plan.png", "plan.pdf"):
        out = tmp_path / name
        plot_trajectory(traj, path=out)
        assert out.stat().st_size > 0 and out.read_bytes().startswith(MAGIC[out.suffix])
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
