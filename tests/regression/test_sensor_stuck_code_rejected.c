/*
 * Issue 11 "Faults", item 1 (b): a stuck ADC code was taken as data.
 *
 * How it showed: an ADC whose output stops changing (a converter stuck, a
 * data-ready read that returns the same word) gives one code every sample.
 * Every estimator took it as a perfectly quiet signal: alpha_r converged to
 * the stuck value and was published valid, for as long as it lasted;
 * nothing was counted, nothing reported.
 *
 * The fix (plumb_app_process, docs/faults.md): the PLUMB_SENSOR_STUCK_N-th
 * sample of a run of one code and every further one is rejected: not fed
 * to the estimator, a record without an estimate (NaN, PLUMB_EST_REJECTED,
 * not valid), counted (rejected_stuck). PLUMB_SENSOR_FAULT_N rejected
 * samples in a row raise the sensor fault state (counted once,
 * PLUMB_EST_SENSOR_FAULT on the records); the first live sample restarts
 * the estimator (its model lost samples), PLUMB_SENSOR_CLEAR_N live ones
 * clear the fault.
 *
 * The property, for every estimator: live codes, 1000 samples of one code,
 * live codes again: the first PLUMB_SENSOR_STUCK_N - 1 of the run are taken
 * (so short a run is still plausible), the rest rejected exactly; the fault
 * is raised PLUMB_SENSOR_FAULT_N rejections in, cleared PLUMB_SENSOR_CLEAR_N
 * live samples after the run; the first live sample is not valid (the
 * estimator restarted) and the estimator is valid again at the end.
 */
#include "fault_signal.h"

static plumb_app app;

#define RUN0 2000u  /* the stuck run: samples RUN0 .. RUN1 - 1 */
#define RUN1 3000u
#define N 9000u

static void stuck_code_is_rejected(void **st)
{
    (void)st;
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++) {
        const char *name = plumb_estimator_name((plumb_estimator_id)id);
        const plumb_app_config cfg = fault_config(id);
        assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
        test_rng rng = {0x5eed0001u + (uint64_t)id};
        int32_t stuck = 0;
        uint32_t valid_end = 0;
        for (uint32_t i = 0; i < N; i++) {
            int32_t code = fault_live_code(&rng, i);
            if (i == RUN0) stuck = code;
            if (i >= RUN0 && i < RUN1) code = stuck;
            const hal_sample s = fault_code_sample(code, i);
            plumb_app_process(&app, &s);
            plumb_record r;
            assert_int_equal(plumb_app_pop(&app, &r), 0);
            const int want_rejected = i >= RUN0 + PLUMB_SENSOR_STUCK_N - 1u && i < RUN1;
            if (((r.est.flags & PLUMB_EST_REJECTED) != 0u) != want_rejected)
                fail_msg("%s: sample %u: rejected %d, want %d", name, i,
                         (r.est.flags & PLUMB_EST_REJECTED) != 0u, want_rejected);
            if (want_rejected) {
                assert_false(r.est.flags & PLUMB_EST_VALID);
                assert_true(isnan(r.est.alpha_r) && isnan(r.accel_mps2));
            }
            /* the fault: from the FAULT_N-th rejection to CLEAR_N live samples after */
            const uint32_t raised = RUN0 + PLUMB_SENSOR_STUCK_N - 1u + PLUMB_SENSOR_FAULT_N - 1u;
            const int want_fault = i >= raised && i < RUN1 + PLUMB_SENSOR_CLEAR_N - 1u;
            if (((r.est.flags & PLUMB_EST_SENSOR_FAULT) != 0u) != want_fault)
                fail_msg("%s: sample %u: sensor fault flag %d, want %d", name, i,
                         (r.est.flags & PLUMB_EST_SENSOR_FAULT) != 0u, want_fault);
            assert_int_equal(plumb_app_sensor_fault(&app), i >= raised && i < RUN1 + PLUMB_SENSOR_CLEAR_N - 1u);
            if (i == RUN1 && (r.est.flags & PLUMB_EST_VALID))
                fail_msg("%s: the first live sample after the run is valid: not restarted", name);
            if (i >= N - 100u && (r.est.flags & PLUMB_EST_VALID)) valid_end++;
        }
        assert_int_equal(app.cnt.rejected_stuck, RUN1 - RUN0 - (PLUMB_SENSOR_STUCK_N - 1u));
        assert_int_equal(app.cnt.rejected_rails + app.cnt.rejected_nonfinite, 0);
        assert_int_equal(app.cnt.sensor_faults, 1);
        assert_int_equal(app.cnt.processed, N); /* every sample has its record */
        assert_int_equal(app.cnt.nonfinite + app.cnt.cov_resets, 0);
        if (valid_end != 100u) fail_msg("%s: not valid again at the end (%u of 100)", name, valid_end);
    }
}

/* A code may repeat: PLUMB_SENSOR_STUCK_N - 1 in a row, again and again,
 * is live; a sample given in rad has no code and ends a run. */
static void shorter_runs_are_taken(void **st)
{
    (void)st;
    const plumb_app_config cfg = fault_config(PLUMB_ESTIMATOR_LSQ_Q31);
    assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
    for (uint32_t i = 0; i < 20u * PLUMB_SENSOR_STUCK_N; i++) {
        const int32_t code = 100000 + (int32_t)(i / (PLUMB_SENSOR_STUCK_N - 1u) % 2u);
        hal_sample s = fault_code_sample(code, i);
        plumb_app_process(&app, &s);
        plumb_record r;
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        assert_false(r.est.flags & PLUMB_EST_REJECTED);
    }
    for (uint32_t i = 0; i < 20u * PLUMB_SENSOR_STUCK_N; i++) { /* every 200th in rad */
        hal_sample s = fault_code_sample(100000, i);
        if (i % 200u == 0u) {
            s.is_code = 0;
            s.angle_rad = 1e-3f;
        }
        plumb_app_process(&app, &s);
        plumb_record r;
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        assert_false(r.est.flags & PLUMB_EST_REJECTED);
    }
    assert_int_equal(app.cnt.rejected_stuck, 0);
    assert_int_equal(app.cnt.sensor_faults, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(stuck_code_is_rejected),
                                       cmocka_unit_test(shorter_runs_are_taken)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
