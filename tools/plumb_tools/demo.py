"""plumb-demo: the main job. Replays a recording through all three estimators
in the host simulator, prints a summary and writes a plot."""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from .hostsim import ROOT, find_hostsim, run_offline
from .recording import read_estimates, read_recording

ESTIMATORS = ("kf", "lsq", "adaline")


def summarise(rec, ests, scale, null):
    rows = []
    for name, e in ests.items():
        v = e["valid"] > 0
        row = {"estimator": name, "alpha_r": float(e["alpha_r"][-1]),
               "accel": float(e["accel_mps2"][-1]), "valid_from_s": None,
               "rms_err": None, "final_err": None}
        if v.any():
            row["valid_from_s"] = float(e["t_s"][np.argmax(v)] - e["t_s"][0])
        if rec.truth is not None and v.any():
            err = e["alpha_r"][v] - rec.truth[v, 0]
            row["rms_err"] = float(np.sqrt(np.mean(err ** 2)))
            row["final_err"] = float(e["alpha_r"][-1] - rec.truth[-1, 0])
        rows.append(row)
    return rows


def plot(path, rec, ests, title):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(3, 1, figsize=(10, 8), sharex=True)
    t = rec.t - rec.t[0]
    ax[0].plot(t, rec.angle * 1e3, lw=0.5, color="0.6", label="angle sensor")
    if rec.truth is not None:
        ax[0].plot(t, rec.truth[:, 0] * 1e3, "k--", lw=1, label="true alpha_r")
    for name, e in ests.items():
        v = e["valid"] > 0
        ax[0].plot(t[v], e["alpha_r"][v] * 1e3, lw=1, label=name)
        if rec.truth is not None:
            ax[1].plot(t[v], (e["alpha_r"][v] - rec.truth[v, 0]) * 1e6, lw=0.8, label=name)
            amp = np.hypot(e["alpha_c"][v], e["alpha_s"][v])
            ax[2].plot(t[v], amp * 1e3, lw=0.8, label=name)
    if rec.truth is not None:
        ax[2].plot(t, np.hypot(rec.truth[:, 1], rec.truth[:, 2]) * 1e3, "k--", lw=1, label="truth")
    ax[0].set_ylabel("alpha_r, mrad")
    ax[1].set_ylabel("alpha_r error, urad")
    ax[2].set_ylabel("oscillation amplitude, mrad")
    ax[2].set_xlabel("time, s")
    for a in ax:
        a.grid(alpha=0.3)
        a.legend(fontsize=8, loc="upper right")
    ax[0].set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(
        prog="plumb-demo",
        description="Replay a recording through the host simulator with each estimator "
                    "(kf, lsq, adaline), print the final alpha_r and acceleration per "
                    "estimator with their error against the truth columns, and write a PNG.",
        epilog="example: plumb-demo --input data/demo.csv --out build/demo")
    ap.add_argument("--input", default=os.path.join(ROOT, "data", "demo.csv"),
                    help="recording CSV (default: the bundled data/demo.csv)")
    ap.add_argument("--meta", help="parameters JSON from plumb-gen --meta (default: INPUT "
                                   "with .json); gives omega_hz and sigma")
    ap.add_argument("--omega-hz", type=float, help="override the natural frequency, Hz")
    ap.add_argument("--sigma", type=float, help="override the sensor noise, rad")
    ap.add_argument("--scale", type=float, default=9.80665, help="S, m/s^2 per rad (default g)")
    ap.add_argument("--null", type=float, default=0.0, help="alpha_0, rad (default 0)")
    ap.add_argument("--out", default=os.path.join(ROOT, "build", "demo"),
                    help="output folder for estimates and the plot (default build/demo)")
    ap.add_argument("--hostsim", help="plumb-hostsim binary (default: the build tree's)")
    a = ap.parse_args(argv)
    try:
        meta_path = a.meta or os.path.splitext(a.input)[0] + ".json"
        meta = {}
        if os.path.exists(meta_path):
            with open(meta_path) as f:
                meta = json.load(f)
        omega = a.omega_hz or meta.get("params", {}).get("omega_hz")
        sigma = a.sigma or meta.get("sigma_effective")
        if omega is None or sigma is None:
            ap.error(f"no {meta_path}: give --omega-hz and --sigma")
        hostsim = find_hostsim(a.hostsim)
        os.makedirs(a.out, exist_ok=True)
        rec = read_recording(a.input)
        ests = {}
        for name in ESTIMATORS:
            out = os.path.join(a.out, f"est_{name}.csv")
            run_offline(hostsim, a.input, out, name, omega, sigma, scale=a.scale, null=a.null)
            ests[name] = read_estimates(out)
    except (OSError, RuntimeError, ValueError) as e:
        print(f"plumb-demo: {e}", file=sys.stderr)
        return 1
    rows = summarise(rec, ests, a.scale, a.null)
    n = len(rec.t)
    print(f"plumb demo: {a.input}: {n} samples at {1 / rec.dt:.6g} Hz ({n * rec.dt:.3g} s), "
          f"w = 2 pi {omega} rad/s, sigma = {sigma:.3g} rad")
    if rec.truth is not None:
        print(f"true alpha_r at the end: {rec.truth[-1, 0]:.9g} rad "
              f"-> {a.scale * (rec.truth[-1, 0] - a.null):.9g} m/s^2")
    print(f"{'estimator':10s} {'final alpha_r, rad':>19s} {'accel, m/s^2':>14s} "
          f"{'valid after':>11s} {'final err, rad':>14s} {'RMS err (valid)':>15s}")
    for r in rows:
        fmt = lambda v, f: "-" if v is None else format(v, f)  # noqa: E731
        print(f"{r['estimator']:10s} {r['alpha_r']:19.9g} {r['accel']:14.9g} "
              f"{fmt(r['valid_from_s'], '10.3f') + 's':>11s} {fmt(r['final_err'], '14.3g'):>14s} "
              f"{fmt(r['rms_err'], '15.3g'):>15s}")
    png = os.path.join(a.out, "demo.png")
    plot(png, rec, ests, f"plumb demo: {os.path.basename(a.input)}")
    with open(os.path.join(a.out, "summary.json"), "w") as f:
        json.dump(rows, f, indent=2)
    print(f"plot: {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
