"""Fixtures of the figure tests: a planned reference and closed-loop runs, built once."""

import pytest

import flatctl as fc
from flatctl.planning import plan


@pytest.fixture(scope="session")
def traj():
    """A short plan of the unicycle around an obstacle (the figure of ``flatctl plan``)."""
    return plan(fc.unicycle(), [0, 0, 0], [2, 2, 0], bounds={"v": (-0.5, 0.5),
                "omega": (-1, 1)}, N=15, obstacles=[(1.0, 1.0, 0.3)])


@pytest.fixture(scope="session")
def pose_runs():
    """Two runs of the pose law (3.11) from either side of the goal."""
    pose = fc.PoseController()
    return [fc.simulate(fc.unicycle(), pose, x0, tf=40.0, dt=0.01)
            for x0 in ((-2.0, -1.0, 0.0), (2.0, 1.0, 0.0))]


@pytest.fixture(scope="session")
def track_runs():
    """The course (N = 20) under noise: open loop, then the flatness tracker."""
    traj = fc.course_reference(N=20)
    trk = fc.FlatTracker(kp=2.0, kd=2.0, v_min=1e-3)
    x0 = traj.states[:, 0]
    kw = dict(tf=traj.tf, dt=0.02, reference=traj, noise_std=0.447, seed=1)
    return [fc.simulate(fc.extended_unicycle(), None, x0, **kw),
            fc.simulate(fc.extended_unicycle(), trk, x0, **kw)]
