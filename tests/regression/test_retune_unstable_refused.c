/*
 * Issue "accuracy in unfavourable conditions", item: retune with the
 * unstable equilibrium was silently ignored.
 *
 * How it showed: with the unstable equilibrium (SET_PARAM equilibrium = 1)
 * and a window estimator, SET_PARAM retune = 1 was answered OK, GET_PARAM
 * retune read 1 and a SAVE_CONFIG kept it, but the window estimator never
 * followed the companion ekf's w: the app only arms the retune for the
 * stable equilibrium (app.c, comp_bits), so nothing said that the request
 * had no effect. The same in the other order (retune = 1, then equilibrium
 * = unstable: OK, retune dropped).
 *
 * The fix: the parameter validation (params.c, plumb_params_validate, the
 * one check of SET_PARAM, LOAD_CONFIG, SELECT_ESTIMATOR and the start)
 * refuses retune = 1 with the unstable equilibrium: REJECTED with reason 28
 * RETUNE (plumb_status PLUMB_ERR_RETUNE negated, "retune needs the stable
 * equilibrium"; protocol 1.6), and the refusal changes nothing.
 *
 * This file uses the reason's number (28) and the status' words, not the
 * names generated since, so that it builds on the code before the fix
 * (with the test helper node_test.h beside it, added with this test) and
 * fails there.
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

#define REASON_RETUNE 28u /* the DBC's RESPONSE reason RETUNE: -PLUMB_ERR_RETUNE */

static plumb_app app;
static plumb_node node;

static void drain(void) { plumb_test_drain(); }

/* Send a command, run main-loop passes until its RESPONSE; returns it. */
static struct plumb_can_response_t cmd(uint8_t op, uint8_t index, float value)
{
    static uint8_t seq;
    return plumb_test_cmd(&node, ++seq, op, index, value);
}

static void start(double equilibrium, double retune)
{
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    p.v[PLUMB_P_EQUILIBRIUM] = equilibrium;
    p.v[PLUMB_P_RETUNE] = retune;
    memset(&app, 0, sizeof app);
    memset(&node, 0, sizeof node);
    hal_linux_config_path(NULL);
    hal_linux_weights_path(NULL);
    drain();
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 0), PLUMB_OK);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    hal_linux_sensor_lockstep(1);
    for (uint32_t i = 0; i < 600u; i++) { /* lsq's window full */
        const hal_sample s = {.code = 1000 + (int32_t)(i % 7u), .is_code = 1, .seq = i};
        hal_linux_sensor_deliver(&s);
    }
    drain();
}

/* The command is refused with RETUNE and leaves the configuration, the
 * parameters and the running estimator as they were. */
static void refused(uint8_t op, uint8_t index, float value)
{
    static plumb_app_config cfg0;
    static plumb_app_slot slot0;
    static plumb_params par0;
    memcpy(&cfg0, &app.cfg, sizeof cfg0);
    memcpy(&slot0, app.active, sizeof slot0);
    memcpy(&par0, &node.params, sizeof par0);
    const plumb_app_slot *active0 = app.active;
    const struct plumb_can_response_t r = cmd(op, index, value);
    if (r.result != PLUMB_RESULT_REJECTED) {
        if (op == PLUMB_OP_SET_PARAM)
            fail_msg("SET_PARAM %s = %g (retune 1 and the unstable equilibrium together): result %u, "
                     "not REJECTED: the retune silently ignored", plumb_param_name(index),
                     (double)value, r.result);
        fail_msg("LOAD_CONFIG of a set with retune 1 and the unstable equilibrium: result %u, not "
                 "REJECTED: the retune silently ignored", r.result);
    }
    assert_int_equal(r.reason, REASON_RETUNE);
    assert_string_equal(plumb_status_str((plumb_status)-(int)REASON_RETUNE),
                        "retune needs the stable equilibrium");
    assert_memory_equal(&cfg0, &app.cfg, sizeof cfg0);
    assert_memory_equal(&slot0, app.active, sizeof slot0);
    assert_ptr_equal(active0, app.active);
    assert_memory_equal(&par0, &node.params, sizeof par0);
}

static void retune_set_with_the_unstable_equilibrium(void **st)
{
    (void)st;
    start(PLUMB_EQ_UNSTABLE, 0.0);
    refused(PLUMB_OP_SET_PARAM, PLUMB_P_RETUNE, 1.0f);
    assert_true(cmd(PLUMB_OP_GET_PARAM, PLUMB_P_RETUNE, 0.0f).value == 0.0f);
}

static void unstable_equilibrium_set_with_retune(void **st)
{
    (void)st;
    start(PLUMB_EQ_STABLE, 1.0);
    assert_true(app.active->comp & PLUMB_APP_COMP_RETUNE); /* armed: stable */
    refused(PLUMB_OP_SET_PARAM, PLUMB_P_EQUILIBRIUM, 1.0f);
    assert_true(cmd(PLUMB_OP_GET_PARAM, PLUMB_P_EQUILIBRIUM, 0.0f).value == 0.0f);
    assert_true(app.active->comp & PLUMB_APP_COMP_RETUNE); /* still armed */
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(retune_set_with_the_unstable_equilibrium),
        cmocka_unit_test(unstable_equilibrium_set_with_retune),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
