/* HSE + PLL to 168 MHz (AHB 168, APB1 42, APB2 84 MHz), 5 flash wait states
 * set before the switch. Every wait is bounded: without a crystal (or in
 * QEMU, whose RCC reads 0) the core stays on the 16 MHz HSI and the fault
 * is flagged, instead of hanging before the console is up. */
#include "board.h"
#include "regs.h"

uint32_t board_sysclk_hz = 16000000u, board_apb1_hz = 16000000u, board_apb2_hz = 16000000u;
uint8_t board_clock_fault;

#define PLL_M (PLUMB_HSE_HZ / 1000000u) /* 1 MHz PLL input */
#define PLL_N 336u                      /* VCO 336 MHz */
#define PLL_P 2u                        /* 168 MHz */
#define PLL_Q 7u                        /* 48 MHz (USB, unused) */

static int wait_set(volatile uint32_t *reg, uint32_t mask)
{
    for (uint32_t i = 0; i < 200000u; i++)
        if (*reg & mask) return 0;
    return -1;
}

void clock_init(void)
{
    RCC_CR |= RCC_CR_HSEON;
    if (wait_set(&RCC_CR, RCC_CR_HSERDY) != 0) {
        board_clock_fault = 1;
        return;
    }
    RCC_PLLCFGR = PLL_M | (PLL_N << 6) | (((PLL_P / 2u) - 1u) << 16) | (1u << 22) /* HSE */ |
                  (PLL_Q << 24);
    RCC_CR |= RCC_CR_PLLON;
    if (wait_set(&RCC_CR, RCC_CR_PLLRDY) != 0) {
        board_clock_fault = 1;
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
            return;
        }
    }
    board_clock_fault = 1;
}
