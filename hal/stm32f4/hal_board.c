/*
 * hal/hal.h on the STM32F4 board: the sensor mailbox, the sample timer and
 * its ISR (the one per-sample function, with the ISR-busy pin and the cycle
 * counter around it), CAN/SLCAN output, milliseconds, ISR masking and the
 * configuration flash sector.
 *
 * Sample timer: TIM2 update interrupt at the sample rate, the highest
 * priority (0). Built for QEMU (PLUMB_BOARD_QEMU), whose TIM2 does not run
 * at the programmed rate, SysTick ticks at the sample rate instead and
 * pends the same TIM2 interrupt: the ISR is the same function either way.
 * In lock-step (samples from the bus), each SENSOR_SAMPLE pends it once.
 */
#include <string.h>

#include "board.h"
#include "plumb/app.h"
#include "regs.h"

extern plumb_app board_app;

/* ---- sensor mailbox -------------------------------------------------- */
static volatile int32_t mb_code;
static volatile uint32_t mb_seq;
static volatile uint8_t mb_full;
volatile uint32_t board_sensor_overwritten;

void board_sensor_put(int32_t code, uint32_t seq)
{
    __asm volatile("cpsid i" ::: "memory"); /* a few instructions; the ISR may be waiting */
    if (mb_full) board_sensor_overwritten++;
    mb_code = code;
    mb_seq = seq;
    mb_full = 1;
    __asm volatile("cpsie i" ::: "memory");
}

int hal_sensor_read(hal_sample *out)
{
    if (!mb_full) return 0; /* only the sample ISR reads: no race with itself */
    out->code = mb_code;
    out->seq = mb_seq;
    out->is_code = 1;
    out->angle_rad = 0.0f;
    mb_full = 0;
    return 1;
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
    board_have_dwt = DWT_CYCCNT != a; /* QEMU has no DWT: reads 0 */
}

/* Without DWT: elapsed SysTick counts (a down-counter reloading every
 * LOAD+1 cycles), good for intervals shorter than one reload. */
uint32_t board_cycles(void)
{
    if (board_have_dwt) return DWT_CYCCNT;
    return SYSTICK->LOAD - SYSTICK->VAL; /* counts up within one reload */
}

static uint32_t cycles_between(uint32_t a, uint32_t b)
{
    if (board_have_dwt) return b - a;
    const uint32_t period = SYSTICK->LOAD + 1u;
    return b >= a ? b - a : b + period - a;
}

/* ---- the sample ISR --------------------------------------------------- */
volatile isr_stats board_isr = {0, 0xFFFFFFFFu, 0, 0};

void TIM2_IRQHandler(void)
{
    TIM2->SR = 0; /* update flag (no effect when pended by software) */
    const uint32_t c0 = board_cycles();
    plumb_app_sample_isr(&board_app); /* sets and clears the ISR-busy pin */
    const uint32_t c = cycles_between(c0, board_cycles());
    board_isr.count++;
    board_isr.sum += c;
    if (c < board_isr.min) board_isr.min = c;
    if (c > board_isr.max) board_isr.max = c;
}

void board_sample_pend(void) { NVIC_ISPR(IRQ_TIM2 / 32) = 1u << (IRQ_TIM2 % 32); }

/* ---- time ------------------------------------------------------------- */
static volatile uint32_t ticks;
static uint32_t tick_hz = 1000u;

#ifdef PLUMB_BOARD_QEMU
static volatile int sample_timer_on;
void SysTick_Handler(void)
{
    ticks++;
    if (sample_timer_on) board_sample_pend();
}
void board_timer_start(uint32_t rate_hz)
{
    (void)rate_hz; /* SysTick already ticks at the sample rate */
    sample_timer_on = 1;
}
void board_timer_stop(void) { sample_timer_on = 0; }
static void systick_start(void)
{
    tick_hz = PLUMB_SAMPLE_RATE_HZ;
    SYSTICK->LOAD = board_sysclk_hz / tick_hz - 1u;
    SYSTICK->VAL = 0;
    SYSTICK->CTRL = SYSTICK_ENABLE | SYSTICK_TICKINT | SYSTICK_CLKSOURCE;
}
#else
void SysTick_Handler(void) { ticks++; }
void board_timer_start(uint32_t rate_hz)
{
    RCC_APB1ENR |= 1u; /* TIM2: clock 2 x APB1 when APB1 is divided */
    const uint32_t tclk = board_apb1_hz == board_sysclk_hz ? board_apb1_hz : 2u * board_apb1_hz;
    TIM2->PSC = 0;
    TIM2->ARR = tclk / rate_hz - 1u;
    TIM2->DIER = 1u; /* UIE */
    TIM2->EGR = 1u;
    TIM2->SR = 0;
    TIM2->CR1 = 1u;
}
void board_timer_stop(void) { TIM2->CR1 = 0; }
static void systick_start(void)
{
    SYSTICK->LOAD = board_sysclk_hz / 1000u - 1u;
    SYSTICK->VAL = 0;
    SYSTICK->CTRL = SYSTICK_ENABLE | SYSTICK_TICKINT | SYSTICK_CLKSOURCE;
}
#endif

void board_time_init(void)
{
    SCB->SHPR[11] = 0x80; /* SysTick below the sample ISR */
    NVIC_IPR[IRQ_TIM2] = 0x00; /* the highest application priority */
    NVIC_ISER(IRQ_TIM2 / 32) = 1u << (IRQ_TIM2 % 32);
    systick_start();
}

uint32_t hal_millis(void) { return (uint32_t)((uint64_t)ticks * 1000u / tick_hz); }

void hal_isr_lock(void)
{
    NVIC_ICER(IRQ_TIM2 / 32) = 1u << (IRQ_TIM2 % 32);
    __asm volatile("dsb\n isb" ::: "memory");
}

void hal_isr_unlock(void) { NVIC_ISER(IRQ_TIM2 / 32) = 1u << (IRQ_TIM2 % 32); }

/* ---- CAN / SLCAN output ---------------------------------------------- */
int hal_can_send(const hal_can_frame *f)
{
    slcan_send(f);
    return can_send(f);
}

/* ---- configuration: flash sector 11 (128 KiB at 0x080E0000) ---------- */
extern const uint8_t __config_start[];

int hal_config_load(void *data, uint32_t len)
{
    if (len > 4096u) return -1;
    memcpy(data, __config_start, len); /* the node checks magic and checksum */
    return 0;
}

static int flash_wait(void)
{
    for (uint32_t i = 0; i < 50000000u; i++)
        if (!(FLASH_SR & FLASH_SR_BSY)) return 0;
    return -1;
}

/* Erasing stalls flash reads (the ISR runs from flash) for up to ~2 s:
 * samples are missed meanwhile, and counted. */
int hal_config_save(const void *data, uint32_t len)
{
    if (len > 4096u || (len & 3u)) return -1;
    FLASH_KEYR = 0x45670123u;
    FLASH_KEYR = 0xCDEF89ABu;
    int rc = flash_wait();
    if (rc == 0) {
        FLASH_CR = FLASH_CR_SER | (11u << FLASH_CR_SNB_SHIFT) | FLASH_CR_PSIZE_X32;
        FLASH_CR |= FLASH_CR_STRT;
        rc = flash_wait();
    }
    const uint32_t *src = data;
    volatile uint32_t *dst = (volatile uint32_t *)(uintptr_t)__config_start;
    for (uint32_t i = 0; rc == 0 && i < len / 4u; i++) {
        FLASH_CR = FLASH_CR_PG | FLASH_CR_PSIZE_X32;
        dst[i] = src[i];
        rc = flash_wait();
    }
    FLASH_CR = FLASH_CR_LOCK;
    if (rc == 0 && memcmp(__config_start, data, len) != 0) rc = -1; /* e.g. QEMU: ROM */
    return rc;
}
