/*
 * plumb: sliding-window least squares with precomputed coefficients
 * (ALGORITHMS.md section 3).
 *
 * Design (at `_init`, double precision): the design matrix H (K x 3) has
 * columns 1, e^{-xi tau} cos(w1 tau), e^{-xi tau} sin(w1 tau) (ch/sh when
 * unstable) over the window's sample times. It is built on a time axis
 * centred on the window (best conditioned), solved through the 3x3 Gram
 * matrix by Cholesky, and the oscillation rows are then mapped to the
 * newest sample's local (u, v) (see osc.h). Coefficient j = 0 multiplies
 * the oldest sample, j = K-1 the newest.
 *
 * Per sample: one delay-line push and three K-tap dot products, then the
 * time-origin rotation of osc.h. `valid` once K samples have been seen.
 */
#ifndef PLUMB_LSQ_H
#define PLUMB_LSQ_H

#include "plumb/dline.h"
#include "plumb/fixed.h"
#include "plumb/osc.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    plumb_model_config model;
    uint32_t window;   /**< K, 4..PLUMB_MAX_WINDOW */
} plumb_lsq_config;

/** What the design knows besides the coefficients. */
typedef struct {
    double crb_factor;  /**< [(H^T H)^-1]_11: var(alpha_r) = sigma_0^2 * this */
    double rcond;       /**< smallest/largest Cholesky pivot^2 of H^T H */
} plumb_lsq_design_info;

/** Validate a config (model and window) without designing. */
plumb_status plumb_lsq_config_validate(const plumb_lsq_config *cfg);

/**
 * Design the coefficients in double precision into coef[3*K]:
 * rows l_r, l_u, l_v, each K long. `info` may be NULL.
 * PLUMB_ERR_SINGULAR when H^T H has rcond < 1e-12.
 */
plumb_status plumb_lsq_design_f64(const plumb_lsq_config *cfg, double *coef,
                                  plumb_lsq_design_info *info);
/** Run the design's checks (and fill info) without writing coefficients. */
plumb_status plumb_lsq_design_check(const plumb_lsq_config *cfg, plumb_lsq_design_info *info);

/** The same, rounded to float32 (no double array needed). */
plumb_status plumb_lsq_design_f32(const plumb_lsq_config *cfg, float *coef,
                                  plumb_lsq_design_info *info);

/** Bound on sum_j |coef_j| (2^39): times |code| <= 2^23 stays below 2^62. */
#define PLUMB_Q31_SUM_BITS 39

/**
 * The fixed-point design: coef[m*K + j] = l_m[j] * 2^shift[m], rounded,
 * with per-row exponents as large as |coef| <= max_abs - 2 and
 * sum_j |coef| <= 2^39 - K allow (so a K-tap dot product with 24-bit
 * codes is exact in int64). The rounding residual of each row's sum is
 * moved onto the coefficients rounded furthest, so that the DC gains are
 * exact: sum(coef_r) = 2^shift[0], sum(coef_u) = sum(coef_v) = 0.
 * PLUMB_ERR_FIXED when a row's exponent would be below 9 (coefficients
 * too large for the format) or max_abs < 1024.
 */
plumb_status plumb_lsq_design_q31(const plumb_lsq_config *cfg, int32_t max_abs, int32_t *coef,
                                  uint8_t shift[3], plumb_lsq_design_info *info);

typedef struct {
    plumb_lsq_config cfg;
    plumb_lsq_design_info info;
    plumb_dline_f32 dl;
    plumb_osc_ref ref;
    PLUMB_ALIGN64 float coef[3u * PLUMB_MAX_WINDOW]; /**< l_r | l_u | l_v, K each */
} plumb_lsq_f32;

plumb_status plumb_lsq_f32_init(plumb_lsq_f32 *s, const plumb_lsq_config *cfg);
/** Empty the window and return to sample 0; coefficients are kept. */
void plumb_lsq_f32_reset(plumb_lsq_f32 *s);
/** One sample (rad) in, one estimate out. */
void plumb_lsq_f32_step(plumb_lsq_f32 *s, float angle, plumb_estimate *out);

/*
 * lsq-q31: the same estimator in integers (fixed.h formats). Input: an ADC
 * code (saturated to 24 bits); the K-tap dot products are exact int64 sums
 * of code * coef (no rounding, no overflow by the design's bound); each
 * output is rounded once, y / 2^(shift - 8), to codes * 2^-8, and (u, v)
 * are rotated to t = 0 with the integer sincos. Error against the float64
 * estimator: coefficient rounding (<= 2^-shift-1 each, DC exact) plus one
 * output rounding (2^-9 LSB); measured in docs/fixed-point.md.
 */
typedef struct {
    plumb_lsq_config cfg;
    plumb_lsq_design_info info;
    plumb_dline_q31 dl;
    plumb_osc_ref ref;
    uint8_t shift[3];
    PLUMB_ALIGN64 int32_t coef[3u * PLUMB_MAX_WINDOW]; /**< l_r | l_u | l_v * 2^shift */
} plumb_lsq_q31;

plumb_status plumb_lsq_q31_init(plumb_lsq_q31 *s, const plumb_lsq_config *cfg);
void plumb_lsq_q31_reset(plumb_lsq_q31 *s);
void plumb_lsq_q31_step(plumb_lsq_q31 *s, int32_t code, plumb_estimate_q31 *out);

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_LSQ_H */
