"""plumb-bench: accuracy and throughput of the estimators against the
statistical limit.

For every scenario of ALGORITHMS.md section 5 it generates recordings
(several seeds), runs each estimator through `plumb-hostsim offline`, and
reports the RMS error of alpha_r, its efficiency (RMS / Cramer-Rao bound)
with a 95 % interval, the settling time after a step, and the float32
numerical error against float64 references (refs.py). It also measures the
offline runner's throughput at K = 1000 side by side with
scipy.signal.lfilter doing the same three FIR outputs. It reports; it does
not fail on a missed target.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace

import numpy as np
from scipy import signal as sps
from scipy import stats

from .hostsim import ROOT, find_hostsim, run_offline
from .model import (SignalParams, crb_alpha_r, crb_alpha_r_4p, crb_alpha_r_4p_span,
                    effective_sigma, from_amplitudes, generate, lsq_coefficients, oscillation, w1_of)
from .recording import EST_FLAGS, Recording, read_estimates, write_recording
from .refs import EKF_QW_FRAC, ekf_block_len, ekf_default_config, ekf64, kf64, lsq64, nlms64

RATE = 1000.0
F0 = 2.0          # Hz: K = 500 samples is one period
K = 500
SIGMA = 1e-5
BASE = SignalParams(rate_hz=RATE, omega_hz=F0, sigma=SIGMA, alpha_r=1e-3, amp=1e-3,
                    phase_deg=30.0)


@dataclass
class Scenario:
    name: str
    what: str
    seeds: int
    duration_s: float
    params: dict = field(default_factory=dict)
    est_opts: dict = field(default_factory=dict)   # passed to every estimator
    window: int = K
    extra: tuple = ()                              # extra estimator rows


SCENARIOS = [
    Scenario("ideal", "ideal model", 10, 50.0),
    Scenario("damped", "damping xi = 0.2 1/s, modelled", 50, 10.0, {"xi": 0.2}, {"xi": 0.2}),
    Scenario("damped-unmodelled", "damping xi = 0.2 1/s, estimators assume 0", 50, 10.0,
             {"xi": 0.2}),
    Scenario("nonlinear", "sin(alpha_v) ODE, A = 0.1 rad", 10, 50.0,
             {"nonlinear": True, "amp": 0.1}),
    Scenario("w-offset", "true w 2 % above nominal", 10, 50.0, {"omega_offset_pct": 2.0},
             extra=("adaline-trained",)),
    Scenario("disturbance", "harmonic 3 % off w, 2 sigma", 10, 50.0,
             {"dist_amp": 2e-5, "dist_hz": F0 * 1.03}),
    Scenario("drift", "alpha_r 1e-6 rad/s, w +3 % over 50 s", 10, 50.0,
             {"alpha_r_drift": 1e-6, "omega_drift_pct_per_s": 0.06}, extra=("adaline-trained",)),
    Scenario("step", "alpha_r step +1e-4 rad at 25 s", 10, 50.0,
             {"step_at_s": 25.0, "step_rad": 1e-4}),
    Scenario("unstable", "unstable equilibrium, 1 s runs, K = 250", 250, 1.0,
             {"equilibrium": "unstable", "amp": 1e-6}, {"equilibrium": "unstable"}, window=250),
    Scenario("quantised", "LSB 2e-5 rad, white noise 0.25 LSB", 10, 50.0,
             {"sigma": 5e-6, "lsb": 2e-5}),
]

TARGETS = {
    ("ideal", "lsq"): 1.05, ("ideal", "adaline"): 1.05, ("ideal", "kf-q0"): 1.10,
}
NUM_TARGET = 0.1
THROUGHPUT_TARGET = 1e6
LFILTER_RATIO_TARGET = 2.0


def chi2_interval(ms: float, n: int):
    """95 % interval of an RMS from n independent Gaussian errors."""
    lo = np.sqrt(n * ms / stats.chi2.ppf(0.975, n))
    hi = np.sqrt(n * ms / stats.chi2.ppf(0.025, n))
    return lo, hi


def estimator_cmd(name: str):
    """(hostsim estimator, extra options) of a benchmark row."""
    if name == "kf-q0":
        return "kf", {"q_r": 0, "q_v": 0}
    if name == "adaline-trained":
        return "adaline", {"train": True}
    return name, {}


def run_one(hostsim, rec_path, out_path, name, sc: Scenario, sigma):
    est, opts = estimator_cmd(name)
    opts = {**opts, **sc.est_opts, "window": sc.window}  # the KF: its default memory (16 periods)
    stderr = run_offline(hostsim, rec_path, out_path, est, F0, sigma, stats=True, **opts)
    m = re.search(r"adaline: (\d+) NLMS updates", stderr)
    return read_estimates(out_path), (int(m.group(1)) if m else None)


def settling_time(t, err, t_step, step, bound):
    """Seconds after the step until |err| stays within 5 % of the step plus
    3 bounds to the end; None if it never does."""
    band = 0.05 * abs(step) + 3.0 * bound
    after = t >= t_step
    bad = np.nonzero(after & (np.abs(err) > band))[0]
    if len(bad) == 0:
        return 0.0
    if bad[-1] >= len(t) - 1:
        return None
    return float(t[bad[-1] + 1] - t_step)


def numerical_error(name, sc, p, x32, truth, est, updates, sigma, limit):
    """RMS and max of |alpha_r(float32) - alpha_r(float64)| over valid samples."""
    w = 2 * np.pi * F0
    xi = sc.est_opts.get("xi", 0.0)
    eq = sc.est_opts.get("equilibrium", "stable")
    n = min(len(x32), limit)
    x = x32[:n].astype(np.float64)
    if name in ("lsq", "adaline"):
        ref = lsq64(x, sc.window, 1 / RATE, w, xi, eq)[:, 0]
    elif name == "adaline-trained":
        ref = nlms64(x, truth[:n], sc.window, 1 / RATE, w, sigma, 0.02,
                     sc.window * sigma * sigma * 1e-3, updates or 0, xi, eq)
    else:
        qv = 0.0 if name == "kf-q0" else sigma * sigma * (2.0 / KF_MEMORY) ** 2  # the kf default
        p0 = 1e4 * sigma * sigma
        ref = kf64(x, 1 / RATE, w, sigma, (qv, qv, qv), (p0, p0, p0), xi=xi, eq=eq)
    v = (est["valid"][:n] > 0) & np.isfinite(ref)
    d = est["alpha_r"][:n][v] - ref[v]
    return float(np.sqrt(np.mean(d * d))), float(np.max(np.abs(d)))


def bench_scenario(hostsim, sc: Scenario, work, seeds_scale=1.0, num_limit=20000, log=print):
    """Rows of one scenario."""
    nseeds = max(2, int(round(sc.seeds * seeds_scale)))
    p0 = replace(BASE, duration_s=sc.duration_s, **sc.params)
    sigma = effective_sigma(p0)
    w = 2 * np.pi * F0
    xi = sc.est_opts.get("xi", 0.0)
    eq = sc.est_opts.get("equilibrium", "stable")
    bound = crb_alpha_r(sigma, sc.window, 1 / RATE, w, xi, eq)
    names = ["lsq", "adaline", "kf", *sc.extra]
    errs = {n: [] for n in names}
    b4 = []
    settle = {n: [] for n in names}
    num = {}

    def one_seed(seed):
        p = replace(p0, seed=1000 + seed)
        t, angle, truth = generate(p)
        path = os.path.join(work, f"{sc.name}-{seed}.csv")
        write_recording(path, Recording(t, angle, truth))
        res = {}
        for n in names:
            res[n] = run_one(hostsim, path, path + f".{n}.out", n, sc, sigma)
        os.unlink(path)
        for n in names:
            os.unlink(path + f".{n}.out")
        return seed, t, angle, truth, res

    with ThreadPoolExecutor(max_workers=2) as pool:
        for seed, t, angle, truth, res in pool.map(one_seed, range(nseeds)):
            ends = np.arange(sc.window - 1, len(t), sc.window)  # disjoint windows
            for n, (est, updates) in res.items():
                err = est["alpha_r"] - truth[:, 0]
                sel = ends
                if n == "adaline-trained" and updates is not None:
                    sel = ends[ends >= sc.window - 1 + updates]  # after training stopped
                errs[n].extend(err[sel].tolist())
                if "step_at_s" in sc.params:
                    settle[n].append(settling_time(t, err, sc.params["step_at_s"],
                                                   sc.params["step_rad"], bound))
                if seed == 0:
                    x32 = angle.astype(np.float32)
                    num[n] = numerical_error(n, sc, p0, x32, truth, est, updates, sigma, num_limit)
            if eq == "stable" and seed == 0:
                th = w1_of(w, 0.0, "stable") * t[ends]
                u, v = from_amplitudes(truth[ends, 1], truth[ends, 2], th, "stable")
                b4 = [crb_alpha_r_4p(sigma, sc.window, 1 / RATE, w, uu, vv) for uu, vv in zip(u, v)]

    rows = []
    for n in names:
        row = {"scenario": sc.name, "what": sc.what, "estimator": n, "bound": bound,
               "target": TARGETS.get((sc.name, n))}
        if True:
            e = np.asarray(errs[n])
            ms = float(np.mean(e * e))
            lo, hi = chi2_interval(ms, len(e))
            row.update(rms=float(np.sqrt(ms)), eff=np.sqrt(ms) / bound, eff_lo=lo / bound,
                       eff_hi=hi / bound, n=len(e))
            if n == "kf":
                row["note"] = (f"default Q (memory about {KF_MEMORY // PERIOD} periods, longer than "
                               "the window the bound is for): its errors at window ends are "
                               "correlated, so its interval is only indicative")
            if n == "adaline-trained":
                row["note"] = "NLMS on the truth until the stopping rule; scored after"
        if b4:
            row["bound4"] = float(np.sqrt(np.mean(np.square(b4))))
        if settle[n]:
            s = [v for v in settle[n] if v is not None]
            row["settle_s"] = float(np.median(s)) if len(s) == len(settle[n]) else None
        if n in num:
            row["num_rms"], row["num_max"] = num[n]
            row["num_ratio"] = num[n][0] / bound
        rows.append(row)
        log(f"  {sc.name:18s} {n:16s} eff {row['eff']:.3f} [{row['eff_lo']:.3f}, "
            f"{row['eff_hi']:.3f}] n={row['n']}")
    return rows


def bench_kf_q0(hostsim, work, seeds=1000, length=4 * K, log=print):
    """The source method (Q = 0): efficiency against the bound for all the
    samples it has seen, at several checkpoints, over independent runs."""
    sc = Scenario("ideal", "ideal model", seeds, length / RATE)
    p0 = replace(BASE, duration_s=length / RATE)
    w = 2 * np.pi * F0
    checkpoints = [K // 2, K, 2 * K, 4 * K]
    errs = {c: [] for c in checkpoints}
    num = None

    def one_seed(seed):
        p = replace(p0, seed=50000 + seed)
        t, angle, truth = generate(p)
        path = os.path.join(work, f"kfq0-{seed}.csv")
        write_recording(path, Recording(t, angle, truth))
        est, _ = run_one(hostsim, path, path + ".out", "kf-q0", sc, SIGMA)
        os.unlink(path)
        os.unlink(path + ".out")
        return seed, angle, truth, est

    with ThreadPoolExecutor(max_workers=2) as pool:
        for seed, angle, truth, est in pool.map(one_seed, range(seeds)):
            err = est["alpha_r"] - truth[:, 0]
            for c in checkpoints:
                errs[c].append(err[c - 1])
            if seed == 0:
                num = numerical_error("kf-q0", sc, p0, angle.astype(np.float32), truth, est,
                                      None, SIGMA, length)
    effs = []
    for c in checkpoints:
        e = np.asarray(errs[c])
        bc = crb_alpha_r(SIGMA, c, 1 / RATE, w)
        ms = float(np.mean(e * e))
        lo, hi = chi2_interval(ms, len(e))
        effs.append({"n": c, "eff": np.sqrt(ms) / bc, "lo": lo / bc, "hi": hi / bc, "bound": bc})
    worst = max(effs, key=lambda r: r["eff"])
    bound = crb_alpha_r(SIGMA, K, 1 / RATE, w)
    row = {"scenario": "ideal", "what": "ideal model", "estimator": "kf-q0", "bound": worst["bound"],
           "target": TARGETS[("ideal", "kf-q0")], "rms": worst["eff"] * worst["bound"],
           "eff": worst["eff"],
           "eff_lo": worst["lo"], "eff_hi": worst["hi"], "n": seeds, "checkpoints": effs,
           "num_rms": num[0], "num_max": num[1], "num_ratio": num[0] / bound,
           "note": "Q = 0, worst over n = " + ", ".join(str(c) for c in checkpoints) +
                   " samples seen, bound for those n samples, one run per seed"}
    log(f"  ideal              kf-q0            eff {row['eff']:.3f} [{row['eff_lo']:.3f}, "
        f"{row['eff_hi']:.3f}] n={seeds} (worst at n = {worst['n']})")
    return row


def throughput(hostsim, work, samples=300_000, reps=7, log=print):
    """Estimator-loop samples/s at K = 1000 and lfilter's, interleaved."""
    p = replace(BASE, omega_hz=1.0, duration_s=samples / RATE, seed=7)
    t, angle, truth = generate(p)
    path = os.path.join(work, "throughput.csv")
    write_recording(path, Recording(t, angle, truth))
    coef = lsq_coefficients(1000, 1 / RATE, 2 * np.pi * 1.0)
    x = angle.copy()
    res = {"kf": [], "lsq": [], "adaline": [], "lfilter": [], "end_to_end_lsq": []}
    for _ in range(reps):
        t0 = time.perf_counter()
        for r in range(3):
            sps.lfilter(coef[r][::-1], 1.0, x)
        res["lfilter"].append(len(x) / (time.perf_counter() - t0))
        for est in ("kf", "lsq", "adaline"):
            t0 = time.perf_counter()
            err = run_offline(hostsim, path, path + ".out", est, 1.0, SIGMA, stats=True,
                              window=1000 if est != "kf" else None)
            wall = time.perf_counter() - t0
            m = re.search(r"estimator loop: [0-9.]+ s, ([0-9.]+) samples/s", err)
            res[est].append(float(m.group(1)))
            if est == "lsq":
                res["end_to_end_lsq"].append(len(x) / wall)
    os.unlink(path)
    os.unlink(path + ".out")
    out = {k: {"best": max(v), "median": float(np.median(v))} for k, v in res.items()}
    out["ratio_lsq_lfilter"] = {"best": out["lsq"]["best"] / out["lfilter"]["best"],
                                "median": out["lsq"]["median"] / out["lfilter"]["median"],
                                "per_rep": [a / b for a, b in zip(res["lsq"], res["lfilter"])]}
    out["samples"] = samples
    out["reps"] = reps
    log(f"  throughput: lsq {out['lsq']['median']:.3g}/s, lfilter {out['lfilter']['median']:.3g}/s")
    return out

# ---------------------------------------------------------------------------
# Frequency tracking (issue 10): every estimator against the bound of the
# samples it uses, with w unknown (four-parameter model, model.crb_alpha_r_4p_span).

TRACK_K = 1000            # lsq / adaline window in these scenarios: two periods
TRACK_S = 20.0            # record length, s
TRACK_SEEDS = 200         # full run (--quick: a tenth)
CHECKPOINTS_S = (2.5, 5.0, 10.0, 20.0)   # 5, 10, 20, 40 periods
STEP_EVAL_PERIODS = (10, 20)
TRACK_LSB = 1e-8          # ADC LSB of the fixed-point rows (the firmware's default)
PERIOD = int(round(RATE / F0))           # 500 samples
GROWING = ("ekf", "ekf-q31", "kf-q0")    # memory of every sample seen (since a restart)
TRACK_ROWS = ("ekf", "ekf-q31", "kf", "kf-q0", "lsq", "adaline")
NUM_ROWS = ("kf-q31", "lsq-q31")         # fixed-point variants checked against float64 only
VERDICT_FROM_S = 10.0     # growing memory: PASS/MISS from 20 periods on (as after the step,
                          # whose judged times are 10 and 20 periods after it); the 5- and
                          # 10-period figures (still acquiring w: ekf.h's start-up forgets
                          # the samples before w converged) are shown, not judged
FALSE_ALARM_TARGET = 1.0                 # per 1e5 samples


def kf_memory_periods() -> int:
    """PLUMB_PARAMS_KF_MEMORY_PERIODS (the kf default's memory) from params.h."""
    try:
        with open(os.path.join(ROOT, "firmware", "include", "plumb", "params.h")) as f:
            m = re.search(r"#define PLUMB_PARAMS_KF_MEMORY_PERIODS (\d+)u?", f.read())
        return int(m.group(1)) if m else 0
    except OSError:
        return 0


KF_MEMORY = (kf_memory_periods() or 16) * PERIOD   # samples


def _drift_pct_per_s(lo_pct, hi_pct, seconds):
    """model.SignalParams drift (relative to the offset w) for lo -> hi."""
    return ((1 + hi_pct / 100) / (1 + lo_pct / 100) - 1) / seconds * 100


QW_DEFAULT = EKF_QW_FRAC                   # PLUMB_EKF_QW_FRAC
QW_ROWS = ("ekf-qw*10", "ekf-qw/10")       # the random walk of w, 10x up and down


@dataclass
class Track:
    name: str
    what: str
    params: dict = field(default_factory=dict)
    est_opts: dict = field(default_factory=dict)
    target: float | None = None   # for ekf and ekf-q31
    step: bool = False
    extra: tuple = ()             # extra rows (the q_w trade-off)
    duration_s: float = TRACK_S
    checkpoints: tuple = CHECKPOINTS_S   # evaluation times, s
    verdict_from: float = VERDICT_FROM_S  # growing memory: judged from this time on
    window: int = TRACK_K         # lsq, adaline
    rows: tuple = TRACK_ROWS

    @property
    def unstable(self) -> bool:
        return self.params.get("equilibrium", "stable") == "unstable"


UNSTABLE_S = 1.5                  # track-unstable: the state leaves alpha_v_max at about 1 s
UNSTABLE_CHECKPOINTS_S = (0.4, 0.6, 0.8)   # inside the interval, after the ekf's warm-up
UNSTABLE_K = 250                  # lsq window, as the classic `unstable` scenario
ADC_CLIP_CODE = 2 ** 23 - 1       # the app rejects codes at the rails (>= this, <= -2^23)


TRACKS = [
    Track("track-ideal", "ideal model", target=1.1),
    Track("track-w0.5", "true w 0.5 % above nominal (unknown to the estimators)",
          {"omega_offset_pct": 0.5}, target=1.2),
    Track("track-w2", "true w 2 % above nominal", {"omega_offset_pct": 2.0}, target=1.2),
    Track("track-w5", "true w 5 % above nominal", {"omega_offset_pct": 5.0}, target=1.2),
    Track("track-w-drift", "true w from -1.5 % to +1.5 % of nominal, linear over the record",
          {"omega_offset_pct": -1.5, "omega_drift_pct_per_s": _drift_pct_per_s(-1.5, 1.5, TRACK_S)},
          target=1.3, extra=QW_ROWS),
    Track("track-damped-sin", "xi = 0.2 1/s (modelled), sin(alpha_v) ODE, A = 0.05 rad",
          {"xi": 0.2, "nonlinear": True, "amp": 0.05}, {"xi": 0.2}, target=1.4, extra=QW_ROWS),
    Track("track-step", "alpha_r step of 20x the all-samples bound, at 10 s + U(0, 1 period)",
          step=True, target=1.4),
    Track("track-unstable", "unstable equilibrium (hyperbolic), true w 2 % above nominal, A = 1e-6 rad, "
          f"{UNSTABLE_S:g} s records (the state leaves alpha_v_max = 0.2 rad at about 1 s); "
          f"lsq K = {UNSTABLE_K}",
          {"equilibrium": "unstable", "amp": 1e-6, "omega_offset_pct": 2.0},
          {"equilibrium": "unstable"}, duration_s=UNSTABLE_S, checkpoints=UNSTABLE_CHECKPOINTS_S,
          verdict_from=UNSTABLE_CHECKPOINTS_S[0], window=UNSTABLE_K,
          rows=("ekf", "ekf-q31", "kf", "lsq"), target=1.2),  # the issue's w-off target
]
STEP_BASE_S = 10.0
CAL_NAME = "adaline-cal"
CAL_W_PCT = 2.0                         # the instrument's w, % above nominal
CAL_DRIFTS = (0.0, 0.25, 0.5, 1.0, 2.0)  # w of the test recording against the training one, %
CAL_TRAIN_S, CAL_TEST_S = 20.0, 10.0
CAL_SEEDS = 40
CAL_ENOUGH = 1.2                         # "enough": efficiency within 20 % of the bound

EKF_STATS = re.compile(r"^\s*(ekf|ekf-q31): steps (\d+) divergences (\d+) w_hz (\S+) sd_w_hz (\S+) "
                       r"nis (\S+) acquired ([01])", re.M)


def track_cmd(name, window=TRACK_K):
    """(hostsim estimator, options) of a tracking row."""
    if name.startswith("ekf-qw"):
        return "ekf", {"q_w": QW_DEFAULT * (10 if "*" in name else 0.1)}
    return {"ekf": ("ekf", {}), "ekf-q31": ("ekf-q31", {"lsb_rad": TRACK_LSB}),
            "kf": ("kf", {}), "kf-q0": ("kf", {"q_r": 0, "q_v": 0}),
            "lsq": ("lsq", {"window": window}), "adaline": ("adaline", {"window": window}),
            "adaline-trained": ("adaline", {"window": window, "train": True}),
            "kf-q31": ("kf-q31", {"lsb_rad": TRACK_LSB}),
            "lsq-q31": ("lsq-q31", {"window": window, "lsb_rad": TRACK_LSB})}[name]


def memory_of(name, window=TRACK_K):
    """Samples an estimate of this row rests on (None: all since the start or restart)."""
    if name in GROWING or name.startswith("ekf"):
        return None
    return KF_MEMORY if name in ("kf", "kf-q31") else window


def bound_kind(name, step=False, window=TRACK_K, n=None):
    if name in GROWING or name.startswith("ekf"):
        return "all samples since the step" if step else "all samples seen"
    if name in ("kf", "kf-q31"):
        if n is not None and n <= KF_MEMORY:
            return f"all samples seen (its memory, {KF_MEMORY} samples, is longer than the record)"
        return f"its memory, {KF_MEMORY} samples"
    return f"window K = {window}"


def probe(hostsim, work, names, log=print):
    """The estimator names this plumb-hostsim accepts (others are skipped)."""
    p = replace(BASE, duration_s=1.2, seed=1)
    t, angle, truth = generate(p)
    path = os.path.join(work, "probe.csv")
    write_recording(path, Recording(t, angle, truth))
    ok = set()
    for n in names:
        est, opts = track_cmd(n)
        try:
            run_offline(hostsim, path, path + ".out", est, F0, SIGMA, stats=True, **opts)
            ok.add(n)
        except RuntimeError as e:
            log(f"  {n}: skipped, plumb-hostsim refuses it ({str(e).splitlines()[-1][:120]})")
    return ok


def run_track(hostsim, path, name, sigma, est_opts, window=TRACK_K):
    est, opts = track_cmd(name, window)
    out = path + "." + re.sub(r"[^A-Za-z0-9.-]", "_", name) + ".out"
    err = run_offline(hostsim, path, out, est, F0, sigma, stats=True, **{**opts, **est_opts})
    e = read_estimates(out)
    os.unlink(out)
    m = EKF_STATS.search(err)
    st = None
    if m:
        st = {"steps": int(m.group(2)), "divergences": int(m.group(3)), "w_hz": float(m.group(4)),
              "sd_w_hz": float(m.group(5)), "nis": float(m.group(6)), "acquired": int(m.group(7))}
        m2 = re.search(r"range_exits (\d+) parked ([01])", err[m.start():].splitlines()[0])
        if m2:   # simulators that print them
            st["range_exits"], st["parked"] = int(m2.group(1)), int(m2.group(2))
    m = re.search(r"adaline: (\d+) NLMS updates", err)
    return e, st, (int(m.group(1)) if m else None)


def track_params(tr: Track):
    return replace(BASE, duration_s=tr.duration_s + (1.0 if tr.step else 0.0), **tr.params)


def true_w(p: SignalParams, t_mid: float):
    w = 2 * np.pi * p.omega_hz * (1 + p.omega_offset_pct / 100)
    return w * (1 + p.omega_drift_pct_per_s / 100 * t_mid)


def bound_span(p: SignalParams, sigma, first, last):
    """Four-parameter bound of alpha_r from samples first..last (inclusive),
    the recording's equilibrium, at its true amplitudes."""
    t = np.arange(first, last + 1) / RATE
    phi = np.deg2rad(p.phase_deg)
    return crb_alpha_r_4p_span(sigma, t, true_w(p, 0.5 * (t[0] + t[-1])), p.amp * np.sin(phi),
                               p.amp * np.cos(phi), p.xi, p.equilibrium)


def first_sample(name, i_eval, i_start, window=TRACK_K):
    mem = memory_of(name, window)
    return i_start if mem is None else max(i_start, i_eval + 1 - mem)


def step_size(p, sigma):
    return 20.0 * bound_span(p, sigma, 0, int(STEP_BASE_S * RATE) - 1)


def fixed_input(angle):
    """What a fixed-point row sees, in rad: the hostsim's ADC codes times the LSB."""
    return np.floor(angle / TRACK_LSB + 0.5) * TRACK_LSB


def at_rails(angle):
    """Samples whose 24-bit ADC code is at the rails (the converter clipped):
    the app rejects them before the estimator (no estimate, valid 0) and
    restarts it on the next good sample (app.h, docs/faults.md)."""
    code = np.floor(angle / TRACK_LSB + 0.5)
    return (code >= ADC_CLIP_CODE) | (code <= -ADC_CLIP_CODE - 1)


def on_good(fn, x, good):
    """fn (a float64 twin: samples -> per-sample alpha_r, valid, extras) run
    on every maximal run of good samples, as the app feeds the estimator
    (a restart after rejected samples); NaN and not valid elsewhere. Returns
    (alpha_r, valid, the results of the runs)."""
    n = len(x)
    ra, rv, runs = np.full(n, np.nan), np.zeros(n, dtype=bool), []
    i = 0
    while i < n:
        if not good[i]:
            i += 1
            continue
        j = i
        while j < n and good[j]:
            j += 1
        a, v, res = fn(x[i:j])
        ra[i:j], rv[i:j] = a, v
        runs.append((i, res))
        i = j
    return ra, rv, runs


def parked_at(est):
    """The sample the ekf last parked on (unstable equilibrium, ekf.h
    "Range"), from the `flags` column: the first out_of_range sample of the
    run of out_of_range (or rejected) samples that lasts to the end of the
    record. None if not parked at the end."""
    f = est["flags"].astype(np.int64)
    out = (f & EST_FLAGS["out_of_range"]) != 0
    held = out | ((f & EST_FLAGS["rejected"]) != 0)
    free = np.flatnonzero(~held)
    start = int(free[-1]) + 1 if len(free) else 0
    rng = np.flatnonzero(out[start:])
    return start + int(rng[0]) if len(rng) else None


def track_numerics(name, est, angle, sc_xi, sigma, p, first_eval, last_eval=None, eq="stable",
                   window=TRACK_K, upto=None):
    """RMS and max of alpha_r(firmware) - alpha_r(float64 twin) over the samples
    both mark valid from the first evaluation on (and up to sample `upto`:
    the unstable record's last sample inside the linear model's interval, as
    kf and lsq have no range check), in bounds of the strictest bound the
    row is judged against (at the end of the record, or at last_eval, the
    last evaluation time, where the record runs past the model's interval).
    The twin of a fixed-point row gets the same ADC codes, and only the
    samples the app feeds the estimator (codes at the rails rejected, a
    restart after them)."""
    w = 2 * np.pi * F0
    n = len(angle)
    dt = 1 / RATE
    fixed = name.endswith("-q31")
    x = fixed_input(angle) if fixed else angle.astype(np.float32).astype(np.float64)
    good = ~at_rails(angle) if fixed else np.ones(n, dtype=bool)
    if name in ("ekf", "ekf-q31"):
        def fn(seg):
            r = ekf64(seg, dt, w, sigma, xi=sc_xi, eq=eq)
            return r["alpha_r"], r["valid"], r
    elif name in ("kf", "kf-q31"):
        qv = sigma * sigma * (2.0 / KF_MEMORY) ** 2
        p0 = 1e4 * sigma * sigma

        def fn(seg):
            return kf64(seg, dt, w, sigma, (qv, qv, qv), (p0, p0, p0), xi=sc_xi, eq=eq), True, None
    elif name == "lsq-q31":
        def fn(seg):
            a = lsq64(seg, window, dt, w, sc_xi, eq)[:, 0]
            return a, np.isfinite(a), None
    else:
        return None
    ra, rv, runs = on_good(fn, x, good)
    sel = (est["valid"] > 0) & rv & np.isfinite(ra) & np.isfinite(est["alpha_r"])
    sel[:first_eval] = False
    if upto is not None:
        sel[upto + 1:] = False
    if not sel.any():
        return None
    d = est["alpha_r"][sel] - ra[sel]
    i_b = n - 1 if last_eval is None else last_eval
    b = bound_span(p, sigma, first_sample(name, i_b, 0, window), i_b)
    late = sel.copy()
    late[:n // 2] = False          # the second half alone: away from the start-up
    dl = est["alpha_r"][late] - ra[late]
    out = {"num_rms": float(np.sqrt(np.mean(d * d))), "num_max": float(np.max(np.abs(d))),
           "num_ratio": float(np.sqrt(np.mean(d * d)) / b), "num_bound": b,
           "num_ratio_late": float(np.sqrt(np.mean(dl * dl)) / b) if late.any() else None,
           "num_samples": int(sel.sum()),
           "ref_steps": sum(r["steps"] for _, r in runs) if name.startswith("ekf") else None}
    if name.startswith("ekf") and eq == "unstable":
        # where the twin parked (ekf.h "Range") against the firmware, and where it
        # stopped getting samples (codes at the rails)
        out["ref_range_at"] = next((i0 + r["range_at"][0] for i0, r in runs if r["range_at"]), None)
        out["fw_range_at"] = parked_at(est)
        out["rails_at"] = int(np.argmax(~good)) if not good.all() else None
        out["valid_mismatch"] = int(np.sum((est["valid"] > 0) != rv))
    return out


def alpha_v_true(p: SignalParams, t):
    """The oscillation alpha_v(t) of a recording, noise-free (model.oscillation)."""
    return oscillation(p, np.asarray(t, dtype=float))[0]


def range_summary(res):
    """Unstable equilibrium, one ekf row: where the output first had RANGE
    (parked), where the input first hit the ADC rails, and whether valid
    stayed 0 from then on, over the runs."""
    out = {}
    pk = [v["range_at"] for v in res if v.get("range_at") is not None]
    out["range_frac"] = len(pk) / len(res)
    if pk:
        i = float(np.median(pk))
        out["range_at_s_median"] = i / RATE
        out["range_at_s_min"], out["range_at_s_max"] = min(pk) / RATE, max(pk) / RATE
        out["range_alpha_v_median"] = float(np.median([v["range_alpha_v"] for v in res
                                                       if v.get("range_alpha_v") is not None]))
    lost = [v["lost_at"] for v in res if v.get("lost_at") is not None]
    out["valid_off_after_frac"] = float(np.mean([v["valid_off_after"] for v in res]))
    if lost:
        out["lost_at_s_median"] = float(np.median(lost)) / RATE
    rails = [v["rails_at"] for v in res if v.get("rails_at") is not None]
    if rails:
        out["rails_at_s_median"] = float(np.median(rails)) / RATE
        out["rails_alpha_v_median"] = float(np.median([v["rails_alpha_v"] for v in res
                                                       if v.get("rails_alpha_v") is not None]))
        out["rails_frac"] = len(rails) / len(res)
    lv = [v["last_valid"] for v in res if v.get("last_valid") is not None]
    if lv:
        out["last_valid_s_median"] = float(np.median(lv)) / RATE
    return out


def bench_track(hostsim, tr: Track, work, nseeds, avail, log=print):
    """Rows of one tracking scenario, and the ekf alarm counts."""
    p0 = track_params(tr)
    sigma = effective_sigma(p0)
    n = int(round(p0.duration_s * RATE))
    K_ = tr.window
    eq = p0.equilibrium
    names = [r for r in tr.rows if r in avail] + [r for r in tr.extra if "ekf" in avail]
    if tr.step:
        step = step_size(p0, sigma)
        labels = [f"+{k} T" for k in STEP_EVAL_PERIODS]
    else:
        step = 0.0
        evals = [int(round(c * RATE)) - 1 for c in tr.checkpoints]
        labels = [f"{c:g} s" for c in tr.checkpoints]
        # the bound does not depend on the seed here: once per row
        bounds = {r: [bound_span(p0, sigma, first_sample(r, i, 0, K_), i) for i in evals]
                  for r in names}

    def one_seed(seed):
        p = replace(p0, seed=7000 + seed)
        i_step = 0
        if tr.step:
            i_step = int(STEP_BASE_S * RATE) + int(np.random.default_rng(90000 + seed).integers(PERIOD))
            p = replace(p, step_at_s=i_step / RATE, step_rad=step)
        t, angle, truth = generate(p)
        path = os.path.join(work, f"{tr.name}-{seed}.csv")
        write_recording(path, Recording(t, angle, truth))
        res = {}
        for r in names:
            res[r] = run_track(hostsim, path, r, sigma, tr.est_opts, K_)
        if seed == 0:
            for r in NUM_ROWS:
                if r in avail:
                    res[r] = run_track(hostsim, path, r, sigma, tr.est_opts, K_)
        os.unlink(path)
        ev = [i_step + k * PERIOD for k in STEP_EVAL_PERIODS] if tr.step else evals
        out = {}
        if tr.unstable:
            av = alpha_v_true(p, t)
            rails = at_rails(angle)
            i_rails = int(np.argmax(rails)) if rails.any() else None
            outside = np.abs(av) > ekf_default_config(2 * np.pi * F0, 1 / RATE, sigma)["alpha_v_max"]
            i_inside = (int(np.argmax(outside)) if outside.any() else n) - 1
        for r, (est, st, _) in res.items():
            err = est["alpha_r"] - truth[:, 0]
            if r in names:
                b = ([bound_span(p, sigma, first_sample(r, i, i_step, K_), i) for i in ev] if tr.step
                     else bounds[r])
                z = [err[i] / bb for i, bb in zip(ev, b)]
                delay = None
                if tr.step and r in ("ekf", "ekf-q31"):
                    # the alarm drops valid for one period: the first drop after the step
                    drop = np.nonzero((est["valid"][i_step:] == 0))[0]
                    delay = float(drop[0]) / PERIOD if len(drop) else None
                fv = np.nonzero(est["valid"] > 0)[0]
                out[r] = {"z": z, "valid": [int(est["valid"][i] > 0) for i in ev], "stats": st,
                          "bounds": b, "delay": delay,
                          "first_valid_s": float(fv[0]) / RATE if len(fv) else None}
                if tr.unstable and r.startswith("ekf"):
                    # RANGE (parked) from the flags column; a fixed-point row stops at the rails first
                    pk = parked_at(est)
                    fixed = r.endswith("-q31")
                    lost = pk if pk is not None else (i_rails if fixed else None)
                    out[r].update(
                        range_at=pk, range_alpha_v=abs(float(av[pk])) if pk is not None else None,
                        rails_at=i_rails if fixed else None,
                        rails_alpha_v=abs(float(av[i_rails])) if fixed and i_rails is not None else None,
                        lost_at=lost, last_valid=int(fv[-1]) if len(fv) else None,
                        valid_off_after=bool(lost is not None and not np.any(est["valid"][lost:] > 0)),
                        processed=(pk + 1 if pk is not None else (i_rails if fixed and i_rails else n)))
            if seed == 0:
                num = track_numerics(r, est, angle, tr.est_opts.get("xi", 0.0), sigma, p,
                                     i_step if tr.step else ev[0],
                                     ev[-1] if tr.unstable else None, eq, K_,
                                     i_inside if tr.unstable else None)
                if num:
                    out.setdefault(r, {})["num"] = num
                if tr.unstable and r == "ekf":
                    bt = np.arange(ekf_block_len(2 * np.pi * F0, 1 / RATE, eq) + 1,
                                   min(n, ev[-1] + 200), 10)
                    out["_series"] = {
                        "t": t, "alpha_v": av, "err": {q: res[q][0]["alpha_r"] - truth[:, 0]
                                                       for q in ("ekf", "ekf-q31") if q in res},
                        "valid": {q: res[q][0]["valid"] > 0 for q in ("ekf", "ekf-q31") if q in res},
                        "bound_t": bt / RATE,
                        "bound": [bound_span(p, sigma, 0, i) for i in bt], "evals": ev}
        return out

    acc = {r: [] for r in list(names) + list(NUM_ROWS)}
    series = None
    with ThreadPoolExecutor(max_workers=2) as pool:
        for out in pool.map(one_seed, range(nseeds)):
            if "_series" in out:
                series = out.pop("_series")
            for r, v in out.items():
                acc[r].append(v)

    rows = []
    alarms = {}
    for r in names + [r for r in NUM_ROWS if r in avail]:
        res = acc[r]
        row = {"scenario": tr.name, "what": tr.what, "estimator": r, "family": "track",
               "bound_kind": bound_kind(r, tr.step, K_, n), "eval_labels": labels,
               "target": tr.target if r in ("ekf", "ekf-q31") else None}
        num = next((v["num"] for v in res if "num" in v), None)
        if num:
            row.update(num)
        if r in names:
            z = np.array([v["z"] for v in res])                 # seeds x evals
            ms = np.mean(z * z, axis=0)
            per = []
            for e, m in enumerate(ms):
                lo, hi = chi2_interval(float(m), z.shape[0])
                per.append({"at": labels[e], "eff": float(np.sqrt(m)), "lo": lo, "hi": hi,
                            "bound": float(np.mean([v["bounds"][e] for v in res]))})
                if tr.unstable and not tr.step:   # w known (three parameters), for comparison
                    i = evals[e]
                    k = i + 1 - first_sample(r, i, 0, K_)
                    per[-1]["bound3"] = crb_alpha_r(sigma, k, 1 / RATE, true_w(p0, 0.0), p0.xi, eq)
            if memory_of(r, K_) is None:   # every evaluation time must meet the target: the worst
                judged = [q for q, t in zip(per, labels) if tr.step or float(t[:-2]) >= tr.verdict_from]
                worst = max(judged, key=lambda q: q["eff"])
                row.update(eff=worst["eff"], eff_lo=worst["lo"], eff_hi=worst["hi"], n=z.shape[0],
                           bound=worst["bound"], worst_at=worst["at"])
            else:                # pooled over the times: independent when further apart than
                m = float(np.mean(z * z))          # the memory, else the interval of one time
                ev_idx = ([k * PERIOD for k in STEP_EVAL_PERIODS] if tr.step else evals)
                apart = len(ev_idx) < 2 or min(np.diff(ev_idx)) >= memory_of(r, K_)
                lo, hi = chi2_interval(m, z.size if apart else z.shape[0])
                row.update(eff=float(np.sqrt(m)), eff_lo=lo, eff_hi=hi,
                           n=int(z.size if apart else z.shape[0]),
                           bound=float(np.mean([q["bound"] for q in per])))
                if not apart:
                    row["pooled_overlap"] = True
            row["per_eval"] = per
            row["bias"] = float(np.mean(z))
            row["valid_frac"] = float(np.mean([v["valid"] for v in res]))
            fvs = [v["first_valid_s"] for v in res if v.get("first_valid_s") is not None]
            row["first_valid_s_median"] = float(np.median(fvs)) if fvs else None
            row["rms"] = row["eff"] * row["bound"]
            if row["target"] is not None:
                row["pass"] = bool(row["eff"] <= row["target"])
            if tr.unstable and r.startswith("ekf"):
                row["range"] = range_summary(res)
            sts = [v["stats"] for v in res if v.get("stats")]
            if sts:
                row["steps_total"] = int(sum(s["steps"] for s in sts))
                row["divergences_total"] = int(sum(s["divergences"] for s in sts))
                row["acquired_frac"] = float(np.mean([s["acquired"] for s in sts]))
                # samples the filter ran on (unstable: up to its park, or to the rails)
                ns = sum(v.get("processed", n) for v in res if v.get("stats"))
                alarms[r] = {"alarms": row["steps_total"], "samples": int(ns),
                             "runs": len(sts), "divergences": row["divergences_total"]}
                if "range_exits" in sts[0] and row.get("range") is not None:
                    row["range"]["range_exits_per_run"] = sum(s["range_exits"] for s in sts) / len(sts)
                    row["range"]["parked_at_end_frac"] = float(np.mean([s["parked"] for s in sts]))
                if tr.step:
                    d = [v["delay"] for v in res if v.get("delay") is not None]
                    row["detected_frac"] = len(d) / len(res)
                    row["delay_periods_median"] = float(np.median(d)) if d else None
                    row["alarms_per_run"] = row["steps_total"] / len(sts)
            if r == "kf":
                row["note"] = (f"default: q_r = q_v = sigma^2 (2/M)^2, M = {KF_MEMORY // PERIOD} "
                               f"periods = {KF_MEMORY} samples; bound of min(M, samples seen)")
            if r == "kf-q0":
                row["note"] = "Q = 0, w fixed at nominal; bound of all samples seen (w unknown)"
            if r.startswith("ekf-qw"):
                row["note"] = (f"ekf with q_w = ({QW_DEFAULT * (10 if '*' in r else 0.1):g} w0)^2 "
                               f"per sample (the default: {QW_DEFAULT:g})")
        else:
            row.update(eff=None, n=0, bound=num["num_bound"] if num else None)
        rows.append(row)
        if row.get("eff") is not None:
            log(f"  {tr.name:18s} {r:10s} eff {row['eff']:.3f} [{row['eff_lo']:.3f}, {row['eff_hi']:.3f}]"
                + (f" target {row['target']:.2f} {'PASS' if row['pass'] else 'MISS'}"
                   if row["target"] else "")
                + "  (" + ", ".join(f"{q['at']}: {q['eff']:.3f}" for q in row["per_eval"]) + ")")
        if row.get("range"):
            log(f"  {tr.name:18s} {r:10s} " + range_text(r, row["range"]))
        if num:
            log(f"  {tr.name:18s} {r:10s} numerical error {num['num_ratio']:.2e} of the bound")
    if series is not None and rows:
        rows[0]["_series"] = series
    return rows, (alarms if not tr.step else {}), step


def range_text(name, g):
    """One sentence on the range exit of an ekf row (unstable equilibrium)."""
    parts = []
    if g.get("range_at_s_median") is not None:
        parts.append(f"RANGE (parked) first at {g['range_at_s_median']:.3f} s (median; "
                     f"{g['range_at_s_min']:.3f} to {g['range_at_s_max']:.3f} s) in "
                     f"{100 * g['range_frac']:.0f} % of runs, |true alpha_v| there "
                     f"{g['range_alpha_v_median']:.3g} rad")
    else:
        parts.append("no RANGE (not parked) in any run")
    if g.get("rails_at_s_median") is not None:
        parts.append(f"input at the 24-bit ADC rails from {g['rails_at_s_median']:.3f} s (median, "
                     f"|true alpha_v| {g['rails_alpha_v_median']:.3g} rad): those samples are "
                     "rejected by the app (no estimate, valid 0)")
    if g.get("last_valid_s_median") is not None:
        parts.append(f"last valid sample {g['last_valid_s_median']:.3f} s (median)")
    parts.append(f"valid 0 from then to the end of the record in {100 * g['valid_off_after_frac']:.0f} % "
                 "of runs")
    if g.get("range_exits_per_run") is not None:
        parts.append(f"plumb-hostsim --stats: range_exits {g['range_exits_per_run']:.2f} per run, "
                     f"parked at the end in {100 * g['parked_at_end_frac']:.0f} % of runs")
    return "; ".join(parts) + "."


def poisson_interval(k, level=0.95):
    a = (1 - level) / 2
    lo = 0.0 if k == 0 else stats.chi2.ppf(a, 2 * k) / 2
    hi = stats.chi2.ppf(1 - a, 2 * k + 2) / 2
    return lo, hi


def false_alarms(all_alarms):
    """Per row: alarms per 1e5 step-free samples, 95 % Poisson interval."""
    out = []
    for r in ("ekf", "ekf-q31"):
        a = [v[r] for v in all_alarms if r in v]
        if not a:
            continue
        k = sum(x["alarms"] for x in a)
        ns = sum(x["samples"] for x in a)
        lo, hi = poisson_interval(k)
        rate = k / ns * 1e5
        out.append({"estimator": r, "alarms": k, "samples": ns, "per_1e5": rate,
                    "lo": lo / ns * 1e5, "hi": hi / ns * 1e5,
                    "divergences": sum(x["divergences"] for x in a), "target": FALSE_ALARM_TARGET,
                    "pass": rate <= FALSE_ALARM_TARGET})
    return out


def bench_cal(hostsim, work, nseeds, avail, log=print):
    """ADALINE calibration: NLMS on the truth over a calibration recording of
    the instrument (true w CAL_W_PCT % above nominal), weights frozen by the
    stopping rule, then a second recording of the same instrument with w
    drifted by d %. plumb-hostsim offline cannot load trained weights, so the
    two recordings run as one file (calibration first); the test part is
    scored from its K-th sample on (the window then holds test samples only).
    Untrained adaline and ekf run on the test recording alone."""
    n_tr, n_te = int(CAL_TRAIN_S * RATE), int(CAL_TEST_S * RATE)
    sigma = SIGMA
    rows_avail = [r for r in ("adaline-trained", "adaline", "ekf") if r == "adaline-trained" or r in avail]
    w_test = {d: (1 + CAL_W_PCT / 100) * (1 + d / 100) for d in CAL_DRIFTS}
    ends = np.arange(TRACK_K - 1, n_te, TRACK_K)
    ekf_ev = [int(round(c * RATE)) - 1 for c in CHECKPOINTS_S if VERDICT_FROM_S <= c <= CAL_TEST_S]

    def one_seed(seed):
        ptr = replace(BASE, duration_s=CAL_TRAIN_S, omega_offset_pct=CAL_W_PCT, seed=31000 + seed)
        t1, a1, tr1 = generate(ptr)
        res = {}
        for d in CAL_DRIFTS:
            pte = replace(BASE, duration_s=CAL_TEST_S, omega_offset_pct=(w_test[d] - 1) * 100,
                          phase_deg=110.0, alpha_r=1.2e-3, seed=51000 + seed)
            t2, a2, tr2 = generate(pte)
            both = os.path.join(work, f"cal-{seed}-{d}.csv")
            write_recording(both, Recording(np.arange(n_tr + n_te) / RATE, np.concatenate([a1, a2]),
                                            np.vstack([tr1, tr2])))
            test = os.path.join(work, f"cal-{seed}-{d}-test.csv")
            write_recording(test, Recording(t2, a2, tr2))
            out = {}
            for r in rows_avail:
                est, st, upd = run_track(hostsim, both if r == "adaline-trained" else test, r, sigma, {})
                if r == "adaline-trained":
                    err = est["alpha_r"][n_tr:] - tr2[:, 0]
                    out[r] = {"z": (err[ends] / np.array([bound_span(pte, sigma, i - TRACK_K + 1, i)
                                                          for i in ends])).tolist(),
                              "updates": upd, "stopped_in_cal": upd is not None and
                              upd + TRACK_K - 1 < n_tr}
                elif r == "adaline":
                    err = est["alpha_r"] - tr2[:, 0]
                    out[r] = {"z": (err[ends] / np.array([bound_span(pte, sigma, i - TRACK_K + 1, i)
                                                          for i in ends])).tolist()}
                else:
                    err = est["alpha_r"] - tr2[:, 0]
                    out[r] = {"z": [err[i] / bound_span(pte, sigma, 0, i) for i in ekf_ev]}
            os.unlink(both)
            os.unlink(test)
            res[d] = out
        return res

    acc = {d: {r: [] for r in rows_avail} for d in CAL_DRIFTS}
    with ThreadPoolExecutor(max_workers=2) as pool:
        for res in pool.map(one_seed, range(nseeds)):
            for d, out in res.items():
                for r, v in out.items():
                    acc[d][r].append(v)
    rows = []
    for d in CAL_DRIFTS:
        for r in rows_avail:
            res = acc[d][r]
            z = np.array([v["z"] for v in res])
            if r == "ekf":
                ms = np.mean(z * z, axis=0)
                e = int(np.argmax(ms))
                m, nn = float(ms[e]), z.shape[0]
            else:
                m, nn = float(np.mean(z * z)), z.size
            lo, hi = chi2_interval(m, nn)
            row = {"scenario": CAL_NAME, "family": "cal", "drift_pct": d, "estimator": r,
                   "what": f"test w {d:g} % from the calibration's ({CAL_W_PCT:g} % above nominal)",
                   "eff": float(np.sqrt(m)), "eff_lo": lo, "eff_hi": hi, "n": nn,
                   "bias": float(np.mean(z)), "target": None,
                   "bound_kind": "all samples seen (test recording)" if r == "ekf" else f"window K = {TRACK_K}"}
            if r == "adaline-trained":
                row["updates_median"] = float(np.median([v["updates"] or 0 for v in res]))
                row["stopped_in_cal_frac"] = float(np.mean([v["stopped_in_cal"] for v in res]))
            rows.append(row)
            log(f"  {CAL_NAME} drift {d:4g} % {r:16s} eff {row['eff']:.3f} [{lo:.3f}, {hi:.3f}]")
    return rows


def cal_verdict(rows):
    tr = {r["drift_pct"]: r for r in rows if r["estimator"] == "adaline-trained"}
    un = {r["drift_pct"]: r for r in rows if r["estimator"] == "adaline"}
    ok = [d for d in CAL_DRIFTS if d in tr and tr[d]["eff"] <= CAL_ENOUGH]
    lines = []
    if not tr:
        return ""
    if 0.0 not in ok:
        lines.append(f"Frozen trained weights are not enough even on a fresh recording at the "
                     f"calibration's own w: efficiency {tr[0.0]['eff']:.2f} > {CAL_ENOUGH} "
                     f"(untrained: {un[0.0]['eff']:.2f}).")
    else:
        bad = [d for d in CAL_DRIFTS if d not in ok and d > 0]
        last = max(d for d in ok)
        lines.append(f"Frozen trained weights stay within {CAL_ENOUGH} of the bound up to a w drift of "
                     f"{last:g} % since calibration (efficiency {tr[last]['eff']:.2f})" +
                     (f"; at {bad[0]:g} % they reach {tr[bad[0]]['eff']:.2f}, at {CAL_DRIFTS[-1]:g} % "
                      f"{tr[CAL_DRIFTS[-1]]['eff']:.2f} (untrained there: {un[CAL_DRIFTS[-1]]['eff']:.2f})"
                      if bad else "") + ".")
    return " ".join(lines)


def fmt(v, f=".3f"):
    return "-" if v is None else format(v, f)


def markdown(rows, tp, meta):
    lines = [
        "# plumb accuracy benchmark",
        "",
        f"{meta['when']}; {meta['rate']} Hz, w = 2 pi {F0} rad/s, sigma = {SIGMA} rad, "
        f"K = {K} (one period) unless noted, alpha_r = 1e-3 rad, A = 1e-3 rad. Bound: "
        "Cramer-Rao bound of alpha_r for the window, w known (bound4: w unknown too). "
        "Efficiency = RMS error / bound over disjoint windows (independent), 95 % chi-square "
        "interval. Numerical error: float32 firmware vs float64 reference on the same samples "
        "(first seed, first 20000 samples), RMS, in bounds. A Kalman filter efficiency below 1 "
        "means its memory is longer than the window the bound is for.",
        "",
        "| scenario | estimator | RMS err, rad | bound, rad | bound4, rad | efficiency [95 %] | "
        "target | settling, s | float32 err / bound (target <= 0.1) | n |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['estimator']} | {fmt(r['rms'], '.3g')} | {r['bound']:.3g} | "
            f"{fmt(r.get('bound4'), '.3g')} | {r['eff']:.3f} [{r['eff_lo']:.3f}, {r['eff_hi']:.3f}] | "
            f"{'<= ' + format(r['target'], '.2f') if r['target'] else '-'} | {fmt(r.get('settle_s'), '.2f')} | "
            f"{fmt(r.get('num_ratio'), '.2e')} | {r['n']} |")
    lines += ["", "Scenarios: " + "; ".join(f"**{s.name}**: {s.what}" for s in SCENARIOS) + "."]
    notes = sorted({f"{r['estimator']}: {r['note']}" for r in rows if r.get("note")})
    lines += ["", "Notes: " + "; ".join(notes) + "."]
    if tp:
        lines += [
            "", "## Throughput (K = 1000, estimator loop of plumb-hostsim offline, Release)", "",
            f"{tp['samples']} samples, {tp['reps']} interleaved repetitions, best and median.",
            "", "| what | best, samples/s | median, samples/s | target |", "|---|---|---|---|",
            f"| kf | {tp['kf']['best']:.3g} | {tp['kf']['median']:.3g} | >= 1e6 |",
            f"| lsq | {tp['lsq']['best']:.3g} | {tp['lsq']['median']:.3g} | >= 1e6 |",
            f"| adaline (untrained) | {tp['adaline']['best']:.3g} | {tp['adaline']['median']:.3g} | - |",
            f"| scipy.signal.lfilter, 3 FIR of 1000 taps | {tp['lfilter']['best']:.3g} | "
            f"{tp['lfilter']['median']:.3g} | - |",
            f"| lsq / lfilter | {tp['ratio_lsq_lfilter']['best']:.2f} | "
            f"{tp['ratio_lsq_lfilter']['median']:.2f} | >= 2 |",
            f"| lsq end to end (parse + run + write CSV) | {tp['end_to_end_lsq']['best']:.3g} | "
            f"{tp['end_to_end_lsq']['median']:.3g} | - |",
            "", "Per-repetition lsq / lfilter ratios: " +
            ", ".join(f"{v:.2f}" for v in tp["ratio_lsq_lfilter"]["per_rep"]) + ".",
        ]
    return "\n".join(lines) + "\n"


def unstable_text(rows):
    """The method of track-unstable, for the output."""
    tr = next(t for t in TRACKS if t.name == "track-unstable")
    b = ekf_block_len(2 * np.pi * F0, 1 / RATE, "unstable")
    fv = next((r.get("first_valid_s_median") for r in rows
               if r["scenario"] == tr.name and r["estimator"] == "ekf"), None)
    vmax = ekf_default_config(2 * np.pi * F0, 1 / RATE, SIGMA)["alpha_v_max"]
    return (f"**track-unstable**: {tr.duration_s:g} s records (unstable equilibrium, hyperbolic "
            "solution), true w 2 % above the nominal the estimators are given, A = "
            f"{tr.params['amp']:g} rad; all rows told `--equilibrium unstable`; lsq K = {tr.window}; "
            "kf in its unstable form with its default memory (longer than the record: all samples "
            "seen). The state stays inside the linear model's interval (alpha_v_max = "
            f"{vmax:g} rad) for about 1 s only, so the error is measured at t = "
            + ", ".join(f"{c:g}" for c in tr.checkpoints) + " s, every one judged (target "
            f"{tr.target:g}: the issue gives none here, so its target for w off). The ekf first holds w for one warm-up block ({b} samples, one "
            "e-folding time 1/w0 instead of a period) and acquires, so it is valid from "
            f"{fmt(fv, '.2f')} s (median). Bound: the four-parameter bound of the hyperbolic model (columns 1, "
            "ch(w1 t) e^(-xi t), sh(w1 t) e^(-xi t) and d alpha / d w, at the true w and "
            "amplitudes) of the samples the row rests on. The record runs past the interval: "
            "the ekf then parks (RANGE, valid 0, alpha_r held; ekf.h \"Range\"), read off "
            "plumb-hostsim's flags column (out_of_range to the end); the fixed-point row's "
            "24-bit codes (LSB 1e-8 rad) reach the rails at about 0.084 rad first, and the app "
            "rejects those samples (no estimate, valid 0)." + w_known_text(rows))


def w_known_text(rows):
    """Why an efficiency can be below 1 early in track-unstable."""
    r = next((r for r in rows if r["scenario"] == "track-unstable" and r["estimator"] == "ekf"
              and r.get("per_eval")), None)
    if r is None or "bound3" not in r["per_eval"][0]:
        return ""
    ratios = ", ".join(f"{q['bound3'] / q['bound']:.2f} at {q['at']}" for q in r["per_eval"])
    return (" While the oscillation is still small (about 10 sigma at 0.4 s) the 2 % error of w "
            "costs less than the noise, so a row that keeps w near w0 can come below the bound "
            "with w unknown, down to the bound with w known (three parameters; all samples seen: "
            f"{ratios} of the w-unknown one).")


def markdown_track(rows, fa, cal, meta):
    """The tracking section (issue 10): efficiency against the target per row,
    false alarms, numerical error against the float64 twins, calibration."""
    if not rows and not cal:
        return ""
    lines = [
        "## Frequency tracking (issue 10)", "",
        f"{TRACK_S:g} s records ({TRACK_S + 1:g} s for the step; track-unstable: see below), "
        f"{meta.get('track_seeds')} seeds "
        f"per scenario; lsq and adaline K = {TRACK_K} (two periods); kf default: q_r = q_v = "
        f"sigma^2 (2/M)^2, M = {KF_MEMORY // PERIOD} periods = {KF_MEMORY} samples; ekf, ekf-q31: "
        "plumb_ekf_config_default. Bound: the Cramer-Rao bound of alpha_r with w unknown "
        "(four-parameter model at the true w) of the samples the estimator rests on: growing memory "
        "(ekf, ekf-q31, kf-q0): all samples seen, after the step all samples since the step; lsq, "
        f"adaline: the window; kf: min(M, samples seen). The error is measured over time, once "
        f"per run, at t = {', '.join(f'{c:g}' for c in CHECKPOINTS_S)} s (the step: "
        f"{' and '.join(str(k) for k in STEP_EVAL_PERIODS)} periods after it); efficiency = RMS over "
        "the runs / bound. Growing memory: the worst of the times from "
        f"{VERDICT_FROM_S:g} s (20 periods) on; the figures at 2.5 s and 5 s (5 and 10 periods, "
        "still acquiring w) are shown but not judged; windowed: pooled over all times "
        "(independent; where the memory is longer than the spacing of the times, the interval "
        "is that of one time). 95 % chi-square interval. PASS: efficiency <= target (the issue's "
        "targets, given for ekf; ekf-q31 is held to the same); * marks a time above the target.",
        "",
        "| scenario | estimator | bound: samples | efficiency at each time | efficiency [95 %] | "
        "target | | bias / bound | valid at the times | valid from (median) |",
        "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        if r.get("eff") is None:
            continue
        per = " / ".join(f"{q['eff']:.2f}" + ("*" if r.get("target") and q["eff"] > r["target"] else "")
                         for q in r["per_eval"])
        at = "/".join(q["at"].replace(" s", "") for q in r["per_eval"])
        at = at + (" s" if "T" not in at else "")
        tgt = f"<= {r['target']:.2f}" if r.get("target") else "-"
        ok = ("PASS" if r["pass"] else "MISS") if "pass" in r else ""
        lines.append(f"| {r['scenario']} | {r['estimator']} | {r['bound_kind']} | {per} (at {at}) | "
                     f"{r['eff']:.3f} [{r['eff_lo']:.3f}, {r['eff_hi']:.3f}] | {tgt} | {ok} | "
                     f"{r['bias']:+.2f} | {100 * r['valid_frac']:.0f} % | "
                     f"{fmt(r.get('first_valid_s_median'), '.2f')} s |")
    lines += ["", "Scenarios: " + "; ".join(f"**{t.name}**: {t.what}" for t in TRACKS) + "."]
    notes = sorted({f"{r['estimator']}: {r['note']}" for r in rows if r.get("note")})
    if notes:
        lines += ["", "Notes: " + "; ".join(notes) + "."]
    un = [r for r in rows if r.get("range")]
    if un:
        lines += ["", unstable_text(rows)]
        for r in un:
            lines.append(f"Range exit ({r['scenario']}), {r['estimator']}: "
                         + range_text(r["estimator"], r["range"]))
    st = [r for r in rows if r["scenario"] == "track-step" and r.get("detected_frac") is not None]
    for r in st:
        lines.append(f"Step ({meta.get('step_rad', 0):.3g} rad), {r['estimator']}: alarms per run "
                     f"{r['alarms_per_run']:.2f}, valid dropped after the step in "
                     f"{100 * r['detected_frac']:.0f} % of runs, median "
                     f"{fmt(r['delay_periods_median'], '.1f')} periods after it.")
    if fa:
        lines += ["", "### False alarms of the step detector (step-free scenarios above)", "",
                  "| estimator | alarms | samples | per 1e5 samples [95 %] | target | | divergences |",
                  "|---|---|---|---|---|---|---|"]
        for f in fa:
            lines.append(f"| {f['estimator']} | {f['alarms']} | {f['samples']} | {f['per_1e5']:.3f} "
                         f"[{f['lo']:.3f}, {f['hi']:.3f}] | <= {f['target']:g} | "
                         f"{'PASS' if f['pass'] else 'MISS'} | {f['divergences']} |")
        lines += ["", "Counted from `plumb-hostsim offline --stats` (`steps`, `divergences`)."]
    num = [r for r in rows if r.get("num_ratio") is not None]
    if num:
        lines += ["", "### Numerical error against the float64 twins (first seed)", "",
                  "Firmware alpha_r minus its float64 twin on the same input (float32-rounded "
                  "samples; fixed point: the same ADC codes, LSB 1e-8 rad) over the samples both mark "
                  "valid from the first evaluation time on; RMS over the bound the row is judged "
                  "against at the end of the record (the strictest). Twins: refs.ekf64 (ekf, "
                  "ekf-q31), refs.kf64 (kf, kf-q31), refs.lsq64 (lsq-q31), each told the "
                  "scenario's equilibrium. track-unstable: up to the last sample inside the linear "
                  "model's interval (|true alpha_v| <= alpha_v_max: kf and lsq have no range "
                  "check, and float32 cannot hold alpha_r beside an alpha_v of tens of rad), over "
                  "the bound at the last judged time; a fixed-point twin gets the samples the app "
                  "feeds the estimator (codes at the rails rejected).", "",
                  "| scenario | estimator | RMS diff / bound | second half only | max diff, rad | "
                  "target | | alarms (twin) |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in num:
            ok = "PASS" if r["num_ratio"] <= NUM_TARGET else "MISS"
            lines.append(f"| {r['scenario']} | {r['estimator']} | {r['num_ratio']:.2e} | "
                         f"{fmt(r.get('num_ratio_late'), '.2e')} | "
                         f"{r['num_max']:.2e} | <= {NUM_TARGET} | {ok} | "
                         f"{'-' if r.get('ref_steps') is None else r['ref_steps']} |")
        for r in num:
            if r.get("ref_range_at") is not None or r.get("fw_range_at") is not None:
                lines.append("")
                lines.append(f"{r['scenario']}, {r['estimator']} (first seed): parked (RANGE) at sample "
                             f"{fmt(r.get('fw_range_at'), 'd')}, its twin at "
                             f"{fmt(r.get('ref_range_at'), 'd')}; valid differs on "
                             f"{r.get('valid_mismatch')} samples"
                             + (f"; input at the ADC rails from sample {r['rails_at']} (the twin "
                                "gets the samples before)" if r.get("rails_at") is not None else "")
                             + ".")
    if cal:
        lines += ["", "### ADALINE calibration (trained once, weights frozen)", "",
                  f"The instrument's w is {CAL_W_PCT:g} % above the nominal the estimators are given. "
                  f"Training: `--train` (NLMS on the truth, mu 0.02) over a {CAL_TRAIN_S:g} s "
                  "calibration recording until the stopping rule freezes the weights; test: a second "
                  f"{CAL_TEST_S:g} s recording of the same instrument (other noise, phase, alpha_r) "
                  "with w drifted by d % since. plumb-hostsim offline has no way to load weights, so "
                  "both recordings run as one file (calibration first) and the test part is scored from "
                  "its K-th sample on; untrained adaline and ekf run on the test recording alone. "
                  f"adaline: window bound (K = {TRACK_K}), disjoint windows; ekf: all samples of the "
                  f"test recording, worst of the times from {VERDICT_FROM_S:g} s on.", "",
                  "| w drift since calibration | adaline-trained [95 %] | adaline untrained | ekf |",
                  "|---|---|---|---|"]
        by = {}
        for r in cal:
            by.setdefault(r["drift_pct"], {})[r["estimator"]] = r
        for d, rr in by.items():
            cell = lambda k: (f"{rr[k]['eff']:.2f} [{rr[k]['eff_lo']:.2f}, {rr[k]['eff_hi']:.2f}]"  # noqa: E731
                              if k in rr else "-")
            lines.append(f"| {d:g} % | {cell('adaline-trained')} | {cell('adaline')} | {cell('ekf')} |")
        tr = [r for r in cal if r["estimator"] == "adaline-trained"]
        if tr:
            lines += ["", f"NLMS updates before the stopping rule (median): "
                          f"{tr[0]['updates_median']:.0f}; stopped inside the calibration recording in "
                          f"{100 * min(r['stopped_in_cal_frac'] for r in tr):.0f} % of runs. "
                      + cal_verdict(cal)]
    return "\n".join(lines) + "\n"


def plot_series(ax, series, rows):
    """track-unstable, first seed over time (log scale): |true alpha_v|, the
    ekf's |alpha_r error| while it runs, the all-samples bound, the interval
    alpha_v_max and the ADC rails, the judged times and the range exit."""
    t = series["t"]
    ax.semilogy(t, np.abs(series["alpha_v"]), "k", lw=1, label="|true alpha_v|")
    for q, col in (("ekf", "C5"), ("ekf-q31", "C6")):
        if q in series["err"]:
            e = np.abs(series["err"][q])
            ok = series["valid"][q]
            ax.semilogy(t[ok], e[ok], ".", ms=1.5, color=col, label=f"|alpha_r error| {q} (valid)")
    ax.semilogy(series["bound_t"], series["bound"], "C3", lw=1.5, label="bound, all samples seen")
    vmax = ekf_default_config(2 * np.pi * F0, 1 / RATE, SIGMA)["alpha_v_max"]
    ax.axhline(vmax, color="C1", ls="--", lw=1, label=f"alpha_v_max {vmax:g} rad")
    ax.axhline(ADC_CLIP_CODE * TRACK_LSB, color="C6", ls=":", lw=1, label="ADC rails (24 bit, LSB 1e-8)")
    for i in series.get("evals", []):
        ax.axvline(t[i], color="0.6", lw=0.8)
    for r in rows:
        g = r.get("range") or {}
        if r["estimator"] == "ekf" and g.get("range_at_s_median") is not None:
            ax.axvline(g["range_at_s_median"], color="C5", ls="--", lw=1,
                       label=f"ekf parks (RANGE), median {g['range_at_s_median']:.3f} s")
        if r["estimator"] == "ekf-q31" and g.get("rails_at_s_median") is not None:
            ax.axvline(g["rails_at_s_median"], color="C6", ls="--", lw=1,
                       label=f"ekf-q31 input at the rails, median {g['rails_at_s_median']:.3f} s")
    ax.set_ylim(1e-9, 1.0)
    ax.set_xlabel("t, s (grey: the judged times)")
    ax.set_ylabel("rad")
    ax.set_title("first run over time: the record leaves the linear model's interval")
    ax.legend(fontsize=6, loc="upper left", ncol=2)


def plot(path, rows, title=None, series=None):
    """Efficiency (with its interval and target, when one is set) and the
    numerical error of every row, one bar each; with `series` (track-unstable)
    a third panel over time (plot_series)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    rows = [r for r in rows if r.get("eff") is not None or r.get("num_ratio") is not None]
    nan = float("nan")
    fig, ax = plt.subplots(3 if series else 2, 1,
                           figsize=(12 if len(rows) > 12 else 8, 12 if series else 8))
    labels = [f"{r['scenario']}\n{r['estimator']}" + (f" {r['drift_pct']:g} %" if "drift_pct" in r else "")
              for r in rows]
    x = np.arange(len(rows))
    eff = np.array([nan if r.get("eff") is None else r["eff"] for r in rows])
    lo = np.nan_to_num(eff - np.array([r.get("eff_lo", nan) for r in rows]))
    hi = np.nan_to_num(np.array([r.get("eff_hi", nan) for r in rows]) - eff)
    colors = [{"lsq": "C0", "adaline": "C1", "kf": "C2", "kf-q0": "C3", "ekf": "C5",
               "ekf-q31": "C6"}.get(r["estimator"], "C4") for r in rows]
    ax[0].bar(x, eff, yerr=[lo, hi], color=colors, capsize=2)
    ax[0].axhline(1.0, color="k", lw=0.8)
    tx = [i for i, r in enumerate(rows) if r.get("target")]
    if tx:
        ax[0].hlines([rows[i]["target"] for i in tx], np.array(tx) - 0.45, np.array(tx) + 0.45,
                     colors="r", lw=1.5, label="target")
        ax[0].legend()
    ax[0].set_yscale("log")
    ax[0].set_ylabel("efficiency (RMS / CRB)")
    ax[0].set_xticks(x, labels, rotation=90, fontsize=6)
    import textwrap
    ax[0].set_title(textwrap.fill(title or "alpha_r efficiency against the Cramer-Rao bound (1 = the limit)",
                                  110), fontsize=9)
    num = np.array([r.get("num_ratio") or np.nan for r in rows])
    ax[1].bar(x, num, color=colors)
    ax[1].axhline(NUM_TARGET, color="r", lw=0.8, ls="--", label="target 0.1")
    if np.isfinite(num).any():
        ax[1].set_yscale("log")
    ax[1].set_ylabel("numerical error / bound")
    ax[1].set_xticks(x, labels, rotation=90, fontsize=6)
    ax[1].legend()
    if series:
        plot_series(ax[2], series, rows)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="plumb-bench",
        description="Accuracy benchmark: efficiency of every estimator against the "
                    "Cramer-Rao bound in every scenario, float32 numerical error, settling "
                    "time, throughput against scipy.signal.lfilter, and the frequency-tracking "
                    "scenarios (ekf: w off, drifting, damped + sin, a step, the unstable equilibrium "
                    "up to its range exit, false alarms, "
                    "fixed point against its float64 twin, ADALINE calibration). Writes "
                    "bench.md, bench.json, bench.png (and bench-<scenario>.png per tracking "
                    "scenario) to --out and prints the tables.",
        epilog="examples:\n  plumb-bench                       # full run (tens of minutes)\n"
               "  plumb-bench --quick --no-throughput   # smoke run\n"
               "  plumb-bench --scenarios track-w2,track-step --track-seeds 50\n"
               "  plumb-bench --scenarios track-unstable --no-throughput   # a few seconds",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(ROOT, "build", "bench"), help="output folder")
    ap.add_argument("--hostsim", help="plumb-hostsim binary (default: the Release build)")
    ap.add_argument("--quick", action="store_true",
                    help="a tenth of the seeds (intervals wider than +-5 %%; tracking: +-30 %%)")
    names = [s.name for s in SCENARIOS] + [t.name for t in TRACKS] + [CAL_NAME]
    ap.add_argument("--scenarios", help="comma-separated subset of: " + ", ".join(names))
    ap.add_argument("--track-seeds", type=int,
                    help=f"runs per tracking scenario (default {TRACK_SEEDS}, --quick a tenth)")
    ap.add_argument("--cal-seeds", type=int,
                    help=f"runs of the ADALINE calibration (default {CAL_SEEDS}, --quick a tenth)")
    ap.add_argument("--no-throughput", action="store_true", help="skip the throughput part")
    from .busio import add_version
    add_version(ap)
    a = ap.parse_args(argv)
    try:
        hostsim = find_hostsim(a.hostsim)
    except FileNotFoundError as e:
        print(f"plumb-bench: {e}", file=sys.stderr)
        return 1
    chosen, tracks, cal = SCENARIOS, TRACKS, True
    if a.scenarios:
        want = a.scenarios.split(",")
        unknown = [w for w in want if w not in names]
        if unknown:
            ap.error(f"unknown scenario(s): {', '.join(unknown)}")
        chosen = [s for s in SCENARIOS if s.name in want]
        tracks = [t for t in TRACKS if t.name in want]
        cal = CAL_NAME in want
    scale = 0.1 if a.quick else 1.0
    track_seeds = a.track_seeds or max(3, int(round(TRACK_SEEDS * scale)))
    cal_seeds = a.cal_seeds or max(2, int(round(CAL_SEEDS * scale)))
    os.makedirs(a.out, exist_ok=True)
    rows, trows, crows, alarms = [], [], [], []
    tp = None
    step_rad = None
    t_start = time.perf_counter()
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    with tempfile.TemporaryDirectory(prefix="plumb-bench-") as work:
        try:
            for sc in chosen:
                log(f"scenario {sc.name} ...")
                rows += bench_scenario(hostsim, sc, work, scale, log=log)
                if sc.name == "ideal":
                    rows.append(bench_kf_q0(hostsim, work, 100 if a.quick else 1000, log=log))
            avail = set()
            if tracks or cal:
                log("tracking estimators available ...")
                avail = probe(hostsim, work, ("ekf", "ekf-q31", "kf-q31", "lsq-q31", "adaline"), log=log)
                avail |= {"kf", "kf-q0", "lsq"}
            for tr in tracks:
                log(f"scenario {tr.name} ({track_seeds} runs) ...")
                r, al, st = bench_track(hostsim, tr, work, track_seeds, avail, log=log)
                trows += r
                if al:
                    alarms.append(al)
                if tr.step:
                    step_rad = st
            if cal:
                log(f"scenario {CAL_NAME} ({cal_seeds} runs per drift) ...")
                crows = bench_cal(hostsim, work, cal_seeds, avail, log=log)
            if not a.no_throughput:
                log("throughput ...")
                tp = throughput(hostsim, work, 100_000 if a.quick else 300_000, log=log)
        except (RuntimeError, OSError) as e:
            print(f"plumb-bench: {e}", file=sys.stderr)
            return 1
    elapsed = time.perf_counter() - t_start
    series = {r["scenario"]: r.pop("_series") for r in trows if "_series" in r}
    fa = false_alarms(alarms)
    meta = {"when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "rate": RATE,
            "hostsim": hostsim, "quick": a.quick, "track_seeds": track_seeds,
            "cal_seeds": cal_seeds, "step_rad": step_rad, "duration_s": elapsed}
    md = markdown(rows, tp, meta) if rows or tp else "# plumb accuracy benchmark\n"
    md += "\n" + markdown_track(trows, fa, crows, meta) if (trows or crows) else ""
    md += f"\nRun time: {elapsed:.0f} s ({'quick' if a.quick else 'full'}).\n"
    with open(os.path.join(a.out, "bench.md"), "w") as f:
        f.write(md)
    with open(os.path.join(a.out, "bench.json"), "w") as f:
        json.dump({"meta": meta, "rows": rows, "track_rows": trows, "false_alarms": fa,
                   "calibration": crows, "throughput": tp}, f, indent=2, default=float)
    pngs = []
    if rows:
        plot(os.path.join(a.out, "bench.png"), rows)
        pngs.append("bench.png")
    for tr in tracks:
        sel = [r for r in trows if r["scenario"] == tr.name]
        if sel:
            plot(os.path.join(a.out, f"bench-{tr.name}.png"), sel,
                 f"{tr.name}: {tr.what} (efficiency against the bound of the samples used)",
                 series.get(tr.name))
            pngs.append(f"bench-{tr.name}.png")
    if crows:
        plot(os.path.join(a.out, f"bench-{CAL_NAME}.png"), crows,
             "ADALINE trained once, tested on a recording with w drifted by d %")
        pngs.append(f"bench-{CAL_NAME}.png")
    print(md)
    print(f"written: {a.out}/bench.md, bench.json, " + ", ".join(pngs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
