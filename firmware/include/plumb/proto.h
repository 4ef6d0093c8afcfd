/*
 * plumb: the CAN protocol (docs/protocol.md) on top of the codec generated
 * from tools/plumb.dbc (plumb/gen/plumb_can.h) and its constants
 * (plumb/gen/plumb_ids.h). Identifiers: the DBC's
 * (node 0) plus the node number. Pure functions: no I/O, no state.
 */
#ifndef PLUMB_PROTO_H
#define PLUMB_PROTO_H

#include <stdint.h>

#include "hal/hal.h"
#include "plumb/gen/plumb_ids.h" /* PLUMB_PROTO_MAJOR/MINOR, PLUMB_ID_*: the DBC's */
#include "plumb/spsc.h"

#define PLUMB_NODE_MAX 15u

typedef hal_can_frame plumb_can_frame;

/* The base identifiers (node 0), PLUMB_ID_<FRAME>, and the protocol version are
 * generated from the DBC (plumb/gen/plumb_ids.h, python -m plumb_tools.codegen). */

/** The identifier of a base frame for a node. */
static inline uint32_t plumb_proto_id(uint32_t base, uint32_t node) { return base + node; }

/** The identifiers a node receives (its receive filter: SENSOR_SAMPLE,
 *  COMMAND, TRAINING_TARGET), for hal_can_set_filter and the targets' start. */
#define PLUMB_PROTO_RX_IDS 3u
static inline void plumb_proto_rx_ids(uint32_t node, uint32_t ids[PLUMB_PROTO_RX_IDS])
{
    ids[0] = plumb_proto_id(PLUMB_ID_SENSOR_SAMPLE, node);
    ids[1] = plumb_proto_id(PLUMB_ID_COMMAND, node);
    ids[2] = plumb_proto_id(PLUMB_ID_TRAINING_TARGET, node);
}

/** Which base frame an identifier is for this node, 0 if none. */
uint32_t plumb_proto_base(uint32_t id, uint32_t node);

/**
 * Telemetry of one record: ESTIMATE, OSC_STATE, ESTIMATE_INFO, in that order,
 * into out[0..2]. Floats are sent bit for bit.
 */
void plumb_proto_encode_record(const plumb_record *r, uint32_t node, plumb_can_frame out[3]);

/* The node's own frames, packed by the DBC's generated codec
 * (plumb/gen/plumb_can.h): the node fills what they say, these the layout,
 * the identifier and the protocol's facts (its version). */
struct plumb_can_status_t;
struct plumb_can_response_t;

/** STATUS (one page, s->page) of `node`. */
void plumb_proto_encode_status(const struct plumb_can_status_t *s, uint32_t node, plumb_can_frame *f);

/** RESPONSE of `node` (the reason of a refusal in place of the index: protocol 1.5). */
void plumb_proto_encode_response(const struct plumb_can_response_t *r, uint32_t node,
                                 plumb_can_frame *f);

/** HEARTBEAT: uptime, state (HEARTBEAT.state's values), counter, and the protocol version. */
void plumb_proto_encode_heartbeat(uint32_t uptime_ms, uint8_t state, uint8_t counter, uint32_t node,
                                  plumb_can_frame *f);

/** FW_VERSION: the protocol version and the firmware's major.minor.patch. */
void plumb_proto_encode_fw_version(uint8_t fw_major, uint8_t fw_minor, uint8_t fw_patch,
                                   uint32_t node, plumb_can_frame *f);

/** RESET_REPORT page 0 (cause, count, pc) or 1 (cfsr): the fields of the other page not sent. */
void plumb_proto_encode_reset_report(uint8_t page, uint8_t cause, uint16_t count, uint32_t pc,
                                     uint32_t cfsr, uint32_t node, plumb_can_frame *f);

/** SENSOR_SAMPLE: 0 and seq/code filled, or -1 (wrong DLC). */
int plumb_proto_decode_sample(const plumb_can_frame *f, uint16_t *seq, int32_t *code);

/** TRAINING_TARGET: 0 and its fields, or -1 (wrong DLC or component > 2). */
int plumb_proto_decode_target(const plumb_can_frame *f, uint8_t *component, uint16_t *seq,
                              float *value);

#endif /* PLUMB_PROTO_H */
