#include "plumb/app.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "ekf_core.h"
#include "f32_range.h"
#include "kf_cov.h"
#include "main_loop.h"
#include "plumb/cost.h"

/* NOLINTNEXTLINE(misc-redundant-expression): equal by design, checked at compile time */
_Static_assert((int)PLUMB_COST_EST_COUNT == (int)PLUMB_ESTIMATOR_COUNT &&
                   (int)PLUMB_COST_LSQ == (int)PLUMB_ESTIMATOR_LSQ &&
                   (int)PLUMB_COST_ADALINE_Q31 == (int)PLUMB_ESTIMATOR_ADALINE_Q31 &&
                   (int)PLUMB_COST_EKF_Q31 == (int)PLUMB_ESTIMATOR_EKF_Q31,
               "the cost model's ids are the estimator ids");

#define TWO_PI 6.283185307179586476925286766559

/*
 * Main-loop-only code goes to flash on the board (main_loop.h): the
 * configuration, retuning, the training and weights API. The table's
 * hooks stay in RAM (the check follows every entry but begin/end).
 */
#define MAIN_LOOP PLUMB_MAIN_LOOP

/* ---- the estimator table: each estimator registered once -------------- */

/* What the app needs of an ADALINE of either variant (its `view` hook). */
typedef struct {
    plumb_osc_ref *ref;
    plumb_adaline_mode *mode;
    uint32_t *within, *trained, *updates;
    void *w;          /* the 3 K weights, l_r | l_u | l_v */
    uint32_t wsize;   /* bytes of one weight */
    uint8_t *shift;   /* adaline-q31's exponents; NULL for float */
    uint32_t k;
} adaline_view;

/*
 * One entry per estimator: everything in this file (and every caller of the
 * plumb_estimator_* functions) that depends on the kind of estimator asks
 * its entry, never its id. The optional hooks are NULL where they do not
 * apply: an estimator with `train` is an ADALINE (training, its NLMS
 * counters, trained weights kept apart and given back), one with `health`
 * is an ekf, one with `window` set a window estimator (the companion ekf's
 * users: retune, step restart).
 */
typedef struct {
    const char *name;
    uint8_t fixed;
    uint8_t window;
    /* Prepare `s` for cfg; aim `d` at its coefficients and set *design when
     * a designer run is needed before `end`. */
    plumb_status (*begin)(plumb_app_slot *s, const plumb_app_config *cfg, plumb_lsq_designer *d,
                          double *scratch, int *design);
    void (*end)(plumb_app_slot *s, const plumb_app_config *cfg);
    void (*reset)(plumb_est_any *e);
    /* one sample; the code (fixed) or the angle (float); target or NULL */
    void (*step)(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                 const float *target, plumb_record *r);
    /* window estimators: restart the window (valid again after K samples)
     * keeping the time origin; continue another instance's window and phase
     * (a retune: same estimator and window, another w) */
    void (*restart)(plumb_est_any *e);
    void (*carry)(plumb_est_any *dst, const plumb_est_any *src);
    /* ADALINE: start training (1) or freeze (0); its fields; the stopping
     * rule (check only when !apply); a weights set's values for window k */
    void (*train)(plumb_est_any *e, int start);
    void (*view)(plumb_est_any *e, adaline_view *v);
    plumb_status (*rule)(plumb_est_any *e, const plumb_adaline_config *c, double lsb, int apply);
    plumb_status (*wcheck)(const plumb_app_weights *w, uint32_t k);
    /* ekf: health and tracking figures */
    void (*health)(const plumb_est_any *e, plumb_ekf_health *h);
    /* the Kalman filters: 1 while the covariance is healthy, checked after
     * every step (0: the filter is reset, cov_resets) */
    int (*cov_ok)(const plumb_est_any *e);
    /* the float ADALINE: 1 when a weight is not finite (checked after a
     * non-finite estimate: the slot is lost, weights_resets) */
    int (*wlost)(const plumb_est_any *e);
} plumb_estimator_desc;

/* -- init: begin, end -- */

static plumb_status kf_begin(plumb_app_slot *s, const plumb_app_config *c, plumb_lsq_designer *d,
                             double *scratch, int *design)
{
    (void)d, (void)scratch;
    *design = 0;
    return plumb_kf_f32_init(&s->est.kf, &c->kf);
}
static plumb_status lsq_begin(plumb_app_slot *s, const plumb_app_config *c, plumb_lsq_designer *d,
                              double *scratch, int *design)
{
    (void)scratch;
    *design = 1;
    return plumb_lsq_f32_init_begin(&s->est.lsq, &c->lsq, d);
}
static plumb_status adaline_begin(plumb_app_slot *s, const plumb_app_config *c,
                                  plumb_lsq_designer *d, double *scratch, int *design)
{
    (void)scratch;
    *design = 1;
    return plumb_adaline_f32_init_begin(&s->est.adaline, &c->adaline, d);
}
static plumb_status kf_q31_begin(plumb_app_slot *s, const plumb_app_config *c,
                                 plumb_lsq_designer *d, double *scratch, int *design)
{
    (void)d, (void)scratch;
    *design = 0;
    return plumb_kf_q31_init(&s->est.kf_q31, &c->kf, c->lsb_rad);
}
static plumb_status lsq_q31_begin(plumb_app_slot *s, const plumb_app_config *c,
                                  plumb_lsq_designer *d, double *scratch, int *design)
{
    *design = 1;
    return plumb_lsq_q31_init_begin(&s->est.lsq_q31, &c->lsq, d, scratch);
}
static plumb_status adaline_q31_begin(plumb_app_slot *s, const plumb_app_config *c,
                                      plumb_lsq_designer *d, double *scratch, int *design)
{
    *design = 1;
    return plumb_adaline_q31_init_begin(&s->est.adaline_q31, &c->adaline, c->lsb_rad, d, scratch);
}
static plumb_status ekf_begin(plumb_app_slot *s, const plumb_app_config *c, plumb_lsq_designer *d,
                              double *scratch, int *design)
{
    (void)d, (void)scratch;
    *design = 0;
    return plumb_ekf_f32_init(&s->est.ekf, &c->ekf);
}
static plumb_status ekf_q31_begin(plumb_app_slot *s, const plumb_app_config *c,
                                  plumb_lsq_designer *d, double *scratch, int *design)
{
    (void)d, (void)scratch;
    *design = 0;
    return plumb_ekf_q31_init(&s->est.ekf_q31, &c->ekf, c->lsb_rad);
}

static void no_end(plumb_app_slot *s, const plumb_app_config *c) { (void)s, (void)c; }
static void lsq_end(plumb_app_slot *s, const plumb_app_config *c)
{
    plumb_lsq_f32_init_end(&s->est.lsq, &c->lsq);
}
static void adaline_end(plumb_app_slot *s, const plumb_app_config *c)
{
    plumb_adaline_f32_init_end(&s->est.adaline, &c->adaline);
}
static void lsq_q31_end(plumb_app_slot *s, const plumb_app_config *c)
{
    plumb_lsq_q31_init_end(&s->est.lsq_q31, &c->lsq);
}
static void adaline_q31_end(plumb_app_slot *s, const plumb_app_config *c)
{
    plumb_adaline_q31_init_end(&s->est.adaline_q31, &c->adaline);
}

/* -- reset -- */

static void kf_reset(plumb_est_any *e) { plumb_kf_f32_reset(&e->kf); }
static void lsq_reset(plumb_est_any *e) { plumb_lsq_f32_reset(&e->lsq); }
static void adaline_reset(plumb_est_any *e) { plumb_adaline_f32_reset(&e->adaline); }
static void kf_q31_reset(plumb_est_any *e) { plumb_kf_q31_reset(&e->kf_q31); }
static void lsq_q31_reset(plumb_est_any *e) { plumb_lsq_q31_reset(&e->lsq_q31); }
static void adaline_q31_reset(plumb_est_any *e) { plumb_adaline_q31_reset(&e->adaline_q31); }
static void ekf_reset(plumb_est_any *e) { plumb_ekf_f32_reset(&e->ekf); }
static void ekf_q31_reset(plumb_est_any *e) { plumb_ekf_q31_reset(&e->ekf_q31); }

/* -- step -- */

static void kf_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                    const float *t, plumb_record *r)
{
    (void)s, (void)code, (void)t;
    plumb_kf_f32_step(&e->kf, angle, &r->est);
}
static void lsq_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                     const float *t, plumb_record *r)
{
    (void)s, (void)code, (void)t;
    plumb_lsq_f32_step(&e->lsq, angle, &r->est);
}
static void adaline_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                         const float *t, plumb_record *r)
{
    (void)s, (void)code;
    plumb_adaline_f32_step(&e->adaline, angle, t, &r->est);
}
static void ekf_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                     const float *t, plumb_record *r)
{
    (void)s, (void)code, (void)t;
    plumb_ekf_f32_step(&e->ekf, angle, &r->est);
}

/* rad -> integer (code or Q.8 code) in float: floor(x * scale + 1/2), saturated. */
static int32_t quantise(float x, float scale, int32_t lo, int32_t hi)
{
    const float v = floorf(x * scale + 0.5f);
    if (!(v > (float)lo)) { return lo; } /* also NaN */
    if (!(v < (float)hi)) { return hi; }
    return (int32_t)v;
}

/* The Q.8 outputs to the record (rad), raw values kept. */
static void fixed_out(const plumb_app_slot *s, const plumb_estimate_q31 *q, plumb_record *r)
{
    r->fx[0] = q->alpha_r;
    r->fx[1] = q->alpha_c;
    r->fx[2] = q->alpha_s;
    r->est.alpha_r = (float)q->alpha_r * s->lsb_q8;
    r->est.alpha_c = (float)q->alpha_c * s->lsb_q8;
    r->est.alpha_s = (float)q->alpha_s * s->lsb_q8;
    r->est.innovation = (float)q->innovation * s->lsb_q8;
    r->est.innov_var = q->innov_var * s->lsb_rad * s->lsb_rad;
    r->est.flags = q->flags;
}
static void kf_q31_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                        const float *t, plumb_record *r)
{
    (void)angle, (void)t;
    plumb_estimate_q31 q;
    plumb_kf_q31_step(&e->kf_q31, code, &q);
    fixed_out(s, &q, r);
}
static void lsq_q31_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                         const float *t, plumb_record *r)
{
    (void)angle, (void)t;
    plumb_estimate_q31 q;
    plumb_lsq_q31_step(&e->lsq_q31, code, &q);
    fixed_out(s, &q, r);
}
static void adaline_q31_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                             const float *t, plumb_record *r)
{
    (void)angle;
    int32_t tq[3];
    if (t != NULL) {
        for (int i = 0; i < 3; i++) { tq[i] = quantise(t[i], s->inv_lsb * 256.0f, INT32_MIN, INT32_MAX); }
    }
    plumb_estimate_q31 q;
    plumb_adaline_q31_step(&e->adaline_q31, code, t != NULL ? tq : NULL, &q);
    fixed_out(s, &q, r);
}

static void ekf_q31_step(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                         const float *t, plumb_record *r)
{
    (void)angle, (void)t;
    plumb_estimate_q31 q;
    plumb_ekf_q31_step(&e->ekf_q31, code, &q);
    fixed_out(s, &q, r);
}

/* -- window estimators: restart, carry -- */

/* Restart: the window counts from empty again (valid after K new samples);
 * the buffer keeps its old samples until they are pushed out, so the
 * running energy stays exact for what it holds. O(1): no K-long clear in
 * the sample ISR. */
static void lsq_restart(plumb_est_any *e) { e->lsq.dl.count = 0; }
static void lsq_q31_restart(plumb_est_any *e) { e->lsq_q31.dl.count = 0; }
static void adaline_restart(plumb_est_any *e)
{
    e->adaline.dl.count = 0;
    e->adaline.within = 0;
}
static void adaline_q31_restart(plumb_est_any *e)
{
    e->adaline_q31.dl.count = 0;
    e->adaline_q31.within = 0;
}

static void dl_f32_carry(plumb_dline_f32 *d, const plumb_dline_f32 *s)
{
    (void)memcpy(d->buf, s->buf, (size_t)2u * s->k * sizeof s->buf[0]);
    d->k = s->k;
    d->pos = s->pos;
    d->count = s->count;
    d->energy = s->energy;
    d->fresh = s->fresh;
    d->rebases = s->rebases;
}
static void dl_q31_carry(plumb_dline_q31 *d, const plumb_dline_q31 *s)
{
    (void)memcpy(d->buf, s->buf, (size_t)2u * s->k * sizeof s->buf[0]);
    d->k = s->k;
    d->pos = s->pos;
    d->count = s->count;
    d->energy = s->energy;
}
/* the phase and sample count go on (stable: the new w from here on) */
static void ref_carry(plumb_osc_ref *d, const plumb_osc_ref *s)
{
    d->phase = s->phase;
    d->n = s->n;
}
static void lsq_carry(plumb_est_any *d, const plumb_est_any *s)
{
    dl_f32_carry(&d->lsq.dl, &s->lsq.dl);
    ref_carry(&d->lsq.ref, &s->lsq.ref);
}
static void lsq_q31_carry(plumb_est_any *d, const plumb_est_any *s)
{
    dl_q31_carry(&d->lsq_q31.dl, &s->lsq_q31.dl);
    ref_carry(&d->lsq_q31.ref, &s->lsq_q31.ref);
}
static void adaline_carry(plumb_est_any *d, const plumb_est_any *s)
{
    dl_f32_carry(&d->adaline.dl, &s->adaline.dl);
    ref_carry(&d->adaline.ref, &s->adaline.ref);
}
static void adaline_q31_carry(plumb_est_any *d, const plumb_est_any *s)
{
    dl_q31_carry(&d->adaline_q31.dl, &s->adaline_q31.dl);
    ref_carry(&d->adaline_q31.ref, &s->adaline_q31.ref);
}

/* -- ADALINE: training, its fields, the stopping rule, weights -- */

static void adaline_train(plumb_est_any *e, int start)
{
    if (start != 0) { plumb_adaline_f32_train_start(&e->adaline); }
    else { plumb_adaline_f32_freeze(&e->adaline); }
}
static void adaline_q31_train(plumb_est_any *e, int start)
{
    if (start != 0) { plumb_adaline_q31_train_start(&e->adaline_q31); }
    else { plumb_adaline_q31_freeze(&e->adaline_q31); }
}
static void adaline_view_of(plumb_est_any *e, adaline_view *v)
{
    plumb_adaline_f32 *a = &e->adaline;
    *v = (adaline_view){&a->ref, &a->mode, &a->within, &a->trained, &a->updates,
                        a->w, sizeof a->w[0], NULL, a->dl.k};
}
static void adaline_q31_view_of(plumb_est_any *e, adaline_view *v)
{
    plumb_adaline_q31 *a = &e->adaline_q31;
    *v = (adaline_view){&a->ref, &a->mode, &a->within, &a->trained, &a->updates,
                        a->w, sizeof a->w[0], a->shift, a->dl.k};
}
static plumb_status adaline_rule(plumb_est_any *e, const plumb_adaline_config *c, double lsb,
                                 int apply)
{
    (void)lsb;
    if (apply != 0) {
        e->adaline.tol = (float)c->tol;
        e->adaline.cfg.tol = c->tol;
        e->adaline.cfg.hold = c->hold;
    }
    return PLUMB_OK;
}
static plumb_status adaline_q31_rule(plumb_est_any *e, const plumb_adaline_config *c, double lsb,
                                     int apply)
{
    /* as plumb_adaline_q31_init_begin: tol in codes * 2^-8, at least 1 */
    const double tol = floor(c->tol / lsb * 256.0 + 0.5);
    if (!(tol < 2147483647.0)) { return PLUMB_ERR_FIXED; }
    if (apply != 0) {
        e->adaline_q31.tol = tol < 1.0 ? 1 : (int32_t)tol;
        e->adaline_q31.cfg.tol = c->tol;
        e->adaline_q31.cfg.hold = c->hold;
    }
    return PLUMB_OK;
}
static plumb_status adaline_wcheck(const plumb_app_weights *w, uint32_t k)
{
    for (uint32_t i = 0; i < 3u * k; i++) {
        if (!isfinite(w->w.f[i])) { return PLUMB_ERR_VALUE; }
    }
    return PLUMB_OK;
}
/* adaline-q31's training clamp [-2^b, 2^b - 1], b = min(31, 39 - ceil(log2 K)) */
static plumb_status adaline_q31_wcheck(const plumb_app_weights *w, uint32_t k)
{
    unsigned lg = 0;
    while (lg < 32u && ((uint64_t)1 << lg) < k) { lg++; }
    const unsigned b = 39u - lg < 31u ? 39u - lg : 31u;
    const int64_t lo = -((int64_t)1 << b), hi = ((int64_t)1 << b) - 1;
    for (uint32_t i = 0; i < 3u * k; i++) {
        if (w->w.q[i] < lo || w->w.q[i] > hi) { return PLUMB_ERR_VALUE; }
    }
    return PLUMB_OK;
}

/* -- the Kalman filters: the covariance's health (kf_cov.h, ekf_core.h) -- */

static int kf_cov_ok(const plumb_est_any *e) { return plumb_kf_ud_ok(e->kf.ud); }
static int kf_q31_cov_ok(const plumb_est_any *e) { return plumb_kf_ud_ok(e->kf_q31.ud); }
static int ekf_cov_ok_of(const plumb_est_any *e) { return ekf_cov_ok(&e->ekf.c); }
static int ekf_q31_cov_ok(const plumb_est_any *e) { return ekf_cov_ok(&e->ekf_q31.c); }

/* -- the float ADALINE: weights that are not finite -- */

/* 1 when one of the 3 K weights is not finite: w - w is +0 for every
 * finite w and NaN for an infinity or a NaN, so the sum stays 0 exactly
 * until the first one. Only after a non-finite estimate (the rare path:
 * one pass over 3 K words, about 5 instructions each on the M4, as the
 * reset's clear of the delay line). adaline-q31's weights are integers,
 * clamped: they cannot be lost. */
static int adaline_wlost(const plumb_est_any *e)
{
    const float *w = e->adaline.w;
    const uint32_t n = 3u * e->adaline.dl.k;
    float z = 0.0f;
    for (uint32_t i = 0; i < n; i++) { z += w[i] - w[i]; }
    return z == 0.0f ? 0 : 1;
}

/* -- ekf: health -- */

static void ekf_health(const plumb_est_any *e, plumb_ekf_health *h)
{
    plumb_ekf_f32_health(&e->ekf, h);
}
static void ekf_q31_health(const plumb_est_any *e, plumb_ekf_health *h)
{
    plumb_ekf_q31_health(&e->ekf_q31, h);
}

#define WINDOW_HOOKS(v) .window = 1, .restart = v##_restart, .carry = v##_carry
#define ADALINE_HOOKS(v) \
    .train = v##_train, .view = v##_view_of, .rule = v##_rule, .wcheck = v##_wcheck

static const plumb_estimator_desc estimators[PLUMB_ESTIMATOR_COUNT] = {
    [PLUMB_ESTIMATOR_KF] = {.name = "kf", .begin = kf_begin, .end = no_end, .reset = kf_reset,
                            .step = kf_step, .cov_ok = kf_cov_ok},
    [PLUMB_ESTIMATOR_LSQ] = {.name = "lsq", .begin = lsq_begin, .end = lsq_end,
                             .reset = lsq_reset, .step = lsq_step, WINDOW_HOOKS(lsq)},
    [PLUMB_ESTIMATOR_ADALINE] = {.name = "adaline", .begin = adaline_begin, .end = adaline_end,
                                 .reset = adaline_reset, .step = adaline_step,
                                 WINDOW_HOOKS(adaline), ADALINE_HOOKS(adaline),
                                 .wlost = adaline_wlost},
    [PLUMB_ESTIMATOR_KF_Q31] = {.name = "kf-q31", .fixed = 1, .begin = kf_q31_begin,
                                .end = no_end, .reset = kf_q31_reset, .step = kf_q31_step,
                                .cov_ok = kf_q31_cov_ok},
    [PLUMB_ESTIMATOR_LSQ_Q31] = {.name = "lsq-q31", .fixed = 1, .begin = lsq_q31_begin,
                                 .end = lsq_q31_end, .reset = lsq_q31_reset,
                                 .step = lsq_q31_step, WINDOW_HOOKS(lsq_q31)},
    [PLUMB_ESTIMATOR_ADALINE_Q31] = {.name = "adaline-q31", .fixed = 1,
                                     .begin = adaline_q31_begin, .end = adaline_q31_end,
                                     .reset = adaline_q31_reset, .step = adaline_q31_step,
                                     WINDOW_HOOKS(adaline_q31), ADALINE_HOOKS(adaline_q31)},
    [PLUMB_ESTIMATOR_EKF] = {.name = "ekf", .begin = ekf_begin, .end = no_end,
                             .reset = ekf_reset, .step = ekf_step, .health = ekf_health,
                             .cov_ok = ekf_cov_ok_of},
    [PLUMB_ESTIMATOR_EKF_Q31] = {.name = "ekf-q31", .fixed = 1, .begin = ekf_q31_begin,
                                 .end = no_end, .reset = ekf_q31_reset, .step = ekf_q31_step,
                                 .health = ekf_q31_health, .cov_ok = ekf_q31_cov_ok},
};

/* The entry of a known id, NULL otherwise. */
static const plumb_estimator_desc *desc_of(plumb_estimator_id id)
{
    return (unsigned)id < (unsigned)PLUMB_ESTIMATOR_COUNT ? &estimators[id] : NULL;
}

MAIN_LOOP const char *plumb_estimator_name(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL ? d->name : NULL;
}

MAIN_LOOP int plumb_estimator_is_fixed(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL && d->fixed;
}

MAIN_LOOP int plumb_estimator_is_adaline(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL && d->train != NULL;
}

MAIN_LOOP int plumb_estimator_is_ekf(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL && d->health != NULL;
}

MAIN_LOOP int plumb_estimator_from_name(const char *name)
{
    if (name == NULL) { return -1; }
    for (int i = 0; i < PLUMB_ESTIMATOR_COUNT; i++) {
        if (strcmp(estimators[i].name, name) == 0) { return i; }
    }
    return -1;
}

/* ---- configuration ------------------------------------------------------- */

/* The one validation of a configuration before anything is built: the
 * node (SET_PARAM, SELECT_ESTIMATOR, LOAD_CONFIG, through
 * plumb_params_validate), the command line (plumb_app_init) and the
 * retune rule all come here first. What the sample path converts to
 * float32 must stay in float32's range (f32_range.h): S, alpha_0, lsb_rad,
 * its inverse, lsb_rad / 256 (the Q.8 unit) and the angle of the largest
 * 24-bit ADC code; every estimator's config (each *_config_validate also
 * checks the float32 range of what its filter holds), whichever runs. */
MAIN_LOOP plumb_status plumb_app_config_check(const plumb_app_config *cfg)
{
    if (cfg == NULL) { return PLUMB_ERR_NULL; }
    if (plumb_estimator_name(cfg->estimator) == NULL) { return PLUMB_ERR_ESTIMATOR; }
    if (!plumb_f32_finite(cfg->scale_mps2_per_rad) || !plumb_f32_finite(cfg->null_rad)) {
        return PLUMB_ERR_SCALE;
    }
    if (!plumb_f32_finite(cfg->lsb_rad) || !(cfg->lsb_rad > 0.0) ||
        !plumb_f32_finite(1.0 / cfg->lsb_rad) || !((float)(cfg->lsb_rad / 256.0) > 0.0f) ||
        !plumb_f32_finite(cfg->lsb_rad * 8388608.0)) {
        return PLUMB_ERR_LSB;
    }
    if (cfg->retune > 1u || cfg->step_restart > 1u) { return PLUMB_ERR_VALUE; }
    plumb_status st = plumb_kf_config_validate(&cfg->kf);
    if (st == PLUMB_OK) { st = plumb_adaline_config_validate(&cfg->adaline); }
    if (st == PLUMB_OK) { st = plumb_lsq_config_validate(&cfg->lsq); }
    if (st == PLUMB_OK) { st = plumb_ekf_config_validate(&cfg->ekf); }
    return st;
}

/* The model of a window estimator's design (ADALINE: its own config). */
MAIN_LOOP static const plumb_model_config *design_model(const plumb_app_config *c)
{
    return plumb_estimator_is_adaline(c->estimator) ? &c->adaline.model : &c->lsq.model;
}

/* The companion bits a configuration asks for (retune: stable only). */
MAIN_LOOP static uint8_t comp_bits(const plumb_app_config *c, uint8_t retune, uint8_t steps)
{
    const plumb_estimator_desc *d = desc_of(c->estimator);
    if (d == NULL || d->window == 0u) { return 0; }
    uint8_t b = 0;
    if (retune != 0u && design_model(c)->equilibrium == PLUMB_EQ_STABLE) { b |= PLUMB_APP_COMP_RETUNE; }
    if (steps != 0u) { b |= PLUMB_APP_COMP_STEPS; }
    return b;
}

MAIN_LOOP int plumb_app_config_companion(const plumb_app_config *cfg)
{
    const plumb_estimator_desc *d = cfg != NULL ? desc_of(cfg->estimator) : NULL;
    if (d == NULL || !d->window) { return 0; }
    return cfg->retune || cfg->step_restart || d->train != NULL;
}

MAIN_LOOP int plumb_app_config_fits(const plumb_app_config *cfg, uint32_t sysclk_hz,
                                    uint32_t rate_hz)
{
    if (cfg == NULL || desc_of(cfg->estimator) == NULL) { return 0; }
    const int adaline = plumb_estimator_is_adaline(cfg->estimator);
    const uint32_t k = adaline ? cfg->adaline.window : cfg->lsq.window;
    return plumb_cost_fits_with((plumb_cost_est)cfg->estimator, k, adaline,
                                plumb_app_config_companion(cfg), sysclk_hz, rate_hz);
}

MAIN_LOOP static void slot_conversions(plumb_app_slot *s, const plumb_app_config *cfg)
{
    s->id = cfg->estimator;
    s->scale = (float)cfg->scale_mps2_per_rad;
    s->null_rad = (float)cfg->null_rad;
    s->lsb_rad = (float)cfg->lsb_rad;
    s->inv_lsb = (float)(1.0 / cfg->lsb_rad);
    s->lsb_q8 = (float)(cfg->lsb_rad / 256.0);
    s->guard = (design_model(cfg)->equilibrium == PLUMB_EQ_UNSTABLE &&
                estimators[cfg->estimator].health == NULL)
                   ? 1u
                   : 0u;
    atomic_store_explicit(&s->parked, 0u, memory_order_relaxed);
    s->has_last = 0u;
}

static plumb_app_slot *active_slot(const plumb_app *app)
{
    return atomic_load_explicit(&((plumb_app *)app)->active, memory_order_acquire);
}

MAIN_LOOP static plumb_app_slot *shadow_slot(plumb_app *app)
{
    return active_slot(app) == &app->slot[0] ? &app->slot[1] : &app->slot[0];
}

/* The job under way is the app's own (a retune or a lost slot's rebuild,
 * plumb_app_poll): a command's configure_begin cancels it. */
MAIN_LOOP static int own_job(const plumb_app *app)
{
    return app->job_retune != 0u || app->job_recover != 0u;
}

MAIN_LOOP int plumb_app_busy(const plumb_app *app) { return app->job != 0u && !own_job(app); }

MAIN_LOOP plumb_status plumb_app_configure_begin(plumb_app *app, const plumb_app_config *cfg)
{
    if (app == NULL) { return PLUMB_ERR_NULL; }
    if (app->job != 0u && !own_job(app)) { return PLUMB_ERR_BUSY; }
    const plumb_status st = plumb_app_config_check(cfg); /* first: a refusal changes nothing */
    if (st != PLUMB_OK) { return st; }
    /* a retune or rebuild in progress is dropped: only the shadow has
     * changed (the new configuration replaces a lost slot as well) */
    app->job_cfg = *cfg;
    app->job = 1;
    app->job_retune = 0;
    app->job_recover = 0;
    return PLUMB_OK;
}

/* The same IEEE bits: a design is the same only bit for bit (-0 != +0). */
MAIN_LOOP static int same_bits(double a, double b)
{
    uint64_t x, y;
    (void)memcpy(&x, &a, sizeof x);
    (void)memcpy(&y, &b, sizeof y);
    return x == y;
}

/* The same model, member by member (a memcmp of the structures would
 * compare their padding too, which an assignment need not copy). */
MAIN_LOOP static int same_model(const plumb_model_config *a, const plumb_model_config *b)
{
    return same_bits(a->dt_s, b->dt_s) && same_bits(a->omega_rad_s, b->omega_rad_s) &&
           same_bits(a->xi_per_s, b->xi_per_s) && a->equilibrium == b->equilibrium &&
           same_bits(a->t0_s, b->t0_s);
}

/* Trained ADALINE weights: kept when the active ADALINE leaves, given back
 * to a new one of the same variant and design. */
MAIN_LOOP static int same_design(const plumb_app_weights *w, const plumb_app_config *c)
{
    return w->valid && w->id == c->estimator && w->cfg.window == c->adaline.window &&
           same_model(&w->cfg.model, &c->adaline.model) &&
           (!plumb_estimator_is_fixed(w->id) || w->lsb_rad == c->lsb_rad);
}

/* Copy an ADALINE's weights and design into w (the caller makes them stand
 * still: frozen, or the sample level masked). */
MAIN_LOOP static void copy_weights(plumb_app_weights *w, plumb_app_slot *s,
                                   const plumb_app_config *cfg)
{
    adaline_view v;
    estimators[s->id].view(&s->est, &v);
    w->valid = 1;
    w->id = s->id;
    w->cfg = cfg->adaline;
    w->lsb_rad = cfg->lsb_rad;
    if (v.shift != NULL) { (void)memcpy(w->shift, v.shift, sizeof w->shift); }
    else { (void)memset(w->shift, 0, sizeof w->shift); }
    (void)memcpy(&w->w, v.w, (size_t)3u * v.k * v.wsize);
}

MAIN_LOOP static void keep_weights(plumb_app *app, plumb_app_slot *old, const plumb_app_config *cfg)
{
    const plumb_estimator_desc *d = &estimators[old->id];
    if (d->view == NULL) { return; }
    if (atomic_load_explicit(&old->lost, memory_order_relaxed) != 0u) { return; } /* never kept */
    adaline_view v;
    d->view(&old->est, &v);
    if (*v.updates == 0u) { return; } /* never trained: nothing of its own */
    copy_weights(&app->weights, old, cfg);
}

/* Kept-apart weights that fail their variant's check (a float weight not
 * finite) are dropped: never given back, never a backup (main loop, on the
 * copy: the sample level need not be masked). */
MAIN_LOOP static void drop_bad_weights(plumb_app *app)
{
    plumb_app_weights *w = &app->weights;
    const plumb_estimator_desc *d = desc_of(w->id);
    if (w->valid != 0u && (d == NULL || d->wcheck == NULL || w->cfg.window > PLUMB_MAX_WINDOW ||
                           d->wcheck(w, w->cfg.window) != PLUMB_OK)) {
        w->valid = 0;
    }
}

MAIN_LOOP static void give_weights(plumb_app *app, plumb_app_slot *s, const plumb_app_config *cfg)
{
    const plumb_app_weights *w = &app->weights;
    const plumb_estimator_desc *d = &estimators[s->id];
    if (d->view == NULL || !same_design(w, cfg)) { return; }
    adaline_view v;
    d->view(&s->est, &v);
    if (v.shift != NULL && memcmp(w->shift, v.shift, sizeof w->shift) != 0) { return; }
    (void)memcpy(v.w, &w->w, (size_t)3u * v.k * v.wsize);
}

/* A new active slot: its training starts from nothing. */
MAIN_LOOP static void train_clear(plumb_app *app)
{
    app->train_state = PLUMB_APP_TRAIN_IDLE;
    app->train_backup = 0;
    app->train_updates0 = 0;
    app->train_teacher0 = app->cnt.teacher_missing;
    app->train_err[0] = 0.0f;
    app->train_err[1] = 0.0f;
    app->train_err[2] = 0.0f;
}

MAIN_LOOP int plumb_app_configure_step(plumb_app *app, uint32_t budget)
{
    if (app->job == 0u) { return (int)PLUMB_OK; }
    plumb_app_slot *sh = shadow_slot(app);
    const plumb_app_config *cfg = &app->job_cfg;
    const plumb_estimator_desc *e = &estimators[cfg->estimator];
    if (app->job == 1u) {
        int design = 0;
        plumb_status st = e->begin(sh, cfg, &app->designer, app->work.scratch, &design);
        if (st != PLUMB_OK) {
            app->job = 0;
            return (int)st;
        }
        app->job = design != 0 ? 2 : 3;
        if (design != 0) { return PLUMB_PENDING; } /* begin may have cost a little: step next time */
    }
    if (app->job == 2u) {
        const int rc = plumb_lsq_designer_step(&app->designer, budget);
        if (rc == PLUMB_PENDING) { return rc; }
        if (rc != (int)PLUMB_OK) {
            app->job = 0;
            return rc;
        }
        app->job = 3;
        return PLUMB_PENDING; /* finish in the next pass */
    }
    /* job 3: finish and swap. The outgoing ADALINE's weights are kept first
     * (with the sample level masked: it may be training them), so that a
     * redesign to the same variant and design gets its own trained weights.
     * A window estimator gets a new companion, built here (the designer's
     * scratch is free now) and copied in at the swap; a retune instead
     * continues the old slot's window and phase, and the companion runs on. */
    const bool retune = app->job_retune != 0u, recover = app->job_recover != 0u;
    e->end(sh, cfg);
    slot_conversions(sh, cfg);
    sh->comp = comp_bits(cfg, cfg->retune, cfg->step_restart);
    atomic_store_explicit(&sh->lost, 0u, memory_order_relaxed);
    const bool fresh = !retune && e->window != 0u;
    if (fresh) { (void)plumb_ekf_f32_init(&app->work.comp_next, &cfg->ekf); } /* cfg checked */
    plumb_app_slot *old = active_slot(app);
    hal_isr_lock();
    keep_weights(app, old, &app->cfg);
    hal_isr_unlock();
    drop_bad_weights(app);
    if (!recover) { give_weights(app, sh, cfg); } /* a rebuild: the design's weights, untrained */
    hal_isr_lock();
    if (retune) { e->carry(&sh->est, &old->est); }
    else if (fresh) { app->comp = app->work.comp_next; }
    else { /* a kf or an ekf: no companion */ }
    atomic_store_explicit(&app->active, sh, memory_order_release);
    hal_isr_unlock();
    app->cfg = *cfg;
    train_clear(app);
    app->rt_armed = 0;
    if (retune) {
        app->cnt.retunes++;
        app->rt_last = app->cnt.processed;
        app->rt_held = 1;
    } else {
        app->rt_held = 0;
    }
    app->job = 0;
    app->job_retune = 0;
    app->job_recover = 0;
    return (int)PLUMB_OK;
}

MAIN_LOOP plumb_status plumb_app_configure(plumb_app *app, const plumb_app_config *cfg)
{
    plumb_status st = plumb_app_configure_begin(app, cfg);
    if (st != PLUMB_OK) { return st; }
    int rc;
    do {
        rc = plumb_app_configure_step(app, UINT32_MAX);
    } while (rc == PLUMB_PENDING);
    return (plumb_status)rc;
}

MAIN_LOOP plumb_status plumb_app_init(plumb_app *app, const plumb_app_config *cfg)
{
    if (app == NULL) { return PLUMB_ERR_NULL; }
    app->job = 0;
    app->job_retune = 0;
    app->job_recover = 0;
    app->weights.valid = 0;
    (void)memset(&app->comp, 0, sizeof app->comp);
    app->rt_armed = 0;
    app->rt_held = 0;
    app->rt_armed_at = 0;
    app->rt_last = 0;
    /* slot 1 stands as the (empty) active slot until the first swap, so
     * slot 0 is built first; it is no ADALINE, so nothing is kept from it */
    app->slot[1].id = PLUMB_ESTIMATOR_KF;
    app->slot[1].comp = 0;
    atomic_store(&app->slot[1].lost, 0u);
    atomic_store(&app->active, &app->slot[1]);
    atomic_store(&app->target_head, 0u);
    atomic_store(&app->target_tail, 0u);
    plumb_spsc_init(&app->queue);
    app->cnt = (plumb_app_counters){0};
    app->sensor = (plumb_app_sensor){0};
    train_clear(app);
    const plumb_status st = plumb_app_configure(app, cfg);
    if (st != PLUMB_OK) { atomic_store(&app->active, (plumb_app_slot *)NULL); }
    return st;
}

MAIN_LOOP void plumb_app_set_scale(plumb_app *app, double scale_mps2_per_rad, double null_rad)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL) { return; }
    hal_isr_lock();
    s->scale = (float)scale_mps2_per_rad;
    s->null_rad = (float)null_rad;
    hal_isr_unlock();
    app->cfg.scale_mps2_per_rad = scale_mps2_per_rad;
    app->cfg.null_rad = null_rad;
}

/* Live fields into a configuration (the running one or a retune job's). */
MAIN_LOOP static void live_fields(plumb_app_config *d, const plumb_app_config *c)
{
    d->scale_mps2_per_rad = c->scale_mps2_per_rad;
    d->null_rad = c->null_rad;
    d->adaline.tol = c->adaline.tol;
    d->adaline.hold = c->adaline.hold;
    d->retune = c->retune;
    d->step_restart = c->step_restart;
}

MAIN_LOOP plumb_status plumb_app_set_live(plumb_app *app, const plumb_app_config *cfg)
{
    if (app == NULL || cfg == NULL) { return PLUMB_ERR_NULL; }
    plumb_status st = plumb_app_config_check(cfg);
    if (st != PLUMB_OK) { return st; }
    plumb_app_slot *s = active_slot(app);
    if (s == NULL || cfg->estimator != app->cfg.estimator) { return PLUMB_ERR_ESTIMATOR; }
    const plumb_estimator_desc *e = &estimators[s->id];
    if (e->rule != NULL && (st = e->rule(&s->est, &cfg->adaline, app->cfg.lsb_rad, 0)) != PLUMB_OK) {
        return st;
    }
    const uint8_t bits = comp_bits(&app->cfg, cfg->retune, cfg->step_restart);
    hal_isr_lock();
    s->scale = (float)cfg->scale_mps2_per_rad;
    s->null_rad = (float)cfg->null_rad;
    if (e->rule != NULL) { (void)e->rule(&s->est, &cfg->adaline, app->cfg.lsb_rad, 1); }
    const uint8_t was = s->comp;
    s->comp = (uint8_t)((was & PLUMB_APP_COMP_TEACHER) | bits);
    if (was == 0u && s->comp != 0u) { plumb_ekf_f32_reset(&app->comp); } /* starts now */
    hal_isr_unlock();
    live_fields(&app->cfg, cfg);
    if (app->job != 0u && own_job(app)) { live_fields(&app->job_cfg, cfg); }
    if (!(bits & PLUMB_APP_COMP_RETUNE)) { app->rt_armed = 0; }
    return PLUMB_OK;
}

MAIN_LOOP void plumb_app_reset(plumb_app *app)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL) { return; }
    hal_isr_lock();
    estimators[s->id].reset(&s->est);
    if (estimators[s->id].window != 0u) { plumb_ekf_f32_reset(&app->comp); } /* the same sample 0 */
    hal_isr_unlock();
}

MAIN_LOOP int plumb_app_ekf_health(const plumb_app *app, plumb_ekf_health *h)
{
    const plumb_app_slot *s = active_slot(app);
    if (s == NULL || estimators[s->id].health == NULL) { return -1; }
    hal_isr_lock(); /* a consistent copy: the sample path writes these every sample */
    estimators[s->id].health(&s->est, h);
    hal_isr_unlock();
    return 0;
}

MAIN_LOOP void plumb_app_range(const plumb_app *app, uint32_t *exits, uint8_t *parked)
{
    plumb_ekf_health h;
    if (plumb_app_ekf_health(app, &h) == 0) {
        *exits = h.range_exits;
        *parked = h.parked;
        return;
    }
    const plumb_app_slot *s = active_slot(app);
    *exits = atomic_load_explicit(&app->cnt.range_exits, memory_order_relaxed);
    *parked = (s != NULL && atomic_load_explicit(&s->parked, memory_order_relaxed) != 0u) ? 1u : 0u;
}

MAIN_LOOP int plumb_app_companion_health(const plumb_app *app, plumb_ekf_health *h)
{
    const plumb_app_slot *s = active_slot(app);
    if (s == NULL) { return -1; }
    hal_isr_lock(); /* comp too: the sample path clears its teacher bit */
    const bool running = s->comp != 0u;
    if (running) { plumb_ekf_f32_health(&app->comp, h); }
    hal_isr_unlock();
    return running ? 0 : -1;
}

/* ---- retuning: the window estimator follows the companion's w ----------- */

/* One period of w in samples (at least 1). */
MAIN_LOOP static uint32_t period_samples(const plumb_model_config *m)
{
    const double p = floor(TWO_PI / (m->omega_rad_s * m->dt_s) + 0.5);
    const uint32_t pmax = UINT32_MAX / (2u * PLUMB_APP_RETUNE_PERIODS);
    return p >= 1.0 && p <= (double)pmax ? (uint32_t)p : 1u;
}

/* Start a retune job when the rule says so: 1 when started. */
MAIN_LOOP static int retune_check(plumb_app *app)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL || plumb_app_training(app)) {
        app->rt_armed = 0;
        return 0;
    }
    plumb_ekf_health h;
    hal_isr_lock(); /* comp too: the sample path clears its teacher bit */
    const bool retune = (s->comp & PLUMB_APP_COMP_RETUNE) != 0u;
    if (retune) { plumb_ekf_f32_health(&app->comp, &h); }
    hal_isr_unlock();
    if (!retune) {
        app->rt_armed = 0;
        return 0;
    }
    const plumb_model_config *m = design_model(&app->cfg);
    const double wd = m->omega_rad_s, tol = PLUMB_APP_RETUNE_TOL * wd;
    const double dev = fabs((double)h.w - wd);
    const uint32_t now = app->cnt.processed, period = period_samples(m);
    if (!h.acquired || !((double)h.sd_w <= PLUMB_APP_RETUNE_SD_FRAC * tol) || !isfinite(dev)) {
        app->rt_armed = 0;
        return 0;
    }
    if (!app->rt_armed) {
        if (dev > tol) {
            app->rt_armed = 1;
            app->rt_armed_at = now;
        }
        return 0;
    }
    if (dev < 0.5 * tol) { /* hysteresis: back well inside */
        app->rt_armed = 0;
        return 0;
    }
    if (now - app->rt_armed_at < period) { return 0; }
    if (app->rt_held && now - app->rt_last < PLUMB_APP_RETUNE_PERIODS * period) { return 0; }
    app->job_cfg = app->cfg;
    app->job_cfg.lsq.model.omega_rad_s = (double)h.w;
    app->job_cfg.adaline.model.omega_rad_s = (double)h.w;
    if (plumb_app_config_check(&app->job_cfg) != PLUMB_OK) {
        app->rt_last = now; /* e.g. beyond Nyquist: not again for a while */
        app->rt_held = 1;
        app->rt_armed = 0;
        return 0;
    }
    app->job = 1;
    app->job_retune = 1;
    return 1;
}

/* 1 while the active slot is lost (its ADALINE weights not finite) or
 * its rebuild runs. */
MAIN_LOOP static int recovering(const plumb_app *app)
{
    const plumb_app_slot *s = active_slot(app);
    return app->job_recover != 0u ||
           (s != NULL && atomic_load_explicit(&s->lost, memory_order_relaxed) != 0u);
}

MAIN_LOOP int plumb_app_poll(plumb_app *app, uint32_t budget)
{
    if (app == NULL) { return (int)PLUMB_ERR_NULL; }
    if (app->job != 0u) {
        if (!own_job(app)) { return (int)PLUMB_OK; } /* the caller's job */
        const int rc = plumb_app_configure_step(app, budget);
        if (rc != PLUMB_PENDING && rc != (int)PLUMB_OK) { /* nothing changed */
            if (app->job_retune != 0u) { /* hold off */
                app->rt_last = app->cnt.processed;
                app->rt_held = 1;
                app->rt_armed = 0;
            }
            app->job_retune = 0;
            app->job_recover = 0; /* a rebuild is begun again by the next call */
        }
        return rc;
    }
    if (recovering(app) != 0) {
        /* a lost slot: the same configuration built again (the design's
         * weights, untrained) and swapped in, as a command's job */
        app->job_cfg = app->cfg;
        app->job = 1;
        app->job_retune = 0;
        app->job_recover = 1;
        return PLUMB_PENDING;
    }
    return retune_check(app) ? PLUMB_PENDING : (int)PLUMB_OK;
}

/* ---- training and weights (ADALINE) -------------------------------------- */

/* The active slot when it is an ADALINE, else NULL. */
MAIN_LOOP static plumb_app_slot *adaline_slot(const plumb_app *app)
{
    plumb_app_slot *s = active_slot(app);
    return s != NULL && estimators[s->id].view != NULL ? s : NULL;
}

MAIN_LOOP plumb_status plumb_app_train_start(plumb_app *app, int mode)
{
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL) { return PLUMB_ERR_ESTIMATOR; }
    if (mode != 0 && mode != 1) { return PLUMB_ERR_VALUE; }
    /* a reconfiguration under way (or a lost slot's rebuild) would end the
     * training at its swap */
    if ((app->job != 0u && app->job_retune == 0u) || recovering(app) != 0) { return PLUMB_ERR_BUSY; }
    if (app->job != 0u) { /* a retune: dropped (none starts while training) */
        app->job = 0;
        app->job_retune = 0;
    }
    const plumb_estimator_desc *e = &estimators[s->id];
    adaline_view v;
    e->view(&s->est, &v);
    hal_isr_lock();
    e->train(&s->est, 0); /* frozen: the weights stand still for the backup */
    hal_isr_unlock();
    copy_weights(&app->weights, s, &app->cfg);
    drop_bad_weights(app);
    hal_isr_lock();
    if (mode == 1) {
        if (s->comp == 0u) { plumb_ekf_f32_reset(&app->comp); } /* the companion starts now */
        s->comp |= PLUMB_APP_COMP_TEACHER;
    } else {
        s->comp &= (uint8_t)~PLUMB_APP_COMP_TEACHER;
    }
    e->train(&s->est, 1);
    app->train_updates0 = *v.updates;
    app->train_teacher0 = app->cnt.teacher_missing;
    app->train_err[0] = 0.0f;
    app->train_err[1] = 0.0f;
    app->train_err[2] = 0.0f;
    hal_isr_unlock();
    app->train_state = PLUMB_APP_TRAIN_RUNNING;
    app->train_backup = 1;
    return PLUMB_OK;
}

MAIN_LOOP plumb_status plumb_app_train_stop(plumb_app *app)
{
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL) { return PLUMB_ERR_ESTIMATOR; }
    const plumb_estimator_desc *e = &estimators[s->id];
    adaline_view v;
    e->view(&s->est, &v);
    hal_isr_lock();
    e->train(&s->est, 0);
    s->comp &= (uint8_t)~PLUMB_APP_COMP_TEACHER;
    const bool trained = *v.trained != 0u;
    hal_isr_unlock();
    if (app->train_state == PLUMB_APP_TRAIN_RUNNING) {
        app->train_state = trained ? PLUMB_APP_TRAIN_RULE : PLUMB_APP_TRAIN_STOPPED;
    }
    return PLUMB_OK;
}

MAIN_LOOP plumb_status plumb_app_train_abort(plumb_app *app)
{
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL) { return PLUMB_ERR_ESTIMATOR; }
    const plumb_app_weights *w = &app->weights;
    if (recovering(app) != 0) { return PLUMB_ERR_BUSY; }
    if (!app->train_backup || !same_design(w, &app->cfg)) { return PLUMB_ERR_VALUE; }
    const plumb_estimator_desc *e = &estimators[s->id];
    adaline_view v;
    e->view(&s->est, &v);
    hal_isr_lock(); /* the sample path reads the weights every sample */
    e->train(&s->est, 0);
    s->comp &= (uint8_t)~PLUMB_APP_COMP_TEACHER;
    (void)memcpy(v.w, &w->w, (size_t)3u * v.k * v.wsize);
    *v.trained = 0;
    *v.within = 0;
    hal_isr_unlock();
    app->train_state = PLUMB_APP_TRAIN_ABORTED;
    return PLUMB_OK;
}

MAIN_LOOP plumb_status plumb_app_train(plumb_app *app, int start)
{
    return start ? plumb_app_train_start(app, 0) : plumb_app_train_stop(app);
}

MAIN_LOOP int plumb_app_training(const plumb_app *app)
{
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL) { return 0; }
    adaline_view v;
    estimators[s->id].view(&s->est, &v);
    hal_isr_lock(); /* the stopping rule freezes it in the sample path */
    const bool training = *v.mode == PLUMB_ADALINE_TRAINING;
    hal_isr_unlock();
    return training ? 1 : 0;
}

MAIN_LOOP int plumb_app_adaline_info(const plumb_app *app, uint32_t *updates, int *trained)
{
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL) { return -1; }
    adaline_view v;
    estimators[s->id].view(&s->est, &v);
    hal_isr_lock(); /* the two fields from one sample */
    *updates = *v.updates;
    *trained = *v.trained != 0u;
    hal_isr_unlock();
    return 0;
}

MAIN_LOOP int plumb_app_train_progress_get(const plumb_app *app, plumb_app_train_progress *p)
{
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL || p == NULL) { return -1; }
    adaline_view v;
    estimators[s->id].view(&s->est, &v);
    hal_isr_lock(); /* one sample's figures */
    p->updates = *v.updates - app->train_updates0;
    p->within = *v.within;
    p->teacher_missing = app->cnt.teacher_missing - app->train_teacher0;
    (void)memcpy(p->err, app->train_err, sizeof p->err);
    const bool trained = *v.trained != 0u, training = *v.mode == PLUMB_ADALINE_TRAINING;
    hal_isr_unlock();
    p->tol = (float)app->cfg.adaline.tol;
    p->hold = app->cfg.adaline.hold;
    uint8_t st = app->train_state;
    if (st == PLUMB_APP_TRAIN_RUNNING && !training) {
        st = trained ? PLUMB_APP_TRAIN_RULE : PLUMB_APP_TRAIN_STOPPED;
    }
    p->state = st;
    return 0;
}

MAIN_LOOP int plumb_app_weights_get(const plumb_app *app, plumb_app_weights *w)
{
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL || w == NULL || recovering(app) != 0) { return -1; } /* lost: never saved */
    /* only the main loop starts training: frozen now means frozen throughout */
    const int training = plumb_app_training(app);
    if (training != 0) { hal_isr_lock(); }
    copy_weights(w, s, &app->cfg);
    if (training != 0) { hal_isr_unlock(); }
    return 0;
}

MAIN_LOOP plumb_status plumb_app_weights_set(plumb_app *app, const plumb_app_weights *w)
{
    if (app == NULL || w == NULL) { return PLUMB_ERR_NULL; }
    plumb_app_slot *s = adaline_slot(app);
    if (s == NULL) { return PLUMB_ERR_ESTIMATOR; }
    if (recovering(app) != 0) { return PLUMB_ERR_BUSY; } /* the rebuild would replace them */
    const plumb_app_config *c = &app->cfg;
    const plumb_model_config *a = &w->cfg.model, *b = &c->adaline.model;
    if (w->id != s->id) { return PLUMB_ERR_VALUE; }
    if (w->cfg.window != c->adaline.window) { return PLUMB_ERR_SIZE; }
    if (a->dt_s != b->dt_s || a->omega_rad_s != b->omega_rad_s || a->xi_per_s != b->xi_per_s ||
        a->equilibrium != b->equilibrium) {
        return PLUMB_ERR_VALUE;
    }
    const plumb_estimator_desc *e = &estimators[s->id];
    adaline_view v;
    e->view(&s->est, &v);
    if (v.shift != NULL &&
        (w->lsb_rad != c->lsb_rad || memcmp(w->shift, v.shift, sizeof w->shift) != 0)) {
        return PLUMB_ERR_VALUE;
    }
    const plumb_status st = e->wcheck(w, v.k);
    if (st != PLUMB_OK) { return st; }
    const size_t n = (size_t)3u * v.k * v.wsize;
    hal_isr_lock(); /* the sample path reads (and may train) the weights */
    (void)memcpy(v.w, &w->w, n);
    hal_isr_unlock();
    plumb_app_weights *k = &app->weights;
    if (k != w) {
        k->id = s->id;
        k->cfg = c->adaline;
        k->lsb_rad = c->lsb_rad;
        (void)memcpy(k->shift, w->shift, sizeof k->shift);
        (void)memcpy(&k->w, &w->w, n);
    }
    k->valid = 1;
    return PLUMB_OK;
}

/* ---- counters: one writer each, C11 atomics (app.h) --------------------- */

/* The writer's increment: a relaxed load and store, no read-modify-write
 * (LDR, ADD, STR on a Cortex-M4: no exclusive access, no barrier, no
 * wait); readers load the counter atomically. */
static inline void cnt_inc(_Atomic uint32_t *c)
{
    atomic_store_explicit(c, atomic_load_explicit(c, memory_order_relaxed) + 1u,
                          memory_order_relaxed);
}

/* ---- training targets: a single-producer single-consumer ring ----------- */

MAIN_LOOP int plumb_app_set_target(plumb_app *app, const float target[3], uint32_t seq)
{
    const uint32_t h = atomic_load_explicit(&app->target_head, memory_order_relaxed);
    const uint32_t t = atomic_load_explicit(&app->target_tail, memory_order_acquire);
    if (h - t >= PLUMB_TARGET_RING) { return -1; }
    plumb_app_target *slot = &app->target[h % PLUMB_TARGET_RING];
    slot->seq = seq;
    slot->t[0] = target[0];
    slot->t[1] = target[1];
    slot->t[2] = target[2];
    atomic_store_explicit(&app->target_head, h + 1u, memory_order_release);
    return 0;
}

/* The target for sample `seq` (16-bit compare) copied to out: 1, or 0 when
 * none; targets for earlier samples are dropped (counted). */
static int take_target(plumb_app *app, uint32_t seq, float out[3])
{
    uint32_t t = atomic_load_explicit(&app->target_tail, memory_order_relaxed);
    const uint32_t h = atomic_load_explicit(&app->target_head, memory_order_acquire);
    const uint32_t ring2 = 2u * PLUMB_TARGET_RING;
    const int16_t ahead = (int16_t)ring2; /* nearer: for a later sample */
    int found = 0;
    while (t != h) {
        const plumb_app_target *x = &app->target[t % PLUMB_TARGET_RING];
        const int16_t d = (int16_t)(uint16_t)((uint16_t)x->seq - (uint16_t)seq);
        if (d > 0 && d <= ahead) { break; } /* for a later sample: leave it */
        if (d > 0) { /* far ahead (the sender's numbering restarted): it would block the ring */
            cnt_inc(&app->cnt.targets_dropped);
            t++;
            continue;
        }
        if (d == 0) {
            out[0] = x->t[0];
            out[1] = x->t[1];
            out[2] = x->t[2];
            found = 1;
            cnt_inc(&app->cnt.targets_used);
        } else {
            cnt_inc(&app->cnt.targets_dropped);
        }
        t++;
        if (found != 0) { break; }
    }
    atomic_store_explicit(&app->target_tail, t, memory_order_release);
    return found;
}

/* ---- the sample path ----------------------------------------------------- */

static int est_finite(const plumb_estimate *e)
{
    return isfinite(e->alpha_r) && isfinite(e->alpha_c) && isfinite(e->alpha_s) &&
           isfinite(e->innovation) && isfinite(e->innov_var);
}

/* The companion ekf's sample, before the active estimator's: its step
 * alarm restarts the window, its local u, v become the teacher's targets
 * (referenced by the ADALINE's own phase). A broken covariance resets it
 * (cov_resets): neither an alarm nor a teacher from that sample. Returns
 * the target to train on. */
static const float *companion_step(plumb_app *app, plumb_app_slot *s,
                                   const plumb_estimator_desc *e, float angle, const float *tp,
                                   float tgt[3])
{
    plumb_estimate c;
    plumb_ekf_f32_step(&app->comp, angle, &c);
    if (ekf_cov_ok(&app->comp.c) == 0) {
        plumb_ekf_f32_reset(&app->comp);
        cnt_inc(&app->cnt.cov_resets);
        c.flags = 0u;
    }
    if ((s->comp & PLUMB_APP_COMP_STEPS) && (c.flags & PLUMB_EST_STEP)) {
        e->restart(&s->est);
        cnt_inc(&app->cnt.step_restarts);
    }
    if ((s->comp & PLUMB_APP_COMP_TEACHER) && tp != NULL) {
        if (!(c.flags & PLUMB_EST_VALID)) { /* no teacher yet: not trained */
            cnt_inc(&app->cnt.teacher_missing);
            return NULL;
        }
        adaline_view v;
        e->view(&s->est, &v);
        plumb_osc_ref_to_abs(v.ref, app->comp.u, app->comp.v, &tgt[1], &tgt[2]);
    }
    return tp;
}

/* ---- faults (app.h, docs/faults.md) -------------------------------------- */

MAIN_LOOP int plumb_app_sensor_fault(const plumb_app *app)
{
    return atomic_load_explicit(&app->sensor.fault, memory_order_relaxed) != 0u ? 1 : 0;
}

/* The sensor checks of one sample: NULL when it is good, else the counter
 * of the reason it is rejected. An ADC code at the rails (the converter
 * clipped: the 24-bit limits the fixed-point estimators saturate to, and
 * beyond), the PLUMB_SENSOR_STUCK_N-th sample of a run of one code and
 * every further one, an angle in rad that is not finite (a code within the
 * rails always scales to a finite angle: plumb_app_config_check bounds
 * 2^23 lsb_rad). A sample in rad has no code: it ends a run. The common
 * case, a code unlike the last one within the rails, is a compare, two
 * stores and a range test. */
static _Atomic uint32_t *sensor_check(plumb_app *app, const hal_sample *in, float angle)
{
    plumb_app_sensor *z = &app->sensor;
    if (in->is_code == 0u) {
        z->same = 0u;
        return isfinite(angle) ? NULL : &app->cnt.rejected_nonfinite;
    }
    const int32_t c = in->code;
    if (c != z->last || z->same == 0u) {
        z->last = c;
        z->same = 1u;
    } else if (z->same < PLUMB_SENSOR_STUCK_N) {
        z->same++;
    } else {
        /* saturated: the run goes on, stuck */
    }
    /* c <= PLUMB_CODE_MIN or c >= PLUMB_CODE_MAX, as one unsigned range
     * test: u = c + 2^23 is 0 .. 2^24 - 1 for a 24-bit code */
    const uint32_t u = (uint32_t)c - (uint32_t)PLUMB_CODE_MIN;
    if (u - 1u >= (uint32_t)PLUMB_CODE_MAX - (uint32_t)PLUMB_CODE_MIN - 1u) {
        return &app->cnt.rejected_rails;
    }
    return z->same >= PLUMB_SENSOR_STUCK_N ? &app->cnt.rejected_stuck : NULL;
}

/* sensor_state's result besides the record's flags: this sample gets no
 * estimate (rejected, or the slot is lost); never in a record. */
#define NO_ESTIMATE 0x80000000u

/* The rare part of the sample path, while `slow` is set: a rejected sample
 * (counted, the fault raised at PLUMB_SENSOR_FAULT_N in a row), the first
 * good sample after rejected ones (the estimator and the companion
 * restart: their fixed-dt models lost samples), the fault cleared after
 * PLUMB_SENSOR_CLEAR_N good ones in a row, a lost slot (no estimate until
 * the main loop swaps in its rebuild). Returns the record's flags
 * (PLUMB_EST_REJECTED, PLUMB_EST_SENSOR_FAULT) and NO_ESTIMATE; `slow`
 * stays set while any of these may still need it. */
static uint32_t sensor_state(plumb_app *app, plumb_app_slot *s, const plumb_estimator_desc *e,
                             _Atomic uint32_t *why)
{
    plumb_app_sensor *z = &app->sensor;
    uint32_t fault = atomic_load_explicit(&z->fault, memory_order_relaxed);
    const uint32_t lost = atomic_load_explicit(&s->lost, memory_order_relaxed);
    uint32_t flags = 0u;
    if (why != NULL) {
        cnt_inc(why);
        z->good = 0u;
        if (z->bad < UINT32_MAX) { z->bad++; }
        if (z->bad >= PLUMB_SENSOR_FAULT_N && fault == 0u) {
            fault = 1u;
            atomic_store_explicit(&z->fault, 1u, memory_order_relaxed);
            cnt_inc(&app->cnt.sensor_faults);
        }
        flags = PLUMB_EST_REJECTED | NO_ESTIMATE;
    } else {
        if (z->bad != 0u) {
            z->bad = 0u;
            e->reset(&s->est);
            if (s->comp != 0u) { plumb_ekf_f32_reset(&app->comp); }
        }
        if (fault != 0u) {
            z->good++;
            if (z->good >= PLUMB_SENSOR_CLEAR_N) {
                z->good = 0u;
                fault = 0u;
                atomic_store_explicit(&z->fault, 0u, memory_order_relaxed);
            }
        }
    }
    if (lost != 0u) { flags |= NO_ESTIMATE; }
    if (fault != 0u) { flags |= PLUMB_EST_SENSOR_FAULT; }
    z->slow = z->bad | fault | lost; /* non-zero: the next sample comes here too */
    return flags;
}

/* No estimate for this sample (rejected, or the slot lost): NaN, not valid. */
static void no_estimate(plumb_record *r, uint32_t flags)
{
    r->est.alpha_r = NAN;
    r->est.alpha_c = NAN;
    r->est.alpha_s = NAN;
    r->est.innovation = NAN;
    r->est.innov_var = NAN;
    r->est.flags = flags;
    r->accel_mps2 = NAN;
}

/* The range guard (s->guard: the unstable equilibrium, an estimator with
 * no range check of its own): the angle beyond PLUMB_LINEAR_RANGE_RAD of
 * the last valid alpha_r has left the linear model's interval. Then the
 * estimator is parked, not stepped, its last valid record shown with
 * RANGE alone, until an angle is back within the interval; that sample
 * restarts it (the ekf does the same inside, ekf.h "Range"). Returns 1
 * when *r is the held record. */
static int range_guard(plumb_app *app, plumb_app_slot *s, const plumb_estimator_desc *e,
                       float angle, plumb_record *r)
{
    if (s->has_last == 0u) { return 0; } /* no valid estimate yet: nothing to judge by */
    const float d = angle - s->last.est.alpha_r;
    const float ad = d < 0.0f ? -d : d;
    const bool inside = ad <= (float)PLUMB_LINEAR_RANGE_RAD; /* false for a NaN */
    const uint8_t parked = atomic_load_explicit(&s->parked, memory_order_relaxed);
    if (inside) {
        if (parked != 0u) { /* back: a new run from this sample */
            atomic_store_explicit(&s->parked, 0u, memory_order_relaxed);
            s->has_last = 0u;
            e->reset(&s->est);
        }
        return 0;
    }
    if (parked == 0u) {
        atomic_store_explicit(&s->parked, 1u, memory_order_relaxed);
        cnt_inc(&app->cnt.range_exits);
    }
    r->est = s->last.est;
    r->est.innovation = d;
    r->est.flags = PLUMB_EST_RANGE;
    r->fx[0] = s->last.fx[0];
    r->fx[1] = s->last.fx[1];
    r->fx[2] = s->last.fx[2];
    r->accel_mps2 = s->last.accel_mps2;
    return 1;
}

/* A good sample through the companion and the active estimator into *r;
 * after the step the covariance check (Kalman filters: a broken one resets
 * the filter) and the non-finite check (never published valid; a float
 * ADALINE whose weights are themselves not finite is lost). */
static void estimate(plumb_app *app, plumb_app_slot *s, const plumb_estimator_desc *e,
                     const hal_sample *in, float angle, plumb_record *r)
{
    float tgt[3];
    const float *tp = take_target(app, in->seq, tgt) ? tgt : NULL;
    const int32_t code = in->is_code ? in->code : quantise(in->angle_rad, s->inv_lsb, INT32_MIN, INT32_MAX);
    if (s->comp != 0u) { tp = companion_step(app, s, e, angle, tp, tgt); }
    if (s->guard != 0u && range_guard(app, s, e, angle, r) != 0) { return; }
    e->step(s, &s->est, code, angle, tp, r);
    if (e->cov_ok != NULL && e->cov_ok(&s->est) == 0) {
        r->est.flags &= ~(uint32_t)PLUMB_EST_VALID;
        e->reset(&s->est);
        cnt_inc(&app->cnt.cov_resets);
    }
    if (tp != NULL && (r->est.flags & PLUMB_EST_TRAINING) && (r->est.flags & PLUMB_EST_VALID)) {
        app->train_err[0] = tp[0] - r->est.alpha_r; /* a trained sample: its error */
        app->train_err[1] = tp[1] - r->est.alpha_c;
        app->train_err[2] = tp[2] - r->est.alpha_s;
    }
    if ((s->comp & PLUMB_APP_COMP_TEACHER) && !(r->est.flags & PLUMB_EST_TRAINING)) {
        s->comp &= (uint8_t)~PLUMB_APP_COMP_TEACHER;
    } /* the rule stopped it: no more teacher */
    r->accel_mps2 = s->scale * (r->est.alpha_r - s->null_rad);
    if (!est_finite(&r->est)) {
        /* never published as valid: restart the estimator, count it */
        r->est.flags &= ~(uint32_t)PLUMB_EST_VALID;
        e->reset(&s->est);
        cnt_inc(&app->cnt.nonfinite);
        if (e->wlost != NULL && e->wlost(&s->est) != 0) {
            /* the weights themselves: every later output would be NaN.
             * Frozen, no estimate until plumb_app_poll has rebuilt the
             * design (they are never kept nor saved) */
            e->train(&s->est, 0);
            atomic_store_explicit(&s->lost, 1u, memory_order_relaxed);
            app->sensor.slow = 1u; /* the next samples look at `lost` */
            cnt_inc(&app->cnt.weights_resets);
        }
    } else if (!isfinite(r->accel_mps2)) {
        /* the estimate is sound, only S (alpha_r - alpha_0) overflows float32
         * (a huge scale or null): not valid, counted; nothing to restart
         * (a reset on every sample would never let it become valid) */
        r->est.flags &= ~(uint32_t)PLUMB_EST_VALID;
        cnt_inc(&app->cnt.nonfinite);
    } else {
        /* finite: published as the estimator flagged it */
    }
    if (s->guard != 0u && (r->est.flags & PLUMB_EST_VALID) != 0u) {
        s->last = *r;
        s->has_last = 1u;
    }
}

void plumb_app_process(plumb_app *app, const hal_sample *in)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL) { return; }
    const plumb_estimator_desc *e = &estimators[s->id];
    const float angle = in->is_code ? (float)in->code * s->lsb_rad : in->angle_rad;
    plumb_record r;
    r.seq = in->seq;
    r.estimator = (uint8_t)s->id;
    r.angle = angle;
    r.fx[0] = 0;
    r.fx[1] = 0;
    r.fx[2] = 0;
    _Atomic uint32_t *const why = sensor_check(app, in, angle);
    uint32_t flags = 0u;
    if (why != NULL || app->sensor.slow != 0u) { flags = sensor_state(app, s, e, why); }
    if ((flags & NO_ESTIMATE) != 0u) {
        no_estimate(&r, flags & ~NO_ESTIMATE); /* its target, if any, is dropped by the next sample */
    } else {
        estimate(app, s, e, in, angle, &r);
        if (flags != 0u) { r.est.flags |= flags; }
    }
    cnt_inc(&app->cnt.processed);
    if (plumb_spsc_push(&app->queue, &r) != 0) { cnt_inc(&app->cnt.queue_full); }
}

void plumb_app_sample_handler(void *ctx, const hal_sample *s) { plumb_app_process(ctx, s); }

MAIN_LOOP int plumb_app_pop(plumb_app *app, plumb_record *r) { return plumb_spsc_pop(&app->queue, r); }
