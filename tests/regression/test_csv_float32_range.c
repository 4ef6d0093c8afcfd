/*
 * Issue 11, item 2 (the recording part): values valid in double but not in
 * float32 passed the recording reader's validation.
 *
 * How it showed: an angle_rad of 1e39 in a recording was accepted (exit 0);
 * it reaches the estimators as (float)1e39 = inf, and the output had
 * NaN/infinite estimates (the issue saw thousands of rows with valid = 1;
 * the estimators have since learnt to restart on a non-finite sample, so on
 * this tree it was one NaN row, still exit 0). A truth column of 1e39 was
 * accepted the same way and trained on as inf.
 *
 * The fix: host_sim/src/csv.c checks angle_rad and the truth columns
 * (true_alpha_r, true_alpha_c, true_alpha_s), which the estimators take as
 * float32, against the float32 range: |x| <= FLT_MAX (3.40282347e+38), else
 * "FILE:LINE: COLUMN X is outside the float32 range", exit 3. t_s stays a
 * double (the spacing is computed in double); codes are checked as 24-bit.
 */
#include <float.h>
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <cmocka.h>

#include "csv.h"

#include "tmp_recording.h" /* dir, path, setup, teardown */

/* 600 rows at 1 kHz; row `at` gets `angle` and `truth` (NULL: ordinary) */
static void put(int at, const char *angle, const char *truth)
{
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs("t_s,angle_rad,true_alpha_r,true_alpha_c,true_alpha_s\n", f);
    for (int i = 0; i < 600; i++)
        fprintf(f, "%.3f,%s,%s,0,0\n", i * 0.001, i == at && angle ? angle : "0.001",
                i == at && truth ? truth : "0.001");
    assert_int_equal(fclose(f), 0);
}

static void expect_refused(const char *want)
{
    recording rec;
    char err[512], full[640];
    assert_int_equal(recording_read(path, &rec, err, sizeof err), -1);
    snprintf(full, sizeof full, "%s:%s", path, want);
    if (strstr(err, full) == NULL) fail_msg("message '%s', expected '%s'", err, full);
}

static void expect_accepted(void)
{
    recording rec;
    char err[512] = "";
    if (recording_read(path, &rec, err, sizeof err) != 0) fail_msg("refused: %s", err);
    assert_int_equal(rec.n, 600);
    recording_free(&rec);
}

static void angle_beyond_float32_refused(void **unused)
{
    (void)unused;
    put(300, "1e39", NULL); /* data row 300 is file line 302 */
    expect_refused("302: angle_rad 1e39 is outside the float32 range");
    put(7, "-3.5e38", NULL);
    expect_refused("9: angle_rad -3.5e38 is outside the float32 range");
    put(0, "1e308", NULL);
    expect_refused("2: angle_rad 1e308 is outside the float32 range");
}

static void truth_beyond_float32_refused(void **unused)
{
    (void)unused;
    put(300, NULL, "1e39");
    expect_refused("302: true_alpha_r 1e39 is outside the float32 range");
    put(12, NULL, "-1e300");
    expect_refused("14: true_alpha_r -1e300 is outside the float32 range");
}

static void float32_extremes_accepted(void **unused)
{
    (void)unused;
    char big[64];
    snprintf(big, sizeof big, "%.9g", (double)FLT_MAX); /* 3.40282347e+38, <= FLT_MAX */
    put(300, big, big);
    expect_accepted();
    put(300, "-3.4028234e38", "1e-50"); /* tiny: zero as float32, finite */
    expect_accepted();
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test_setup_teardown(angle_beyond_float32_refused, setup, teardown),
        cmocka_unit_test_setup_teardown(truth_beyond_float32_refused, setup, teardown),
        cmocka_unit_test_setup_teardown(float32_extremes_accepted, setup, teardown),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
