/*
 * plumb: common types of the estimators.
 *
 * Every estimator follows the same pattern (after CMSIS-DSP's instance
 * structs and Zephyr's config/data split):
 *   - a *config* struct, filled by the caller, read once by `_init`, in
 *     double precision because the design (coefficients, transition
 *     matrices) is done once at configuration time;
 *   - an *instance* struct owned by the caller (static, stack or a member of
 *     the application), holding the derived constants and the mutable state;
 *   - `_init(inst, cfg)` validates every field and returns a plumb_status;
 *     the instance is usable only when it returned PLUMB_OK;
 *   - `_step(inst, ...)` runs once per sample, never allocates, never
 *     blocks, touches no global state.
 */
#ifndef PLUMB_TYPES_H
#define PLUMB_TYPES_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Alignment of the delay lines and coefficient arrays (vector loads). */
#ifdef __cplusplus
#define PLUMB_ALIGN64 alignas(64)
#else
#define PLUMB_ALIGN64 _Alignas(64)
#endif

/** Largest window K (delay-line length) any instance supports. Sizes every
 *  instance struct, so targets with little RAM set it lower (-D). */
#ifndef PLUMB_MAX_WINDOW
#define PLUMB_MAX_WINDOW 1024u
#endif

/** Result of every `_init` and of the few other calls that can fail. */
typedef enum {
    PLUMB_OK = 0,
    PLUMB_ERR_NULL = -1,        /**< a pointer argument is NULL */
    PLUMB_ERR_RATE = -2,        /**< dt not finite or <= 0 */
    PLUMB_ERR_OMEGA = -3,       /**< w not finite or <= 0 */
    PLUMB_ERR_NYQUIST = -4,     /**< w*dt >= pi: the oscillation aliases */
    PLUMB_ERR_XI = -5,          /**< xi not finite, < 0, or >= w (stable) */
    PLUMB_ERR_EQUILIBRIUM = -6, /**< equilibrium not stable/unstable */
    PLUMB_ERR_T0 = -7,          /**< time origin offset not finite */
    PLUMB_ERR_SIGMA = -8,       /**< sigma_0 not finite or <= 0 */
    PLUMB_ERR_WINDOW = -9,      /**< K < 4 or K > PLUMB_MAX_WINDOW */
    PLUMB_ERR_SINGULAR = -10,   /**< design matrix rank deficient for this K */
    PLUMB_ERR_FORM = -11,       /**< Kalman form not 1 or 2 */
    PLUMB_ERR_X0 = -12,         /**< initial state not finite */
    PLUMB_ERR_P0 = -13,         /**< P0 not finite, <= 0 or > 1e4 sigma_0^2 */
    PLUMB_ERR_Q = -14,          /**< Q diagonal not finite or < 0 */
    PLUMB_ERR_MU = -15,         /**< NLMS step mu outside (0, 2) */
    PLUMB_ERR_EPS = -16,        /**< NLMS regulariser not finite or <= 0 */
    PLUMB_ERR_TOL = -17,        /**< stopping tolerance not finite or <= 0 */
    PLUMB_ERR_HOLD = -18,       /**< stopping hold count 0 */
    PLUMB_ERR_SCALE = -19,      /**< scale factor or null not finite */
    PLUMB_ERR_ESTIMATOR = -20,  /**< unknown estimator id */
    PLUMB_ERR_SIZE = -21,       /**< buffer size does not match the window */
    PLUMB_ERR_VALUE = -22,      /**< a value (e.g. loaded weight) not finite */
    PLUMB_ERR_VALID = -23,      /**< validity threshold not finite or <= 0 */
    PLUMB_ERR_LSB = -24,        /**< ADC lsb not finite or <= 0 */
    PLUMB_ERR_FIXED = -25,      /**< a constant does not fit its fixed-point format */
    PLUMB_ERR_BUSY = -26,       /**< a reconfiguration is already in progress */
    PLUMB_ERR_COST = -27,       /**< the configuration would not fit the sample period */
    PLUMB_ERR_RETUNE = -28      /**< retune asked with the unstable equilibrium */
} plumb_status;

/** Human-readable name of a status ("ok", "dt not finite or <= 0", ...). */
const char *plumb_status_str(plumb_status s);

typedef enum {
    PLUMB_EQ_STABLE = 0,   /**< pendulum hanging: trigonometric solutions */
    PLUMB_EQ_UNSTABLE = 1  /**< inverted pendulum: hyperbolic solutions */
} plumb_equilibrium;

/**
 * The sensing element's model, shared by every estimator.
 *
 * Time origin: sample n (n = 0 for the first sample after `_init` or
 * `_reset`) is taken at t_n = t0_s + n*dt_s. The oscillation amplitudes that
 * the estimators output are referenced to t = 0 (see osc.h).
 */
typedef struct {
    double dt_s;          /**< sample period, s (> 0) */
    double omega_rad_s;   /**< natural angular frequency w, rad/s (> 0) */
    double xi_per_s;      /**< damping rate xi, 1/s (>= 0; < w if stable) */
    plumb_equilibrium equilibrium;
    double t0_s;          /**< time of sample 0, s */
} plumb_model_config;

/** Validate a model config (every estimator's `_init` calls this first). */
plumb_status plumb_model_validate(const plumb_model_config *m);

/** The linear model's interval, |alpha_v| <= this (rad): the ekf's default
 *  alpha_v_max and the app's range guard of the other estimators. */
#define PLUMB_LINEAR_RANGE_RAD 0.2

/** Estimate flags (bit mask in plumb_estimate.flags). */
enum {
    PLUMB_EST_VALID = 1u << 0,     /**< window full / filter converged */
    PLUMB_EST_TRAINING = 1u << 1,  /**< ADALINE is adapting its weights */
    PLUMB_EST_TRAINED = 1u << 2,   /**< ADALINE stopping rule was met */
    PLUMB_EST_NOTARGET = 1u << 3,  /**< training wanted a target, had none */
    PLUMB_EST_SATURATED = 1u << 4, /**< fixed point: an input or output clipped */
    PLUMB_EST_DIVERGED = 1u << 5,  /**< ekf: sustained NIS far above 1, filter reset */
    PLUMB_EST_RANGE = 1u << 6,     /**< ekf: |alpha_v| beyond the linear model's range */
    PLUMB_EST_STEP = 1u << 7,      /**< ekf: a step of alpha_r detected at this sample */
    PLUMB_EST_REJECTED = 0x100u,   /**< (bit 8) app: the sample failed the sensor checks (stuck, at
                                        the rails, not finite: app.h); not fed to the
                                        estimator, no estimate (NaN) */
    PLUMB_EST_SENSOR_FAULT = 0x200u /**< (bit 9) app: the sensor fault state is raised (app.h) */
};

/** One estimate: what every estimator's `_step` produces per sample. */
typedef struct {
    float alpha_r;     /**< steady deflection, rad */
    float alpha_c;     /**< cosine amplitude of the oscillation, rad */
    float alpha_s;     /**< sine amplitude of the oscillation, rad */
    float innovation;  /**< Kalman: z - C x(k|k-1), rad; others: 0 */
    float innov_var;   /**< Kalman: C P C^T + L, rad^2; others: 0 */
    uint32_t flags;    /**< PLUMB_EST_* */
} plumb_estimate;

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_TYPES_H */
