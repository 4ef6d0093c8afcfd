"""Issue 12 (multi-node): `plumb-cmd scan` lists the nodes present with
their versions; here against fake nodes on python-can's virtual bus (the
simulator in the VM stage: tools/tests/vm/test_tools.py)."""
from __future__ import annotations

import threading

import can
import pytest

from plumb_tools import scan
from plumb_tools.busio import load_dbc

DB = load_dbc()


class FakeNodes(threading.Thread):
    """Nodes answering GET_VERSION (RESPONSE + FW_VERSION) and sending a
    HEARTBEAT at start; `mute` nodes only send heartbeats."""

    def __init__(self, channel, nodes, mute=()):
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.nodes, self.mute = set(nodes), set(mute)
        self.stop = threading.Event()
        self.ready = threading.Event()

    def send(self, name, node, **sig):
        m = DB.get_message_by_name(name)
        self.bus.send(can.Message(arbitration_id=m.frame_id + node, data=m.encode(sig),
                                  is_extended_id=False))

    def run(self):
        import time
        cmd = DB.get_message_by_name("COMMAND")
        last = 0.0
        while not self.stop.is_set():
            if time.monotonic() - last > 0.1:  # heartbeats (a real node: every 1 s)
                last = time.monotonic()
                for n in self.nodes | self.mute:
                    self.send("HEARTBEAT", n, uptime_ms=1000 * n, state=1, counter=0,
                              proto_major=1, proto_minor=5)
                self.ready.set()
            m = self.bus.recv(0.05)
            if m is None or not 0x080 <= m.arbitration_id <= 0x08F:
                continue
            n = m.arbitration_id - 0x080
            if n not in self.nodes:
                continue
            c = cmd.decode(m.data, decode_choices=False)
            self.send("FW_VERSION", n, proto_major=1, proto_minor=5, fw_major=0, fw_minor=n,
                      fw_patch=1, build=42)
            self.send("RESPONSE", n, cmd_seq=c["cmd_seq"], opcode=c["opcode"], result=0, index=0,
                      value=float(1 * 256 + 5))

    def close(self):
        self.stop.set()
        self.join(5)
        self.bus.shutdown()


@pytest.fixture
def bus():
    b = can.Bus(interface="virtual", channel="scan-test")
    yield b
    b.shutdown()


def test_scan_lists_every_node_present_with_its_versions(bus):
    fake = FakeNodes("scan-test", nodes=(2, 5), mute=(9,))
    fake.start()
    try:
        assert fake.ready.wait(5)
        found = scan.scan(bus, DB, seconds=0.5)
    finally:
        fake.close()
    assert [n.node for n in found] == [2, 5, 9]
    names = scan.state_names(DB)
    words = [n.words(names) for n in found]
    assert words[0] == "node 2: firmware 0.2.1 (build 42), protocol 1.5, RUN, up 2.0 s"
    assert words[1].startswith("node 5: firmware 0.5.1 (build 42), protocol 1.5, RUN")
    assert words[2] == "node 9: no answer to GET_VERSION, RUN, up 9.0 s"


def test_scan_of_an_empty_bus_finds_nothing(bus):
    assert scan.scan(bus, DB, seconds=0.2) == []


def test_plumb_cmd_scan(monkeypatch, capsys):
    from plumb_tools import cmd
    monkeypatch.setenv("PLUMB_TEST_VIRTUAL_BUS", "1")
    fake = FakeNodes("scan-cmd", nodes=(0, 3))
    fake.start()
    try:
        assert fake.ready.wait(5)
        rc = cmd.main(["--can", "scan-cmd", "scan", "0.5"])
    finally:
        fake.close()
    out = capsys.readouterr()
    assert rc == 0, out.err
    assert out.out.splitlines() == [
        "node 0: firmware 0.0.1 (build 42), protocol 1.5, RUN, up 0.0 s",
        "node 3: firmware 0.3.1 (build 42), protocol 1.5, RUN, up 3.0 s"]
    assert cmd.main(["--can", "scan-empty", "scan", "0.2"]) == 3
    assert "no plumb node answered" in capsys.readouterr().err
