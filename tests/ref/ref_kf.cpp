// Kalman filter: float64 Eigen reference (transition matrix by the matrix
// exponential of A dt, covariance by the explicit Joseph product) against
// the firmware's closed-form Phi and its float32 filter.
#include "ref_common.hpp"

extern "C" {
#include "plumb/kf.h"
}

namespace {

struct Model { plumb_kf_form form; plumb_equilibrium eq; double xi; };
const Model kModels[] = {
    {PLUMB_KF_FORM_QUADRATURE, PLUMB_EQ_STABLE, 0.0}, {PLUMB_KF_FORM_ODE, PLUMB_EQ_STABLE, 0.0},
    {PLUMB_KF_FORM_QUADRATURE, PLUMB_EQ_STABLE, 0.5}, {PLUMB_KF_FORM_ODE, PLUMB_EQ_STABLE, 0.5},
    {PLUMB_KF_FORM_QUADRATURE, PLUMB_EQ_UNSTABLE, 0.0}, {PLUMB_KF_FORM_ODE, PLUMB_EQ_UNSTABLE, 0.0},
    {PLUMB_KF_FORM_QUADRATURE, PLUMB_EQ_UNSTABLE, 1.0}, {PLUMB_KF_FORM_ODE, PLUMB_EQ_UNSTABLE, 1.0},
};

plumb_kf_config cfg_of(const Model &m, uint32_t memory) {
    plumb_model_config mc{1e-3, kTwoPi * 2.0, m.xi, m.eq, 0.0};
    plumb_kf_config c;
    plumb_kf_config_default(&c, &mc, m.form, 1e-5, memory);
    return c;
}

// Continuous A of ALGORITHMS.md section 2 (with damping).
Eigen::Matrix3d a_matrix(const plumb_kf_config &c) {
    const double w = c.model.omega_rad_s, xi = c.model.xi_per_s;
    const bool st = c.model.equilibrium == PLUMB_EQ_STABLE;
    const double w1 = plumb_model_w1(&c.model);
    Eigen::Matrix3d a = Eigen::Matrix3d::Zero();
    if (c.form == PLUMB_KF_FORM_ODE) {
        a(1, 2) = 1.0;
        a(2, 1) = st ? -w * w : w * w;
        a(2, 2) = -2.0 * xi;
    } else {
        a(1, 1) = -xi; a(1, 2) = w1;
        a(2, 1) = st ? -w1 : w1; a(2, 2) = -xi;
    }
    return a;
}

void phi_equals_matrix_exponential(void **) {
    for (const Model &m : kModels) {
        const plumb_kf_config c = cfg_of(m, 0);
        const Eigen::Matrix3d phi = (a_matrix(c) * c.model.dt_s).exp();
        double p[4];
        plumb_kf_phi2(&c, p);
        REF_NEAR(phi(0, 0), 1.0, 1e-15); // the first element is 1, not 0
        for (int i = 0; i < 2; i++)
            for (int j = 0; j < 2; j++)
                REF_NEAR(p[2 * i + j], phi(1 + i, 1 + j), 1e-12 * (1.0 + std::fabs(phi(1 + i, 1 + j))));
        REF_NEAR(phi(0, 1), 0.0, 0.0);
        REF_NEAR(phi(1, 0), 0.0, 0.0);
    }
}

struct RefKf {
    Eigen::Matrix3d phi, q, p;
    Eigen::Vector3d x;
    double l, s = 0.0, s_terms = 0.0, nu = 0.0;
    Eigen::Vector3d k = Eigen::Vector3d::Zero();
    explicit RefKf(const plumb_kf_config &c) {
        phi = (a_matrix(c) * c.model.dt_s).exp();
        q = Eigen::Vector3d(c.q[0], c.q[1], c.q[2]).asDiagonal();
        p = Eigen::Vector3d(c.p0[0], c.p0[1], c.p0[2]).asDiagonal();
        x = Eigen::Vector3d(c.x0[0], c.x0[1], c.x0[2]);
        l = c.sigma0 * c.sigma0;
    }
    void step(double z) {
        const Eigen::RowVector3d h(1.0, 1.0, 0.0);
        x = phi * x;
        p = phi * p * phi.transpose() + q;
        s = (h * p * h.transpose())(0, 0) + l;
        s_terms = std::fabs(p(0, 0)) + 2 * std::fabs(p(0, 1)) + std::fabs(p(1, 1));
        k = p * h.transpose() / s;
        nu = z - (h * x)(0, 0);
        x += k * nu;
        const Eigen::Matrix3d ikh = Eigen::Matrix3d::Identity() - k * h;
        p = ikh * p * ikh.transpose() + k * l * k.transpose();
    }
};

// Tolerance: the float32 filter's numerical error must stay below 0.1 of
// its own statistical uncertainty (sqrt of the float64 reference's P
// diagonal), plus two first-order rounding terms, accumulated without decay
// (an upper estimate):
//  - gain: S = P00 + 2 P01 + P11 + L cancels large terms while P is still
//    near P0, so K has a relative error up to 8 u (|P00| + 2|P01| + |P11|)/S,
//    and the state moves by that times |K nu| per step;
//  - rotation: x2, x3 are rotated by a float32 Phi each step, an error up to
//    4 u (|x2| + |x3|) per step that a small gain (Q = 0) never corrects.
// The measured worst ratios are printed; the benchmark reports alpha_r's.
void f32_filter_within_a_tenth_of_its_uncertainty(void **) {
    for (const Model &m : kModels) {
        for (uint32_t memory : {0u, 500u}) {
            const plumb_kf_config c = cfg_of(m, memory);
            static plumb_kf_f32 f;
            assert_int_equal(plumb_kf_f32_init(&f, &c), PLUMB_OK);
            RefKf r(c);
            const bool st = m.eq == PLUMB_EQ_STABLE;
            const double w1 = plumb_model_w1(&c.model);
            const int n = st ? 20000 : 1200;
            Rng rng{99};
            double worst[3] = {0, 0, 0}, e_gain[3] = {0, 0, 0}, e_rot = 0.0;
            for (int i = 0; i < n; i++) {
                const double t = i * 1e-3, d = std::exp(-m.xi * t);
                const double osc = st ? 1e-3 * d * std::sin(w1 * t + 0.4)
                                      : 1e-8 * d * std::cosh(w1 * t + 0.2);
                const float z = static_cast<float>(2e-3 + osc + 1e-5 * rng.gauss());
                plumb_estimate e;
                plumb_kf_f32_step(&f, z, &e);
                r.step(static_cast<double>(z));
                const double got[3] = {static_cast<double>(f.xr_hi) + f.xr_lo, f.x2, f.x3};
                e_rot += 4 * kU * (std::fabs(r.x(1)) + std::fabs(r.x(2)));
                for (int s = 0; s < 3; s++) {
                    e_gain[s] += 8 * kU * r.s_terms / r.s * std::fabs(r.k(s) * r.nu);
                    const double tol = 0.1 * std::sqrt(r.p(s, s)) + e_gain[s] + (s > 0 ? e_rot : 0.0);
                    if (!(std::fabs(got[s] - r.x(s)) <= tol))
                        print_error("form %d %s xi %.1f memory %u: sample %d state %d\n", m.form,
                                    st ? "stable" : "unstable", m.xi, memory, i, s);
                    REF_NEAR(got[s], r.x(s), tol);
                    worst[s] = std::fmax(worst[s], std::fabs(got[s] - r.x(s)) / std::sqrt(r.p(s, s)));
                }
                // S = P00 + 2 P01 + P11 + L cancels: float32 error ~ u * the terms'
                // magnitude, amplified by the covariance's own error (0.1 S).
                REF_NEAR(e.innov_var, r.s, 0.1 * r.s + 10 * kU * r.s_terms);
            }
            print_message("form %d %s xi %.1f memory %u: worst |x32 - x64| / sqrt(P) = %.2e %.2e %.2e\n",
                          m.form, st ? "stable" : "unstable", m.xi, memory, worst[0], worst[1], worst[2]);
        }
    }
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(phi_equals_matrix_exponential),
        cmocka_unit_test(f32_filter_within_a_tenth_of_its_uncertainty),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
