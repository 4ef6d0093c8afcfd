#include "plumb/osc.h"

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
    plumb_osc_ref_reset(r);
}

void plumb_osc_ref_reset(plumb_osc_ref *r)
{
    r->phase = r->phase0;
    r->n = 0;
}

void plumb_osc_ref_advance(plumb_osc_ref *r)
{
    r->phase += r->inc;
    r->n++;
}

/* cos/sin (stable) or ch/sh (unstable) of w1*t_n. */
static void ref_cs(const plumb_osc_ref *r, float *c, float *s)
{
    if (r->eq == PLUMB_EQ_STABLE) {
        /* Signed top 32 bits: angle in [-pi, pi). */
        const float a = (float)(int32_t)(uint32_t)(r->phase >> 32) *
                        (float)(PLUMB_TWO_PI / 4294967296.0);
        *c = cosf(a);
        *s = sinf(a);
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
