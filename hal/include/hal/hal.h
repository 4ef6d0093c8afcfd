/*
 * plumb HAL: what the application needs from a target. One implementation
 * per target (hal/linux/, hal/stm32f4/ with the board port); the
 * application includes only this header.
 */
#ifndef PLUMB_HAL_H
#define PLUMB_HAL_H

#include <stdint.h>

/** One angle-sensor reading. */
typedef struct {
    int32_t code;     /**< signed ADC code (when is_code) */
    float angle_rad;  /**< the angle, rad (when !is_code) */
    uint8_t is_code;  /**< 1: convert code with the lsb_rad parameter */
    uint32_t seq;     /**< sequence number given by the source */
} hal_sample;

/**
 * The sample path. The target's sample source (the board's ADC data-ready
 * interrupt, the simulator's timer or data-ready thread, the offline
 * runner) calls the handler registered here exactly once per sample taken,
 * in the sample ISR's context; the application registers
 * plumb_app_process. The source never waits and never invents a sample: a
 * period without one is counted (hal_counters.samples_late).
 */
typedef void (*hal_sample_handler)(void *ctx, const hal_sample *s);
void hal_sensor_set_handler(hal_sample_handler handler, void *ctx);

/** A sample that came over the bus (SENSOR_SAMPLE, lock-step): the target
 *  runs the sample handler once for it, in the sample ISR's context, or
 *  counts it in samples_missed when it cannot. Main loop only. */
void hal_sensor_feed(const hal_sample *s);

/** The target's own counters, read by the node for STATUS (the node is the
 *  only writer of what it reports). All since start; 32-bit, wrapping. */
typedef struct {
    uint32_t samples_received; /**< samples the source produced (ADC frames, SENSOR_SAMPLE frames) */
    uint32_t samples_missed;   /**< produced but lost before the sample handler (overwritten, ring full) */
    uint32_t samples_late;     /**< sample periods that ended without a sample (missing data-ready) */
    uint32_t samples_bad;      /**< frames refused by the source (CRC, SPI timeout, bad status) */
    uint32_t tx_dropped;       /**< CAN frames refused (queue full) */
    uint32_t link_dropped;     /**< SLCAN frames dropped: beyond the link's bandwidth or ring full */
    uint32_t rx_overruns;      /**< received frames/bytes lost (CAN FIFO, SLCAN input) */
    uint32_t bus_errors;       /**< CAN error events */
    uint32_t bus_off_events;   /**< entries into CAN bus-off (each recovered automatically) */
    uint32_t isr_max;          /**< longest sample ISR, cycles (board) or ns (host) */
    uint32_t isr_load_x100;    /**< mean ISR share of the sample period, 0.01 % */
    uint8_t bus_error, error_passive, bus_off; /**< current CAN state flags */
    uint8_t clock_fault;       /**< the board runs on its internal oscillator (CAN kept off) */
    uint8_t can_down;          /**< CAN not running (no controller, init failed: retried) */
} hal_counters;
void hal_counters_get(hal_counters *out);

/** Why the target last started (reported once over CAN after a reset). */
typedef enum {
    HAL_RESET_POWER_ON = 0,
    HAL_RESET_PIN = 1,
    HAL_RESET_SOFTWARE = 2,
    HAL_RESET_WATCHDOG = 3,
    HAL_RESET_FAULT = 4,   /**< HardFault/MemManage/BusFault/UsageFault */
    HAL_RESET_BROWNOUT = 5,
    HAL_RESET_UNKNOWN = 7
} hal_reset_cause;
typedef struct {
    uint8_t cause;      /**< hal_reset_cause */
    uint32_t pc;        /**< faulting pc (HAL_RESET_FAULT), else 0 */
    uint32_t cfsr;      /**< SCB->CFSR at the fault, else 0 */
    uint16_t count;     /**< watchdog + fault resets since power-on */
} hal_reset_info;
void hal_reset_info_get(hal_reset_info *out);

/** The device's 96-bit unique ID (the STM32's three words at 0x1FFF7A10,
 *  uid[0] the lowest address), from which the node derives its unlock key
 *  (docs/security.md). Targets without one give a fixed ID: the Linux
 *  simulator and the QEMU image 4D554C50-49532D42-0000004D ("PLUMB-SIM"). */
void hal_device_uid(uint32_t uid[3]);

/** ISR-busy indicator (a GPIO line on targets that have one). */
void hal_isr_busy(int on);

/** A classic CAN frame (11-bit identifier, up to 8 data bytes). */
typedef struct {
    uint32_t id;
    uint8_t dlc;
    uint8_t data[8];
} hal_can_frame;

/** Queue a frame for transmission, non-blocking: 0, or -1 when there is no
 *  room (the caller counts the drop). */
int hal_can_send(const hal_can_frame *f);

/** The identifiers the target receives (standard 11-bit, at most 4): the
 *  node's own, replaced when its number changes at run time (the node's
 *  `node` parameter). Main loop only; nothing waits (the board rewrites its
 *  acceptance filter bank, the Linux target its socket's CAN_RAW_FILTER).
 *  0, or -1 (more than 4, or the target refused: the old filter stays). */
int hal_can_set_filter(const uint32_t *ids, unsigned n);

/** Monotonic milliseconds since start (wraps after 49 days). */
uint32_t hal_millis(void);

/** Mask / unmask the sample ISR (main loop only; not nested). While masked,
 *  the ISR does not run; samples that arrive meanwhile are counted missed. */
void hal_isr_lock(void);
void hal_isr_unlock(void);

/**
 * Persistent configuration storage, non-blocking: hal_config_save_start
 * copies `len` bytes and returns at once (0; -1 when busy, too large or the
 * target has none); hal_config_poll then does a bounded part of the write
 * per call from the main loop and returns HAL_CONFIG_PENDING until it
 * answers 0 (written and verified) or -1 (failed: the previous good set is
 * kept). hal_config_load reads the newest good set (0, or -1 when none).
 */
#define HAL_CONFIG_PENDING 1
int hal_config_save_start(const void *data, uint32_t len);
int hal_config_poll(void);
int hal_config_load(void *data, uint32_t len);

/**
 * A second stored object, apart from the configuration: the image of the
 * trained ADALINE weights (firmware/include/plumb/weights.h), up to
 * hal_weights_capacity() bytes (0: the target stores none). The same
 * non-blocking contract as the configuration: hal_weights_save_start takes
 * the bytes and returns at once (0; -1 when busy, too large or no
 * storage), hal_weights_poll does a bounded part per main-loop call and
 * returns HAL_CONFIG_PENDING until 0 (written and verified: the newest
 * image) or -1 (failed: the previous good image is kept, also across a
 * power cut at any moment). hal_weights_load copies the newest good image
 * (at most `cap` bytes) and returns its length, or -1 (none, longer than
 * cap, or a save is running). The store checks only its own record (CRC,
 * commit word); what the bytes mean is the caller's (plumb_weights_validate).
 *
 * hal_weights_buffer gives the target's own copy buffer (capacity bytes),
 * so that the caller can encode the image there and pass that pointer to
 * hal_weights_save_start, which then copies nothing (RAM on the board);
 * NULL when the target has none. Not to be written while a save runs.
 *
 * Both objects may be saved at the same time (each its own sectors or
 * file); on the board an erase stalls the main loop (up to 2 s for the
 * weights' 128 KiB sector: docs/board.md), never the sample path.
 */
uint32_t hal_weights_capacity(void);
void *hal_weights_buffer(void);
int hal_weights_save_start(const void *data, uint32_t len);
int hal_weights_poll(void);
int32_t hal_weights_load(void *data, uint32_t cap);

#endif /* PLUMB_HAL_H */
