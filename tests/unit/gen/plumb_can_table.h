/* Generated from tools/plumb.dbc by python -m plumb_tools.codegen; do not edit. */
#ifndef PLUMB_CAN_TABLE_H
#define PLUMB_CAN_TABLE_H

#include <stddef.h>
#include "plumb/gen/plumb_can.h"

typedef enum { PT_U8, PT_U16, PT_U32, PT_I8, PT_I16, PT_I32, PT_F32 } pt_type;
#define PT_TYPE(x) _Generic((x), uint8_t: PT_U8, uint16_t: PT_U16, uint32_t: PT_U32, \
    int8_t: PT_I8, int16_t: PT_I16, int32_t: PT_I32, float: PT_F32)
typedef struct { const char *name; size_t offset; pt_type type; } pt_field;
typedef struct {
    const char *name; unsigned frame_id; unsigned length; size_t size;
    int (*pack)(uint8_t *dst, const void *src, size_t size);
    int (*unpack)(void *dst, const uint8_t *src, size_t size);
    pt_field fields[57];  /* NULL-terminated */
} pt_message;

static int pt_pack_sensor_sample(uint8_t *d, const void *s, size_t z)
{ return plumb_can_sensor_sample_pack(d, (const struct plumb_can_sensor_sample_t *)s, z); }
static int pt_unpack_sensor_sample(void *d, const uint8_t *s, size_t z)
{ return plumb_can_sensor_sample_unpack((struct plumb_can_sensor_sample_t *)d, s, z); }
static int pt_pack_command(uint8_t *d, const void *s, size_t z)
{ return plumb_can_command_pack(d, (const struct plumb_can_command_t *)s, z); }
static int pt_unpack_command(void *d, const uint8_t *s, size_t z)
{ return plumb_can_command_unpack((struct plumb_can_command_t *)d, s, z); }
static int pt_pack_response(uint8_t *d, const void *s, size_t z)
{ return plumb_can_response_pack(d, (const struct plumb_can_response_t *)s, z); }
static int pt_unpack_response(void *d, const uint8_t *s, size_t z)
{ return plumb_can_response_unpack((struct plumb_can_response_t *)d, s, z); }
static int pt_pack_training_target(uint8_t *d, const void *s, size_t z)
{ return plumb_can_training_target_pack(d, (const struct plumb_can_training_target_t *)s, z); }
static int pt_unpack_training_target(void *d, const uint8_t *s, size_t z)
{ return plumb_can_training_target_unpack((struct plumb_can_training_target_t *)d, s, z); }
static int pt_pack_estimate(uint8_t *d, const void *s, size_t z)
{ return plumb_can_estimate_pack(d, (const struct plumb_can_estimate_t *)s, z); }
static int pt_unpack_estimate(void *d, const uint8_t *s, size_t z)
{ return plumb_can_estimate_unpack((struct plumb_can_estimate_t *)d, s, z); }
static int pt_pack_osc_state(uint8_t *d, const void *s, size_t z)
{ return plumb_can_osc_state_pack(d, (const struct plumb_can_osc_state_t *)s, z); }
static int pt_unpack_osc_state(void *d, const uint8_t *s, size_t z)
{ return plumb_can_osc_state_unpack((struct plumb_can_osc_state_t *)d, s, z); }
static int pt_pack_estimate_info(uint8_t *d, const void *s, size_t z)
{ return plumb_can_estimate_info_pack(d, (const struct plumb_can_estimate_info_t *)s, z); }
static int pt_unpack_estimate_info(void *d, const uint8_t *s, size_t z)
{ return plumb_can_estimate_info_unpack((struct plumb_can_estimate_info_t *)d, s, z); }
static int pt_pack_status(uint8_t *d, const void *s, size_t z)
{ return plumb_can_status_pack(d, (const struct plumb_can_status_t *)s, z); }
static int pt_unpack_status(void *d, const uint8_t *s, size_t z)
{ return plumb_can_status_unpack((struct plumb_can_status_t *)d, s, z); }
static int pt_pack_heartbeat(uint8_t *d, const void *s, size_t z)
{ return plumb_can_heartbeat_pack(d, (const struct plumb_can_heartbeat_t *)s, z); }
static int pt_unpack_heartbeat(void *d, const uint8_t *s, size_t z)
{ return plumb_can_heartbeat_unpack((struct plumb_can_heartbeat_t *)d, s, z); }
static int pt_pack_fw_version(uint8_t *d, const void *s, size_t z)
{ return plumb_can_fw_version_pack(d, (const struct plumb_can_fw_version_t *)s, z); }
static int pt_unpack_fw_version(void *d, const uint8_t *s, size_t z)
{ return plumb_can_fw_version_unpack((struct plumb_can_fw_version_t *)d, s, z); }
static int pt_pack_reset_report(uint8_t *d, const void *s, size_t z)
{ return plumb_can_reset_report_pack(d, (const struct plumb_can_reset_report_t *)s, z); }
static int pt_unpack_reset_report(void *d, const uint8_t *s, size_t z)
{ return plumb_can_reset_report_unpack((struct plumb_can_reset_report_t *)d, s, z); }

static const pt_message PT_MESSAGES[] = {
    {"SENSOR_SAMPLE", 0x040u, 5u, sizeof(struct plumb_can_sensor_sample_t), pt_pack_sensor_sample, pt_unpack_sensor_sample, {
        {"seq", offsetof(struct plumb_can_sensor_sample_t, seq), PT_TYPE(((struct plumb_can_sensor_sample_t *)0)->seq)},
        {"code", offsetof(struct plumb_can_sensor_sample_t, code), PT_TYPE(((struct plumb_can_sensor_sample_t *)0)->code)},
    }},
    {"COMMAND", 0x080u, 8u, sizeof(struct plumb_can_command_t), pt_pack_command, pt_unpack_command, {
        {"cmd_seq", offsetof(struct plumb_can_command_t, cmd_seq), PT_TYPE(((struct plumb_can_command_t *)0)->cmd_seq)},
        {"opcode", offsetof(struct plumb_can_command_t, opcode), PT_TYPE(((struct plumb_can_command_t *)0)->opcode)},
        {"index", offsetof(struct plumb_can_command_t, index), PT_TYPE(((struct plumb_can_command_t *)0)->index)},
        {"value", offsetof(struct plumb_can_command_t, value), PT_TYPE(((struct plumb_can_command_t *)0)->value)},
    }},
    {"RESPONSE", 0x090u, 8u, sizeof(struct plumb_can_response_t), pt_pack_response, pt_unpack_response, {
        {"cmd_seq", offsetof(struct plumb_can_response_t, cmd_seq), PT_TYPE(((struct plumb_can_response_t *)0)->cmd_seq)},
        {"opcode", offsetof(struct plumb_can_response_t, opcode), PT_TYPE(((struct plumb_can_response_t *)0)->opcode)},
        {"result", offsetof(struct plumb_can_response_t, result), PT_TYPE(((struct plumb_can_response_t *)0)->result)},
        {"index", offsetof(struct plumb_can_response_t, index), PT_TYPE(((struct plumb_can_response_t *)0)->index)},
        {"reason", offsetof(struct plumb_can_response_t, reason), PT_TYPE(((struct plumb_can_response_t *)0)->reason)},
        {"value", offsetof(struct plumb_can_response_t, value), PT_TYPE(((struct plumb_can_response_t *)0)->value)},
    }},
    {"TRAINING_TARGET", 0x0c0u, 8u, sizeof(struct plumb_can_training_target_t), pt_pack_training_target, pt_unpack_training_target, {
        {"component", offsetof(struct plumb_can_training_target_t, component), PT_TYPE(((struct plumb_can_training_target_t *)0)->component)},
        {"seq", offsetof(struct plumb_can_training_target_t, seq), PT_TYPE(((struct plumb_can_training_target_t *)0)->seq)},
        {"value", offsetof(struct plumb_can_training_target_t, value), PT_TYPE(((struct plumb_can_training_target_t *)0)->value)},
    }},
    {"ESTIMATE", 0x200u, 8u, sizeof(struct plumb_can_estimate_t), pt_pack_estimate, pt_unpack_estimate, {
        {"alpha_r", offsetof(struct plumb_can_estimate_t, alpha_r), PT_TYPE(((struct plumb_can_estimate_t *)0)->alpha_r)},
        {"accel", offsetof(struct plumb_can_estimate_t, accel), PT_TYPE(((struct plumb_can_estimate_t *)0)->accel)},
    }},
    {"OSC_STATE", 0x210u, 8u, sizeof(struct plumb_can_osc_state_t), pt_pack_osc_state, pt_unpack_osc_state, {
        {"alpha_c", offsetof(struct plumb_can_osc_state_t, alpha_c), PT_TYPE(((struct plumb_can_osc_state_t *)0)->alpha_c)},
        {"alpha_s", offsetof(struct plumb_can_osc_state_t, alpha_s), PT_TYPE(((struct plumb_can_osc_state_t *)0)->alpha_s)},
    }},
    {"ESTIMATE_INFO", 0x220u, 8u, sizeof(struct plumb_can_estimate_info_t), pt_pack_estimate_info, pt_unpack_estimate_info, {
        {"seq", offsetof(struct plumb_can_estimate_info_t, seq), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->seq)},
        {"estimator", offsetof(struct plumb_can_estimate_info_t, estimator), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->estimator)},
        {"valid", offsetof(struct plumb_can_estimate_info_t, valid), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->valid)},
        {"training", offsetof(struct plumb_can_estimate_info_t, training), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->training)},
        {"trained", offsetof(struct plumb_can_estimate_info_t, trained), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->trained)},
        {"no_target", offsetof(struct plumb_can_estimate_info_t, no_target), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->no_target)},
        {"rejected", offsetof(struct plumb_can_estimate_info_t, rejected), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->rejected)},
        {"sensor_fault", offsetof(struct plumb_can_estimate_info_t, sensor_fault), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->sensor_fault)},
        {"out_of_range", offsetof(struct plumb_can_estimate_info_t, out_of_range), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->out_of_range)},
        {"step", offsetof(struct plumb_can_estimate_info_t, step), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->step)},
        {"diverged", offsetof(struct plumb_can_estimate_info_t, diverged), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->diverged)},
        {"innovation", offsetof(struct plumb_can_estimate_info_t, innovation), PT_TYPE(((struct plumb_can_estimate_info_t *)0)->innovation)},
    }},
    {"STATUS", 0x300u, 8u, sizeof(struct plumb_can_status_t), pt_pack_status, pt_unpack_status, {
        {"page", offsetof(struct plumb_can_status_t, page), PT_TYPE(((struct plumb_can_status_t *)0)->page)},
        {"mode", offsetof(struct plumb_can_status_t, mode), PT_TYPE(((struct plumb_can_status_t *)0)->mode)},
        {"samples_received", offsetof(struct plumb_can_status_t, samples_received), PT_TYPE(((struct plumb_can_status_t *)0)->samples_received)},
        {"samples_processed", offsetof(struct plumb_can_status_t, samples_processed), PT_TYPE(((struct plumb_can_status_t *)0)->samples_processed)},
        {"samples_missed", offsetof(struct plumb_can_status_t, samples_missed), PT_TYPE(((struct plumb_can_status_t *)0)->samples_missed)},
        {"samples_late", offsetof(struct plumb_can_status_t, samples_late), PT_TYPE(((struct plumb_can_status_t *)0)->samples_late)},
        {"tx_dropped", offsetof(struct plumb_can_status_t, tx_dropped), PT_TYPE(((struct plumb_can_status_t *)0)->tx_dropped)},
        {"rx_ignored", offsetof(struct plumb_can_status_t, rx_ignored), PT_TYPE(((struct plumb_can_status_t *)0)->rx_ignored)},
        {"bus_errors", offsetof(struct plumb_can_status_t, bus_errors), PT_TYPE(((struct plumb_can_status_t *)0)->bus_errors)},
        {"isr_cycles_max", offsetof(struct plumb_can_status_t, isr_cycles_max), PT_TYPE(((struct plumb_can_status_t *)0)->isr_cycles_max)},
        {"samples_bad", offsetof(struct plumb_can_status_t, samples_bad), PT_TYPE(((struct plumb_can_status_t *)0)->samples_bad)},
        {"link_dropped", offsetof(struct plumb_can_status_t, link_dropped), PT_TYPE(((struct plumb_can_status_t *)0)->link_dropped)},
        {"rx_overruns", offsetof(struct plumb_can_status_t, rx_overruns), PT_TYPE(((struct plumb_can_status_t *)0)->rx_overruns)},
        {"ekf_nis", offsetof(struct plumb_can_status_t, ekf_nis), PT_TYPE(((struct plumb_can_status_t *)0)->ekf_nis)},
        {"ekf_w_hz", offsetof(struct plumb_can_status_t, ekf_w_hz), PT_TYPE(((struct plumb_can_status_t *)0)->ekf_w_hz)},
        {"train_updates", offsetof(struct plumb_can_status_t, train_updates), PT_TYPE(((struct plumb_can_status_t *)0)->train_updates)},
        {"train_err_r", offsetof(struct plumb_can_status_t, train_err_r), PT_TYPE(((struct plumb_can_status_t *)0)->train_err_r)},
        {"train_err_c", offsetof(struct plumb_can_status_t, train_err_c), PT_TYPE(((struct plumb_can_status_t *)0)->train_err_c)},
        {"train_err_s", offsetof(struct plumb_can_status_t, train_err_s), PT_TYPE(((struct plumb_can_status_t *)0)->train_err_s)},
        {"weights_version", offsetof(struct plumb_can_status_t, weights_version), PT_TYPE(((struct plumb_can_status_t *)0)->weights_version)},
        {"weights_crc", offsetof(struct plumb_can_status_t, weights_crc), PT_TYPE(((struct plumb_can_status_t *)0)->weights_crc)},
        {"unlock_state", offsetof(struct plumb_can_status_t, unlock_state), PT_TYPE(((struct plumb_can_status_t *)0)->unlock_state)},
        {"rejected_rails", offsetof(struct plumb_can_status_t, rejected_rails), PT_TYPE(((struct plumb_can_status_t *)0)->rejected_rails)},
        {"rejected_nonfinite", offsetof(struct plumb_can_status_t, rejected_nonfinite), PT_TYPE(((struct plumb_can_status_t *)0)->rejected_nonfinite)},
        {"range_exits", offsetof(struct plumb_can_status_t, range_exits), PT_TYPE(((struct plumb_can_status_t *)0)->range_exits)},
        {"estimator", offsetof(struct plumb_can_status_t, estimator), PT_TYPE(((struct plumb_can_status_t *)0)->estimator)},
        {"unlocks", offsetof(struct plumb_can_status_t, unlocks), PT_TYPE(((struct plumb_can_status_t *)0)->unlocks)},
        {"clock_fault", offsetof(struct plumb_can_status_t, clock_fault), PT_TYPE(((struct plumb_can_status_t *)0)->clock_fault)},
        {"can_down", offsetof(struct plumb_can_status_t, can_down), PT_TYPE(((struct plumb_can_status_t *)0)->can_down)},
        {"diverged", offsetof(struct plumb_can_status_t, diverged), PT_TYPE(((struct plumb_can_status_t *)0)->diverged)},
        {"unlocked", offsetof(struct plumb_can_status_t, unlocked), PT_TYPE(((struct plumb_can_status_t *)0)->unlocked)},
        {"stale_sample", offsetof(struct plumb_can_status_t, stale_sample), PT_TYPE(((struct plumb_can_status_t *)0)->stale_sample)},
        {"nonfinite_estimates", offsetof(struct plumb_can_status_t, nonfinite_estimates), PT_TYPE(((struct plumb_can_status_t *)0)->nonfinite_estimates)},
        {"sensor_missing", offsetof(struct plumb_can_status_t, sensor_missing), PT_TYPE(((struct plumb_can_status_t *)0)->sensor_missing)},
        {"queue_overflow", offsetof(struct plumb_can_status_t, queue_overflow), PT_TYPE(((struct plumb_can_status_t *)0)->queue_overflow)},
        {"tx_overflow", offsetof(struct plumb_can_status_t, tx_overflow), PT_TYPE(((struct plumb_can_status_t *)0)->tx_overflow)},
        {"bus_error", offsetof(struct plumb_can_status_t, bus_error), PT_TYPE(((struct plumb_can_status_t *)0)->bus_error)},
        {"error_passive", offsetof(struct plumb_can_status_t, error_passive), PT_TYPE(((struct plumb_can_status_t *)0)->error_passive)},
        {"bus_off", offsetof(struct plumb_can_status_t, bus_off), PT_TYPE(((struct plumb_can_status_t *)0)->bus_off)},
        {"config_error", offsetof(struct plumb_can_status_t, config_error), PT_TYPE(((struct plumb_can_status_t *)0)->config_error)},
        {"telemetry_divider", offsetof(struct plumb_can_status_t, telemetry_divider), PT_TYPE(((struct plumb_can_status_t *)0)->telemetry_divider)},
        {"key_failures", offsetof(struct plumb_can_status_t, key_failures), PT_TYPE(((struct plumb_can_status_t *)0)->key_failures)},
        {"rejected_stuck", offsetof(struct plumb_can_status_t, rejected_stuck), PT_TYPE(((struct plumb_can_status_t *)0)->rejected_stuck)},
        {"bus_off_events", offsetof(struct plumb_can_status_t, bus_off_events), PT_TYPE(((struct plumb_can_status_t *)0)->bus_off_events)},
        {"ekf_steps", offsetof(struct plumb_can_status_t, ekf_steps), PT_TYPE(((struct plumb_can_status_t *)0)->ekf_steps)},
        {"ekf_divergences", offsetof(struct plumb_can_status_t, ekf_divergences), PT_TYPE(((struct plumb_can_status_t *)0)->ekf_divergences)},
        {"train_within", offsetof(struct plumb_can_status_t, train_within), PT_TYPE(((struct plumb_can_status_t *)0)->train_within)},
        {"train_no_teacher", offsetof(struct plumb_can_status_t, train_no_teacher), PT_TYPE(((struct plumb_can_status_t *)0)->train_no_teacher)},
        {"train_state", offsetof(struct plumb_can_status_t, train_state), PT_TYPE(((struct plumb_can_status_t *)0)->train_state)},
        {"weights_state", offsetof(struct plumb_can_status_t, weights_state), PT_TYPE(((struct plumb_can_status_t *)0)->weights_state)},
        {"cov_resets", offsetof(struct plumb_can_status_t, cov_resets), PT_TYPE(((struct plumb_can_status_t *)0)->cov_resets)},
        {"ekf_parked", offsetof(struct plumb_can_status_t, ekf_parked), PT_TYPE(((struct plumb_can_status_t *)0)->ekf_parked)},
        {"isr_load", offsetof(struct plumb_can_status_t, isr_load), PT_TYPE(((struct plumb_can_status_t *)0)->isr_load)},
        {"locked_refusals", offsetof(struct plumb_can_status_t, locked_refusals), PT_TYPE(((struct plumb_can_status_t *)0)->locked_refusals)},
        {"sensor_faults", offsetof(struct plumb_can_status_t, sensor_faults), PT_TYPE(((struct plumb_can_status_t *)0)->sensor_faults)},
        {"weights_resets", offsetof(struct plumb_can_status_t, weights_resets), PT_TYPE(((struct plumb_can_status_t *)0)->weights_resets)},
    }},
    {"HEARTBEAT", 0x700u, 8u, sizeof(struct plumb_can_heartbeat_t), pt_pack_heartbeat, pt_unpack_heartbeat, {
        {"uptime_ms", offsetof(struct plumb_can_heartbeat_t, uptime_ms), PT_TYPE(((struct plumb_can_heartbeat_t *)0)->uptime_ms)},
        {"state", offsetof(struct plumb_can_heartbeat_t, state), PT_TYPE(((struct plumb_can_heartbeat_t *)0)->state)},
        {"counter", offsetof(struct plumb_can_heartbeat_t, counter), PT_TYPE(((struct plumb_can_heartbeat_t *)0)->counter)},
        {"proto_major", offsetof(struct plumb_can_heartbeat_t, proto_major), PT_TYPE(((struct plumb_can_heartbeat_t *)0)->proto_major)},
        {"proto_minor", offsetof(struct plumb_can_heartbeat_t, proto_minor), PT_TYPE(((struct plumb_can_heartbeat_t *)0)->proto_minor)},
    }},
    {"FW_VERSION", 0x710u, 8u, sizeof(struct plumb_can_fw_version_t), pt_pack_fw_version, pt_unpack_fw_version, {
        {"proto_major", offsetof(struct plumb_can_fw_version_t, proto_major), PT_TYPE(((struct plumb_can_fw_version_t *)0)->proto_major)},
        {"proto_minor", offsetof(struct plumb_can_fw_version_t, proto_minor), PT_TYPE(((struct plumb_can_fw_version_t *)0)->proto_minor)},
        {"fw_major", offsetof(struct plumb_can_fw_version_t, fw_major), PT_TYPE(((struct plumb_can_fw_version_t *)0)->fw_major)},
        {"fw_minor", offsetof(struct plumb_can_fw_version_t, fw_minor), PT_TYPE(((struct plumb_can_fw_version_t *)0)->fw_minor)},
        {"fw_patch", offsetof(struct plumb_can_fw_version_t, fw_patch), PT_TYPE(((struct plumb_can_fw_version_t *)0)->fw_patch)},
        {"build", offsetof(struct plumb_can_fw_version_t, build), PT_TYPE(((struct plumb_can_fw_version_t *)0)->build)},
    }},
    {"RESET_REPORT", 0x720u, 8u, sizeof(struct plumb_can_reset_report_t), pt_pack_reset_report, pt_unpack_reset_report, {
        {"page", offsetof(struct plumb_can_reset_report_t, page), PT_TYPE(((struct plumb_can_reset_report_t *)0)->page)},
        {"cause", offsetof(struct plumb_can_reset_report_t, cause), PT_TYPE(((struct plumb_can_reset_report_t *)0)->cause)},
        {"cfsr", offsetof(struct plumb_can_reset_report_t, cfsr), PT_TYPE(((struct plumb_can_reset_report_t *)0)->cfsr)},
        {"count", offsetof(struct plumb_can_reset_report_t, count), PT_TYPE(((struct plumb_can_reset_report_t *)0)->count)},
        {"pc", offsetof(struct plumb_can_reset_report_t, pc), PT_TYPE(((struct plumb_can_reset_report_t *)0)->pc)},
    }},
};
#define PT_MESSAGE_COUNT 11u

#endif
