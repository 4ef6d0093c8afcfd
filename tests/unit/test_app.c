#include "test_common.h"

#include <math.h>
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
    plumb_ekf_config_default(&c.ekf, &m, 1e-5);
    c.scale_mps2_per_rad = 9.80665;
    c.null_rad = 1e-4;
    c.lsb_rad = 1e-8;
    return c;
}

/* Switch the estimator through a (synchronous) reconfiguration. */
static plumb_status select_est(plumb_estimator_id id)
{
    plumb_app_config c = app.cfg;
    c.estimator = id;
    return plumb_app_configure(&app, &c);
}

static void feed(const hal_sample *s) { plumb_app_process(&app, s); }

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
    c = cfg(PLUMB_ESTIMATOR_LSQ);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    assert_int_equal(select_est((plumb_estimator_id)PLUMB_ESTIMATOR_COUNT), PLUMB_ERR_ESTIMATOR);
    assert_null(plumb_estimator_name((plumb_estimator_id)PLUMB_ESTIMATOR_COUNT));
}

/* The Linux sample source: the handler runs once per sample taken, a tick
 * without a sample is counted late, nothing is invented. */
static void source_counts_and_records(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    hal_counters h0, h;
    hal_counters_get(&h0);
    const unsigned long busy0 = hal_linux_isr_busy_count();
    plumb_record r;
    hal_linux_sensor_tick(); /* nothing arrived: counted, nothing invented */
    hal_counters_get(&h);
    assert_int_equal(h.samples_late - h0.samples_late, 1);
    assert_int_equal(plumb_app_pop(&app, &r), -1);
    for (uint32_t i = 0; i < 600; i++) {
        const hal_sample s = {.angle_rad = 2e-3f, .seq = 100 + i};
        if (i % 2) {
            hal_linux_sensor_inject(&s);
            hal_linux_sensor_tick();
        } else {
            hal_linux_sensor_deliver(&s);
        }
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        assert_int_equal(r.seq, 100 + i);
        assert_int_equal(r.estimator, PLUMB_ESTIMATOR_LSQ);
    }
    assert_true(r.est.flags & PLUMB_EST_VALID);
    assert_near(r.accel_mps2, 9.80665 * (2e-3 - 1e-4), 1e-6);
    assert_int_equal(app.cnt.processed, 600);
    hal_counters_get(&h);
    assert_int_equal(h.samples_received - h0.samples_received, 600);
    assert_int_equal(hal_linux_isr_busy_count() - busy0, 600);
    /* two samples before one tick: the older is counted missed */
    const hal_sample a = {.seq = 1}, b = {.seq = 2};
    hal_linux_sensor_inject(&a);
    hal_linux_sensor_inject(&b);
    hal_linux_sensor_tick();
    hal_counters_get(&h);
    assert_int_equal(h.samples_missed - h0.samples_missed, 1);
    assert_int_equal(plumb_app_pop(&app, &r), 0);
    assert_int_equal(r.seq, 2);
    hal_sensor_set_handler(NULL, NULL);
}

static void queue_overflow_is_counted(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_KF);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    for (uint32_t i = 0; i < PLUMB_SPSC_CAPACITY + 5; i++) {
        const hal_sample s = {.angle_rad = 0.0f, .seq = i};
        feed(&s);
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
    assert_int_equal(select_est(PLUMB_ESTIMATOR_ADALINE), PLUMB_OK);
    assert_int_equal(plumb_app_train(&app, 1), PLUMB_OK);
    plumb_record r;
    const float tg[3] = {0.0f, 0.0f, 0.0f};
    for (uint32_t i = 0; i < 501; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        assert_int_equal(plumb_app_set_target(&app, tg, i), 0);
        feed(&s);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
    }
    assert_int_equal(r.estimator, PLUMB_ESTIMATOR_ADALINE);
    assert_true(app.active->est.adaline.updates >= 1);
}

static void adc_codes_are_scaled_by_lsb(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    c.lsb_rad = 2.5e-7;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    const hal_sample s = {.code = -8388608, .is_code = 1, .seq = 7};
    feed(&s);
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
            feed(&s);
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
    assert_int_equal(select_est(PLUMB_ESTIMATOR_LSQ_Q31), PLUMB_OK);
    assert_int_equal(plumb_app_train(&app, 1), PLUMB_ERR_ESTIMATOR);
    assert_false(plumb_app_training(&app));
}

/* Targets pass through a ring: one for a later sample waits for it, one for
 * a sample already past is dropped and counted; two sent before the sample
 * path ran are both used, each by its own sample (regression: the old
 * one-slot hand-off lost or tore the first). */
static void targets_pass_through_a_ring(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_ADALINE);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    assert_int_equal(plumb_app_train(&app, 1), PLUMB_OK);
    plumb_record r;
    const float tg[3] = {0.0f, 0.0f, 0.0f};
    for (uint32_t i = 0; i < 500; i++) { /* fill the window, no targets */
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        feed(&s);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
    }
    assert_true(r.est.flags & PLUMB_EST_NOTARGET);
    assert_int_equal(plumb_app_set_target(&app, tg, 500), 0);
    assert_int_equal(plumb_app_set_target(&app, tg, 501), 0);
    assert_int_equal(plumb_app_set_target(&app, tg, 499), 0); /* already past */
    assert_int_equal(plumb_app_set_target(&app, tg, 503), 0); /* waits */
    assert_int_equal(plumb_app_set_target(&app, tg, 20000), 0); /* far ahead: dropped, not blocking */
    for (uint32_t i = 500; i < 504; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        feed(&s);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        assert_int_equal((r.est.flags & PLUMB_EST_NOTARGET) != 0, i == 502);
    }
    const hal_sample later = {.angle_rad = 1e-3f, .seq = 504};
    feed(&later); /* the far one, behind 503, goes now */
    assert_int_equal(plumb_app_pop(&app, &r), 0);
    assert_int_equal(app.cnt.targets_dropped, 2);
    assert_int_equal(app.cnt.targets_used, 3);
    assert_int_equal(app.active->est.adaline.updates, 3);
    for (uint32_t i = 0; i < PLUMB_TARGET_RING; i++) assert_int_equal(plumb_app_set_target(&app, tg, 900), 0);
    assert_int_equal(plumb_app_set_target(&app, tg, 900), -1); /* full: refused, the caller counts */
}

/* A reconfiguration is designed in bounded steps while the active estimator
 * keeps running with bit-identical outputs; the swap happens at the end. */
static void reconfigure_in_bounded_steps(void **st)
{
    (void)st;
    static plumb_app ref;
    for (int id = PLUMB_ESTIMATOR_KF; id < PLUMB_ESTIMATOR_COUNT; id++) {
        plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ_Q31);
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        assert_int_equal(plumb_app_init(&ref, &c), PLUMB_OK);
        plumb_app_config n = c;
        n.estimator = (plumb_estimator_id)id;
        n.lsq.model.omega_rad_s *= 1.01;
        n.lsq.window = 400;
        n.adaline.model = n.lsq.model;
        n.adaline.window = 400;
        assert_int_equal(plumb_app_configure_begin(&app, &n), PLUMB_OK);
        assert_true(plumb_app_busy(&app));
        assert_int_equal(plumb_app_configure_begin(&app, &n), PLUMB_ERR_BUSY);
        uint32_t steps = 0, seq = 0;
        int rc;
        while ((rc = plumb_app_configure_step(&app, 8)) == PLUMB_PENDING) {
            const hal_sample s = {.code = (int32_t)(1000 * (seq % 7)), .is_code = 1, .seq = seq};
            seq++;
            plumb_record a, b;
            plumb_app_process(&app, &s);
            plumb_app_process(&ref, &s);
            assert_int_equal(plumb_app_pop(&app, &a), 0);
            assert_int_equal(plumb_app_pop(&ref, &b), 0);
            assert_int_equal(a.estimator, PLUMB_ESTIMATOR_LSQ_Q31);
            assert_memory_equal(a.fx, b.fx, sizeof a.fx);
            steps++;
        }
        assert_int_equal(rc, PLUMB_OK);
        assert_false(plumb_app_busy(&app));
        /* a lsq design of K = 400 is >= 2K basis evaluations: >= 100 steps of 8
         * (the Kalman filters design nothing in steps) */
        if (id != PLUMB_ESTIMATOR_KF && id != PLUMB_ESTIMATOR_KF_Q31 &&
            !plumb_estimator_is_ekf((plumb_estimator_id)id))
            assert_true(steps >= 100);
        assert_int_equal(app.cfg.estimator, id);
        const hal_sample s = {.code = 5, .is_code = 1, .seq = seq};
        plumb_app_process(&app, &s);
        plumb_record a;
        assert_int_equal(plumb_app_pop(&app, &a), 0);
        assert_int_equal(a.estimator, id);
    }
}

/* A configuration the design refuses (here: a window too short to separate
 * the oscillation) changes nothing: configuration and active estimator stay
 * byte-identical, and it keeps running. */
static void refused_design_changes_nothing(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    for (uint32_t i = 0; i < 600; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        feed(&s);
    }
    static plumb_app_slot before;
    const plumb_app_config cfg_before = app.cfg;
    memcpy(&before, app.active, sizeof before);
    plumb_app_config bad = c;
    bad.lsq.window = 4;
    bad.lsq.model.omega_rad_s = 1e-3; /* 4 samples of a 1e-3 rad/s oscillation: singular */
    assert_int_equal(plumb_app_configure(&app, &bad), PLUMB_ERR_SINGULAR);
    assert_memory_equal(&app.cfg, &cfg_before, sizeof cfg_before);
    assert_memory_equal(app.active, &before, sizeof before);
    bad = c;
    bad.scale_mps2_per_rad = 1e39; /* beyond float32: refused before any work */
    assert_int_equal(plumb_app_configure(&app, &bad), PLUMB_ERR_SCALE);
    assert_memory_equal(app.active, &before, sizeof before);
    plumb_record r;
    while (plumb_app_pop(&app, &r) == 0) {}
    const hal_sample s = {.angle_rad = 1e-3f, .seq = 600};
    feed(&s);
    assert_int_equal(plumb_app_pop(&app, &r), 0);
    assert_true(r.est.flags & PLUMB_EST_VALID);
}

/* Trained ADALINE weights survive a switch to another estimator and back. */
static void trained_weights_are_kept_apart(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_ADALINE);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    assert_int_equal(plumb_app_train(&app, 1), PLUMB_OK);
    const float tg[3] = {2e-3f, 0.0f, 0.0f};
    for (uint32_t i = 0; i < 700; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        (void)plumb_app_set_target(&app, tg, i);
        feed(&s);
    }
    static float trained[3 * 500];
    assert_int_equal(plumb_adaline_f32_export(&app.active->est.adaline, trained, 3 * 500), PLUMB_OK);
    assert_int_equal(select_est(PLUMB_ESTIMATOR_KF), PLUMB_OK);
    assert_int_equal(select_est(PLUMB_ESTIMATOR_ADALINE), PLUMB_OK);
    assert_memory_equal(app.active->est.adaline.w, trained, sizeof trained);
    /* a redesign of the same ADALINE (mu): its own trained weights, not the
     * design's (regression: they were kept only after the new one loaded) */
    assert_int_equal(plumb_app_train(&app, 1), PLUMB_OK);
    for (uint32_t i = 700; i < 900; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        (void)plumb_app_set_target(&app, tg, i);
        feed(&s);
    }
    assert_int_equal(plumb_adaline_f32_export(&app.active->est.adaline, trained, 3 * 500), PLUMB_OK);
    plumb_app_config mu = app.cfg;
    mu.adaline.mu = 0.05;
    assert_int_equal(plumb_app_configure(&app, &mu), PLUMB_OK);
    assert_memory_equal(app.active->est.adaline.w, trained, sizeof trained);
    /* another design: the weights do not belong to it */
    plumb_app_config d = app.cfg;
    d.adaline.window = 400;
    assert_int_equal(plumb_app_configure(&app, &d), PLUMB_OK);
    assert_true(app.active->est.adaline.w[0] != trained[0] || app.active->est.adaline.w[1] != trained[1]);
}

/* A non-finite estimate is never published as valid: reset and counted. */
static void nonfinite_is_never_valid(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_KF);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    plumb_record r;
    for (uint32_t i = 0; i < 3000; i++) {
        const hal_sample s = {.angle_rad = i == 2000 ? INFINITY : 1e-3f, .seq = i};
        feed(&s);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        if (i >= 2000 && i < 2003) assert_false(r.est.flags & PLUMB_EST_VALID);
    }
    assert_int_equal(app.cnt.nonfinite, 1);
}

/* The estimator table: every id has its name (ekf = 6, ekf-q31 = 7, the
 * DBC's numbers), and the kinds the table gives. */
static void estimator_table(void **st)
{
    (void)st;
    static const char *const names[PLUMB_ESTIMATOR_COUNT] = {
        "kf", "lsq", "adaline", "kf-q31", "lsq-q31", "adaline-q31", "ekf", "ekf-q31"};
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++) {
        const plumb_estimator_id e = (plumb_estimator_id)id;
        assert_string_equal(plumb_estimator_name(e), names[id]);
        assert_int_equal(plumb_estimator_from_name(names[id]), id);
        assert_int_equal(plumb_estimator_is_fixed(e), id >= PLUMB_ESTIMATOR_KF_Q31 &&
                                                          id != PLUMB_ESTIMATOR_EKF);
        assert_int_equal(plumb_estimator_is_adaline(e),
                         id == PLUMB_ESTIMATOR_ADALINE || id == PLUMB_ESTIMATOR_ADALINE_Q31);
        assert_int_equal(plumb_estimator_is_ekf(e),
                         id == PLUMB_ESTIMATOR_EKF || id == PLUMB_ESTIMATOR_EKF_Q31);
    }
    assert_int_equal(PLUMB_ESTIMATOR_EKF, 6);
    assert_int_equal(PLUMB_ESTIMATOR_EKF_Q31, 7);
    const plumb_estimator_id bad = (plumb_estimator_id)PLUMB_ESTIMATOR_COUNT;
    assert_false(plumb_estimator_is_fixed(bad) || plumb_estimator_is_adaline(bad) ||
                 plumb_estimator_is_ekf(bad));
    assert_int_equal(plumb_estimator_from_name(NULL), -1);
}

/* ekf and ekf-q31 run from the app (the fixed one on codes, its Q.8 outputs
 * converted as the other fixed-point ones); the health accessor answers for
 * an ekf only, with the running instance's figures; the ADALINE hooks
 * refuse it. */
static void ekf_runs_and_reports_health(void **st)
{
    (void)st;
    for (int id = PLUMB_ESTIMATOR_EKF; id <= PLUMB_ESTIMATOR_EKF_Q31; id++) {
        plumb_app_config c = cfg((plumb_estimator_id)id);
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        plumb_record r = {0};
        for (uint32_t i = 0; i < 3000; i++) {
            const double a = 1e-3 + 2e-3 * sin(TWO_PI * 2.0 * i * 1e-3);
            hal_sample s = {.code = (int32_t)floor(a / 1e-8 + 0.5), .is_code = 1, .seq = i};
            if (id == PLUMB_ESTIMATOR_EKF) {
                s.is_code = 0;
                s.angle_rad = (float)a;
            }
            feed(&s);
            assert_int_equal(plumb_app_pop(&app, &r), 0);
        }
        assert_int_equal(r.estimator, id);
        if (id == PLUMB_ESTIMATOR_EKF_Q31)
            assert_true(r.est.alpha_r == (float)r.fx[0] * (float)(1e-8 / 256.0));
        plumb_ekf_health h, d;
        memset(&h, 0x55, sizeof h);
        assert_int_equal(plumb_app_ekf_health(&app, &h), 0);
        if (id == PLUMB_ESTIMATOR_EKF) plumb_ekf_f32_health(&app.active->est.ekf, &d);
        else plumb_ekf_q31_health(&app.active->est.ekf_q31, &d);
        assert_true(h.w == d.w && h.sd_w == d.sd_w && h.nis == d.nis);
        assert_int_equal(h.steps, d.steps);
        assert_int_equal(h.divergences, d.divergences);
        assert_int_equal(h.acquired, d.acquired);
        assert_int_equal(plumb_app_train(&app, 1), PLUMB_ERR_ESTIMATOR);
        assert_false(plumb_app_training(&app));
        uint32_t updates = 7;
        int trained = 7;
        assert_int_equal(plumb_app_adaline_info(&app, &updates, &trained), -1);
        assert_true(updates == 7 && trained == 7);
    }
    /* another estimator: -1, nothing written */
    assert_int_equal(select_est(PLUMB_ESTIMATOR_LSQ), PLUMB_OK);
    plumb_ekf_health h;
    memset(&h, 0x55, sizeof h);
    assert_int_equal(plumb_app_ekf_health(&app, &h), -1);
    const uint8_t *b = (const uint8_t *)&h;
    for (size_t i = 0; i < sizeof h; i++) assert_int_equal(b[i], 0x55);
    /* an ADALINE's counters come through the same table */
    assert_int_equal(select_est(PLUMB_ESTIMATOR_ADALINE), PLUMB_OK);
    uint32_t updates = 7;
    int trained = 7;
    assert_int_equal(plumb_app_adaline_info(&app, &updates, &trained), 0);
    assert_true(updates == 0 && trained == 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(init_errors),
        cmocka_unit_test(source_counts_and_records),
        cmocka_unit_test(queue_overflow_is_counted),
        cmocka_unit_test(select_and_train_target),
        cmocka_unit_test(adc_codes_are_scaled_by_lsb),
        cmocka_unit_test(targets_pass_through_a_ring),
        cmocka_unit_test(reconfigure_in_bounded_steps),
        cmocka_unit_test(refused_design_changes_nothing),
        cmocka_unit_test(trained_weights_are_kept_apart),
        cmocka_unit_test(nonfinite_is_never_valid),
        cmocka_unit_test(fixed_point_estimators_run_from_the_isr),
        cmocka_unit_test(estimator_table),
        cmocka_unit_test(ekf_runs_and_reports_health),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
