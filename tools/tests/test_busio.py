"""busio's SLCAN bus (python-can's slcan interface) against a fake SLCAN
adapter on a socket:// URL: garbled lines are counted and skipped, a lost
link is one ToolError. SlcanLink is the fake, shared with
tests/regression/test_tools_cmd_slcan_garbage.py."""
from __future__ import annotations

import socket
import threading
import time

import can
import pytest

from plumb_tools import busio


class SlcanLink(threading.Thread):
    """A fake SLCAN adapter on socket://127.0.0.1:PORT bridged to python-can's
    virtual bus `channel` (where test_cmd.FakeNode answers): SLCAN lines
    from the tool go onto the bus; each frame from the bus comes back as an
    SLCAN line, preceded by `garbage` (raw bytes); `only_garbage`: the frame
    itself is dropped. send_raw() writes bytes to the tool; drop() closes
    the connection."""

    def __init__(self, channel, garbage: bytes = b"", only_garbage: bool = False):
        super().__init__(daemon=True)
        self.bus = can.Bus(interface="virtual", channel=channel)
        self.srv = socket.create_server(("127.0.0.1", 0))
        self.url = f"socket://127.0.0.1:{self.srv.getsockname()[1]}"
        self.garbage, self.only_garbage = garbage, only_garbage
        self.stop, self.connected = threading.Event(), threading.Event()
        self.conn = None
        self.lock = threading.Lock()
        self.start()

    def run(self):
        self.srv.settimeout(0.05)
        buf = b""
        while not self.stop.is_set():
            if self.conn is None:
                try:
                    conn, _ = self.srv.accept()
                except socket.timeout:
                    continue
                conn.settimeout(0.01)
                self.conn = conn
                self.connected.set()
            try:
                chunk = self.conn.recv(4096)
                if not chunk:
                    self._close()
                    continue
                buf += chunk
            except socket.timeout:
                pass
            except OSError:
                self._close()
                continue
            while b"\r" in buf:
                line, buf = buf.split(b"\r", 1)
                if line[:1] == b"t":  # tIIIL<data>: a standard frame to the node
                    n = int(line[4:5])
                    self.bus.send(can.Message(arbitration_id=int(line[1:4], 16),
                                              data=bytes.fromhex(line[5:5 + 2 * n].decode()),
                                              is_extended_id=False))
            m = self.bus.recv(0.01)
            if m is not None:
                out = self.garbage
                if not self.only_garbage:
                    out += f"t{m.arbitration_id:03X}{m.dlc}{bytes(m.data).hex().upper()}\r".encode()
                self.send_raw(out)

    def send_raw(self, data: bytes):
        with self.lock:
            if self.conn is not None:
                try:
                    self.conn.sendall(data)
                except OSError:
                    self._close()

    def _close(self):
        if self.conn is not None:
            self.conn.close()
            self.conn = None

    def drop(self):
        with self.lock:
            if self.conn is not None:
                self.conn.shutdown(socket.SHUT_RDWR)

    def close(self):
        self.stop.set()
        self.join()
        self._close()
        self.bus.shutdown()
        self.srv.close()


class Args:
    can = None
    log = None
    node = 0

    def __init__(self, url):
        self.slcan = url


@pytest.fixture
def link(request):
    lk = SlcanLink(request.node.name)
    yield lk
    lk.close()


def test_garbled_lines_are_counted_and_skipped(link):
    bus = busio.open_bus(Args(link.url))
    try:
        assert link.connected.wait(10)
        link.send_raw(b"tZZZ8\r" b"t09\r" b"t0908\x80\x81\xff\r" b"t0902ABCD\r")
        deadline = time.monotonic() + 10
        m = None
        while m is None and time.monotonic() < deadline:
            m = bus.recv(0.1)
        assert m is not None and m.arbitration_id == 0x090 and bytes(m.data) == b"\xab\xcd"
        assert bus.garbled == 3
        assert busio.garbled_text(bus) == "3 garbled SLCAN lines skipped"
        link.send_raw(b"t7001\x80\r" b"t7011FF\r")  # the buffer is clean after a byte >= 0x80
        m = None
        while m is None and time.monotonic() < deadline:
            m = bus.recv(0.1)
        assert m is not None and m.arbitration_id == 0x701 and bus.garbled == 4
    finally:
        bus.shutdown()


def test_lost_link_is_a_tool_error(link):
    bus = busio.open_bus(Args(link.url))
    try:
        assert link.connected.wait(10)
        link.drop()
        deadline = time.monotonic() + 10
        with pytest.raises(busio.ToolError) as e:
            while time.monotonic() < deadline:
                bus.recv(0.1)
        assert e.value.code == busio.EXIT_BUS and f"SLCAN link {link.url}" in str(e.value)
    finally:
        bus.shutdown()  # no error: the link is gone already
