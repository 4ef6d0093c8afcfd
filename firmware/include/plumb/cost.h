/*
 * plumb: the sample ISR's worst-case cost on the Cortex-M4 (issue 9, item 8),
 * for the parameter check: a configuration whose ISR would not fit in half
 * the sample period is refused (PLUMB_ERR_COST).
 *
 * Model, per estimator variant v (the estimator, and for ADALINE whether it
 * trains):
 *
 *     step_cycles(v, K) = ceil(S * CPI_v * (a_v + b_v * K))
 *     isr_cycles(v, K)  = step_cycles(v, K) + PLUMB_COST_ISR_OVERHEAD_CYCLES
 *
 * a_v + b_v K (instructions) is an upper envelope of the MAXIMUM
 * instructions per `_step` call that plumb-isr-bench measures in QEMU
 * (-icount, every call timed, K = 64, 256, 512: no measured point above the
 * line); K does not enter for the Kalman filter (b = 0), whose row is the
 * covariance-updating step (the steady-gain step is cheaper). CPI_v, in
 * 1/100 cycles per instruction, converts instructions to Cortex-M4 cycles
 * from the Cortex-M4 TRM timings of the code that dominates each variant
 * (zero-wait-state code, as in RAM or in the ART accelerator's cache):
 *
 *   float32 window estimators (lsq, adaline): 360. The K-loops are
 *     VLDM x4 (1 + 4 cycles each), VMLA.F32 (3 cycles each, not pipelined
 *     back to back), SUBS, BNE (1 + refill 2): 60 cycles per 18
 *     instructions for the dot products (3.33), 75 per 21 for the NLMS
 *     update (3.57).
 *   Q31 window estimators (lsq-q31, adaline-q31): 230. LDM x2 (5 each),
 *     SMLAL (1 each), SUBS, BNE: 18 cycles per 8 instructions (2.25) for the
 *     dot products; LDM x2, SMMULR/SMMLAR (1), QADD/SSAT (1), STM (5), SUBS,
 *     BNE: 27 per 13 (2.08) for the update.
 *   Kalman filters (kf, kf-q31): 200. Scalar code: VLDR/VSTR and LDR/STR
 *     2 cycles, VDIV.F32 14 (three per covariance step), 64-bit multiplies
 *     1, branches 1 + refill 2; a static count of the functions'
 *     instructions at those timings, every branch taken, gives 1.69
 *     (plumb_kf_f32_step), 1.86 (the covariance step), 1.58
 *     (plumb_kf_q31_step); rounded up.
 *   Extended Kalman filters (ekf, ekf-q31): 200, as the Kalman filters (the
 *     same kind of scalar float code: ~150 multiply-adds, one sqrt, two
 *     divisions per sample, ekf.h; ekf-q31 adds 64 x 32 multiplies at 1).
 *     Their lines are constants (b = 0): the lead's per-sample targets, not
 *     yet fitted to measurements, ekf <= 700 and ekf-q31 <= 1000
 *     instructions for every sample (the step test at a block end, a
 *     divergence reset included); plumb-isr-bench prints the target beside
 *     the measured maximum and fails above the bound as for every row.
 *   (The same static count gives 1.5-2.1 for every other function of the
 *   sample path: sincos_q31 1.74, the rotations 1.7, the delay-line pushes
 *   1.7, so the loop figures above are the larger ones.)
 *
 * S = PLUMB_COST_SAFETY_X100 / 100 = 1.20 covers what the instruction count
 * does not see: bus contention between instruction fetch and data on the
 * same SRAM, data-cache misses on the flash tables (sincos), code alignment
 * changes between builds. The overhead constant, 1050 cycles, covers
 * plumb_app_process around the estimator (target ring, conversions, the
 * sensor checks, the Kalman filters' covariance check, acceleration,
 * non-finite check, record push: docs/faults.md), the port's glue and
 * exception entry and exit. The first is measured by the bench's whole-ISR
 * rows (tests/board/isr_bench_app.c, ISR minus step, instructions, mean /
 * max): when this line was fitted float32 137-159 / 137-196, fixed point
 * 169-182 / 173-214, adaline-q31+train 284 / 286 (it quantises the three
 * targets); at the row's CPI at most 657 cycles (286 x 2.3; float32 161 x
 * 3.6 = 579). Measured again with the fault checks (issue 11; before them
 * the same build gave adaline-q31+train 323 / 328, float32 with training
 * 198 / 203): window estimators 178-233 (float32) and 220-227 (q31) at
 * most, kf and kf-q31 214-256 (their covariance check about 30), ekf and
 * ekf-q31 250-298 (about 65), adaline-q31+train 354 / 357; at the row's
 * CPI at most 839 cycles (adaline+train 233 x 3.6; adaline-q31+train
 * 357 x 2.3 = 821), so the sum below is now about 200 cycles short for the
 * training rows. The whole-ISR rows are checked against the step bound
 * plus this constant (plumb_cost_isr_cycles_with) and pass with at least
 * 14 % to spare (lsq+companion at K = 64): the step lines' own 1.2 absorbs
 * it; a refit of the
 * constant (and of the K limits below) is left to the next model update.
 * The glue
 * (EXTI0_IRQHandler, board_sample_deliver, deliver: the ISR-busy pin, the
 * cycle counter, the ISR statistics) is about 90 instructions on a static
 * count, about 180 cycles at 2.0; not measured (the bench has no port).
 * 1.2 x (657 + 180) + about 40 for exception entry and exit with lazy FPU
 * stacking = 1045, rounded up. Not included: the ADC's SPI frame read in
 * the same ISR (about 2000 cycles, docs/board.md).
 *
 * The bench prints step_cycles beside every measured maximum and fails when
 * a measured maximum times CPI_v exceeds it, so the model cannot go stale.
 *
 * The bounds at K = 512, M4 cycles (step / whole ISR; tests/unit/test_cost.c
 * holds them), and the largest K that fits half a 4 kHz period (21000
 * cycles at 168 MHz):
 *
 *   kf             1462 /  2512   any K
 *   lsq           11853 / 12903   K <= 915
 *   adaline       11909 / 12959   K <= 914
 *   adaline+train 24776 / 25826   K <= 400
 *   kf-q31         2964 /  4014   any K
 *   ekf            1680 /  2730   any K
 *   ekf-q31        2400 /  3450   any K
 *   lsq-q31        9890 / 10940   K <= 1102
 *   adaline-q31   10031 / 11081   K <= 1092
 *   adaline-q31+train
 *                 25768 / 26818   K <= 382
 *
 * At 1 kHz (84000 cycles) every estimator fits at K = 512; at 4 kHz, ADALINE
 * training at K = 512 does not (about 50 % of the period measured, above
 * half with the safety factor) and is refused.
 *
 * The companion ekf (app.h: retune, step restart, teacher training) runs a
 * float ekf step beside the estimator: a configuration that enables it adds
 * the ekf's step bound (1680 cycles) and PLUMB_COST_COMPANION_GLUE_CYCLES (150)
 * for the app's part (the call, the flag tests, the teacher's rotation of
 * the companion's u, v by the ADALINE's phase: one integer sincos and two
 * float rotations, about 60 instructions at 2.0, times 1.2, rounded up).
 * Measured (plumb-isr-bench, whole-ISR "+companion" rows, retune and step
 * restart on, the companion's detector armed): the companion adds about
 * 470 instructions per sample to lsq / adaline and their q31 variants (the
 * ekf's own ~430-500 with its glue), below the 1830 cycles the model
 * charges. E.g. adaline+train with the companion
 * at 4 kHz: K <= 358 (float), 341 (q31); lsq with it: K <= 824.
 */
#ifndef PLUMB_COST_H
#define PLUMB_COST_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/** Estimator ids: the same numbers as plumb_estimator_id (app.h). */
typedef enum {
    PLUMB_COST_KF = 0,
    PLUMB_COST_LSQ = 1,
    PLUMB_COST_ADALINE = 2,
    PLUMB_COST_KF_Q31 = 3,
    PLUMB_COST_LSQ_Q31 = 4,
    PLUMB_COST_ADALINE_Q31 = 5,
    PLUMB_COST_EKF = 6,
    PLUMB_COST_EKF_Q31 = 7
} plumb_cost_est;
#define PLUMB_COST_EST_COUNT 8

#define PLUMB_COST_SAFETY_X100 120u
#define PLUMB_COST_ISR_OVERHEAD_CYCLES 1050u
/** The app's own cycles around a companion ekf step (see above). */
#define PLUMB_COST_COMPANION_GLUE_CYCLES 150u

/** One variant's line: instructions <= a + b K (b in 1/1000 instruction). */
typedef struct {
    uint32_t a;        /**< instructions at K = 0 */
    uint32_t b_x1000;  /**< instructions per unit of K, times 1000 */
    uint32_t cpi_x100; /**< Cortex-M4 cycles per instruction, times 100 */
} plumb_cost_line;

/** The line of (est, training); NULL for an unknown id. `training` only
 *  matters for ADALINE. */
const plumb_cost_line *plumb_cost_line_of(plumb_cost_est est, int training);

/** Upper bound of the instructions of one `_step` call (the line). 0 for an
 *  unknown id. */
uint32_t plumb_cost_step_insns(plumb_cost_est est, uint32_t k, int training);
/** Upper bound of the Cortex-M4 cycles of one `_step` call:
 *  ceil(S * CPI * (a + b K)). 0 for an unknown id. */
uint32_t plumb_cost_step_cycles(plumb_cost_est est, uint32_t k, int training);
/** Upper bound of the whole sample ISR's cycles: step + overhead. */
uint32_t plumb_cost_isr_cycles(plumb_cost_est est, uint32_t k, int training);
/**
 * 1 when the sample ISR of (est, K, training) fits in half the sample
 * period at sysclk_hz and rate_hz: isr_cycles <= sysclk_hz / (2 rate_hz).
 * 0 otherwise, for an unknown id, or when sysclk_hz or rate_hz is 0.
 */
int plumb_cost_fits(plumb_cost_est est, uint32_t k, int training, uint32_t sysclk_hz,
                    uint32_t rate_hz);

/** Cycles the companion ekf adds to the sample ISR: the ekf's step bound
 *  plus PLUMB_COST_COMPANION_GLUE_CYCLES. */
uint32_t plumb_cost_companion_cycles(void);
/** plumb_cost_isr_cycles, plus plumb_cost_companion_cycles() when
 *  `companion`. 0 for an unknown id. */
uint32_t plumb_cost_isr_cycles_with(plumb_cost_est est, uint32_t k, int training, int companion);
/** plumb_cost_fits with the companion counted when `companion`. */
int plumb_cost_fits_with(plumb_cost_est est, uint32_t k, int training, int companion,
                         uint32_t sysclk_hz, uint32_t rate_hz);

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_COST_H */
