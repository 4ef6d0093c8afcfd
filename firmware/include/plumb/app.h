/*
 * plumb application: the per-sample ISR body and what it owns.
 *
 * plumb_app_sample_isr() is the one function that runs once per sample: the
 * board's timer IRQ handler calls it, and so does the host simulator (its
 * timer thread, or the offline runner once per recorded sample). It reads
 * the newest sample from the HAL (an ADC code is converted with lsb_rad:
 * angle = (float)code * (float)lsb_rad), runs the selected estimator, computes the
 * acceleration a = S*(alpha_r - alpha_0) and queues one plumb_record for
 * the main loop. All six estimators (three methods, each in float32 and in
 * fixed point) are initialised, so the estimator can be switched at run
 * time; only the selected one runs per sample.
 *
 * Fixed-point estimators take the ADC code as it is (a sample given in rad
 * is first quantised with lsb_rad, in float: code = floor(angle/lsb + 1/2),
 * saturated), and their Q.8 outputs are converted to rad for the record
 * (float(q) * float(lsb/256)), the raw values kept in plumb_record.fx.
 */
#ifndef PLUMB_APP_H
#define PLUMB_APP_H

#include "plumb/adaline.h"
#include "plumb/kf.h"
#include "plumb/lsq.h"
#include "plumb/spsc.h"

typedef enum {
    PLUMB_ESTIMATOR_KF = 0,
    PLUMB_ESTIMATOR_LSQ = 1,
    PLUMB_ESTIMATOR_ADALINE = 2,
    PLUMB_ESTIMATOR_KF_Q31 = 3,
    PLUMB_ESTIMATOR_LSQ_Q31 = 4,
    PLUMB_ESTIMATOR_ADALINE_Q31 = 5
} plumb_estimator_id;
#define PLUMB_ESTIMATOR_COUNT 6

/** Name ("kf", "lsq", "adaline", "kf-q31", "lsq-q31", "adaline-q31") of an
 *  estimator id, NULL if unknown. */
const char *plumb_estimator_name(plumb_estimator_id id);
/** The id of a name, or -1 when unknown. */
int plumb_estimator_from_name(const char *name);
/** 1 for the fixed-point variants. */
static inline int plumb_estimator_is_fixed(plumb_estimator_id id) { return id >= PLUMB_ESTIMATOR_KF_Q31; }
/** 1 for adaline and adaline-q31. */
static inline int plumb_estimator_is_adaline(plumb_estimator_id id)
{
    return id == PLUMB_ESTIMATOR_ADALINE || id == PLUMB_ESTIMATOR_ADALINE_Q31;
}

typedef struct {
    plumb_estimator_id estimator;
    plumb_kf_config kf;
    plumb_lsq_config lsq;
    plumb_adaline_config adaline;
    double scale_mps2_per_rad; /**< S */
    double null_rad;           /**< alpha_0 */
    double lsb_rad;            /**< angle of one ADC code, rad (> 0) */
} plumb_app_config;

/** Counters, all since init. isr_calls = processed + stale. */
typedef struct {
    uint32_t isr_calls;   /**< plumb_app_sample_isr() calls */
    uint32_t processed;   /**< samples run through the estimator */
    uint32_t stale;       /**< ISR calls that found no new sample (late or none) */
    uint32_t queue_full;  /**< records dropped because the queue was full */
} plumb_app_counters;

typedef struct {
    plumb_app_config cfg;
    plumb_kf_f32 kf;
    plumb_lsq_f32 lsq;
    plumb_adaline_f32 adaline;
    plumb_kf_q31 kf_q31;
    plumb_lsq_q31 lsq_q31;
    plumb_adaline_q31 adaline_q31;
    float scale, null_rad, lsb_rad;
    float inv_lsb;     /**< 1 / lsb_rad */
    float lsb_q8;      /**< lsb_rad / 256: one unit of the Q.8 outputs, rad */
    float target[3];
    uint32_t target_seq;
    _Atomic int target_full;   /**< a training target waits for the ISR */
    plumb_spsc queue;
    plumb_app_counters cnt;
} plumb_app;

/** Validate and build everything; the app is usable only on PLUMB_OK. */
plumb_status plumb_app_init(plumb_app *app, const plumb_app_config *cfg);
/** Rebuild the estimators from a new configuration, keeping the counters and
 *  the queue (call with the sample ISR masked). On an error nothing changed. */
plumb_status plumb_app_reconfigure(plumb_app *app, const plumb_app_config *cfg);
/** Reset the selected estimator (window emptied, filter back to x0, P0). */
void plumb_app_reset(plumb_app *app);
/** Select the estimator that runs per sample (it is reset). */
plumb_status plumb_app_select(plumb_app *app, plumb_estimator_id id);
/** Hand a training target (alpha_r, alpha_c, alpha_s) for the sample with
 *  sequence number `seq` (compared on 16 bits) to the next ISR; a target for
 *  another sample is discarded there. */
void plumb_app_set_target(plumb_app *app, const float target[3], uint32_t seq);
/** ADALINE (either variant, whichever is selected): start training /
 *  freeze; PLUMB_ERR_ESTIMATOR when the selected estimator is not ADALINE. */
plumb_status plumb_app_train(plumb_app *app, int start);
/** 1 when the selected estimator is an ADALINE in training. */
int plumb_app_training(const plumb_app *app);
/** The sample ISR body. */
void plumb_app_sample_isr(plumb_app *app);
/** Main loop: next record, 0 on success, -1 when none. */
int plumb_app_pop(plumb_app *app, plumb_record *r);

#endif /* PLUMB_APP_H */
