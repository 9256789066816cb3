"""The emitted C's guards survive ``-ffast-math``, ``-Ofast`` and ``-ffinite-math-only``
(gcc; clang where installed): fed NaN, +-inf and 1e308, the laws give their exact codes
and u = 0.
"""

from __future__ import annotations

import math
import shutil
import subprocess

import pytest

from flatctl.codegen import STRICT_C_FLAGS, verify_c


def _tool(name: str):
    return pytest.mark.skipif(shutil.which(name) is None,
                              reason=f"{name} is not installed: this check is skipped")


COMPILERS = [pytest.param("gcc", marks=_tool("gcc")), pytest.param("clang", marks=_tool("clang"))]


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)


@pytest.mark.parametrize("compiler", COMPILERS)
@pytest.mark.parametrize("name", ["pose_d", "pose_f", "trk_d", "trk_f"])
def test_verification_passes_under_fast_math(kit, tmp_path, compiler, name):
    """verify_c's bad rows (NaN, +-inf in every slot, dt <= 0) and range rows (1e308)
    must give their exact codes and u = 0 with the C built under -ffast-math."""
    directory, _ = kit
    report = verify_c(directory, name, compiler=compiler, flags=(*STRICT_C_FLAGS, "-ffast-math"),
                      n_random=2000, build_dir=tmp_path)
    assert report.passed, report.report()
    assert "-ffast-math" in report.flags and report.n_refused > 0


GUARD_PROGRAM = r"""
#include <stdio.h>
#include <string.h>
#include <stdint.h>
#include "pose_d.h"
#include "trk_d.h"

static double from_bits(uint64_t bits) { double v; memcpy(&v, &bits, sizeof v); return v; }

int main(void)
{
  const double nan = from_bits(UINT64_C(0x7ff8000000000000));
  const double inf = from_bits(UINT64_C(0x7ff0000000000000));
  double x3[3] = {1.0, 2.0, 0.0}, g[3] = {0.0, 0.0, 0.0}, u[2] = {9.0, 9.0};
  double x4[4] = {1e308, -1e308, 1.0, 0.7}, ref[6] = {0.0, 0.0, 1.0, 0.0, 0.0, 0.0};
  trk_d_state s;
  int rc;
  x3[2] = inf;
  rc = pose_d(x3, g, u);
  printf("pose_inf %d %g %g\n", rc, u[0], u[1]);
  rc = trk_d(x4, ref, u);
  printf("trk_big %d %g %g\n", rc, u[0], u[1]);
  trk_d_init(&s, 0.7);
  ref[2] = nan;
  rc = trk_d_step(&s, g, ref, 0.01, u);
  printf("step_nan %d %g %g %g\n", rc, u[0], u[1], s.v);
  ref[2] = 1.0;
  rc = trk_d_step(&s, g, ref, 0.01, u);
  printf("step_next %d %g\n", rc, s.v);
  rc = trk_d_step(&s, g, ref, nan, u);
  printf("dt_nan %d %g %g\n", rc, u[0], s.v);
  return 0;
}
"""


@pytest.mark.parametrize("compiler", COMPILERS)
@pytest.mark.parametrize("flags", [("-O2", "-ffast-math"), ("-Ofast",),
                                   ("-O3", "-ffinite-math-only")])
def test_the_issues_fast_math_cases_are_refused(kit, tmp_path, compiler, flags):
    """The cases of the issue: pose with theta = inf; the saturated tracker at x = (1e308,
    -1e308, 1, 0.7); tracker_step with a NaN reference, then a good step (the carried v
    must not become NaN forever); dt = NaN."""
    directory, _ = kit
    main = tmp_path / "guards.c"
    main.write_text(GUARD_PROGRAM)
    exe = tmp_path / "guards"
    done = run([compiler, "-std=c99", *flags, f"-I{directory}", main, directory / "pose_d.c",
                directory / "trk_d.c", "-o", exe, "-lm"])
    assert done.returncode == 0, done.stderr
    out = {ln.split()[0]: ln.split()[1:] for ln in run([exe], check=True).stdout.splitlines()}
    assert out["pose_inf"] == ["2", "0", "0"]                 # ERR_STATE, u = 0
    assert out["trk_big"] == ["6", "0", "0"]                  # ERR_RANGE, not u = (-1, 2)
    assert out["step_nan"] == ["3", "0", "0", "0"]            # ERR_REF, u = 0, v -> 0
    assert out["step_next"][0] == "0" and math.isfinite(float(out["step_next"][1]))
    assert out["dt_nan"] == ["5", "0", "0"]
