"""Alarms about one node from its decoded frames: what plumb-monitor shows
and plumb-cmd ping reports. Pure: frames and "now" in, alarms in words out
(no bus, no clock; the caller says what "now" is, in the frames' time).

Alarms (docs/formats.md, "Health alarms"):
  node lost   no HEARTBEAT for LOST_PERIODS (3) heartbeat periods or more
              (the firmware sends one every HEARTBEAT_PERIOD_S = 1 s:
              firmware/src/node.c HEARTBEAT_PERIOD_MS), counted from the
              last one, or from `since` (when listening began) when none came
  no samples  STATUS page 1 samples_received is 0, or did not grow between
              its last two reports (one cycle of the STATUS pages: 24 pages,
              one every 100 ms, 2.4 s)
  sensor fault  mode FAULT (STATUS page 0, HEARTBEAT state): the sensor
              checks raised the fault (docs/faults.md)
  out of range  the estimate is beyond the linear model's interval
              (protocol 1.6): the last ESTIMATE_INFO's out_of_range, or STATUS
              page 23's ekf_parked when that came later (unstable
              equilibrium: the state left the interval, the filter parks
              until the measurement comes back)
  reset by watchdog / fault / brownout  the node's RESET_REPORT (sent at
              start): the cause, the count, and for a fault the pc and the
              CFSR bits by name

Feed Health decoded frames (busio.Decoded: name, signals, timestamp) as
they come, ask alarms(now); alarms(frames, now) does both at once.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

from .busio import cfsr_words

HEARTBEAT_PERIOD_S = 1.0   # firmware/src/node.c HEARTBEAT_PERIOD_MS 1000
STATUS_PERIOD_S = 0.1      # firmware/src/node.c STATUS_PERIOD_MS 100: one page each
STATUS_PAGES = 24          # firmware/include/plumb/node.h PLUMB_NODE_STATUS_PAGES
LOST_PERIODS = 3.0         # node lost: no HEARTBEAT for this many periods or more
MODE_FAULT = 3             # STATUS mode, HEARTBEAT state (the DBC's choices)
# RESET_REPORT cause: the DBC's choices, '_' as ' '
RESET_CAUSES = {0: "power on", 1: "pin", 2: "software", 3: "watchdog", 4: "fault", 5: "brownout",
                7: "unknown"}
ALARM_CAUSES = {3, 4, 5}   # watchdog, fault, brownout: a reset that is an alarm


@dataclass
class Alarm:
    kind: str   # node_lost, no_samples, sensor_fault, out_of_range, fault_reset
    text: str   # in words, without the node

    @property
    def short(self) -> str:
        return self.kind.replace("_", " ")

    def __str__(self) -> str:
        return self.text


def _num(x) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _secs(s: float) -> str:
    return f"{s:.1f} s"


@dataclass
class Health:
    """One node's frames, reduced to what the alarms need."""
    since: float | None = None                 # listening began (frames' time)
    period_s: float = HEARTBEAT_PERIOD_S
    last_heartbeat: float | None = None
    first_frame: float | None = None
    last_frame: float | None = None
    received: list = field(default_factory=list)  # (t, samples_received), the last 3
    mode: int | None = None
    reset: dict = field(default_factory=dict)      # RESET_REPORT signals (both pages)
    estimates: int = 0
    infos: int = 0                                 # ESTIMATE_INFO frames (an estimate's last)
    info: dict = field(default_factory=dict)       # the last ESTIMATE_INFO's ekf bits, and its t
    ekf_range: dict = field(default_factory=dict)  # the last STATUS page 23, and its t

    def feed(self, d) -> None:
        """One decoded frame of this node (busio.Decoded)."""
        t, sig = d.timestamp, d.signals
        if self.first_frame is None:
            self.first_frame = t
        self.last_frame = t if self.last_frame is None else max(self.last_frame, t)
        if d.name == "HEARTBEAT":
            self.last_heartbeat = t
            st = _num(sig.get("state"))
            if st is not None:
                self.mode = int(st)
        elif d.name == "STATUS":
            page = _num(sig.get("page"))
            if page == 0 and _num(sig.get("mode")) is not None:
                self.mode = int(sig["mode"])
            elif page == 1 and _num(sig.get("samples_received")) is not None:
                self.received = (self.received + [(t, int(sig["samples_received"]))])[-3:]
            elif page == 23 and _num(sig.get("ekf_parked")) is not None:
                self.ekf_range = {"t": t, "parked": int(sig["ekf_parked"]),
                                  "exits": _num(sig.get("range_exits"))}
        elif d.name == "RESET_REPORT":
            if _num(sig.get("page")) == 0:
                self.reset = {}
            self.reset.update({k: v for k, v in sig.items() if k != "page"})
        elif d.name == "ESTIMATE":
            self.estimates += 1
        elif d.name == "ESTIMATE_INFO":
            self.infos += 1
            # a 1.5 node sends no such bits: None, not an alarm
            self.info = {"t": t, **{k: _num(sig.get(k)) for k in ("out_of_range", "step", "diverged")}}

    def heard_heartbeat(self) -> bool:
        return self.last_heartbeat is not None

    def samples_known(self) -> bool:
        """Whether the frames say anything about samples yet (a page 1, or an
        estimate: its ESTIMATE_INFO, the last of its three frames, so that
        what it says of the estimate is in too)."""
        return bool(self.received) or self.infos > 0

    def estimate_known(self) -> bool:
        """An ESTIMATE_INFO heard (what it says of the estimate: out of
        range, protocol 1.6), or STATUS page 1 says no samples came (so no
        estimate will)."""
        return self.infos > 0 or (bool(self.received) and self.received[-1][1] == 0)

    def out_of_range(self) -> bool | None:
        """The ekf out of the linear model's interval now: the newer of the
        last ESTIMATE_INFO's out_of_range and STATUS page 23's ekf_parked;
        None when neither said (another protocol version, no telemetry)."""
        said = [(x["t"], bool(v)) for x, v in ((self.info, self.info.get("out_of_range")),
                                              (self.ekf_range, self.ekf_range.get("parked")))
                if x and v is not None]
        return max(said, key=lambda s: s[0])[1] if said else None

    def range_words(self) -> str:
        """Why the estimate is out of range, in words (for the alarm)."""
        text = "the state is beyond the linear model's interval (not valid)"
        if self.ekf_range.get("parked"):
            text = ("unstable equilibrium: the state left the linear model's interval; "
                    "parked, not valid, until the measurement comes back")
        exits = self.ekf_range.get("exits")
        if exits is not None and exits > 0:
            text += f" ({int(exits)} range exit{'s' if exits != 1 else ''})"
        return text

    def alarms(self, now: float, lost_periods: float = LOST_PERIODS) -> list[Alarm]:
        out = []
        limit = lost_periods * self.period_s
        ref = self.last_heartbeat
        if ref is not None:
            age = now - ref
            if age >= limit:
                out.append(Alarm("node_lost", f"node lost: no HEARTBEAT for {_secs(age)} (limit "
                                              f"{lost_periods:g} periods of {self.period_s:g} s)"
                                 + self._last_frame_note(now)))
        else:
            start = self.since if self.since is not None else self.first_frame
            if start is not None and now - start >= limit:
                out.append(Alarm("node_lost", f"node lost: no HEARTBEAT in {_secs(now - start)} (one "
                                              f"is due every {self.period_s:g} s)"
                                 + self._last_frame_note(now)))
        if self.received:
            t1, n1 = self.received[-1]
            if n1 == 0:
                out.append(Alarm("no_samples", "no samples: samples_received 0 (STATUS page 1: "
                                               "none since the node started)"))
            elif len(self.received) >= 2 and self.received[-2][1] == n1:  # (a reset: lower)
                t0 = self.received[-2][0]
                out.append(Alarm("no_samples", f"no samples: samples_received stays at {n1} "
                                               f"(STATUS page 1, over {_secs(t1 - t0)})"))
        if self.mode == MODE_FAULT:
            out.append(Alarm("sensor_fault", "sensor fault: mode FAULT (rejected samples in a row, "
                                             "docs/faults.md)"))
        if self.out_of_range():
            out.append(Alarm("out_of_range", "out of range: " + self.range_words()))
        cause = _num(self.reset.get("cause"))
        if cause is not None and int(cause) in ALARM_CAUSES:
            out.append(Alarm("fault_reset", "reset by " + reset_words(self.reset)))
        return out

    def _last_frame_note(self, now: float) -> str:
        if self.last_frame is None or self.last_frame == self.last_heartbeat:
            return "; no frames from it since" if self.last_heartbeat is not None else ""
        age = now - self.last_frame
        return f"; its last frame {_secs(max(0.0, age))} ago"


def reset_words(r: dict, names: dict | None = None) -> str:
    """A RESET_REPORT in words: 'fault, 3 watchdog/fault resets since power-on;
    pc 0x08001234, cfsr 0x02000000 (DIVBYZERO)'; names: cause -> word (the
    DBC's choices; default RESET_CAUSES)."""
    c = _num(r.get("cause"))
    names = names or RESET_CAUSES
    cause = (names.get(int(c), f"cause {int(c)}").replace("_", " ") if c is not None
             else "cause ?")
    text = cause
    if _num(r.get("count")) is not None:
        text += f", {int(r['count'])} watchdog/fault resets since power-on"
    pc, cfsr = _num(r.get("pc")), _num(r.get("cfsr"))
    if (pc or cfsr):
        text += f"; pc 0x{int(pc or 0):08x}"
        if cfsr is not None:
            text += f", cfsr 0x{int(cfsr):08x} ({cfsr_words(int(cfsr))})"
    return text


def alarms(frames, now: float, since: float | None = None,
           lost_periods: float = LOST_PERIODS) -> list[Alarm]:
    """The alarms of one node's decoded frames (busio.Decoded, any order of
    arrival as received) at `now`; `since`: when listening began."""
    h = Health(since=since)
    for d in frames:
        h.feed(d)
    return h.alarms(now, lost_periods)
