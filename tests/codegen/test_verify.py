"""flatctl.codegen.verify_c: generated C against the Python law, a check that can fail (a
wrong constant, a C file that gives a command where the law gives none), with a clear
error without a compiler, the files or the right controller.
"""

from __future__ import annotations

import json
import re
import shutil

import pytest
import sympy as sp

import flatctl as fc
from flatctl.codegen import find_compiler, generate_c, verify_c
from flatctl.compile import PoseController, compile_law
from flatctl.errors import CodegenError
from flatctl.laws import FeedbackLaw
from flatctl.symbolic import wrap_angle

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc): the "
                              "generated C cannot be built here")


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


@pytest.mark.parametrize("kwargs, match", [(dict(n_random=-5), "n_random must be"),
                                           (dict(n_random="5"), "n_random must be"),
                                           (dict(flags="-O2"), "flags must be a sequence")])
def test_verify_c_refuses_malformed_options(tmp_path, kwargs, match):
    generate_c(fc.PoseController(), tmp_path, "pose")
    with pytest.raises(CodegenError, match=match):
        verify_c(tmp_path, "pose", **kwargs)
