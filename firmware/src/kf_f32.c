#include "plumb/kf.h"

#include "f32_range.h"
#include "fsum.h"
#include "kf_cov.h"
#include "main_loop.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>

void plumb_kf_config_default(plumb_kf_config *cfg, const plumb_model_config *m,
                             plumb_kf_form form, double sigma0, uint32_t memory)
{
    cfg->model = *m;
    cfg->form = form;
    cfg->sigma0 = sigma0;
    const double q = memory == 0u ? 0.0
                                  : sigma0 * sigma0 * (2.0 / (double)memory) * (2.0 / (double)memory);
    for (int i = 0; i < 3; i++) {
        cfg->x0[i] = 0.0;
        cfg->p0[i] = PLUMB_KF_MAX_P0_RATIO * sigma0 * sigma0;
        cfg->q[i] = q;
    }
    if (form == PLUMB_KF_FORM_ODE) { /* x3 = alpha_v' is w1 times larger */
        const double w1 = plumb_model_w1(m);
        cfg->p0[2] *= w1 * w1;
        cfg->q[2] *= w1 * w1;
    }
    cfg->valid_std = sigma0;
}

static int finite_pos(double v) { return isfinite(v) && v > 0.0; }

/* Every field, and the float32 range of what the filter holds (f32_range.h:
 * its variances, rad^2, so that the U-D update's products of two stay
 * normal; q at most sigma_0^2; the state; Phi and form 2's 1/w1, xi/w1).
 * kf-q31 checks its codes^2 in its own init. */
PLUMB_MAIN_LOOP
plumb_status plumb_kf_config_validate(const plumb_kf_config *cfg)
{
    if (cfg == NULL) { return PLUMB_ERR_NULL; }
    plumb_status st = plumb_model_validate(&cfg->model);
    if (st != PLUMB_OK) { return st; }
    if (cfg->form != PLUMB_KF_FORM_QUADRATURE && cfg->form != PLUMB_KF_FORM_ODE) {
        return PLUMB_ERR_FORM;
    }
    if (!finite_pos(cfg->sigma0) || !plumb_f32_var(cfg->sigma0 * cfg->sigma0)) {
        return PLUMB_ERR_SIGMA;
    }
    const double w1 = plumb_model_w1(&cfg->model);
    for (int i = 0; i < 3; i++) {
        if (!isfinite(cfg->x0[i]) || !plumb_f32_state(cfg->x0[i])) { return PLUMB_ERR_X0; }
        if (!finite_pos(cfg->p0[i]) || !plumb_f32_var(cfg->p0[i])) { return PLUMB_ERR_P0; }
        /* In alpha_v units (form 2 x3 is w1 times larger). */
        const double unit = (cfg->form == PLUMB_KF_FORM_ODE && i == 2) ? w1 * w1 : 1.0;
        if (cfg->p0[i] / unit > PLUMB_KF_MAX_P0_RATIO * cfg->sigma0 * cfg->sigma0 * (1.0 + 1e-9)) {
            return PLUMB_ERR_P0;
        }
        /* at most the sensor's variance per sample (in alpha_v units), as
         * the ekf's: more leaves nothing to filter, and lets the float32
         * covariance grow past its range (q = 4.6e18 rad^2: NaN within
         * 400 samples) */
        if (!isfinite(cfg->q[i]) || !plumb_f32_q(cfg->q[i]) ||
            cfg->q[i] / unit > cfg->sigma0 * cfg->sigma0 * (1.0 + 1e-9)) {
            return PLUMB_ERR_Q;
        }
    }
    if (!finite_pos(cfg->valid_std) || !plumb_f32_var(cfg->valid_std * cfg->valid_std)) {
        return PLUMB_ERR_VALID;
    }
    /* the float32 transition (unstable: ch, sh of w1 dt) and form 2's scales */
    double phi[4];
    plumb_kf_phi2(cfg, phi);
    for (int i = 0; i < 4; i++) {
        if (!plumb_f32_finite(phi[i])) { return PLUMB_ERR_OMEGA; }
    }
    if (cfg->form == PLUMB_KF_FORM_ODE &&
        (!plumb_f32_finite(1.0 / w1) || !plumb_f32_finite(cfg->model.xi_per_s / w1))) {
        return PLUMB_ERR_OMEGA;
    }
    return PLUMB_OK;
}

void plumb_kf_phi2(const plumb_kf_config *cfg, double phi[4])
{
    const plumb_model_config *m = &cfg->model;
    const double w = m->omega_rad_s, xi = m->xi_per_s, dt = m->dt_s;
    const double w1 = plumb_model_w1(m);
    const double d = exp(-xi * dt);
    const bool stable = m->equilibrium == PLUMB_EQ_STABLE;
    const double c = stable ? cos(w1 * dt) : cosh(w1 * dt);
    const double s = stable ? sin(w1 * dt) : sinh(w1 * dt);
    const double sg = stable ? -1.0 : 1.0; /* sign of w^2 in A */
    if (cfg->form == PLUMB_KF_FORM_QUADRATURE) {
        phi[0] = d * c;
        phi[1] = d * s;
        phi[2] = sg * d * s;
        phi[3] = d * c;
    } else {
        phi[0] = d * (c + xi / w1 * s);
        phi[1] = d * s / w1;
        phi[2] = sg * d * w * w / w1 * s;
        phi[3] = d * (c - xi / w1 * s);
    }
}

PLUMB_MAIN_LOOP
plumb_status plumb_kf_f32_init(plumb_kf_f32 *s, const plumb_kf_config *cfg)
{
    if (s == NULL) { return PLUMB_ERR_NULL; }
    plumb_status st = plumb_kf_config_validate(cfg);
    if (st != PLUMB_OK) { return st; }
    s->cfg = *cfg;
    double phi[4];
    plumb_kf_phi2(cfg, phi);
    for (int i = 0; i < 4; i++) { s->phi[i] = (float)phi[i]; }
    for (int i = 0; i < 3; i++) { s->q[i] = (float)cfg->q[i]; }
    s->L = (float)(cfg->sigma0 * cfg->sigma0);
    const double w1 = plumb_model_w1(&cfg->model);
    if (cfg->form == PLUMB_KF_FORM_ODE) {
        s->v_scale = (float)(1.0 / w1);
        s->v_mix = (float)(cfg->model.xi_per_s / w1);
    } else {
        s->v_scale = 1.0f;
        s->v_mix = 0.0f;
    }
    s->valid_var = (float)(cfg->valid_std * cfg->valid_std);
    plumb_osc_ref_init(&s->ref, &cfg->model);
    plumb_kf_f32_reset(s);
    return PLUMB_OK;
}

void plumb_kf_f32_reset(plumb_kf_f32 *s)
{
    const plumb_kf_config *c = &s->cfg;
    s->xr_hi = (float)c->x0[0];
    s->xr_lo = (float)(c->x0[0] - (double)s->xr_hi);
    s->x2 = (float)c->x0[1];
    s->x3 = (float)c->x0[2];
    const float p0[3] = {(float)c->p0[0], (float)c->p0[1], (float)c->p0[2]};
    plumb_kf_ud_init(s->ud, p0);
    s->steady = 0;
    plumb_osc_ref_reset(&s->ref);
}

void plumb_kf_f32_step(plumb_kf_f32 *s, float z, plumb_estimate *out)
{
    const float *F = s->phi;
    /* Predict the state: x(k|k-1) = Phi x. */
    const float x2 = F[0] * s->x2 + F[1] * s->x3;
    const float x3 = F[2] * s->x2 + F[3] * s->x3;
    float Kg[3], S;
    plumb_kf_gains(F, s->q, s->L, s->ud, &s->steady, s->kg, &s->S, Kg, &S);
    const float nu = ((z - s->xr_hi) - s->xr_lo) - x2;
    plumb_fsum_add(&s->xr_hi, &s->xr_lo, Kg[0] * nu); /* alpha_r += K0 nu, compensated */
    s->x2 = x2 + Kg[1] * nu;
    s->x3 = x3 + Kg[2] * nu;

    out->alpha_r = s->xr_hi + s->xr_lo;
    const float v = s->x3 * s->v_scale + s->v_mix * s->x2;
    plumb_osc_ref_to_abs(&s->ref, s->x2, v, &out->alpha_c, &out->alpha_s);
    out->innovation = nu;
    out->innov_var = S;
    out->flags = plumb_kf_ud_p00(s->ud) <= s->valid_var ? PLUMB_EST_VALID : 0u;
    plumb_osc_ref_advance(&s->ref);
}

int plumb_kf_f32_cov_ok(const plumb_kf_f32 *s) { return plumb_kf_ud_ok(s->ud); }

void plumb_kf_covariance(const float ud[6], double P[6])
{
    const double u01 = (double)ud[0], u02 = (double)ud[1], u12 = (double)ud[2];
    const double d0 = (double)ud[3], d1 = (double)ud[4], d2 = (double)ud[5];
    /* P = U D U^T, U = [[1, u01, u02], [0, 1, u12], [0, 0, 1]] */
    P[0] = d0 + u01 * u01 * d1 + u02 * u02 * d2;
    P[1] = u01 * d1 + u02 * u12 * d2;
    P[2] = u02 * d2;
    P[3] = d1 + u12 * u12 * d2;
    P[4] = u12 * d2;
    P[5] = d2;
}
