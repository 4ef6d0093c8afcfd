/*
 * plumb-isr-bench.elf: the whole-ISR rows (isr_bench.h's hook). For every
 * estimator row of isr_bench_main.c (same names, same K = 64, 256, 512 and
 * PLUMB_MAX_WINDOW when larger, same model: 1 kHz, 10 Hz, sigma_0 1e-5 rad,
 * lsb 1e-8 rad, Kalman memory = K, ADALINE hold = infinity, the ekf's field
 * configuration) a static
 * plumb_app is configured through the user parameters (plumb_params_default,
 * plumb_params_to_config, as the CAN handler does), its window filled (or
 * the Kalman gains run to their fixed point for the +steady rows), then
 * plumb_app_process is timed per call over N = max(2 K, 256) samples given
 * as ADC codes (is_code = 1, as the board's data-ready ISR gives them).
 *
 * What a call measures: what the sample ISR runs in plumb_app_process - the
 * target ring, the code -> rad conversion (and back for the fixed-point
 * estimators), the estimator's step, the acceleration, the non-finite
 * check and the record push - plus the bench's hal_sample construction
 * (bench_code), as the estimator rows include theirs. Not the ADC's SPI
 * frame read, nor exception entry and exit.
 *
 * The calls are timed in chunks of PLUMB_TARGET_RING: before a chunk, the
 * training targets of its samples are handed over (+train rows, one per
 * sample, plumb_app_set_target), after it the record queue is drained, both
 * outside the timed calls, so every timed call finds its target at the head
 * of the ring and room in the queue (the queue-full path is not measured).
 * A row whose counters show anything else (a record dropped, a target not
 * used, a non-finite estimate) is printed as skipped with the reason.
 */
#include <string.h>

#include "hal/hal.h"
#include "isr_bench.h"
#include "plumb/app.h"
#include "plumb/params.h"

/* The bench image has no HAL: plumb_app's main-loop functions used here
 * (plumb_app_init's swap, plumb_app_train) mask the sample ISR around a few
 * stores with these. There is no sample interrupt in this image (everything
 * runs from main), so there is nothing to mask: no-ops. */
void hal_isr_lock(void) {}
void hal_isr_unlock(void) {}

#define RATE_HZ 1000.0
#define CHUNK PLUMB_TARGET_RING /* calls per timed chunk: one target each */
_Static_assert(CHUNK <= PLUMB_SPSC_CAPACITY, "a chunk's records must fit in the queue");

static plumb_app app; /* about 35 KB at PLUMB_MAX_WINDOW = 512 */
static uint32_t base;  /* sample index (and seq) of call 0 of the chunk being timed */

/* training targets, rad, off the input as in the estimator rows (the q31
 * variant quantises them to the same codes * 2^8 as its targets there) */
static const float target[3] = {0.03f, 0.01f, -0.005f};

static void process(uint32_t n)
{
    const hal_sample s = {.code = bench_code(n), .angle_rad = 0.0f, .is_code = 1, .seq = n};
    plumb_app_process(&app, &s);
}

static void call(void *ctx, uint32_t i)
{
    (void)ctx;
    process(base + i);
}

static void drain(void)
{
    plumb_record r;
    while (plumb_app_pop(&app, &r) == 0) {}
}

/* A row: an estimator (its name from the app's table, plumb_estimator_name)
 * and a variant: "+train" (an ADALINE training on every call), "+steady"
 * (a Kalman filter timed once its gains are steady: `steady` says when) or
 * "+companion" (a window estimator with retune and step_restart set, so the
 * companion ekf runs in the ISR beside it: timed once the companion's step
 * detector is armed, app.h). */
typedef struct {
    plumb_estimator_id id;
    const char *variant;
    int train;
    int (*steady)(const plumb_est_any *e);
    int companion;
} app_row;

static int kf_steady(const plumb_est_any *e) { return (int)(e->kf.steady >> 31); }
static int kf_q31_steady(const plumb_est_any *e) { return (int)(e->kf_q31.steady >> 31); }

static const app_row rows[] = {
    {PLUMB_ESTIMATOR_KF, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_KF, "+steady", 0, kf_steady, 0},
    {PLUMB_ESTIMATOR_LSQ, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_ADALINE, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_ADALINE, "+train", 1, NULL, 0},
    {PLUMB_ESTIMATOR_EKF, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_KF_Q31, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_KF_Q31, "+steady", 0, kf_q31_steady, 0},
    {PLUMB_ESTIMATOR_LSQ_Q31, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_ADALINE_Q31, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_ADALINE_Q31, "+train", 1, NULL, 0},
    {PLUMB_ESTIMATOR_EKF_Q31, "", 0, NULL, 0},
    {PLUMB_ESTIMATOR_LSQ, "+companion", 0, NULL, 1},
    {PLUMB_ESTIMATOR_ADALINE, "+companion", 0, NULL, 1},
    {PLUMB_ESTIMATOR_LSQ_Q31, "+companion", 0, NULL, 1},
    {PLUMB_ESTIMATOR_ADALINE_Q31, "+companion", 0, NULL, 1},
};

/* "kf+steady", "ekf-q31", ...: the estimator rows' names */
static const char *row_name(const app_row *r)
{
    static char buf[32];
    const char *n = plumb_estimator_name(r->id);
    const size_t a = strlen(n), b = strlen(r->variant);
    if (a + b >= sizeof buf) return n;
    memcpy(buf, n, a);
    memcpy(buf + a, r->variant, b + 1u);
    return buf;
}

/* the companion's step detector armed and idle (as the ekf+step rows) */
static int comp_armed(void)
{
    const plumb_ekf_core *c = &app.comp.c;
    return c->acquired && c->arm == 0u && c->nblocks >= 1u && !c->stored && !c->test_n;
}

static int kf_steady_now(const app_row *r)
{
    return r->steady(&atomic_load(&app.active)->est);
}

/* Configure the app for the row and bring it to its steady state; returns
 * the sample index of the first timed call (*why set when the row cannot
 * run). */
static uint32_t setup(const app_row *r, uint32_t k, const char **why)
{
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_ESTIMATOR] = (double)r->id;
    p.v[PLUMB_P_OMEGA_HZ] = 10.0;
    p.v[PLUMB_P_WINDOW] = (double)k;
    /* Kalman memory K as in the estimator rows (the default is 16 periods) */
    const double sigma = p.v[PLUMB_P_SIGMA], m = 2.0 / (double)k;
    p.v[PLUMB_P_Q_R] = p.v[PLUMB_P_Q_V] = sigma * sigma * m * m;
    if (r->companion) p.v[PLUMB_P_RETUNE] = p.v[PLUMB_P_STEP_RESTART] = 1.0;
    plumb_app_config cfg;
    plumb_params_to_config(&p, 1.0 / RATE_HZ, 0.0, &cfg);
    cfg.adaline.hold = 0xFFFFFFFFu; /* never stop: every +train call trains */
    *why = NULL;
    if (plumb_app_init(&app, &cfg) != PLUMB_OK) {
        *why = "configuration refused";
        return 0;
    }
    uint32_t n = 0;
    if (r->steady != NULL) {
        for (; n < 400000u && !kf_steady_now(r); n++) {
            process(n);
            drain();
        }
        if (!kf_steady_now(r)) *why = "gains not steady within 400000 samples";
        return n;
    }
    /* fill the window (plus a few): the steady state, not the start-up */
    for (; n < k + 8u; n++) {
        process(n);
        drain();
    }
    if (r->companion) { /* and the companion's detector armed (retunes run in the poll) */
        for (; n < 400000u && !comp_armed(); n++) {
            process(n);
            drain();
            (void)plumb_app_poll(&app, 64u);
        }
        if (!comp_armed()) *why = "companion not armed within 400000 samples";
    }
    if (r->train && plumb_app_train(&app, 1) != PLUMB_OK) *why = "training refused";
    return n;
}

/* Time N calls from sample `first`, CHUNK at a time. */
static bench_stats measure(uint32_t first, uint32_t n, int train)
{
    bench_stats all = {n, 0.0, 0.0, 0};
    double sum = 0.0;
    for (uint32_t done = 0; done < n;) {
        const uint32_t c = n - done < CHUNK ? n - done : CHUNK;
        base = first + done;
        if (train)
            for (uint32_t j = 0; j < c; j++) (void)plumb_app_set_target(&app, target, base + j);
        const bench_stats st = bench_measure(call, NULL, c);
        drain();
        sum += st.mean * (double)c;
        if (done == 0 || st.max > all.max) {
            all.max = st.max;
            all.max_at = done + st.max_at;
        }
        done += c;
    }
    all.mean = sum / (double)n;
    return all;
}

void isr_bench_app_rows(void)
{
    const uint32_t ks[4] = {64, 256, 512, PLUMB_MAX_WINDOW};
    const unsigned nk = PLUMB_MAX_WINDOW > 512u ? 4u : 3u;
    for (unsigned ki = 0; ki < nk; ki++) {
        const uint32_t k = ks[ki];
        if (k > PLUMB_MAX_WINDOW) continue;
        for (unsigned ri = 0; ri < sizeof rows / sizeof rows[0]; ri++) {
            const app_row *r = &rows[ri];
            const char *why;
            const uint32_t first = setup(r, k, &why);
            if (why != NULL) {
                bench_printf("BENCH skip isr:%s %lu %s\n", row_name(r), (unsigned long)k, why);
                continue;
            }
            const uint32_t n = 2u * k > 256u ? 2u * k : 256u;
            const plumb_app_counters c0 = app.cnt;
            const bench_stats st = measure(first, n, r->train);
            const plumb_app_counters c1 = app.cnt;
            if (c1.queue_full != c0.queue_full || c1.nonfinite != c0.nonfinite ||
                c1.targets_dropped != c0.targets_dropped ||
                c1.targets_used - c0.targets_used != (r->train ? n : 0u)) {
                bench_printf("BENCH skip isr:%s %lu counters: queue_full %lu nonfinite %lu "
                             "targets used %lu dropped %lu\n",
                             row_name(r), (unsigned long)k,
                             (unsigned long)(c1.queue_full - c0.queue_full),
                             (unsigned long)(c1.nonfinite - c0.nonfinite),
                             (unsigned long)(c1.targets_used - c0.targets_used),
                             (unsigned long)(c1.targets_dropped - c0.targets_dropped));
                continue;
            }
            /* the cost model's ids are the estimator ids (cost.h) */
            bench_print_isr(row_name(r), (plumb_cost_est)r->id, k, r->train, r->companion, &st);
        }
    }
}
