"""The input check of the call paths (flatctl.compile._buffers): complex, text, object and
bool arrays are refused on every controller entry point (``__call__``, ``batch``,
``step``, ``reset``) with an InputError naming the dtype -- never cast (numpy would drop
the imaginary part, parse the text, turn True into 1); ints, float32, strided and
big-endian float arrays give the float64 results.
"""

from __future__ import annotations

import numpy as np
import pytest

from flatctl.compile import FlatTracker, KinematicTracker, PoseController
from flatctl.errors import InputError

X3 = np.array([-1.0, 0.5, 0.2])
REF = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
BAD_ARRAYS = {
    "complex128": lambda a: a.astype(complex) + 1e-3j,
    "<U32": lambda a: a.astype(str),
    "object": lambda a: a.astype(object),
    "bool": lambda a: a != 0,
}


@pytest.fixture(scope="module")
def default_pose():
    return PoseController()


@pytest.fixture(scope="module")
def trk():
    return FlatTracker(kp=2.0, kd=2.0)


@pytest.mark.parametrize("dtype", sorted(BAD_ARRAYS))
def test_bad_dtypes_are_refused_on_every_entry_point(default_pose, trk, dtype):
    bad = BAD_ARRAYS[dtype]
    want = rf"expected real numbers; got an array of dtype {dtype}"
    kin = KinematicTracker(kp=2.0, kd=2.0)
    calls = [lambda: default_pose(bad(X3)), lambda: default_pose(X3, bad(np.zeros(3))),
             lambda: default_pose.batch(bad(np.tile(X3, (4, 1)))),
             lambda: default_pose.batch(np.tile(X3, (4, 1)), bad(np.zeros(3))),
             lambda: trk(bad(np.array([0.0, 0.0, 1.0, 0.0])), REF),
             lambda: trk.batch(np.zeros((2, 4)), bad(np.tile(REF, (2, 1)))),
             lambda: kin.step(bad(X3), REF, 0.1), lambda: kin.step(X3, bad(REF), 0.1),
             lambda: kin.reset(bad(np.array([0.5])))]
    for call in calls:
        with pytest.raises(InputError, match=want):
            call()


def test_a_list_holding_a_bool_is_refused_not_read_as_one(default_pose):
    with pytest.raises(InputError, match="got a bool"):
        default_pose([True, 0.5, 0.2])
    with pytest.raises(InputError, match="got a bool"):
        default_pose.batch([[0.0, 0.5, 0.2], [1.0, False, 0.2]])


@pytest.mark.parametrize("make", [
    lambda a: a.astype(np.int64) if np.all(a == a.round()) else a.astype(np.float32),
    lambda a: a.astype(np.float32),
    lambda a: np.repeat(a, 2)[::2],                    # strided
    lambda a: a.astype(">f8"),                        # big-endian
])
def test_other_real_arrays_give_the_float64_results(default_pose, make):
    x = np.array([-1.0, 2.0, 0.0])
    want = default_pose(np.asarray(make(x), dtype=np.float64))
    np.testing.assert_array_equal(default_pose(make(x)), want)
    np.testing.assert_array_equal(default_pose.batch(make(x)[None, :]), want[None, :])


def test_the_fast_path_copies_a_float64_vector_as_is(default_pose):
    x = np.array([0.3, -0.2, 0.1])
    np.testing.assert_array_equal(default_pose(x), default_pose(list(x)))
    with pytest.raises(InputError, match=r"shape \(3,\)"):
        default_pose(np.zeros((3, 1)))
