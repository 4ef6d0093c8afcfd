#include <math.h>
#include <stddef.h>

#include "plumb/adaline.h"

plumb_status plumb_adaline_q31_init(plumb_adaline_q31 *s, const plumb_adaline_config *cfg,
                                    double lsb_rad)
{
    if (s == NULL) return PLUMB_ERR_NULL;
    plumb_status st = plumb_adaline_config_validate(cfg);
    if (st != PLUMB_OK) return st;
    if (!isfinite(lsb_rad) || lsb_rad <= 0.0) return PLUMB_ERR_LSB;
    const double eps = ceil(cfg->eps / (lsb_rad * lsb_rad));
    const double tol = floor(cfg->tol / lsb_rad * 256.0 + 0.5);
    if (!(eps < 0x1p60) || !(tol < 2147483647.0)) return PLUMB_ERR_FIXED;
    const uint32_t k = cfg->window;
    const int64_t cap = ((int64_t)1 << PLUMB_Q31_SUM_BITS) / k;
    s->wcap = cap > INT32_MAX ? INT32_MAX : (int32_t)cap;
    const plumb_lsq_config l = {cfg->model, k};
    st = plumb_lsq_design_q31(&l, s->wcap / 4, s->w, s->shift, NULL);
    if (st != PLUMB_OK) return st;
    s->cfg = *cfg;
    s->mu_q14 = (int32_t)floor(cfg->mu * 16384.0 + 0.5);
    if (s->mu_q14 < 1) s->mu_q14 = 1;
    s->eps = eps < 1.0 ? 1u : (uint64_t)eps;
    s->tol = tol < 1.0 ? 1 : (int32_t)tol;
    s->mode = PLUMB_ADALINE_FROZEN;
    s->within = s->trained = s->updates = 0;
    plumb_dline_q31_init(&s->dl, k);
    plumb_osc_ref_init(&s->ref, &cfg->model);
    return PLUMB_OK;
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
    if (x >> 32) { n = 32; x >>= 32; }
    return n + (x ? 32u - (unsigned)__builtin_clz((uint32_t)x) : 0u);
}

/* g = t * 2^-sh (sh may be negative), rounded, saturated to int32. */
static int32_t scale_gain(int64_t t, int sh)
{
    if (sh > 0) return plumb_sat32(sh >= 63 ? 0 : plumb_round_shift64(t, (unsigned)sh));
    const int64_t lim = (int64_t)1 << (31 + sh < 0 ? 0 : 31 + sh);
    if (sh <= -31 || t >= lim || t <= -lim) return t > 0 ? INT32_MAX : (t < 0 ? -INT32_MAX : 0);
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

/* w += round(g x / 2^32), clamped to +-cap. With cap = 2^31 - 1 (K <= 256)
 * the clamp is int32 saturation: SMMULR and QADD, two instructions per
 * weight on a Cortex-M4. */
static void update_row(int32_t *w, const int32_t *a, uint32_t k, int32_t g, int32_t cap)
{
    if (g == 0) return; /* nothing to add: the common case near convergence */
    if (cap == INT32_MAX) {
        for (uint32_t j = 0; j < k; j++) {
            const int32_t d = mul_hi_round(g, a[j]);
#if defined(__ARM_FEATURE_DSP)
            w[j] = __builtin_arm_qadd(w[j], d);
#else
            w[j] = plumb_sat32((int64_t)w[j] + d);
#endif
        }
        return;
    }
    for (uint32_t j = 0; j < k; j++) {
        const int64_t v = (int64_t)w[j] + mul_hi_round(g, a[j]);
        w[j] = (int32_t)(v > cap ? cap : (v < -cap ? -cap : v));
    }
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
    for (int m = 0; m < 3; m++) yq[m] = plumb_round_sat32(y[m], (unsigned)s->shift[m] - PLUMB_Q_FRAC, &sat);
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
                const int64_t R = (int64_t)(0x80000000u / d16); /* (2^15, 2^16] */
                int32_t g[3];
                for (int m = 0; m < 3; m++) {
                    const int64_t t = (int64_t)s->mu_q14 * diff32(tl[m], yq[m]) * R; /* < 2^62 */
                    g[m] = scale_gain(t, 5 + (int)n - (int)s->shift[m]);
                }
                for (int m = 0; m < 3; m++) update_row(s->w + (uint32_t)m * k, a, k, g[m], s->wcap);
                s->updates++;
            }
        }
    }
    if (s->mode == PLUMB_ADALINE_TRAINING) flags |= PLUMB_EST_TRAINING;
    if (s->trained) flags |= PLUMB_EST_TRAINED;
    if (sat) flags |= PLUMB_EST_SATURATED;
    out->flags = flags;
    plumb_osc_ref_advance(&s->ref);
}
