/*
 * SLCAN (Lawicel ASCII) on USART1: the same classic CAN frames as the bus,
 * for hosts without a CAN adapter (python-can's `slcan` interface, on a
 * serial port or QEMU's socket). Commands understood:
 *   O / L    open (normal / listen only)      -> "\r"
 *   C        close                             -> "\r"
 *   Sn, sXXXX bit rate (accepted, ignored: the link has none) -> "\r"
 *   V / v / N  versions / serial number        -> "V0101\r" / "vPLMB\r" / "NPLMB\r"
 *   F        status flags                      -> "Fxx\r" (bit 3: RX overrun)
 *   tIIILDD..  a standard frame for the board  -> "z\r" (queued to the node)
 *   anything else, or a malformed frame        -> "\a"
 * While open, every frame the board sends goes out as "tIIILDD..\r".
 */
#include "board.h"

#define LINE_MAX 32u
#define RXQ 32u /* frames from the host waiting for the main loop */

static char line[LINE_MAX];
static uint32_t len;
static int open_;
static int overflow_line;
static hal_can_frame rxq[RXQ];
static uint32_t rxq_head, rxq_tail;
static uint32_t rxq_dropped;

int slcan_is_open(void) { return open_; }

static int hexval(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

static int parse_frame(const char *s, uint32_t n, hal_can_frame *f)
{
    if (n < 4u) return -1;
    uint32_t id = 0;
    for (int i = 0; i < 3; i++) {
        const int h = hexval(s[i]);
        if (h < 0) return -1;
        id = id * 16u + (uint32_t)h;
    }
    const int dlc = hexval(s[3]);
    if (id > 0x7FFu || dlc < 0 || dlc > 8 || n != 4u + 2u * (uint32_t)dlc) return -1;
    f->id = id;
    f->dlc = (uint8_t)dlc;
    for (int i = 0; i < dlc; i++) {
        const int hi = hexval(s[4 + 2 * i]), lo = hexval(s[5 + 2 * i]);
        if (hi < 0 || lo < 0) return -1;
        f->data[i] = (uint8_t)(hi * 16 + lo);
    }
    return 0;
}

static void reply(const char *s)
{
    uint32_t n = 0;
    while (s[n]) n++;
    uart_slcan_write(s, n);
}

static void command(const char *s, uint32_t n)
{
    if (n == 0) return; /* empty line: nothing */
    switch (s[0]) {
    case 'O':
    case 'L': open_ = 1; reply("\r"); return;
    case 'C': open_ = 0; reply("\r"); return;
    case 'S':
    case 's': reply("\r"); return;
    case 'V': reply("V0101\r"); return;
    case 'v': reply("vPLMB\r"); return;
    case 'N': reply("NPLMB\r"); return;
    case 'F': reply(uart_rx_overruns || rxq_dropped ? "F08\r" : "F00\r"); return;
    case 't': {
        hal_can_frame f;
        if (parse_frame(s + 1, n - 1u, &f) != 0) break;
        if (rxq_head - rxq_tail < RXQ) {
            rxq[rxq_head % RXQ] = f;
            rxq_head++;
        } else {
            rxq_dropped++;
        }
        reply("z\r");
        return;
    }
    default: break;
    }
    reply("\a");
}

void slcan_poll(void)
{
    /* Parse only while there is room for a frame: the rest waits in the
     * UART ring (and, in QEMU, in the socket: nothing is lost). */
    int c;
    while (rxq_head - rxq_tail < RXQ && (c = uart_slcan_getc()) >= 0) {
        if (c == '\r' || c == '\n') {
            if (!overflow_line) command(line, len);
            else reply("\a");
            len = 0;
            overflow_line = 0;
        } else if (len < LINE_MAX) {
            line[len++] = (char)c;
        } else {
            overflow_line = 1;
        }
    }
}

int slcan_recv(hal_can_frame *f)
{
    if (rxq_tail == rxq_head) return 0;
    *f = rxq[rxq_tail % RXQ];
    rxq_tail++;
    return 1;
}

void slcan_send(const hal_can_frame *f)
{
    if (!open_) return;
    static const char hex[] = "0123456789ABCDEF";
    char out[1 + 3 + 1 + 16 + 1];
    uint32_t n = 0;
    out[n++] = 't';
    out[n++] = hex[(f->id >> 8) & 7u];
    out[n++] = hex[(f->id >> 4) & 15u];
    out[n++] = hex[f->id & 15u];
    out[n++] = hex[f->dlc & 15u];
    for (uint32_t i = 0; i < f->dlc && i < 8u; i++) {
        out[n++] = hex[f->data[i] >> 4];
        out[n++] = hex[f->data[i] & 15u];
    }
    out[n++] = '\r';
    uart_slcan_write(out, n);
}
