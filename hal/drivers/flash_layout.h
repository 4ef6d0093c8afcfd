/*
 * Where the board keeps its stored objects in the STM32F405/407's internal
 * flash (RM0090 table 5: sectors 0-3 16 KiB, 4 64 KiB, 5-11 128 KiB), one
 * two-slot store (store.h) per object. Shared by hal/stm32f4/flash.c, the
 * linker script's regions (stm32f405.ld, which must agree) and the host
 * tests (tests/unit/test_store.c), so that the tests exercise this layout.
 *
 *   sector 0        0x08000000  vectors, startup
 *   sectors 1, 2    0x08004000  configuration, slots 0 and 1 (16 KiB each)
 *   sectors 3..9    0x0800C000  code and constants (flash budget 256 KiB)
 *   sectors 10, 11  0x080C0000  trained ADALINE weights, slots 0 and 1 (128 KiB each)
 *
 * Why the last two sectors for the weights: the 16 KiB sectors are taken
 * (vectors, configuration, the first code sector), and moving the code to
 * make room would move every address of the image; the last two 128 KiB
 * sectors are past any image within the flash budget, and an image
 * flashed with st-flash (plumb.bin, from 0x08000000 to its last byte) or
 * OpenOCD (the ELF's sections) never reaches them, so a firmware update
 * keeps the calibration. The price: a 128 KiB erase takes 1 s typical,
 * 2 s maximum (datasheet), during which the main loop stands still (the
 * sample path runs from RAM; the wait hook services the watchdog).
 */
#ifndef PLUMB_FLASH_LAYOUT_H
#define PLUMB_FLASH_LAYOUT_H

#define FLASH_CONFIG_SLOT0 0x08004000u /* sector 1 */
#define FLASH_CONFIG_SLOT1 0x08008000u /* sector 2 */
#define FLASH_CONFIG_SECTOR0 1u
#define FLASH_CONFIG_SECTOR1 2u
#define FLASH_CONFIG_SLOT_SIZE 16384u
#define FLASH_CONFIG_VERSION 1u        /* the node's saved_config layout is its own business */
#define FLASH_CONFIG_MAX_PAYLOAD 1024u

#define FLASH_WEIGHTS_SLOT0 0x080C0000u /* sector 10 */
#define FLASH_WEIGHTS_SLOT1 0x080E0000u /* sector 11 */
#define FLASH_WEIGHTS_SECTOR0 10u
#define FLASH_WEIGHTS_SECTOR1 11u
#define FLASH_WEIGHTS_SLOT_SIZE 131072u
/* The store's layout version of the weights object: not the configuration's,
 * so that a record of one can never pass for the other. */
#define FLASH_WEIGHTS_VERSION 0x57540001u /* "WT", 1 */
/* Largest weights payload for a window of K: the image of plumb/weights.h
 * (112 header bytes + 12 K + 4 CRC) with room to spare in the header. */
#define FLASH_WEIGHTS_MAX_PAYLOAD(k) (128u + 12u * (k))

#endif /* PLUMB_FLASH_LAYOUT_H */
