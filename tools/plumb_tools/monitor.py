"""plumb-monitor: a live terminal view of plumb nodes on a bus, an SLCAN
link or a CAN log (every format python-can reads).

Shows per node the alarms (node lost, no samples, sensor fault, an ekf
out of range, a reset by watchdog or fault: plumb_tools/health.py), the
latest alpha_r, acceleration, oscillation amplitude and phase, estimator
and mode, the estimate's state in words (valid, training, ...; for an ekf
out of range, a step restart, a divergence reset: ESTIMATE_INFO, protocol
1.6), health flags in words, the running ekf's w estimate, NIS, step
alarms, divergence resets, range exits and whether it is parked (STATUS
pages 12, 13, 23), counters and frames/s per message,
the last reset's cause in words (RESET_REPORT: the CFSR bits by name), ISR
load, the age of the last frame, and a sparkline of the acceleration. Keys:
p pause, r reset counters, n next node, q quit. Frames that are not plumb
frames are counted, never fatal; so are SLCAN lines that do not parse, and
estimates that are not finite (NaN, inf: shown as nan / inf and counted,
left out of the sparkline).
"""
from __future__ import annotations

import argparse
import math
import os
import queue
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass, field

from .busio import (EXIT_USAGE, HEALTH_FLAGS, NODE_MAX, ToolError, add_bus_args, dbc_protocol, fmt32,
                    garbled_text, load_dbc, open_bus, open_log)
from .health import HEARTBEAT_PERIOD_S, LOST_PERIODS, STATUS_PAGES, STATUS_PERIOD_S, Health, reset_words

HEADLESS_BUS_S = 5.0  # --headless on a bus: five heartbeats, two cycles of the STATUS pages
HEADLESS_WIDTH = 80

EPILOG = f"""alarms (first rows of a node's view; also in its health row):
  node lost    no HEARTBEAT for {LOST_PERIODS:g} periods of {HEARTBEAT_PERIOD_S:g} s or more (the firmware's
               HEARTBEAT_PERIOD_MS): the mode shown is then the last one heard
  no samples   STATUS page 1 samples_received is 0, or did not grow over one cycle of the
               {STATUS_PAGES} STATUS pages ({STATUS_PAGES * STATUS_PERIOD_S:g} s)
  sensor fault mode FAULT;  reset by watchdog / fault / brownout: the RESET_REPORT, with
               the fault's pc and CFSR bits by name
  out of range the estimate is beyond the linear model's interval (ESTIMATE_INFO
               out_of_range, STATUS page 23 ekf_parked; unstable equilibrium: the state
               left it, the filter parks until the measurement comes back)
A --log is judged at its last frame's time.

--node N shows node N only (or says that it is silent, and which nodes
talk); without it --headless shows every node heard.

examples:
  plumb-monitor --can vcan0
  plumb-monitor --slcan socket://127.0.0.1:5555 --node 0
  plumb-monitor --log run.log              (at the logged pace, python-can's MessageSync: a
                                           gap over 60 s is cut to 60 s; --fast: at once)
  plumb-monitor --log run.blf --headless   (no UI: print the final view as text; any python-can log)
  plumb-monitor --can vcan0 --headless --duration-s 30 | head -20

--headless prints the view once, {HEADLESS_WIDTH} columns wide, after reading the log to its
end, or a bus for --duration-s (default {HEADLESS_BUS_S:g} s; 0: until Ctrl-C / SIGTERM); the UI
wraps long rows (counters) to the terminal's width. Output into a pipe that
closes (| head) ends it quietly.

exit status: 0 done (also when frames are not plumb frames, SLCAN lines do
not parse, estimates are NaN, or alarms are shown: they are in the view); 1
bus or input error (interface missing or down, port absent, SLCAN link lost,
log missing, of an unknown format or not parsing); 2 usage (--node out of
range, the DBC does not load); 130 the UI interrupted (Ctrl-C; --headless
then prints the view, exit 0).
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
    health: Health = field(default_factory=Health)

    def rates(self, now: float) -> dict:
        out = {}
        for name, d in self.recent.items():
            while d and d[0] < now - 1.0:
                d.popleft()
            out[name] = len(d)
        return out


class _Frame:
    """What health.Health reads of a frame (busio.Decoded's fields)."""
    __slots__ = ("name", "signals", "timestamp")

    def __init__(self, name, signals, timestamp):
        self.name, self.signals, self.timestamp = name, signals, timestamp


class MonitorState:
    """Everything the view shows, fed one python-can Message at a time.
    `since`: when watching began (a live bus: the wall clock, as the frames'
    timestamps), None for a log (its first frame)."""

    def __init__(self, db, since: float | None = None):
        self.db = db
        self.want = dbc_protocol(db)
        self.since = since
        self.by_id = {}
        for m in db.messages:
            for n in range(NODE_MAX + 1):
                self.by_id[m.frame_id + n] = (m, n)
        self.nodes: dict[int, NodeView] = {}
        self.unknown = 0
        self.frames = 0
        self.first_t: float | None = None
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
        if self.first_t is None:
            self.first_t = msg.timestamp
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
        v = self.nodes.get(n)
        if v is None:
            v = self.nodes[n] = NodeView(n, health=Health(since=self.since))
        t = msg.timestamp
        v.last_t = t
        v.counts[m.name] = v.counts.get(m.name, 0) + 1
        v.recent.setdefault(m.name, deque()).append(t)
        v.health.feed(_Frame(m.name, sig, t))
        if m.name == "STATUS":  # a page: its signals, the multiplexer aside
            sig = dict(sig)
            sig.pop("page")
            v.values.update(sig)
        elif m.name == "RESET_REPORT":  # page 0 starts a new report, page 1 completes it
            sig = dict(sig)
            if sig.pop("page") == 0:
                v.reset = {}
            v.reset.update(sig)
        elif m.name in ("HEARTBEAT", "FW_VERSION"):
            v.values.update(sig)
            v.proto = (int(sig["proto_major"]), int(sig["proto_minor"]))
        else:
            # ESTIMATE_INFO's diverged (this sample) is not STATUS page 0's (since the last page 0)
            v.values.update({f"{m.name}.{k}" if k in ("seq", "value", "index", "diverged") else k: val
                             for k, val in sig.items()})
        if m.name == "ESTIMATE":
            v.accel.append(float(sig["accel"]))
            if not all(math.isfinite(x) for x in sig.values()):
                v.nonfinite += 1

    def node_ids(self) -> list[int]:
        return sorted(self.nodes)

    def silent_text(self, node: int, now: float) -> str:
        """Why a node has no view: silent, and which nodes talk instead."""
        start = self.since if self.since is not None else self.first_t
        span = f"{max(0.0, now - start):.1f} s" if start is not None else ""
        if self.since is None:
            text = f"{node}: silent: no frames from node {node} in the log" + (f" ({span})" if span else "")
        else:
            text = f"{node}: silent: no frames from node {node} in {span}"
        others = self.node_ids()
        if others:
            text += f"; nodes heard: {', '.join(map(str, others))}"
        elif self.frames:
            text += f"; {self.frames} frames, none of them plumb frames"
        return text

    def rows(self, node: int, now: float) -> list[tuple[str, str]]:
        """(label, text) pairs of one node's view."""
        v = self.nodes.get(node)
        if v is None:
            return [("node", self.silent_text(node, now))]
        g = v.values.get
        out = [("node", str(node))]
        alarms = v.health.alarms(now)
        lost = any(a.kind == "node_lost" for a in alarms)
        out += [("ALARM", a.text) for a in alarms if a.kind != "fault_reset"]  # that one: last reset
        if v.proto is not None:
            ok = v.proto[0] == self.want[0]
            out.append(("protocol", f"{v.proto[0]}.{v.proto[1]} (DBC {self.want[0]}.{self.want[1]})"
                        + ("" if ok else "  MISMATCH: the DBC does not describe this firmware")))
        if "fw_major" in v.values:
            out.append(("firmware", f"{g('fw_major')}.{g('fw_minor')}.{g('fw_patch')}"))
        est = self.choices["estimator"].get(_int(g("estimator", -1)), "?") if "estimator" in v.values else "?"
        mode = self.choices["mode"].get(_int(g("mode", g("state", -1))), "?") \
            if "mode" in v.values or "state" in v.values else "?"
        mode_text = f"{est} / {mode}"
        if lost and v.last_t is not None:
            mode_text += f" when last heard, {max(0.0, now - v.last_t):.1f} s ago (node lost)"
        out.append(("estimator / mode", mode_text))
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
            flags += self.estimate_state(v.values)
            out.append(("estimate", f"seq {_int(g('ESTIMATE_INFO.seq', 0))}, "
                        f"{', '.join(flags) or 'not valid yet'}, innovation {g('innovation'):.3g} rad"))
        ekf = self.ekf_text(v.values)
        if ekf:
            out.append(("ekf", ekf))
        health = [h.replace("_", " ") for h in HEALTH_FLAGS if g(h)]
        health += [_short(a) for a in alarms]
        if "mode" in v.values or health:
            out.append(("health", ", ".join(health) if health else "ok"))
        if "cause" in v.reset:
            out.append(("last reset", reset_words(v.reset, self.choices["cause"])))
        if "isr_load" in v.values:
            out.append(("ISR", f"load {g('isr_load'):.2f} %, longest {_int(g('isr_cycles_max', 0))} "
                        "cycles (board) / ns (host)"))
        cnt = [f"{c.replace('samples_', '')} {_int(g(c))}" for c in COUNTERS if c in v.values]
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
    def estimate_state(values: dict) -> list[str]:
        """The ekf's bits of the last ESTIMATE_INFO in words (protocol 1.6;
        none from an older node): out of range (with STATUS page 23's
        ekf_parked: the unstable equilibrium's state left the interval),
        a step restart, a divergence reset."""
        out = []
        if values.get("out_of_range"):
            out.append("OUT OF RANGE (unstable equilibrium: state left the linear interval)"
                       if values.get("ekf_parked") else
                       "OUT OF RANGE (|alpha_v| beyond the linear model's interval)")
        if values.get("step"):
            out.append("step restart")
        if values.get("ESTIMATE_INFO.diverged"):
            out.append("diverged: reset")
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
            parts.append(f"{_int(values['ekf_steps'])} step alarms")
        if "ekf_divergences" in values:
            parts.append(f"{_int(values['ekf_divergences'])} divergence resets")
        if "range_exits" in values:
            parts.append(f"{_int(values['range_exits'])} range exits")
        if values.get("ekf_parked"):
            parts.append("parked (out of range)")
        return ", ".join(parts)

    def text(self, now: float, nodes: list[int] | None = None, width: int = HEADLESS_WIDTH) -> str:
        lines = []
        for n in nodes if nodes is not None else (self.node_ids() or [0]):
            lines += format_rows(self.rows(n, now), width) + [""]
        return "\n".join(lines)


def _int(x) -> int | str:
    """An integer signal as an int; anything not finite as it is (nan, inf)."""
    try:
        f = float(x)
    except (TypeError, ValueError):
        return -1
    return int(f) if math.isfinite(f) else fmt32(f)


def _short(alarm) -> str:
    if alarm.kind == "fault_reset":
        return alarm.text.split(",")[0].split(";")[0]  # "reset by watchdog"
    if alarm.kind == "sensor_fault":
        return "sensor fault (mode FAULT)"
    if alarm.kind == "out_of_range":
        return "OUT OF RANGE"
    return alarm.kind.replace("_", " ")


def wrap(text: str, width: int) -> list[str]:
    """`text` in lines of at most `width` columns, broken after ", " or
    "; " where it can (a counter never torn from its value), else at spaces."""
    import re
    import textwrap
    width = max(10, width)
    if len(text) <= width:
        return [text]
    items = re.findall(r".*?(?:[,;] |$)", text)
    lines, cur = [], ""
    for it in (i for i in items if i):
        if cur and len(cur) + len(it.rstrip()) > width:
            lines.append(cur.rstrip())
            cur = ""
        if len(it.rstrip()) > width:
            parts = textwrap.wrap(it, width, break_on_hyphens=False, break_long_words=True)
            lines += parts[:-1]
            cur = parts[-1] + " " if parts else ""
            continue
        cur += it
    if cur.strip():
        lines.append(cur.rstrip())
    return lines


def format_rows(rows: list[tuple[str, str]], width: int) -> list[str]:
    """Labels right-aligned, texts after them, each row wrapped to `width`
    columns with its continuation lines under the text."""
    w = max(len(r[0]) for r in rows)
    out = []
    for k, t in rows:
        for i, line in enumerate(wrap(t, width - w - 2)):
            out.append(f"{k if i == 0 else '':>{w}}  {line}")
    return out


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


def _listener_class():
    import can

    class Feed(can.Listener):
        """The Notifier's listener: frames queued for the view; the first
        error of python-can's reader thread (the SLCAN link lost, the
        interface gone) kept for the caller."""

        def __init__(self):
            self.q: queue.SimpleQueue = queue.SimpleQueue()
            self.error: Exception | None = None
            self.failed, self.stopping = threading.Event(), threading.Event()

        def on_message_received(self, msg):
            self.q.put(msg)

        def on_error(self, exc):
            if self.error is None and not self.stopping.is_set():
                self.error = exc
                self.failed.set()
            self.stopping.wait(0.5)  # python-can's reader retries at once: no spinning

        def stop(self):
            pass

    return Feed


class Source:
    """Frames from a bus (can.Notifier to a listener) or a log (python-can's
    MessageSync at the logged pace, or at once with --fast), for the view:
    get(timeout) returns the next one or None."""

    def __init__(self, args):
        self.args = args
        self.feed = _listener_class()()
        self.msgs = open_log(args.log) if args.log else None
        self.bus = None if args.log else open_bus(args)
        self.notifier = None
        self.done = threading.Event()  # the log played to its end, or the bus failed
        self._closed = False

    @property
    def q(self):
        return self.feed.q

    @property
    def error(self) -> ToolError | None:
        e = self.feed.error
        if e is None or isinstance(e, ToolError):
            return e
        return ToolError(f"bus error: {e}")

    def start(self):
        import can
        if self.msgs is not None:
            threading.Thread(target=self._play, daemon=True).start()
        else:
            self.notifier = can.Notifier(self.bus, [self.feed], timeout=0.1)

    def _play(self):
        import can
        msgs = self.msgs if getattr(self.args, "fast", False) else can.MessageSync(self.msgs)
        try:
            for m in msgs:
                if self.feed.stopping.is_set():
                    break
                self.feed.on_message_received(m)
        finally:
            self.done.set()

    def is_alive(self) -> bool:
        """Still reading: the Notifier running without an error, or the log playing."""
        if self.msgs is not None:
            return not self.done.is_set()
        return self.notifier is not None and not self.feed.failed.is_set()

    def join(self, timeout: float | None = None) -> None:
        """Wait for the log to be played (a bus: its reader stopped by close())."""
        if self.msgs is not None:
            self.done.wait(timeout)

    def finished(self) -> bool:
        """Nothing more will come: the log played, or the bus failed."""
        return self.done.is_set() or self.feed.failed.is_set()

    def get(self, timeout: float = 0.0):
        try:
            return self.q.get(timeout=timeout) if timeout > 0 else self.q.get_nowait()
        except queue.Empty:
            return None

    def garbled(self) -> int:
        return getattr(self.bus, "garbled", 0)

    def drain(self) -> None:
        """After a stop (live): the reader stopped, then what the bus socket
        still holds queued too."""
        self._stop_reader()
        while self.bus is not None and self.feed.error is None:
            try:
                m = self.bus.recv(0.0)
            except Exception as e:
                self.feed.error = e
                break
            if m is None:
                break
            self.q.put(m)

    def _stop_reader(self):
        self.feed.stopping.set()
        if self.notifier is not None:
            self.notifier.stop(timeout=2.0)
            self.notifier = None

    def close(self):
        """Stop reading, then close the bus (errors of closing it: none)."""
        self._stop_reader()
        if self.bus is not None:
            try:
                self.bus.shutdown()
            except Exception:
                pass
            self.bus = None


def _now_of(args, state: MonitorState) -> float:
    """"Now" for ages, rates and alarms: the wall clock live, the last
    frame's time in a log."""
    if args.log:
        ts = [v.last_t for v in state.nodes.values() if v.last_t is not None]
        return max(ts) if ts else (state.first_t or 0.0)
    return time.time()


def _write_out(text: str) -> bool:
    """Print to stdout; a closed pipe (| head) is no error: False, quietly
    (stdout then goes to /dev/null, so that Python's exit flush is quiet)."""
    try:
        sys.stdout.write(text)
        sys.stdout.flush()
        return True
    except BrokenPipeError:
        try:
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
        except Exception:  # no file descriptor (a test's capture): nothing to redirect
            pass
        return False


def headless(args, state: MonitorState) -> int:
    """Read until the log ends, --duration-s passes, or SIGINT/SIGTERM; print the view."""
    import signal
    src = Source(args)
    if not args.log:
        state.since = time.time()
    stop = threading.Event()

    def on_signal(*_):
        stop.set()
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        src.start()
        dur = getattr(args, "duration_s", None)
        if dur is None:
            dur = 0.0 if args.log else HEADLESS_BUS_S
        t_end = time.monotonic() + dur if dur > 0 else None
        while not stop.is_set() and (t_end is None or time.monotonic() < t_end):
            m = src.get(0.1)
            if m is None:
                if src.finished():  # the log played (or the bus failed), all of it fed
                    break
                continue
            state.feed(m)
            for _ in range(5000):  # what is queued, then a look at the clock and the signals
                if (m := src.get()) is None:
                    break
                state.feed(m)
        src.drain()
        while (m := src.get()) is not None:  # read before the stop, then what the socket held
            state.feed(m)
        state.garbled = src.garbled()
    finally:
        src.close()
        for s, h in old.items():
            signal.signal(s, h)
    now = _now_of(args, state)
    nodes = [args.node] if getattr(args, "node_given", False) else None
    text = state.text(now, nodes, HEADLESS_WIDTH) + "\n"
    for n in nodes if nodes is not None else state.node_ids():
        if n in state.nodes:
            head = f"acceleration, node {n}: "
            text += head + sparkline(state.nodes[n].accel, HEADLESS_WIDTH - len(head)) + "\n"
    _write_out(text)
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
            if not args.log and state.since is None:
                state.since = time.time()
            src.start()
            self.set_interval(0.25, self.refresh_view)
            if getattr(args, "screenshot", None):
                self.set_timer(args.screenshot_after, self.shoot)

        def shoot(self):
            self.refresh_view()
            self.save_screenshot(os.path.basename(args.screenshot),
                                 os.path.dirname(os.path.abspath(args.screenshot)))
            self.exit()

        def view_text(self) -> str:
            now = _now_of(args, state)
            width = max(40, self.size.width - 2)  # the view's padding: one column each side
            text = "\n".join(format_rows(state.rows(self.node, now), width))
            if self.paused:
                text += "\n\n[paused: p to go on]"
            return text

        def refresh_view(self):
            for _ in range(20000):
                m = src.get()
                if m is None:
                    break
                if not self.paused:
                    state.feed(m)
            state.garbled = src.garbled()
            if src.error is not None:
                self.exit()
                return
            self.query_one("#view", Static).update(self.view_text())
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
    error = None
    try:
        make_app(args, state, src).run(headless=bool(args.screenshot))
        error = src.error  # what ended the app; closing the bus after q is no error
    finally:
        src.close()
    if error is not None:
        raise error
    return 0


def _node_given(argv) -> bool:
    args = argv if argv is not None else sys.argv[1:]
    return any(a == "--node" or a.startswith("--node=") for a in args) or \
        bool(os.environ.get("PLUMB_NODE"))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-monitor", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ap, log=True)
    ap.add_argument("--fast", action="store_true", help="--log: as fast as possible")
    ap.add_argument("--headless", action="store_true",
                    help="no UI: read (the log to its end, or --duration-s of the bus) and print the view")
    ap.add_argument("--duration-s", type=float, metavar="T",
                    help=f"--headless: stop after T seconds (a bus: default {HEADLESS_BUS_S:g}; "
                         "0: until Ctrl-C / SIGTERM; a log: default its end)")
    ap.add_argument("--screenshot", metavar="FILE.svg", help="save the UI as SVG after --screenshot-after s, then exit")
    ap.add_argument("--screenshot-after", type=float, default=2.0, metavar="S")
    a = ap.parse_args(argv)
    a.node_given = _node_given(argv)
    try:
        if not 0 <= a.node <= NODE_MAX:
            raise ToolError(f"--node must be 0..{NODE_MAX}", EXIT_USAGE)
        if a.duration_s is not None and not a.duration_s >= 0:
            raise ToolError("--duration-s must be >= 0", EXIT_USAGE)
        state = MonitorState(load_dbc(a.dbc))
        return headless(a, state) if a.headless else tui(a, state)
    except ToolError as e:
        print(f"plumb-monitor: {e}", file=sys.stderr)
        return e.code
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
