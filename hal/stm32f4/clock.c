/* HSE + PLL to 168 MHz (AHB 168, APB1 42, APB2 84 MHz), 5 flash wait states
 * set before the switch. Every wait is bounded: without a crystal (or in
 * QEMU, whose RCC reads 0) the core stays on the 16 MHz HSI with all bus
 * prescalers at /1, and board_clock_fault says why (CLOCK_FAULT_*), instead
 * of hanging before the console is up. On HSI every ISR takes about 10x
 * longer (16 against 168 MHz) and CAN is kept off (can_bxcan.c: the HSI is
 * outside CAN's oscillator tolerance); hal_counters.clock_fault reports it.
 *
 * Once on the PLL the clock security system (CSS) watches the crystal: if
 * it stops, the hardware switches SYSCLK to HSI and raises the NMI; the
 * handler below resets the board, which then starts on HSI as above (the
 * CAN bit timing and every baud rate were computed for the crystal). */
#include "board.h"
#include "regs.h"

uint32_t board_sysclk_hz = 16000000u, board_apb1_hz = 16000000u, board_apb2_hz = 16000000u;
uint8_t board_clock_fault;

#define RCC_CIR REG32(RCC_BASE + 0x0Cu)
#define RCC_CR_CSSON (1u << 19)
#define RCC_CIR_CSSF (1u << 7)
#define RCC_CIR_CSSC (1u << 23)
#define RCC_CFGR_SW_MASK 3u
#define RCC_CFGR_PRESCALERS ((0xFu << 4) | (7u << 10) | (7u << 13)) /* HPRE, PPRE1, PPRE2 */

#define PLL_M (PLUMB_HSE_HZ / 1000000u) /* 1 MHz PLL input */
#define PLL_N 336u                      /* VCO 336 MHz */
#define PLL_P 2u                        /* 168 MHz */
#define PLL_Q 7u                        /* 48 MHz (USB, unused) */

static int wait_set(const volatile uint32_t *reg, uint32_t mask)
{
    for (uint32_t i = 0; i < 200000u; i++) {
        if ((*reg & mask) != 0u) { return 0; }
    }
    return -1;
}

/* Back to a clean HSI state: SYSCLK = HSI, prescalers /1, PLL and HSE off. */
static void stay_on_hsi(uint8_t reason)
{
    RCC_CFGR &= ~(RCC_CFGR_SW_MASK | RCC_CFGR_PRESCALERS);
    for (uint32_t i = 0; i < 200000u && ((RCC_CFGR >> 2) & 3u) != 0u; i++) {}
    RCC_CR &= ~(RCC_CR_PLLON | RCC_CR_CSSON);
    RCC_CR &= ~RCC_CR_HSEON;
    board_sysclk_hz = board_apb1_hz = board_apb2_hz = 16000000u;
    board_clock_fault = reason;
}

void clock_init(void)
{
    board_clock_fault = CLOCK_OK;
    RCC_CR |= RCC_CR_HSEON;
    if (wait_set(&RCC_CR, RCC_CR_HSERDY) != 0) {
        stay_on_hsi(CLOCK_FAULT_HSE);
        return;
    }
    RCC_PLLCFGR = PLL_M | (PLL_N << 6) | (((PLL_P / 2u) - 1u) << 16) | (1u << 22) /* HSE */ |
                  ((uint32_t)PLL_Q << 24);
    RCC_CR |= RCC_CR_PLLON;
    if (wait_set(&RCC_CR, RCC_CR_PLLRDY) != 0) {
        stay_on_hsi(CLOCK_FAULT_PLL);
        return;
    }
    /* 5 wait states at 168 MHz / 3.3 V, prefetch and caches on */
    FLASH_ACR = 5u | (1u << 8) | (1u << 9) | (1u << 10);
    /* AHB /1, APB1 /4, APB2 /2, then switch to the PLL */
    RCC_CFGR = (RCC_CFGR & ~0xFCF3u) | (5u << 10) | (4u << 13) | 2u;
    for (uint32_t i = 0; i < 200000u; i++) {
        if (((RCC_CFGR >> 2) & 3u) == 2u) {
            board_sysclk_hz = 168000000u;
            board_apb1_hz = 42000000u;
            board_apb2_hz = 84000000u;
            RCC_CR |= RCC_CR_CSSON;
            return;
        }
    }
    stay_on_hsi(CLOCK_FAULT_SWITCH);
}

const char *clock_fault_str(uint8_t reason)
{
    switch (reason) {
    case CLOCK_OK: return "HSE + PLL";
    case CLOCK_FAULT_HSE: return "HSE not ready: on HSI";
    case CLOCK_FAULT_PLL: return "PLL not locked: on HSI";
    case CLOCK_FAULT_SWITCH: return "switch to the PLL failed: on HSI";
    default: return "clock fault";
    }
}

/* CSS: the crystal stopped while the PLL ran from it. The hardware is on
 * HSI already, with the crystal's prescalers: reset and start clean. */
void NMI_Handler(void)
{
    if (RCC_CIR & RCC_CIR_CSSF) {
        RCC_CIR = RCC_CIR_CSSC;
        __asm volatile("dsb");
        SCB->AIRCR = SCB_AIRCR_VECTKEY | SCB_AIRCR_SYSRESETREQ;
        for (;;) {}
    }
}
