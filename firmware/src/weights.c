/*
 * The stored image of trained ADALINE weights (weights.h for the layout).
 */
#include "plumb/weights.h"

#include <math.h>
#include <stdbool.h>
#include <string.h>

/* ---- CRC-32 (reflected 0xEDB88320, four bits per step, as hal/drivers/store.c) */

static const uint32_t crc_nibble[16] = {
    0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu, 0x76DC4190u, 0x6B6B51F4u,
    0x4DB26158u, 0x5005713Cu, 0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
    0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu,
};

uint32_t plumb_weights_crc32(uint32_t crc, const void *data, uint32_t len)
{
    const uint8_t *p = (const uint8_t *)data;
    uint32_t c = ~crc;
    for (uint32_t i = 0; i < len; i++) {
        c ^= p[i];
        c = (c >> 4) ^ crc_nibble[c & 15u];
        c = (c >> 4) ^ crc_nibble[c & 15u];
    }
    return ~c;
}

const char *plumb_weights_result_str(int r)
{
    switch (r) {
    case PLUMB_WEIGHTS_OK: return "ok";
    case PLUMB_WEIGHTS_E_NULL: return "null pointer";
    case PLUMB_WEIGHTS_E_SIZE: return "wrong size (truncated, trailing bytes or no room)";
    case PLUMB_WEIGHTS_E_MAGIC: return "not a weights image";
    case PLUMB_WEIGHTS_E_FORMAT: return "another image format";
    case PLUMB_WEIGHTS_E_CRC: return "corrupted (CRC mismatch)";
    case PLUMB_WEIGHTS_E_FIELD: return "a header field out of range";
    case PLUMB_WEIGHTS_E_VALUE: return "a weight not finite or beyond the clamp";
    case PLUMB_WEIGHTS_E_DESIGN: return "made for another design";
    default: return "unknown";
    }
}

uint32_t plumb_weights_size(uint32_t window)
{
    if (window == 0u || window > PLUMB_MAX_WINDOW) { return 0u; }
    return PLUMB_WEIGHTS_BYTES(window);
}

/* ---- little-endian fields --------------------------------------------- */

static void put16(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static void put32(uint8_t *p, uint32_t v)
{
    for (unsigned i = 0; i < 4u; i++) { p[i] = (uint8_t)(v >> (8u * i)); }
}

static void put64(uint8_t *p, double d)
{
    uint64_t v;
    (void)memcpy(&v, &d, sizeof v);
    for (unsigned i = 0; i < 8u; i++) { p[i] = (uint8_t)(v >> (8u * i)); }
}

static uint32_t get16(const uint8_t *p) { return (uint32_t)p[0] | ((uint32_t)p[1] << 8); }

static uint32_t get32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

static double get64(const uint8_t *p)
{
    uint64_t v = 0;
    for (unsigned i = 0; i < 8u; i++) { v |= (uint64_t)p[i] << (8u * i); }
    double d;
    (void)memcpy(&d, &v, sizeof d);
    return d;
}

enum {
    O_MAGIC = 0, O_FORMAT = 4, O_HEADER = 6, O_TOTAL = 8, O_VARIANT = 12, O_EQ = 13,
    O_FLAGS = 14, O_PAD0 = 15, O_WINDOW = 16, O_VERSION = 20, O_UPDATES = 24, O_HOLD = 28,
    O_DT = 32, O_OMEGA = 40, O_XI = 48, O_T0 = 56, O_LSB = 64, O_SIGMA0 = 72, O_MU = 80,
    O_EPS = 88, O_TOL = 96, O_SHIFT = 104, O_PAD1 = 107, O_WEIGHTS = 112
};
_Static_assert(O_WEIGHTS == PLUMB_WEIGHTS_HEADER_BYTES, "header layout");

/* ---- checks shared by encode and validate ------------------------------ */

/* adaline-q31's training clamp: [-2^b, 2^b - 1], b = min(31, 39 - ceil(log2 K)) */
static unsigned clamp_bits(uint32_t k)
{
    unsigned lg = 0;
    while (lg < 32u && (1ULL << lg) < (uint64_t)k) { lg++; } /* ceil(log2 K) */
    return lg <= 8u ? 31u : 39u - lg;
}

static int check_meta(const plumb_weights_meta *m)
{
    if (m->variant != PLUMB_WEIGHTS_F32 && m->variant != PLUMB_WEIGHTS_Q31) {
        return PLUMB_WEIGHTS_E_FIELD;
    }
    if (m->trained > 1u) { return PLUMB_WEIGHTS_E_FIELD; }
    if (plumb_weights_size(m->cfg.window) == 0u) { return PLUMB_WEIGHTS_E_FIELD; }
    if ((unsigned)m->cfg.model.equilibrium > 1u) { return PLUMB_WEIGHTS_E_FIELD; }
    if (!isfinite(m->cfg.model.t0_s)) { return PLUMB_WEIGHTS_E_FIELD; }
    if (plumb_adaline_config_validate(&m->cfg) != PLUMB_OK) { return PLUMB_WEIGHTS_E_FIELD; }
    if (!isfinite(m->lsb_rad) || m->lsb_rad <= 0.0) { return PLUMB_WEIGHTS_E_FIELD; }
    for (unsigned i = 0; i < 3u; i++) {
        const uint8_t sh = m->shift[i];
        if (m->variant == PLUMB_WEIGHTS_F32) {
            if (sh != 0u) { return PLUMB_WEIGHTS_E_FIELD; }
        } else if (sh < PLUMB_Q_FRAC || sh > 62u) {
            return PLUMB_WEIGHTS_E_FIELD;
        } else {
            /* a Q31 shift in range */
        }
    }
    return PLUMB_WEIGHTS_OK;
}

/* The weights: 3 K little-endian words at p (image) or in host words (w). */
static int check_weight_word(uint8_t variant, uint32_t word, unsigned b)
{
    if (variant == PLUMB_WEIGHTS_F32) {
        float f;
        (void)memcpy(&f, &word, sizeof f);
        return isfinite(f) ? PLUMB_WEIGHTS_OK : PLUMB_WEIGHTS_E_VALUE;
    }
    const int64_t v = (int32_t)word;
    const int64_t lim = (int64_t)1 << b;
    return v >= -lim && v <= lim - 1 ? PLUMB_WEIGHTS_OK : PLUMB_WEIGHTS_E_VALUE;
}

/* ---- encode ------------------------------------------------------------ */

int plumb_weights_encode(plumb_weights_meta *m, const void *w, uint8_t *buf, uint32_t cap,
                         uint32_t *len)
{
    if (m == NULL || w == NULL || buf == NULL || len == NULL) { return PLUMB_WEIGHTS_E_NULL; }
    int r = check_meta(m);
    if (r != (int)PLUMB_WEIGHTS_OK) { return r; }
    const uint32_t k = m->cfg.window, n = 3u * k, total = PLUMB_WEIGHTS_BYTES(k);
    const unsigned b = clamp_bits(k);
    const uint8_t *words = (const uint8_t *)w; /* float and int32 alike: 32-bit host words */
    for (uint32_t i = 0; i < n; i++) {
        uint32_t word;
        (void)memcpy(&word, words + (size_t)4u * i, 4);
        r = check_weight_word(m->variant, word, b);
        if (r != (int)PLUMB_WEIGHTS_OK) { return r; }
    }
    if (cap < total) { return PLUMB_WEIGHTS_E_SIZE; }
    (void)memset(buf, 0, PLUMB_WEIGHTS_HEADER_BYTES);
    put32(buf + O_MAGIC, PLUMB_WEIGHTS_MAGIC);
    put16(buf + O_FORMAT, PLUMB_WEIGHTS_FORMAT);
    put16(buf + O_HEADER, PLUMB_WEIGHTS_HEADER_BYTES);
    put32(buf + O_TOTAL, total);
    buf[O_VARIANT] = m->variant;
    buf[O_EQ] = (uint8_t)m->cfg.model.equilibrium;
    buf[O_FLAGS] = m->trained ? 1u : 0u;
    put32(buf + O_WINDOW, k);
    put32(buf + O_VERSION, m->version);
    put32(buf + O_UPDATES, m->updates);
    put32(buf + O_HOLD, m->cfg.hold);
    put64(buf + O_DT, m->cfg.model.dt_s);
    put64(buf + O_OMEGA, m->cfg.model.omega_rad_s);
    put64(buf + O_XI, m->cfg.model.xi_per_s);
    put64(buf + O_T0, m->cfg.model.t0_s);
    put64(buf + O_LSB, m->lsb_rad);
    put64(buf + O_SIGMA0, m->cfg.sigma0);
    put64(buf + O_MU, m->cfg.mu);
    put64(buf + O_EPS, m->cfg.eps);
    put64(buf + O_TOL, m->cfg.tol);
    (void)memcpy(buf + O_SHIFT, m->shift, 3);
    for (uint32_t i = 0; i < n; i++) {
        uint32_t word;
        (void)memcpy(&word, words + (size_t)4u * i, 4);
        put32(buf + O_WEIGHTS + (size_t)4u * i, word);
    }
    const uint32_t crc = plumb_weights_crc32(0, buf, total - 4u);
    put32(buf + total - 4u, crc);
    m->crc = crc;
    *len = total;
    return PLUMB_WEIGHTS_OK;
}

/* ---- validate, decode -------------------------------------------------- */

int plumb_weights_validate(const uint8_t *img, uint32_t len, plumb_weights_meta *meta)
{
    if (img == NULL) { return PLUMB_WEIGHTS_E_NULL; }
    if (len < 8u) { return PLUMB_WEIGHTS_E_SIZE; }
    if (get32(img + O_MAGIC) != PLUMB_WEIGHTS_MAGIC) { return PLUMB_WEIGHTS_E_MAGIC; }
    if (get16(img + O_FORMAT) != PLUMB_WEIGHTS_FORMAT ||
        get16(img + O_HEADER) != PLUMB_WEIGHTS_HEADER_BYTES) {
        return PLUMB_WEIGHTS_E_FORMAT;
    }
    if (len < PLUMB_WEIGHTS_HEADER_BYTES + 4u) { return PLUMB_WEIGHTS_E_SIZE; }
    /* the length the image claims, and the one its window implies, must both
     * be the length given: a truncated image, or one with bytes after it,
     * is refused before the CRC is even computed */
    const uint32_t total = get32(img + O_TOTAL), k = get32(img + O_WINDOW);
    if (total != len) { return PLUMB_WEIGHTS_E_SIZE; }
    const uint32_t crc = plumb_weights_crc32(0, img, len - 4u);
    if (crc != get32(img + len - 4u)) { return PLUMB_WEIGHTS_E_CRC; }
    if (plumb_weights_size(k) != len) { return PLUMB_WEIGHTS_E_FIELD; }
    if (img[O_PAD0] != 0u || (img[O_FLAGS] & ~1u) != 0u) { return PLUMB_WEIGHTS_E_FIELD; }
    for (unsigned i = O_PAD1; i < O_WEIGHTS; i++) {
        if (img[i] != 0u) { return PLUMB_WEIGHTS_E_FIELD; }
    }
    if (img[O_EQ] > 1u) { return PLUMB_WEIGHTS_E_FIELD; }
    plumb_weights_meta m;
    (void)memset(&m, 0, sizeof m);
    m.variant = img[O_VARIANT];
    m.trained = img[O_FLAGS] & 1u;
    m.version = get32(img + O_VERSION);
    m.updates = get32(img + O_UPDATES);
    m.cfg.window = k;
    m.cfg.hold = get32(img + O_HOLD);
    m.cfg.model.dt_s = get64(img + O_DT);
    m.cfg.model.omega_rad_s = get64(img + O_OMEGA);
    m.cfg.model.xi_per_s = get64(img + O_XI);
    m.cfg.model.equilibrium = img[O_EQ] ? PLUMB_EQ_UNSTABLE : PLUMB_EQ_STABLE;
    m.cfg.model.t0_s = get64(img + O_T0);
    m.lsb_rad = get64(img + O_LSB);
    m.cfg.sigma0 = get64(img + O_SIGMA0);
    m.cfg.mu = get64(img + O_MU);
    m.cfg.eps = get64(img + O_EPS);
    m.cfg.tol = get64(img + O_TOL);
    (void)memcpy(m.shift, img + O_SHIFT, 3);
    m.crc = crc;
    int r = check_meta(&m);
    if (r != (int)PLUMB_WEIGHTS_OK) { return r; }
    const unsigned b = clamp_bits(k);
    for (uint32_t i = 0; i < 3u * k; i++) {
        r = check_weight_word(m.variant, get32(img + O_WEIGHTS + (size_t)4u * i), b);
        if (r != (int)PLUMB_WEIGHTS_OK) { return r; }
    }
    if (meta != NULL) { *meta = m; }
    return PLUMB_WEIGHTS_OK;
}

/* the same IEEE bits (a design is the same only bit for bit: -0 != +0) */
static bool same_bits(double a, double b)
{
    uint64_t x, y;
    (void)memcpy(&x, &a, sizeof x);
    (void)memcpy(&y, &b, sizeof y);
    return x == y;
}

int plumb_weights_same_design(const plumb_weights_meta *a, const plumb_weights_meta *b)
{
    if (a == NULL || b == NULL) { return 0; }
    const plumb_model_config *x = &a->cfg.model, *y = &b->cfg.model;
    if (a->variant != b->variant || a->cfg.window != b->cfg.window ||
        x->equilibrium != y->equilibrium || !same_bits(x->dt_s, y->dt_s) ||
        !same_bits(x->omega_rad_s, y->omega_rad_s) || !same_bits(x->xi_per_s, y->xi_per_s)) {
        return 0;
    }
    if (a->variant == PLUMB_WEIGHTS_Q31 &&
        (!same_bits(a->lsb_rad, b->lsb_rad) || memcmp(a->shift, b->shift, sizeof a->shift) != 0)) {
        return 0;
    }
    return 1;
}

int plumb_weights_decode(const uint8_t *img, uint32_t len, const plumb_weights_meta *want,
                         plumb_weights_meta *meta, void *w, uint32_t n)
{
    if (img == NULL || w == NULL) { return PLUMB_WEIGHTS_E_NULL; }
    plumb_weights_meta m;
    const int r = plumb_weights_validate(img, len, &m);
    if (r != (int)PLUMB_WEIGHTS_OK) { return r; }
    if (want != NULL && !plumb_weights_same_design(&m, want)) { return PLUMB_WEIGHTS_E_DESIGN; }
    const uint32_t words = 3u * m.cfg.window;
    if (n < words) { return PLUMB_WEIGHTS_E_SIZE; }
    uint8_t *dst = (uint8_t *)w;
    for (uint32_t i = 0; i < words; i++) {
        const uint32_t word = get32(img + O_WEIGHTS + (size_t)4u * i);
        (void)memcpy(dst + (size_t)4u * i, &word, 4);
    }
    if (meta != NULL) { *meta = m; }
    return PLUMB_WEIGHTS_OK;
}
