/*
 * Main-loop-only code (private to the firmware). On the board the linker
 * script puts the estimators' and the application's .text and .text.* in
 * RAM with the sample path (hal/stm32f4/stm32f405.ld); what only the main
 * loop runs (configuration: validation, init; retuning; the training and
 * weights API) goes to flash instead, in ".text_main", which that rule
 * does not match and the .text rule does. Nothing the sample path reaches
 * may carry it: tests/board/check_ram_path.py fails the build otherwise.
 */
#ifndef PLUMB_MAIN_LOOP_H
#define PLUMB_MAIN_LOOP_H

#if defined(__arm__) && !defined(__linux__)
#define PLUMB_MAIN_LOOP __attribute__((section(".text_main")))
#else
#define PLUMB_MAIN_LOOP
#endif

#endif /* PLUMB_MAIN_LOOP_H */
