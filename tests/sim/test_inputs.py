"""Checks of simulate's (and monte_carlo's) arguments: bad initial states, references and
noise refused naming the dtype, bad seeds, the system and the controller, unknown
parameter names, parameter values that contradict their declared sign, and work that
would not fit in memory -- all before anything runs.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

import flatctl as fc
import flatctl.symbolic as models
from flatctl import laws
from flatctl.compile import FlatTracker, PoseController
from flatctl.errors import InputError, ModelError
from flatctl.sim import MAX_STEPS, monte_carlo, simulate
from flatctl.symbolic import unicycle

BAD_ARRAYS = {
    "complex128": lambda a: a.astype(complex) + 1e-3j,
    "<U32": lambda a: a.astype(str),
    "object": lambda a: a.astype(object),
    "bool": lambda a: a != 0,
}


@pytest.fixture(scope="module")
def default_pose():
    return PoseController()


@pytest.mark.parametrize("dtype", sorted(BAD_ARRAYS))
def test_simulate_and_monte_carlo_refuse_bad_initial_states(default_pose, dtype):
    bad = BAD_ARRAYS[dtype]
    sys_ = unicycle()
    kw = {"tf": 0.2, "dt": 0.1, "backend": "vm"}
    with pytest.raises(InputError, match=rf"x0 must be real numbers.*dtype {dtype}"):
        simulate(sys_, default_pose, bad(np.array([1.0, 0.5, 0.0])), **kw)
    with pytest.raises(InputError, match=rf"x0s must be real numbers.*dtype {dtype}"):
        monte_carlo(sys_, default_pose, bad(np.array([[1.0, 0.5, 0.0]] * 2)), **kw)
    with pytest.raises(InputError, match=rf"reference must be real numbers.*dtype {dtype}"):
        simulate(sys_, default_pose, [1.0, 0.5, 0.0], reference=bad(np.zeros(3)), **kw)
    with pytest.raises(InputError, match=r"noise_std must be real numbers"):
        simulate(sys_, default_pose, [1.0, 0.5, 0.0], noise_std=1j, **kw)


def test_simulate_refuses_a_list_with_a_bool(default_pose):
    with pytest.raises(InputError, match="got a bool"):
        simulate(unicycle(), default_pose, [True, 0.0, 0.0], tf=0.2, dt=0.1, backend="vm")


@pytest.mark.parametrize("sys_", ["unicycle", None, 3])
def test_simulate_needs_a_system(default_pose, sys_):
    with pytest.raises(ModelError, match="sys must be a flatctl System"):
        simulate(sys_, default_pose, [1.0, 0.0, 0.0], tf=0.2, dt=0.1)


@pytest.mark.parametrize("controller", ["x", 3, object()])
def test_simulate_needs_a_controller(controller):
    with pytest.raises(ModelError, match="controller must be a compiled law"):
        simulate(unicycle(), controller, [1.0, 0.0, 0.0], tf=0.2, dt=0.1)


CART = """\
name = "cart"
states = ["p", "v"]
inputs = ["F"]
positive = ["b"]
[parameters]
b = 0.4
[dynamics]
p = "v"
v = "F - b*v"
"""


@pytest.fixture(scope="module")
def cart():
    model = fc.loads_model(CART)
    traj = fc.plan(model.system, [0, 0], [1, 0], tf=4.0, N=20, bounds={"F": (-1, 1)},
                   params=model.params)
    return model, traj


def test_simulate_refuses_unknown_parameter_names(cart):
    model, traj = cart
    with pytest.raises(ModelError, match=r"unknown \['B', 'zz'\]"):
        simulate(model.system, None, [0, 0], tf=1.0, dt=0.1, reference=traj,
                 params={"b": 0.4, "zz": 1.0, "B": 3.0}, outputs=["p"])


@pytest.mark.parametrize("seed", ["a", -1, True, 1.5])
def test_simulate_refuses_a_bad_seed(seed):
    with pytest.raises(ModelError, match="seed must be an integer"):
        simulate(fc.unicycle(), fc.PoseController(), [1, 0, 0], tf=1.0, dt=0.1, seed=seed,
                 noise_std=0.1)


def test_parameter_values_must_keep_their_declared_sign(cart):
    # b is declared positive: load_model refused b = -1 already; plan and simulate now too
    model, traj = cart
    with pytest.raises(ModelError, match=r"params\['b'\] = -1.0 contradicts the declaration "
                                         "positive"):
        simulate(model.system, None, [0, 0], tf=1.0, dt=0.1, reference=traj,
                 params={"b": -1.0}, outputs=["p"])
    with pytest.raises(ModelError, match="contradicts the declaration positive"):
        fc.plan(model.system, [0, 0], [1, 0], tf=4.0, N=20, params={"b": 0.0})


POSE_GAINS = {"k1": 1.0, "k2": 1.0, "k3": 1.0, "v_max": 0.5, "omega_max": 1.0,
              "rho_eps": laws.POSE_RHO_EPS}
GOAL = np.array([1.0, -2.0, 0.7])


@pytest.fixture(scope="module")
def pose():
    return PoseController(**POSE_GAINS, goal=tuple(GOAL))


@pytest.fixture(scope="module")
def tracker():
    return FlatTracker(kp=2.0, kd=2.0, v_min=1e-3)


@pytest.mark.parametrize("kwargs, match", [
    ({"x0": [0.0, math.nan, 0.0]}, "finite"),
    ({"x0": [0.0, 0.0]}, r"\['x', 'y', 'theta'\]"),
    ({"dt": 0.0}, "dt must be"), ({"dt": -0.1}, "dt must be"),
    ({"tf": 0.0}, "tf must be"), ({"tf": 0.005}, "shorter than one step"),
    ({"tf": 1e7, "dt": 1e-2}, "MAX_STEPS"), ({"noise_std": -0.1}, "noise_std"),
    ({"noise_std": [0.1, 0.1, 0.1]}, "noise_std"), ({"backend": "gpu"}, "backend"),
])
def test_bad_arguments(pose, kwargs, match):
    args = {"x0": [1.0, 1.0, 0.0], "tf": 1.0, "dt": 0.01} | kwargs
    x0 = args.pop("x0")
    with pytest.raises(ValueError, match=match):
        simulate(models.unicycle(), pose, x0, **args)
    assert MAX_STEPS == 10**8


def test_model_mismatch_and_missing_reference(pose, tracker):
    with pytest.raises(ModelError, match=r"\['x', 'y', 'theta'\].*\['x', 'y', 'v', 'theta'\]"):
        simulate(models.extended_unicycle(), pose, [0, 0, 0, 0], tf=1.0, dt=0.01)
    with pytest.raises(ModelError, match="no default reference"):
        simulate(models.extended_unicycle(), tracker, [0, 0, 1, 0], tf=1.0, dt=0.01)
    with pytest.raises(ModelError, match="Open loop"):
        simulate(models.unicycle(), None, [0, 0, 0], tf=1.0, dt=0.01)


def test_work_that_would_not_fit_is_refused_before_it_runs(pose, monkeypatch):
    from flatctl.errors import InputError
    from flatctl.sim import _inputs, _montecarlo, monte_carlo_bytes
    size = monte_carlo_bytes(3, 2, 50, 100)
    monkeypatch.setattr(_montecarlo, "MAX_RESULT_BYTES", size - 1)
    with pytest.raises(InputError, match=rf"50 Monte Carlo runs need about .* GiB .* Fix: at "
                                         rf"most {50 * (size - 1) // size} runs per call"):
        monte_carlo(models.unicycle(), pose, np.zeros((50, 3)), tf=1.0, dt=0.01)
    monkeypatch.setattr(_inputs, "MAX_RESULT_BYTES", 8 * 101 * 10)
    with pytest.raises(InputError, match=r"100 steps need about .* Fix: at most \d+ steps"):
        simulate(models.unicycle(), pose, [1.0, 0.0, 0.0], tf=1.0, dt=0.01)
