/* STM32F405/407: 1 MiB flash, 128 KiB SRAM (+64 KiB CCM, unused by DMA).
 * The last 128 KiB flash sector (11) holds the saved configuration. */
MEMORY
{
  FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 896K
  CONFIG (r)  : ORIGIN = 0x080E0000, LENGTH = 128K
  RAM (rwx)   : ORIGIN = 0x20000000, LENGTH = 128K
  CCM (rw)    : ORIGIN = 0x10000000, LENGTH = 64K
}
ENTRY(Reset_Handler)
_estack = ORIGIN(RAM) + LENGTH(RAM);
__config_start = ORIGIN(CONFIG);
__config_size = LENGTH(CONFIG);
_min_stack = 4K;
PROVIDE(end = _ebss);

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > FLASH
  .text : {
    *(.text*) *(.rodata*)
    KEEP(*(.init)) KEEP(*(.fini))
    . = ALIGN(4);
  } > FLASH
  .ARM.exidx : { *(.ARM.exidx*) } > FLASH
  _sidata = LOADADDR(.data);
  .data : {
    . = ALIGN(4); _sdata = .;
    *(.data*)
    . = ALIGN(4); _edata = .;
  } > RAM AT > FLASH
  .bss (NOLOAD) : {
    . = ALIGN(4); _sbss = .;
    *(.bss*) *(COMMON)
    . = ALIGN(4); _ebss = .;
  } > RAM
  /* survives a reset: the fault record */
  .noinit (NOLOAD) : { . = ALIGN(4); *(.noinit*) } > RAM
  /* CCM (not in QEMU's netduinoplus2: unused by the image), zeroed by the startup */
  .ccm (NOLOAD) : { . = ALIGN(8); _sccm = .; *(.ccm*) . = ALIGN(4); _eccm = .; } > CCM
  ._stack (NOLOAD) : { . = ALIGN(8); . = . + _min_stack; } > RAM
  /DISCARD/ : { *(.ARM.attributes) }
}
