"""Generated C: strict compilation, self-containment, the friendly entry points run from a
C program, verification against the Python law (that can fail), names, precision, any
compiled law, overwrite rules, CLI glue. The embedded-grade checks (fast-math, symbols,
C++, cross compiler, self-test on a Cortex-M4F, kits) are in test_codegen_embedded.py."""

from __future__ import annotations

import json
import math
import re
import shutil
import subprocess

import numpy as np
import pytest
import sympy as sp

import flatctl.codegen as codegen
from flatctl.cli import build_controller, codegen_report
from flatctl.codegen import generate_c, verify_c
from flatctl.codegen import STRICT_C_FLAGS
from flatctl.compile import FlatTracker, PoseController, compile_law
from flatctl.codegen import find_compiler
from flatctl.errors import CodegenError, FlatctlError, ModelError, OutputExistsError
from flatctl.laws import FeedbackLaw
from flatctl.symbolic import wrap_angle

from _support import machine_paths, pose_command

#: A compiled law against its numpy closed form (tests/_support.py): libm functions,
#: different operation order; observed <= 3e-15 relative, 1e-12 leaves a margin (as in
#: test_compiled).
AGREE = {"rtol": 1e-12, "atol": 1e-12}
CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc): the "
                              "generated C cannot be built here")
#: Symbols the object files may import: libm only, double and float forms (gcc -O2 fuses
#: sin and cos of one argument into glibc's libm ``sincos``), and memcpy (the finiteness
#: bit test; inlined at -O2, a call at -O0).
LIBM = {f + s for f in ("sin", "cos", "sincos", "tan", "atan2", "atan", "asin", "acos", "sqrt",
                        "floor", "ceil", "fabs", "exp", "log", "pow", "sinh", "cosh", "tanh",
                        "erf", "fmod", "copysign") for s in ("", "f")} | {"memcpy"}


@pytest.fixture(scope="module")
def generated(tmp_path_factory):
    """Both controllers written once: (directory, {name: controller})."""
    out = tmp_path_factory.mktemp("c")
    made = {"pose_controller": PoseController(k1=0.4, k2=0.8, k3=0.8, v_max=0.5, omega_max=1.0),
            "pose_scaled": PoseController(k1=1.0, k2=2.0, k3=0.5, v_max=0.3, omega_max=0.6,
                                          saturation="scale"),
            "tracker": FlatTracker(kp=(2.0, 3.0), kd=(2.5, 2.0), v_min=1e-4)}
    for name, c in made.items():
        generate_c(c, out, name=name)
    return out, made


def strict(path, tmp_path):
    done = subprocess.run([CC, *STRICT_C_FLAGS, "-c", str(path), "-o",
                           str(tmp_path / (path.stem + ".o"))], capture_output=True, text=True)
    return done


# ---------------------------------------------------------------- the files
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


def test_sidecar_names_the_law_and_parameters(generated):
    directory, made = generated
    data = json.loads((directory / "tracker.json").read_text())
    assert data["format"] == codegen.SIDECAR_FORMAT and data["name"] == "tracker"
    assert data["controller"] == made["tracker"].to_spec()
    assert [e["function"] for e in data["entry_points"]] == ["tracker", "tracker_step"]
    assert set(data["sha256"]) == {"tracker.c", "tracker.h", "tracker_test.c"}
    assert data["precision"] == "double" and data["shift_pairs"] == [["x", "x_d"], ["y", "y_d"]]
    assert [e["init_from_ref"] for e in data["entry_points"]] == [False, True]


# ---------------------------------------------------------------- run from C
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


# ---------------------------------------------------------------- verify_c
@needs_cc
@pytest.mark.parametrize("name", ["pose_controller", "pose_scaled", "tracker"])
def test_verify_c_against_the_python_law(generated, tmp_path, name):
    directory, _ = generated
    report = verify_c(directory, name, build_dir=tmp_path)
    assert report.passed, report.report()
    assert report.n_points >= 10_000 and report.n_edge >= 60
    assert report.max_abs_error <= 1e-10 and report.compiler
    assert "-Werror" in report.flags and "-pedantic" in report.flags
    data = report.to_json()
    assert json.dumps(data) and data["passed"] and data["worst_input"]["entry"].startswith(name)
    assert "PASSED" in report.report()


@needs_cc
def test_verify_c_catches_a_wrong_constant(generated, tmp_path):
    directory, _ = generated
    work = tmp_path / "edited"
    shutil.copytree(directory, work)
    src = work / "pose_controller.c"
    src.write_text(src.read_text().replace("pose_controller_K2 = 0.8;", "pose_controller_K2 = "
                                           "0.8000001;"))
    report = verify_c(work, "pose_controller", build_dir=tmp_path / "b")
    assert not report.passed and report.failures
    assert "FAILED" in report.report()


def test_verify_c_without_a_compiler_says_so(generated, monkeypatch):
    directory, _ = generated
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", "")  # no cc, no gcc
    with pytest.raises(CodegenError, match="No C compiler"):
        verify_c(directory, "pose_controller")


def test_verify_c_needs_the_files_and_the_right_controller(generated, tmp_path):
    directory, _ = generated
    with pytest.raises(CodegenError, match=r"missing.*generate_c"):
        verify_c(tmp_path, "pose_controller")
    with pytest.raises(CodegenError, match="controller given"):
        verify_c(directory, "pose_controller", controller=PoseController(k1=0.5))
    bad = tmp_path / "junk"
    bad.mkdir()
    for ext in (".c", ".h"):
        (bad / f"p{ext}").write_text("")
    (bad / "p.json").write_text("{}")
    with pytest.raises(CodegenError, match="not a flatctl sidecar"):
        verify_c(bad, "p")
    (bad / "p.json").write_text(json.dumps({"format": "flatctl-codegen/1"}))
    with pytest.raises(CodegenError, match=r"found 'flatctl-codegen/1'.*force=True"):
        verify_c(bad, "p")


@needs_cc
def test_a_hand_made_law_generates_and_verifies_with_its_controller(tmp_path):
    x, th, xr, k, dt, m = sp.symbols("x theta x_r k dt m", real=True)
    law = FeedbackLaw("hand_law", (x, th), (xr,), (k,), ("u",),
                      (-k * (x - xr) + wrap_angle(th),), memory=(m,),
                      memory_next=(m + dt * x,), step=dt)
    c = compile_law(law, {"k": 1.5})
    generate_c(c, tmp_path / "out", name="hand")
    h = (tmp_path / "out" / "hand.h").read_text()
    assert "int hand_step(hand_state *s, const double x[2], const double r[1], double dt" in h
    with pytest.raises(CodegenError, match="controller=c"):
        verify_c(tmp_path / "out", "hand")
    report = verify_c(tmp_path / "out", "hand", controller=c, n_random=2000,
                      build_dir=tmp_path / "b")
    assert report.passed, report.report()


# ---------------------------------------------------------------- names and files
@pytest.mark.parametrize("name", ["main", "int", "sin", "double", "class", "1st", "a-b",
                                  "_hidden", "two__underscores", "casadi_pose", "", "x" * 46,
                                  "isfinite", "NAN"])
def test_bad_names_are_codegenerrors_and_write_nothing(tmp_path, name):
    with pytest.raises(CodegenError, match="cannot be the name"):
        generate_c(PoseController(), tmp_path, name=name)
    assert list(tmp_path.iterdir()) == []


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


# ---------------------------------------------------------------- CLI glue
@needs_cc
def test_codegen_report_writes_checks_and_reports(tmp_path):
    outcome = codegen_report("pose", tmp_path / "out", k1=0.5, check=True,
                             build_dir=tmp_path / "b")
    assert outcome.exit_code == 0 and outcome.verification.passed
    assert "pose_controller.c" in outcome.report() and "PASSED" in outcome.report()
    assert json.loads(json.dumps(outcome.to_json()))["check"]["passed"] is True
    tracker = codegen_report("tracker", tmp_path / "out", poles=[[-1, -2], [-2, -2]],
                             name="trk")
    assert tracker.exit_code == 0 and tracker.verification is None
    assert tracker.result.entry_points == ("trk", "trk_step")


@pytest.mark.parametrize("kind, options, words", [
    ("rover", {}, "'pose' and 'tracker'"),
    ("pose", {"kp": 1.0}, "unknown options"),
    ("tracker", {"kp": 1.0, "kd": 1.0, "poles": [-1, -2]}, "not both"),
    ("tracker", {"kp": 1.0}, "needs --kp and --kd"),
    ("pose", {"k1": -1.0}, "'k1'"),
])
def test_build_controller_rejects_bad_input(kind, options, words):
    with pytest.raises((ModelError, ValueError), match=words):
        build_controller(kind, **options)


def test_build_controller_defaults_and_goal():
    pose = build_controller("pose", k2=1.2, goal=[1, 2, math.pi / 2], saturation="scale")
    assert pose.params["k2"] == 1.2 and pose.goal == (1.0, 2.0, math.pi / 2)
    assert build_controller("tracker", kp=[1, 2], kd=3, v_min=1e-3).params["kp_y"] == 2.0
    want = pose_command(np.zeros(3), pose.goal, **pose.params, saturation="scale")[0]
    np.testing.assert_allclose(pose(np.zeros(3)), want, **AGREE)


# ---------------------------------------------------------------- precision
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


# ---------------------------------------------------------------- any compiled law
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


# ---------------------------------------------------------------- names
@pytest.mark.parametrize("name, words", [
    ("sinf", "C standard library"), ("sqrtf", "C standard library"),
    ("float_t", "C standard library"), ("y0", "POSIX"), ("j0", "POSIX"), ("gamma", "POSIX"),
    ("read", "POSIX"), ("write", "POSIX"), ("index", "POSIX"), ("stdin", "C standard library"),
    ("trk_step", "ends with '_step'"), ("pose_init", "ends with '_init'"),
    ("pose_state", "ends with '_state'"), ("pose_test", "ends with '_test'"),
    ("torque", "reserved by C99 7.26.2"), ("string_law", "C99 7.26.10"),
    ("mtx", "'mtx_step'"), ("motor_t", "POSIX"), ("min", "Arduino"),
    ("library", "library.json"), ("x" * 46, "at most 45"),
])
def test_names_that_clash_are_refused_with_the_clash_and_a_fix(tmp_path, name, words):
    with pytest.raises(CodegenError, match="cannot be the name") as info:
        generate_c(PoseController(), tmp_path, name=name)
    assert words in str(info.value) and "Fix:" in str(info.value)
    assert list(tmp_path.iterdir()) == []


def test_derived_symbols_stay_within_63_characters():
    name = "x" * codegen.MAX_NAME
    assert codegen.check_identifier(name) == name
    assert len(f"{name}_needs_ieee_double") == 63 and len(f"{name}_init_from_ref") < 63


def test_include_guards_are_unique_per_name(tmp_path):
    generate_c(PoseController(), tmp_path, "Pose")
    generate_c(PoseController(k1=0.5), tmp_path, "POSE")
    guards = {n: re.search(r"#ifndef (\w+)", (tmp_path / f"{n}.h").read_text()).group(1)
              for n in ("Pose", "POSE")}
    assert guards == {"Pose": "FLATCTL_Pose_H", "POSE": "FLATCTL_POSE_H"}


@needs_cc
def test_two_controllers_whose_names_once_clashed_link_together(tmp_path):
    """``p`` and ``p_casadi``, ``trk`` (whose step is trk_step) and ``trk_step_ctl``:
    distinct symbols, one program (and Pose/POSE with identical return-code macros)."""
    for name, c in (("p", PoseController()), ("p_casadi", PoseController(k1=0.5)),
                    ("trk", FlatTracker(kp=2.0, kd=2.0)), ("Pose", PoseController()),
                    ("POSE", PoseController(k2=1.0))):
        generate_c(c, tmp_path, name)
    main = tmp_path / "main.c"
    main.write_text("".join(f'#include "{n}.h"\n' for n in ("p", "p_casadi", "trk", "Pose",
                                                           "POSE"))
                    + "int main(void) { const double x[3] = {-1, 0, 0}, g[3] = {0, 0, 0};\n"
                    "  double u[2]; return p(x, g, u) + p_casadi(x, g, u) + Pose(x, g, u) + "
                    "POSE(x, g, u); }\n")
    sources = [str(tmp_path / f"{n}.c") for n in ("p", "p_casadi", "trk", "Pose", "POSE")]
    done = subprocess.run([CC, *STRICT_C_FLAGS, f"-I{tmp_path}", str(main), *sources, "-o",
                           str(tmp_path / "main"), "-lm"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert subprocess.run([str(tmp_path / "main")]).returncode == 0


# ---------------------------------------------------------------- verification that fails
@needs_cc
def test_check_fails_when_the_law_overflows_for_the_gains(tmp_path, capsys):
    from flatctl.cli import main as cli_main
    status = cli_main(["codegen", "tracker", "--out", str(tmp_path / "o"), "--kp", "1e308",
                       "--kd", "1e308", "--check", "--json"])
    out = capsys.readouterr().out
    data = json.loads(out)                         # valid JSON: no inf/nan tokens
    assert status == 1 and data["check"]["passed"] is False
    assert data["check"]["n_law_nonfinite"] > 0 and data["check"]["n_refused"] > 0
    assert any("overflow double" in f for f in data["check"]["failures"])
    assert "Infinity" not in out and "NaN" not in out


@needs_cc
def test_non_finite_python_rows_must_be_refused_by_c(generated, tmp_path):
    """A C file that gives a command where the law gives none fails verification: the
    range check on the saturation operand removed by hand."""
    directory, _ = generated
    work = tmp_path / "edited"
    shutil.copytree(directory, work)
    src = work / "pose_controller.c"
    text = src.read_text()
    law = text[text.index("static int pose_controller_law0"):text.index("/* ---- entry")]
    gutted = re.sub(r"  bad \|= pose_controller_bad\(a\d+\);\n", "", law)
    src.write_text(text.replace(law, gutted))
    report = verify_c(work, "pose_controller", build_dir=tmp_path / "b", n_random=500)
    assert not report.passed
    assert any("expected return code 6" in f for f in report.failures), report.failures


def test_verify_report_json_is_always_valid():
    rep = codegen.VerifyReport("t", ("law",), 0.0, 0.0, 0.0, 1, 1, "cc", (), False,
                               {"python": [-math.inf, math.nan]}, ("x",))
    text = json.dumps(rep.to_json(), allow_nan=False)
    assert json.loads(text)["worst_input"]["python"] == ["-inf", "nan"]


# ---------------------------------------------------------------- CLI
@needs_cc
def test_cli_codegen_float_with_limits_off(tmp_path, capsys):
    from flatctl.cli import main as cli_main
    status = cli_main(["codegen", "tracker", "--out", str(tmp_path), "--kp", "2", "--kd", "2",
                       "--precision", "float", "--omega-max", "off", "--v-max", "0.8",
                       "--a-max", "1.5", "--check", "--json"])
    data = json.loads(capsys.readouterr().out)
    assert status == 0 and data["precision"] == "float" and data["check"]["passed"]
    params = data["controller"]["params"]
    assert "omega_max" not in params and params["v_max"] == 0.8 and params["a_max"] == 1.5
    assert "float u[2]" in (tmp_path / "tracker.h").read_text()
    with pytest.raises(ModelError, match="cannot be turned off"):
        build_controller("pose", v_max="off")
