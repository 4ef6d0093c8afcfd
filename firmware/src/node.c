#include "plumb/node.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "plumb/cost.h"
#include "plumb/gen/plumb_can.h"
#include "plumb/weights.h"

/* the firmware's enums the DBC names have the DBC's numbers (generated) */
#include "gen/plumb_dbc_check.h"

#define STATUS_PERIOD_MS 100u
#define HEARTBEAT_PERIOD_MS 1000u
#define EKF_COUNT_MAX 0xFFFFFFu /* STATUS pages 12..15: 24-bit counters */
#define TWO_PI 6.283185307179586476925286766559

/* the cost model's ids are the estimator ids (cost.h) */
_Static_assert(PLUMB_COST_EST_COUNT == PLUMB_ESTIMATOR_COUNT, "a cost line per estimator");
_Static_assert((int)PLUMB_COST_EKF == (int)PLUMB_ESTIMATOR_EKF &&
                   (int)PLUMB_COST_EKF_Q31 == (int)PLUMB_ESTIMATOR_EKF_Q31 &&
                   (int)PLUMB_COST_ADALINE_Q31 == (int)PLUMB_ESTIMATOR_ADALINE_Q31,
               "cost ids follow the estimator ids");
/* design_of: a weights variant is its ADALINE's estimator id (weights.h) */
_Static_assert(PLUMB_WEIGHTS_F32 == (unsigned)PLUMB_ESTIMATOR_ADALINE &&
                   PLUMB_WEIGHTS_Q31 == (unsigned)PLUMB_ESTIMATOR_ADALINE_Q31,
               "a weights variant is its ADALINE's estimator id");
#define CONFIG_MAGIC 0x424d4c50u /* "PLMB" */

/* The weights in transit between the app and an image (SAVE_WEIGHTS,
 * LOAD_WEIGHTS, the boot load): main loop only, one at a time. 12 K bytes,
 * so not on a stack; the board puts it in its otherwise unused CCM
 * (PLUMB_NODE_WEIGHTS_IN_CCM, cmake/Board.cmake: no SRAM), the QEMU image
 * (no CCM) and the host in .bss. */
#ifdef PLUMB_NODE_WEIGHTS_IN_CCM
#define NODE_WEIGHTS_ATTR __attribute__((section(".ccm")))
#else
#define NODE_WEIGHTS_ATTR
#endif
static plumb_app_weights node_w NODE_WEIGHTS_ATTR;

static void boot_load_weights(plumb_node *n);

/* The build's salt for the derived key (docs/security.md): a string, e.g.
 * CFLAGS='-DPLUMB_KEY_SALT=\"fleet-7-secret\"' at the first configure; none
 * by default. */
#ifndef PLUMB_KEY_SALT
#define PLUMB_KEY_SALT ""
#endif

void plumb_node_send(plumb_node *n, const plumb_can_frame *f)
{
    if (hal_can_send(f) != 0) { n->cnt.tx_dropped++; }
}

static void send_version(plumb_node *n)
{
    plumb_can_frame f;
    plumb_proto_encode_fw_version(PLUMB_FW_MAJOR, PLUMB_FW_MINOR, PLUMB_FW_PATCH, n->node, &f);
    plumb_node_send(n, &f);
}

/* Why the target last started: once after boot, two pages. */
static void send_reset_report(plumb_node *n)
{
    hal_reset_info ri;
    hal_reset_info_get(&ri);
    for (uint8_t page = 0; page < 2u; page++) {
        plumb_can_frame f;
        plumb_proto_encode_reset_report(page, ri.cause, ri.count, ri.pc, ri.cfsr, n->node, &f);
        plumb_node_send(n, &f);
    }
}

plumb_status plumb_node_init(plumb_node *n, plumb_app *app, const plumb_params *params,
                             double dt_s, uint32_t node)
{
    if (n == NULL || app == NULL || params == NULL) { return PLUMB_ERR_NULL; }
    if (node > PLUMB_NODE_MAX) { return PLUMB_ERR_VALUE; }
    plumb_status st = plumb_params_validate(params, dt_s);
    if (st != PLUMB_OK) { return st; }
    plumb_app_config cfg;
    (void)memset(&cfg, 0, sizeof cfg); /* every field defined, also those the parameters leave */
    plumb_params_to_config(params, dt_s, 0.0, &cfg);
    st = plumb_app_init(app, &cfg);
    if (st != PLUMB_OK) { return st; }
    (void)memset(n, 0, sizeof *n);
    n->app = app;
    n->params = *params;
    n->dt_s = dt_s;
    n->node = node;
    n->params.v[PLUMB_P_NODE] = (double)node; /* the number in force (a saved one: the caller's) */
    n->design_budget = PLUMB_NODE_DESIGN_BUDGET;
    uint32_t uid[3];
    hal_device_uid(uid);
    n->sec.key = plumb_node_key_from_uid(uid, PLUMB_KEY_SALT); /* closed: memset above */
    boot_load_weights(n);
    send_version(n);
    send_reset_report(n);
    return PLUMB_OK;
}

/* ---- maintenance mode (docs/security.md) --------------------------------- */

static void fnv_bytes(uint64_t *h, const uint8_t *b, size_t len)
{
    for (size_t i = 0; i < len; i++) { *h = (*h ^ b[i]) * 0x100000001B3ull; }
}

uint64_t plumb_node_key_from_uid(const uint32_t uid[3], const char *salt)
{
    static const char tag[] = "plumb-unlock-1";
    uint64_t h = 0xCBF29CE484222325ull; /* FNV-1a 64 */
    fnv_bytes(&h, (const uint8_t *)tag, sizeof tag - 1u);
    if (salt != NULL) { fnv_bytes(&h, (const uint8_t *)salt, strlen(salt)); }
    const uint8_t zero = 0;
    fnv_bytes(&h, &zero, 1u);
    for (int i = 0; i < 3; i++) {
        const uint8_t w[4] = {(uint8_t)uid[i], (uint8_t)(uid[i] >> 8), (uint8_t)(uid[i] >> 16),
                              (uint8_t)(uid[i] >> 24)};
        fnv_bytes(&h, w, sizeof w);
    }
    h ^= h >> 30; /* splitmix64's finaliser: every bit of the ID in every bit of the key */
    h *= 0xBF58476D1CE4E5B9ull;
    h ^= h >> 27;
    h *= 0x94D049BB133111EBull;
    h ^= h >> 31;
    return h & PLUMB_KEY_MASK;
}

void plumb_node_set_key(plumb_node *n, uint64_t key)
{
    n->sec.key = key & PLUMB_KEY_MASK;
    n->sec.unlocked = 0;
}

int plumb_node_unlocked(const plumb_node *n) { return n->sec.unlocked != 0u; }

/* a >= b on a wrapping millisecond clock: the difference, as a signed
 * offset (two's complement), is not negative */
static bool due(uint32_t now, uint32_t at) { return (now - at) <= 0x7FFFFFFFu; }

static void bump(uint32_t *c)
{
    if (*c < UINT32_MAX) { (*c)++; }
}

static uint16_t sat16(uint32_t v) { return v > 0xFFFFu ? 0xFFFFu : (uint16_t)v; }

/* Close what has run out (the mode's timeout, the backoff). */
static void security_expire(plumb_node *n)
{
    plumb_node_security *s = &n->sec;
    if (s->unlocked && due(s->now_ms, s->until_ms)) { s->unlocked = 0; }
    if (s->locked_out && due(s->now_ms, s->lockout_until_ms)) { s->locked_out = 0; }
}

/* The key an UNLOCK frame carries: index (byte 2) bits 32..39, the value's
 * four bytes (4..7, little-endian) bits 0..31, as bytes, never as a float. */
static uint64_t frame_key(const uint8_t d[8])
{
    return (uint64_t)d[2] << 32 | (uint64_t)d[4] | (uint64_t)d[5] << 8 | (uint64_t)d[6] << 16 |
           (uint64_t)d[7] << 24;
}

static uint8_t unlock(plumb_node *n, uint64_t key, float *value)
{
    plumb_node_security *s = &n->sec;
    security_expire(n);
    if (s->locked_out != 0u) { /* not even checked: no guess counts while it lasts */
        bump(&s->refusals);
        const uint32_t left_s = (s->lockout_until_ms - s->now_ms + 999u) / 1000u; /* rounded up */
        *value = (float)left_s;
        return PLUMB_RESULT_RATE_LIMITED;
    }
    if (((key ^ s->key) & PLUMB_KEY_MASK) != 0u) {
        bump(&s->key_failures);
        bump(&s->fails);
        *value = 0.0f;
        if (s->fails >= PLUMB_UNLOCK_FREE_TRIES) {
            const uint32_t k = s->fails - PLUMB_UNLOCK_FREE_TRIES;
            uint32_t secs = PLUMB_UNLOCK_BACKOFF_MAX_S;
            if (k < 31u && (1u << k) < PLUMB_UNLOCK_BACKOFF_MAX_S) { secs = 1u << k; }
            s->locked_out = 1;
            s->lockout_until_ms = s->now_ms + secs * 1000u;
            *value = (float)secs;
        }
        return PLUMB_RESULT_BAD_KEY; /* an open mode stays open (LOCK closes it) */
    }
    s->fails = 0;
    s->unlocked = 1;
    s->until_ms = s->now_ms + PLUMB_UNLOCK_TIMEOUT_MS;
    bump(&s->unlocks);
    const uint32_t timeout_s = PLUMB_UNLOCK_TIMEOUT_MS / 1000u; /* whole seconds */
    *value = (float)timeout_s;
    return PLUMB_RESULT_OK;
}

/* Changes the configuration, the estimator state, training or storage. */
static int privileged(uint8_t opcode)
{
    switch (opcode) {
    case PLUMB_OP_SELECT_ESTIMATOR:
    case PLUMB_OP_RESET:
    case PLUMB_OP_TRAIN_START:
    case PLUMB_OP_TRAIN_STOP:
    case PLUMB_OP_TRAIN_ABORT:
    case PLUMB_OP_SET_PARAM:
    case PLUMB_OP_SAVE_CONFIG:
    case PLUMB_OP_LOAD_CONFIG:
    case PLUMB_OP_SAVE_WEIGHTS:
    case PLUMB_OP_LOAD_WEIGHTS: return 1;
    default: return 0;
    }
}

/* A privileged command: 1 when the mode is open (its timeout renewed), 0
 * when it is refused LOCKED (counted). */
static int allowed(plumb_node *n)
{
    security_expire(n);
    if (!n->sec.unlocked) {
        bump(&n->sec.refusals);
        return 0;
    }
    n->sec.until_ms = n->sec.now_ms + PLUMB_UNLOCK_TIMEOUT_MS;
    return 1;
}


/* ---- commands ------------------------------------------------------------ */

/* FAULT: a configuration error, or the app's sensor fault state
 * (docs/faults.md: PLUMB_SENSOR_FAULT_N rejected samples in a row, until
 * PLUMB_SENSOR_CLEAR_N good ones). */
static uint8_t mode_of(const plumb_node *n)
{
    if (n->config_error != 0u || plumb_app_sensor_fault(n->app) != 0) { return PLUMB_MODE_FAULT; }
    if (plumb_app_training(n->app) != 0) { return PLUMB_MODE_TRAINING; }
    return PLUMB_MODE_RUN;
}

/* Why a command is refused (RESPONSE reason): a plumb_status negated (the
 * DBC's reasons 1..63 are exactly these, gen/plumb_dbc_check.h), else 0. */
static uint8_t reason_of(int st)
{
    return (st < 0 && st >= -63) ? (uint8_t)(-st) : (uint8_t)PLUMB_REASON_NONE;
}

/* Refuse with `result`, the reason kept for the RESPONSE. */
static uint8_t refuse(plumb_node *n, uint8_t result, int reason)
{
    n->reason = (uint8_t)reason;
    return result;
}

/* Apply new parameters. Cheap checks now; a redesign becomes a job whose
 * answer plumb_node_poll sends (n->pending). Returns a RESPONSE result, or
 * RESULT_PENDING when the answer will come later. */
#define RESULT_PENDING 0xFFu

/* The sample ISR of this configuration fits in half the sample period (an
 * ADALINE counted as training: it may start at any time; the companion ekf
 * when the configuration may run it). Targets that set no cpu_hz (the
 * host) do not check. */
static int fits(const plumb_node *n, const plumb_app_config *cfg)
{
    if (n->cpu_hz == 0u) { return 1; }
    const double rate = 1.0 / n->dt_s;
    if (!(rate >= 1.0 && rate <= 1e6)) { return 0; }
    return plumb_app_config_fits(cfg, n->cpu_hz, (uint32_t)ceil(rate));
}

static uint8_t apply_params(plumb_node *n, const plumb_params *p, int redesign)
{
    if (n->pending != 0u) { /* one job at a time */
        return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_JOB_RUNNING);
    }
    const plumb_status st = plumb_params_validate(p, n->dt_s);
    if (st != PLUMB_OK) { return refuse(n, PLUMB_RESULT_REJECTED, reason_of((int)st)); }
    plumb_app_config cfg;
    (void)memset(&cfg, 0, sizeof cfg); /* every field defined, also those the parameters leave */
    plumb_params_to_config(p, n->dt_s, 0.0, &cfg);
    if (!redesign && cfg.estimator == n->app->cfg.estimator) {
        /* scale, null, the stopping rule, retune, step_restart: at once */
        if (!fits(n, &cfg)) { return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_COST); }
        const plumb_status live = plumb_app_set_live(n->app, &cfg);
        if (live != PLUMB_OK) { return refuse(n, PLUMB_RESULT_REJECTED, reason_of((int)live)); }
        n->params = *p;
        return PLUMB_RESULT_OK;
    }
    if (!fits(n, &cfg)) { return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_COST); }
    const plumb_status begun = plumb_app_configure_begin(n->app, &cfg);
    if (begun != PLUMB_OK) { return refuse(n, PLUMB_RESULT_REJECTED, reason_of((int)begun)); }
    n->pend_params = *p;
    n->pending = 1;
    return RESULT_PENDING;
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
    const size_t end = offsetof(saved_config, sum);
    for (size_t i = 0u; i < end; i++) { h = (h ^ b[i]) * 16777619u; }
    return h;
}

static uint8_t save_config(plumb_node *n)
{
    saved_config c;
    (void)memset(&c, 0, sizeof c);
    c.magic = CONFIG_MAGIC;
    c.count = PLUMB_P_COUNT;
    (void)memcpy(c.v, n->params.v, sizeof c.v);
    c.sum = checksum(&c);
    if (n->pending != 0u) { return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_JOB_RUNNING); }
    if (hal_config_save_start(&c, sizeof c) != 0) {
        return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_STORE);
    }
    return RESULT_PENDING;
}

int plumb_node_stored_params(plumb_params *p)
{
    saved_config c;
    if (hal_config_load(&c, sizeof c) != 0 || c.magic != CONFIG_MAGIC ||
        c.count != (uint32_t)PLUMB_P_COUNT || c.sum != checksum(&c)) {
        return -1;
    }
    (void)memcpy(p->v, c.v, sizeof p->v);
    /* saved before protocol 1.6, which refuses the pair: retune on with
     * the unstable equilibrium did nothing there, so it loads as off */
    if (p->v[PLUMB_P_EQUILIBRIUM] == (double)PLUMB_V_EQUILIBRIUM_UNSTABLE) {
        p->v[PLUMB_P_RETUNE] = (double)PLUMB_V_OFF_ON_OFF;
    }
    return 0;
}

static uint8_t load_config(plumb_node *n)
{
    plumb_params p;
    if (plumb_node_stored_params(&p) != 0) {
        return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_NO_CONFIG);
    }
    return apply_params(n, &p, 1);
}

/* ---- weights (calibration) ----------------------------------------------- */

/* The design weights belong to: the variant (an ADALINE's estimator id,
 * equal to its PLUMB_WEIGHTS_* variant), the model and window, and the
 * lsb for the fixed-point one. */
static plumb_node_design design_of(uint8_t id, const plumb_adaline_config *a, double lsb_rad)
{
    plumb_node_design d;
    (void)memset(&d, 0, sizeof d);
    d.id = id;
    d.eq = (uint8_t)a->model.equilibrium;
    d.window = a->window;
    d.dt_s = a->model.dt_s;
    d.omega_rad_s = a->model.omega_rad_s;
    d.xi_per_s = a->model.xi_per_s;
    d.lsb_rad = id == PLUMB_WEIGHTS_Q31 ? lsb_rad : 0.0;
    return d;
}

/* The ADALINE design of the active configuration (id 0xFF: not an ADALINE). */
static plumb_node_design design_now(const plumb_node *n)
{
    const plumb_app_config *c = &n->app->cfg;
    if (!plumb_estimator_is_adaline(c->estimator)) {
        plumb_node_design d;
        (void)memset(&d, 0, sizeof d);
        d.id = 0xFFu;
        return d;
    }
    return design_of((uint8_t)c->estimator, &c->adaline, c->lsb_rad);
}

static plumb_node_design design_of_meta(const plumb_weights_meta *m)
{
    return design_of(m->variant, &m->cfg, m->lsb_rad);
}

/* The same IEEE bits: a design is the same only bit for bit (-0 != +0). */
static bool same_bits(double a, double b)
{
    uint64_t x, y;
    (void)memcpy(&x, &a, sizeof x);
    (void)memcpy(&y, &b, sizeof y);
    return x == y;
}

/* bit for bit, as plumb_weights_same_design, member by member (a memcmp of
 * the structures would compare their padding too, which an assignment need
 * not copy) */
static bool same_design(const plumb_node_design *a, const plumb_node_design *b)
{
    return a->id == b->id && a->eq == b->eq && a->window == b->window &&
           same_bits(a->dt_s, b->dt_s) && same_bits(a->omega_rad_s, b->omega_rad_s) &&
           same_bits(a->xi_per_s, b->xi_per_s) && same_bits(a->lsb_rad, b->lsb_rad);
}

/* The running ADALINE's design as an image header wants it (the q31
 * shifts from the running estimator): 0, or -1 when it is not an ADALINE.
 * Leaves the weights in node_w. */
static int want_meta(plumb_node *n, plumb_weights_meta *want)
{
    if (!plumb_estimator_is_adaline(n->app->cfg.estimator) ||
        plumb_app_weights_get(n->app, &node_w) != 0) {
        return -1;
    }
    (void)memset(want, 0, sizeof *want);
    want->variant = (uint8_t)node_w.id;
    want->cfg = node_w.cfg;
    want->lsb_rad = node_w.lsb_rad;
    (void)memcpy(want->shift, node_w.shift, sizeof want->shift);
    return 0;
}

/* Read the stored image into hal_weights_buffer(), check it, decode it for
 * the running design into node_w: a plumb_weights_result, or
 * PLUMB_NODE_BOOT_NONE (nothing stored); *meta filled when the image
 * validated (also for another design). Changes nothing in the app. */
static int read_stored(plumb_node *n, int *validated, plumb_weights_meta *meta)
{
    *validated = 0;
    uint8_t *buf = (uint8_t *)hal_weights_buffer();
    const uint32_t cap = hal_weights_capacity();
    if (buf == NULL || cap == 0u) { return PLUMB_NODE_BOOT_NONE; }
    const int32_t len = hal_weights_load(buf, cap);
    if (len <= 0) { return PLUMB_NODE_BOOT_NONE; }
    int r = plumb_weights_validate(buf, (uint32_t)len, meta);
    if (r != (int)PLUMB_WEIGHTS_OK) { return r; }
    *validated = 1;
    plumb_weights_meta want;
    if (want_meta(n, &want) != 0) { return PLUMB_NODE_BOOT_NOT_ADALINE; }
    plumb_weights_meta got;
    r = plumb_weights_decode(buf, (uint32_t)len, &want, &got, &node_w.w,
                             3u * PLUMB_MAX_WINDOW);
    return r;
}

/* Give node_w (decoded from the image `m`) to the app; record it. */
static int take_loaded(plumb_node *n, const plumb_weights_meta *m)
{
    if (plumb_app_weights_set(n->app, &node_w) != PLUMB_OK) { return -1; }
    n->weights.state = PLUMB_WSTATE_LOADED;
    n->weights.version = m->version;
    n->weights.crc = m->crc;
    n->weights.trained = m->trained;
    n->weights.design = design_of_meta(m);
    n->weights.gen++;
    return 0;
}

/* At start: the stored image, when the configured estimator is an ADALINE
 * of its design; otherwise the least-squares start, and why (boot_result,
 * STATUS weights_state mismatch or corrupt). */
static void boot_load_weights(plumb_node *n)
{
    plumb_node_weights *w = &n->weights;
    (void)memset(w, 0, sizeof *w);
    w->design.id = 0xFFu;
    plumb_weights_meta m;
    int validated;
    const int r = read_stored(n, &validated, &m);
    if (validated != 0) { w->stored_version = m.version; }
    w->boot_result = r;
    if (r == (int)PLUMB_WEIGHTS_OK) {
        if (take_loaded(n, &m) != 0) { w->boot_result = PLUMB_NODE_BOOT_REFUSED; }
    } else if (r == (int)PLUMB_WEIGHTS_E_DESIGN) {
        w->state = PLUMB_WSTATE_MISMATCH;
        w->version = m.version;
        w->crc = m.crc;
        w->design = design_of_meta(&m);
    } else if (r < 0) {
        w->state = PLUMB_WSTATE_CORRUPT;
    } else {
        /* none stored, or not an ADALINE: the least-squares start (state none) */
    }
    n->weights_before_train = *w;
}

static uint8_t load_weights(plumb_node *n, float *value)
{
    if (n->pending == 3u) { /* a weights write runs */
        return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_JOB_RUNNING);
    }
    if (n->pending != 0u) { return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_JOB_RUNNING); }
    if (!plumb_estimator_is_adaline(n->app->cfg.estimator)) {
        return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_NOT_ADALINE);
    }
    if (plumb_app_training(n->app) != 0) {
        return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_TRAINING);
    }
    plumb_weights_meta m;
    int validated;
    const int r = read_stored(n, &validated, &m);
    if (r == (int)PLUMB_WEIGHTS_E_DESIGN) {
        return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_OTHER_DESIGN);
    }
    if (r != (int)PLUMB_WEIGHTS_OK) {
        return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_NO_WEIGHTS);
    }
    if (take_loaded(n, &m) != 0) { return PLUMB_RESULT_REJECTED; }
    if (m.version > n->weights.stored_version) { n->weights.stored_version = m.version; }
    n->weights_before_train = n->weights;
    *value = (float)m.version;
    return PLUMB_RESULT_OK;
}

/* Encode the running ADALINE's weights into hal_weights_buffer() and start
 * writing them: answered by run_pending when the write ends. */
static uint8_t save_weights(plumb_node *n)
{
    if (!plumb_estimator_is_adaline(n->app->cfg.estimator)) {
        return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_NOT_ADALINE);
    }
    if (plumb_app_training(n->app) != 0) {
        return refuse(n, PLUMB_RESULT_REJECTED, PLUMB_REASON_TRAINING);
    }
    uint8_t *buf = (uint8_t *)hal_weights_buffer();
    if (n->pending != 0u) { return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_JOB_RUNNING); }
    if (buf == NULL) { return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_STORE); }
    plumb_weights_meta m;
    if (want_meta(n, &m) != 0) { return PLUMB_RESULT_REJECTED; }
    uint32_t updates = 0;
    int trained = 0;
    (void)plumb_app_adaline_info(n->app, &updates, &trained);
    const plumb_node_design d = design_now(n);
    const bool unchanged = (n->weights.state == PLUMB_WSTATE_LOADED ||
                            n->weights.state == PLUMB_WSTATE_SAVED) &&
                           same_design(&n->weights.design, &d);
    m.trained = (trained != 0 || (unchanged && n->weights.trained != 0u)) ? 1u : 0u;
    m.updates = updates;
    /* the stored version + 1; after UINT32_MAX, 1 again (0 is no version) */
    m.version = n->weights.stored_version < UINT32_MAX ? n->weights.stored_version + 1u : 1u;
    uint32_t len = 0;
    if (plumb_weights_encode(&m, &node_w.w, buf, hal_weights_capacity(), &len) !=
            (int)PLUMB_WEIGHTS_OK ||
        hal_weights_save_start(buf, len) != 0) {
        return refuse(n, PLUMB_RESULT_STORAGE_ERROR, PLUMB_REASON_STORE);
    }
    n->save_version = m.version;
    n->save_crc = m.crc;
    n->save_trained = m.trained;
    n->save_gen = n->weights.gen;
    n->save_design = d;
    n->pending = 3;
    return RESULT_PENDING;
}

/* The weights write ended (rc 0 written and verified). */
static uint8_t weights_saved(plumb_node *n, int rc)
{
    if (rc != 0) { return PLUMB_RESULT_STORAGE_ERROR; }
    plumb_node_weights *w = &n->weights;
    w->stored_version = n->save_version;
    const plumb_node_design d = design_now(n);
    if (w->gen == n->save_gen && same_design(&n->save_design, &d)) {
        /* the running weights are what was written (same generation, and
         * no retune swapped the design during the write) */
        w->state = PLUMB_WSTATE_SAVED;
        w->version = n->save_version;
        w->crc = n->save_crc;
        w->trained = n->save_trained;
        w->design = n->save_design;
        /* what is saved is kept: no abort goes back past it */
        n->app->train_backup = 0;
        n->weights_before_train = *w;
    }
    return PLUMB_RESULT_OK;
}

/* The app's training calls answer PLUMB_ERR_ESTIMATOR when no ADALINE runs. */
static int train_reason(plumb_status st)
{
    return st == PLUMB_ERR_ESTIMATOR ? (int)PLUMB_REASON_NOT_ADALINE : (int)reason_of((int)st);
}

static uint8_t train_command(plumb_node *n, uint8_t opcode, float value)
{
    plumb_node_weights *w = &n->weights;
    if (opcode == PLUMB_OP_TRAIN_START) {
        if (!(value == (float)PLUMB_TRAIN_MODE_BUS || value == (float)PLUMB_TRAIN_MODE_EKF)) {
            return PLUMB_RESULT_OUT_OF_RANGE;
        }
        const uint8_t mode = (uint8_t)value;
        const plumb_status st = plumb_app_train_start(n->app, mode);
        if (st != PLUMB_OK) { return refuse(n, PLUMB_RESULT_REJECTED, train_reason(st)); }
        n->train_mode = mode;
        n->tgt_mask = 0;
        n->weights_before_train = *w;
        const plumb_node_design d = design_now(n);
        if (!(w->state == PLUMB_WSTATE_LOADED || w->state == PLUMB_WSTATE_SAVED ||
              w->state == PLUMB_WSTATE_TRAINED) ||
            !same_design(&w->design, &d)) {
            w->version = 0; /* trained from the least-squares start */
            w->crc = 0;
        }
        w->state = PLUMB_WSTATE_TRAINED;
        w->trained = 0;
        w->design = d;
        w->gen++;
        return PLUMB_RESULT_OK;
    }
    if (opcode == PLUMB_OP_TRAIN_STOP) {
        const plumb_status stop = plumb_app_train_stop(n->app);
        if (stop != PLUMB_OK) { return refuse(n, PLUMB_RESULT_REJECTED, train_reason(stop)); }
        return PLUMB_RESULT_OK;
    }
    /* TRAIN_ABORT: the weights from before TRAIN_START, and what was known of them */
    const plumb_status st = plumb_app_train_abort(n->app);
    if (st != PLUMB_OK) { return refuse(n, PLUMB_RESULT_REJECTED, train_reason(st)); }
    const uint32_t stored = w->stored_version, gen = w->gen;
    *w = n->weights_before_train;
    w->stored_version = stored;
    w->gen = gen + 1u;
    return PLUMB_RESULT_OK;
}

/* STATUS: the weights as they apply to the running estimator. */
static void weights_report(const plumb_node *n, uint8_t *state, uint32_t *version, uint32_t *crc)
{
    const plumb_node_weights *w = &n->weights;
    const plumb_node_design d = design_now(n);
    *state = w->state;
    *version = w->version;
    *crc = w->crc;
    if ((w->state == PLUMB_WSTATE_LOADED || w->state == PLUMB_WSTATE_TRAINED ||
         w->state == PLUMB_WSTATE_SAVED) &&
        !same_design(&w->design, &d)) { /* another estimator or design runs */
        *state = PLUMB_WSTATE_NONE;
        *version = 0;
        *crc = 0;
    }
}

static uint8_t command(plumb_node *n, const struct plumb_can_command_t *c, uint64_t key,
                       float *value)
{
    if (privileged(c->opcode) && !allowed(n)) {
        /* nothing changes; the value in force, as other refusals answer it */
        if (c->opcode == PLUMB_OP_SET_PARAM && c->index < (uint8_t)PLUMB_P_COUNT) {
            *value = (float)n->params.v[c->index];
        } else if (c->opcode == PLUMB_OP_SELECT_ESTIMATOR) {
            *value = (float)n->params.v[PLUMB_P_ESTIMATOR];
        } else {
            /* the other commands answer no value */
        }
        return PLUMB_RESULT_LOCKED;
    }
    switch (c->opcode) {
    case PLUMB_OP_SELECT_ESTIMATOR: {
        plumb_params p;
        p = n->params;
        if (plumb_param_check(PLUMB_P_ESTIMATOR, (double)c->value) != PLUMB_OK) {
            return PLUMB_RESULT_OUT_OF_RANGE;
        }
        p.v[PLUMB_P_ESTIMATOR] = (double)c->value;
        const uint8_t r = apply_params(n, &p, 0);
        *value = (float)n->params.v[PLUMB_P_ESTIMATOR];
        return r;
    }
    case PLUMB_OP_RESET:
        plumb_app_reset(n->app);
        return PLUMB_RESULT_OK;
    case PLUMB_OP_TRAIN_START:
    case PLUMB_OP_TRAIN_STOP:
    case PLUMB_OP_TRAIN_ABORT: return train_command(n, c->opcode, c->value);
    case PLUMB_OP_SAVE_WEIGHTS: return save_weights(n);
    case PLUMB_OP_LOAD_WEIGHTS: return load_weights(n, value);
    case PLUMB_OP_GET_PARAM:
        if (c->index >= (uint8_t)PLUMB_P_COUNT) { return PLUMB_RESULT_BAD_INDEX; }
        *value = (float)n->params.v[c->index];
        return PLUMB_RESULT_OK;
    case PLUMB_OP_SET_PARAM: {
        if (c->index >= (uint8_t)PLUMB_P_COUNT) { return PLUMB_RESULT_BAD_INDEX; }
        if (plumb_param_check(c->index, (double)c->value) != PLUMB_OK) {
            *value = (float)n->params.v[c->index];
            return PLUMB_RESULT_OUT_OF_RANGE;
        }
        plumb_params p;
        p = n->params;
        p.v[c->index] = (double)c->value;
        const uint8_t r = apply_params(n, &p, plumb_param_redesigns(c->index));
        *value = (float)n->params.v[c->index];
        return r;
    }
    case PLUMB_OP_SAVE_CONFIG: {
        const uint8_t r = save_config(n);
        if (r == RESULT_PENDING) { n->pending = 2; }
        return r;
    }
    case PLUMB_OP_LOAD_CONFIG: return load_config(n);
    case PLUMB_OP_GET_VERSION: {
        send_version(n);
        const uint32_t version = PLUMB_PROTO_MAJOR * 256u + PLUMB_PROTO_MINOR;
        *value = (float)version;
        return PLUMB_RESULT_OK;
    }
    case PLUMB_OP_PING: *value = c->value; return PLUMB_RESULT_OK;
    case PLUMB_OP_UNLOCK: return unlock(n, key, value);
    case PLUMB_OP_LOCK: n->sec.unlocked = 0; return PLUMB_RESULT_OK;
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
    if (seq != n->tgt_seq || n->tgt_mask == 0u) {
        n->tgt_seq = seq;
        n->tgt_mask = 0;
    }
    n->tgt[comp] = value;
    n->tgt_mask |= (uint8_t)(1u << comp);
    /* with the ekf teacher, alpha_r alone is a target (the app takes
     * alpha_c, alpha_s from the teacher; components 1, 2 are not needed) */
    if (n->train_mode == PLUMB_TRAIN_MODE_EKF && comp == 0u) {
        n->tgt[1] = 0.0f;
        n->tgt[2] = 0.0f;
        n->tgt_mask = 7u;
    } else if (n->train_mode == PLUMB_TRAIN_MODE_EKF) {
        n->tgt_mask = 0; /* (a component 1 or 2 after its component 0) */
        return;
    } else {
        /* the bus teaches all three components */
    }
    if (n->tgt_mask == 7u) {
        if (plumb_app_set_target(n->app, n->tgt, seq) != 0) { n->cnt.rx_ignored++; }
        n->tgt_mask = 0;
    }
}

static void pack_response(const plumb_node *n, const struct plumb_can_response_t *r,
                          plumb_can_frame *resp)
{
    plumb_proto_encode_response(r, n->node, resp);
}

int plumb_node_on_frame(plumb_node *n, const plumb_can_frame *in, plumb_can_frame *resp)
{
    const uint32_t base = plumb_proto_base(in->id, n->node);
    if (base == PLUMB_ID_SENSOR_SAMPLE) {
        uint16_t seq;
        int32_t code;
        if (plumb_proto_decode_sample(in, &seq, &code) != 0) {
            n->cnt.rx_ignored++;
            return 0;
        }
        const hal_sample s = {.code = code, .is_code = 1, .seq = seq};
        hal_sensor_feed(&s);
        return 0;
    }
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
        r.cmd_seq = in->dlc > 0u ? in->data[0] : 0u;
        r.opcode = in->dlc > 1u ? in->data[1] : 0u;
        r.result = PLUMB_RESULT_BAD_DLC;
    } else {
        struct plumb_can_command_t c;
        (void)plumb_can_command_unpack(&c, in->data, in->dlc);
        r.cmd_seq = c.cmd_seq;
        r.opcode = c.opcode;
        r.index = c.index;
        float value = 0.0f;
        n->reason = PLUMB_REASON_NONE;
        r.result = command(n, &c, frame_key(in->data), &value);
        r.value = value;
        r.reason = r.result == PLUMB_RESULT_OK ? (uint8_t)PLUMB_REASON_NONE : n->reason;
        if (r.result == RESULT_PENDING) { /* answered by plumb_node_poll */
            n->pend_seq = c.cmd_seq;
            n->pend_opcode = c.opcode;
            n->pend_index = c.index;
            return 0;
        }
    }
    pack_response(n, &r, resp);
    return 1;
}

int plumb_node_busy(const plumb_node *n) { return n->pending != 0u; }

void plumb_node_route(plumb_node *n, const plumb_can_frame *f)
{
    plumb_can_frame resp;
    if (plumb_node_on_frame(n, f, &resp) != 0) { plumb_node_send(n, &resp); }
}

/* The value a deferred answer carries (as the immediate one would). */
static float pending_value(const plumb_node *n)
{
    switch (n->pend_opcode) {
    case PLUMB_OP_SELECT_ESTIMATOR: return (float)n->params.v[PLUMB_P_ESTIMATOR];
    case PLUMB_OP_SET_PARAM:
        return n->pend_index < (uint8_t)PLUMB_P_COUNT ? (float)n->params.v[n->pend_index] : 0.0f;
    case PLUMB_OP_SAVE_WEIGHTS: return (float)n->save_version;
    default: return 0.0f;
    }
}

/* Advance the pending job; send its answer when it ends. */
static void run_pending(plumb_node *n)
{
    uint8_t result;
    uint8_t reason = PLUMB_REASON_NONE;
    if (n->pending == 1u) {
        const int rc = plumb_app_configure_step(n->app, n->design_budget);
        if (rc == PLUMB_PENDING) { return; }
        if (rc == (int)PLUMB_OK) { n->params = n->pend_params; }
        result = rc == (int)PLUMB_OK ? PLUMB_RESULT_OK : PLUMB_RESULT_REJECTED;
        reason = reason_of(rc); /* the design's own checks: a window too short, ... */
    } else if (n->pending == 2u) {
        const int rc = hal_config_poll();
        if (rc == HAL_CONFIG_PENDING) { return; }
        result = rc == 0 ? PLUMB_RESULT_OK : PLUMB_RESULT_STORAGE_ERROR;
        reason = rc == 0 ? (uint8_t)PLUMB_REASON_NONE : (uint8_t)PLUMB_REASON_STORE;
    } else {
        const int rc = hal_weights_poll();
        if (rc == HAL_CONFIG_PENDING) { return; }
        result = weights_saved(n, rc);
        reason = result == PLUMB_RESULT_OK ? (uint8_t)PLUMB_REASON_NONE : (uint8_t)PLUMB_REASON_STORE;
    }
    n->pending = 0;
    const struct plumb_can_response_t r = {.cmd_seq = n->pend_seq,
                                           .opcode = n->pend_opcode,
                                           .index = n->pend_index,
                                           .result = result,
                                           .reason = reason,
                                           .value = pending_value(n)};
    plumb_can_frame f;
    pack_response(n, &r, &f);
    plumb_node_send(n, &f);
}

/* ---- periodic ------------------------------------------------------------ */

static uint32_t sat24(uint32_t v) { return v > EKF_COUNT_MAX ? EKF_COUNT_MAX : v; }
static uint8_t sat8(uint32_t v) { return v > 0xFFu ? 0xFFu : (uint8_t)v; }

static void send_status(plumb_node *n)
{
    const plumb_app_counters *a = &n->app->cnt;
    const hal_counters *h = &n->cnt.hal;
    struct plumb_can_status_t s = {.page = n->status_page};
    plumb_ekf_health eh = {0};
    const bool ekf = n->status_page == 0u || n->status_page == 12u || n->status_page == 13u
                         ? plumb_app_ekf_health(n->app, &eh) == 0
                         : false;
    switch (n->status_page) {
    case 0:
        /* a divergence since the previous page 0 (the count restarts with
         * every new ekf: any change then, as long as it is not 0) */
        s.diverged = ekf && eh.divergences != n->last_divergences && eh.divergences > 0u;
        s.unlocked = n->sec.unlocked;
        n->last_divergences = ekf ? eh.divergences : 0u;
        /* flags over the last cycle of pages (about 2 s) */
        n->cnt.stale = h->samples_late != n->last_late;
        n->cnt.sensor_missing = h->samples_late != n->last_late && a->processed == n->last_processed;
        n->last_late = h->samples_late;
        n->last_received = h->samples_received;
        n->last_processed = a->processed;
        s.mode = mode_of(n);
        s.estimator = (uint8_t)n->app->cfg.estimator;
        s.stale_sample = n->cnt.stale;
        s.sensor_missing = n->cnt.sensor_missing;
        s.queue_overflow = a->queue_full > 0u;
        s.tx_overflow = n->cnt.tx_dropped > 0u;
        s.bus_error = h->bus_error;
        s.error_passive = h->error_passive;
        s.bus_off = h->bus_off;
        s.config_error = n->config_error;
        s.clock_fault = h->clock_fault;
        s.can_down = h->can_down;
        s.telemetry_divider = (uint16_t)n->params.v[PLUMB_P_TELEMETRY_DIVIDER];
        s.isr_load = (uint16_t)(h->isr_load_x100 > 65535u ? 65535u : h->isr_load_x100);
        break;
    case 1: s.samples_received = h->samples_received; break;
    case 2: s.samples_processed = a->processed; break;
    case 3: s.samples_missed = h->samples_missed; break;
    case 4: s.samples_late = h->samples_late; break;
    case 5: s.tx_dropped = n->cnt.tx_dropped; break;
    case 6: s.rx_ignored = n->cnt.rx_ignored; break;
    case 7:
        s.bus_errors = h->bus_errors;
        s.bus_off_events = h->bus_off_events > 0xFFFFFFu ? 0xFFFFFFu : h->bus_off_events; /* saturates */
        break;
    case 8: s.isr_cycles_max = h->isr_max; break;
    case 9: s.samples_bad = h->samples_bad; break;
    case 10: s.link_dropped = h->link_dropped; break;
    case 11: s.rx_overruns = h->rx_overruns; break;
    case 12:
        s.ekf_nis = ekf ? eh.nis : NAN;
        s.ekf_steps = ekf ? sat24(eh.steps) : 0u;
        break;
    case 13:
        s.ekf_w_hz = ekf ? (float)((double)eh.w / TWO_PI) : NAN;
        s.ekf_divergences = ekf ? sat24(eh.divergences) : 0u;
        break;
    case 14: case 15: case 16: case 17: {
        plumb_app_train_progress tp;
        const bool have = plumb_app_train_progress_get(n->app, &tp) == 0;
        if (n->status_page == 14u) {
            s.train_updates = have ? tp.updates : 0u;
            s.train_within = have ? sat24(tp.within) : 0u;
        } else if (n->status_page == 15u) {
            s.train_err_r = have ? tp.err[0] : NAN;
            s.train_no_teacher = have ? sat24(tp.teacher_missing) : 0u;
        } else if (n->status_page == 16u) {
            s.train_err_c = have ? tp.err[1] : NAN;
            s.train_state = have ? tp.state : 0u;
        } else {
            s.train_err_s = have ? tp.err[2] : NAN;
        }
        break;
    }
    case 20:
        s.unlock_state = n->sec.unlocked     ? PLUMB_UNLOCK_STATE_OPEN
                         : n->sec.locked_out ? PLUMB_UNLOCK_STATE_LOCKED_OUT
                                             : PLUMB_UNLOCK_STATE_LOCKED;
        s.unlocks = sat16(n->sec.unlocks);
        s.key_failures = sat16(n->sec.key_failures);
        s.locked_refusals = sat16(n->sec.refusals);
        break;
    case 21: /* the sensor checks (docs/faults.md) */
        s.rejected_rails = sat24(a->rejected_rails);
        s.rejected_stuck = sat24(a->rejected_stuck);
        s.sensor_faults = sat8(a->sensor_faults);
        break;
    case 22: /* the estimators' faults */
        s.rejected_nonfinite = sat16(a->rejected_nonfinite);
        s.nonfinite_estimates = sat16(a->nonfinite);
        s.cov_resets = sat16(a->cov_resets);
        s.weights_resets = sat8(a->weights_resets);
        break;
    case 23: { /* the running estimator's range (unstable equilibrium: parked out of it) */
        uint32_t exits;
        uint8_t parked;
        plumb_app_range(n->app, &exits, &parked);
        s.range_exits = exits;
        s.ekf_parked = parked != 0u ? 1u : 0u;
        break;
    }
    default: {
        uint8_t state;
        uint32_t version, crc;
        weights_report(n, &state, &version, &crc);
        if (n->status_page == 18u) {
            s.weights_version = version;
            s.weights_state = state;
        } else {
            s.weights_crc = crc;
        }
        break;
    }
    }
    plumb_can_frame f;
    plumb_proto_encode_status(&s, n->node, &f);
    plumb_node_send(n, &f);
    n->status_page = (uint8_t)((n->status_page + 1u) % PLUMB_NODE_STATUS_PAGES);
}

static void send_heartbeat(plumb_node *n, uint32_t now_ms)
{
    const uint8_t counter = n->hb_counter;
    n->hb_counter++;
    plumb_can_frame f;
    plumb_proto_encode_heartbeat(now_ms, mode_of(n), counter, n->node, &f);
    plumb_node_send(n, &f);
}

/* The `node` parameter changed (SET_PARAM, LOAD_CONFIG): once its answer
 * is out on the old identifier, the node takes the new number: its receive
 * filter first (a refusal keeps the old number), then FW_VERSION and a
 * HEARTBEAT on the new identifiers. */
static void follow_node_number(plumb_node *n, uint32_t now_ms)
{
    const double want = n->params.v[PLUMB_P_NODE];
    if (want == (double)n->node || !(want >= 0.0 && want <= (double)PLUMB_NODE_MAX)) { return; }
    const uint32_t to = (uint32_t)want;
    uint32_t ids[PLUMB_PROTO_RX_IDS];
    plumb_proto_rx_ids(to, ids);
    if (hal_can_set_filter(ids, PLUMB_PROTO_RX_IDS) != 0) {
        n->params.v[PLUMB_P_NODE] = (double)n->node; /* the target refused: nothing changes */
        return;
    }
    n->node = to;
    send_version(n);
    n->next_heartbeat_ms = now_ms; /* due now: the bus sees the new number at once */
}

void plumb_node_poll(plumb_node *n, uint32_t now_ms)
{
    n->sec.now_ms = now_ms;
    security_expire(n);
    if (n->pending != 0u) { run_pending(n); }
    follow_node_number(n, now_ms); /* after every answer: those went out on the old number */
    (void)plumb_app_poll(n->app, n->design_budget); /* the app's own work (retuning, a rebuild) */
    const uint32_t wr = n->app->cnt.weights_resets;
    if (wr != n->last_weights_resets) { /* lost weights: rebuilt to the design's (docs/faults.md) */
        n->last_weights_resets = wr;
        n->weights.state = PLUMB_WSTATE_NONE;
        n->weights.version = 0;
        n->weights.crc = 0;
        n->weights.trained = 0;
        n->weights.gen++; /* a save begun before does not mark them saved */
    }
    hal_counters_get(&n->cnt.hal);
    plumb_record r;
    const uint32_t divider = (uint32_t)n->params.v[PLUMB_P_TELEMETRY_DIVIDER];
    while (plumb_app_pop(n->app, &r) == 0) {
        if (++n->decim < divider) { continue; }
        n->decim = 0;
        plumb_can_frame f[3];
        plumb_proto_encode_record(&r, n->node, f);
        for (int i = 0; i < 3; i++) { plumb_node_send(n, &f[i]); }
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
