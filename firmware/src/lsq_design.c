/* Least-squares coefficient design, double precision, configuration time. */
#include "plumb/lsq.h"

#include <math.h>
#include <stddef.h>

plumb_status plumb_lsq_config_validate(const plumb_lsq_config *cfg)
{
    if (cfg == NULL) { return PLUMB_ERR_NULL; }
    plumb_status st = plumb_model_validate(&cfg->model);
    if (st != PLUMB_OK) { return st; }
    if (cfg->window < 4u || cfg->window > PLUMB_MAX_WINDOW) { return PLUMB_ERR_WINDOW; }
    return PLUMB_OK;
}

/* Basis at centred time s: 1, e^{-xi s} cos|ch (w1 s), e^{-xi s} sin|sh. */
static void basis(const plumb_model_config *m, double w1, double s, double b[3])
{
    const double d = exp(-m->xi_per_s * s);
    b[0] = 1.0;
    if (m->equilibrium == PLUMB_EQ_STABLE) {
        b[1] = d * cos(w1 * s);
        b[2] = d * sin(w1 * s);
    } else {
        b[1] = d * cosh(w1 * s);
        b[2] = d * sinh(w1 * s);
    }
}

static double centred_time(const plumb_lsq_config *cfg, uint32_t j)
{
    return ((double)j - 0.5 * (double)(cfg->window - 1u)) * cfg->model.dt_s;
}

/* From the Gram matrix G (upper triangle) to M (3x3) with
 * coefficient_j = M * basis(s_j). */
static plumb_status solve(const plumb_lsq_config *cfg, double w1, const double G[3][3],
                          double M[3][3], plumb_lsq_design_info *info)
{
    const plumb_model_config *m = &cfg->model;
    const uint32_t k = cfg->window;
    /* Cholesky G = L L^T. */
    double L[3][3] = {0};
    double pmin = HUGE_VAL, pmax = 0.0;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j <= i; j++) {
            double sum = G[j][i];
            for (int q = 0; q < j; q++) { sum -= L[i][q] * L[j][q]; }
            if (i == j) {
                if (!(sum > 0.0)) { return PLUMB_ERR_SINGULAR; }
                L[i][i] = sqrt(sum);
                if (sum < pmin) { pmin = sum; }
                if (sum > pmax) { pmax = sum; }
            } else {
                L[i][j] = sum / L[j][j];
            }
        }
    }
    const double rcond = pmin / pmax;
    if (!(rcond >= 1e-12)) { return PLUMB_ERR_SINGULAR; }
    /* Ginv = L^-T L^-1, via Linv (lower triangular). */
    double Li[3][3] = {0};
    for (int i = 0; i < 3; i++) {
        Li[i][i] = 1.0 / L[i][i];
        for (int j = 0; j < i; j++) {
            double sum = 0.0;
            for (int q = j; q < i; q++) { sum -= L[i][q] * Li[q][j]; }
            Li[i][j] = sum / L[i][i];
        }
    }
    double Gi[3][3];
    for (int r = 0; r < 3; r++) {
        for (int c = 0; c < 3; c++) {
            double sum = 0.0;
            for (int q = (r > c ? r : c); q < 3; q++) { sum += Li[q][r] * Li[q][c]; }
            Gi[r][c] = sum;
        }
    }
    /* Map centred-frame amplitudes to the newest sample's (u, v). */
    const double S = centred_time(cfg, k - 1u);
    const double d = exp(-m->xi_per_s * S);
    double T[2][2];
    if (m->equilibrium == PLUMB_EQ_STABLE) {
        const double c = cos(w1 * S), s = sin(w1 * S);
        T[0][0] = d * c;  T[0][1] = d * s;
        T[1][0] = -d * s; T[1][1] = d * c;
    } else {
        const double c = cosh(w1 * S), s = sinh(w1 * S);
        T[0][0] = d * c; T[0][1] = d * s;
        T[1][0] = d * s; T[1][1] = d * c;
    }
    for (int c = 0; c < 3; c++) {
        M[0][c] = Gi[0][c];
        M[1][c] = T[0][0] * Gi[1][c] + T[0][1] * Gi[2][c];
        M[2][c] = T[1][0] * Gi[1][c] + T[1][1] * Gi[2][c];
    }
    if (info != NULL) {
        info->crb_factor = Gi[0][0];
        info->rcond = rcond;
    }
    return PLUMB_OK;
}

/* Coefficients of sample j for the three outputs. */
static void coef_at(const plumb_lsq_config *cfg, double w1, const double M[3][3],
                    uint32_t j, double out[3])
{
    double b[3];
    basis(&cfg->model, w1, centred_time(cfg, j), b);
    for (int r = 0; r < 3; r++) { out[r] = M[r][0] * b[0] + M[r][1] * b[1] + M[r][2] * b[2]; }
}

/* Largest exponent e <= 62 with max|c| 2^e <= max_abs and sum|c| 2^e <= sum_abs. */
static int q31_exponent(double maxabs, double sumabs, double max_abs, double sum_abs)
{
    int e = 62;
    while (e >= 0 && (ldexp(maxabs, e) > max_abs || ldexp(sumabs, e) > sum_abs)) { e--; }
    return e;
}

/* ---- the designer ------------------------------------------------------ */

enum {
    PH_START,   /* validate */
    PH_GRAM,    /* j: G += b b^T */
    PH_SOLVE,   /* Cholesky, M, info */
    PH_COEF,    /* j: float / double coefficients */
    PH_STATS,   /* j: max|c|, sum|c| per row (fixed point) */
    PH_ROUND,   /* j: rounded coefficients and their sums */
    PH_DC_PREP, /* j: the exact scaled coefficients of the current row */
    PH_DC_FIX,  /* one unit of the row's DC residual per scan */
    PH_DONE
};

void plumb_lsq_designer_begin(plumb_lsq_designer *d, const plumb_lsq_config *cfg,
                              plumb_lsq_out out, void *coef, uint8_t *shift, int32_t max_abs,
                              plumb_lsq_design_info *info, double *scratch)
{
    d->cfg = cfg != NULL ? *cfg : (plumb_lsq_config){0};
    d->out = out;
    d->c64 = out == PLUMB_LSQ_OUT_F64 ? (double *)coef : NULL;
    d->c32 = out == PLUMB_LSQ_OUT_F32 ? (float *)coef : NULL;
    d->cq = out == PLUMB_LSQ_OUT_Q31 ? (int32_t *)coef : NULL;
    d->shift = shift;
    d->info = info;
    d->scratch = scratch;
    d->max_abs = max_abs;
    d->phase = PH_START;
    d->row = 0;
    d->j = 0;
    d->status = cfg == NULL ? PLUMB_ERR_NULL : PLUMB_OK;
}

static int finish(plumb_lsq_designer *d, plumb_status st)
{
    d->status = st;
    d->phase = PH_DONE;
    return (int)st;
}

/* The scaled exact coefficient of row r at sample j. */
static double scaled(const plumb_lsq_designer *d, uint32_t r, uint32_t j)
{
    double c[3];
    coef_at(&d->cfg, d->w1, d->M, j, c);
    return ldexp(c[r], d->e[r]);
}

/* Next row whose DC gain is off (PH_DC_PREP), or the end. */
static void next_dc_row(plumb_lsq_designer *d)
{
    while (d->row < 3u) {
        const uint32_t r = d->row;
        const int64_t want = r == 0 ? ((int64_t)1 << d->e[r]) : 0;
        d->d = d->sum[r] - want;
        if (d->d != 0) {
            d->phase = d->scratch != NULL ? PH_DC_PREP : PH_DC_FIX;
            d->j = 0;
            return;
        }
        d->row++;
    }
    for (uint32_t r = 0; r < 3u; r++) { d->shift[r] = (uint8_t)d->e[r]; }
    d->phase = PH_DONE;
    d->status = PLUMB_OK;
}

int plumb_lsq_designer_step(plumb_lsq_designer *d, uint32_t budget)
{
    const uint32_t quota = budget == 0u ? 1u : budget;
    const uint32_t k = d->cfg.window;
    uint32_t used = 0;
    while (used < quota) {
        switch (d->phase) {
        case PH_START: {
            if (d->status != PLUMB_OK) { return finish(d, d->status); }
            const plumb_status st = plumb_lsq_config_validate(&d->cfg);
            if (st != PLUMB_OK) { return finish(d, st); }
            if (d->out != PLUMB_LSQ_OUT_CHECK && d->c64 == NULL && d->c32 == NULL && d->cq == NULL) {
                return finish(d, PLUMB_ERR_NULL);
            }
            if (d->out == PLUMB_LSQ_OUT_Q31 && d->shift == NULL) { return finish(d, PLUMB_ERR_NULL); }
            d->w1 = plumb_model_w1(&d->cfg.model);
            for (int r = 0; r < 3; r++) {
                for (int c = 0; c < 3; c++) { d->G[r][c] = 0.0; }
            }
            d->phase = PH_GRAM;
            d->j = 0;
            break;
        }
        case PH_GRAM: {
            double b[3];
            basis(&d->cfg.model, d->w1, centred_time(&d->cfg, d->j), b);
            for (int r = 0; r < 3; r++) {
                for (int c = r; c < 3; c++) { d->G[r][c] += b[r] * b[c]; }
            }
            used++;
            if (++d->j == k) { d->phase = PH_SOLVE; }
            break;
        }
        case PH_SOLVE: {
            const plumb_status st = solve(&d->cfg, d->w1, d->G, d->M, d->info);
            if (st != PLUMB_OK) { return finish(d, st); }
            d->j = 0;
            if (d->out == PLUMB_LSQ_OUT_CHECK) { return finish(d, PLUMB_OK); }
            if (d->out == PLUMB_LSQ_OUT_Q31) {
                if (d->max_abs < 1024) { return finish(d, PLUMB_ERR_FIXED); }
                for (int r = 0; r < 3; r++) { d->maxabs[r] = 0.0; d->sumabs[r] = 0.0; }
                d->phase = PH_STATS;
            } else {
                d->phase = PH_COEF;
            }
            break;
        }
        case PH_COEF: {
            double c[3];
            coef_at(&d->cfg, d->w1, d->M, d->j, c);
            for (uint32_t r = 0; r < 3u; r++) {
                if (d->c64 != NULL) { d->c64[r * k + d->j] = c[r]; }
                else { d->c32[r * k + d->j] = (float)c[r]; }
            }
            used++;
            if (++d->j == k) { return finish(d, PLUMB_OK); }
            break;
        }
        case PH_STATS: {
            double c[3];
            coef_at(&d->cfg, d->w1, d->M, d->j, c);
            for (int r = 0; r < 3; r++) {
                if (fabs(c[r]) > d->maxabs[r]) { d->maxabs[r] = fabs(c[r]); }
                d->sumabs[r] += fabs(c[r]);
            }
            used++;
            if (++d->j < k) { break; }
            for (int r = 0; r < 3; r++) {
                /* margin 2 per coefficient and K in the sum for the DC correction */
                d->e[r] = q31_exponent(d->maxabs[r], d->sumabs[r], (double)d->max_abs - 2.0,
                                       ldexp(1.0, PLUMB_Q31_SUM_BITS) - (double)k);
                if (d->e[r] < (int)PLUMB_Q_FRAC + 1) { return finish(d, PLUMB_ERR_FIXED); }
                d->sum[r] = 0;
            }
            d->j = 0;
            d->phase = PH_ROUND;
            break;
        }
        case PH_ROUND: {
            double c[3];
            coef_at(&d->cfg, d->w1, d->M, d->j, c);
            for (int r = 0; r < 3; r++) {
                const int32_t m = (int32_t)floor(ldexp(c[r], d->e[r]) + 0.5);
                d->cq[(uint32_t)r * k + d->j] = m;
                d->sum[r] += m;
            }
            used++;
            if (++d->j < k) { break; }
            /* DC gain exact: sum(l_r) = 1 and sum(l_u) = sum(l_v) = 0 in
             * exact arithmetic (the constant vector is H's first column).
             * Move the rounding residual onto the coefficients rounded
             * furthest in its direction, one unit each, so that a constant
             * input gives exactly itself in alpha_r and exactly 0 in (u, v). */
            d->row = 0;
            next_dc_row(d);
            if (d->phase == PH_DONE) { return (int)PLUMB_OK; }
            break;
        }
        case PH_DC_PREP:
            d->scratch[d->j] = scaled(d, d->row, d->j);
            used++;
            if (++d->j == k) { d->phase = PH_DC_FIX; }
            break;
        case PH_DC_FIX: {
            const uint32_t r = d->row;
            int dir = -1;
            if (d->d > 0) { dir = 1; }
            double best = -HUGE_VAL;
            uint32_t bj = 0;
            int32_t *row = &d->cq[(size_t)r * k];
            for (uint32_t j = 0; j < k; j++) {
                const double t = d->scratch != NULL ? d->scratch[j] : scaled(d, r, j);
                const double over = ((double)row[j] - t) * (double)dir;
                if (over > best) {
                    best = over;
                    bj = j;
                }
            }
            row[bj] -= dir;
            d->sum[r] -= dir;
            d->d -= dir;
            used += d->scratch != NULL ? (k + 31u) / 32u : k;
            if (d->d == 0) {
                d->row++;
                next_dc_row(d);
                if (d->phase == PH_DONE) { return (int)PLUMB_OK; }
            }
            break;
        }
        default: return (int)d->status;
        }
    }
    return PLUMB_PENDING;
}

plumb_status plumb_lsq_designer_run(plumb_lsq_designer *d)
{
    int rc;
    do {
        rc = plumb_lsq_designer_step(d, UINT32_MAX);
    } while (rc == PLUMB_PENDING);
    return (plumb_status)rc;
}

plumb_status plumb_lsq_design_f64(const plumb_lsq_config *cfg, double *coef,
                                  plumb_lsq_design_info *info)
{
    if (coef == NULL) { return PLUMB_ERR_NULL; }
    plumb_lsq_designer d;
    plumb_lsq_designer_begin(&d, cfg, PLUMB_LSQ_OUT_F64, coef, NULL, 0, info, NULL);
    return plumb_lsq_designer_run(&d);
}

plumb_status plumb_lsq_design_check(const plumb_lsq_config *cfg, plumb_lsq_design_info *info)
{
    plumb_lsq_designer d;
    plumb_lsq_designer_begin(&d, cfg, PLUMB_LSQ_OUT_CHECK, NULL, NULL, 0, info, NULL);
    return plumb_lsq_designer_run(&d);
}

plumb_status plumb_lsq_design_f32(const plumb_lsq_config *cfg, float *coef,
                                  plumb_lsq_design_info *info)
{
    if (coef == NULL) { return PLUMB_ERR_NULL; }
    plumb_lsq_designer d;
    plumb_lsq_designer_begin(&d, cfg, PLUMB_LSQ_OUT_F32, coef, NULL, 0, info, NULL);
    return plumb_lsq_designer_run(&d);
}

plumb_status plumb_lsq_design_q31(const plumb_lsq_config *cfg, int32_t max_abs, int32_t *coef,
                                  uint8_t shift[3], plumb_lsq_design_info *info)
{
    if (coef == NULL || shift == NULL) { return PLUMB_ERR_NULL; }
    plumb_lsq_designer d;
    plumb_lsq_designer_begin(&d, cfg, PLUMB_LSQ_OUT_Q31, coef, shift, max_abs, info, NULL);
    return plumb_lsq_designer_run(&d);
}
