"""Stress on a real kernel CAN stack (vcan), issue 11: run by tests/vm/run.sh
in the same VM boot as the other bus tests (skipped without PLUMB_CAN_IFACE).

1. Flood. `plumb-hostsim run` in real-time mode (1 kHz timer) takes a
   recording replayed by `plumb-replay --loop` at 1 kHz while a second
   process (this file run as a script) floods the bus for FLOOD_S = 30 s
   with random frames as fast as it can send them, counted by kind
   (FLOOD_KINDS). What each kind must do, by the protocol (docs/protocol.md)
   and the node's kernel acceptance filters (its socket takes the standard
   data frames 0x040, 0x080 and 0x0C0 only):
     - SENSOR_SAMPLE with a DLC other than 5; TRAINING_TARGET with a DLC
       other than 8, a component above 2 or a value that is not finite:
       taken, not parsed, each counted once in STATUS `rx_ignored` (page 6);
       no sample, no target;
     - COMMAND with a DLC other than 8 (BAD_DLC, echoing the cmd_seq and
       opcode bytes there are), an unknown opcode (UNKNOWN_OPCODE), a
       GET_PARAM index above 19 (BAD_INDEX), a privileged command with a
       value out of range (SET_PARAM NaN or inf, an estimator that does not
       exist, a TRAIN_START mode other than 0 and 1: LOCKED since protocol
       1.4, the maintenance mode closed, each counted in STATUS page 20
       `locked_refusals`; OUT_OF_RANGE in 1.3): one RESPONSE each, in order,
       with that result, nothing changed (not counted in rx_ignored);
     - foreign identifiers (11-bit IDs no plumb node uses, other nodes' input
       IDs), remote (RTR) frames and 29-bit frames, some with the plumb IDs:
       never reach the node (filters): no counter moves.
   The capture (candump -d) must drop nothing. The frames offered to the
   node's socket are the CAN core's filter matches (/proc/net/can/rcvlist_sff),
   the same frames the capture sees; frames the kernel drops before any
   socket (its backlog full, /proc/net/softnet_stat: seen in a starved VM)
   reach no one, so the counts equal what the flooder sent when there are
   none, and the node's accounting is against the frames offered anyway.
   Pass: the simulator is alive at the end and answers PING; no sample
   invented (STATUS `samples_received` at most the SENSOR_SAMPLEs the replay
   put on the bus, captured); every sample it received processed or counted
   in `samples_missed`, the telemetry of each processed one seen once;
   `rx_ignored` at most the malformed frames sent, the RESPONSEs those
   predicted, in order (a subsequence); and every frame offered to the node
   answered, counted, or counted lost (`rx_overruns`, `tx_dropped`): with
   nothing lost, `samples_received` = the samples sent, `rx_ignored` = the
   malformed frames sent and the RESPONSEs exactly those predicted.
   The VM's Python cannot hold 1 kHz under the flood: the replay sends late
   samples in bursts and the simulator counts the overwritten ones missed.

   Defect found and fixed: the host HAL did not count the frames its
   socket's receive queue drops (555 frames at the VM's rmem_max) when the
   main loop falls behind: samples, malformed frames and commands vanished
   with `rx_overruns` 0. It now counts them (SO_RXQ_OVFL) and asks for a
   receive buffer beyond rmem_max (SO_RCVBUFFORCE, as root).

2. Lock-step throughput. `plumb-hostsim run --lockstep` takes LOCKSTEP_N
   samples from a sender that keeps at most WINDOW unacknowledged (the
   acknowledgement: ESTIMATE_INFO, every DIVIDER-th sample): as fast as
   acknowledged, never more in flight than the simulator's socket holds
   (beyond that it loses samples, counted in rx_overruns), so nothing
   may be lost: every acknowledgement at its expected sample, the counters
   exactly N. It prints samples/s, the simulator's CPU per sample and
   VmRSS / VmHWM (/proc/PID/status) at the start, after WARMUP samples and at
   the end, and asserts memory flat: the end within RSS_MARGIN_KB of the
   warm-up figures (a leak of a byte per sample would be ~1 MB here).
   LOCKSTEP_N is the issue's 10^6: in the CI VM (QEMU TCG, no KVM, hpet
   clocksource, on a loaded 2-core host) the simulator sustains 7,500 to
   12,000 samples/s (its own CPU 70 to 115 us a sample: emulated floating
   point, syscalls and clock reads), so it takes 85 to 130 s;
   PLUMB_STRESS_SAMPLES=N runs another count.

The figures go to PLUMB_VM_REPORT (tests/vm/run.sh prints it)."""
from __future__ import annotations

import errno
import json
import os
import random
import select
import signal
import socket
import struct
import subprocess
import sys
import time

N_PARAMS = 21  # GET_PARAM/SET_PARAM indices 0..20 (the DBC's COMMAND index table: checked below)

FLOOD_S = 30.0
# frame kinds of the flood: (name, weight, what the node must do with it)
FLOOD_KINDS = (
    ("sample_bad_dlc", 2, "rx_ignored"),      # 0x040, DLC 0..4, 6..8
    ("target_bad_dlc", 1, "rx_ignored"),      # 0x0C0, DLC 0..7
    ("target_bad_component", 1, "rx_ignored"),  # 0x0C0, DLC 8, component 3..255
    ("target_nonfinite", 1, "rx_ignored"),    # 0x0C0, DLC 8, component 0..2, NaN/inf
    ("command_bad_dlc", 1, "response"),       # 0x080, DLC 0..7: BAD_DLC
    ("command_unknown_opcode", 1, "response"),  # opcode 0, 16..255: UNKNOWN_OPCODE
    ("command_bad_index", 1, "response"),     # GET_PARAM index 20..255: BAD_INDEX
    ("command_privileged", 1, "response"),    # bad values: LOCKED (1.4), OUT_OF_RANGE (1.3)
    ("foreign_std", 3, "none"),               # 11-bit IDs outside every plumb range
    ("other_node", 1, "none"),                # nodes 1..15's input IDs
    ("rtr", 1, "none"),                       # RTR with 0x040/0x080/0x0C0
    ("extended", 2, "none"),                  # 29-bit, some with 0x040/0x080/0x0C0
)
POOL = 8192  # distinct random frames, sent in turn
CAN_EFF_FLAG, CAN_RTR_FLAG = 0x80000000, 0x40000000
FRAME = struct.Struct("=IB3x8s")
# every identifier plumb nodes 0..15 use, and the tests' probe (0x7A5): the
# flood's foreign IDs avoid them, so no reader of the tests sees a flood frame
PLUMB_RANGES = ((0x040, 0x04F), (0x080, 0x09F), (0x0C0, 0x0CF), (0x200, 0x22F),
                (0x300, 0x30F), (0x700, 0x72F), (0x7A5, 0x7A5))
NAN, INF = float("nan"), float("inf")
# the answer to a privileged command with a bad value: 1.4 refuses it LOCKED
# before any other check (the maintenance mode closed, docs/security.md), 1.3
# OUT_OF_RANGE; either way nothing changes
PRIVILEGED = -1


def privileged_result(version: int) -> int:
    return 7 if version >= 0x104 else 3


def _plumb_id(i: int) -> bool:
    return any(lo <= i <= hi for lo, hi in PLUMB_RANGES)


def flood_pool(seed: int):
    """POOL frames: (kind index, can_id with flags, dlc, data, expected RESPONSE
    (cmd_seq, opcode, result) or None)."""
    rng = random.Random(seed)
    kinds = [i for i, k in enumerate(FLOOD_KINDS) for _ in range(k[1])]
    rnd = lambda n: bytes(rng.randrange(256) for _ in range(n))  # noqa: E731
    f32b = lambda v: struct.pack("<f", v)  # noqa: E731
    pool = []
    for _ in range(POOL):
        k = rng.choice(kinds)
        name = FLOOD_KINDS[k][0]
        resp = None
        if name == "sample_bad_dlc":
            cid, dlc = 0x040, rng.choice([0, 1, 2, 3, 4, 6, 7, 8])
            data = rnd(dlc)
        elif name == "target_bad_dlc":
            cid, dlc = 0x0C0, rng.randrange(8)
            data = rnd(dlc)
        elif name == "target_bad_component":
            cid, dlc = 0x0C0, 8
            data = bytes([rng.randrange(3, 256)]) + rnd(3) + f32b(rng.uniform(-1, 1))
        elif name == "target_nonfinite":
            cid, dlc = 0x0C0, 8
            data = bytes([rng.randrange(3)]) + rnd(3) + f32b(rng.choice([NAN, INF, -INF]))
        elif name == "command_bad_dlc":
            cid, dlc = 0x080, rng.randrange(8)
            data = rnd(dlc)
            resp = (data[0] if dlc > 0 else 0, data[1] if dlc > 1 else 0, 4)
        elif name == "command_unknown_opcode":
            cid, dlc = 0x080, 8
            op = rng.choice([0] + list(range(16, 256)))  # 14, 15: UNLOCK, LOCK (1.4)
            data = bytes([rng.randrange(256), op]) + rnd(6)
            resp = (data[0], op, 1)
        elif name == "command_bad_index":
            cid, dlc = 0x080, 8
            data = bytes([rng.randrange(256), 5, rng.randrange(N_PARAMS, 256), 0]) + rnd(4)
            resp = (data[0], 5, 2)
        elif name == "command_privileged":  # the result: PRIVILEGED, by the protocol version
            cid, dlc = 0x080, 8
            op, index, value = rng.choice([
                (6, rng.randrange(N_PARAMS), rng.choice([NAN, INF, -INF])),  # SET_PARAM
                (1, 0, rng.choice([NAN, INF, -1.0, 8.0, 0.5, 255.0, 1e9])),  # SELECT_ESTIMATOR
                (3, 0, rng.choice([NAN, 2.0, -1.0, 0.5, 1e9]))])            # TRAIN_START mode
            data = bytes([rng.randrange(256), op, index, 0]) + f32b(value)
            resp = (data[0], op, PRIVILEGED)
        elif name == "foreign_std":
            cid = rng.randrange(0x800)
            while _plumb_id(cid):
                cid = rng.randrange(0x800)
            dlc = rng.randrange(9)
            data = rnd(dlc)
        elif name == "other_node":
            cid = rng.choice([0x040, 0x080, 0x0C0]) + rng.randrange(1, 16)
            dlc = {0x040: 5, 0x080: 8, 0x0C0: 8}[cid & 0x7F0]
            data = rnd(dlc)
        elif name == "rtr":
            cid, dlc = rng.choice([0x040, 0x080, 0x0C0]) | CAN_RTR_FLAG, rng.randrange(9)
            data = b""
        else:  # extended
            low = rng.choice([0x040, 0x080, 0x0C0, None])
            cid = rng.randrange(1, 1 << 29) if low is None else (rng.randrange(1 << 18) << 11) | low
            while low is None and _plumb_id(cid & 0x7FF):
                cid = rng.randrange(1, 1 << 29)
            cid |= CAN_EFF_FLAG
            dlc = rng.randrange(9)
            data = rnd(dlc)
        pool.append((k, cid, dlc, data, resp))
    return pool


def flood_main(argv) -> int:
    """The flooder (a process of its own): python-can's socketcan Bus, the
    frames encoded once by python-can, then sent on its socket in turn as
    fast as the kernel takes them (python-can's Bus.send costs ~150 us a
    frame in the emulated VM, ~6,600 frames/s; the socket's send ~12 us).
    Prints "ready" once prepared, floods from a line on stdin (the node's
    protocol version, major * 256 + minor) for the duration, then writes
    its counts (JSON) and the RESPONSE triples it expects, in order, to OUT
    and OUT.responses."""
    import can
    from can.interfaces.socketcan.socketcan import build_can_frame
    iface, duration, seed, out = argv[0], float(argv[1]), int(argv[2]), argv[3]
    pool = flood_pool(seed)
    raw = []
    for _, cid, dlc, data, _ in pool:
        m = can.Message(arbitration_id=cid & 0x1FFFFFFF, is_extended_id=bool(cid & CAN_EFF_FLAG),
                        is_remote_frame=bool(cid & CAN_RTR_FLAG), dlc=dlc, data=data)
        raw.append(build_can_frame(m))
        assert FRAME.unpack(raw[-1][:16])[0] == cid, (hex(cid), raw[-1])
    bus = can.Bus(interface="socketcan", channel=iface)
    sock = bus.socket
    sock.setsockopt(socket.SOL_CAN_RAW, socket.CAN_RAW_FILTER, b"")  # receives nothing
    print("ready", flush=True)
    version = int(sys.stdin.readline())
    send, n, i, retries = sock.send, 0, 0, 0
    t0 = time.time()
    end = time.monotonic() + duration
    while time.monotonic() < end:
        for _ in range(256):
            try:
                send(raw[i])
            except OSError as e:  # the kernel's queue full: wait, resend, count once
                if e.errno not in (errno.ENOBUFS, errno.EAGAIN):
                    raise
                retries += 1
                select.select([], [sock], [], 0.01)
                continue
            n += 1
            i += 1
            if i == POOL:
                i = 0
    t1 = time.time()
    bus.shutdown()
    laps, part = divmod(n, POOL)
    counts = {k[0]: 0 for k in FLOOD_KINDS}
    for j, e in enumerate(pool):
        counts[FLOOD_KINDS[e[0]][0]] += laps + (1 if j < part else 0)
    fix = lambda r: r[:2] + (privileged_result(version),) if r[2] == PRIVILEGED else r  # noqa: E731
    resp = [fix(e[4]) for e in pool if e[4] is not None]
    resp_part = [fix(e[4]) for e in pool[:part] if e[4] is not None]
    with open(out + ".responses", "wb") as f:
        lap = b"".join(bytes(r) for r in resp)
        for _ in range(laps):
            f.write(lap)
        f.write(b"".join(bytes(r) for r in resp_part))
    with open(out, "w") as f:
        json.dump({"sent": n, "counts": counts, "retries": retries, "t0": t0, "t1": t1}, f)
    return 0


if __name__ == "__main__":
    sys.exit(flood_main(sys.argv[1:]))

import pytest  # noqa: E402

from plumb_tools import gen, model  # noqa: E402
from plumb_tools.busio import load_dbc  # noqa: E402

assert N_PARAMS == len(load_dbc().get_message_by_name("COMMAND").get_signal_by_name("index").choices)
from plumb_tools.replay import quantise  # noqa: E402

sys.path.insert(0, os.path.dirname(__file__))
from test_bus import (BIN, IFACE, LSB, PROBE_ID, WAIT_S, can_bus, command,  # noqa: E402
                      end_leftovers, f32, probe_until, send_probe, start_sim, stop_sim, track,
                      wait_for)

assert end_leftovers  # autouse here too
pytestmark = pytest.mark.skipif(
    not IFACE or not os.path.exists(f"/sys/class/net/{IFACE or 'none'}"),
    reason="needs PLUMB_CAN_IFACE (a vcan interface that is up); see tests/vm/run.sh")

SIM = ["--estimator", "lsq", "--omega-hz", "2", "--sigma", "1e-5", "--lsb-rad", str(LSB),
       "--rate-hz", "1000"]
NODE_MASK = 0xC00007FF  # the simulator's filters: the ID, standard data frames only
LOCKSTEP_N = int(os.environ.get("PLUMB_STRESS_SAMPLES", "1000000"))  # the 10^6
DIVIDER = 50      # telemetry_divider in the lock-step run: an acknowledgement every 50 samples
WINDOW = 250      # samples in flight at most; the simulator's socket holds 555 (rmem_max)
WARMUP = 20_000   # samples before the reference RSS
RSS_MARGIN_KB = 64


def _phase(times: list, what: str) -> None:
    times.append((what, time.monotonic()))


def report(text: str) -> None:
    print(text)
    out = os.environ.get("PLUMB_VM_REPORT")
    if out:  # tests/vm/run.sh prints it after the run
        with open(out, "a") as f:
            f.write(text.rstrip("\n") + "\n")


def softnet_dropped() -> int:
    """Frames the kernel dropped before any socket (backlog full), all CPUs."""
    with open("/proc/net/softnet_stat") as f:
        return sum(int(line.split()[1], 16) for line in f if line.strip())


def filter_matches(can_id: int) -> list:
    """Frames the CAN core handed to each receiver registered on IFACE for
    exactly can_id, standard data frames (/proc/net/can/rcvlist_sff
    `matches`: counted before the socket queues them)."""
    out = []
    with open("/proc/net/can/rcvlist_sff") as f:
        for line in f:
            p = line.split()
            if len(p) >= 7 and p[0] == IFACE and p[1] == f"{can_id:03x}" and \
                    int(p[2], 16) == NODE_MASK:
                out.append(int(p[5]))
    return out


def proc_status(pid: int) -> dict:
    out = {}
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            k, _, v = line.partition(":")
            if k in ("VmRSS", "VmHWM"):
                out[k] = int(v.split()[0])  # kB
    return out


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        p = f.read().rsplit(")", 1)[1].split()
    return (int(p[11]) + int(p[12])) / os.sysconf("SC_CLK_TCK")


def is_subsequence(got: bytes, want: bytes, width: int = 3) -> bool:
    j = 0
    for i in range(0, len(want), width):
        if j < len(got) and got[j:j + width] == want[i:i + width]:
            j += width
    return j == len(got)


class Capture:
    """candump -L -d (its drops reported) of standard data frames with the
    given IDs into a file, read incrementally: the RESPONSEs (cmd_seq,
    opcode, result), the sequence numbers and times of ESTIMATE_INFO, the
    replay's SENSOR_SAMPLEs (DLC 5; the flood's have other DLCs), the
    latest STATUS pages."""

    def __init__(self, ids):
        flt = ",".join(f"{i:03X}:{NODE_MASK:08X}" for i in list(ids) + [PROBE_ID])
        self.path = f"/tmp/plumb-stress-{os.getpid()}.log"
        self.out = open(self.path, "w")
        self.p = track(subprocess.Popen(["candump", "-L", "-d", "-r", "16777216", f"{IFACE},{flt}"],
                                        stdout=self.out, stderr=subprocess.PIPE, text=True))
        self.f = open(self.path)
        self.buf = ""
        self.probes = set()
        self.drops = []
        self.responses = bytearray()  # cmd_seq, opcode, result of each RESPONSE
        self.own = 0                  # OK answers to GET_VERSION and PING (the test's own)
        self.info = []                # (seq, time) of each ESTIMATE_INFO
        self.samples = []             # seq of each SENSOR_SAMPLE with DLC 5
        self.bad_samples = 0          # SENSOR_SAMPLEs with another DLC
        self.status = {}
        self.page1 = []               # samples_received of each STATUS page 1
        probe_until(lambda: self.poll() and self.probes, "candump capture receiving", proc=self.p)

    def poll(self):
        self.buf += self.f.read()
        lines = self.buf.split("\n")
        self.buf = lines.pop()
        for line in lines:
            if line.startswith("DROPCOUNT"):
                self.drops.append(line)
                continue
            ts, _, frame = line.split()
            fid, data = frame.split("#")
            fid, data = int(fid, 16), bytes.fromhex(data)
            if fid == 0x220:
                self.info.append((data[0] | data[1] << 8, float(ts[1:-1])))
            elif fid == 0x040:
                if len(data) == 5:
                    self.samples.append(data[0] | data[1] << 8)
                else:
                    self.bad_samples += 1
            elif fid == 0x090:
                if data[1] in (9, 10) and data[2] == 0:
                    self.own += 1
                else:
                    self.responses += data[0:3]
            elif fid == 0x300:
                self.status[data[0]] = data
                if data[0] == 1:
                    self.page1.append(u32(data))
            elif fid == PROBE_ID:
                self.probes.add(frame)
        return True

    def stop(self):
        last = send_probe()
        wait_for(lambda: self.poll() and last in self.probes, "capture complete (last probe seen)",
                 proc=self.p)
        self.p.send_signal(signal.SIGINT)
        self.p.wait(timeout=60)
        self.out.close()
        self.poll()
        self.f.close()
        os.unlink(self.path)


def u32(page: bytes) -> int:
    return int.from_bytes(page[1:5], "little")


def ping(bus, seq: int, value: float):
    """Send PING (python-can); returns the condition: its answer seen."""
    import can
    bus.send(can.Message(arbitration_id=0x080, is_extended_id=False,
                         data=bytes([seq, 10, 0, 0]) + struct.pack("<f", value)))

    def answered():
        m = bus.recv(timeout=0.2)
        return m is not None and m.arbitration_id == 0x090 and \
            bytes(m.data[0:3]) == bytes([seq, 10, 0]) and f32(m.data[4:8]) == value
    return answered


def protocol_version(bus) -> int:
    """GET_VERSION: major * 256 + minor."""
    res = command(bus, 0x5B, 9)
    assert res is not None and res[0] == 0, res
    return int(res[2])


def unlock(bus, version: int) -> None:
    """Open the maintenance mode (1.4) with the simulator's default key."""
    if version >= 0x104:
        import test_bus
        from plumb_tools.cmd import SIM_KEY
        res = test_bus.unlock(bus, 0x5C, SIM_KEY)
        assert res is not None and res[0] == 0, res


def test_flood_during_1khz_replay(tmp_path):
    times = []
    _phase(times, "start")
    rec = tmp_path / "rec.csv"
    # 5 s (10 periods: it loops seamlessly), replayed with --loop until the
    # flood is over; the sequence numbers do not wrap within 65 s
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "5", "--seed", "11"]) == 0
    out = str(tmp_path / "flood.json")
    flooder = track(subprocess.Popen([sys.executable, __file__, IFACE, str(FLOOD_S), "2024", out],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True))
    cap = Capture([0x040, 0x090, 0x220, 0x300])
    sim = start_sim(*SIM)
    bus = can_bus([{"can_id": 0x090, "can_mask": 0x7FF}])
    try:
        version = protocol_version(bus)
    finally:
        bus.shutdown()
    drops0 = softnet_dropped()
    replay = track(subprocess.Popen([os.path.join(BIN, "plumb-replay"), str(rec), "--can", IFACE,
                                     "--lsb-rad", str(LSB), "--loop", "--no-progress"],
                                    stderr=subprocess.PIPE, text=True))
    assert flooder.stdout.readline().strip() == "ready", "the flooder did not start"
    wait_for(lambda: cap.poll() and cap.info, "the replay's first estimate", proc=replay)
    _phase(times, "set-up")
    flooder.stdin.write(f"{version}\n")
    flooder.stdin.flush()
    # the flood lasts FLOOD_S (the capture is read after it: no CPU taken from it)
    wait_for(lambda: flooder.poll() is not None, "the flood's end", timeout=FLOOD_S + WAIT_S)
    assert flooder.returncode == 0
    _phase(times, "flood")
    with open(out) as f:
        fl = json.load(f)
    with open(out + ".responses", "rb") as f:
        want_resp = f.read()
    cap.poll()
    # a few more samples after the flood, then stop the replay
    n_at_end = len(cap.samples)
    wait_for(lambda: cap.poll() and len(cap.samples) > n_at_end + 100, "samples after the flood",
             proc=replay)
    replay.send_signal(signal.SIGINT)
    _, rerr = replay.communicate(timeout=WAIT_S)
    assert replay.returncode == 0, rerr
    assert sim.poll() is None, f"the simulator died in the flood: {sim.stderr.read()}"
    # the replay's last sample is on the bus once a probe sent after it is
    last = send_probe()
    wait_for(lambda: cap.poll() and last in cap.probes, "the capture up to the replay's end",
             proc=cap.p)
    n_sent = len(cap.samples)
    # the node's count reaches the samples sent, or settles short of it (two
    # STATUS page 1 frames alike, 2 s apart, after the replay's end)
    k = len(cap.page1)
    wait_for(lambda: cap.poll() and (cap.page1[k:] and cap.page1[-1] >= n_sent
                                     or len(cap.page1) >= k + 2 and cap.page1[-1] == cap.page1[-2]),
             "STATUS samples_received reaching the samples replayed, or settling", proc=sim,
             detail=lambda: f"{n_sent} sent, STATUS page 1 {cap.page1[k:]}")
    # alive and answering: PING (python-can)
    bus = can_bus([{"can_id": 0x090, "can_mask": 0x7FF}])
    try:
        wait_for(ping(bus, 0xA5, 1234.5), "an answer to PING after the flood", proc=sim)
    finally:
        bus.shutdown()
    offered = {i: filter_matches(i) for i in (0x040, 0x080, 0x0C0)}
    drops = softnet_dropped() - drops0
    err = stop_sim(sim)  # the last STATUS pages: the counters as they end
    cap.stop()
    _phase(times, "end")
    st = {p: u32(v) for p, v in cap.status.items() if p in range(1, 12)}
    received, processed, missed = st[1], st[2], st[3]
    tx_dropped, ignored, overruns = st[5], st[6], st[11]
    queue_overflow = bool(cap.status[0][3] & 0x04)
    c = fl["counts"]
    ignored_sent = sum(c[k[0]] for k in FLOOD_KINDS if k[2] == "rx_ignored")
    cmds_sent = sum(c[k[0]] for k in FLOOD_KINDS if k[2] == "response")
    filtered = sum(c[k[0]] for k in FLOOD_KINDS if k[2] == "none")
    seqs = [s for s, _ in cap.info]
    t_rep0, t_rep1 = cap.info[0][1], cap.info[-1][1]
    n_resp = len(cap.responses) // 3
    # the node's socket is the only receiver of 0x080 and 0x0C0; candump's
    # is the other one of 0x040 (both bound before the first sample)
    node_offered = offered[0x040][-1:] + offered[0x080] + offered[0x0C0]
    unanswered = sum(node_offered) - (received + ignored + n_resp + cap.own)
    p20 = cap.status.get(20, bytes(8))  # 1.4: unlocks, key_failures, locked_refusals
    unlocks, key_failures, refusals = (int.from_bytes(p20[i:i + 2], "little") for i in (2, 4, 6))
    report(
        f"stress, flood during a 1 kHz replay ("
        + ", ".join(f"{w} {t - times[i][1]:.1f} s" for i, (w, t) in enumerate(times[1:])) + "):\n"
        f"  flood: {fl['sent']} frames in {fl['t1'] - fl['t0']:.2f} s "
        f"({fl['sent'] / (fl['t1'] - fl['t0']):.0f} frames/s), {fl['retries']} resends "
        f"(queue full)\n"
        + "".join(f"    {k[0]:<24} {c[k[0]]:>8}  ({k[2]})\n" for k in FLOOD_KINDS) +
        f"  expected: rx_ignored {ignored_sent}, RESPONSEs {cmds_sent}, {filtered} filtered out\n"
        f"  replay: {n_sent} samples on the bus over {t_rep1 - t_rep0:.1f} s "
        f"({n_sent / (t_rep1 - t_rep0):.0f}/s)\n"
        f"  node STATUS: received {received}, processed {processed}, missed {missed}, "
        f"late {st[4]}, tx_dropped {tx_dropped}, rx_ignored {ignored}, bus_errors {st[7]}, "
        f"rx_overruns {overruns}, queue_overflow {int(queue_overflow)}; RESPONSEs seen {n_resp}, "
        f"ESTIMATE_INFO {len(seqs)}; protocol {version >> 8}.{version & 0xFF}"
        + (f", locked_refusals {refusals}, unlocks {unlocks}, key_failures {key_failures}"
           if version >= 0x104 else "") + "\n"
        f"  kernel: frames offered to the node's socket 0x040 {offered[0x040]}, 0x080 "
        f"{offered[0x080]}, 0x0C0 {offered[0x0C0]}; neither taken nor counted {unanswered}; "
        f"backlog drops {drops}; capture drops {len(cap.drops)}\n"
        f"  plumb-hostsim run summary:\n" + "".join("  " + ln + "\n" for ln in err.splitlines()))
    # the capture is complete (its socket dropped nothing) and saw what the
    # node's socket was offered; the flood fell inside the replay
    assert not cap.drops, cap.drops
    assert offered[0x040] == [n_sent + cap.bad_samples] * 2, offered
    assert t_rep0 < fl["t0"] and fl["t1"] < t_rep1, "the flood did not fall inside the replay"
    assert n_sent < 65536 and len(set(cap.samples)) == n_sent
    if drops == 0:  # the kernel delivered every frame sent (else the offered counts hold)
        assert sorted(cap.samples) == list(range(n_sent))
        assert cap.bad_samples == c["sample_bad_dlc"]
        assert offered[0x080] == [cmds_sent + 2]  # + GET_VERSION and PING
        assert offered[0x0C0] == [c["target_bad_dlc"] + c["target_bad_component"]
                                  + c["target_nonfinite"]]
    # nothing invented; every sample taken processed or counted missed; the
    # telemetry of every processed one seen once (or counted dropped)
    assert received <= n_sent, "samples counted that were not sent"
    assert processed + missed == received
    assert len(set(seqs)) == len(seqs) and set(seqs) <= set(cap.samples)
    assert processed - tx_dropped <= len(seqs) <= processed, \
        f"telemetry lost uncounted (queue_overflow {queue_overflow})"
    assert st[7] == 0, "bus errors counted without error frames"
    # the flood: rx_ignored, the RESPONSEs in order, nothing else counted
    assert ignored <= ignored_sent
    assert is_subsequence(bytes(cap.responses), want_resp), \
        "a RESPONSE not predicted, or out of order"
    assert f"frames ignored     {ignored}" in err
    if version >= 0x104:  # the privileged commands refused LOCKED, counted; no UNLOCK
        assert unlocks == 0 and key_failures == 0
        assert refusals <= min(c["command_privileged"], 65535)
    # every frame offered to the node: taken, answered, or counted lost
    assert unanswered >= 0
    assert unanswered <= overruns + tx_dropped, f"{unanswered} frames lost uncounted"
    if overruns == 0 and tx_dropped == 0:  # nothing lost: exact
        assert received == n_sent and len(seqs) == processed
        if drops == 0:
            assert ignored == ignored_sent and bytes(cap.responses) == want_resp
            assert version < 0x104 or refusals == min(c["command_privileged"], 65535)


def test_lockstep_samples_memory_flat():
    # 65536 samples (model.py, as plumb-gen makes them): the frame of sample i
    # is that of i mod 65536 (its sequence number wraps there), packed once
    sig = model.SignalParams(duration_s=65.536, seed=12)
    _, angle, _ = model.generate(sig)
    frames = [FRAME.pack(0x040, 5, (i & 0xFFFF).to_bytes(2, "little")
                         + quantise(float(a), LSB)[0].to_bytes(3, "little", signed=True))
              for i, a in enumerate(angle)]
    assert len(frames) == 65536
    sim = start_sim("--lockstep", *SIM)
    pid = sim.pid
    bus = can_bus([{"can_id": 0x090, "can_mask": 0x7FF}, {"can_id": 0x220, "can_mask": 0x7FF}])
    gaps = []
    try:
        unlock(bus, protocol_version(bus))
        res = command(bus, 1, 6, index=13, value=float(DIVIDER))  # telemetry_divider
        assert res is not None and res[0] == 0 and res[2] == DIVIDER, res
        mem0 = proc_status(pid)
        sock = bus.socket  # python-can's socket: the frames packed once, sent as they are
        sent = acked = 0
        mem_warm = cpu_warm = t_warm = None
        t0 = time.monotonic()
        while acked < LOCKSTEP_N:
            while sent < LOCKSTEP_N and sent - acked < WINDOW:
                sock.send(frames[sent & 0xFFFF])
                sent += 1
            m = bus.recv(timeout=WAIT_S)
            assert m is not None, f"no acknowledgement: {sent} sent, {acked} acknowledged"
            if m.arbitration_id != 0x220:
                continue
            seq = m.data[0] | m.data[1] << 8
            idx = sent - 1 - ((sent - 1 - seq) & 0xFFFF)
            if idx != acked + DIVIDER - 1:  # a sample lost or doubled, or telemetry lost
                gaps.append((acked, idx))
            acked = idx + 1
            if mem_warm is None and acked >= WARMUP:
                mem_warm, cpu_warm, t_warm = proc_status(pid), cpu_s(pid), time.monotonic()
        t1 = time.monotonic()
        mem1, cpu1 = proc_status(pid), cpu_s(pid)
    finally:
        bus.shutdown()
    err = stop_sim(sim)
    rate = (LOCKSTEP_N - WARMUP) / (t1 - t_warm)
    report(
        f"stress, lock-step, {LOCKSTEP_N} samples in {t1 - t0:.1f} s: "
        f"{LOCKSTEP_N / (t1 - t0):.0f} samples/s ({rate:.0f}/s after warm-up), window {WINDOW}, "
        f"telemetry_divider {DIVIDER}; simulator CPU "
        f"{1e6 * (cpu1 - cpu_warm) / (LOCKSTEP_N - WARMUP):.1f} us/sample\n"
        f"  RSS start {mem0['VmRSS']} kB (HWM {mem0['VmHWM']}), after {WARMUP} samples "
        f"{mem_warm['VmRSS']} kB (HWM {mem_warm['VmHWM']}), end {mem1['VmRSS']} kB "
        f"(HWM {mem1['VmHWM']}); margin {RSS_MARGIN_KB} kB\n"
        f"  acknowledgements out of place: {gaps[:5]}{' ...' if len(gaps) > 5 else ''}\n"
        f"  plumb-hostsim run summary:\n" + "".join("  " + ln + "\n" for ln in err.splitlines()))
    assert f"samples received   {LOCKSTEP_N}\n" in err
    assert f"samples processed  {LOCKSTEP_N}\n" in err
    assert "samples missed     0 " in err and "frames ignored     0\n" in err
    assert "telemetry dropped  0\n" in err and not gaps
    assert mem1["VmRSS"] <= mem_warm["VmRSS"] + RSS_MARGIN_KB, (mem_warm, mem1)
    assert mem1["VmHWM"] <= mem_warm["VmHWM"] + RSS_MARGIN_KB, (mem_warm, mem1)
