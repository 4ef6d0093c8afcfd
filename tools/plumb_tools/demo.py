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


MAX_WINDOW = 4096   # PLUMB_MAX_WINDOW of the build (plumb-hostsim offline --help)
STYLE = {"kf": dict(color="C0", lw=1.0),
         "lsq": dict(color="C1", lw=2.4, alpha=0.75),
         "adaline": dict(color="C2", lw=1.0, ls=(0, (4, 3)))}   # dashed: over lsq when they coincide


def default_window(omega_hz: float, dt: float) -> int:
    """The window plumb-hostsim uses without --window: one period
    (plumb_params_window: floor(1 / (f dt) + 0.5), 4 .. PLUMB_MAX_WINDOW)."""
    k = int(np.floor(1.0 / (omega_hz * dt) + 0.5))
    return min(max(k, 4), MAX_WINDOW)


def growing_bound(t, sigma, w, starts, memory):
    """Cramer-Rao bound (std, w known) of alpha_r from the samples since the
    last of `starts` (indices: the record's start, each step of the truth),
    at most `memory` of them, at every sample; NaN where fewer than 3."""
    n = len(t)
    h = np.column_stack([np.ones(n), np.cos(w * t), np.sin(w * t)])
    prod = np.einsum("ki,kj->kij", h, h)
    cum = np.concatenate([np.zeros((1, 3, 3)), np.cumsum(prod, axis=0)])
    seg = np.zeros(n, dtype=int)
    for s in sorted(starts):
        seg[s:] = s
    idx = np.arange(n)
    first = np.maximum(seg, idx + 1 - memory)
    info = cum[idx + 1] - cum[first]
    out = np.full(n, np.nan)
    ok = idx + 1 - first >= 3
    with np.errstate(all="ignore"):
        inv = np.linalg.pinv(info[ok])
    out[ok] = sigma * np.sqrt(np.abs(inv[:, 0, 0]))
    return out


def coincident(ests, tol):
    """Pairs (a, b, max |alpha_r difference|) of estimators within tol of each
    other wherever both are valid."""
    names, pairs = list(ests), []
    for i, a in enumerate(names):
        for b in names[i + 1:]:
            v = (ests[a]["valid"] > 0) & (ests[b]["valid"] > 0)
            if not v.any():
                continue
            d = float(np.max(np.abs(ests[a]["alpha_r"][v] - ests[b]["alpha_r"][v])))
            if d <= tol:
                pairs.append((a, b, d))
    return pairs


def figure(rec, ests, title, omega_hz, sigma, scale=9.80665, null=0.0):
    """The demo's figure: (fig, {panel name: axes}). Panels: the angle sensor
    with the true alpha_r; alpha_r of each estimator on its own scale, with
    the acceleration (m/s^2) on the right axis; alpha_r's error against its
    Cramer-Rao bound; the oscillation amplitude."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from .bench import kf_memory_periods
    from .model import crb_alpha_r

    fig, axs = plt.subplots(4, 1, figsize=(10, 11.5), sharex=True,
                            gridspec_kw={"height_ratios": [1, 1.3, 1.5, 1]})
    ax = dict(zip(("angle", "alpha_r", "error", "amplitude"), axs))
    t = rec.t - rec.t[0]
    dt, w = rec.dt, 2 * np.pi * omega_hz
    k = default_window(omega_hz, dt)
    bound_k = crb_alpha_r(sigma, k, dt, w)

    a = ax["angle"]
    a.plot(t, rec.angle * 1e3, lw=0.5, color="0.55", label="angle sensor")
    if rec.truth is not None:
        a.plot(t, rec.truth[:, 0] * 1e3, "k--", lw=1, label="true alpha_r")
    a.set_ylabel("angle, mrad")

    a = ax["alpha_r"]
    for name, e in ests.items():
        v = e["valid"] > 0
        a.plot(t, np.where(v, e["alpha_r"], np.nan) * 1e3, label=name, **STYLE.get(name, {}))
    if rec.truth is not None:
        a.plot(t, rec.truth[:, 0] * 1e3, "k--", lw=1, label="truth")
    a.set_ylabel("alpha_r, mrad")
    a.ticklabel_format(axis="y", useOffset=False)
    if scale != 0:
        acc = a.secondary_yaxis("right", functions=(lambda x: scale * (x * 1e-3 - null),
                                                    lambda y: (y / scale + null) * 1e3))
        acc.set_ylabel(f"acceleration, m/s²\n(S = {scale:g} m/s² per rad"
                       + (f", alpha_0 = {null:g} rad)" if null else ")"))
        acc.ticklabel_format(axis="y", useOffset=False)
        ax["accel"] = acc
    notes = [f"{p} and {q} coincide:\nmax |difference| of alpha_r {d:.2g} rad"
             + (" (identical)" if d == 0 else "") + f",\n{q} drawn dashed over {p}"
             for p, q, d in coincident(ests, 0.01 * bound_k)]
    if notes:  # right of the legend, above the lines of the first half
        a.text(0.15, 0.95, "\n".join(notes), transform=a.transAxes, ha="left", va="top",
               fontsize=8, bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="0.7", alpha=0.9))
    ax["notes"] = notes
    if rec.truth is not None:
        for s in np.flatnonzero(np.diff(rec.truth[:, 0]) != 0) + 1:
            a.annotate(f"step of {(rec.truth[s, 0] - rec.truth[s - 1, 0]) * 1e6:+.3g} µrad",
                       (t[s], 0.5), xycoords=("data", "axes fraction"), xytext=(-4, 0),
                       textcoords="offset points", fontsize=8, ha="right", va="center")

    a = ax["error"]
    if rec.truth is not None:
        a.axhspan(-bound_k * 1e6, bound_k * 1e6, color="0.8", alpha=0.7, lw=0,
                  label=f"±1 Cramer-Rao bound, window K = {k} (lsq, adaline): "
                        f"{bound_k * 1e6:.2g} µrad")
        steps = list(np.flatnonzero(np.diff(rec.truth[:, 0]) != 0) + 1)
        if "kf" in ests:
            memory = (kf_memory_periods() or 16) * int(np.floor(1.0 / (omega_hz * dt) + 0.5))
            b = growing_bound(t, sigma, w, [0] + steps, memory)
            v = ests["kf"]["valid"] > 0
            lbl = "±1 Cramer-Rao bound of the kf's samples (since the start or the step)"
            for sgn in (1, -1):
                a.plot(t, np.where(v, sgn * b, np.nan) * 1e6, ls=":", color="C0", lw=1.2,
                       label=lbl if sgn > 0 else None)
        for name, e in ests.items():
            v = e["valid"] > 0
            err = np.where(v, e["alpha_r"] - rec.truth[:, 0], np.nan)
            a.plot(t, err * 1e6, label=f"_{name}",  # named in the legend above
                   **{**STYLE.get(name, {}), "lw": STYLE.get(name, {}).get("lw", 1) * 0.8})
        errs = np.concatenate([np.abs(ests[n]["alpha_r"] - rec.truth[:, 0])[ests[n]["valid"] > 0]
                               for n in ests] + [[0.0]])
        errs = errs[np.isfinite(errs)]
        lin = float(1e6 * 4 * bound_k)          # linear around the bound, log for the transients
        top = max(1.6 * float(errs.max()) * 1e6, 2.5 * lin)
        a.set_yscale("symlog", linthresh=lin, linscale=0.8)
        a.set_ylim(-top, top)
        ticks = [v * m for m in (1, 10, 100, 1000, 1e4) for v in (1, 2, 5)]
        ticks = sorted({0.0} | {sg * v for v in ticks if v <= top for sg in (1, -1)})
        ticks = [v for v in ticks if abs(v) >= 0.5 * lin or v == 0 or abs(v) * 4 < lin]
        a.set_yticks(ticks)
        a.set_yticklabels([f"{v:g}" for v in ticks])
        a.set_ylabel(f"alpha_r error, µrad\n(linear within ±{lin:.2g}, logarithmic beyond)")
    else:
        a.text(0.5, 0.5, "no truth columns in the recording: no error", transform=a.transAxes,
               ha="center")
        a.set_ylabel("alpha_r error")

    a = ax["amplitude"]
    for name, e in ests.items():
        v = e["valid"] > 0
        amp = np.hypot(e["alpha_c"], e["alpha_s"])
        a.plot(t, np.where(v, amp, np.nan) * 1e3, label=name, **STYLE.get(name, {}))
    if rec.truth is not None:
        a.plot(t, np.hypot(rec.truth[:, 1], rec.truth[:, 2]) * 1e3, "k--", lw=1, label="truth")
    a.set_ylabel("oscillation amplitude, mrad")
    a.ticklabel_format(axis="y", useOffset=False)
    a.set_xlabel("sample time, s")
    for key in ("angle", "alpha_r", "error", "amplitude"):
        ax[key].grid(alpha=0.3)
        if key == "error":  # the bounds (the estimators' colours are named above)
            ax[key].legend(fontsize=8, loc="upper left")
        else:
            ax[key].legend(fontsize=8, loc="upper left")
    ax["angle"].set_title(title, fontsize=10)
    fig.tight_layout()
    return fig, ax


def plot(path, rec, ests, title, omega_hz, sigma, scale=9.80665, null=0.0):
    import matplotlib.pyplot as plt
    fig, _ = figure(rec, ests, title, omega_hz, sigma, scale, null)
    try:
        fig.savefig(path, dpi=110)
    finally:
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
    from .busio import add_version
    add_version(ap)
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
    plot(png, rec, ests, f"plumb demo: {os.path.basename(a.input)}: {', '.join(ests)} on "
         f"plumb-hostsim offline, w = 2π·{omega:g} Hz, σ = {sigma:.3g} rad", omega, sigma,
         a.scale, a.null)
    with open(os.path.join(a.out, "summary.json"), "w") as f:
        json.dump(rows, f, indent=2)
    print(f"plot: {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
