/*
 * The two-slot configuration store (hal/drivers/store.c) against the
 * emulated STM32F4 flash (tests/devices/flash_model.c): round trips, the
 * sequence wrap, a power cut at every device call of a save from three
 * prior states (after the reboot: the new set only when its commit word was
 * completely programmed, else the previous good set, never garbage, never
 * nothing when a good set existed; and the next save works), device error
 * flags on every kind of operation (ERROR, previous set kept), slots with a
 * wrong magic/version/CRC/length/commit never accepted, bounded work per
 * poll, no read while the flash is busy, the neighbouring sectors never
 * touched. Model time advances 2 ms per poll (a main-loop pass).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include <cmocka.h>

#include "flash_layout.h"
#include "flash_model.h"
#include "store.h"

#define SECTOR 16384u
#define SLOT0 0x08004000u /* F4 sector 1 */
#define SLOT1 0x08008000u /* F4 sector 2 */
#define VERSION 3u
#define MAX_PAYLOAD 1024u
#define POLL_US 2000u
#define OPS_PER_POLL 8u

static uint32_t mem[4u * SECTOR / 4u]; /* F4 sectors 0..3 */
static uint32_t snapshot[4u * SECTOR / 4u];
static flash_model fm;
static uint32_t copybuf[MAX_PAYLOAD / 4u];
static store st;
static uint32_t max_ops_per_poll; /* the largest number of device calls one store_poll made */

/* The device as the store sees it, through a wrapper that notes the model
 * call at which the commit word's program was started. */
static uint32_t commit_call, commit_addr;
static int w_erase(void *d, uint32_t a) { return flash_model_erase_start(d, a); }
static int w_program(void *d, uint32_t a, uint32_t w)
{
    if (a == commit_addr && w == STORE_COMMIT && commit_call == 0u) commit_call = fm.calls + 1u;
    return flash_model_program_start(d, a, w);
}
static uint32_t w_status(void *d) { return flash_model_status(d); }
static int w_read(void *d, uint32_t a, void *b, uint32_t n) { return flash_model_read(d, a, b, n); }
static const store_flash_ops wrapped = {w_erase, w_program, w_status, w_read};

static store_config store_cfg(void)
{
    store_config c;
    memset(&c, 0, sizeof c);
    c.ops = &wrapped;
    c.dev = &fm;
    c.slot_addr[0] = SLOT0;
    c.slot_addr[1] = SLOT1;
    c.slot_size = SECTOR;
    c.version = VERSION;
    c.max_payload = MAX_PAYLOAD;
    c.buf = copybuf;
    c.ops_per_poll = OPS_PER_POLL;
    c.max_busy_polls = FLASH_MODEL_ERASE16K_MAX_US / POLL_US + 10u;
    return c;
}

static void new_chip(int max_timing, uint32_t seed)
{
    flash_model_config c;
    flash_model_f4_geometry(&c, 0, 4, max_timing, mem);
    flash_model_init(&fm, &c, seed);
    flash_model_format(&fm);
}

static void open_store(void)
{
    const store_config c = store_cfg();
    assert_int_equal(store_open(&st, &c), 0);
}

/* Payload number `n`, `len` bytes. */
static void payload(uint8_t *p, uint32_t len, uint32_t n)
{
    for (uint32_t i = 0; i < len; i++) p[i] = (uint8_t)(n * 31u + i * 7u + (i >> 8));
}

/* Run a started save to its end, or until the power fails. */
#define SAVE_CUT 2
static int run_save(void)
{
    for (uint32_t i = 0; i < 100000u; i++) {
        const uint32_t before = fm.ops;
        const store_result r = store_poll(&st);
        const uint32_t used = fm.ops - before;
        if (used > max_ops_per_poll) max_ops_per_poll = used;
        if (fm.off) return SAVE_CUT;
        if (r != STORE_PENDING) return (int)r;
        flash_model_advance(&fm, POLL_US);
    }
    fail_msg("save never ended");
    return STORE_ERROR;
}

static int save(const void *p, uint32_t len)
{
    commit_call = 0;
    commit_addr = (st.newest == 0 ? SLOT1 : SLOT0) + 4u * (store_record_words(len) - 1u);
    if (store_save_start(&st, p, len) != 0) return STORE_ERROR;
    return run_save();
}

static void reboot(void)
{
    flash_model_reboot(&fm);
    open_store();
}

static void expect_load(const void *want, uint32_t len)
{
    uint8_t got[MAX_PAYLOAD];
    memset(got, 0xA5, sizeof got);
    assert_int_equal(store_load(&st, got, sizeof got), (int32_t)len);
    assert_memory_equal(got, want, len);
}

static void expect_empty(void)
{
    uint8_t got[MAX_PAYLOAD];
    assert_int_equal(store_load(&st, got, sizeof got), -1);
    assert_int_equal(st.last_error, STORE_E_EMPTY);
}

/* A record written straight into the array (the format of store.h),
 * optionally spoilt. */
enum { OK_REC = 0, BAD_MAGIC, BAD_VERSION, BAD_CRC, BAD_LEN_MAX, BAD_LEN_SLOT, NO_COMMIT, TORN_COMMIT, BAD_PAYLOAD };
static void put_record(uint32_t slot, uint32_t seq, const uint8_t *p, uint32_t len, int spoil)
{
    uint32_t w[4u + MAX_PAYLOAD / 4u + 2u];
    memset(w, 0, sizeof w);
    w[0] = spoil == BAD_MAGIC ? 0x46434C51u : STORE_MAGIC;
    w[1] = spoil == BAD_VERSION ? VERSION + 1u : VERSION;
    w[2] = seq;
    w[3] = len;
    memcpy(&w[4], p, len);
    const uint32_t pw = (len + 3u) / 4u;
    w[4u + pw] = store_crc32(0, w, 16u + 4u * pw);
    w[5u + pw] = STORE_COMMIT;
    if (spoil == BAD_CRC) w[4u + pw] ^= 0x00010000u;
    if (spoil == BAD_PAYLOAD) w[4] ^= 1u; /* CRC no longer matches */
    if (spoil == NO_COMMIT) w[5u + pw] = 0xFFFFFFFFu;
    if (spoil == TORN_COMMIT) w[5u + pw] = 0x00000100u;
    if (spoil == BAD_LEN_MAX) { /* a CRC-correct record longer than max_payload */
        w[3] = MAX_PAYLOAD + 4u;
        w[4u + pw] = store_crc32(0, w, 16u + 4u * pw);
    }
    if (spoil == BAD_LEN_SLOT) w[3] = 0xFFFFFFF0u;
    uint32_t *dst = flash_model_word(&fm, slot);
    for (uint32_t i = 0; i < (SECTOR / 4u); i++) dst[i] = 0xFFFFFFFFu;
    memcpy(dst, w, 4u * (6u + pw));
}

/* ---- the model itself ------------------------------------------------ */

static void model_rules(void **unused)
{
    (void)unused;
    new_chip(0, 1);
    assert_int_equal(flash_model_program_start(&fm, SLOT0, 0x12345678u), 0);
    assert_true(flash_model_status(&fm) & STORE_DEV_BSY);
    /* a second operation while busy: sequence error, refused */
    assert_int_equal(flash_model_program_start(&fm, SLOT0 + 4u, 0u), -1);
    flash_model_advance(&fm, FLASH_MODEL_PROGRAM_TYP_US);
    const uint32_t sr = flash_model_status(&fm);
    assert_false(sr & STORE_DEV_BSY);
    assert_true(sr & STORE_DEV_PGSERR);
    assert_int_equal(flash_model_status(&fm) & STORE_DEV_ERRORS, 0); /* read and clear */
    assert_int_equal(*flash_model_word(&fm, SLOT0), 0x12345678u);
    /* only bits can be cleared: a 1 over a 0 is refused */
    assert_int_equal(flash_model_program_start(&fm, SLOT0, 0xFFFFFFFFu), -1);
    assert_true(flash_model_status(&fm) & STORE_DEV_PGSERR);
    assert_int_equal(flash_model_program_start(&fm, SLOT0, 0x02340078u), 0);
    flash_model_advance(&fm, FLASH_MODEL_PROGRAM_TYP_US);
    assert_int_equal(flash_model_status(&fm) & STORE_DEV_ERRORS, 0);
    assert_int_equal(*flash_model_word(&fm, SLOT0), 0x02340078u);
    /* alignment, range */
    assert_int_equal(flash_model_program_start(&fm, SLOT0 + 2u, 0u), -1);
    assert_true(flash_model_status(&fm) & STORE_DEV_PGAERR);
    assert_int_equal(flash_model_erase_start(&fm, SLOT0 + 4u), -1);
    assert_true(flash_model_status(&fm) & STORE_DEV_PGAERR);
    assert_int_equal(flash_model_erase_start(&fm, 0x08010000u), -1); /* not in the model */
    /* write protection */
    fm.wrp = 1u << 2;
    assert_int_equal(flash_model_erase_start(&fm, SLOT1), -1);
    assert_true(flash_model_status(&fm) & STORE_DEV_WRPERR);
    fm.wrp = 0;
    /* erase: 250 ms typical, busy until then, reads meanwhile counted */
    assert_int_equal(flash_model_erase_start(&fm, SLOT0), 0);
    flash_model_advance(&fm, FLASH_MODEL_ERASE16K_TYP_US - 1u);
    assert_true(flash_model_status(&fm) & STORE_DEV_BSY);
    uint32_t w;
    assert_int_equal(flash_model_read(&fm, SLOT0, &w, 4), 0);
    assert_int_equal(fm.read_while_busy, 1);
    flash_model_advance(&fm, 1u);
    assert_int_equal(flash_model_status(&fm), STORE_DEV_EOP);
    assert_int_equal(*flash_model_word(&fm, SLOT0), 0xFFFFFFFFu);
    assert_int_equal(fm.erases[1], 1);
    /* injected OPERR: the operation runs and leaves its word undefined */
    flash_model_inject(&fm, 0, STORE_DEV_OPERR);
    assert_int_equal(flash_model_program_start(&fm, SLOT0, 0u), 0);
    flash_model_advance(&fm, FLASH_MODEL_PROGRAM_TYP_US);
    assert_true(flash_model_status(&fm) & STORE_DEV_OPERR);
    /* a power cut during a program: a subset of the bits, then off until reboot */
    assert_int_equal(flash_model_erase_start(&fm, SLOT0), 0);
    flash_model_advance(&fm, FLASH_MODEL_ERASE16K_TYP_US);
    (void)flash_model_status(&fm);
    flash_model_cut_at(&fm, 1);
    assert_int_equal(flash_model_program_start(&fm, SLOT0, 0x0F0F0F0Fu), -1);
    assert_int_equal(fm.cut_kind, FM_CUT_PROGRAM);
    w = *flash_model_word(&fm, SLOT0);
    assert_int_equal(w & 0x0F0F0F0Fu, 0x0F0F0F0Fu); /* bits to keep at 1 are 1 */
    assert_int_equal(flash_model_status(&fm), STORE_DEV_OFF);
    assert_int_equal(flash_model_read(&fm, SLOT0, &w, 4), -1);
    flash_model_reboot(&fm);
    assert_int_equal(flash_model_read(&fm, SLOT0, &w, 4), 0);
}

static void crc_vector(void **unused)
{
    (void)unused;
    assert_int_equal(store_crc32(0, "123456789", 9), 0xCBF43926u); /* the CRC-32 check value */
    const uint32_t a = store_crc32(0, "1234", 4);
    assert_int_equal(store_crc32(a, "56789", 5), 0xCBF43926u);     /* incremental */
}

/* ---- round trips ------------------------------------------------------ */

static void round_trip(void **unused)
{
    (void)unused;
    new_chip(0, 2);
    open_store();
    expect_empty();
    static const uint32_t lens[] = {0, 1, 2, 3, 4, 5, 7, 8, 200, 1023, 1024};
    uint8_t p[MAX_PAYLOAD];
    max_ops_per_poll = 0;
    for (uint32_t i = 0; i < sizeof lens / sizeof lens[0]; i++) {
        payload(p, lens[i], i);
        assert_int_equal(save(p, lens[i]), STORE_OK);
        expect_load(p, lens[i]);
        reboot();
        expect_load(p, lens[i]);
        assert_int_equal(st.newest_seq, i + 1u);
        assert_int_equal(st.newest, (int)(i % 2u)); /* the slots alternate */
    }
    assert_true(max_ops_per_poll <= OPS_PER_POLL + 1u);
    assert_int_equal(fm.read_while_busy, 0);
    /* wear levels across the two sectors; sectors 0 and 3 never touched */
    assert_int_equal(fm.erases[1], 6);
    assert_int_equal(fm.erases[2], 5);
    assert_int_equal(fm.erases[0] + fm.erases[3], 0);
    for (uint32_t i = 0; i < SECTOR / 4u; i++) {
        assert_int_equal(mem[i], 0xFFFFFFFFu);
        assert_int_equal(mem[3u * SECTOR / 4u + i], 0xFFFFFFFFu);
    }
    /* too long, busy, load while busy */
    assert_int_equal(store_save_start(&st, p, MAX_PAYLOAD + 1u), -1);
    assert_int_equal(st.last_error, STORE_E_TOO_LARGE);
    assert_int_equal(store_save_start(&st, p, 10), 0);
    assert_int_equal(store_save_start(&st, p, 10), -1);
    assert_int_equal(st.last_error, STORE_E_BUSY);
    uint8_t got[16];
    assert_int_equal(store_load(&st, got, sizeof got), -1);
    assert_int_equal(st.last_error, STORE_E_BUSY);
    assert_int_equal(run_save(), STORE_OK);
    assert_int_equal(store_load(&st, got, 4), -1); /* the caller's buffer is too small */
    assert_int_equal(st.last_error, STORE_E_TOO_LARGE);
}

static void max_timing_and_small_budget(void **unused)
{
    (void)unused;
    new_chip(1, 3); /* datasheet maxima: 500 ms erase, 100 us per word */
    store_config c = store_cfg();
    c.ops_per_poll = 2u;
    assert_int_equal(store_open(&st, &c), 0);
    uint8_t p[300];
    payload(p, sizeof p, 9);
    max_ops_per_poll = 0;
    assert_int_equal(save(p, sizeof p), STORE_OK);
    assert_true(max_ops_per_poll <= 3u);
    expect_load(p, sizeof p);
    /* a device that stays busy: timeout, previous kept */
    fm.cfg.erase_us[2] = 60000000u;
    uint8_t q[300];
    payload(q, sizeof q, 10);
    assert_int_equal(save(q, sizeof q), STORE_ERROR);
    assert_int_equal(st.last_error, STORE_E_TIMEOUT);
    flash_model_reboot(&fm); /* the erase is abandoned: the sector is whatever it is */
    c = store_cfg();
    assert_int_equal(store_open(&st, &c), 0);
    expect_load(p, sizeof p);
}

static void sequence_wrap(void **unused)
{
    (void)unused;
    new_chip(0, 4);
    uint8_t a[40], b[40], n[40];
    payload(a, sizeof a, 1);
    payload(b, sizeof b, 2);
    payload(n, sizeof n, 3);
    put_record(SLOT0, 0xFFFFFFFEu, a, sizeof a, OK_REC);
    put_record(SLOT1, 0xFFFFFFFFu, b, sizeof b, OK_REC);
    open_store();
    assert_int_equal(st.newest, 1);
    expect_load(b, sizeof b);
    assert_int_equal(save(n, sizeof n), STORE_OK); /* sequence 0, into slot 0 */
    assert_int_equal(st.newest_seq, 0u);
    reboot();
    assert_int_equal(st.newest, 0);
    assert_int_equal(st.newest_seq, 0u);
    expect_load(n, sizeof n);
    assert_int_equal(save(a, sizeof a), STORE_OK); /* 1, into slot 1 */
    reboot();
    assert_int_equal(st.newest, 1);
    assert_int_equal(st.newest_seq, 1u);
    expect_load(a, sizeof a);
    /* across the half-range: 0x80000000 is newer than 1 */
    put_record(SLOT0, 0x80000000u, b, sizeof b, OK_REC);
    reboot();
    assert_int_equal(st.newest, 0);
    expect_load(b, sizeof b);
}

static void bad_slots_never_accepted(void **unused)
{
    (void)unused;
    uint8_t good[64], bad[64];
    payload(good, sizeof good, 5);
    payload(bad, sizeof bad, 6);
    static const int spoils[] = {BAD_MAGIC, BAD_VERSION, BAD_CRC, BAD_LEN_MAX, BAD_LEN_SLOT,
                                 NO_COMMIT, TORN_COMMIT, BAD_PAYLOAD};
    for (uint32_t i = 0; i < sizeof spoils / sizeof spoils[0]; i++) {
        /* alone: nothing */
        new_chip(0, 5);
        put_record(SLOT1, 7u, bad, sizeof bad, spoils[i]);
        open_store();
        expect_empty();
        /* with an older good record: the good one, and the next save goes over the bad one */
        put_record(SLOT0, 6u, good, sizeof good, OK_REC);
        reboot();
        assert_int_equal(st.newest, 0);
        expect_load(good, sizeof good);
        uint8_t n[64];
        payload(n, sizeof n, 7);
        assert_int_equal(save(n, sizeof n), STORE_OK);
        reboot();
        assert_int_equal(st.newest, 1);
        assert_int_equal(st.newest_seq, 7u);
        expect_load(n, sizeof n);
    }
    /* a version from another firmware: ignored, even when newer */
    new_chip(0, 6);
    put_record(SLOT0, 1u, good, sizeof good, OK_REC);
    put_record(SLOT1, 2u, bad, sizeof bad, BAD_VERSION);
    open_store();
    expect_load(good, sizeof good);
}

/* ---- device errors ---------------------------------------------------- */

static void error_flags_keep_previous(void **unused)
{
    (void)unused;
    static const uint32_t flags[] = {STORE_DEV_WRPERR, STORE_DEV_PGAERR, STORE_DEV_PGPERR,
                                     STORE_DEV_PGSERR, STORE_DEV_OPERR};
    uint8_t a[100], b[100], n[100];
    payload(a, sizeof a, 11);
    payload(b, sizeof b, 12);
    payload(n, sizeof n, 13);
    const uint32_t body = store_record_words(sizeof n) - 1u;
    /* operation 0 = the erase, 1.. = the body words, body + 1 = the commit word */
    const uint32_t at[] = {0u, 1u, 2u, body / 2u, body, body + 1u};
    for (uint32_t f = 0; f < sizeof flags / sizeof flags[0]; f++) {
        for (uint32_t k = 0; k < sizeof at / sizeof at[0]; k++) {
            new_chip(0, 100u + f * 10u + k);
            open_store();
            assert_int_equal(save(a, sizeof a), STORE_OK);
            assert_int_equal(save(b, sizeof b), STORE_OK);
            flash_model_inject(&fm, at[k], flags[f]);
            assert_int_equal(save(n, sizeof n), STORE_ERROR);
            assert_int_equal(st.last_error, STORE_E_DEVICE);
            assert_true(st.last_flags & flags[f]);
            expect_load(b, sizeof b);
            reboot();
            expect_load(b, sizeof b);
            assert_int_equal(save(n, sizeof n), STORE_OK); /* the next save works */
            reboot();
            expect_load(n, sizeof n);
        }
    }
    /* the slot to write is write-protected for real: refused by the erase */
    new_chip(0, 7);
    open_store();
    assert_int_equal(save(a, sizeof a), STORE_OK); /* slot 0 */
    fm.wrp = 1u << 2;                              /* sector 2 = slot 1 */
    assert_int_equal(save(b, sizeof b), STORE_ERROR);
    assert_int_equal(st.last_error, STORE_E_DEVICE);
    assert_true(st.last_flags & STORE_DEV_WRPERR);
    reboot();
    expect_load(a, sizeof a);
}

/* ---- power cut at every step ------------------------------------------ */

enum { PRIOR_EMPTY = 0, PRIOR_ONE, PRIOR_BOTH };

/* The flash image and the expected newest payload for a prior state. */
static uint32_t prior_len;
static uint8_t prior_data[MAX_PAYLOAD];
static void make_prior(int prior, uint32_t seed)
{
    new_chip(0, seed);
    open_store();
    prior_len = 0;
    uint8_t p[MAX_PAYLOAD];
    for (int i = 0; i < prior; i++) {
        const uint32_t len = 120u + 16u * (uint32_t)i;
        payload(p, len, 50u + (uint32_t)i);
        assert_int_equal(save(p, len), STORE_OK);
        memcpy(prior_data, p, len);
        prior_len = len;
    }
    memcpy(snapshot, mem, sizeof mem);
}

static void power_cut_every_step(void **unused)
{
    (void)unused;
    uint8_t n[MAX_PAYLOAD], d[MAX_PAYLOAD];
    const uint32_t nlen = 150u, dlen = 90u;
    payload(n, nlen, 70);
    payload(d, dlen, 71);
    uint32_t cuts = 0, got_new = 0, got_old = 0, got_none = 0, kinds[8] = {0};
    for (int prior = PRIOR_EMPTY; prior <= PRIOR_BOTH; prior++) {
        /* an uninterrupted save from this state: its number of device calls */
        make_prior(prior, 1000u + (uint32_t)prior);
        const uint32_t c0 = fm.calls;
        assert_int_equal(save(n, nlen), STORE_OK);
        const uint32_t calls = fm.calls - c0;
        for (uint32_t cut = 1; cut <= calls + 1u; cut++) {
            for (uint32_t seed = 0; seed < 3u; seed++) {
                /* the prior state, a fresh controller */
                memcpy(mem, snapshot, sizeof mem);
                flash_model_config mc = fm.cfg;
                flash_model_init(&fm, &mc, 7919u * cut + 104729u * seed + 1u);
                open_store();
                const uint32_t target = st.newest == 0 ? SLOT1 : SLOT0;
                const uint32_t cut_call = fm.calls + cut; /* the model call the power fails in */
                flash_model_cut_at(&fm, cut);
                max_ops_per_poll = 0;
                const int r = save(n, nlen);
                assert_true(max_ops_per_poll <= OPS_PER_POLL + 1u);
                assert_int_equal(fm.read_while_busy, 0);
                if (cut <= calls) {
                    assert_int_equal(r, SAVE_CUT);
                    cuts++;
                    kinds[fm.cut_kind & 7u]++;
                } else {
                    assert_int_equal(r, STORE_OK);
                }
                /* reboot: the new set only when its commit word was completely programmed */
                reboot();
                const uint32_t cw = *flash_model_word(&fm, target + 4u * (store_record_words(nlen) - 1u));
                const int committed = commit_call != 0u && cut_call >= commit_call && cw == STORE_COMMIT;
                uint8_t got[MAX_PAYLOAD];
                const int32_t len = store_load(&st, got, sizeof got);
                if (committed) {
                    assert_int_equal(len, (int32_t)nlen);
                    assert_memory_equal(got, n, nlen);
                    got_new++;
                } else if (prior_len > 0u) {
                    assert_int_equal(len, (int32_t)prior_len); /* never nothing, never garbage */
                    assert_memory_equal(got, prior_data, prior_len);
                    got_old++;
                } else {
                    assert_int_equal(len, -1);
                    assert_int_equal(st.last_error, STORE_E_EMPTY);
                    got_none++;
                }
                /* sectors 0 and 3 untouched */
                assert_memory_equal(mem, snapshot, SECTOR);
                assert_memory_equal(&mem[3u * SECTOR / 4u], &snapshot[3u * SECTOR / 4u], SECTOR);
                /* the store recovers: the next save works and survives a reboot */
                assert_int_equal(save(d, dlen), STORE_OK);
                reboot();
                expect_load(d, dlen);
            }
        }
    }
    /* every way of leaving the flash was exercised */
    print_message("power cuts: %u (new %u, previous %u, none %u); torn erase prefix %u bits %u "
                  "stray %u none %u, torn program %u, idle %u\n",
                  cuts, got_new, got_old, got_none, kinds[FM_CUT_ERASE_PREFIX],
                  kinds[FM_CUT_ERASE_BITS], kinds[FM_CUT_ERASE_STRAY], kinds[FM_CUT_ERASE_NONE],
                  kinds[FM_CUT_PROGRAM], kinds[FM_CUT_IDLE]);
    assert_true(got_new > 0u && got_old > 0u && got_none > 0u);
    for (int k = FM_CUT_IDLE; k <= FM_CUT_PROGRAM; k++) assert_true(kinds[k] > 0u);
}

/* ---- bounded work ---------------------------------------------------- */

static void bounded_work_per_poll(void **unused)
{
    (void)unused;
    for (uint32_t budget = 2; budget <= 32u; budget *= 2u) {
        new_chip(0, 20u + budget);
        store_config c = store_cfg();
        c.ops_per_poll = budget;
        c.max_busy_polls = 1000000u; /* 16 us per poll: an erase is 15625 polls */
        assert_int_equal(store_open(&st, &c), 0);
        uint8_t p[MAX_PAYLOAD];
        payload(p, sizeof p, budget);
        max_ops_per_poll = 0;
        uint32_t polls = 0;
        assert_int_equal(store_save_start(&st, p, sizeof p), 0);
        for (;;) {
            const uint32_t before = fm.ops;
            const store_result r = store_poll(&st);
            const uint32_t used = fm.ops - before;
            assert_true(used <= budget);
            if (used > max_ops_per_poll) max_ops_per_poll = used;
            polls++;
            if (r == STORE_OK) break;
            assert_int_equal(r, STORE_PENDING);
            flash_model_advance(&fm, FLASH_MODEL_PROGRAM_TYP_US); /* a fast main loop */
        }
        assert_true(max_ops_per_poll <= budget);
        assert_true(polls > store_record_words(sizeof p) / budget); /* it did spread the work */
        expect_load(p, sizeof p);
    }
    /* a bad configuration is refused */
    store_config c = store_cfg();
    c.max_payload = SECTOR;
    assert_int_equal(store_open(&st, &c), -1);
    c = store_cfg();
    c.ops_per_poll = 1;
    assert_int_equal(store_open(&st, &c), -1);
    assert_int_equal(store_poll(&st), STORE_OK);
    uint8_t x = 0;
    assert_int_equal(store_save_start(&st, &x, 1), -1);
}

/* ---- the weights object (board layout, flash_layout.h) ----------------- */
/*
 * The whole F4 chip (sectors 0..11) with both objects where the board keeps
 * them: the configuration in sectors 1-2, the weights image in sectors
 * 10-11. The device is driven as hal/stm32f4/flash.c drives the real
 * controller: every operation runs to its end inside its start call, and
 * each store has its own context for the flags of its last operation, so
 * that the two stores can run at the same time.
 */
#define CHIP_WORDS ((4u * 16384u + 65536u + 7u * 131072u) / 4u)
#define W_MAX FLASH_WEIGHTS_MAX_PAYLOAD(1024u) /* 12 KiB + header: K = 1024 */
static uint32_t chip[CHIP_WORDS], chip_snap[CHIP_WORDS];
static flash_model chipm;
typedef struct {
    flash_model *m;
    uint32_t last_sr;
} sync_dev;
static sync_dev cdev = {&chipm, 0}, wdev = {&chipm, 0};
static uint32_t ccopy[FLASH_CONFIG_MAX_PAYLOAD / 4u], wcopy[W_MAX / 4u];
static store cst, wst;
static uint32_t w_commit_call, w_commit_addr; /* as commit_call, for the weights store */

/* The wait of flash.c's ram_wait: the status polled until BSY clears (each
 * poll a device call, so a power cut can fall anywhere in an erase). */
static uint32_t sync_wait(flash_model *m)
{
    uint32_t sr;
    while ((sr = flash_model_status(m)) & STORE_DEV_BSY) flash_model_advance(m, 1000u);
    return sr & (STORE_DEV_ERRORS | STORE_DEV_OFF);
}
static int s_erase(void *d, uint32_t a)
{
    sync_dev *x = d;
    if (flash_model_erase_start(x->m, a) != 0) {
        x->last_sr = flash_model_status(x->m) & (STORE_DEV_ERRORS | STORE_DEV_OFF);
        return -1;
    }
    x->last_sr = sync_wait(x->m);
    return 0;
}
static int s_program(void *d, uint32_t a, uint32_t w)
{
    sync_dev *x = d;
    if (x == &wdev && a == w_commit_addr && w == STORE_COMMIT && w_commit_call == 0u)
        w_commit_call = x->m->calls + 1u;
    if (flash_model_program_start(x->m, a, w) != 0) {
        x->last_sr = flash_model_status(x->m) & (STORE_DEV_ERRORS | STORE_DEV_OFF);
        return -1;
    }
    x->last_sr = sync_wait(x->m);
    return 0;
}
static uint32_t s_status(void *d)
{
    sync_dev *x = d;
    const uint32_t r = x->m->off ? STORE_DEV_OFF : x->last_sr;
    x->last_sr = 0;
    return r;
}
static int s_read(void *d, uint32_t a, void *b, uint32_t n) { return flash_model_read(((sync_dev *)d)->m, a, b, n); }
static const store_flash_ops sync_ops = {s_erase, s_program, s_status, s_read};

static void open_board_stores(void)
{
    store_config c;
    memset(&c, 0, sizeof c);
    c.ops = &sync_ops;
    c.dev = &cdev;
    c.slot_addr[0] = FLASH_CONFIG_SLOT0;
    c.slot_addr[1] = FLASH_CONFIG_SLOT1;
    c.slot_size = FLASH_CONFIG_SLOT_SIZE;
    c.version = FLASH_CONFIG_VERSION;
    c.max_payload = FLASH_CONFIG_MAX_PAYLOAD;
    c.buf = ccopy;
    c.ops_per_poll = 16u;
    c.max_busy_polls = 4u;
    assert_int_equal(store_open(&cst, &c), 0);
    c.dev = &wdev;
    c.slot_addr[0] = FLASH_WEIGHTS_SLOT0;
    c.slot_addr[1] = FLASH_WEIGHTS_SLOT1;
    c.slot_size = FLASH_WEIGHTS_SLOT_SIZE;
    c.version = FLASH_WEIGHTS_VERSION;
    c.max_payload = W_MAX;
    c.buf = wcopy;
    assert_int_equal(store_open(&wst, &c), 0);
}

static void new_board_chip(uint32_t seed)
{
    flash_model_config c;
    flash_model_f4_geometry(&c, 0, 12, 0, chip);
    assert_int_equal(flash_model_words(&c), CHIP_WORDS);
    flash_model_init(&chipm, &c, seed);
    flash_model_format(&chipm);
    open_board_stores();
}

/* Poll the running saves (either or both), one pass each in turn, to their
 * ends or a power cut: SAVE_CUT, or the worst result. */
static int run_board(void)
{
    int rc = STORE_OK;
    for (uint32_t i = 0; i < 100000u; i++) {
        const int cb = store_busy(&cst), wb = store_busy(&wst);
        if (!cb && !wb) return rc;
        if (cb) {
            const store_result r = store_poll(&cst);
            if (chipm.off) return SAVE_CUT;
            if (r == STORE_ERROR) rc = STORE_ERROR;
        }
        if (wb) {
            const store_result r = store_poll(&wst);
            if (chipm.off) return SAVE_CUT;
            if (r == STORE_ERROR) rc = STORE_ERROR;
        }
    }
    fail_msg("saves never ended");
    return STORE_ERROR;
}

static int wsave_start(const void *p, uint32_t len)
{
    w_commit_call = 0;
    w_commit_addr = (wst.newest == 0 ? FLASH_WEIGHTS_SLOT1 : FLASH_WEIGHTS_SLOT0) +
                    4u * (store_record_words(len) - 1u);
    return store_save_start(&wst, p, len);
}

static int wsave(const void *p, uint32_t len)
{
    if (wsave_start(p, len) != 0) return STORE_ERROR;
    return run_board();
}

static void expect_wload(const void *want, uint32_t len)
{
    static uint8_t got[W_MAX];
    assert_int_equal(store_load(&wst, got, sizeof got), (int32_t)len);
    assert_memory_equal(got, want, len);
}

static void expect_cload(const void *want, uint32_t len)
{
    uint8_t got[FLASH_CONFIG_MAX_PAYLOAD];
    assert_int_equal(store_load(&cst, got, sizeof got), (int32_t)len);
    assert_memory_equal(got, want, len);
}

/* Everything outside the weights' two sectors as it was in chip_snap; the
 * configuration's sectors too when `cfg_too`. */
static void expect_rest_untouched(int cfg_too)
{
    const uint32_t c0 = (FLASH_CONFIG_SLOT0 - 0x08000000u) / 4u;
    const uint32_t c_end = (FLASH_CONFIG_SLOT1 + FLASH_CONFIG_SLOT_SIZE - 0x08000000u) / 4u;
    const uint32_t w0 = (FLASH_WEIGHTS_SLOT0 - 0x08000000u) / 4u;
    assert_memory_equal(chip, chip_snap, 4u * c0);
    if (cfg_too) assert_memory_equal(&chip[c0], &chip_snap[c0], 4u * (c_end - c0));
    assert_memory_equal(&chip[c_end], &chip_snap[c_end], 4u * (w0 - c_end));
}

static void weights_board_layout_round_trip(void **unused)
{
    (void)unused;
    assert_int_equal(FLASH_WEIGHTS_SLOT1 - FLASH_WEIGHTS_SLOT0, FLASH_WEIGHTS_SLOT_SIZE);
    assert_int_equal(FLASH_WEIGHTS_SLOT1 + FLASH_WEIGHTS_SLOT_SIZE, 0x08100000u); /* the chip's end */
    new_board_chip(5);
    static uint8_t p[W_MAX];
    uint8_t c[200];
    payload(c, sizeof c, 3);
    assert_int_equal(store_save_start(&cst, c, sizeof c), 0);
    assert_int_equal(run_board(), STORE_OK);
    memcpy(chip_snap, chip, sizeof chip);
    static const uint32_t lens[] = {1, 116u + 12u * 4u, 116u + 12u * 98u, 116u + 12u * 512u, W_MAX - 1u, W_MAX};
    for (uint32_t i = 0; i < sizeof lens / sizeof lens[0]; i++) {
        payload(p, lens[i], 100u + i);
        const uint32_t e0 = chipm.erases[10] + chipm.erases[11];
        assert_int_equal(wsave(p, lens[i]), STORE_OK);
        assert_int_equal(chipm.erases[10] + chipm.erases[11], e0 + 1u); /* one 128 KiB erase per save */
        expect_wload(p, lens[i]);
        flash_model_reboot(&chipm);
        open_board_stores();
        expect_wload(p, lens[i]);
        expect_cload(c, sizeof c); /* the configuration never moves */
        expect_rest_untouched(1);
    }
    /* too large for the object: refused, nothing started */
    assert_int_equal(store_save_start(&wst, p, W_MAX + 1u), -1);
    assert_int_equal(wst.last_error, STORE_E_TOO_LARGE);
    /* a configuration record is never taken for a weights record (another
     * layout version), even at the same place */
    assert_int_equal(wst.newest, 1);
    memcpy(flash_model_word(&chipm, FLASH_WEIGHTS_SLOT0), flash_model_word(&chipm, cst.newest == 0 ? FLASH_CONFIG_SLOT0 : FLASH_CONFIG_SLOT1), 256u);
    flash_model_reboot(&chipm);
    open_board_stores();
    expect_wload(p, W_MAX); /* the other slot still holds the newest: unchanged */
}

/* Both objects saved at the same time, passes interleaved: both land. */
static void weights_and_config_together(void **unused)
{
    (void)unused;
    new_board_chip(6);
    static uint8_t w[W_MAX];
    uint8_t c[128];
    for (uint32_t round = 0; round < 4u; round++) {
        payload(w, 116u + 12u * 300u + round, 200u + round);
        payload(c, sizeof c, 300u + round);
        assert_int_equal(wsave_start(w, 116u + 12u * 300u + round), 0);
        assert_int_equal(store_save_start(&cst, c, sizeof c), 0);
        assert_int_equal(run_board(), STORE_OK);
        flash_model_reboot(&chipm);
        open_board_stores();
        expect_wload(w, 116u + 12u * 300u + round);
        expect_cload(c, sizeof c);
    }
    assert_int_equal(chipm.read_while_busy, 0);
}

/* A power cut during a weights save (alone, or beside a configuration
 * save), from no image, one and two images: after the reboot the new
 * image only when its commit word was completely programmed, else the
 * previous one, never garbage, never nothing when one existed; the
 * configuration record is the one it was (or, with a configuration save
 * beside it, the previous or the new one, whole); the next save works.
 * Every device call of the save's start (the erase) and end (last words,
 * read-back, commit) is cut, and one in 61 in between, three tear patterns
 * each; the erase's status polls are device calls, so cuts fall inside
 * the 1 s erase too. */
static void weights_power_cut(void **unused)
{
    (void)unused;
    static uint8_t n[W_MAX], prior[W_MAX];
    const uint32_t nlen = 116u + 12u * 98u, plen0 = 116u + 12u * 64u;
    uint8_t c_old[128], c_new[128];
    payload(n, nlen, 77);
    payload(c_old, sizeof c_old, 78);
    payload(c_new, sizeof c_new, 79);
    uint32_t cuts = 0, got_new = 0, got_old = 0, got_none = 0, c_new_seen = 0, kinds[8] = {0};
    for (int beside = 0; beside <= 1; beside++) {
        for (int pr = PRIOR_EMPTY; pr <= PRIOR_BOTH; pr++) {
            new_board_chip(2000u + (uint32_t)pr);
            assert_int_equal(store_save_start(&cst, c_old, sizeof c_old), 0);
            assert_int_equal(run_board(), STORE_OK);
            uint32_t plen = 0;
            for (int i = 0; i < pr; i++) {
                plen = plen0 + 12u * (uint32_t)i;
                payload(prior, plen, 90u + (uint32_t)i);
                assert_int_equal(wsave(prior, plen), STORE_OK);
            }
            memcpy(chip_snap, chip, sizeof chip);
            /* the uninterrupted save: its number of device calls */
            const uint32_t c0 = chipm.calls;
            assert_int_equal(wsave_start(n, nlen), 0);
            if (beside) assert_int_equal(store_save_start(&cst, c_new, sizeof c_new), 0);
            assert_int_equal(run_board(), STORE_OK);
            const uint32_t calls = chipm.calls - c0;
            for (uint32_t cut = 1; cut <= calls + 1u; cut++) {
                if (cut > 40u && cut + 80u < calls && cut % 61u != 0u) continue;
                for (uint32_t seed = 0; seed < 3u; seed++) {
                    memcpy(chip, chip_snap, sizeof chip);
                    flash_model_config mc = chipm.cfg;
                    flash_model_init(&chipm, &mc, 7919u * cut + 104729u * seed + 3u);
                    open_board_stores();
                    const uint32_t target = wst.newest == 0 ? FLASH_WEIGHTS_SLOT1 : FLASH_WEIGHTS_SLOT0;
                    const uint32_t cut_call = chipm.calls + cut;
                    flash_model_cut_at(&chipm, cut);
                    assert_int_equal(wsave_start(n, nlen), 0);
                    if (beside) assert_int_equal(store_save_start(&cst, c_new, sizeof c_new), 0);
                    const int r = run_board();
                    if (cut <= calls) {
                        assert_int_equal(r, SAVE_CUT);
                        cuts++;
                        kinds[chipm.cut_kind & 7u]++;
                    } else {
                        assert_int_equal(r, STORE_OK);
                    }
                    flash_model_reboot(&chipm);
                    open_board_stores();
                    const uint32_t cw = *flash_model_word(&chipm, target + 4u * (store_record_words(nlen) - 1u));
                    const int committed = w_commit_call != 0u && cut_call >= w_commit_call && cw == STORE_COMMIT;
                    static uint8_t got[W_MAX];
                    const int32_t len = store_load(&wst, got, sizeof got);
                    if (committed) {
                        assert_int_equal(len, (int32_t)nlen);
                        assert_memory_equal(got, n, nlen);
                        got_new++;
                    } else if (plen > 0u) {
                        assert_int_equal(len, (int32_t)plen);
                        assert_memory_equal(got, prior, plen);
                        got_old++;
                    } else {
                        assert_int_equal(len, -1);
                        assert_int_equal(wst.last_error, STORE_E_EMPTY);
                        got_none++;
                    }
                    /* the configuration: the old record, or (saved beside) the new one, whole */
                    uint8_t cg[FLASH_CONFIG_MAX_PAYLOAD];
                    assert_int_equal(store_load(&cst, cg, sizeof cg), (int32_t)sizeof c_old);
                    if (memcmp(cg, c_new, sizeof c_new) == 0) {
                        assert_true(beside);
                        c_new_seen++;
                    } else {
                        assert_memory_equal(cg, c_old, sizeof c_old);
                    }
                    if (!beside) expect_rest_untouched(1);
                    else expect_rest_untouched(0);
                    /* the store recovers */
                    assert_int_equal(wsave(prior, plen0), STORE_OK);
                    flash_model_reboot(&chipm);
                    open_board_stores();
                    expect_wload(prior, plen0);
                }
            }
        }
    }
    print_message("weights power cuts: %u (new %u, previous %u, none %u; configuration saved beside "
                  "and committed %u); torn erase prefix %u bits %u stray %u none %u, torn program %u, "
                  "idle %u\n", cuts, got_new, got_old, got_none, c_new_seen, kinds[FM_CUT_ERASE_PREFIX],
                  kinds[FM_CUT_ERASE_BITS], kinds[FM_CUT_ERASE_STRAY], kinds[FM_CUT_ERASE_NONE],
                  kinds[FM_CUT_PROGRAM], kinds[FM_CUT_IDLE]);
    assert_true(got_new > 0u && got_old > 0u && got_none > 0u && c_new_seen > 0u);
    for (int k = FM_CUT_IDLE; k <= FM_CUT_PROGRAM; k++) assert_true(kinds[k] > 0u);
    for (int k = FM_CUT_IDLE; k <= FM_CUT_PROGRAM; k++) assert_true(kinds[k] > 0u);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(model_rules),
        cmocka_unit_test(crc_vector),
        cmocka_unit_test(round_trip),
        cmocka_unit_test(max_timing_and_small_budget),
        cmocka_unit_test(sequence_wrap),
        cmocka_unit_test(bad_slots_never_accepted),
        cmocka_unit_test(error_flags_keep_previous),
        cmocka_unit_test(power_cut_every_step),
        cmocka_unit_test(bounded_work_per_poll),
        cmocka_unit_test(weights_board_layout_round_trip),
        cmocka_unit_test(weights_and_config_together),
        cmocka_unit_test(weights_power_cut),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
