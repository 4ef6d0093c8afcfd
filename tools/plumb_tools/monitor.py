"""plumb-monitor: a live terminal view of plumb nodes on a bus, an SLCAN
link or a candump log.

Shows per node the latest alpha_r, acceleration, oscillation amplitude and
phase, estimator and mode, health flags in words, the running ekf's w
estimate, NIS, step alarms and divergence resets (STATUS pages 12, 13), counters and frames/s per
message, the last reset's cause in words (RESET_REPORT), ISR load, the age of the last frame, and a sparkline of the
acceleration. Keys: p pause, r reset counters, n next node, q quit.
Frames that are not plumb frames are counted, never fatal; so are SLCAN
lines that do not parse, and estimates that are not finite (NaN, inf: shown
as such and counted, left out of the sparkline).
"""
from __future__ import annotations

import argparse
import math
import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from .busio import (EXIT_USAGE, HEALTH_FLAGS, NODE_MAX, ToolError, add_bus_args, cfsr_words, dbc_protocol, fmt32,
                    garbled_text, load_dbc, open_bus, open_log)

EPILOG = """examples:
  plumb-monitor --can vcan0
  plumb-monitor --slcan socket://127.0.0.1:5555 --node 0
  plumb-monitor --log run.log              (at the logged pace; --fast: as fast as possible)
  plumb-monitor --log run.log --headless   (no UI: print the final view as text)

exit status: 0 done (also when frames are not plumb frames, SLCAN lines do
not parse or estimates are NaN: counted in the view); 1 bus or input error
(interface missing or down, port absent, SLCAN link lost, log missing or
not a candump log); 2 usage (--node out of range, the DBC does not load);
130 the UI interrupted (Ctrl-C; --headless then prints the view, exit 0).
"""

COUNTERS = ["samples_received", "samples_processed", "samples_missed", "samples_late",
            "tx_dropped", "rx_ignored", "bus_errors", "isr_cycles_max", "samples_bad",
            "link_dropped", "rx_overruns", "bus_off_events"]


@dataclass
class NodeView:
    node: int
    values: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    recent: dict = field(default_factory=dict)   # message -> deque of timestamps (1 s)
    accel: deque = field(default_factory=lambda: deque(maxlen=120))
    last_t: float | None = None
    proto: tuple | None = None
    reset: dict = field(default_factory=dict)    # RESET_REPORT signals (both pages)
    nonfinite: int = 0                            # ESTIMATE frames with a NaN or inf

    def rates(self, now: float) -> dict:
        out = {}
        for name, d in self.recent.items():
            while d and d[0] < now - 1.0:
                d.popleft()
            out[name] = len(d)
        return out


class MonitorState:
    """Everything the view shows, fed one python-can Message at a time."""

    def __init__(self, db):
        self.db = db
        self.want = dbc_protocol(db)
        self.by_id = {}
        for m in db.messages:
            for n in range(NODE_MAX + 1):
                self.by_id[m.frame_id + n] = (m, n)
        self.nodes: dict[int, NodeView] = {}
        self.unknown = 0
        self.frames = 0
        self.garbled = 0  # SLCAN lines that did not parse (set by the reader)
        self.choices = {
            "estimator": {int(k): str(v) for k, v in
                          db.get_message_by_name("ESTIMATE_INFO").get_signal_by_name("estimator").choices.items()},
            "mode": {int(k): str(v) for k, v in
                     db.get_message_by_name("STATUS").get_signal_by_name("mode").choices.items()},
            "cause": {int(k): str(v) for k, v in
                      db.get_message_by_name("RESET_REPORT").get_signal_by_name("cause").choices.items()},
        }

    def reset_counters(self):
        for v in self.nodes.values():
            v.counts.clear()
            v.recent.clear()
            v.nonfinite = 0
        self.unknown = 0
        self.frames = 0

    def feed(self, msg):
        self.frames += 1
        hit = self.by_id.get(msg.arbitration_id)
        if hit is None or msg.is_extended_id or msg.is_error_frame or msg.is_remote_frame:
            self.unknown += 1
            return
        m, n = hit
        try:
            sig = m.decode(bytes(msg.data), decode_choices=False)
        except Exception:
            self.unknown += 1
            return
        v = self.nodes.setdefault(n, NodeView(n))
        t = msg.timestamp
        v.last_t = t
        v.counts[m.name] = v.counts.get(m.name, 0) + 1
        v.recent.setdefault(m.name, deque()).append(t)
        if m.name == "STATUS":  # a page: its signals, the multiplexer aside
            sig.pop("page")
            v.values.update(sig)
        elif m.name == "RESET_REPORT":  # page 0 starts a new report, page 1 completes it
            if sig.pop("page") == 0:
                v.reset = {}
            v.reset.update(sig)
        elif m.name in ("HEARTBEAT", "FW_VERSION"):
            v.values.update(sig)
            v.proto = (int(sig["proto_major"]), int(sig["proto_minor"]))
        else:
            v.values.update({f"{m.name}.{k}" if k in ("seq", "value", "index") else k: val
                             for k, val in sig.items()})
        if m.name == "ESTIMATE":
            v.accel.append(float(sig["accel"]))
            if not all(math.isfinite(x) for x in sig.values()):
                v.nonfinite += 1

    def node_ids(self) -> list[int]:
        return sorted(self.nodes)

    def rows(self, node: int, now: float) -> list[tuple[str, str]]:
        """(label, text) pairs of one node's view."""
        v = self.nodes.get(node)
        if v is None:
            return [("node", f"{node}: no frames yet")]
        g = v.values.get
        out = [("node", str(node))]
        if v.proto is not None:
            ok = v.proto[0] == self.want[0]
            out.append(("protocol", f"{v.proto[0]}.{v.proto[1]} (DBC {self.want[0]}.{self.want[1]})"
                        + ("" if ok else "  MISMATCH: the DBC does not describe this firmware")))
        if "fw_major" in v.values:
            out.append(("firmware", f"{g('fw_major')}.{g('fw_minor')}.{g('fw_patch')}"))
        est = self.choices["estimator"].get(int(g("estimator", -1)), "?") if "estimator" in v.values else "?"
        mode = self.choices["mode"].get(int(g("mode", -1)), "?") if "mode" in v.values else "?"
        out.append(("estimator / mode", f"{est} / {mode}"))
        if "alpha_r" in v.values:
            out.append(("alpha_r", f"{fmt32(g('alpha_r'))} rad" + _not_finite(g("alpha_r"))))
            out.append(("acceleration", f"{fmt32(g('accel'))} m/s^2" + _not_finite(g("accel"))))
        if v.nonfinite:
            out.append(("not finite", f"{v.nonfinite} of {v.counts.get('ESTIMATE', 0)} estimates "
                        "(NaN or inf alpha_r / acceleration)"))
        if "alpha_c" in v.values:
            ac, as_ = float(g("alpha_c")), float(g("alpha_s"))
            out.append(("oscillation", f"amplitude {math.hypot(ac, as_):.4g} rad, phase "
                        f"{math.degrees(math.atan2(as_, ac)):.1f} deg (t = 0)"))
        if "innovation" in v.values:
            flags = [w for w in ("valid", "training", "trained", "no_target") if g(w)]
            out.append(("estimate", f"seq {int(g('ESTIMATE_INFO.seq', 0))}, "
                        f"{', '.join(flags) or 'not valid yet'}, innovation {g('innovation'):.3g} rad"))
        ekf = self.ekf_text(v.values)
        if ekf:
            out.append(("ekf", ekf))
        health = [h.replace("_", " ") for h in HEALTH_FLAGS if g(h)]
        if "mode" in v.values:
            out.append(("health", ", ".join(health) if health else "ok"))
        if "cause" in v.reset:
            r = v.reset
            cause = self.choices["cause"].get(int(r["cause"]), f"cause {int(r['cause'])}").replace("_", " ")
            text = f"{cause}, {int(r['count'])} watchdog/fault resets since power-on"
            if int(r.get("pc", 0)) or int(r.get("cfsr", 0)):
                text += f"; pc 0x{int(r['pc']):08x}"
                if "cfsr" in r:
                    text += f", cfsr 0x{int(r['cfsr']):08x} ({cfsr_words(int(r['cfsr']))})"
            out.append(("last reset", text))
        if "isr_load" in v.values:
            out.append(("ISR", f"load {g('isr_load'):.2f} %, longest {int(g('isr_cycles_max', 0))} "
                        "cycles (board) / ns (host)"))
        cnt = [f"{c.replace('samples_', '')} {int(g(c))}" for c in COUNTERS if c in v.values]
        if cnt:
            out.append(("counters", ", ".join(cnt)))
        rates = v.rates(now)
        out.append(("frames/s", ", ".join(f"{k} {r}" for k, r in sorted(rates.items())) or "-"))
        out.append(("frames", f"{sum(v.counts.values())} from this node; {self.unknown} not plumb"
                    + (f"; {garbled_text(self)}" if self.garbled else "")))
        if v.last_t is not None:
            out.append(("last frame", f"{max(0.0, now - v.last_t):.1f} s ago"))
        return out

    @staticmethod
    def ekf_text(values: dict) -> str | None:
        """The ekf's figures (STATUS pages 12, 13), None when the running
        estimator is no ekf (its floats then come as NaN) or none came yet."""
        w, nis = values.get("ekf_w_hz"), values.get("ekf_nis")
        parts = []
        if w is not None and math.isfinite(w):
            parts.append(f"w {w:.7g} Hz")
        if nis is not None and math.isfinite(nis):
            parts.append(f"NIS {nis:.3g}")
        if not parts:
            return None
        if "ekf_steps" in values:
            parts.append(f"{int(values['ekf_steps'])} step alarms")
        if "ekf_divergences" in values:
            parts.append(f"{int(values['ekf_divergences'])} divergence resets")
        return ", ".join(parts)

    def text(self, now: float) -> str:
        lines = []
        for n in self.node_ids() or [0]:
            rows = self.rows(n, now)
            w = max(len(r[0]) for r in rows)
            lines += [f"{k:>{w}}  {t}" for k, t in rows] + [""]
        return "\n".join(lines)


def _not_finite(x) -> str:
    return "" if math.isfinite(x) else "  (not finite)"


def finite(values) -> list[float]:
    """The finite ones (textual's Sparkline, min and max need them)."""
    return [x for x in values if math.isfinite(x)]


def sparkline(values, width: int = 60) -> str:
    """Bars of the last `width` values; a NaN or inf is a gap (a space)."""
    vals = list(values)[-width:]
    ok = finite(vals)
    if not ok:
        return " " * len(vals)
    lo, hi = min(ok), max(ok)
    bars = "▁▂▃▄▅▆▇█"
    span = hi - lo or 1.0
    return "".join(bars[min(7, int((x - lo) / span * 8))] if math.isfinite(x) else " "
                   for x in vals)


class Source(threading.Thread):
    """Feeds messages from a bus or a log into a queue (log: at its pace)."""

    def __init__(self, args):
        super().__init__(daemon=True)
        self.q: queue.Queue = queue.Queue(maxsize=100000)
        self.args, self.done, self.stop = args, threading.Event(), threading.Event()
        self.error: ToolError | None = None
        self.msgs = open_log(args.log) if args.log else None
        self.bus = None if args.log else open_bus(args)
        self.offset = None

    def run(self):
        try:
            self._run()
        except ToolError as e:  # the SLCAN link lost, ...: reported by the caller
            self.error = e
        except Exception as e:  # python-can's errors (an interface going down, ...)
            import can
            if not isinstance(e, can.CanError):
                raise
            self.error = ToolError(f"bus error: {e}")
        finally:
            self.done.set()

    def garbled(self) -> int:
        return getattr(self.bus, "garbled", 0)

    def _run(self):
        if self.msgs is not None:
            t0 = None
            w0 = time.monotonic()
            for m in self.msgs:
                if self.stop.is_set():
                    break
                if not self.args.fast:
                    t0 = m.timestamp if t0 is None else t0
                    delay = (m.timestamp - t0) - (time.monotonic() - w0)
                    if delay > 0:
                        time.sleep(delay)
                self.q.put(m)
        else:
            while not self.stop.is_set():
                m = self.bus.recv(0.1)
                if m is not None:
                    self.q.put(m)

    def drain(self):
        """After a stop: what the bus socket still holds (live sources)."""
        self.stop.set()
        self.join(timeout=2)
        out = []
        while self.bus is not None and self.error is None:
            try:
                m = self.bus.recv(0.0)
            except ToolError as e:
                self.error = e
                break
            if m is None:
                break
            out.append(m)
        return out

    def close(self):
        self.stop.set()
        if self.bus is not None:
            self.bus.shutdown()
            self.bus = None


def _now_of(args, state: MonitorState) -> float:
    """"Now" for ages and rates: wall clock live, the last frame's time in a log."""
    if args.log:
        ts = [v.last_t for v in state.nodes.values() if v.last_t is not None]
        return max(ts) if ts else 0.0
    return time.time()


def headless(args, state: MonitorState) -> int:
    """Read until the log ends, --duration-s passes, or SIGINT/SIGTERM; print the view."""
    import signal
    src = Source(args)
    src.start()
    stop = {"now": False}

    def on_signal(*_):
        stop["now"] = True
    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, on_signal)
    t_end = time.monotonic() + (args.duration_s if args.duration_s else (1e9 if args.log else 2.0))
    while time.monotonic() < t_end and not stop["now"] and not (src.done.is_set() and src.q.empty()):
        try:
            state.feed(src.q.get(timeout=0.1))
        except queue.Empty:
            pass
    rest = src.drain()
    while not src.q.empty():  # what was read before the stop, then what the socket holds
        state.feed(src.q.get_nowait())
    for m in rest:
        state.feed(m)
    state.garbled = src.garbled()
    src.close()
    print(state.text(_now_of(args, state)))
    nodes = [args.node] if args.node_given else state.node_ids()
    for n in nodes:
        if n in state.nodes:
            print(f"acceleration, node {n}: {sparkline(state.nodes[n].accel)}")
    if src.error is not None:
        raise src.error
    return 0


def make_app(args, state: MonitorState, src: Source):
    """The textual App (a function, so that tests can drive it with a pilot)."""
    from textual.app import App, ComposeResult
    from textual.widgets import Footer, Header, Sparkline, Static

    class Monitor(App):
        TITLE = "plumb-monitor"
        BINDINGS = [("p", "pause", "pause"), ("r", "reset", "reset counters"),
                    ("n", "next_node", "next node"), ("q", "quit", "quit")]
        CSS = "#view { height: auto; padding: 0 1; } Sparkline { height: 4; margin: 0 1; }"

        def __init__(self):
            super().__init__()
            self.paused = False
            self.node = args.node

        def compose(self) -> ComposeResult:
            yield Header()
            yield Static(id="view")
            yield Static("acceleration", id="label")
            yield Sparkline([], id="spark")
            yield Footer()

        def on_mount(self):
            src.start()
            self.set_interval(0.25, self.refresh_view)
            if args.screenshot:
                self.set_timer(args.screenshot_after, self.shoot)

        def shoot(self):
            import os
            self.refresh_view()
            self.save_screenshot(os.path.basename(args.screenshot),
                                 os.path.dirname(os.path.abspath(args.screenshot)))
            self.exit()

        def refresh_view(self):
            for _ in range(20000):
                try:
                    m = src.q.get_nowait()
                except queue.Empty:
                    break
                if not self.paused:
                    state.feed(m)
            state.garbled = src.garbled()
            if src.error is not None:
                self.exit()
                return
            now = _now_of(args, state)
            rows = state.rows(self.node, now)
            w = max(len(r[0]) for r in rows)
            text = "\n".join(f"{k:>{w}}  {t}" for k, t in rows)
            if self.paused:
                text += "\n\n[paused: p to go on]"
            self.query_one("#view", Static).update(text)
            v = state.nodes.get(self.node)
            self.query_one("#spark", Sparkline).data = finite(v.accel) if v else []
            self.query_one("#label", Static).update(
                f"acceleration, node {self.node}, last {len(v.accel) if v else 0} estimates")
            self.sub_title = (f"node {self.node} of {state.node_ids() or '-'}"
                              + ("  (log ended)" if args.log and src.done.is_set() else ""))

        def action_pause(self):
            self.paused = not self.paused

        def action_reset(self):
            state.reset_counters()

        def action_next_node(self):
            ids = state.node_ids()
            if ids:
                later = [i for i in ids if i > self.node]
                self.node = later[0] if later else ids[0]

    return Monitor()


def tui(args, state: MonitorState) -> int:
    src = Source(args)
    try:
        make_app(args, state, src).run(headless=bool(args.screenshot))
    finally:
        src.close()
    if src.error is not None:
        raise src.error
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-monitor", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ap, log=True)
    ap.add_argument("--fast", action="store_true", help="--log: as fast as possible")
    ap.add_argument("--headless", action="store_true",
                    help="no UI: read (the log to its end, or --duration-s of the bus) and print the view")
    ap.add_argument("--duration-s", type=float, metavar="T", help="--headless: stop after T seconds")
    ap.add_argument("--screenshot", metavar="FILE.svg", help="save the UI as SVG after --screenshot-after s, then exit")
    ap.add_argument("--screenshot-after", type=float, default=2.0, metavar="S")
    a = ap.parse_args(argv)
    a.node_given = "--node" in (argv if argv is not None else sys.argv)
    try:
        if not 0 <= a.node <= NODE_MAX:
            raise ToolError(f"--node must be 0..{NODE_MAX}", EXIT_USAGE)
        state = MonitorState(load_dbc(a.dbc))
        return headless(a, state) if a.headless else tui(a, state)
    except ToolError as e:
        print(f"plumb-monitor: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
