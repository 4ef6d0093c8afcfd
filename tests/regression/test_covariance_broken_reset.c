/*
 * Issue 11 "Faults", item 2 (a): a Kalman filter whose covariance had lost
 * its positive definiteness ran on.
 *
 * How it showed: nothing checked the covariance after the step. A negative
 * U-D factor D (kf, kf-q31) or an ekf covariance with an off-diagonal
 * element beyond sqrt(P_ii P_jj) (a bit flip, a numerical breakdown) gives
 * gains of the wrong size or sign; the filter published estimates marked
 * valid (kf's test is P_rr <= valid_std^2, which a negative factor only
 * makes easier to pass), until, if ever, its state became non-finite.
 *
 * The fix (plumb_app_process, docs/faults.md): after every step the
 * active Kalman filter's covariance is checked (kf, kf-q31: D positive and
 * finite, U finite; ekf, ekf-q31: the diagonal positive, P_ww >= 0, all
 * finite, P_ij^2 <= (1 + 2^-10) P_ii P_jj), and the companion ekf's after
 * its step: a broken one resets the filter, that sample is not valid,
 * counted (cov_resets).
 *
 * The property, for kf, kf-q31, ekf, ekf-q31 and the companion: a live
 * signal, one break at sample 3000 (a factor or a diagonal element made
 * negative; U not finite, or an off-diagonal element set to twice its
 * bound; a NaN): that sample is not valid, the filter was reset (back to
 * its prior), counted once; no other sample ever counts one (no false
 * alarm in 9000 samples of each); valid again at the end. (A NaN in the
 * ekf's covariance reaches its state within the step, and the ekf's own
 * non-finite guard resets it first, counted in its divergences: the
 * check after the step then finds the prior.)
 */
#include "fault_signal.h"

static plumb_app app;

#define BREAK 3000u
#define N 9000u

/* Break the covariance of the active filter (or the companion): `how` 0 a
 * negative factor or diagonal, 1 an off-diagonal element beyond its bound,
 * 2 a NaN. */
static void break_cov(int id, int companion, int how)
{
    plumb_est_any *e = &app.active->est;
    float *ud = NULL, *P = NULL;
    if (companion) P = app.comp.c.P;
    else if (id == PLUMB_ESTIMATOR_KF) ud = e->kf.ud;
    else if (id == PLUMB_ESTIMATOR_KF_Q31) ud = e->kf_q31.ud;
    else if (id == PLUMB_ESTIMATOR_EKF) P = e->ekf.c.P;
    else P = e->ekf_q31.c.P;
    if (ud != NULL) {
        if (how == 0) ud[4] = -ud[4];
        else if (how == 1) ud[1] = INFINITY;
        else ud[3] = NAN;
    } else {
        if (how == 0) P[7] = -P[7];
        else if (how == 1) P[5] = 2.0f * sqrtf(P[4] * P[7]);
        else P[8] = NAN;
    }
}

/* The filter is at its prior: P back to P0 (the first step after a reset
 * is not checked here: the reset came after the step). */
static int at_prior(int id, int companion)
{
    const plumb_est_any *e = &app.active->est;
    if (companion) return app.comp.c.P[0] == app.comp.c.p0[0] && app.comp.c.P[1] == 0.0f;
    if (id == PLUMB_ESTIMATOR_KF) return e->kf.ud[3] == (float)e->kf.cfg.p0[0] && e->kf.ud[0] == 0.0f;
    if (id == PLUMB_ESTIMATOR_KF_Q31) return e->kf_q31.ud[3] == e->kf_q31.p0[0] && e->kf_q31.ud[0] == 0.0f;
    if (id == PLUMB_ESTIMATOR_EKF) return e->ekf.c.P[0] == e->ekf.c.p0[0] && e->ekf.c.P[1] == 0.0f;
    return e->ekf_q31.c.P[0] == e->ekf_q31.c.p0[0] && e->ekf_q31.c.P[1] == 0.0f;
}

static void run(int id, int companion, int how)
{
    const char *name = plumb_estimator_name((plumb_estimator_id)id);
    plumb_app_config cfg = fault_config(id);
    if (companion) cfg.step_restart = 1; /* lsq with the companion ekf beside it */
    assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
    test_rng rng = {0x5eed0300u + (uint64_t)(id * 4 + how)};
    uint32_t valid_end = 0;
    const int ekf_nan = how == 2 && (companion || plumb_estimator_is_ekf((plumb_estimator_id)id));
    for (uint32_t i = 0; i < N; i++) {
        if (i == BREAK) break_cov(id, companion, how);
        const hal_sample s = fault_code_sample(fault_live_code(&rng, i), i);
        plumb_app_process(&app, &s);
        plumb_record r;
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        if (i == BREAK - 1u && !companion && !(r.est.flags & PLUMB_EST_VALID))
            fail_msg("%s (%d): not valid before the break", name, how);
        if (i == BREAK) {
            if (!companion && (r.est.flags & PLUMB_EST_VALID))
                fail_msg("%s (%d): the broken covariance's estimate published valid", name, how);
            if (!at_prior(id, companion)) fail_msg("%s%s (%d): not reset", name, companion ? " companion" : "", how);
        }
        plumb_ekf_health h = {0};
        if (ekf_nan) {
            assert_int_equal(companion ? plumb_app_companion_health(&app, &h)
                                       : plumb_app_ekf_health(&app, &h), 0);
        }
        if (app.cnt.cov_resets + h.divergences != (i >= BREAK ? 1u : 0u))
            fail_msg("%s%s (%d): sample %u: %u covariance resets, %u divergences", name,
                     companion ? " companion" : "", how, i, app.cnt.cov_resets, h.divergences);
        if (i >= N - 100u && (r.est.flags & PLUMB_EST_VALID)) valid_end++;
    }
    if (valid_end != 100u) fail_msg("%s (%d): not valid again at the end (%u of 100)", name, how, valid_end);
}

static void broken_covariance_resets_the_filter(void **st)
{
    (void)st;
    static const int ids[] = {PLUMB_ESTIMATOR_KF, PLUMB_ESTIMATOR_KF_Q31, PLUMB_ESTIMATOR_EKF,
                              PLUMB_ESTIMATOR_EKF_Q31};
    for (unsigned k = 0; k < sizeof ids / sizeof ids[0]; k++) {
        for (int how = 0; how < 3; how++) run(ids[k], 0, how);
    }
    for (int how = 0; how < 3; how++) run(PLUMB_ESTIMATOR_LSQ, 1, how);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(broken_covariance_resets_the_filter)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
