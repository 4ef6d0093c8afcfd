#include "plumb/app.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "hal/hal.h"

const char *plumb_estimator_name(plumb_estimator_id id)
{
    switch (id) {
    case PLUMB_ESTIMATOR_KF: return "kf";
    case PLUMB_ESTIMATOR_LSQ: return "lsq";
    case PLUMB_ESTIMATOR_ADALINE: return "adaline";
    case PLUMB_ESTIMATOR_KF_Q31: return "kf-q31";
    case PLUMB_ESTIMATOR_LSQ_Q31: return "lsq-q31";
    case PLUMB_ESTIMATOR_ADALINE_Q31: return "adaline-q31";
    }
    return NULL;
}

int plumb_estimator_from_name(const char *name)
{
    if (name == NULL) return -1;
    for (int i = 0; i < PLUMB_ESTIMATOR_COUNT; i++)
        if (strcmp(plumb_estimator_name((plumb_estimator_id)i), name) == 0) return i;
    return -1;
}

static plumb_status check_config(const plumb_app_config *cfg)
{
    if (cfg == NULL) return PLUMB_ERR_NULL;
    if (plumb_estimator_name(cfg->estimator) == NULL) return PLUMB_ERR_ESTIMATOR;
    if (!isfinite(cfg->scale_mps2_per_rad) || !isfinite(cfg->null_rad))
        return PLUMB_ERR_SCALE;
    if (!isfinite(cfg->lsb_rad) || cfg->lsb_rad <= 0.0) return PLUMB_ERR_LSB;
    plumb_status st = plumb_kf_config_validate(&cfg->kf);
    if (st == PLUMB_OK) st = plumb_adaline_config_validate(&cfg->adaline);
    if (st == PLUMB_OK) st = plumb_lsq_design_check(&cfg->lsq, NULL);
    return st;
}

plumb_status plumb_app_reconfigure(plumb_app *app, const plumb_app_config *cfg)
{
    if (app == NULL) return PLUMB_ERR_NULL;
    plumb_status st = check_config(cfg); /* first: a refusal changes nothing */
    if (st != PLUMB_OK) return st;
    st = plumb_kf_f32_init(&app->kf, &cfg->kf);
    if (st == PLUMB_OK) st = plumb_lsq_f32_init(&app->lsq, &cfg->lsq);
    if (st == PLUMB_OK) st = plumb_adaline_f32_init(&app->adaline, &cfg->adaline);
    if (st == PLUMB_OK) st = plumb_kf_q31_init(&app->kf_q31, &cfg->kf, cfg->lsb_rad);
    if (st == PLUMB_OK) st = plumb_lsq_q31_init(&app->lsq_q31, &cfg->lsq);
    if (st == PLUMB_OK) st = plumb_adaline_q31_init(&app->adaline_q31, &cfg->adaline, cfg->lsb_rad);
    if (st != PLUMB_OK) return st;
    app->cfg = *cfg;
    app->scale = (float)cfg->scale_mps2_per_rad;
    app->null_rad = (float)cfg->null_rad;
    app->lsb_rad = (float)cfg->lsb_rad;
    app->inv_lsb = (float)(1.0 / cfg->lsb_rad);
    app->lsb_q8 = (float)(cfg->lsb_rad / 256.0);
    atomic_store(&app->target_full, 0);
    return PLUMB_OK;
}

plumb_status plumb_app_init(plumb_app *app, const plumb_app_config *cfg)
{
    if (app == NULL) return PLUMB_ERR_NULL;
    plumb_status st = plumb_app_reconfigure(app, cfg);
    if (st != PLUMB_OK) return st;
    plumb_spsc_init(&app->queue);
    app->cnt = (plumb_app_counters){0};
    return PLUMB_OK;
}

void plumb_app_reset(plumb_app *app) { (void)plumb_app_select(app, app->cfg.estimator); }

plumb_status plumb_app_select(plumb_app *app, plumb_estimator_id id)
{
    if (plumb_estimator_name(id) == NULL) return PLUMB_ERR_ESTIMATOR;
    app->cfg.estimator = id;
    switch (id) {
    case PLUMB_ESTIMATOR_KF: plumb_kf_f32_reset(&app->kf); break;
    case PLUMB_ESTIMATOR_LSQ: plumb_lsq_f32_reset(&app->lsq); break;
    case PLUMB_ESTIMATOR_ADALINE: plumb_adaline_f32_reset(&app->adaline); break;
    case PLUMB_ESTIMATOR_KF_Q31: plumb_kf_q31_reset(&app->kf_q31); break;
    case PLUMB_ESTIMATOR_LSQ_Q31: plumb_lsq_q31_reset(&app->lsq_q31); break;
    case PLUMB_ESTIMATOR_ADALINE_Q31: plumb_adaline_q31_reset(&app->adaline_q31); break;
    }
    return PLUMB_OK;
}

plumb_status plumb_app_train(plumb_app *app, int start)
{
    switch (app->cfg.estimator) {
    case PLUMB_ESTIMATOR_ADALINE:
        if (start) plumb_adaline_f32_train_start(&app->adaline);
        else plumb_adaline_f32_freeze(&app->adaline);
        return PLUMB_OK;
    case PLUMB_ESTIMATOR_ADALINE_Q31:
        if (start) plumb_adaline_q31_train_start(&app->adaline_q31);
        else plumb_adaline_q31_freeze(&app->adaline_q31);
        return PLUMB_OK;
    default: return PLUMB_ERR_ESTIMATOR;
    }
}

int plumb_app_training(const plumb_app *app)
{
    switch (app->cfg.estimator) {
    case PLUMB_ESTIMATOR_ADALINE: return app->adaline.mode == PLUMB_ADALINE_TRAINING;
    case PLUMB_ESTIMATOR_ADALINE_Q31: return app->adaline_q31.mode == PLUMB_ADALINE_TRAINING;
    default: return 0;
    }
}

/* rad -> integer (code or Q.8 code) in float: floor(x * scale + 1/2), saturated. */
static int32_t quantise(float x, float scale, int32_t lo, int32_t hi)
{
    const float v = floorf(x * scale + 0.5f);
    if (!(v > (float)lo)) return lo; /* also NaN */
    if (!(v < (float)hi)) return hi;
    return (int32_t)v;
}

static void run_fixed(plumb_app *app, const hal_sample *in, const float *target, plumb_record *r)
{
    const int32_t code = in->is_code ? in->code
                                     : quantise(in->angle_rad, app->inv_lsb, INT32_MIN, INT32_MAX);
    plumb_estimate_q31 q;
    switch (app->cfg.estimator) {
    case PLUMB_ESTIMATOR_KF_Q31: plumb_kf_q31_step(&app->kf_q31, code, &q); break;
    case PLUMB_ESTIMATOR_LSQ_Q31: plumb_lsq_q31_step(&app->lsq_q31, code, &q); break;
    default: {
        int32_t tq[3];
        if (target != NULL)
            for (int i = 0; i < 3; i++)
                tq[i] = quantise(target[i], app->inv_lsb * 256.0f, INT32_MIN, INT32_MAX);
        plumb_adaline_q31_step(&app->adaline_q31, code, target != NULL ? tq : NULL, &q);
        break;
    }
    }
    r->fx[0] = q.alpha_r;
    r->fx[1] = q.alpha_c;
    r->fx[2] = q.alpha_s;
    r->est.alpha_r = (float)q.alpha_r * app->lsb_q8;
    r->est.alpha_c = (float)q.alpha_c * app->lsb_q8;
    r->est.alpha_s = (float)q.alpha_s * app->lsb_q8;
    r->est.innovation = (float)q.innovation * app->lsb_q8;
    r->est.innov_var = q.innov_var * app->lsb_rad * app->lsb_rad;
    r->est.flags = q.flags;
}

void plumb_app_set_target(plumb_app *app, const float target[3], uint32_t seq)
{
    app->target_seq = seq;
    app->target[0] = target[0];
    app->target[1] = target[1];
    app->target[2] = target[2];
    atomic_store_explicit(&app->target_full, 1, memory_order_release);
}

void plumb_app_sample_isr(plumb_app *app)
{
    hal_isr_busy(1);
    app->cnt.isr_calls++;
    hal_sample in;
    if (!hal_sensor_read(&in)) {
        app->cnt.stale++;
        hal_isr_busy(0);
        return;
    }
    const float *target = NULL;
    if (atomic_load_explicit(&app->target_full, memory_order_acquire)) {
        /* a target is for the sample with its sequence number (16 bits on CAN) */
        if ((uint16_t)app->target_seq == (uint16_t)in.seq) target = app->target;
        atomic_store_explicit(&app->target_full, 0, memory_order_relaxed);
    }
    const float angle = in.is_code ? (float)in.code * app->lsb_rad : in.angle_rad;
    plumb_record r;
    r.seq = in.seq;
    r.estimator = (uint8_t)app->cfg.estimator;
    r.angle = angle;
    r.fx[0] = r.fx[1] = r.fx[2] = 0;
    switch (app->cfg.estimator) {
    case PLUMB_ESTIMATOR_KF: plumb_kf_f32_step(&app->kf, angle, &r.est); break;
    case PLUMB_ESTIMATOR_LSQ: plumb_lsq_f32_step(&app->lsq, angle, &r.est); break;
    case PLUMB_ESTIMATOR_ADALINE:
        plumb_adaline_f32_step(&app->adaline, angle, target, &r.est);
        break;
    default: run_fixed(app, &in, target, &r); break;
    }
    r.accel_mps2 = app->scale * (r.est.alpha_r - app->null_rad);
    app->cnt.processed++;
    if (plumb_spsc_push(&app->queue, &r) != 0) app->cnt.queue_full++;
    hal_isr_busy(0);
}

int plumb_app_pop(plumb_app *app, plumb_record *r) { return plumb_spsc_pop(&app->queue, r); }
