"""plumb-plot: plots of a plumb candump log or an estimates CSV, to PNG.

Panels (one per signal): acceleration, alpha_r (with its truth when a
recording with truth columns is given), oscillation amplitude, innovation;
health events (STATUS flags turning on, the estimate becoming valid,
saturation, training starting or stopping, another estimator) are marked on
every panel.

Time is the sample's time, not the time a frame was received: a log's
estimates are placed at their ESTIMATE_INFO sequence number times the
sample period dt, so a delayed or paced link does not shift them against
the truth. Each panel's y scale comes from the valid estimates (a not-valid
start-up is drawn in grey, off scale if it must be).
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np

from .busio import (DBC_PATH, EXIT_USAGE, HEALTH_FLAGS, Protocol, ToolError, add_version, check_node,
                    load_dbc, open_log)
from .logio import is_can_log

SIGNALS = {"accel": "acceleration, m/s²", "alpha_r": "alpha_r, rad",
           "amplitude": "oscillation amplitude, rad", "innovation": "innovation, rad",
           "alpha_c": "alpha_c, rad", "alpha_s": "alpha_s, rad"}
SEQ_MOD = 65536          # ESTIMATE_INFO seq: 16 bits, wraps
DT_ASSUMED = 1e-3        # a log with one estimate and no --rate-hz / --truth
EPILOG = """signals: """ + ", ".join(SIGNALS) + """ (default: accel alpha_r amplitude innovation;
an estimates CSV has no innovation)

time axis: the sample time. A log: ESTIMATE_INFO's sequence number (16 bits,
unwrapped) times dt, with dt from --rate-hz, else the --truth recording's
t_s spacing, else fitted to the log's receive times (the node's own clock:
right for a board or a simulator on its timer, not for a lock-step replay
faster than real time: give --rate-hz or --truth there); the x label says
which. Sample 0 is t = 0, as the first row of the recording replayed. An
estimates CSV: its t_s column.

title: the file, the estimator (ESTIMATE_INFO's estimator, named as in the
DBC; a CSV: --estimator, else an estimator's name in the file name, as
plumb-demo's est_lsq.csv) and the node (a CSV: offline, no node).

examples:
  plumb-plot run.log                          -> run.png
  plumb-plot run.log accel alpha_r -o a.png --node 2
  plumb-plot run.log alpha_r --truth rec.csv  (dt from rec.csv)
  plumb-plot run.log --rate-hz 976.5625       (the board's default rate)
  plumb-plot est.csv alpha_r --truth rec.csv --estimator lsq

exit status: 0 written (NaN or inf estimates are gaps in the lines); 1 a
file cannot be read or written: missing, not a candump log or estimates CSV
(a header without rows, rows narrower or wider than the header), no
estimates of the node, the output's folder missing or not writable; 2 usage
(an unknown signal, --truth without truth columns, --node out of range,
--rate-hz not positive).
"""


def unwrap_seq(seq) -> np.ndarray:
    """16-bit sequence numbers as a running sample count (the first one kept;
    each step taken forward modulo 65536, so a gap of 65536 samples or more
    between two estimates cannot be seen)."""
    s = np.asarray(seq, dtype=np.int64)
    if s.size == 0:
        return s
    steps = np.diff(s) % SEQ_MOD
    return s[0] + np.concatenate([[0], np.cumsum(steps)])


def sample_dt(samples, t_rx, rate_hz=None, truth_dt=None) -> tuple[float, str]:
    """The sample period and where it came from (for the x label)."""
    if rate_hz is not None:
        return 1.0 / rate_hz, "--rate-hz"
    if truth_dt is not None:
        return float(truth_dt), "the truth recording's t_s"
    samples = np.asarray(samples, dtype=float)
    if samples.size >= 2 and samples[-1] > samples[0]:
        slope = float(np.polyfit(samples - samples[0], np.asarray(t_rx) - t_rx[0], 1)[0])
        if slope > 0 and np.isfinite(slope):
            return slope, "fitted to the receive times"
    return DT_ASSUMED, "assumed (give --rate-hz)"


def from_log(path: str, node: int, dbc: str, rate_hz: float | None = None,
             truth_dt: float | None = None):
    """(data, events) of one node's estimates in a CAN log; data["t"] is the
    sample time (seq x dt), data["t_rx"] the receive time (from the first
    estimate), data["meta"] the estimator names, node, dt and its source."""
    p = Protocol(load_dbc(dbc), node)
    names = p.choices("ESTIMATE_INFO", "estimator")
    cols = {k: [] for k in ("rx", "seq", "alpha_r", "accel", "alpha_c", "alpha_s", "innovation",
                            "valid", "training", "estimator")}
    est, osc, raw_events, last_flags = None, None, [], {}
    for m in open_log(path):
        d = p.decode(m)
        if d is None:
            continue
        if d.name == "ESTIMATE":
            est = d.signals
        elif d.name == "OSC_STATE":
            osc = d.signals
        elif d.name == "ESTIMATE_INFO" and est is not None and osc is not None:
            s = d.signals
            i = len(cols["rx"])  # this estimate's index: its events take its sample time
            cols["rx"].append(m.timestamp)
            cols["seq"].append(int(s["seq"]))
            cols["alpha_r"].append(est["alpha_r"])
            cols["accel"].append(est["accel"])
            cols["alpha_c"].append(osc["alpha_c"])
            cols["alpha_s"].append(osc["alpha_s"])
            cols["innovation"].append(s["innovation"])
            for flag in ("valid", "training"):
                if cols[flag] and s[flag] != cols[flag][-1]:
                    raw_events.append((i, f"{flag} {'on' if s[flag] else 'off'}"))
                cols[flag].append(s[flag])
            e = int(s["estimator"])
            if cols["estimator"] and e != cols["estimator"][-1]:
                raw_events.append((i, f"estimator {names.get(e, e)}"))
            cols["estimator"].append(e)
        elif d.name == "STATUS" and d.signals.get("page") == 0:
            for f in HEALTH_FLAGS:
                v = d.signals.get(f, 0)
                if v and not last_flags.get(f):
                    # at the sample time of the estimate received last before it
                    raw_events.append((max(len(cols["rx"]) - 1, 0), f.replace("_", " ")))
                last_flags[f] = v
    if not cols["rx"]:
        raise ToolError(f"{path}: no estimates of node {node} (ESTIMATE, OSC_STATE, ESTIMATE_INFO)")
    samples = unwrap_seq(cols["seq"])
    rx = np.asarray(cols["rx"], dtype=float)
    dt, source = sample_dt(samples, rx, rate_hz, truth_dt)
    data = {k: np.asarray(cols[k], dtype=float)
            for k in ("alpha_r", "accel", "alpha_c", "alpha_s", "innovation", "valid", "training")}
    data["t"] = samples * dt
    data["t_rx"] = rx - rx[0]
    data["seq"] = samples
    order = []
    for e in cols["estimator"]:
        if not order or order[-1] != e:
            order.append(e)
    data["meta"] = {"estimators": [names.get(e, f"estimator {e}") for e in order], "node": node,
                    "dt": dt, "dt_source": source}
    events = [(float(data["t"][i]), what) for i, what in raw_events]
    return data, events


def csv_estimator(path: str, names=None) -> str | None:
    """An estimator's name in the CSV's file name (est_lsq.csv, kf-q31.csv)."""
    if names is None:
        names = load_dbc().get_message_by_name("ESTIMATE_INFO").get_signal_by_name("estimator").choices
        names = [str(v) for v in names.values()]
    stem = os.path.splitext(os.path.basename(path))[0].lower()
    tokens = set(stem.replace(".", "_").replace(" ", "_").split("_"))
    for n in sorted(names, key=len, reverse=True):  # kf-q31 before kf
        if n in tokens:
            return n
    return None


def from_csv(path: str):
    try:
        with open(path) as f:
            header = f.readline().strip().split(",")
    except OSError as e:
        raise ToolError(f"{path}: {e.strerror}") from e
    except ValueError as e:  # not text
        raise ToolError(f"{path}: not an estimates CSV: {e}") from e
    if header[:6] != ["t_s", "valid", "alpha_r", "alpha_c", "alpha_s", "accel_mps2"]:
        raise ToolError(f"{path}: not an estimates CSV (header {','.join(header) or 'empty'})")
    try:
        with warnings.catch_warnings():  # numpy warns of a file without rows: said below
            warnings.simplefilter("ignore", UserWarning)
            arr = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as e:
        raise ToolError(f"{path}: not an estimates CSV: {e}") from e
    if arr.shape[0] == 0:
        raise ToolError(f"{path}: no estimates (a header without rows)")
    if arr.shape[1] != len(header):
        raise ToolError(f"{path}: not an estimates CSV: the header names {len(header)} columns, "
                        f"the rows have {arr.shape[1]}")
    col = {h: arr[:, i] for i, h in enumerate(header)}
    data = {"t": col["t_s"], "alpha_r": col["alpha_r"], "accel": col["accel_mps2"],
            "alpha_c": col["alpha_c"], "alpha_s": col["alpha_s"], "valid": col["valid"],
            "meta": {"estimators": [], "node": None, "dt": None, "dt_source": "t_s"}}
    events = []
    for name in ("valid", "saturated"):
        if name in col:
            on = np.flatnonzero(np.diff(col[name]) > 0) + 1
            events += [(float(col["t_s"][i]), name) for i in on[:20]]
    return data, events


def rad_unit(values) -> tuple[float, str]:
    """(factor, unit) with an SI prefix for angles of this size."""
    v = np.asarray(values, dtype=float)
    v = np.abs(v[np.isfinite(v)])
    m = float(v.max()) if v.size else 0.0
    for factor, unit, above in ((1.0, "rad", 0.5), (1e3, "mrad", 5e-4), (1e6, "µrad", 5e-7)):
        if m >= above:
            return factor, unit
    return (1e9, "nrad") if m > 0 else (1.0, "rad")


def limits(*arrays) -> tuple[float, float] | None:
    """y limits around the finite values given, with a margin; None if none."""
    v = np.concatenate([np.ravel(np.asarray(a, dtype=float)) for a in arrays]) if arrays else np.array([])
    v = v[np.isfinite(v)]
    if v.size == 0:
        return None
    lo, hi = float(v.min()), float(v.max())
    if hi > lo:
        pad = 0.08 * (hi - lo)
    else:
        pad = 0.05 * abs(hi) if hi != 0 else 1.0
    return lo - pad, hi + pad


def merge_events(events, within: float) -> list[tuple[float, str]]:
    """Events closer than `within` in time as one label (the first one's time),
    so that their texts do not overlap."""
    out = []
    for te, what in sorted(events, key=lambda e: e[0]):
        if out and te - out[-1][0] <= within:
            if what not in out[-1][1].split(", "):
                out[-1] = (out[-1][0], f"{out[-1][1]}, {what}")
        else:
            out.append((te, what))
    return out


def x_label(meta) -> str:
    if meta.get("dt") is None:
        return "sample time t_s, s"
    dt = meta["dt"]
    shown = f"{dt * 1e3:.6g} ms" if dt < 1 else f"{dt:.6g} s"
    return f"sample time, s (sequence number × dt, dt = {shown}, {meta['dt_source']})"


def figure(data, events, signals, title: str, truth=None):
    """The matplotlib figure (for plot() and the tests)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(signals), 1, sharex=True, figsize=(10, 2.2 * len(signals) + 0.9),
                             squeeze=False)
    t = data["t"]
    valid = np.asarray(data.get("valid", np.ones_like(t)), dtype=float) > 0
    if not valid.any():  # nothing valid: scale from everything
        valid = np.ones_like(valid)
    t_lo, t_hi = float(np.nanmin(t)), float(np.nanmax(t))
    for ax, sig in zip(axes[:, 0], signals):
        y = np.hypot(data["alpha_c"], data["alpha_s"]) if sig == "amplitude" else data[sig]
        y = np.asarray(y, dtype=float)
        name = SIGNALS[sig].split(",")[0]
        tr = None
        if sig == "alpha_r" and truth is not None:
            inside = (truth[0] >= t_lo) & (truth[0] <= t_hi)
            tr = (truth[0], truth[1], truth[1][inside])
        if sig == "accel":
            factor, unit = 1.0, "m/s²"
        else:
            factor, unit = rad_unit(np.concatenate([y[valid]] + ([tr[2]] if tr else [])))
        before = np.where(valid, np.nan, y)
        if np.isfinite(before).any():
            ax.plot(t, before * factor, lw=0.8, color="0.65", label="not valid yet")
        ax.plot(t, np.where(valid, y, np.nan) * factor, lw=0.9, color="C0", label=name)
        lim = limits(y[valid] * factor, *([tr[2] * factor] if tr else []))
        if tr is not None:
            ax.plot(tr[0], tr[1] * factor, "k--", lw=0.8, label="truth")
        if lim is not None:
            ax.set_ylim(*lim)
        if tr is not None or (np.isfinite(before).any() and ax is axes[0, 0] and
                              not ("alpha_r" in signals and truth is not None)):
            ax.legend(loc="best", fontsize=8)  # once: with the truth, else on the first panel
        if sig == "innovation" and not np.any(y[valid & np.isfinite(y)]):
            ax.text(0.5, 0.7, "0 throughout: only the Kalman filters (kf, ekf and their q31 "
                    "variants) report an innovation", transform=ax.transAxes, ha="center",
                    fontsize=8, color="0.3")
        for te, what in events:
            ax.axvline(te, color="C3", lw=0.6, alpha=0.6)
        ax.set_ylabel(f"{name}, {unit}", fontsize=8)
        ax.ticklabel_format(axis="y", useOffset=False)
        ax.grid(alpha=0.3)
    for te, what in merge_events(events, 0.01 * (t_hi - t_lo))[:12]:
        axes[0, 0].annotate(what, (te, 1.0), xycoords=("data", "axes fraction"), xytext=(2, -2),
                            textcoords="offset points", fontsize=7, rotation=90, va="top",
                            ha="left", color="C3")
    axes[-1, 0].set_xlim(t_lo, t_hi if t_hi > t_lo else t_lo + 1.0)
    axes[-1, 0].set_xlabel(x_label(data.get("meta", {})), fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    return fig


def plot(data, events, signals, out: str, title: str, truth=None) -> list[str]:
    """Write the PNG; returns the panels' y labels (for the tests)."""
    import matplotlib.pyplot as plt
    fig = figure(data, events, signals, title, truth)
    labels = [ax.get_ylabel() for ax in fig.axes]
    try:
        fig.savefig(out, dpi=110)
    except OSError as e:
        raise ToolError(f"cannot write {out}: {e.strerror or e}") from e
    finally:
        plt.close(fig)
    return labels


def title_of(path: str, meta: dict, estimator: str | None = None) -> str:
    base = os.path.basename(path)
    if meta.get("node") is None:  # an estimates CSV
        est = estimator or csv_estimator(path) or "estimator not named (--estimator)"
        return f"{base}: {est}, offline estimates (plumb-hostsim offline, no node)"
    est = estimator or " → ".join(meta["estimators"])
    return f"{base}: {est}, node {meta['node']}"


def is_csv(path: str) -> bool:
    """An estimates CSV, else a CAN log (any format python-can reads; a .csv
    is a CAN log only with python-can's header: logio.is_can_log)."""
    return path.lower().endswith(".csv") and not is_can_log(path)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-plot", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", help="CAN log (candump .log, or another python-can format) or "
                                 "estimates CSV (.csv)")
    ap.add_argument("signals", nargs="*", help="what to plot (below)")
    ap.add_argument("-o", "--output", help="PNG to write (default: FILE with .png)")
    ap.add_argument("--node", type=int, default=0, help="log: the node (default 0)")
    ap.add_argument("--truth", metavar="REC.csv",
                    help="a recording with true_alpha_r, plotted with alpha_r (a log: also its dt)")
    ap.add_argument("--rate-hz", type=float, metavar="R",
                    help="log: the node's sample rate, for the time axis (default: the --truth "
                         "recording's, else fitted to the receive times)")
    ap.add_argument("--estimator", metavar="NAME",
                    help="CSV: the estimator to name in the title (default: from the file name)")
    ap.add_argument("--dbc", default=DBC_PATH, help="the protocol's DBC (default tools/plumb.dbc)")
    add_version(ap)
    a = ap.parse_args(argv)
    try:
        check_node(a.node)
        if a.rate_hz is not None and not (a.rate_hz > 0 and np.isfinite(a.rate_hz)):
            raise ToolError(f"--rate-hz must be > 0, not {a.rate_hz}", EXIT_USAGE)
        csv = is_csv(a.file)
        signals = a.signals or (["accel", "alpha_r", "amplitude"] if csv
                                else ["accel", "alpha_r", "amplitude", "innovation"])
        bad = [s for s in signals if s not in SIGNALS or (csv and s == "innovation")]
        if bad:
            raise ToolError(f"unknown signal {bad[0]!r} for this file; signals: "
                            f"{', '.join(s for s in SIGNALS if not (csv and s == 'innovation'))}", EXIT_USAGE)
        rec = None
        if a.truth:
            from .recording import read_recording
            try:
                rec = read_recording(a.truth)
            except (OSError, ValueError) as e:
                raise ToolError(f"{a.truth}: {e}")
            if rec.truth is None:
                raise ToolError(f"{a.truth}: no truth columns (true_alpha_r, ...)", EXIT_USAGE)
        if csv:
            data, events = from_csv(a.file)
            truth = None if rec is None else (rec.t, rec.truth[:, 0])  # t_s: the same clock
        else:
            data, events = from_log(a.file, a.node, a.dbc, a.rate_hz,
                                    None if rec is None else rec.dt)
            # sample 0 is the recording's first row
            truth = None if rec is None else (rec.t - rec.t[0], rec.truth[:, 0])
        out = a.output or os.path.splitext(a.file)[0] + ".png"
        folder = os.path.dirname(os.path.abspath(out))
        if not os.path.isdir(folder):
            raise ToolError(f"cannot write {out}: no folder {folder}")
        plot(data, events, signals, out, title_of(a.file, data["meta"], a.estimator), truth)
    except ToolError as e:
        print(f"plumb-plot: {e}", file=sys.stderr)
        return e.code
    meta = data["meta"]
    dt = "" if meta["dt"] is None else f"; dt {meta['dt'] * 1e3:.6g} ms, {meta['dt_source']}"
    print(f"plumb-plot: wrote {out} ({len(data['t'])} estimates, {len(events)} events{dt})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
