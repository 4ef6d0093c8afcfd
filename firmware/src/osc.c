#include "plumb/osc.h"

#include "plumb/fixed.h"

#include <math.h>

#define PLUMB_TWO_PI 6.283185307179586476925286766559

double plumb_model_w1(const plumb_model_config *m)
{
    const double w = m->omega_rad_s, xi = m->xi_per_s;
    return m->equilibrium == PLUMB_EQ_STABLE ? sqrt(w * w - xi * xi)
                                             : sqrt(w * w + xi * xi);
}

/* Fraction of a turn, [0, 1), as a 64-bit phase word. */
static uint64_t turns_to_phase(double angle_rad)
{
    double turns = angle_rad / PLUMB_TWO_PI;
    turns -= floor(turns);
    /* 2^64 * turns: split to keep the 53-bit mantissa exact. */
    double hi = floor(turns * 4294967296.0);
    double lo = (turns * 4294967296.0 - hi) * 4294967296.0;
    return ((uint64_t)hi << 32) + (uint64_t)lo;
}

void plumb_osc_ref_init(plumb_osc_ref *r, const plumb_model_config *m)
{
    const double w1 = plumb_model_w1(m);
    r->eq = m->equilibrium;
    r->inc = turns_to_phase(w1 * m->dt_s);
    r->phase0 = turns_to_phase(w1 * m->t0_s);
    r->w1dt = (float)(w1 * m->dt_s);
    r->w1t0 = (float)(w1 * m->t0_s);
    r->gp = exp(w1 * m->dt_s);
    r->gm = exp(-w1 * m->dt_s);
    r->ep0 = exp(w1 * m->t0_s);
    r->em0 = exp(-w1 * m->t0_s);
    plumb_osc_ref_reset(r);
}

void plumb_osc_ref_reset(plumb_osc_ref *r)
{
    r->phase = r->phase0;
    r->n = 0;
    r->ep = r->ep0;
    r->em = r->em0;
}

void plumb_osc_ref_advance(plumb_osc_ref *r)
{
    r->phase += r->inc;
    r->n++;
    if (r->eq != PLUMB_EQ_STABLE) {
        r->ep *= r->gp;
        r->em *= r->gm;
    }
}

/* cos/sin (stable) or ch/sh (unstable) of w1*t_n. */
static void ref_cs(const plumb_osc_ref *r, float *c, float *s)
{
    if (r->eq == PLUMB_EQ_STABLE) {
        int32_t ci, si;
        plumb_sincos_q31((uint32_t)(r->phase >> 32), &ci, &si);
        *c = (float)ci * 0x1p-31f;
        *s = (float)si * 0x1p-31f;
    } else {
        const float a = r->w1t0 + r->w1dt * (float)r->n;
        const float e = expf(a), ie = 1.0f / e;
        *c = 0.5f * (e + ie);
        *s = 0.5f * (e - ie);
    }
}

void plumb_osc_ref_to_abs(const plumb_osc_ref *r, float u, float v,
                          float *alpha_c, float *alpha_s)
{
    float c, s;
    ref_cs(r, &c, &s);
    if (r->eq == PLUMB_EQ_STABLE) {
        *alpha_c = u * c - v * s;
        *alpha_s = u * s + v * c;
    } else {
        *alpha_c = u * c - v * s;
        *alpha_s = v * c - u * s;
    }
}

void plumb_osc_ref_to_local(const plumb_osc_ref *r, float alpha_c,
                            float alpha_s, float *u, float *v)
{
    float c, s;
    ref_cs(r, &c, &s);
    if (r->eq == PLUMB_EQ_STABLE) {
        *u = alpha_c * c + alpha_s * s;
        *v = alpha_s * c - alpha_c * s;
    } else {
        *u = alpha_c * c + alpha_s * s;
        *v = alpha_c * s + alpha_s * c;
    }
}

static int32_t sat_double(double x, uint32_t *sat)
{
    const double y = floor(x + 0.5);
    if (!(y < 2147483647.0 && y > -2147483648.0)) {
        *sat = 1u;
        return y > 0.0 ? INT32_MAX : INT32_MIN; /* NaN cannot occur: finite inputs */
    }
    return (int32_t)y;
}

void plumb_osc_ref_to_abs_q31(const plumb_osc_ref *r, int32_t u, int32_t v,
                              int32_t *alpha_c, int32_t *alpha_s, uint32_t *sat)
{
    if (r->eq == PLUMB_EQ_STABLE) {
        int32_t c, s;
        plumb_sincos_q31((uint32_t)(r->phase >> 32), &c, &s);
        *alpha_c = plumb_round_sat32((int64_t)u * c - (int64_t)v * s, 31u, sat);
        *alpha_s = plumb_round_sat32((int64_t)u * s + (int64_t)v * c, 31u, sat);
    } else {
        const double ch = 0.5 * (r->ep + r->em), sh = 0.5 * (r->ep - r->em);
        *alpha_c = sat_double((double)u * ch - (double)v * sh, sat);
        *alpha_s = sat_double((double)v * ch - (double)u * sh, sat);
    }
}

void plumb_osc_ref_to_local_q31(const plumb_osc_ref *r, int32_t alpha_c,
                                int32_t alpha_s, int32_t *u, int32_t *v, uint32_t *sat)
{
    if (r->eq == PLUMB_EQ_STABLE) {
        int32_t c, s;
        plumb_sincos_q31((uint32_t)(r->phase >> 32), &c, &s);
        *u = plumb_round_sat32((int64_t)alpha_c * c + (int64_t)alpha_s * s, 31u, sat);
        *v = plumb_round_sat32((int64_t)alpha_s * c - (int64_t)alpha_c * s, 31u, sat);
    } else {
        const double ch = 0.5 * (r->ep + r->em), sh = 0.5 * (r->ep - r->em);
        *u = sat_double((double)alpha_c * ch + (double)alpha_s * sh, sat);
        *v = sat_double((double)alpha_c * sh + (double)alpha_s * ch, sat);
    }
}
