/*
 * fuzz_config: the stored configuration and the stored weights image, as
 * the node reads them back: plumb_node_stored_params (the boot) and
 * LOAD_CONFIG (firmware/src/node.c) through hal_config_load
 * (hal/linux/hal_misc_linux.c), and the weights image
 * (firmware/src/weights.c: plumb_weights_validate / _decode / _encode) at
 * boot (plumb_node_init) and by LOAD_WEIGHTS, through hal_weights_load.
 *
 * Feeds: a flags byte, a configuration file (length, bytes) and a weights
 * image (the rest). Each can be taken as it is, or sealed first the way a
 * writer would (the configuration's magic, count and FNV-1a checksum; the
 * image's magic, format, header size, total length and CRC-32), so that
 * the fuzzer reaches the field checks behind the seal, or sealed and then
 * damaged (one byte changed, or another format version / count / magic).
 *
 * Properties:
 *  - a configuration is accepted exactly when the file is the record's
 *    size (176 bytes: magic "PLMB", count 20, 20 binary64, FNV-1a) with the
 *    right magic, count (the format version: 1.2 had 16) and checksum;
 *    then the parameters are the file's, bit for bit; refused, the
 *    caller's parameters are untouched; a damaged record is never accepted;
 *  - LOAD_CONFIG answers STORAGE_ERROR exactly when nothing good is
 *    stored, OK only for parameters that validate as a whole (and they are
 *    then in force), and a refusal leaves configuration and estimator state
 *    byte-identical; the boot (plumb_node_init from the stored set, as
 *    firmware/board/main.c does) accepts only parameters that validate;
 *  - a weights image is accepted only when an independent check agrees
 *    (length, magic, format 1, header 112, total, CRC-32, window, variant)
 *    and it then re-encodes to the same bytes; refused, nothing is
 *    written; a damaged or wrong-version image is never accepted; decoding
 *    against a design accepts only that design and copies the weights
 *    exactly;
 *  - LOAD_WEIGHTS and the boot load agree with plumb_weights_validate: OK
 *    only for a valid image of the running design (the app then holds
 *    exactly its weights, the node its version and CRC), STORAGE_ERROR for
 *    a damaged one, REJECTED for another design, and a refusal changes
 *    nothing.
 */
#include "fuzz_node_common.h"

/* The saved configuration record (node.c's saved_config): its on-disk layout. */
#define CFG_MAGIC 0x424d4c50u
#define CFG_BYTES (8u * PLUMB_P_COUNT + 16u) /* 4 magic, 4 count, 8 per parameter, 4 checksum, 4 padding */
#define CFG_SUM_AT (8u + 8u * PLUMB_P_COUNT)

static uint32_t fnv1a(const uint8_t *b, size_t n)
{
    uint32_t h = 2166136261u;
    for (size_t i = 0; i < n; i++) h = (h ^ b[i]) * 16777619u;
    return h;
}

static uint32_t rd32(const uint8_t *p)
{
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}

static void wr32(uint8_t *p, uint32_t v)
{
    for (int i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}

static int cfg_good(const uint8_t *b, size_t n)
{
    return n == CFG_BYTES && rd32(b) == CFG_MAGIC && rd32(b + 4) == PLUMB_P_COUNT &&
           rd32(b + CFG_SUM_AT) == fnv1a(b, CFG_SUM_AT);
}

/* CRC-32 (IEEE, reflected, bit by bit: independent of weights.c's table) */
static uint32_t crc32_bits(const uint8_t *p, size_t n)
{
    uint32_t c = 0xFFFFFFFFu;
    for (size_t i = 0; i < n; i++) {
        c ^= p[i];
        for (int k = 0; k < 8; k++) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
    }
    return ~c;
}

static void seal_image(uint8_t *b, size_t n, int all)
{
    if (n < 4) return;
    if (all && n >= 20) {
        wr32(b, PLUMB_WEIGHTS_MAGIC);
        b[4] = 1, b[5] = 0, b[6] = PLUMB_WEIGHTS_HEADER_BYTES, b[7] = 0;
        wr32(b + 8, (uint32_t)n);
        if (n >= PLUMB_WEIGHTS_HEADER_BYTES + 4u && (n - PLUMB_WEIGHTS_HEADER_BYTES - 4u) % 12u == 0)
            wr32(b + 16, (uint32_t)((n - PLUMB_WEIGHTS_HEADER_BYTES - 4u) / 12u));
    }
    wr32(b + n - 4, crc32_bits(b, n - 4));
}

static uint8_t img[PLUMB_WEIGHTS_MAX_BYTES + 64];
static uint8_t img2[PLUMB_WEIGHTS_MAX_BYTES + 64];
static uint32_t wbuf[3u * PLUMB_MAX_WINDOW + 8], wbuf0[3u * PLUMB_MAX_WINDOW + 8];
static snapshot s0, s1;

/* the running ADALINE's design as an image header states it */
static int running_design(plumb_weights_meta *want)
{
    static plumb_app_weights w;
    if (plumb_app_weights_get(&app, &w) != 0) return -1;
    memset(want, 0, sizeof *want);
    want->variant = (uint8_t)w.id;
    want->cfg = w.cfg;
    want->lsb_rad = w.lsb_rad;
    memcpy(want->shift, w.shift, sizeof want->shift);
    return 0;
}

/* The app's weights are exactly the image's. */
static void holds_image_weights(const plumb_weights_meta *m)
{
    static plumb_app_weights w;
    FUZZ_CHECK(plumb_app_weights_get(&app, &w) == 0);
    FUZZ_CHECK(w.cfg.window == m->cfg.window);
    FUZZ_CHECK(memcmp(&w.w, img + PLUMB_WEIGHTS_HEADER_BYTES, 12u * m->cfg.window) == 0,
               "the app does not hold the image's weights");
}

static void weights_checks(size_t n, int damaged, int g)
{
    /* validate: an independent check, re-encoding, nothing written on refusal */
    plumb_weights_meta m, keep;
    memset(&m, 0x5A, sizeof m);
    keep = m;
    const int r = plumb_weights_validate(img, (uint32_t)n, &m);
    FUZZ_CHECK(r <= 0 && r >= PLUMB_WEIGHTS_E_DESIGN, "result %d", r);
    if (r != PLUMB_WEIGHTS_OK) {
        FUZZ_CHECK(memcmp(&m, &keep, sizeof m) == 0, "a refusal wrote the meta");
    } else {
        FUZZ_CHECK(!damaged, "a damaged or wrong-version image accepted");
        FUZZ_CHECK(n >= PLUMB_WEIGHTS_HEADER_BYTES + 4u && rd32(img) == PLUMB_WEIGHTS_MAGIC);
        FUZZ_CHECK(img[4] == 1 && img[5] == 0 && img[6] == PLUMB_WEIGHTS_HEADER_BYTES && img[7] == 0);
        FUZZ_CHECK(rd32(img + 8) == n && rd32(img + n - 4) == crc32_bits(img, n - 4) &&
                   m.crc == rd32(img + n - 4));
        const uint32_t k = rd32(img + 16);
        FUZZ_CHECK(k >= 1 && k <= PLUMB_MAX_WINDOW && n == PLUMB_WEIGHTS_BYTES(k) && m.cfg.window == k);
        FUZZ_CHECK(m.variant == PLUMB_WEIGHTS_F32 || m.variant == PLUMB_WEIGHTS_Q31);
        FUZZ_CHECK(m.version == rd32(img + 20));
        /* encode(validate(image)) is the image */
        plumb_weights_meta e = m;
        uint32_t len = 0;
        memcpy(wbuf, img + PLUMB_WEIGHTS_HEADER_BYTES, 12u * k);
        FUZZ_CHECK(plumb_weights_encode(&e, wbuf, img2, sizeof img2, &len) == PLUMB_WEIGHTS_OK);
        FUZZ_CHECK(len == n && memcmp(img2, img, n) == 0 && e.crc == m.crc,
                   "an accepted image does not re-encode to itself");
        /* decode against its own design, and against another one */
        plumb_weights_meta got;
        memset(wbuf, 0xA5, sizeof wbuf);
        FUZZ_CHECK(plumb_weights_decode(img, (uint32_t)n, &m, &got, wbuf, 3u * k) == PLUMB_WEIGHTS_OK);
        FUZZ_CHECK(memcmp(wbuf, img + PLUMB_WEIGHTS_HEADER_BYTES, 12u * k) == 0);
        plumb_weights_meta other = m;
        other.cfg.model.omega_rad_s = nextafter(other.cfg.model.omega_rad_s, INFINITY);
        memset(wbuf, 0xA5, sizeof wbuf);
        memcpy(wbuf0, wbuf, sizeof wbuf);
        FUZZ_CHECK(plumb_weights_decode(img, (uint32_t)n, &other, &got, wbuf, 3u * k) ==
                   PLUMB_WEIGHTS_E_DESIGN);
        FUZZ_CHECK(memcmp(wbuf, wbuf0, sizeof wbuf) == 0, "a refused decode wrote weights");
        FUZZ_CHECK(plumb_weights_decode(img, (uint32_t)n, NULL, NULL, wbuf, 3u * k - 1u) ==
                   PLUMB_WEIGHTS_E_SIZE);
    }

    /* the node: LOAD_WEIGHTS on a running ADALINE, and the boot load */
    if (!(g == G_ADALINE || g == G_ADALINE_Q31)) return;
    fuzz_write_file(weights_file, img, n);
    plumb_weights_meta want;
    FUZZ_CHECK(running_design(&want) == 0);
    const int same = r == PLUMB_WEIGHTS_OK && plumb_weights_same_design(&m, &want);
    snap_take(&s0);
    uint32_t now = 0;
    const struct plumb_can_response_t lr = command_now(7, PLUMB_OP_LOAD_WEIGHTS, 0, 0.0f, &now);
    snap_take(&s1);
    if (lr.result == PLUMB_RESULT_OK) {
        FUZZ_CHECK(same, "LOAD_WEIGHTS accepted %s", r == PLUMB_WEIGHTS_OK ? "another design" : "a bad image");
        FUZZ_CHECK(lr.value == (float)m.version && node.weights.version == m.version &&
                   node.weights.crc == m.crc && node.weights.state == PLUMB_WSTATE_LOADED);
        holds_image_weights(&m);
    } else {
        FUZZ_CHECK(lr.result == (r == PLUMB_WEIGHTS_OK && n > 0 ? PLUMB_RESULT_REJECTED : PLUMB_RESULT_STORAGE_ERROR),
                   "LOAD_WEIGHTS %u for validate %d", lr.result, r);
        const char *d = snap_diff(&s0, &s1, 0);
        FUZZ_CHECK_GATED("PLUMB_FUZZ_NODE_REFUSAL", 1, d[0] == '\0', "LOAD_WEIGHTS refused, %s changed", d);
    }
    /* the boot: a fresh node of this configuration with the image stored */
    restore(g, 1, 0);
    fuzz_write_file(weights_file, img, n);
    FUZZ_CHECK(plumb_node_init(&node, &app, &goldens[g].p, DT_S, NODE_ID) == PLUMB_OK);
    const plumb_node_weights *w = &node.weights;
    if (getenv("PLUMB_FUZZ_VERBOSE") != NULL)
        fprintf(stderr, "weights: %zu bytes, validate %d, same design %d, LOAD_WEIGHTS %u, boot %d\n",
                n, r, same, lr.result, (int)w->boot_result);
    if (same) {
        FUZZ_CHECK(w->boot_result == PLUMB_WEIGHTS_OK && w->state == PLUMB_WSTATE_LOADED &&
                   w->version == m.version && w->crc == m.crc, "boot: %d", (int)w->boot_result);
        holds_image_weights(&m);
    } else if (n == 0) { /* an empty file: nothing stored */
        FUZZ_CHECK(w->boot_result == PLUMB_NODE_BOOT_NONE && w->state == PLUMB_WSTATE_NONE);
    } else if (r == PLUMB_WEIGHTS_OK) {
        FUZZ_CHECK(w->boot_result == PLUMB_WEIGHTS_E_DESIGN && w->state == PLUMB_WSTATE_MISMATCH);
    } else {
        FUZZ_CHECK(w->boot_result == r && w->state == PLUMB_WSTATE_CORRUPT, "boot %d, validate %d",
                   (int)w->boot_result, r);
        /* the estimator is the one the configuration alone gives (the golden copy) */
        const ptrdiff_t ai = atomic_load(&app.active) - app.slot;
        const ptrdiff_t gi = atomic_load(&goldens[g].app.active) - app.slot; /* points into app */
        FUZZ_CHECK(ai == gi && memcmp(&app.slot[ai], &goldens[g].app.slot[gi], sizeof app.slot[0]) == 0,
                   "a refused image changed the estimator");
    }
    cap_n = 0;
}

static void config_checks(const uint8_t *b, size_t n, int damaged, int g, int boot)
{
    fuzz_write_file(config_file, b, n);
    const int good = cfg_good(b, n);
    if (damaged) FUZZ_CHECK(!good);
    plumb_params p, keep;
    memset(&p, 0x77, sizeof p);
    keep = p;
    const int rc = plumb_node_stored_params(&p);
    FUZZ_CHECK(rc == 0 || rc == -1);
    FUZZ_CHECK((rc == 0) == good, "stored_params %d for a record that is %s", rc,
               good ? "good" : "bad");
    if (rc == 0) {
        /* the file's, but a pre-1.6 set's retune with the unstable
         * equilibrium (where it did nothing) loads as off (node.c) */
        double want[PLUMB_P_COUNT];
        memcpy(want, b + 8, sizeof want);
        if (want[PLUMB_P_EQUILIBRIUM] == 1.0) want[PLUMB_P_RETUNE] = 0.0;
        FUZZ_CHECK(memcmp(p.v, want, sizeof p.v) == 0, "parameters not the file's");
    }
    else FUZZ_CHECK(memcmp(&p, &keep, sizeof p) == 0, "a refusal wrote the parameters");
    const int valid = rc == 0 && plumb_params_validate(&p, DT_S) == PLUMB_OK;

    /* LOAD_CONFIG on the running node */
    snap_take(&s0);
    uint32_t now = 0;
    const struct plumb_can_response_t r = command_now(9, PLUMB_OP_LOAD_CONFIG, 0, 0.0f, &now);
    snap_take(&s1);
    FUZZ_CHECK((r.result == PLUMB_RESULT_STORAGE_ERROR) == (rc != 0), "LOAD_CONFIG %u, stored %d",
               r.result, rc);
    if (r.result == PLUMB_RESULT_OK) {
        FUZZ_CHECK(valid, "LOAD_CONFIG accepted parameters that do not validate");
        FUZZ_CHECK(memcmp(node.params.v, p.v, sizeof p.v) == 0, "LOAD_CONFIG OK, other parameters");
    } else {
        FUZZ_CHECK(r.result == PLUMB_RESULT_STORAGE_ERROR || r.result == PLUMB_RESULT_REJECTED,
                   "LOAD_CONFIG %u", r.result);
        const char *d = snap_diff(&s0, &s1, 2);
        FUZZ_CHECK_GATED("PLUMB_FUZZ_NODE_REFUSAL", 1, d[0] == '\0', "LOAD_CONFIG refused, %s changed", d);
    }
    known_good(&now);
    if (getenv("PLUMB_FUZZ_VERBOSE") != NULL)
        fprintf(stderr, "config: %zu bytes, stored %d, valid %d, LOAD_CONFIG %u\n", n, rc, valid,
                r.result);

    /* the boot: the stored set, else the defaults (firmware/board/main.c) */
    if (boot && rc == 0) {
        restore(g, 1, 0);
        fuzz_write_file(config_file, b, n);
        plumb_params bp;
        plumb_params_default(&bp);
        FUZZ_CHECK(plumb_node_stored_params(&bp) == 0);
        const plumb_status st = plumb_node_init(&node, &app, &bp, DT_S, NODE_ID);
        if (st == PLUMB_OK) {
            FUZZ_CHECK(valid, "the boot took parameters that do not validate");
            FUZZ_CHECK(memcmp(node.params.v, p.v, sizeof p.v) == 0);
            known_good(&now);
        }
    }
    cap_n = 0;
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    setup_once();
    fuzz_in in = {.p = data, .n = size};
    const uint8_t flags = fuzz_u8(&in), flags2 = fuzz_u8(&in);
    /* the configuration: flags bits 0..2 how it is sealed / damaged */
    static uint8_t cfg[512];
    size_t cn = fuzz_u8(&in) % 2u ? CFG_BYTES : fuzz_u8(&in);
    fuzz_bytes(&in, cfg, cn);
    const unsigned cmode = flags & 7u;
    int cdamaged = 0;
    if (cmode >= 1u && cn == CFG_BYTES) { /* sealed as the node writes it */
        wr32(cfg, CFG_MAGIC);
        wr32(cfg + 4, PLUMB_P_COUNT);
        memset(cfg + CFG_SUM_AT + 4, 0, CFG_BYTES - CFG_SUM_AT - 4);
        if (cmode == 2u) memcpy(cfg + 8, stored_config + 8, 8u * PLUMB_P_COUNT); /* a real set */
        { /* the node number stays NODE_ID (its change: test_node.c, the VM stage) */
            const double keep = (double)NODE_ID;
            memcpy(cfg + 8u + 8u * PLUMB_P_NODE, &keep, sizeof keep);
        }
        if (cmode == 5u) wr32(cfg + 4, 16u + flags2 % 8u == PLUMB_P_COUNT ? 16u : 16u + flags2 % 8u);
        if (cmode == 6u) cfg[flags2 % 4u] ^= (uint8_t)(1u + (flags2 >> 2)); /* another magic */
        wr32(cfg + CFG_SUM_AT, fnv1a(cfg, CFG_SUM_AT));
        if (cmode == 3u || cmode == 4u) { /* damaged after the seal */
            const unsigned at = cmode == 4u ? CFG_SUM_AT + flags2 % 4u : (unsigned)flags2 % CFG_SUM_AT;
            const uint8_t x = fuzz_u8(&in);
            cfg[at] ^= (uint8_t)(x ? x : 1u); /* cmode 4: the checksum itself */
        }
        cdamaged = cmode >= 3u && cmode <= 6u;
    }
    /* the weights image: flags bits 3..5 */
    size_t wn = in.n - in.at;
    if (wn > sizeof img) wn = sizeof img;
    fuzz_bytes(&in, img, wn);
    const unsigned wmode = (flags >> 3) & 7u;
    int wdamaged = 0;
    if (wmode >= 1u && wn >= 8u) {
        seal_image(img, wn, wmode >= 2u);
        if (wmode == 3u) { /* one byte changed after the seal */
            const size_t at = (size_t)((flags2 * 2654435761u) % wn);
            img[at] ^= (uint8_t)(1u + (flags2 & 0x7Fu));
            wdamaged = 1;
        } else if (wmode == 4u || wmode == 5u) { /* another format version or header size */
            if (wmode == 4u) img[4] = (uint8_t)(img[4] + 1u + flags2 % 250u);
            else img[6] = (uint8_t)(img[6] + 1u + flags2 % 250u);
            seal_image(img, wn, 0);
            wdamaged = 1;
        }
    }
    const int g = (flags >> 6) & 1u ? G_ADALINE_Q31 : G_ADALINE;
    const int node_g = (flags2 & 0x80u) ? G_LSQ : g;

    restore(node_g, 1, (flags2 & 0x40u) != 0u);
    config_checks(cfg, cn, cdamaged, node_g, (flags & 0x80u) != 0u);
    restore(g, 1, 0);
    weights_checks(wn, wdamaged, g);
    return 0;
}
