/*
 * plumb: the oscillation's time reference.
 *
 * Every estimator first finds the oscillation *now* (at the newest sample
 * t_n) as two "local" quantities
 *     u = alpha_v(t_n),   v = (alpha_v'(t_n) + xi*alpha_v(t_n)) / w1
 * (w1 = sqrt(w^2 - xi^2) stable, sqrt(w^2 + xi^2) unstable), and then
 * reports the amplitudes referenced to t = 0 by undoing the rotation w1*t_n:
 *
 *   stable:    alpha_c = u cos(w1 t) - v sin(w1 t)
 *              alpha_s = u sin(w1 t) + v cos(w1 t)
 *   unstable:  alpha_c =  u ch(w1 t) - v sh(w1 t)
 *              alpha_s = -u sh(w1 t) + v ch(w1 t)
 *
 * so that alpha_v(t) = alpha_c cos(w1 t) + alpha_s sin(w1 t) (ch/sh when
 * unstable) for the ideal model, with constant alpha_c, alpha_s; with
 * damping they are the instantaneous amplitudes, e^{-xi t} times the
 * initial ones. The generator's truth columns use the same definition.
 *
 * Stable phase: a 64-bit phase accumulator (one turn = 2^64), so the phase
 * error after 2^32 samples is below 1e-9 rad. cos/sin come from the integer
 * plumb_sincos_q31() (fixed.h, error <= 3 * 2^-31) for both the float and
 * the fixed-point rotation: cheaper than sinf/cosf on a Cortex-M4 and
 * bit-identical on every target.
 * Unstable, float32: t_n is formed in float from the sample count (exact to
 * 2^24 samples) and ch/sh from expf; the hyperbolic case is meant for short
 * intervals. Unstable, fixed point: e^{+-w1 t_n} are two double recurrences
 * (one multiplication each per sample; IEEE double is exact-rounded on
 * every target, so the result is bit-identical; relative error n * 2^-53).
 */
#ifndef PLUMB_OSC_H
#define PLUMB_OSC_H

#include "plumb/types.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint64_t phase;      /**< stable: w1*t_n as a fraction of a turn */
    uint64_t phase0;     /**< stable: phase at sample 0 */
    uint64_t inc;        /**< stable: w1*dt as a fraction of a turn */
    float w1dt;          /**< unstable: w1*dt */
    float w1t0;          /**< unstable: w1*t0 */
    uint32_t n;          /**< samples since reset */
    plumb_equilibrium eq;
    double ep, em;       /**< unstable: e^{w1 t_n}, e^{-w1 t_n} */
    double ep0, em0;     /**< unstable: the same at sample 0 */
    double gp, gm;       /**< unstable: e^{w1 dt}, e^{-w1 dt} */
} plumb_osc_ref;

/** w1 of the model (damped natural frequency), rad/s. */
double plumb_model_w1(const plumb_model_config *m);

/** Set up for a validated model; the reference sits at sample 0. */
void plumb_osc_ref_init(plumb_osc_ref *r, const plumb_model_config *m);
/** Back to sample 0. */
void plumb_osc_ref_reset(plumb_osc_ref *r);
/** Advance one sample. */
void plumb_osc_ref_advance(plumb_osc_ref *r);
/** Local (u, v) at the current sample -> amplitudes referenced to t = 0. */
void plumb_osc_ref_to_abs(const plumb_osc_ref *r, float u, float v,
                          float *alpha_c, float *alpha_s);
/** Amplitudes referenced to t = 0 -> local (u, v) at the current sample. */
void plumb_osc_ref_to_local(const plumb_osc_ref *r, float alpha_c,
                            float alpha_s, float *u, float *v);

/**
 * Fixed point, any common Q format (the *_q31 estimators use codes * 2^-8):
 * the same two rotations, rounded to nearest and saturated to int32
 * (*sat |= 1 when a result clipped). Stable: cos/sin in Q31, 64-bit
 * products, |result| <= |u| + |v| so only inputs beyond full scale can
 * clip. Unstable: in double (ch/sh grow without bound), then saturated.
 */
void plumb_osc_ref_to_abs_q31(const plumb_osc_ref *r, int32_t u, int32_t v,
                              int32_t *alpha_c, int32_t *alpha_s, uint32_t *sat);
void plumb_osc_ref_to_local_q31(const plumb_osc_ref *r, int32_t alpha_c,
                                int32_t alpha_s, int32_t *u, int32_t *v, uint32_t *sat);

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_OSC_H */
