"""Embedded-grade generated C: what a firmware build does to it.

- guards that survive ``-ffast-math``/``-Ofast``/``-ffinite-math-only`` (gcc; clang where
  installed), fed NaN, +-inf and 1e308;
- only the documented entry points have external linkage (``nm``); libm only;
- clean under -std=c99 and -std=c11 with every warning of the issue, as gcc and clang,
  and as C++11/17 through the header;
- the double file refuses to compile where double is not IEEE binary64 (AVR where
  avr-gcc is installed; a redefined double on the host);
- the self-test ``NAME_test.c`` on the host, broken on purpose, and on an emulated
  Cortex-M4F (arm-none-eabi-gcc and qemu-system-arm where installed) with newlib's libm;
- no soft-double helper in a float firmware for the Cortex-M4F;
- the build kit: CMake (add_subdirectory, CTest), PlatformIO library.json, README.

A test that needs clang, g++, nm, cmake, avr-gcc, arm-none-eabi-gcc or qemu-system-arm
skips when that tool is missing and says which; gcc (or $CC) is required by the others.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest

from flatctl.codegen import KIT_FILES, STRICT_C_FLAGS, build_c, generate_c, verify_c
from flatctl.compile import FlatTracker, PoseController
from flatctl.codegen import find_compiler
from flatctl.errors import OutputExistsError

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc)")


def _tool(name: str):
    return pytest.mark.skipif(shutil.which(name) is None,
                              reason=f"{name} is not installed: this check is skipped")


COMPILERS = [pytest.param("gcc", marks=_tool("gcc")), pytest.param("clang", marks=_tool("clang"))]
PRECISIONS = ("double", "float")
#: Symbols generated objects may import: libm (double and float) and memcpy.
LIBM = {f + s for f in ("sin", "cos", "sincos", "atan2", "sqrt", "floor", "ceil", "fabs",
                        "exp", "log", "pow", "tanh", "fmod") for s in ("", "f")} | {"memcpy"}


@pytest.fixture(scope="module")
def kit(tmp_path_factory):
    """Pose and tracker in both precisions in one folder: (directory, {name: controller})."""
    out = tmp_path_factory.mktemp("embedded")
    made = {}
    for prec in PRECISIONS:
        for base, c in (("pose", PoseController()),
                        ("trk", FlatTracker(kp=2.0, kd=2.0, a_max=1.0, omega_max=2.0))):
            name = f"{base}_{prec[0]}"
            generate_c(c, out, name, precision=prec)
            made[name] = c
    return out, made


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)


# ---------------------------------------------------------------- guards under fast-math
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


# ---------------------------------------------------------------- linkage, warnings, C++
EXPORTED = {"pose": {"{n}"}, "trk": {"{n}", "{n}_init", "{n}_init_from_ref", "{n}_step"}}


@_tool("nm")
@needs_cc
@pytest.mark.parametrize("opt", ["-O0", "-O2"])
@pytest.mark.parametrize("name", ["pose_d", "pose_f", "trk_d", "trk_f"])
def test_only_the_documented_entry_points_are_external(kit, tmp_path, name, opt):
    directory, _ = kit
    for src, want in ((f"{name}.c", {s.format(n=name) for s in EXPORTED[name[:-2]]}),
                      (f"{name}_test.c", {f"{name}_selftest"})):
        obj = tmp_path / (src + ".o")
        assert run([CC, *STRICT_C_FLAGS, opt, "-c", directory / src, "-o", obj]).returncode == 0
        table = [ln.split() for ln in run(["nm", obj]).stdout.splitlines() if ln.strip()]
        defined = {t[-1] for t in table if len(t) == 3 and t[1] in "TDBRCG"}
        undefined = {t[-1] for t in table if t[-2] == "U"}
        assert defined == want, defined ^ want
        assert undefined <= LIBM | (want if src.endswith("_test.c") else set()) | \
            {s.format(n=name) for s in EXPORTED[name[:-2]]}, undefined
        assert not [t for t in table if len(t) == 3 and t[1] in "bBdDC"]   # no writable data


@pytest.mark.parametrize("compiler", COMPILERS)
@pytest.mark.parametrize("std", ["c99", "c11"])
def test_clean_under_every_warning_of_the_issue(kit, tmp_path, compiler, std):
    directory, _ = kit
    flags = [f"-std={std}" if f == "-std=c99" else f for f in STRICT_C_FLAGS]
    for path in sorted(directory.glob("*.c")):
        done = run([compiler, *flags, "-c", path, "-o", tmp_path / (path.stem + ".o")])
        assert done.returncode == 0 and done.stderr == "", (path.name, done.stderr)


CXX_PROGRAM = r"""
#include "pose_d.h"
#include "pose_f.h"
#include "trk_d.h"
#include "trk_f.h"
int main()
{
  const double x[3] = {-1.0, 0.0, 0.0}, g[3] = {0.0, 0.0, 0.0};
  const float xf[3] = {-1.0f, 0.0f, 0.0f}, gf[3] = {0.0f, 0.0f, 0.0f};
  double u[2];
  float uf[2];
  trk_f_state s;
  const float ref[6] = {0.0f, 0.0f, 0.5f, 0.0f, 0.0f, 0.0f};
  int rc = pose_d(x, g, u) + pose_f(xf, gf, uf) + trk_f_init_from_ref(&s, ref, 1);
  const float v0 = s.v;
  rc += trk_f_step(&s, xf, ref, 0.01f, uf);
  return rc != 0 || u[0] != 0.4 || v0 != 0.5f || uf[0] != s.v;
}
"""


@_tool("g++")
@needs_cc
@pytest.mark.parametrize("std", ["c++11", "c++17"])
def test_the_headers_work_from_cpp(kit, tmp_path, std):
    directory, _ = kit
    objs = []
    for name in ("pose_d", "pose_f", "trk_d", "trk_f"):
        obj = tmp_path / f"{name}.o"
        done = run([CC, *STRICT_C_FLAGS, "-c", directory / f"{name}.c", "-o", obj])
        assert done.returncode == 0, done.stderr
        objs.append(obj)
    main = tmp_path / "main.cpp"
    main.write_text(CXX_PROGRAM)
    exe = tmp_path / "main"
    done = run(["g++", f"-std={std}", "-Wall", "-Wextra", "-Werror", "-pedantic", "-Wshadow",
                "-Wconversion", "-Wdouble-promotion", "-Wcast-qual", f"-I{directory}", main,
                *objs, "-o", exe, "-lm"])
    assert done.returncode == 0, done.stderr
    assert run([exe]).returncode == 0


# ---------------------------------------------------------------- double must be binary64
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


# ---------------------------------------------------------------- self-test
def _selftest_exe(directory, name, tmp_path, source=None):
    exe = tmp_path / f"{name}_selftest"
    done = run([CC, *STRICT_C_FLAGS, f"-D{name.upper()}_SELFTEST_MAIN", f"-I{directory}",
                source or directory / f"{name}.c", directory / f"{name}_test.c", "-o", exe,
                "-lm"])
    assert done.returncode == 0, done.stderr
    return run([exe])


@needs_cc
@pytest.mark.parametrize("name", ["pose_d", "pose_f", "trk_d", "trk_f"])
def test_the_self_test_passes_on_the_host(kit, tmp_path, name):
    directory, _ = kit
    done = _selftest_exe(directory, name, tmp_path)
    assert done.returncode == 0 and "vectors passed" in done.stdout, done.stdout
    n = int(re.search(r"all (\d+) vectors", done.stdout).group(1))
    table = (directory / f"{name}_test.c").read_text()
    assert n >= 30 and f"{name}_vectors0[" in table
    code = re.sub(r"/\*.*?\*/", "", table, flags=re.S)          # without comments
    assert "poison" in code and "NAN" not in code and "INFINITY" not in code
    if name.startswith("trk"):
        assert f"{name}_start_vectors[" in table


@needs_cc
def test_the_self_test_catches_a_wrong_gain(kit, tmp_path):
    directory, _ = kit
    src = tmp_path / "pose_f.c"
    src.write_text((directory / "pose_f.c").read_text().replace(
        "pose_f_K2 = 0.8f;", "pose_f_K2 = 0.81f;"))
    done = _selftest_exe(directory, "pose_f", tmp_path, source=src)
    assert done.returncode == 1 and "FAILED" in done.stdout


#: Cortex-M4F boot for QEMU's mps2-an386: enable the FPU, then newlib's _start
#: (semihosting: printf and the exit code reach the host).
BOOT_C = r"""
extern void _start(void);
extern unsigned long __stack_top;
void boot_reset(void);
void boot_fault(void);
void boot_reset(void)
{
  volatile unsigned long *cpacr = (volatile unsigned long *)0xE000ED88UL;
  *cpacr |= 0xFUL << 20;
  __asm volatile ("dsb\n isb");
  _start();
  for (;;) {}
}
void boot_fault(void) { for (;;) {} }
__attribute__((section(".vectors"), used)) static void (*const vectors[16])(void) = {
  (void (*)(void))&__stack_top, boot_reset, boot_fault, boot_fault, boot_fault, boot_fault,
  boot_fault, 0, 0, 0, 0, boot_fault, boot_fault, 0, boot_fault, boot_fault,
};
"""
LINK_LD = """
MEMORY { FLASH (rx) : ORIGIN = 0x00000000, LENGTH = 4M
         RAM (rwx) : ORIGIN = 0x20000000, LENGTH = 4M }
ENTRY(boot_reset)
SECTIONS {
  .text : { KEEP(*(.vectors)) *(.text*) *(.rodata*) KEEP(*(.init)) KEEP(*(.fini))
            . = ALIGN(4); } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  .preinit_array : { PROVIDE_HIDDEN(__preinit_array_start = .);
                     KEEP(*(.preinit_array)) PROVIDE_HIDDEN(__preinit_array_end = .); } > FLASH
  .init_array : { PROVIDE_HIDDEN(__init_array_start = .); KEEP(*(.init_array*))
                  PROVIDE_HIDDEN(__init_array_end = .); } > FLASH
  .fini_array : { PROVIDE_HIDDEN(__fini_array_start = .); KEEP(*(.fini_array*))
                  PROVIDE_HIDDEN(__fini_array_end = .); } > FLASH
  .data : { *(.data*) . = ALIGN(4); } > RAM
  .bss : { __bss_start__ = .; *(.bss*) *(COMMON) . = ALIGN(4); __bss_end__ = .; } > RAM
  end = .; _end = .; __end__ = .;
  __stack_top = ORIGIN(RAM) + LENGTH(RAM);
}
"""
CORTEX_M4F = ("-mcpu=cortex-m4", "-mthumb", "-mfloat-abi=hard", "-mfpu=fpv4-sp-d16")


@_tool("qemu-system-arm")
@_tool("arm-none-eabi-gcc")
@pytest.mark.parametrize("name", ["pose_f", "trk_f", "pose_d", "trk_d"])
def test_the_self_test_passes_on_an_emulated_cortex_m4f(kit, tmp_path, name):
    """NAME_test.c built for the Cortex-M4F with newlib's libm and run in QEMU: the table
    computed from the Python law holds on the target, with no Python there."""
    directory, _ = kit
    (tmp_path / "boot.c").write_text(BOOT_C)
    (tmp_path / "link.ld").write_text(LINK_LD)
    elf = tmp_path / f"{name}.elf"
    done = run(["arm-none-eabi-gcc", *CORTEX_M4F, "-std=c99", "-O2",
                f"-D{name.upper()}_SELFTEST_MAIN", f"-I{directory}", directory / f"{name}.c",
                directory / f"{name}_test.c", tmp_path / "boot.c", "-T", tmp_path / "link.ld",
                "--specs=rdimon.specs", "-lm", "-o", elf])
    assert done.returncode == 0, done.stderr
    ran = run(["qemu-system-arm", "-M", "mps2-an386", "-cpu", "cortex-m4", "-nographic",
               "-monitor", "none", "-serial", "none", "-semihosting-config",
               "enable=on,target=native", "-kernel", elf], timeout=120)
    assert ran.returncode == 0 and "vectors passed" in ran.stdout, ran.stdout + ran.stderr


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


# ---------------------------------------------------------------- build kit
def test_the_kit_files_describe_every_controller(kit):
    directory, made = kit
    assert all((directory / f).exists() for f in KIT_FILES)
    lib = json.loads((directory / "library.json").read_text())
    assert set(lib["headers"]) == {f"{n}.h" for n in made}
    assert lib["build"] == {"srcDir": ".", "includeDir": ".", "srcFilter": "+<*.c>"}
    assert lib["frameworks"] == "*" and lib["platforms"] == "*"
    cmake = (directory / "CMakeLists.txt").read_text()
    for n in made:
        assert f"add_library({n} STATIC {n}.c)" in cmake
        assert f"add_test(NAME {n}_selftest COMMAND {n}_selftest)" in cmake
    readme = (directory / "README.md").read_text()
    for words in ("## trk_f (tracker, float)", "int trk_f_init_from_ref(trk_f_state *s, "
                  "const float ref[6], int direction);", "`TRK_F_ERR_RANGE` = 6",
                  "- `omega_max` = 2.0 rad/s", "| `x` and `x_g` |", "accurate up to",
                  "omega [rad/s]",
                  "trk_f_selftest()"):
        assert words in readme, words


def test_the_kit_never_overwrites_someone_elses_files(tmp_path):
    (tmp_path / "CMakeLists.txt").write_text("project(mine)\n")
    with pytest.raises(OutputExistsError, match=r"CMakeLists\.txt exists"):
        generate_c(PoseController(), tmp_path, "p")
    assert (tmp_path / "CMakeLists.txt").read_text() == "project(mine)\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["CMakeLists.txt"]
    generate_c(PoseController(), tmp_path, "p", force=True)
    generate_c(PoseController(), tmp_path, "q")            # flatctl's own kit: rewritten
    assert "add_library(q STATIC q.c)" in (tmp_path / "CMakeLists.txt").read_text()


@_tool("cmake")
@needs_cc
def test_cmake_builds_the_kit_as_a_subdirectory_and_runs_the_self_tests(kit, tmp_path):
    directory, _ = kit
    parent = tmp_path / "app"
    parent.mkdir()
    (parent / "CMakeLists.txt").write_text(
        "cmake_minimum_required(VERSION 3.13)\nproject(app C)\nenable_testing()\n"
        f"add_subdirectory({directory.as_posix()} controllers)\n"
        "add_executable(app main.c)\ntarget_link_libraries(app PRIVATE pose_f trk_d)\n")
    (parent / "main.c").write_text(
        '#include "pose_f.h"\n#include "trk_d.h"\nint main(void) {\n'
        "  const float x[3] = {-1.0f, 0.0f, 0.0f}, g[3] = {0.0f, 0.0f, 0.0f};\n"
        "  float u[2];\n  return pose_f(x, g, u) != POSE_F_OK;\n}\n")
    build = tmp_path / "build"
    steps = [["cmake", "-S", parent, "-B", build, "-DFLATCTL_SELFTEST=ON"],
             ["cmake", "--build", build], ["ctest", "--test-dir", build,
                                          "--output-on-failure"]]
    for cmd in steps:
        done = run(cmd, timeout=600)
        assert done.returncode == 0, done.stdout + done.stderr
    assert run([build / "app"]).returncode == 0
    assert "100% tests passed" in done.stdout


# ---------------------------------------------------------------- the harness API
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
