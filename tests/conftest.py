"""Shared fixtures for the tests: the seed's systems, small ones of our own, and the
expensive objects several rooms use (the course's reference, generated C).

The tests mirror the package: ``tests/<room>/test_<module>.py`` for a module's units,
``tests/e2e/`` for whole flows (each once), ``tests/test_package.py`` for the package's
shape. Every folder is a package (``__init__.py``), so equal basenames in two rooms
(``cli/test_simulate.py``, ``sim/test_simulate.py``) do not clash.

Shared plain helpers (reference integrators and laws, model texts, paths, the CLI runner)
live in ``_support.py`` next to this file; this directory is put on ``sys.path`` here so
that ``from _support import ...`` works from every subfolder, whatever pytest's import mode.
Session fixtures here are built once per test process (each xdist worker) and only read.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

import pytest
import sympy as sp

import flatctl as fc

_TESTS = str(Path(__file__).resolve().parent)
if _TESTS not in sys.path:
    sys.path.insert(0, _TESTS)

# One BLAS thread per test process: the suite already runs one process per core
# (pytest-xdist), and the tests' linear algebra is on matrices of a few rows, where
# OpenBLAS's extra threads only spin against the other workers (a 2x2 ``expm`` loop ran
# 4x slower with them on a busy 2-core machine). Set before the workers (and the
# notebooks' kernels, and any child process) start, so they inherit it; the controlling
# process has loaded numpy already and runs no test under xdist.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


@pytest.fixture(scope="session")
def polar():
    """The polar unicycle (3.9) with gains k1, k2, k3 > 0 (derived once per session)."""
    return fc.pose_system()


@pytest.fixture(scope="session")
def pose_seed(polar):
    """(system, V (3.10), law (3.11)) of Example 3.2.1."""
    return polar, fc.pose_lyapunov(polar), fc.pose_law(polar)


@pytest.fixture(scope="session")
def eu():
    """The extended unicycle (3.6): states (x, y, v, theta), inputs (a, omega)."""
    return fc.extended_unicycle()


@pytest.fixture
def linear_definite():
    """x' = -x + y, y' = -x - y with V = (x^2 + y^2)/2: V-dot = -x^2 - y^2."""
    x, y = sp.symbols("x y")
    return fc.System.create("spiral", ["x", "y"], [], {"x": -x + y, "y": -x - y})


@pytest.fixture
def mass_spring_damper():
    """x' = v, v' = -k x - c v + u (k, c > 0); with u = 0 V-dot = -c v^2 needs LaSalle."""
    x, v, u, k, c = sp.symbols("x v u k c")
    return fc.System.create("mass-spring-damper", ["x", "v"], ["u"],
                            {"x": v, "v": -k * x - c * v + u}, ["k", "c"],
                            positive=["k", "c"])


@pytest.fixture(scope="session")
def course():
    """The course's planned reference x_d(t), u_d(t) (``fc.course_reference()``)."""
    return fc.course_reference()


@pytest.fixture(scope="session")
def generated(tmp_path_factory):
    """Three controllers' C written once: (directory, {name: controller}); tests only read
    the folder (a test that edits a file copies it first)."""
    from flatctl.codegen import generate_c

    out = tmp_path_factory.mktemp("c")
    made = {"pose_controller": fc.PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5,
                                                 omega_max=1.0),
            "pose_scaled": fc.PoseController(k1=1.0, k2=2.0, k3=0.5, v_max=0.3,
                                             omega_max=0.6, saturation="scale"),
            "tracker": fc.FlatTracker(kp=(2.0, 3.0), kd=(2.5, 2.0), v_min=1e-4)}
    for name, c in made.items():
        generate_c(c, out, name=name)
    return out, made


#: The precisions of the embedded kit (``kit``).
PRECISIONS = ("double", "float")


@pytest.fixture(scope="session")
def kit(tmp_path_factory):
    """Pose and tracker in both precisions in one folder, with the build kit: (directory,
    {name: controller}), names ``pose_d``, ``pose_f``, ``trk_d``, ``trk_f``."""
    from flatctl.codegen import generate_c

    out = tmp_path_factory.mktemp("embedded")
    made = {}
    for prec in PRECISIONS:
        for base, c in (("pose", fc.PoseController()),
                        ("trk", fc.FlatTracker(kp=2.0, kd=2.0, a_max=1.0, omega_max=2.0))):
            name = f"{base}_{prec[0]}"
            generate_c(c, out, name, precision=prec)
            made[name] = c
    return out, made
