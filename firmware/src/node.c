#include "plumb/node.h"

#include <math.h>
#include <stddef.h>
#include <string.h>

#include "plumb/gen/plumb_can.h"

#define STATUS_PERIOD_MS 100u
#define HEARTBEAT_PERIOD_MS 1000u
#define STATUS_PAGES 9u
#define CONFIG_MAGIC 0x424d4c50u /* "PLMB" */

void plumb_node_send(plumb_node *n, const plumb_can_frame *f)
{
    if (hal_can_send(f) != 0) n->cnt.tx_dropped++;
}

static void send_version(plumb_node *n)
{
    const struct plumb_can_fw_version_t v = {.proto_major = PLUMB_PROTO_MAJOR,
                                             .proto_minor = PLUMB_PROTO_MINOR,
                                             .fw_major = PLUMB_FW_MAJOR,
                                             .fw_minor = PLUMB_FW_MINOR,
                                             .fw_patch = PLUMB_FW_PATCH,
                                             .build = 0};
    plumb_can_frame f = {.id = plumb_proto_id(PLUMB_ID_FW_VERSION, n->node)};
    f.dlc = (uint8_t)plumb_can_fw_version_pack(f.data, &v, sizeof f.data);
    plumb_node_send(n, &f);
}

plumb_status plumb_node_init(plumb_node *n, plumb_app *app, const plumb_params *params,
                             double dt_s, uint32_t node)
{
    if (n == NULL || app == NULL || params == NULL) return PLUMB_ERR_NULL;
    if (node > PLUMB_NODE_MAX) return PLUMB_ERR_VALUE;
    plumb_status st = plumb_params_validate(params, dt_s);
    if (st != PLUMB_OK) return st;
    plumb_app_config cfg;
    plumb_params_to_config(params, dt_s, 0.0, &cfg);
    st = plumb_app_init(app, &cfg);
    if (st != PLUMB_OK) return st;
    memset(n, 0, sizeof *n);
    n->app = app;
    n->params = *params;
    n->dt_s = dt_s;
    n->node = node;
    send_version(n);
    return PLUMB_OK;
}

/* ---- commands ------------------------------------------------------------ */

static uint8_t mode_of(const plumb_node *n)
{
    if (n->config_error) return PLUMB_MODE_FAULT;
    if (plumb_app_training(n->app)) return PLUMB_MODE_TRAINING;
    return PLUMB_MODE_RUN;
}

/* Apply new parameters: validate everything first, then rebuild with the
 * ISR masked. Returns a RESPONSE result code. */
static uint8_t apply_params(plumb_node *n, const plumb_params *p, int redesign)
{
    if (plumb_params_validate(p, n->dt_s) != PLUMB_OK) return PLUMB_RESULT_REJECTED;
    plumb_app_config cfg;
    plumb_params_to_config(p, n->dt_s, 0.0, &cfg);
    hal_isr_lock();
    plumb_status st;
    if (redesign) {
        st = plumb_app_reconfigure(n->app, &cfg);
    } else {
        st = PLUMB_OK;
        n->app->scale = (float)cfg.scale_mps2_per_rad;
        n->app->null_rad = (float)cfg.null_rad;
        n->app->lsb_rad = (float)cfg.lsb_rad;
        n->app->cfg.scale_mps2_per_rad = cfg.scale_mps2_per_rad;
        n->app->cfg.null_rad = cfg.null_rad;
        n->app->cfg.lsb_rad = cfg.lsb_rad;
        if (cfg.estimator != n->app->cfg.estimator) st = plumb_app_select(n->app, cfg.estimator);
    }
    hal_isr_unlock();
    if (st != PLUMB_OK) return PLUMB_RESULT_REJECTED;
    n->params = *p;
    return PLUMB_RESULT_OK;
}

/* Saved configuration: magic, count, the parameters, a checksum. */
typedef struct {
    uint32_t magic, count;
    double v[PLUMB_P_COUNT];
    uint32_t sum;
} saved_config;

static uint32_t checksum(const saved_config *c)
{
    const uint8_t *b = (const uint8_t *)c;
    uint32_t h = 2166136261u; /* FNV-1a over everything before sum */
    for (size_t i = 0; i < offsetof(saved_config, sum); i++) h = (h ^ b[i]) * 16777619u;
    return h;
}

static uint8_t save_config(const plumb_node *n)
{
    saved_config c;
    memset(&c, 0, sizeof c);
    c.magic = CONFIG_MAGIC;
    c.count = PLUMB_P_COUNT;
    memcpy(c.v, n->params.v, sizeof c.v);
    c.sum = checksum(&c);
    return hal_config_save(&c, sizeof c) == 0 ? PLUMB_RESULT_OK : PLUMB_RESULT_STORAGE_ERROR;
}

static uint8_t load_config(plumb_node *n)
{
    saved_config c;
    if (hal_config_load(&c, sizeof c) != 0 || c.magic != CONFIG_MAGIC ||
        c.count != PLUMB_P_COUNT || c.sum != checksum(&c))
        return PLUMB_RESULT_STORAGE_ERROR;
    plumb_params p;
    memcpy(p.v, c.v, sizeof p.v);
    return apply_params(n, &p, 1);
}

static uint8_t command(plumb_node *n, const struct plumb_can_command_t *c, float *value)
{
    switch (c->opcode) {
    case PLUMB_OP_SELECT_ESTIMATOR: {
        plumb_params p = n->params;
        if (plumb_param_check(PLUMB_P_ESTIMATOR, c->value) != PLUMB_OK)
            return PLUMB_RESULT_OUT_OF_RANGE;
        p.v[PLUMB_P_ESTIMATOR] = c->value;
        const uint8_t r = apply_params(n, &p, 0);
        *value = (float)n->params.v[PLUMB_P_ESTIMATOR];
        return r;
    }
    case PLUMB_OP_RESET:
        hal_isr_lock();
        plumb_app_reset(n->app);
        hal_isr_unlock();
        return PLUMB_RESULT_OK;
    case PLUMB_OP_TRAIN_START:
    case PLUMB_OP_TRAIN_STOP:
    {
        if (!plumb_estimator_is_adaline(n->app->cfg.estimator)) return PLUMB_RESULT_REJECTED;
        hal_isr_lock();
        (void)plumb_app_train(n->app, c->opcode == PLUMB_OP_TRAIN_START);
        hal_isr_unlock();
        return PLUMB_RESULT_OK;
    }
    case PLUMB_OP_GET_PARAM:
        if (c->index >= PLUMB_P_COUNT) return PLUMB_RESULT_BAD_INDEX;
        *value = (float)n->params.v[c->index];
        return PLUMB_RESULT_OK;
    case PLUMB_OP_SET_PARAM: {
        if (c->index >= PLUMB_P_COUNT) return PLUMB_RESULT_BAD_INDEX;
        if (plumb_param_check(c->index, c->value) != PLUMB_OK) {
            *value = (float)n->params.v[c->index];
            return PLUMB_RESULT_OUT_OF_RANGE;
        }
        plumb_params p = n->params;
        p.v[c->index] = c->value;
        const uint8_t r = apply_params(n, &p, plumb_param_redesigns(c->index));
        *value = (float)n->params.v[c->index];
        return r;
    }
    case PLUMB_OP_SAVE_CONFIG: return save_config(n);
    case PLUMB_OP_LOAD_CONFIG: return load_config(n);
    case PLUMB_OP_GET_VERSION:
        send_version(n);
        *value = (float)(PLUMB_PROTO_MAJOR * 256u + PLUMB_PROTO_MINOR);
        return PLUMB_RESULT_OK;
    case PLUMB_OP_PING: *value = c->value; return PLUMB_RESULT_OK;
    default: return PLUMB_RESULT_UNKNOWN_OPCODE;
    }
}

static void training_target(plumb_node *n, const plumb_can_frame *in)
{
    uint8_t comp;
    uint16_t seq;
    float value;
    if (plumb_proto_decode_target(in, &comp, &seq, &value) != 0 || !isfinite(value)) {
        n->cnt.rx_ignored++;
        return;
    }
    if (seq != n->tgt_seq || n->tgt_mask == 0) {
        n->tgt_seq = seq;
        n->tgt_mask = 0;
    }
    n->tgt[comp] = value;
    n->tgt_mask |= (uint8_t)(1u << comp);
    if (n->tgt_mask == 7u) {
        plumb_app_set_target(n->app, n->tgt, seq);
        n->tgt_mask = 0;
    }
}

int plumb_node_on_frame(plumb_node *n, const plumb_can_frame *in, plumb_can_frame *resp)
{
    const uint32_t base = plumb_proto_base(in->id, n->node);
    if (base == PLUMB_ID_TRAINING_TARGET) {
        training_target(n, in);
        return 0;
    }
    if (base != PLUMB_ID_COMMAND) {
        n->cnt.rx_ignored++;
        return 0;
    }
    struct plumb_can_response_t r = {0};
    if (in->dlc != PLUMB_CAN_COMMAND_LENGTH) {
        r.cmd_seq = in->dlc > 0 ? in->data[0] : 0;
        r.opcode = in->dlc > 1 ? in->data[1] : 0;
        r.result = PLUMB_RESULT_BAD_DLC;
    } else {
        struct plumb_can_command_t c;
        (void)plumb_can_command_unpack(&c, in->data, in->dlc);
        r.cmd_seq = c.cmd_seq;
        r.opcode = c.opcode;
        r.index = c.index;
        float value = 0.0f;
        r.result = command(n, &c, &value);
        r.value = value;
    }
    resp->id = plumb_proto_id(PLUMB_ID_RESPONSE, n->node);
    resp->dlc = (uint8_t)plumb_can_response_pack(resp->data, &r, sizeof resp->data);
    return 1;
}

/* ---- periodic ------------------------------------------------------------ */

static void send_status(plumb_node *n)
{
    const plumb_app_counters *a = &n->app->cnt;
    struct plumb_can_status_t s = {.page = n->status_page};
    switch (n->status_page) {
    case 0:
        /* flags over the last cycle of pages (about 1 s) */
        n->cnt.stale = a->stale != n->last_stale;
        n->cnt.sensor_missing = a->isr_calls != n->last_isr_calls &&
                                a->processed == n->last_processed;
        n->last_stale = a->stale;
        n->last_isr_calls = a->isr_calls;
        n->last_processed = a->processed;
        s.mode = mode_of(n);
        s.estimator = (uint8_t)n->app->cfg.estimator;
        s.stale_sample = n->cnt.stale;
        s.sensor_missing = n->cnt.sensor_missing;
        s.queue_overflow = a->queue_full > 0;
        s.tx_overflow = n->cnt.tx_dropped > 0;
        s.bus_error = n->cnt.bus_error;
        s.error_passive = n->cnt.error_passive;
        s.bus_off = n->cnt.bus_off;
        s.config_error = n->config_error;
        s.telemetry_divider = (uint16_t)n->params.v[PLUMB_P_TELEMETRY_DIVIDER];
        s.isr_load = (uint16_t)(n->cnt.isr_load_x100 > 65535u ? 65535u : n->cnt.isr_load_x100);
        break;
    case 1: s.samples_received = n->cnt.samples_received; break;
    case 2: s.samples_processed = a->processed; break;
    case 3: s.samples_missed = n->cnt.samples_missed; break;
    case 4: s.samples_late = a->stale; break;
    case 5: s.tx_dropped = n->cnt.tx_dropped; break;
    case 6: s.rx_ignored = n->cnt.rx_ignored; break;
    case 7: s.bus_errors = n->cnt.bus_errors; break;
    default: s.isr_cycles_max = n->cnt.isr_max; break;
    }
    plumb_can_frame f = {.id = plumb_proto_id(PLUMB_ID_STATUS, n->node)};
    f.dlc = (uint8_t)plumb_can_status_pack(f.data, &s, sizeof f.data);
    plumb_node_send(n, &f);
    n->status_page = (uint8_t)((n->status_page + 1u) % STATUS_PAGES);
}

static void send_heartbeat(plumb_node *n, uint32_t now_ms)
{
    const struct plumb_can_heartbeat_t h = {.uptime_ms = now_ms,
                                            .state = mode_of(n),
                                            .counter = n->hb_counter++,
                                            .proto_major = PLUMB_PROTO_MAJOR,
                                            .proto_minor = PLUMB_PROTO_MINOR};
    plumb_can_frame f = {.id = plumb_proto_id(PLUMB_ID_HEARTBEAT, n->node)};
    f.dlc = (uint8_t)plumb_can_heartbeat_pack(f.data, &h, sizeof f.data);
    plumb_node_send(n, &f);
}

/* a >= b on a wrapping millisecond clock */
static int due(uint32_t now, uint32_t at) { return (int32_t)(now - at) >= 0; }

void plumb_node_poll(plumb_node *n, uint32_t now_ms)
{
    plumb_record r;
    const uint32_t divider = (uint32_t)n->params.v[PLUMB_P_TELEMETRY_DIVIDER];
    while (plumb_app_pop(n->app, &r) == 0) {
        if (++n->decim < divider) continue;
        n->decim = 0;
        plumb_can_frame f[3];
        plumb_proto_encode_record(&r, n->node, f);
        for (int i = 0; i < 3; i++) plumb_node_send(n, &f[i]);
    }
    if (due(now_ms, n->next_status_ms)) {
        send_status(n);
        n->next_status_ms = now_ms + STATUS_PERIOD_MS;
    }
    if (due(now_ms, n->next_heartbeat_ms)) {
        send_heartbeat(n, now_ms);
        n->next_heartbeat_ms = now_ms + HEARTBEAT_PERIOD_MS;
    }
}
