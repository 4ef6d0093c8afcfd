/*
 * plumb: the CAN protocol (docs/protocol.md) on top of the codec generated
 * from tools/plumb.dbc (plumb/gen/plumb_can.h). Identifiers: the DBC's
 * (node 0) plus the node number. Pure functions: no I/O, no state.
 */
#ifndef PLUMB_PROTO_H
#define PLUMB_PROTO_H

#include <stdint.h>

#include "hal/hal.h"
#include "plumb/spsc.h"

#define PLUMB_PROTO_MAJOR 1u
#define PLUMB_PROTO_MINOR 4u
#define PLUMB_NODE_MAX 15u

typedef hal_can_frame plumb_can_frame;

/** Base identifiers (node 0), as in the DBC. */
enum {
    PLUMB_ID_SENSOR_SAMPLE = 0x040,
    PLUMB_ID_COMMAND = 0x080,
    PLUMB_ID_RESPONSE = 0x090,
    PLUMB_ID_TRAINING_TARGET = 0x0C0,
    PLUMB_ID_ESTIMATE = 0x200,
    PLUMB_ID_OSC_STATE = 0x210,
    PLUMB_ID_ESTIMATE_INFO = 0x220,
    PLUMB_ID_STATUS = 0x300,
    PLUMB_ID_HEARTBEAT = 0x700,
    PLUMB_ID_FW_VERSION = 0x710,
    PLUMB_ID_RESET_REPORT = 0x720
};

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
