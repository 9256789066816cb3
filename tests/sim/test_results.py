"""Results of flatctl.sim: JSON keys, frozen arrays, refused shapes, the plant's units."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import flatctl as fc
import flatctl.symbolic as models
from flatctl import laws
from flatctl.compile import FlatTracker, PoseController, compile_law
from flatctl.sim import MonteCarloResult, SimulationResult, simulate

from _support import POLAR_ARM_MODEL, POLAR_ARM_PARAMS

POSE_GAINS = {"k1": 1.0, "k2": 1.0, "k3": 1.0, "v_max": 0.5, "omega_max": 1.0,
              "rho_eps": laws.POSE_RHO_EPS}
GOAL = np.array([1.0, -2.0, 0.7])


@pytest.fixture(scope="module")
def pose():
    return PoseController(**POSE_GAINS, goal=tuple(GOAL))


@pytest.fixture(scope="module")
def tracker():
    return FlatTracker(kp=2.0, kd=2.0, v_min=1e-3)


def wave(t):
    """A smooth reference (x_d, y_d, xd_d, yd_d, xdd_d, ydd_d): x = t/2, y = sin(t/2)."""
    t = np.asarray(t, dtype=float)
    return np.array([0.5 * t, np.sin(0.5 * t), 0.5 + 0 * t, 0.5 * np.cos(0.5 * t), 0 * t,
                     -0.25 * np.sin(0.5 * t)])


def test_to_json_keys(pose, tracker):
    p = simulate(models.unicycle(), pose, [2.0, 0.0, 0.0], tf=1.0, dt=0.01).to_json()
    assert set(p) == {"final_state", "final_position_error", "final_heading_error", "steps",
                      "sim_seconds", "converged", "fallbacks", "first_fallback_time"}
    assert p["converged"] is False  # 1 s from 2 m away: still on the way
    t = simulate(models.extended_unicycle(), tracker, [0, 0, 0.5, 0.8], tf=1.0, dt=0.01,
                 reference=wave).to_json()
    assert set(t) == set(p) | {"rms_error", "final_error"}
    assert json.loads(json.dumps(t))["steps"] == 100


def test_result_is_frozen(pose):
    res = simulate(models.unicycle(), pose, [2.0, 0.0, 0.0], tf=1.0, dt=0.01)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.states = None
    with pytest.raises(ValueError):
        res.states[0, 0] = 1.0
    assert res.time[-1] == pytest.approx(1.0) and res.states.shape == (3, 101)
    np.testing.assert_allclose(res.time, np.arange(101) * 0.01, rtol=0, atol=1e-15)
    assert res.inputs.shape == res.applied.shape == (2, 101) and res.V.shape == (101,)
    assert all(d.shape == (101,) for d in res.diagnostics.values())
    np.testing.assert_array_equal(res.final_state, res.states[:, -1])
    assert res.reference is None and res.tracking_error is None and res.rms_error is None


def test_results_refuse_time_major_arrays():
    time = np.arange(4.0)
    args = ("unicycle", "pose", time)
    names = (("x", "y", "theta"), ("v", "omega"))
    with pytest.raises(ValueError, match=r"states must have shape \(3, 4\).*transpose"):
        SimulationResult(*args, np.zeros((4, 3)), np.zeros((2, 4)), np.zeros((2, 4)), *names)
    with pytest.raises(ValueError, match=r"inputs must have shape \(2, 4\).*last column"):
        SimulationResult(*args, np.zeros((3, 4)), np.zeros((2, 3)), np.zeros((2, 3)), *names)
    with pytest.raises(ValueError, match=r"states must have shape \(2, 3, 4\)"):
        MonteCarloResult("unicycle", "pose", np.zeros((2, 3)), np.zeros((2, 3)), np.zeros(2),
                         np.zeros(2), np.ones(2, bool), steps=3, states=np.zeros((2, 4, 3)))


def test_a_simulation_keeps_the_plants_units():
    model = fc.loads_model(POLAR_ARM_MODEL, "polar_arm.toml")
    ctl = compile_law(model.feedback_law, POLAR_ARM_PARAMS)
    res = fc.simulate(model.system, ctl, [1.0, 0.6, 0.0, 0.0], tf=0.1, dt=0.01,
                      params=POLAR_ARM_PARAMS, backend="vm")
    assert dict(res.units) == dict(model.system.units)
    with pytest.raises(TypeError):
        res.units["phi"] = "deg"  # type: ignore[index]
    # the regulator needs no reference; V(0) = kphi/2 + kr*0.6^2/2 = 0.86 exactly
    assert abs(res.V[0] - 0.86) < 1e-12 and res.reference_names == ()
    assert np.all(np.isfinite(res.states))
