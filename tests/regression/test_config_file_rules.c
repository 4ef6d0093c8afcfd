/*
 * Issue 11, items 6 and 3: the Linux target's configuration and weights
 * files (hal/linux/hal_misc_linux.c: hal_config_*, hal_weights_*, the files
 * of `plumb-hostsim run --config-file / --weights` and of `offline
 * --weights / --save-weights`).
 *
 * How it showed (item 6): a configuration file longer than expected was
 * accepted, the extra bytes ignored (hal_config_load read `len` bytes and
 * stopped); a long --config-file path was cut silently to 4095 bytes, so
 * the file used was another one, the path's prefix (the weights path the
 * same). Item 3 (output files replaced): the save renamed its temporary
 * file over whatever was at the path, so a symbolic link, a device node, a
 * FIFO or a read-only file there was replaced by a regular file, and the
 * temporary itself was opened with fopen("wb"), through a link left there.
 *
 * The fix: hal_config_load takes a file of exactly `len` bytes (as the
 * board's store does), else -1; a path that does not fit (PATH_MAX, which
 * the system refuses too) is no file, never a cut one; a save replaces only
 * a writable regular file (or creates one), anything else fails the save
 * (-1 from the poll, the thing at the path untouched); the temporary is
 * created with O_EXCL after removing a stale file or link of that name.
 */
#define _XOPEN_SOURCE 700 /* mknod */
#include <errno.h>
#include <fcntl.h>
#include <limits.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <sys/sysmacros.h>
#include <unistd.h>

#include <cmocka.h>

#include "hal/hal.h"
#include "hal_linux.h"

static char dir[64], cfg[128], other[128];

static int setup(void **unused)
{
    (void)unused;
    snprintf(dir, sizeof dir, "/tmp/plumb-cfgtest-XXXXXX");
    assert_non_null(mkdtemp(dir));
    snprintf(cfg, sizeof cfg, "%s/plumb.cfg", dir);
    snprintf(other, sizeof other, "%s/other", dir);
    return 0;
}

static int teardown(void **unused)
{
    (void)unused;
    char cmd[160];
    snprintf(cmd, sizeof cmd, "chmod -R u+w %s; rm -rf %s", dir, dir);
    if (system(cmd) != 0) return -1;
    hal_linux_config_path(NULL);
    hal_linux_weights_path(NULL);
    return 0;
}

static void put(const char *p, const void *d, size_t n)
{
    FILE *f = fopen(p, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(d, 1, n, f), n);
    assert_int_equal(fclose(f), 0);
}

static size_t get(const char *p, void *d, size_t cap)
{
    FILE *f = fopen(p, "rb");
    assert_non_null(f);
    const size_t n = fread(d, 1, cap, f);
    fclose(f);
    return n;
}

static int save_config(const void *d, uint32_t n)
{
    assert_int_equal(hal_config_save_start(d, n), 0);
    return hal_config_poll();
}

static int save_weights(const void *d, uint32_t n)
{
    assert_int_equal(hal_weights_save_start(d, n), 0);
    return hal_weights_poll();
}

static void config_of_exactly_the_size(void **unused)
{
    (void)unused;
    uint8_t img[96], got[96];
    for (unsigned i = 0; i < sizeof img; i++) img[i] = (uint8_t)(i * 7u + 1u);
    hal_linux_config_path(cfg);
    assert_int_equal(save_config(img, sizeof img), 0);
    assert_int_equal(hal_config_load(got, sizeof got), 0);
    assert_memory_equal(got, img, sizeof img);
    /* one byte more: another layout, refused (was: accepted, the byte ignored) */
    uint8_t longer[97];
    memcpy(longer, img, sizeof img);
    longer[96] = 0x55;
    put(cfg, longer, sizeof longer);
    assert_int_equal(hal_config_load(got, sizeof got), -1);
    /* much longer */
    static uint8_t big[4096];
    memcpy(big, img, sizeof img);
    put(cfg, big, sizeof big);
    assert_int_equal(hal_config_load(got, sizeof got), -1);
    /* one byte less */
    put(cfg, img, sizeof img - 1u);
    assert_int_equal(hal_config_load(got, sizeof got), -1);
    put(cfg, img, sizeof img);
    assert_int_equal(hal_config_load(got, sizeof got), 0);
}

/* A path whose first PATH_MAX - 1 bytes name an existing file: that file
 * was used (the path cut there). */
static void long_path_not_cut(void **unused)
{
    (void)unused;
    char *p = malloc(PATH_MAX + 64);
    assert_non_null(p);
    size_t n = (size_t)snprintf(p, PATH_MAX + 64, "%s/", dir);
    while (n < PATH_MAX - 1 - 5) { /* "./" steps, then the decoy's name */
        p[n++] = '.';
        p[n++] = '/';
    }
    while (n < PATH_MAX - 1 - 3) p[n++] = '/';
    memcpy(p + n, "plu", 3);
    n += 3;
    p[n] = '\0';
    assert_int_equal(strlen(p), PATH_MAX - 1);
    char decoy[128];
    snprintf(decoy, sizeof decoy, "%s/plu", dir);
    uint8_t img[64], got[64];
    memset(img, 0xA5, sizeof img);
    put(decoy, img, sizeof img);
    /* the cut path itself is a name the system takes and finds */
    assert_int_equal(access(p, R_OK), 0);
    strcpy(p + n, "mb.cfg"); /* the path given: PATH_MAX + 5 bytes, no such file */
    hal_linux_config_path(p);
    assert_int_equal(hal_config_load(got, sizeof got), -1);
    assert_int_equal(hal_config_save_start(img, sizeof img), -1); /* no file: no storage */
    hal_linux_weights_path(p);
    assert_int_equal(hal_weights_capacity(), 0u);
    assert_int_equal(hal_weights_load(got, sizeof got), -1);
    /* the decoy is as it was */
    assert_int_equal(get(decoy, got, sizeof got), sizeof img);
    assert_memory_equal(got, img, sizeof img);
    /* a path of PATH_MAX - 1 bytes (the longest the system takes) is used as it is */
    p[n] = '\0';
    hal_linux_config_path(p);
    assert_int_equal(hal_config_load(got, sizeof got), 0);
    free(p);
}

/* What is at the path when a save comes, and what must be there after it */
typedef enum { K_SYMLINK, K_FIFO, K_DIR, K_READONLY, K_CHARDEV } kind;

static int make(kind k, const char *p)
{
    static const uint8_t keep[5] = {'k', 'e', 'e', 'p', '\n'};
    switch (k) {
    case K_SYMLINK:
        put(other, keep, sizeof keep);
        return symlink("other", p);
    case K_FIFO: return mkfifo(p, 0600);
    case K_DIR: return mkdir(p, 0700);
    case K_READONLY:
        put(p, keep, sizeof keep);
        return chmod(p, 0444);
    case K_CHARDEV: return mknod(p, S_IFCHR | 0600, makedev(1, 3)); /* as /dev/null */
    }
    return -1;
}

static void still_there(kind k, const char *p)
{
    struct stat st;
    assert_int_equal(lstat(p, &st), 0);
    char buf[16];
    switch (k) {
    case K_SYMLINK:
        assert_true(S_ISLNK(st.st_mode));
        assert_int_equal(get(other, buf, sizeof buf), 5);
        assert_memory_equal(buf, "keep\n", 5);
        break;
    case K_FIFO: assert_true(S_ISFIFO(st.st_mode)); break;
    case K_DIR: assert_true(S_ISDIR(st.st_mode)); break;
    case K_READONLY:
        assert_true(S_ISREG(st.st_mode));
        assert_int_equal(get(p, buf, sizeof buf), 5);
        assert_memory_equal(buf, "keep\n", 5);
        break;
    case K_CHARDEV: assert_true(S_ISCHR(st.st_mode)); break;
    }
}

static void saves_replace_only_regular_files(void **unused)
{
    (void)unused;
    static const kind kinds[] = {K_SYMLINK, K_FIFO, K_DIR, K_READONLY, K_CHARDEV};
    static const char *names[] = {"symlink", "fifo", "dir", "read-only", "char device"};
    uint8_t img[40];
    memset(img, 0x3C, sizeof img);
    for (int obj = 0; obj < 2; obj++) { /* the configuration, the weights */
        for (unsigned i = 0; i < sizeof kinds / sizeof kinds[0]; i++) {
            if (kinds[i] == K_CHARDEV && geteuid() != 0) {
                print_message("(not root: no device node to test)\n");
                continue;
            }
            if (make(kinds[i], cfg) != 0) fail_msg("cannot make a %s: %s", names[i],
                                                   strerror(errno));
            int r;
            if (obj == 0) {
                hal_linux_config_path(cfg);
                r = save_config(img, sizeof img);
            } else {
                hal_linux_weights_path(cfg);
                r = save_weights(img, sizeof img);
            }
            if (r != -1) fail_msg("%s: a save over a %s succeeded",
                                  obj == 0 ? "config" : "weights", names[i]);
            still_there(kinds[i], cfg);
            char tmp[160];
            snprintf(tmp, sizeof tmp, "%s.tmp", cfg);
            assert_int_equal(access(tmp, F_OK), -1); /* no temporary left */
            chmod(cfg, 0600);
            if (kinds[i] == K_DIR) assert_int_equal(rmdir(cfg), 0);
            else assert_int_equal(unlink(cfg), 0);
            unlink(other);
        }
    }
    /* a regular writable file is replaced, keeping to the atomic write */
    hal_linux_config_path(cfg);
    put(cfg, "old", 3);
    assert_int_equal(save_config(img, sizeof img), 0);
    uint8_t got[64];
    assert_int_equal(get(cfg, got, sizeof got), sizeof img);
}

/* A link at the temporary's name (left there, or planted) is not written
 * through: its target keeps its bytes, the save makes its own file. */
static void temporary_not_through_a_link(void **unused)
{
    (void)unused;
    char tmp[160];
    snprintf(tmp, sizeof tmp, "%s.tmp", cfg);
    put(other, "victim", 6);
    assert_int_equal(symlink("other", tmp), 0);
    uint8_t img[32], got[64];
    memset(img, 0x11, sizeof img);
    hal_linux_weights_path(cfg);
    assert_int_equal(save_weights(img, sizeof img), 0);
    assert_int_equal(get(other, got, sizeof got), 6);
    assert_memory_equal(got, "victim", 6);
    assert_int_equal(hal_weights_load(got, sizeof got), (int32_t)sizeof img);
    assert_memory_equal(got, img, sizeof img);
    struct stat st;
    assert_int_equal(lstat(cfg, &st), 0);
    assert_true(S_ISREG(st.st_mode));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(config_of_exactly_the_size, setup, teardown),
        cmocka_unit_test_setup_teardown(long_path_not_cut, setup, teardown),
        cmocka_unit_test_setup_teardown(saves_replace_only_regular_files, setup, teardown),
        cmocka_unit_test_setup_teardown(temporary_not_through_a_link, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
