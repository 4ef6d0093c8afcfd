/*
 * plumb node: the application's main-loop side on the CAN bus, the same on
 * the board and in the simulator. It turns estimate records into telemetry,
 * answers commands (docs/protocol.md), assembles training targets, and sends
 * STATUS pages and the heartbeat. The sample ISR stays in plumb_app.
 *
 * Threading: plumb_node_* run in the main loop only; they touch the
 * estimators only through plumb_app calls (which mask the sample ISR for
 * the few stores that need it), and read the ISR's counters as plain 32-bit
 * loads. Commands that redesign (SET_PARAM of a redesigning parameter,
 * SELECT_ESTIMATOR, LOAD_CONFIG), SAVE_CONFIG and SAVE_WEIGHTS are answered
 * when their job completes; another such command meanwhile is refused.
 *
 * Calibration (docs/calibration.md): TRAIN_START (value: the mode, 0 all
 * targets from the bus, 1 the ekf teaches alpha_c and alpha_s), TRAIN_STOP,
 * TRAIN_ABORT go to the app's training API; SAVE_WEIGHTS encodes the
 * running ADALINE's weights (weights.h) into hal_weights_buffer() and
 * saves them as a job; LOAD_WEIGHTS reloads them. plumb_node_init loads the
 * stored image when the configured estimator is an ADALINE of the image's
 * design. What the node knows of the weights is in plumb_node_weights
 * (STATUS pages 18, 19).
 *
 * Maintenance mode (docs/security.md): the commands that change the
 * configuration, the estimator state, training or storage (SELECT_ESTIMATOR,
 * RESET, TRAIN_*, SET_PARAM, SAVE_CONFIG, LOAD_CONFIG, SAVE_WEIGHTS,
 * LOAD_WEIGHTS) are refused with LOCKED, nothing changed, unless UNLOCK with
 * the node's 40-bit key opened the mode; it closes on LOCK, after
 * PLUMB_UNLOCK_TIMEOUT_MS of the main loop's clock without a privileged
 * command, and at every start. After PLUMB_UNLOCK_FREE_TRIES wrong keys in a
 * row, UNLOCK is refused unchecked (RATE_LIMITED) for 1 s, doubling with
 * every further wrong key up to PLUMB_UNLOCK_BACKOFF_MAX_S. The key is
 * derived from the device's unique ID (hal_device_uid,
 * plumb_node_key_from_uid) unless the target sets one (plumb_node_set_key:
 * the simulator's --key). PING, GET_PARAM, GET_VERSION, UNLOCK, LOCK and
 * telemetry are open; STATUS page 20 and page 0's `unlocked` report it.
 */
#ifndef PLUMB_NODE_H
#define PLUMB_NODE_H

#include "plumb/params.h"
#include "plumb/proto.h"

#define PLUMB_FW_MAJOR 0u
#define PLUMB_FW_MINOR 1u
#define PLUMB_FW_PATCH 0u

enum { PLUMB_MODE_IDLE = 0, PLUMB_MODE_RUN = 1, PLUMB_MODE_TRAINING = 2, PLUMB_MODE_FAULT = 3 };

/* The RESPONSE results PLUMB_RESULT_*, the refusal reasons PLUMB_REASON_*
 * and the opcodes PLUMB_OP_* are the DBC's (plumb/gen/plumb_ids.h, included by
 * proto.h): 7 LOCKED a privileged command without the maintenance mode, 8
 * RATE_LIMITED UNLOCK refused unchecked (backoff after wrong keys), 9 BAD_KEY
 * UNLOCK with a wrong key; UNLOCK's index: key bits 32..39, value's four
 * bytes: bits 0..31. A refusal's RESPONSE carries a reason (protocol 1.5):
 * a plumb_status negated (1..63), or the node's own (64..). */

/* ---- maintenance mode (docs/security.md) ---- */
#define PLUMB_KEY_BITS 40u
#define PLUMB_KEY_MASK ((UINT64_C(1) << PLUMB_KEY_BITS) - 1u)
/** Open this long after UNLOCK or the last privileged command (main-loop ms). */
#define PLUMB_UNLOCK_TIMEOUT_MS 60000u
/** Wrong keys in a row before UNLOCK is refused for a while. */
#define PLUMB_UNLOCK_FREE_TRIES 3u
/** The backoff: 1 s at the PLUMB_UNLOCK_FREE_TRIES-th wrong key, doubling
 *  with each further one, at most this (the 13th wrong key on). */
#define PLUMB_UNLOCK_BACKOFF_MAX_S 1024u

/** STATUS unlock_state. */
enum { PLUMB_UNLOCK_STATE_LOCKED = 0, PLUMB_UNLOCK_STATE_OPEN = 1, PLUMB_UNLOCK_STATE_LOCKED_OUT = 2 };

/** The maintenance mode: the key, whether it is open, the backoff, counters. */
typedef struct {
    uint64_t key;            /**< the node's key (PLUMB_KEY_BITS bits) */
    uint32_t now_ms;         /**< the main loop's clock at the last plumb_node_poll */
    uint8_t unlocked;        /**< open, until until_ms */
    uint8_t locked_out;      /**< UNLOCK refused unchecked until lockout_until_ms */
    uint32_t until_ms, lockout_until_ms;
    uint32_t fails;          /**< wrong keys in a row (since the last good one) */
    uint32_t unlocks, key_failures, refusals; /**< since start (STATUS page 20) */
} plumb_node_security;

/** TRAIN_START's value: where the training targets come from. */
enum { PLUMB_TRAIN_MODE_BUS = 0, PLUMB_TRAIN_MODE_EKF = 1 };

/** STATUS weights_state: the running ADALINE's weights, or why the stored
 *  image was refused at boot. */
enum {
    PLUMB_WSTATE_NONE = 0,     /**< the least-squares design (or not an ADALINE) */
    PLUMB_WSTATE_LOADED = 1,   /**< the stored image (at boot or LOAD_WEIGHTS) */
    PLUMB_WSTATE_TRAINED = 2,  /**< trained since TRAIN_START, not saved */
    PLUMB_WSTATE_SAVED = 3,    /**< the image SAVE_WEIGHTS stored */
    PLUMB_WSTATE_MISMATCH = 4, /**< the stored image is for another design (boot) */
    PLUMB_WSTATE_CORRUPT = 5   /**< the stored image failed its checks (boot) */
};

/** The ADALINE design weights belong to (what plumb_weights_same_design
 *  compares, the q31 shifts following from it). */
typedef struct {
    uint8_t id;        /**< estimator id (adaline, adaline-q31), 0xFF none */
    uint8_t eq;
    uint32_t window;
    double dt_s, omega_rad_s, xi_per_s, lsb_rad;
} plumb_node_design;

/** What the node knows of the weights (STATUS pages 18, 19). */
typedef struct {
    uint8_t state;           /**< PLUMB_WSTATE_* */
    uint8_t trained;         /**< the named image's trained flag */
    uint32_t version, crc;   /**< the image the running weights are, or started from */
    uint32_t stored_version; /**< newest version known in storage: a save stores + 1 */
    int32_t boot_result;     /**< the boot load: a plumb_weights_result, or
                                  PLUMB_NODE_BOOT_NONE / _NOT_ADALINE / _REFUSED */
    uint32_t gen;            /**< changes of the running weights (a save that
                                  began before one does not mark them saved) */
    plumb_node_design design;/**< the design state/version/crc are about */
} plumb_node_weights;

/** plumb_node_weights.boot_result besides the plumb_weights_result codes. */
#define PLUMB_NODE_BOOT_NONE 1          /**< no image stored (or no storage) */
#define PLUMB_NODE_BOOT_NOT_ADALINE 2   /**< the configured estimator takes none */
#define PLUMB_NODE_BOOT_REFUSED 3       /**< the app refused the decoded weights */

/** What the node reports: its own counter and the target's (hal_counters),
 *  copied in each poll; the node is the only writer of both. */
typedef struct {
    uint32_t rx_ignored;       /**< frames for this node that could not be taken */
    uint32_t tx_dropped;       /**< frames hal_can_send refused (CAN queue full) */
    hal_counters hal;          /**< the target's counters, as last read */
    uint8_t stale, sensor_missing; /**< STATUS flags over the last page cycle */
} plumb_node_counters;

/** STATUS pages, sent in turn (0 .. PLUMB_NODE_STATUS_PAGES - 1), one every
 *  100 ms: 0 state and flags, 1..11 counters, 12 the ekf's NIS and step
 *  alarms, 13 its w estimate and divergence resets, 14..17 training
 *  progress, 18, 19 the weights' version, state and CRC, 20 the
 *  maintenance mode, 21, 22 the fault counters, 23 the ekf's range exits
 *  and whether it is parked (docs/protocol.md, docs/faults.md). */
#define PLUMB_NODE_STATUS_PAGES 24u

/** Default design work per plumb_node_poll (plumb_app_configure_step units:
 *  one basis evaluation, a few thousand Cortex-M4 instructions each). */
#ifndef PLUMB_NODE_DESIGN_BUDGET
#define PLUMB_NODE_DESIGN_BUDGET 16u
#endif

typedef struct {
    plumb_app *app;
    plumb_params params;
    double dt_s;
    uint32_t node;
    uint32_t decim;             /**< records since the last telemetry */
    uint32_t design_budget;     /**< design units per poll (PLUMB_NODE_DESIGN_BUDGET) */
    uint32_t cpu_hz;            /**< > 0: refuse estimators that would not fit half a period */
    uint16_t tgt_seq;
    uint8_t tgt_mask;
    uint8_t train_mode;         /**< the last accepted TRAIN_START's mode */
    float tgt[3];
    uint8_t status_page, hb_counter, config_error;
    /* a command whose answer waits for main-loop work (a redesign, a save) */
    uint8_t pending;            /**< 0 none, 1 reconfiguration, 2 configuration
                                     write, 3 weights write */
    uint8_t pend_seq, pend_opcode, pend_index;
    uint8_t reason;             /**< why the command being answered was refused
                                     (PLUMB_REASON_*, 0 none): set by its checks */
    plumb_node_weights weights, weights_before_train; /**< (TRAIN_ABORT restores) */
    uint32_t save_version, save_crc, save_gen; /**< the weights write under way */
    uint8_t save_trained;
    plumb_node_design save_design;  /**< the design the write holds */
    plumb_params pend_params;
    plumb_can_frame pend_resp;  /**< the answer, once known (sent by poll) */
    uint8_t have_resp;
    uint32_t next_status_ms, next_heartbeat_ms;
    uint32_t last_late, last_received, last_processed; /* for the STATUS flags */
    uint32_t last_divergences;  /**< the ekf's count at the previous page 0 */
    uint32_t last_weights_resets; /**< the app's weights_resets last seen: a change means
                                       the running weights were rebuilt (state none) */
    plumb_node_counters cnt;
    plumb_node_security sec;    /**< the maintenance mode (closed at init) */
} plumb_node;

/**
 * Build the application from the parameters and start the node. Returns the
 * configuration's status (the node is usable only on PLUMB_OK); sends
 * FW_VERSION.
 */
plumb_status plumb_node_init(plumb_node *n, plumb_app *app, const plumb_params *params,
                             double dt_s, uint32_t node);

/**
 * The parameters last saved with SAVE_CONFIG (the same checks as
 * LOAD_CONFIG: magic, count, checksum), for the start-up: 0 and *p set, or
 * -1 with *p unchanged (nothing stored, damaged, another version). The
 * board builds its application from them, so a saved ADALINE comes up with
 * its design and plumb_node_init loads its stored weights.
 */
int plumb_node_stored_params(plumb_params *p);

/**
 * One received frame for this node: the one routing function of the board's
 * main loop and the simulator's. SENSOR_SAMPLE goes to the sample source
 * (hal_sensor_feed: lock-step), TRAINING_TARGET to the app, COMMAND is
 * answered: a RESPONSE is written to *resp and 1 returned when the answer is
 * known now; a command that needs main-loop work (a redesign, a load, a
 * save) returns 0 and its RESPONSE is sent by plumb_node_poll when done.
 * A frame it cannot take is counted in rx_ignored.
 */
int plumb_node_on_frame(plumb_node *n, const plumb_can_frame *in, plumb_can_frame *resp);

/** Main-loop work: the reconfiguration or storage job (bounded per call),
 *  telemetry for every queued record (every telemetry_divider-th), STATUS
 *  pages every 100 ms, heartbeat every 1 s. */
void plumb_node_poll(plumb_node *n, uint32_t now_ms);

/** plumb_node_on_frame, its immediate answer sent: what the board's main
 *  loop and the simulator's call for every frame they receive. */
void plumb_node_route(plumb_node *n, const plumb_can_frame *f);

/** 1 while a command waits for main-loop work (poll without sleeping). */
int plumb_node_busy(const plumb_node *n);

/** Send a frame, counting a refusal in tx_dropped. */
void plumb_node_send(plumb_node *n, const plumb_can_frame *f);

/**
 * The key derived from a device's 96-bit unique ID (docs/security.md): the
 * low PLUMB_KEY_BITS bits of FNV-1a 64 over "plumb-unlock-1", `salt`, one
 * zero byte and the ID's 12 bytes (uid[0] first, each word little-endian),
 * finished by the splitmix64 mixer. `salt` is PLUMB_KEY_SALT for the
 * node's own key ("" unless the build defines it).
 */
uint64_t plumb_node_key_from_uid(const uint32_t uid[3], const char *salt);

/** Replace the node's key (plumb_node_init derives it from hal_device_uid);
 *  closes the maintenance mode. */
void plumb_node_set_key(plumb_node *n, uint64_t key);

/** 1 while the maintenance mode is open. */
int plumb_node_unlocked(const plumb_node *n);

#endif /* PLUMB_NODE_H */
