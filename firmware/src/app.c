#include "plumb/app.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

/* ---- the estimator table: each estimator registered once -------------- */

/*
 * One entry per estimator: everything in this file (and every caller of the
 * plumb_estimator_* functions) that depends on the kind of estimator asks
 * its entry, never its id. The optional hooks are NULL where they do not
 * apply: an estimator with `train` is an ADALINE (training, its NLMS
 * counters, trained weights kept apart and given back), one with `health`
 * is an ekf.
 */
typedef struct {
    const char *name;
    uint8_t fixed;
    /* Prepare `s` for cfg; aim `d` at its coefficients and set *design when
     * a designer run is needed before `end`. */
    plumb_status (*begin)(plumb_app_slot *s, const plumb_app_config *cfg, plumb_lsq_designer *d,
                          double *scratch, int *design);
    void (*end)(plumb_app_slot *s, const plumb_app_config *cfg);
    void (*reset)(plumb_est_any *e);
    /* one sample; the code (fixed) or the angle (float); target or NULL */
    void (*step)(const plumb_app_slot *s, plumb_est_any *e, int32_t code, float angle,
                 const float *target, plumb_record *r);
    /* ADALINE: start training (1) or freeze (0); 1 while training */
    void (*train)(plumb_est_any *e, int start);
    int (*training)(const plumb_est_any *e);
    void (*adaline_info)(const plumb_est_any *e, uint32_t *updates, int *trained);
    /* ADALINE: copy trained weights into w->w (and w->shift): 1, or 0 when
     * there are none (never trained); give them back to a new instance of
     * the same design */
    int (*keep)(const plumb_est_any *e, plumb_app_weights *w);
    void (*give)(plumb_est_any *e, const plumb_app_weights *w);
    /* ekf: health and tracking figures */
    void (*health)(const plumb_est_any *e, plumb_ekf_health *h);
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
    if (!(v > (float)lo)) return lo; /* also NaN */
    if (!(v < (float)hi)) return hi;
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
    if (t != NULL)
        for (int i = 0; i < 3; i++) tq[i] = quantise(t[i], s->inv_lsb * 256.0f, INT32_MIN, INT32_MAX);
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

/* -- ADALINE: training, weights -- */

static void adaline_train(plumb_est_any *e, int start)
{
    if (start) plumb_adaline_f32_train_start(&e->adaline);
    else plumb_adaline_f32_freeze(&e->adaline);
}
static void adaline_q31_train(plumb_est_any *e, int start)
{
    if (start) plumb_adaline_q31_train_start(&e->adaline_q31);
    else plumb_adaline_q31_freeze(&e->adaline_q31);
}
static int adaline_training(const plumb_est_any *e)
{
    return e->adaline.mode == PLUMB_ADALINE_TRAINING;
}
static int adaline_q31_training(const plumb_est_any *e)
{
    return e->adaline_q31.mode == PLUMB_ADALINE_TRAINING;
}
static void adaline_info(const plumb_est_any *e, uint32_t *updates, int *trained)
{
    *updates = e->adaline.updates;
    *trained = e->adaline.trained != 0;
}
static void adaline_q31_info(const plumb_est_any *e, uint32_t *updates, int *trained)
{
    *updates = e->adaline_q31.updates;
    *trained = e->adaline_q31.trained != 0;
}
static int adaline_keep(const plumb_est_any *e, plumb_app_weights *w)
{
    const plumb_adaline_f32 *a = &e->adaline;
    if (a->updates == 0) return 0;
    (void)plumb_adaline_f32_export(a, w->w.f, 3u * a->dl.k);
    return 1;
}
static int adaline_q31_keep(const plumb_est_any *e, plumb_app_weights *w)
{
    const plumb_adaline_q31 *a = &e->adaline_q31;
    if (a->updates == 0) return 0;
    memcpy(w->w.q, a->w, 3u * a->dl.k * sizeof a->w[0]);
    memcpy(w->shift, a->shift, sizeof w->shift);
    return 1;
}
static void adaline_give(plumb_est_any *e, const plumb_app_weights *w)
{
    (void)plumb_adaline_f32_load(&e->adaline, w->w.f, 3u * w->cfg.window);
}
static void adaline_q31_give(plumb_est_any *e, const plumb_app_weights *w)
{
    plumb_adaline_q31 *a = &e->adaline_q31;
    if (memcmp(w->shift, a->shift, sizeof w->shift) == 0)
        memcpy(a->w, w->w.q, 3u * w->cfg.window * sizeof w->w.q[0]);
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

#define ADALINE_HOOKS(v)                                                                      \
    .train = v##_train, .training = v##_training, .adaline_info = v##_info, .keep = v##_keep, \
    .give = v##_give

static const plumb_estimator_desc estimators[PLUMB_ESTIMATOR_COUNT] = {
    [PLUMB_ESTIMATOR_KF] = {.name = "kf", .begin = kf_begin, .end = no_end, .reset = kf_reset,
                            .step = kf_step},
    [PLUMB_ESTIMATOR_LSQ] = {.name = "lsq", .begin = lsq_begin, .end = lsq_end,
                             .reset = lsq_reset, .step = lsq_step},
    [PLUMB_ESTIMATOR_ADALINE] = {.name = "adaline", .begin = adaline_begin, .end = adaline_end,
                                 .reset = adaline_reset, .step = adaline_step,
                                 ADALINE_HOOKS(adaline)},
    [PLUMB_ESTIMATOR_KF_Q31] = {.name = "kf-q31", .fixed = 1, .begin = kf_q31_begin,
                                .end = no_end, .reset = kf_q31_reset, .step = kf_q31_step},
    [PLUMB_ESTIMATOR_LSQ_Q31] = {.name = "lsq-q31", .fixed = 1, .begin = lsq_q31_begin,
                                 .end = lsq_q31_end, .reset = lsq_q31_reset,
                                 .step = lsq_q31_step},
    [PLUMB_ESTIMATOR_ADALINE_Q31] = {.name = "adaline-q31", .fixed = 1,
                                     .begin = adaline_q31_begin, .end = adaline_q31_end,
                                     .reset = adaline_q31_reset, .step = adaline_q31_step,
                                     ADALINE_HOOKS(adaline_q31)},
    [PLUMB_ESTIMATOR_EKF] = {.name = "ekf", .begin = ekf_begin, .end = no_end,
                             .reset = ekf_reset, .step = ekf_step, .health = ekf_health},
    [PLUMB_ESTIMATOR_EKF_Q31] = {.name = "ekf-q31", .fixed = 1, .begin = ekf_q31_begin,
                                 .end = no_end, .reset = ekf_q31_reset, .step = ekf_q31_step,
                                 .health = ekf_q31_health},
};

/* The entry of a known id, NULL otherwise. */
static const plumb_estimator_desc *desc_of(plumb_estimator_id id)
{
    return (unsigned)id < PLUMB_ESTIMATOR_COUNT ? &estimators[id] : NULL;
}

const char *plumb_estimator_name(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL ? d->name : NULL;
}

int plumb_estimator_is_fixed(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL && d->fixed;
}

int plumb_estimator_is_adaline(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL && d->train != NULL;
}

int plumb_estimator_is_ekf(plumb_estimator_id id)
{
    const plumb_estimator_desc *d = desc_of(id);
    return d != NULL && d->health != NULL;
}

int plumb_estimator_from_name(const char *name)
{
    if (name == NULL) return -1;
    for (int i = 0; i < PLUMB_ESTIMATOR_COUNT; i++)
        if (strcmp(estimators[i].name, name) == 0) return i;
    return -1;
}

/* ---- configuration ------------------------------------------------------- */

/* finite, and within float32's range (the sample path works in float) */
static int f32_finite(double v) { return isfinite(v) && fabs(v) <= 3.4028234663852886e38; }

plumb_status plumb_app_config_check(const plumb_app_config *cfg)
{
    if (cfg == NULL) return PLUMB_ERR_NULL;
    if (plumb_estimator_name(cfg->estimator) == NULL) return PLUMB_ERR_ESTIMATOR;
    if (!f32_finite(cfg->scale_mps2_per_rad) || !f32_finite(cfg->null_rad)) return PLUMB_ERR_SCALE;
    if (!f32_finite(cfg->lsb_rad) || !(cfg->lsb_rad > 0.0) || !f32_finite(1.0 / cfg->lsb_rad) ||
        !((float)(cfg->lsb_rad / 256.0) > 0.0f))
        return PLUMB_ERR_LSB;
    plumb_status st = plumb_kf_config_validate(&cfg->kf);
    if (st == PLUMB_OK) st = plumb_adaline_config_validate(&cfg->adaline);
    if (st == PLUMB_OK) st = plumb_lsq_config_validate(&cfg->lsq);
    if (st == PLUMB_OK) st = plumb_ekf_config_validate(&cfg->ekf);
    return st;
}

static void slot_conversions(plumb_app_slot *s, const plumb_app_config *cfg)
{
    s->id = cfg->estimator;
    s->scale = (float)cfg->scale_mps2_per_rad;
    s->null_rad = (float)cfg->null_rad;
    s->lsb_rad = (float)cfg->lsb_rad;
    s->inv_lsb = (float)(1.0 / cfg->lsb_rad);
    s->lsb_q8 = (float)(cfg->lsb_rad / 256.0);
}

static plumb_app_slot *active_slot(const plumb_app *app)
{
    return atomic_load_explicit(&((plumb_app *)app)->active, memory_order_acquire);
}

static plumb_app_slot *shadow_slot(plumb_app *app)
{
    return active_slot(app) == &app->slot[0] ? &app->slot[1] : &app->slot[0];
}

int plumb_app_busy(const plumb_app *app) { return app->job != 0; }

plumb_status plumb_app_configure_begin(plumb_app *app, const plumb_app_config *cfg)
{
    if (app == NULL) return PLUMB_ERR_NULL;
    if (app->job != 0) return PLUMB_ERR_BUSY;
    const plumb_status st = plumb_app_config_check(cfg); /* first: a refusal changes nothing */
    if (st != PLUMB_OK) return st;
    app->job_cfg = *cfg;
    app->job = 1;
    return PLUMB_OK;
}

/* Trained ADALINE weights: kept when the active ADALINE leaves, given back
 * to a new one of the same variant and design (the table's keep / give). */
static int same_design(const plumb_app_weights *w, const plumb_app_config *c)
{
    return w->valid && w->id == c->estimator && w->cfg.window == c->adaline.window &&
           memcmp(&w->cfg.model, &c->adaline.model, sizeof w->cfg.model) == 0 &&
           (!plumb_estimator_is_fixed(w->id) || w->lsb_rad == c->lsb_rad);
}

static void keep_weights(plumb_app *app, const plumb_app_slot *old, const plumb_app_config *cfg)
{
    plumb_app_weights *w = &app->weights;
    const plumb_estimator_desc *d = &estimators[old->id];
    if (d->keep == NULL || !d->keep(&old->est, w)) return;
    w->valid = 1;
    w->id = old->id;
    w->cfg = cfg->adaline;
    w->lsb_rad = cfg->lsb_rad;
}

static void give_weights(plumb_app *app, plumb_app_slot *s, const plumb_app_config *cfg)
{
    const plumb_app_weights *w = &app->weights;
    const plumb_estimator_desc *d = &estimators[s->id];
    if (d->give == NULL || !same_design(w, cfg)) return;
    d->give(&s->est, w);
}

int plumb_app_configure_step(plumb_app *app, uint32_t budget)
{
    if (app->job == 0) return (int)PLUMB_OK;
    plumb_app_slot *sh = shadow_slot(app);
    const plumb_app_config *cfg = &app->job_cfg;
    const plumb_estimator_desc *e = &estimators[cfg->estimator];
    if (app->job == 1) {
        int design = 0;
        plumb_status st = e->begin(sh, cfg, &app->designer, app->scratch, &design);
        if (st != PLUMB_OK) {
            app->job = 0;
            return (int)st;
        }
        app->job = design ? 2 : 3;
        if (design) return PLUMB_PENDING; /* begin may have cost a little: step next time */
    }
    if (app->job == 2) {
        const int rc = plumb_lsq_designer_step(&app->designer, budget);
        if (rc == PLUMB_PENDING) return rc;
        if (rc != (int)PLUMB_OK) {
            app->job = 0;
            return rc;
        }
        app->job = 3;
        return PLUMB_PENDING; /* finish in the next pass */
    }
    /* job 3: finish and swap. The outgoing ADALINE's weights are kept first
     * (with the sample level masked: it may be training them), so that a
     * redesign to the same variant and design gets its own trained weights. */
    e->end(sh, cfg);
    slot_conversions(sh, cfg);
    plumb_app_slot *old = active_slot(app);
    hal_isr_lock();
    keep_weights(app, old, &app->cfg);
    hal_isr_unlock();
    give_weights(app, sh, cfg);
    hal_isr_lock();
    atomic_store_explicit(&app->active, sh, memory_order_release);
    hal_isr_unlock();
    app->cfg = *cfg;
    app->job = 0;
    return (int)PLUMB_OK;
}

plumb_status plumb_app_configure(plumb_app *app, const plumb_app_config *cfg)
{
    plumb_status st = plumb_app_configure_begin(app, cfg);
    if (st != PLUMB_OK) return st;
    int rc;
    while ((rc = plumb_app_configure_step(app, UINT32_MAX)) == PLUMB_PENDING) {}
    return (plumb_status)rc;
}

plumb_status plumb_app_init(plumb_app *app, const plumb_app_config *cfg)
{
    if (app == NULL) return PLUMB_ERR_NULL;
    app->job = 0;
    app->weights.valid = 0;
    /* slot 1 stands as the (empty) active slot until the first swap, so
     * slot 0 is built first; it is no ADALINE, so nothing is kept from it */
    app->slot[1].id = PLUMB_ESTIMATOR_KF;
    atomic_store(&app->active, &app->slot[1]);
    atomic_store(&app->target_head, 0u);
    atomic_store(&app->target_tail, 0u);
    plumb_spsc_init(&app->queue);
    app->cnt = (plumb_app_counters){0};
    const plumb_status st = plumb_app_configure(app, cfg);
    if (st != PLUMB_OK) atomic_store(&app->active, (plumb_app_slot *)NULL);
    return st;
}

void plumb_app_set_scale(plumb_app *app, double scale_mps2_per_rad, double null_rad)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL) return;
    hal_isr_lock();
    s->scale = (float)scale_mps2_per_rad;
    s->null_rad = (float)null_rad;
    hal_isr_unlock();
    app->cfg.scale_mps2_per_rad = scale_mps2_per_rad;
    app->cfg.null_rad = null_rad;
}

void plumb_app_reset(plumb_app *app)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL) return;
    hal_isr_lock();
    estimators[s->id].reset(&s->est);
    hal_isr_unlock();
}

plumb_status plumb_app_train(plumb_app *app, int start)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL || estimators[s->id].train == NULL) return PLUMB_ERR_ESTIMATOR;
    hal_isr_lock();
    estimators[s->id].train(&s->est, start);
    hal_isr_unlock();
    return PLUMB_OK;
}

int plumb_app_training(const plumb_app *app)
{
    const plumb_app_slot *s = active_slot(app);
    if (s == NULL || estimators[s->id].training == NULL) return 0;
    return estimators[s->id].training(&s->est);
}

int plumb_app_adaline_info(const plumb_app *app, uint32_t *updates, int *trained)
{
    const plumb_app_slot *s = active_slot(app);
    if (s == NULL || estimators[s->id].adaline_info == NULL) return -1;
    hal_isr_lock(); /* the two fields from one sample */
    estimators[s->id].adaline_info(&s->est, updates, trained);
    hal_isr_unlock();
    return 0;
}

int plumb_app_ekf_health(const plumb_app *app, plumb_ekf_health *h)
{
    const plumb_app_slot *s = active_slot(app);
    if (s == NULL || estimators[s->id].health == NULL) return -1;
    hal_isr_lock(); /* a consistent copy: the sample path writes these every sample */
    estimators[s->id].health(&s->est, h);
    hal_isr_unlock();
    return 0;
}

/* ---- training targets: a single-producer single-consumer ring ----------- */

int plumb_app_set_target(plumb_app *app, const float target[3], uint32_t seq)
{
    const uint32_t h = atomic_load_explicit(&app->target_head, memory_order_relaxed);
    const uint32_t t = atomic_load_explicit(&app->target_tail, memory_order_acquire);
    if (h - t >= PLUMB_TARGET_RING) return -1;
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
    int found = 0;
    while (t != h) {
        const plumb_app_target *x = &app->target[t % PLUMB_TARGET_RING];
        const int16_t d = (int16_t)(uint16_t)((uint16_t)x->seq - (uint16_t)seq);
        if (d > 0 && d <= (int16_t)(2u * PLUMB_TARGET_RING)) break; /* for a later sample: leave it */
        if (d > 0) { /* far ahead (the sender's numbering restarted): it would block the ring */
            app->cnt.targets_dropped++;
            t++;
            continue;
        }
        if (d == 0) {
            out[0] = x->t[0];
            out[1] = x->t[1];
            out[2] = x->t[2];
            found = 1;
            app->cnt.targets_used++;
        } else {
            app->cnt.targets_dropped++;
        }
        t++;
        if (found) break;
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

void plumb_app_process(plumb_app *app, const hal_sample *in)
{
    plumb_app_slot *s = active_slot(app);
    if (s == NULL) return;
    const plumb_estimator_desc *e = &estimators[s->id];
    float tgt[3];
    const float *tp = take_target(app, in->seq, tgt) ? tgt : NULL;
    const float angle = in->is_code ? (float)in->code * s->lsb_rad : in->angle_rad;
    const int32_t code = in->is_code ? in->code : quantise(in->angle_rad, s->inv_lsb, INT32_MIN, INT32_MAX);
    plumb_record r;
    r.seq = in->seq;
    r.estimator = (uint8_t)s->id;
    r.angle = angle;
    r.fx[0] = r.fx[1] = r.fx[2] = 0;
    e->step(s, &s->est, code, angle, tp, &r);
    r.accel_mps2 = s->scale * (r.est.alpha_r - s->null_rad);
    if (!est_finite(&r.est) || !isfinite(r.accel_mps2)) {
        /* never published as valid: restart the estimator, count it */
        r.est.flags &= ~(uint32_t)PLUMB_EST_VALID;
        e->reset(&s->est);
        app->cnt.nonfinite++;
    }
    app->cnt.processed++;
    if (plumb_spsc_push(&app->queue, &r) != 0) app->cnt.queue_full++;
}

void plumb_app_sample_handler(void *ctx, const hal_sample *s) { plumb_app_process(ctx, s); }

int plumb_app_pop(plumb_app *app, plumb_record *r) { return plumb_spsc_pop(&app->queue, r); }
