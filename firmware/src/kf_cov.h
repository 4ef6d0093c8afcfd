/*
 * The Kalman filter's covariance recursion in float32, shared by kf-f32 and
 * kf-q31 (private to the firmware). Only +, -, *, / in a fixed order (no
 * libm, no contraction: -ffp-contract=off), so it rounds identically on
 * every IEEE-754 target: the board and the host give the same gains.
 */
#ifndef PLUMB_KF_COV_H
#define PLUMB_KF_COV_H

#include <stdint.h>
#include <string.h>

/* P (symmetric P00 P01 P02 P11 P12 P22) -> P(k|k) for C = [1 1 0];
 * Kg = the gain, *S = C P(k|k-1) C^T + L. */
static inline void plumb_kf_cov_step(const float F[4], const float q[3], float L, float P[6],
                                     float Kg[3], float *S_out)
{
    /* Predict: P(k|k-1) = Phi P Phi^T + Q, exploiting the block structure. */
    {
        const float b = P[1], c = P[2], d = P[3], e = P[4], f = P[5];
        const float t00 = F[0] * d + F[1] * e, t01 = F[0] * e + F[1] * f;
        const float t10 = F[2] * d + F[3] * e, t11 = F[2] * e + F[3] * f;
        P[0] = P[0] + q[0];
        P[1] = b * F[0] + c * F[1];
        P[2] = b * F[2] + c * F[3];
        P[3] = t00 * F[0] + t01 * F[1] + q[1];
        P[4] = t00 * F[2] + t01 * F[3];
        P[5] = t10 * F[2] + t11 * F[3] + q[2];
    }
    /* Scalar innovation: no matrix inverse. */
    const float h[3] = {P[0] + P[1], P[1] + P[3], P[2] + P[4]};
    const float S = (h[0] + h[1]) + L;
    Kg[0] = h[0] / S;
    Kg[1] = h[1] / S;
    Kg[2] = h[2] / S;
    /* Joseph form: A = (I - K C) P = P - K h^T;
     * P = A (I - K C)^T + L K K^T, i.e. P_ij = A_ij - K_j (A_i0 + A_i1) + L K_i K_j. */
    {
        const float full[3][3] = {{P[0], P[1], P[2]}, {P[1], P[3], P[4]}, {P[2], P[4], P[5]}};
        float A[3][3];
        for (int i = 0; i < 3; i++)
            for (int j = 0; j < 3; j++) A[i][j] = full[i][j] - Kg[i] * h[j];
        int n = 0;
        for (int i = 0; i < 3; i++) {
            const float ai = A[i][0] + A[i][1];
            for (int j = i; j < 3; j++) P[n++] = (A[i][j] - Kg[j] * ai) + L * Kg[i] * Kg[j];
        }
    }
    *S_out = S;
}

/* 1 when every entry of P moved by at most 2^-21 of itself (a few ulps):
 * the recursion has converged as far as float32 can tell (it may then sit
 * on its fixed point or cycle between neighbouring floats). */
static inline int plumb_kf_converged(const float before[6], const float P[6])
{
    for (int i = 0; i < 6; i++) {
        const float d = P[i] - before[i];
        const float lim = (before[i] < 0.0f ? -before[i] : before[i]) * 0x1p-21f;
        if (!(d <= lim && -d <= lim)) return 0;
    }
    return 1;
}

/* The gains for this step: from the cache once *steady, else from a full
 * covariance step; the gains of the step that converged are kept for good.
 * Deterministic (the same on every target), so host and board agree. */
static inline void plumb_kf_gains(const float F[4], const float q[3], float L, float P[6],
                                  uint32_t *steady, float kg_cache[3], float *S_cache,
                                  float Kg[3], float *S)
{
    if (*steady & 0x80000000u) {
        Kg[0] = kg_cache[0];
        Kg[1] = kg_cache[1];
        Kg[2] = kg_cache[2];
        *S = *S_cache;
        return;
    }
    /* the convergence test every 8th step (P and the sample count are the
     * same on every target, so the step it stops at is too) */
    if ((++*steady & 0x7FFFFFFFu) % 8u != 0u) {
        plumb_kf_cov_step(F, q, L, P, Kg, S);
        return;
    }
    float before[6];
    memcpy(before, P, sizeof before);
    plumb_kf_cov_step(F, q, L, P, Kg, S);
    if (plumb_kf_converged(before, P)) {
        *steady = 0x80000000u;
        kg_cache[0] = Kg[0];
        kg_cache[1] = Kg[1];
        kg_cache[2] = Kg[2];
        *S_cache = *S;
    }
}

#endif /* PLUMB_KF_COV_H */
