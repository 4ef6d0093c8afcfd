/*
 * The parts of the extended Kalman filter (ekf.h) that the float and the
 * fixed-point variants share, all in float32 (private to the firmware):
 * the rotation by the tracked frequency, the covariance, the phase
 * reference, the step detector and the health monitor. Only +, -, *, /
 * and sqrt in a fixed order (-ffp-contract=off): the same result on every
 * IEEE-754 target. The state itself belongs to the variant.
 */
#ifndef PLUMB_EKF_CORE_H
#define PLUMB_EKF_CORE_H

#include <math.h>
#include <string.h>

#include "plumb/ekf.h"

/* R(delta) - I for this step, and the Jacobian factor. */
typedef struct {
    float cm1;  /* cos(delta) - 1 (stable) or ch(delta) - 1 (unstable) */
    float sd;   /* sin(delta) or sh(delta) */
    float sg;   /* -1 stable, +1 unstable: sign of the (2,1) element */
    float g;    /* dt w / w1 */
} ekf_rot;

/* Status of one core step (what the variant must do to its state). */
enum { EKF_NONE = 0, EKF_RESTART = 1, EKF_DIVERGED = 2, EKF_REOPEN = 3 };

/* Set up the core in state units: `unit` is the size of one state unit in
 * rad (1 for ekf-f32, lsb for ekf-q31). cfg validated. */
void plumb_ekf_core_init(plumb_ekf_core *c, const plumb_ekf_config *cfg, double unit);
/* Back to P0, w0 and sample 0; the counters are kept. */
void plumb_ekf_core_reset(plumb_ekf_core *c);

static inline void ekf_rot_of(const plumb_ekf_core *c, ekf_rot *r)
{
    const float dw = c->dw;
    const float num = dw * (2.0f * c->w0 + dw);      /* w^2 - w0^2 */
    const float w1 = sqrtf(c->w10 * c->w10 + num);   /* w1^2 = w^2 -+ xi^2 */
    const float delta = c->dt * num / (w1 + c->w10); /* (w1 - w10) dt */
    const float d2 = delta * delta;
    r->sg = c->sg;
    r->cm1 = c->sg2 * d2;                 /* -+ d^2/2 */
    r->sd = delta + c->sg6 * (delta * d2); /* d -+ d^3/6 */
    /* during the warm-up w is held: no w column */
    r->g = c->warm ? 0.0f : c->dt * (c->w0 + dw) / w1;
}

/* This step's oscillator block F = Phi0 R(delta) as F - I (fm1[0], fm1[3])
 * and its off-diagonal (f[1], f[2]): small numbers that keep their
 * precision, so x+ = x + (F - I) x rounds once, at the end. */
static inline void ekf_block(const plumb_ekf_core *c, const ekf_rot *r, float f[4])
{
    const float ssd = r->sg * r->sd;
    /* a - 1 = am1 + cm1 + am1 cm1 + b0 sg sd, and the like */
    f[0] = ((c->am1 + r->cm1) + c->am1 * r->cm1) + c->b0 * ssd;
    f[1] = (r->sd + c->b0) + (c->am1 * r->sd + c->b0 * r->cm1);
    f[2] = (ssd + c->c0) + (c->em1 * ssd + c->c0 * r->cm1);
    f[3] = ((c->em1 + r->cm1) + c->em1 * r->cm1) + c->c0 * r->sd;
}

/*
 * Covariance: predict with F = [[1,0,0,0],[0,a,b,j1],[0,c,e,j2],[0,0,0,1]]
 * ([[a,b],[c,e]] = Phi0 R(delta) = I + fm, (j1, j2) = g (v+, sg u+)), add
 * Q, then the update for H = [1 1 0 0] in the Joseph form written for any
 * gain: P+ = (I - K H) P (I - K H)^T + K L K^T
 *          = P - K h^T - (h - S K) K^T,  h = P H^T, S = H P H^T + L,
 * so the rounding of K = h / S (the residual h - S K) is accounted for as
 * the product form would. K = the gain, *S and *invS = 1 / S.
 */
static inline void ekf_cov_step(plumb_ekf_core *c, const ekf_rot *r, const float fm[4], float up,
                                float vp, float K[4], float *S_out, float *invS_out)
{
    float *P = c->P; /* 00 01 02 03 11 12 13 22 23 33 */
    const float a = 1.0f + fm[0], b = fm[1], cc = fm[2], e = 1.0f + fm[3];
    const float j1 = r->g * vp, j2 = r->sg * r->g * up;
    {
        /* rows 1 and 2 of F P (written out: no loop, no copy on the stack) */
#define EKF_FP_ROW(k, p1k, p2k, p3k)                  \
    const float m1_##k = (a * (p1k) + b * (p2k)) + j1 * (p3k); \
    const float m2_##k = (cc * (p1k) + e * (p2k)) + j2 * (p3k)
        EKF_FP_ROW(0, P[1], P[2], P[3]);
        EKF_FP_ROW(1, P[4], P[5], P[6]);
        EKF_FP_ROW(2, P[5], P[7], P[8]);
        EKF_FP_ROW(3, P[6], P[8], P[9]);
#undef EKF_FP_ROW
        P[0] = P[0] + c->q[0];
        P[1] = m1_0;
        P[2] = m2_0;
        /* P[3] unchanged */
        P[4] = ((m1_1 * a + m1_2 * b) + m1_3 * j1) + c->q[1];
        P[5] = (m1_1 * cc + m1_2 * e) + m1_3 * j2;
        P[6] = m1_3;
        P[7] = ((m2_1 * cc + m2_2 * e) + m2_3 * j2) + c->q[1];
        P[8] = m2_3;
        if (!c->warm) { P[9] = P[9] + c->q[2]; }
    }
    const float h0 = P[0] + P[1], h1 = P[1] + P[4], h2 = P[2] + P[5], h3 = P[3] + P[6];
    const float S = (h0 + h1) + c->L;
    const float invS = 1.0f / S;
    const float k0 = h0 * invS, k1 = h1 * invS, k2 = h2 * invS, k3 = h3 * invS;
    const float r0 = h0 - S * k0, r1 = h1 - S * k1, r2 = h2 - S * k2, r3 = h3 - S * k3;
    /* upper triangle, row by row (written out) */
#define EKF_JOSEPH(n, i, j) P[n] = P[n] - (k##i * h##j + r##i * k##j)
    EKF_JOSEPH(0, 0, 0);
    EKF_JOSEPH(1, 0, 1);
    EKF_JOSEPH(2, 0, 2);
    EKF_JOSEPH(3, 0, 3);
    EKF_JOSEPH(4, 1, 1);
    EKF_JOSEPH(5, 1, 2);
    EKF_JOSEPH(6, 1, 3);
    EKF_JOSEPH(7, 2, 2);
    EKF_JOSEPH(8, 2, 3);
    EKF_JOSEPH(9, 3, 3);
#undef EKF_JOSEPH
    K[0] = k0;
    K[1] = k1;
    K[2] = k2;
    K[3] = k3;
    *S_out = S;
    *invS_out = invS;
}

/* Amplitudes referenced to t = 0 from the local (u, v) now (osc.h). */
static inline void ekf_to_abs(const plumb_ekf_core *c, float u, float v, float *ac, float *as)
{
    if (c->stable != 0u) {
        *ac = u * c->C - v * c->S;
        *as = u * c->S + v * c->C;
    } else {
        *ac = u * c->C - v * c->S;
        *as = v * c->C - u * c->S;
    }
}

/* The phase reference one sample on, by R(theta0 + delta) (undamped):
 * each step advances it before its output. */
static inline void ekf_phase_advance(plumb_ekf_core *c, const ekf_rot *r)
{
    /* cos(theta0 + delta) - 1 and sin(theta0 + delta) (ch, sh unstable) */
    const float crm1 = c->crm1;
    const float cm1 = (crm1 + r->cm1 + crm1 * r->cm1) + r->sg * c->sr * r->sd;
    const float sn = (c->sr + c->sr * r->cm1) + (1.0f + crm1) * r->sd;
    const float C = c->C, S = c->S;
    float nC = C + (C * cm1 + r->sg * S * sn);
    float nS = S + (S * cm1 + C * sn);
    if (c->stable && (c->since & 31u) == 0u) { /* keep C^2 + S^2 = 1 (first order),
                                                  * every 32nd sample: the drift
                                                  * is ~1e-7 per sample */
        const float k = 1.5f - 0.5f * (nC * nC + nS * nS);
        nC *= k;
        nS *= k;
    }
    c->C = nC;
    c->S = nS;
}

/* The rare paths of ekf_after (ekf_core.c). */
void plumb_ekf_core_nis_diverged(plumb_ekf_core *c);
int plumb_ekf_core_acquire(plumb_ekf_core *c, float amp2);
void plumb_ekf_core_detector(plumb_ekf_core *c);

/* loc_k when the restart's mean is ready and waits to be applied */
#define EKF_LOC_APPLY 0xFFFFFFFFu

#define EKF_CUM_MASK (2u * PLUMB_EKF_STEP_BLOCKS - 1u)
/* Samples after a block end until its tests and a placing are done
 * (store 1 + windows 5 + candidates 16 + restart 2), plus one. */
#define EKF_VALID_AFTER PLUMB_EKF_VALID_AFTER

/* One unit of the detector's work: a window test and the restart's
 * second unit inline (the samples after a block end), the store, the
 * placing and the restart's first unit out of line. A window of
 * n blocks alarms when sum^2 > threshold^2 n B. */
static inline int ekf_detector(plumb_ekf_core *c, float *restart_mean, uint32_t *flags)
{
    if (c->test_n != 0u) {
        const uint32_t n = c->test_n, last = c->nblocks - 1u;
        const float now = c->cum_e[last & EKF_CUM_MASK];
        const float sum = n < c->nblocks ? now - c->cum_e[(last - n) & EKF_CUM_MASK] : now;
        const float s2 = sum * sum;
        /* of the windows over the threshold, the one with the largest
         * s^2 / n (s^2 / n > bs^2 / bn <=> s^2 bn > bs^2 n) */
        if (s2 > c->thrB * (float)n &&
            (c->best_n == 0u || s2 * (float)c->best_n > c->best_s2 * (float)n)) {
            c->best_s2 = s2;
            c->best_n = n;
        }
        c->test_n = n << 1;
        if (c->test_n > PLUMB_EKF_STEP_BLOCKS || c->test_n > c->nblocks) {
            c->test_n = 0;
            if (c->best_n != 0u) { /* an alarm: place the change, from the last block */
                c->loc_k = 1;
                c->loc_sa = 0.0f;
                c->loc_sy = 0.0f;
                c->loc_y = 0.0f;
                c->loc_v = -1.0f;
                c->loc_best = 1;
            }
        }
        return EKF_NONE;
    }
    if (c->loc_k == EKF_LOC_APPLY) { /* the restart's second unit */
        c->loc_k = 0;
        *restart_mean = c->rs_mean;
        /* the samples since the first unit were measured against the old
         * origin; the variant moves it by the mean now */
        c->cur_y -= c->rs_mean * (float)c->in_block;
        c->steps++;
        c->since = 0;
        *flags |= PLUMB_EST_STEP;
        return EKF_RESTART;
    }
    plumb_ekf_core_detector(c);
    return EKF_NONE;
}

/*
 * After the state update: health, steps, flags. nu and z_minus_up_ref =
 * z - u(k|k-1) - y_ref in state units (float); amp2 = u^2 + v^2 now.
 * Returns EKF_NONE; EKF_REOPEN (the variant sets y_ref = alpha_r);
 * EKF_RESTART with *restart_mean = the mean of z - u(k|k-1) - y_ref since
 * the estimated change (the variant sets alpha_r = y_ref + mean; the core
 * has already set P); or EKF_DIVERGED (the variant resets its state; the
 * core has already reset itself). The per-sample part is inline.
 */
static inline int ekf_after(plumb_ekf_core *c, float nu, float invS, float z_minus_up_ref,
                            float amp2, float *restart_mean, uint32_t *flags)
{
    *flags = 0;
    /* clipped: one start-up transient must not hold the average up */
    float nis = nu * nu * invS;
    if (!(nis <= 100.0f)) { nis = 100.0f; }
    c->nis += c->nis_a * (nis - c->nis);
    if (c->nis > c->nis_lim && c->acquired) { /* the start-up is not judged */
        if (++c->nis_over >= c->nis_window) {
            plumb_ekf_core_nis_diverged(c);
            *flags = PLUMB_EST_DIVERGED;
            return EKF_DIVERGED;
        }
    } else {
        c->nis_over = 0;
    }
    int r = EKF_NONE;
    if (c->since < UINT32_MAX) { c->since++; }
    if (c->warm && --c->warm == 0u) { c->P[9] = c->p0[3]; } /* now w is free */
    if (!c->acquired) {
        r = plumb_ekf_core_acquire(c, amp2);
    } else if (c->detect != 0u) {
        c->cur_e += nu * sqrtf(invS);
        c->cur_y += z_minus_up_ref;
        if (++c->in_block == c->block_len) { /* stored by the next sample */
            c->done_e = c->cur_e;
            c->done_y = c->cur_y;
            c->cur_e = 0.0f;
            c->cur_y = 0.0f;
            c->in_block = 0;
            c->stored = 1;
        } else if ((c->stored | c->test_n | c->loc_k) != 0u) {
            r = ekf_detector(c, restart_mean, flags);
        } else {
            /* nothing pending: the detector waits for the block's end */
        }
    } else {
        /* acquired, no step detector */
    }
    /* valid once the first whole block after the (re)start has been tested
     * (a second alarm, after a large step placed inside a block, comes
     * then: see ekf.h), and P_rr is small enough */
    if (c->acquired && c->since >= c->block_len + EKF_VALID_AFTER && c->P[0] <= c->valid_var) {
        *flags |= PLUMB_EST_VALID;
    }
    return r;
}

/* The covariance's health, after a step (app.c, every sample;
 * docs/faults.md): 1 when P_rr, P_uu, P_vv are positive, P_ww >= 0 (0
 * while w is held: its row is 0 then), all finite, and every
 * off-diagonal element within its Cauchy-Schwarz bound,
 * P_ij^2 <= (1 + 2^-10) P_ii P_jj (the margin covers float32 rounding of a
 * correlation near 1, as alpha_r's and u's right after the start); 0 (also
 * for a NaN anywhere) when the filter must be reset. P is stored as its
 * upper triangle, so it is symmetric by construction. */
static inline int ekf_cov_ok(const plumb_ekf_core *c)
{
    const float *P = c->P; /* 00 01 02 03 11 12 13 22 23 33 */
    uint32_t b0, b1, b2, b3;
    (void)memcpy(&b0, &P[0], sizeof b0);
    (void)memcpy(&b1, &P[4], sizeof b1);
    (void)memcpy(&b2, &P[7], sizeof b2);
    (void)memcpy(&b3, &P[9], sizeof b3);
    /* the diagonal on its IEEE bits: positive and finite 1 .. 0x7F7FFFFF,
     * P_ww non-negative and finite 0 .. 0x7F7FFFFF */
    if (!(b0 - 1u < 0x7F7FFFFFu && b1 - 1u < 0x7F7FFFFFu && b2 - 1u < 0x7F7FFFFFu &&
          b3 < 0x7F800000u)) {
        return 0;
    }
    const float k = 1.0f + 0x1p-10f;
    const float k0 = k * P[0], k1 = k * P[4], k2 = k * P[7];
    return P[1] * P[1] <= k0 * P[4] && P[2] * P[2] <= k0 * P[7] && P[3] * P[3] <= k0 * P[9] &&
           P[5] * P[5] <= k1 * P[7] && P[6] * P[6] <= k1 * P[9] && P[8] * P[8] <= k2 * P[9];
}

/* A non-finite state: count it and go back to the prior (time runs on). */
void plumb_ekf_core_diverge(plumb_ekf_core *c);

/* Unstable equilibrium: the state left the linear model's interval on
 * this sample; from the next one the variant holds it (ekf.h "Range"). */
static inline void ekf_park(plumb_ekf_core *c)
{
    c->parked = 1u;
    c->range_exits++;
}

/* Parked: 1 when z - alpha_r (state units) is back within the interval. */
static inline int ekf_reenters(const plumb_ekf_core *c, float z_minus_r)
{
    const float d = z_minus_r < 0.0f ? -z_minus_r : z_minus_r;
    return d <= c->vmax; /* 0 for a NaN */
}

/* dw clamped to +-50 % of w0. */
static inline float ekf_clamp_dw(const plumb_ekf_core *c, float dw)
{
    const float lim = 0.5f * c->w0;
    return dw > lim ? lim : (dw < -lim ? -lim : dw);
}

void plumb_ekf_core_health(const plumb_ekf_core *c, plumb_ekf_health *h);

#endif /* PLUMB_EKF_CORE_H */
