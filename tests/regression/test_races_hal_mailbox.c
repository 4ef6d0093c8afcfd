/*
 * Regression: issue 11, item 4 (races between the sample ISR and the main
 * loop), on the Linux HAL's real-time path: the sample thread ticks
 * (hal_linux_sensor_tick: the mailbox's sample through the handler, or a
 * late period) while the main loop's receive path feeds the mailbox
 * (hal_sensor_feed, SENSOR_SAMPLE) and reads the counters.
 *
 * How it showed: ThreadSanitizer (preset host-tsan) reported the HAL's
 * handler and its context (hal_sensor_set_handler against run_isr) and the
 * ISR-busy hook (hal_linux_isr_busy_hook, the GPIO line opened or closed,
 * against hal_isr_busy): plain pointers written by the main loop while the
 * sample thread read them (and the app's counters, test_races_isr_main.c).
 *
 * The fix (hal/linux/hal_sensor_linux.c): the handler and its context, and
 * the busy hook, are set under hal_isr_lock, as the ISR reads them. Also
 * (the Linux twin of the board's load sum; each word is atomic, so no
 * report shows it): the ISR timing, sum and count, is updated before the
 * unmask and read under hal_isr_lock, so the load is of one sample's pair.
 *
 * The test: a bounded number of ticks on one thread, a bounded number of
 * main-loop passes on the other (each feeds a sample, a training target,
 * pops records, reads the counters, and now and then changes the handler
 * and the busy hook); ThreadSanitizer must report nothing, and the
 * counting must add up: received = processed + missed, exactly.
 */
#include "test_common.h"
#include "test_app_config.h"

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <string.h>

#include "hal_linux.h"
#include "plumb/app.h"

/* Under ThreadSanitizer: stop at the first report, exit code 66. */
const char *__tsan_default_options(void);
const char *__tsan_default_options(void) { return "halt_on_error=1 exitcode=66"; }

#define PASSES 20000u /* main-loop passes, one sample fed each */
#define TICKS 24000u  /* sample-thread ticks (some find the mailbox empty: late) */

static plumb_app app;
static atomic_uint main_pass, main_done, ticks_done;
static atomic_uint via_wrapper, busy_calls;

/* Another handler (the same app, counted), swapped in and out meanwhile. */
static void wrapper(void *ctx, const hal_sample *s)
{
    atomic_fetch_add_explicit(&via_wrapper, 1u, memory_order_relaxed);
    plumb_app_process(ctx, s);
}

static void busy_hook(int on)
{
    (void)on;
    atomic_fetch_add_explicit(&busy_calls, 1u, memory_order_relaxed);
}

/* Pacing, relaxed (hides no race): each side keeps within a few passes of
 * the other; the ticks stop waiting once the main loop is done. */
static void *tick_thread(void *arg)
{
    (void)arg;
    for (uint32_t i = 0; i < TICKS; i++) {
        while (i > atomic_load_explicit(&main_pass, memory_order_relaxed) + 2u &&
               !atomic_load_explicit(&main_done, memory_order_relaxed))
            sched_yield();
        hal_linux_sensor_tick();
        atomic_store_explicit(&ticks_done, i + 1u, memory_order_relaxed);
    }
    return NULL;
}

static void mailbox_under_ticks(void **st)
{
    (void)st;
    plumb_app_config c = test_app_config(PLUMB_ESTIMATOR_LSQ, 250);
    c.null_rad = 0.0;
    c.step_restart = 1;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    hal_linux_sensor_lockstep(0); /* hal_sensor_feed: into the mailbox */
    hal_linux_set_period(1e-3);
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    hal_counters h0;
    hal_counters_get(&h0);

    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, tick_thread, NULL), 0);
    uint32_t popped = 0, load = 0;
    plumb_record r;
    for (uint32_t pass = 0; pass < PASSES; pass++) {
        atomic_store_explicit(&main_pass, pass, memory_order_relaxed);
        while (pass > atomic_load_explicit(&ticks_done, memory_order_relaxed) + 2u &&
               atomic_load_explicit(&ticks_done, memory_order_relaxed) < TICKS)
            sched_yield();
        const double t = (double)pass * 1e-3;
        const hal_sample s = {.angle_rad = (float)(2e-4 * cos(TWO_PI * 2.0 * t) + 1e-3),
                              .seq = pass};
        hal_sensor_feed(&s); /* the receive path (SENSOR_SAMPLE) */
        const float tg[3] = {1e-3f, 0.0f, 0.0f};
        (void)plumb_app_set_target(&app, tg, pass + 1u);
        while (plumb_app_pop(&app, &r) == 0) popped++;
        hal_counters h;
        hal_counters_get(&h);
        load += h.isr_load_x100 + h.samples_late + app.cnt.processed;
        switch (pass % 64u) {
        case 10: hal_sensor_set_handler(wrapper, &app); break;
        case 40: hal_sensor_set_handler(plumb_app_sample_handler, &app); break;
        case 20: hal_linux_isr_busy_hook(busy_hook); break;
        case 50: hal_linux_isr_busy_hook(NULL); break;
        default: break;
        }
    }
    atomic_store_explicit(&main_done, 1u, memory_order_relaxed);
    assert_int_equal(pthread_join(th, NULL), 0);
    hal_linux_sensor_tick(); /* the one that may still wait */
    hal_linux_isr_busy_hook(NULL);
    while (plumb_app_pop(&app, &r) == 0) popped++;
    hal_counters h;
    hal_counters_get(&h);
    const uint32_t received = h.samples_received - h0.samples_received;
    const uint32_t missed = h.samples_missed - h0.samples_missed;
    assert_int_equal(received, PASSES);
    assert_int_equal(received, app.cnt.processed + missed);
    assert_int_equal(popped + app.cnt.queue_full, app.cnt.processed);
    assert_true(atomic_load(&via_wrapper) <= app.cnt.processed);
    print_message("[ races ] %u fed, %u processed (%u by the other handler), %u missed, "
                  "busy hook %u calls (%u)\n",
                  received, app.cnt.processed, atomic_load(&via_wrapper), missed,
                  atomic_load(&busy_calls), load & 1u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(mailbox_under_ticks)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
