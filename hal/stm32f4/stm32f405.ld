/* STM32F405/407: 1 MiB flash in one bank, 128 KiB SRAM (+64 KiB CCM, data only).
 *
 * Flash sectors (RM0090 table 5): 0-3 16 KiB, 4 64 KiB, 5-11 128 KiB.
 *   sector 0        0x08000000  vector table + startup (Reset_Handler, faults)
 *   sectors 1, 2    0x08004000  the two configuration slots (hal/stm32f4/flash.c)
 *   sectors 3..9    0x0800C000  code, constants, and the load images of .ramfunc and .data
 *   sectors 10, 11  0x080C0000  the two slots of the trained ADALINE weights
 * (hal/drivers/flash_layout.h; the FLASH region ends where the weights
 * begin, so no image can ever overlap them, and flashing an image leaves
 * them alone.)
 *
 * One bank: while a sector is erased or a word programmed, every flash read
 * stalls. So everything that must keep running meanwhile is linked into
 * RAM (.ramfunc, copied by Reset_Handler): the sample path - the sample
 * interrupt handlers, the application's per-sample function, every
 * estimator step and its constant tables, the queue - the CAN and UART
 * interrupt handlers, the libgcc helpers they call, and flash.c's own wait.
 * The vector table is copied to RAM and VTOR points there (startup.c).
 * tests/board/check_ram_path.py checks on the image that nothing reachable
 * from those handlers lies in flash. Sizes are in the build's size report.
 */
MEMORY
{
  VECTORS (rx) : ORIGIN = 0x08000000, LENGTH = 16K
  CONFIG (r)   : ORIGIN = 0x08004000, LENGTH = 32K
  FLASH (rx)   : ORIGIN = 0x0800C000, LENGTH = 720K
  WEIGHTS (r)  : ORIGIN = 0x080C0000, LENGTH = 256K
  RAM (rwx)    : ORIGIN = 0x20000000, LENGTH = 128K
  CCM (rw)     : ORIGIN = 0x10000000, LENGTH = 64K
}
ENTRY(Reset_Handler)
_estack = ORIGIN(RAM) + LENGTH(RAM);
__config_start = ORIGIN(CONFIG);
__config_size = LENGTH(CONFIG);
__config_slot0 = ORIGIN(CONFIG);
__config_slot1 = ORIGIN(CONFIG) + 16K;
__weights_slot0 = ORIGIN(WEIGHTS);
__weights_slot1 = ORIGIN(WEIGHTS) + 128K;
_min_stack = 4K;
PROVIDE(end = _ebss);

SECTIONS
{
  .isr_vector : { KEEP(*(.isr_vector)) } > VECTORS
  .startup : {
    *startup.c.obj(.text .text.* .rodata .rodata.*)
    . = ALIGN(4);
  } > VECTORS

  /* RAM-resident code, before .text so that these input sections land here */
  .ramfunc : {
    . = ALIGN(4); _sramfunc = .;
    *(.ramfunc .ramfunc.*)
    /* estimators (not lsq_design: coefficient design runs in the main loop) */
    *libplumb_estimators.a:*_f32.c.obj(.text .text.* .rodata .rodata.*)
    *libplumb_estimators.a:*_q31.c.obj(.text .text.* .rodata .rodata.*)
    *libplumb_estimators.a:osc.c.obj(.text .text.* .rodata .rodata.*)
    *libplumb_estimators.a:ekf_core.c.obj(.text .text.* .rodata .rodata.*)
    *libplumb_estimators.a:fixed.c.obj(.text .text.* .rodata .rodata.*)
    *libplumb_estimators.a:spsc.c.obj(.text .text.* .rodata .rodata.*)
    *libplumb_estimators.a:types.c.obj(.text .text.* .rodata .rodata.*)
    /* the application's per-sample function */
    *libplumb_app.a:app.c.obj(.text .text.* .rodata .rodata.*)
    /* the board's interrupt handlers and what they call */
    *hal_board.c.obj(.text .text.* .rodata .rodata.*)
    *adc_spi.c.obj(.text .text.* .rodata .rodata.*)
    *ads131m02.c.obj(.text .text.* .rodata .rodata.*)
    *sampler.c.obj(.text .text.* .rodata .rodata.*)
    *uart.c.obj(.text .text.* .rodata .rodata.*)
    *can_bxcan.c.obj(.text .text.* .rodata .rodata.*)
    /* the watchdog service, for flash_wait_hook() during an erase */
    *fault.c.obj(.text.watchdog_service)
    *resetlog.c.obj(.text.wdg_policy_check)
    /* compiler helpers (64-bit division, double conversions), the C
     * library's memcpy / memset (struct copies, zeroing) and the libm
     * functions the estimators' steps call (floor, floorf, expf and what
     * they call); newlib-nano's libc is libg_nano.a / libc_nano.a */
    *libgcc.a:*(.text .text.* .rodata .rodata.*)
    *lib*_nano.a:lib_a-memcpy*.o(.text .text.*)
    *lib*_nano.a:lib_a-memset.o(.text .text.*)
    *lib*_nano.a:lib_a-errno.o(.text .text.*)
    *libm.a:lib_a-s_floor.o(.text .text.* .rodata .rodata.*)
    *libm.a:lib_a-sf_floor.o(.text .text.* .rodata .rodata.*)
    *libm.a:lib_a-wf_exp.o(.text .text.* .rodata .rodata.*)
    *libm.a:lib_a-ef_exp.o(.text .text.* .rodata .rodata.*)
    *libm.a:lib_a-sf_finite.o(.text .text.* .rodata .rodata.*)
    *libm.a:lib_a-math_errf.o(.text .text.* .rodata .rodata.*)
    . = ALIGN(4); _eramfunc = .;
  } > RAM AT > FLASH
  _siramfunc = LOADADDR(.ramfunc);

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
  /* survives a reset: the fault record (and in QEMU the emulated config flash) */
  .noinit (NOLOAD) : { . = ALIGN(4); *(.noinit*) } > RAM
  /* CCM (not in QEMU's netduinoplus2: unused by the image), zeroed by the startup */
  .ccm (NOLOAD) : { . = ALIGN(8); _sccm = .; *(.ccm*) . = ALIGN(4); _eccm = .; } > CCM
  ._stack (NOLOAD) : { . = ALIGN(8); . = . + _min_stack; } > RAM
  /DISCARD/ : { *(.ARM.attributes) }
}
