#include "test_common.h"

#include "plumb/kf.h"

static plumb_kf_f32 kf;

static plumb_kf_config cfg_default(plumb_kf_form form, uint32_t memory)
{
    plumb_kf_config c;
    const plumb_model_config m = test_model();
    plumb_kf_config_default(&c, &m, form, 1e-5, memory);
    return c;
}

static void config_each_bad_field(void **st)
{
    (void)st;
    plumb_kf_config c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500);
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
    assert_int_equal(plumb_kf_f32_init(NULL, &c), PLUMB_ERR_NULL);
    assert_int_equal(plumb_kf_f32_init(&kf, NULL), PLUMB_ERR_NULL);
    c.form = (plumb_kf_form)3;
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_FORM);
    const double bad[] = {0.0, -1e-5, NAN, INFINITY};
    for (int i = 0; i < 4; i++) {
        c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500); c.sigma0 = bad[i];
        assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_SIGMA);
        c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500); c.p0[i % 3] = bad[i];
        assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_P0);
        c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500); c.valid_std = bad[i];
        assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_VALID);
    }
    c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500); c.q[1] = -1e-20;
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_Q);
    c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500); c.q[2] = NAN;
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_Q);
    c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500); c.x0[0] = INFINITY;
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_X0);
    /* P0 wider than the float32 limit. */
    c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500); c.p0[0] = 2e4 * 1e-10;
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_P0);
    /* form 2: x3's limit is in (rad/s)^2; the default is accepted. */
    c = cfg_default(PLUMB_KF_FORM_ODE, 500);
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
    c.model.dt_s = 0.0;
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_ERR_RATE);
}

/* Transition matrices of ALGORITHMS.md (xi = 0): exact closed forms. */
static void transition_matrices(void **st)
{
    (void)st;
    const double w = test_model().omega_rad_s, dt = 1e-3, c = cos(w * dt), s = sin(w * dt);
    const double ch = cosh(w * dt), sh = sinh(w * dt);
    double p[4];
    plumb_kf_config k = cfg_default(PLUMB_KF_FORM_QUADRATURE, 0);
    plumb_kf_phi2(&k, p);
    assert_near(p[0], c, 1e-15); assert_near(p[1], s, 1e-15);
    assert_near(p[2], -s, 1e-15); assert_near(p[3], c, 1e-15);
    k.model.equilibrium = PLUMB_EQ_UNSTABLE;
    plumb_kf_phi2(&k, p);
    assert_near(p[0], ch, 1e-15); assert_near(p[1], sh, 1e-15);
    assert_near(p[2], sh, 1e-15); assert_near(p[3], ch, 1e-15);
    assert_near(p[0] * p[3] - p[1] * p[2], 1.0, 1e-14); /* ch^2 - sh^2 */
    k = cfg_default(PLUMB_KF_FORM_ODE, 0);
    plumb_kf_phi2(&k, p);
    assert_near(p[0], c, 1e-15); assert_near(p[1], s / w, 1e-15);
    assert_near(p[2], -w * s, 1e-13); assert_near(p[3], c, 1e-15);
    k.model.equilibrium = PLUMB_EQ_UNSTABLE;
    plumb_kf_phi2(&k, p);
    assert_near(p[0], ch, 1e-15); assert_near(p[1], sh / w, 1e-15);
    assert_near(p[2], w * sh, 1e-13); assert_near(p[3], ch, 1e-15);
    /* damped: det = e^{-2 xi dt} in both forms */
    k = cfg_default(PLUMB_KF_FORM_ODE, 0);
    k.model.xi_per_s = 2.0;
    plumb_kf_phi2(&k, p);
    assert_near(p[0] * p[3] - p[1] * p[2], exp(-4.0 * dt), 1e-14);
    /* the alpha_r element is 1: a constant is held exactly */
    k = cfg_default(PLUMB_KF_FORM_QUADRATURE, 0);
    k.x0[0] = 1e-3;
    k.p0[0] = k.p0[1] = k.p0[2] = 1e-12;
    assert_int_equal(plumb_kf_f32_init(&kf, &k), PLUMB_OK);
    plumb_estimate e;
    for (int i = 0; i < 100; i++) plumb_kf_f32_step(&kf, 1e-3f, &e);
    assert_near(e.alpha_r, (double)1e-3f, 1e-12);
}

static void converges_on_noiseless_signal_both_forms_both_equilibria(void **st)
{
    (void)st;
    for (int form = 1; form <= 2; form++)
        for (int eq = 0; eq < 2; eq++) {
            plumb_kf_config c = cfg_default((plumb_kf_form)form, 0); /* Q = 0 */
            c.model.equilibrium = eq ? PLUMB_EQ_UNSTABLE : PLUMB_EQ_STABLE;
            c.model.xi_per_s = eq ? 0.5 : 0.0;
            assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
            const double w1 = plumb_model_w1(&c.model), r = 2e-4, ac = 3e-4, as = -2e-4;
            const int n = eq ? 400 : 3000;
            plumb_estimate e = {0};
            for (int i = 0; i < n; i++) {
                const double t = i * 1e-3, d = exp(-c.model.xi_per_s * t);
                const double v = eq ? d * (ac * cosh(w1 * t) + as * sinh(w1 * t))
                                    : d * (ac * cos(w1 * t) + as * sin(w1 * t));
                plumb_kf_f32_step(&kf, (float)(r + v), &e);
            }
            const double d = exp(-c.model.xi_per_s * (n - 1) * 1e-3);
            const double amp_tol = eq ? 1e-6 * cosh(w1 * n * 1e-3) : 2e-8;
            assert_near(e.alpha_r, r, 1e-8);
            assert_near(e.alpha_c, d * ac, amp_tol);
            assert_near(e.alpha_s, d * as, amp_tol);
            assert_true(e.flags & PLUMB_EST_VALID);
            assert_true(e.innov_var >= (float)1e-10);
        }
}

static void covariance_stays_symmetric_psd_and_gain_decays_with_q0(void **st)
{
    (void)st;
    plumb_kf_config c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 0);
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
    test_rng rng = {7};
    plumb_estimate e;
    float p00_prev = INFINITY;
    for (int i = 0; i < 20000; i++) {
        plumb_kf_f32_step(&kf, (float)(1e-3 + 1e-5 * test_gauss(&rng)), &e);
        double P[6];
        plumb_kf_covariance(kf.ud, P);
        /* D > 0: P = U D U^T positive definite; leading minors of
         * [[P0 P1 P2][P1 P3 P4][P2 P4 P5]] */
        assert_true(kf.ud[3] > 0.0f && kf.ud[4] > 0.0f && kf.ud[5] > 0.0f);
        assert_true(P[0] > 0.0 && P[3] > 0.0 && P[5] > 0.0);
        assert_true(P[0] * P[3] - P[1] * P[1] >= -1e-6 * P[0] * P[3]);
        if (i > 1000) {
            assert_true(P[0] <= p00_prev * (1.0 + 1e-3)); /* never grows with Q = 0 */
        }
        p00_prev = (float)P[0];
    }
    /* P_rr ~ sigma^2 [(H^T H)^-1]_11 ~ sigma^2 / n */
    double P[6];
    plumb_kf_covariance(kf.ud, P);
    assert_true(P[0] < 1e-10 / 20000.0 * 3.0);
    assert_true(P[0] > 1e-10 / 20000.0 / 3.0);
    /* innovation variance tends to L = sigma^2 */
    assert_near(e.innov_var, 1e-10, 1e-12);
}

static void process_noise_lets_it_follow_a_step(void **st)
{
    (void)st;
    for (int withq = 0; withq < 2; withq++) {
        plumb_kf_config c = cfg_default(PLUMB_KF_FORM_QUADRATURE, withq ? 500 : 0);
        assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
        plumb_estimate e;
        for (int i = 0; i < 20000; i++) plumb_kf_f32_step(&kf, i < 10000 ? 0.0f : 1e-4f, &e);
        if (withq)
            assert_near(e.alpha_r, 1e-4, 1e-7);  /* followed */
        else
            assert_true(e.alpha_r < 0.7e-4f);     /* Q = 0: memory never forgets */
    }
}

static void reset_returns_to_x0(void **st)
{
    (void)st;
    plumb_kf_config c = cfg_default(PLUMB_KF_FORM_ODE, 100);
    c.x0[0] = 5e-4;
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
    plumb_estimate e;
    for (int i = 0; i < 50; i++) plumb_kf_f32_step(&kf, 1.0e-3f, &e);
    plumb_kf_f32_reset(&kf);
    assert_near((double)kf.xr_hi + (double)kf.xr_lo, 5e-4, 1e-12); /* hi + lo keeps x0 */
    assert_true(kf.ud[3] == (float)c.p0[0] && kf.ud[0] == 0.0f && kf.ud[1] == 0.0f);
    assert_int_equal(kf.ref.n, 0);
}

/* Q > 0: the gains freeze once P has converged (kf.h), within a few
 * memories; the frozen filter stays within 1e-4 sigma_0 of one that keeps
 * updating P; reset() unfreezes; Q = 0 never freezes. Both variants. */
static plumb_kf_f32 kf_ref;
static plumb_kf_q31 kq, kq_ref;
static void steady_gains_freeze_after_convergence(void **st)
{
    (void)st;
    plumb_kf_config c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 40);
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
    assert_int_equal(plumb_kf_f32_init(&kf_ref, &c), PLUMB_OK);
    assert_int_equal(plumb_kf_q31_init(&kq, &c, 1e-7), PLUMB_OK);
    assert_int_equal(plumb_kf_q31_init(&kq_ref, &c, 1e-7), PLUMB_OK);
    test_rng r = {5};
    int frozen_at = -1, frozen_q = -1;
    double worst = 0.0, worst_q = 0.0;
    for (int i = 0; i < 3000; i++) {
        const double z = 1e-3 + 2e-4 * sin(c.model.omega_rad_s * i * 1e-3) + 1e-5 * test_gauss(&r);
        plumb_estimate e, er;
        plumb_estimate_q31 q, qr;
        plumb_kf_f32_step(&kf, (float)z, &e);
        plumb_kf_f32_step(&kf_ref, (float)z, &er);
        kf_ref.steady &= 0x7FFFFFFFu; /* never frozen */
        plumb_kf_q31_step(&kq, (int32_t)lround(z / 1e-7), &q);
        plumb_kf_q31_step(&kq_ref, (int32_t)lround(z / 1e-7), &qr);
        kq_ref.steady &= 0x7FFFFFFFu;
        if (frozen_at < 0 && (kf.steady >> 31)) frozen_at = i;
        if (frozen_q < 0 && (kq.steady >> 31)) frozen_q = i;
        worst = fmax(worst, fabs((double)e.alpha_r - er.alpha_r));
        worst_q = fmax(worst_q, fabs((q.alpha_r - qr.alpha_r) / 256.0 * 1e-7));
    }
    print_message("steady gains from sample %d (f32), %d (q31); worst alpha_r change %.2g, %.2g rad\n",
                  frozen_at, frozen_q, worst, worst_q);
    assert_true(frozen_at > 0 && frozen_at < 1200);
    assert_true(frozen_q > 0 && frozen_q < 1200);
    assert_true(worst <= 1e-9 && worst_q <= 1e-9); /* 1e-4 sigma_0 */
    plumb_kf_f32_reset(&kf);
    assert_false(kf.steady >> 31);
    c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 0); /* Q = 0 */
    assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
    plumb_estimate e;
    for (int i = 0; i < 3000; i++) plumb_kf_f32_step(&kf, 1e-3f, &e);
    assert_false(kf.steady >> 31);
}

/* The covariance check the app makes after every step (docs/faults.md):
 * healthy over a run (both forms, Q = 0 and Q > 0, steady gains, kf-q31
 * in codes^2), broken by a factor D that is not positive or not finite or
 * a U element not finite; a reset repairs it. */
static void covariance_check_healthy_run_and_each_break(void **st)
{
    (void)st;
    for (int form = 1; form <= 2; form++) {
        for (uint32_t memory = 0; memory <= 500u; memory += 500u) {
            plumb_kf_config c = cfg_default((plumb_kf_form)form, memory);
            assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
            assert_int_equal(plumb_kf_q31_init(&kq, &c, 1e-8), PLUMB_OK);
            assert_true(plumb_kf_f32_cov_ok(&kf) && plumb_kf_q31_cov_ok(&kq)); /* the prior */
            test_rng rng = {11u + (uint64_t)form};
            plumb_estimate e;
            plumb_estimate_q31 eq;
            for (int i = 0; i < 20000; i++) {
                const double z = 1e-3 + 1e-4 * sin(TWO_PI * 2.0 * i * 1e-3) + 1e-5 * test_gauss(&rng);
                plumb_kf_f32_step(&kf, (float)z, &e);
                plumb_kf_q31_step(&kq, (int32_t)floor(z / 1e-8 + 0.5), &eq);
                if (!plumb_kf_f32_cov_ok(&kf) || !plumb_kf_q31_cov_ok(&kq))
                    fail_msg("form %d memory %u: sample %d: a healthy covariance refused", form, memory, i);
            }
            if (memory != 0u) assert_true(kf.steady >> 31); /* checked once steady, too */
        }
    }
    static const struct { int at; float v; } breaks[] = {
        {3, 0.0f}, {4, -1e-12f}, {5, NAN}, {3, INFINITY}, {0, INFINITY}, {1, -INFINITY}, {2, NAN}};
    for (unsigned k = 0; k < sizeof breaks / sizeof breaks[0]; k++) {
        plumb_kf_config c = cfg_default(PLUMB_KF_FORM_QUADRATURE, 500);
        assert_int_equal(plumb_kf_f32_init(&kf, &c), PLUMB_OK);
        assert_int_equal(plumb_kf_q31_init(&kq, &c, 1e-8), PLUMB_OK);
        plumb_estimate e;
        for (int i = 0; i < 100; i++) plumb_kf_f32_step(&kf, 1e-3f, &e);
        kf.ud[breaks[k].at] = breaks[k].v;
        kq.ud[breaks[k].at] = breaks[k].v;
        assert_false(plumb_kf_f32_cov_ok(&kf));
        assert_false(plumb_kf_q31_cov_ok(&kq));
        plumb_kf_f32_reset(&kf);
        plumb_kf_q31_reset(&kq);
        assert_true(plumb_kf_f32_cov_ok(&kf) && plumb_kf_q31_cov_ok(&kq));
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(config_each_bad_field),
        cmocka_unit_test(transition_matrices),
        cmocka_unit_test(converges_on_noiseless_signal_both_forms_both_equilibria),
        cmocka_unit_test(covariance_stays_symmetric_psd_and_gain_decays_with_q0),
        cmocka_unit_test(process_noise_lets_it_follow_a_step),
        cmocka_unit_test(reset_returns_to_x0),
        cmocka_unit_test(steady_gains_freeze_after_convergence),
        cmocka_unit_test(covariance_check_healthy_run_and_each_break),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
