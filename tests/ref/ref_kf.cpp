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

// kf-q31 near full scale (stable: 4e6 codes + 1e6 oscillation; unstable:
// growing to 8e6 codes), held to the float32
// filter's tolerance (plus the gain's Q30 floor). Printed beside the float32 filter's worst ratio
// on the same codes.
void q31_filter_within_a_tenth_of_its_uncertainty(void **) {
    for (const Model &m : kModels) {
        for (uint32_t memory : {0u, 500u}) {
            // stable: 2 mrad = 4e6 codes (peak 5e6); unstable: the run ends near 8e6 codes
            const double lsb = m.eq == PLUMB_EQ_STABLE ? 5e-10 : 2.9e-9;
            const plumb_kf_config c = cfg_of(m, memory);
            static plumb_kf_q31 f;
            static plumb_kf_f32 f32;
            assert_int_equal(plumb_kf_q31_init(&f, &c, lsb), PLUMB_OK);
            assert_int_equal(plumb_kf_f32_init(&f32, &c), PLUMB_OK);
            RefKf r(c);
            const bool st = m.eq == PLUMB_EQ_STABLE;
            const double w1 = plumb_model_w1(&c.model);
            const double x3u = c.form == PLUMB_KF_FORM_ODE ? w1 : 1.0;
            const int n = st ? 20000 : 1200;
            Rng rng{99};
            double worst[3] = {0, 0, 0}, worst32 = 0.0, e_gain[3] = {0, 0, 0}, e_rot = 0.0;
            for (int i = 0; i < n; i++) {
                const double t = i * 1e-3, d = std::exp(-m.xi * t);
                const double osc = st ? 5e-4 * d * std::sin(w1 * t + 0.4)
                                      : 1e-8 * d * std::cosh(w1 * t + 0.2);
                const double zr = 2e-3 + osc + 1e-5 * rng.gauss();
                const int32_t code = static_cast<int32_t>(std::floor(zr / lsb + 0.5));
                plumb_estimate_q31 e;
                plumb_kf_q31_step(&f, code, &e);
                assert_false(e.flags & PLUMB_EST_SATURATED);
                plumb_estimate e32;
                plumb_kf_f32_step(&f32, static_cast<float>(code) * static_cast<float>(lsb), &e32);
                r.step(code * lsb);
                const double got[3] = {std::ldexp(static_cast<double>(f.x[0]), -32) * lsb,
                                       std::ldexp(static_cast<double>(f.x[1]), -32) * lsb,
                                       std::ldexp(static_cast<double>(f.x[2]), -32) * lsb * x3u};
                // The float32 filter's tolerance: the covariance is the same
                // float32 code, and its rounding (fed back through the gains)
                // dominates; the Q30 rotation (2^-31) and the state rounding
                // (2^-32 codes) are far below the 4 u term.
                e_rot += 4 * kU * (std::fabs(r.x(1)) + std::fabs(r.x(2)) / x3u) * x3u;
                for (int s = 0; s < 3; s++) {
                    e_gain[s] += 8 * kU * r.s_terms / r.s * std::fabs(r.k(s) * r.nu) +
                                 0x1p-30 * std::fabs(r.nu) * (s == 2 ? x3u : 1.0);
                    const double tol = 0.1 * std::sqrt(r.p(s, s)) + e_gain[s] + (s > 0 ? e_rot : 0.0);
                    if (!(std::fabs(got[s] - r.x(s)) <= tol))
                        print_error("form %d %s xi %.1f memory %u: sample %d state %d (f32 %g)\n", m.form,
                                    st ? "stable" : "unstable", m.xi, memory, i, s,
                                    (s == 0 ? f32.xr_hi : s == 1 ? f32.x2 : f32.x3) - r.x(s));
                    REF_NEAR(got[s], r.x(s), tol);
                    worst[s] = std::fmax(worst[s], std::fabs(got[s] - r.x(s)) / std::sqrt(r.p(s, s)));
                }
                worst32 = std::fmax(worst32, std::fabs(static_cast<double>(f32.xr_hi) + f32.xr_lo - r.x(0)) /
                                                 std::sqrt(r.p(0, 0)));
                REF_NEAR(e.alpha_r / 256.0 * lsb, r.x(0), std::sqrt(r.p(0, 0)) * 0.1 + e_gain[0] + lsb / 256);
            }
            print_message("q31 form %d %s xi %.1f memory %u: worst |xq - x64| / sqrt(P) = %.2e %.2e %.2e"
                          " (float32 alpha_r: %.2e)\n",
                          m.form, st ? "stable" : "unstable", m.xi, memory, worst[0], worst[1], worst[2],
                          worst32);
        }
    }
}


// A wrong model (regression, issue 10): the element's w 2 % and 5 % above
// the nominal the filter is given, the field's default memory (16 periods),
// the start-up prior P0 = 1e4 sigma_0^2. The gains then multiply large
// innovations, so their float32 rounding shows: with the covariance as P
// (Joseph form) kf-q31 drifted 0.45 and kf 0.09-0.19 of its uncertainty
// from this float64 twin (RMS from the 2.5 s on); with the U-D factors both
// stay within 0.1, kf-q31 within 0.03.
void wrong_model_within_a_tenth_of_its_twin(void **) {
    for (double off : {0.02, 0.05}) {
        const Model m{PLUMB_KF_FORM_QUADRATURE, PLUMB_EQ_STABLE, 0.0};
        const plumb_kf_config c = cfg_of(m, 16u * 500u);
        const double lsb = 1e-8;
        static plumb_kf_q31 fq;
        static plumb_kf_f32 ff;
        assert_int_equal(plumb_kf_q31_init(&fq, &c, lsb), PLUMB_OK);
        assert_int_equal(plumb_kf_f32_init(&ff, &c), PLUMB_OK);
        RefKf rq(c), rf(c);
        const double w = c.model.omega_rad_s * (1.0 + off);
        Rng rng{2024};
        double sq = 0.0, sf = 0.0;
        int n = 0;
        for (int i = 0; i < 20000; i++) {
            const double t = i * 1e-3;
            const double zr = 1e-3 + 1e-3 * std::sin(w * t + 0.7) + 1e-5 * rng.gauss();
            const int32_t code = static_cast<int32_t>(std::floor(zr / lsb + 0.5));
            const float z = static_cast<float>(zr);
            plumb_estimate_q31 eq;
            plumb_estimate ef;
            plumb_kf_q31_step(&fq, code, &eq);
            plumb_kf_f32_step(&ff, z, &ef);
            rq.step(code * lsb);
            rf.step(static_cast<double>(z));
            if (i < 2500) continue;
            const double dq = std::ldexp(static_cast<double>(fq.x[0]), -32) * lsb - rq.x(0);
            const double df = static_cast<double>(ff.xr_hi) + ff.xr_lo - rf.x(0);
            sq += dq * dq / rq.p(0, 0);
            sf += df * df / rf.p(0, 0);
            n++;
        }
        const double rms_q = std::sqrt(sq / n), rms_f = std::sqrt(sf / n);
        print_message("w %+.0f %%: RMS |x - x64| / sqrt(P00): kf-q31 %.3g, kf %.3g\n", off * 100,
                      rms_q, rms_f);
        assert_true(rms_q <= 0.03);
        assert_true(rms_f <= 0.1);
    }
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(phi_equals_matrix_exponential),
        cmocka_unit_test(f32_filter_within_a_tenth_of_its_uncertainty),
        cmocka_unit_test(q31_filter_within_a_tenth_of_its_uncertainty),
        cmocka_unit_test(wrong_model_within_a_tenth_of_its_twin),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
