#include "ekf_core.h"

#include <stdbool.h>
#include <stddef.h>
#include <string.h>

#include "f32_range.h"
#include "main_loop.h"
#include "plumb/osc.h"

#define TWO_PI 6.283185307179586

void plumb_ekf_config_default(plumb_ekf_config *cfg, const plumb_model_config *m, double sigma0)
{
    (void)memset(cfg, 0, sizeof *cfg);
    cfg->model = *m;
    cfg->sigma0 = sigma0;
    for (int i = 0; i < 3; i++) {
        cfg->x0[i] = 0.0;
        cfg->p0[i] = PLUMB_KF_MAX_P0_RATIO * sigma0 * sigma0;
    }
    const double w0 = m->omega_rad_s;
    cfg->p0_w = (0.05 * w0) * (0.05 * w0);
    cfg->q_r = 0.0;
    cfg->q_v = 0.0;
    cfg->q_w = (PLUMB_EKF_QW_FRAC * w0) * (PLUMB_EKF_QW_FRAC * w0);
    cfg->reopen_frac = 0.1;
    cfg->step_threshold = PLUMB_EKF_STEP_THRESHOLD;
    cfg->nis_limit = 10.0;
    /* 16 periods of samples */
    const double per = TWO_PI / (w0 * m->dt_s);
    cfg->nis_window = isfinite(per) && per > 0.0 && per < 1e8 ? (uint32_t)(16.0 * per + 0.5) : 1u;
    if (cfg->nis_window == 0u) { cfg->nis_window = 1u; }
    cfg->alpha_v_max = PLUMB_LINEAR_RANGE_RAD;
    cfg->valid_std = sigma0;
}

static int finite_pos(double v) { return isfinite(v) && v > 0.0; }
static int finite_nonneg(double v) { return isfinite(v) && v >= 0.0; }

/* Samples per block: one nominal period (unstable: one e-folding time
 * 1/w, the solutions have no period), at least 32. */
static uint32_t block_len(const plumb_model_config *m)
{
    const double turn = m->equilibrium == PLUMB_EQ_STABLE ? TWO_PI : 1.0;
    const double per = turn / (m->omega_rad_s * m->dt_s);
    if (!(per < 1048576.0)) { return 1048576u; }
    const uint32_t b = (uint32_t)(per + 0.5);
    return b < 32u ? 32u : b;
}

PLUMB_MAIN_LOOP
plumb_status plumb_ekf_config_validate(const plumb_ekf_config *cfg)
{
    if (cfg == NULL) { return PLUMB_ERR_NULL; }
    plumb_status st = plumb_model_validate(&cfg->model);
    if (st != PLUMB_OK) { return st; }
    /* the variances the float32 covariance holds, in rad^2 and (rad/s)^2,
     * within f32_range.h's range (q_r, q_v <= sigma_0^2 and q_w <= p0_w
     * below); ekf-q31 checks its codes^2 in its own init */
    if (!finite_pos(cfg->sigma0) || !plumb_f32_var(cfg->sigma0 * cfg->sigma0)) {
        return PLUMB_ERR_SIGMA;
    }
    const double s2 = cfg->sigma0 * cfg->sigma0;
    for (int i = 0; i < 3; i++) {
        if (!isfinite(cfg->x0[i]) || !plumb_f32_state(cfg->x0[i])) { return PLUMB_ERR_X0; }
        if (!finite_pos(cfg->p0[i]) || !plumb_f32_var(cfg->p0[i]) ||
            cfg->p0[i] > PLUMB_EKF_MAX_P0_RATIO * s2 * (1.0 + 1e-9)) {
            return PLUMB_ERR_P0;
        }
    }
    const double w0 = cfg->model.omega_rad_s;
    /* w stays within +-50 % of w0 (the state is clamped there): a prior
     * wider than 20 % is not a nominal frequency any more */
    if (!finite_pos(cfg->p0_w) || !plumb_f32_var(cfg->p0_w) ||
        cfg->p0_w > (0.2 * w0) * (0.2 * w0)) {
        return PLUMB_ERR_P0;
    }
    if (!plumb_f32_pos(cfg->model.dt_s)) { return PLUMB_ERR_RATE; } /* dt in float32 */
    if (!finite_nonneg(cfg->q_r) || !finite_nonneg(cfg->q_v) || !finite_nonneg(cfg->q_w)) {
        return PLUMB_ERR_Q;
    }
    if (cfg->q_r > s2 || cfg->q_v > s2 || cfg->q_w > cfg->p0_w) { return PLUMB_ERR_Q; }
    if (!finite_nonneg(cfg->reopen_frac) || cfg->reopen_frac > 1e3) { return PLUMB_ERR_TOL; }
    if (!finite_nonneg(cfg->step_threshold) || cfg->step_threshold > 1e3) { return PLUMB_ERR_TOL; }
    if (!isfinite(cfg->nis_limit) || !(cfg->nis_limit > 1.0) || cfg->nis_limit > 1e6) {
        return PLUMB_ERR_TOL;
    }
    if (cfg->nis_window == 0u) { return PLUMB_ERR_HOLD; }
    if (!finite_pos(cfg->alpha_v_max) || cfg->alpha_v_max > 1e3) { return PLUMB_ERR_VALUE; }
    if (!finite_pos(cfg->valid_std) || !plumb_f32_var(cfg->valid_std * cfg->valid_std)) {
        return PLUMB_ERR_VALID;
    }
    /* the Taylor series of R(delta) holds for |delta| <= 0.05 rad: the
     * clamped w (+-50 %) at this rate must stay within it */
    if (0.5 * w0 * cfg->model.dt_s > 0.05) { return PLUMB_ERR_NYQUIST; }
    /* the tracked w ranges over +-50 % of w0: w1 must stay real (stable:
     * xi < w0 / 2, with a margin) and the step angle's change within the
     * Taylor series' range at both ends */
    {
        const double xi = cfg->model.xi_per_s, dt = cfg->model.dt_s;
        const bool stable = cfg->model.equilibrium == PLUMB_EQ_STABLE;
        if (stable && xi >= 0.45 * w0) { return PLUMB_ERR_XI; }
        const double w10 = plumb_model_w1(&cfg->model);
        for (int k = -1; k <= 1; k += 2) {
            const double w = w0 * (1.0 + 0.5 * (double)k);
            const double w1 = stable ? sqrt(w * w - xi * xi) : sqrt(w * w + xi * xi);
            if (fabs(w1 - w10) * dt > 0.05) { return PLUMB_ERR_NYQUIST; }
        }
        /* unstable: the phase reference at sample 0, ch and sh of
         * w1 (t0 - dt), in float32 (plumb_ekf_core_init) */
        if (!stable && !plumb_f32_finite(cosh(w10 * (cfg->model.t0_s - dt)))) { return PLUMB_ERR_T0; }
    }
    return PLUMB_OK;
}

PLUMB_MAIN_LOOP
void plumb_ekf_core_init(plumb_ekf_core *c, const plumb_ekf_config *cfg, double unit)
{
    (void)memset(c, 0, sizeof *c);
    const plumb_model_config *m = &cfg->model;
    const double u2 = unit * unit;
    for (int i = 0; i < 3; i++) { c->p0[i] = (float)(cfg->p0[i] / u2); }
    c->p0[3] = (float)cfg->p0_w;
    c->q[0] = (float)(cfg->q_r / u2);
    c->q[1] = (float)(cfg->q_v / u2);
    c->q[2] = (float)cfg->q_w;
    c->L = (float)(cfg->sigma0 * cfg->sigma0 / u2);
    c->valid_var = (float)(cfg->valid_std * cfg->valid_std / u2);
    c->vmax = (float)(cfg->alpha_v_max / unit);
    c->stable = m->equilibrium == PLUMB_EQ_STABLE;
    const double w0 = m->omega_rad_s, xi = m->xi_per_s, dt = m->dt_s;
    const double w10 = plumb_model_w1(m);
    c->w0 = (float)w0;
    c->w10 = (float)w10;
    c->dt = (float)dt;
    const double d = exp(-xi * dt), th = w10 * dt;
    if (c->stable != 0u) {
        const double h = sin(0.5 * th);
        const double cm1 = -2.0 * h * h; /* cos(th) - 1 without cancellation */
        c->crm1 = (float)cm1;
        c->sr = (float)sin(th);
        c->am1 = (float)(d * cm1 + (d - 1.0));
        c->b0 = (float)(d * sin(th));
        c->c0 = (float)(-d * sin(th));
        /* the phase one sample before sample 0: each step advances it
         * before its output, by the rotation that step applies */
        c->C0 = (float)cos(w10 * (m->t0_s - dt));
        c->S0 = (float)sin(w10 * (m->t0_s - dt));
    } else {
        const double h = sinh(0.5 * th);
        const double cm1 = 2.0 * h * h; /* ch(th) - 1 */
        c->crm1 = (float)cm1;
        c->sr = (float)sinh(th);
        c->am1 = (float)(d * cm1 + (d - 1.0));
        c->b0 = (float)(d * sinh(th));
        c->c0 = (float)(d * sinh(th));
        c->C0 = (float)cosh(w10 * (m->t0_s - dt));
        c->S0 = (float)sinh(w10 * (m->t0_s - dt));
    }
    c->em1 = c->am1;
    /* P_ww A^2 T^2 <= (reopen_frac sigma_0)^2, T one period (units: state) */
    {
        const double T = (double)block_len(m) * dt;
        c->reopen_var = (float)(cfg->reopen_frac * cfg->reopen_frac * cfg->sigma0 * cfg->sigma0 / u2 /
                                (T * T));
        c->leak_var = 9.0f * c->reopen_var;
        const double f = cfg->reopen_frac > 1.0 ? cfg->reopen_frac : 1.0;
        c->settle_var = m->equilibrium == PLUMB_EQ_STABLE
                            ? c->reopen_var
                            : (float)(f * f * cfg->sigma0 * cfg->sigma0 / u2 / (T * T));
    }
    c->thr2 = (float)(cfg->step_threshold * cfg->step_threshold);
    c->thrB = c->thr2 * (float)block_len(m);
    c->detect = cfg->step_threshold > 0.0;
    c->nis_lim = (float)cfg->nis_limit;
    c->nis_window = cfg->nis_window;
    c->nis_a = (float)(1.0 / cfg->nis_window);
    c->block_len = block_len(m);
    c->sg = c->stable ? -1.0f : 1.0f;
    c->sg2 = 0.5f * c->sg;
    c->sg6 = c->sg * (1.0f / 6.0f);
    plumb_ekf_core_reset(c);
}

/* Back to the prior (P0, w0), the detector emptied; time runs on. */
static void soft_reset(plumb_ekf_core *c)
{
    (void)memset(c->P, 0, sizeof c->P);
    c->P[0] = c->p0[0];
    c->P[4] = c->p0[1];
    c->P[7] = c->p0[2];
    c->P[9] = 0.0f; /* w held for the warm-up: one period of the linear filter */
    c->warm = c->block_len;
    c->dw = 0.0f;
    c->nis = 1.0f;
    c->nis_over = 0;
    c->acquired = 0;
    c->since = 0;
    c->in_block = 0;
    c->nblocks = 0;
    c->cur_e = 0.0f;
    c->cur_y = 0.0f;
    c->pww_last = 0.0f;
    c->arm = 0;
    c->parked = 0;
    c->test_n = 0;
    c->loc_k = 0;
    c->stored = 0;
}

void plumb_ekf_core_diverge(plumb_ekf_core *c)
{
    c->divergences++;
    soft_reset(c);
}

void plumb_ekf_core_reset(plumb_ekf_core *c)
{
    soft_reset(c);
    c->C = c->C0;
    c->S = c->S0;
}

/* Blocks after the re-open before the detector arms. */
#define EKF_ARM_BLOCKS 4u

/*
 * The detector's work is spread over the samples after a block end so
 * that no sample pays for all of it (the worst case of the ISR): the block
 * end hands the block over, the next sample stores it (block_store),
 * then one window test per sample (1, 2, 4, 8, 16 blocks), and on an
 * alarm one candidate change point per sample, then the restart in two
 * units (its mean and alpha_r's variance, then alpha_r itself). At most 1 + 5 + 16 + 2 samples, fewer than a block (at least 32 samples), so
 * the stored blocks do not move meanwhile.
 */
/* The block ended (in_block reached B): the sums go to the ring in the
 * next unit of work (a block end itself costs nothing). */

static void block_store(plumb_ekf_core *c)
{
    const uint32_t nb = PLUMB_EKF_STEP_BLOCKS;
    if (c->arm != 0u) { /* the start-up is still settling: no test, no history */
        c->arm--;
        return;
    }
    const uint32_t nbk = c->nblocks;
    c->blk_e[nbk % nb] = c->done_e;
    c->blk_y[nbk % nb] = c->done_y;
    /* cumulative sums at block ends: a window's sum is one subtraction */
    const float prev = nbk ? c->cum_e[(nbk - 1u) % (2u * nb)] : 0.0f;
    c->cum_e[nbk % (2u * nb)] = prev + c->done_e;
    c->nblocks = nbk + 1u;
    c->test_n = 1;
    c->best_n = 0;
    c->best_s2 = 0.0f;
}

/* The detector's pending store, placing or the restart's first unit. */
void plumb_ekf_core_detector(plumb_ekf_core *c)
{
    const uint32_t nb = PLUMB_EKF_STEP_BLOCKS;
    if (c->stored != 0u) {
        c->stored = 0;
        block_store(c);
        return;
    }
    /* the change: the block boundary maximising sum_after^2 / n_after,
     * one candidate per sample; the restart in the unit after the last */
    if (c->loc_k <= c->best_n) { /* (EKF_LOC_APPLY is larger than any n) */
        const uint32_t k = c->loc_k, i = (c->nblocks - k) % nb;
        c->loc_sa += c->blk_e[i];
        c->loc_sy += c->blk_y[i];
        const float v = c->loc_sa * c->loc_sa;
        if (c->loc_v < 0.0f || v * (float)c->loc_best > c->loc_v * (float)k) {
            c->loc_v = v;
            c->loc_best = k;
            c->loc_y = c->loc_sy;
        }
        c->loc_k = k + 1u;
        return;
    }
    /* the mean since the change, this partial block included; the blocks
     * start again with the next sample; applied by the next unit (the work
     * of a restart split in two: ekf_detector) */
    const float inv_m = 1.0f / ((float)(c->loc_best * c->block_len + c->in_block));
    c->rs_mean = (c->loc_y + c->cur_y) * inv_m;
    /* alpha_r's variance now (its value follows with the next unit) */
    c->P[0] = c->L * inv_m;
    c->P[1] = 0.0f;
    c->P[2] = 0.0f;
    c->P[3] = 0.0f;
    c->nblocks = 0;
    c->in_block = 0;
    c->cur_e = 0.0f;
    c->cur_y = 0.0f;
    c->loc_k = EKF_LOC_APPLY;
}

void plumb_ekf_core_nis_diverged(plumb_ekf_core *c)
{
    c->divergences++;
    soft_reset(c);
}

int plumb_ekf_core_acquire(plumb_ekf_core *c, float amp2)
{
    /* w has converged when its uncertainty moves the prediction over a
     * period by less than reopen_frac sigma_0: forget the leak */
    bool settled = false;
    if (c->warm == 0u) {
        settled = c->P[9] * amp2 <= c->settle_var;
        /* or var(w) has stopped falling (large amplitudes: q_w holds it
         * above the first rule): within 3 % over a period. Unstable: the
         * amplitude grows e-fold per block and var(w) falls as 1/amp^2
         * for ever, so the product P_ww amp^2 (what the first rule bounds)
         * is what stops falling (ekf.h "Start-up") */
        if (++c->in_block >= c->block_len) {
            c->in_block = 0;
            const float m = c->stable != 0u ? c->P[9] : c->P[9] * amp2;
            if (c->pww_last > 0.0f && m >= 0.97f * c->pww_last) { settled = true; }
            c->pww_last = m;
        }
    }
    if (!settled) { return EKF_NONE; }
    /* re-open only when w has moved enough from w0 to have leaked: its
     * offset moves the prediction over a period by more than 3 reopen_frac
     * sigma_0 (else the leak is below the noise: keep the samples) */
    if (c->dw * c->dw * amp2 > c->leak_var) {
        c->P[0] = c->p0[0];
        c->P[1] = 0.0f;
        c->P[2] = 0.0f;
        c->P[3] = 0.0f;
    }
    c->acquired = 1;
    c->since = 0;
    c->nblocks = 0;
    c->in_block = 0;
    c->cur_e = 0.0f;
    c->cur_y = 0.0f;
    c->arm = EKF_ARM_BLOCKS;
    return EKF_REOPEN;
}


void plumb_ekf_core_health(const plumb_ekf_core *c, plumb_ekf_health *h)
{
    h->w = c->w0 + c->dw;
    h->sd_w = sqrtf(c->P[9] > 0.0f ? c->P[9] : 0.0f);
    h->nis = c->nis;
    h->steps = c->steps;
    h->divergences = c->divergences;
    h->since_restart = c->since;
    h->range_exits = c->range_exits;
    h->acquired = c->acquired;
    h->parked = c->parked;
}
