#include "plumb/lsq.h"

#include <stddef.h>

#include "main_loop.h"

PLUMB_MAIN_LOOP
plumb_status plumb_lsq_f32_init_begin(plumb_lsq_f32 *s, const plumb_lsq_config *cfg,
                                      plumb_lsq_designer *d)
{
    if (s == NULL || cfg == NULL || d == NULL) { return PLUMB_ERR_NULL; }
    plumb_lsq_designer_begin(d, cfg, PLUMB_LSQ_OUT_F32, s->coef, NULL, 0, &s->info, NULL);
    return PLUMB_OK;
}

PLUMB_MAIN_LOOP
void plumb_lsq_f32_init_end(plumb_lsq_f32 *s, const plumb_lsq_config *cfg)
{
    s->cfg = *cfg;
    plumb_dline_f32_init(&s->dl, cfg->window);
    plumb_osc_ref_init(&s->ref, &cfg->model);
}

PLUMB_MAIN_LOOP
plumb_status plumb_lsq_f32_init(plumb_lsq_f32 *s, const plumb_lsq_config *cfg)
{
    plumb_lsq_designer d;
    plumb_status st = plumb_lsq_f32_init_begin(s, cfg, &d);
    if (st == PLUMB_OK) { st = plumb_lsq_designer_run(&d); }
    if (st == PLUMB_OK) { plumb_lsq_f32_init_end(s, cfg); }
    return st;
}

void plumb_lsq_f32_reset(plumb_lsq_f32 *s)
{
    plumb_dline_f32_reset(&s->dl);
    plumb_osc_ref_reset(&s->ref);
}

void plumb_lsq_f32_step(plumb_lsq_f32 *s, float angle, plumb_estimate *out)
{
    const float *a = plumb_dline_f32_push(&s->dl, angle);
    float y[3];
    plumb_dot3_f32(s->coef, a, s->dl.k, y);
    out->alpha_r = y[0];
    plumb_osc_ref_to_abs(&s->ref, y[1], y[2], &out->alpha_c, &out->alpha_s);
    out->innovation = 0.0f;
    out->innov_var = 0.0f;
    out->flags = plumb_dline_f32_full(&s->dl) ? PLUMB_EST_VALID : 0u;
    plumb_osc_ref_advance(&s->ref);
}
