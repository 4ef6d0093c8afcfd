"""plumb-log: record the bus to a candump -l log (and a CSV of the decoded
plumb signals), rotating by size or time, stopping cleanly.

Lines are written whole, in batches of at most 0.2 s (one write of complete
lines each, flushed), so a log cut by a power loss or a kill ends on a
complete frame; Ctrl-C / SIGTERM write what was received, close the files
and print the totals. Rotation: FILE is the first
file, then the extension keeps its place: run.log, run.1.log, run.2.log, ...
(run.csv, run.1.csv, ... alike), so every part opens in the usual tools.
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import time

from .busio import EXIT_USAGE, Protocol, ToolError, add_bus_args, garbled_note, load_dbc, open_bus

EPILOG = """formats:
  log  candump -l: "(SECONDS.MICROS) IFACE ID#DATA", one frame per line; replays with
       canplayer -I FILE, reads with candump-aware tools (cantools plot, python-can)
  csv  t_s,id,message,signal,value: one row per decoded signal of this node's
       frames (unknown frames are counted, not written)

examples:
  plumb-log --can vcan0 -o run.log
  plumb-log --can vcan0 -o run.log --csv run.csv --rotate-mb 64
  plumb-log --slcan /dev/ttyUSB0 -o bench.log --duration-s 60

exit status: 0 done (SLCAN lines that do not parse are skipped, counted in
the totals); 1 bus error (interface missing or down, port absent, SLCAN link
lost: what came before it is written) or a file cannot be written; 2 usage.
"""


class Rotating:
    """A text file that continues as NAME.1.EXT, NAME.2.EXT, ... past a size or age."""

    def __init__(self, path: str, max_bytes: int | None, max_s: float | None, header: str = ""):
        self.base, self.max_bytes, self.max_s, self.header = path, max_bytes, max_s, header
        self.index, self.f, self.files = 0, None, []
        self._open()

    def _open(self):
        root, ext = os.path.splitext(self.base)
        path = self.base if self.index == 0 else f"{root}.{self.index}{ext}"
        try:
            self.f = open(path, "w")
        except OSError as e:
            raise ToolError(f"cannot write {path}: {e.strerror}") from e
        self.files.append(path)
        self.opened, self.size = time.monotonic(), 0
        if self.header:
            self.f.write(self.header)
            self.size += len(self.header)

    def write(self, lines):
        """Whole lines (a str or a list of them): written, rotating before a
        line that would start past the size limit or the age, then flushed."""
        if isinstance(lines, str):
            lines = [lines]
        chunk = []
        for line in lines:
            if (self.max_bytes and self.size >= self.max_bytes) or \
                    (self.max_s and time.monotonic() - self.opened >= self.max_s):
                self.f.write("".join(chunk))
                chunk = []
                self._rotate()
            chunk.append(line)
            self.size += len(line)
        self.f.write("".join(chunk))
        self.f.flush()

    def _rotate(self):
        self.f.close()
        self.index += 1
        self._open()

    def close(self):
        if self.f:
            self.f.close()
            self.f = None


def candump_line(msg, iface: str) -> str:
    if msg.is_error_frame:
        ident = f"{0x20000000 | msg.arbitration_id:08X}"
    elif msg.is_extended_id:
        ident = f"{msg.arbitration_id:08X}"
    else:
        ident = f"{msg.arbitration_id:03X}"
    data = "R" if msg.is_remote_frame else bytes(msg.data).hex().upper()
    return f"({msg.timestamp:.6f}) {iface} {ident}#{data}\n"


def run(a) -> int:
    if a.rotate_mb is not None and a.rotate_mb <= 0:
        raise ToolError("--rotate-mb must be > 0", EXIT_USAGE)
    if a.rotate_s is not None and a.rotate_s <= 0:
        raise ToolError("--rotate-s must be > 0", EXIT_USAGE)
    proto = Protocol(load_dbc(a.dbc), a.node) if a.csv else None
    bus = open_bus(a)
    iface = a.can or "slcan0"
    max_bytes = int(a.rotate_mb * 1e6) if a.rotate_mb else None
    out = Rotating(a.output, max_bytes, a.rotate_s)
    csv = Rotating(a.csv, max_bytes, a.rotate_s, "t_s,id,message,signal,value\n") if a.csv else None
    stop = {"now": False}

    def on_signal(*_):
        stop["now"] = True
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    frames = unknown = 0
    t_end = time.monotonic() + a.duration_s if a.duration_s else None
    lines, rows, t_flush = [], [], time.monotonic()

    def flush():
        nonlocal lines, rows, t_flush
        if lines:
            out.write(lines)
        if rows:
            csv.write(rows)
        lines, rows, t_flush = [], [], time.monotonic()
    try:
        while not stop["now"] and (t_end is None or time.monotonic() < t_end):
            msg = bus.recv(0.05)
            if msg is not None:
                lines.append(candump_line(msg, iface))
                frames += 1
                if csv is not None:
                    d = proto.decode(msg)
                    if d is None:
                        unknown += 1
                    else:
                        rows += [f"{msg.timestamp:.6f},{msg.arbitration_id:03X},{d.name},{k},{v}\n"
                                 for k, v in d.signals.items()]
            if len(lines) >= 2000 or time.monotonic() - t_flush >= 0.2:
                flush()
        while True:  # what the socket still holds when asked to stop
            msg = bus.recv(0.0)
            if msg is None:
                break
            lines.append(candump_line(msg, iface))
            frames += 1
        flush()
    except ToolError:  # the SLCAN link lost: keep what came before
        flush()
        raise
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        out.close()
        if csv is not None:
            csv.close()
        bus.shutdown()
    files = ", ".join(out.files + (csv.files if csv else []))
    print(f"plumb-log: {frames} frames to {files}" + (f" ({unknown} not plumb frames of node "
          f"{a.node}, not in the CSV)" if csv else "") + garbled_note(bus), file=sys.stderr)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-log", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ap, log=False)
    ap.add_argument("-o", "--output", required=True, metavar="FILE", help="candump -l log to write")
    ap.add_argument("--csv", metavar="FILE", help="also write the decoded signals as CSV")
    ap.add_argument("--rotate-mb", type=float, metavar="N", help="start a new file every N MB")
    ap.add_argument("--rotate-s", type=float, metavar="S", help="start a new file every S seconds")
    ap.add_argument("--duration-s", type=float, metavar="T", help="stop after T seconds")
    a = ap.parse_args(argv)
    try:
        return run(a)
    except ToolError as e:
        print(f"plumb-log: {e}", file=sys.stderr)
        return e.code


if __name__ == "__main__":
    sys.exit(main())
