#include <string.h>

#include "plumb/dline.h"

void plumb_dline_q31_init(plumb_dline_q31 *d, uint32_t k)
{
    d->k = k;
    plumb_dline_q31_reset(d);
}

void plumb_dline_q31_reset(plumb_dline_q31 *d)
{
    memset(d->buf, 0, sizeof d->buf);
    d->pos = d->k - 1u;
    d->count = 0;
    d->energy = 0;
}

const int32_t *plumb_dline_q31_push(plumb_dline_q31 *d, int32_t x)
{
    const uint32_t k = d->k;
    uint32_t p = d->pos + 1u;
    if (p == k) p = 0;
    const int32_t oldest = d->buf[p];
    d->buf[p] = x;
    d->buf[p + k] = x;
    d->pos = p;
    if (d->count < k) d->count++;
    d->energy += (uint64_t)((int64_t)x * x);
    d->energy -= (uint64_t)((int64_t)oldest * oldest);
    return &d->buf[p + 1u];
}

void plumb_dot3_q31(const int32_t *w, const int32_t *a, uint32_t k, int64_t y[3])
{
    const int32_t *w0 = w, *w1 = w + k, *w2 = w + 2u * k;
    int64_t s0 = 0, s1 = 0, s2 = 0;
    /* One pass over a; on a Cortex-M4 each product is one SMLAL. */
    for (uint32_t j = 0; j < k; j++) {
        const int64_t x = a[j];
        s0 += x * w0[j];
        s1 += x * w1[j];
        s2 += x * w2[j];
    }
    y[0] = s0;
    y[1] = s1;
    y[2] = s2;
}
