// Extended Kalman filter (ekf.h): an independent float64 Eigen reference of
// the specification (4x4 matrices, cos/sin (ch/sh) of w1 dt directly, the
// Joseph form as an explicit product, the re-open rule, the block step
// detector, the NIS monitor, the range flag, the phase reference), held
// against plumb_ekf_f32 and plumb_ekf_q31 on synthetic data.
//
// Acceptance (ALGORITHMS.md s. 5): a variant's numerical error, the RMS over
// the published samples of (variant - f64) alpha_r, must stay below 0.1 of
// the four-parameter Cramer-Rao bound of alpha_r for the samples seen
// (model alpha_r + e^{-xi t} (a cos w1 t + b sin w1 t) (ch/sh unstable), w
// unknown, sigma_0 white noise); the events (re-open, steps, divergences,
// range) and w must agree.
//
// Conventions where ekf.h leaves a choice (the reading implemented here):
//  - every _step predicts from the previous posterior, then updates (x0 is
//    the state one sample before sample 0, as kf.h);
//  - the phase of sample n is w10 (t0 - dt) + sum_{k=0..n} w1(k-1|k-1) dt: the
//    rotation the prediction of sample k used, over the interval k-1 -> k;
//  - the warm-up, the re-open rules, the blocks, NIS and range act on the
//    posterior of the sample, and its output reflects them; the warm-up is
//    the first B samples of a start, P_ww = p0_w from the B-th's end on;
//  - the 3 % rule compares P_ww every B samples from the warm-up's end;
//  - blocks start after the re-open sample and after a step restart; the
//    4 arming blocks are discarded whole;
//  - of the windows 1, 2, 4, 8, 16 that exceed the threshold, the one
//    with the largest |sum| / (threshold sqrt(n B));
//  - valid B + PLUMB_EKF_VALID_AFTER samples after a re-open or a step;
//  - a divergence resets x, P, the warm-up, acquisition, blocks and the NIS
//    average (to 1); the phase reference runs on; w stays within +-50 %
//    of w0 (the firmware's clamp; no scenario reaches it).
#include "ref_common.hpp"

#include <cstdlib>

extern "C" {
#include "plumb/ekf.h"
#include "plumb/osc.h"
}

namespace {

using Mat4 = Eigen::Matrix4d;
using Vec4 = Eigen::Vector4d;

// Every field as ekf.h's plumb_ekf_config_default documents it (built here,
// not by the firmware, so that the reference does not depend on it).
plumb_ekf_config documented_default(const plumb_model_config &m, double sigma0) {
    plumb_ekf_config c{};
    c.model = m;
    c.sigma0 = sigma0;
    for (int i = 0; i < 3; i++) { c.x0[i] = 0.0; c.p0[i] = 1e4 * sigma0 * sigma0; }
    const double w0 = m.omega_rad_s;
    c.p0_w = (0.05 * w0) * (0.05 * w0);
    c.q_r = 0.0;
    c.q_v = 0.0;
    c.q_w = (PLUMB_EKF_QW_FRAC * w0) * (PLUMB_EKF_QW_FRAC * w0);
    c.reopen_frac = 0.1;
    c.step_threshold = 5.5;
    c.nis_limit = 10.0;
    c.nis_window = static_cast<uint32_t>(std::lround(16.0 * kTwoPi / (w0 * m.dt_s))); // 16 periods
    c.alpha_v_max = 0.2;
    c.valid_std = sigma0;
    return c;
}

// One nominal period (unstable: one e-folding time 1/w0), at least 8.
uint32_t block_len(const plumb_ekf_config &c) {
    const double turn = c.model.equilibrium == PLUMB_EQ_STABLE ? kTwoPi : 1.0;
    const long b = std::lround(turn / (c.model.omega_rad_s * c.model.dt_s));
    return b < 8 ? 8u : static_cast<uint32_t>(b);
}

struct RefEkf {
    plumb_ekf_config c;
    bool st;
    double dt, xi, w0, w10, L, dec, reopen_var, settle_var;
    uint32_t B;
    Vec4 x;
    Mat4 P;
    double phase = 0.0;  // w1 t_n (argument of cos/sin or ch/sh)
    uint32_t n = 0;      // samples since init
    // start-up
    uint32_t warm = 0, conv_cnt = 0, arm = 0;
    double conv_ref = 0.0; // P_ww at the last check of the 3 % rule
    // detector
    double blk_e[PLUMB_EKF_STEP_BLOCKS] = {}, blk_y[PLUMB_EKF_STEP_BLOCKS] = {};
    double cur_e = 0.0, cur_y = 0.0;
    uint32_t in_block = 0, nblocks = 0;
    // health
    double nis = 1.0;
    uint32_t nis_over = 0;
    bool acquired = false, parked = false;
    uint32_t since = 0, steps = 0, divergences = 0, range_exits = 0;
    double done_e = 0.0, done_y = 0.0, best = 1.0;
    bool pend_store = false;
    uint32_t test_n = 0, win = 0, loc_k = 0;
    bool apply = false;
    double rs_mean = 0.0, rs_m = 1.0;
    // last sample
    double nu = 0.0, S = 0.0, ac = 0.0, as = 0.0;
    uint32_t flags = 0;
    int64_t last_change = -1; // sample index of the estimated change time

    explicit RefEkf(const plumb_ekf_config &cfg) : c(cfg) {
        st = c.model.equilibrium == PLUMB_EQ_STABLE;
        dt = c.model.dt_s;
        xi = c.model.xi_per_s;
        w0 = c.model.omega_rad_s;
        w10 = plumb_model_w1(&c.model);
        L = c.sigma0 * c.sigma0;
        dec = std::exp(-xi * dt);
        B = block_len(c);
        const double T = B * dt;
        reopen_var = c.reopen_frac * c.reopen_frac * L / (T * T);
        // unstable: P_ww (u^2 + v^2) has a floor above the 0.1 sigma_0 rule (ekf.h)
        settle_var = st ? reopen_var : std::fmax(c.reopen_frac, 1.0) * std::fmax(c.reopen_frac, 1.0) * L / (T * T);
        phase = w10 * (c.model.t0_s - dt); // advanced before each output
        restart_filter();
    }
    void restart_blocks() {
        cur_e = cur_y = 0.0;
        in_block = nblocks = 0;
        pend_store = false;
        apply = false;
        test_n = loc_k = 0;
    }
    // x0, P0 with w held at w0 for the warm-up
    void restart_filter() {
        x = Vec4(c.x0[0], c.x0[1], c.x0[2], w0);
        P = Vec4(c.p0[0], c.p0[1], c.p0[2], 0.0).asDiagonal();
        warm = B;
        conv_cnt = 0;
        conv_ref = 0.0;
        arm = 0;
        acquired = false;
        since = 0;
        nis = 1.0;
        nis_over = 0;
        restart_blocks();
    }
    double w1_of(double w) const { return st ? std::sqrt(w * w - xi * xi) : std::sqrt(w * w + xi * xi); }
    double sd_w() const { return std::sqrt(P(3, 3)); }

    void step(double z) {
        flags = 0;
        // unstable, parked beyond the range: hold until z is back within
        // alpha_v_max of alpha_r, then a new run from this sample (ekf.h)
        if (parked) {
            if (!(std::fabs(z - x(0)) <= c.alpha_v_max)) {
                flags = PLUMB_EST_RANGE;
                n++;
                return;
            }
            parked = false;
            restart_filter();
            phase = w10 * (c.model.t0_s - dt);
        }
        const double r_prior = x(0); // held if this sample leaves the range
        // predict
        const double w = x(3), w1 = w1_of(w), th = w1 * dt, g = warm ? 0.0 : dt * w / w1;
        const double cc = st ? std::cos(th) : std::cosh(th), ss = st ? std::sin(th) : std::sinh(th);
        const double u = x(1), v = x(2);
        const double up = dec * (cc * u + ss * v);
        const double vp = st ? dec * (-ss * u + cc * v) : dec * (ss * u + cc * v);
        Mat4 F = Mat4::Identity();
        F(1, 1) = dec * cc; F(1, 2) = dec * ss;
        F(2, 1) = st ? -dec * ss : dec * ss; F(2, 2) = dec * cc;
        F(1, 3) = g * vp;
        F(2, 3) = st ? -g * up : g * up;
        phase += th;
        x(1) = up; x(2) = vp;
        const Mat4 Q = Vec4(c.q_r, c.q_v, c.q_v, warm ? 0.0 : c.q_w).asDiagonal();
        P = F * P * F.transpose() + Q;
        // update (Joseph)
        const Eigen::RowVector4d h(1.0, 1.0, 0.0, 0.0);
        S = (h * P * h.transpose())(0, 0) + L;
        const Vec4 k = P * h.transpose() / S;
        nu = z - (x(0) + x(1));
        const double y = z - up;
        x += k * nu;
        x(3) = std::fmin(std::fmax(x(3), 0.5 * w0), 1.5 * w0);
        const Mat4 ikh = Mat4::Identity() - k * h;
        P = ikh * P * ikh.transpose() + k * L * k.transpose();
        after(nu / std::sqrt(S), y);
        if (!x.allFinite() || !std::isfinite(P(0, 0))) {
            divergences++;
            restart_filter();
            flags = PLUMB_EST_DIVERGED;
        }
        if (!(std::fabs(x(1)) <= c.alpha_v_max)) {
            flags = (flags & ~PLUMB_EST_VALID) | PLUMB_EST_RANGE;
            if (!st) { parked = true; range_exits++; x(0) = r_prior; }
        }
        ref_to_abs(st, phase, x(1), x(2), ac, as);
        n++;
    }

    // Health, start-up, steps, valid (ekf.h), on the posterior.
    void after(double e, double y) {
        double e2 = e * e;
        if (!(e2 <= 100.0)) e2 = 100.0; // clipped for the average (NaN too)
        nis += (e2 - nis) / c.nis_window;
        if (nis > c.nis_limit && acquired) { // the start-up is not judged
            if (++nis_over >= c.nis_window) {
                divergences++;
                restart_filter();
                flags = PLUMB_EST_DIVERGED;
                return;
            }
        } else {
            nis_over = 0;
        }
        since++;
        if (warm && --warm == 0) P(3, 3) = c.p0_w; // now w is free
        if (!acquired) {
            bool settled = false;
            if (!warm) {
                settled = P(3, 3) * (x(1) * x(1) + x(2) * x(2)) <= settle_var;
                if (++conv_cnt >= B) { // the 3 % rule, once a period
                    conv_cnt = 0;
                    // (unstable: on P_ww (u^2 + v^2), which has a floor)
                    const double mv = st ? P(3, 3) : P(3, 3) * (x(1) * x(1) + x(2) * x(2));
                    if (conv_ref > 0.0 && mv >= 0.97 * conv_ref) settled = true;
                    conv_ref = mv;
                }
            }
            if (settled) {
                // re-open only when w moved from w0 enough to have leaked
                const double dw = x(3) - w0;
                if (dw * dw * (x(1) * x(1) + x(2) * x(2)) > 9.0 * reopen_var) {
                    P(0, 0) = c.p0[0];
                    for (int j = 1; j < 4; j++) P(0, j) = P(j, 0) = 0.0;
                }
                acquired = true;
                since = 0;
                arm = 4;
                restart_blocks();
            }
        } else if (c.step_threshold > 0.0) {
            detector(e, y);
        }
        if (acquired && since >= B + PLUMB_EKF_VALID_AFTER && P(0, 0) <= c.valid_std * c.valid_std)
            flags |= PLUMB_EST_VALID;
    }

    // The detector with the firmware's timing (ekf.h): a block end hands
    // the block over, the next sample stores it, then one window test per
    // sample, then one candidate change point per sample, then the restart
    // in two samples (its mean, then its application)
    // (its mean includes the partial block since the block end).
    void detector(double e, double y) {
        cur_e += e;
        cur_y += y;
        if (++in_block == B) {
            done_e = cur_e;
            done_y = cur_y;
            cur_e = cur_y = 0.0;
            in_block = 0;
            pend_store = true;
            return;
        }
        if (pend_store) {
            pend_store = false;
            if (arm) { arm--; return; } // the start-up settling: not kept
            for (uint32_t j = PLUMB_EKF_STEP_BLOCKS - 1; j > 0; j--) {
                blk_e[j] = blk_e[j - 1];
                blk_y[j] = blk_y[j - 1];
            }
            blk_e[0] = done_e; // newest first
            blk_y[0] = done_y;
            if (nblocks < PLUMB_EKF_STEP_BLOCKS) nblocks++;
            test_n = 1;
            win = 0;
            best = 1.0;
            return;
        }
        if (test_n) {
            const double thr2 = c.step_threshold * c.step_threshold;
            double sum = 0.0;
            for (uint32_t j = 0; j < test_n; j++) sum += blk_e[j];
            const double ratio = sum * sum / (thr2 * test_n * B);
            if (ratio > best) { best = ratio; win = test_n; }
            test_n *= 2;
            if (test_n > nblocks) {
                test_n = 0;
                if (win) loc_k = 1;
            }
            return;
        }
        if (apply) { // the restart's second unit: applied
            apply = false;
            x(0) = rs_mean;
            steps++;
            flags |= PLUMB_EST_STEP;
            since = 0;
            last_change = static_cast<int64_t>(n) - static_cast<int64_t>(rs_m);
            return;
        }
        if (!loc_k) return;
        if (loc_k <= win) { loc_k++; return; } // one candidate per sample
        loc_k = 0;
        // split: the boundary inside the window maximising sum_after^2 / n_after
        double bestc = -1.0, se = 0.0, sy = 0.0, sy_best = 0.0;
        uint32_t nb = 0;
        for (uint32_t j = 0; j < win; j++) {
            se += blk_e[j];
            sy += blk_y[j];
            const double crit = se * se / (j + 1);
            if (crit > bestc) { bestc = crit; nb = j + 1; sy_best = sy; }
        }
        // the mean (this partial block included); alpha_r set by the next sample
        rs_m = static_cast<double>(nb) * B + in_block;
        rs_mean = (sy_best + cur_y) / rs_m;
        P(0, 0) = L / rs_m; // the variance now, alpha_r with the next sample
        for (int j = 1; j < 4; j++) P(0, j) = P(j, 0) = 0.0;
        apply = true;
        nblocks = 0;
        in_block = 0;
        cur_e = cur_y = 0.0;
    }
};

// Four-parameter Fisher information of alpha_r + e^{-xi t}(a C(w1 t) + b
// S(w1 t)), parameters (alpha_r, a, b, w1), xi known; the bound of alpha_r
// from the samples accumulated so far (columns scaled before the inverse:
// the unstable columns grow by orders of magnitude).
struct Crb {
    Mat4 J = Mat4::Zero();
    double inv_l;
    explicit Crb(double sigma0) : inv_l(1.0 / (sigma0 * sigma0)) {}
    void add(bool st, double xi, double w1, double a, double b, double t) {
        const double d = std::exp(-xi * t), th = w1 * t;
        const double C = st ? std::cos(th) : std::cosh(th), S = st ? std::sin(th) : std::sinh(th);
        const double dC = st ? -S : S, dS = C; // d/dth
        const Vec4 g(1.0, d * C, d * S, d * t * (a * dC + b * dS));
        J += g * g.transpose() * inv_l;
        adds++;
    }
    // recomputed every 16 samples (the bound falls slowly: held, it is
    // larger than the exact one by < 16/n)
    double var_r() {
        if (cache < 0.0 || adds >= 16) {
            const Vec4 s = J.diagonal().cwiseSqrt().cwiseInverse();
            const Mat4 Jn = s.asDiagonal() * J * s.asDiagonal();
            cache = Jn.fullPivLu().inverse()(0, 0) * s(0) * s(0);
            adds = 0;
        }
        return cache;
    }
    void clear() { J.setZero(); cache = -1.0; }
    double cache = -1.0;
    int adds = 0;
};

struct Scenario {
    const char *name;
    plumb_equilibrium eq;
    double f0_hz;     // nominal frequency
    double w_off;     // true w = w0 (1 + w_off)
    double xi;        // damping (known to the filter)
    double amp, phi;  // stable: A, phase; unstable: a = amp, b = phi * amp
    int n;            // samples
    int step_at;      // -1: none
    double step;      // rad
    uint64_t seed;
    int recage_at = -1; // unstable: the element re-centred here, a new run (-1: none)
};

const Scenario kScenarios[] = {
    {"w +0.5%", PLUMB_EQ_STABLE, 5.0, 0.005, 0.0, 1e-3, 0.4, 30000, -1, 0.0, 11},
    {"w -2%", PLUMB_EQ_STABLE, 5.0, -0.02, 0.0, 1e-3, 1.3, 30000, -1, 0.0, 12},
    {"w +5%", PLUMB_EQ_STABLE, 5.0, 0.05, 0.0, 1e-3, -2.0, 30000, -1, 0.0, 13},
    {"damped xi 0.2, w +2%", PLUMB_EQ_STABLE, 5.0, 0.02, 0.2, 1e-3, 0.9, 20000, -1, 0.0, 14},
    {"step 20 bounds, w +0.5%", PLUMB_EQ_STABLE, 5.0, 0.005, 0.0, 1e-3, 0.4, 30000, 20000, 1.4e-6, 15},
    {"unstable, w +2%, xi 0.5", PLUMB_EQ_UNSTABLE, 1.0, 0.02, 0.5, 1e-6, -0.5, 2250, -1, 0.0, 16},
    // out of range at ~2.3 s, parked, re-centred at 2.4 s: a second run,
    // out of range again at ~4.7 s (the first scenario ends before it)
    {"unstable, re-centred", PLUMB_EQ_UNSTABLE, 1.0, 0.02, 0.5, 1e-6, -0.5, 4850, -1, 0.0, 17, 2400},
};

// Time since the element's (last) release: the oscillation's own clock.
double osc_time(const Scenario &s, int i, double dt) {
    return (s.recage_at >= 0 && i >= s.recage_at ? i - s.recage_at : i) * dt;
}

struct Truth {
    double z, u; // signal, true oscillation alpha_v
};

Truth generate(const Scenario &s, double w1t, double t, double alpha_r, double sigma0, Rng &rng) {
    const double d = std::exp(-s.xi * t);
    double osc;
    if (s.eq == PLUMB_EQ_STABLE)
        osc = s.amp * d * std::sin(w1t * t + s.phi);
    else
        osc = d * s.amp * (std::cosh(w1t * t) + s.phi * std::sinh(w1t * t));
    return {alpha_r + osc + sigma0 * rng.gauss(), osc};
}

plumb_model_config model_of(const Scenario &s) {
    return plumb_model_config{1e-3, kTwoPi * s.f0_hz, s.xi, s.eq, 0.0};
}

// Sample indices of events (fixed arrays: a failing cmocka assertion
// longjmps out of run(), and the sanitizer would report heap storage).
struct EventList {
    int at[64];
    size_t n = 0;
    void push(int i) { if (n < 64) at[n++] = i; }
    bool empty() const { return n == 0; }
    size_t size() const { return n; }
    int operator[](size_t i) const { return at[i]; }
};

struct Events {
    EventList reopen, steps, div, range_first, valid_first;
    void note(int i, uint32_t flags, uint32_t prev_flags, bool acq, bool prev_acq) {
        if (acq && !prev_acq) reopen.push(i);
        if (flags & PLUMB_EST_STEP) steps.push(i);
        if (flags & PLUMB_EST_DIVERGED) div.push(i);
        if ((flags & PLUMB_EST_RANGE) && !(prev_flags & PLUMB_EST_RANGE)) range_first.push(i);
        if ((flags & PLUMB_EST_VALID) && !(prev_flags & PLUMB_EST_VALID)) valid_first.push(i);
    }
};

void same_events(const char *what, const EventList &a, const EventList &b, int tol) {
    if (a.size() != b.size()) {
        print_error("%s: %zu events in the variant, %zu in the reference (first: %d / %d)\n", what, a.size(),
                    b.size(), a.empty() ? -1 : a[0], b.empty() ? -1 : b[0]);
        fail();
    }
    for (size_t i = 0; i < a.size(); i++)
        if (std::abs(a[i] - b[i]) > tol) {
            print_error("%s #%zu: variant sample %d, reference %d\n", what, i, a[i], b[i]);
            fail();
        }
}

// Run one scenario through one variant (q31 when lsb > 0) and the reference.
void run(const Scenario &s, double lsb) {
    const double sigma0 = 1e-5, alpha_r0 = 2e-3;
    const plumb_model_config m = model_of(s);
    const plumb_ekf_config c = documented_default(m, sigma0);
    const bool q = lsb > 0.0;
    static plumb_ekf_f32 f;
    static plumb_ekf_q31 fq;
    if (q)
        assert_int_equal(plumb_ekf_q31_init(&fq, &c, lsb), PLUMB_OK);
    else
        assert_int_equal(plumb_ekf_f32_init(&f, &c), PLUMB_OK);
    RefEkf r(c);
    Crb crb(sigma0);
    const bool st = s.eq == PLUMB_EQ_STABLE;
    const double wt = m.omega_rad_s * (1.0 + s.w_off);
    const double w1t = st ? std::sqrt(wt * wt - s.xi * s.xi) : std::sqrt(wt * wt + s.xi * s.xi);
    const double ta = st ? s.amp * std::sin(s.phi) : s.amp, tb = st ? s.amp * std::cos(s.phi) : s.amp * s.phi;
    Rng rng{s.seed};
    Events ev_v, ev_r;
    uint32_t pf_v = 0, pf_r = 0;
    bool pa_v = false, pa_r = false;
    double sum2 = 0.0, worst = 0.0, err2_ref = 0.0, worst_w = 0.0, worst_osc = 0.0;
    int cnt = 0, first_cmp = -1;
    for (int i = 0; i < s.n; i++) {
        const double t = osc_time(s, i, m.dt_s);
        const double ar = alpha_r0 + (s.step_at >= 0 && i >= s.step_at ? s.step : 0.0);
        if (i == s.step_at || i == s.recage_at) crb.clear();
        crb.add(st, s.xi, w1t, ta, tb, t);
        const Truth tr = generate(s, w1t, t, ar, sigma0, rng);
        double got_r, got_ac, got_as;
        uint32_t flags;
        plumb_ekf_health h;
        if (q) {
            const double cd = std::floor(tr.z / lsb + 0.5);
            assert_true(cd > PLUMB_CODE_MIN && cd < PLUMB_CODE_MAX); // the scenarios stay in range
            const int32_t code = static_cast<int32_t>(cd);
            plumb_estimate_q31 e;
            plumb_ekf_q31_step(&fq, code, &e);
            r.step(code * lsb);
            plumb_ekf_q31_health(&fq, &h);
            got_r = std::ldexp(static_cast<double>(fq.x[0]), -32) * lsb;
            REF_NEAR(e.alpha_r / 256.0 * lsb, got_r, lsb / 256.0);
            got_ac = e.alpha_c / 256.0 * lsb;
            got_as = e.alpha_s / 256.0 * lsb;
            flags = e.flags;
        } else {
            const float z = static_cast<float>(tr.z);
            plumb_estimate e;
            plumb_ekf_f32_step(&f, z, &e);
            r.step(static_cast<double>(z));
            plumb_ekf_f32_health(&f, &h);
            got_r = static_cast<double>(f.xr_hi) + f.xr_lo;
            REF_NEAR(e.alpha_r, got_r, kU * std::fabs(got_r));
            got_ac = e.alpha_c;
            got_as = e.alpha_s;
            flags = e.flags;
        }
        const uint32_t mask = PLUMB_EST_VALID | PLUMB_EST_STEP | PLUMB_EST_RANGE | PLUMB_EST_DIVERGED;
        ev_v.note(i, flags & mask, pf_v, h.acquired != 0, pa_v);
        ev_r.note(i, r.flags, pf_r, r.acquired, pa_r);
        if (h.range_exits != r.range_exits || (h.parked != 0) != r.parked)
            fail_msg("%s sample %d: range exits %u parked %u; reference %u, %d", s.name, i, h.range_exits,
                     h.parked, r.range_exits, r.parked ? 1 : 0);
        if (h.steps != r.steps || h.divergences != r.divergences)
            fail_msg("%s sample %d: steps %u, divergences %u; reference %u, %u (last change at %lld, w %.6g / "
                     "%.6g)", s.name, i, h.steps, h.divergences, r.steps, r.divergences,
                     static_cast<long long>(r.last_change), h.w, r.x(3));
        // The numerical error on the published samples (both valid; the
        // unstable case: once acquired, until the range flag).
        const bool pub_r = st ? (r.flags & PLUMB_EST_VALID) != 0
                              : r.acquired && r.since >= 50 && !(r.flags & PLUMB_EST_RANGE);
        const bool pub_v = st ? (flags & PLUMB_EST_VALID) != 0 : h.acquired && !(flags & PLUMB_EST_RANGE);
        // (the bound of the samples since a step needs a few periods of them)
        const bool settled = s.step_at < 0 || i < s.step_at || i >= s.step_at + 2 * static_cast<int>(r.B);
        if (pub_r && pub_v && settled) {
            if (first_cmp < 0) first_cmp = i;
            const double bound = std::sqrt(crb.var_r());
            const double ratio = (got_r - r.x(0)) / bound;
            sum2 += ratio * ratio;
            worst = std::fmax(worst, std::fabs(ratio));
            err2_ref += (r.x(0) - ar) * (r.x(0) - ar) / (bound * bound);
            cnt++;
            // w: within a tenth of its sd, plus float32 resolution of w, plus
            // 2 % of the reference's own error: where that is many sd (the
            // release after the warm-up overshoots, the linearisation is
            // poor) rounding differences are amplified with it
            const double dw = std::fabs(static_cast<double>(h.w) - r.x(3)), werr = std::fabs(r.x(3) - wt);
            const double tol_w = 0.1 * r.sd_w() + 0.02 * werr + 4 * kU * r.w0;
            worst_w = std::fmax(worst_w, dw / (0.1 * r.sd_w() + 0.02 * werr));
            if (!(dw <= tol_w))
                print_error("%s sample %d: w %.9g, reference %.9g (sd %.3g, true %.9g)\n", s.name, i, h.w, r.x(3),
                            r.sd_w(), wt);
            REF_NEAR(h.w, r.x(3), tol_w);
            REF_NEAR(h.sd_w, r.sd_w(), 0.05 * r.sd_w());
            // alpha_c, alpha_s: the phase reference (float) against the f64 one
            const double amp = std::hypot(r.ac, r.as);
            const double dosc = std::hypot(got_ac - r.ac, got_as - r.as);
            worst_osc = std::fmax(worst_osc, dosc / amp);
        }
        pf_v = flags & mask;
        pf_r = r.flags;
        pa_v = h.acquired != 0;
        pa_r = r.acquired;
    }
    const double rms = cnt > 0 ? std::sqrt(sum2 / cnt) : NAN;
    print_message("%-5s %-26s: compared %d samples from %d; RMS (variant - f64)/CRB %.3g, worst %.3g; "
                  "f64 efficiency %.3g; |dw|/tol(w) %.3g; worst |d osc|/amp %.3g; re-open %d, steps %zu, "
                  "range from %d\n",
                  q ? "q31" : "f32", s.name, cnt, first_cmp, rms, worst,
                  cnt > 0 ? std::sqrt(err2_ref / cnt) : NAN, worst_w, worst_osc,
                  ev_r.reopen.empty() ? -1 : ev_r.reopen[0], ev_r.steps.size(),
                  ev_r.range_first.empty() ? -1 : ev_r.range_first[0]);
    same_events("re-open", ev_v.reopen, ev_r.reopen, 1);
    same_events("step", ev_v.steps, ev_r.steps, 1);
    same_events("divergence", ev_v.div, ev_r.div, 1);
    same_events("range", ev_v.range_first, ev_r.range_first, 1);
    same_events("valid", ev_v.valid_first, ev_r.valid_first, 1);
    if (!st) { // re-centred: left the range once per run, parked, came back
        const uint32_t runs = s.recage_at >= 0 ? 2u : 1u;
        assert_int_equal(r.range_exits, s.recage_at >= 0 ? 2u : 0u);
        assert_int_equal(ev_r.valid_first.size(), runs);
        assert_int_equal(ev_r.reopen.size(), runs);
    }
    assert_true(cnt > s.n / 10);
    assert_true(rms <= 0.1);
    // alpha_c, alpha_s (stable; ch/sh cancel in float once w1 t is large):
    // the phase references agree to a tenth of a percent (what the w
    // transients after the warm-up leave; one sample's rotation by
    // (w1 - w10) dt, 1.6e-3 at w +5 %, is more)
    if (st) assert_true(worst_osc <= 1e-3);
    // A check of the reference itself: near the bound (ALGORITHMS.md s. 6
    // says 10-20 % over it; one noise realisation, so loosely).
    if (st) assert_true(std::sqrt(err2_ref / cnt) < 3.0);
    if (s.step_at >= 0) {
        assert_int_equal(r.steps, 1);
        assert_true(std::llabs(r.last_change - s.step_at) <= static_cast<long long>(r.B));
    }
}

// The reference alone against the truth: near the bound (ALGORITHMS.md
// s. 6: a float64 version reaches it within 10-20 %), the step found.
void reference_near_the_bound(void **) {
    for (const Scenario &s : kScenarios) {
        const double sigma0 = 1e-5, alpha_r0 = 2e-3;
        const plumb_model_config m = model_of(s);
        RefEkf r(documented_default(m, sigma0));
        Crb crb(sigma0);
        const bool st = s.eq == PLUMB_EQ_STABLE;
        const double wt = m.omega_rad_s * (1.0 + s.w_off);
        const double w1t = st ? std::sqrt(wt * wt - s.xi * s.xi) : std::sqrt(wt * wt + s.xi * s.xi);
        const double ta = st ? s.amp * std::sin(s.phi) : s.amp, tb = st ? s.amp * std::cos(s.phi) : s.amp * s.phi;
        Rng rng{s.seed};
        double e2 = 0.0, e2_end = 0.0, bound_step = 0.0;
        int cnt = 0, cnt_end = 0, reopen = -1, valid = -1;
        for (int i = 0; i < s.n; i++) {
            const double t = osc_time(s, i, m.dt_s);
            const double ar = alpha_r0 + (s.step_at >= 0 && i >= s.step_at ? s.step : 0.0);
            if (i == s.step_at) { bound_step = std::sqrt(crb.var_r()); crb.clear(); }
            if (i == s.recage_at) crb.clear();
            crb.add(st, s.xi, w1t, ta, tb, t);
            r.step(generate(s, w1t, t, ar, sigma0, rng).z);
            if (r.acquired && reopen < 0) reopen = i;
            if ((r.flags & PLUMB_EST_VALID) && valid < 0) valid = i;
            const bool settled = s.step_at < 0 || i < s.step_at || i >= s.step_at + 2 * static_cast<int>(r.B);
            if ((r.flags & PLUMB_EST_VALID) && settled) {
                const double q = (r.x(0) - ar) * (r.x(0) - ar) / crb.var_r();
                e2 += q;
                cnt++;
                if (i >= s.n - s.n / 4) { e2_end += q; cnt_end++; }
            }
        }
        const double eff = std::sqrt(e2 / cnt), eff_end = std::sqrt(e2_end / cnt_end);
        print_message("f64 %-26s: re-open %d, valid from %d (B %u), steps %u (change at %lld, step %.1f bounds),"
                      " divergences %u; RMS error / CRB %.3f (last quarter %.3f), final w %.6f (true %.6f, sd %.2g)\n",
                      s.name, reopen, valid, r.B, r.steps, static_cast<long long>(r.last_change),
                      bound_step > 0 ? s.step / bound_step : 0.0, r.divergences, eff, eff_end, r.x(3), wt, r.sd_w());
        assert_int_equal(r.divergences, 0);
        assert_true(reopen >= 0);
        if (st) assert_true(eff < 3.0);
        assert_int_equal(r.steps, s.step_at >= 0 ? 1u : 0u);
    }
}

void f32_against_f64(void **) {
    for (const Scenario &s : kScenarios) run(s, 0.0);
}

// 1e-8 rad codes (sigma_0 = 1000 codes); the unstable run grows to 0.5
// rad, so 1e-7 rad there (full scale 0.84 rad).
void q31_against_f64(void **) {
    for (const Scenario &s : kScenarios) run(s, s.eq == PLUMB_EQ_STABLE ? 1e-8 : 1e-7);
}

// The reference itself: the documented default as the firmware fills it.
void firmware_default_is_the_documented_one(void **) {
    const plumb_model_config m{1e-3, kTwoPi * 5.0, 0.3, PLUMB_EQ_STABLE, 0.0};
    plumb_ekf_config got;
    plumb_ekf_config_default(&got, &m, 1e-5);
    const plumb_ekf_config want = documented_default(m, 1e-5);
    for (int i = 0; i < 3; i++) {
        REF_NEAR(got.x0[i], want.x0[i], 0.0);
        REF_NEAR(got.p0[i], want.p0[i], 1e-12 * want.p0[i]);
    }
    REF_NEAR(got.sigma0, want.sigma0, 0.0);
    REF_NEAR(got.p0_w, want.p0_w, 1e-12 * want.p0_w);
    REF_NEAR(got.q_r, 0.0, 0.0);
    REF_NEAR(got.q_v, 0.0, 0.0);
    REF_NEAR(got.q_w, want.q_w, 1e-12 * want.q_w);
    REF_NEAR(got.reopen_frac, want.reopen_frac, 1e-15);
    REF_NEAR(got.step_threshold, want.step_threshold, 1e-15);
    REF_NEAR(got.nis_limit, want.nis_limit, 1e-15);
    assert_int_equal(got.nis_window, want.nis_window);
    REF_NEAR(got.alpha_v_max, want.alpha_v_max, 1e-15);
    REF_NEAR(got.valid_std, want.valid_std, 0.0);
}

} // namespace

int main() {
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(firmware_default_is_the_documented_one),
        cmocka_unit_test(reference_near_the_bound),
        cmocka_unit_test(f32_against_f64),
        cmocka_unit_test(q31_against_f64),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
