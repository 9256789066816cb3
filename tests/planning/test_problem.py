"""flatctl.planning.OCPProblem: bad problems and bad boundary conditions refused, naming
the value.
"""

from __future__ import annotations

import numpy as np
import pytest

import flatctl as fc
from flatctl.errors import ModelError
from flatctl.planning import Planner

XF = [5.0, 5.0, -np.pi / 2]
BOUNDS = {"v": (-0.5, 0.5), "omega": (-1.0, 1.0)}


@pytest.fixture(scope="module")
def planner():
    return Planner(fc.unicycle(), bounds=BOUNDS, N=50)


@pytest.mark.parametrize("kwargs, error, words", [
    ({"bounds": {"speed": (0, 1)}}, ModelError, "'speed'"),
    ({"bounds": {"v": (1, -1)}}, ValueError, "lo > hi"),
    ({"bounds": {"v": (float("nan"), 1)}}, ValueError, "not a usable interval"),
    ({"N": 1}, ValueError, "N .* >= 2"),
    ({"N": 2.5}, ValueError, "N .* integer"),
    ({"tf": 0.0}, ValueError, "tf must be > 0"),
    ({"tf": -3.0}, ValueError, "tf must be > 0"),
    ({"tf": float("inf")}, ValueError, "tf must be finite"),
    ({"obstacles": [(1, 1, 0)]}, ValueError, "radius r = 0"),
    ({"obstacles": [(1, float("nan"), 1)]}, ValueError, "finite"),
    ({"method": "pseudospectral"}, ValueError, "method must be one of"),
    ({"time_weight": 0.0}, ValueError, "time_weight"),
    ({"R": np.eye(3)}, ValueError, "R must be a finite 2x2"),
    ({"params": {"k": 1.0}}, ModelError, "unknown \\['k'\\]"),
])
def test_bad_problem(kwargs, error, words):
    with pytest.raises(error, match=words):
        Planner(fc.unicycle(), **{"bounds": BOUNDS, "N": 10, **kwargs})


@pytest.mark.parametrize("x0, error, words", [
    ([0.0, 0.0], ValueError, "all 3 states"),
    ([0.0, float("nan"), 0.0], ValueError, "x0\\['y'\\] must be finite"),
    ({"z": 1.0}, ModelError, "'z'"),
    ([0.0, 0.0, "a"], ValueError, "must be a number"),
])
def test_bad_boundary(planner, x0, error, words):
    with pytest.raises(error, match=words):
        planner.solve(x0, XF)
