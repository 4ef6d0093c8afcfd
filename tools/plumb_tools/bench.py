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
from .model import (SignalParams, crb_alpha_r, crb_alpha_r_4p, effective_sigma, from_amplitudes,
                    generate, lsq_coefficients, w1_of)
from .recording import Recording, read_estimates, write_recording
from .refs import kf64, lsq64, nlms64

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
    opts = {**opts, **sc.est_opts, "window": sc.window}  # the KF: its default memory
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
        memory = sc.window
        qv = 0.0 if name == "kf-q0" else sigma * sigma * (2.0 / memory) ** 2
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
                row["note"] = ("default Q (memory about K samples): its errors at window ends are "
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


def plot(path, rows):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(2, 1, figsize=(12, 8))
    labels = [f"{r['scenario']}\n{r['estimator']}" for r in rows]
    x = np.arange(len(rows))
    eff = np.array([r["eff"] for r in rows])
    lo = eff - np.array([r["eff_lo"] for r in rows])
    hi = np.array([r["eff_hi"] for r in rows]) - eff
    colors = [{"lsq": "C0", "adaline": "C1", "kf": "C2", "kf-q0": "C3"}.get(r["estimator"], "C4")
              for r in rows]
    ax[0].bar(x, eff, yerr=[lo, hi], color=colors, capsize=2)
    ax[0].axhline(1.0, color="k", lw=0.8)
    ax[0].set_yscale("log")
    ax[0].set_ylabel("efficiency (RMS / CRB)")
    ax[0].set_xticks(x, labels, rotation=90, fontsize=6)
    ax[0].set_title("alpha_r efficiency against the Cramer-Rao bound (1 = the limit)")
    num = np.array([r.get("num_ratio") or np.nan for r in rows])
    ax[1].bar(x, num, color=colors)
    ax[1].axhline(NUM_TARGET, color="r", lw=0.8, ls="--", label="target 0.1")
    ax[1].set_yscale("log")
    ax[1].set_ylabel("float32 error / bound")
    ax[1].set_xticks(x, labels, rotation=90, fontsize=6)
    ax[1].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="plumb-bench",
        description="Accuracy benchmark: efficiency of every estimator against the "
                    "Cramer-Rao bound in every scenario, float32 numerical error, settling "
                    "time, and throughput against scipy.signal.lfilter. Writes bench.md, "
                    "bench.json and bench.png to --out and prints the table.",
        epilog="examples:\n  plumb-bench                       # full run (a few minutes)\n"
               "  plumb-bench --quick --no-throughput   # smoke run",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=os.path.join(ROOT, "build", "bench"), help="output folder")
    ap.add_argument("--hostsim", help="plumb-hostsim binary (default: the Release build)")
    ap.add_argument("--quick", action="store_true",
                    help="a tenth of the seeds (intervals wider than +-5 %%)")
    ap.add_argument("--scenarios", help="comma-separated subset of: " +
                    ", ".join(s.name for s in SCENARIOS))
    ap.add_argument("--no-throughput", action="store_true", help="skip the throughput part")
    a = ap.parse_args(argv)
    try:
        hostsim = find_hostsim(a.hostsim)
    except FileNotFoundError as e:
        print(f"plumb-bench: {e}", file=sys.stderr)
        return 1
    chosen = SCENARIOS
    if a.scenarios:
        want = a.scenarios.split(",")
        unknown = [w for w in want if w not in {s.name for s in SCENARIOS}]
        if unknown:
            ap.error(f"unknown scenario(s): {', '.join(unknown)}")
        chosen = [s for s in SCENARIOS if s.name in want]
    os.makedirs(a.out, exist_ok=True)
    rows = []
    tp = None
    log = lambda s: print(s, file=sys.stderr, flush=True)  # noqa: E731
    with tempfile.TemporaryDirectory(prefix="plumb-bench-") as work:
        try:
            for sc in chosen:
                log(f"scenario {sc.name} ...")
                rows += bench_scenario(hostsim, sc, work, 0.1 if a.quick else 1.0, log=log)
                if sc.name == "ideal":
                    rows.append(bench_kf_q0(hostsim, work, 100 if a.quick else 1000, log=log))
            if not a.no_throughput:
                log("throughput ...")
                tp = throughput(hostsim, work, 100_000 if a.quick else 300_000, log=log)
        except (RuntimeError, OSError) as e:
            print(f"plumb-bench: {e}", file=sys.stderr)
            return 1
    meta = {"when": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "rate": RATE,
            "hostsim": hostsim, "quick": a.quick}
    md = markdown(rows, tp, meta)
    with open(os.path.join(a.out, "bench.md"), "w") as f:
        f.write(md)
    with open(os.path.join(a.out, "bench.json"), "w") as f:
        json.dump({"meta": meta, "rows": rows, "throughput": tp}, f, indent=2, default=float)
    plot(os.path.join(a.out, "bench.png"), rows)
    print(md)
    print(f"written: {a.out}/bench.md, bench.json, bench.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
