/*
 * Linux target: the sensor is a one-slot mailbox filled by whoever feeds
 * the simulator (the offline runner, or the SocketCAN receive path) and
 * emptied by the sample ISR (the timer thread, or the receive path itself
 * in lock-step mode). A mutex held for the copy of one sample makes each
 * sample either taken once by one ISR or counted as overwritten
 * (hal_linux_sensor_overwritten), exactly: received = taken + overwritten
 * (+ the one waiting).
 */
#include <pthread.h>
#include <stdatomic.h>
#include <stddef.h>

#include "hal/hal.h"
#include "hal_linux.h"

static pthread_mutex_t mailbox_lock = PTHREAD_MUTEX_INITIALIZER;
static hal_sample mailbox;
static int mailbox_full;
static unsigned long overwritten;

void hal_linux_sensor_inject(const hal_sample *s)
{
    pthread_mutex_lock(&mailbox_lock);
    if (mailbox_full) overwritten++;
    mailbox = *s;
    mailbox_full = 1;
    pthread_mutex_unlock(&mailbox_lock);
}

int hal_sensor_read(hal_sample *out)
{
    pthread_mutex_lock(&mailbox_lock);
    const int full = mailbox_full;
    if (full) {
        *out = mailbox;
        mailbox_full = 0;
    }
    pthread_mutex_unlock(&mailbox_lock);
    return full;
}

unsigned long hal_linux_sensor_overwritten(void)
{
    pthread_mutex_lock(&mailbox_lock);
    const unsigned long n = overwritten;
    pthread_mutex_unlock(&mailbox_lock);
    return n;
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
