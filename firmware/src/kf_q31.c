#include <math.h>
#include <stddef.h>
#include <string.h>

#include "kf_cov.h"
#include "plumb/kf.h"

#define STATE_LIMIT ((int64_t)1 << 60) /* 2^28 codes in Q.32 */

/* v = b + m 2^-sh, |v| < 1.5, the residual's mantissa normalised to 30 bits. */
static int split_coef(double v, plumb_kf_q31_coef *c)
{
    if (!(fabs(v) < 1.5)) return -1;
    const double b = floor(v + 0.5), r = v - b; /* |r| <= 1/2 */
    int e = 0;                                  /* |r| < 2^-e */
    while (e < 32 && fabs(r) < ldexp(1.0, -(e + 1))) e++;
    c->b = (int8_t)b;
    c->sh = (uint8_t)(30 + e);
    c->m = (int32_t)floor(ldexp(r, 30 + e) + 0.5); /* |m| <= 2^30 */
    return 0;
}

static int64_t mul_coef(int64_t x, const plumb_kf_q31_coef *c)
{
    return (c->b == 0 ? 0 : (c->b > 0 ? x : -x)) + plumb_mul_shift(x, c->m, c->sh);
}

static int64_t to_state(double codes)
{
    const double v = codes * 4294967296.0;
    if (!(v < 0x1p60)) return STATE_LIMIT;
    if (!(v > -0x1p60)) return -STATE_LIMIT;
    return (int64_t)v;
}

plumb_status plumb_kf_q31_init(plumb_kf_q31 *s, const plumb_kf_config *cfg, double lsb_rad)
{
    if (s == NULL) return PLUMB_ERR_NULL;
    plumb_status st = plumb_kf_config_validate(cfg);
    if (st != PLUMB_OK) return st;
    if (!isfinite(lsb_rad) || lsb_rad <= 0.0) return PLUMB_ERR_LSB;
    double phi[4];
    plumb_kf_phi2(cfg, phi);
    const double w1 = plumb_model_w1(&cfg->model);
    const int ode = cfg->form == PLUMB_KF_FORM_ODE;
    /* form 2 in the scaled state x3' = x3 / w1 */
    const double f[4] = {phi[0], ode ? phi[1] * w1 : phi[1], ode ? phi[2] / w1 : phi[2], phi[3]};
    for (int i = 0; i < 4; i++) {
        if (split_coef(f[i], &s->phi[i]) != 0) return PLUMB_ERR_FIXED;
        s->fphi[i] = (float)f[i];
    }
    if (split_coef(ode ? cfg->model.xi_per_s / w1 : 0.0, &s->v_mix) != 0) return PLUMB_ERR_FIXED;
    const double l2 = lsb_rad * lsb_rad, x3u = ode ? w1 * w1 : 1.0;
    s->q[0] = (float)(cfg->q[0] / l2);
    s->q[1] = (float)(cfg->q[1] / l2);
    s->q[2] = (float)(cfg->q[2] / l2 / x3u);
    s->L = (float)(cfg->sigma0 * cfg->sigma0 / l2);
    s->valid_var = (float)(cfg->valid_std * cfg->valid_std / l2);
    if (!isfinite(s->L) || !(s->L > 0.0f) || !isfinite(s->valid_var)) return PLUMB_ERR_FIXED;
    s->cfg = *cfg;
    plumb_osc_ref_init(&s->ref, &cfg->model);
    s->p0[0] = (float)(cfg->p0[0] / l2);
    s->p0[1] = (float)(cfg->p0[1] / l2);
    s->p0[2] = (float)(cfg->p0[2] / l2 / x3u);
    s->x0[0] = to_state(cfg->x0[0] / lsb_rad);
    s->x0[1] = to_state(cfg->x0[1] / lsb_rad);
    s->x0[2] = to_state(cfg->x0[2] / lsb_rad / (ode ? w1 : 1.0));
    plumb_kf_q31_reset(s);
    return PLUMB_OK;
}

void plumb_kf_q31_reset(plumb_kf_q31 *s)
{
    for (int i = 0; i < 3; i++) s->x[i] = s->x0[i];
    s->P[0] = s->p0[0];
    s->P[1] = 0.0f;
    s->P[2] = 0.0f;
    s->P[3] = s->p0[1];
    s->P[4] = 0.0f;
    s->P[5] = s->p0[2];
    s->steady = 0;
    plumb_osc_ref_reset(&s->ref);
}

static int64_t clamp_state(int64_t v)
{
    return v > STATE_LIMIT ? STATE_LIMIT : (v < -STATE_LIMIT ? -STATE_LIMIT : v);
}

/* K nu with the float gain taken exactly: K = +-M 2^(E - 150) with the
 * 24-bit significand M and the biased exponent E of its IEEE bits, so the
 * product is nu * M, rounded once by the shift (plumb_mul_shift). Early
 * gains far above 1 (x3 from two samples) and late ones far below (Q = 0)
 * both keep all 24 bits; no float rounding, the same on every target. */
static int64_t gain_times(float k, int64_t nu)
{
    uint32_t b;
    memcpy(&b, &k, sizeof b);
    const uint32_t ex = (b >> 23) & 0xFFu;
    if (ex == 0u || ex == 0xFFu) return 0; /* zero/subnormal; inf/NaN cannot arise */
    const int32_t m = (int32_t)((b & 0x7FFFFFu) | 0x800000u);
    const int sh = 150 - (int)ex;
    if (sh > 62) return 0;
    if (sh < 1) return (b >> 31) ? -((int64_t)1 << 62) : ((int64_t)1 << 62);
    return plumb_mul_shift(nu, (b >> 31) ? -m : m, (unsigned)sh);
}

/* Q31.32 state -> codes * 2^-8 */
static int32_t to_q8(int64_t x, uint32_t *sat) { return plumb_round_sat32(x, 32u - PLUMB_Q_FRAC, sat); }

void plumb_kf_q31_step(plumb_kf_q31 *s, int32_t code, plumb_estimate_q31 *out)
{
    uint32_t sat = 0;
    const int64_t z = (int64_t)plumb_code_clamp(code, &sat) * 4294967296LL;
    const plumb_kf_q31_coef *F = s->phi;
    /* Predict the state (64 x 32 products). */
    const int64_t x2 = clamp_state(mul_coef(s->x[1], &F[0]) + mul_coef(s->x[2], &F[1]));
    const int64_t x3 = clamp_state(mul_coef(s->x[1], &F[2]) + mul_coef(s->x[2], &F[3]));
    float Kg[3], S;
    plumb_kf_gains(s->fphi, s->q, s->L, s->P, &s->steady, s->kg, &s->S, Kg, &S);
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
    out->flags = (s->P[0] <= s->valid_var ? PLUMB_EST_VALID : 0u) | (sat ? PLUMB_EST_SATURATED : 0u);
    plumb_osc_ref_advance(&s->ref);
}
