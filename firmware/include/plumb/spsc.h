/*
 * plumb: single-producer / single-consumer queue of estimate records.
 *
 * The sample ISR (producer) pushes, the main loop (consumer) pops; no lock,
 * no disabled interrupts: head is written only by the producer, tail only by
 * the consumer, both with C11 release/acquire atomics (lock-free for 32-bit
 * words on Cortex-M4 and x86-64). A push into a full queue fails and is
 * counted by the caller: nothing is overwritten silently.
 */
#ifndef PLUMB_SPSC_H
#define PLUMB_SPSC_H

#include <stdatomic.h>
#include <stdint.h>

#include "plumb/types.h"

#ifndef PLUMB_SPSC_CAPACITY
#define PLUMB_SPSC_CAPACITY 64u /* power of two */
#endif

/** What the sample ISR produces once per processed sample. */
typedef struct {
    uint32_t seq;        /**< sample sequence number (from the sensor) */
    uint8_t estimator;   /**< plumb_estimator_id that produced it */
    float angle;         /**< the input sample, rad */
    plumb_estimate est;  /**< in rad (fixed point: converted from fx) */
    float accel_mps2;    /**< S * (alpha_r - alpha_0) */
    int32_t fx[3];       /**< fixed-point estimators: alpha_r, alpha_c, alpha_s in
                              codes * 2^-8 as computed (fixed.h); 0 otherwise */
} plumb_record;

typedef struct {
    plumb_record slot[PLUMB_SPSC_CAPACITY];
    _Atomic uint32_t head; /**< next slot to write (producer) */
    _Atomic uint32_t tail; /**< next slot to read (consumer) */
} plumb_spsc;

void plumb_spsc_init(plumb_spsc *q);
/** Producer: 0 on success, -1 when full (record not queued). */
int plumb_spsc_push(plumb_spsc *q, const plumb_record *r);
/** Consumer: 0 on success, -1 when empty. */
int plumb_spsc_pop(plumb_spsc *q, plumb_record *r);

#endif /* PLUMB_SPSC_H */
