// Deterministic noise for the float64 references and the benchmarks (no
// cmocka here: tests/bench/ includes it too).
#pragma once

#include <cmath>
#include <cstdint>

constexpr double kTwoPi = 6.283185307179586;

struct Rng { // xorshift64 + Box-Muller, deterministic
    uint64_t s;
    double uniform() {
        s ^= s << 13; s ^= s >> 7; s ^= s << 17;
        return (static_cast<double>(s >> 11) + 0.5) / 9007199254740992.0;
    }
    double gauss() {
        const double u1 = uniform(), u2 = uniform();
        return std::sqrt(-2.0 * std::log(u1)) * std::cos(kTwoPi * u2);
    }
};
