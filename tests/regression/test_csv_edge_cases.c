/*
 * Issue 11, item 6: CSV edge cases of the recording reader
 * (host_sim/src/csv.c, recording_read, the input of `plumb-hostsim offline`).
 *
 * How it showed: no limit on line length (a 2 GB line took 2.3 GB of memory
 * before failing); a duplicate t_s column silently used the last one; a NUL
 * byte silently cut a row (what followed it on the line was dropped); a
 * UTF-8 byte order mark gave "header lacks the required column t_s"; 1e-320
 * (a subnormal, finite) was called "not a finite number" (strtod's ERANGE
 * on underflow taken for an error).
 *
 * The fix: lines are read through one block buffer into one line buffer of
 * PLUMB_CSV_MAX_LINE bytes (64 KiB, the line end included); a longer line
 * is refused naming it, after reading at most that much of it. A known
 * column (t_s, angle_rad, code, true_alpha_*) twice in the header is
 * refused naming both columns; a NUL byte is refused naming the line and
 * the byte; a UTF-8 BOM is skipped, a UTF-16 one refused with its own
 * message; a subnormal is a finite number (only an overflow or a non-number
 * is refused). Each error is "FILE:LINE: what", exit 3 in the simulator
 * (docs/formats.md).
 */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cmocka.h>

#include "csv.h"

/* the documented limit (docs/formats.md): 64 KiB a line, its line end included */
#define LIMIT 65536u
#ifdef PLUMB_CSV_MAX_LINE
_Static_assert(PLUMB_CSV_MAX_LINE == LIMIT, "the line limit is documented as 65536 bytes");
#endif

#include "tmp_recording.h" /* dir, path, setup, teardown */

static void put(const void *data, size_t n)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    assert_int_equal(fwrite(data, 1, n, f), n);
    assert_int_equal(fclose(f), 0);
}

/* rows 0..n-1 at 1 ms, after `head` (no line end) */
static void put_rows(const char *prefix, size_t plen, const char *head, int n)
{
    static char buf[1 << 16];
    size_t len = 0;
    memcpy(buf, prefix, plen);
    len = plen;
    len += (size_t)snprintf(buf + len, sizeof buf - len, "%s\n", head);
    for (int i = 0; i < n; i++)
        len += (size_t)snprintf(buf + len, sizeof buf - len, "%.3f,0.001\n", i * 0.001);
    put(buf, len);
}

/* refused, with `want` (after "FILE:") in the message */
static void refused(const char *want)
{
    recording rec;
    char err[512], full[640];
    assert_int_equal(recording_read(path, &rec, err, sizeof err), -1);
    snprintf(full, sizeof full, "%s:%s", path, want);
    if (strstr(err, full) == NULL) fail_msg("message '%s', expected '%s'", err, full);
    assert_null(rec.t);
}

static void bom_is_skipped(void **unused)
{
    (void)unused;
    put_rows("\xEF\xBB\xBF", 3, "t_s,angle_rad", 10);
    recording rec;
    char err[512] = "";
    if (recording_read(path, &rec, err, sizeof err) != 0) fail_msg("BOM refused: %s", err);
    assert_int_equal(rec.n, 10);
    assert_true(rec.t[9] == 0.009);
    recording_free(&rec);
    /* UTF-16 (little and big endian): its own message, not "lacks t_s" */
    put_rows("\xFF\xFE", 2, "t_s,angle_rad", 3);
    refused("1: UTF-16 text (byte order mark FF FE)");
    put_rows("\xFE\xFF", 2, "t_s,angle_rad", 3);
    refused("1: UTF-16 text (byte order mark FE FF)");
}

static void duplicate_column_refused(void **unused)
{
    (void)unused;
    static const char a[] = "t_s,angle_rad,t_s\n0,0.001,5\n0.001,0.001,6\n0.002,0.001,7\n";
    put(a, sizeof a - 1);
    refused("1: column t_s appears twice (columns 1 and 3)");
    static const char b[] = "angle_rad,t_s,x,angle_rad\n0,0,1,0\n0,1,1,0\n0,2,1,0\n";
    put(b, sizeof b - 1);
    refused("1: column angle_rad appears twice (columns 1 and 4)");
    static const char c[] = "t_s,code,angle_rad,code\n0,1,0,2\n1,1,0,2\n";
    put(c, sizeof c - 1);
    refused("1: column code appears twice (columns 2 and 4)");
    /* other (ignored) columns may repeat */
    static const char d[] = "t_s,x,angle_rad,x\n0,a,0.5,b\n1,a,0.5,b\n";
    put(d, sizeof d - 1);
    recording rec;
    char err[512];
    assert_int_equal(recording_read(path, &rec, err, sizeof err), 0);
    assert_int_equal(rec.n, 2);
    recording_free(&rec);
}

static void nul_byte_refused(void **unused)
{
    (void)unused;
    /* line 3 is "0.001,0.001" then a NUL and more fields: it was cut at the NUL */
    static const char a[] = "t_s,angle_rad\n0,0.001\n0.001,0.001\0,5,6\n0.002,0.001\n";
    put(a, sizeof a - 1);
    refused("3: NUL byte at byte 12 of the line");
    static const char b[] = "t_s,angle_rad\n0,0.001\n\0\n";
    put(b, sizeof b - 1);
    refused("3: NUL byte at byte 1 of the line");
    static const char c[] = "t_s\0,angle_rad\n0,0.001\n1,0\n";
    put(c, sizeof c - 1);
    refused("1: NUL byte at byte 4 of the line");
}

static void subnormal_is_finite(void **unused)
{
    (void)unused;
    static const char a[] = "t_s,angle_rad,true_alpha_r,true_alpha_c,true_alpha_s\n"
                            "0,1e-320,4.9e-324,-1e-310,0\n"
                            "0.001,-1e-320,0,0,1e-45\n";
    put(a, sizeof a - 1);
    recording rec;
    char err[512] = "";
    if (recording_read(path, &rec, err, sizeof err) != 0) fail_msg("subnormal refused: %s", err);
    assert_true(rec.angle[0] == 1e-320 && rec.angle[1] == -1e-320);
    assert_true(rec.truth[0] == 0.0f); /* as float32: zero, finite */
    recording_free(&rec);
    /* beyond the double range: still not a finite number */
    static const char b[] = "t_s,angle_rad\n0,1e-320\n0.001,1e999\n";
    put(b, sizeof b - 1);
    refused("3: angle_rad is not a finite number: '1e999'");
}

static void long_line_refused(void **unused)
{
    (void)unused;
    /* a line of exactly the limit (its '\n' included) is read, one byte
     * more is refused, naming the line */
    const size_t lim = LIMIT;
    char *buf = malloc(3 * lim);
    assert_non_null(buf);
    for (int extra = 0; extra <= 1; extra++) {
        size_t len = (size_t)sprintf(buf, "t_s,angle_rad,note\n0,0,a\n");
        const size_t start = len;
        len += (size_t)sprintf(buf + len, "0.001,0,");
        while (len - start < lim - 1 + (size_t)extra) buf[len++] = 'x';
        buf[len++] = '\n';
        len += (size_t)sprintf(buf + len, "0.002,0,b\n");
        put(buf, len);
        recording rec;
        char err[512] = "";
        const int rc = recording_read(path, &rec, err, sizeof err);
        if (extra == 0) {
            if (rc != 0) fail_msg("a line of %zu bytes refused: %s", lim, err);
            assert_int_equal(rec.n, 3);
            recording_free(&rec);
        } else {
            refused("3: line longer than 65536 bytes");
        }
    }
    free(buf);
}

/* The reader's memory is bounded: an endless line (from a pipe) is refused
 * after reading about the limit of it, not grown until memory runs out. */
static void long_line_bounded(void **unused)
{
    (void)unused;
    int p[2], cnt[2];
    assert_int_equal(pipe(p), 0);
    assert_int_equal(pipe(cnt), 0);
    const pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) { /* the writer: a header, then 64 MiB of one line */
        close(p[0]);
        close(cnt[0]);
        signal(SIGPIPE, SIG_IGN);
        static char chunk[4096];
        memset(chunk, '7', sizeof chunk);
        unsigned long long sent = 0;
        const char head[] = "t_s,angle_rad\n0,";
        if (write(p[1], head, sizeof head - 1) > 0) sent += sizeof head - 1;
        for (int i = 0; i < 16384; i++) {
            const ssize_t w = write(p[1], chunk, sizeof chunk);
            if (w <= 0) break;
            sent += (unsigned long long)w;
        }
        close(p[1]);
        if (write(cnt[1], &sent, sizeof sent) != (ssize_t)sizeof sent) _exit(2);
        _exit(0);
    }
    close(p[1]);
    close(cnt[1]);
    char fdpath[64], err[512] = "";
    snprintf(fdpath, sizeof fdpath, "/dev/fd/%d", p[0]);
    recording rec;
    const int rc = recording_read(fdpath, &rec, err, sizeof err);
    close(p[0]); /* the writer sees EPIPE from here on */
    unsigned long long sent = 0;
    assert_int_equal(read(cnt[0], &sent, sizeof sent), (ssize_t)sizeof sent);
    close(cnt[0]);
    int status;
    assert_int_equal(waitpid(pid, &status, 0), pid);
    assert_int_equal(rc, -1);
    if (strstr(err, ":2: line longer than 65536 bytes") == NULL) fail_msg("message '%s'", err);
    /* the reader took the limit, a block and what the pipe buffered: far
     * below the 64 MiB offered */
    if (sent > 4u * 1024u * 1024u) fail_msg("the reader took %llu bytes of the line", sent);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(bom_is_skipped, setup, teardown),
        cmocka_unit_test_setup_teardown(duplicate_column_refused, setup, teardown),
        cmocka_unit_test_setup_teardown(nul_byte_refused, setup, teardown),
        cmocka_unit_test_setup_teardown(subnormal_is_finite, setup, teardown),
        cmocka_unit_test_setup_teardown(long_line_refused, setup, teardown),
        cmocka_unit_test_setup_teardown(long_line_bounded, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
