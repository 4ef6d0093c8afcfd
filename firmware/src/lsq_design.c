/* Least-squares coefficient design, double precision, configuration time. */
#include "plumb/lsq.h"

#include <math.h>
#include <stddef.h>

plumb_status plumb_lsq_config_validate(const plumb_lsq_config *cfg)
{
    if (cfg == NULL) return PLUMB_ERR_NULL;
    plumb_status st = plumb_model_validate(&cfg->model);
    if (st != PLUMB_OK) return st;
    if (cfg->window < 4u || cfg->window > PLUMB_MAX_WINDOW) return PLUMB_ERR_WINDOW;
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

/* M (3x3) with coefficient_j = M * basis(s_j). */
static plumb_status design_matrix(const plumb_lsq_config *cfg, double M[3][3],
                                  plumb_lsq_design_info *info)
{
    plumb_status st = plumb_lsq_config_validate(cfg);
    if (st != PLUMB_OK) return st;
    const plumb_model_config *m = &cfg->model;
    const double w1 = plumb_model_w1(m);
    const uint32_t k = cfg->window;

    double G[3][3] = {{0}};
    for (uint32_t j = 0; j < k; j++) {
        double b[3];
        basis(m, w1, centred_time(cfg, j), b);
        for (int r = 0; r < 3; r++)
            for (int c = r; c < 3; c++) G[r][c] += b[r] * b[c];
    }
    /* Cholesky G = L L^T. */
    double L[3][3] = {{0}};
    double pmin = INFINITY, pmax = 0.0;
    for (int i = 0; i < 3; i++) {
        for (int j = 0; j <= i; j++) {
            double sum = G[j][i];
            for (int q = 0; q < j; q++) sum -= L[i][q] * L[j][q];
            if (i == j) {
                if (!(sum > 0.0)) return PLUMB_ERR_SINGULAR;
                L[i][i] = sqrt(sum);
                if (sum < pmin) pmin = sum;
                if (sum > pmax) pmax = sum;
            } else {
                L[i][j] = sum / L[j][j];
            }
        }
    }
    const double rcond = pmin / pmax;
    if (!(rcond >= 1e-12)) return PLUMB_ERR_SINGULAR;
    /* Ginv = L^-T L^-1, via Linv (lower triangular). */
    double Li[3][3] = {{0}};
    for (int i = 0; i < 3; i++) {
        Li[i][i] = 1.0 / L[i][i];
        for (int j = 0; j < i; j++) {
            double sum = 0.0;
            for (int q = j; q < i; q++) sum -= L[i][q] * Li[q][j];
            Li[i][j] = sum / L[i][i];
        }
    }
    double Gi[3][3];
    for (int r = 0; r < 3; r++)
        for (int c = 0; c < 3; c++) {
            double sum = 0.0;
            for (int q = (r > c ? r : c); q < 3; q++) sum += Li[q][r] * Li[q][c];
            Gi[r][c] = sum;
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
    for (int r = 0; r < 3; r++) out[r] = M[r][0] * b[0] + M[r][1] * b[1] + M[r][2] * b[2];
}

/* Design into c64 (double) or c32 (float), whichever is not NULL. */
static plumb_status design(const plumb_lsq_config *cfg, plumb_lsq_design_info *info,
                           double *c64, float *c32)
{
    double M[3][3];
    plumb_status st = design_matrix(cfg, M, info);
    if (st != PLUMB_OK || (c64 == NULL && c32 == NULL)) return st;
    const double w1 = plumb_model_w1(&cfg->model);
    const uint32_t k = cfg->window;
    for (uint32_t j = 0; j < k; j++) {
        double c[3];
        coef_at(cfg, w1, M, j, c);
        for (uint32_t r = 0; r < 3u; r++) {
            if (c64 != NULL) c64[r * k + j] = c[r];
            else c32[r * k + j] = (float)c[r];
        }
    }
    return PLUMB_OK;
}

plumb_status plumb_lsq_design_f64(const plumb_lsq_config *cfg, double *coef,
                                  plumb_lsq_design_info *info)
{
    if (coef == NULL) return PLUMB_ERR_NULL;
    return design(cfg, info, coef, NULL);
}

plumb_status plumb_lsq_design_check(const plumb_lsq_config *cfg, plumb_lsq_design_info *info)
{
    return design(cfg, info, NULL, NULL);
}

plumb_status plumb_lsq_design_f32(const plumb_lsq_config *cfg, float *coef,
                                  plumb_lsq_design_info *info)
{
    if (coef == NULL) return PLUMB_ERR_NULL;
    return design(cfg, info, NULL, coef);
}

/* Largest exponent e <= 62 with max|c| 2^e <= max_abs and sum|c| 2^e <= sum_abs. */
static int q31_exponent(double maxabs, double sumabs, double max_abs, double sum_abs)
{
    int e = 62;
    while (e >= 0 && (ldexp(maxabs, e) > max_abs || ldexp(sumabs, e) > sum_abs)) e--;
    return e;
}

plumb_status plumb_lsq_design_q31(const plumb_lsq_config *cfg, int32_t max_abs, int32_t *coef,
                                  uint8_t shift[3], plumb_lsq_design_info *info)
{
    if (coef == NULL || shift == NULL) return PLUMB_ERR_NULL;
    double M[3][3];
    plumb_status st = design_matrix(cfg, M, info);
    if (st != PLUMB_OK) return st;
    if (max_abs < 1024) return PLUMB_ERR_FIXED;
    const double w1 = plumb_model_w1(&cfg->model);
    const uint32_t k = cfg->window;
    double maxabs[3] = {0}, sumabs[3] = {0};
    for (uint32_t j = 0; j < k; j++) {
        double c[3];
        coef_at(cfg, w1, M, j, c);
        for (int r = 0; r < 3; r++) {
            if (fabs(c[r]) > maxabs[r]) maxabs[r] = fabs(c[r]);
            sumabs[r] += fabs(c[r]);
        }
    }
    int e[3];
    for (int r = 0; r < 3; r++) {
        /* margin 2 per coefficient and K in the sum for the DC correction */
        e[r] = q31_exponent(maxabs[r], sumabs[r], (double)max_abs - 2.0,
                            ldexp(1.0, PLUMB_Q31_SUM_BITS) - (double)k);
        if (e[r] < PLUMB_Q_FRAC + 1) return PLUMB_ERR_FIXED;
    }
    int64_t sum[3] = {0};
    for (uint32_t j = 0; j < k; j++) {
        double c[3];
        coef_at(cfg, w1, M, j, c);
        for (int r = 0; r < 3; r++) {
            const int32_t m = (int32_t)floor(ldexp(c[r], e[r]) + 0.5);
            coef[(uint32_t)r * k + j] = m;
            sum[r] += m;
        }
    }
    /* DC gain exact: sum(l_r) = 1 and sum(l_u) = sum(l_v) = 0 in exact
     * arithmetic (the constant vector is H's first column). Move the
     * rounding residual onto the coefficients rounded furthest in its
     * direction, one unit each, so that a constant input gives exactly
     * itself in alpha_r and exactly 0 in (u, v). */
    for (int r = 0; r < 3; r++) {
        const int64_t want = r == 0 ? ((int64_t)1 << e[r]) : 0;
        int64_t d = sum[r] - want;
        while (d != 0) {
            const int dir = d > 0 ? 1 : -1;
            double best = -INFINITY;
            uint32_t bj = 0;
            for (uint32_t j = 0; j < k; j++) {
                double c[3];
                coef_at(cfg, w1, M, j, c);
                const double over = ((double)coef[(uint32_t)r * k + j] - ldexp(c[r], e[r])) * dir;
                if (over > best) { best = over; bj = j; }
            }
            coef[(uint32_t)r * k + bj] -= dir;
            d -= dir;
        }
        shift[r] = (uint8_t)e[r];
    }
    return PLUMB_OK;
}
