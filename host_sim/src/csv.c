#include "csv.h"

#include <errno.h>
#include <float.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#define MAX_COLS PLUMB_CSV_MAX_COLS
#define BLOCK 65536u

static void fail(char *err, size_t len, const char *path, size_t line, const char *fmt, ...)
    __attribute__((format(printf, 5, 6)));

static void fail(char *err, size_t len, const char *path, size_t line, const char *fmt, ...)
{
    char msg[320];
    va_list ap;
    va_start(ap, fmt);
    (void)vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (line > 0)
        (void)snprintf(err, len, "%s:%zu: %s", path, line, msg);
    else
        (void)snprintf(err, len, "%s: %s", path, msg);
}

/* ---- lines, bounded: a block buffer and one line buffer, whatever the file ---- */

typedef struct {
    FILE *f;
    char *block;
    size_t pos, end;
    int eof;
} line_reader;

enum { LINE_OK = 1, LINE_EOF = 0, LINE_TOO_LONG = -1, LINE_READ_ERROR = -2 };

/* The next line into `line` (cap bytes: at most cap - 1 before the '\n'),
 * NUL-terminated, without its '\n'; *len is its length (NUL bytes inside
 * it are kept, for the caller to find), *eol whether a '\n' ended it (a
 * last line without one counts). */
static int next_line(line_reader *r, char *line, size_t cap, size_t *len, int *eol)
{
    size_t n = 0;
    int any = 0;
    *eol = 0;
    for (;;) {
        if (r->pos == r->end) {
            if (r->eof) break;
            r->end = fread(r->block, 1, BLOCK, r->f);
            r->pos = 0;
            if (r->end == 0) {
                if (ferror(r->f)) return LINE_READ_ERROR;
                r->eof = 1;
                break;
            }
        }
        any = 1;
        const char *p = r->block + r->pos;
        const char *nl = memchr(p, '\n', r->end - r->pos);
        const size_t chunk = nl ? (size_t)(nl - p) : r->end - r->pos;
        if (chunk > cap - 1 - n) return LINE_TOO_LONG;
        memcpy(line + n, p, chunk);
        n += chunk;
        r->pos += chunk;
        if (nl) {
            r->pos++;
            *eol = 1;
            break;
        }
    }
    if (!any) return LINE_EOF;
    line[n] = '\0';
    *len = n;
    return LINE_OK;
}

/* Split line in place at commas; trims spaces and a trailing CR. */
static int split(char *line, char *fields[], int max)
{
    int n = 0;
    char *p = line;
    size_t l = strlen(line);
    while (l > 0 && (line[l - 1] == '\n' || line[l - 1] == '\r')) line[--l] = '\0';
    for (;;) {
        if (n == max) return -1;
        while (*p == ' ' || *p == '\t') p++;
        fields[n++] = p;
        char *c = strchr(p, ',');
        char *end = c ? c : p + strlen(p);
        while (end > p && (end[-1] == ' ' || end[-1] == '\t')) end--;
        if (c == NULL) {
            *end = '\0';
            break;
        }
        *end = '\0';
        p = c + 1;
    }
    return n;
}

/* A finite double: a subnormal (strtod's ERANGE on underflow) is one. */
static int parse_num(const char *s, double *v)
{
    char *end;
    errno = 0;
    *v = strtod(s, &end);
    return end != s && *end == '\0' && isfinite(*v);
}

static int parse_code(const char *s, int32_t *v)
{
    char *end;
    errno = 0;
    const long x = strtol(s, &end, 10);
    if (end == s || *end != '\0' || errno == ERANGE || x < -8388608L || x > 8388607L) return 0;
    *v = (int32_t)x;
    return 1;
}

/* A number the estimators (float32) can hold: 0, or -1 with a message. */
static int parse_f32(const char *s, double *v, const char *col, char *err, size_t errlen,
                     const char *path, size_t lineno)
{
    if (!parse_num(s, v)) {
        fail(err, errlen, path, lineno, "%s is not a finite number: '%.64s'", col, s);
        return -1;
    }
    /* finite as float32: rounds to at most FLT_MAX (below FLT_MAX + half its ulp) */
    if (!(fabs(*v) < 0x1.ffffffp+127)) {
        fail(err, errlen, path, lineno,
             "%s %.64s is outside the float32 range (largest magnitude %.9g)", col, s,
             (double)FLT_MAX);
        return -1;
    }
    return 0;
}

static int grow(recording *r, size_t *cap, int truth, int codes)
{
    size_t nc = *cap ? *cap * 2 : 4096;
    double *t = realloc(r->t, nc * sizeof *t);
    if (t == NULL) return -1;
    r->t = t;
    double *a = realloc(r->angle, nc * sizeof *a);
    if (a == NULL) return -1;
    r->angle = a;
    if (codes) {
        int32_t *c = realloc(r->code, nc * sizeof *c);
        if (c == NULL) return -1;
        r->code = c;
    }
    if (truth) {
        float *tr = realloc(r->truth, 3 * nc * sizeof *tr);
        if (tr == NULL) return -1;
        r->truth = tr;
    }
    *cap = nc;
    return 0;
}

/* A line as read: refused when too long, unreadable or holding a NUL byte. */
static int check_line(int got, const char *line, size_t len, const char *path, size_t lineno,
                      char *err, size_t errlen, int *io_errno)
{
    if (got == LINE_TOO_LONG) {
        fail(err, errlen, path, lineno, "line longer than %u bytes (the limit, its line end "
             "included)", PLUMB_CSV_MAX_LINE);
        return -1;
    }
    if (got == LINE_READ_ERROR) {
        fail(err, errlen, path, lineno, "read error: %s", strerror(*io_errno));
        return -1;
    }
    const char *nul = got == LINE_OK ? memchr(line, '\0', len) : NULL;
    if (nul != NULL) {
        fail(err, errlen, path, lineno,
             "NUL byte at byte %zu of the line (a binary or UTF-16 file?)",
             (size_t)(nul - line) + 1u);
        return -1;
    }
    return 0;
}

int recording_read(const char *path, recording *rec, char *err, size_t errlen)
{
    memset(rec, 0, sizeof *rec);
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        fail(err, errlen, path, 0, "cannot open: %s", strerror(errno));
        return -1;
    }
    line_reader rd = {.f = f, .block = malloc(BLOCK)};
    char *line = malloc(PLUMB_CSV_MAX_LINE);
    size_t len = 0, lineno = 1, cap = 0;
    int eol = 0;
    char *fields[MAX_COLS];
    int rc = -1;
    if (rd.block == NULL || line == NULL) {
        fail(err, errlen, path, 0, "out of memory");
        goto out;
    }

    errno = 0;
    int got = next_line(&rd, line, PLUMB_CSV_MAX_LINE, &len, &eol);
    int io_errno = errno;
    char *head = line;
    if (got == LINE_OK) {
        /* a byte order mark: UTF-8's is skipped, UTF-16's (either order) refused */
        const unsigned char *u = (const unsigned char *)line;
        if (len >= 2 && ((u[0] == 0xFF && u[1] == 0xFE) || (u[0] == 0xFE && u[1] == 0xFF))) {
            fail(err, errlen, path, 1, "UTF-16 text (byte order mark %02X %02X): save the file "
                 "as UTF-8 or ASCII", u[0], u[1]);
            goto out;
        }
        if (len >= 3 && u[0] == 0xEF && u[1] == 0xBB && u[2] == 0xBF) {
            head = line + 3;
            len -= 3;
        }
    }
    if (check_line(got, head, len, path, 1, err, errlen, &io_errno) != 0) goto out;
    if (got == LINE_EOF) {
        fail(err, errlen, path, 1, "empty file: expected a header line");
        goto out;
    }
    int ncols = split(head, fields, MAX_COLS);
    if (ncols < 0) {
        fail(err, errlen, path, 1, "more than %d columns", MAX_COLS);
        goto out;
    }
    static const char *const known[] = {"t_s", "code", "angle_rad", "true_alpha_r",
                                        "true_alpha_c", "true_alpha_s"};
    int col[6] = {-1, -1, -1, -1, -1, -1};
    for (int i = 0; i < ncols; i++)
        for (int k = 0; k < 6; k++) {
            if (strcmp(fields[i], known[k]) != 0) continue;
            if (col[k] >= 0) {
                fail(err, errlen, path, 1, "column %s appears twice (columns %d and %d)",
                     known[k], col[k] + 1, i + 1);
                goto out;
            }
            col[k] = i;
        }
    const int ct = col[0], ck = col[1], ca = col[2], cr = col[3], cc = col[4], cs = col[5];
    if (ct < 0 || (ca < 0 && ck < 0)) {
        fail(err, errlen, path, 1, "header lacks the required column %s",
             ct < 0 ? "t_s" : "angle_rad (or code)");
        goto out;
    }
    const int truth = cr >= 0 && cc >= 0 && cs >= 0;

    for (;;) {
        errno = 0;
        got = next_line(&rd, line, PLUMB_CSV_MAX_LINE, &len, &eol);
        io_errno = errno;
        if (got == LINE_EOF) break;
        lineno++;
        if (check_line(got, line, len, path, lineno, err, errlen, &io_errno) != 0) goto out;
        if (eol && strspn(line, "\r") == len) {
            /* A blank line is allowed only at the very end: CR and LF only after it. */
            for (;;) {
                errno = 0;
                got = next_line(&rd, line, PLUMB_CSV_MAX_LINE, &len, &eol);
                io_errno = errno;
                if (got == LINE_EOF) break;
                lineno++;
                if (check_line(got, line, len, path, lineno, err, errlen, &io_errno) != 0)
                    goto out;
                if (strspn(line, "\r") != len) {
                    fail(err, errlen, path, lineno, "data after a blank line (a blank line is "
                         "allowed only at the end)");
                    goto out;
                }
            }
            break;
        }
        int n = split(line, fields, MAX_COLS);
        if (n != ncols) {
            fail(err, errlen, path, lineno, "%d fields, the header has %d", n < 0 ? MAX_COLS : n,
                 ncols);
            goto out;
        }
        if (rec->n == cap && grow(rec, &cap, truth, ck >= 0) != 0) {
            fail(err, errlen, path, lineno, "out of memory");
            goto out;
        }
        double v;
        if (!parse_num(fields[ct], &v)) {
            fail(err, errlen, path, lineno, "t_s is not a finite number: '%.64s'", fields[ct]);
            goto out;
        }
        if (rec->n > 0 && !(v > rec->t[rec->n - 1])) {
            fail(err, errlen, path, lineno, "t_s does not increase: %.17g after %.17g", v,
                 rec->t[rec->n - 1]);
            goto out;
        }
        rec->t[rec->n] = v;
        if (ca >= 0 && parse_f32(fields[ca], &v, "angle_rad", err, errlen, path, lineno) != 0)
            goto out;
        rec->angle[rec->n] = ca >= 0 ? v : (double)NAN;
        if (ck >= 0 && !parse_code(fields[ck], &rec->code[rec->n])) {
            fail(err, errlen, path, lineno,
                 "code is not an integer in -8388608..8388607: '%.64s'", fields[ck]);
            goto out;
        }
        if (truth) {
            const int cols[3] = {cr, cc, cs};
            for (int k = 0; k < 3; k++) {
                if (parse_f32(fields[cols[k]], &v, known[3 + k], err, errlen, path, lineno) != 0)
                    goto out;
                rec->truth[3 * rec->n + (size_t)k] = (float)v;
            }
        }
        rec->n++;
    }
    if (rec->n < 2) {
        fail(err, errlen, path, 0, "needs at least 2 data rows, has %zu", rec->n);
        goto out;
    }
    rec->dt = (rec->t[rec->n - 1] - rec->t[0]) / (double)(rec->n - 1);
    if (!isfinite(rec->dt)) {
        fail(err, errlen, path, 0, "t_s spans %.17g .. %.17g: more than a double holds",
             rec->t[0], rec->t[rec->n - 1]);
        goto out;
    }
    for (size_t i = 1; i < rec->n; i++) {
        const double step = rec->t[i] - rec->t[i - 1];
        if (!(fabs(step - rec->dt) <= 1e-6 * rec->dt)) { /* also an infinite step */
            /* data row i is file line i + 2 */
            fail(err, errlen, path, i + 2,
                 "t_s spacing %.9g s differs from the mean %.9g s by more than 1e-6 relative",
                 step, rec->dt);
            goto out;
        }
    }
    rc = 0;
out:
    free(line);
    free(rd.block);
    (void)fclose(f);
    if (rc != 0) recording_free(rec);
    return rc;
}

void recording_free(recording *rec)
{
    free(rec->t);
    free(rec->angle);
    free(rec->code);
    free(rec->truth);
    memset(rec, 0, sizeof *rec);
}
