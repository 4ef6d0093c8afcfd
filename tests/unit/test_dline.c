#include "test_common.h"

#include "plumb/dline.h"

static plumb_dline_f32 dl;

static void window_is_last_k_oldest_first(void **st)
{
    (void)st;
    plumb_dline_f32_init(&dl, 5);
    const float *w = NULL;
    for (int i = 1; i <= 13; i++) {
        w = plumb_dline_f32_push(&dl, (float)i);
        assert_int_equal(plumb_dline_f32_full(&dl), i >= 5);
        if (i >= 5)
            for (int j = 0; j < 5; j++) assert_true(w[j] == (float)(i - 4 + j));
    }
    plumb_dline_f32_reset(&dl);
    assert_false(plumb_dline_f32_full(&dl));
    w = plumb_dline_f32_push(&dl, 7.0f);
    assert_true(w[4] == 7.0f && w[0] == 0.0f);
}

static void running_energy_stays_exact(void **st)
{
    (void)st;
    const uint32_t k = 1000;
    plumb_dline_f32_init(&dl, k);
    test_rng rng = {42};
    const float *w = NULL;
    for (int i = 0; i < 200000; i++) {
        w = plumb_dline_f32_push(&dl, (float)(1e-3 + 1e-4 * test_gauss(&rng)));
    }
    double e = 0.0;
    for (uint32_t j = 0; j < k; j++) e += (double)w[j] * w[j];
    /* rounding of one window's running updates at most, about k * 2^-24 */
    assert_near(dl.energy, e, e * 1e-4);
    assert_true(dl.energy >= 0.0f);
}

static void dot3_known_answer(void **st)
{
    (void)st;
    for (uint32_t k = 1; k < 40; k++) {
        float w[120], a[40];
        double want[3] = {0, 0, 0};
        for (uint32_t j = 0; j < k; j++) {
            a[j] = (float)(j + 1);
            w[j] = 1.0f;
            w[k + j] = (float)j;
            w[2 * k + j] = (j % 2) ? -1.0f : 1.0f;
            want[0] += a[j];
            want[1] += (double)j * a[j];
            want[2] += ((j % 2) ? -1.0 : 1.0) * a[j];
        }
        float y[3];
        plumb_dot3_f32(w, a, k, y);
        assert_near(y[0], want[0], 0.0);
        assert_near(y[1], want[1], 0.0);
        assert_near(y[2], want[2], 0.0);
    }
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(window_is_last_k_oldest_first),
        cmocka_unit_test(running_energy_stays_exact),
        cmocka_unit_test(dot3_known_answer),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
