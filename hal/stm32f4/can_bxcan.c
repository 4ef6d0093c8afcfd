/*
 * bxCAN1 (PB8 RX, PB9 TX, AF9): 500 kbit/s or 1 Mbit/s, acceptance filters
 * for this node's SENSOR_SAMPLE, COMMAND and TRAINING_TARGET, automatic
 * bus-off recovery (ABOM; each entry into bus-off counted by the SCE
 * interrupt), TX mailboxes fed from a lock-free ring (hal_can_send -> ring
 * -> CAN1_TX interrupt), RX FIFO 0 by interrupt into a ring. Every drop is
 * counted.
 *
 * Start-up policy (docs/board.md "Clock and CAN start-up"):
 * - on the HSI (board_clock_fault) CAN is not started at all: the HSI is
 *   +-1 % at 25 C and worse over temperature (STM32F405/407 datasheet), the
 *   bit timing below (14 tq from the 42 MHz APB1 at both bit rates, SJW
 *   1 tq, phase segment 2 of 2 tq) tolerates 0.36 % (ISO 11898-1:
 *   df <= SJW / (20 * 14 tq), the tighter of its two conditions), and a
 *   node off by that much would disturb every frame on the bus;
 *   CAN_DOWN_CLOCK, never retried (the clock does not come back without a
 *   reset);
 * - INAK never sets after INRQ: no controller answering (QEMU: the
 *   registers read 0): CAN_DOWN_NO_CONTROLLER, retried after 1 s, then at
 *   doubling intervals up to 64 s;
 * - INAK never clears after leaving initialisation: the controller never
 *   saw 11 recessive bits (bus held dominant, transceiver unpowered, CANRX
 *   floating low): CAN_DOWN_NO_BUS; the controller keeps waiting by itself,
 *   can_service() finishes the start-up as soon as INAK clears, and
 *   re-initialises the controller every 1 s;
 * - no bit timing for this APB1 clock: CAN_DOWN_TIMING, never retried.
 * Each attempt is bounded (two register waits of at most 50,000 reads,
 * ~3 ms at 168 MHz) and counted in can_init_attempts.
 */
#include "board.h"
#include "plumb/proto.h"
#include "regs.h"

#define CAN_MCR_RESET ((uint32_t)1u << 15)
#define CAN_MSR_ERRI (1u << 2)
#define CAN_WAIT_READS 50000u
#define CAN_RETRY_MS 1000u
#define CAN_RETRY_MAX_MS 64000u

#define TXR 64u
#define RXR 32u
static hal_can_frame txr[TXR], rxr[RXR];
static volatile uint32_t tx_head, tx_tail, rx_head, rx_tail;
static int present;
static uint8_t down = CAN_DOWN_NOT_STARTED;
static uint32_t cfg_btr, next_attempt_ms, retry_ms = CAN_RETRY_MS;
static uint32_t cfg_fr1, cfg_fr2; /* filter bank 0: four 16-bit identifiers (list mode) */
volatile uint32_t can_tx_dropped, can_rx_overruns, can_init_attempts, can_bus_off_events;

int can_present(void) { return present; }
uint8_t can_down_reason(void) { return down; }

const char *can_down_str(uint8_t reason)
{
    switch (reason) {
    case CAN_UP: return "bxCAN1 up";
    case CAN_DOWN_NOT_STARTED: return "not started";
    case CAN_DOWN_CLOCK: return "off: on HSI, outside the CAN oscillator tolerance";
    case CAN_DOWN_NO_CONTROLLER: return "no controller (SLCAN only; retried)";
    case CAN_DOWN_NO_BUS: return "no bus idle (bus dominant or transceiver unpowered; retried)";
    case CAN_DOWN_TIMING: return "no bit timing for this clock";
    default: return "down";
    }
}

static int wait_msr(uint32_t mask, uint32_t want)
{
    for (uint32_t i = 0; i < CAN_WAIT_READS; i++) {
        if ((can1_rd(CAN_O_MSR) & mask) == want) { return 0; }
    }
    return -1;
}

/* Bit timing for the APB1 clock: the prescaler giving 8..25 time quanta
 * per bit closest to 16, sample point near 87.5 %, SJW 1 tq. */
static int bit_timing(uint32_t pclk, uint32_t bitrate, uint32_t *btr)
{
    uint32_t best = 0, best_n = 0;
    for (uint32_t brp = 1; brp <= 1024u; brp++) {
        const uint32_t n = pclk / (bitrate * brp);
        if (n < 8u || n > 25u || n * brp * bitrate != pclk) { continue; }
        if (best == 0u || (n > 16u ? n - 16u : 16u - n) < (best_n > 16u ? best_n - 16u : 16u - best_n)) {
            best = brp;
            best_n = n;
        }
    }
    if (best == 0u) { return -1; }
    uint32_t bs2 = (best_n + 4u) / 8u;
    if (bs2 < 2u) { bs2 = 2u; }
    const uint32_t bs1 = best_n - 1u - bs2;
    *btr = ((bs2 - 1u) << 20) | ((bs1 - 1u) << 16) | (best - 1u); /* SJW 1 tq: bits 24-25 zero */
    return 0;
}

/* The controller joined the bus: interrupts on, frames flow. */
static void bring_up(void)
{
    NVIC_IPR[IRQ_CAN1_TX] = 0x40;
    NVIC_IPR[IRQ_CAN1_RX0] = 0x00; /* above the sample level: the 3-deep FIFO never overruns */
    NVIC_IPR[IRQ_CAN1_SCE] = 0x40;
    NVIC_ISER(NVIC_WORD(IRQ_CAN1_TX)) = NVIC_BIT(IRQ_CAN1_TX);
    NVIC_ISER(NVIC_WORD(IRQ_CAN1_RX0)) = NVIC_BIT(IRQ_CAN1_RX0);
    NVIC_ISER(NVIC_WORD(IRQ_CAN1_SCE)) = NVIC_BIT(IRQ_CAN1_SCE);
    present = 1;
    down = CAN_UP;
}

/* One bounded start-up attempt from scratch: CAN_UP or why not. */
static uint8_t attempt(void)
{
    can_init_attempts = can_init_attempts + 1u;
    can1_wr(CAN_O_MCR, CAN_MCR_RESET); /* master reset: sleep mode, registers at reset values */
    can1_wr(CAN_O_MCR, CAN_MCR_INRQ);  /* leave sleep, request init */
    if (wait_msr(CAN_MSR_INAK, CAN_MSR_INAK) != 0) { return CAN_DOWN_NO_CONTROLLER; }
    can1_wr(CAN_O_MCR, CAN_MCR_INRQ | CAN_MCR_ABOM | CAN_MCR_TXFP);
    can1_wr(CAN_O_BTR, cfg_btr);
    /* filter bank 0: 16-bit list mode, four identifiers, FIFO 0 */
    can1_wr(CAN_O_FMR, can1_rd(CAN_O_FMR) | 1u);
    can1_wr(CAN_O_FA1R, can1_rd(CAN_O_FA1R) & ~1u);
    can1_wr(CAN_O_FS1R, can1_rd(CAN_O_FS1R) & ~1u);
    can1_wr(CAN_O_FM1R, can1_rd(CAN_O_FM1R) | 1u);
    can1_wr(CAN_O_FFA1R, can1_rd(CAN_O_FFA1R) & ~1u);
    can1_wr(CAN_O_F0R1, cfg_fr1);
    can1_wr(CAN_O_F0R2, cfg_fr2);
    can1_wr(CAN_O_FA1R, can1_rd(CAN_O_FA1R) | 1u);
    can1_wr(CAN_O_FMR, can1_rd(CAN_O_FMR) & ~1u);
    can1_wr(CAN_O_IER, CAN_IER_TMEIE | CAN_IER_FMPIE0 | CAN_IER_FOVIE0 | CAN_IER_BOFIE | CAN_IER_ERRIE);
    can1_wr(CAN_O_MCR, can1_rd(CAN_O_MCR) & ~CAN_MCR_INRQ);
    /* INAK clears once the controller has seen 11 recessive bits */
    if (wait_msr(CAN_MSR_INAK, 0u) != 0) { return CAN_DOWN_NO_BUS; }
    return CAN_UP;
}

/* The four 16-bit list entries (STID in bits 15..5, RTR and IDE 0: data
 * frames with standard identifiers only) for 1..4 identifiers, the last
 * repeated. */
static int filter_words(const uint32_t *ids, unsigned n, uint32_t *fr1, uint32_t *fr2)
{
    if (n == 0u || n > 4u) { return -1; }
    uint32_t e[4];
    for (unsigned i = 0; i < 4u; i++) { e[i] = (ids[i < n ? i : n - 1u] & 0x7FFu) << 5; }
    *fr1 = (e[1] << 16) | e[0];
    *fr2 = (e[3] << 16) | e[2];
    return 0;
}

int can_set_filter(const uint32_t *ids, unsigned n)
{
    uint32_t fr1, fr2;
    if (filter_words(ids, n, &fr1, &fr2) != 0) { return -1; }
    cfg_fr1 = fr1; /* also for every later start-up attempt */
    cfg_fr2 = fr2;
    if (present != 0) {
        /* a bank's identifiers may change while it is deactivated (RM0090
         * 32.7.4; no initialisation mode, the bus stays joined): a frame
         * arriving in these few cycles finds no filter and is not taken */
        can1_wr(CAN_O_FA1R, can1_rd(CAN_O_FA1R) & ~1u);
        can1_wr(CAN_O_F0R1, fr1);
        can1_wr(CAN_O_F0R2, fr2);
        can1_wr(CAN_O_FA1R, can1_rd(CAN_O_FA1R) | 1u);
    }
    return 0;
}

int can_init(uint32_t bitrate, uint32_t node)
{
    uint32_t ids[PLUMB_PROTO_RX_IDS];
    plumb_proto_rx_ids(node, ids);
    (void)filter_words(ids, PLUMB_PROTO_RX_IDS, &cfg_fr1, &cfg_fr2);
    if (board_clock_fault != CLOCK_OK) {
        down = CAN_DOWN_CLOCK; /* never touch the bus with HSI timing */
        return -1;
    }
    if (bit_timing(board_apb1_hz, bitrate, &cfg_btr) != 0) {
        down = CAN_DOWN_TIMING;
        return -1;
    }
    RCC_AHB1ENR |= 1u << 1; /* GPIOB */
    RCC_APB1ENR |= 1u << 25; /* CAN1 */
    for (unsigned pin = 8u; pin <= 9u; pin++) {
        GPIOB->MODER = (GPIOB->MODER & ~(3u << (2u * pin))) | (2u << (2u * pin));
        GPIOB->AFR[1] = (GPIOB->AFR[1] & ~(0xFu << (4u * (pin - 8u)))) | (9u << (4u * (pin - 8u)));
    }
    down = attempt();
    if (down == CAN_UP) {
        bring_up();
        return 0;
    }
    retry_ms = CAN_RETRY_MS;
    next_attempt_ms = hal_millis() + retry_ms;
    return -1;
}

void can_service(uint32_t now_ms)
{
    if (down != CAN_DOWN_NO_CONTROLLER && down != CAN_DOWN_NO_BUS) { return; }
    if (down == CAN_DOWN_NO_BUS && (can1_rd(CAN_O_MSR) & CAN_MSR_INAK) == 0u) {
        bring_up(); /* the bus went idle: the controller joined by itself */
        return;
    }
    if (now_ms - next_attempt_ms >= 0x80000000u) { return; } /* still ahead, modulo 2^32 */
    down = attempt();
    if (down == CAN_UP) {
        bring_up();
        return;
    }
    if (down == CAN_DOWN_NO_CONTROLLER) {
        retry_ms = retry_ms * 2u > CAN_RETRY_MAX_MS ? CAN_RETRY_MAX_MS : retry_ms * 2u;
    } else {
        retry_ms = CAN_RETRY_MS;
    }
    next_attempt_ms = now_ms + retry_ms;
}

/* Status change: count every entry into bus-off (ABOM then recovers after
 * 128 x 11 recessive bits by itself). */
void CAN1_SCE_IRQHandler(void)
{
    if ((can1_rd(CAN_O_MSR) & CAN_MSR_ERRI) != 0u) {
        if ((can1_rd(CAN_O_ESR) & CAN_ESR_BOFF) != 0u) { can_bus_off_events = can_bus_off_events + 1u; }
        can1_wr(CAN_O_MSR, CAN_MSR_ERRI); /* rc_w1: clears ERRI only */
    }
}

/* Move queued frames into free mailboxes (the ring's only consumer). */
void CAN1_TX_IRQHandler(void)
{
    can1_wr(CAN_O_TSR, 0x00010101u); /* clear RQCP0..2 (bits 0, 8, 16) */
    while (tx_tail != tx_head && (can1_rd(CAN_O_TSR) & CAN_TSR_TME_ALL) != 0u) {
        const uint32_t mb = (can1_rd(CAN_O_TSR) >> 24) & 3u; /* CODE: next free mailbox */
        const hal_can_frame *f = &txr[tx_tail % TXR];
        can1_wr(CAN_O_TX(mb) + CAN_O_TDTR, f->dlc);
        can1_wr(CAN_O_TX(mb) + CAN_O_TDLR, (uint32_t)f->data[0] | ((uint32_t)f->data[1] << 8) |
                                               ((uint32_t)f->data[2] << 16) | ((uint32_t)f->data[3] << 24));
        can1_wr(CAN_O_TX(mb) + CAN_O_TDHR, (uint32_t)f->data[4] | ((uint32_t)f->data[5] << 8) |
                                               ((uint32_t)f->data[6] << 16) | ((uint32_t)f->data[7] << 24));
        can1_wr(CAN_O_TX(mb) + CAN_O_TIR, (f->id << 21) | CAN_TIR_TXRQ);
        tx_tail = tx_tail + 1u;
    }
}

/* Main loop: queue a frame (the ring's only producer) and kick the ISR. */
int can_send(const hal_can_frame *f)
{
    if (!present) { return 0; }
    if (tx_head - tx_tail >= TXR) {
        can_tx_dropped++;
        return -1;
    }
    txr[tx_head % TXR] = *f;
    tx_head = tx_head + 1u;
    NVIC_ISPR(NVIC_WORD(IRQ_CAN1_TX)) = NVIC_BIT(IRQ_CAN1_TX);
    return 0;
}

void CAN1_RX0_IRQHandler(void)
{
    if ((can1_rd(CAN_O_RF0R) & CAN_RF0R_FOVR0) != 0u) {
        can_rx_overruns++;
        can1_wr(CAN_O_RF0R, CAN_RF0R_FOVR0);
    }
    while ((can1_rd(CAN_O_RF0R) & CAN_RF0R_FMP0) != 0u) {
        hal_can_frame f;
        const uint32_t rir = can1_rd(CAN_O_RI0R);
        f.id = rir >> 21;
        f.dlc = (uint8_t)(can1_rd(CAN_O_RDT0R) & 15u);
        const uint32_t lo = can1_rd(CAN_O_RDL0R), hi = can1_rd(CAN_O_RDH0R);
        for (unsigned i = 0; i < 4u; i++) {
            f.data[i] = (uint8_t)(lo >> (8u * i));
            f.data[4u + i] = (uint8_t)(hi >> (8u * i));
        }
        can1_wr(CAN_O_RF0R, CAN_RF0R_RFOM0);
        if ((rir & (1u << 2)) == 0u && rx_head - rx_tail < RXR) { /* standard ids only */
            rxr[rx_head % RXR] = f;
            rx_head = rx_head + 1u;
        } else {
            can_rx_overruns++;
        }
    }
}

int can_recv(hal_can_frame *f)
{
    if (rx_tail == rx_head) { return 0; }
    *f = rxr[rx_tail % RXR];
    rx_tail = rx_tail + 1u;
    return 1;
}

void can_poll_errors(uint8_t *bus_error, uint8_t *error_passive, uint8_t *bus_off,
                     uint32_t *bus_errors)
{
    if (!present) { return; }
    const uint32_t esr = can1_rd(CAN_O_ESR);
    const uint32_t lec = (esr >> 4) & 7u;
    if (lec != 0u && lec != 7u) { /* a new error since the last poll */
        (*bus_errors)++;
        *bus_error = 1;
        can1_wr(CAN_O_ESR, 7u << 4); /* mark "no new error" */
    }
    if ((esr & CAN_ESR_EPVF) != 0u) { *error_passive = 1; }
    if ((esr & CAN_ESR_BOFF) != 0u) { *bus_off = 1; } /* ABOM recovers by itself */
}
