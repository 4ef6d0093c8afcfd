/*
 * The test suites' application configuration: every estimator's config
 * built from test_model() (test_common.h) with sigma_0 1e-5 rad, K = window,
 * scale 9.80665, null 1e-4 rad, lsb 1e-8 rad; the tests change what they
 * need from there. Include after test_common.h.
 */
#ifndef PLUMB_TEST_APP_CONFIG_H
#define PLUMB_TEST_APP_CONFIG_H

#include <string.h>

#include "plumb/app.h"

static inline plumb_app_config test_app_config(plumb_estimator_id id, uint32_t window)
{
    plumb_app_config c;
    memset(&c, 0, sizeof c);
    const plumb_model_config m = test_model();
    c.estimator = id;
    plumb_kf_config_default(&c.kf, &m, PLUMB_KF_FORM_QUADRATURE, 1e-5, 500);
    c.lsq.model = m;
    c.lsq.window = window;
    plumb_adaline_config_default(&c.adaline, &m, window, 1e-5);
    plumb_ekf_config_default(&c.ekf, &m, 1e-5);
    c.scale_mps2_per_rad = 9.80665;
    c.null_rad = 1e-4;
    c.lsb_rad = 1e-8;
    return c;
}

#endif
