/* Generated from tools/plumb.dbc by python -m plumb_tools.codegen; do not edit. */
/* The parameters (GET_PARAM / SET_PARAM) as the DBC describes them
 * (attributes param_NAME, tools/plumb_tools/paramspec.py): for params.c only. */
#ifndef PLUMB_GEN_PLUMB_PARAMS_TABLE_H
#define PLUMB_GEN_PLUMB_PARAMS_TABLE_H

#include <float.h>
#include <stdint.h>

#include "plumb/gen/plumb_ids.h"

/** One piece of a parameter's valid values: lo .. hi, each end open or
 *  closed, whole numbers only when `whole`. */
typedef struct {
    double lo, hi;
    uint8_t lo_open, hi_open, whole;
} plumb_param_piece;

#define PLUMB_PARAM_PIECES_MAX 2u

typedef struct {
    const char *name;
    uint8_t redesigns; /**< 1: a change rebuilds the estimators */
    uint8_t pieces;    /**< valid: in any of piece[0 .. pieces-1] (and finite) */
    plumb_param_piece piece[PLUMB_PARAM_PIECES_MAX];
} plumb_param_spec;

static const plumb_param_spec plumb_param_specs[PLUMB_P_COUNT] = {
    [PLUMB_P_ESTIMATOR] = {"estimator", 0u, 1u, {{0.0, 7.0, 0u, 0u, 1u}}}, /* 0 kf, 1 lsq, 2 adaline, 3 kf-q31, 4 lsq-q31, 5 adaline-q31, 6 ekf, 7 ekf-q31 */
    [PLUMB_P_OMEGA_HZ] = {"omega_hz", 1u, 1u, {{0.0, DBL_MAX, 1u, 0u, 0u}}}, /* > 0 */
    [PLUMB_P_SIGMA] = {"sigma", 1u, 1u, {{0.0, DBL_MAX, 1u, 0u, 0u}}}, /* > 0 */
    [PLUMB_P_WINDOW] = {"window", 1u, 2u, {{0.0, 0.0, 0u, 0u, 1u}, {4.0, (double)PLUMB_MAX_WINDOW, 0u, 0u, 1u}}}, /* 0, or whole 4 .. PLUMB_MAX_WINDOW */
    [PLUMB_P_XI] = {"xi", 1u, 1u, {{0.0, DBL_MAX, 0u, 0u, 0u}}}, /* >= 0 */
    [PLUMB_P_EQUILIBRIUM] = {"equilibrium", 1u, 1u, {{0.0, 1.0, 0u, 0u, 1u}}}, /* 0 stable, 1 unstable */
    [PLUMB_P_KF_FORM] = {"kf_form", 1u, 1u, {{1.0, 2.0, 0u, 0u, 1u}}}, /* 1 quadrature, 2 ode */
    [PLUMB_P_Q_R] = {"q_r", 1u, 2u, {{-1.0, -1.0, 0u, 0u, 1u}, {0.0, DBL_MAX, 0u, 0u, 0u}}}, /* -1, or >= 0 */
    [PLUMB_P_Q_V] = {"q_v", 1u, 2u, {{-1.0, -1.0, 0u, 0u, 1u}, {0.0, DBL_MAX, 0u, 0u, 0u}}}, /* -1, or >= 0 */
    [PLUMB_P_MU] = {"mu", 1u, 1u, {{0.0, 2.0, 1u, 1u, 0u}}}, /* 0 < mu < 2 */
    [PLUMB_P_SCALE] = {"scale", 0u, 1u, {{-DBL_MAX, DBL_MAX, 0u, 0u, 0u}}}, /* any finite number */
    [PLUMB_P_NULL] = {"null", 0u, 1u, {{-DBL_MAX, DBL_MAX, 0u, 0u, 0u}}}, /* any finite number */
    [PLUMB_P_LSB_RAD] = {"lsb_rad", 1u, 1u, {{0.0, DBL_MAX, 1u, 0u, 0u}}}, /* > 0 */
    [PLUMB_P_TELEMETRY_DIVIDER] = {"telemetry_divider", 0u, 1u, {{1.0, 65535.0, 0u, 0u, 1u}}}, /* whole 1 .. 65535 */
    [PLUMB_P_Q_W] = {"q_w", 1u, 2u, {{-1.0, -1.0, 0u, 0u, 1u}, {0.0, DBL_MAX, 0u, 0u, 0u}}}, /* -1, or >= 0 */
    [PLUMB_P_STEP_THRESHOLD] = {"step_threshold", 1u, 2u, {{-1.0, -1.0, 0u, 0u, 1u}, {0.0, DBL_MAX, 0u, 0u, 0u}}}, /* -1, or >= 0 */
    [PLUMB_P_TRAIN_TOL] = {"train_tol", 0u, 2u, {{-1.0, -1.0, 0u, 0u, 1u}, {0.0, DBL_MAX, 1u, 0u, 0u}}}, /* -1, or > 0 */
    [PLUMB_P_TRAIN_HOLD] = {"train_hold", 0u, 1u, {{0.0, 4294967295.0, 0u, 0u, 1u}}}, /* whole 0 .. 4294967295 */
    [PLUMB_P_RETUNE] = {"retune", 0u, 1u, {{0.0, 1.0, 0u, 0u, 1u}}}, /* 0 off, 1 on */
    [PLUMB_P_STEP_RESTART] = {"step_restart", 0u, 1u, {{0.0, 1.0, 0u, 0u, 1u}}}, /* 0 off, 1 on */
    [PLUMB_P_NODE] = {"node", 0u, 1u, {{0.0, 15.0, 0u, 0u, 1u}}}, /* whole 0 .. 15 */
};

#endif
