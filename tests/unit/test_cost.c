/* The sample ISR's cost model (plumb/cost.h). */
#include "test_common.h"

#include "plumb/cost.h"

#define SYSCLK 168000000u

static const plumb_cost_est all[] = {PLUMB_COST_KF,     PLUMB_COST_LSQ,     PLUMB_COST_ADALINE,
                                     PLUMB_COST_KF_Q31, PLUMB_COST_LSQ_Q31, PLUMB_COST_ADALINE_Q31,
                                     PLUMB_COST_EKF,    PLUMB_COST_EKF_Q31};
#define NALL (sizeof all / sizeof all[0])
_Static_assert(NALL == PLUMB_COST_EST_COUNT, "every estimator has a cost line");

static int adaline(plumb_cost_est e) { return e == PLUMB_COST_ADALINE || e == PLUMB_COST_ADALINE_Q31; }

/* Never cheaper for a longer window, training never cheaper than frozen,
 * the ISR bound above the step bound by the overhead. */
static void monotonic_in_k(void **st)
{
    (void)st;
    for (unsigned i = 0; i < NALL; i++) {
        for (int t = 0; t <= adaline(all[i]); t++) {
            uint32_t prev = 0;
            for (uint32_t k = 4; k <= 65536u; k += k < 1024u ? 1u : 97u) {
                const uint32_t c = plumb_cost_step_cycles(all[i], k, t);
                assert_true(c >= prev);
                assert_true(c > 0u);
                assert_int_equal(plumb_cost_isr_cycles(all[i], k, t),
                                 c + PLUMB_COST_ISR_OVERHEAD_CYCLES);
                if (t) assert_true(c >= plumb_cost_step_cycles(all[i], k, 0));
                prev = c;
            }
        }
        /* the Kalman filters have no window */
        if (all[i] == PLUMB_COST_KF || all[i] == PLUMB_COST_KF_Q31 || all[i] == PLUMB_COST_EKF ||
            all[i] == PLUMB_COST_EKF_Q31)
            assert_int_equal(plumb_cost_step_cycles(all[i], 4, 0),
                             plumb_cost_step_cycles(all[i], 4096, 0));
    }
}

/* The bounds at K = 512 that cost.h documents (step / ISR, cycles). */
static void documented_bounds_at_k512(void **st)
{
    (void)st;
    static const struct {
        plumb_cost_est e;
        int train;
        uint32_t step, isr;
    } doc[] = {
        {PLUMB_COST_KF, 0, 1462, 2512},          {PLUMB_COST_LSQ, 0, 11853, 12903},
        {PLUMB_COST_ADALINE, 0, 11909, 12959},   {PLUMB_COST_ADALINE, 1, 24776, 25826},
        {PLUMB_COST_KF_Q31, 0, 2964, 4014},      {PLUMB_COST_LSQ_Q31, 0, 9890, 10940},
        {PLUMB_COST_ADALINE_Q31, 0, 10031, 11081}, {PLUMB_COST_ADALINE_Q31, 1, 25768, 26818},
        {PLUMB_COST_EKF, 0, 1680, 2730},         {PLUMB_COST_EKF_Q31, 0, 2400, 3450},
    };
    for (unsigned i = 0; i < sizeof doc / sizeof doc[0]; i++) {
        assert_int_equal(plumb_cost_step_cycles(doc[i].e, 512, doc[i].train), doc[i].step);
        assert_int_equal(plumb_cost_isr_cycles(doc[i].e, 512, doc[i].train), doc[i].isr);
    }
    /* the formula: ceil(S CPI (a + b K)) */
    const plumb_cost_line *l = plumb_cost_line_of(PLUMB_COST_LSQ, 0);
    assert_non_null(l);
    const double want = ceil(PLUMB_COST_SAFETY_X100 / 100.0 * l->cpi_x100 / 100.0 *
                             (l->a + l->b_x1000 / 1000.0 * 512) - 1e-9);
    assert_int_equal(plumb_cost_step_cycles(PLUMB_COST_LSQ, 512, 0), (uint32_t)want);
    /* training only matters for ADALINE */
    assert_int_equal(plumb_cost_step_cycles(PLUMB_COST_LSQ_Q31, 512, 1),
                     plumb_cost_step_cycles(PLUMB_COST_LSQ_Q31, 512, 0));
}

/* At 168 MHz and 4 kHz, half the period is 21000 cycles: ADALINE training
 * at K = 512 does not fit (refused), everything else does; at 1 kHz all
 * fit; the largest K that fits is where cost.h says. */
static void refuses_what_does_not_fit(void **st)
{
    (void)st;
    for (unsigned i = 0; i < NALL; i++) {
        assert_true(plumb_cost_fits(all[i], 512, 0, SYSCLK, 4000));
        assert_true(plumb_cost_fits(all[i], 512, 0, SYSCLK, 1000));
        if (adaline(all[i])) {
            assert_false(plumb_cost_fits(all[i], 512, 1, SYSCLK, 4000));
            assert_true(plumb_cost_fits(all[i], 512, 1, SYSCLK, 1000));
            assert_true(plumb_cost_fits(all[i], 64, 1, SYSCLK, 4000));
        }
    }
    assert_true(plumb_cost_fits(PLUMB_COST_ADALINE, 400, 1, SYSCLK, 4000));
    assert_false(plumb_cost_fits(PLUMB_COST_ADALINE, 401, 1, SYSCLK, 4000));
    assert_true(plumb_cost_fits(PLUMB_COST_ADALINE_Q31, 382, 1, SYSCLK, 4000));
    assert_false(plumb_cost_fits(PLUMB_COST_ADALINE_Q31, 383, 1, SYSCLK, 4000));
    assert_true(plumb_cost_fits(PLUMB_COST_LSQ, 915, 0, SYSCLK, 4000));
    assert_false(plumb_cost_fits(PLUMB_COST_LSQ, 916, 0, SYSCLK, 4000));
    /* the edge is exact: c <= sysclk / (2 rate) */
    const uint32_t c = plumb_cost_isr_cycles(PLUMB_COST_LSQ, 512, 0);
    assert_true(plumb_cost_fits(PLUMB_COST_LSQ, 512, 0, 2u * c * 1000u, 1000));
    assert_false(plumb_cost_fits(PLUMB_COST_LSQ, 512, 0, 2u * c * 1000u - 1u, 1000));
    /* a slow clock (HSI, 16 MHz) refuses more */
    assert_false(plumb_cost_fits(PLUMB_COST_LSQ, 512, 0, 16000000u, 1000));
    /* nonsense in, refusal out */
    assert_false(plumb_cost_fits((plumb_cost_est)PLUMB_COST_EST_COUNT, 64, 0, SYSCLK, 1000));
    assert_false(plumb_cost_fits(PLUMB_COST_KF, 64, 0, 0, 1000));
    assert_false(plumb_cost_fits(PLUMB_COST_KF, 64, 0, SYSCLK, 0));
    assert_int_equal(plumb_cost_step_cycles((plumb_cost_est)-1, 64, 0), 0);
    assert_null(plumb_cost_line_of((plumb_cost_est)PLUMB_COST_EST_COUNT, 0));
    /* no overflow at absurd sizes: saturates, refused */
    assert_true(plumb_cost_step_cycles(PLUMB_COST_ADALINE, UINT32_MAX, 1) > 0u);
    assert_false(plumb_cost_fits(PLUMB_COST_ADALINE, UINT32_MAX, 1, UINT32_MAX, 1));
}

/* The companion ekf adds the ekf's step bound and the app's glue to the
 * whole ISR of whatever runs beside it (cost.h's figures at 4 kHz). */
static void companion_adds_the_ekf_bound(void **st)
{
    (void)st;
    const uint32_t comp = plumb_cost_companion_cycles();
    assert_int_equal(comp, plumb_cost_step_cycles(PLUMB_COST_EKF, 0, 0) +
                               PLUMB_COST_COMPANION_GLUE_CYCLES);
    assert_int_equal(comp, 1680u + 150u);
    for (size_t i = 0; i < NALL; i++)
        for (int t = 0; t < 2; t++) {
            assert_int_equal(plumb_cost_isr_cycles_with(all[i], 512, t, 0),
                             plumb_cost_isr_cycles(all[i], 512, t));
            assert_int_equal(plumb_cost_isr_cycles_with(all[i], 512, t, 1),
                             plumb_cost_isr_cycles(all[i], 512, t) + comp);
        }
    assert_true(plumb_cost_fits_with(PLUMB_COST_ADALINE, 358, 1, 1, SYSCLK, 4000));
    assert_false(plumb_cost_fits_with(PLUMB_COST_ADALINE, 359, 1, 1, SYSCLK, 4000));
    assert_true(plumb_cost_fits_with(PLUMB_COST_ADALINE_Q31, 341, 1, 1, SYSCLK, 4000));
    assert_false(plumb_cost_fits_with(PLUMB_COST_ADALINE_Q31, 342, 1, 1, SYSCLK, 4000));
    assert_true(plumb_cost_fits_with(PLUMB_COST_LSQ, 824, 0, 1, SYSCLK, 4000));
    assert_false(plumb_cost_fits_with(PLUMB_COST_LSQ, 825, 0, 1, SYSCLK, 4000));
    assert_true(plumb_cost_fits(PLUMB_COST_LSQ, 825, 0, SYSCLK, 4000)); /* without it */
    assert_int_equal(plumb_cost_isr_cycles_with((plumb_cost_est)PLUMB_COST_EST_COUNT, 64, 0, 1), 0);
    assert_false(plumb_cost_fits_with(PLUMB_COST_KF, 64, 0, 1, SYSCLK, 0));
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(monotonic_in_k),
        cmocka_unit_test(documented_bounds_at_k512),
        cmocka_unit_test(refuses_what_does_not_fit),
        cmocka_unit_test(companion_adds_the_ekf_bound),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
