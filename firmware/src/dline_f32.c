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

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__)
/*
 * Host (x86-64 Linux) only: sixteen partial sums per output in two 8-lane
 * vectors (lo lane m: taps j = m mod 16; hi lane m: j = m + 8 mod 16), enough
 * independent chains to cover the add latency, folded to eight
 * (s[m] + s[m+8]) and reduced by the portable loop's tree. Picked at load
 * time (glibc ifunc): with AVX2 and FMA, each product is fused with its add
 * (one rounding instead of two: a little more accurate, and the loop becomes
 * load-bound instead of add-bound); without them, separate multiply and add.
 * The two differ in the last bits, so float32 estimates can differ between
 * CPUs by rounding (the fixed-point variants are bit-exact everywhere). The
 * board's portable loop uses eight partial sums. All stay within
 * (ceil(K/8) + 4) u sum|w a| (u = 2^-24).
 * (AVX-512 measured slower here: every 64-byte load of the sliding window
 * splits a cache line.)
 */
#include <immintrin.h>
#include <string.h>
typedef float plumb_v8sf __attribute__((vector_size(32)));
typedef uint32_t (*plumb_dot3_fn)(const float *, const float *, const float *, const float *,
                                  uint32_t, float (*)[8]);
#define PLUMB_DOT3_VECTOR 1

__attribute__((target("avx2,fma"))) static uint32_t
dot3_fma(const float *w0, const float *w1, const float *w2, const float *a, uint32_t k,
         float s[3][8])
{
    __m256 lo0 = _mm256_setzero_ps(), lo1 = lo0, lo2 = lo0, hi0 = lo0, hi1 = lo0, hi2 = lo0;
    uint32_t j = 0;
    for (; j + 16u <= k; j += 16u) {
        const __m256 x = _mm256_loadu_ps(a + j), y = _mm256_loadu_ps(a + j + 8u);
        lo0 = _mm256_fmadd_ps(_mm256_loadu_ps(w0 + j), x, lo0);
        hi0 = _mm256_fmadd_ps(_mm256_loadu_ps(w0 + j + 8u), y, hi0);
        lo1 = _mm256_fmadd_ps(_mm256_loadu_ps(w1 + j), x, lo1);
        hi1 = _mm256_fmadd_ps(_mm256_loadu_ps(w1 + j + 8u), y, hi1);
        lo2 = _mm256_fmadd_ps(_mm256_loadu_ps(w2 + j), x, lo2);
        hi2 = _mm256_fmadd_ps(_mm256_loadu_ps(w2 + j + 8u), y, hi2);
    }
    _mm256_storeu_ps(s[0], _mm256_add_ps(lo0, hi0));
    _mm256_storeu_ps(s[1], _mm256_add_ps(lo1, hi1));
    _mm256_storeu_ps(s[2], _mm256_add_ps(lo2, hi2));
    return j;
}

static uint32_t dot3_plain(const float *w0, const float *w1, const float *w2, const float *a,
                           uint32_t k, float s[3][8])
{
    plumb_v8sf lo0 = {0}, lo1 = {0}, lo2 = {0}, hi0 = {0}, hi1 = {0}, hi2 = {0};
    uint32_t j = 0;
    for (; j + 16u <= k; j += 16u) {
        plumb_v8sf x, y, c;
        memcpy(&x, a + j, sizeof x);
        memcpy(&y, a + j + 8u, sizeof y);
        memcpy(&c, w0 + j, sizeof c);
        lo0 += c * x;
        memcpy(&c, w0 + j + 8u, sizeof c);
        hi0 += c * y;
        memcpy(&c, w1 + j, sizeof c);
        lo1 += c * x;
        memcpy(&c, w1 + j + 8u, sizeof c);
        hi1 += c * y;
        memcpy(&c, w2 + j, sizeof c);
        lo2 += c * x;
        memcpy(&c, w2 + j + 8u, sizeof c);
        hi2 += c * y;
    }
    lo0 += hi0;
    lo1 += hi1;
    lo2 += hi2;
    memcpy(s[0], &lo0, sizeof lo0);
    memcpy(s[1], &lo1, sizeof lo1);
    memcpy(s[2], &lo2, sizeof lo2);
    return j;
}

/* The resolver runs once, at load time, during relocation: before the
 * sanitizer runtimes exist, so it must not be instrumented. External
 * linkage: GCC 12 at -O3 may otherwise rewrite a static multiversioned
 * function's signature behind its dispatcher. */
plumb_dot3_fn plumb_dot3_x86_resolve(void);
__attribute__((no_sanitize_address, no_sanitize_undefined)) plumb_dot3_fn
plumb_dot3_x86_resolve(void)
{
    __builtin_cpu_init();
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) return dot3_fma;
    return dot3_plain;
}
uint32_t plumb_dot3_x86(const float *w0, const float *w1, const float *w2, const float *a,
                        uint32_t k, float s[3][8]) __attribute__((ifunc("plumb_dot3_x86_resolve")));
#endif

void plumb_dot3_f32(const float *w, const float *a, uint32_t k, float y[3])
{
    const float *w0 = w, *w1 = w + k, *w2 = w + 2u * k;
    float s[3][8] = {{0}};
    float *s0 = s[0], *s1 = s[1], *s2 = s[2];
    uint32_t j = 0;
#ifdef PLUMB_DOT3_VECTOR
    j = plumb_dot3_x86(w0, w1, w2, a, k, s);
#else
    for (; j + 8u <= k; j += 8u) {
        for (uint32_t m = 0; m < 8u; m++) {
            const float x = a[j + m];
            s0[m] += w0[j + m] * x;
            s1[m] += w1[j + m] * x;
            s2[m] += w2[j + m] * x;
        }
    }
#endif
    for (; j < k; j++) { /* tail: tap j joins partial sum j mod 8 */
        const float x = a[j];
        s0[j & 7u] += w0[j] * x;
        s1[j & 7u] += w1[j] * x;
        s2[j & 7u] += w2[j] * x;
    }
    y[0] = ((s0[0] + s0[4]) + (s0[1] + s0[5])) + ((s0[2] + s0[6]) + (s0[3] + s0[7]));
    y[1] = ((s1[0] + s1[4]) + (s1[1] + s1[5])) + ((s1[2] + s1[6]) + (s1[3] + s1[7]));
    y[2] = ((s2[0] + s2[4]) + (s2[1] + s2[5])) + ((s2[2] + s2[6]) + (s2[3] + s2[7]));
}
