/*
 * Issue 11 "Faults", item 1 (c): an ADC code at the rails was taken as data.
 *
 * How it showed: the ADS131M02 clips an input beyond its full scale to
 * 7FFFFFh or 800000h (docs: ads131m02.h); a tilt or a shock beyond the
 * range gave those codes, and the estimators took them as the angle: the
 * float32 ones published valid estimates of a clipped signal, the
 * fixed-point ones clamped them (PLUMB_EST_SATURATED) and went on. A code
 * given by a source as an int32 beyond 24 bits was taken the same way.
 *
 * The fix (plumb_app_process, docs/faults.md): a code at or beyond the
 * rails (PLUMB_CODE_MAX, PLUMB_CODE_MIN: the limits the fixed-point path
 * already saturates to) is rejected: not fed to the estimator, no estimate
 * (NaN, PLUMB_EST_REJECTED, not valid), counted (rejected_rails); a burst
 * of PLUMB_SENSOR_FAULT_N in a row raises the sensor fault state; the
 * first good sample restarts the estimator.
 *
 * The property, for every estimator: a short burst (10 samples, below
 * PLUMB_SENSOR_FAULT_N) and a long one (200) of codes at and beyond both
 * rails in a live signal: exactly those samples rejected, counted; the
 * fault raised only by the long one; one code inside the rails is live;
 * the estimator valid again at the end.
 */
#include "fault_signal.h"

static plumb_app app;

#define N 9000u

/* The burst codes: both rails and beyond (an int32 source). */
static int32_t rail_code(uint32_t i)
{
    static const int32_t c[] = {PLUMB_CODE_MAX, PLUMB_CODE_MIN, INT32_MAX, INT32_MIN,
                                PLUMB_CODE_MAX + 1, PLUMB_CODE_MIN - 1};
    return c[i % (sizeof c / sizeof c[0])];
}

static int in_burst(uint32_t i)
{
    return (i >= 1500u && i < 1510u) || (i >= 2000u && i < 2200u);
}

static void codes_at_the_rails_are_rejected(void **st)
{
    (void)st;
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++) {
        const char *name = plumb_estimator_name((plumb_estimator_id)id);
        const plumb_app_config cfg = fault_config(id);
        assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
        test_rng rng = {0x5eed0100u + (uint64_t)id};
        uint32_t valid_end = 0, rejected = 0;
        for (uint32_t i = 0; i < N; i++) {
            int32_t code = fault_live_code(&rng, i);
            if (in_burst(i)) code = rail_code(i);
            if (i == 1000u) code = PLUMB_CODE_MAX - 1; /* inside: live */
            if (i == 1001u) code = PLUMB_CODE_MIN + 1;
            const hal_sample s = fault_code_sample(code, i);
            plumb_app_process(&app, &s);
            plumb_record r;
            assert_int_equal(plumb_app_pop(&app, &r), 0);
            const int rej = (r.est.flags & PLUMB_EST_REJECTED) != 0u;
            if (rej != in_burst(i)) fail_msg("%s: sample %u (code %d): rejected %d", name, i, code, rej);
            if (rej) {
                rejected++;
                assert_false(r.est.flags & PLUMB_EST_VALID);
                assert_true(isnan(r.est.alpha_r) && isnan(r.est.alpha_c) && isnan(r.accel_mps2));
                assert_int_equal(r.fx[0], 0);
            }
            if (i < 2000u + PLUMB_SENSOR_FAULT_N - 1u) assert_false(r.est.flags & PLUMB_EST_SENSOR_FAULT);
            if (i == 2199u) assert_true(r.est.flags & PLUMB_EST_SENSOR_FAULT);
            if ((i == 1510u || i == 2200u) && (r.est.flags & PLUMB_EST_VALID))
                fail_msg("%s: sample %u: valid right after a burst: not restarted", name, i);
            if (i >= N - 100u && (r.est.flags & PLUMB_EST_VALID)) valid_end++;
        }
        assert_int_equal(rejected, 210);
        assert_int_equal(app.cnt.rejected_rails, 210);
        assert_int_equal(app.cnt.rejected_stuck + app.cnt.rejected_nonfinite, 0);
        assert_int_equal(app.cnt.sensor_faults, 1);
        assert_false(plumb_app_sensor_fault(&app));
        assert_int_equal(app.cnt.nonfinite + app.cnt.cov_resets, 0);
        if (valid_end != 100u) fail_msg("%s: not valid again at the end (%u of 100)", name, valid_end);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(codes_at_the_rails_are_rejected)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
