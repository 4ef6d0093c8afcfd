/*
 * Linux target: the sensor is a one-slot mailbox filled by whoever feeds
 * the simulator (the offline runner, or the SocketCAN receive path) and
 * emptied by the sample ISR (the timer thread, or the receive path itself
 * in lock-step mode). One writer, one reader: a sequence lock keeps the
 * reader from seeing a half-written sample; a sample overwritten before the
 * ISR took it is counted (hal_linux_sensor_overwritten), never lost silently.
 */
#include <stdatomic.h>
#include <stddef.h>

#include "hal/hal.h"
#include "hal_linux.h"

static hal_sample mailbox;
static atomic_uint mailbox_seq;   /* odd while the writer is inside */
static atomic_int mailbox_full;
static atomic_ulong overwritten;

void hal_linux_sensor_inject(const hal_sample *s)
{
    atomic_fetch_add_explicit(&mailbox_seq, 1u, memory_order_acq_rel);
    mailbox = *s;
    atomic_fetch_add_explicit(&mailbox_seq, 1u, memory_order_acq_rel);
    if (atomic_exchange_explicit(&mailbox_full, 1, memory_order_acq_rel))
        atomic_fetch_add_explicit(&overwritten, 1ul, memory_order_relaxed);
}

int hal_sensor_read(hal_sample *out)
{
    if (!atomic_exchange_explicit(&mailbox_full, 0, memory_order_acq_rel)) return 0;
    unsigned before, after;
    do {
        before = atomic_load_explicit(&mailbox_seq, memory_order_acquire);
        *out = mailbox;
        atomic_thread_fence(memory_order_acquire);
        after = atomic_load_explicit(&mailbox_seq, memory_order_acquire);
    } while ((before & 1u) || before != after);
    return 1;
}

unsigned long hal_linux_sensor_overwritten(void)
{
    return atomic_load_explicit(&overwritten, memory_order_relaxed);
}

static atomic_ulong busy_edges;
static void (*busy_hook)(int on);

void hal_linux_isr_busy_hook(void (*hook)(int on)) { busy_hook = hook; }

void hal_isr_busy(int on)
{
    if (on) atomic_fetch_add_explicit(&busy_edges, 1ul, memory_order_relaxed);
    if (busy_hook != NULL) busy_hook(on);
}

unsigned long hal_linux_isr_busy_count(void) { return atomic_load(&busy_edges); }
