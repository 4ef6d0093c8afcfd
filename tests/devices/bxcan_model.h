/*
 * A behavioural model of the STM32F4's bxCAN1 (RM0090 chapter 32), for the
 * host test of the board's CAN driver (hal/stm32f4/can_bxcan.c, built with
 * -DPLUMB_REGS_MODEL so that its register reads and writes come here; see
 * regs.h). QEMU's netduinoplus2 has no CAN controller: this is where the
 * driver's start-up, filtering, mailboxes, FIFO overrun and bus-off
 * handling are shown.
 *
 * What it models (register bits at their RM0090 positions):
 * - modes: reset value MCR = 0x00010002 (sleep), MSR = 0x00000C02;
 *   MCR.RESET restores the reset values; INRQ sets INAK at once (unless
 *   `no_controller`: every register then reads 0, as in QEMU); leaving
 *   initialisation clears INAK only once the bus is idle (`bus_dominant`
 *   holds it set, as a bus held dominant or an unpowered transceiver does);
 * - transmit: three mailboxes, TSR.TMEx / CODE / RQCPx / TXOKx (RQCP rc_w1),
 *   TIR.TXRQ requests; bxcan_model_bus_tx() sends the pending mailboxes in
 *   request order (MCR.TXFP = 1) or by identifier (TXFP = 0) onto a wire log;
 *   nothing is sent in initialisation or bus-off;
 * - receive: filter bank 0 in 16-bit list mode (the only mode the driver
 *   uses; other banks and modes accept nothing), FIFO 0 of three messages,
 *   RF0R.FMP0 / FULL0 / FOVR0 (rc_w1) / RFOM0 (release); a fourth message
 *   sets FOVR0 and is lost (RFLM = 0 overwrites the last one: the model
 *   counts the message lost either way);
 * - fault confinement (ISO 11898-1): TEC +8 per transmit error, REC +1 per
 *   receive error, TEC -1 per success; ESR.EWGF at 96, EPVF above 127,
 *   BOFF above 255; ESR.LEC (rw, the driver writes 7); with MCR.ABOM the
 *   controller leaves bus-off by itself after 128 x 11 recessive bits
 *   (bxcan_model_bus_idle()), TEC and REC back to 0; without ABOM it stays
 *   off until software passes through initialisation;
 * - interrupts: ERRI in MSR (rc_w1) when an ESR flag enabled in IER
 *   (EWGIE, EPVIE, BOFIE, LECIE with ERRIE) changes; the model raises the
 *   lines CAN1_TX (RQCP with TMEIE), CAN1_RX0 (FMP0 with FMPIE0, FOVR0 with
 *   FOVIE0) and CAN1_SCE (ERRI with ERRIE); the test dispatches them
 *   (bxcan_model_irq_pending) to the driver's handlers, honouring the
 *   NVIC's enable bits and the software pending bits the driver sets.
 *
 * Also the few core and RCC/GPIO words the driver touches: REG32 (NVIC,
 * RCC) and NVIC_IPR go to a small address-keyed table, GPIOx to one block.
 */
#ifndef PLUMB_BXCAN_MODEL_H
#define PLUMB_BXCAN_MODEL_H

#include <stddef.h>
#include <stdint.h>

#define BXCAN_WIRE_CAP 256u

typedef struct {
    uint32_t id, dlc; /* standard id; dlc 0..8 */
    uint8_t data[8];
    int ide, rtr; /* extended / remote (receive side only) */
} bxcan_model_frame;

typedef struct {
    /* configuration of the world around the controller */
    int no_controller; /* every register reads 0 and writes are lost (QEMU) */
    int bus_dominant;  /* the controller never sees 11 recessive bits */

    /* registers (what the driver reads back) */
    uint32_t mcr, msr, tsr, rf0r, ier, esr, btr;
    uint32_t fmr, fm1r, fs1r, ffa1r, fa1r;
    uint32_t fr1[28], fr2[28];
    uint32_t tir[3], tdtr[3], tdlr[3], tdhr[3];
    uint32_t order[3]; /* request order of the pending mailboxes */
    uint32_t next_order;

    /* FIFO 0 */
    bxcan_model_frame fifo[3];
    uint32_t fifo_n;

    /* bus-off recovery: 11-recessive-bit sequences seen in bus-off */
    uint32_t idle_seq;
    int sw_recovery; /* ABOM = 0: software passed through initialisation in bus-off */
    uint32_t last_esr_flags; /* EWGF | EPVF | BOFF | LEC != 0, for ERRI */

    /* evidence */
    bxcan_model_frame wire[BXCAN_WIRE_CAP];
    uint32_t wire_n;
    uint32_t rx_lost;        /* messages lost to a full FIFO */
    uint32_t rx_filtered;    /* messages no filter accepted */
    uint32_t bus_off_entries;
    uint32_t bus_off_recoveries;
    uint32_t config_refused; /* writes the hardware ignores (BTR outside init, active filter, pending mailbox) */
} bxcan_model;

extern bxcan_model bxcan_m; /* the one CAN1 the driver sees */

void bxcan_model_reset(void); /* power-on: reset values, empty wire, NVIC cleared */

/* The driver side (regs.h under PLUMB_REGS_MODEL): CAN1 register access by
 * byte offset, and the core/RCC words. */
uint32_t bxcan_model_rd(uint32_t off);
void bxcan_model_wr(uint32_t off, uint32_t v);
volatile uint32_t *plumb_model_reg32(uint32_t addr);
extern volatile uint8_t plumb_model_nvic_ipr[96];

/* The bus side. */
int bxcan_model_bus_rx(const bxcan_model_frame *f); /* 1 stored, 0 filtered, -1 lost (FIFO full) */
uint32_t bxcan_model_bus_tx(void);                  /* send pending mailboxes; how many */
void bxcan_model_tx_error(uint32_t n);              /* n transmit errors (TEC += 8 each) */
void bxcan_model_rx_error(uint32_t n);              /* n receive errors (REC += 1 each) */
void bxcan_model_bus_idle(uint32_t sequences);      /* n x 11 recessive bits */
uint32_t bxcan_model_tec(void);
uint32_t bxcan_model_rec(void);

/* Interrupt lines (IRQ numbers 19 TX, 20 RX0, 22 SCE): 1 when the line is
 * raised by the controller or set pending by software, and enabled in the
 * NVIC. bxcan_model_irq_clear_soft clears a software pending bit (the NVIC
 * does so when the handler is entered). */
int bxcan_model_irq_pending(unsigned irq);
void bxcan_model_irq_clear_soft(unsigned irq);

#endif /* PLUMB_BXCAN_MODEL_H */
