/*
 * The Kalman filter's covariance recursion in float32, shared by kf-f32 and
 * kf-q31 (private to the firmware), in the U-D factorised form
 * P = U D U^T (U unit upper triangular, D diagonal > 0): Thornton's
 * weighted Gram-Schmidt time update and Bierman's scalar measurement
 * update. The factors have the square root of P's condition number, so
 * float32 keeps about twice the digits of a P recursion in the start-up
 * (P0 far above L cancels against L) and once a model mismatch makes the
 * gains matter (measured: the gains' error against float64 40x smaller,
 * docs/estimators.md). D stays positive by construction.
 *
 * ud[6] = {U01, U02, U12, D0, D1, D2}. Only +, -, *, / in a fixed order
 * (no libm, no contraction: -ffp-contract=off), so it rounds identically
 * on every IEEE-754 target: the board and the host give the same gains.
 */
#ifndef PLUMB_KF_COV_H
#define PLUMB_KF_COV_H

#include <stdint.h>
#include <string.h>

/* U = I, D = p0: P = diag(p0). */
static inline void plumb_kf_ud_init(float ud[6], const float p0[3])
{
    ud[0] = 0.0f;
    ud[1] = 0.0f;
    ud[2] = 0.0f;
    ud[3] = p0[0];
    ud[4] = p0[1];
    ud[5] = p0[2];
}

/* P00 = D0 + U01^2 D1 + U02^2 D2: alpha_r's variance. */
static inline float plumb_kf_ud_p00(const float ud[6])
{
    return (ud[3] + ud[0] * ud[0] * ud[4]) + ud[1] * ud[1] * ud[5];
}

/*
 * One step for Phi = [[1,0,0],[0,a,b],[0,c,e]] (F = {a, b, c, e}),
 * Q = diag(q), C = [1 1 0], var(v) = L: the factors of P(k|k) from those
 * of P(k-1|k-1); Kg = the gain, *S = C P(k|k-1) C^T + L.
 */
static inline void plumb_kf_cov_step(const float F[4], const float q[3], float L, float ud[6],
                                     float Kg[3], float *S_out)
{
    const float a = F[0], b = F[1], c = F[2], e = F[3];
    float U01 = ud[0], U02 = ud[1], U12 = ud[2];
    const float D0 = ud[3], D1 = ud[4], D2 = ud[5];
    /* Time update: the rows of W = [Phi U | I] orthogonalised against
     * diag(D, Q), last row first. Phi U = [[1, U01, U02], [0, a, g1],
     * [0, c, g2]]. */
    const float g1 = a * U12 + b, g2 = c * U12 + e;
    const float d2 = (c * c * D1 + g2 * g2 * D2) + q[2];
    const float i2 = 1.0f / d2;
    const float u02 = (U01 * c * D1 + U02 * g2 * D2) * i2;
    const float u12 = (a * c * D1 + g1 * g2 * D2) * i2;
    /* row 1 minus u12 row 2: (0, h1, h2 | 0, 1, -u12) */
    const float h1 = a - u12 * c, h2 = g1 - u12 * g2;
    const float d1 = ((h1 * h1 * D1 + h2 * h2 * D2) + q[1]) + u12 * u12 * q[2];
    /* row 0 minus u02 row 2: (1, k1, k2 | 1, 0, -u02) */
    const float k1 = U01 - u02 * c, k2 = U02 - u02 * g2;
    const float u01 = ((k1 * h1 * D1 + k2 * h2 * D2) + u02 * u12 * q[2]) / d1;
    /* minus u01 row 1: (1, m1, m2 | 1, -u01, m5) */
    const float m1 = k1 - u01 * h1, m2 = k2 - u01 * h2, m5 = u01 * u12 - u02;
    const float d0 = (((D0 + m1 * m1 * D1) + m2 * m2 * D2) + q[0]) + (u01 * u01 * q[1] + m5 * m5 * q[2]);
    U01 = u01;
    U02 = u02;
    U12 = u12;
    /* Measurement update (Bierman), h = [1 1 0]: f = U^T h, v = D f. */
    const float f1 = U01 + 1.0f, f2 = U02 + U12;
    const float v0 = d0, v1 = d1 * f1, v2 = d2 * f2;
    const float al0 = L + v0;
    const float ia0 = 1.0f / al0;
    ud[3] = d0 * L * ia0;
    float b0 = v0;
    const float al1 = al0 + v1 * f1;
    const float ia1 = 1.0f / al1;
    ud[4] = d1 * al0 * ia1;
    const float l1 = -f1 * ia0;
    const float t01 = U01;
    U01 = t01 + b0 * l1;
    b0 = b0 + v1 * t01;
    float b1 = v1;
    const float al2 = al1 + v2 * f2;
    const float ia2 = 1.0f / al2;
    ud[5] = d2 * al1 * ia2;
    const float l2 = -f2 * ia1;
    const float t02 = U02, t12 = U12;
    U02 = t02 + b0 * l2;
    b0 = b0 + v2 * t02;
    U12 = t12 + b1 * l2;
    b1 = b1 + v2 * t12;
    ud[0] = U01;
    ud[1] = U02;
    ud[2] = U12;
    Kg[0] = b0 * ia2;
    Kg[1] = b1 * ia2;
    Kg[2] = v2 * ia2;
    *S_out = al2;
}

/* The factors' health, after a step (app.c, every sample; docs/faults.md):
 * 1 when D0, D1, D2 are positive and finite and U01, U02, U12 finite, so
 * that P = U D U^T is symmetric positive definite; 0 (also for a NaN)
 * when the filter must be reset. On the IEEE bits, integer compares only:
 * positive and finite is 1 .. 0x7F7FFFFF (subnormals included), finite is
 * an exponent other than all ones. */
static inline int plumb_kf_ud_ok(const float ud[6])
{
    uint32_t u0, u1, u2, d0, d1, d2; /* one word each: loads, no copy */
    (void)memcpy(&u0, &ud[0], sizeof u0);
    (void)memcpy(&u1, &ud[1], sizeof u1);
    (void)memcpy(&u2, &ud[2], sizeof u2);
    (void)memcpy(&d0, &ud[3], sizeof d0);
    (void)memcpy(&d1, &ud[4], sizeof d1);
    (void)memcpy(&d2, &ud[5], sizeof d2);
    return d0 - 1u < 0x7F7FFFFFu && d1 - 1u < 0x7F7FFFFFu && d2 - 1u < 0x7F7FFFFFu &&
           (u0 << 1) < 0xFF000000u && (u1 << 1) < 0xFF000000u && (u2 << 1) < 0xFF000000u;
}

/* |x - x0| <= lim (also 0 for NaN) */
static inline int plumb_kf_near(float x, float x0, float lim)
{
    const float d = x - x0;
    return d <= lim && -d <= lim;
}

/* 1 when no factor moved by more than 2^-21 (a few ulps): D relative to
 * itself, U (dimensionless, unit triangular) absolutely: the recursion
 * has converged as far as float32 can tell (it may then sit on its fixed
 * point or cycle between neighbouring floats). Written out, no loop. */
static inline int plumb_kf_converged(const float before[6], const float ud[6])
{
    const float t = 0x1p-21f;
    return plumb_kf_near(ud[0], before[0], t) & plumb_kf_near(ud[1], before[1], t) &
           plumb_kf_near(ud[2], before[2], t) & plumb_kf_near(ud[3], before[3], before[3] * t) &
           plumb_kf_near(ud[4], before[4], before[4] * t) &
           plumb_kf_near(ud[5], before[5], before[5] * t);
}

/* The gains for this step: from the cache once *steady, else from a full
 * covariance step; the gains of the step that converged are kept for good.
 * Deterministic (the same on every target), so host and board agree. */
static inline void plumb_kf_gains(const float F[4], const float q[3], float L, float ud[6],
                                  uint32_t *steady, float kg_cache[3], float *S_cache,
                                  float Kg[3], float *S)
{
    if ((*steady & 0x80000000u) != 0u) {
        Kg[0] = kg_cache[0];
        Kg[1] = kg_cache[1];
        Kg[2] = kg_cache[2];
        *S = *S_cache;
        return;
    }
    /* the convergence test every 8th step (the factors and the sample count
     * are the same on every target, so the step it stops at is too) */
    if ((++*steady & 0x7FFFFFFFu) % 8u != 0u) {
        plumb_kf_cov_step(F, q, L, ud, Kg, S);
        return;
    }
    float before[6];
    (void)memcpy(before, ud, sizeof before);
    plumb_kf_cov_step(F, q, L, ud, Kg, S);
    if (plumb_kf_converged(before, ud) != 0) {
        *steady = 0x80000000u;
        kg_cache[0] = Kg[0];
        kg_cache[1] = Kg[1];
        kg_cache[2] = Kg[2];
        *S_cache = *S;
    }
}

#endif /* PLUMB_KF_COV_H */
