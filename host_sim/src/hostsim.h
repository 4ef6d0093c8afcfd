#ifndef PLUMB_HOSTSIM_H
#define PLUMB_HOSTSIM_H
int hostsim_offline(int argc, char **argv);
#endif
