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

/** Which base frame an identifier is for this node, 0 if none. */
uint32_t plumb_proto_base(uint32_t id, uint32_t node);

/**
 * Telemetry of one record: ESTIMATE, OSC_STATE, ESTIMATE_INFO, in that order,
 * into out[0..2]. Floats are sent bit for bit.
 */
void plumb_proto_encode_record(const plumb_record *r, uint32_t node, plumb_can_frame out[3]);

/** SENSOR_SAMPLE: 0 and seq/code filled, or -1 (wrong DLC). */
int plumb_proto_decode_sample(const plumb_can_frame *f, uint16_t *seq, int32_t *code);

/** TRAINING_TARGET: 0 and its fields, or -1 (wrong DLC or component > 2). */
int plumb_proto_decode_target(const plumb_can_frame *f, uint8_t *component, uint16_t *seq,
                              float *value);

#endif /* PLUMB_PROTO_H */
