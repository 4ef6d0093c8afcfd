/*
 * The Linux target's weights file (hal/linux/hal_misc_linux.c,
 * hal_weights_*): no path means no storage; save, poll, load round trips
 * of several lengths, in place from hal_weights_buffer(); a save that
 * cannot complete leaves the previous file as it was; a stale temporary
 * file (a crash mid-save) changes nothing; the load refuses a file longer
 * than the caller's room.
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include <cmocka.h>

#include "hal/hal.h"
#include "hal_linux.h"

static char dir[256], path[512], tmp[600];

static void fill(uint8_t *p, uint32_t n, uint32_t k)
{
    for (uint32_t i = 0; i < n; i++) p[i] = (uint8_t)(k * 13u + i * 7u + (i >> 9));
}

static int setup(void **unused)
{
    (void)unused;
    snprintf(dir, sizeof dir, "/tmp/plumb-wtest-XXXXXX");
    assert_non_null(mkdtemp(dir));
    snprintf(path, sizeof path, "%s/weights.bin", dir);
    snprintf(tmp, sizeof tmp, "%s.tmp", path);
    return 0;
}

static int teardown(void **unused)
{
    (void)unused;
    unlink(path);
    rmdir(tmp);
    unlink(tmp);
    rmdir(dir);
    hal_linux_weights_path(NULL);
    return 0;
}

static void no_path_no_storage(void **unused)
{
    (void)unused;
    hal_linux_weights_path(NULL);
    uint8_t b[16] = {0};
    assert_int_equal(hal_weights_capacity(), 0);
    assert_null(hal_weights_buffer());
    assert_int_equal(hal_weights_save_start(b, sizeof b), -1);
    assert_int_equal(hal_weights_poll(), -1);
    assert_int_equal(hal_weights_load(b, sizeof b), -1);
}

static void round_trips(void **unused)
{
    (void)unused;
    hal_linux_weights_path(path);
    assert_true(hal_weights_capacity() >= 128u + 12u * 4096u);
    static uint8_t w[128u + 12u * 4096u], got[128u + 12u * 4096u];
    assert_int_equal(hal_weights_load(got, sizeof got), -1); /* nothing saved yet */
    assert_int_equal(hal_weights_poll(), -1);                /* no save started */
    static const uint32_t lens[] = {1, 1292, 6260, 12404, sizeof w, 100};
    for (uint32_t i = 0; i < sizeof lens / sizeof lens[0]; i++) {
        fill(w, lens[i], i);
        assert_int_equal(hal_weights_save_start(w, lens[i]), 0);
        assert_int_equal(hal_weights_save_start(w, lens[i]), -1); /* answer not taken yet: busy */
        assert_int_equal(hal_weights_load(got, sizeof got), -1);  /* nor while a save is pending */
        assert_int_equal(hal_weights_poll(), 0);
        memset(got, 0, sizeof got);
        assert_int_equal(hal_weights_load(got, sizeof got), (int32_t)lens[i]);
        assert_memory_equal(got, w, lens[i]);
        assert_int_equal(access(tmp, F_OK), -1); /* no temporary left */
    }
    /* longer than the room given: refused */
    assert_int_equal(hal_weights_load(got, 99), -1);
    assert_int_equal(hal_weights_load(got, 100), 100);
    /* in place: encoded into the target's buffer, saved from it */
    uint8_t *buf = hal_weights_buffer();
    assert_non_null(buf);
    fill(buf, 5000, 42);
    assert_int_equal(hal_weights_save_start(buf, 5000), 0);
    assert_int_equal(hal_weights_poll(), 0);
    assert_int_equal(hal_weights_load(got, sizeof got), 5000);
    fill(w, 5000, 42);
    assert_memory_equal(got, w, 5000);
    /* too large for the capacity */
    assert_int_equal(hal_weights_save_start(buf, hal_weights_capacity() + 1u), -1);
}

static void failed_save_keeps_previous(void **unused)
{
    (void)unused;
    hal_linux_weights_path(path);
    uint8_t a[300], b[400], got[512];
    fill(a, sizeof a, 1);
    fill(b, sizeof b, 2);
    assert_int_equal(hal_weights_save_start(a, sizeof a), 0);
    assert_int_equal(hal_weights_poll(), 0);
    /* the temporary cannot be created (a directory in its place): the save
     * fails, the file is the previous one */
    assert_int_equal(mkdir(tmp, 0700), 0);
    assert_int_equal(hal_weights_save_start(b, sizeof b), 0);
    assert_int_equal(hal_weights_poll(), -1);
    assert_int_equal(hal_weights_load(got, sizeof got), (int32_t)sizeof a);
    assert_memory_equal(got, a, sizeof a);
    assert_int_equal(rmdir(tmp), 0);
    /* a stale temporary (a crash between write and rename): ignored, then replaced */
    FILE *f = fopen(tmp, "wb");
    assert_non_null(f);
    fputs("half-written garbage", f);
    fclose(f);
    assert_int_equal(hal_weights_load(got, sizeof got), (int32_t)sizeof a);
    assert_memory_equal(got, a, sizeof a);
    assert_int_equal(hal_weights_save_start(b, sizeof b), 0);
    assert_int_equal(hal_weights_poll(), 0);
    assert_int_equal(hal_weights_load(got, sizeof got), (int32_t)sizeof b);
    assert_memory_equal(got, b, sizeof b);
    /* a directory that does not exist: the save fails, reported by the poll */
    char nowhere[600];
    snprintf(nowhere, sizeof nowhere, "%s/no/such/dir/w.bin", dir);
    hal_linux_weights_path(nowhere);
    assert_int_equal(hal_weights_save_start(b, sizeof b), 0);
    assert_int_equal(hal_weights_poll(), -1);
    assert_int_equal(hal_weights_load(got, sizeof got), -1);
    /* the configuration file is its own object */
    hal_linux_weights_path(path);
    hal_linux_config_path(NULL);
    assert_int_equal(hal_weights_load(got, sizeof got), (int32_t)sizeof b);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(no_path_no_storage),
        cmocka_unit_test_setup_teardown(round_trips, setup, teardown),
        cmocka_unit_test_setup_teardown(failed_save_keeps_previous, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
