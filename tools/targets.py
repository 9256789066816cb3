#!/usr/bin/env python3
"""Embedded-target check of flatctl's generated C.

For each controller (the pose law, the flatness tracker, a model file's Lyapunov law,
the TV-LQR and the MPC) and each precision (double, float) this tool

* generates the C with ``flatctl.generate_c`` into a scratch folder;
* **cortex-m4f**: builds it with the generated kit's own ``CMakeLists.txt`` (through
  ``add_subdirectory``) and the toolchain file ``tools/targets/arm/...cmake``
  (arm-none-eabi-gcc, ``-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16 -O2``,
  newlib-nano, ``-Wall -Wextra -Werror``), links the start-up of ``tools/targets/arm``
  for QEMU's ``mps2-an386`` board, runs ``NAME_selftest()`` under
  ``qemu-system-arm -semihosting`` and reads the line the start-up prints;
* **host-clang**: builds the self-test as C99 with clang
  (``-std=c99 -Wall -Wextra -Werror -pedantic -O2``) and runs it;
* **host-g++**: builds the same two files as C++ with g++ (``-x c++ -std=c++11``, same
  warnings) and runs it;
* **atmega2560** (the pose law in float only): builds it with avr-gcc and the harness of
  ``tools/targets/avr`` and runs it under simavr, which prints the harness's USART line.

Sizes (``arm-none-eabi-size`` / ``avr-size``, Berkeley format) are reported three ways:
the controller's own object file (``NAME.c``, before linking); the *law image* minus the
*baseline image* -- the baseline is the start-up with an empty self-test, the law image
is the same plus the controller's entry points kept with ``-Wl,--undefined`` (garbage
collection of sections on), so the difference is exactly what the controller adds to a
firmware, libm and libgcc pieces included, without its test vectors; and the whole
self-test firmware. The first figure is the one to judge a flash budget by ("the pose
law in float <= 8 KB of flash" means ``law text + law data`` <= 8192).

Exit status: 0 when nothing failed (SKIP lines do not fail), 1 when a build failed or
emitted a warning, or a self-test failed, crashed or timed out; 2 for bad arguments.

Usage::

    python tools/targets.py [--json OUT] [--keep DIR] [--only NAME ...] [--targets T ...]

Install the compilers and simulators first with ``bash tools/install-target-tools.sh``;
a tool that is missing turns its lines into SKIP (``--require-tools``: into FAIL).
"""

from __future__ import annotations

import argparse
import concurrent.futures as futures
import dataclasses
import datetime
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
import traceback
from pathlib import Path
from collections.abc import Callable, Iterable, Sequence
from typing import Any

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
SUPPORT = HERE / "targets"
ARM_DIR = SUPPORT / "arm"
AVR_DIR = SUPPORT / "avr"
TOOLCHAIN_FILE = ARM_DIR / "arm-none-eabi-cortex-m4f.cmake"
MODEL_FILE = REPO / "examples" / "hovercraft.toml"

try:  # the installed package (pip install -e .), else this checkout's source
    import flatctl as fc
except ImportError:  # pragma: no cover - depends on the environment
    sys.path.insert(0, str(REPO / "src"))
    import flatctl as fc

# --------------------------------------------------------------------------------------
# What is checked
# --------------------------------------------------------------------------------------

CONTROLLERS: tuple[str, ...] = ("pose", "tracker", "lyapunov", "lqr", "mpc")
PRECISIONS: tuple[str, ...] = ("double", "float")
TARGETS: tuple[str, ...] = ("cortex-m4f", "host-clang", "host-g++", "atmega2560")

# (controller, precision) pairs that generate_c does not support yet: a CodegenError
# there is a SKIP, not a FAIL. Nothing else is special-cased, so the line turns into a
# real check by itself once generate_c accepts the pair.
NOT_SUPPORTED_YET: frozenset[tuple[str, str]] = frozenset({("mpc", "float")})

# The AVR's double is 32 bits wide (avr-gcc 5), so only float code can run there, and
# its 8 KB of RAM hold the pose law's test vectors (avr-gcc keeps const data in RAM).
AVR_CASES: frozenset[tuple[str, str]] = frozenset({("pose", "float")})

ARM_CPU_FLAGS = "-mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16"
ARM_FLAGS = f"{ARM_CPU_FLAGS} -O2 --specs=nano.specs -Wall -Wextra -Werror -std=c99"
HOST_WARN = ["-Wall", "-Wextra", "-Werror", "-pedantic", "-O2"]
CLANG_FLAGS = ["-std=c99", *HOST_WARN]
GXX_FLAGS = ["-x", "c++", "-std=c++11", *HOST_WARN]
AVR_MCU = "atmega2560"
AVR_FLAGS = [f"-mmcu={AVR_MCU}", "-Os", "-std=c99", "-Wall", "-Wextra", "-Werror",
             "-pedantic", "-ffunction-sections", "-fdata-sections"]
AVR_LINK_FLAGS = ["-Wl,--gc-sections", "-Wl,--fatal-warnings"]

BUILD_TIMEOUT_S = 600.0
RUN_TIMEOUT_S = 60.0

RESULT_LINE = re.compile(r"flatctl-target: (\S+) (result|fault) (-?\d+)(?: stack (\d+))?")
ANSI = re.compile(r"\x1b\[[0-9;]*[A-Za-z]")
WARNING = re.compile(r"\bwarning\b|CMake Warning", re.IGNORECASE)


# --------------------------------------------------------------------------------------
# Results
# --------------------------------------------------------------------------------------

@dataclasses.dataclass
class Size:
    """Berkeley sizes in bytes."""

    text: int
    data: int
    bss: int

    def __sub__(self, other: Size) -> Size:
        return Size(self.text - other.text, self.data - other.data, self.bss - other.bss)

    @property
    def flash(self) -> int:
        """What a flash-based MCU stores: code and constants, and .data's initial image."""
        return self.text + self.data

    def to_json(self) -> dict[str, int]:
        return {"text": self.text, "data": self.data, "bss": self.bss, "flash": self.flash}


@dataclasses.dataclass
class Row:
    """One (controller, precision, target) line of the report."""

    controller: str
    precision: str
    target: str
    status: str = "FAIL"            # PASS, FAIL or SKIP
    reason: str = ""                # why SKIP or FAIL, one line
    detail: str = ""                # compiler messages, the failing vector, ...
    name: str = ""                  # the C name
    selftest_result: int | None = None   # NAME_selftest()'s return value
    stack_bytes: int | None = None  # high-water mark during the self-test (targets)
    sizes: dict[str, Size] = dataclasses.field(default_factory=dict)
    double_helpers: list[str] = dataclasses.field(default_factory=list)
    flags: str = ""
    seconds: dict[str, float] = dataclasses.field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["sizes"] = {k: v.to_json() for k, v in self.sizes.items()}
        return out


class CheckFailed(Exception):
    """A build or run step failed; the message is the row's reason."""

    def __init__(self, reason: str, detail: str = "") -> None:
        super().__init__(reason)
        self.reason = reason
        self.detail = detail


# --------------------------------------------------------------------------------------
# Processes and tools
# --------------------------------------------------------------------------------------

def run(cmd: Sequence[str | os.PathLike[str]], *, cwd: Path | None = None,
        timeout: float = BUILD_TIMEOUT_S) -> subprocess.CompletedProcess[str]:
    """Run cmd, capturing stdout and stderr as text; a timeout raises CheckFailed."""
    try:
        return subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True,
                              text=True, errors="replace", timeout=timeout,
                              stdin=subprocess.DEVNULL, check=False)
    except subprocess.TimeoutExpired as exc:
        out = (exc.stdout or b"") + (exc.stderr or b"")
        text = out.decode(errors="replace") if isinstance(out, bytes) else str(out)
        raise CheckFailed(f"timed out after {timeout:.0f} s: {Path(str(cmd[0])).name}",
                          text[-2000:]) from None


def output_of(proc: subprocess.CompletedProcess[str]) -> str:
    return (proc.stdout or "") + (proc.stderr or "")


def build_step(cmd: Sequence[str | os.PathLike[str]], what: str, *,
               cwd: Path | None = None) -> str:
    """Run a build command; fail on a non-zero status or on any warning in its output."""
    proc = run(cmd, cwd=cwd)
    text = output_of(proc)
    if proc.returncode != 0:
        promoted = re.search(r"\[-Werror|warnings being treated as errors", text)
        reason = f"{what}: a warning (-Werror)" if promoted else f"{what} failed"
        raise CheckFailed(reason, compiler_messages(text))
    if WARNING.search(text):
        raise CheckFailed(f"{what} emitted a warning", compiler_messages(text))
    return text


DIAGNOSTIC = re.compile(r": (?:fatal )?(?:error|warning|note):|undefined reference|"
                        r"CMake (?:Error|Warning)|warnings being treated as errors|"
                        r"^(?:ld|collect2|gmake|make)\S*: \*\*\*|error:", re.IGNORECASE)
PROGRESS = re.compile(r"^\[\s*\d+%\]|^g?make(\[\d+\])?: ")


def compiler_messages(text: str, limit: int = 40) -> str:
    """The diagnostics of a build log: each message with the two lines that follow it
    (gcc and clang print the source line and a caret there), without progress lines."""
    lines = text.splitlines()
    keep: list[str] = []
    for i, line in enumerate(lines):
        if DIAGNOSTIC.search(line) and not PROGRESS.search(line):
            for extra in lines[i:i + 3]:
                if extra not in keep[-3:] and not PROGRESS.search(extra):
                    keep.append(extra)
    return "\n".join((keep or lines)[:limit])


@dataclasses.dataclass
class Tools:
    """Where each tool is (looked up on PATH) and its version."""

    paths: dict[str, str | None]
    versions: dict[str, str]

    def have(self, *names: str) -> str | None:
        """None when every tool is there, else the first missing one."""
        for name in names:
            if not self.paths.get(name):
                return name
        return None


TOOL_NAMES = ("cmake", "arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm",
              "qemu-system-arm", "clang", "g++", "avr-gcc", "avr-size", "simavr")


def first_line(cmd: Sequence[str]) -> str:
    try:
        proc = run(cmd, timeout=30)
    except (CheckFailed, OSError):
        return "unknown"
    lines = [ln.strip() for ln in output_of(proc).splitlines() if ln.strip()]
    return lines[0] if lines else "unknown"


def predefined_macro(compiler: str, flags: Sequence[str], header: str, macro: str) -> str:
    """The value of macro after including header, from the compiler's preprocessor."""
    try:
        proc = subprocess.run([compiler, *flags, "-dM", "-E", "-include", header, "-"],
                              input="", capture_output=True, text=True, timeout=30,
                              check=False)
    except (OSError, subprocess.TimeoutExpired):
        return "unknown"
    match = re.search(rf"#define {macro} (.+)", proc.stdout)
    return match.group(1).strip().strip('"') if match else "unknown"


def find_tools() -> Tools:
    paths = {name: shutil.which(name) for name in TOOL_NAMES}
    versions: dict[str, str] = {"python": platform.python_version(),
                                "flatctl": getattr(fc, "__version__", "unknown")}
    for name in ("cmake", "arm-none-eabi-gcc", "qemu-system-arm", "clang", "g++", "avr-gcc"):
        if paths[name]:
            versions[name] = first_line([name, "--version"])
    if paths["arm-none-eabi-gcc"]:
        versions["newlib"] = predefined_macro("arm-none-eabi-gcc", ["--specs=nano.specs"],
                                              "newlib.h", "_NEWLIB_VERSION")
    if paths["avr-gcc"]:
        versions["avr-libc"] = predefined_macro("avr-gcc", [f"-mmcu={AVR_MCU}"],
                                                "avr/version.h",
                                                "__AVR_LIBC_VERSION_STRING__")
    if paths["simavr"]:
        # simavr has no --version; Debian's package database knows it where it is.
        version = "unknown"
        if shutil.which("dpkg-query"):
            proc = subprocess.run(["dpkg-query", "-W", "-f=${Version}", "simavr"],
                                  capture_output=True, text=True, check=False)
            version = proc.stdout.strip() or "unknown"
        versions["simavr"] = version
    return Tools(paths, versions)


def berkeley_sizes(size_tool: str, path: Path) -> dict[str, Size]:
    """arm-none-eabi-size / avr-size of an ELF or an archive: one Size per file name."""
    proc = run([size_tool, path], timeout=60)
    if proc.returncode != 0:
        raise CheckFailed(f"{size_tool} failed on {path.name}", output_of(proc))
    sizes: dict[str, Size] = {}
    for line in proc.stdout.splitlines()[1:]:
        parts = line.split(None, 5)
        if len(parts) == 6 and parts[0].isdigit():
            sizes[parts[5].split(" (ex ")[0]] = Size(int(parts[0]), int(parts[1]),
                                                     int(parts[2]))
    return sizes


def one_size(size_tool: str, path: Path) -> Size:
    sizes = berkeley_sizes(size_tool, path)
    if len(sizes) != 1:
        raise CheckFailed(f"unexpected {size_tool} output for {path.name}")
    return next(iter(sizes.values()))


def parse_result(text: str, label: str) -> tuple[int, int | None]:
    """NAME_selftest()'s result and the stack mark from the harness's line."""
    matches = list(RESULT_LINE.finditer(ANSI.sub("", text)))
    match = matches[-1] if matches else None
    if match is None or match.group(1) != label:
        raise CheckFailed("no result line (crash, hang or lost output)", text[-2000:])
    if match.group(2) == "fault":
        raise CheckFailed(f"CPU exception {match.group(3)} during the self-test",
                          text[-2000:])
    stack = int(match.group(4)) if match.group(4) else None
    return int(match.group(3)), stack


def selftest_verdict(row: Row, result: int, vectors: int | None) -> None:
    row.selftest_result = result
    if result == 0:
        row.status = "PASS"
        row.reason = f"all {vectors} vectors passed" if vectors else "self-test passed"
    else:
        row.status = "FAIL"
        of = f" of {vectors}" if vectors else ""
        row.reason = f"self-test returned {result}: vector {result - 1}{of} failed"


# --------------------------------------------------------------------------------------
# Controllers
# --------------------------------------------------------------------------------------

class References:
    """The course's reference, planned once and shared by the TV-LQR and the MPC."""

    def __init__(self) -> None:
        self._ref: Any = None

    def course(self) -> Any:
        if self._ref is None:
            self._ref = fc.course_reference()
        return self._ref


# The README's course setting (extended unicycle, Q, R and input bounds).
COURSE_Q = [10, 10, 1, 1]
COURSE_R = [1, 1]
COURSE_BOUNDS = {"a": (-0.5, 0.5), "omega": (-1.0, 1.0)}


def make_controller(key: str, refs: References) -> tuple[Any, str]:
    """The controller object for key and a one-line description."""
    if key == "pose":
        return fc.PoseController(), "pose law (3.11), PoseController() defaults"
    if key == "tracker":
        return (fc.FlatTracker(kp=2.0, kd=2.0),
                "flatness tracker (3.4), FlatTracker(kp=2, kd=2): NAME and NAME_step")
    if key == "lyapunov":
        model = fc.load_model(MODEL_FILE)
        law = fc.compile_law(model.feedback_law, model.params)
        return law, f"[lyapunov.law] of examples/{MODEL_FILE.name}, compile_law"
    if key == "lqr":
        lqr = fc.lqr_tracker(fc.extended_unicycle(), refs.course(), COURSE_Q, COURSE_R,
                             dt=0.1, bounds=COURSE_BOUNDS)
        return lqr, "TV-LQR on the course reference, lqr_tracker(dt=0.1)"
    if key == "mpc":
        mpc = fc.mpc_tracker(fc.extended_unicycle(), refs.course(), COURSE_Q, COURSE_R,
                             N=20, dt=0.1, bounds=COURSE_BOUNDS)
        return mpc, "MPC on the course reference, mpc_tracker(N=20, dt=0.1, rti)"
    raise ValueError(key)


def c_name(key: str, precision: str) -> str:
    return f"{key}_{precision[0]}"


@dataclasses.dataclass
class Generated:
    """One generated folder."""

    controller: str
    precision: str
    name: str
    kit: Path
    work: Path
    entry_points: list[str]
    vectors: int | None


def exported_functions(header: Path, name: str) -> list[str]:
    """The functions the header declares (NAME...), the self-test excluded."""
    text = header.read_text()
    found = re.findall(rf"^\s*(?:int|void)\s+({re.escape(name)}\w*)\s*\(", text, re.M)
    return [f for f in dict.fromkeys(found) if f != f"{name}_selftest"]


def vector_count(test_c: Path) -> int | None:
    match = re.search(r"(\d+) (?:test )?vectors", test_c.read_text()[:2000])
    return int(match.group(1)) if match else None


def generate(ctrl: Any, key: str, precision: str, work: Path) -> Generated:
    name = c_name(key, precision)
    case_dir = work / f"{key}-{precision}"
    kit = case_dir / "kit"
    res = fc.generate_c(ctrl, kit, name, precision=precision)
    entry = list(getattr(res, "entry_points", ()) or ())
    for fn in exported_functions(kit / f"{name}.h", name):
        if fn not in entry:
            entry.append(fn)
    return Generated(key, precision, name, kit, case_dir, entry,
                     vector_count(kit / f"{name}_test.c"))


# --------------------------------------------------------------------------------------
# Targets
# --------------------------------------------------------------------------------------

def check_arm(gen: Generated, tools: Tools, row: Row) -> None:
    """Cortex-M4F: the kit's CMake with the cross toolchain, three images, QEMU."""
    row.flags = ARM_FLAGS + " -ffunction-sections -fdata-sections; link: -nostartfiles " \
                            "-Wl,--gc-sections -Wl,--fatal-warnings -T mps2-an386.ld"
    build = gen.work / "cortex-m4f"
    if build.exists():
        shutil.rmtree(build)
    t0 = time.perf_counter()
    build_step(["cmake", "-S", ARM_DIR, "-B", build,
                f"-DCMAKE_TOOLCHAIN_FILE={TOOLCHAIN_FILE}", "-DCMAKE_BUILD_TYPE=",
                f"-DFLATCTL_KIT={gen.kit}", f"-DFLATCTL_NAME={gen.name}",
                f"-DFLATCTL_KEEP={';'.join(gen.entry_points)}"], "CMake configure")
    build_step(["cmake", "--build", build, "--parallel", "1"], "arm-none-eabi build")
    row.seconds["build"] = round(time.perf_counter() - t0, 2)

    size = "arm-none-eabi-size"
    objects = berkeley_sizes(size, build / "kit" / f"lib{gen.name}.a")
    tests = berkeley_sizes(size, build / "kit" / f"lib{gen.name}_test.a")
    row.sizes["object"] = next(iter(objects.values()))
    row.sizes["test_object"] = next(iter(tests.values()))
    row.sizes["baseline_image"] = one_size(size, build / "baseline.elf")
    row.sizes["law_image"] = one_size(size, build / "law.elf")
    row.sizes["selftest_image"] = one_size(size, build / "selftest.elf")
    row.sizes["law"] = row.sizes["law_image"] - row.sizes["baseline_image"]

    # Software double-precision helpers that the controller pulls in: expected for
    # double, and a sign of accidental double arithmetic in float code.
    nm = run(["arm-none-eabi-nm", build / "law.elf"], timeout=60)
    row.double_helpers = sorted(set(re.findall(r"\b__aeabi_(?:d\w+|[a-z]*2d)\b",
                                               nm.stdout)))

    t0 = time.perf_counter()
    proc = run(["qemu-system-arm", "-M", "mps2-an386", "-nographic", "-monitor", "none",
                "-semihosting-config", "enable=on,target=native",
                "-kernel", build / "selftest.elf"], timeout=RUN_TIMEOUT_S)
    row.seconds["run"] = round(time.perf_counter() - t0, 2)
    result, row.stack_bytes = parse_result(output_of(proc), gen.name)
    if (result == 0) != (proc.returncode == 0):
        raise CheckFailed(f"QEMU exit status {proc.returncode} disagrees with result "
                          f"{result}", output_of(proc)[-2000:])
    selftest_verdict(row, result, gen.vectors)


def check_host(gen: Generated, compiler: str, flags: list[str], target: str,
               row: Row) -> None:
    """Build NAME.c and NAME_test.c with NAME_SELFTEST_MAIN on the host and run them."""
    out = gen.work / target
    out.mkdir(parents=True, exist_ok=True)
    exe = out / f"{gen.name}_selftest"
    macro = f"-D{gen.name.upper()}_SELFTEST_MAIN"
    # "-x none" ends g++'s "-x c++" before the library.
    cmd: list[str | os.PathLike[str]] = [
        compiler, *flags, macro, f"-I{gen.kit}", gen.kit / f"{gen.name}.c",
        gen.kit / f"{gen.name}_test.c", "-x", "none", "-lm", "-o", exe]
    row.flags = " ".join([*flags, macro])
    t0 = time.perf_counter()
    build_step(cmd, f"{compiler} build")
    row.seconds["build"] = round(time.perf_counter() - t0, 2)
    t0 = time.perf_counter()
    proc = run([exe], timeout=RUN_TIMEOUT_S)
    row.seconds["run"] = round(time.perf_counter() - t0, 2)
    text = output_of(proc).strip()
    row.detail = text
    if proc.returncode == 0:
        row.selftest_result = 0
        row.status, row.reason = "PASS", text.split(": ", 1)[-1] or "self-test passed"
    else:
        row.selftest_result = proc.returncode
        row.status = "FAIL"
        row.reason = text.split(": ", 1)[-1] if text else f"exit status {proc.returncode}"


def check_avr(gen: Generated, tools: Tools, row: Row) -> None:
    """ATmega2560: avr-gcc, the USART harness, simavr."""
    out = gen.work / AVR_MCU
    out.mkdir(parents=True, exist_ok=True)
    label = f'-DTARGET_LABEL="{gen.name}"'
    law_c, test_c = gen.kit / f"{gen.name}.c", gen.kit / f"{gen.name}_test.c"
    harness, stub = AVR_DIR / "avr_main.c", SUPPORT / "stub.c"
    row.flags = " ".join([*AVR_FLAGS, *AVR_LINK_FLAGS])
    base = ["avr-gcc", *AVR_FLAGS, *AVR_LINK_FLAGS, label, f"-I{gen.kit}"]
    stub_def = "-DTARGET_SELFTEST=flatctl_stub_selftest"
    keep = [f"-Wl,--undefined={f}" for f in gen.entry_points]
    images: dict[str, list[str | os.PathLike[str]]] = {
        "baseline": [stub_def, harness, stub],
        "law": [stub_def, *keep, harness, stub, law_c],
        "selftest": [f"-DTARGET_SELFTEST={gen.name}_selftest", harness, law_c, test_c],
    }
    t0 = time.perf_counter()
    for image, args in images.items():
        build_step([*base, *args, "-lm", "-o", out / f"{image}.elf"], f"avr-gcc {image}")
    obj = out / f"{gen.name}.o"
    build_step(["avr-gcc", *AVR_FLAGS, "-c", law_c, "-o", obj], "avr-gcc object")
    row.seconds["build"] = round(time.perf_counter() - t0, 2)

    row.sizes["object"] = one_size("avr-size", obj)
    for image in images:
        row.sizes[f"{image}_image"] = one_size("avr-size", out / f"{image}.elf")
    row.sizes["law"] = row.sizes["law_image"] - row.sizes["baseline_image"]

    t0 = time.perf_counter()
    proc = run(["simavr", "-m", AVR_MCU, "-f", "16000000", out / "selftest.elf"],
               timeout=RUN_TIMEOUT_S)
    row.seconds["run"] = round(time.perf_counter() - t0, 2)
    result, row.stack_bytes = parse_result(output_of(proc), gen.name)
    selftest_verdict(row, result, gen.vectors)


TARGET_TOOLS: dict[str, tuple[str, ...]] = {
    "cortex-m4f": ("cmake", "arm-none-eabi-gcc", "arm-none-eabi-size", "arm-none-eabi-nm",
                   "qemu-system-arm"),
    "host-clang": ("clang",),
    "host-g++": ("g++",),
    "atmega2560": ("avr-gcc", "avr-size", "simavr"),
}


def target_check(target: str) -> Callable[[Generated, Tools, Row], None]:
    if target == "cortex-m4f":
        return check_arm
    if target == "host-clang":
        return lambda g, t, r: check_host(g, "clang", CLANG_FLAGS, target, r)
    if target == "host-g++":
        return lambda g, t, r: check_host(g, "g++", GXX_FLAGS, target, r)
    if target == "atmega2560":
        return check_avr
    raise ValueError(target)


def run_check(gen: Generated, target: str, tools: Tools, require_tools: bool) -> Row:
    """One row; every failure becomes the row's FAIL with its reason and messages."""
    row = Row(gen.controller, gen.precision, target, name=gen.name)
    missing = tools.have(*TARGET_TOOLS[target])
    if missing:
        row.status = "FAIL" if require_tools else "SKIP"
        row.reason = f"{missing} not found on PATH (bash tools/install-target-tools.sh)"
        return row
    try:
        target_check(target)(gen, tools, row)
    except CheckFailed as exc:
        row.status, row.reason, row.detail = "FAIL", exc.reason, exc.detail
    except Exception as exc:  # a defect of this tool: report it, do not hide the others
        row.status, row.reason = "FAIL", f"internal error: {type(exc).__name__}: {exc}"
        row.detail = traceback.format_exc()
    return row


# --------------------------------------------------------------------------------------
# Report
# --------------------------------------------------------------------------------------

HEADER = (f"{'controller':<9} {'prec':<6} {'target':<11} {'obj.text':>8} {'law.text':>8} "
          f"{'law.data':>8} {'law.bss':>7} {'law.flash':>9} {'fw.text':>8} {'fw.data':>7} "
          f"{'fw.bss':>6} {'stack':>6}  result")


def table_line(row: Row) -> str:
    def num(value: int | None) -> str:
        return "-" if value is None else str(value)

    def size(key: str, attr: str) -> str:
        found = row.sizes.get(key)
        return num(None if found is None else getattr(found, attr))

    line = (f"{row.controller:<9} {row.precision:<6} {row.target:<11} "
            f"{size('object', 'text'):>8} {size('law', 'text'):>8} "
            f"{size('law', 'data'):>8} {size('law', 'bss'):>7} "
            f"{size('law', 'flash'):>9} {size('selftest_image', 'text'):>8} "
            f"{size('selftest_image', 'data'):>7} {size('selftest_image', 'bss'):>6} "
            f"{num(row.stack_bytes):>6}  {row.status}")
    return f"{line} ({row.reason})" if row.reason else line


def print_details(rows: Iterable[Row]) -> None:
    for row in rows:
        if row.status == "FAIL" and row.detail:
            print(f"\n--- {row.controller} {row.precision} {row.target}: {row.reason}")
            print(row.detail.rstrip())


def notes(rows: Sequence[Row]) -> list[str]:
    out = []
    for row in rows:
        if row.precision == "float" and row.target == "cortex-m4f" and row.double_helpers:
            out.append(f"note: {row.name} (float) links software double helpers "
                       f"{', '.join(row.double_helpers)}")
    return out


# --------------------------------------------------------------------------------------
# Main
# --------------------------------------------------------------------------------------

def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(
        description="Build flatctl's generated C for Cortex-M4F (QEMU mps2-an386), the "
                    "host (clang C99, g++ as C++) and AVR (simavr), run the self-tests, "
                    "report sizes.")
    parser.add_argument("--json", metavar="OUT", type=Path,
                        help="write every figure as a JSON document to OUT")
    parser.add_argument("--keep", metavar="DIR", type=Path,
                        help="build in DIR (new or empty) and keep it; default: a "
                             "temporary folder, removed at the end")
    parser.add_argument("--only", metavar="NAME", nargs="+", choices=CONTROLLERS,
                        help=f"controllers to check (of {', '.join(CONTROLLERS)})")
    parser.add_argument("--targets", metavar="TARGET", nargs="+", choices=TARGETS,
                        help=f"targets to check (of {', '.join(TARGETS)})")
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 2,
                        help="builds in parallel (default: the number of CPUs)")
    parser.add_argument("--require-tools", action="store_true",
                        help="a missing compiler or simulator is a FAIL, not a SKIP")
    args = parser.parse_args(argv)
    if args.keep is not None and args.keep.exists() and (
            not args.keep.is_dir() or any(args.keep.iterdir())):
        parser.error(f"--keep {args.keep}: not a new or empty folder")
    if args.jobs < 1:
        parser.error("--jobs must be at least 1")
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    start = time.perf_counter()
    started = datetime.datetime.now(datetime.timezone.utc)
    controllers = [c for c in ("mpc", "pose", "tracker", "lyapunov", "lqr")
                   if not args.only or c in args.only]   # the slowest build first
    targets = [t for t in TARGETS if not args.targets or t in args.targets]
    tools = find_tools()

    if args.keep is not None:
        args.keep.mkdir(parents=True, exist_ok=True)
        work = args.keep.resolve()
        scratch = None
    else:
        scratch = tempfile.TemporaryDirectory(prefix="flatctl-targets-")
        work = Path(scratch.name)

    rows: list[Row] = []
    pending: list[futures.Future[Row]] = []
    descriptions: dict[str, str] = {}
    refs = References()
    try:
        with futures.ThreadPoolExecutor(max_workers=args.jobs) as pool:
            # Generate in this thread and hand each folder to the pool at once, so that
            # the compilers run while the next controller is derived.
            for key in controllers:
                try:
                    ctrl, descriptions[key] = make_controller(key, refs)
                except Exception as exc:
                    reason = f"controller not built: {type(exc).__name__}: {exc}"
                    rows += [Row(key, p, t, reason=reason, detail=traceback.format_exc())
                             for p in PRECISIONS for t in targets
                             if t != "atmega2560" or (key, p) in AVR_CASES]
                    continue
                for precision in PRECISIONS:
                    case_targets = [t for t in targets
                                    if t != "atmega2560" or (key, precision) in AVR_CASES]
                    if not case_targets:
                        continue
                    try:
                        gen = generate(ctrl, key, precision, work)
                    except fc.CodegenError as exc:
                        unsupported = (key, precision) in NOT_SUPPORTED_YET
                        status = "SKIP" if unsupported else "FAIL"
                        reason = ("not supported yet: " if unsupported
                                  else "generate_c refused: ") + str(exc)
                        rows += [Row(key, precision, t, status=status, reason=reason,
                                     name=c_name(key, precision)) for t in case_targets]
                        continue
                    except Exception as exc:
                        reason = f"generate_c failed: {type(exc).__name__}: {exc}"
                        rows += [Row(key, precision, t, reason=reason,
                                     detail=traceback.format_exc(),
                                     name=c_name(key, precision)) for t in case_targets]
                        continue
                    for target in case_targets:
                        pending.append(pool.submit(run_check, gen, target, tools,
                                                   args.require_tools))
            rows += [f.result() for f in pending]
    finally:
        if scratch is not None:
            scratch.cleanup()

    order = {c: i for i, c in enumerate(CONTROLLERS)}
    rows.sort(key=lambda r: (order[r.controller], PRECISIONS.index(r.precision),
                             TARGETS.index(r.target)))
    elapsed = time.perf_counter() - start

    print("flatctl embedded-target check "
          f"(flatctl {tools.versions.get('flatctl')}, {platform.machine()})")
    print("sizes in bytes; law = law image - baseline image (the controller's entry points "
          "with the libm/libgcc code they pull in, no test vectors); fw = the self-test "
          "firmware; obj = NAME.c's object; stack = high-water mark during the self-test")
    print(HEADER)
    for row in rows:
        print(table_line(row))
    for line in notes(rows):
        print(line)
    print_details(rows)
    counts = {s: sum(r.status == s for r in rows) for s in ("PASS", "FAIL", "SKIP")}
    print(f"\ntook {elapsed:.1f} s with {args.jobs} parallel builds")
    print(f"{counts['PASS']} passed, {counts['FAIL']} failed, {counts['SKIP']} skipped")
    if args.keep is not None:
        print(f"files kept in {work}")

    if args.json is not None:
        doc = {
            "tool": "tools/targets.py",
            "date": started.isoformat(timespec="seconds"),
            "machine": platform.machine(),
            "system": platform.system(),
            "seconds": round(elapsed, 1),
            "jobs": args.jobs,
            "tool_versions": tools.versions,
            "missing_tools": sorted(n for n, p in tools.paths.items() if not p),
            "flags": {
                "cortex-m4f": {"compile": ARM_FLAGS + " -ffunction-sections "
                                                      "-fdata-sections",
                               "link": "-nostartfiles -Wl,--gc-sections "
                                       "-Wl,--fatal-warnings -T mps2-an386.ld",
                               "run": "qemu-system-arm -M mps2-an386 -nographic "
                                      "-semihosting-config enable=on,target=native"},
                "host-clang": " ".join(CLANG_FLAGS),
                "host-g++": " ".join(GXX_FLAGS),
                "atmega2560": {"compile": " ".join(AVR_FLAGS),
                               "link": " ".join(AVR_LINK_FLAGS),
                               "run": f"simavr -m {AVR_MCU} -f 16000000"},
            },
            "controllers": descriptions,
            "size_method": "law = law image - baseline image; the baseline is the "
                           "start-up with an empty self-test, the law image adds the "
                           "controller's entry points (-Wl,--undefined, --gc-sections)",
            "summary": counts,
            "results": [r.to_json() for r in rows],
        }
        args.json.write_text(json.dumps(doc, indent=2) + "\n")
    return 1 if counts["FAIL"] else 0


if __name__ == "__main__":
    sys.exit(main())
