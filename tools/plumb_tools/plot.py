"""plumb-plot: plots of a plumb candump log or an estimates CSV, to PNG.

Panels (one per signal): acceleration, alpha_r (with its truth when a
recording with truth columns is given), oscillation amplitude, innovation;
health events (STATUS flags turning on, the estimate becoming valid,
saturation, training starting or stopping) are marked on every panel.
"""
from __future__ import annotations

import argparse
import os
import sys
import warnings

import numpy as np

from .busio import (DBC_PATH, EXIT_USAGE, HEALTH_FLAGS, Protocol, ToolError, check_node, load_dbc,
                    open_log)

SIGNALS = {"accel": "acceleration, m/s^2", "alpha_r": "alpha_r, rad",
           "amplitude": "oscillation amplitude, rad", "innovation": "innovation, rad",
           "alpha_c": "alpha_c, rad", "alpha_s": "alpha_s, rad"}
EPILOG = """signals: """ + ", ".join(SIGNALS) + """ (default: accel alpha_r amplitude innovation;
an estimates CSV has no innovation)

examples:
  plumb-plot run.log                          -> run.png
  plumb-plot run.log accel alpha_r -o a.png --node 2
  plumb-plot est.csv alpha_r --truth rec.csv

exit status: 0 written (NaN or inf estimates are gaps in the lines); 1 a
file cannot be read or written: missing, not a candump log or estimates CSV
(a header without rows, rows narrower or wider than the header), no
estimates of the node, the output's folder missing or not writable; 2 usage
(an unknown signal, --truth without truth columns, --node out of range).
"""


def from_log(path: str, node: int, dbc: str):
    p = Protocol(load_dbc(dbc), node)
    cols = {k: [] for k in ("t", "alpha_r", "accel", "alpha_c", "alpha_s", "innovation", "valid", "training")}
    est, osc, events, last_flags = None, None, [], {}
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
            cols["t"].append(m.timestamp)
            cols["alpha_r"].append(est["alpha_r"])
            cols["accel"].append(est["accel"])
            cols["alpha_c"].append(osc["alpha_c"])
            cols["alpha_s"].append(osc["alpha_s"])
            cols["innovation"].append(s["innovation"])
            for flag in ("valid", "training"):
                if cols[flag] and s[flag] != cols[flag][-1]:
                    events.append((m.timestamp, f"{flag} {'on' if s[flag] else 'off'}"))
                cols[flag].append(s[flag])
        elif d.name == "STATUS" and d.signals.get("page") == 0:
            for f in HEALTH_FLAGS:
                v = d.signals.get(f, 0)
                if v and not last_flags.get(f):
                    events.append((m.timestamp, f.replace("_", " ")))
                last_flags[f] = v
    if not cols["t"]:
        raise ToolError(f"{path}: no estimates of node {node} (ESTIMATE, OSC_STATE, ESTIMATE_INFO)")
    data = {k: np.asarray(v, dtype=float) for k, v in cols.items()}
    data["t"] -= data["t"][0]
    return data, [(t - cols["t"][0], what) for t, what in events]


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
            "alpha_c": col["alpha_c"], "alpha_s": col["alpha_s"], "valid": col["valid"]}
    events = []
    for name in ("valid", "saturated"):
        if name in col:
            on = np.flatnonzero(np.diff(col[name]) > 0) + 1
            events += [(float(col["t_s"][i]), name) for i in on[:20]]
    return data, events


def plot(data, events, signals, out: str, title: str, truth=None) -> list[str]:
    """Write the PNG; returns the panels' y labels (for the tests)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(len(signals), 1, sharex=True, figsize=(10, 2.2 * len(signals) + 0.6),
                             squeeze=False)
    t = data["t"]
    for ax, sig in zip(axes[:, 0], signals):
        if sig == "amplitude":
            y = np.hypot(data["alpha_c"], data["alpha_s"])
        else:
            y = data[sig]
        ax.plot(t, y, lw=0.8, label=sig)
        if sig == "alpha_r" and truth is not None:
            ax.plot(truth[0], truth[1], "k--", lw=0.8, label="truth")
            ax.legend(loc="best", fontsize=8)
        for te, what in events:
            ax.axvline(te, color="C3", lw=0.6, alpha=0.6)
        ax.set_ylabel(SIGNALS[sig], fontsize=8)
        ax.grid(alpha=0.3)
    for te, what in events[:12]:
        axes[0, 0].annotate(what, (te, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                            rotation=90, va="top", color="C3")
    axes[-1, 0].set_xlabel("t, s")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    labels = [ax.get_ylabel() for ax in axes[:, 0]]
    try:
        fig.savefig(out, dpi=110)
    except OSError as e:
        raise ToolError(f"cannot write {out}: {e.strerror or e}") from e
    finally:
        plt.close(fig)
    return labels


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-plot", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", help="candump log (.log) or estimates CSV (.csv)")
    ap.add_argument("signals", nargs="*", help="what to plot (below)")
    ap.add_argument("-o", "--output", help="PNG to write (default: FILE with .png)")
    ap.add_argument("--node", type=int, default=0, help="log: the node (default 0)")
    ap.add_argument("--truth", metavar="REC.csv", help="a recording with true_alpha_r, plotted with alpha_r")
    ap.add_argument("--dbc", default=DBC_PATH, help="the protocol's DBC (default tools/plumb.dbc)")
    a = ap.parse_args(argv)
    try:
        check_node(a.node)
        csv = a.file.endswith(".csv")
        signals = a.signals or (["accel", "alpha_r", "amplitude"] if csv
                                else ["accel", "alpha_r", "amplitude", "innovation"])
        bad = [s for s in signals if s not in SIGNALS or (csv and s == "innovation")]
        if bad:
            raise ToolError(f"unknown signal {bad[0]!r} for this file; signals: "
                            f"{', '.join(s for s in SIGNALS if not (csv and s == 'innovation'))}", EXIT_USAGE)
        data, events = from_csv(a.file) if csv else from_log(a.file, a.node, a.dbc)
        truth = None
        if a.truth:
            from .recording import read_recording
            try:
                rec = read_recording(a.truth)
            except (OSError, ValueError) as e:
                raise ToolError(f"{a.truth}: {e}")
            if rec.truth is None:
                raise ToolError(f"{a.truth}: no truth columns (true_alpha_r, ...)", EXIT_USAGE)
            truth = (rec.t - rec.t[0], rec.truth[:, 0])
        out = a.output or os.path.splitext(a.file)[0] + ".png"
        folder = os.path.dirname(os.path.abspath(out))
        if not os.path.isdir(folder):
            raise ToolError(f"cannot write {out}: no folder {folder}")
        plot(data, events, signals, out, f"{os.path.basename(a.file)}" + ("" if csv else f", node {a.node}"),
             truth)
    except ToolError as e:
        print(f"plumb-plot: {e}", file=sys.stderr)
        return e.code
    print(f"plumb-plot: wrote {out} ({len(data['t'])} estimates, {len(events)} events)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
