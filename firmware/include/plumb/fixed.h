/*
 * plumb: fixed-point formats and helpers shared by the *_q31 estimators
 * (docs/fixed-point.md has the whole picture).
 *
 * Input: the angle sensor's signed 24-bit ADC code, carried in an int32.
 * The estimators accept any int32 and saturate it to the converter's range
 * [PLUMB_CODE_MIN, PLUMB_CODE_MAX] (flag PLUMB_EST_SATURATED), so
 * INT32_MIN/MAX and out-of-range codes are defined inputs.
 *
 * Output (alpha_r, alpha_c, alpha_s, innovation): "Q31 of full scale",
 * i.e. ADC codes with 8 fractional bits (value = q / 256 LSB, one unit =
 * 1/256 LSB, the full int32 range = the converter's +-2^23 codes). Results
 * beyond full scale saturate to INT32_MIN/MAX (flag PLUMB_EST_SATURATED);
 * rounding is to nearest, ties toward +infinity (plumb_round_shift64).
 *
 * Internally: integer codes are exact; products are 32x32 -> 64 bit;
 * accumulations are 64 bit with a bound proven at `_init` (no overflow is
 * possible, see each estimator's header).
 */
#ifndef PLUMB_FIXED_H
#define PLUMB_FIXED_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define PLUMB_CODE_BITS 24
#define PLUMB_CODE_MAX ((int32_t)8388607)  /* 2^(PLUMB_CODE_BITS - 1) - 1 */
#define PLUMB_CODE_MIN ((int32_t)-8388608) /* -2^(PLUMB_CODE_BITS - 1) */
/** Fractional bits of the outputs (Q31 of full scale = codes * 2^8). */
#define PLUMB_Q_FRAC 8u

/** A fixed-point estimate: what every *_q31 `_step` produces. */
typedef struct {
    int32_t alpha_r;     /**< steady deflection, codes * 2^-8 */
    int32_t alpha_c;     /**< cosine amplitude, codes * 2^-8 (t = 0) */
    int32_t alpha_s;     /**< sine amplitude, codes * 2^-8 (t = 0) */
    int32_t innovation;  /**< Kalman: z - C x(k|k-1), codes * 2^-8; others 0 */
    float innov_var;     /**< Kalman: C P C^T + L, codes^2; others 0 */
    uint32_t flags;      /**< PLUMB_EST_* (types.h) */
} plumb_estimate_q31;

/** Saturate a 64-bit value to int32. */
static inline int32_t plumb_sat32(int64_t x)
{
    return x > INT32_MAX ? INT32_MAX : (x < INT32_MIN ? INT32_MIN : (int32_t)x);
}

/** Saturate a code to the converter's range; *sat |= 1 when it clipped. */
static inline int32_t plumb_code_clamp(int32_t c, uint32_t *sat)
{
    if (c > PLUMB_CODE_MAX) { *sat = 1u; return PLUMB_CODE_MAX; }
    if (c < PLUMB_CODE_MIN) { *sat = 1u; return PLUMB_CODE_MIN; }
    return c;
}

/**
 * x / 2^s rounded to nearest (ties toward +infinity), 1 <= s <= 62.
 * Exact for every int64 x except within 2^(s-1) of INT64_MAX, which no
 * caller reaches (their bounds are below 2^62).
 */
static inline int64_t plumb_round_shift64(int64_t x, unsigned s)
{
    return (x + ((int64_t)1 << (s - 1u))) >> s; /* arithmetic shift (C11 impl.-defined, */
}                                               /* arithmetic on every supported compiler) */

/**
 * x / 2^s rounded (plumb_round_shift64), then saturated to int32;
 * *sat |= 1 when it clipped. The one rounding of every fixed-point output.
 */
static inline int32_t plumb_round_sat32(int64_t x, unsigned s, uint32_t *sat)
{
    const int64_t q = plumb_round_shift64(x, s);
    const int32_t r = plumb_sat32(q);
    if (r != q) { *sat = 1u; }
    return r;
}

/**
 * (x * p) / 2^sh for a 64-bit x, an int32 p and 1 <= sh <= 62, saturated
 * to +-2^62. Rounded to nearest for sh <= 32; for sh > 32 the error is
 * below one unit of the result. Requires |x| < 2^61.
 */
static inline int64_t plumb_mul_shift(int64_t x, int32_t p, unsigned sh)
{
    const int64_t lim62 = (int64_t)1 << 62;
    const int64_t hi = x >> 32;
    const uint32_t lo = (uint32_t)((uint64_t)x & 0xFFFFFFFFu);
    const int64_t hp = hi * p;              /* |.| < 2^60 */
    const int64_t lp = (int64_t)lo * p;     /* |.| < 2^63 */
    if (sh <= 32u) {
        const int64_t lim = (int64_t)1 << (30u + sh);
        if (hp >= lim) { return lim62; }
        if (hp <= -lim) { return -lim62; }
        return hp * ((int64_t)1 << (32u - sh)) + plumb_round_shift64(lp, sh);
    }
    return plumb_round_shift64(hp + (lp >> 32), sh - 32u);
}

/**
 * Integer sine and cosine of a phase (one turn = 2^32), Q31, saturated to
 * +-(2^31 - 1). Quarter-wave table of 257 entries and a third-order Taylor
 * step from the nearest entry, all in integers: error at most 3 * 2^-31
 * (tested against double), and bit-identical on every target.
 */
void plumb_sincos_q31(uint32_t phase, int32_t *c, int32_t *s);

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_FIXED_H */
