/*
 * Issue 11 "Faults", item 1 (e): a non-finite angle reached the estimator.
 *
 * How it showed: a sample whose angle is not finite (a NaN or an infinity
 * from a simulator, a recording or a corrupt sample in rad) was stepped
 * into the estimator; the non-finite estimate it made was caught after the
 * step (not valid, estimator reset, counted as a non-finite estimate), so
 * the sensor's fault looked like the estimator's, and the estimator's
 * state had already taken the value (the float32 ADALINE's and the ekf's
 * with it, until the reset).
 *
 * The fix (plumb_app_process, docs/faults.md): the angle after scaling is
 * checked before anything else: a non-finite one is rejected (not fed to
 * the estimator nor the companion, no estimate, PLUMB_EST_REJECTED,
 * counted rejected_nonfinite), the estimator restarts at the next good
 * sample.
 *
 * The property, for every estimator, and the companion running beside the
 * window estimators (retune, step_restart): NaN, +inf, -inf samples in a
 * live signal are rejected, and none reaches an estimator (no non-finite
 * estimate at all); valid again at the end.
 */
#include "fault_signal.h"

static plumb_app app;

#define N 9000u

static float angle_at(test_rng *rng, uint32_t i)
{
    switch (i) {
    case 1500: return NAN;
    case 1501: return INFINITY;
    case 2500: return -INFINITY;
    default: break;
    }
    return (float)((double)fault_live_code(rng, i) * 1e-8);
}

static void nonfinite_angles_are_rejected(void **st)
{
    (void)st;
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++) {
        const char *name = plumb_estimator_name((plumb_estimator_id)id);
        plumb_app_config cfg = fault_config(id);
        cfg.retune = 1;       /* a window estimator: the companion runs too */
        cfg.step_restart = 1;
        assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
        test_rng rng = {0x5eed0200u + (uint64_t)id};
        uint32_t valid_end = 0;
        for (uint32_t i = 0; i < N; i++) {
            const hal_sample s = {.angle_rad = angle_at(&rng, i), .seq = i};
            plumb_app_process(&app, &s);
            plumb_record r;
            assert_int_equal(plumb_app_pop(&app, &r), 0);
            const int bad = !isfinite(s.angle_rad);
            if (((r.est.flags & PLUMB_EST_REJECTED) != 0u) != bad)
                fail_msg("%s: sample %u: rejected %d", name, i, (r.est.flags & PLUMB_EST_REJECTED) != 0u);
            if (bad) assert_false(r.est.flags & PLUMB_EST_VALID);
            if ((i == 1502u || i == 2501u) && (r.est.flags & PLUMB_EST_VALID))
                fail_msg("%s: sample %u: valid right after a rejected one: not restarted", name, i);
            if (i >= N - 100u && (r.est.flags & PLUMB_EST_VALID)) valid_end++;
        }
        assert_int_equal(app.cnt.rejected_nonfinite, 3);
        assert_int_equal(app.cnt.nonfinite, 0); /* the estimator never met one */
        assert_int_equal(app.cnt.sensor_faults, 0);
        assert_int_equal(app.cnt.cov_resets, 0);
        if (valid_end != 100u) fail_msg("%s: not valid again at the end (%u of 100)", name, valid_end);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(nonfinite_angles_are_rejected)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
