/*
 * fuzz_node: the node's frame handler (firmware/src/node.c,
 * plumb_node_on_frame, with the app behind it: firmware/src/app.c) on the
 * Linux HAL, interleaved with sample ISR calls and main-loop passes.
 *
 * Feeds: the first byte picks the starting configuration (lsq, adaline,
 * adaline-q31, ekf, kf-q31; tests/fuzz/fuzz_node_common.h), lock-step or
 * mailbox samples, the board's CPU budget or none, and whether a saved
 * configuration and a weights image are in storage. Then up to 256
 * operations: a frame (any 11-bit identifier or a raw 32-bit one, DLC 0..8,
 * any bytes; COMMAND frames built from an opcode, an index and a value from
 * a table of edge values or raw bits), a sample ISR (a code, an angle, or
 * a period without a sample), a main-loop pass at an advancing clock, or
 * main-loop passes until a pending job ends.
 *
 * Properties:
 *  - every COMMAND gets exactly one RESPONSE with its cmd_seq and opcode
 *    (index too), now or when its job ends (one job at a time: a command
 *    answered later means a job runs, and its answer comes once);
 *  - a refused command (RESPONSE result != 0, BAD_DLC included) leaves the
 *    configuration (node parameters, app configuration) and the estimator
 *    state (active slot, companion, kept weights, training and job state,
 *    the node's weights record) byte-identical; refused after its job: the
 *    same when nothing else ran meanwhile, else the configuration
 *    (PLUMB_FUZZ_NODE_REFUSAL=0 holds these back);
 *  - an OK answer means what it says: GET_PARAM / SET_PARAM carry the value
 *    in force, PING echoes its value, SELECT_ESTIMATOR runs that estimator,
 *    SET_PARAM put that value in force; the parameters in force always
 *    validate as a whole;
 *  - the maintenance mode (issue 11; the starting copies have it open, an
 *    UNLOCK with an odd index byte carries the node's key): LOCKED only
 *    while it is closed, RATE_LIMITED and BAD_KEY only for UNLOCK, which
 *    opens it when OK and changes nothing when refused; LOCK closes it;
 *  - the node sends only its own frames (identifier base + 3, DLC <= 8);
 *  - afterwards, pending work driven to its end, a known-good sequence is
 *    still answered as the protocol says (PING, GET_PARAM of every
 *    parameter, GET_VERSION, BAD_INDEX, UNKNOWN_OPCODE, SET_PARAM of a live
 *    parameter), the node's key opening the mode first (after the backoff
 *    wrong keys started, if any) and LOCK closing it again.
 */
#include <float.h>

#include "fuzz_node_common.h"

static const float values[32] = {
    0.0f, 1.0f, -1.0f, 0.5f, 2.0f, 3.0f, 4.0f, 5.0f, 7.0f, 8.0f, 10.0f, 20.0f, 50.0f,
    100.0f, 250.0f, 4096.0f, 4097.0f, 65535.0f, 65536.0f, 1e-5f, 1e-8f, 1e-3f, 1e30f, -1e30f,
    FLT_MAX, 0.0f /* inf */, 0.0f /* -inf */, 0.0f /* nan */, 3.5f, 1.9999f, 0.01f, 6.0f};

static float value_of(fuzz_in *in)
{
    const uint8_t b = fuzz_u8(in);
    if (b >= 0xE0u) {
        const uint32_t bits = fuzz_u32(in);
        float f;
        memcpy(&f, &bits, sizeof f);
        return f;
    }
    const unsigned i = b % 32u;
    if (i == 25) return INFINITY;
    if (i == 26) return -INFINITY;
    if (i == 27) return NAN;
    return values[i];
}

static const uint32_t bases[] = {
    PLUMB_ID_COMMAND, PLUMB_ID_COMMAND, PLUMB_ID_COMMAND, PLUMB_ID_COMMAND, PLUMB_ID_COMMAND,
    PLUMB_ID_SENSOR_SAMPLE, PLUMB_ID_SENSOR_SAMPLE, PLUMB_ID_TRAINING_TARGET,
    PLUMB_ID_TRAINING_TARGET, PLUMB_ID_RESPONSE, PLUMB_ID_STATUS, PLUMB_ID_ESTIMATE};

static int own_frame(uint32_t id)
{
    static const uint32_t out[] = {PLUMB_ID_RESPONSE, PLUMB_ID_ESTIMATE, PLUMB_ID_OSC_STATE,
                                   PLUMB_ID_ESTIMATE_INFO, PLUMB_ID_STATUS, PLUMB_ID_HEARTBEAT,
                                   PLUMB_ID_FW_VERSION, PLUMB_ID_RESET_REPORT};
    for (unsigned i = 0; i < sizeof out / sizeof out[0]; i++)
        if (id == out[i] + NODE_ID) return 1;
    return 0;
}

/* the deferred answer we wait for */
static struct {
    int active;
    uint8_t seq, opcode, index;
    float value;
    snapshot before;
    int dirty; /* something else changed state since the command */
} pend;

static snapshot before_cmd, after_cmd;

/* PLUMB_FUZZ_STATS=1: the answers seen, by opcode and result, at exit (to
 * see what a corpus reaches: fuzz_node -runs=0 CORPUS) */
static unsigned long seen[2][17][11];
static void stats_print(void)
{
    for (int d = 0; d < 2; d++)
        for (int o = 0; o < 17; o++) {
            unsigned long any = 0;
            for (int r = 0; r < 11; r++) any += seen[d][o][r];
            if (!any) continue;
            fprintf(stderr, "%s opcode %2d:", d ? "deferred" : "at once ", o);
            for (int r = 0; r < 11; r++) fprintf(stderr, " %lu", seen[d][o][r]);
            fputc('\n', stderr);
        }
}
static void stat_answer(int deferred, uint8_t op, uint8_t result)
{
    static int on = -1;
    if (on < 0) {
        on = fuzz_gate("PLUMB_FUZZ_STATS", 0) && getenv("PLUMB_FUZZ_STATS") != NULL;
        if (on) atexit(stats_print);
    }
    seen[deferred][op < 16 ? op : 16][result < 10 ? result : 10]++;
}

static void check_refusal(const snapshot *a, const snapshot *b, int config_only, uint8_t op,
                          uint8_t result, const char *when)
{
    const char *d = snap_diff(a, b, config_only);
    FUZZ_CHECK_GATED("PLUMB_FUZZ_NODE_REFUSAL", 1, d[0] == '\0',
                     "%s: opcode %u refused (result %u) but changed %s", when, op, result, d);
}

/* the frames sent since the last look: the node's own, and the one deferred answer */
static void look_at_sent(void)
{
    for (unsigned k = 0; k < cap_n; k++) {
        const hal_can_frame *f = &cap[k];
        FUZZ_CHECK(own_frame(f->id) && f->dlc <= 8, "sent id 0x%X dlc %u", (unsigned)f->id,
                   (unsigned)f->dlc);
        if (f->id != PLUMB_ID_RESPONSE + NODE_ID) continue;
        FUZZ_CHECK(pend.active, "a RESPONSE nobody waits for");
        struct plumb_can_response_t r;
        FUZZ_CHECK(plumb_can_response_unpack(&r, f->data, f->dlc) == 0 && f->dlc == 8);
        FUZZ_CHECK(r.cmd_seq == pend.seq && r.opcode == pend.opcode &&
                       (r.result != PLUMB_RESULT_OK || r.index == pend.index), /* else the reason */
                   "deferred answer %u/%u/%u to %u/%u/%u", r.cmd_seq, r.opcode, r.index, pend.seq,
                   pend.opcode, pend.index);
        FUZZ_CHECK(!plumb_node_busy(&node), "answered while still busy");
        pend.active = 0;
        stat_answer(1, r.opcode, r.result);
        if (r.result != PLUMB_RESULT_OK) {
            snap_take(&after_cmd);
            check_refusal(&pend.before, &after_cmd, pend.dirty ? 1 : 2, r.opcode, r.result,
                          "after its job");
        } else if (r.opcode == PLUMB_OP_SET_PARAM) {
            FUZZ_CHECK(r.index < PLUMB_P_COUNT && node.params.v[r.index] == (double)pend.value &&
                           r.value == pend.value,
                       "SET_PARAM %u OK after its job: %g in force, %g asked", r.index,
                       node.params.v[r.index], (double)pend.value);
        } else if (r.opcode == PLUMB_OP_SELECT_ESTIMATOR) {
            FUZZ_CHECK((double)pend.value == node.params.v[PLUMB_P_ESTIMATOR] &&
                           app.cfg.estimator == (plumb_estimator_id)(int)pend.value &&
                           atomic_load(&app.active)->id == app.cfg.estimator,
                       "SELECT_ESTIMATOR %g OK: running %d", (double)pend.value,
                       (int)app.cfg.estimator);
        }
    }
    cap_n = 0;
    FUZZ_CHECK(cap_lost == 0);
    FUZZ_CHECK(plumb_params_validate(&node.params, DT_S) == PLUMB_OK,
               "the parameters in force do not validate");
}

static void frame_op(fuzz_in *in)
{
    const uint8_t sel = fuzz_u8(in);
    plumb_can_frame f;
    memset(&f, 0, sizeof f);
    const unsigned nb = sizeof bases / sizeof bases[0];
    if (sel % 16u < nb) f.id = bases[sel % 16u] + NODE_ID;
    else if (sel % 16u == 12u) f.id = PLUMB_ID_COMMAND + ((NODE_ID + 1u + (sel >> 4)) & 15u);
    else if (sel % 16u == 15u) f.id = fuzz_u32(in); /* anything, also beyond 11 bits */
    else f.id = fuzz_u16(in) & 0x7FFu;
    const uint32_t base = plumb_proto_base(f.id, NODE_ID);
    const uint8_t d = fuzz_u8(in);
    const uint8_t natural = base == PLUMB_ID_SENSOR_SAMPLE ? 5u : 8u;
    f.dlc = d <= 8u ? d : natural;
    if (base == PLUMB_ID_COMMAND && (sel & 0x80u) == 0u) {
        /* a command from its fields */
        const uint8_t ob = fuzz_u8(in), ib = fuzz_u8(in);
        const struct plumb_can_command_t c = {.cmd_seq = fuzz_u8(in),
                                              .opcode = ob < 0xF0u ? (uint8_t)(ob % 16u) : ob,
                                              .index = ib < 0xF0u ? (uint8_t)(ib % 21u) : ib,
                                              .value = value_of(in)};
        (void)plumb_can_command_pack(f.data, &c, 8);
        if (c.opcode == PLUMB_OP_UNLOCK && (ib & 1u)) { /* the node's own key (issue 11) */
            const plumb_can_frame u = plumb_test_unlock_frame(&node, c.cmd_seq, node.sec.key);
            memcpy(f.data, u.data, 8);
        }
    } else if (base == PLUMB_ID_TRAINING_TARGET && (sel & 0x80u) == 0u) {
        const struct plumb_can_training_target_t t = {
            .component = fuzz_u8(in) % 4u, .seq = fuzz_u16(in), .value = value_of(in)};
        (void)plumb_can_training_target_pack(f.data, &t, 8);
    } else {
        fuzz_bytes(in, f.data, 8);
    }
    if (base == PLUMB_ID_COMMAND && f.data[1] == PLUMB_OP_SET_PARAM && f.data[2] == PLUMB_P_NODE) {
        /* the node number stays NODE_ID (its change: test_node.c, test_bxcan.c, the VM
         * stage): every property here keeps the node's identifiers */
        const float keep = (float)NODE_ID;
        memcpy(&f.data[4], &keep, sizeof keep);
    }
    for (unsigned i = f.dlc; i < 8u; i++) f.data[i] = (uint8_t)(sel * 31u + i); /* beyond the DLC */

    if (base != PLUMB_ID_COMMAND) {
        if (pend.active && (base == PLUMB_ID_SENSOR_SAMPLE || base == PLUMB_ID_TRAINING_TARGET))
            pend.dirty = 1; /* lock-step: the ISR ran */
        plumb_can_frame out;
        FUZZ_CHECK(plumb_node_on_frame(&node, &f, &out) == 0, "answered a non-command");
        return;
    }
    const int had_job = plumb_node_busy(&node);
    const int was_unlocked = plumb_node_unlocked(&node);
    snap_take(&before_cmd);
    const plumb_params p0 = node.params;
    plumb_can_frame out;
    memset(&out, 0, sizeof out);
    const int now = plumb_node_on_frame(&node, &f, &out);
    const uint8_t seq = f.dlc > 0 ? f.data[0] : 0, op = f.dlc > 1 ? f.data[1] : 0;
    const uint8_t idx = f.data[2];
    if (!now) {
        /* answered later: a job started (none ran before) */
        FUZZ_CHECK(f.dlc == 8, "a short command deferred");
        FUZZ_CHECK(!had_job && plumb_node_busy(&node), "deferred without a job of its own");
        FUZZ_CHECK(!pend.active);
        pend.active = 1;
        pend.seq = seq;
        pend.opcode = op;
        pend.index = idx;
        memcpy(&pend.value, f.data + 4, sizeof pend.value); /* little-endian float32 (x86) */
        pend.before = before_cmd;
        pend.dirty = 0;
        FUZZ_CHECK(cap_n == 0 || cap[cap_n - 1].id != PLUMB_ID_RESPONSE + NODE_ID);
        return;
    }
    FUZZ_CHECK(out.id == PLUMB_ID_RESPONSE + NODE_ID && out.dlc == 8, "response 0x%X/%u",
               (unsigned)out.id, (unsigned)out.dlc);
    struct plumb_can_response_t r;
    FUZZ_CHECK(plumb_can_response_unpack(&r, out.data, out.dlc) == 0);
    FUZZ_CHECK(r.cmd_seq == seq && r.opcode == op, "answer %u/%u to %u/%u", r.cmd_seq, r.opcode,
               seq, op);
    FUZZ_CHECK(r.result <= PLUMB_RESULT_BAD_KEY, "result %u", r.result);
    /* LOCKED only while locked; the maintenance results only for UNLOCK */
    FUZZ_CHECK(r.result != PLUMB_RESULT_LOCKED || !plumb_node_unlocked(&node), "LOCKED while open");
    FUZZ_CHECK(!(r.result == PLUMB_RESULT_RATE_LIMITED || r.result == PLUMB_RESULT_BAD_KEY) ||
                   op == PLUMB_OP_UNLOCK,
               "opcode %u answered %u", op, r.result);
    if (op == PLUMB_OP_UNLOCK && r.result == PLUMB_RESULT_OK) FUZZ_CHECK(plumb_node_unlocked(&node));
    if (op == PLUMB_OP_LOCK && f.dlc == 8) FUZZ_CHECK(!plumb_node_unlocked(&node));
    if (op == PLUMB_OP_UNLOCK && r.result != PLUMB_RESULT_OK)
        FUZZ_CHECK(plumb_node_unlocked(&node) == was_unlocked, "a refused UNLOCK changed the mode");
    FUZZ_CHECK((f.dlc != 8) == (r.result == PLUMB_RESULT_BAD_DLC));
    if (f.dlc == 8 && r.result == PLUMB_RESULT_OK) FUZZ_CHECK(r.index == idx); /* a refusal: the reason (1.5) */
    stat_answer(0, op, r.result);
    if (r.result != PLUMB_RESULT_OK) {
        snap_take(&after_cmd);
        check_refusal(&before_cmd, &after_cmd, 0, op, r.result, "at once");
        return;
    }
    if (pend.active) pend.dirty = 1;
    struct plumb_can_command_t c;
    (void)plumb_can_command_unpack(&c, f.data, 8);
    switch (op) {
    case PLUMB_OP_PING:
        FUZZ_CHECK(memcmp(&r.value, &c.value, sizeof c.value) == 0 || (isnan(r.value) && isnan(c.value)));
        break;
    case PLUMB_OP_GET_PARAM:
        FUZZ_CHECK(idx < PLUMB_P_COUNT && r.value == (float)node.params.v[idx]);
        break;
    case PLUMB_OP_SET_PARAM:
        FUZZ_CHECK(idx < PLUMB_P_COUNT && node.params.v[idx] == (double)c.value &&
                       r.value == c.value,
                   "SET_PARAM %u OK: %g in force, %g asked", idx, node.params.v[idx],
                   (double)c.value);
        for (unsigned i = 0; i < PLUMB_P_COUNT; i++)
            FUZZ_CHECK(i == idx || memcmp(&node.params.v[i], &p0.v[i], sizeof p0.v[i]) == 0);
        break;
    case PLUMB_OP_SELECT_ESTIMATOR:
        FUZZ_CHECK((double)c.value == node.params.v[PLUMB_P_ESTIMATOR] &&
                   app.cfg.estimator == (plumb_estimator_id)(int)c.value);
        break;
    default: break;
    }
}

static void isr_op(fuzz_in *in, uint8_t op)
{
    if (pend.active) pend.dirty = 1;
    hal_sample s = {.seq = fuzz_u16(in)};
    if (op & 0x10u) {
        s.angle_rad = value_of(in);
    } else {
        s.is_code = 1;
        s.code = ((int32_t)(fuzz_u32(in) << 8)) >> 8; /* 24 bits, sign extended */
    }
    switch ((op >> 5) & 3u) {
    case 0:
    case 1: hal_linux_sensor_deliver(&s); break;
    case 2:
        hal_linux_sensor_inject(&s);
        hal_linux_sensor_tick();
        break;
    default: hal_linux_sensor_tick(); break; /* late, or the sample waiting */
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    setup_once();
    fuzz_in in = {.p = data, .n = size};
    const uint8_t flags = fuzz_u8(&in);
    const int g = (flags & 7u) % G_COUNT;
    restore(g, (flags & 8u) == 0u, (flags & 16u) != 0u);
    if (flags & 32u) fuzz_write_file(config_file, stored_config, stored_config_n);
    if (flags & 64u) fuzz_write_file(weights_file, stored_weights, stored_weights_n);
    memset(&pend, 0, sizeof pend);
    uint32_t now = 0;

    for (unsigned ops = 0; fuzz_left(&in) && ops < 256u; ops++) {
        const uint8_t op = fuzz_u8(&in);
        switch (op & 3u) {
        case 0:
        case 1: frame_op(&in); break;
        case 2: isr_op(&in, op); break;
        default:
            if (op & 4u) {
                now += (uint32_t)(op >> 3) * 37u;
                plumb_node_poll(&node, now);
            } else { /* main-loop passes until the job ends (a few thousand at most) */
                for (unsigned i = 0; i < 200000u && plumb_node_busy(&node); i++)
                    plumb_node_poll(&node, now++);
                FUZZ_CHECK(!plumb_node_busy(&node), "a job that does not end");
            }
            break;
        }
        look_at_sent();
    }
    /* the end: pending work done, then the plain commands */
    for (unsigned i = 0; i < 200000u && plumb_node_busy(&node); i++) {
        plumb_node_poll(&node, now++);
        look_at_sent();
    }
    FUZZ_CHECK(!plumb_node_busy(&node) && !pend.active, "a job that does not end");
    look_at_sent();
    known_good(&now);
    return 0;
}
