/*
 * mps2-an386.ld: memory map of QEMU's mps2-an386 board (Arm MPS2 with the AN386 FPGA
 * image: a Cortex-M4 with FPU). QEMU models it like AN385: ZBT SSRAM1 (4 MB at
 * 0x00000000) holds the code and the vector table, ZBT SSRAM2&3 (4 MB at 0x20000000)
 * the data and the stack. Code memory is RAM on this board, but it is treated as flash
 * here: .data is loaded there and copied to data RAM by Reset_Handler, as on a real MCU.
 */
MEMORY
{
  CODE (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
  DATA (rw)  : ORIGIN = 0x20000000, LENGTH = 4M
}

ENTRY(Reset_Handler)

SECTIONS
{
  .vectors :
  {
    KEEP(*(.vectors))
  } > CODE

  .text :
  {
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > CODE

  .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > CODE
  .ARM.exidx :
  {
    __exidx_start = .;
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    __exidx_end = .;
  } > CODE

  .data : ALIGN(4)
  {
    __data_start__ = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end__ = .;
  } > DATA AT > CODE
  __data_load__ = LOADADDR(.data);

  .bss (NOLOAD) : ALIGN(4)
  {
    __bss_start__ = .;
    *(.bss .bss.*)
    *(COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > DATA

  /* The stack grows down from the top of data RAM; nothing uses a heap. */
  __stack_top__ = ORIGIN(DATA) + LENGTH(DATA);
  /* newlib's sbrk is never linked in, but name the heap start for any library that asks. */
  PROVIDE(end = __bss_end__);
}
