/*
 * The node harnesses' bench (fuzz_node.c, fuzz_config.c): the node and its
 * application on the Linux HAL, as tests/unit/test_node.c drives them
 * (node 3, 1 kHz, lock-step samples, frames to a capture instead of a bus),
 * built once per starting configuration ("golden" copies) and restored by
 * copy before every input, so that an input always starts from the same
 * state, whatever the previous one did. Also: the snapshot of what a
 * refused command must leave byte-identical (the configuration: the node's
 * parameters and the app's configuration; the estimator state: the active
 * slot, the companion ekf, the kept weights, the training and job state,
 * what the node knows of the weights).
 */
#ifndef PLUMB_FUZZ_NODE_COMMON_H
#define PLUMB_FUZZ_NODE_COMMON_H

#include <math.h>

#include "../unit/node_unlock.h"
#include "fuzz_common.h"
#include "hal_linux.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/node.h"
#include "plumb/weights.h"

#define NODE_ID 3u
#define DT_S 1e-3
#define CPU_HZ 168000000u /* the board's, for the "fits half the period" refusals */

static plumb_app app;
static plumb_node node;

/* ---- frames the node sends: captured, never refused ---------------------- */

#define CAP_MAX 4096u
static hal_can_frame cap[CAP_MAX];
static unsigned cap_n;
static unsigned long cap_lost;

static int capture(const hal_can_frame *f)
{
    if (cap_n < CAP_MAX) cap[cap_n++] = *f;
    else cap_lost++;
    return 0;
}

/* ---- starting configurations ---------------------------------------------- */

typedef struct {
    const char *what;
    plumb_params p;
    int fits;           /* the configuration fits the board's budget (cpu_hz may be set) */
    plumb_app app;
    plumb_node node;
} golden;

enum { G_LSQ, G_ADALINE, G_ADALINE_Q31, G_EKF, G_KF_Q31, G_COUNT };
static golden *goldens; /* G_COUNT, malloc'ed once */

static char config_file[4200], weights_file[4200];
static uint8_t *stored_config, *stored_weights; /* made by the node itself at setup */
static size_t stored_config_n, stored_weights_n;

static void params_of(int g, plumb_params *p)
{
    plumb_params_default(p);
    p->v[PLUMB_P_OMEGA_HZ] = 2.0;
    switch (g) {
    case G_LSQ: break;
    case G_ADALINE:
    case G_ADALINE_Q31:
        p->v[PLUMB_P_ESTIMATOR] = g == G_ADALINE ? PLUMB_ESTIMATOR_ADALINE : PLUMB_ESTIMATOR_ADALINE_Q31;
        p->v[PLUMB_P_OMEGA_HZ] = 10.0;
        p->v[PLUMB_P_WINDOW] = 50.0;
        break;
    case G_EKF: p->v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_EKF; break;
    case G_KF_Q31:
        p->v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_KF_Q31;
        p->v[PLUMB_P_WINDOW] = 100.0;
        break;
    }
}

static void empty_mailbox(void)
{
    hal_sensor_set_handler(NULL, NULL);
    hal_linux_sensor_tick(); /* a sample waiting from the previous input goes nowhere */
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
}

/* no save under way in the HAL, no file unless asked */
static void reset_storage(void)
{
    (void)hal_config_poll();
    (void)hal_weights_poll();
    unlink(config_file);
    unlink(weights_file);
}

static void setup_once(void)
{
    if (goldens != NULL) return;
    fuzz_path(config_file, sizeof config_file, "config.bin");
    fuzz_path(weights_file, sizeof weights_file, "weights.bin");
    hal_linux_config_path(config_file);
    hal_linux_weights_path(weights_file);
    hal_linux_can_set_sender(capture);
    hal_linux_set_period(DT_S);
    hal_linux_sensor_lockstep(1);
    goldens = calloc(G_COUNT, sizeof *goldens);
    FUZZ_CHECK(goldens != NULL);
    reset_storage();
    for (int g = 0; g < G_COUNT; g++) {
        golden *gd = &goldens[g];
        params_of(g, &gd->p);
        FUZZ_CHECK(plumb_node_init(&node, &app, &gd->p, DT_S, NODE_ID) == PLUMB_OK, "golden %d", g);
        /* the maintenance mode open (issue 11): the inputs reach the privileged
         * commands, until it times out or an input locks it */
        FUZZ_CHECK(plumb_test_unlock(&node) == PLUMB_RESULT_OK, "golden %d: UNLOCK", g);
        plumb_app_config cfg;
        memset(&cfg, 0, sizeof cfg);
        plumb_params_to_config(&gd->p, DT_S, 0.0, &cfg);
        gd->fits = plumb_app_config_fits(&cfg, CPU_HZ, 1000u);
        memcpy(&gd->app, &app, sizeof app);
        memcpy(&gd->node, &node, sizeof node);
    }
    /* a saved configuration (the ADALINE one) and a weights image of that
     * design, both written by the node itself (SAVE_CONFIG, SAVE_WEIGHTS) */
    memcpy(&app, &goldens[G_ADALINE].app, sizeof app);
    memcpy(&node, &goldens[G_ADALINE].node, sizeof node);
    hal_sensor_set_handler(plumb_app_sample_handler, &app);
    for (int op = 0; op < 2; op++) {
        const struct plumb_can_command_t c = {
            .cmd_seq = 1, .opcode = op == 0 ? PLUMB_OP_SAVE_CONFIG : PLUMB_OP_SAVE_WEIGHTS};
        plumb_can_frame in = {.id = PLUMB_ID_COMMAND + NODE_ID, .dlc = 8}, out;
        (void)plumb_can_command_pack(in.data, &c, 8);
        FUZZ_CHECK(plumb_node_on_frame(&node, &in, &out) == 0, "save op %d answered at once", op);
        for (int i = 0; i < 1000 && plumb_node_busy(&node); i++) plumb_node_poll(&node, 0);
        FUZZ_CHECK(!plumb_node_busy(&node));
    }
    stored_config = fuzz_read_file(config_file, &stored_config_n);
    stored_weights = fuzz_read_file(weights_file, &stored_weights_n);
    FUZZ_CHECK(stored_config != NULL && stored_weights != NULL, "setup: no saved files");
    FUZZ_CHECK(plumb_weights_validate(stored_weights, (uint32_t)stored_weights_n, NULL) ==
               PLUMB_WEIGHTS_OK);
    /* PLUMB_FUZZ_DUMP=DIR: leave the two files there (tests/fuzz/make_corpus.py) */
    const char *dump = getenv("PLUMB_FUZZ_DUMP");
    if (dump != NULL && dump[0] != '\0') {
        char p[4200];
        snprintf(p, sizeof p, "%s/saved_config.bin", dump);
        fuzz_write_file(p, stored_config, stored_config_n);
        snprintf(p, sizeof p, "%s/saved_weights_adaline.bin", dump);
        fuzz_write_file(p, stored_weights, stored_weights_n);
    }
    reset_storage();
    cap_n = 0;
}

/* Start an input from golden g (restored by copy). */
static void restore(int g, int lockstep, int cpu_hz)
{
    memcpy(&app, &goldens[g].app, sizeof app);
    memcpy(&node, &goldens[g].node, sizeof node);
    hal_linux_sensor_lockstep(lockstep);
    empty_mailbox();
    reset_storage();
    if (cpu_hz && goldens[g].fits) node.cpu_hz = CPU_HZ;
    cap_n = 0;
    cap_lost = 0;
}

/* ---- the snapshot a refused command must leave byte-identical ------------ */

typedef struct {
    plumb_params params;
    plumb_node_weights w, wbt;
    uint8_t train_mode, config_error, pending;
    plumb_app_config cfg;
    plumb_app_slot *active;
    plumb_app_slot slot;
    plumb_ekf_f32 comp;
    plumb_app_weights weights;
    uint8_t job, job_retune, train_state, train_backup, rt_armed, rt_held;
    uint32_t train_updates0, train_teacher0, rt_armed_at, rt_last;
    float train_err[3];
} snapshot;

#define SNAP(f, src) memcpy(&s->f, &(src), sizeof s->f)
static void snap_take(snapshot *s)
{
    memset(s, 0, sizeof *s);
    SNAP(params, node.params);
    SNAP(w, node.weights);
    SNAP(wbt, node.weights_before_train);
    SNAP(train_mode, node.train_mode);
    SNAP(config_error, node.config_error);
    SNAP(pending, node.pending);
    SNAP(cfg, app.cfg);
    s->active = atomic_load(&app.active);
    if (s->active != NULL) SNAP(slot, *s->active);
    SNAP(comp, app.comp);
    SNAP(weights, app.weights);
    SNAP(job, app.job);
    SNAP(job_retune, app.job_retune);
    SNAP(train_state, app.train_state);
    SNAP(train_backup, app.train_backup);
    SNAP(rt_armed, app.rt_armed);
    SNAP(rt_held, app.rt_held);
    SNAP(train_updates0, app.train_updates0);
    SNAP(train_teacher0, app.train_teacher0);
    SNAP(rt_armed_at, app.rt_armed_at);
    SNAP(rt_last, app.rt_last);
    SNAP(train_err, app.train_err);
}
#undef SNAP

/* The first part that differs ("" when none). `config_only` 1: the
 * configuration (parameters, app configuration, which slot is active and
 * its conversions), not the running estimator's state; 2: everything but
 * the retune bookkeeping (the main-loop pass that sends a deferred answer
 * runs the retune check after it: plumb_app_poll). */
static const char *snap_diff(const snapshot *a, const snapshot *b, int config_only)
{
#define D(f)                                                                                     \
    if (memcmp(&a->f, &b->f, sizeof a->f) != 0) return #f
    D(params);
    D(cfg);
    D(active);
    if (a->active != NULL &&
        (a->slot.id != b->slot.id || a->slot.scale != b->slot.scale ||
         a->slot.null_rad != b->slot.null_rad || a->slot.lsb_rad != b->slot.lsb_rad ||
         a->slot.comp != b->slot.comp))
        return "active slot's configuration";
    if (config_only == 1) return "";
    D(slot);
    D(comp);
    D(weights);
    D(w);
    D(wbt);
    D(train_mode);
    D(config_error);
    D(pending);
    D(train_state);
    D(train_backup);
    D(train_updates0);
    D(train_teacher0);
    D(train_err);
    if (config_only == 2) return "";
    D(job);
    D(job_retune);
    D(rt_armed);
    D(rt_held);
    D(rt_armed_at);
    D(rt_last);
#undef D
    return "";
}

/* ---- commands ------------------------------------------------------------- */

static plumb_can_frame command_frame(uint8_t seq, uint8_t op, uint8_t index, float value)
{
    const struct plumb_can_command_t c = {.cmd_seq = seq, .opcode = op, .index = index, .value = value};
    plumb_can_frame in = {.id = PLUMB_ID_COMMAND + NODE_ID, .dlc = 8};
    (void)plumb_can_command_pack(in.data, &c, 8);
    return in;
}

/* Run main-loop passes until the deferred answer is out: the RESPONSE, or
 * 0 when none came within `max` passes. Other captured frames are dropped. */
static int await_response(struct plumb_can_response_t *r, uint32_t *now, unsigned max)
{
    for (unsigned i = 0; i < max; i++) {
        plumb_node_poll(&node, *now);
        for (unsigned k = 0; k < cap_n; k++)
            if (cap[k].id == PLUMB_ID_RESPONSE + NODE_ID) {
                FUZZ_CHECK(cap[k].dlc == 8);
                FUZZ_CHECK(plumb_can_response_unpack(r, cap[k].data, cap[k].dlc) == 0);
                for (unsigned j = k + 1; j < cap_n; j++)
                    FUZZ_CHECK(cap[j].id != PLUMB_ID_RESPONSE + NODE_ID, "two deferred answers");
                cap_n = 0;
                return 1;
            }
        cap_n = 0;
        *now += 1u;
    }
    return 0;
}

/* A command answered now or after its job: the RESPONSE (the job driven to
 * its end). */
static struct plumb_can_response_t command_now(uint8_t seq, uint8_t op, uint8_t index,
                                               float value, uint32_t *now)
{
    plumb_can_frame in = command_frame(seq, op, index, value), out;
    struct plumb_can_response_t r;
    memset(&r, 0, sizeof r);
    if (plumb_node_on_frame(&node, &in, &out)) {
        FUZZ_CHECK(out.id == PLUMB_ID_RESPONSE + NODE_ID && out.dlc == 8);
        FUZZ_CHECK(plumb_can_response_unpack(&r, out.data, out.dlc) == 0);
    } else {
        FUZZ_CHECK(plumb_node_busy(&node), "no answer and no job (opcode %u)", op);
        FUZZ_CHECK(await_response(&r, now, 1000000u), "the job never answered (opcode %u)", op);
        FUZZ_CHECK(!plumb_node_busy(&node));
    }
    FUZZ_CHECK(r.cmd_seq == seq && r.opcode == op, "answer %u/%u to %u/%u", r.cmd_seq, r.opcode,
               seq, op);
    return r;
}

/* The maintainer's way in (issue 11): UNLOCK with the node's key opens the
 * maintenance mode, at once or once the backoff that wrong keys started is
 * over (RATE_LIMITED says how long, at most PLUMB_UNLOCK_BACKOFF_MAX_S). */
static void open_maintenance(uint32_t *now)
{
    for (int tries = 0; tries < 2; tries++) {
        plumb_can_frame in = plumb_test_unlock_frame(&node, 0xA4, node.sec.key), out;
        FUZZ_CHECK(plumb_node_on_frame(&node, &in, &out) == 1, "UNLOCK deferred");
        struct plumb_can_response_t r;
        FUZZ_CHECK(plumb_can_response_unpack(&r, out.data, out.dlc) == 0);
        if (r.result == PLUMB_RESULT_OK) {
            FUZZ_CHECK(plumb_node_unlocked(&node));
            return;
        }
        FUZZ_CHECK(tries == 0 && r.result == PLUMB_RESULT_RATE_LIMITED && r.value >= 1.0f &&
                       r.value <= (float)PLUMB_UNLOCK_BACKOFF_MAX_S,
                   "UNLOCK with the node's key: result %u, value %g", r.result, (double)r.value);
        *now += (uint32_t)r.value * 1000u;
        plumb_node_poll(&node, *now);
    }
}

/* The node still answers the plain commands as the protocol says. */
static void known_good(uint32_t *now)
{
    open_maintenance(now);
    struct plumb_can_response_t r = command_now(0xA5, PLUMB_OP_PING, 0, 1234.5f, now);
    FUZZ_CHECK(r.result == PLUMB_RESULT_OK && r.value == 1234.5f, "PING: %u", r.result);
    for (uint8_t i = 0; i < PLUMB_P_COUNT; i++) {
        r = command_now((uint8_t)(0x10 + i), PLUMB_OP_GET_PARAM, i, 0.0f, now);
        FUZZ_CHECK(r.result == PLUMB_RESULT_OK, "GET_PARAM %u: %u", i, r.result);
        const float want = (float)node.params.v[i];
        FUZZ_CHECK(memcmp(&r.value, &want, sizeof want) == 0 || (isnan(r.value) && isnan(want)),
                   "GET_PARAM %u: %g, in force %g", i, (double)r.value, node.params.v[i]);
    }
    r = command_now(0x5A, PLUMB_OP_GET_VERSION, 0, 0.0f, now);
    FUZZ_CHECK(r.result == PLUMB_RESULT_OK &&
               r.value == (float)(PLUMB_PROTO_MAJOR * 256u + PLUMB_PROTO_MINOR));
    r = command_now(0x33, PLUMB_OP_GET_PARAM, PLUMB_P_COUNT, 0.0f, now);
    FUZZ_CHECK(r.result == PLUMB_RESULT_BAD_INDEX);
    r = command_now(0x34, 0xEE, 0, 0.0f, now);
    FUZZ_CHECK(r.result == PLUMB_RESULT_UNKNOWN_OPCODE);
    /* a parameter that applies at once, set to the value in force */
    const float scale = (float)node.params.v[PLUMB_P_SCALE];
    if ((double)scale == node.params.v[PLUMB_P_SCALE]) {
        r = command_now(0x35, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, scale, now);
        FUZZ_CHECK(r.result == PLUMB_RESULT_OK && r.value == scale, "SET_PARAM scale: %u",
                   r.result);
    }
    /* LOCK closes it: the same command refused, nothing changed */
    r = command_now(0x36, PLUMB_OP_LOCK, 0, 0.0f, now);
    FUZZ_CHECK(r.result == PLUMB_RESULT_OK && !plumb_node_unlocked(&node));
    const plumb_params before = node.params;
    r = command_now(0x37, PLUMB_OP_SET_PARAM, PLUMB_P_SCALE, 1.0f, now);
    FUZZ_CHECK(r.result == PLUMB_RESULT_LOCKED &&
                   memcmp(&node.params, &before, sizeof before) == 0,
               "SET_PARAM while locked: %u", r.result);
    cap_n = 0;
}

#endif /* PLUMB_FUZZ_NODE_COMMON_H */
