/*
 * The board's main loop: bring-up, then frames in (CAN and SLCAN) to the
 * node, telemetry out, status and heartbeat, watchdog. The per-sample work
 * is TIM2_IRQHandler -> plumb_app_sample_isr() (hal_board.c).
 *
 * Sample source: the ADC when one answers at start-up (timer-driven, TIM2
 * at PLUMB_SAMPLE_RATE_HZ); otherwise SENSOR_SAMPLE frames from the bus or
 * SLCAN, each running the sample ISR once (lock-step, as
 * `plumb-hostsim run --lockstep`): that is how the image runs in QEMU.
 */
#include "board.h"
#include "plumb/app.h"
#include "plumb/node.h"
#include "regs.h"

/* in SRAM: QEMU's netduinoplus2 has no CCM, so the image keeps it free */
plumb_app board_app;
static plumb_node node;

static void on_frame(const hal_can_frame *f)
{
    if (plumb_proto_base(f->id, PLUMB_BOARD_NODE) == PLUMB_ID_SENSOR_SAMPLE) {
        uint16_t seq;
        int32_t code;
        if (plumb_proto_decode_sample(f, &seq, &code) != 0) {
            node.cnt.rx_ignored++;
            return;
        }
        node.cnt.samples_received++;
        board_sensor_put(code, seq);
        board_sample_pend(); /* lock-step: one ISR per sample */
        return;
    }
    hal_can_frame resp;
    if (plumb_node_on_frame(&node, f, &resp)) plumb_node_send(&node, &resp);
}

int main(void)
{
    uart_init();
    board_gpio_init();
    board_time_init();
    board_cycles_init();
    console_printf("plumb %u.%u.%u board %s: sysclk %lu Hz%s, sample rate %u Hz, node %u\n",
                   PLUMB_FW_MAJOR, PLUMB_FW_MINOR, PLUMB_FW_PATCH,
#ifdef PLUMB_BOARD_QEMU
                   "(QEMU build)",
#else
                   "STM32F405/407",
#endif
                   (unsigned long)board_sysclk_hz, board_clock_fault ? " (HSE/PLL failed: HSI)" : "",
                   PLUMB_SAMPLE_RATE_HZ, PLUMB_BOARD_NODE);
    fault_report_previous();
    console_printf("cycle counter: %s\n", board_have_dwt ? "DWT" : "SysTick (no DWT)");

    plumb_params params;
    plumb_params_default(&params);
    const plumb_status st =
        plumb_node_init(&node, &board_app, &params, 1.0 / PLUMB_SAMPLE_RATE_HZ, PLUMB_BOARD_NODE);
    if (st != PLUMB_OK) console_printf("configuration refused: %s\n", plumb_status_str(st));
    const int can = can_init(PLUMB_CAN_BITRATE, PLUMB_BOARD_NODE);
    console_printf("CAN: %s\n", can == 0 ? "bxCAN1 up" : "no controller (SLCAN only)");
    const int adc = adc_init();
    console_printf("ADC: %s\n", adc == 0 ? "ADS131M02 on SPI1" : "none (samples from the bus)");
    if (adc == 0) board_timer_start(PLUMB_SAMPLE_RATE_HZ);
    watchdog_init(500u);

    uint32_t last_count = 0, last_led = 0;
    for (;;) {
        watchdog_kick();
        slcan_poll();
        hal_can_frame f;
        while (slcan_recv(&f)) on_frame(&f);
        while (can_recv(&f)) on_frame(&f);
        node.cnt.samples_missed = board_sensor_overwritten;
        node.cnt.tx_dropped = can_tx_dropped;
        can_poll_errors(&node.cnt.bus_error, &node.cnt.error_passive, &node.cnt.bus_off,
                        &node.cnt.bus_errors);
        if (board_isr.count != last_count) {
            last_count = board_isr.count;
            const uint32_t period = board_sysclk_hz / PLUMB_SAMPLE_RATE_HZ;
            node.cnt.isr_max = board_isr.max;
            node.cnt.isr_load_x100 =
                (uint32_t)(board_isr.sum / board_isr.count * 10000u / period);
        }
        const uint32_t now = hal_millis();
        plumb_node_poll(&node, now);
        if (now - last_led >= 500u) {
            last_led = now;
            static int led;
            board_led(led ^= 1);
        }
    }
}
