/*
 * fuzz_csv: the host simulator's recording CSV reader (host_sim/src/csv.c,
 * recording_read), the input of `plumb-hostsim offline`.
 *
 * Feeds: the first byte picks a mode. Modes 0..2: the rest of the input is
 * the file, as it is (any bytes). Mode 3: the rest describes a well-formed
 * recording (columns, line endings, spacing, the values) that the harness
 * writes the way plumb-gen does (%.17g).
 *
 * Properties:
 *  - it returns 0 or -1; -1 leaves an error that names the file
 *    ("PATH:LINE: what" or "PATH: what", cut to the buffer, always
 *    terminated) and an empty recording (all NULL / 0); no leak either way;
 *  - what it accepts obeys docs/formats.md: at least 2 rows, dt > 0, every
 *    t_s finite and within 1e-6 relative of the mean spacing, angle_rad
 *    finite (NaN only when the file has no angle_rad column), codes in
 *    -8388608..8388607, truth arrays present exactly with all three truth
 *    columns;
 *  - an independent reading of an accepted file (no NUL bytes) finds the
 *    same rows and values: as many rows as data lines before the blank end,
 *    t_s, angle_rad and code of each equal to strtod / strtol of the field;
 *  - mode 3: a well-formed file is accepted and read back exactly (doubles
 *    bit for bit, codes, truth as float);
 *  - accepted truth values are finite as the float32 they are stored as
 *    (PLUMB_FUZZ_CSV_TRUTH_FINITE=0 holds this one back).
 */
#include <errno.h>
#include <math.h>

#include "csv.h"
#include "fuzz_common.h"

static char path[4200];

/* ---- an independent reading of an accepted file --------------------------- */

#define MAXF 64

/* fields of one line (NUL-free, without its '\n'), as the format says:
 * comma-separated, spaces and tabs around a field ignored, CRs at the end of
 * the line ignored. The fields point into buf (len + 1 bytes). */
static int fields_of(const char *line, size_t len, char *buf, char *out[MAXF + 1], int *nf)
{
    while (len > 0 && line[len - 1] == '\r') len--;
    memcpy(buf, line, len);
    buf[len] = '\0';
    int n = 0;
    size_t i = 0;
    for (;;) {
        if (n > MAXF) return -1;
        size_t s = i;
        while (i < len && buf[i] != ',') i++;
        size_t a = s, b = i;
        while (a < b && (buf[a] == ' ' || buf[a] == '\t')) a++;
        while (b > a && (buf[b - 1] == ' ' || buf[b - 1] == '\t')) b--;
        const int last = i >= len;
        buf[b] = '\0';
        out[n++] = buf + a;
        if (last) break;
        i++; /* the comma */
    }
    *nf = n;
    return 0;
}

static void oracle(const uint8_t *d, size_t n, const recording *rec)
{
    if (memchr(d, '\0', n) != NULL) return; /* the reader stops a line at a NUL: not modelled */
    char *f[MAXF + 1];
    char *buf = malloc(n + 1), *hbuf = malloc(n + 1);
    FUZZ_CHECK(buf != NULL && hbuf != NULL);
    size_t at = 0, row = 0;
    int header = 1, ct = -1, ca = -1, ck = -1, ncols = 0;
    while (at < n) {
        const uint8_t *nl = memchr(d + at, '\n', n - at);
        size_t len = nl ? (size_t)(nl - (d + at)) : n - at;
        const char *line = (const char *)d + at;
        at += len + (nl ? 1 : 0);
        if (header) {
            if (len >= 3 && memcmp(line, "\xEF\xBB\xBF", 3) == 0) { /* a UTF-8 byte order mark */
                line += 3;
                len -= 3;
            }
            FUZZ_CHECK(fields_of(line, len, hbuf, f, &ncols) == 0);
            for (int i = 0; i < ncols; i++) {
                if (!strcmp(f[i], "t_s")) ct = i;
                else if (!strcmp(f[i], "angle_rad")) ca = i;
                else if (!strcmp(f[i], "code")) ck = i;
            }
            FUZZ_CHECK(ct >= 0 && (ca >= 0 || ck >= 0), "accepted without t_s and angle_rad/code");
            FUZZ_CHECK((ck >= 0) == (rec->code != NULL));
            header = 0;
            continue;
        }
        if (nl != NULL && strspn(line, "\r") >= len) { /* empty, or CRs only */
            /* the blank end: only CR and LF may follow */
            for (size_t i = at; i < n; i++)
                FUZZ_CHECK(d[i] == '\r' || d[i] == '\n', "accepted with data after a blank line");
            break;
        }
        int nf = 0;
        FUZZ_CHECK(fields_of(line, len, buf, f, &nf) == 0);
        FUZZ_CHECK(nf == ncols, "row %zu: %d fields, header %d", row, nf, ncols);
        FUZZ_CHECK(row < rec->n, "more data lines than rows read");
        char *end;
        const double t = strtod(f[ct], &end);
        FUZZ_CHECK(*end == '\0' && memcmp(&t, &rec->t[row], sizeof t) == 0, "row %zu: t_s '%s'",
                   row, f[ct]);
        if (ca >= 0) {
            const double a = strtod(f[ca], &end);
            FUZZ_CHECK(*end == '\0' && memcmp(&a, &rec->angle[row], sizeof a) == 0,
                       "row %zu: angle_rad '%s'", row, f[ca]);
        }
        if (ck >= 0) {
            const long c = strtol(f[ck], &end, 10);
            FUZZ_CHECK(*end == '\0' && c == rec->code[row], "row %zu: code '%s'", row, f[ck]);
        }
        row++;
    }
    FUZZ_CHECK(row == rec->n, "%zu data lines, %zu rows read", row, rec->n);
    free(buf);
    free(hbuf);
}

/* ---- the contract of an accepted recording --------------------------------- */

static void check_accepted(const recording *r)
{
    FUZZ_CHECK(r->n >= 2 && r->t != NULL && r->angle != NULL);
    FUZZ_CHECK(isfinite(r->dt) && r->dt > 0.0, "dt %g", r->dt);
    for (size_t i = 0; i < r->n; i++) {
        FUZZ_CHECK(isfinite(r->t[i]));
        FUZZ_CHECK(isfinite(r->angle[i]) || (isnan(r->angle[i]) && r->code != NULL));
        if (r->code != NULL)
            FUZZ_CHECK(r->code[i] >= -8388608 && r->code[i] <= 8388607);
        if (r->truth != NULL)
            for (int k = 0; k < 3; k++)
                FUZZ_CHECK_GATED("PLUMB_FUZZ_CSV_TRUTH_FINITE", 1, isfinite(r->truth[3 * i + k]),
                                 "row %zu: truth %d is %g as float32", i, k,
                                 (double)r->truth[3 * i + k]);
        if (i > 0)
            FUZZ_CHECK(fabs((r->t[i] - r->t[i - 1]) - r->dt) <= 1e-6 * r->dt, "row %zu spacing",
                       i);
    }
}

static int read_it(const uint8_t *d, size_t n, recording *rec, size_t errlen)
{
    fuzz_write_file(path, d, n);
    char err[300];
    memset(err, 'X', sizeof err);
    const int rc = recording_read(path, rec, err, errlen);
    FUZZ_CHECK(rc == 0 || rc == -1, "rc %d", rc);
    if (rc != 0) {
        FUZZ_CHECK(memchr(err, '\0', errlen) != NULL, "error not terminated");
        FUZZ_CHECK(err[errlen] == 'X', "error written past its buffer");
        const size_t pl = strlen(path) < errlen - 1 ? strlen(path) : errlen - 1;
        FUZZ_CHECK(strncmp(err, path, pl) == 0, "error does not name the file: %s", err);
        FUZZ_CHECK(pl < strlen(path) || err[pl] == ':', "no ':' after the file name: %s", err);
        FUZZ_CHECK(strlen(err) + 1 < errlen || strlen(err) == errlen - 1);
        FUZZ_CHECK(rec->t == NULL && rec->angle == NULL && rec->code == NULL &&
                   rec->truth == NULL && rec->n == 0);
    }
    return rc;
}

/* ---- mode 3: a well-formed recording --------------------------------------- */

static const double dts[] = {1e-3, 1.0 / 3.0, 2.5e-4, 1e-2, 0.1, 1.0 / 1024.0, 5e-6, 1.0};
static const double t0s[] = {0.0, 1.0, 1000.5, -2.0, 0.125, 7e3, -1e-3, 3.0};

static void well_formed(fuzz_in *in)
{
    const uint8_t opt = fuzz_u8(in);
    const int codes = opt & 1, angles = (opt & 2) || !codes, truth = (opt & 4) != 0;
    const int crlf = (opt & 8) != 0, spaces = (opt & 16) != 0, extra = (opt & 32) != 0;
    const int blank_end = (opt & 64) != 0;
    const double dt = dts[fuzz_u8(in) & 7u], t0 = t0s[fuzz_u8(in) & 7u];
    const size_t n = 2u + fuzz_u8(in) % 199u;
    const char *eol = crlf ? "\r\n" : "\n", *sep = spaces ? " , " : ",";

    static double t[201], a[201], tr[201][3];
    static int32_t c[201];
    size_t cap = 512 + n * 160, len = 0;
    char *buf = malloc(cap);
    FUZZ_CHECK(buf != NULL);
#define PUT(...) (len += (size_t)snprintf(buf + len, cap - len, __VA_ARGS__))
    PUT("%s%s", extra ? "other" : "", extra ? sep : "");
    PUT("t_s");
    if (angles) PUT("%sangle_rad", sep);
    if (codes) PUT("%scode", sep);
    if (truth) PUT("%strue_alpha_r%strue_alpha_c%strue_alpha_s", sep, sep, sep);
    PUT("%s", eol);
    for (size_t i = 0; i < n; i++) {
        t[i] = t0 + (double)i * dt;
        int32_t raw = (int32_t)fuzz_u32(in);
        a[i] = (double)raw * 1e-9 + (double)fuzz_u8(in);
        c[i] = (int32_t)(raw % 8388608);
        for (int k = 0; k < 3; k++) tr[i][k] = (double)(int16_t)fuzz_u16(in) * 1e-6;
        if (extra) PUT("x%zu%s", i, sep);
        PUT("%.17g", t[i]);
        if (angles) PUT("%s%.17g", sep, a[i]);
        if (codes) PUT("%s%d", sep, (int)c[i]);
        if (truth) PUT("%s%.17g%s%.17g%s%.17g", sep, tr[i][0], sep, tr[i][1], sep, tr[i][2]);
        PUT("%s", eol);
    }
    if (blank_end) PUT("%s%s", eol, eol);
#undef PUT
    FUZZ_CHECK(len < cap);
    /* the spacing rule, as the writer would check it before writing */
    const double mean = (t[n - 1] - t[0]) / (double)(n - 1);
    for (size_t i = 1; i < n; i++)
        if (!(fabs((t[i] - t[i - 1]) - mean) <= 1e-6 * mean)) {
            free(buf);
            return; /* not uniform in binary64 itself: not a well-formed input */
        }
    recording rec;
    const int rc = read_it((const uint8_t *)buf, len, &rec, 256);
    FUZZ_CHECK(rc == 0, "a well-formed recording refused (%zu rows, dt %g)", n, dt);
    check_accepted(&rec);
    FUZZ_CHECK(rec.n == n);
    FUZZ_CHECK((rec.code != NULL) == codes && (rec.truth != NULL) == truth);
    for (size_t i = 0; i < n; i++) {
        FUZZ_CHECK(memcmp(&rec.t[i], &t[i], sizeof t[i]) == 0, "t_s of row %zu", i);
        if (angles) FUZZ_CHECK(memcmp(&rec.angle[i], &a[i], sizeof a[i]) == 0, "angle %zu", i);
        else FUZZ_CHECK(isnan(rec.angle[i]));
        if (codes) FUZZ_CHECK(rec.code[i] == c[i]);
        if (truth)
            for (int k = 0; k < 3; k++) FUZZ_CHECK(rec.truth[3 * i + k] == (float)tr[i][k]);
    }
    recording_free(&rec);
    FUZZ_CHECK(rec.t == NULL && rec.n == 0);
    free(buf);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    if (path[0] == '\0') fuzz_path(path, sizeof path, "rec.csv");
    if (size == 0) return 0;
    fuzz_in in = {.p = data + 1, .n = size - 1};
    const uint8_t mode = data[0];
    if ((mode & 3u) == 3u) {
        well_formed(&in);
        return 0;
    }
    static const size_t errlens[] = {256, 1, 12, 80};
    recording rec;
    if (read_it(data + 1, size - 1, &rec, errlens[(mode >> 2) & 3u]) == 0) {
        check_accepted(&rec);
        oracle(data + 1, size - 1, &rec);
        recording_free(&rec);
    }
    return 0;
}
