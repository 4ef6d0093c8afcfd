/* Estimator options shared by plumb-hostsim's commands (offline, run). */
#ifndef PLUMB_HOSTSIM_OPTIONS_H
#define PLUMB_HOSTSIM_OPTIONS_H

#include <getopt.h>

#include "plumb/params.h"

typedef struct {
    const char *estimator;
    double omega_hz, sigma, xi, qr, qv, mu, eps, tol, scale, null_rad, hold, window, lsb;
    double qw, step_threshold; /* ekf; NAN: the default */
    double x0[3], p0[3];
    int form, train, have_x0, have_p0;
    plumb_equilibrium eq;
} est_opts;

enum { EST_OPT_FIRST = 300 };

/* getopt_long entries of the estimator options; end the caller's array
 * with them (they include the {0} terminator). */
#define EST_LONG_OPTIONS                                                                   \
    {"estimator", required_argument, 0, EST_OPT_FIRST + 0},                                \
    {"omega-hz", required_argument, 0, EST_OPT_FIRST + 1},                                 \
    {"sigma", required_argument, 0, EST_OPT_FIRST + 2},                                    \
    {"window", required_argument, 0, EST_OPT_FIRST + 3},                                   \
    {"xi", required_argument, 0, EST_OPT_FIRST + 4},                                       \
    {"kf-form", required_argument, 0, EST_OPT_FIRST + 5},                                  \
    {"equilibrium", required_argument, 0, EST_OPT_FIRST + 6},                              \
    {"q-r", required_argument, 0, EST_OPT_FIRST + 7},                                      \
    {"q-v", required_argument, 0, EST_OPT_FIRST + 8},                                      \
    {"x0", required_argument, 0, EST_OPT_FIRST + 9},                                       \
    {"p0", required_argument, 0, EST_OPT_FIRST + 10},                                      \
    {"mu", required_argument, 0, EST_OPT_FIRST + 11},                                      \
    {"eps", required_argument, 0, EST_OPT_FIRST + 12},                                     \
    {"tol", required_argument, 0, EST_OPT_FIRST + 13},                                     \
    {"hold", required_argument, 0, EST_OPT_FIRST + 14},                                    \
    {"train", no_argument, 0, EST_OPT_FIRST + 15},                                         \
    {"scale", required_argument, 0, EST_OPT_FIRST + 16},                                   \
    {"null", required_argument, 0, EST_OPT_FIRST + 17},                                    \
    {"lsb-rad", required_argument, 0, EST_OPT_FIRST + 18},                                 \
    {"q-w", required_argument, 0, EST_OPT_FIRST + 19},                                     \
    {"step-threshold", required_argument, 0, EST_OPT_FIRST + 20},                          \
    {0, 0, 0, 0}

/* Help text of the estimator options. */
extern const char est_opts_help[];

void est_opts_init(est_opts *o);
/* Any option from getopt_long ("...:h" optstring) that the command did not
 * take itself: an estimator option (1), or a usage error for an unknown
 * option, a missing value or a bad value, printed (2, the exit code).
 * `optname` is the option as written (argv[optind - 1]). */
int est_opts_parse(est_opts *o, int c, const char *arg, const char *optname, const char *cmd);
/* Required and paired options; 0 ok, 2 after a usage error. */
int est_opts_check(const est_opts *o, const char *cmd, plumb_estimator_id *id);
/* The parameters these options give (window 0 = one period). */
void est_opts_params(const est_opts *o, plumb_estimator_id id, plumb_params *p);
/* Options beyond the parameter table (x0, p0, eps, tol, hold) applied to a
 * configuration built from the parameters. */
void est_opts_extras(const est_opts *o, plumb_app_config *cfg);
/* 1 when an option beyond the parameter table was given. */
int est_opts_has_extras(const est_opts *o);

/* "plumb-hostsim CMD: message" plus the --help hint; returns 2. */
int hostsim_usage_error(const char *cmd, const char *fmt, ...) __attribute__((format(printf, 2, 3)));
int hostsim_parse_double(const char *s, double *v);

#endif
