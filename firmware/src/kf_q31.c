#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "f32_range.h"
#include "kf_cov.h"
#include "main_loop.h"
#include "q31_state.h"
#include "plumb/kf.h"

PLUMB_MAIN_LOOP
plumb_status plumb_kf_q31_init(plumb_kf_q31 *s, const plumb_kf_config *cfg, double lsb_rad)
{
    if (s == NULL) { return PLUMB_ERR_NULL; }
    plumb_status st = plumb_kf_config_validate(cfg);
    if (st != PLUMB_OK) { return st; }
    if (!isfinite(lsb_rad) || lsb_rad <= 0.0) { return PLUMB_ERR_LSB; }
    double phi[4];
    plumb_kf_phi2(cfg, phi);
    const double w1 = plumb_model_w1(&cfg->model);
    const bool ode = cfg->form == PLUMB_KF_FORM_ODE;
    /* form 2 in the scaled state x3' = x3 / w1 */
    const double f[4] = {phi[0], ode ? phi[1] * w1 : phi[1], ode ? phi[2] / w1 : phi[2], phi[3]};
    /* the float32 covariance in codes^2 (f32_range.h), checked before
     * anything is written */
    const double l2 = lsb_rad * lsb_rad, x3u = ode ? w1 * w1 : 1.0;
    const double q[3] = {cfg->q[0] / l2, cfg->q[1] / l2, cfg->q[2] / l2 / x3u};
    const double p0[3] = {cfg->p0[0] / l2, cfg->p0[1] / l2, cfg->p0[2] / l2 / x3u};
    const double L = cfg->sigma0 * cfg->sigma0 / l2, vv = cfg->valid_std * cfg->valid_std / l2;
    if (!plumb_f32_var(L) || !plumb_f32_var(vv)) { return PLUMB_ERR_FIXED; }
    for (int i = 0; i < 3; i++) {
        if (!plumb_f32_q(q[i]) || !plumb_f32_var(p0[i])) { return PLUMB_ERR_FIXED; }
    }
    plumb_kf_q31_coef c[4], v_mix;
    for (int i = 0; i < 4; i++) {
        if (split_coef(f[i], &c[i]) != 0) { return PLUMB_ERR_FIXED; }
    }
    if (split_coef(ode ? cfg->model.xi_per_s / w1 : 0.0, &v_mix) != 0) { return PLUMB_ERR_FIXED; }
    for (int i = 0; i < 4; i++) {
        s->phi[i] = c[i];
        s->fphi[i] = (float)f[i];
    }
    s->v_mix = v_mix;
    for (int i = 0; i < 3; i++) { s->q[i] = (float)q[i]; }
    s->L = (float)L;
    s->valid_var = (float)vv;
    s->cfg = *cfg;
    plumb_osc_ref_init(&s->ref, &cfg->model);
    for (int i = 0; i < 3; i++) { s->p0[i] = (float)p0[i]; }
    s->x0[0] = to_state(cfg->x0[0] / lsb_rad);
    s->x0[1] = to_state(cfg->x0[1] / lsb_rad);
    s->x0[2] = to_state(cfg->x0[2] / lsb_rad / (ode ? w1 : 1.0));
    plumb_kf_q31_reset(s);
    return PLUMB_OK;
}

void plumb_kf_q31_reset(plumb_kf_q31 *s)
{
    for (int i = 0; i < 3; i++) { s->x[i] = s->x0[i]; }
    plumb_kf_ud_init(s->ud, s->p0);
    s->steady = 0;
    plumb_osc_ref_reset(&s->ref);
}


void plumb_kf_q31_step(plumb_kf_q31 *s, int32_t code, plumb_estimate_q31 *out)
{
    uint32_t sat = 0;
    const int64_t z = (int64_t)plumb_code_clamp(code, &sat) * 4294967296LL;
    const plumb_kf_q31_coef *F = s->phi;
    /* Predict the state (64 x 32 products). */
    const int64_t x2 = clamp_state(mul_coef(s->x[1], &F[0]) + mul_coef(s->x[2], &F[1]));
    const int64_t x3 = clamp_state(mul_coef(s->x[1], &F[2]) + mul_coef(s->x[2], &F[3]));
    float Kg[3], S;
    plumb_kf_gains(s->fphi, s->q, s->L, s->ud, &s->steady, s->kg, &s->S, Kg, &S);
    const int64_t nu = clamp_state(z - s->x[0] - x2);
    s->x[0] = clamp_state(s->x[0] + gain_times(Kg[0], nu));
    s->x[1] = clamp_state(x2 + gain_times(Kg[1], nu));
    s->x[2] = clamp_state(x3 + gain_times(Kg[2], nu));
    out->alpha_r = to_q8(s->x[0], &sat);
    const int32_t u = to_q8(s->x[1], &sat);
    const int32_t v = to_q8(s->x[2] + mul_coef(s->x[1], &s->v_mix), &sat);
    plumb_osc_ref_to_abs_q31(&s->ref, u, v, &out->alpha_c, &out->alpha_s, &sat);
    out->innovation = to_q8(nu, &sat);
    out->innov_var = S;
    out->flags = (plumb_kf_ud_p00(s->ud) <= s->valid_var ? PLUMB_EST_VALID : 0u) | (sat ? PLUMB_EST_SATURATED : 0u);
    plumb_osc_ref_advance(&s->ref);
}

int plumb_kf_q31_cov_ok(const plumb_kf_q31 *s) { return plumb_kf_ud_ok(s->ud); }
