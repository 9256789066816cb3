"""User mistakes on the tracker, sweep, comparison and C APIs end in a flatctl error that
names the value and the fix -- never a raw TypeError, AttributeError or IndexError, and
never silently (cases found by trying the API as a new user would).

Also: an MPC run that needed its fallback says so; a plan without input bounds and a
model's exact parameter values raise no numpy warning.
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

import flatctl as fc
from flatctl.codegen import generate_c, verify_c
from flatctl.errors import CodegenError, InputError, ModelError
from flatctl.sim import compare_trackers, estimate_roa_sampled, simulate, sweep

Q, R = np.diag([10.0, 10.0, 1.0, 1.0]), np.eye(2)
BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}


@pytest.fixture(scope="module")
def course():
    return fc.extended_unicycle(), fc.course_reference()


@pytest.fixture(scope="module")
def lqr(course):
    sys_, traj = course
    return fc.lqr_tracker(sys_, traj, Q, R, dt=0.1, bounds=BOUNDS)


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


# ---------------------------------------------------------------- trackers
@pytest.mark.parametrize("kwargs, match", [
    (dict(bounds={"a": 1}), r"bounds\['a'\] must be a pair"),
    (dict(bounds=[("a", (-1, 1))]), "bounds must be a mapping"),
])
def test_lqr_refuses_malformed_bounds(course, kwargs, match):
    sys_, traj = course
    with pytest.raises(ModelError, match=match):
        fc.lqr_tracker(sys_, traj, Q, R, dt=0.1, **kwargs)


@pytest.mark.parametrize("build", [fc.lqr_tracker, fc.mpc_tracker])
def test_trackers_need_a_system(course, build):
    _, traj = course
    extra = {"N": 5} if build is fc.mpc_tracker else {}
    with pytest.raises(ModelError, match="needs a flatctl System; got str"):
        build("extended-unicycle", traj, Q, R, dt=0.1, **extra)


def test_mpc_takes_parameters_by_name_and_refuses_bad_ones(cart):
    model, traj = cart
    sys_ = model.system
    by_name = fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params={"b": 0.4})
    exact = fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params=model.params)
    in_order = fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params=[0.4])
    assert by_name.plant_params == exact.plant_params == in_order.plant_params == (0.4,)
    for bad, match in [([0.2, 0.3], "needs 1 values"), ([math.nan], "finite number"),
                       ({"bb": 0.4}, r"unknown \['bb'\], missing \['b'\]"),
                       (["abc"], "finite number")]:
        with pytest.raises(ModelError, match=match):
            fc.mpc_tracker(sys_, traj, [1, 1], [1], N=5, dt=0.2, params=bad, backend="vm")


@pytest.mark.parametrize("terminal", [[1, 2], np.full((4, 4), np.nan), -np.eye(4), "P"])
def test_mpc_refuses_a_bad_terminal_weight(course, terminal):
    sys_, traj = course
    with pytest.raises(ModelError, match="terminal must be"):
        fc.mpc_tracker(sys_, traj, Q, R, N=5, dt=0.1, terminal=terminal, backend="vm")


def test_an_mpc_run_that_used_its_fallback_warns(course):
    # three interior-point iterations cannot solve the first QPs from an offset start
    sys_, traj = course
    mpc = fc.mpc_tracker(sys_, traj, Q, R, N=20, dt=0.1, bounds=BOUNDS, iterations=3,
                         max_iterations=3)
    x0 = traj.states[:, 0] + [0.5, -0.5, 0.0, 0.3]
    with pytest.warns(fc.errors.ControllerFallbackWarning, match=r"fell back on") as record:
        res = simulate(sys_, mpc, x0, tf=3.0, dt=0.1, reference=traj)
    fails = int(res.memory[-2, -1])
    assert fails >= 1 and res.fallbacks == fails
    assert f"fell back on {fails} of 30 steps" in str(record[0].message)
    assert issubclass(fc.errors.ControllerFallbackWarning, RuntimeWarning)
    # a run whose every QP is solved says nothing
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        simulate(sys_, fc.mpc_tracker(sys_, traj, Q, R, N=20, dt=0.1, bounds=BOUNDS),
                 traj.states[:, 0], tf=3.0, dt=0.1, reference=traj)


# ---------------------------------------------------------------- simulate, plan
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


def test_a_plan_without_input_bounds_raises_no_numpy_warning(cart):
    model, _ = cart
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        traj = fc.plan(model.system, [0, 0], [1, 0], tf=4.0, N=20, params=model.params)
    assert traj.stats["status"] == "Solve_Succeeded"


# ---------------------------------------------------------------- compare, sweep, ROA
@pytest.mark.parametrize("kwargs, match", [
    (dict(trackers=["lqr"]), "needs at least one tracker, by name"),
    (dict(seeds=3), "seeds must be a sequence"),
    (dict(seeds=["a"]), "seeds must be a sequence"),
    (dict(timing_repeats=0), "timing_repeats must be an integer >= 1"),
])
def test_compare_refuses_malformed_arguments(course, lqr, kwargs, match):
    sys_, traj = course
    args = {"trackers": {"lqr": lqr}, **kwargs}
    with pytest.raises(ModelError, match=match):
        compare_trackers(sys_, traj, **args)


@pytest.mark.parametrize("values, match", [(["a", 2], "mixes words and numbers"),
                                           (["a", "b"], "take numbers here")])
def test_a_sweep_refuses_words_for_a_gain(values, match):
    with pytest.raises(InputError, match=match):
        sweep(fc.unicycle(), fc.PoseController().to_spec(), starts=[[-1, 0, 0]], tf=1.0,
              dt=0.01, params={"k1": values}, scheduler="sync")


def test_roa_refuses_no_boundary_samples():
    with pytest.raises(InputError, match="boundary_samples must be an integer >= 1"):
        estimate_roa_sampled(fc.PoseController(), fc.unicycle(),
                             {"x": (-1, 1), "y": (-1, 1), "theta": (-1, 1)}, 4,
                             tf=1.0, dt=0.1, boundary_samples=0)


# ---------------------------------------------------------------- C
def test_generate_c_needs_a_compiled_controller(tmp_path):
    with pytest.raises(CodegenError, match="needs a compiled controller"):
        generate_c("lqr", tmp_path, "x")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("kwargs, match", [(dict(n_random=-5), "n_random must be"),
                                           (dict(n_random="5"), "n_random must be"),
                                           (dict(flags="-O2"), "flags must be a sequence")])
def test_verify_c_refuses_malformed_options(tmp_path, kwargs, match):
    generate_c(fc.PoseController(), tmp_path, "pose")
    with pytest.raises(CodegenError, match=match):
        verify_c(tmp_path, "pose", **kwargs)



@pytest.mark.parametrize("workers", [0, -1, 1.5, True])
def test_a_sweep_refuses_a_bad_worker_count(workers):
    with pytest.raises(InputError, match="workers must be an integer >= 1"):
        sweep(fc.unicycle(), fc.PoseController().to_spec(), starts=[[-1, 0, 0]], tf=1.0,
              dt=0.01, workers=workers)


def test_parameter_values_must_keep_their_declared_sign(cart):
    # b is declared positive: load_model refused b = -1 already; plan and simulate now too
    model, traj = cart
    with pytest.raises(ModelError, match=r"params\['b'\] = -1.0 contradicts the declaration "
                                         "positive"):
        simulate(model.system, None, [0, 0], tf=1.0, dt=0.1, reference=traj,
                 params={"b": -1.0}, outputs=["p"])
    with pytest.raises(ModelError, match="contradicts the declaration positive"):
        fc.plan(model.system, [0, 0], [1, 0], tf=4.0, N=20, params={"b": 0.0})


def test_weights_and_sample_times_refuse_text(course, lqr):
    sys_, traj = course
    with pytest.raises(ModelError, match="Q must be numbers"):
        fc.lqr_tracker(sys_, traj, "10", R, dt=0.1)
    for times, match in [(["a"], "sample times in seconds"), ([math.nan], "finite sample"),
                         ([0.5], "at least two equally spaced")]:
        with pytest.raises(InputError, match=match):
            lqr.reference_rows(None, times)
    assert lqr.reference_rows(None, [0.0]).shape[0] == 1    # the design grid's first sample
