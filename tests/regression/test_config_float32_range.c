/*
 * Issue 11, item 2: values valid in double but not in float32 passed
 * validation.
 *
 * How it showed: plumb-hostsim offline with q_r = q_v = 1e38, --x0 1e308 or
 * --scale 1e308 exited 0 with thousands of NaN or infinite rows (marked
 * valid = 1 when reported). On the code this test was written against,
 * --scale 1e308 was already refused and no non-finite row was marked valid
 * any more (the sample path resets the estimator and counts it), but the
 * configurations were still accepted: sigma = 9.7e24 (sigma^2 and P0
 * overflow float32), sigma = 1e-30 (sigma^2 underflows to 0), q = 1e38,
 * x0 = 1e308, P0 = 1e-300, eps or tol = 1e-300 (0 in float32), lsb_rad =
 * 1e35 (the angle of a full-scale code overflows), kf-q31 or ekf-q31 with
 * lsb_rad = 1e-13 (P0 = 1e20 codes^2), and q = 4.6e18 (within float32, but
 * the covariance recursion then overflows within 400 samples): each ran to
 * NaN.
 *
 * The fix: the one validation (plumb_app_config_check, which
 * plumb_params_validate, plumb_app_init and the node use) checks the
 * float32 range of every value the sample path uses, in the units it holds
 * it in (firmware/src/f32_range.h): variances of the float32 covariance
 * recursions within 2^-62 .. 2^62 (rad^2 in each *_config_validate, codes^2
 * in the fixed-point inits), q at most sigma_0^2 per state (as the ekf's),
 * states within 2^31, eps and tol normal float32s, S, alpha_0, lsb_rad and
 * the angle of the largest code finite. Whatever it accepts, at its edges,
 * runs without a non-finite estimate.
 */
#include "test_common.h"

#include <stdio.h>
#include <string.h>

#include "plumb/params.h"

static plumb_app app;

#define DT 1e-3

/* A change to the default parameters (2 Hz at 1 kHz) or to the
 * configuration they give (the command line's extras: x0, P0, eps, tol). */
typedef struct {
    const char *what;
    int index;       /* a parameter, or -1 */
    double value;
    void (*extra)(plumb_app_config *c);
    plumb_status want; /* PLUMB_OK: accepted */
} change;

static void x0_huge(plumb_app_config *c) { c->kf.x0[0] = 1e308; }
static void x0_1e38(plumb_app_config *c) { c->kf.x0[0] = 1e38; }
static void p0_tiny(plumb_app_config *c)
{
    for (int i = 0; i < 3; i++) c->kf.p0[i] = 1e-300;
}
static void eps_tiny(plumb_app_config *c) { c->adaline.eps = 1e-300; }
static void tol_tiny(plumb_app_config *c) { c->adaline.tol = 1e-300; }
static void q_sigma2(plumb_app_config *c) /* the largest q: sigma_0^2 */
{
    for (int i = 0; i < 3; i++) c->kf.q[i] = c->kf.sigma0 * c->kf.sigma0;
}

static void qrv_huge(plumb_app_config *c) /* q_r = q_v = 4.6e18: as the parameters give it */
{
    c->kf.q[0] = c->kf.q[1] = c->kf.q[2] = 4.6e18;
}

/* refused whichever estimator runs (every estimator's config is checked) */
static const change refused[] = {
    {"sigma 9.7e24", PLUMB_P_SIGMA, 9.7e24, NULL, PLUMB_ERR_SIGMA},
    {"sigma 1e-30", PLUMB_P_SIGMA, 1e-30, NULL, PLUMB_ERR_SIGMA},
    {"q_r 1e38", PLUMB_P_Q_R, 1e38, NULL, PLUMB_ERR_Q},
    {"q_v 1e38", PLUMB_P_Q_V, 1e38, NULL, PLUMB_ERR_Q},
    {"q_r = q_v = 4.6e18", -1, 0.0, qrv_huge, PLUMB_ERR_Q},
    {"scale 1e308", PLUMB_P_SCALE, 1e308, NULL, PLUMB_ERR_SCALE},
    {"null 1e39", PLUMB_P_NULL, 1e39, NULL, PLUMB_ERR_SCALE},
    {"lsb_rad 1e35", PLUMB_P_LSB_RAD, 1e35, NULL, PLUMB_ERR_LSB},
    {"train_tol 1e-300", PLUMB_P_TRAIN_TOL, 1e-300, NULL, PLUMB_ERR_TOL},
    {"x0 1e308", -1, 0.0, x0_huge, PLUMB_ERR_X0},
    {"x0 1e38", -1, 0.0, x0_1e38, PLUMB_ERR_X0},
    {"p0 1e-300", -1, 0.0, p0_tiny, PLUMB_ERR_P0},
    {"eps 1e-300", -1, 0.0, eps_tiny, PLUMB_ERR_EPS},
    {"tol 1e-300", -1, 0.0, tol_tiny, PLUMB_ERR_TOL},
};

/* the edges of what is accepted: each must run without a non-finite estimate */
static const change edges[] = {
    {"sigma 4.7e-10", PLUMB_P_SIGMA, 4.7e-10, NULL, PLUMB_OK},
    {"sigma 2.1e7", PLUMB_P_SIGMA, 2.1e7, NULL, PLUMB_OK},
    {"sigma 1e-5, q = sigma^2", -1, 0.0, q_sigma2, PLUMB_OK},
    {"sigma 0.2", PLUMB_P_SIGMA, 0.2, NULL, PLUMB_OK},
    {"lsb_rad 4e31", PLUMB_P_LSB_RAD, 4e31, NULL, PLUMB_OK},
    {"lsb_rad 1e-30", PLUMB_P_LSB_RAD, 1e-30, NULL, PLUMB_OK},
    {"scale 3e38", PLUMB_P_SCALE, 3e38, NULL, PLUMB_OK},
};

static void config_of(int id, const change *c, plumb_params *p, plumb_app_config *cfg)
{
    plumb_params_default(p);
    p->v[PLUMB_P_ESTIMATOR] = id;
    p->v[PLUMB_P_OMEGA_HZ] = 2.0;
    if (c->index >= 0) p->v[c->index] = c->value;
    memset(cfg, 0, sizeof *cfg);
    plumb_params_to_config(p, DT, 0.0, cfg);
    if (c->extra != NULL) c->extra(cfg);
}

static float angle_at(uint32_t i)
{
    const double t = (double)i * DT;
    return (float)(1e-3 + 1e-4 * cos(TWO_PI * 2.0 * t + 0.3) + 1e-5 * sin(12345.678 * (double)i * (double)i));
}

static void outside_float32_is_refused(void **st)
{
    (void)st;
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++)
        for (size_t k = 0; k < sizeof refused / sizeof refused[0]; k++) {
            const change *c = &refused[k];
            plumb_params p;
            plumb_app_config cfg;
            config_of(id, c, &p, &cfg);
            const plumb_status chk = plumb_app_config_check(&cfg);
            const plumb_status init = plumb_app_init(&app, &cfg);
            if (chk != c->want || init != c->want)
                fail_msg("%s, %s: config check %d, init %d, expected %d",
                         plumb_estimator_name((plumb_estimator_id)id), c->what, chk, init, c->want);
            /* the node's and the loader's check, on the parameters alone */
            if (c->extra == NULL && plumb_params_validate(&p, DT) == PLUMB_OK)
                fail_msg("%s, %s: plumb_params_validate accepts it",
                         plumb_estimator_name((plumb_estimator_id)id), c->what);
        }
}

/* The fixed-point variants hold their covariance in codes^2: a lsb_rad
 * that takes it outside float32 is refused by their init, before anything
 * runs; the float32 variants take the same lsb_rad. */
static void fixed_point_codes_in_float32(void **st)
{
    (void)st;
    const change lsb = {"lsb_rad 1e-13", PLUMB_P_LSB_RAD, 1e-13, NULL, PLUMB_OK};
    const int fixed_refuses[] = {PLUMB_ESTIMATOR_KF_Q31, PLUMB_ESTIMATOR_EKF_Q31,
                                 PLUMB_ESTIMATOR_ADALINE_Q31};
    for (size_t k = 0; k < sizeof fixed_refuses / sizeof fixed_refuses[0]; k++) {
        plumb_params p;
        plumb_app_config cfg;
        config_of(fixed_refuses[k], &lsb, &p, &cfg);
        if (plumb_app_init(&app, &cfg) != PLUMB_ERR_FIXED)
            fail_msg("%s with lsb_rad 1e-13 is not refused",
                     plumb_estimator_name((plumb_estimator_id)fixed_refuses[k]));
    }
    plumb_params p;
    plumb_app_config cfg;
    config_of(PLUMB_ESTIMATOR_KF, &lsb, &p, &cfg);
    assert_int_equal(plumb_app_init(&app, &cfg), PLUMB_OK);
}

static void accepted_edges_stay_finite(void **st)
{
    (void)st;
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++)
        for (size_t k = 0; k < sizeof edges / sizeof edges[0]; k++) {
            const change *c = &edges[k];
            plumb_params p;
            plumb_app_config cfg;
            config_of(id, c, &p, &cfg);
            const plumb_status init = plumb_app_init(&app, &cfg);
            if (init != PLUMB_OK) {
                /* the fixed-point variants may refuse an edge in codes, no other */
                if (!plumb_estimator_is_fixed((plumb_estimator_id)id) || init != PLUMB_ERR_FIXED)
                    fail_msg("%s, %s refused (%d)", plumb_estimator_name((plumb_estimator_id)id),
                             c->what, init);
                continue;
            }
            for (uint32_t i = 0; i < 6000u; i++) {
                const hal_sample s = {.angle_rad = angle_at(i), .seq = i};
                plumb_app_process(&app, &s);
                plumb_record r;
                assert_int_equal(plumb_app_pop(&app, &r), 0);
                if (!isfinite(r.est.alpha_r) || !isfinite(r.est.alpha_c) ||
                    !isfinite(r.est.alpha_s) || !isfinite(r.est.innovation) ||
                    !isfinite(r.est.innov_var) || !isfinite(r.accel_mps2))
                    fail_msg("%s, %s: a non-finite estimate at sample %u",
                             plumb_estimator_name((plumb_estimator_id)id), c->what, i);
            }
            assert_int_equal(app.cnt.nonfinite, 0);
        }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(outside_float32_is_refused),
        cmocka_unit_test(fixed_point_codes_in_float32),
        cmocka_unit_test(accepted_edges_stay_finite),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
