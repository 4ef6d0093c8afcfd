#include <string.h>

#include "plumb/dline.h"

void plumb_dline_q31_init(plumb_dline_q31 *d, uint32_t k)
{
    d->k = k;
    plumb_dline_q31_reset(d);
}

void plumb_dline_q31_reset(plumb_dline_q31 *d)
{
    (void)memset(d->buf, 0, sizeof d->buf);
    d->pos = d->k - 1u;
    d->count = 0;
    d->energy = 0;
}

const int32_t *plumb_dline_q31_push(plumb_dline_q31 *d, int32_t x)
{
    const uint32_t k = d->k;
    uint32_t p = d->pos + 1u;
    if (p == k) { p = 0; }
    const int32_t oldest = d->buf[p];
    d->buf[p] = x;
    d->buf[p + k] = x;
    d->pos = p;
    if (d->count < k) { d->count++; }
    d->energy += (uint64_t)((int64_t)x * x);
    d->energy -= (uint64_t)((int64_t)oldest * oldest);
    return &d->buf[p + 1u];
}

/* One row: sum_j w[j] a[j] in int64. On a Cortex-M4 (DSP extension) four
 * taps are two LDM and four SMLAL; integer sums are exact, so any order
 * gives the same result as the C loop. */
static int64_t dot_row(const int32_t *w, const int32_t *a, uint32_t k)
{
    int64_t acc = 0;
    uint32_t j = 0;
#if defined(__ARM_ARCH_7EM__) && defined(__thumb2__)
    uint32_t nblk = k / 4u;
    if (nblk > 0u) {
        const int32_t *pa = a, *pw = w;
        __asm volatile(
            "1:\n"
            "ldmia %[a]!, {r4, r5, r6, r8}\n"
            "ldmia %[w]!, {r9, r10, r11, r12}\n"
            "smlal %Q[acc], %R[acc], r4, r9\n"
            "smlal %Q[acc], %R[acc], r5, r10\n"
            "smlal %Q[acc], %R[acc], r6, r11\n"
            "smlal %Q[acc], %R[acc], r8, r12\n"
            "subs %[n], %[n], #1\n"
            "bne 1b\n"
            : [a] "+r"(pa), [w] "+r"(pw), [n] "+r"(nblk), [acc] "+r"(acc)
            :
            : "r4", "r5", "r6", "r8", "r9", "r10", "r11", "r12", "memory", "cc");
        j = 4u * (k / 4u);
    }
#endif
    for (; j < k; j++) { acc += (int64_t)a[j] * w[j]; }
    return acc;
}

void plumb_dot3_q31(const int32_t *w, const int32_t *a, uint32_t k, int64_t y[3])
{
    y[0] = dot_row(w, a, k);
    y[1] = dot_row(w + k, a, k);
    y[2] = dot_row(w + (size_t)2u * k, a, k);
}
