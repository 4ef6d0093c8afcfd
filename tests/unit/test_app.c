#include "test_common.h"

#include <string.h>

#include "hal_linux.h"
#include "plumb/app.h"

static plumb_app app;

static plumb_app_config cfg(plumb_estimator_id id)
{
    plumb_app_config c;
    memset(&c, 0, sizeof c);
    const plumb_model_config m = test_model();
    c.estimator = id;
    plumb_kf_config_default(&c.kf, &m, PLUMB_KF_FORM_QUADRATURE, 1e-5, 500);
    c.lsq.model = m;
    c.lsq.window = 500;
    plumb_adaline_config_default(&c.adaline, &m, 500, 1e-5);
    c.scale_mps2_per_rad = 9.80665;
    c.null_rad = 1e-4;
    c.lsb_rad = 1e-8;
    return c;
}

static void init_errors(void **st)
{
    (void)st;
    plumb_app_config c = cfg((plumb_estimator_id)9);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_ERR_ESTIMATOR);
    c = cfg(PLUMB_ESTIMATOR_LSQ); c.scale_mps2_per_rad = NAN;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_ERR_SCALE);
    c = cfg(PLUMB_ESTIMATOR_LSQ); c.kf.sigma0 = 0;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_ERR_SIGMA);
    c = cfg(PLUMB_ESTIMATOR_LSQ); c.adaline.mu = 2.0;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_ERR_MU);
    assert_int_equal(plumb_app_select(&app, (plumb_estimator_id)PLUMB_ESTIMATOR_COUNT), PLUMB_ERR_ESTIMATOR);
    assert_null(plumb_estimator_name((plumb_estimator_id)PLUMB_ESTIMATOR_COUNT));
}

static void isr_counts_and_records(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    plumb_record r;
    plumb_app_sample_isr(&app); /* nothing arrived: counted, nothing invented */
    assert_int_equal(app.cnt.stale, 1);
    assert_int_equal(plumb_app_pop(&app, &r), -1);
    for (uint32_t i = 0; i < 600; i++) {
        const hal_sample s = {.angle_rad = 2e-3f, .seq = 100 + i};
        hal_linux_sensor_inject(&s);
        plumb_app_sample_isr(&app);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        assert_int_equal(r.seq, 100 + i);
        assert_int_equal(r.estimator, PLUMB_ESTIMATOR_LSQ);
    }
    assert_true(r.est.flags & PLUMB_EST_VALID);
    assert_near(r.accel_mps2, 9.80665 * (2e-3 - 1e-4), 1e-6);
    assert_int_equal(app.cnt.processed, 600);
    assert_int_equal(app.cnt.isr_calls, 601);
    assert_int_equal(app.cnt.processed + app.cnt.stale, app.cnt.isr_calls);
    assert_int_equal(hal_linux_isr_busy_count(), 601);
}

static void queue_overflow_is_counted(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_KF);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    for (uint32_t i = 0; i < PLUMB_SPSC_CAPACITY + 5; i++) {
        const hal_sample s = {.angle_rad = 0.0f, .seq = i};
        hal_linux_sensor_inject(&s);
        plumb_app_sample_isr(&app);
    }
    assert_int_equal(app.cnt.queue_full, 5);
    plumb_record r;
    assert_int_equal(plumb_app_pop(&app, &r), 0);
    assert_int_equal(r.seq, 0); /* the oldest were kept */
}

static void select_and_train_target(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_KF);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    assert_int_equal(plumb_app_select(&app, PLUMB_ESTIMATOR_ADALINE), PLUMB_OK);
    plumb_adaline_f32_train_start(&app.adaline);
    plumb_record r;
    const float tg[3] = {0.0f, 0.0f, 0.0f};
    for (uint32_t i = 0; i < 501; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        hal_linux_sensor_inject(&s);
        plumb_app_set_target(&app, tg, i);
        plumb_app_sample_isr(&app);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
    }
    assert_int_equal(r.estimator, PLUMB_ESTIMATOR_ADALINE);
    assert_true(app.adaline.updates >= 1);
}

static void adc_codes_are_scaled_by_lsb(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    c.lsb_rad = 2.5e-7;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    const hal_sample s = {.code = -8388608, .is_code = 1, .seq = 7};
    hal_linux_sensor_inject(&s);
    plumb_app_sample_isr(&app);
    plumb_record r;
    assert_int_equal(plumb_app_pop(&app, &r), 0);
    assert_true(r.angle == (float)-8388608 * 2.5e-7f);
    c.lsb_rad = 0.0;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_ERR_LSB);
    c.lsb_rad = NAN;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_ERR_LSB);
}

/* Each fixed-point estimator runs from the app on codes, and on rad samples
 * quantised with lsb_rad; the record carries the Q.8 values and their rad. */
static void fixed_point_estimators_run_from_the_isr(void **st)
{
    (void)st;
    for (int id = PLUMB_ESTIMATOR_KF_Q31; id <= PLUMB_ESTIMATOR_ADALINE_Q31; id++) {
        plumb_app_config c = cfg((plumb_estimator_id)id);
        c.lsb_rad = 2.5e-7;
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        assert_true(plumb_estimator_is_fixed((plumb_estimator_id)id));
        assert_int_equal(plumb_estimator_from_name(plumb_estimator_name((plumb_estimator_id)id)), id);
        plumb_record r = {0};
        for (uint32_t i = 0; i < 2000; i++) {
            hal_sample s = {.code = 1000000, .is_code = 1, .seq = i};
            if (i % 2) { /* the same value given in rad */
                s.is_code = 0;
                s.angle_rad = 1000000 * 2.5e-7f;
            }
            hal_linux_sensor_inject(&s);
            plumb_app_sample_isr(&app);
            assert_int_equal(plumb_app_pop(&app, &r), 0);
        }
        assert_int_equal(r.estimator, id);
        assert_true(r.est.flags & PLUMB_EST_VALID);
        assert_near(r.fx[0], 1000000 * 256, id == PLUMB_ESTIMATOR_KF_Q31 ? 256 : 0);
        assert_true(r.est.alpha_r == (float)r.fx[0] * (float)(2.5e-7 / 256.0));
    }
    assert_int_equal(plumb_estimator_from_name("lsq-q15"), -1);
    assert_int_equal(plumb_app_train(&app, 1), PLUMB_OK); /* adaline-q31 selected */
    assert_true(plumb_app_training(&app));
    assert_int_equal(plumb_app_select(&app, PLUMB_ESTIMATOR_LSQ_Q31), PLUMB_OK);
    assert_int_equal(plumb_app_train(&app, 1), PLUMB_ERR_ESTIMATOR);
    assert_false(plumb_app_training(&app));
}

static void target_for_another_sample_is_discarded(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_ADALINE);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    plumb_adaline_f32_train_start(&app.adaline);
    plumb_record r;
    const float tg[3] = {0.0f, 0.0f, 0.0f};
    for (uint32_t i = 0; i < 600; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        hal_linux_sensor_inject(&s);
        plumb_app_set_target(&app, tg, i + 1); /* the wrong sample */
        plumb_app_sample_isr(&app);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
    }
    assert_int_equal(app.adaline.updates, 0);
    assert_true(r.est.flags & PLUMB_EST_NOTARGET);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(init_errors),
        cmocka_unit_test(isr_counts_and_records),
        cmocka_unit_test(queue_overflow_is_counted),
        cmocka_unit_test(select_and_train_target),
        cmocka_unit_test(adc_codes_are_scaled_by_lsb),
        cmocka_unit_test(target_for_another_sample_is_discarded),
        cmocka_unit_test(fixed_point_estimators_run_from_the_isr),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
