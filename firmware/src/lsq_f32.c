#include "plumb/lsq.h"

#include <stddef.h>

plumb_status plumb_lsq_f32_init(plumb_lsq_f32 *s, const plumb_lsq_config *cfg)
{
    if (s == NULL || cfg == NULL) return PLUMB_ERR_NULL;
    plumb_status st = plumb_lsq_design_f32(cfg, s->coef, &s->info);
    if (st != PLUMB_OK) return st;
    s->cfg = *cfg;
    plumb_dline_f32_init(&s->dl, cfg->window);
    plumb_osc_ref_init(&s->ref, &cfg->model);
    return PLUMB_OK;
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
