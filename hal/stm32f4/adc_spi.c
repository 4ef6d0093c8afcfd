/*
 * The angle sensor's ADC: an ADS131M02-class 24-bit delta-sigma converter
 * (TI ADS131M02: 2 channels, SPI mode 1, 24-bit words, DRDY active low).
 * SPI1: PA5 SCK, PA6 MISO, PA7 MOSI (AF5), PA4 chip select; DRDY on PB0
 * (EXTI0, falling edge). Each data-ready reads one frame (status, CH0, CH1,
 * CRC: 4 words of 24 bits) and hands CH0 to the sensor mailbox. Every wait
 * on the SPI is bounded: a stuck transfer counts a timeout and the sample
 * is skipped (the sample ISR then sees it stale), nothing blocks.
 */
#include "board.h"
#include "regs.h"

volatile uint32_t adc_timeouts, adc_reads;
static uint32_t seq;

static int xfer(uint8_t out, uint8_t *in)
{
    uint32_t i = 0;
    while (!(SPI1->SR & SPI_SR_TXE))
        if (++i > 2000u) return -1;
    SPI1->DR = out;
    i = 0;
    while (!(SPI1->SR & SPI_SR_RXNE))
        if (++i > 2000u) return -1;
    *in = (uint8_t)SPI1->DR;
    return 0;
}

/* One 4-word frame; cmd is the first word sent. Returns 0 and words[4]. */
static int frame(uint32_t cmd, uint32_t words[4])
{
    GPIOA->BSRR = 1u << 20; /* CS low */
    int rc = 0;
    for (int w = 0; w < 4 && rc == 0; w++) {
        uint32_t v = 0;
        for (int b = 0; b < 3 && rc == 0; b++) {
            uint8_t in = 0;
            rc = xfer(w == 0 ? (uint8_t)(cmd >> (16 - 8 * b)) : 0u, &in);
            v = (v << 8) | in;
        }
        words[w] = v;
    }
    GPIOA->BSRR = 1u << 4; /* CS high */
    return rc;
}

int adc_init(void)
{
    RCC_AHB1ENR |= 1u | (1u << 1);
    RCC_APB2ENR |= (1u << 12) | (1u << 14); /* SPI1, SYSCFG */
    for (unsigned pin = 5; pin <= 7; pin++) {
        GPIOA->MODER = (GPIOA->MODER & ~(3u << (2 * pin))) | (2u << (2 * pin));
        GPIOA->AFR[0] = (GPIOA->AFR[0] & ~(0xFu << (4 * pin))) | (5u << (4 * pin));
    }
    GPIOA->MODER = (GPIOA->MODER & ~(3u << 8)) | (1u << 8); /* PA4 output */
    GPIOA->BSRR = 1u << 4;
    /* master, fPCLK/8 (10.5 MHz), CPOL 0, CPHA 1, software NSS */
    SPI1->CR1 = (1u << 2) | (2u << 3) | (1u << 0) | (1u << 9) | (1u << 8);
    SPI1->CR1 |= 1u << 6;
    /* read the ID register: RREG(0x00) = 0xA000, the answer comes in the next frame */
    uint32_t w[4];
    if (frame(0xA000u, w) != 0 || frame(0x0000u, w) != 0) return -1;
    if (((w[0] >> 16) & 0xF0u) != 0x20u || ((w[0] >> 8) & 0x0Fu) != 2u) return -1; /* 0x22xx */
    /* data ready: PB0, EXTI0 falling edge, same priority as the sample ISR
     * (neither preempts the other: the mailbox stays consistent) */
    SYSCFG_EXTICR1 = (SYSCFG_EXTICR1 & ~0xFu) | 1u; /* port B */
    EXTI_FTSR |= 1u;
    EXTI_IMR |= 1u;
    NVIC_IPR[IRQ_EXTI0] = 0x00;
    NVIC_ISER(IRQ_EXTI0 / 32) = 1u << (IRQ_EXTI0 % 32);
    return 0;
}

void EXTI0_IRQHandler(void)
{
    EXTI_PR = 1u;
    uint32_t w[4];
    if (frame(0x0000u, w) != 0) {
        adc_timeouts++;
        return;
    }
    adc_reads++;
    int32_t code = (int32_t)(w[1] << 8) >> 8; /* sign-extend 24 bits */
    board_sensor_put(code, seq++);
}
