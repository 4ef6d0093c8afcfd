"""Integration tests on a real kernel CAN stack (vcan): run by tests/vm/run.sh
inside a virtme-ng VM, or natively where the kernel has vcan. Skipped unless
PLUMB_CAN_IFACE names an interface that is up.

No fixed sleeps: every step waits for a condition with a generous deadline
(the VM is emulated, without KVM, on a shared machine): a listener is up
when a probe frame sent after its start shows up in its output; a capture
is complete when a probe sent after the traffic shows up in it (frames on
one socket stay in order); the simulator is up when it sends STATUS."""
from __future__ import annotations

import itertools
import os
import signal
import socket
import struct
import subprocess
import sys
import tempfile
import time

import numpy as np
import pytest

from plumb_tools import gen
from plumb_tools.hostsim import find_hostsim, run_offline
from plumb_tools.recording import read_estimates

IFACE = os.environ.get("PLUMB_CAN_IFACE")
pytestmark = pytest.mark.skipif(
    not IFACE or not os.path.exists(f"/sys/class/net/{IFACE}"),
    reason="needs PLUMB_CAN_IFACE (a vcan interface that is up); see tests/vm/run.sh")

LSB = 1e-8
HOSTSIM = None if not IFACE else find_hostsim()
BIN = os.path.dirname(sys.executable)
# A frame no plumb node sends or answers (not in the DBC): sent to see that a
# listener is up, or that everything sent before it has come through.
PROBE_ID = 0x7A5
# Deadline of every wait (conditions, not delays): generous, as a Python
# tool can take a minute to start in the emulated VM on a busy machine.
WAIT_S = 300.0
_probe_seq = itertools.count(1)
_probe_sock = None
_live = []  # processes the helpers started: ended after each test


def track(p):
    """Have p ended after the test, however it ends: a simulator or a
    listener left running by a failed test would answer and send in the next
    ones (SIGKILL to its process group if it leads one)."""
    _live.append(p)
    return p


@pytest.fixture(autouse=True)
def end_leftovers():
    """Autouse (import it into a test module to apply it there)."""
    yield
    while _live:
        p = _live.pop()
        if p.poll() is not None:
            continue
        try:
            if os.getpgid(p.pid) == p.pid:
                os.killpg(p.pid, signal.SIGKILL)
            else:
                p.kill()
        except ProcessLookupError:
            pass
        p.wait(timeout=60)


def wait_for(cond, what, timeout=WAIT_S, proc=None, every=None, detail=None):
    """Poll cond() until it returns something true (returned); fail with
    `what` (and detail(), if given) after `timeout` s, or at once if `proc`
    exits. `every()`, if given, runs between polls (sends a probe, say)."""
    end = time.monotonic() + timeout
    while True:
        v = cond()
        if v:
            return v
        if proc is not None and proc.poll() is not None:
            err = proc.stderr.read() if getattr(proc, "stderr", None) else ""
            raise AssertionError(f"{what}: the process exited ({proc.returncode}) {err}")
        if time.monotonic() > end:
            raise AssertionError(f"{what}: not within {timeout:g} s"
                                 + (f" ({detail()})" if detail is not None else ""))
        if every is not None:
            every()
        time.sleep(0.05)


def send_probe() -> str:
    """Send one probe frame (a fresh counter in its data) from a socket that
    receives nothing (no filters: it is not one of the bus's listeners);
    returns its candump text, ID#DATA."""
    global _probe_sock
    if _probe_sock is None:
        s = socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW)
        s.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, b"")
        s.bind((IFACE,))
        _probe_sock = s
    data = b"PRB" + next(_probe_seq).to_bytes(5, "big")
    _probe_sock.send(struct.pack("=IB3x8s", PROBE_ID, len(data), data))
    return f"{PROBE_ID:03X}#{data.hex().upper()}"


def probe_until(seen, what, proc=None, timeout=WAIT_S):
    """Send probes (every 0.5 s) until seen() is true: the listener that
    seen() looks at receives and writes out what is sent from now on."""
    last = [0.0]

    def probe():
        if time.monotonic() - last[0] >= 0.5:
            send_probe()
            last[0] = time.monotonic()
    probe()
    return wait_for(seen, what, timeout=timeout, proc=proc, every=probe)


def can_receivers(iface=None) -> int:
    """How many receive filters sockets have registered on iface (the CAN
    core's lists, /proc/net/can/rcvlist_*): grows when a listener binds."""
    iface = iface or IFACE
    n, lists = 0, 0
    for name in ("all", "fil", "inv", "sff", "eff", "err"):
        try:
            with open(f"/proc/net/can/rcvlist_{name}") as f:
                n += sum(1 for line in f if line.split()[:1] == [iface])
            lists += 1
        except FileNotFoundError:
            pass
    assert lists, "no /proc/net/can/rcvlist_* (CAN core without procfs?)"
    return n


def can_bus(filters=None):
    import can
    return can.Bus(interface="socketcan", channel=IFACE, can_filters=filters)


class Frame:
    def __init__(self, arbitration_id, data):
        self.arbitration_id = arbitration_id
        self.data = data


class Capture:
    """Record the bus with candump (C, with a large socket buffer: a Python
    reader loses frames in a slow VM), filtered by (id, mask). Returns when
    candump receives (a probe came through); stop() returns every frame sent
    before it was called (it waits for a last probe), probes left out."""

    def __init__(self, filters, path=None):
        filters = list(filters) + [{"can_id": PROBE_ID, "can_mask": 0x7FF}]
        flt = ",".join(f"{f['can_id']:03X}:{f['can_mask']:03X}" for f in filters)
        if path is None:  # one file per capture
            fd, path = tempfile.mkstemp(prefix="plumb-capture-", suffix=".log")
            os.close(fd)
        self.path = path
        self.out = open(path, "w")
        # candump flushes its output after every frame: the file is live
        self.p = track(subprocess.Popen(["candump", "-L", "-r", "16777216", f"{IFACE},{flt}"],
                                        stdout=self.out, stderr=subprocess.PIPE, text=True))
        probe_until(lambda: any(f.arbitration_id == PROBE_ID for f in self.read()),
                    "candump capture receiving", proc=self.p)

    def read(self, probes=True):
        """The frames written so far (whole lines only)."""
        frames = []
        with open(self.path) as f:
            for line in f:
                if not line.endswith("\n"):
                    break
                _, _, frame = line.split()
                fid, data = frame.split("#")
                if probes or int(fid, 16) != PROBE_ID:
                    frames.append(Frame(int(fid, 16), bytes.fromhex(data)))
        return frames

    def wait(self, cond, what, timeout=WAIT_S):
        """Wait until cond(frames so far, probes left out) is true."""
        return wait_for(lambda: cond(self.read(probes=False)), what, timeout=timeout, proc=self.p,
                        detail=lambda: f"{len(self.read(probes=False))} frames captured")

    def stop(self):
        last = send_probe()
        wait_for(lambda: last in open(self.path).read(), "capture complete (last probe seen)",
                 proc=self.p)
        self.p.send_signal(signal.SIGINT)
        self.p.wait(timeout=60)
        self.out.close()
        return self.read(probes=False)


def start_sim(*args):
    """plumb-hostsim run, returned once it is on the bus: its first STATUS
    frame (every 100 ms; sent from the socket it receives on, so frames sent
    from now on reach it)."""
    bus = can_bus([{"can_id": 0x300, "can_mask": 0x7F0}])
    try:
        p = track(subprocess.Popen([HOSTSIM, "run", "--can", IFACE, *args], stderr=subprocess.PIPE,
                                   text=True))
        wait_for(lambda: bus.recv(timeout=0.2) is not None, "plumb-hostsim run sending STATUS",
                 proc=p)
    finally:
        bus.shutdown()
    return p


def stop_sim(p):
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 0, err
    return err


def f32(b):
    return struct.unpack("<f", bytes(b))[0]


CANPLAYER_CHUNK = 100  # frames per canplayer run: 100 in, 300 telemetry out


@pytest.mark.parametrize("estimator,feeder", [("lsq", "replay"), ("kf", "replay"),
                                               ("adaline", "replay"), ("lsq", "canplayer")])
def test_lockstep_replay_is_bit_identical_to_offline(tmp_path, estimator, feeder):
    rec = tmp_path / "rec.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "2", "--seed", "4"]) == 0
    est = tmp_path / "est.csv"
    run_offline(HOSTSIM, str(rec), str(est), estimator, 2.0, 1e-5, window=250, lsb_rad=LSB)
    ref = read_estimates(str(est))
    cap = Capture([{"can_id": 0x200, "can_mask": 0x7C0}])  # 0x200..0x23F: telemetry
    sim = start_sim("--lockstep", "--estimator", estimator, "--omega-hz", "2", "--sigma", "1e-5",
                    "--window", "250", "--lsb-rad", str(LSB), "--rate-hz", "1000")
    if feeder == "replay":
        cmd = [os.path.join(BIN, "plumb-replay"), str(rec), "--can", IFACE, "--lsb-rad", str(LSB),
               "--wait-ack", "--ack-timeout", "60", "--no-progress"]
    else:  # the same traffic as a candump log, played by can-utils
        log = tmp_path / "rec.log"
        subprocess.run([os.path.join(BIN, "plumb-replay"), str(rec), "--to-candump", str(log),
                        "--channel", IFACE, "--lsb-rad", str(LSB)], check=True)
        cmd = None
    n = len(ref["t_s"])
    if cmd is not None:
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr
    else:
        # canplayer waits for nobody: at any fixed pace a slow, loaded VM
        # loses frames (a socket buffer or the vcan backlog fills; CI lost
        # 128 of 2000 at a frame every 4 ms). So the log is played in
        # chunks far below every buffer, each chunk once the telemetry of
        # the one before it is seen: flow control by condition, not time.
        lines = log.read_text().splitlines(keepends=True)
        assert len(lines) == n
        for start in range(0, n, CANPLAYER_CHUNK):
            part = tmp_path / f"rec-{start}.log"
            part.write_text("".join(lines[start:start + CANPLAYER_CHUNK]))
            r = subprocess.run(["canplayer", "-t", "-g", "1", "-I", str(part)],
                               capture_output=True, text=True, timeout=600)
            assert r.returncode == 0, r.stderr
            done = min(n, start + CANPLAYER_CHUNK)
            cap.wait(lambda fr, k=done: sum(m.arbitration_id == 0x220 for m in fr) >= k,
                     f"the telemetry of samples 0..{done - 1}", timeout=2 * WAIT_S)
    # the replay returns when it has sent: wait for the last sample's telemetry
    cap.wait(lambda fr: sum(m.arbitration_id == 0x220 for m in fr) >= n,
             f"the telemetry of all {n} samples", timeout=2 * WAIT_S)
    stop_sim(sim)
    frames = cap.stop()
    est_f = [m for m in frames if m.arbitration_id == 0x200]
    osc_f = [m for m in frames if m.arbitration_id == 0x210]
    info_f = [m for m in frames if m.arbitration_id == 0x220]
    assert len(est_f) == len(osc_f) == len(info_f) == n
    for i in range(n):
        assert int.from_bytes(info_f[i].data[0:2], "little") == i & 0xFFFF
        assert ((info_f[i].data[2] >> 4) & 1) == int(ref["valid"][i])
        got = (f32(est_f[i].data[0:4]), f32(osc_f[i].data[0:4]), f32(osc_f[i].data[4:8]),
               f32(est_f[i].data[4:8]))
        want = tuple(np.float32(ref[k][i]) for k in ("alpha_r", "alpha_c", "alpha_s", "accel_mps2"))
        assert got == want, (i, got, want)  # bit for bit (CSV %.9g round-trips float32)


def status_pages(frames):
    """Latest value of each STATUS page (page byte first)."""
    out = {}
    for m in frames:
        if m.arbitration_id == 0x300:
            out[m.data[0]] = bytes(m.data)
    return out


def u32(b, off=1):
    return int.from_bytes(b[off:off + 4], "little")


def test_realtime_1khz_accounts_for_every_sample(tmp_path):
    rec = tmp_path / "rt.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "10", "--seed", "5"]) == 0
    cap = Capture([{"can_id": 0x300, "can_mask": 0x7FF}, {"can_id": 0x220, "can_mask": 0x7FF}])
    sim = start_sim("--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5", "--rate-hz", "1000",
                    "--lsb-rad", str(LSB))
    r = subprocess.run([os.path.join(BIN, "plumb-replay"), str(rec), "--can", IFACE,
                        "--lsb-rad", str(LSB), "--no-progress"],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    # the simulator has taken every sample off its socket once a STATUS says so
    cap.wait(lambda fr: any(m.arbitration_id == 0x300 and m.data[0] == 1 and u32(m.data) == 10000
                            for m in fr), "a STATUS page with samples_received = 10000")
    err = stop_sim(sim)
    frames = cap.stop()  # with the last STATUS pages, sent as the simulator stops
    pages = status_pages(frames)
    out = os.environ.get("PLUMB_VM_REPORT")
    if out:  # tests/vm/run.sh prints it after the run
        with open(out, "a") as f:
            f.write("1 kHz real-time run, 10 s (plumb-hostsim run summary):\n" + err)
    received, processed, missed = u32(pages[1]), u32(pages[2]), u32(pages[3])
    assert received == 10000  # what the test sent, every one seen
    assert received - 1 <= processed + missed <= received
    # every processed sample's telemetry seen on the bus, none twice
    seqs = [int.from_bytes(m.data[0:2], "little") for m in frames if m.arbitration_id == 0x220]
    assert len(seqs) == processed and len(set(seqs)) == len(seqs)
    assert "lateness min" in err and "p99" in err
    assert f"samples received   {received}" in err


def command(bus, seq, opcode, index=0, value=0.0, dlc=8, timeout=60.0):
    import can
    data = bytes([seq, opcode, index, 0]) + struct.pack("<f", value)
    bus.send(can.Message(arbitration_id=0x080, data=data[:dlc], is_extended_id=False))
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        m = bus.recv(timeout=0.1)
        if m is not None and m.arbitration_id == 0x090 and m.data[0] == seq:
            return m.data[2], m.data[3], f32(m.data[4:8])
    return None


def unlock(bus, seq, key):
    """UNLOCK (opcode 14): the 40-bit key in the index byte and the value's
    four bytes, as bytes (docs/protocol.md); the RESPONSE (result, index, value)."""
    import can
    data = bytes([seq, 14, key >> 32 & 0xFF, 0]) + struct.pack("<I", key & 0xFFFFFFFF)
    bus.send(can.Message(arbitration_id=0x080, data=data, is_extended_id=False))
    end = time.monotonic() + 60.0
    while time.monotonic() < end:
        m = bus.recv(timeout=0.1)
        if m is not None and m.arbitration_id == 0x090 and m.data[0] == seq:
            return m.data[2], m.data[3], f32(m.data[4:8])
    return None


def test_commands_and_refusals():
    from plumb_tools.cmd import SIM_KEY  # the simulator's default key (no --key)
    sim = start_sim("--lockstep", "--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5")
    bus = can_bus([{"can_id": 0x090, "can_mask": 0x7FF}])
    try:
        assert command(bus, 30, 6, index=3, value=300.0)[0] == 7     # LOCKED (issue 11)
        assert command(bus, 31, 5, index=3)[2] == 0.0                # nothing changed
        assert unlock(bus, 32, SIM_KEY ^ 1)[0] == 9                  # BAD_KEY
        assert unlock(bus, 33, SIM_KEY)[0::2] == (0, 60.0)           # open for 60 s
        assert command(bus, 1, 1, value=0.0)[0] == 0                 # select kf
        assert command(bus, 2, 5, index=0)[2] == 0.0                 # it is kf
        assert command(bus, 3, 6, index=3, value=200.0)[0:3:2] == (0, 200.0)  # window
        assert command(bus, 4, 2)[0] == 0                            # reset
        assert command(bus, 5, 5, index=99)[0] == 2                  # BAD_INDEX
        res = command(bus, 6, 6, index=9, value=2.5)                 # mu out of range
        assert res[0] == 3 and res[2] == pytest.approx(0.02)
        assert command(bus, 7, 5, index=9)[2] == pytest.approx(0.02)  # intact
        assert command(bus, 8, 6, index=3, value=200.0, dlc=5)[0] == 4  # BAD_DLC
        assert command(bus, 9, 5, index=3)[2] == 200.0               # intact
        assert command(bus, 10, 42)[0] == 1                          # UNKNOWN_OPCODE
        import can                                                   # unknown ID: no answer
        bus.send(can.Message(arbitration_id=0x085, data=bytes(8), is_extended_id=False))
        assert command(bus, 11, 10, value=3.0)[2] == 3.0             # still answers
        assert command(bus, 12, 7)[0] == 6                           # no config file
        assert command(bus, 13, 15)[0] == 0                          # LOCK
        assert command(bus, 14, 2)[0] == 7                           # reset: LOCKED again
    finally:
        bus.shutdown()
        stop_sim(sim)


def test_bus_off_reported_and_counted_in_status():
    """Issue 11 (faults, bus): each bus-off the controller reports (a
    SocketCAN error frame of class CAN_ERR_BUSOFF; on vcan another socket
    can send it) sets STATUS page 0 bus_off and counts one entry in page 7
    bus_off_events; other error frames count bus_errors only."""
    import can
    sim = start_sim("--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5")
    bus = can_bus([{"can_id": 0x300, "can_mask": 0x7FF}])
    CAN_ERR_BUSOFF, CAN_ERR_PROT = 0x40, 0x08

    def error_frame(cls):
        bus.send(can.Message(arbitration_id=cls, is_error_frame=True, is_extended_id=False,
                             dlc=8, data=bytes(8)))

    def page(n, cond, what):
        seen = {}

        def ok():
            m = bus.recv(timeout=0.2)
            if m is not None and m.data[0] == n:
                seen["d"] = bytes(m.data)
                return cond(seen["d"])
            return False
        wait_for(ok, what, proc=sim, detail=lambda: seen.get("d", b"").hex())
        return seen["d"]

    try:
        d = page(7, lambda d: True, "STATUS page 7")
        assert int.from_bytes(d[5:8], "little") == 0 and u32(d) == 0
        error_frame(CAN_ERR_PROT)
        d = page(7, lambda d: u32(d) >= 1, "bus_errors counting a protocol error")
        assert int.from_bytes(d[5:8], "little") == 0
        page(0, lambda d: not d[3] & 0x40, "bus_off clear after a protocol error")
        for k in (1, 2):
            error_frame(CAN_ERR_BUSOFF)
            page(7, lambda d: int.from_bytes(d[5:8], "little") == k, f"bus_off_events = {k}")
        page(0, lambda d: d[3] & 0x40, "STATUS page 0 bus_off set")
    finally:
        bus.shutdown()
        stop_sim(sim)


def test_missing_and_down_interface():
    r = subprocess.run([HOSTSIM, "run", "--can", "nosuch0", "--estimator", "lsq", "--omega-hz", "2",
                        "--sigma", "1e-5"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 1 and "not found" in r.stderr
    subprocess.run(["ip", "link", "add", "dev", "plumbdown0", "type", "vcan"], check=True)
    try:
        r = subprocess.run([HOSTSIM, "run", "--can", "plumbdown0", "--estimator", "lsq",
                            "--omega-hz", "2", "--sigma", "1e-5"],
                           capture_output=True, text=True, timeout=300)
        assert r.returncode == 1 and "is down" in r.stderr
    finally:
        subprocess.run(["ip", "link", "del", "dev", "plumbdown0"], check=False)
    r = subprocess.run([os.path.join(BIN, "plumb-replay"), os.devnull, "--can", "nosuch0"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode in (1, 2)


def test_interface_down_and_up(tmp_path):
    """Issue 11 (faults): the interface goes down mid-run and comes back, or
    is removed and created again: plumb-hostsim says so on stderr, keeps
    running and resumes (a lock-step replay acknowledged before, and after
    each return); the run summary counts the times the link went down."""
    iface = "plumbflap0"
    rec = tmp_path / "rec.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "0.3", "--seed", "2"]) == 0

    def replay():
        r = subprocess.run([os.path.join(BIN, "plumb-replay"), str(rec), "--can", iface,
                            "--lsb-rad", str(LSB), "--wait-ack", "--ack-timeout", "60",
                            "--no-progress"], capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, r.stderr

    def ip(*args):
        subprocess.run(["ip", "link", *args], check=True)

    ip("add", "dev", iface, "type", "vcan")
    ip("set", "up", iface)
    log = tmp_path / "sim.err"
    try:
        with open(log, "w") as err:
            sim = track(subprocess.Popen([HOSTSIM, "run", "--can", iface, "--lockstep",
                                          "--estimator", "lsq", "--omega-hz", "2", "--sigma",
                                          "1e-5", "--lsb-rad", str(LSB)],
                                         stderr=err, text=True))
        import can
        bus = can.Bus(interface="socketcan", channel=iface,
                      can_filters=[{"can_id": 0x300, "can_mask": 0x7F0}])
        try:
            wait_for(lambda: bus.recv(timeout=0.2) is not None, "plumb-hostsim sending STATUS",
                     proc=sim)
        finally:
            bus.shutdown()
        replay()
        said = lambda text, k: log.read_text().count(text) >= k  # noqa: E731
        for k, (down, up) in enumerate([(("set", "down", iface), ("set", "up", iface)),
                                        (("del", "dev", iface), None)], start=1):
            ip(*down)
            wait_for(lambda: said("went down", k), f"the simulator reporting the link down ({k})",
                     proc=sim)
            if up is None:  # removed: created again (another ifindex)
                ip("add", "dev", iface, "type", "vcan")
                ip("set", "up", iface)
            else:
                ip(*up)
            wait_for(lambda: said("is back", k), f"the simulator reporting the link back ({k})",
                     proc=sim)
            replay()  # acknowledged: it resumed
        sim.send_signal(signal.SIGTERM)
        sim.wait(timeout=120)
        text = log.read_text()
        assert sim.returncode == 0, text
        assert "link down          2" in text, text
    finally:
        subprocess.run(["ip", "link", "del", "dev", iface], check=False)
