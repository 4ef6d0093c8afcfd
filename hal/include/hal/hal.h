/*
 * plumb HAL: what the application needs from a target. One implementation
 * per target (hal/linux/, hal/stm32f4/ in a later step); the application
 * includes only this header.
 */
#ifndef PLUMB_HAL_H
#define PLUMB_HAL_H

#include <stdint.h>

/** One angle-sensor reading. */
typedef struct {
    float angle_rad;  /**< the sample, rad */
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

#endif /* PLUMB_HAL_H */
