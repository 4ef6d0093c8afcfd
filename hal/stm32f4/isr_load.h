/*
 * The board's ISR load (hal_counters.isr_load_x100), target independent so
 * that the host tests it (tests/regression/test_load_board_wrap.c).
 *
 * The sample ISR (hal_board.c: deliver) counts its calls in a 32-bit
 * count and their cycles in a 64-bit sum; the main loop takes a consistent
 * copy of both (hal_counters_get, with the sample level masked: on a
 * Cortex-M4 the 64-bit sum is two words, and the count must be of the
 * same sample as the sum) and gives it to isr_load_update. The load is
 * the mean over the samples since the previous update, as deltas: the
 * count's difference is taken modulo 2^32, so it is right across the
 * count's wrap (2^32 samples: 49.7 days at 1 kHz), and it is never a
 * divisor below ISR_LOAD_MIN_SAMPLES (never 0): with fewer new samples the
 * last value stands.
 */
#ifndef PLUMB_BOARD_ISR_LOAD_H
#define PLUMB_BOARD_ISR_LOAD_H

#include <stdint.h>

#define ISR_LOAD_MIN_SAMPLES 256u /* the mean over at least this many samples */

typedef struct {
    uint32_t count;     /**< the ISR count at the last update */
    uint64_t sum;       /**< the ISR cycle sum at the last update */
    uint32_t load_x100; /**< the last mean, 0.01 % of the period */
} isr_load;

/** The load in 0.01 % of `period` cycles from a consistent (count, sum)
 *  copy; updates `l` when at least ISR_LOAD_MIN_SAMPLES samples were
 *  added since its last update, else returns the last value. */
static inline uint32_t isr_load_update(isr_load *l, uint32_t count, uint64_t sum, uint32_t period)
{
    const uint32_t n = count - l->count; /* modulo 2^32: across the wrap */
    if (n >= ISR_LOAD_MIN_SAMPLES && period != 0u) {
        const uint64_t mean = (sum - l->sum) / n;
        const uint64_t load = mean * 10000u / period;
        l->load_x100 = load > UINT32_MAX ? UINT32_MAX : (uint32_t)load;
        l->count = count;
        l->sum = sum;
    }
    return l->load_x100;
}

#endif /* PLUMB_BOARD_ISR_LOAD_H */
