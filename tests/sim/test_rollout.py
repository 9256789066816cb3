"""The compiled closed-loop rollout behind simulate: against the course's loop written in
Python, both backends on a long run, and the library cached on disk.
"""

from __future__ import annotations

import numpy as np
import pytest

import flatctl.symbolic as models
from flatctl import laws
from flatctl._c import cache_dir, find_compiler
from flatctl.compile import KinematicTracker, PoseController
from flatctl.sim import clear_rollout_cache, compiled_rollout, simulate

from _support import unicycle_rk4_step

#: The compiled rollout and the Python loop evaluate the same CasADi controller and the
#: same RK4 formula; only the order of a few floating-point operations differs, so over a
#: few hundred steps of O(1) states they agree to a few ulps. 1e-12 leaves a margin.
LOOP_TOLERANCE = 1e-12
POSE_GAINS = {"k1": 1.0, "k2": 1.0, "k3": 1.0, "v_max": 0.5, "omega_max": 1.0,
              "rho_eps": laws.POSE_RHO_EPS}
GOAL = np.array([1.0, -2.0, 0.7])
BACKENDS = ["vm", pytest.param("c", marks=pytest.mark.skipif(
    find_compiler() is None, reason="no C compiler: the shared-library backend is untested"))]


@pytest.fixture(scope="module")
def pose():
    return PoseController(**POSE_GAINS, goal=tuple(GOAL))


@pytest.fixture(scope="module")
def kinematic():
    return KinematicTracker(kp=2.0, kd=2.0, v_min=1e-3)


def wave(t):
    """A smooth reference (x_d, y_d, xd_d, yd_d, xdd_d, ydd_d): x = t/2, y = sin(t/2)."""
    t = np.asarray(t, dtype=float)
    return np.array([0.5 * t, np.sin(0.5 * t), 0.5 + 0 * t, 0.5 * np.cos(0.5 * t), 0 * t,
                     -0.25 * np.sin(0.5 * t)])


def python_loop(ctrl, x0, n, dt, refs, noise, m0=()):
    """The course's loop: u_k from x_k through the controller's CasADi function, plus
    noise, held over dt, one RK4 step."""
    x, m, xs, us = np.array(x0, dtype=float), np.array(m0, dtype=float), [x0], []
    for k in range(n):
        if ctrl.law.memory:
            u, m = (np.asarray(v).ravel() for v in ctrl.function(x, refs[k], m, dt))
        else:
            u = np.asarray(ctrl.function(x, refs[k])).ravel()
        us.append(u)
        x = unicycle_rk4_step(x, u + noise[k], dt)
        xs.append(x)
    return np.array(xs), np.array(us)


@pytest.mark.parametrize("backend", BACKENDS)
def test_pose_rollout_equals_the_python_loop(pose, backend):
    n, dt, std = 300, 0.01, 0.1
    res = simulate(models.unicycle(), pose, [3.0, 1.0, -2.0], tf=n * dt, dt=dt,
                   noise_std=std, seed=7, backend=backend)
    noise = std * np.random.default_rng(7).standard_normal((n, 2))
    xs, us = python_loop(pose, [3.0, 1.0, -2.0], n, dt, [GOAL] * n, noise)
    assert res.backend == backend and res.steps == n
    # python-control's layout: one column per time point; the loop's lists are time-major
    assert np.max(np.abs(res.states - xs.T)) < LOOP_TOLERANCE
    assert np.max(np.abs(res.inputs[:, :-1] - us.T)) < LOOP_TOLERANCE
    assert np.max(np.abs(res.applied[:, :-1] - (us + noise).T)) < LOOP_TOLERANCE
    # the last column repeats the last held input
    assert np.array_equal(res.inputs[:, -1], res.inputs[:, -2])
    assert np.array_equal(res.applied[:, -1], res.applied[:, -2])


@pytest.mark.parametrize("backend", BACKENDS)
def test_stateful_rollout_equals_the_python_loop(kinematic, backend):
    n, dt = 250, 0.02
    times = np.arange(n + 1) * dt
    res = simulate(models.unicycle(), kinematic, [0.1, -0.1, 0.9], tf=n * dt, dt=dt,
                   reference=wave, noise_std=[0.05, 0.02], seed=3, backend=backend)
    noise = np.random.default_rng(3).standard_normal((n, 2)) * [0.05, 0.02]
    v0 = laws.initial_speed(wave(0.0))
    xs, us = python_loop(kinematic, [0.1, -0.1, 0.9], n, dt, wave(times).T, noise, [v0])
    assert res.memory[0, 0] == pytest.approx(v0)
    assert np.max(np.abs(res.states - xs.T)) < LOOP_TOLERANCE
    assert np.max(np.abs(res.inputs[:, :-1] - us.T)) < LOOP_TOLERANCE
    assert np.allclose(res.memory[0, 1:], res.inputs[0, :-1], rtol=0, atol=0)  # v = v_next


def test_both_backends_agree_on_a_long_run(pose):
    if find_compiler() is None:
        pytest.skip("no C compiler: only the VM backend exists here")
    runs = [simulate(models.unicycle(), pose, [-4.0, 3.0, 2.0], tf=60.0, dt=0.01, backend=b)
            for b in ("c", "vm")]
    # Equal on x86-64 (no FMA contraction at -O2); a compiler that fuses multiply-adds
    # changes the last bits, which the converging loop damps out.
    assert np.allclose(runs[0].states, runs[1].states, rtol=0, atol=1e-9)
    assert np.allclose(runs[0].V, runs[1].V, rtol=0, atol=1e-9)


def test_library_cache_directory(pose, tmp_path, monkeypatch):
    if find_compiler() is None:
        pytest.skip("no C compiler: nothing is built")
    monkeypatch.setenv("FLATCTL_CACHE_DIR", str(tmp_path))
    assert cache_dir() == tmp_path
    first = compiled_rollout(models.unicycle(), pose, 0.0125, (), "c")
    assert tmp_path in first.library.parents and first.library.exists()
    stamp = first.library.stat().st_mtime_ns
    clear_rollout_cache()
    again = compiled_rollout(models.unicycle(), pose, 0.0125, (), "c")
    assert again is not first and again.library == first.library
    assert again.library.stat().st_mtime_ns == stamp  # reused, not rebuilt
    assert compiled_rollout(models.unicycle(), pose, 0.0125, (), "c") is again
