/*
 * Two-slot configuration store (see store.h for the record format and the
 * power-cut argument).
 */
#include "store.h"

#include <stddef.h>
#include <string.h>

enum {
    S_IDLE = 0,
    S_ERASE,        /* start erasing the target slot */
    S_ERASE_WAIT,
    S_PROGRAM,      /* program body word idx (header, payload, crc) */
    S_PROGRAM_WAIT,
    S_VERIFY,       /* read the body back, STORE_READ_CHUNK bytes per call */
    S_COMMIT,       /* program the commit word */
    S_COMMIT_WAIT,
    S_COMMIT_VERIFY
};

#define CHUNK_WORDS (STORE_READ_CHUNK / 4u)

/* CRC-32, reflected polynomial 0xEDB88320, four bits per step. */
static const uint32_t crc_nibble[16] = {
    0x00000000u, 0x1DB71064u, 0x3B6E20C8u, 0x26D930ACu, 0x76DC4190u, 0x6B6B51F4u,
    0x4DB26158u, 0x5005713Cu, 0xEDB88320u, 0xF00F9344u, 0xD6D6A3E8u, 0xCB61B38Cu,
    0x9B64C2B0u, 0x86D3D2D4u, 0xA00AE278u, 0xBDBDF21Cu,
};

static uint32_t crc_raw(uint32_t c, const uint8_t *p, uint32_t len)
{
    for (uint32_t i = 0; i < len; i++) {
        c ^= p[i];
        c = (c >> 4) ^ crc_nibble[c & 15u];
        c = (c >> 4) ^ crc_nibble[c & 15u];
    }
    return c;
}

uint32_t store_crc32(uint32_t crc, const void *data, uint32_t len)
{
    return ~crc_raw(~crc, (const uint8_t *)data, len);
}

static uint32_t payload_words(uint32_t len) { return (len + 3u) / 4u; }

uint32_t store_record_words(uint32_t len)
{
    return STORE_HEADER_WORDS + payload_words(len) + STORE_TRAILER_WORDS;
}

/* a is newer than b (serial number arithmetic, RFC 1982 style) */
static int seq_newer(uint32_t a, uint32_t b) { return (int32_t)(a - b) > 0; }

static void put_le32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
    p[2] = (uint8_t)(v >> 16);
    p[3] = (uint8_t)(v >> 24);
}

static uint32_t get_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) |
           ((uint32_t)p[3] << 24);
}

/* ---- validation (store_open, store_load) ------------------------------ */

typedef struct {
    uint32_t seq, len;
} slot_info;

/* 1 when slot `k` holds a valid record (then *info), 0 when not, -1 when
 * the device refused a read. Reads at most one slot, in chunks. */
static int slot_check(const store *s, unsigned k, slot_info *info)
{
    const store_config *c = &s->cfg;
    const uint32_t base = c->slot_addr[k];
    uint8_t hdr[STORE_HEADER_WORDS * 4u];
    if (c->ops->read(c->dev, base, hdr, sizeof hdr) != 0) return -1;
    const uint32_t magic = get_le32(hdr), version = get_le32(hdr + 4), seq = get_le32(hdr + 8),
                   len = get_le32(hdr + 12);
    if (magic != STORE_MAGIC || version != c->version || len > c->max_payload) return 0;
    const uint32_t pw = payload_words(len);
    if (store_record_words(len) * 4u > c->slot_size) return 0;
    uint32_t crc = crc_raw(0xFFFFFFFFu, hdr, sizeof hdr);
    uint8_t chunk[STORE_READ_CHUNK];
    for (uint32_t off = 0; off < pw * 4u; off += STORE_READ_CHUNK) {
        const uint32_t n = pw * 4u - off < STORE_READ_CHUNK ? pw * 4u - off : STORE_READ_CHUNK;
        if (c->ops->read(c->dev, base + 16u + off, chunk, n) != 0) return -1;
        crc = crc_raw(crc, chunk, n);
    }
    uint8_t tail[8];
    if (c->ops->read(c->dev, base + 16u + pw * 4u, tail, sizeof tail) != 0) return -1;
    if (~crc != get_le32(tail) || get_le32(tail + 4) != STORE_COMMIT) return 0;
    info->seq = seq;
    info->len = len;
    return 1;
}

/* Find the newest valid record: 0, or -1 (a read was refused). */
static int scan(store *s)
{
    slot_info in[2];
    int ok[2];
    for (unsigned k = 0; k < 2u; k++) {
        ok[k] = slot_check(s, k, &in[k]);
        if (ok[k] < 0) return -1;
    }
    s->newest = -1;
    if (ok[0] && ok[1]) s->newest = seq_newer(in[1].seq, in[0].seq) ? 1 : 0;
    else if (ok[0]) s->newest = 0;
    else if (ok[1]) s->newest = 1;
    if (s->newest >= 0) {
        s->newest_seq = in[s->newest].seq;
        s->newest_len = in[s->newest].len;
    }
    return 0;
}

int store_open(store *s, const store_config *cfg)
{
    memset(s, 0, sizeof *s);
    s->newest = -1;
    if (cfg == NULL || cfg->ops == NULL || cfg->buf == NULL || cfg->ops_per_poll < 2u ||
        cfg->max_busy_polls == 0u || cfg->slot_addr[0] == cfg->slot_addr[1] ||
        store_record_words(cfg->max_payload) * 4u > cfg->slot_size) {
        s->last_error = STORE_E_CONFIG;
        return -1;
    }
    s->cfg = *cfg;
    if (scan(s) != 0) s->last_error = STORE_E_READ; /* open still succeeds: nothing loaded */
    return 0;
}

/* 0 when a save or a load may start; else -1 with the reason set. */
static int refuse_unless_idle(store *s)
{
    if (s->cfg.ops == NULL) {
        s->last_error = STORE_E_CONFIG;
        return -1;
    }
    if (s->state != S_IDLE) {
        s->last_error = STORE_E_BUSY;
        return -1;
    }
    return 0;
}

/* ---- save ------------------------------------------------------------ */

int store_save_start(store *s, const void *data, uint32_t len)
{
    if (refuse_unless_idle(s) != 0) return -1;
    if (len > s->cfg.max_payload) {
        s->last_error = STORE_E_TOO_LARGE;
        return -1;
    }
    const uint32_t pw = payload_words(len);
    /* the payload may already be in the copy buffer (encoded there in place) */
    if (len > 0u && (const void *)s->cfg.buf != data) memcpy(s->cfg.buf, data, len);
    for (uint32_t i = len; i < pw * 4u; i++) ((uint8_t *)s->cfg.buf)[i] = 0u; /* zero padding */
    s->len = len;
    s->seq = s->newest >= 0 ? s->newest_seq + 1u : 1u;
    s->target = s->newest == 0 ? 1u : 0u; /* never the slot holding the newest record */
    uint8_t hdr[16];
    put_le32(hdr, STORE_MAGIC);
    put_le32(hdr + 4, s->cfg.version);
    put_le32(hdr + 8, s->seq);
    put_le32(hdr + 12, len);
    s->crc = ~crc_raw(crc_raw(0xFFFFFFFFu, hdr, sizeof hdr), (const uint8_t *)s->cfg.buf, pw * 4u);
    s->body_words = STORE_HEADER_WORDS + pw + 1u;
    s->idx = 0;
    s->busy_polls = 0;
    s->last_error = STORE_E_NONE;
    s->last_flags = 0;
    s->state = S_ERASE;
    return 0;
}

/* word `i` of the record body being written (header, payload, crc) */
static uint32_t body_word(const store *s, uint32_t i)
{
    switch (i) {
    case 0: return STORE_MAGIC;
    case 1: return s->cfg.version;
    case 2: return s->seq;
    case 3: return s->len;
    default: break;
    }
    if (i == s->body_words - 1u) return s->crc;
    uint32_t w;
    memcpy(&w, &s->cfg.buf[i - STORE_HEADER_WORDS], 4); /* host and target are little-endian */
    return w;
}

static store_result fail(store *s, uint8_t err, uint32_t flags)
{
    s->last_error = err;
    s->last_flags = flags;
    s->saves_failed++;
    s->state = S_IDLE;
    return STORE_ERROR;
}

int store_busy(const store *s) { return s->state != S_IDLE; }

/* The state after a completed wait. */
static void wait_done(store *s)
{
    s->busy_polls = 0;
    switch (s->state) {
    case S_ERASE_WAIT: s->state = S_PROGRAM; s->idx = 0; break;
    case S_PROGRAM_WAIT:
        s->idx++;
        if (s->idx == s->body_words) {
            s->state = S_VERIFY;
            s->idx = 0;
        } else {
            s->state = S_PROGRAM;
        }
        break;
    default: s->state = S_COMMIT_VERIFY; break; /* S_COMMIT_WAIT */
    }
}

store_result store_poll(store *s)
{
    const store_config *c = &s->cfg;
    if (s->state == S_IDLE) return STORE_OK;
    const uint32_t base = c->slot_addr[s->target];
    for (uint32_t ops = 0; ops < c->ops_per_poll; ops++) {
        switch (s->state) {
        case S_ERASE:
            s->erases++;
            if (c->ops->erase_start(c->dev, base) != 0)
                return fail(s, STORE_E_DEVICE, c->ops->status(c->dev));
            s->state = S_ERASE_WAIT;
            break;
        case S_PROGRAM:
        case S_COMMIT: {
            const int commit = s->state == S_COMMIT;
            const uint32_t addr = base + 4u * (commit ? s->body_words : s->idx);
            if (c->ops->program_start(c->dev, addr, commit ? STORE_COMMIT : body_word(s, s->idx)) != 0)
                return fail(s, STORE_E_DEVICE, c->ops->status(c->dev));
            s->state = commit ? S_COMMIT_WAIT : S_PROGRAM_WAIT;
            break;
        }
        case S_ERASE_WAIT:
        case S_PROGRAM_WAIT:
        case S_COMMIT_WAIT: {
            const uint32_t st = c->ops->status(c->dev);
            if (st & STORE_DEV_ERRORS) return fail(s, STORE_E_DEVICE, st);
            if (st & (STORE_DEV_BSY | STORE_DEV_OFF)) {
                if (++s->busy_polls >= c->max_busy_polls) return fail(s, STORE_E_TIMEOUT, st);
                return STORE_PENDING; /* nothing more to do in this pass */
            }
            wait_done(s);
            break;
        }
        case S_VERIFY: {
            uint32_t got[CHUNK_WORDS];
            const uint32_t left = s->body_words - s->idx;
            const uint32_t n = left < CHUNK_WORDS ? left : CHUNK_WORDS;
            if (c->ops->read(c->dev, base + 4u * s->idx, got, 4u * n) != 0)
                return fail(s, STORE_E_READ, 0);
            for (uint32_t i = 0; i < n; i++)
                if (got[i] != body_word(s, s->idx + i)) return fail(s, STORE_E_VERIFY, 0);
            s->idx += n;
            if (s->idx == s->body_words) s->state = S_COMMIT;
            break;
        }
        default: { /* S_COMMIT_VERIFY */
            uint32_t w;
            if (c->ops->read(c->dev, base + 4u * s->body_words, &w, 4u) != 0)
                return fail(s, STORE_E_READ, 0);
            if (w != STORE_COMMIT) return fail(s, STORE_E_VERIFY, 0);
            s->newest = (int8_t)s->target;
            s->newest_seq = s->seq;
            s->newest_len = s->len;
            s->saves_ok++;
            s->state = S_IDLE;
            return STORE_OK;
        }
        }
    }
    return STORE_PENDING;
}

/* ---- load ------------------------------------------------------------ */

int32_t store_load(store *s, void *buf, uint32_t cap)
{
    if (refuse_unless_idle(s) != 0) return -1;
    if (scan(s) != 0) {
        s->last_error = STORE_E_READ;
        return -1;
    }
    if (s->newest < 0) {
        s->last_error = STORE_E_EMPTY;
        return -1;
    }
    if (s->newest_len > cap) {
        s->last_error = STORE_E_TOO_LARGE;
        return -1;
    }
    const store_config *c = &s->cfg;
    const uint32_t base = c->slot_addr[s->newest];
    if (s->newest_len > 0u && c->ops->read(c->dev, base + 16u, buf, s->newest_len) != 0) {
        s->last_error = STORE_E_READ;
        return -1;
    }
    /* the bytes handed out are the CRC-checked ones: check them again */
    uint8_t hdr[16];
    put_le32(hdr, STORE_MAGIC);
    put_le32(hdr + 4, c->version);
    put_le32(hdr + 8, s->newest_seq);
    put_le32(hdr + 12, s->newest_len);
    uint32_t crc = crc_raw(crc_raw(0xFFFFFFFFu, hdr, sizeof hdr), (const uint8_t *)buf, s->newest_len);
    const uint8_t pad[3] = {0, 0, 0};
    crc = ~crc_raw(crc, pad, 4u * payload_words(s->newest_len) - s->newest_len);
    uint8_t tail[4];
    if (c->ops->read(c->dev, base + 16u + 4u * payload_words(s->newest_len), tail, 4u) != 0 ||
        get_le32(tail) != crc) {
        s->last_error = STORE_E_VERIFY;
        return -1;
    }
    s->last_error = STORE_E_NONE;
    return (int32_t)s->newest_len;
}
