"""The build kit of a folder of generated controllers: CMakeLists.txt (add_subdirectory,
CTest), PlatformIO's library.json and README.md describe every controller; the kit never
overwrites someone else's files (a linked kit file included).
"""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from flatctl.codegen import KIT_FILES, find_compiler, generate_c
from flatctl.compile import PoseController
from flatctl.errors import OutputExistsError

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc)")


def _tool(name: str):
    return pytest.mark.skipif(shutil.which(name) is None,
                              reason=f"{name} is not installed: this check is skipped")


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)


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


@pytest.fixture(scope="module")
def pose():
    return PoseController()


def test_a_linked_kit_file_is_not_flatctls_even_if_its_target_is(tmp_path, pose):
    first, second = tmp_path / "first", tmp_path / "second"
    generate_c(pose, first, "p")
    second.mkdir()
    (second / "README.md").symlink_to(first / "README.md")
    before = (first / "README.md").read_bytes()
    with pytest.raises(OutputExistsError, match=r"README\.md exists"):
        generate_c(pose, second, "q")
    generate_c(pose, second, "q", force=True)
    assert (first / "README.md").read_bytes() == before
    assert not (second / "README.md").is_symlink()
