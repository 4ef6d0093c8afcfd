#include <math.h>
#include <stddef.h>

#include "plumb/adaline.h"

#include "main_loop.h"

PLUMB_MAIN_LOOP
plumb_status plumb_adaline_q31_init_begin(plumb_adaline_q31 *s, const plumb_adaline_config *cfg,
                                          double lsb_rad, plumb_lsq_designer *d, double *scratch)
{
    if (s == NULL || d == NULL) { return PLUMB_ERR_NULL; }
    plumb_status st = plumb_adaline_config_validate(cfg);
    if (st != PLUMB_OK) { return st; }
    if (!isfinite(lsb_rad) || lsb_rad <= 0.0) { return PLUMB_ERR_LSB; }
    const double eps = ceil(cfg->eps / (lsb_rad * lsb_rad));
    const double tol = floor(cfg->tol / lsb_rad * 256.0 + 0.5);
    if (!(eps < 0x1p60) || !(tol < 2147483647.0)) { return PLUMB_ERR_FIXED; }
    const uint32_t k = cfg->window;
    const int64_t cap = ((int64_t)1 << PLUMB_Q31_SUM_BITS) / k;
    s->wcap = cap > INT32_MAX ? INT32_MAX : (int32_t)cap;
    const plumb_lsq_config l = {.model = cfg->model, .window = k};
    plumb_lsq_designer_begin(d, &l, PLUMB_LSQ_OUT_Q31, s->w, s->shift, s->wcap / 4, NULL, scratch);
    s->eps = eps < 1.0 ? 1u : (uint64_t)eps;
    s->tol = tol < 1.0 ? 1 : (int32_t)tol;
    return PLUMB_OK;
}

PLUMB_MAIN_LOOP
plumb_status plumb_adaline_q31_init(plumb_adaline_q31 *s, const plumb_adaline_config *cfg,
                                    double lsb_rad)
{
    plumb_lsq_designer d;
    plumb_status st = plumb_adaline_q31_init_begin(s, cfg, lsb_rad, &d, NULL);
    if (st == PLUMB_OK) { st = plumb_lsq_designer_run(&d); }
    if (st == PLUMB_OK) { plumb_adaline_q31_init_end(s, cfg); }
    return st;
}

PLUMB_MAIN_LOOP
void plumb_adaline_q31_init_end(plumb_adaline_q31 *s, const plumb_adaline_config *cfg)
{
    const uint32_t k = cfg->window;
    s->cfg = *cfg;
    s->mu_q14 = (int32_t)floor(cfg->mu * 16384.0 + 0.5);
    if (s->mu_q14 < 1) { s->mu_q14 = 1; }
    s->mode = PLUMB_ADALINE_FROZEN;
    s->within = 0;
    s->trained = 0;
    s->updates = 0;
    plumb_dline_q31_init(&s->dl, k);
    plumb_osc_ref_init(&s->ref, &cfg->model);
}

void plumb_adaline_q31_reset(plumb_adaline_q31 *s)
{
    plumb_dline_q31_reset(&s->dl);
    plumb_osc_ref_reset(&s->ref);
    s->within = 0;
}

void plumb_adaline_q31_train_start(plumb_adaline_q31 *s)
{
    s->mode = PLUMB_ADALINE_TRAINING;
    s->within = 0;
    s->trained = 0;
}
void plumb_adaline_q31_freeze(plumb_adaline_q31 *s) { s->mode = PLUMB_ADALINE_FROZEN; }
void plumb_adaline_q31_unfreeze(plumb_adaline_q31 *s) { s->mode = PLUMB_ADALINE_TRAINING; }


static unsigned bit_length64(uint64_t x)
{
    unsigned n = 0;
    uint64_t v = x;
    if ((v >> 32) != 0u) { n = 32; v >>= 32; }
    return n + (v != 0u ? 32u - (unsigned)__builtin_clz((uint32_t)v) : 0u);
}

/* g = t * 2^-sh (sh may be negative), rounded, saturated to int32. */
static int32_t scale_gain(int64_t t, int sh)
{
    if (sh > 0) { return plumb_sat32(sh >= 63 ? 0 : plumb_round_shift64(t, (unsigned)sh)); }
    const int64_t lim = (int64_t)1 << (31 + sh < 0 ? 0 : 31 + sh);
    if (sh <= -31 || t >= lim || t <= -lim) { return t > 0 ? INT32_MAX : (t < 0 ? -INT32_MAX : 0); }
    return (int32_t)(t * ((int64_t)1 << -sh));
}

/* (g x + 2^31) >> 32: SMMULR on a Cortex-M4. */
static inline int32_t mul_hi_round(int32_t g, int32_t x)
{
#if defined(__ARM_ARCH_7EM__) && defined(__thumb2__)
    int32_t r;
    __asm("smmulr %0, %1, %2" : "=r"(r) : "r"(g), "r"(x));
    return r;
#else
    return (int32_t)(((int64_t)g * x + 0x80000000LL) >> 32);
#endif
}

/*
 * The weight clamp. The K-tap int64 dot products stay exact while
 * sum_j |w_j| <= 2^39 (times |code| <= 2^23: below 2^62), so each weight is
 * kept in [-2^b, 2^b - 1] with b = min(31, 39 - ceil(log2 K)): a power of
 * two, so that the clamp is one saturation instruction for every K the
 * firmware allows (int32 saturation, QADD, for K <= 256; SSAT #(b+1)
 * above). b >= 23 for K <= 2^16.
 */
_Static_assert(PLUMB_MAX_WINDOW <= 65536u, "the weight clamp needs K <= 2^16");
static unsigned clamp_bits(uint32_t k)
{
    const unsigned lg = k > 1u ? 32u - (unsigned)__builtin_clz(k - 1u) : 0u; /* ceil(log2 K) */
    return lg <= 8u ? 31u : 39u - lg;
}

/* w + round(g x / 2^32) saturated to [-2^b, 2^b - 1]: the C twin of the
 * Cortex-M4 loops below (bit for bit). */
static inline int32_t update_one(int32_t w, int32_t g, int32_t x, unsigned b)
{
    const int64_t v = (int64_t)w + mul_hi_round(g, x);
    const int64_t hi = ((int64_t)1 << b) - 1, lo = -((int64_t)1 << b);
    return (int32_t)(v > hi ? hi : (v < lo ? lo : v));
}

#if defined(__ARM_ARCH_7EM__) && defined(__thumb2__) && defined(__ARM_FEATURE_DSP) && \
    !defined(PLUMB_NLMS_C)
/* Four taps per pass: LDM the codes, LDM the weights, four SMMULR + QADD
 * (b = 31: w + round(g x 2^-32), saturated to int32), STM the weights;
 * 13 instructions per 4 weights. */
static void update_blocks_q(int32_t *w, const int32_t *a, uint32_t nblk, int32_t g)
{
    __asm volatile(
        "1:\n"
        "ldmia %[a]!, {r4, r5, r6, r8}\n"
        "ldmia %[w], {r9, r10, r11, r12}\n"
        "smmulr r4, %[g], r4\n smmulr r5, %[g], r5\n"
        "smmulr r6, %[g], r6\n smmulr r8, %[g], r8\n"
        "qadd r9, r9, r4\n qadd r10, r10, r5\n"
        "qadd r11, r11, r6\n qadd r12, r12, r8\n"
        "stmia %[w]!, {r9, r10, r11, r12}\n"
        "subs %[n], %[n], #1\n"
        "bne 1b\n"
        : [a] "+r"(a), [w] "+r"(w), [n] "+r"(nblk)
        : [g] "r"(g)
        : "r4", "r5", "r6", "r8", "r9", "r10", "r11", "r12", "memory", "cc");
}
/* b < 31: SMMLAR (w + round(g x 2^-32) in one instruction; |w| <= 2^30 and
 * |g x 2^-32| <= 2^22 cannot wrap) then SSAT #(b+1): 13 instructions per 4
 * weights. One copy per immediate. */
#define PLUMB_UPDATE_SSAT(N)                                                               \
    static void update_blocks_s##N(int32_t *w, const int32_t *a, uint32_t nblk, int32_t g) \
    {                                                                                      \
        __asm volatile("1:\n"                                                              \
                       "ldmia %[a]!, {r4, r5, r6, r8}\n"                                   \
                       "ldmia %[w], {r9, r10, r11, r12}\n"                                 \
                       "smmlar r9, %[g], r4, r9\n smmlar r10, %[g], r5, r10\n"             \
                       "smmlar r11, %[g], r6, r11\n smmlar r12, %[g], r8, r12\n"           \
                       "ssat r9, #" #N ", r9\n ssat r10, #" #N ", r10\n"                   \
                       "ssat r11, #" #N ", r11\n ssat r12, #" #N ", r12\n"                 \
                       "stmia %[w]!, {r9, r10, r11, r12}\n"                                \
                       "subs %[n], %[n], #1\n"                                             \
                       "bne 1b\n"                                                          \
                       : [a] "+r"(a), [w] "+r"(w), [n] "+r"(nblk)                          \
                       : [g] "r"(g)                                                        \
                       : "r4", "r5", "r6", "r8", "r9", "r10", "r11", "r12", "memory",      \
                         "cc");                                                            \
    }
/* only the immediates this build's K can need (RAM: the code is in .ramfunc) */
#if PLUMB_MAX_WINDOW > 256u
PLUMB_UPDATE_SSAT(31)
#endif
#if PLUMB_MAX_WINDOW > 512u
PLUMB_UPDATE_SSAT(30)
#endif
#if PLUMB_MAX_WINDOW > 1024u
PLUMB_UPDATE_SSAT(29)
#endif
#if PLUMB_MAX_WINDOW > 2048u
PLUMB_UPDATE_SSAT(28)
#endif
#if PLUMB_MAX_WINDOW > 4096u
PLUMB_UPDATE_SSAT(27)
#endif
#if PLUMB_MAX_WINDOW > 8192u
PLUMB_UPDATE_SSAT(26)
#endif
#if PLUMB_MAX_WINDOW > 16384u
PLUMB_UPDATE_SSAT(25)
#endif
#if PLUMB_MAX_WINDOW > 32768u
PLUMB_UPDATE_SSAT(24)
#endif
#undef PLUMB_UPDATE_SSAT

/* The blocks of four taps in assembly; returns how many taps it did (the
 * C twin does the rest: the tail, or all of a K this build cannot have). */
static uint32_t update_blocks(int32_t *w, const int32_t *a, uint32_t k, int32_t g, unsigned b)
{
    const uint32_t nblk = k / 4u;
    if (nblk == 0u) { return 0u; }
    switch (b) {
    case 31: update_blocks_q(w, a, nblk, g); break;
#if PLUMB_MAX_WINDOW > 256u
    case 30: update_blocks_s31(w, a, nblk, g); break;
#endif
#if PLUMB_MAX_WINDOW > 512u
    case 29: update_blocks_s30(w, a, nblk, g); break;
#endif
#if PLUMB_MAX_WINDOW > 1024u
    case 28: update_blocks_s29(w, a, nblk, g); break;
#endif
#if PLUMB_MAX_WINDOW > 2048u
    case 27: update_blocks_s28(w, a, nblk, g); break;
#endif
#if PLUMB_MAX_WINDOW > 4096u
    case 26: update_blocks_s27(w, a, nblk, g); break;
#endif
#if PLUMB_MAX_WINDOW > 8192u
    case 25: update_blocks_s26(w, a, nblk, g); break;
#endif
#if PLUMB_MAX_WINDOW > 16384u
    case 24: update_blocks_s25(w, a, nblk, g); break;
#endif
#if PLUMB_MAX_WINDOW > 32768u
    case 23: update_blocks_s24(w, a, nblk, g); break;
#endif
    default: return 0u;
    }
    return 4u * nblk;
}
#else
static uint32_t update_blocks(int32_t *w, const int32_t *a, uint32_t k, int32_t g, unsigned b)
{
    (void)w, (void)a, (void)k, (void)g, (void)b;
    return 0u;
}
#endif

/* w_j = sat_b(w_j + round(g a_j / 2^32)), j = 0..K-1: the same per-weight
 * work for every K (no slower path for large windows). */
static void update_row(int32_t *w, const int32_t *a, uint32_t k, int32_t g, unsigned b)
{
    if (g == 0) { return; } /* nothing to add */
    for (uint32_t j = update_blocks(w, a, k, g, b); j < k; j++) { w[j] = update_one(w[j], g, a[j], b); }
}

static int32_t diff32(int32_t a, int32_t b) { return plumb_sat32((int64_t)a - b); }
static uint32_t absdiff_le(int32_t a, int32_t b, int32_t tol)
{
    const int64_t d = (int64_t)a - b;
    return (d < 0 ? -d : d) <= tol;
}

void plumb_adaline_q31_step(plumb_adaline_q31 *s, int32_t code, const int32_t *target,
                            plumb_estimate_q31 *out)
{
    uint32_t sat = 0;
    const uint32_t k = s->dl.k;
    const int32_t *a = plumb_dline_q31_push(&s->dl, plumb_code_clamp(code, &sat));
    int64_t y[3];
    plumb_dot3_q31(s->w, a, k, y);
    int32_t yq[3];
    for (int m = 0; m < 3; m++) { yq[m] = plumb_round_sat32(y[m], (unsigned)s->shift[m] - PLUMB_Q_FRAC, &sat); }
    out->alpha_r = yq[0];
    plumb_osc_ref_to_abs_q31(&s->ref, yq[1], yq[2], &out->alpha_c, &out->alpha_s, &sat);
    out->innovation = 0;
    out->innov_var = 0.0f;
    const int full = plumb_dline_q31_full(&s->dl);
    uint32_t flags = full ? PLUMB_EST_VALID : 0u;
    if (s->mode == PLUMB_ADALINE_TRAINING && full) {
        if (target == NULL) {
            flags |= PLUMB_EST_NOTARGET;
        } else {
            const uint32_t ok = absdiff_le(target[0], out->alpha_r, s->tol) &
                                absdiff_le(target[1], out->alpha_c, s->tol) &
                                absdiff_le(target[2], out->alpha_s, s->tol);
            s->within = ok ? s->within + 1u : 0u;
            if (s->within >= s->cfg.hold) {
                s->mode = PLUMB_ADALINE_FROZEN;
                s->trained = 1;
            } else {
                int32_t tl[3];
                tl[0] = target[0];
                plumb_osc_ref_to_local_q31(&s->ref, target[1], target[2], &tl[1], &tl[2], &sat);
                /* one normalised reciprocal of eps + ||a||^2 per sample */
                const uint64_t den = s->eps + s->dl.energy;
                const unsigned n = bit_length64(den);
                const uint32_t d16 = (uint32_t)(n > 16u ? den >> (n - 16u) : den << (16u - n));
                /* den >= eps >= 1 (init) and den < 2^60 + 2^62 (eps < 2^60, energy
                 * <= K 2^46 < 2^62): n >= 1, d16 in [2^15, 2^16), never 0 (the
                 * analyzer cannot know eps >= 1) */
                /* NOLINTNEXTLINE(clang-analyzer-core.DivideZero): d16 >= 2^15, above */
                const int64_t R = (int64_t)(0x80000000u / d16); /* (2^15, 2^16] */
                int32_t g[3];
                for (int m = 0; m < 3; m++) {
                    const int64_t t = (int64_t)s->mu_q14 * diff32(tl[m], yq[m]) * R; /* < 2^62 */
                    g[m] = scale_gain(t, 5 + (int)n - (int)s->shift[m]);
                }
                const unsigned b = clamp_bits(k);
                for (int m = 0; m < 3; m++) { update_row(s->w + (size_t)m * k, a, k, g[m], b); }
                s->updates++;
            }
        }
    }
    if (s->mode == PLUMB_ADALINE_TRAINING) { flags |= PLUMB_EST_TRAINING; }
    if (s->trained != 0u) { flags |= PLUMB_EST_TRAINED; }
    if (sat != 0u) { flags |= PLUMB_EST_SATURATED; }
    out->flags = flags;
    plumb_osc_ref_advance(&s->ref);
}
