#include "csv.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdlib.h>
#include <string.h>

#define MAX_COLS 64

static void fail(char *err, size_t len, const char *path, size_t line, const char *fmt, ...)
{
    char msg[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(msg, sizeof msg, fmt, ap);
    va_end(ap);
    if (line > 0)
        snprintf(err, len, "%s:%zu: %s", path, line, msg);
    else
        snprintf(err, len, "%s: %s", path, msg);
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

static int parse_num(const char *s, double *v)
{
    char *end;
    errno = 0;
    *v = strtod(s, &end);
    return end != s && *end == '\0' && errno != ERANGE && isfinite(*v);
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

int recording_read(const char *path, recording *rec, char *err, size_t errlen)
{
    memset(rec, 0, sizeof *rec);
    FILE *f = fopen(path, "r");
    if (f == NULL) {
        fail(err, errlen, path, 0, "cannot open: %s", strerror(errno));
        return -1;
    }
    char *line = NULL;
    size_t linecap = 0, lineno = 0, cap = 0;
    char *fields[MAX_COLS];
    int rc = -1;

    if (getline(&line, &linecap, f) < 0) {
        fail(err, errlen, path, 1, "empty file: expected a header line");
        goto out;
    }
    lineno = 1;
    int ncols = split(line, fields, MAX_COLS);
    if (ncols < 0) {
        fail(err, errlen, path, 1, "more than %d columns", MAX_COLS);
        goto out;
    }
    int ct = -1, ca = -1, cr = -1, cc = -1, cs = -1, ck = -1;
    for (int i = 0; i < ncols; i++) {
        if (!strcmp(fields[i], "t_s")) ct = i;
        else if (!strcmp(fields[i], "code")) ck = i;
        else if (!strcmp(fields[i], "angle_rad")) ca = i;
        else if (!strcmp(fields[i], "true_alpha_r")) cr = i;
        else if (!strcmp(fields[i], "true_alpha_c")) cc = i;
        else if (!strcmp(fields[i], "true_alpha_s")) cs = i;
    }
    if (ct < 0 || (ca < 0 && ck < 0)) {
        fail(err, errlen, path, 1, "header lacks the required column %s",
             ct < 0 ? "t_s" : "angle_rad (or code)");
        goto out;
    }
    const int truth = cr >= 0 && cc >= 0 && cs >= 0;

    ssize_t got;
    while ((got = getline(&line, &linecap, f)) >= 0) {
        lineno++;
        if (got == 0 || line[0] == '\n' || (line[0] == '\r' && line[1] == '\n')) {
            /* A blank line is allowed only at the very end. */
            int c;
            while ((c = fgetc(f)) == '\n' || c == '\r') {}
            if (c != EOF) {
                fail(err, errlen, path, lineno, "blank line inside the data");
                goto out;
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
            fail(err, errlen, path, lineno, "t_s is not a finite number: '%s'", fields[ct]);
            goto out;
        }
        rec->t[rec->n] = v;
        if (ca >= 0 && !parse_num(fields[ca], &v)) {
            fail(err, errlen, path, lineno, "angle_rad is not a finite number: '%s'", fields[ca]);
            goto out;
        }
        rec->angle[rec->n] = ca >= 0 ? v : (double)NAN;
        if (ck >= 0 && !parse_code(fields[ck], &rec->code[rec->n])) {
            fail(err, errlen, path, lineno,
                 "code is not an integer in -8388608..8388607: '%s'", fields[ck]);
            goto out;
        }
        if (truth) {
            const int cols[3] = {cr, cc, cs};
            static const char *names[3] = {"true_alpha_r", "true_alpha_c", "true_alpha_s"};
            for (int k = 0; k < 3; k++) {
                if (!parse_num(fields[cols[k]], &v)) {
                    fail(err, errlen, path, lineno, "%s is not a finite number: '%s'", names[k],
                         fields[cols[k]]);
                    goto out;
                }
                rec->truth[3 * rec->n + (size_t)k] = (float)v;
            }
        }
        rec->n++;
    }
    if (ferror(f)) {
        fail(err, errlen, path, lineno, "read error: %s", strerror(errno));
        goto out;
    }
    if (rec->n < 2) {
        fail(err, errlen, path, 0, "needs at least 2 data rows, has %zu", rec->n);
        goto out;
    }
    rec->dt = (rec->t[rec->n - 1] - rec->t[0]) / (double)(rec->n - 1);
    if (!(rec->dt > 0.0)) {
        fail(err, errlen, path, 3, "t_s does not increase");
        goto out;
    }
    for (size_t i = 1; i < rec->n; i++) {
        const double step = rec->t[i] - rec->t[i - 1];
        if (fabs(step - rec->dt) > 1e-6 * rec->dt) {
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
    fclose(f);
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
