/*
 * Regression: issue 11, item 4 (races between the sample ISR and the main
 * loop: the training target, the counters).
 *
 * How it showed: ThreadSanitizer (preset host-tsan) reported data races
 * between the simulator's sample thread (the "ISR": the Linux HAL running
 * plumb_app_process) and its main loop. The application's counters
 * (plumb_app_counters: processed, queue_full, targets_used,
 * targets_dropped, ...) were plain words written by the sample path and
 * read by the main loop at any time (the node's STATUS pages, the retune
 * rule, the training progress, the simulator's --stats). The training
 * target was once one slot the main loop rewrote while the ISR read it;
 * it has been a ring since issue 9, which this test holds: made to
 * publish a slot before it is written (head stored relaxed) or to give one
 * back before it is read (tail relaxed), it fails with a report on the
 * slot.
 *
 * The fix: every counter has one writer and is a C11 atomic (app.h); the
 * sample path adds with a relaxed load and store (plain LDR/STR on a
 * Cortex-M4: nothing on the sample path waits), a reader's plain read is
 * an atomic load. The target ring stays a single-producer single-consumer
 * ring as firmware/src/spsc.c: a slot is filled before the release of
 * head and read before the release of tail.
 *
 * The test: one thread plays the sample ISR through the Linux HAL's own
 * delivery (hal_linux_sensor_deliver: the "interrupt" masked for the main
 * loop's hal_isr_lock, as on the board) at full speed, a bounded number of
 * samples; the main thread meanwhile does, a bounded number of passes,
 * what the main loop does: training targets, plumb_app_poll (retunes), the
 * reconfiguration job through every estimator, training start / stop /
 * abort, weights get / set, live parameters, counters, health and
 * progress reads, record pops; a second test does it through the node
 * (frames routed, plumb_node_poll: a STATUS page every pass, telemetry).
 * No timing: each side runs a fixed number of iterations (paced by
 * relaxed atomics, which order nothing, so they hide no race). Under
 * host-tsan ThreadSanitizer must report nothing (halt_on_error: a report
 * fails the test, exit code 66); in every build the bookkeeping must add
 * up (records in order, every sample processed, pops + queue_full =
 * processed).
 */
#include "test_common.h"
#include "test_app_config.h"

#include <pthread.h>
#include <sched.h>
#include <stdatomic.h>
#include <string.h>

#include "hal_linux.h"
#include "node_unlock.h"
#include "plumb/app.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"
#include "plumb/params.h"
#include "plumb/proto.h"

/* Under ThreadSanitizer: stop at the first report, exit code 66 (also when
 * run without the preset's TSAN_OPTIONS). */
const char *__tsan_default_options(void);
const char *__tsan_default_options(void) { return "halt_on_error=1 exitcode=66"; }

#define MAIN_PASSES 8000u                   /* main-loop passes */
#define PER_PASS 8u                         /* samples per pass, about */
#define ISR_SAMPLES (PER_PASS * MAIN_PASSES) /* samples the ISR thread delivers */

static plumb_app app;
static plumb_node node;
static plumb_app_weights wbuf;
/* Pacing, relaxed (no ordering, so it hides no race from ThreadSanitizer):
 * each side keeps within a few passes of the other, so that both run all
 * along. Neither can wait for the other at the same time, and the ISR
 * stops waiting once the main loop is done: both end. */
static atomic_uint main_pass, main_done, isr_sample;

static void main_keep_pace(uint32_t pass)
{
    atomic_store_explicit(&main_pass, pass, memory_order_relaxed);
    while (PER_PASS * pass > atomic_load_explicit(&isr_sample, memory_order_relaxed) + 4u * PER_PASS)
        sched_yield();
}

/* A 2.004 Hz oscillation (retune: 0.2 % off the 2 Hz design) on a drift
 * with steps (step restart), at 1 kHz; ADC codes of 1e-8 rad. */
static hal_sample sample_of(uint32_t i)
{
    const double t = (double)i * 1e-3;
    const double a = 2e-4 * cos(TWO_PI * 2.004 * t) + 1e-3 + ((i / 7000u) & 1u ? 2e-5 : 0.0);
    hal_sample s = {.seq = i};
    if (i & 1u) {
        s.is_code = 1;
        s.code = (int32_t)floor(a / 1e-8 + 0.5);
    } else {
        s.angle_rad = (float)a;
    }
    return s;
}

static void *isr_thread(void *arg)
{
    (void)arg;
    for (uint32_t i = 0; i < ISR_SAMPLES; i++) {
        while (i > PER_PASS * (atomic_load_explicit(&main_pass, memory_order_relaxed) + 4u) &&
               !atomic_load_explicit(&main_done, memory_order_relaxed))
            sched_yield();
        const hal_sample s = sample_of(i);
        hal_linux_sensor_deliver(&s); /* the HAL's ISR: masked for hal_isr_lock, timed */
        atomic_store_explicit(&isr_sample, i + 1u, memory_order_relaxed);
    }
    return NULL;
}

static plumb_app_config cfg(plumb_estimator_id id)
{
    plumb_app_config c = test_app_config(id, 250);
    /* The stopping rule ends a training soon, in the sample path (mode
     * frozen, the teacher bit cleared), while the main loop reads them. */
    c.adaline.tol = 1e-3;
    c.adaline.hold = 20;
    c.retune = 1;
    c.step_restart = 1;
    return c;
}

static const plumb_estimator_id order[] = {
    PLUMB_ESTIMATOR_ADALINE, PLUMB_ESTIMATOR_LSQ,     PLUMB_ESTIMATOR_ADALINE_Q31,
    PLUMB_ESTIMATOR_EKF,     PLUMB_ESTIMATOR_LSQ_Q31, PLUMB_ESTIMATOR_KF,
    PLUMB_ESTIMATOR_EKF_Q31, PLUMB_ESTIMATOR_KF_Q31,
};
#define N_ORDER (sizeof order / sizeof order[0])

/* What the main loop reads of the counters: each one, as it reads them. */
static void read_counters(uint32_t *sum)
{
    const plumb_app_counters *a = &app.cnt;
    *sum += a->processed + a->queue_full + a->targets_used + a->targets_dropped + a->nonfinite +
            a->retunes + a->step_restarts + a->teacher_missing;
    hal_counters h;
    hal_counters_get(&h);
    *sum += h.samples_received + h.isr_load_x100 + h.isr_max;
}

/* The reads of the main loop (STATUS pages, the simulator's --stats). */
static void read_state(uint32_t *sum)
{
    plumb_ekf_health eh;
    if (plumb_app_ekf_health(&app, &eh) == 0) *sum += eh.steps;
    if (plumb_app_companion_health(&app, &eh) == 0) *sum += eh.acquired;
    plumb_app_train_progress tp;
    if (plumb_app_train_progress_get(&app, &tp) == 0) *sum += tp.updates + tp.state;
    uint32_t upd;
    int trained;
    if (plumb_app_adaline_info(&app, &upd, &trained) == 0) *sum += upd + (uint32_t)trained;
    *sum += (uint32_t)plumb_app_training(&app) + (uint32_t)plumb_app_busy(&app);
}

static void app_api_under_isr(void **st)
{
    (void)st;
    plumb_app_config c = cfg(PLUMB_ESTIMATOR_ADALINE);
    assert_int_equal(plumb_app_init(&app, &c), PLUMB_OK);
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    hal_linux_set_period(1e-3);
    atomic_store(&main_pass, 0u);
    atomic_store(&main_done, 0u);
    atomic_store(&isr_sample, 0u);
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, isr_thread, NULL), 0);

    uint32_t popped = 0, next_seq = 0, sum = 0, est = 0, job_passes = 0;
    int job = 0;
    plumb_record r;
    for (uint32_t pass = 0; pass < MAIN_PASSES; pass++) {
        main_keep_pace(pass);
        /* records: in order, none twice */
        while (plumb_app_pop(&app, &r) == 0) {
            assert_true(r.seq >= next_seq);
            next_seq = r.seq + 1u;
            popped++;
        }
        /* targets for the next samples (some already past: dropped) */
        for (uint32_t k = 0; k < 3u; k++) {
            const float t[3] = {1e-3f, 1e-4f, -1e-4f};
            (void)plumb_app_set_target(&app, t, next_seq + k);
        }
        (void)plumb_app_poll(&app, 64u);
        read_counters(&sum);
        read_state(&sum);
        if (job) { /* the reconfiguration job, in bounded steps */
            const int rc = plumb_app_configure_step(&app, 256u);
            assert_true(rc == PLUMB_PENDING || rc == (int)PLUMB_OK);
            assert_true(++job_passes < 100000u);
            if (rc == (int)PLUMB_OK) job = 0;
        } else if (pass % 1000u == 999u) {
            est = (est + 1u) % N_ORDER;
            plumb_app_config n = cfg(order[est]);
            n.retune = (uint8_t)(pass / 1000u % 3u != 2u);
            assert_int_equal(plumb_app_configure_begin(&app, &n), PLUMB_OK);
            job = 1;
        }
        switch (pass % 50u) {
        case 5: (void)plumb_app_train_start(&app, (int)(pass / 50u % 2u)); break;
        case 20: (void)plumb_app_weights_get(&app, &wbuf); break;
        case 30: (void)plumb_app_train_stop(&app); break;
        case 35:
            if (plumb_app_weights_get(&app, &wbuf) == 0) (void)plumb_app_weights_set(&app, &wbuf);
            break;
        case 40: (void)plumb_app_train_abort(&app); break;
        case 45: {
            plumb_app_config l = app.cfg;
            l.step_restart = (uint8_t)(pass / 50u % 2u);
            l.scale_mps2_per_rad = 9.8 + (double)(pass % 7u) * 1e-3;
            (void)plumb_app_set_live(&app, &l);
            break;
        }
        case 47: plumb_app_set_scale(&app, app.cfg.scale_mps2_per_rad, 1e-4); break;
        case 49:
            if (pass % 1000u == 999u) plumb_app_reset(&app);
            break;
        default: break;
        }
    }
    atomic_store_explicit(&main_done, 1u, memory_order_relaxed);
    assert_int_equal(pthread_join(th, NULL), 0);
    while (job && plumb_app_configure_step(&app, UINT32_MAX) == PLUMB_PENDING) {}
    while (plumb_app_pop(&app, &r) == 0) {
        assert_true(r.seq >= next_seq);
        next_seq = r.seq + 1u;
        popped++;
    }
    hal_counters h;
    hal_counters_get(&h);
    assert_int_equal(app.cnt.processed, ISR_SAMPLES);
    assert_int_equal(popped + app.cnt.queue_full, app.cnt.processed);
    print_message("[ races ] %u records, %u queue full, targets %u used %u dropped, %u retunes, "
                  "%u step restarts (%u)\n",
                  popped, app.cnt.queue_full, app.cnt.targets_used, app.cnt.targets_dropped,
                  app.cnt.retunes, app.cnt.step_restarts, sum & 1u);
}

/* ---- the same through the node: frames routed, plumb_node_poll ---------- */

static void route_cmd(uint8_t seq, uint8_t op, uint8_t index, float value)
{
    const struct plumb_can_command_t c = {.cmd_seq = seq, .opcode = op, .index = index, .value = value};
    plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_COMMAND, 3)};
    in.dlc = (uint8_t)plumb_can_command_pack(in.data, &c, 8);
    plumb_node_route(&node, &in);
}

static void route_target(uint16_t seq)
{
    for (uint8_t comp = 0; comp < 3; comp++) {
        const struct plumb_can_training_target_t t = {.component = comp, .seq = seq,
                                                      .value = comp == 0 ? 1e-3f : 0.0f};
        plumb_can_frame in = {.id = plumb_proto_id(PLUMB_ID_TRAINING_TARGET, 3)};
        in.dlc = (uint8_t)plumb_can_training_target_pack(in.data, &t, 8);
        plumb_node_route(&node, &in);
    }
}

static void node_under_isr(void **st)
{
    (void)st;
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    p.v[PLUMB_P_WINDOW] = 250.0;
    p.v[PLUMB_P_TRAIN_TOL] = 1e-3; /* the stopping rule ends a training soon, as above */
    p.v[PLUMB_P_TRAIN_HOLD] = 20.0;
    hal_linux_config_path(NULL);
    hal_linux_weights_path(NULL);
    hal_linux_can_set_sender(NULL);
    hal_can_frame f;
    while (hal_linux_can_take(&f)) {}
    assert_int_equal(plumb_node_init(&node, &app, &p, 1e-3, 3), PLUMB_OK);
    assert_int_equal(plumb_test_unlock(&node), PLUMB_RESULT_OK); /* issue 11: the commands need it */
    node.design_budget = 256u;
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    const uint32_t processed0 = app.cnt.processed;
    atomic_store(&main_pass, 0u);
    atomic_store(&main_done, 0u);
    atomic_store(&isr_sample, 0u);
    pthread_t th;
    assert_int_equal(pthread_create(&th, NULL, isr_thread, NULL), 0);

    static const uint8_t est[] = {2, 1, 5, 6, 4, 0, 7, 3};
    uint32_t frames = 0;
    for (uint32_t pass = 0; pass < MAIN_PASSES; pass++) {
        main_keep_pace(pass);
        const uint32_t seq = app.cnt.processed - processed0; /* the ISR's next sample, about */
        route_target((uint16_t)(seq + 1u));
        switch (pass % 400u) {
        case 0: route_cmd((uint8_t)pass, PLUMB_OP_SELECT_ESTIMATOR, 0, (float)est[pass / 400u % 8u]); break;
        case 100: route_cmd((uint8_t)pass, PLUMB_OP_TRAIN_START, 0, (float)(pass / 400u % 2u)); break;
        case 200: route_cmd((uint8_t)pass, PLUMB_OP_SET_PARAM, PLUMB_P_RETUNE, (float)(pass / 400u % 2u)); break;
        case 250: route_cmd((uint8_t)pass, PLUMB_OP_SET_PARAM, PLUMB_P_STEP_RESTART, 1.0f); break;
        case 300: route_cmd((uint8_t)pass, PLUMB_OP_TRAIN_STOP, 0, 0.0f); break;
        case 350: route_cmd((uint8_t)pass, PLUMB_OP_RESET, 0, 0.0f); break;
        default: break;
        }
        node.next_status_ms = 0; /* a STATUS page every pass: every counter read */
        plumb_node_poll(&node, pass);
        while (hal_linux_can_take(&f)) frames++;
    }
    atomic_store_explicit(&main_done, 1u, memory_order_relaxed);
    assert_int_equal(pthread_join(th, NULL), 0);
    for (unsigned i = 0; i < 1000u && plumb_node_busy(&node); i++) plumb_node_poll(&node, MAIN_PASSES);
    plumb_node_poll(&node, MAIN_PASSES);
    while (hal_linux_can_take(&f)) frames++;
    assert_int_equal(app.cnt.processed - processed0, ISR_SAMPLES);
    assert_true(frames > MAIN_PASSES);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(app_api_under_isr),
        cmocka_unit_test(node_under_isr),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
