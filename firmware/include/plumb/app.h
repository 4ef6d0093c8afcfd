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
 * The companion ekf. Beside a window estimator (lsq, adaline and their q31
 * variants) the app can run one plumb_ekf_f32 on the same samples (the
 * angle in rad), before the active estimator, for three uses: retuning
 * (cfg.retune: the window estimator follows the companion's w, see
 * plumb_app_poll; stable equilibrium only: the node's parameters refuse
 * retune with the unstable one, plumb_params_validate), window restart on steps (cfg.step_restart: an alarm of
 * the companion, PLUMB_EST_STEP, empties the active window) and ADALINE
 * training with the companion as teacher (plumb_app_train_start mode 1).
 * It runs only while one of them wants it (the slot's `comp` bits); it is
 * built from cfg.ekf when a configuration is swapped in (so its sample 0 is
 * the slot's), reset with the slot (plumb_app_reset), and carried on
 * unchanged across a retune. A companion that starts later than its slot
 * (a use switched on at run time) is reset there: its own alpha_c, alpha_s
 * are never used (the teacher takes its local u, v and references them by
 * the ADALINE's phase), so its time origin does not matter. An ekf as the
 * active estimator has no companion (it detects its own steps and tracks
 * its own w; retune and step_restart do nothing there, nor for kf).
 *
 * Fixed-point estimators take the ADC code as it is (a sample given in rad
 * is first quantised with lsb_rad, in float: code = floor(angle/lsb + 1/2),
 * saturated), and their Q.8 outputs are converted to rad for the record
 * (float(q) * float(lsb/256)), the raw values kept in plumb_record.fx.
 * A non-finite estimate is never published as valid: the estimator is reset
 * and the event counted (nonfinite).
 *
 * Faults (docs/faults.md), all detected in plumb_app_process, bounded, no
 * waiting. The sensor checks, before anything else: an ADC code at the
 * rails (PLUMB_CODE_MAX or PLUMB_CODE_MIN and beyond: the converter
 * clipped), the PLUMB_SENSOR_STUCK_N-th and every further sample of a run
 * of one ADC code (stuck), an angle that is not finite after scaling. Such
 * a sample is rejected: not fed to the estimator (nor the companion), its
 * record has no estimate (NaN, fx 0), flag PLUMB_EST_REJECTED, valid
 * cleared, counted by reason (rejected_rails, rejected_stuck,
 * rejected_nonfinite); its training target is dropped. The first good
 * sample after rejected ones restarts the estimator and the companion (their
 * fixed-dt models lost samples; time origin: that sample). After
 * PLUMB_SENSOR_FAULT_N rejected samples in a row the sensor fault state is
 * raised (sensor_faults counts it; plumb_app_sensor_fault; every record flag
 * PLUMB_EST_SENSOR_FAULT), cleared after PLUMB_SENSOR_CLEAR_N good samples
 * in a row. The stuck test is on ADC codes only (the board's ADC,
 * SENSOR_SAMPLE, the offline runner's codes): a sample given in rad has no
 * code, and ends a run. After the step, the Kalman filters' covariance
 * (kf, kf-q31: the U-D factors, D positive and finite, U finite; ekf,
 * ekf-q31 and the companion: P's diagonal positive (P_ww >= 0) and finite,
 * P_ij^2 <= (1 + 2^-10) P_ii P_jj): a broken one resets the filter, valid
 * cleared, counted (cov_resets). A non-finite estimate of the float ADALINE
 * whose weights are themselves not finite (or overflow) marks the slot lost
 * (weights_resets): frozen, no estimate until plumb_app_poll has rebuilt
 * the same design into the shadow slot (the least-squares weights,
 * untrained; kept-apart weights that are not finite are dropped, never
 * kept nor given back).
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

/** Sensor checks (docs/faults.md): the same ADC code this many times in a
 *  row is stuck, from this sample on (256: with Gaussian noise of sd 1 LSB
 *  the chance of such a run is below 1e-106 per sample, 0.5 LSB 1e-42). */
#define PLUMB_SENSOR_STUCK_N 256u
/** Rejected samples in a row that raise the sensor fault state (32 ms at
 *  1 kHz: longer than a shock that clips a few samples). */
#define PLUMB_SENSOR_FAULT_N 32u
/** Good samples in a row that clear it (hysteresis: a sensor that fails
 *  now and then stays in fault). */
#define PLUMB_SENSOR_CLEAR_N 256u

typedef struct {
    plumb_estimator_id estimator;
    plumb_kf_config kf;
    plumb_lsq_config lsq;
    plumb_adaline_config adaline;
    plumb_ekf_config ekf;      /**< the ekf, and the companion of a window estimator */
    double scale_mps2_per_rad; /**< S */
    double null_rad;           /**< alpha_0 */
    double lsb_rad;            /**< angle of one ADC code, rad (> 0) */
    uint8_t retune;            /**< 0/1: a window estimator follows the companion's w */
    uint8_t step_restart;      /**< 0/1: a window estimator restarts its window on a step */
} plumb_app_config;

/** Counters, all since init, 32-bit, wrapping. Each has one writer, the
 *  sample path (retunes: the main loop), and is a C11 atomic: the writer
 *  adds with a relaxed load and store (plain LDR/STR on a Cortex-M4:
 *  nothing on the sample path waits), any reader loads it (a plain read
 *  of a field is an atomic load), so the main loop reads them at any time
 *  without masking; fields read one after the other may be from different
 *  samples. */
typedef struct {
    _Atomic uint32_t processed;       /**< samples handled, one record each (rejected ones
                                           included: they have no estimate) */
    _Atomic uint32_t queue_full;      /**< records dropped because the queue was full */
    _Atomic uint32_t targets_used;    /**< training targets given to the estimator */
    _Atomic uint32_t targets_dropped; /**< targets for a sample already past, or far ahead
                                           (the ring full: plumb_app_set_target's caller counts) */
    _Atomic uint32_t nonfinite;       /**< non-finite estimates (estimator reset, not published valid) */
    _Atomic uint32_t retunes;         /**< redesigns to the companion's w swapped in (main loop) */
    _Atomic uint32_t step_restarts;   /**< window restarts on a companion step alarm */
    _Atomic uint32_t teacher_missing; /**< teacher training: samples with a target not trained
                                           because the companion was not valid */
    _Atomic uint32_t rejected_rails;  /**< ADC codes at the rails (or beyond), rejected */
    _Atomic uint32_t rejected_stuck;  /**< ADC codes of a stuck run, rejected */
    _Atomic uint32_t rejected_nonfinite; /**< angles not finite after scaling, rejected */
    _Atomic uint32_t sensor_faults;   /**< the sensor fault state raised */
    _Atomic uint32_t cov_resets;      /**< Kalman filters reset for a broken covariance
                                           (the companion's included) */
    _Atomic uint32_t weights_resets;  /**< float ADALINE weights found not finite after a
                                           non-finite estimate: the design rebuilt */
    _Atomic uint32_t range_exits;     /**< unstable equilibrium, estimators without a range
                                           check of their own (all but the ekf): times the
                                           angle left the linear interval (the app parks them) */
} plumb_app_counters;

/** The sensor checks' state (sample path; `fault` read by the main loop). */
typedef struct {
    int32_t last;            /**< the last ADC code */
    uint32_t same;           /**< samples in a row with that code (0: the last was no code) */
    uint32_t bad;            /**< rejected samples in a row */
    uint32_t good;           /**< good samples in a row while the fault is raised */
    uint32_t slow;           /**< non-zero while a sample must take the rare path:
                                  rejected ones just before, the fault raised, the slot lost */
    _Atomic uint32_t fault;  /**< the sensor fault state, 0 or 1 */
} plumb_app_sensor;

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

/** The slot's `comp` bits: what wants the companion ekf (0: it does not run). */
#define PLUMB_APP_COMP_RETUNE 1u  /**< cfg.retune (stable equilibrium only) */
#define PLUMB_APP_COMP_STEPS 2u   /**< cfg.step_restart */
#define PLUMB_APP_COMP_TEACHER 4u /**< ADALINE training in mode 1 */

/** What the sample path reads: one built estimator and its conversions. */
typedef struct {
    plumb_estimator_id id;
    float scale, null_rad, lsb_rad;
    float inv_lsb;     /**< 1 / lsb_rad */
    float lsb_q8;      /**< lsb_rad / 256: one unit of the Q.8 outputs, rad */
    uint8_t comp;      /**< PLUMB_APP_COMP_* bits */
    _Atomic uint8_t lost; /**< 1: the ADALINE's weights are not finite: no estimate until
                               plumb_app_poll has rebuilt the design (sample path sets it) */
    uint8_t guard;     /**< 1: the unstable equilibrium and an estimator without a range check
                            of its own (kf, lsq, adaline and their q31 variants): the app parks
                            it while the angle is beyond PLUMB_LINEAR_RANGE_RAD of the last
                            valid alpha_r (docs/estimators.md "Range") */
    _Atomic uint8_t parked; /**< guard: parked now (sample path writes, STATUS reads) */
    uint8_t has_last;  /**< guard: `last` holds a valid record */
    plumb_record last; /**< guard: the last valid record (sample path) */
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

/** Training progress (plumb_app_train_progress_get). */
typedef struct plumb_app_train_progress {
    uint32_t updates;         /**< NLMS updates since plumb_app_train_start */
    uint32_t within;          /**< consecutive samples within tol now */
    uint32_t teacher_missing; /**< mode 1: samples not trained, companion not valid (since start) */
    float err[3];             /**< target - output of the last trained sample, rad (t = 0) */
    float tol;                /**< the stopping rule's tolerance, rad */
    uint32_t hold;            /**< ... held for this many samples */
    uint8_t state;            /**< PLUMB_APP_TRAIN_* */
} plumb_app_train_progress;

#define PLUMB_APP_TRAIN_IDLE 0u    /**< not trained since this ADALINE was swapped in */
#define PLUMB_APP_TRAIN_RUNNING 1u /**< training */
#define PLUMB_APP_TRAIN_RULE 2u    /**< stopped by the rule: |err| <= tol, all three, `hold` samples */
#define PLUMB_APP_TRAIN_STOPPED 3u /**< stopped by the user (plumb_app_train_stop) */
#define PLUMB_APP_TRAIN_ABORTED 4u /**< aborted: back to the weights from before the start */

/** Retuning (plumb_app_poll): redesign when the companion's w is off the
 *  design's by more than this fraction of it ... */
#define PLUMB_APP_RETUNE_TOL 1e-3
/** ... with the companion acquired and its sd(w) at most this fraction of
 *  the tolerance, for one whole period of w (a new excess is armed above
 *  the tolerance and disarmed below half of it: hysteresis) ... */
#define PLUMB_APP_RETUNE_SD_FRAC 0.5
/** ... and at most one redesign per this many periods. */
#define PLUMB_APP_RETUNE_PERIODS 4u

typedef struct {
    plumb_app_config cfg;            /**< the active configuration */
    plumb_app_slot slot[2];
    plumb_app_slot *_Atomic active;  /**< read once per sample by the sample path */
    /* the reconfiguration job (main loop only) */
    uint8_t job;                     /**< 0 idle, 1 begin, 2 designing, 3 finish and swap */
    uint8_t job_retune;              /**< the job is plumb_app_poll's redesign to the companion's w */
    uint8_t job_recover;             /**< the job is plumb_app_poll's rebuild of a lost slot */
    plumb_app_config job_cfg;
    plumb_lsq_designer designer;
    union {
        double scratch[PLUMB_MAX_WINDOW]; /**< the q31 designs' DC correction (job 2) */
        plumb_ekf_f32 comp_next;          /**< the new companion, built in job 3 */
    } work;
    plumb_ekf_f32 comp;              /**< the companion ekf (run by the sample path when wanted) */
    /* retuning (main loop) */
    uint8_t rt_armed, rt_held;       /**< an excess is armed; rt_last holds off the next */
    uint32_t rt_armed_at, rt_last;   /**< `processed` when armed, at the last redesign (or failure) */
    /* training (main loop; err written by the sample path) */
    uint8_t train_state, train_backup; /**< PLUMB_APP_TRAIN_*; `weights` holds the backup */
    uint32_t train_updates0, train_teacher0;
    float train_err[3];
    plumb_app_weights weights;       /**< kept apart; also the backup for plumb_app_train_abort */
    /* training targets: main loop -> sample path, a single-producer
     * single-consumer ring (as plumb_spsc): the main loop fills
     * target[head] and then publishes it by the release store of head
     * (written by it only); the sample path reads the slots from tail up
     * to head (acquire) and gives them back by the release store of tail
     * (written by it only). A slot is never written while it can be read. */
    plumb_app_target target[PLUMB_TARGET_RING];
    _Atomic uint32_t target_head, target_tail;
    plumb_spsc queue;
    plumb_app_sensor sensor;         /**< the sensor checks (sample path) */
    plumb_app_counters cnt;
} plumb_app;

/** Validate and build everything at once (start-up, offline runner); the
 *  app is usable only on PLUMB_OK. */
plumb_status plumb_app_init(plumb_app *app, const plumb_app_config *cfg);

/** The one validation of a configuration, used by plumb_app_init (the
 *  command line), plumb_params_validate (the node: SET_PARAM,
 *  SELECT_ESTIMATOR, LOAD_CONFIG) and the retune rule: the checks that need
 *  no design, all made before anything is built. Every field; the float32
 *  range of every value the sample path uses (S, alpha_0, lsb_rad, 1 /
 *  lsb_rad, lsb_rad / 256, the angle of the largest 24-bit code); every
 *  estimator's config, whichever runs, each *_config_validate with the
 *  float32 range of what its filter holds (variances of a float32
 *  covariance within 2^-62 .. 2^62, q at most sigma_0^2, states within
 *  2^31: firmware/src/f32_range.h). What depends on the design or on the
 *  ADC unit of a fixed-point variant (rank, coefficient formats, its
 *  covariance in codes^2: PLUMB_ERR_FIXED) is checked by the job's first
 *  steps, into the shadow slot: a refusal by either changes nothing. */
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
/** 1 while a job begun by plumb_app_configure_begin runs (a retune job of
 *  plumb_app_poll does not count: configure_begin cancels it, nothing of it
 *  having changed anything yet). */
int plumb_app_busy(const plumb_app *app);
/** begin + step to the end (start-up, tests, the offline runner). */
plumb_status plumb_app_configure(plumb_app *app, const plumb_app_config *cfg);

/**
 * The app's own main-loop work; call it on every main-loop pass (the node,
 * the simulators). Retuning: when the active estimator is a window
 * estimator with cfg.retune set (stable equilibrium), not training, and
 * the companion is acquired with sd(w) <= PLUMB_APP_RETUNE_SD_FRAC times
 * the tolerance, an excess |w_ekf - w_design| > PLUMB_APP_RETUNE_TOL
 * w_design (armed above it, disarmed below half of it) held for one period
 * of w starts a redesign with omega = w_ekf (lsq and adaline models; at
 * most one per PLUMB_APP_RETUNE_PERIODS periods) through the shadow slot,
 * which this function then advances by `budget` design units per call (as
 * plumb_app_configure_step). At its swap the new slot continues the old
 * one's delay line and the phase of its time reference (the window is not
 * restarted, valid does not drop; only the coefficients change), and the
 * companion runs on; `retunes` counts it. An ADALINE starts from the new
 * design's least-squares weights: trained weights belong to their design
 * (the old ones stay kept apart, for it). A lost slot (a float ADALINE
 * whose weights are not finite, found by the sample path: weights_resets)
 * is rebuilt the same way from the running configuration, before any
 * retune: the design's least-squares weights, untrained (training state
 * idle, kept-apart weights not given back), a new window, companion and
 * time origin; a command's configure_begin replaces that job as it does a
 * retune. Returns PLUMB_PENDING while a retune or rebuild job runs,
 * PLUMB_OK otherwise (also while a configure_begin job runs: that one is
 * the caller's to step), or a failed redesign's error (nothing changed; a
 * retune is not tried again for PLUMB_APP_RETUNE_PERIODS periods, a rebuild
 * at the next call).
 */
int plumb_app_poll(plumb_app *app, uint32_t budget);

/**
 * Apply what needs no redesign from `cfg` to the running configuration:
 * scale, null, the ADALINE stopping rule (adaline.tol, adaline.hold),
 * retune, step_restart; the other fields must be those of a configuration
 * plumb_app_configure would build for them (they are not looked at). A
 * companion that these switch on starts at the next sample (reset). Errors
 * (nothing changed): plumb_app_config_check's, PLUMB_ERR_ESTIMATOR for
 * another estimator, PLUMB_ERR_FIXED when adaline-q31 cannot hold tol.
 */
plumb_status plumb_app_set_live(plumb_app *app, const plumb_app_config *cfg);

/** 1 when a configuration may run the companion ekf: a window estimator
 *  with retune or step_restart, or any ADALINE (teacher training may start
 *  at any time, as training itself is counted). */
int plumb_app_config_companion(const plumb_app_config *cfg);
/** The sample ISR of `cfg` fits half the sample period at sysclk_hz and
 *  rate_hz (cost.h: ADALINE counted as training, the companion when
 *  plumb_app_config_companion): 1, else 0. */
int plumb_app_config_fits(const plumb_app_config *cfg, uint32_t sysclk_hz, uint32_t rate_hz);
/** The companion's health (a consistent copy): 0, or -1 (nothing written)
 *  when the companion is not running. */
int plumb_app_companion_health(const plumb_app *app, plumb_ekf_health *h);

/** Change scale, null (no redesign): applied at once. */
void plumb_app_set_scale(plumb_app *app, double scale_mps2_per_rad, double null_rad);
/** Reset the active estimator (window emptied, filter back to x0, P0) and
 *  the companion with it. */
void plumb_app_reset(plumb_app *app);
/** Hand a training target (alpha_r, alpha_c, alpha_s) for the sample with
 *  sequence number `seq` (compared on 16 bits) to the sample path, through
 *  a ring (main loop only): 0, or -1 when the ring is full (the caller
 *  counts it). Targets for samples already past are dropped by the sample
 *  path (targets_dropped). */
int plumb_app_set_target(plumb_app *app, const float target[3], uint32_t seq);
/** ADALINE (either variant, whichever is selected): start training
 *  (plumb_app_train_start mode 0) / freeze (plumb_app_train_stop);
 *  PLUMB_ERR_ESTIMATOR when the selected estimator is not ADALINE. */
plumb_status plumb_app_train(plumb_app *app, int start);
/**
 * Start (or restart) training the active ADALINE. Mode 0: the three
 * targets from plumb_app_set_target (TRAINING_TARGET). Mode 1: alpha_r from
 * plumb_app_set_target, alpha_c and alpha_s from the companion ekf (the
 * teacher: its local u, v referenced by the ADALINE's phase), only once the
 * companion is valid: a sample with a target and no valid teacher is not
 * trained and is counted (teacher_missing). The current weights are backed
 * up first (into the kept-apart copy, which then holds this design's
 * weights: a set kept from another design is replaced) for
 * plumb_app_train_abort (a backup that is not finite is dropped).
 * PLUMB_ERR_ESTIMATOR when the active estimator is not ADALINE,
 * PLUMB_ERR_VALUE for another mode, PLUMB_ERR_BUSY while a reconfiguration
 * runs or the slot is lost and rebuilt (nothing changed).
 */
plumb_status plumb_app_train_start(plumb_app *app, int mode);
/** Freeze, keeping the trained weights (state STOPPED, or RULE when the
 *  rule had stopped it). PLUMB_ERR_ESTIMATOR when not ADALINE. */
plumb_status plumb_app_train_stop(plumb_app *app);
/** Back to the weights backed up by plumb_app_train_start, frozen (state
 *  ABORTED, the TRAINED flag cleared). PLUMB_ERR_ESTIMATOR when not
 *  ADALINE, PLUMB_ERR_VALUE when this ADALINE was never started,
 *  PLUMB_ERR_BUSY while the slot is lost and rebuilt (nothing changed). */
plumb_status plumb_app_train_abort(plumb_app *app);
/** Progress of the active ADALINE's training (a consistent copy): 0, or -1
 *  (nothing written) when it is not an ADALINE. */
int plumb_app_train_progress_get(const plumb_app *app, plumb_app_train_progress *p);
/** Main loop: a consistent copy of the active ADALINE's current weights
 *  with their design (id, cfg = the active adaline config, lsb_rad, shift;
 *  valid = 1): 0, or -1 (nothing written) when it is not an ADALINE, or
 *  while its weights are lost (not finite) and rebuilt (plumb_app_poll). */
int plumb_app_weights_get(const plumb_app *app, plumb_app_weights *w);
/**
 * Load weights into the active ADALINE and the kept-apart copy. They must
 * be of its variant (w->id) and design: PLUMB_ERR_SIZE for another window,
 * PLUMB_ERR_VALUE for another variant, model (dt, omega, xi, equilibrium;
 * t0 is not compared), for adaline-q31 another lsb_rad or shifts, or a
 * weight not finite (float) or outside the training clamp (q31);
 * PLUMB_ERR_ESTIMATOR when the active estimator is not ADALINE,
 * PLUMB_ERR_BUSY while the slot is lost and rebuilt. A refusal changes
 * nothing. The copy into the active ADALINE is made with the
 * sample level masked (3 K words: 6 KB at K = 512, about 2000 cycles), as
 * are plumb_app_train_abort's and, while training, plumb_app_weights_get's.
 */
plumb_status plumb_app_weights_set(plumb_app *app, const plumb_app_weights *w);
/** 1 when the selected estimator is an ADALINE in training. */
int plumb_app_training(const plumb_app *app);
/** The selected ADALINE's NLMS updates since init and whether its stopping
 *  rule was met: 0, or -1 (nothing written) when it is not an ADALINE. */
int plumb_app_adaline_info(const plumb_app *app, uint32_t *updates, int *trained);
/** The selected ekf's health and tracking figures (a consistent copy, read
 *  with the sample level masked): 0, or -1 (nothing written) when the
 *  selected estimator is not an ekf. Main loop only (STATUS, --stats). */
int plumb_app_ekf_health(const plumb_app *app, plumb_ekf_health *h);
/** The running estimator's range state (unstable equilibrium): times the
 *  state left the linear interval and whether it is parked now, from the
 *  ekf's health or from the app's guard of the others (main loop). */
void plumb_app_range(const plumb_app *app, uint32_t *exits, uint8_t *parked);
/** 1 while the sensor fault state is raised (PLUMB_SENSOR_FAULT_N rejected
 *  samples in a row, until PLUMB_SENSOR_CLEAR_N good ones), else 0. Any
 *  context (one atomic load). */
int plumb_app_sensor_fault(const plumb_app *app);
/** The per-sample function (a hal_sample_handler when cast; see
 *  plumb_app_sample_handler). */
void plumb_app_process(plumb_app *app, const hal_sample *s);
/** plumb_app_process as a hal_sample_handler (ctx = the app). */
void plumb_app_sample_handler(void *ctx, const hal_sample *s);
/** Main loop: next record, 0 on success, -1 when none. */
int plumb_app_pop(plumb_app *app, plumb_record *r);

#endif /* PLUMB_APP_H */
