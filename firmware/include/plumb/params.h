/*
 * plumb: the user-level parameters (docs/protocol.md, GET_PARAM/SET_PARAM)
 * and how they become an application configuration. Used by the CAN
 * command handler and by the host simulator's command line, so both build
 * the estimators the same way.
 */
#ifndef PLUMB_PARAMS_H
#define PLUMB_PARAMS_H

#include <stdint.h>

#include "plumb/app.h"
#include "plumb/gen/plumb_ids.h"

/* plumb_param_index (PLUMB_P_<NAME>, PLUMB_P_COUNT) and the parameters' enum
 * values (PLUMB_V_*) are the DBC's (plumb/gen/plumb_ids.h), as are each
 * one's unit, valid values and whether it redesigns (the DBC's param_NAME
 * attributes; plumb_param_check and plumb_param_redesigns read the table
 * generated from them, firmware/src/gen/plumb_params_table.h). */

/** The Kalman filter's default memory, in periods of w: q_r = q_v =
 *  sigma^2 (2/M)^2 with M = this many periods of samples (docs/estimators.md:
 *  the noise of alpha_r against the time it takes to follow a step). */
#define PLUMB_PARAMS_KF_MEMORY_PERIODS 16u

typedef struct {
    double v[PLUMB_P_COUNT]; /**< by plumb_param_index */
} plumb_params;

/** Defaults: lsq, 1 Hz, sigma 1e-5 rad, window 0 (= one period), xi 0,
 *  stable, form 1, q_r = q_v = -1 (= the Kalman default for a memory of
 *  PLUMB_PARAMS_KF_MEMORY_PERIODS periods), mu 0.02, scale 1, null 0, lsb
 *  1e-8 rad, divider 1, q_w = -1 (= PLUMB_EKF_QW_FRAC), step_threshold = -1
 *  (= the ekf's default), train_tol = -1 (= sigma / sqrt(3), ALGORITHMS.md
 *  s. 4; else rad, > 0), train_hold = 0 (= one window; else samples, >= 1),
 *  retune 0, step_restart 0 (0/1: app.h). The user gives omega_hz, sigma
 *  and, if known, xi; the rest is the field configuration. train_tol,
 *  train_hold, retune and step_restart need no redesign (plumb_app_set_live). */
void plumb_params_default(plumb_params *p);

/** Name of a parameter ("omega_hz"), NULL if the index is unknown. */
const char *plumb_param_name(unsigned index);

/** Check one value against the parameter's own range (the DBC's, not the
 *  whole configuration): PLUMB_OK, PLUMB_ERR_ESTIMATOR for an unknown index,
 *  PLUMB_ERR_VALUE when out of range (or not finite). */
plumb_status plumb_param_check(unsigned index, double value);

/** 1 when changing this parameter needs the estimators rebuilt. */
int plumb_param_redesigns(unsigned index);

/** One period of w at dt in samples: round(1 / (omega_hz dt)), at least 4
 *  (4 when either is not > 0), at most UINT32_MAX / 16. */
uint32_t plumb_params_period(const plumb_params *p, double dt_s);

/** The window in samples (0 -> one period of w at dt, clamped to 4..MAX). */
uint32_t plumb_params_window(const plumb_params *p, double dt_s);

/** Build the application configuration for sample period dt_s and time of
 *  the first sample t0_s (validation is left to plumb_app_init). Every
 *  estimator's config is filled: kf from plumb_kf_config_default with a
 *  memory of PLUMB_PARAMS_KF_MEMORY_PERIODS periods (q_r, q_v when >= 0),
 *  lsq and adaline with the window, ekf from plumb_ekf_config_default(model,
 *  sigma) with q_w = (q_w * w)^2 and step_threshold when they are >= 0;
 *  the ADALINE stopping rule from train_tol (when > 0) and train_hold (when
 *  >= 1), retune and step_restart. */
void plumb_params_to_config(const plumb_params *p, double dt_s, double t0_s,
                            plumb_app_config *cfg);

/** Validate the whole configuration these parameters give without touching
 *  any instance and without designing: every value in its range
 *  (PLUMB_ERR_VALUE), retune only with the stable equilibrium
 *  (PLUMB_ERR_RETUNE: the companion's w is not followed with the unstable
 *  one, so asking for it is refused, not ignored), then
 *  plumb_app_config_check; the
 *  design's own checks (a window too short to separate the oscillation)
 *  come from the reconfiguration job, before anything changes. */
plumb_status plumb_params_validate(const plumb_params *p, double dt_s);

#endif /* PLUMB_PARAMS_H */
