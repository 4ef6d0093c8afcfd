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
 * error after 2^32 samples is below 1e-9 rad; float32 angle resolution
 * (2^-24 turn) limits the rotation, not the accumulator.
 * Unstable: t_n is formed in float from the sample count (exact to 2^24
 * samples); the hyperbolic case is meant for short intervals.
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

#ifdef __cplusplus
}
#endif

#endif /* PLUMB_OSC_H */
