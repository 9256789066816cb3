"""flatctl._files: the one safe file writer -- checked first, all or nothing, no link
followed -- for generated C, its kit and figures.

- the whole set is checked before the first byte: one existing file (or link, a dangling
  one too) refuses all of them, and nothing is written;
- with ``force`` a link is replaced by the file; its target is never touched;
- a full disk (ENOSPC, simulated and, where a tmpfs can be mounted in a private
  namespace, real) leaves no file of the set, no temporary file, and the rerun is not
  refused; overwritten files are put back;
- the writer imports only the standard library and flatctl's errors.
"""

from __future__ import annotations

import errno
import os
import shutil
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import flatctl._files as files
from flatctl._files import write_file, write_files
from flatctl.codegen import KIT_FILES, generate_c
from flatctl.compile import PoseController
from flatctl.errors import InputError, OutputExistsError
from flatctl.planning import Trajectory
from flatctl.plot import plot_trajectory
from flatctl.symbolic import unicycle

GENERATED = ("p.c", "p.h", "p_test.c", "p.json", *KIT_FILES)


def _listing(folder: Path) -> dict[str, bytes]:
    return {p.name: (os.readlink(p).encode() if p.is_symlink() else p.read_bytes())
            for p in sorted(folder.iterdir())}


@pytest.fixture(scope="module")
def pose():
    return PoseController()


@pytest.fixture(scope="module")
def traj():
    return Trajectory(unicycle(), [0.0, 1.0, 2.0], [[0, 0.5, 1], [0, 0, 0], [0, 0, 0]],
                      [[0.5, 0.5, 0.5], [0, 0, 0]])


def test_the_whole_set_is_checked_before_the_first_file(tmp_path):
    (tmp_path / "c.txt").write_text("mine")
    with pytest.raises(OutputExistsError, match=r"c\.txt exists already.*force=True"):
        write_files({tmp_path / "a.txt": "A", tmp_path / "b.bin": b"B",
                     tmp_path / "c.txt": "C"}, force=False)
    assert _listing(tmp_path) == {"c.txt": b"mine"}
    out = write_files({tmp_path / "a.txt": "A", tmp_path / "c.txt": "C"}, force=True)
    assert out == (tmp_path / "a.txt", tmp_path / "c.txt")
    assert _listing(tmp_path) == {"a.txt": b"A", "c.txt": b"C"}


def test_text_is_utf8_and_bytes_are_kept(tmp_path):
    write_files({tmp_path / "t.md": "α ≤ 1\n", tmp_path / "b.bin": bytes(range(256))},
                force=False)
    assert (tmp_path / "t.md").read_bytes() == "α ≤ 1\n".encode()
    assert (tmp_path / "b.bin").read_bytes() == bytes(range(256))


def test_a_folder_in_the_way_or_a_missing_folder_is_an_input_error(tmp_path):
    (tmp_path / "x").mkdir()
    for target, words in ((tmp_path / "x", r"x.*is a folder"),
                          (tmp_path / "nowhere" / "x", r"folder .*nowhere.* does not exist")):
        for force in (False, True):
            with pytest.raises(InputError, match=words):
                write_files({tmp_path / "first": "1", target: "2"}, force=force)
            assert not (tmp_path / "first").exists()


def test_a_path_named_twice_is_refused(tmp_path):
    with pytest.raises(InputError, match="named twice"):
        write_files({tmp_path / "a": "1", str(tmp_path / "." / "a"): "2"}, force=True)
    assert not (tmp_path / "a").exists()


def test_permissions_follow_the_umask_and_a_replaced_file_keeps_its_mode(tmp_path):
    old = os.umask(0o027)
    try:
        new = write_file(tmp_path / "new.txt", "n", force=False)
        kept = tmp_path / "kept.sh"
        kept.write_text("old")
        os.chmod(kept, 0o751)
        write_file(kept, "new", force=True)
        private = write_file(tmp_path / "private", "p", force=False, mode=0o600)
    finally:
        os.umask(old)
    assert stat.S_IMODE(new.stat().st_mode) == 0o640
    assert stat.S_IMODE(kept.stat().st_mode) == 0o751 and kept.read_text() == "new"
    assert stat.S_IMODE(private.stat().st_mode) == 0o600


def test_a_file_created_meanwhile_is_not_clobbered(tmp_path, monkeypatch):
    """Someone creates b.txt between the check and the rename: refused, nothing stays."""
    real = files._write_temporary

    def racing(path, data, mode):
        tmp = real(path, data, mode)
        if path.name == "b.txt":
            path.write_text("theirs")
        return tmp
    monkeypatch.setattr(files, "_write_temporary", racing)
    with pytest.raises(OutputExistsError, match=r"b\.txt was created by someone else"):
        write_files({tmp_path / "a.txt": "A", tmp_path / "b.txt": "B"}, force=False)
    assert _listing(tmp_path) == {"b.txt": b"theirs"}


def test_a_dangling_link_is_refused_without_force_and_replaced_with_it(tmp_path, pose):
    out, outside = tmp_path / "out", tmp_path / "outside"
    out.mkdir()
    outside.mkdir()
    (out / "p.c").symlink_to(outside / "planted.c")            # dangling, points outside
    with pytest.raises(OutputExistsError, match=r"p\.c exists"):
        generate_c(pose, out, "p")
    assert list(outside.iterdir()) == [] and _listing(out) == {"p.c": str(outside /
                                                                           "planted.c").encode()}
    generate_c(pose, out, "p", force=True)
    assert list(outside.iterdir()) == []                        # the target never written
    assert not (out / "p.c").is_symlink() and "p_K1" in (out / "p.c").read_text()
    assert sorted(_listing(out)) == sorted(GENERATED)


def test_with_force_a_link_is_replaced_and_its_target_untouched(tmp_path, pose):
    out, victim = tmp_path / "out", tmp_path / "victim.h"
    out.mkdir()
    victim.write_text("precious\n")
    (out / "p.h").symlink_to(victim)
    with pytest.raises(OutputExistsError, match=r"p\.h exists"):
        generate_c(pose, out, "p")
    generate_c(pose, out, "p", force=True)
    assert victim.read_text() == "precious\n"
    assert not (out / "p.h").is_symlink() and "#ifndef" in (out / "p.h").read_text()


def test_a_figure_is_never_written_through_a_link(tmp_path, traj):
    victim, link = tmp_path / "victim.png", tmp_path / "plan.png"
    victim.write_bytes(b"precious")
    link.symlink_to(victim)
    with pytest.raises(OutputExistsError, match=r"plan\.png exists.*overwrite=True"):
        plot_trajectory(traj, path=link)
    dangling = tmp_path / "dangling.png"
    dangling.symlink_to(tmp_path / "nowhere.png")
    with pytest.raises(OutputExistsError, match=r"dangling\.png exists"):
        plot_trajectory(traj, path=dangling)
    assert not (tmp_path / "nowhere.png").exists()
    plot_trajectory(traj, path=link, overwrite=True)
    assert victim.read_bytes() == b"precious"
    assert not link.is_symlink() and link.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _fail_on(monkeypatch, name: str, call: int, err: int = errno.ENOSPC):
    """Make ``os.<name>`` inside the writer raise ``err`` on its ``call``-th use."""
    real, count = getattr(os, name), [0]

    def failing(*args, **kwargs):
        count[0] += 1
        if count[0] == call:
            raise OSError(err, os.strerror(err))
        return real(*args, **kwargs)
    monkeypatch.setattr(files.os, name, failing)


@pytest.mark.parametrize("name, call", [("write", 1), ("write", 4), ("fsync", 6),
                                        ("link", 3), ("link", 7)])
def test_a_full_disk_leaves_nothing_and_the_rerun_is_not_refused(tmp_path, pose, monkeypatch,
                                                                 name, call):
    with monkeypatch.context() as m:
        _fail_on(m, name, call)
        with pytest.raises(InputError, match=r"p.*No space left on device.*nothing was "
                                             r"written.*Fix: free space"):
            generate_c(pose, tmp_path, "p")
    assert _listing(tmp_path) == {}                      # no file, no temporary file
    generate_c(pose, tmp_path, "p")                       # the rerun, without force
    assert sorted(_listing(tmp_path)) == sorted(GENERATED)


def test_a_failure_while_overwriting_puts_every_old_file_back(tmp_path, pose, monkeypatch):
    generate_c(pose, tmp_path, "p")
    before = _listing(tmp_path)
    with monkeypatch.context() as m:
        _fail_on(m, "replace", 5, errno.EIO)              # after four files were replaced
        with pytest.raises(InputError, match="Input/output error"):
            generate_c(PoseController(k1=0.9), tmp_path, "p", force=True)
    assert _listing(tmp_path) == before
    generate_c(PoseController(k1=0.9), tmp_path, "p", force=True)
    assert "p_K1 = 0.9;" in (tmp_path / "p.c").read_text()


def test_a_figure_on_a_full_disk_leaves_no_truncated_image(tmp_path, traj, monkeypatch):
    with monkeypatch.context() as m:
        _fail_on(m, "write", 1)
        with pytest.raises(InputError, match=r"plan\.png.*No space left"):
            plot_trajectory(traj, path=tmp_path / "plan.png")
    assert _listing(tmp_path) == {}
    plot_trajectory(traj, path=tmp_path / "plan.png")
    assert (tmp_path / "plan.png").read_bytes()[:4] == b"\x89PNG"


_FULL_DISK = """
import os, sys
from pathlib import Path
from flatctl.codegen import generate_c
from flatctl.compile import PoseController
from flatctl.errors import InputError
from flatctl.planning import Trajectory
from flatctl.plot import plot_trajectory
from flatctl.symbolic import unicycle
mnt = Path(sys.argv[1])
try:
    generate_c(PoseController(backend="vm"), mnt, "p")
except InputError as exc:
    print("codegen:", "No space left" in str(exc))
print("left:", sorted(os.listdir(mnt)))
traj = Trajectory(unicycle(), [0.0, 1.0], [[0, 1], [0, 0], [0, 0]], [[1, 1], [0, 0]])
os.mkdir(mnt / "figs")
try:
    plot_trajectory(traj, path=mnt / "figs" / "plan.png")
except InputError as exc:
    print("plot:", "No space left" in str(exc))
print("figs:", sorted(os.listdir(mnt / "figs")))
os.system(f"mount -o remount,size=4m {mnt}")
generate_c(PoseController(backend="vm"), mnt, "p")
plot_trajectory(traj, path=mnt / "figs" / "plan.png")
print("rerun:", sorted(os.listdir(mnt)), sorted(os.listdir(mnt / "figs")))
"""


def test_a_real_full_disk_leaves_nothing_half_written(tmp_path):
    """A 24 KiB tmpfs in a private mount namespace: the seven files need about 48 KiB."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    script = tmp_path / "full_disk.py"
    script.write_text(_FULL_DISK)
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", 'mount -t tmpfs tmpfs "$1"', "sh",
                            str(mnt)], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("cannot mount a tmpfs in a private namespace here")
    shell = textwrap.dedent("""
        set -e
        mount -t tmpfs -o size=24k tmpfs "$1"
        exec "$2" "$3" "$1"
    """)
    done = subprocess.run(["unshare", "-rm", "sh", "-c", shell, "sh", str(mnt),
                           sys.executable, str(script)], capture_output=True, text=True,
                          timeout=600, env={**os.environ, "MPLBACKEND": "Agg"})
    assert done.returncode == 0, done.stderr
    lines = dict(line.split(": ", 1) for line in done.stdout.splitlines())
    assert lines["codegen"] == "True" and lines["left"] == "[]"
    assert lines["plot"] == "True" and lines["figs"] == "[]"
    assert lines["rerun"] == f"{sorted([*GENERATED, 'figs'])} ['plan.png']"


def test_the_writer_imports_only_the_standard_library_and_the_errors():
    source = Path(files.__file__).read_text()
    imports = [ln.split()[1] for ln in source.splitlines() if ln.startswith(("import ",
                                                                            "from "))]
    assert {i for i in imports if i.startswith(".")} == {".errors"}
    assert all(i.split(".")[0] in sys.stdlib_module_names or i in ("__future__", ".errors")
               for i in imports), imports
