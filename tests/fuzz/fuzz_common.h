/*
 * What the harnesses share: a property check that aborts (libFuzzer then
 * saves the input as crash-*), checks that can be held back by an
 * environment variable while a known defect is being fixed, a byte reader
 * over the fuzz input, and a private scratch directory for the files the
 * code under test reads (recordings, the configuration and weights files).
 */
#ifndef PLUMB_FUZZ_COMMON_H
#define PLUMB_FUZZ_COMMON_H

#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

/* A property failed: say which, then abort (a crash for libFuzzer). */
static void fuzz_fail(const char *file, int line, const char *what, const char *fmt, ...)
    __attribute__((noreturn, format(printf, 4, 5)));
static void fuzz_fail(const char *file, int line, const char *what, const char *fmt, ...)
{
    fprintf(stderr, "\n==PLUMB-FUZZ== property failed at %s:%d: %s\n", file, line, what);
    if (fmt != NULL && fmt[0] != '\0') {
        va_list ap;
        va_start(ap, fmt);
        fputs("==PLUMB-FUZZ== ", stderr);
        vfprintf(stderr, fmt, ap);
        fputc('\n', stderr);
        va_end(ap);
    }
    fflush(stderr);
    abort();
}

#define FUZZ_CHECK(cond, ...)                                                                    \
    do {                                                                                         \
        if (!(cond)) fuzz_fail(__FILE__, __LINE__, #cond, "" __VA_ARGS__);                       \
    } while (0)

/*
 * A property that can be held back while a known, reported defect is being
 * fixed elsewhere. The environment variable `var` decides: "1" checks it
 * (a violation fails), "0" holds it back (a violation is reported once on
 * stderr and counted, not failed); unset, `dflt` decides (1 or 0).
 * PLUMB_FUZZ_STRICT=1 turns every held-back check on (scripts/fuzz.sh
 * passes the environment on).
 */
static int fuzz_gate(const char *var, int dflt)
{
    const char *all = getenv("PLUMB_FUZZ_STRICT");
    if (all != NULL && all[0] == '1') return 1;
    const char *v = getenv(var);
    if (v == NULL || v[0] == '\0') return dflt;
    return v[0] == '1';
}

#define FUZZ_CHECK_GATED(var, dflt, cond, ...)                                                   \
    do {                                                                                         \
        if (!(cond)) {                                                                           \
            if (fuzz_gate(var, dflt)) fuzz_fail(__FILE__, __LINE__, #cond, "" __VA_ARGS__);      \
            static int told_;                                                                    \
            if (!told_) {                                                                        \
                told_ = 1;                                                                       \
                fprintf(stderr, "==PLUMB-FUZZ== known defect seen, not failed (%s=1 fails it) "  \
                                "at %s:%d: %s\n", var, __FILE__, __LINE__, #cond);               \
            }                                                                                    \
        }                                                                                        \
    } while (0)

/* ---- reading the fuzz input -------------------------------------------- */

typedef struct {
    const uint8_t *p;
    size_t n, at;
} fuzz_in;

static inline int fuzz_left(const fuzz_in *in) { return in->at < in->n; }

static inline uint8_t fuzz_u8(fuzz_in *in) { return in->at < in->n ? in->p[in->at++] : 0u; }

static inline uint16_t fuzz_u16(fuzz_in *in)
{
    const uint16_t lo = fuzz_u8(in);
    return (uint16_t)(lo | (uint16_t)(fuzz_u8(in) << 8));
}

static inline uint32_t fuzz_u32(fuzz_in *in)
{
    const uint32_t lo = fuzz_u16(in);
    return lo | ((uint32_t)fuzz_u16(in) << 16);
}

static inline void fuzz_bytes(fuzz_in *in, uint8_t *out, size_t n)
{
    for (size_t i = 0; i < n; i++) out[i] = fuzz_u8(in);
}

/* ---- scratch files ------------------------------------------------------ */

static char fuzz_dir[4096];

static void fuzz_dir_remove(void)
{
    if (fuzz_dir[0] == '\0') return;
    static const char *const names[] = {"rec.csv", "config.bin", "config.bin.tmp", "weights.bin",
                                        "weights.bin.tmp"};
    char p[4200];
    for (size_t i = 0; i < sizeof names / sizeof names[0]; i++) {
        snprintf(p, sizeof p, "%s/%s", fuzz_dir, names[i]);
        unlink(p);
    }
    rmdir(fuzz_dir);
    fuzz_dir[0] = '\0';
}

/* A private directory: under $PLUMB_FUZZ_TMPDIR, else /dev/shm (tmpfs: the
 * code under test fsyncs its writes), else $TMPDIR or /tmp. Removed at exit. */
static const char *fuzz_scratch(void)
{
    if (fuzz_dir[0] != '\0') return fuzz_dir;
    const char *bases[] = {getenv("PLUMB_FUZZ_TMPDIR"), "/dev/shm", getenv("TMPDIR"), "/tmp"};
    for (size_t i = 0; i < sizeof bases / sizeof bases[0]; i++) {
        if (bases[i] == NULL || bases[i][0] == '\0') continue;
        snprintf(fuzz_dir, sizeof fuzz_dir, "%s/plumb-fuzz-XXXXXX", bases[i]);
        if (mkdtemp(fuzz_dir) != NULL) {
            atexit(fuzz_dir_remove);
            return fuzz_dir;
        }
    }
    fprintf(stderr, "plumb-fuzz: no scratch directory\n");
    abort();
}

/* path of `name` in the scratch directory (a static buffer per call site is
 * the caller's: copy it) */
static void fuzz_path(char *out, size_t len, const char *name)
{
    snprintf(out, len, "%s/%s", fuzz_scratch(), name);
}

static void fuzz_write_file(const char *path, const void *data, size_t n)
{
    FILE *f = fopen(path, "wb");
    if (f == NULL || (n > 0 && fwrite(data, 1, n, f) != n) || fclose(f) != 0) {
        fprintf(stderr, "plumb-fuzz: cannot write %s\n", path);
        abort();
    }
}

/* the whole file, malloc'ed (*n its size), or NULL when there is none */
static uint8_t *fuzz_read_file(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    *n = 0;
    if (f == NULL) return NULL;
    size_t cap = 4096;
    uint8_t *b = malloc(cap);
    size_t got;
    while (b != NULL && (got = fread(b + *n, 1, cap - *n, f)) > 0) {
        *n += got;
        if (*n == cap) {
            uint8_t *nb = realloc(b, cap *= 2);
            if (nb == NULL) free(b);
            b = nb;
        }
    }
    fclose(f);
    if (b == NULL) abort();
    return b;
}

#endif /* PLUMB_FUZZ_COMMON_H */
