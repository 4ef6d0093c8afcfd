/*
 * Regression: issue 11, item 4 (the board's ISR load, hal_counters.
 * isr_load_x100).
 *
 * How it showed: the board's main loop read the sample ISR's 64-bit cycle
 * sum without masking the sample level (two 32-bit loads on the Cortex-M4:
 * an ISR between them tears it) and divided it by the 32-bit ISR count
 * since start, sum / count: when the count wraps (2^32 samples, 49.7 days
 * at 1 kHz) it divides by zero (libgcc's __aeabi_uldivmod: its
 * division-by-zero hook, a meaningless load or a trap), and past the wrap
 * the mean is wrong by the factor the count lost.
 *
 * The fix (hal/stm32f4/hal_board.c, hal/stm32f4/isr_load.h): the count and
 * the sum are copied together with the sample level masked (a consistent
 * pair), and the load is the mean over the samples since the previous
 * update, as deltas: the count's difference modulo 2^32 (right across the
 * wrap), used only when it is at least 256 (never 0). The board code had
 * reached that by issue 9 and its review, inside hal_counters_get where
 * no host test could reach it; it is now isr_load_update, and this host
 * test runs it with the count at the wrap. It fails on both earlier
 * versions: sum / count (a division by zero at count 0, SIGFPE on the
 * host; a wrong mean past the wrap) and the mean over any number of new
 * samples (a one-sample "mean"). The masked copy itself is board code (the
 * Linux target keeps the same rule: test_races_hal_mailbox.c).
 */
#include "test_common.h"

#include "../../hal/stm32f4/isr_load.h"

#define PERIOD 172032u /* cycles per sample at 168 MHz (sample_clock.h) */
#define CYCLES 1720u   /* a sample ISR of 1720 cycles: 99 (0.99 %) */

/* The ISR's statistics, as deliver() keeps them. */
static uint32_t isr_count;
static uint64_t isr_sum;

static void isr_runs(uint32_t n, uint32_t cycles)
{
    for (uint32_t i = 0; i < n; i++) {
        isr_count++;
        isr_sum += cycles;
    }
}

/* Start as if the board had run `count` samples of `cycles` each, the
 * main loop reading all along. */
static void run_until(isr_load *l, uint32_t count, uint32_t cycles)
{
    isr_count = count;
    isr_sum = (uint64_t)count * cycles;
    l->count = count;
    l->sum = isr_sum;
    l->load_x100 = (uint32_t)((uint64_t)cycles * 10000u / PERIOD);
}

static void load_across_the_count_wrap(void **st)
{
    (void)st;
    isr_load l;
    run_until(&l, UINT32_MAX - 300u, CYCLES); /* 49.7 days at 1 kHz, minus 0.3 s */
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 99);
    /* the count runs through 0 between two reads: 600 samples twice as long */
    isr_runs(600u, 2u * CYCLES);
    assert_true(isr_count < 300u); /* it wrapped */
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 199);
    /* and on, after the wrap */
    isr_runs(1000u, CYCLES);
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 99);
}

static void count_exactly_zero_divides_by_nothing(void **st)
{
    (void)st;
    isr_load l;
    run_until(&l, UINT32_MAX - 511u, CYCLES);
    isr_runs(512u, 3u * CYCLES);
    assert_int_equal(isr_count, 0u); /* the wrap's own sample: sum / count divided by 0 here */
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 299);
    /* a read right after, at count 0 again (no new sample): the last value */
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 299);
}

static void few_new_samples_keep_the_last_value(void **st)
{
    (void)st;
    isr_load l = {0};
    isr_count = 0;
    isr_sum = 0;
    /* at start: no sample yet, then fewer than 256: 0, no division */
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 0);
    isr_runs(ISR_LOAD_MIN_SAMPLES - 1u, CYCLES);
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 0);
    isr_runs(1u, CYCLES);
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 99);
    /* near the wrap too: 255 new samples leave it, the 256th updates it */
    run_until(&l, UINT32_MAX - 100u, CYCLES);
    isr_runs(ISR_LOAD_MIN_SAMPLES - 1u, 4u * CYCLES);
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 99);
    isr_runs(1u, 4u * CYCLES);
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 399);
}

static void overrun_saturates(void **st)
{
    (void)st;
    isr_load l;
    run_until(&l, UINT32_MAX - 10u, CYCLES);
    /* ISRs longer than the period (missed samples): above 100 %, no overflow */
    isr_runs(300u, 3u * PERIOD);
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, PERIOD), 30000);
    isr_runs(300u, UINT32_MAX); /* against a 1-cycle period: beyond 32 bits, saturated */
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, 1u), UINT32_MAX);
    /* a zero period (no clock) divides by nothing either */
    isr_runs(300u, CYCLES);
    assert_int_equal(isr_load_update(&l, isr_count, isr_sum, 0u), UINT32_MAX);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(load_across_the_count_wrap),
        cmocka_unit_test(count_exactly_zero_divides_by_nothing),
        cmocka_unit_test(few_new_samples_keep_the_last_value),
        cmocka_unit_test(overrun_saturates),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
