#include "test_common.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plumb/ekf.h"
#include "plumb/osc.h"

/* test_model(): 2 Hz at 1 kHz, so one block (period) B = 500 samples. */
#define SIGMA0 1e-5
#define LSB 1e-8
#define BLK 500

static plumb_ekf_f32 ef, ef2;
static plumb_ekf_q31 eq, eq2;

static plumb_ekf_config cfg_default(void)
{
    plumb_ekf_config c;
    const plumb_model_config m = test_model();
    plumb_ekf_config_default(&c, &m, SIGMA0);
    return c;
}

/* The signal: alpha_r + A sin(w t + phi) + noise, w = w0 (1 + off). */
typedef struct {
    double alpha_r, amp, phi, w, noise;
    test_rng rng;
} sig;

static sig sig_make(double w_off, uint64_t seed)
{
    sig s = {2e-3, 1e-3, 0.4, test_model().omega_rad_s * (1.0 + w_off), SIGMA0, {seed}};
    return s;
}

static double sig_at(sig *s, int i)
{
    const double t = i * 1e-3;
    return s->alpha_r + s->amp * sin(s->w * t + s->phi) + s->noise * test_gauss(&s->rng);
}

static int32_t code_of(double z, double lsb) { return (int32_t)floor(z / lsb + 0.5); }

/* Four-parameter Cramer-Rao bound (sd) of alpha_r for samples [i0, i1) of
 * alpha_r + a cos(w t) + b sin(w t), w unknown. */
static double crb_r(int i0, int i1, double w, double a, double b, double sigma)
{
    double J[4][8] = {{0}};
    for (int i = i0; i < i1; i++) {
        const double t = i * 1e-3, c = cos(w * t), s = sin(w * t);
        const double g[4] = {1.0, c, s, t * (-a * s + b * c)};
        for (int r = 0; r < 4; r++)
            for (int k = 0; k < 4; k++) J[r][k] += g[r] * g[k];
    }
    double sc[4];
    for (int r = 0; r < 4; r++) sc[r] = 1.0 / sqrt(J[r][r]);
    for (int r = 0; r < 4; r++) {
        for (int k = 0; k < 4; k++) J[r][k] *= sc[r] * sc[k];
        for (int k = 0; k < 4; k++) J[r][4 + k] = r == k ? 1.0 : 0.0;
    }
    for (int p = 0; p < 4; p++) { /* Gauss-Jordan, SPD: no pivoting needed */
        const double d = J[p][p];
        for (int k = 0; k < 8; k++) J[p][k] /= d;
        for (int r = 0; r < 4; r++) {
            if (r == p) continue;
            const double f = J[r][p];
            for (int k = 0; k < 8; k++) J[r][k] -= f * J[p][k];
        }
    }
    return sigma * sqrt(J[0][4]) * sc[0];
}

static void config_default_is_documented(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    const double w0 = test_model().omega_rad_s;
    for (int i = 0; i < 3; i++) {
        assert_true(c.x0[i] == 0.0);
        assert_near(c.p0[i], 1e4 * SIGMA0 * SIGMA0, 1e-12 * 1e4 * SIGMA0 * SIGMA0);
    }
    assert_near(c.p0_w, (0.05 * w0) * (0.05 * w0), 1e-12);
    assert_true(c.q_r == 0.0 && c.q_v == 0.0);
    assert_near(c.q_w, (PLUMB_EKF_QW_FRAC * w0) * (PLUMB_EKF_QW_FRAC * w0), 1e-24);
    assert_near(c.reopen_frac, 0.1, 1e-15);
    assert_near(c.step_threshold, 5.5, 1e-15);
    assert_near(c.nis_limit, 10.0, 1e-15);
    assert_int_equal(c.nis_window, 16u * BLK);
    assert_near(c.alpha_v_max, 0.2, 1e-15);
    assert_true(c.valid_std == SIGMA0);
    assert_true(c.sigma0 == SIGMA0);
    assert_int_equal(plumb_ekf_config_validate(&c), PLUMB_OK);
}

/* want < -1000: any error (ekf.h states the constraint, not the code). */
#define ANY_ERROR (-1001)
static void expect_bad(const plumb_ekf_config *c, int want, const char *what)
{
    static plumb_ekf_f32 before;
    static plumb_ekf_q31 before_q;
    memset(&ef, 0xA5, sizeof ef);
    memcpy(&before, &ef, sizeof ef);
    memset(&eq, 0x5A, sizeof eq);
    memcpy(&before_q, &eq, sizeof eq);
    const plumb_status st = plumb_ekf_f32_init(&ef, c);
    const plumb_status sq = plumb_ekf_q31_init(&eq, c, LSB);
    const plumb_status sv = plumb_ekf_config_validate(c);
    if (want == ANY_ERROR) {
        if (st == PLUMB_OK || sq == PLUMB_OK) fail_msg("%s: accepted", what);
    } else if ((int)st != want || (int)sq != want) {
        fail_msg("%s: status %d (f32) %d (q31), expected %d", what, st, sq, want);
    }
    if (sv != st) fail_msg("%s: validate %d, init %d", what, sv, st);
    if (memcmp(&ef, &before, sizeof ef) != 0) fail_msg("%s: f32 init changed the instance", what);
    if (memcmp(&eq, &before_q, sizeof eq) != 0) fail_msg("%s: q31 init changed the instance", what);
}

static void config_each_bad_field(void **st)
{
    (void)st;
    plumb_ekf_config c = cfg_default();
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
    assert_int_equal(plumb_ekf_f32_init(NULL, &c), PLUMB_ERR_NULL);
    assert_int_equal(plumb_ekf_f32_init(&ef, NULL), PLUMB_ERR_NULL);
    assert_int_equal(plumb_ekf_q31_init(NULL, &c, LSB), PLUMB_ERR_NULL);
    assert_int_equal(plumb_ekf_q31_init(&eq, NULL, LSB), PLUMB_ERR_NULL);
    assert_int_equal(plumb_ekf_config_validate(NULL), PLUMB_ERR_NULL);
    { /* regression: heavy damping made w1 imaginary at the -50 % clamp
       * (sqrtf of a negative: NaN in the phase reference) */
        plumb_ekf_config d = c;
        d.model.xi_per_s = 0.46 * d.model.omega_rad_s;
        assert_int_equal(plumb_ekf_config_validate(&d), PLUMB_ERR_XI);
        d.model.xi_per_s = 0.4 * d.model.omega_rad_s;
        assert_int_equal(plumb_ekf_config_validate(&d), PLUMB_OK);
    }

    /* the model */
    c = cfg_default(); c.model.dt_s = 0.0; expect_bad(&c, PLUMB_ERR_RATE, "dt 0");
    c = cfg_default(); c.model.dt_s = NAN; expect_bad(&c, PLUMB_ERR_RATE, "dt NaN");
    c = cfg_default(); c.model.omega_rad_s = -1.0; expect_bad(&c, PLUMB_ERR_OMEGA, "w < 0");
    c = cfg_default(); c.model.omega_rad_s = 3200.0; expect_bad(&c, PLUMB_ERR_NYQUIST, "w dt > pi");
    c = cfg_default(); c.model.xi_per_s = -0.1; expect_bad(&c, PLUMB_ERR_XI, "xi < 0");
    c = cfg_default(); c.model.xi_per_s = 20.0; expect_bad(&c, PLUMB_ERR_XI, "xi >= w");
    c = cfg_default(); c.model.equilibrium = (plumb_equilibrium)2;
    expect_bad(&c, PLUMB_ERR_EQUILIBRIUM, "equilibrium 2");
    c = cfg_default(); c.model.t0_s = INFINITY; expect_bad(&c, PLUMB_ERR_T0, "t0 inf");

    const double nonpos[] = {0.0, -1e-5, NAN, INFINITY};
    const double neg[] = {-1e-20, NAN, INFINITY};
    char what[64];
    for (int k = 0; k < 4; k++) {
        c = cfg_default(); c.sigma0 = nonpos[k];
        snprintf(what, sizeof what, "sigma0 %g", nonpos[k]); expect_bad(&c, PLUMB_ERR_SIGMA, what);
        for (int i = 0; i < 3; i++) {
            c = cfg_default(); c.p0[i] = nonpos[k];
            snprintf(what, sizeof what, "p0[%d] %g", i, nonpos[k]); expect_bad(&c, PLUMB_ERR_P0, what);
        }
        c = cfg_default(); c.p0_w = nonpos[k];
        snprintf(what, sizeof what, "p0_w %g", nonpos[k]); expect_bad(&c, PLUMB_ERR_P0, what);
        c = cfg_default(); c.valid_std = nonpos[k];
        snprintf(what, sizeof what, "valid_std %g", nonpos[k]); expect_bad(&c, PLUMB_ERR_VALID, what);
        if (k != 3) { /* +inf: maybe "no range limit"; ekf.h only says > 0 */
            c = cfg_default(); c.alpha_v_max = nonpos[k];
            snprintf(what, sizeof what, "alpha_v_max %g", nonpos[k]); expect_bad(&c, ANY_ERROR, what);
        }
    }
    for (int i = 0; i < 3; i++) {
        c = cfg_default(); c.p0[i] = 2e4 * SIGMA0 * SIGMA0;
        snprintf(what, sizeof what, "p0[%d] > 1e4 sigma0^2", i); expect_bad(&c, PLUMB_ERR_P0, what);
        c = cfg_default(); c.x0[i] = (i & 1) ? NAN : -INFINITY;
        snprintf(what, sizeof what, "x0[%d]", i); expect_bad(&c, PLUMB_ERR_X0, what);
    }
    for (int k = 0; k < 3; k++) {
        c = cfg_default(); c.q_r = neg[k];
        snprintf(what, sizeof what, "q_r %g", neg[k]); expect_bad(&c, PLUMB_ERR_Q, what);
        c = cfg_default(); c.q_v = neg[k];
        snprintf(what, sizeof what, "q_v %g", neg[k]); expect_bad(&c, PLUMB_ERR_Q, what);
        c = cfg_default(); c.q_w = neg[k];
        snprintf(what, sizeof what, "q_w %g", neg[k]); expect_bad(&c, PLUMB_ERR_Q, what);
    }
    /* ekf.h states these constraints without naming the status. */
    c = cfg_default(); c.reopen_frac = -1e-3; expect_bad(&c, ANY_ERROR, "reopen_frac < 0");
    c = cfg_default(); c.reopen_frac = NAN; expect_bad(&c, ANY_ERROR, "reopen_frac NaN");
    c = cfg_default(); c.step_threshold = -1.0; expect_bad(&c, ANY_ERROR, "step_threshold < 0");
    c = cfg_default(); c.step_threshold = NAN; expect_bad(&c, ANY_ERROR, "step_threshold NaN");
    c = cfg_default(); c.nis_limit = 1.0; expect_bad(&c, ANY_ERROR, "nis_limit 1");
    c = cfg_default(); c.nis_limit = 0.5; expect_bad(&c, ANY_ERROR, "nis_limit 0.5");
    c = cfg_default(); c.nis_limit = NAN; expect_bad(&c, ANY_ERROR, "nis_limit NaN");
    c = cfg_default(); c.nis_window = 0; expect_bad(&c, ANY_ERROR, "nis_window 0");

    /* q31: the lsb */
    c = cfg_default();
    const double bad_lsb[] = {0.0, -1e-8, NAN, INFINITY};
    for (int k = 0; k < 4; k++) {
        memset(&eq, 0x5A, sizeof eq);
        static plumb_ekf_q31 before_q;
        memcpy(&before_q, &eq, sizeof eq);
        assert_int_equal(plumb_ekf_q31_init(&eq, &c, bad_lsb[k]), PLUMB_ERR_LSB);
        assert_memory_equal(&eq, &before_q, sizeof eq);
    }

    /* the documented edge values are accepted */
    c = cfg_default(); c.step_threshold = 0.0; assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    c = cfg_default(); c.reopen_frac = 0.0; assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    c = cfg_default(); c.nis_window = 1; assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    c = cfg_default(); c.q_r = c.q_v = 1e-14; assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    c = cfg_default(); c.p0[0] = 1e4 * SIGMA0 * SIGMA0; assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    c = cfg_default(); c.model.equilibrium = PLUMB_EQ_UNSTABLE; c.model.xi_per_s = 0.5;
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
}

/* reset() is a fresh start: back to x0, P0, sample 0; the counters kept. */
static void reset_is_a_fresh_start(void **st)
{
    (void)st;
    plumb_ekf_config c = cfg_default();
    c.x0[0] = 1e-3;
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
    sig s = sig_make(0.02, 3);
    plumb_estimate e, e2;
    plumb_estimate_q31 q, q2;
    for (int i = 0; i < 30000; i++) {
        double z = sig_at(&s, i) + (i >= 25000 ? 2e-5 : 0.0); /* a step: steps > 0 */
        plumb_ekf_f32_step(&ef, (float)z, &e);
        plumb_ekf_q31_step(&eq, code_of(z, LSB), &q);
    }
    plumb_ekf_health h0, h, hq0, hq;
    plumb_ekf_f32_health(&ef, &h0);
    plumb_ekf_q31_health(&eq, &hq0);
    print_message("before reset: steps %u/%u, divergences %u/%u, acquired %u/%u\n", h0.steps, hq0.steps,
                  h0.divergences, hq0.divergences, h0.acquired, hq0.acquired);
    assert_true(h0.acquired && hq0.acquired);
    plumb_ekf_f32_reset(&ef);
    plumb_ekf_q31_reset(&eq);
    plumb_ekf_f32_health(&ef, &h);
    plumb_ekf_q31_health(&eq, &hq);
    assert_int_equal(h.steps, h0.steps);
    assert_int_equal(h.divergences, h0.divergences);
    assert_int_equal(hq.steps, hq0.steps);
    assert_int_equal(hq.divergences, hq0.divergences);
    assert_int_equal(h.acquired, 0);
    assert_int_equal(hq.acquired, 0);
    assert_int_equal(h.since_restart, 0);
    assert_int_equal(hq.since_restart, 0);
    assert_near(h.w, c.model.omega_rad_s, 4e-7 * c.model.omega_rad_s);
    assert_near(hq.w, c.model.omega_rad_s, 4e-7 * c.model.omega_rad_s);
    assert_true(h.sd_w == 0.0f && hq.sd_w == 0.0f); /* w held for the warm-up period */
    assert_near((double)ef.xr_hi + ef.xr_lo, 1e-3, 1e-12);
    /* from here on, the same as a new instance, bit for bit */
    assert_int_equal(plumb_ekf_f32_init(&ef2, &c), PLUMB_OK);
    assert_int_equal(plumb_ekf_q31_init(&eq2, &c, LSB), PLUMB_OK);
    s = sig_make(-0.01, 4);
    for (int i = 0; i < 20000; i++) {
        const double z = sig_at(&s, i);
        plumb_ekf_f32_step(&ef, (float)z, &e);
        plumb_ekf_f32_step(&ef2, (float)z, &e2);
        plumb_ekf_q31_step(&eq, code_of(z, LSB), &q);
        plumb_ekf_q31_step(&eq2, code_of(z, LSB), &q2);
        if (memcmp(&e, &e2, sizeof e) != 0) fail_msg("f32 sample %d differs from a new instance", i);
        if (memcmp(&q, &q2, sizeof q) != 0) fail_msg("q31 sample %d differs from a new instance", i);
        /* the warm-up: w held (P_ww = 0) for one period, then its prior */
        plumb_ekf_f32_health(&ef, &h);
        plumb_ekf_q31_health(&eq, &hq);
        if (i < BLK - 1) {
            assert_true(h.sd_w == 0.0f && hq.sd_w == 0.0f);
            assert_true(h.w == (float)c.model.omega_rad_s && hq.w == (float)c.model.omega_rad_s);
        } else if (i == BLK - 1) {
            assert_near(h.sd_w, sqrt(c.p0_w), 1e-6 * sqrt(c.p0_w));
            assert_near(hq.sd_w, sqrt(c.p0_w), 1e-6 * sqrt(c.p0_w));
        }
    }
}

/* Re-open: once per start, when sd(w) <= reopen_frac w0, alpha_r's variance
 * back at its prior; valid one period later (and not before). */
static void acquisition_reopens_once_then_valid_after_a_period(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    const double thr = c.reopen_frac * c.model.omega_rad_s;
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
    for (int rnd = 0; rnd < 2; rnd++) {
        sig s = sig_make(rnd ? -0.03 : 0.02, 10u + (uint64_t)rnd);
        int reopen = -1, reopen_q = -1, valid = -1, valid_q = -1, drops = 0;
        uint8_t prev = 0, prev_q = 0;
        for (int i = 0; i < 40000; i++) {
            const double z = sig_at(&s, i);
            plumb_estimate e;
            plumb_estimate_q31 q;
            plumb_ekf_health h, hq;
            plumb_ekf_f32_step(&ef, (float)z, &e);
            plumb_ekf_q31_step(&eq, code_of(z, LSB), &q);
            plumb_ekf_f32_health(&ef, &h);
            plumb_ekf_q31_health(&eq, &hq);
            if (h.acquired && !prev) {
                assert_int_equal(reopen, -1); /* once */
                reopen = i;
                assert_true(h.sd_w <= thr * 1.0001);
                assert_true(ef.c.P[0] >= 0.1f * ef.c.p0[0]); /* re-opened to the prior */
                assert_true(h.since_restart <= 1u);
            }
            if (hq.acquired && !prev_q) {
                assert_int_equal(reopen_q, -1);
                reopen_q = i;
                assert_true(hq.sd_w <= thr * 1.0001);
                assert_true(eq.c.P[0] >= 0.1f * eq.c.p0[0]);
            }
            drops += (!h.acquired && prev) + (!hq.acquired && prev_q);
            prev = h.acquired;
            prev_q = hq.acquired;
            if ((e.flags & PLUMB_EST_VALID) && valid < 0) valid = i;
            if ((q.flags & PLUMB_EST_VALID) && valid_q < 0) valid_q = i;
            if (reopen < 0) assert_false(e.flags & PLUMB_EST_VALID);
            if (reopen_q < 0) assert_false(q.flags & PLUMB_EST_VALID);
        }
        print_message("round %d: re-open at %d (q31 %d), valid from %d (q31 %d)\n", rnd, reopen, reopen_q,
                      valid, valid_q);
        assert_int_equal(drops, 0);
        assert_true(reopen > 0 && reopen_q > 0);
        assert_true(abs(reopen - reopen_q) <= 1);
        assert_true(valid - reopen >= (int)(BLK + PLUMB_EKF_VALID_AFTER) - 2 && valid - reopen <= (int)(BLK + PLUMB_EKF_VALID_AFTER) + 2);
        assert_true(valid_q - reopen_q >= (int)(BLK + PLUMB_EKF_VALID_AFTER) - 2 && valid_q - reopen_q <= (int)(BLK + PLUMB_EKF_VALID_AFTER) + 2);
        plumb_ekf_f32_reset(&ef); /* a new start: once more */
        plumb_ekf_q31_reset(&eq);
    }
}

/* A step of 20 times the bound: detected within 16 periods, the change time
 * estimate (from the restarted variance sigma_0^2 / m) within one block,
 * valid dropped for one period, then back, at the new level. */
static void step_detected_valid_drops_and_returns(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    const int n_step = 40000, n = n_step + 20 * BLK;
    sig s = sig_make(0.01, 21);
    const double bound = crb_r(0, n_step, s.w, s.amp * sin(s.phi), s.amp * cos(s.phi), SIGMA0);
    const double step = 20.0 * bound;
    print_message("bound %.3g rad at %d samples, step %.3g rad\n", bound, n_step, step);
    for (int var = 0; var < 2; var++) {
        if (var == 0)
            assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
        else
            assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
        s = sig_make(0.01, 21);
        int alarm = -1, back = -1;
        double m = 0.0, r_after = 0.0;
        for (int i = 0; i < n; i++) {
            const double z = sig_at(&s, i) + (i >= n_step ? step : 0.0);
            uint32_t flags;
            double ar;
            if (var == 0) {
                plumb_estimate e;
                plumb_ekf_f32_step(&ef, (float)z, &e);
                flags = e.flags;
                ar = e.alpha_r;
            } else {
                plumb_estimate_q31 q;
                plumb_ekf_q31_step(&eq, code_of(z, LSB), &q);
                flags = q.flags;
                ar = q.alpha_r / 256.0 * LSB;
            }
            if (flags & PLUMB_EST_STEP) {
                if (alarm >= 0 || i < n_step) fail_msg("%s: alarm at sample %d", var ? "q31" : "f32", i);
                alarm = i;
                const double prr = var == 0 ? (double)ef.c.P[0] : (double)eq.c.P[0] * LSB * LSB;
                m = SIGMA0 * SIGMA0 / prr;
                assert_false(flags & PLUMB_EST_VALID);
            }
            if (i == n_step - 1) assert_true(flags & PLUMB_EST_VALID);
            if (alarm >= 0 && i > alarm && back < 0 && (flags & PLUMB_EST_VALID)) {
                back = i;
                r_after = ar;
            }
        }
        plumb_ekf_health h;
        if (var == 0)
            plumb_ekf_f32_health(&ef, &h);
        else
            plumb_ekf_q31_health(&eq, &h);
        const double change = alarm + 1 - m;
        print_message("%s: alarm %d samples (%.2f periods) after the step, m %.1f samples, change estimate "
                      "%+.0f samples, valid again after %d, alpha_r then %+.2f bounds off\n",
                      var ? "q31" : "f32", alarm - n_step, (alarm - n_step) / (double)BLK, m, change - n_step,
                      back - alarm, (r_after - (s.alpha_r + step)) / bound);
        assert_true(alarm >= n_step && alarm - n_step <= 16 * BLK);
        assert_int_equal(h.steps, 1);
        assert_true(fabs(change - n_step) <= BLK);
        assert_true(back - alarm >= (int)(BLK + PLUMB_EKF_VALID_AFTER) - 2 && back - alarm <= (int)(BLK + PLUMB_EKF_VALID_AFTER) + 2);
        assert_near(r_after, s.alpha_r + step, 5.0 * SIGMA0 / sqrt(m) + 0.2 * step);
    }
}

/* A large step inside a block: the first restart averages over the block
 * that holds it (placed at a block boundary), a second alarm one block
 * later puts it right. Once the step is found, no output that is still
 * off by more than 6 sd of the restart may be published as valid. */
static void large_step_mid_block_never_valid_while_biased(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    sig s = sig_make(0.01, 81);
    int reopen = -1, n_step = -1, alarms = 0, bad = 0;
    double worst = 0.0;
    const double step = 2e-5, tol = 6.0 * SIGMA0 / sqrt((double)BLK);
    for (int i = 0; i < 60000; i++) {
        const double z = sig_at(&s, i) + (n_step >= 0 && i >= n_step ? step : 0.0);
        plumb_estimate e;
        plumb_ekf_f32_step(&ef, (float)z, &e);
        plumb_ekf_health h;
        plumb_ekf_f32_health(&ef, &h);
        if (reopen < 0 && h.acquired) {
            reopen = i;
            n_step = reopen + 40 * BLK + BLK / 2; /* blocks end at reopen + k B */
        }
        alarms += (e.flags & PLUMB_EST_STEP) != 0;
        if (alarms > 0 && (e.flags & PLUMB_EST_VALID)) { /* once the step is found */
            const double err = fabs(e.alpha_r - (s.alpha_r + step));
            if (err > tol && bad++ == 0)
                print_message("sample %d (%d after the step): valid, alpha_r %.3g off\n", i, i - n_step, err);
            worst = fmax(worst, err);
        }
    }
    print_message("%d alarms, %d valid outputs off by more than %.2g (worst %.3g)\n", alarms, bad, tol, worst);
    assert_true(alarms >= 1);
    assert_int_equal(bad, 0);
}

/* The default threshold: no alarm in 2e5 step-free samples of the ideal
 * model (w off by 1 %, tracked), neither variant; no divergence. */
static void no_false_alarm_in_2e5_samples(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
    sig s = sig_make(0.01, 31);
    int valid = 0, valid_q = 0;
    for (int i = 0; i < 200000; i++) {
        const double z = sig_at(&s, i);
        plumb_estimate e;
        plumb_estimate_q31 q;
        plumb_ekf_f32_step(&ef, (float)z, &e);
        plumb_ekf_q31_step(&eq, code_of(z, LSB), &q);
        if ((e.flags | q.flags) & (PLUMB_EST_STEP | PLUMB_EST_DIVERGED | PLUMB_EST_RANGE))
            fail_msg("sample %d: flags 0x%x (f32) 0x%x (q31)", i, e.flags, q.flags);
        valid += (e.flags & PLUMB_EST_VALID) != 0;
        valid_q += (q.flags & PLUMB_EST_VALID) != 0;
    }
    plumb_ekf_health h, hq;
    plumb_ekf_f32_health(&ef, &h);
    plumb_ekf_q31_health(&eq, &hq);
    print_message("valid %d / %d samples, nis %.3f / %.3f\n", valid, valid_q, h.nis, hq.nis);
    assert_int_equal(h.steps + hq.steps + h.divergences + hq.divergences, 0);
    assert_true(valid > 190000 && valid_q > 190000); /* the detector was armed */
    assert_true(h.nis > 0.5f && h.nis < 2.0f);
    assert_true(hq.nis > 0.5f && hq.nis < 2.0f);
}

/* A signal that breaks the model (a large sine at 3 w): the NIS monitor
 * declares divergence after nis_window samples, resets, counts; the filter
 * recovers once the signal is clean again. */
static void divergence_detected_reset_and_recovered(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    const int W = (int)c.nis_window, bad0 = 20000, bad1 = bad0 + 3 * W, n = bad1 + 10 * W;
    for (int var = 0; var < 2; var++) {
        if (var == 0)
            assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
        else
            assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
        sig s = sig_make(0.01, 41);
        int first = -1, last = -1, count = 0, valid_end = 0;
        double ar = 0.0;
        for (int i = 0; i < n; i++) {
            double z = sig_at(&s, i);
            if (i >= bad0 && i < bad1) z += 5e-3 * sin(3.0 * s.w * i * 1e-3);
            uint32_t flags;
            plumb_ekf_health h;
            if (var == 0) {
                plumb_estimate e;
                plumb_ekf_f32_step(&ef, (float)z, &e);
                plumb_ekf_f32_health(&ef, &h);
                flags = e.flags;
                ar = e.alpha_r;
            } else {
                plumb_estimate_q31 q;
                plumb_ekf_q31_step(&eq, code_of(z, LSB), &q);
                plumb_ekf_q31_health(&eq, &h);
                flags = q.flags;
                ar = q.alpha_r / 256.0 * LSB;
            }
            if (flags & PLUMB_EST_DIVERGED) {
                count++;
                if (first < 0) first = i;
                last = i;
                assert_false(flags & PLUMB_EST_VALID);
                assert_int_equal(h.acquired, 0); /* reset to x0, P0 (w held: warm-up) */
                assert_near(h.w, c.model.omega_rad_s, 4e-7 * c.model.omega_rad_s);
                assert_true(h.sd_w == 0.0f);
            }
            assert_int_equal(h.divergences, (uint32_t)count);
            if (i == bad0 - 1) assert_true(flags & PLUMB_EST_VALID);
            if (i >= n - 2 * W) valid_end += (flags & PLUMB_EST_VALID) != 0;
        }
        print_message("%s: %d divergences, first %d samples after the onset (window %d), last %d samples "
                      "after its end; valid %d of the last %d; alpha_r %+.3g\n",
                      var ? "q31" : "f32", count, first - bad0, W, last - bad1, valid_end, 2 * W,
                      ar - s.alpha_r);
        assert_true(count >= 1);
        assert_true(first >= bad0 + W - 1 && first <= bad0 + 2 * W);
        assert_true(last < bad1 + 3 * W); /* the clean signal settles */
        assert_true(valid_end == 2 * W);
        assert_near(ar, s.alpha_r, 5e-7);
    }
}

/* Unstable equilibrium: the state grows past alpha_v_max: RANGE set, valid
 * cleared, and the filter parks (ekf.h "Range"): it holds its state, shows
 * RANGE alone, raises no step, divergence nor reset however far the angle
 * goes, until the element is re-centred; then a new run acquires again. */
typedef struct {
    uint32_t flags;
    double alpha_r;
    plumb_ekf_health h;
} ekf_out;

static ekf_out step_var(int var, double z, double lsb)
{
    ekf_out o;
    if (var == 0) {
        plumb_estimate e;
        plumb_ekf_f32_step(&ef, (float)z, &e);
        plumb_ekf_f32_health(&ef, &o.h);
        o.flags = e.flags;
        o.alpha_r = e.alpha_r;
    } else {
        plumb_estimate_q31 q;
        int32_t code = code_of(z, lsb);
        if (code > PLUMB_CODE_MAX) code = PLUMB_CODE_MAX + 1000; /* beyond the converter */
        if (code < PLUMB_CODE_MIN) code = PLUMB_CODE_MIN - 1000;
        plumb_ekf_q31_step(&eq, code, &q);
        plumb_ekf_q31_health(&eq, &o.h);
        o.flags = q.flags;
        o.alpha_r = q.alpha_r / 256.0 * lsb;
    }
    return o;
}

static void range_parks_the_unstable_equilibrium(void **st)
{
    (void)st;
    plumb_ekf_config c = cfg_default();
    c.model.equilibrium = PLUMB_EQ_UNSTABLE;
    const double w1 = plumb_model_w1(&c.model) * 1.01;
    /* q31 with full scale 0.84 rad (lsb 1e-7), and 0.084 rad (1e-8): the
     * converter clips before alpha_v_max, and the clipped code parks it */
    for (int var = 0; var < 3; var++) {
        const double lsb = var == 2 ? 1e-8 : 1e-7, inside = var == 2 ? 0.08 : 0.18;
        if (var == 0)
            assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
        else
            assert_int_equal(plumb_ekf_q31_init(&eq, &c, lsb), PLUMB_OK);
        test_rng rng = {51};
        for (int run = 0; run < 2; run++) { /* released, out of range, re-centred, again */
            int first = -1, n_over = 0, n_valid = 0, i = 0;
            double held = 0.0, last_valid = 0.0;
            for (;; i++) {
                const double t = i * 1e-3, u = 2e-6 * cosh(w1 * t) - 1e-6 * sinh(w1 * t);
                if (fabs(u) > 3.0) break; /* far beyond: a float32 filter run on would blow up */
                const ekf_out o = step_var(var > 0, 1e-3 + u + SIGMA0 * test_gauss(&rng), lsb);
                assert_false(o.flags & (PLUMB_EST_STEP | PLUMB_EST_DIVERGED));
                assert_int_equal(o.h.divergences, 0);
                assert_int_equal(o.h.steps, 0);
                if (fabs(u) < inside) {
                    assert_false(o.flags & PLUMB_EST_RANGE);
                    assert_false(o.h.parked);
                }
                if (o.flags & PLUMB_EST_VALID) last_valid = o.alpha_r;
                if ((o.flags & PLUMB_EST_RANGE) && first < 0) {
                    first = i;
                    held = o.alpha_r;
                    assert_int_equal(o.h.range_exits, (uint32_t)run + 1u);
                }
                if (first >= 0) { /* parked from the exit on: RANGE alone, alpha_r held */
                    assert_true(o.h.parked);
                    assert_int_equal(o.flags & ~(uint32_t)PLUMB_EST_SATURATED, PLUMB_EST_RANGE);
                    assert_true(o.alpha_r == held);
                    n_over++;
                }
                n_valid += (o.flags & PLUMB_EST_VALID) != 0;
            }
            print_message("%s run %d: RANGE from sample %d (|u| = %.3f), %d samples parked, %d valid\n",
                          var == 0 ? "f32" : var == 1 ? "q31" : "q31, lsb 1e-8", run, first,
                          2e-6 * cosh(w1 * first * 1e-3) - 1e-6 * sinh(w1 * first * 1e-3), n_over, n_valid);
            assert_true(first > 0 && n_over > 20 && n_valid > 500);
            assert_near(last_valid, 1e-3, 2e-6); /* alpha_r was right before the exit */
            /* re-centred: the next sample back within the interval starts a
             * new run (time origin there), as the loop's i = 0 */
        }
    }
}

/* Stable equilibrium: a large oscillation beyond alpha_v_max sets RANGE
 * while it lasts, but the filter runs on (the oscillation comes back as it
 * decays): no parking, valid again once |u| is back inside. */
static void range_flag_stable_runs_on(void **st)
{
    (void)st;
    plumb_ekf_config c = cfg_default();
    c.model.xi_per_s = 0.5;
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    const double w1 = plumb_model_w1(&c.model);
    test_rng rng = {52};
    int n_range = 0, valid_after = 0;
    for (int i = 0; i < 12000; i++) {
        const double t = i * 1e-3;
        const double z = 1e-3 + 0.3 * exp(-0.5 * t) * sin(w1 * t) + SIGMA0 * test_gauss(&rng);
        const ekf_out o = step_var(0, z, 0.0);
        assert_false(o.h.parked);
        assert_int_equal(o.h.range_exits, 0);
        n_range += (o.flags & PLUMB_EST_RANGE) != 0;
        if (t > 2.0 * log(0.3 / 0.15) && (o.flags & PLUMB_EST_VALID)) valid_after++;
    }
    print_message("stable: %d samples with RANGE, %d valid after the oscillation decayed\n", n_range, valid_after);
    assert_true(n_range > 100);
    assert_true(valid_after > 1000);
}

/* A NaN (or inf) input is never published as valid, nor is anything that
 * is not finite; the filter comes back. */
static void nan_input_never_valid(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    const float bad[] = {NAN, INFINITY, -INFINITY};
    /* on the very first sample */
    for (int k = 0; k < 3; k++) {
        plumb_ekf_f32_reset(&ef);
        plumb_estimate e;
        plumb_ekf_f32_step(&ef, bad[k], &e);
        assert_false(e.flags & PLUMB_EST_VALID);
    }
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    sig s = sig_make(0.01, 61);
    const int at[] = {20000, 45000, 45001, 70000};
    int k = 0, last_valid = -1, valid_after = 0;
    const int n = 100000;
    for (int i = 0; i < n; i++) {
        float z = (float)sig_at(&s, i);
        const int is_bad = k < 4 && i == at[k];
        if (is_bad) z = bad[k % 3], k++;
        plumb_estimate e;
        plumb_ekf_f32_step(&ef, z, &e);
        if (is_bad) assert_false(e.flags & PLUMB_EST_VALID);
        if (e.flags & PLUMB_EST_VALID) {
            if (!(isfinite(e.alpha_r) && isfinite(e.alpha_c) && isfinite(e.alpha_s) && isfinite(e.innovation) &&
                  isfinite(e.innov_var)))
                fail_msg("sample %d: valid but not finite", i);
            last_valid = i;
            if (i > at[3]) valid_after++;
        }
        if (i == at[0] - 1) assert_true(e.flags & PLUMB_EST_VALID);
    }
    plumb_ekf_health h;
    plumb_ekf_f32_health(&ef, &h);
    print_message("after 4 bad inputs: %u divergence resets, %d valid samples after the last\n", h.divergences,
                  valid_after);
    assert_true(isfinite(h.w) && isfinite(h.sd_w) && isfinite(h.nis));
    assert_int_equal(last_valid, n - 1);
    assert_true(valid_after > 20000);
    plumb_estimate e;
    plumb_ekf_f32_step(&ef, (float)sig_at(&s, n), &e);
    assert_near(e.alpha_r, s.alpha_r, 5e-7);
}

/* q31: codes outside the converter's range are clipped and flagged. */
static void q31_saturated_inputs_flagged(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    const int32_t bad[] = {INT32_MAX, INT32_MIN, PLUMB_CODE_MAX + 1, PLUMB_CODE_MIN - 1};
    const int32_t good[] = {PLUMB_CODE_MAX, PLUMB_CODE_MIN, 0, 200000};
    for (int k = 0; k < 4; k++) {
        plumb_estimate_q31 q;
        assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
        plumb_ekf_q31_step(&eq, bad[k], &q);
        assert_true(q.flags & PLUMB_EST_SATURATED);
        assert_false(q.flags & PLUMB_EST_VALID);
        assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
        plumb_ekf_q31_step(&eq, good[k], &q);
        assert_false(q.flags & PLUMB_EST_SATURATED);
    }
    /* in a converged filter: the clipped sample flagged, the next not */
    assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
    sig s = sig_make(0.01, 71);
    plumb_estimate_q31 q;
    for (int i = 0; i < 20000; i++) {
        plumb_ekf_q31_step(&eq, code_of(sig_at(&s, i), LSB), &q);
        assert_false(q.flags & PLUMB_EST_SATURATED);
    }
    plumb_ekf_q31_step(&eq, INT32_MAX, &q);
    assert_true(q.flags & PLUMB_EST_SATURATED);
    plumb_ekf_q31_step(&eq, code_of(sig_at(&s, 20001), LSB), &q);
    assert_false(q.flags & PLUMB_EST_SATURATED);
}

/* The covariance check the app makes after every step (docs/faults.md):
 * healthy over runs that go through the warm-up (P_ww = 0), the re-open,
 * a step restart and a drift of w (f32 and q31, w 0 and 5 % off), broken
 * by a diagonal element not positive or not finite, an off-diagonal one
 * beyond its Cauchy-Schwarz bound or NaN; a reset repairs it. */
static void covariance_check_healthy_runs_and_each_break(void **st)
{
    (void)st;
    const plumb_ekf_config c = cfg_default();
    for (int k = 0; k < 2; k++) {
        assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
        assert_int_equal(plumb_ekf_q31_init(&eq, &c, LSB), PLUMB_OK);
        assert_true(plumb_ekf_f32_cov_ok(&ef) && plumb_ekf_q31_cov_ok(&eq));
        sig s = sig_make(k == 0 ? 0.0 : 0.05, 90u + (uint64_t)k);
        plumb_estimate e;
        plumb_estimate_q31 q;
        uint32_t steps = 0;
        for (int i = 0; i < 40000; i++) {
            if (i == 20000) s.alpha_r += 2e-4; /* a step: the detector restarts alpha_r */
            const double z = sig_at(&s, i);
            plumb_ekf_f32_step(&ef, (float)z, &e);
            plumb_ekf_q31_step(&eq, code_of(z, LSB), &q);
            steps += (e.flags & PLUMB_EST_STEP) != 0u;
            if (!plumb_ekf_f32_cov_ok(&ef) || !plumb_ekf_q31_cov_ok(&eq))
                fail_msg("w off %d %%: sample %d: a healthy covariance refused", 5 * k, i);
        }
        assert_true(ef.c.acquired && steps >= 1u);
    }
    /* each break, on a converged filter (P_ww > 0) */
    for (int b = 0; b < 7; b++) {
        assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
        sig s = sig_make(0.01, 95);
        plumb_estimate e;
        for (int i = 0; i < 3000; i++) plumb_ekf_f32_step(&ef, (float)sig_at(&s, i), &e);
        float *P = ef.c.P; /* 00 01 02 03 11 12 13 22 23 33 */
        assert_true(P[9] > 0.0f && plumb_ekf_f32_cov_ok(&ef));
        switch (b) {
        case 0: P[0] = 0.0f; break;
        case 1: P[7] = -P[7]; break;
        case 2: P[9] = -1e-30f; break;
        case 3: P[4] = INFINITY; break;
        case 4: P[5] = 1.01f * sqrtf(P[4] * P[7]); break; /* beyond the 2^-10 margin */
        case 5: P[3] = -1.01f * sqrtf(P[0] * P[9]); break;
        default: P[8] = NAN; break;
        }
        assert_false(plumb_ekf_f32_cov_ok(&ef));
        eq.c = ef.c; /* the same check for ekf-q31 (its covariance in codes^2) */
        assert_false(plumb_ekf_q31_cov_ok(&eq));
        plumb_ekf_f32_reset(&ef);
        assert_true(plumb_ekf_f32_cov_ok(&ef));
    }
    /* within the margin: a correlation of exactly 1 passes */
    assert_int_equal(plumb_ekf_f32_init(&ef, &c), PLUMB_OK);
    ef.c.P[1] = -sqrtf(ef.c.P[0] * ef.c.P[4]);
    assert_true(plumb_ekf_f32_cov_ok(&ef));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(config_default_is_documented),
        cmocka_unit_test(config_each_bad_field),
        cmocka_unit_test(reset_is_a_fresh_start),
        cmocka_unit_test(acquisition_reopens_once_then_valid_after_a_period),
        cmocka_unit_test(step_detected_valid_drops_and_returns),
        cmocka_unit_test(large_step_mid_block_never_valid_while_biased),
        cmocka_unit_test(no_false_alarm_in_2e5_samples),
        cmocka_unit_test(divergence_detected_reset_and_recovered),
        cmocka_unit_test(range_parks_the_unstable_equilibrium),
        cmocka_unit_test(range_flag_stable_runs_on),
        cmocka_unit_test(nan_input_never_valid),
        cmocka_unit_test(q31_saturated_inputs_flagged),
        cmocka_unit_test(covariance_check_healthy_runs_and_each_break),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
