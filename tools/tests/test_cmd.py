"""plumb-cmd against a scripted node on python-can's virtual bus: verbs,
words, exit codes. (tests/vm/: the same against the real simulator.)"""
from __future__ import annotations

import struct
import threading

import can
import pytest

from plumb_tools import cmd
from plumb_tools.busio import dbc_protocol, load_dbc

VERSION = dbc_protocol(load_dbc())  # the firmware speaks the DBC's version
V = f"{VERSION[0]}.{VERSION[1]}"
N_PARAMS = len(load_dbc().get_message_by_name("COMMAND").get_signal_by_name("index").choices)


class FakeNode(threading.Thread):
    """Answers COMMAND frames like the firmware's node (a subset);
    `answers` {opcode: (result, value)} overrides it (a misbehaving node)."""

    PRIVILEGED = {1, 2, 3, 4, 6, 7, 8, 11, 12, 13}  # docs/protocol.md

    def __init__(self, channel, node=0, proto=VERSION, answers=None, key=None, alive=False):
        super().__init__(daemon=True)
        self.alive = alive  # sends HEARTBEAT and STATUS (a silent-telemetry node: False)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.node, self.proto, self.stop = node, proto, threading.Event()
        self.params = {0: 1.0, 1: 1.0, 2: 1e-5, 3: 0.0, 5: 0.0, 6: 1.0, 9: 0.02, 12: 1e-8}
        self.answers = answers or {}
        self.commands = 0  # COMMAND frames received
        self.ops = []      # their opcodes, in order
        self.key, self.unlocked = key, False  # key: the maintenance mode as the node's
        self.keys_seen = []                   # the keys UNLOCK frames carried
        self.start()

    def telemetry(self):
        """A live node's HEARTBEAT and STATUS page 1 (samples received, growing):
        what plumb-cmd ping's health check listens for (issue 12)."""
        import time
        now = time.monotonic()
        if now - getattr(self, "_last_tm", 0.0) < 0.1:
            return
        self._last_tm = now
        self.samples = getattr(self, "samples", 0) + 100
        db = load_dbc()
        for name, sig in (("HEARTBEAT", {"uptime_ms": self.samples, "state": 1, "counter": 0,
                                         "proto_major": self.proto[0], "proto_minor": self.proto[1]}),
                          ("STATUS", {"page": 1, "samples_received": self.samples})):
            msg = db.get_message_by_name(name)
            self.bus.send(can.Message(arbitration_id=msg.frame_id + self.node,
                                      data=msg.encode(sig, strict=False), is_extended_id=False))

    def run(self):
        while not self.stop.is_set():
            if self.alive:
                self.telemetry()
            m = self.bus.recv(0.05)
            if m is None or m.arbitration_id != 0x080 + self.node:
                continue
            self.commands += 1
            seq, op, idx = m.data[0], m.data[1], m.data[2]
            self.ops.append(op)
            value = struct.unpack("<f", bytes(m.data[4:8]))[0]
            res, out, reason = 0, 0.0, 0
            if op in self.answers:
                res, out = self.answers[op]
            elif self.key is not None and op == 14:  # UNLOCK: the key as bytes
                k = idx << 32 | struct.unpack("<I", bytes(m.data[4:8]))[0]
                self.keys_seen.append(k)
                res, out = (0, 60.0) if k == self.key else (9, 0.0)
                self.unlocked |= res == 0
            elif self.key is not None and op == 15:
                self.unlocked = False
            elif self.key is not None and op in self.PRIVILEGED and not self.unlocked:
                res, out = 7, self.params.get(idx, 0.0) if op == 6 else 0.0
            elif op == 9:
                out = self.proto[0] * 256 + self.proto[1]
                self.bus.send(can.Message(arbitration_id=0x710 + self.node,
                                          data=bytes([*self.proto, 0, 1, 0, 0, 0, 0]), is_extended_id=False))
            elif op == 10:
                out = value
            elif op == 5:
                res, out = (0, self.params.get(idx, 0.0)) if idx < N_PARAMS else (2, 0.0)
            elif op == 6:
                if idx == 3 and value < 4:
                    res, out, reason = 5, self.params[3], 10  # SINGULAR
                elif idx == 1 and value > 400:  # w dt >= pi at 1 kHz
                    res, out, reason = 5, self.params[1], 4  # NYQUIST
                elif idx == 9 and not 0 < value < 2:
                    res, out = 3, self.params[9]  # OUT_OF_RANGE
                else:
                    self.params[idx] = value
                    out = value
            elif op == 7:
                res = 6
            elif op in (1, 2, 3, 4, 8):
                res = 0
            else:
                res = 1
            self.bus.send(can.Message(arbitration_id=0x090 + self.node,
                                      # byte 3: the index echoed (OK), the reason (a refusal, 1.5)
                                      data=bytes([seq, op, res, idx if res == 0 or self.proto < (1, 5)
                                                  else reason]) + struct.pack("<f", out),
                                      is_extended_id=False))

    def close(self):
        self.stop.set()
        self.join()
        self.bus.shutdown()


@pytest.fixture
def node(monkeypatch, request):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    n = FakeNode(request.node.name, alive=True)
    yield request.node.name
    n.close()


def run(capsys, *argv):
    rc = cmd.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out + out.err


def test_version_ping_get_set_select(node, capsys):
    rc, out = run(capsys, "--can", node, "version")
    assert rc == 0 and f"protocol {V} (DBC: {V})" in out
    rc, out = run(capsys, "--can", node, "ping", "42")
    assert rc == 0 and "ping 42 -> 42" in out
    rc, out = run(capsys, "--can", node, "set", "window", "500")
    assert rc == 0 and "window = 500" in out
    rc, out = run(capsys, "--can", node, "get", "window")
    assert rc == 0 and "window = 500" in out
    rc, out = run(capsys, "--can", node, "set", "estimator", "kf-q31")
    assert rc == 0 and "estimator = kf-q31" in out
    rc, out = run(capsys, "--can", node, "select", "lsq-q31")
    assert rc == 0 and "estimator lsq-q31" in out
    rc, out = run(capsys, "--can", node, "get", "--all")
    assert rc == 0 and "lsb_rad = 1e-08" in out and "telemetry_divider = 0" in out


def test_refusals_have_their_exit_codes(node, capsys):
    rc, out = run(capsys, "--can", node, "set", "window", "2")
    assert rc == 15 and "REJECTED" in out and "value now in force: 0" in out
    rc, out = run(capsys, "--can", node, "save")
    assert rc == 16 and "STORAGE_ERROR" in out
    rc, out = run(capsys, "--can", node, "set", "bogus", "1")
    assert rc == 2 and "unknown parameter 'bogus'" in out
    rc, out = run(capsys, "--can", node, "select", "pid")
    assert rc == 2 and "unknown estimator 'pid'" in out
    rc, out = run(capsys, "--can", node, "fly")
    assert rc == 2 and "unknown verb" in out


def test_silent_node_and_mismatch(monkeypatch, capsys):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    rc, out = run(capsys, "--can", "nobody-here", "--timeout", "0.3", "ping")
    assert rc == 3 and "silent" in out and "Traceback" not in out
    n = FakeNode("old-firmware", proto=(2, 3))
    try:
        rc, out = run(capsys, "--can", "old-firmware", "ping")
        assert rc == 4 and f"firmware speaks 2.3, the DBC describes {V}" in out
    finally:
        n.close()


def test_missing_interface_is_one_line(capsys):
    rc, out = run(capsys, "--can", "nocan42", "ping")
    assert rc == 1 and "nocan42 not found" in out and "Traceback" not in out
    rc, out = run(capsys, "--slcan", "/dev/nonexistent-tty", "ping")
    assert rc == 1 and "cannot open SLCAN port" in out


# ---- the maintenance mode (issue 11, docs/security.md) ----------------------------

SIM_KEY = 0x2EB41FB5DF  # tests/unit/test_node.c's: the C and the Python derivation agree


@pytest.fixture
def locked(monkeypatch, request):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    monkeypatch.delenv("PLUMB_KEY", raising=False)
    n = FakeNode(request.node.name, key=SIM_KEY)
    yield request.node.name, n
    n.close()


def test_key_is_derived_from_the_device_id(capsys):
    assert cmd.SIM_UID == (0x4D554C50, 0x49532D42, 0x0000004D)
    assert cmd.SIM_KEY == SIM_KEY == cmd.derive_key(cmd.SIM_UID)
    assert cmd.derive_key(cmd.SIM_UID, b"site") == 0xD8F414DA67
    assert cmd.derive_key((0, 0, 0)) == 0x8DDA73A070
    for text in ("4D554C50-49532D42-0000004D", "4d554c50 49532d42 4d",
                 "0x1fff7a10: 4d554c50 49532d42 0000004d", "4D554C5049532D420000004D"):
        rc, out = run(capsys, "key", text)
        assert rc == 0 and "device 4D554C50-49532D42-0000004D: key 2eb41fb5df" in out, text
    rc, out = run(capsys, "key", "4D554C50-49532D42-0000004D", "--salt", "site")
    assert rc == 0 and "key d8f414da67 (salted)" in out
    rc, out = run(capsys, "key", "12-34")
    assert rc == 2 and "not a device ID" in out
    rc, out = run(capsys, "key", "4D554C50-49532D42-0000004D", "--pepper", "x")
    assert rc == 2 and "--salt" in out


def test_a_locked_node_refuses_without_the_key(locked, capsys):
    ch, n = locked
    rc, out = run(capsys, "--can", ch, "set", "window", "500")
    assert rc == 17 and "LOCKED" in out and "--key KEY" in out and "docs/security.md" in out
    assert n.params[3] == 0.0
    rc, out = run(capsys, "--can", ch, "get", "window")  # reading is open
    assert rc == 0 and "window = 0" in out
    rc, out = run(capsys, "--can", ch, "save")
    assert rc == 17


def test_key_unlocks_for_one_verb_and_locks_after(locked, capsys):
    ch, n = locked
    rc, out = run(capsys, "--can", ch, "--key", "2eb41fb5df", "set", "window", "500")
    assert rc == 0 and "window = 500" in out
    assert n.ops == [9, 14, 6, 15] and n.keys_seen == [SIM_KEY] and not n.unlocked
    # 0x prefix, capitals, fewer digits; a refusal of the verb still locks after it
    n.ops.clear()
    rc, out = run(capsys, "--can", ch, "--key", "0x2EB41FB5DF", "set", "window", "2")
    assert rc == 15 and n.ops == [9, 14, 6, 15] and not n.unlocked
    # a verb that changes nothing needs no key: none sent
    n.ops.clear()
    rc, out = run(capsys, "--can", ch, "--key", "2eb41fb5df", "get", "window")
    assert rc == 0 and n.ops == [9, 5]


def test_wrong_key_and_rate_limit_send_nothing_else(locked, capsys):
    ch, n = locked
    rc, out = run(capsys, "--can", ch, "--key", "1", "set", "window", "500")
    assert rc == 19 and "BAD_KEY" in out and "nothing else sent" in out
    assert n.ops == [9, 14] and n.keys_seen == [1] and n.params[3] == 0.0
    n.answers[14] = (8, 37.0)
    n.ops.clear()
    rc, out = run(capsys, "--can", ch, "--key", "2eb41fb5df", "save")
    assert rc == 18 and "RATE_LIMITED" in out and "37 s" in out and n.ops == [9, 14]
    n.answers[14] = (9, 4.0)
    rc, out = run(capsys, "--can", ch, "unlock", "2eb41fb5df")
    assert rc == 19 and "refused for 4 s" in out


def test_unlock_and_lock_verbs(locked, capsys):
    ch, n = locked
    rc, out = run(capsys, "--can", ch, "unlock", "2eb41fb5df")
    assert rc == 0 and "maintenance mode open (60 s" in out and n.unlocked
    rc, out = run(capsys, "--can", ch, "set", "window", "400")  # open: no key needed
    assert rc == 0 and n.params[3] == 400.0
    rc, out = run(capsys, "--can", ch, "lock")
    assert rc == 0 and "maintenance mode closed" in out and not n.unlocked
    rc, out = run(capsys, "--can", ch, "set", "window", "300")
    assert rc == 17 and n.params[3] == 400.0


def test_key_file_and_environment(locked, capsys, tmp_path, monkeypatch):
    ch, n = locked
    kf = tmp_path / "key"
    kf.write_text("  2eb41fb5df\n")
    rc, out = run(capsys, "--can", ch, "--key-file", str(kf), "select", "kf")
    assert rc == 0 and n.ops[-3:] == [14, 1, 15]
    monkeypatch.setenv("PLUMB_KEY", "2eb41fb5df")
    rc, out = run(capsys, "--can", ch, "reset")
    assert rc == 0 and n.ops[-3:] == [14, 2, 15]
    # refused before anything is sent: a key that is not one, a missing file, both options
    n.commands = 0
    for argv in (["--key", "xyz", "reset"], ["--key", "12345678901", "reset"],
                 ["--key-file", str(tmp_path / "none"), "reset"], ["unlock", "0xZZ"]):
        rc, out = run(capsys, "--can", ch, *argv)
        assert rc == 2 and "Traceback" not in out, argv
    with pytest.raises(SystemExit):
        cmd.main(["--can", ch, "--key", "1", "--key-file", str(kf), "reset"])
    assert n.commands == 0


# ---- parameters described once (issue 12): units, enum names, ranges, reasons --------


def test_get_shows_units_and_enum_names(node, capsys):
    rc, out = run(capsys, "--can", node, "get", "omega_hz")
    assert rc == 0 and "omega_hz = 1 Hz" in out
    rc, out = run(capsys, "--can", node, "get", "equilibrium")
    assert rc == 0 and "equilibrium = stable" in out
    rc, out = run(capsys, "--can", node, "get", "--all")
    assert rc == 0
    for line in ("estimator = lsq", "omega_hz = 1 Hz", "sigma = 1e-05 rad", "window = 0 samples",
                 "equilibrium = stable", "kf_form = quadrature", "mu = 0.02", "retune = off",
                 "lsb_rad = 1e-08 rad per LSB", "step_restart = off"):
        assert line + "\n" in out, line


def test_set_takes_enum_names_and_numbers(node, capsys):
    rc, out = run(capsys, "--can", node, "set", "equilibrium", "unstable")
    assert rc == 0 and "equilibrium = unstable" in out
    rc, out = run(capsys, "--can", node, "get", "equilibrium")
    assert rc == 0 and "equilibrium = unstable" in out
    rc, out = run(capsys, "--can", node, "set", "kf_form", "ode")
    assert rc == 0 and "kf_form = ode" in out
    rc, out = run(capsys, "--can", node, "set", "retune", "on")
    assert rc == 0 and "retune = on" in out
    # a number for an enum still works
    rc, out = run(capsys, "--can", node, "set", "equilibrium", "0")
    assert rc == 0 and "equilibrium = stable" in out
    rc, out = run(capsys, "--can", node, "set", "estimator", "ekf")
    assert rc == 0 and "estimator = ekf" in out


def test_unknown_enum_name_is_a_usage_error_listing_the_names(monkeypatch, request, capsys):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    n = FakeNode(request.node.name)
    try:
        rc, out = run(capsys, "--can", request.node.name, "set", "equilibrium", "sideways")
        assert rc == 2 and "'sideways' is neither a number nor a name of equilibrium" in out
        assert "names: stable (0), unstable (1)" in out and "Traceback" not in out
        rc, out = run(capsys, "--can", request.node.name, "set", "window", "wide")
        assert rc == 2 and "'wide' is not a number" in out
        assert n.commands == 0  # refused before anything was sent
    finally:
        n.close()


def test_out_of_range_shows_the_range(node, capsys):
    rc, out = run(capsys, "--can", node, "set", "mu", "3")
    assert rc == 13 and "OUT_OF_RANGE; mu takes 0 < mu < 2" in out
    assert "the value now in force: 0.02" in out


def test_rejected_shows_the_reason(node, capsys):
    rc, out = run(capsys, "--can", node, "set", "omega_hz", "600")
    assert rc == 15
    assert "REJECTED: w*dt >= pi: the oscillation aliases at this rate (NYQUIST)" in out
    assert "the value now in force: 1 Hz" in out
    rc, out = run(capsys, "--can", node, "set", "window", "2")
    assert rc == 15 and "window too short to separate the oscillation (SINGULAR)" in out


def test_a_1_4_node_gives_no_reason(monkeypatch, capsys):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    n = FakeNode("node-1-4", proto=(VERSION[0], 4))
    try:
        rc, out = run(capsys, "--can", "node-1-4", "set", "window", "2")
        # byte 3 is the echoed index (3 = window) there, not a reason (3 OMEGA)
        assert rc == 15 and "REJECTED (the value now in force: 0 samples)" in out
        assert "OMEGA" not in out
    finally:
        n.close()


def test_f32_text_is_fmt32_without_numpy():
    import random
    from plumb_tools.busio import fmt32
    rng = random.Random(12)
    vals = [0.0, -0.0, 1.0, 500.0, 1e-8, 0.02, 1e-4, 9.99e-5, 1e6, 999999.9, 123456789.0,
            3.4e38, 1e-45, 4294967295.0, float("nan"), float("inf"), -float("inf")]
    vals += [rng.choice([1, -1]) * 10 ** rng.uniform(-45, 38.5) for _ in range(3000)]
    vals += [float(rng.randint(-10 ** 9, 10 ** 9)) for _ in range(1000)]
    for v in vals:
        assert cmd.f32_text(v) == fmt32(v), v


def test_unlock_sends_the_key_bytes_as_they_are(monkeypatch, capsys):
    """UNLOCK is packed by the DBC's COMMAND with the key's low 32 bits
    written as bytes: a float32 signalling NaN pattern is not quietened."""
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    key = 0xAB7F800001  # bits 0..31: a signalling NaN as a float32
    n = FakeNode("snan-key", key=key)
    try:
        rc, out = run(capsys, "--can", "snan-key", "unlock", "ab7f800001")
        assert rc == 0 and n.keys_seen == [key] and n.unlocked
    finally:
        n.close()
