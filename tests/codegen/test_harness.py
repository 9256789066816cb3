"""flatctl.codegen.build_c: generated C built on this machine and run on rows from Python."""

from __future__ import annotations

import numpy as np
import pytest

from flatctl.codegen import build_c, find_compiler

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc)")


@needs_cc
def test_build_c_runs_the_entry_points_from_python(kit):
    directory, made = kit
    with build_c(directory, "trk_f") as built:
        assert built.precision.name == "float"
        X = np.array([[0.0, 0.0, 0.0]])
        ref = np.array([[0.0, 0.0, 0.5, 0.0, 0.0, 0.0]])
        M, rc = built.start("trk_f_step", ref, [1])
        assert rc.tolist() == [0] and M.tolist() == [[0.5]]
        U, MN, rc = built.run("trk_f_step", X, ref, M, [0.1])
        want = made["trk_f"].kinematic
        want.reset(0.5)
        np.testing.assert_allclose(U[0], want.step(X[0], ref[0], 0.1), rtol=1e-6, atol=1e-7)
        assert rc.tolist() == [0] and MN[0, 0] == pytest.approx(want.v, rel=1e-6)
