/* fixed.h: rounding, saturation, the 64 x 32 multiply and the integer sincos. */
#include "test_common.h"

#include "plumb/fixed.h"

static void round_shift_and_saturation(void **st)
{
    (void)st;
    assert_int_equal(plumb_round_shift64(5, 1), 3);   /* 2.5 -> 3 */
    assert_int_equal(plumb_round_shift64(-5, 1), -2); /* -2.5 -> -2 (ties up) */
    assert_int_equal(plumb_round_shift64(-6, 1), -3);
    assert_int_equal(plumb_round_shift64((int64_t)1 << 61, 61), 1);
    assert_int_equal(plumb_sat32((int64_t)INT32_MAX + 1), INT32_MAX);
    assert_int_equal(plumb_sat32((int64_t)INT32_MIN - 1), INT32_MIN);
    assert_int_equal(plumb_sat32(-7), -7);
    uint32_t sat = 0;
    assert_int_equal(plumb_code_clamp(INT32_MAX, &sat), PLUMB_CODE_MAX);
    assert_int_equal(sat, 1);
    sat = 0;
    assert_int_equal(plumb_code_clamp(INT32_MIN, &sat), PLUMB_CODE_MIN);
    assert_int_equal(sat, 1);
    sat = 0;
    assert_int_equal(plumb_code_clamp(PLUMB_CODE_MAX, &sat), PLUMB_CODE_MAX);
    assert_int_equal(plumb_code_clamp(PLUMB_CODE_MIN, &sat), PLUMB_CODE_MIN);
    assert_int_equal(plumb_code_clamp(0, &sat), 0);
    assert_int_equal(sat, 0);
}

/* plumb_mul_shift (the Kalman filter's 64 x 32 products) against __int128:
 * exactly rounded for sh <= 32, within one unit above, saturated to
 * +-2^62 when the product does not fit. */
static void mul_shift_matches_wide_product(void **st)
{
    (void)st;
    test_rng r = {0x9E3779B97F4A7C15ull};
    const __int128 lim = (__int128)1 << 62;
    for (int i = 0; i < 200000; i++) {
        const int64_t x = (int64_t)((test_uniform(&r) * 2.0 - 1.0) * 0x1p60);
        const int32_t p = (int32_t)((test_uniform(&r) * 2.0 - 1.0) * 2147483647.0);
        const unsigned sh = 1u + (unsigned)(test_uniform(&r) * 62.0);
        const __int128 exact = (__int128)x * p;
        __int128 want = (exact + ((__int128)1 << (sh - 1u))) >> sh;
        if (want >= lim) want = lim;
        if (want <= -lim) want = -lim;
        const int64_t got = plumb_mul_shift(x, p, sh);
        const __int128 d = (__int128)got - want;
        if (sh <= 32u ? d != 0 : (d > 1 || d < -1))
            fail_msg("x=%lld p=%d sh=%u: %lld != %lld", (long long)x, p, sh, (long long)got,
                     (long long)want);
    }
    assert_int_equal(plumb_mul_shift(-((int64_t)1 << 60), INT32_MAX, 30u),
                     -(int64_t)(((__int128)1 << 60) * INT32_MAX >> 30));
    assert_int_equal(plumb_mul_shift((int64_t)1 << 60, INT32_MAX, 1u), (int64_t)1 << 62);
}

static void sincos_within_three_units(void **st)
{
    (void)st;
    double worst = 0.0;
    /* every table node, both sides of every half-interval, and a dense scan */
    for (uint64_t p = 0; p < (1ull << 32); p += 0x100003ull) {
        for (int off = -2; off <= 2; off++) {
            const uint32_t ph = (uint32_t)(p + (uint64_t)(off * (1 << 21)));
            int32_t c, s;
            plumb_sincos_q31(ph, &c, &s);
            const double a = (double)ph * (TWO_PI / 4294967296.0);
            const double ec = fabs(c - cos(a) * 2147483648.0);
            const double es = fabs(s - sin(a) * 2147483648.0);
            if (ec > worst) worst = ec;
            if (es > worst) worst = es;
        }
    }
    if (worst > 3.0) fail_msg("sincos error %.2f units of 2^-31 > 3", worst);
    int32_t c, s;
    plumb_sincos_q31(0, &c, &s);
    assert_int_equal(c, INT32_MAX);
    assert_int_equal(s, 0);
    plumb_sincos_q31(1u << 30, &c, &s); /* quarter turn */
    assert_int_equal(c, 0);
    assert_int_equal(s, INT32_MAX);
    plumb_sincos_q31(1u << 31, &c, &s); /* half turn */
    assert_int_equal(c, -INT32_MAX);
    assert_int_equal(s, 0);
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(round_shift_and_saturation),
        cmocka_unit_test(mul_shift_matches_wide_product),
        cmocka_unit_test(sincos_within_three_units),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
