/*
 * The angle sensor's ADC on the board: a TI ADS131M02 (driver logic in
 * hal/drivers/ads131m02.c; datasheet facts in its header), and the sample
 * clock (sample_clock.h).
 *
 * Wiring (STM32F405 AF table, RM0090):
 *   SPI1  PA5 SCK, PA6 MISO, PA7 MOSI (AF5); PA4 chip select (GPIO, held low
 *         over the whole 12-byte frame); mode 1 (CPOL 0, CPHA 1), 8-bit,
 *         MSB first, fPCLK2 / 8 = 10.5 MHz (the ADS131M02 allows 25 MHz).
 *         SCK and MOSI at "fast" speed (OSPEEDR 10b): edges of a few ns for
 *         a 95 ns clock; CS at medium; MISO with a pull-down, so a missing
 *         chip reads as all zeros, never as noise.
 *   CLKIN PA8 = TIM1_CH1 (AF1), PWM from the 168 MHz timer clock / 21 =
 *         8 MHz, duty 10/21 (sample_clock.h), fast speed.
 *   SYNC/RESET  PB1, push-pull, high; low >= 2048 tCLKIN resets the chip.
 *   DRDY  PB0 = EXTI0, falling edge, pull-up: the sample clock.
 *
 * EXTI0 (priority 0x20, the sample level) reads one frame through the
 * driver and hands the code to board_sample_deliver(), or counts
 * board_sample_bad() when the frame is refused (CRC, status, SPI timeout).
 * A frame takes ~12 us (~2000 cycles) of the 1.024 ms period. Every SPI wait
 * is bounded.
 */
#include "ads131m02.h"
#include "board.h"
#include "regs.h"

/* TIM1 (advanced-control timer, APB2), RM0090 17.4: only what is used. */
#define TIM1_BASE 0x40010000u
#define TIM1_CR1 REG32(TIM1_BASE + 0x00u)
#define TIM1_EGR REG32(TIM1_BASE + 0x14u)
#define TIM1_CCMR1 REG32(TIM1_BASE + 0x18u)
#define TIM1_CCER REG32(TIM1_BASE + 0x20u)
#define TIM1_PSC REG32(TIM1_BASE + 0x28u)
#define TIM1_ARR REG32(TIM1_BASE + 0x2Cu)
#define TIM1_CCR1 REG32(TIM1_BASE + 0x34u)
#define TIM1_BDTR REG32(TIM1_BASE + 0x44u)
#define TIM_CR1_CEN (1u << 0)
#define TIM_CR1_ARPE (1u << 7)
#define TIM_CCMR1_OC1PE (1u << 3)
#define TIM_CCMR1_OC1M_PWM1 (6u << 4)
#define TIM_CCER_CC1E (1u << 0)
#define TIM_BDTR_MOE (1u << 15)
#define RCC_APB2ENR_TIM1 (1u << 0)
#define RCC_APB2ENR_SPI1 (1u << 12)
#define RCC_APB2ENR_SYSCFG (1u << 14)

#define NVIC_ICPR(n) REG32(0xE000E280u + 4u * (n)) /* clear-pending */

#define SPI_WAIT_LOOPS 2000u /* per byte: ~10 us at 168 MHz; a byte takes 0.76 us */

enum { GPIO_IN = 0, GPIO_OUT = 1, GPIO_AF = 2 };
enum { SPEED_LOW = 0, SPEED_MEDIUM = 1, SPEED_FAST = 2 };
enum { PULL_NONE = 0, PULL_UP = 1, PULL_DOWN = 2 };

static void pin(gpio_t *g, unsigned n, unsigned mode, unsigned af, unsigned speed, unsigned pull)
{
    g->MODER = (g->MODER & ~(3u << (2u * n))) | (mode << (2u * n));
    g->OSPEEDR = (g->OSPEEDR & ~(3u << (2u * n))) | (speed << (2u * n));
    g->PUPDR = (g->PUPDR & ~(3u << (2u * n))) | (pull << (2u * n));
    g->OTYPER &= ~((uint32_t)1u << n); /* push-pull */
    volatile uint32_t *afr = &g->AFR[n / 8u];
    *afr = (*afr & ~(0xFu << (4u * (n % 8u)))) | (af << (4u * (n % 8u)));
}

static int spi_wait(uint32_t mask)
{
    for (uint32_t i = 0; i < SPI_WAIT_LOOPS; i++) {
        if (SPI1->SR & mask) { return 0; }
    }
    return -1;
}

/* The driver's transfer callback: one frame, CS (PA4) low throughout. */
static int spi_frame(void *ctx, const uint8_t *tx, uint8_t *rx, size_t n)
{
    (void)ctx;
    int rc = 0;
    (void)SPI1->DR; /* drop a stale byte (and with SR read below, a stale overrun) */
    (void)SPI1->SR;
    GPIOA->BSRR = 1u << (4u + 16u); /* CS low: td(CSSC) >= 16 ns passes before SCK */
    for (size_t i = 0; i < n && rc == 0; i++) {
        if (spi_wait(SPI_SR_TXE) != 0) {
            rc = -1;
            break;
        }
        SPI1->DR = tx[i];
        if (spi_wait(SPI_SR_RXNE) != 0) {
            rc = -1;
            break;
        }
        rx[i] = (uint8_t)SPI1->DR;
    }
    for (uint32_t i = 0; i < SPI_WAIT_LOOPS && (SPI1->SR & SPI_SR_BSY); i++) {
    }
    GPIOA->BSRR = 1u << 4u; /* CS high */
    return rc;
}

static void sync_reset_pin(void *ctx, int level)
{
    (void)ctx;
    GPIOB->BSRR = level ? 1u << 1u : 1u << (1u + 16u);
}

/* At least `us` microseconds: each loop pass takes >= 4 cycles. */
static void delay_us(void *ctx, uint32_t us)
{
    (void)ctx;
    const uint32_t n = us * (board_sysclk_hz / 4000000u) + 1u;
    for (volatile uint32_t i = 0; i < n; i++) {
    }
}

static ads131m02_data adc_data;
static const ads131m02_config adc_config = {
    .xfer = spi_frame,
    .sync_reset = sync_reset_pin,
    .delay_us = delay_us,
    .ctx = 0,
    .clkin_hz = PLUMB_ADC_CLKIN_HZ,
    .osr = PLUMB_ADC_OSR,
    .pwr = ADS131M02_PWR_HR,
    .gain_code = {0, 0},
    .channels = 3, /* CH0: the angle sensor; CH1 converted too (spare input) */
};
static const ads131m02_dev adc_dev = {.config = &adc_config, .data = &adc_data};
static int adc_err = ADS131M02_ERR_NO_DEVICE;
static uint8_t adc_up;
static uint32_t adc_seq;

/* CLKIN: TIM1_CH1 PWM at PLUMB_ADC_CLKIN_HZ from the timer clock actually
 * running (168 MHz on the PLL; 16 MHz on the HSI, APB2 undivided). */
static int clkin_start(void)
{
    const uint32_t tclk = board_apb2_hz == board_sysclk_hz ? board_apb2_hz : 2u * board_apb2_hz;
    const uint32_t div = tclk / PLUMB_ADC_CLKIN_HZ;
    if (div < 2u || div * PLUMB_ADC_CLKIN_HZ != tclk) { return -1; } /* not exact: no sample clock */
    RCC_APB2ENR |= RCC_APB2ENR_TIM1;
    TIM1_CR1 = 0;
    TIM1_PSC = 0;
    TIM1_ARR = div - 1u;
    TIM1_CCR1 = div / 2u; /* high for floor(div/2) ticks: 10/21 = 47.6 %, 1/2 on the HSI */
    TIM1_CCMR1 = TIM_CCMR1_OC1M_PWM1 | TIM_CCMR1_OC1PE;
    TIM1_CCER = TIM_CCER_CC1E;
    TIM1_BDTR = TIM_BDTR_MOE; /* advanced timer: outputs need the main output enable */
    TIM1_EGR = 1u;            /* load PSC, ARR, CCR1 */
    TIM1_CR1 = TIM_CR1_ARPE | TIM_CR1_CEN;
    return 0;
}

int adc_init(void)
{
    RCC_AHB1ENR |= (1u << 0) | (1u << 1); /* GPIOA, GPIOB */
    RCC_APB2ENR |= RCC_APB2ENR_SPI1 | RCC_APB2ENR_SYSCFG;
    GPIOA->BSRR = 1u << 4u; /* CS high before it becomes an output */
    GPIOB->BSRR = 1u << 1u; /* SYNC/RESET high: running */
    pin(GPIOA, 4, GPIO_OUT, 0, SPEED_MEDIUM, PULL_NONE);
    pin(GPIOA, 5, GPIO_AF, 5, SPEED_FAST, PULL_NONE);
    pin(GPIOA, 6, GPIO_AF, 5, SPEED_FAST, PULL_DOWN);
    pin(GPIOA, 7, GPIO_AF, 5, SPEED_FAST, PULL_NONE);
    pin(GPIOA, 8, GPIO_AF, 1, SPEED_FAST, PULL_NONE);
    pin(GPIOB, 1, GPIO_OUT, 0, SPEED_LOW, PULL_NONE);
    pin(GPIOB, 0, GPIO_IN, 0, SPEED_LOW, PULL_UP);
    /* master, fPCLK/8, CPOL 0, CPHA 1, 8-bit, MSB first, software NSS */
    SPI1->CR1 = (1u << 2) | (2u << 3) | (1u << 0) | (1u << 9) | (1u << 8);
    SPI1->CR1 |= 1u << 6; /* SPE */
    adc_up = 0;
    if (clkin_start() != 0) {
        adc_err = ADS131M02_ERR_CONFIG;
        return -1;
    }
    adc_err = ads131m02_init(&adc_dev);
    if (adc_err != (int)ADS131M02_OK) { return -1; }
    /* DRDY: PB0 on EXTI0, falling edge, the sample priority */
    SYSCFG_EXTICR1 = (SYSCFG_EXTICR1 & ~0xFu) | 1u; /* port B */
    EXTI_FTSR |= 1u;
    EXTI_PR = 1u; /* an edge from the configuration frames */
    EXTI_IMR |= 1u;
    NVIC_IPR[IRQ_EXTI0] = 0x20;
    NVIC_ISER(NVIC_WORD(IRQ_EXTI0)) = NVIC_BIT(IRQ_EXTI0);
    adc_up = 1;
    return 0;
}

int adc_error(void) { return adc_err; }

const char *adc_error_str(void) { return ads131m02_strerror(adc_err); }

int adc_service(void)
{
    if (!adc_up || adc_data.ready) { return 0; }
    /* the chip reset itself (status RESET flag): configure it again, the
     * sample interrupt off meanwhile (< 1 ms; those periods count as late) */
    NVIC_ICER(NVIC_WORD(IRQ_EXTI0)) = NVIC_BIT(IRQ_EXTI0);
    adc_err = ads131m02_init(&adc_dev);
    EXTI_PR = 1u; /* edges seen while configuring: not conversions to read */
    NVIC_ICPR(NVIC_WORD(IRQ_EXTI0)) = NVIC_BIT(IRQ_EXTI0);
    if (adc_err != (int)ADS131M02_OK) { return -1; }
    NVIC_ISER(NVIC_WORD(IRQ_EXTI0)) = NVIC_BIT(IRQ_EXTI0);
    return 0;
}

void EXTI0_IRQHandler(void)
{
    EXTI_PR = 1u;
    adc_seq++; /* one per data-ready: a refused frame leaves a gap */
    ads131m02_frame f;
    if (ads131m02_read_frame(&adc_dev, &f) == (int)ADS131M02_OK) {
        board_sample_deliver(f.ch[0], adc_seq);
    } else {
        board_sample_bad();
    }
}
