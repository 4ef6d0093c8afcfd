#include "test_common.h"

#include <string.h>

static void model_valid(void **st)
{
    (void)st;
    plumb_model_config m = test_model();
    assert_int_equal(plumb_model_validate(&m), PLUMB_OK);
    m.equilibrium = PLUMB_EQ_UNSTABLE;
    m.xi_per_s = 100.0; /* any damping is allowed when unstable */
    assert_int_equal(plumb_model_validate(&m), PLUMB_OK);
}

static void model_each_bad_field(void **st)
{
    (void)st;
    plumb_model_config m;
    assert_int_equal(plumb_model_validate(NULL), PLUMB_ERR_NULL);
    const double bad[] = {0.0, -1.0, NAN, INFINITY};
    for (size_t i = 0; i < 4; i++) {
        m = test_model(); m.dt_s = bad[i];
        assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_RATE);
        m = test_model(); m.omega_rad_s = bad[i];
        assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_OMEGA);
    }
    m = test_model(); m.xi_per_s = -0.1;
    assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_XI);
    m = test_model(); m.xi_per_s = NAN;
    assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_XI);
    m = test_model(); m.xi_per_s = m.omega_rad_s; /* critically damped: no oscillation */
    assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_XI);
    m = test_model(); m.equilibrium = (plumb_equilibrium)7;
    assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_EQUILIBRIUM);
    m = test_model(); m.t0_s = INFINITY;
    assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_T0);
    m = test_model(); m.omega_rad_s = 3.2 / m.dt_s; /* above Nyquist */
    assert_int_equal(plumb_model_validate(&m), PLUMB_ERR_NYQUIST);
}

static void every_status_has_a_name(void **st)
{
    (void)st;
    for (int s = 0; s >= PLUMB_ERR_FIXED; s--) {
        const char *name = plumb_status_str((plumb_status)s);
        assert_non_null(name);
        assert_string_not_equal(name, "unknown status");
    }
    assert_string_equal(plumb_status_str((plumb_status)-999), "unknown status");
}

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(model_valid),
        cmocka_unit_test(model_each_bad_field),
        cmocka_unit_test(every_status_has_a_name),
    };
    return cmocka_run_group_tests(tests, NULL, NULL);
}
