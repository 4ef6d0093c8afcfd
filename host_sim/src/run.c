/*
 * plumb-hostsim run: the simulated board on a SocketCAN bus.
 *
 * Threads: the main loop (this function) receives frames, feeds
 * SENSOR_SAMPLEs to the sensor mailbox, answers commands and sends
 * telemetry (plumb_node); in real-time mode a timer thread calls the
 * per-sample ISR function at absolute deadlines. In lock-step mode there
 * is no timer: every SENSOR_SAMPLE received runs the ISR exactly once,
 * in the main loop, so a replay is deterministic and as fast as the bus.
 */
#define _GNU_SOURCE 1
#include <errno.h>
#include <getopt.h>
#include <limits.h>
#include <math.h>
#include <poll.h>
#include <pthread.h>
#include <sched.h>
#include <signal.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>


#include "hal_linux.h"
#include "hostsim.h"
#include "options.h"
#include "plumb/node.h"
#include "plumb/weights.h"

#define usage_error(...) hostsim_usage_error("run", __VA_ARGS__)

static const char run_usage[] =
    "usage: plumb-hostsim run --can IFACE --estimator E --omega-hz F --sigma S\n"
    "           [--node N] [--lockstep | --rate-hz R] [--duration-s T]\n"
    "           [--config-file FILE] [--weights FILE] [--key KEY | --key-file FILE] [--no-rt]\n"
    "           [--gpio-chip C [--gpio-isr-line L] [--gpio-led-line L] [--gpio-drdy-line D]]\n"
    "           [estimator options]\n"
    "\n"
    "The simulated plumb board on a CAN bus (SocketCAN): it takes SENSOR_SAMPLE\n"
    "frames as its angle sensor, runs the per-sample ISR function, and sends\n"
    "telemetry, STATUS and HEARTBEAT; it answers COMMAND frames (docs/protocol.md).\n"
    "\n"
    "  --can IFACE         SocketCAN interface (vcan0, can0, ...), required\n"
    "  --node N            node number 0..15 (identifiers + N; default 0)\n"
    "  --lockstep          run the ISR once per SENSOR_SAMPLE received (no timer):\n"
    "                      deterministic, for replays and tests\n"
    "  --rate-hz R         sample rate of the ISR timer (default 1000); the\n"
    "                      model's dt is 1/R in both modes\n"
    "  --duration-s T      stop after T seconds (default: until SIGINT/SIGTERM)\n"
    "  --config-file FILE  where SAVE_CONFIG / LOAD_CONFIG keep the parameters\n"
    "                      (default: none, those commands answer STORAGE_ERROR);\n"
    "                      written atomically; refused at start when FILE is a\n"
    "                      symbolic link or not a regular file; LOAD_CONFIG takes\n"
    "                      only a file of exactly the saved size, a read-only FILE\n"
    "                      is loaded but never replaced (SAVE_CONFIG: STORAGE_ERROR)\n"
    "  --weights FILE      where SAVE_WEIGHTS keeps the trained ADALINE weights and\n"
    "                      LOAD_WEIGHTS reads them (a weights image, written\n"
    "                      atomically); at start they are loaded when --estimator is\n"
    "                      the ADALINE of their design (STATUS weights_state\n"
    "                      'loaded'; else 'mismatch' or 'corrupt', the least-squares\n"
    "                      start). Default: none (SAVE_WEIGHTS answers STORAGE_ERROR).\n"
    "                      The same rules as --config-file for links and devices\n"
    "  --key KEY           the unlock key (docs/security.md): 1 to 10 hex digits\n"
    "                      (40 bits, optional 0x). The commands that change the\n"
    "                      configuration, the estimator, training or storage are\n"
    "                      refused (LOCKED) until UNLOCK with this key (plumb-cmd\n"
    "                      --key KEY ...). Default: the key derived from the\n"
    "                      simulator's fixed device ID, printed at start\n"
    "  --key-file FILE     the key from the first line of FILE (not on the command\n"
    "                      line, where other users of the machine can read it)\n"
    "  --no-rt             do not try SCHED_FIFO and mlockall for the timer\n"
    "  --train             start ADALINE training at once (targets: TRAINING_TARGET)\n"
    "  --gpio-chip C       GPIO chip (name, path, label or number) for the lines below\n"
    "  --gpio-isr-line L   output held high while the ISR runs (offset or name)\n"
    "  --gpio-led-line L   status LED output, toggled once a second\n"
    "  --gpio-drdy-line D  data-ready input: each rising edge runs the ISR once,\n"
    "                      instead of the timer\n"
    "\n"
    "%s"
    "  (--x0, --p0, --eps, --tol and --hold are offline-only.)\n"
    "\n"
    "If the interface goes down or away while it runs, it says so on stderr,\n"
    "runs on (STATUS can_down; telemetry counted dropped) and opens it again\n"
    "when it is back (tried every 100 ms). Frames the kernel drops because\n"
    "the receive queue is full are counted (STATUS rx_overruns).\n"
    "On exit (SIGINT, SIGTERM, --duration-s) it prints the counters and, in\n"
    "real-time mode, the timer's lateness (min, max, p99) and overruns.\n"
    "Exit: 0 done, 1 bus or system error, 2 usage error (also a --config-file or\n"
    "--weights FILE refused at start; docs/formats.md).\n"
    "Example:\n"
    "  ip link add dev vcan0 type vcan && ip link set up vcan0\n"
    "  plumb-hostsim run --can vcan0 --lockstep --estimator lsq --omega-hz 2 --sigma 1e-5\n";

static volatile sig_atomic_t stop_flag;
static void on_signal(int sig)
{
    (void)sig;
    stop_flag = 1;
}

static plumb_app app;
static plumb_node node;

/* ---- timer thread (real-time mode) --------------------------------------- */

#define LATE_BUCKETS 100001u /* 1 us each, the last one is ">= 100 ms" */

typedef struct {
    double period_s;
    atomic_int stop;
    int rt;
    uint64_t ticks, overruns;
    double late_min_us, late_max_us;
    uint32_t *late_hist;
    char warn[256];
    int failed;
} timer_ctx;

static double ts_s(const struct timespec *t) { return (double)t->tv_sec + 1e-9 * (double)t->tv_nsec; }

/* One timer tick or data-ready edge: the sample source's tick (the HAL
 * runs the sample handler with the "interrupt" masked, timed). */
static void timed_isr(timer_ctx *t)
{
    hal_linux_sensor_tick();
    t->ticks++;
}

static void *timer_main(void *arg)
{
    timer_ctx *t = arg;
    if (t->rt) {
        struct sched_param sp = {.sched_priority = 80};
        const int e = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
        if (e != 0)
            (void)snprintf(t->warn, sizeof t->warn, "SCHED_FIFO not permitted (%s): timer runs "
                                                    "with normal priority", strerror(e));
    }
    const int fd = timerfd_create(CLOCK_MONOTONIC, 0);
    if (fd < 0) {
        t->failed = 1;
        return NULL;
    }
    struct timespec start;
    clock_gettime(CLOCK_MONOTONIC, &start);
    const long period_ns = (long)floor(t->period_s * 1e9 + 0.5);
    struct itimerspec its;
    memset(&its, 0, sizeof its);
    its.it_interval.tv_sec = period_ns / 1000000000L;
    its.it_interval.tv_nsec = period_ns % 1000000000L;
    its.it_value = start;
    its.it_value.tv_nsec += period_ns;
    while (its.it_value.tv_nsec >= 1000000000L) {
        its.it_value.tv_nsec -= 1000000000L;
        its.it_value.tv_sec++;
    }
    if (timerfd_settime(fd, TFD_TIMER_ABSTIME, &its, NULL) < 0) {
        t->failed = 1;
        close(fd);
        return NULL;
    }
    const double t0 = ts_s(&its.it_value);
    uint64_t k = 0;
    t->late_min_us = INFINITY;
    while (!atomic_load(&t->stop)) {
        uint64_t exp;
        if (read(fd, &exp, sizeof exp) != (ssize_t)sizeof exp) {
            if (errno == EINTR) continue;
            t->failed = 1;
            break;
        }
        struct timespec now;
        clock_gettime(CLOCK_MONOTONIC, &now);
        k += exp;
        if (exp > 1) t->overruns += exp - 1;
        /* lateness of this wake-up against its (latest) deadline */
        const double late_us = (ts_s(&now) - (t0 + (double)(k - 1) * t->period_s)) * 1e6;
        if (late_us < t->late_min_us) t->late_min_us = late_us;
        if (late_us > t->late_max_us) t->late_max_us = late_us;
        unsigned b = late_us <= 0 ? 0u : (unsigned)late_us;
        if (b >= LATE_BUCKETS) b = LATE_BUCKETS - 1u;
        t->late_hist[b]++;
        timed_isr(t);
    }
    close(fd);
    return NULL;
}

/* Data-ready mode: one ISR call per rising edge of the input line. */
static void *drdy_main(void *arg)
{
    timer_ctx *t = arg;
    while (!atomic_load(&t->stop)) {
        const int n = hal_linux_gpio_drdy_wait(50);
        if (n < 0) {
            t->failed = 1;
            break;
        }
        for (int i = 0; i < n; i++) timed_isr(t);
    }
    return NULL;
}

static double late_p99(const timer_ctx *t)
{
    const uint64_t want = (uint64_t)ceil(0.99 * (double)t->ticks);
    uint64_t seen = 0;
    for (unsigned b = 0; b < LATE_BUCKETS; b++) {
        seen += t->late_hist[b];
        if (seen >= want && want > 0) return (double)b + 1.0;
    }
    return NAN;
}

/* ---- main loop ---------------------------------------------------------- */

static void print_stats(const char *mode, const timer_ctx *t, double secs)
{
    const plumb_app_counters *a = &app.cnt;
    hal_counters h;
    hal_counters_get(&h);
    (void)fprintf(stderr,
                  "plumb-hostsim run: %s, %.3f s\n"
                  "  samples received   %u\n"
                  "  samples processed  %u\n"
                  "  samples missed     %u  (overwritten before an ISR took them)\n"
                  "  samples late       %u  (timer ticks with no new sample)\n"
                  "  telemetry dropped  %u\n"
                  "  frames ignored     %u\n"
                  "  bus errors         %u\n"
                  "  frames lost        %u  (the socket's receive queue full)\n"
                  "  link down          %u  (times the interface went down or away)\n",
                  mode, secs, h.samples_received, a->processed, h.samples_missed, h.samples_late,
                  node.cnt.tx_dropped, node.cnt.rx_ignored, h.bus_errors, h.rx_overruns,
                  hal_linux_can_link_downs());
    unsigned long rise, fall, bad;
    hal_linux_gpio_stats(&rise, &fall, &bad);
    if (rise || fall)
        (void)fprintf(stderr, "  ISR busy line      %lu rising, %lu falling edges (read-back mismatches %lu)\n",
                      rise, fall, bad);
    if (t != NULL && t->ticks > 0 && t->late_hist == NULL)
        (void)fprintf(stderr, "  data ready: %llu edges ran the ISR; ISR max %.1f us\n",
                      (unsigned long long)t->ticks, h.isr_max / 1e3);
    else if (t != NULL && t->ticks > 0)
        (void)fprintf(stderr,
                      "  timer: %llu ticks, %llu overruns; lateness min %.1f us, max %.1f us, "
                      "p99 <= %.0f us; ISR max %.1f us, mean %.2f%% of the period\n",
                      (unsigned long long)t->ticks, (unsigned long long)t->overruns, t->late_min_us,
                      t->late_max_us, late_p99(t), h.isr_max / 1e3, h.isr_load_x100 / 100.0);
}

/* What the boot load did with --weights FILE, in one line. */
static void print_boot_weights(const char *path, const plumb_node_weights *w)
{
    const int r = w->boot_result;
    if (r == PLUMB_WEIGHTS_OK && w->state == PLUMB_WSTATE_LOADED)
        (void)fprintf(stderr, "plumb-hostsim run: weights %s loaded: version %u, crc 0x%08X%s\n", path,
                      w->version, w->crc, w->trained ? ", trained" : "");
    else if (r == PLUMB_NODE_BOOT_NONE)
        (void)fprintf(stderr, "plumb-hostsim run: weights %s: none stored yet (SAVE_WEIGHTS writes "
                              "it)\n", path);
    else if (r == PLUMB_NODE_BOOT_NOT_ADALINE)
        (void)fprintf(stderr, "plumb-hostsim run: weights %s: not loaded (the estimator is not an "
                              "ADALINE)\n", path);
    else if (r == PLUMB_NODE_BOOT_REFUSED)
        (void)fprintf(stderr, "plumb-hostsim run: weights %s: refused by the estimator\n", path);
    else
        (void)fprintf(stderr, "plumb-hostsim run: weights %s refused: %s; the least-squares start\n",
                      path, plumb_weights_result_str(r));
}

/* --config-file / --weights FILE: a path the system takes (shorter than
 * PATH_MAX: never cut to another file's name), and, when FILE exists, a
 * regular file: a save replaces it (a temporary file renamed over it), so
 * a symbolic link or a device there is refused at start rather than
 * replaced. 0, or 2 after a usage error. */
static int check_store_file(const char *opt, const char *path)
{
    if (path == NULL) return 0;
    const size_t n = strlen(path);
    if (n == 0) return usage_error("%s needs a file name", opt);
    if (n >= PATH_MAX)
        return usage_error("%s: the path is %zu bytes, longer than the system takes (%d)", opt,
                           n, PATH_MAX - 1);
    struct stat st;
    if (lstat(path, &st) != 0) {
        if (errno == ENOENT) return 0; /* none yet: the first save writes it */
        return usage_error("%s %s: %s", opt, path, strerror(errno));
    }
    if (S_ISLNK(st.st_mode))
        return usage_error("%s %s is a symbolic link: refused (a save would replace the link; "
                           "give the file it points to)", opt, path);
    if (!S_ISREG(st.st_mode))
        return usage_error("%s %s is not a regular file: refused (a save would replace it)", opt,
                           path);
    return 0;
}

/* KEY: 1..10 hex digits, optional 0x (PLUMB_KEY_BITS bits). 1 and *key, or 0. */
static int parse_key(const char *s, uint64_t *key)
{
    if (s[0] == '0' && (s[1] == 'x' || s[1] == 'X')) s += 2;
    const size_t n = strlen(s);
    if (n == 0 || n > (PLUMB_KEY_BITS + 3u) / 4u) return 0;
    uint64_t v = 0;
    for (size_t i = 0; i < n; i++) {
        const char c = s[i];
        const int d = c >= '0' && c <= '9'   ? c - '0'
                      : c >= 'a' && c <= 'f' ? c - 'a' + 10
                      : c >= 'A' && c <= 'F' ? c - 'A' + 10
                                             : -1;
        if (d < 0) return 0;
        v = v << 4 | (uint64_t)d;
    }
    *key = v;
    return 1;
}

/* --key-file FILE: its first line, surrounding blanks dropped. 0, or 2
 * after a usage error. */
static int read_key_file(const char *path, uint64_t *key)
{
    FILE *f = fopen(path, "r");
    if (f == NULL) return usage_error("--key-file %s: %s", path, strerror(errno));
    char line[128];
    const int got = fgets(line, sizeof line, f) != NULL;
    struct stat st;
    const int loose = fstat(fileno(f), &st) == 0 && (st.st_mode & 0077u) != 0u;
    (void)fclose(f);
    if (!got) return usage_error("--key-file %s is empty", path);
    char *b = line;
    while (*b == ' ' || *b == '\t') b++;
    size_t n = strlen(b);
    while (n > 0 && (b[n - 1] == '\n' || b[n - 1] == '\r' || b[n - 1] == ' ' || b[n - 1] == '\t'))
        b[--n] = '\0';
    if (!parse_key(b, key))
        return usage_error("--key-file %s: the first line is not a key (1 to 10 hex digits)", path);
    if (loose)
        (void)fprintf(stderr, "plumb-hostsim run: warning: --key-file %s is readable by other users "
                              "(chmod 600)\n", path);
    return 0;
}

int hostsim_run(int argc, char **argv)
{
    enum { O_CAN = 256, O_NODE, O_LOCK, O_RATE, O_DUR, O_CFG, O_NORT, O_HELP, O_GCHIP, O_GBUSY,
           O_GLED, O_GDRDY, O_WEIGHTS, O_KEY, O_KEYFILE };
    static const struct option opts[] = {
        {"can", required_argument, 0, O_CAN},        {"node", required_argument, 0, O_NODE},
        {"lockstep", no_argument, 0, O_LOCK},        {"rate-hz", required_argument, 0, O_RATE},
        {"duration-s", required_argument, 0, O_DUR}, {"config-file", required_argument, 0, O_CFG},
        {"no-rt", no_argument, 0, O_NORT},           {"help", no_argument, 0, O_HELP},
        {"gpio-chip", required_argument, 0, O_GCHIP}, {"gpio-isr-line", required_argument, 0, O_GBUSY},
        {"gpio-led-line", required_argument, 0, O_GLED}, {"gpio-drdy-line", required_argument, 0, O_GDRDY},
        {"weights", required_argument, 0, O_WEIGHTS}, {"key", required_argument, 0, O_KEY},
        {"key-file", required_argument, 0, O_KEYFILE}, EST_LONG_OPTIONS};
    const char *gchip = NULL, *gbusy = NULL, *gled = NULL, *gdrdy = NULL;
    const char *iface = NULL, *cfgfile = NULL, *wfile = NULL, *keyfile = NULL;
    uint64_t key = 0;
    int have_key = 0;
    double node_d = 0, rate = 1000.0, duration = INFINITY;
    int lockstep = 0, rt = 1;
    est_opts eo;
    est_opts_init(&eo);
    optind = 1;
    int c;
    while ((c = getopt_long(argc, argv, ":h", opts, NULL)) != -1) {
        switch (c) {
        case O_CAN: iface = optarg; break;
        case O_NODE:
            if (!hostsim_parse_double(optarg, &node_d) || node_d != floor(node_d) || node_d < 0 ||
                node_d > PLUMB_NODE_MAX)
                return usage_error("--node must be 0..15, not '%s'", optarg);
            break;
        case O_LOCK: lockstep = 1; break;
        case O_RATE:
            if (!hostsim_parse_double(optarg, &rate) || rate <= 0 || rate > 100000)
                return usage_error("--rate-hz must be in (0, 100000], not '%s'", optarg);
            break;
        case O_DUR:
            if (!hostsim_parse_double(optarg, &duration) || duration <= 0)
                return usage_error("--duration-s must be > 0, not '%s'", optarg);
            break;
        case O_CFG: cfgfile = optarg; break;
        case O_WEIGHTS: wfile = optarg; break;
        case O_KEY:
            if (!parse_key(optarg, &key))
                return usage_error("--key must be 1 to 10 hex digits (a 40-bit key), not '%s'",
                                   optarg);
            have_key = 1;
            break;
        case O_KEYFILE: keyfile = optarg; break;
        case O_NORT: rt = 0; break;
        case O_GCHIP: gchip = optarg; break;
        case O_GBUSY: gbusy = optarg; break;
        case O_GLED: gled = optarg; break;
        case O_GDRDY: gdrdy = optarg; break;
        case 'h':
        case O_HELP: (void)printf(run_usage, est_opts_help); return 0;
        default:
            if (est_opts_parse(&eo, c, optarg, argv[optind - 1], "run") != 1) return 2;
        }
    }
    if (optind < argc) return usage_error("unexpected argument '%s'", argv[optind]);
    if (iface == NULL) return usage_error("%s", "--can IFACE is required");
    plumb_estimator_id id;
    if (est_opts_check(&eo, "run", &id) != 0) return 2;
    if (est_opts_has_extras(&eo))
        return usage_error("%s", "--x0, --p0, --eps, --tol and --hold are offline-only");
    if ((gbusy || gled || gdrdy) && gchip == NULL)
        return usage_error("%s", "the --gpio-*-line options need --gpio-chip");
    if (gchip && !(gbusy || gled || gdrdy))
        return usage_error("%s", "--gpio-chip needs at least one --gpio-*-line");
    if (gdrdy && lockstep)
        return usage_error("%s", "--gpio-drdy-line and --lockstep both choose when the ISR runs");
    if (check_store_file("--config-file", cfgfile) != 0 ||
        check_store_file("--weights", wfile) != 0)
        return 2;
    if (have_key && keyfile) return usage_error("%s", "--key and --key-file both give the key");
    if (keyfile) {
        if (read_key_file(keyfile, &key) != 0) return 2;
        have_key = 1;
    }

    plumb_params params;
    est_opts_params(&eo, id, &params);
    const uint32_t nd = (uint32_t)node_d;
    const double dt = 1.0 / rate;
    hal_linux_config_path(cfgfile);
    hal_linux_weights_path(wfile); /* read by plumb_node_init (the boot load) */
    hal_linux_set_period(dt);
    hal_linux_sensor_lockstep(lockstep);
    /* open the bus first: a missing interface is the likeliest error */
    uint32_t ids[PLUMB_PROTO_RX_IDS];
    plumb_proto_rx_ids(nd, ids);
    char err[512];
    const int fd = hal_linux_can_open(iface, ids, PLUMB_PROTO_RX_IDS, err, sizeof err);
    if (fd < 0) {
        (void)fprintf(stderr, "plumb-hostsim run: %s\n", err);
        return 1;
    }
    if (gchip && hal_linux_gpio_open(gchip, gbusy, gled, gdrdy, err, sizeof err) < 0) {
        (void)fprintf(stderr, "plumb-hostsim run: %s\n", err);
        hal_linux_can_close();
        return 1;
    }
    const plumb_status st = plumb_node_init(&node, &app, &params, dt, nd);
    if (st != PLUMB_OK) {
        hal_linux_gpio_close();
        hal_linux_can_close();
        (void)fprintf(stderr, "plumb-hostsim run: configuration refused: %s\n"
                              "Try 'plumb-hostsim run --help'.\n", plumb_status_str(st));
        return 2;
    }
    if (wfile) print_boot_weights(wfile, &node.weights);
    if (have_key)
        plumb_node_set_key(&node, key);
    else
        (void)fprintf(stderr, "plumb-hostsim run: unlock key %010llx (the simulator's default, from "
                              "its fixed device ID; --key to choose one; docs/security.md)\n",
                      (unsigned long long)node.sec.key);
    if (eo.train) (void)plumb_app_train_start(&app, 0);
    node.design_budget = UINT32_MAX; /* a host designs in microseconds: answer at once */
    hal_sensor_set_handler(plumb_app_sample_handler, &app);

    struct sigaction sa;
    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);

    timer_ctx tc;
    memset(&tc, 0, sizeof tc);
    pthread_t timer;
    if (!lockstep) {
        if (rt && mlockall(MCL_CURRENT | MCL_FUTURE) != 0)
            (void)fprintf(stderr, "plumb-hostsim run: warning: mlockall not permitted (%s)\n",
                          strerror(errno));
        tc.period_s = dt;
        tc.rt = rt;
        tc.late_hist = gdrdy ? NULL : calloc(LATE_BUCKETS, sizeof *tc.late_hist);
        if ((!gdrdy && tc.late_hist == NULL) ||
            pthread_create(&timer, NULL, gdrdy ? drdy_main : timer_main, &tc) != 0) {
            (void)fprintf(stderr, "plumb-hostsim run: cannot start the timer thread\n");
            hal_linux_can_close();
            return 1;
        }
    }
    (void)fprintf(stderr, "plumb-hostsim run: node %u on %s, %s, estimator %s, %g Hz\n", nd, iface,
                  lockstep ? "lock-step" : gdrdy ? "data ready" : "real time",
                  plumb_estimator_name(id), rate);

    struct timespec t_start, t_now;
    clock_gettime(CLOCK_MONOTONIC, &t_start);
    int rc = 0, warned = 0;
    uint32_t last_retry_ms = 0;
    while (!stop_flag) {
        clock_gettime(CLOCK_MONOTONIC, &t_now);
        if (ts_s(&t_now) - ts_s(&t_start) >= duration) break;
        if (!warned && tc.warn[0]) {
            (void)fprintf(stderr, "plumb-hostsim run: warning: %s\n", tc.warn);
            warned = 1;
        }
        if (tc.failed) {
            (void)fprintf(stderr, "plumb-hostsim run: the timer thread failed: %s\n", strerror(errno));
            rc = 1;
            break;
        }
        /* the link down: no socket to poll; the node runs on (the timer's
         * samples are estimated, telemetry is counted dropped) and the
         * interface is tried again every 100 ms */
        const int down = hal_linux_can_link_down();
        if (down != 0 && (uint32_t)(hal_millis() - last_retry_ms) >= 100u) {
            last_retry_ms = hal_millis();
            if (hal_linux_can_retry() != 0) {
                (void)fprintf(stderr, "plumb-hostsim run: CAN interface %s is back: resumed\n", iface);
            }
        }
        struct pollfd pfd = {.fd = down != 0 ? -1 : hal_linux_can_fd(), .events = POLLIN};
        const int pr = poll(&pfd, 1, plumb_node_busy(&node) ? 0 : 10);
        if (pr < 0 && errno != EINTR) {
            (void)fprintf(stderr, "plumb-hostsim run: poll: %s\n", strerror(errno));
            rc = 1;
            break;
        }
        if (pr > 0 && (pfd.revents & POLLNVAL) != 0) {
            (void)fprintf(stderr, "plumb-hostsim run: CAN socket on %s invalid\n", iface);
            rc = 1;
            break;
        } /* POLLERR / POLLHUP: the receive below reads the error (the link down) */
        for (;;) { /* drain the socket */
            hal_can_frame f;
            uint32_t ecls;
            const int r = hal_linux_can_recv(&f, &ecls);
            if (r == 0) { break; }
            if (r == HAL_LINUX_CAN_DOWN) {
                (void)fprintf(stderr, "plumb-hostsim run: CAN interface %s went down (%s): running on, "
                                      "trying it every 100 ms\n", iface, strerror(errno));
                last_retry_ms = hal_millis();
                break;
            }
            if (r < 0) {
                (void)fprintf(stderr, "plumb-hostsim run: CAN receive on %s: %s\n", iface, strerror(errno));
                rc = 1;
                stop_flag = 1;
                break;
            }
            if (ecls != 0) { continue; } /* counted by the HAL */
            plumb_node_route(&node, &f);
            if (lockstep) { plumb_node_poll(&node, hal_millis()); } /* telemetry of that sample */
        }
        const uint32_t now = hal_millis();
        hal_linux_gpio_led((int)((now / 1000u) & 1u));
        plumb_node_poll(&node, now);
    }
    if (!lockstep) {
        atomic_store(&tc.stop, 1);
        pthread_join(timer, NULL);
    }
    /* the last status: counters as they end */
    for (unsigned p = 0; p < PLUMB_NODE_STATUS_PAGES; p++) {
        node.next_status_ms = 0;
        plumb_node_poll(&node, hal_millis());
    }
    clock_gettime(CLOCK_MONOTONIC, &t_now);
    print_stats(lockstep ? "lock-step" : gdrdy ? "data ready" : "real time",
                lockstep ? NULL : &tc, ts_s(&t_now) - ts_s(&t_start));
    free(tc.late_hist);
    hal_linux_gpio_close();
    hal_linux_can_close();
    return rc;
}
