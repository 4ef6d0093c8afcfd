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
 * The newest sample, non-blocking (called from the sample ISR).
 * Returns 1 and fills `out` when a sample arrived since the last call,
 * 0 when none did (stale or missing: the caller counts it, never invents).
 */
int hal_sensor_read(hal_sample *out);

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

/** Monotonic milliseconds since start (wraps after 49 days). */
uint32_t hal_millis(void);

/** Mask / unmask the sample ISR (main loop only; not nested). While masked,
 *  the ISR does not run; samples that arrive meanwhile are counted missed. */
void hal_isr_lock(void);
void hal_isr_unlock(void);

/** Persistent configuration storage (flash page, file): 0, or -1 when the
 *  target has none or the write/read failed. */
int hal_config_save(const void *data, uint32_t len);
int hal_config_load(void *data, uint32_t len);

#endif /* PLUMB_HAL_H */
