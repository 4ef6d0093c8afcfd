#include "plumb/ekf.h"

#include <math.h>
#include <stddef.h>

#include "ekf_core.h"
#include "fsum.h"
#include "main_loop.h"

PLUMB_MAIN_LOOP
plumb_status plumb_ekf_f32_init(plumb_ekf_f32 *s, const plumb_ekf_config *cfg)
{
    if (s == NULL) { return PLUMB_ERR_NULL; }
    const plumb_status st = plumb_ekf_config_validate(cfg);
    if (st != PLUMB_OK) { return st; }
    s->cfg = *cfg;
    s->x0f[0] = (float)cfg->x0[0];
    s->x0f[1] = (float)(cfg->x0[0] - (double)s->x0f[0]);
    s->x0f[2] = (float)cfg->x0[1];
    s->x0f[3] = (float)cfg->x0[2];
    plumb_ekf_core_init(&s->c, cfg, 1.0);
    plumb_ekf_f32_reset(s);
    return PLUMB_OK;
}

static void state_reset(plumb_ekf_f32 *s)
{
    s->xr_hi = s->x0f[0];
    s->xr_lo = s->x0f[1];
    s->u = s->x0f[2];
    s->v = s->x0f[3];
    s->y_ref = s->xr_hi;
}

static void full_reset(plumb_ekf_f32 *s)
{
    state_reset(s);
    plumb_ekf_core_reset(&s->c);
}

void plumb_ekf_f32_reset(plumb_ekf_f32 *s)
{
    /* parked (unstable, out of range): the new run starts when the angle
     * is back (ekf.h "Range"), not at a reset (the app's restart after
     * rejected samples: an element beyond the converter's rails) */
    if (s->c.parked == 0u) { full_reset(s); }
}

/* Parked (unstable, out of range): the state held and shown with RANGE. */
static void parked_out(const plumb_ekf_f32 *s, float z_minus_r, plumb_estimate *out)
{
    out->alpha_r = s->xr_hi + s->xr_lo;
    ekf_to_abs(&s->c, s->u, s->v, &out->alpha_c, &out->alpha_s);
    out->innovation = z_minus_r;
    out->innov_var = s->c.L;
    out->flags = PLUMB_EST_RANGE;
}

void plumb_ekf_f32_step(plumb_ekf_f32 *s, float z, plumb_estimate *out)
{
    plumb_ekf_core *c = &s->c;
    if (c->parked != 0u) {
        const float d = (z - s->xr_hi) - s->xr_lo;
        if (ekf_reenters(c, d) == 0) {
            parked_out(s, d, out);
            return;
        }
        full_reset(s); /* back in the interval: a new run from here */
    }
    const float r_hi = s->xr_hi, r_lo = s->xr_lo; /* alpha_r before this sample */
    ekf_rot r;
    ekf_rot_of(c, &r);
    ekf_phase_advance(c, &r); /* to this sample, by this step's rotation */
    /* predict: x+ = x + (F - I) x, F = Phi0 R(delta) */
    float fm[4];
    ekf_block(c, &r, fm);
    const float up = s->u + (fm[0] * s->u + fm[1] * s->v);
    const float vp = s->v + (fm[2] * s->u + fm[3] * s->v);
    float K[4], S, invS;
    ekf_cov_step(c, &r, fm, up, vp, K, &S, &invS);
    const float y = (z - s->y_ref) - up; /* z - u(k|k-1) - y_ref */
    const float nu = ((z - s->xr_hi) - s->xr_lo) - up;
    plumb_fsum_add(&s->xr_hi, &s->xr_lo, K[0] * nu); /* alpha_r += K0 nu, compensated */
    s->u = up + K[1] * nu;
    s->v = vp + K[2] * nu;
    c->dw = ekf_clamp_dw(c, c->dw + K[3] * nu);

    float mean = 0.0f;
    uint32_t flags;
    const int act = ekf_after(c, nu, invS, y, s->u * s->u + s->v * s->v, &mean, &flags);
    if (act == EKF_RESTART) {
        const float nr = s->y_ref + mean;
        s->xr_hi = nr;
        s->xr_lo = 0.0f;
        s->y_ref = nr;
    } else if (act == EKF_REOPEN) {
        s->y_ref = s->xr_hi;
    } else if (act == EKF_DIVERGED) {
        state_reset(s);
    } else {
        /* EKF_NONE: the state goes on */
    }
    const float ar = s->xr_hi + s->xr_lo;
    if (!isfinite((ar + s->u) + (s->v + c->dw) + c->P[0])) { /* NaN and inf propagate */
        plumb_ekf_core_diverge(c);
        state_reset(s);
        flags = PLUMB_EST_DIVERGED;
    }
    const float au = s->u < 0.0f ? -s->u : s->u;
    float ar_out = ar;
    if (!(au <= c->vmax)) {
        flags = (flags & ~(uint32_t)PLUMB_EST_VALID) | PLUMB_EST_RANGE;
        if (c->stable == 0u) {
            /* held: alpha_r before the sample that left (the update by a
             * sample beyond the model, a glitch say, is not kept) */
            ekf_park(c);
            s->xr_hi = r_hi;
            s->xr_lo = r_lo;
            ar_out = r_hi + r_lo;
        }
    }
    out->alpha_r = ar_out;
    ekf_to_abs(c, s->u, s->v, &out->alpha_c, &out->alpha_s);
    out->innovation = nu;
    out->innov_var = S;
    out->flags = flags;
}

void plumb_ekf_f32_health(const plumb_ekf_f32 *s, plumb_ekf_health *h)
{
    plumb_ekf_core_health(&s->c, h);
}

int plumb_ekf_f32_cov_ok(const plumb_ekf_f32 *s) { return ekf_cov_ok(&s->c); }
