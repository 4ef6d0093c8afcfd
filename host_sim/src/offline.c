/*
 * plumb-hostsim offline: every sample of a recording through the same
 * per-sample function the board's timer IRQ calls, in order, with no bus
 * and no timer.
 */
#define _XOPEN_SOURCE 700 /* realpath */
#include <errno.h>
#include <fcntl.h>
#include <getopt.h>
#include <limits.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

#include "csv.h"
#include "hal_linux.h"
#include "hostsim.h"
#include "options.h"
#include "plumb/app.h"
#include "plumb/weights.h"

#define EXIT_USAGE 2
#define EXIT_INPUT 3
#define EXIT_OUTPUT 4
#define TWO_PI 6.283185307179586476925286766559

static const char offline_usage[] =
    "usage: plumb-hostsim offline --input REC.csv --output EST.csv\n"
    "           --estimator E --omega-hz F --sigma S\n"
    "           [--window K] [--xi X] [--kf-form 1|2] [--equilibrium stable|unstable]\n"
    "           [--q-r QR --q-v QV] [--x0 R,X2,X3] [--p0 PR,P2,P3]\n"
    "           [--q-w R] [--step-threshold T]\n"
    "           [--mu M] [--eps E] [--tol T] [--hold N] [--train [--teacher ekf]]\n"
    "           [--weights FILE] [--save-weights FILE]\n"
    "           [--scale S --null A0] [--rate-hz R] [--stats]\n"
    "\n"
    "Feeds every sample of REC.csv, in order, to the board's per-sample\n"
    "function and writes one estimate row per input row to EST.csv.\n"
    "\n"
    "Input:  CSV with a header; columns t_s (increasing, uniform spacing) and\n"
    "        angle_rad or code (signed 24-bit ADC codes, fed as they are; angle =\n"
    "        code * L) are required; true_alpha_r,true_alpha_c,true_alpha_s are\n"
    "        optional truth (needed by --train). Other columns are ignored. Lines\n"
    "        of at most 65536 bytes, no NUL bytes, none of these columns twice;\n"
    "        angle_rad and truth within float32 range; a UTF-8 BOM is skipped\n"
    "        (the rules: docs/formats.md).\n"
    "Output: t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2 (written to a temporary\n"
    "        file, renamed into place only when complete); the fixed-point\n"
    "        estimators add alpha_r_lsb,alpha_c_lsb,alpha_s_lsb,saturated: their\n"
    "        exact outputs in ADC codes (multiples of 1/256) and the flag; last,\n"
    "        flags: the estimate's status bits (valid, diverged, out of range,\n"
    "        step, rejected, ...) as an unsigned integer (docs/formats.md).\n"
    "        EST.csv (and --save-weights FILE) must be a writable regular file or\n"
    "        not exist yet; a symbolic link, a device, a FIFO, a read-only file,\n"
    "        the input or the --weights file is refused before any work (exit 4),\n"
    "        left as it is.\n"
    "\n"
    "%s"
    "  --lsb-rad L         (offline) quantise angle_rad to signed 24-bit ADC codes,\n"
    "                      code = floor(angle/L + 0.5) saturated to +-2^23, and feed\n"
    "                      the codes (as the CAN simulator does); default: feed\n"
    "                      angle_rad as it is (the fixed-point estimators then\n"
    "                      quantise it themselves, with the lsb_rad parameter)\n"
    "  --teacher ekf       (with --train) alpha_r from true_alpha_r, alpha_c and\n"
    "                      alpha_s from an ekf running beside the ADALINE (as\n"
    "                      TRAIN_START mode 1 on the board: a calibration stand\n"
    "                      knows only alpha_r); default: all three truth columns\n"
    "  --weights FILE      (adaline, adaline-q31) start from the trained weights in\n"
    "                      FILE (a weights image: the simulator's run --weights file,\n"
    "                      or --save-weights of an earlier run) instead of the\n"
    "                      least-squares design; refused (exit 3) when FILE is\n"
    "                      damaged or made for another design (estimator, window,\n"
    "                      omega, xi, equilibrium, dt; adaline-q31 also lsb_rad)\n"
    "  --save-weights FILE (with --train) write the weights as they are at the end\n"
    "                      of the recording to FILE, a weights image (written to a\n"
    "                      temporary file, fsync, renamed; version: one more than\n"
    "                      FILE's or --weights' image, 1 for the first; exit 4\n"
    "                      when it cannot be written)\n"
    "  --rate-hz R         take dt = 1/R exactly (as the board does) instead of the\n"
    "                      file's mean t_s spacing, which must agree within 1e-6\n"
    "  --stats             print throughput (samples/s) to stderr, and per estimator:\n"
    "                      adaline: NLMS updates, stopping rule; ekf, ekf-q31 one line\n"
    "                      '  ekf: steps N divergences N w_hz F sd_w_hz F nis F\n"
    "                      acquired 0|1 range_exits N parked 0|1' (step alarms,\n"
    "                      divergence resets, w/(2 pi) and its sd, the mean NIS,\n"
    "                      alpha_r re-opened after w converged; unstable\n"
    "                      equilibrium: times the state left the range, out of it\n"
    "                      now), at the end of the recording; and the\n"
    "                      fault counters (docs/faults.md) in one '  faults:' line\n"
    "\n"
    "Exit: 0 done, 2 usage error (an option or its value), 3 bad input file\n"
    "(FILE:LINE: what; also a recording whose t_s spacing the model cannot use),\n"
    "4 output refused or cannot be written (nothing replaced).\n"
    "Example:\n"
    "  plumb-hostsim offline --input data/demo.csv --output est.csv \\\n"
    "      --estimator lsq --omega-hz 1 --sigma 1e-5 --window 1000\n";

static void print_offline_usage(FILE *f)
{
    (void)fprintf(f, offline_usage, est_opts_help);
    (void)fprintf(f, "(This build: PLUMB_MAX_WINDOW = %u.)\n", PLUMB_MAX_WINDOW);
}

#define usage_error(...) hostsim_usage_error("offline", __VA_ARGS__)

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

/* ---- outputs: what may be replaced, and how ---------------------------- */

/* The directory part of `path` ("." when it has none) in buf (cap PATH_MAX:
 * a longer path is cut, and cannot be opened either: ENAMETOOLONG). */
static void dir_of(const char *path, char *buf, size_t cap)
{
    (void)snprintf(buf, cap, "%s", path);
    char *slash = strrchr(buf, '/');
    if (slash == NULL) (void)snprintf(buf, cap, ".");
    else if (slash == buf) slash[1] = '\0';
    else *slash = '\0';
}

/* 1 when a and b name the same file: the same inode when both exist, else
 * the same directory (resolved) and the same last component. */
static int same_file(const char *a, const char *b)
{
    struct stat sa, sb;
    const int ea = stat(a, &sa) == 0, eb = stat(b, &sb) == 0;
    if (ea && eb) return sa.st_dev == sb.st_dev && sa.st_ino == sb.st_ino;
    if (ea || eb) return 0;
    char da[PATH_MAX], db[PATH_MAX], ra[PATH_MAX], rb[PATH_MAX];
    dir_of(a, da, sizeof da);
    dir_of(b, db, sizeof db);
    if (realpath(da, ra) == NULL || realpath(db, rb) == NULL) return 0;
    const char *ba = strrchr(a, '/'), *bb = strrchr(b, '/');
    ba = ba ? ba + 1 : a;
    bb = bb ? bb + 1 : b;
    return strcmp(ra, rb) == 0 && strcmp(ba, bb) == 0;
}

/* What kind of file st is, for a message. */
static const char *kind_of(mode_t m)
{
    if (S_ISDIR(m)) return "a directory";
    if (S_ISCHR(m)) return "a character device";
    if (S_ISBLK(m)) return "a block device";
    if (S_ISFIFO(m)) return "a FIFO";
    if (S_ISSOCK(m)) return "a socket";
    return "not a regular file";
}

/* An output file offline may replace (docs/formats.md, "Outputs"): a regular
 * file that is writable, or none yet in a directory that can take the
 * temporary file. Never a symbolic link, a device, a FIFO, a directory.
 * 0, or -1 after "cannot write PATH: why". */
static int check_output(const char *path)
{
    struct stat st;
    if (path[0] == '\0') {
        (void)fprintf(stderr, "plumb-hostsim offline: cannot write '': an empty path\n");
        return -1;
    }
    if (lstat(path, &st) == 0) {
        if (S_ISLNK(st.st_mode)) {
            (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: a symbolic link, refused "
                                  "(it would be replaced by a file; give the file it points to)\n",
                          path);
            return -1;
        }
        if (!S_ISREG(st.st_mode)) {
            (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s, refused (only a "
                                  "regular file is replaced)\n", path, kind_of(st.st_mode));
            return -1;
        }
        if ((st.st_mode & 0222) == 0 || access(path, W_OK) != 0) {
            (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: a read-only file, refused "
                                  "(left as it is)\n", path);
            return -1;
        }
    } else if (errno != ENOENT) {
        (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s\n", path, strerror(errno));
        return -1;
    }
    char dir[PATH_MAX];
    dir_of(path, dir, sizeof dir);
    if (access(dir, W_OK | X_OK) != 0) {
        (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: directory %s: %s\n", path, dir,
                      strerror(errno));
        return -1;
    }
    return 0;
}

/* Output `out` (option `out_opt`) must not be the file of `other_opt`. */
static int check_distinct(const char *out_opt, const char *out, const char *other_opt,
                          const char *other)
{
    if (other == NULL || !same_file(out, other)) return 0;
    (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s is the same file as %s %s, "
                          "refused (it would be replaced)\n", out, out_opt, other_opt, other);
    return -1;
}

static int write_output(const char *path, const recording *rec, const plumb_record *out,
                        int fixed)
{
    size_t plen = strlen(path);
    char *tmp = malloc(plen + 32);
    if (tmp == NULL) return -1;
    (void)snprintf(tmp, plen + 32, "%s.tmp.%ld", path, (long)getpid());
    /* a file of our own (never through a link or over anything there), with
     * the permissions of the file it replaces */
    struct stat old;
    const int had = lstat(path, &old) == 0 && S_ISREG(old.st_mode);
    const int fd = open(tmp, O_WRONLY | O_CREAT | O_EXCL | O_CLOEXEC,
                        had ? (old.st_mode & 07777) : 0666);
    FILE *f = fd >= 0 ? fdopen(fd, "w") : NULL;
    if (f == NULL) {
        (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s\n", tmp, strerror(errno));
        if (fd >= 0) {
            close(fd);
            unlink(tmp);
        }
        free(tmp);
        return -1;
    }
    if (had) (void)fchmod(fd, old.st_mode & 07777); /* exactly, whatever the umask */
    static char iobuf[1 << 16];
    (void)setvbuf(f, iobuf, _IOFBF, sizeof iobuf); /* refused: the default buffer, slower */
    /* the writes' results are not checked one by one: the stream's error is
     * sticky, ferror() and fclose() below decide */
    (void)fputs(fixed ? "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,"
                        "alpha_r_lsb,alpha_c_lsb,alpha_s_lsb,saturated,flags\n"
                      : "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,flags\n", f);
    for (size_t i = 0; i < rec->n; i++) {
        const plumb_record *r = &out[i];
        (void)fprintf(f, "%.12g,%d,%.9g,%.9g,%.9g,%.9g", rec->t[i],
                      (r->est.flags & PLUMB_EST_VALID) ? 1 : 0, (double)r->est.alpha_r,
                      (double)r->est.alpha_c, (double)r->est.alpha_s, (double)r->accel_mps2);
        if (fixed && (r->est.flags & PLUMB_EST_REJECTED)) /* no estimate (docs/faults.md) */
            (void)fputs(",nan,nan,nan,0", f);
        else if (fixed) /* q / 256 is exact in 8 decimals */
            (void)fprintf(f, ",%.8f,%.8f,%.8f,%d", r->fx[0] / 256.0, r->fx[1] / 256.0, r->fx[2] / 256.0,
                          (r->est.flags & PLUMB_EST_SATURATED) ? 1 : 0);
        (void)fprintf(f, ",%u\n", (unsigned)r->est.flags); /* PLUMB_EST_* (docs/formats.md) */
    }
    int bad = ferror(f);
    if (fclose(f) != 0) bad = 1;
    /* what is at `path` now must still be replaceable (checked at the start;
     * again here, just before the rename) */
    struct stat now;
    if (!bad && lstat(path, &now) == 0 && !S_ISREG(now.st_mode)) {
        (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: became %s while running, "
                              "refused\n", path, S_ISLNK(now.st_mode) ? "a symbolic link"
                                                                      : kind_of(now.st_mode));
        unlink(tmp);
        free(tmp);
        return -1;
    }
    if (!bad && rename(tmp, path) != 0) bad = 1;
    if (bad) {
        (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s\n", path, strerror(errno));
        unlink(tmp);
    }
    free(tmp);
    return bad ? -1 : 0;
}

/* --weights: the image in `path`, decoded for the app's ADALINE design and
 * given to it. 0, or -1 after a message. */
static int load_weights(plumb_app *app, const char *path, plumb_weights_meta *meta)
{
    static plumb_app_weights w; /* 12 K bytes */
    hal_linux_weights_path(path);
    uint8_t *buf = hal_weights_buffer();
    FILE *probe = fopen(path, "rb");
    if (probe == NULL) {
        (void)fprintf(stderr, "plumb-hostsim offline: --weights %s: %s\n", path, strerror(errno));
        return -1;
    }
    (void)fclose(probe);
    const int32_t len = hal_weights_load(buf, hal_weights_capacity());
    if (len < 0) {
        (void)fprintf(stderr, "plumb-hostsim offline: --weights %s: cannot read it (or larger than "
                              "any image)\n", path);
        return -1;
    }
    if (plumb_app_weights_get(app, &w) != 0) return -1;
    plumb_weights_meta want;
    memset(&want, 0, sizeof want);
    want.variant = (uint8_t)w.id;
    want.cfg = w.cfg;
    want.lsb_rad = w.lsb_rad;
    memcpy(want.shift, w.shift, sizeof want.shift);
    const int r = plumb_weights_decode(buf, (uint32_t)len, &want, meta, &w.w,
                                       (uint32_t)(3u * PLUMB_MAX_WINDOW));
    if (r != PLUMB_WEIGHTS_OK) {
        (void)fprintf(stderr, "plumb-hostsim offline: --weights %s: refused: %s\n", path,
                      plumb_weights_result_str(r));
        return -1;
    }
    if (plumb_app_weights_set(app, &w) != 0) {
        (void)fprintf(stderr, "plumb-hostsim offline: --weights %s: refused by the estimator\n", path);
        return -1;
    }
    return 0;
}

/* The version of the image in `path`, 0 when there is none (or it does not
 * validate). */
static uint32_t image_version(const char *path)
{
    hal_linux_weights_path(path);
    uint8_t *buf = hal_weights_buffer();
    const int32_t len = hal_weights_load(buf, hal_weights_capacity());
    plumb_weights_meta m;
    if (len <= 0 || plumb_weights_validate(buf, (uint32_t)len, &m) != PLUMB_WEIGHTS_OK) return 0;
    return m.version;
}

/* --save-weights: the app's ADALINE weights as an image, written atomically
 * (the HAL's weights file). 0, or -1 after a message. */
static int save_weights(plumb_app *app, const char *path, uint32_t version)
{
    static plumb_app_weights w;
    if (plumb_app_weights_get(app, &w) != 0) return -1;
    plumb_weights_meta m;
    memset(&m, 0, sizeof m);
    m.variant = (uint8_t)w.id;
    m.cfg = w.cfg;
    m.lsb_rad = w.lsb_rad;
    memcpy(m.shift, w.shift, sizeof m.shift);
    int trained = 0;
    (void)plumb_app_adaline_info(app, &m.updates, &trained);
    m.trained = (uint8_t)(trained != 0);
    m.version = version;
    hal_linux_weights_path(path);
    uint8_t *buf = hal_weights_buffer();
    uint32_t len = 0;
    const int r = plumb_weights_encode(&m, &w.w, buf, hal_weights_capacity(), &len);
    if (r != PLUMB_WEIGHTS_OK) {
        (void)fprintf(stderr, "plumb-hostsim offline: --save-weights %s: %s\n", path,
                      plumb_weights_result_str(r));
        return -1;
    }
    if (hal_weights_save_start(buf, len) != 0 || hal_weights_poll() != 0) {
        (void)fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s\n", path, strerror(errno));
        return -1;
    }
    (void)fprintf(stderr, "plumb-hostsim offline: weights written to %s: version %u, crc 0x%08X, %s "
                          "(%u NLMS updates)\n",
                  path, m.version, m.crc, m.trained ? "trained" : "stopping rule not met", m.updates);
    return 0;
}

int hostsim_offline(int argc, char **argv)
{
    enum { O_INPUT = 256, O_OUTPUT, O_STATS, O_HELP, O_RATE, O_WEIGHTS, O_SAVE_WEIGHTS, O_TEACHER };
    static const struct option opts[] = {
        {"input", required_argument, 0, O_INPUT}, {"output", required_argument, 0, O_OUTPUT},
        {"stats", no_argument, 0, O_STATS},       {"help", no_argument, 0, O_HELP},
        {"rate-hz", required_argument, 0, O_RATE}, {"weights", required_argument, 0, O_WEIGHTS},
        {"save-weights", required_argument, 0, O_SAVE_WEIGHTS},
        {"teacher", required_argument, 0, O_TEACHER}, EST_LONG_OPTIONS};
    const char *input = NULL, *output = NULL, *wfile = NULL, *save_wfile = NULL;
    double rate = (double)NAN;
    int stats = 0, teacher = 0;
    est_opts eo;
    est_opts_init(&eo);

    optind = 1;
    int c;
    while ((c = getopt_long(argc, argv, ":h", opts, NULL)) != -1) {
        switch (c) {
        case O_INPUT: input = optarg; break;
        case O_OUTPUT: output = optarg; break;
        case O_STATS: stats = 1; break;
        case O_WEIGHTS: wfile = optarg; break;
        case O_SAVE_WEIGHTS: save_wfile = optarg; break;
        case O_TEACHER:
            if (strcmp(optarg, "ekf") != 0)
                return usage_error("--teacher must be ekf, not '%s'", optarg);
            teacher = 1;
            break;
        case O_RATE: {
            char *end;
            rate = strtod(optarg, &end);
            if (end == optarg || *end != '\0' || !(rate > 0.0) || !isfinite(rate))
                return usage_error("--rate-hz must be a positive number, not '%s'", optarg);
            break;
        }
        case 'h':
        case O_HELP: print_offline_usage(stdout); return 0;
        default:
            if (est_opts_parse(&eo, c, optarg, argv[optind - 1], "offline") != 1) return EXIT_USAGE;
        }
    }
    if (optind < argc) return usage_error("unexpected argument '%s'", argv[optind]);
    if (input == NULL) return usage_error("%s", "--input is required");
    if (output == NULL) return usage_error("%s", "--output is required");
    plumb_estimator_id id;
    if (est_opts_check(&eo, "offline", &id) != 0) return EXIT_USAGE;
    const int train = eo.train;
    const double lsb = eo.lsb;
    if (wfile && !plumb_estimator_is_adaline(id))
        return usage_error("%s", "--weights applies to --estimator adaline or adaline-q31 only");
    if (save_wfile && !train) return usage_error("%s", "--save-weights needs --train");
    if (teacher && !train) return usage_error("%s", "--teacher needs --train");

    /* the outputs first, before any work: never the input, never anything
     * but a writable regular file (or none yet) */
    if (check_output(output) != 0 || check_distinct("--output", output, "--input", input) != 0 ||
        check_distinct("--output", output, "--weights", wfile) != 0)
        return EXIT_OUTPUT;
    if (save_wfile && (check_output(save_wfile) != 0 ||
                       check_distinct("--save-weights", save_wfile, "--input", input) != 0 ||
                       check_distinct("--save-weights", save_wfile, "--output", output) != 0))
        return EXIT_OUTPUT;

    recording rec;
    char err[512];
    if (recording_read(input, &rec, err, sizeof err) != 0) {
        (void)fprintf(stderr, "plumb-hostsim offline: %s\n", err);
        return EXIT_INPUT;
    }
    if (train && rec.truth == NULL) {
        (void)fprintf(stderr, "plumb-hostsim offline: %s: --train needs the columns "
                              "true_alpha_r,true_alpha_c,true_alpha_s\n", input);
        recording_free(&rec);
        return EXIT_INPUT;
    }

    double dt = rec.dt;
    if (!isnan(rate)) { /* the board's dt exactly, as long as the file agrees */
        dt = 1.0 / rate;
        if (fabs(rec.dt - dt) > 1e-6 * dt) {
            (void)fprintf(stderr, "plumb-hostsim offline: %s: t_s spacing %.9g s does not match "
                                  "--rate-hz %g\n", input, rec.dt, rate);
            recording_free(&rec);
            return EXIT_INPUT;
        }
    }
    plumb_params params;
    est_opts_params(&eo, id, &params);
    plumb_app_config cfg;
    memset(&cfg, 0, sizeof cfg); /* every field defined, also those the parameters leave */
    plumb_params_to_config(&params, dt, rec.t[0], &cfg);
    est_opts_extras(&eo, &cfg);
    const uint32_t k = cfg.lsq.window;

    static plumb_app app; /* large (delay lines, weights): not on the stack */
    plumb_status st = plumb_app_init(&app, &cfg);
    if (st != PLUMB_OK) {
        /* The recording's timing (its sample spacing, the default window of
         * one period from it) refused: bad input, exit 3; the options' values
         * refused: a usage error, exit 2. */
        const int default_window = isnan(eo.window);
        const int timing = st == PLUMB_ERR_RATE || st == PLUMB_ERR_NYQUIST || st == PLUMB_ERR_T0 ||
                           (default_window && (st == PLUMB_ERR_SINGULAR || st == PLUMB_ERR_WINDOW));
        if (timing) {
            (void)fprintf(stderr, "plumb-hostsim offline: %s: t_s spacing %.9g s (%.9g Hz) cannot be "
                                  "used with --omega-hz %g: %s (window %u)\n",
                          input, dt, 1.0 / dt, eo.omega_hz, plumb_status_str(st), k);
            recording_free(&rec);
            return EXIT_INPUT;
        }
        (void)fprintf(stderr, "plumb-hostsim offline: configuration refused: %s (window %u, dt %.9g s)\n"
                              "Try 'plumb-hostsim offline --help'.\n",
                      plumb_status_str(st), k, rec.dt);
        recording_free(&rec);
        return EXIT_USAGE;
    }
    plumb_weights_meta loaded;
    memset(&loaded, 0, sizeof loaded);
    if (wfile && load_weights(&app, wfile, &loaded) != 0) {
        recording_free(&rec);
        return EXIT_INPUT;
    }
    /* mode 0: every target from the truth columns; 1: alpha_r from them, the
     * oscillation from the companion ekf */
    if (train) (void)plumb_app_train_start(&app, teacher);

    plumb_record *out = malloc(rec.n * sizeof *out);
    if (out == NULL) {
        recording_free(&rec);
        (void)fprintf(stderr, "plumb-hostsim offline: out of memory for %zu rows\n", rec.n);
        return EXIT_INPUT;
    }
    size_t saturated = 0;
    const double t_start = now_s();
    for (size_t i = 0; i < rec.n; i++) {
        hal_sample s = {.angle_rad = (float)rec.angle[i], .seq = (uint32_t)i};
        if (rec.code != NULL) {
            s.is_code = 1;
            s.code = rec.code[i];
        } else if (!isnan(lsb)) {
            s.is_code = 1;
            s.code = hostsim_quantise(rec.angle[i], lsb, &saturated);
        }
        if (train) (void)plumb_app_set_target(&app, &rec.truth[3 * i], (uint32_t)i);
        plumb_app_process(&app, &s); /* the per-sample function, as every source calls it */
        /* the app's main-loop work (retuning), after every sample as the
         * lock-step simulator's node does, so both give the same estimates */
        (void)plumb_app_poll(&app, UINT32_MAX);
        if (plumb_app_pop(&app, &out[i]) != 0) {
            /* Cannot happen offline: one fresh sample per call. */
            (void)fprintf(stderr, "plumb-hostsim offline: internal error: no estimate for row %zu\n", i);
            free(out);
            recording_free(&rec);
            return 1;
        }
    }
    const double t_proc = now_s() - t_start;
    if (saturated)
        (void)fprintf(stderr, "plumb-hostsim offline: warning: %zu samples saturated the 24-bit ADC "
                              "range at --lsb-rad %g\n", saturated, lsb);
    const plumb_app_counters *cn = &app.cnt;
    const uint32_t rejected = cn->rejected_rails + cn->rejected_stuck + cn->rejected_nonfinite;
    if (rejected)
        (void)fprintf(stderr, "plumb-hostsim offline: warning: %u samples rejected, no estimate "
                              "(%u at the rails, %u stuck, %u not finite; docs/faults.md)\n",
                      rejected, (unsigned)cn->rejected_rails, (unsigned)cn->rejected_stuck,
                      (unsigned)cn->rejected_nonfinite);
    const double t_w0 = now_s();
    int wrc = write_output(output, &rec, out, plumb_estimator_is_fixed(id));
    if (wrc == 0 && save_wfile) {
        uint32_t v = image_version(save_wfile);
        if (loaded.version > v) v = loaded.version;
        wrc = save_weights(&app, save_wfile, v + 1u == 0u ? 1u : v + 1u);
    }
    const double t_write = now_s() - t_w0;
    if (stats) {
        (void)fprintf(stderr,
                      "plumb-hostsim offline: %zu samples, estimator %s, K %u\n"
                      "  estimator loop: %.6f s, %.0f samples/s\n"
                      "  output write:   %.6f s, %.0f rows/s\n",
                      rec.n, plumb_estimator_name(id), k, t_proc, (double)rec.n / t_proc, t_write,
                      (double)rec.n / t_write);
        /* per-estimator lines from the app's accessors (no estimator ids here) */
        const char *name = plumb_estimator_name(id);
        uint32_t updates;
        int trained;
        if (plumb_app_adaline_info(&app, &updates, &trained) == 0)
            (void)fprintf(stderr, "  %s: %u NLMS updates, stopping rule %s\n", name, updates,
                          trained ? "met" : "not met");
        (void)fprintf(stderr, "  faults: rejected rails %u stuck %u nonfinite %u sensor_faults %u "
                              "nonfinite_estimates %u cov_resets %u weights_resets %u\n",
                      (unsigned)cn->rejected_rails, (unsigned)cn->rejected_stuck,
                      (unsigned)cn->rejected_nonfinite, (unsigned)cn->sensor_faults,
                      (unsigned)cn->nonfinite, (unsigned)cn->cov_resets,
                      (unsigned)cn->weights_resets);
        plumb_ekf_health h;
        if (plumb_app_ekf_health(&app, &h) == 0) /* one line; the benchmark parses it */
            (void)fprintf(stderr, "  %s: steps %u divergences %u w_hz %.9g sd_w_hz %.9g nis %.9g "
                                  "acquired %d range_exits %u parked %d\n",
                          name, h.steps, h.divergences, (double)h.w / TWO_PI, (double)h.sd_w / TWO_PI,
                          (double)h.nis, h.acquired ? 1 : 0, h.range_exits, h.parked ? 1 : 0);
    }
    free(out);
    recording_free(&rec);
    return wrc == 0 ? 0 : EXIT_OUTPUT;
}
