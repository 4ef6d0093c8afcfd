#include "plumb/types.h"

#include <math.h>
#include <stddef.h>

const char *plumb_status_str(plumb_status s)
{
    switch (s) {
    case PLUMB_OK: return "ok";
    case PLUMB_ERR_NULL: return "null pointer";
    case PLUMB_ERR_RATE: return "sample period dt not finite or <= 0";
    case PLUMB_ERR_OMEGA: return "natural frequency w not finite or <= 0";
    case PLUMB_ERR_NYQUIST: return "w*dt >= pi: the oscillation aliases at this rate";
    case PLUMB_ERR_XI: return "damping xi not finite, < 0, or >= w (stable equilibrium)";
    case PLUMB_ERR_EQUILIBRIUM: return "equilibrium is neither stable nor unstable";
    case PLUMB_ERR_T0: return "time origin t0 not finite";
    case PLUMB_ERR_SIGMA: return "sensor noise sigma_0 not finite, <= 0, or sigma_0^2 outside 2^-62..2^62 (float32)";
    case PLUMB_ERR_WINDOW: return "window K < 4 or larger than PLUMB_MAX_WINDOW";
    case PLUMB_ERR_SINGULAR: return "design matrix rank deficient: window too short to separate the oscillation";
    case PLUMB_ERR_FORM: return "Kalman form is neither 1 nor 2";
    case PLUMB_ERR_X0: return "initial state x0 not finite or beyond +-2^31 (float32)";
    case PLUMB_ERR_P0: return "P0 diagonal not finite, <= 0, outside 2^-62..2^62, or wider than 1e4 sigma_0^2 (float32)";
    case PLUMB_ERR_Q: return "Q diagonal not finite, < 0, or above sigma_0^2 per sample (float32)";
    case PLUMB_ERR_MU: return "NLMS step mu outside (0, 2)";
    case PLUMB_ERR_EPS: return "NLMS regulariser eps not finite, <= 0, or not a normal float32";
    case PLUMB_ERR_TOL: return "stopping tolerance not finite, <= 0, or not a normal float32";
    case PLUMB_ERR_HOLD: return "stopping hold count is 0";
    case PLUMB_ERR_SCALE: return "scale factor or null not finite as a float32";
    case PLUMB_ERR_ESTIMATOR: return "unknown estimator";
    case PLUMB_ERR_SIZE: return "buffer size does not match 3*K";
    case PLUMB_ERR_VALUE: return "value not finite";
    case PLUMB_ERR_VALID: return "validity threshold not finite, <= 0, or its square outside 2^-62..2^62 (float32)";
    case PLUMB_ERR_LSB: return "ADC lsb_rad not finite, <= 0, or outside the float32 range (1/lsb, lsb/256, the full-scale angle)";
    case PLUMB_ERR_FIXED: return "a constant does not fit its fixed-point format";
    case PLUMB_ERR_BUSY: return "a reconfiguration is already in progress";
    case PLUMB_ERR_COST: return "the estimator would not fit in half the sample period";
    case PLUMB_ERR_RETUNE: return "retune needs the stable equilibrium";
    }
    return "unknown status";
}

plumb_status plumb_model_validate(const plumb_model_config *m)
{
    if (m == NULL) { return PLUMB_ERR_NULL; }
    if (!isfinite(m->dt_s) || m->dt_s <= 0.0) { return PLUMB_ERR_RATE; }
    if (!isfinite(m->omega_rad_s) || m->omega_rad_s <= 0.0) { return PLUMB_ERR_OMEGA; }
    if (m->equilibrium != PLUMB_EQ_STABLE && m->equilibrium != PLUMB_EQ_UNSTABLE) {
        return PLUMB_ERR_EQUILIBRIUM;
    }
    if (!isfinite(m->xi_per_s) || m->xi_per_s < 0.0) { return PLUMB_ERR_XI; }
    if (m->equilibrium == PLUMB_EQ_STABLE && m->xi_per_s >= m->omega_rad_s) {
        return PLUMB_ERR_XI;
    }
    if (m->equilibrium == PLUMB_EQ_STABLE &&
        m->omega_rad_s * m->dt_s >= 3.14159265358979323846) {
        return PLUMB_ERR_NYQUIST;
    }
    if (!isfinite(m->t0_s)) { return PLUMB_ERR_T0; }
    return PLUMB_OK;
}
