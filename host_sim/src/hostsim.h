#ifndef PLUMB_HOSTSIM_H
#define PLUMB_HOSTSIM_H
#include <stddef.h>
#include <stdint.h>

int hostsim_offline(int argc, char **argv);
int hostsim_run(int argc, char **argv);

/** The simulator's ADC: code = floor(angle/lsb + 0.5), saturated to the
 *  signed 24-bit range (each saturation counted in *saturated). plumb-replay
 *  quantises the same way. */
int32_t hostsim_quantise(double angle, double lsb, size_t *saturated);
#endif
