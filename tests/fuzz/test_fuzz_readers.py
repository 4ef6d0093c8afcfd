"""Property tests (hypothesis) of the Python readers of the tools (issue 11).

Feeds generated and mutated inputs to:
  - the candump log reader: plumb_tools.busio.open_log (python-can's
    LogReader behind it), decoding with busio.Protocol, and
    plumb_tools.plot.from_log (what plumb-plot and plumb-monitor --log read);
  - the recording / estimates CSV readers: plumb_tools.recording.read_recording,
    read_estimates;
  - the weights image reader: plumb_tools.weights.parse.

Properties:
  - no exception but the documented ones: ToolError from open_log and
    from_log ("a log that does not parse ... raise ToolError", busio.py),
    OSError / ValueError from the CSV readers (what every caller catches),
    WeightsError from weights.parse; Protocol.decode returns None for what it
    cannot decode, it never raises;
  - what open_log returns are messages with an 11- or 29-bit identifier; an
    error, remote or extended frame is never decoded as a plumb frame;
  - candump round trip: any data or remote frame plumb-log writes
    (log.candump_line) reads back with its identifier, kind, data and
    timestamp (to the microsecond);
  - recording round trip: write_recording then read_recording gives the
    same arrays, bit for bit;
  - weights: a sealed image (CRC fixed) with one byte changed after the
    seal, or with another format version, is refused.

Seeds: tests/fuzz/corpus/candump/ (a plumb-replay log, telemetry frames from
the DBC), tests/fuzz/corpus/recording/ (data/demo.csv cut, and the
reproducers of the IndexError below), tests/vectors/weights_f32_k8.bin.

Bounded: PLUMB_FUZZ_EXAMPLES examples per test (default from
PLUMB_FUZZ_SECONDS: 15 per second of it, 900 for the default 60 s; the slower
CSV and plot tests a quarter of that), no
per-example deadline, no example database (nothing written in the tree).
"""
from __future__ import annotations

import functools
import math
import os
import struct
import tempfile
import zlib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.abspath(os.path.join(HERE, "..", ".."))
# hypothesis's own files (its unicode tables) in the build tree, not the work tree
os.environ.setdefault("HYPOTHESIS_STORAGE_DIRECTORY", os.path.join(ROOT, "build", "fuzz", "hypothesis"))

import can  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from hypothesis import HealthCheck, example, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from plumb_tools import busio, log, plot, recording, weights  # noqa: E402

CORPUS = os.path.join(HERE, "corpus", "candump")


def _examples() -> int:
    if os.environ.get("PLUMB_FUZZ_EXAMPLES"):
        return max(1, int(os.environ["PLUMB_FUZZ_EXAMPLES"]))
    return max(10, 15 * int(os.environ.get("PLUMB_FUZZ_SECONDS", "60")))


FUZZ = settings(max_examples=_examples(), deadline=None, database=None, print_blob=True,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                       HealthCheck.function_scoped_fixture])
FEW = settings(FUZZ, max_examples=max(5, _examples() // 4))  # the slower ones (numpy, plots)


def _corpus_lines() -> list[str]:
    lines = []
    for name in sorted(os.listdir(CORPUS)):
        with open(os.path.join(CORPUS, name), errors="replace") as f:
            lines += f.read().splitlines(keepends=True)
    return lines


SEED_LINES = _corpus_lines()
DBC = busio.load_dbc()
PROTO_NODES = list(range(16))


@functools.cache
def _dbc(path):
    return busio.load_dbc(path)


@pytest.fixture(autouse=True)
def _cached_dbc(monkeypatch):
    # from_log loads the DBC on every call: once is enough here
    monkeypatch.setattr(plot, "load_dbc", _dbc)


def _tmpfile(data: bytes | str, suffix: str) -> str:
    fd, path = tempfile.mkstemp(prefix="plumb-fuzz-", suffix=suffix)
    with os.fdopen(fd, "wb") as f:
        f.write(data.encode("utf-8", "surrogateescape") if isinstance(data, str) else data)
    return path


# ---- candump logs -------------------------------------------------------------------

MUTATIONS = st.sampled_from(["drop", "dup", "char", "cut", "insert", "swap"])


@st.composite
def candump_text(draw) -> bytes:
    """Lines from the corpus, mutated, mixed with generated and random lines."""
    out = []
    for _ in range(draw(st.integers(0, 12))):
        kind = draw(st.integers(0, 3))
        if kind == 0:
            line = draw(st.sampled_from(SEED_LINES))
        elif kind == 1:
            ident = draw(st.one_of(st.integers(0, 0x7FF).map(lambda i: f"{i:03X}"),
                                   st.integers(0, 0xFFFFFFFF).map(lambda i: f"{i:08X}"),
                                   st.text("0123456789abcdefABCDEFxR#", max_size=9)))
            data = draw(st.one_of(st.binary(max_size=9).map(lambda b: b.hex().upper()),
                                  st.sampled_from(["R", "R8", "Rx", "", "#1", "##0011", "0"]),
                                  st.text("0123456789abcdefgR# ", max_size=20)))
            ts = draw(st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(str),
                                st.integers(0, 2 ** 40).map(lambda u: f"{u / 1e6:.6f}"),
                                st.text(max_size=8)))
            line = f"({ts}) {draw(st.sampled_from(['vcan0', 'can1', '0', '', 'a b']))} " \
                   f"{ident}#{data}{draw(st.sampled_from(['', ' R', ' T', ' x']))}\n"
        elif kind == 2:
            line = draw(st.text(max_size=60)) + "\n"
        else:
            line = draw(st.sampled_from(SEED_LINES))
            for _ in range(draw(st.integers(1, 3))):
                m = draw(MUTATIONS)
                i = draw(st.integers(0, max(0, len(line) - 1)))
                if m == "drop":
                    line = line[:i] + line[i + 1:]
                elif m == "dup":
                    line = line[:i] + line[i:] + line[i:]
                elif m == "char":
                    line = line[:i] + draw(st.characters()) + line[i + 1:]
                elif m == "cut":
                    line = line[:i]
                elif m == "insert":
                    line = line[:i] + draw(st.sampled_from(["#", " ", "(", ")", "R", "\r", "\0"])) + line[i:]
                else:
                    line = line[i:] + line[:i]
        out.append(line)
    text = "".join(out).encode("utf-8", "surrogatepass")
    if draw(st.booleans()):
        text += draw(st.binary(max_size=30))
    return text


def _seed(name: str) -> bytes:
    with open(os.path.join(CORPUS, name), "rb") as f:
        return f.read()


def _read_log(data: bytes):
    path = _tmpfile(data, ".log")
    try:
        return busio.open_log(path)
    except busio.ToolError:
        return None
    finally:
        os.unlink(path)


@FUZZ
@given(candump_text(), st.sampled_from(PROTO_NODES))
@example(_seed("replay.log"), 0)
@example(_seed("telemetry.log"), 0)
@example(b"", 3)
def test_candump_reader(data, node):
    msgs = _read_log(data)
    if msgs is None:
        return
    proto = busio.Protocol(DBC, node)
    for m in msgs:
        assert isinstance(m, can.Message)
        assert 0 <= m.arbitration_id <= (0x1FFFFFFF if m.is_extended_id else 0x7FF) or m.is_error_frame
        d = proto.decode(m)  # never raises, whatever the line held (also 100 data bytes)
        if m.is_extended_id or m.is_error_frame or m.is_remote_frame:
            assert d is None
        if d is not None:
            assert d.name in {msg.name for msg in DBC.messages} and isinstance(d.signals, dict)


@FEW
@given(candump_text(), st.sampled_from(PROTO_NODES))
@example(_seed("replay.log"), 0)
@example(_seed("telemetry.log"), 0)
def test_plot_from_log(data, node):
    path = _tmpfile(data, ".log")
    try:
        cols, events = plot.from_log(path, node, busio.DBC_PATH)
    except busio.ToolError:
        return
    finally:
        os.unlink(path)
    n = len(cols["t"])
    assert n > 0 and all(len(v) == n for k, v in cols.items() if k != "meta")  # meta: dt source, names
    assert all(isinstance(t, float) and isinstance(w, str) for t, w in events)


frames = st.builds(
    lambda ext, ident, data, us, remote: can.Message(
        timestamp=us / 1e6, arbitration_id=ident & (0x1FFFFFFF if ext else 0x7FF),
        is_extended_id=ext, is_remote_frame=remote, data=b"" if remote else data,
        dlc=0 if remote else len(data)),
    st.booleans(), st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.integers(0, 2 ** 41),
    st.booleans())


@FUZZ
@given(st.lists(frames, max_size=20), st.sampled_from(["vcan0", "can1", "slcan0"]))
def test_candump_round_trip(msgs, iface):
    text = "".join(log.candump_line(m, iface) for m in msgs)
    got = _read_log(text.encode())
    assert got is not None, text
    assert len(got) == len(msgs)
    for m, g in zip(msgs, got):
        assert (g.arbitration_id, g.is_extended_id, g.is_remote_frame) == \
            (m.arbitration_id, m.is_extended_id, m.is_remote_frame), (m, g)
        assert bytes(g.data) == bytes(m.data)
        assert g.timestamp == m.timestamp  # %.6f of a whole number of microseconds


@FUZZ
@given(st.integers(0, 0x1FFFFFFF), st.binary(max_size=8), st.sampled_from(PROTO_NODES))
def test_error_frames_are_never_plumb_frames(err_class, data, node):
    m = can.Message(timestamp=1.0, arbitration_id=err_class & 0x1FFFFFFF, is_error_frame=True,
                    data=data, is_extended_id=False)
    got = _read_log(log.candump_line(m, "vcan0").encode())
    assert got is not None and len(got) == 1
    # python-can's reader keeps the error flag only with the bus-error class
    # bit (0x80); without it the frame comes back as an extended data frame,
    # which is no plumb frame either (plumb frames are 11-bit)
    assert got[0].is_error_frame or got[0].is_extended_id
    assert busio.Protocol(DBC, node).decode(got[0]) is None


# ---- recording and estimates CSV ----------------------------------------------------

# Found here (issue 11), fixed: read_recording / read_estimates raised
# IndexError for a file with fewer values per row than header columns (a
# header alone, "t_s,angle_rad" then "0"); they raise ValueError now
# (tests/regression/test_tools_recording_row_width.py). Only the documented
# errors may come out.
CSV_ERRORS = (OSError, ValueError)

with open(os.path.join(ROOT, "data", "demo.csv")) as _f:
    DEMO_LINES = _f.readlines()[:20]


@st.composite
def csv_text(draw) -> bytes:
    lines = list(DEMO_LINES) if draw(st.booleans()) else [
        draw(st.sampled_from(["t_s,angle_rad\n", "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2\n",
                              "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,alpha_r_lsb,"
                              "alpha_c_lsb,alpha_s_lsb,saturated\n",
                              "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,flags\n",
                              "t_s,valid,alpha_r,alpha_c,alpha_s,accel_mps2,alpha_r_lsb,"
                              "alpha_c_lsb,alpha_s_lsb,saturated,flags\n", "angle_rad,t_s\n", "\n",
                              "t_s\n"]))]
    for _ in range(draw(st.integers(0, 8))):
        kind = draw(st.integers(0, 2))
        if kind == 0:
            vals = draw(st.lists(st.one_of(st.floats(), st.integers(-10, 10), st.just("")),
                                 max_size=11))
            lines.append(",".join(str(v) for v in vals) + "\n")
        elif kind == 1 and lines:
            i = draw(st.integers(0, len(lines) - 1))
            ln = lines[i]
            j = draw(st.integers(0, len(ln)))
            lines[i] = ln[:j] + draw(st.text(max_size=3)) + ln[j + draw(st.integers(0, 3)):]
        else:
            lines.append(draw(st.text(max_size=40)) + draw(st.sampled_from(["\n", "\r\n", ""])))
    return "".join(lines).encode("utf-8", "surrogatepass")


def _recording_seeds() -> list[bytes]:
    d = os.path.join(HERE, "corpus", "recording")
    out = []
    for name in sorted(os.listdir(d)):
        with open(os.path.join(d, name), "rb") as f:
            out.append(f.read())
    return out


@FEW
@given(st.one_of(csv_text(), st.sampled_from(_recording_seeds())))
@example("".join(DEMO_LINES).encode())
@example(b"")
@example(b"t_s,angle_rad\n")
@example(b"t_s,angle_rad\n0,1\n")
@example(b"t_s,angle_rad,true_alpha_r\n0,1\n")
def test_recording_reader(data):
    path = _tmpfile(data, ".csv")
    try:
        try:
            rec = recording.read_recording(path)
        except CSV_ERRORS:
            rec = None
        if rec is not None:
            assert rec.t.shape == rec.angle.shape
            if rec.truth is not None:
                assert rec.truth.shape == (len(rec.t), 3)
        try:
            est = recording.read_estimates(path)
        except CSV_ERRORS:
            est = None
        if est is not None:
            assert len({len(v) for v in est.values()}) == 1
    finally:
        os.unlink(path)


finite = st.floats(allow_nan=False, allow_infinity=False, width=64)


@FEW
@given(st.integers(2, 30), finite, st.floats(1e-6, 1e3), st.lists(finite, min_size=30, max_size=30),
       st.booleans())
def test_recording_round_trip(n, t0, dt, vals, truth):
    t = t0 + dt * np.arange(n)
    if not np.all(np.isfinite(t)):
        return
    angle = np.asarray(vals[:n])
    tr = np.column_stack([angle, -angle, angle * 0.5]) if truth else None
    if tr is not None and not np.all(np.isfinite(tr)):
        return
    d = tempfile.mkdtemp(prefix="plumb-fuzz-")
    path = os.path.join(d, "rec.csv")
    try:
        recording.write_recording(path, recording.Recording(t, angle, tr))
        got = recording.read_recording(path)
        assert np.array_equal(got.t, t) and np.array_equal(got.angle, angle)
        assert (got.truth is None) == (tr is None)
        if tr is not None:
            assert np.array_equal(got.truth, tr)
    finally:
        if os.path.exists(path):
            os.unlink(path)
        os.rmdir(d)


# ---- weights image ------------------------------------------------------------------

with open(os.path.join(ROOT, "tests", "vectors", "weights_f32_k8.bin"), "rb") as _f:
    K8 = _f.read()


def _seal(img: bytearray) -> bytearray:
    if len(img) >= 4:
        img[-4:] = struct.pack("<I", zlib.crc32(bytes(img[:-4])) & 0xFFFFFFFF)
    return img


@FUZZ
@given(st.binary(max_size=300), st.integers(0, 4), st.integers(0, 10 ** 6), st.integers(1, 255))
@example(K8, 0, 0, 1)
@example(b"", 1, 5, 3)
def test_weights_reader(data, mode, at, x):
    """mode 0: any bytes; 1: the vector with one byte changed (not resealed);
    2: changed, resealed, then one more byte changed; 3: another format
    version, resealed; 4: one byte changed and resealed (the field checks)."""
    img = bytearray(data if mode == 0 else K8)
    damaged = False
    if mode in (1, 2, 4):
        img[at % len(img)] ^= x
        damaged = mode == 1
        if mode >= 2:
            _seal(img)
        if mode == 2:
            img[(at * 7 + 3) % len(img)] ^= x
            damaged = True
    elif mode == 3:
        img[4] = (img[4] + x) & 0xFF
        _seal(img)
        damaged = True
    try:
        w = weights.parse(bytes(img))
    except weights.WeightsError:
        return
    assert not damaged, "a damaged or wrong-version image accepted"
    assert len(w.weights) == 3 * w.window and weights.size(w.window) == len(img)
    assert w.crc == zlib.crc32(bytes(img[:-4])) & 0xFFFFFFFF
    assert all(math.isfinite(v) for v in w.weights) or w.variant == "adaline-q31"
