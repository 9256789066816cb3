"""The error dynamics (3.5) of the tracking law (3.4) as a ``control.StateSpace``: the
companion chain of each output.
"""

from __future__ import annotations

import numpy as np

from flatctl.flat import error_dynamics


def test_error_dynamics_matrices_are_the_companion_chain():
    sys = error_dynamics([(2.0, 3.0), (6.0, 11.0, 6.0)], name="tracker")
    A = np.zeros((5, 5))
    A[0, 1] = 1.0
    A[1, :2] = [-2.0, -3.0]
    A[2, 3] = A[3, 4] = 1.0
    A[4, 2:] = [-6.0, -11.0, -6.0]
    B = np.zeros((5, 2))
    B[1, 0] = B[4, 1] = 1.0
    C = np.zeros((2, 5))
    C[0, 0] = C[1, 2] = 1.0
    np.testing.assert_array_equal(sys.A, A)
    np.testing.assert_array_equal(sys.B, B)
    np.testing.assert_array_equal(sys.C, C)
    np.testing.assert_array_equal(sys.D, np.zeros((2, 2)))
    assert sys.name == "tracker"
    single = error_dynamics((4.0,))
    assert single.A.tolist() == [[-4.0]] and single.state_labels == ["e0"]
