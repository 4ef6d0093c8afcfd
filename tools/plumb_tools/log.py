"""plumb-log: record the bus to a CAN log in the format the file name asks
for (candump .log, .asc, .blf, .trc, .csv, .db: python-can's writers), and
optionally a CSV of the decoded plumb signals, rotating by size or time,
stopping cleanly.

python-can does the work: can.Notifier reads the bus and hands every frame
to can.Logger (can.SizedRotatingLogger with --rotate-mb / --rotate-s); the
format follows -o's extension (python-can's writer for it). The text
formats (.log, .asc, .trc, .csv) are flushed at least every 0.2 s, in whole
lines, so a log cut by a power loss or a kill ends on a complete frame;
.blf is written in python-can's compressed containers (128 KB) and .db by
its SQLite writer (a commit every few seconds): both are complete once
plumb-log stops. Ctrl-C / SIGTERM read what the socket still holds, close
the files and print the totals. Rotation: the file named by -o (or --csv)
is always the one being written; each finished part is renamed
NAME.1.EXT, NAME.2.EXT, ... in recording order (so the parts, then NAME.EXT,
are the whole recording, and every part opens in the usual tools).
"""
from __future__ import annotations

import argparse
import os
import signal
import sys
import threading
import time

from .busio import (EXIT_USAGE, Protocol, ToolError, add_bus_args, bus_name, garbled_note, load_dbc,
                    open_bus)

# -o's extension -> (what it is, who reads it); python-can writes each
FORMATS = {
    ".log": "candump -l: \"(SECONDS.MICROS) IFACE ID#DATA R\", one frame per line; canplayer -I,\n"
            "       cantools plot / decode, python-can, plumb-monitor --log, plumb-plot read it",
    ".asc": "Vector ASCII log (CANalyzer / CANoe, python-can, cantools)",
    ".blf": "Vector binary logging format (CANalyzer / CANoe, python-can), compressed",
    ".trc": "PEAK trace, version 2.1 (PCAN-View, python-can); remote and error\n"
            "       frames are left out (python-can's TRCWriter does not write them)",
    ".csv": "python-can's CSV: timestamp,arbitration_id,extended,remote,error,dlc,data\n"
            "       (data base64; not the decoded signals: that is --csv)",
    ".db": "SQLite, table messages (python-can's SqliteWriter); no rotation",
}
MF4 = ".mf4"  # python-can writes it only with asammdf installed
ROTATING = {".log", ".asc", ".blf", ".trc", ".csv"}  # what SizedRotatingLogger can rotate
TEXT = {".log", ".asc", ".trc", ".csv"}              # flushed every 0.2 s
DECODED_HEADER = "t_s,id,message,signal,value\n"

EPILOG = """formats (-o FILE: by its extension; every plumb reader reads them all):
""" + "\n".join(f"  {ext:<4} {what}" for ext, what in FORMATS.items()) + """
  .mf4 ASAM MDF4, when the asammdf package is installed (pip install asammdf)
  --csv FILE  t_s,id,message,signal,value: one row per decoded signal of this
       node's plumb frames (unknown frames are counted, not written)
Another extension is refused before the bus is opened (exit 2).

rotation (--rotate-mb N, --rotate-s S; not for .db): FILE is always the file
being written; each finished part becomes NAME.1.EXT, NAME.2.EXT, ... in order
(run.1.log, run.2.log, ..., then run.log).

examples:
  plumb-log --can vcan0 -o run.log
  plumb-log --can vcan0 -o run.blf --csv run-signals.csv --rotate-mb 64
  plumb-log --slcan /dev/ttyUSB0 -o bench.asc --duration-s 60

exit status: 0 done (SLCAN lines that do not parse are skipped, counted in
the totals); 1 bus error (interface missing or down, port absent, SLCAN link
lost: what came before it is written) or a file cannot be written; 2 usage
(also an extension plumb-log does not write, rotation of a .db).
"""


def output_format(path: str, what: str = "-o") -> str:
    """The extension of a log to write, or a usage error naming the formats."""
    ext = os.path.splitext(path)[1].lower()
    if ext == MF4:
        try:
            import asammdf  # noqa: F401
        except ImportError:
            raise ToolError(f"{what} {path}: .mf4 needs the asammdf package (pip install "
                            f"asammdf); or write {' '.join(FORMATS)}", EXIT_USAGE) from None
        return ext
    if ext not in FORMATS:
        raise ToolError(f"{what} {path}: unknown log format {ext or '(no extension)'}; plumb-log "
                        f"writes {' '.join(FORMATS)} (and .mf4 with asammdf)", EXIT_USAGE)
    return ext


def _writer_kwargs(ext: str, iface: str) -> dict:
    # candump lines name the interface: the message's channel, else this one
    return {"channel": iface} if ext == ".log" else {}


def candump_line(msg, iface: str = "vcan0") -> str:
    """One frame as python-can's candump writer (what plumb-log writes to a
    .log) puts it: "(SECONDS.MICROS) IFACE ID#DATA R" (IFACE: the message's
    channel, else iface). For tests and tools that build candump logs."""
    import io

    import can
    buf = io.StringIO()
    w = can.CanutilsLogWriter(buf, channel=iface)
    w.on_message_received(msg)
    return buf.getvalue()


def _make_rotating(base: str, max_bytes: int | None, max_s: float | None, factory=None, **kwargs):
    """A can.SizedRotatingLogger writing `base`, rolling over past max_bytes
    or max_s seconds; finished parts renamed NAME.1.EXT, NAME.2.EXT, ...
    factory(filename): the writer for a file (default: python-can's for
    the extension)."""
    import can

    class PartsLogger(can.SizedRotatingLogger):
        _supported_formats = ROTATING

        def __init__(self):
            self.max_s, self._factory, self._opened = max_s, factory, time.monotonic()
            super().__init__(base, max_bytes=max_bytes or 0, **kwargs)
            root, ext = os.path.splitext(base)
            # the part just finished: NAME.<rollovers so far + 1>.EXT
            self.namer = lambda _default: f"{root}.{self.rollover_count + 1}{ext}"

        def _get_new_writer(self, filename):
            w = self._factory(filename) if self._factory else super()._get_new_writer(filename)
            self._opened = time.monotonic()
            return w

        def should_rollover(self, msg) -> bool:
            return super().should_rollover(msg) or bool(
                self.max_s and time.monotonic() - self._opened >= self.max_s)

        def parts(self) -> list[str]:
            root, ext = os.path.splitext(base)
            return [f"{root}.{i}{ext}" for i in range(1, self.rollover_count + 1)] + [base]

    return PartsLogger()


def _decoded_writer_class():
    import can

    class DecodedCsvWriter(can.io.generic.TextIOMessageWriter):
        """t_s,id,message,signal,value rows of the node's plumb frames (a
        python-can writer, so that SizedRotatingLogger rotates it)."""

        def __init__(self, file, proto: Protocol, **kwargs):
            super().__init__(file, mode="w")
            self.proto = proto
            self.file.write(DECODED_HEADER)

        def on_message_received(self, msg):
            d = self.proto.decode(msg)  # None: counted in proto.unknown
            if d is not None:
                self.file.write("".join(f"{msg.timestamp:.6f},{msg.arbitration_id:03X},{d.name},{k},{v}\n"
                                        for k, v in d.signals.items()))

    return DecodedCsvWriter


class _Single:
    """A writer that does not rotate, with the PartsLogger interface."""

    def __init__(self, writer, path: str):
        self.writer, self.path = writer, path

    def on_message_received(self, msg):
        self.writer.on_message_received(msg)

    def stop(self):
        self.writer.stop()

    def parts(self) -> list[str]:
        return [self.path]


class Recorder:
    """The Notifier's listener: each frame to the log (and the decoded CSV),
    counted; flush() (the main thread, every 0.2 s) pushes the text formats'
    whole lines to the files; an error in the reader thread (the SLCAN link
    lost, a file that cannot be written) stops the recording."""

    def __init__(self, sinks, flushable):
        self.sinks, self.flushable = sinks, flushable
        self.lock = threading.Lock()
        self.frames = 0
        self.error: Exception | None = None
        self.failed = threading.Event()
        self.stopping = threading.Event()

    def on_message_received(self, msg):
        with self.lock:
            for s in self.sinks:
                s.on_message_received(msg)
            self.frames += 1

    __call__ = on_message_received

    def on_error(self, exc: Exception):
        if self.error is None:
            self.error = exc
        self.failed.set()
        self.stopping.wait(0.5)  # python-can's reader loops on: no spinning until stopped

    def stop(self):  # Notifier.stop(): the files are closed by the caller, after the drain
        pass

    def flush(self):
        with self.lock:
            for s in self.flushable:
                f = getattr(s.writer, "file", None)
                if f is not None and not f.closed:
                    f.flush()


def _open_sink(path: str, ext: str, max_bytes, max_s, iface: str, factory=None):
    import can
    try:
        if max_bytes or max_s:
            return _make_rotating(path, max_bytes, max_s, factory, **_writer_kwargs(ext, iface))
        w = factory(path) if factory else can.Logger(path, **_writer_kwargs(ext, iface))
        return _Single(w, path)
    except OSError as e:
        raise ToolError(f"cannot write {path}: {e.strerror or e}") from e


def _as_tool_error(e: Exception) -> ToolError:
    import can
    if isinstance(e, ToolError):
        return e
    if isinstance(e, OSError):
        return ToolError(f"cannot write: {e.filename or ''}{': ' if e.filename else ''}"
                         f"{e.strerror or e}")
    if isinstance(e, can.CanError):
        return ToolError(f"bus error: {e}")
    return ToolError(f"{type(e).__name__}: {e}")


def _check_folder(path: str) -> None:
    """A file in a folder that is missing or not writable: refused before
    the bus is opened (python-can's SQLite writer would fail in its thread)."""
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise ToolError(f"cannot write {path}: no such folder {folder}")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise ToolError(f"cannot write {path}: the folder {folder} is not writable")


def _parts_text(parts: list[str]) -> str:
    if len(parts) <= 2:
        return ", ".join(parts)
    return f"{parts[0]} ... {parts[-1]} ({len(parts)} files)"


def run(a) -> int:
    import can
    if a.rotate_mb is not None and a.rotate_mb <= 0:
        raise ToolError("--rotate-mb must be > 0", EXIT_USAGE)
    if a.rotate_s is not None and a.rotate_s <= 0:
        raise ToolError("--rotate-s must be > 0", EXIT_USAGE)
    ext = output_format(a.output)
    rotate = bool(a.rotate_mb or a.rotate_s)
    if rotate and ext not in ROTATING:
        raise ToolError(f"--rotate-mb / --rotate-s: python-can cannot rotate a {ext} log; rotate "
                        f"one of {' '.join(sorted(ROTATING))}", EXIT_USAGE)
    if a.csv and os.path.abspath(a.csv) == os.path.abspath(a.output):
        raise ToolError("--csv and -o name the same file", EXIT_USAGE)
    for path in [a.output] + ([a.csv] if a.csv else []):
        _check_folder(path)
    proto = Protocol(load_dbc(a.dbc), a.node) if a.csv else None
    bus = open_bus(a)
    iface = a.can or ("slcan0" if a.slcan else "can0")  # the candump log's interface name
    max_bytes = int(a.rotate_mb * 1e6) if a.rotate_mb else None
    sinks = []
    notifier = None
    stop = threading.Event()

    def on_signal(*_):
        stop.set()
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        sinks.append(_open_sink(a.output, ext, max_bytes, a.rotate_s, iface))
        if a.csv:
            cls = _decoded_writer_class()
            sinks.append(_open_sink(a.csv, ".csv", max_bytes, a.rotate_s, iface,
                                    factory=lambda fn: cls(fn, proto)))
        rec = Recorder(sinks, [s for s in sinks if ext in TEXT or s is not sinks[0]])
        notifier = can.Notifier(bus, [rec], timeout=0.05)
        print(f"plumb-log: recording {bus_name(a)} to {a.output}", file=sys.stderr, flush=True)
        t_end = time.monotonic() + a.duration_s if a.duration_s else None
        while not stop.is_set() and not rec.failed.is_set():
            left = None if t_end is None else t_end - time.monotonic()
            if left is not None and left <= 0:
                break
            stop.wait(0.2 if left is None else min(0.2, left))
            rec.flush()
        rec.stopping.set()
        notifier.stop()
        notifier = None
        if rec.error is None:
            try:
                while (msg := bus.recv(0.0)) is not None:  # what the socket still holds
                    rec.on_message_received(msg)
            except Exception as e:  # the link went at the very end: what came is written
                rec.error = e
        if rec.error is not None:
            raise _as_tool_error(rec.error)
    finally:
        for s, h in old.items():
            signal.signal(s, h)
        if notifier is not None:
            notifier.stop()
        close_error = None
        for s in sinks:
            try:
                s.stop()
            except Exception as e:  # a full disk at the last write
                close_error = close_error or e
        bus.shutdown()
    if close_error is not None:
        raise _as_tool_error(close_error)
    files = ", ".join(_parts_text(s.parts()) for s in sinks)
    print(f"plumb-log: {rec.frames} frames to {files}" + (f" ({proto.unknown} not plumb frames of "
          f"node {a.node}, not in the CSV)" if a.csv else "") + garbled_note(bus), file=sys.stderr)
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="plumb-log", description=__doc__.split("\n\n")[0],
                                 epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_bus_args(ap, log=False)
    ap.add_argument("-o", "--output", required=True, metavar="FILE",
                    help="the log to write; its extension picks the format (below)")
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
