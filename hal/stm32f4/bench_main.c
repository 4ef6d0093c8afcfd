/*
 * plumb-isr-bench.elf: instructions per sample of every estimator on the
 * Cortex-M4, counted deterministically in QEMU (-icount shift=0: one
 * instruction per virtual nanosecond) with SysTick as the clock, the same
 * sources and flags as plumb.elf. Printed on the console (USART2) as
 * "BENCH name K step isr" lines, then "BENCH DONE"; tools/plumb_tools/
 * isr_bench.py runs it and prints the table against the targets.
 *
 * step: the estimator's _step function alone; isr: the whole sample ISR
 * body (plumb_app_sample_isr: sensor read, target hand-over, estimator,
 * acceleration, queue push). Each is the mean over BATCH calls x REPS, the
 * harness around the calls (measured with an empty call) subtracted.
 */
#include <string.h>

#include "board.h"
#include "plumb/app.h"
#include "regs.h"

plumb_app board_app; /* hal_board.c's TIM2 handler refers to it */
static plumb_app_config cfg;
#define BATCH 32u /* below the record queue's 64: no full-queue path */
#define REPS 8u

static uint32_t now(void) { return SYSTICK->VAL; } /* down-counter */
static uint32_t elapsed(uint32_t a, uint32_t b) { return (a - b) & 0xFFFFFFu; }

__attribute__((noinline)) static void spin(uint32_t n)
{
    __asm volatile("1: subs %0, %0, #1\n bne 1b" : "+r"(n));
}
__attribute__((noinline)) static void empty(void) { __asm volatile(""); }

static double insn_per_tick;

static void calibrate(void)
{
    const uint32_t n = 200000u; /* 2 instructions per iteration */
    const uint32_t a = now();
    spin(n);
    const uint32_t b = now();
    insn_per_tick = 2.0 * n / (double)elapsed(a, b);
}

static int32_t codes[BATCH];
static float targets[BATCH][3];
static plumb_estimate est;
static plumb_estimate_q31 estq;

/* mean instructions of one call of `what` (0: step, 1: ISR, 2: harness). */
static double run(plumb_estimator_id id, int what, int train)
{
    uint64_t total = 0;
    for (uint32_t r = 0; r < REPS; r++) {
        plumb_record rec;
        while (plumb_app_pop(&board_app, &rec) == 0) {}
        const uint32_t a = now();
        for (uint32_t i = 0; i < BATCH; i++) {
            const int32_t c = codes[i];
            const float *t = train ? targets[i] : NULL;
            if (what == 1) {
                board_sensor_put(c, i);
                if (t) plumb_app_set_target(&board_app, t, i);
                plumb_app_sample_isr(&board_app);
                continue;
            }
            if (what == 2) {
                board_sensor_put(c, i);
                if (t) plumb_app_set_target(&board_app, t, i);
                empty();
                continue;
            }
            const float x = (float)c * 1e-8f;
            switch (id) {
            case PLUMB_ESTIMATOR_KF: plumb_kf_f32_step(&board_app.kf, x, &est); break;
            case PLUMB_ESTIMATOR_LSQ: plumb_lsq_f32_step(&board_app.lsq, x, &est); break;
            case PLUMB_ESTIMATOR_ADALINE: plumb_adaline_f32_step(&board_app.adaline, x, t, &est); break;
            case PLUMB_ESTIMATOR_KF_Q31: plumb_kf_q31_step(&board_app.kf_q31, c, &estq); break;
            case PLUMB_ESTIMATOR_LSQ_Q31: plumb_lsq_q31_step(&board_app.lsq_q31, c, &estq); break;
            default: {
                int32_t tq[3] = {0, 0, 0};
                if (t)
                    for (int k = 0; k < 3; k++) tq[k] = (int32_t)(t[k] * 2.56e10f);
                plumb_adaline_q31_step(&board_app.adaline_q31, c, t ? tq : NULL, &estq);
                break;
            }
            }
        }
        total += elapsed(a, now());
    }
    return (double)total * insn_per_tick / (BATCH * REPS);
}

/* the harness of a step run: the loop, the input conversion, the switch */
static double step_harness(void)
{
    uint64_t total = 0;
    for (uint32_t r = 0; r < REPS; r++) {
        const uint32_t a = now();
        for (uint32_t i = 0; i < BATCH; i++) {
            volatile float x = (float)codes[i] * 1e-8f;
            (void)x;
            empty();
        }
        total += elapsed(a, now());
    }
    return (double)total * insn_per_tick / (BATCH * REPS);
}

/* mean instructions of the building blocks (for the table's notes) */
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
    const double t_sincos = elapsed(a, now()) * insn_per_tick / 256.0;
    a = now();
    for (uint32_t i = 0; i < 256; i++) (void)plumb_dline_f32_push(&dl, (float)i);
    const double t_push = elapsed(a, now()) * insn_per_tick / 256.0;
    float y[3];
    a = now();
    for (uint32_t i = 0; i < 256; i++) plumb_dot3_f32(board_app.lsq.coef, dl.buf, 64, y);
    const double t_dot = elapsed(a, now()) * insn_per_tick / 256.0;
    console_printf("BENCH part sincos_q31 %lu dline_push %lu dot3_f32(64) %lu\n",
                   (unsigned long)t_sincos, (unsigned long)t_push, (unsigned long)t_dot);
    (void)sink;
}

static void setup(uint32_t k, plumb_estimator_id id, int train)
{
    const plumb_model_config m = {1e-3, 6.283185307179586 * 10.0, 0.0, PLUMB_EQ_STABLE, 0.0};
    memset(&cfg, 0, sizeof cfg);
    cfg.estimator = id;
    plumb_kf_config_default(&cfg.kf, &m, PLUMB_KF_FORM_QUADRATURE, 1e-5, k);
    cfg.lsq.model = m;
    cfg.lsq.window = k;
    plumb_adaline_config_default(&cfg.adaline, &m, k, 1e-5);
    cfg.adaline.hold = 0xFFFFFFFFu; /* never stop: every sample trains */
    cfg.scale_mps2_per_rad = 9.80665;
    cfg.lsb_rad = 1e-8;
    if (plumb_app_init(&board_app, &cfg) != PLUMB_OK) console_puts("BENCH config refused\n");
    /* fill the window: the steady state, not the start-up */
    for (uint32_t i = 0; i < k + 8u; i++) {
        board_sensor_put(codes[i % BATCH], i);
        plumb_app_sample_isr(&board_app);
        plumb_record rec;
        (void)plumb_app_pop(&board_app, &rec);
    }
    if (train) (void)plumb_app_train(&board_app, 1);
}

/* Run the filter until its covariance reaches the fixed point (kf.h). */
static int make_steady(plumb_estimator_id id)
{
    for (uint32_t i = 0; i < 200000u; i++) {
        if ((id == PLUMB_ESTIMATOR_KF ? board_app.kf.steady : board_app.kf_q31.steady) >> 31) return 1;
        board_sensor_put(codes[i % BATCH], i);
        plumb_app_sample_isr(&board_app);
        plumb_record rec;
        (void)plumb_app_pop(&board_app, &rec);
    }
    return 0;
}

int main(void)
{
    uart_init();
    SYSTICK->LOAD = 0xFFFFFFu;
    SYSTICK->VAL = 0;
    SYSTICK->CTRL = SYSTICK_ENABLE | SYSTICK_CLKSOURCE; /* no interrupt */
    calibrate();
    for (uint32_t i = 0; i < BATCH; i++) {
        codes[i] = (int32_t)(3000000 + 2000000 * (int32_t)((i * 7u) % 13u) / 13 - (int32_t)i * 977);
        targets[i][0] = 0.03f;
        targets[i][1] = 0.01f;
        targets[i][2] = -0.005f;
    }
    console_printf("BENCH calibration %lu.%03lu instructions per SysTick tick\n",
                   (unsigned long)insn_per_tick, (unsigned long)(insn_per_tick * 1000.0) % 1000u);
    const double hs = step_harness();
    setup(64, PLUMB_ESTIMATOR_LSQ, 0);
    parts();
    static const uint32_t ks[] = {64, 256};
    for (unsigned ki = 0; ki < 2; ki++) {
        for (int id = 0; id < PLUMB_ESTIMATOR_COUNT; id++) {
            for (int train = 0; train <= (plumb_estimator_is_adaline((plumb_estimator_id)id) ? 1 : 0); train++) {
                setup(ks[ki], (plumb_estimator_id)id, train);
                const double hi = run((plumb_estimator_id)id, 2, train);
                const double isr = run((plumb_estimator_id)id, 1, train) - hi;
                setup(ks[ki], (plumb_estimator_id)id, train);
                const double step = run((plumb_estimator_id)id, 0, train) - hs;
                console_printf("BENCH %s%s %lu %lu %lu\n", plumb_estimator_name((plumb_estimator_id)id),
                               train ? "+train" : "", (unsigned long)ks[ki],
                               (unsigned long)(step + 0.5), (unsigned long)(isr + 0.5));
                if (id == PLUMB_ESTIMATOR_KF || id == PLUMB_ESTIMATOR_KF_Q31) {
                    setup(ks[ki], (plumb_estimator_id)id, 0);
                    if (!make_steady((plumb_estimator_id)id)) continue;
                    const double isr_s = run((plumb_estimator_id)id, 1, 0) - hi;
                    const double step_s = run((plumb_estimator_id)id, 0, 0) - hs;
                    console_printf("BENCH %s+steady %lu %lu %lu\n",
                                   plumb_estimator_name((plumb_estimator_id)id), (unsigned long)ks[ki],
                                   (unsigned long)(step_s + 0.5), (unsigned long)(isr_s + 0.5));
                }
            }
        }
    }
    console_puts("BENCH DONE\n");
    for (;;) {}
}
