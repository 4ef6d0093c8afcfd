#include "plumb/adaline.h"

#include "f32_range.h"
#include "main_loop.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

void plumb_adaline_config_default(plumb_adaline_config *cfg,
                                  const plumb_model_config *m, uint32_t window,
                                  double sigma0)
{
    cfg->model = *m;
    cfg->window = window;
    cfg->sigma0 = sigma0;
    cfg->mu = 0.02;
    cfg->eps = (double)window * sigma0 * sigma0 * 1e-3;
    cfg->tol = sigma0 / sqrt(3.0);
    cfg->hold = window;
}

PLUMB_MAIN_LOOP
plumb_status plumb_adaline_config_validate(const plumb_adaline_config *cfg)
{
    if (cfg == NULL) { return PLUMB_ERR_NULL; }
    const plumb_lsq_config l = {.model = cfg->model, .window = cfg->window};
    plumb_status st = plumb_lsq_config_validate(&l);
    if (st != PLUMB_OK) { return st; }
    if (!isfinite(cfg->sigma0) || cfg->sigma0 <= 0.0) { return PLUMB_ERR_SIGMA; }
    if (!isfinite(cfg->mu) || cfg->mu <= 0.0 || cfg->mu >= 2.0) { return PLUMB_ERR_MU; }
    /* normal float32s (f32_range.h): eps > 0 keeps mu / (eps + energy)
     * finite over an empty window; tol > 0 */
    if (!isfinite(cfg->eps) || cfg->eps <= 0.0 || !plumb_f32_pos(cfg->eps)) { return PLUMB_ERR_EPS; }
    if (!isfinite(cfg->tol) || cfg->tol <= 0.0 || !plumb_f32_pos(cfg->tol)) { return PLUMB_ERR_TOL; }
    if (cfg->hold == 0u) { return PLUMB_ERR_HOLD; }
    return PLUMB_OK;
}

PLUMB_MAIN_LOOP
plumb_status plumb_adaline_f32_init_begin(plumb_adaline_f32 *s, const plumb_adaline_config *cfg,
                                          plumb_lsq_designer *d)
{
    if (s == NULL || d == NULL) { return PLUMB_ERR_NULL; }
    const plumb_status st = plumb_adaline_config_validate(cfg);
    if (st != PLUMB_OK) { return st; }
    const plumb_lsq_config l = {.model = cfg->model, .window = cfg->window};
    plumb_lsq_designer_begin(d, &l, PLUMB_LSQ_OUT_F32, s->w, NULL, 0, NULL, NULL);
    return PLUMB_OK;
}

PLUMB_MAIN_LOOP
plumb_status plumb_adaline_f32_init(plumb_adaline_f32 *s,
                                    const plumb_adaline_config *cfg)
{
    plumb_lsq_designer d;
    plumb_status st = plumb_adaline_f32_init_begin(s, cfg, &d);
    if (st == PLUMB_OK) { st = plumb_lsq_designer_run(&d); }
    if (st == PLUMB_OK) { plumb_adaline_f32_init_end(s, cfg); }
    return st;
}

PLUMB_MAIN_LOOP
void plumb_adaline_f32_init_end(plumb_adaline_f32 *s, const plumb_adaline_config *cfg)
{
    s->cfg = *cfg;
    s->mu = (float)cfg->mu;
    s->eps = (float)cfg->eps;
    s->tol = (float)cfg->tol;
    s->mode = PLUMB_ADALINE_FROZEN;
    s->within = 0;
    s->trained = 0;
    s->updates = 0;
    plumb_dline_f32_init(&s->dl, cfg->window);
    plumb_osc_ref_init(&s->ref, &cfg->model);
}

void plumb_adaline_f32_reset(plumb_adaline_f32 *s)
{
    plumb_dline_f32_reset(&s->dl);
    plumb_osc_ref_reset(&s->ref);
    s->within = 0;
}

void plumb_adaline_f32_train_start(plumb_adaline_f32 *s)
{
    s->mode = PLUMB_ADALINE_TRAINING;
    s->within = 0;
    s->trained = 0;
}

void plumb_adaline_f32_freeze(plumb_adaline_f32 *s) { s->mode = PLUMB_ADALINE_FROZEN; }

void plumb_adaline_f32_unfreeze(plumb_adaline_f32 *s) { s->mode = PLUMB_ADALINE_TRAINING; }

/* w_m[j] += e_m * a[j], m = 0..2: the product rounded, then the sum (C
 * under -ffp-contract=off; VMLA.F32 on a Cortex-M4F, four taps of three
 * rows per VLDM/VMLA/VSTM block, gives the same bits). */
static void update3(float *w, const float *a, uint32_t k, float e0, float e1, float e2)
{
    float *w0 = w, *w1 = w + k, *w2 = w + (size_t)2u * k;
    uint32_t j = 0;
#if defined(__ARM_ARCH_7EM__) && defined(__ARM_FP) && defined(__thumb2__)
    uint32_t nblk = k / 4u;
    if (nblk > 0u) {
        const float *pa = a;
        float *p0 = w0, *p1 = w1, *p2 = w2;
        __asm volatile(
            "1:\n"
            "vldmia %[a]!, {s0-s3}\n"
            "vldmia %[p0], {s4-s7}\n"
            "vldmia %[p1], {s8-s11}\n"
            "vldmia %[p2], {s12-s15}\n"
            "vmla.f32 s4, s0, %[e0]\n vmla.f32 s5, s1, %[e0]\n"
            "vmla.f32 s6, s2, %[e0]\n vmla.f32 s7, s3, %[e0]\n"
            "vmla.f32 s8, s0, %[e1]\n vmla.f32 s9, s1, %[e1]\n"
            "vmla.f32 s10, s2, %[e1]\n vmla.f32 s11, s3, %[e1]\n"
            "vmla.f32 s12, s0, %[e2]\n vmla.f32 s13, s1, %[e2]\n"
            "vmla.f32 s14, s2, %[e2]\n vmla.f32 s15, s3, %[e2]\n"
            "vstmia %[p0]!, {s4-s7}\n"
            "vstmia %[p1]!, {s8-s11}\n"
            "vstmia %[p2]!, {s12-s15}\n"
            "subs %[n], %[n], #1\n"
            "bne 1b\n"
            : [a] "+r"(pa), [p0] "+r"(p0), [p1] "+r"(p1), [p2] "+r"(p2), [n] "+r"(nblk)
            : [e0] "t"(e0), [e1] "t"(e1), [e2] "t"(e2)
            : "s0", "s1", "s2", "s3", "s4", "s5", "s6", "s7", "s8", "s9", "s10", "s11", "s12",
              "s13", "s14", "s15", "memory", "cc");
        j = 4u * (k / 4u);
    }
#endif
    for (; j < k; j++) {
        const float x = a[j];
        w0[j] += e0 * x;
        w1[j] += e1 * x;
        w2[j] += e2 * x;
    }
}

void plumb_adaline_f32_step(plumb_adaline_f32 *s, float angle,
                            const float *target, plumb_estimate *out)
{
    const uint32_t k = s->dl.k;
    const float *a = plumb_dline_f32_push(&s->dl, angle);
    float y[3];
    plumb_dot3_f32(s->w, a, k, y);
    out->alpha_r = y[0];
    plumb_osc_ref_to_abs(&s->ref, y[1], y[2], &out->alpha_c, &out->alpha_s);
    out->innovation = 0.0f;
    out->innov_var = 0.0f;
    const int full = plumb_dline_f32_full(&s->dl);
    uint32_t flags = full ? PLUMB_EST_VALID : 0u;

    if (s->mode == PLUMB_ADALINE_TRAINING && full) {
        if (target == NULL) {
            flags |= PLUMB_EST_NOTARGET;
        } else {
            /* Stopping rule on the outputs referenced to t = 0. */
            const bool ok = fabsf(target[0] - out->alpha_r) <= s->tol &&
                           fabsf(target[1] - out->alpha_c) <= s->tol &&
                           fabsf(target[2] - out->alpha_s) <= s->tol;
            s->within = ok ? s->within + 1u : 0u;
            if (s->within >= s->cfg.hold) {
                s->mode = PLUMB_ADALINE_FROZEN;
                s->trained = 1;
            } else {
                float tu, tv;
                plumb_osc_ref_to_local(&s->ref, target[1], target[2], &tu, &tv);
                const float g = s->mu / (s->eps + s->dl.energy);
                const float e0 = g * (target[0] - y[0]);
                const float e1 = g * (tu - y[1]);
                const float e2 = g * (tv - y[2]);
                update3(s->w, a, k, e0, e1, e2);
                s->updates++;
            }
        }
    }
    if (s->mode == PLUMB_ADALINE_TRAINING) { flags |= PLUMB_EST_TRAINING; }
    if (s->trained != 0u) { flags |= PLUMB_EST_TRAINED; }
    out->flags = flags;
    plumb_osc_ref_advance(&s->ref);
}

plumb_status plumb_adaline_f32_export(const plumb_adaline_f32 *s, float *dst,
                                      uint32_t n)
{
    if (s == NULL || dst == NULL) { return PLUMB_ERR_NULL; }
    if (n != 3u * s->dl.k) { return PLUMB_ERR_SIZE; }
    (void)memcpy(dst, s->w, (size_t)n * sizeof *dst);
    return PLUMB_OK;
}

plumb_status plumb_adaline_f32_load(plumb_adaline_f32 *s, const float *src,
                                    uint32_t n)
{
    if (s == NULL || src == NULL) { return PLUMB_ERR_NULL; }
    if (n != 3u * s->dl.k) { return PLUMB_ERR_SIZE; }
    for (uint32_t i = 0; i < n; i++) {
        if (!isfinite(src[i])) { return PLUMB_ERR_VALUE; }
    }
    (void)memcpy(s->w, src, (size_t)n * sizeof *src);
    return PLUMB_OK;
}
