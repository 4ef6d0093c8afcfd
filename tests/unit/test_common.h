/* Shared by the cmocka suites. */
#ifndef PLUMB_TEST_COMMON_H
#define PLUMB_TEST_COMMON_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>

#include <cmocka.h>
#include <math.h>

#include "plumb/types.h"

#define TWO_PI 6.283185307179586

/* 1 kHz, 2 Hz, stable, undamped. */
static inline plumb_model_config test_model(void)
{
    plumb_model_config m = {.dt_s = 1e-3, .omega_rad_s = TWO_PI * 2.0, .xi_per_s = 0.0,
                            .equilibrium = PLUMB_EQ_STABLE, .t0_s = 0.0};
    return m;
}

/* Deterministic Gaussian noise (xorshift + Box-Muller), no libc state. */
typedef struct { uint64_t s; } test_rng;
static inline double test_uniform(test_rng *r)
{
    r->s ^= r->s << 13;
    r->s ^= r->s >> 7;
    r->s ^= r->s << 17;
    return ((double)(r->s >> 11) + 0.5) / 9007199254740992.0;
}
static inline double test_gauss(test_rng *r)
{
    const double u1 = test_uniform(r), u2 = test_uniform(r);
    return sqrt(-2.0 * log(u1)) * cos(TWO_PI * u2);
}

#define assert_near(a, b, tol)                                                          \
    do {                                                                                \
        const double a_ = (double)(a), b_ = (double)(b), t_ = (double)(tol);            \
        if (!(fabs(a_ - b_) <= t_))                                                     \
            fail_msg("%s = %.9g, expected %.9g within %.3g", #a, a_, b_, t_);          \
    } while (0)

#endif
