/*
 * plumb-isr-bench.elf (QEMU netduinoplus2 only): the measurement helpers,
 * shared by the estimator rows (isr_bench_main.c) and the whole-ISR hook.
 *
 * Every call is timed on its own: SysTick (the processor clock, 168 MHz in
 * the model) read just before and just after, under QEMU's -icount
 * shift=0 (one instruction per virtual nanosecond, deterministic), so one
 * tick is 1e9 / 168e6 = 5.95 instructions (calibrated at start against a
 * loop of known length) and a call's count is known to one tick. The
 * harness (the two SysTick reads, the indirect call of an empty function)
 * is measured the same way and its mean subtracted from every call.
 *
 * Whole-ISR hook: isr_bench_app_rows() is a weak function that does nothing
 * here. A file that defines it (e.g. tests/board/isr_bench_app.c, linked
 * into the image with plumb_app) can time plumb_app_process(app, &sample)
 * per call with bench_measure() and print each result with bench_print_isr(),
 * which puts the model's whole-ISR bound (plumb_cost_isr_cycles_with) beside it;
 * plumb-isr-bench then adds an ISR column and fails when a measured maximum
 * exceeds that bound. cmake/Board.cmake compiles that file into the image
 * (and links plumb_app) when it exists. Sketch:
 *
 *     static plumb_app app;
 *     static void call(void *ctx, uint32_t i)
 *     {
 *         const hal_sample s = {... bench_code(i) ...};
 *         plumb_app_process(&app, &s);
 *     }
 *     void isr_bench_app_rows(void)
 *     {
 *         ... configure app for (estimator, K), fill the window ...
 *         const bench_stats st = bench_measure(call, NULL, 2u * k);
 *         bench_print_isr("lsq", PLUMB_COST_LSQ, k, 0, 0, &st);
 *     }
 *
 * Row names must be the estimator rows' ("lsq", "adaline+train", ...) so
 * that the tool can put the two side by side.
 */
#ifndef PLUMB_ISR_BENCH_H
#define PLUMB_ISR_BENCH_H

#include <stdint.h>

#include "plumb/cost.h"

/** One call of the code under test for sample i (0..n-1). */
typedef void (*bench_call)(void *ctx, uint32_t i);

typedef struct {
    uint32_t n;        /**< calls timed */
    double mean;       /**< instructions per call, harness subtracted */
    double max;        /**< the largest call's instructions, harness subtracted */
    uint32_t max_at;   /**< index i of that call */
} bench_stats;

/** Time fn(ctx, i) for i = 0..n-1, each call on its own. */
bench_stats bench_measure(bench_call fn, void *ctx, uint32_t n);

/** Sample i's input: a 24-bit ADC code (an oscillation near full scale with
 *  a pseudo-random LSB part, deterministic), and the same in rad (x 1e-8). */
int32_t bench_code(uint32_t i);
float bench_angle(uint32_t i);

/** Print one whole-ISR row: "BENCH isr NAME K n mean_x10 max_x10 bound";
 *  `companion`: the companion ekf runs beside the estimator (its cost in
 *  the bound). */
void bench_print_isr(const char *name, plumb_cost_est est, uint32_t k, int training,
                     int companion, const bench_stats *st);

/** The whole-ISR rows (weak, empty by default; see above). */
void isr_bench_app_rows(void);

/** Console (USART2, polled). */
void bench_puts(const char *s);
void bench_printf(const char *fmt, ...) __attribute__((format(printf, 1, 2)));

#endif /* PLUMB_ISR_BENCH_H */
