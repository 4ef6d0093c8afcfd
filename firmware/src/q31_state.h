/*
 * The int64 "Q31.32" state arithmetic shared by kf-q31 and ekf-q31
 * (private to the firmware): states in ADC codes with 32 fractional bits,
 * constants as integer + normalised residual, float gains applied through
 * their exact significands. Integer operations only (and IEEE bit
 * inspection), so the same on every target.
 */
#ifndef PLUMB_Q31_STATE_H
#define PLUMB_Q31_STATE_H

#include <math.h>
#include <stdint.h>
#include <string.h>

#include "plumb/fixed.h"
#include "plumb/kf.h"

#define STATE_LIMIT ((int64_t)0x1000000000000000) /* 2^60: 2^28 codes in Q.32 */

/* v = b + m 2^-sh, |v| < 1.5, the residual's mantissa normalised to 30 bits. */
static inline int split_coef(double v, plumb_kf_q31_coef *c)
{
    if (!(fabs(v) < 1.5)) { return -1; }
    const double b = floor(v + 0.5), r = v - b; /* |r| <= 1/2 */
    int e = 0;                                  /* |r| < 2^-e */
    while (e < 32 && fabs(r) < ldexp(1.0, -(e + 1))) { e++; }
    c->b = (int8_t)b;
    c->sh = (uint8_t)(30 + e);
    c->m = (int32_t)floor(ldexp(r, 30 + e) + 0.5); /* |m| <= 2^30 */
    return 0;
}

static inline int64_t mul_coef(int64_t x, const plumb_kf_q31_coef *c)
{
    return (c->b == 0 ? 0 : (c->b > 0 ? x : -x)) + plumb_mul_shift(x, c->m, c->sh);
}

static inline int64_t to_state(double codes)
{
    const double v = codes * 4294967296.0;
    if (!(v < 0x1p60)) { return STATE_LIMIT; }
    if (!(v > -0x1p60)) { return -STATE_LIMIT; }
    return (int64_t)v;
}

static inline int64_t clamp_state(int64_t v)
{
    return v > STATE_LIMIT ? STATE_LIMIT : (v < -STATE_LIMIT ? -STATE_LIMIT : v);
}

/* K nu with the float gain taken exactly: K = +-M 2^(E - 150) with the
 * 24-bit significand M and the biased exponent E of its IEEE bits, so the
 * product is nu * M, rounded once by the shift (plumb_mul_shift). Early
 * gains far above 1 (x3 from two samples) and late ones far below (Q = 0)
 * both keep all 24 bits; no float rounding, the same on every target. */
static inline int64_t gain_times(float k, int64_t nu)
{
    uint32_t b;
    (void)memcpy(&b, &k, sizeof b);
    const uint32_t ex = (b >> 23) & 0xFFu;
    if (ex == 0u || ex == 0xFFu) { return 0; } /* zero/subnormal; inf/NaN cannot arise */
    const int32_t m = (int32_t)((b & 0x7FFFFFu) | 0x800000u);
    const int sh = 150 - (int)ex;
    if (sh > 62) { return 0; }
    if (sh < 1) { return (b >> 31) != 0u ? -((int64_t)1 << 62) : ((int64_t)1 << 62); }
    return plumb_mul_shift(nu, (b >> 31) != 0u ? -m : m, (unsigned)sh);
}


/* Q31.32 state -> codes * 2^-8 (the outputs), rounded, saturated. */
static inline int32_t to_q8(int64_t x, uint32_t *sat)
{
    return plumb_round_sat32(x, 32u - PLUMB_Q_FRAC, sat);
}

#endif /* PLUMB_Q31_STATE_H */
