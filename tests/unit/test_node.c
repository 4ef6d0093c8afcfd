#include "test_common.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "hal_linux.h"
#include "node_test.h"
#include "node_unlock.h"
#include "plumb/cost.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"
#include "plumb/weights.h"

static plumb_app app;
static plumb_node node;

static void drain(void)
{
    hal_can_frame f;
    while (hal_linux_can_take(&f)) {}
}

static int setup_locked(void **st)
{
    (void)st;
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    hal_linux_config_path(NULL);
    hal_linux_weights_path(NULL);
    drain();
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    hal_linux_sensor_lockstep(1);
    return 0;
}

/* The node as it starts, its maintenance mode open (the tests of the
 * commands themselves; the lock has its own tests below). */
static int setup(void **st)
{
    setup_locked(st);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    return 0;
}

static unsigned last_polls; /* main-loop passes the last command's answer took */

/* Send a command; when its answer is deferred (a redesign, a save), run
 * main-loop passes until the RESPONSE is sent (other frames are skipped). */
static struct plumb_can_response_t cmd(uint8_t seq, uint8_t op, uint8_t index, float value)
{
    const struct plumb_can_command_t c = {.cmd_seq = seq, .opcode = op, .index = index, .value = value};
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_COMMAND, 3)}, out;
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    last_polls = 0;
    if (plumb_node_on_frame(&node, &in, &out) == 0) {
        int got = 0;
        while (!got) {
            assert_true(plumb_node_busy(&node));
            assert_true(++last_polls < 1000000u);
            node.next_status_ms = node.next_heartbeat_ms = 0x7FFFFFFFu; /* not due */
            plumb_node_poll(&node, 0);
            hal_can_frame f;
            while (!got && hal_linux_can_take(&f))
                if (f.id == PLUMB_ID_RESPONSE + 3) {
                    out = f;
                    got = 1;
                }
        }
        assert_false(plumb_node_busy(&node));
    }
    assert_int_equal(out.id, PLUMB_ID_RESPONSE + 3);
    assert_int_equal(out.dlc, 8);
    struct plumb_can_response_t r;
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_int_equal(r.cmd_seq, seq);
    assert_int_equal(r.opcode, op);
    return r;
}

static void init_sends_version_and_refuses_bad_node(void **st)
{
    (void)st;
    hal_can_frame f;
    /* setup() drained before init: FW_VERSION, then the two RESET_REPORT pages */
    assert_int_equal(hal_linux_can_take(&f), 1);
    assert_int_equal(f.id, PLUMB_ID_FW_VERSION + 3);
    for (uint8_t page = 0; page < 2; page++) {
        assert_int_equal(hal_linux_can_take(&f), 1);
        assert_int_equal(f.id, PLUMB_ID_RESET_REPORT + 3);
        struct plumb_can_reset_report_t rr;
        assert_int_equal(plumb_can_reset_report_unpack(&rr, f.data, f.dlc), 0);
        assert_int_equal(rr.page, page);
        assert_int_equal(rr.cause, HAL_RESET_POWER_ON);
    }
    plumb_params p;
    plumb_params_default(&p);
    static plumb_node other;
    assert_int_equal(plumb_node_init(&other, &app, &p, 1e-3, 16), PLUMB_ERR_VALUE);
    p.v[PLUMB_P_MU] = 3.0;
    assert_int_equal(plumb_node_init(&other, &app, &p, 1e-3, 0), PLUMB_ERR_VALUE);
}

static void select_estimator(void **st)
{
    (void)st;
    struct plumb_can_response_t r = cmd(1, PLUMB_OP_SELECT_ESTIMATOR, 0, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 0.0f);
    assert_int_equal(app.cfg.estimator, PLUMB_ESTIMATOR_KF);
    r = cmd(2, PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_COUNT);
    assert_int_equal(r.result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_int_equal(app.cfg.estimator, PLUMB_ESTIMATOR_KF); /* intact */
}

static void get_and_set_params(void **st)
{
    (void)st;
    struct plumb_can_response_t r = cmd(3, PLUMB_OP_GET_PARAM, PLUMB_P_OMEGA_HZ, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 2.0f);
    r = cmd(4, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 250.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 250.0f);
    assert_int_equal(app.cfg.lsq.window, 250);
    /* bad index */
    r = cmd(5, PLUMB_OP_GET_PARAM, 200, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_BAD_INDEX);
    r = cmd(6, PLUMB_OP_SET_PARAM, PLUMB_P_COUNT, 1.0f);
    assert_int_equal(r.result, PLUMB_RESULT_BAD_INDEX);
    /* out of range: the value in force comes back, nothing changes */
    r = cmd(7, PLUMB_OP_SET_PARAM, PLUMB_P_MU, 2.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_true(r.value == 0.02f);
    r = cmd(8, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 3.5f);
    assert_int_equal(r.result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_int_equal(app.cfg.lsq.window, 250);
    r = cmd(9, PLUMB_OP_SET_PARAM, PLUMB_P_SIGMA, NAN);
    assert_int_equal(r.result, PLUMB_RESULT_OUT_OF_RANGE);
    /* in range alone, refused by the whole configuration: a 4-sample window
     * cannot separate a 0.01 Hz oscillation from alpha_r */
    r = cmd(10, PLUMB_OP_SET_PARAM, PLUMB_P_OMEGA_HZ, 0.01f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    r = cmd(11, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 4.0f);
    assert_int_equal(r.result, PLUMB_RESULT_REJECTED);
    assert_true(r.value == 250.0f);
    assert_int_equal(app.cfg.lsq.window, 250);
    /* a non-redesign parameter applies at once */
    r = cmd(12, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 9.5f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(app.active->scale == 9.5f);
    /* lsb_rad rebuilds the estimators: the fixed-point ones scale by it */
    r = cmd(13, PLUMB_OP_SET_PARAM, PLUMB_P_LSB_RAD, 0x1p-20f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(app.active->lsb_rad == 0x1p-20f && app.active->inv_lsb == 0x1p20f);
    assert_int_equal(cmd(14, PLUMB_OP_SELECT_ESTIMATOR, 0, 3.0f).result, PLUMB_RESULT_OK);
    const plumb_kf_q31 *kq = &app.active->est.kf_q31;
    assert_near(kq->L, app.cfg.kf.sigma0 * app.cfg.kf.sigma0 / 0x1p-40, kq->L * 1e-6);
}

static void wrong_dlc_unknown_opcode_train_reset_ping_version(void **st)
{
    (void)st;
    plumb_can_frame in = {.id = PLUMB_ID_COMMAND + 3, .dlc = 3, .data = {42, PLUMB_OP_PING, 0}}, out;
    assert_int_equal(plumb_node_on_frame(&node, &in, &out), 1);
    struct plumb_can_response_t r;
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_int_equal(r.result, PLUMB_RESULT_BAD_DLC);
    assert_int_equal(r.cmd_seq, 42);
    assert_int_equal(cmd(13, 99, 0, 0.0f).result, PLUMB_RESULT_UNKNOWN_OPCODE);
    assert_int_equal(cmd(14, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(15, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(16, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(app.active->est.adaline.mode, PLUMB_ADALINE_TRAINING);
    assert_int_equal(cmd(17, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(app.active->est.adaline.mode, PLUMB_ADALINE_FROZEN);
    assert_int_equal(cmd(18, PLUMB_OP_RESET, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_true(cmd(19, PLUMB_OP_PING, 0, 1.25f).value == 1.25f);
    drain();
    assert_true(cmd(20, PLUMB_OP_GET_VERSION, 0, 0.0f).value ==
                (float)(PLUMB_PROTO_MAJOR * 256u + PLUMB_PROTO_MINOR));
    hal_can_frame f;
    assert_int_equal(hal_linux_can_take(&f), 1);
    assert_int_equal(f.id, PLUMB_ID_FW_VERSION + 3);
    /* frames for another node or function are counted, not taken */
    plumb_can_frame odd = {.id = PLUMB_ID_ESTIMATE + 3, .dlc = 8};
    const uint32_t before = node.cnt.rx_ignored;
    assert_int_equal(plumb_node_on_frame(&node, &odd, &out), 0);
    assert_int_equal(node.cnt.rx_ignored, before + 1);
}

/* Issue 12: the node's frames are packed with the protocol code (proto.c):
 * identifier base + node, the DBC's layout, the protocol version filled in. */
static void node_frames_are_packed_by_the_protocol_code(void **st)
{
    (void)st;
    plumb_can_frame f;
    plumb_proto_encode_heartbeat(1234u, 1u, 7u, 5u, &f);
    assert_int_equal(f.id, PLUMB_ID_HEARTBEAT + 5);
    struct plumb_can_heartbeat_t h;
    assert_int_equal(plumb_can_heartbeat_unpack(&h, f.data, f.dlc), 0);
    assert_true(h.uptime_ms == 1234u && h.state == 1u && h.counter == 7u);
    assert_true(h.proto_major == PLUMB_PROTO_MAJOR && h.proto_minor == PLUMB_PROTO_MINOR);
    plumb_proto_encode_fw_version(0u, 1u, 2u, 15u, &f);
    struct plumb_can_fw_version_t v;
    assert_int_equal(f.id, PLUMB_ID_FW_VERSION + 15);
    assert_int_equal(plumb_can_fw_version_unpack(&v, f.data, f.dlc), 0);
    assert_true(v.fw_patch == 2u && v.proto_minor == PLUMB_PROTO_MINOR);
    plumb_proto_encode_reset_report(1u, 3u, 9u, 0x08001234u, 0x100u, 2u, &f);
    struct plumb_can_reset_report_t rr;
    assert_int_equal(f.id, PLUMB_ID_RESET_REPORT + 2);
    assert_int_equal(plumb_can_reset_report_unpack(&rr, f.data, f.dlc), 0);
    assert_true(rr.page == 1u && rr.cfsr == 0x100u);
    plumb_proto_encode_reset_report(0u, 3u, 9u, 0x08001234u, 0x100u, 2u, &f);
    assert_int_equal(plumb_can_reset_report_unpack(&rr, f.data, f.dlc), 0);
    assert_true(rr.page == 0u && rr.cause == 3u && rr.count == 9u && rr.pc == 0x08001234u);
    const struct plumb_can_status_t s = {.page = 7, .bus_errors = 3, .bus_off_events = 2};
    plumb_proto_encode_status(&s, 4u, &f);
    struct plumb_can_status_t s2;
    assert_int_equal(f.id, PLUMB_ID_STATUS + 4);
    assert_int_equal(plumb_can_status_unpack(&s2, f.data, f.dlc), 0);
    assert_true(s2.page == 7u && s2.bus_errors == 3u && s2.bus_off_events == 2u);
    const struct plumb_can_response_t r = {.cmd_seq = 9, .opcode = 6, .result = 5, .reason = 4,
                                           .value = 2.5f};
    plumb_proto_encode_response(&r, 1u, &f);
    struct plumb_can_response_t r2;
    assert_int_equal(f.id, PLUMB_ID_RESPONSE + 1);
    assert_int_equal(plumb_can_response_unpack(&r2, f.data, f.dlc), 0);
    assert_true(r2.result == 5u && r2.reason == 4u && r2.value == 2.5f);
}

/* ESTIMATE_INFO carries the ekf's flags (protocol 1.6): out_of_range for
 * PLUMB_EST_RANGE, step for PLUMB_EST_STEP, diverged for
 * PLUMB_EST_DIVERGED, each exactly when the estimate has it, whatever
 * else is set. */
static void estimate_info_carries_the_ekf_flags(void **st)
{
    (void)st;
    static const uint32_t others[] = {0u, PLUMB_EST_VALID, PLUMB_EST_VALID | PLUMB_EST_SATURATED,
                                      PLUMB_EST_TRAINING | PLUMB_EST_TRAINED | PLUMB_EST_NOTARGET |
                                          PLUMB_EST_REJECTED | PLUMB_EST_SENSOR_FAULT};
    for (size_t o = 0; o < sizeof others / sizeof others[0]; o++) {
        for (uint32_t bits = 0; bits < 8u; bits++) {
            const uint32_t ekf = ((bits & 1u) ? (uint32_t)PLUMB_EST_RANGE : 0u) |
                                 ((bits & 2u) ? (uint32_t)PLUMB_EST_STEP : 0u) |
                                 ((bits & 4u) ? (uint32_t)PLUMB_EST_DIVERGED : 0u);
            plumb_record r;
            memset(&r, 0, sizeof r);
            r.seq = 1234u + bits;
            r.estimator = PLUMB_ESTIMATOR_EKF_Q31;
            r.est.flags = others[o] | ekf;
            plumb_can_frame f[3];
            plumb_proto_encode_record(&r, 2u, f);
            assert_int_equal(f[2].id, PLUMB_ID_ESTIMATE_INFO + 2);
            struct plumb_can_estimate_info_t info;
            assert_int_equal(plumb_can_estimate_info_unpack(&info, f[2].data, f[2].dlc), 0);
            assert_int_equal(info.out_of_range, (bits & 1u) ? 1 : 0);
            assert_int_equal(info.step, (bits & 2u) ? 1 : 0);
            assert_int_equal(info.diverged, (bits & 4u) ? 1 : 0);
            /* the others as before */
            assert_int_equal(info.seq, r.seq);
            assert_int_equal(info.valid, (others[o] & PLUMB_EST_VALID) ? 1 : 0);
            assert_int_equal(info.rejected, (others[o] & PLUMB_EST_REJECTED) ? 1 : 0);
            assert_int_equal(info.sensor_fault, (others[o] & PLUMB_EST_SENSOR_FAULT) ? 1 : 0);
            /* bits 26, 27, 28 of the frame and nothing else new */
            assert_int_equal((f[2].data[3] >> 2) & 7u, bits);
            assert_int_equal(f[2].data[3] & 0xE0u, 0);
        }
    }
}

/* One immediate command to node `nr` (any number): the RESPONSE, or id 0 when none. */
static plumb_can_frame cmd_to(uint32_t nr, uint8_t seq, uint8_t op, uint8_t index, float value)
{
    const struct plumb_can_command_t c = {.cmd_seq = seq, .opcode = op, .index = index, .value = value};
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_COMMAND, nr)}, out = {0};
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    if (plumb_node_on_frame(&node, &in, &out) != 1) { out.id = 0; }
    return out;
}

/* Issue 12 (multi-node): the node number is a parameter: set at run time
 * (answered on the old identifier, then FW_VERSION and HEARTBEAT on the new
 * ones, frames to the old number ignored), kept by SAVE_CONFIG and brought
 * back by LOAD_CONFIG; out of range refused, nothing changes. */
static void node_number_is_a_saved_parameter(void **st)
{
    (void)st;
    char path[] = "/tmp/plumb-test-node-XXXXXX";
    const int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    hal_linux_config_path(path);
    assert_true(node.params.v[PLUMB_P_NODE] == 3.0);
    assert_int_equal(cmd(1, PLUMB_OP_SET_PARAM, PLUMB_P_NODE, 16.0f).result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_int_equal(cmd(2, PLUMB_OP_SET_PARAM, PLUMB_P_NODE, 5.5f).result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_int_equal(node.node, 3);
    struct plumb_can_response_t r = cmd(3, PLUMB_OP_SET_PARAM, PLUMB_P_NODE, 5.0f); /* on 0x093 */
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 5.0f);
    drain();
    plumb_node_poll(&node, 10);
    assert_int_equal(node.node, 5);
    hal_can_frame f;
    int version = 0, heartbeat = 0;
    while (hal_linux_can_take(&f)) {
        assert_true(f.id == PLUMB_ID_FW_VERSION + 5 || f.id == PLUMB_ID_HEARTBEAT + 5 ||
                    f.id == PLUMB_ID_STATUS + 5); /* nothing on the old number */
        version += f.id == PLUMB_ID_FW_VERSION + 5;
        heartbeat += f.id == PLUMB_ID_HEARTBEAT + 5;
    }
    assert_int_equal(version, 1);
    assert_int_equal(heartbeat, 1);
    const uint32_t ignored = node.cnt.rx_ignored;
    assert_int_equal(cmd_to(3, 4, PLUMB_OP_PING, 0, 1.0f).id, 0); /* the old number: not this node */
    assert_int_equal(node.cnt.rx_ignored, ignored + 1);
    plumb_can_frame out = cmd_to(5, 5, PLUMB_OP_GET_PARAM, PLUMB_P_NODE, 0.0f);
    assert_int_equal(out.id, PLUMB_ID_RESPONSE + 5);
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_true(r.result == PLUMB_RESULT_OK && r.value == 5.0f);
    /* saved with the configuration; the board starts from what is stored */
    out = cmd_to(5, 6, PLUMB_OP_SAVE_CONFIG, 0, 0.0f);
    for (int i = 0; out.id == 0 && i < 100000; i++) { /* a deferred answer: poll for it */
        plumb_node_poll(&node, 20);
        while (hal_linux_can_take(&f)) {
            if (f.id == PLUMB_ID_RESPONSE + 5) { out = f; }
        }
    }
    assert_int_equal(out.id, PLUMB_ID_RESPONSE + 5);
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    plumb_params sp;
    plumb_params_default(&sp);
    assert_int_equal(plumb_node_stored_params(&sp), 0);
    assert_true(sp.v[PLUMB_P_NODE] == 5.0);
    unlink(path);
    hal_linux_config_path(NULL);
    drain();
}

static void save_and_load_config(void **st)
{
    (void)st;
    assert_int_equal(cmd(21, PLUMB_OP_SAVE_CONFIG, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    char path[] = "/tmp/plumb-test-config-XXXXXX";
    const int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    hal_linux_config_path(path);
    assert_int_equal(cmd(22, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 300.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(23, PLUMB_OP_SAVE_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(24, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 200.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(25, PLUMB_OP_LOAD_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(app.cfg.lsq.window, 300);
    plumb_params sp; /* what the board starts from */
    plumb_params_default(&sp);
    assert_int_equal(plumb_node_stored_params(&sp), 0);
    assert_true(sp.v[PLUMB_P_WINDOW] == 300.0);
    FILE *f = fopen(path, "r+b"); /* corrupt it: refused, nothing changes */
    assert_non_null(f);
    fputc('X', f);
    fclose(f);
    assert_int_equal(cmd(26, PLUMB_OP_LOAD_CONFIG, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    assert_int_equal(app.cfg.lsq.window, 300);
    plumb_params_default(&sp);
    assert_int_equal(plumb_node_stored_params(&sp), -1); /* damaged: *p unchanged */
    assert_true(sp.v[PLUMB_P_WINDOW] == 0.0);
    unlink(path);
    hal_linux_config_path(NULL);
}

static void telemetry_divider_and_status_pages(void **st)
{
    (void)st;
    assert_int_equal(cmd(30, PLUMB_OP_SET_PARAM, PLUMB_P_TELEMETRY_DIVIDER, 4.0f).result,
                     PLUMB_RESULT_OK);
    drain();
    for (uint32_t i = 0; i < 12; i++) {
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        hal_linux_sensor_deliver(&s);
    }
    node.next_status_ms = node.next_heartbeat_ms = 1000000u; /* not due */
    plumb_node_poll(&node, 0);
    hal_can_frame f;
    unsigned n = 0, infos = 0;
    while (hal_linux_can_take(&f)) {
        n++;
        if (f.id == PLUMB_ID_ESTIMATE_INFO + 3) {
            struct plumb_can_estimate_info_t info;
            assert_int_equal(plumb_can_estimate_info_unpack(&info, f.data, f.dlc), 0);
            assert_int_equal(info.seq, 4 * infos + 3); /* every 4th: seq 3, 7, 11 */
            infos++;
        }
    }
    assert_int_equal(n, 9);
    assert_int_equal(infos, 3);
    /* a sample period without a sample raises stale_sample on the next page 0 */
    hal_linux_sensor_tick();
    /* status pages 0..19 in turn, then again 0 */
    for (unsigned page = 0; page <= PLUMB_NODE_STATUS_PAGES; page++) {
        node.next_status_ms = 0;
        plumb_node_poll(&node, 5000u + page);
        assert_int_equal(hal_linux_can_take(&f), 1);
        assert_int_equal(f.id, PLUMB_ID_STATUS + 3);
        struct plumb_can_status_t s;
        assert_int_equal(plumb_can_status_unpack(&s, f.data, f.dlc), 0);
        assert_int_equal(s.page, page % PLUMB_NODE_STATUS_PAGES);
        if (page == 2) assert_int_equal(s.samples_processed, app.cnt.processed);
        if (page == 0) assert_int_equal(s.telemetry_divider, 4);
        if (page == 0) assert_int_equal(s.stale_sample, page == 0 ? 1 : 0);
        if (page == 0) assert_int_equal(s.sensor_missing, 0);
        while (hal_linux_can_take(&f)) {} /* heartbeat */
    }
}

/* q_w and step_threshold: -1 (the field configuration) by default, set and
 * read back, refused out of range, carried into the ekf's configuration,
 * and through SAVE_CONFIG / LOAD_CONFIG. */
static void ekf_params_round_trip(void **st)
{
    (void)st;
    plumb_ekf_config def;
    const plumb_model_config m = app.cfg.lsq.model;
    plumb_ekf_config_default(&def, &m, app.cfg.kf.sigma0);
    assert_true(cmd(40, PLUMB_OP_GET_PARAM, PLUMB_P_Q_W, 0.0f).value == -1.0f);
    assert_true(cmd(41, PLUMB_OP_GET_PARAM, PLUMB_P_STEP_THRESHOLD, 0.0f).value == -1.0f);
    assert_true(app.cfg.ekf.q_w == def.q_w && app.cfg.ekf.step_threshold == def.step_threshold);
    assert_int_equal(cmd(42, PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_EKF).result,
                     PLUMB_RESULT_OK);
    assert_int_equal(app.active->id, PLUMB_ESTIMATOR_EKF);
    struct plumb_can_response_t r = cmd(43, PLUMB_OP_SET_PARAM, PLUMB_P_Q_W, 1e-6f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 1e-6f);
    const double sd = (double)1e-6f * m.omega_rad_s;
    assert_true(app.cfg.ekf.q_w == sd * sd);
    assert_true(app.active->est.ekf.cfg.q_w == sd * sd); /* redesigned: the running ekf has it */
    r = cmd(44, PLUMB_OP_SET_PARAM, PLUMB_P_STEP_THRESHOLD, 0.0f); /* the detector off */
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(app.cfg.ekf.step_threshold == 0.0);
    r = cmd(45, PLUMB_OP_SET_PARAM, PLUMB_P_Q_W, -2.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_true(r.value == 1e-6f);
    assert_int_equal(cmd(46, PLUMB_OP_SET_PARAM, PLUMB_P_STEP_THRESHOLD, -0.5f).result,
                     PLUMB_RESULT_OUT_OF_RANGE);
    /* saved and loaded with the other parameters */
    char path[] = "/tmp/plumb-test-ekf-XXXXXX";
    const int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    hal_linux_config_path(path);
    assert_int_equal(cmd(47, PLUMB_OP_SET_PARAM, PLUMB_P_STEP_THRESHOLD, 4.5f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(48, PLUMB_OP_SAVE_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(49, PLUMB_OP_SET_PARAM, PLUMB_P_Q_W, -1.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(50, PLUMB_OP_SET_PARAM, PLUMB_P_STEP_THRESHOLD, -1.0f).result, PLUMB_RESULT_OK);
    assert_true(app.cfg.ekf.q_w == def.q_w && app.cfg.ekf.step_threshold == def.step_threshold);
    assert_int_equal(cmd(51, PLUMB_OP_LOAD_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_true(cmd(52, PLUMB_OP_GET_PARAM, PLUMB_P_Q_W, 0.0f).value == 1e-6f);
    assert_true(cmd(53, PLUMB_OP_GET_PARAM, PLUMB_P_STEP_THRESHOLD, 0.0f).value == 4.5f);
    assert_true(app.cfg.ekf.q_w == sd * sd && app.cfg.ekf.step_threshold == 4.5);
    unlink(path);
    hal_linux_config_path(NULL);
}

/* The next STATUS page, decoded. */
static struct plumb_can_status_t status_page(uint32_t now)
{
    node.next_status_ms = 0;
    node.next_heartbeat_ms = 0x7FFFFFFFu;
    plumb_node_poll(&node, now);
    hal_can_frame f;
    struct plumb_can_status_t s;
    for (;;) {
        assert_int_equal(hal_linux_can_take(&f), 1);
        if (f.id == PLUMB_ID_STATUS + 3) break; /* telemetry skipped */
    }
    assert_int_equal(plumb_can_status_unpack(&s, f.data, f.dlc), 0);
    return s;
}

/* Feed samples through the app directly (records dropped). */
static void feed_ekf(uint32_t from, uint32_t n, double noise)
{
    test_rng g = {0x9E3779B97F4A7C15ull + from};
    plumb_record r;
    for (uint32_t i = from; i < from + n; i++) {
        const double t = i * 1e-3;
        const hal_sample s = {.angle_rad = (float)(1e-3 + 2e-3 * sin(TWO_PI * 2.0 * t) +
                                                   noise * test_gauss(&g)),
                              .seq = i};
        plumb_app_process(&app, &s);
        while (plumb_app_pop(&app, &r) == 0) {}
    }
}

/* STATUS pages 12 and 13 carry the running ekf's health (NaN and 0 for
 * another estimator); page 0's diverged flag is raised once for the
 * divergence resets since the previous page 0. */
static void status_pages_carry_the_ekf(void **st)
{
    (void)st;
    /* not an ekf: NaN floats, zero counters, no diverged flag */
    drain();
    while (node.status_page != 0) (void)status_page(1000u);
    struct plumb_can_status_t s = status_page(1000u);
    assert_int_equal(s.diverged, 0);
    while (node.status_page != 12) (void)status_page(1000u);
    s = status_page(1000u);
    assert_int_equal(s.page, 12);
    assert_true(isnan(s.ekf_nis) && s.ekf_steps == 0);
    s = status_page(1000u);
    assert_int_equal(s.page, 13);
    assert_true(isnan(s.ekf_w_hz) && s.ekf_divergences == 0);

    assert_int_equal(cmd(60, PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_EKF).result,
                     PLUMB_RESULT_OK);
    feed_ekf(0, 6000, 1e-5);
    drain();
    plumb_ekf_health h;
    assert_int_equal(plumb_app_ekf_health(&app, &h), 0);
    while (node.status_page != 12) (void)status_page(2000u);
    s = status_page(2000u);
    assert_true(s.ekf_nis == h.nis);
    assert_int_equal(s.ekf_steps, h.steps);
    s = status_page(2000u);
    assert_true(s.ekf_w_hz == (float)((double)h.w / TWO_PI));
    assert_int_equal(s.ekf_divergences, h.divergences);
    while (node.status_page != 0) (void)status_page(2000u); /* 14..19: training, weights */
    s = status_page(2000u);
    assert_int_equal(s.page, 0);
    assert_int_equal(s.estimator, PLUMB_ESTIMATOR_EKF);
    assert_int_equal(s.diverged, 0);

    /* noise a hundred times sigma: the NIS stays far above its limit until
     * the filter declares divergence (waited for, up to 100 periods) */
    uint32_t at = 6000;
    while (plumb_app_ekf_health(&app, &h) == 0 && h.divergences == 0 && at < 56000u) {
        feed_ekf(at, 500, 1e-3);
        at += 500;
    }
    assert_true(h.divergences > 0);
    drain();
    while (node.status_page != 0) (void)status_page(3000u);
    s = status_page(3000u);
    assert_int_equal(s.diverged, 1);
    while (node.status_page != 0) (void)status_page(3000u);
    s = status_page(3000u); /* no new divergence since: cleared */
    assert_int_equal(s.diverged, 0);
    assert_int_equal(plumb_app_ekf_health(&app, &h), 0);
    while (node.status_page != 13) (void)status_page(3000u);
    s = status_page(3000u);
    assert_int_equal(s.ekf_divergences, h.divergences);
}

/* The unstable equilibrium's ekf leaves the linear model's interval (the
 * state grows exponentially) and parks: its ESTIMATE_INFO carries
 * out_of_range exactly on the samples whose estimate has PLUMB_EST_RANGE
 * (a twin app fed the same samples says which), step and diverged as the
 * estimate has them; STATUS page 23 carries range_exits and ekf_parked
 * (0 for another estimator). */
static plumb_app twin;

static float growing_angle(uint32_t i, test_rng *g)
{
    /* alpha_r 1e-3 rad, the unstable mode from 1e-6 rad growing as e^(w t), w = 2 pi 2 Hz */
    const double t = i * 1e-3;
    return (float)(1e-3 + 1e-6 * exp(TWO_PI * 2.0 * t) + 1e-5 * test_gauss(g));
}

static void ekf_range_reaches_the_bus(void **st)
{
    (void)st;
    drain();
    node.status_page = 23;
    struct plumb_can_status_t s = status_page(1000u);
    assert_int_equal(s.page, 23);
    assert_int_equal(s.range_exits, 0);
    assert_int_equal(s.ekf_parked, 0);
    assert_int_equal(cmd(1, PLUMB_OP_SET_PARAM, PLUMB_P_EQUILIBRIUM, 1.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(2, PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_EKF).result,
                     PLUMB_RESULT_OK);
    plumb_app_config tc;
    memset(&tc, 0, sizeof tc);
    plumb_params_to_config(&node.params, 1e-3, 0.0, &tc);
    assert_int_equal(tc.estimator, PLUMB_ESTIMATOR_EKF);
    memset(&twin, 0, sizeof twin);
    assert_int_equal(plumb_app_init(&twin, &tc), PLUMB_OK);
    drain();
    test_rng g = {0x1234567887654321ull};
    unsigned infos = 0, out = 0, first_out = 0;
    for (uint32_t i = 0; i < 1600u; i++) {
        const hal_sample smp = {.angle_rad = growing_angle(i, &g), .seq = i};
        plumb_app_process(&twin, &smp);
        plumb_record r;
        assert_int_equal(plumb_app_pop(&twin, &r), 0);
        hal_linux_sensor_deliver(&smp);
        node.next_status_ms = node.next_heartbeat_ms = 0x7FFFFFFFu;
        plumb_node_poll(&node, 0);
        hal_can_frame f;
        while (hal_linux_can_take(&f)) {
            if (f.id != PLUMB_ID_ESTIMATE_INFO + 3) continue;
            struct plumb_can_estimate_info_t info;
            assert_int_equal(plumb_can_estimate_info_unpack(&info, f.data, f.dlc), 0);
            assert_int_equal(info.seq, (uint16_t)i);
            assert_int_equal(info.estimator, PLUMB_ESTIMATOR_EKF);
            assert_int_equal(info.out_of_range, (r.est.flags & PLUMB_EST_RANGE) ? 1 : 0);
            assert_int_equal(info.step, (r.est.flags & PLUMB_EST_STEP) ? 1 : 0);
            assert_int_equal(info.diverged, (r.est.flags & PLUMB_EST_DIVERGED) ? 1 : 0);
            assert_int_equal(info.valid, (r.est.flags & PLUMB_EST_VALID) ? 1 : 0);
            if (info.out_of_range) {
                assert_false(info.valid);
                if (out++ == 0) first_out = i;
            }
            infos++;
        }
    }
    assert_int_equal(infos, 1600u);
    /* in range for most of a second, then out of it to the end (parked) */
    assert_true(first_out > 500u && out == 1600u - first_out);
    plumb_ekf_health h;
    assert_int_equal(plumb_app_ekf_health(&app, &h), 0);
    assert_int_equal(h.parked, 1);
    assert_true(h.range_exits >= 1u);
    node.status_page = 23;
    s = status_page(2000u);
    assert_int_equal(s.page, 23);
    assert_int_equal(s.range_exits, h.range_exits);
    assert_int_equal(s.ekf_parked, 1);
    /* another estimator: 0 */
    assert_int_equal(cmd(3, PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_LSQ).result,
                     PLUMB_RESULT_OK);
    drain();
    node.status_page = 23;
    s = status_page(3000u);
    assert_int_equal(s.range_exits, 0);
    assert_int_equal(s.ekf_parked, 0);
}

static void write_stored(const char *path, const plumb_params *p)
{
    plumb_test_write_stored(path, p);
}

/* What a refusal must leave as it was. */
typedef struct {
    plumb_app_config cfg;
    plumb_app_slot slot;
    const plumb_app_slot *active;
    plumb_params params;
} node_state;

static node_state *snap(node_state *s)
{
    memcpy(&s->cfg, &app.cfg, sizeof s->cfg);
    memcpy(&s->slot, app.active, sizeof s->slot);
    s->active = app.active;
    memcpy(&s->params, &node.params, sizeof s->params);
    return s;
}

static void same_state(const node_state *a, const node_state *b)
{
    assert_memory_equal(&a->cfg, &b->cfg, sizeof a->cfg);
    assert_memory_equal(&a->slot, &b->slot, sizeof a->slot);
    assert_ptr_equal(a->active, b->active);
    assert_memory_equal(&a->params, &b->params, sizeof a->params);
}

/* A refused command: REJECTED, reason RETUNE (plumb_status
 * PLUMB_ERR_RETUNE negated), the value in force answered, nothing changed. */
static void refused_retune(uint8_t seq, uint8_t op, uint8_t index, float value, float in_force)
{
    static node_state before, after;
    snap(&before);
    const struct plumb_can_response_t r = cmd(seq, op, index, value);
    assert_int_equal(r.result, PLUMB_RESULT_REJECTED);
    assert_int_equal(r.reason, PLUMB_REASON_RETUNE);
    assert_int_equal(r.reason, (uint8_t)-(int)PLUMB_ERR_RETUNE);
    if (op == PLUMB_OP_SET_PARAM) assert_true(r.value == in_force);
    same_state(&before, snap(&after));
}

/* retune follows the companion's w with the stable equilibrium only: asked
 * with the unstable one it is refused (REJECTED, reason RETUNE), in either
 * order, by SET_PARAM and LOAD_CONFIG, and at start; a refusal changes
 * nothing. */
static void retune_needs_the_stable_equilibrium(void **st)
{
    (void)st;
    for (int i = 0; i < 700; i++) { /* a window full: the running state is worth keeping */
        const hal_sample s = {.code = 1000 + (i % 7), .is_code = 1, .seq = (uint32_t)i};
        hal_linux_sensor_deliver(&s);
    }
    drain();
    /* retune first, then the unstable equilibrium */
    assert_int_equal(cmd(1, PLUMB_OP_SET_PARAM, PLUMB_P_RETUNE, 1.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(app.cfg.retune, 1);
    assert_true(app.active->comp & PLUMB_APP_COMP_RETUNE);
    refused_retune(2, PLUMB_OP_SET_PARAM, PLUMB_P_EQUILIBRIUM, 1.0f, 0.0f);
    assert_true(cmd(3, PLUMB_OP_GET_PARAM, PLUMB_P_EQUILIBRIUM, 0.0f).value == 0.0f);
    assert_int_equal(app.cfg.lsq.model.equilibrium, PLUMB_EQ_STABLE);
    /* the unstable equilibrium first, then retune */
    assert_int_equal(cmd(4, PLUMB_OP_SET_PARAM, PLUMB_P_RETUNE, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(5, PLUMB_OP_SET_PARAM, PLUMB_P_EQUILIBRIUM, 1.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(app.cfg.lsq.model.equilibrium, PLUMB_EQ_UNSTABLE);
    for (int i = 0; i < 700; i++) {
        const hal_sample s = {.code = 1000 + (i % 5), .is_code = 1, .seq = (uint32_t)i};
        hal_linux_sensor_deliver(&s);
    }
    drain();
    refused_retune(6, PLUMB_OP_SET_PARAM, PLUMB_P_RETUNE, 1.0f, 0.0f);
    assert_true(cmd(7, PLUMB_OP_GET_PARAM, PLUMB_P_RETUNE, 0.0f).value == 0.0f);
    assert_int_equal(app.cfg.retune, 0);
    /* step_restart, the companion's other use, is not retune: taken */
    assert_int_equal(cmd(8, PLUMB_OP_SET_PARAM, PLUMB_P_STEP_RESTART, 1.0f).result, PLUMB_RESULT_OK);
    /* a stored set with both (saved before 1.6, where retune did nothing
     * with the unstable equilibrium): loads, retune off */
    char path[] = "/tmp/plumb-test-retune-XXXXXX";
    const int fd = mkstemp(path);
    assert_true(fd >= 0);
    close(fd);
    hal_linux_config_path(path);
    plumb_params both = node.params;
    both.v[PLUMB_P_RETUNE] = 1.0;
    both.v[PLUMB_P_WINDOW] = 300.0; /* and another change, applied */
    write_stored(path, &both);
    assert_int_equal(cmd(9, PLUMB_OP_LOAD_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(app.cfg.lsq.window, 300);
    assert_int_equal(app.cfg.retune, 0);
    assert_true(node.params.v[PLUMB_P_RETUNE] == 0.0);
    plumb_params back;
    assert_int_equal(plumb_node_stored_params(&back), 0);
    assert_true(back.v[PLUMB_P_RETUNE] == 0.0 && back.v[PLUMB_P_WINDOW] == 300.0);
    both.v[PLUMB_P_WINDOW] = 400.0;
    /* the same set with the stable equilibrium loads as it is */
    both.v[PLUMB_P_EQUILIBRIUM] = 0.0;
    write_stored(path, &both);
    assert_int_equal(cmd(10, PLUMB_OP_LOAD_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(app.cfg.lsq.window, 400);
    assert_int_equal(app.cfg.retune, 1);
    unlink(path);
    hal_linux_config_path(NULL);
    /* given to the start directly (not from the store): refused */
    both.v[PLUMB_P_EQUILIBRIUM] = 1.0;
    static plumb_app other_app;
    static plumb_node other;
    assert_int_equal(plumb_node_init(&other, &other_app, &both, 1e-3, 0), PLUMB_ERR_RETUNE);
    assert_int_equal(plumb_params_validate(&both, 1e-3), PLUMB_ERR_RETUNE);
    both.v[PLUMB_P_RETUNE] = 0.0;
    assert_int_equal(plumb_params_validate(&both, 1e-3), PLUMB_OK);
    /* a kf (no companion) refuses the pair too: the configuration is one */
    both.v[PLUMB_P_RETUNE] = 1.0;
    both.v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_EKF;
    assert_int_equal(plumb_params_validate(&both, 1e-3), PLUMB_ERR_RETUNE);
    drain();
}

/* The Kalman filter's default memory is 16 periods whatever the window
 * (q = sigma^2 (2/M)^2, M = 16 x 500 samples at 2 Hz and 1 kHz); explicit
 * q_r, q_v still win. */
static void kf_default_memory_is_16_periods(void **st)
{
    (void)st;
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    plumb_app_config c;
    for (int w = 0; w < 2; w++) {
        p.v[PLUMB_P_WINDOW] = w ? 100.0 : 0.0;
        plumb_params_to_config(&p, 1e-3, 0.0, &c);
        const double m = 2.0 / (16.0 * 500.0), q = 1e-10 * m * m;
        for (int i = 0; i < 3; i++) assert_near(c.kf.q[i], q, q * 1e-12);
    }
    assert_int_equal(plumb_params_period(&p, 1e-3), 500);
    p.v[PLUMB_P_Q_R] = 0.0;
    p.v[PLUMB_P_Q_V] = 1e-14;
    plumb_params_to_config(&p, 1e-3, 0.0, &c);
    assert_true(c.kf.q[0] == 0.0 && c.kf.q[1] == 1e-14);
    /* the period's edges: at least 4 samples, no overflow of 16 periods */
    p.v[PLUMB_P_OMEGA_HZ] = 1e-12;
    assert_int_equal(plumb_params_period(&p, 1e-3), UINT32_MAX / 16u);
    p.v[PLUMB_P_OMEGA_HZ] = 400.0;
    assert_int_equal(plumb_params_period(&p, 1e-3), 4);
    assert_int_equal(plumb_params_period(&p, 0.0), 4);
}

static void training_targets_assemble_per_sample(void **st)
{
    (void)st;
    assert_int_equal(cmd(40, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(41, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 0; i < 600; i++) {
        for (uint8_t comp = 0; comp < 3; comp++) {
            const struct plumb_can_training_target_t t = {.component = comp, .seq = (uint16_t)i,
                                                          .value = comp == 0 ? 1e-3f : 0.0f};
            plumb_can_frame in = {.id = PLUMB_ID_TRAINING_TARGET + 3}, out;
            in.dlc = (uint8_t)plumb_can_training_target_pack(in.data, &t, 8);
            assert_int_equal(plumb_node_on_frame(&node, &in, &out), 0);
        }
        const hal_sample s = {.angle_rad = 1e-3f, .seq = i};
        hal_linux_sensor_deliver(&s);
        plumb_node_poll(&node, 0);
        drain();
    }
    /* window 1 period = 500: updates from sample 499 on, until the rule */
    assert_true(app.active->est.adaline.updates >= 1 || app.active->est.adaline.trained);
    plumb_can_frame bad = {.id = PLUMB_ID_TRAINING_TARGET + 3, .dlc = 8, .data = {9}}, out;
    const uint32_t before = node.cnt.rx_ignored;
    plumb_node_on_frame(&node, &bad, &out);
    assert_int_equal(node.cnt.rx_ignored, before + 1);
}

/* A redesign is answered when its job is done, in many bounded main-loop
 * passes; meanwhile the running estimator keeps taking samples (SENSOR_SAMPLE
 * routed by the node), another redesign is refused, a GET is answered. */
static void redesign_is_deferred_and_bounded(void **st)
{
    (void)st;
    node.design_budget = 4;
    const struct plumb_can_command_t c = {.cmd_seq = 50, .opcode = PLUMB_OP_SET_PARAM,
                                          .index = PLUMB_P_WINDOW, .value = 480.0f};
    plumb_can_frame in = {.id = PLUMB_ID_COMMAND + 3}, out;
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    drain();
    assert_int_equal(plumb_node_on_frame(&node, &in, &out), 0);
    assert_true(plumb_node_busy(&node));
    assert_int_equal(cmd(51, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 300.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(52, PLUMB_OP_GET_PARAM, PLUMB_P_WINDOW, 0.0f).result, PLUMB_RESULT_OK);
    const uint32_t before = app.cnt.processed;
    unsigned passes = 0;
    struct plumb_can_response_t r = {0};
    for (int got = 0; !got;) {
        assert_true(++passes < 100000u);
        plumb_can_frame sample = {.id = PLUMB_ID_SENSOR_SAMPLE + 3};
        const struct plumb_can_sensor_sample_t ss = {.seq = (uint16_t)passes, .code = 1000};
        sample.dlc = (uint8_t)plumb_can_sensor_sample_pack(sample.data, &ss, 8);
        assert_int_equal(plumb_node_on_frame(&node, &sample, &out), 0);
        assert_int_equal(app.cfg.lsq.window, 500); /* the old design runs meanwhile */
        plumb_node_poll(&node, 0);
        hal_can_frame f;
        while (hal_linux_can_take(&f))
            if (f.id == PLUMB_ID_RESPONSE + 3) {
                assert_int_equal(plumb_can_response_unpack(&r, f.data, f.dlc), 0);
                got = 1;
            }
    }
    assert_int_equal(r.cmd_seq, 50);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 480.0f);
    assert_int_equal(app.cfg.lsq.window, 480);
    assert_true(passes > 2u * 480u / 4u); /* 2K basis evaluations, 4 per pass */
    assert_int_equal(app.cnt.processed - before, passes);
}

/* A refused reconfiguration (SET_PARAM, LOAD_CONFIG) leaves the running
 * estimator byte-identical (regression: checks after the rebuild). */
static void refused_set_param_changes_nothing(void **st)
{
    (void)st;
    for (uint32_t i = 0; i < 700; i++) {
        const hal_sample s = {.code = 1000, .is_code = 1, .seq = i};
        hal_linux_sensor_deliver(&s);
    }
    drain();
    static plumb_app_slot before;
    memcpy(&before, app.active, sizeof before);
    const plumb_params p0 = node.params;
    assert_int_equal(cmd(60, PLUMB_OP_SET_PARAM, PLUMB_P_OMEGA_HZ, 0.01f).result, PLUMB_RESULT_OK);
    memcpy(&before, app.active, sizeof before);
    assert_int_equal(cmd(61, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 4.0f).result, PLUMB_RESULT_REJECTED);
    assert_memory_equal(app.active, &before, sizeof before);
    assert_true(node.params.v[PLUMB_P_WINDOW] == p0.v[PLUMB_P_WINDOW]);
    assert_int_equal(cmd(62, PLUMB_OP_SET_PARAM, PLUMB_P_SIGMA, INFINITY).result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_memory_equal(app.active, &before, sizeof before);
}

/* A refusal says why (protocol 1.5): RESPONSE byte 3 carries the reason,
 * the plumb_status of the check that refused negated or the node's own
 * (the DBC's RESPONSE reason); an OK answer echoes the index there. */
static struct plumb_can_response_t raw_reason(uint8_t seq, uint8_t op, uint8_t index, float value,
                                              uint8_t *byte3)
{
    const struct plumb_can_response_t r = cmd(seq, op, index, value);
    uint8_t data[8];
    assert_int_equal(plumb_can_response_pack(data, &r, sizeof data), 8);
    *byte3 = data[3];
    return r;
}

static void refusals_carry_their_reason(void **st)
{
    (void)st;
    uint8_t b3 = 0xEEu;
    /* OK: the index echoed */
    struct plumb_can_response_t r = raw_reason(1, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 250.0f, &b3);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_int_equal(b3, PLUMB_P_WINDOW);
    /* the whole configuration: w dt >= pi at 1 kHz (answered at once) */
    r = raw_reason(2, PLUMB_OP_SET_PARAM, PLUMB_P_OMEGA_HZ, 600.0f, &b3);
    assert_int_equal(r.result, PLUMB_RESULT_REJECTED);
    assert_int_equal(r.reason, PLUMB_REASON_NYQUIST);
    assert_int_equal(b3, (uint8_t)-(int)PLUMB_ERR_NYQUIST);
    assert_true(r.value == 2.0f); /* the value in force, as before */
    /* the design's own check, in the deferred answer: a 4-sample window
     * cannot separate a 0.01 Hz oscillation */
    assert_int_equal(cmd(3, PLUMB_OP_SET_PARAM, PLUMB_P_OMEGA_HZ, 0.01f).result, PLUMB_RESULT_OK);
    r = raw_reason(4, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 4.0f, &b3);
    assert_int_equal(r.result, PLUMB_RESULT_REJECTED);
    assert_int_equal(r.reason, PLUMB_REASON_SINGULAR);
    assert_int_equal(b3, (uint8_t)-(int)PLUMB_ERR_SINGULAR);
    assert_true(r.value == 250.0f);
    /* the cost model (a board's CPU clock) */
    node.cpu_hz = 16000000u;
    r = cmd(5, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 4000.0f);
    assert_int_equal(r.result, PLUMB_RESULT_REJECTED);
    assert_int_equal(r.reason, PLUMB_REASON_COST);
    node.cpu_hz = 0;
    /* out of range: the result says it all */
    r = cmd(6, PLUMB_OP_SET_PARAM, PLUMB_P_MU, 2.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_int_equal(r.reason, PLUMB_REASON_NONE);
    /* the node's own reasons */
    r = cmd(7, PLUMB_OP_TRAIN_START, 0, 0.0f); /* lsq runs */
    assert_int_equal(r.result, PLUMB_RESULT_REJECTED);
    assert_int_equal(r.reason, PLUMB_REASON_NOT_ADALINE);
    r = cmd(8, PLUMB_OP_LOAD_CONFIG, 0, 0.0f); /* nothing saved */
    assert_int_equal(r.result, PLUMB_RESULT_STORAGE_ERROR);
    assert_int_equal(r.reason, PLUMB_REASON_NO_CONFIG);
    /* a second job while one runs */
    const struct plumb_can_command_t c = {.cmd_seq = 9, .opcode = PLUMB_OP_SET_PARAM,
                                          .index = PLUMB_P_WINDOW, .value = 480.0f};
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_COMMAND, 3)}, out;
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    assert_int_equal(plumb_node_on_frame(&node, &in, &out), 0); /* deferred */
    r = cmd(10, PLUMB_OP_SET_PARAM, PLUMB_P_XI, 0.1f);
    assert_int_equal(r.result, PLUMB_RESULT_REJECTED);
    assert_int_equal(r.reason, PLUMB_REASON_JOB_RUNNING);
    while (plumb_node_busy(&node)) { plumb_node_poll(&node, 0); }
}

/* With a CPU clock set (the board), a configuration whose sample ISR would
 * not fit in half the sample period is refused before anything changes. */
static void too_costly_is_refused(void **st)
{
    (void)st;
    node.cpu_hz = 16000000u; /* the board on its 16 MHz HSI */
    const uint32_t k = app.cfg.lsq.window;
    const int fits16 = plumb_cost_fits(PLUMB_COST_ADALINE_Q31, 4000, 1, 16000000u, 1000u);
    assert_false(fits16); /* K = 4000 training at 16 MHz, 1 kHz: far beyond */
    assert_int_equal(cmd(70, PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_ADALINE_Q31).result,
                     plumb_cost_fits(PLUMB_COST_ADALINE_Q31, k, 1, 16000000u, 1000u) ? PLUMB_RESULT_OK
                                                                                   : PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(71, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 4000.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(app.cfg.lsq.window, k);
    node.cpu_hz = 168000000u;
    assert_int_equal(cmd(72, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 64.0f).result, PLUMB_RESULT_OK);
    node.cpu_hz = 0;
}

/* ---- calibration: training modes, weights save / load, boot load -------- */

/* One sample with its training target: `comps` 3 (all three components,
 * mode 0) or 1 (alpha_r alone, mode 1), then the sample (lock-step). */
static void train_sample(uint32_t i, int comps)
{
    const double t = i * 1e-3, ar = 1e-3;
    const float tv[3] = {(float)ar, 0.0f, 0.0f};
    for (int comp = 0; comp < comps; comp++) {
        const struct plumb_can_training_target_t tt = {.component = (uint8_t)comp,
                                                       .seq = (uint16_t)i, .value = tv[comp]};
        plumb_can_frame in = {.id = PLUMB_ID_TRAINING_TARGET + 3}, out;
        in.dlc = (uint8_t)plumb_can_training_target_pack(in.data, &tt, 8);
        assert_int_equal(plumb_node_on_frame(&node, &in, &out), 0);
    }
    /* the instrument at 2.1 Hz against the 2 Hz model: training has work */
    const hal_sample s = {.angle_rad = (float)(ar + 2e-4 * sin(TWO_PI * 2.1 * t)), .seq = i};
    hal_linux_sensor_deliver(&s);
    node.next_status_ms = node.next_heartbeat_ms = 0x7FFFFFFFu;
    plumb_node_poll(&node, 0);
    drain();
}

static const float *adaline_w(void) { return app.active->est.adaline.w; }

static int have_tmp_weights;
static char wpath[64];

static void use_weights_file(void)
{
    snprintf(wpath, sizeof wpath, "/tmp/plumb-test-weights-%ld.bin", (long)getpid());
    unlink(wpath);
    hal_linux_weights_path(wpath);
    have_tmp_weights = 1;
}

static void drop_weights_file(void)
{
    if (have_tmp_weights) unlink(wpath);
    hal_linux_weights_path(NULL);
    have_tmp_weights = 0;
}

/* The weights STATUS pages 18, 19 (and 14..17: training), decoded. */
static void weights_status(uint8_t *state, uint32_t *version, uint32_t *crc)
{
    drain();
    while (node.status_page != 18) (void)status_page(1000u);
    struct plumb_can_status_t s = status_page(1000u);
    assert_int_equal(s.page, 18);
    *state = s.weights_state;
    *version = s.weights_version;
    s = status_page(1000u);
    assert_int_equal(s.page, 19);
    *crc = s.weights_crc;
}

/* The image in the weights file: its length, its header in *m. */
static uint32_t file_image(plumb_weights_meta *m, float *w)
{
    static uint8_t img[PLUMB_WEIGHTS_MAX_BYTES + 1];
    FILE *f = fopen(wpath, "rb");
    assert_non_null(f);
    const size_t n = fread(img, 1, sizeof img, f);
    fclose(f);
    assert_int_equal(plumb_weights_decode(img, (uint32_t)n, NULL, m, w, 3u * PLUMB_MAX_WINDOW),
                     PLUMB_WEIGHTS_OK);
    return (uint32_t)n;
}

/* TRAIN_START's value is the mode (0 bus, 1 ekf teacher, else
 * OUT_OF_RANGE); TRAIN_STOP and TRAIN_ABORT; refusals change nothing. */
static void train_modes_stop_and_abort(void **st)
{
    (void)st;
    /* lsq: every training command refused */
    assert_int_equal(cmd(80, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(81, PLUMB_OP_TRAIN_START, 0, 1.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(82, PLUMB_OP_TRAIN_START, 0, 2.0f).result, PLUMB_RESULT_OUT_OF_RANGE);
    assert_int_equal(cmd(83, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(84, PLUMB_OP_TRAIN_ABORT, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(85, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    /* an ADALINE never started: abort has nothing to go back to */
    static float w0[3u * PLUMB_MAX_WINDOW];
    const uint32_t k = app.cfg.adaline.window;
    memcpy(w0, adaline_w(), 3u * k * sizeof(float));
    assert_int_equal(cmd(86, PLUMB_OP_TRAIN_ABORT, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    /* another mode: refused, nothing changed */
    const float bad[] = {2.0f, -1.0f, 0.5f, NAN, INFINITY, 255.0f};
    for (unsigned i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        assert_int_equal(cmd(87, PLUMB_OP_TRAIN_START, 0, bad[i]).result, PLUMB_RESULT_OUT_OF_RANGE);
        assert_false(plumb_app_training(&app));
    }
    uint8_t ws;
    uint32_t wv, wc;
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_NONE);
    assert_int_equal(wv, 0);
    assert_int_equal(wc, 0);
    /* mode 1 (the ekf teacher): alpha_r alone is a target */
    assert_int_equal(cmd(88, PLUMB_OP_TRAIN_START, 0, 1.0f).result, PLUMB_RESULT_OK);
    assert_true(plumb_app_training(&app));
    const uint32_t used0 = app.cnt.targets_used, miss0 = app.cnt.teacher_missing;
    for (uint32_t i = 0; i < 50; i++) train_sample(i, 1);
    /* every target taken; the teacher is not valid yet (its first period):
     * counted, not trained on */
    assert_int_equal(app.cnt.targets_used - used0, 50);
    assert_int_equal(app.cnt.teacher_missing - miss0, 50);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    assert_int_equal(wv, 0); /* trained from the least-squares design */
    /* training progress pages */
    while (node.status_page != 14) (void)status_page(1000u);
    plumb_app_train_progress tp;
    assert_int_equal(plumb_app_train_progress_get(&app, &tp), 0);
    struct plumb_can_status_t s = status_page(1000u);
    assert_int_equal(s.train_updates, tp.updates);
    assert_int_equal(s.train_within, tp.within);
    s = status_page(1000u);
    assert_int_equal(s.page, 15);
    assert_int_equal(s.train_no_teacher, tp.teacher_missing);
    assert_true(s.train_no_teacher > 0);
    s = status_page(1000u);
    assert_int_equal(s.train_state, PLUMB_APP_TRAIN_RUNNING);
    /* mode 0 again (a restart), all three components */
    assert_int_equal(cmd(89, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 50; i < 700; i++) train_sample(i, 3);
    assert_true(app.active->est.adaline.updates > 0);
    assert_true(memcmp(w0, adaline_w(), 3u * k * sizeof(float)) != 0);
    /* abort: the weights from before the (last) start, frozen */
    assert_int_equal(cmd(90, PLUMB_OP_TRAIN_ABORT, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_false(plumb_app_training(&app));
    assert_memory_equal(w0, adaline_w(), 3u * k * sizeof(float));
    assert_int_equal(plumb_app_train_progress_get(&app, &tp), 0);
    assert_int_equal(tp.state, PLUMB_APP_TRAIN_ABORTED);
    weights_status(&ws, &wv, &wc);
    /* what was known at that start: a restart of training, "trained" */
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    /* stop keeps the trained weights */
    assert_int_equal(cmd(91, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 700; i < 800; i++) train_sample(i, 3);
    assert_int_equal(cmd(92, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_false(plumb_app_training(&app));
    assert_true(memcmp(w0, adaline_w(), 3u * k * sizeof(float)) != 0);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    /* not an ADALINE any more: no weights reported, progress pages empty */
    assert_int_equal(cmd(93, PLUMB_OP_SELECT_ESTIMATOR, 0, 1.0f).result, PLUMB_RESULT_OK);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_NONE);
    while (node.status_page != 14) (void)status_page(1000u);
    s = status_page(1000u);
    assert_int_equal(s.train_updates, 0);
    s = status_page(1000u);
    assert_true(isnan(s.train_err_r));
    /* a fresh ADALINE: start, train, abort: the least-squares weights, state none */
    assert_int_equal(cmd(94, PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 400.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(95, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    memcpy(w0, adaline_w(), 3u * 400u * sizeof(float));
    assert_int_equal(cmd(96, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 0; i < 600; i++) train_sample(i, 3);
    assert_true(memcmp(w0, adaline_w(), 3u * 400u * sizeof(float)) != 0);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    assert_int_equal(cmd(97, PLUMB_OP_TRAIN_ABORT, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_memory_equal(w0, adaline_w(), 3u * 400u * sizeof(float));
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_NONE);
}

/* SAVE_WEIGHTS (a job; version + 1 every save) and LOAD_WEIGHTS, and their
 * refusals, each of which changes nothing. */
static void save_and_load_weights(void **st)
{
    (void)st;
    static float w_saved[3u * PLUMB_MAX_WINDOW], w_file[3u * PLUMB_MAX_WINDOW];
    /* lsq: refused */
    assert_int_equal(cmd(100, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(101, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(102, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    const uint32_t k = app.cfg.adaline.window;
    /* no weights store (no --weights): STORAGE_ERROR */
    assert_int_equal(cmd(103, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    assert_int_equal(cmd(104, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    use_weights_file();
    /* nothing stored yet */
    assert_int_equal(cmd(105, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    /* train; refused while training */
    assert_int_equal(cmd(106, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 0; i < 700; i++) train_sample(i, 3);
    assert_int_equal(cmd(107, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(cmd(108, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_int_equal(access(wpath, F_OK), -1);
    assert_int_equal(cmd(109, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_OK);
    /* save: answered when written; the value is the version */
    struct plumb_can_response_t r = cmd(110, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 1.0f);
    assert_true(last_polls >= 1u); /* deferred: a job */
    memcpy(w_saved, adaline_w(), 3u * k * sizeof(float));
    plumb_weights_meta m;
    assert_int_equal(file_image(&m, w_file), plumb_weights_size(k));
    assert_int_equal(m.version, 1);
    assert_int_equal(m.variant, PLUMB_WEIGHTS_F32);
    assert_int_equal(m.cfg.window, k);
    assert_memory_equal(w_file, w_saved, 3u * k * sizeof(float));
    uint8_t ws;
    uint32_t wv, wc;
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_SAVED);
    assert_int_equal(wv, 1);
    assert_int_equal(wc, m.crc);
    r = cmd(111, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 2.0f);
    assert_int_equal(file_image(&m, w_file), plumb_weights_size(k));
    assert_int_equal(m.version, 2);
    const uint32_t crc2 = m.crc;
    /* regression: an abort after the save went back past the saved weights
     * while STATUS still reported them saved: refused, nothing changes */
    assert_int_equal(cmd(145, PLUMB_OP_TRAIN_ABORT, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_memory_equal(w_saved, adaline_w(), 3u * k * sizeof(float));
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_SAVED);
    /* train on: the running weights differ from the stored ones; load them back */
    assert_int_equal(cmd(112, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 700; i < 800; i++) train_sample(i, 3);
    assert_int_equal(cmd(113, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_true(memcmp(w_saved, adaline_w(), 3u * k * sizeof(float)) != 0);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    assert_int_equal(wv, 2); /* trained from version 2 */
    r = cmd(114, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 2.0f);
    assert_memory_equal(w_saved, adaline_w(), 3u * k * sizeof(float));
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_LOADED);
    assert_int_equal(wv, 2);
    assert_int_equal(wc, crc2);
    /* refusals change nothing: a corrupted image ... */
    static float w_before[3u * PLUMB_MAX_WINDOW];
    assert_int_equal(cmd(115, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 800; i < 850; i++) train_sample(i, 3);
    assert_int_equal(cmd(116, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_OK);
    memcpy(w_before, adaline_w(), 3u * k * sizeof(float));
    FILE *f = fopen(wpath, "r+b");
    assert_non_null(f);
    fseek(f, 300, SEEK_SET);
    fputc(0x5A, f);
    fclose(f);
    assert_int_equal(cmd(117, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    assert_memory_equal(w_before, adaline_w(), 3u * k * sizeof(float));
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    /* ... an image of another design (window 300) ... */
    {
        plumb_weights_meta o = m;
        o.cfg.window = 300;
        o.version = 9;
        static uint8_t img[PLUMB_WEIGHTS_MAX_BYTES];
        uint32_t len;
        assert_int_equal(plumb_weights_encode(&o, w_saved, img, sizeof img, &len), PLUMB_WEIGHTS_OK);
        f = fopen(wpath, "wb");
        assert_non_null(f);
        assert_int_equal(fwrite(img, 1, len, f), len);
        fclose(f);
    }
    assert_int_equal(cmd(118, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    assert_memory_equal(w_before, adaline_w(), 3u * k * sizeof(float));
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    /* ... a write that fails (its directory gone): STORAGE_ERROR, the state kept */
    hal_linux_weights_path("/nonexistent-plumb-dir/w.bin");
    assert_int_equal(cmd(119, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_TRAINED);
    assert_int_equal(wv, 2);
    /* ... and another job under way (a redesign): refused */
    hal_linux_weights_path(wpath);
    node.design_budget = 1;
    const struct plumb_can_command_t c = {.cmd_seq = 120, .opcode = PLUMB_OP_SET_PARAM,
                                          .index = PLUMB_P_WINDOW, .value = 480.0f};
    plumb_can_frame in = {.id = PLUMB_ID_COMMAND + 3}, out;
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    assert_int_equal(plumb_node_on_frame(&node, &in, &out), 0);
    assert_int_equal(cmd(121, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_STORAGE_ERROR);
    assert_int_equal(cmd(122, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    while (plumb_node_busy(&node)) plumb_node_poll(&node, 0);
    drain();
    node.design_budget = PLUMB_NODE_DESIGN_BUDGET;
    /* the version goes on from the newest stored one the node took (2: the
     * refused LOAD_WEIGHTS changed nothing, its counter neither) */
    assert_int_equal(app.cfg.adaline.window, 480);
    r = cmd(123, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 3.0f);
    drop_weights_file();
}

/* At start: the stored image is loaded into an ADALINE of its design;
 * another design (mismatch), a damaged image (corrupt) or none leave the
 * least-squares start, reported in STATUS. */
static void boot_load_match_mismatch_corrupt(void **st)
{
    (void)st;
    static float w_saved[3u * PLUMB_MAX_WINDOW], w_lsq[3u * PLUMB_MAX_WINDOW];
    use_weights_file();
    assert_int_equal(cmd(130, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    const uint32_t k = app.cfg.adaline.window;
    memcpy(w_lsq, adaline_w(), 3u * k * sizeof(float));
    assert_int_equal(cmd(131, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    for (uint32_t i = 0; i < 700; i++) train_sample(i, 3);
    assert_int_equal(cmd(132, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(133, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_OK);
    memcpy(w_saved, adaline_w(), 3u * k * sizeof(float));
    plumb_weights_meta m;
    static float w_file[3u * PLUMB_MAX_WINDOW];
    (void)file_image(&m, w_file);

    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    p.v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_ADALINE;
    /* the same design: loaded */
    drain();
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK); /* a start closes it */
    assert_int_equal(node.weights.boot_result, PLUMB_WEIGHTS_OK);
    assert_memory_equal(w_saved, adaline_w(), 3u * k * sizeof(float));
    uint8_t ws;
    uint32_t wv, wc;
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_LOADED);
    assert_int_equal(wv, 1);
    assert_int_equal(wc, m.crc);
    /* the next save is version 2 */
    struct plumb_can_response_t r = cmd(134, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 2.0f);
    (void)file_image(&m, w_file);
    assert_int_equal(m.version, 2);
    /* another design (window 400): mismatch, the least-squares start */
    p.v[PLUMB_P_WINDOW] = 400.0;
    drain();
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    assert_int_equal(node.weights.boot_result, PLUMB_WEIGHTS_E_DESIGN);
    static plumb_adaline_f32 fresh;
    assert_int_equal(plumb_adaline_f32_init(&fresh, &app.cfg.adaline), PLUMB_OK);
    assert_memory_equal(fresh.w, adaline_w(), 3u * 400u * sizeof(float));
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_MISMATCH);
    assert_int_equal(wv, 2);
    assert_int_equal(wc, m.crc);
    assert_int_equal(cmd(135, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_REJECTED);
    /* adaline-q31 with the float image: mismatch too */
    p.v[PLUMB_P_WINDOW] = 0.0;
    p.v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_ADALINE_Q31;
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_int_equal(node.weights.boot_result, PLUMB_WEIGHTS_E_DESIGN);
    /* not an ADALINE: nothing loaded, the stored version still counts */
    p.v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_LSQ;
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    assert_int_equal(node.weights.boot_result, PLUMB_NODE_BOOT_NOT_ADALINE);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_NONE);
    assert_int_equal(cmd(136, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    r = cmd(137, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f); /* on demand */
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == 2.0f);
    r = cmd(138, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f);
    assert_true(r.result == PLUMB_RESULT_OK && r.value == 3.0f);
    /* damaged: corrupt, the least-squares start */
    FILE *f = fopen(wpath, "r+b");
    assert_non_null(f);
    fseek(f, 150, SEEK_SET);
    fputc(0xA5, f);
    fclose(f);
    p.v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_ADALINE;
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    assert_int_equal(node.weights.boot_result, PLUMB_WEIGHTS_E_CRC);
    assert_memory_equal(w_lsq, adaline_w(), 3u * k * sizeof(float));
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_CORRUPT);
    assert_int_equal(wv, 0);
    assert_int_equal(wc, 0);
    r = cmd(139, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f); /* a save repairs it */
    assert_true(r.result == PLUMB_RESULT_OK && r.value == 1.0f);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_SAVED);
    /* nothing stored */
    unlink(wpath);
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_int_equal(node.weights.boot_result, PLUMB_NODE_BOOT_NONE);
    weights_status(&ws, &wv, &wc);
    assert_int_equal(ws, PLUMB_WSTATE_NONE);
    drop_weights_file();
}


/* ---- the maintenance mode (issue 11, docs/security.md) ------------------- */

#define SIM_KEY 0x2EB41FB5DFull /* the key of the simulator's fixed ID (hal.h) */

/* A command frame answered at once (a refusal, an open command): its RESPONSE. */
static struct plumb_can_response_t cmd_now(uint8_t seq, uint8_t op, uint8_t index, float value)
{
    const struct plumb_can_command_t c = {.cmd_seq = seq, .opcode = op, .index = index, .value = value};
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_COMMAND, 3)}, out;
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    assert_int_equal(plumb_node_on_frame(&node, &in, &out), 1);
    struct plumb_can_response_t r;
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_int_equal(r.cmd_seq, seq);
    assert_int_equal(r.opcode, op);
    return r;
}

static struct plumb_can_response_t unlock_with(uint8_t seq, uint64_t key)
{
    plumb_can_frame in = plumb_test_unlock_frame(&node, seq, key), out;
    assert_int_equal(plumb_node_on_frame(&node, &in, &out), 1);
    struct plumb_can_response_t r;
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_int_equal(r.cmd_seq, seq);
    assert_int_equal(r.opcode, PLUMB_OP_UNLOCK);
    return r;
}

/* A main-loop pass at `now` (no STATUS, no heartbeat due). */
static void tick(uint32_t now)
{
    node.next_status_ms = node.next_heartbeat_ms = now + 0x40000000u;
    plumb_node_poll(&node, now);
    drain();
}

/* STATUS page `want`, decoded (pages sent in turn until it comes). */
static struct plumb_can_status_t status_of(uint8_t want, uint32_t now)
{
    drain();
    while (node.status_page != want) (void)status_page(now);
    return status_page(now);
}

/* The key is the documented function of the device ID: the simulator's
 * (cross-checked by tools/tests/test_cmd.py against plumb-cmd's), every bit
 * of the ID and the salt matter, 40 bits; the node derives its own at init. */
static void key_is_derived_from_the_device_id(void **st)
{
    (void)st;
    uint32_t uid[3];
    hal_device_uid(uid);
    assert_true(uid[0] == 0x4D554C50u && uid[1] == 0x49532D42u && uid[2] == 0x0000004Du);
    assert_true(plumb_node_key_from_uid(uid, "") == SIM_KEY);
    assert_true(plumb_node_key_from_uid(uid, NULL) == SIM_KEY);
    assert_true(node.sec.key == SIM_KEY);
    assert_true(plumb_node_key_from_uid(uid, "site") == 0xD8F414DA67ull);
    const uint32_t zero[3] = {0, 0, 0};
    assert_true(plumb_node_key_from_uid(zero, "") == 0x8DDA73A070ull);
    for (int w = 0; w < 3; w++)
        for (int b = 0; b < 32; b++) {
            uint32_t u[3] = {uid[0], uid[1], uid[2]};
            u[w] ^= 1u << b;
            const uint64_t k = plumb_node_key_from_uid(u, "");
            assert_true(k != SIM_KEY && k <= PLUMB_KEY_MASK);
        }
    /* the simulator's --key: replaces it, closes the mode */
    assert_true(plumb_node_unlocked(&node));
    plumb_node_set_key(&node, 0x123456789Aull);
    assert_false(plumb_node_unlocked(&node));
    assert_int_equal(unlock_with(1, SIM_KEY).result, PLUMB_RESULT_BAD_KEY);
    assert_int_equal(unlock_with(2, 0x123456789Aull).result, PLUMB_RESULT_OK);
    /* only the 40 key bits count: byte 3 of the frame is not part of it */
    plumb_can_frame in = plumb_test_unlock_frame(&node, 3, 0x123456789Aull), out;
    in.data[3] = 0xFF;
    assert_int_equal(plumb_node_on_frame(&node, &in, &out), 1);
    assert_int_equal(out.data[2], PLUMB_RESULT_OK);
}

/* Locked (as every start leaves the node), each privileged command is
 * refused LOCKED at once and changes nothing: configuration, estimator
 * state, training, storage; the same commands then succeed unlocked. The
 * open ones (PING, GET_PARAM, GET_VERSION, LOCK) answer as always. */
static void locked_refusals_change_nothing(void **st)
{
    (void)st;
    assert_false(plumb_node_unlocked(&node));
    char cpath[] = "/tmp/plumb-test-lock-cfg-XXXXXX";
    const int fd = mkstemp(cpath);
    assert_true(fd >= 0);
    close(fd);
    unlink(cpath); /* none yet: a save would create it */
    hal_linux_config_path(cpath);
    use_weights_file();
    for (uint32_t i = 0; i < 700; i++) {
        const hal_sample s = {.code = 1000 + (int32_t)(i % 7u), .is_code = 1, .seq = i};
        hal_linux_sensor_deliver(&s);
    }
    drain();
    static plumb_app_slot before;
    memcpy(&before, app.active, sizeof before);
    const plumb_app_config cfg0 = app.cfg;
    const plumb_params p0 = node.params;
    const plumb_node_weights w0 = node.weights;
    struct {
        uint8_t op, index;
        float value;
    } const priv[] = {{PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f},
                      {PLUMB_OP_RESET, 0, 0.0f},
                      {PLUMB_OP_TRAIN_START, 0, 0.0f},
                      {PLUMB_OP_TRAIN_STOP, 0, 0.0f},
                      {PLUMB_OP_TRAIN_ABORT, 0, 0.0f},
                      {PLUMB_OP_SET_PARAM, PLUMB_P_WINDOW, 300.0f},
                      {PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 2.0f},
                      {PLUMB_OP_SET_PARAM, PLUMB_P_COUNT, 1.0f},
                      {PLUMB_OP_SAVE_CONFIG, 0, 0.0f},
                      {PLUMB_OP_LOAD_CONFIG, 0, 0.0f},
                      {PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f},
                      {PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f}};
    const unsigned n_priv = sizeof priv / sizeof priv[0];
    for (unsigned i = 0; i < n_priv; i++) {
        const struct plumb_can_response_t r =
            cmd_now((uint8_t)(150 + i), priv[i].op, priv[i].index, priv[i].value);
        assert_int_equal(r.result, PLUMB_RESULT_LOCKED);
        if (priv[i].op == PLUMB_OP_SET_PARAM && priv[i].index < PLUMB_P_COUNT)
            assert_true(r.value == (float)p0.v[priv[i].index]); /* the value in force */
        assert_false(plumb_node_busy(&node));                  /* no job started */
    }
    assert_memory_equal(app.active, &before, sizeof before);
    assert_memory_equal(&app.cfg, &cfg0, sizeof cfg0);
    assert_memory_equal(&node.params, &p0, sizeof p0);
    assert_memory_equal(&node.weights, &w0, sizeof w0);
    assert_false(plumb_app_training(&app));
    assert_int_equal(access(cpath, F_OK), -1); /* nothing written */
    assert_int_equal(access(wpath, F_OK), -1);
    /* nothing went out either: no deferred answer, no FW_VERSION */
    hal_can_frame f;
    assert_int_equal(hal_linux_can_take(&f), 0);
    /* the open commands */
    assert_true(cmd_now(170, PLUMB_OP_PING, 0, 7.5f).value == 7.5f);
    assert_true(cmd_now(171, PLUMB_OP_GET_PARAM, PLUMB_P_WINDOW, 0.0f).value ==
                (float)p0.v[PLUMB_P_WINDOW]);
    assert_int_equal(cmd_now(172, PLUMB_OP_GET_VERSION, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd_now(173, PLUMB_OP_LOCK, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd_now(174, 99, 0, 0.0f).result, PLUMB_RESULT_UNKNOWN_OPCODE);
    /* counted: STATUS page 20, page 0's flag */
    struct plumb_can_status_t s = status_of(20, 1000u);
    assert_int_equal(s.page, 20);
    assert_int_equal(s.unlock_state, PLUMB_UNLOCK_STATE_LOCKED);
    assert_int_equal(s.locked_refusals, n_priv);
    assert_int_equal(s.unlocks, 0);
    assert_int_equal(s.key_failures, 0);
    s = status_of(0, 1000u);
    assert_int_equal(s.unlocked, 0);
    /* the same commands with the mode open: they were refused for the lock alone */
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    s = status_of(0, 1000u);
    assert_int_equal(s.unlocked, 1);
    assert_int_equal(cmd(180, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 2.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(181, PLUMB_OP_SAVE_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(access(cpath, F_OK), 0);
    assert_int_equal(cmd(182, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(183, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(184, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(185, PLUMB_OP_SAVE_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(186, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(187, PLUMB_OP_LOAD_CONFIG, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(188, PLUMB_OP_RESET, 0, 0.0f).result, PLUMB_RESULT_OK);
    s = status_of(20, 1000u);
    assert_int_equal(s.unlock_state, PLUMB_UNLOCK_STATE_OPEN);
    assert_int_equal(s.unlocks, 1);
    assert_int_equal(s.locked_refusals, n_priv);
    /* LOCK closes it at once */
    assert_int_equal(cmd_now(189, PLUMB_OP_LOCK, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_false(plumb_node_unlocked(&node));
    assert_int_equal(cmd_now(190, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 3.0f).result,
                     PLUMB_RESULT_LOCKED);
    assert_true(node.params.v[PLUMB_P_SCALE] == 2.0);
    unlink(cpath);
    hal_linux_config_path(NULL);
    drop_weights_file();
}

/* Training started unlocked goes on after LOCK: its TRAINING_TARGET frames
 * are taken while it runs (docs/security.md); stopping it needs the mode. */
static void training_runs_on_after_lock(void **st)
{
    (void)st;
    assert_int_equal(cmd(200, PLUMB_OP_SELECT_ESTIMATOR, 0, 2.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd(201, PLUMB_OP_TRAIN_START, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd_now(202, PLUMB_OP_LOCK, 0, 0.0f).result, PLUMB_RESULT_OK);
    const uint32_t used0 = app.cnt.targets_used;
    for (uint32_t i = 0; i < 20; i++) train_sample(i, 3);
    assert_int_equal(app.cnt.targets_used - used0, 20);
    assert_int_equal(cmd_now(203, PLUMB_OP_TRAIN_STOP, 0, 0.0f).result, PLUMB_RESULT_LOCKED);
    assert_true(plumb_app_training(&app));
}

/* UNLOCK and LOCK; the mode closes PLUMB_UNLOCK_TIMEOUT_MS of main-loop
 * time after UNLOCK or the last privileged command (the open commands do
 * not renew it); a wrong key does not close an open mode. */
static void unlock_lock_and_timeout(void **st)
{
    (void)st;
    tick(1000u);
    struct plumb_can_response_t r = unlock_with(1, SIM_KEY ^ 1u);
    assert_int_equal(r.result, PLUMB_RESULT_BAD_KEY);
    assert_true(r.value == 0.0f);
    assert_false(plumb_node_unlocked(&node));
    r = unlock_with(2, SIM_KEY);
    assert_int_equal(r.result, PLUMB_RESULT_OK);
    assert_true(r.value == (float)(PLUMB_UNLOCK_TIMEOUT_MS / 1000u));
    assert_true(plumb_node_unlocked(&node));
    assert_int_equal(cmd_now(3, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 2.0f).result, PLUMB_RESULT_OK);
    /* still open just before the timeout (1000 + 60000) */
    tick(1000u + PLUMB_UNLOCK_TIMEOUT_MS - 1u);
    assert_true(plumb_node_unlocked(&node));
    /* a wrong key meanwhile: refused, counted, the mode stays open */
    assert_int_equal(unlock_with(4, 0).result, PLUMB_RESULT_BAD_KEY);
    assert_true(plumb_node_unlocked(&node));
    tick(1000u + PLUMB_UNLOCK_TIMEOUT_MS);
    assert_false(plumb_node_unlocked(&node));
    assert_int_equal(cmd_now(5, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 3.0f).result, PLUMB_RESULT_LOCKED);
    assert_true(node.params.v[PLUMB_P_SCALE] == 2.0);
    /* renewed by each privileged command, not by the open ones */
    const uint32_t t0 = 200000u;
    tick(t0);
    assert_int_equal(unlock_with(6, SIM_KEY).result, PLUMB_RESULT_OK);
    tick(t0 + 50000u);
    assert_int_equal(cmd_now(7, PLUMB_OP_SET_PARAM, PLUMB_P_NULL, 1e-3f).result, PLUMB_RESULT_OK);
    tick(t0 + 100000u);
    assert_int_equal(cmd_now(8, PLUMB_OP_GET_PARAM, PLUMB_P_NULL, 0.0f).result, PLUMB_RESULT_OK);
    assert_int_equal(cmd_now(9, PLUMB_OP_PING, 0, 1.0f).result, PLUMB_RESULT_OK);
    tick(t0 + 50000u + PLUMB_UNLOCK_TIMEOUT_MS - 1u);
    assert_true(plumb_node_unlocked(&node));
    tick(t0 + 50000u + PLUMB_UNLOCK_TIMEOUT_MS);
    assert_false(plumb_node_unlocked(&node));
    /* a refused privileged command (out of range) renews it too: the holder is at work */
    assert_int_equal(unlock_with(10, SIM_KEY).result, PLUMB_RESULT_OK);
    const uint32_t t1 = t0 + 50000u + PLUMB_UNLOCK_TIMEOUT_MS;
    tick(t1 + 30000u);
    assert_int_equal(cmd_now(11, PLUMB_OP_SET_PARAM, PLUMB_P_MU, 5.0f).result, PLUMB_RESULT_OUT_OF_RANGE);
    tick(t1 + 30000u + PLUMB_UNLOCK_TIMEOUT_MS - 1u);
    assert_true(plumb_node_unlocked(&node));
    /* across the 32-bit wrap of the millisecond clock */
    tick(0xFFFFF000u);
    assert_int_equal(unlock_with(12, SIM_KEY).result, PLUMB_RESULT_OK);
    tick(0xFFFFF000u + PLUMB_UNLOCK_TIMEOUT_MS - 1u); /* wrapped */
    assert_true(plumb_node_unlocked(&node));
    tick(0xFFFFF000u + PLUMB_UNLOCK_TIMEOUT_MS);
    assert_false(plumb_node_unlocked(&node));
    struct plumb_can_status_t s = status_of(20, 0xFFFFF000u + PLUMB_UNLOCK_TIMEOUT_MS);
    assert_int_equal(s.unlocks, 4);
    assert_int_equal(s.key_failures, 2);
    assert_int_equal(s.locked_refusals, 1);
}

/* After PLUMB_UNLOCK_FREE_TRIES wrong keys in a row UNLOCK is refused
 * unchecked (RATE_LIMITED, the right key too) for 1 s, then 2, 4, ... up
 * to PLUMB_UNLOCK_BACKOFF_MAX_S; the right key after a backoff opens the
 * mode and starts the count again. */
static void wrong_keys_back_off_doubling_and_bounded(void **st)
{
    (void)st;
    uint32_t now = 5000u;
    tick(now);
    for (unsigned i = 1; i < PLUMB_UNLOCK_FREE_TRIES; i++) {
        const struct plumb_can_response_t r = unlock_with((uint8_t)i, 0x1111111111ull * i);
        assert_int_equal(r.result, PLUMB_RESULT_BAD_KEY);
        assert_true(r.value == 0.0f);
    }
    uint32_t want = 1; /* seconds */
    for (unsigned wrong = PLUMB_UNLOCK_FREE_TRIES; wrong < PLUMB_UNLOCK_FREE_TRIES + 14u; wrong++) {
        struct plumb_can_response_t r = unlock_with(20, 0x0102030405ull + wrong);
        assert_int_equal(r.result, PLUMB_RESULT_BAD_KEY);
        assert_true(r.value == (float)want);
        /* meanwhile every UNLOCK is refused, the right key too, not counted as a guess */
        r = unlock_with(21, SIM_KEY);
        assert_int_equal(r.result, PLUMB_RESULT_RATE_LIMITED);
        assert_true(r.value == (float)want);
        tick(now + want * 1000u - 1u);
        r = unlock_with(22, SIM_KEY);
        assert_int_equal(r.result, PLUMB_RESULT_RATE_LIMITED);
        assert_true(r.value == 1.0f); /* 1 ms left: rounded up */
        struct plumb_can_status_t s = status_of(20, now + want * 1000u - 1u);
        assert_int_equal(s.unlock_state, PLUMB_UNLOCK_STATE_LOCKED_OUT);
        assert_int_equal(s.key_failures, wrong);
        now += want * 1000u;
        tick(now);
        want = want * 2u > PLUMB_UNLOCK_BACKOFF_MAX_S ? PLUMB_UNLOCK_BACKOFF_MAX_S : want * 2u;
    }
    assert_int_equal(want, PLUMB_UNLOCK_BACKOFF_MAX_S); /* bounded */
    struct plumb_can_status_t s = status_of(20, now);
    assert_int_equal(s.unlock_state, PLUMB_UNLOCK_STATE_LOCKED);
    assert_int_equal(s.locked_refusals, 2u * 14u);
    assert_int_equal(s.unlocks, 0);
    /* the backoff over, the right key: open, the count starts again */
    assert_int_equal(unlock_with(30, SIM_KEY).result, PLUMB_RESULT_OK);
    assert_int_equal(node.sec.fails, 0);
    assert_int_equal(cmd_now(31, PLUMB_OP_LOCK, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_true(unlock_with(32, 0).value == 0.0f);
    assert_true(unlock_with(33, 0).value == 0.0f);
    assert_true(unlock_with(34, 0).value == 1.0f);
}

/* A reset (a new start) closes the mode and forgets the backoff. */
static void reset_closes_the_mode(void **st)
{
    (void)st;
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);
    for (int i = 0; i < 5; i++) (void)unlock_with(40, 0);
    assert_true(plumb_node_unlocked(&node) && node.sec.locked_out);
    plumb_params p = node.params;
    drain();
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_false(plumb_node_unlocked(&node));
    assert_int_equal(cmd_now(41, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 4.0f).result, PLUMB_RESULT_LOCKED);
    assert_int_equal(unlock_with(42, SIM_KEY).result, PLUMB_RESULT_OK); /* no backoff */
    /* RESET (the estimator's restart) is privileged and does not close it */
    assert_int_equal(cmd_now(43, PLUMB_OP_RESET, 0, 0.0f).result, PLUMB_RESULT_OK);
    assert_true(plumb_node_unlocked(&node));
}

/* The fault report (docs/faults.md): a stuck code raises the sensor fault
 * state, STATUS page 0's mode and the HEARTBEAT say FAULT, ESTIMATE_INFO
 * flags the rejected samples, pages 21 and 22 carry the app's counters
 * (saturating); live samples clear it. Needs build/hf-node.patch applied
 * to firmware/src/node.c (issue 11 "Faults"). */
static void fault_report_pages_and_mode(void **st)
{
    (void)st;
    drain();
    hal_can_frame f;
    struct plumb_can_estimate_info_t info = {0};
    for (uint32_t i = 0; i <= 300u; i++) { /* 45 stuck samples (the fault raised at the
                                            * 32nd), then one at a rail */
        const hal_sample smp = {.code = i < 300u ? 5000 : PLUMB_CODE_MIN, .is_code = 1, .seq = i};
        hal_linux_sensor_deliver(&smp);
        node.next_status_ms = node.next_heartbeat_ms = 0x7FFFFFFFu;
        plumb_node_poll(&node, 0); /* the record queue drained into telemetry */
        while (hal_linux_can_take(&f)) {
            if (f.id == PLUMB_ID_ESTIMATE_INFO + 3) {
                assert_int_equal(plumb_can_estimate_info_unpack(&info, f.data, f.dlc), 0);
            }
        }
    }
    assert_true(info.rejected && info.sensor_fault && !info.valid);
    node.status_page = 0;
    struct plumb_can_status_t s = status_page(7000);
    assert_int_equal(s.page, 0);
    assert_int_equal(s.mode, PLUMB_MODE_FAULT);
    node.status_page = 21;
    s = status_page(7100);
    assert_int_equal(s.page, 21);
    assert_int_equal(s.rejected_stuck, 300u - (PLUMB_SENSOR_STUCK_N - 1u));
    assert_int_equal(s.rejected_rails, 1);
    assert_int_equal(s.sensor_faults, 1);
    app.cnt.cov_resets = 70000u; /* saturating 16-bit field */
    app.cnt.weights_resets = 300u;
    s = status_page(7200);
    assert_int_equal(s.page, 22);
    assert_int_equal(s.cov_resets, 65535);
    assert_int_equal(s.weights_resets, 255);
    assert_int_equal(s.rejected_nonfinite, 0);
    for (uint32_t i = 0; i < PLUMB_SENSOR_CLEAR_N; i++) {
        const hal_sample g = {.code = 5000 + (int32_t)(i % 3u), .is_code = 1, .seq = 301u + i};
        hal_linux_sensor_deliver(&g);
        node.next_status_ms = node.next_heartbeat_ms = 0x7FFFFFFFu;
        plumb_node_poll(&node, 0);
        drain();
    }
    node.status_page = 0;
    assert_int_equal(status_page(7300).mode, PLUMB_MODE_RUN);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup(init_sends_version_and_refuses_bad_node, setup),
        cmocka_unit_test_setup(select_estimator, setup),
        cmocka_unit_test_setup(get_and_set_params, setup),
        cmocka_unit_test_setup(wrong_dlc_unknown_opcode_train_reset_ping_version, setup),
        cmocka_unit_test_setup(save_and_load_config, setup),
        cmocka_unit_test_setup(telemetry_divider_and_status_pages, setup),
        cmocka_unit_test_setup(training_targets_assemble_per_sample, setup),
        cmocka_unit_test_setup(redesign_is_deferred_and_bounded, setup),
        cmocka_unit_test_setup(refused_set_param_changes_nothing, setup),
        cmocka_unit_test_setup(too_costly_is_refused, setup),
        cmocka_unit_test_setup(refusals_carry_their_reason, setup),
        cmocka_unit_test_setup(node_number_is_a_saved_parameter, setup),
        cmocka_unit_test(node_frames_are_packed_by_the_protocol_code),
        cmocka_unit_test(estimate_info_carries_the_ekf_flags),
        cmocka_unit_test_setup(ekf_range_reaches_the_bus, setup),
        cmocka_unit_test_setup(retune_needs_the_stable_equilibrium, setup),
        cmocka_unit_test_setup(ekf_params_round_trip, setup),
        cmocka_unit_test(kf_default_memory_is_16_periods),
        cmocka_unit_test_setup(status_pages_carry_the_ekf, setup),
        cmocka_unit_test_setup(train_modes_stop_and_abort, setup),
        cmocka_unit_test_setup(save_and_load_weights, setup),
        cmocka_unit_test_setup(boot_load_match_mismatch_corrupt, setup),
        cmocka_unit_test_setup(key_is_derived_from_the_device_id, setup),
        cmocka_unit_test_setup(locked_refusals_change_nothing, setup_locked),
        cmocka_unit_test_setup(training_runs_on_after_lock, setup),
        cmocka_unit_test_setup(unlock_lock_and_timeout, setup_locked),
        cmocka_unit_test_setup(wrong_keys_back_off_doubling_and_bounded, setup_locked),
        cmocka_unit_test_setup(reset_closes_the_mode, setup_locked),
        cmocka_unit_test_setup(fault_report_pages_and_mode, setup),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
