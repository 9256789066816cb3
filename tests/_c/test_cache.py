"""The cache of built libraries: only its owner can fill it, and damage it repairs.

Fault injection on the cache of :func:`flatctl._c.build_shared`: truncated, empty,
garbage, folder, link, FIFO, loose-mode and foreign entries are rebuilt before anything
loads them; a planted library's constructor never runs; swapped pose and rollout
libraries (even with a forged record) never give another law's numbers; an unusable cache
falls back to a private folder with one warning; stale build folders are removed; a
library built once is reused from disk.

Every fault-injection test uses its own cache folder (``FLATCTL_CACHE_DIR`` = a fresh
``tmp_path``), so no library of another test -- and no path the dynamic loader has seen --
is reused. Libraries meant to be loaded after damage are built by a child process (once
per module) and copied into the test's folder, so that this process loads them for the
first time after the damage.
"""

from __future__ import annotations

import hashlib
import os
import shutil
import stat
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import numpy as np
import pytest

import flatctl._c as fcc
import flatctl.compile as fcomp
from flatctl._c import _cache, build_shared, cache_dir, find_compiler, load_shared
from flatctl.compile import PoseController, clear_caches, reference_function
from flatctl.errors import CodegenError
from flatctl.sim import simulate
from flatctl.sim._rollout import clear_rollout_cache
from flatctl.symbolic import unicycle

pytestmark = pytest.mark.skipif(find_compiler() is None, reason="needs a C compiler")

ROOT_USER = hasattr(os, "getuid") and os.getuid() == 0
#: A user id that is not ours (nobody), for entries of another user (chown needs root).
OTHER_UID = 65534
#: States where the clip and the scale pose laws give different commands (both limits hit).
FAR = np.array([[-4.0, 3.0, 0.3], [5.0, -2.0, 2.5], [-3.0, -3.0, -1.0]])


def _c_source(value: int) -> str:
    return f"int flatctl_test_{value}(void) {{ return {value}; }}\n"


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A fresh cache folder for this test; the process's loaded-law caches cleared."""
    root = tmp_path / "cache"
    monkeypatch.setenv("FLATCTL_CACHE_DIR", str(root))
    clear_caches()
    clear_rollout_cache()
    yield root
    clear_caches()
    clear_rollout_cache()


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _replace(path: Path, data: bytes) -> None:
    """Put ``data`` at ``path`` as a new file (never rewriting a file in place: a library
    mapped by this process must not change under it)."""
    tmp = path.with_name(path.name + ".new")
    tmp.write_bytes(data)
    os.chmod(tmp, 0o700)
    os.replace(tmp, path)


def _child(code: str, root: Path, **env) -> subprocess.CompletedProcess:
    """Run ``code`` in a fresh Python with the cache folder ``root``."""
    full = {**os.environ, "FLATCTL_CACHE_DIR": str(root), **env}
    return subprocess.run([sys.executable, "-c", textwrap.dedent(code)], env=full,
                          capture_output=True, text=True, timeout=600)


def _libraries(root: Path, prefix: str) -> list[Path]:
    return sorted((root / "compiled").glob(f"{prefix}*.so"))


def test_cache_folders_and_files_are_private_whatever_the_umask(cache):
    old = os.umask(0)
    try:
        lib = build_shared(_c_source(1), "flatctl_test")
    finally:
        os.umask(old)
    for folder in (cache, cache / "compiled"):
        assert stat.S_IMODE(os.lstat(folder).st_mode) == 0o700
    assert stat.S_IMODE(os.lstat(lib).st_mode) == 0o700
    record = lib.with_name(lib.name + ".sha256")
    assert stat.S_IMODE(os.lstat(record).st_mode) == 0o600
    assert record.read_text() == f"{_sha(lib)}  {lib.name}\n"
    assert lib.parent == cache / "compiled" and cache_dir() == cache


def test_a_cached_library_is_reused_untouched(cache):
    lib = build_shared(_c_source(2), "flatctl_test")
    before = os.lstat(lib)
    assert build_shared(_c_source(2), "flatctl_test") == lib
    after = os.lstat(lib)
    assert (after.st_ino, after.st_mtime_ns) == (before.st_ino, before.st_mtime_ns)


def _truncate(lib):
    _replace(lib, lib.read_bytes()[: lib.stat().st_size // 2])


def _empty(lib):
    _replace(lib, b"")


def _garbage(lib):
    _replace(lib, np.random.default_rng(0).bytes(lib.stat().st_size))


def _folder(lib):
    lib.unlink()
    (lib / "inner").mkdir(parents=True)


def _link(lib):
    good = lib.with_name("elsewhere.so")
    shutil.copy2(lib, good)
    lib.unlink()
    lib.symlink_to(good)


def _fifo(lib):
    lib.unlink()
    os.mkfifo(lib)


def _group_writable(lib):
    os.chmod(lib, 0o770)


def _record_garbage(lib):
    lib.with_name(lib.name + ".sha256").write_text("0" * 64 + "  " + lib.name + "\n")


def _record_missing(lib):
    lib.with_name(lib.name + ".sha256").unlink()


def _record_of_another_name(lib):
    rec = lib.with_name(lib.name + ".sha256")
    rec.write_text(rec.read_text().replace(lib.name, "flatctl_other.so"))


def _foreign_owner(lib):
    os.chown(lib, OTHER_UID, OTHER_UID)


DAMAGE = [_truncate, _empty, _garbage, _folder, _link, _fifo, _group_writable,
          _record_garbage, _record_missing, _record_of_another_name,
          pytest.param(_foreign_owner, marks=pytest.mark.skipif(
              not ROOT_USER, reason="giving a file to another user needs root"))]


@pytest.mark.parametrize("damage", DAMAGE)
def test_a_damaged_or_foreign_entry_is_rebuilt_before_use(cache, damage):
    lib = build_shared(_c_source(3), "flatctl_test")
    good = _sha(lib)
    damage(lib)
    assert not _cache.verified(lib)            # detected without loading (and removed)
    again = build_shared(_c_source(3), "flatctl_test")
    st = os.lstat(again)
    assert again == lib and stat.S_ISREG(st.st_mode) and stat.S_IMODE(st.st_mode) == 0o700
    assert st.st_uid == os.getuid() and _sha(again) == good and _cache.verified(again)


@pytest.mark.skipif(ROOT_USER, reason="root reads a file of mode 000")
def test_an_unreadable_entry_is_rebuilt(cache):
    lib = build_shared(_c_source(4), "flatctl_test")
    good = _sha(lib)
    os.chmod(lib, 0)
    assert _sha(build_shared(_c_source(4), "flatctl_test")) == good


def test_a_planted_library_never_runs(cache, tmp_path, monkeypatch):
    """Another user's library at the very path of ours: its constructor must not run."""
    marker = tmp_path / "planted-ran"
    monkeypatch.setenv("FLATCTL_TEST_MARKER", str(marker))
    source = _c_source(5)
    lib = build_shared(source, "flatctl_test")
    evil = tmp_path / "evil.c"
    evil.write_text(textwrap.dedent("""
        #include <stdio.h>
        #include <stdlib.h>
        __attribute__((constructor)) static void planted(void) {
          FILE *f = fopen(getenv("FLATCTL_TEST_MARKER"), "w");
          if (f) { fputs("ran", f); fclose(f); }
        }
        int flatctl_test_5(void) { return 666; }
        """))
    built = tmp_path / "evil.so"
    subprocess.run([find_compiler(), "-shared", "-fPIC", str(evil), "-o", str(built)],
                   check=True)
    # the test of the test: loading the planted file does write the marker
    subprocess.run([sys.executable, "-c", f"import ctypes; ctypes.CDLL({str(built)!r})"],
                   check=True, env={**os.environ, "FLATCTL_TEST_MARKER": str(marker) + "x"})
    assert Path(str(marker) + "x").exists()
    _replace(lib, built.read_bytes())
    loaded, _ = load_shared(source, "flatctl_test", ["flatctl_test_5"])
    assert loaded.flatctl_test_5() == 5
    assert not marker.exists()


def test_a_library_without_the_expected_symbols_is_rebuilt(cache):
    """Even with a record that matches (a swap the hash cannot see), the identity-bearing
    symbols decide: a library lacking them is removed and rebuilt."""
    a = build_shared(_c_source(6), "flatctl_test")
    b = build_shared(_c_source(7), "flatctl_test")
    _replace(a, b.read_bytes())
    a.with_name(a.name + ".sha256").write_text(f"{_sha(a)}  {a.name}\n")   # forged record
    assert _cache.verified(a)
    loaded, path = load_shared(_c_source(6), "flatctl_test", ["flatctl_test_6"])
    assert loaded.flatctl_test_6() == 6 and os.path.samefile(path, a)


def test_a_library_that_cannot_be_made_right_is_a_codegen_error(cache, monkeypatch):
    with pytest.raises(CodegenError, match=r"does not export \['flatctl_missing'\]"):
        load_shared(_c_source(8), "flatctl_test", ["flatctl_missing"])


_BUILD_POSES = """
    from flatctl.compile import PoseController
    PoseController(); PoseController(saturation="scale")
"""


def _built_once(tmp_path_factory, code: str) -> Path:
    """A cache folder that a child process filled by running ``code`` (once per module)."""
    root = tmp_path_factory.mktemp("built") / "cache"
    done = _child(code, root)
    assert done.returncode == 0, done.stderr
    return root


def _copy_cache(built: Path, root: Path) -> None:
    """The child's libraries as this test's cache: copied with their modes and records,
    at paths this process has never loaded."""
    shutil.copytree(built, root, symlinks=True)


@pytest.fixture(scope="module")
def built_poses(tmp_path_factory):
    """The clip and the scale pose libraries, built by a child process."""
    return _built_once(tmp_path_factory, _BUILD_POSES)


def _pose_libraries(root: Path, built: Path) -> tuple[Path, Path]:
    _copy_cache(built, root)
    clip, scale = _libraries(root, "flatctl_pose_")
    return clip, scale


def _swap(a: Path, b: Path, records: str) -> None:
    """Swap two libraries; ``records``: 'kept', 'swapped' or 'forged' (matching)."""
    da, db = a.read_bytes(), b.read_bytes()
    _replace(a, db)
    _replace(b, da)
    ra, rb = (p.with_name(p.name + ".sha256") for p in (a, b))
    if records == "swapped":
        ta, tb = ra.read_text(), rb.read_text()
        ra.write_text(tb)
        rb.write_text(ta)
    elif records == "forged":
        ra.write_text(f"{_sha(a)}  {a.name}\n")
        rb.write_text(f"{_sha(b)}  {b.name}\n")


@pytest.mark.parametrize("records", ["kept", "swapped", "forged"])
def test_swapped_clip_and_scale_libraries_never_give_the_other_law(cache, built_poses,
                                                                  records):
    libs = _pose_libraries(cache, built_poses)
    _swap(*libs, records)
    wanted = {}
    for saturation in ("clip", "scale"):
        pose = PoseController(saturation=saturation)
        assert pose.backend == "c"
        want = wanted[saturation] = reference_function(pose.law, pose.params)(
            FAR, np.zeros((3, 3)))
        np.testing.assert_allclose(pose.batch(FAR), want, rtol=1e-12, atol=1e-12)
        got = np.array([pose(x) for x in FAR])
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    assert np.abs(wanted["clip"] - wanted["scale"]).max() > 0.1   # the laws differ there


_BUILD_ROLLOUTS = """
    from flatctl.compile import PoseController
    from flatctl.sim import simulate
    from flatctl.symbolic import unicycle
    for dt in (0.01, 0.02):
        simulate(unicycle(), PoseController(), [-1.0, 0.5, 0.0], tf=1.0, dt=dt, backend="c")
"""


@pytest.fixture(scope="module")
def built_rollouts(tmp_path_factory):
    """The rollouts of dt = 0.01 and 0.02 (and the pose law), built by a child process."""
    return _built_once(tmp_path_factory, _BUILD_ROLLOUTS)


@pytest.mark.parametrize("records", ["kept", "forged"])
def test_swapped_rollout_libraries_are_rebuilt(cache, built_rollouts, records):
    _copy_cache(built_rollouts, cache)
    rollouts = [p for p in _libraries(cache, "rollout_") if b"_4096\x00" in p.read_bytes()]
    assert len(rollouts) == 2, rollouts      # the chunks of dt = 0.01 and of dt = 0.02
    _swap(*rollouts, records)
    sys_, pose = unicycle(), PoseController()
    for dt in (0.01, 0.02):
        c = simulate(sys_, pose, [-1.0, 0.5, 0.0], tf=1.0, dt=dt, backend="c")
        vm = simulate(sys_, pose, [-1.0, 0.5, 0.0], tf=1.0, dt=dt, backend="vm")
        assert c.backend == "c" and c.states.shape == vm.states.shape
        np.testing.assert_allclose(c.states, vm.states, rtol=1e-9, atol=1e-12)


def test_a_truncated_library_never_reaches_the_loader(cache, built_poses):
    """In place, as a crash mid-copy leaves it: loading it would be SIGBUS."""
    for lib in _pose_libraries(cache, built_poses):
        with open(lib, "r+b") as fh:
            fh.truncate(lib.stat().st_size // 3)
    done = _child("""
        import numpy as np
        from flatctl.compile import PoseController
        print(PoseController()(np.array([-1.0, 0.0, 0.0])).tolist())
    """, cache)
    assert done.returncode == 0, (done.returncode, done.stderr)
    assert done.stdout.strip() == "[0.4, 0.0]"


def _one_fallback(record: list) -> tuple[Path, str]:
    """The private folder the one fallback warning names, and the warning."""
    texts = [str(w.message) for w in record if "cannot be used" in str(w.message)]
    assert len(texts) == 1, texts
    assert "FLATCTL_CACHE_DIR" in texts[0] and "Fix:" in texts[0]
    return Path(texts[0].split("temporary folder ")[1].split(" instead")[0]), texts[0]


def _build_two(root: Path) -> tuple[list, Path, Path]:
    with warnings.catch_warnings(record=True) as record:
        warnings.simplefilter("always")
        a = build_shared(_c_source(11), "flatctl_test")
        b = build_shared(_c_source(12), "flatctl_test")
    return record, a, b


def test_a_cache_writable_by_others_falls_back_with_one_warning(cache):
    cache.mkdir(mode=0o700)
    os.chmod(cache, 0o770)
    record, a, b = _build_two(cache)
    private, text = _one_fallback(record)
    assert str(cache) in text and "writable by others" in text
    assert a.parent == b.parent == private and stat.S_IMODE(os.lstat(private).st_mode) == 0o700
    assert not (cache / "compiled").exists()


def test_a_cache_in_a_folder_others_may_write_falls_back(tmp_path, monkeypatch):
    shared = tmp_path / "shared"
    shared.mkdir()
    os.chmod(shared, 0o777)                     # no sticky bit: others could rename ours
    monkeypatch.setenv("FLATCTL_CACHE_DIR", str(shared / "cache"))
    record, a, _ = _build_two(shared / "cache")
    private, text = _one_fallback(record)
    assert private == a.parent and "writable by others" in text


@pytest.mark.skipif(not ROOT_USER, reason="a folder of another user needs root")
def test_a_cache_of_another_user_falls_back(cache):
    cache.mkdir(mode=0o700)
    os.chown(cache, OTHER_UID, OTHER_UID)
    record, a, _ = _build_two(cache)
    private, text = _one_fallback(record)
    assert private == a.parent and f"belongs to user id {OTHER_UID}" in text


def test_an_unwritable_cache_falls_back_with_one_warning(cache, monkeypatch):
    """A cache that refuses writes (read-only, full, a permission lost mid-way): every
    install fails there, and the build goes to the private folder, warned once."""
    real = _cache.install

    def refuse(built, library):
        if library.parent == cache / "compiled":
            raise PermissionError(13, "Permission denied", str(library))
        return real(built, library)
    monkeypatch.setattr(_cache, "install", refuse)
    record, a, b = _build_two(cache)
    private, text = _one_fallback(record)
    assert a.parent == b.parent == private and "Permission denied" in text


_READ_ONLY = """
    set -e
    mount -t tmpfs -o size=16m tmpfs "$1"
    mkdir -m 700 "$1/cache"
    mount -o remount,ro "$1"
    exec "$2" -c "$3"
"""


def test_a_read_only_cache_on_a_real_mount_falls_back(tmp_path):
    """A read-only file system (a tmpfs in a private mount namespace)."""
    if shutil.which("unshare") is None:
        pytest.skip("no unshare")
    mnt = tmp_path / "mnt"
    mnt.mkdir()
    code = textwrap.dedent(f"""
        import os, warnings
        os.environ["FLATCTL_CACHE_DIR"] = {str(mnt / "cache")!r}
        import numpy as np
        with warnings.catch_warnings(record=True) as w:
            warnings.simplefilter("always")
            from flatctl.compile import PoseController
            u = PoseController()(np.array([-1.0, 0.0, 0.0]))
        print(sum("cannot be used" in str(x.message) for x in w), u.tolist())
    """)
    probe = subprocess.run(["unshare", "-rm", "sh", "-c", "mount -t tmpfs tmpfs \"$1\"", "sh",
                            str(mnt)], capture_output=True)
    if probe.returncode != 0:
        pytest.skip("cannot mount a tmpfs in a private namespace here")
    done = subprocess.run(["unshare", "-rm", "sh", "-c", _READ_ONLY, "sh", str(mnt),
                           sys.executable, code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[0] == "1" and "[0.4, 0.0]" in done.stdout


def test_stale_build_folders_are_removed_fresh_ones_kept(cache):
    folder = cache / "compiled"
    folder.mkdir(parents=True, mode=0o700)
    os.chmod(cache, 0o700)
    old = time.time() - 2 * _cache.STALE_SECONDS
    stale = [folder / "tmpab12cd", folder / ".build-xyz", folder / ".flatctl-0011.tmp"]
    for p in stale[:2]:
        (p / "half.c").parent.mkdir()
        (p / "half.c").write_text("int x;")
    stale[2].write_bytes(b"half")
    fresh = folder / "tmpnew"
    fresh.mkdir()
    for p in stale:
        os.utime(p, (old, old))
    build_shared(_c_source(13), "flatctl_test")
    assert not any(os.path.lexists(p) for p in stale)
    assert fresh.is_dir()
    assert not any(p.name.startswith(".build-") for p in folder.iterdir())


HAS_CC = fcc.find_compiler() is not None


@pytest.mark.skipif(not HAS_CC, reason="no C compiler ($CC, cc, gcc): the C backend is off")
def test_the_native_library_is_cached_on_disk():
    folder = fcc.cache_dir() / "compiled"
    assert str(folder).startswith(os.environ["FLATCTL_CACHE_DIR"])
    fcomp.clear_caches()                    # forget the libraries loaded in memory
    pose = PoseController(saturation="scale")
    libs = sorted(folder.glob("flatctl_pose_*"))
    assert pose.backend == "c" and libs
    stamps = [p.stat().st_mtime_ns for p in libs]
    fcomp.clear_caches()
    PoseController(k1=1.0, saturation="scale")    # other gains: the same library, from disk
    assert sorted(folder.glob("flatctl_pose_*")) == libs
    assert [p.stat().st_mtime_ns for p in libs] == stamps


def test_a_cached_native_step_is_found_without_writing_its_c(cache, monkeypatch):
    """The native step's library is keyed by the digest of its pieces and of the code that
    writes C: a second build (a new process, here: the caches cleared) loads it from disk
    without emitting the C again, and a change of the writer's code is a new key."""
    from flatctl._c import _iterative
    from flatctl.planning import plan
    from flatctl.trackers import mpc_tracker

    calls = []
    real = _iterative.IterativeStep.native_source

    def counting(self, name):
        calls.append(name)
        return real(self, name)

    monkeypatch.setattr(_iterative.IterativeStep, "native_source", counting)
    fc_sys = unicycle()
    ref = plan(fc_sys, [0.0, 0.0, 0.0], [1.0, 0.5, 0.0], N=10, tf=4.0)
    build = lambda: mpc_tracker(fc_sys, ref, [1, 1, 0.1], [0.1, 0.1], N=4, dt=0.4)
    first = build()
    assert first.backend == "c" and len(calls) == 1
    libs = sorted((cache / "compiled").glob("flatctl_step_*.so"))
    assert len(libs) == 1
    clear_caches()
    second = build()
    assert second.backend == "c" and len(calls) == 1       # found on disk, no C written
    row = first.reference_rows(None, [0.0])[0]
    x0 = np.array([0.1, -0.1, 0.05])
    assert np.array_equal(first.step(x0, row, 0.4), second.step(x0, row, 0.4))
    clear_caches()
    monkeypatch.setattr(_iterative, "_writer_tag", lambda: "another-writer")
    build()
    assert len(calls) == 2                                   # a new writer: a new library
    assert len(sorted((cache / "compiled").glob("flatctl_step_*.so"))) == 2
