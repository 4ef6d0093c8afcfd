/* USART1 (PA9 TX, PA10 RX, AF7): the SLCAN link. USART2 (PA2 TX, PA3 RX,
 * AF7): the debug console. 115200 8N1; RX interrupts fill a ring each (a
 * full ring drops the byte and counts it), TX is polled. */
#include <stdarg.h>
#include <stdio.h>

#include "board.h"
#include "regs.h"

#define BAUD 115200u
#define RING 512u /* power of two */

typedef struct {
    volatile uint8_t buf[RING];
    volatile uint32_t head, tail;
} ring_t;
static ring_t slcan_rx;
volatile uint32_t uart_rx_overruns;

static void pin_af7(gpio_t *g, unsigned pin)
{
    g->MODER = (g->MODER & ~(3u << (2 * pin))) | (2u << (2 * pin));
    g->AFR[pin / 8] = (g->AFR[pin / 8] & ~(0xFu << (4 * (pin % 8)))) | (7u << (4 * (pin % 8)));
}

static void usart_setup(usart_t *u, uint32_t pclk, int rx_irq)
{
    u->BRR = (pclk + BAUD / 2u) / BAUD; /* oversampling 16: mantissa.fraction */
    u->CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | (rx_irq ? USART_CR1_RXNEIE : 0u);
}

void uart_init(void)
{
    RCC_AHB1ENR |= 1u;            /* GPIOA */
    RCC_APB2ENR |= 1u << 4;       /* USART1 */
    RCC_APB1ENR |= 1u << 17;      /* USART2 */
    pin_af7(GPIOA, 9);
    pin_af7(GPIOA, 10);
    pin_af7(GPIOA, 2);
    pin_af7(GPIOA, 3);
    usart_setup(USART1, board_apb2_hz, 1);
    usart_setup(USART2, board_apb1_hz, 0);
    NVIC_IPR[IRQ_USART1] = 0x40; /* below the sample ISR (0x00) */
    NVIC_ISER(IRQ_USART1 / 32) = 1u << (IRQ_USART1 % 32);
}

void USART1_IRQHandler(void)
{
    const uint32_t sr = USART1->SR;
    if (sr & (USART_SR_RXNE | USART_SR_ORE)) {
        const uint8_t c = (uint8_t)USART1->DR; /* also clears ORE */
        if (sr & USART_SR_ORE) uart_rx_overruns++;
        const uint32_t h = slcan_rx.head;
        if (h - slcan_rx.tail < RING) {
            slcan_rx.buf[h % RING] = c;
            slcan_rx.head = h + 1u;
        } else {
            uart_rx_overruns++;
        }
    }
}

int uart_slcan_getc(void)
{
    const uint32_t t = slcan_rx.tail;
    if (t == slcan_rx.head) return -1;
    const int c = slcan_rx.buf[t % RING];
    slcan_rx.tail = t + 1u;
    return c;
}

static void put(usart_t *u, char c)
{
    for (uint32_t i = 0; i < 100000u && !(u->SR & USART_SR_TXE); i++) {}
    u->DR = (uint8_t)c;
}

void uart_slcan_write(const char *s, size_t n)
{
    for (size_t i = 0; i < n; i++) put(USART1, s[i]);
}

void console_puts(const char *s)
{
    for (; *s; s++) {
        if (*s == '\n') put(USART2, '\r');
        put(USART2, *s);
    }
}

void console_printf(const char *fmt, ...)
{
    char line[160];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(line, sizeof line, fmt, ap);
    va_end(ap);
    console_puts(line);
}
