/*
 * Issue 11, item 1: a refused command changed the running estimator.
 *
 * How it showed: SET_PARAM sigma = 0.2 or lsb_rad = 1e-13 with the default
 * configuration was answered REJECTED and GET_PARAM still showed the old
 * value, but the float32 estimators and kf-q31 had already been rebuilt and
 * reset (the checks that only the fixed-point design makes ran after them;
 * on the board in QEMU least squares lost its window: 199 samples invalid
 * after the refusal). Worse, with kf selected SET_PARAM sigma = 9.7e24 was
 * REJECTED, yet every kf output afterwards was NaN; LOAD_CONFIG of a file
 * with a valid checksum behaved the same.
 *
 * On the code this test was written against, the reconfiguration already
 * went through a shadow slot (a refused design no longer touched the
 * running estimator), but a configuration valid in double and not in
 * float32 was accepted: sigma = 9.7e24 with kf (sigma^2, P0 overflow
 * float32) was answered OK and every output after it was NaN (counted
 * non-finite), kf-q31 with lsb_rad = 1e-13 (P0 = 1e20 codes^2, the
 * covariance products overflow) likewise, q_r = 1e38 left kf never valid.
 *
 * The fix: one validation (plumb_app_config_check, through
 * plumb_params_validate for the node and the loader, plumb_app_init for
 * the command line) covers the float32 range of every value the sample
 * path uses, the variances of the float32 covariance recursions included
 * (each estimator's *_config_validate in rad, the fixed-point inits in
 * codes); whatever it or the design refuses is refused before any instance
 * or the configuration changes.
 *
 * The property checked, for every estimator, with and without the board's
 * ISR budget check, for SET_PARAM, SELECT_ESTIMATOR and LOAD_CONFIG (a
 * file with a valid checksum): a refused command leaves the configuration,
 * the node's parameters, the active slot and the companion byte-identical
 * (no sample runs while the command is handled, so nothing else may change
 * them), GET_PARAM returns the old value, and the estimates continue
 * bit for bit as those of a twin that never got the command; an accepted
 * one never produces a non-finite estimate. The values of the report are
 * refused for every estimator.
 */
#include "test_common.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "hal_linux.h"
#include "node_test.h"
#include "node_unlock.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"

static plumb_app app, twin;
static plumb_node node;

#define DT 1e-3
#define WARM 1500u   /* samples before the command: every window full */
#define AFTER 2500u  /* samples after it */

static void drain(void) { plumb_test_drain(); }

/* Send a command, run main-loop passes (no sample meanwhile) until its
 * RESPONSE; returns it. */
static struct plumb_can_response_t cmd(uint8_t op, uint8_t index, float value)
{
    static uint8_t seq;
    return plumb_test_cmd(&node, ++seq, op, index, value);
}

static float angle_at(uint32_t i)
{
    /* alpha_r 1e-3 rad, a 2 Hz oscillation of 1e-4 rad, a little noise */
    const double t = (double)i * DT;
    const double n = 1e-5 * sin(12345.678 * (double)i * (double)i);
    return (float)(1e-3 + 1e-4 * cos(TWO_PI * 2.0 * t + 0.3) + n);
}

static void sample(plumb_app *a, uint32_t i, plumb_record *r)
{
    const hal_sample s = {.angle_rad = angle_at(i), .seq = i};
    plumb_app_process(a, &s);
    assert_int_equal(plumb_app_pop(a, r), 0);
}

static void same_record(const plumb_record *a, const plumb_record *b)
{
    assert_int_equal(a->seq, b->seq);
    assert_int_equal(a->estimator, b->estimator);
    assert_memory_equal(&a->est.alpha_r, &b->est.alpha_r, sizeof(float));
    assert_memory_equal(&a->est.alpha_c, &b->est.alpha_c, sizeof(float));
    assert_memory_equal(&a->est.alpha_s, &b->est.alpha_s, sizeof(float));
    assert_memory_equal(&a->est.innovation, &b->est.innovation, sizeof(float));
    assert_memory_equal(&a->est.innov_var, &b->est.innov_var, sizeof(float));
    assert_int_equal(a->est.flags, b->est.flags);
    assert_memory_equal(&a->accel_mps2, &b->accel_mps2, sizeof(float));
    assert_memory_equal(a->fx, b->fx, sizeof a->fx);
}

static int record_finite(const plumb_record *r)
{
    return isfinite(r->est.alpha_r) && isfinite(r->est.alpha_c) && isfinite(r->est.alpha_s) &&
           isfinite(r->est.innovation) && isfinite(r->est.innov_var) && isfinite(r->accel_mps2);
}

/* A saved configuration with a valid checksum, as the loader takes it
 * (node_test.h). */
static char cfg_path[] = "/tmp/plumb-regress-refused-XXXXXX";

static void write_config(const plumb_params *p)
{
    plumb_test_write_stored(cfg_path, p);
    plumb_params back;
    assert_int_equal(plumb_node_stored_params(&back), 0); /* the checksum is good */
}

typedef enum { K_SET, K_SELECT, K_LOAD } kind;
typedef struct {
    kind k;
    int index;          /* SET_PARAM: the parameter; LOAD_CONFIG: the one changed */
    double value;
    int must_refuse;    /* outside float32 for every estimator (the report's values) */
} command;

static const command commands[] = {
    /* the report */
    {K_SET, PLUMB_P_SIGMA, 0.2, 0},
    {K_SET, PLUMB_P_LSB_RAD, 1e-13, 0},
    {K_SET, PLUMB_P_SIGMA, 9.7e24, 1},
    {K_LOAD, PLUMB_P_SIGMA, 9.7e24, 1},
    {K_LOAD, PLUMB_P_LSB_RAD, 1e-13, 0},
    {K_LOAD, PLUMB_P_SIGMA, 0.2, 0},
    /* item 2 over the bus: process noise beyond the float32 recursion */
    {K_SET, PLUMB_P_Q_R, 1e38, 1},
    {K_SET, PLUMB_P_Q_V, 1e38, 1},
    {K_LOAD, PLUMB_P_Q_V, 1e38, 1},
    /* around them */
    {K_SET, PLUMB_P_SIGMA, 1e-30, 1},   /* sigma^2 underflows float32 */
    {K_SET, PLUMB_P_LSB_RAD, 1e-30, 0},
    {K_SET, PLUMB_P_LSB_RAD, 1e30, 0},
    {K_SET, PLUMB_P_XI, 3e38, 1},
    {K_SET, PLUMB_P_OMEGA_HZ, 600.0, 1}, /* beyond Nyquist at 1 kHz */
    {K_SET, PLUMB_P_WINDOW, 4.0, 0},      /* a design refusal for the window estimators */
    {K_SET, PLUMB_P_Q_W, 1e30, 1},
    {K_SET, PLUMB_P_TRAIN_TOL, 3e38, 0}, /* live: adaline-q31 cannot hold it */
    {K_SET, PLUMB_P_TRAIN_TOL, 1e-40, 0},
    {K_SET, PLUMB_P_SCALE, 3e38, 0},
    {K_LOAD, PLUMB_P_MU, 3.0, 1},        /* a parameter out of its own range */
    {K_SELECT, PLUMB_ESTIMATOR_KF, 0, 0},
    {K_SELECT, PLUMB_ESTIMATOR_LSQ, 0, 0},
    {K_SELECT, PLUMB_ESTIMATOR_ADALINE, 0, 0},
    {K_SELECT, PLUMB_ESTIMATOR_KF_Q31, 0, 0},
    {K_SELECT, PLUMB_ESTIMATOR_LSQ_Q31, 0, 0},
    {K_SELECT, PLUMB_ESTIMATOR_ADALINE_Q31, 0, 0},
    {K_SELECT, PLUMB_ESTIMATOR_EKF, 0, 0},
    {K_SELECT, PLUMB_ESTIMATOR_EKF_Q31, 0, 0},
};

/* What a refusal must leave as it was. */
typedef struct {
    plumb_app_config cfg;
    plumb_app_slot slot;
    plumb_app_slot *active;
    plumb_ekf_f32 comp;
    plumb_params params;
    uint8_t train_state, train_backup;
} snapshot;

static void take(snapshot *s)
{
    memcpy(&s->cfg, &app.cfg, sizeof s->cfg);
    memcpy(&s->slot, app.active, sizeof s->slot);
    s->active = app.active;
    memcpy(&s->comp, &app.comp, sizeof s->comp);
    memcpy(&s->params, &node.params, sizeof s->params);
    s->train_state = app.train_state;
    s->train_backup = app.train_backup;
}

/* The starting points: the defaults at 2 Hz, and with sigma = 0.2 rad (in
 * range for the float32 estimators, not for adaline-q31's tolerance). */
static void start_params(plumb_params *p, int id, int variant)
{
    plumb_params_default(p);
    p->v[PLUMB_P_ESTIMATOR] = id;
    p->v[PLUMB_P_OMEGA_HZ] = 2.0;
    if (variant == 1) p->v[PLUMB_P_SIGMA] = 0.2;
}

static unsigned refused_count, accepted_count;

static void one(int id, int variant, uint32_t cpu_hz, const command *c)
{
    plumb_params p;
    start_params(&p, id, variant);
    memset(&app, 0, sizeof app);
    memset(&twin, 0, sizeof twin);
    memset(&node, 0, sizeof node);
    drain();
    if (plumb_node_init(&node, &app, &p, DT, 0) != PLUMB_OK) return; /* not a start */
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK); /* issue 11: the commands need it */
    node.cpu_hz = cpu_hz;
    drain();
    plumb_app_config tc;
    memset(&tc, 0, sizeof tc);
    plumb_params_to_config(&p, DT, 0.0, &tc);
    assert_int_equal(plumb_app_init(&twin, &tc), PLUMB_OK);
    plumb_record a, b;
    for (uint32_t i = 0; i < WARM; i++) {
        sample(&app, i, &a);
        sample(&twin, i, &b);
        same_record(&a, &b);
    }
    snapshot before, after;
    take(&before);
    const uint32_t nonfinite0 = app.cnt.nonfinite;
    struct plumb_can_response_t r;
    int index = c->index;
    if (c->k == K_SET) {
        r = cmd(PLUMB_OP_SET_PARAM, (uint8_t)c->index, (float)c->value);
    } else if (c->k == K_SELECT) {
        if (c->index == id) return;
        index = PLUMB_P_ESTIMATOR;
        r = cmd(PLUMB_OP_SELECT_ESTIMATOR, 0, (float)c->index);
    } else {
        plumb_params q = p;
        q.v[c->index] = c->value;
        write_config(&q);
        r = cmd(PLUMB_OP_LOAD_CONFIG, 0, 0.0f);
    }
    const char *what = c->k == K_SET ? "SET_PARAM" : c->k == K_SELECT ? "SELECT" : "LOAD_CONFIG";
    if (r.result != PLUMB_RESULT_OK) {
        refused_count++;
        take(&after);
        if (memcmp(&before.cfg, &after.cfg, sizeof before.cfg) != 0 ||
            memcmp(&before.slot, &after.slot, sizeof before.slot) != 0 ||
            before.active != after.active ||
            memcmp(&before.comp, &after.comp, sizeof before.comp) != 0 ||
            memcmp(&before.params, &after.params, sizeof before.params) != 0 ||
            before.train_state != after.train_state || before.train_backup != after.train_backup)
            fail_msg("%s: %s %s = %g (cpu_hz %u): refused (%d) but changed the running state",
                     plumb_estimator_name((plumb_estimator_id)id), what,
                     plumb_param_name((unsigned)index), c->value, cpu_hz, r.result);
        const struct plumb_can_response_t g = cmd(PLUMB_OP_GET_PARAM, (uint8_t)index, 0.0f);
        assert_int_equal(g.result, PLUMB_RESULT_OK);
        assert_true(g.value == (float)p.v[index]);
        for (uint32_t i = WARM; i < WARM + AFTER; i++) {
            sample(&app, i, &a);
            sample(&twin, i, &b);
            same_record(&a, &b);
        }
        return;
    }
    accepted_count++;
    if (c->must_refuse)
        fail_msg("%s: %s %s = %g (cpu_hz %u) accepted: outside float32", 
                 plumb_estimator_name((plumb_estimator_id)id), what,
                 plumb_param_name((unsigned)index), c->value, cpu_hz);
    for (uint32_t i = WARM; i < WARM + AFTER; i++) {
        sample(&app, i, &a);
        if (!record_finite(&a))
            fail_msg("%s: %s %s = %g accepted, then a non-finite estimate at sample %u",
                     plumb_estimator_name((plumb_estimator_id)id), what,
                     plumb_param_name((unsigned)index), c->value, i);
    }
    assert_int_equal(app.cnt.nonfinite, nonfinite0);
}

static void refused_commands_change_nothing(void **st)
{
    (void)st;
    const int fd = mkstemp(cfg_path);
    assert_true(fd >= 0);
    close(fd);
    hal_linux_config_path(cfg_path);
    hal_linux_weights_path(NULL);
    for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++)
        for (int variant = 0; variant < 2; variant++)
            for (size_t k = 0; k < sizeof commands / sizeof commands[0]; k++) {
                one(id, variant, 0u, &commands[k]);
                /* the board's budget check (the QEMU image: 168 MHz) */
                if (variant == 0) one(id, variant, 168000000u, &commands[k]);
            }
    hal_linux_config_path(NULL);
    unlink(cfg_path);
    /* both branches ran */
    assert_true(refused_count > 100u);
    assert_true(accepted_count > 100u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(refused_commands_change_nothing)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
