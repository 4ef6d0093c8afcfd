/*
 * Shared by the fault regression tests (issue 11 "Faults", docs/faults.md):
 * the node's default configuration for an estimator at 1 kHz and a 2 Hz
 * pendulum, and a live signal as the board's ADC gives it (codes, lsb 1e-8
 * rad): alpha_r 1e-3 rad, a 1e-4 rad oscillation, Gaussian noise of
 * sigma_0 = 1e-5 rad (1000 LSB), so no run of equal codes ever comes.
 */
#ifndef PLUMB_FAULT_SIGNAL_H
#define PLUMB_FAULT_SIGNAL_H

#include <string.h>

#include "plumb/app.h"
#include "plumb/params.h"
#include "test_common.h"

#define FAULT_DT 1e-3

/* The node's default configuration of estimator `id` (window: one period
 * of the 2 Hz pendulum, the default). */
static inline plumb_app_config fault_config(int id)
{
    plumb_params p;
    plumb_params_default(&p);
    p.v[PLUMB_P_ESTIMATOR] = id;
    p.v[PLUMB_P_OMEGA_HZ] = 2.0;
    plumb_app_config cfg;
    memset(&cfg, 0, sizeof cfg);
    plumb_params_to_config(&p, FAULT_DT, 0.0, &cfg);
    return cfg;
}

/* Sample i of the live signal, as an ADC code. */
static inline int32_t fault_live_code(test_rng *rng, uint32_t i)
{
    const double t = (double)i * FAULT_DT;
    const double a = 1e-3 + 1e-4 * cos(TWO_PI * 2.0 * t + 0.3) + 1e-5 * test_gauss(rng);
    return (int32_t)floor(a / 1e-8 + 0.5);
}

static inline hal_sample fault_code_sample(int32_t code, uint32_t seq)
{
    const hal_sample s = {.code = code, .is_code = 1, .seq = seq};
    return s;
}

#endif
