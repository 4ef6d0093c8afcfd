#include "test_common.h"

#include "plumb/osc.h"

static void stable_round_trip(void **st)
{
    (void)st;
    plumb_model_config m = test_model();
    m.t0_s = 0.123;
    plumb_osc_ref r;
    plumb_osc_ref_init(&r, &m);
    for (int i = 0; i < 777; i++) plumb_osc_ref_advance(&r);
    float u, v, c, s;
    plumb_osc_ref_to_local(&r, 3e-4f, -7e-4f, &u, &v);
    plumb_osc_ref_to_abs(&r, u, v, &c, &s);
    assert_near(c, 3e-4, 1e-10);
    assert_near(s, -7e-4, 1e-10);
}

static void stable_local_is_the_signal(void **st)
{
    /* u = alpha_v(t_n) = ac cos(w t) + as sin(w t). */
    (void)st;
    const plumb_model_config m = test_model();
    plumb_osc_ref r;
    plumb_osc_ref_init(&r, &m);
    const double ac = 5e-4, as = 8e-4;
    for (int n = 0; n < 2000; n++) {
        float u, v;
        plumb_osc_ref_to_local(&r, (float)ac, (float)as, &u, &v);
        const double t = n * m.dt_s, w = m.omega_rad_s;
        /* float32 angle (2^-24 turn near +-pi) and sin/cos rounding:
         * |A| (pi 2^-23 + 2^-23) ~ 1e-3 * 4.9e-7 */
        assert_near(u, ac * cos(w * t) + as * sin(w * t), 5e-10);
        /* v = alpha_v'/w when undamped */
        assert_near(v, -ac * sin(w * t) + as * cos(w * t), 5e-10);
        plumb_osc_ref_advance(&r);
    }
}

static void phase_accumulator_does_not_drift(void **st)
{
    /* After 10^7 samples the phase still matches (n w dt) mod 2 pi to the
     * float angle resolution; a float accumulator would be off by ~1e-1 rad. */
    (void)st;
    plumb_model_config m = test_model();
    m.omega_rad_s = TWO_PI * 1.2345678;
    plumb_osc_ref r;
    plumb_osc_ref_init(&r, &m);
    const uint32_t n = 10000000u;
    for (uint32_t i = 0; i < n; i++) plumb_osc_ref_advance(&r);
    float u, v;
    plumb_osc_ref_to_local(&r, 1.0f, 0.0f, &u, &v); /* u = cos(th), v = -sin(th) */
    const long double th = fmodl((long double)n * (long double)m.omega_rad_s * 1e-3L,
                                 (long double)TWO_PI);
    assert_near(u, cosl(th), 1e-6);
    assert_near(v, -sinl(th), 1e-6);
}

static void unstable_round_trip_and_signal(void **st)
{
    (void)st;
    plumb_model_config m = test_model();
    m.equilibrium = PLUMB_EQ_UNSTABLE;
    plumb_osc_ref r;
    plumb_osc_ref_init(&r, &m);
    const double ac = 2e-6, as = -1e-6, w = m.omega_rad_s;
    for (int n = 0; n < 300; n++) {
        float u, v, c, s;
        plumb_osc_ref_to_local(&r, (float)ac, (float)as, &u, &v);
        const double t = n * m.dt_s;
        assert_near(u, ac * cosh(w * t) + as * sinh(w * t), 1e-6 * fabs(u) + 1e-12);
        plumb_osc_ref_to_abs(&r, u, v, &c, &s);
        assert_near(c, ac, 1e-5 * 2e-6 * cosh(w * t) * cosh(w * t));
        assert_near(s, as, 1e-5 * 2e-6 * cosh(w * t) * cosh(w * t));
        plumb_osc_ref_advance(&r);
    }
}

static void damped_w1(void **st)
{
    (void)st;
    plumb_model_config m = test_model();
    m.xi_per_s = 3.0;
    assert_near(plumb_model_w1(&m), sqrt(m.omega_rad_s * m.omega_rad_s - 9.0), 1e-12);
    m.equilibrium = PLUMB_EQ_UNSTABLE;
    assert_near(plumb_model_w1(&m), sqrt(m.omega_rad_s * m.omega_rad_s + 9.0), 1e-12);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(stable_round_trip),
        cmocka_unit_test(stable_local_is_the_signal),
        cmocka_unit_test(phase_accumulator_does_not_drift),
        cmocka_unit_test(unstable_round_trip_and_signal),
        cmocka_unit_test(damped_w1),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
