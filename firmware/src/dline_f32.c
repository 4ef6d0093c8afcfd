#include "plumb/dline.h"

#include <string.h>

void plumb_dline_f32_init(plumb_dline_f32 *d, uint32_t k)
{
    d->k = k;
    plumb_dline_f32_reset(d);
}

void plumb_dline_f32_reset(plumb_dline_f32 *d)
{
    (void)memset(d->buf, 0, sizeof d->buf);
    d->pos = d->k - 1u;
    d->count = 0;
    d->energy = 0.0f;
    d->fresh = 0.0f;
    d->rebases = 0;
}

const float *plumb_dline_f32_push(plumb_dline_f32 *d, float x)
{
    const uint32_t k = d->k;
    uint32_t p = d->pos + 1u;
    if (p == k) { p = 0; }
    const float oldest = d->buf[p]; /* leaves the window now */
    d->buf[p] = x;
    d->buf[p + k] = x;
    d->pos = p;
    if (d->count < k) { d->count++; }
    const float sq = x * x;
    d->fresh += sq;
    if (p == k - 1u) {
        /* Slots 0..K-1 were all written since the last rebase (or reset):
         * the window is exactly the K squares summed in `fresh`. */
        d->energy = d->fresh;
        d->fresh = 0.0f;
        d->rebases++;
    } else {
        d->energy += sq - oldest * oldest;
        if (d->energy < 0.0f) { d->energy = 0.0f; }
    }
    return &d->buf[p + 1u];
}

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__) && \
    !defined(PLUMB_DOT3_PORTABLE)
/*
 * Host (x86-64 Linux) only: sixteen partial sums per output in two 8-lane
 * vectors (lo lane m: taps j = m mod 16; hi lane m: j = m + 8 mod 16), enough
 * independent chains to cover the add latency, folded to eight
 * (s[m] + s[m+8]) and reduced by the portable loop's tree. Picked at load
 * time (glibc ifunc): with AVX2 and FMA, each product is fused with its add
 * (one rounding instead of two: a little more accurate, and the loop becomes
 * load-bound instead of add-bound); without them, separate multiply and add.
 * The two differ in the last bits, so float32 estimates can differ between
 * CPUs by rounding (on one CPU they are deterministic). The board's portable
 * loop uses eight partial sums. All stay within (ceil(K/8) + 4) u sum|w a|
 * (u = 2^-24). The tail (K mod 16 taps) is folded into the eight sums and
 * the same pairwise tree reduces them, in registers.
 * (AVX-512 measured slower here: every 64-byte load of the sliding window
 * splits a cache line.)
 */
#include <immintrin.h>
#include <string.h>
typedef float plumb_v8sf __attribute__((vector_size(32)));
typedef void (*plumb_dot3_fn)(const float *, const float *, uint32_t, float *);

static void dot3_finish(const float *w, const float *a, uint32_t k, uint32_t j, float s[3][8],
                        float y[3]);

/* ((s0 + s4) + (s1 + s5)) + ((s2 + s6) + (s3 + s7)): the portable tree. */
__attribute__((target("avx2,fma"))) static float hsum_tree(__m256 v)
{
    const __m128 h = _mm_add_ps(_mm256_castps256_ps128(v), _mm256_extractf128_ps(v, 1));
    const __m128 u = _mm_hadd_ps(h, h);
    return _mm_cvtss_f32(_mm_add_ss(u, _mm_shuffle_ps(u, u, 1)));
}

__attribute__((target("avx2,fma"), unused)) static void
dot3_fma(const float *w, const float *a, uint32_t k, float y[3])
{
    const float *w0 = w, *w1 = w + k, *w2 = w + 2u * k;
    __m256 lo0 = _mm256_setzero_ps(), lo1 = lo0, lo2 = lo0, hi0 = lo0, hi1 = lo0, hi2 = lo0;
    uint32_t j = 0;
    for (; j + 16u <= k; j += 16u) {
        const __m256 x = _mm256_loadu_ps(a + j), z = _mm256_loadu_ps(a + j + 8u);
        lo0 = _mm256_fmadd_ps(_mm256_loadu_ps(w0 + j), x, lo0);
        hi0 = _mm256_fmadd_ps(_mm256_loadu_ps(w0 + j + 8u), z, hi0);
        lo1 = _mm256_fmadd_ps(_mm256_loadu_ps(w1 + j), x, lo1);
        hi1 = _mm256_fmadd_ps(_mm256_loadu_ps(w1 + j + 8u), z, hi1);
        lo2 = _mm256_fmadd_ps(_mm256_loadu_ps(w2 + j), x, lo2);
        hi2 = _mm256_fmadd_ps(_mm256_loadu_ps(w2 + j + 8u), z, hi2);
    }
    __m256 v0 = _mm256_add_ps(lo0, hi0), v1 = _mm256_add_ps(lo1, hi1), v2 = _mm256_add_ps(lo2, hi2);
    /* tail: tap j joins partial sum j mod 8 (j0 is a multiple of 16) */
    if (j + 8u <= k) {
        const __m256 x = _mm256_loadu_ps(a + j);
        v0 = _mm256_fmadd_ps(_mm256_loadu_ps(w0 + j), x, v0);
        v1 = _mm256_fmadd_ps(_mm256_loadu_ps(w1 + j), x, v1);
        v2 = _mm256_fmadd_ps(_mm256_loadu_ps(w2 + j), x, v2);
        j += 8u;
    }
    if (j < k) { /* masked: unused lanes add 0 * 0 */
        const __m256i m = _mm256_cmpgt_epi32(_mm256_set1_epi32((int)(k - j)),
                                             _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
        const __m256 x = _mm256_maskload_ps(a + j, m);
        v0 = _mm256_fmadd_ps(_mm256_maskload_ps(w0 + j, m), x, v0);
        v1 = _mm256_fmadd_ps(_mm256_maskload_ps(w1 + j, m), x, v1);
        v2 = _mm256_fmadd_ps(_mm256_maskload_ps(w2 + j, m), x, v2);
    }
    y[0] = hsum_tree(v0);
    y[1] = hsum_tree(v1);
    y[2] = hsum_tree(v2);
}

static void dot3_plain(const float *w, const float *a, uint32_t k, float y[3])
{
    const float *w0 = w, *w1 = w + k, *w2 = w + 2u * k;
    plumb_v8sf lo0 = {0}, lo1 = {0}, lo2 = {0}, hi0 = {0}, hi1 = {0}, hi2 = {0};
    uint32_t j = 0;
    for (; j + 16u <= k; j += 16u) {
        plumb_v8sf x, z, c;
        (void)memcpy(&x, a + j, sizeof x);
        (void)memcpy(&z, a + j + 8u, sizeof z);
        (void)memcpy(&c, w0 + j, sizeof c);
        lo0 += c * x;
        (void)memcpy(&c, w0 + j + 8u, sizeof c);
        hi0 += c * z;
        (void)memcpy(&c, w1 + j, sizeof c);
        lo1 += c * x;
        (void)memcpy(&c, w1 + j + 8u, sizeof c);
        hi1 += c * z;
        (void)memcpy(&c, w2 + j, sizeof c);
        lo2 += c * x;
        (void)memcpy(&c, w2 + j + 8u, sizeof c);
        hi2 += c * z;
    }
    lo0 += hi0;
    lo1 += hi1;
    lo2 += hi2;
    float s[3][8];
    (void)memcpy(s[0], &lo0, sizeof lo0);
    (void)memcpy(s[1], &lo1, sizeof lo1);
    (void)memcpy(s[2], &lo2, sizeof lo2);
    dot3_finish(w, a, k, j, s, y);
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
#ifndef PLUMB_DOT3_NO_FMA /* tests build without it to cover the other path */
    if (__builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma")) { return dot3_fma; }
#endif
    return dot3_plain;
}
void plumb_dot3_f32(const float *w, const float *a, uint32_t k, float y[3])
    __attribute__((ifunc("plumb_dot3_x86_resolve")));

#else /* portable: the board */

/*
 * Four partial sums per output: partial m takes taps j = m mod 4 in
 * increasing j, each product rounded, then added (two roundings: the C
 * below under -ffp-contract=off, and VMLA.F32, which is not fused, give the
 * same bits); y = (p0 + p1) + (p2 + p3). On a Cortex-M4F the blocks of four
 * taps are one VLDM per array and twelve VMLA (4.5 instructions per tap);
 * elsewhere (the host's PLUMB_DOT3_PORTABLE test build) the same
 * arithmetic in C.
 */
static void dot3_blocks(const float *w0, const float *w1, const float *w2, const float *a,
                        uint32_t nblk, float s[12])
{
#if defined(__ARM_ARCH_7EM__) && defined(__ARM_FP) && defined(__thumb2__) && !defined(PLUMB_DOT3_C)
    __asm volatile(
        "vldmia %[s], {s16-s27}\n"
        "1:\n"
        "vldmia %[a]!, {s0-s3}\n"
        "vldmia %[w0]!, {s4-s7}\n"
        "vldmia %[w1]!, {s8-s11}\n"
        "vldmia %[w2]!, {s12-s15}\n"
        "vmla.f32 s16, s4, s0\n vmla.f32 s17, s5, s1\n vmla.f32 s18, s6, s2\n vmla.f32 s19, s7, s3\n"
        "vmla.f32 s20, s8, s0\n vmla.f32 s21, s9, s1\n vmla.f32 s22, s10, s2\n vmla.f32 s23, s11, s3\n"
        "vmla.f32 s24, s12, s0\n vmla.f32 s25, s13, s1\n vmla.f32 s26, s14, s2\n vmla.f32 s27, s15, s3\n"
        "subs %[n], %[n], #1\n"
        "bne 1b\n"
        "vstmia %[s], {s16-s27}\n"
        : [a] "+r"(a), [w0] "+r"(w0), [w1] "+r"(w1), [w2] "+r"(w2), [n] "+r"(nblk)
        : [s] "r"(s)
        : "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11", "s12", "s13",
          "s14", "s15", "s16", "s17", "s18", "s19", "s20", "s21", "s22", "s23", "s24", "s25",
          "s26", "s27", "memory", "cc");
#else
    for (uint32_t b = 0; b < nblk; b++, a += 4, w0 += 4, w1 += 4, w2 += 4) {
        for (uint32_t m = 0; m < 4u; m++) {
            s[m] += w0[m] * a[m];
            s[4u + m] += w1[m] * a[m];
            s[8u + m] += w2[m] * a[m];
        }
    }
#endif
}

void plumb_dot3_f32(const float *w, const float *a, uint32_t k, float y[3])
{
    float s[12] = {0};
    const uint32_t nblk = k / 4u;
    if (nblk > 0u) { dot3_blocks(w, w + k, w + (size_t)2u * k, a, nblk, s); }
    for (uint32_t j = 4u * nblk; j < k; j++) {
        for (uint32_t r = 0; r < 3u; r++) { s[4u * r + (j & 3u)] += w[(size_t)r * k + j] * a[j]; }
    }
    for (uint32_t r = 0; r < 3u; r++) {
        const float *p = &s[(size_t)4u * r];
        y[r] = (p[0] + p[1]) + (p[2] + p[3]);
    }
}
#endif

#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && defined(__linux__) && \
    !defined(PLUMB_DOT3_PORTABLE)
/* Tail from tap j (tap j joins partial sum j mod 8), then the tree. */
static void dot3_finish(const float *w, const float *a, uint32_t k, uint32_t j, float s[3][8],
                        float y[3])
{
    for (; j < k; j++) {
        const float x = a[j];
        for (uint32_t r = 0; r < 3u; r++) { s[r][j & 7u] += w[(size_t)r * k + j] * x; }
    }
    for (uint32_t r = 0; r < 3u; r++) {
        y[r] = ((s[r][0] + s[r][4]) + (s[r][1] + s[r][5])) +
               ((s[r][2] + s[r][6]) + (s[r][3] + s[r][7]));
    }
}
#endif
