/* The bxCAN1 behavioural model: see bxcan_model.h. Register offsets and bit
 * positions are written here from RM0090 32.9, independently of regs.h's
 * can_t (so a layout error there shows as a failing test). */
#include "bxcan_model.h"

#include <string.h>

bxcan_model bxcan_m;
volatile uint8_t plumb_model_nvic_ipr[96];

/* RM0090 32.9.5 register map (byte offsets from the CAN1 base) */
enum {
    O_MCR = 0x000, O_MSR = 0x004, O_TSR = 0x008, O_RF0R = 0x00C, O_RF1R = 0x010,
    O_IER = 0x014, O_ESR = 0x018, O_BTR = 0x01C,
    O_TX0 = 0x180, /* TIxR, TDTxR, TDLxR, TDHxR, 0x10 apart */
    O_RX0 = 0x1B0, /* RI0R, RDT0R, RDL0R, RDH0R (FIFO 0) */
    O_RX1 = 0x1C0,
    O_FMR = 0x200, O_FM1R = 0x204, O_FS1R = 0x20C, O_FFA1R = 0x214, O_FA1R = 0x21C,
    O_FB = 0x240 /* F0R1, F0R2, F1R1, ... 8 bytes per bank */
};

#define MCR_INRQ (1u << 0)
#define MCR_SLEEP (1u << 1)
#define MCR_TXFP (1u << 2)
#define MCR_ABOM (1u << 6)
#define MCR_RESET (1u << 15)
#define MCR_RESET_VALUE 0x00010002u
#define MSR_INAK (1u << 0)
#define MSR_SLAK (1u << 1)
#define MSR_ERRI (1u << 2)
#define MSR_RESET_VALUE 0x00000C02u
#define TSR_TME(i) (1u << (26u + (i)))
#define TSR_RESET_VALUE 0x1C000000u
#define RF0R_FULL (1u << 3)
#define RF0R_FOVR (1u << 4)
#define RF0R_RFOM (1u << 5)
#define IER_TMEIE (1u << 0)
#define IER_FMPIE0 (1u << 1)
#define IER_FOVIE0 (1u << 3)
#define IER_EWGIE (1u << 8)
#define IER_EPVIE (1u << 9)
#define IER_BOFIE (1u << 10)
#define IER_LECIE (1u << 11)
#define IER_ERRIE (1u << 15)
#define ESR_EWGF (1u << 0)
#define ESR_EPVF (1u << 1)
#define ESR_BOFF (1u << 2)
#define ESR_LEC_SHIFT 4u
#define ESR_LEC_MASK (7u << ESR_LEC_SHIFT)
#define BTR_RESET_VALUE 0x01230000u

#define IRQ_TX 19u
#define IRQ_RX0 20u
#define IRQ_SCE 22u

/* ---- core and RCC words ------------------------------------------------ */
#define NREG 32u
static uint32_t reg_addr[NREG];
static volatile uint32_t reg_val[NREG];
static uint32_t nvic_enabled, nvic_soft_pending; /* IRQs 0..31 (all the driver uses) */
/* NVIC_ISER / NVIC_ISPR are write-1-to-set: a plain word would lose the
 * bits of the write before. Every write lands in `w1s` (the driver writes
 * right after taking the pointer) and is ORed into the state at the next
 * model call. */
static volatile uint32_t w1s;
static uint32_t w1s_addr;

static void commit_w1s(void)
{
    if (w1s_addr == 0xE000E100u) { nvic_enabled |= w1s; }
    if (w1s_addr == 0xE000E200u) { nvic_soft_pending |= w1s; }
    w1s = 0;
    w1s_addr = 0;
}

volatile uint32_t *plumb_model_reg32(uint32_t addr)
{
    commit_w1s();
    if (addr == 0xE000E100u || addr == 0xE000E200u) {
        w1s_addr = addr;
        return &w1s;
    }
    for (uint32_t i = 0; i < NREG; i++) {
        if (reg_addr[i] == addr) { return &reg_val[i]; }
        if (reg_addr[i] == 0u) {
            reg_addr[i] = addr;
            reg_val[i] = 0;
            return &reg_val[i];
        }
    }
    return &reg_val[NREG - 1u]; /* table full: a test would see garbage */
}

/* ---- the controller ---------------------------------------------------- */
static int in_init(void) { return (bxcan_m.msr & MSR_INAK) != 0u; }
static int bus_off(void) { return (bxcan_m.esr & ESR_BOFF) != 0u; }
static int normal(void) { return (bxcan_m.msr & (MSR_INAK | MSR_SLAK)) == 0u; }

static void master_reset(void)
{
    bxcan_m.mcr = MCR_RESET_VALUE;
    bxcan_m.msr = MSR_RESET_VALUE;
    bxcan_m.tsr = TSR_RESET_VALUE;
    bxcan_m.rf0r = 0;
    bxcan_m.ier = 0;
    bxcan_m.esr = 0;
    bxcan_m.btr = BTR_RESET_VALUE;
    memset(bxcan_m.tir, 0, sizeof bxcan_m.tir);
    bxcan_m.fifo_n = 0;
    bxcan_m.idle_seq = 0;
    bxcan_m.last_esr_flags = 0;
    /* the filter registers are not touched by MCR.RESET (RM0090 32.9.2) */
}

void bxcan_model_reset(void)
{
    const int nc = bxcan_m.no_controller, bd = bxcan_m.bus_dominant;
    memset(&bxcan_m, 0, sizeof bxcan_m);
    bxcan_m.no_controller = nc;
    bxcan_m.bus_dominant = bd;
    master_reset();
    bxcan_m.fmr = 0x2A1C0E01u; /* FINIT = 1, CAN2SB = 14 */
    bxcan_m.fs1r = 0;
    bxcan_m.fm1r = 0;
    bxcan_m.ffa1r = 0;
    bxcan_m.fa1r = 0;
    memset(reg_addr, 0, sizeof reg_addr);
    nvic_enabled = 0;
    nvic_soft_pending = 0;
    w1s = 0;
    w1s_addr = 0;
    memset((void *)plumb_model_nvic_ipr, 0, sizeof plumb_model_nvic_ipr);
}

/* Mode from MCR.INRQ / SLEEP and the bus (RM0090 32.4). */
static void update_mode(void)
{
    if ((bxcan_m.mcr & MCR_INRQ) != 0u) {
        bxcan_m.msr = (bxcan_m.msr | MSR_INAK) & ~MSR_SLAK;
    } else if ((bxcan_m.mcr & MCR_SLEEP) != 0u) {
        bxcan_m.msr = (bxcan_m.msr | MSR_SLAK) & ~MSR_INAK;
    } else {
        bxcan_m.msr &= ~MSR_SLAK;
        /* normal mode once 11 recessive bits are seen */
        if (!bxcan_m.bus_dominant) { bxcan_m.msr &= ~MSR_INAK; }
    }
}

/* ERRI when an ESR flag enabled in IER rises (RM0090 Figure 348). */
static void update_erri(void)
{
    uint32_t flags = 0;
    if ((bxcan_m.esr & ESR_EWGF) && (bxcan_m.ier & IER_EWGIE)) { flags |= 1u; }
    if ((bxcan_m.esr & ESR_EPVF) && (bxcan_m.ier & IER_EPVIE)) { flags |= 2u; }
    if ((bxcan_m.esr & ESR_BOFF) && (bxcan_m.ier & IER_BOFIE)) { flags |= 4u; }
    const uint32_t lec = (bxcan_m.esr & ESR_LEC_MASK) >> ESR_LEC_SHIFT;
    if (lec != 0u && lec != 7u && (bxcan_m.ier & IER_LECIE)) { flags |= 8u; }
    if ((flags & ~bxcan_m.last_esr_flags) != 0u) { bxcan_m.msr |= MSR_ERRI; }
    bxcan_m.last_esr_flags = flags;
}

static void set_counters(uint32_t tec, uint32_t rec)
{
    const int was_off = bus_off();
    uint32_t esr = bxcan_m.esr & ESR_LEC_MASK;
    if (tec > 255u) { /* bus-off: the controller stops taking part */
        esr |= ESR_BOFF | ESR_EPVF | ESR_EWGF;
        tec = 255u; /* TEC is an 8-bit field */
    } else if (was_off) {
        esr |= ESR_BOFF | ESR_EPVF | ESR_EWGF; /* only the recovery leaves bus-off */
    } else {
        if (tec > 127u || rec > 127u) { esr |= ESR_EPVF; }
        if (tec >= 96u || rec >= 96u) { esr |= ESR_EWGF; }
    }
    if (rec > 255u) { rec = 255u; }
    esr |= (tec << 16) | (rec << 24);
    bxcan_m.esr = esr;
    if (!was_off && bus_off()) {
        bxcan_m.bus_off_entries++;
        bxcan_m.idle_seq = 0;
    }
    update_erri();
}

uint32_t bxcan_model_tec(void) { return (bxcan_m.esr >> 16) & 0xFFu; }
uint32_t bxcan_model_rec(void) { return (bxcan_m.esr >> 24) & 0xFFu; }

static uint32_t code_field(void)
{
    for (uint32_t i = 0; i < 3u; i++) {
        if (bxcan_m.tsr & TSR_TME(i)) { return i; }
    }
    return 0;
}

static void set_code(void) { bxcan_m.tsr = (bxcan_m.tsr & ~(3u << 24)) | (code_field() << 24); }

uint32_t bxcan_model_rd(uint32_t off)
{
    commit_w1s();
    if (bxcan_m.no_controller) { return 0; }
    switch (off) {
    case O_MCR: return bxcan_m.mcr;
    case O_MSR: return bxcan_m.msr;
    case O_TSR: return bxcan_m.tsr;
    case O_RF0R: return (bxcan_m.rf0r & ~3u) | bxcan_m.fifo_n;
    case O_RF1R: return 0;
    case O_IER: return bxcan_m.ier;
    case O_ESR: return bxcan_m.esr;
    case O_BTR: return bxcan_m.btr;
    case O_FMR: return bxcan_m.fmr;
    case O_FM1R: return bxcan_m.fm1r;
    case O_FS1R: return bxcan_m.fs1r;
    case O_FFA1R: return bxcan_m.ffa1r;
    case O_FA1R: return bxcan_m.fa1r;
    default: break;
    }
    if (off >= O_TX0 && off < O_TX0 + 0x30u) {
        const uint32_t mb = (off - O_TX0) / 16u, r = (off - O_TX0) % 16u;
        const uint32_t *regs[4] = {bxcan_m.tir, bxcan_m.tdtr, bxcan_m.tdlr, bxcan_m.tdhr};
        return regs[r / 4u][mb];
    }
    if (off >= O_RX0 && off < O_RX0 + 0x10u) {
        if (bxcan_m.fifo_n == 0u) { return 0; }
        const bxcan_model_frame *f = &bxcan_m.fifo[0];
        switch (off - O_RX0) {
        case 0x0: return (f->id << 21) | (f->ide ? 1u << 2 : 0u) | (f->rtr ? 1u << 1 : 0u);
        case 0x4: return f->dlc & 15u; /* FMI 0 (bank 0, first filter), TIME 0 */
        case 0x8:
            return (uint32_t)f->data[0] | ((uint32_t)f->data[1] << 8) |
                   ((uint32_t)f->data[2] << 16) | ((uint32_t)f->data[3] << 24);
        default:
            return (uint32_t)f->data[4] | ((uint32_t)f->data[5] << 8) |
                   ((uint32_t)f->data[6] << 16) | ((uint32_t)f->data[7] << 24);
        }
    }
    if (off >= O_FB && off < O_FB + 28u * 8u) {
        const uint32_t bank = (off - O_FB) / 8u;
        return ((off - O_FB) % 8u) == 0u ? bxcan_m.fr1[bank] : bxcan_m.fr2[bank];
    }
    return 0;
}

static void fifo_release(void)
{
    if (bxcan_m.fifo_n == 0u) { return; }
    memmove(&bxcan_m.fifo[0], &bxcan_m.fifo[1], sizeof bxcan_m.fifo[0] * 2u);
    bxcan_m.fifo_n--;
    bxcan_m.rf0r &= ~RF0R_FULL;
}

void bxcan_model_wr(uint32_t off, uint32_t v)
{
    commit_w1s();
    if (bxcan_m.no_controller) { return; }
    switch (off) {
    case O_MCR:
        if ((v & MCR_RESET) != 0u) {
            master_reset();
            return;
        }
        if ((v & MCR_INRQ) != 0u && bus_off() && !(bxcan_m.mcr & MCR_INRQ)) {
            bxcan_m.idle_seq = 0; /* software-started recovery (ABOM = 0) */
            bxcan_m.sw_recovery = 1;
        }
        bxcan_m.mcr = v & 0x000100FFu;
        update_mode();
        return;
    case O_MSR: bxcan_m.msr &= ~(v & (MSR_ERRI | (1u << 3) | (1u << 4))); return;
    case O_TSR:
        for (uint32_t i = 0; i < 3u; i++) {
            if (v & (1u << (8u * i))) { bxcan_m.tsr &= ~(0xFu << (8u * i)); } /* RQCP|TXOK|ALST|TERR */
        }
        return;
    case O_RF0R:
        bxcan_m.rf0r &= ~(v & (RF0R_FULL | RF0R_FOVR));
        if ((v & RF0R_RFOM) != 0u) { fifo_release(); }
        return;
    case O_IER: bxcan_m.ier = v; update_erri(); return;
    case O_ESR: bxcan_m.esr = (bxcan_m.esr & ~ESR_LEC_MASK) | (v & ESR_LEC_MASK); return;
    case O_BTR:
        if (in_init()) { bxcan_m.btr = v & 0xC37F03FFu; } else { bxcan_m.config_refused++; }
        return;
    case O_FMR: bxcan_m.fmr = (bxcan_m.fmr & ~1u) | (v & 1u); return;
    case O_FA1R: bxcan_m.fa1r = v & 0x0FFFFFFFu; return;
    case O_FM1R: case O_FS1R: case O_FFA1R:
        if ((bxcan_m.fmr & 1u) == 0u) { bxcan_m.config_refused++; return; } /* FINIT only */
        if (off == O_FM1R) { bxcan_m.fm1r = v; }
        if (off == O_FS1R) { bxcan_m.fs1r = v; }
        if (off == O_FFA1R) { bxcan_m.ffa1r = v; }
        return;
    default: break;
    }
    if (off >= O_TX0 && off < O_TX0 + 0x30u) {
        const uint32_t mb = (off - O_TX0) / 16u, r = (off - O_TX0) % 16u;
        if ((bxcan_m.tsr & TSR_TME(mb)) == 0u) { /* pending: read-only until sent */
            bxcan_m.config_refused++;
            return;
        }
        if (r == 0x4u) { bxcan_m.tdtr[mb] = v; }
        if (r == 0x8u) { bxcan_m.tdlr[mb] = v; }
        if (r == 0xCu) { bxcan_m.tdhr[mb] = v; }
        if (r == 0x0u) {
            bxcan_m.tir[mb] = v;
            if ((v & 1u) != 0u) { /* TXRQ */
                bxcan_m.tsr &= ~TSR_TME(mb);
                bxcan_m.order[mb] = bxcan_m.next_order++;
                set_code();
            }
        }
        return;
    }
    if (off >= O_FB && off < O_FB + 28u * 8u) {
        const uint32_t bank = (off - O_FB) / 8u;
        if ((bxcan_m.fa1r & (1u << bank)) != 0u && (bxcan_m.fmr & 1u) == 0u) {
            bxcan_m.config_refused++; /* an active filter outside FINIT */
            return;
        }
        if (((off - O_FB) % 8u) == 0u) { bxcan_m.fr1[bank] = v; } else { bxcan_m.fr2[bank] = v; }
    }
}

/* Filter bank 0, 16-bit list mode, FIFO 0 (the driver's configuration). */
static int accepted(const bxcan_model_frame *f)
{
    if ((bxcan_m.fmr & 1u) != 0u) { return 0; }         /* FINIT: reception off */
    if ((bxcan_m.fa1r & 1u) == 0u) { return 0; }        /* bank 0 inactive */
    if ((bxcan_m.fs1r & 1u) != 0u) { return 0; }        /* 32-bit scale: not modelled */
    if ((bxcan_m.fm1r & 1u) == 0u) { return 0; }        /* mask mode: not modelled */
    if ((bxcan_m.ffa1r & 1u) != 0u) { return 0; }       /* to FIFO 1 */
    const uint32_t want = ((f->id & 0x7FFu) << 5) | (f->rtr ? 1u << 4 : 0u) | (f->ide ? 1u << 3 : 0u) |
                          (f->ide ? (f->id >> 15) & 7u : 0u);
    const uint32_t ids[4] = {bxcan_m.fr1[0] & 0xFFFFu, bxcan_m.fr1[0] >> 16, bxcan_m.fr2[0] & 0xFFFFu,
                             bxcan_m.fr2[0] >> 16};
    for (unsigned i = 0; i < 4u; i++) {
        if (ids[i] == want) { return 1; }
    }
    return 0;
}

int bxcan_model_bus_rx(const bxcan_model_frame *f)
{
    if (bxcan_m.no_controller || !normal() || bus_off()) { return 0; }
    if (!accepted(f)) {
        bxcan_m.rx_filtered++;
        return 0;
    }
    /* a successful reception: REC -1 (ISO 11898-1) */
    const uint32_t rec = bxcan_model_rec();
    set_counters(bxcan_model_tec(), rec > 0u ? rec - 1u : 0u);
    if (bxcan_m.fifo_n == 3u) {
        bxcan_m.rf0r |= RF0R_FOVR;
        bxcan_m.rx_lost++;
        return -1;
    }
    bxcan_m.fifo[bxcan_m.fifo_n++] = *f;
    if (bxcan_m.fifo_n == 3u) { bxcan_m.rf0r |= RF0R_FULL; }
    return 1;
}

uint32_t bxcan_model_bus_tx(void)
{
    uint32_t sent = 0;
    if (bxcan_m.no_controller || !normal() || bus_off()) { return 0; }
    for (;;) {
        int pick = -1;
        for (uint32_t i = 0; i < 3u; i++) {
            if (bxcan_m.tsr & TSR_TME(i)) { continue; }
            if (pick < 0) {
                pick = (int)i;
                continue;
            }
            const uint32_t p = (uint32_t)pick;
            const int better = (bxcan_m.mcr & MCR_TXFP) ? bxcan_m.order[i] < bxcan_m.order[p]
                                                         : (bxcan_m.tir[i] >> 21) < (bxcan_m.tir[p] >> 21);
            if (better) { pick = (int)i; }
        }
        if (pick < 0) { break; }
        const uint32_t mb = (uint32_t)pick;
        if (bxcan_m.wire_n < BXCAN_WIRE_CAP) {
            bxcan_model_frame *w = &bxcan_m.wire[bxcan_m.wire_n++];
            w->id = bxcan_m.tir[mb] >> 21;
            w->dlc = bxcan_m.tdtr[mb] & 15u;
            w->ide = (bxcan_m.tir[mb] >> 2) & 1u;
            w->rtr = (bxcan_m.tir[mb] >> 1) & 1u;
            for (unsigned k = 0; k < 4u; k++) {
                w->data[k] = (uint8_t)(bxcan_m.tdlr[mb] >> (8u * k));
                w->data[4u + k] = (uint8_t)(bxcan_m.tdhr[mb] >> (8u * k));
            }
        }
        bxcan_m.tir[mb] &= ~1u;
        bxcan_m.tsr |= TSR_TME(mb) | (3u << (8u * mb)); /* RQCP, TXOK */
        const uint32_t tec = bxcan_model_tec();
        set_counters(tec > 0u ? tec - 1u : 0u, bxcan_model_rec());
        sent++;
    }
    set_code();
    return sent;
}

void bxcan_model_tx_error(uint32_t n)
{
    for (uint32_t i = 0; i < n && !bus_off(); i++) {
        bxcan_m.esr = (bxcan_m.esr & ~ESR_LEC_MASK) | (4u << ESR_LEC_SHIFT); /* bit recessive error */
        set_counters(bxcan_model_tec() + 8u, bxcan_model_rec());
    }
}

void bxcan_model_rx_error(uint32_t n)
{
    for (uint32_t i = 0; i < n && !bus_off(); i++) {
        bxcan_m.esr = (bxcan_m.esr & ~ESR_LEC_MASK) | (1u << ESR_LEC_SHIFT); /* stuff error */
        set_counters(bxcan_model_tec(), bxcan_model_rec() + 1u);
    }
}

void bxcan_model_bus_idle(uint32_t sequences)
{
    if (bxcan_m.no_controller) { return; }
    update_mode(); /* a bus no longer dominant lets a waiting controller join */
    if (!bus_off()) { return; }
    /* ABOM: recovery by itself; ABOM = 0: only once software has passed
     * through initialisation (counted from INRQ set) and left it again */
    if ((bxcan_m.mcr & MCR_ABOM) == 0u && (!bxcan_m.sw_recovery || (bxcan_m.mcr & MCR_INRQ) != 0u)) {
        return;
    }
    bxcan_m.idle_seq += sequences;
    if (bxcan_m.idle_seq >= 128u) {
        bxcan_m.esr &= ESR_LEC_MASK; /* BOFF, EPVF, EWGF, TEC, REC all 0 */
        bxcan_m.idle_seq = 0;
        bxcan_m.sw_recovery = 0;
        bxcan_m.bus_off_recoveries++;
        update_erri();
    }
}

static int raised(unsigned irq)
{
    switch (irq) {
    case IRQ_TX: return (bxcan_m.ier & IER_TMEIE) && (bxcan_m.tsr & 0x00010101u);
    case IRQ_RX0:
        return ((bxcan_m.ier & IER_FMPIE0) && bxcan_m.fifo_n > 0u) ||
               ((bxcan_m.ier & IER_FOVIE0) && (bxcan_m.rf0r & RF0R_FOVR));
    case IRQ_SCE: return (bxcan_m.ier & IER_ERRIE) && (bxcan_m.msr & MSR_ERRI);
    default: return 0;
    }
}

int bxcan_model_irq_pending(unsigned irq)
{
    commit_w1s();
    if (irq >= 32u || (nvic_enabled & (1u << irq)) == 0u) { return 0; }
    return ((nvic_soft_pending & (1u << irq)) != 0u) || (!bxcan_m.no_controller && raised(irq));
}

void bxcan_model_irq_clear_soft(unsigned irq)
{
    commit_w1s();
    if (irq < 32u) { nvic_soft_pending &= ~(1u << irq); }
}
