#include "plumb/app.h"

#include <math.h>
#include <stddef.h>

#include "hal/hal.h"

const char *plumb_estimator_name(plumb_estimator_id id)
{
    switch (id) {
    case PLUMB_ESTIMATOR_KF: return "kf";
    case PLUMB_ESTIMATOR_LSQ: return "lsq";
    case PLUMB_ESTIMATOR_ADALINE: return "adaline";
    }
    return NULL;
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
    if (st != PLUMB_OK) return st;
    app->cfg = *cfg;
    app->scale = (float)cfg->scale_mps2_per_rad;
    app->null_rad = (float)cfg->null_rad;
    app->lsb_rad = (float)cfg->lsb_rad;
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
    }
    return PLUMB_OK;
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
    switch (app->cfg.estimator) {
    case PLUMB_ESTIMATOR_KF: plumb_kf_f32_step(&app->kf, angle, &r.est); break;
    case PLUMB_ESTIMATOR_LSQ: plumb_lsq_f32_step(&app->lsq, angle, &r.est); break;
    case PLUMB_ESTIMATOR_ADALINE:
        plumb_adaline_f32_step(&app->adaline, angle, target, &r.est);
        break;
    }
    r.accel_mps2 = app->scale * (r.est.alpha_r - app->null_rad);
    app->cnt.processed++;
    if (plumb_spsc_push(&app->queue, &r) != 0) app->cnt.queue_full++;
    hal_isr_busy(0);
}

int plumb_app_pop(plumb_app *app, plumb_record *r) { return plumb_spsc_pop(&app->queue, r); }
