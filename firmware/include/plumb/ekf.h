/*
 * plumb: extended Kalman filter that tracks the natural frequency
 * (ALGORITHMS.md s. 6), with a step detector and a health monitor.
 *
 * State x = [alpha_r, u, v, w] in quadrature form, the damping rate xi
 * known (config): u = alpha_v, v = (alpha_v' + xi alpha_v) / w1,
 * w1 = sqrt(w^2 - xi^2) (stable) or sqrt(w^2 + xi^2) (unstable).
 * Per sample, with theta = w1 dt and d = e^{-xi dt}:
 *   stable:   [u v]+ = d [[cos, sin], [-sin, cos]] [u v]
 *   unstable: [u v]+ = d [[ch, sh], [sh, ch]] [u v]
 * alpha_r and w are random walks (variances q_r, q_w per sample).
 * Measurement z = alpha_r + u + noise (sigma_0), H = [1 1 0 0].
 *
 * Numerics. The state holds w as dw = w - w0 (w0 the nominal frequency).
 * The transition is factored Phi(w) = Phi0 R(delta): Phi0 the nominal
 * matrix (constant, computed in double at init, stored as 1 + (Phi0 - 1)
 * so its small part keeps its precision), R(delta) the rotation (boost)
 * by delta = (w1 - w10) dt, |delta| << 1, from its Taylor series
 * (cos = 1 - d^2/2, sin = d - d^3/6). The config check asks w0 dt <= 0.1
 * (at least 63 samples per period), so with w clamped to +-50 % of w0,
 * |delta| <= 0.05 and the next terms stay below 3e-7; in practice (w off
 * by 5 %, 500 samples per period) |delta| < 7e-4 and they are below
 * 1e-14. Only +, -, *, / and sqrt, in a
 * fixed order, so host and board round the same.
 * The Jacobian's w column is g (v+, -u+) (stable) or g (v+, u+) (unstable),
 * g = dt w / w1. Covariance: float32, predicted as F P F^T + Q and updated
 * in the Joseph form.
 *
 * Start-up and acquisition. For the first period (block, below) w is
 * held at w0 (no w column, P_ww = 0): a linear filter finds alpha_r and
 * the oscillation, whatever their size against the prior; then P_ww =
 * p0_w and w is free. While w is uncertain its error leaks into alpha_r,
 * which has no process noise by default (q_r = 0: the memory of every
 * sample seen). So once w has converged, if w has moved from w0 enough
 * to have leaked (dw^2 (u^2 + v^2) T^2 > (3 reopen_frac sigma_0)^2), the
 * variance of alpha_r is re-opened to its prior and its cross terms zeroed
 * (once per start; with w at w0 the samples are kept). Converged =
 * the w uncertainty moves the prediction over one period by
 * at most reopen_frac sigma_0 (P_ww (u^2 + v^2) T^2 <= (reopen_frac
 * sigma_0)^2), or P_ww fell by less than 3 % over the last period (large
 * amplitudes, where q_w holds P_ww above the first rule). The estimate is
 * valid one period (+ PLUMB_EKF_VALID_AFTER samples) after that.
 * Unstable equilibrium: the amplitude grows e-fold per block and var(w)
 * falls as 1 / amplitude^2, so P_ww (u^2 + v^2) T^2 falls to a floor
 * (measured 0.3 .. 0.5 sigma_0^2 at 2 Hz, 1 kHz), far above the first
 * rule's (reopen_frac sigma_0)^2 for the default 0.1; there the first rule
 * is at sigma_0 (P_ww (u^2 + v^2) T^2 <= max(reopen_frac, 1)^2 sigma_0^2,
 * about twice the floor: met on its way down) and the 3 % rule looks at
 * P_ww (u^2 + v^2). Otherwise an oscillation that starts above a few
 * sigma_0 leaves the interval before it is acquired.
 *
 * Steps. The normalised innovations e = nu / sqrt(S) are summed over
 * blocks of one period (B = round(2 pi / (w0 dt)) samples, at least 32;
 * unstable: one e-folding time, round(1 / (w0 dt)));
 * the detector arms 4 blocks after the re-open (the start-up settles);
 * then at every block end the sums over the last n = 1, 2, 4, 8, 16
 * blocks (never reaching back past the last restart) are tested:
 * |sum| > step_threshold * sqrt(n B). On an alarm the change is placed at
 * the block boundary inside that window that maximises sum_after^2 /
 * n_after, alpha_r restarts from the mean of z - u(k|k-1) since then with
 * the variance sigma_0^2 / m of those m samples, its cross terms zeroed;
 * the valid flag drops until one whole block after the restart has been
 * tested (a large step inside a block is placed at a block boundary, so
 * its first restart can leave a residual that the next block's test
 * catches: such a step counts 2 alarms); `steps` counts alarms. A residual
 * oscillation cancels over whole periods, which is why blocks are periods.
 * The tests and the placing are spread over the samples after a block end
 * (one window, or one candidate change point, per sample), so the
 * restart comes at most 24 samples after the block end; its mean
 * includes the samples up to the one before.
 * step_threshold = 0 turns the detector off.
 *
 * Health. NIS = nu^2 / S, averaged exponentially over nis_window samples
 * (expectation 1). Once acquired (the start-up, where a w far off makes
 * the innovations large for a while, is not judged), when the average
 * stays above nis_limit for nis_window
 * samples the filter is declared diverged: flag PLUMB_EST_DIVERGED on that
 * sample's output, the filter reset to x0, P0 (`divergences` counted).
 * Each sample's NIS is clipped at 100 for the average, so one start-up
 * transient cannot hold it up: only a sustained excess trips.
 * A non-finite state is reset the same way and never published as valid.
 *
 * Range. |u| > alpha_v_max (the linear model's interval: for the unstable
 * equilibrium the state leaves it exponentially) sets PLUMB_EST_RANGE and
 * clears valid. Stable equilibrium: the filter keeps running (the
 * oscillation comes back into the interval as it decays). Unstable
 * equilibrium: the state does not come back, and a filter run on beyond
 * the model would only raise false steps, divergences and non-finite
 * resets, so it parks (`range_exits` counted, health `parked`): from the
 * next sample on it holds its state, alpha_r as it was before the sample
 * that left (the update by a sample beyond the model, a glitch say, is
 * not kept), and outputs it with RANGE alone
 * (valid 0; innovation = z - alpha_r held, innov_var = sigma_0^2),
 * without prediction, update, detector or NIS, until a measurement is
 * back within alpha_v_max of the alpha_r it holds (the element re-caged
 * or re-centred). That sample starts a new run, as `_reset` does (x0, P0,
 * warm-up, acquisition; the amplitudes' time origin at that sample), and
 * is the new run's first. ekf-q31 parks on a clipped input code too (the
 * state is then beyond the converter, whatever alpha_v_max says) and
 * re-enters only on an unclipped one. `_reset` leaves a parked filter
 * parked (the app resets the estimator after rejected samples: an element
 * beyond the converter's rails; its new run starts when the angle is
 * back, by the rule above).
 *
 * Cost (Cortex-M4F): about 150 float multiply-adds, one sqrt, two
 * divisions per sample; no libm in _step. plumb-isr-bench has the figures.
 */
#ifndef PLUMB_EKF_H
#define PLUMB_EKF_H

#include "plumb/fixed.h"
#include "plumb/kf.h"
#include "plumb/types.h"

#ifdef __cplusplus
extern "C" {
#endif

/** Window lengths of the step test, in blocks (periods). */
#define PLUMB_EKF_STEP_BLOCKS 16u
/** Largest P0 / sigma_0^2 (per state) the filter accepts. */
#define PLUMB_EKF_MAX_P0_RATIO PLUMB_KF_MAX_P0_RATIO

typedef struct {
    plumb_model_config model; /**< omega_rad_s is the nominal w0 */
    double sigma0;            /**< angle-sensor noise RMS, rad (> 0) */
    double x0[3];             /**< initial alpha_r, u, v, rad */
    double p0[3];             /**< their prior variances, rad^2 (> 0, <= 1e4 sigma_0^2) */
    double p0_w;              /**< prior variance of w, (rad/s)^2 (> 0) */
    double q_r;               /**< random walk of alpha_r per sample, rad^2 (>= 0) */
    double q_v;               /**< process noise of u and v per sample, rad^2 (>= 0) */
    double q_w;               /**< random walk of w per sample, (rad/s)^2 (>= 0) */
    double reopen_frac;       /**< re-open rule, in sigma_0 (see above; 0: the 3 % rule only) */
    double step_threshold;    /**< step test threshold in sd (0: no detector) */
    double nis_limit;         /**< divergence: mean NIS above this (> 1) ... */
    uint32_t nis_window;      /**< ... for this many samples (>= 1) */
    double alpha_v_max;       /**< range of the linear model, rad (> 0) */
    double valid_std;         /**< valid once sqrt(P_rr) <= this as well, rad (> 0) */
} plumb_ekf_config;

/**
 * The field configuration from the nominal model and sigma_0 alone:
 * x0 = 0, P0 = (100 sigma_0)^2, sd(w) prior 5 % of w0, q_r = q_v = 0
 * (growing memory), q_w = (PLUMB_EKF_QW_FRAC w0)^2 per sample (tracks a
 * drift of a few per cent over a minute; smaller values lose it, see
 * docs/estimators.md), reopen_frac 0.1, step threshold 5.5 sd (no false
 * alarm in 10^7 step-free samples of the benchmark scenarios), NIS limit
 * 10 over 16 periods, alpha_v_max 0.2 rad, valid_std = sigma_0.
 */
void plumb_ekf_config_default(plumb_ekf_config *cfg, const plumb_model_config *m, double sigma0);
/** Valid from this many samples after one block past a (re)start. */
#define PLUMB_EKF_VALID_AFTER 25u
/** Default step threshold, sd. */
#define PLUMB_EKF_STEP_THRESHOLD 5.5
/** Relative sd of the per-sample random walk of w in the default. */
#define PLUMB_EKF_QW_FRAC 3e-6

/** Validate without building; the same checks as `_init`: the model
 *  (plumb_model_validate), then PLUMB_ERR_NYQUIST if w0 dt > 0.1 or the
 *  step angle would move by more than 0.05 over w = w0 +- 50 %,
 *  PLUMB_ERR_XI if stable and xi >= 0.45 w0 (w1 must stay real there),
 *  PLUMB_ERR_SIGMA, PLUMB_ERR_X0, PLUMB_ERR_P0 (p0 not in (0, 1e4
 *  sigma_0^2], p0_w not in (0, (0.2 w0)^2]), PLUMB_ERR_Q (negative, q_r or
 *  q_v > sigma_0^2, q_w > p0_w), PLUMB_ERR_TOL (reopen_frac, step_threshold
 *  or nis_limit out of range), PLUMB_ERR_HOLD (nis_window 0),
 *  PLUMB_ERR_VALUE (alpha_v_max), PLUMB_ERR_VALID (valid_std). */
plumb_status plumb_ekf_config_validate(const plumb_ekf_config *cfg);

/** Health and tracking figures every variant keeps (read by the app). */
typedef struct {
    float w;               /**< current estimate of w, rad/s */
    float sd_w;            /**< its standard deviation, rad/s */
    float nis;             /**< mean normalised innovation squared */
    uint32_t steps;        /**< step alarms since init */
    uint32_t divergences;  /**< divergence (and non-finite) resets since init */
    uint32_t since_restart;/**< samples since the last start, re-open or step */
    uint32_t range_exits;  /**< unstable equilibrium: times the state left the range (parked) */
    uint8_t acquired;      /**< alpha_r re-opened after w converged */
    uint8_t parked;        /**< unstable equilibrium: out of range now, waiting to re-enter */
} plumb_ekf_health;

/* Private: the parts the float and fixed variants share (all float32). */
typedef struct {
    float P[10];             /**< symmetric 4x4: 00 01 02 03 11 12 13 22 23 33 */
    float p0[4];             /**< prior diagonal (state units^2) */
    float q[3];              /**< q_r, q_v, q_w (state units^2) */
    float L, valid_var, vmax;
    float w0, w10, dt, xi2s; /**< nominal w, w1; dt; +-xi^2 */
    float am1, b0, c0, em1;  /**< Phi0 - I (am1, em1) and its off-diagonal */
    float crm1, sr;          /**< undamped R(theta0) - I for the phase reference */
    float C, S, C0, S0;      /**< cos/sin (ch/sh) of w1 t_n; at sample 0 */
    float dw;                /**< w - w0, rad/s */
    float reopen_var;        /**< acquired when P_ww (u^2 + v^2) <= this ... */
    float settle_var;        /**< ... (unstable: this, see ekf.h "Start-up") */
    float leak_var;          /**< re-open alpha_r when dw^2 (u^2 + v^2) > this */
    float thr2, thrB;        /**< step_threshold^2; times B */
    float nis, nis_a, nis_lim;
    uint32_t nis_over, nis_window;
    uint32_t block_len, in_block, nblocks;
    float blk_e[PLUMB_EKF_STEP_BLOCKS], blk_y[PLUMB_EKF_STEP_BLOCKS];
    float cum_e[2u * PLUMB_EKF_STEP_BLOCKS]; /**< running sums of blk_e at block ends */
    float best_s2, loc_sa, loc_sy, loc_y, loc_v; /**< the detector's pending work */
    uint32_t test_n, best_n, loc_k, loc_best, stored;
    float done_e, done_y;    /**< the block just ended, stored by the next sample */
    float rs_mean;           /**< a restart waiting to be applied */
    float cur_e, cur_y;
    float pww_last;          /**< before acquisition: P_ww a period ago (3 % rule) */
    uint32_t since, steps, divergences, warm, arm;
    uint32_t range_exits;    /**< unstable: times the state left the range */
    float sg, sg2, sg6;      /**< -1 stable, +1 unstable; sg/2, sg/6 */
    uint8_t stable, acquired, detect, parked;
} plumb_ekf_core;

typedef struct {
    plumb_ekf_config cfg;
    plumb_ekf_core c;
    float xr_hi, xr_lo;     /**< alpha_r as hi + lo (compensated) */
    float u, v;
    float y_ref;            /**< alpha_r at the last (re)start: detector origin */
    float x0f[4];           /**< x0 as alpha_r hi, lo, u, v (no double in _step) */
} plumb_ekf_f32;

plumb_status plumb_ekf_f32_init(plumb_ekf_f32 *s, const plumb_ekf_config *cfg);
/** Back to x0, P0 and sample 0 (counters kept). */
void plumb_ekf_f32_reset(plumb_ekf_f32 *s);
void plumb_ekf_f32_step(plumb_ekf_f32 *s, float angle, plumb_estimate *out);
void plumb_ekf_f32_health(const plumb_ekf_f32 *s, plumb_ekf_health *h);
/** 1 when the covariance is healthy: P_rr, P_uu, P_vv positive, P_ww >= 0,
 *  all finite, every P_ij^2 <= (1 + 2^-10) P_ii P_jj; 0 when the filter
 *  must be reset. The app checks it after every step (docs/faults.md). */
int plumb_ekf_f32_cov_ok(const plumb_ekf_f32 *s);

/*
 * ekf-q31: the state alpha_r, u, v in int64 ADC codes with 32 fractional
 * bits (as kf-q31); w in float (dw = w - w0: 24 bits of a few per cent of
 * w0). Every increment of u and v (the prediction's (F - I) x, the gain
 * times the innovation) is a float32 product of small numbers, added to
 * the int64 state from its IEEE bits: exactly (its 24-bit significand)
 * from 2^-9 code up, rounded half away from zero to 2^-32 code below, with
 * integer operations only; alpha_r's gain, which falls to 1/n, multiplies
 * the exact int64 innovation by its 24-bit significand. So the state
 * never rounds to 24 bits as a float32 state does at full scale. The covariance, detector
 * and health are the float code above, in codes^2. Outputs Q.8 codes;
 * alpha_c, alpha_s are rotated to t = 0 in float (24 bits). States clamp
 * at +-2^28 codes; a clipped input or output clears valid.
 * Bit-identical on every IEEE-754 target (no libm in _step).
 */
typedef struct {
    plumb_ekf_config cfg;
    plumb_ekf_core c;
    double lsb;
    int64_t x[3], x0[3];       /**< alpha_r, u, v: codes * 2^-32 */
    int64_t y_ref;             /**< alpha_r at the last (re)start */
} plumb_ekf_q31;

plumb_status plumb_ekf_q31_init(plumb_ekf_q31 *s, const plumb_ekf_config *cfg, double lsb_rad);
void plumb_ekf_q31_reset(plumb_ekf_q31 *s);
void plumb_ekf_q31_step(plumb_ekf_q31 *s, int32_t code, plumb_estimate_q31 *out);
void plumb_ekf_q31_health(const plumb_ekf_q31 *s, plumb_ekf_health *h);
/** As plumb_ekf_f32_cov_ok (the same float32 covariance, in codes^2). */
int plumb_ekf_q31_cov_ok(const plumb_ekf_q31 *s);

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_EKF_H */
