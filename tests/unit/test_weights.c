/*
 * The stored weights image (firmware/src/weights.c): round trips of both
 * variants (the loaded weights give bit-identical outputs), every single
 * bit flipped, every truncation and trailing bytes, another design, fields
 * out of range under a right CRC, refusals of encode; a refused image
 * writes nothing (sentinels around every output).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "test_common.h"

#include "plumb/adaline.h"
#include "plumb/weights.h"

#define K 64u
#define SENT 0xA5u

static plumb_adaline_f32 net, net2;
static plumb_adaline_q31 netq;
static uint8_t img[PLUMB_WEIGHTS_BYTES(K) + 16u];
static uint8_t img2[PLUMB_WEIGHTS_BYTES(K) + 16u];

static plumb_adaline_config design(uint32_t k)
{
    const plumb_model_config m = test_model();
    plumb_adaline_config c;
    plumb_adaline_config_default(&c, &m, k, 1e-5);
    return c;
}

/* A float ADALINE trained for a while on a noisy signal with known truth. */
static void trained_f32(plumb_adaline_f32 *s, const plumb_adaline_config *c)
{
    assert_int_equal(plumb_adaline_f32_init(s, c), PLUMB_OK);
    plumb_adaline_f32_train_start(s);
    test_rng r = {12345u};
    plumb_estimate e;
    for (uint32_t i = 0; i < 2000u; i++) {
        const double t = (double)i * c->model.dt_s, w = c->model.omega_rad_s;
        const float truth[3] = {2e-3f, 1e-4f, -5e-5f};
        const double a = truth[0] + truth[1] * cos(w * t) + truth[2] * sin(w * t) +
                         2e-4 * sin(3.1 * w * t) + 1e-5 * test_gauss(&r);
        plumb_adaline_f32_step(s, (float)a, truth, &e);
    }
    assert_true(s->updates > 0u);
}

static plumb_weights_meta meta_of(const plumb_adaline_config *c, uint8_t variant)
{
    plumb_weights_meta m;
    memset(&m, 0, sizeof m);
    m.variant = variant;
    m.cfg = *c;
    m.lsb_rad = 1e-8;
    m.version = 7u;
    m.updates = 1234u;
    m.trained = 1u;
    return m;
}

static uint32_t encode_f32(uint8_t *buf, plumb_weights_meta *m)
{
    static float w[3u * K];
    assert_int_equal(plumb_adaline_f32_export(&net, w, 3u * K), PLUMB_OK);
    uint32_t len = 0;
    assert_int_equal(plumb_weights_encode(m, w, buf, sizeof img, &len), PLUMB_WEIGHTS_OK);
    assert_int_equal(len, PLUMB_WEIGHTS_BYTES(K));
    return len;
}

static void reseal(uint8_t *p, uint32_t len)
{
    const uint32_t c = plumb_weights_crc32(0, p, len - 4u);
    for (unsigned i = 0; i < 4u; i++) p[len - 4u + i] = (uint8_t)(c >> (8u * i));
}

/* decode must refuse with `want_r` and leave meta and weights untouched */
static void expect_refused(const uint8_t *p, uint32_t len, const plumb_weights_meta *want, int want_r)
{
    static uint8_t w[4u * 3u * K + 8u];
    plumb_weights_meta m;
    memset(w, SENT, sizeof w);
    memset(&m, SENT, sizeof m);
    assert_int_equal(plumb_weights_decode(p, len, want, &m, w, 3u * K), want_r);
    for (size_t i = 0; i < sizeof w; i++) assert_int_equal(w[i], SENT);
    const uint8_t *mb = (const uint8_t *)&m;
    for (size_t i = 0; i < sizeof m; i++) assert_int_equal(mb[i], SENT);
    plumb_weights_meta v;
    memset(&v, SENT, sizeof v);
    assert_int_equal(plumb_weights_validate(p, len, &v), want_r == PLUMB_WEIGHTS_E_DESIGN ? 0 : want_r);
}

/* ---- tests ------------------------------------------------------------- */

static void crc_and_sizes(void **unused)
{
    (void)unused;
    assert_int_equal(plumb_weights_crc32(0, "123456789", 9), 0xCBF43926u);
    assert_int_equal(plumb_weights_crc32(plumb_weights_crc32(0, "1234", 4), "56789", 5), 0xCBF43926u);
    assert_int_equal(plumb_weights_size(0), 0);
    assert_int_equal(plumb_weights_size(PLUMB_MAX_WINDOW + 1u), 0);
    assert_int_equal(plumb_weights_size(1024u), 112u + 12288u + 4u); /* the board's 12 KiB + header */
    assert_int_equal(plumb_weights_size(PLUMB_MAX_WINDOW), PLUMB_WEIGHTS_MAX_BYTES);
    assert_string_equal(plumb_weights_result_str(PLUMB_WEIGHTS_E_CRC), "corrupted (CRC mismatch)");
}

static void round_trip_f32(void **unused)
{
    (void)unused;
    const plumb_adaline_config c = design(K);
    trained_f32(&net, &c);
    plumb_weights_meta m = meta_of(&c, PLUMB_WEIGHTS_F32);
    const uint32_t len = encode_f32(img, &m);
    assert_int_equal(m.crc, plumb_weights_crc32(0, img, len - 4u));
    /* decoded: the same header, the same bits */
    static float w[3u * K], w0[3u * K];
    plumb_weights_meta got;
    assert_int_equal(plumb_weights_decode(img, len, &m, &got, w, 3u * K), PLUMB_WEIGHTS_OK);
    assert_int_equal(plumb_adaline_f32_export(&net, w0, 3u * K), PLUMB_OK);
    assert_memory_equal(w, w0, sizeof w);
    assert_int_equal(got.variant, PLUMB_WEIGHTS_F32);
    assert_int_equal(got.version, 7u);
    assert_int_equal(got.updates, 1234u);
    assert_int_equal(got.trained, 1u);
    assert_int_equal(got.crc, m.crc);
    assert_memory_equal(&got.cfg.model.dt_s, &c.model.dt_s, sizeof(double));
    assert_true(got.cfg.mu == c.mu && got.cfg.eps == c.eps && got.cfg.tol == c.tol &&
                got.cfg.hold == c.hold && got.cfg.sigma0 == c.sigma0 && got.lsb_rad == 1e-8);
    assert_true(plumb_weights_same_design(&got, &m));
    /* re-encoding the decoded weights gives the same bytes */
    uint32_t len2 = 0;
    assert_int_equal(plumb_weights_encode(&got, w, img2, sizeof img2, &len2), PLUMB_WEIGHTS_OK);
    assert_int_equal(len2, len);
    assert_memory_equal(img2, img, len);
    /* loaded into a freshly designed network: bit-identical outputs */
    assert_int_equal(plumb_adaline_f32_init(&net2, &c), PLUMB_OK);
    assert_int_equal(plumb_adaline_f32_load(&net2, w, 3u * K), PLUMB_OK);
    plumb_adaline_f32_freeze(&net);
    plumb_adaline_f32_reset(&net);
    test_rng r = {99u};
    for (uint32_t i = 0; i < 500u; i++) {
        const float a = (float)(2e-3 + 1e-4 * cos(c.model.omega_rad_s * (double)i * 1e-3) +
                                1e-5 * test_gauss(&r));
        plumb_estimate e1, e2;
        plumb_adaline_f32_step(&net, a, NULL, &e1);
        plumb_adaline_f32_step(&net2, a, NULL, &e2);
        assert_memory_equal(&e1.alpha_r, &e2.alpha_r, sizeof e1.alpha_r);
    }
    /* no room: refused, nothing written */
    memset(img2, SENT, sizeof img2);
    uint32_t l3 = 99;
    assert_int_equal(plumb_weights_encode(&m, w, img2, len - 1u, &l3), PLUMB_WEIGHTS_E_SIZE);
    assert_int_equal(l3, 99);
    for (size_t i = 0; i < sizeof img2; i++) assert_int_equal(img2[i], SENT);
}

static void round_trip_q31(void **unused)
{
    (void)unused;
    const plumb_adaline_config c = design(K);
    assert_int_equal(plumb_adaline_q31_init(&netq, &c, 1e-8), PLUMB_OK);
    netq.w[5] = -netq.w[5] + 3; /* as if trained */
    plumb_weights_meta m = meta_of(&c, PLUMB_WEIGHTS_Q31);
    memcpy(m.shift, netq.shift, 3);
    uint32_t len = 0;
    assert_int_equal(plumb_weights_encode(&m, netq.w, img, sizeof img, &len), PLUMB_WEIGHTS_OK);
    static int32_t w[3u * K];
    plumb_weights_meta got;
    assert_int_equal(plumb_weights_decode(img, len, &m, &got, w, 3u * K), PLUMB_WEIGHTS_OK);
    assert_memory_equal(w, netq.w, sizeof w);
    assert_memory_equal(got.shift, netq.shift, 3);
    /* the clamp: 2^31 - 1 is fine at K = 64 (b = 31); at K = 4096, b = 27 */
    int32_t big[3u * K];
    memcpy(big, netq.w, sizeof big);
    big[0] = INT32_MAX;
    assert_int_equal(plumb_weights_encode(&m, big, img2, sizeof img2, &len), PLUMB_WEIGHTS_OK);
}

/* Every single-bit error anywhere is refused, and changes nothing. */
static void every_bit_flip_refused(void **unused)
{
    (void)unused;
    const plumb_adaline_config c = design(K);
    trained_f32(&net, &c);
    plumb_weights_meta m = meta_of(&c, PLUMB_WEIGHTS_F32);
    const uint32_t len = encode_f32(img, &m);
    uint32_t by_code[9] = {0};
    for (uint32_t byte = 0; byte < len; byte++) {
        for (unsigned bit = 0; bit < 8u; bit++) {
            memcpy(img2, img, len);
            img2[byte] ^= (uint8_t)(1u << bit);
            int r = plumb_weights_validate(img2, len, NULL);
            assert_true(r < 0);
            by_code[-r]++;
            if (byte % 37u == 0u) expect_refused(img2, len, &m, r);
        }
    }
    /* most are CRC errors; flips in magic, format, header size and total are
     * caught before the CRC is computed */
    assert_int_equal(by_code[-PLUMB_WEIGHTS_E_MAGIC], 32);
    assert_int_equal(by_code[-PLUMB_WEIGHTS_E_FORMAT], 32);
    assert_int_equal(by_code[-PLUMB_WEIGHTS_E_SIZE], 32);
    assert_int_equal(by_code[-PLUMB_WEIGHTS_E_CRC], 8u * len - 96u);
    /* a burst: a whole weight overwritten */
    memcpy(img2, img, len);
    memset(img2 + PLUMB_WEIGHTS_HEADER_BYTES + 40u, 0, 4);
    expect_refused(img2, len, &m, PLUMB_WEIGHTS_E_CRC);
}

static void truncated_and_trailing_refused(void **unused)
{
    (void)unused;
    const plumb_adaline_config c = design(K);
    trained_f32(&net, &c);
    plumb_weights_meta m = meta_of(&c, PLUMB_WEIGHTS_F32);
    const uint32_t len = encode_f32(img, &m);
    for (uint32_t n = 0; n < len; n++) {
        const int r = plumb_weights_validate(img, n, NULL);
        assert_int_equal(r, PLUMB_WEIGHTS_E_SIZE);
        if (n % 53u == 0u) expect_refused(img, n, &m, PLUMB_WEIGHTS_E_SIZE);
    }
    /* trailing bytes (a longer record holding a shorter image) */
    memcpy(img2, img, len);
    memset(img2 + len, 0, 16);
    for (uint32_t extra = 1; extra <= 16u; extra++)
        expect_refused(img2, len + extra, &m, PLUMB_WEIGHTS_E_SIZE);
    /* an image cut short whose length fields were rewritten to match and
     * resealed (a writer's bug): the window no longer fits the length */
    memcpy(img2, img, len);
    const uint32_t cut = len - 12u;
    for (unsigned i = 0; i < 4u; i++) img2[8u + i] = (uint8_t)(cut >> (8u * i));
    reseal(img2, cut);
    expect_refused(img2, cut, &m, PLUMB_WEIGHTS_E_FIELD);
    /* decode into too small a buffer */
    static float w[3u * K];
    memset(w, SENT, sizeof w);
    assert_int_equal(plumb_weights_decode(img, len, &m, NULL, w, 3u * K - 1u), PLUMB_WEIGHTS_E_SIZE);
    for (size_t i = 0; i < sizeof w; i++) assert_int_equal(((uint8_t *)w)[i], SENT);
}

static void wrong_design_refused(void **unused)
{
    (void)unused;
    const plumb_adaline_config c = design(K);
    trained_f32(&net, &c);
    plumb_weights_meta m = meta_of(&c, PLUMB_WEIGHTS_F32);
    const uint32_t len = encode_f32(img, &m);
    /* each design field changed: refused */
    for (int f = 0; f < 6; f++) {
        plumb_weights_meta want = m;
        switch (f) {
        case 0: want.variant = PLUMB_WEIGHTS_Q31; break;
        case 1: want.cfg.window = K + 1u; break;
        case 2: want.cfg.model.dt_s = nextafter(c.model.dt_s, 1.0); break; /* one ulp */
        case 3: want.cfg.model.omega_rad_s *= 1.001; break;
        case 4: want.cfg.model.xi_per_s = 0.01; break;
        default: want.cfg.model.equilibrium = PLUMB_EQ_UNSTABLE; break;
        }
        assert_false(plumb_weights_same_design(&m, &want));
        expect_refused(img, len, &want, PLUMB_WEIGHTS_E_DESIGN);
    }
    /* training parameters, the time origin and (float) lsb_rad are not the design */
    plumb_weights_meta want = m;
    want.cfg.mu = 0.5;
    want.cfg.tol = 1e-3;
    want.cfg.hold = 3;
    want.cfg.sigma0 = 1.0;
    want.cfg.model.t0_s = 42.0;
    want.lsb_rad = 1e-6;
    want.version = 99u;
    static float w[3u * K];
    assert_int_equal(plumb_weights_decode(img, len, &want, NULL, w, 3u * K), PLUMB_WEIGHTS_OK);
    /* q31: lsb_rad and the shifts are the design too */
    assert_int_equal(plumb_adaline_q31_init(&netq, &c, 1e-8), PLUMB_OK);
    plumb_weights_meta q = meta_of(&c, PLUMB_WEIGHTS_Q31);
    memcpy(q.shift, netq.shift, 3);
    uint32_t ql = 0;
    assert_int_equal(plumb_weights_encode(&q, netq.w, img2, sizeof img2, &ql), PLUMB_WEIGHTS_OK);
    plumb_weights_meta qw = q;
    qw.lsb_rad = 2e-8;
    expect_refused(img2, ql, &qw, PLUMB_WEIGHTS_E_DESIGN);
    qw = q;
    qw.shift[1]++;
    expect_refused(img2, ql, &qw, PLUMB_WEIGHTS_E_DESIGN);
    expect_refused(img2, ql, &m, PLUMB_WEIGHTS_E_DESIGN); /* the float network's design */
}

/* Fields out of range under a right CRC (a writer's bug) are refused too. */
static void bad_fields_refused(void **unused)
{
    (void)unused;
    const plumb_adaline_config c = design(K);
    trained_f32(&net, &c);
    plumb_weights_meta m = meta_of(&c, PLUMB_WEIGHTS_F32);
    const uint32_t len = encode_f32(img, &m);
    struct { uint32_t off; uint8_t val; int r; } edits[] = {
        {4, 2, PLUMB_WEIGHTS_E_FORMAT},                          /* format 2 */
        {6, 113, PLUMB_WEIGHTS_E_FORMAT},                        /* header size */
        {12, 3, PLUMB_WEIGHTS_E_FIELD},                          /* variant kf-q31 */
        {13, 2, PLUMB_WEIGHTS_E_FIELD},                          /* equilibrium */
        {14, 2, PLUMB_WEIGHTS_E_FIELD},                          /* unknown flag */
        {15, 1, PLUMB_WEIGHTS_E_FIELD},                          /* reserved */
        {16, (uint8_t)(K + 1u), PLUMB_WEIGHTS_E_FIELD},          /* window vs length */
        {28, 0, PLUMB_WEIGHTS_E_FIELD},                          /* hold 0 (low byte; 64 -> 0) */
        {87, 0x40, PLUMB_WEIGHTS_E_FIELD},                       /* mu = 2.x */
        {104, 1, PLUMB_WEIGHTS_E_FIELD},                         /* a shift on float weights */
        {110, 1, PLUMB_WEIGHTS_E_FIELD},                         /* reserved */
        {PLUMB_WEIGHTS_HEADER_BYTES + 3u, 0x7F, PLUMB_WEIGHTS_E_VALUE}, /* ... */
    };
    for (size_t i = 0; i < sizeof edits / sizeof edits[0]; i++) {
        memcpy(img2, img, len);
        img2[edits[i].off] = edits[i].val;
        if (edits[i].off == PLUMB_WEIGHTS_HEADER_BYTES + 3u) img2[edits[i].off - 1u] = 0xC0; /* NaN */
        reseal(img2, len);
        expect_refused(img2, len, NULL, edits[i].r);
    }
    /* q31: a weight beyond the clamp; at K = 512, b = 30 */
    const plumb_adaline_config c512 = design(512u);
    static plumb_adaline_q31 big;
    assert_int_equal(plumb_adaline_q31_init(&big, &c512, 1e-8), PLUMB_OK);
    plumb_weights_meta q = meta_of(&c512, PLUMB_WEIGHTS_Q31);
    memcpy(q.shift, big.shift, 3);
    static uint8_t qi[PLUMB_WEIGHTS_BYTES(512)];
    uint32_t ql = 0;
    big.w[7] = (1 << 30) - 1;
    assert_int_equal(plumb_weights_encode(&q, big.w, qi, sizeof qi, &ql), PLUMB_WEIGHTS_OK);
    big.w[7] = 1 << 30;
    memset(qi, SENT, sizeof qi);
    assert_int_equal(plumb_weights_encode(&q, big.w, qi, sizeof qi, &ql), PLUMB_WEIGHTS_E_VALUE);
    for (size_t i = 0; i < sizeof qi; i++) assert_int_equal(qi[i], SENT);
    big.w[7] = -(1 << 30);
    assert_int_equal(plumb_weights_encode(&q, big.w, qi, sizeof qi, &ql), PLUMB_WEIGHTS_OK);
    /* the same weight forced into the image (resealed): refused on load */
    const uint32_t off = PLUMB_WEIGHTS_HEADER_BYTES + 4u * 7u;
    qi[off] = 0; qi[off + 1] = 0; qi[off + 2] = 0; qi[off + 3] = 0x40; /* 2^30 */
    reseal(qi, ql);
    assert_int_equal(plumb_weights_validate(qi, ql, NULL), PLUMB_WEIGHTS_E_VALUE);
    /* encode refuses what validate would refuse, writing nothing */
    static float w[3u * K];
    assert_int_equal(plumb_adaline_f32_export(&net, w, 3u * K), PLUMB_OK);
    w[17] = NAN;
    memset(img2, SENT, sizeof img2);
    uint32_t l2 = 5;
    plumb_weights_meta m2 = m;
    assert_int_equal(plumb_weights_encode(&m2, w, img2, sizeof img2, &l2), PLUMB_WEIGHTS_E_VALUE);
    w[17] = 0.0f;
    m2.variant = 1;
    assert_int_equal(plumb_weights_encode(&m2, w, img2, sizeof img2, &l2), PLUMB_WEIGHTS_E_FIELD);
    m2 = m;
    m2.cfg.window = 0;
    assert_int_equal(plumb_weights_encode(&m2, w, img2, sizeof img2, &l2), PLUMB_WEIGHTS_E_FIELD);
    m2 = m;
    m2.lsb_rad = -1.0;
    assert_int_equal(plumb_weights_encode(&m2, w, img2, sizeof img2, &l2), PLUMB_WEIGHTS_E_FIELD);
    m2 = m;
    m2.shift[0] = 9;
    assert_int_equal(plumb_weights_encode(&m2, w, img2, sizeof img2, &l2), PLUMB_WEIGHTS_E_FIELD);
    assert_int_equal(l2, 5);
    for (size_t i = 0; i < sizeof img2; i++) assert_int_equal(img2[i], SENT);
    assert_int_equal(plumb_weights_encode(NULL, w, img2, sizeof img2, &l2), PLUMB_WEIGHTS_E_NULL);
    assert_int_equal(plumb_weights_validate(NULL, 10, NULL), PLUMB_WEIGHTS_E_NULL);
    assert_int_equal(plumb_weights_decode(img, len, NULL, NULL, NULL, 0), PLUMB_WEIGHTS_E_NULL);
}

/* The shared vector tests/vectors/weights_f32_k8.bin: the C encoder makes
 * exactly these bytes, and the Python reader (tools/plumb_tools/weights.py,
 * tools/tests/test_weights.py) reads the same file. PLUMB_WRITE_VECTORS=1
 * rewrites it. */
static void golden_vector(void **unused)
{
    (void)unused;
    const plumb_model_config mdl = {.dt_s = 1e-3, .omega_rad_s = TWO_PI * 10.0, .xi_per_s = 0.0,
                                    .equilibrium = PLUMB_EQ_STABLE, .t0_s = 0.0};
    plumb_adaline_config c;
    plumb_adaline_config_default(&c, &mdl, 8u, 1e-5);
    c.hold = 500u;
    plumb_weights_meta m = meta_of(&c, PLUMB_WEIGHTS_F32);
    m.version = 3u;
    m.updates = 4321u;
    float w[24];
    for (int i = 0; i < 24; i++) w[i] = (float)(i - 12) * 0.125f;
    static uint8_t buf[PLUMB_WEIGHTS_BYTES(8)];
    uint32_t len = 0;
    assert_int_equal(plumb_weights_encode(&m, w, buf, sizeof buf, &len), PLUMB_WEIGHTS_OK);
    const char *path = PLUMB_VECTORS_DIR "/weights_f32_k8.bin";
    const char *regen = getenv("PLUMB_WRITE_VECTORS");
    if (regen != NULL && regen[0] == '1') {
        FILE *f = fopen(path, "wb");
        assert_non_null(f);
        assert_int_equal(fwrite(buf, 1, len, f), len);
        assert_int_equal(fclose(f), 0);
    }
    FILE *f = fopen(path, "rb");
    assert_non_null(f);
    static uint8_t want[PLUMB_WEIGHTS_BYTES(8) + 1u];
    const size_t n = fread(want, 1, sizeof want, f);
    fclose(f);
    assert_int_equal(n, len);
    assert_memory_equal(buf, want, len);
    print_message("weights_f32_k8.bin: %u bytes, crc 0x%08X\n", (unsigned)len, (unsigned)m.crc);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(crc_and_sizes),
        cmocka_unit_test(round_trip_f32),
        cmocka_unit_test(round_trip_q31),
        cmocka_unit_test(every_bit_flip_refused),
        cmocka_unit_test(truncated_and_trailing_refused),
        cmocka_unit_test(wrong_design_refused),
        cmocka_unit_test(bad_fields_refused),
        cmocka_unit_test(golden_vector),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
