#include "test_common.h"
#include "test_app_config.h"

#include <math.h>
#include <string.h>

#include "hal_linux.h"
#include "plumb/app.h"
#include "plumb/params.h"

static plumb_app app;

static plumb_app_config cfg(plumb_estimator_id id) { return test_app_config(id, 500); }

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

/* A non-finite estimate is never published as valid: reset and counted. A
 * non-finite sample never reaches the estimator (docs/faults.md): rejected,
 * no estimate, counted, the filter restarted at the next good sample. */
static void nonfinite_is_never_valid(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_KF);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    plumb_record r;
    for (uint32_t i = 0; i < 3000; i++) {
        const hal_sample s = {.angle_rad = i == 2000 ? INFINITY : 1e-3f, .seq = i};
        if (i == 2600) app.active->est.kf.x2 = INFINITY; /* the state itself */
        feed(&s);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        if (i >= 2000 && i < 2003) assert_false(r.est.flags & PLUMB_EST_VALID);
        assert_int_equal((r.est.flags & PLUMB_EST_REJECTED) != 0, i == 2000);
        if (i == 2000) assert_true(isnan(r.est.alpha_r) && isnan(r.accel_mps2));
        if (i == 2600) assert_false(r.est.flags & PLUMB_EST_VALID);
        if (i == 2599 || i == 2999) assert_true(r.est.flags & PLUMB_EST_VALID);
    }
    assert_int_equal(app.cnt.nonfinite, 1);
    assert_int_equal(app.cnt.rejected_nonfinite, 1);
    assert_int_equal(app.cnt.processed, 3000);
    assert_int_equal(app.active->est.kf.x2 == app.active->est.kf.x2, 1); /* reset: finite */
}

/* The sensor fault state (docs/faults.md): raised at exactly
 * PLUMB_SENSOR_FAULT_N rejected samples in a row (a sensor that fails
 * FAULT_N - 1 at a time between good samples never raises it), cleared at
 * exactly PLUMB_SENSOR_CLEAR_N good ones in a row (a rejected sample starts
 * that count again); each raise counted once; every record of the state
 * flagged; the counters by reason. */
static uint32_t fault_seq;
static plumb_record fault_feed(int bad)
{
    const uint32_t i = fault_seq++;
    const hal_sample s = {.code = bad ? PLUMB_CODE_MIN : 1000 + (int32_t)(i % 5u), .is_code = 1, .seq = i};
    feed(&s);
    plumb_record r;
    assert_int_equal(plumb_app_pop(&app, &r), 0);
    assert_int_equal((r.est.flags & PLUMB_EST_REJECTED) != 0, bad);
    return r;
}

static void sensor_fault_state_hysteresis(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ_Q31);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    fault_seq = 0;
    for (int k = 0; k < 50; k++) { /* FAULT_N - 1 bad, one good: never raised */
        for (uint32_t j = 0; j + 1u < PLUMB_SENSOR_FAULT_N; j++) (void)fault_feed(1);
        assert_false(fault_feed(0).est.flags & PLUMB_EST_SENSOR_FAULT);
    }
    assert_false(plumb_app_sensor_fault(&app));
    assert_int_equal(app.cnt.sensor_faults, 0);
    for (uint32_t j = 0; j + 1u < PLUMB_SENSOR_FAULT_N; j++) {
        assert_false(fault_feed(1).est.flags & PLUMB_EST_SENSOR_FAULT);
    }
    assert_true(fault_feed(1).est.flags & PLUMB_EST_SENSOR_FAULT); /* the FAULT_N-th */
    assert_true(plumb_app_sensor_fault(&app));
    for (int k = 0; k < 100; k++) (void)fault_feed(1); /* still one raise */
    for (uint32_t j = 0; j + 1u < PLUMB_SENSOR_CLEAR_N; j++) { /* CLEAR_N - 1 good, one bad */
        const plumb_record r = fault_feed(0);
        assert_true(r.est.flags & PLUMB_EST_SENSOR_FAULT);
        assert_true(isfinite(r.est.alpha_r)); /* estimated while in fault */
    }
    assert_true(fault_feed(1).est.flags & PLUMB_EST_SENSOR_FAULT);
    for (uint32_t j = 0; j + 1u < PLUMB_SENSOR_CLEAR_N; j++) {
        assert_true(fault_feed(0).est.flags & PLUMB_EST_SENSOR_FAULT);
    }
    assert_true(plumb_app_sensor_fault(&app));
    assert_false(fault_feed(0).est.flags & PLUMB_EST_SENSOR_FAULT); /* the CLEAR_N-th */
    assert_false(plumb_app_sensor_fault(&app));
    assert_int_equal(app.cnt.sensor_faults, 1);
    assert_int_equal(app.cnt.rejected_rails, 50u * (PLUMB_SENSOR_FAULT_N - 1u) + PLUMB_SENSOR_FAULT_N + 101u);
    /* carried across a reconfiguration (the sensor's, not the estimator's) */
    for (uint32_t j = 0; j < PLUMB_SENSOR_FAULT_N; j++) (void)fault_feed(1);
    assert_int_equal(select_est(PLUMB_ESTIMATOR_KF_Q31), PLUMB_OK);
    assert_true(plumb_app_sensor_fault(&app));
    assert_true(fault_feed(0).est.flags & PLUMB_EST_SENSOR_FAULT);
    assert_int_equal(app.cnt.sensor_faults, 2);
}

/* The stuck test counts exactly: the PLUMB_SENSOR_STUCK_N-th equal code is
 * the first rejected, at the rails wins over stuck (counted once), a
 * different code starts a new run. */
static void stuck_run_counted_exactly(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_KF);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    uint32_t seq = 0;
    for (int run = 0; run < 3; run++) {
        const int32_t code = run == 2 ? PLUMB_CODE_MAX : 4242 + run;
        for (uint32_t j = 1; j <= PLUMB_SENSOR_STUCK_N + 10u; j++) {
            const hal_sample s = {.code = code, .is_code = 1, .seq = seq++};
            feed(&s);
            plumb_record r;
            assert_int_equal(plumb_app_pop(&app, &r), 0);
            assert_int_equal((r.est.flags & PLUMB_EST_REJECTED) != 0, run == 2 || j >= PLUMB_SENSOR_STUCK_N);
        }
    }
    assert_int_equal(app.cnt.rejected_stuck, 2u * 11u);
    assert_int_equal(app.cnt.rejected_rails, PLUMB_SENSOR_STUCK_N + 10u);
    assert_int_equal(app.cnt.processed, 3u * (PLUMB_SENSOR_STUCK_N + 10u));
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

/* ---- companion ekf, retune, step restart, teacher, weights, live params ---- */

/* A recording: alpha_r + a sin(phase) + noise, the phase the integral of
 * w(t) = w0 (1 + drift t / T) (T = 60 s); a step of alpha_r at step_at. */
typedef struct {
    test_rng rng;
    double w0, drift, phase, ar, amp, step, sigma;
    uint32_t step_at, i;
} rec_sig;

static rec_sig rec_make(double drift, uint32_t step_at, double step)
{
    rec_sig r = {{777}, TWO_PI * 2.0, drift, 0.3, 1e-3, 1e-3, step, 1e-5, step_at, 0};
    return r;
}
/* the next sample (1 kHz) and its true alpha_r */
static hal_sample rec_next(rec_sig *r, double *ar)
{
    const double t = r->i * 1e-3;
    *ar = r->ar + (r->i >= r->step_at ? r->step : 0.0);
    const double a = *ar + r->amp * sin(r->phase) + r->sigma * test_gauss(&r->rng);
    r->phase += r->w0 * (1.0 + r->drift * t / 60.0) * 1e-3;
    const hal_sample s = {.angle_rad = (float)a, .seq = r->i};
    r->i++;
    return s;
}

/* The companion runs only when wanted: not for lsq without retune or
 * step_restart, not for an ekf (which has its own), not for an ADALINE that
 * does not train with the teacher; and it is reset with its slot. */
static void companion_runs_only_when_wanted(void **st)
{
    (void)st;
    static plumb_ekf_f32 before;
    const plumb_estimator_id ids[] = {PLUMB_ESTIMATOR_LSQ, PLUMB_ESTIMATOR_ADALINE,
                                      PLUMB_ESTIMATOR_KF, PLUMB_ESTIMATOR_EKF};
    plumb_ekf_health h;
    for (unsigned n = 0; n < 4; n++) {
        plumb_app_config c = cfg(ids[n]);
        c.retune = c.step_restart = (uint8_t)(n >= 2); /* no effect for kf, ekf */
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        memcpy(&before, &app.comp, sizeof before);
        rec_sig r = rec_make(0.0, UINT32_MAX, 0.0);
        for (uint32_t i = 0; i < 2000; i++) {
            double ar;
            const hal_sample s = rec_next(&r, &ar);
            feed(&s);
            plumb_record rr;
            assert_int_equal(plumb_app_pop(&app, &rr), 0);
            assert_int_equal(plumb_app_poll(&app, UINT32_MAX), PLUMB_OK);
        }
        assert_memory_equal(&app.comp, &before, sizeof before);
        assert_int_equal(app.active->comp, 0);
        assert_int_equal(plumb_app_companion_health(&app, &h), -1);
    }
    /* wanted: it runs, on the slot's samples, and plumb_app_reset resets it */
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    c.step_restart = 1;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    rec_sig r = rec_make(0.0, UINT32_MAX, 0.0);
    for (uint32_t i = 0; i < 6000; i++) {
        double ar;
        const hal_sample s = rec_next(&r, &ar);
        feed(&s);
    }
    assert_int_equal(plumb_app_companion_health(&app, &h), 0);
    assert_true(h.acquired);
    assert_near(h.w, TWO_PI * 2.0, 1e-3 * TWO_PI * 2.0);
    plumb_app_reset(&app);
    assert_int_equal(plumb_app_companion_health(&app, &h), 0);
    assert_false(h.acquired);
    assert_int_equal(h.since_restart, 0);
    assert_true(h.w == (float)(TWO_PI * 2.0));
}

/* Retune: a recording whose w drifts 2 % in a minute; lsq with retune
 * follows the companion's w through redesigns swapped in without a restart
 * (valid never drops, the window goes on: alpha_r right after a swap is
 * bit for bit that of a fresh lsq of the new design on the same samples),
 * and its error is far smaller than without. */
static void retune_follows_a_drifting_w(void **st)
{
    (void)st;
    static plumb_lsq_f32 fresh;
    double rms[2];
    for (int on = 0; on < 2; on++) {
        plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
        c.retune = (uint8_t)on;
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        rec_sig r = rec_make(0.02, UINT32_MAX, 0.0);
        static float hist[60000];
        double se = 0.0;
        uint32_t n = 0, checked = 0, retunes = 0;
        for (uint32_t i = 0; i < 60000; i++) {
            double ar;
            const hal_sample s = rec_next(&r, &ar);
            hist[i] = s.angle_rad;
            feed(&s);
            plumb_record rr;
            assert_int_equal(plumb_app_pop(&app, &rr), 0);
            if (i >= 499) assert_true(rr.est.flags & PLUMB_EST_VALID);
            if (i >= 10000) {
                se += (rr.est.alpha_r - ar) * (rr.est.alpha_r - ar);
                n++;
            }
            if (app.cnt.retunes != retunes && checked < 3) {
                /* the first sample after a swap against a fresh design */
                const plumb_lsq_config lc = {app.cfg.lsq.model, 500};
                assert_int_equal(plumb_lsq_f32_init(&fresh, &lc), PLUMB_OK);
                plumb_estimate fe;
                for (uint32_t j = i + 1u - 500u; j <= i; j++) plumb_lsq_f32_step(&fresh, hist[j], &fe);
                assert_true(rr.est.alpha_r == fe.alpha_r);
                checked++;
            }
            retunes = app.cnt.retunes;
            if (i % 10u == 0u) { /* the main loop, every 10 ms */
                const int rc = plumb_app_poll(&app, 64);
                assert_true(rc == PLUMB_OK || rc == PLUMB_PENDING);
            }
        }
        rms[on] = sqrt(se / n);
        if (on) {
            assert_true(app.cnt.retunes >= 8 && app.cnt.retunes <= 40);
            assert_true(checked >= 3);
            /* the design follows w: within twice the tolerance at the end */
            const double w_end = TWO_PI * 2.0 * 1.02;
            assert_near(app.cfg.lsq.model.omega_rad_s, w_end, 2.0 * PLUMB_APP_RETUNE_TOL * w_end);
            assert_true(app.cfg.adaline.model.omega_rad_s == app.cfg.lsq.model.omega_rad_s);
        } else {
            assert_int_equal(app.cnt.retunes, 0);
        }
    }
    assert_true(rms[1] < rms[0] / 5.0);
    assert_true(rms[1] < 2e-6); /* near the window's noise, sigma / sqrt(K) = 4.5e-7 */
}

/* A retune job gives way to a reconfiguration begun meanwhile (nothing of
 * it had changed anything), and training holds retuning off. */
static void retune_gives_way(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_ADALINE);
    c.retune = 1;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    rec_sig r = rec_make(0.0, UINT32_MAX, 0.0);
    r.w0 *= 1.01; /* 1 % off the design */
    assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_OK);
    for (uint32_t i = 0; i < 8000; i++) {
        double ar;
        const hal_sample s = rec_next(&r, &ar);
        feed(&s);
        assert_int_equal(plumb_app_poll(&app, 64), PLUMB_OK); /* training: no retune */
    }
    assert_int_equal(plumb_app_train_stop(&app), PLUMB_OK);
    int rc = PLUMB_OK;
    for (uint32_t i = 0; i < 2000 && rc != PLUMB_PENDING; i++) {
        double ar;
        const hal_sample s = rec_next(&r, &ar);
        feed(&s);
        rc = plumb_app_poll(&app, 8);
    }
    assert_int_equal(rc, PLUMB_PENDING);
    assert_false(plumb_app_busy(&app));
    plumb_app_config d = cfg(PLUMB_ESTIMATOR_LSQ);
    assert_int_equal(plumb_app_configure_begin(&app, &d), PLUMB_OK);
    assert_true(plumb_app_busy(&app));
    assert_int_equal(plumb_app_poll(&app, 8), PLUMB_OK); /* not its job to step */
    while ((rc = plumb_app_configure_step(&app, 8)) == PLUMB_PENDING) {}
    assert_int_equal(rc, PLUMB_OK);
    assert_int_equal(app.cfg.estimator, PLUMB_ESTIMATOR_LSQ);
    assert_true(app.cfg.lsq.model.omega_rad_s == TWO_PI * 2.0);
    assert_int_equal(app.cnt.retunes, 0);
}

/* Step restart: a step of alpha_r; lsq over 4 periods with step_restart
 * empties its window when the companion alarms (once, or twice when the
 * first restart left a residual: ekf.h), so valid drops until K samples
 * after the last restart and the first valid estimate then is of samples
 * since the step; without it the window mixes both sides for K samples. */
static void step_restart_follows_the_samples_since_the_step(void **st)
{
    (void)st;
    const uint32_t K = 2000, at = 20250;
    const double step = 2e-4;
    for (int on = 0; on < 2; on++) {
        plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
        c.lsq.window = K;
        c.step_restart = (uint8_t)on;
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        rec_sig r = rec_make(0.0, at, step);
        uint32_t first_invalid = 0, invalid = 0, back = 0, last_restart = 0, restarts = 0;
        double worst_valid = 0.0, err_back = 1.0;
        for (uint32_t i = 0; i < at + 3u * K; i++) {
            double ar;
            const hal_sample s = rec_next(&r, &ar);
            feed(&s);
            plumb_record rr;
            assert_int_equal(plumb_app_pop(&app, &rr), 0);
            if (app.cnt.step_restarts != restarts) last_restart = i;
            restarts = app.cnt.step_restarts;
            if (i < at) continue;
            const double e = fabs(rr.est.alpha_r - ar);
            if (!(rr.est.flags & PLUMB_EST_VALID)) {
                if (invalid++ == 0) first_invalid = i;
            } else if (invalid > 0 && back == 0) {
                back = i;
                err_back = e;
            } else if (i > at + 1000u && invalid == 0) {
                if (e > worst_valid) worst_valid = e;
            }
        }
        if (on) {
            assert_true(app.cnt.step_restarts >= 1 && app.cnt.step_restarts <= 2);
            assert_int_equal(back, last_restart + K - 1u); /* valid at the K-th new sample */
            assert_int_equal(invalid, back - first_invalid); /* one stretch */
            assert_true(first_invalid > at && first_invalid < at + 2u * 500u + 20u);
            assert_true(last_restart < first_invalid + 2u * 500u + 20u);
            assert_true(err_back < 2e-6); /* sigma / sqrt(K) = 2.2e-7 */
        } else {
            assert_int_equal(app.cnt.step_restarts, 0);
            assert_int_equal(invalid, 0);
            assert_true(worst_valid > 0.2 * step); /* the window mixes both sides */
        }
    }
}

/* Training API: start (mode 0/1), stop, abort, progress; refusals. */
static void train_start_stop_abort_progress(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    plumb_app_train_progress p;
    memset(&p, 0x55, sizeof p);
    assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_ERR_ESTIMATOR);
    assert_int_equal(plumb_app_train_stop(&app), PLUMB_ERR_ESTIMATOR);
    assert_int_equal(plumb_app_train_abort(&app), PLUMB_ERR_ESTIMATOR);
    assert_int_equal(plumb_app_train_progress_get(&app, &p), -1);
    assert_int_equal(((const uint8_t *)&p)[0], 0x55);
    for (int id = PLUMB_ESTIMATOR_ADALINE; id <= PLUMB_ESTIMATOR_ADALINE_Q31; id += 3) {
        c = cfg((plumb_estimator_id)id);
        c.adaline.hold = 0xFFFFFFFFu; /* never stops by the rule here */
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
        assert_int_equal(p.state, PLUMB_APP_TRAIN_IDLE);
        assert_int_equal(plumb_app_train_abort(&app), PLUMB_ERR_VALUE); /* nothing to go back to */
        assert_int_equal(plumb_app_train_start(&app, 2), PLUMB_ERR_VALUE);
        assert_int_equal(plumb_app_train_start(&app, -1), PLUMB_ERR_VALUE);
        assert_false(plumb_app_training(&app));
        { /* regression: a reconfiguration under way would end the training at
           * its swap, silently: refused while it runs, nothing changed */
            plumb_app_config c2 = c;
            c2.adaline.model.omega_rad_s *= 1.01;
            assert_int_equal(plumb_app_configure_begin(&app, &c2), PLUMB_OK);
            assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_ERR_BUSY);
            assert_false(plumb_app_training(&app));
            assert_int_equal(plumb_app_configure(&app, &c), PLUMB_ERR_BUSY);
            while (plumb_app_configure_step(&app, 1000000u) == PLUMB_PENDING) {}
            assert_int_equal(plumb_app_configure(&app, &c), PLUMB_OK); /* back */
        }
        static plumb_app_weights w0, w1, w2;
        assert_int_equal(plumb_app_weights_get(&app, &w0), 0);
        assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_OK);
        assert_true(plumb_app_training(&app));
        const float tg[3] = {2e-3f, 1e-4f, 0.0f};
        for (uint32_t i = 0; i < 800; i++) {
            /* codes with a little noise (a constant one is stuck: docs/faults.md) */
            const hal_sample s = {.angle_rad = 1e-3f, .code = 100000 + (int32_t)(i & 1u),
                                  .is_code = id != 2, .seq = i};
            (void)plumb_app_set_target(&app, tg, i);
            feed(&s);
        }
        assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
        assert_int_equal(p.state, PLUMB_APP_TRAIN_RUNNING);
        assert_int_equal(p.updates, 800 - 499);
        assert_int_equal(p.teacher_missing, 0);
        assert_true(p.err[0] != 0.0f && isfinite(p.err[0]) && isfinite(p.err[1]));
        assert_true(p.tol == (float)c.adaline.tol && p.hold == c.adaline.hold);
        assert_int_equal(plumb_app_train_stop(&app), PLUMB_OK);
        assert_false(plumb_app_training(&app));
        assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
        assert_int_equal(p.state, PLUMB_APP_TRAIN_STOPPED);
        assert_int_equal(plumb_app_weights_get(&app, &w1), 0);
        assert_memory_not_equal(&w1.w, &w0.w, 3u * 500u * 4u); /* trained, kept */
        assert_int_equal(plumb_app_train_abort(&app), PLUMB_OK);
        assert_int_equal(plumb_app_weights_get(&app, &w2), 0);
        assert_memory_equal(&w2.w, &w0.w, 3u * 500u * 4u); /* back to before the start */
        assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
        assert_int_equal(p.state, PLUMB_APP_TRAIN_ABORTED);
        assert_false(plumb_app_training(&app));
        /* the old entry point is the same start / stop */
        assert_int_equal(plumb_app_train(&app, 1), PLUMB_OK);
        assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
        assert_int_equal(p.state, PLUMB_APP_TRAIN_RUNNING);
        assert_int_equal(plumb_app_train(&app, 0), PLUMB_OK);
        assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
        assert_int_equal(p.state, PLUMB_APP_TRAIN_STOPPED);
    }
    /* the rule: within tol for `hold` samples -> state RULE */
    c = cfg(PLUMB_ESTIMATOR_ADALINE);
    c.adaline.hold = 20;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_OK);
    const float tg[3] = {1e-3f, 0.0f, 0.0f}; /* what the lsq start already gives */
    for (uint32_t i = 0; i < 600; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        (void)plumb_app_set_target(&app, tg, i);
        feed(&s);
    }
    assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
    assert_int_equal(p.state, PLUMB_APP_TRAIN_RULE);
    assert_false(plumb_app_training(&app));
    assert_int_equal(plumb_app_train_stop(&app), PLUMB_OK);
    assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
    assert_int_equal(p.state, PLUMB_APP_TRAIN_RULE);
}

/* Mode 1: the companion is the teacher for alpha_c, alpha_s (alpha_r from
 * the targets). Until it is valid the samples are counted, not trained;
 * then the network learns an oscillation 0.5 % off its design: its alpha_r
 * on fresh data is better than the untrained start, and its alpha_c,
 * alpha_s end close to the teacher's. */
static void teacher_trains_adaline(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_ADALINE);
    c.adaline.hold = 0xFFFFFFFFu;
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    rec_sig r = rec_make(0.0, UINT32_MAX, 0.0);
    r.w0 *= 1.005;
    assert_int_equal(app.active->comp, 0);
    double se0 = 0.0;
    for (uint32_t i = 0; i < 3000; i++) { /* untrained */
        double ar;
        const hal_sample s = rec_next(&r, &ar);
        feed(&s);
        plumb_record rr;
        assert_int_equal(plumb_app_pop(&app, &rr), 0);
        if (i >= 1000) se0 += (rr.est.alpha_r - ar) * (rr.est.alpha_r - ar);
    }
    assert_int_equal(plumb_app_train_start(&app, 1), PLUMB_OK);
    assert_int_equal(app.active->comp, PLUMB_APP_COMP_TEACHER);
    plumb_app_train_progress p;
    for (uint32_t i = 3000; i < 43000; i++) {
        double ar;
        const hal_sample s = rec_next(&r, &ar);
        const float tg[3] = {(float)ar, 1.0f, 1.0f}; /* c, s: the teacher's instead */
        (void)plumb_app_set_target(&app, tg, s.seq);
        feed(&s);
        plumb_record rr;
        assert_int_equal(plumb_app_pop(&app, &rr), 0);
        if (i == 3100) {
            assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
            assert_int_equal(p.teacher_missing, 101); /* its first period: not valid */
            assert_int_equal(p.updates, 0);
        }
    }
    assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
    assert_int_equal(p.state, PLUMB_APP_TRAIN_RUNNING);
    assert_true(p.teacher_missing >= 500 && p.teacher_missing < 6000);
    assert_int_equal(p.teacher_missing, app.cnt.teacher_missing);
    assert_true(p.updates > 30000);
    assert_true(fabs(p.err[1]) < 5e-5 && fabs(p.err[2]) < 5e-5); /* amplitude 1e-3 */
    assert_int_equal(plumb_app_train_stop(&app), PLUMB_OK);
    assert_int_equal(app.active->comp, 0); /* not wanted any more */
    double se1 = 0.0;
    for (uint32_t i = 0; i < 3000; i++) { /* frozen, fresh data */
        double ar;
        const hal_sample s = rec_next(&r, &ar);
        feed(&s);
        plumb_record rr;
        assert_int_equal(plumb_app_pop(&app, &rr), 0);
        if (i >= 1000) se1 += (rr.est.alpha_r - ar) * (rr.est.alpha_r - ar);
    }
    assert_true(se1 < se0 / 4.0);
}

/* Weights get / set: a consistent copy out; in only for the same variant
 * and design, into the active ADALINE and the kept-apart copy; a refusal
 * changes nothing. */
static void weights_get_and_set(void **st)
{
    (void)st;
    static plumb_app_weights w, bad, got;
    static plumb_app_slot before;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_KF);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    memset(&w, 0x55, sizeof w);
    assert_int_equal(plumb_app_weights_get(&app, &w), -1);
    assert_int_equal(((const uint8_t *)&w)[0], 0x55);
    for (int id = PLUMB_ESTIMATOR_ADALINE; id <= PLUMB_ESTIMATOR_ADALINE_Q31; id += 3) {
        c = cfg((plumb_estimator_id)id);
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        assert_int_equal(plumb_app_weights_get(&app, &w), 0);
        assert_true(w.valid && w.id == (plumb_estimator_id)id && w.cfg.window == 500);
        const size_t n = 3u * 500u * 4u;
        if (id == PLUMB_ESTIMATOR_ADALINE) {
            assert_memory_equal(&w.w, app.active->est.adaline.w, n);
            w.w.f[7] *= 1.5f;
        } else {
            assert_memory_equal(&w.w, app.active->est.adaline_q31.w, n);
            assert_memory_equal(w.shift, app.active->est.adaline_q31.shift, 3);
            w.w.q[7] += 3;
        }
        memcpy(&before, app.active, sizeof before);
        bad = w; bad.cfg.window = 400;
        assert_int_equal(plumb_app_weights_set(&app, &bad), PLUMB_ERR_SIZE);
        bad = w; bad.id = id == 2 ? PLUMB_ESTIMATOR_ADALINE_Q31 : PLUMB_ESTIMATOR_ADALINE;
        assert_int_equal(plumb_app_weights_set(&app, &bad), PLUMB_ERR_VALUE);
        bad = w; bad.cfg.model.omega_rad_s *= 1.001;
        assert_int_equal(plumb_app_weights_set(&app, &bad), PLUMB_ERR_VALUE);
        bad = w;
        if (id == PLUMB_ESTIMATOR_ADALINE) {
            bad.w.f[3] = NAN;
        } else {
            bad.w.q[3] = INT32_MAX; /* beyond the training clamp 2^30 (K = 500) */
            assert_int_equal(plumb_app_weights_set(&app, &bad), PLUMB_ERR_VALUE);
            bad = w; bad.shift[1]++;
            assert_int_equal(plumb_app_weights_set(&app, &bad), PLUMB_ERR_VALUE);
            bad = w; bad.lsb_rad *= 2.0;
        }
        assert_int_equal(plumb_app_weights_set(&app, &bad), PLUMB_ERR_VALUE);
        assert_memory_equal(app.active, &before, sizeof before);
        assert_false(app.weights.valid);
        /* accepted: active and kept apart (a switch away and back gives them) */
        assert_int_equal(plumb_app_weights_set(&app, &w), PLUMB_OK);
        assert_int_equal(plumb_app_weights_get(&app, &got), 0);
        assert_memory_equal(&got.w, &w.w, n);
        assert_int_equal(select_est(PLUMB_ESTIMATOR_KF), PLUMB_OK);
        assert_int_equal(select_est((plumb_estimator_id)id), PLUMB_OK);
        assert_int_equal(plumb_app_weights_get(&app, &got), 0);
        assert_memory_equal(&got.w, &w.w, n);
    }
}

/* What needs no redesign is applied live: the stopping rule, retune,
 * step_restart, scale; the slot stays (no restart); refusals change nothing. */
static void live_settings_without_redesign(void **st)
{
    (void)st;
    for (int id = PLUMB_ESTIMATOR_ADALINE; id <= PLUMB_ESTIMATOR_ADALINE_Q31; id += 3) {
        plumb_app_config c = cfg((plumb_estimator_id)id);
        assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
        plumb_record r;
        for (uint32_t i = 0; i < 600; i++) {
            const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
            feed(&s);
            assert_int_equal(plumb_app_pop(&app, &r), 0);
        }
        plumb_app_slot *slot = app.active;
        plumb_app_config n = c;
        n.adaline.tol = 3e-6;
        n.adaline.hold = 7;
        n.retune = 1;
        n.scale_mps2_per_rad = 2.0;
        assert_int_equal(plumb_app_set_live(&app, &n), PLUMB_OK);
        assert_ptr_equal(app.active, slot);
        assert_true(app.cfg.adaline.tol == 3e-6 && app.cfg.adaline.hold == 7 && app.cfg.retune == 1);
        assert_int_equal(slot->comp, PLUMB_APP_COMP_RETUNE);
        if (id == PLUMB_ESTIMATOR_ADALINE) {
            assert_true(slot->est.adaline.tol == 3e-6f && slot->est.adaline.cfg.hold == 7);
        } else {
            assert_int_equal(slot->est.adaline_q31.tol, (int32_t)floor(3e-6 / 1e-8 * 256.0 + 0.5));
            assert_int_equal(slot->est.adaline_q31.cfg.hold, 7);
        }
        plumb_app_train_progress p;
        assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
        assert_true(p.tol == 3e-6f && p.hold == 7);
        const hal_sample s = {.angle_rad = 1e-3f, .seq = 600};
        feed(&s);
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        assert_true(r.est.flags & PLUMB_EST_VALID); /* the window went on */
        assert_near(r.accel_mps2, 2.0 * (1e-3 - 1e-4), 1e-6);
        plumb_ekf_health h;
        assert_int_equal(plumb_app_companion_health(&app, &h), 0); /* started */
        /* refused: nothing changes */
        static plumb_app_slot before;
        memcpy(&before, app.active, sizeof before);
        const plumb_app_config cfg_before = app.cfg;
        plumb_app_config b = app.cfg;
        b.estimator = PLUMB_ESTIMATOR_LSQ;
        assert_int_equal(plumb_app_set_live(&app, &b), PLUMB_ERR_ESTIMATOR);
        b = app.cfg;
        b.retune = 2;
        assert_int_equal(plumb_app_set_live(&app, &b), PLUMB_ERR_VALUE);
        b = app.cfg;
        b.adaline.tol = 0.0;
        assert_int_equal(plumb_app_set_live(&app, &b), PLUMB_ERR_TOL);
        if (id == PLUMB_ESTIMATOR_ADALINE_Q31) {
            b = app.cfg;
            b.adaline.tol = 1e3; /* 2.56e13 codes * 2^-8: beyond int32 */
            assert_int_equal(plumb_app_set_live(&app, &b), PLUMB_ERR_FIXED);
        }
        assert_memory_equal(app.active, &before, sizeof before);
        assert_memory_equal(&app.cfg, &cfg_before, sizeof cfg_before);
        n.retune = 0;
        n.step_restart = 1;
        assert_int_equal(plumb_app_set_live(&app, &n), PLUMB_OK);
        assert_int_equal(app.active->comp, PLUMB_APP_COMP_STEPS);
    }
}

/* The cost check knows the companion: any ADALINE counts it (teacher
 * training may start at any time), lsq only with retune or step_restart. */
static void config_fits_counts_the_companion(void **st)
{
    (void)st;
    const uint32_t sysclk = 168000000u;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_LSQ);
    c.lsq.window = c.adaline.window = 900;
    assert_true(plumb_app_config_fits(&c, sysclk, 4000));
    assert_false(plumb_app_config_companion(&c));
    c.step_restart = 1;
    assert_true(plumb_app_config_companion(&c));
    assert_false(plumb_app_config_fits(&c, sysclk, 4000)); /* lsq + companion: K <= 824 */
    c.lsq.window = c.adaline.window = 824;
    assert_true(plumb_app_config_fits(&c, sysclk, 4000));
    c = cfg(PLUMB_ESTIMATOR_ADALINE);
    assert_true(plumb_app_config_companion(&c));
    c.lsq.window = c.adaline.window = 358;
    assert_true(plumb_app_config_fits(&c, sysclk, 4000));
    c.lsq.window = c.adaline.window = 359;
    assert_false(plumb_app_config_fits(&c, sysclk, 4000));
    c = cfg(PLUMB_ESTIMATOR_EKF);
    c.retune = c.step_restart = 1;
    assert_false(plumb_app_config_companion(&c)); /* its own */
    assert_true(plumb_app_config_fits(&c, sysclk, 4000));
}

/* Parameters 16..19: names, ranges, defaults, no redesign, the config. */
static void params_train_and_companion(void **st)
{
    (void)st;
    plumb_params p;
    plumb_params_default(&p);
    assert_int_equal(PLUMB_P_COUNT, 21); /* 20: node (issue 12) */
    assert_string_equal(plumb_param_name(PLUMB_P_NODE), "node");
    assert_int_equal(plumb_param_check(PLUMB_P_NODE, 15.0), PLUMB_OK);
    assert_int_equal(plumb_param_check(PLUMB_P_NODE, 16.0), PLUMB_ERR_VALUE);
    assert_int_equal(plumb_param_redesigns(PLUMB_P_NODE), 0);
    assert_string_equal(plumb_param_name(PLUMB_P_TRAIN_TOL), "train_tol");
    assert_string_equal(plumb_param_name(PLUMB_P_TRAIN_HOLD), "train_hold");
    assert_string_equal(plumb_param_name(PLUMB_P_RETUNE), "retune");
    assert_string_equal(plumb_param_name(PLUMB_P_STEP_RESTART), "step_restart");
    assert_null(plumb_param_name(21));
    assert_true(p.v[16] == -1.0 && p.v[17] == 0.0 && p.v[18] == 0.0 && p.v[19] == 0.0);
    for (unsigned i = 16; i < 20; i++) assert_false(plumb_param_redesigns(i));
    assert_int_equal(plumb_param_check(16, 1e-6), PLUMB_OK);
    assert_int_equal(plumb_param_check(16, -1.0), PLUMB_OK);
    assert_int_equal(plumb_param_check(16, 0.0), PLUMB_ERR_VALUE);
    assert_int_equal(plumb_param_check(16, -2.0), PLUMB_ERR_VALUE);
    assert_int_equal(plumb_param_check(17, 1.0), PLUMB_OK);
    assert_int_equal(plumb_param_check(17, 0.0), PLUMB_OK);
    assert_int_equal(plumb_param_check(17, 1.5), PLUMB_ERR_VALUE);
    assert_int_equal(plumb_param_check(17, -1.0), PLUMB_ERR_VALUE);
    for (unsigned i = 18; i < 20; i++) {
        assert_int_equal(plumb_param_check(i, 0.0), PLUMB_OK);
        assert_int_equal(plumb_param_check(i, 1.0), PLUMB_OK);
        assert_int_equal(plumb_param_check(i, 2.0), PLUMB_ERR_VALUE);
        assert_int_equal(plumb_param_check(i, 0.5), PLUMB_ERR_VALUE);
    }
    assert_int_equal(plumb_param_check(21, 0.0), PLUMB_ERR_ESTIMATOR);
    p.v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_ADALINE;
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    plumb_app_config c;
    plumb_params_to_config(&p, 1e-3, 0.0, &c);
    assert_near(c.adaline.tol, 1e-5 / sqrt(3.0), 1e-18);
    assert_int_equal(c.adaline.hold, 500);
    assert_true(c.retune == 0 && c.step_restart == 0);
    p.v[16] = 2e-6;
    p.v[17] = 64;
    p.v[18] = 1;
    p.v[19] = 1;
    plumb_params_to_config(&p, 1e-3, 0.0, &c);
    assert_true(c.adaline.tol == 2e-6 && c.adaline.hold == 64 && c.retune == 1 && c.step_restart == 1);
    assert_int_equal(plumb_params_validate(&p, 1e-3), PLUMB_OK);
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
        cmocka_unit_test(sensor_fault_state_hysteresis),
        cmocka_unit_test(stuck_run_counted_exactly),
        cmocka_unit_test(fixed_point_estimators_run_from_the_isr),
        cmocka_unit_test(estimator_table),
        cmocka_unit_test(ekf_runs_and_reports_health),
        cmocka_unit_test(companion_runs_only_when_wanted),
        cmocka_unit_test(retune_follows_a_drifting_w),
        cmocka_unit_test(retune_gives_way),
        cmocka_unit_test(step_restart_follows_the_samples_since_the_step),
        cmocka_unit_test(train_start_stop_abort_progress),
        cmocka_unit_test(teacher_trains_adaline),
        cmocka_unit_test(weights_get_and_set),
        cmocka_unit_test(live_settings_without_redesign),
        cmocka_unit_test(config_fits_counts_the_companion),
        cmocka_unit_test(params_train_and_companion),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
