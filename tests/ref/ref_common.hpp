// Shared by the Eigen reference tests: cmocka from C++, float64 helpers.
#pragma once

// Eigen and the standard library first: cmocka defines macros (fail, ...)
// that clash with <iostream>'s names.
#include <Eigen/Dense>
#include <unsupported/Eigen/MatrixFunctions>
#include <vector>

#include <cmath>
#include <csetjmp>
#include <cstdarg>
#include <cstddef>
#include <cstdint>
#include <cstdio>

extern "C" {
#include <cmocka.h>
}

#include "ref_rng.hpp"

constexpr double kU = 5.9604644775390625e-8; // float32 unit roundoff 2^-24


#define REF_NEAR(a, b, tol)                                                                  \
    do {                                                                                     \
        const double a_ = (a), b_ = (b), t_ = (tol);                                         \
        if (!(std::fabs(a_ - b_) <= t_))                                                     \
            fail_msg("%s = %.12g, reference %.12g, |diff| %.3g > tolerance %.3g", #a, a_, b_, \
                     std::fabs(a_ - b_), t_);                                                \
    } while (0)

// (u, v) at phase th -> amplitudes referenced to t = 0 (osc.h), float64.
inline void ref_to_abs(bool stable, double th, double u, double v, double &ac, double &as) {
    if (stable) {
        ac = u * std::cos(th) - v * std::sin(th);
        as = u * std::sin(th) + v * std::cos(th);
    } else {
        ac = u * std::cosh(th) - v * std::sinh(th);
        as = v * std::cosh(th) - u * std::sinh(th);
    }
}
