/*
 * A recording file in a fresh temporary folder for each test (cmocka
 * setup/teardown), shared by the CSV reader's regression tests: `path` is
 * the file the test writes, `dir` its folder; both removed afterwards.
 */
#ifndef PLUMB_TMP_RECORDING_H
#define PLUMB_TMP_RECORDING_H

#include <stdio.h>
#include <stdlib.h>
#include <unistd.h>

static char dir[64], path[128];

static int setup(void **unused)
{
    (void)unused;
    snprintf(dir, sizeof dir, "/tmp/plumb-csv-XXXXXX");
    assert_non_null(mkdtemp(dir));
    snprintf(path, sizeof path, "%s/rec.csv", dir);
    return 0;
}

static int teardown(void **unused)
{
    (void)unused;
    unlink(path);
    rmdir(dir);
    return 0;
}

#endif
