"""The two precisions of generated C, double (IEEE binary64) and float (binary32).

- float code is float throughout (functions, literals, types) and verifies against the
  double law within its range tolerance, accurate within 100 m of the goal;
- the double file asserts a 64-bit double at compile time: it refuses ``-Ddouble=float``
  and AVR's 32-bit double (where avr-gcc is installed), where float compiles;
- a float firmware for the Cortex-M4F links no soft-double helper (arm-none-eabi-gcc);
- precisions and parameters that do not fit are refused.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

import flatctl.codegen as codegen
from flatctl.codegen import find_compiler, generate_c, verify_c
from flatctl.compile import FlatTracker, PoseController
from flatctl.errors import CodegenError

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc): the "
                              "generated C cannot be built here")
#: Float C against the double law: the tolerance verify_c checks (a fraction of each
#: output's range), the issue's accuracy goal for single precision.
FLOAT_TOL = codegen.FLOAT_RANGE_TOL


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    """Both controllers in float: (directory, {name: controller})."""
    out = tmp_path_factory.mktemp("c_float")
    made = {"pose_f": PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0),
            "tracker_f": FlatTracker(kp=(2.0, 3.0), kd=(2.5, 2.0), v_min=1e-4)}
    for name, c in made.items():
        generate_c(c, out, name=name, precision="float")
    return out, made


def test_float_code_is_float_throughout(single):
    directory, _ = single
    src = (directory / "pose_f.c").read_text()
    body = src[src.index("static int pose_f_law0"):]
    assert "double" not in body and "double" not in (directory / "pose_f.h").read_text()
    for fn in ("cosf(", "sinf(", "atan2f(", "sqrtf(", "ceilf(", "fabsf("):
        assert fn in body, fn
    assert not re.search(r"\b(cos|sin|atan2|sqrt|ceil|fabs)\(", body)
    literals = re.findall(r"(?<![\w.])(\d+\.\d*(?:e[-+]?\d+)?f?)(?![\w.])", body)
    assert literals and all(lit.endswith("f") for lit in literals), literals
    assert "static const float pose_f_K1 = 0.4f;" in src
    assert "int pose_f(const float x[3], const float goal[3], float u[2]);" in \
        (directory / "pose_f.h").read_text()
    assert "casadi_real" not in src and "#define" not in src


def test_double_code_asserts_a_64_bit_double(generated):
    directory, _ = generated
    src = (directory / "pose_controller.c").read_text()
    assert re.search(r"typedef char pose_controller_needs_ieee_double\[\(sizeof\(double\) == 8 "
                     r"&& sizeof\(uint64_t\) == 8 && FLT_RADIX == 2 && DBL_MANT_DIG == 53 "
                     r"&& DBL_MAX_EXP == 1024\) \? 1 : -1\];", src)


@needs_cc
@pytest.mark.parametrize("name", ["pose_f", "tracker_f"])
def test_float_c_verifies_against_the_double_law(single, tmp_path, name):
    directory, _ = single
    report = verify_c(directory, name, build_dir=tmp_path)
    assert report.passed, report.report()
    assert report.precision == "float" and report.max_range_error <= FLOAT_TOL
    # the rows outside the tolerance are few and each is explained by a 16-ulp input move
    assert report.n_ill_conditioned <= 0.002 * (report.n_points + report.n_edge)
    assert json.loads(json.dumps(report.to_json()))["tolerance"] == {
        "fraction_of_range": FLOAT_TOL}


@needs_cc
def test_float_pose_is_accurate_within_100_m_of_the_goal(single):
    """The issue's goal: goal-relative inputs within 100 m, error <= 1e-4 of the command's
    range (2 v_max, 2 omega_max), except within float resolution of a switch."""
    directory, made = single
    pose = made["pose_f"]
    rng = np.random.default_rng(5)
    n = 20_000
    radius = 10 ** rng.uniform(-3, 2, n)                     # 1 mm .. 100 m
    phi = rng.uniform(-math.pi, math.pi, n)
    X = np.column_stack([radius * np.cos(phi), radius * np.sin(phi),
                         rng.uniform(-math.pi, math.pi, n)])
    G = np.column_stack([np.zeros(n), np.zeros(n), rng.uniform(-math.pi, math.pi, n)])
    with codegen.build_c(directory, "pose_f") as built:
        U, _, RC = built.run("pose_f", X, G)
    X32, G32 = (a.astype(np.float32).astype(float) for a in (X, G))
    want = pose.batch(X32, G32)
    err = np.abs(U - want) / np.array([2 * 0.5, 2 * 1.0])
    assert np.all(RC == 0)
    # rows where the double law itself moves by more than the tolerance within 16 float
    # ulps of the input: the wrap cut of alpha and delta (robot facing away from the goal)
    shaken = np.maximum.reduce([np.abs(pose.batch(X32 * (1 + d * 2e-6), G32) - want)
                                for d in (-1, 1)]) / np.array([1.0, 2.0])
    steady = shaken.max(axis=1) <= FLOAT_TOL
    assert steady.mean() > 0.995
    assert err[steady].max() <= FLOAT_TOL, err[steady].max()


def test_precision_and_parameters_that_do_not_fit_are_refused(tmp_path):
    with pytest.raises(CodegenError, match="precision must be 'double' or 'float'"):
        generate_c(PoseController(), tmp_path, "p", precision="half")
    with pytest.raises(CodegenError, match=r"kp_x = 1e\+39 is not a finite float"):
        generate_c(FlatTracker(kp=1e39, kd=1.0), tmp_path, "t", precision="float")
    assert list(tmp_path.iterdir()) == []


def _tool(name: str):
    return pytest.mark.skipif(shutil.which(name) is None,
                              reason=f"{name} is not installed: this check is skipped")


PRECISIONS = ("double", "float")


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)


@needs_cc
def test_the_double_file_refuses_a_double_that_is_not_binary64(kit, tmp_path):
    directory, _ = kit
    done = run([CC, "-std=c99", "-Ddouble=float", "-c", directory / "pose_d.c", "-o",
                tmp_path / "x.o"])
    assert done.returncode != 0 and "pose_d_needs_ieee_double" in done.stderr


@_tool("avr-gcc")
def test_on_avr_double_is_refused_and_float_compiles(kit, tmp_path):
    """avr-gcc's double is 32-bit: code verified in double must not silently run there."""
    directory, _ = kit
    avr = ["avr-gcc", "-mmcu=atmega328p", "-std=c99", "-O2"]
    done = run([*avr, "-c", directory / "pose_d.c", "-o", tmp_path / "d.o"])
    assert done.returncode != 0 and "size of array" in done.stderr
    assert "pose_d_needs_ieee_double" in done.stderr
    ok = run([*avr, "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wconversion",
              "-Wdouble-promotion", "-c", directory / "pose_f.c", "-o", tmp_path / "f.o"])
    assert ok.returncode == 0, ok.stderr


CORTEX_M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")


FIRMWARE = r"""
#include "pose_{p}.h"
volatile {t} in_[6];
volatile {t} out_[2];
int main(void)
{{
  {t} x[3], g[3], u[2];
  int i, rc;
  for (i = 0; i < 3; ++i) {{ x[i] = in_[i]; g[i] = in_[3 + i]; }}
  rc = pose_{p}(x, g, u);
  out_[0] = u[0]; out_[1] = u[1];
  return rc;
}}
"""


@_tool("arm-none-eabi-gcc")
@pytest.mark.parametrize("prec", PRECISIONS)
def test_a_float_firmware_links_no_soft_double_helper(kit, tmp_path, prec):
    """The pose firmware for a Cortex-M4F: in float no __aeabi_d* / *df* helper is linked
    (all math on the FPU); in double they are (the reason float exists). Sizes are
    benchmarks/bench_codegen.py's business."""
    directory, _ = kit
    p, t = prec[0], prec
    main = tmp_path / "main.c"
    main.write_text(FIRMWARE.format(p=p, t=t))
    elf = tmp_path / "fw.elf"
    done = run(["arm-none-eabi-gcc", *CORTEX_M4F, "-std=c99", "-O2", "-Wall", "-Wextra",
                "-Werror", "-Wdouble-promotion", f"-I{directory}", main,
                directory / f"pose_{p}.c", "--specs=nano.specs", "--specs=nosys.specs", "-lm",
                "-ffunction-sections", "-fdata-sections", "-Wl,--gc-sections", "-o", elf])
    assert done.returncode == 0, done.stderr
    symbols = run(["arm-none-eabi-nm", elf]).stdout
    soft_double = re.findall(r"\b(__aeabi_d\w+|__\w+df\w*)\b", symbols)
    assert (not soft_double) if prec == "float" else soft_double
