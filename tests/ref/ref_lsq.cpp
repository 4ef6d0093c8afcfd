// Least squares: float64 Eigen reference (pseudo-inverse through a complete
// orthogonal decomposition, i.e. QR, not normal equations) against the
// firmware's design (double) and its float32 per-sample estimator.
#include "ref_common.hpp"

extern "C" {
#include "plumb/lsq.h"
}

#include <vector>

namespace {

struct Case { uint32_t k; double dt, w, xi; plumb_equilibrium eq; };
const Case kCases[] = {
    {500, 1e-3, kTwoPi * 2.0, 0.0, PLUMB_EQ_STABLE},    // one period
    {333, 1e-3, kTwoPi * 2.0, 0.0, PLUMB_EQ_STABLE},    // 2/3 of a period
    {1000, 1e-3, kTwoPi * 1.0, 0.0, PLUMB_EQ_STABLE},
    {256, 1e-3, kTwoPi * 5.0, 0.8, PLUMB_EQ_STABLE},    // damped
    {200, 1e-3, kTwoPi * 2.0, 0.0, PLUMB_EQ_UNSTABLE},
    {200, 1e-3, kTwoPi * 2.0, 1.0, PLUMB_EQ_UNSTABLE},
};

plumb_lsq_config cfg_of(const Case &c) {
    plumb_lsq_config l{};
    l.model = {c.dt, c.w, c.xi, c.eq, 0.0};
    l.window = c.k;
    return l;
}

// H over window-local times tau_j = (j - (K-1)) dt (j = 0 oldest).
Eigen::MatrixXd design(const Case &c) {
    const bool st = c.eq == PLUMB_EQ_STABLE;
    const double w1 = st ? std::sqrt(c.w * c.w - c.xi * c.xi) : std::sqrt(c.w * c.w + c.xi * c.xi);
    Eigen::MatrixXd h(c.k, 3);
    for (uint32_t j = 0; j < c.k; j++) {
        const double tau = (static_cast<double>(j) - (c.k - 1.0)) * c.dt, d = std::exp(-c.xi * tau);
        h(j, 0) = 1.0;
        h(j, 1) = d * (st ? std::cos(w1 * tau) : std::cosh(w1 * tau));
        h(j, 2) = d * (st ? std::sin(w1 * tau) : std::sinh(w1 * tau));
    }
    return h;
}

Eigen::MatrixXd pinv(const Eigen::MatrixXd &h) {
    return Eigen::CompleteOrthogonalDecomposition<Eigen::MatrixXd>(h).pseudoInverse();
}

void design_matches_qr_pseudo_inverse(void **) {
    for (const Case &c : kCases) {
        const Eigen::MatrixXd L = pinv(design(c));
        std::vector<double> coef(3 * c.k);
        const plumb_lsq_config l = cfg_of(c);
        plumb_lsq_design_info info;
        assert_int_equal(plumb_lsq_design_f64(&l, coef.data(), &info), PLUMB_OK);
        const double scale = L.cwiseAbs().maxCoeff();
        // Both double; the firmware's normal equations square cond(H), which
        // is below 1e3 for these windows: error <= cond^2 * 1e-16 * scale.
        for (int r = 0; r < 3; r++)
            for (uint32_t j = 0; j < c.k; j++)
                REF_NEAR(coef[r * c.k + j], L(r, j), 1e-9 * scale);
        const Eigen::MatrixXd h = design(c);
        REF_NEAR(info.crb_factor, (h.transpose() * h).inverse()(0, 0), 1e-9 * info.crb_factor);
    }
}

// The float32 estimator against float64 dot products with the reference
// coefficients, on the same (float) samples. Stated bound per output m:
//   |y32 - y64| <= (gamma_{ceil(K/8)+3} + u) * sum_j |l_mj| |a_j|
// (u: rounding of each coefficient to float; gamma_n = n u / (1 - n u):
// eight partial sums of K/8 products, then three levels of pairwise adds),
// and for alpha_c, alpha_s the reference rotation by w1 t_n adds
//   (|u| + |v|) * (4 u + pi 2^-23) * ch(w1 t)^[unstable]
// (float rotation products, float32 angle of the phase accumulator).
void f32_step_within_stated_bound(void **) {
    for (const Case &c : kCases) {
        const Eigen::MatrixXd L = pinv(design(c));
        static plumb_lsq_f32 s;
        const plumb_lsq_config l = cfg_of(c);
        assert_int_equal(plumb_lsq_f32_init(&s, &l), PLUMB_OK);
        const bool st = c.eq == PLUMB_EQ_STABLE;
        const double w1 = plumb_model_w1(&l.model);
        Rng rng{12345};
        const int n = st ? 4 * static_cast<int>(c.k) : static_cast<int>(c.k) + 50;
        std::vector<float> x(n);
        double worst = 0.0;
        for (int i = 0; i < n; i++) {
            const double t = i * c.dt;
            const double osc = st ? 1e-3 * std::sin(w1 * t + 0.3) : 1e-7 * std::cosh(w1 * t);
            x[i] = static_cast<float>(2e-3 + osc + 1e-5 * rng.gauss());
            plumb_estimate e;
            plumb_lsq_f32_step(&s, x[i], &e);
            if (i + 1 < static_cast<int>(c.k)) continue;
            const uint32_t k = c.k;
            double y[3] = {0, 0, 0}, mag[3] = {0, 0, 0};
            for (uint32_t j = 0; j < k; j++) {
                const double a = x[i + 1 - k + j];
                for (int r = 0; r < 3; r++) {
                    y[r] += L(r, j) * a;
                    mag[r] += std::fabs(L(r, j) * a);
                }
            }
            const double nk = std::ceil(k / 8.0) + 3.0, gamma = nk * kU / (1.0 - nk * kU);
            double ac, as;
            ref_to_abs(st, w1 * t, y[1], y[2], ac, as);
            const double grow = st ? 1.0 : std::cosh(w1 * t);
            const double dot_err = (gamma + kU) * (mag[1] + mag[2]) * grow;
            const double rot_err = (std::fabs(y[1]) + std::fabs(y[2])) * (4 * kU + 3.14159 * 2 * kU) * grow;
            REF_NEAR(e.alpha_r, y[0], (gamma + kU) * mag[0]);
            REF_NEAR(e.alpha_c, ac, dot_err + rot_err);
            REF_NEAR(e.alpha_s, as, dot_err + rot_err);
            worst = std::fmax(worst, std::fabs(e.alpha_r - y[0]) / ((gamma + kU) * mag[0]));
        }
        print_message("K %u %s xi %.1f: worst alpha_r error / stated bound = %.3f\n", c.k,
                      st ? "stable" : "unstable", c.xi, worst);
    }
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(design_matches_qr_pseudo_inverse),
        cmocka_unit_test(f32_step_within_stated_bound),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
