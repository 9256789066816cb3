"""A model file through the whole chain in Python, once: a torque-limited pendulum's
``[plan]`` planned, the TV-LQR and the MPC built along it and simulated against the open
loop.
"""

from __future__ import annotations

import numpy as np
import pytest

from flatctl.planning import plan
from flatctl.sim import simulate
from flatctl.symbolic import loads_model
from flatctl.trackers import lqr_tracker, mpc_tracker

from _support import TORQUE_PENDULUM_MODEL

PENDULUM = TORQUE_PENDULUM_MODEL


@pytest.fixture(scope="module")
def pendulum():
    model = loads_model(PENDULUM)
    params = {k: float(v) for k, v in model.parameter_values().items()}
    spec = model.plan
    traj = plan(model.system, dict(spec.x0), dict(spec.xf), bounds=dict(spec.bounds),
                N=spec.N, tf=spec.tf, params=params)
    return model.system, traj, params


def test_a_pendulum_from_a_model_file_through_both_trackers(pendulum):
    sys, traj, params = pendulum
    B = {"tau": (-12.0, 12.0)}
    lqr = lqr_tracker(sys, traj, [10, 1], [0.1], dt=0.05, bounds=B)
    mpc = mpc_tracker(sys, traj, [10, 1], [0.1], N=10, dt=0.05, bounds=B)
    runs = {c.law.name: simulate(sys, c, [0.1, 0.0], tf=traj.tf, dt=0.05, params=params)
            for c in (lqr, mpc)}
    opened = simulate(sys, None, [0.1, 0.0], tf=traj.tf, dt=0.05, reference=traj,
                      params=params)
    for res in runs.values():
        assert res.error_names == ("error_th", "error_om")
        assert res.rms_error < 0.5 * opened.rms_error
        assert np.abs(res.final_error).max() < 0.05
    assert abs(runs["mpc_tracker"].rms_error - runs["lqr_tracker"].rms_error) < 5e-3
