/*
 * The float32 range of what the sample path uses (private to the
 * firmware): the configuration is given in double, the estimators run in
 * float32, so every check of a value the ISR uses is made against these,
 * in the units the ISR holds it in (rad, rad^2; codes, codes^2 for the
 * fixed-point variants' float32 covariance).
 *
 * Finite: |v| <= FLT_MAX, so that (float)v is finite (no cast to a value
 * out of range).
 *
 * Variances of a float32 covariance recursion (sigma_0^2, P0, Q, the
 * validity threshold, the NLMS regulariser): within 2^-62 .. 2^62, so that
 * the product of two of them, which the U-D (Bierman) and Joseph updates
 * form (d0 L, d1 alpha0, P S^-1 P), stays a normal float32 with a factor
 * of 4 to spare at either end (FLT_MIN = 2^-126, FLT_MAX < 2^128). Q may
 * also be 0 (or below 2^-62: it then adds nothing, as Q = 0).
 *
 * State values (an initial state x0): |x| <= 2^31, so that its square (an
 * innovation squared, nu^2 / S) is a variance in that range.
 */
#ifndef PLUMB_F32_RANGE_H
#define PLUMB_F32_RANGE_H

#include <math.h>

#define PLUMB_F32_MAX 3.4028234663852886e38 /* FLT_MAX */
#define PLUMB_F32_MIN 1.1754943508222875e-38 /* FLT_MIN, the smallest normal */
#define PLUMB_F32_VAR_MIN 0x1p-62
#define PLUMB_F32_VAR_MAX 0x1p62
#define PLUMB_F32_STATE_MAX 0x1p31

/* finite as a float32 (false for NaN) */
static inline int plumb_f32_finite(double v) { return fabs(v) <= PLUMB_F32_MAX; }
/* > 0 and a normal float32 (a tolerance, a time step) */
static inline int plumb_f32_pos(double v) { return v >= PLUMB_F32_MIN && v <= PLUMB_F32_MAX; }
/* a variance of a float32 recursion (> 0) */
static inline int plumb_f32_var(double v) { return v >= PLUMB_F32_VAR_MIN && v <= PLUMB_F32_VAR_MAX; }
/* a process noise: 0 .. PLUMB_F32_VAR_MAX */
static inline int plumb_f32_q(double v) { return v >= 0.0 && v <= PLUMB_F32_VAR_MAX; }
/* a state value */
static inline int plumb_f32_state(double v) { return fabs(v) <= PLUMB_F32_STATE_MAX; }

#endif /* PLUMB_F32_RANGE_H */
