/*
 * Issue 11, item 2 (its last part): a non-finite estimate must never be
 * published as valid.
 *
 * How it showed: plumb-hostsim offline wrote thousands of NaN or infinite
 * rows marked valid = 1 (q_r = q_v = 1e38, --x0 1e308). On the code this
 * test was written against this did not reproduce any more: the sample
 * path (plumb_app_process) already cleared the valid flag of a non-finite
 * estimate, reset the estimator and counted it (nonfinite); the
 * configurations themselves are now refused (test_config_float32_range.c).
 * What the validation cannot bound is the data, so this test proves the
 * guard for every estimator with hostile samples (inf, NaN, +-3e38 rad in
 * a clean signal): no record marked valid holds a non-finite value, every
 * non-finite estimate is counted, and the estimator is valid again after
 * the input is clean (the reset restarted it).
 *
 * Since issue 11 "Faults" (docs/faults.md) the non-finite samples (inf,
 * NaN, -inf) never reach an estimator: the sensor checks reject them
 * (PLUMB_EST_REJECTED, no estimate, rejected_nonfinite) and the estimator
 * restarts at the next good sample; +-3e38 rad is finite and still goes
 * through (the ekf meets non-finite values there). So a rejected record
 * is not an estimate and is not counted here as one; the three non-finite
 * samples must be exactly the rejected ones.
 */
#include "test_common.h"
#include "fault_signal.h"

#include <string.h>

#include "plumb/params.h"

static plumb_app app;

#define DT FAULT_DT
#define N 6000u

static float angle_at(uint32_t i)
{
    switch (i) {
    case 2000: return INFINITY;
    case 2001: return NAN;
    case 3000: return 3e38f;
    case 3001: return -3e38f;
    case 3002: return -INFINITY;
    default: break;
    }
    const double t = (double)i * DT;
    return (float)(1e-3 + 1e-4 * cos(TWO_PI * 2.0 * t + 0.3) + 1e-5 * sin(12345.678 * (double)i * (double)i));
}

static int finite_record(const plumb_record *r)
{
    return isfinite(r->est.alpha_r) && isfinite(r->est.alpha_c) && isfinite(r->est.alpha_s) &&
           isfinite(r->est.innovation) && isfinite(r->est.innov_var) && isfinite(r->accel_mps2);
}

static void nonfinite_is_never_published_valid(void **st)
{
    (void)st;
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++) {
        plumb_app_config cfg = fault_config(id);
        assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
        uint32_t nonfinite = 0, valid_end = 0, rejected = 0;
        for (uint32_t i = 0; i < N; i++) {
            const hal_sample s = {.angle_rad = angle_at(i), .seq = i};
            plumb_app_process(&app, &s);
            plumb_record r;
            assert_int_equal(plumb_app_pop(&app, &r), 0);
            const int hostile = !isfinite(s.angle_rad);
            if ((r.est.flags & PLUMB_EST_REJECTED) != 0u) {
                rejected++;
                if (!hostile)
                    fail_msg("%s: sample %u: a finite sample rejected",
                             plumb_estimator_name((plumb_estimator_id)id), i);
                if (r.est.flags & PLUMB_EST_VALID)
                    fail_msg("%s: sample %u: a rejected sample marked valid",
                             plumb_estimator_name((plumb_estimator_id)id), i);
            } else if (hostile) {
                fail_msg("%s: sample %u: a non-finite sample reached the estimator",
                         plumb_estimator_name((plumb_estimator_id)id), i);
            } else if (!finite_record(&r)) {
                nonfinite++;
                if (r.est.flags & PLUMB_EST_VALID)
                    fail_msg("%s: sample %u: a non-finite estimate marked valid",
                             plumb_estimator_name((plumb_estimator_id)id), i);
            }
            if (i >= N - 100u && (r.est.flags & PLUMB_EST_VALID)) valid_end++;
        }
        /* every non-finite estimate was counted (the count may include
         * an accel overflow of a finite estimate: none here) */
        assert_int_equal(app.cnt.nonfinite, nonfinite);
        /* the three non-finite samples were rejected, and counted so */
        assert_int_equal(rejected, 3);
        assert_int_equal(app.cnt.rejected_nonfinite, 3);
        /* the float32 ekf met non-finite values from +-3e38 and came back */
        if (id == PLUMB_ESTIMATOR_EKF && nonfinite == 0u)
            fail_msg("%s: the hostile samples gave no non-finite estimate",
                     plumb_estimator_name((plumb_estimator_id)id));
        if (valid_end != 100u)
            fail_msg("%s: not valid again at the end (%u of the last 100)",
                     plumb_estimator_name((plumb_estimator_id)id), valid_end);
    }
}

/* Review of issue 11: an acceleration S (alpha_r - alpha_0) that overflows
 * float32 (a huge null, each value valid on its own) reset the estimator on
 * every sample, so that it never became valid and cost a reset (a delay
 * line cleared) per sample in the ISR. Now: not valid and counted, the
 * estimator left running: its alpha_r converges as without the overflow. */
static void accel_overflow_does_not_restart_the_estimator(void **st)
{
    (void)st;
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++) {
        plumb_app_config cfg = fault_config(id);
        cfg.scale_mps2_per_rad = 10.0;
        cfg.null_rad = -3e38;
        assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
        plumb_record r;
        for (uint32_t i = 0; i < 2000u; i++) {
            const double t = (double)i * DT;
            const hal_sample s = {.angle_rad = (float)(1e-3 + 1e-4 * cos(TWO_PI * 2.0 * t + 0.3)),
                                  .seq = i};
            plumb_app_process(&app, &s);
            assert_int_equal(plumb_app_pop(&app, &r), 0);
            if ((r.est.flags & PLUMB_EST_VALID) != 0u || isfinite(r.accel_mps2))
                fail_msg("%s: sample %u: an overflowing acceleration published (valid %u)",
                         plumb_estimator_name((plumb_estimator_id)id), i,
                         (unsigned)(r.est.flags & PLUMB_EST_VALID));
        }
        assert_int_equal(app.cnt.nonfinite, 2000u);
        if (!(fabs((double)r.est.alpha_r - 1e-3) < 2e-5))
            fail_msg("%s: alpha_r %g at the end: the estimator was restarted",
                     plumb_estimator_name((plumb_estimator_id)id), (double)r.est.alpha_r);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(nonfinite_is_never_published_valid),
                                       cmocka_unit_test(accel_overflow_does_not_restart_the_estimator)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
