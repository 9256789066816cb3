"""The figure flatctl's plots return: inline PNG display in notebooks, Jupyter's image
format, not kept alive, one error naming an unwritable path, units in labels.
"""

from __future__ import annotations

import gc
import struct
import weakref

import numpy as np
import pytest
import sympy as sp

import flatctl as fc
from flatctl.planning import Trajectory
from flatctl.plot import INLINE_DPI, InlineFigure, plot_trajectory

#: The first bytes of a file of each format (the PNG signature, the PDF header).
MAGIC = {".png": b"\x89PNG\r\n\x1a\n", ".pdf": b"%PDF-"}


def _legend(ax) -> set[str]:
    return {t.get_text() for t in ax.get_legend().get_texts()}


def _png_size(png: bytes) -> tuple[int, int]:
    """(width, height) in pixels from a PNG's IHDR chunk (bytes 16-24, big-endian)."""
    return struct.unpack(">II", png[16:24])


def test_figures_display_inline_as_png(traj, pose_runs, track_runs):
    plt = pytest.importorskip("matplotlib.pyplot")
    open_before = plt.get_fignums()
    makers = [lambda: plot_trajectory(traj), lambda: fc.plot_paths(pose_runs),
              lambda: fc.plot_states(pose_runs[0]), lambda: fc.plot_inputs(pose_runs[0]),
              lambda: fc.plot_lyapunov(pose_runs), lambda: fc.plot_tracking_error(track_runs)]
    for make in makers:
        fig = make()
        assert isinstance(fig, InlineFigure)
        png = fig._repr_png_()
        assert png.startswith(MAGIC[".png"])
        assert png == make()._repr_png_()   # no timestamp: a stored notebook is reproducible
        w, h = fig.get_size_inches() * INLINE_DPI
        assert _png_size(png) == (round(w), round(h))
    assert plt.get_fignums() == open_before   # pyplot manages none of them


def test_jupyter_formats_the_figure_as_an_image(pose_runs):
    formatters = pytest.importorskip("IPython.core.formatters")
    data, _ = formatters.DisplayFormatter().format(fc.plot_paths(pose_runs))
    assert data["image/png"].startswith(MAGIC[".png"]) and "text/plain" in data


def test_figures_are_not_kept_alive(pose_runs):
    ref = weakref.ref(fc.plot_states(pose_runs[0]))
    gc.collect()
    assert ref() is None   # nothing global (no pyplot figure manager) holds it


def test_unwritable_path_is_one_error_naming_it(traj, tmp_path):
    target = tmp_path / "no" / "such" / "plan.png"
    with pytest.raises(fc.InputError, match=r"no/such/plan\.png.*Fix"):
        plot_trajectory(traj, path=target)
    (tmp_path / "figs.png").mkdir()
    for overwrite in (False, True):
        with pytest.raises(fc.InputError, match=r"figs\.png.*is a folder.*Fix"):
            plot_trajectory(traj, path=tmp_path / "figs.png", overwrite=overwrite)


def _hover():
    """A planar point mass pushed by two forces in N: inputs whose units agree."""
    Fx, Fy = sp.symbols("Fx Fy")
    return fc.System.create("hover", ["p", "q"], ["Fx", "Fy"], [Fx, Fy],
                            units={"p": "m", "q": "m", "Fx": "N", "Fy": "N"})


def test_units_reach_the_labels_and_agreeing_units_share_an_axis():
    v, kappa = sp.symbols("v kappa")
    car = fc.System.create("car", ["s_arc", "heading"], ["v", "kappa"], [v, v * kappa],
                           units={"s_arc": "m", "heading": "rad", "kappa": "1/m"})
    t = Trajectory(car, [0, 1, 2], np.zeros((2, 3)), [[1, 1, 1], [0.5, 0.5, 0.5]])
    fig = plot_trajectory(t, bounds={"kappa": (-1, 1)})
    # declared units first (kappa), the built-in table for the course's names (v)
    assert [a.get_ylabel() for a in fig.axes] == ["heading [rad]", "v [m/s]", "kappa [1/m]"]
    assert fig.axes[0].get_xlabel() == "s_arc [m]"
    hover = Trajectory(_hover(), [0, 1], np.zeros((2, 2)), np.ones((2, 2)))
    fig = plot_trajectory(hover)
    path_ax, inputs_ax = fig.axes                 # Fx and Fy are both in N: one axis
    assert inputs_ax.get_ylabel() == "Fx, Fy [N]" and _legend(inputs_ax) == {"Fx", "Fy"}
    assert path_ax.get_aspect() == 1.0            # p and q are both in m: equal scales
