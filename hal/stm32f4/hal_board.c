/*
 * hal/hal.h on the STM32F4 board: the sample path (the registered sample
 * handler, called from the sample-level interrupts with the ISR-busy pin
 * and the cycle counter around it), the missing-data-ready supervision,
 * the lock-step ring for samples from the bus, milliseconds, ISR masking
 * and the counters the node reports.
 *
 * Interrupt levels (NVIC priority byte, lower is more urgent):
 *   0x00  USART1 RX, CAN1 RX0: a few instructions each, into rings (never
 *         overrun, whatever the sample path costs);
 *   0x20  the sample level: EXTI0 (the ADC's data ready: the sample clock)
 *         and TIM2 (supervision: no data ready within 1.5 periods counts a
 *         late sample period; in lock-step it runs the queued bus samples);
 *   0x40+ CAN TX, UART TX, SysTick.
 * hal_isr_lock masks the sample level with BASEPRI (RX keeps running).
 *
 * Built for QEMU (PLUMB_BOARD_QEMU), whose TIM2 does not run at the
 * programmed rate, SysTick pends TIM2 once per sample period instead.
 */
#include <string.h>

#include "board.h"
#include "isr_load.h"
#include "regs.h"
#include "sampler.h"

#define SAMPLE_PRIO 0x20u

/* ---- the sample path --------------------------------------------------- */
static hal_sample_handler handler;
static void *handler_ctx;
volatile uint32_t board_sample_ticks; /* every sample-level interrupt (watchdog policy) */

void hal_sensor_set_handler(hal_sample_handler h, void *ctx)
{
    handler_ctx = ctx;
    handler = h;
}

/* ---- GPIO: LED PD12, ISR busy PC8 ------------------------------------ */
void board_gpio_init(void)
{
    RCC_AHB1ENR |= (1u << 2) | (1u << 3); /* GPIOC, GPIOD */
    GPIOD->MODER = (GPIOD->MODER & ~(3u << 24)) | (1u << 24);
    GPIOC->MODER = (GPIOC->MODER & ~(3u << 16)) | (1u << 16);
    GPIOC->OSPEEDR |= 3u << 16; /* fast edges for the scope */
}

void board_led(int on) { GPIOD->BSRR = on ? (1u << 12) : (1u << 28); }
void hal_isr_busy(int on) { GPIOC->BSRR = on ? (1u << 8) : (1u << 24); }

/* ---- cycle counter ---------------------------------------------------- */
uint8_t board_have_dwt;

void board_cycles_init(void)
{
    DEMCR |= DEMCR_TRCENA;
    DWT_CYCCNT = 0;
    DWT_CTRL |= 1u;
    const uint32_t a = DWT_CYCCNT;
    for (volatile int i = 0; i < 10; i++) {}
    board_have_dwt = DWT_CYCCNT != a ? 1u : 0u; /* QEMU has no DWT: reads 0 */
}

/* Without DWT: elapsed SysTick counts (a down-counter reloading every
 * LOAD+1 cycles), good for intervals shorter than one reload. */
uint32_t board_cycles(void)
{
    if (board_have_dwt != 0u) { return DWT_CYCCNT; }
    return SYSTICK->LOAD - SYSTICK->VAL; /* counts up within one reload */
}

static uint32_t cycles_between(uint32_t a, uint32_t b)
{
    if (board_have_dwt != 0u) { return b - a; }
    const uint32_t period = SYSTICK->LOAD + 1u;
    return b >= a ? b - a : b + period - a;
}

/* ---- sample delivery ------------------------------------------------- */
volatile isr_stats board_isr = {0, 0xFFFFFFFFu, 0, 0};

/* One sample through the handler, timed, with the busy pin high. */
static void deliver(const hal_sample *smp)
{
    GPIOC->BSRR = 1u << 8; /* ISR busy (PC8) */
    const uint32_t c0 = board_cycles();
    if (handler != NULL) { handler(handler_ctx, smp); }
    const uint32_t c = cycles_between(c0, board_cycles());
    GPIOC->BSRR = 1u << 24;
    board_isr.count++;
    board_isr.sum += c;
    if (c < board_isr.min) { board_isr.min = c; }
    if (c > board_isr.max) { board_isr.max = c; }
}

/* Supervision (hal/drivers/sampler.h): TIM2 counts from the last data
 * ready; it expires after 1.5 sample periods, then every period, and each
 * expiry is one missing data ready. */
static uint32_t period_ticks;
static sampler smp_state;

static void arm(uint32_t half_periods)
{
#ifndef PLUMB_BOARD_QEMU
    TIM2->CNT = 0;
    TIM2->ARR = period_ticks * half_periods / 2u - 1u;
#else
    (void)half_periods; /* SysTick drives the sample level; no ADC to supervise */
#endif
}

void board_sample_deliver(int32_t code, uint32_t seq)
{
    board_sample_ticks++;
    arm(sampler_data_ready(&smp_state));
    const hal_sample smp = {.code = code, .is_code = 1, .seq = seq};
    deliver(&smp);
}

void board_sample_bad(void)
{
    board_sample_ticks++;
    sampler_bad(&smp_state);
}

void hal_sensor_feed(const hal_sample *smp)
{
    if (sampler_feed(&smp_state, smp) != 0) { board_sample_pend(); }
}

void TIM2_IRQHandler(void)
{
    const uint32_t sr = TIM2->SR;
    TIM2->SR = 0;
    board_sample_ticks++;
    if ((sr & 1u) != 0u) { /* the period ended without a data ready */
        const uint32_t next = sampler_timeout(&smp_state);
        if (next != 0u) { TIM2->ARR = period_ticks * next / 2u - 1u; }
    }
    hal_sample smp;
    while (sampler_next(&smp_state, &smp) != 0) { deliver(&smp); }
}

void board_sample_pend(void) { NVIC_ISPR(NVIC_WORD(IRQ_TIM2)) = NVIC_BIT(IRQ_TIM2); }

/* ---- time ------------------------------------------------------------- */
static volatile uint32_t ticks;

#ifdef PLUMB_BOARD_QEMU
void SysTick_Handler(void)
{
    ticks++;
    board_sample_pend(); /* the sample level runs once per period, as TIM2 would */
}
void board_supervision_start(int adc)
{
    sampler_init(&smp_state, adc); /* SysTick already ticks at the sample rate */
}
uint32_t hal_millis(void)
{
    return (uint32_t)((uint64_t)ticks * 1000u * PLUMB_ADC_RATE_DEN / PLUMB_ADC_RATE_NUM);
}
static void systick_start(void)
{
    SYSTICK->LOAD = plumb_adc_period_ticks(board_sysclk_hz) - 1u;
    SYSTICK->VAL = 0;
    SYSTICK->CTRL = SYSTICK_ENABLE | SYSTICK_TICKINT | SYSTICK_CLKSOURCE;
}
#else
void SysTick_Handler(void) { ticks++; }
uint32_t hal_millis(void) { return ticks; }
/* TIM2 from the same clock as the ADC's CLKIN: its period is the ADC's
 * exactly (sample_clock.h). Without an ADC it still ticks once per period
 * (the watchdog's evidence that the sample level runs), counting nothing
 * late. */
void board_supervision_start(int adc)
{
    RCC_APB1ENR |= 1u; /* TIM2: clock 2 x APB1 when APB1 is divided */
    const uint32_t tclk = board_apb1_hz == board_sysclk_hz ? board_apb1_hz : 2u * board_apb1_hz;
    period_ticks = plumb_adc_period_ticks(tclk);
    sampler_init(&smp_state, adc);
    TIM2->PSC = 0;
    TIM2->ARR = period_ticks * (adc ? SAMPLER_ARM_FIRST : SAMPLER_ARM_NEXT) / 2u - 1u;
    TIM2->DIER = 1u; /* UIE */
    TIM2->EGR = 1u;
    TIM2->SR = 0;
    TIM2->CR1 = 1u;
}
static void systick_start(void)
{
    SYSTICK->LOAD = board_sysclk_hz / 1000u - 1u;
    SYSTICK->VAL = 0;
    SYSTICK->CTRL = SYSTICK_ENABLE | SYSTICK_TICKINT | SYSTICK_CLKSOURCE;
}
#endif

void board_time_init(void)
{
    SCB->SHPR[11] = 0x80; /* SysTick below the sample level */
    NVIC_IPR[IRQ_TIM2] = SAMPLE_PRIO;
    NVIC_ISER(NVIC_WORD(IRQ_TIM2)) = NVIC_BIT(IRQ_TIM2);
    systick_start();
}


/* Mask the sample level (and everything below it); RX keeps running. */
void hal_isr_lock(void)
{
    const uint32_t v = SAMPLE_PRIO;
    __asm volatile("msr basepri, %0\n isb" ::"r"(v) : "memory");
}

void hal_isr_unlock(void)
{
    const uint32_t v = 0;
    __asm volatile("msr basepri, %0" ::"r"(v) : "memory");
}

/* ---- CAN / SLCAN output ---------------------------------------------- */
int hal_can_set_filter(const uint32_t *ids, unsigned n) { return can_set_filter(ids, n); }

int hal_can_send(const hal_can_frame *f)
{
    (void)slcan_send(f); /* a frame the link cannot carry is counted in link_dropped */
    return can_send(f);
}

/* ---- counters ---------------------------------------------------------- */
void hal_counters_get(hal_counters *out)
{
    static isr_load load; /* main loop only */
    *out = (hal_counters){0};
    hal_isr_lock(); /* a consistent copy: the 64-bit sum is two words, count of the same sample */
    const uint32_t count = board_isr.count, max = board_isr.max;
    const uint64_t sum = board_isr.sum;
    hal_isr_unlock();
    /* the mean over the last >= 256 samples, as deltas: right across the
     * count's wrap, never a division by 0 (isr_load.h) */
    out->isr_load_x100 =
        isr_load_update(&load, count, sum, plumb_adc_period_ticks(board_sysclk_hz));
    out->isr_max = max;
    out->samples_received = smp_state.received;
    out->samples_missed = smp_state.missed;
    out->samples_late = smp_state.late;
    out->samples_bad = smp_state.bad;
    out->tx_dropped = can_tx_dropped;
    out->link_dropped = slcan_link_dropped();
    out->rx_overruns = can_rx_overruns + slcan_rx_overruns();
    can_poll_errors(&out->bus_error, &out->error_passive, &out->bus_off, &out->bus_errors);
    out->bus_off_events = can_bus_off_events;
    out->clock_fault = board_clock_fault != 0u ? 1u : 0u;
    out->can_down = can_down_reason() != CAN_UP;
}

/* ---- device unique ID (the unlock key's source: docs/security.md) ------ */
#define UID_BASE 0x1FFF7A10u /* RM0090 39.1: 96 bits, three words */

/* Start-up only, so in flash: this file's code and constants are otherwise
 * RAM-resident (stm32f405.ld places .text.* and .rodata.* of hal_board.c in
 * .ramfunc; these section names match only the flash rules). */
#define UID_FLASH_CODE __attribute__((section(".text_flash.hal_device_uid"), noinline))
static const char uid_fmt[] __attribute__((section(".rodata_flash.uid_fmt"))) =
    "device UID %08lX-%08lX-%08lX (unlock key: plumb-cmd key UID; docs/security.md)\n";

UID_FLASH_CODE void hal_device_uid(uint32_t uid[3])
{
#ifdef PLUMB_BOARD_QEMU
    /* QEMU's netduinoplus2 maps no system memory (a read there is a bus
     * fault): the simulator's fixed ID (hal.h) */
    uid[0] = 0x4D554C50u;
    uid[1] = 0x49532D42u;
    uid[2] = 0x0000004Du;
#else
    const volatile uint32_t *u = (const volatile uint32_t *)UID_BASE;
    for (int i = 0; i < 3; i++) { uid[i] = u[i]; }
#endif
    static uint8_t told; /* once, at start (the node derives its key at init) */
    if (told == 0u) {
        told = 1u;
        console_printf(uid_fmt, (unsigned long)uid[0], (unsigned long)uid[1],
                       (unsigned long)uid[2]);
    }
}
