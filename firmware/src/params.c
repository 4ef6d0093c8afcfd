#include "plumb/params.h"

#include <math.h>
#include <stdbool.h>
#include <stddef.h>

#define TWO_PI 6.283185307179586476925286766559

static const char *const names[PLUMB_P_COUNT] = {
    "estimator", "omega_hz", "sigma", "window", "xi", "equilibrium", "kf_form",
    "q_r", "q_v", "mu", "scale", "null", "lsb_rad", "telemetry_divider", "q_w",
    "step_threshold", "train_tol", "train_hold", "retune", "step_restart"};

void plumb_params_default(plumb_params *p)
{
    double *v = p->v;
    v[PLUMB_P_ESTIMATOR] = PLUMB_ESTIMATOR_LSQ;
    v[PLUMB_P_OMEGA_HZ] = 1.0;
    v[PLUMB_P_SIGMA] = 1e-5;
    v[PLUMB_P_WINDOW] = 0;
    v[PLUMB_P_XI] = 0.0;
    v[PLUMB_P_EQUILIBRIUM] = PLUMB_EQ_STABLE;
    v[PLUMB_P_KF_FORM] = 1;
    v[PLUMB_P_Q_R] = -1.0;
    v[PLUMB_P_Q_V] = -1.0;
    v[PLUMB_P_MU] = 0.02;
    v[PLUMB_P_SCALE] = 1.0;
    v[PLUMB_P_NULL] = 0.0;
    v[PLUMB_P_LSB_RAD] = 1e-8;
    v[PLUMB_P_TELEMETRY_DIVIDER] = 1;
    v[PLUMB_P_Q_W] = -1.0;
    v[PLUMB_P_STEP_THRESHOLD] = -1.0;
    v[PLUMB_P_TRAIN_TOL] = -1.0;
    v[PLUMB_P_TRAIN_HOLD] = 0;
    v[PLUMB_P_RETUNE] = 0;
    v[PLUMB_P_STEP_RESTART] = 0;
}

const char *plumb_param_name(unsigned index)
{
    return index < (unsigned)PLUMB_P_COUNT ? names[index] : NULL;
}

static bool whole(double v, double lo, double hi) { return v == floor(v) && v >= lo && v <= hi; }

plumb_status plumb_param_check(unsigned index, double v)
{
    if (index >= (unsigned)PLUMB_P_COUNT) { return PLUMB_ERR_ESTIMATOR; }
    if (!isfinite(v)) { return PLUMB_ERR_VALUE; }
    bool ok = false;
    switch ((plumb_param_index)index) {
    case PLUMB_P_ESTIMATOR: ok = whole(v, 0, PLUMB_ESTIMATOR_COUNT - 1); break;
    case PLUMB_P_OMEGA_HZ:
    case PLUMB_P_SIGMA: ok = v > 0.0; break;
    case PLUMB_P_WINDOW: ok = v == 0.0 || whole(v, 4, PLUMB_MAX_WINDOW); break;
    case PLUMB_P_XI: ok = v >= 0.0; break;
    case PLUMB_P_EQUILIBRIUM: ok = whole(v, 0, 1); break;
    case PLUMB_P_KF_FORM: ok = whole(v, 1, 2); break;
    case PLUMB_P_Q_R:
    case PLUMB_P_Q_V: ok = v >= 0.0 || v == -1.0; break;
    case PLUMB_P_MU: ok = v > 0.0 && v < 2.0; break;
    case PLUMB_P_SCALE:
    case PLUMB_P_NULL: ok = true; break;
    case PLUMB_P_LSB_RAD: ok = v > 0.0; break;
    case PLUMB_P_TELEMETRY_DIVIDER: ok = whole(v, 1, 65535); break;
    case PLUMB_P_Q_W:
    case PLUMB_P_STEP_THRESHOLD: ok = v >= 0.0 || v == -1.0; break;
    case PLUMB_P_TRAIN_TOL: ok = v > 0.0 || v == -1.0; break;
    case PLUMB_P_TRAIN_HOLD: ok = whole(v, 0, 4294967295.0); break;
    case PLUMB_P_RETUNE:
    case PLUMB_P_STEP_RESTART: ok = whole(v, 0, 1); break;
    case PLUMB_P_COUNT: break;
    }
    return ok ? PLUMB_OK : PLUMB_ERR_VALUE;
}

int plumb_param_redesigns(unsigned index)
{
    /* lsb_rad too: the fixed-point estimators' constants are in codes; not
     * train_tol, train_hold, retune, step_restart (plumb_app_set_live) */
    return (index >= (unsigned)PLUMB_P_OMEGA_HZ && index <= (unsigned)PLUMB_P_MU) ||
           index == (unsigned)PLUMB_P_LSB_RAD || index == (unsigned)PLUMB_P_Q_W ||
           index == (unsigned)PLUMB_P_STEP_THRESHOLD;
}

uint32_t plumb_params_period(const plumb_params *p, double dt_s)
{
    const double f = p->v[PLUMB_P_OMEGA_HZ];
    double k = (f > 0.0 && dt_s > 0.0) ? floor(1.0 / (f * dt_s) + 0.5) : 4.0;
    if (!(k >= 4.0)) { k = 4.0; } /* also NaN */
    const uint32_t kmax = UINT32_MAX / 16u;
    if (k > (double)kmax) { k = (double)kmax; }
    return (uint32_t)k;
}

uint32_t plumb_params_window(const plumb_params *p, double dt_s)
{
    double k = p->v[PLUMB_P_WINDOW];
    if (k == 0.0) {
        k = (double)plumb_params_period(p, dt_s);
        if (k > (double)PLUMB_MAX_WINDOW) { k = (double)PLUMB_MAX_WINDOW; }
    }
    return (uint32_t)k;
}

void plumb_params_to_config(const plumb_params *p, double dt_s, double t0_s,
                            plumb_app_config *cfg)
{
    const double *v = p->v;
    const plumb_model_config m = {.dt_s = dt_s,
                                  .omega_rad_s = TWO_PI * v[PLUMB_P_OMEGA_HZ],
                                  .xi_per_s = v[PLUMB_P_XI],
                                  .equilibrium = (plumb_equilibrium)(int)v[PLUMB_P_EQUILIBRIUM],
                                  .t0_s = t0_s};
    const uint32_t k = plumb_params_window(p, dt_s);
    const double sigma = v[PLUMB_P_SIGMA];
    const plumb_kf_form form = v[PLUMB_P_KF_FORM] == 2.0 ? PLUMB_KF_FORM_ODE
                                                         : PLUMB_KF_FORM_QUADRATURE;
    cfg->estimator = (plumb_estimator_id)(int)v[PLUMB_P_ESTIMATOR];
    /* the field choice: a memory of 16 periods, whatever the window */
    const uint32_t memory = PLUMB_PARAMS_KF_MEMORY_PERIODS * plumb_params_period(p, dt_s);
    plumb_kf_config_default(&cfg->kf, &m, form, sigma, memory);
    if (v[PLUMB_P_Q_R] >= 0.0) { cfg->kf.q[0] = v[PLUMB_P_Q_R]; }
    if (v[PLUMB_P_Q_V] >= 0.0) {
        const double w1 = plumb_model_validate(&m) == PLUMB_OK ? plumb_model_w1(&m) : 1.0;
        cfg->kf.q[1] = v[PLUMB_P_Q_V];
        cfg->kf.q[2] = form == PLUMB_KF_FORM_ODE ? v[PLUMB_P_Q_V] * w1 * w1 : v[PLUMB_P_Q_V];
    }
    cfg->lsq.model = m;
    cfg->lsq.window = k;
    plumb_adaline_config_default(&cfg->adaline, &m, k, sigma);
    cfg->adaline.mu = v[PLUMB_P_MU];
    plumb_ekf_config_default(&cfg->ekf, &m, sigma);
    if (v[PLUMB_P_Q_W] >= 0.0) {
        const double sd = v[PLUMB_P_Q_W] * m.omega_rad_s; /* relative sd -> rad/s */
        cfg->ekf.q_w = sd * sd;
    }
    if (v[PLUMB_P_STEP_THRESHOLD] >= 0.0) { cfg->ekf.step_threshold = v[PLUMB_P_STEP_THRESHOLD]; }
    if (v[PLUMB_P_TRAIN_TOL] > 0.0) { cfg->adaline.tol = v[PLUMB_P_TRAIN_TOL]; }
    if (v[PLUMB_P_TRAIN_HOLD] >= 1.0 && v[PLUMB_P_TRAIN_HOLD] <= 4294967295.0) {
        cfg->adaline.hold = (uint32_t)v[PLUMB_P_TRAIN_HOLD];
    }
    cfg->retune = v[PLUMB_P_RETUNE] == 1.0;
    cfg->step_restart = v[PLUMB_P_STEP_RESTART] == 1.0;
    cfg->scale_mps2_per_rad = v[PLUMB_P_SCALE];
    cfg->null_rad = v[PLUMB_P_NULL];
    cfg->lsb_rad = v[PLUMB_P_LSB_RAD];
}

plumb_status plumb_params_validate(const plumb_params *p, double dt_s)
{
    for (unsigned i = 0; i < (unsigned)PLUMB_P_COUNT; i++) {
        if (plumb_param_check(i, p->v[i]) != PLUMB_OK) { return PLUMB_ERR_VALUE; }
    }
    plumb_app_config cfg;
    plumb_params_to_config(p, dt_s, 0.0, &cfg);
    return plumb_app_config_check(&cfg);
}
