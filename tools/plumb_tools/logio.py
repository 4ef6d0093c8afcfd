"""CAN logs in every format python-can reads, for every plumb reader
(plumb-monitor --log, plumb-plot, busio.open_log).

open_log(path) returns the frames of a log as python-can Messages, read by
python-can's can.LogReader, whose format follows the file name:

  .log   candump -l / -L ("(SECONDS.MICROS) IFACE ID#DATA"; plumb-log, candump,
         plumb-replay --to-candump)
  .asc   Vector ASCII (absolute times: the header's date + the offsets)
  .blf   Vector binary logging format
  .trc   PEAK trace (versions 1.0 .. 2.1)
  .csv   python-can's CSV: header timestamp,arbitration_id,extended,remote,
         error,dlc,data (data base64)
  .db    SQLite, python-can's table "messages"
  .mf4   ASAM MDF 4 (only with the asammdf package installed)
  FILE.EXT.gz  any of the text ones gzip-compressed

A .csv is a CAN log only with python-can's header: is_can_log(path) tells
it apart from plumb's own CSVs (an estimates or recording CSV, plumb-log
--csv's decoded signals: all have a t_s column, docs/formats.md). Everything
a user can get wrong (no such file, an extension python-can does not read,
a file that does not parse, .mf4 without asammdf) is a ToolError (exit 1:
an input error) naming the file.
"""
from __future__ import annotations

import gzip
import os

from .busio import EXIT_BUS, ToolError

# what can.LogReader reads, by suffix (python-can 4.x: can.io.player.MESSAGE_READERS)
READ_FORMATS = {
    ".log": "candump -l / -L",
    ".asc": "Vector ASC",
    ".blf": "Vector BLF",
    ".trc": "PEAK TRC",
    ".csv": "python-can CSV",
    ".db": "SQLite (python-can)",
    ".mf4": "ASAM MDF4 (needs asammdf)",
}
# the first columns of python-can's CSV (can.CSVWriter)
CAN_CSV_HEADER = ("timestamp", "arbitration_id", "extended", "remote", "error", "dlc", "data")


def log_suffix(path: str) -> str:
    """The format suffix of a log name: '.asc' for run.asc and run.asc.gz,
    '' when there is none."""
    name = os.path.basename(str(path)).lower()
    root, ext = os.path.splitext(name)
    if ext == ".gz":
        ext = os.path.splitext(root)[1]
    return ext


def formats_text() -> str:
    return ", ".join(f"{ext} ({what})" for ext, what in READ_FORMATS.items())


def _csv_header(path: str) -> list[str] | None:
    """The first line of a (possibly gzipped) CSV split at commas, None if
    it cannot be read as text."""
    opener = gzip.open if str(path).lower().endswith(".gz") else open
    try:
        with opener(path, "rt", errors="strict") as f:
            line = f.readline(4096)
    except (OSError, UnicodeDecodeError, EOFError):
        return None
    return [c.strip() for c in line.strip().split(",")]


def is_can_log(path: str) -> bool:
    """True if python-can reads `path` as a CAN log: an extension of
    READ_FORMATS, and for .csv python-can's header (timestamp,arbitration_id,
    ...), not plumb's t_s column (an estimates or recording CSV,
    plumb-log --csv). Looks at the name and a .csv's first line only; a file
    that cannot be read is no CAN log."""
    ext = log_suffix(path)
    if ext not in READ_FORMATS:
        return False
    if ext != ".csv":
        return True
    header = _csv_header(path)
    if not header or "t_s" in header:
        return False
    return tuple(header[:len(CAN_CSV_HEADER)]) == CAN_CSV_HEADER


def open_log(path: str) -> list:
    """The messages of a CAN log in any format python-can reads, in file
    order (ToolError for a missing file, an unknown extension or a file
    that does not parse)."""
    import can
    path = os.fspath(path)
    if not os.path.exists(path):
        raise ToolError(f"{path}: no such file")
    if os.path.isdir(path):
        raise ToolError(f"{path}: a directory, not a CAN log")
    ext = log_suffix(path)
    if ext not in READ_FORMATS:
        raise ToolError(f"{path}: not a CAN log format python-can reads (the name must end in "
                        f"{' '.join(READ_FORMATS)}; {ext or 'no extension'} given)")
    what = READ_FORMATS[ext]
    if ext == ".csv" and not is_can_log(path):
        header = _csv_header(path)
        hint = (" (a plumb CSV with a t_s column: estimates, recording or plumb-log --csv; "
                "plumb-plot reads an estimates CSV)" if header and "t_s" in header else "")
        seen = (",".join(header or []) or "empty")[:80]
        raise ToolError(f"{path}: not a python-can CSV log: its header is {seen}, not "
                        f"{','.join(CAN_CSV_HEADER)}{hint}")
    kwargs = {"relative_timestamp": False} if ext == ".asc" and not path.lower().endswith(".gz") else {}
    try:
        reader = can.LogReader(path, **kwargs)
        try:
            return list(reader)
        finally:
            try:
                reader.stop()
            except Exception:
                pass
    except NotImplementedError as e:  # .mf4 without asammdf
        raise ToolError(f"{path}: {what}: {e} (pip install asammdf)") from e
    except Exception as e:  # each reader raises its own (ValueError, struct.error, sqlite3 ...)
        raise ToolError(f"{path}: not a {what} log: {type(e).__name__}: {e}"[:300], EXIT_BUS) from e
