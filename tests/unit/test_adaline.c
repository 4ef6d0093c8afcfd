#include "test_common.h"

#include "plumb/adaline.h"

static plumb_adaline_f32 ad;
static float coef[3 * PLUMB_MAX_WINDOW];

static plumb_adaline_config cfg_k(uint32_t k)
{
    plumb_adaline_config c;
    const plumb_model_config m = test_model();
    plumb_adaline_config_default(&c, &m, k, 1e-5);
    return c;
}

static void config_each_bad_field(void **st)
{
    (void)st;
    plumb_adaline_config c = cfg_k(200);
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_OK);
    assert_int_equal(plumb_adaline_f32_init(NULL, &c), PLUMB_ERR_NULL);
    assert_int_equal(plumb_adaline_f32_init(&ad, NULL), PLUMB_ERR_NULL);
    const double bad_mu[] = {0.0, -0.1, 2.0, 2.5, NAN};
    for (int i = 0; i < 5; i++) {
        c = cfg_k(200); c.mu = bad_mu[i];
        assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_ERR_MU);
    }
    c = cfg_k(200); c.mu = 1.999;
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_OK);
    c = cfg_k(200); c.eps = 0.0;
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_ERR_EPS);
    c = cfg_k(200); c.tol = NAN;
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_ERR_TOL);
    c = cfg_k(200); c.hold = 0;
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_ERR_HOLD);
    c = cfg_k(200); c.sigma0 = -1;
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_ERR_SIGMA);
    c = cfg_k(PLUMB_MAX_WINDOW + 1u);
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_ERR_WINDOW);
    c = cfg_k(200); c.model.xi_per_s = -1;
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_ERR_XI);
}

static void starts_at_least_squares_weights(void **st)
{
    (void)st;
    plumb_adaline_config c = cfg_k(250);
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_OK);
    const plumb_lsq_config l = {c.model, 250};
    assert_int_equal(plumb_lsq_design_f32(&l, coef, NULL), PLUMB_OK);
    float w[3 * 250];
    assert_int_equal(plumb_adaline_f32_export(&ad, w, 3 * 250), PLUMB_OK);
    for (int i = 0; i < 3 * 250; i++) assert_true(w[i] == coef[i]);
    assert_int_equal(ad.mode, PLUMB_ADALINE_FROZEN);
}

/* One NLMS update: the a-posteriori error is (1 - mu E/(eps+E)) times the
 * a-priori one. mu = 1 cancels it, mu -> 2 flips its sign (the source's
 * 2/||a||^2 is this edge), so mu = 2 is refused at init. */
static void stability_boundary_one_step(void **st)
{
    (void)st;
    const double mus[] = {0.5, 1.0, 1.9};
    for (int m = 0; m < 3; m++) {
        plumb_adaline_config c = cfg_k(64);
        c.mu = mus[m];
        c.eps = 1e-30;
        c.hold = 1000000;
        assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_OK);
        plumb_adaline_f32_train_start(&ad);
        test_rng rng = {3};
        plumb_estimate e;
        for (int i = 0; i < 63; i++) plumb_adaline_f32_step(&ad, (float)(1e-3 * test_gauss(&rng)), NULL, &e);
        const float x = (float)(1e-3 * test_gauss(&rng));
        /* the update uses the window including x; compute its output first */
        float before[3 * 64];
        plumb_adaline_f32_export(&ad, before, 3 * 64);
        const float target[3] = {1e-4f, 0.0f, 0.0f};
        /* a-priori output for this window = LSQ output = step output */
        plumb_adaline_f32_step(&ad, x, target, &e);
        const double e_prior = target[0] - e.alpha_r;
        /* a-posteriori: same window, new weights */
        const float *a = &ad.dl.buf[ad.dl.pos + 1];
        double y = 0.0;
        for (int j = 0; j < 64; j++) y += (double)ad.w[j] * a[j];
        const double e_post = target[0] - y;
        const double want = (1.0 - mus[m]) * e_prior;
        assert_near(e_post, want, 1e-3 * fabs(e_prior));
        if (mus[m] > 1.0) assert_true(e_post * e_prior < 0.0);
    }
}

/* Signal at w 3 % above the model's: LSQ weights are biased; training on the
 * truth reduces the alpha_r error, then the stopping rule freezes them. */
static void training_absorbs_frequency_error_and_stops(void **st)
{
    (void)st;
    plumb_adaline_config c = cfg_k(500);
    c.hold = 500; /* default mu (0.02) */
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_OK);
    const double w = c.model.omega_rad_s * 1.03, r = 1e-3, ac = 6e-4, as = 8e-4;
    test_rng rng = {11};
    double err_before = 0.0, err_after = 0.0;
    plumb_estimate e;
    plumb_adaline_f32_train_start(&ad);
    int stopped_at = -1;
    for (int i = 0; i < 200000 && stopped_at < 0; i++) {
        const double t = i * 1e-3;
        const double wt = w * t, th = c.model.omega_rad_s * t;
        /* truth referenced to t = 0 with the model's w: rotate by (w - w_model) t */
        const double u = ac * cos(wt) + as * sin(wt), v = -ac * sin(wt) + as * cos(wt);
        const float target[3] = {(float)r, (float)(u * cos(th) - v * sin(th)),
                                 (float)(u * sin(th) + v * cos(th))};
        plumb_adaline_f32_step(&ad, (float)(r + u + 1e-6 * test_gauss(&rng)), target, &e);
        if (i >= 499 && i < 1500) err_before = fmax(err_before, fabs(e.alpha_r - r));
        if (!(e.flags & PLUMB_EST_TRAINING) && i > 499) stopped_at = i;
    }
    assert_true(stopped_at > 0);
    assert_true(e.flags & PLUMB_EST_TRAINED);
    assert_int_equal(ad.mode, PLUMB_ADALINE_FROZEN);
    /* frozen weights on fresh data */
    for (int i = 0; i < 3000; i++) {
        const double t = (stopped_at + 1 + i) * 1e-3;
        plumb_adaline_f32_step(&ad, (float)(r + ac * cos(w * t) + as * sin(w * t)), NULL, &e);
        if (i > 500) err_after = fmax(err_after, fabs(e.alpha_r - r));
    }
    print_message("err_before %g err_after %g stopped_at %d updates %u\n", err_before, err_after, stopped_at, ad.updates);
    assert_true(err_before > 3.0 * c.tol);
    assert_true(err_after < c.tol);
    assert_true(err_after < err_before / 3.0);
}

static void freeze_unfreeze_notarget_export_load(void **st)
{
    (void)st;
    plumb_adaline_config c = cfg_k(100);
    assert_int_equal(plumb_adaline_f32_init(&ad, &c), PLUMB_OK);
    plumb_estimate e;
    plumb_adaline_f32_train_start(&ad);
    for (int i = 0; i < 100; i++) plumb_adaline_f32_step(&ad, 1e-3f, NULL, &e);
    assert_true(e.flags & PLUMB_EST_NOTARGET);
    assert_int_equal(ad.updates, 0);
    plumb_adaline_f32_freeze(&ad);
    const float tg[3] = {0.0f, 0.0f, 0.0f};
    plumb_adaline_f32_step(&ad, 1e-3f, tg, &e);
    assert_int_equal(ad.updates, 0);
    assert_false(e.flags & PLUMB_EST_TRAINING);
    plumb_adaline_f32_unfreeze(&ad);
    plumb_adaline_f32_step(&ad, 1e-3f, tg, &e);
    assert_int_equal(ad.updates, 1);

    float w[300];
    assert_int_equal(plumb_adaline_f32_export(&ad, w, 299), PLUMB_ERR_SIZE);
    assert_int_equal(plumb_adaline_f32_export(&ad, w, 300), PLUMB_OK);
    w[17] += 1.0f;
    assert_int_equal(plumb_adaline_f32_load(&ad, w, 300), PLUMB_OK);
    assert_true(ad.w[17] == w[17]);
    w[3] = NAN;
    assert_int_equal(plumb_adaline_f32_load(&ad, w, 300), PLUMB_ERR_VALUE);
    assert_true(ad.w[3] != w[3]); /* refused whole: nothing loaded */
    assert_int_equal(plumb_adaline_f32_load(&ad, NULL, 300), PLUMB_ERR_NULL);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(config_each_bad_field),
        cmocka_unit_test(starts_at_least_squares_weights),
        cmocka_unit_test(stability_boundary_one_step),
        cmocka_unit_test(training_absorbs_frequency_error_and_stops),
        cmocka_unit_test(freeze_unfreeze_notarget_export_load),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
