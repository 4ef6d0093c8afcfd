/*
 * Storage of the STM32F405/407 board: hal_config_* and hal_weights_*
 * (hal/hal.h), each on its own two-slot store (hal/drivers/store.h), over
 * the internal flash controller (RM0090 3.5, 3.9). Sectors
 * (hal/drivers/flash_layout.h): the configuration in sectors 1 and 2
 * (16 KiB each, 0x08004000 and 0x08008000), the trained ADALINE weights in
 * sectors 10 and 11 (128 KiB each, 0x080C0000 and 0x080E0000). Each store
 * has its own device context (the flags of its last operation), so the two
 * may be saved at the same time, their operations interleaved by pass.
 *
 * The F4 has one flash bank: while an erase or a program runs, every read
 * of the flash (instruction fetch, literal, vector) stalls until it ends.
 * So the operation and its wait run from RAM (.ramfunc), with BASEPRI
 * masking every interrupt of priority value >= FLASH_BASEPRI (0x80: SysTick
 * and below, whose handlers live in flash); the sample-level interrupts
 * (priority 0: TIM2, EXTI0; 0x40: USART1, CAN1 RX0/TX) and their whole
 * call trees are linked into RAM (stm32f405.ld), and the vector table is
 * copied to RAM at reset (startup.c), so they keep running. Checked on the
 * image by tests/board/check_ram_path.py.
 *
 * Costs (STM32F405/407 datasheet, x32 parallelism): a 16 KiB sector erase
 * takes 250 ms typical, 500 ms maximum (a 128 KiB one 1 s / 2 s), during
 * which the main loop is paused inside flash_ram_erase (one store_poll
 * pass); the wait calls the
 * hook set by flash_set_wait_hook about once per SysTick period (1 ms) to
 * service the watchdog, and gives up after FLASH_ERASE_TIMEOUT_MS (the
 * erase itself cannot be aborted). A word program takes 16 us typical,
 * 100 us maximum; a store_poll pass does at most FLASH_OPS_PER_POLL / 2
 * of them. SysTick periods that pass while masked are counted in
 * flash_stats.systicks_masked (hal_millis lags by that much).
 *
 * QEMU build (PLUMB_BOARD_QEMU): netduinoplus2's flash is ROM and it has
 * no flash controller, so each store runs over its own flash model
 * (tests/devices/flash_model.c) on a RAM array in .noinit (kept across
 * resets, formatted when its magic is missing): the same store code, an
 * erase takes no guest time. The weights' array holds windows up to 128.
 */
#include <string.h>

#include "board.h"
#include "flash_layout.h"
#include "regs.h"
#include "store.h"
#ifdef PLUMB_BOARD_QEMU
#include "flash_model.h"
#endif

#ifndef PLUMB_MAX_WINDOW
#error "PLUMB_MAX_WINDOW: the weights buffer is sized by the largest window"
#endif
#define FLASH_OPS_PER_POLL 16u     /* device calls per main-loop pass: <= 8 word programs */
#ifndef PLUMB_BOARD_QEMU
#define WEIGHTS_MAX_PAYLOAD FLASH_WEIGHTS_MAX_PAYLOAD(PLUMB_MAX_WINDOW)
#else
/* QEMU: the model's arrays and the copy buffer are RAM, within the image's
 * RAM budget only for windows up to 128 (the default window at 10 Hz and
 * 1 kHz is 98); a larger image is refused by hal_weights_save_start. */
#define QEMU_WEIGHTS_WINDOW 128u
#define WEIGHTS_MAX_PAYLOAD FLASH_WEIGHTS_MAX_PAYLOAD(QEMU_WEIGHTS_WINDOW)
#endif
_Static_assert(4u * (STORE_HEADER_WORDS + STORE_TRAILER_WORDS) + WEIGHTS_MAX_PAYLOAD <=
                   FLASH_WEIGHTS_SLOT_SIZE, "a weights record fits its sector");
#define FLASH_ERASE128_TIMEOUT_MS 4000u /* 2x the 128 KiB erase maximum, 2 s */

/* One per store: the status flags of its last operation (read and clear). */
typedef struct {
    uint32_t last_sr;
#ifdef PLUMB_BOARD_QEMU
    flash_model *m;
#endif
} flash_dev;

volatile flash_stats_t flash_stats;

/* Called about once per millisecond while an erase runs (and once per
 * program wait that spans a SysTick period), to service the watchdog. It
 * runs while the flash is busy, so it must be RAM-resident: a hook outside
 * SRAM is refused (and counted). check_ram_path.py follows it by name. */
static void (*volatile wait_hook)(void);

int flash_set_wait_hook(void (*hook)(void))
{
    const uintptr_t a = (uintptr_t)hook;
    if (hook != NULL && (a < 0x20000000u || a >= 0x20020000u)) {
        flash_stats.hook_refused++;
        return -1;
    }
    wait_hook = hook;
    return 0;
}

#ifndef PLUMB_BOARD_QEMU
/* ---- the real controller ----------------------------------------------- */

#define RAMFUNC __attribute__((section(".ramfunc"), noinline, long_call))
#define ACR_DCEN ((uint32_t)1u << 10)
#define ACR_DCRST ((uint32_t)1u << 12)
#define SYSTICK_COUNTFLAG ((uint32_t)1u << 16)
#define FLASH_KEY1 0x45670123u
#define FLASH_KEY2 0xCDEF89ABu

RAMFUNC static uint32_t basepri_raise(void)
{
    uint32_t old;
    __asm volatile("mrs %0, basepri" : "=r"(old));
    const uint32_t level = FLASH_BASEPRI;
    __asm volatile("msr basepri, %0\n isb" ::"r"(level) : "memory");
    return old;
}

RAMFUNC static void basepri_restore(uint32_t old)
{
    __asm volatile("msr basepri, %0\n isb" ::"r"(old) : "memory");
}

/* Wait for BSY to clear, in RAM, bounded: about `timeout_ms` of SysTick
 * periods (COUNTFLAG: SysTick keeps counting with its interrupt masked),
 * and an iteration backstop in case SysTick is not running. Returns the
 * SR error flags; on a timeout STORE_DEV_OPERR | STORE_DEV_BSY (an erase
 * cannot be aborted: the controller stays busy, and a later flash access
 * stalls until it ends; a part that exceeds twice the datasheet maximum
 * is broken, and the save reports the failure). */
RAMFUNC static uint32_t ram_wait(uint32_t timeout_ms)
{
    const uint32_t period = SYSTICK->LOAD + 1u;          /* processor cycles per wrap */
    const uint32_t limit = timeout_ms * (board_sysclk_hz / 1000u);
    uint32_t elapsed = 0, wraps = 0, spins = 0;
    (void)SYSTICK->CTRL; /* clear COUNTFLAG: count whole periods from here */
    while (FLASH_SR & STORE_DEV_BSY) {
        if (SYSTICK->CTRL & SYSTICK_COUNTFLAG) {
            wraps++;
            elapsed += period;
            void (*hook)(void) = wait_hook;
            if (hook != NULL) { hook(); } /* RAM-resident (flash_set_wait_hook) */
        }
        if (elapsed >= limit || ++spins >= limit / 4u) { /* >= 4 cycles per spin */
            flash_stats.timeouts++;
            flash_stats.systicks_masked += wraps;
            return STORE_DEV_OPERR | STORE_DEV_BSY; /* still busy: see the callers */
        }
    }
    flash_stats.systicks_masked += wraps;
    if (wraps > flash_stats.wait_ticks_max) { flash_stats.wait_ticks_max = wraps; }
    return FLASH_SR & STORE_DEV_ERRORS;
}

/* The data cache may hold the old contents of what was just erased or
 * programmed: reset it (DCRST only with DCEN off, RM0090 3.5.2). */
RAMFUNC static void dcache_reset(void)
{
    const uint32_t acr = FLASH_ACR;
    if ((acr & ACR_DCEN) == 0u) { return; }
    FLASH_ACR = acr & ~ACR_DCEN;
    FLASH_ACR = (acr & ~ACR_DCEN) | ACR_DCRST;
    FLASH_ACR = acr & ~ACR_DCEN;
    FLASH_ACR = acr;
}

/* Sector erase, whole sequence in RAM (RM0090 3.5.3): SER + SNB + PSIZE
 * x32, STRT, wait. Returns the error flags. */
RAMFUNC static uint32_t flash_ram_erase(uint32_t sector, uint32_t timeout_ms)
{
    const uint32_t old = basepri_raise();
    FLASH_SR = STORE_DEV_ERRORS | STORE_DEV_EOP; /* write 1 to clear */
    FLASH_CR = FLASH_CR_SER | (sector << FLASH_CR_SNB_SHIFT) | FLASH_CR_PSIZE_X32;
    FLASH_CR |= FLASH_CR_STRT;
    __asm volatile("dsb" ::: "memory");
    const uint32_t err = ram_wait(timeout_ms);
    if ((err & STORE_DEV_BSY) == 0u) { /* FLASH_CR/ACR writes would stall while busy */
        FLASH_CR = FLASH_CR_PSIZE_X32; /* SER off */
        dcache_reset();
    }
    basepri_restore(old);
    return err & ~STORE_DEV_BSY;
}

/* One word (RM0090 3.5.4): PG + PSIZE x32, a 32-bit write, wait. */
RAMFUNC static uint32_t flash_ram_program(uint32_t addr, uint32_t word)
{
    const uint32_t old = basepri_raise();
    FLASH_SR = STORE_DEV_ERRORS | STORE_DEV_EOP;
    FLASH_CR = FLASH_CR_PG | FLASH_CR_PSIZE_X32;
    *(volatile uint32_t *)(uintptr_t)addr = word;
    __asm volatile("dsb" ::: "memory");
    const uint32_t err = ram_wait(FLASH_PROGRAM_TIMEOUT_MS);
    if ((err & STORE_DEV_BSY) == 0u) {
        FLASH_CR = FLASH_CR_PSIZE_X32; /* PG off */
        dcache_reset();
    }
    basepri_restore(old);
    return err & ~STORE_DEV_BSY;
}

/* KEYR only when locked: a key written to an unlocked controller is a
 * wrong sequence, which locks it (and faults) until reset. */
static void unlock(void)
{
    if (FLASH_CR & FLASH_CR_LOCK) {
        FLASH_KEYR = FLASH_KEY1;
        FLASH_KEYR = FLASH_KEY2;
    }
}

static void lock(void) { FLASH_CR = FLASH_CR_LOCK; }

/* Unlock for one operation: 0, or -1 when the controller stays locked
 * (reported as write protection). */
static int unlock_checked(flash_dev *d)
{
    unlock();
    if (FLASH_CR & FLASH_CR_LOCK) {
        d->last_sr = STORE_DEV_WRPERR;
        return -1;
    }
    return 0;
}

/* 1 when [addr, addr + len) lies within one object's two slots: nothing
 * else (code, vectors) is ever erased, programmed or read by the stores. */
static int in_range(uint32_t lo, uint32_t size, uint32_t addr, uint32_t len)
{
    return addr >= lo && addr - lo <= size && len <= size - (addr - lo);
}
static int in_slots(uint32_t addr, uint32_t len)
{
    return in_range(FLASH_CONFIG_SLOT0, 2u * FLASH_CONFIG_SLOT_SIZE, addr, len) ||
           in_range(FLASH_WEIGHTS_SLOT0, 2u * FLASH_WEIGHTS_SLOT_SIZE, addr, len);
}

static int dev_erase(void *dev, uint32_t addr)
{
    flash_dev *d = dev;
    uint32_t sector = 0u;
    if (addr == FLASH_CONFIG_SLOT0) { sector = FLASH_CONFIG_SECTOR0; }
    else if (addr == FLASH_CONFIG_SLOT1) { sector = FLASH_CONFIG_SECTOR1; }
    else if (addr == FLASH_WEIGHTS_SLOT0) { sector = FLASH_WEIGHTS_SECTOR0; }
    else if (addr == FLASH_WEIGHTS_SLOT1) { sector = FLASH_WEIGHTS_SECTOR1; }
    else { /* not a slot: refused below */ }
    if (sector == 0u) { /* never anything but the four slots */
        d->last_sr = STORE_DEV_PGAERR;
        return -1;
    }
    if (unlock_checked(d) != 0) { return -1; }
    flash_stats.erases++;
    d->last_sr = flash_ram_erase(sector, sector >= FLASH_WEIGHTS_SECTOR0 ? FLASH_ERASE128_TIMEOUT_MS
                                                                         : FLASH_ERASE_TIMEOUT_MS);
    lock();
    return 0;
}

static int dev_program(void *dev, uint32_t addr, uint32_t word)
{
    flash_dev *d = dev;
    if (!in_slots(addr, 4u) || (addr & 3u)) {
        d->last_sr = STORE_DEV_PGAERR;
        return -1;
    }
    if (unlock_checked(d) != 0) { return -1; }
    flash_stats.programs++;
    d->last_sr = flash_ram_program(addr, word);
    lock();
    return 0;
}

static int dev_read(void *dev, uint32_t addr, void *buf, uint32_t len)
{
    (void)dev;
    if (!in_slots(addr, len)) { return -1; }
    (void)memcpy(buf, (const void *)(uintptr_t)addr, len); /* memory-mapped; no operation is running */
    return 0;
}

static flash_dev cfg_dev, w_dev;
#define CFG_SLOT1 FLASH_CONFIG_SLOT1
#define CFG_SLOT_SIZE FLASH_CONFIG_SLOT_SIZE
#define W_SLOT1 FLASH_WEIGHTS_SLOT1
#define W_SLOT_SIZE FLASH_WEIGHTS_SLOT_SIZE

#else /* PLUMB_BOARD_QEMU */
/* ---- the flash model on .noinit RAM arrays -------------------------------- */

/* Two small sectors per object: the store needs one record per slot. */
#define QEMU_SECTOR 2048u
#define QEMU_W_SECTOR                                                                          \
    ((4u * (STORE_HEADER_WORDS + STORE_TRAILER_WORDS) + WEIGHTS_MAX_PAYLOAD + 1023u) / 1024u * 1024u)
static flash_model qm __attribute__((section(".noinit")));
static uint32_t qmem[2u * QEMU_SECTOR / 4u] __attribute__((section(".noinit")));
static flash_model qw __attribute__((section(".noinit")));
static uint32_t qwmem[2u * QEMU_W_SECTOR / 4u] __attribute__((section(".noinit")));

static void qemu_attach(flash_model *m, uint32_t *mem, uint32_t base, uint32_t sector,
                        uint32_t erase_us)
{
    flash_model_config c;
    (void)memset(&c, 0, sizeof c);
    c.base = base;
    c.nsectors = 2;
    c.sector_size[0] = c.sector_size[1] = sector;
    c.erase_us[0] = c.erase_us[1] = erase_us;
    c.program_us = 16u;
    c.mem = mem;
    if (m->magic == FLASH_MODEL_MAGIC && m->cfg.mem == mem && m->cfg.base == c.base &&
        m->cfg.sector_size[0] == sector && m->cfg.nsectors == 2u) {
        flash_model_reboot(m); /* a reset: the "flash" keeps its contents */
        return;
    }
    flash_model_init(m, &c, 1u);
    flash_model_format(m);
}

/* The model's operation to its end, as the real one waits in RAM: model
 * time in 1 ms steps, the hook each step. Bounded by the model's duration. */
static uint32_t qemu_wait(flash_model *m, uint32_t timeout_ms)
{
    for (uint32_t ms = 0; ms < timeout_ms && (m->sr & STORE_DEV_BSY); ms++) {
        flash_model_advance(m, 1000u);
        void (*hook)(void) = wait_hook;
        if (hook != NULL) { hook(); }
    }
    if (m->sr & STORE_DEV_BSY) {
        flash_stats.timeouts++;
        return STORE_DEV_OPERR;
    }
    return flash_model_status(m) & STORE_DEV_ERRORS;
}

static int dev_erase(void *dev, uint32_t addr)
{
    flash_dev *d = dev;
    flash_stats.erases++;
    if (flash_model_erase_start(d->m, addr) != 0) {
        d->last_sr = flash_model_status(d->m) & STORE_DEV_ERRORS;
        return -1;
    }
    d->last_sr = qemu_wait(d->m, FLASH_ERASE128_TIMEOUT_MS);
    return 0;
}

static int dev_program(void *dev, uint32_t addr, uint32_t word)
{
    flash_dev *d = dev;
    flash_stats.programs++;
    if (flash_model_program_start(d->m, addr, word) != 0) {
        d->last_sr = flash_model_status(d->m) & STORE_DEV_ERRORS;
        return -1;
    }
    d->last_sr = qemu_wait(d->m, FLASH_PROGRAM_TIMEOUT_MS);
    return 0;
}

static int dev_read(void *dev, uint32_t addr, void *buf, uint32_t len)
{
    flash_dev *d = dev;
    return flash_model_read(d->m, addr, buf, len);
}

static flash_dev cfg_dev = {0, &qm}, w_dev = {0, &qw};
#define CFG_SLOT1 (FLASH_CONFIG_SLOT0 + QEMU_SECTOR)
#define CFG_SLOT_SIZE QEMU_SECTOR
#define W_SLOT1 (FLASH_WEIGHTS_SLOT0 + QEMU_W_SECTOR)
#define W_SLOT_SIZE QEMU_W_SECTOR
#endif

/* ---- the stores and hal/hal.h -------------------------------------------- */

static uint32_t dev_status(void *dev)
{
    flash_dev *d = dev;
    const uint32_t s = d->last_sr; /* operations complete within their start call */
    d->last_sr = 0;
    return s;
}

static const store_flash_ops ops = {dev_erase, dev_program, dev_status, dev_read};
static uint32_t copy[FLASH_CONFIG_MAX_PAYLOAD / 4u];
/* The weights' copy buffer (hal_weights_buffer: the node encodes into it and
 * loads into it): main loop only, CPU access only, so on the board it lives
 * in the otherwise unused CCM (64 KiB) and costs no SRAM; QEMU's
 * netduinoplus2 has no CCM. */
#ifndef PLUMB_BOARD_QEMU
#define WCOPY_SECTION __attribute__((section(".ccm")))
#else
#define WCOPY_SECTION
#endif
static uint32_t wcopy[(WEIGHTS_MAX_PAYLOAD + 3u) / 4u] WCOPY_SECTION;
static store cfg_store, w_store;
static uint8_t opened; /* 1 both stores open, 2 failed */

static int open_one(store *st, flash_dev *d, uint32_t slot0, uint32_t slot1, uint32_t size,
                    uint32_t version, uint32_t max_payload, uint32_t *buf)
{
    store_config c;
    (void)memset(&c, 0, sizeof c);
    c.ops = &ops;
    c.dev = d;
    c.slot_addr[0] = slot0;
    c.slot_addr[1] = slot1;
    c.slot_size = size;
    c.version = version;
    c.max_payload = max_payload;
    c.buf = buf;
    c.ops_per_poll = FLASH_OPS_PER_POLL;
    c.max_busy_polls = 4u; /* never busy between calls: operations end inside them */
    return store_open(st, &c);
}

static int ensure_open(void)
{
    if (opened) { return opened == 1u ? 0 : -1; }
#ifdef PLUMB_BOARD_QEMU
    qemu_attach(&qm, qmem, FLASH_CONFIG_SLOT0, QEMU_SECTOR, 250000u);      /* the 16 KiB typical */
    qemu_attach(&qw, qwmem, FLASH_WEIGHTS_SLOT0, QEMU_W_SECTOR, 1000000u); /* the 128 KiB typical */
#endif
    const int a = open_one(&cfg_store, &cfg_dev, FLASH_CONFIG_SLOT0, CFG_SLOT1, CFG_SLOT_SIZE,
                           FLASH_CONFIG_VERSION, FLASH_CONFIG_MAX_PAYLOAD, copy);
    const int b = open_one(&w_store, &w_dev, FLASH_WEIGHTS_SLOT0, W_SLOT1, W_SLOT_SIZE,
                           FLASH_WEIGHTS_VERSION, WEIGHTS_MAX_PAYLOAD, wcopy);
    opened = a == 0 && b == 0 ? 1u : 2u;
    return opened == 1u ? 0 : -1;
}

static int poll_result(store *st)
{
    const store_result r = store_poll(st);
    if (r == STORE_PENDING) { return HAL_CONFIG_PENDING; }
    if (r == STORE_OK) { return 0; }
    flash_stats.last_error = st->last_error;
    flash_stats.last_flags = st->last_flags;
    return -1;
}

int hal_config_save_start(const void *data, uint32_t len)
{
    if (ensure_open() != 0) { return -1; }
    return store_save_start(&cfg_store, data, len);
}

int hal_config_poll(void)
{
    if (ensure_open() != 0) { return -1; }
    return poll_result(&cfg_store);
}

/* The newest good set, only when it is exactly `len` bytes (a different
 * length is another layout: refused). */
int hal_config_load(void *data, uint32_t len)
{
    if (ensure_open() != 0) { return -1; }
    const int32_t n = store_load(&cfg_store, data, len);
    if (n < 0) { flash_stats.last_error = cfg_store.last_error; }
    return n == (int32_t)len ? 0 : -1;
}

uint32_t hal_weights_capacity(void) { return WEIGHTS_MAX_PAYLOAD; }

void *hal_weights_buffer(void) { return wcopy; }

int hal_weights_save_start(const void *data, uint32_t len)
{
    if (ensure_open() != 0) { return -1; }
    return store_save_start(&w_store, data, len);
}

int hal_weights_poll(void)
{
    if (ensure_open() != 0) { return -1; }
    return poll_result(&w_store);
}

int32_t hal_weights_load(void *data, uint32_t cap)
{
    if (ensure_open() != 0) { return -1; }
    const int32_t n = store_load(&w_store, data, cap);
    if (n < 0) { flash_stats.last_error = w_store.last_error; }
    return n;
}
