#include "plumb/ekf.h"

#include <math.h>
#include <stddef.h>

#include "ekf_core.h"
#include "f32_range.h"
#include "main_loop.h"
#include "q31_state.h"

PLUMB_MAIN_LOOP
plumb_status plumb_ekf_q31_init(plumb_ekf_q31 *s, const plumb_ekf_config *cfg, double lsb_rad)
{
    if (s == NULL) { return PLUMB_ERR_NULL; }
    const plumb_status st = plumb_ekf_config_validate(cfg);
    if (st != PLUMB_OK) { return st; }
    if (!isfinite(lsb_rad) || lsb_rad <= 0.0) { return PLUMB_ERR_LSB; }
    /* the float32 covariance in codes^2 (f32_range.h; q_r, q_v <= sigma_0^2
     * follow from L) and the range limit in codes */
    const double l2 = lsb_rad * lsb_rad;
    if (!plumb_f32_var(cfg->sigma0 * cfg->sigma0 / l2) ||
        !plumb_f32_var(cfg->valid_std * cfg->valid_std / l2) ||
        !plumb_f32_finite(cfg->alpha_v_max / lsb_rad)) {
        return PLUMB_ERR_FIXED;
    }
    for (int i = 0; i < 3; i++) {
        if (!plumb_f32_var(cfg->p0[i] / l2)) { return PLUMB_ERR_FIXED; }
    }
    s->cfg = *cfg;
    s->lsb = lsb_rad;
    for (int i = 0; i < 3; i++) { s->x0[i] = to_state(cfg->x0[i] / lsb_rad); }
    plumb_ekf_core_init(&s->c, cfg, lsb_rad);
    plumb_ekf_q31_reset(s);
    return PLUMB_OK;
}

static void state_reset(plumb_ekf_q31 *s)
{
    for (int i = 0; i < 3; i++) { s->x[i] = s->x0[i]; }
    s->y_ref = s->x[0];
}

static void full_reset(plumb_ekf_q31 *s)
{
    state_reset(s);
    plumb_ekf_core_reset(&s->c);
}

void plumb_ekf_q31_reset(plumb_ekf_q31 *s)
{
    /* parked: the new run starts when the angle is back (as ekf-f32) */
    if (s->c.parked == 0u) { full_reset(s); }
}

/* codes (integer part, |x| < 2^28 codes) + fraction (24 bits), one
 * rounding in the sum */
static float to_codes(int64_t x)
{
    return (float)(int32_t)(x >> 32) + (float)(uint32_t)((uint32_t)x >> 8) * 0x1p-24f;
}
/* x (codes, float) -> codes * 2^-32 from its IEEE bits: x 2^32 =
 * +-M 2^(E - 118) with the 24-bit significand M and the biased exponent E,
 * exact for |x| >= 2^-9 code, below that rounded half away from zero to
 * 2^-32 code; saturated at the state limit (2^28 codes; inf, NaN too).
 * Integer operations only: the same on every target. */
static inline int64_t float_to_state(float x)
{
    uint32_t b;
    (void)memcpy(&b, &x, sizeof b);
    const int ex = (int)((b >> 23) & 0xFFu);
    if (ex == 0) { return 0; } /* zero, subnormal */
    const uint32_t m = (b & 0x7FFFFFu) | 0x800000u;
    const int sh = ex - 118;
    int64_t v;
    if (sh >= 0) {
        v = sh > 36 ? STATE_LIMIT : (int64_t)((uint64_t)m << (unsigned)sh); /* < 2^60 */
    } else {
        v = sh < -24 ? 0 : (int64_t)((m + (1u << (unsigned)(-sh - 1))) >> (unsigned)-sh);
    }
    return (b >> 31) != 0u ? -v : v;
}

/* float codes -> Q.8, rounded half away from zero, saturated */
static int32_t f_to_q8(float v, uint32_t *sat)
{
    const float x = v * 256.0f;
    if (!(x < 2147483648.0f)) { *sat = 1u; return INT32_MAX; } /* also NaN */
    if (!(x >= -2147483648.0f)) { *sat = 1u; return INT32_MIN; }
    return (int32_t)(x + (x >= 0.0f ? 0.5f : -0.5f));
}

/* Parked (unstable, out of range): the state held and shown with RANGE. */
static void parked_out(const plumb_ekf_q31 *s, float z_minus_r, uint32_t sat,
                       plumb_estimate_q31 *out)
{
    out->alpha_r = to_q8(s->x[0], &sat);
    float ac, as;
    ekf_to_abs(&s->c, to_codes(s->x[1]), to_codes(s->x[2]), &ac, &as);
    out->alpha_c = f_to_q8(ac, &sat);
    out->alpha_s = f_to_q8(as, &sat);
    out->innovation = f_to_q8(z_minus_r, &sat);
    out->innov_var = s->c.L;
    out->flags = sat ? PLUMB_EST_RANGE | PLUMB_EST_SATURATED : PLUMB_EST_RANGE;
}

void plumb_ekf_q31_step(plumb_ekf_q31 *s, int32_t code, plumb_estimate_q31 *out)
{
    plumb_ekf_core *c = &s->c;
    uint32_t sat = 0;
    const int64_t z = (int64_t)plumb_code_clamp(code, &sat) * 4294967296LL;
    const uint32_t clipped = sat;
    if (c->parked != 0u) {
        const float d = to_codes(z - s->x[0]); /* |z| < 2^55, |x| <= 2^60 */
        if (clipped != 0u || ekf_reenters(c, d) == 0) {
            parked_out(s, d, sat, out);
            return;
        }
        full_reset(s); /* back in the interval: a new run from here */
    }
    const int64_t r_prior = s->x[0]; /* alpha_r before this sample */
    ekf_rot r;
    ekf_rot_of(c, &r);
    ekf_phase_advance(c, &r); /* to this sample, by this step's rotation */
    /* predict: x+ = x + (F - I) x, F = Phi0 R(delta): the increment in
     * float (24 significant bits of a small number), added exactly */
    float fm[4];
    ekf_block(c, &r, fm);
    const float uf = to_codes(s->x[1]), vf = to_codes(s->x[2]);
    const float incu = fm[0] * uf + fm[1] * vf, incv = fm[2] * uf + fm[3] * vf;
    /* |x| <= 2^60 and |increment| <= 2^60: no overflow before the clamp */
    const int64_t up = s->x[1] + float_to_state(incu);
    const float upf = uf + incu, vpf = vf + incv; /* for the Jacobian */
    float K[4], S, invS;
    ekf_cov_step(c, &r, fm, upf, vpf, K, &S, &invS);
    /* |z| < 2^55, |x| <= 2^60, |up| < 2^61: |nu| < 2^62, no clamp needed */
    const int64_t nu = z - s->x[0] - up;
    const float nuf = to_codes(nu);
    const float y = nuf + to_codes(s->x[0] - s->y_ref); /* z - u(k|k-1) - y_ref */
    s->x[0] = clamp_state(s->x[0] + gain_times(K[0], nu));
    s->x[1] = clamp_state(up + float_to_state(K[1] * nuf));
    /* v: the prediction's and the update's increments in one */
    s->x[2] = clamp_state(s->x[2] + float_to_state(incv + K[2] * nuf));
    c->dw = ekf_clamp_dw(c, c->dw + K[3] * nuf);
    const float un = upf + K[1] * nuf, vn = vpf + K[2] * nuf;

    float mean = 0.0f;
    uint32_t flags;
    const int act = ekf_after(c, nuf, invS, y, un * un + vn * vn, &mean, &flags);
    if (act == EKF_RESTART) {
        s->x[0] = clamp_state(s->y_ref + float_to_state(mean)); /* no double: the ISR */
        s->y_ref = s->x[0];
    } else if (act == EKF_REOPEN) {
        s->y_ref = s->x[0];
    } else if (act == EKF_DIVERGED) {
        state_reset(s);
    } else {
        /* EKF_NONE: the state goes on */
    }
    if (!isfinite((c->dw + c->P[0]) + (c->P[4] + S))) { /* NaN and inf propagate */
        plumb_ekf_core_diverge(c);
        state_reset(s);
        flags = PLUMB_EST_DIVERGED;
    }
    float u_now = un, v_now = vn;
    if (act == EKF_DIVERGED || (flags & PLUMB_EST_DIVERGED)) {
        u_now = to_codes(s->x[1]);
        v_now = to_codes(s->x[2]);
    }
    const float au = u_now < 0.0f ? -u_now : u_now;
    if (!(au <= c->vmax) || (c->stable == 0u && clipped != 0u)) {
        flags = (flags & ~(uint32_t)PLUMB_EST_VALID) | PLUMB_EST_RANGE;
        if (c->stable == 0u) {
            ekf_park(c);
            s->x[0] = r_prior; /* held: alpha_r before the sample that left */
        }
    }
    out->alpha_r = to_q8(s->x[0], &sat);
    float ac, as;
    ekf_to_abs(c, u_now, v_now, &ac, &as);
    out->alpha_c = f_to_q8(ac, &sat);
    out->alpha_s = f_to_q8(as, &sat);
    out->innovation = f_to_q8(nuf, &sat);
    out->innov_var = S;
    /* a clipped input or output is never valid */
    out->flags = sat ? (flags & ~(uint32_t)PLUMB_EST_VALID) | PLUMB_EST_SATURATED : flags;
}

void plumb_ekf_q31_health(const plumb_ekf_q31 *s, plumb_ekf_health *h)
{
    plumb_ekf_core_health(&s->c, h);
}

int plumb_ekf_q31_cov_ok(const plumb_ekf_q31 *s) { return ekf_cov_ok(&s->c); }
