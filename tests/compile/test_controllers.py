"""The course's compiled controllers (PoseController, FlatTracker, KinematicTracker): the
Python API, agreement with the symbolic law and its closed form, closed loops, saturation
and limits, steps and their errors, constructor arguments refused when the controller is
built, errors that name the entry.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import flatctl.compile as fcomp
from flatctl import laws
from flatctl.compile import FlatTracker, KinematicTracker, PoseController
from flatctl.errors import InputError, ModelError, PoleError
from flatctl.laws import FeedbackLaw
from flatctl.symbolic import np_wrap_angle as wrap

from _support import pose_command, rk4_step, tracker_command, unicycle_rhs

#: Compiled law vs the same law through sympy.lambdify/numpy or vs its numpy closed form
#: (tests/_support.py): different operation order, same libm-quality functions;
#: observed ~1e-15 (the tracker's closed form: <= 5e-14 relative where omega divides by
#: the floored v = 1e-4).
AGREE = {"rtol": 1e-12, "atol": 1e-12}
#: Closed loop: the pose controller stops turning inside rho_eps = 1e-4 m; heading to 1e-6.
RHO_DONE, HEADING_DONE = 1.5e-4, 1e-6


@pytest.fixture(scope="module")
def pose():
    return PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0, goal=(0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def trk():
    return FlatTracker(kp=(2.0, 2.0), kd=(2.0, 2.0), v_min=1e-4)


def pose_rows(n, seed=0):
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(-4, 4, n), rng.uniform(-4, 4, n),
                         rng.uniform(-7, 7, n)])
    G = np.column_stack([rng.uniform(-2, 2, n), rng.uniform(-2, 2, n),
                         rng.uniform(-3.2, 3.2, n)])
    return X, G


def tracker_rows(n, seed=0):
    rng = np.random.default_rng(seed)
    return rng.uniform(-3, 3, (n, 4)), rng.uniform(-2, 2, (n, 6))


def test_the_calls_of_the_issue(pose, trk):
    u = pose(np.array([-1.0, -1.0, 0.0]))
    assert u.shape == (2,) and u.dtype == float
    # rho = sqrt(2), alpha = delta = pi/4, nothing clipped: v = k1 rho cos(alpha) = k1,
    # omega = k2 alpha + k1 sin(alpha) cos(alpha) / alpha (alpha + k3 delta)
    #       = k2 pi/4 + k1 (1 + k3) / 2
    np.testing.assert_allclose(u, [0.4, 0.8 * math.pi / 4 + 0.4 * 0.5 * 1.8], **AGREE)
    states, _ = pose_rows(7)
    U = pose.batch(states)
    assert U.shape == (7, 2)
    np.testing.assert_allclose(U, pose_command(states, pose.goal, **pose.params), **AGREE)
    a_w = trk(np.array([0.0, 0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]))
    np.testing.assert_array_equal(a_w, [0.0, 0.0])
    X, R = tracker_rows(5)
    A = trk.batch(X, R)
    assert A.shape == (5, 2)
    np.testing.assert_allclose(A, tracker_command(X, R, **trk.params), **AGREE)
    assert FlatTracker.from_poles([-1, -2]).params["kp_x"] == 2.0


def test_pose_matches_the_symbolic_law_single_and_batch(pose):
    X, G = pose_rows(2000)
    ref = fcomp.reference_function(pose.law, pose.params)(X, G)
    np.testing.assert_allclose(pose.batch(X, G), ref, **AGREE)
    single = np.array([pose(x, goal=g) for x, g in zip(X[:300], G[:300])])
    np.testing.assert_allclose(single, ref[:300], **AGREE)
    at_origin = fcomp.reference_function(pose.law, pose.params)(X, np.zeros((2000, 3)))
    np.testing.assert_allclose(pose.batch(X), at_origin, **AGREE)
    np.testing.assert_allclose(pose.batch(X, np.zeros(3)), at_origin, **AGREE)


def test_the_vm_backend_gives_the_same_numbers(pose):
    vm = PoseController(**pose.params, backend="vm")
    assert vm.backend == "vm"
    X, G = pose_rows(500, seed=3)
    np.testing.assert_allclose(vm.batch(X, G), pose.batch(X, G), rtol=0, atol=1e-15)
    np.testing.assert_allclose(vm(X[0], goal=G[0]), pose(X[0], goal=G[0]), rtol=0, atol=1e-15)


def test_a_goal_per_call_does_not_stick(pose):
    x = np.array([1.0, 2.0, 0.3])
    before = pose(x)
    other = pose(x, goal=(1.0, 2.0, 1.0))
    np.testing.assert_allclose(other, [0.0, pose.params["k2"] * 0.7], rtol=1e-12)
    np.testing.assert_array_equal(pose(x), before)
    assert pose.goal == (0.0, 0.0, 0.0)


@pytest.mark.parametrize("saturation", ["clip", "scale"])
def test_saturation_limits_and_curvature(saturation):
    c = PoseController(k1=2.0, k2=3.0, k3=1.0, v_max=0.5, omega_max=0.7, saturation=saturation)
    free = PoseController(k1=2.0, k2=3.0, k3=1.0, v_max=1e9, omega_max=1e9)
    X, _ = pose_rows(3000, seed=5)
    U, F = c.batch(X), free.batch(X)
    assert np.all(np.abs(U[:, 0]) <= 0.5) and np.all(np.abs(U[:, 1]) <= 0.7 + 1e-15)
    if saturation == "scale":
        s = np.maximum(1, np.maximum(np.abs(F[:, 0]) / 0.5, np.abs(F[:, 1]) / 0.7))
        np.testing.assert_allclose(U, F / s[:, None], rtol=1e-12, atol=1e-15)
    else:
        np.testing.assert_allclose(U, np.clip(F, [-0.5, -0.7], [0.5, 0.7]), rtol=1e-12)


def rk4_pose(c, x0, goal, t_end=70.0, dt=0.02):
    """The unicycle under continuous-time feedback c (evaluated at every RK4 stage)."""
    x = np.array(x0, float)
    for _ in range(int(t_end / dt)):
        x = rk4_step(lambda s: unicycle_rhs(s, c(s, goal=goal)), x, dt)
    return x


@pytest.mark.parametrize("saturation", ["clip", "scale"])
@pytest.mark.parametrize("x0, goal", [
    ((-1.0, -1.0, 0.0), (0.0, 0.0, 0.0)),
    ((0.0, 0.0, 2.0), (0.0, 0.0, 0.0)),            # at the goal position, wrong heading
    ((1.0, 2.0, 1.0), (1.0, 2.0, 1.0 + math.pi)),  # at the goal position, heading off by pi
    ((3.0, -2.0, 1.0), (0.5, 0.5, math.pi / 2)),
    ((2.0, 0.0, 0.0), (0.0, 0.0, 0.0)),            # alpha = pi: facing away
    ((0.0, 1.0, math.pi / 2), (0.0, 0.0, 0.0)),    # beside the goal, parallel to it
])
def test_pose_reaches_the_goal_pose_heading_included(saturation, x0, goal):
    c = PoseController(saturation=saturation)
    x = rk4_pose(c, x0, np.array(goal))
    assert math.hypot(x[0] - goal[0], x[1] - goal[1]) < RHO_DONE
    assert abs(wrap(x[2] - goal[2])) < HEADING_DONE


def test_kinematic_tracker_follows_a_circle():
    trk = KinematicTracker.from_poles([-2, -2])
    dt, radius, rate = 0.01, 2.0, 0.5

    def ref(t):
        c, s = math.cos(rate * t), math.sin(rate * t)
        return np.array([radius * c, radius * s, -radius * rate * s, radius * rate * c,
                         -radius * rate**2 * c, -radius * rate**2 * s])

    x = np.array([2.3, -0.2, math.pi / 2 + 0.2])
    for k in range(1500):
        v, w = trk.step(x, ref(k * dt), dt)
        x = x + dt * np.array([v * math.cos(x[2]), v * math.sin(x[2]), w])
    r = ref(1500 * dt)
    assert math.hypot(x[0] - r[0], x[1] - r[1]) < 1e-2
    assert trk.v == pytest.approx(radius * rate, rel=1e-2)


def test_tracker_matches_the_symbolic_law(trk):
    X, R = tracker_rows(2000)
    X[:40, 2] = [0.0, -0.0, 1e-9, -1e-9, 1e-4, -1e-4, -0.3] * 5 + [0.0] * 5
    ref = fcomp.reference_function(trk.law, trk.params)(X, R)
    np.testing.assert_allclose(trk.batch(X, R), ref, **AGREE)
    np.testing.assert_allclose([trk(x, r) for x, r in zip(X[:200], R[:200])], ref[:200], **AGREE)


def test_step_carries_v_and_starts_at_the_reference_speed():
    trk = KinematicTracker(kp=2.0, kd=2.0, v_min=1e-4)
    kin = fcomp.reference_function(trk.law, trk.params)
    x, ref, dt = np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.0, 3.0, 4.0, 0.5, -0.5]), 0.05
    assert trk.v is None
    u = trk.step(x, ref, dt)
    want_u, want_v = kin(x[None], ref[None], np.array([[5.0]]), np.array([dt]))
    np.testing.assert_allclose(u, want_u[0], **AGREE)
    assert trk.v == pytest.approx(want_v[0, 0], rel=1e-12) and u[0] == trk.v
    u2 = trk.step(x, ref, dt)                          # now from the carried v
    want_u2, _ = kin(x[None], ref[None], want_v, np.array([dt]))
    np.testing.assert_allclose(u2, want_u2[0], **AGREE)
    trk.reset(-0.3)
    assert trk.v == -0.3
    trk.reset()
    assert trk.v is None
    back = KinematicTracker(kp=2.0, kd=2.0, direction=-1)
    back.step(x, ref, dt)
    _, v_back = kin(x[None], ref[None], np.array([[-5.0]]), np.array([dt]))
    assert back.v == pytest.approx(v_back[0, 0], rel=1e-12)


def test_step_errors_stop_and_zero_the_carried_speed(trk):
    """The documented rule after an error: no command (generated C sends u = 0) and the
    carried v -- the commanded speed -- becomes 0, so the next good step starts from the
    speed actually commanded, not from the old one."""
    trk = trk.kinematic
    x, ref = np.zeros(3), np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    for dt in (0.0, -0.01, math.nan, math.inf, "0.1"):
        trk.reset(0.7)
        with pytest.raises(ValueError, match="dt must be a finite number > 0"):
            trk.step(x, ref, dt)
        assert trk.v == 0.0
    trk.reset(0.7)
    with pytest.raises(ValueError, match=r"ref\[3\] \(yd_d\) is nan"):
        trk.step(x, np.array([0.0, 0.0, 1.0, math.nan, 0.0, 0.0]), 0.1)
    assert trk.v == 0.0
    kin = fcomp.reference_function(trk.law, trk.params)
    u = trk.step(x, ref, 0.1)                      # restarts from v = 0, not from 0.7
    want, _ = kin(x[None], ref[None], np.array([[0.0]]), np.array([0.1]))
    np.testing.assert_allclose(u, want[0], **AGREE)
    trk.reset()
    with pytest.raises(ValueError):                # before any memory: 0 as well
        trk.step(x, ref, math.nan)
    assert trk.v == 0.0
    trk.reset()


def test_step_errors_keep_memory_the_law_does_not_command():
    x, s, k, dt = sp.symbols("x s k dt", real=True)
    integral = FeedbackLaw("pi", (x,), (), (k,), ("u",), (-k * (x + s),), memory=(s,),
                           memory_next=(s + x * dt,), step=dt)
    c = fcomp.compile_law(integral, {"k": 1.0})
    c.reset(0.25)
    with pytest.raises(ValueError, match="nan"):
        c.step(np.array([math.nan]), None, 0.1)
    assert c.memory.tolist() == [0.25]


def test_from_poles_per_axis_and_errors():
    t = FlatTracker.from_poles([[-1, -2], [-3, -3]], v_min=1e-3)
    assert (t.params["kp_x"], t.params["kd_x"], t.params["kp_y"], t.params["kd_y"]) == \
        (2.0, 3.0, 9.0, 6.0)
    assert t.params["v_min"] == 1e-3
    t = FlatTracker.from_poles([-1 + 1j, -1 - 1j])
    assert t.params["kp_y"] == 2.0 and t.params["kd_y"] == 2.0
    with pytest.raises(PoleError):
        FlatTracker.from_poles([1, -2])
    with pytest.raises(PoleError):
        FlatTracker.from_poles([-1, -2, -3])


def test_tracker_saturation_options():
    t = FlatTracker(kp=4.0, kd=4.0, a_max=0.5, omega_max=0.8)
    assert t.law.parameter_names[-3:] == ("a_max", "omega_max", "v_max")
    X, R = tracker_rows(500, seed=9)
    U = t.batch(X, R)
    assert np.all(np.abs(U[:, 0]) <= 0.5) and np.all(np.abs(U[:, 1]) <= 0.8)
    # v_max (default 1 m/s): a never drives |v| further beyond it
    assert np.all(U[X[:, 2] >= 1.0, 0] <= 0) and np.all(U[X[:, 2] <= -1.0, 0] >= 0)
    np.testing.assert_allclose(U, tracker_command(X, R, **t.params), **AGREE)


def test_tracker_limits_are_on_by_default_and_none_turns_them_off():
    safe = FlatTracker(kp=2.0, kd=2.0)
    assert (safe.params["v_max"], safe.params["omega_max"]) == (laws.TRACKER_V_MAX,
                                                                laws.TRACKER_OMEGA_MAX)
    rest = np.array([0.0, 0.0, 0.0, 0.0])
    ref = np.array([0.0, 1.0, 0.0, 0.0, 0.0, 0.0])      # 1 m to the left, at rest
    assert safe(rest, ref)[1] == laws.TRACKER_OMEGA_MAX
    free = FlatTracker(kp=2.0, kd=2.0, v_max=None, omega_max=None)
    assert "v_max" not in free.params and "omega_max" not in free.params
    assert free(rest, ref)[1] == pytest.approx(2.0 / 1e-4)  # w2 / v_min: 20 000 rad/s
    kin = safe.kinematic
    kin.reset(0.95)
    v, _ = kin.step(np.zeros(3), np.array([0.0, 0.0, 5.0, 0.0, 50.0, 0.0]), 0.1)
    assert v == laws.TRACKER_V_MAX and kin.v == laws.TRACKER_V_MAX
    with pytest.raises(ModelError, match="omega_max must be a finite number > 0"):
        FlatTracker(kp=2.0, kd=2.0, omega_max=-1.0)


@pytest.mark.parametrize("i, name", [(0, "x"), (1, "y"), (2, "theta")])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_state_is_named(pose, i, name, bad):
    x = np.array([0.5, -0.5, 0.1])
    x[i] = bad
    with pytest.raises(ValueError, match=rf"state\[{i}\] \({name}\) is {bad}"):
        pose(x)


def test_non_finite_goal_reference_and_batches_are_named(pose, trk):
    with pytest.raises(ValueError, match=r"goal\[1\] \(y_g\) is inf"):
        pose(np.zeros(3), goal=np.array([0.0, math.inf, 0.0]))
    X, G = pose_rows(50)
    X[17, 2] = math.nan
    with pytest.raises(ValueError, match=r"states\[17, 2\] \(theta\) is nan"):
        pose.batch(X)
    X[17, 2] = 0.0
    G[30, 0] = -math.inf
    with pytest.raises(ValueError, match=r"goals\[30, 0\] \(x_g\) is -inf"):
        pose.batch(X, G)
    with pytest.raises(ValueError, match=r"goals\[2\] \(theta_g\) is nan"):
        pose.batch(X, np.array([0.0, 0.0, math.nan]))
    with pytest.raises(ValueError, match=r"ref\[5\] \(ydd_d\) is nan"):
        trk(np.zeros(4), np.array([0, 0, 0, 0, 0, math.nan]))
    vm = PoseController(backend="vm")
    with pytest.raises(ValueError, match=r"states\[3, 1\] \(y\) is nan"):
        vm.batch(np.array([[0, 0, 0]] * 3 + [[0, math.nan, 0]], float))


@pytest.mark.parametrize("call, words", [
    (lambda p, t: p(np.zeros(2)), r"state must have shape \(3,\).*got shape \(2,\)"),
    (lambda p, t: p(np.zeros((1, 3))), r"got shape \(1, 3\)"),
    (lambda p, t: p([0.0, 1.0]), r"state must have shape \(3,\)"),
    (lambda p, t: p(np.zeros(3), goal=np.zeros(4)), r"goal must have shape \(3,\)"),
    (lambda p, t: p.batch(np.zeros(3)), r"states must have shape \(N, 3\).*got shape \(3,\)"),
    (lambda p, t: p.batch(np.zeros((4, 3)), np.zeros((5, 3))),
     r"goals must have shape \(4, 3\).*got shape \(5, 3\)"),
    (lambda p, t: t(np.zeros(3), np.zeros(6)), r"state must have shape \(4,\)"),
    (lambda p, t: t.batch(np.zeros((2, 4)), np.zeros((2, 5))), r"refs must have shape"),
    (lambda p, t: t.kinematic.step(np.zeros(4), np.zeros(6), 0.1),
     r"state must have shape \(3,\)"),
])
def test_wrong_shapes_name_expected_and_received(pose, trk, call, words):
    with pytest.raises(ValueError, match=words):
        call(pose, trk)


def test_lists_are_accepted_and_empty_batches_work(pose):
    np.testing.assert_array_equal(pose([1.0, 2.0, 3.0]), pose(np.array([1.0, 2.0, 3.0])))
    assert pose.batch(np.zeros((0, 3))).shape == (0, 2)


@pytest.mark.parametrize("kw, words", [
    ({"k1": 0.0}, "'k1'.*> 0"), ({"v_max": math.nan}, "'v_max'"), ({"k2": "fast"}, "number"),
    ({"saturation": "soft"}, "saturation"), ({"backend": "gpu"}, "backend"),
])
def test_bad_pose_parameters(kw, words):
    with pytest.raises(ModelError, match=words):
        PoseController(**kw)


@pytest.mark.parametrize("kw", [{"kp": 0.0, "kd": 1.0}, {"kp": (1, 2, 3), "kd": 1.0},
                                {"kp": 1.0, "kd": -1.0}, {"kp": 1.0, "kd": 1.0, "v_min": 0},
                                {"kp": 1.0, "kd": 1.0, "direction": 2}])
def test_bad_tracker_parameters(kw):
    with pytest.raises(ModelError):
        FlatTracker(**kw)


@pytest.mark.parametrize("goal, words", [
    ((math.nan, 0.0, 0.0), r"goal\[0\] \(x_g\) is nan"),
    ((0.0, math.inf, 0.0), r"goal\[1\] \(y_g\) is inf"),
    ((0.0, 0.0, -math.inf), r"goal\[2\] \(theta_g\) is -inf"),
    ((True, 0.0, 0.0), r"got a bool"),
    ((0.0, "1", 0.0), r"dtype <U"),
    ((1j, 0.0, 0.0), r"dtype complex"),
])
def test_a_bad_goal_is_refused_when_the_controller_is_built(goal, words):
    with pytest.raises(InputError, match=words):
        PoseController(goal=goal)


@pytest.mark.parametrize("kw", [{"k1": math.nan}, {"k2": math.inf}, {"v_max": -math.inf},
                                {"omega_max": True}, {"rho_eps": math.nan}, {"k3": "0.8"},
                                {"k1": 1j}, {"k2": np.bool_(True)}])
def test_bad_pose_parameters_are_refused(kw):
    with pytest.raises(ModelError, match=repr(next(iter(kw))).replace("'", "'")):
        PoseController(**kw)


@pytest.mark.parametrize("kw", [
    {"v_min": True}, {"v_min": math.nan}, {"v_min": math.inf}, {"v_min": "1e-4"},
    {"a_max": math.nan}, {"a_max": True}, {"omega_max": math.inf}, {"v_max": math.nan},
    {"kp": math.nan}, {"kp": (2.0, math.inf)}, {"kd": (True, 1.0)}, {"kp": "2"},
    {"kd": [1.0, [2.0]]},
])
@pytest.mark.parametrize("cls", [FlatTracker, KinematicTracker])
def test_bad_tracker_options_are_refused(cls, kw):
    options = {"kp": 2.0, "kd": 2.0, **kw}
    with pytest.raises(ModelError, match=next(iter(kw))):
        cls(**options)


def test_numpy_scalars_are_numbers():
    t = FlatTracker(kp=np.int64(2), kd=np.float32(2.0), v_min=np.float32(1e-3),
                    a_max=np.float64(0.5), omega_max=np.int32(2))
    assert t.params["v_min"] == pytest.approx(1e-3) and t.params["a_max"] == 0.5
    assert t.params["kp_x"] == 2.0 and t.params["omega_max"] == 2.0
