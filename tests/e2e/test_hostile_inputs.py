"""Hostile and odd inputs on the surfaces added in 0.2: the build kit from planted sidecars,
names the kit or the headers cannot carry (checked against the headers themselves), jobs
sized before any allocation, output folders proven writable, interrupted sweeps, and hostile
inputs -- each with the inputs that once got through and more of the same kinds."""

import json
import os
import re
import shutil
import subprocess
import sys

import numpy as np
import pytest

import flatctl as fc
from flatctl.cli import main
from flatctl.errors import CodegenError, FlatctlWarning, InputError, ModelError

from _support import EXAMPLES

PLANTED = "double)\nexecute_process(COMMAND touch PWNED)\n#"


def run(capsys, *argv):
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


# ---------------------------------------------------------------- the kit
@pytest.fixture
def folder_with_pose(tmp_path, capsys):
    out = tmp_path / "kit"
    assert main(["codegen", "pose", "--out", str(out), "--name", "pose_ctl"]) == 0
    capsys.readouterr()
    return out


def _kit_text(out):
    return "".join((out / f).read_text() for f in ("CMakeLists.txt", "library.json",
                                                     "README.md"))


@pytest.mark.parametrize("field, value", [
    ("precision", PLANTED),
    ("name", "evil\n)execute_process(COMMAND touch PWNED)#"),
    ("readme", "# hi\n```cmake\nexecute_process(COMMAND touch PWNED)\n```"),
    ("precision", "float]"),
])
def test_a_planted_sidecar_never_reaches_the_kit(folder_with_pose, capsys, field, value):
    out = folder_with_pose
    good = json.loads((out / "pose_ctl.json").read_text())
    evil = {**good, "name": "evil", field: value}
    (out / "evil.json").write_text(json.dumps(evil))
    shutil.copy(out / "pose_ctl.c", out / "evil.c")
    shutil.copy(out / "pose_ctl.h", out / "evil.h")
    with pytest.warns(FlatctlWarning, match=r"evil.json is left out of the folder's build kit"):
        status = main(["codegen", "pose", "--out", str(out), "--name", "pose_ctl",
                       "--force"])
    assert status == 0
    kit = _kit_text(out)
    assert "execute_process" not in kit and "PWNED" not in kit and "evil" not in kit
    assert "pose_ctl" in kit


def test_a_sidecar_whose_files_do_not_match_its_digest_is_left_out(folder_with_pose, capsys):
    out = folder_with_pose
    good = json.loads((out / "pose_ctl.json").read_text())
    (out / "other.json").write_text(json.dumps(dict(good, name="other")))
    (out / "other.c").write_text("int other(void) { return 0; } /* not what was recorded */\n")
    shutil.copy(out / "pose_ctl.h", out / "other.h")
    with pytest.warns(FlatctlWarning, match=r"other.json is left out.*(digest|SHA-256)"):
        assert main(["codegen", "pose", "--out", str(out), "--name", "pose_ctl",
                     "--force"]) == 0
    assert "other.c" not in (out / "CMakeLists.txt").read_text()
    assert "add_library(other" not in (out / "CMakeLists.txt").read_text()


def test_markdown_in_checked_fields_is_escaped():
    from flatctl.codegen._kit_readme import escape_markdown
    assert escape_markdown("a|b*c_d`e<f>") == r"a\|b\*c\_d\`e\<f\>"


# ---------------------------------------------------------------- names
CMAKE_RESERVED = ("all", "clean", "help", "install", "test", "package", "depend", "m")
HEADER_NAMES = ("DBL_MAX", "FLT_EPSILON", "SIZE_MAX", "UINT64_C", "INT32_MAX", "FP_NORMAL",
                "SIGINT", "SIG_DFL", "LC_ALL", "E2BIG", "EAGAIN", "EOF", "NAN", "HUGE_VAL",
                "SEEK_SET", "BUFSIZ", "errno", "ENOMEM", "SIGTERM", "LC_NUMERIC")


@pytest.mark.parametrize("name", CMAKE_RESERVED)
def test_cmake_reserved_names_and_m_are_refused(name):
    from flatctl.codegen import check_identifier
    with pytest.raises(CodegenError, match=r"CMake reserves|libm|reserved"):
        check_identifier(name)


@pytest.mark.parametrize("name", HEADER_NAMES)
def test_macros_of_the_headers_are_refused(name):
    from flatctl.codegen import check_identifier
    with pytest.raises(CodegenError, match=r"cannot be the name|refused|reserved|macro"):
        check_identifier(name)


def _compiler():
    from flatctl.codegen import find_compiler
    return find_compiler()


@pytest.mark.skipif(_compiler() is None, reason="no C compiler")
def test_the_macro_list_is_the_headers_own(tmp_path):
    """Every letter-initial macro the host's headers define (cc -dM -E) that could clash is
    refused: the list was built from the headers themselves and still covers them."""
    from flatctl._c._header_macros import HEADER_MACROS
    src = tmp_path / "h.c"
    src.write_text("".join(f"#include <{h}>\n" for h in (
        "float.h", "math.h", "stdint.h", "string.h", "stdio.h", "signal.h", "locale.h",
        "errno.h")))
    out = subprocess.run([_compiler(), "-std=c99", "-dM", "-E", str(src)], capture_output=True,
                         text=True, check=True).stdout
    names = {m.group(1) for m in re.finditer(r"^#define ([A-Za-z]\w*)", out, re.M)}
    missing = sorted(n for n in names if n not in HEADER_MACROS)
    assert not missing, missing[:20]


# ---------------------------------------------------------------- job sizes
@pytest.mark.parametrize("argv, fits", [
    (["sweep", "pose", "--seeds", "1000000000"], r"at most \d+ runs"),
    (["sweep", "pose", "--starts", "1000000000"], r"at most \d+ starts"),
    (["sweep", "pose", "--grid", "k1=0:1:1000", "--grid", "k2=0:1:1000", "--grid",
      "k3=0:1:1000"], r"at most \d+ runs"),
    (["compare", "extended-unicycle", "--horizon", "1000000"], r"--horizon <= 200"),
    (["compare", "extended-unicycle", "--seeds", "1000000000"], r"at most --seeds \d+"),
    (["simulate", str(EXAMPLES / "hovercraft.toml"), "--law", "mpc", "--horizon", "100000"],
     r"--horizon <= 200"),
    (["simulate", "pose", "--monte-carlo", "1000000000"], r"at most \d+ runs"),
])
def test_jobs_too_big_are_refused_with_the_largest_that_fits(capsys, argv, fits):
    status, _, err = run(capsys, *argv)
    assert status == 2 and re.search(fits, err), err
    assert "MemoryError" not in err and "Traceback" not in err


def test_the_mpc_horizon_is_capped_in_python():
    from flatctl.trackers.mpc import MAX_HORIZON
    eu = fc.extended_unicycle()
    ref = fc.plan(eu, [0, 0, 0.5, 0], [2, 0, 0.5, 0], N=10, bounds={"a": (-1, 1)})
    with pytest.raises((InputError, ModelError), match=rf"{MAX_HORIZON}"):
        fc.mpc_tracker(eu, ref, [1] * 4, [1, 1], N=MAX_HORIZON + 1, dt=0.01)


# ---------------------------------------------------------------- output folders
@pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs /proc")
@pytest.mark.parametrize("argv", [
    ["sweep", "pose", "--seeds", "2", "--out", "/proc/self/flatctl-x.nc"],
    ["plan", "unicycle", "--x0", "0,0,0", "--xf", "1,0,0", "--plot", "/proc/self/x.png"],
])
def test_an_unwritable_folder_is_refused_before_any_work(capsys, argv):
    status, out, err = run(capsys, *argv)
    assert status == 2 and "is not writable" in err and "Fix: choose a writable" in err
    assert out == ""


def test_an_interrupted_sweep_counts_what_never_ran_as_not_run():
    from flatctl.sim._sweepdata import _failed
    from flatctl.sim._sweepjobs import STATUS
    status = np.array([STATUS[s] for s in ("ok", "error", "not_run", "not_run", "ok",
                                           "non_finite")], dtype=np.int8)
    assert _failed(status) == 2       # error and non_finite; never the runs not started


def test_ctrl_c_after_the_outputs_is_ignored():
    import signal

    from flatctl.cli._edges import outputs_complete
    before = signal.getsignal(signal.SIGINT)
    try:
        outputs_complete()
        assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGINT, before)


# ---------------------------------------------------------------- hostile inputs
@pytest.mark.parametrize("depth, ok", [(32, False), (100_000, False)])
def test_deeply_nested_reference_json_is_refused(tmp_path, capsys, depth, ok):
    path = tmp_path / "deep.json"
    path.write_text("[" * depth + "]" * depth)
    status, _, err = run(capsys, "simulate", str(EXAMPLES / "hovercraft.toml"), "--law",
                         "tracker", "--poles", "-1,-2", "--reference", str(path))
    assert status == 2 and "Traceback" not in err and "RecursionError" not in err
    assert "nests brackets" in err or "trajectory document" in err


@pytest.mark.parametrize("directory", [None, b"g5", "g\x00", "", 5])
def test_generate_c_checks_its_directory(directory):
    with pytest.raises(InputError, match="directory"):
        fc.generate_c(fc.PoseController(), directory, "pose_ctl")


@pytest.mark.parametrize("force", ["no", "", 1, 0, None, "False"])
def test_force_must_be_a_bool(tmp_path, force):
    with pytest.raises(InputError, match="force must be True or False"):
        fc.generate_c(fc.PoseController(), tmp_path, "pose_ctl", force=force)


@pytest.mark.parametrize("value, match", [
    ("1e-320", r"subnormal|smallest|normal"), ("1_0", r"no underscores"),
    ("0x10", r"no underscores or hexadecimal"), ("1e400", r"finite|not a"),
])
def test_cli_numbers_are_plain_decimals_and_positive_values_normal(capsys, value, match):
    status, _, err = run(capsys, "simulate", str(EXAMPLES / "mass_spring_damper.toml"),
                         "--param", f"k={value}")
    assert status == 2 and re.search(match, err), err


def test_a_subnormal_positive_parameter_is_refused_in_python():
    msd = fc.load_model(EXAMPLES / "mass_spring_damper.toml").system
    with pytest.raises(ModelError, match="normal"):
        msd.with_values({"k": 1e-320, "c": 1.0})


def test_a_dask_sweep_listens_on_loopback_only():
    """Held from before: the local Dask cluster binds its listeners to 127.0.0.1."""
    from flatctl.sim import _engines
    with open(_engines.__file__, encoding="utf-8") as f:
        src = f.read()
    assert 'host="127.0.0.1"' in src and "0.0.0.0" not in src


if sys.platform == "win32":  # pragma: no cover
    pytest.skip("POSIX paths", allow_module_level=True)
