/*
 * The board's application: bring-up, then the main loop. Every frame from
 * CAN or SLCAN goes to plumb_node_route() (the same routing as the
 * simulator's: SENSOR_SAMPLE to the sample source, commands, targets), and
 * plumb_node_poll() does the rest (a reconfiguration or a save in bounded
 * steps, telemetry, STATUS, heartbeat). The per-sample work runs at the
 * sample interrupt level: the HAL calls plumb_app_process() through the
 * handler registered here (hal_sensor_set_handler), once per data ready of
 * the ADC, or once per SENSOR_SAMPLE from the bus when no ADC answered (as
 * `plumb-hostsim run --lockstep`: that is how the image runs in QEMU).
 *
 * Sample interval: the ADC's, exactly (hal/stm32f4/sample_clock.h: 8 MHz
 * CLKIN from TIM1, OSR PLUMB_ADC_OSR), also when the samples come from the
 * bus, so an image replayed in QEMU uses the same dt as the board.
 *
 * Watchdog: reloaded only when the sample level and this loop have both
 * advanced since the last reload (watchdog_service): a dead sample
 * interrupt, a stuck mask or a stuck loop reset the board within 500 ms.
 */
#include <stdbool.h>

#include "board.h"
#include "plumb/app.h"
#include "plumb/node.h"

/* in SRAM: QEMU's netduinoplus2 has no CCM, so the image keeps it free */
static plumb_app app;
static plumb_node node;
static volatile uint32_t loop_passes;

/* Called by the flash driver while an erase stalls this loop (RAM code). */
static void __attribute__((section(".ramfunc"), noinline)) erase_wait_hook(void)
{
    loop_passes++;
    (void)watchdog_service(board_sample_ticks, loop_passes);
}

int main(void)
{
    uart_init();
    fault_report_previous();
    /* SLCAN: telemetry yields to control frames; a lock-step sample is taken
     * only when the link can carry its record */
    (void)slcan_set_traffic(PLUMB_ID_ESTIMATE, PLUMB_ID_ESTIMATE_INFO + PLUMB_NODE_MAX,
                            PLUMB_ID_SENSOR_SAMPLE, PLUMB_ID_SENSOR_SAMPLE + PLUMB_NODE_MAX,
                            6u * SLCAN_FRAME_MAX);
    board_gpio_init();
    board_time_init();
    board_cycles_init();
    console_printf("plumb %u.%u.%u board %s: sysclk %lu Hz%s%s, sample rate %lu/%lu Hz "
                   "(ADC OSR %u), node %u\n",
                   PLUMB_FW_MAJOR, PLUMB_FW_MINOR, PLUMB_FW_PATCH,
#ifdef PLUMB_BOARD_QEMU
                   "(QEMU build)",
#else
                   "STM32F405/407",
#endif
                   (unsigned long)board_sysclk_hz, board_clock_fault ? " on HSI: " : "",
                   board_clock_fault ? clock_fault_str(board_clock_fault) : "",
                   (unsigned long)PLUMB_ADC_RATE_NUM, (unsigned long)PLUMB_ADC_RATE_DEN,
                   PLUMB_ADC_OSR, PLUMB_BOARD_NODE);
    console_printf("cycle counter: %s\n", board_have_dwt ? "DWT" : "SysTick (no DWT)");
    console_printf("SLCAN: %lu baud, TX %s\n", (unsigned long)uart_slcan_baud(),
                   uart_slcan_tx_irq() ? "by interrupt" : "from the main loop");

    /* the configuration last saved (SAVE_CONFIG), else the defaults; with a
     * saved ADALINE the node loads its stored weights too */
    plumb_params params;
    plumb_params_default(&params);
    params.v[PLUMB_P_NODE] = (double)PLUMB_BOARD_NODE;
    const bool stored = plumb_node_stored_params(&params) == 0; /* its node number too */
    const double saved_nr = params.v[PLUMB_P_NODE];
    const uint32_t nr = (saved_nr >= 0.0 && saved_nr <= (double)PLUMB_NODE_MAX) ? (uint32_t)saved_nr
                                                                                 : PLUMB_BOARD_NODE;
    plumb_status st = plumb_node_init(&node, &app, &params, plumb_board_sample_dt_s(), nr);
    if (stored && st != PLUMB_OK) { /* refused (another rate?): the defaults, */
        console_printf("saved configuration refused: %s; defaults (node %u kept)\n",
                       plumb_status_str(st), (unsigned)nr);
        plumb_params_default(&params);
        params.v[PLUMB_P_NODE] = (double)nr; /* but not another identity on the bus */
        st = plumb_node_init(&node, &app, &params, plumb_board_sample_dt_s(), nr);
    } else if (stored) {
        console_printf("configuration: the saved one (node %u)\n", (unsigned)node.node);
    } else {
        /* nothing saved: the defaults, already applied */
    }
    if (st != PLUMB_OK) { console_printf("configuration refused: %s\n", plumb_status_str(st)); }
#ifdef PLUMB_BOARD_QEMU
    node.cpu_hz = 168000000u; /* QEMU's core has no clock tree: budget as the board's 168 MHz */
#else
    node.cpu_hz = board_sysclk_hz; /* on HSI (16 MHz), less fits: refused, not overrun */
#endif
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    const int can = can_init(PLUMB_CAN_BITRATE, node.node); /* the saved number, if any */
    console_printf("CAN: %s\n", can == 0 ? "bxCAN1 up" : can_down_str(can_down_reason()));
    const int adc = adc_init();
    if (adc == 0) { console_printf("ADC: ADS131M02 on SPI1, CLKIN 8 MHz from TIM1\n"); }
    else { console_printf("ADC: %s (samples from the bus)\n", adc_error_str()); }
    board_supervision_start(adc == 0);
    (void)flash_set_wait_hook(erase_wait_hook); /* RAM-resident: a refusal is counted (flash_stats) */
    watchdog_init(500u);

    uint32_t last_led = 0;
    int led = 0;
    for (;;) {
        loop_passes++;
        (void)watchdog_service(board_sample_ticks, loop_passes);
        const uint32_t now = hal_millis();
        can_service(now);
        (void)adc_service(); /* a failed re-init stays in adc_error() and is tried again */
        slcan_poll();
        hal_can_frame f;
        while (slcan_recv(&f) != 0) { plumb_node_route(&node, &f); }
        while (can_recv(&f) != 0) { plumb_node_route(&node, &f); }
        plumb_node_poll(&node, now);
        if (now - last_led >= 500u) {
            last_led = now;
            led ^= 1;
            board_led(led);
        }
    }
}
