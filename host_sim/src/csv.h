/* Reading recording CSV files (see docs/formats.md). */
#ifndef PLUMB_HOSTSIM_CSV_H
#define PLUMB_HOSTSIM_CSV_H

#include <stddef.h>
#include <stdint.h>
#include <stdio.h>

/** Longest line accepted, in bytes, its line end included (a longer line is
 *  refused naming it; the reader's memory is this, not the line's). */
#define PLUMB_CSV_MAX_LINE 65536u
/** Most columns in the header (and so in every row). */
#define PLUMB_CSV_MAX_COLS 64

typedef struct {
    double *t;          /**< t_s */
    double *angle;      /**< angle_rad (NaN when the file has only codes) */
    int32_t *code;      /**< the `code` column (ADC codes) or NULL */
    float *truth;       /**< 3 per row (alpha_r, alpha_c, alpha_s) or NULL */
    size_t n;           /**< rows */
    double dt;          /**< (t_last - t_first) / (n - 1) */
} recording;

/**
 * Read a whole recording. Returns 0, or -1 with a message in err
 * ("FILE:LINE: what"). Checks (docs/formats.md): a UTF-8 byte order mark
 * is skipped, UTF-16 refused; every line at most PLUMB_CSV_MAX_LINE bytes
 * and free of NUL bytes; the header has t_s and angle_rad or code, none of
 * the known columns twice, at most PLUMB_CSV_MAX_COLS columns; every row
 * has as many fields as the header; every needed field is a finite number
 * (subnormals included), angle_rad and the truth columns within the
 * float32 range (rounding to at most FLT_MAX in magnitude), code a signed
 * 24-bit ADC code (an integer in -8388608..8388607); at least 2 rows; t_s strictly
 * increasing, its span finite, with uniform spacing within 1e-6 relative.
 */
int recording_read(const char *path, recording *rec, char *err, size_t errlen);
void recording_free(recording *rec);

#endif
