"""The figure of a sampled region of attraction: the (x, y) and (rho, alpha) planes."""

from __future__ import annotations

import math

import numpy as np
import pytest

import flatctl as fc
from flatctl.errors import OutputExistsError
from flatctl.plot import InlineFigure

BOX = {"x": (-3.0, 3.0), "y": (-3.0, 3.0), "theta": (-math.pi, math.pi)}
CLIPPED = fc.PoseController(k1=1.0, omega_max=0.45)      # v_max 0.5 m/s (the course's)


@pytest.fixture(scope="module")
def clipped():
    return fc.estimate_roa_sampled(CLIPPED, fc.unicycle(), BOX, 200, periodic=["theta"],
                                   tf=40.0, dt=0.01, seed=0)


def test_the_figure_shows_both_planes(clipped, tmp_path):
    fig = fc.plot_roa(clipped)
    assert isinstance(fig, InlineFigure) and len(fig.axes) == 2
    (xy, polar) = fig.axes
    assert (xy.get_xlabel(), xy.get_ylabel()) == ("x [m]", "y [m]")
    assert (polar.get_xlabel(), polar.get_ylabel()) == ("rho [m]", "alpha [rad]")
    rho = polar.lines[0].get_xdata()
    assert np.all(rho >= 0) and rho.max() <= 3 * math.sqrt(2)
    labels = [t.get_text() for t in xy.get_legend().get_texts()]
    assert any(t.startswith("nearest failure") for t in labels)
    assert any(t.startswith("estimate: ball r = ") for t in labels)
    assert fig._repr_png_()[:4] == b"\x89PNG"
    path = tmp_path / "roa.png"
    fc.plot_roa(clipped, path=path)
    with pytest.raises(OutputExistsError):
        fc.plot_roa(clipped, path=path)
