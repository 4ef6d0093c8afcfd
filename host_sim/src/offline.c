/*
 * plumb-hostsim offline: every sample of a recording through the same
 * per-sample function the board's timer IRQ calls, in order, with no bus
 * and no timer.
 */
#include <errno.h>
#include <getopt.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "csv.h"
#include "hal_linux.h"
#include "hostsim.h"
#include "plumb/app.h"

#define EXIT_USAGE 2
#define EXIT_INPUT 3
#define EXIT_OUTPUT 4

static const char offline_usage[] =
    "usage: plumb-hostsim offline --input REC.csv --output EST.csv\n"
    "           --estimator kf|lsq|adaline --omega-hz F --sigma S\n"
    "           [--window K] [--xi X] [--kf-form 1|2] [--equilibrium stable|unstable]\n"
    "           [--q-r QR --q-v QV] [--x0 R,X2,X3] [--p0 PR,P2,P3]\n"
    "           [--mu M] [--eps E] [--tol T] [--hold N] [--train]\n"
    "           [--scale S --null A0] [--stats]\n"
    "\n"
    "Feeds every sample of REC.csv, in order, to the board's per-sample\n"
    "function and writes one estimate row per input row to EST.csv.\n"
    "\n"
    "Input:  CSV with a header; columns t_s (uniform spacing) and angle_rad are\n"
    "        required; true_alpha_r,true_alpha_c,true_alpha_s are optional truth\n"
    "        (needed by --train). Other columns are ignored.\n"
    "Output: t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2 (written to a temporary\n"
    "        file, renamed into place only when complete).\n"
    "\n"
    "Model:\n"
    "  --omega-hz F        natural frequency w/(2 pi), Hz (required)\n"
    "  --sigma S           angle-sensor noise RMS sigma_0, rad (required)\n"
    "  --xi X              damping rate, 1/s (default 0)\n"
    "  --equilibrium E     stable (default) or unstable\n"
    "Least squares and ADALINE:\n"
    "  --window K          window, samples (default: one period, 4..PLUMB_MAX_WINDOW)\n"
    "Kalman filter:\n"
    "  --kf-form 1|2       1 quadrature (default), 2 second-order ODE\n"
    "  --q-r QR            process noise of alpha_r, rad^2 per sample\n"
    "  --q-v QV            process noise of the oscillation, rad^2 per sample\n"
    "                      (default both: sigma^2 (2/K)^2, a memory of ~K samples;\n"
    "                      0 is the source method's Q = 0)\n"
    "  --x0 R,X2,X3        initial state (default 0,0,0)\n"
    "  --p0 PR,P2,P3       initial covariance diagonal, rad^2 (default and largest:\n"
    "                      (100 sigma)^2 each; form 2: P3 in (rad/s)^2, times w^2)\n"
    "ADALINE:\n"
    "  --mu M              NLMS step, 0 < M < 2 (default 0.02)\n"
    "  --eps E             NLMS regulariser, rad^2 (default K sigma^2 1e-3)\n"
    "  --tol T             stopping tolerance, rad (default sigma/sqrt(3))\n"
    "  --hold N            samples within tolerance to stop (default K)\n"
    "  --train             train on the truth columns until the stopping rule\n"
    "Output:\n"
    "  --lsb-rad L         quantise angle_rad to signed 24-bit ADC codes,\n"
    "                      code = floor(angle/L + 0.5) saturated to +-2^23, and feed\n"
    "                      the codes (as the CAN simulator does); default: feed\n"
    "                      angle_rad as it is\n"
    "  --scale S           scale factor, m/s^2 per rad (default 1)\n"
    "  --null A0           null alpha_0, rad (default 0)\n"
    "  --stats             print throughput (samples/s) to stderr\n"
    "\n"
    "Exit: 0 done, 2 usage error, 3 bad input file, 4 cannot write output.\n"
    "Example:\n"
    "  plumb-hostsim offline --input data/demo.csv --output est.csv \\\n"
    "      --estimator lsq --omega-hz 1 --sigma 1e-5 --window 1000\n";

static void print_offline_usage(FILE *f)
{
    fputs(offline_usage, f);
    fprintf(f, "(This build: PLUMB_MAX_WINDOW = %u.)\n", PLUMB_MAX_WINDOW);
}

__attribute__((format(printf, 1, 2))) static int usage_error(const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    fprintf(stderr, "plumb-hostsim offline: ");
    vfprintf(stderr, fmt, ap);
    fprintf(stderr, "\nTry 'plumb-hostsim offline --help'.\n");
    va_end(ap);
    return EXIT_USAGE;
}

static int parse_double(const char *s, double *v)
{
    char *end;
    errno = 0;
    *v = strtod(s, &end);
    return end != s && *end == '\0' && errno == 0 && isfinite(*v);
}

static int parse_triple(const char *s, double v[3])
{
    char buf[256];
    if (strlen(s) >= sizeof buf) return 0;
    strcpy(buf, s);
    char *save = NULL, *tok = strtok_r(buf, ",", &save);
    for (int i = 0; i < 3; i++) {
        if (tok == NULL || !parse_double(tok, &v[i])) return 0;
        tok = strtok_r(NULL, ",", &save);
    }
    return tok == NULL;
}

static double now_s(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

static int write_output(const char *path, const recording *rec, const plumb_record *out)
{
    size_t plen = strlen(path);
    char *tmp = malloc(plen + 32);
    if (tmp == NULL) return -1;
    snprintf(tmp, plen + 32, "%s.tmp.%ld", path, (long)getpid());
    FILE *f = fopen(tmp, "w");
    if (f == NULL) {
        fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s\n", tmp, strerror(errno));
        free(tmp);
        return -1;
    }
    static char iobuf[1 << 16];
    setvbuf(f, iobuf, _IOFBF, sizeof iobuf);
    fputs("t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2\n", f);
    for (size_t i = 0; i < rec->n; i++) {
        const plumb_record *r = &out[i];
        fprintf(f, "%.12g,%d,%.9g,%.9g,%.9g,%.9g\n", rec->t[i],
                (r->est.flags & PLUMB_EST_VALID) ? 1 : 0, (double)r->est.alpha_r,
                (double)r->est.alpha_c, (double)r->est.alpha_s, (double)r->accel_mps2);
    }
    int bad = ferror(f);
    if (fclose(f) != 0) bad = 1;
    if (!bad && rename(tmp, path) != 0) bad = 1;
    if (bad) {
        fprintf(stderr, "plumb-hostsim offline: cannot write %s: %s\n", path, strerror(errno));
        unlink(tmp);
    }
    free(tmp);
    return bad ? -1 : 0;
}

int hostsim_offline(int argc, char **argv)
{
    enum { O_INPUT = 256, O_OUTPUT, O_EST, O_OMEGA, O_SIGMA, O_WINDOW, O_XI, O_FORM, O_EQ,
           O_QR, O_QV, O_X0, O_P0, O_MU, O_EPS, O_TOL, O_HOLD, O_TRAIN, O_SCALE, O_NULL,
           O_STATS, O_HELP, O_LSB };
    static const struct option opts[] = {
        {"input", required_argument, 0, O_INPUT},   {"output", required_argument, 0, O_OUTPUT},
        {"estimator", required_argument, 0, O_EST}, {"omega-hz", required_argument, 0, O_OMEGA},
        {"sigma", required_argument, 0, O_SIGMA},   {"window", required_argument, 0, O_WINDOW},
        {"xi", required_argument, 0, O_XI},         {"kf-form", required_argument, 0, O_FORM},
        {"equilibrium", required_argument, 0, O_EQ}, {"q-r", required_argument, 0, O_QR},
        {"q-v", required_argument, 0, O_QV},        {"x0", required_argument, 0, O_X0},
        {"p0", required_argument, 0, O_P0},         {"mu", required_argument, 0, O_MU},
        {"eps", required_argument, 0, O_EPS},       {"tol", required_argument, 0, O_TOL},
        {"hold", required_argument, 0, O_HOLD},     {"train", no_argument, 0, O_TRAIN},
        {"scale", required_argument, 0, O_SCALE},   {"null", required_argument, 0, O_NULL},
        {"stats", no_argument, 0, O_STATS},         {"help", no_argument, 0, O_HELP},
        {"lsb-rad", required_argument, 0, O_LSB},
        {0, 0, 0, 0}};
    const char *input = NULL, *output = NULL, *est = NULL;
    double omega_hz = NAN, sigma = NAN, xi = 0.0, qr = NAN, qv = NAN, mu = NAN, eps = NAN,
           tol = NAN, scale = 1.0, null_rad = 0.0, hold_d = NAN, window_d = NAN, lsb = NAN;
    double x0[3] = {0, 0, 0}, p0[3] = {NAN, NAN, NAN};
    int form = 1, train = 0, stats = 0, have_p0 = 0;
    plumb_equilibrium eq = PLUMB_EQ_STABLE;

    optind = 1;
    int c;
    while ((c = getopt_long(argc, argv, ":h", opts, NULL)) != -1) {
        double *dst = NULL;
        switch (c) {
        case O_INPUT: input = optarg; break;
        case O_OUTPUT: output = optarg; break;
        case O_EST: est = optarg; break;
        case O_OMEGA: dst = &omega_hz; break;
        case O_SIGMA: dst = &sigma; break;
        case O_WINDOW: dst = &window_d; break;
        case O_XI: dst = &xi; break;
        case O_QR: dst = &qr; break;
        case O_QV: dst = &qv; break;
        case O_MU: dst = &mu; break;
        case O_EPS: dst = &eps; break;
        case O_TOL: dst = &tol; break;
        case O_HOLD: dst = &hold_d; break;
        case O_SCALE: dst = &scale; break;
        case O_NULL: dst = &null_rad; break;
        case O_LSB: dst = &lsb; break;
        case O_FORM:
            if (!strcmp(optarg, "1")) form = 1;
            else if (!strcmp(optarg, "2")) form = 2;
            else return usage_error("--kf-form must be 1 or 2, not '%s'", optarg);
            break;
        case O_EQ:
            if (!strcmp(optarg, "stable")) eq = PLUMB_EQ_STABLE;
            else if (!strcmp(optarg, "unstable")) eq = PLUMB_EQ_UNSTABLE;
            else return usage_error("--equilibrium must be stable or unstable, not '%s'", optarg);
            break;
        case O_X0:
            if (!parse_triple(optarg, x0)) return usage_error("--x0 needs three numbers R,X2,X3, not '%s'", optarg);
            break;
        case O_P0:
            if (!parse_triple(optarg, p0)) return usage_error("--p0 needs three numbers, not '%s'", optarg);
            have_p0 = 1;
            break;
        case O_TRAIN: train = 1; break;
        case O_STATS: stats = 1; break;
        case 'h':
        case O_HELP: print_offline_usage(stdout); return 0;
        case ':': return usage_error("option %s needs a value", argv[optind - 1]);
        default: return usage_error("unknown option '%s'", argv[optind - 1]);
        }
        if (dst != NULL && !parse_double(optarg, dst))
            return usage_error("not a finite number: '%s'", optarg);
    }
    if (optind < argc) return usage_error("unexpected argument '%s'", argv[optind]);
    if (input == NULL) return usage_error("%s", "--input is required");
    if (output == NULL) return usage_error("%s", "--output is required");
    if (est == NULL) return usage_error("%s", "--estimator is required");
    plumb_estimator_id id;
    if (!strcmp(est, "kf")) id = PLUMB_ESTIMATOR_KF;
    else if (!strcmp(est, "lsq")) id = PLUMB_ESTIMATOR_LSQ;
    else if (!strcmp(est, "adaline")) id = PLUMB_ESTIMATOR_ADALINE;
    else return usage_error("--estimator must be kf, lsq or adaline, not '%s'", est);
    if (isnan(omega_hz)) return usage_error("%s", "--omega-hz is required");
    if (isnan(sigma)) return usage_error("%s", "--sigma is required");
    if (isnan(qr) != isnan(qv)) return usage_error("%s", "--q-r and --q-v go together");
    if (!isnan(lsb) && !(lsb > 0.0)) return usage_error("%s", "--lsb-rad must be > 0");
    if (train && id != PLUMB_ESTIMATOR_ADALINE)
        return usage_error("%s", "--train applies to --estimator adaline only");
    if (!isnan(window_d) && (window_d != floor(window_d) || window_d < 1 || window_d > 1e9))
        return usage_error("%s", "--window must be a whole number of samples");
    if (!isnan(hold_d) && (hold_d != floor(hold_d) || hold_d < 0 || hold_d > 4e9))
        return usage_error("%s", "--hold must be a whole number of samples");

    recording rec;
    char err[512];
    if (recording_read(input, &rec, err, sizeof err) != 0) {
        fprintf(stderr, "plumb-hostsim offline: %s\n", err);
        return EXIT_INPUT;
    }
    if (train && rec.truth == NULL) {
        fprintf(stderr, "plumb-hostsim offline: %s: --train needs the columns "
                        "true_alpha_r,true_alpha_c,true_alpha_s\n", input);
        recording_free(&rec);
        return EXIT_INPUT;
    }

    const double two_pi = 6.283185307179586;
    plumb_model_config m = {.dt_s = rec.dt, .omega_rad_s = two_pi * omega_hz, .xi_per_s = xi,
                            .equilibrium = eq, .t0_s = rec.t[0]};
    uint32_t k;
    if (!isnan(window_d)) {
        k = window_d > (double)UINT32_MAX ? UINT32_MAX : (uint32_t)window_d;
    } else {
        double per = omega_hz > 0 ? 1.0 / (omega_hz * rec.dt) : 4.0;
        if (!(per >= 4.0)) per = 4.0;
        if (per > PLUMB_MAX_WINDOW) per = PLUMB_MAX_WINDOW;
        k = (uint32_t)lround(per);
    }
    plumb_app_config cfg;
    memset(&cfg, 0, sizeof cfg);
    cfg.estimator = id;
    cfg.scale_mps2_per_rad = scale;
    cfg.null_rad = null_rad;
    cfg.lsb_rad = isnan(lsb) ? 1e-8 : lsb;
    plumb_kf_config_default(&cfg.kf, &m, form == 2 ? PLUMB_KF_FORM_ODE : PLUMB_KF_FORM_QUADRATURE,
                            sigma, k);
    const double w1 = (plumb_model_validate(&m) == PLUMB_OK) ? plumb_model_w1(&m) : 1.0;
    if (!isnan(qr)) {
        cfg.kf.q[0] = qr;
        cfg.kf.q[1] = qv;
        cfg.kf.q[2] = form == 2 ? qv * w1 * w1 : qv;
    }
    for (int i = 0; i < 3; i++) cfg.kf.x0[i] = x0[i];
    if (have_p0)
        for (int i = 0; i < 3; i++) cfg.kf.p0[i] = p0[i];
    cfg.lsq.model = m;
    cfg.lsq.window = k;
    plumb_adaline_config_default(&cfg.adaline, &m, k, sigma);
    if (!isnan(mu)) cfg.adaline.mu = mu;
    if (!isnan(eps)) cfg.adaline.eps = eps;
    if (!isnan(tol)) cfg.adaline.tol = tol;
    if (!isnan(hold_d)) cfg.adaline.hold = (uint32_t)hold_d;

    static plumb_app app; /* large (delay lines, weights): not on the stack */
    plumb_status st = plumb_app_init(&app, &cfg);
    if (st != PLUMB_OK) {
        fprintf(stderr, "plumb-hostsim offline: configuration refused: %s (window %u, dt %.9g s)\n"
                        "Try 'plumb-hostsim offline --help'.\n",
                plumb_status_str(st), k, rec.dt);
        recording_free(&rec);
        return EXIT_USAGE;
    }
    if (train) plumb_adaline_f32_train_start(&app.adaline);

    plumb_record *out = malloc(rec.n * sizeof *out);
    if (out == NULL) {
        recording_free(&rec);
        fprintf(stderr, "plumb-hostsim offline: out of memory for %zu rows\n", rec.n);
        return EXIT_INPUT;
    }
    size_t saturated = 0;
    const double t_start = now_s();
    for (size_t i = 0; i < rec.n; i++) {
        hal_sample s = {.angle_rad = (float)rec.angle[i], .seq = (uint32_t)i};
        if (!isnan(lsb)) {
            s.is_code = 1;
            s.code = hostsim_quantise(rec.angle[i], lsb, &saturated);
        }
        hal_linux_sensor_inject(&s);
        if (train) plumb_app_set_target(&app, &rec.truth[3 * i], (uint32_t)i);
        plumb_app_sample_isr(&app);
        if (plumb_app_pop(&app, &out[i]) != 0) {
            /* Cannot happen offline: one fresh sample per call. */
            fprintf(stderr, "plumb-hostsim offline: internal error: no estimate for row %zu\n", i);
            free(out);
            recording_free(&rec);
            return 1;
        }
    }
    const double t_proc = now_s() - t_start;
    if (saturated)
        fprintf(stderr, "plumb-hostsim offline: warning: %zu samples saturated the 24-bit ADC "
                        "range at --lsb-rad %g\n", saturated, lsb);
    const double t_w0 = now_s();
    const int wrc = write_output(output, &rec, out);
    const double t_write = now_s() - t_w0;
    if (stats) {
        fprintf(stderr,
                "plumb-hostsim offline: %zu samples, estimator %s, K %u\n"
                "  estimator loop: %.6f s, %.0f samples/s\n"
                "  output write:   %.6f s, %.0f rows/s\n",
                rec.n, plumb_estimator_name(id), k, t_proc, (double)rec.n / t_proc, t_write,
                (double)rec.n / t_write);
        if (id == PLUMB_ESTIMATOR_ADALINE)
            fprintf(stderr, "  adaline: %u NLMS updates, stopping rule %s\n",
                    app.adaline.updates, app.adaline.trained ? "met" : "not met");
    }
    free(out);
    recording_free(&rec);
    return wrc == 0 ? 0 : EXIT_OUTPUT;
}
