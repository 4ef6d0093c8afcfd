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

    def __init__(self, channel, node=0, proto=VERSION, answers=None):
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.node, self.proto, self.stop = node, proto, threading.Event()
        self.params = {0: 1.0, 1: 1.0, 2: 1e-5, 3: 0.0, 12: 1e-8}
        self.answers = answers or {}
        self.commands = 0  # COMMAND frames received
        self.start()

    def run(self):
        while not self.stop.is_set():
            m = self.bus.recv(0.05)
            if m is None or m.arbitration_id != 0x080 + self.node:
                continue
            self.commands += 1
            seq, op, idx = m.data[0], m.data[1], m.data[2]
            value = struct.unpack("<f", bytes(m.data[4:8]))[0]
            res, out = 0, 0.0
            if op in self.answers:
                res, out = self.answers[op]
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
                    res, out = 5, self.params[3]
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
                                      data=bytes([seq, op, res, idx]) + struct.pack("<f", out),
                                      is_extended_id=False))

    def close(self):
        self.stop.set()
        self.join()
        self.bus.shutdown()


@pytest.fixture
def node(monkeypatch, request):
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    n = FakeNode(request.node.name)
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
