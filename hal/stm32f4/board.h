/*
 * The STM32F4 board port, internal interfaces (hal/stm32f4/ only; the
 * application sees hal/hal.h). See docs/board.md for pins and wiring.
 */
#ifndef PLUMB_STM32F4_BOARD_H
#define PLUMB_STM32F4_BOARD_H

#include <stddef.h>
#include <stdint.h>

#include "hal/hal.h"
#include "sample_clock.h" /* the ADC's sample clock (adc_spi.c below) */
#include "slcan.h"        /* the SLCAN link (slcan.c below) */

#ifndef PLUMB_HSE_HZ
#define PLUMB_HSE_HZ 8000000u /* board crystal; -DPLUMB_HSE_HZ=... (multiple of 1 MHz) */
#endif
#ifndef PLUMB_CAN_BITRATE
#define PLUMB_CAN_BITRATE 500000u /* 500000 or 1000000 */
#endif
#ifndef PLUMB_BOARD_NODE
#define PLUMB_BOARD_NODE 0u
#endif

/* clock.c: HSE + PLL to 168 MHz (falls back to the 16 MHz HSI, flagged,
 * when the crystal or the PLL does not start: e.g. in QEMU).
 * board_clock_fault: CLOCK_OK, or why the board runs on HSI. */
enum { CLOCK_OK = 0, CLOCK_FAULT_HSE = 1, CLOCK_FAULT_PLL = 2, CLOCK_FAULT_SWITCH = 3 };
void clock_init(void);
const char *clock_fault_str(uint8_t reason);
extern uint32_t board_sysclk_hz, board_apb1_hz, board_apb2_hz;
extern uint8_t board_clock_fault;

/* uart.c: USART1 = the SLCAN link, RX and TX by interrupt (priority 0x00)
 * through board_slcan's rings; where the UART raises no TXE interrupt
 * (QEMU 7.2) uart_slcan_service() moves TX from the main loop. USART2 =
 * the debug console, polled (bounded), for the boot banner and faults only. */
void uart_init(void);                      /* both; starts the link (slcan_start) */
void uart_slcan_tx_start(void *ctx);       /* slcan_link's tx_start */
void uart_slcan_service(void);             /* main loop, from slcan_poll: bounded */
uint32_t uart_slcan_baud(void);            /* actual USART1 rate, bit/s (APB2 / BRR) */
int uart_slcan_tx_irq(void);               /* 1: TX by interrupt, 0: pumped */
void console_puts(const char *s);
void console_printf(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

/* slcan.c: Lawicel ASCII on USART1 carrying the same classic CAN frames;
 * the link (codec, commands, admission by bandwidth) is hal/drivers/slcan.h.
 * Nothing waits: a frame beyond the link's bandwidth is dropped and counted. */
extern slcan_link board_slcan;             /* slcan.c; uart.c's handler */
void slcan_start(uint32_t baud);           /* uart_init calls it */
/* Traffic classes (the application's ids, a registration call): frames in
 * [bulk_lo, bulk_hi] (telemetry) leave headroom for the others; host frames
 * in [paced_lo, paced_hi] (SENSOR_SAMPLE) are parsed only when the link can
 * carry paced_bytes of output (lock-step). 0, or -1 (inconsistent). */
int slcan_set_traffic(uint32_t bulk_lo, uint32_t bulk_hi, uint32_t paced_lo, uint32_t paced_hi,
                      uint32_t paced_bytes);
void slcan_poll(void);                     /* parse received bytes (bounded), move TX */
int slcan_recv(hal_can_frame *f);          /* 1 and a frame from the host */
int slcan_send(const hal_can_frame *f);    /* SLCAN_SENT, SLCAN_DROPPED (counted), SLCAN_CLOSED */
int slcan_is_open(void);
uint32_t slcan_link_dropped(void);         /* hal_counters.link_dropped */
uint32_t slcan_rx_overruns(void);          /* SLCAN input bytes lost: RX ring full + ORE */

/* can_bxcan.c. can_init: 0 (up), or -1 and can_down_reason() says why;
 * can_service(now_ms) from every main-loop pass retries when that can help
 * (bounded attempts, 1 s apart; no controller: backing off to 64 s). */
enum {
    CAN_UP = 0,
    CAN_DOWN_NOT_STARTED = 1,   /* can_init not called yet */
    CAN_DOWN_CLOCK = 2,         /* on HSI: kept off, never retried */
    CAN_DOWN_NO_CONTROLLER = 3, /* INAK never set (QEMU): retried, backing off */
    CAN_DOWN_NO_BUS = 4,        /* INAK never cleared: bus dominant / no transceiver power */
    CAN_DOWN_TIMING = 5         /* no bit timing for the APB1 clock */
};
int can_init(uint32_t bitrate, uint32_t node);
void can_service(uint32_t now_ms);
uint8_t can_down_reason(void);             /* CAN_UP or CAN_DOWN_* */
const char *can_down_str(uint8_t reason);
int can_present(void);
int can_recv(hal_can_frame *f);
int can_set_filter(const uint32_t *ids, unsigned n); /* hal_can_set_filter */
void can_poll_errors(uint8_t *bus_error, uint8_t *error_passive, uint8_t *bus_off,
                     uint32_t *bus_errors);
extern volatile uint32_t can_tx_dropped, can_rx_overruns;
extern volatile uint32_t can_init_attempts;  /* start-up attempts, the first included */
extern volatile uint32_t can_bus_off_events; /* entries into bus-off (ABOM recovers) */

/* adc_spi.c: TI ADS131M02 on SPI1 (logic in hal/drivers/ads131m02.c), CLKIN
 * from TIM1_CH1 (PA8), SYNC/RESET on PB1, DRDY on PB0/EXTI0 (priority 0x20):
 * DRDY is the sample clock; its exact rate and dt are in sample_clock.h. */
int adc_init(void);                        /* 0, or -1: adc_error() says why */
int adc_error(void);                       /* ads131m02_err of the last init (0: up) */
const char *adc_error_str(void);           /* its text, for the console */
int adc_service(void);                     /* main loop: re-init after a chip reset; 0 ok */
/* EXTI0 calls board_sample_deliver(CH0 code, seq) or board_sample_bad() (below) */

/* hal_board.c: the sample path. The sample source calls
 * board_sample_deliver() from its sample-level ISR for every good sample
 * (it runs the registered handler with the busy pin and the cycle counter
 * around it and restarts the missing-data-ready supervision), and
 * board_sample_bad() for a frame it refused. board_sample_ticks counts every
 * sample-level interrupt (the watchdog policy's evidence that it runs). */
void board_sample_deliver(int32_t code, uint32_t seq);
void board_sample_bad(void);
extern volatile uint32_t board_sample_ticks;
void board_supervision_start(int adc); /* TIM2 at the ADC's sample period */
void board_gpio_init(void);
void board_led(int on);
void board_sample_pend(void);              /* run the sample level now (lock-step ring) */
void board_cycles_init(void);
uint32_t board_cycles(void);               /* DWT CYCCNT, or SysTick-derived in QEMU */
extern uint8_t board_have_dwt;
typedef struct {
    uint32_t count, min, max;
    uint64_t sum;
} isr_stats;
extern volatile isr_stats board_isr;

/* fault.c: reset record (.noinit) and watchdog policy (hal/drivers/resetlog.h).
 * fault_report_previous: console report of the reset cause (and of the
 * fault's registers); hal_reset_info_get (hal.h) gives it to the node.
 * watchdog_service: call once per main-loop pass; reloads the IWDG only when
 * both counters advanced since the last reload (returns 1 then). */
void fault_report_previous(void);
void watchdog_init(uint32_t timeout_ms);
int watchdog_service(uint32_t sample_ticks, uint32_t loop_passes);
extern uint8_t board_reset_by_watchdog;
extern volatile uint32_t watchdog_kicks;        /* IWDG reloads, watchdog_init's included */
extern volatile uint32_t watchdog_held;         /* service calls that did not reload */
extern volatile uint32_t watchdog_last_kick_ms; /* hal_millis() of the last reload */
extern volatile uint32_t watchdog_max_gap_ms;   /* longest interval between reloads, ms */

/* flash.c: hal_config_* on the two-slot store in flash sectors 1-2. While
 * the flash is erased/programmed (RAM code), BASEPRI masks priorities >=
 * FLASH_BASEPRI: every handler above it must be RAM-resident (.ramfunc).
 * The wait hook is called about every 1 ms of an erase (up to 500 ms), to
 * service the watchdog: it must be in .ramfunc (else refused: -1), and so
 * must what it calls (stm32f405.ld places watchdog_service and
 * wdg_policy_check there; tests/board/check_ram_path.py checks it as root
 * erase_wait_hook). */
#define FLASH_BASEPRI 0x80u
#define FLASH_ERASE_TIMEOUT_MS 1000u /* 2x the 16 KiB erase maximum, 500 ms */
#define FLASH_PROGRAM_TIMEOUT_MS 2u  /* 20x the word program maximum, 100 us */
typedef struct {
    uint32_t erases, programs;  /* operations started */
    uint32_t timeouts;          /* waits that gave up (reported as an error) */
    uint32_t systicks_masked;   /* SysTick periods spent with SysTick masked (hal_millis lag) */
    uint32_t wait_ticks_max;    /* longest wait, SysTick periods */
    uint32_t last_error, last_flags; /* store_error and device flags of the last failure */
    uint32_t hook_refused;      /* flash_set_wait_hook calls with a hook outside SRAM */
} flash_stats_t;
extern volatile flash_stats_t flash_stats;
int flash_set_wait_hook(void (*hook)(void));

/* interrupt handlers (startup.c's vector table) */
void NMI_Handler(void);
void SysTick_Handler(void);
void TIM2_IRQHandler(void);
void EXTI0_IRQHandler(void);
void CAN1_TX_IRQHandler(void);
void CAN1_RX0_IRQHandler(void);
void CAN1_SCE_IRQHandler(void);
void USART1_IRQHandler(void);
void USART2_IRQHandler(void);
int can_send(const hal_can_frame *f);
void board_time_init(void);

#endif /* PLUMB_STM32F4_BOARD_H */
