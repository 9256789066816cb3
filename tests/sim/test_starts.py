"""Sets of initial states for sweeps and sampled regions (grids, boxes, sublevel sets)."""

from __future__ import annotations

import numpy as np
import pytest

import flatctl as fc
from flatctl.errors import InputError, ModelError
from flatctl.sim import box_starts, grid_starts, sublevel_starts


def test_start_sets():
    sys = fc.unicycle()
    grid = grid_starts(sys, {"x": (-1.0, 1.0, 3), "y": [0.5, 1.5]}, center=[0, 0, 0.25])
    assert grid.states.tolist() == [[-1.0, 0.5, 0.25], [-1.0, 1.5, 0.25], [0.0, 0.5, 0.25],
                                    [0.0, 1.5, 0.25], [1.0, 0.5, 0.25], [1.0, 1.5, 0.25]]
    box = box_starts(sys, {"x": (2.0, 3.0)}, 1000, seed=4, center=[2.5, -1.0, 0.0])
    assert box.states[:, 0].min() >= 2.0 and box.states[:, 0].max() <= 3.0
    assert (box.states[:, 1] == -1.0).all() and abs(box.states[:, 0].mean() - 2.5) < 0.03
    x, y = sys["x"], sys["y"]
    sub = sublevel_starts(sys, x**2 + y**2, 1.0, {"x": (-1, 1), "y": (-1, 1)}, 2000, seed=2)
    r2 = sub.states[:, 0] ** 2 + sub.states[:, 1] ** 2
    assert r2.max() <= 1.0 and abs(np.mean(r2) - 0.5) < 0.02   # uniform in the disc: E r^2 = 1/2
    assert sub.to_json()["level"] == 1.0
    with pytest.raises(InputError, match="nearly"):
        sublevel_starts(sys, x**2 + y**2, 1e-12, {"x": (-1, 1), "y": (-1, 1)}, 5)
    with pytest.raises(ModelError, match="not states"):
        box_starts(sys, {"z": (0, 1)}, 3)
