/*
 * USART1 (PA9 TX, PA10 RX, AF7): the SLCAN link, 8N1 at PLUMB_SLCAN_BAUD
 * (115200), both directions by interrupt through the link's byte rings
 * (hal/drivers/slcan.h; the main-loop side is slcan.c).
 *
 * USART1_IRQHandler runs at priority 0x00, above the sample-level
 * interrupts (0x20): it is a few dozen instructions (no calls: the ring
 * operations are inline), so however long a sample ISR runs, a received
 * byte is taken out of the one-byte data register well within one byte
 * time (86.8 us at 115200) and the UART cannot overrun (ORE is still
 * counted). It is linked into RAM with this whole file (stm32f405.ld), so
 * it keeps running while the flash is erased. Its cost: one entry per byte,
 * at most 2 x 11520 entries/s at 115200 (about 1 % of the CPU at 168 MHz).
 *
 * TX: slcan_link_send() queues a frame and calls uart_slcan_tx_start(),
 * which enables the TXE interrupt; the handler writes one byte per TXE
 * and disables it when the ring is empty. A UART model that raises no TXE
 * interrupt (QEMU 7.2's stm32f2xx_usart: TXE is always set, only RXNE
 * interrupts) is detected at start-up, as on a real board with a part
 * missing: TXEIE is set with an empty ring and the handler must answer
 * within a bounded wait. Without it, uart_slcan_service() (main loop, from
 * slcan_poll) writes the ring to DR while TXE is set, at most
 * SLCAN_POLL_MAX bytes per call.
 *
 * RX ring full: with the TX interrupt (a real USART) the byte is read and
 * counted lost (an 8N1 line without flow control cannot hold the sender
 * back); without it (QEMU), the USART1 interrupt is masked in the NVIC
 * until the main loop has made room, so the byte stays in DR and QEMU's
 * chardev holds the rest back: nothing is lost.
 *
 * USART2 (PA2 TX, PA3 RX, AF7): the debug console, 115200 8N1, polled with
 * a bounded wait per byte (about 1.4 ms at most): for the boot banner and
 * fault reports only, never from the running main loop.
 */
#include <stdarg.h>
#include <stdio.h>

#include "board.h"
#include "regs.h"

#ifndef PLUMB_SLCAN_BAUD
#define PLUMB_SLCAN_BAUD 115200u
#endif
#define CONSOLE_BAUD 115200u
#ifndef USART_CR1_TXEIE
#define USART_CR1_TXEIE (1u << 7)
#endif
#define USART1_BIT NVIC_BIT(IRQ_USART1)
#define TX_IRQ_PROBE_LOOPS 20000u /* a few hundred microseconds at most */

static uint8_t tx_irq;              /* 1: TX by interrupt; 0: pumped by the main loop */
static volatile uint8_t tx_irq_seen; /* the handler found TXEIE with an empty ring */
static volatile uint8_t rx_held;     /* pumped mode: USART1 interrupt masked, ring full */
static uint32_t slcan_baud;          /* actual line rate, bit/s */

static void pin_af7(gpio_t *g, unsigned pin)
{
    g->MODER = (g->MODER & ~(3u << (2u * pin))) | (2u << (2u * pin));
    g->AFR[pin / 8u] = (g->AFR[pin / 8u] & ~(0xFu << (4u * (pin % 8u)))) | (7u << (4u * (pin % 8u)));
}

/* BRR for oversampling by 16 (mantissa.fraction = pclk / baud in 1/16);
 * returns the actual rate pclk / BRR, rounded down. */
static uint32_t usart_setup(usart_t *u, uint32_t pclk, uint32_t baud, uint32_t cr1)
{
    const uint32_t brr = (pclk + baud / 2u) / baud;
    u->BRR = brr;
    u->CR1 = USART_CR1_UE | USART_CR1_TE | USART_CR1_RE | cr1;
    return pclk / brr;
}

static void usart1_irq_mask(void)
{
    NVIC_ICER(NVIC_WORD(IRQ_USART1)) = USART1_BIT;
    __asm volatile("dsb\n isb" ::: "memory");
}

static void usart1_irq_unmask(void) { NVIC_ISER(NVIC_WORD(IRQ_USART1)) = USART1_BIT; }

void uart_init(void)
{
    RCC_AHB1ENR |= 1u;            /* GPIOA */
    RCC_APB2ENR |= 1u << 4;       /* USART1 */
    RCC_APB1ENR |= 1u << 17;      /* USART2 */
    pin_af7(GPIOA, 9);
    pin_af7(GPIOA, 10);
    pin_af7(GPIOA, 2);
    pin_af7(GPIOA, 3);
    (void)usart_setup(USART2, board_apb1_hz, CONSOLE_BAUD, 0);
    slcan_baud = usart_setup(USART1, board_apb2_hz, PLUMB_SLCAN_BAUD, USART_CR1_RXNEIE);
    slcan_start(slcan_baud); /* the link before its interrupt */
    NVIC_IPR[IRQ_USART1] = 0x00; /* above the sample level (0x20) */
    usart1_irq_unmask();
    /* does this UART raise TXE interrupts? (the ring is empty: the handler
     * clears TXEIE and says so) */
    tx_irq = 1;
    USART1->CR1 |= USART_CR1_TXEIE;
    for (uint32_t i = 0; i < TX_IRQ_PROBE_LOOPS && tx_irq_seen == 0u; i++) {}
    if (tx_irq_seen == 0u) {
        usart1_irq_mask();
        USART1->CR1 &= ~USART_CR1_TXEIE;
        tx_irq = 0;
        usart1_irq_unmask();
    }
}

uint32_t uart_slcan_baud(void) { return slcan_baud; }
int uart_slcan_tx_irq(void) { return tx_irq; }

void USART1_IRQHandler(void)
{
    const uint32_t sr = USART1->SR;
    if ((sr & (USART_SR_RXNE | USART_SR_ORE)) != 0u) {
        if (tx_irq == 0u && slcan_link_rx_free(&board_slcan) == 0u) {
            /* pumped mode: leave the byte in DR, mask until there is room */
            NVIC_ICER(NVIC_WORD(IRQ_USART1)) = USART1_BIT;
            rx_held = 1;
        } else {
            const uint8_t c = (uint8_t)USART1->DR; /* SR then DR: clears RXNE and ORE */
            if ((sr & USART_SR_ORE) != 0u) { slcan_link_rx_overrun(&board_slcan); }
            if ((sr & USART_SR_RXNE) != 0u) { (void)slcan_link_rx_put(&board_slcan, c); }
        }
    }
    const uint32_t cr1 = USART1->CR1;
    if ((cr1 & USART_CR1_TXEIE) != 0u && (sr & USART_SR_TXE) != 0u) {
        const int b = slcan_link_tx_next(&board_slcan);
        if (b >= 0) {
            USART1->DR = (uint32_t)b;
        } else {
            USART1->CR1 = cr1 & ~USART_CR1_TXEIE;
            tx_irq_seen = 1;
        }
    }
}

/* slcan_link's tx_start: bytes were queued (main loop). The handler is the
 * only other writer of CR1; it cannot run during this read-modify-write. */
void uart_slcan_tx_start(void *ctx)
{
    (void)ctx;
    if (tx_irq == 0u) { return; } /* uart_slcan_service pumps */
    usart1_irq_mask();
    USART1->CR1 |= USART_CR1_TXEIE;
    usart1_irq_unmask();
}

void uart_slcan_service(void)
{
    if (tx_irq != 0u) { return; }
    /* SR only when there is something to send: in QEMU every SR read polls
     * the chardev (expensive), and an idle main loop passes here often */
    const uint32_t n = slcan_link_tx_pending(&board_slcan);
    for (uint32_t i = 0; i < n && i < SLCAN_POLL_MAX && (USART1->SR & USART_SR_TXE) != 0u; i++) {
        const int b = slcan_link_tx_next(&board_slcan);
        if (b < 0) { break; }
        USART1->DR = (uint32_t)b;
    }
    if (rx_held != 0u && slcan_link_rx_free(&board_slcan) > 0u) {
        rx_held = 0;
        usart1_irq_unmask();
    }
}

/* ---- console (USART2), polled, bounded --------------------------------- */

static void put(usart_t *u, char c)
{
    for (uint32_t i = 0; i < 100000u && (u->SR & USART_SR_TXE) == 0u; i++) {}
    u->DR = (uint8_t)c;
}

void console_puts(const char *s)
{
    for (const char *p = s; *p != '\0'; p++) {
        if (*p == '\n') { put(USART2, '\r'); }
        put(USART2, *p);
    }
}

void console_printf(const char *fmt, ...)
{
    char line[160];
    va_list ap;
    va_start(ap, fmt);
    (void)vsnprintf(line, sizeof line, fmt, ap); /* a longer line is cut: console only */
    va_end(ap);
    console_puts(line);
}
