"""plumb-log on python-can's virtual bus: every format the file name asks
for (python-can's writers), read back by python-can with the same frames;
an unknown extension refused before the bus is opened; the decoded CSV;
rotation (by size and by time) into parts python-can reads; a clean stop on
SIGINT / SIGTERM. And logio: every format python-can reads, python-can's
CSV told apart from plumb's estimates CSV."""
from __future__ import annotations

import gzip
import os
import signal
import struct
import threading
import time

import can
import can.interfaces.virtual
import pytest

from plumb_tools import busio, log, logio
from plumb_tools.recording import EST_COLUMNS

FORMATS = [".log", ".asc", ".blf", ".trc", ".csv", ".db"]


def frames(n):
    for i in range(n):
        yield can.Message(arbitration_id=0x200, data=struct.pack("<ff", 1e-3 * i, 9.8e-3 * i),
                          is_extended_id=False)
        yield can.Message(arbitration_id=0x123, data=bytes([i & 0xFF]), is_extended_id=False)
    yield can.Message(arbitration_id=0x1ABCDE0, data=b"\x01\x02\x03", is_extended_id=True)


def key(msgs):
    return [(m.arbitration_id, m.is_extended_id, bytes(m.data)) for m in msgs]


def _wait(cond, what, timeout=120):
    end = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > end:
            raise AssertionError(f"timed out waiting for {what}")
        time.sleep(0.01)


def record(channel, argv, batches, sig=signal.SIGINT, between=None):
    """plumb-log on the virtual `channel` (in this thread, as a user runs it)
    while a feeder sends `batches` of frames: each once plumb-log's bus
    exists, the next once plumb-log has taken every frame of the one
    before (its bus queue empty) and `between()` holds; then it stops
    plumb-log as a user would (sig)."""
    def feed():
        try:
            _wait(lambda: can.interfaces.virtual.channels.get(channel), "plumb-log's bus")
            b = can.Bus(interface="virtual", channel=channel)
            try:
                for i, batch in enumerate(batches):
                    if i and between is not None:
                        _wait(between, "the condition between batches")
                    for m in batch:
                        b.send(m)
                    _wait(lambda: not any(q.qsize() for q in can.interfaces.virtual.channels[channel]),
                          "plumb-log taking every frame")
            finally:
                b.shutdown()
        finally:
            os.kill(os.getpid(), sig)  # plumb-log's handler: stop, drain, close, return
    t = threading.Thread(target=feed)
    t.start()
    try:
        rc = log.main(["--can", channel, "--duration-s", "300", *argv])
    finally:
        t.join()
    return rc


@pytest.fixture
def virtual(monkeypatch):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")


@pytest.mark.parametrize("ext", FORMATS)
def test_each_format_reads_back(virtual, tmp_path, capsys, request, ext):
    out = tmp_path / f"run{ext}"
    sent = list(frames(100))
    rc = record(request.node.name, ["-o", str(out)], [sent], sig=signal.SIGTERM)
    err = capsys.readouterr().err
    assert rc == 0, err
    assert f"{len(sent)} frames to {out}" in err
    got = list(can.LogReader(str(out)))
    assert len(got) == len(sent)
    assert key(got) == key(sent)
    assert key(busio.open_log(str(out))) == key(sent)  # and every plumb reader reads it
    if ext in (".log", ".csv", ".trc", ".asc"):
        assert out.read_text().endswith("\n")  # whole lines
    assert sorted(os.listdir(tmp_path)) == [out.name]


def test_candump_log_is_candump(virtual, tmp_path, capsys, request):
    """.log: candump -l lines (what canplayer and cantools read)."""
    out = tmp_path / "run.log"
    rc = record(request.node.name, ["-o", str(out)], [list(frames(3))])
    assert rc == 0
    lines = out.read_text().splitlines()
    assert len(lines) == 7
    assert lines[0].startswith("(") and f") {request.node.name} 200#" in lines[0]
    assert " 01ABCDE0#010203" in lines[-1]  # 29-bit: 8 hex digits


@pytest.mark.parametrize("name", ["run.xyz", "run", "run.txt", "run.log.gz"])
def test_unknown_extension_is_refused_before_the_bus(tmp_path, capsys, name, monkeypatch):
    monkeypatch.delenv("PLUMB_TEST_VIRTUAL_BUS", raising=False)
    out = tmp_path / name
    # a SocketCAN interface that does not exist: opening it would be exit 1
    rc = log.main(["--can", "nosuchcan7", "-o", str(out), "--duration-s", "0.1"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert "unknown log format" in err and ".asc" in err and ".blf" in err
    assert "Traceback" not in err and err.count("\n") == 1
    assert os.listdir(tmp_path) == []


def test_db_rotation_refused(tmp_path, capsys, monkeypatch):
    monkeypatch.delenv("PLUMB_TEST_VIRTUAL_BUS", raising=False)
    rc = log.main(["--can", "nosuchcan7", "-o", str(tmp_path / "a.db"), "--rotate-mb", "1"])
    assert rc == 2 and "cannot rotate a .db" in capsys.readouterr().err
    assert os.listdir(tmp_path) == []


def _parts(tmp_path, stem, ext):
    """NAME.1.EXT, NAME.2.EXT, ..., then NAME.EXT: the recording in order."""
    found = {p for p in os.listdir(tmp_path)
             if p.endswith(ext) and (p == stem + ext or p.startswith(stem + "."))}
    names = [f"{stem}.{i}{ext}" for i in range(1, len(found))] + [f"{stem}{ext}"]
    assert set(names) == found
    return [tmp_path / n for n in names]


def test_log_csv_rotation(virtual, tmp_path, capsys, request):
    out, csv = tmp_path / "bus.log", tmp_path / "bus.csv"
    sent = list(frames(200))
    rc = record(request.node.name, ["-o", str(out), "--csv", str(csv), "--rotate-mb", "0.004"],
                [sent])
    assert rc == 0
    err = capsys.readouterr().err
    assert f"{len(sent)} frames" in err and "201 not plumb frames" in err
    parts = _parts(tmp_path, "bus", ".log")
    assert len(parts) > 1  # rotated
    got = []
    for p in parts:
        assert p.read_text().endswith("\n")  # never a cut line
        got += list(can.LogReader(str(p)))
    assert key(got) == key(sent)
    rows = []
    for p in _parts(tmp_path, "bus", ".csv"):
        text = p.read_text().splitlines()
        assert text[0] == "t_s,id,message,signal,value"  # every part has its header
        rows += text[1:]
    assert sum(",200,ESTIMATE,alpha_r," in r for r in rows) == 200
    assert not any(logio.is_can_log(str(p)) for p in _parts(tmp_path, "bus", ".csv"))


@pytest.mark.parametrize("ext", [".blf", ".asc", ".trc", ".csv"])
def test_rotation_parts_read_back(virtual, tmp_path, capsys, request, ext):
    out = tmp_path / f"bus{ext}"
    sent = list(frames(600))
    rc = record(request.node.name, ["-o", str(out), "--rotate-mb", "0.01"], [sent[:600], sent[600:]])
    assert rc == 0, capsys.readouterr().err
    parts = _parts(tmp_path, "bus", ext)
    assert len(parts) > 1
    got = [m for p in parts for m in can.LogReader(str(p))]
    assert key(got) == key(sent)


def test_rotation_by_time(virtual, tmp_path, capsys, request):
    out = tmp_path / "t.log"
    sent = list(frames(20))
    t0 = time.monotonic()
    rc = record(request.node.name, ["-o", str(out), "--rotate-s", "0.2"], [sent[:20], sent[20:]],
                between=lambda: time.monotonic() > t0 + 0.5)
    assert rc == 0
    parts = _parts(tmp_path, "t", ".log")
    assert len(parts) >= 2
    assert key([m for p in parts for m in can.LogReader(str(p))]) == key(sent)


def test_unwritable_output(monkeypatch, capsys):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    rc = log.main(["--can", "x", "-o", "/nonexistent/dir/a.log", "--duration-s", "0.1"])
    assert rc == 1 and "cannot write /nonexistent/dir/a.log" in capsys.readouterr().err
    rc = log.main(["--can", "x", "-o", "/nonexistent/dir/a.db", "--duration-s", "0.1"])
    err = capsys.readouterr().err
    assert rc == 1 and "cannot write /nonexistent/dir/a.db" in err and "Traceback" not in err


def test_help_names_every_format(capsys):
    with pytest.raises(SystemExit):
        log.main(["--help"])
    out = capsys.readouterr().out
    for ext in FORMATS:
        assert f"  {ext} " in out
    assert "NAME.1.EXT" in out


# ---- logio: every reader, every format ---------------------------------------

def _write(path, msgs):
    w = can.Logger(str(path))
    for m in msgs:
        w.on_message_received(m)
    w.stop()


def _stamped(n=50):
    return [can.Message(timestamp=1700000000.0 + 0.001 * i, arbitration_id=m.arbitration_id,
                        data=m.data, is_extended_id=m.is_extended_id)
            for i, m in enumerate(frames(n))]


@pytest.mark.parametrize("ext", FORMATS + [".log.gz", ".asc.gz", ".csv.gz"])
def test_logio_reads_every_format(tmp_path, ext):
    path = tmp_path / f"x{ext}"
    msgs = _stamped()
    _write(path, msgs)
    got = logio.open_log(str(path))
    assert key(got) == key(msgs)
    assert logio.is_can_log(str(path))
    if ext in (".log", ".blf", ".csv", ".db", ".asc"):  # absolute times (ASC: its date + offsets)
        assert got[0].timestamp == pytest.approx(msgs[0].timestamp, abs=1e-3)


def test_logio_tells_csvs_apart(tmp_path):
    can_csv = tmp_path / "frames.csv"
    _write(can_csv, _stamped(5))
    assert can_csv.read_text().startswith("timestamp,arbitration_id,extended,remote,error,dlc,data")
    assert logio.is_can_log(str(can_csv))
    est = tmp_path / "est.csv"
    est.write_text(",".join(EST_COLUMNS) + "\n0.001,1,1e-3,0,0,9.8e-3\n")
    rec = tmp_path / "rec.csv"
    rec.write_text("t_s,angle_rad\n0.0,1e-3\n")
    dec = tmp_path / "dec.csv"
    dec.write_text("t_s,id,message,signal,value\n1.0,200,ESTIMATE,alpha_r,0.001\n")
    for p in (est, rec, dec):
        assert not logio.is_can_log(str(p))
        with pytest.raises(busio.ToolError) as e:
            busio.open_log(str(p))
        assert "not a python-can CSV log" in str(e.value) and "t_s" in str(e.value)


def test_logio_errors(tmp_path):
    cases = {"missing.log": (None, "no such file"),
             "x.xyz": (b"(1.0) vcan0 200#00\n", "not a CAN log format python-can reads"),
             "bad.blf": (b"not a blf" * 20, "not a Vector BLF log"),
             "bad.db": (b"not sqlite" * 20, "not a SQLite"),
             "bad.log": (b"\xff\xfe\x00garbage\n", "not a candump"),
             "bad.asc.gz": (b"not gzip", "not a Vector ASC log")}
    for name, (data, words) in cases.items():
        p = tmp_path / name
        if data is not None:
            p.write_bytes(data)
        with pytest.raises(busio.ToolError) as e:
            busio.open_log(str(p))
        assert words in str(e.value) and str(p) in str(e.value), (name, str(e.value))
        assert e.value.code == busio.EXIT_BUS
    gz = tmp_path / "ok.log.gz"
    with gzip.open(gz, "wt") as f:
        f.write("(1.000000) vcan0 200#0102\n")
    assert key(logio.open_log(str(gz))) == [(0x200, False, b"\x01\x02")]
