/*
 * Issue 11 "Faults", items 1 to 3 (the report): the faults were detected
 * but not reported on the bus.
 *
 * How it showed: a stuck ADC, codes at the rails, the sensor fault state,
 * a broken covariance, a non-finite estimate or lost ADALINE weights
 * changed nothing a CAN-only installation could see: STATUS's mode stayed
 * RUN, no page carried the counts, and STATUS page 18 still reported the
 * lost weights as trained.
 *
 * The fix (docs/faults.md, docs/protocol.md): ESTIMATE_INFO's `rejected`
 * and `sensor_fault` bits per record; STATUS page 0's mode and HEARTBEAT's
 * state FAULT while the app's sensor fault state is raised; STATUS page 21
 * (rejected_rails, rejected_stuck, sensor_faults) and page 22
 * (rejected_nonfinite, nonfinite_estimates, cov_resets, weights_resets);
 * a weights rebuild turns page 18's weights_state to none. The node's side
 * is in firmware/src/node.c (mode_of, send_status, plumb_node_poll).
 *
 * The property, through the node as the board runs it (SENSOR_SAMPLE
 * frames in lock-step, main-loop passes): each fault shows in the frames
 * above with the app's counts, and the mode goes back to RUN when the
 * fault clears.
 */
#include "fault_signal.h"

#include "hal_linux.h"
#include "node_unlock.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"

static plumb_app app;
static plumb_node node;
static uint32_t seq;
static test_rng rng = {0x5eed0500u};

#define NODE 3u

static void drain(void)
{
    hal_can_frame f;
    while (hal_linux_can_take(&f)) {}
}

/* One SENSOR_SAMPLE frame, then a main-loop pass (telemetry only); the
 * last ESTIMATE_INFO sent is kept. */
static struct plumb_can_estimate_info_t last_info;
static void sample(int32_t code)
{
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_SENSOR_SAMPLE, NODE)};
    const struct plumb_can_sensor_sample_t ss = {.seq = (uint16_t)seq, .code = code};
    in.dlc = (uint8_t)plumb_can_sensor_sample_pack(in.data, &ss, 8);
    seq++;
    plumb_node_route(&node, &in);
    node.next_status_ms = node.next_heartbeat_ms = 0x7FFFFFFFu; /* not due */
    plumb_node_poll(&node, 0);
    hal_can_frame f;
    while (hal_linux_can_take(&f)) {
        if (f.id == PLUMB_ID_ESTIMATE_INFO + NODE) {
            assert_int_equal(plumb_can_estimate_info_unpack(&last_info, f.data, f.dlc), 0);
        }
    }
}

/* A command, answered now or after main-loop passes: its result. */
static uint8_t command(uint8_t op, uint8_t index, float value)
{
    static uint8_t cseq;
    const struct plumb_can_command_t c = {.cmd_seq = ++cseq, .opcode = op, .index = index, .value = value};
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_COMMAND, NODE)}, out;
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    drain();
    if (plumb_node_on_frame(&node, &in, &out) == 0) {
        for (unsigned polls = 0;; polls++) {
            assert_true(polls < 1000000u);
            node.next_status_ms = node.next_heartbeat_ms = 0x7FFFFFFFu;
            plumb_node_poll(&node, 0);
            hal_can_frame f;
            int got = 0;
            while (!got && hal_linux_can_take(&f)) {
                if (f.id == PLUMB_ID_RESPONSE + NODE) {
                    out = f;
                    got = 1;
                }
            }
            if (got) break;
        }
    }
    struct plumb_can_response_t r;
    assert_int_equal(plumb_can_response_unpack(&r, out.data, out.dlc), 0);
    assert_int_equal(r.cmd_seq, cseq);
    return r.result;
}

static void live(uint32_t n)
{
    for (uint32_t i = 0; i < n; i++) sample(fault_live_code(&rng, seq));
}

/* STATUS page k, decoded (the node sends its pages in turn: start it there). */
static struct plumb_can_status_t status(uint8_t k)
{
    drain();
    node.status_page = k;
    node.next_status_ms = 0;
    node.next_heartbeat_ms = 0x7FFFFFFFu;
    plumb_node_poll(&node, 0);
    hal_can_frame f;
    struct plumb_can_status_t s;
    for (;;) {
        assert_int_equal(hal_linux_can_take(&f), 1);
        if (f.id == PLUMB_ID_STATUS + NODE) break;
    }
    assert_int_equal(plumb_can_status_unpack(&s, f.data, f.dlc), 0);
    assert_int_equal(s.page, k);
    return s;
}

static uint8_t heartbeat_state(void)
{
    drain();
    node.next_status_ms = 0x7FFFFFFFu;
    node.next_heartbeat_ms = 0;
    plumb_node_poll(&node, 0);
    hal_can_frame f;
    for (;;) {
        assert_int_equal(hal_linux_can_take(&f), 1);
        if (f.id == PLUMB_ID_HEARTBEAT + NODE) break;
    }
    struct plumb_can_heartbeat_t h;
    assert_int_equal(plumb_can_heartbeat_unpack(&h, f.data, f.dlc), 0);
    return h.state;
}

static void faults_reach_the_bus(void **st)
{
    (void)st;
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    hal_linux_config_path(NULL);
    hal_linux_weights_path(NULL);
    drain();
    assert_int_equal(plumb_node_init(&node, &app, &p, FAULT_DT, NODE), PLUMB_OK);
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    hal_linux_sensor_lockstep(1);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK);

    live(1000);
    assert_int_equal(status(0).mode, PLUMB_MODE_RUN);
    assert_int_equal(heartbeat_state(), PLUMB_MODE_RUN);
    assert_true(last_info.valid && !last_info.rejected && !last_info.sensor_fault);

    /* stuck: 400 samples of one code */
    const int32_t stuck = fault_live_code(&rng, seq);
    for (int i = 0; i < 400; i++) sample(stuck);
    assert_true(last_info.rejected && last_info.sensor_fault && !last_info.valid);
    assert_int_equal(status(0).mode, PLUMB_MODE_FAULT);
    assert_int_equal(heartbeat_state(), PLUMB_MODE_FAULT);
    /* at the rails: 10 more */
    for (int i = 0; i < 10; i++) sample(i % 2 ? PLUMB_CODE_MAX : PLUMB_CODE_MIN);
    struct plumb_can_status_t s = status(21);
    assert_int_equal(s.rejected_stuck, 400 - (PLUMB_SENSOR_STUCK_N - 1u));
    assert_int_equal(s.rejected_rails, 10);
    assert_int_equal(s.sensor_faults, 1);
    assert_int_equal(s.rejected_stuck, app.cnt.rejected_stuck);

    /* live again: FAULT until PLUMB_SENSOR_CLEAR_N good samples */
    live(PLUMB_SENSOR_CLEAR_N - 1u);
    assert_true(!last_info.rejected && last_info.sensor_fault);
    assert_int_equal(status(0).mode, PLUMB_MODE_FAULT);
    live(1);
    assert_true(!last_info.rejected && !last_info.sensor_fault);
    assert_int_equal(status(0).mode, PLUMB_MODE_RUN);
    assert_int_equal(heartbeat_state(), PLUMB_MODE_RUN);

    /* page 22: a non-finite estimate and a broken covariance (the ekf) */
    assert_int_equal(command(PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_EKF),
                     PLUMB_RESULT_OK);
    live(3000);
    app.active->est.ekf.c.P[7] = -app.active->est.ekf.c.P[7];
    live(10);
    s = status(22);
    assert_int_equal(s.cov_resets, 1);
    assert_int_equal(s.nonfinite_estimates, app.cnt.nonfinite);
    assert_int_equal(s.rejected_nonfinite, 0);
    assert_int_equal(s.weights_resets, 0);

    /* lost ADALINE weights: rebuilt, counted, page 18 says none */
    assert_int_equal(command(PLUMB_OP_SELECT_ESTIMATOR, 0, (float)PLUMB_ESTIMATOR_ADALINE),
                     PLUMB_RESULT_OK);
    live(600);
    assert_int_equal(command(PLUMB_OP_TRAIN_START, 0, 0.0f), PLUMB_RESULT_OK);
    live(10);
    assert_int_equal(status(18).weights_state, PLUMB_WSTATE_TRAINED);
    app.active->est.adaline.w[3] = INFINITY; /* as a blown-up training leaves them */
    live(1);
    assert_int_equal(app.cnt.weights_resets, 1);
    assert_int_equal(atomic_load(&app.active->lost), 1);
    /* rebuilt by the main-loop passes (the design in design_budget steps) */
    for (int i = 0; i < 10000 && atomic_load(&app.active->lost) != 0u; i++) live(1);
    assert_int_equal(atomic_load(&app.active->lost), 0);
    s = status(22);
    assert_int_equal(s.weights_resets, 1);
    assert_int_equal(s.nonfinite_estimates, app.cnt.nonfinite);
    assert_int_equal(status(18).weights_state, PLUMB_WSTATE_NONE);
    assert_int_equal(status(18).weights_version, 0);
    live(600);
    assert_true(last_info.valid);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(faults_reach_the_bus)};
    return cmocka_run_group_tests(tests, NULL, NULL);
}
