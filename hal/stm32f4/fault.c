/*
 * Fault record, reset report and watchdog of the STM32F405/407 board
 * (docs/board.md "Watchdog policy", "Reset reports"). The decisions are in
 * hal/drivers/resetlog.c (host-tested); this file only reads and writes the
 * registers.
 *
 * Reset record: a resetlog_record in .noinit RAM (not cleared by the
 * startup code, kept across every reset but a power cycle). The HardFault
 * handler (startup.c -> fault_capture) marks it with the stacked pc and
 * SCB->CFSR and resets the core (SYSRESETREQ); at the next boot
 * reset_decode() reads RCC_CSR's reset flags (IWDGRSTF, WWDGRSTF, SFTRSTF,
 * PORRSTF, PINRSTF, BORRSTF, LPWRRSTF), clears them (RMVF), and combines
 * flags and record into hal_reset_info: cause, pc, cfsr, and the count of
 * watchdog and fault resets since the last power-on. The node sends it once
 * after boot as RESET_REPORT (hal_reset_info_get); the console report of
 * the stacked registers stays (fault_report_previous).
 *
 * Watchdog: the IWDG on the LSI (32 kHz nominal, 17..47 kHz on the
 * F405/407: a 500 ms setting fires after 340..940 ms), prescaler /64. It is
 * reloaded only by watchdog_service(), and only when both the sample-level
 * interrupt ticks and the main loop's pass counter advanced since the
 * previous reload; IWDG_KR = 0xAAAA is written nowhere else (the QEMU
 * real-time test counts those writes).
 */
#include "board.h"
#include "regs.h"
#include "resetlog.h"

#define FAULT_MAGIC 0xFA17C0DEu
#define IWDG_SR REG32(0x4000300Cu) /* PVU bit 0, RVU bit 1: update in progress */

/* The whole stacked frame and the fault status registers, for the console. */
typedef struct {
    uint32_t magic;
    uint32_t r0, r1, r2, r3, r12, lr, pc, psr;
    uint32_t cfsr, hfsr, mmfar, bfar, exc_return;
} fault_record;

__attribute__((section(".noinit"))) static fault_record last_fault;
__attribute__((section(".noinit"))) static resetlog_record reset_record;
static hal_reset_info reset_info; /* decoded once per boot */
static uint8_t reset_decoded;
uint8_t board_reset_by_watchdog;

void fault_capture(const uint32_t *frame, uint32_t exc_return);
__attribute__((used)) void fault_capture(const uint32_t *frame, uint32_t exc_return)
{
    last_fault.r0 = frame[0];
    last_fault.r1 = frame[1];
    last_fault.r2 = frame[2];
    last_fault.r3 = frame[3];
    last_fault.r12 = frame[4];
    last_fault.lr = frame[5];
    last_fault.pc = frame[6];
    last_fault.psr = frame[7];
    last_fault.cfsr = SCB->CFSR;
    last_fault.hfsr = SCB->HFSR;
    last_fault.mmfar = SCB->MMFAR;
    last_fault.bfar = SCB->BFAR;
    last_fault.exc_return = exc_return;
    last_fault.magic = FAULT_MAGIC;
    resetlog_note_fault(&reset_record, last_fault.pc, last_fault.cfsr);
    __asm volatile("dsb");
    SCB->AIRCR = SCB_AIRCR_VECTKEY | SCB_AIRCR_SYSRESETREQ;
    for (;;) {}
}

/* Read and clear the reset flags, update the record: once per boot. */
static void reset_decode(void)
{
    if (reset_decoded != 0u) { return; }
    const uint32_t csr = RCC_CSR;
    RCC_CSR = csr | RCC_CSR_RMVF;
    resetlog_boot(&reset_record, csr, &reset_info);
    board_reset_by_watchdog = reset_info.cause == (uint8_t)HAL_RESET_WATCHDOG ? 1u : 0u;
    reset_decoded = 1;
}

void hal_reset_info_get(hal_reset_info *out)
{
    reset_decode();
    *out = reset_info;
}

void fault_report_previous(void)
{
    reset_decode();
    console_printf("plumb: reset cause %s, %u watchdog/fault resets since power-on\n",
                   resetlog_cause_str(reset_info.cause), (unsigned)reset_info.count);
    if (reset_info.cause == (uint8_t)HAL_RESET_FAULT && last_fault.magic == FAULT_MAGIC) {
        /* one line per call: console_printf formats at most 160 characters */
        console_printf("plumb: FAULT before this reset: pc %08lx lr %08lx psr %08lx\n",
                       (unsigned long)last_fault.pc, (unsigned long)last_fault.lr,
                       (unsigned long)last_fault.psr);
        console_printf("       cfsr %08lx hfsr %08lx mmfar %08lx bfar %08lx exc_return %08lx\n",
                       (unsigned long)last_fault.cfsr, (unsigned long)last_fault.hfsr,
                       (unsigned long)last_fault.mmfar, (unsigned long)last_fault.bfar,
                       (unsigned long)last_fault.exc_return);
        console_printf("       r0 %08lx r1 %08lx r2 %08lx r3 %08lx r12 %08lx\n",
                       (unsigned long)last_fault.r0, (unsigned long)last_fault.r1,
                       (unsigned long)last_fault.r2, (unsigned long)last_fault.r3,
                       (unsigned long)last_fault.r12);
    }
    last_fault.magic = 0;
}

/* ---- watchdog ------------------------------------------------------------ */

static wdg_policy wdg;
volatile uint32_t watchdog_kicks, watchdog_held, watchdog_last_kick_ms, watchdog_max_gap_ms;

void watchdog_init(uint32_t timeout_ms)
{
    uint32_t reload = timeout_ms / 2u; /* 500 Hz counter: 32 kHz / 64 */
    if (reload < 1u) { reload = 1u; }
    if (reload > 0xFFFu) { reload = 0xFFFu; }
    IWDG_KR = 0xCCCCu; /* start: also starts the LSI */
    IWDG_KR = 0x5555u; /* unlock PR and RLR */
    IWDG_PR = 4u;      /* /64 */
    IWDG_RLR = reload;
    /* the new values cross into the LSI domain in a few LSI periods
     * (about 0.2 ms); bounded: QEMU has no IWDG and reads 0 */
    for (uint32_t i = 0; i < 200000u && (IWDG_SR & 3u) != 0u; i++) {}
    wdg_policy_init(&wdg);
    IWDG_KR = 0xAAAAu; /* load the counter with the new reload value */
    watchdog_kicks = 1;
    watchdog_held = 0;
    watchdog_max_gap_ms = 0;
    watchdog_last_kick_ms = hal_millis();
}

int watchdog_service(uint32_t sample_ticks, uint32_t loop_passes)
{
    if (!wdg_policy_check(&wdg, sample_ticks, loop_passes)) {
        watchdog_held = wdg.held;
        return 0;
    }
    IWDG_KR = 0xAAAAu;
    const uint32_t now = hal_millis(), gap = now - watchdog_last_kick_ms;
    if (gap > watchdog_max_gap_ms) { watchdog_max_gap_ms = gap; }
    watchdog_last_kick_ms = now;
    watchdog_kicks = watchdog_kicks + 1u;
    return 1;
}
