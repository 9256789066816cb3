"""flatctl.codegen.generate_c: the files of a compiled controller.

Strict compilation (and every warning of the embedded checklist, as gcc and clang, C99
and C11), libm only, no mutable globals and only the documented entry points external
(``nm``), the header's entry points and their documentation, gains as named constants,
self-contained files free of machine paths, the headers from C++, the entry points run
from a C program, any compiled law (regulators, memory, undefined branches), and the rules
for existing files.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp

import flatctl.codegen as codegen
from flatctl.codegen import STRICT_C_FLAGS, find_compiler, generate_c, verify_c
from flatctl.compile import PoseController, compile_law
from flatctl.errors import CodegenError, FlatctlError, OutputExistsError
from flatctl.laws import FeedbackLaw

from _support import machine_paths

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc): the "
                              "generated C cannot be built here")
#: Symbols the object files may import: libm only, double and float forms (gcc -O2 fuses
#: sin and cos of one argument into glibc's libm ``sincos``), and memcpy (the finiteness
#: bit test; inlined at -O2, a call at -O0).
LIBM = {f + s for f in ("sin", "cos", "sincos", "tan", "atan2", "atan", "asin", "acos", "sqrt",
                        "floor", "ceil", "fabs", "exp", "log", "pow", "sinh", "cosh", "tanh",
                        "erf", "fmod", "copysign") for s in ("", "f")} | {"memcpy"}


def strict(path, tmp_path):
    done = subprocess.run([CC, *STRICT_C_FLAGS, "-c", str(path), "-o",
                           str(tmp_path / (path.stem + ".o"))], capture_output=True, text=True)
    return done


@needs_cc
@pytest.mark.parametrize("name", ["pose_controller", "pose_scaled", "tracker"])
def test_compiles_warning_free_under_the_strict_flags(generated, tmp_path, name):
    directory, _ = generated
    done = strict(directory / f"{name}.c", tmp_path)
    assert done.returncode == 0 and done.stderr == "", done.stderr


@needs_cc
@pytest.mark.skipif(shutil.which("nm") is None, reason="nm not found: symbol check skipped")
@pytest.mark.parametrize("name", ["pose_controller", "tracker"])
def test_libm_only_and_no_mutable_globals(generated, tmp_path, name):
    directory, _ = generated
    assert strict(directory / f"{name}.c", tmp_path).returncode == 0
    table = subprocess.run(["nm", str(tmp_path / f"{name}.o")], capture_output=True,
                           text=True).stdout
    kinds = [line.split()[-2:] for line in table.splitlines() if line.strip()]
    undefined = {sym for kind, sym in kinds if kind == "U"}
    assert undefined <= LIBM, undefined - LIBM
    assert not [sym for kind, sym in kinds if kind in "BbDdCG"]      # no writable data


def test_header_has_the_exact_entry_points_and_documents_them(generated):
    directory, _ = generated
    pose_h = (directory / "pose_controller.h").read_text()
    assert ("/* pose_controller: pose; x = {x, y, theta}, goal = {x_g, y_g, theta_g}, "
            "u = {v, omega} */" in pose_h)
    assert "int pose_controller(const double x[3], const double goal[3], double u[2]);" in pose_h
    trk_h = (directory / "tracker.h").read_text()
    for line in ["int tracker(const double x[4], const double ref[6], double u[2]);",
                 "typedef struct { double v; } tracker_state;",
                 "void tracker_init(tracker_state *s, double v0);",
                 "int tracker_init_from_ref(tracker_state *s, const double ref[6], "
                 "int direction);",
                 "int tracker_step(tracker_state *s, const double x[3], const double ref[6], "
                 "double dt, double u[2]);",
                 "/* tracker_step: stateful kinematic tracker: carries v between calls; ",
                 "int tracker_selftest(void);"]:
        assert line in trk_h, line
    assert "casadi" not in trk_h.split("*/", 1)[1]          # no CasADi API, no casadi_real
    for words in ("theta [rad]", "omega [rad/s]", "xdd_d [m/s^2]", "TRACKER_ERR_DT 5",
                  "TRACKER_OK 0", "kp_y = 3.0", "dt    = sample time [s]"):
        assert words in trk_h, words
    assert "k1 = 0.4" in pose_h and "POSE_CONTROLLER_ERR_STATE" in pose_h


def test_gains_are_named_constants_that_are_used(generated):
    directory, _ = generated
    src = (directory / "pose_controller.c").read_text()
    head = src[:src.index("*/")]
    for cname, value in [("K1", "0.4"), ("K2", "0.8"), ("OMEGA_MAX", "1.0"), ("RHO_EPS",
                                                                               "0.0001")]:
        decl = f"static const double pose_controller_{cname} = {value};"
        assert decl in src and src.index(decl) < src.index("static int pose_controller_law0")
        assert f"pose_controller_{cname}" in src.split(decl, 1)[1]
        assert f"{cname.lower()} = {value} [" in head
    law = src[src.index("static int pose_controller_law0"):src.index("/* ---- entry points")]
    for cname in ("K1", "K2", "K3", "V_MAX", "OMEGA_MAX", "RHO_EPS"):
        assert f"pose_controller_{cname}" in law


def test_self_contained_and_free_of_machine_paths(generated):
    directory, _ = generated
    for path in directory.iterdir():
        text = path.read_text()
        leaked = [p for p in machine_paths(directory) if p in text]
        assert str(directory) not in text and not leaked, leaked
        if path.suffix in (".c", ".h"):
            assert "malloc" not in text and "free(" not in text
            includes = set(re.findall(r"#include\s+[<\"]([^>\"]+)", text))
            own = path.stem.removesuffix("_test")
            allowed = {"math.h", "float.h", "stdint.h", "string.h", f"{own}.h"}
            if path.stem.endswith("_test"):     # printf only in the host main
                allowed.add("stdio.h")
                assert text.index("#include <stdio.h>") > text.index("_SELFTEST_MAIN")
            assert includes <= allowed, includes


C_PROGRAM = r"""
#include <stdio.h>
#include <math.h>
#include "pose_controller.h"
#include "tracker.h"

int main(void)
{
  const double goal[3] = {0.0, 0.0, 0.0};
  const double at_goal[3] = {0.0, 0.0, 1.0};
  const double start[3] = {-1.0, 0.0, 0.0};
  double bad[3] = {0.0, 0.0, 0.0};
  const double ref[6] = {0.0, 0.0, 1.0, 0.0, 0.0, 0.0};
  const double x4[4] = {0.0, 0.0, 1.0, 0.0};
  double u[2] = {9.0, 9.0};
  tracker_state s;
  int rc;
  rc = pose_controller(start, goal, u);
  printf("start %d %.17g %.17g\n", rc, u[0], u[1]);
  rc = pose_controller(at_goal, goal, u);
  printf("at_goal %d %.17g %.17g\n", rc, u[0], u[1]);
  bad[2] = NAN;
  rc = pose_controller(bad, goal, u);
  printf("nan %d %.17g %.17g\n", rc, u[0], u[1]);
  bad[2] = 0.0; bad[0] = INFINITY;
  rc = pose_controller(goal, bad, u);
  printf("inf_goal %d %.17g %.17g\n", rc, u[0], u[1]);
  rc = pose_controller(0, goal, u);
  printf("null %d\n", rc);
  rc = tracker(x4, ref, u);
  printf("tracker %d %.17g %.17g\n", rc, u[0], u[1]);
  tracker_init(&s, 1.0);
  rc = tracker_step(&s, goal, ref, 0.1, u);
  printf("step %d %.17g %.17g %.17g\n", rc, u[0], u[1], s.v);
  rc = tracker_step(&s, goal, ref, 0.0, u);
  printf("dt0 %d %.17g %.17g %.17g\n", rc, u[0], u[1], s.v);
  rc = tracker_step(&s, goal, ref, -1.0, u);
  printf("dtneg %d\n", rc);
  s.v = NAN;
  rc = tracker_step(&s, goal, ref, 0.1, u);
  printf("vnan %d %.17g %.17g %.17g\n", rc, u[0], u[1], s.v);
  rc = tracker_init_from_ref(&s, ref, -1);
  printf("from_ref %d %.17g\n", rc, s.v);
  rc = tracker_step(&s, goal, ref, 0.1, u);
  printf("back %d %.17g %.17g\n", rc, u[0], s.v);
  return 0;
}
"""


@needs_cc
def test_the_entry_points_run_from_a_c_program(generated, tmp_path):
    directory, made = generated
    main = tmp_path / "main.c"
    main.write_text(C_PROGRAM)
    exe = tmp_path / "main"
    build = subprocess.run([CC, "-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                            f"-I{directory}", str(main),
                            str(directory / "pose_controller.c"), str(directory / "tracker.c"),
                            "-o", str(exe), "-lm"], capture_output=True, text=True)
    assert build.returncode == 0 and build.stderr == "", build.stderr
    out = {line.split()[0]: line.split()[1:] for line in
           subprocess.run([str(exe)], capture_output=True, text=True, check=True)
           .stdout.splitlines()}
    assert out["start"] == ["0", "0.40000000000000002", "0"]
    assert out["at_goal"][:2] == ["0", "0"] and float(out["at_goal"][2]) == -0.8
    assert out["nan"] == ["2", "0", "0"] and out["inf_goal"] == ["3", "0", "0"]
    assert out["null"] == ["1"]
    assert out["tracker"] == ["0", "0", "0"]
    assert out["step"] == ["0", "1", "0", "1"]
    # after an error u = 0 and the carried (commanded) v is 0 too: no jump back to 1
    assert out["dt0"] == ["5", "0", "0", "0"] and out["dtneg"] == ["5"]
    assert out["vnan"] == ["4", "0", "0", "0"]             # and a NaN v recovers
    assert out["from_ref"] == ["0", "-1"]                  # direction -1 * |(1, 0)|
    kin = made["tracker"].kinematic                        # the same step in Python
    kin.reset(-1.0)
    v, _ = kin.step(np.zeros(3), np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0]), 0.1)
    assert [float(t) for t in out["back"]] == [0.0, v, v] and v == pytest.approx(-0.5)


def test_existing_files_are_kept_unless_forced(tmp_path):
    pose = PoseController()
    generate_c(pose, tmp_path, "p")
    before = {p.name: p.read_text() for p in tmp_path.iterdir()}
    with pytest.raises(FileExistsError, match=r"p\.c exists.*force=True") as info:
        generate_c(PoseController(k1=0.9), tmp_path, "p")
    assert isinstance(info.value, FileExistsError) and isinstance(info.value, FlatctlError)
    assert {p.name: p.read_text() for p in tmp_path.iterdir()} == before
    for leftover in ("p.c", "p.json", "p_test.c"):
        (tmp_path / leftover).unlink()             # only the header is left: still refused
    with pytest.raises(OutputExistsError, match=r"p\.h exists"):
        generate_c(PoseController(k1=0.9), tmp_path, "p")
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(["p.h", *codegen.KIT_FILES])
    generate_c(PoseController(k1=0.9), tmp_path, "p", force=True)
    assert "p_K1 = 0.9;" in (tmp_path / "p.c").read_text()


def _regulator():
    """A PD law on a double integrator: no reference at all (a regulator)."""
    x, v, kp, kd = sp.symbols("x v kp kd", real=True)
    law = FeedbackLaw("pd", (x, v), (), (kp, kd), ("u",), (-kp * x - kd * v,))
    return compile_law(law, {"kp": 2.0, "kd": 3.0})


def _integral():
    """A saturated PI regulator: memory s (integral of x), no reference."""
    x, s, kp, ki, dt = sp.symbols("x s kp ki dt", real=True)
    law = FeedbackLaw("pi", (x,), (), (kp, ki), ("u",),
                      (sp.Min(sp.Max(-kp * x - ki * s, -1), 1),), memory=(s,),
                      memory_next=(s + x * dt,), step=dt)
    return compile_law(law, {"kp": 1.0, "ki": 0.5})


def _switching():
    """A Piecewise without a default branch: undefined (NaN) for |x| <= 1."""
    x, k = sp.symbols("x k", real=True)
    law = FeedbackLaw("sw", (x,), (), (k,), ("u",),
                      (sp.Piecewise((k / x, x > 1), (-k * x**2, x < -1), (0, True)),))
    return compile_law(law, {"k": 1.5})


@needs_cc
@pytest.mark.parametrize("precision", ["double", "float"])
@pytest.mark.parametrize("make", [_regulator, _integral, _switching])
def test_any_compiled_law_generates_and_verifies(tmp_path, make, precision):
    c = make()
    name = f"{c.law.name}_{precision[0]}"
    generate_c(c, tmp_path / "out", name=name, precision=precision)
    header = (tmp_path / "out" / f"{name}.h").read_text()
    src = (tmp_path / "out" / f"{name}.c").read_text()
    zero_size = re.compile(r"(double|float|int) \*?\w+\[0\]")     # e.g. const double r[0]
    assert not zero_size.search(header) and not zero_size.search(src)
    t = "double" if precision == "double" else "float"
    if c.law.memory:
        assert (f"int {name}_step({name}_state *s, const {t} x[1], {t} dt, {t} u[1]);"
                in header)
    else:
        n = len(c.law.states)
        assert f"int {name}(const {t} x[{n}], {t} u[1]);" in header
    assert strict(tmp_path / "out" / f"{name}.c", tmp_path).returncode == 0
    report = verify_c(tmp_path / "out", name, controller=c, n_random=2000,
                      build_dir=tmp_path / "b")
    assert report.passed, report.report()


@needs_cc
def test_a_regulator_runs_from_c(tmp_path):
    c = _regulator()
    generate_c(c, tmp_path, "pd")
    main = tmp_path / "main.c"
    main.write_text('#include <stdio.h>\n#include "pd.h"\nint main(void) {\n'
                    '  const double x[2] = {1.0, -0.5};\n  double u[1];\n'
                    '  int rc = pd(x, u);\n  printf("%d %.17g\\n", rc, u[0]);\n  return 0;\n}\n')
    exe = tmp_path / "main"
    subprocess.run([CC, *STRICT_C_FLAGS, f"-I{tmp_path}", str(main), str(tmp_path / "pd.c"),
                    "-o", str(exe), "-lm"], check=True)
    rc, u = subprocess.run([str(exe)], capture_output=True, text=True).stdout.split()
    assert (rc, float(u)) == ("0", -2.0 * 1.0 - 3.0 * -0.5)


def _tool(name: str):
    return pytest.mark.skipif(shutil.which(name) is None,
                              reason=f"{name} is not installed: this check is skipped")


COMPILERS = [pytest.param("gcc", marks=_tool("gcc")), pytest.param("clang", marks=_tool("clang"))]
#: Symbols generated objects may import: libm (double and float) and memcpy.
KIT_LIBM = {f + s for f in ("sin", "cos", "sincos", "atan2", "sqrt", "floor", "ceil", "fabs",
                        "exp", "log", "pow", "tanh", "fmod") for s in ("", "f")} | {"memcpy"}


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)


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
        assert undefined <= KIT_LIBM | (want if src.endswith("_test.c") else set()) | \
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


def test_generate_c_needs_a_compiled_controller(tmp_path):
    with pytest.raises(CodegenError, match="needs a compiled controller"):
        generate_c("lqr", tmp_path, "x")
    assert list(tmp_path.iterdir()) == []
