/*
 * HardFault (and MemManage/BusFault/UsageFault) record: the stacked frame
 * and the fault status registers go to a no-init RAM area, then the core
 * resets; after the reset, the record is printed on the console once.
 * Independent watchdog: 32 kHz LSI / 64, reloaded by the main loop.
 */
#include "board.h"
#include "regs.h"

#define FAULT_MAGIC 0xFA17C0DEu

typedef struct {
    uint32_t magic;
    uint32_t r0, r1, r2, r3, r12, lr, pc, psr;
    uint32_t cfsr, hfsr, mmfar, bfar, exc_return;
} fault_record;

__attribute__((section(".noinit"))) static fault_record last_fault;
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
    __asm volatile("dsb");
    SCB->AIRCR = SCB_AIRCR_VECTKEY | SCB_AIRCR_SYSRESETREQ;
    for (;;) {}
}

void fault_report_previous(void)
{
    board_reset_by_watchdog = (RCC_CSR & RCC_CSR_IWDGRSTF) != 0;
    RCC_CSR |= RCC_CSR_RMVF;
    if (board_reset_by_watchdog) console_puts("plumb: reset by the independent watchdog\n");
    if (last_fault.magic != FAULT_MAGIC) return;
    console_printf("plumb: FAULT before this reset: pc %08lx lr %08lx psr %08lx\n"
                   "       cfsr %08lx hfsr %08lx mmfar %08lx bfar %08lx exc_return %08lx\n"
                   "       r0 %08lx r1 %08lx r2 %08lx r3 %08lx r12 %08lx\n",
                   (unsigned long)last_fault.pc, (unsigned long)last_fault.lr,
                   (unsigned long)last_fault.psr, (unsigned long)last_fault.cfsr,
                   (unsigned long)last_fault.hfsr, (unsigned long)last_fault.mmfar,
                   (unsigned long)last_fault.bfar, (unsigned long)last_fault.exc_return,
                   (unsigned long)last_fault.r0, (unsigned long)last_fault.r1,
                   (unsigned long)last_fault.r2, (unsigned long)last_fault.r3,
                   (unsigned long)last_fault.r12);
    last_fault.magic = 0;
}

void watchdog_init(uint32_t timeout_ms)
{
    IWDG_KR = 0x5555u;
    IWDG_PR = 4u;                  /* /64: 500 Hz */
    IWDG_RLR = timeout_ms / 2u > 0xFFFu ? 0xFFFu : timeout_ms / 2u;
    IWDG_KR = 0xCCCCu;
    IWDG_KR = 0xAAAAu;
}

void watchdog_kick(void) { IWDG_KR = 0xAAAAu; }
