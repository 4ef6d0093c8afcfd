#include "plumb/proto.h"

#include <string.h>

#include "plumb/gen/plumb_can.h"

uint32_t plumb_proto_base(uint32_t id, uint32_t node)
{
    static const uint32_t bases[] = {
        PLUMB_ID_SENSOR_SAMPLE, PLUMB_ID_COMMAND, PLUMB_ID_RESPONSE, PLUMB_ID_TRAINING_TARGET,
        PLUMB_ID_ESTIMATE, PLUMB_ID_OSC_STATE, PLUMB_ID_ESTIMATE_INFO, PLUMB_ID_STATUS,
        PLUMB_ID_HEARTBEAT, PLUMB_ID_FW_VERSION, PLUMB_ID_RESET_REPORT};
    for (unsigned i = 0; i < sizeof bases / sizeof bases[0]; i++) {
        if (id == bases[i] + node) { return bases[i]; }
    }
    return 0;
}

static void frame(plumb_can_frame *f, uint32_t base, uint32_t node, int len)
{
    f->id = plumb_proto_id(base, node);
    f->dlc = (uint8_t)len;
}

void plumb_proto_encode_record(const plumb_record *r, uint32_t node, plumb_can_frame out[3])
{
    (void)memset(out, 0, 3u * sizeof *out);
    const struct plumb_can_estimate_t est = {.alpha_r = r->est.alpha_r, .accel = r->accel_mps2};
    frame(&out[0], PLUMB_ID_ESTIMATE, node, plumb_can_estimate_pack(out[0].data, &est, 8));
    const struct plumb_can_osc_state_t osc = {.alpha_c = r->est.alpha_c, .alpha_s = r->est.alpha_s};
    frame(&out[1], PLUMB_ID_OSC_STATE, node, plumb_can_osc_state_pack(out[1].data, &osc, 8));
    const uint32_t fl = r->est.flags;
    const struct plumb_can_estimate_info_t info = {
        .seq = (uint16_t)r->seq,
        .estimator = r->estimator,
        .valid = (fl & PLUMB_EST_VALID) ? 1u : 0u,
        .training = (fl & PLUMB_EST_TRAINING) ? 1u : 0u,
        .trained = (fl & PLUMB_EST_TRAINED) ? 1u : 0u,
        .no_target = (fl & PLUMB_EST_NOTARGET) ? 1u : 0u,
        .rejected = (fl & PLUMB_EST_REJECTED) ? 1u : 0u,
        .sensor_fault = (fl & PLUMB_EST_SENSOR_FAULT) ? 1u : 0u,
        .out_of_range = (fl & PLUMB_EST_RANGE) ? 1u : 0u,
        .step = (fl & PLUMB_EST_STEP) ? 1u : 0u,
        .diverged = (fl & PLUMB_EST_DIVERGED) ? 1u : 0u,
        .innovation = r->est.innovation};
    frame(&out[2], PLUMB_ID_ESTIMATE_INFO, node,
          plumb_can_estimate_info_pack(out[2].data, &info, 8));
}

void plumb_proto_encode_status(const struct plumb_can_status_t *s, uint32_t node, plumb_can_frame *f)
{
    (void)memset(f, 0, sizeof *f);
    frame(f, PLUMB_ID_STATUS, node, plumb_can_status_pack(f->data, s, sizeof f->data));
}

void plumb_proto_encode_response(const struct plumb_can_response_t *r, uint32_t node,
                                 plumb_can_frame *f)
{
    (void)memset(f, 0, sizeof *f);
    frame(f, PLUMB_ID_RESPONSE, node, plumb_can_response_pack(f->data, r, sizeof f->data));
}

void plumb_proto_encode_heartbeat(uint32_t uptime_ms, uint8_t state, uint8_t counter, uint32_t node,
                                  plumb_can_frame *f)
{
    const struct plumb_can_heartbeat_t h = {.uptime_ms = uptime_ms,
                                            .state = state,
                                            .counter = counter,
                                            .proto_major = PLUMB_PROTO_MAJOR,
                                            .proto_minor = PLUMB_PROTO_MINOR};
    (void)memset(f, 0, sizeof *f);
    frame(f, PLUMB_ID_HEARTBEAT, node, plumb_can_heartbeat_pack(f->data, &h, sizeof f->data));
}

void plumb_proto_encode_fw_version(uint8_t fw_major, uint8_t fw_minor, uint8_t fw_patch,
                                   uint32_t node, plumb_can_frame *f)
{
    const struct plumb_can_fw_version_t v = {.proto_major = PLUMB_PROTO_MAJOR,
                                             .proto_minor = PLUMB_PROTO_MINOR,
                                             .fw_major = fw_major,
                                             .fw_minor = fw_minor,
                                             .fw_patch = fw_patch,
                                             .build = 0};
    (void)memset(f, 0, sizeof *f);
    frame(f, PLUMB_ID_FW_VERSION, node, plumb_can_fw_version_pack(f->data, &v, sizeof f->data));
}

void plumb_proto_encode_reset_report(uint8_t page, uint8_t cause, uint16_t count, uint32_t pc,
                                     uint32_t cfsr, uint32_t node, plumb_can_frame *f)
{
    const struct plumb_can_reset_report_t r = {
        .page = page, .cause = cause, .count = count, .pc = pc, .cfsr = cfsr};
    (void)memset(f, 0, sizeof *f);
    frame(f, PLUMB_ID_RESET_REPORT, node, plumb_can_reset_report_pack(f->data, &r, sizeof f->data));
}

int plumb_proto_decode_sample(const plumb_can_frame *f, uint16_t *seq, int32_t *code)
{
    struct plumb_can_sensor_sample_t s;
    if (f->dlc != PLUMB_CAN_SENSOR_SAMPLE_LENGTH ||
        plumb_can_sensor_sample_unpack(&s, f->data, f->dlc) != 0) {
        return -1;
    }
    *seq = s.seq;
    *code = s.code;
    return 0;
}

int plumb_proto_decode_target(const plumb_can_frame *f, uint8_t *component, uint16_t *seq,
                              float *value)
{
    struct plumb_can_training_target_t t;
    if (f->dlc != PLUMB_CAN_TRAINING_TARGET_LENGTH ||
        plumb_can_training_target_unpack(&t, f->data, f->dlc) != 0 || t.component > 2u) {
        return -1;
    }
    *component = t.component;
    *seq = t.seq;
    *value = t.value;
    return 0;
}
