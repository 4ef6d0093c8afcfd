/*
 * plumb: discrete Kalman filter of the pendulum state (ALGORITHMS.md s. 2).
 *
 * State x = [alpha_r, x2, x3], measurement z = C x + v, C = [1 1 0],
 * var(v) = L = sigma_0^2.
 *   Form 1 (quadrature): x2 = alpha_v, x3 = (alpha_v' + xi alpha_v)/w1;
 *     Phi = e^{-xi dt} [[c, s], [-s, c]] (stable, c = cos w1dt, s = sin)
 *     Phi = e^{-xi dt} [[ch, sh], [sh, ch]] (unstable).
 *   Form 2 (ODE): x2 = alpha_v, x3 = alpha_v' (rad/s);
 *     Phi = expm(A dt), A = [[0,1],[-/+w^2, -2 xi]], in closed form.
 *   With xi = 0 both reduce to the matrices of ALGORITHMS.md; the alpha_r
 *   element of Phi is 1.
 *
 * Q (diagonal, per sample, in state units^2) is process noise. Q = 0 is the
 * source method: the gain decays to zero and the filter stops following
 * changes. Default (plumb_kf_config_default): every state's q chosen so
 * that the steady-state memory is about `memory` samples:
 *     q_r = q_v = sigma_0^2 * (2/memory)^2
 * (form 2: q_3 = q_v * w1^2, the same in alpha_v'/w1 units).
 *
 * Numerics (float32): the covariance is held factorised, P = U D U^T (U
 * unit upper triangular, D diagonal), updated by Thornton's weighted
 * Gram-Schmidt (time) and Bierman's scalar update (measurement): P stays
 * symmetric positive definite by construction, and the factors carry the
 * square root of P's condition number, so float32 rounding moves the
 * gains far less than a P recursion does (the start-up, where P0 cancels
 * against L, and a wrong model, where the gains multiply large
 * innovations: within 0.01 of the bound of the float64 twin where the P
 * form drifted 0.2-0.5, docs/estimators.md). alpha_r is held as an unevaluated sum hi + lo
 * (compensated update, Fast2Sum) so that increments far below an ulp of
 * alpha_r are not lost when the gain becomes small (Q = 0, long runs).
 *
 * Steady state: the covariance recursion depends on nothing but P. Once a
 * step moves no factor by more than 2^-21 (D relative to itself, U
 * absolutely; a few float32 ulps: it has converged as far as float32 can resolve, and then sits on
 * its fixed point or cycles between neighbouring floats), the filter keeps
 * that step's gains and stops updating the factors (flag `steady`): the gains are
 * then within ~1e-5 (relative) of their limit, at a fraction of the cost.
 * With Q > 0 this happens after a few memories; with Q = 0, P keeps
 * shrinking and the full update runs every sample. reset() clears it.
 *
 * The first updates cancel P0 against L: float32 keeps about
 * 7 - log10(P0/L) digits there, so P0 is limited to
 * P0 <= PLUMB_KF_MAX_P0_RATIO * sigma_0^2 per state (in alpha_v units), which
 * is also the default. A prior that is too narrow for the true start-up
 * error costs a short transient only: the data outweigh P0 within a few
 * dozen samples (see docs/estimators.md).
 *
 * Output: alpha_r = hi + lo; (u, v) = (x2, x3) in form 1,
 * (x2, (x3 + xi x2)/w1) in form 2, referenced to t = 0 as in osc.h.
 * `valid` once sqrt(P_rr) <= valid_std (default sigma_0).
 */
#ifndef PLUMB_KF_H
#define PLUMB_KF_H

#include "plumb/fixed.h"
#include "plumb/osc.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Largest P0 / sigma_0^2 the float32 filter accepts (and the default). */
#define PLUMB_KF_MAX_P0_RATIO 1e4

typedef enum {
    PLUMB_KF_FORM_QUADRATURE = 1,
    PLUMB_KF_FORM_ODE = 2
} plumb_kf_form;

typedef struct {
    plumb_model_config model;
    plumb_kf_form form;
    double sigma0;     /**< angle-sensor noise RMS, rad (> 0) */
    double x0[3];      /**< initial state (state units) */
    double p0[3];      /**< P0 diagonal, state units^2 (> 0, see above) */
    double q[3];       /**< Q diagonal per sample, state units^2 (0 .. sigma0^2 in alpha_v units) */
    double valid_std;  /**< valid once sqrt(P_rr) <= this, rad (> 0) */
} plumb_kf_config;

/**
 * Defaults for everything but the model and form: x0 = 0,
 * P0 = (100 sigma_0)^2 each (form 2: times w1^2 for x3), Q for a memory of
 * `memory` samples (see above; memory 0 gives Q = 0), valid_std = sigma_0.
 */
void plumb_kf_config_default(plumb_kf_config *cfg, const plumb_model_config *m,
                             plumb_kf_form form, double sigma0, uint32_t memory);

/** Validate without building; the same checks as `_init`. */
plumb_status plumb_kf_config_validate(const plumb_kf_config *cfg);

/** The 2x2 oscillator block of Phi in double (row major), for references. */
void plumb_kf_phi2(const plumb_kf_config *cfg, double phi2[4]);

typedef struct {
    plumb_kf_config cfg;
    float phi[4];       /**< oscillator block of Phi, row major */
    float q[3];
    float L;            /**< sigma_0^2 */
    float v_scale;      /**< form 2: 1/w1; form 1: 1 */
    float v_mix;        /**< form 2: xi/w1; form 1: 0 */
    float valid_var;    /**< valid_std^2 */
    /* state */
    float xr_hi, xr_lo; /**< alpha_r as hi + lo */
    float x2, x3;
    float ud[6];        /**< P = U D U^T: U01 U02 U12 D0 D1 D2 (plumb_kf_covariance) */
    plumb_osc_ref ref;
    uint32_t steady;    /**< bit 31: the gains are steady (see above); low bits: steps */
    float kg[3], S;     /**< its gains and innovation variance, once steady */
} plumb_kf_f32;

plumb_status plumb_kf_f32_init(plumb_kf_f32 *s, const plumb_kf_config *cfg);
/** Back to x0, P0 and sample 0. */
void plumb_kf_f32_reset(plumb_kf_f32 *s);
void plumb_kf_f32_step(plumb_kf_f32 *s, float angle, plumb_estimate *out);
/** 1 when the U-D factors are healthy (D positive and finite, U finite: P
 *  symmetric positive definite), 0 when the filter must be reset; the app
 *  checks it after every step (docs/faults.md). */
int plumb_kf_f32_cov_ok(const plumb_kf_f32 *s);
/** The covariance P = U D U^T (P00 P01 P02 P11 P12 P22) from a filter's
 *  factors (`ud` of plumb_kf_f32 or plumb_kf_q31: rad^2 or codes^2). */
void plumb_kf_covariance(const float ud[6], double P[6]);

/*
 * kf-q31: float32 covariance, fixed-point state.
 *
 * What limits a float32 filter at full scale is the state, not the
 * covariance: alpha_r and the oscillator states near 2^23 codes keep 24
 * bits, so their rotation and their small gain-times-innovation updates
 * round at ~0.5 LSB. The gains only need relative precision, which float32
 * has. So:
 *   - the covariance recursion is kf-f32's (U-D factors, float32, shared
 *     code, IEEE basic operations only: bit-identical on board and host),
 *     in codes^2 and, for form 2, in the scaled state x3' = x3 / w1;
 *   - the state is int64 in codes with 32 fractional bits ("Q31.32");
 *   - x2, x3 rotate by Phi held as "integer + residual": each element is
 *     b + m 2^-sh with b in {-1, 0, 1} and the residual's mantissa m
 *     normalised to 30 bits, so cos(w1 dt) ~ 1 - 1e-4 keeps 30 significant
 *     bits of 1 - cos (an absolute error ~1e-14, against 2^-31 in plain Q30
 *     and 2^-25 in float32: at full-scale amplitude 2^23 codes that is the
 *     difference between 1e-7 and 0.004 LSB of rotation error per sample);
 *   - the update x += K nu multiplies nu by the float gain's exact 24-bit
 *     significand and shifts by its exponent (no rounding of K).
 *   Products are 64 x 32 bit (plumb_mul_shift). States are clamped to
 *   +-2^28 codes (32 times full scale), which keeps them within int64.
 * Cost: the float covariance (about 60 flops) plus 8 64x32 products.
 * Outputs in codes * 2^-8 (fixed.h); innov_var in codes^2.
 * Constants: Phi (scaled) and xi/w1 must be below 1.5 in magnitude, else
 * PLUMB_ERR_FIXED. x0, P0, Q, sigma_0, valid_std are in the config's rad
 * units and converted with `lsb_rad`.
 */
/** A constant b + m 2^-sh (see kf-q31 above). */
typedef struct {
    int32_t m;
    int8_t b;
    uint8_t sh;
} plumb_kf_q31_coef;

typedef struct {
    plumb_kf_config cfg;
    plumb_kf_q31_coef phi[4]; /**< oscillator block of Phi (scaled) */
    plumb_kf_q31_coef v_mix;  /**< form 2: xi/w1; form 1: 0 */
    float fphi[4];      /**< the same in float, for the covariance */
    float q[3];         /**< codes^2 */
    float L, valid_var; /**< codes^2 */
    int64_t x[3];       /**< alpha_r, x2, x3 (scaled): codes * 2^-32 */
    int64_t x0[3];      /**< x0, same format */
    float p0[3];        /**< P0 diagonal, codes^2 */
    float ud[6];        /**< P = U D U^T in codes^2, as plumb_kf_f32's */
    plumb_osc_ref ref;
    uint32_t steady;
    float kg[3], S;
} plumb_kf_q31;

plumb_status plumb_kf_q31_init(plumb_kf_q31 *s, const plumb_kf_config *cfg, double lsb_rad);
void plumb_kf_q31_reset(plumb_kf_q31 *s);
void plumb_kf_q31_step(plumb_kf_q31 *s, int32_t code, plumb_estimate_q31 *out);
/** As plumb_kf_f32_cov_ok, for kf-q31's float32 factors (codes^2). */
int plumb_kf_q31_cov_ok(const plumb_kf_q31 *s);

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_KF_H */
