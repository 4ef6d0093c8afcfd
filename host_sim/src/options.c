#include "options.h"

#include <errno.h>
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define STR_(x) #x
#define STR(x) STR_(x)

const char est_opts_help[] =
    "Model:\n"
    "  --estimator E       kf, lsq, adaline, ekf (float32) or kf-q31, lsq-q31,\n"
    "                      adaline-q31, ekf-q31 (fixed point, on ADC codes) (required)\n"
    "  --omega-hz F        natural frequency w/(2 pi), Hz (required)\n"
    "  --sigma S           angle-sensor noise RMS sigma_0, rad (required)\n"
    "  --xi X              damping rate, 1/s (default 0)\n"
    "  --equilibrium E     stable (default) or unstable\n"
    "Least squares and ADALINE:\n"
    "  --window K          window, samples (default: one period, 4..PLUMB_MAX_WINDOW)\n"
    "Kalman filter:\n"
    "  --kf-form 1|2       1 quadrature (default), 2 second-order ODE\n"
    "  --q-r QR            process noise of alpha_r, rad^2 per sample\n"
    "  --q-v QV            process noise of the oscillation, rad^2 per sample\n"
    "                      (default both: sigma^2 (2/M)^2, a memory of M = 16\n"
    "                      periods of w; 0 is the source method's Q = 0)\n"
    "  --x0 R,X2,X3        initial state (default 0,0,0)\n"
    "  --p0 PR,P2,P3       initial covariance diagonal, rad^2 (default and largest:\n"
    "                      (100 sigma)^2 each; form 2: P3 in (rad/s)^2, times w^2)\n"
    "Extended Kalman filter (ekf, ekf-q31: tracks w; the defaults are the\n"
    "field configuration, from --omega-hz, --sigma and --xi alone):\n"
    "  --q-w R             random walk of w per sample, as a relative sd: the\n"
    "                      per-sample variance of w is (R w)^2 (default "
    STR(PLUMB_EKF_QW_FRAC) ";\n"
    "                      more follows a drifting w, less settles better after\n"
    "                      large start-up amplitudes and with damping)\n"
    "  --step-threshold T  step detector of alpha_r: alarm when a sum of\n"
    "                      normalised innovations over 1..16 periods exceeds T sd\n"
    "                      (default 5.5; 0 turns the detector off; lower detects\n"
    "                      smaller steps sooner, with more false alarms)\n"
    "ADALINE:\n"
    "  --mu M              NLMS step, 0 < M < 2 (default 0.02)\n"
    "  --eps E             NLMS regulariser, rad^2 (default K sigma^2 1e-3)\n"
    "  --tol T             stopping tolerance, rad (default sigma/sqrt(3))\n"
    "  --hold N            samples within tolerance to stop (default K)\n"
    "  --train             train on the truth columns until the stopping rule\n"
    "Output:\n"
    "  --scale S           scale factor, m/s^2 per rad (default 1)\n"
    "  --null A0           null alpha_0, rad (default 0)\n"
    "  --lsb-rad L         ADC: angle of one code, rad\n";

int hostsim_usage_error(const char *cmd, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    (void)fprintf(stderr, "plumb-hostsim %s: ", cmd);
    (void)vfprintf(stderr, fmt, ap);
    (void)fprintf(stderr, "\nTry 'plumb-hostsim %s --help'.\n", cmd);
    va_end(ap);
    return 2;
}

int hostsim_parse_double(const char *s, double *v)
{
    char *end;
    errno = 0;
    *v = strtod(s, &end);
    return end != s && *end == '\0' && errno == 0 && isfinite(*v);
}

static int parse_triple(const char *s, double v[3])
{
    char buf[256];
    const size_t len = strlen(s);
    if (len >= sizeof buf) return 0; /* refused, never cut: no three numbers are this long */
    (void)memcpy(buf, s, len + 1u); /* with its terminator */
    char *save = NULL, *tok = strtok_r(buf, ",", &save);
    for (int i = 0; i < 3; i++) {
        if (tok == NULL || !hostsim_parse_double(tok, &v[i])) return 0;
        tok = strtok_r(NULL, ",", &save);
    }
    return tok == NULL;
}

void est_opts_init(est_opts *o)
{
    memset(o, 0, sizeof *o);
    o->omega_hz = o->sigma = o->qr = o->qv = o->mu = o->eps = o->tol = NAN;
    o->hold = o->window = o->lsb = o->qw = o->step_threshold = NAN;
    o->scale = 1.0;
    o->form = 1;
    o->eq = PLUMB_EQ_STABLE;
}

int est_opts_parse(est_opts *o, int c, const char *arg, const char *optname, const char *cmd)
{
    if (c == ':') return hostsim_usage_error(cmd, "option %s needs a value", optname);
    double *dst = NULL;
    switch (c - EST_OPT_FIRST) {
    case 0: o->estimator = arg; return 1;
    case 1: dst = &o->omega_hz; break;
    case 2: dst = &o->sigma; break;
    case 3: dst = &o->window; break;
    case 4: dst = &o->xi; break;
    case 5:
        if (!strcmp(arg, "1")) o->form = 1;
        else if (!strcmp(arg, "2")) o->form = 2;
        else return hostsim_usage_error(cmd, "--kf-form must be 1 or 2, not '%s'", arg);
        return 1;
    case 6:
        if (!strcmp(arg, "stable")) o->eq = PLUMB_EQ_STABLE;
        else if (!strcmp(arg, "unstable")) o->eq = PLUMB_EQ_UNSTABLE;
        else return hostsim_usage_error(cmd, "--equilibrium must be stable or unstable, not '%s'", arg);
        return 1;
    case 7: dst = &o->qr; break;
    case 8: dst = &o->qv; break;
    case 9:
        if (!parse_triple(arg, o->x0))
            return hostsim_usage_error(cmd, "--x0 needs three numbers R,X2,X3, not '%s'", arg);
        o->have_x0 = 1;
        return 1;
    case 10:
        if (!parse_triple(arg, o->p0))
            return hostsim_usage_error(cmd, "--p0 needs three numbers, not '%s'", arg);
        o->have_p0 = 1;
        return 1;
    case 11: dst = &o->mu; break;
    case 12: dst = &o->eps; break;
    case 13: dst = &o->tol; break;
    case 14: dst = &o->hold; break;
    case 15: o->train = 1; return 1;
    case 16: dst = &o->scale; break;
    case 17: dst = &o->null_rad; break;
    case 18: dst = &o->lsb; break;
    case 19: dst = &o->qw; break;
    case 20: dst = &o->step_threshold; break;
    default: return hostsim_usage_error(cmd, "unknown option '%s'", optname);
    }
    if (!hostsim_parse_double(arg, dst))
        return hostsim_usage_error(cmd, "not a finite number: '%s'", arg);
    return 1;
}

int est_opts_check(const est_opts *o, const char *cmd, plumb_estimator_id *id)
{
    if (o->estimator == NULL) return hostsim_usage_error(cmd, "%s", "--estimator is required");
    const int e = plumb_estimator_from_name(o->estimator);
    if (e < 0) {
        char names[256] = "";
        for (int i = 0; i < PLUMB_ESTIMATOR_COUNT; i++) { /* from the estimator table */
            const size_t n = strlen(names);
            const char *sep = i == 0 ? "" : i + 1 < PLUMB_ESTIMATOR_COUNT ? ", " : " or ";
            (void)snprintf(names + n, sizeof names - n, "%s%s", sep,
                           plumb_estimator_name((plumb_estimator_id)i));
        }
        return hostsim_usage_error(cmd, "--estimator must be %s, not '%s'", names, o->estimator);
    }
    *id = (plumb_estimator_id)e;
    if (isnan(o->omega_hz)) return hostsim_usage_error(cmd, "%s", "--omega-hz is required");
    if (isnan(o->sigma)) return hostsim_usage_error(cmd, "%s", "--sigma is required");
    if (isnan(o->qr) != isnan(o->qv)) return hostsim_usage_error(cmd, "%s", "--q-r and --q-v go together");
    if (!isnan(o->lsb) && !(o->lsb > 0.0)) return hostsim_usage_error(cmd, "%s", "--lsb-rad must be > 0");
    if (!isnan(o->qw) && !(o->qw >= 0.0)) return hostsim_usage_error(cmd, "%s", "--q-w must be >= 0");
    if (!isnan(o->step_threshold) && !(o->step_threshold >= 0.0))
        return hostsim_usage_error(cmd, "%s", "--step-threshold must be >= 0 (0: no detector)");
    if (o->train && !plumb_estimator_is_adaline(*id))
        return hostsim_usage_error(cmd, "%s", "--train applies to --estimator adaline or adaline-q31 only");
    if (!isnan(o->window) && (o->window != floor(o->window) || o->window < 1 || o->window > 1e9))
        return hostsim_usage_error(cmd, "%s", "--window must be a whole number of samples");
    if (!isnan(o->hold) && (o->hold != floor(o->hold) || o->hold < 0 || o->hold > 4e9))
        return hostsim_usage_error(cmd, "%s", "--hold must be a whole number of samples");
    return 0;
}

void est_opts_params(const est_opts *o, plumb_estimator_id id, plumb_params *p)
{
    plumb_params_default(p);
    double *v = p->v;
    v[PLUMB_P_ESTIMATOR] = id;
    v[PLUMB_P_OMEGA_HZ] = o->omega_hz;
    v[PLUMB_P_SIGMA] = o->sigma;
    v[PLUMB_P_WINDOW] = isnan(o->window) ? 0.0 : o->window;
    v[PLUMB_P_XI] = o->xi;
    v[PLUMB_P_EQUILIBRIUM] = o->eq;
    v[PLUMB_P_KF_FORM] = o->form;
    if (!isnan(o->qr)) {
        v[PLUMB_P_Q_R] = o->qr;
        v[PLUMB_P_Q_V] = o->qv;
    }
    if (!isnan(o->mu)) v[PLUMB_P_MU] = o->mu;
    v[PLUMB_P_SCALE] = o->scale;
    v[PLUMB_P_NULL] = o->null_rad;
    if (!isnan(o->lsb)) v[PLUMB_P_LSB_RAD] = o->lsb;
    if (!isnan(o->qw)) v[PLUMB_P_Q_W] = o->qw;
    if (!isnan(o->step_threshold)) v[PLUMB_P_STEP_THRESHOLD] = o->step_threshold;
}

int est_opts_has_extras(const est_opts *o)
{
    return o->have_x0 || o->have_p0 || !isnan(o->eps) || !isnan(o->tol) || !isnan(o->hold);
}

void est_opts_extras(const est_opts *o, plumb_app_config *cfg)
{
    if (o->have_x0)
        for (int i = 0; i < 3; i++) cfg->kf.x0[i] = o->x0[i];
    if (o->have_p0)
        for (int i = 0; i < 3; i++) cfg->kf.p0[i] = o->p0[i];
    if (!isnan(o->eps)) cfg->adaline.eps = o->eps;
    if (!isnan(o->tol)) cfg->adaline.tol = o->tol;
    if (!isnan(o->hold)) cfg->adaline.hold = (uint32_t)o->hold;
}
