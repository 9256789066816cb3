"""Which names generated C may carry (flatctl._c._names): names that clash with C,
POSIX, Arduino or flatctl's own derived symbols are refused with the clash and a fix;
derived symbols stay within 63 characters; include guards are unique; controllers whose
names once clashed link into one program.
"""

from __future__ import annotations

import re
import subprocess

import pytest

import flatctl.codegen as codegen
from flatctl.codegen import STRICT_C_FLAGS, find_compiler, generate_c
from flatctl.compile import FlatTracker, PoseController
from flatctl.errors import CodegenError

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc): the "
                              "generated C cannot be built here")


@pytest.mark.parametrize("name", ["main", "int", "sin", "double", "class", "1st", "a-b",
                                  "_hidden", "two__underscores", "casadi_pose", "", "x" * 46,
                                  "isfinite", "NAN"])
def test_bad_names_are_codegenerrors_and_write_nothing(tmp_path, name):
    with pytest.raises(CodegenError, match="cannot be the name"):
        generate_c(PoseController(), tmp_path, name=name)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("name, words", [
    # sinf and stdin are macros of glibc's own headers (read from them; see
    # tests/e2e/test_hostile_inputs.py), which the message says before the library
    ("sinf", "macro of the C headers"), ("sqrtf", "C standard library"),
    ("float_t", "C standard library"), ("y0", "POSIX"), ("j0", "POSIX"), ("gamma", "POSIX"),
    ("read", "POSIX"), ("write", "POSIX"), ("index", "POSIX"), ("stdin", "macro of the C headers"),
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
