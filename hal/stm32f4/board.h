/*
 * The STM32F4 board port, internal interfaces (hal/stm32f4/ only; the
 * application sees hal/hal.h). See docs/board.md for pins and wiring.
 */
#ifndef PLUMB_STM32F4_BOARD_H
#define PLUMB_STM32F4_BOARD_H

#include <stddef.h>
#include <stdint.h>

#include "hal/hal.h"

#ifndef PLUMB_HSE_HZ
#define PLUMB_HSE_HZ 8000000u /* board crystal; -DPLUMB_HSE_HZ=... (multiple of 1 MHz) */
#endif
#ifndef PLUMB_SAMPLE_RATE_HZ
#define PLUMB_SAMPLE_RATE_HZ 1000u
#endif
#ifndef PLUMB_CAN_BITRATE
#define PLUMB_CAN_BITRATE 500000u /* 500000 or 1000000 */
#endif
#ifndef PLUMB_BOARD_NODE
#define PLUMB_BOARD_NODE 0u
#endif

/* clock.c: HSE + PLL to 168 MHz (falls back to the 16 MHz HSI, flagged,
 * when the crystal or the PLL does not start: e.g. in QEMU). */
void clock_init(void);
extern uint32_t board_sysclk_hz, board_apb1_hz, board_apb2_hz;
extern uint8_t board_clock_fault;

/* uart.c: USART1 = SLCAN link, USART2 = debug console. RX by interrupt
 * into rings, TX polled (short lines, main loop only). */
void uart_init(void);
int uart_slcan_getc(void);                 /* -1 when empty */
void uart_slcan_write(const char *s, size_t n);
void console_puts(const char *s);
void console_printf(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
extern volatile uint32_t uart_rx_overruns;

/* slcan.c: Lawicel ASCII on USART1 carrying the same classic CAN frames. */
void slcan_poll(void);                     /* parse received bytes */
int slcan_recv(hal_can_frame *f);          /* 1 and a frame from the host */
void slcan_send(const hal_can_frame *f);   /* only while the channel is open */
int slcan_is_open(void);

/* can_bxcan.c */
int can_init(uint32_t bitrate, uint32_t node); /* 0, or -1: no controller (QEMU) */
int can_present(void);
int can_recv(hal_can_frame *f);
void can_poll_errors(uint8_t *bus_error, uint8_t *error_passive, uint8_t *bus_off,
                     uint32_t *bus_errors);
extern volatile uint32_t can_tx_dropped, can_rx_overruns;

/* adc_spi.c: ADS131M02-class 24-bit ADC on SPI1, data ready on PB0/EXTI0. */
int adc_init(void);                        /* 0, or -1: no converter answered */
extern volatile uint32_t adc_timeouts, adc_reads;

/* hal_board.c */
void board_sensor_put(int32_t code, uint32_t seq); /* newest sample (ADC or bus) */
void board_gpio_init(void);
void board_led(int on);
void board_timer_start(uint32_t rate_hz);
void board_timer_stop(void);
void board_sample_pend(void);              /* run the sample ISR now (lock-step) */
void board_cycles_init(void);
uint32_t board_cycles(void);               /* DWT CYCCNT, or SysTick-derived in QEMU */
extern uint8_t board_have_dwt;
typedef struct {
    uint32_t count, min, max;
    uint64_t sum;
} isr_stats;
extern volatile isr_stats board_isr;
extern volatile uint32_t board_sensor_overwritten;

/* fault.c */
void fault_report_previous(void);          /* console report of the last fault, if any */
void watchdog_init(uint32_t timeout_ms);
void watchdog_kick(void);
extern uint8_t board_reset_by_watchdog;

/* interrupt handlers (startup.c's vector table) */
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
