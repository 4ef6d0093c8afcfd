#include "test_common.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plumb/lsq.h"

static plumb_lsq_f32 lsq;

static plumb_lsq_config cfg_k(uint32_t k)
{
    plumb_lsq_config c = {test_model(), k};
    return c;
}

static void config_each_bad_field(void **st)
{
    (void)st;
    plumb_lsq_config c = cfg_k(500);
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_OK);
    assert_int_equal(plumb_lsq_f32_init(NULL, &c), PLUMB_ERR_NULL);
    assert_int_equal(plumb_lsq_f32_init(&lsq, NULL), PLUMB_ERR_NULL);
    c = cfg_k(3);
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_ERR_WINDOW);
    c = cfg_k(PLUMB_MAX_WINDOW + 1u);
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_ERR_WINDOW);
    c = cfg_k(500); c.model.dt_s = NAN;
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_ERR_RATE);
    c = cfg_k(500); c.model.omega_rad_s = -1;
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_ERR_OMEGA);
    /* 4 samples of a 1000 s period: cos(w tau) ~ 1, not separable from alpha_r. */
    c = cfg_k(4);
    c.model.omega_rad_s = TWO_PI * 1e-3;
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_ERR_SINGULAR);
}

/* The firmware's design (double) against the shared numpy vectors. */
static void design_matches_shared_vectors(void **st)
{
    (void)st;
    FILE *f = fopen(PLUMB_VECTORS_DIR "/lsq_cases.txt", "r");
    assert_non_null(f);
    char line[512];
    int cases = 0;
    static double coef[3 * PLUMB_MAX_WINDOW];
    while (fgets(line, sizeof line, f)) {
        if (strncmp(line, "case", 4) != 0) continue;
        unsigned k;
        int eq;
        double dt, w, xi, crb;
        assert_int_equal(sscanf(line, "case %u %lf %lf %lf %d %lf", &k, &dt, &w, &xi, &eq, &crb), 6);
        plumb_lsq_config c = {{dt, w, xi, eq ? PLUMB_EQ_UNSTABLE : PLUMB_EQ_STABLE, 0.0}, k};
        plumb_lsq_design_info info;
        assert_int_equal(plumb_lsq_design_f64(&c, coef, &info), PLUMB_OK);
        assert_near(info.crb_factor, crb, 1e-9 * crb);
        double maxc = 0.0;
        for (unsigned j = 0; j < k; j++) {
            unsigned jj;
            double l[3];
            assert_non_null(fgets(line, sizeof line, f));
            assert_int_equal(sscanf(line, "%u %lf %lf %lf", &jj, &l[0], &l[1], &l[2]), 4);
            assert_int_equal(jj, j);
            for (int r = 0; r < 3; r++) {
                /* Both are double; cond(H) < 1e3 here, so 1e-10 is loose. */
                assert_near(coef[r * k + j], l[r], 1e-10);
                if (fabs(l[r]) > maxc) maxc = fabs(l[r]);
            }
        }
        assert_true(maxc > 0.0);
        cases++;
    }
    fclose(f);
    assert_int_equal(cases, 6);
}

static void pure_constant(void **st)
{
    (void)st;
    plumb_lsq_config c = cfg_k(500);
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_OK);
    plumb_estimate e;
    for (int i = 0; i < 1500; i++) {
        plumb_lsq_f32_step(&lsq, 2.5e-3f, &e);
        assert_int_equal((e.flags & PLUMB_EST_VALID) != 0, i >= 499);
    }
    /* float32: dot-product rounding ~ (K/8+3) 2^-24 |x| sum|l| */
    assert_near(e.alpha_r, 2.5e-3, 2.5e-3 * 1e-5);
    assert_near(e.alpha_c, 0.0, 2.5e-3 * 1e-5);
    assert_near(e.alpha_s, 0.0, 2.5e-3 * 1e-5);
}

static void pure_sinusoid_no_noise(void **st)
{
    (void)st;
    plumb_lsq_config c = cfg_k(300); /* 0.6 periods: not whole periods */
    c.model.t0_s = 0.25;
    assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_OK);
    const double r = -1e-3, ac = 4e-4, as = -9e-4, w = c.model.omega_rad_s;
    plumb_estimate e = {0};
    for (int i = 0; i < 2000; i++) {
        const double t = c.model.t0_s + i * c.model.dt_s;
        plumb_lsq_f32_step(&lsq, (float)(r + ac * cos(w * t) + as * sin(w * t)), &e);
        if (i >= 299) {
            assert_near(e.alpha_r, r, 2e-8);
            assert_near(e.alpha_c, ac, 2e-8);
            assert_near(e.alpha_s, as, 2e-8);
        }
    }
    plumb_lsq_f32_reset(&lsq);
    plumb_lsq_f32_step(&lsq, 1.0f, &e);
    assert_false(e.flags & PLUMB_EST_VALID);
}

static void damped_and_unstable_known_answer(void **st)
{
    (void)st;
    for (int eq = 0; eq < 2; eq++) {
        plumb_lsq_config c = cfg_k(400);
        c.model.xi_per_s = 0.7;
        c.model.equilibrium = eq ? PLUMB_EQ_UNSTABLE : PLUMB_EQ_STABLE;
        assert_int_equal(plumb_lsq_f32_init(&lsq, &c), PLUMB_OK);
        const double w1 = plumb_model_w1(&c.model), r = 3e-4, ac = 2e-6, as = 1e-6;
        plumb_estimate e = {0};
        for (int i = 0; i < 600; i++) {
            const double t = i * c.model.dt_s, d = exp(-0.7 * t);
            const double v = eq ? d * (ac * cosh(w1 * t) + as * sinh(w1 * t))
                                : d * (ac * cos(w1 * t) + as * sin(w1 * t));
            plumb_lsq_f32_step(&lsq, (float)(r + v), &e);
        }
        const double t = 599e-3, d = exp(-0.7 * t); /* instantaneous amplitudes */
        /* Referencing (u, v) back to t = 0 multiplies float32 rounding by
         * ch(w1 t) when unstable: bound 8 * 2^-24 (|u| + |v|) ch(w1 t). */
        const double uv = d * (fabs(ac) + fabs(as)) * (eq ? cosh(w1 * t) : 1.0);
        const double tol = 8.0 * 5.96e-8 * uv * (eq ? cosh(w1 * t) : 1.0) + 2e-8;
        assert_near(e.alpha_r, r, 1e-9);
        assert_near(e.alpha_c, d * ac, tol);
        assert_near(e.alpha_s, d * as, tol);
    }
}

/* ---- lsq-q31 ---------------------------------------------------------- */
static plumb_lsq_q31 lq;
static double c64[3u * 4096u];

static void q31_design_dc_exact_and_bounded(void **st)
{
    (void)st;
    const uint32_t ks[] = {4, 16, 64, 256, 1000, 4096};
    for (size_t i = 0; i < sizeof ks / sizeof ks[0]; i++) {
        plumb_lsq_config c = cfg_k(ks[i]);
        assert_int_equal(plumb_lsq_q31_init(&lq, &c), PLUMB_OK);
        assert_int_equal(plumb_lsq_design_f64(&c, c64, NULL), PLUMB_OK);
        for (uint32_t r = 0; r < 3; r++) {
            int64_t sum = 0, sumabs = 0;
            double worst = 0.0;
            for (uint32_t j = 0; j < c.window; j++) {
                const int32_t m = lq.coef[r * c.window + j];
                sum += m;
                sumabs += m < 0 ? -(int64_t)m : m;
                const double err = fabs(m - ldexp(c64[r * c.window + j], lq.shift[r]));
                if (err > worst) worst = err;
            }
            assert_true(lq.shift[r] >= 9 && lq.shift[r] <= 62);
            assert_int_equal(sum, r == 0 ? (int64_t)1 << lq.shift[r] : 0);
            assert_true(sumabs <= ((int64_t)1 << 39)); /* exact int64 dot product */
            assert_true(worst <= 1.5);                  /* rounding + DC correction */
        }
    }
}

static void q31_full_scale_constant_is_exact(void **st)
{
    (void)st;
    plumb_lsq_config c = cfg_k(64);
    assert_int_equal(plumb_lsq_q31_init(&lq, &c), PLUMB_OK);
    const int32_t codes[] = {PLUMB_CODE_MAX, PLUMB_CODE_MIN, 0, 1, -1, 4321987};
    for (size_t i = 0; i < sizeof codes / sizeof codes[0]; i++) {
        plumb_lsq_q31_reset(&lq);
        plumb_estimate_q31 e;
        for (int n = 0; n < 200; n++) plumb_lsq_q31_step(&lq, codes[i], &e);
        assert_true(e.flags & PLUMB_EST_VALID);
        assert_false(e.flags & PLUMB_EST_SATURATED);
        assert_int_equal(e.alpha_r, codes[i] * 256);
        assert_int_equal(e.alpha_c, 0);
        assert_int_equal(e.alpha_s, 0);
    }
}

static void q31_int32_extremes_saturate(void **st)
{
    (void)st;
    plumb_lsq_config c = cfg_k(64);
    assert_int_equal(plumb_lsq_q31_init(&lq, &c), PLUMB_OK);
    plumb_estimate_q31 e;
    for (int n = 0; n < 100; n++) plumb_lsq_q31_step(&lq, INT32_MAX, &e);
    assert_true(e.flags & PLUMB_EST_SATURATED);
    assert_int_equal(e.alpha_r, PLUMB_CODE_MAX * 256);
    plumb_lsq_q31_step(&lq, INT32_MIN, &e);
    assert_true(e.flags & PLUMB_EST_SATURATED);
    /* a full-scale square wave: estimates beyond full scale clip, flagged */
    plumb_lsq_q31_reset(&lq);
    uint32_t any = 0;
    for (int n = 0; n < 400; n++) {
        plumb_lsq_q31_step(&lq, (n / 16) % 2 ? PLUMB_CODE_MAX : PLUMB_CODE_MIN, &e);
        any |= e.flags;
    }
    assert_true(any & PLUMB_EST_SATURATED);
    plumb_lsq_q31_step(&lq, 0, &e); /* and it goes on */
}

/* Against the float64 estimator (double coefficients, double codes). */
static void q31_matches_float64_on_large_oscillation(void **st)
{
    (void)st;
    const uint32_t ks[] = {64, 256};
    for (size_t i = 0; i < 2; i++) {
        plumb_lsq_config c = cfg_k(ks[i]);
        c.model.t0_s = 0.125;
        assert_int_equal(plumb_lsq_q31_init(&lq, &c), PLUMB_OK);
        assert_int_equal(plumb_lsq_design_f64(&c, c64, NULL), PLUMB_OK);
        static double win[4096];
        const double w = c.model.omega_rad_s;
        double worst_r = 0.0, worst_o = 0.0;
        test_rng rng = {42};
        for (int n = 0; n < 3000; n++) {
            const double t = c.model.t0_s + n * c.model.dt_s;
            const double x = 1e5 + 7.5e6 * cos(w * t + 0.3) + 3.0 * test_gauss(&rng);
            const int32_t code = (int32_t)floor(x + 0.5);
            memmove(win, win + 1, (c.window - 1) * sizeof win[0]);
            win[c.window - 1] = code;
            plumb_estimate_q31 e;
            plumb_lsq_q31_step(&lq, code, &e);
            if (n + 1 < (int)c.window) continue;
            double y[3] = {0, 0, 0};
            for (uint32_t r = 0; r < 3; r++)
                for (uint32_t j = 0; j < c.window; j++) y[r] += c64[r * c.window + j] * win[j];
            const double th = plumb_model_w1(&c.model) * t;
            const double ac = y[1] * cos(th) - y[2] * sin(th), as = y[1] * sin(th) + y[2] * cos(th);
            worst_r = fmax(worst_r, fabs(e.alpha_r / 256.0 - y[0]));
            worst_o = fmax(worst_o, fmax(fabs(e.alpha_c / 256.0 - ac), fabs(e.alpha_s / 256.0 - as)));
        }
        /* LSB: output rounding 1/512, coefficient rounding well below */
        if (worst_r > 0.01) fail_msg("K=%u alpha_r worst %.4f LSB", c.window, worst_r);
        if (worst_o > 0.05) fail_msg("K=%u alpha_c/s worst %.4f LSB", c.window, worst_o);
    }
}

/* The shared vectors (python -m plumb_tools.q31_vectors): lsq-q31 against
 * numpy's float64 estimate on code sequences with INT32_MIN/MAX, zero,
 * full-scale and saturating runs. Within 0.01 LSB (alpha_r) and 0.05 LSB
 * (alpha_c, alpha_s); where the input clips or an estimate is beyond the
 * range the flag is set, and an estimate beyond the range is clamped. */
static void q31_matches_shared_vectors(void **st)
{
    (void)st;
    FILE *f = fopen(PLUMB_VECTORS_DIR "/q31_cases.txt", "r");
    assert_non_null(f);
    char line[256];
    int cases = 0;
    long checked = 0, saturated = 0;
    plumb_lsq_config c;
    unsigned eq = 0;
    long n_rows = 0, row = 0;
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '#') continue;
        if (strncmp(line, "case", 4) == 0) {
            unsigned k;
            assert_int_equal(sscanf(line, "case %u %lf %lf %lf %u %ld", &k, &c.model.dt_s,
                                    &c.model.omega_rad_s, &c.model.xi_per_s, &eq, &n_rows), 6);
            c.model.equilibrium = eq ? PLUMB_EQ_UNSTABLE : PLUMB_EQ_STABLE;
            c.model.t0_s = 0.0;
            c.window = k;
            assert_int_equal(plumb_lsq_q31_init(&lq, &c), PLUMB_OK);
            cases++;
            row = 0;
            continue;
        }
        long n, code;
        char rs[32], cs[32], ss[32], sats[8];
        assert_int_equal(sscanf(line, "%ld %ld %31s %31s %31s %7s", &n, &code, rs, cs, ss, sats), 6);
        assert_int_equal(n, row++);
        plumb_estimate_q31 e;
        plumb_lsq_q31_step(&lq, (int32_t)code, &e);
        if (rs[0] == '-') continue;
        const double want[3] = {atof(rs), atof(cs), atof(ss)};
        const int32_t got[3] = {e.alpha_r, e.alpha_c, e.alpha_s};
        const int sat = atoi(sats); /* 1: input clipped, 2: out of range */
        if (sat) {
            saturated++;
            assert_true(e.flags & PLUMB_EST_SATURATED);
        }
        for (int i = 0; i < 3; i++) {
            const double lim = 8388608.0 - 1.0 / 256;
            if (i == 0 && fabs(want[i]) > lim + 1e-3) { /* beyond the range: clamped */
                assert_int_equal(got[i], want[i] > 0 ? INT32_MAX : INT32_MIN);
                continue;
            }
            /* alpha_c, alpha_s beyond the range, or rotated from a clipped
             * (u, v): flagged, values unspecified */
            if (sat & 2) continue;
            const double tol = i == 0 ? 0.01 : 0.05;
            if (!(fabs(got[i] / 256.0 - want[i]) <= tol))
                fail_msg("case %d row %ld output %d: %.6f LSB, numpy %.6f", cases, n, i,
                         got[i] / 256.0, want[i]);
            checked++;
        }
    }
    fclose(f);
    assert_true(cases >= 4);
    print_message("q31 shared vectors: %ld values checked, %ld samples saturated\n", checked, saturated);
    assert_true(checked > 500 && saturated > 50);
    (void)n_rows;
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(config_each_bad_field),
        cmocka_unit_test(design_matches_shared_vectors),
        cmocka_unit_test(pure_constant),
        cmocka_unit_test(pure_sinusoid_no_noise),
        cmocka_unit_test(damped_and_unstable_known_answer),
        cmocka_unit_test(q31_design_dc_exact_and_bounded),
        cmocka_unit_test(q31_full_scale_constant_is_exact),
        cmocka_unit_test(q31_int32_extremes_saturate),
        cmocka_unit_test(q31_matches_float64_on_large_oscillation),
        cmocka_unit_test(q31_matches_shared_vectors),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
