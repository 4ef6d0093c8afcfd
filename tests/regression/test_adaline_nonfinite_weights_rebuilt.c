/*
 * Issue 11 "Faults", item 3: ADALINE weights that were not finite were kept.
 *
 * How it showed: training the float32 ADALINE on a target far off the
 * signal (a TRAINING_TARGET of 3e38 rad: finite, so the node takes it)
 * drove its weights to infinity; the next output was not finite, so the
 * sample path reset the ADALINE and counted a non-finite estimate, but the
 * reset kept the weights (it empties the window only): every later output
 * was NaN, the estimator never valid again, the count climbing at the
 * sample rate; a reconfiguration kept those weights apart and gave them
 * back to the next ADALINE of the design, and SAVE_WEIGHTS would have
 * stored them.
 *
 * The fix (plumb_app_process, plumb_app_poll; docs/faults.md): after a
 * non-finite estimate of the float ADALINE its weights are checked; if one
 * is not finite the slot is lost: frozen, no estimate (not valid) and
 * counted (weights_resets); plumb_app_poll rebuilds the same design into
 * the shadow slot and swaps it in: the least-squares weights, untrained
 * (training state idle, no NLMS updates), no weights given back; weights
 * that are not finite are never kept apart, saved, nor restored.
 *
 * The property: an ADALINE training on the truth of a live signal meets
 * ten such targets; the weights go non-finite once (one non-finite
 * estimate, one rebuild), the rebuilt ADALINE has exactly the design's
 * weights (those of a twin app that never trained), is idle and frozen,
 * and its estimates are valid again at the end; an estimator switch and
 * back gives no non-finite weights back.
 */
#include "fault_signal.h"

static plumb_app app, twin;
static plumb_app_weights w_twin, w_now;

#define BAD0 1000u /* the bad targets: samples BAD0 .. BAD0 + 9 */
#define N 6000u

static void nonfinite_weights_fall_back_to_the_design(void **st)
{
    (void)st;
    plumb_app_config cfg = fault_config(PLUMB_ESTIMATOR_ADALINE);
    cfg.adaline.hold = 0xFFFFFFFFu; /* the stopping rule never ends this training */
    assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
    assert_int_equal(plumb_app_init(&twin, &cfg), PLUMB_OK);
    assert_int_equal(plumb_app_weights_get(&twin, &w_twin), 0);
    assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_OK);
    test_rng rng = {0x5eed0400u};
    const float truth[3] = {1e-3f, (float)(1e-4 * cos(0.3)), (float)(-1e-4 * sin(0.3))};
    const float bad[3] = {3e38f, 0.0f, 0.0f};
    uint32_t valid_end = 0, lost_at = 0, rebuilt_at = 0;
    for (uint32_t i = 0; i < N; i++) {
        (void)plumb_app_set_target(&app, i >= BAD0 && i < BAD0 + 10u ? bad : truth, i);
        const hal_sample s = fault_code_sample(fault_live_code(&rng, i), i);
        plumb_app_process(&app, &s);
        plumb_record r;
        assert_int_equal(plumb_app_pop(&app, &r), 0);
        if (lost_at == 0u && app.cnt.weights_resets != 0u) lost_at = i;
        (void)plumb_app_poll(&app, UINT32_MAX); /* the main loop's pass, as the node's */
        if (lost_at != 0u && rebuilt_at == 0u && atomic_load(&app.active->lost) == 0u) rebuilt_at = i;
        if (!isfinite(r.est.alpha_r)) assert_false(r.est.flags & PLUMB_EST_VALID);
        if (i >= N - 100u && (r.est.flags & PLUMB_EST_VALID)) valid_end++;
    }
    if (lost_at == 0u) fail_msg("the weights were never found lost");
    assert_true(lost_at > BAD0 && lost_at < BAD0 + 12u);
    assert_true(rebuilt_at > lost_at && rebuilt_at <= lost_at + 3u); /* begin, design, swap */
    assert_int_equal(app.cnt.weights_resets, 1);
    assert_int_equal(app.cnt.nonfinite, 1); /* not one per sample from then on */
    if (valid_end != 100u) fail_msg("not valid again at the end (%u of the last 100)", valid_end);
    /* the design's weights, untrained, frozen */
    assert_int_equal(plumb_app_weights_get(&app, &w_now), 0);
    assert_memory_equal(w_now.w.f, w_twin.w.f, 3u * cfg.adaline.window * sizeof(float));
    assert_false(plumb_app_training(&app));
    plumb_app_train_progress p;
    assert_int_equal(plumb_app_train_progress_get(&app, &p), 0);
    assert_int_equal(p.state, PLUMB_APP_TRAIN_IDLE);
    uint32_t updates;
    int trained;
    assert_int_equal(plumb_app_adaline_info(&app, &updates, &trained), 0);
    assert_int_equal(updates, 0);
    assert_int_equal(trained, 0);
    /* what is kept apart is finite, and so is what comes back */
    if (app.weights.valid) {
        for (uint32_t j = 0; j < 3u * cfg.adaline.window; j++) assert_true(isfinite(app.weights.w.f[j]));
    }
    plumb_app_config other = cfg;
    other.estimator = PLUMB_ESTIMATOR_LSQ;
    assert_int_equal(plumb_app_configure(&app, &other), PLUMB_OK);
    assert_int_equal(plumb_app_configure(&app, &cfg), PLUMB_OK);
    for (uint32_t j = 0; j < 3u * cfg.adaline.window; j++) assert_true(isfinite(app.active->est.adaline.w[j]));
}

/* While lost and until rebuilt, the ADALINE refuses what would touch its
 * weights (training, loading, saving): the rebuild would undo it. */
static void lost_slot_refuses_weights_commands(void **st)
{
    (void)st;
    const plumb_app_config cfg = fault_config(PLUMB_ESTIMATOR_ADALINE);
    assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
    test_rng rng = {0x5eed0401u};
    for (uint32_t i = 0; i < 600u; i++) {
        const hal_sample s = fault_code_sample(fault_live_code(&rng, i), i);
        plumb_app_process(&app, &s);
    }
    app.active->est.adaline.w[7] = NAN; /* as a blown-up training leaves them */
    const hal_sample s = fault_code_sample(fault_live_code(&rng, 600), 600);
    plumb_app_process(&app, &s);
    assert_int_equal(app.cnt.weights_resets, 1);
    assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_ERR_BUSY);
    assert_int_equal(plumb_app_weights_set(&app, &w_twin), PLUMB_ERR_BUSY);
    assert_int_equal(plumb_app_weights_get(&app, &w_now), -1);
    int rc;
    while ((rc = plumb_app_poll(&app, 1000u)) == PLUMB_PENDING) {}
    assert_int_equal(rc, PLUMB_OK);
    assert_int_equal(atomic_load(&app.active->lost), 0);
    assert_int_equal(plumb_app_weights_get(&app, &w_now), 0);
    assert_memory_equal(w_now.w.f, w_twin.w.f, 3u * cfg.adaline.window * sizeof(float));
    assert_int_equal(plumb_app_train_start(&app, 0), PLUMB_OK);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(nonfinite_weights_fall_back_to_the_design),
                                       cmocka_unit_test(lost_slot_refuses_weights_commands)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
