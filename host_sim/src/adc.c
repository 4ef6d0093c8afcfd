#include <math.h>

#include "hostsim.h"

int32_t hostsim_quantise(double angle, double lsb, size_t *saturated)
{
    const double c = floor(angle / lsb + 0.5);
    if (c > 8388607.0) {
        (*saturated)++;
        return 8388607;
    }
    if (c < -8388608.0) {
        (*saturated)++;
        return -8388608;
    }
    return (int32_t)c;
}
