/*
 * fuzz_slcan: the SLCAN link of the board (hal/drivers/slcan.c: the codec,
 * the command parser, the RX line assembly, TX admission by bandwidth).
 *
 * Feeds: a frame and a line for the codec, a link configuration (baud,
 * bulk and paced identifier ranges), then a sequence of operations: bytes
 * into the RX ring as the UART interrupt stores them (any bytes: lines,
 * commands, frames, garbage, overlong lines), UART overruns, main-loop
 * polls at an advancing clock (wrapping), frames sent to the host, the TX
 * interrupt taking bytes, frames taken by the node, traffic changes.
 *
 * Properties:
 *  - codec: any frame (id 0..7FF, DLC 0..8) encodes to "tIIIL<data>\r" and
 *    parses back to itself; any line slcan_parse_frame accepts is exactly
 *    what slcan_encode makes of the frame (upper-case hex), and the parser
 *    accepts exactly the lines the format in slcan.h describes (an
 *    independent parser);
 *  - the link against a model written from slcan.h: the bytes the TX
 *    interrupt takes are exactly the replies the model expects for the
 *    bytes each poll consumed ("\r", "V0101\r", "vPLMB\r", "NPLMB\r",
 *    "F00\r" / "F08\r" after lost input, "z\r" for a frame, BEL for a bad or
 *    overlong line, nothing for an empty one) and the frames sent while
 *    open, in order; the frames the node receives are those of the "t"
 *    lines, in order; sending while closed is SLCAN_CLOSED;
 *  - at most one paced line per poll; the credit never goes below minus
 *    one reply; the bytes queued never exceed the bucket plus what the
 *    line carries in the elapsed time (plus one reply);
 *  - the counters add up (link_dropped = budget + ring drops, rx_overruns =
 *    ring full + ORE, rx_bytes, rx_frames, replies, frames_sent, tx_bytes).
 */
#include <ctype.h>

#include "fuzz_common.h"
#include "slcan.h"

/* ---- an independent reading of slcan.h's frame format ------------------- */

static int hexv(char c)
{
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    return -1;
}

/* "tIIIL" + 2 L hex digits, L <= 8, id <= 0x7FF */
static int model_parse(const char *s, uint32_t n, hal_can_frame *f)
{
    if (n < 5 || s[0] != 't') return -1;
    for (uint32_t i = 1; i < n; i++)
        if (hexv(s[i]) < 0) return -1;
    const uint32_t id = (uint32_t)(hexv(s[1]) * 256 + hexv(s[2]) * 16 + hexv(s[3]));
    const int dlc = hexv(s[4]);
    if (id > 0x7FFu || dlc > 8 || n != 5u + 2u * (uint32_t)dlc) return -1;
    memset(f, 0, sizeof *f);
    f->id = id;
    f->dlc = (uint8_t)dlc;
    for (int i = 0; i < dlc; i++) f->data[i] = (uint8_t)(hexv(s[5 + 2 * i]) * 16 + hexv(s[6 + 2 * i]));
    return 0;
}

static int same_frame(const hal_can_frame *a, const hal_can_frame *b)
{
    return a->id == b->id && a->dlc == b->dlc && memcmp(a->data, b->data, a->dlc) == 0;
}

static void codec(fuzz_in *in)
{
    /* a frame: encode, parse back */
    hal_can_frame f = {.id = fuzz_u16(in) & 0x7FFu, .dlc = (uint8_t)(fuzz_u8(in) % 9u)};
    fuzz_bytes(in, f.data, 8);
    for (unsigned i = f.dlc; i < 8u; i++) f.data[i] = 0;
    char out[SLCAN_FRAME_MAX + 8];
    memset(out, '#', sizeof out);
    const uint32_t n = slcan_encode(&f, out);
    FUZZ_CHECK(n == 6u + 2u * f.dlc && n <= SLCAN_FRAME_MAX, "encoded length %u", n);
    FUZZ_CHECK(out[0] == 't' && out[n - 1] == '\r' && out[n] == '#');
    for (uint32_t i = 1; i + 1 < n; i++)
        FUZZ_CHECK(isdigit((unsigned char)out[i]) || (out[i] >= 'A' && out[i] <= 'F'));
    hal_can_frame g, h;
    FUZZ_CHECK(slcan_parse_frame(out, n - 1, &g) == 0, "its own encoding refused");
    FUZZ_CHECK(same_frame(&f, &g), "round trip changed the frame");
    FUZZ_CHECK(memcmp(g.data + g.dlc, "\0\0\0\0\0\0\0\0", 8u - g.dlc) == 0);
    /* a DLC above 8 goes out as 8 */
    hal_can_frame big = f;
    big.dlc = (uint8_t)(9u + fuzz_u8(in) % 247u);
    FUZZ_CHECK(slcan_encode(&big, out) == 22u && out[4] == '8');

    /* a line: accepted exactly as the format says, and then it is the encoding */
    char s[SLCAN_LINE_MAX + 1];
    const uint32_t len = fuzz_u8(in) % (SLCAN_LINE_MAX + 1u);
    for (uint32_t i = 0; i < len; i++) s[i] = (char)fuzz_u8(in);
    if (len > 0 && (fuzz_u8(in) & 1u)) s[0] = 't';
    const int got = slcan_parse_frame(s, len, &g), want = model_parse(s, len, &h);
    FUZZ_CHECK((got == 0) == (want == 0), "parser %d, format %d", got, want);
    if (got == 0) {
        FUZZ_CHECK(same_frame(&g, &h));
        const uint32_t m = slcan_encode(&g, out);
        FUZZ_CHECK(m == len + 1u);
        for (uint32_t i = 1; i < len; i++)
            FUZZ_CHECK(out[i] == (char)toupper((unsigned char)s[i]), "byte %u", i);
    }
}

/* ---- the link against a model ------------------------------------------- */

#define OUT_MAX (1u << 20)

typedef struct {
    /* line assembly */
    char line[SLCAN_LINE_MAX];
    uint32_t len;
    int overflow, open;
    uint32_t lost; /* ring full + ORE, as the F command reports */
    /* expected TX stream, and how much of it the TX interrupt took */
    uint8_t *out;
    size_t out_len, out_taken;
    /* expected frames for the node */
    hal_can_frame rxq[4096];
    uint32_t rxq_head, rxq_tail;
    uint32_t replies, frames, sent, malformed, paced_in_poll;
    uint64_t queued_bytes;
} model;

static void expect(model *m, const char *s, size_t n)
{
    FUZZ_CHECK(m->out_len + n <= OUT_MAX);
    memcpy(m->out + m->out_len, s, n);
    m->out_len += n;
}

static void reply(model *m, const char *s)
{
    expect(m, s, strlen(s));
    m->replies++;
}

static int is_hex_str(const char *s, uint32_t n)
{
    for (uint32_t i = 0; i < n; i++)
        if (hexv(s[i]) < 0) return 0;
    return 1;
}

static void model_line(model *m, const slcan_config *cfg)
{
    const char *s = m->line;
    const uint32_t n = m->len;
    if (m->overflow) {
        m->malformed++;
        reply(m, "\a");
        return;
    }
    if (n >= 4 && s[0] == 't' && is_hex_str(s + 1, 3)) {
        const uint32_t id = (uint32_t)(hexv(s[1]) * 256 + hexv(s[2]) * 16 + hexv(s[3]));
        if (cfg->paced_lo <= id && id <= cfg->paced_hi) m->paced_in_poll++;
    }
    if (n == 0) return;
    const int one = n == 1;
    if (one && (s[0] == 'O' || s[0] == 'L')) {
        m->open = 1;
        reply(m, "\r");
    } else if (one && s[0] == 'C') {
        m->open = 0;
        reply(m, "\r");
    } else if ((n == 2 && s[0] == 'S' && s[1] >= '0' && s[1] <= '9') ||
               (n == 5 && s[0] == 's' && is_hex_str(s + 1, 4))) {
        reply(m, "\r");
    } else if (one && s[0] == 'V') {
        reply(m, "V0101\r");
    } else if (one && s[0] == 'v') {
        reply(m, "vPLMB\r");
    } else if (one && s[0] == 'N') {
        reply(m, "NPLMB\r");
    } else if (one && s[0] == 'F') {
        reply(m, m->lost ? "F08\r" : "F00\r");
    } else {
        hal_can_frame f;
        if (model_parse(s, n, &f) == 0) {
            FUZZ_CHECK(m->rxq_head - m->rxq_tail < 4096u);
            m->rxq[m->rxq_head++ % 4096u] = f;
            m->frames++;
            reply(m, "z\r");
        } else {
            m->malformed++;
            reply(m, "\a");
        }
    }
}

static void model_byte(model *m, const slcan_config *cfg, char c)
{
    if (c == '\r' || c == '\n') {
        model_line(m, cfg);
        m->len = 0;
        m->overflow = 0;
    } else if (m->len < SLCAN_LINE_MAX) {
        m->line[m->len++] = c;
    } else {
        m->overflow = 1;
    }
}

static slcan_link link_;
static model mdl;
static uint8_t fed[1u << 20]; /* every byte the RX ring took, in order */

typedef struct {
    uint32_t now;
    uint64_t elapsed; /* ticks since init */
    size_t fed_n, fed_done;
    uint32_t put_ok, ring_full, ore;
} clockstate;

static void drain_tx(clockstate *cs, uint32_t max)
{
    (void)cs;
    for (uint32_t i = 0; i < max; i++) {
        const int c = slcan_link_tx_next(&link_);
        if (c < 0) break;
        FUZZ_CHECK(mdl.out_taken < mdl.out_len, "the link sent a byte the model did not expect");
        FUZZ_CHECK((uint8_t)c == mdl.out[mdl.out_taken],
                   "TX byte %zu: 0x%02X, expected 0x%02X", mdl.out_taken, (unsigned)c,
                   mdl.out[mdl.out_taken]);
        mdl.out_taken++;
    }
}

static void take_frames(void)
{
    hal_can_frame f;
    while (slcan_link_recv(&link_, &f)) {
        FUZZ_CHECK(mdl.rxq_tail != mdl.rxq_head, "a frame from nowhere");
        const hal_can_frame *w = &mdl.rxq[mdl.rxq_tail++ % 4096u];
        FUZZ_CHECK(same_frame(&f, w), "frame %03X/%u, expected %03X/%u", (unsigned)f.id,
                   (unsigned)f.dlc, (unsigned)w->id, (unsigned)w->dlc);
    }
}

static void do_poll(clockstate *cs)
{
    const uint32_t t0 = atomic_load(&link_.rx_tail);
    const uint32_t used = slcan_link_poll(&link_, cs->now);
    const uint32_t t1 = atomic_load(&link_.rx_tail);
    FUZZ_CHECK(t1 - t0 == used && used <= SLCAN_POLL_MAX);
    FUZZ_CHECK(cs->fed_done + used <= cs->fed_n);
    mdl.lost = cs->ring_full + cs->ore;
    mdl.paced_in_poll = 0;
    for (uint32_t i = 0; i < used; i++) model_byte(&mdl, &link_.cfg, (char)fed[cs->fed_done++]);
    FUZZ_CHECK(mdl.paced_in_poll <= 1u, "%u paced lines in one poll", mdl.paced_in_poll);
    FUZZ_CHECK(slcan_link_is_open(&link_) == mdl.open);
}

static void invariants(clockstate *cs)
{
    const int32_t credit = slcan_link_credit(&link_, cs->now);
    FUZZ_CHECK(credit >= -(int32_t)SLCAN_REPLY_MAX, "credit %d bytes", credit);
    slcan_counters c;
    slcan_link_counters(&link_, &c);
    FUZZ_CHECK(c.link_dropped == c.dropped_budget + c.dropped_ring);
    FUZZ_CHECK(c.rx_overruns == c.rx_ring_full + c.rx_ore);
    FUZZ_CHECK(c.rx_ring_full == cs->ring_full && c.rx_ore == cs->ore);
    FUZZ_CHECK(c.rx_bytes == cs->put_ok);
    FUZZ_CHECK(c.rx_frames == mdl.frames, "%u frames, model %u", c.rx_frames, mdl.frames);
    FUZZ_CHECK(c.rx_malformed == mdl.malformed, "%u malformed, model %u", c.rx_malformed,
               mdl.malformed);
    FUZZ_CHECK(c.replies == mdl.replies, "%u replies, model %u", c.replies, mdl.replies);
    FUZZ_CHECK(c.frames_sent == mdl.sent);
    FUZZ_CHECK(c.tx_bytes == (uint32_t)mdl.out_len, "%u bytes queued, model %zu", c.tx_bytes,
               mdl.out_len);
    FUZZ_CHECK(slcan_link_tx_pending(&link_) == mdl.out_len - mdl.out_taken);
    /* bandwidth: bucket + line rate * time + one reply (in bit-ticks) */
    const uint64_t per_byte = (uint64_t)SLCAN_BITS_PER_BYTE * link_.cfg.tick_hz;
    const uint64_t allowed = (uint64_t)(link_.cfg.burst_bytes + SLCAN_REPLY_MAX) * per_byte +
                             cs->elapsed * link_.cfg.baud;
    FUZZ_CHECK((uint64_t)mdl.out_len * per_byte <= allowed, "%zu bytes in %llu ticks",
               mdl.out_len, (unsigned long long)cs->elapsed);
}

static const uint32_t bauds[] = {115200u, 9600u, 1000000u, 57600u, 3000000u, 300u, 460800u, 19200u};
static const uint32_t ticks[] = {1000u, 168000000u, 1000000u, 1u};

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fuzz_in in = {.p = data, .n = size};
    codec(&in);

    slcan_config cfg;
    memset(&cfg, 0, sizeof cfg);
    const uint8_t k = fuzz_u8(&in);
    cfg.baud = bauds[k & 7u];
    cfg.tick_hz = ticks[(k >> 3) & 3u];
    cfg.burst_bytes = (k & 0x20u) ? 0u : 64u + fuzz_u8(&in) * 3u;
    cfg.headroom_bytes = (k & 0x40u) ? 0u : fuzz_u8(&in);
    cfg.bulk_lo = 0x200u;
    cfg.bulk_hi = (k & 0x80u) ? 0x22Fu : 0u; /* lo > hi: no bulk class */
    cfg.paced_lo = 0x040u;
    cfg.paced_hi = fuzz_u8(&in) & 1u ? 0x04Fu : 0u;
    cfg.paced_bytes = fuzz_u8(&in);
    clockstate cs = {.now = fuzz_u32(&in)};
    if (slcan_link_init(&link_, &cfg, cs.now) != 0) return 0; /* an inconsistent configuration */
    memset(&mdl, 0, sizeof mdl);
    static uint8_t *outbuf;
    if (outbuf == NULL) outbuf = malloc(OUT_MAX);
    FUZZ_CHECK(outbuf != NULL);
    mdl.out = outbuf;

    unsigned ops = 0;
    while (fuzz_left(&in) && ops++ < 4096u) {
        const uint8_t op = fuzz_u8(&in);
        switch (op & 7u) {
        case 0:
        case 1: { /* bytes from the UART */
            const uint32_t n = 1u + (op >> 3);
            for (uint32_t i = 0; i < n && fuzz_left(&in); i++) {
                const uint8_t c = fuzz_u8(&in);
                if (slcan_link_rx_put(&link_, c) == 0) {
                    FUZZ_CHECK(cs.fed_n < sizeof fed);
                    fed[cs.fed_n++] = c;
                    cs.put_ok++;
                } else {
                    FUZZ_CHECK(cs.fed_n - cs.fed_done >= SLCAN_RX_RING, "refused with room");
                    cs.ring_full++;
                }
            }
            break;
        }
        case 2: { /* a main-loop pass */
            const uint32_t dt = op >> 3 == 31u ? fuzz_u32(&in) % 100000u : (uint32_t)(op >> 3);
            cs.now += dt;
            cs.elapsed += dt;
            do_poll(&cs);
            break;
        }
        case 3: { /* a frame for the host */
            hal_can_frame f = {.id = fuzz_u16(&in) & 0x7FFu, .dlc = fuzz_u8(&in)};
            fuzz_bytes(&in, f.data, 8);
            const int r = slcan_link_send(&link_, &f, cs.now);
            FUZZ_CHECK(r == SLCAN_SENT || r == SLCAN_DROPPED || r == SLCAN_CLOSED);
            FUZZ_CHECK((r == SLCAN_CLOSED) == !mdl.open, "send %d, model open %d", r, mdl.open);
            if (r == SLCAN_SENT) {
                char out[SLCAN_FRAME_MAX];
                const uint32_t n = slcan_encode(&f, out);
                expect(&mdl, out, n);
                mdl.sent++;
            }
            break;
        }
        case 4: drain_tx(&cs, 1u + (uint32_t)(op >> 3) * 8u); break;
        case 5:
            slcan_link_rx_overrun(&link_);
            cs.ore++;
            break;
        case 6: take_frames(); break;
        case 7: { /* traffic classes changed at run time */
            const uint32_t lo = fuzz_u16(&in) & 0x7FFu, hi = fuzz_u16(&in) & 0x7FFu;
            const uint32_t plo = fuzz_u16(&in) & 0x7FFu, phi = fuzz_u16(&in) & 0x7FFu;
            const uint32_t pb = fuzz_u8(&in);
            const slcan_config before = link_.cfg;
            const int r = slcan_link_set_traffic(&link_, lo, hi, plo, phi, pb);
            if (r != 0) FUZZ_CHECK(memcmp(&before, &link_.cfg, sizeof before) == 0);
            else
                FUZZ_CHECK(link_.cfg.bulk_lo == lo && link_.cfg.bulk_hi == hi &&
                           link_.cfg.paced_lo == plo && link_.cfg.paced_hi == phi &&
                           link_.cfg.paced_bytes == pb && link_.cfg.baud == before.baud);
            break;
        }
        }
        invariants(&cs);
    }
    /* the end: let the link catch up (0.1 s per pass), everything must come out */
    const uint32_t step = link_.cfg.tick_hz / 10u ? link_.cfg.tick_hz / 10u : 1u;
    for (unsigned i = 0; i < 20000u && (cs.fed_done < cs.fed_n || mdl.out_taken < mdl.out_len ||
                                        mdl.rxq_tail != mdl.rxq_head);
         i++) {
        cs.now += step;
        cs.elapsed += step;
        drain_tx(&cs, SLCAN_TX_RING);
        take_frames();
        do_poll(&cs);
        invariants(&cs);
    }
    drain_tx(&cs, SLCAN_TX_RING);
    take_frames();
    FUZZ_CHECK(cs.fed_done == cs.fed_n, "%zu bytes never parsed", cs.fed_n - cs.fed_done);
    FUZZ_CHECK(mdl.out_taken == mdl.out_len, "expected output missing: %zu of %zu bytes",
               mdl.out_taken, mdl.out_len);
    FUZZ_CHECK(mdl.rxq_tail == mdl.rxq_head, "frames never received");
    return 0;
}
