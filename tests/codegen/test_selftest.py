"""The self-test ``NAME_test.c``: it passes on the host, catches a wrong gain, and passes
on an emulated Cortex-M4F (arm-none-eabi-gcc and qemu-system-arm where installed) with
newlib's libm.
"""

from __future__ import annotations

import re
import shutil
import subprocess

import pytest

from flatctl.codegen import STRICT_C_FLAGS, find_compiler

CC = find_compiler()
needs_cc = pytest.mark.skipif(CC is None, reason="no C compiler found ($CC, cc, gcc)")


def _tool(name: str):
    return pytest.mark.skipif(shutil.which(name) is None,
                              reason=f"{name} is not installed: this check is skipped")


def run(cmd, **kw):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, **kw)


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
