#include "plumb/dline.h"

#include <string.h>

void plumb_dline_f32_init(plumb_dline_f32 *d, uint32_t k)
{
    d->k = k;
    plumb_dline_f32_reset(d);
}

void plumb_dline_f32_reset(plumb_dline_f32 *d)
{
    memset(d->buf, 0, sizeof d->buf);
    d->pos = d->k - 1u;
    d->count = 0;
    d->energy = 0.0f;
}

static float window_energy(const float *a, uint32_t k)
{
    float s[4] = {0.0f, 0.0f, 0.0f, 0.0f};
    uint32_t j = 0;
    for (; j + 4u <= k; j += 4u)
        for (uint32_t m = 0; m < 4u; m++) s[m] += a[j + m] * a[j + m];
    for (uint32_t m = 0; j < k; j++, m++) s[m] += a[j] * a[j];
    return (s[0] + s[2]) + (s[1] + s[3]);
}

const float *plumb_dline_f32_push(plumb_dline_f32 *d, float x)
{
    const uint32_t k = d->k;
    uint32_t p = d->pos + 1u;
    if (p == k) p = 0;
    const float oldest = d->buf[p]; /* leaves the window now */
    d->buf[p] = x;
    d->buf[p + k] = x;
    d->pos = p;
    if (d->count < k) d->count++;
    const float *win = &d->buf[p + 1u];
    if (p == k - 1u) {
        /* Once per K samples: exact recomputation bounds the drift. */
        d->energy = window_energy(win, k);
    } else {
        d->energy += x * x - oldest * oldest;
        if (d->energy < 0.0f) d->energy = 0.0f;
    }
    return win;
}

void plumb_dot3_f32(const float *w, const float *a, uint32_t k, float y[3])
{
    const float *w0 = w, *w1 = w + k, *w2 = w + 2u * k;
    float s0[8] = {0}, s1[8] = {0}, s2[8] = {0};
    uint32_t j = 0;
    for (; j + 8u <= k; j += 8u) {
        for (uint32_t m = 0; m < 8u; m++) {
            const float x = a[j + m];
            s0[m] += w0[j + m] * x;
            s1[m] += w1[j + m] * x;
            s2[m] += w2[j + m] * x;
        }
    }
    for (uint32_t m = 0; j < k; j++, m++) {
        const float x = a[j];
        s0[m] += w0[j] * x;
        s1[m] += w1[j] * x;
        s2[m] += w2[j] * x;
    }
    y[0] = ((s0[0] + s0[4]) + (s0[1] + s0[5])) + ((s0[2] + s0[6]) + (s0[3] + s0[7]));
    y[1] = ((s1[0] + s1[4]) + (s1[1] + s1[5])) + ((s1[2] + s1[6]) + (s1[3] + s1[7]));
    y[2] = ((s2[0] + s2[4]) + (s2[1] + s2[5])) + ((s2[2] + s2[6]) + (s2[3] + s2[7]));
}
