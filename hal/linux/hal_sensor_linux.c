/*
 * Linux target: the sample source. Three ways a sample reaches the
 * application's handler (hal_sensor_set_handler), always with the "sample
 * interrupt" masked for the main loop (hal_isr_lock) and the ISR-busy hook
 * around it:
 *   - hal_linux_sensor_deliver(): at once (the offline runner; lock-step);
 *   - hal_linux_sensor_inject() + hal_linux_sensor_tick(): a one-slot
 *     mailbox filled by the receive path and emptied once per timer tick or
 *     data-ready edge (real-time mode); a tick that finds it empty counts a
 *     late sample period, an overwritten sample counts missed. A mutex held
 *     for the copy makes each sample taken once or counted, exactly:
 *     received = processed + missed (+ the one waiting);
 *   - hal_sensor_feed() (the node's SENSOR_SAMPLE): deliver in lock-step
 *     mode, inject otherwise (hal_linux_sensor_lockstep).
 * Counters and ISR timing go to hal_counters_get (hal_misc_linux.c).
 *
 * Thread safety (ThreadSanitizer, tests/regression/test_races_*.c): the
 * handler, its context and the busy hook are set and read under
 * hal_isr_lock (they may be changed while the sample thread runs); the
 * counters are atomics, added to with fetch-add (received, missed: the
 * receive path or a deliver; late: the tick); the ISR timing is updated
 * inside the ISR (the sample "interrupt" masked) and read under
 * hal_isr_lock, so its sum and count are of the same sample (the board's
 * rule, hal/stm32f4/isr_load.h).
 */
#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>
#include <time.h>

#include "hal/hal.h"
#include "hal_linux.h"

static hal_sample_handler handler;
static void *handler_ctx;
static int lockstep;

static pthread_mutex_t mailbox_lock = PTHREAD_MUTEX_INITIALIZER;
static hal_sample mailbox;
static int mailbox_full;
static atomic_uint received, missed, late;
static atomic_uint isr_max_ns;
static atomic_ullong isr_sum_ns, isr_count;

void hal_sensor_set_handler(hal_sample_handler h, void *ctx)
{
    hal_isr_lock(); /* the pair changes between two ISRs, never within one */
    handler_ctx = ctx;
    handler = h;
    hal_isr_unlock();
}

void hal_linux_sensor_lockstep(int on) { lockstep = on; }

static double now_ns(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (double)t.tv_sec * 1e9 + (double)t.tv_nsec;
}

/* One "sample ISR": the handler with the interrupt masked, timed; its
 * timing counted before the unmask (one sample's sum and count). */
static void run_isr(const hal_sample *s)
{
    hal_isr_lock();
    const double a = now_ns();
    hal_isr_busy(1);
    if (handler != NULL) handler(handler_ctx, s);
    hal_isr_busy(0);
    const double ns = now_ns() - a;
    const unsigned u = ns > 4e9 ? 4000000000u : (unsigned)ns;
    if (u > atomic_load(&isr_max_ns)) atomic_store(&isr_max_ns, u); /* one ISR at a time */
    atomic_fetch_add(&isr_sum_ns, (unsigned long long)u);
    atomic_fetch_add(&isr_count, 1ull);
    hal_isr_unlock();
}

void hal_linux_sensor_deliver(const hal_sample *s)
{
    atomic_fetch_add(&received, 1u);
    run_isr(s);
}

void hal_linux_sensor_inject(const hal_sample *s)
{
    atomic_fetch_add(&received, 1u);
    pthread_mutex_lock(&mailbox_lock);
    if (mailbox_full) atomic_fetch_add(&missed, 1u);
    mailbox = *s;
    mailbox_full = 1;
    pthread_mutex_unlock(&mailbox_lock);
}

void hal_linux_sensor_tick(void)
{
    hal_sample s;
    pthread_mutex_lock(&mailbox_lock);
    const int full = mailbox_full;
    if (full) s = mailbox;
    mailbox_full = 0;
    pthread_mutex_unlock(&mailbox_lock);
    if (full) run_isr(&s);
    else atomic_fetch_add(&late, 1u);
}

void hal_sensor_feed(const hal_sample *s)
{
    if (lockstep) hal_linux_sensor_deliver(s);
    else hal_linux_sensor_inject(s);
}

void hal_linux_sensor_counters(hal_counters *c, double period_ns)
{
    c->samples_received = atomic_load(&received);
    c->samples_missed = atomic_load(&missed);
    c->samples_late = atomic_load(&late);
    c->samples_bad = 0;
    hal_isr_lock(); /* sum and count of the same sample */
    c->isr_max = atomic_load(&isr_max_ns);
    const unsigned long long n = atomic_load(&isr_count), sum = atomic_load(&isr_sum_ns);
    hal_isr_unlock();
    const double load = n && period_ns > 0 ? (double)sum / (double)n / period_ns * 1e4 : 0.0;
    c->isr_load_x100 = load > 4e9 ? 4000000000u : (uint32_t)load;
}

static atomic_ulong busy_edges;
static void (*busy_hook)(int on); /* set under hal_isr_lock; called in the ISR */

void hal_linux_isr_busy_hook(void (*hook)(int on))
{
    hal_isr_lock();
    busy_hook = hook;
    hal_isr_unlock();
}

void hal_isr_busy(int on)
{
    if (on) atomic_fetch_add_explicit(&busy_edges, 1ul, memory_order_relaxed);
    if (busy_hook != NULL) busy_hook(on);
}

unsigned long hal_linux_isr_busy_count(void) { return atomic_load(&busy_edges); }
