// plumb-floor: the numerical floor of every estimator at full scale.
//
// Feeds 24-bit ADC codes near full scale (a constant near +2^23 and near
// -2^23, a large oscillation, a slow ramp, each with a little noise) to the
// float32 and the fixed-point variant of each estimator and to a float64
// reference of the same estimator on the same codes, and prints the RMS
// and the largest difference of alpha_r from the reference, in LSB.
// Target (issue 4): fixed point <= 0.05 LSB RMS. Exit status 1 if a
// fixed-point figure misses it.
//
//   plumb-floor [--samples N] [--window K]     (defaults 1000000, 200)
//
// Model: 10 Hz at 1 kHz, K = 200 (two periods). An estimate beyond full
// scale saturates (flagged) and is left out of the figures, counted.
#include <Eigen/Dense>

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <vector>

#include "../ref/ref_rng.hpp"

extern "C" {
#include "plumb/adaline.h"
#include "plumb/kf.h"
#include "plumb/lsq.h"
}

namespace {

constexpr double kLsb = 1e-7;  // rad per code (full scale +-0.84 rad)
constexpr double kSigma = 4.0; // noise, codes

struct Input { const char *name; std::vector<int32_t> code; };

std::vector<Input> inputs(size_t n, const plumb_model_config &m) {
    std::vector<Input> v;
    const double fs = 8388608.0;
    auto make = [&](const char *name, auto f) {
        Input in{name, std::vector<int32_t>(n)};
        Rng r{0x1234567ull + v.size()};
        for (size_t i = 0; i < n; i++) {
            double x = std::floor(f(static_cast<double>(i)) + kSigma * r.gauss() + 0.5);
            x = std::fmin(std::fmax(x, -fs), fs - 1.0);
            in.code[i] = static_cast<int32_t>(x);
        }
        v.push_back(std::move(in));
    };
    const double w = m.omega_rad_s * m.dt_s;
    make("constant +FS", [&](double) { return fs - 64.0; });
    make("constant -FS", [&](double) { return -fs + 64.0; });
    make("oscillation", [&](double i) { return 0.95 * fs * std::sin(w * i + 0.3); });
    make("ramp", [&](double i) { return -0.95 * fs + 1.9 * fs * i / static_cast<double>(n); });
    make("offset+osc", [&](double i) { return 0.6 * fs + 0.35 * fs * std::cos(w * i); });
    return v;
}

struct Stat {
    double sum2 = 0.0, worst = 0.0;
    size_t n = 0;
    void add(double d) { sum2 += d * d; worst = std::fmax(worst, std::fabs(d)); n++; }
    double rms() const { return n ? std::sqrt(sum2 / static_cast<double>(n)) : 0.0; }
};

// float64 least squares: double coefficients, exact sliding window.
struct RefLsq {
    std::vector<double> c, win;
    uint32_t k, n = 0;
    explicit RefLsq(const plumb_lsq_config &cfg) : c(3u * cfg.window), win(cfg.window, 0.0), k(cfg.window) {
        if (plumb_lsq_design_f64(&cfg, c.data(), nullptr) != PLUMB_OK) std::abort();
    }
    double step(double x) {
        win[n++ % k] = x; // ring: oldest at n % k
        double y = 0.0;
        for (uint32_t j = 0; j < k; j++) y += c[j] * win[(n + j) % k];
        return y;
    }
};

// float64 Kalman filter (Joseph form), same configuration, in codes.
struct RefKf {
    Eigen::Matrix3d phi, q, p;
    Eigen::Vector3d x;
    double l;
    explicit RefKf(const plumb_kf_config &c) {
        double f[4];
        plumb_kf_phi2(&c, f);
        phi << 1, 0, 0, 0, f[0], f[1], 0, f[2], f[3];
        const double l2 = kLsb * kLsb;
        q = Eigen::Vector3d(c.q[0], c.q[1], c.q[2]).asDiagonal();
        q /= l2;
        p = Eigen::Vector3d(c.p0[0], c.p0[1], c.p0[2]).asDiagonal();
        p /= l2;
        x = Eigen::Vector3d(c.x0[0], c.x0[1], c.x0[2]) / kLsb;
        l = c.sigma0 * c.sigma0 / l2;
    }
    double step(double z) {
        const Eigen::RowVector3d h(1.0, 1.0, 0.0);
        x = phi * x;
        p = phi * p * phi.transpose() + q;
        const double s = (h * p * h.transpose())(0, 0) + l;
        const Eigen::Vector3d k = p * h.transpose() / s;
        x += k * (z - (h * x)(0, 0));
        const Eigen::Matrix3d ikh = Eigen::Matrix3d::Identity() - k * h;
        p = ikh * p * ikh.transpose() + k * l * k.transpose();
        return x(0);
    }
};

struct Row { std::string est, input; Stat f32, fx; size_t sat = 0; };

} // namespace

int main(int argc, char **argv) {
    size_t n = 1000000;
    uint32_t k = 200;
    for (int i = 1; i < argc; i++) {
        if (!std::strcmp(argv[i], "--samples") && i + 1 < argc) n = std::strtoul(argv[++i], nullptr, 10);
        else if (!std::strcmp(argv[i], "--window") && i + 1 < argc) k = static_cast<uint32_t>(std::strtoul(argv[++i], nullptr, 10));
        else if (!std::strcmp(argv[i], "--help") || !std::strcmp(argv[i], "-h")) {
            std::puts("usage: plumb-floor [--samples N] [--window K]\n"
                      "alpha_r of each estimator (float32 and fixed point) against float64 on\n"
                      "full-scale 24-bit codes; RMS and worst difference in LSB. Exit 1 when a\n"
                      "fixed-point RMS exceeds 0.05 LSB.");
            return 0;
        } else {
            std::fprintf(stderr, "plumb-floor: unknown argument '%s' (try --help)\n", argv[i]);
            return 2;
        }
    }
    if (n < 2u * k || k < 4 || k > PLUMB_MAX_WINDOW) {
        std::fprintf(stderr, "plumb-floor: need 4 <= K <= %u and N >= 2K\n", PLUMB_MAX_WINDOW);
        return 2;
    }
    const plumb_model_config m{1e-3, kTwoPi * 10.0, 0.0, PLUMB_EQ_STABLE, 0.0};
    const plumb_lsq_config lc{m, k};
    plumb_kf_config kc;
    plumb_kf_config_default(&kc, &m, PLUMB_KF_FORM_QUADRATURE, kSigma * kLsb, k);
    plumb_adaline_config ac;
    plumb_adaline_config_default(&ac, &m, k, kSigma * kLsb);

    static plumb_lsq_f32 lf;
    static plumb_lsq_q31 lq;
    static plumb_kf_f32 kf;
    static plumb_kf_q31 kq;
    static plumb_adaline_f32 af;
    static plumb_adaline_q31 aq;
    std::vector<Row> rows;
    int bad = 0;
    for (const Input &in : inputs(n, m)) {
        // least squares; ADALINE frozen (its own weight format) against the same reference
        if (plumb_lsq_f32_init(&lf, &lc) || plumb_lsq_q31_init(&lq, &lc) ||
            plumb_adaline_f32_init(&af, &ac) || plumb_adaline_q31_init(&aq, &ac, kLsb) ||
            plumb_kf_f32_init(&kf, &kc) || plumb_kf_q31_init(&kq, &kc, kLsb))
            return 2;
        RefLsq rl(lc);
        RefKf rk(kc);
        Row rls{"lsq", in.name, {}, {}}, rad{"adaline (frozen)", in.name, {}, {}},
            rkf{"kf", in.name, {}, {}};
        for (size_t i = 0; i < n; i++) {
            const int32_t c = in.code[i];
            const float a = static_cast<float>(c) * static_cast<float>(kLsb);
            plumb_estimate e;
            plumb_estimate_q31 q;
            const double yl = rl.step(c), yk = rk.step(c);
            plumb_lsq_f32_step(&lf, a, &e);
            plumb_lsq_q31_step(&lq, c, &q);
            if (i >= k && (q.flags & PLUMB_EST_SATURATED)) rls.sat++;
            else if (i >= k) {
                rls.f32.add(e.alpha_r / kLsb - yl);
                rls.fx.add(q.alpha_r / 256.0 - yl);
            }
            plumb_adaline_f32_step(&af, a, nullptr, &e);
            plumb_adaline_q31_step(&aq, c, nullptr, &q);
            if (i >= k && (q.flags & PLUMB_EST_SATURATED)) rad.sat++;
            else if (i >= k) {
                rad.f32.add(e.alpha_r / kLsb - yl);
                rad.fx.add(q.alpha_r / 256.0 - yl);
            }
            plumb_kf_f32_step(&kf, a, &e);
            plumb_kf_q31_step(&kq, c, &q);
            if (i >= 10u * k && (q.flags & PLUMB_EST_SATURATED)) rkf.sat++;
            else if (i >= 10u * k) { // after the start-up transient (P0 against L)
                rkf.f32.add(e.alpha_r / kLsb - yk);
                rkf.fx.add(q.alpha_r / 256.0 - yk);
            }
        }
        rows.push_back(rls);
        rows.push_back(rad);
        rows.push_back(rkf);
    }
    std::printf("Numerical floor: alpha_r - float64 reference, LSB (24-bit codes), %zu samples, K = %u\n\n",
                n, k);
    std::printf("| estimator | input | float32 RMS | float32 max | fixed RMS | fixed max | fixed <= 0.05 | saturated |\n");
    std::printf("|---|---|---|---|---|---|---|---|\n");
    for (const Row &r : rows) {
        const bool ok = r.fx.rms() <= 0.05;
        bad |= !ok;
        std::printf("| %s | %s | %.3g | %.3g | %.3g | %.3g | %s | %zu |\n", r.est.c_str(), r.input.c_str(),
                    r.f32.rms(), r.f32.worst, r.fx.rms(), r.fx.worst, ok ? "yes" : "NO", r.sat);
    }
    return bad;
}
