/*
 * plumb node: the application's main-loop side on the CAN bus, the same on
 * the board and in the simulator. It turns estimate records into telemetry,
 * answers commands (docs/protocol.md), assembles training targets, and sends
 * STATUS pages and the heartbeat. The sample ISR stays in plumb_app.
 *
 * Threading: plumb_node_* run in the main loop only; they touch the
 * estimators only through plumb_app calls made with the sample ISR masked
 * (hal_isr_lock), and read the ISR's counters as plain 32-bit loads.
 */
#ifndef PLUMB_NODE_H
#define PLUMB_NODE_H

#include "plumb/params.h"
#include "plumb/proto.h"

#define PLUMB_FW_MAJOR 0u
#define PLUMB_FW_MINOR 1u
#define PLUMB_FW_PATCH 0u

enum { PLUMB_MODE_IDLE = 0, PLUMB_MODE_RUN = 1, PLUMB_MODE_TRAINING = 2, PLUMB_MODE_FAULT = 3 };

enum {
    PLUMB_RESULT_OK = 0,
    PLUMB_RESULT_UNKNOWN_OPCODE = 1,
    PLUMB_RESULT_BAD_INDEX = 2,
    PLUMB_RESULT_OUT_OF_RANGE = 3,
    PLUMB_RESULT_BAD_DLC = 4,
    PLUMB_RESULT_REJECTED = 5,
    PLUMB_RESULT_STORAGE_ERROR = 6
};

enum {
    PLUMB_OP_SELECT_ESTIMATOR = 1,
    PLUMB_OP_RESET = 2,
    PLUMB_OP_TRAIN_START = 3,
    PLUMB_OP_TRAIN_STOP = 4,
    PLUMB_OP_GET_PARAM = 5,
    PLUMB_OP_SET_PARAM = 6,
    PLUMB_OP_SAVE_CONFIG = 7,
    PLUMB_OP_LOAD_CONFIG = 8,
    PLUMB_OP_GET_VERSION = 9,
    PLUMB_OP_PING = 10
};

/** Counters the node keeps (the ISR's are in plumb_app_counters). */
typedef struct {
    uint32_t samples_received; /**< SENSOR_SAMPLE frames (simulator) / ADC reads */
    uint32_t samples_missed;   /**< received, overwritten before the ISR took them */
    uint32_t tx_dropped;       /**< frames hal_can_send refused */
    uint32_t rx_ignored;       /**< frames for this node that could not be taken */
    uint32_t bus_errors;       /**< error frames / bus errors */
    uint32_t isr_max;          /**< longest ISR, cycles (board) or ns (host) */
    uint32_t isr_load_x100;    /**< ISR share of the period, 0.01 % */
    uint8_t stale, sensor_missing, bus_error, error_passive, bus_off;
} plumb_node_counters;

typedef struct {
    plumb_app *app;
    plumb_params params;
    double dt_s;
    uint32_t node;
    uint32_t decim;             /**< records since the last telemetry */
    uint16_t tgt_seq;
    uint8_t tgt_mask;
    float tgt[3];
    uint8_t status_page, hb_counter, config_error;
    uint32_t next_status_ms, next_heartbeat_ms;
    uint32_t last_stale, last_isr_calls, last_processed; /* for the STATUS flags */
    plumb_node_counters cnt;
} plumb_node;

/**
 * Build the application from the parameters and start the node. Returns the
 * configuration's status (the node is usable only on PLUMB_OK); sends
 * FW_VERSION.
 */
plumb_status plumb_node_init(plumb_node *n, plumb_app *app, const plumb_params *params,
                             double dt_s, uint32_t node);

/**
 * One received frame for this node (COMMAND, TRAINING_TARGET; SENSOR_SAMPLE
 * belongs to the simulator's sensor source and is not taken here). Writes a
 * RESPONSE to *resp and returns 1 when the frame was a command, 0 otherwise
 * (a frame it cannot take is counted in rx_ignored).
 */
int plumb_node_on_frame(plumb_node *n, const plumb_can_frame *in, plumb_can_frame *resp);

/** Main-loop work: telemetry for every queued record (every
 *  telemetry_divider-th), STATUS pages every 100 ms, heartbeat every 1 s. */
void plumb_node_poll(plumb_node *n, uint32_t now_ms);

/** Send a frame, counting a refusal in tx_dropped. */
void plumb_node_send(plumb_node *n, const plumb_can_frame *f);

#endif /* PLUMB_NODE_H */
