/*
 * Linker script: Cortex-M4F image for QEMU's mps2-an386 (Arm MPS2 board with
 * the AN386 FPGA image: Cortex-M4 with FPU; code memory ZBT SSRAM1 at
 * 0x00000000, data memory ZBT SSRAM2/3 at 0x20000000).
 *
 * The regions are deliberately those of a mid-size microcontroller
 * (STM32F4-class: 1 MiB flash, 128 KiB RAM), not the board's 4 MiB each, so
 * that an image which would not fit such a part does not link. .data is
 * loaded after .text (LMA in FLASH) and copied to RAM by Reset_Handler, as
 * on a flash part.
 *
 * No heap: there is no heap section and no `end` symbol, and the image is
 * linked without libgloss (no _sbrk), so any malloc fails the link
 * (tests/test_embedded_qemu.py checks this with a probe and reads the map).
 */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 1024K
  RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}

/* the main stack: the top HELI_STACK_SIZE bytes of RAM (painted and measured by the PIL program) */
HELI_STACK_SIZE = 16K;

ENTRY(Reset_Handler)

SECTIONS
{
  .isr_vector : ALIGN(4)
  {
    KEEP(*(.isr_vector))
  } > FLASH

  .text : ALIGN(4)
  {
    *(.text .text.*)
    *(.rodata .rodata.*)
    . = ALIGN(4);
  } > FLASH

  .ARM.exidx : ALIGN(4)
  {
    *(.ARM.exidx* .gnu.linkonce.armexidx.*)
  } > FLASH

  .data : ALIGN(4)
  {
    __data_start__ = .;
    *(.data .data.*)
    . = ALIGN(4);
    __data_end__ = .;
  } > RAM AT > FLASH
  __data_load__ = LOADADDR(.data);

  .bss (NOLOAD) : ALIGN(4)
  {
    __bss_start__ = .;
    *(.bss .bss.* COMMON)
    . = ALIGN(4);
    __bss_end__ = .;
  } > RAM

  .stack (NOLOAD) : ALIGN(8)
  {
    __stack_limit__ = .;
    . = . + HELI_STACK_SIZE;
    __stack_top__ = .;
  } > RAM
  ASSERT(__stack_top__ <= ORIGIN(RAM) + LENGTH(RAM), "RAM overflow: .data + .bss + stack do not fit")

  /DISCARD/ : { *(.ARM.attributes.discard) }
}
