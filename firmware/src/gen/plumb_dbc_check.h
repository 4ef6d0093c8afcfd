/* Generated from tools/plumb.dbc by python -m plumb_tools.codegen; do not edit. */
/* Compile-time checks that the firmware's own enums which the DBC names
 * have the DBC's numbers: a DBC change without the C (or the other way
 * round) fails the build. Included by node.c. */
#ifndef PLUMB_GEN_PLUMB_DBC_CHECK_H
#define PLUMB_GEN_PLUMB_DBC_CHECK_H

#include "plumb/app.h"
#include "plumb/gen/plumb_ids.h"
#include "plumb/kf.h"
#include "plumb/types.h"

/* refusal reasons 1..63: plumb_status codes negated */
_Static_assert((int)PLUMB_ERR_NULL == -(int)PLUMB_REASON_NULL, "reason NULL: the DBC's number is plumb_status PLUMB_ERR_NULL negated");
_Static_assert((int)PLUMB_ERR_RATE == -(int)PLUMB_REASON_RATE, "reason RATE: the DBC's number is plumb_status PLUMB_ERR_RATE negated");
_Static_assert((int)PLUMB_ERR_OMEGA == -(int)PLUMB_REASON_OMEGA, "reason OMEGA: the DBC's number is plumb_status PLUMB_ERR_OMEGA negated");
_Static_assert((int)PLUMB_ERR_NYQUIST == -(int)PLUMB_REASON_NYQUIST, "reason NYQUIST: the DBC's number is plumb_status PLUMB_ERR_NYQUIST negated");
_Static_assert((int)PLUMB_ERR_XI == -(int)PLUMB_REASON_XI, "reason XI: the DBC's number is plumb_status PLUMB_ERR_XI negated");
_Static_assert((int)PLUMB_ERR_EQUILIBRIUM == -(int)PLUMB_REASON_EQUILIBRIUM, "reason EQUILIBRIUM: the DBC's number is plumb_status PLUMB_ERR_EQUILIBRIUM negated");
_Static_assert((int)PLUMB_ERR_T0 == -(int)PLUMB_REASON_T0, "reason T0: the DBC's number is plumb_status PLUMB_ERR_T0 negated");
_Static_assert((int)PLUMB_ERR_SIGMA == -(int)PLUMB_REASON_SIGMA, "reason SIGMA: the DBC's number is plumb_status PLUMB_ERR_SIGMA negated");
_Static_assert((int)PLUMB_ERR_WINDOW == -(int)PLUMB_REASON_WINDOW, "reason WINDOW: the DBC's number is plumb_status PLUMB_ERR_WINDOW negated");
_Static_assert((int)PLUMB_ERR_SINGULAR == -(int)PLUMB_REASON_SINGULAR, "reason SINGULAR: the DBC's number is plumb_status PLUMB_ERR_SINGULAR negated");
_Static_assert((int)PLUMB_ERR_FORM == -(int)PLUMB_REASON_FORM, "reason FORM: the DBC's number is plumb_status PLUMB_ERR_FORM negated");
_Static_assert((int)PLUMB_ERR_X0 == -(int)PLUMB_REASON_X0, "reason X0: the DBC's number is plumb_status PLUMB_ERR_X0 negated");
_Static_assert((int)PLUMB_ERR_P0 == -(int)PLUMB_REASON_P0, "reason P0: the DBC's number is plumb_status PLUMB_ERR_P0 negated");
_Static_assert((int)PLUMB_ERR_Q == -(int)PLUMB_REASON_Q, "reason Q: the DBC's number is plumb_status PLUMB_ERR_Q negated");
_Static_assert((int)PLUMB_ERR_MU == -(int)PLUMB_REASON_MU, "reason MU: the DBC's number is plumb_status PLUMB_ERR_MU negated");
_Static_assert((int)PLUMB_ERR_EPS == -(int)PLUMB_REASON_EPS, "reason EPS: the DBC's number is plumb_status PLUMB_ERR_EPS negated");
_Static_assert((int)PLUMB_ERR_TOL == -(int)PLUMB_REASON_TOL, "reason TOL: the DBC's number is plumb_status PLUMB_ERR_TOL negated");
_Static_assert((int)PLUMB_ERR_HOLD == -(int)PLUMB_REASON_HOLD, "reason HOLD: the DBC's number is plumb_status PLUMB_ERR_HOLD negated");
_Static_assert((int)PLUMB_ERR_SCALE == -(int)PLUMB_REASON_SCALE, "reason SCALE: the DBC's number is plumb_status PLUMB_ERR_SCALE negated");
_Static_assert((int)PLUMB_ERR_ESTIMATOR == -(int)PLUMB_REASON_ESTIMATOR, "reason ESTIMATOR: the DBC's number is plumb_status PLUMB_ERR_ESTIMATOR negated");
_Static_assert((int)PLUMB_ERR_SIZE == -(int)PLUMB_REASON_SIZE, "reason SIZE: the DBC's number is plumb_status PLUMB_ERR_SIZE negated");
_Static_assert((int)PLUMB_ERR_VALUE == -(int)PLUMB_REASON_VALUE, "reason VALUE: the DBC's number is plumb_status PLUMB_ERR_VALUE negated");
_Static_assert((int)PLUMB_ERR_VALID == -(int)PLUMB_REASON_VALID, "reason VALID: the DBC's number is plumb_status PLUMB_ERR_VALID negated");
_Static_assert((int)PLUMB_ERR_LSB == -(int)PLUMB_REASON_LSB, "reason LSB: the DBC's number is plumb_status PLUMB_ERR_LSB negated");
_Static_assert((int)PLUMB_ERR_FIXED == -(int)PLUMB_REASON_FIXED, "reason FIXED: the DBC's number is plumb_status PLUMB_ERR_FIXED negated");
_Static_assert((int)PLUMB_ERR_BUSY == -(int)PLUMB_REASON_BUSY, "reason BUSY: the DBC's number is plumb_status PLUMB_ERR_BUSY negated");
_Static_assert((int)PLUMB_ERR_COST == -(int)PLUMB_REASON_COST, "reason COST: the DBC's number is plumb_status PLUMB_ERR_COST negated");
_Static_assert((int)PLUMB_ERR_RETUNE == -(int)PLUMB_REASON_RETUNE, "reason RETUNE: the DBC's number is plumb_status PLUMB_ERR_RETUNE negated");

/* ESTIMATE_INFO.estimator */
_Static_assert((int)PLUMB_ESTIMATOR_KF == 0, "ESTIMATE_INFO.estimator kf is 0 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_LSQ == 1, "ESTIMATE_INFO.estimator lsq is 1 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_ADALINE == 2, "ESTIMATE_INFO.estimator adaline is 2 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_KF_Q31 == 3, "ESTIMATE_INFO.estimator kf-q31 is 3 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_LSQ_Q31 == 4, "ESTIMATE_INFO.estimator lsq-q31 is 4 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_ADALINE_Q31 == 5, "ESTIMATE_INFO.estimator adaline-q31 is 5 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_EKF == 6, "ESTIMATE_INFO.estimator ekf is 6 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_EKF_Q31 == 7, "ESTIMATE_INFO.estimator ekf-q31 is 7 in the DBC");
_Static_assert((int)PLUMB_ESTIMATOR_COUNT == 8, "ESTIMATE_INFO.estimator: the DBC names 8 values");

/* equilibrium */
_Static_assert((int)PLUMB_EQ_STABLE == 0, "equilibrium stable is 0 in the DBC");
_Static_assert((int)PLUMB_EQ_UNSTABLE == 1, "equilibrium unstable is 1 in the DBC");

/* kf_form */
_Static_assert((int)PLUMB_KF_FORM_QUADRATURE == 1, "kf_form quadrature is 1 in the DBC");
_Static_assert((int)PLUMB_KF_FORM_ODE == 2, "kf_form ode is 2 in the DBC");

#endif
