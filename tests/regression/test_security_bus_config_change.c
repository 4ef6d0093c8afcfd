/*
 * Issue 11, "Security": anyone on the bus changed the configuration.
 *
 * How it showed: the node took every COMMAND from anyone on the shared CAN
 * bus. A second device (a logger, a laptop on the maintenance connector,
 * anything with a CAN port) could send SET_PARAM, SELECT_ESTIMATOR,
 * SAVE_CONFIG, LOAD_CONFIG, TRAIN_* or SAVE_WEIGHTS and the sensor changed
 * what it measured, or kept the change across restarts, without anybody
 * noticing.
 *
 * The fix (firmware/src/node.c, docs/security.md): the commands that change
 * the configuration, the estimator state, training or storage are refused
 * with LOCKED, nothing changed, unless the maintenance mode is open: UNLOCK
 * with the node's 40-bit key (derived from the device's unique ID; the
 * simulator's --key), closed by LOCK, 60 s of main-loop time without a
 * privileged command, and every start. Wrong keys are rate limited: after 3
 * in a row UNLOCK is refused unchecked for 1 s, doubling to 1024 s. STATUS
 * page 20 counts the refusals.
 *
 * The property checked: a node started from a saved configuration, then an
 * hour of main-loop time (simulated) in which another bus participant sends
 * every privileged command with plausible arguments and an UNLOCK guess
 * every 10 ms, through the main loop's own routing (plumb_node_route), with
 * samples running: nothing changes (parameters, the app's configuration,
 * the saved file byte for byte, no weights file), the estimates are those
 * of a twin that never saw the traffic, bit for bit, at most a few dozen
 * keys are even checked (the rate limit: 3 + 1 per backoff), and STATUS
 * counts it all. Then the owner, with the key, unlocks once the backoff is
 * over and the same commands work. What is not protected is checked too,
 * so that docs/security.md cannot drift from the code: a key seen on the
 * bus opens the mode for whoever replays it, and while it is open anyone's
 * commands are taken.
 */
#include "test_common.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "hal_linux.h"
#include "node_unlock.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"

#define DT 1e-3
#define NODE 5u
#define HOUR_MS 3600000u
#define STEP_MS 10u

static plumb_app app, twin;
static plumb_node node;

/* ---- frames the node sends: its RESPONSEs kept, STATUS page 20 decoded --- */
static struct plumb_can_response_t resp[64];
static unsigned n_resp, n_other;
static struct plumb_can_status_t last_page20;
static int have_page20;

static int capture(const hal_can_frame *f)
{
    if (f->id == PLUMB_ID_RESPONSE + NODE) {
        assert_true(n_resp < 64u);
        assert_int_equal(plumb_can_response_unpack(&resp[n_resp], f->data, f->dlc), 0);
        n_resp++;
    } else {
        n_other++;
    }
    if (f->id == PLUMB_ID_STATUS + NODE && f->dlc == 8 && f->data[0] == 20u) {
        assert_int_equal(plumb_can_status_unpack(&last_page20, f->data, f->dlc), 0);
        have_page20 = 1;
    }
    return 0;
}

/* A main-loop pass at `now` (STATUS and heartbeat as they fall due). */
static void pass(uint32_t now)
{
    const unsigned r0 = n_resp;
    plumb_node_poll(&node, now);
    assert_int_equal(n_resp, r0); /* nothing was deferred: no job runs */
}

/* One frame through the main loop's routing; its one RESPONSE. */
static struct plumb_can_response_t route(const plumb_can_frame *f)
{
    n_resp = 0;
    plumb_node_route(&node, f);
    assert_int_equal(n_resp, 1);
    n_resp = 0;
    return resp[0];
}

static plumb_can_frame command(uint8_t seq, uint8_t op, uint8_t index, float value)
{
    const struct plumb_can_command_t c = {.cmd_seq = seq, .opcode = op, .index = index, .value = value};
    plumb_can_frame f = {.id = plumb_proto_id(PLUMB_ID_COMMAND, NODE)};
    f.dlc = (uint8_t)plumb_can_command_pack(f.data, &c, 8);
    return f;
}

static float angle_at(uint32_t i)
{
    const double t = (double)i * DT;
    return (float)(1e-3 + 1e-4 * cos(TWO_PI * 2.0 * t + 0.3) + 1e-5 * sin(777.7 * (double)i));
}

/* One sample through the node's app and through the twin; the same record. */
static void sample_both(uint32_t i)
{
    const hal_sample s = {.angle_rad = angle_at(i), .seq = i};
    plumb_record a, b;
    plumb_app_process(&app, &s);
    plumb_app_process(&twin, &s);
    assert_int_equal(plumb_app_pop(&app, &a), 0);
    assert_int_equal(plumb_app_pop(&twin, &b), 0);
    assert_int_equal(a.seq, b.seq);
    assert_int_equal(a.estimator, b.estimator);
    assert_memory_equal(&a.est, &b.est, sizeof a.est);
    assert_memory_equal(&a.accel_mps2, &b.accel_mps2, sizeof a.accel_mps2);
}

static uint8_t *read_file(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (f == NULL) return NULL;
    static uint8_t buf[4096];
    *n = fread(buf, 1, sizeof buf, f);
    fclose(f);
    return buf;
}

static void anyone_on_the_bus_cannot_change_the_configuration(void **st)
{
    (void)st;
    char cpath[] = "/tmp/plumb-security-cfg-XXXXXX";
    const int fd = mkstemp(cpath);
    assert_true(fd >= 0);
    close(fd);
    char wpath[64];
    snprintf(wpath, sizeof wpath, "/tmp/plumb-security-w-%ld.bin", (long)getpid());
    unlink(wpath);
    hal_linux_config_path(cpath);
    hal_linux_weights_path(wpath);
    hal_linux_can_set_sender(capture);

    /* the owner configures and saves (window 300), then the board restarts from it */
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    assert_int_equal(plumb_node_init(&node, &app, &p, DT, NODE), PLUMB_OK);
    node.design_budget = UINT32_MAX;
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    plumb_can_frame f = command(1, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 300.0f);
    n_resp = 0;
    plumb_node_route(&node, &f);
    for (int i = 0; i < 100 && n_resp == 0; i++) plumb_node_poll(&node, 0);
    assert_true(n_resp == 1 && resp[0].result == PLUMB_RESULT_OK);
    f = command(2, PLUMB_OP_SAVE_CONFIG, 0, 0.0f);
    n_resp = 0;
    plumb_node_route(&node, &f);
    for (int i = 0; i < 100 && n_resp == 0; i++) plumb_node_poll(&node, 0);
    assert_true(n_resp == 1 && resp[0].result == PLUMB_RESULT_OK);
    size_t saved_n = 0;
    const uint8_t *b = read_file(cpath, &saved_n);
    assert_non_null(b);
    static uint8_t saved[4096];
    memcpy(saved, b, saved_n);

    assert_int_equal(plumb_node_stored_params(&p), 0);
    assert_int_equal(plumb_node_init(&node, &app, &p, DT, NODE), PLUMB_OK); /* the restart */
    node.design_budget = UINT32_MAX;
    assert_false(plumb_node_unlocked(&node));
    plumb_app_config tc;
    memset(&tc, 0, sizeof tc);
    plumb_params_to_config(&p, DT, 0.0, &tc);
    assert_int_equal(plumb_app_init(&twin, &tc), PLUMB_OK);
    const plumb_params p0 = node.params;
    const plumb_app_config cfg0 = app.cfg;
    assert_int_equal(cfg0.lsq.window, 300);

    /* an hour of someone else's traffic */
    struct {
        uint8_t op, index;
        float value;
    } const attack[] = {{PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 0.0f},
                        {PLUMB_OP_SET_PARAM, PLUMB_P_NULL, 1.0f},
                        {PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 100.0f},
                        {PLUMB_OP_SET_PARAM, PLUMB_P_OMEGA_HZ, 3.0f},
                        {PLUMB_OP_SET_PARAM, PLUMB_P_TELEMETRY_DIVIDER, 1000.0f},
                        {PLUMB_OP_SELECT_ESTIMATOR, 0, 0.0f},
                        {PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f},
                        {PLUMB_OP_RESET, 0, 0.0f},
                        {PLUMB_OP_TRAIN_START, 0, 0.0f},
                        {PLUMB_OP_TRAIN_STOP, 0, 0.0f},
                        {PLUMB_OP_TRAIN_ABORT, 0, 0.0f},
                        {PLUMB_OP_SAVE_CONFIG, 0, 0.0f},
                        {PLUMB_OP_LOAD_CONFIG, 0, 0.0f},
                        {PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f},
                        {PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f}};
    const unsigned n_attack = sizeof attack / sizeof attack[0];
    test_rng g = {0xA5A5F00DDEADBEEFull};
    unsigned checked = 0, limited = 0, locked = 0;
    uint32_t now = 1000u, smp = 0;
    for (uint32_t k = 0; now < 1000u + HOUR_MS; k++, now += STEP_MS) {
        uint64_t guess = (uint64_t)(test_uniform(&g) * 1099511627776.0) & PLUMB_KEY_MASK;
        if (guess == node.sec.key) guess ^= 1u;
        const plumb_can_frame u = plumb_test_unlock_frame(&node, (uint8_t)k, guess);
        const struct plumb_can_response_t ur = route(&u);
        if (ur.result == PLUMB_RESULT_BAD_KEY) checked++;
        else if (ur.result == PLUMB_RESULT_RATE_LIMITED) limited++;
        else fail_msg("UNLOCK with a wrong key answered %u", ur.result);
        const unsigned a = k % n_attack;
        const plumb_can_frame c = command((uint8_t)k, attack[a].op, attack[a].index, attack[a].value);
        const struct plumb_can_response_t cr = route(&c);
        assert_int_equal(cr.result, PLUMB_RESULT_LOCKED);
        locked++;
        sample_both(smp++);
        pass(now);
    }
    /* nothing changed */
    assert_memory_equal(&node.params, &p0, sizeof p0);
    assert_memory_equal(&app.cfg, &cfg0, sizeof cfg0);
    assert_false(plumb_app_training(&app));
    size_t now_n = 0;
    b = read_file(cpath, &now_n);
    assert_non_null(b);
    assert_int_equal(now_n, saved_n);
    assert_memory_equal(b, saved, saved_n);
    assert_int_equal(access(wpath, F_OK), -1);
    for (uint32_t i = 0; i < 2000u; i++) sample_both(smp++); /* and the estimates go on alike */
    /* the guesses the rate limit let through: 3 free, then one per backoff
     * (1 + 2 + ... + 1024 s = 2047 s for 11 of them, then one per 1024 s) */
    printf("an hour of guesses every %u ms: %u keys checked, %u refused unchecked\n", STEP_MS,
           checked, limited);
    assert_true(checked <= PLUMB_UNLOCK_FREE_TRIES + 11u + 3u);
    assert_true(checked >= PLUMB_UNLOCK_FREE_TRIES + 11u);
    assert_int_equal(checked + limited, HOUR_MS / STEP_MS);
    /* STATUS tells: page 20 (sent every 2.1 s all along) */
    have_page20 = 0;
    for (unsigned i = 0; i <= PLUMB_NODE_STATUS_PAGES && !have_page20; i++) {
        node.next_status_ms = 0;
        plumb_node_poll(&node, now);
    }
    assert_true(have_page20);
    assert_int_equal(node.sec.refusals, locked + limited);
    assert_int_equal(node.sec.key_failures, checked);
    assert_int_equal(last_page20.key_failures, checked);
    assert_int_equal(last_page20.locked_refusals, 65535); /* saturated */
    assert_int_equal(last_page20.unlocks, 0);
    assert_true(last_page20.unlock_state != PLUMB_UNLOCK_STATE_OPEN);

    /* the owner: once the backoff is over, the key opens the mode */
    struct plumb_can_response_t r;
    const plumb_can_frame mine = plumb_test_unlock_frame(&node, 200, node.sec.key);
    r = route(&mine);
    if (r.result == PLUMB_RESULT_RATE_LIMITED) {
        now += (uint32_t)r.value * 1000u;
        pass(now);
        r = route(&mine);
    }
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    f = command(201, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 9.0f);
    assert_int_equal(route(&f).result, PLUMB_RESULT_OK);
    f = command(202, PLUMB_OP_LOCK, 0, 0.0f);
    assert_int_equal(route(&f).result, PLUMB_RESULT_OK);

    /* NOT protected (docs/security.md, said plainly): the owner's UNLOCK
     * frame, recorded by anyone listening, opens the mode again for them;
     * and while it is open, anyone's command is taken */
    const plumb_can_frame replayed = mine;
    assert_int_equal(route(&replayed).result, PLUMB_RESULT_OK);
    f = command(203, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 0.5f);
    assert_int_equal(route(&f).result, PLUMB_RESULT_OK);
    assert_true(node.params.v[PLUMB_P_SCALE] == 0.5);

    hal_linux_can_set_sender(NULL);
    hal_linux_config_path(NULL);
    hal_linux_weights_path(NULL);
    unlink(cpath);
    unlink(wpath);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(anyone_on_the_bus_cannot_change_the_configuration),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
