"""Issue 12: one board link, many tools. The board image in QEMU serves its
SLCAN link to one client; plumb-link holds it and re-serves it on python-can's
udp_multicast, and several tools use it at the same time (--link); a second
direct client is told the link is busy and by whom; plumb-replay feeds the
board over SLCAN (directly and through the link) in lock-step.

The QEMU part is skipped without qemu-system-arm or the image, unless
PLUMB_REQUIRE_QEMU=1 (CI)."""
from __future__ import annotations

import os
import random
import shutil
import signal
import subprocess
import sys
import time

import can
import pytest

from plumb_tools import busio, gen
from plumb_tools.cmd import SIM_KEY, format_key
from plumb_tools.qemu import DEFAULT_ELF, QEMU, BoardQemu

BIN = os.path.dirname(sys.executable)
HAVE_QEMU = shutil.which(QEMU) is not None and os.path.exists(
    os.environ.get("PLUMB_BOARD_ELF", DEFAULT_ELF))
needs_qemu = pytest.mark.skipif(not HAVE_QEMU and os.environ.get("PLUMB_REQUIRE_QEMU") != "1",
                                reason="needs qemu-system-arm and build/board-qemu/plumb.elf")
WAIT_S = 120.0


def tool(name, *args, timeout=300):
    r = subprocess.run([os.path.join(BIN, name), *args], capture_output=True, text=True,
                       timeout=timeout)
    return r.returncode, r.stdout + r.stderr


def wait_line(p, text, what):
    """Read p's stderr until a line containing text (p must be running)."""
    end = time.monotonic() + WAIT_S
    seen = []
    while time.monotonic() < end:
        line = p.stderr.readline()
        if not line:
            pytest.fail(f"{what}: the process ended ({p.wait()}): {''.join(seen)}")
        seen.append(line)
        if text in line:
            return line
    pytest.fail(f"{what}: not within {WAIT_S} s: {''.join(seen)}")


def test_a_second_holder_of_an_slcan_port_is_told_it_is_busy(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    first = busio.hold_link("socket://127.0.0.1:5555")
    try:
        with pytest.raises(busio.LinkBusy, match=r"busy: held by pid %d" % os.getpid()):
            busio.hold_link("socket://127.0.0.1:5555")
        busio.hold_link("socket://127.0.0.1:5556").close()  # another port: free
    finally:
        first.close()
    busio.hold_link("socket://127.0.0.1:5555").close()  # released with the port


def test_python_can_options_and_configuration_name_the_bus(monkeypatch, tmp_path):
    """-i/-c (python-can's own options) and python-can's configuration
    ($CAN_INTERFACE / $CAN_CHANNEL) open any interface: here the virtual one."""
    import argparse
    ap = argparse.ArgumentParser()
    busio.add_bus_args(ap)
    bus = busio.open_bus(ap.parse_args(["-i", "virtual", "-c", "cfgtest"]))
    peer = can.Bus(interface="virtual", channel="cfgtest")
    try:
        peer.send(can.Message(arbitration_id=0x123, data=b"\x01", is_extended_id=False))
        assert bus.recv(5).arbitration_id == 0x123
    finally:
        bus.shutdown()
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "cfgtest")
    bus = busio.open_bus(ap.parse_args([]))
    try:
        peer.send(can.Message(arbitration_id=0x124, data=b"\x02", is_extended_id=False))
        assert bus.recv(5).arbitration_id == 0x124
    finally:
        bus.shutdown()
        peer.shutdown()
    monkeypatch.delenv("CAN_INTERFACE")
    monkeypatch.delenv("CAN_CHANNEL")
    monkeypatch.setenv("HOME", str(tmp_path))  # no ~/.canrc
    monkeypatch.chdir(tmp_path)                 # (python-can reads ./can.ini on Windows only)
    with pytest.raises(busio.ToolError, match="no bus: give --can"):
        busio.open_bus(ap.parse_args([]))


def test_environment_names_node_and_dbc(monkeypatch, tmp_path):
    import argparse
    monkeypatch.setenv("PLUMB_NODE", "7")
    ap = argparse.ArgumentParser()
    busio.add_bus_args(ap)
    assert ap.parse_args([]).node == 7
    monkeypatch.setenv("PLUMB_NODE", "x")
    ap = argparse.ArgumentParser()
    busio.add_bus_args(ap)
    with pytest.raises(busio.ToolError, match=r"PLUMB_NODE"):
        busio.check_node(ap.parse_args([]).node)
    env = dict(os.environ, PLUMB_DBC=str(tmp_path / "missing.dbc"))
    r = subprocess.run([os.path.join(BIN, "plumb-cmd"), "--version"], env=env,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "missing.dbc" in r.stdout and "no protocol" in r.stdout


def test_the_link_forwards_each_frame_once_and_never_back(capsys):
    """plumb-link between a bus (python-can's virtual one, in this process)
    and its multicast group: the bus's frames reach the group, the group's
    reach the bus, each once; the group's loopback of the link's own
    datagrams never goes back to the bus; a stray datagram is counted."""
    import socket
    import threading
    from plumb_tools import link
    ch, group = "link-echo", f"239.74.{random.randrange(164, 255)}.{random.randrange(1, 255)}"
    board = can.Bus(interface="virtual", channel=ch)
    tool_bus = can.Bus(interface="udp_multicast", channel=group)
    stop = threading.Event()
    rc = []
    t = threading.Thread(target=lambda: rc.append(link.main(
        ["-i", "virtual", "-c", ch, "--link-group", group], stop=stop)), daemon=True)
    t.start()
    try:
        end = time.monotonic() + WAIT_S  # the link is up once a board frame reaches the group
        got = None
        while got is None and time.monotonic() < end:
            board.send(can.Message(arbitration_id=0x700, data=b"\x01", is_extended_id=False))
            got = tool_bus.recv(0.2)
        assert got is not None and got.arbitration_id == 0x700
        while tool_bus.recv(0.3) is not None:  # the probes sent before the first one came
            pass
        while board.recv(0) is not None:
            pass
        board.send(can.Message(arbitration_id=0x300, data=b"\x02", is_extended_id=False))
        assert tool_bus.recv(WAIT_S).arbitration_id == 0x300
        tool_bus.send(can.Message(arbitration_id=0x080, data=b"\x03", is_extended_id=False))
        m = board.recv(WAIT_S)
        assert m is not None and m.arbitration_id == 0x080
        # a stray datagram on the group's port: counted, the link goes on
        port = tool_bus._multicast.port if hasattr(tool_bus, "_multicast") else 43113
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            u.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 1)
            u.sendto(b"not msgpack", (group, port))
        tool_bus.send(can.Message(arbitration_id=0x081, data=b"\x04", is_extended_id=False))
        m = board.recv(WAIT_S)
        assert m is not None and m.arbitration_id == 0x081
        # nothing else reached the board: not the 0x300 (or any probe) back from the group
        assert board.recv(0.5) is None
    finally:
        stop.set()
        t.join(WAIT_S)
        board.shutdown()
        tool_bus.shutdown()
    assert rc == [0]
    err = capsys.readouterr().err
    assert "2 to it" in err, err


@needs_qemu
def test_many_tools_share_one_board_link(tmp_path, monkeypatch):
    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))  # the lock files of this test only
    # a group of this run: not the default (a user's plumb-link), not another run's
    group = f"239.74.{random.randrange(164, 255)}.{random.randrange(1, 255)}"
    rec = tmp_path / "rec.csv"
    assert gen.main(["ideal", "-o", str(rec), "--duration-s", "0.03", "--seed", "3"]) == 0
    key = ["--key", format_key(SIM_KEY)]
    with BoardQemu(console=str(tmp_path / "console.log"), connect=False) as q:
        url = f"socket://127.0.0.1:{q.port}"
        link = subprocess.Popen([os.path.join(BIN, "plumb-link"), "--slcan", url, "--link-group",
                                 group], stderr=subprocess.PIPE, text=True,
                                env=dict(os.environ, XDG_RUNTIME_DIR=str(tmp_path)))
        try:
            wait_line(link, "serving", "plumb-link serving")
            # a second direct client: busy, named, nothing sent
            rc, out = tool("plumb-cmd", "--slcan", url, "ping")
            assert rc == 1 and "busy: held by pid %d (plumb-link)" % link.pid in out, out
            # several tools at once on the shared link
            lk = ["--link", "--link-group", group]
            log = tmp_path / "shared.log"
            procs = {
                "log": subprocess.Popen([os.path.join(BIN, "plumb-log"), *lk, "-o", str(log),
                                         "--duration-s", "6"], stdout=subprocess.PIPE,
                                        stderr=subprocess.STDOUT, text=True),
                "monitor": subprocess.Popen([os.path.join(BIN, "plumb-monitor"), *lk,
                                             "--headless", "--duration-s", "6"],
                                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                            text=True),
            }
            rc, out = tool("plumb-cmd", *lk, "--timeout", "30", "ping")
            # answered; the board in lock-step has had no samples yet: the alarm says so
            assert rc == 7 and "ok: ping" in out and "no samples" in out, out
            rc, out = tool("plumb-cmd", *lk, "--timeout", "30", *key, "set", "window", "16")
            assert rc == 0, out
            rc, out = tool("plumb-replay", str(rec), *lk, "--wait-ack", "--ack-timeout", "30",
                           "--no-progress")
            assert rc == 0 and "30 samples sent" in out, out
            outs = {k: p.communicate(timeout=WAIT_S)[0] for k, p in procs.items()}
            assert procs["log"].returncode == 0, outs["log"]
            assert procs["monitor"].returncode == 0, outs["monitor"]
            assert "lsq / RUN" in outs["monitor"], outs["monitor"]
            frames = list(can.LogReader(str(log)))
            ids = {m.arbitration_id for m in frames}
            # the log saw the board's telemetry and the other tools' commands
            assert {0x300, 0x700, 0x080, 0x090, 0x040, 0x220} <= ids, sorted(hex(i) for i in ids)
        finally:
            link.send_signal(signal.SIGTERM)
            _, err = link.communicate(timeout=WAIT_S)
        assert link.returncode == 0, err
        assert "frames from the bus" in err
        # released: a direct client works again, a lock-step replay over SLCAN
        rc, out = tool("plumb-replay", str(rec), "--slcan", url, "--wait-ack", "--ack-timeout",
                       "30", "--no-progress")
        assert rc == 0 and "30 samples sent on SLCAN" in out, out
