#include "plumb/fixed.h"

#include "gen/sin_table_q31.h"

/* 2*pi in Q28 (1686629713.1): radians of one 2^-32 turn step, scaled. */
#define TWO_PI_Q28 1686629713

/* sin and cos of the quarter-turn phase p (30 bits), Q31. Every operand
 * fits 32 bits, so each product is one SMULL on a Cortex-M4. */
static void sincos_quarter(uint32_t p, int64_t *c, int64_t *s)
{
    const uint32_t idx = (p + ((uint32_t)1u << 21)) >> 22;            /* nearest entry 0..256 */
    const int32_t dp = (int32_t)(p - (idx << 22));                    /* |dp| <= 2^21 */
    const int32_t d = (int32_t)plumb_round_shift64((int64_t)dp * TWO_PI_Q28, 22u); /* rad, Q38 */
    const int32_t d2 = (int32_t)plumb_round_shift64((int64_t)d * d, 38u);          /* delta^2 */
    const int32_t half = d2 >> 1;                                     /* delta^2/2 */
    const int32_t b = d - (int32_t)plumb_round_shift64((int64_t)d2 * d, 38u) / 6;  /* d - d^3/6 */
    const int32_t s0 = plumb_sin_table_q31[idx];
    const int32_t c0 = plumb_sin_table_q31[(uint32_t)PLUMB_SIN_STEPS - idx];
    /* sin(x0 + d) = s0 (1 - d^2/2) + c0 (d - d^3/6); cos likewise. */
    *s = (int64_t)s0 - plumb_round_shift64((int64_t)s0 * half, 38u) +
         plumb_round_shift64((int64_t)c0 * b, 38u);
    *c = (int64_t)c0 - plumb_round_shift64((int64_t)c0 * half, 38u) -
         plumb_round_shift64((int64_t)s0 * b, 38u);
}

static int32_t sat_q31(int64_t v) { return v > INT32_MAX ? INT32_MAX : (v < -INT32_MAX ? -INT32_MAX : (int32_t)v); }

void plumb_sincos_q31(uint32_t phase, int32_t *c, int32_t *s)
{
    int64_t cq, sq;
    sincos_quarter(phase & 0x3FFFFFFFu, &cq, &sq);
    switch (phase >> 30) {
    case 0: *c = sat_q31(cq); *s = sat_q31(sq); break;
    case 1: *c = sat_q31(-sq); *s = sat_q31(cq); break;
    case 2: *c = sat_q31(-cq); *s = sat_q31(-sq); break;
    default: *c = sat_q31(sq); *s = sat_q31(-cq); break;
    }
}
