#include "plumb/cost.h"

#include <stddef.h>

/* Fitted to plumb-isr-bench's maxima (board-qemu build, K = 64, 256, 512):
 * b through the K = 64 and K = 512 maxima, a the smallest intercept that
 * puts every measured maximum on or below the line, both then raised by 3 %
 * and rounded up. Refit when the bench reports a row above its bound.
 * {a (instructions), b (1/1000 instruction per tap), CPI x 100}; [0] frozen
 * or no training, [1] ADALINE training. */
static const plumb_cost_line lines[PLUMB_COST_EST_COUNT][2] = {
    [PLUMB_COST_KF] = {{609, 0, 200}, {609, 0, 200}},
    [PLUMB_COST_LSQ] = {{368, 4640, 360}, {368, 4640, 360}},
    [PLUMB_COST_ADALINE] = {{388, 4626, 360}, {592, 10045, 360}},
    [PLUMB_COST_KF_Q31] = {{1235, 0, 200}, {1235, 0, 200}},
    [PLUMB_COST_LSQ_Q31] = {{423, 6172, 230}, {423, 6172, 230}},
    [PLUMB_COST_ADALINE_Q31] = {{467, 6186, 230}, {1019, 16244, 230}},
    /* ekf, ekf-q31: not fitted yet: the per-sample targets (cost.h), any K */
    [PLUMB_COST_EKF] = {{700, 0, 200}, {700, 0, 200}},
    [PLUMB_COST_EKF_Q31] = {{1000, 0, 200}, {1000, 0, 200}},
};

const plumb_cost_line *plumb_cost_line_of(plumb_cost_est est, int training)
{
    if ((unsigned)est >= (unsigned)PLUMB_COST_EST_COUNT) { return NULL; }
    return &lines[est][training ? 1 : 0];
}

uint32_t plumb_cost_step_insns(plumb_cost_est est, uint32_t k, int training)
{
    const plumb_cost_line *l = plumb_cost_line_of(est, training);
    if (l == NULL) { return 0; }
    const uint64_t v = (uint64_t)l->a * 1000u + (uint64_t)l->b_x1000 * k;
    const uint64_t r = (v + 999u) / 1000u;
    return r > UINT32_MAX ? UINT32_MAX : (uint32_t)r;
}

uint32_t plumb_cost_step_cycles(plumb_cost_est est, uint32_t k, int training)
{
    const plumb_cost_line *l = plumb_cost_line_of(est, training);
    if (l == NULL) { return 0; }
    /* S * CPI * (a + b K), with S and CPI in 1/100 and b in 1/1000: the
     * product is in 1e-7 cycles; K <= 2^32 keeps it below 2^64 */
    const uint64_t insn_x1000 = (uint64_t)l->a * 1000u + (uint64_t)l->b_x1000 * k;
    const uint64_t f = (uint64_t)l->cpi_x100 * PLUMB_COST_SAFETY_X100; /* 1e-4 */
    const uint64_t v = (insn_x1000 * f + 9999999u) / 10000000u;
    return v > UINT32_MAX ? UINT32_MAX : (uint32_t)v;
}

uint32_t plumb_cost_isr_cycles(plumb_cost_est est, uint32_t k, int training)
{
    const uint32_t s = plumb_cost_step_cycles(est, k, training);
    if (s == 0u) { return 0; }
    return s > UINT32_MAX - PLUMB_COST_ISR_OVERHEAD_CYCLES ? UINT32_MAX
                                                           : s + PLUMB_COST_ISR_OVERHEAD_CYCLES;
}

int plumb_cost_fits(plumb_cost_est est, uint32_t k, int training, uint32_t sysclk_hz,
                    uint32_t rate_hz)
{
    return plumb_cost_fits_with(est, k, training, 0, sysclk_hz, rate_hz);
}

uint32_t plumb_cost_companion_cycles(void)
{
    return plumb_cost_step_cycles(PLUMB_COST_EKF, 0, 0) + PLUMB_COST_COMPANION_GLUE_CYCLES;
}

uint32_t plumb_cost_isr_cycles_with(plumb_cost_est est, uint32_t k, int training, int companion)
{
    const uint32_t c = plumb_cost_isr_cycles(est, k, training);
    if (c == 0u || !companion) { return c; }
    const uint32_t e = plumb_cost_companion_cycles();
    return c > UINT32_MAX - e ? UINT32_MAX : c + e;
}

int plumb_cost_fits_with(plumb_cost_est est, uint32_t k, int training, int companion,
                         uint32_t sysclk_hz, uint32_t rate_hz)
{
    if (sysclk_hz == 0u || rate_hz == 0u) { return 0; }
    const uint32_t c = plumb_cost_isr_cycles_with(est, k, training, companion);
    if (c == 0u) { return 0; }
    /* c <= sysclk / (2 rate), exactly: 2 rate c <= sysclk */
    return (uint64_t)c * 2u * rate_hz <= sysclk_hz;
}
