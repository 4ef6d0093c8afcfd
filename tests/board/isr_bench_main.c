/*
 * plumb-isr-bench.elf: the worst case of every estimator's `_step` on the
 * Cortex-M4, counted in QEMU (isr_bench.h: every call timed on its own),
 * printed on the console (USART2) for tools/plumb_tools/isr_bench.py:
 *
 *   BENCH calibration I.III              instructions per SysTick tick
 *   BENCH harness H.H                    instructions subtracted per call
 *   BENCH part NAME MEAN ...             building blocks (mean)
 *   BENCH row NAME K N MEANx10 MAXx10 MAXAT STEP_BOUND CPIx100
 *   BENCH isr NAME K N MEANx10 MAXx10 ISR_BOUND      (the whole-ISR hook)
 *   BENCH check adaline-q31 K DIGEST     (nlms_check.h: equal to the host's)
 *   BENCH DONE
 *
 * Rows: kf (covariance updating, from the start), kf+steady (after the
 * gains reached their fixed point), lsq, adaline (frozen), adaline+train,
 * ekf (after K + 8 samples: the acquisition, then its block-end step tests),
 * ekf+step (once the detector is armed; a step of 100 sigma_0 at the 64th
 * timed call: the detection, placing and restart are timed),
 * and the q31 of each, at K = 64, 256, 512 and PLUMB_MAX_WINDOW (when
 * larger; the Kalman filters have no window: K only moves where the timed
 * calls start). Each row is one entry of `kinds` (its instance's init, its
 * call, its hooks): no code here depends on the kind of estimator. A row times N = max(2 K, 256) consecutive calls (at least two
 * windows: two rebases of the window energy, every slot of the delay
 * line) after the window is full, or after the Kalman gains are steady for
 * the +steady rows; ADALINE rows with +train train on every call (hold =
 * infinity, targets off the input so the error never vanishes). The
 * estimators are the bench's own static instances (one at a time, in a
 * union), configured as the board's defaults are: 1 kHz, a 10 Hz pendulum,
 * sigma_0 = 1e-5 rad, lsb 1e-8 rad, Kalman memory = K, the ekf's field
 * configuration (plumb_ekf_config_default).
 *
 * STEP_BOUND is the cost model's bound for the row (plumb_cost_step_cycles,
 * cost.h), CPIx100 its cycles per instruction: plumb-isr-bench fails when
 * MAX x CPI exceeds the bound, or when MAX exceeds 1.25 x MEAN.
 */
#include <math.h>
#include <string.h>

#include "isr_bench.h"
#include "nlms_check.h"
#include "plumb/adaline.h"
#include "plumb/cost.h"
#include "plumb/ekf.h"
#include "plumb/kf.h"
#include "plumb/lsq.h"
#include "regs.h"

/* ---- measurement --------------------------------------------------------- */

static double insn_per_tick = 1.0, harness = 0.0;

static inline uint32_t now(void) { return SYSTICK->VAL; } /* 24-bit down-counter */

__attribute__((noinline)) static void spin(uint32_t n)
{
    __asm volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(n));
}

static void calibrate(void)
{
    const uint32_t n = 200000u; /* 2 instructions per iteration */
    const uint32_t a = now();
    spin(n);
    const uint32_t b = now();
    insn_per_tick = 2.0 * n / (double)((a - b) & 0xFFFFFFu);
}

static bench_stats measure_raw(bench_call fn, void *ctx, uint32_t n)
{
    uint64_t sum = 0;
    uint32_t mx = 0, at = 0;
    for (uint32_t i = 0; i < n; i++) {
        const uint32_t a = now();
        fn(ctx, i);
        const uint32_t d = (a - now()) & 0xFFFFFFu;
        sum += d;
        if (d > mx) {
            mx = d;
            at = i;
        }
    }
    bench_stats st = {n, (double)sum * insn_per_tick / n, mx * insn_per_tick, at};
    return st;
}

bench_stats bench_measure(bench_call fn, void *ctx, uint32_t n)
{
    bench_stats st = measure_raw(fn, ctx, n);
    st.mean -= harness;
    st.max -= harness;
    return st;
}

__attribute__((noinline)) static void empty_call(void *ctx, uint32_t i)
{
    (void)ctx, (void)i;
    __asm volatile("");
}

/* ---- inputs ---------------------------------------------------------------- */

#define RATE_HZ 1000.0
#define OMEGA (6.283185307179586 * 10.0)
#define LSB_RAD 1e-8
#define NMAX (2u * PLUMB_MAX_WINDOW + 512u)

static int32_t codes[NMAX];

static void make_inputs(void)
{
    uint32_t r = 12345u;
    for (uint32_t i = 0; i < NMAX; i++) {
        r = r * 1664525u + 1013904223u; /* LCG */
        const double osc = 2e6 * sin(OMEGA * (double)i / RATE_HZ);
        codes[i] = 3000000 + (int32_t)floor(osc + 0.5) + (int32_t)(r >> 22) - 512;
    }
}

int32_t bench_code(uint32_t i) { return codes[i % NMAX]; }
float bench_angle(uint32_t i) { return (float)codes[i % NMAX] * 1e-8f; }

/* training targets, off the input (rad; codes * 2^8 for q31) */
static const float target_f[3] = {0.03f, 0.01f, -0.005f};
static const int32_t target_q[3] = {768000000, 256000000, -128000000};

/* ---- the estimators under test ---------------------------------------------- */

static union {
    plumb_kf_f32 kf;
    plumb_kf_q31 kfq;
    plumb_lsq_f32 lsq;
    plumb_lsq_q31 lsqq;
    plumb_adaline_f32 ada;
    plumb_adaline_q31 adaq;
    plumb_ekf_f32 ekf;
    plumb_ekf_q31 ekfq;
} u;
static plumb_estimate est;
static plumb_estimate_q31 estq;
static uint32_t offset; /* sample index of call 0 of a row */

static void call_kf(void *c, uint32_t i) { (void)c; plumb_kf_f32_step(&u.kf, bench_angle(offset + i), &est); }
static void call_kfq(void *c, uint32_t i) { (void)c; plumb_kf_q31_step(&u.kfq, bench_code(offset + i), &estq); }
static void call_lsq(void *c, uint32_t i) { (void)c; plumb_lsq_f32_step(&u.lsq, bench_angle(offset + i), &est); }
static void call_lsqq(void *c, uint32_t i) { (void)c; plumb_lsq_q31_step(&u.lsqq, bench_code(offset + i), &estq); }
static void call_ada(void *c, uint32_t i)
{
    plumb_adaline_f32_step(&u.ada, bench_angle(offset + i), c ? target_f : NULL, &est);
}
static void call_adaq(void *c, uint32_t i)
{
    plumb_adaline_q31_step(&u.adaq, bench_code(offset + i), c ? target_q : NULL, &estq);
}
static void call_ekf(void *c, uint32_t i) { (void)c; plumb_ekf_f32_step(&u.ekf, bench_angle(offset + i), &est); }
static void call_ekfq(void *c, uint32_t i) { (void)c; plumb_ekf_q31_step(&u.ekfq, bench_code(offset + i), &estq); }
/* +step: a step of alpha_r of 1e-3 rad (100 sigma_0) at the 64th timed call
 * (offset > 0: not during the warm-up), so the timed calls include the
 * block end, the window tests, the placing and the restart (ekf.h) */
#define STEP_AT 64u
static void call_ekf_step(void *c, uint32_t i)
{
    (void)c;
    const float a = bench_angle(offset + i) + (offset > 0u && i >= STEP_AT ? 1e-3f : 0.0f);
    plumb_ekf_f32_step(&u.ekf, a, &est);
}
static void call_ekfq_step(void *c, uint32_t i)
{
    (void)c;
    const int32_t z = bench_code(offset + i) + (offset > 0u && i >= STEP_AT ? 100000 : 0);
    plumb_ekf_q31_step(&u.ekfq, z, &estq);
}

static plumb_model_config model(void)
{
    const plumb_model_config m = {1.0 / RATE_HZ, OMEGA, 0.0, PLUMB_EQ_STABLE, 0.0};
    return m;
}

/* Each estimator's instance built as the board's defaults build it. */
static plumb_kf_config kf_cfg(uint32_t k)
{
    const plumb_model_config m = model();
    plumb_kf_config c;
    plumb_kf_config_default(&c, &m, PLUMB_KF_FORM_QUADRATURE, 1e-5, k);
    return c;
}
static plumb_adaline_config ada_cfg(uint32_t k)
{
    const plumb_model_config m = model();
    plumb_adaline_config c;
    plumb_adaline_config_default(&c, &m, k, 1e-5);
    c.hold = 0xFFFFFFFFu; /* never stop: every call trains */
    return c;
}
static plumb_ekf_config ekf_cfg(void)
{
    const plumb_model_config m = model();
    plumb_ekf_config c;
    plumb_ekf_config_default(&c, &m, 1e-5);
    return c;
}
static plumb_status init_kf(uint32_t k) { const plumb_kf_config c = kf_cfg(k); return plumb_kf_f32_init(&u.kf, &c); }
static plumb_status init_kfq(uint32_t k) { const plumb_kf_config c = kf_cfg(k); return plumb_kf_q31_init(&u.kfq, &c, LSB_RAD); }
static plumb_status init_lsq(uint32_t k) { const plumb_lsq_config c = {model(), k}; return plumb_lsq_f32_init(&u.lsq, &c); }
static plumb_status init_lsqq(uint32_t k) { const plumb_lsq_config c = {model(), k}; return plumb_lsq_q31_init(&u.lsqq, &c); }
static plumb_status init_ada(uint32_t k) { const plumb_adaline_config c = ada_cfg(k); return plumb_adaline_f32_init(&u.ada, &c); }
static plumb_status init_adaq(uint32_t k) { const plumb_adaline_config c = ada_cfg(k); return plumb_adaline_q31_init(&u.adaq, &c, LSB_RAD); }
static plumb_status init_ekf(uint32_t k) { (void)k; const plumb_ekf_config c = ekf_cfg(); return plumb_ekf_f32_init(&u.ekf, &c); }
static plumb_status init_ekfq(uint32_t k) { (void)k; const plumb_ekf_config c = ekf_cfg(); return plumb_ekf_q31_init(&u.ekfq, &c, LSB_RAD); }

/* the Kalman gains reached their fixed point (kf.h) */
static int steady_kf(void) { return (int)(u.kf.steady >> 31); }
static int steady_kfq(void) { return (int)(u.kfq.steady >> 31); }
/* the step detector is armed and idle (ekf.h): acquired, arming blocks
 * done, a block stored, no test pending */
static int armed(const plumb_ekf_core *c)
{
    return c->acquired && c->arm == 0u && c->nblocks >= 1u && !c->stored && !c->test_n;
}
static int armed_ekf(void) { return armed(&u.ekf.c); }
static int armed_ekfq(void) { return armed(&u.ekfq.c); }
static void train_ada(void) { plumb_adaline_f32_train_start(&u.ada); }
static void train_adaq(void) { plumb_adaline_q31_train_start(&u.adaq); }

typedef struct {
    const char *name;
    plumb_cost_est est;
    plumb_status (*init)(uint32_t k); /* build the row's instance in u */
    bench_call call;
    uint32_t warmup;                  /* 0: timed from sample 0; 1: after K + 8 samples */
    int (*steady)(void);              /* +steady: timed once this says 1 */
    void (*train)(void);              /* +train: started before, targets on every call */
} row_kind;

#define FROM_START 0u
#define AFTER_WINDOW 1u
static const row_kind kinds[] = {
    {"kf", PLUMB_COST_KF, init_kf, call_kf, FROM_START, NULL, NULL},
    {"kf+steady", PLUMB_COST_KF, init_kf, call_kf, FROM_START, steady_kf, NULL},
    {"lsq", PLUMB_COST_LSQ, init_lsq, call_lsq, AFTER_WINDOW, NULL, NULL},
    {"adaline", PLUMB_COST_ADALINE, init_ada, call_ada, AFTER_WINDOW, NULL, NULL},
    {"adaline+train", PLUMB_COST_ADALINE, init_ada, call_ada, AFTER_WINDOW, NULL, train_ada},
    {"ekf", PLUMB_COST_EKF, init_ekf, call_ekf, AFTER_WINDOW, NULL, NULL},
    {"ekf+step", PLUMB_COST_EKF, init_ekf, call_ekf_step, FROM_START, armed_ekf, NULL},
    {"kf-q31", PLUMB_COST_KF_Q31, init_kfq, call_kfq, FROM_START, NULL, NULL},
    {"kf-q31+steady", PLUMB_COST_KF_Q31, init_kfq, call_kfq, FROM_START, steady_kfq, NULL},
    {"lsq-q31", PLUMB_COST_LSQ_Q31, init_lsqq, call_lsqq, AFTER_WINDOW, NULL, NULL},
    {"adaline-q31", PLUMB_COST_ADALINE_Q31, init_adaq, call_adaq, AFTER_WINDOW, NULL, NULL},
    {"adaline-q31+train", PLUMB_COST_ADALINE_Q31, init_adaq, call_adaq, AFTER_WINDOW, NULL,
     train_adaq},
    {"ekf-q31", PLUMB_COST_EKF_Q31, init_ekfq, call_ekfq, AFTER_WINDOW, NULL, NULL},
    {"ekf-q31+step", PLUMB_COST_EKF_Q31, init_ekfq, call_ekfq_step, FROM_START, armed_ekfq, NULL},
};

/* Set up u for a row; returns the call, or NULL when the row cannot run. */
static bench_call setup(const row_kind *r, uint32_t k, void **ctx)
{
    *ctx = NULL;
    offset = 0;
    if (r->init(k) != PLUMB_OK) return NULL;
    uint32_t i = 0;
    if (r->steady != NULL) {
        /* run until the covariance reached its fixed point (kf.h) */
        for (; i < 400000u && !r->steady(); i++) r->call(NULL, i);
        if (!r->steady()) return NULL;
    } else if (r->warmup == AFTER_WINDOW) {
        /* fill the window (plus a few): the steady state, not the start-up */
        for (; i < k + 8u; i++) r->call(NULL, i);
    }
    offset = i;
    if (r->train != NULL) {
        r->train();
        *ctx = (void *)1; /* with targets */
    }
    return r->call;
}

static void parts(void)
{
    static plumb_dline_f32 dl;
    plumb_dline_f32_init(&dl, 64);
    int32_t c, s;
    volatile int32_t sink = 0;
    uint32_t a = now();
    for (uint32_t i = 0; i < 256; i++) {
        plumb_sincos_q31(i * 0x9E3779B9u, &c, &s);
        sink += c + s;
    }
    const double t_sincos = ((a - now()) & 0xFFFFFFu) * insn_per_tick / 256.0;
    a = now();
    for (uint32_t i = 0; i < 256; i++) (void)plumb_dline_f32_push(&dl, (float)i);
    const double t_push = ((a - now()) & 0xFFFFFFu) * insn_per_tick / 256.0;
    static float w[3 * 64];
    float y[3];
    a = now();
    for (uint32_t i = 0; i < 256; i++) plumb_dot3_f32(w, dl.buf, 64, y);
    const double t_dot = ((a - now()) & 0xFFFFFFu) * insn_per_tick / 256.0;
    bench_printf("BENCH part sincos_q31 %lu dline_push %lu dot3_f32(64) %lu\n",
                 (unsigned long)(t_sincos + 0.5), (unsigned long)(t_push + 0.5),
                 (unsigned long)(t_dot + 0.5));
    (void)sink;
}

static unsigned long x10(double v) { return v <= 0.0 ? 0ul : (unsigned long)(v * 10.0 + 0.5); }

void bench_print_isr(const char *name, plumb_cost_est e, uint32_t k, int training,
                     int companion, const bench_stats *st)
{
    bench_printf("BENCH isr %s %lu %lu %lu %lu %lu\n", name, (unsigned long)k,
                 (unsigned long)st->n, x10(st->mean), x10(st->max),
                 (unsigned long)plumb_cost_isr_cycles_with(e, k, training, companion));
}

__attribute__((weak)) void isr_bench_app_rows(void) {}

int main(void)
{
    SYSTICK->LOAD = 0xFFFFFFu;
    SYSTICK->VAL = 0;
    SYSTICK->CTRL = SYSTICK_ENABLE | SYSTICK_CLKSOURCE; /* no interrupt */
    calibrate();
    bench_printf("BENCH calibration %lu.%03lu instructions per SysTick tick\n",
                 (unsigned long)insn_per_tick,
                 (unsigned long)(insn_per_tick * 1000.0 + 0.5) % 1000u);
    const bench_stats h = measure_raw(empty_call, NULL, 1024u);
    harness = h.mean;
    bench_printf("BENCH harness %lu.%lu\n", x10(harness) / 10u, x10(harness) % 10u);
    bench_printf("BENCH model safety %lu overhead %lu\n", (unsigned long)PLUMB_COST_SAFETY_X100,
                 (unsigned long)PLUMB_COST_ISR_OVERHEAD_CYCLES);
    make_inputs();
    parts();
    uint32_t ks[4] = {64, 256, 512, PLUMB_MAX_WINDOW};
    const unsigned nk = PLUMB_MAX_WINDOW > 512u ? 4u : 3u;
    for (unsigned ki = 0; ki < nk; ki++) {
        const uint32_t k = ks[ki];
        if (k > PLUMB_MAX_WINDOW) continue;
        for (unsigned r = 0; r < sizeof kinds / sizeof kinds[0]; r++) {
            void *ctx;
            const bench_call fn = setup(&kinds[r], k, &ctx);
            if (fn == NULL) {
                bench_printf("BENCH skip %s %lu %s\n", kinds[r].name, (unsigned long)k,
                             kinds[r].steady ? "gains not steady within 400000 samples"
                                             : "configuration refused");
                continue;
            }
            const uint32_t n = 2u * k > 256u ? 2u * k : 256u;
            const bench_stats st = bench_measure(fn, ctx, n);
            const int train = kinds[r].train != NULL;
            const plumb_cost_line *l = plumb_cost_line_of(kinds[r].est, train);
            bench_printf("BENCH row %s %lu %lu %lu %lu %lu %lu %lu\n", kinds[r].name,
                         (unsigned long)k, (unsigned long)n, x10(st.mean), x10(st.max),
                         (unsigned long)st.max_at,
                         (unsigned long)plumb_cost_step_cycles(kinds[r].est, k, train),
                         (unsigned long)(l ? l->cpi_x100 : 0u));
        }
    }
    /* the NLMS kernels against the host's C twins (nlms_check.h) */
    for (unsigned ki = 0; ki < nk; ki++)
        bench_printf("BENCH check adaline-q31 %lu %08lx\n", (unsigned long)ks[ki],
                     (unsigned long)nlms_check_q31(&u.adaq, ks[ki]));
    isr_bench_app_rows();
    bench_puts("BENCH DONE\n");
    for (;;) {}
}
