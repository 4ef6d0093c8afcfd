#include <stddef.h>

#include "main_loop.h"
#include "plumb/lsq.h"

PLUMB_MAIN_LOOP
plumb_status plumb_lsq_q31_init_begin(plumb_lsq_q31 *s, const plumb_lsq_config *cfg,
                                      plumb_lsq_designer *d, double *scratch)
{
    if (s == NULL || cfg == NULL || d == NULL) { return PLUMB_ERR_NULL; }
    plumb_lsq_designer_begin(d, cfg, PLUMB_LSQ_OUT_Q31, s->coef, s->shift, INT32_MAX, &s->info,
                             scratch);
    return PLUMB_OK;
}

PLUMB_MAIN_LOOP
void plumb_lsq_q31_init_end(plumb_lsq_q31 *s, const plumb_lsq_config *cfg)
{
    s->cfg = *cfg;
    plumb_dline_q31_init(&s->dl, cfg->window);
    plumb_osc_ref_init(&s->ref, &cfg->model);
}

PLUMB_MAIN_LOOP
plumb_status plumb_lsq_q31_init(plumb_lsq_q31 *s, const plumb_lsq_config *cfg)
{
    plumb_lsq_designer d;
    plumb_status st = plumb_lsq_q31_init_begin(s, cfg, &d, NULL);
    if (st == PLUMB_OK) { st = plumb_lsq_designer_run(&d); }
    if (st == PLUMB_OK) { plumb_lsq_q31_init_end(s, cfg); }
    return st;
}

void plumb_lsq_q31_reset(plumb_lsq_q31 *s)
{
    plumb_dline_q31_reset(&s->dl);
    plumb_osc_ref_reset(&s->ref);
}


void plumb_lsq_q31_step(plumb_lsq_q31 *s, int32_t code, plumb_estimate_q31 *out)
{
    uint32_t sat = 0;
    const int32_t x = plumb_code_clamp(code, &sat);
    const int32_t *a = plumb_dline_q31_push(&s->dl, x);
    int64_t y[3];
    plumb_dot3_q31(s->coef, a, s->dl.k, y);
    out->alpha_r = plumb_round_sat32(y[0], (unsigned)s->shift[0] - PLUMB_Q_FRAC, &sat);
    const int32_t u = plumb_round_sat32(y[1], (unsigned)s->shift[1] - PLUMB_Q_FRAC, &sat);
    const int32_t v = plumb_round_sat32(y[2], (unsigned)s->shift[2] - PLUMB_Q_FRAC, &sat);
    plumb_osc_ref_to_abs_q31(&s->ref, u, v, &out->alpha_c, &out->alpha_s, &sat);
    out->innovation = 0;
    out->innov_var = 0.0f;
    out->flags = (plumb_dline_q31_full(&s->dl) ? PLUMB_EST_VALID : 0u) |
                 (sat ? PLUMB_EST_SATURATED : 0u);
    plumb_osc_ref_advance(&s->ref);
}
