/*
 * A float32 value held as an unevaluated sum hi + lo, for a state that
 * takes increments far below an ulp of itself (alpha_r of the Kalman
 * filters once their gain is small). Private to the firmware; IEEE basic
 * operations only (no contraction), the same on every target.
 */
#ifndef PLUMB_FSUM_H
#define PLUMB_FSUM_H

/* (*hi + *lo) += d: TwoSum, then renormalise (Fast2Sum). */
static inline void plumb_fsum_add(float *hi, float *lo, float d)
{
    const float sum = *hi + d;
    const float bp = sum - *hi;
    const float err = (*hi - (sum - bp)) + (d - bp);
    const float l = *lo + err;
    const float h = sum + l;
    *lo = l - (h - sum);
    *hi = h;
}

#endif /* PLUMB_FSUM_H */
