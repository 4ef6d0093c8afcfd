# Issue 11, item 5: a node (or adapter) sending garbage on the SLCAN link:
# a line with a bad identifier (tZZZ...), one cut short (t09), bytes >= 0x80.
# How it showed: `plumb-cmd --slcan PORT ping` died in python-can's slcan
# parser with a traceback: ValueError (invalid literal for int() with base
# 16: 'ZZZ'), IndexError (string index out of range) or CanOperationError
# "Could not read from serial device" (a UnicodeDecodeError, and the bad
# bytes stayed in python-can's buffer so that every later line failed too);
# plumb-monitor's reader thread died alike.
# Fix: busio opens SLCAN through a subclass of python-can's slcan interface
# that counts such a line, drops it and goes on reading. plumb-cmd answers
# as usual and says "N garbled SLCAN lines skipped" on stderr; when nothing
# valid arrives it is the usual "node silent" (exit 3) with the count;
# plumb-monitor shows the count in its frames row; a link that is lost is
# one line, exit 1.
from __future__ import annotations

import os
import queue
import sys
import threading
import time

import can
import pytest

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "tools", "tests"))
from test_busio import SlcanLink  # noqa: E402
from test_cmd import FakeNode  # noqa: E402
from test_monitor import DB, enc  # noqa: E402

from plumb_tools import cmd, monitor  # noqa: E402

GARBAGE = {"bad_id": b"tZZZ8\r", "cut_short": b"t09\r", "high_bytes": b"t0908\x80\x81\xfe\r",
           "all": b"tZZZ8\rt09\r\xff\xff\xff\r"}


def run(capsys, *argv):
    rc = cmd.main(list(argv))
    out = capsys.readouterr()
    return rc, out.out, out.err


@pytest.mark.parametrize("kind", GARBAGE)
def test_garbage_before_each_frame_is_skipped(capsys, request, kind):
    node = FakeNode(request.node.name, alive=True)
    link = SlcanLink(request.node.name, garbage=GARBAGE[kind])
    try:
        rc, out, err = run(capsys, "--slcan", link.url, "--timeout", "10", "ping", "3")
        assert rc == 0 and "ping 3 -> 3" in out
        assert "Traceback" not in err and err.count("\n") == 1
        assert "plumb-cmd: warning: " in err and "garbled SLCAN line" in err
    finally:
        link.close()
        node.close()


def test_nothing_valid_is_a_silent_node(capsys, request):
    node = FakeNode(request.node.name)
    link = SlcanLink(request.node.name, garbage=GARBAGE["all"], only_garbage=True)
    try:
        rc, out, err = run(capsys, "--slcan", link.url, "--timeout", "1", "ping")
        assert rc == 3 and "Traceback" not in err and err.count("\n") == 1
        assert "silent: no RESPONSE to GET_VERSION" in err and "garbled SLCAN lines skipped" in err
    finally:
        link.close()
        node.close()


def test_lost_link_is_one_line(capsys, request):
    link = SlcanLink(request.node.name, only_garbage=True)
    dropper = threading.Thread(target=lambda: link.connected.wait(10) and link.drop(), daemon=True)
    dropper.start()
    try:
        rc, out, err = run(capsys, "--slcan", link.url, "--timeout", "30", "ping")
        assert rc == 1 and "Traceback" not in err and err.count("\n") == 1
        assert f"SLCAN link {link.url}" in err
    finally:
        dropper.join()
        link.close()


def test_monitor_reader_counts_garbage_and_goes_on(request):
    """plumb-monitor's reader on the same link: frames after garbage arrive,
    the garbage is counted in the view, the reader keeps running."""
    ch = request.node.name
    link = SlcanLink(ch, garbage=GARBAGE["all"])
    sender = can.Bus(interface="virtual", channel=ch)
    args = monitor.main.__globals__["argparse"].Namespace(
        log=None, slcan=link.url, can=None, node=0, fast=False, dbc=None)
    state = monitor.MonitorState(DB)
    src = monitor.Source(args)
    src.start()
    try:
        assert link.connected.wait(10)
        deadline = time.monotonic() + 30
        i = 0
        while time.monotonic() < deadline and not (0 in state.nodes and
                                                   state.nodes[0].counts.get("ESTIMATE", 0) >= 3):
            fid, data = enc("ESTIMATE", 0, alpha_r=1e-3 * i, accel=1e-2)
            sender.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
            i += 1
            try:
                while True:
                    state.feed(src.q.get(timeout=0.05))
            except queue.Empty:
                pass
        assert src.is_alive() and src.error is None  # the reader did not die on the garbage
        assert state.nodes[0].counts["ESTIMATE"] >= 3 and src.garbled() >= 3 * 3
        state.garbled = src.garbled()
        assert f"{state.garbled} garbled SLCAN lines skipped" in state.text(time.time())
    finally:
        src.close()
        src.join(10)
        sender.shutdown()
        link.close()
