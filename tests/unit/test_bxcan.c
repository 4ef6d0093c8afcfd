/*
 * The board's CAN driver (hal/stm32f4/can_bxcan.c, built for the host with
 * -DPLUMB_REGS_MODEL) against the bxCAN behavioural model
 * (tests/devices/bxcan_model.c): start-up and its failure reasons, bit
 * timing, acceptance filter, TX ring -> mailboxes in order, RX FIFO and
 * its overrun, and bus-off: detected, counted, recovered by the hardware
 * (ABOM), frames queued meanwhile sent afterwards.
 *
 * The harness plays the NVIC: run_irqs() enters each enabled CAN handler
 * while its line is raised or set pending, as the core would between two
 * main-loop instructions.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "board.h"
#include "bxcan_model.h"
#include "plumb/proto.h"
#include "regs.h"

/* what the rest of the board port provides */
uint32_t board_sysclk_hz = 168000000u, board_apb1_hz = 42000000u, board_apb2_hz = 84000000u;
uint8_t board_clock_fault = CLOCK_OK;
gpio_t plumb_model_gpio[4];
static uint32_t now_ms;
uint32_t hal_millis(void) { return now_ms; }

void CAN1_TX_IRQHandler(void);
void CAN1_RX0_IRQHandler(void);
void CAN1_SCE_IRQHandler(void);

#define NODE 3u

static void run_irqs(void)
{
    static const struct { unsigned irq; void (*fn)(void); } lines[] = {
        {IRQ_CAN1_RX0, CAN1_RX0_IRQHandler}, /* priority 0x00 first */
        {IRQ_CAN1_TX, CAN1_TX_IRQHandler},
        {IRQ_CAN1_SCE, CAN1_SCE_IRQHandler},
    };
    for (int round = 0; round < 1000; round++) {
        int any = 0;
        for (size_t i = 0; i < sizeof lines / sizeof lines[0]; i++) {
            if (bxcan_model_irq_pending(lines[i].irq)) {
                bxcan_model_irq_clear_soft(lines[i].irq);
                lines[i].fn();
                any = 1;
            }
        }
        if (!any) { return; }
    }
    fail_msg("an interrupt line stays raised after its handler ran");
}

static hal_can_frame frame(uint32_t id, uint8_t tag)
{
    hal_can_frame f = {.id = id, .dlc = 8};
    for (uint8_t i = 0; i < 8u; i++) { f.data[i] = (uint8_t)(tag + i); }
    return f;
}

static bxcan_model_frame bus_frame(uint32_t id, uint8_t tag)
{
    bxcan_model_frame f = {.id = id, .dlc = 8};
    for (uint8_t i = 0; i < 8u; i++) { f.data[i] = (uint8_t)(tag ^ i); }
    return f;
}

static int setup(void **state)
{
    (void)state;
    bxcan_m.no_controller = 0;
    bxcan_m.bus_dominant = 0;
    bxcan_model_reset();
    now_ms = 0;
    hal_can_frame f;
    while (can_recv(&f) == 1) {} /* the driver's rings are static: drain what a test left */
    return 0;
}

static void up(void)
{
    assert_int_equal(can_init(500000u, NODE), 0);
    assert_int_equal(can_down_reason(), CAN_UP);
    /* drain the TX ring a test may have left in the driver (its rings are static) */
    for (int k = 0; k < 40; k++) {
        run_irqs();
        (void)bxcan_model_bus_tx();
    }
    bxcan_m.wire_n = 0;
}

static void start_up_sets_timing_filters_and_automatic_recovery(void **state)
{
    (void)state;
    up();
    /* 42 MHz APB1 / 500 kbit/s: prescaler 6, 14 tq = 1 + 11 + 2 (85.7 %), SJW 1 */
    assert_int_equal(bxcan_m.btr, (1u << 20) | (10u << 16) | 5u);
    assert_true(bxcan_m.mcr & (1u << 6));          /* ABOM */
    assert_true(bxcan_m.mcr & (1u << 2));          /* TXFP: send in queue order */
    assert_int_equal(bxcan_m.config_refused, 0);   /* every write where the RM allows it */
    assert_int_equal(bxcan_m.msr & 3u, 0);         /* normal mode */
    assert_true(can_present());
}

static void start_up_reports_no_controller_and_backs_off(void **state)
{
    (void)state;
    bxcan_m.no_controller = 1; /* QEMU: registers read 0 */
    const uint32_t before = can_init_attempts;
    assert_int_equal(can_init(500000u, NODE), -1);
    assert_int_equal(can_down_reason(), CAN_DOWN_NO_CONTROLLER);
    can_service(999u);
    assert_int_equal(can_init_attempts - before, 1); /* not before 1 s */
    now_ms = 1000u;
    can_service(now_ms);
    assert_int_equal(can_init_attempts - before, 2);
    can_service(2999u); /* next after 2 s */
    assert_int_equal(can_init_attempts - before, 2);
    bxcan_m.no_controller = 0; /* e.g. a debugger released the clock */
    can_service(3000u);
    assert_int_equal(can_init_attempts - before, 3);
    assert_int_equal(can_down_reason(), CAN_UP);
}

static void start_up_waits_for_an_idle_bus(void **state)
{
    (void)state;
    bxcan_m.bus_dominant = 1;
    assert_int_equal(can_init(500000u, NODE), -1);
    assert_int_equal(can_down_reason(), CAN_DOWN_NO_BUS);
    can_service(1000u); /* re-initialised after 1 s: the filters (which MCR.RESET keeps) rewritten */
    assert_int_equal(can_down_reason(), CAN_DOWN_NO_BUS);
    assert_int_equal(bxcan_m.config_refused, 0);
    bxcan_m.bus_dominant = 0;
    bxcan_model_bus_idle(1); /* 11 recessive bits: the controller joins by itself */
    can_service(1u);
    assert_int_equal(can_down_reason(), CAN_UP);
}

static void filter_takes_only_this_nodes_host_frames(void **state)
{
    (void)state;
    up();
    const uint32_t mine[] = {plumb_proto_id(PLUMB_ID_SENSOR_SAMPLE, NODE),
                             plumb_proto_id(PLUMB_ID_COMMAND, NODE),
                             plumb_proto_id(PLUMB_ID_TRAINING_TARGET, NODE)};
    const uint32_t other[] = {plumb_proto_id(PLUMB_ID_COMMAND, NODE + 1u),
                              plumb_proto_id(PLUMB_ID_SENSOR_SAMPLE, 0u), 0x7FFu, 0u};
    for (size_t i = 0; i < 3u; i++) {
        const bxcan_model_frame f = bus_frame(mine[i], (uint8_t)i);
        assert_int_equal(bxcan_model_bus_rx(&f), 1);
        run_irqs();
        hal_can_frame got;
        assert_int_equal(can_recv(&got), 1);
        assert_int_equal(got.id, mine[i]);
        assert_int_equal(got.dlc, 8);
        assert_memory_equal(got.data, f.data, 8);
    }
    for (size_t i = 0; i < 4u; i++) {
        const bxcan_model_frame f = bus_frame(other[i], 0);
        assert_int_equal(bxcan_model_bus_rx(&f), 0);
    }
    bxcan_model_frame ext = bus_frame(mine[1], 0), rtr = bus_frame(mine[1], 0);
    ext.ide = 1;
    rtr.rtr = 1;
    assert_int_equal(bxcan_model_bus_rx(&ext), 0);
    assert_int_equal(bxcan_model_bus_rx(&rtr), 0);
    run_irqs();
    hal_can_frame got;
    assert_int_equal(can_recv(&got), 0);
}

/* Issue 12: the node number changes at run time: the filter bank is
 * rewritten while deactivated, the controller stays on the bus. */
static void filter_follows_a_new_node_number(void **state)
{
    (void)state;
    up();
    const uint32_t ids[3] = {plumb_proto_id(PLUMB_ID_SENSOR_SAMPLE, 9u),
                             plumb_proto_id(PLUMB_ID_COMMAND, 9u),
                             plumb_proto_id(PLUMB_ID_TRAINING_TARGET, 9u)};
    assert_int_equal(can_set_filter(ids, 5u), -1); /* four entries at most: nothing changes */
    bxcan_model_frame old = bus_frame(plumb_proto_id(PLUMB_ID_COMMAND, NODE), 1);
    assert_int_equal(bxcan_model_bus_rx(&old), 1);
    assert_int_equal(can_set_filter(ids, 3u), 0);
    assert_int_equal(bxcan_m.config_refused, 0);
    assert_int_equal(bxcan_m.msr & 1u, 0); /* never left normal mode */
    assert_int_equal(bxcan_model_bus_rx(&old), 0);
    for (size_t i = 0; i < 3u; i++) {
        const bxcan_model_frame f = bus_frame(ids[i], (uint8_t)i);
        assert_int_equal(bxcan_model_bus_rx(&f), i < 2u ? 1 : -1); /* the FIFO holds three */
    }
    run_irqs();
    hal_can_frame got;
    int n = 0;
    while (can_recv(&got) == 1) { n++; }
    assert_int_equal(n, 3);
}

static void rx_fifo_overrun_is_counted(void **state)
{
    (void)state;
    up();
    const uint32_t before = can_rx_overruns;
    const uint32_t id = plumb_proto_id(PLUMB_ID_COMMAND, NODE);
    /* four frames while the RX interrupt is held off (a higher priority
     * running): the three-message FIFO keeps three, the fourth is lost */
    for (uint8_t i = 0; i < 4u; i++) {
        const bxcan_model_frame f = bus_frame(id, i);
        (void)bxcan_model_bus_rx(&f);
    }
    assert_int_equal(bxcan_m.rx_lost, 1);
    run_irqs();
    assert_int_equal(can_rx_overruns - before, 1);
    hal_can_frame got;
    for (uint8_t i = 0; i < 3u; i++) {
        assert_int_equal(can_recv(&got), 1);
        assert_int_equal(got.data[0], i);
    }
    assert_int_equal(can_recv(&got), 0);
}

static void tx_ring_goes_out_in_order_and_drops_are_counted(void **state)
{
    (void)state;
    up();
    /* 64 frames queued by the main loop: the ring holds them all; more are
     * refused and counted, never waited for */
    const uint32_t dropped = can_tx_dropped;
    for (uint32_t i = 0; i < 66u; i++) {
        const hal_can_frame f = frame(0x300u + NODE, (uint8_t)i);
        const int rc = can_send(&f);
        assert_int_equal(rc, i < 64u ? 0 : -1);
    }
    assert_int_equal(can_tx_dropped - dropped, 2);
    for (int k = 0; k < 100 && bxcan_m.wire_n < 64u; k++) {
        run_irqs();           /* TX interrupt: ring -> free mailboxes */
        bxcan_model_bus_tx(); /* the bus sends them; RQCP raises TX again */
    }
    assert_int_equal(bxcan_m.wire_n, 64);
    for (uint32_t i = 0; i < 64u; i++) {
        assert_int_equal(bxcan_m.wire[i].id, 0x300u + NODE);
        assert_int_equal(bxcan_m.wire[i].dlc, 8);
        assert_int_equal(bxcan_m.wire[i].data[0], (uint8_t)i);
        assert_int_equal(bxcan_m.wire[i].data[7], (uint8_t)(i + 7u));
    }
}

static void bus_off_is_counted_reported_and_recovered(void **state)
{
    (void)state;
    up();
    const uint32_t events = can_bus_off_events;
    uint8_t bus_error = 0, passive = 0, off = 0;
    uint32_t bus_errors = 0;
    /* 16 transmit errors: TEC 128, error passive, not yet bus-off */
    bxcan_model_tx_error(16);
    run_irqs();
    can_poll_errors(&bus_error, &passive, &off, &bus_errors);
    assert_int_equal(bus_error, 1);
    assert_int_equal(passive, 1);
    assert_int_equal(off, 0);
    assert_int_equal(can_bus_off_events - events, 0);
    /* 16 more: TEC > 255, bus-off; the SCE interrupt counts it */
    bxcan_model_tx_error(16);
    assert_true(bxcan_m.esr & (1u << 2));
    run_irqs();
    assert_int_equal(can_bus_off_events - events, 1);
    bus_error = passive = off = 0;
    can_poll_errors(&bus_error, &passive, &off, &bus_errors);
    assert_int_equal(off, 1);
    /* frames the main loop queues meanwhile wait in the ring and the
     * mailboxes (nothing blocks), none reaches the bus */
    for (uint8_t i = 0; i < 5u; i++) {
        const hal_can_frame f = frame(0x300u + NODE, i);
        assert_int_equal(can_send(&f), 0);
    }
    run_irqs();
    assert_int_equal(bxcan_model_bus_tx(), 0);
    /* ABOM: 128 x 11 recessive bits, and the controller is back by itself */
    bxcan_model_bus_idle(127);
    assert_true(bxcan_m.esr & (1u << 2));
    bxcan_model_bus_idle(1);
    assert_false(bxcan_m.esr & (1u << 2));
    assert_int_equal(bxcan_model_tec(), 0);
    off = 0;
    can_poll_errors(&bus_error, &passive, &off, &bus_errors);
    assert_int_equal(off, 0);
    for (int k = 0; k < 10 && bxcan_m.wire_n < 5u; k++) {
        bxcan_model_bus_tx();
        run_irqs();
    }
    assert_int_equal(bxcan_m.wire_n, 5);
    for (uint8_t i = 0; i < 5u; i++) { assert_int_equal(bxcan_m.wire[i].data[0], i); }
    /* a second bus-off is a second event */
    bxcan_model_tx_error(32);
    run_irqs();
    assert_int_equal(can_bus_off_events - events, 2);
    bxcan_model_bus_idle(128);
    assert_int_equal(bxcan_m.bus_off_recoveries, 2);
}

static void receive_errors_alone_never_count_bus_off(void **state)
{
    (void)state;
    up();
    const uint32_t events = can_bus_off_events;
    bxcan_model_rx_error(300); /* REC saturates, error passive, never bus-off */
    run_irqs();
    uint8_t bus_error = 0, passive = 0, off = 0;
    uint32_t bus_errors = 0;
    can_poll_errors(&bus_error, &passive, &off, &bus_errors);
    assert_int_equal(passive, 1);
    assert_int_equal(off, 0);
    assert_int_equal(can_bus_off_events - events, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(start_up_sets_timing_filters_and_automatic_recovery, setup),
        cmocka_unit_test_setup(start_up_reports_no_controller_and_backs_off, setup),
        cmocka_unit_test_setup(start_up_waits_for_an_idle_bus, setup),
        cmocka_unit_test_setup(filter_takes_only_this_nodes_host_frames, setup),
        cmocka_unit_test_setup(filter_follows_a_new_node_number, setup),
        cmocka_unit_test_setup(rx_fifo_overrun_is_counted, setup),
        cmocka_unit_test_setup(tx_ring_goes_out_in_order_and_drops_are_counted, setup),
        cmocka_unit_test_setup(bus_off_is_counted_reported_and_recovered, setup),
        cmocka_unit_test_setup(receive_errors_alone_never_count_bus_off, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
