/*
 * Linux target: the sensor is a one-slot mailbox filled by whoever feeds
 * the simulator (the offline runner now, the SocketCAN receive path later)
 * and emptied by the sample ISR.
 */
#include "hal/hal.h"
#include "hal_linux.h"

#include <stdatomic.h>

static hal_sample mailbox;
static atomic_int mailbox_full;

void hal_linux_sensor_inject(const hal_sample *s)
{
    mailbox = *s;
    atomic_store_explicit(&mailbox_full, 1, memory_order_release);
}

int hal_sensor_read(hal_sample *out)
{
    if (!atomic_load_explicit(&mailbox_full, memory_order_acquire)) return 0;
    *out = mailbox;
    atomic_store_explicit(&mailbox_full, 0, memory_order_release);
    return 1;
}

static unsigned long busy_edges;

void hal_isr_busy(int on)
{
    if (on) busy_edges++;
}

unsigned long hal_linux_isr_busy_count(void) { return busy_edges; }
