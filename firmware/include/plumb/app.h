/*
 * plumb application: the per-sample function and what it owns.
 *
 * plumb_app_process() is the one function that runs once per sample: every
 * sample source calls it (the board's data-ready interrupt, the simulator's
 * timer / data-ready thread or its lock-step receive path, the offline
 * runner), through hal_sensor_set_handler() or directly. It runs the
 * selected estimator (an ADC code is converted with lsb_rad: angle =
 * (float)code * (float)lsb_rad), computes the acceleration
 * a = S*(alpha_r - alpha_0) and queues one plumb_record for the main loop.
 *
 * Estimators are registered once, in one table (plumb_estimator_desc, app.c):
 * name, id, float or fixed, its init (begin / end), reset and step
 * functions, and its optional hooks (ADALINE: training, trained weights
 * kept and given back; ekf: its health). Everything here that depends on
 * the kind of estimator asks the table, so adding one touches one entry
 * (and the union below). Only the
 * selected estimator is built: the application holds two slots, each big
 * enough for any estimator (a union), the active one that the sample path
 * runs and a shadow. A reconfiguration (another estimator, a redesigning
 * parameter, a loaded configuration) is designed into the shadow by the
 * main loop in bounded steps (plumb_app_configure_begin / _step) while the
 * active estimator keeps running, then swapped in with the sample interrupt
 * masked for a pointer store. What carries over: the counters, the record
 * queue, queued training targets, ADALINE's trained weights (kept apart,
 * reloaded into a new ADALINE of the same variant and design). What
 * restarts: the new estimator's window or filter (valid again after K
 * samples, or the Kalman filter's convergence) and its time origin (sample
 * 0 = the first sample after the swap). A refused configuration changes
 * nothing: the active slot and the configuration stay byte-identical.
 *
 * Fixed-point estimators take the ADC code as it is (a sample given in rad
 * is first quantised with lsb_rad, in float: code = floor(angle/lsb + 1/2),
 * saturated), and their Q.8 outputs are converted to rad for the record
 * (float(q) * float(lsb/256)), the raw values kept in plumb_record.fx.
 * A non-finite estimate is never published as valid: the estimator is reset
 * and the event counted (nonfinite).
 */
#ifndef PLUMB_APP_H
#define PLUMB_APP_H

#include "plumb/adaline.h"
#include "plumb/ekf.h"
#include "plumb/kf.h"
#include "plumb/lsq.h"
#include "plumb/spsc.h"
#include "hal/hal.h"

typedef enum {
    PLUMB_ESTIMATOR_KF = 0,
    PLUMB_ESTIMATOR_LSQ = 1,
    PLUMB_ESTIMATOR_ADALINE = 2,
    PLUMB_ESTIMATOR_KF_Q31 = 3,
    PLUMB_ESTIMATOR_LSQ_Q31 = 4,
    PLUMB_ESTIMATOR_ADALINE_Q31 = 5,
    PLUMB_ESTIMATOR_EKF = 6,
    PLUMB_ESTIMATOR_EKF_Q31 = 7
} plumb_estimator_id;
#define PLUMB_ESTIMATOR_COUNT 8

/** Name ("kf", "lsq", "adaline", "kf-q31", "lsq-q31", "adaline-q31", "ekf",
 *  "ekf-q31") of an estimator id, NULL if unknown (from the estimator
 *  table). */
const char *plumb_estimator_name(plumb_estimator_id id);
/** The id of a name, or -1 when unknown. */
int plumb_estimator_from_name(const char *name);
/** 1 for the fixed-point variants. */
int plumb_estimator_is_fixed(plumb_estimator_id id);
/** 1 for adaline and adaline-q31 (the estimators that train). */
int plumb_estimator_is_adaline(plumb_estimator_id id);
/** 1 for ekf and ekf-q31 (the estimators with a plumb_ekf_health). */
int plumb_estimator_is_ekf(plumb_estimator_id id);

typedef struct {
    plumb_estimator_id estimator;
    plumb_kf_config kf;
    plumb_lsq_config lsq;
    plumb_adaline_config adaline;
    plumb_ekf_config ekf;
    double scale_mps2_per_rad; /**< S */
    double null_rad;           /**< alpha_0 */
    double lsb_rad;            /**< angle of one ADC code, rad (> 0) */
} plumb_app_config;

/** Counters, all since init (written by the sample path only). */
typedef struct {
    uint32_t processed;       /**< samples run through the estimator */
    uint32_t queue_full;      /**< records dropped because the queue was full */
    uint32_t targets_used;    /**< training targets given to the estimator */
    uint32_t targets_dropped; /**< targets for a sample already past, or the ring full */
    uint32_t nonfinite;       /**< non-finite estimates (estimator reset, not published valid) */
} plumb_app_counters;

/** One estimator of any kind: a slot holds whichever is selected. */
typedef union {
    plumb_kf_f32 kf;
    plumb_lsq_f32 lsq;
    plumb_adaline_f32 adaline;
    plumb_kf_q31 kf_q31;
    plumb_lsq_q31 lsq_q31;
    plumb_adaline_q31 adaline_q31;
    plumb_ekf_f32 ekf;
    plumb_ekf_q31 ekf_q31;
} plumb_est_any;

/** What the sample path reads: one built estimator and its conversions. */
typedef struct {
    plumb_estimator_id id;
    float scale, null_rad, lsb_rad;
    float inv_lsb;     /**< 1 / lsb_rad */
    float lsb_q8;      /**< lsb_rad / 256: one unit of the Q.8 outputs, rad */
    plumb_est_any est;
} plumb_app_slot;

#define PLUMB_TARGET_RING 8u /* power of two */
typedef struct {
    uint32_t seq;
    float t[3];
} plumb_app_target;

/** ADALINE weights kept apart from the slots (survive estimator switches). */
typedef struct {
    uint8_t valid;
    plumb_estimator_id id;       /**< adaline or adaline-q31 */
    plumb_adaline_config cfg;    /**< the design they belong to */
    double lsb_rad;
    uint8_t shift[3];
    union {
        float f[3u * PLUMB_MAX_WINDOW];
        int32_t q[3u * PLUMB_MAX_WINDOW];
    } w;
} plumb_app_weights;

typedef struct {
    plumb_app_config cfg;            /**< the active configuration */
    plumb_app_slot slot[2];
    plumb_app_slot *_Atomic active;  /**< read once per sample by the sample path */
    /* the reconfiguration job (main loop only) */
    uint8_t job;                     /**< 0 idle, 1 designing, 2 ready to swap */
    plumb_app_config job_cfg;
    plumb_lsq_designer designer;
    double scratch[PLUMB_MAX_WINDOW];
    plumb_app_weights weights;
    /* training targets: main loop -> sample path (SPSC ring) */
    plumb_app_target target[PLUMB_TARGET_RING];
    _Atomic uint32_t target_head, target_tail;
    plumb_spsc queue;
    plumb_app_counters cnt;
} plumb_app;

/** Validate and build everything at once (start-up, offline runner); the
 *  app is usable only on PLUMB_OK. */
plumb_status plumb_app_init(plumb_app *app, const plumb_app_config *cfg);

/** The checks that need no design (every field, float32 ranges of what the
 *  sample path uses, every estimator's config); the design's own checks
 *  (rank, fixed-point format) are made by the job before anything changes. */
plumb_status plumb_app_config_check(const plumb_app_config *cfg);

/**
 * Begin building `cfg` into the shadow slot. PLUMB_ERR_BUSY while another
 * job runs; a config error is returned at once and changes nothing.
 */
plumb_status plumb_app_configure_begin(plumb_app *app, const plumb_app_config *cfg);
/**
 * Do about `budget` design work units (plumb_lsq_designer_step; one unit is
 * one basis evaluation) of the job; returns PLUMB_PENDING (as an int) while
 * it is not done, then PLUMB_OK once the new configuration is active, or
 * the design's error (nothing changed). PLUMB_OK also when no job runs.
 */
int plumb_app_configure_step(plumb_app *app, uint32_t budget);
/** 1 while a job runs. */
int plumb_app_busy(const plumb_app *app);
/** begin + step to the end (start-up, tests, the offline runner). */
plumb_status plumb_app_configure(plumb_app *app, const plumb_app_config *cfg);

/** Change scale, null (no redesign): applied at once. */
void plumb_app_set_scale(plumb_app *app, double scale_mps2_per_rad, double null_rad);
/** Reset the active estimator (window emptied, filter back to x0, P0). */
void plumb_app_reset(plumb_app *app);
/** Hand a training target (alpha_r, alpha_c, alpha_s) for the sample with
 *  sequence number `seq` (compared on 16 bits) to the sample path, through
 *  a ring (main loop only): 0, or -1 when the ring is full (the caller
 *  counts it). Targets for samples already past are dropped by the sample
 *  path (targets_dropped). */
int plumb_app_set_target(plumb_app *app, const float target[3], uint32_t seq);
/** ADALINE (either variant, whichever is selected): start training /
 *  freeze; PLUMB_ERR_ESTIMATOR when the selected estimator is not ADALINE. */
plumb_status plumb_app_train(plumb_app *app, int start);
/** 1 when the selected estimator is an ADALINE in training. */
int plumb_app_training(const plumb_app *app);
/** The selected ADALINE's NLMS updates since init and whether its stopping
 *  rule was met: 0, or -1 (nothing written) when it is not an ADALINE. */
int plumb_app_adaline_info(const plumb_app *app, uint32_t *updates, int *trained);
/** The selected ekf's health and tracking figures (a consistent copy, read
 *  with the sample level masked): 0, or -1 (nothing written) when the
 *  selected estimator is not an ekf. Main loop only (STATUS, --stats). */
int plumb_app_ekf_health(const plumb_app *app, plumb_ekf_health *h);
/** The per-sample function (a hal_sample_handler when cast; see
 *  plumb_app_sample_handler). */
void plumb_app_process(plumb_app *app, const hal_sample *s);
/** plumb_app_process as a hal_sample_handler (ctx = the app). */
void plumb_app_sample_handler(void *ctx, const hal_sample *s);
/** Main loop: next record, 0 on success, -1 when none. */
int plumb_app_pop(plumb_app *app, plumb_record *r);

#endif /* PLUMB_APP_H */
