#include "plumb/spsc.h"

_Static_assert((PLUMB_SPSC_CAPACITY & (PLUMB_SPSC_CAPACITY - 1u)) == 0u,
               "PLUMB_SPSC_CAPACITY must be a power of two");

void plumb_spsc_init(plumb_spsc *q)
{
    atomic_store_explicit(&q->head, 0u, memory_order_relaxed);
    atomic_store_explicit(&q->tail, 0u, memory_order_relaxed);
}

int plumb_spsc_push(plumb_spsc *q, const plumb_record *r)
{
    const uint32_t h = atomic_load_explicit(&q->head, memory_order_relaxed);
    const uint32_t t = atomic_load_explicit(&q->tail, memory_order_acquire);
    if (h - t >= PLUMB_SPSC_CAPACITY) { return -1; }
    q->slot[h & (PLUMB_SPSC_CAPACITY - 1u)] = *r;
    atomic_store_explicit(&q->head, h + 1u, memory_order_release);
    return 0;
}

int plumb_spsc_pop(plumb_spsc *q, plumb_record *r)
{
    const uint32_t t = atomic_load_explicit(&q->tail, memory_order_relaxed);
    const uint32_t h = atomic_load_explicit(&q->head, memory_order_acquire);
    if (h == t) { return -1; }
    *r = q->slot[t & (PLUMB_SPSC_CAPACITY - 1u)];
    atomic_store_explicit(&q->tail, t + 1u, memory_order_release);
    return 0;
}
